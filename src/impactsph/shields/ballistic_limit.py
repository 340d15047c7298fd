"""Ballistic-limit search over runs (``impactsph ballistic-limit``, INTERFACE.md sec. 7).

For each speed V: bisection on the diameter d of the projectile body's sphere
between DMIN and DMAX until (hi - lo) / hi <= tolerance, each candidate an
ordinary run directory ``DIR/v{V}_d{D}/`` (its deck as ``deck.toml``; with
``scale_end_time`` its end time is the deck's times deck speed / V) judged by
:mod:`impactsph.shields.perforation` on its last snapshot.  The bracket ends
are run first: if DMIN already perforates, or DMAX does not, that is reported
(status ``dmin_perforates`` / ``dmax_holds``, critical diameter null) and no
bisection is done.  The critical diameter is the final bracket's midpoint.

The projectile: its sphere's point nearest the target (the closest point of
the nearest other body's shape) stays where the deck has it, the centre moves
so that the sphere of diameter d still touches that point; the velocity is V
along the deck velocity's direction.  Everything else is the deck's.

A run that stopped before its end (status other than ``completed``: a blow-up,
a time step below its floor) gives a verdict only when the wall is already
perforated at its last good state (a hole does not close); otherwise its speed
stops with status ``run_failed`` (critical diameter null, the run named in
``failed_run``) instead of counting a wall the debris had not yet reached as
held.

Reuse: a run directory whose ``deck.toml`` is the same text and whose
``summary.json`` says ``completed`` is not run again (its verdict is read from
its ``perforation.json``, or recomputed).

Scale-out: ``workers`` > 1 runs that many at once in a process pool
(concurrent.futures, spawned processes); under ``mpiexec -n P`` the runs are
farmed out over the ranks with mpi4py.futures (rank 0 schedules).  The
sequence of runs of each speed depends only on the verdicts, so the result
is the same for any number of workers.

Writes ``DIR/ballistic_limit.json`` and ``DIR/ballistic_limit.png``; when the
deck is a Whipple shield (a bumper plate and the rear wall, parallel, the
bumper in front) the JSC Whipple equation (:mod:`.jsc_whipple`) is computed
beside the runs and drawn on the picture.
"""

from __future__ import annotations

import copy
import json
import math
import os
import time
import tomllib
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.geometry import _pad3, _plate_faces, _shape_center
from .jsc_whipple import WhippleShield, validity

RESULT_JSON = "ballistic_limit.json"
RESULT_PNG = "ballistic_limit.png"


class SweepInputError(ValueError):
    """A bad argument or deck for the sweep (the CLI exits 2)."""


# -------------------------------------------------------------------- the decks


def _body_names(deck: dict) -> list[str]:
    return [b.get("name", f"body{i}") for i, b in enumerate(deck.get("bodies") or [])]


def _body(deck: dict, name: str, option: str) -> int:
    names = _body_names(deck)
    if name not in names:
        raise SweepInputError(f"{option} {name}: no such body; bodies: {', '.join(names)}")
    return names.index(name)


def _nearest_point(shape: dict, p: np.ndarray) -> np.ndarray:
    """The point of a shape (box, sphere, cylinder; solid) nearest to p (3,)."""
    t = shape["type"]
    if t == "box":
        return np.clip(p, _pad3(shape["min"]), _pad3(shape["max"]))
    if t == "sphere":
        c = _pad3(shape["center"])
        d = p - c
        r = float(np.linalg.norm(d))
        return p.copy() if r <= shape["radius"] else c + d * (shape["radius"] / r)
    axis = _pad3(shape["axis"])
    axis /= np.linalg.norm(axis)
    b = _pad3(shape["base_center"])
    d = p - b
    along = float(np.clip(d @ axis, 0.0, float(shape["length"])))
    radial = d - (d @ axis) * axis
    rr = float(np.linalg.norm(radial))
    if rr > shape["radius"]:
        radial *= shape["radius"] / rr
    return b + along * axis + radial


