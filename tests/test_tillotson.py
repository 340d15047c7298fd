"""Tillotson EOS (Tillotson 1962; Melosh 1989 ch. 3; Benz & Asphaug 1999).

Known answers: the paper's formulas evaluated here with numpy, independently of the
compiled kernel; p(rho0, 0) = 0; continuity of p across rho = rho0 and across E_iv /
E_cv; c^2 = dp/drho along an isentrope (de = p / rho^2 drho) by centred differences;
c^2 = A / rho0 at the reference state; a 1D symmetric basalt plate impact against the
Rankine-Hugoniot jump solved here with the same formulas (scipy brentq)."""

import copy
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import load_example
from runhelp import load_script
from scipy.optimize import brentq

from impactsph import Simulation, materials
from impactsph.deck import DeckError, load_deck
from impactsph.eos import compute_pressure, eos_pressure
from impactsph.materials.table import (
    EOS_TILLOTSON,
    TILL_PRESSURE_MIN,
    build_material_table,
)

ROOT = Path(__file__).resolve().parents[1]
sv = load_script("solid_verification")

# Benz & Asphaug 1999 basalt (the library's numbers, typed again here)
BASALT = dict(rho0=2700.0, A=26.7e9, B=26.7e9, E0=487.0e6, E_iv=4.72e6, E_cv=18.2e6,
              a=0.5, b=1.5, alpha=5.0, beta=5.0)
# Tillotson 1962 aluminium
ALUMINUM = dict(rho0=2700.0, A=75.2e9, B=65.0e9, E0=5.0e6, E_iv=3.0e6, E_cv=13.9e6,
                a=0.5, b=1.63, alpha=5.0, beta=5.0)
# alpha != beta, so that a swap of the two exponents would show
SWAPPED = dict(BASALT, alpha=10.0, beta=5.0)


# ------------------------------------------------------- the paper's formulas, numpy


def p_condensed(c, rho, e):
    """Melosh 1989 eq. (AII.4) / Benz & Asphaug 1999 eq. (4): compressed and cold expanded."""
    eta = rho / c["rho0"]
    mu = eta - 1.0
    w = e / (c["E0"] * eta**2) + 1.0
    return (c["a"] + c["b"] / w) * rho * e + c["A"] * mu + c["B"] * mu**2


def p_expanded(c, rho, e):
    """Melosh 1989 eq. (AII.5) / Benz & Asphaug 1999 eq. (5): expanded hot states."""
    eta = rho / c["rho0"]
    mu = eta - 1.0
    z = c["rho0"] / rho - 1.0
    w = e / (c["E0"] * eta**2) + 1.0
    return c["a"] * rho * e + (c["b"] * rho * e / w + c["A"] * mu * np.exp(-c["beta"] * z)) * np.exp(
        -c["alpha"] * z**2
    )


def p_paper(c, rho, e):
    if rho >= c["rho0"] or e <= c["E_iv"]:
        return p_condensed(c, rho, e)
    if e >= c["E_cv"]:
        return p_expanded(c, rho, e)
    return ((e - c["E_iv"]) * p_expanded(c, rho, e) + (c["E_cv"] - e) * p_condensed(c, rho, e)) / (
        c["E_cv"] - c["E_iv"]
    )


def material(c, **extra):
    eos = {"type": "tillotson", **{k: v for k, v in c.items() if k != "rho0"}, **extra}
    return {"density": c["rho0"], "eos": eos}


def p_and_c(c, rho, e, **extra):
    t = build_material_table({"m": material(c, **extra)})
    return eos_pressure(t.eos_type[0], t.eos_params[0], t.density[0], rho, e, 1.0)


def region(c, rho, e):
    if rho >= c["rho0"] or e <= c["E_iv"]:
        return "condensed"
    return "expanded" if e >= c["E_cv"] else "hybrid"


# (rho / rho0, e [J/kg]) in every region, for both materials
POINTS = {
    "basalt": (BASALT, [(1.3, 0.0), (1.2, 1.0e6), (1.05, 3.0e7), (0.95, 1.0e5), (0.9, 4.0e6),
                        (0.8, 1.0e7), (0.95, 1.5e7), (0.6, 3.0e7), (0.3, 5.0e7), (0.9, 2.0e8)]),
    "aluminum": (ALUMINUM, [(1.5, 2.0e6), (0.97, 1.0e6), (0.85, 8.0e6), (0.7, 2.0e7),
                            (0.4, 1.0e8)]),
    "alpha_ne_beta": (SWAPPED, [(0.7, 2.5e7), (0.8, 1.0e7)]),
}
CASES = [(name, c, r, e) for name, (c, pts) in POINTS.items() for r, e in pts]
IDS = [f"{name}-{r}-{e:g}" for name, _, r, e in CASES]


