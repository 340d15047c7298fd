"""benchmarks/step_throughput.py at a tiny size: the JSON line has the
INTERFACE.md section 6 fields with sane values, and the solid case is
actually plastic (so the benchmark times the physics it claims to)."""

from __future__ import annotations

import io
import json
import math
import sys
from contextlib import redirect_stdout
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import step_throughput  # noqa: E402

REQUIRED = ("case", "n", "dim", "steps", "particle_steps_per_second", "neighbors_per_particle",
            "rate_evaluations_per_step", "seconds_neighbors", "seconds_physics", "seconds_total",
            "peak_rss_bytes", "bytes_per_particle", "threads", "search")


def run(*argv) -> dict:
    buf = io.StringIO()
    with redirect_stdout(buf):
        assert step_throughput.main(list(argv)) == 0
    lines = buf.getvalue().strip().splitlines()
    assert len(lines) == 1
    return json.loads(lines[0])


@pytest.mark.parametrize("case,dim,density,corrected", [("solid", 2, "continuity", False),
                                                         ("hydro", 3, "summation", False),
                                                         ("hydro", 2, "summation", True)])
def test_step_throughput_json_line(case, dim, density, corrected):
    extra = ["--corrected-kernel"] if corrected else []
    out = run("--case", case, "--dim", str(dim), "--n", "400", "--steps", "3", "--warmup", "1",
              "--density", density, "--search", "uniform", *extra)
    for key in REQUIRED:
        assert key in out, key
    assert out["case"] == case and out["dim"] == dim and out["steps"] == 3
    side = round(400 ** (1.0 / dim))
    assert abs(out["n"] - side**dim) <= side ** (dim - 1)
    # counted calls of the neighbor-sum kernels in the timed steps: one rate sum per
    # step, one more for summation density, one more for the B^-1 kernel correction
    summation = density == "summation"
    assert out["neighbor_sums_per_step"] == {"compute_rates": 1.0,
                                             "summation_density": 1.0 if summation else 0.0,
                                             "kernel_gradient_correction": 1.0 if corrected else 0.0}
    assert out["rate_evaluations_per_step"] == 1 + summation + corrected
    assert out["corrected_kernel_gradient"] is corrected
    # pairs inside the support, r < 2 h = 2.6 dx: pi 2.6^2 = 21 (2D), 4/3 pi 2.6^3 = 74 (3D)
    # in the bulk, fewer at the free surfaces of a tiny block
    bulk = math.pi * 2.6**2 if dim == 2 else 4.0 / 3.0 * math.pi * 2.6**3
    assert 0.6 * bulk < out["interacting_neighbors_per_particle"] <= 1.02 * bulk
    assert out["interacting_neighbors_per_particle"] < out["neighbors_per_particle"]  # the skin
    assert out["particle_steps_per_second"] == pytest.approx(out["n"] * 3 / out["seconds_total"])
    assert 0.0 <= out["seconds_neighbors"] + out["seconds_physics"] <= out["seconds_total"]
    assert out["peak_rss_bytes"] > 1e7
    if case == "solid":
        assert out["max_plastic_strain"] > 1e-3  # 300 m/s on a wall: plastic at once
