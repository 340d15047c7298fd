"""Tillotson EOS (Tillotson 1962, General Atomics GA-3216), in the form of
Melosh 1989 (*Impact Cratering*, ch. 3 and appendix II) and Benz & Asphaug 1999
(Icarus 142, 5).

With eta = rho / rho0, mu = eta - 1, z = rho0 / rho - 1 and
w = e / (E0 eta^2) + 1:

- condensed (compressed) branch, for rho >= rho0 and for cold expanded states
  (rho < rho0, e <= E_iv):
      p_c = (a + b / w) rho e + A mu + B mu^2
- expanded (vapour) branch, for rho < rho0, e >= E_cv:
      p_e = a rho e + (b rho e / w + A mu exp(-beta z)) exp(-alpha z^2)
- hybrid, rho < rho0 and E_iv < e < E_cv: linear in e between the two,
      p = ((e - E_iv) p_e + (E_cv - e) p_c) / (E_cv - E_iv)
- then p = max(p, pressure_min) (optional tension cut-off, as for
  Mie-Gruneisen; default -inf: none).

The two branches meet at rho = rho0 (z = mu = 0: p_e = p_c = (a + b/w) rho0 e,
and with the same dp/drho|_e, so c^2 is continuous there as well); the hybrid
formula meets p_c at e = E_iv and p_e at e = E_cv. The naming of alpha and beta
is Melosh's and Benz & Asphaug's (beta in the exponent linear in z, alpha in
the one quadratic in z); some codes swap the two names, which matters only
where alpha != beta.

w uses max(e, 0): for e < 0 (below the cold curve, no meaning in this EOS) the
Gruneisen factor a + b/w stays at its cold value a + b instead of growing
towards the pole at e = -E0 eta^2 (as in Reinhardt & Stadel's Tillotson
library; miluphcuda clamps e itself at 0). p stays continuous at e = 0.

Sound speed: c^2 = dp/drho|_e + p / rho^2 dp/de|_rho, the analytic derivatives
of each branch,

    dp_c/drho = a e + b e (3w - 2) / w^2 + (A + 2 B mu) / rho0
    dp_c/de   = (a + b / w^2) rho
    dp_e/drho = a e + exp(-alpha z^2) [b e / w ((3w - 2) / w + 2 alpha z / eta)
                + (A / rho0) exp(-beta z) (1 + mu (beta + 2 alpha z) / eta^2)]
    dp_e/de   = (a + b exp(-alpha z^2) / w^2) rho

and in the hybrid region the exact derivative of the interpolated pressure:
the same interpolation of the branch derivatives, plus (p_e - p_c) / (E_cv -
E_iv) in dp/de from the weight's dependence on e. Like Mie-Gruneisen's, c^2 is
computed from the *uncut* pressure. The floor on c is the dispatcher's (see
:mod:`impactsph.eos`): c >= 0.01 c_ref with c_ref = sqrt(A / rho0), the bulk
sound speed at the reference state, so c^2 >= 1e-4 A / rho0 where the formula
gives less (the cold expanded branch beyond mu = -A / (2B) and the vapour
branch at low e have dp/drho < 0 or ~0). miluphcuda (``cs_limit``, default
sqrt(A / rho0)) and Reinhardt & Stadel floor c at the full sqrt(A / rho0);
this code keeps its one rule for every EOS.

Not built: miluphcuda's ``rho_limit`` (p = 0 for cold expanded states below a
density limit) and Melosh's cut of the cold term below 0.8 rho0; use
``pressure_min`` (e.g. 0) or a failure model for the tension of expanded rock.

Parameter row: 0 A [Pa], 1 B [Pa], 2 E0 [J/kg], 3 E_iv [J/kg], 4 E_cv [J/kg],
5 a [-], 6 b [-], 7 alpha [-], 8 beta [-], 9 pressure_min [Pa].
"""

import math

import numba as nb

from ..materials.table import (
    TILL_A,
    TILL_ALPHA,
    TILL_B,
    TILL_BETA,
    TILL_E0,
    TILL_E_CV,
    TILL_E_IV,
    TILL_LOWER_A,
    TILL_LOWER_B,
    TILL_PRESSURE_MIN,
)


@nb.njit(cache=True, inline="always")
def _condensed(A, B, E0, a, b, rho0, rho, e):
    """(p_c [Pa], dp_c/drho|_e [m^2/s^2], dp_c/de|_rho [kg/m^3])."""
    eta = rho / rho0
    mu = eta - 1.0
    w = max(e, 0.0) / (E0 * eta * eta) + 1.0
    p = (a + b / w) * rho * e + A * mu + B * mu * mu
    dp_drho = a * e + b * e * (3.0 * w - 2.0) / (w * w) + (A + 2.0 * B * mu) / rho0
    dp_de = (a + b / (w * w)) * rho
    return p, dp_drho, dp_de


@nb.njit(cache=True, inline="always")
def _expanded(A, E0, a, b, alpha, beta, rho0, rho, e):
    """(p_e [Pa], dp_e/drho|_e [m^2/s^2], dp_e/de|_rho [kg/m^3]) for rho < rho0."""
    eta = rho / rho0
    mu = eta - 1.0
    z = rho0 / rho - 1.0
    w = max(e, 0.0) / (E0 * eta * eta) + 1.0
    ea = math.exp(-alpha * z * z)
    eb = math.exp(-beta * z)
    p = a * rho * e + (b * rho * e / w + A * mu * eb) * ea
    dp_drho = a * e
    if ea > 0.0:  # both terms vanish with exp(-alpha z^2) (z -> inf underflows to 0)
        dp_drho += ea * (
            b * e / w * ((3.0 * w - 2.0) / w + 2.0 * alpha * z / eta)
            + A / rho0 * eb * (1.0 + mu * (beta + 2.0 * alpha * z) / (eta * eta))
        )
    dp_de = (a + b * ea / (w * w)) * rho
    return p, dp_drho, dp_de


@nb.njit(cache=True, inline="always")
def pressure_and_c2(params, rho0, rho, e, burn):
    """(p [Pa], c^2 [m^2/s^2]); rho0 [kg/m^3] is the reference density, burn is unused."""
    A = params[TILL_A]
    B = params[TILL_B]
    E0 = params[TILL_E0]
    e_iv = params[TILL_E_IV]
    e_cv = params[TILL_E_CV]
    a = params[TILL_LOWER_A]
    b = params[TILL_LOWER_B]
    if rho >= rho0 or e <= e_iv:
        p, dp_drho, dp_de = _condensed(A, B, E0, a, b, rho0, rho, e)
    elif e >= e_cv:
        p, dp_drho, dp_de = _expanded(A, E0, a, b, params[TILL_ALPHA], params[TILL_BETA],
                                      rho0, rho, e)
    else:
        pc, dpc_drho, dpc_de = _condensed(A, B, E0, a, b, rho0, rho, e)
        pe, dpe_drho, dpe_de = _expanded(A, E0, a, b, params[TILL_ALPHA], params[TILL_BETA],
                                         rho0, rho, e)
        span = e_cv - e_iv
        y = (e - e_iv) / span
        p = y * pe + (1.0 - y) * pc
        dp_drho = y * dpe_drho + (1.0 - y) * dpc_drho
        dp_de = y * dpe_de + (1.0 - y) * dpc_de + (pe - pc) / span
    c2 = dp_drho + p / (rho * rho) * dp_de
    pmin = params[TILL_PRESSURE_MIN]
    if p < pmin:
        p = pmin
    return p, c2
