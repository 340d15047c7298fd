"""EOS identities: ideal gas, Mie-Gruneisen Hugoniot, JWL CJ point, programmed burn."""

import math

import numpy as np
import pytest

from impactsph.eos import (
    SOUND_SPEED_FLOOR,
    cj_state,
    compute_pressure,
    eos_pressure,
    lighting_times,
    update_burn_fraction,
)
from impactsph.materials.table import (
    EOS_IDEAL_GAS,
    EOS_JWL,
    EOS_MIE_GRUNEISEN,
    JWL_D_CJ,
    JWL_D_CJ_COMPUTED,
    JWL_P_CJ,
    JWL_V_CJ,
    MG_PRESSURE_MIN,
    ST_ROOM_TEMPERATURE,
    STRENGTH_JOHNSON_COOK,
    STRENGTH_NONE,
    build_material_table,
)

AL2024 = {"density": 2785.0, "c0": 5328.0, "s": 1.338, "gamma0": 2.0}
TNT = {
    "A": 371.2e9,
    "B": 3.231e9,
    "R1": 4.15,
    "R2": 0.95,
    "omega": 0.30,
    "e0": 4.29e6,
    "rho0": 1630.0,
}


def mg_material(c0=5328.0, s=1.338, gamma0=2.0, rho0=2785.0, **extra):
    return {
        "density": rho0,
        "specific_heat": 863.0,
        "eos": {"type": "mie_gruneisen", "c0": c0, "s": s, "gamma0": gamma0, **extra},
    }


def tnt_material(e0=TNT["e0"], D_cj=6930.0):
    eos = {"type": "jwl", **{k: TNT[k] for k in ("A", "B", "R1", "R2", "omega")}, "e0": e0}
    if D_cj is not None:
        eos["D_cj"] = D_cj
    return {"density": TNT["rho0"], "specific_heat": None, "eos": eos}


def row(material):
    t = build_material_table({"m": material})
    return t.eos_type[0], t.eos_params[0], t.density[0]


def p_and_c(material, rho, e, burn=1.0):
    et, params, rho0 = row(material)
    return eos_pressure(et, params, rho0, rho, e, burn)


# ---------------------------------------------------------------- table


def test_table_layout_and_defaults():
    jc = {
        "type": "johnson_cook",
        "shear_modulus": 28.6e9,
        "A": 265e6,
        "B": 426e6,
        "n": 0.34,
        "C": 0.015,
        "m": 1.0,
        "reference_strain_rate": 1.0,
        "melt_temperature": 775.0,
        "room_temperature": 300.0,
    }
    mats = {
        "gas": {"density": 1.0, "eos": {"type": "ideal_gas", "gamma": 1.4}},
        "al": {**mg_material(pressure_min=-1e9), "strength": jc},
        "tnt": {**tnt_material(), "strength": "none"},
    }
    t = build_material_table(mats)
    assert t.names == ["gas", "al", "tnt"]
    assert t.eos_type.tolist() == [EOS_IDEAL_GAS, EOS_MIE_GRUNEISEN, EOS_JWL]
    assert t.eos_type.dtype == np.int64 and t.strength_type.dtype == np.int64
    assert t.eos_params.shape == (3, 16) and t.strength_params.shape == (3, 16)
    assert t.strength_type.tolist() == [STRENGTH_NONE, STRENGTH_JOHNSON_COOK, STRENGTH_NONE]
    assert t.eos_params[0, 0] == 1.4
    assert t.eos_params[1, :4].tolist() == [5328.0, 1.338, 2.0, -1e9]
    assert t.strength_params[1, :9].tolist() == [
        28.6e9, 265e6, 426e6, 0.34, 0.015, 1.0, 1.0, 775.0, 300.0
    ]  # fmt: skip
    assert t.strength_params[0, ST_ROOM_TEMPERATURE] == 293.0
    # specific_heat missing / None -> 0 (temperature stays at room temperature)
    assert t.specific_heat.tolist() == [0.0, 863.0, 0.0]
    assert t.density.tolist() == [1.0, 2785.0, 1630.0]
    assert t.eos_params[2, JWL_D_CJ] == 6930.0
    # no cut-off given -> -inf
    assert build_material_table({"a": mg_material()}).eos_params[0, MG_PRESSURE_MIN] == -np.inf


