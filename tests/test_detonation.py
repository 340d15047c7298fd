"""Detonation end to end (issue 7, docs/verification_detonation.md): JWL TNT with
programmed + beta burn.

- 1D slab lit at a rigid wall: front speed, peak pressure and its convergence
  with resolution, the Taylor-wave plateau behind x = c t (c = 0.52 D).
- Open-faced sandwich (TNT + steel): Gurney terminal plate velocity.
- Energy: chemical energy released = kinetic + internal (without the
  unreleased chemical part) gained.
- The paper's 2D charge in vacuum (quick twin): runs with the AMR and the
  uniform grid to the same answer, burns completely, expands several times,
  summation density keeps the expanding edge dilute.

The CJ point of the EOS is tested in test_eos.py.
"""

import numpy as np
import pytest
from conftest import load_example

from impactsph import Simulation, load_run
from impactsph.analysis.detonation import (
    energy_balance,
    fit_speed,
    gurney_open_sandwich,
    taylor_plateau,
    track_front,
)
from impactsph.materials import get_material

D_CJ = 6930.0
P_CJ = 21.0e9
U_CJ = 1859.0
E0_TNT = 4.29e6
RHO_TNT = 1630.0


def _run(deck: dict, out):
    sim = Simulation.from_deck(deck, out_dir=out)
    summary = sim.run()
    assert summary["status"] == "completed", summary["reason"]
    return sim, load_run(out)


def _slab(dx: float, length: float = 0.1, every: float = 0.5e-6) -> dict:
    deck = load_example("tnt_slab_1d.toml")
    deck["bodies"][0]["spacing"] = dx
    deck["bodies"][0]["shape"]["max"] = [length]
    deck["time"]["end"] = 0.935 * length / D_CJ
    deck["output"]["every"] = every
    return deck


@pytest.fixture(scope="module")
def slab_run(tmp_path_factory):
    """The example slab at half its resolution: dx = 0.2 mm, 100 mm, 500 particles."""
    out = tmp_path_factory.mktemp("slab") / "run"
    sim, run = _run(_slab(2.0e-4), out)
    return sim, run


def test_slab_front_runs_at_d_cj(slab_run):
    """The burn front (burn fraction 1/2) follows the lighting times, which are set at
    D_CJ from the lit point, so its speed mostly restates the input.  The independent
    check is the pressure peak, which the hydrodynamics carries: at every snapshot
    after the start-up it trails the CJ position x_lit + D_CJ (t - t_lit) by a fixed
    1.0-1.5 mm (measured 1.16-1.34 mm from 2 to 13.5 us, the spread being the 0.2 mm
    particle spacing; about 3 h), so it runs at D_CJ: 1 % slower or faster would move
    it by 0.9 mm at 13.5 us and out of the band."""
    sim, run = slab_run
    lit = sim.deck.bodies[0].detonation
    x_lit, t_lit = float(lit.points[0][0]), float(lit.time)
    f = track_front(run.run_dir, lit_at=x_lit)
    late = f["time"] > 2.0e-6  # after the start-up from the lit point
    t = f["time"][late]
    x_cj = x_lit + D_CJ * (t - t_lit)
    assert t.size >= 20 and t.max() > 13.0e-6
    lag = x_cj - f["x_peak"][late]
    assert np.all((lag > 1.0e-3) & (lag < 1.5e-3)), np.round(lag * 1e3, 3)
    # speeds from line fits; issue: within 2%; measured 6937 m/s (+0.1%) and 6934 m/s
    d_burn = fit_speed(t, f["x_front"][late])
    d_peak = fit_speed(t, f["x_peak"][late])
    assert abs(d_peak / D_CJ - 1.0) < 0.01, d_peak
    assert abs(d_burn / D_CJ - 1.0) < 0.01, d_burn
    # the burn front is where the lighting times put it (no runaway ahead of the program)
    assert np.all(np.abs(f["x_front"][late] - x_cj) < 2.0e-3)


def test_slab_peak_pressure_approaches_p_cj(slab_run):
    _, run = slab_run
    f = track_front(run.run_dir)
    p_end = float(np.max(f["p_peak"][-3:]))
    # issue: within 7% at a stated resolution: dx = 0.2 mm, front 85-93 mm from the wall
    # (measured 19.9 GPa, -5%); SPH smears the front over a few h, the deficit falls
    # like h / x_front (docs/verification_detonation.md)
    assert abs(p_end / P_CJ - 1.0) < 0.07, p_end
    late = f["time"] > 3.0e-6
    assert np.all(np.diff(f["p_peak"][late]) > -0.01 * P_CJ)  # rises steadily, no runaway
    assert np.max(f["p_peak"]) < 1.02 * P_CJ


