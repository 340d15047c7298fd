"""Yield stress (von Mises, Johnson-Cook) and the radial-return plastic correction.

Johnson-Cook (paper eq. 7; Johnson & Cook 1983):

    Y = (A + B ep^n) (1 + C ln(max(epdot / epdot0, 1))) (1 - T*^m),
    T* = (T - T_room) / (T_melt - T_room) clipped to [0, 1]  (Y = 0 at and above melt).

Radial return (Wilkins 1964): J = sqrt(3/2 S:S) (off-diagonals counted
twice); if J > Y, S <- S Y / J and the equivalent plastic strain grows by
dep = (J - Y) / (3 G).

Temperature (a diagnostic of the energy, no separate heat equation):
T = T_room + (e - e_ref) / cv, with e_ref = 0 (internal energy measured from
0 at room temperature) except for JWL explosives, where e_ref = e0 so the
unreleased chemical energy is not counted as heat. cv = 0 (specific_heat
None in the deck) keeps T = T_room. T is floored at 0 K.
"""

import math

import numba as nb

from ..materials.table import (
    EOS_JWL,
    JC_A,
    JC_B,
    JC_C,
    JC_M,
    JC_MELT_TEMPERATURE,
    JC_N,
    JC_REFERENCE_STRAIN_RATE,
    JWL_E0,
    ST_ROOM_TEMPERATURE,
    ST_YIELD_STRESS,
    STRENGTH_ELASTIC,
    STRENGTH_JOHNSON_COOK,
    STRENGTH_NONE,
    STRENGTH_VON_MISES,
)
from .elastic import shear_modulus


@nb.njit(cache=True, inline="always")
def temperature_from_energy(e, e_ref, specific_heat, room_temperature):
    """T [K] = T_room + (e - e_ref) / cv, T_room if cv <= 0, floored at 0 K."""
    if specific_heat > 0.0:
        t = room_temperature + (e - e_ref) / specific_heat
        return t if t > 0.0 else 0.0
    return room_temperature


@nb.njit(cache=True, inline="always")
def yield_stress(strength_type, params, plastic_strain, plastic_strain_rate, temperature):
    """Flow stress Y [Pa]: none 0, elastic inf, von Mises constant, Johnson-Cook eq. 7.

    plastic_strain [-], plastic_strain_rate [1/s], temperature [K].
    """
    if strength_type == STRENGTH_JOHNSON_COOK:
        troom = params[ST_ROOM_TEMPERATURE]
        tmelt = params[JC_MELT_TEMPERATURE]
        if temperature >= tmelt:
            return 0.0
        tstar = (temperature - troom) / (tmelt - troom)
        thermal = 1.0
        if tstar > 0.0:
            thermal = 1.0 - tstar ** params[JC_M]
        ep = plastic_strain if plastic_strain > 0.0 else 0.0
        ratio = plastic_strain_rate / params[JC_REFERENCE_STRAIN_RATE]
        rate = 1.0
        if ratio > 1.0:
            rate = 1.0 + params[JC_C] * math.log(ratio)
        return (params[JC_A] + params[JC_B] * ep ** params[JC_N]) * rate * thermal
    if strength_type == STRENGTH_VON_MISES:
        return params[ST_YIELD_STRESS]
    if strength_type == STRENGTH_ELASTIC:
        return math.inf
    return 0.0


@nb.njit(cache=True, inline="always")
def von_mises_equivalent(S):
    """J = sqrt(3/2 S:S) [Pa] of a 6-component deviatoric stress."""
    ss = S[0] * S[0] + S[1] * S[1] + S[2] * S[2] + 2.0 * (S[3] * S[3] + S[4] * S[4] + S[5] * S[5])
    return math.sqrt(1.5 * ss)


@nb.njit(cache=True)
def radial_return(S, Y, G):
    """(S_new (6,), dep): S scaled onto the yield surface when J > Y, dep = (J - Y)/(3G)."""
    S_new = S.copy()
    J = von_mises_equivalent(S)
    if J > Y:
        f = Y / J
        for k in range(6):
            S_new[k] = S[k] * f
        return S_new, (J - Y) / (3.0 * G)
    return S_new, 0.0


