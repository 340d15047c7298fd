"""The paper's hypervelocity impact cases (secs. 3.2, 3.3; issue 5).

- the decks: pairs (EOS only / Johnson-Cook) differ only in strength, EOS-only
  materials carry the library's numbers, production presets have >= 6
  particles through the plate, the projectile starts touching the plate,
  the oblique case's geometry (20.6 deg, cylinder axis along the velocity);
- the debris analysis on synthetic clouds with known answers (ballistic and
  homologous motion, cones of known half-angle, plug masses, symmetry);
- the coarse presets run: conservation (momentum 0.5 %, energy 2 %), the
  cloud's centre-of-mass velocity against v0 m_p / (m_p + m_plug), and
  EOS-only vs Johnson-Cook.  The full-resolution runs are in
  scripts/impact_cases.py and docs/impact_cases.md (slow tests below).
"""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pytest
import tomli_w
from conftest import EXAMPLES, load_example
from runhelp import load_script

from impactsph import materials as library
from impactsph.analysis.debris import (
    DebrisOptions,
    analyse_run,
    analyse_snapshot,
    debris_figure,
    friends_of_friends,
    full_model_com,
    impact_geometry,
    weighted_quantile,
)
from impactsph.deck import load_deck
from impactsph.io.vtk import PvdCollection, write_vtu
from impactsph.setup import build_state

SPHERE_DECKS = ["sphere_plate", "sphere_plate_6061"]
CASES = SPHERE_DECKS + ["oblique_cylinder"]
THICKNESS = {"sphere_plate": 0.772e-3, "sphere_plate_6061": 0.772e-3, "oblique_cylinder": 2.03e-3}


def _pair(stem: str, preset: str) -> tuple[dict, dict]:
    tail = "_coarse" if preset == "coarse" else ""
    return load_example(f"{stem}_eos{tail}.toml"), load_example(f"{stem}{tail}.toml")


# --------------------------------------------------------------------------- decks


@pytest.mark.parametrize("preset", ["coarse", "production"])
@pytest.mark.parametrize("stem", CASES)
def test_deck_pairs_differ_only_in_strength(stem, preset):
    eos, jc = _pair(stem, preset)
    for key in ("dimension", "time", "sph", "output", "boundaries"):
        assert eos[key] == jc[key], key
    assert len(eos["bodies"]) == len(jc["bodies"]) == 2
    for be, bj in zip(eos["bodies"], jc["bodies"]):
        assert {k: v for k, v in be.items() if k != "material"} == \
               {k: v for k, v in bj.items() if k != "material"}
        assert be["material"] == bj["material"] + "-eos"
        lib = library.get_material(bj["material"])
        assert lib["strength"]["type"] == "johnson_cook"
        mine = eos["materials"][be["material"]]
        assert mine["strength"] == "none"
        for k in ("density", "specific_heat", "eos"):
            assert mine[k] == lib[k], (be["material"], k)
    d = load_deck(eos)
    assert all(m["strength"]["type"] == "none" for m in d.resolved_materials().values())
    d = load_deck(jc)
    assert all(m["strength"]["type"] == "johnson_cook" for m in d.resolved_materials().values())


def _state(deck: dict):
    return build_state(load_deck(deck))[0]


@pytest.mark.parametrize("preset,layers", [("coarse", (2, 3)), ("production", (6, 6))])
@pytest.mark.parametrize("stem", CASES)
def test_particles_through_the_plate(stem, preset, layers):
    _, jc = _pair(stem, preset)
    s = _state(jc)
    plate = s.body == 1
    z = np.unique(np.round(s.x[plate, 2], 12))
    lo = layers[1] if stem == "oblique_cylinder" else layers[0]
    assert z.size >= lo
    if preset == "production":
        assert z.size >= 6
    t = THICKNESS[stem]
    dz = jc["bodies"][1]["spacing"]
    assert z.size * dz == pytest.approx(t, rel=1e-9)  # the layers fill the thickness exactly
    assert z.max() == pytest.approx(-0.5 * dz, rel=1e-9)  # front face at z = 0