def test_table_errors_name_the_key():
    with pytest.raises(ValueError, match=r"materials\.al\.eos\.s"):
        build_material_table(
            {"al": {"density": 1.0, "eos": {"type": "mie_gruneisen", "c0": 1.0, "gamma0": 2.0}}}
        )
    with pytest.raises(ValueError, match=r"materials\.x\.eos\.type"):
        build_material_table({"x": {"density": 1.0, "eos": {"type": "sesame"}}})
    with pytest.raises(ValueError, match=r"materials\.x\.strength\.yield_stress"):
        build_material_table(
            {"x": {**mg_material(), "strength": {"type": "von_mises", "shear_modulus": 1e9}}}
        )


def test_table_cj_slots_match_cj_state():
    args = [TNT[k] for k in ("A", "B", "R1", "R2", "omega", "e0", "rho0")]
    D, P, rho_cj, _ = cj_state(*args)
    p = build_material_table({"tnt": tnt_material(D_cj=None)}).eos_params[0]
    assert p[JWL_V_CJ] == pytest.approx(TNT["rho0"] / rho_cj, rel=1e-6)
    assert p[JWL_P_CJ] == pytest.approx(P, rel=1e-8)
    assert p[JWL_D_CJ_COMPUTED] == pytest.approx(D, rel=1e-9)
    assert p[JWL_D_CJ] == p[JWL_D_CJ_COMPUTED]  # deck without D_cj -> computed speed


# ---------------------------------------------------------------- ideal gas


def test_ideal_gas_identities():
    gas = {"density": 1.0, "eos": {"type": "ideal_gas", "gamma": 1.4}}
    for rho, e in [(1.0, 2.5), (0.125, 2.0), (3.7, 1e5)]:
        p, c = p_and_c(gas, rho, e)
        assert p == pytest.approx(0.4 * rho * e, rel=1e-14)
        assert c == pytest.approx(math.sqrt(1.4 * p / rho), rel=1e-12)
    # cold gas: p = 0 and the floor keeps c > 0 and finite
    p, c = p_and_c(gas, 1.0, 0.0)
    assert p == 0.0 and c == SOUND_SPEED_FLOOR


# ---------------------------------------------------------------- Mie-Gruneisen


def test_mie_gruneisen_principal_hugoniot():
    mat = mg_material()
    rho0, c0, s = AL2024["density"], AL2024["c0"], AL2024["s"]
    for up in np.linspace(100.0, 4000.0, 40):
        us = c0 + s * up
        rho = rho0 * us / (us - up)
        p, c = p_and_c(mat, rho, 0.5 * up * up)
        assert abs(p / (rho0 * us * up) - 1.0) < 5e-3
        assert abs(p / (rho0 * us * up) - 1.0) < 1e-9  # the form is exact on its Hugoniot
        assert c > c0


def _shock_state(material, up):
    """(Us, p, rho) of the shock that gives a particle velocity ``up`` in ``material``,
    found from the project's EOS alone: the compression eta = 1 - rho0/rho where the EOS
    pressure at the Rankine-Hugoniot energy e = up^2/2 meets the momentum jump
    p = rho0 Us up = rho0 up^2 / eta (mass: Us = up / eta)."""
    from scipy.optimize import brentq

    rho0 = material["density"]

    def mismatch(eta):
        p, _ = p_and_c(material, rho0 / (1.0 - eta), 0.5 * up * up)
        return p - rho0 * up * up / eta

    eta = brentq(mismatch, 1e-4, 0.7, xtol=1e-14, rtol=1e-14)
    return up / eta, rho0 * up * up / eta, rho0 / (1.0 - eta)


def test_mie_gruneisen_symmetric_impact_6150():
    """Al 2024 onto Al 2024 at 6150 m/s, the library material through the project's
    EOS: Us = 9442 m/s and p = 80.9 GPa (Us = c0 + s up with Steinberg's c0, s)."""
    from impactsph.materials import get_material

    us, p, rho = _shock_state(get_material("Al2024-T351"), 6150.0 / 2.0)
    assert us == pytest.approx(9442.0, abs=1.0)
    assert p == pytest.approx(80.9e9, rel=2e-3)
    assert rho == pytest.approx(2785.0 * 9442.0 / (9442.0 - 3075.0), rel=2e-4)