@nb.njit(cache=True, parallel=True)
def apply_plasticity(
    material,
    S,
    plastic_strain,
    plastic_strain_rate,
    temperature,
    e,
    strength_type,
    strength_params,
    specific_heat,
    dt,
):
    """Plastic correction after a stress update, in place, for every particle.

    For a particle with strength: temperature <- T_room + e / cv, Y from the
    stored plastic strain, plastic strain rate and that temperature, radial
    return of S (N, 6) [Pa], plastic_strain += dep, plastic_strain_rate <-
    dep / dt [1/s]. Hydrodynamic particles get S = 0 and rate 0 and their
    temperature is left alone (use :func:`compute_temperature` for output).
    material (N,) int; e (N,) [J/kg]; strength_type (M,), strength_params
    (M, 16), specific_heat (M,) from the material table; dt [s].
    """
    for i in nb.prange(S.shape[0]):
        plasticity_row(i, material, S, plastic_strain, plastic_strain_rate, temperature, e,
                       strength_type, strength_params, specific_heat, dt)


@nb.njit(cache=True, inline="always")
def plasticity_row(i, material, S, plastic_strain, plastic_strain_rate, temperature, e,
                   strength_type, strength_params, specific_heat, dt):
    """Particle i of :func:`apply_plasticity` (shared with the CUDA path, impactsph.gpu)."""
    m = material[i]
    st = strength_type[m]
    if st == STRENGTH_NONE:
        for k in range(6):
            S[i, k] = 0.0
        plastic_strain_rate[i] = 0.0
        return
    params = strength_params[m]
    T, J, Y = _return_row(i, st, params, S, plastic_strain, plastic_strain_rate, e[i],
                          specific_heat[m])
    temperature[i] = T
    if J > Y:
        G = shear_modulus(st, params)
        dep = (J - Y) / (3.0 * G) if G > 0.0 else 0.0
        plastic_strain[i] += dep
        plastic_strain_rate[i] = dep / dt if dt > 0.0 else 0.0
    else:
        plastic_strain_rate[i] = 0.0


@nb.njit(cache=True, parallel=True)
def return_to_yield(material, S, plastic_strain, plastic_strain_rate, e, strength_type,
                    strength_params, specific_heat):
    """The radial return of :func:`apply_plasticity` on S (N, 6) [Pa] alone, in place:
    the predictor's (the yield stress from the stored plastic strain, its rate and the
    temperature T_room + e / cv, which are read and not written; the corrector's
    apply_plasticity updates them).  S is what apply_plasticity gives, bit for bit."""
    for i in nb.prange(S.shape[0]):
        m = material[i]
        st = strength_type[m]
        if st == STRENGTH_NONE:
            for k in range(6):
                S[i, k] = 0.0
            continue
        _return_row(i, st, strength_params[m], S, plastic_strain, plastic_strain_rate, e[i],
                    specific_heat[m])


@nb.njit(cache=True, inline="always")
def _return_row(i, st, params, S, plastic_strain, plastic_strain_rate, e_i, cv):
    """S[i] onto the yield surface of the stored plastic state, in place: Y from the
    plastic strain, its rate and T = T_room + e_i / cv.  Returns (T, J, Y), J the von
    Mises equivalent before the return."""
    T = temperature_from_energy(e_i, 0.0, cv, params[ST_ROOM_TEMPERATURE])
    Y = yield_stress(st, params, plastic_strain[i], plastic_strain_rate[i], T)
    J = von_mises_equivalent(S[i])
    if J > Y:
        f = Y / J
        for k in range(6):
            S[i, k] *= f
    return T, J, Y


@nb.njit(cache=True, parallel=True)
def compute_temperature(
    material, e, eos_type, eos_params, strength_params, specific_heat, temperature_out
):
    """temperature_out (N,) [K] from e (N,) [J/kg] for every material (see module doc)."""
    for i in nb.prange(e.shape[0]):
        m = material[i]
        e_ref = eos_params[m, JWL_E0] if eos_type[m] == EOS_JWL else 0.0
        temperature_out[i] = temperature_from_energy(
            e[i], e_ref, specific_heat[m], strength_params[m, ST_ROOM_TEMPERATURE]
        )
