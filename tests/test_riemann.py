"""The exact Riemann solver of tests/riemann.py (the oracle of the Sod verification)
against the exact solutions tabulated by Toro (2009), Riemann Solvers and Numerical
Methods for Fluid Dynamics, 3rd ed., table 4.3 (gamma = 1.4): star pressure and
velocity, and the sampled densities in the star regions.  Toro prints 5-6 significant
figures; the tolerances are half a unit in the last printed digit (Sod: 5e-6)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from riemann import sample, star_state

GAMMA = 1.4

# name: (left (rho, u, p), right (rho, u, p), p*, u*, rho*L, rho*R as Toro prints them)
TORO = {
    "test1_sod": ((1.0, 0.0, 1.0), (0.125, 0.0, 0.1), "0.30313", "0.92745", "0.42632", "0.26557"),
    "test2_123": ((1.0, -2.0, 0.4), (1.0, 2.0, 0.4), "0.00189", "0.00000", "0.02185", "0.02185"),
    "test3_blast": ((1.0, 0.0, 1000.0), (1.0, 0.0, 0.01), "460.894", "19.5975", "0.57506",
                    "5.99924"),
}


def _toro(printed: str):
    """pytest.approx of a printed value to half a unit in its last digit."""
    decimals = len(printed.split(".")[1])
    return pytest.approx(float(printed), abs=0.5001 * 10.0**-decimals)


@pytest.mark.parametrize("name", list(TORO))
def test_star_state_against_toro(name):
    left, right, p_star, u_star, _, _ = TORO[name]
    p, u = star_state(left, right, GAMMA)
    assert p == _toro(p_star)
    assert u == _toro(u_star)


def test_sod_star_state_to_1e_5():
    p, u = star_state((1.0, 0.0, 1.0), (0.125, 0.0, 0.1), GAMMA)
    assert abs(p - 0.30313) < 1e-5 and abs(u - 0.92745) < 1e-5


def _star_speeds(left, right):
    """(left wave's star-side speed, right wave's star-side speed) at t = 1: the
    rarefaction tail or the shock speed on each side, and u*."""
    p, u = star_state(left, right, GAMMA)
    out = []
    for (rho, uk, pk), sign in ((left, -1.0), (right, 1.0)):
        c = math.sqrt(GAMMA * pk / rho)
        if p > pk:  # shock (Toro eqs. 4.52, 4.59)
            out.append(uk + sign * c * math.sqrt((GAMMA + 1) / (2 * GAMMA) * p / pk
                                                 + (GAMMA - 1) / (2 * GAMMA)))
        else:  # rarefaction tail u* -/+ c*
            out.append(u + sign * c * (p / pk) ** ((GAMMA - 1) / (2 * GAMMA)))
    return out[0], out[1], p, u


@pytest.mark.parametrize("name", list(TORO))
def test_sampled_star_regions(name):
    """sample() at t = 1 halfway between the left wave and the contact, and between
    the contact and the right wave: (rho*L, u*, p*) and (rho*R, u*, p*)."""
    left, right, _, _, rho_l, rho_r = TORO[name]
    s_left, s_right, p, u = _star_speeds(left, right)
    assert s_left < u < s_right
    x = np.array([0.5 * (s_left + u), 0.5 * (u + s_right)])
    rho, us, ps = sample(x, 1.0, left, right, GAMMA)
    assert rho[0] == _toro(rho_l)
    assert rho[1] == _toro(rho_r)
    assert np.all(us == u) and np.all(ps == p)
    # the same at another time and origin: the solution is self-similar in (x - x0) / t
    again = sample(0.37 + 0.25 * x, 0.25, left, right, GAMMA, x0=0.37)
    assert np.allclose(again, [rho, us, ps], rtol=1e-12, atol=0.0)


def test_sod_waves_and_fan():
    """Sod at t = 0.2 about x0 = 0.5: the undisturbed states beyond the head of the
    rarefaction (x0 - c_L t) and the shock (Toro: S_R = 1.75216), and inside the fan
    the isentrope p / rho^gamma and the invariant u + 2 c / (gamma - 1) of the left
    state."""
    left, right = (1.0, 0.0, 1.0), (0.125, 0.0, 0.1)
    t, x0 = 0.2, 0.5
    c_l = math.sqrt(GAMMA)
    _, s_shock, p, u = _star_speeds(left, right)
    assert s_shock == pytest.approx(1.75216, abs=0.6e-5)
    x = np.array([x0 - c_l * t - 1e-3, x0 + s_shock * t + 1e-3, x0 + s_shock * t - 1e-3])
    rho, uu, pp = sample(x, t, left, right, GAMMA, x0=x0)
    assert (rho[0], uu[0], pp[0]) == left
    assert (rho[1], uu[1], pp[1]) == right
    assert pp[2] == p and uu[2] == u  # just behind the shock: the star state
    tail = u - c_l * (p / 1.0) ** ((GAMMA - 1) / (2 * GAMMA))
    xf = x0 + t * np.linspace(-c_l + 1e-3, tail - 1e-3, 7)
    rho, uu, pp = sample(xf, t, left, right, GAMMA, x0=x0)
    assert np.all(np.diff(rho) < 0) and np.all(np.diff(uu) > 0)  # expanding, accelerating
    assert np.allclose(pp / rho**GAMMA, 1.0, rtol=1e-12)
    c = np.sqrt(GAMMA * pp / rho)
    assert np.allclose(uu + 2.0 * c / (GAMMA - 1.0), 2.0 * c_l / (GAMMA - 1.0), rtol=1e-12)
    assert np.allclose(uu - c, (xf - x0) / t, rtol=1e-12, atol=1e-12)  # the C- characteristics
