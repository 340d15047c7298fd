"""How much of the test suite is numba's first compilation, and which kernels it is.

    python benchmarks/suite_compile.py [--cache-dir DIR] [--json OUT.json] [--top N]
        [-- PYTEST ARGS...]

Runs the default suite (``python -m pytest -q`` with the project's addopts, so in its
pytest-xdist workers) on an empty numba cache, as CI and a fresh install see it, with the
plugin ``benchmarks/_numba_compile_recorder.py`` recording every compilation in every
worker and in every Python process the tests start (through a ``sitecustomize.py`` on
PYTHONPATH).  Prints and writes (``--json``): the suite's wall time, the seconds spent in tests
(pytest's ``--durations=0``, all workers summed), the seconds of compilation among them
(outermost compilations only; a kernel's callees are inside it), the kernels by compile
time with the workers that compiled them (a kernel compiled in two workers at once is paid
twice), and the test files by the compile time first met in them.

``--cache-dir``: the numba cache to use (default: a new temporary directory, removed at the
end); a directory that is not empty measures a warm or part-warm run instead.
"""

from __future__ import annotations

import argparse
import collections
import glob
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve().parent


def _durations(text: str) -> float:
    """Sum of pytest's ``--durations=0`` lines (setup, call and teardown) [s]."""
    return sum(float(m.group(1)) for m in re.finditer(r"^([0-9.]+)s (?:call|setup|teardown) ",
                                                       text, re.M))


def summarise(log_dir: str, top: int) -> dict:
    """The recorder's per-process files -> totals, kernels and files (module docstring)."""
    per_worker = {}
    for f in sorted(glob.glob(os.path.join(log_dir, "*.json"))):
        per_worker[Path(f).stem] = json.loads(Path(f).read_text())
    kernel_s = collections.defaultdict(float)
    kernel_workers = collections.defaultdict(set)
    kernel_first = {}  # kernel -> (start, test) of its earliest compilation in any process
    file_s = collections.defaultdict(float)
    for worker, rows in per_worker.items():
        for name, sec, test, start in rows:
            kernel_s[name] += sec
            kernel_workers[name].add(worker)
            kernel_first[name] = min(kernel_first.get(name, (start, test)), (start, test))
            file_s[test.split("::")[0]] += sec
    once = {}
    for rows in per_worker.values():
        for name, sec, *_ in rows:
            once[name] = max(once.get(name, 0.0), sec)
    total = sum(kernel_s.values())
    return {
        "compile_seconds": total,
        "compilations": sum(len(r) for r in per_worker.values()),
        "processes": len(per_worker),
        "subprocess_compile_seconds": sum(r[1] for w, rows in per_worker.items()
                                          if w.startswith("subprocess") for r in rows),
        "kernels": len(kernel_s),
        "compiled_in_more_than_one_process": sorted(n for n, w in kernel_workers.items() if len(w) > 1),
        "seconds_paid_twice": total - sum(once.values()),
        "per_worker_compile_seconds": {w: sum(r[1] for r in rows) for w, rows in per_worker.items()},
        "top_kernels": [{"kernel": n, "seconds": round(s, 2), "processes": len(kernel_workers[n]),
                         "first_test": kernel_first[n][1]}
                        for n, s in sorted(kernel_s.items(), key=lambda kv: -kv[1])[:top]],
        "files": [{"file": f, "compile_seconds": round(s, 2)}
                  for f, s in sorted(file_s.items(), key=lambda kv: -kv[1])[:top]],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache-dir", default=None)
    ap.add_argument("--json", default=None)
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("pytest_args", nargs="*")
    a = ap.parse_args(argv)
    tmp = tempfile.TemporaryDirectory(prefix="suite_compile_")
    cache = a.cache_dir or os.path.join(tmp.name, "numba_cache")
    os.makedirs(cache, exist_ok=True)
    cold = not any(Path(cache).iterdir())
    log_dir = os.path.join(tmp.name, "compile_log")
    os.makedirs(log_dir)
    site = os.path.join(tmp.name, "site")  # the recorder in every Python process the tests start
    os.makedirs(site)
    Path(site, "sitecustomize.py").write_text(
        "import os\nif os.environ.get('IMPACTSPH_COMPILE_LOG'):\n"
        "    import _numba_compile_recorder\n    _numba_compile_recorder.install()\n")
    env = dict(os.environ, NUMBA_CACHE_DIR=cache, IMPACTSPH_COMPILE_LOG=log_dir)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (site, str(HERE), env.get("PYTHONPATH", ""))
                                        if p)
    # the recorder is imported by sitecustomize before pytest loads it as a plugin, so pytest
    # cannot rewrite its asserts (it has none) and would warn once per process
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "_numba_compile_recorder", "--durations=0",
           "-W", "ignore::pytest.PytestAssertRewriteWarning", *a.pytest_args]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    tail = [ln for ln in proc.stdout.splitlines() if re.search(r"\d+ (passed|failed)", ln)]
    result = {
        "command": " ".join(cmd),
        "cache": "cold (empty)" if cold else "not empty",
        "returncode": proc.returncode,
        "pytest_summary": tail[-1] if tail else None,
        "wall_seconds": round(wall, 1),
        "test_seconds": round(_durations(proc.stdout), 1),
        "cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        **summarise(log_dir, a.top),
    }
    print(f"{result['pytest_summary']}; wall {wall:.0f} s, tests {result['test_seconds']:.0f} s "
          f"(all workers), of which compilation {result['compile_seconds']:.0f} s "
          f"({result['kernels']} kernels; paid twice {result['seconds_paid_twice']:.0f} s)")
    for k in result["top_kernels"]:
        print(f"  {k['seconds']:7.1f} s  {k['processes']}  {k['kernel']}  <- {k['first_test']}")
    if a.json:
        Path(a.json).write_text(json.dumps(result, indent=1) + "\n")
    if proc.returncode:
        sys.stdout.write(proc.stdout[-3000:])
    return proc.returncode


if __name__ == "__main__":
    sys.exit(main())
