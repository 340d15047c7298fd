"""The paper's AMR background grid (section 2.4): a 2^d tree of buckets.

Geometry
--------
The root is a cube (square, segment) of side ``Lr = 2 L0`` with
``L0 = 2^ceil(log2(max(G * extent, r_max)))`` (G = 1.2345..., an odd factor
so that "round" domains do not sit on a power of two) and its corner on the
lattice ``o = c + L0 * floor((lo - c) / L0)`` with the offset ``c = 0.381966 L0``
(again so that a body whose edge is at a round coordinate does not sit on a
lattice line).  The root is a pure function of (x, support) and does not
change under small motions, so :meth:`AMRGridSearch.update` keeps its tree;
when it does change, update() rebuilds.  A cell of level k has side
``s_k = Lr / 2^k``; positions are quantised to ``2^K`` cells per axis
(K = 40, 30, 20 in 1D, 2D, 3D) and a cell is addressed by its Morton key.

Leaf rule (the exact rule used)
-------------------------------
With ``r_i`` the support of particle i and, for a cell C, ``m(C) = min over
i in C of kcap_i`` where ``kcap_i = max{k : s_k >= 2 alpha r_i}`` (-1 when
even the root is smaller than 2 alpha r_i):

* a non-empty cell C of level k is **split** iff ``k <= m(C)`` (every particle
  in it has ``s_k >= 2 alpha r_i``, i.e. C violates the upper bound
  ``l < 2 alpha max r``) and ``k < K``;
* otherwise it is a **leaf**; empty cells are not leaves.

Hence every leaf j (except a root leaf and leaves capped at level K) has
``alpha max_i r_i <= l_j < 2 alpha max_i r_i``, which lies inside the paper's
``max r <= l_j < 2 alpha max r``; the root leaf has ``max r <= Lr`` by the
choice of L0, and a level-K leaf is only larger than needed.  No leaf's
parent satisfies the rule (the parent was split because ``s_parent >= 2 alpha
max r`` over the parent), so "leaves whose parent would also satisfy the rule
are merged into the parent" holds by construction.  The tree is the unique
one with (1) every leaf unsplittable and (2) every leaf's parent splittable:
if an ancestor A of a leaf were unsplittable, the particle p in A with
``kcap_p = m(A) < level(A)`` sits in a leaf strictly inside A whose parent has
``m <= kcap_p < level`` and violates (2).  update() restores (1) and (2)
locally (splits for (1), merges for (2)), so it produces exactly the tree a
fresh build() produces.  ``alpha`` must be > 1 (the margin ``s_k >= alpha r``
is what keeps the search exact under the rounding of the quantisation).

Buckets
-------
For the scan a leaf of level k is cut into the non-empty cells of level
``k + b`` (b <= 2, the largest with side >= f max r of the leaf, f = 0.75 in
3D, 1.2 in 2D, 2 in 1D: b = 1 in 3D for alpha = 1.5, b = 0 or 1 in 2D, b = 0
in 1D).  Particles are stored leaf by leaf in Morton order, bucket by bucket,
ascending index inside a bucket (the "leaf-sorted copy": positions, supports
and ids gathered once, the scan reads them contiguously and runs the queries
in the same order); buckets and leaves keep the tight bounding box of their
particles and their largest support.  Each leaf also keeps its particles in a
linked list (``head`` per leaf, ``next``/``prev`` per particle): that is the
structure update() edits as particles move between leaves.

Incremental update
------------------
update() keeps the leaves and lists of the previous call (same N and root).
A particle whose fine key left its leaf's cell is unlinked and moved, in
ascending index order: (a) into the existing leaf of the same level that
contains it, (b) into an existing leaf of another level, or (c) into a new
leaf, created at the level of the leaf it left when that cell holds no leaf
(else at the coarsest level below that is free).  Then empty leaves are
dropped, every leaf whose parent must not be split any more is merged with
all leaves of the coarsest such ancestor (condition (2)), and every leaf that
must be split is split top-down through its linked list (condition (1)).

Neighbour leaves and the proof that every pair is found
-------------------------------------------------------
adjE(L) = the leaves overlapping the 3^d block of level-k cells around leaf L
(k = level of L): the same-size leaves, the coarser leaves covering part of
the block, and all finer leaves inside it.  adj(L) = adjE(L) U {L' : L in
adjE(L')} (symmetric).  A query particle i in leaf L tests every particle of
every bucket of every leaf in adj(L), except buckets whose bounding box is
provably out of reach.

Claim: if ``|x_i - x_j| < (r_i + r_j) / 2`` then j is tested from i and i is
tested from j.  Say ``r_i >= r_j`` and i is in leaf L of level k.  Then
``|x_i - x_j| < r_i <= max r(L) <= s_k / alpha`` (non-root leaf) so, per axis,
the quantised coordinates differ by less than one level-k cell (the margin
alpha > 1 absorbs the rounding of ``x - o``; clamping to the root only shrinks
differences), so j lies in one of the 3^d level-k cells around L, and the
leaf L_j holding j overlaps that block: ``L_j in adjE(L)``.  By symmetry of
adj, ``L in adj(L_j)``.  (A root leaf is the only leaf and scans itself.)
So both rows see the pair: the row of i is the union of what i finds and
what finds i, with no transpose needed.  Pruning is exact: for a bucket b
with box [lo, hi] and largest support R_b the test is skipped only when
``dist(x_i, box)^2 >= ((r_i + R_b)/2)^2``; since ``lo <= x_j <= hi`` and IEEE
subtraction, squaring and addition are monotone, the computed box distance
is <= the computed ``|x_i - x_j|^2`` used by the pair test and
``(r_i + R_b)/2 >= (r_i + r_j)/2`` in floating point too, so no pair is lost.
The pair test itself is the brute-force expression, evaluated identically,
so the pair set equals brute force bit for bit.  The same argument with
boxes on both sides makes the per-query-bucket candidate list exact (box-box
distance >= ((R_Q + R_b)/2)^2 skipped).  Each j is tested once per row
(buckets partition the particles; adj rows are deduplicated).

Row order
---------
A row lists j in scan order: leaves in Morton order, buckets in Morton order,
ascending index inside a bucket.  Since the tree, buckets and root are pure
functions of (x, support) and the particle order (see the leaf rule), so is
every row, whatever the history of the linked lists: update() rows equal
build() rows bit for bit.

Diagnostics
-----------
``candidates`` = C, the distance tests performed; ``cells`` = M, the number
of leaves; ``levels`` = distinct leaf levels.  ``extra["candidates_leaf"]``
is the paper's C (every particle of the own and adjoining leaves, no
bucket pruning); ``extra["moves"]`` counts the three move cases of section
2.4.2, ``extra["splits"]`` / ``extra["merges"]`` the tree edits of update().
"""