def _isentrope_c2(material, rho, e, burn=1.0, rel=1e-5):
    """Centred difference of p along de = p / rho^2 drho."""
    p, _ = p_and_c(material, rho, e, burn)
    d = rel * rho
    de = p / rho**2 * d
    p_plus, _ = p_and_c(material, rho + d, e + de, burn)
    p_minus, _ = p_and_c(material, rho - d, e - de, burn)
    return (p_plus - p_minus) / (2.0 * d)


@pytest.mark.parametrize(
    "ratio,e", [(1.02, 0.0), (1.1, 1e5), (1.4, 2e6), (1.6, 5e6), (0.95, 0.0), (0.9, 3e4)]
)
def test_mie_gruneisen_sound_speed_is_isentropic_slope(ratio, e):
    mat = mg_material()
    rho = 2785.0 * ratio
    _, c = p_and_c(mat, rho, e)
    assert c**2 == pytest.approx(_isentrope_c2(mat, rho, e), rel=1e-6)


def test_mie_gruneisen_sound_speed_at_reference_is_c0():
    # the compression and tension branches meet with the same slope K0 at rho0
    _, c = p_and_c(mg_material(), 2785.0, 0.0)
    assert c == pytest.approx(5328.0, rel=1e-12)
    _, c_plus = p_and_c(mg_material(), 2785.0 * (1 + 1e-9), 0.0)
    _, c_minus = p_and_c(mg_material(), 2785.0 * (1 - 1e-9), 0.0)
    assert c_plus == pytest.approx(c_minus, rel=1e-7)


def test_mie_gruneisen_tension_branch_is_linear():
    mat = mg_material(gamma0=0.0)  # gamma0 = 0 isolates p_H
    k0 = 2785.0 * 5328.0**2
    for eta in (-0.01, -0.05, -0.2):
        rho = 2785.0 / (1.0 - eta)
        p, _ = p_and_c(mat, rho, 0.0)
        assert p == pytest.approx(k0 * eta, rel=1e-12)
    # and it is not the compression formula mirrored
    eta = 0.05
    p, _ = p_and_c(mat, 2785.0 / (1.0 - eta), 0.0)
    assert p == pytest.approx(k0 * eta / (1 - 1.338 * eta) ** 2, rel=1e-12)
    # with gamma0 the tension pressure keeps its (1 - g eta/2) factor and energy term
    mat2 = mg_material()
    eta, e = -0.05, 1e4
    p, _ = p_and_c(mat2, 2785.0 / (1.0 - eta), e)
    assert p == pytest.approx(k0 * eta * (1 + 0.05) + 2.0 * 2785.0 * e, rel=1e-12)


def test_mie_gruneisen_pressure_min_cutoff():
    mat = mg_material(pressure_min=-1.0e9)
    p, c = p_and_c(mat, 2785.0 * 0.9, 0.0)  # uncut: about -8.6 GPa
    assert p == -1.0e9
    _, c_uncut = p_and_c(mg_material(), 2785.0 * 0.9, 0.0)
    assert c == c_uncut and c > 4000.0
    p, _ = p_and_c(mat, 2785.0 * 0.9999, 0.0)  # above the cut-off: untouched
    assert -1.0e9 < p < 0.0


def test_mie_gruneisen_s_zero_linear_bulk():
    mat = mg_material(s=0.0, gamma0=0.0)
    k0 = 2785.0 * 5328.0**2
    for eta in (-0.1, -0.01, 0.01, 0.1, 0.3):
        p, c = p_and_c(mat, 2785.0 / (1.0 - eta), 0.0)
        assert p == pytest.approx(k0 * eta, rel=1e-12)
        # c^2 = dp/drho = k0 rho0 / rho^2
        assert c == pytest.approx(5328.0 * (1.0 - eta), rel=1e-12)


