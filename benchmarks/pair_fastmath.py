"""The compiled pair loop with and without fused multiply-add (rates.PAIR_FASTMATH).

    python benchmarks/pair_fastmath.py [--case solid|hydro] [--dim 3] [--n 97336] [--rounds 3]

Builds the block of ``benchmarks/step_throughput.py``, runs a few steps, captures the
arguments of one ``compute_rates`` call and times the plain pair loop three ways on that
same state, alternating, in one process:

- ``fma``: ``rates._compute_rates_plain`` as the code runs it (fastmath = PAIR_FASTMATH);
- ``strict``: the same loop body (``rates._rates_rows``) compiled here with
  fastmath=False (the code before);
- ``packed``: as ``fma``, but every neighbour field read from one (Nt, 32) row per
  particle (x, v, h, m, rho, c, spacing, S / rho^2, p / rho^2, m / rho, R; the row packed
  inside the timing): is the gather bound by its scattered reads?

Prints first the largest difference of ``fma``'s and ``packed``'s outputs from
``strict``'s, relative to each output's largest magnitude (round-off: FMA keeps the
summation order), then one JSON line per round and variant (ms per evaluation, ns per
listed pair per thread).
"""

from __future__ import annotations

import argparse
import json
import time

import numba as nb
import numpy as np
import step_throughput as stp  # benchmarks/, the script's own folder
from pair_batched import capture as capture_call

from impactsph.physics import rates


@nb.njit(cache=False, parallel=True, fastmath=False)
def _strict_plain(n_real, x, v, mass, rho, p, c, h, S, R, spacing, offsets, indices,
                  kernel, alpha, beta, as_n, xsph_eps, flags, rzr,
                  binv, drho, dv, de, L, vxsph, mu_max, wsum):
    if x.shape[1] == 3:
        rates._rates_rows(n_real, 3, x, v, mass, rho, p, c, h, S, R, spacing, offsets, indices,
                          kernel, alpha, beta, as_n, xsph_eps, flags, rzr, binv, rates.MODE_PLAIN,
                          drho, dv, de, L, vxsph, mu_max, wsum)
    else:
        rates._rates_rows(n_real, 2, x, v, mass, rho, p, c, h, S, R, spacing, offsets, indices,
                          kernel, alpha, beta, as_n, xsph_eps, flags, rzr, binv, rates.MODE_PLAIN,
                          drho, dv, de, L, vxsph, mu_max, wsum)


@nb.njit(cache=False, parallel=True)
def _pack(x, v, mass, rho, p, c, h, S, R, spacing, P):
    dim = x.shape[1]
    for j in nb.prange(x.shape[0]):
        for d in range(dim):
            P[j, d] = x[j, d]
            P[j, 3 + d] = v[j, d]
        P[j, 6] = h[j]
        P[j, 7] = mass[j]
        P[j, 8] = rho[j]
        P[j, 9] = c[j]
        P[j, 10] = spacing[j]
        inv = 1.0 / (rho[j] * rho[j])
        for k in range(6):
            P[j, 11 + k] = S[j, k] * inv
        P[j, 17] = p[j] * inv
        P[j, 18] = mass[j] / rho[j]
        for k in range(R.shape[1]):
            P[j, 19 + k] = R[j, k]


@nb.njit(cache=False, parallel=True, fastmath=rates.PAIR_FASTMATH)
def _packed_rows(n_real, P, dim, nR, offsets, indices, kernel, alpha, beta, as_n, xsph_eps,
                 flags, rzr, binv, drho, dv, de, L, vxsph, mu_max, wsum):
    x = P[:, 0:dim]
    v = P[:, 3:3 + dim]
    h = P[:, 6]
    mass = P[:, 7]
    rho = P[:, 8]
    c = P[:, 9]
    spacing = P[:, 10]
    coef = P[:, 11:19]
    R = P[:, 19:19 + nR]
    for i in nb.prange(n_real):
        if dim == 3:
            rates._rates_row(i, 3, x, v, mass, rho, c, h, R, spacing, coef, offsets, indices,
                             kernel, alpha, beta, as_n, xsph_eps, flags, rzr, binv,
                             rates.MODE_PLAIN, drho, dv, de, L, vxsph, mu_max, wsum)
        else:
            rates._rates_row(i, 2, x, v, mass, rho, c, h, R, spacing, coef, offsets, indices,
                             kernel, alpha, beta, as_n, xsph_eps, flags, rzr, binv,
                             rates.MODE_PLAIN, drho, dv, de, L, vxsph, mu_max, wsum)


def capture(case: str, dim: int, n: int, steps: int = 3):
    """The positional arguments of the last compute_rates call after ``steps`` steps."""
    deck = (stp.solid_deck if case == "solid" else stp.hydro_deck)(n, dim)
    return capture_call(deck, steps)[0]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", choices=["solid", "hydro"], default="solid")
    ap.add_argument("--dim", type=int, choices=[2, 3], default=3)
    ap.add_argument("--n", type=int, default=97_336)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=5, help="evaluations per timing")
    args = ap.parse_args(argv)
    a = capture(args.case, args.dim, args.n)
    (n_real, x, v, mass, rho, p, c, h, S, R, spacing, offsets, indices, kernel, alpha, beta,
     as_n, xsph, use_as, _corr, binv, _ck, *outs) = a[:28]
    flags = rates.FLAG_ASTRESS if use_as else 0
    head = (n_real, x, v, mass, rho, p, c, h, S, R, spacing, offsets, indices, kernel, alpha,
            beta, as_n, xsph, flags, rates._NO_WSUM, binv)
    res = {k: [np.empty_like(o) for o in outs] for k in ("fma", "strict", "packed")}
    P = np.zeros((x.shape[0], 32))

    def packed(*a):
        _pack(x, v, mass, rho, p, c, h, S, R, spacing, P)
        _packed_rows(n_real, P, x.shape[1], R.shape[1], offsets, indices, kernel, alpha, beta,
                     as_n, xsph, flags, rates._NO_WSUM, binv, *a)

    loops = {"fma": lambda *o: rates._compute_rates_plain(*head, *o),
             "strict": lambda *o: _strict_plain(*head, *o), "packed": packed}
    for name, fn in loops.items():  # compile / warm
        fn(*res[name], rates._NO_WSUM)
    names = ("drho", "dv", "de", "L", "vxsph", "mu_max")
    diff = {v: {k: float(np.max(np.abs(f - s)) / max(float(np.max(np.abs(s))), 1e-300))
                for k, f, s in zip(names, res[v], res["strict"])} for v in ("fma", "packed")}
    pairs = int(offsets[n_real])
    threads = nb.get_num_threads()
    print(json.dumps({"case": args.case, "dim": args.dim, "particles": int(n_real),
                      "listed_pairs": pairs, "threads": threads,
                      "max_relative_difference_to_strict": diff}))
    for rnd in range(args.rounds):
        for name, fn in loops.items():
            t0 = time.perf_counter()
            for _ in range(args.repeat):
                fn(*res[name], rates._NO_WSUM)
            dt = (time.perf_counter() - t0) / args.repeat
            print(json.dumps({"round": rnd, "variant": name, "ms": round(dt * 1e3, 2),
                              "ns_per_pair_thread": round(dt / pairs * 1e9 * threads, 2)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
