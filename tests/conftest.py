import sys
import tomllib
from pathlib import Path

import numba
import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
sys.path.insert(0, str(Path(__file__).resolve().parent))


def load_example(name: str) -> dict:
    with open(EXAMPLES / name, "rb") as f:
        return tomllib.load(f)


@pytest.fixture
def example():
    return load_example


@pytest.fixture(scope="module")
def one_numba_thread():
    """One numba thread for a module (use: ``pytestmark = pytest.mark.usefixtures(...)``):
    its decks hold 10^2-10^4 particles, where on a busy 2-core machine the parallel
    launches cost more than they save (results do not depend on the thread count)."""
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(before)