@pytest.mark.parametrize("stem", SPHERE_DECKS)
def test_sphere_touches_the_plate(stem):
    _, jc = _pair(stem, "coarse")
    s = _state(jc)
    proj, plate = s.body == 0, s.body == 1
    dp, dt = jc["bodies"][0]["spacing"], jc["bodies"][1]["spacing"]
    # lattice faces in contact: lowest sphere layer dp/2 above z = 0, top plate layer dt/2 below
    assert s.x[proj, 2].min() == pytest.approx(0.5 * dp, rel=1e-9)
    assert s.x[plate, 2].max() == pytest.approx(-0.5 * dt, rel=1e-9)
    sphere = jc["bodies"][0]["shape"]
    assert 2 * sphere["radius"] == pytest.approx(15.88e-3)
    assert jc["bodies"][0]["velocity"] == [0.0, 0.0, -6150.0]
    # quarter model: two symmetry planes, plate radius a few sphere radii
    assert {b["axis"] for b in jc["boundaries"]} == {"x", "y"}
    assert jc["bodies"][1]["shape"]["radius"] >= 2.0 * sphere["radius"]
    assert {2.5e-6, 4.0e-6, 8.1e-6} <= set(jc["output"]["times"])  # the paper's times
    assert jc["time"]["end"] == 8.1e-6


def test_oblique_geometry():
    _, jc = _pair("oblique_cylinder", "coarse")
    cyl = jc["bodies"][0]["shape"]
    v = np.array(jc["bodies"][0]["velocity"])
    assert np.linalg.norm(v) == pytest.approx(6470.0)
    obliquity = math.degrees(math.acos(-v[2] / np.linalg.norm(v)))
    assert obliquity == pytest.approx(20.6, abs=1e-9)
    axis = np.array(cyl["axis"])
    assert np.allclose(axis / np.linalg.norm(axis), v / np.linalg.norm(v))  # axis along v
    assert 2 * cyl["radius"] == pytest.approx(7.72e-3) and cyl["length"] == pytest.approx(2.36e-3)
    assert [b["axis"] for b in jc["boundaries"]] == ["y"]  # half model, plane contains v
    assert v[1] == 0.0
    geom = impact_geometry(load_deck(jc).resolved_dict())
    assert geom.obliquity_deg == pytest.approx(20.6, abs=1e-9)
    assert geom.thickness == pytest.approx(2.03e-3)
    assert geom.symmetry_factor == 2
    s = _state(jc)
    proj = s.body == 0
    # the lowest projectile particle is within one spacing of the plate's front face
    assert 0.0 < s.x[proj, 2].min() < jc["bodies"][0]["spacing"]
    # the shot line meets the plate's front face at the plate's centre
    plate = jc["bodies"][1]["shape"]
    assert geom.apex[0] == pytest.approx(plate["base_center"][0], abs=1e-12)


def _plug_study():
    return load_script("plug_model_study")