def test_slab_peak_converges_with_resolution(tmp_path):
    """At the same front position (45 mm) the deficit P_CJ - p_peak halves with dx."""
    deficits = {}
    for dx in (4.0e-4, 2.0e-4):
        _run(_slab(dx, length=0.05, every=0.25e-6), tmp_path / f"dx{dx:g}")
        f = track_front(tmp_path / f"dx{dx:g}")
        k = int(np.argmin(np.abs(f["x_front"] - 0.045)))
        deficits[dx] = P_CJ - f["p_peak"][k]
    assert deficits[4.0e-4] > deficits[2.0e-4] > 0.0
    ratio = deficits[4.0e-4] / deficits[2.0e-4]
    assert 1.4 < ratio < 2.8, (deficits, ratio)  # first order in h


def test_slab_taylor_plateau_behind_half_d_t(slab_run):
    sim, run = slab_run
    tp = taylor_plateau(get_material("TNT"))
    assert tp["c"] / tp["D"] == pytest.approx(0.522, abs=0.002)  # the plateau starts at 0.52 D t
    assert tp["p"] == pytest.approx(5.64e9, rel=2e-3)
    snap, t = run[-1], run.times[-1]
    x = snap["points"][:, 0]
    dx = 2.0e-4
    behind = (x > 3 * dx) & (x < 0.45 * D_CJ * t)  # the wall's own row excluded
    assert behind.sum() > 100
    v = snap["velocity"][behind, 0]
    p = snap["pressure"][behind]
    assert np.max(np.abs(v)) < 0.005 * U_CJ, np.max(np.abs(v))  # at rest
    assert np.std(p) / np.mean(p) < 2e-3  # uniform
    assert np.mean(p) == pytest.approx(tp["p"], rel=0.02)  # at the CJ-isentrope value
    assert np.mean(snap["density"][behind]) == pytest.approx(tp["rho"], rel=0.01)
    # ahead of the plateau the products move: the rarefaction fan
    fan = (x > 0.6 * D_CJ * t) & (x < 0.9 * D_CJ * t)
    assert np.all(snap["velocity"][fan, 0] > 0.05 * U_CJ)


def _gurney(dx: float, out):
    deck = load_example("gurney_sandwich_1d.toml")
    for body in deck["bodies"]:
        body["spacing"] = dx
    return _run(deck, out)


def _plate_velocity(snap) -> float:
    plate = snap["body"] == 1
    m = snap["mass"][plate]
    return float(np.sum(m * snap["velocity"][plate, 0]) / np.sum(m))


@pytest.fixture(scope="module")
def gurney_run(tmp_path_factory):
    return _gurney(2.0e-4, tmp_path_factory.mktemp("gurney") / "run")


def test_gurney_open_faced_sandwich(gurney_run, tmp_path):
    _, run = gurney_run
    v_plate = _plate_velocity(run[-1])
    M, C = 7830.0 * 0.002, RHO_TNT * 0.010
    v_gurney = gurney_open_sandwich(M, C)
    assert v_gurney == pytest.approx(1371.5, abs=0.5)
    # issue: within 10% (the Gurney model's own accuracy); measured -2.7% at dx = 0.2 mm,
    # -5.0% at 0.4 mm, -0.3% at 0.1 mm (the deck's resolution)
    assert abs(v_plate / v_gurney - 1.0) < 0.05, v_plate
    _, coarse = _gurney(4.0e-4, tmp_path / "coarse")
    v_coarse = _plate_velocity(coarse[-1])
    assert v_coarse < v_plate < 1.02 * v_gurney  # converges from below
    # terminal: the last 4 us add less than 2%
    k = int(np.argmin(np.abs(np.asarray(run.times) - 16.0e-6)))
    v16 = _plate_velocity(run[k])
    assert 0.0 < v_plate - v16 < 0.02 * v_plate


def test_energy_chemical_released_balances_kinetic_and_internal(gurney_run):
    sim, run = gurney_run
    stats = run.stats
    e_chem = RHO_TNT * 0.010 * E0_TNT  # J/m^2: the whole charge's e0
    bal = energy_balance(stats, e_chem)
    # all of the charge burns, and its energy ends up as kinetic + internal energy
    assert bal["released"][-1] == pytest.approx(e_chem, rel=1e-9)
    assert bal["residual"] < 0.01, bal["residual"]
    # most of it is kinetic by 20 us: plate ~27%, products the rest of the kinetic part
    k = bal["kinetic"][-1]
    assert 0.5 * e_chem < k < e_chem
    # the same bookkeeping in summary.json: energy_initial includes the unreleased e0
    cons = run.summary["conservation"]
    assert cons["energy_initial"] == pytest.approx(e_chem, rel=1e-9)
    assert cons["chemical_energy_released"] == pytest.approx(e_chem, rel=1e-9)
    assert abs(cons["energy_relative_change"]) < 0.01


def _quick_2d(search: str) -> dict:
    deck = load_example("tnt_detonation_2d_quick.toml")
    deck["sph"]["neighbor_search"] = search
    # a fixed 0.1 skin: the candidate counts compared below are the searches', measured so
    # (the adaptive skin enlarges every method's list alike; tests/test_adaptive_skin.py)
    deck["sph"]["neighbor_skin_max"] = 0.1
    return deck


@pytest.fixture(scope="module")
def quick_2d_runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("tnt2d")
    return {m: _run(_quick_2d(m), base / m) for m in ("amr", "uniform", "amr_loose")}