def test_points_cover_every_region():
    seen = {region(c, r * c["rho0"], e) for _, c, r, e in CASES}
    assert seen == {"condensed", "expanded", "hybrid"}


@pytest.mark.parametrize("name,c,ratio,e", CASES, ids=IDS)
def test_pressure_is_the_paper_formula(name, c, ratio, e):
    rho = ratio * c["rho0"]
    p, _ = p_and_c(c, rho, e)
    assert p == pytest.approx(p_paper(c, rho, e), rel=1e-12, abs=1e-3)


def test_table_slots_and_library_materials():
    t = build_material_table({"b": materials.get_material("basalt_tillotson"),
                              "al": materials.get_material("aluminum_tillotson")})
    assert t.eos_type.tolist() == [EOS_TILLOTSON, EOS_TILLOTSON]
    assert t.eos_params[0, :9].tolist() == [26.7e9, 26.7e9, 487.0e6, 4.72e6, 18.2e6,
                                            0.5, 1.5, 5.0, 5.0]
    assert t.eos_params[1, :9].tolist() == [75.2e9, 65.0e9, 5.0e6, 3.0e6, 13.9e6,
                                            0.5, 1.63, 5.0, 5.0]
    assert t.eos_params[0, TILL_PRESSURE_MIN] == -np.inf  # no cut-off unless asked
    assert t.density.tolist() == [2700.0, 2700.0]
    basalt = materials.get_material("basalt")  # the alias
    assert basalt["strength"] == {"type": "von_mises", "shear_modulus": 22.7e9,
                                  "yield_stress": 3.5e9}
    assert "unverified" in materials.get_material("aluminum_tillotson")["sources"]["eos.E_cv"]
    one = materials.describe("aluminum_tillotson")
    assert "E_cv" in one and "1.39e+07 J/kg" in one and "unverified" in one


# ------------------------------------------------------------ reference state


@pytest.mark.parametrize("c", [BASALT, ALUMINUM], ids=["basalt", "aluminum"])
def test_reference_state_has_zero_pressure_and_bulk_sound_speed(c):
    p, cs = p_and_c(c, c["rho0"], 0.0)
    assert p == 0.0
    # small-strain limit: c^2 -> A / rho0, p -> A mu
    assert cs**2 == pytest.approx(c["A"] / c["rho0"], rel=1e-12)
    for mu in (1e-6, -1e-6):
        p, cs = p_and_c(c, c["rho0"] * (1.0 + mu), 0.0)
        assert p == pytest.approx(c["A"] * mu, rel=1e-5)
        assert cs**2 == pytest.approx(c["A"] / c["rho0"], rel=1e-5)


# ---------------------------------------------------------------- continuity


@pytest.mark.parametrize("e", [0.0, 1.0e6, 1.0e7, 3.0e7, 1.0e8])
@pytest.mark.parametrize("c", [BASALT, ALUMINUM, SWAPPED], ids=["basalt", "aluminum", "swapped"])
def test_continuous_across_rho0(c, e):
    """At rho = rho0 the condensed branch (above) meets the expanded or hybrid one
    (below); with the same slope, so c is continuous too."""
    rho0 = c["rho0"]
    below = np.nextafter(rho0, 0.0)
    p_at, c_at = p_and_c(c, rho0, e)
    p_below, c_below = p_and_c(c, below, e)
    assert region(c, rho0, e) == "condensed"
    if e > c["E_iv"]:
        assert region(c, below, e) != "condensed"
    assert abs(p_at - p_below) <= 1e-9 * c["A"]
    assert c_at == pytest.approx(c_below, rel=1e-6)
    # a step of 1e-6 rho0 changes p by about A 1e-6, not by a jump
    p_lo, _ = p_and_c(c, rho0 * (1 - 1e-6), e)
    p_hi, _ = p_and_c(c, rho0 * (1 + 1e-6), e)
    assert 0.0 < p_hi - p_lo < 4e-6 * c["A"] + 4e-6 * rho0 * e * (c["a"] + c["b"])


