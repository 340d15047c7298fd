"""The adaptive Verlet skin (engine.Solver.adapt_skin): the rule on step counts, a blast
whose lists the 0.1 skin cannot keep (it grows, the answer stays), a solid that keeps
its lists (it stays at the deck's skin), and a fixed skin on request."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from impactsph import Simulation
from impactsph.engine import DEFAULT_SKIN_MAX, SKIN_FACTOR, SKIN_GROW_AT, SKIN_SHRINK_AT

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from blast_2d import blast_deck  # noqa: E402
from step_throughput import solid_deck  # noqa: E402


def test_rule_grows_on_short_lists_shrinks_on_long_ones_within_its_bounds():
    sim = Simulation.from_deck(solid_deck(200, 2))
    sol = sim.solver
    assert sol.skin == 0.1 and sol.opt.skin_max == DEFAULT_SKIN_MAX
    sol.last_build_step = 10
    sol.adapt_skin(10 + SKIN_GROW_AT)
    assert sol.skin == pytest.approx(0.1 * SKIN_FACTOR)
    for k in range(10):
        sol.last_build_step = 100 + k
        sol.adapt_skin(100 + k + 1)
    assert sol.skin == DEFAULT_SKIN_MAX  # capped
    sol.last_build_step = 0
    sol.adapt_skin(SKIN_GROW_AT + 1)  # in between: unchanged
    assert sol.skin == DEFAULT_SKIN_MAX
    for _ in range(10):
        sol.last_build_step = 0
        sol.adapt_skin(SKIN_SHRINK_AT)
    assert sol.skin == 0.1  # floored at the deck's skin
    state = sol.skin_state()
    sol.set_skin_state(None)
    assert sol.skin == 0.1 and sol.last_build_step is None
    sol.set_skin_state({"skin": 0.2, "last_build_step": 7})
    assert sol.skin_state() == {"skin": 0.2, "last_build_step": 7} and state["skin"] == 0.1


def _blast(sph, steps=120):
    sim = Simulation.from_deck(blast_deck(40, sph=sph, end=1.0))
    sim.run(max_steps=steps, write_outputs=False)
    assert sim.status != "failed"
    o = np.argsort(sim.state.id)
    return sim, {k: np.asarray(getattr(sim.state, k))[o] for k in ("x", "v", "rho", "e")}


def test_a_blast_grows_its_skin_rebuilds_less_and_keeps_its_answer():
    adaptive, a = _blast({})
    fixed, b = _blast({"neighbor_skin_max": 0.1})
    assert fixed.solver.skin == 0.1
    assert adaptive.solver.skin > 0.2
    assert adaptive.solver.builds < 0.7 * fixed.solver.builds, (adaptive.solver.builds, fixed.solver.builds)
    # pairs beyond the support are skipped: the same interactions, so the same answer
    # up to the summation order of the re-sorts (round-off)
    for k in a:
        scale = np.abs(b[k]).max()
        assert np.abs(a[k] - b[k]).max() <= 1e-8 * scale, k


def test_a_solid_that_keeps_its_lists_keeps_the_decks_skin():
    sim = Simulation.from_deck(solid_deck(400, 2))
    sim.run(max_steps=60, write_outputs=False)
    assert sim.solver.skin == 0.1