def test_2d_quick_twin_burns_expands_and_conserves(quick_2d_runs):
    sim, run = quick_2d_runs["amr"]
    snap = run[-1]
    assert run.times[-1] == pytest.approx(20.0e-6)
    assert np.all(snap["burn_fraction"] == 1.0)
    x = snap["points"][:, :2]
    r = np.linalg.norm(x, axis=1)
    assert 2.0 * np.max(r) > 4.0 * 0.04  # products span > 4x the 40 mm charge (measured 4.8x)
    h = snap["smoothing_length"]
    h0 = run[0]["smoothing_length"][0]
    assert np.max(h) / np.min(h) > 5.0 and np.max(h) / h0 > 10.0  # h varies strongly (8x, 19x)
    assert np.all(snap["density"] > 0.0)
    cons = run.summary["conservation"]
    e_chem = RHO_TNT * 0.04 * 0.04 * E0_TNT
    assert cons["chemical_energy_released"] == pytest.approx(e_chem, rel=1e-9)
    assert abs(cons["energy_relative_change"]) < 0.01
    bal = energy_balance(run.stats, e_chem)
    assert bal["residual"] < 0.01
    p = np.asarray(cons["momentum_final"])
    assert np.max(np.abs(p)) < 1e-9 * np.sqrt(e_chem * RHO_TNT * 0.04 * 0.04)
    # the expanding edge is dilute: outermost 5% by radius far below the core
    order = np.argsort(r)
    edge = order[int(0.95 * r.size):]
    core = r < 0.02
    assert np.median(snap["density"][edge]) < 0.5 * np.median(snap["density"][core])
    # the search statistics the paper plots are in stats.csv
    st = run.stats
    cn = np.asarray(st["candidates_per_particle"])
    assert np.all(np.isfinite(cn)) and np.all(cn > np.asarray(st["neighbors_per_particle"]))
    assert np.all(np.asarray(st["cells"]) >= 1)
    assert np.max(np.asarray(st["levels"])) >= 3  # the AMR tree refines


def test_2d_quick_twin_amr_and_uniform_agree(quick_2d_runs):
    a = quick_2d_runs["amr"][1]
    u = quick_2d_runs["uniform"][1]
    sa, su = a[-1], u[-1]
    ia, iu = np.argsort(sa["id"]), np.argsort(su["id"])
    dx = np.abs(sa["points"][ia] - su["points"][iu]).max()
    assert dx < 1e-6  # [m]: the same pairs, only summed in another order
    assert a.summary["conservation"]["energy_final"] == pytest.approx(
        u.summary["conservation"]["energy_final"], rel=1e-9)
    # the AMR grid examines fewer candidates once h has spread out
    ca = np.asarray(a.stats["candidates_per_particle"])
    cu = np.asarray(u.stats["candidates_per_particle"])
    late = np.asarray(a.stats["time"]) > 8e-6
    assert np.mean(ca[late]) < 0.5 * np.mean(cu[late[: cu.size]])


def test_2d_quick_twin_loose_tree_agrees(quick_2d_runs):
    """The loose 2^d tree on the expanding detonation (h spreads 8x-19x): the same
    run as the paper's grid (same pairs, other summation order), fewer candidates."""
    a = quick_2d_runs["amr"][1]
    o = quick_2d_runs["amr_loose"][1]
    sa, so = a[-1], o[-1]
    ia, io = np.argsort(sa["id"]), np.argsort(so["id"])
    assert np.abs(sa["points"][ia] - so["points"][io]).max() < 1e-6  # [m]
    assert o.summary["conservation"]["energy_final"] == pytest.approx(
        a.summary["conservation"]["energy_final"], rel=1e-9)
    late = np.asarray(a.stats["time"]) > 8e-6
    co = np.asarray(o.stats["candidates_per_particle"])
    ca = np.asarray(a.stats["candidates_per_particle"])
    n = min(co.size, ca.size)
    assert np.mean(co[:n][late[:n]]) < np.mean(ca[:n][late[:n]])


@pytest.mark.slow
def test_slab_at_deck_resolution(tmp_path):
    """The example deck as shipped (dx = 0.1 mm): peak within 3% of P_CJ at 90 mm."""
    _run(load_example("tnt_slab_1d.toml"), tmp_path / "slab")
    f = track_front(tmp_path / "slab")
    late = f["time"] > 2.0e-6
    assert abs(fit_speed(f["time"][late], f["x_front"][late]) / D_CJ - 1.0) < 0.005
    assert abs(f["p_peak"][-1] / P_CJ - 1.0) < 0.03


@pytest.mark.slow
def test_2d_default_resolution(tmp_path):
    """The paper case as shipped (25600 particles, AMR) runs to the end."""
    sim, run = _run(load_example("tnt_detonation_2d.toml"), tmp_path / "tnt2d")
    assert np.all(run[-1]["burn_fraction"] == 1.0)
    assert abs(run.summary["conservation"]["energy_relative_change"]) < 0.01
