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


def is_finite_state(s: State) -> bool:
    """True when x, v, e, rho and S are finite and every density is positive."""
    return bool(np.isfinite(s.x).all() and np.isfinite(s.v).all() and np.isfinite(s.e).all()
                and np.isfinite(s.rho).all() and np.all(s.rho > 0.0) and np.isfinite(s.S).all())


def threads() -> int:
    """numba's thread count for this process."""
    return int(numba.get_num_threads())
