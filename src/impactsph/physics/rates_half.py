"""The rate equations of ``physics/rates.py`` with each pair evaluated once.

Same equations, same results to round-off (``tests/test_rates_half.py`` holds
this against the gather loop ``rates.compute_rates``, the oracle): for every
unordered pair of real particles i < j, evaluated in row i, the distance, the
kernel gradient, the viscosity Pi_ij and the artificial-stress factor f_ij^n
are computed once and both particles get their share,

- continuity:  drho_i += m_j v_ij . g,   drho_j += m_i v_ij . g   (g = grad_i W_ij = -grad_j W_ij)
- momentum:    dv_i += m_j T_ij g,       dv_j -= m_i T_ij g        (T_ij = T_ji: momentum exact)
- energy:      de_i -= m_j v_ij . O_i g,  de_j -= m_i v_ij . O_j g  (O = each particle's own
  stress share, rates.py)
- L_i -= V_j v_ij (x) g,  L_j -= V_i v_ij (x) g;  B likewise with x_ij;
- XSPH, the number-density sum and the viscous mu_max as in rates.py.

A pair with a ghost or halo particle j (j >= n_real) gives particle i its
share only.  The writes to j are made race-free and deterministic by the
block colouring of ``neighbors/colouring.py``: blocks of one colour write
disjoint particles; colours run in order.  Each particle's sums are then
added in an order fixed by the list alone: the results do not depend on the
thread count (they differ from the gather loop's in the last bits only, its
order being another).

For the cache, each particle's inputs are packed into one row of a (Nt, 32)
array and its sums into one row of a (n_real, 32) array (``pack_inputs``,
the ``O_*`` columns): a pair touches two contiguous rows instead of a dozen
separate arrays.

Planar geometry and the plain kernel gradient only (compile-time dimension
1, 2, 3); the corrected kernel gradient and r-z, whose pair terms are not
symmetric in i and j, keep the gather loop.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..kernels import _dshape, _shape, kernel_norm, kernel_support
from .pair_terms import outer_sub as _outer_sub
from .rates import (
    _NO_WSUM,
    FLAG_CORRECT_GRAD,
    PAIR_FASTMATH,
    _grad_correction,
    _monaghan_pi,
    _voigt_dot,
)

#: run-time flag of the half pass: the number-density sum is wanted
FLAG_WSUM = 4


# packed inputs (Nt, 32): position, velocity, h, rho, c, m, sigma / rho^2 (Voigt,
# -p included), m / rho, spacing, R (Voigt), 1 where the artificial stress acts
P_X, P_V, P_H, P_RHO, P_C, P_M, P_SIG, P_VOL, P_DP, P_R, P_AS = 0, 3, 6, 7, 8, 9, 10, 16, 17, 18, 24
P_WIDTH = 32
# packed sums (n_real, 32): drho, de, mu_max, the number-density sum, dv, XSPH, L (row
# major), B (row major, with the corrected velocity gradient)
O_RHO, O_E, O_MU, O_W, O_V, O_X, O_L, O_B = 0, 1, 2, 3, 4, 7, 10, 19
O_WIDTH = 32


@nb.njit(cache=True, parallel=True)
def pack_inputs(x, v, mass, rho, c, h, S, p, R, spacing, use_astress, damage):
    """The (Nt, P_WIDTH) rows of the pair pass.  The artificial stress acts where
    the damage is 0: ``damage`` (Nt,), or R's 7th column when it has one, as in
    rates.compute_rates (neither: everywhere)."""
    nt = x.shape[0]
    dim = x.shape[1]
    P = np.zeros((nt, P_WIDTH))
    has_damage = damage.shape[0] > 0
    r_damage = R.shape[1] > 6
    for j in nb.prange(nt):
        for a in range(dim):
            P[j, P_X + a] = x[j, a]
            P[j, P_V + a] = v[j, a]
        P[j, P_H] = h[j]
        P[j, P_RHO] = rho[j]
        P[j, P_C] = c[j]
        P[j, P_M] = mass[j]
        inv = 1.0 / (rho[j] * rho[j])
        for k in range(6):
            P[j, P_SIG + k] = S[j, k] * inv
        for k in range(3):
            P[j, P_SIG + k] -= p[j] * inv
        P[j, P_VOL] = mass[j] / rho[j]
        P[j, P_DP] = spacing[j]
        intact = not ((has_damage and damage[j] != 0.0) or (r_damage and R[j, 6] != 0.0))
        if use_astress and intact:
            for k in range(6):
                P[j, P_R + k] = R[j, k]
            P[j, P_AS] = 1.0
    return P


@nb.njit(cache=True, inline="always")
def _half_row(i, DIM, n_real, P, offsets, indices, kernel, alpha, beta, as_n, xsph_eps, flags, O):
    """Row i's pairs with j > i (and its ghosts): i's sums in registers, j's
    shares added to row j of O (race-free by the colouring)."""
    correct_grad = (flags & FLAG_CORRECT_GRAD) != 0
    want_w = (flags & FLAG_WSUM) != 0
    kap = kernel_support(kernel)
    kappa2 = kap * kap
    norm = kernel_norm(kernel, DIM)
    xi0 = P[i, P_X]
    xi1 = P[i, P_X + 1]
    xi2 = P[i, P_X + 2]
    vi0 = P[i, P_V]
    vi1 = P[i, P_V + 1]
    vi2 = P[i, P_V + 2]
    hi = P[i, P_H]
    rhoi = P[i, P_RHO]
    ci = P[i, P_C]
    mi = P[i, P_M]
    voli = P[i, P_VOL]
    spi = P[i, P_DP]
    s0 = P[i, P_SIG]
    s1 = P[i, P_SIG + 1]
    s2 = P[i, P_SIG + 2]
    s3 = P[i, P_SIG + 3]
    s4 = P[i, P_SIG + 4]
    s5 = P[i, P_SIG + 5]
    ri0 = P[i, P_R]
    ri1 = P[i, P_R + 1]
    ri2 = P[i, P_R + 2]
    ri3 = P[i, P_R + 3]
    ri4 = P[i, P_R + 4]
    ri5 = P[i, P_R + 5]
    astress_i = P[i, P_AS] != 0.0
    pow4 = as_n == 4.0
    acc_rho = 0.0
    acc_e = 0.0
    acc_w = 0.0
    av0 = 0.0
    av1 = 0.0
    av2 = 0.0
    ax0 = 0.0
    ax1 = 0.0
    ax2 = 0.0
    l00 = 0.0
    l01 = 0.0
    l02 = 0.0
    l10 = 0.0
    l11 = 0.0
    l12 = 0.0
    l20 = 0.0
    l21 = 0.0
    l22 = 0.0
    b00 = 0.0
    b01 = 0.0
    b02 = 0.0
    b10 = 0.0
    b11 = 0.0
    b12 = 0.0
    b20 = 0.0
    b21 = 0.0
    b22 = 0.0
    mumax = 0.0
    for kk in range(offsets[i], offsets[i + 1]):
        j = indices[kk]
        if j < i:
            continue  # evaluated in row j
        both = j < n_real
        d0 = xi0 - P[j, P_X]
        r2 = d0 * d0
        d1 = 0.0
        d2 = 0.0
        if DIM >= 2:
            d1 = xi1 - P[j, P_X + 1]
            r2 += d1 * d1
        if DIM == 3:
            d2 = xi2 - P[j, P_X + 2]
            r2 += d2 * d2
        hij = 0.5 * (hi + P[j, P_H])
        if r2 <= 0.0 or r2 >= kappa2 * hij * hij:
            continue  # outside the support (a Verlet-skin pair), or coincident
        w0 = vi0 - P[j, P_V]
        w1 = 0.0
        w2 = 0.0
        if DIM >= 2:
            w1 = vi1 - P[j, P_V + 1]
        if DIM == 3:
            w2 = vi2 - P[j, P_V + 2]
        r = math.sqrt(r2)
        hinv = 1.0 / hij
        q = r * hinv
        hinv_d = hinv
        if DIM >= 2:
            hinv_d *= hinv
        if DIM == 3:
            hinv_d *= hinv
        if want_w:
            wq = norm * hinv_d * _shape(kernel, q)
            acc_w += wq
            if both:
                O[j, O_W] += wq
        dwdr = norm * hinv_d * hinv * _dshape(kernel, q)
        if dwdr == 0.0:
            continue
        fac = dwdr / r
        g0 = fac * d0
        g1 = fac * d1
        g2 = fac * d2
        vdotgrad = w0 * g0
        vdotx = w0 * d0
        if DIM >= 2:
            vdotgrad += w1 * g1
            vdotx += w1 * d1
        if DIM == 3:
            vdotgrad += w2 * g2
            vdotx += w2 * d2
        mj = P[j, P_M]
        rhoj = P[j, P_RHO]
        acc_rho += mj * vdotgrad
        volj = P[j, P_VOL]
        l00, l01, l02, l10, l11, l12, l20, l21, l22 = _outer_sub(
            DIM, volj, w0, w1, w2, g0, g1, g2, l00, l01, l02, l10, l11, l12, l20, l21, l22)
        if correct_grad:
            b00, b01, b02, b10, b11, b12, b20, b21, b22 = _outer_sub(
                DIM, volj, d0, d1, d2, g0, g1, g2, b00, b01, b02, b10, b11, b12, b20, b21, b22)
        pi_visc, negmu = _monaghan_pi(hij, vdotx, r2, rhoi, rhoj, ci, P[j, P_C], alpha, beta)
        if negmu > mumax:
            mumax = negmu
        # T (symmetric in i, j) and the two own shares O_i (o), O_j (u) of rates.py
        sj0 = P[j, P_SIG]
        sj3 = P[j, P_SIG + 3]
        sj4 = P[j, P_SIG + 4]
        sj5 = P[j, P_SIG + 5]
        hp = 0.5 * pi_visc
        t0 = s0 + sj0 - pi_visc
        o0 = s0 - hp
        u0 = sj0 - hp
        t1 = 0.0
        o1 = 0.0
        u1 = 0.0
        t2 = 0.0
        o2 = 0.0
        u2 = 0.0
        t3 = 0.0
        o3 = s3
        u3 = sj3
        t4 = 0.0
        o4 = s4
        u4 = sj4
        t5 = 0.0
        o5 = s5
        u5 = sj5
        if DIM >= 2:
            sj1 = P[j, P_SIG + 1]
            t1 = s1 + sj1 - pi_visc
            o1 = s1 - hp
            u1 = sj1 - hp
            t3 = s3 + sj3
        if DIM == 3:
            sj2 = P[j, P_SIG + 2]
            t2 = s2 + sj2 - pi_visc
            o2 = s2 - hp
            u2 = sj2 - hp
            t4 = s4 + sj4
            t5 = s5 + sj5
        if astress_i and P[j, P_AS] != 0.0:
            dp = 0.5 * (spi + P[j, P_DP])
            wdp = _shape(kernel, dp * hinv)
            if wdp > 0.0:
                f = _shape(kernel, q) / wdp
                if pow4:
                    f2 = f * f
                    fn = f2 * f2
                else:
                    fn = f**as_n
                ra0 = fn * ri0
                rb0 = fn * P[j, P_R]
                t0 += ra0 + rb0
                o0 += ra0
                u0 += rb0
                if DIM >= 2:
                    ra1 = fn * ri1
                    rb1 = fn * P[j, P_R + 1]
                    ra3 = fn * ri3
                    rb3 = fn * P[j, P_R + 3]
                    t1 += ra1 + rb1
                    o1 += ra1
                    u1 += rb1
                    t3 += ra3 + rb3
                    o3 += ra3
                    u3 += rb3
                if DIM == 3:
                    ra2 = fn * ri2
                    rb2 = fn * P[j, P_R + 2]
                    ra4 = fn * ri4
                    rb4 = fn * P[j, P_R + 4]
                    ra5 = fn * ri5
                    rb5 = fn * P[j, P_R + 5]
                    t2 += ra2 + rb2
                    o2 += ra2
                    u2 += rb2
                    t4 += ra4 + rb4
                    o4 += ra4
                    u4 += rb4
                    t5 += ra5 + rb5
                    o5 += ra5
                    u5 += rb5
        # T . g and the works v_ij . O . g (Voigt: xy = 3, yz = 4, zx = 5)
        f0, f1, f2_ = _voigt_dot(DIM, t0, t1, t2, t3, t4, t5, g0, g1, g2)
        e0, e1, e2 = _voigt_dot(DIM, o0, o1, o2, o3, o4, o5, g0, g1, g2)
        work_i = w0 * e0 + w1 * e1 + w2 * e2
        e0, e1, e2 = _voigt_dot(DIM, u0, u1, u2, u3, u4, u5, g0, g1, g2)
        work_j = w0 * e0 + w1 * e1 + w2 * e2
        av0 += mj * f0
        av1 += mj * f1
        av2 += mj * f2_
        acc_e -= mj * work_i
        wij = 0.0
        cxi = 0.0
        if xsph_eps != 0.0:
            wij = norm * hinv_d * _shape(kernel, q)
            rho_ij = 0.5 * (rhoi + rhoj)
            cxi = xsph_eps * mj / rho_ij
            ax0 -= cxi * w0 * wij
            ax1 -= cxi * w1 * wij
            ax2 -= cxi * w2 * wij
        if both:
            O[j, O_RHO] += mi * vdotgrad
            O[j, O_E] -= mi * work_j
            if negmu > O[j, O_MU]:
                O[j, O_MU] = negmu
            O[j, O_V] -= mi * f0
            if DIM >= 2:
                O[j, O_V + 1] -= mi * f1
            if DIM == 3:
                O[j, O_V + 2] -= mi * f2_
            (O[j, O_L], O[j, O_L + 1], O[j, O_L + 2], O[j, O_L + 3], O[j, O_L + 4], O[j, O_L + 5],
             O[j, O_L + 6], O[j, O_L + 7], O[j, O_L + 8]) = _outer_sub(
                DIM, voli, w0, w1, w2, g0, g1, g2, O[j, O_L], O[j, O_L + 1], O[j, O_L + 2],
                O[j, O_L + 3], O[j, O_L + 4], O[j, O_L + 5], O[j, O_L + 6], O[j, O_L + 7], O[j, O_L + 8])
            if correct_grad:
                (O[j, O_B], O[j, O_B + 1], O[j, O_B + 2], O[j, O_B + 3], O[j, O_B + 4], O[j, O_B + 5],
                 O[j, O_B + 6], O[j, O_B + 7], O[j, O_B + 8]) = _outer_sub(
                    DIM, voli, d0, d1, d2, g0, g1, g2, O[j, O_B], O[j, O_B + 1], O[j, O_B + 2],
                    O[j, O_B + 3], O[j, O_B + 4], O[j, O_B + 5], O[j, O_B + 6], O[j, O_B + 7],
                    O[j, O_B + 8])
            if xsph_eps != 0.0:
                cxj = cxi * mi / mj
                O[j, O_X] += cxj * w0 * wij
                O[j, O_X + 1] += cxj * w1 * wij
                O[j, O_X + 2] += cxj * w2 * wij
    O[i, O_RHO] += acc_rho
    O[i, O_E] += acc_e
    if mumax > O[i, O_MU]:
        O[i, O_MU] = mumax
    O[i, O_W] += acc_w
    O[i, O_V] += av0
    O[i, O_V + 1] += av1
    O[i, O_V + 2] += av2
    O[i, O_X] += ax0
    O[i, O_X + 1] += ax1
    O[i, O_X + 2] += ax2
    O[i, O_L] += l00
    O[i, O_L + 1] += l01
    O[i, O_L + 2] += l02
    O[i, O_L + 3] += l10
    O[i, O_L + 4] += l11
    O[i, O_L + 5] += l12
    O[i, O_L + 6] += l20
    O[i, O_L + 7] += l21
    O[i, O_L + 8] += l22
    if correct_grad:
        O[i, O_B] += b00
        O[i, O_B + 1] += b01
        O[i, O_B + 2] += b02
        O[i, O_B + 3] += b10
        O[i, O_B + 4] += b11
        O[i, O_B + 5] += b12
        O[i, O_B + 6] += b20
        O[i, O_B + 7] += b21
        O[i, O_B + 8] += b22


@nb.njit(cache=True)
def _block_rows(blk, block, n_real, P, offsets, indices, kernel, alpha, beta, as_n, xsph_eps, flags, O):
    """The rows of one block in order (compiled on its own, outside the parallel
    loop: the hot loop keeps the optimisation of a plain function)."""
    dim = flags >> 8
    i1 = min((blk + 1) * block, n_real)
    if dim == 3:
        for i in range(blk * block, i1):
            _half_row(i, 3, n_real, P, offsets, indices, kernel, alpha, beta, as_n, xsph_eps, flags, O)
    elif dim == 2:
        for i in range(blk * block, i1):
            _half_row(i, 2, n_real, P, offsets, indices, kernel, alpha, beta, as_n, xsph_eps, flags, O)
    else:
        for i in range(blk * block, i1):
            _half_row(i, 1, n_real, P, offsets, indices, kernel, alpha, beta, as_n, xsph_eps, flags, O)


@nb.njit(cache=True, parallel=True, fastmath=PAIR_FASTMATH)
def _half_pass(n_real, P, offsets, indices, kernel, alpha, beta, as_n, xsph_eps, flags, block,
               colour_offsets, colour_blocks, O):
    """All colours in order, the blocks of a colour in parallel, rows of a block in order."""
    for col in range(colour_offsets.shape[0] - 1):
        c0 = colour_offsets[col]
        nblk = colour_offsets[col + 1] - c0
        for t in nb.prange(nblk):
            _block_rows(colour_blocks[c0 + t], block, n_real, P, offsets, indices, kernel, alpha, beta,
                        as_n, xsph_eps, flags, O)


@nb.njit(cache=True, parallel=True)
def _unpack(n_real, DIM, kernel, h, flags, O, drho, dv, de, L, vxsph, mu_max, wsum):
    """The packed sums into the output arrays, with L <- L B^-1 (rates._grad_correction)
    and the number-density sum's self term."""
    correct_grad = (flags & FLAG_CORRECT_GRAD) != 0
    want_w = (flags & FLAG_WSUM) != 0
    norm = kernel_norm(kernel, DIM)
    for i in nb.prange(n_real):
        drho[i] = O[i, O_RHO]
        de[i] = O[i, O_E]
        mu_max[i] = O[i, O_MU]
        for a in range(DIM):
            dv[i, a] = O[i, O_V + a]
            vxsph[i, a] = O[i, O_X + a]
        l00, l01, l02, l10, l11, l12, l20, l21, l22 = (
            O[i, O_L], O[i, O_L + 1], O[i, O_L + 2], O[i, O_L + 3], O[i, O_L + 4], O[i, O_L + 5],
            O[i, O_L + 6], O[i, O_L + 7], O[i, O_L + 8])
        if correct_grad:
            l00, l01, l02, l10, l11, l12, l20, l21, l22 = _grad_correction(
                DIM, l00, l01, l02, l10, l11, l12, l20, l21, l22,
                O[i, O_B], O[i, O_B + 1], O[i, O_B + 2], O[i, O_B + 3], O[i, O_B + 4], O[i, O_B + 5],
                O[i, O_B + 6], O[i, O_B + 7], O[i, O_B + 8])
        L[i, 0, 0] = l00
        L[i, 0, 1] = l01
        L[i, 0, 2] = l02
        L[i, 1, 0] = l10
        L[i, 1, 1] = l11
        L[i, 1, 2] = l12
        L[i, 2, 0] = l20
        L[i, 2, 1] = l21
        L[i, 2, 2] = l22
        if want_w:
            hs = 1.0 / h[i]
            hs_d = hs
            if DIM >= 2:
                hs_d *= hs
            if DIM == 3:
                hs_d *= hs
            wsum[i] = O[i, O_W] + norm * hs_d * _shape(kernel, 0.0)


