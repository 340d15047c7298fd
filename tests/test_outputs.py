"""The files of a run (INTERFACE.md section 4) as written by the real
``impactsph run``: VTK XML snapshots readable by VTK's own reader and by
meshio with every listed field, snapshots.pvd landing exactly on the deck's
output times, stats.csv one row per step, summary.json with every key,
deck.resolved.toml loading back, and load_run."""

from __future__ import annotations

import tomllib
from pathlib import Path

import meshio
import numpy as np
import pytest
from runhelp import jwl_deck, run_cli, sedov_deck, solid_deck, write_deck

from impactsph.deck import load_deck
from impactsph.driver import STATS_COLUMNS
from impactsph.io import checkpoint_path, load_run, read_checkpoint, read_stats, read_summary
from impactsph.io.vtk import read_pvd

BASE_FIELDS = {  # name -> components
    "density": 1, "pressure": 1, "velocity": 3, "internal_energy": 1, "smoothing_length": 1,
    "mass": 1, "material": 1, "body": 1, "id": 1, "sound_speed": 1, "temperature": 1,
}
SOLID_FIELDS = {"deviatoric_stress": 6, "plastic_strain": 1}
JWL_FIELDS = {"burn_fraction": 1}
FAILURE_FIELDS = SOLID_FIELDS | {"damage": 1}
INT_FIELDS = {"material", "body", "id"}

SUMMARY_KEYS = {
    "status", "reason", "steps", "time", "wall_seconds", "particles", "ranks", "threads",
    "particle_steps_per_second", "conservation", "neighbor_search", "timing",
}
CONSERVATION_KEYS = {"mass_relative_change", "energy_initial", "energy_final", "energy_relative_change",
                     "momentum_initial", "momentum_final"}
NEIGHBOR_KEYS = {"method", "candidates_per_particle", "neighbors_per_particle", "cells", "levels"}
TIMING_KEYS = {"neighbor_search_seconds", "physics_seconds", "io_seconds"}


def vtk_read(path: Path) -> dict[str, np.ndarray]:
    """Point data of a .vtu through VTK's own reader.  vtk is imported here, plainly
    (it is in the test extras: without it the reader tests fail, the rest still run)."""
    import vtk
    from vtk.util.numpy_support import vtk_to_numpy

    reader = vtk.vtkXMLUnstructuredGridReader()
    reader.SetFileName(str(path))
    reader.Update()
    grid = reader.GetOutput()
    assert reader.GetErrorCode() == 0
    out = {"points": vtk_to_numpy(grid.GetPoints().GetData())}
    pd = grid.GetPointData()
    for k in range(pd.GetNumberOfArrays()):
        arr = pd.GetArray(k)
        out[arr.GetName()] = vtk_to_numpy(arr)
    out["_cells"] = grid.GetNumberOfCells()
    out["_cell_type"] = grid.GetCellType(0) if grid.GetNumberOfCells() else None
    out["_vertex_type"] = vtk.VTK_VERTEX
    return out


def check_snapshot(path: Path, fields: dict[str, int], n: int) -> dict[str, np.ndarray]:
    """Open with VTK and meshio; every field with its components; both agree."""
    v = vtk_read(path)
    m = meshio.read(path)
    assert v["points"].shape == (n, 3) and m.points.shape == (n, 3)
    assert v["_cells"] == n and v["_cell_type"] == v["_vertex_type"]
    assert np.array_equal(v["points"], m.points)
    missing_vtk = set(fields) - set(v)
    missing_meshio = set(fields) - set(m.point_data)
    assert not missing_vtk and not missing_meshio, (missing_vtk, missing_meshio)
    for name, ncomp in fields.items():
        a, b = v[name], m.point_data[name]
        assert a.shape == ((n,) if ncomp == 1 else (n, ncomp)), (name, a.shape)
        assert np.array_equal(a, b), name
        if name in INT_FIELDS:
            assert a.dtype.kind == "i", (name, a.dtype)
        else:
            assert a.dtype == np.float64, (name, a.dtype)
    assert v["id"].dtype == np.int64 and m.point_data["id"].dtype == np.int64
    return {k: m.point_data[k] for k in fields} | {"points": m.points}


@pytest.fixture(scope="module")
def sedov_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sedov")
    deck = sedov_deck(cells=16, end=0.02, times=(0.004, 0.0105, 0.017))
    deck["output"]["every"] = 0.003  # 3 x 0.003 = 0.009000000000000001 in floats
    deck["output"]["checkpoint_every"] = 0.01
    path = write_deck(tmp, "sedov", deck)
    proc = run_cli("run", path, "--out", tmp / "run", "--quiet")
    assert proc.returncode == 0, proc.stderr
    return tmp / "run", deck, path


