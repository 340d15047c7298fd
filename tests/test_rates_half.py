"""The symmetric pair pass (physics/rates_half.py: each pair once, block-coloured
scatter) against its oracles: the gather loop physics/rates.compute_rates and
the numpy transcription of test_rates_reference; its colouring; momentum;
independence of the thread count; and a whole run against sph.pair_loop = "gather"."""

from __future__ import annotations

import numba
import numpy as np
import pytest
from test_rates_reference import random_set, reference_rates

from impactsph import Simulation
from impactsph.neighbors.colouring import MAX_COLOURS, block_size, colour_blocks
from impactsph.physics.rates import compute_rates
from impactsph.physics.rates_half import compute_rates_half


def outputs(n, dim):
    return dict(drho=np.empty(n), dv=np.empty((n, dim)), de=np.empty(n), L=np.empty((n, 3, 3)),
                vx=np.empty((n, dim)), mu=np.empty(n), wsum=np.empty(n))


def run_both(s, use_as=True, xsph=0.5, correct_grad=False, block=None):
    dim = s["x"].shape[1]
    n, nl = s["n"], s["nl"]
    args = (n, s["x"], s["v"], s["m"], s["rho"], s["p"], s["c"], s["h"], s["S"], s["R"], s["spacing"],
            nl.offsets, nl.indices, 0, 1.0, 2.0, 4.0, xsph, use_as, correct_grad)
    g, hh = outputs(n, dim), outputs(n, dim)
    compute_rates(*args, np.zeros((s["x"].shape[0], 6)), False, *g.values(), damage=s["damage"])
    col = colour_blocks(n, nl.offsets, nl.indices, block)
    compute_rates_half(*args, col, *hh.values(), damage=s["damage"])
    return g, hh, col


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("variant", ["plain", "damage_correct_grad", "no_ghosts_no_as"])
def test_half_pass_equals_gather_loop(dim, variant):
    s = random_set(dim, 20 + dim, ghosts=variant != "no_ghosts_no_as", damage=variant == "damage_correct_grad")
    g, hh, col = run_both(s, use_as=variant != "no_ghosts_no_as", correct_grad=variant == "damage_correct_grad",
                          block=16)
    assert col.n_colours > 1 and col.colour_blocks.shape[0] > col.n_colours  # blocks really share colours
    for key in g:
        scale = np.abs(g[key]).max()
        assert scale > 0.0 or key == "L" and dim == 1, key
        assert np.abs(g[key] - hh[key]).max() <= 1e-12 * max(scale, 1e-300), key


def test_damage_as_seventh_column_of_R_equals_the_damage_argument():
    # the engine passes the damage as R's 7th column, tests and tools as damage=
    s = random_set(3, 5, damage=True)
    _, by_arg, col = run_both(s)
    s["R"] = np.column_stack((s["R"], s["damage"]))
    s["damage"] = None
    g, by_column, _ = run_both(s)
    for key in g:
        assert np.array_equal(by_arg[key], by_column[key]), key
        assert np.abs(g[key] - by_column[key]).max() <= 1e-12 * max(np.abs(g[key]).max(), 1e-300), key


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_half_pass_matches_numpy_reference(dim):
    s = random_set(dim, 10 + dim)
    _, hh, _ = run_both(s)
    ref = reference_rates(s["n"], s["x"], s["v"], s["m"], s["rho"], s["p"], s["c"], s["h"], s["S"], s["R"],
                          s["spacing"], s["nl"].offsets, s["nl"].indices, 1.0, 2.0, 4.0, 0.5, True)
    for key, b in ref.items():
        scale = np.abs(b).max()
        assert np.abs(hh[key] - b).max() <= 1e-11 * scale, key


@pytest.mark.parametrize("dim", [2, 3])
def test_half_pass_conserves_momentum_exactly(dim):
    s = random_set(dim, 30 + dim, ghosts=False)
    _, hh, _ = run_both(s)
    total = (s["m"][:, None] * hh["dv"]).sum(axis=0)
    scale = (s["m"][:, None] * np.abs(hh["dv"])).sum()
    assert np.all(np.abs(total) <= 1e-13 * scale)


