"""Distributed runs (parallel/): decomposition and halo kernels in-process,
then ``mpiexec -n 2 impactsph run`` against the serial run.

mpi4py is a hard dependency and the mpiexec tests run by default: a missing mpi4py
or mpiexec fails them (it does not skip them).  They carry the ``mpi`` marker, so
``-m "not mpi"`` deselects them.  Every process runs with NUMBA_NUM_THREADS=1
(2 ranks on the 2 CI cores)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import mpi4py  # noqa: F401  (a hard dependency: without it this module fails to import)
import numpy as np
import pytest
import tomli_w
from conftest import load_example
from runhelp import load_script

from impactsph.boundaries import GhostSet, Plane
from impactsph.parallel.decomposition import (
    Partition,
    curve_order,
    equal_count_cut,
    owner_of,
    splitters_from_firsts,
    weighted_destinations,
)
from impactsph.parallel.halo import cell_boxes, cell_keys, match_cells, select_halo

MPIEXEC = shutil.which("mpiexec")


def _mpiexec() -> str:
    """The MPI launcher; a clear failure (not a skip) when there is none."""
    if MPIEXEC is None:
        pytest.fail("mpiexec not found on PATH: the mpiexec tests need an MPI launcher "
                    "(install MPI, e.g. Open MPI or MPICH, or deselect them with -m 'not mpi')")
    return MPIEXEC


# ------------------------------------------------------------ decomposition
def test_owner_of_matches_lexicographic_search():
    rng = np.random.default_rng(1)
    keys = rng.integers(0, 50, 2000).astype(np.uint64)
    ids = rng.permutation(2000).astype(np.int64)
    o = curve_order(keys, ids)
    sk, si, counts = equal_count_cut(keys[o], ids[o], 5)
    assert counts.tolist() == [400] * 5
    owners = owner_of(keys, ids, sk, si)
    # the r-th block of the sorted order is exactly rank r
    assert np.array_equal(owners[o], np.repeat(np.arange(5), 400))


def test_weighted_cut_balances_work():
    rng = np.random.default_rng(2)
    w = rng.uniform(1.0, 100.0, 10000)
    # the cut as two ranks holding halves of the global order would compute it
    total = float(w.sum())
    d0 = weighted_destinations(w[:4000], 0.0, total, 4)
    d1 = weighted_destinations(w[4000:], float(w[:4000].sum()), total, 4)
    dest = np.concatenate([d0, d1])
    assert np.all(np.diff(dest) >= 0)
    work = np.bincount(dest, weights=w, minlength=4)
    assert work.max() / work.mean() - 1.0 < 0.01


def test_splitters_skip_empty_ranks():
    first = np.array([[0, 0], [10, 3], [0, 0], [30, 7]], np.int64)
    sk, si = splitters_from_firsts(first, np.array([True, True, False, True]))
    assert sk.tolist() == [10, 30, 30] and si.tolist() == [3, 7, 7]
    keys = np.array([5, 10, 29, 30, 31], np.uint64)
    ids = np.array([1, 3, 1, 7, 0], np.int64)
    assert owner_of(keys, ids, sk, si).tolist() == [0, 1, 1, 3, 3]


def test_curve_keys_follow_morton_order_and_clip():
    x = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [-1e9, 5e9]])
    part = Partition.frame_for(x[:4], np.full(4, 0.1), 2)
    k = part.keys(x)
    assert k[0] < k[1] < k[2] < k[3]  # z-order: x bit below y bit
    assert k[4] < np.uint64(1) << np.uint64(62)


# --------------------------------------------------------------------- halo
def _images(p, planes, reach):
    out = [p]
    for pl in planes:
        for q in list(out):
            if abs(q[pl.axis] - pl.position) < reach:
                r = q.copy()
                r[pl.axis] = 2 * pl.position - r[pl.axis]
                out.append(r)
    return out


@pytest.mark.parametrize("dim", [2, 3])
def test_halo_selection_contains_every_needed_particle(dim):
    """Own particles A are sent to the rank of B exactly when some pair (or
    mirror pair) with a B particle can satisfy the pair rule."""
    rng = np.random.default_rng(dim)
    n = 1500
    x = rng.uniform(0.0, 1.0, (n, dim))
    sup = rng.uniform(0.03, 0.12, n)
    mine = x[:, 0] + 0.3 * x[:, 1] < 0.6  # a slanted cut
    xa, sa = np.ascontiguousarray(x[mine]), sup[mine]
    xb, sb = np.ascontiguousarray(x[~mine]), sup[~mine]
    planes = [Plane(0, 0.0, 1, "symmetry"), Plane(1, 0.0, 1, "symmetry")]
    s_max = float(sup.max())
    cell = s_max
    origin = x.min(axis=0) - cell
    bits = 62 // dim
    off = 1 << (bits - 1)

    def summary(xx, ss):
        keys = cell_keys(xx, origin, cell, bits, off)
        order = np.argsort(keys, kind="stable")
        sk = keys[order]
        cut = np.flatnonzero(sk[1:] != sk[:-1]) + 1
        starts = np.concatenate(([0], cut, [xx.shape[0]])).astype(np.int64)
        lo, hi, rmax = cell_boxes(xx, ss, order, starts)
        return sk[starts[:-1]], order, starts, lo, hi, rmax

    ka, oa, sta, loa, hia, ra = summary(xa, sa)
    kb, _, _, lob, hib, rb = summary(xb, sb)
    axes = np.array([0, 1], np.int64)
    pos = np.zeros(2)
    moff = np.zeros(ka.shape[0] + 1, np.int64)
    cnt = match_cells(loa, hia, ra, kb, lob, hib, rb, axes, pos, s_max, origin, cell, bits, off, moff,
                      np.empty(0, np.int64), False)
    np.cumsum(cnt, out=moff[1:])
    midx = np.empty(moff[-1], np.int64)
    cnt = match_cells(loa, hia, ra, kb, lob, hib, rb, axes, pos, s_max, origin, cell, bits, off, moff,
                      midx, True)
    keep = np.concatenate([midx[moff[c]: moff[c] + cnt[c]] for c in range(ka.shape[0])])
    moff = np.zeros(ka.shape[0] + 1, np.int64)
    np.cumsum(cnt, out=moff[1:])
    rrank = np.ones(kb.shape[0], np.int64)
    poff = np.zeros(xa.shape[0] + 1, np.int64)
    pc = select_halo(xa, sa, oa, sta, moff, keep, lob, hib, rb, rrank, axes, pos, s_max, 2, poff,
                     np.empty(0, np.int64), False)
    selected = pc > 0
    # brute force: j of A is needed by B if an image of x_j is within (r_i + r_j)/2 of some i in B
    needed = np.zeros(xa.shape[0], bool)
    for j in range(xa.shape[0]):
        for img in _images(xa[j].copy(), planes, s_max):
            d = np.linalg.norm(xb - img, axis=1)
            if np.any(d < 0.5 * (sb + sa[j])):
                needed[j] = True
                break
    assert needed.sum() > 50
    assert np.all(selected[needed]), "a needed particle was not sent"
    # and not much more than needed (cell boxes are tight)
    assert selected.sum() <= 1.6 * needed.sum(), (selected.sum(), needed.sum())


def test_ghosts_of_union_give_serial_pairs():
    """Mirror ghosts made from own + halo particles give every own particle
    the same mirror neighbors as ghosts made from all particles."""
    from impactsph.neighbors import make_search

    rng = np.random.default_rng(5)
    x = rng.uniform(0.0, 1.0, (800, 2))
    sup = rng.uniform(0.05, 0.15, 800)
    planes = [Plane(0, 0.0, 1, "symmetry"), Plane(1, 0.0, 1, "wall")]
    own = np.flatnonzero(x[:, 0] < 0.4)
    # halo: every other particle with an image in reach of an own particle (brute force)
    others = np.setdiff1d(np.arange(800), own)
    halo = [j for j in others
            if any(np.any(np.linalg.norm(x[own] - img, axis=1) < 0.5 * (sup[own] + sup[j]))
                   for img in _images(x[j].copy(), planes, sup.max()))]
    sel = np.concatenate([own, halo]).astype(np.int64)

    def pairs(idx, n_query):
        g = GhostSet(planes, 0)
        g.choose(x[idx], sup[idx])
        xe = np.empty((idx.shape[0] + g.n_ghost, 2))
        xe[: idx.shape[0]] = x[idx]
        se = np.empty(idx.shape[0] + g.n_ghost)
        se[: idx.shape[0]] = sup[idx]
        g.fill({"x": xe, "support": se})
        nl = make_search("brute", 2).build(xe, se, n_query=n_query)
        out = set()
        for qi in range(n_query):
            for j in nl.indices[nl.offsets[qi]: nl.offsets[qi + 1]]:
                out.add((int(idx[qi]), tuple(np.round(xe[j], 12))))
        return out

    serial = pairs(np.concatenate([own, others]).astype(np.int64), own.shape[0])
    parallel = pairs(sel, own.shape[0])
    assert serial == parallel


# ------------------------------------------------------------ mpiexec runs
ROOT = Path(__file__).resolve().parents[1]
FIELDS = ("density", "pressure", "velocity", "internal_energy", "smoothing_length", "points")


def _env():
    env = dict(os.environ, NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1", PYTHONUNBUFFERED="1")
    env.pop("IMPACTSPH_MPI", None)
    return env


def _impactsph(args, ranks=1, timeout=180):
    """Run the command (under mpiexec for ranks > 1); on a timeout the whole
    process group (mpiexec and its ranks) is killed, so no rank is left behind."""
    cmd = [shutil.which("impactsph") or "impactsph"]
    if ranks > 1:
        cmd = [_mpiexec(), "-n", str(ranks)] + cmd
    proc = subprocess.Popen(cmd + list(map(str, args)), env=_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        pytest.fail(f"timed out after {timeout} s: {' '.join(map(str, cmd + list(args)))}\n{err[-3000:]}")
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def _sedov_deck(tmp: Path) -> Path:
    deck = load_example("sedov_2d.toml")
    deck["bodies"][0]["spacing"] = 0.025
    deck["regions"][0]["shape"]["radius"] = 0.06
    deck["sph"]["neighbor_search"] = "amr"
    deck["time"]["end"] = 0.2
    deck["output"] = {"every": 0.05, "checkpoint_every": 0.1}
    path = tmp / "sedov_small.toml"
    path.write_text(tomli_w.dumps(deck))
    return path


def _final(run_dir: Path) -> dict:
    from impactsph import load_run

    snap = load_run(run_dir)[-1]
    o = np.argsort(snap["id"])
    return {k: np.asarray(v)[o] for k, v in snap.items()}


def _assert_close(a: dict, b: dict, rtol: float = 1e-8):
    assert np.array_equal(a["id"], b["id"])
    for k in FIELDS:
        x, y = np.asarray(a[k], float), np.asarray(b[k], float)
        scale = max(float(np.max(np.abs(y))), 1e-300)
        err = float(np.max(np.abs(x - y))) / scale
        assert err <= rtol, f"{k}: relative difference {err:.2e}"


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    _mpiexec()
    tmp = tmp_path_factory.mktemp("mpi")
    deck = _sedov_deck(tmp)
    out = {"deck": deck, "tmp": tmp}
    jobs = {
        "serial": (1, ["run", deck, "--out", tmp / "serial", "--max-steps", 40, "--quiet"]),
        "mpi": (2, ["run", deck, "--out", tmp / "mpi", "--max-steps", 40, "--quiet"]),
        "serial20": (1, ["run", deck, "--out", tmp / "serial20", "--max-steps", 20, "--quiet"]),
        "mpi20": (2, ["run", deck, "--out", tmp / "mpi20", "--max-steps", 20, "--quiet"]),
    }
    for name, (ranks, args) in jobs.items():
        proc = _impactsph(args, ranks=ranks)
        assert proc.returncode == 0, f"{name}: {proc.stderr[-3000:]}"
        out[name] = tmp / name
    return out


@pytest.mark.mpi
def test_two_ranks_equal_serial(runs):
    mpi, serial = runs["mpi"], runs["serial"]
    _assert_close(_final(mpi), _final(serial))
    summary = json.loads((mpi / "summary.json").read_text())
    ser = json.loads((serial / "summary.json").read_text())
    assert summary["ranks"] == 2 and ser["ranks"] == 1
    assert summary["status"] == "completed" and summary["steps"] == 40
    assert summary["particles"] == ser["particles"]
    assert sum(summary["parallel"]["particles_per_rank"]) == ser["particles"]
    assert 0.0 < summary["parallel"]["halo_fraction"] < 0.5
    c, cs = summary["conservation"], ser["conservation"]
    assert abs(c["energy_final"] - cs["energy_final"]) <= 1e-10 * abs(cs["energy_final"])
    # snapshots: .pvtu + one piece per rank, listed in snapshots.pvd
    pvd = (mpi / "snapshots.pvd").read_text()
    assert ".pvtu" in pvd and ".vtu\"" not in pvd
    pvtus = sorted((mpi / "snapshots").glob("*.pvtu"))
    assert len(pvtus) == len(list((serial / "snapshots").glob("*.vtu")))
    for p in pvtus:
        for r in range(2):
            assert p.with_name(f"{p.stem}_r{r:04d}.vtu").is_file()
    # one stats.csv with the serial run's rows
    rows = (mpi / "stats.csv").read_text().strip().splitlines()
    assert len(rows) == len((serial / "stats.csv").read_text().strip().splitlines())


@pytest.mark.mpi
def test_recut_and_migration_equal_serial(runs, tmp_path):
    """Re-cut at every chance (threshold 0): particles migrate between the
    ranks during the run and the result still equals the serial run."""
    os.environ["IMPACTSPH_IMBALANCE"] = "0"
    try:
        proc = _impactsph(["run", runs["deck"], "--out", tmp_path / "r", "--max-steps", 40, "--quiet"],
                          ranks=2)
    finally:
        del os.environ["IMPACTSPH_IMBALANCE"]
    assert proc.returncode == 0, proc.stderr[-3000:]
    _assert_close(_final(tmp_path / "r"), _final(runs["serial"]))
    par = json.loads((tmp_path / "r" / "summary.json").read_text())["parallel"]
    # (re-cuts come with the Morton re-sorts, every 20 list builds; the adaptive skin
    # makes the lists of this blast last longer, so 40 steps hold one or two)
    assert par["repartitions"] >= 1 and par["migrated_particles"] > 0, par
    assert par["imbalance_threshold"] == 0.0


@pytest.mark.mpi
def test_checkpoint_two_ranks_resumes_on_one(runs, tmp_path):
    proc = _impactsph(["run", runs["deck"], "--resume", runs["mpi20"], "--out", tmp_path / "r",
                       "--max-steps", 40, "--quiet"])
    assert proc.returncode == 0, proc.stderr[-3000:]
    _assert_close(_final(tmp_path / "r"), _final(runs["serial"]))
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["ranks"] == 1
    # the history came along: the 2-rank snapshots (.pvtu + pieces) before the resume read back
    from impactsph import load_run

    run = load_run(tmp_path / "r")
    sizes = [run[k]["id"].shape[0] for k in range(len(run))]
    assert len(sizes) >= 3 and len(set(sizes)) == 1


@pytest.mark.mpi
def test_checkpoint_one_rank_resumes_on_two(runs, tmp_path):
    proc = _impactsph(["run", runs["deck"], "--resume", runs["serial20"], "--out", tmp_path / "r",
                       "--max-steps", 40, "--quiet"], ranks=2)
    assert proc.returncode == 0, proc.stderr[-3000:]
    _assert_close(_final(tmp_path / "r"), _final(runs["serial"]))
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["ranks"] == 2 and summary["steps"] == 40


@pytest.mark.mpi
def test_resume_on_same_ranks_is_bit_for_bit(runs, tmp_path):
    proc = _impactsph(["run", runs["deck"], "--resume", runs["mpi20"], "--out", tmp_path / "r",
                       "--max-steps", 40, "--quiet"], ranks=2)
    assert proc.returncode == 0, proc.stderr[-3000:]
    a, b = _final(tmp_path / "r"), _final(runs["mpi"])
    for k in FIELDS:
        assert np.array_equal(a[k], b[k]), k


def _serial_and_two_ranks(deck: Path, tmp: Path, steps: int = 40) -> tuple[dict, dict]:
    """Run ``deck`` for ``steps`` steps serially and on 2 ranks; assert the final states
    agree (_assert_close) and return them (2 ranks, serial), sorted by id."""
    for name, ranks in (("serial", 1), ("mpi", 2)):
        proc = _impactsph(["run", deck, "--out", tmp / name, "--max-steps", steps, "--quiet"],
                          ranks=ranks)
        assert proc.returncode == 0, proc.stderr[-3000:]
    a, b = _final(tmp / "mpi"), _final(tmp / "serial")
    _assert_close(a, b)
    return a, b


def _solid_deck(tmp: Path, corrected_kernel: bool = False, search: str = "uniform") -> Path:
    """An Al 2024 block (Johnson-Cook, artificial stress) hitting a rigid wall: the deck of
    scripts/mpi_agreement.py, which prints the README's figure."""
    deck = load_script("mpi_agreement").solid_deck(search=search, corrected_kernel=corrected_kernel)
    path = tmp / "block.toml"
    path.write_text(tomli_w.dumps(deck))
    return path


