"""Block colouring of a CSR neighbor list for the symmetric (half) pair pass.

The symmetric pair pass (``physics/rates_half.py``) evaluates each unordered
pair of real particles once, in the row of the smaller index, and adds the
pair's share to both particles.  The writes to the other particle j are the
hazard of a threaded loop.  This module makes them race-free *and*
deterministic:

- the real particles are cut into blocks of ``block`` consecutive indices
  (Morton-sorted particles: compact in space); a block is done by one thread,
  its rows in index order;
- block A *writes* the blocks W(A) = {A} and those holding a j > i of its
  rows i (ghost and halo j >= n_real get no share: only their real partner
  is updated);
- blocks are coloured greedily in index order so that two blocks of one
  colour write disjoint blocks; colours run one after the other, the blocks of
  a colour in parallel.

Each particle then receives its contributions in an order fixed by the list
and ``block`` alone (colour by colour, within a block row by row), whatever
the number of threads: results do not depend on the thread count.  ``block``
depends on the particle count only.

The colouring is a pure function of the list; it is recomputed with every
list (build or incremental update), O(pairs).  At most 64 colours are
tried; a list that needs more (a pathological one) gets ``None`` and the
caller uses the gather loop instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

#: colours tried before giving up (one bit each of a uint64 mask)
MAX_COLOURS = 64


def block_size(n_real: int) -> int:
    """Particles per block: about n / 512, between 32 and 512 (a function of n alone)."""
    return int(min(512, max(32, n_real // 512)))


@dataclass
class BlockColouring:
    """Blocks of ``block`` consecutive real particles grouped by colour.

    colour_offsets: (n_colours + 1,) int64; colour_blocks: (n_blocks,) int64,
    the block ids of colour c at colour_blocks[colour_offsets[c]:colour_offsets[c+1]].
    """

    block: int
    n_real: int
    colour_offsets: np.ndarray
    colour_blocks: np.ndarray

    @property
    def n_colours(self) -> int:
        return self.colour_offsets.shape[0] - 1


@nb.njit(cache=True)
def _colour_blocks(n_real, offsets, indices, block):
    """Greedy colours of the blocks (-1 everywhere when MAX_COLOURS do not suffice)."""
    nblk = (n_real + block - 1) // block
    colour = np.empty(nblk, np.int64)
    used = np.zeros(nblk, np.uint64)  # bit c: a block of colour c writes this block
    mark = np.full(nblk, -1, np.int64)
    touched = np.empty(nblk, np.int64)
    one = np.uint64(1)
    for a in range(nblk):
        nt = 0
        mark[a] = a
        touched[nt] = a
        nt += 1
        for i in range(a * block, min((a + 1) * block, n_real)):
            for kk in range(offsets[i], offsets[i + 1]):
                j = indices[kk]
                if j > i and j < n_real:
                    k = j // block
                    if mark[k] != a:
                        mark[k] = a
                        touched[nt] = k
                        nt += 1
        busy = np.uint64(0)
        for t in range(nt):
            busy |= used[touched[t]]
        c = 0
        while c < MAX_COLOURS and (busy >> np.uint64(c)) & one:
            c += 1
        if c == MAX_COLOURS:
            colour[:] = -1
            return colour
        colour[a] = c
        bit = one << np.uint64(c)
        for t in range(nt):
            used[touched[t]] |= bit
    return colour


def colour_blocks(n_real: int, offsets: np.ndarray, indices: np.ndarray,
                  block: int | None = None) -> BlockColouring | None:
    """The block colouring of a CSR list over ``n_real`` real rows (None: more than
    MAX_COLOURS colours would be needed)."""
    block = block_size(n_real) if block is None else int(block)
    if n_real == 0:
        return BlockColouring(block, 0, np.zeros(1, np.int64), np.zeros(0, np.int64))
    colour = _colour_blocks(int(n_real), offsets, indices, block)
    if colour[0] < 0:
        return None
    order = np.argsort(colour, kind="stable").astype(np.int64)
    counts = np.bincount(colour, minlength=int(colour.max()) + 1)
    colour_offsets = np.zeros(counts.shape[0] + 1, np.int64)
    np.cumsum(counts, out=colour_offsets[1:])
    return BlockColouring(block, int(n_real), colour_offsets, order)
