"""The default search: the paper's AMR grid where it works, the loose tree where it does not.

The AMR grid (section 2.4 of the paper) sizes each leaf by the largest support
it holds, so one particle with a large h (the hot centre of a blast, a
rarefied debris front) makes its leaf, and every particle around it, test
pairs at that reach: the candidate count C grows without bound while the
interacting pairs P do not.  The loose tree stores each particle at the level
of its own support and keeps C within a few times P on any h distribution,
but costs 2-3x the AMR grid's time where that grid works (lattices, gentle
gradients), and has no incremental update.

``AutoSearch`` chooses on a measured, deterministic criterion: after every
AMR build it compares C with P; above ``ratio_limit[dim]`` it moves to the
loose tree.  On the loose tree it tries the AMR grid again after 4, 8, 16,
... 64 builds (the wait doubles each time the grid is found still
pathological, and returns to 4 once it is back), so a run whose h spread
relaxes comes back to the faster grid.  The limits (``RATIO_LIMIT``) are the
crossover of the two methods' times in ``benchmarks/neighbor_search.py``
(docs/performance.md, "The default search"): the AMR grid's time per particle
is about a + b C/N and the loose tree's about constant, and the two meet near
C/P = 60 (2D) and 45 (3D) on this machine.

Both methods return the same pairs (the rule of neighbors/__init__.py), in a
different order within a row, so the choice moves results at round-off level
only.  It depends on counts alone, never on timings: runs are reproducible,
independent of the thread count, and the choice's state (``get_state`` /
``set_state``) travels in checkpoints so that restarts stay bit for bit.  Under
MPI the counts are summed over the ranks (``reduce``) so that every rank takes
the same method.
"""

from __future__ import annotations

import numpy as np

from . import NeighborList
from .amr import AMRGridSearch
from .loose import LooseTreeSearch

#: C/P above which the AMR grid is left for the loose tree, per dimension
RATIO_LIMIT = {1: 60.0, 2: 60.0, 3: 45.0}
#: builds on the loose tree before the AMR grid is tried again: first, largest
PROBE_FIRST = 4
PROBE_MAX = 64


class AutoSearch:
    """AMR grid or loose tree, chosen by the AMR grid's C/P (module doc)."""

    method = "auto"

    def __init__(self, dim: int, alpha: float = 1.5, ratio_limit: float | None = None,
                 reduce=None):
        """reduce: callable summing a (2,) float array (C, P) over MPI ranks (None: serial)."""
        self.dim = dim
        self.reduce = reduce
        self.builds = {"amr": 0, "amr_loose": 0}
        self._replay = False
        self._uncounted = False
        self.amr = AMRGridSearch(dim, alpha=alpha)
        self.loose = LooseTreeSearch(dim)
        self.ratio_limit = RATIO_LIMIT[dim] if ratio_limit is None else float(ratio_limit)
        self.active = "amr"  # the method of the next build
        self.last = "amr"  # the method that built the last list
        self.switches = 0
        self._wait = PROBE_FIRST
        self._left = 0

    def leaves(self):
        """The cells of the method that built the last list (see the methods' docs)."""
        return (self.amr if self.last == "amr" else self.loose).leaves()

    def _pathological(self, nl: NeighborList) -> bool:
        cp = np.array([float(nl.candidates), float(nl.n_pairs_directed)])
        if self.reduce is not None:
            cp = np.asarray(self.reduce(cp), dtype=np.float64)
        return cp[0] > self.ratio_limit * max(cp[1], 1.0)

    def get_state(self) -> dict:
        """The choice's state after the last build (JSON-ready; for checkpoints)."""
        return {"active": self.active, "last": self.last, "left": self._left, "wait": self._wait,
                "switches": self.switches, "builds": dict(self.builds)}

    def set_state(self, state: dict) -> None:
        """Take a checkpoint's state; the next build replays the last one's method."""
        self.active = str(state["active"])
        self.last = str(state["last"])
        self._left = int(state["left"])
        self._wait = int(state["wait"])
        self.switches = int(state["switches"])
        self.builds = {k: int(v) for k, v in state.get("builds", self.builds).items()}
        self._replay = True

    def _run(self, x, support, n_query, incremental: bool) -> NeighborList:
        if self._replay:  # the restore's build repeats the original run's last one
            self._replay = False
            self._uncounted = True
            return (self.amr if self.last == "amr" else self.loose).build(x, support, n_query)
        if self.active == "loose":
            self._left -= 1
            if self._left > 0:
                self.last = "amr_loose"
                return self.loose.build(x, support, n_query)
            # probe the AMR grid (a full build: its tree is stale)
            self.last = "amr"
            nl = self.amr.build(x, support, n_query)
            if self._pathological(nl):
                self._wait = min(2 * self._wait, PROBE_MAX)
                self._left = self._wait
            else:
                self.active = "amr"
                self._wait = PROBE_FIRST
                self.switches += 1
            return nl
        self.last = "amr"
        nl = self.amr.update(x, support, n_query) if incremental else self.amr.build(x, support, n_query)
        if self._pathological(nl):
            self.active = "loose"
            self._left = self._wait
            self.switches += 1
        return nl

    def _finish(self, nl: NeighborList) -> NeighborList:
        if self._uncounted:
            self._uncounted = False
        else:
            self.builds[self.last] += 1
        nl.extra = dict(nl.extra)
        nl.extra["auto_method"] = self.last
        nl.extra["auto_switches"] = self.switches
        return nl

    def build(self, x: np.ndarray, support: np.ndarray, n_query: int | None = None) -> NeighborList:
        return self._finish(self._run(x, support, n_query, incremental=False))

    def update(self, x: np.ndarray, support: np.ndarray, n_query: int | None = None) -> NeighborList:
        return self._finish(self._run(x, support, n_query, incremental=True))