@pytest.mark.mpi
@pytest.mark.parametrize("corrected_kernel,search", [(False, "uniform"), (True, "uniform"),
                                                     (False, "amr_loose")])
def test_solid_on_wall_two_ranks_equal_serial(tmp_path, corrected_kernel, search):
    """Strength (S and the artificial stress R in the halo), a wall and a
    symmetry plane: 2 ranks == serial; also with the corrected kernel gradient
    (B^-1 exchanged in the halo, mirrored on ghosts) and with the loose tree."""
    a, b = _serial_and_two_ranks(_solid_deck(tmp_path, corrected_kernel, search), tmp_path)
    stress = np.asarray(b["deviatoric_stress"])
    assert float(np.max(np.abs(stress))) > 1e7  # the case does load the metal
    err = np.max(np.abs(np.asarray(a["deviatoric_stress"]) - stress)) / np.max(np.abs(stress))
    assert err <= 1e-8
    assert np.max(np.abs(a["plastic_strain"] - b["plastic_strain"])) <= 1e-8 * max(
        float(np.max(b["plastic_strain"])), 1e-12)


@pytest.mark.mpi
@pytest.mark.parametrize("switch", ["none", "cullen_dehnen"])
def test_axisymmetric_cylinder_on_wall_two_ranks_equal_serial(tmp_path, switch):
    """r-z: a Johnson-Cook Al cylinder (a box from the axis) on a rigid wall normal to
    z: the axis images, the r-weights (signed radii of halo and image particles) and
    the hoop terms, 2 ranks == serial; also with a viscosity switch (the halo's div v
    exchanged for Cullen & Dehnen's R, its factors for the viscous pass)."""
    deck = {"title": "rz cylinder on a wall", "dimension": 2, "geometry": "axisymmetric",
            "sph": {"viscosity": {"alpha": 1.0, "beta": 2.0, "switch": switch}},
            "time": {"end": 2.0e-6}, "output": {"every": 1.0e-6},
            "bodies": [{"name": "bar", "material": "Al2024-T351", "spacing": 2.5e-4,
                        "shape": {"type": "box", "min": [0.0, 0.0], "max": [0.004, 0.008]},
                        "velocity": [0.0, -300.0]}],
            "boundaries": [{"type": "wall", "axis": "y", "position": 0.0}]}
    path = tmp_path / "rz.toml"
    path.write_text(tomli_w.dumps(deck))
    a, b = _serial_and_two_ranks(path, tmp_path)
    stress = np.asarray(b["deviatoric_stress"])
    assert float(np.max(np.abs(stress[:, 2]))) > 1e7  # the hoop component is loaded
    err = np.max(np.abs(np.asarray(a["deviatoric_stress"]) - stress)) / np.max(np.abs(stress))
    assert err <= 1e-8