from __future__ import annotations

import math
import time

import numba as nb
import numpy as np

from . import NeighborList

_KMAX = {1: 40, 2: 30, 3: 20}
_ROOT_GROW = 1.2345678901234567
_ROOT_SHIFT = 0.3819660112501051
# bucket side >= fraction * (largest support of the leaf), b <= 2 levels below
# the leaf; for alpha = 1.5: 3D b = 1, 2D b = 1 only when l >= 2.4 max r,
# 1D b = 0 (buckets = leaves).  Measured fastest on the benchmark sets.
_BUCKET_FRACTION = {1: 2.0, 2: 1.2, 3: 0.75}
_BUCKET_DEPTH_MAX = 2
_BIG = 1 << 62
_SCRATCH_MAX = 1 << 31  # int32 entries of one-pass scratch (lazily touched)
_U0 = np.uint64(0)
_U1 = np.uint64(1)
_HASH_MUL = -7046029254386353131  # 0x9E3779B97F4A7C15 as int64


# ---------------------------------------------------------------- Morton keys
@nb.njit(cache=True, inline="always")
def _u(v):
    """Unsigned index: no negative-index wraparound code in hot loops."""
    return np.uint64(v)


@nb.njit(cache=True, inline="always")
def _spread3(v):
    v = v & 0x1FFFFF
    v = (v | (v << 32)) & 0x1F00000000FFFF
    v = (v | (v << 16)) & 0x1F0000FF0000FF
    v = (v | (v << 8)) & 0x100F00F00F00F00F
    v = (v | (v << 4)) & 0x10C30C30C30C30C3
    v = (v | (v << 2)) & 0x1249249249249249
    return v


@nb.njit(cache=True, inline="always")
def _spread2(v):
    v = v & 0xFFFFFFFF
    v = (v | (v << 16)) & 0x0000FFFF0000FFFF
    v = (v | (v << 8)) & 0x00FF00FF00FF00FF
    v = (v | (v << 4)) & 0x0F0F0F0F0F0F0F0F
    v = (v | (v << 2)) & 0x3333333333333333
    v = (v | (v << 1)) & 0x5555555555555555
    return v


@nb.njit(cache=True, inline="always")
def _interleave(c0, c1, c2, dim):
    if dim == 3:
        return (_spread3(c0) << 2) | (_spread3(c1) << 1) | _spread3(c2)
    if dim == 2:
        return (_spread2(c0) << 1) | _spread2(c1)
    return c0


@nb.njit(cache=True, inline="always")
def _lower_bound(a, v, n):
    """First index in the sorted a[:n] with a[index] >= v (n if none)."""
    lo = _u(0)
    hi = _u(n)
    while lo < hi:
        mid = (lo + hi) >> _U1
        if a[mid] < v:
            lo = mid + _U1
        else:
            hi = mid
    return np.int64(lo)


@nb.njit(cache=True, inline="always")
def _upper_bound(a, v, n):
    """First index in the sorted a[:n] with a[index] > v (n if none)."""
    lo = _u(0)
    hi = _u(n)
    while lo < hi:
        mid = (lo + hi) >> _U1
        if a[mid] <= v:
            lo = mid + _U1
        else:
            hi = mid
    return np.int64(lo)


@nb.njit(cache=True)
def _deinterleave(key, dim, nbits):
    """Cell coordinates (c0, c1, c2) of a Morton key with nbits bits per axis."""
    if dim == 1:
        return key, 0, 0
    c0 = 0
    c1 = 0
    c2 = 0
    for b in range(nbits):
        if dim == 3:
            c0 |= ((key >> (3 * b + 2)) & 1) << b
            c1 |= ((key >> (3 * b + 1)) & 1) << b
            c2 |= ((key >> (3 * b)) & 1) << b
        else:
            c0 |= ((key >> (2 * b + 1)) & 1) << b
            c1 |= ((key >> (2 * b)) & 1) << b
    return c0, c1, c2


@nb.njit(cache=True, parallel=True)
def _keys_kcap(x, support, origin, lr, kmax, two_alpha):
    """Fine Morton key and kcap (finest level a cell may be split at) per particle."""
    n = x.shape[0]
    dim = x.shape[1]
    keys = np.empty(n, np.int64)
    kcap = np.empty(n, np.int64)
    scale = math.ldexp(1.0, kmax) / lr
    top = (1 << kmax) - 1
    for i in nb.prange(n):
        c0 = 0
        c1 = 0
        c2 = 0
        for d in range(dim):
            t = (x[i, d] - origin[d]) * scale
            q = 0
            if t > 0.0:
                q = int(t) if t < top else top
            if d == 0:
                c0 = q
            elif d == 1:
                c1 = q
            else:
                c2 = q
        keys[i] = _interleave(c0, c1, c2, dim)
        tr = two_alpha * support[i]
        if not tr > 0.0:
            k = kmax
        elif tr > lr:
            k = -1
        else:
            k = int(math.floor(math.log2(lr / tr)))
            if k > kmax:
                k = kmax
            while k < kmax and math.ldexp(lr, -(k + 1)) >= tr:
                k += 1
            while k >= 0 and math.ldexp(lr, -k) < tr:
                k -= 1
        kcap[i] = k
    return keys, kcap