@pytest.mark.parametrize("ratio", [0.95, 0.8, 0.6, 0.3])
@pytest.mark.parametrize("c", [BASALT, ALUMINUM], ids=["basalt", "aluminum"])
def test_hybrid_meets_each_branch(c, ratio):
    """For rho < rho0 the interpolation equals p_c at E_iv and p_e at E_cv, although
    the two branches differ there."""
    rho = ratio * c["rho0"]
    for edge, branch in ((c["E_iv"], p_condensed), (c["E_cv"], p_expanded)):
        other = p_expanded if branch is p_condensed else p_condensed
        # the branches differ at the join, so the interpolation matters
        gap = abs(branch(c, rho, edge) - other(c, rho, edge))
        assert gap > 1e-4 * abs(branch(c, rho, edge)) and gap > 1e5
        for e in (np.nextafter(edge, 0.0), edge, np.nextafter(edge, np.inf)):
            p, _ = p_and_c(c, rho, e)
            assert p == pytest.approx(branch(c, rho, edge), rel=1e-9, abs=1e-9 * c["A"])
    # just inside the hybrid region: y = 1e-6 from either end
    span = c["E_cv"] - c["E_iv"]
    p_in, _ = p_and_c(c, rho, c["E_iv"] + 1e-6 * span)
    assert p_in == pytest.approx(p_condensed(c, rho, c["E_iv"]), rel=1e-4, abs=1e-6 * c["A"])
    p_in, _ = p_and_c(c, rho, c["E_cv"] - 1e-6 * span)
    assert p_in == pytest.approx(p_expanded(c, rho, c["E_cv"]), rel=1e-4, abs=1e-6 * c["A"])


# ---------------------------------------------------------------- sound speed


def isentrope_c2(c, rho, e, rel=1e-5):
    """Centred difference of p along de = p / rho^2 drho (dp/drho at constant entropy)."""
    p, _ = p_and_c(c, rho, e)
    d = rel * rho
    de = p / rho**2 * d
    p_plus, _ = p_and_c(c, rho + d, e + de)
    p_minus, _ = p_and_c(c, rho - d, e - de)
    return (p_plus - p_minus) / (2.0 * d)


@pytest.mark.parametrize("name,c,ratio,e", CASES, ids=IDS)
def test_sound_speed_is_the_isentropic_slope(name, c, ratio, e):
    rho = ratio * c["rho0"]
    reference = isentrope_c2(c, rho, e)
    if reference < 1e-3 * c["A"] / c["rho0"]:
        pytest.skip("below the floor: c^2 of the formula is ~0 or negative here")
    _, cs = p_and_c(c, rho, e)
    assert cs**2 == pytest.approx(reference, rel=1e-6)


def test_sound_speed_floor():
    """Deep in tension (cold expanded, no cut-off) c^2 of the formula is negative: c is
    the dispatcher's floor 0.01 sqrt(A / rho0), never 0 or NaN."""
    for ratio in (0.7, 0.4, 0.1):
        p, cs = p_and_c(BASALT, ratio * 2700.0, 0.0)
        assert p < 0.0
        assert cs == pytest.approx(0.01 * math.sqrt(BASALT["A"] / 2700.0), rel=1e-12)
    # very low density, hot: the exponentials underflow, p -> a rho e, finite c
    p, cs = p_and_c(BASALT, 1e-3 * 2700.0, 1e8)
    assert p == pytest.approx(0.5 * 2.7 * 1e8, rel=1e-12)
    assert math.isfinite(cs) and cs > 0.0


def test_pressure_min_cuts_tension_only():
    p, cs = p_and_c(BASALT, 0.9 * 2700.0, 0.0, pressure_min=-1.0e8)
    assert p == -1.0e8
    _, c_uncut = p_and_c(BASALT, 0.9 * 2700.0, 0.0)
    assert cs == c_uncut and cs > 1000.0  # c from the uncut pressure, as for Mie-Gruneisen
    p, _ = p_and_c(BASALT, 1.1 * 2700.0, 1e5, pressure_min=0.0)
    assert p == pytest.approx(p_condensed(BASALT, 1.1 * 2700.0, 1e5), rel=1e-12)
    p, _ = p_and_c(BASALT, 0.99 * 2700.0, 0.0, pressure_min=0.0)
    assert p == 0.0


def test_negative_energy_keeps_the_cold_gruneisen_factor():
    """Below the cold curve (e < 0) w = 1: p = (a + b) rho e + A mu + B mu^2, no pole."""
    for ratio, e in ((1.1, -1e4), (0.5, -1e5), (0.05, -1e3)):
        rho = ratio * 2700.0
        mu = ratio - 1.0
        p, cs = p_and_c(BASALT, rho, e)
        assert p == pytest.approx((0.5 + 1.5) * rho * e + 26.7e9 * mu * (1 + mu), rel=1e-12)
        assert math.isfinite(cs)


