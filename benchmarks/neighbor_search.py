"""Neighbor-search benchmark: AMR grid vs uniform cell list vs scipy cKDTree.

    python benchmarks/neighbor_search.py --n 100000 --dim 3 --h-spread 10 --method all

Points in the unit cube (square) with about 50 (3D) or 20 (2D) neighbours per
particle (pair rule |x_i - x_j| < (r_i + r_j)/2).  ``--h-spread S`` makes the
support vary by a factor S:

* ``gradient`` (default): r grows as S^x0 along the first axis and the number
  density falls as r^-dim, so every particle keeps ~50 (20) neighbours (what
  an SPH run with h ~ local spacing looks like: dense small-h region, sparse
  large-h region);
* ``clustered``: half the particles in 8 sharp clusters with r_bg / S, half in
  a uniform background with r_bg that keeps a gap of r_bg around the
  clusters, densities matched to the supports;
* ``loguniform``: uniform density, r log-uniform over [r/sqrt(S), r sqrt(S)]
  (unphysical: large-r particles get S^(3/2) times more neighbours).

Methods: ``auto`` (the default: AMR grid or loose tree, chosen on the grid's
C/P; timed as the mean over 64 builds after the deciding one, its probes included), ``amr`` (the paper's grid), ``amr_loose`` (the loose 2^d tree:
each particle at the level of its own support), ``uniform``, ``ckdtree``.
One JSON object per line per method: method, n, dim, h_spread, layout,
build_seconds (grid / tree), query_seconds (all pairs found), total_seconds,
update_seconds (amr: incremental update after a small random displacement),
pairs (unique pairs), candidates_per_particle, neighbors_per_particle, cells,
levels.  Each method is compiled on a small copy first, then timed ``--repeat``
times at full size; the minimum is reported.  cKDTree uses query_pairs with
one radius (the largest support), so for spread h its pairs are not the
pairs of the rule; it is skipped (with an estimate) when that would be huge,
as is the uniform grid when its candidate count (computed exactly from the
cell occupancy) would take too long.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numba as nb
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "src"))

from impactsph.neighbors.amr import AMRGridSearch  # noqa: E402
from impactsph.neighbors.auto import AutoSearch  # noqa: E402
from impactsph.neighbors.loose import LooseTreeSearch  # noqa: E402
from impactsph.neighbors.uniform import UniformGridSearch, bin_particles, grid_geometry  # noqa: E402

BALL = {1: 2.0, 2: math.pi, 3: 4.0 / 3.0 * math.pi}
UNIFORM_MAX_CANDIDATES = 1.5e10
CKDTREE_MAX_PAIRS = 3e8
AUTO_BUILDS = 64


def make_points(n: int, dim: int, spread: float, layout: str, seed: int):
    rng = np.random.default_rng(seed)
    nn = 50.0 if dim == 3 else 20.0 if dim == 2 else 8.0
    if spread <= 1.0:
        x = rng.random((n, dim))
        r = np.full(n, (nn / (n * BALL[dim])) ** (1.0 / dim))
        return x, r
    if layout == "gradient":
        k = spread**dim
        u = rng.random(n)
        x0 = -np.log1p(-u * (1.0 - 1.0 / k)) / math.log(k)  # density ~ k^-x0
        x = np.column_stack([x0, rng.random((n, dim - 1))]) if dim > 1 else x0[:, None]
        density = n * k ** (-x0) * math.log(k) / (1.0 - 1.0 / k)
        r = (nn / (density * BALL[dim])) ** (1.0 / dim)
        return x, r
    if layout == "clustered":
        ncl = 8
        n_bg = n // 2
        n_cl = n - n_bg
        r_bg = (nn / (n_bg * BALL[dim])) ** (1.0 / dim)
        r_cl = r_bg / spread
        # cluster volume so that its density gives nn neighbours at r_cl
        vol = n_cl / ncl * BALL[dim] * r_cl**dim / nn
        rad = (vol / BALL[dim]) ** (1.0 / dim)
        centres = 0.2 + 0.6 * rng.random((ncl, dim))
        d = rng.standard_normal((n_cl, dim))
        d /= np.linalg.norm(d, axis=1)[:, None]
        d *= rad * rng.random(n_cl)[:, None] ** (1.0 / dim)
        # the background keeps clear of the clusters (sharp edges, as a dense
        # body in a thin gas): no background particle within rad + r_bg of a centre
        bg = np.empty((0, dim))
        while bg.shape[0] < n_bg:
            c = rng.random((2 * (n_bg - bg.shape[0]) + 16, dim))
            dist = np.linalg.norm(c[:, None, :] - centres[None], axis=2).min(axis=1)
            bg = np.concatenate([bg, c[dist > rad + r_bg]])
        x = np.concatenate([bg[:n_bg], centres[rng.integers(0, ncl, n_cl)] + d])
        r = np.concatenate([np.full(n_bg, r_bg), np.full(n_cl, r_cl)])
        perm = rng.permutation(n)
        return x[perm], r[perm]
    if layout == "loguniform":
        x = rng.random((n, dim))
        r0 = (nn / (n * BALL[dim])) ** (1.0 / dim)
        r = r0 * spread ** rng.uniform(-0.5, 0.5, n)
        return x, r
    raise ValueError(f"unknown layout {layout!r}")


def _best(fn, repeat):
    best = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        dt = time.perf_counter() - t0
        if best is None or dt < best[0]:
            best = (dt, out)
    return best


def uniform_candidates(x, r):
    """Exact candidate count of the uniform cell list (3^d block scan)."""
    n = x.shape[0]
    origin, cell, ncell = grid_geometry(x, float(r.max()), max(4 * n, 64))
    cell_start, _, _ = bin_particles(x, origin, cell, ncell)
    counts = np.diff(cell_start).reshape(tuple(int(c) for c in ncell)).astype(np.float64)
    block = counts.copy()
    for ax in range(3):
        if counts.shape[ax] == 1:
            continue
        s = block.copy()
        sl = [slice(None)] * 3
        sl2 = [slice(None)] * 3
        sl[ax], sl2[ax] = slice(1, None), slice(None, -1)
        s[tuple(sl)] += block[tuple(sl2)]
        s[tuple(sl2)] += block[tuple(sl)]
        block = s
    return float((counts * block).sum() - n)


def run_amr(x, r, args, base):
    dim = x.shape[1]
    search = AMRGridSearch(dim, alpha=args.alpha)
    search.warmup()
    dt, nl = _best(lambda: search.build(x, r), args.repeat)
    sec = nl.extra["seconds"]
    rng = np.random.default_rng(args.seed + 1)
    x2 = x + rng.normal(0.0, args.displacement, x.shape) * r[:, None]
    r2 = r * rng.uniform(1.0 - args.support_jitter, 1.0 + args.support_jitter, r.shape)
    best_up = None
    for _ in range(args.repeat):
        search.build(x, r)
        t0 = time.perf_counter()
        nu = search.update(x2, r2)
        du = time.perf_counter() - t0
        if best_up is None or du < best_up[0]:
            best_up = (du, nu)
    du, nu = best_up
    t0 = time.perf_counter()
    search.build(x2, r2)
    rebuild = time.perf_counter() - t0
    n = x.shape[0]
    return dict(base, method="amr", build_seconds=sec["tree"] + sec["buckets"],
                query_seconds=sec["adjacency"] + sec["scan"] + sec["place"], total_seconds=dt,
                update_seconds=du, rebuild_after_move_seconds=rebuild,
                pairs=nl.n_pairs_directed // 2, candidates_per_particle=nl.candidates / n,
                neighbors_per_particle=nl.n_pairs_directed / n, cells=nl.cells, levels=nl.levels,
                buckets=nl.extra["buckets"],
                paper_candidates_per_particle=nl.extra["candidates_leaf"] / n,
                phase_seconds={k: round(v, 4) for k, v in sec.items()},
                update_moves=nu.extra.get("moves"), update_rebuilt=nu.extra.get("rebuilt"),
                update_splits=nu.extra.get("splits"), update_merges=nu.extra.get("merges"),
                alpha=args.alpha)


def run_amr_loose(x, r, args, base):
    """The loose 2^d tree (each particle at the level of its own support):
    a full build per call (it has no incremental update)."""
    dim = x.shape[1]
    n = x.shape[0]
    search = LooseTreeSearch(dim)
    m = min(n, 2000)
    search.build(x[:m], r[:m])
    dt, nl = _best(lambda: search.build(x, r), args.repeat)
    return dict(base, method="amr_loose", total_seconds=dt, update_seconds=dt,
                pairs=nl.n_pairs_directed // 2, candidates_per_particle=nl.candidates / n,
                neighbors_per_particle=nl.n_pairs_directed / n, cells=nl.cells, levels=nl.levels,
                tree_nodes=nl.extra["tree_nodes"])


def run_auto(x, r, args, base):
    """The default (neighbors.auto): the first build decides between the AMR grid and the
    loose tree; the time is the mean per build over the next --auto-builds builds (the
    chosen method's rebuilds and its probes of the AMR grid included)."""
    dim = x.shape[1]
    n = x.shape[0]
    warm = AutoSearch(dim, alpha=args.alpha)
    m = min(n, 2000)
    warm.amr.warmup()
    warm.build(x[:m], r[:m])
    warm.loose.build(x[:m], r[:m])
    search = AutoSearch(dim, alpha=args.alpha)
    t0 = time.perf_counter()
    first = search.build(x, r)
    first_seconds = time.perf_counter() - t0
    methods = []
    t0 = time.perf_counter()
    builds = args.auto_builds
    for _ in range(builds):
        nl = search.update(x, r)
        methods.append(nl.extra["auto_method"])
    dt = (time.perf_counter() - t0) / builds
    return dict(base, method="auto", total_seconds=dt, update_seconds=dt,
                first_build_seconds=first_seconds, chosen=search.active,
                builds_by_method={k: methods.count(k) for k in sorted(set(methods))},
                pairs=nl.n_pairs_directed // 2, candidates_per_particle=nl.candidates / n,
                first_candidates_per_particle=first.candidates / n,
                neighbors_per_particle=nl.n_pairs_directed / n, cells=nl.cells, levels=nl.levels)


def run_uniform(x, r, args, base):
    dim = x.shape[1]
    n = x.shape[0]
    cand = uniform_candidates(x, r)
    if cand > UNIFORM_MAX_CANDIDATES:
        return dict(base, method="uniform", skipped=True,
                    reason=f"estimated {cand:.3g} candidate tests", candidates_per_particle=cand / n)
    search = UniformGridSearch(dim)
    m = min(n, 2000)
    search.build(x[:m], r[:m])
    dt, nl = _best(lambda: search.build(x, r), args.repeat)

    def binning():
        origin, cell, ncell = grid_geometry(x, float(r.max()), max(4 * n, 64))
        return bin_particles(x, origin, cell, ncell)

    db, _ = _best(binning, args.repeat)
    return dict(base, method="uniform", build_seconds=db, query_seconds=dt - db, total_seconds=dt,
                update_seconds=dt, pairs=nl.n_pairs_directed // 2,
                candidates_per_particle=nl.candidates / n,
                neighbors_per_particle=nl.n_pairs_directed / n, cells=nl.cells, levels=1)


def run_ckdtree(x, r, args, base):
    from scipy.spatial import cKDTree

    n = x.shape[0]
    rmax = float(r.max())
    tree = cKDTree(x)
    sample = np.random.default_rng(0).choice(n, min(n, 2000), replace=False)
    est = float(tree.query_ball_point(x[sample], rmax, return_length=True).mean() - 1) * n / 2
    note = "query_pairs(r=max support): one radius" if np.ptp(r) > 0 else "query_pairs(r=support)"
    if est > CKDTREE_MAX_PAIRS:
        return dict(base, method="ckdtree", skipped=True, note=note,
                    reason=f"estimated {est:.3g} pairs at r = max support")
    db, tree = _best(lambda: cKDTree(x), args.repeat)
    dq, pairs = _best(lambda: tree.query_pairs(rmax, output_type="ndarray"), args.repeat)
    return dict(base, method="ckdtree", build_seconds=db, query_seconds=dq, total_seconds=db + dq,
                pairs=int(pairs.shape[0]), neighbors_per_particle=2.0 * pairs.shape[0] / n,
                note=note)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--n", type=float, default=1e5)
    p.add_argument("--dim", type=int, default=3, choices=[1, 2, 3])
    p.add_argument("--h-spread", type=float, default=1.0)
    p.add_argument("--layout", default="gradient", choices=["gradient", "clustered", "loguniform"])
    p.add_argument("--method", default="all",
                   help="all, or a comma list of auto, amr, amr_loose, uniform, ckdtree")
    p.add_argument("--repeat", type=int, default=2)
    p.add_argument("--auto-builds", type=int, default=AUTO_BUILDS,
                   help="auto: builds timed after the deciding one (probes included)")
    p.add_argument("--alpha", type=float, default=1.5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--displacement", type=float, default=0.05,
                   help="update test: random displacement, in units of the support")
    p.add_argument("--support-jitter", type=float, default=0.02,
                   help="update test: relative random change of the supports")
    args = p.parse_args(argv)
    n = int(args.n)
    x, r = make_points(n, args.dim, args.h_spread, args.layout, args.seed)
    base = {"benchmark": "neighbor_search", "n": n, "dim": args.dim, "h_spread": args.h_spread,
            "layout": args.layout if args.h_spread > 1 else "uniform_h",
            "threads": nb.get_num_threads()}
    methods = (["auto", "amr", "amr_loose", "uniform", "ckdtree"] if args.method == "all"
               else args.method.split(","))
    runners = {"auto": run_auto, "amr": run_amr, "amr_loose": run_amr_loose, "uniform": run_uniform,
               "ckdtree": run_ckdtree}
    bad = [m for m in methods if m not in runners]
    if bad:
        p.error(f"--method: unknown {bad} (known: all, {', '.join(runners)})")
    for m in methods:
        rec = runners[m](x, r, args, base)
        print(json.dumps({k: (round(v, 5) if isinstance(v, float) else v) for k, v in rec.items()}),
              flush=True)


if __name__ == "__main__":
    main()
