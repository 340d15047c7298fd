"""Step throughput of the SPH engine on a lattice block (INTERFACE.md section 6).

    python benchmarks/step_throughput.py --case hydro|solid --n N --dim D --steps K
        [--search amr|amr_loose|uniform] [--warmup W] [--density continuity|summation]
        [--corrected-kernel] [--failure spall|johnson_cook|grady_kipp] [--material NAME]
        [--pair-loop symmetric|gather]
        [--deck FILE.toml] [--profile]

Cases (both built through ``impactsph.Simulation`` from a dict deck, no outputs):

- ``hydro``: ideal gas (gamma 1.4, rho 1, e 1) filling the unit square/cube,
  symmetry planes at x = 0, y = 0 (, z = 0), a hot core (e = 20 within
  r < 0.25) that drives a blast through the whole block.
- ``solid``: an Al 2024-T351 block (library material: Mie-Gruneisen +
  Johnson-Cook, artificial stress on) of side 10 mm hitting a rigid wall at
  x = 0 with 300 m/s (about 4 GPa at the wall: plastic from the first step).
- ``--failure johnson_cook|spall|grady_kipp`` (solid case): the block's material
  becomes ``base = MATERIAL`` (``--material``, default Al2024-T351) with that
  failure table (Johnson-Cook: the library's D1..D5 for the metal; spall:
  strength 1 GPa; Grady-Kipp: Benz & Asphaug's basalt flaws k = 5e34 m^-3,
  m = 8.5, seed 1; ``--weibull-k`` changes k), to measure what failure costs against the same block
  without it (``--material`` alone).  Grady-Kipp is meant for
  ``--material basalt`` (Tillotson + von Mises); its release from the wall
  puts the block in tension, so flaws activate and cracks grow in the timed
  steps.
- ``--deck FILE``: any deck (e.g. a peer-comparison case); ``--n`` then
  rescales every body's spacing by (N_deck / N)^(1/dim) (``--n 0``: as is).

W warm-up steps run first (numba compilation, first neighbor build and the
first Morton sort are excluded; one incremental neighbor update is forced so
that loading its kernels is excluded too), then K timed steps through the same calls
the run driver makes per step (Solver.step, the finiteness and bound checks,
maybe_resort, stable_dt).  ``rate_evaluations_per_step`` is counted: the calls of
the neighbor-sum kernels (rates, summation density, kernel-gradient correction)
made during the timed steps, per step.  One JSON line on stdout.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import resource
import sys
import time

import numpy as np


def hydro_deck(n: int, dim: int) -> dict:
    dx = (1.0 / n) ** (1.0 / dim)
    deck = {
        "title": f"benchmark hydro {dim}D",
        "dimension": dim,
        "time": {"end": 1.0e3},
        "sph": {"artificial_stress": {"epsilon": 0.0, "n": 4}},
        "bodies": [{"name": "gas", "material": "ideal_gas_1.4",
                    "shape": {"type": "box", "min": [0.0] * dim, "max": [1.0] * dim},
                    "spacing": dx, "internal_energy": 1.0}],
        "regions": [{"shape": {"type": "sphere", "center": [0.0] * dim, "radius": 0.25},
                     "internal_energy": 20.0}],
        "boundaries": [{"type": "symmetry", "axis": ax, "position": 0.0} for ax in "xyz"[:dim]],
    }
    return deck


def solid_deck(n: int, dim: int) -> dict:
    side = 0.01
    dx = side * (1.0 / n) ** (1.0 / dim)
    vel = [0.0] * dim
    vel[0] = -300.0
    deck = {
        "title": f"benchmark solid {dim}D",
        "dimension": dim,
        "time": {"end": 1.0},
        "sph": {},
        "bodies": [{"name": "block", "material": "Al2024-T351",
                    "shape": {"type": "box", "min": [0.0] * dim, "max": [side] * dim},
                    "spacing": dx, "velocity": vel}],
        "boundaries": [{"type": "wall", "axis": "x", "position": 0.0}],
    }
    return deck


def scaled_deck(path: str, n: int) -> dict:
    """A deck file, every body's spacing scaled to give about n particles (n = 0: as is)."""
    import tomllib

    from impactsph.deck import load_deck
    from impactsph.setup import build_state

    with open(path, "rb") as fh:
        deck = tomllib.load(fh)
    if n > 0:
        n0 = build_state(load_deck(copy.deepcopy(deck)))[0].n
        f = (n0 / n) ** (1.0 / int(deck.get("dimension", 3)))
        for b in deck["bodies"]:
            b["spacing"] = float(b["spacing"]) * f
    deck.setdefault("time", {})["end"] = 1.0e30
    deck.pop("output", None)
    return deck


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", choices=["hydro", "solid"], default="hydro")
    ap.add_argument("--n", type=int, default=100_000, help="about this many particles")
    ap.add_argument("--dim", type=int, choices=[1, 2, 3], default=2)
    ap.add_argument("--steps", type=int, default=50, help="timed steps")
    ap.add_argument("--warmup", type=int, default=5, help="untimed steps first")
    ap.add_argument("--search", choices=["amr", "amr_loose", "uniform"], default=None,
                    help="neighbor search (default: the deck's; the deck default is amr)")
    ap.add_argument("--density", choices=["continuity", "summation"], default=None)
    ap.add_argument("--kernel", choices=["cubic_spline", "quintic_spline", "gaussian"], default=None)
    ap.add_argument("--h-over-dx", type=float, default=None, help="initial h / spacing")
    ap.add_argument("--skin", type=float, default=None, help="sph.neighbor_skin (Verlet skin)")
    ap.add_argument("--corrected-kernel", action="store_true",
                    help="sph.corrected_kernel_gradient = true (B^-1 grad W)")
    ap.add_argument("--failure", choices=["spall", "johnson_cook", "grady_kipp"], default=None,
                    help="solid case: the block's material gets this failure model")
    ap.add_argument("--weibull-k", type=float, default=5.0e34,
                    help="--failure grady_kipp: flaw density k [m^-3] (a tiny k: no flaw activates, "
                         "the model's bookkeeping alone is timed)")
    ap.add_argument("--material", default=None,
                    help="solid case: the block's library material (default Al2024-T351)")
    ap.add_argument("--deck", default=None, help="benchmark this deck instead of a built-in case")
    ap.add_argument("--backend", choices=["cpu", "cuda"], default=None, help="sph.backend (docs/gpu.md)")
    ap.add_argument("--pair-loop", choices=["gather", "symmetric", "scalar"], default=None,
                    help="sph.pair_loop: gather (the default: batched where it applies), "
                         "symmetric (each pair once) or scalar (the gather loop a pair at a time)")
    ap.add_argument("--switch", choices=["none", "balsara", "cullen_dehnen"], default=None,
                    help="sph.viscosity.switch (physics/viscosity_switch.py)")
    ap.add_argument("--label", default=None, help="free text copied into the JSON line")
    ap.add_argument("--profile", action="store_true",
                    help="also time the parts of Solver.step (adds a line 'profile' to the JSON)")
    args = ap.parse_args(argv)

    import numba

    from impactsph import Simulation
    from impactsph.simulation import is_finite_state

    if args.deck:
        deck = scaled_deck(args.deck, args.n)
        case = os.path.splitext(os.path.basename(args.deck))[0]
    else:
        deck = hydro_deck(args.n, args.dim) if args.case == "hydro" else solid_deck(args.n, args.dim)
        case = args.case
    if args.search:
        deck.setdefault("sph", {})["neighbor_search"] = args.search
    for key, value in (("density", args.density), ("kernel", args.kernel), ("h_over_dx", args.h_over_dx),
                       ("neighbor_skin", args.skin)):
        if value is not None:
            deck.setdefault("sph", {})[key] = value
    if args.corrected_kernel:
        deck.setdefault("sph", {})["corrected_kernel_gradient"] = True
    if args.backend:
        deck.setdefault("sph", {})["backend"] = args.backend
    if args.pair_loop:
        deck.setdefault("sph", {})["pair_loop"] = args.pair_loop
    if args.switch:
        deck.setdefault("sph", {}).setdefault("viscosity", {"alpha": 1.0, "beta": 2.0})["switch"] = args.switch
    if args.failure or args.material:
        table = {"base": args.material or "Al2024-T351"}
        if args.failure == "johnson_cook":
            table["failure"] = {"type": "johnson_cook"}
        elif args.failure == "spall":
            table["failure"] = {"type": "spall", "strength": 1.0e9}
        elif args.failure == "grady_kipp":
            table["failure"] = {"type": "grady_kipp", "weibull_k": args.weibull_k, "weibull_m": 8.5, "seed": 1}
        deck["materials"] = {"block_material": table}
        for b in deck["bodies"]:
            b["material"] = "block_material"

    t_setup = time.perf_counter()
    sim = Simulation.from_deck(deck)
    t_setup = time.perf_counter() - t_setup
    solver = sim.solver
    prof = None
    if args.profile:
        prof = _install_profiler(solver)

    # warm-up: compiles every kernel, first build + sort, a few steps
    sim.run(max_steps=args.warmup, write_outputs=False)
    if sim.status == "failed":
        print(json.dumps({"error": "warm-up failed", "reason": sim.summary["reason"]}))
        return 1
    state = sim.state
    # one neighbor-list update at the current positions: loads the incremental
    # update's compiled kernels, which the first update of a run pays for once
    # (~0.2 s from numba's cache) and a short timed window would otherwise count
    solver.build_neighbors(state, state.x, state.h, allow_sort=False)
    dt = solver.stable_dt(state)
    center, bound = sim._center, sim._bound
    t_nb0, t_ph0, builds0 = solver.timing.neighbors, solver.timing.physics, solver.builds
    if prof is not None:
        prof.reset()
    nbr_sum = 0.0
    sums = _CallCounter()  # counts the neighbor sums of the timed steps only
    try:
        ru0 = resource.getrusage(resource.RUSAGE_SELF)
        t0 = time.perf_counter()
        for _ in range(args.steps):
            new = solver.step(state, dt)
            check = getattr(solver, "check_state", None)  # the CUDA solver's, on the device
            bad = (check(new, center, bound) is not None if check is not None else
                   not is_finite_state(new) or np.max(np.abs(new.x - center[None, :])) > bound)
            if bad:
                print(json.dumps({"error": "non-finite state or particles out of bounds",
                                  "step": new.step}))
                return 1
            state = new
            sim.state = state
            solver.maybe_resort(state)
            dt = solver.stable_dt(state)
            nbr_sum += solver.nlist.n_pairs_directed
        seconds = time.perf_counter() - t0
        ru1 = resource.getrusage(resource.RUSAGE_SELF)
    finally:
        neighbor_sums = sums.stop()
    cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
    n = state.n
    steps = args.steps
    rss_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    nl = solver.nlist
    interacting = _interacting_neighbors(sim)
    out = {
        "benchmark": "step_throughput",
        "case": case,
        "n": n,
        "dim": int(deck["dimension"]),
        "steps": steps,
        "search": sim.options.search,
        "kernel": deck.get("sph", {}).get("kernel", "cubic_spline"),
        "h_over_dx": float(deck.get("sph", {}).get("h_over_dx", 1.3)),
        "skin": sim.options.skin,
        "density": "summation" if sim.options.summation else "continuity",
        "corrected_kernel_gradient": sim.options.corrected_kernel,
        "pair_loop": ("symmetric" if sim.solver.colouring is not None
                      else deck.get("sph", {}).get("pair_loop", "gather")),
        "viscosity_switch": sim.options.viscosity_switch,
        "failure": args.failure,
        "material": args.material,
        "damaged_fraction": float(np.mean(state.damage > 0.0)),
        "seconds_total": seconds,
        "seconds_per_step": seconds / steps,
        # CPU seconds of all threads: on a shared, oversubscribed host this is
        # steadier than wall time (cpu / threads / wall < 1 means waiting)
        "cpu_seconds": cpu,
        "cpu_sys_seconds": ru1.ru_stime - ru0.ru_stime,
        "minor_page_faults_per_step": (ru1.ru_minflt - ru0.ru_minflt) / args.steps,
        "particle_steps_per_second": n * steps / seconds,
        # pairs in the Verlet (skin) list, and pairs inside the kernel support
        "neighbors_per_particle": nl.n_pairs_directed / max(n, 1),
        "list_neighbors_per_particle_mean": nbr_sum / steps / max(n, 1),
        "interacting_neighbors_per_particle": interacting,
        "candidates_per_particle": nl.candidates / max(n, 1),
        # neighbor sums counted over the timed steps (rates, summation density, B^-1)
        "rate_evaluations_per_step": sum(neighbor_sums.values()) / steps,
        "neighbor_sums_per_step": {k: v / steps for k, v in neighbor_sums.items()},
        "seconds_neighbors": solver.timing.neighbors - t_nb0,
        "seconds_physics": solver.timing.physics - t_ph0,
        "seconds_other": seconds - (solver.timing.neighbors - t_nb0) - (solver.timing.physics - t_ph0),
        "neighbor_builds": solver.builds - builds0,
        "ghosts": solver.ghosts.n_ghost,
        "peak_rss_bytes": rss_kib * 1024,
        "bytes_per_particle": rss_kib * 1024 / max(n, 1),
        "threads": int(numba.get_num_threads()),
        "backend": getattr(solver, "backend", "cpu"),
        "threading_layer": _threading_layer(),
        "setup_seconds": t_setup,
        "load_average_1min": os.getloadavg()[0],
        "max_plastic_strain": float(state.plastic_strain.max()) if solver.has_strength else 0.0,
        "time": state.time,
    }
    if args.label:
        out["label"] = args.label
    if prof is not None:
        out["profile"] = prof.report(steps)
    print(json.dumps(out))
    return 0


