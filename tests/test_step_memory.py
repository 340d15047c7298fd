"""What a step keeps in memory (issue 13's memory aim; benchmarks/memory.py measures it).

- The run loop holds only the current state (and, during a step, the one before it): the
  first state of a run used to stay alive in the driver's frame for the whole run,
  ~0.3 KiB a particle of a 3D solid (every field a step replaces).
- The fields an evaluation extends by the ghost rows are made with room behind them
  (``Solver._empty``); ``_extend`` fills those rows in place, bit for bit what the copy
  gave.
- ``benchmarks/memory.py`` on a 3D solid block: peak per particle below the figure the
  code had before these changes (1,615 B at 195,112 particles; 1,304 B after).
"""

from __future__ import annotations

import gc
import json
import os
import subprocess
import sys
import weakref
from pathlib import Path

import numpy as np
import pytest

from impactsph import Simulation
from impactsph.boundaries import buffer_with_room

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from step_throughput import solid_deck  # noqa: E402


def _quarter_solid(n: int = 3000) -> dict:
    """The benchmark's 3D solid block with two symmetry planes and a wall: ghosts on
    three faces (the shear components of S and R flip across them)."""
    deck = solid_deck(n, 3)
    deck["boundaries"] = [{"type": "wall", "axis": "x", "position": 0.0},
                          {"type": "symmetry", "axis": "y", "position": 0.0},
                          {"type": "symmetry", "axis": "z", "position": 0.0}]
    deck["sph"] = {"artificial_stress": {"epsilon": 0.3, "n": 4}}
    return deck


def test_the_run_loop_keeps_no_earlier_state():
    sim = Simulation.from_deck(_quarter_solid(1000))
    step = sim.solver.step
    refs, alive = [], []

    def watched(state, dt):
        refs.append(weakref.ref(state.arrays["dv"]))  # replaced by this step
        gc.collect()
        alive.append([r() is not None for r in refs])
        return step(state, dt)

    sim.solver.step = watched
    sim.run(max_steps=4, write_outputs=False)
    # at the start of step k only the current state's dv (the last one) is alive:
    # the earlier ones, the first state's included, are gone
    assert alive == [[True], [False, True], [False, False, True], [False, False, False, True]]


def test_buffer_with_room_takes_only_leading_views():
    base = np.zeros((12, 6))
    assert buffer_with_room(base[:10], 2) is base
    assert buffer_with_room(base[:10], 3) is None  # the room is not that size
    assert buffer_with_room(base[1:11], 1) is None  # not the leading rows
    assert buffer_with_room(base[:10, :3], 2) is None  # not whole rows
    assert buffer_with_room(np.zeros((10, 6)), 2) is None  # no buffer behind it
    assert buffer_with_room(base[:10], 0) is None
    flat = np.zeros(7)
    assert buffer_with_room(flat[:5], 2) is flat
    assert buffer_with_room(flat[:5].astype(np.float32), 2) is None


def test_extend_in_place_equals_the_copy():
    sim = Simulation.from_deck(_quarter_solid())
    sim.run(max_steps=2, write_outputs=False)
    solver, state = sim.solver, sim.state
    g = solver.ghosts.n_ghost
    assert g > 0
    n = state.n
    rng = np.random.default_rng(3)
    fields = {"x": state.x, "v": rng.normal(size=(n, 3)), "S": rng.normal(size=(n, 6)),
              "R": rng.normal(size=(n, 6)), "rho": rng.normal(size=n)}
    roomy = {}
    for k, a in fields.items():
        r = solver._empty(n, a.shape[1:])
        r[...] = a
        roomy[k] = r
    copied = solver._extend({k: np.array(a) for k, a in fields.items()})
    in_place = solver._extend(roomy)
    for k in fields:
        assert in_place[k].shape == (n + g,) + fields[k].shape[1:]
        assert in_place[k] is roomy[k].base  # no copy made
        np.testing.assert_array_equal(in_place[k], copied[k])
        np.testing.assert_array_equal(roomy[k], fields[k])  # the real rows untouched