# ------------------------------------------------------------- full rebuild
@nb.njit(cache=True)
def _partition_cell(a, act_s, act_e, kk, kc, perm, tp, tk, tc, ccount, cmin, shift, nch):
    """Stable counting partition of cell a's range by the child digit."""
    s0 = _u(act_s[a])
    s1 = _u(act_e[a])
    mask = _u(nch - 1)
    sh = _u(shift)
    cnt = np.zeros(nch, np.int64)
    cm = np.full(nch, _BIG, np.int64)
    for p in range(s0, s1):
        g = (_u(kk[p]) >> sh) & mask
        cnt[g] += 1
        if kc[p] < cm[g]:
            cm[g] = kc[p]
    pos = np.empty(nch, np.uint64)
    acc = s0
    for g in range(nch):
        pos[g] = acc
        acc += _u(cnt[g])
        ccount[a, g] = cnt[g]
        cmin[a, g] = cm[g]
    for p in range(s0, s1):
        g = (_u(kk[p]) >> sh) & mask
        q = pos[g]
        pos[g] = q + _U1
        tp[q] = perm[p]
        tk[q] = kk[p]
        tc[q] = kc[p]
    for p in range(s0, s1):
        perm[p] = tp[p]
        kk[p] = tk[p]
        kc[p] = tc[p]


@nb.njit(cache=True, parallel=True)
def _partition_level(act_s, act_e, kk, kc, perm, tp, tk, tc, shift, nch):
    nact = act_s.shape[0]
    ccount = np.zeros((nact, nch), np.int64)
    cmin = np.full((nact, nch), _BIG, np.int64)
    for a in nb.prange(nact):
        _partition_cell(a, act_s, act_e, kk, kc, perm, tp, tk, tc, ccount, cmin, shift, nch)
    return ccount, cmin


@nb.njit(cache=True)
def _partition_level_serial(act_s, act_e, kk, kc, perm, tp, tk, tc, shift, nch):
    nact = act_s.shape[0]
    ccount = np.zeros((nact, nch), np.int64)
    cmin = np.full((nact, nch), _BIG, np.int64)
    for a in range(nact):
        _partition_cell(a, act_s, act_e, kk, kc, perm, tp, tk, tc, ccount, cmin, shift, nch)
    return ccount, cmin


@nb.njit(cache=True)
def _build_tree(keys, kcap, dim, kmax, nthreads):
    """Top-down stable partition of the particles into the canonical leaves.

    Returns perm (particles grouped by leaf, ascending index inside a leaf),
    the keys in that order and the leaves (level, cell key, start, end) in
    Morton order."""
    n = keys.shape[0]
    nch = 1 << dim
    perm = np.arange(n)
    kk = keys.copy()
    kc = kcap.copy()
    tp = np.empty_like(perm)
    tk = np.empty_like(kk)
    tc = np.empty_like(kc)
    lf_lev = np.empty(n + 1, np.int64)
    lf_key = np.empty(n + 1, np.int64)
    lf_s = np.empty(n + 1, np.int64)
    lf_e = np.empty(n + 1, np.int64)
    nleaf = 0
    act_s = np.zeros(1, np.int64)
    act_e = np.full(1, n, np.int64)
    act_k = np.zeros(1, np.int64)
    nact = 0
    if kmax > 0 and kc.min() >= 0:
        nact = 1
    else:
        lf_lev[0] = 0
        lf_key[0] = 0
        lf_s[0] = 0
        lf_e[0] = n
        nleaf = 1
    level = 0
    while nact > 0:
        shift = dim * (kmax - level - 1)
        if nact < 4 * nthreads:  # few cells: no parallel region to launch
            ccount, cmin = _partition_level_serial(act_s, act_e, kk, kc, perm, tp, tk, tc, shift,
                                                   nch)
        else:
            ccount, cmin = _partition_level(act_s, act_e, kk, kc, perm, tp, tk, tc, shift, nch)
        ns = np.empty(nact * nch, np.int64)
        ne = np.empty(nact * nch, np.int64)
        nk = np.empty(nact * nch, np.int64)
        nn = 0
        for a in range(nact):
            acc = act_s[a]
            for g in range(nch):
                c = ccount[a, g]
                if c == 0:
                    continue
                key = (act_k[a] << dim) | g
                if level + 1 <= cmin[a, g] and level + 1 < kmax:
                    ns[nn] = acc
                    ne[nn] = acc + c
                    nk[nn] = key
                    nn += 1
                else:
                    lf_lev[nleaf] = level + 1
                    lf_key[nleaf] = key
                    lf_s[nleaf] = acc
                    lf_e[nleaf] = acc + c
                    nleaf += 1
                acc += c
        act_s = ns[:nn].copy()
        act_e = ne[:nn].copy()
        act_k = nk[:nn].copy()
        nact = nn
        level += 1
    order = np.argsort(lf_s[:nleaf])
    return (perm, kk, lf_lev[:nleaf][order], lf_key[:nleaf][order],
            lf_s[:nleaf][order], lf_e[:nleaf][order])


