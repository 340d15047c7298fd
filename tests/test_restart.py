"""Checkpoints and --resume through the real ``impactsph`` command
(INTERFACE.md sections 2 and 4): a stopped-and-resumed run ends bit for bit
where a straight run ends; a run killed with SIGKILL resumes from its newest
complete checkpoint; temporary or broken checkpoint files are never picked."""

from __future__ import annotations

import json
import signal

import numpy as np
import pytest
from runhelp import (
    assert_same_state,
    final_checkpoint_names,
    kill,
    run_cli,
    sedov_deck,
    sod_deck,
    start_cli,
    stats_rows,
    wait_for,
    write_deck,
)

from impactsph.io import latest_checkpoint, load_run, read_checkpoint, read_stats, read_summary
from impactsph.neighbors import amr  # noqa: F401  (the AMR resume case is always run: no silent drop)

DECKS = {
    # 2D with two symmetry planes (mirror ghosts), output times and mid-run checkpoints
    "sedov": lambda search: sedov_deck(cells=24, end=0.05, times=(0.005, 0.015), checkpoint_every=0.004,
                                       search=search),
    # r-z (the axis an automatic mirror; ring masses, hoop terms), continuity density
    "sedov_rz": lambda search: {**sedov_deck(cells=24, end=0.05, times=(0.005, 0.015), checkpoint_every=0.0015,
                                             search=search),
                                "geometry": "axisymmetric",
                                "boundaries": [{"type": "symmetry", "axis": "y", "position": 0.0}]},
    # 1D between two walls, equal-mass particles
    "sod": lambda search: sod_deck(end=0.2, times=(0.01, 0.02), checkpoint_every=0.006, search=search),
}
CASES = [("sedov", "uniform"), ("sod", "uniform"), ("sedov", "amr"), ("sedov", "amr_loose"),
         ("sedov", "auto"), ("sedov_rz", "auto")]


def ok(proc):
    assert proc.returncode == 0, f"rc={proc.returncode}\n{proc.stderr}"
    return proc


@pytest.mark.parametrize("case,search", CASES)
def test_resume_is_bit_identical(tmp_path, case, search):
    deck = write_deck(tmp_path, case, DECKS[case](search))
    straight, first = tmp_path / "straight", tmp_path / "resumed"
    # the straight run uses every thread, the stopped/resumed one a single
    # thread: the gather-style kernels make the bits independent of that too
    threads = {"NUMBA_NUM_THREADS": None} if case == "sedov" and search == "uniform" else {}
    ok(run_cli("run", deck, "--out", straight, "--max-steps", 80, "--quiet", extra_env=threads))
    ok(run_cli("run", deck, "--out", first, "--max-steps", 40, "--quiet"))
    assert read_summary(first / "summary.json")["steps"] == 40
    proc = ok(run_cli("run", deck, "--resume", first, "--max-steps", 80, "--quiet"))
    assert proc.stderr == ""
    # checkpoint_every wrote checkpoints on the way, not only at the stops
    names = final_checkpoint_names(straight)
    assert len(names) >= 3, names
    assert "checkpoint_0000080.h5" in names
    assert assert_same_state(straight, first) == 80
    # and the final snapshots agree in every field too
    a, b = load_run(straight), load_run(first)
    assert a.times[-1] == b.times[-1]
    sa, sb = a[-1], b[-1]
    assert sorted(sa) == sorted(sb)
    for k in sa:
        assert np.array_equal(sa[k], sb[k]), k
    sum_a, sum_b = read_summary(straight / "summary.json"), read_summary(first / "summary.json")
    assert sum_a["status"] == sum_b["status"] == "completed"
    assert sum_a["steps"] == sum_b["steps"] == 80
    assert sum_a["time"] == sum_b["time"]
    assert sum_a["conservation"]["energy_final"] == sum_b["conservation"]["energy_final"]
    # stats.csv of the resumed run: one row per step 0..80, the physics columns identical
    st_a, st_b = read_stats(straight / "stats.csv"), read_stats(first / "stats.csv")
    assert list(st_b["step"]) == list(range(81))
    for col in ("time", "dt", "total_energy", "momentum_x"):
        assert np.array_equal(st_a[col], st_b[col]), col
    # the output times inside the window appear once in both collections
    for t in DECKS[case](search)["output"]["times"]:
        if t <= sum_a["time"]:
            assert a.times.count(t) == 1 and b.times.count(t) == 1