def projectile_geometry(deck: dict, projectile: str) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """(front point p, unit vector e from the centre to p, deck radius, unit
    velocity direction u) of the projectile sphere of a deck dict."""
    ip = _body(deck, projectile, "--projectile")
    body = deck["bodies"][ip]
    shape = body["shape"]
    if shape.get("type") != "sphere":
        raise SweepInputError(f"--projectile {projectile}: its shape must be a sphere, "
                              f"got {shape.get('type')!r}")
    vel = _pad3(body.get("velocity") or [0.0])
    if not np.linalg.norm(vel) > 0.0:
        raise SweepInputError(f"--projectile {projectile}: the deck gives it no velocity "
                              "(its direction is the shot's)")
    c = _pad3(shape["center"])
    r0 = float(shape["radius"])
    best = None
    for i, b in enumerate(deck["bodies"]):
        if i == ip:
            continue
        q = _nearest_point(b["shape"], c)
        dist = float(np.linalg.norm(q - c))
        if best is None or dist < best[0]:
            best = (dist, q)
    if best is None or best[0] <= 0.0:
        e = vel / np.linalg.norm(vel)  # no target (or inside one): the leading point
    else:
        e = (best[1] - c) / best[0]
    return c + r0 * e, e, r0, vel / np.linalg.norm(vel)


def case_deck(deck: dict, projectile: str, velocity: float, diameter: float,
              scale_end_time: bool = False) -> dict:
    """The deck (raw dict) with the projectile's sphere of ``diameter`` [m] (its
    point nearest the target fixed) and speed ``velocity`` [m/s] along the deck's
    velocity direction.  ``scale_end_time``: the deck's ``time.end`` times (the
    deck's projectile speed / ``velocity``), so that every speed runs for the same
    distance travelled (the debris of a slow shot reaches the rear wall later)."""
    p, e, _r0, u = projectile_geometry(deck, projectile)
    out = copy.deepcopy(deck)
    if scale_end_time:
        v0 = float(np.linalg.norm(_pad3(deck["bodies"][_body(deck, projectile,
                                                              "--projectile")]["velocity"])))
        if v0 != velocity:
            out["time"]["end"] = float(deck["time"]["end"]) * v0 / velocity
    body = out["bodies"][_body(out, projectile, "--projectile")]
    dim = len(body["shape"]["center"])
    r = 0.5 * diameter
    center = p - r * e
    body["shape"]["center"] = [float(t) for t in center[:dim]]
    body["shape"]["radius"] = float(r)
    body["velocity"] = [float(t) for t in (velocity * u)[:dim]]
    return out


def run_name(velocity: float, diameter: float) -> str:
    """``v{V}_d{D}``: speed [m/s] and diameter [m] as short decimals."""
    return f"v{velocity:.6g}_d{diameter:.6g}"


# -------------------------------------------------------------------- one run


def _simulate(deck_path: Path, run_dir: Path) -> dict:
    """Run the deck serially into run_dir (the machinery of ``impactsph run``)."""
    from ..deck import load_deck
    from ..simulation import Simulation

    sim = Simulation(load_deck(deck_path), out_dir=run_dir, deck_path=deck_path, quiet=True)
    return sim.run()


def _judge(run_dir: Path, rear_wall: str, hole_rule: str = "failed") -> dict:
    from .perforation import PerforationOptions, analyse_run, write_report

    rep = analyse_run(run_dir, rear_wall, PerforationOptions(hole_rule=hole_rule))
    write_report(rep, run_dir / "perforation.json")
    return rep


def _finished(run_dir: Path, deck_text: str) -> bool:
    try:
        same = (run_dir / "deck.toml").read_text() == deck_text
        status = json.loads((run_dir / "summary.json").read_text()).get("status")
    except (OSError, ValueError):
        return False
    return same and status == "completed"


