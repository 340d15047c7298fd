"""Small pair terms shared by the compiled pair loops (physics/rates.py,
physics/rates_batched.py); inlined where they are called."""

from __future__ import annotations

import numba as nb


@nb.njit(cache=True, inline="always")
def outer_sub(DIM, s, a0, a1, a2, g0, g1, g2, m00, m01, m02, m10, m11, m12, m20, m21, m22):
    """M - s a (x) g for the first DIM components (the pair term of L and B)."""
    sa0 = s * a0
    m00 -= sa0 * g0
    if DIM >= 2:
        sa1 = s * a1
        m01 -= sa0 * g1
        m10 -= sa1 * g0
        m11 -= sa1 * g1
    if DIM == 3:
        sa2 = s * a2
        m02 -= sa0 * g2
        m12 -= sa1 * g2
        m20 -= sa2 * g0
        m21 -= sa2 * g1
        m22 -= sa2 * g2
    return m00, m01, m02, m10, m11, m12, m20, m21, m22
