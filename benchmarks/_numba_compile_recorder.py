"""pytest plugin: record numba's compilations during a test run (``benchmarks/suite_compile.py``).

Loaded with ``-p _numba_compile_recorder`` (the directory of this file on PYTHONPATH), in
the controller and in every pytest-xdist worker.  numba's ``numba:compile`` event brackets
each compilation of a dispatcher (a load from numba's cache is not one); only the outermost
are kept, so a kernel's time includes the callees compiled inside it.  Each process writes
``IMPACTSPH_COMPILE_LOG/<worker>_<pid>.json`` at its end: a list of
[dispatcher, seconds, test node id] rows, the node id that of the test running when the
compilation started (a fixture's compilation counts for the test that set it up).
"""

from __future__ import annotations

import json
import os
import time

import numba.core.event as numba_event

_ROWS: list[list] = []
_TEST = {"id": "(collection)"}


class _Recorder(numba_event.Listener):
    def __init__(self):
        self.depth = 0
        self.t0 = 0.0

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
        _ROWS.append([name, time.perf_counter() - self.t0, _TEST["id"]])


def pytest_configure(config):
    numba_event.register("numba:compile", _Recorder())


def pytest_runtest_setup(item):
    _TEST["id"] = item.nodeid


def pytest_unconfigure(config):
    out = os.environ.get("IMPACTSPH_COMPILE_LOG")
    if not out:
        return
    worker = os.environ.get("PYTEST_XDIST_WORKER", "controller")
    path = os.path.join(out, f"{worker}_{os.getpid()}.json")
    with open(path + ".part", "w") as fh:
        json.dump(_ROWS, fh)
    os.replace(path + ".part", path)
