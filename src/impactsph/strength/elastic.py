"""Hypoelastic deviatoric stress: shear modulus and the Jaumann stress rate.

Deviatoric stress S is stored as 6 components (xx, yy, zz, xy, yz, zx) [Pa];
the velocity gradient L is (3, 3) with L[a, b] = dv_a/dx_b [1/s] (zero rows
and columns for unused dimensions: plane strain in 2D, uniaxial strain in 1D).

Jaumann rate ("elasticity implemented incrementally", paper sec. 2.2;
Libersky & Petschek 1991):

    dS/dt = 2 G (D - tr(D) I / 3) + S W^T + W S = 2 G D' + W S - S W,
    D = (L + L^T) / 2,  W = (L - L^T) / 2.

For a rigid rotation x' = W x the rotation is R(t) = exp(W t) and
d(R S R^T)/dt = W S - S W, so S co-rotates with the body (objectivity).
"""

import math

import numba as nb
import numpy as np

from ..materials.table import ST_SHEAR_MODULUS, STRENGTH_NONE


@nb.njit(cache=True, inline="always")
def shear_modulus(strength_type, params):
    """Shear modulus G [Pa] of a strength row (0 for hydrodynamic materials)."""
    if strength_type == STRENGTH_NONE:
        return 0.0
    return params[ST_SHEAR_MODULUS]


@nb.njit(cache=True, inline="always")
def _jaumann6(sxx, syy, szz, sxy, syz, szx, L, G):
    """Jaumann rate of (sxx, syy, szz, sxy, syz, szx) as a 6-tuple [Pa/s]."""
    dxx = L[0, 0]
    dyy = L[1, 1]
    dzz = L[2, 2]
    dxy = 0.5 * (L[0, 1] + L[1, 0])
    dyz = 0.5 * (L[1, 2] + L[2, 1])
    dzx = 0.5 * (L[2, 0] + L[0, 2])
    wxy = 0.5 * (L[0, 1] - L[1, 0])  # W[0, 1]
    wyz = 0.5 * (L[1, 2] - L[2, 1])  # W[1, 2]
    wzx = 0.5 * (L[2, 0] - L[0, 2])  # W[2, 0]
    tr3 = (dxx + dyy + dzz) / 3.0
    g2 = 2.0 * G
    # W S - S W written out for W = [[0, wxy, -wzx], [-wxy, 0, wyz], [wzx, -wyz, 0]]
    rxx = 2.0 * (sxy * wxy - szx * wzx)
    ryy = 2.0 * (syz * wyz - sxy * wxy)
    rzz = 2.0 * (szx * wzx - syz * wyz)
    rxy = (syy - sxx) * wxy + szx * wyz - syz * wzx
    ryz = (szz - syy) * wyz + sxy * wzx - szx * wxy
    rzx = (sxx - szz) * wzx + syz * wxy - sxy * wyz
    return (
        g2 * (dxx - tr3) + rxx,
        g2 * (dyy - tr3) + ryy,
        g2 * (dzz - tr3) + rzz,
        g2 * dxy + rxy,
        g2 * dyz + ryz,
        g2 * dzx + rzx,
    )


@nb.njit(cache=True)
def jaumann_rate(S, L, G):
    """dS/dt (6,) [Pa/s] of the deviatoric stress S (6,) [Pa] under L (3, 3) [1/s], G [Pa]."""
    r = _jaumann6(S[0], S[1], S[2], S[3], S[4], S[5], L, G)
    out = np.empty(6)
    for k in range(6):
        out[k] = r[k]
    return out


@nb.njit(cache=True, parallel=True)
def stress_rates(material, S, L, strength_type, strength_params, dS_out):
    """dS_out (N, 6) [Pa/s] = Jaumann rate of S (N, 6) under L (N, 3, 3); 0 for hydrodynamic.

    material (N,) int; strength_type (M,), strength_params (M, 16) from the table.
    """
    for i in nb.prange(S.shape[0]):
        stress_rate_row(i, material, S, L, strength_type, strength_params, dS_out)


@nb.njit(cache=True, inline="always")
def stress_rate_row(i, material, S, L, strength_type, strength_params, dS_out):
    """Particle i of :func:`stress_rates` (shared with the CUDA path, impactsph.gpu)."""
    m = material[i]
    st = strength_type[m]
    if st == STRENGTH_NONE:
        for k in range(6):
            dS_out[i, k] = 0.0
        return
    G = shear_modulus(st, strength_params[m])
    r = _jaumann6(S[i, 0], S[i, 1], S[i, 2], S[i, 3], S[i, 4], S[i, 5], L[i], G)
    dS_out[i, 0] = r[0]
    dS_out[i, 1] = r[1]
    dS_out[i, 2] = r[2]
    dS_out[i, 3] = r[3]
    dS_out[i, 4] = r[4]
    dS_out[i, 5] = r[5]


@nb.njit(cache=True, inline="always")
def longitudinal_speed(c, g, rho, d):
    """sqrt(c^2 + (1 - D) 4 G / (3 rho)) [m/s]: the longitudinal (uniaxial-strain) sound
    speed from the bulk speed c [m/s], shear modulus g [Pa], density rho [kg/m^3] and
    damage d (the time-step and viscosity speed of solids; shared by the CPU and CUDA
    paths).  The damaged material's shear stiffness is (1 - D) G, as its deviatoric
    stress is (1 - D) S (failure.damage; Benz & Asphaug 1994): a failed particle
    (D >= 1) carries no shear wave and its speed is the bulk one.  Without that a failed
    ring flung out in r-z, whose density falls as 1 / r, keeps sqrt(4 G / (3 rho)) growing
    without bound and sets the run's time step (docs/ballistic_limit.md)."""
    f = 1.0 - d
    if f < 0.0:
        f = 0.0
    elif f > 1.0:
        f = 1.0
    return math.sqrt(c * c + f * (4.0 * g / (3.0 * rho)))


def hel(K: float, G: float, Y: float) -> float:
    """Hugoniot elastic limit [Pa] for von Mises yield stress Y: Y (K + 4G/3) / (2G)."""
    return Y * (K + 4.0 * G / 3.0) / (2.0 * G)


def longitudinal_wave_speed(K: float, G: float, rho0: float) -> float:
    """Elastic longitudinal (uniaxial-strain) wave speed sqrt((K + 4G/3) / rho0) [m/s]."""
    return math.sqrt((K + 4.0 * G / 3.0) / rho0)