def test_plug_study_variants():
    """scripts/plug_model_study.py rebuilds the shipped oblique deck from its placement rule
    and moves only the obliquity / plate in its variants."""
    study = _plug_study()
    for stem in ("oblique_cylinder", "oblique_cylinder_eos"):
        deck = tomllib.loads((EXAMPLES / f"{stem}.toml").read_text())
        again = study.oblique_variant(deck, 20.6, 2.03e-3, 15.0e-3)
        for got, want in zip(again["bodies"], deck["bodies"], strict=True):
            for key in ("base_center", "axis", "radius", "length"):
                assert np.allclose(got["shape"][key], want["shape"][key], rtol=0, atol=1e-12), key
            assert np.allclose(got.get("velocity", [0, 0, 0]), want.get("velocity", [0, 0, 0]),
                               rtol=0, atol=1e-9)
            assert got["spacing"] == pytest.approx(want["spacing"], rel=1e-12)
    deck = tomllib.loads((EXAMPLES / "oblique_cylinder.toml").read_text())
    for obliquity, thickness in ((0.0, 2.03e-3), (20.6, 1.015e-3), (45.0, 1.0e-3)):
        var = study.oblique_variant(deck, obliquity, thickness, 10.0e-3)
        geom = impact_geometry(load_deck(var).resolved_dict())
        assert geom.obliquity_deg == pytest.approx(obliquity, abs=1e-9)
        assert geom.thickness == pytest.approx(thickness)
        s = _state(var)
        proj = s.body == 0
        assert 0.0 < s.x[proj, 2].min() < var["bodies"][0]["spacing"]  # touches z = 0
        layers = np.unique(np.round(s.x[~proj, 2] / var["bodies"][1]["spacing"], 6)).size
        assert layers == 6
        assert geom.apex[0] == pytest.approx(var["bodies"][1]["shape"]["base_center"][0], abs=1e-12)
    # the pressure cut-off row copies the library materials into tables
    var = study._apply(study._materials_inline(study.oblique_variant(deck, 20.6, 2.03e-3, 15e-3)),
                       {"pressure_min": -1.0e9})
    resolved = load_deck(var).resolved_dict()
    assert all(resolved["materials"][b["material"]]["eos"]["pressure_min"] == -1.0e9
               for b in var["bodies"])
    assert resolved["materials"][var["bodies"][0]["material"]]["strength"]["type"] == "johnson_cook"


# ------------------------------------------------------------------ synthetic runs


def _synthetic_deck(v0=(0.0, 0.0, -6000.0), symmetry=("x", "y"), spacing=0.25e-3) -> dict:
    return {
        "title": "synthetic", "dimension": 3, "time": {"end": 2e-6},
        "sph": {"neighbor_search": "uniform"},
        "bodies": [
            {"name": "projectile", "material": "Al2024-T351", "spacing": spacing,
             "shape": {"type": "sphere", "center": [0.0, 0.0, 2.5e-3], "radius": 2.5e-3},
             "velocity": list(v0)},
            {"name": "plate", "material": "Al2024-T351", "spacing": spacing,
             "shape": {"type": "cylinder", "base_center": [0.0, 0.0, -1.0e-3],
                       "axis": [0.0, 0.0, 1.0], "radius": 8e-3, "length": 1.0e-3}},
        ],
        "boundaries": [{"type": "symmetry", "axis": a, "position": 0.0} for a in symmetry],
    }


def _write_run(tmp_path, deck: dict, frames: list[tuple[float, dict]]):
    """A run directory with the given snapshots (time, fields incl. points)."""
    run = tmp_path / "run"
    (run / "snapshots").mkdir(parents=True)
    (run / "deck.resolved.toml").write_text(tomli_w.dumps(load_deck(deck).resolved_dict()))
    pvd = PvdCollection(run / "snapshots.pvd")
    for k, (t, f) in enumerate(frames):
        name = f"snapshots/step_{k:07d}.vtu"
        write_vtu(run / name, f["points"], {k2: a for k2, a in f.items() if k2 != "points"}, time=t)
        pvd.add(t, name)
    return run


def _fields(s, x, v, order=None) -> dict:
    order = np.arange(s.n) if order is None else order
    return {"points": x[order], "velocity": v[order], "mass": s.mass[order],
            "density": s.rho[order], "smoothing_length": s.h[order],
            "body": s.body[order].astype(np.int32), "material": s.material[order].astype(np.int32),
            "id": s.id[order].astype(np.int64)}


def _homologous_run(tmp_path, u=-5000.0, k=2.0e5, times=(0.0, 1.0e-6, 2.0e-6)):
    """Projectile + plug move ballistically with v = (0, 0, u) + k (x0 - c0)
    (homologous expansion about the projectile centre c0); the rest of the plate
    is at rest.  Later snapshots are shuffled (ids must be matched)."""
    deck = _synthetic_deck()
    s = _state(deck)
    c0 = np.array([0.0, 0.0, 2.5e-3])
    r = np.hypot(s.x[:, 0], s.x[:, 1])
    moving = (s.body == 0) | (r < 2.5e-3)
    v = np.zeros_like(s.x)
    v[moving] = np.array([0.0, 0.0, u]) + k * (s.x[moving] - c0)
    rng = np.random.default_rng(1)
    frames = []
    for j, t in enumerate(times):
        x = s.x + v * t
        v_out = v.copy()
        if t == 0.0:
            v_out[s.body == 0] = deck["bodies"][0]["velocity"]  # initial state: v0
            v_out[s.body == 1] = 0.0
        order = None if j == 0 else rng.permutation(s.n)
        frames.append((t, _fields(s, x, v_out, order)))
    return _write_run(tmp_path, deck, frames), s, v, moving