# ------------------------------------------------------------------ buckets
@nb.njit(cache=True, parallel=True)
def _bucketize(perm, kk, lstart, leaf_level, support, dim, kmax, lr, frac, bmax):
    """Cut every leaf into buckets (non-empty sub-cells b levels down).

    perm/kk: particles grouped by leaf, ascending index inside a leaf.
    Returns perm2 (bucket order, ascending index inside a bucket), bstart
    (B+1), lbstart (M+1), bleaf (B,)."""
    m = leaf_level.shape[0]
    n = perm.shape[0]
    depth = np.empty(m, np.int64)
    nbk = np.empty(m, np.int64)
    for L in nb.prange(m):
        s0 = lstart[L]
        s1 = lstart[L + 1]
        rmax = 0.0
        for p in range(s0, s1):
            r = support[perm[p]]
            if r > rmax:
                rmax = r
        lev = leaf_level[L]
        side = math.ldexp(lr, -lev)
        b = 0
        while b < bmax and lev + b < kmax and math.ldexp(side, -(b + 1)) >= frac * rmax:
            b += 1
        depth[L] = b
        nsub = 1 << (dim * b)
        shift = dim * (kmax - lev - b)
        cnt = np.zeros(nsub, np.int64)
        for p in range(s0, s1):
            cnt[(kk[p] >> shift) & (nsub - 1)] += 1
        c = 0
        for g in range(nsub):
            if cnt[g] > 0:
                c += 1
        nbk[L] = c
    lbstart = np.zeros(m + 1, np.int64)
    for L in range(m):
        lbstart[L + 1] = lbstart[L] + nbk[L]
    nbuck = lbstart[m]
    bstart = np.empty(nbuck + 1, np.int64)
    bstart[nbuck] = n
    bleaf = np.empty(nbuck, np.int64)
    perm2 = np.empty_like(perm)
    for L in nb.prange(m):
        s0 = lstart[L]
        s1 = lstart[L + 1]
        lev = leaf_level[L]
        b = depth[L]
        nsub = 1 << (dim * b)
        shift = dim * (kmax - lev - b)
        cnt = np.zeros(nsub, np.int64)
        for p in range(s0, s1):
            cnt[(kk[p] >> shift) & (nsub - 1)] += 1
        pos = np.empty(nsub, np.int64)
        acc = s0
        t = lbstart[L]
        for g in range(nsub):
            pos[g] = acc
            if cnt[g] > 0:
                bstart[t] = acc
                bleaf[t] = L
                t += 1
            acc += cnt[g]
        for p in range(s0, s1):
            g = (kk[p] >> shift) & (nsub - 1)
            perm2[pos[g]] = perm[p]
            pos[g] += 1
    return perm2, bstart, lbstart, bleaf


@nb.njit(cache=True, parallel=True)
def _gather(x, support, perm, lstart, lbstart, bstart, n_query, make_lists):
    """Per leaf, in one parallel region: the leaf-sorted copy (positions in 3
    padded SoA columns, supports, ids), the bucket and leaf boxes, largest
    supports, query counts and (make_lists) the linked lists."""
    n = perm.shape[0]
    m = lstart.shape[0] - 1
    nbuck = bstart.shape[0] - 1
    dim = x.shape[1]
    xs0 = np.zeros(n)
    xs1 = np.zeros(n)
    xs2 = np.zeros(n)
    ss = np.empty(n)
    pj = np.empty(n, np.int32)
    blo = np.empty((nbuck, 3))
    bhi = np.empty((nbuck, 3))
    brmax = np.empty(nbuck)
    bq = np.empty(nbuck, np.int64)
    llo = np.empty((m, 3))
    lhi = np.empty((m, 3))
    lrmax = np.empty(m)
    lq = np.empty(m, np.int64)
    lcnt = np.empty(m, np.int64)
    nl = n if make_lists else 0
    ml = m if make_lists else 0
    head = np.empty(ml, np.int64)
    nxt = np.empty(nl, np.int64)
    prv = np.empty(nl, np.int64)
    leaf_of = np.empty(nl, np.int64)
    for L in nb.prange(m):
        s0 = _u(lstart[L])
        s1 = _u(lstart[L + 1])
        for p in range(s0, s1):
            i = _u(perm[p])
            pj[p] = perm[p]
            xs0[p] = x[i, 0]
            if dim > 1:
                xs1[p] = x[i, 1]
            if dim > 2:
                xs2[p] = x[i, 2]
            ss[p] = support[i]
        r = 0.0
        q = 0
        for b in range(_u(lbstart[L]), _u(lbstart[L + 1])):
            b0 = _u(bstart[b])
            b1 = _u(bstart[b + _U1])
            l0 = xs0[b0]
            h0 = l0
            l1 = xs1[b0]
            h1 = l1
            l2 = xs2[b0]
            h2 = l2
            rb = ss[b0]
            qb = 0
            for t in range(b0, b1):
                v = xs0[t]
                l0 = min(l0, v)
                h0 = max(h0, v)
                v = xs1[t]
                l1 = min(l1, v)
                h1 = max(h1, v)
                v = xs2[t]
                l2 = min(l2, v)
                h2 = max(h2, v)
                rb = max(rb, ss[t])
                if pj[t] < n_query:
                    qb += 1
            blo[b, 0] = l0
            blo[b, 1] = l1
            blo[b, 2] = l2
            bhi[b, 0] = h0
            bhi[b, 1] = h1
            bhi[b, 2] = h2
            brmax[b] = rb
            bq[b] = qb
            r = max(r, rb)
            q += qb
        b0 = _u(lbstart[L])
        for d in range(3):
            lo = blo[b0, d]
            hi = bhi[b0, d]
            for b in range(b0 + _U1, _u(lbstart[L + 1])):
                lo = min(lo, blo[b, d])
                hi = max(hi, bhi[b, d])
            llo[L, d] = lo
            lhi[L, d] = hi
        lrmax[L] = r
        lq[L] = q
        lcnt[L] = lstart[L + 1] - lstart[L]
        if make_lists:
            head[L] = perm[s0]
            prev = -1
            for p in range(s0, s1):
                i = _u(perm[p])
                leaf_of[i] = L
                prv[i] = prev
                if prev >= 0:
                    nxt[_u(prev)] = perm[p]
                prev = perm[p]
            nxt[_u(prev)] = -1
    return (xs0, xs1, xs2, ss, pj, blo, bhi, brmax, bq, llo, lhi, lrmax, lq, lcnt,
            head, nxt, prv, leaf_of)


