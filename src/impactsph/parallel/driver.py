"""The run driver on P ranks: the serial RunDriver with its hooks made
collective.

- every stop condition is agreed: the time step is the minimum over ranks,
  the state checks (NaN/Inf, bounds) and the interrupt flag are or-ed over
  ranks once per step, so every rank leaves the loop at the same step with
  the same status and the final outputs are written by all;
- snapshots: one piece per rank + a .pvtu (parallel/io.py); checkpoints:
  gathered to rank 0 in the serial format; ``summary.json``, ``stats.csv``,
  ``snapshots.pvd`` and ``deck.resolved.toml`` by rank 0 only, with global
  numbers (particles, ranks, neighbor statistics summed over ranks);
- resume: rank 0 reads and checks the checkpoint, the ranks get their
  particles by Scatterv (any number of ranks, see parallel/io.py).
"""

from __future__ import annotations

import time as _time
from pathlib import Path

import numpy as np

from ..driver import RunDriver
from ..io.summary import write_summary
from ..neighbors import row_length_histogram, row_length_summary
from ..runstatus import STATE_NOT_FINITE, STATE_OUT_OF_BOUNDS, NumericalFailure, state_problem
from ..state import State
from .comm import allreduce_max_int, allreduce_sum, allreduce_sum_int
from .io import collective, write_checkpoint_gathered, write_snapshot_pieces


class _NoStats:
    """Stand-in for the stats writer on ranks other than 0."""

    def write(self, row) -> None:
        pass

    def close(self) -> None:
        pass


