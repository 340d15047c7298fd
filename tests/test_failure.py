"""Tensile failure (material key ``spall_strength``, an extension): a particle whose
pressure falls below -spall_strength fails for good and then carries no tension (p >= 0)
and no deviatoric stress.

Known answer: a symmetric plate impact (Al flyer of thickness d onto an Al target of 2 d).
The two release waves, from the flyer's back and the target's free face, meet at the
target's mid-plane, d from its free face, where the tension first reaches the Hugoniot
pressure of the impact, p = rho0 Us up (up = v / 2, Us = c0 + s up: 3.78 GPa at 500 m/s).
The target spalls there if and only if spall_strength is below that."""

import numpy as np
import pytest

from impactsph import Simulation
from impactsph.deck import DeckError, load_deck

RHO0, C0, S = 2703.0, 5240.0, 1.4
D = 2.0e-3  # flyer thickness [m]
DX = 2.0e-5
V = 500.0


def _plate_impact(spall_strength=None, dim=1, strength="none") -> dict:
    mat = {"density": RHO0, "specific_heat": 885.0,
           "eos": {"type": "mie_gruneisen", "c0": C0, "s": S, "gamma0": 1.97}, "strength": strength}
    if spall_strength is not None:
        mat["spall_strength"] = spall_strength
    return {"title": "symmetric plate impact", "dimension": dim, "time": {"end": 2.0e-6},
            "sph": {"artificial_stress": {"epsilon": 0.0}}, "materials": {"al": mat},
            "bodies": [{"name": "flyer", "material": "al", "spacing": DX, "velocity": [V],
                        "shape": {"type": "box", "min": [-D], "max": [0.0]}},
                       {"name": "target", "material": "al", "spacing": DX,
                        "shape": {"type": "box", "min": [0.0], "max": [2 * D]}}]}


def _run(deck):
    sim = Simulation.from_deck(deck, out_dir=None)
    x0 = np.empty(sim.state.n)
    x0[sim.state.id] = sim.state.x[:, 0]
    summary = sim.run(write_outputs=False)
    assert summary["status"] == "completed"
    s = sim.state
    order = np.argsort(s.x[:, 0])
    gaps = np.diff(s.x[order, 0])
    k = int(np.argmax(gaps))
    lagrangian = x0[s.id]
    return s, gaps[k], 0.5 * (lagrangian[order][k] + lagrangian[order][k + 1]), lagrangian


def test_hugoniot_pressure_of_the_case():
    """The deck's own aluminium through the project's EOS: at the Hugoniot density
    rho = rho0 Us / (Us - up) and energy e = up^2 / 2 of up = v / 2 its pressure is
    rho0 Us up = 3.777 GPa, between the spall strengths that fail (1, 3 GPa) and the
    one that does not (4 GPa)."""
    from impactsph.eos import eos_pressure
    from impactsph.materials.table import build_material_table

    table = build_material_table(load_deck(_plate_impact()).resolved_materials())
    up = 0.5 * V
    us = C0 + S * up
    p, _ = eos_pressure(table.eos_type[0], table.eos_params[0], table.density[0],
                        RHO0 * us / (us - up), 0.5 * up * up, 1.0)
    assert p == pytest.approx(3.777e9, rel=1e-3)
    assert p == pytest.approx(RHO0 * us * up, rel=1e-9)
    assert 3.0e9 < p < 4.0e9


@pytest.mark.parametrize("spall_strength", [1.0e9, 3.0e9])
def test_spall_plane_where_the_release_waves_meet(spall_strength):
    s, gap, where, lagrangian = _run(_plate_impact(spall_strength))
    failed = s.damage > 0
    assert failed.any()
    assert np.all(s.damage[failed] == 1.0)
    # failed particles started in the target, around its mid-plane (x0 = d)
    assert np.all((lagrangian[failed] > 0.8 * D) & (lagrangian[failed] < 1.2 * D))
    # the target opened there: the widest gap, several spacings wide after 2 us
    assert gap > 4 * DX
    assert where == pytest.approx(D, abs=0.12 * D)  # measured 1.78 / 1.94 mm
    assert s.p[failed].min() >= 0.0  # no tension once failed