def test_compute_pressure_matches_scalar_dispatch():
    t = build_material_table(
        {
            "gas": {"density": 1.0, "eos": {"type": "ideal_gas", "gamma": 5.0 / 3.0}},
            "al": mg_material(pressure_min=-2e9),
            "tnt": tnt_material(),
        }
    )
    rng = np.random.default_rng(1)
    n = 300
    material = rng.integers(0, 3, n).astype(np.int32)
    rho = t.density[material] * rng.uniform(0.8, 1.5, n)
    e = rng.uniform(0.0, 1e6, n) + np.where(material == 2, 4.29e6, 0.0)
    burn = rng.uniform(0.0, 1.0, n)
    p = np.empty(n)
    c = np.empty(n)
    compute_pressure(material, rho, e, burn, t.eos_type, t.eos_params, t.density, p, c)
    for i in range(n):
        m = material[i]
        args = (t.eos_type[m], t.eos_params[m], t.density[m], rho[i], e[i], burn[i])
        assert (p[i], c[i]) == eos_pressure(*args)
        pp, cc = eos_pressure.py_func(*args)
        assert p[i] == pytest.approx(pp, rel=1e-12, abs=1e-3) and c[i] == pytest.approx(
            cc, rel=1e-12
        )
    assert np.all(np.isfinite(c)) and np.all(c > 0)
    assert np.all(p[material == 1] >= -2e9)


def test_sound_speed_never_nan_or_zero():
    t = build_material_table({"al": mg_material()})
    for rho in (np.nan, 2785.0 * 0.1):  # garbage and deep uncut tension (c^2 < 0)
        p, c = eos_pressure(t.eos_type[0], t.eos_params[0], t.density[0], rho, 0.0, 0.0)
        assert c == pytest.approx(0.01 * 5328.0)
    assert math.isnan(eos_pressure(t.eos_type[0], t.eos_params[0], 2785.0, np.nan, 0.0, 0.0)[0])


# ---------------------------------------------------------------- JWL


def test_tnt_cj_state():
    D, P, rho_cj, u_cj = cj_state(*[TNT[k] for k in ("A", "B", "R1", "R2", "omega", "e0", "rho0")])
    assert abs(D / 6930.0 - 1.0) < 5e-3
    assert abs(P / 21.0e9 - 1.0) < 1e-2
    assert rho_cj == pytest.approx(2228.0, abs=3.0)
    assert u_cj == pytest.approx(1859.0, abs=5.0)
    # the CJ point is sonic: D = u + c of the products there (EOS and solver agree)
    e_cj = TNT["e0"] + 0.5 * P * (1.0 / TNT["rho0"] - 1.0 / rho_cj)
    p, c = p_and_c(tnt_material(), rho_cj, e_cj, burn=1.0)
    assert p == pytest.approx(P, rel=1e-10)
    assert c == pytest.approx(D - u_cj, rel=1e-8)


def test_tnt_bad_energy_set_fails_the_check():
    args = [TNT[k] for k in ("A", "B", "R1", "R2", "omega")]
    D, P, _, _ = cj_state(*args, 1.0089e10 / TNT["rho0"], TNT["rho0"])
    assert D == pytest.approx(7145.0, abs=10.0)
    assert P == pytest.approx(23.0e9, rel=1e-2)
    assert abs(D / 6930.0 - 1.0) > 5e-3  # the D test above would catch it


def test_jwl_burn_scaling_and_sound_speed():
    mat = tnt_material()
    rho0, e0 = TNT["rho0"], TNT["e0"]
    p0, c_unreacted = p_and_c(mat, rho0, e0, burn=0.0)
    p1, c_products = p_and_c(mat, rho0, e0, burn=1.0)
    assert p0 == 0.0
    assert c_unreacted == c_products and c_products > 3000.0
    # constant-volume explosion state of the products at rho0
    A, B, R1, R2, w = (TNT[k] for k in ("A", "B", "R1", "R2", "omega"))
    expected = A * (1 - w / R1) * math.exp(-R1) + B * (1 - w / R2) * math.exp(-R2) + w * rho0 * e0
    assert p1 == pytest.approx(expected, rel=1e-12)
    p_half, _ = p_and_c(mat, rho0, e0, burn=0.5)
    assert p_half == pytest.approx(0.5 * p1, rel=1e-14)
    for ratio, e in [(1.0, e0), (1.37, 5.0e6), (0.5, 3.0e6), (0.1, 1.0e6)]:
        _, c = p_and_c(mat, rho0 * ratio, e)
        assert c**2 == pytest.approx(_isentrope_c2(mat, rho0 * ratio, e), rel=1e-6)