def test_resume_while_the_default_search_is_on_the_loose_tree(tmp_path):
    """A continuity-density blast without the density floor: the default search leaves the AMR grid near build
    60 and probes it again on the way; stopped on the loose tree and resumed, the run
    ends bit for bit where the straight run ends (the choice travels in the checkpoint)."""
    d = sedov_deck(cells=32, end=0.05, times=(0.005,), search="auto")
    d["sph"]["density"] = "continuity"
    d["sph"]["number_density_floor"] = 0.0  # the unfloored core: its h runs away
    deck = write_deck(tmp_path, "blast", d)
    straight, first = tmp_path / "straight", tmp_path / "resumed"
    ok(run_cli("run", deck, "--out", straight, "--max-steps", 160, "--quiet"))
    ok(run_cli("run", deck, "--out", first, "--max-steps", 110, "--quiet"))
    state = read_checkpoint(latest_checkpoint(first))[1]["neighbor_search_state"]
    assert state["last"] == "amr_loose" and state["builds"]["amr_loose"] > 0, state
    ok(run_cli("run", deck, "--resume", first, "--max-steps", 160, "--quiet"))
    assert assert_same_state(straight, first) == 160
    ns_a = read_summary(straight / "summary.json")["neighbor_search"]
    ns_b = read_summary(first / "summary.json")["neighbor_search"]
    assert ns_a["builds_by_method"] == ns_b["builds_by_method"]
    assert ns_a["method_switches"] == ns_b["method_switches"] >= 1


def test_resume_from_a_mid_run_checkpoint_into_another_directory(tmp_path):
    """Resume from a checkpoint_every checkpoint (not a stop) and send the
    outputs elsewhere: the history comes along, the source stays untouched."""
    deck = write_deck(tmp_path, "sedov", DECKS["sedov"]("uniform"))
    straight, source, other = tmp_path / "straight", tmp_path / "source", tmp_path / "other"
    ok(run_cli("run", deck, "--out", straight, "--max-steps", 60, "--quiet"))
    ok(run_cli("run", deck, "--out", source, "--max-steps", 60, "--quiet"))
    ckdir = source / "checkpoints"
    steps = sorted(int(p.stem.split("_")[1]) for p in ckdir.glob("checkpoint_*.h5"))
    mid = [k for k in steps if 0 < k < 60]
    assert mid, steps
    for k in steps:
        if k > mid[0]:
            (ckdir / f"checkpoint_{k:07d}.h5").unlink()
    assert latest_checkpoint(source).name == f"checkpoint_{mid[0]:07d}.h5"
    before = sorted(p.name for p in source.rglob("*"))
    ok(run_cli("run", deck, "--resume", source, "--out", other, "--max-steps", 60, "--quiet"))
    assert sorted(p.name for p in source.rglob("*")) == before
    assert assert_same_state(straight, other) == 60
    st = read_stats(other / "stats.csv")
    assert list(st["step"]) == list(range(61))
    assert load_run(other).times == load_run(straight).times


def test_sigkill_then_resume_from_newest_checkpoint(tmp_path):
    deck_dict = sedov_deck(cells=16, end=0.03, times=(0.015,), checkpoint_every=0.002)
    deck = write_deck(tmp_path, "sedov", deck_dict)
    straight, killed = tmp_path / "straight", tmp_path / "killed"
    proc = start_cli("run", deck, "--out", killed, "--quiet")
    try:
        appeared = wait_for(lambda: len(final_checkpoint_names(killed)) >= 1, proc)
        kill(proc, signal.SIGKILL)
        proc.wait(timeout=60)
    finally:
        kill(proc)
    assert appeared, proc.stderr.read() if proc.stderr else ""
    assert proc.returncode == -signal.SIGKILL, "the run ended before it could be killed"
    assert not (killed / "summary.json").exists()
    newest = latest_checkpoint(killed)
    assert newest is not None
    k_newest = int(newest.stem.split("_")[1])
    # What a crash inside a checkpoint write would leave: a temporary file of a
    # later step (never under a final name) -- and, for robustness, a broken
    # file under a final name. Neither may be picked.
    ckdir = killed / "checkpoints"
    (ckdir / f".checkpoint_{k_newest + 5:07d}.h5.tmp-99999-deadbeef").write_bytes(b"\x89HDF partial")
    (ckdir / f"checkpoint_{k_newest + 9:07d}.h5").write_bytes(b"not an hdf5 file")
    assert latest_checkpoint(killed) == newest
    proc2 = ok(run_cli("run", deck, "--resume", killed, "--quiet"))
    assert proc2.stderr == ""
    summary = read_summary(killed / "summary.json")
    assert summary["status"] == "completed"
    assert summary["time"] == deck_dict["time"]["end"]
    assert summary["steps_this_run"] == summary["steps"] - k_newest
    assert not any(p.name.startswith(".") for p in ckdir.iterdir())  # temp file cleaned up
    # it ends where a run that was never killed ends
    ok(run_cli("run", deck, "--out", straight, "--quiet"))
    # the broken file has a higher step number than the final checkpoint: compare by step
    from impactsph.io import checkpoint_path

    step = summary["steps"]
    a, _ = read_checkpoint(checkpoint_path(straight, step))
    b, _ = read_checkpoint(checkpoint_path(killed, step))
    for name in a:
        assert np.array_equal(a[name], b[name]), name
    st = read_stats(killed / "stats.csv")
    assert list(st["step"]) == list(range(step + 1))
    assert load_run(killed).times == load_run(straight).times


