"""What the run layers share (simulation.py, driver.py, parallel/driver.py): the status
words of summary.json, the error of an unusable state, the finite-state test and the
thread count.  It sits below all three, so none of them imports another for these."""

from __future__ import annotations

import numba
import numpy as np

from .state import State

#: the status words of summary.json (INTERFACE.md sec. 5)
COMPLETED = "completed"
FAILED = "failed"
INTERRUPTED = "interrupted"


class NumericalFailure(RuntimeError):
    """Raised inside the loop when the new state is unusable."""


#: state_problem's codes
STATE_OK = 0
STATE_NOT_FINITE = 1
STATE_OUT_OF_BOUNDS = 2


@numba.njit(cache=True, parallel=True)
def _state_flags(x, v, e, rho, S, center, bound):
    """Per particle, in one pass: 1 where x, v, e, rho or S is not finite or rho <= 0,
    2 where finite but some |x_k - center_k| > bound [m]; the largest code over all
    particles (0: usable)."""
    n = x.shape[0]
    flag = np.zeros(n, np.int8)
    for i in numba.prange(n):
        ok = np.isfinite(e[i]) and np.isfinite(rho[i]) and rho[i] > 0.0
        far = False
        for k in range(x.shape[1]):
            ok = ok and np.isfinite(x[i, k]) and np.isfinite(v[i, k])
            far = far or abs(x[i, k] - center[k]) > bound
        for k in range(S.shape[1]):
            ok = ok and np.isfinite(S[i, k])
        flag[i] = 1 if not ok else (2 if far else 0)
    worst = 0
    for i in range(n):  # not-finite (1) outranks out-of-bounds (2)
        if flag[i] == 1:
            return STATE_NOT_FINITE
        if flag[i] == 2:
            worst = STATE_OUT_OF_BOUNDS
    return worst


def state_problem(s: State, center: np.ndarray, bound: float) -> int:
    """STATE_OK, STATE_NOT_FINITE (NaN or Inf in x, v, e, rho or S, or rho <= 0) or
    STATE_OUT_OF_BOUNDS (finite, but some particle farther than ``bound`` [m] from
    ``center`` (dim,) along an axis): the drivers' test of a new state, one compiled pass."""
    if s.n == 0:
        return STATE_OK
    return int(_state_flags(s.x, s.v, s.e, s.rho, s.S, np.ascontiguousarray(center, np.float64),
                            float(bound)))


def is_finite_state(s: State) -> bool:
    """True when x, v, e, rho and S are finite and every density is positive."""
    return state_problem(s, np.zeros(s.x.shape[1]), np.inf) != STATE_NOT_FINITE


def threads() -> int:
    """numba's thread count for this process."""
    return int(numba.get_num_threads())