def run_case(task: dict) -> dict:
    """One run of the sweep: task {"deck_text", "run_dir", "rear_wall", "velocity",
    "diameter"}; returns {"velocity", "diameter", "perforated", "run_dir",
    "reused", "status", "hole_diameter", "detached_spall_mass", "reason"}."""
    run_dir = Path(task["run_dir"])
    text = task["deck_text"]
    rule = task.get("hole_rule", "failed")
    reused = _finished(run_dir, text)
    if reused:
        status = "completed"
        try:
            rep = json.loads((run_dir / "perforation.json").read_text())
            if rep.get("options", {}).get("hole_rule", "failed") != rule:
                rep = _judge(run_dir, task["rear_wall"], rule)  # judged under another rule
        except (OSError, ValueError):
            rep = _judge(run_dir, task["rear_wall"], rule)
    else:
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "summary.json").unlink(missing_ok=True)
        from ..io.atomic import atomic_write_text

        atomic_write_text(run_dir / "deck.toml", text)
        summary = _simulate(run_dir / "deck.toml", run_dir)
        status = summary.get("status")
        rep = _judge(run_dir, task["rear_wall"], rule)
    return {"velocity": task["velocity"], "diameter": task["diameter"],
            "perforated": bool(rep["perforated"]), "run_dir": str(run_dir), "reused": reused,
            "status": status, "hole_diameter": rep.get("hole_diameter"),
            "detached_spall_mass": rep.get("detached_spall_mass"), "reason": rep.get("reason")}


# ------------------------------------------------------------------ the search


@dataclass
class _Search:
    """The bisection of one speed: the two ends first, then midpoints."""

    velocity: float
    dmin: float
    dmax: float
    tolerance: float
    lo: float = 0.0
    hi: float = 0.0
    verdicts: dict[float, bool] = field(default_factory=dict)
    status: str = "running"
    failed_run: str | None = None

    def __post_init__(self):
        self.lo, self.hi = self.dmin, self.dmax

    def next_diameters(self) -> list[float]:
        """Diameters to run now (none while waiting or when done)."""
        if self.status != "running":
            return []
        if not self.verdicts:
            return [self.dmin, self.dmax]
        if len(self.verdicts) < 2:
            return []  # the other end is still running
        if (self.hi - self.lo) / self.hi <= self.tolerance:
            self.status = "converged"
            return []
        return [0.5 * (self.lo + self.hi)]

    def record(self, d: float, perforated: bool) -> None:
        ends = len(self.verdicts) < 2
        self.verdicts[d] = perforated
        if ends:
            if len(self.verdicts) == 2:
                if self.verdicts[self.dmin]:
                    self.status = "dmin_perforates"
                elif not self.verdicts[self.dmax]:
                    self.status = "dmax_holds"
            return
        if perforated:
            self.hi = d
        else:
            self.lo = d

    def fail(self, run_dir: str) -> None:
        """A run without a verdict (stopped early, wall not perforated): stop this speed."""
        self.status = "run_failed"
        self.failed_run = run_dir

    @property
    def bracket(self) -> list[float | None]:
        if self.status == "dmin_perforates":
            return [None, self.dmin]
        if self.status == "dmax_holds":
            return [self.dmax, None]
        return [self.lo, self.hi]

    @property
    def critical(self) -> float | None:
        return 0.5 * (self.lo + self.hi) if self.status == "converged" else None


class _InlineExecutor:
    """Runs each task at submission, in this process (workers = 1)."""

    def submit(self, fn, *args):
        f: Future = Future()
        try:
            f.set_result(fn(*args))
        except BaseException as exc:  # noqa: BLE001 - handed to the caller like a pool would
            f.set_exception(exc)
        return f


def _estimated_runs(dmin: float, dmax: float, tol: float) -> int:
    steps = 0
    lo, hi = dmin, dmax
    while (hi - lo) / hi > tol and steps < 60:
        hi = 0.5 * (lo + hi)  # the slowest case: the bracket's top comes down
        steps += 1
    return 2 + steps