def test_a_step_extends_its_predicted_fields_in_place():
    """The predictor's x, v, rho, S, the EOS's p, c and the artificial stress R come
    with room: an evaluation that does not rebuild the list copies none of them."""
    sim = Simulation.from_deck(_quarter_solid())
    sim.run(max_steps=2, write_outputs=False)
    solver = sim.solver
    extend, evaluate = solver._extend, solver.evaluate
    calls = []

    def watched_extend(arrays):
        if not calls or "rebuilt" in calls[-1]:  # outside an evaluation (a re-sort's build)
            return extend(arrays)
        rows = solver._extension_rows()
        calls[-1]["copied"] |= {k for k, a in arrays.items() if buffer_with_room(a, rows) is None}
        calls[-1]["extended"] |= set(arrays)
        return extend(arrays)

    def watched_evaluate(state, fields):
        calls.append({"builds": solver.builds, "copied": set(), "extended": set()})
        out = evaluate(state, fields)
        calls[-1]["rebuilt"] = solver.builds != calls[-1]["builds"]
        return out

    solver._extend, solver.evaluate = watched_extend, watched_evaluate
    sim.run(max_steps=sim.state.step + 6, write_outputs=False)
    assert solver.ghosts.n_ghost > 0
    # calls[0] is the run's initial evaluation of the state as it is (no predictor)
    plain = [c for c in calls[1:] if not c["rebuilt"]]
    assert plain
    for c in plain:
        assert {"x", "v", "rho", "p", "c", "S", "R"} <= c["extended"]
        # the state's own constant (N,) arrays are still copied with their ghost rows
        assert c["copied"] <= {"mass", "h", "spacing"}


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/status")
def test_step_peak_memory_of_a_3d_solid_block():
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "memory.py"), "--n", "200000",
                          "--dim", "3", "--steps", "4"], env=env, capture_output=True, text=True,
                         check=True, timeout=600)
    got = json.loads(out.stdout.strip().splitlines()[-1])
    # measured 1,304 B a particle (1,615 before the in-place ghost rows and the loop's fix)
    assert got["peak_net_bytes_per_particle"] < 1450


def test_the_lean_step_equals_the_copying_one(monkeypatch):
    """Everything above leaves a run bit for bit as it was: the same run with the ghost
    rows copied, a fresh XSPH array per evaluation and the predictor's plasticity on copies
    of the plastic state (the code before) ends in the same state."""
    import impactsph.engine as engine
    from impactsph.strength import apply_plasticity

    def run():
        deck = _quarter_solid(2000)
        deck["bodies"][0]["velocity"] = [-600.0, 40.0, 25.0]  # plastic at the wall
        sim = Simulation.from_deck(deck)
        sim.run(max_steps=25, write_outputs=False)
        return sim.state.arrays

    lean = run()

    def copying_return(material, S, ep, epr, e, st, sp, cv):
        apply_plasticity(material, S, ep.copy(), epr.copy(), np.zeros_like(e), e, st, sp, cv, 1e-9)

    monkeypatch.setattr(engine, "buffer_with_room", lambda a, rows: None)
    monkeypatch.setattr(engine, "return_to_yield", copying_return)
    monkeypatch.setattr(engine.Solver, "_zero_xsph", lambda self, n, dim: np.empty((n, dim)))
    copying = run()
    assert set(lean) == set(copying)
    for k in lean:
        np.testing.assert_array_equal(lean[k], copying[k], err_msg=k)
    assert np.any(lean["plastic_strain"] > 0.0)


def test_a_list_build_gives_its_scratch_back_as_it_places_the_rows(monkeypatch):
    """The AMR build's scan scratch in a mapping of its own, its pages given back behind
    the placement's read cursor: the same list as the plain placement, bit for bit, and
    the scratch released front to back to its end (a first build and an update)."""
    import impactsph.neighbors.amr.search as amr_search
    from impactsph.neighbors.amr import AMRGridSearch

    rng = np.random.default_rng(7)
    x = rng.random((40000, 3))
    support = np.full(40000, 0.06) * rng.uniform(0.8, 1.2, 40000)
    x2 = x + rng.normal(scale=0.002, size=x.shape)

    def lists(min_bytes):
        monkeypatch.setattr(amr_search, "_MIN_RELEASABLE", min_bytes)
        s = AMRGridSearch(3)
        return s.build(x, support), s.update(x2, support)

    calls, scratches = [], []
    make = amr_search._releasable_int32

    def recording(size):
        arr, release = make(size)
        if release is None:
            return arr, None
        token = len(scratches)
        scratches.append(size)

        def rec(entries):
            calls.append((token, entries))
            release(entries)
        return arr, rec

    plain = lists(1 << 62)
    monkeypatch.setattr(amr_search, "_releasable_int32", recording)
    released = lists(1 << 20)
    for a, b in zip(plain, released):
        np.testing.assert_array_equal(a.offsets, b.offsets)
        np.testing.assert_array_equal(a.indices, b.indices)
    assert calls  # the mapped scratch was used (two builds of ~0.1 GB of candidate bound)
    assert len(scratches) == 2  # the build's and the update's
    for token, size in enumerate(scratches):
        got = [e for t, e in calls if t == token]
        assert got == sorted(got) and got[-1] == size and len(got) > 2
