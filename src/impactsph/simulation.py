"""The run driver: deck -> state -> step loop -> outputs (INTERFACE.md sec. 2, 4, 5)."""

from __future__ import annotations

import math
import os
import sys
import time as _time
from pathlib import Path

import numpy as np

from .deck import Deck, load_deck
from .engine import Solver, SolverOptions
from .materials.table import EOS_JWL, JWL_E0
from .runstatus import COMPLETED, FAILED, INTERRUPTED, NumericalFailure, is_finite_state, threads
from .setup import build_state
from .state import State


def _pad3(a: np.ndarray) -> np.ndarray:
    if a.shape[1] == 3:
        return a
    out = np.zeros((a.shape[0], 3))
    out[:, : a.shape[1]] = a
    return out


class Simulation:
    """One run of a deck.

    >>> sim = Simulation.from_deck("examples/sod.toml", out_dir="runs/sod")
    >>> summary = sim.run()
    >>> sim.particles["density"]
    """

    def __init__(self, deck: Deck, out_dir: str | os.PathLike | None = None, deck_path=None,
                 quiet: bool = True, comm=None):
        self.deck = deck
        self.deck_path = Path(deck_path) if deck_path else None
        stem = self.deck_path.stem if self.deck_path else "run"
        self.out_dir = Path(out_dir) if out_dir is not None else Path("runs") / stem
        self.quiet = quiet
        self.state, self.table, self.planes, self.material_names = build_state(deck)
        self.options = SolverOptions.from_deck(deck)
        if getattr(deck.sph, "backend", "cpu") == "cuda":
            from .gpu import make_cuda_solver  # raises DeckError (sph.backend) without a GPU

            self.solver = make_cuda_solver(self.options, self.table, self.planes,
                                           file=self.deck_path, comm=comm)
        else:
            self.solver = Solver(self.options, self.table, self.planes)
        self._initialized = False
        self._stop_signal: int | None = None
        self.summary: dict | None = None
        self.status = None
        x = self.state.x
        lo, hi = x.min(axis=0), x.max(axis=0)
        extent = float(np.max(hi - lo)) if x.shape[0] > 1 else float(self.state.h.max())
        self._center = 0.5 * (lo + hi)
        self._bound = 1.0e3 * max(extent, float(self.state.h.max()))
        self.energy_initial = None
        self.momentum_initial = None
        self.mass_initial = float(self.state.mass.sum())
        self.wall_before = 0.0
        self.has_jwl = bool(np.any(self.table.eos_type == EOS_JWL))
        # MPI (parallel/): with a communicator of P > 1 ranks, self.state and
        # self.particles hold this rank's particles only; n_total counts all
        self.comm = None
        self.n_total = self.state.n
        if comm is not None and comm.Get_size() > 1:
            from .parallel.setup import distribute_simulation

            distribute_simulation(self, comm)

    # ------------------------------------------------------------------ API
    @classmethod
    def from_deck(cls, source, out_dir=None, quiet: bool = True, comm=None) -> Simulation:
        """Build from a deck path or an already-parsed dict (raises DeckError).

        comm: an MPI communicator (e.g. ``impactsph.parallel.world_comm()``)
        to run on its ranks; None (default) runs serially."""
        deck = load_deck(source)
        path = source if isinstance(source, (str, os.PathLike)) else None
        return cls(deck, out_dir=out_dir, deck_path=path, quiet=quiet, comm=comm)

    @property
    def particles(self) -> dict[str, np.ndarray]:
        """Output fields of the real particles by their INTERFACE.md names."""
        return self.output_fields(self.state)

    def output_fields(self, s: State) -> dict[str, np.ndarray]:
        f = {
            "density": s.rho, "pressure": s.p, "velocity": _pad3(s.v), "internal_energy": s.e,
            "smoothing_length": s.h, "mass": s.mass, "material": s.material.astype(np.int32),
            "body": s.body.astype(np.int32), "id": s.id.astype(np.int64), "sound_speed": s.c,
            "temperature": s.temperature,
        }
        if self.solver.has_strength:
            f["plastic_strain"] = s.plastic_strain
            f["deviatoric_stress"] = s.S
        if self.has_jwl:
            f["burn_fraction"] = s.burn_fraction
        if self.solver.has_failure:
            f["damage"] = s.damage
        return f

    # ----------------------------------------------------------- diagnostics
    def conserved(self, s: State) -> dict:
        m = s.mass
        # no BLAS calls here (see __init__: BLAS threads would compete with numba's)
        ke = 0.5 * float(np.sum(m[:, None] * s.v * s.v))
        ie = float(np.sum(m * s.e))
        mom = np.zeros(3)
        mom[: s.dim] = np.sum(m[:, None] * s.v, axis=0)
        out = {"kinetic_energy": ke, "internal_energy": ie, "total_energy": ke + ie,
               "momentum": mom, "mass": float(m.sum())}
        if self.has_jwl:
            jwl = self.table.eos_type[s.material] == EOS_JWL
            e0 = self.table.eos_params[s.material, JWL_E0]
            out["chemical_energy_released"] = float(np.sum((m * s.burn_fraction * e0)[jwl]))
        if self.comm is not None:
            from .parallel.setup import reduce_conserved

            out = reduce_conserved(self.comm, out)
        return out

    # ------------------------------------------------------------------ run
    def run(self, end_time: float | None = None, max_steps: int | None = None,
            resume: str | os.PathLike | None = None, write_outputs: bool = True) -> dict:
        """Run to ``end_time`` (default: the deck's) or ``max_steps`` (counted
        from the start of the run, also on resume). Returns the summary dict."""
        if self.comm is not None:
            from .parallel.driver import ParallelRunDriver as RunDriver
        else:
            from .driver import RunDriver

        driver = RunDriver(self, write_outputs=write_outputs)
        return driver.run(end_time=end_time, max_steps=max_steps, resume=resume)


__all__ = ["Simulation", "NumericalFailure", "is_finite_state", "threads", "COMPLETED", "FAILED",
           "INTERRUPTED", "math", "sys", "_time"]