@pytest.mark.mpi
def test_density_floor_and_h_bound_two_ranks_equal_serial(tmp_path):
    """A block without tension (pressure_min = 0) torn in two: the continuity density floor
    and the h bound (per-particle reference density and h, migrated between ranks) are
    active, and 2 ranks == serial."""
    mat = {"density": 2703.0, "strength": "none",
           "eos": {"type": "mie_gruneisen", "c0": 5240.0, "s": 1.4, "gamma0": 1.97, "pressure_min": 0.0}}
    # the halves differ in spacing and density, so each particle's reference h and
    # density (migrated with it) matter
    halves = [{"name": name, "material": "al-no-tension", "spacing": dx, "velocity": [u, 0.0],
               "density": rho0, "shape": {"type": "box", "min": [x0, 0.0], "max": [x0 + 0.005, 0.006]}}
              for name, x0, u, dx, rho0 in (("left", -0.005, -400.0, 2.5e-4, 2703.0),
                                            ("right", 0.0, 400.0, 2.0e-4, 2750.0))]
    deck = {"title": "torn block", "dimension": 2, "time": {"end": 1.0e-6},
            "sph": {"neighbor_search": "amr", "density_min_factor": 0.9, "h_max_factor": 1.02},
            "output": {"every": 1.0e-6}, "materials": {"al-no-tension": mat}, "bodies": halves}
    path = tmp_path / "torn.toml"
    path.write_text(tomli_w.dumps(deck))
    a, b = _serial_and_two_ranks(path, tmp_path)
    rho, h = np.asarray(b["density"]), np.asarray(b["smoothing_length"])
    left = np.asarray(b["points"])[:, 0] < 0.0
    for side, rho0, dx in ((left, 2703.0, 2.5e-4), (~left, 2750.0, 2.0e-4)):
        assert np.isclose(rho[side], 0.9 * rho0, rtol=1e-12).sum() > 5  # the floor holds
        assert rho[side].min() >= 0.9 * rho0 * (1 - 1e-12)
        assert h[side].max() == pytest.approx(1.02 * 1.3 * dx, rel=1e-12)  # and the h bound


