"""Sod shock tube at four resolutions: L1 errors of density, velocity and
pressure against the exact Riemann solution (t = 0.2), as a markdown table,
and the rows as JSON (kept in docs/verification/sod_convergence.json).

    python scripts/sod_convergence.py [--out docs/verification/sod_convergence.json]
"""

import argparse
import json
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from riemann import sample  # noqa: E402

from impactsph import Simulation  # noqa: E402

DEFAULT_OUT = ROOT / "docs" / "verification" / "sod_convergence.json"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(DEFAULT_OUT), help="JSON file (default: %(default)s)")
    args = ap.parse_args(argv)
    with open(ROOT / "examples" / "sod.toml", "rb") as f:
        base = tomllib.load(f)
    rows = []
    for dx in (0.005, 0.0025, 0.00125, 0.000625):
        deck = json.loads(json.dumps(base))
        deck["bodies"][0]["spacing"] = dx
        deck["bodies"][1]["spacing"] = 8 * dx
        sim = Simulation.from_deck(deck)
        t0 = time.perf_counter()
        summary = sim.run(write_outputs=False)
        wall = time.perf_counter() - t0
        s = sim.state
        x = s.x[:, 0]
        exact = sample(x, s.time, (1.0, 0.0, 1.0), (0.125, 0.0, 0.1), 1.4)
        vol = s.mass / s.rho
        inner = np.abs(x) < 0.45
        l1 = [float(np.sum(np.abs(q - e)[inner] * vol[inner]))
              for q, e in ((s.rho, exact[0]), (s.v[:, 0], exact[1]), (s.p, exact[2]))]
        rows.append({"particles": s.n, "spacing_left": dx, "L1_density": l1[0], "L1_velocity": l1[1],
                     "L1_pressure": l1[2], "energy_relative_change":
                     summary["conservation"]["energy_relative_change"], "steps": summary["steps"],
                     "wall_seconds": wall})
        print(json.dumps(rows[-1]), flush=True)
    print("\n| particles | L1(rho) | L1(u) | L1(p) | energy change |")
    print("|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['particles']} | {r['L1_density']:.4f} | {r['L1_velocity']:.4f} | "
              f"{r['L1_pressure']:.4f} | {r['energy_relative_change']:.1e} |")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({
        "case": "sod", "deck": "examples/sod.toml", "command": "python scripts/sod_convergence.py",
        "exact": "tests/riemann.py, left (1, 0, 1), right (0.125, 0, 0.1), gamma 1.4",
        "measure": "L1 = sum |q - exact| m/rho over |x| < 0.45; equal-mass particles (right spacing 8 dx)",
        "rows": rows}, indent=1) + "\n")
    print(f"wrote {out}", file=sys.stderr)


if __name__ == "__main__":
    main()
