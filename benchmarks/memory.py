"""Resident memory of a run, step by step (issue 13: at most 1 KiB per particle at 1e6 in 3D).

Builds the step_throughput.py lattice block (``--case solid`` or ``hydro``) through
``impactsph.Simulation``, then runs ``--steps`` steps and, around every
``Solver.step``, reads the process's resident size (VmRSS) and its high-water mark
(VmHWM, reset before each step through /proc/self/clear_refs), Linux only.

Prints one JSON line:

- ``import_rss_bytes``: VmRSS after importing impactsph, numpy and numba;
- ``interpreter_rss_bytes``: VmRSS after that and a warm-up of the same case at 2,000
  particles (3 steps: every kernel the measured run calls is compiled or loaded from
  numba's cache first), before any particle of the measured run exists.  Without the
  warm-up (``--no-warmup``) a cold cache's compilation, 300-400 MB of LLVM memory,
  would count as per-particle memory;
- ``between_steps_rss_bytes``: VmRSS before each timed step (a creeping value is memory
  the allocator keeps);
- ``step_peak_rss_bytes``: VmHWM during each step;
- ``peak_net_bytes_per_particle``: (largest step peak - interpreter) / N, the issue's
  measure ("peak RSS minus the interpreter");
- ``interstep_peak_net_bytes_per_particle``: the same for the high-water mark between
  two steps (with ``--resort``: a re-sort and full list build after every step);
- ``setup_peak_net_bytes_per_particle``: the same for the high-water mark before the
  first step (the lattice's construction, the first neighbor build and evaluation;
  the interpreter's warm-up peak is inside it, so read it as an upper bound).

Example: ``python benchmarks/memory.py --n 1000000 --dim 3 --steps 12``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


def _status() -> dict[str, int]:
    out = {}
    with open("/proc/self/status") as f:
        for line in f:
            key, val = line.split(":", 1)
            if key in ("VmRSS", "VmHWM"):
                out[key] = int(val.split()[0]) * 1024
    return out


def _reset_peak() -> None:
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", choices=("solid", "hydro"), default="solid")
    ap.add_argument("--n", type=int, default=1_000_000, help="about this many particles")
    ap.add_argument("--dim", type=int, choices=(1, 2, 3), default=3)
    ap.add_argument("--steps", type=int, default=12)
    ap.add_argument("--label", default="")
    ap.add_argument("--resort", action="store_true",
                    help="re-sort and rebuild the list in full after every step (what a run "
                         "does every sort_every builds), to measure that build's peak")
    ap.add_argument("--no-warmup", action="store_true",
                    help="read the interpreter's share right after the imports")
    args = ap.parse_args(argv)

    import numba  # noqa: F401  (the interpreter's share includes the compiler)
    import numpy  # noqa: F401
    from step_throughput import hydro_deck, solid_deck

    from impactsph import Simulation

    make = solid_deck if args.case == "solid" else hydro_deck
    imported = _status()["VmRSS"]
    if not args.no_warmup:
        Simulation.from_deck(make(2000, args.dim)).run(max_steps=3, write_outputs=False)
    interp = _status()["VmRSS"]
    deck = make(args.n, args.dim)
    sim = Simulation.from_deck(deck)
    n = sim.state.n
    solver = sim.solver
    between, peaks = [], []
    step = solver.step

    setup, interstep = [], []

    def measured(state, dt):
        st = _status()
        if not setup:  # the high-water mark of the build and the first evaluation
            setup.append(st["VmHWM"])
        else:  # since the last step's end: the driver's work, a re-sort's full build
            interstep.append(st["VmHWM"])
        between.append(st["VmRSS"])
        _reset_peak()
        new = step(state, dt)
        peaks.append(_status()["VmHWM"])
        _reset_peak()
        if args.resort:  # the driver re-sorts and rebuilds in full after this step
            solver.builds_since_sort = max(solver.opt.sort_every, 1)
        return new

    solver.step = measured
    sim.run(max_steps=args.steps, write_outputs=False)
    peak = max(peaks)
    out = {
        "benchmark": "memory", "label": args.label, "case": args.case, "dim": args.dim,
        "particles": n, "steps": len(peaks),
        "malloc_mmap_threshold_env": os.environ.get("MALLOC_MMAP_THRESHOLD_"),
        "import_rss_bytes": imported,
        "warmup": not args.no_warmup,
        "interpreter_rss_bytes": interp,
        "between_steps_rss_bytes": between,
        "step_peak_rss_bytes": peaks,
        "peak_rss_bytes": peak,
        "peak_bytes_per_particle": peak / n,
        "peak_net_bytes_per_particle": (peak - interp) / n,
        "last_between_net_bytes_per_particle": (between[-1] - interp) / n,
        "resort_every_step": args.resort,
        "builds": int(solver.builds),
        "interstep_peak_rss_bytes": interstep,
        "interstep_peak_net_bytes_per_particle": (max(interstep) - interp) / n if interstep else None,
        "setup_peak_rss_bytes": setup[0],
        "setup_peak_net_bytes_per_particle": (setup[0] - interp) / n,
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
