#!/usr/bin/env python
"""The README's 2D gas-dynamics figures: Sedov blast and Noh implosion at the
resolution of tests/test_verification_hydro.py, measured the same way, printed
and written as JSON.

    python scripts/gas_verification.py [--cases sedov,noh] [--out docs/verification/gas_2d.json]

- ``sedov``: examples/sedov_2d.toml (quarter model, E = 0.311357) at dx = 0.0125
  (6,400 particles), energy region radius 0.03, t = 1.  Shock radius: median
  radius of the 20 densest particles, against the similarity radius 0.75;
  energy change from the run's summary.
- ``noh``: examples/noh_2d.toml (gamma 5/3) at dx = 0.0125 on a quarter disk of
  radius 0.6, t = 0.45.  Post-shock density: median over 0.3-0.8 of the exact
  shock radius t/3, against 16; shock radius: 98th percentile of the radii where
  the density is above the mean of 16 and the pre-shock 1 + t/r.

The JSON keeps every figure with the deck changes, particle count, steps, wall
time and the command that reruns the case; an existing file keeps the cases not
rerun.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
DEFAULT_OUT = ROOT / "docs" / "verification" / "gas_2d.json"


def example(name: str) -> dict:
    with open(EXAMPLES / name, "rb") as f:
        return tomllib.load(f)


def sedov_deck() -> dict:
    """examples/sedov_2d.toml at the test's resolution (tests/test_verification_hydro.py)."""
    deck = example("sedov_2d.toml")
    deck["bodies"][0]["spacing"] = 0.0125
    deck["regions"][0]["shape"]["radius"] = 0.03
    return deck


def noh_deck() -> dict:
    """examples/noh_2d.toml at the test's resolution, to t = 0.45."""
    deck = example("noh_2d.toml")
    deck["bodies"][0]["spacing"] = 0.0125
    deck["bodies"][0]["shape"]["radius"] = 0.6
    deck["regions"][0]["shape"]["radius"] = 0.6
    deck["time"]["end"] = 0.45
    deck["output"]["times"] = [0.45]
    return deck


def _run(deck: dict):
    from impactsph import Simulation

    sim = Simulation.from_deck(deck)
    t0 = time.perf_counter()
    summary = sim.run(write_outputs=False)
    wall = time.perf_counter() - t0
    if summary["status"] != "completed":
        raise RuntimeError(f"run stopped: {summary['status']} ({summary.get('reason')})")
    r = np.linalg.norm(sim.state.x, axis=1)
    return sim, summary, r, np.asarray(sim.state.rho), wall


def sedov(top: int = 20) -> dict:
    sim, summary, r, rho, wall = _run(sedov_deck())
    densest = np.argsort(rho)[-top:]
    r_shock = float(np.median(r[densest]))
    return {
        "case": "sedov_2d", "deck": "examples/sedov_2d.toml",
        "changes": {"bodies[0].spacing": 0.0125, "regions[0].shape.radius": 0.03},
        "particles": int(sim.state.n), "steps": int(summary["steps"]), "time": float(sim.state.time),
        "wall_seconds": wall,
        "shock_radius": r_shock, "shock_radius_exact": 0.75,
        "shock_radius_error": r_shock / 0.75 - 1.0,
        "shock_radius_measure": f"median radius of the {top} densest particles",
        "peak_density": float(rho.max()),
        "energy_relative_change": float(summary["conservation"]["energy_relative_change"]),
    }


def noh() -> dict:
    sim, summary, r, rho, wall = _run(noh_deck())
    t = float(sim.state.time)
    r_exact = t / 3.0
    post = (r > 0.3 * r_exact) & (r < 0.8 * r_exact)
    rho_post = float(np.median(rho[post]))
    order = np.argsort(r)
    rs, rhos = r[order], rho[order]
    mid = 0.5 * (16.0 + 1.0 + t / np.maximum(rs, 1e-9))
    r_shock = float(np.percentile(rs[np.nonzero(rhos > mid)[0]], 98))
    return {
        "case": "noh_2d", "deck": "examples/noh_2d.toml",
        "changes": {"bodies[0].spacing": 0.0125, "bodies[0].shape.radius": 0.6,
                    "regions[0].shape.radius": 0.6, "time.end": 0.45},
        "particles": int(sim.state.n), "steps": int(summary["steps"]), "time": t,
        "wall_seconds": wall,
        "post_shock_density": rho_post, "post_shock_density_exact": 16.0,
        "post_shock_density_error": rho_post / 16.0 - 1.0,
        "post_shock_density_measure": "median density at 0.3-0.8 of t/3",
        "post_shock_particles": int(post.sum()),
        "shock_radius": r_shock, "shock_radius_exact": r_exact,
        "shock_radius_error": r_shock / r_exact - 1.0,
        "shock_radius_measure": "98th percentile radius of density above (16 + 1 + t/r) / 2",
        "energy_relative_change": float(summary["conservation"]["energy_relative_change"]),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", default="sedov,noh")
    ap.add_argument("--out", default=str(DEFAULT_OUT), help="JSON file (default: %(default)s)")
    args = ap.parse_args(argv)
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    unknown = set(cases) - {"sedov", "noh"}
    if unknown:
        ap.error(f"unknown case(s): {', '.join(sorted(unknown))}")
    out = Path(args.out)
    results = json.loads(out.read_text()) if out.exists() else {}
    if "sedov" in cases:
        s = sedov()
        s["command"] = "python scripts/gas_verification.py --cases sedov"
        results["sedov_2d"] = s
        print(f"2D Sedov, {s['particles']} particles, t = {s['time']:g}: shock radius "
              f"{s['shock_radius']:.3f} ({s['shock_radius_error']:+.1%} from 0.75), energy change "
              f"{s['energy_relative_change']:.1e} ({s['steps']} steps, {s['wall_seconds']:.0f} s)",
              flush=True)
    if "noh" in cases:
        n = noh()
        n["command"] = "python scripts/gas_verification.py --cases noh"
        results["noh_2d"] = n
        print(f"2D Noh, {n['particles']} particles, t = {n['time']:g}: post-shock density "
              f"{n['post_shock_density']:.2f} ({n['post_shock_density_error']:+.1%} from 16), shock at "
              f"{n['shock_radius']:.3f} against t/3 = {n['shock_radius_exact']:.3f} "
              f"({n['shock_radius_error']:+.1%}) ({n['steps']} steps, {n['wall_seconds']:.0f} s)",
              flush=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=1) + "\n")
    print(f"wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