def test_compute_pressure_matches_scalar_dispatch():
    mats = {"b": materials.get_material("basalt"), "al": materials.get_material("aluminum_tillotson")}
    t = build_material_table(mats)
    rng = np.random.default_rng(3)
    n = 64
    mat = rng.integers(0, 2, n)
    rho = 2700.0 * rng.uniform(0.2, 1.6, n)
    e = rng.uniform(0.0, 4e7, n)
    p = np.empty(n)
    cs = np.empty(n)
    compute_pressure(mat, rho, e, np.ones(n), t.eos_type, t.eos_params, t.density, p, cs)
    for i in range(n):
        ps, css = eos_pressure(t.eos_type[mat[i]], t.eos_params[mat[i]], 2700.0, rho[i], e[i], 1.0)
        assert (p[i], cs[i]) == (ps, css)


# ------------------------------------------------------------------- the deck


def _box_impact_deck(material_name="basalt"):
    return {"title": "basalt onto basalt", "dimension": 2, "time": {"end": 1.0e-6},
            "sph": {"h_max_factor": 2.0},
            "bodies": [
                {"name": "projectile", "material": material_name, "spacing": 2.5e-4,
                 "velocity": [0.0, -1000.0],
                 "shape": {"type": "sphere", "center": [0.0, 1.15e-3], "radius": 1.0e-3}},
                {"name": "target", "material": material_name, "spacing": 2.5e-4,
                 "shape": {"type": "box", "min": [-3.0e-3, -2.0e-3], "max": [3.0e-3, 0.0]}}]}


def test_library_basalt_deck_runs():
    deck = load_deck(_box_impact_deck())
    mat = deck.resolved_materials()["basalt"]
    assert mat["eos"]["type"] == "tillotson" and mat["strength"]["type"] == "von_mises"
    sim = Simulation.from_deck(_box_impact_deck(), out_dir=None)
    e0 = sim.conserved(sim.state)["total_energy"]
    summary = sim.run(max_steps=40, write_outputs=False)
    assert summary["status"] == "completed"
    s = sim.state
    assert s.step == 40
    assert np.all(np.isfinite(s.p)) and np.all(np.isfinite(s.x))
    assert s.p.max() > 1.0e9  # the contact is shocked (Hugoniot ~ 12.6 GPa at 2 km/s)
    assert np.abs(s.S).max() > 1.0e7  # von Mises strength carries shear
    e1 = sim.conserved(s)["total_energy"]
    assert abs(e1 - e0) < 1e-3 * abs(e0)


def test_deck_with_its_own_tillotson_material_and_rho0():
    deck = _box_impact_deck("rock")
    deck["materials"] = {"rock": {"density": 2700.0, "eos": {"type": "tillotson", "rho0": 2700.0,
                                                             **{k: v for k, v in BASALT.items()
                                                                if k != "rho0"},
                                                             "pressure_min": -1.0e8}}}
    d = load_deck(deck)
    again = load_deck(d.resolved_dict())
    assert again.resolved_materials() == d.resolved_materials()
    t = build_material_table(d.resolved_materials())
    assert t.eos_params[0, TILL_PRESSURE_MIN] == -1.0e8


def _bad(change):
    deck = _box_impact_deck("rock")
    eos = {"type": "tillotson", **{k: v for k, v in BASALT.items() if k != "rho0"}}
    deck["materials"] = {"rock": {"density": 2700.0, "eos": eos}}
    change(eos)
    return deck


@pytest.mark.parametrize(
    "change,key,words",
    [
        (lambda e: e.pop("A"), "materials.rock.eos.A", "missing"),
        (lambda e: e.pop("E_cv"), "materials.rock.eos.E_cv", "missing"),
        (lambda e: e.update(A=-1.0), "materials.rock.eos.A", "> 0"),
        (lambda e: e.update(E0=0.0), "materials.rock.eos.E0", "> 0"),
        (lambda e: e.update(b=-1.5), "materials.rock.eos.b", ">= 0"),
        (lambda e: e.update(alpha="5"), "materials.rock.eos.alpha", "number"),
        (lambda e: e.update(E_cv=4.0e6), "materials.rock.eos.E_cv", "> E_iv"),
        (lambda e: e.update(pressure_min=1.0e6), "materials.rock.eos.pressure_min", "<= 0"),
        (lambda e: e.update(rho0=2800.0), "materials.rock.eos.rho0", "must equal density"),
        (lambda e: e.update(Eiv=1.0), "materials.rock.eos.Eiv", "E_iv"),
        (lambda e: e.update(c0=1.0), "materials.rock.eos.c0", "unknown key"),
    ],
)
def test_bad_tillotson_keys_are_named(change, key, words):
    with pytest.raises(DeckError) as info:
        load_deck(_bad(change))
    assert info.value.key == key
    assert words in info.value.message
    assert str(info.value).startswith(f"<deck>: {key}: ")


