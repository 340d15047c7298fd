"""Neighbor search behind one interface.

The pair rule, used by every backend: particles i and j (i != j) are
neighbors when ``|x_i - x_j| < (r_i + r_j) / 2`` where ``r_i`` is the
support radius of particle i (kappa * h_i, times 1 + skin when the caller
keeps a Verlet skin).  With h_ij = (h_i + h_j)/2 this is r_ij < kappa h_ij.

Every backend returns a :class:`NeighborList` in CSR form with rows for the
first ``n_query`` particles (the real ones; ghosts beyond are only found,
not queried).  A row is a pure function of the positions, supports and the
particle order (never of the history of an incremental structure), so runs
are reproducible and restarts bit for bit.

Backends: ``brute`` (the O(N^2) oracle, kept forever), ``uniform`` (cell
list with cell size max r_i), ``amr`` (the paper's adaptive 2^d-tree
background grid, section 2.4) and ``amr_loose`` (a loose 2^d tree: each
particle stored at the level of its own support, for strongly mixed h), and
``auto`` (the default: the AMR grid, or the loose tree where the grid's
candidates outgrow its pairs; rows sorted so the choice changes no answer).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class NeighborList:
    """CSR neighbor list.

    offsets: (n_query + 1,) int64; indices: (offsets[-1],) int32 neighbor ids
    (indices into the searched point set, i itself excluded).
    candidates: C, the number of candidate pairs examined (distance tests).
    cells: M, number of cells / leaves in use; levels: tree levels in use.
    """

    offsets: np.ndarray
    indices: np.ndarray
    candidates: int = 0
    cells: int = 0
    levels: int = 1
    extra: dict = field(default_factory=dict)

    @property
    def n_query(self) -> int:
        return self.offsets.shape[0] - 1

    @property
    def n_pairs_directed(self) -> int:
        return int(self.offsets[-1])

    def pair_set(self) -> set[tuple[int, int]]:
        """Unordered pairs (i < j) among the queried rows; for tests."""
        out = set()
        for i in range(self.n_query):
            for j in self.indices[self.offsets[i] : self.offsets[i + 1]]:
                j = int(j)
                out.add((i, j) if i < j else (j, i))
        return out


def row_length_histogram(nl: NeighborList | None) -> np.ndarray:
    """(K + 1,) int64: how many queried particles have k = 0..K list neighbors."""
    if nl is None or nl.n_query == 0:
        return np.zeros(1, np.int64)
    return np.bincount(np.diff(nl.offsets)).astype(np.int64)


def row_length_summary(hist: np.ndarray) -> dict:
    """Mean, 99th percentile (nearest rank: the smallest k with at least 99 % of the
    particles at k or fewer) and maximum of the neighbors per particle, from a
    histogram of row lengths (summed over ranks under MPI, so equal to serial)."""
    n = int(hist.sum())
    if n == 0:
        return {"neighbors_mean": 0.0, "neighbors_p99": 0, "neighbors_max": 0}
    k = np.arange(hist.shape[0])
    cum = np.cumsum(hist)
    p99 = int(np.searchsorted(cum, 0.99 * n - 1e-9 * n))
    return {"neighbors_mean": float(np.dot(k, hist)) / n, "neighbors_p99": p99,
            "neighbors_max": int(k[hist > 0][-1])}


def make_search(method: str, dim: int, **options):
    """Factory: ``method`` in {"auto", "amr", "amr_loose", "uniform", "brute"}."""
    if method == "brute":
        from .brute import BruteForceSearch

        return BruteForceSearch(dim)
    if method == "uniform":
        from .uniform import UniformGridSearch

        return UniformGridSearch(dim)
    if method == "amr":
        from .amr import AMRGridSearch

        return AMRGridSearch(dim, **options)
    if method == "amr_loose":
        from .loose import LooseTreeSearch

        return LooseTreeSearch(dim)
    if method == "auto":
        from .auto import AutoSearch

        return AutoSearch(dim, **options)
    raise ValueError(f"unknown neighbor search method {method!r}")


__all__ = ["NeighborList", "make_search"]
