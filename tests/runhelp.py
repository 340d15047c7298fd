"""Helpers for the end-to-end tests of the ``impactsph`` command: small decks
(as dicts, written to TOML) and running the real console script."""

from __future__ import annotations

import importlib.util
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import tomli_w

from impactsph.io import latest_checkpoint, read_checkpoint


def impactsph_command() -> list[str]:
    """The installed console script (next to this Python, else on PATH)."""
    here = Path(sys.executable).with_name("impactsph")
    if here.exists():
        return [str(here)]
    found = shutil.which("impactsph")
    if found:
        return [found]
    return [sys.executable, "-m", "impactsph.cli"]


def env(**extra) -> dict:
    """The subprocess environment: one numba thread unless ``NUMBA_NUM_THREADS``
    is given (these decks are tiny; on a busy 2-core machine two spinning
    threads cost several times the CPU).  ``NUMBA_NUM_THREADS=None`` keeps the
    machine's default."""
    e = dict(os.environ)
    e["NUMBA_NUM_THREADS"] = "1"
    for k, v in extra.items():
        if v is None:
            e.pop(k, None)
        else:
            e[k] = str(v)
    return e


def run_cli(*args, cwd=None, timeout=600, extra_env=None) -> subprocess.CompletedProcess:
    """Run ``impactsph ARGS`` to the end; returns the CompletedProcess (text)."""
    return subprocess.run(impactsph_command() + [str(a) for a in args], cwd=cwd, env=env(**(extra_env or {})),
                          capture_output=True, text=True, timeout=timeout)