class ParallelRunDriver(RunDriver):
    def __init__(self, sim, write_outputs: bool = True):
        super().__init__(sim, write_outputs=write_outputs)
        self.comm = sim.comm
        self.rank = self.comm.Get_rank()
        self.size = self.comm.Get_size()
        self.root = self.rank == 0

    #: an exception on one rank cannot be salvaged: the others may be waiting
    #: in a collective it will never join (run() aborts the job instead)
    salvage_on_internal_error = False

    def run(self, end_time=None, max_steps=None, resume=None) -> dict:
        from ..driver import RunInputError
        from .cli import rendezvous

        rendezvous(self.comm, None)  # the first collective: ranks that failed on input meet here
        try:
            return super().run(end_time=end_time, max_steps=max_steps, resume=resume)
        except RunInputError as err:
            if getattr(err, "agreed", False):  # raised on every rank alike
                raise
            self._abort(err)
        except Exception as err:  # noqa: BLE001
            self._abort(err)

    def _abort(self, err: BaseException):
        import sys
        import traceback

        print(f"impactsph: rank {self.rank}: {type(err).__name__}: {err}", file=sys.__stderr__)
        traceback.print_exc(file=sys.__stderr__)
        sys.__stderr__.flush()
        self.comm.Abort(1)

    # ------------------------------------------------------------ decisions
    def _n_total(self, state: State | None = None) -> int:
        return int(self.sim.n_total)

    def _poll_signal(self) -> None:
        from ..driver import pending_signal

        sim = self.sim
        local = sim._stop_signal if sim._stop_signal is not None else pending_signal()
        agreed = int(allreduce_max_int(self.comm, [local or 0])[0])
        sim._stop_signal = agreed if agreed else None

    def _check_state(self, new: State) -> None:
        sim = self.sim
        problem = state_problem(new, sim._center, sim._bound)
        flags = allreduce_max_int(self.comm, [int(problem == STATE_NOT_FINITE),
                                              int(problem == STATE_OUT_OF_BOUNDS)])
        if flags[0]:
            raise NumericalFailure("NaN or Inf in the particle state")
        if flags[1]:
            raise NumericalFailure("particles left every bound of the domain")

    # --------------------------------------------------------------- start
    def _load_resume(self, resume: Path):
        """Rank 0 reads and checks the checkpoint; every rank gets its part."""
        from ..driver import ResumeError

        comm = self.comm
        got, err = None, None
        if self.root:
            try:
                got = super()._load_resume(resume)
            except ResumeError as e:
                err = str(e)
        err = comm.bcast(err, root=0)
        if err is not None:
            e = ResumeError(err)
            e.agreed = True
            raise e
        full, attrs, ck = got if self.root else (None, None, None)
        attrs = comm.bcast(attrs, root=0)
        ck = comm.bcast(ck, root=0)
        state = self.sim.solver.scatter(full, attrs)
        return state, attrs, ck

    def _on_root(self, fn, *args) -> None:
        """Collective: fn (a serial output step) on rank 0 only.  While it runs
        the hooks below call the serial code directly (the serial
        _prepare_resume calls _prepare_fresh, which must not meet the other
        ranks a second time)."""
        if self.root:
            self._root_local = True
            try:
                collective(self.comm, fn, *args)
            finally:
                self._root_local = False
        else:
            collective(self.comm, lambda: None)

    def _prepare_fresh(self) -> None:
        if getattr(self, "_root_local", False):
            return super()._prepare_fresh()
        self._on_root(super()._prepare_fresh)

    def _prepare_resume(self, source, step, time, ckpt) -> None:
        if getattr(self, "_root_local", False):
            return super()._prepare_resume(source, step, time, ckpt)
        self._on_root(super()._prepare_resume, source, step, time, ckpt)

    def _open_outputs(self, state: State, resume) -> None:
        if getattr(self, "_root_local", False):
            return super()._open_outputs(state, resume)
        self._on_root(super()._open_outputs, state, resume)
        if not self.root:
            self.stats = _NoStats()
            self.pvd = None

    # ------------------------------------------------------------- outputs
    def write_snapshot(self, s: State) -> None:
        if not self.write:
            return
        t0 = _time.perf_counter()
        sim = self.sim
        fields = sim.output_fields(s)
        pts = np.zeros((s.n, 3))
        pts[:, : s.dim] = s.x
        leaves = getattr(sim.solver.search, "leaves", None)
        grid = leaves() if leaves is not None and sim.solver.nlist is not None else None
        name = write_snapshot_pieces(self.comm, self.snap_dir, s.step, s.time, pts, fields, grid)
        if self.root:
            self.pvd.add(s.time, f"{self.snap_dir.name}/{name}")
        self.last_snapshot_step = s.step
        sim.solver.timing.io += _time.perf_counter() - t0

    def write_checkpoint(self, s: State, wall: float) -> None:
        if not self.write:
            return
        from ..io.checkpoint import checkpoint_path

        t0 = _time.perf_counter()
        attrs = self._checkpoint_attrs(s, wall)
        write_checkpoint_gathered(self.comm, checkpoint_path(self.out, s.step), s.arrays, attrs,
                                  self.sim.solver.partition)
        self.sim.solver.timing.io += _time.perf_counter() - t0

    def neighbor_counts(self) -> dict:
        """The serial driver's neighbor-count summary over all ranks (summed histograms)."""
        local = row_length_histogram(self.sim.solver.nlist)
        width = int(allreduce_max_int(self.comm, [local.shape[0]])[0])
        padded = np.zeros(width, np.int64)
        padded[: local.shape[0]] = local
        return row_length_summary(allreduce_sum_int(self.comm, padded))

    def _global_list_stats(self, s: State) -> dict:
        solver = self.sim.solver
        nl = solver.nlist
        loc = [nl.candidates if nl is not None else 0, nl.n_pairs_directed if nl is not None else 0,
               nl.cells if nl is not None else 0, solver.ghosts.n_ghost, solver.n_halo]
        tot = allreduce_sum_int(self.comm, loc)
        levels = int(allreduce_max_int(self.comm, [nl.levels if nl is not None else 0])[0])
        n = max(self._n_total(), 1)
        return {"candidates": int(tot[0]), "pairs": int(tot[1]), "cells": int(tot[2]),
                "ghosts": int(tot[3]), "halo": int(tot[4]), "levels": levels,
                "candidates_per_particle": tot[0] / n, "neighbors_per_particle": tot[1] / n}

    def stats_row(self, s: State, dt: float, wall: float) -> dict:
        row = super().stats_row(s, dt, wall)
        g = self._global_list_stats(s)
        row.update(particles=self._n_total(), candidates_per_particle=g["candidates_per_particle"],
                   neighbors_per_particle=g["neighbors_per_particle"], cells=g["cells"],
                   levels=g["levels"], ghosts=g["ghosts"])
        return row

    def make_summary(self, s: State, status: str, reason, wall: float) -> dict:
        summary = super().make_summary(s, status, reason, wall)
        g = self._global_list_stats(s)
        solver = self.sim.solver
        n = self._n_total()
        summary["particles"] = n
        summary["ranks"] = self.size
        summary["particle_steps_per_second"] = (n * self.steps_this_run / self.loop_wall
                                                if self.loop_wall > 0 else 0.0)
        ns = summary.setdefault("neighbor_search", {})
        ns.update(candidates_per_particle=g["candidates_per_particle"],
                  neighbors_per_particle=g["neighbors_per_particle"], cells=g["cells"],
                  levels=g["levels"])
        timing = np.array([solver.timing.neighbors, solver.timing.physics, solver.timing.io,
                           solver.timing.comm])
        tmax = np.empty_like(timing)
        from .comm import mpi

        self.comm.Allreduce(timing, tmax, op=mpi().MAX)
        summary["timing"] = {"neighbor_search_seconds": float(tmax[0]),
                             "physics_seconds": float(tmax[1]), "io_seconds": float(tmax[2]),
                             "communication_seconds": float(tmax[3])}
        counts = np.array(self.comm.allgather(s.n), np.int64)
        work = solver.work_per_rank(s)
        halo = allreduce_sum(self.comm, [solver.n_halo])[0]
        summary["parallel"] = {
            "ranks": self.size, "particles_per_rank": [int(c) for c in counts],
            "halo_particles": int(halo), "halo_fraction": float(halo) / max(n, 1),
            "work_imbalance": float(work.max() / max(work.mean(), 1e-300) - 1.0),
            "repartitions": int(solver.repartitions), "migrated_particles": int(solver.migrated),
            "imbalance_threshold": solver.threshold,
        }
        return summary

    def _write_summary(self, summary: dict) -> None:
        if self.root:
            collective(self.comm, write_summary, self.out / "summary.json", summary)
        else:
            collective(self.comm, lambda: None)