class _CallCounter:
    """Counts the calls of the engine module's neighbor-sum kernels (as the engine
    binds them) until stop(), which puts the originals back.  The rate sum is
    counted as ``compute_rates`` whichever pair loop made it (the symmetric pass,
    ``compute_rates_half``, or the gather loop)."""

    NAMES = ("compute_rates", "compute_rates_half", "summation_density", "kernel_gradient_correction")

    def __init__(self):
        from impactsph import engine

        self.engine = engine
        self.calls = dict.fromkeys(self.NAMES, 0)
        self.original = {name: getattr(engine, name) for name in self.NAMES}
        for name, fn in self.original.items():
            setattr(engine, name, self._counted(name, fn))

    def _counted(self, name, fn):
        def counted(*a, **k):
            self.calls[name] += 1
            return fn(*a, **k)
        return counted

    def stop(self) -> dict[str, int]:
        for name, fn in self.original.items():
            setattr(self.engine, name, fn)
        calls = dict(self.calls)
        calls["compute_rates"] += calls.pop("compute_rates_half")
        return calls


def _threading_layer() -> str:
    import numba

    try:
        return str(numba.threading_layer())
    except ValueError:
        return "unknown"


def _interacting_neighbors(sim) -> float:
    """Mean number of neighbors j with r_ij < kappa h_ij (excluding the skin)."""
    s = sim.state
    solver = sim.solver
    nl = solver.nlist
    x = solver._extended_positions(s.x)
    h = solver._extend({"h": s.h})["h"]
    rows = np.repeat(np.arange(s.n), np.diff(nl.offsets[: s.n + 1]))
    cols = nl.indices[: nl.offsets[s.n]]
    total = 0
    chunk = 5_000_000
    for a in range(0, rows.shape[0], chunk):
        i = rows[a:a + chunk]
        j = cols[a:a + chunk]
        r = np.sqrt(np.sum((x[i] - x[j]) ** 2, axis=1))
        total += int(np.count_nonzero(r < sim.options.kappa * 0.5 * (h[i] + h[j])))
    return total / max(s.n, 1)


