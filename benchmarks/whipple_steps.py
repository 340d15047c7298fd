#!/usr/bin/env python
"""Steps and wall time of single ballistic-limit runs of the r-z Whipple shield.

    python benchmarks/whipple_steps.py [--deck examples/whipple_rz.toml] \
        [--cases 5000:2.64e-3,3000:3.975e-3,7000:3.975e-3] [--rounds 1] [--label TEXT]

Each case V:d is the run ``impactsph ballistic-limit ... --scale-end-time`` makes for
speed V [m/s] and projectile diameter d [m] (``shields.ballistic_limit.case_deck``:
the projectile's front point fixed, the end time scaled by deck speed / V), run to its
end without outputs after a one-step warm-up run of the same deck (compilation).
One JSON line per run: steps, wall seconds, particles, the last time step, the
run's status, and the smallest and the 100th smallest per-particle time-step limit
of the last state (``integrate.time_step_row``), with the damage, neighbour count
(within 2h, k-d tree) and sound speed of the particle that sets the step.

Run it from two checkouts (``PYTHONPATH=<checkout>/src``) alternately to compare the
code before and after a change on the same host, same session.
"""

from __future__ import annotations

import argparse
import json
import os
import time
import tomllib
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

import impactsph
from impactsph import Simulation
from impactsph.shields.ballistic_limit import case_deck


def limits(sim) -> np.ndarray:
    """(N,) the per-particle limits of integrate.time_step_row at the current state [s]."""
    from impactsph.integrate import time_step_row

    st, opt = sim.state, sim.solver.opt
    a = st.arrays
    floor = sim.solver.density_floor(a)
    dim = a["dv"].shape[1]
    return np.array([time_step_row(i, dim, a["h"], a["c"], a["mu_max"], a["dv"], a["rho"], a["drho"],
                                   opt.alpha, opt.beta, opt.cfl, floor) for i in range(st.n)])


def run(deck: dict, velocity: float, diameter: float) -> dict:
    case = case_deck(deck, "projectile", velocity, diameter, scale_end_time=True)
    case.pop("output", None)
    warm = Simulation.from_deck(case)
    warm.run(max_steps=1, write_outputs=False)
    sim = Simulation.from_deck(case)
    t0 = time.perf_counter()
    summary = sim.run(write_outputs=False)
    wall = time.perf_counter() - t0
    lim = limits(sim)
    order = np.argsort(lim)
    i = int(order[0])
    a = sim.state.arrays
    tree = cKDTree(a["x"])
    neighbours = len(tree.query_ball_point(a["x"][i], 2.0 * a["h"][i])) - 1
    return {
        "velocity": velocity, "diameter": diameter, "particles": sim.state.n,
        "status": summary["status"], "steps": int(sim.state.step), "wall_seconds": wall,
        "end_time": float(sim.state.time),
        "dt_limit_min": float(lim[i]), "dt_limit_100th": float(lim[order[min(99, lim.size - 1)]]),
        "limiting_particle": {"body": int(sim.state.body[i]), "damage": float(a["damage"][i]),
                              "neighbours_within_2h": neighbours, "sound_speed": float(a["c"][i]),
                              "density": float(a["rho"][i]), "r": float(a["x"][i, 0])},
    }


def main(argv=None) -> int:
    root = Path(__file__).resolve().parents[1]
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--deck", default=str(root / "examples" / "whipple_rz.toml"))
    ap.add_argument("--cases", default="5000:2.64e-3,3000:3.975e-3,7000:3.975e-3")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--label", default="")
    args = ap.parse_args(argv)
    with open(args.deck, "rb") as f:
        deck = tomllib.load(f)
    cases = [tuple(float(x) for x in c.split(":")) for c in args.cases.split(",")]
    for k in range(args.rounds):
        for v, d in cases:
            out = {"benchmark": "whipple_steps", "label": args.label, "round": k,
                   "deck": os.path.relpath(args.deck, root), "code": os.path.dirname(impactsph.__file__),
                   "numba_threads": os.environ.get("NUMBA_NUM_THREADS"), **run(deck, v, d)}
            print(json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