def test_weighted_quantile_and_com():
    vals = np.array([3.0, 1.0, 2.0, 4.0])
    w = np.array([1.0, 1.0, 1.0, 1.0])
    assert weighted_quantile(vals, w, 0.5) == 2.0
    assert weighted_quantile(vals, w, 0.51) == 3.0
    assert weighted_quantile(vals, np.array([0.0, 0.0, 0.0, 1.0]), 0.1) == 4.0
    geom = impact_geometry(load_deck(_synthetic_deck()).resolved_dict())
    x = np.array([[1.0, 2.0, -3.0], [3.0, 4.0, -5.0]])
    com = full_model_com(x, np.array([1.0, 3.0]), geom)
    assert np.allclose(com, [0.0, 0.0, -4.5])  # mirror images: x = y = 0
    assert np.allclose(full_model_com(x, np.array([1.0, 1.0]), geom, velocity=True), [0, 0, -4.0])


def test_friends_of_friends_two_blobs():
    rng = np.random.default_rng(0)
    g = np.stack(np.meshgrid(*[np.arange(5)] * 3, indexing="ij"), -1).reshape(-1, 3) * 1.0
    a = g + 0.01 * rng.standard_normal(g.shape)
    b = g[:27] + np.array([20.0, 0.0, 0.0])
    labels = friends_of_friends(np.concatenate([a, b]), 1.5)
    assert len(np.unique(labels)) == 2
    assert np.all(labels[:125] == labels[0]) and np.all(labels[125:] == labels[125])
    assert labels[0] != labels[125]


def test_geometry_of_the_decks():
    for stem in SPHERE_DECKS:
        geom = impact_geometry(load_deck(load_example(f"{stem}_coarse.toml")).resolved_dict())
        assert np.allclose(geom.normal, [0, 0, -1]) and np.allclose(geom.apex, 0.0)
        assert geom.thickness == pytest.approx(0.772e-3)
        assert geom.symmetry_factor == 4 and geom.obliquity_deg == pytest.approx(0.0)
        assert geom.projectile_bodies == [0] and geom.plate_bodies == [1]


