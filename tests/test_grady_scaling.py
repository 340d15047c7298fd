"""Grady-Kipp fragment size against strain rate, on a coarse twin of
scripts/grady_rate_scaling.py (docs/verification/grady_rate_scaling.json).

A basalt bar (library ``basalt`` + ``failure = {type = "grady_kipp"}``, Benz & Asphaug's
m = 8.5) is stretched uniformly, v = eps_dot x at t = 0, free ends, until the damage
has saturated; the intact fragments away from the ends are counted.

Known answer (the Weibull-flaw model, Grady & Kipp 1980; Melosh, Ryan & Asphaug 1992):
cracks nucleating at n(eps) = k eps^m per unit length whose relieved zones grow at a
fixed speed give a fragmentation time t_f ~ (k eps_dot^m c)^(-1/(m+1)) in 1D, so the
fragment size s ~ c t_f ~ eps_dot^(-m/(m+1)) = eps_dot^(-0.895) for m = 8.5; Grady's
(1982) energy balance, which needs a fracture energy the model does not have, gives
-2/3. The recorded sweep (2 decades, 3 seeds, dx = 25 um) measures the slope
quoted in docs/fragment_experiment.md.

The band: the coarse twin's slope must lie in [-1.05, -0.75]. Its half-width 0.15
covers the seed scatter of a two-point fit over one decade with about 20-200
fragments per rate (the scatter of ln s is about 1/sqrt(N), i.e. <= 0.25 at the
lowest rate: <= 0.11 on a slope over ln 10 = 2.3; measured -0.82 .. -0.90 over seeds
1-4) and the coarse resolution (5+ particles per fragment at the highest rate). It
fails for a size independent of the rate (slope 0), for a size set by the particle
spacing, and for Grady's -2/3 (outside by 0.08); -1 (a fixed failure strain: s ~ c
eps_f / eps_dot) is inside, which the fragmentation-strain test below separates.
"""

import math
from pathlib import Path

import numpy as np
import pytest
from runhelp import load_script

ROOT = Path(__file__).resolve().parents[1]
grs = load_script("grady_rate_scaling")

RATES = (30.0, 300.0)
COARSE = dict(dim=1, length=0.15, spacing=1.0e-4, seed=1)


@pytest.fixture(scope="module")
def coarse_runs():
    return {r: grs.run_stretch(r, **COARSE) for r in RATES}


def test_fragment_size_falls_with_strain_rate_at_the_weibull_slope(coarse_runs):
    runs = [coarse_runs[r] for r in RATES]
    for x in runs:
        assert x["saturated"] and x["failed_count_settled"], x  # no change in the last 20-25 %
        assert x["fragments_counted"] >= 15, x
    assert runs[-1]["mean_particles"] >= 5.0  # above the resolution floor
    sizes = [x["mean_size"] for x in runs]
    assert sizes[0] > sizes[1]
    slope, _ = grs.fit_slope(RATES, sizes)
    m = grs.WEIBULL_M
    assert -m / (m + 1) == pytest.approx(-0.895, abs=1e-3)
    assert -1.05 <= slope <= -0.75, slope


def test_fragmentation_strain_rises_with_rate(coarse_runs):
    """The strain at which half of the finally failed particles have failed grows with the
    rate as eps_dot^(1/(m+1)) = eps_dot^0.105 in the 1D model (a rate-independent
    failure strain would give 0, a fixed failure time 1). Band [0.03, 0.3]: the
    particle's own failure time h / (n c_g) adds a strain eps_dot h / c_g that at this
    coarse dx is ~3 % of the fragmentation strain at 30/s and ~20 % at 300/s (+0.07 on
    the slope); the seed scatter is a few hundredths."""
    runs = [coarse_runs[r] for r in RATES]
    slope = math.log(runs[1]["strain_at_half"] / runs[0]["strain_at_half"]) / math.log(RATES[1] / RATES[0])
    assert 0.03 <= slope <= 0.3, slope


def test_fragment_size_is_resolution_independent(coarse_runs):
    """At 300/s the mean size at dx = 100 um and 50 um agrees within 15 % (the damage
    grows over one particle, R_s = h, so a size set by the particles would halve).
    Measured: within 2 % without Benz & Asphaug's cap D <= n_active / n_flaws, 11 %
    with it (a finer bar gives each particle more flaws, so the cap binds differently)."""
    fine = grs.run_stretch(300.0, **{**COARSE, "spacing": 5.0e-5, "length": 0.05})
    coarse = coarse_runs[300.0]
    assert fine["mean_particles"] == pytest.approx(2 * coarse["mean_particles"], rel=0.2)
    assert fine["mean_size"] == pytest.approx(coarse["mean_size"], rel=0.15)
    assert np.isfinite(fine["mass_weighted_size"])