def test_sigterm_writes_checkpoint_and_resume_continues_bit_for_bit(tmp_path):
    deck = write_deck(tmp_path, "sedov", sedov_deck(cells=24, end=1.0, times=(0.5,)))
    straight, stopped = tmp_path / "straight", tmp_path / "stopped"
    proc = start_cli("run", deck, "--out", stopped, "--quiet")
    try:
        assert wait_for(lambda: stats_rows(stopped) >= 4, proc)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        kill(proc)
    assert proc.returncode == 130, err
    summary = read_summary(stopped / "summary.json")
    assert summary["status"] == "interrupted"
    assert "SIGTERM" in summary["reason"]
    k = summary["steps"]
    assert k >= 3 and summary["time"] < 1.0
    assert latest_checkpoint(stopped).name == f"checkpoint_{k:07d}.h5"
    assert (stopped / "snapshots" / f"step_{k:07d}.vtu").exists()
    ok(run_cli("run", deck, "--resume", stopped, "--max-steps", k + 25, "--quiet"))
    ok(run_cli("run", deck, "--out", straight, "--max-steps", k + 25, "--quiet"))
    assert assert_same_state(straight, stopped) == k + 25


def test_max_steps_counts_from_the_start_of_the_run(tmp_path):
    deck = write_deck(tmp_path, "sod", DECKS["sod"]("uniform"))
    run = tmp_path / "run"
    ok(run_cli("run", deck, "--out", run, "--max-steps", 30, "--quiet"))
    # resuming with a smaller --max-steps stops at once, at the checkpoint's step
    ok(run_cli("run", deck, "--resume", run, "--max-steps", 20, "--quiet"))
    s = read_summary(run / "summary.json")
    assert (s["steps"], s["steps_this_run"]) == (30, 0)
    ok(run_cli("run", deck, "--resume", run, "--max-steps", 45, "--quiet"))
    s = read_summary(run / "summary.json")
    assert (s["steps"], s["steps_this_run"]) == (45, 15)
    # resuming with a changed deck works but says what changed (one line)
    changed = DECKS["sod"]("uniform")
    changed["time"]["cfl"] = 0.25
    changed["output"]["times"] = [0.03]  # output changes are expected: not reported
    proc = ok(run_cli("run", write_deck(tmp_path, "sod", changed), "--resume", run, "--max-steps", 47, "--quiet"))
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and "warning" in lines[0] and "time.cfl" in lines[0], proc.stderr
    assert "output" not in lines[0]


def test_fresh_run_replaces_a_stale_run(tmp_path):
    """A new run in a directory that holds an older, longer run must not leave
    the older checkpoints or snapshots behind (--resume would pick them)."""
    deck = write_deck(tmp_path, "sod", DECKS["sod"]("uniform"))
    run = tmp_path / "run"
    ok(run_cli("run", deck, "--out", run, "--max-steps", 50, "--quiet"))
    assert "checkpoint_0000050.h5" in final_checkpoint_names(run)
    (run / "notes.txt").write_text("mine")
    ok(run_cli("run", deck, "--out", run, "--max-steps", 10, "--quiet"))
    assert latest_checkpoint(run).name == "checkpoint_0000010.h5"
    steps = [int(p.stem.split("_")[1]) for p in (run / "snapshots").glob("step_*.vtu")]
    assert max(steps) == 10
    assert (run / "notes.txt").read_text() == "mine"  # files that are not ours stay
    assert json.loads((run / "summary.json").read_text())["steps"] == 10
    assert list(read_stats(run / "stats.csv")["step"]) == list(range(11))