def search(deck: dict, projectile: str, rear_wall: str, velocities: list[float],
           diameters: tuple[float, float], out_dir: str | os.PathLike, tolerance: float = 0.1,
           executor=None, runner: Callable[[dict], dict] | None = None,
           progress: bool = False, wall_yield: float | None = None,
           scale_end_time: bool = False, hole_rule: str = "failed") -> dict[str, Any]:
    """The ballistic-limit sweep (module docstring) of a raw deck dict; returns the
    JSON-ready report and writes it with the picture into ``out_dir``.
    ``scale_end_time``: see :func:`case_deck`; ``hole_rule``: the perforation
    verdict's (``PerforationOptions.hole_rule``)."""
    import tomli_w

    t0 = time.perf_counter()
    runner = runner or run_case
    dmin, dmax = float(diameters[0]), float(diameters[1])
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ex = executor or _InlineExecutor()
    searches = [_Search(float(v), dmin, dmax, tolerance) for v in velocities]
    runs: list[dict] = []
    pending: dict[Future, tuple[int, float]] = {}
    bar = _Progress(searches, _estimated_runs(dmin, dmax, tolerance)) if progress else None

    def submit(k: int) -> None:
        s = searches[k]
        for d in s.next_diameters():
            text = tomli_w.dumps(case_deck(deck, projectile, s.velocity, d,
                                           scale_end_time=scale_end_time))
            task = {"deck_text": text, "run_dir": str(out / run_name(s.velocity, d)),
                    "rear_wall": rear_wall, "velocity": s.velocity, "diameter": d,
                    "hole_rule": hole_rule}
            pending[ex.submit(runner, task)] = (k, d)

    try:
        for k in range(len(searches)):
            submit(k)
        while pending:
            done, _ = wait(list(pending), return_when=FIRST_COMPLETED)
            for f in sorted(done, key=lambda f: pending[f]):
                k, d = pending.pop(f)
                res = f.result()
                runs.append(res)
                s = searches[k]
                if s.status == "running":  # (a speed stopped by a failed run ignores the rest)
                    if res.get("status") != "completed" and not res["perforated"]:
                        s.fail(res["run_dir"])  # no verdict: the debris may not have arrived
                    else:
                        s.record(d, res["perforated"])
                        submit(k)  # (sets the status when this speed is done)
                if bar:
                    bar.update(k, res)
    finally:
        if bar:
            bar.stop()
    runs.sort(key=lambda r: (r["velocity"], r["diameter"]))
    report: dict[str, Any] = {
        "velocities": [s.velocity for s in searches],
        "critical_diameter": [s.critical for s in searches],
        "brackets": [s.bracket for s in searches],
        "runs": runs,
        "status": [s.status for s in searches],
        "failed_run": [s.failed_run for s in searches],
        "tolerance": tolerance,
        "diameters": [dmin, dmax],
        "projectile": projectile,
        "rear_wall": rear_wall,
        "hole_rule": hole_rule,
        "run_count": len(runs),
        "reused_runs": sum(1 for r in runs if r.get("reused")),
        "scale_end_time": scale_end_time,
        "wall_seconds": time.perf_counter() - t0,
    }
    report["whipple"] = whipple_report(deck, projectile, rear_wall, report["velocities"],
                                       wall_yield=wall_yield)
    from ..io.atomic import atomic_write_text

    atomic_write_text(out / RESULT_JSON, json.dumps(report, indent=1) + "\n")
    figure(report, out / RESULT_PNG)
    return report


class _Progress:
    """A rich progress display of the sweep on stderr: one line per speed."""

    def __init__(self, searches: list[_Search], per_speed: int):
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
        )

        self.progress = Progress(TextColumn("{task.description}"), BarColumn(),
                                 MofNCompleteColumn(), TimeElapsedColumn(),
                                 console=Console(stderr=True))
        self.tasks = [self.progress.add_task(self._text(s, None), total=per_speed)
                      for s in searches]
        self.searches = searches
        self.progress.start()

    @staticmethod
    def _text(s: _Search, last: dict | None) -> str:
        br = s.bracket
        fmt = "  ?  " if not s.verdicts else "[" + ", ".join(
            "-" if b is None else f"{1e3 * b:.3g}" for b in br) + "] mm"
        tail = "" if last is None else (f"  last d = {1e3 * last['diameter']:.3g} mm: "
                                        + ("perforated" if last["perforated"] else "held"))
        return f"v = {s.velocity:g} m/s {fmt} {s.status}{tail}"

    def update(self, k: int, res: dict) -> None:
        s = self.searches[k]
        done = len(s.verdicts)
        total = done if s.status != "running" else max(done + 1, self.progress.tasks[k].total)
        self.progress.update(self.tasks[k], completed=done, total=total,
                             description=self._text(s, res))

    def stop(self) -> None:
        self.progress.stop()