@pytest.mark.mpi
def test_tensile_failure_two_ranks_equal_serial(tmp_path):
    """A symmetric plate impact in 2D that spalls (spall_strength): the damage flags and the
    no-tension cut computed on each rank (pressure sent through the halo) == serial."""
    mat = {"density": 2703.0, "specific_heat": 885.0, "spall_strength": 0.5e9,
           "eos": {"type": "mie_gruneisen", "c0": 5240.0, "s": 1.4, "gamma0": 1.97},
           "strength": {"type": "von_mises", "shear_modulus": 26.0e9, "yield_stress": 0.3e9}}
    plates = [{"name": name, "material": "al", "spacing": 1.0e-4, "velocity": [u, 0.0],
               "shape": {"type": "box", "min": [x0, 0.0], "max": [x1, 0.001]}}
              for name, x0, x1, u in (("flyer", -0.001, 0.0, 500.0), ("target", 0.0, 0.002, 0.0))]
    deck = {"title": "spall", "dimension": 2, "time": {"end": 2.0e-6}, "sph": {"neighbor_search": "amr"},
            "output": {"every": 2.0e-6}, "materials": {"al": mat}, "bodies": plates,
            "boundaries": [{"type": "symmetry", "axis": "y", "position": 0.0},
                           {"type": "symmetry", "axis": "y", "position": 0.001, "side": "negative"}]}
    path = tmp_path / "spall.toml"
    path.write_text(tomli_w.dumps(deck))
    a, b = _serial_and_two_ranks(path, tmp_path, steps=400)
    assert np.asarray(b["damage"]).sum() > 0  # the target did spall
    assert np.array_equal(a["damage"], b["damage"])