def test_resume_with_another_deck_is_an_input_error(tmp_path):
    run = tmp_path / "run"
    deck = write_deck(tmp_path, "sod", DECKS["sod"]("uniform"))
    ok(run_cli("run", deck, "--out", run, "--max-steps", 3, "--quiet"))
    other = write_deck(tmp_path, "sedov", DECKS["sedov"]("uniform"))
    before = sorted(str(p) for p in run.rglob("*"))
    proc = run_cli("run", other, "--resume", run, "--quiet")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "--resume" in lines[0] and "particles" in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr
    assert sorted(str(p) for p in run.rglob("*")) == before


# ------------------------------------------------ failures inside a step (in process)
def _sim(tmp_path, **kw):
    from impactsph import Simulation

    return Simulation.from_deck(sedov_deck(cells=12, end=0.05, **kw), out_dir=tmp_path / "run")


def _poison(sim, at_step: int, how):
    """Make solver.step misbehave when it produces step ``at_step``."""
    real = sim.solver.step

    def step(state, dt):
        new = real(state, dt)
        if new.step == at_step:
            return how(new)
        return new

    sim.solver.step = step


def test_nan_in_a_step_stops_with_the_last_good_state(tmp_path):
    sim = _sim(tmp_path)

    def nan(new):
        new.arrays["e"] = new.e.copy()
        new.arrays["e"][7] = np.nan
        return new

    _poison(sim, 6, nan)
    summary = sim.run()
    assert summary["status"] == "failed" and summary["steps"] == 5
    assert "NaN" in summary["reason"] and "step 6" in summary["reason"]
    run = tmp_path / "run"
    assert read_summary(run / "summary.json")["status"] == "failed"
    arrays, attrs = read_checkpoint(latest_checkpoint(run))
    assert attrs["step"] == 5 and np.isfinite(arrays["e"]).all()
    assert load_run(run).times[-1] == summary["time"]


def test_floating_point_error_in_a_step_is_a_numerical_failure(tmp_path):
    sim = _sim(tmp_path)

    def boom(new):
        raise FloatingPointError("overflow encountered in the EOS")

    _poison(sim, 3, boom)
    summary = sim.run()
    assert summary["status"] == "failed" and summary["steps"] == 2
    assert "FloatingPointError" in summary["reason"]


def test_a_bug_in_a_step_still_leaves_the_last_good_state(tmp_path):
    sim = _sim(tmp_path)

    def bug(new):
        raise KeyError("no such array")

    _poison(sim, 4, bug)
    with pytest.raises(KeyError):
        sim.run()
    run = tmp_path / "run"
    s = read_summary(run / "summary.json")
    assert s["status"] == "failed" and s["steps"] == 3 and "internal error: KeyError" in s["reason"]
    assert read_checkpoint(latest_checkpoint(run))[1]["step"] == 3


def test_python_api_runs_without_outputs(tmp_path):
    from impactsph import Simulation

    sim = Simulation.from_deck(sedov_deck(cells=12, end=0.05), out_dir=tmp_path / "none")
    s = sim.run(max_steps=5, write_outputs=False)
    assert s["status"] == "completed" and s["steps"] == 5
    assert not (tmp_path / "none").exists()
    assert sim.particles["density"].shape == (144,)


def test_resume_warns_of_changed_keys_but_not_of_keys_newer_than_the_run(tmp_path):
    """A resolved deck written before a key existed (the key missing, the new deck at its
    default) is the same run; a key that really changed is named in one warning line."""
    import tomllib

    import tomli_w

    from impactsph.driver import _schema_default

    assert _schema_default("sph.pair_loop") == "gather" and _schema_default("sph.viscosity.alpha") == 1.0
    assert _schema_default("bodies[0].spacing") != 0.0 and _schema_default("sph.no_such_key") is not None
    deck = write_deck(tmp_path, "sod", DECKS["sod"]("uniform"))
    run = tmp_path / "run"
    ok(run_cli("run", deck, "--out", run, "--max-steps", 5, "--quiet"))
    resolved = run / "deck.resolved.toml"
    data = tomllib.loads(resolved.read_text())
    del data["sph"]["pair_loop"]  # as written before sph.pair_loop existed
    resolved.write_text(tomli_w.dumps(data))
    proc = ok(run_cli("run", deck, "--resume", run, "--max-steps", 8, "--quiet"))
    assert proc.stderr == ""
    data["sph"]["xsph"] = 0.25  # a value that differs from this deck's
    resolved.write_text(tomli_w.dumps(data))
    proc = ok(run_cli("run", deck, "--resume", run, "--max-steps", 10, "--quiet"))
    assert "sph.xsph" in proc.stderr and "pair_loop" not in proc.stderr
