#!/usr/bin/env python
"""How closely 2 MPI ranks reproduce the serial run: the README's figures, for
the two decks of tests/test_mpi.py, printed and written as JSON.

    python scripts/mpi_agreement.py [--cases sedov,solid] [--steps 40]
                                    [--out docs/verification/mpi_agreement.json] [--work DIR]

Each case runs ``impactsph run DECK --max-steps N`` once serially and once under
``mpiexec -n 2`` (one numba thread a rank, as the tests) and compares the last
snapshots particle by particle (sorted by id): for each field the largest
difference relative to the field's largest magnitude in the serial run,
max |a - b| / max |b|; the figure is the largest over the fields.

- ``sedov``: examples/sedov_2d.toml at dx = 0.025, energy region radius 0.06,
  the AMR search, 40 steps (tests/test_mpi.py, the 2D Sedov runs);
- ``solid``: an Al 2024-T351 block (Johnson-Cook, artificial stress) moving onto a
  rigid wall beside a symmetry plane, the uniform search, 40 steps
  (tests/test_mpi.py, test_solid_on_wall_two_ranks_equal_serial).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np
import tomli_w

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "docs" / "verification" / "mpi_agreement.json"
FIELDS = ("density", "pressure", "velocity", "internal_energy", "smoothing_length", "points")
SOLID_FIELDS = FIELDS + ("deviatoric_stress", "plastic_strain")


def sedov_deck() -> dict:
    with open(ROOT / "examples" / "sedov_2d.toml", "rb") as f:
        deck = tomllib.load(f)
    deck["bodies"][0]["spacing"] = 0.025
    deck["regions"][0]["shape"]["radius"] = 0.06
    deck["sph"]["neighbor_search"] = "amr"
    deck["time"]["end"] = 0.2
    deck["output"] = {"every": 0.05, "checkpoint_every": 0.1}
    return deck


def solid_deck(search: str = "uniform", corrected_kernel: bool = False) -> dict:
    """An Al 2024 block (Johnson-Cook, artificial stress) hitting a rigid wall
    (tests/test_mpi.py takes it from here)."""
    return {
        "title": "block on a wall", "dimension": 2, "time": {"end": 2.0e-6},
        "sph": {"neighbor_search": search, "corrected_kernel_gradient": corrected_kernel},
        "output": {"every": 1.0e-6},
        "bodies": [{"name": "block", "material": "Al2024-T351",
                    "shape": {"type": "box", "min": [0.0, 0.0], "max": [0.01, 0.006]},
                    "spacing": 2.5e-4, "velocity": [-300.0, 50.0]}],
        "boundaries": [{"type": "wall", "axis": "x", "position": 0.0},
                       {"type": "symmetry", "axis": "y", "position": 0.0}],
    }


CASES = {
    "sedov": ("2D Sedov, AMR search", sedov_deck, FIELDS),
    "solid": ("Johnson-Cook block on a wall", solid_deck, SOLID_FIELDS),
}


def _env() -> dict:
    env = dict(os.environ, NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1", PYTHONUNBUFFERED="1")
    env.pop("IMPACTSPH_MPI", None)
    return env


def _run(deck: Path, out: Path, steps: int, ranks: int) -> float:
    cmd = [shutil.which("impactsph") or "impactsph", "run", str(deck), "--out", str(out),
           "--max-steps", str(steps), "--quiet"]
    if ranks > 1:
        mpiexec = shutil.which("mpiexec")
        if mpiexec is None:
            raise SystemExit("mpiexec not found (it comes with the mpich wheel)")
        cmd = [mpiexec, "-n", str(ranks)] + cmd
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=_env(), capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)}: exit {proc.returncode}\n{proc.stderr[-3000:]}")
    return time.perf_counter() - t0


def _final(run_dir: Path) -> dict:
    from impactsph import load_run

    snap = load_run(run_dir)[-1]
    o = np.argsort(snap["id"])
    return {k: np.asarray(v)[o] for k, v in snap.items()}


def compare(name: str, steps: int, work: Path) -> dict:
    title, make_deck, fields = CASES[name]
    work.mkdir(parents=True, exist_ok=True)
    deck = work / f"{name}.toml"
    deck.write_text(tomli_w.dumps(make_deck()))
    walls = {}
    for label, ranks in (("serial", 1), ("mpi2", 2)):
        walls[label] = _run(deck, work / f"{name}_{label}", steps, ranks)
    a, b = _final(work / f"{name}_mpi2"), _final(work / f"{name}_serial")
    if not np.array_equal(a["id"], b["id"]):
        raise SystemExit(f"{name}: the two runs hold different particles")
    diffs = {}
    for k in fields:
        x, y = np.asarray(a[k], float), np.asarray(b[k], float)
        scale = max(float(np.max(np.abs(y))), 1e-300)
        diffs[k] = float(np.max(np.abs(x - y))) / scale
    summaries = [json.loads((work / f"{name}_{label}" / "summary.json").read_text())
                 for label in ("serial", "mpi2")]
    worst = max(diffs, key=diffs.get)
    return {
        "case": name, "title": title, "deck": make_deck(), "max_steps": steps,
        "steps": [int(s["steps"]) for s in summaries],
        "particles": int(a["id"].shape[0]), "time": float(summaries[1]["time"]),
        "ranks": [int(s["ranks"]) for s in summaries],
        "halo_fraction": summaries[1].get("parallel", {}).get("halo_fraction"),
        "relative_difference": diffs,
        "max_relative_difference": diffs[worst], "worst_field": worst,
        "measure": "max |a - b| / max |b| per field (a: 2 ranks, b: serial), last snapshot",
        "wall_seconds": walls,
        "command": f"python scripts/mpi_agreement.py --cases {name} --steps {steps}",
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", default="sedov,solid")
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--out", default=str(DEFAULT_OUT), help="JSON file (default: %(default)s)")
    ap.add_argument("--work", default=None, help="run directories (default: a temporary one)")
    args = ap.parse_args(argv)
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    unknown = set(cases) - set(CASES)
    if unknown:
        ap.error(f"unknown case(s): {', '.join(sorted(unknown))}")
    out = Path(args.out)
    results = json.loads(out.read_text()) if out.exists() else {}
    with tempfile.TemporaryDirectory(prefix="mpi_agreement_") as tmp:
        work = Path(args.work) if args.work else Path(tmp)
        for name in cases:
            r = compare(name, args.steps, work)
            results[name] = r
            print(f"{r['title']}: 2 ranks vs serial after {r['steps'][1]} steps, t = {r['time']:.4g} "
                  f"({r['particles']} particles): max relative difference {r['max_relative_difference']:.1e} "
                  f"({r['worst_field']})", flush=True)
            for k, v in r["relative_difference"].items():
                print(f"    {k:18s} {v:.1e}", flush=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=1) + "\n")
    print(f"wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