@pytest.mark.mpi
@pytest.mark.parametrize("failure", [
    {"type": "johnson_cook", "D1": 0.04, "D2": 0.0, "D3": 0.0, "D4": 0.0, "D5": 0.0},
    {"type": "grady_kipp", "weibull_k": 1.0e27, "weibull_m": 6.0, "seed": 3},
], ids=["johnson_cook", "grady_kipp"])
def test_tensile_failure_models_two_ranks_equal_serial(tmp_path, failure):
    """The 2D plate impact of the spall test with a failure table: partial damage (the
    (1 - D) stress, damage through the halo for the artificial-stress pair rule) and, for
    Grady-Kipp, the flaws (assigned by particle id) give the serial damage on 2 ranks."""
    mat = {"density": 2703.0, "specific_heat": 885.0, "failure": failure,
           "eos": {"type": "mie_gruneisen", "c0": 5240.0, "s": 1.4, "gamma0": 1.97},
           "strength": {"type": "von_mises", "shear_modulus": 26.0e9, "yield_stress": 0.3e9}}
    plates = [{"name": name, "material": "al", "spacing": 1.0e-4, "velocity": [u, 0.0],
               "shape": {"type": "box", "min": [x0, 0.0], "max": [x1, 0.001]}}
              for name, x0, x1, u in (("flyer", -0.001, 0.0, 500.0), ("target", 0.0, 0.002, 0.0))]
    deck = {"title": "failure", "dimension": 2, "time": {"end": 2.0e-6}, "sph": {"neighbor_search": "amr"},
            "output": {"every": 2.0e-6}, "materials": {"al": mat}, "bodies": plates,
            "boundaries": [{"type": "symmetry", "axis": "y", "position": 0.0},
                           {"type": "symmetry", "axis": "y", "position": 0.001, "side": "negative"}]}
    path = tmp_path / "failure.toml"
    path.write_text(tomli_w.dumps(deck))
    a, b = _serial_and_two_ranks(path, tmp_path, steps=400)
    d = np.asarray(b["damage"])
    assert (d > 0.0).any()
    if failure["type"] == "johnson_cook":
        assert ((d > 0.0) & (d < 1.0)).any()  # partly damaged particles
    assert np.allclose(a["damage"], b["damage"], rtol=1e-8, atol=1e-12)