@pytest.mark.parametrize("spall_strength", [None, 4.0e9])
def test_no_spall_above_the_peak_tension(spall_strength):
    s, gap, _, _ = _run(_plate_impact(spall_strength))
    assert not (s.damage > 0).any()
    assert gap < 3 * DX  # the lattice stays whole (largest gap measured 2.2 spacings)
    assert s.p.min() < -1.0e8  # the target does go into tension


VM = {"type": "von_mises", "shear_modulus": 26.0e9, "yield_stress": 0.3e9}


@pytest.fixture(scope="module")
def vm_spall_run():
    """The plate impact with von Mises strength and spall_strength 1 GPa (_run's tuple)."""
    return _run(_plate_impact(1.0e9, strength=VM))


def test_failed_particles_carry_no_deviatoric_stress(vm_spall_run):
    s, gap, _, _ = vm_spall_run
    failed = s.damage > 0
    assert failed.any() and gap > 4 * DX
    assert np.all(s.S[failed] == 0.0)
    assert np.all(s.dS[failed] == 0.0)  # stored rates too: the next predictor starts at S = 0
    assert np.abs(s.S[~failed]).max() > 1.0e7  # the intact material does carry shear


def test_failed_particles_signal_at_the_bulk_speed(vm_spall_run):
    """The stored sound speed after a step (time steps, viscosity): the bulk speed where
    failed (no shear stiffness), sqrt(c_b^2 + 4 G / (3 rho)) where intact."""
    from impactsph.engine import Solver, SolverOptions
    from impactsph.materials.table import build_material_table

    s, _, _, _ = vm_spall_run
    failed = s.damage >= 1.0
    assert failed.any() and (~failed).any()
    deck = load_deck(_plate_impact(1.0e9, strength=VM))
    solver = Solver(SolverOptions(dim=1), build_material_table(deck.resolved_materials()), [])
    _, cb = solver.bulk_equation_of_state(s.material, s.rho, s.e, s.burn_fraction)
    G = VM["shear_modulus"]
    assert np.allclose(s.c[failed], cb[failed], rtol=1e-12)
    assert np.allclose(s.c[~failed], np.sqrt(cb[~failed] ** 2 + 4.0 * G / (3.0 * s.rho[~failed])),
                       rtol=1e-12)
    assert np.all(s.c[failed] < 0.95 * np.sqrt(cb[failed] ** 2 + 4.0 * G / (3.0 * s.rho[failed])))


def test_johnson_cook_with_a_spall_strength_spalls_at_the_mid_plane(vm_spall_run):
    """A Johnson-Cook failure whose strain to failure (D1 = 2, the other D's 0) the
    plate impact's plastic strain (about 0.05) never reaches: alone it leaves the
    target whole however deep the release's tension; with spall_strength = 1 GPa
    beside it the target fails where the release waves meet (the known answer
    above), as with the spall model alone (with this strength the elastic release
    runs ahead and the plane sits at 0.88 d from the free face, measured)."""
    vm = VM
    s_spall, _, where_spall, lagr_spall = vm_spall_run
    assert where_spall == pytest.approx(D, abs=0.15 * D)
    jc = {"type": "johnson_cook", "D1": 2.0, "D2": 0.0, "D3": 0.0, "D4": 0.0, "D5": 0.0,
          "eps_dot0": 1.0}
    deck = _plate_impact(strength=vm)
    deck["materials"]["al"]["failure"] = jc
    s, gap, _, _ = _run(deck)
    assert 0.0 < s.damage.max() < 0.1 and gap < 3 * DX
    assert s.p.min() < -1.0e9  # the tension did pass the spall strength below
    deck = _plate_impact(1.0e9, strength=vm)
    deck["materials"]["al"]["failure"] = jc
    s, gap, where, lagrangian = _run(deck)
    failed = s.damage >= 1.0
    assert failed.any() and gap > 4 * DX
    assert np.all((lagrangian[failed] > 0.8 * D) & (lagrangian[failed] < 1.2 * D))
    # the failed zone where the spall model alone puts it: its median starting position
    # (1.95 / 1.98 mm measured; the widest single gap inside it, 1.64 / 1.76 mm, is
    # not a stable measure: two gaps of 3.8 and 4.1 spacings)
    zone = np.median(lagrangian[failed])
    zone_spall = np.median(lagr_spall[s_spall.damage >= 1.0])
    assert zone == pytest.approx(zone_spall, abs=0.05 * D)
    assert lagrangian[failed].min() <= where <= lagrangian[failed].max()
    assert s.p[failed].min() >= 0.0 and np.all(s.S[failed] == 0.0)


