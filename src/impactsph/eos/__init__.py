"""Equations of state, dispatched by integer id inside compiled code.

One module per EOS (:mod:`.ideal_gas`, :mod:`.mie_gruneisen`, :mod:`.jwl`, :mod:`.tillotson`),
each with the same ``pressure_and_c2(params, rho0, rho, e, burn) -> (p, c^2)``;
ids and parameter slots are in :mod:`impactsph.materials.table`.

Sound-speed floor: c = sqrt(c^2) where c^2 = dp/drho|_e + p/rho^2 dp/de,
but never below ``c_min = max(SOUND_SPEED_FLOOR, SOUND_SPEED_FLOOR_FRACTION *
c_ref)``, with c_ref = c0 (Mie-Gruneisen), D_cj (JWL), sqrt(A / rho0)
(Tillotson: the bulk sound speed of the reference state) and 0 (ideal gas, no
natural scale, so only the absolute 1e-6 m/s floor). A NaN or negative c^2
(e.g. deep uncut tension) also gives c_min, so c is never 0 or NaN; p is not
sanitised (a NaN pressure must reach the caller's NaN check).
"""

import math

import numba as nb

from ..materials.table import (
    EOS_IDEAL_GAS,
    EOS_JWL,
    EOS_MIE_GRUNEISEN,
    EOS_TILLOTSON,
    JWL_D_CJ,
    MG_C0,
    TILL_A,
)
from . import ideal_gas, jwl, mie_gruneisen, tillotson
from .jwl import cj_state, lighting_times, update_burn_fraction

SOUND_SPEED_FLOOR = 1e-6  # [m/s]
SOUND_SPEED_FLOOR_FRACTION = 1e-2  # of the material's reference speed


@nb.njit(cache=True)
def eos_pressure(eos_type, params, rho0, rho, e, burn):
    """(p [Pa], c [m/s]) for one particle.

    eos_type: EOS id; params: (16,) parameter row; rho0: reference density
    [kg/m^3]; rho [kg/m^3]; e [J/kg] (JWL: includes e0); burn: burn fraction
    (JWL only). Unknown id -> (nan, floor).
    """
    if eos_type == EOS_IDEAL_GAS:
        p, c2 = ideal_gas.pressure_and_c2(params, rho0, rho, e, burn)
        c_ref = 0.0
    elif eos_type == EOS_MIE_GRUNEISEN:
        p, c2 = mie_gruneisen.pressure_and_c2(params, rho0, rho, e, burn)
        c_ref = params[MG_C0]
    elif eos_type == EOS_JWL:
        p, c2 = jwl.pressure_and_c2(params, rho0, rho, e, burn)
        c_ref = params[JWL_D_CJ]
    elif eos_type == EOS_TILLOTSON:
        p, c2 = tillotson.pressure_and_c2(params, rho0, rho, e, burn)
        c_ref = math.sqrt(params[TILL_A] / rho0)
    else:
        return math.nan, SOUND_SPEED_FLOOR
    c_min = max(SOUND_SPEED_FLOOR, SOUND_SPEED_FLOOR_FRACTION * c_ref)
    if c2 > c_min * c_min:  # False for NaN
        return p, math.sqrt(c2)
    return p, c_min


@nb.njit(cache=True, parallel=True)
def compute_pressure(material, rho, e, burn, eos_type, eos_params, density, p_out, c_out):
    """p_out (N,) [Pa] and c_out (N,) [m/s] for every particle (gather, prange).

    material (N,) int; rho (N,); e (N,); burn (N,); eos_type (M,),
    eos_params (M, 16), density (M,) from :class:`MaterialTable`.
    """
    for i in nb.prange(rho.shape[0]):
        m = material[i]
        p, c = eos_pressure(eos_type[m], eos_params[m], density[m], rho[i], e[i], burn[i])
        p_out[i] = p
        c_out[i] = c


__all__ = [
    "eos_pressure",
    "compute_pressure",
    "cj_state",
    "lighting_times",
    "update_burn_fraction",
    "SOUND_SPEED_FLOOR",
    "SOUND_SPEED_FLOOR_FRACTION",
]
