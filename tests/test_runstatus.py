"""runstatus.state_problem, the drivers' one-pass test of a new state, against its
numpy definition: NaN / Inf in x, v, e, rho or S, rho <= 0, and a particle beyond the
domain's bound (not-finite outranks out-of-bounds)."""

from __future__ import annotations

import numpy as np
import pytest

from impactsph.runstatus import (
    STATE_NOT_FINITE,
    STATE_OK,
    STATE_OUT_OF_BOUNDS,
    is_finite_state,
    state_problem,
)
from impactsph.state import State


def _state(n, dim, seed):
    rng = np.random.default_rng(seed)
    s = State.empty(n, dim)
    s.arrays["x"][:] = rng.uniform(-1.0, 1.0, (n, dim))
    s.arrays["v"][:] = rng.normal(size=(n, dim))
    s.arrays["e"][:] = rng.uniform(0.0, 1.0, n)
    s.arrays["rho"][:] = rng.uniform(0.5, 2.0, n)
    s.arrays["S"][:] = rng.normal(size=(n, 6))
    return s


def _numpy(s, center, bound):
    finite = (np.isfinite(s.x).all() and np.isfinite(s.v).all() and np.isfinite(s.e).all()
              and np.isfinite(s.rho).all() and np.all(s.rho > 0.0) and np.isfinite(s.S).all())
    if not finite:
        return STATE_NOT_FINITE
    return STATE_OUT_OF_BOUNDS if np.max(np.abs(s.x - center[None, :])) > bound else STATE_OK


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_state_problem_is_the_numpy_test(dim):
    center, bound = np.full(dim, 0.1), 2.0
    cases = []
    for field, value in (("x", np.nan), ("v", np.inf), ("e", -np.inf), ("rho", np.nan),
                         ("rho", 0.0), ("rho", -1.0), ("S", np.nan), ("x", 5.0), ("x", -5.0)):
        for i in (0, 57, 199):
            s = _state(200, dim, i)
            a = s.arrays[field]
            if a.ndim == 1:
                a[i] = value
            else:
                a[i, a.shape[1] - 1] = value
            cases.append(s)
    both = _state(200, dim, 3)  # a NaN on one particle, another beyond the bound
    both.arrays["x"][10, 0] = 9.0
    both.arrays["S"][150, 2] = np.nan
    cases += [both, _state(200, dim, 4)]
    got = [state_problem(s, center, bound) for s in cases]
    assert got == [_numpy(s, center, bound) for s in cases]
    assert {STATE_OK, STATE_NOT_FINITE, STATE_OUT_OF_BOUNDS} <= set(got)
    assert state_problem(both, center, bound) == STATE_NOT_FINITE
    assert is_finite_state(cases[-1]) and not is_finite_state(both)
    assert state_problem(State.empty(0, dim), center, bound) == STATE_OK