# ------------------------------------------------------------------- Whipple


def whipple_shield(deck: dict, projectile: str, rear_wall: str,
                   wall_yield: float | None = None) -> tuple[WhippleShield, float] | None:
    """(shield, obliquity theta [rad]) when the deck is a Whipple shield: besides the
    projectile and the rear wall exactly one plate body (box or cylinder), parallel
    to the rear wall and in front of it; None otherwise (or without a rear-wall
    yield stress: von_mises yield_stress or johnson_cook A, or ``wall_yield`` [Pa])."""
    from ..deck import load_deck

    try:
        resolved = load_deck(deck).resolved_dict()
    except Exception:  # noqa: BLE001 - e.g. an r-z deck this version refuses: use the raw one
        resolved = deck
    bodies = resolved["bodies"]
    names = _body_names(resolved)
    ip, iw = names.index(projectile), names.index(rear_wall)
    plates = [i for i, b in enumerate(bodies) if i not in (ip, iw)
              and b["shape"]["type"] in ("box", "cylinder")]
    if len(plates) != 1:
        return None
    ib = plates[0]
    c = _shape_center(bodies[ip]["shape"])
    try:
        nb, fb, rb = _plate_faces(bodies[ib]["shape"], c)
        nw, fw, rw = _plate_faces(bodies[iw]["shape"], c)
    except ValueError:
        return None
    if abs(float(nb @ nw) - 1.0) > 1e-9 or fw < rb:
        return None
    mats = resolved.get("materials") or {}

    def material(i):
        from .. import materials as lib

        name = bodies[i]["material"]
        if name in mats:
            m = mats[name]
            if isinstance(m, dict) and "base" in m:  # a raw (unresolved) deck's table
                from ..deck import _apply_base

                m = _apply_base(name, m)
            return m
        try:
            return lib.get_material(name)
        except Exception:  # noqa: BLE001
            return {}

    mw = material(iw)
    sigma = wall_yield
    if sigma is None:
        st = mw.get("strength") or {}
        st = st if isinstance(st, dict) else {}
        sigma = st.get("yield_stress", st.get("A"))
    rho_p, rho_b = material(ip).get("density"), material(ib).get("density")
    if not (sigma and rho_p and rho_b):
        return None
    u = _pad3(bodies[ip]["velocity"])
    theta = math.acos(float(np.clip(u @ nw / np.linalg.norm(u), -1.0, 1.0)))
    shield = WhippleShield(t_b=float(rb - fb), t_w=float(rw - fw), standoff=float(fw - rb),
                           rho_p=float(rho_p), rho_b=float(rho_b), sigma_yield=float(sigma))
    return shield, theta


def whipple_report(deck: dict, projectile: str, rear_wall: str, velocities: list[float],
                   wall_yield: float | None = None) -> dict | None:
    got = whipple_shield(deck, projectile, rear_wall, wall_yield)
    if got is None:
        return None
    shield, theta = got
    dc = [float(shield.critical_diameter(v, theta)) for v in velocities]
    planar = int(deck.get("dimension", 3)) == 2 and deck.get("geometry") != "axisymmetric"
    note = ("planar 2D deck: its projectile is a cylinder, not a sphere; the JSC curve is for "
            "reference only") if planar else None
    return {"shield": shield.to_json(), "theta_deg": math.degrees(theta), "comparable": not planar,
            "note": note,
            "jsc_critical_diameter": dc,
            "validity": [validity(d, shield.t_b, shield.standoff) for d in dc],
            "equation": "JSC Whipple (Christiansen 1993 eqs. 9-11; NASA/TM-2009-214789 eqs. 43-46)"}