_API_SCRIPT = """
import sys, tomllib
import numpy as np
from impactsph import Simulation
from impactsph.parallel import gather_particles, world_comm

deck = tomllib.load(open(sys.argv[1], "rb"))
comm = world_comm()
sim = Simulation.from_deck(deck, out_dir=sys.argv[2], comm=comm)
summary = sim.run(max_steps=25, write_outputs=False)
fields = gather_particles(sim)
if comm.Get_rank() == 0:
    np.savez(sys.argv[3], ranks=summary["ranks"], local=sim.state.n, **fields)
"""


@pytest.mark.mpi
def test_python_api_on_two_ranks(tmp_path):
    """Simulation.from_deck(..., comm=world_comm()) under mpiexec, gathered
    with gather_particles, equals the serial Simulation."""
    from impactsph import Simulation
    from impactsph.parallel import gather_particles

    deck = _sedov_deck(tmp_path)
    script = tmp_path / "api.py"
    script.write_text(_API_SCRIPT)
    cmd = [_mpiexec(), "-n", "2", sys.executable, str(script), str(deck), str(tmp_path / "o"),
           str(tmp_path / "f.npz")]
    proc = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=180,
                          start_new_session=True)
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = dict(np.load(tmp_path / "f.npz"))
    assert int(got["ranks"]) == 2 and 0 < int(got["local"]) < got["id"].shape[0]
    sim = Simulation.from_deck(tomllib.loads(deck.read_text()))
    sim.run(max_steps=25, write_outputs=False)
    ref = gather_particles(sim)
    _assert_close(got, ref)