def test_analysis_of_a_homologous_cloud(tmp_path):
    u, k = -5000.0, 2.0e5
    run, s, v, moving = _homologous_run(tmp_path, u, k)
    rep = analyse_run(run)
    geom = rep["geometry"]
    assert geom["symmetry_factor"] == 4 and geom["plate_thickness"] == pytest.approx(1e-3)
    snaps = rep["snapshots"]
    assert [sn["time"] for sn in snaps] == [1.0e-6, 2.0e-6]
    for sn in snaps:
        t = sn["time"]
        z = s.x[:, 2] + v[:, 2] * t
        cloud = z < -1.5e-3
        m = s.mass[cloud]
        # centre-of-mass velocity of the cloud's particles (full model: x, y = 0)
        expect = np.sum(m * v[cloud, 2]) / m.sum()
        c = sn["cloud"]
        assert c["particles"] == int(cloud.sum())
        assert c["mass"] == pytest.approx(4 * m.sum(), rel=1e-12)
        assert c["center_of_mass_velocity"][:2] == [0.0, 0.0]
        assert c["center_of_mass_velocity"][2] == pytest.approx(expect, rel=1e-9)
        assert c["center_of_mass_axial_velocity"] == pytest.approx(-expect, rel=1e-9)
        # edges of a homologous flow move with the flow: particle and position
        # velocities agree (edge velocity = -u + k * (edge offset))
        fp = sn["from_positions"]
        # ballistic: centre-of-mass velocity from positions of the same (shuffled) ids
        assert fp["cloud_center_of_mass_axial_velocity"] == pytest.approx(-expect, rel=1e-9)
        f = sn["residual_fragment"]
        if t == 2.0e-6:  # the whole sphere is in the cloud
            assert f["mass_fraction_of_projectile"] == pytest.approx(1.0)  # one connected piece
            assert f["axial_velocity"] == pytest.approx(-u, rel=1e-9)  # no net expansion
        assert fp["residual_fragment_axial_velocity"] == pytest.approx(f["axial_velocity"],
                                                                       rel=1e-9)
        assert sn["back_spray"]["particles"] == 0
        if t == 1.0e-6:  # the snapshot before (t = 0) has no cloud: no edge velocities
            assert "leading_edge_velocity" not in fp
            continue
        assert fp["leading_edge_velocity"] == pytest.approx(c["edge"]["velocity_from_particles"],
                                                            rel=0.02)
        assert fp["radial_expansion_velocity"] == pytest.approx(
            c["radial"]["expansion_velocity_from_particles"], rel=0.05)
        assert c["radial"]["expansion_velocity_from_particles"] == pytest.approx(
            k * c["radial"]["extent"] / (1 + k * t), rel=0.05)
    # momentum check: plug mass = the plate particles under the sphere's cross-section
    mc = rep["momentum_check"]
    rho, t, R = 2785.0, 1.0e-3, 2.5e-3
    assert mc["plug_mass"] == pytest.approx(rho * math.pi * R**2 * t, rel=0.05)
    assert mc["projectile_mass"] == pytest.approx(rho * 4 / 3 * math.pi * R**3, rel=0.05)
    assert mc["expected_axial_velocity"] == pytest.approx(
        6000.0 * mc["projectile_mass"] / (mc["projectile_mass"] + mc["plug_mass"]))


def test_cloud_and_back_spray_membership():
    """Cloud: behind the rear face by > margin AND moving away faster than 10 % of
    v0; back-spray: in front of the front face by > margin AND moving back."""
    geom = impact_geometry(load_deck(_synthetic_deck()).resolved_dict())  # t = 1 mm, v0 = 6 km/s
    x = np.array([[1e-3, 1e-3, -5e-3],   # cloud: deep, fast
                  [2e-3, 1e-3, -5e-3],   # deep but slow (bent lip of the hole): not cloud
                  [1e-3, 1e-3, -1.2e-3],  # fast but only 0.2 t behind the rear face: not cloud
                  [1e-3, 2e-3, 3e-3],    # in front, moving back: back-spray
                  [2e-3, 2e-3, 3e-3]])   # in front, moving forward (projectile not yet in): not
    v = np.array([[0, 0, -5000.0], [0, 0, -300.0], [0, 0, -5000.0], [0, 0, 800.0], [0, 0, -6000.0]])
    snap = {"points": x, "velocity": v, "mass": np.array([1.0, 2.0, 4.0, 8.0, 16.0]),
            "body": np.array([0, 1, 0, 1, 0]), "id": np.arange(5)}
    rep = analyse_snapshot(snap, 1e-6, geom)
    assert rep["cloud"]["particles"] == 1 and rep["cloud"]["mass"] == 4.0
    assert rep["back_spray"]["particles"] == 1 and rep["back_spray"]["mass"] == 32.0
    assert rep["back_spray"]["edge"]["depth"] == pytest.approx(3e-3)
    assert rep["back_spray"]["center_of_mass_normal_velocity"] == pytest.approx(800.0)
    assert rep["cloud"]["edge"]["behind_rear_face"] == pytest.approx(4e-3)


