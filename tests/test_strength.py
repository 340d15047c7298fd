"""Jaumann rate, radial return and Johnson-Cook yield against closed forms."""

import math

import numpy as np
import pytest

from impactsph.eos import eos_pressure
from impactsph.materials.table import (
    STRENGTH_ELASTIC,
    STRENGTH_JOHNSON_COOK,
    STRENGTH_NONE,
    STRENGTH_VON_MISES,
    build_material_table,
)
from impactsph.strength import (
    apply_plasticity,
    compute_temperature,
    hel,
    jaumann_rate,
    longitudinal_wave_speed,
    radial_return,
    return_to_yield,
    shear_modulus,
    stress_rates,
    von_mises_equivalent,
    yield_stress,
)

IDX = [(0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (2, 0)]
G_AL = 28.6e9
Y_AL = 300e6
JC_AL = {
    "type": "johnson_cook",
    "shear_modulus": G_AL,
    "A": 265e6,
    "B": 426e6,
    "n": 0.34,
    "C": 0.015,
    "m": 1.0,
    "reference_strain_rate": 1.0,
    "melt_temperature": 775.0,
    "room_temperature": 293.0,
}


def to_matrix(s):
    m = np.empty((3, 3))
    for k, (a, b) in enumerate(IDX):
        m[a, b] = m[b, a] = s[k]
    return m


def to_voigt(m):
    return np.array([m[a, b] for a, b in IDX])


def random_deviator(rng, scale=1e8):
    a = rng.normal(size=(3, 3)) * scale
    a = 0.5 * (a + a.T)
    return to_voigt(a - np.trace(a) / 3.0 * np.eye(3))


def material(strength, cv=863.0, eos=None):
    return {
        "density": 2785.0,
        "specific_heat": cv,
        "eos": eos or {"type": "mie_gruneisen", "c0": 5328.0, "s": 1.338, "gamma0": 2.0},
        "strength": strength,
    }


def rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k, k


# ---------------------------------------------------------------- Jaumann rate


def test_jaumann_rate_matches_matrix_formula_and_is_traceless():
    rng = np.random.default_rng(0)
    for _ in range(50):
        S = random_deviator(rng)
        L = rng.normal(size=(3, 3)) * 1e4
        G = 27e9
        dS = jaumann_rate(S, L, G)
        D = 0.5 * (L + L.T)
        W = 0.5 * (L - L.T)
        Sm = to_matrix(S)
        expected = 2 * G * (D - np.trace(D) / 3 * np.eye(3)) + Sm @ W.T + W @ Sm
        np.testing.assert_allclose(
            dS, to_voigt(expected), rtol=1e-12, atol=1e-12 * np.abs(expected).max()
        )
        assert abs(dS[0] + dS[1] + dS[2]) < 1e-12 * np.abs(dS).max()


@pytest.mark.parametrize("axis", [(0, 0, 1), (1, 2, -0.5)])
def test_jaumann_rate_is_objective_under_rigid_rotation(axis):
    """Quarter turn at constant spin (RK4): S -> R S R^T."""
    rng = np.random.default_rng(1)
    S0 = random_deviator(rng)
    omega = 1.0e5  # [rad/s]
    _, k = rotation(axis, 0.0)
    L = omega * k  # v = omega x (axis x x): L = omega K, antisymmetric
    t_end = 0.5 * math.pi / omega
    n = 200
    dt = t_end / n
    S = S0.copy()
    G = 27e9  # D = 0, so G must not matter
    for _ in range(n):
        k1 = jaumann_rate(S, L, G)
        k2 = jaumann_rate(S + 0.5 * dt * k1, L, G)
        k3 = jaumann_rate(S + 0.5 * dt * k2, L, G)
        k4 = jaumann_rate(S + dt * k3, L, G)
        S = S + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    R, _ = rotation(axis, omega * t_end)
    expected = to_voigt(R @ to_matrix(S0) @ R.T)
    scale = np.abs(S0).max()
    assert np.abs(S - expected).max() < 1e-8 * scale
    # the opposite sense of rotation is far off: the test can tell the sign
    wrong = to_voigt(R.T @ to_matrix(S0) @ R)
    assert np.abs(S - wrong).max() > 1e-2 * scale
    # invariants are kept
    assert von_mises_equivalent(S) == pytest.approx(von_mises_equivalent(S0), rel=1e-8)


def test_stress_rates_kernel_dispatch():
    t = build_material_table(
        {
            "hydro": material("none"),
            "al": material({"type": "elastic", "shear_modulus": G_AL}),
        }
    )
    rng = np.random.default_rng(2)
    n = 20
    mat = (np.arange(n) % 2).astype(np.int32)
    S = np.array([random_deviator(rng) for _ in range(n)])
    L = rng.normal(size=(n, 3, 3)) * 1e3
    dS = np.full((n, 6), np.nan)
    stress_rates(mat, S, L, t.strength_type, t.strength_params, dS)
    for i in range(n):
        if mat[i] == 0:
            assert np.all(dS[i] == 0.0)
        else:
            np.testing.assert_allclose(dS[i], jaumann_rate(S[i], L[i], G_AL), rtol=1e-14)
    assert shear_modulus(STRENGTH_NONE, t.strength_params[0]) == 0.0
    assert shear_modulus(STRENGTH_ELASTIC, t.strength_params[1]) == G_AL


# ---------------------------------------------------------------- radial return


def test_radial_return_closed_form():
    rng = np.random.default_rng(4)
    for _ in range(20):
        S = random_deviator(rng, 5e8)
        J = von_mises_equivalent(S)
        assert J == pytest.approx(math.sqrt(1.5 * np.sum(to_matrix(S) ** 2)), rel=1e-12)
        Y = 0.5 * J
        S_new, dep = radial_return(S, Y, G_AL)
        assert von_mises_equivalent(S_new) == pytest.approx(Y, rel=1e-12)
        np.testing.assert_allclose(S_new, S * Y / J, rtol=1e-14)
        assert dep == pytest.approx((J - Y) / (3 * G_AL), rel=1e-12)
        S_same, dep0 = radial_return(S, 1.01 * J, G_AL)
        assert dep0 == 0.0 and np.array_equal(S_same, S)


def _drive(strength, L, rate, strain_end, n_steps, e=0.0):
    """Single particle: forward Euler on S with the Jaumann rate, then plasticity.

    Returns (strain = rate * t, S, ep, epdot) after each step.
    """
    t = build_material_table({"m": material(strength)})
    mat = np.zeros(1, dtype=np.int32)
    S = np.zeros((1, 6))
    ep = np.zeros(1)
    epdot = np.zeros(1)
    temp = np.zeros(1)
    energy = np.full(1, e)
    dt = strain_end / rate / n_steps
    dS = np.zeros((1, 6))
    out = []
    for k in range(1, n_steps + 1):
        stress_rates(mat, S, L[None], t.strength_type, t.strength_params, dS)
        S += dt * dS
        apply_plasticity(
            mat, S, ep, epdot, temp, energy, t.strength_type, t.strength_params, t.specific_heat, dt
        )
        out.append((k * dt * rate, S[0].copy(), ep[0], epdot[0]))
    return out


def test_uniaxial_strain_von_mises_closed_form():
    epsdot = -1.0e4  # compression
    L = np.diag([epsdot, 0.0, 0.0])
    strength = {"type": "von_mises", "shear_modulus": G_AL, "yield_stress": Y_AL}
    eps_y = Y_AL / (2 * G_AL)  # |S_xx| = 4G/3 eps reaches 2Y/3
    path = _drive(strength, L, abs(epsdot), 4 * eps_y, 400)
    for strain, S, ep, epdot in path:
        sxx_closed = -min(4 * G_AL / 3 * strain, 2 * Y_AL / 3)
        assert S[0] == pytest.approx(sxx_closed, rel=1e-9)
        assert S[1] == pytest.approx(-0.5 * S[0], rel=1e-9) and S[2] == pytest.approx(
            S[1], rel=1e-12
        )
        assert np.all(S[3:] == 0.0)
        ep_closed = max(0.0, 2.0 / 3.0 * (strain - eps_y))
        assert ep == pytest.approx(ep_closed, rel=1e-6, abs=1e-12)
        if strain > eps_y * 1.01:
            assert epdot == pytest.approx(2.0 / 3.0 * abs(epsdot), rel=1e-6)
    assert path[-1][1][0] == pytest.approx(-2 * Y_AL / 3, rel=1e-12)


def test_pure_shear_von_mises_closed_form():
    gdot = 2.0e4  # engineering shear rate: L_xy = L_yx = gdot / 2, no spin
    L = np.zeros((3, 3))
    L[0, 1] = L[1, 0] = 0.5 * gdot
    strength = {"type": "von_mises", "shear_modulus": G_AL, "yield_stress": Y_AL}
    gamma_y = Y_AL / (math.sqrt(3) * G_AL)
    for gamma, S, ep, _ in _drive(strength, L, gdot, 3 * gamma_y, 300):
        assert S[3] == pytest.approx(min(G_AL * gamma, Y_AL / math.sqrt(3)), rel=1e-9)
        assert np.all(S[[0, 1, 2, 4, 5]] == 0.0)
        assert ep == pytest.approx(max(0.0, (gamma - gamma_y) / math.sqrt(3)), rel=1e-6, abs=1e-12)


def test_elastic_never_yields():
    L = np.diag([-1.0e4, 0.0, 0.0])
    path = _drive({"type": "elastic", "shear_modulus": G_AL}, L, 1.0e4, 0.05, 50)
    strain, S, ep, _ = path[-1]
    assert S[0] == pytest.approx(-4 * G_AL / 3 * strain, rel=1e-9)
    assert ep == 0.0


def test_hel_and_longitudinal_wave_speed_from_uniaxial_path():
    """Total stress -p + S_xx of a linear-bulk solid at first yield = HEL; slope = rho0 c_L^2."""
    rho0, c0 = 2785.0, 5328.0
    K = rho0 * c0**2
    eos = {"type": "mie_gruneisen", "c0": c0, "s": 0.0, "gamma0": 0.0}
    t = build_material_table(
        {"m": material({"type": "von_mises", "shear_modulus": G_AL, "yield_stress": Y_AL}, eos=eos)}
    )
    eps_y = Y_AL / (2 * G_AL)

    def sigma_xx(strain):  # uniaxial compression by engineering strain `strain`
        rho = rho0 / (1.0 - strain)
        p, _ = eos_pressure(t.eos_type[0], t.eos_params[0], rho0, rho, 0.0, 0.0)
        sxx = -min(4 * G_AL / 3 * strain, 2 * Y_AL / 3)
        return -p + sxx

    assert -sigma_xx(eps_y) == pytest.approx(hel(K, G_AL, Y_AL), rel=1e-12)
    assert hel(K, G_AL, Y_AL) == pytest.approx(Y_AL * (K + 4 * G_AL / 3) / (2 * G_AL))
    d = 1e-6 * eps_y
    slope = -(sigma_xx(0.5 * eps_y + d) - sigma_xx(0.5 * eps_y - d)) / (2 * d)
    assert math.sqrt(slope / rho0) == pytest.approx(
        longitudinal_wave_speed(K, G_AL, rho0), rel=1e-6
    )
    assert longitudinal_wave_speed(K, G_AL, rho0) == pytest.approx(6486.9, rel=1e-5)


# ---------------------------------------------------------------- Johnson-Cook


def jc_eq7(ep, epdot, T, A=265e6, B=426e6, n=0.34, C=0.015, m=1.0, tm=775.0, tr=293.0):
    tstar = min(max((T - tr) / (tm - tr), 0.0), 1.0)
    return (A + B * ep**n) * (1 + C * math.log(max(epdot, 1.0))) * (1 - tstar**m)


def test_johnson_cook_equals_eq7():
    p = build_material_table({"m": material(JC_AL)}).strength_params[0]
    cases = [
        (0.0, 0.0, 293.0, 265e6),
        (0.1, 1.0, 293.0, 265e6 + 426e6 * 0.1**0.34),
        (0.5, 1e4, 500.0, None),
        (1.2, 0.5, 700.0, None),
        (0.2, 1e5, 200.0, None),  # below room temperature: no thermal softening
    ]
    for ep, epdot, T, closed in cases:
        Y = yield_stress(STRENGTH_JOHNSON_COOK, p, ep, epdot, T)
        assert Y == pytest.approx(jc_eq7(ep, epdot, T), rel=1e-12)
        if closed is not None:
            assert Y == pytest.approx(closed, rel=1e-12)
    y = yield_stress(STRENGTH_JOHNSON_COOK, p, 0.5, 1e4, 500.0)
    by_hand = (265e6 + 426e6 * 0.5**0.34) * (1 + 0.015 * math.log(1e4)) * (1 - (207 / 482))
    assert y == pytest.approx(by_hand, rel=1e-12)
    # copper-like exponent m != 1 and the melt
    cu = dict(JC_AL, A=90e6, B=292e6, n=0.31, C=0.025, m=1.09, melt_temperature=1356.0)
    pc = build_material_table({"cu": material(cu)}).strength_params[0]
    y = yield_stress(STRENGTH_JOHNSON_COOK, pc, 0.3, 100.0, 800.0)
    assert y == pytest.approx(
        jc_eq7(0.3, 100.0, 800.0, 90e6, 292e6, 0.31, 0.025, 1.09, 1356.0), rel=1e-12
    )
    for T in (1356.0, 1400.0, 5000.0):
        assert yield_stress(STRENGTH_JOHNSON_COOK, pc, 0.3, 100.0, T) == 0.0
    assert yield_stress(STRENGTH_JOHNSON_COOK, pc, 0.3, 100.0, 1355.0) > 0.0


def test_yield_stress_simple_models():
    row = np.zeros(16)
    row[0], row[1] = G_AL, Y_AL
    assert yield_stress(STRENGTH_NONE, row, 0.1, 1.0, 300.0) == 0.0
    assert yield_stress(STRENGTH_ELASTIC, row, 0.1, 1.0, 300.0) == math.inf
    assert yield_stress(STRENGTH_VON_MISES, row, 0.1, 1e6, 3000.0) == Y_AL


def test_apply_plasticity_temperature_melt_and_hydro():
    t = build_material_table(
        {
            "jc": material(JC_AL, cv=863.0),
            "jc_cold": material(JC_AL, cv=None),
            "hydro": material("none"),
        }
    )
    mat = np.array([0, 0, 1, 2], dtype=np.int32)
    rng = np.random.default_rng(5)
    S = np.array([random_deviator(rng, 1e9) for _ in range(4)])
    S0 = S.copy()
    ep = np.array([0.1, 0.0, 0.0, 0.0])
    epdot = np.array([10.0, 0.0, 0.0, 0.0])
    temp = np.full(4, -1.0)
    e_melt = 863.0 * (775.0 - 293.0)
    e = np.array([1.0e5, e_melt, e_melt, 1e5])
    dt = 1e-8
    apply_plasticity(
        mat, S, ep, epdot, temp, e, t.strength_type, t.strength_params, t.specific_heat, dt
    )
    assert temp[0] == pytest.approx(293.0 + 1e5 / 863.0)
    assert temp[1] == pytest.approx(775.0)
    assert temp[2] == 293.0  # no specific heat: stays at room temperature
    assert temp[3] == -1.0  # hydrodynamic: untouched
    Y0 = jc_eq7(0.1, 10.0, temp[0])
    J0 = von_mises_equivalent(S0[0])
    assert J0 > Y0
    assert von_mises_equivalent(S[0]) == pytest.approx(Y0, rel=1e-12)
    assert ep[0] == pytest.approx(0.1 + (J0 - Y0) / (3 * G_AL), rel=1e-12)
    assert epdot[0] == pytest.approx((J0 - Y0) / (3 * G_AL) / dt, rel=1e-12)
    assert np.all(S[1] == 0.0)  # molten: no deviatoric stress
    assert ep[1] == pytest.approx(von_mises_equivalent(S0[1]) / (3 * G_AL), rel=1e-12)
    assert np.all(S[3] == 0.0) and epdot[3] == 0.0
    # cold particle at room temperature: Y = A (ep = 0, rate 0)
    assert von_mises_equivalent(S[2]) == pytest.approx(265e6, rel=1e-12)


def test_return_to_yield_is_apply_plasticitys_stress_alone():
    """The predictor's return: the same S as apply_plasticity bit for bit (elastic, plastic,
    molten and hydrodynamic particles), and the plastic strain, its rate and the
    temperature left as they were."""
    t = build_material_table(
        {"jc": material(JC_AL, cv=863.0),
         "vm": material({"type": "von_mises", "shear_modulus": G_AL, "yield_stress": Y_AL}),
         "hydro": material("none")}
    )
    rng = np.random.default_rng(11)
    n = 200
    mat = rng.integers(0, 3, n).astype(np.int32)
    S = np.array([random_deviator(rng, rng.uniform(1e7, 2e9)) for _ in range(n)])
    ep = rng.uniform(0.0, 0.5, n)
    epdot = rng.uniform(0.0, 1e5, n)
    temp = rng.uniform(293.0, 500.0, n)
    e = rng.uniform(0.0, 5e5, n)
    S_ref, ep_ref, epdot_ref, temp_ref = S.copy(), ep.copy(), epdot.copy(), temp.copy()
    apply_plasticity(mat, S_ref, ep_ref, epdot_ref, temp_ref, e, t.strength_type,
                     t.strength_params, t.specific_heat, 1e-8)
    kept = (ep.copy(), epdot.copy(), temp.copy())
    return_to_yield(mat, S, ep, epdot, e, t.strength_type, t.strength_params, t.specific_heat)
    np.testing.assert_array_equal(S, S_ref)
    for a, b in zip((ep, epdot, temp), kept):
        np.testing.assert_array_equal(a, b)
    assert np.any(ep_ref != ep)  # some particles did yield
    assert np.any(np.all(S == 0.0, axis=1)) and np.any(np.all(S != 0.0, axis=1))


def test_compute_temperature_all_materials():
    t = build_material_table(
        {
            "al": material(JC_AL, cv=863.0),
            "tnt": {
                "density": 1630.0,
                "specific_heat": 1000.0,
                "eos": {
                    "type": "jwl",
                    "A": 371.2e9,
                    "B": 3.231e9,
                    "R1": 4.15,
                    "R2": 0.95,
                    "omega": 0.3,
                    "e0": 4.29e6,
                    "D_cj": 6930.0,
                },
            },
            "gas": {"density": 1.0, "eos": {"type": "ideal_gas", "gamma": 1.4}},
        }
    )
    mat = np.array([0, 1, 1, 2], dtype=np.int32)
    e = np.array([8630.0, 4.29e6, 4.29e6 + 2e5, 1e6])
    out = np.zeros(4)
    compute_temperature(mat, e, t.eos_type, t.eos_params, t.strength_params, t.specific_heat, out)
    np.testing.assert_allclose(out, [303.0, 293.0, 493.0, 293.0], rtol=1e-12)
    # strongly cooled state is floored at 0 K
    compute_temperature(
        mat[:1],
        np.array([-1e9]),
        t.eos_type,
        t.eos_params,
        t.strength_params,
        t.specific_heat,
        out[:1],
    )
    assert out[0] == 0.0