def test_table_errors_name_the_key():
    def build(**change):
        eos = {"type": "tillotson", **{k: v for k, v in BASALT.items() if k != "rho0"}, **change}
        return build_material_table({"rock": {"density": 2700.0, "eos": eos}})

    eos = {"type": "tillotson", "A": 1.0}
    with pytest.raises(ValueError, match=r"materials\.rock\.eos\.B: missing"):
        build_material_table({"rock": {"density": 2700.0, "eos": eos}})
    with pytest.raises(ValueError, match=r"materials\.rock\.eos\.E_cv: must exceed E_iv"):
        build(E_cv=1.0e6)
    with pytest.raises(ValueError, match=r"materials\.rock\.eos\.rho0: must equal density"):
        build(rho0=2000.0)
    with pytest.raises(ValueError, match=r"materials\.rock\.eos\.A: must be > 0"):
        build(A=0.0)
    build(rho0=2700.0)


# ------------------------------------------------------- symmetric plate impact


def hugoniot(c, up):
    """(Us, P, rho) of the Rankine-Hugoniot jump from (rho0, e = 0, p = 0) at particle
    speed up: mass rho0 Us = rho (Us - up), momentum P = rho0 Us up, energy
    e = P (1/rho0 - 1/rho) / 2 = up^2 / 2, closed by the paper's Tillotson p(rho, e)."""
    rho0 = c["rho0"]

    def mismatch(x):  # x = 1 - rho0 / rho = up / Us
        return p_paper(c, rho0 / (1.0 - x), 0.5 * up * up) - rho0 * up * up / x

    x = brentq(mismatch, 1e-6, 0.7, xtol=1e-15, rtol=1e-15)
    return up / x, rho0 * up * up / x, rho0 / (1.0 - x)


def test_hugoniot_solution_of_the_case():
    us, p, rho = hugoniot(BASALT, 1000.0)
    assert us == pytest.approx(4683.9, abs=0.5)
    assert p == pytest.approx(12.646e9, rel=1e-3)
    assert region(BASALT, rho, 0.5e6) == "condensed"
    # the compiled EOS at that state gives the same pressure
    p_code, _ = p_and_c(BASALT, rho, 0.5e6)
    assert p_code == pytest.approx(p, rel=1e-10)


def test_basalt_symmetric_plate_impact():
    """Basalt (hydrodynamic) onto basalt at a closing speed of 2 km/s, 1D, in the
    centre-of-mass frame (flyer +1000, target -1000 m/s): the shocked plateau's
    pressure and the shock speed relative to the unshocked target against the jump
    above (12.65 GPa, 4684 m/s, 3433 kg/m^3)."""
    deck = sv._quick_plate(load_example("plate_impact_1d.toml"))  # 4 mm plates, dx 20 um
    mat = copy.deepcopy(materials.get_material("basalt_tillotson"))
    for key in ("sources", "source"):
        mat.pop(key)
    mat["strength"] = "none"
    deck["materials"] = {"basalt-eos": mat}
    up = 1000.0
    for body, v in zip(deck["bodies"], (up, -up)):
        body["material"] = "basalt-eos"
        body["velocity"] = [v]
    deck["time"]["end"] = 6.0e-7  # the shock crosses ~2.1 of the 4 mm
    us_exact, p_exact, rho_exact = hugoniot(BASALT, up)

    sim = Simulation.from_deck(deck)
    X0 = sv._lagrangian_coordinates(sim)
    h0 = 2.0 * 2.0e-5
    times, fronts = [], []
    for k in range(1, 7):
        sv._run_to(sim, 1.0e-7 * k)
        prof = sv._target_profile(sim, X0, 1)
        X, f = prof["X"], prof["p"]
        rough = float(np.median(f[f > 0.1 * f.max()]))
        times.append(sim.state.time)
        fronts.append(sv.front_position(X, f, 0.5 * rough))
    margin = 5 * h0
    plateau = sv._window_median(X, prof["p"], X[0] + margin, fronts[-1] - margin)
    rho_plateau = sv._window_median(X, prof["rho"], X[0] + margin, fronts[-1] - margin)
    us, _, rms = sv.fit_line(times[2:], fronts[2:])
    # measured: 12.650 GPa (+0.03 %), 4682.9 m/s (-0.02 %), 3433.0 kg/m^3 (+0.003 %)
    assert plateau == pytest.approx(p_exact, rel=0.01), plateau
    assert us == pytest.approx(us_exact, rel=0.01), us
    assert rms < 2.0 * 2.0e-5
    assert rho_plateau == pytest.approx(rho_exact, rel=0.01)
