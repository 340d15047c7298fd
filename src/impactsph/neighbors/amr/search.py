"""AMRGridSearch: the driver of the AMR grid (build, update, query, diagnostics)."""

from __future__ import annotations

import math
import mmap
import time

import numba as nb
import numpy as np

from .. import NeighborList
from .build import _bucketize, _build_tree, _gather
from .incremental import (
    _apply_merges,
    _apply_moves,
    _apply_splits,
    _compact,
    _find_movers,
    _group_by_leaf,
    _grow,
    _leaf_geometry,
    _leaf_min_kcap,
    _merge_targets,
    _segment_min,
)
from .keys import (
    _BUCKET_DEPTH_MAX,
    _BUCKET_FRACTION,
    _KMAX,
    _ROOT_GROW,
    _ROOT_SHIFT,
    _SCRATCH_MAX,
    _keys_kcap,
)
from .query import (
    _adjacency,
    _bucket_candidates,
    _compact_rows,
    _place_rows,
    _query_once,
    place_rows_releasing,
)


def _root(x: np.ndarray, support: np.ndarray):
    """Root cell corner (dim,) and side Lr = 2 L0 (see the package docstring)."""
    lo = x.min(axis=0)
    hi = x.max(axis=0)
    ext = float(np.max(hi - lo))
    rmax = float(support.max())
    need = max(_ROOT_GROW * ext, rmax)
    if not need > 0.0 or not math.isfinite(need):
        need = 1.0 if need == 0.0 else need
    if not math.isfinite(need):
        raise ValueError("AMR search needs finite positions and supports")
    e = math.ceil(math.log2(need))
    l0 = math.ldexp(1.0, e)
    while l0 < need:
        l0 *= 2.0
    while l0 * 0.5 >= need:
        l0 *= 0.5
    c = _ROOT_SHIFT * l0
    origin = c + l0 * np.floor((lo - c) / l0)
    origin = np.where(origin > lo, origin - l0, origin)
    return np.ascontiguousarray(origin, dtype=np.float64), 2.0 * l0