def test_snapshots_open_in_vtk_and_meshio(sedov_run):
    run, deck, _ = sedov_run
    pvd = read_pvd(run / "snapshots.pvd")
    assert len(pvd) == 11
    n = 256
    for _, rel in pvd:
        snap = check_snapshot(run / rel, BASE_FIELDS, n)
        assert np.all(snap["points"][:, 2] == 0.0)  # 2D padded to 3D
        assert np.all(snap["velocity"][:, 2] == 0.0)
        assert sorted(snap["id"]) == list(range(n))
        assert np.all(snap["density"] > 0) and np.all(snap["smoothing_length"] > 0)
        assert set(np.unique(snap["material"])) == {0} and set(np.unique(snap["body"])) == {0}
    # the final snapshot holds exactly the final state
    summary = read_summary(run / "summary.json")
    step = summary["steps"]
    arrays, _ = read_checkpoint(checkpoint_path(run, step))
    last = meshio.read(run / pvd[-1][1])
    assert pvd[-1][1] == f"snapshots/step_{step:07d}.vtu"
    order = np.argsort(arrays["id"])
    by_id = np.argsort(last.point_data["id"])
    assert np.array_equal(last.points[by_id, :2], arrays["x"][order])
    assert np.array_equal(last.point_data["density"][by_id], arrays["rho"][order])
    assert np.array_equal(last.point_data["internal_energy"][by_id], arrays["e"][order])
    assert np.array_equal(last.point_data["velocity"][by_id, :2], arrays["v"][order])
    assert np.array_equal(last.point_data["pressure"][by_id], arrays["p"][order])


def test_pvd_times_land_on_the_output_times(sedov_run):
    run, deck, _ = sedov_run
    times = [t for t, _ in read_pvd(run / "snapshots.pvd")]
    # 0, output.times exactly, the multiples of every = 0.003 as decimals (0.009, not
    # 0.009000000000000001), the end
    assert times == [0.0, 0.003, 0.004, 0.006, 0.009, 0.0105, 0.012, 0.015, 0.017, 0.018, 0.02]
    st = read_stats(run / "stats.csv")
    for t in times:
        assert np.count_nonzero(st["time"] == t) == 1, t
    # checkpoint_every = 0.01: a checkpoint exactly at t = 0.01 (and the final one)
    cks = sorted((run / "checkpoints").glob("checkpoint_*.h5"))
    ck_times = [read_checkpoint(p)[1]["time"] for p in cks]
    assert ck_times == [0.01, 0.02]


def test_stats_one_row_per_step(sedov_run):
    run, _, _ = sedov_run
    st = read_stats(run / "stats.csv")
    header = (run / "stats.csv").read_text().splitlines()[0].split(",")
    assert header == STATS_COLUMNS
    summary = read_summary(run / "summary.json")
    steps = summary["steps"]
    assert steps > 20
    assert list(st["step"]) == list(range(steps + 1))
    t, dt = st["time"], st["dt"]
    assert t[0] == 0.0 and t[-1] == summary["time"] == 0.02
    assert np.all(np.diff(t) > 0)
    assert np.allclose(np.diff(t), dt[1:], rtol=1e-9, atol=0)
    assert np.all(st["particles"] == 256)
    assert np.all(st["mass"] == st["mass"][0])
    e = st["total_energy"]
    assert abs(e[-1] - e[0]) / e[0] < 2e-3  # a Sedov blast conserves energy
    assert np.allclose(e, st["kinetic_energy"] + st["internal_energy"], rtol=1e-12)
    assert np.all(st["neighbors_per_particle"] > 5) and np.all(st["candidates_per_particle"] >= st["neighbors_per_particle"])
    assert np.all(st["ghosts"] > 0)  # two symmetry planes
    assert summary["conservation"]["energy_final"] == e[-1]


