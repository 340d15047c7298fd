"""The ``impactsph`` command (INTERFACE.md sections 2, 7): run, check, plot, materials,
debris, fragments, perforation, ballistic-limit.

Exit codes: 0 finished; 2 invalid deck or arguments (one line on stderr,
nothing written); 3 numerical failure (checkpoint + summary written first);
130 interrupted.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

EXIT_OK = 0
EXIT_INPUT = 2
EXIT_NUMERICAL = 3
EXIT_INTERRUPTED = 130


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        print(f"impactsph: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_INPUT)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="impactsph", description="SPH for hypervelocity impact and detonation.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    r = sub.add_parser("run", help="run a deck")
    r.add_argument("deck")
    r.add_argument("--out", default=None, help="output directory (default runs/<deck stem>/)")
    r.add_argument("--end-time", type=float, default=None)
    r.add_argument("--max-steps", type=int, default=None)
    r.add_argument("--resume", default=None, metavar="RUN_DIR")
    r.add_argument("--quiet", action="store_true")
    r.add_argument("--backend", choices=["cpu", "cuda"], default=None,
                   help="where the step runs (overrides the deck's sph.backend)")
    c = sub.add_parser("check", help="validate a deck, print it resolved with particle counts")
    c.add_argument("deck")
    pl = sub.add_parser("plot", help="picture of a snapshot (PNG)")
    pl.add_argument("run_dir")
    pl.add_argument("--field", default="density")
    pl.add_argument("--time", type=float, default=None)
    pl.add_argument("--grid", action="store_true", help="overlay the neighbor-search cells")
    pl.add_argument("--out", default=None)
    pl.add_argument("--slice", dest="slice_axis", default=None, choices=["x", "y", "z"],
                    help="3D: normal of the slice plane")
    m = sub.add_parser("materials", help="list the material library / show one material")
    m.add_argument("name", nargs="?")
    d = sub.add_parser("debris", help="debris-cloud measurements of an impact run (JSON)")
    d.add_argument("run_dir")
    d.add_argument("--time", type=float, default=None, help="one snapshot (nearest); default all")
    d.add_argument("--out", default=None, help="write the JSON to this file (default: stdout)")
    f = sub.add_parser("fragments", help="fragments of a snapshot: masses, velocities, N(>m) (JSON)")
    f.add_argument("run_dir")
    f.add_argument("--time", type=float, default=None, help="the snapshot nearest T [s]; default the last")
    f.add_argument("--out", default=None, help="write the JSON to this file (default: stdout)")
    f.add_argument("--plot", default=None, help="draw N(>m) log-log to this PNG")
    pf = sub.add_parser("perforation", help="is the rear wall perforated at the run's end (JSON)")
    pf.add_argument("run_dir")
    pf.add_argument("--rear-wall", required=True, metavar="NAME", help="the rear wall's body name")
    pf.add_argument("--out", default=None, help="write the JSON to this file (default: stdout)")
    pf.add_argument("--hole-rule", choices=["failed", "moved"], default="failed",
                    help="failed wall material (damage 1) leaves a hole (default), or only "
                         "wall material that has moved out of the wall's slab does (moved)")
    bl = sub.add_parser("ballistic-limit",
                        help="critical projectile diameter against speed, by bisection over runs")
    bl.add_argument("deck")
    bl.add_argument("--projectile", required=True, metavar="NAME", help="the sphere body to vary")
    bl.add_argument("--rear-wall", required=True, metavar="NAME", help="the body to perforate")
    bl.add_argument("--velocities", required=True, metavar="V1[,V2,...]", help="speeds [m/s]")
    bl.add_argument("--diameters", required=True, metavar="DMIN,DMAX", help="bracket [m]")
    bl.add_argument("--tolerance", type=float, default=0.1,
                    help="stop at (hi - lo) / hi <= this (default 0.1)")
    bl.add_argument("--workers", type=int, default=1, help="runs at once on this machine")
    bl.add_argument("--out", default=None, help="output directory (default runs/<deck stem>_ballistic_limit/)")
    bl.add_argument("--wall-yield", type=float, default=None, metavar="PA",
                    help="the rear wall's yield stress for the JSC equation (default: the deck's)")
    bl.add_argument("--scale-end-time", action="store_true",
                    help="end each run at the deck's end time x (deck speed / V): the same "
                         "distance travelled at every speed")
    bl.add_argument("--hole-rule", choices=["failed", "moved"], default="failed",
                    help="the perforation verdict's hole rule (impactsph perforation --hole-rule)")
    bl.add_argument("--quiet", action="store_true", help="no progress display")
    return p


def _input_error(message: str) -> int:
    print(f"impactsph: {message}", file=sys.stderr)
    return EXIT_INPUT


def _one_line_warnings() -> None:
    """Warnings as one ``impactsph: warning: ...`` line (no source line)."""
    import warnings

    def show(message, category, filename, lineno, file=None, line=None):
        print(f"impactsph: warning: {message}", file=sys.stderr)

    warnings.showwarning = show


def _check_out_dir(out: Path) -> str | None:
    """Why ``out`` cannot hold a run (None if it can); creates nothing."""
    if out.exists() and not out.is_dir():
        return f"--out {out}: exists and is not a directory"
    probe = out
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        return f"--out {out}: {probe} is not a directory"
    if probe.exists() and not os.access(probe, os.W_OK | os.X_OK):
        return f"--out {out}: {probe} is not writable"
    return None


def _run_arguments_error(args) -> str | None:
    if args.max_steps is not None and args.max_steps < 0:
        return f"--max-steps: must be >= 0, got {args.max_steps}"
    if args.end_time is not None and not (math.isfinite(args.end_time) and args.end_time > 0):
        return f"--end-time: must be a finite time > 0 s, got {args.end_time:g}"
    if args.resume is not None:
        from .io.checkpoint import latest_checkpoint

        resume = Path(args.resume)
        if not resume.is_dir():
            return f"--resume {args.resume}: no such run directory"
        if latest_checkpoint(resume) is None:
            return f"--resume {args.resume}: no complete checkpoint in {resume / 'checkpoints'}"
    return None


def cmd_run(args) -> int:
    from . import driver as _driver_signals  # light: flag-setting signal handlers only

    # Signals during the (slow) set-up are recorded and honoured at step 0.
    _driver_signals.clear_pending_signal()
    early = _driver_signals.install_signal_handlers()
    try:
        from .parallel import world_comm

        comm = world_comm()  # None unless started by mpiexec with P > 1 ranks
        if comm is not None:
            from .parallel.cli import run_on_ranks

            return run_on_ranks(comm, lambda: _cmd_run(args, comm))
        return _cmd_run(args)
    finally:
        _driver_signals.restore_signal_handlers(early)


def _cmd_run(args, comm=None) -> int:
    from .deck import DeckError, load_deck

    problem = _run_arguments_error(args)
    if problem:
        return _input_error(problem)
    try:
        deck = load_deck(args.deck)  # deck errors before the compiled modules load
    except DeckError as err:
        if err.file is None:
            err.file = args.deck
        return _input_error(str(err))
    if getattr(args, "backend", None) is not None:
        deck.sph.backend = args.backend
    stem = Path(args.deck).stem
    if args.out is not None:
        out = Path(args.out)
    elif args.resume is not None:
        out = Path(args.resume)
    else:
        out = Path("runs") / stem
    problem = _check_out_dir(out)
    if problem:
        return _input_error(problem)

    from .driver import RunInputError
    from .simulation import COMPLETED, FAILED, Simulation

    try:
        sim = Simulation(deck, out_dir=out, deck_path=args.deck, quiet=args.quiet, comm=comm)
    except DeckError as err:  # geometry errors found while making the particles
        if err.file is None:
            err.file = args.deck
        return _input_error(str(err))
    try:
        summary = sim.run(end_time=args.end_time, max_steps=args.max_steps, resume=args.resume)
    except RunInputError as err:
        return _input_error(str(err))
    if not args.quiet:
        print(f"impactsph: {summary['status']} at t = {summary['time']:.6e} s after "
              f"{summary['steps']} steps ({summary['wall_seconds']:.1f} s); outputs in {sim.out_dir}",
              file=sys.stderr)
    if summary["status"] == COMPLETED:
        return EXIT_OK
    if summary["status"] == FAILED:
        print(f"impactsph: numerical failure: {summary['reason']}", file=sys.stderr)
        return EXIT_NUMERICAL
    return EXIT_INTERRUPTED


def cmd_check(args) -> int:
    import numpy as np
    import tomli_w

    from .deck import DeckError, describe
    from .setup import build_state

    try:
        from .deck import load_deck

        deck = load_deck(args.deck)
        state, _table, _planes, names = build_state(deck)
    except DeckError as err:
        if err.file is None:
            err.file = args.deck
        return _input_error(str(err))
    print(tomli_w.dumps(deck.resolved_dict()))
    print(describe(deck))
    counts = np.bincount(state.body, minlength=len(deck.bodies))
    for ib, body in enumerate(deck.bodies):
        print(f"bodies[{ib}] {body.name!r}: {int(counts[ib])} particles ({body.material})")
    print(f"total: {state.n} particles, dimension {deck.dimension}")
    return EXIT_OK


def cmd_plot(args) -> int:
    from .plot import plot_snapshot

    run_dir = Path(args.run_dir)
    if not (run_dir / "snapshots.pvd").exists():
        return _input_error(f"{run_dir}: not a run directory (no snapshots.pvd)")
    try:
        path = plot_snapshot(run_dir, field=args.field, time=args.time, grid=args.grid,
                             out=args.out, slice_axis=args.slice_axis)
    except (KeyError, ValueError, FileNotFoundError) as err:
        return _input_error(f"plot: {err}")
    print(path)
    return EXIT_OK


def cmd_materials(args) -> int:
    from . import materials

    try:
        print(materials.describe(args.name))
    except KeyError as err:
        return _input_error(str(err).strip("'\""))
    return EXIT_OK


def cmd_debris(args) -> int:
    import json

    from .analysis.debris import analyse_run, write_report

    run_dir = Path(args.run_dir)
    if not (run_dir / "snapshots.pvd").exists():
        return _input_error(f"{run_dir}: not a run directory (no snapshots.pvd)")
    try:
        report = analyse_run(run_dir, time=args.time)
    except (KeyError, ValueError, FileNotFoundError) as err:
        return _input_error(f"debris: {err}")
    if args.out is None:
        print(json.dumps(report, indent=1))
    else:
        print(write_report(report, args.out))
    return EXIT_OK


def _output_file_error(option: str, value: str | None, suffix: str | None = None) -> str | None:
    """Why ``value`` cannot be written as the output file of ``option`` (None if it can)."""
    if value is None:
        return None
    path = Path(value)
    if suffix is not None and path.suffix.lower() != suffix:
        return f"{option} {value}: must end in {suffix}"
    if path.is_dir():
        return f"{option} {value}: is a directory"
    parent = path.parent
    problem = _check_out_dir(parent)
    if problem:  # "--out PARENT: why"
        return f"{option} {value}: directory {parent}: " + problem.split(": ", 1)[1]
    return None


def cmd_fragments(args) -> int:
    import json

    from .analysis.fragments import analyse_run, fragments_figure, write_report

    run_dir = Path(args.run_dir)
    if not (run_dir / "snapshots.pvd").exists():
        return _input_error(f"RUN_DIR {run_dir}: not a run directory (no snapshots.pvd)")
    if args.time is not None and not math.isfinite(args.time):
        return _input_error(f"--time: must be a finite time [s], got {args.time:g}")
    for option, value, suffix in (("--out", args.out, None), ("--plot", args.plot, ".png")):
        problem = _output_file_error(option, value, suffix)
        if problem:
            return _input_error(problem)
    try:
        report = analyse_run(run_dir, time=args.time)
    except (KeyError, ValueError, FileNotFoundError) as err:
        return _input_error(f"fragments: {err}")
    if args.plot is not None:
        fragments_figure(report, args.plot)
    if args.out is None:
        print(json.dumps(report))
    else:
        print(write_report(report, args.out))
    return EXIT_OK


def cmd_perforation(args) -> int:
    import json

    from .shields.perforation import PerforationOptions, analyse_run, write_report

    run_dir = Path(args.run_dir)
    if not (run_dir / "snapshots.pvd").exists():
        return _input_error(f"RUN_DIR {run_dir}: not a run directory (no snapshots.pvd)")
    problem = _output_file_error("--out", args.out)
    if problem:
        return _input_error(problem)
    try:
        report = analyse_run(run_dir, args.rear_wall, PerforationOptions(hole_rule=args.hole_rule))
    except (KeyError, ValueError, FileNotFoundError) as err:
        return _input_error(f"perforation: {str(err).strip(chr(34) + chr(39))}")
    if args.out is None:
        print(json.dumps(report, indent=1))
    else:
        print(write_report(report, args.out))
    return EXIT_OK


def _float_list(option: str, text: str, count: int | None = None) -> list[float]:
    try:
        values = [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise ValueError(f"{option} {text}: not a comma-separated list of numbers") from None
    if not values or (count is not None and len(values) != count):
        want = f"{count} numbers" if count else "at least one number"
        raise ValueError(f"{option} {text}: need {want}")
    if not all(math.isfinite(v) and v > 0.0 for v in values):
        raise ValueError(f"{option} {text}: every value must be finite and > 0")
    return values


def cmd_ballistic_limit(args) -> int:
    from .deck import DeckError
    from .shields import ballistic_limit as bl

    try:
        velocities = _float_list("--velocities", args.velocities)
        dmin, dmax = _float_list("--diameters", args.diameters, 2)
    except ValueError as err:
        return _input_error(str(err))
    if not dmin < dmax:
        return _input_error(f"--diameters {args.diameters}: need DMIN < DMAX")
    if not 0.0 < args.tolerance < 1.0:
        return _input_error(f"--tolerance: must be in (0, 1), got {args.tolerance:g}")
    if args.workers < 1:
        return _input_error(f"--workers: must be >= 1, got {args.workers}")
    if args.wall_yield is not None and not args.wall_yield > 0.0:
        return _input_error(f"--wall-yield: must be > 0 Pa, got {args.wall_yield:g}")
    out = Path(args.out) if args.out else Path("runs") / f"{Path(args.deck).stem}_ballistic_limit"
    problem = _check_out_dir(out)
    if problem:
        return _input_error(problem)
    try:
        deck = bl.load_deck_file(args.deck)
        bl.projectile_geometry(deck, args.projectile)
        bl._body(deck, args.rear_wall, "--rear-wall")
    except FileNotFoundError:
        return _input_error(f"{args.deck}: no such deck file")
    except DeckError as err:
        return _input_error(str(err))
    except bl.SweepInputError as err:
        return _input_error(str(err))

    def sweep(executor) -> int:
        try:
            report = bl.search(deck, args.projectile, args.rear_wall, velocities, (dmin, dmax),
                               out, tolerance=args.tolerance, executor=executor,
                               progress=not args.quiet, wall_yield=args.wall_yield,
                               scale_end_time=args.scale_end_time, hole_rule=args.hole_rule)
        except DeckError as err:  # e.g. a diameter whose sphere the deck cannot hold
            return _input_error(f"ballistic-limit: a run's deck: {err}")
        if not args.quiet:
            for v, d, st, bad in zip(report["velocities"], report["critical_diameter"],
                                     report["status"], report["failed_run"]):
                dc = "-" if d is None else f"{d:.4g} m"
                why = f": {bad} stopped early, wall not perforated" if bad else ""
                print(f"impactsph: v = {v:g} m/s: critical diameter {dc} ({st}{why})", file=sys.stderr)
        print(out / bl.RESULT_JSON)
        return EXIT_OK

    from .parallel import world_comm

    comm = world_comm()
    if comm is not None:  # mpiexec -n P: rank 0 schedules, the others run the cases
        from mpi4py.futures import MPICommExecutor

        with MPICommExecutor(comm, root=0) as executor:
            if executor is None:
                return EXIT_OK
            return sweep(executor)
    pool = bl.process_pool(args.workers)
    try:
        return sweep(pool)
    finally:
        if pool is not None:
            pool.shutdown()


def main(argv=None) -> int:
    _one_line_warnings()
    args = _parser().parse_args(argv)
    handler = {"run": cmd_run, "check": cmd_check, "plot": cmd_plot, "materials": cmd_materials,
               "debris": cmd_debris, "fragments": cmd_fragments,
               "perforation": cmd_perforation, "ballistic-limit": cmd_ballistic_limit}[args.command]
    return handler(args)


if __name__ == "__main__":
    sys.exit(main())