class AMRGridSearch:
    """Adaptive 2^d-tree background grid (paper section 2.4).

    x: (N, dim) [m]; support: (N,) [m] (r_i = kappa h_i (1 + skin)).
    ``alpha`` (> 1) widens the leaf band ``alpha max r <= l < 2 alpha max r``;
    ``incremental`` lets update() edit the previous tree instead of
    rebuilding it.
    """

    method = "amr"

    #: below this many particles everything runs on one thread (launching a
    #: parallel region costs more than it saves, badly so on a busy machine)
    serial_below = 20000
    #: below this many particles only the pair scan (and the row placement)
    #: is multi-threaded; tree, buckets and adjacency run on one thread
    parallel_phases_above = 300000

    def __init__(self, dim: int, alpha: float = 1.5, incremental: bool = True,
                 particle_box_test: bool = True):
        if dim not in _KMAX:
            raise ValueError(f"dim must be 1, 2 or 3, got {dim}")
        if not alpha >= 1.001:
            raise ValueError(f"alpha must be > 1 (>= 1.001), got {alpha}")
        self.dim = dim
        self.alpha = float(alpha)
        self.incremental = bool(incremental)
        self.particle_box_test = bool(particle_box_test)
        self.kmax = _KMAX[dim]
        self._tree: dict | None = None

    # ------------------------------------------------------------ public
    def build(self, x: np.ndarray, support: np.ndarray, n_query: int | None = None) -> NeighborList:
        with _threads(self._phase_threads(np.shape(x)[0])):
            return self._build(x, support, n_query)

    def update(self, x: np.ndarray, support: np.ndarray, n_query: int | None = None) -> NeighborList:
        with _threads(self._phase_threads(np.shape(x)[0])):
            return self._update(x, support, n_query)

    def candidate_bound(self, x: np.ndarray, support: np.ndarray, n_query: int | None = None) -> int:
        """The bound on the candidate count (the buckets' candidate work, >= C) of a build at
        (x, support), from the tree, buckets and adjacency alone: no pair scan, and the
        search's own tree is left as it was.  The default search's cheap probe."""
        with _threads(self._phase_threads(np.shape(x)[0])):
            x, support, n, n_query = self._check(x, support, n_query)
            if n == 0:
                return 0
            saved = self._tree
            try:
                origin, lr = _root(x, support)
                keys, kcap = _keys_kcap(x, support, origin, lr, self.kmax, 2.0 * self.alpha)
                perm, kk, level, key, ls, le = _build_tree(keys, kcap, self.dim, self.kmax,
                                                           nb.get_num_threads())
                return self._finish(x, support, n_query, origin, lr, perm, kk, level, key,
                                    np.append(ls, n), {}, bound_only=True)
            finally:
                self._tree = saved

    def _phase_threads(self, n: int) -> int:
        full = nb.get_num_threads()
        self._scan_threads = 1 if n < self.serial_below else full
        return self._scan_threads if n >= self.parallel_phases_above else 1

    def _build(self, x, support, n_query):
        x, support, n, n_query = self._check(x, support, n_query)
        if n == 0:
            self._tree = None
            return NeighborList(np.zeros(n_query + 1, np.int64), np.empty(0, np.int32), cells=0,
                                levels=0, extra={"rebuilt": True})
        t0 = time.perf_counter()
        origin, lr = _root(x, support)
        keys, kcap = _keys_kcap(x, support, origin, lr, self.kmax, 2.0 * self.alpha)
        perm, kk, level, key, ls, le = _build_tree(keys, kcap, self.dim, self.kmax,
                                                   nb.get_num_threads())
        lstart = np.append(ls, n)
        extra = {"seconds": {"tree": time.perf_counter() - t0}, "rebuilt": True,
                 "moves": {"same_level": 0, "other_level": 0, "new_leaf": 0},
                 "movers": 0, "splits": 0, "merges": 0, "merged_leaves": 0}
        return self._finish(x, support, n_query, origin, lr, perm, kk, level, key, lstart, extra)

    def _update(self, x, support, n_query):
        tree = self._tree
        x, support, n, n_query = self._check(x, support, n_query)
        if not self.incremental or tree is None or tree["n"] != n or n == 0:
            return self._build(x, support, n_query)
        t0 = time.perf_counter()
        origin, lr = _root(x, support)
        if lr != tree["lr"] or not np.array_equal(origin, tree["origin"]):
            nl = self._build(x, support, n_query)
            nl.extra["reason"] = "root changed"
            return nl
        dim, kmax = self.dim, self.kmax
        keys, kcap = _keys_kcap(x, support, origin, lr, kmax, 2.0 * self.alpha)
        level, key = tree["level"], tree["key"]
        head, nxt, prv, leaf_of = tree["head"], tree["nxt"], tree["prv"], tree["leaf_of"]
        lcount = tree["lcount"]
        m = level.shape[0]
        movers = np.flatnonzero(_find_movers(keys, leaf_of, level, key, dim, kmax))
        nmov = movers.shape[0]
        ca = cb = cc = 0
        if nmov:
            cap = m + nmov
            level = _grow(level, cap)
            key = _grow(key, cap)
            head = _grow(head, cap)
            lcount = _grow(lcount, cap)
            hcap = 1 << int(8 * nmov + 64).bit_length()
            mstart = tree["mstart"]
            mend = mstart + (np.int64(1) << (dim * (kmax - tree["level"])))
            m_new, ca, cb, cc, ok = _apply_moves(movers, keys, leaf_of, head, nxt, prv, lcount,
                                                 level, key, mstart, mend, m, dim, kmax, hcap)
            if not ok:
                nl = self._build(x, support, n_query)
                nl.extra["reason"] = "move table full"
                return nl
            m = m_new
            level, key, head, lcount = level[:m], key[:m], head[:m], lcount[:m]
        # fix-up: drop empty leaves, merge, split, back to Morton order
        level, key, head, lcount, leaf_of = _compact(level, key, head, lcount, leaf_of, dim, kmax,
                                                     lcount > 0)
        mstart = key << (dim * (kmax - level))
        perm, lstart = _group_by_leaf(leaf_of, level.shape[0])
        lmin = _segment_min(kcap, perm, lstart)
        tlev, tkey = _merge_targets(level, key, mstart, lmin, dim, kmax)
        merges = absorbed = splits = 0
        m = level.shape[0]
        alive = np.ones(m, np.bool_)
        if np.any(tlev >= 0):
            cap = m + int(np.count_nonzero(tlev >= 0))
            level, key, head, lcount = (_grow(a, cap) for a in (level, key, head, lcount))
            mstart_c = _grow(mstart, cap)
            alive = _grow(alive, cap)
            m, merges, absorbed = _apply_merges(tlev, tkey, level, key, mstart_c, head, lcount,
                                                nxt, prv, leaf_of, alive, m, dim, kmax)
            level, key, head, lcount, alive = level[:m], key[:m], head[:m], lcount[:m], alive[:m]
            lmin = np.concatenate([lmin, _leaf_min_kcap(head[lmin.shape[0]:], nxt, kcap)])
        split_ids = np.flatnonzero(alive & (level <= lmin) & (level < kmax))
        if split_ids.shape[0]:
            cap = m + int(lcount[split_ids].sum())
            level, key, head, lcount = (_grow(a, cap) for a in (level, key, head, lcount))
            alive = _grow(alive, cap)
            m, splits = _apply_splits(split_ids, level, key, head, lcount, keys, kcap, nxt, prv,
                                      leaf_of, alive, m, dim, kmax)
            level, key, head, lcount, alive = level[:m], key[:m], head[:m], lcount[:m], alive[:m]
        if merges or splits:
            level, key, head, lcount, leaf_of = _compact(level, key, head, lcount, leaf_of, dim,
                                                         kmax, alive & (lcount > 0))
            perm, lstart = _group_by_leaf(leaf_of, level.shape[0])
        kk = keys[perm]
        extra = {"seconds": {"tree": time.perf_counter() - t0}, "rebuilt": False,
                 "moves": {"same_level": int(ca), "other_level": int(cb), "new_leaf": int(cc)},
                 "movers": int(nmov), "splits": int(splits), "merges": int(merges),
                 "merged_leaves": int(absorbed)}
        return self._finish(x, support, n_query, origin, lr, perm, kk, level, key, lstart, extra,
                            lists=(head, nxt, prv, leaf_of))

    def warmup(self) -> None:
        """Compile every kernel (build, the three move cases, splits, merges)
        on a tiny set, so that the first real call is not a compile."""
        probe = AMRGridSearch(self.dim, alpha=self.alpha, particle_box_test=self.particle_box_test)
        rng = np.random.default_rng(0)
        x = rng.random((64, self.dim)) * 0.3
        x[32:] += 0.7
        s = np.full(64, 0.05)
        probe.build(x, s)
        x2 = x.copy()
        x2[0] = 0.45  # new leaf
        x2[1] = 0.46  # joins it
        x2[2:4] += 0.02  # same level
        probe.update(x2, s)
        probe.update(x2, np.where(x2[:, 0] < 0.5, 0.01, 0.05))  # splits
        probe.update(x2, np.where(x2[:, 0] < 0.5, 0.01, 0.15))  # merges
        probe.leaves()

    def leaves(self):
        """(lo (M, dim), hi (M, dim), level (M,)) of the current leaves [m]."""
        t = self._tree
        if t is None:
            z = np.zeros((0, self.dim))
            return z, z.copy(), np.zeros(0, np.int64)
        coords = _leaf_geometry(t["level"], t["key"], self.dim, self.kmax)[:, : self.dim]
        side = np.ldexp(t["lr"], -t["level"])
        lo = t["origin"][None, :] + coords * side[:, None]
        return lo, lo + side[:, None], t["level"].copy()

    # ----------------------------------------------------------- internals
    def _check(self, x, support, n_query):
        x = np.ascontiguousarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.dim:
            raise ValueError(f"x must be (N, {self.dim})")
        support = np.ascontiguousarray(support, dtype=np.float64)
        n = x.shape[0]
        if support.shape != (n,):
            raise ValueError("support must be (N,)")
        if n and not (np.isfinite(support).all() and support.min() >= 0.0
                      and np.isfinite(x).all()):
            raise ValueError("positions must be finite and supports finite and >= 0")
        n_query = n if n_query is None else int(n_query)
        if not 0 <= n_query <= n:
            raise ValueError("n_query must be in [0, N]")
        return x, support, n, n_query

    def _finish(self, x, support, n_query, origin, lr, perm, kk, level, key, lstart, extra,
                lists=None, bound_only=False):
        dim, kmax = self.dim, self.kmax
        t0 = time.perf_counter()
        perm2, bstart, lbstart, bleaf = _bucketize(perm, kk, lstart, level, support, dim, kmax,
                                                   lr, _BUCKET_FRACTION[dim], _BUCKET_DEPTH_MAX)
        (xs0, xs1, xs2, ss, pj, blo, bhi, brmax, bq, llo, lhi, lrmax, lq, lcnt, head, nxt, prv,
         leaf_of) = _gather(x, support, perm2, lstart, lbstart, bstart, n_query, lists is None)
        if lists is not None:
            head, nxt, prv, leaf_of = lists
        mstart = key << (dim * (kmax - level))
        self._tree = {"n": x.shape[0], "origin": origin, "lr": lr, "level": level, "key": key,
                      "mstart": mstart, "head": head, "nxt": nxt, "prv": prv, "leaf_of": leaf_of,
                      "lcount": np.diff(lstart)}
        t1 = time.perf_counter()
        mend = mstart + (np.int64(1) << (dim * (kmax - level)))
        aoff, aidx = _adjacency(level, key, mstart, mend, dim, kmax)
        nbuck = bleaf.shape[0]
        dummy = np.empty(0, np.int64)
        zero = np.zeros(nbuck + 1, np.int64)
        ccnt, work = _bucket_candidates(bleaf, lbstart, aoff, aidx, bstart, blo, bhi, brmax, llo,
                                        lhi, lrmax, bq, zero, dummy, False)
        coff = np.zeros(nbuck + 1, np.int64)
        np.cumsum(ccnt, out=coff[1:])
        cidx = np.empty(coff[-1], np.int64)
        _bucket_candidates(bleaf, lbstart, aoff, aidx, bstart, blo, bhi, brmax, llo, lhi, lrmax, bq,
                           coff, cidx, True)
        n = x.shape[0]
        # candidate bound per sorted position (0 for ghosts); chunks of equal work
        wp = np.repeat(work, np.diff(bstart))
        wp[pj >= n_query] = 0
        cum = np.zeros(n + 1, np.int64)
        np.cumsum(wp, out=cum[1:])
        total = int(cum[-1])
        if bound_only:
            return total
        nchunk = max(8 * nb.get_num_threads(), -(-4 * total // _SCRATCH_MAX))
        pch = np.searchsorted(cum, np.arange(nchunk + 1) * (total / nchunk), side="left")
        pch[0], pch[-1] = 0, n
        pch = np.maximum.accumulate(pch).astype(np.int64)
        cap = cum[pch[1:]] - cum[pch[:-1]] + 1
        t2 = time.perf_counter()
        rstart = np.zeros(n, np.int64)
        rcount = np.zeros(n, np.int64)
        cand = np.zeros(n, np.int64)
        maxb = max(1, int(np.diff(bstart).max()))
        # blocks of chunks whose scratch fits in _SCRATCH_MAX entries (one block
        # unless the candidate bound is huge); rows are compacted per block
        cap_cum = np.concatenate([[0], np.cumsum(cap)])
        block = np.unique(np.concatenate([[0], np.searchsorted(
            cap_cum, np.arange(1, cap_cum[-1] // _SCRATCH_MAX + 1) * _SCRATCH_MAX, side="right") - 1,
            [nchunk]]))
        pieces = []
        base = 0
        scan_threads = _threads(getattr(self, "_scan_threads", nb.get_num_threads()))
        scan_threads.__enter__()
        for c0, c1 in zip(block[:-1], block[1:]):  # one pass unless the bound is huge
            cap_start = cap_cum[c0:c1] - cap_cum[c0]
            size = int(cap_cum[c1] - cap_cum[c0])
            # one block: its scratch is the rows placed below, given back as they are read
            scratch, release = (_releasable_int32(size) if block.shape[0] == 2
                                else (np.empty(size, np.int32), None))
            _query_once(pch[c0:c1 + 1], cap_start, bstart, pj, xs0, xs1, xs2, ss, coff, cidx, blo,
                        bhi, brmax, n_query, scratch, rstart, rcount, cand, dim,
                        self.particle_box_test, maxb)
            if block.shape[0] > 2:
                piece = _compact_rows(scratch, rstart, rcount, pj, n_query, int(pch[c0]),
                                      int(pch[c1]), base)
                base += piece.shape[0]
                pieces.append(piece)
                del scratch
        rows = scratch if block.shape[0] == 2 else np.concatenate(pieces)
        t3 = time.perf_counter()
        if release is not None:
            offsets, indices = place_rows_releasing(pj, n_query, rstart, rcount, rows, release)
        else:
            offsets, indices = _place_rows(pj, n_query, rstart, rcount, rows)
        scan_threads.__exit__(None, None, None)
        del rows
        t4 = time.perf_counter()
        secs = extra.setdefault("seconds", {})
        secs.update({"buckets": t1 - t0, "adjacency": t2 - t1, "scan": t3 - t2, "place": t4 - t3})
        adj_sum = np.add.reduceat(lcnt[aidx], aoff[:-1]) if aidx.shape[0] else np.zeros(0, np.int64)
        extra.update({"buckets": int(nbuck), "candidates_leaf": int((lq * adj_sum).sum() - lq.sum()),
                      "alpha": self.alpha, "root_side": lr,
                      "level_min": int(level.min()), "level_max": int(level.max())})
        return NeighborList(offsets, indices, candidates=int(cand.sum()), cells=int(level.shape[0]),
                            levels=int(np.unique(level).shape[0]), extra=extra)


#: 2 MiB: the scratch's pages are given back in whole huge pages
_RELEASE_ALIGN = 2 << 20
_MIN_RELEASABLE = 16 << 20  # smaller scratch: a plain array (no mapping of its own)


def _releasable_int32(size: int):
    """An int32 scratch of ``size`` entries in an anonymous mapping of its own (huge
    pages advised, as numpy does for its large arrays), and ``release(entries)``: give
    its first ``entries`` entries back to the system (madvise MADV_DONTNEED in whole
    2 MiB pages; read back they would be zeros, and they are never read again).  Where
    the platform has no madvise, or the scratch is small: a plain array, release None."""
    nbytes = 4 * max(size, 1)
    if (nbytes < _MIN_RELEASABLE or not hasattr(mmap, "MADV_DONTNEED")
            or not hasattr(mmap, "MAP_ANONYMOUS")):
        return np.empty(size, np.int32), None
    # private: an anonymous shared mapping would be shmem, which gets no huge pages
    mm = mmap.mmap(-1, nbytes, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
    if hasattr(mmap, "MADV_HUGEPAGE"):
        try:
            mm.madvise(mmap.MADV_HUGEPAGE)
        except OSError:  # a kernel without transparent huge pages: 4 KiB pages then
            pass
    arr = np.frombuffer(mm, np.int32, count=size)
    done = [0]

    def release(entries: int) -> None:
        end = min(4 * entries, nbytes) // _RELEASE_ALIGN * _RELEASE_ALIGN
        if end > done[0]:
            mm.madvise(mmap.MADV_DONTNEED, done[0], end - done[0])
            done[0] = end

    return arr, release


class _threads:
    """Run the kernels on ``k`` threads inside the block (numba's setting is
    per calling thread); results do not depend on it."""

    def __init__(self, k: int):
        self.k = int(k)
        self.saved = None

    def __enter__(self):
        cur = nb.get_num_threads()
        if self.k != cur:
            self.saved = cur
            nb.set_num_threads(self.k)
        return self

    def __exit__(self, *exc):
        if self.saved is not None:
            nb.set_num_threads(self.saved)
            self.saved = None
