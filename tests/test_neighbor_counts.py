"""Neighbors per particle in stats.csv and summary.json: mean, p99, max of the list rows,
equal on 1 and 2 MPI ranks."""

import json
import shutil
import subprocess

import numpy as np
import pytest
from runhelp import env, impactsph_command, sedov_deck, write_deck

from impactsph import Simulation
from impactsph.io import read_stats
from impactsph.neighbors import row_length_summary


def test_summary_of_a_known_histogram():
    hist = np.zeros(91, np.int64)
    hist[20], hist[30], hist[90] = 98, 1, 1
    out = row_length_summary(hist)
    assert out["neighbors_mean"] == pytest.approx(20.8)
    assert out["neighbors_p99"] == 30 and out["neighbors_max"] == 90
    hist = np.zeros(51, np.int64)
    hist[10], hist[50] = 990, 10
    assert row_length_summary(hist)["neighbors_p99"] == 10  # exactly 99 % at 10
    hist[10] = 989
    assert row_length_summary(hist)["neighbors_p99"] == 50
    assert row_length_summary(np.zeros(1, np.int64))["neighbors_max"] == 0


def test_stats_and_summary_report_the_final_lists(tmp_path):
    sim = Simulation.from_deck(sedov_deck(cells=20, end=0.02, times=()), out_dir=tmp_path / "r")
    summary = sim.run()
    rows = np.diff(sim.solver.nlist.offsets)
    st = read_stats(tmp_path / "r" / "stats.csv")
    p99 = int(np.percentile(rows, 99, method="inverted_cdf"))
    assert st["neighbors_p99"][-1] == p99 and st["neighbors_max"][-1] == rows.max()
    assert st["neighbors_per_particle"][-1] == pytest.approx(rows.mean(), rel=1e-12)
    ns = json.loads((tmp_path / "r" / "summary.json").read_text())["neighbor_search"]
    assert ns["neighbors_p99"] == p99 and ns["neighbors_max"] == int(rows.max())
    assert summary["neighbor_search"]["neighbors_max"] == int(rows.max())
    assert np.all(st["neighbors_max"] >= st["neighbors_p99"])
    assert np.all(st["neighbors_p99"] >= np.floor(st["neighbors_per_particle"] * 0.5))


@pytest.mark.mpi
def test_two_ranks_report_the_serial_counts(tmp_path):
    path = write_deck(tmp_path, "sedov", sedov_deck(cells=24, end=0.02, times=()))
    mpiexec = shutil.which("mpiexec")
    assert mpiexec, "mpiexec not found (it comes with the mpich wheel, a dependency)"
    runs = {}
    for ranks in (1, 2):
        out = tmp_path / f"r{ranks}"
        cmd = impactsph_command() + ["run", str(path), "--out", str(out), "--quiet"]
        if ranks > 1:
            cmd = [mpiexec, "-n", "2"] + cmd
        proc = subprocess.run(cmd, env=env(), capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr[-3000:]
        runs[ranks] = read_stats(out / "stats.csv")
    for col in ("neighbors_p99", "neighbors_max"):
        assert np.array_equal(runs[1][col], runs[2][col]), col
    assert np.allclose(runs[1]["neighbors_per_particle"], runs[2]["neighbors_per_particle"], rtol=1e-12)
