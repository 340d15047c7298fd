"""The AMR grid's pair scan: the leaves' adjacency adj(L), each query bucket's candidate
buckets and the one-pass row build (the package docstring proves no pair is lost)."""

from __future__ import annotations

import numba as nb
import numpy as np

from .keys import _U0, _U1, _deinterleave, _interleave, _lower_bound, _u, _upper_bound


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


@nb.njit(cache=True)
def _place_rows(pj, n_query, rstart, rcount, scratch):
    """Rows from scratch (leaf order) into the CSR in particle order."""
    offsets = _row_offsets(pj, n_query, rcount)
    indices = np.empty(offsets[n_query], np.int32)
    _place_block(pj, n_query, rstart, rcount, scratch, offsets, indices, 0, pj.shape[0])
    return offsets, indices


@nb.njit(cache=True)
def _row_offsets(pj, n_query, rcount):
    """The CSR offsets (n_query + 1,) in particle order of the rows counted per sorted
    position."""
    n = pj.shape[0]
    counts = np.zeros(n_query, np.int64)
    for p in range(n):
        i = pj[p]
        if i < n_query:
            counts[i] = rcount[p]
    offsets = np.zeros(n_query + 1, np.int64)
    for i in range(n_query):
        offsets[i + 1] = offsets[i] + counts[i]
    return offsets


@nb.njit(cache=True, parallel=True)
def _place_block(pj, n_query, rstart, rcount, scratch, offsets, indices, pa, pb):
    """The rows of sorted positions pa <= p < pb from scratch into indices."""
    for p in nb.prange(pa, pb):
        i = pj[p]
        if i < n_query:
            o = _u(offsets[i])
            r = _u(rstart[p])
            for k in range(_u(rcount[p])):
                indices[o + k] = scratch[r + k]


#: sorted positions are placed in this many blocks when the scratch can give its pages
#: back behind the read cursor (place_rows_releasing)
PLACE_BLOCKS = 32


def place_rows_releasing(pj, n_query, rstart, rcount, scratch, release):
    """``_place_rows`` in blocks of sorted positions, in scan order; after each block
    ``release(entries)`` may give back the scratch's first ``entries`` int32 entries
    (every row that starts before them has been read).  The scan wrote each chunk's rows
    in sorted-position order from the chunk's start, chunks in order, so the scratch is
    read front to back: while the placed rows grow the scratch's resident pages shrink,
    and the build's peak holds about one list instead of two.  Same result as
    ``_place_rows``."""
    n = pj.shape[0]
    offsets = _row_offsets(pj, n_query, rcount)
    indices = np.empty(int(offsets[n_query]), np.int32)
    real = pj < n_query
    # the first scratch entry still to be read by positions >= p (a suffix minimum)
    start = np.where(real, rstart, np.iinfo(np.int64).max)
    ahead = np.minimum.accumulate(start[::-1])[::-1]
    edges = np.unique(np.linspace(0, n, PLACE_BLOCKS + 1).astype(np.int64))
    for pa, pb in zip(edges[:-1], edges[1:]):
        _place_block(pj, n_query, rstart, rcount, scratch, offsets, indices, int(pa), int(pb))
        release(int(ahead[pb]) if pb < n else scratch.shape[0])
    return offsets, indices
