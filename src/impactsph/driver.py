"""The step loop with its outputs: snapshots, checkpoints, stats, summary,
progress, clean stops (end, --max-steps, failure, interrupt).

Every stop writes a final snapshot, a final checkpoint and ``summary.json``
(INTERFACE.md section 4).  A resumed run continues bit for bit: the
checkpoint holds every particle array (rates and neighbor-list reference
positions included) plus the next time step and the list-build counters, and
the output schedule is a pure function of the deck and the end time.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import signal
import sys
import time as _time
from decimal import Decimal
from pathlib import Path

import numpy as np
import tomli_w

from .io.atomic import TEMP_MARKER, atomic_path, atomic_write_text, is_temp_name
from .io.checkpoint import (
    CHECKPOINT_DIR,
    checkpoint_path,
    latest_checkpoint,
    read_checkpoint,
    write_checkpoint,
)
from .io.stats import StatsWriter
from .io.summary import write_summary
from .io.vtk import PVD_NAME, SNAPSHOT_DIR, PvdCollection, write_grid, write_vtu
from .neighbors import row_length_histogram, row_length_summary
from .runstatus import (
    COMPLETED,
    FAILED,
    INTERRUPTED,
    STATE_NOT_FINITE,
    STATE_OUT_OF_BOUNDS,
    NumericalFailure,
    state_problem,
    threads,
)
from .state import State

STATS_COLUMNS = [
    "step", "time", "dt", "particles", "kinetic_energy", "internal_energy", "total_energy",
    "momentum_x", "momentum_y", "momentum_z", "mass", "chemical_energy_released",
    "candidates_per_particle", "neighbors_per_particle", "neighbors_p99", "neighbors_max",
    "cells", "levels", "ghosts", "neighbor_builds", "wall_seconds",
]

#: Seconds between two progress lines when stderr is not a terminal.
PROGRESS_SECONDS = 5.0
#: Errors inside a step (besides NumericalFailure) that mean the numbers went bad (exit 3).
NUMERICAL_ERRORS = (FloatingPointError, OverflowError, ZeroDivisionError)

_SNAPSHOT_FILE_RE = re.compile(r"^(?:step|grid)_(\d+)(?:_r\d+)?\.(?:vtu|pvtu|npz)$")
_CHECKPOINT_FILE_RE = re.compile(r"^checkpoint_(\d+)\.h5$")


class RunInputError(ValueError):
    """A run that cannot start for a reason the user must fix (exit 2); raised
    before anything is written."""


class ResumeError(RunInputError):
    """``--resume`` points at a checkpoint this deck cannot continue."""


class OutputDirError(RunInputError):
    """The output directory cannot be created or written."""


# ----------------------------------------------------------------- signals
# SIGINT/SIGTERM only set a flag; the loop stops at the next step boundary and
# writes its final outputs.  The command line installs the handlers before the
# (slow) set-up so a signal during set-up is not lost either.
_pending_signal: list[int] = []


def _record_signal(signum, frame) -> None:
    _pending_signal.append(int(signum))


def install_signal_handlers() -> dict:
    """Install the flag-setting handlers; returns the previous ones."""
    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            old[sig] = signal.signal(sig, _record_signal)
        except ValueError:  # not in the main thread: no handlers
            pass
    return old


def _schema_default(path: str):
    """The deck schema's default of a dotted key of a top-level table ("sph.pair_loop"),
    or a sentinel that equals nothing else (list entries, unknown keys, no default)."""
    import pydantic
    import pydantic_core

    from .deck import Deck

    model = Deck
    parts = path.split(".")
    for k, part in enumerate(parts):
        field = getattr(model, "model_fields", {}).get(part)
        if field is None:
            return _NO_DEFAULT
        if k == len(parts) - 1:
            if field.default is pydantic_core.PydanticUndefined:
                return _NO_DEFAULT if field.default_factory is None else field.default_factory()
            return field.default
        model = field.annotation
        if not (isinstance(model, type) and issubclass(model, pydantic.BaseModel)):
            return _NO_DEFAULT
    return _NO_DEFAULT


_NO_DEFAULT = object()


def restore_signal_handlers(old: dict) -> None:
    for sig, handler in old.items():
        with contextlib.suppress(ValueError, TypeError):
            signal.signal(sig, handler)


def pending_signal() -> int | None:
    return _pending_signal[0] if _pending_signal else None


def clear_pending_signal() -> None:
    _pending_signal.clear()


def _signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


# ---------------------------------------------------------------- progress
class Progress:
    """Progress on stderr: a rich bar on a terminal, a line every few seconds otherwise."""

    def __init__(self, end_time: float, quiet: bool, max_steps: int | None = None,
                 time0: float = 0.0, step0: int = 0):
        self.end = end_time
        self.quiet = quiet
        self.max_steps = max_steps
        self.time0 = time0
        self.step0 = step0
        self.last = None
        self.bar = None
        try:
            self.every = float(os.environ.get("IMPACTSPH_PROGRESS_SECONDS", PROGRESS_SECONDS))
        except ValueError:
            self.every = PROGRESS_SECONDS
        if not quiet and sys.stderr.isatty():
            from rich.console import Console
            from rich.progress import BarColumn, TextColumn, TimeRemainingColumn
            from rich.progress import Progress as RichProgress

            self.bar = RichProgress(TextColumn("{task.description}"), BarColumn(),
                                    TextColumn("{task.fields[info]}"), TimeRemainingColumn(),
                                    console=Console(stderr=True), transient=False)
            self.task = self.bar.add_task("impactsph", total=end_time, info="",
                                          completed=min(time0, end_time))
            self.bar.start()

    def eta(self, t: float, step: int, loop_wall: float) -> float:
        """Seconds left: from the simulated time advanced in this run (and from
        the steps left when ``--max-steps`` ends the run sooner)."""
        done = t - self.time0
        est = (self.end - t) / done * loop_wall if done > 0 else float("inf")
        if self.max_steps is not None and step > self.step0:
            est = min(est, (self.max_steps - step) / (step - self.step0) * loop_wall)
        return max(est, 0.0)

    def update(self, t, step, dt, n, rate, loop_wall):
        if self.quiet:
            return
        info = f"t={t:.4e}/{self.end:.4e} s step={step} dt={dt:.3e} N={n} {rate:.3e} p-steps/s"
        if self.bar is not None:
            self.bar.update(self.task, completed=min(t, self.end), info=info)
            return
        now = _time.perf_counter()
        if self.last is None or now - self.last >= self.every:
            self.last = now
            eta = self.eta(t, step, loop_wall)
            eta_text = f"{eta:.0f} s" if np.isfinite(eta) else "?"
            print(f"[impactsph] {info} ETA {eta_text}", file=sys.stderr, flush=True)

    def close(self):
        if self.bar is not None:
            self.bar.stop()
            self.bar = None


# ------------------------------------------------------------ output files
def _remove(path: Path) -> None:
    with contextlib.suppress(FileNotFoundError, IsADirectoryError, PermissionError):
        path.unlink()


def _step_of(name: str, pattern: re.Pattern) -> int | None:
    m = pattern.match(name)
    return int(m.group(1)) if m else None


def _copy_atomic(src: Path, dst: Path) -> None:
    with atomic_path(dst) as tmp:
        shutil.copyfile(src, tmp)


class RunDriver:
    #: On an unexpected exception (a bug) inside the loop, still write the last
    #: good state (snapshot, checkpoint, summary "failed") before re-raising.
    #: A driver whose outputs are collective sets this False (the other ranks
    #: would never join).
    salvage_on_internal_error = True

    def __init__(self, sim, write_outputs: bool = True):
        self.sim = sim
        self.write = write_outputs
        self.out = Path(sim.out_dir)
        self.snap_dir = self.out / SNAPSHOT_DIR
        self.ckpt_dir = self.out / CHECKPOINT_DIR
        self.pvd = None
        self.stats = None
        self.steps_this_run = 0
        self.last_snapshot_step = None
        self.loop_wall = 0.0
        self.dt_next = float("nan")

    # -------------------------------------------------------------- outputs
    @staticmethod
    def _multiples(every: float, end: float) -> list[float]:
        """k * every for k = 1, 2, ... below ``end``, each the double nearest
        the exact decimal product (every = 0.1 gives 0.3, not 0.30000000000000004)."""
        step = Decimal(repr(float(every)))
        out = []
        k = 1
        while True:
            t = float(step * k)
            if not t < end * (1 - 1e-12):
                return out
            out.append(t)
            k += 1

    def _schedule(self, end: float) -> tuple[list[float], list[float]]:
        out = self.sim.deck.output
        events = [float(t) for t in (out.times or []) if t <= end]
        if out.every:
            events += self._multiples(out.every, end)
        events.append(end)
        ck = self._multiples(out.checkpoint_every, end) if out.checkpoint_every else []
        return sorted(set(events)), sorted(set(ck))

    def _prepare_fresh(self) -> None:
        """A new run in a directory that may hold an older run: drop the old
        run's snapshots, checkpoints and summary so nothing stale is mixed in
        (a stale checkpoint would be picked by a later ``--resume``). Only
        files named like our outputs are touched."""
        for directory, pattern in ((self.snap_dir, _SNAPSHOT_FILE_RE), (self.ckpt_dir, _CHECKPOINT_FILE_RE)):
            if directory.is_dir():
                for p in directory.iterdir():
                    if _step_of(p.name, pattern) is not None or is_temp_name(p.name):
                        _remove(p)
        _remove(self.out / "summary.json")

    def _prepare_resume(self, source: Path, step: int, time: float, ckpt: Path) -> None:
        """Resuming at ``step``: drop what a killed run left behind after it
        (temporary files, later snapshots) and, when the outputs go to another
        directory, bring the history along (stats, pvd, snapshots, the
        checkpoint itself)."""
        same = self.out.resolve() == source.resolve()
        if not same:
            RunDriver._prepare_fresh(self)  # the plain file work (a subclass may make the hook collective)
            self.snap_dir.mkdir(parents=True, exist_ok=True)
            if (source / "stats.csv").is_file():
                _copy_atomic(source / "stats.csv", self.out / "stats.csv")
            if (source / PVD_NAME).is_file():
                old = PvdCollection.load(source / PVD_NAME)
                pvd = PvdCollection(self.out / PVD_NAME)
                for t, rel in old.entries:
                    if t <= time and (source / rel).is_file():
                        _copy_atomic(source / rel, self.out / rel)
                        if rel.endswith(".pvtu"):  # an MPI snapshot: its per-rank pieces too
                            for piece in sorted((source / rel).parent.glob(Path(rel).stem + "_r*.vtu")):
                                _copy_atomic(piece, self.out / Path(rel).parent / piece.name)
                        grid = re.sub(r"step_(\d+)\.p?vtu$", r"grid_\1.npz", rel)
                        if grid != rel and (source / grid).is_file():
                            _copy_atomic(source / grid, self.out / grid)
                        pvd.entries.append((t, rel))
                pvd.save()
            _copy_atomic(ckpt, checkpoint_path(self.out, step))
        for directory, pattern in ((self.snap_dir, _SNAPSHOT_FILE_RE), (self.ckpt_dir, _CHECKPOINT_FILE_RE)):
            if not directory.is_dir():
                continue
            for p in directory.iterdir():
                if is_temp_name(p.name):
                    _remove(p)
                elif directory == self.snap_dir:
                    k = _step_of(p.name, pattern)
                    if k is not None and k > step:
                        _remove(p)
        _remove(self.out / "summary.json")

    def write_snapshot(self, s: State) -> None:
        if not self.write:
            return
        t0 = _time.perf_counter()
        name = f"step_{s.step:07d}.vtu"
        fields = self.sim.output_fields(s)
        pts = np.zeros((s.n, 3))
        pts[:, : s.dim] = s.x
        write_vtu(self.snap_dir / name, pts, fields, time=s.time)
        leaves = getattr(self.sim.solver.search, "leaves", None)
        if leaves is not None:
            lo, hi, level = leaves()
            write_grid(self.snap_dir / f"grid_{s.step:07d}.npz", lo, hi, level)
        self.pvd.add(s.time, f"{SNAPSHOT_DIR}/{name}")
        self.last_snapshot_step = s.step
        self.sim.solver.timing.io += _time.perf_counter() - t0

    def _checkpoint_attrs(self, s: State, wall: float) -> dict:
        """The run's scalars stored with a checkpoint (what --resume needs)."""
        solver = self.sim.solver
        return {"time": s.time, "step": s.step, "dim": s.dim, "n": self._n_total(s),
                "builds": solver.builds, "builds_since_sort": solver.builds_since_sort,
                "neighbor_search_state": solver.search_state(),
                "neighbor_skin_state": solver.skin_state(),
                "energy_initial": self.sim.energy_initial,
                "momentum_initial": list(map(float, self.sim.momentum_initial)),
                "mass_initial": self.sim.mass_initial, "wall_seconds": wall,
                "dt_next": self.dt_next, "materials": list(self.sim.material_names),
                "title": self.sim.deck.title or ""}

    def write_checkpoint(self, s: State, wall: float) -> None:
        if not self.write:
            return
        t0 = _time.perf_counter()
        write_checkpoint(checkpoint_path(self.out, s.step), s.arrays, self._checkpoint_attrs(s, wall))
        self.sim.solver.timing.io += _time.perf_counter() - t0

    def neighbor_counts(self) -> dict:
        """Mean, p99 and max list neighbors per particle (``neighbors.row_length_summary``)."""
        return row_length_summary(row_length_histogram(self.sim.solver.nlist))

    def stats_row(self, s: State, dt: float, wall: float) -> dict:
        with np.errstate(all="ignore"):
            c = self.sim.conserved(s)
        nl = self.sim.solver.nlist
        n = max(s.n, 1)
        counts = self.neighbor_counts()
        return {
            "step": s.step, "time": s.time, "dt": dt, "particles": s.n,
            "kinetic_energy": c["kinetic_energy"], "internal_energy": c["internal_energy"],
            "total_energy": c["total_energy"], "momentum_x": c["momentum"][0],
            "momentum_y": c["momentum"][1], "momentum_z": c["momentum"][2], "mass": c["mass"],
            "chemical_energy_released": c.get("chemical_energy_released", 0.0),
            "candidates_per_particle": nl.candidates / n, "neighbors_per_particle": nl.n_pairs_directed / n,
            "neighbors_p99": counts["neighbors_p99"], "neighbors_max": counts["neighbors_max"],
            "cells": nl.cells, "levels": nl.levels, "ghosts": self.sim.solver.ghosts.n_ghost,
            "neighbor_builds": self.sim.solver.builds, "wall_seconds": wall,
        }

    def make_summary(self, s: State, status: str, reason, wall: float) -> dict:
        sim = self.sim
        with np.errstate(all="ignore"):
            c = sim.conserved(s)
        nl = sim.solver.nlist
        n = max(s.n, 1)
        e0 = sim.energy_initial
        e1 = c["total_energy"]
        scale = max(abs(e0), c["kinetic_energy"], 1e-300) if e0 is not None else 1.0
        summary = {
            "status": status, "reason": reason, "steps": s.step, "time": s.time,
            "wall_seconds": wall, "particles": s.n, "ranks": 1, "threads": threads(),
            "particle_steps_per_second": (s.n * self.steps_this_run / self.loop_wall)
            if self.loop_wall > 0 else 0.0,
            "conservation": {
                "mass_relative_change": (c["mass"] - sim.mass_initial) / sim.mass_initial,
                "energy_initial": e0, "energy_final": e1,
                "energy_relative_change": (e1 - e0) / scale if e0 is not None else None,
                "momentum_initial": list(map(float, sim.momentum_initial)),
                "momentum_final": list(map(float, c["momentum"])),
            },
            "neighbor_search": {
                "method": sim.options.search,
                "candidates_per_particle": nl.candidates / n if nl is not None else 0.0,
                "neighbors_per_particle": nl.n_pairs_directed / n if nl is not None else 0.0,
                **{k: v for k, v in self.neighbor_counts().items() if k != "neighbors_mean"},
                "cells": nl.cells if nl is not None else 0,
                "levels": nl.levels if nl is not None else 0,
                "builds": sim.solver.builds,
                "skin": float(sim.solver.skin),  # the adaptive Verlet skin at the end
                **({"builds_by_method": st["builds"], "method_last": st["last"],
                    "method_switches": st["switches"]}
                   if (st := sim.solver.search_state()) is not None else {}),
            },
            "timing": {
                "neighbor_search_seconds": sim.solver.timing.neighbors,
                "physics_seconds": sim.solver.timing.physics,
                "io_seconds": sim.solver.timing.io,
            },
            "steps_this_run": self.steps_this_run,
        }
        if "chemical_energy_released" in c:
            summary["conservation"]["chemical_energy_released"] = c["chemical_energy_released"]
        return summary

    # ------------------------------------------- hooks (parallel/driver.py)
    def _n_total(self, state: State | None = None) -> int:
        """Particles in the whole run (all ranks)."""
        return (state if state is not None else self.sim.state).n

    def _poll_signal(self) -> None:
        """Move a pending SIGINT/SIGTERM into ``sim._stop_signal``."""
        if self.sim._stop_signal is None and pending_signal() is not None:
            self.sim._stop_signal = pending_signal()

    def _check_state(self, new: State) -> None:
        """Raise NumericalFailure if the new state is unusable."""
        sim = self.sim
        check = getattr(sim.solver, "check_state", None)  # the CUDA solver's, on the device
        if check is not None:
            problem = check(new, sim._center, sim._bound)
            if problem:
                raise NumericalFailure(problem)
            return
        problem = state_problem(new, sim._center, sim._bound)
        if problem == STATE_NOT_FINITE:
            raise NumericalFailure("NaN or Inf in the particle state")
        if problem == STATE_OUT_OF_BOUNDS:
            raise NumericalFailure("particles left every bound of the domain")

    def _open_outputs(self, state: State, resume) -> None:
        """Directories, the resolved deck, the .pvd and stats.csv (continued on resume)."""
        self.snap_dir.mkdir(parents=True, exist_ok=True)
        self.ckpt_dir.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.out / "deck.resolved.toml", tomli_w.dumps(self.sim.deck.resolved_dict()))
        pvd_path = self.out / PVD_NAME
        if resume is not None:
            self.pvd = PvdCollection.load(pvd_path)
            self.pvd.truncate_after(state.time)
        else:
            self.pvd = PvdCollection(pvd_path)
        self.stats = StatsWriter(self.out / "stats.csv", STATS_COLUMNS,
                                 resume_step=state.step if resume is not None else None)

    def _write_summary(self, summary: dict) -> None:
        write_summary(self.out / "summary.json", summary)

    # ---------------------------------------------------------------- start
    def _load_resume(self, resume: Path):
        """(state, attrs, checkpoint path) of the newest complete checkpoint,
        checked against this deck (ResumeError if it cannot be continued)."""
        ck = latest_checkpoint(resume)
        if ck is None:
            raise ResumeError(f"--resume {resume}: no checkpoint found in {resume / CHECKPOINT_DIR}")
        try:
            arrays, attrs = read_checkpoint(ck)
        except (OSError, KeyError, ValueError) as err:
            raise ResumeError(f"--resume {resume}: cannot read {ck}: {err}") from None
        sim = self.sim
        dim = int(attrs.get("dim", -1))
        n = int(np.asarray(arrays["mass"]).shape[0]) if "mass" in arrays else -1
        n_deck = self._n_total()
        if dim != sim.deck.dimension or n != n_deck:
            raise ResumeError(
                f"--resume {resume}: {ck.name} holds {n} particles in dimension {dim}; "
                f"the deck makes {n_deck} in dimension {sim.deck.dimension} (another deck?)")
        if "damage" not in arrays and "mass" in arrays:  # checkpoints from before tensile failure
            arrays["damage"] = np.zeros_like(np.asarray(arrays["mass"], float))
        missing = [k for k in sim.state.arrays if k not in arrays]
        if missing:
            raise ResumeError(f"--resume {resume}: {ck.name} lacks the arrays {missing}")
        names = attrs.get("materials")
        if names is not None and list(names) != list(sim.material_names):
            raise ResumeError(f"--resume {resume}: {ck.name} was written with materials {names}; "
                              f"the deck has {list(sim.material_names)}")
        self._warn_if_deck_changed(resume)
        state = State(dim, dict(arrays), float(attrs["time"]), int(attrs["step"]))
        return state, attrs, ck

    def _warn_if_deck_changed(self, resume: Path) -> None:
        """One warning line naming the keys (outside [output], time.end and
        the title) where this deck differs from the resumed run's resolved deck."""
        import tomllib
        import warnings

        try:
            old = tomllib.loads((resume / "deck.resolved.toml").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return
        new = tomllib.loads(tomli_w.dumps(self.sim.deck.resolved_dict()))

        def flat(d, prefix=""):
            out = {}
            if isinstance(d, dict):
                for k, v in d.items():
                    out.update(flat(v, f"{prefix}.{k}" if prefix else str(k)))
            elif isinstance(d, list) and any(isinstance(v, dict) for v in d):
                for i, v in enumerate(d):
                    out.update(flat(v, f"{prefix}[{i}]"))
            else:
                out[prefix] = d
            return out

        a, b = flat(old), flat(new)
        ignored = ("output", "time.end", "title")
        changed = sorted(k for k in set(a) | set(b)
                         if a.get(k) != b.get(k) and not any(k == i or k.startswith(i + ".") for i in ignored)
                         # a key newer than the resumed run, at its default: the old run's behaviour
                         and not (k not in a and b.get(k) == _schema_default(k)))
        if changed:
            more = f" (+{len(changed) - 6} more)" if len(changed) > 6 else ""
            warnings.warn(f"--resume {resume}: the deck differs from the run's deck.resolved.toml in "
                          f"{', '.join(changed[:6])}{more}; continuing with the new values",
                          stacklevel=2)

    # ----------------------------------------------------------------- loop
    def run(self, end_time=None, max_steps=None, resume=None) -> dict:
        sim = self.sim
        solver = sim.solver
        end = float(end_time) if end_time is not None else float(sim.deck.time.end)
        events, ck_events = self._schedule(end)
        t_wall0 = _time.perf_counter()
        self.loop_wall = 0.0
        sim._stop_signal = None
        if resume is not None:
            resume = Path(resume)
            state, attrs, ck = self._load_resume(resume)  # before anything is written
        if self.write:
            try:
                self.out.mkdir(parents=True, exist_ok=True)
                probe = self.out / f".write-test{TEMP_MARKER}{os.getpid()}"
                probe.write_bytes(b"")
                probe.unlink()
            except OSError as err:
                raise OutputDirError(f"output directory {self.out}: cannot write there: "
                                     f"{err.strerror or err}") from None
        old_handlers = install_signal_handlers()
        try:
            if resume is not None:
                sim.state = state
                solver.set_skin_state(attrs.get("neighbor_skin_state"))  # the restored list's skin
                solver.restore(state, int(attrs["builds"]), int(attrs["builds_since_sort"]),
                               attrs.get("neighbor_search_state"))
                sim.energy_initial = attrs["energy_initial"]
                sim.momentum_initial = np.asarray(attrs["momentum_initial"], dtype=float)
                sim.mass_initial = attrs["mass_initial"]
                sim.wall_before = float(attrs["wall_seconds"])
                self.dt_next = float(attrs["dt_next"])
            else:
                state = sim.state
                self.dt_next = solver.initialize(state)
                with np.errstate(all="ignore"):
                    c = sim.conserved(state)
                sim.energy_initial = c["total_energy"]
                sim.momentum_initial = c["momentum"].copy()
            if self.write:
                if resume is not None:
                    self._prepare_resume(resume, state.step, state.time, ck)
                else:
                    self._prepare_fresh()
                self._open_outputs(state, resume)
                if resume is None:
                    self.write_snapshot(state)
                    self.stats.write(self.stats_row(state, 0.0, 0.0))
            # the loop takes the state from sim.state: a local here would keep the first
            # state's arrays (every field a step replaces, ~0.3 KiB a particle in 3D with
            # strength) alive for the whole run
            sim.state = state
            del state
            return self._loop(end, events, ck_events, max_steps, t_wall0)
        finally:
            restore_signal_handlers(old_handlers)
            clear_pending_signal()
            if self.stats is not None:
                self.stats.close()

    def _loop(self, end, events, ck_events, max_steps, t_wall0) -> dict:
        """Step from ``sim.state`` to the end; only this frame holds the current state
        (and, during a step, the one before it)."""
        numerical_errors = (NumericalFailure,) + NUMERICAL_ERRORS
        sim = self.sim
        state = sim.state
        solver = sim.solver
        stats_every = max(int(getattr(sim.deck.output, "stats_every", 1) or 1), 1)
        progress = Progress(end, sim.quiet, max_steps, state.time, state.step)
        status, reason = COMPLETED, None
        dt_min = float(getattr(sim.deck.time, "dt_min", 1e-15) or 1e-15)
        next_event = 0
        while next_event < len(events) and events[next_event] <= state.time * (1 + 1e-12):
            next_event += 1
        next_ck = 0
        while next_ck < len(ck_events) and ck_events[next_ck] <= state.time * (1 + 1e-12):
            next_ck += 1
        internal_error = None
        loop_t0 = _time.perf_counter()
        try:
            while True:
                self._poll_signal()
                if sim._stop_signal is not None:
                    status = INTERRUPTED
                    reason = f"interrupted by {_signal_name(sim._stop_signal)} at step {state.step}"
                    break
                if max_steps is not None and state.step >= max_steps:
                    break
                if next_event >= len(events):
                    break
                dt = self.dt_next
                if not np.isfinite(dt) or dt < dt_min:
                    status = FAILED
                    reason = (f"time step {dt:.3e} s below its floor time.dt_min = {dt_min:.3e} s "
                              f"at step {state.step}, t = {state.time:.6e} s")
                    break
                target = events[next_event]
                if next_ck < len(ck_events):
                    target = min(target, ck_events[next_ck])
                remaining = target - state.time
                land = False
                if dt >= remaining * (1 - 1e-9):
                    dt, land = remaining, True
                elif 2.0 * dt > remaining:
                    dt = 0.5 * remaining
                try:
                    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                        new = solver.step(state, dt)
                    if land:
                        new.time = target
                    self._check_state(new)
                except numerical_errors as err:
                    status = FAILED
                    text = str(err) if isinstance(err, NumericalFailure) else f"{type(err).__name__}: {err}"
                    reason = f"{text} at step {state.step + 1}, t = {state.time:.6e} s"
                    break
                state = new
                sim.state = state
                solver.maybe_resort(state)
                self.dt_next = solver.stable_dt(state)
                self.steps_this_run += 1
                wall = sim.wall_before + _time.perf_counter() - t_wall0
                self.loop_wall = _time.perf_counter() - loop_t0
                if self.write and state.step % stats_every == 0:
                    self.stats.write(self.stats_row(state, dt, wall))
                hit_event = next_event < len(events) and state.time >= events[next_event] * (1 - 1e-12)
                if hit_event:
                    next_event += 1
                    if next_event < len(events):  # the final snapshot is written below
                        self.write_snapshot(state)
                if next_ck < len(ck_events) and state.time >= ck_events[next_ck] * (1 - 1e-12):
                    next_ck += 1
                    self.write_checkpoint(state, wall)
                n_all = self._n_total(state)
                rate = n_all * self.steps_this_run / max(self.loop_wall, 1e-9)
                progress.update(state.time, state.step, dt, n_all, rate, self.loop_wall)
        except Exception as err:  # a bug: still leave the last good state behind, then re-raise
            if not self.salvage_on_internal_error:
                raise
            status, reason = FAILED, f"internal error: {type(err).__name__}: {err}"
            internal_error = err
        finally:
            progress.close()
        self.loop_wall = _time.perf_counter() - loop_t0
        wall = sim.wall_before + _time.perf_counter() - t_wall0
        if self.write:
            if self.last_snapshot_step != state.step:
                self.write_snapshot(state)
            self.write_checkpoint(state, wall)
            if state.step % stats_every != 0:
                self.stats.write(self.stats_row(state, self.dt_next, wall))
        summary = self.make_summary(state, status, reason, wall)
        if self.write:
            self._write_summary(summary)
        sim.summary = summary
        sim.status = status
        if internal_error is not None:
            raise internal_error
        return summary