@pytest.mark.mpi
def test_deck_error_on_two_ranks(tmp_path):
    deck = tmp_path / "bad.toml"
    text = _sedov_deck(tmp_path).read_text().replace("spacing = 0.025", "spacing = -0.025")
    deck.write_text(text)
    proc = _impactsph(["run", deck, "--out", tmp_path / "out"], ranks=2)
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "spacing" in lines[0], proc.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.mpi
def test_failure_on_one_rank_stops_all(tmp_path):
    """A small body far too fast leaves every bound: only the rank that owns
    it sees it, every rank stops with exit 3 after writing the outputs."""
    deck = tomllib.loads(_sedov_deck(tmp_path).read_text())
    deck["bodies"].append({"name": "bullet", "material": "ideal_gas_1.4",
                           "shape": {"type": "box", "min": [0.9, 0.9], "max": [1.0, 1.0]},
                           "spacing": 0.025, "velocity": [0.0, 1.0e9]})
    deck["bodies"][0]["shape"]["max"] = [0.85, 0.85]
    path = tmp_path / "bullet.toml"
    path.write_text(tomli_w.dumps(deck))
    proc = _impactsph(["run", path, "--out", tmp_path / "out", "--quiet"], ranks=2)
    assert proc.returncode == 3, proc.stderr[-3000:]
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "failed" and "bound" in summary["reason"]
    assert list((tmp_path / "out" / "checkpoints").glob("checkpoint_*.h5"))
    assert proc.stderr.count("numerical failure") == 1


@pytest.mark.mpi
def test_interrupt_stops_all_ranks(tmp_path):
    deck = tomllib.loads(_sedov_deck(tmp_path).read_text())
    deck["time"]["end"] = 100.0
    path = tmp_path / "long.toml"
    path.write_text(tomli_w.dumps(deck))
    out = tmp_path / "out"
    cmd = [_mpiexec(), "-n", "2", shutil.which("impactsph") or "impactsph", "run", str(path), "--out",
           str(out), "--quiet"]
    proc = subprocess.Popen(cmd, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        t0 = time.time()
        while not list((out / "snapshots").glob("*.pvtu")) and time.time() - t0 < 120:
            time.sleep(0.2)
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    assert proc.returncode == 130, err[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["ranks"] == 2
    assert list((out / "checkpoints").glob("checkpoint_*.h5"))
