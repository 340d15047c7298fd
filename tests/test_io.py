"""Outputs: atomic writes, .vtu/.pvtu/.pvd (meshio and VTK's own readers),
checkpoints, stats.csv on resume, summary.json, load_run."""

from __future__ import annotations

import json
import math

import meshio
import numpy as np
import pytest

from impactsph import load_run as public_load_run
from impactsph.io import (
    PvdCollection,
    StatsWriter,
    atomic_path,
    atomic_write_bytes,
    atomic_write_text,
    checkpoint_path,
    latest_checkpoint,
    load_run,
    piece_name,
    point_data_spec,
    read_checkpoint,
    read_snapshot,
    read_stats,
    snapshot_name,
    write_checkpoint,
    write_pvtu,
    write_snapshot,
    write_summary,
    write_vtu,
)
from impactsph.io.atomic import is_temp_name, temp_sibling


def particle_fields(n: int, seed: int = 0) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Every snapshot field of INTERFACE.md section 4, with their dtypes."""
    rng = np.random.default_rng(seed)
    fields = {
        "density": rng.uniform(2000, 3000, n),
        "pressure": rng.normal(0, 1e9, n),
        "velocity": rng.normal(0, 1e3, (n, 3)),
        "internal_energy": rng.uniform(0, 1e6, n),
        "smoothing_length": rng.uniform(1e-4, 2e-4, n),
        "mass": rng.uniform(1e-6, 2e-6, n),
        "material": rng.integers(0, 3, n).astype(np.int32),
        "body": rng.integers(0, 2, n).astype(np.int32),
        "id": (np.arange(n, dtype=np.int64) + 2**40),  # needs 64 bits
        "temperature": rng.uniform(293, 900, n),
        "plastic_strain": rng.uniform(0, 1, n),
        "deviatoric_stress": rng.normal(0, 1e8, (n, 6)),
        "burn_fraction": rng.uniform(0, 1, n),
        "sound_speed": rng.uniform(1e3, 6e3, n),
    }
    return rng.normal(0, 1e-2, (n, 3)), fields


def no_files_but(directory, names):
    assert sorted(p.name for p in directory.iterdir()) == sorted(names)


# --------------------------------------------------------------------------- atomic


def test_atomic_write_replaces_and_leaves_no_temp(tmp_path):
    p = tmp_path / "a.txt"
    atomic_write_text(p, "one")
    atomic_write_text(p, "two")
    assert p.read_text() == "two"
    atomic_write_bytes(tmp_path / "b.bin", b"\x00\x01")
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01"
    no_files_but(tmp_path, ["a.txt", "b.bin"])


def test_atomic_path_failure_leaves_nothing(tmp_path):
    p = tmp_path / "x.h5"
    with pytest.raises(RuntimeError, match="boom"):
        with atomic_path(p) as tmp:
            assert tmp.parent == tmp_path and tmp.name.startswith(".") and is_temp_name(tmp.name)
            with open(tmp, "wb") as f:
                f.write(b"half")
                raise RuntimeError("boom")
    no_files_but(tmp_path, [])
    # and an existing file survives a failed rewrite untouched
    atomic_write_text(p, "good")
    with pytest.raises(ValueError):
        with atomic_path(p) as tmp:
            tmp.write_text("bad")
            raise ValueError
    assert p.read_text() == "good"
    no_files_but(tmp_path, ["x.h5"])


def test_writer_raising_midway_leaves_no_file(tmp_path):
    """A real writer (write_vtu) failing on a bad field half-way."""
    pts, fields = particle_fields(10)
    fields["broken"] = np.zeros(7)  # wrong length: raises while building the file
    with pytest.raises(ValueError, match="broken"):
        write_vtu(tmp_path / "s.vtu", pts, fields)
    no_files_but(tmp_path, [])


# --------------------------------------------------------------------------- vtu


def test_vtu_roundtrip_meshio(tmp_path):
    pts, fields = particle_fields(50)
    path = write_vtu(tmp_path / "s.vtu", pts, fields, time=2.5e-6)
    m = meshio.read(path)
    np.testing.assert_array_equal(m.points, pts)
    assert m.cells[0].type == "vertex" and len(m.cells[0].data) == 50
    for name, a in fields.items():
        got = m.point_data[name]
        assert got.dtype == a.dtype, name
        np.testing.assert_array_equal(got.reshape(a.shape), a, err_msg=name)
    assert m.point_data["deviatoric_stress"].shape == (50, 6)
    assert m.field_data["TimeValue"][0] == 2.5e-6


def test_vtu_pads_2d_points(tmp_path):
    xy = np.arange(8.0).reshape(4, 2)
    m = meshio.read(write_vtu(tmp_path / "s.vtu", xy, {"density": np.ones(4)}))
    np.testing.assert_array_equal(m.points, np.column_stack([xy, np.zeros(4)]))


def test_vtu_roundtrip_vtk_reader(tmp_path):
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkIOXML import vtkXMLUnstructuredGridReader

    pts, fields = particle_fields(40)
    path = write_vtu(tmp_path / "s.vtu", pts, fields, time=1e-6)
    reader = vtkXMLUnstructuredGridReader()
    reader.SetFileName(str(path))
    reader.Update()
    assert reader.GetErrorCode() == 0
    grid = reader.GetOutput()
    assert grid.GetNumberOfPoints() == 40 and grid.GetNumberOfCells() == 40
    assert grid.GetCellType(0) == 1  # VTK_VERTEX
    np.testing.assert_array_equal(vtk_to_numpy(grid.GetPoints().GetData()), pts)
    pd = grid.GetPointData()
    assert pd.GetNumberOfArrays() == len(fields)
    for name, a in fields.items():
        arr = pd.GetArray(name)
        assert arr is not None, name
        got = vtk_to_numpy(arr)
        assert got.dtype == a.dtype, name
        np.testing.assert_array_equal(got.reshape(a.shape), a, err_msg=name)
    stress = pd.GetArray("deviatoric_stress")
    assert stress.GetNumberOfComponents() == 6
    assert [stress.GetComponentName(i) for i in range(6)] == ["xx", "yy", "zz", "xy", "yz", "zx"]
    assert vtk_to_numpy(grid.GetFieldData().GetArray("TimeValue"))[0] == 1e-6


def _write_two_piece_snapshot(tmp_path, n0=30, n1=17):
    pts, fields = particle_fields(n0 + n1, seed=3)
    snaps = tmp_path / "snapshots"
    pieces = [piece_name(5, 0), piece_name(5, 1)]
    for rank, sl in enumerate((slice(0, n0), slice(n0, None))):
        write_vtu(snaps / pieces[rank], pts[sl], {k: v[sl] for k, v in fields.items()}, time=1e-6)
    write_pvtu(snaps / snapshot_name(5, parallel=True), pieces, point_data_spec(fields))
    return pts, fields


def test_pvtu_two_pieces_vtk_reader(tmp_path):
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkIOXML import vtkXMLPUnstructuredGridReader

    pts, fields = _write_two_piece_snapshot(tmp_path)
    reader = vtkXMLPUnstructuredGridReader()
    reader.SetFileName(str(tmp_path / "snapshots" / "step_0000005.pvtu"))
    reader.Update()
    grid = reader.GetOutput()
    assert grid.GetNumberOfPoints() == 47
    np.testing.assert_array_equal(vtk_to_numpy(grid.GetPoints().GetData()), pts)
    for name, a in fields.items():
        got = vtk_to_numpy(grid.GetPointData().GetArray(name))
        assert got.dtype == a.dtype, name
        np.testing.assert_array_equal(got.reshape(a.shape), a, err_msg=name)


def test_pvtu_two_pieces_load_run(tmp_path):
    pts, fields = _write_two_piece_snapshot(tmp_path, n0=0, n1=12)  # an empty rank too
    pvd = PvdCollection(tmp_path / "snapshots.pvd")
    pvd.add(1e-6, "snapshots/step_0000005.pvtu")
    run = load_run(tmp_path)
    assert run.times == [1e-6] and len(run) == 1
    snap = run[0]
    np.testing.assert_array_equal(snap["points"], pts)
    for name, a in fields.items():
        assert snap[name].dtype == a.dtype
        np.testing.assert_array_equal(snap[name], a, err_msg=name)


def test_pvd_times_and_load_run(tmp_path):
    times = [0.0, 1e-6, 2.5e-6, 1 / 3 * 1e-5]
    pvd = PvdCollection(tmp_path / "snapshots.pvd")
    for k, t in enumerate(times):
        pts, fields = particle_fields(5 + k, seed=k)
        rel = f"snapshots/{snapshot_name(10 * k)}"
        write_vtu(tmp_path / rel, pts, fields, time=t)
        pvd.add(t, rel)
    run = public_load_run(tmp_path)
    assert run.times == times  # exact: written with repr
    assert len(run) == 4
    assert run[-1]["points"].shape == (8, 3)
    assert run.snapshot_at(1.1e-6)["id"].shape == (6,)  # nearest: t = 1e-6
    assert run.index_at(-1.0) == 0 and run.index_at(1.0) == 3
    assert run.step_of(2) == 20
    with pytest.raises(IndexError):
        run[4]
    # resume: drop everything after 1e-6, add again
    pvd = PvdCollection.load(tmp_path / "snapshots.pvd")
    assert pvd.times == times
    dropped = pvd.truncate_after(1e-6)
    assert dropped == ["snapshots/step_0000020.vtu", "snapshots/step_0000030.vtu"]
    pvd.add(2e-6, "snapshots/step_0000020.vtu")
    assert load_run(tmp_path).times == [0.0, 1e-6, 2e-6]
    assert load_run(tmp_path).summary is None and load_run(tmp_path).stats is None


def test_load_run_without_pvd_scans_snapshots(tmp_path):
    for k, t in enumerate([2e-6, 1e-6]):
        pts, fields = particle_fields(4, seed=k)
        write_vtu(tmp_path / "snapshots" / snapshot_name(k + 1), pts, fields, time=t)
    (tmp_path / "snapshots" / ".step_0000009.vtu.tmp-1-ab").write_bytes(b"junk")
    run = load_run(tmp_path)
    assert run.times == [1e-6, 2e-6]
    assert run.files[0].name == "step_0000002.vtu"


def test_read_snapshot_meshio_written_file(tmp_path):
    """Files not written by us (base64 + zlib, as meshio writes them) still load."""
    pts, fields = particle_fields(9)
    mesh = meshio.Mesh(pts, [("vertex", np.arange(9)[:, None])], point_data=fields)
    meshio.write(tmp_path / "m.vtu", mesh)
    snap = read_snapshot(tmp_path / "m.vtu")
    np.testing.assert_array_equal(snap["points"], pts)
    np.testing.assert_array_equal(snap["deviatoric_stress"], fields["deviatoric_stress"])


def test_write_vtu_many_particles_is_fast(tmp_path):
    import time

    pts, fields = particle_fields(200_000)
    t0 = time.perf_counter()
    write_vtu(tmp_path / "big.vtu", pts, fields)
    elapsed = time.perf_counter() - t0
    assert elapsed < 2.0, elapsed  # ~40 MB; a Python loop over particles would take far longer
    snap = read_snapshot(tmp_path / "big.vtu")
    np.testing.assert_array_equal(snap["id"], fields["id"])


# --------------------------------------------------------------------------- checkpoint


def test_checkpoint_bit_for_bit(tmp_path):
    rng = np.random.default_rng(7)
    arrays = {
        "x": rng.normal(size=(100, 3)),
        "S": rng.normal(size=(100, 6)) * 1e9,
        "rho": np.array([np.nan, np.inf, -0.0, 5e-324, 1.0]),
        "id": np.arange(100, dtype=np.int64) * 2**33,
        "material": np.zeros(100, np.int32),
        "light_time": np.full(100, np.inf),
        "flags": np.array([True, False]),
        "neighbors/offsets": np.arange(5, dtype=np.int64),
        "scalar": np.float64(0.1),
    }
    attrs = {
        "step": np.int64(200),
        "time": 0.1 + 0.2,
        "dt": np.float64(1e-9),
        "name": "run",
        "list": [1, 2.5, "a"],
        "nested": {"a": None, "nan": float("nan")},
    }
    path = write_checkpoint(checkpoint_path(tmp_path, 200), arrays, attrs)
    assert path.name == "checkpoint_0000200.h5"
    got, got_attrs = read_checkpoint(path)
    assert set(got) == set(arrays)
    for name, a in arrays.items():
        a = np.asarray(a)
        assert got[name].dtype == a.dtype and got[name].shape == a.shape, name
        assert got[name].tobytes() == a.tobytes(), name
    assert got_attrs["time"] == 0.1 + 0.2 and got_attrs["step"] == 200
    assert got_attrs["list"] == [1, 2.5, "a"] and got_attrs["name"] == "run"
    assert math.isnan(got_attrs["nested"]["nan"]) and got_attrs["nested"]["a"] is None


def test_latest_checkpoint_ignores_temp_and_broken(tmp_path):
    assert latest_checkpoint(tmp_path) is None
    for step in (100, 300, 2000):
        write_checkpoint(checkpoint_path(tmp_path, step), {"x": np.zeros(3)}, {"step": step})
    d = tmp_path / "checkpoints"
    # an interrupted write of a newer one, and a stray broken file
    (d / ".checkpoint_0009999.h5.tmp-123-abcd").write_bytes(b"partial")
    (temp_sibling(checkpoint_path(tmp_path, 5000))).write_bytes(b"partial")
    assert latest_checkpoint(tmp_path) == checkpoint_path(tmp_path, 2000)  # 2000 > 300 numerically
    checkpoint_path(tmp_path, 3000).write_bytes(b"not hdf5")
    assert latest_checkpoint(tmp_path) == checkpoint_path(tmp_path, 2000)
    # a failed write leaves nothing behind
    with pytest.raises(TypeError):
        write_checkpoint(checkpoint_path(tmp_path, 4000), {"bad": np.array(["s"])}, {})
    assert not checkpoint_path(tmp_path, 4000).exists()
    assert sum(1 for p in d.iterdir() if "4000" in p.name) == 0


# --------------------------------------------------------------------------- stats


def test_stats_write_and_truncate_on_resume(tmp_path):
    path = tmp_path / "stats.csv"
    cols = ["step", "time", "dt", "energy_total"]
    with StatsWriter(path, cols) as w:
        for step in range(1, 11):
            w.write({"step": step, "time": step * 0.1, "dt": np.float64(1e-9), "energy_total": 1.0})
        # each row is on disk right away
        assert path.read_text().count("\n") == 1 + 10
        with pytest.raises(ValueError, match="typo"):
            w.write({"step": 11, "typo": 1})
    # simulate a crash mid-line
    with open(path, "a") as f:
        f.write("11,1.1,1e-")
    with StatsWriter(path, cols, resume_step=6) as w:
        assert read_stats(path)["step"].tolist() == [1, 2, 3, 4, 5, 6]
        w.write({"step": 7, "time": 0.7, "dt": 2e-9, "energy_total": float("nan")})
    s = read_stats(path)
    assert s["step"].tolist() == [1, 2, 3, 4, 5, 6, 7]
    assert s["step"].dtype == np.int64
    assert s["time"][2] == 3 * 0.1  # exact round trip
    assert s["dt"][-1] == 2e-9 and math.isnan(s["energy_total"][-1])
    no_files_but(tmp_path, ["stats.csv"])
    # a fresh run (no resume) starts over
    StatsWriter(path, cols).close()
    assert read_stats(path)["step"].size == 0


def test_stats_resume_with_new_column(tmp_path):
    path = tmp_path / "stats.csv"
    with StatsWriter(path, ["step", "time"]) as w:
        for step in range(5):
            w.write({"step": step, "time": step * 1.0})
    with StatsWriter(path, ["step", "time", "cells"], resume_step=2) as w:
        w.write({"step": 3, "time": 3.0, "cells": 12})
    s = read_stats(path)
    assert s["step"].tolist() == [0, 1, 2, 3]
    assert np.isnan(s["cells"][:3]).all() and s["cells"][3] == 12


# --------------------------------------------------------------------------- summary


def test_summary_numpy_and_nan(tmp_path):
    summary = {
        "status": "failed",
        "reason": "non-finite pressure",
        "steps": np.int64(12),
        "time": np.float64(1e-6),
        "ok": np.bool_(False),
        "conservation": {
            "energy_relative_change": float("nan"),
            "momentum_final": np.array([0.0, np.inf, -1.0]),
        },
        "levels": (1, 2),
    }
    path = write_summary(tmp_path / "summary.json", summary)
    text = path.read_text()
    assert "NaN" not in text and "Infinity" not in text
    got = json.loads(text)
    assert got["steps"] == 12 and isinstance(got["steps"], int)
    assert got["time"] == 1e-6 and got["ok"] is False
    assert got["conservation"]["energy_relative_change"] is None
    assert got["conservation"]["momentum_final"] == [0.0, None, -1.0]
    assert got["levels"] == [1, 2]
    assert load_run(tmp_path).summary == got
    with pytest.raises(TypeError):
        write_summary(tmp_path / "bad.json", {"x": object()})
    no_files_but(tmp_path, ["summary.json"])


def test_write_snapshot_2d_pads_and_registers(tmp_path):
    x = np.random.default_rng(1).random((6, 2))
    v = np.ones((6, 2))
    for step, t in ((0, 0.0), (7, 3e-7)):
        path = write_snapshot(tmp_path, step, t, x, {"velocity": v, "id": np.arange(6)})
    assert path == tmp_path / "snapshots" / "step_0000007.vtu"
    run = load_run(tmp_path)
    assert run.times == [0.0, 3e-7]
    assert run[1]["velocity"].shape == (6, 3) and np.all(run[1]["velocity"][:, 2] == 0)
    assert run[1]["points"].shape == (6, 3)
    assert read_pvd_names(tmp_path) == ["snapshots/step_0000000.vtu", "snapshots/step_0000007.vtu"]


def read_pvd_names(run_dir):
    import xml.etree.ElementTree as ET

    root = ET.parse(run_dir / "snapshots.pvd").getroot()
    assert root.tag == "VTKFile" and root.get("type") == "Collection"
    return [d.get("file") for d in root.iter("DataSet")]