def test_cone_half_angle_and_direction():
    """Particles on rays from the rear-face apex, uniform in solid angle inside a
    cone of half-angle 30 deg whose axis is tilted 15 deg downrange: the 95 %
    mass half-angle is arccos(1 - 0.95 (1 - cos 30 deg))."""
    th = math.radians(20.6)
    deck = _synthetic_deck(v0=(6470 * math.sin(th), 0.0, -6470 * math.cos(th)), symmetry=("y",))
    geom = impact_geometry(load_deck(deck).resolved_dict())
    rng = np.random.default_rng(3)
    n = 40000
    alpha, tilt = math.radians(30.0), math.radians(15.0)
    cos_t = 1 - rng.random(n) * (1 - math.cos(alpha))
    phi = rng.random(n) * 2 * math.pi
    sin_t = np.sqrt(1 - cos_t**2)
    local = np.stack([sin_t * np.cos(phi), sin_t * np.sin(phi), -cos_t], axis=1)  # about -z
    rot = np.array([[math.cos(tilt), 0, -math.sin(tilt)], [0, 1, 0],  # -z -> (sin, 0, -cos)
                    [math.sin(tilt), 0, math.cos(tilt)]])
    d = local @ rot.T
    dist = 0.01 + 0.01 * rng.random(n)
    rear = geom.apex + geom.thickness / (geom.shot @ geom.normal) * geom.shot
    x = rear + d * dist[:, None]
    keep = x[:, 1] >= 0.0  # the half model
    x = x[keep]
    snap = {"points": x, "velocity": 5000.0 * d[keep], "mass": np.ones(x.shape[0]),
            "body": np.zeros(x.shape[0], np.int32), "id": np.arange(x.shape[0])}
    rep = analyse_snapshot(snap, 1e-6, geom, DebrisOptions(cloud_margin=0.0))
    cone = rep["forward_cone"]
    assert cone["direction_angle_deg"] == pytest.approx(15.0, abs=0.5)
    expect = math.degrees(math.acos(1 - 0.95 * (1 - math.cos(alpha))))
    assert cone["half_angle_deg"] == pytest.approx(expect, abs=0.5)
    assert cone["outer_half_angle_deg"] == pytest.approx(30.0, abs=0.5)


def test_oblique_plug_mass_is_a_slanted_cylinder(tmp_path):
    th = math.radians(20.6)
    deck = _synthetic_deck(v0=(6470 * math.sin(th), 0.0, -6470 * math.cos(th)), symmetry=("y",),
                           spacing=0.2e-3)
    from impactsph.analysis.debris import plug_mass

    s = _state(deck)
    geom = impact_geometry(load_deck(deck).resolved_dict())
    snap = {"points": s.x, "mass": s.mass, "body": s.body}
    pm = plug_mass(snap, geom)
    # the sphere's shadow along v (radius 2.5 mm) on the 1 mm plate: pi R^2 t / cos(theta)
    assert pm["plug_mass"] == pytest.approx(2785.0 * math.pi * 2.5e-3**2 * 1e-3 / math.cos(th),
                                            rel=0.05)


def test_debris_cli_and_figure(tmp_path):
    from impactsph.cli import main

    run, _, _, _ = _homologous_run(tmp_path)
    out = tmp_path / "debris.json"
    rc = main(["debris", str(run), "--time", "2e-6", "--out", str(out)])
    assert rc == 0
    rep = json.loads(out.read_text())
    assert [s["time"] for s in rep["snapshots"]] == [2.0e-6]
    assert main(["debris", str(tmp_path / "nope")]) == 2
    png = debris_figure([run, run], ["a", "b"], [1e-6, 2e-6], tmp_path / "d.png")
    assert png.stat().st_size > 10_000


# ------------------------------------------------------------------ coarse runs


def _run(deck: dict, out, end_time: float) -> dict:
    from impactsph import Simulation

    sim = Simulation.from_deck(deck, out_dir=out)
    summary = sim.run(end_time=end_time)
    assert summary["status"] == "completed", summary["reason"]
    return analyse_run(out)


@pytest.fixture(scope="module")
def sphere_pair(tmp_path_factory):
    """The coarse sphere-plate pair to 4.0 us (the paper's second time)."""
    base = tmp_path_factory.mktemp("sphere")
    eos, jc = _pair("sphere_plate", "coarse")
    return {"eos": _run(eos, base / "eos", 4.0e-6), "jc": _run(jc, base / "jc", 4.0e-6)}


