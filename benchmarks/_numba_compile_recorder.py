"""Record numba's compilations during a test run (``benchmarks/suite_compile.py``).

A pytest plugin (``-p _numba_compile_recorder``, the directory of this file on PYTHONPATH),
loaded in the controller and in every pytest-xdist worker, and, through the
``sitecustomize.py`` that suite_compile.py puts on PYTHONPATH, in every other Python process
the tests start (``impactsph run`` subprocesses, MPI ranks).  numba's ``numba:compile`` event
brackets each compilation of a dispatcher (a load from numba's cache is not one); only the
outermost are kept, so a kernel's time includes the callees compiled inside it.  Each
process writes ``IMPACTSPH_COMPILE_LOG/<worker>_<pid>.json`` at its exit: a list of
[dispatcher, seconds, test node id, start (Unix time)] rows, the node id that of the test running when the
compilation started (a fixture's compilation counts for the test that set it up; a
subprocess's, for the test that started it, marked ``subprocess of``).  A process killed by
a signal writes nothing (the SIGKILL restart tests' children).
"""

from __future__ import annotations

import atexit
import json
import os
import time

_ROWS: list[list] = []
_TEST = {"id": "(collection)"}
_ENV_TEST = "IMPACTSPH_COMPILE_TEST"
_INSTALLED = []


def _dump():
    out = os.environ.get("IMPACTSPH_COMPILE_LOG")
    if not out or not os.path.isdir(out):
        return
    if _INSTALLED == ["pytest"]:
        worker = os.environ.get("PYTEST_XDIST_WORKER", "controller")
    else:  # a process a test started (it inherits its worker's environment)
        worker = "subprocess"
    path = os.path.join(out, f"{worker}_{os.getpid()}.json")
    with open(path + ".part", "w") as fh:
        json.dump(_ROWS, fh)
    os.replace(path + ".part", path)


def install(kind: str = "subprocess") -> None:
    """Register the listener once per process and the dump at its exit."""
    if _INSTALLED:
        return
    _INSTALLED.append(kind)
    import numba.core.event as numba_event

    class _Recorder(numba_event.Listener):
        depth = 0
        t0 = 0.0

        def on_start(self, event):
            if self.depth == 0:
                self.t0 = time.perf_counter()
            self.depth += 1

        def on_end(self, event):
            self.depth -= 1
            if self.depth:
                return
            d = event.data.get("dispatcher")
            f = getattr(d, "py_func", None)
            name = f"{getattr(f, '__module__', '?')}.{getattr(f, '__qualname__', str(d))}"
            _ROWS.append([name, time.perf_counter() - self.t0, _TEST["id"],
                          time.time() - (time.perf_counter() - self.t0)])

    numba_event.register("numba:compile", _Recorder())
    if kind == "subprocess" and os.environ.get(_ENV_TEST):
        _TEST["id"] = "subprocess of " + os.environ[_ENV_TEST]
    atexit.register(_dump)


def pytest_configure(config):
    install("pytest")  # a no-op where sitecustomize installed it already
    _INSTALLED[:] = ["pytest"]
    _TEST["id"] = "(collection)"


def pytest_unconfigure(config):
    _dump()  # pytest-xdist's workers leave without running atexit


def pytest_runtest_setup(item):
    _TEST["id"] = item.nodeid
    os.environ[_ENV_TEST] = item.nodeid  # inherited by the processes the test starts