def test_bad_spall_strength_named():
    deck = _plate_impact(-1.0e9)
    with pytest.raises(DeckError, match="spall_strength"):
        load_deck(deck)
    deck = _plate_impact(1.0e9)  # a tension cut-off above -spall_strength: failure never happens
    deck["materials"]["al"]["eos"]["pressure_min"] = -0.5e9
    with pytest.raises(DeckError, match="materials.al.spall_strength: is never reached"):
        load_deck(deck)
    deck["materials"]["al"]["eos"]["pressure_min"] = -2.0e9
    load_deck(deck)


# ------------------------------------------------------------------ checkpoints

STEPS = 2600  # the target has spalled by step ~1800 (1.08 us)


@pytest.fixture(scope="module")
def spall_run(tmp_path_factory):
    """(deck path, straight run to STEPS) for the spalling deck (spall_strength 1 GPa)."""
    from runhelp import run_cli, write_deck

    tmp = tmp_path_factory.mktemp("spall")
    deck = _plate_impact(1.0e9)
    deck["output"] = {"checkpoint_every": 1.0e-6}
    path = write_deck(tmp, "spall", deck)
    straight = tmp / "straight"
    proc = run_cli("run", path, "--out", straight, "--max-steps", STEPS, "--quiet")
    assert proc.returncode == 0, proc.stderr
    return path, straight


def test_resume_across_failure_is_bit_identical(spall_run, tmp_path):
    """The damage flags are checkpointed: stopped after the target has spalled and
    resumed, the run ends bit for bit where the straight run ends."""
    from runhelp import assert_same_state, run_cli

    from impactsph.io import latest_checkpoint, read_checkpoint

    path, straight = spall_run
    stopped = tmp_path / "stopped"
    proc = run_cli("run", path, "--out", stopped, "--max-steps", 2000, "--quiet")
    assert proc.returncode == 0, proc.stderr
    arrays, _ = read_checkpoint(latest_checkpoint(stopped))
    assert arrays["damage"].sum() > 0  # failed before the stop
    proc = run_cli("run", path, "--resume", stopped, "--max-steps", STEPS, "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert assert_same_state(straight, stopped) == STEPS


def test_resume_from_a_checkpoint_without_damage(spall_run, tmp_path):
    """Checkpoints written before tensile failure existed (no ``damage`` array) resume
    as intact material: a checkpoint of the spalling deck taken before any particle
    failed, its ``damage`` deleted, resumes past the spall and ends bit for bit where
    the straight run ends (failed particles included)."""
    import h5py
    from runhelp import assert_same_state, final_state, run_cli

    from impactsph.io import latest_checkpoint, read_checkpoint

    path, straight = spall_run
    out = tmp_path / "run"
    assert run_cli("run", path, "--out", out, "--max-steps", 50, "--quiet").returncode == 0
    ck = latest_checkpoint(out)
    arrays, attrs = read_checkpoint(ck)
    assert attrs["step"] == 50 and not arrays["damage"].any()  # intact when it was written
    with h5py.File(ck, "r+") as f:
        del f["damage"]
    assert "damage" not in read_checkpoint(ck)[0]
    proc = run_cli("run", path, "--resume", out, "--max-steps", STEPS, "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert assert_same_state(straight, out) == STEPS
    damage = final_state(out)[0]["damage"]
    assert damage.sum() > 0 and np.all((damage == 0.0) | (damage == 1.0))
