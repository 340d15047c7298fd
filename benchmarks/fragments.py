"""Fragment-analysis benchmark (analysis/fragments.py): a synthetic broken body.

    python benchmarks/fragments.py --n 1000000 [--h-spread 1.5] [--planes 2] [--compare]

The particles: 80 % a jittered lattice block (spacing dx, h = 1.3 dx times a
random factor in [1, h-spread]) cut by two failed layers across it plus 1 %
failed particles at random; 20 % a sparse debris cloud beside it (random
points, h twice the block's, many small pieces).  ``--planes P`` puts the
block's corner on P symmetry planes (a half / quarter model).  The whole
``find_fragments`` (linking, mirror images, per-fragment sums, sorting) is
timed after a warm-up on a small copy (numba compile); ``--compare`` also
times the cKDTree + connected_components linking and checks the partitions
agree.  One JSON line: benchmark, n, dim, h_spread, planes, seconds,
link_seconds, fragments, failed, [scipy_link_seconds, same_partition].
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from impactsph.analysis.fragments import find_fragments, link_labels


def cloud(n: int, spread: float, seed: int = 0):
    rng = np.random.default_rng(seed)
    nb = int(0.8 * n)
    side = round(nb ** (1 / 3))
    g = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), -1).reshape(-1, 3) + 0.5
    g = g[: min(nb, g.shape[0])].astype(float)
    g += 0.05 * rng.standard_normal(g.shape)
    h_block = 1.3 * rng.uniform(1.0, spread, g.shape[0])
    damage = (rng.random(g.shape[0]) < 0.01).astype(float)
    for cut in (side // 3, 2 * side // 3):
        damage[(g[:, 2] > cut) & (g[:, 2] < cut + 2)] = 1.0
    nc = n - g.shape[0]
    c = np.array([2.0 * side, 0.0, 0.0]) + rng.random((nc, 3)) * side * np.array([1.0, 1.0, 1.0])
    h_cloud = 0.55 * np.ones(nc)  # support 1.1 against a mean spacing of 1.6: many pieces
    x = np.concatenate([g, c])
    h = np.concatenate([h_block, h_cloud])
    return x, h, np.concatenate([damage, np.zeros(nc)])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--h-spread", type=float, default=1.5)
    ap.add_argument("--planes", type=int, default=0, choices=[0, 1, 2, 3])
    ap.add_argument("--compare", action="store_true")
    a = ap.parse_args(argv)
    planes = [(k, 0.0) for k in range(a.planes)]
    xs, hs, ds = cloud(2000, a.h_spread, 1)
    find_fragments(xs, hs, np.ones(len(xs)), np.zeros_like(xs), damage=ds, kappa=2.0, planes=planes)
    x, h, damage = cloud(a.n, a.h_spread)
    m = np.ones(len(x))
    v = np.zeros_like(x)
    t0 = time.perf_counter()
    fr = find_fragments(x, h, m, v, damage=damage, kappa=2.0, planes=planes)
    t1 = time.perf_counter()
    act = damage < 1.0
    lab = link_labels(x[act], 2.0 * h[act])
    t2 = time.perf_counter()
    out = {"benchmark": "fragments", "n": int(len(x)), "dim": 3, "h_spread": a.h_spread,
           "planes": a.planes, "seconds": t1 - t0, "link_seconds": t2 - t1,
           "fragments": fr.count, "failed": int((~act).sum())}
    if a.compare:
        t3 = time.perf_counter()
        ref = link_labels(x[act], 2.0 * h[act], "scipy")
        out["scipy_link_seconds"] = time.perf_counter() - t3
        _, ia = np.unique(lab, return_inverse=True)
        _, ib = np.unique(ref, return_inverse=True)
        out["same_partition"] = bool(len(np.unique(np.stack([ia, ib], 1), axis=0))
                                     == ia.max() + 1 == ib.max() + 1)
    print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
