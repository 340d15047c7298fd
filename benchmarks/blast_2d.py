"""A 2D blast with the deck's default settings: the shape of every detonation and debris
cloud (a hot core in a cold gas), where the default path must stay right and fast.

    python benchmarks/blast_2d.py [--n-side 100] [--sph '{"number_density_floor": 0.5}']
        [--label TEXT] [--out FILE.jsonl]

Quarter model (two symmetry planes) of a 0.6 m box, n_side^2 particles of ideal gas
(gamma 1.4, rho 1, background pressure 1e-6); E = 1 J per unit depth on the full plane
(0.25 in the quarter) put into the particles within 2 spacings of the origin.  At
t = 0.1 the similarity solution's shock radius is xi0 (E t^2 / rho)^(1/4) = 0.3175
(xi0 = 1.004 for gamma 1.4, cylindrical; ../shared/reference/VERIFICATION.md).  The
shock radius is the median radius of the 20 densest particles (as
scripts/gas_verification.py measures the Sedov case).  One JSON line: shock radius and
its error, C/N, neighbors per particle (mean, p99, max), the largest h in reference
h, the search and physics seconds, particle-steps per second.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

R_EXACT = 1.004 * (1.0 * 0.1**2 / 1.0) ** 0.25  # 0.3175 m


def blast_deck(n_side: int = 100, sph: dict | None = None, end: float = 0.1) -> dict:
    dx = 0.6 / n_side
    return {"title": "2D blast", "dimension": 2, "time": {"end": end},
            "sph": dict(sph or {}),
            "bodies": [{"name": "gas", "material": "ideal_gas_1.4", "spacing": dx, "pressure": 1e-6,
                        "shape": {"type": "box", "min": [0.0, 0.0], "max": [0.6, 0.6]}}],
            "regions": [{"shape": {"type": "sphere", "center": [0.0, 0.0], "radius": 2.01 * dx},
                         "total_energy": 0.25}],
            "boundaries": [{"type": "symmetry", "axis": a, "position": 0.0} for a in "xy"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-side", type=int, default=100, help="particles per side (n_side^2 in all)")
    ap.add_argument("--sph", default="{}", help="JSON of [sph] keys over the defaults")
    ap.add_argument("--label", default="")
    ap.add_argument("--out", default=None, help="append the JSON line to this file too")
    args = ap.parse_args(argv)
    from impactsph import Simulation
    from impactsph.neighbors import row_length_histogram, row_length_summary
    from impactsph.simulation import threads

    sph = json.loads(args.sph)
    sim = Simulation.from_deck(blast_deck(args.n_side, sph), out_dir=None)
    e0 = sim.conserved(sim.state)["total_energy"]
    h_ref = float(sim.state.h_ref0.max())
    t0 = time.perf_counter()
    summary = sim.run(write_outputs=False)
    wall = time.perf_counter() - t0
    s = sim.state
    r = np.linalg.norm(s.x, axis=1)
    radius = float(np.median(r[np.argsort(s.rho)[-20:]]))
    nl = sim.solver.nlist
    counts = row_length_summary(row_length_histogram(nl))
    out = {"benchmark": "blast_2d", "label": args.label, "sph": sph, "n": s.n, "status": summary["status"],
           "time": s.time, "steps": s.step, "shock_radius": radius, "shock_radius_exact": R_EXACT,
           "shock_radius_error": radius / R_EXACT - 1.0,
           "energy_relative_change": sim.conserved(s)["total_energy"] / e0 - 1.0,
           "candidates_per_particle": nl.candidates / s.n, **counts,
           "h_max_over_reference": float(s.h.max()) / h_ref, "rho_min": float(s.rho.min()),
           "seconds_total": wall, "seconds_neighbors": sim.solver.timing.neighbors,
           "seconds_physics": sim.solver.timing.physics,
           "particle_steps_per_second": s.n * s.step / wall, "threads": threads()}
    line = json.dumps(out)
    print(line)
    if args.out:
        with open(args.out, "a") as f:
            f.write(line + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