def test_lighting_times_two_points():
    rng = np.random.default_rng(3)
    x = rng.uniform(-0.05, 0.05, (500, 2))
    points = np.array([[-0.05, 0.0], [0.05, 0.02]])
    t = lighting_times(x, points, 1e-6, 6930.0)
    d = np.min(np.linalg.norm(x[:, None, :] - points[None, :, :], axis=2), axis=1)
    np.testing.assert_allclose(t, 1e-6 + d / 6930.0, rtol=1e-14)
    # each point lights its own side: both points are nearest for some particles
    nearest = np.argmin(np.linalg.norm(x[:, None, :] - points[None, :, :], axis=2), axis=1)
    assert 0 < nearest.sum() < len(x)
    assert lighting_times(np.zeros((3, 1)), np.array([[0.01]]), 0.0, 5000.0)[0] == pytest.approx(
        2e-6
    )
    assert np.all(np.isinf(lighting_times(x, np.zeros((0, 2)), 0.0, 6930.0)))


def _burn_setup():
    t = build_material_table({"tnt": tnt_material(), "al": mg_material()})
    n = 4
    material = np.array([0, 0, 0, 1], dtype=np.int32)
    light = np.array([1e-6, 2e-6, np.inf, 0.0])
    h = np.full(n, 1e-3)
    rho = np.array([1630.0, 1630.0, 2000.0, 2785.0])
    return t, material, light, h, rho


def test_burn_fraction_rises_monotone_after_lighting():
    t, material, light, h, rho = _burn_setup()
    burn = np.zeros(4)
    width = 2.0
    rise = width * h[0] / 6930.0  # time to burn completely
    history = []
    for time in np.linspace(0.0, 2e-6 + 3 * rise, 400):
        update_burn_fraction(
            time, light, h, rho, material, t.eos_type, t.eos_params, t.density, width, burn
        )
        history.append(burn.copy())
        if time <= light[0]:
            assert burn[0] == 0.0
        if time <= light[1]:
            assert burn[1] == 0.0
        if light[0] < time < light[0] + rise:
            assert burn[0] == pytest.approx((time - light[0]) / rise, rel=1e-9)
    history = np.array(history)
    assert np.all(np.diff(history, axis=0) >= 0.0)
    assert burn[0] == 1.0 and burn[1] == 1.0
    assert burn[2] == 0.0  # never lit, even though compressed
    assert burn[3] == 0.0  # not an explosive: untouched


def test_burn_fraction_beta_term_and_no_decrease():
    t, material, light, h, rho = _burn_setup()
    v_cj = t.eos_params[0, JWL_V_CJ]
    burn = np.zeros(4)
    light = np.array([0.0, 10.0, np.inf, np.inf])
    rho = np.array([1630.0 / (1.0 - 0.5 * (1.0 - v_cj)), 2200.0, 2000.0, 2785.0])
    # just after lighting the time term is tiny; compression halfway to CJ gives 0.5
    update_burn_fraction(
        1e-12, light, h, rho, material, t.eos_type, t.eos_params, t.density, 3.0, burn
    )
    assert burn[0] == pytest.approx(0.5, rel=1e-9)
    # compressed but not yet lit: the beta term acts ahead of the lighting time
    assert burn[1] == pytest.approx((1.0 - 1630.0 / 2200.0) / (1.0 - v_cj), rel=1e-9)
    # expansion afterwards does not un-burn
    rho[0] = 1000.0
    update_burn_fraction(
        2e-12, light, h, rho, material, t.eos_type, t.eos_params, t.density, 3.0, burn
    )
    assert burn[0] == pytest.approx(0.5, rel=1e-9)
    # beyond CJ compression the fraction is capped at 1
    rho[0] = 2400.0
    update_burn_fraction(
        3e-12, light, h, rho, material, t.eos_type, t.eos_params, t.density, 3.0, burn
    )
    assert burn[0] == 1.0


def test_mie_gruneisen_beyond_the_hugoniot_pole_stays_finite_and_monotone():
    # 1 - s eta is frozen at 0.01 near eta = 1/s (rho/rho0 ~ 3.96 for s = 1.338)
    mat = mg_material()
    ratios = np.linspace(3.0, 6.0, 301)
    p = np.array([p_and_c(mat, 2785.0 * r, 0.0)[0] for r in ratios])
    assert np.all(np.isfinite(p)) and np.all(np.diff(p) > 0.0)
    eta_f = 0.99 / 1.338
    k0 = 2785.0 * 5328.0**2
    p_at = p_and_c(mat, 2785.0 / (1.0 - eta_f), 0.0)[0]
    assert p_at == pytest.approx(k0 * eta_f / 0.01**2 * (1.0 - eta_f), rel=1e-9)
