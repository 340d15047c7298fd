"""The default search (neighbors.auto): oracle, the switch, and answers independent of it."""

from __future__ import annotations

import numpy as np
import pytest

from impactsph.neighbors import make_search
from impactsph.neighbors.auto import PROBE_FIRST, PROBE_MAX, AutoSearch
from impactsph.neighbors.brute import BruteForceSearch


def _lattice(n_side: int, dim: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    g = np.stack(np.meshgrid(*[np.arange(n_side)] * dim, indexing="ij"), -1).reshape(-1, dim) / n_side
    x = g + 0.1 / n_side * rng.standard_normal(g.shape)
    return x, np.full(x.shape[0], 2.6 / n_side)


def _blast(n_side: int, dim: int, seed: int = 0):
    """A lattice whose centre particles carry supports 300x the rest: the shape
    that makes the AMR grid one cell."""
    x, s = _lattice(n_side, dim, seed)
    r = np.linalg.norm(x - 0.5, axis=1)
    s = s.copy()
    s[np.argsort(r)[:3]] *= 300.0
    return x, s


def _rows(nl):
    return [tuple(sorted(nl.indices[nl.offsets[i]:nl.offsets[i + 1]])) for i in range(nl.n_query)]


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("layout", ["lattice", "blast"])
def test_auto_equals_brute_force_row_for_row(dim, layout):
    n_side = 40 if dim == 2 else 20
    x, s = (_lattice if layout == "lattice" else _blast)(n_side, dim)
    auto = AutoSearch(dim)
    nl = auto.build(x, s)
    ref = BruteForceSearch(dim).build(x, s)
    assert _rows(nl) == _rows(ref)
    # the lattice stays on the AMR grid, the blast leaves it
    assert auto.active == ("amr" if layout == "lattice" else "loose")


def test_blast_moves_to_the_loose_tree_and_candidates_fall():
    x, s = _blast(60, 2)
    auto = AutoSearch(2)
    first = auto.build(x, s)  # the AMR grid finds the pathology
    assert first.extra["auto_method"] == "amr"
    ratio_amr = first.candidates / first.n_pairs_directed
    assert ratio_amr > auto.ratio_limit
    second = auto.update(x, s)
    assert second.extra["auto_method"] == "amr_loose"
    assert second.candidates / second.n_pairs_directed < 4.0
    assert _rows(second) == _rows(first)


def test_the_grid_is_probed_and_taken_back_when_h_relaxes():
    xb, sb = _blast(40, 2)
    xl, sl = _lattice(40, 2)
    auto = AutoSearch(2)
    auto.build(xb, sb)
    assert auto.active == "loose"
    methods = [auto.update(xl, sl).extra["auto_method"] for _ in range(PROBE_FIRST + 2)]
    # PROBE_FIRST loose builds, the last with a probe that finds the grid healthy: back on it
    assert methods == ["amr_loose"] * PROBE_FIRST + ["amr", "amr"]
    assert auto.probes == 1 and auto.switches == 2
    # while still pathological the wait doubles up to PROBE_MAX, and every list is the loose one
    auto = AutoSearch(2)
    auto.build(xb, sb)
    n = PROBE_FIRST + 2 * PROBE_FIRST + PROBE_MAX + PROBE_MAX
    seq = [auto.update(xb, sb).extra["auto_method"] for _ in range(n)]
    assert seq == ["amr_loose"] * n
    assert auto.probes == 4


def test_candidate_bound_is_a_bound_and_leaves_the_tree():
    from impactsph.neighbors.amr import AMRGridSearch

    for maker in (_lattice, _blast):
        x, s = maker(40, 2)
        grid = AMRGridSearch(2)
        nl = grid.build(x, s)
        tree = grid._tree
        bound = grid.candidate_bound(x + 0.01, s)
        assert grid._tree is tree
        assert bound >= AMRGridSearch(2).build(x + 0.01, s).candidates
        assert bound >= nl.candidates * 0.9
    # on a lattice the bound stays far below the switching limit
    for dim, side in ((2, 40), (3, 16)):
        x, s = _lattice(side, dim)
        grid = AMRGridSearch(dim)
        nl = grid.build(x, s)
        assert grid.candidate_bound(x, s) < 0.5 * AutoSearch(dim).ratio_limit * nl.n_pairs_directed


def test_state_round_trip_replays_the_last_method():
    xb, sb = _blast(40, 2)
    auto = AutoSearch(2)
    auto.build(xb, sb)
    a1 = auto.update(xb, sb)
    saved = auto.get_state()
    assert saved["last"] == "amr_loose" and saved["builds"] == {"amr": 1, "amr_loose": 1}
    after = [auto.update(xb, sb) for _ in range(2 * PROBE_FIRST)]
    fresh = AutoSearch(2)
    fresh.set_state(saved)
    again = fresh.build(xb, sb)  # the restore's build: the last method, not counted
    assert again.extra["auto_method"] == "amr_loose"
    assert np.array_equal(again.indices, a1.indices)
    assert fresh.get_state() == saved
    replay = [fresh.update(xb, sb) for _ in range(2 * PROBE_FIRST)]
    for a, b in zip(after, replay):
        assert a.extra["auto_method"] == b.extra["auto_method"]
        assert np.array_equal(a.indices, b.indices)
    assert fresh.get_state() == auto.get_state()


def test_counts_summed_by_reduce_decide():
    # a reduce that adds a healthy rank's counts keeps the grid
    xb, sb = _blast(40, 2)
    auto = AutoSearch(2, reduce=lambda v: v + np.array([0.0, 1e12]))
    auto.build(xb, sb)
    assert auto.active == "amr"


def test_factory_and_deck_default():
    from impactsph.deck import Sph

    assert Sph().neighbor_search == "auto"
    assert make_search("auto", 3).method == "auto"
