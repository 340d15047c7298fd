"""The batched (SIMD) gather loop against the scalar one, on one captured rate evaluation.

    python benchmarks/pair_batched.py [--case solid|hydro] [--dim 3] [--n 97336] [--rounds 3]
    python benchmarks/pair_batched.py --rz [--n 100000]      # an r-z block (ring weights)

Builds the block of ``benchmarks/step_throughput.py`` (or, with ``--rz``, the same solid
block in r-z, a cylinder of rings hitting a wall along its axis), runs a few steps, captures the
arguments of one ``compute_rates`` call and times on that same state, alternating, in
one process:

- ``scalar``: ``compute_rates(..., batched=False)``, the gather loop one pair at a time
  (``physics/rates.py``, fused multiply-add; the code before the batched loop);
- ``batched``: ``compute_rates(...)`` as the engine calls it by default
  (``physics/rates_batched.py``: pairs copied eight or sixteen at a time into a buffer,
  then evaluated in vector code).

Both include the per-particle coefficients (sigma / rho^2, m / rho) they compute.
Prints first the largest difference of ``batched`` from ``scalar`` relative to each
output's largest magnitude (round-off), then one JSON line per round and variant (ms per
evaluation, ns per listed pair per thread) and a summary line (medians, scalar / batched).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numba as nb
import numpy as np
import step_throughput as stp  # benchmarks/, the script's own folder

from impactsph import Simulation, engine
from impactsph.physics import rates, rates_batched


def rz_deck(n: int) -> dict:
    """step_throughput's solid block as r-z rings: Al 2024-T351, 300 m/s onto a wall."""
    deck = stp.solid_deck(n, 2)
    deck["geometry"] = "axisymmetric"  # x = r >= 0, y = z: a cylinder of rings
    deck["bodies"][0]["velocity"] = [0.0, -300.0]
    deck["boundaries"] = [{"type": "wall", "axis": "y", "position": 0.0}]
    return deck


def capture(deck: dict, steps: int = 3):
    """The positional and keyword arguments of the last compute_rates call."""
    sim = Simulation.from_deck(deck)
    seen = {}
    original = engine.compute_rates

    def spy(*a, **k):
        seen["call"] = (a, k)
        return original(*a, **k)

    engine.compute_rates = spy
    try:
        sim.run(max_steps=steps, write_outputs=False)
    finally:
        engine.compute_rates = original
    return seen["call"]


def general(b, k) -> None:
    """A gas's rates through the general batched loop (deviator and artificial-stress
    rows, flags 0), as compute_rates ran it before the gas loop (``rates_plain_gas``)."""
    (n_real, x, v, mass, rho, p, c, h, S, R, spacing, offsets, indices, _kernel, alpha, beta,
     _as_n, xsph, _use_as, _cg, _binv, _ck, drho, dv, de, L, vx, mu) = b[:28]
    wsum = b[28] if len(b) > 28 else k.get("wsum")
    wsum = rates._NO_WSUM if wsum is None else wsum
    coef = rates._rate_coefficients(S, p, rho, mass)
    radius = k.get("radius")
    if radius is not None:
        rates_batched.rates_axisymmetric(n_real, x, v, mass, rho, c, h, R, spacing, coef, offsets,
                                         indices, alpha, beta, xsph, 0, radius, drho, dv, de, L,
                                         vx, mu, wsum)
    else:
        rates_batched.rates_plain(n_real, x, v, mass, rho, c, h, R, spacing, coef, offsets, indices,
                                  alpha, beta, xsph, 0, drho, dv, de, L, vx, mu, wsum)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", choices=["solid", "hydro"], default="solid")
    ap.add_argument("--dim", type=int, choices=[2, 3], default=3)
    ap.add_argument("--rz", action="store_true", help="the solid block in r-z (2D)")
    ap.add_argument("--n", type=int, default=97_336)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=5, help="evaluations per timing")
    args = ap.parse_args(argv)
    if args.rz:
        deck, label = rz_deck(args.n), {"case": "solid", "dim": 2, "geometry": "axisymmetric"}
    else:
        deck = (stp.solid_deck if args.case == "solid" else stp.hydro_deck)(args.n, args.dim)
        label = {"case": args.case, "dim": args.dim, "geometry": "planar"}
    a, k = capture(deck)
    a = list(a)
    outs = a[22:28]  # drho, dv, de, L, vx, mu
    S, use_as = a[8], a[18]
    gas = not S.any() and not use_as
    variants = ("scalar", "batched", "general") if gas else ("scalar", "batched")
    res = {name: [np.empty_like(o) for o in outs] for name in variants}

    def call(name):
        b = a[:22] + res[name] + a[28:]
        if name == "general":  # a gas through the general batched loop (the code before the gas loop)
            general(b, k)
            return
        rates.compute_rates(*b, **{**k, "batched": name == "batched"})

    for name in res:  # compile / warm
        call(name)
    names = ("drho", "dv", "de", "L", "vxsph", "mu_max")
    diff = {n: float(np.max(np.abs(f - s))) / max(float(np.max(np.abs(s))), 1e-300)
            for n, f, s in zip(names, res["batched"], res["scalar"])}
    n_real, offsets = a[0], a[11]
    pairs = int(offsets[n_real])
    threads = nb.get_num_threads()
    print(json.dumps({**label, "particles": int(n_real), "listed_pairs": pairs,
                      "threads": threads, "max_relative_difference": diff}))
    ms = {name: [] for name in res}
    for rnd in range(args.rounds):
        for name in res:
            t0 = time.perf_counter()
            for _ in range(args.repeat):
                call(name)
            dt = (time.perf_counter() - t0) / args.repeat
            ms[name].append(dt * 1e3)
            print(json.dumps({"round": rnd, "variant": name, "ms": round(dt * 1e3, 2),
                              "ns_per_pair_thread": round(dt / pairs * 1e9 * threads, 2)}))
    med = {name: statistics.median(v) for name, v in ms.items()}
    print(json.dumps({**label, "particles": int(n_real), "threads": threads,
                      "median_ms": {n: round(v, 2) for n, v in med.items()},
                      "scalar_over_batched": round(med["scalar"] / med["batched"], 3),
                      **({"general_over_batched": round(med["general"] / med["batched"], 3)}
                         if gas else {})}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
