"""Rear-wall perforation (shields/perforation.py, ``impactsph perforation``) on
hand-built walls: intact, bulged, a punched hole, a failed plug (a hole under the
default hole rule, not under "moved"), a detached
back-face chip, a chip too small to count; each at two spacings (t/4 and t/8)
with the same verdict; 3D with and without a symmetry plane, 2D planar, r-z."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import tomli_w

from impactsph.deck import load_deck
from impactsph.io.vtk import PvdCollection, write_vtu
from impactsph.shields.perforation import (
    PerforationOptions,
    analyse_run,
    analyse_snapshot,
    wall_frame,
)

T = 2.0e-3  # wall thickness [m]
HALF = 5 * T  # half width of the wall
RHO = 2700.0


def _deck(dim=3, half_model=False, cylinder=False) -> dict:
    mat = {"density": RHO, "eos": {"type": "mie_gruneisen", "c0": 5240.0, "s": 1.4, "gamma0": 1.97}}
    z = dim - 1
    lo, hi = [-HALF] * dim, [HALF] * dim
    lo[z], hi[z] = -T, 0.0
    if half_model:
        lo[0] = 0.0
    wall = {"type": "box", "min": lo, "max": hi}
    if cylinder:
        wall = {"type": "cylinder", "base_center": [0.0, 0.0, -T], "axis": [0.0, 0.0, 1.0],
                "radius": HALF, "length": T}
    c = [0.0] * dim
    c[z] = 2e-3
    vel = [0.0] * dim
    vel[z] = -5000.0
    d = {"title": "wall", "dimension": dim, "time": {"end": 1e-6}, "materials": {"al": mat},
         "bodies": [{"name": "projectile", "material": "al", "spacing": 2.5e-4, "velocity": vel,
                     "shape": {"type": "sphere", "center": c, "radius": 1e-3}},
                    {"name": "wall", "material": "al", "spacing": 1e-4, "shape": wall}]}
    if half_model:
        d["boundaries"] = [{"type": "symmetry", "axis": "x", "position": 0.0}]
    return d


def _resolved(deck: dict, spacing: float, rz: bool = False) -> dict:
    deck = json.loads(json.dumps(deck))
    deck["bodies"][1]["spacing"] = spacing
    out = load_deck(deck).resolved_dict()
    if rz:  # this version's decks refuse r-z; the analysis reads the resolved dict
        out["geometry"] = "axisymmetric"
    return out


def _wall(dim, s, half_model=False, cylinder=False):
    """Lattice of the wall (cell centres), wall thickness along the last axis."""
    n_in = int(round(2 * HALF / s))
    start = 0.0 if half_model else -HALF
    n0 = n_in // 2 if half_model else n_in
    axes = [start + s * (0.5 + np.arange(n0))] + [-HALF + s * (0.5 + np.arange(n_in))] * (dim - 2)
    axes.append(-T + s * (0.5 + np.arange(int(round(T / s)))))
    x = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, dim)
    if cylinder:
        x = x[np.hypot(x[:, 0], x[:, 1]) < HALF]
    return x


def _snap(x, s, dim, damage=None, rz=False):
    n = x.shape[0]
    x3 = np.zeros((n, 3))
    x3[:, :dim] = x
    vol = s**dim if not rz else 2 * math.pi * np.abs(x[:, 0]) * s * s
    f = {"points": x3, "smoothing_length": np.full(n, 1.3 * s), "mass": RHO * vol * np.ones(n),
         "body": np.ones(n, np.int32), "velocity": np.zeros((n, 3))}
    if damage is not None:
        f["damage"] = damage
    return f


def _radius(x, dim, rz=False):
    return np.abs(x[:, 0]) if (dim == 2) else np.hypot(x[:, 0], x[:, 1])


SPACINGS = (T / 4, T / 8)
CASES = [(3, False, False, False), (3, True, False, False), (3, False, True, False),
         (2, False, False, False), (2, False, False, True)]  # dim, half model, cylinder, rz


def _ids(c):
    dim, half, cyl, rz = c
    return f"{dim}d" + ("-half" if half else "") + ("-cyl" if cyl else "") + ("-rz" if rz else "")


@pytest.mark.parametrize("case", CASES, ids=_ids)
def test_intact_and_bulged_walls_are_not_perforated(case):
    dim, half, cyl, rz = case
    for s in SPACINGS:
        deck = _resolved(_deck(dim, half, cyl), s, rz)
        x = _wall(dim, s, half, cyl)
        rep = analyse_snapshot(_snap(x, s, dim, rz=rz), deck, "wall")
        assert not rep["perforated"] and rep["hole_diameter"] == 0.0
        assert rep["detached_spall_mass"] == 0.0
        assert rep["max_back_face_deflection"] == pytest.approx(0.0, abs=1e-12)
        assert rep["wall"]["thickness"] == pytest.approx(T)
        # a smooth bulge 1.5 t deep behind the back face: deflected, not perforated
        r = _radius(x, dim)
        xb = x.copy()
        xb[:, -1] -= 1.5 * T * np.exp(-(r / (2 * T)) ** 2)
        rep = analyse_snapshot(_snap(xb, s, dim, rz=rz), deck, "wall")
        assert not rep["perforated"], rep["reason"]
        assert rep["max_back_face_deflection"] == pytest.approx(1.5 * T, rel=0.02)


@pytest.mark.parametrize("case", CASES, ids=_ids)
def test_punched_hole_diameter_within_a_spacing(case):
    dim, half, cyl, rz = case
    radius = 1.5 * T
    for s in SPACINGS:
        deck = _resolved(_deck(dim, half, cyl), s, rz)
        x = _wall(dim, s, half, cyl)
        keep = _radius(x, dim) >= radius
        rep = analyse_snapshot(_snap(x[keep], s, dim, rz=rz), deck, "wall")
        assert rep["perforated"] and rep["by_hole"] and not rep["by_spall"]
        assert rep["holes"] == 1
        assert abs(rep["hole_diameter"] - 2 * radius) <= s, (s, rep["hole_diameter"])
        # the same plug failed (damage 1) instead of removed: a hole too
        dmg = np.where(keep, 0.0, 1.0)
        rep2 = analyse_snapshot(_snap(x, s, dim, damage=dmg, rz=rz), deck, "wall")
        assert rep2["perforated"] and rep2["hole_diameter"] == pytest.approx(rep["hole_diameter"])
        # damaged but not failed (0.99): intact
        rep3 = analyse_snapshot(_snap(x, s, dim, damage=0.99 * (1 - dmg), rz=rz), deck, "wall")
        assert not rep3["perforated"]
        # hole rule "moved": the failed plug still in place covers, the removed one does not
        moved = PerforationOptions(hole_rule="moved")
        rep4 = analyse_snapshot(_snap(x, s, dim, damage=dmg, rz=rz), deck, "wall", moved)
        assert not rep4["perforated"] and rep4["options"]["hole_rule"] == "moved", rep4["reason"]
        rep5 = analyse_snapshot(_snap(x[keep], s, dim, rz=rz), deck, "wall", moved)
        assert rep5["perforated"] and rep5["hole_diameter"] == pytest.approx(rep["hole_diameter"])
        # the failed plug pushed out behind the back face by two thicknesses: a hole again
        xp = x.copy()
        xp[~keep, -1] += 2 * T * wall_frame(deck, "wall").normal[dim - 1]
        rep6 = analyse_snapshot(_snap(xp, s, dim, damage=dmg, rz=rz), deck, "wall", moved)
        assert rep6["perforated"] and rep6["hole_diameter"] == pytest.approx(rep["hole_diameter"])


@pytest.mark.parametrize("case", CASES, ids=_ids)
def test_detached_back_face_chip_is_spall(case):
    dim, half, cyl, rz = case
    verdicts = []
    for s in SPACINGS:
        deck = _resolved(_deck(dim, half, cyl), s, rz)
        x = _wall(dim, s, half, cyl)
        chip = (_radius(x, dim) < T) & (x[:, -1] < -0.5 * T)  # back half, radius t
        xc = x.copy()
        xc[chip, -1] -= 0.5 * T + 4 * s  # off the wall, beyond the linking reach
        rep = analyse_snapshot(_snap(xc, s, dim, rz=rz), deck, "wall")
        snap = _snap(x, s, dim, rz=rz)
        expect = float(snap["mass"][chip].sum()) * (2 if half else 1)
        assert rep["detached_spall_mass"] == pytest.approx(expect, rel=1e-9)
        assert rep["by_spall"] and not rep["by_hole"], rep["reason"]
        verdicts.append(rep["perforated"])
        # one particle off the back face: below the threshold at either spacing (r-z:
        # next to the axis; farther out a particle is a ring of comparable mass)
        r_one = 0.5 * s if rz else 2 * T
        one = np.argmin(np.abs(_radius(x, dim) - r_one) + np.abs(x[:, -1] + T - 0.5 * s))
        x1 = x.copy()
        x1[one, -1] -= 4 * s
        rep1 = analyse_snapshot(_snap(x1, s, dim, rz=rz), deck, "wall")
        assert rep1["detached_spall_mass"] > 0.0 and not rep1["perforated"]
    assert verdicts == [True, True]


def test_half_model_equals_full_model_and_frame():
    s = T / 4
    full = _resolved(_deck(3), s)
    half = _resolved(_deck(3, half_model=True), s)
    fr = wall_frame(half, "wall")
    assert np.allclose(fr.normal, [0, 0, 1]) or np.allclose(fr.normal, [0, 0, -1])
    assert fr.planes == [(0, 0.0, "positive")]
    x = _wall(3, s)
    xh = _wall(3, s, half_model=True)
    # an off-centre hole straddling the plane x = 0
    for xx, deck in ((x, full), (xh, half)):
        keep = np.hypot(xx[:, 0], xx[:, 1] - 2e-3) >= 2.5e-3
        rep = analyse_snapshot(_snap(xx[keep], s, 3), deck, "wall")
        rep.pop("wall")
        rep.pop("options")
        if deck is full:
            ref = rep
    for key in ("hole_diameter", "hole_area", "detached_spall_mass", "intact_wall_mass"):
        assert rep[key] == pytest.approx(ref[key], rel=1e-9), key


def test_wall_torn_at_its_edge_band_is_not_a_hole_but_a_destroyed_wall_is():
    s = T / 4
    deck = _resolved(_deck(2), s)
    x = _wall(2, s)
    keep = x[:, 0] < HALF - 0.5 * T  # the outer 0.5 t of one edge gone (pull-in)
    rep = analyse_snapshot(_snap(x[keep], s, 2), deck, "wall")
    assert not rep["perforated"] and rep["edge_uncovered_area"] > 0.0
    rep = analyse_snapshot(_snap(x, s, 2, damage=np.ones(len(x))), deck, "wall")
    assert rep["perforated"] and rep["hole_diameter"] > 1.9 * HALF


def _write_run(path, deck, snap):
    run = path / "run"
    (run / "snapshots").mkdir(parents=True)
    (run / "deck.resolved.toml").write_text(tomli_w.dumps(deck))
    pvd = PvdCollection(run / "snapshots.pvd")
    for k, (t, f) in enumerate(((0.0, snap), (1e-6, snap))):
        name = f"snapshots/step_{k:07d}.vtu"
        write_vtu(run / name, f["points"], {a: b for a, b in f.items() if a != "points"}, time=t)
        pvd.add(t, name)
    return run


def test_cli_json_keys_and_errors(tmp_path, capsys):
    from impactsph.cli import main

    s = T / 4
    deck = _resolved(_deck(2), s)
    x = _wall(2, s)
    keep = np.abs(x[:, 0]) >= 1.5 * T
    run = _write_run(tmp_path, deck, _snap(x[keep], s, 2))
    rep = analyse_run(run, "wall")
    assert rep["time"] == 1e-6 and rep["perforated"]
    out = tmp_path / "p.json"
    assert main(["perforation", str(run), "--rear-wall", "wall", "--out", str(out)]) == 0
    got = json.loads(out.read_text())
    for key in ("perforated", "reason", "hole_diameter", "max_back_face_deflection",
                "detached_spall_mass"):
        assert key in got
    assert got["perforated"] is True and got["hole_diameter"] == pytest.approx(rep["hole_diameter"])
    capsys.readouterr()
    assert main(["perforation", str(run), "--rear-wall", "wall"]) == 0
    assert json.loads(capsys.readouterr().out)["perforated"] is True
    assert main(["perforation", str(run), "--rear-wall", "nope"]) == 2
    assert "nope" in capsys.readouterr().err
    # the same wall with the plug failed in place: a hole by default, none under "moved"
    failed = _write_run(tmp_path / "failed", deck, _snap(x, s, 2, damage=np.where(keep, 0.0, 1.0)))
    for rule, verdict in (("failed", True), ("moved", False)):
        assert main(["perforation", str(failed), "--rear-wall", "wall", "--hole-rule", rule]) == 0
        got = json.loads(capsys.readouterr().out)
        assert got["perforated"] is verdict and got["options"]["hole_rule"] == rule
    assert main(["perforation", str(tmp_path / "none"), "--rear-wall", "wall"]) == 2