# ---------------------------------------------------------------- adjacency
@nb.njit(cache=True)
def _adj_one(L, level, key, mstart, mend, dim, kmax, out, k0, fill):
    """Leaves overlapping the 3^d block of same-level cells around leaf L."""
    m = level.shape[0]
    lev = level[L]
    c0, c1, c2 = _deinterleave(key[L], dim, lev)
    ncell = 1 << lev
    sh = dim * (kmax - lev)
    k = k0
    r1 = 1 if dim > 1 else 0
    r2 = 1 if dim > 2 else 0
    for o0 in range(-1, 2):
        n0 = c0 + o0
        if n0 < 0 or n0 >= ncell:
            continue
        for o1 in range(-r1, r1 + 1):
            n1 = c1 + o1
            if n1 < 0 or n1 >= ncell:
                continue
            for o2 in range(-r2, r2 + 1):
                n2 = c2 + o2
                if n2 < 0 or n2 >= ncell:
                    continue
                nk = _interleave(n0, n1, n2, dim)
                a = nk << sh
                b = (nk + 1) << sh
                idx = _lower_bound(mstart, a, m)
                j = idx
                while j < m and mstart[j] < b:
                    if fill:
                        out[k] = j
                    k += 1
                    j += 1
                if j == idx and idx > 0 and mend[idx - 1] > a:
                    if fill:
                        out[k] = idx - 1
                    k += 1
    return k - k0


@nb.njit(cache=True, parallel=True)
def _adjacency(level, key, mstart, mend, dim, kmax):
    """Symmetric leaf adjacency adj(L) = adjE(L) U adjE^T(L), rows sorted (CSR)."""
    m = level.shape[0]
    dummy = np.empty(0, np.int64)
    raw = np.empty(m, np.int64)
    for L in nb.prange(m):
        raw[L] = _adj_one(L, level, key, mstart, mend, dim, kmax, dummy, 0, False)
    roff = np.zeros(m + 1, np.int64)
    for L in range(m):
        roff[L + 1] = roff[L] + raw[L]
    ridx = np.empty(roff[m], np.int64)
    uniq = np.empty(m, np.int64)
    for L in nb.prange(m):
        s0 = roff[L]
        s1 = roff[L + 1]
        _adj_one(L, level, key, mstart, mend, dim, kmax, ridx, s0, True)
        if s1 - s0 > 64:
            ridx[s0:s1] = np.sort(ridx[s0:s1])
        else:  # insertion sort in place (rows are short)
            for q in range(s0 + 1, s1):
                v = ridx[q]
                w = q - 1
                while w >= s0 and ridx[w] > v:
                    ridx[w + 1] = ridx[w]
                    w -= 1
                ridx[w + 1] = v
        u = 0
        for q in range(s0, s1):
            if q == s0 or ridx[q] != ridx[q - 1]:
                ridx[s0 + u] = ridx[q]
                u += 1
        uniq[L] = u
    # transpose (serial, ascending L: transposed rows come out sorted)
    tcnt = np.zeros(m + 1, np.int64)
    for L in range(m):
        for q in range(roff[L], roff[L] + uniq[L]):
            tcnt[ridx[q] + 1] += 1
    for L in range(m):
        tcnt[L + 1] += tcnt[L]
    tidx = np.empty(tcnt[m], np.int64)
    cur = tcnt[:m].copy()
    for L in range(m):
        for q in range(roff[L], roff[L] + uniq[L]):
            t = ridx[q]
            tidx[cur[t]] = L
            cur[t] += 1
    # union of two sorted lists per row
    ucnt = np.empty(m, np.int64)
    for L in nb.prange(m):
        a = roff[L]
        ae = a + uniq[L]
        b = tcnt[L]
        be = tcnt[L + 1]
        c = 0
        while a < ae or b < be:
            if b >= be or (a < ae and ridx[a] < tidx[b]):
                a += 1
            elif a >= ae or tidx[b] < ridx[a]:
                b += 1
            else:
                a += 1
                b += 1
            c += 1
        ucnt[L] = c
    aoff = np.zeros(m + 1, np.int64)
    for L in range(m):
        aoff[L + 1] = aoff[L] + ucnt[L]
    aidx = np.empty(aoff[m], np.int64)
    for L in nb.prange(m):
        a = roff[L]
        ae = a + uniq[L]
        b = tcnt[L]
        be = tcnt[L + 1]
        c = aoff[L]
        while a < ae or b < be:
            if b >= be or (a < ae and ridx[a] < tidx[b]):
                aidx[c] = ridx[a]
                a += 1
            elif a >= ae or tidx[b] < ridx[a]:
                aidx[c] = tidx[b]
                b += 1
            else:
                aidx[c] = ridx[a]
                a += 1
                b += 1
            c += 1
    return aoff, aidx


@nb.njit(cache=True, inline="always")
def _boxgap2(alo, ahi, b, blo, bhi):
    """Squared gap between box (alo, ahi) (3,) and box b of (blo, bhi)."""
    d2 = 0.0
    for d in range(3):
        g = blo[b, d] - ahi[d]
        g2 = alo[d] - bhi[b, d]
        if g2 > g:
            g = g2
        if g < 0.0:
            g = 0.0
        d2 += g * g
    return d2


@nb.njit(cache=True, parallel=True)
def _bucket_candidates(bleaf, lbstart, aoff, aidx, bstart, blo, bhi, brmax, llo, lhi, lrmax,
                       bq, coff, cidx, fill):
    """Per query bucket: the buckets of the adjoining leaves within reach
    (box distance < (R_Q + R_b)/2), in Morton order, and the candidate bound
    of one query particle of Q (total size of those buckets)."""
    nbuck = bleaf.shape[0]
    cnt = np.zeros(nbuck, np.int64)
    work = np.zeros(nbuck, np.int64)
    for Q in nb.prange(nbuck):
        if bq[Q] == 0:
            continue
        L = bleaf[Q]
        qlo = blo[Q]
        qhi = bhi[Q]
        rq = brmax[Q]
        k = coff[Q] if fill else 0
        k0 = k
        w = 0
        for a in range(aoff[L], aoff[L + 1]):
            L2 = aidx[a]
            rr = 0.5 * (rq + lrmax[L2])
            if _boxgap2(qlo, qhi, L2, llo, lhi) >= rr * rr:
                continue
            for b in range(lbstart[L2], lbstart[L2 + 1]):
                rr = 0.5 * (rq + brmax[b])
                if _boxgap2(qlo, qhi, b, blo, bhi) < rr * rr:
                    if fill:
                        cidx[k] = b
                    k += 1
                    w += bstart[b + 1] - bstart[b]
        cnt[Q] = k - k0
        work[Q] = w
    return cnt, work


