"""A deck too fine for the machine is refused up front (exit 2, one line naming the body's
spacing, the particle count and the memory), nothing written; a run near the limit
still starts; lattices are built in bounded memory (src/impactsph/sizing.py, shapes.py)."""

import tomllib
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from runhelp import run_cli, write_deck

from impactsph import shapes, sizing
from impactsph.deck import DeckError, load_deck
from impactsph.setup import build_state

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _example(name: str, spacing: float) -> dict:
    deck = tomllib.loads((EXAMPLES / name).read_text())
    for body in deck["bodies"]:
        body["spacing"] = spacing
    return deck


@pytest.mark.parametrize("name, spacing, command", [
    ("sphere_plate_coarse.toml", 1.0e-7, "run"),    # 28.5 PiB lattice box before
    ("sphere_plate_coarse.toml", 2.0e-5, "check"),  # 3.76 GiB lattice box before
    ("sedov_2d.toml", 1.0e-7, "run"),               # 2D twin
    ("sod.toml", 1.0e-12, "run"),                   # 1D twin
])
def test_too_fine_a_deck_exits_2_naming_the_body(tmp_path, name, spacing, command):
    path = write_deck(tmp_path, "fine", _example(name, spacing))
    out = tmp_path / "out"
    args = ("run", path, "--out", out, "--quiet") if command == "run" else ("check", path)
    proc = run_cli(*args)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    msg = lines[0]
    assert "bodies[0].spacing" in msg and f"{spacing:g} m" in msg
    assert "particles" in msg and "memory" in msg and "Traceback" not in proc.stderr
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["fine.toml"]


def _fitting_deck() -> dict:
    # a quarter disk clipped by two symmetry planes plus a box: ~1.2e4 particles
    return {"title": "sizing", "dimension": 2, "time": {"end": 1.0e-6},
            "boundaries": [{"type": "symmetry", "axis": "x", "position": 0.0},
                           {"type": "symmetry", "axis": "y", "position": 0.0}],
            "bodies": [{"name": "disk", "material": "Al2024-T351", "spacing": 1.0e-4,
                        "shape": {"type": "sphere", "center": [0.0, 0.0], "radius": 1.0e-2}},
                       {"name": "slab", "material": "Al2024-T351", "spacing": 1.0e-4,
                        "shape": {"type": "box", "min": [0.0, 1.1e-2], "max": [5.0e-3, 1.4e-2]}}]}


def test_a_run_near_the_limit_starts_and_just_beyond_is_refused(monkeypatch):
    deck = load_deck(_fitting_deck())
    n_exact = build_state(deck)[0].n
    need = sizing.run_memory_bytes(n_exact, 2)
    monkeypatch.setenv(sizing.MEMORY_LIMIT_ENV, str(need * 1.02))
    assert build_state(deck)[0].n == n_exact  # 2 % headroom: starts
    monkeypatch.setenv(sizing.MEMORY_LIMIT_ENV, str(need * 0.98))
    with pytest.raises(DeckError, match=r"bodies\[0\]\.spacing: 0\.0001 m gives about 7\.8\d*e\+03 "
                                        r"particles in body 'disk', 9\.36e\+03 in the run"):
        build_state(deck)


@pytest.mark.parametrize("shape, planes", [
    ({"type": "sphere", "center": [0.0, 0.0, 0.0], "radius": 1.0}, ("x", "y")),
    ({"type": "sphere", "center": [0.1, 0.0, 0.3], "radius": 1.0, "inner_radius": 0.6}, ()),
    ({"type": "cylinder", "base_center": [0.0, 0.0, -0.5], "axis": [1.0, 1.0, 2.0],
      "length": 1.5, "radius": 0.4}, ("z",)),
    ({"type": "box", "min": [-0.3, -0.2, 0.0], "max": [0.7, 0.5, 0.41]}, ("x",)),
])
def test_sampled_count_matches_the_built_lattice(monkeypatch, shape, planes):
    """The estimate on a 128^3 sample (forced) against the lattice actually built."""
    deck = load_deck({"title": "count", "dimension": 3, "time": {"end": 1.0},
                      "boundaries": [{"type": "symmetry", "axis": a, "position": 0.0} for a in planes],
                      "bodies": [{"material": "ideal_gas_1.4", "spacing": 0.02, "shape": shape,
                                  "pressure": 1.0}]})
    n_exact = build_state(deck)[0].n
    monkeypatch.setattr(sizing, "EXACT_COUNT_MAX", 0)
    from impactsph.boundaries import planes_from_deck
    from impactsph.setup import _lattice_origin

    sym = planes_from_deck(deck.boundaries)
    origin = _lattice_origin(deck.bodies[0].shape, 3, sym)
    estimate = sizing.estimate_lattice_count(deck.bodies[0].shape, 3, 0.02, origin, sym)
    assert n_exact > 5_000
    assert estimate == pytest.approx(n_exact, rel=0.015)


def test_chunked_lattice_equals_the_whole_box_lattice(monkeypatch):
    deck = load_deck(_fitting_deck())
    whole = build_state(deck)[0].x.copy()
    monkeypatch.setattr(shapes, "LATTICE_CHUNK", 997)  # many chunks, not a divisor of anything
    assert np.array_equal(build_state(deck)[0].x, whole)


def test_a_thin_diagonal_body_builds_in_bounded_memory():
    """A thin rod along the cube's diagonal: 4e7 lattice points in its bounding box,
    ~2e4 inside. The whole-box lattice would take > 1 GB; the chunked one stays small."""
    rod = {"type": "cylinder", "base_center": [0.0, 0.0, 0.0], "axis": [1.0, 1.0, 1.0],
           "length": 1.0, "radius": 0.01}
    dx = 1.0 / 330.0
    tracemalloc.start()
    try:
        pts = shapes.lattice_points(load_deck({
            "title": "rod", "dimension": 3, "time": {"end": 1.0},
            "bodies": [{"material": "ideal_gas_1.4", "spacing": dx, "shape": rod, "pressure": 1.0}],
        }).bodies[0].shape, 3, dx, np.zeros(3))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    expected = np.pi * 0.01**2 * 1.0 / dx**3
    assert pts.shape[0] == pytest.approx(expected, rel=0.05)
    assert peak < 400e6  # bytes; chunks of 2^21 points


def test_a_kernel_far_too_wide_names_h_over_dx():
    """The neighbor lists grow like (h_over_dx / 1.3)^dim: at 40 the coarse sphere-plate
    deck (3,834 particles) would need ~80 GiB of lists; the key named is sph.h_over_dx."""
    deck = _example("sphere_plate_coarse.toml", 3.86e-4)
    deck.setdefault("sph", {})["h_over_dx"] = 40.0
    with pytest.raises(DeckError, match=r"sph\.h_over_dx: 40 gives about 2\.8\de\+06 neighbors per "
                                        r"particle \(about 98 at 1\.3\)"):
        build_state(load_deck(deck))
    deck["sph"]["h_over_dx"] = 2.0  # wider than usual but fits: builds
    assert build_state(load_deck(deck))[0].n > 3000
