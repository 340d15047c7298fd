"""Verification of the Euler SPH solver against exact answers (VERIFICATION.md):
Sod shock tube (exact Riemann solver), 2D Sedov blast (similarity shock
radius), 2D Noh implosion (post-shock density 16, shock at t/3)."""


import numpy as np
import pytest
from conftest import load_example
from riemann import sample
from runhelp import load_script

from impactsph import Simulation

# the Sedov and Noh decks are those of scripts/gas_verification.py, which prints the
# README's figures: one definition for the figure and its test
gv = load_script("gas_verification")

SOD_LEFT = (1.0, 0.0, 1.0)
SOD_RIGHT = (0.125, 0.0, 0.1)


def sod_l1(spacing_left: float, tmp_path) -> tuple[float, float, int]:
    deck = load_example("sod.toml")
    deck["bodies"][0]["spacing"] = spacing_left
    deck["bodies"][1]["spacing"] = 8.0 * spacing_left  # equal-mass particles
    sim = Simulation.from_deck(deck, out_dir=tmp_path / f"sod_{spacing_left:g}")
    summary = sim.run(write_outputs=False)
    p = sim.particles
    x = p["velocity"][:, 0] * 0 + sim.state.x[:, 0]
    exact = sample(x, sim.state.time, SOD_LEFT, SOD_RIGHT, 1.4)
    vol = p["mass"] / p["density"]
    inner = np.abs(x) < 0.45  # away from the end walls
    l1 = float(np.sum(np.abs(p["density"] - exact[0])[inner] * vol[inner]))
    return l1, abs(summary["conservation"]["energy_relative_change"]), sim.state.n


def test_sod_l1_density_error(tmp_path):
    l1, de, n = sod_l1(0.00125, tmp_path)
    assert 440 <= n <= 460
    assert l1 <= 0.01, f"L1 density error {l1:.4f} with {n} particles"
    assert de < 1e-3


def test_sod_error_falls_with_resolution(tmp_path):
    errors = [sod_l1(dx, tmp_path)[0] for dx in (0.005, 0.0025, 0.00125)]
    assert errors[0] > errors[1] > errors[2], errors


def _radial_profile(sim):
    x = sim.state.x
    r = np.linalg.norm(x, axis=1)
    return r, sim.state.rho


def test_sedov_2d_shock_radius(tmp_path):
    sim = Simulation.from_deck(gv.sedov_deck(), out_dir=tmp_path / "sedov")
    summary = sim.run(write_outputs=False)
    r, rho = _radial_profile(sim)
    # shock position: radius of the density peak, averaged over the top particles
    top = np.argsort(rho)[-20:]
    r_shock = float(np.median(r[top]))
    assert abs(r_shock - 0.75) / 0.75 < 0.05, r_shock
    assert abs(summary["conservation"]["energy_relative_change"]) < 1e-3


def test_noh_2d(tmp_path):
    sim = Simulation.from_deck(gv.noh_deck(), out_dir=tmp_path / "noh")
    sim.run(write_outputs=False)
    t = sim.state.time
    r, rho = _radial_profile(sim)
    r_exact = t / 3.0
    post = (r > 0.3 * r_exact) & (r < 0.8 * r_exact)
    rho_post = float(np.median(rho[post]))
    assert abs(rho_post - 16.0) / 16.0 < 0.15, rho_post
    # shock radius: outermost radius where the density is above the mid value between
    # the post-shock 16 and the pre-shock 1 + t/r
    order = np.argsort(r)
    rs, rhos = r[order], rho[order]
    pre = 1.0 + t / np.maximum(rs, 1e-9)
    mid = 0.5 * (16.0 + pre)
    above = np.nonzero(rhos > mid)[0]
    r_shock = float(np.percentile(rs[above], 98))
    assert abs(r_shock - r_exact) / r_exact < 0.10, (r_shock, r_exact)


@pytest.mark.slow
def test_sedov_2d_full_resolution(tmp_path):
    sim = Simulation.from_deck(load_example("sedov_2d.toml"), out_dir=tmp_path / "sedov_full")
    summary = sim.run(write_outputs=False)
    r, rho = _radial_profile(sim)
    top = np.argsort(rho)[-40:]
    assert abs(float(np.median(r[top])) - 0.75) / 0.75 < 0.05
    assert abs(summary["conservation"]["energy_relative_change"]) < 1e-3