@nb.njit(cache=True, parallel=True)
def _query_once(pch, cap_start, bstart, pj, xs0, xs1, xs2, ss, coff, cidx, blo, bhi, brmax,
                n_query, scratch, rstart, rcount, cand, dim, pbox, maxb):
    """One pass over the leaf-sorted copy: chunk t is the range of sorted
    positions [pch[t], pch[t+1]) (about equal work); it writes its rows back
    to back into its own region of ``scratch`` from cap_start[t] (capacity =
    the candidate bound of its queries).

    Per bucket, a vectorisable loop evaluates the pair test into ``hit``, then
    a branch-free loop appends the hits (the slot after the row is written
    until a hit moves on).  Hot loops index with unsigned integers (no
    negative-index wraparound code)."""
    nchunk = pch.shape[0] - 1
    nbuck = bstart.shape[0] - 1
    for t in nb.prange(nchunk):
        hit = np.empty(maxb, np.uint64)
        pos = _u(cap_start[t])
        pa = pch[t]
        pb = pch[t + 1]
        if pa >= pb:
            continue
        Q = _u(_upper_bound(bstart, pa, nbuck) - 1)
        while True:
            c0 = _u(coff[Q])
            c1 = _u(coff[Q + _U1])
            qa = max(_u(bstart[Q]), _u(pa))
            qb = min(_u(bstart[Q + _U1]), _u(pb))
            for p in range(qa, qb):
                i = pj[p]
                if i >= n_query:
                    continue
                xi0 = xs0[p]
                xi1 = xs1[p]
                xi2 = xs2[p]
                ri = ss[p]
                rs = pos
                ex = _U0
                own = _U0
                for c in range(c0, c1):
                    b = _u(cidx[c])
                    if pbox:
                        g = max(blo[b, 0] - xi0, xi0 - bhi[b, 0], 0.0)
                        d2 = g * g
                        g = max(blo[b, 1] - xi1, xi1 - bhi[b, 1], 0.0)
                        d2 += g * g
                        g = max(blo[b, 2] - xi2, xi2 - bhi[b, 2], 0.0)
                        d2 += g * g
                        rb = 0.5 * (ri + brmax[b])
                        if d2 >= rb * rb:
                            continue
                    s0 = _u(bstart[b])
                    s1 = _u(bstart[b + _U1])
                    ex += s1 - s0
                    if b == Q:
                        own = _U1
                    m = s1 - s0
                    if dim == 3:
                        for k in range(m):
                            s = s0 + k
                            dx = xi0 - xs0[s]
                            dy = xi1 - xs1[s]
                            dz = xi2 - xs2[s]
                            r2 = dx * dx + dy * dy + dz * dz
                            rc = 0.5 * (ri + ss[s])
                            hit[k] = _U1 if r2 < rc * rc else _U0
                    else:
                        for k in range(m):
                            s = s0 + k
                            dx = xi0 - xs0[s]
                            dy = xi1 - xs1[s]
                            r2 = dx * dx + dy * dy
                            rc = 0.5 * (ri + ss[s])
                            hit[k] = _U1 if r2 < rc * rc else _U0
                    for k in range(m):
                        j = pj[s0 + k]
                        scratch[pos] = j
                        pos += hit[k] & (_U1 if j != i else _U0)
                rstart[p] = rs
                rcount[p] = pos - rs
                cand[p] = ex - own
            if _u(bstart[Q + _U1]) >= _u(pb):
                break
            Q += _U1


@nb.njit(cache=True, parallel=True)
def _compact_rows(scratch, rstart, rcount, pj, n_query, pa, pb, base):
    """Rows of the sorted positions [pa, pb) from a block's scratch into one
    compact array; rstart becomes base + offset in it."""
    off = np.empty(pb - pa + 1, np.int64)
    off[0] = 0
    for p in range(pa, pb):
        c = rcount[p] if pj[p] < n_query else 0
        off[p - pa + 1] = off[p - pa] + c
    out = np.empty(off[pb - pa], np.int32)
    for p in nb.prange(pa, pb):
        if pj[p] < n_query:
            o = _u(off[p - pa])
            r = _u(rstart[p])
            for k in range(_u(rcount[p])):
                out[o + k] = scratch[r + k]
            rstart[p] = base + off[p - pa]
    return out


@nb.njit(cache=True, parallel=True)
def _place_rows(pj, n_query, rstart, rcount, scratch):
    """Rows from scratch (leaf order) into the CSR in particle order."""
    n = pj.shape[0]
    counts = np.zeros(n_query, np.int64)
    for p in range(n):
        i = pj[p]
        if i < n_query:
            counts[i] = rcount[p]
    offsets = np.zeros(n_query + 1, np.int64)
    for i in range(n_query):
        offsets[i + 1] = offsets[i] + counts[i]
    indices = np.empty(offsets[n_query], np.int32)
    for p in nb.prange(n):
        i = pj[p]
        if i < n_query:
            o = _u(offsets[i])
            r = _u(rstart[p])
            for k in range(_u(rcount[p])):
                indices[o + k] = scratch[r + k]
    return offsets, indices

# ------------------------------------------------------------ incremental
@nb.njit(cache=True, parallel=True)
def _find_movers(keys, leaf_of, leaf_level, leaf_key, dim, kmax):
    n = keys.shape[0]
    moved = np.empty(n, np.bool_)
    for i in nb.prange(n):
        L = leaf_of[i]
        moved[i] = (keys[i] >> (dim * (kmax - leaf_level[L]))) != leaf_key[L]
    return moved


@nb.njit(cache=True, inline="always")
def _hslot(lev, key, mask):
    h = (key ^ (lev << 56)) * _HASH_MUL
    h ^= h >> 29
    return h & mask


@nb.njit(cache=True)
def _hget(hl, hk, hv, lev, key):
    mask = hl.shape[0] - 1
    s = _hslot(lev, key, mask)
    while hl[s] >= 0:
        if hl[s] == lev and hk[s] == key:
            return hv[s]
        s = (s + 1) & mask
    return -1