def test_summary_has_every_key(sedov_run):
    run, _, _ = sedov_run
    s = read_summary(run / "summary.json")
    assert SUMMARY_KEYS <= set(s)
    assert CONSERVATION_KEYS <= set(s["conservation"])
    assert NEIGHBOR_KEYS <= set(s["neighbor_search"])
    assert TIMING_KEYS <= set(s["timing"])
    assert s["status"] == "completed" and s["reason"] is None
    assert s["particles"] == 256 and s["ranks"] == 1 and s["threads"] >= 1
    assert s["wall_seconds"] > 0 and s["particle_steps_per_second"] > 0
    assert s["neighbor_search"]["method"] == "uniform"
    assert s["conservation"]["mass_relative_change"] == 0.0
    assert abs(s["conservation"]["energy_relative_change"]) < 2e-3
    assert len(s["conservation"]["momentum_initial"]) == 3 == len(s["conservation"]["momentum_final"])
    assert s["conservation"]["energy_initial"] == pytest.approx(0.07783925, rel=1e-6)


def test_resolved_deck_loads_back(sedov_run):
    run, deck, path = sedov_run
    text = (run / "deck.resolved.toml").read_text()
    resolved = load_deck(run / "deck.resolved.toml")
    original = load_deck(path)
    assert resolved.resolved_dict() == original.resolved_dict()
    raw = tomllib.loads(text)
    assert raw["time"]["cfl"] == 0.3 and raw["sph"]["kernel"] == "cubic_spline"  # defaults filled in
    assert raw["output"]["times"] == [0.004, 0.0105, 0.017]
    # and `impactsph check` accepts it
    proc = run_cli("check", run / "deck.resolved.toml")
    assert proc.returncode == 0 and "256 particles" in proc.stdout


def test_load_run(sedov_run):
    run, _, _ = sedov_run
    data = load_run(run)
    pvd = read_pvd(run / "snapshots.pvd")
    assert data.times == [t for t, _ in pvd]
    assert len(data) == len(pvd)
    for k, (_, rel) in enumerate(pvd):
        m = meshio.read(run / rel)
        snap = data[k]
        for name in BASE_FIELDS:
            assert np.array_equal(snap[name], m.point_data[name]), name
    assert data.summary["status"] == "completed"
    assert list(data.stats["step"]) == list(range(data.summary["steps"] + 1))
    assert np.array_equal(data.snapshot_at(0.0104)["density"], data[data.times.index(0.0105)]["density"])


def _failure_deck() -> dict:
    """solid_deck() with a spall strength on the plate (a deck table copied from the library)."""
    from impactsph.materials import get_material

    deck = solid_deck()
    plate = get_material("Al6061-T6")
    plate.pop("sources", None)
    plate["spall_strength"] = 1.0e9
    deck["materials"] = {"plate-al": plate}
    deck["bodies"][1]["material"] = "plate-al"
    return deck


@pytest.mark.parametrize("kind", ["solid", "jwl", "failure"])
def test_model_fields(tmp_path, kind):
    deck, extra, n = {"solid": (solid_deck(), SOLID_FIELDS, 296),
                      "jwl": (jwl_deck(), JWL_FIELDS, 400),
                      "failure": (_failure_deck(), FAILURE_FIELDS, 296)}[kind]
    path = write_deck(tmp_path, kind, deck)
    proc = run_cli("run", path, "--out", tmp_path / "run", "--max-steps", 12, "--quiet")
    assert proc.returncode == 0, proc.stderr
    run = tmp_path / "run"
    pvd = read_pvd(run / "snapshots.pvd")
    assert len(pvd) == 2  # t = 0 and the stop at step 12
    fields = BASE_FIELDS | extra
    first = check_snapshot(run / pvd[0][1], fields, n)
    last = check_snapshot(run / pvd[-1][1], fields, n)
    if kind == "solid":
        assert np.all(first["deviatoric_stress"] == 0.0)
        s = last["deviatoric_stress"]
        assert np.max(np.abs(s)) > 1e6  # the impact loads the disk and the plate
        assert np.allclose(s[:, 0] + s[:, 1] + s[:, 2], 0.0, atol=1e-6 * np.max(np.abs(s)))  # traceless
        assert np.all(s[:, 4] == 0.0) and np.all(s[:, 5] == 0.0)  # 2D: no yz, zx
        assert np.all(last["temperature"] >= 293.0 - 1e-9)
        assert np.all(last["sound_speed"] > 5000.0)  # longitudinal speed of aluminium
        assert set(np.unique(last["body"])) == {0, 1} and set(np.unique(last["material"])) == {0, 1}
    elif kind == "failure":
        assert np.all(first["damage"] == 0.0)
        assert set(np.unique(last["damage"])) <= {0.0, 1.0}
    else:
        b = last["burn_fraction"]
        assert np.all((b >= 0.0) & (b <= 1.0))
        assert np.all(first["burn_fraction"] == 0.0) and b.max() > 0.0 and b.min() == 0.0  # burning