class _Profiler:
    """Wraps the Solver's and its helpers' calls with wall-clock timers."""

    def __init__(self):
        self.t: dict[str, float] = {}
        self.cpu: dict[str, float] = {}
        self.calls: dict[str, int] = {}

    def wrap(self, name, fn):
        def timed(*a, **k):
            t0 = time.perf_counter()
            c0 = time.process_time()
            try:
                return fn(*a, **k)
            finally:
                self.t[name] = self.t.get(name, 0.0) + time.perf_counter() - t0
                self.cpu[name] = self.cpu.get(name, 0.0) + time.process_time() - c0
                self.calls[name] = self.calls.get(name, 0) + 1
        return timed

    def reset(self):
        self.t.clear()
        self.cpu.clear()
        self.calls.clear()

    def report(self, steps):
        return {k: {"ms_per_step": 1e3 * v / steps, "cpu_ms_per_step": 1e3 * self.cpu[k] / steps,
                    "calls_per_step": self.calls[k] / steps}
                for k, v in sorted(self.t.items(), key=lambda kv: -kv[1])}


def _install_profiler(solver) -> _Profiler:
    """Time the compiled kernels and Python pieces the engine calls (names as
    the engine module binds them), and the Solver methods."""
    from impactsph import engine

    prof = _Profiler()
    for name in ("compute_rates", "summation_density", "artificial_stress", "compute_pressure",
                 "stress_rates", "apply_plasticity", "needs_rebuild", "smoothing_length_from_density",
                 "update_burn_fraction", "reflect_escaped", "time_step_limit", "morton_order_keys"):
        if hasattr(engine, name):
            setattr(engine, name, prof.wrap(name, getattr(engine, name)))
    for name in ("build_neighbors", "equation_of_state", "evaluate", "_extend", "_extended_positions",
                 "step", "stable_dt", "maybe_resort"):
        setattr(solver, name, prof.wrap("Solver." + name, getattr(solver, name)))
    solver.search.build = prof.wrap("search.build", solver.search.build)
    solver.search.update = prof.wrap("search.update", solver.search.update)
    solver.ghosts.fill = prof.wrap("ghosts.fill", solver.ghosts.fill)
    solver.ghosts.choose = prof.wrap("ghosts.choose", solver.ghosts.choose)
    return prof


if __name__ == "__main__":
    sys.exit(main())
