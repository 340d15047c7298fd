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
loose tree.  On the loose tree it probes the AMR grid after 4, 8, then every
16 builds (the wait doubles each time the grid is found still pathological,
and returns to 4 once it is back): the probe is the grid's candidate bound
(``AMRGridSearch.candidate_bound``: tree, buckets and adjacency, no pair
scan, about a quarter of a loose build) against the loose list's pairs, so a
run whose h spread relaxes comes back to the faster grid at little cost.  The limits (``RATIO_LIMIT``) are the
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
PROBE_MAX = 16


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
        self._amr_current = False  # the grid's tree is that of the last build
        self.probes = 0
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

    def _pathological(self, candidates: float, pairs: float) -> bool:
        cp = np.array([float(candidates), float(pairs)])
        if self.reduce is not None:
            cp = np.asarray(self.reduce(cp), dtype=np.float64)
        return cp[0] > self.ratio_limit * max(cp[1], 1.0)

    def get_state(self) -> dict:
        """The choice's state after the last build (JSON-ready; for checkpoints)."""
        return {"active": self.active, "last": self.last, "left": self._left, "wait": self._wait,
                "switches": self.switches, "builds": dict(self.builds), "probes": self.probes}

    def set_state(self, state: dict) -> None:
        """Take a checkpoint's state; the next build replays the last one's method."""
        self.active = str(state["active"])
        self.last = str(state["last"])
        self._left = int(state["left"])
        self._wait = int(state["wait"])
        self.switches = int(state["switches"])
        self.builds = {k: int(v) for k, v in state.get("builds", self.builds).items()}
        self.probes = int(state.get("probes", 0))
        self._replay = True

    def _run(self, x, support, n_query, incremental: bool) -> NeighborList:
        if self._replay:  # the restore's build repeats the original run's last one
            self._replay = False
            self._uncounted = True
            self._amr_current = self.last == "amr"
            return (self.amr if self.last == "amr" else self.loose).build(x, support, n_query)
        if self.active == "loose":
            self.last = "amr_loose"
            nl = self.loose.build(x, support, n_query)
            self._left -= 1
            if self._left <= 0:
                # probe: the AMR grid's candidate bound at these positions, without its scan
                self.probes += 1
                bound = self.amr.candidate_bound(x, support, n_query)
                if self._pathological(bound, nl.n_pairs_directed):
                    self._wait = min(2 * self._wait, PROBE_MAX)
                    self._left = self._wait
                else:
                    self.active = "amr"
                    self._wait = PROBE_FIRST
                    self.switches += 1
            return nl
        self.last = "amr"
        # the grid's tree is stale after a stay on the loose tree: a full build then
        fresh = incremental and self._amr_current
        nl = self.amr.update(x, support, n_query) if fresh else self.amr.build(x, support, n_query)
        self._amr_current = True
        if self._pathological(nl.candidates, nl.n_pairs_directed):
            self.active = "loose"
            self._left = self._wait
            self.switches += 1
            self._amr_current = False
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