@nb.njit(cache=True)
def _hput(hl, hk, hv, lev, key, val):
    mask = hl.shape[0] - 1
    s = _hslot(lev, key, mask)
    while hl[s] >= 0:
        if hl[s] == lev and hk[s] == key:
            hv[s] = val
            return 0
        s = (s + 1) & mask
    hl[s] = lev
    hk[s] = key
    hv[s] = val
    return 1


@nb.njit(cache=True)
def _apply_moves(movers, keys, leaf_of, head, nxt, prv, lcount, leaf_level, leaf_key,
                 mstart, mend, m_old, dim, kmax, hcap):
    """Move the particles that left their leaf (section 2.4.2), serially in
    ascending index: (a) into an existing leaf of the same level, (b) into an
    existing leaf of another level, (c) into a newly created leaf, at the
    level of the leaf it left when that cell is free of leaves, otherwise at
    the coarsest free level below.  Leaf arrays have room for len(movers)
    new leaves after m_old.  Returns (M, a, b, c, ok)."""
    hl = np.full(hcap, -1, np.int64)
    hk = np.empty(hcap, np.int64)
    hv = np.empty(hcap, np.int64)
    al = np.full(hcap, -1, np.int64)
    ak = np.empty(hcap, np.int64)
    av = np.empty(hcap, np.int64)
    used = 0
    nl = m_old
    kmin_new = kmax + 1
    kmax_new = -1
    ca = 0
    cb = 0
    cc = 0
    for t in range(movers.shape[0]):
        i = movers[t]
        key = keys[i]
        old = leaf_of[i]
        kold = leaf_level[old]
        p = prv[i]
        q = nxt[i]
        if p >= 0:
            nxt[p] = q
        else:
            head[old] = q
        if q >= 0:
            prv[q] = p
        lcount[old] -= 1
        dest = -1
        idx = _upper_bound(mstart, key, m_old) - 1
        if idx >= 0 and key < mend[idx]:
            dest = idx
        if dest < 0:
            for k in range(kmin_new, kmax_new + 1):
                v = _hget(hl, hk, hv, k, key >> (dim * (kmax - k)))
                if v >= 0:
                    dest = v
                    break
        if dest >= 0:
            if leaf_level[dest] == kold:
                ca += 1
            else:
                cb += 1
        else:
            kf = 0
            while True:
                sh = dim * (kmax - kf)
                pre = key >> sh
                j = _lower_bound(mstart, pre << sh, m_old)
                inside = j < m_old and mstart[j] < ((pre + 1) << sh)
                if not inside and _hget(al, ak, av, kf, pre) < 0:
                    break
                kf += 1
            kn = max(kf, kold)
            dest = nl
            nl += 1
            leaf_level[dest] = kn
            leaf_key[dest] = key >> (dim * (kmax - kn))
            head[dest] = -1
            lcount[dest] = 0
            used += _hput(hl, hk, hv, kn, leaf_key[dest], dest)
            kmin_new = min(kmin_new, kn)
            kmax_new = max(kmax_new, kn)
            for k in range(kf, kn):
                used += _hput(al, ak, av, k, key >> (dim * (kmax - k)), 1)
            if 2 * used > hcap:
                return nl, ca, cb, cc, False
            cc += 1
        h = head[dest]
        nxt[i] = h
        prv[i] = -1
        if h >= 0:
            prv[h] = i
        head[dest] = i
        lcount[dest] += 1
        leaf_of[i] = dest
    return nl, ca, cb, cc, True


@nb.njit(cache=True)
def _group_by_leaf(leaf_of, m):
    """Counting sort of the particles by leaf: perm (ascending index inside a
    leaf) and lstart (M+1)."""
    n = leaf_of.shape[0]
    lstart = np.zeros(m + 1, np.int64)
    for i in range(n):
        lstart[leaf_of[i] + 1] += 1
    for L in range(m):
        lstart[L + 1] += lstart[L]
    cur = lstart[:m].copy()
    perm = np.empty(n, np.int64)
    for i in range(n):
        L = _u(leaf_of[i])
        perm[_u(cur[L])] = i
        cur[L] += 1
    return perm, lstart


@nb.njit(cache=True, parallel=True)
def _segment_min(kcap, perm, lstart):
    m = lstart.shape[0] - 1
    out = np.empty(m, np.int64)
    for L in nb.prange(m):
        v = _BIG
        for p in range(_u(lstart[L]), _u(lstart[L + 1])):
            k = kcap[_u(perm[p])]
            if k < v:
                v = k
        out[L] = v
    return out


@nb.njit(cache=True, parallel=True)
def _leaf_min_kcap(head, nxt, kcap):
    m = head.shape[0]
    out = np.empty(m, np.int64)
    for L in nb.prange(m):
        v = _BIG
        p = head[L]
        while p >= 0:
            if kcap[p] < v:
                v = kcap[p]
            p = nxt[p]
        out[L] = v
    return out


@nb.njit(cache=True)
def _sparse_min(vals):
    m = vals.shape[0]
    nlev = 1
    while (1 << nlev) <= m:
        nlev += 1
    st = np.empty((nlev, m), np.int64)
    st[0, :] = vals
    for k in range(1, nlev):
        w = 1 << (k - 1)
        for i in range(m - (1 << k) + 1):
            st[k, i] = min(st[k - 1, i], st[k - 1, i + w])
    return st


@nb.njit(cache=True, inline="always")
def _range_min(st, a, b):
    k = 0
    while (2 << k) <= b - a:
        k += 1
    return min(st[k, a], st[k, b - (1 << k)])