def write_sets(col, offsets, indices):
    """The particles each block writes: its own and its rows' j > i (real)."""
    out = []
    for blk in range(col.colour_blocks.shape[0]):
        i0, i1 = blk * col.block, min((blk + 1) * col.block, col.n_real)
        js = {int(j) for i in range(i0, i1) for j in indices[offsets[i]:offsets[i + 1]] if i < j < col.n_real}
        out.append(set(range(i0, i1)) | js)
    return out


@pytest.mark.parametrize("dim", [2, 3])
def test_blocks_of_one_colour_write_disjoint_particles(dim):
    s = random_set(dim, 40 + dim)
    nl = s["nl"]
    col = colour_blocks(s["n"], nl.offsets, nl.indices, 8)
    sets = write_sets(col, nl.offsets, nl.indices)
    assert sorted(col.colour_blocks.tolist()) == list(range(len(sets)))  # every block once
    for c in range(col.n_colours):
        blocks = col.colour_blocks[col.colour_offsets[c]:col.colour_offsets[c + 1]]
        seen = set()
        for b in blocks:
            assert not (seen & sets[b]), (c, b)
            seen |= sets[b]
    # and the CSR rows are symmetric among the real particles (each pair is met in row min(i, j))
    pairs = {(i, int(j)) for i in range(s["n"]) for j in nl.indices[nl.offsets[i]:nl.offsets[i + 1]] if j < s["n"]}
    assert all((j, i) in pairs for i, j in pairs)


def test_block_size_depends_on_the_particle_count_only():
    assert [block_size(n) for n in (10, 16384, 100_000, 10**7)] == [32, 32, 195, 512]


def test_a_list_needing_too_many_colours_falls_back():
    # every particle a neighbour of every other: every block writes every later block
    n = 40 * (MAX_COLOURS + 2)
    offsets = np.arange(n + 1, dtype=np.int64) * (n - 1)
    indices = np.array([j for i in range(n) for j in range(n) if j != i], np.int32)
    assert colour_blocks(n, offsets, indices, 40) is None


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs two numba threads")
def test_pair_loops_are_independent_of_the_thread_count():
    """Both loops, bit for bit on 1 and 2 threads: the gather loop (compiled with fused
    multiply-add, rates.PAIR_FASTMATH, but no reassociation) and the half pass."""
    s = random_set(3, 7)
    before = numba.get_num_threads()
    try:
        res = []
        for threads in (1, 2):
            numba.set_num_threads(threads)
            res.append(run_both(s, correct_grad=True, block=16)[:2])
    finally:
        numba.set_num_threads(before)
    for loop in (0, 1):
        for key in res[0][loop]:
            assert np.array_equal(res[0][loop][key], res[1][loop][key]), (loop, key)


def _deck(loop):
    return {"title": "pair loop", "dimension": 2, "time": {"end": 1.0},
            "sph": {"pair_loop": loop, "xsph": 0.2, "corrected_velocity_gradient": True},
            "bodies": [{"name": "block", "material": "Al2024-T351", "spacing": 2.5e-4, "velocity": [-400.0, 30.0],
                        "shape": {"type": "box", "min": [0.0, 0.0], "max": [0.005, 0.004]}}],
            "boundaries": [{"type": "wall", "axis": "x", "position": 0.0},
                           {"type": "symmetry", "axis": "y", "position": 0.0}]}


def run_final_state(deck, steps=60):
    """x, v, rho, e, S after ``steps`` steps of a deck, ordered by particle id (and the run)."""
    sim = Simulation.from_deck(deck)
    sim.run(max_steps=steps, write_outputs=False)
    assert sim.status != "failed"
    order = np.argsort(sim.state.id)
    return {k: np.asarray(getattr(sim.state, k))[order] for k in ("x", "v", "rho", "e", "S")}, sim


def test_a_solid_run_is_the_same_with_either_pair_loop():
    final = {}
    for loop in ("gather", "symmetric"):
        final[loop], sim = run_final_state(_deck(loop))
        assert sim.solver.uses_symmetric_pairs == (loop == "symmetric")
    assert np.abs(final["gather"]["S"]).max() > 1e7  # plastic: the strength path ran
    for k, a in final["gather"].items():
        b = final["symmetric"][k]
        scale = np.abs(a).max()
        assert np.abs(a - b).max() <= 1e-9 * scale, k