# ------------------------------------------------------------------- picture


def run_kind(run: dict) -> str:
    """How the figure draws a run of the sweep: "perforated", "held" (completed, not
    perforated) or "stopped" (stopped early without a hole: no verdict)."""
    if run["perforated"]:
        return "perforated"
    return "held" if run.get("status", "completed") == "completed" else "stopped"


def figure(report: dict, path: str | os.PathLike, dpi: int = 150) -> Path:
    """The critical-diameter curve, the runs (perforated / held / stopped early without a
    verdict, which stops its speed: ``_Search.fail``) and the JSC Whipple equation
    beside them when the deck is a Whipple shield (PNG)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from ..io.atomic import atomic_path

    fig = Figure(figsize=(6.0, 4.2), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    runs = report["runs"]
    for which, kw in (("perforated", dict(marker="x", color="tab:red", label="run: perforated")),
                      ("held", dict(marker="o", mfc="none", color="tab:blue", label="run: held")),
                      ("stopped", dict(marker="s", mfc="none", color="0.3",
                                       label="run: stopped early, no verdict"))):
        pts = [(r["velocity"] / 1e3, r["diameter"] * 1e3) for r in runs if run_kind(r) == which]
        if pts:
            a = np.asarray(pts)
            ax.plot(a[:, 0], a[:, 1], ls="none", ms=6, **kw)
    v = np.asarray(report["velocities"], float) / 1e3
    dc = np.asarray([np.nan if d is None else d for d in report["critical_diameter"]]) * 1e3
    if np.isfinite(dc).any():
        ax.plot(v, dc, "ks-", lw=1.5, ms=4, label="SPH critical diameter")
    w = report.get("whipple")
    if w:
        from .jsc_whipple import WhippleShield as _W

        sh = _W(**w["shield"])
        vmax = max(1.3 * float(v.max()) if v.size else 10.0, 8.0)
        vv = np.linspace(0.5, vmax, 300)
        dd = sh.critical_diameter(vv * 1e3, math.radians(w["theta_deg"])) * 1e3
        ax.plot(vv, dd, "k--", lw=1.0, label=f"JSC Whipple ({w['theta_deg']:.0f} deg)"
                + ("" if w.get("comparable", True) else ", planar 2D: reference only"))
        ax.fill_between(vv, 0.7 * dd, 1.3 * dd, color="0.5", alpha=0.15, lw=0,
                        label="JSC +-30 %")
    ax.set_xlabel("projectile speed [km/s]")
    ax.set_ylabel("projectile diameter [mm]")
    ax.set_ylim(bottom=0.0)
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.legend(fontsize=8)
    ax.set_title(f"ballistic limit: {report['projectile']} on {report['rear_wall']} "
                 f"(tolerance {report['tolerance']:g})", fontsize=9)
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
    return path


# ----------------------------------------------------------------- executors


def _init_worker(threads: int) -> None:
    import numba

    numba.set_num_threads(threads)


def process_pool(workers: int):
    """A process pool of ``workers`` spawned processes (None for workers <= 1); each
    worker's numba threads are this process's divided by the workers (at least 1),
    so N runs at once do not oversubscribe the cores."""
    if workers <= 1:
        return None
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    import numba

    threads = max(1, int(numba.config.NUMBA_NUM_THREADS) // workers)
    return ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                               initializer=_init_worker, initargs=(threads,))


def load_deck_file(path: str | os.PathLike) -> dict:
    """The deck as written (a raw dict), checked by the deck model (DeckError, with
    the file named, before any run starts)."""
    from ..deck import DeckError, load_deck

    with open(path, "rb") as f:
        raw = tomllib.load(f)
    try:
        load_deck(raw)
    except DeckError as err:
        if err.file is None:
            err.file = str(path)
        raise
    return raw


__all__ = ["RESULT_JSON", "RESULT_PNG", "SweepInputError", "case_deck", "figure",
           "load_deck_file", "process_pool", "projectile_geometry", "run_case", "run_name",
           "search", "whipple_report", "whipple_shield"]