def _conservation_ok(rep):
    c = rep["conservation"]
    assert c["momentum_relative_change_max"] < 5e-3
    assert c["energy_relative_change_max"] < 2e-2
    # kinetic energy went into internal energy (the plate is shocked and holed)
    assert c["internal_energy_final"] > 0.02 * c["kinetic_energy_initial"]
    assert c["kinetic_energy_final"] < c["kinetic_energy_initial"]


@pytest.mark.parametrize("variant", ["eos", "jc"])
def test_sphere_coarse_conservation(sphere_pair, variant):
    _conservation_ok(sphere_pair[variant])


@pytest.mark.parametrize("variant", ["eos", "jc"])
def test_sphere_coarse_cloud_momentum(sphere_pair, variant):
    rep = sphere_pair[variant]
    mc = rep["momentum_check"]
    assert mc["time"] == pytest.approx(4.0e-6)
    assert abs(mc["relative_error"]) < 0.03, mc
    last = rep["snapshots"][-1]
    v0 = rep["geometry"]["impact_speed"]
    # the leading edge runs ahead of the centre of mass but not faster than the projectile
    assert 0.9 * v0 < last["cloud"]["edge"]["velocity_from_particles"] < 1.02 * v0
    assert last["cloud"]["edge"]["depth"] > 0.8 * v0 * 4.0e-6
    frag = last["residual_fragment"]
    assert 0.85 * v0 < frag["axial_velocity"] < v0


def test_sphere_coarse_strength_hardly_matters(sphere_pair):
    """The paper: results with the EOS alone are almost the same as with Johnson-Cook."""
    e, j = (sphere_pair[v]["snapshots"][-1] for v in ("eos", "jc"))
    for path in (("cloud", "edge", "velocity_from_particles"),
                 ("cloud", "center_of_mass_axial_velocity"),
                 ("residual_fragment", "axial_velocity")):
        a, b = e, j
        for k in path:
            a, b = a[k], b[k]
        assert b == pytest.approx(a, rel=0.02), path
    assert j["cloud"]["radial"]["extent"] == pytest.approx(e["cloud"]["radial"]["extent"], rel=0.1)
    assert j["cloud"]["edge"]["depth"] == pytest.approx(e["cloud"]["edge"]["depth"], rel=0.03)


@pytest.fixture(scope="module")
def oblique_jc(tmp_path_factory):
    base = tmp_path_factory.mktemp("oblique")
    _, jc = _pair("oblique_cylinder", "coarse")
    return _run(jc, base / "jc", 2.0e-6)


def test_oblique_coarse(oblique_jc):
    rep = oblique_jc
    _conservation_ok(rep)
    assert rep["conservation"]["momentum_components"] == ["x", "z"]
    last = rep["snapshots"][-1]
    fwd, back = last["forward_cone"], last["backward_cone"]
    # the debris behind the plate heads between the plate normal and the shot line
    # (20.6 deg), close to the shot line
    assert 10.0 < fwd["direction_angle_deg"] < 20.6 + 3.0
    assert 10.0 < fwd["velocity_direction_angle_deg"] < 20.6 + 3.0
    assert back["particles"] > 10
    mc = rep["momentum_check"]
    # the cloud carries nearly all the momentum, but (at this resolution) more plate
    # mass than the plug in the projectile's shadow: its centre of mass is slower than
    # v0 m_p / (m_p + m_plug) (production numbers: docs/impact_cases.md); how much
    # slower is a regression figure (test_oblique_coarse_regression), not a target
    assert mc["cloud_momentum_fraction"] > 0.9
    assert mc["cloud_mass_over_projectile_plus_plug"] > 1.0
    assert mc["relative_error"] < 0.0, mc