def compute_rates_half(
    n_real, x, v, mass, rho, p, c, h, S, R, spacing, offsets, indices,
    kernel, alpha, beta, as_n, xsph_eps, use_astress, correct_grad,
    colouring, drho, dv, de, L, vxsph, mu_max, wsum=None, damage=None,
):
    """``rates.compute_rates`` (planar, plain kernel gradient) with each pair once.

    Arguments and outputs as there (x, v: (Nt, dim); mass, rho, p, c, h, spacing
    (Nt,); S, R (Nt, 6), real particles then ghosts; offsets, indices the CSR
    rows of the n_real real particles, symmetric among the real ones; damage
    (Nt,) or None: the artificial stress only between undamaged particles);
    colouring: ``neighbors.colouring.colour_blocks`` of this list.
    """
    dim = x.shape[1]
    flags = ((FLAG_CORRECT_GRAD if correct_grad else 0) | (FLAG_WSUM if wsum is not None else 0)
             | (dim << 8))
    P = pack_inputs(x, v, mass, rho, c, h, S, p, R, spacing, bool(use_astress),
                    _NO_WSUM if damage is None else damage)
    O = np.zeros((n_real, O_WIDTH))
    _half_pass(n_real, P, offsets, indices, kernel, alpha, beta, as_n, xsph_eps, flags, colouring.block,
               colouring.colour_offsets, colouring.colour_blocks, O)
    _unpack(n_real, dim, kernel, h, flags, O, drho, dv, de, L, vxsph, mu_max,
            _NO_WSUM if wsum is None else wsum)