def start_cli(*args, cwd=None, extra_env=None) -> subprocess.Popen:
    """Start ``impactsph ARGS`` in the background (stdout/stderr to pipes)."""
    return subprocess.Popen(impactsph_command() + [str(a) for a in args], cwd=cwd,
                            env=env(**(extra_env or {})), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def wait_for(predicate, proc: subprocess.Popen, timeout: float = 300.0, poll: float = 0.005) -> bool:
    """Poll until predicate() is true (True) or proc ended / timeout (False)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if predicate():
            return True
        if proc.poll() is not None:
            return bool(predicate())
        time.sleep(poll)
    return False


def stats_rows(run_dir: Path) -> int:
    try:
        return max(len((Path(run_dir) / "stats.csv").read_text().splitlines()) - 1, 0)
    except FileNotFoundError:
        return 0


def final_checkpoint_names(run_dir: Path) -> list[str]:
    d = Path(run_dir) / "checkpoints"
    if not d.is_dir():
        return []
    return sorted(p.name for p in d.iterdir() if p.name.startswith("checkpoint_"))


def kill(proc: subprocess.Popen, sig=signal.SIGKILL) -> None:
    if proc.poll() is None:
        proc.send_signal(sig)


# ------------------------------------------------------------------- decks
def sedov_deck(cells: int = 24, end: float = 0.05, times=(0.01, 0.03), checkpoint_every=None,
               search: str = "uniform") -> dict:
    """Quarter Sedov blast (two symmetry planes), cells x cells particles."""
    dx = 0.01
    deck = {
        "title": "Sedov small",
        "dimension": 2,
        "time": {"end": end},
        "sph": {"h_over_dx": 1.3, "density": "summation", "neighbor_search": search,
                "artificial_stress": {"epsilon": 0.0, "n": 4}},
        "output": {"times": list(times)},
        "bodies": [{"name": "gas", "material": "ideal_gas_1.4",
                    "shape": {"type": "box", "min": [0.0, 0.0], "max": [cells * dx, cells * dx]},
                    "spacing": dx, "internal_energy": 1.0e-6}],
        "regions": [{"shape": {"type": "sphere", "center": [0.0, 0.0], "radius": 0.03},
                     "total_energy": 0.07783925}],
        "boundaries": [{"type": "symmetry", "axis": "x", "position": 0.0},
                       {"type": "symmetry", "axis": "y", "position": 0.0}],
    }
    if checkpoint_every is not None:
        deck["output"]["checkpoint_every"] = checkpoint_every
    return deck


def sod_deck(left_spacing: float = 0.0025, ratio: int = 8, end: float = 0.2, times=(0.05, 0.1),
             checkpoint_every=None, search: str = "uniform") -> dict:
    """Sod tube between two walls with equal-mass particles (density ratio 8)."""
    deck = {
        "title": "Sod small",
        "dimension": 1,
        "time": {"end": end, "cfl": 0.3},
        "sph": {"kernel": "cubic_spline", "h_over_dx": 1.3, "neighbor_search": search,
                "density": "summation", "artificial_stress": {"epsilon": 0.0, "n": 4}},
        "output": {"times": list(times)},
        "bodies": [
            {"name": "left", "material": "ideal_gas_1.4", "shape": {"type": "box", "min": [-0.5], "max": [0.0]},
             "spacing": left_spacing, "density": 1.0, "pressure": 1.0},
            {"name": "right", "material": "ideal_gas_1.4", "shape": {"type": "box", "min": [0.0], "max": [0.5]},
             "spacing": left_spacing * ratio, "density": 0.125, "pressure": 0.1},
        ],
        "boundaries": [{"type": "wall", "axis": "x", "position": -0.5, "side": "positive"},
                       {"type": "wall", "axis": "x", "position": 0.5, "side": "negative"}],
    }
    if checkpoint_every is not None:
        deck["output"]["checkpoint_every"] = checkpoint_every
    return deck


def solid_deck(end: float = 2.0e-6) -> dict:
    """Al disk on an Al plate (Johnson-Cook), one symmetry plane."""
    return {
        "title": "small solid impact",
        "dimension": 2,
        "time": {"end": end},
        "sph": {"neighbor_search": "uniform"},
        "output": {"times": [0.5e-6]},
        "bodies": [
            {"name": "projectile", "material": "Al2024-T351",
             "shape": {"type": "sphere", "center": [0.0, 2.2e-3], "radius": 2.0e-3},
             "spacing": 2.5e-4, "velocity": [0.0, -3000.0]},
            {"name": "plate", "material": "Al6061-T6",
             "shape": {"type": "box", "min": [0.0, -2.0e-3], "max": [6.0e-3, 0.0]}, "spacing": 2.5e-4},
        ],
        "boundaries": [{"type": "symmetry", "axis": "x", "position": 0.0}],
    }


def jwl_deck(end: float = 2.0e-6) -> dict:
    """A small TNT square lit at a corner (programmed burn)."""
    return {
        "title": "small detonation",
        "dimension": 2,
        "time": {"end": end},
        "sph": {"neighbor_search": "uniform"},
        "output": {"times": [0.5e-6]},
        "bodies": [{"name": "charge", "material": "TNT",
                    "shape": {"type": "box", "min": [0.0, 0.0], "max": [0.01, 0.01]},
                    "spacing": 5.0e-4, "detonation": {"points": [[0.0, 0.0]], "time": 0.0}}],
        "boundaries": [{"type": "symmetry", "axis": "x", "position": 0.0}],
    }


def write_deck(directory: Path, name: str, deck: dict) -> Path:
    path = Path(directory) / f"{name}.toml"
    path.write_text(tomli_w.dumps(deck))
    return path


# ------------------------------------------------------------ comparisons
def final_state(run_dir: Path) -> tuple[dict[str, np.ndarray], dict]:
    """Arrays and attrs of the newest checkpoint of a run."""
    ck = latest_checkpoint(run_dir)
    assert ck is not None, f"no checkpoint in {run_dir}"
    return read_checkpoint(ck)


def assert_same_state(run_a: Path, run_b: Path) -> int:
    """Every checkpointed particle array of the two runs' newest checkpoints is
    bit-identical (np.array_equal, NaN-aware); returns the step."""
    a, attrs_a = final_state(run_a)
    b, attrs_b = final_state(run_b)
    assert attrs_a["step"] == attrs_b["step"]
    assert attrs_a["time"] == attrs_b["time"]
    assert attrs_a["dt_next"] == attrs_b["dt_next"]
    assert sorted(a) == sorted(b)
    differ = [k for k in a if a[k].dtype != b[k].dtype or not np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f")]
    assert not differ, f"arrays differ between {run_a} and {run_b}: {differ}"
    return int(attrs_a["step"])


def load_script(name: str):
    """``scripts/NAME.py`` as a module, registered (and reused) in sys.modules under
    NAME: the tests share the decks and measurements of the scripts that print the
    documented figures."""
    if name in sys.modules:
        return sys.modules[name]
    path = Path(__file__).resolve().parents[1] / "scripts" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module