@nb.njit(cache=True, parallel=True)
def _merge_targets(level, key, mstart, lmin, dim, kmax):
    """For each leaf, the coarsest ancestor reached by walking up while the
    ancestor must not be split (level > m(ancestor)); -1 if the parent is fine."""
    m = level.shape[0]
    st = _sparse_min(lmin)
    tlev = np.full(m, -1, np.int64)
    tkey = np.zeros(m, np.int64)
    for L in nb.prange(m):
        lev = level[L] - 1
        pre = key[L] >> dim
        while lev >= 0:
            sh = dim * (kmax - lev)
            a = _lower_bound(mstart, pre << sh, m)
            b = _lower_bound(mstart, (pre + 1) << sh, m)
            if lev > _range_min(st, a, b):
                tlev[L] = lev
                tkey[L] = pre
                lev -= 1
                pre >>= dim
            else:
                break
    return tlev, tkey


@nb.njit(cache=True)
def _apply_merges(tlev, tkey, level, key, mstart, head, lcount, nxt, prv, leaf_of, alive,
                  m, dim, kmax):
    """Merge the leaves under each maximal target cell into one leaf."""
    nt = 0
    for L in range(m):
        if tlev[L] >= 0:
            nt += 1
    ts = np.empty(nt, np.int64)
    te = np.empty(nt, np.int64)
    tl = np.empty(nt, np.int64)
    tk = np.empty(nt, np.int64)
    c = 0
    for L in range(m):
        if tlev[L] >= 0:
            sh = dim * (kmax - tlev[L])
            ts[c] = tkey[L] << sh
            te[c] = (tkey[L] + 1) << sh
            tl[c] = tlev[L]
            tk[c] = tkey[L]
            c += 1
    order = np.argsort(ts, kind="mergesort")
    nl = m
    merges = 0
    absorbed = 0
    cur_end = -1
    for u in range(nt):
        o = order[u]
        # coarsest first among equal starts: scan ahead for the largest end
        if ts[o] < cur_end:
            continue
        best = o
        u2 = u + 1
        while u2 < nt and ts[order[u2]] == ts[o]:
            if te[order[u2]] > te[best]:
                best = order[u2]
            u2 += 1
        cur_end = te[best]
        a = _lower_bound(mstart, ts[best], m)
        b = _lower_bound(mstart, te[best], m)
        new = nl
        nl += 1
        level[new] = tl[best]
        key[new] = tk[best]
        head[new] = -1
        lcount[new] = 0
        alive[new] = True
        for L in range(a, b):
            p = head[L]
            while p >= 0:
                q = nxt[p]
                h = head[new]
                nxt[p] = h
                prv[p] = -1
                if h >= 0:
                    prv[h] = p
                head[new] = p
                leaf_of[p] = new
                p = q
            lcount[new] += lcount[L]
            lcount[L] = 0
            head[L] = -1
            alive[L] = False
            absorbed += 1
        merges += 1
    return nl, merges, absorbed


@nb.njit(cache=True)
def _apply_splits(split_ids, level, key, head, lcount, keys, kcap, nxt, prv, leaf_of, alive,
                  m, dim, kmax):
    """Split each listed leaf top-down until the leaf rule holds again."""
    nch = 1 << dim
    cap = (kmax + 2) * nch
    st_lev = np.empty(cap, np.int64)
    st_key = np.empty(cap, np.int64)
    st_head = np.empty(cap, np.int64)
    nl = m
    splits = 0
    for t in range(split_ids.shape[0]):
        L = split_ids[t]
        alive[L] = False
        sp = 0
        st_lev[0] = level[L]
        st_key[0] = key[L]
        st_head[0] = head[L]
        sp = 1
        head[L] = -1
        lcount[L] = 0
        while sp > 0:
            sp -= 1
            lev = st_lev[sp]
            pre = st_key[sp]
            p = st_head[sp]
            ch = np.full(nch, -1, np.int64)
            cn = np.zeros(nch, np.int64)
            cm = np.full(nch, _BIG, np.int64)
            shift = dim * (kmax - lev - 1)
            while p >= 0:
                q = nxt[p]
                g = (keys[p] >> shift) & (nch - 1)
                h = ch[g]
                nxt[p] = h
                prv[p] = -1
                if h >= 0:
                    prv[h] = p
                ch[g] = p
                cn[g] += 1
                if kcap[p] < cm[g]:
                    cm[g] = kcap[p]
                p = q
            splits += 1
            for g in range(nch):
                if cn[g] == 0:
                    continue
                ck = (pre << dim) | g
                if lev + 1 <= cm[g] and lev + 1 < kmax:
                    st_lev[sp] = lev + 1
                    st_key[sp] = ck
                    st_head[sp] = ch[g]
                    sp += 1
                else:
                    new = nl
                    nl += 1
                    level[new] = lev + 1
                    key[new] = ck
                    head[new] = ch[g]
                    lcount[new] = cn[g]
                    alive[new] = True
                    p = ch[g]
                    while p >= 0:
                        leaf_of[p] = new
                        p = nxt[p]
    return nl, splits


@nb.njit(cache=True, parallel=True)
def _leaf_geometry(level, key, dim, kmax):
    m = level.shape[0]
    coords = np.empty((m, 3), np.int64)
    for L in nb.prange(m):
        c0, c1, c2 = _deinterleave(key[L], dim, level[L])
        coords[L, 0] = c0
        coords[L, 1] = c1
        coords[L, 2] = c2
    return coords


# ------------------------------------------------------------------ driver
def _root(x: np.ndarray, support: np.ndarray):
    """Root cell corner (dim,) and side Lr = 2 L0 (see the module docstring)."""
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
            scratch = np.empty(int(cap_cum[c1] - cap_cum[c0]), np.int32)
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


def _grow(a: np.ndarray, cap: int) -> np.ndarray:
    out = np.empty(cap, a.dtype)
    out[: a.shape[0]] = a
    return out


def _compact(level, key, head, lcount, leaf_of, dim, kmax, keep):
    """Keep the leaves flagged in ``keep``, in Morton order; relabel leaf_of."""
    ids = np.flatnonzero(keep)
    mstart = key[ids] << (dim * (kmax - level[ids]))
    ids = ids[np.argsort(mstart, kind="stable")]
    new_id = np.full(level.shape[0], -1, np.int64)
    new_id[ids] = np.arange(ids.shape[0])
    return level[ids], key[ids], head[ids], lcount[ids], new_id[leaf_of]