# Regression bands around the values measured on the coarse JC oblique run to 2 us
# (identical to every printed digit with 1 and 2 threads), not physics targets: the
# cloud's centre of mass misses the plug model by ~11 % at this resolution and the 95 %
# cone is wide because the coarse cloud is sparse (docs/impact_cases.md).  A band shows
# any change of the figure; move the constant with a deliberate change of the physics.
MEASURED_OBLIQUE_COARSE = {  # name: (measured at 2 us, half-width of the band)
    "relative_error": (-0.1118, 0.005),  # cloud CoM vs v0 m_p / (m_p + m_plug)
    "cloud_mass_over_projectile_plus_plug": (1.1003, 0.01),
    "cloud_momentum_fraction": (0.9772, 0.005),
    "direction_angle_deg": (18.80, 0.5),  # forward cone axis from the plate normal
    "velocity_direction_angle_deg": (18.98, 0.5),
    "half_angle_deg": (64.70, 1.0),  # forward cone, 95 % of the mass
    "backward_cone_particles": (60, 6),
}


def test_oblique_coarse_regression(oblique_jc):
    last = oblique_jc["snapshots"][-1]
    mc = oblique_jc["momentum_check"]
    got = {k: mc[k] for k in ("relative_error", "cloud_mass_over_projectile_plus_plug",
                              "cloud_momentum_fraction")}
    got |= {k: last["forward_cone"][k] for k in ("direction_angle_deg",
                                                  "velocity_direction_angle_deg", "half_angle_deg")}
    got["backward_cone_particles"] = last["backward_cone"]["particles"]
    off = {k: v for k, v in got.items()
           if abs(v - MEASURED_OBLIQUE_COARSE[k][0]) > MEASURED_OBLIQUE_COARSE[k][1]}
    assert not off, {k: (v, MEASURED_OBLIQUE_COARSE[k]) for k, v in off.items()}


def test_oblique_thin_plate_plug_model(tmp_path):
    """The paper's cylinder at 20.6 deg on a plate half as thick (t/D = 0.13), here with 3
    particles through it (the paper plate's spacing, 7,518 particles, ~25 s): the cloud's
    centre of mass against v0 m_p / (m_p + m_plug).  Measured -3.0 % at this spacing and
    -2.5 % with 6 particles through the plate (the issue's 3 %), while the paper's 2.03 mm
    plate misses by 8-10 % (scripts/plug_model_study.py, docs/impact_cases.md).  The bound
    here, 3.5 %, is the coarse spacing's value with a margin; the 6-layer row is too slow
    for CI."""
    study = _plug_study()
    eos = tomllib.loads((EXAMPLES / "oblique_cylinder_eos.toml").read_text())
    deck = study.oblique_variant(eos, *study.ROWS["thin-3-layers"][:4])
    deck["output"]["times"] = [4.0e-6, 8.0e-6]
    deck["output"]["checkpoint_every"] = 8.0e-6
    rep = _run(deck, tmp_path / "thin", 8.0e-6)
    _conservation_ok(rep)
    mc = rep["momentum_check"]
    assert mc["time"] == pytest.approx(8.0e-6)
    assert -0.035 < mc["relative_error"] < 0.0, mc
    assert 1.0 < mc["cloud_mass_over_projectile_plus_plug"] < 1.04, mc
    assert mc["cloud_momentum_fraction"] == pytest.approx(1.0, abs=0.02), mc


# ------------------------------------------------------------------- slow: full


@pytest.mark.slow
@pytest.mark.parametrize("stem", ["sphere_plate", "oblique_cylinder"])
def test_full_coarse_pairs_to_the_end(stem, tmp_path):
    eos, jc = _pair(stem, "coarse")
    for name, deck in (("eos", eos), ("jc", jc)):
        rep = _run(deck, tmp_path / name, deck["time"]["end"])
        _conservation_ok(rep)
        err = rep["momentum_check"]["relative_error"]
        assert abs(err) < 0.03 if stem == "sphere_plate" else -0.15 < err < 0.0


def test_example_files_parse():
    for p in sorted(EXAMPLES.glob("sphere_plate*.toml")) + sorted(EXAMPLES.glob("oblique*.toml")):
        with open(p, "rb") as f:
            load_deck(tomllib.load(f))
