#!/usr/bin/env python
"""A thick copper tube flung outwards, in r-z against a 1D Lagrangian reference (issue 15).

    python scripts/tube_rz.py [--per-radius 10,20,40] [--planar] [--end 20e-6]
                              [--results docs/verification/tube_rz.json]

The problem: an infinitely long tube (inner radius R / 2, outer R = 3.81 mm, the Taylor
bar's radius), OFHC copper with the library's Mie-Gruneisen EOS and a constant yield
stress (von Mises, Y = 300 MPa, G = 47.7 GPa), at rest and stress-free at its reference
density, given v_r = V0 r / R (V0 = 200 m/s). It expands in plane strain (eps_zz = 0), its
hoop tension decelerates it, it yields in hoop stretching and rings elastically about its
new radius. It tests the r-z solid terms away from the axis where the hoop stress carries
the flow, as in the foot of a Taylor bar and the radial flow of an impact.

The reference is a 1D Lagrangian finite-difference solution in r (staggered: node
velocities, zone stresses; Wilkins 1964, Methods Comput. Phys. 3, 211): zone strain rates
eps_rr = du / dr, eps_tt = (u_a + u_b) / (r_a + r_b), the zone's work per unit length
pi sigma_rr (r_a + r_b)(u_b - u_a) + pi sigma_tt (r_b - r_a)(u_a + u_b), the node forces its
derivatives (so energy is conserved to round-off in the semi-discrete system), a
von Neumann-Richtmyer and linear viscosity in compression, radial return. 800 zones
through the wall by default; the recorded runs use 400, whose growth of the outer
radius at 20 us is within 0.3 % of 200 zones' and of 800 zones' (0.809 mm).

The r-z runs: the wall's rectangle R / 2 <= r <= R, 0 <= z <= 6 dx between two mirror
walls (z = 0 and z = 6 dx), so every column is the same infinite tube. ``--planar`` adds
the planar x-y quarter annulus (plane strain; symmetry planes x = 0 and y = 0) at the same
spacing: the same continuum problem, with the hoop stretching carried by pairs.
Measured: the outer radius (the largest r of a particle + dx / 2 and the 1D outer node)
at ``--frames`` times. Writes the figures and the command to ``--results``.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import solid_verification as sv  # noqa: E402

R_OUT = 3.81e-3
R_IN = 0.5 * R_OUT
V0 = 200.0
# OFHC-Cu of the library (src/impactsph/materials/library.toml) with a constant yield
RHO0, C0, S_HUG, GAMMA0 = 8930.0, 3940.0, 1.489, 2.02
G_SHEAR, YIELD = 47.7e9, 3.0e8
MATERIAL = {"base": "OFHC-Cu",
            "strength": {"type": "von_mises", "shear_modulus": G_SHEAR, "yield_stress": YIELD}}


def mie_gruneisen(rho: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(p [Pa], c^2 [m^2/s^2]) of the library's Mie-Gruneisen form
    (src/impactsph/eos/mie_gruneisen.py; no pole is reached here)."""
    k0 = RHO0 * C0 * C0
    eta = 1.0 - RHO0 / rho
    x = 1.0 - S_HUG * eta
    comp = eta >= 0.0
    ph = np.where(comp, k0 * eta / (x * x), k0 * eta)
    dph = np.where(comp, k0 * (1.0 + S_HUG * eta) / (x * x * x), k0)
    p = ph * (1.0 - 0.5 * GAMMA0 * eta) + GAMMA0 * RHO0 * e
    dp = dph * (1.0 - 0.5 * GAMMA0 * eta) - 0.5 * GAMMA0 * ph
    c2 = dp * RHO0 / (rho * rho) + p / (rho * rho) * GAMMA0 * RHO0
    return p, c2


def reference_1d(t_end: float, zones: int = 800, frames: int = 5, cfl: float = 0.3,
                 c_quad: float = 2.0, c_lin: float = 0.25, r_in: float = R_IN) -> list[dict]:
    """The 1D Lagrangian plane-strain tube (module docstring): a list of ``frames`` rows
    (t [s], outer radius [m], inner radius [m], kinetic energy and total energy per unit
    length [J/m], the mass-weighted mean plastic strain) at t_end k / frames."""
    r = np.linspace(r_in, R_OUT, zones + 1)
    u = V0 * r / R_OUT  # node velocities, staggered half a step back in the loop below
    zmass = RHO0 * math.pi * (r[1:] ** 2 - r[:-1] ** 2)
    nmass = np.zeros(zones + 1)
    nmass[:-1] += 0.5 * zmass
    nmass[1:] += 0.5 * zmass
    e = np.zeros(zones)
    S = np.zeros((zones, 3))  # rr, tt, zz deviator
    ep = np.zeros(zones)
    rho = np.full(zones, RHO0)
    t = 0.0
    rows = []
    targets = [t_end * (k + 1) / frames for k in range(frames)]
    first = True
    while targets:
        p, c2 = mie_gruneisen(rho, e)
        dr = r[1:] - r[:-1]
        du = u[1:] - u[:-1]
        q = np.where(du < 0.0, rho * (c_quad * du) ** 2 + c_lin * rho * np.sqrt(c2 + 4 * G_SHEAR / (3 * rho)) * -du, 0.0)
        cl = np.sqrt(c2 + 4.0 * G_SHEAR / (3.0 * rho))
        dt = cfl * float(np.min(dr / (cl + np.abs(du))))
        dt = min(dt, targets[0] - t)
        sig_rr = S[:, 0] - p - q
        sig_tt = S[:, 1] - p - q
        ra, rb = r[:-1], r[1:]
        fa = math.pi * (sig_rr * (ra + rb) - sig_tt * (rb - ra))
        fb = math.pi * (-sig_rr * (ra + rb) - sig_tt * (rb - ra))
        force = np.zeros(zones + 1)
        force[:-1] += fa
        force[1:] += fb
        # leapfrog: u at the half step (the first one a half kick)
        u = u + (0.5 if first else 1.0) * dt * force / nmass
        if r_in == 0.0:
            u[0] = 0.0  # the axis
        first = False
        r_new = r + dt * u
        ra_n, rb_n = r_new[:-1], r_new[1:]
        rm_a, rm_b = 0.5 * (ra + ra_n), 0.5 * (rb + rb_n)
        du = u[1:] - u[:-1]
        err = du / (rm_b - rm_a)
        ett = (u[:-1] + u[1:]) / (rm_a + rm_b)
        vol_rate = err + ett
        # work on the zone per unit length [W/m] at the mid-step geometry
        work = math.pi * (sig_rr * (rm_a + rm_b) * du + sig_tt * (rm_b - rm_a) * (u[:-1] + u[1:]))
        e = e + dt * work / zmass
        rho = zmass / (math.pi * (rb_n ** 2 - ra_n ** 2))
        tr = vol_rate / 3.0
        S[:, 0] += dt * 2.0 * G_SHEAR * (err - tr)
        S[:, 1] += dt * 2.0 * G_SHEAR * (ett - tr)
        S[:, 2] += dt * 2.0 * G_SHEAR * (0.0 - tr)
        J = np.sqrt(1.5 * np.sum(S * S, axis=1))
        over = J > YIELD
        f = np.where(over, YIELD / np.maximum(J, 1e-300), 1.0)
        ep += np.where(over, (J - YIELD) / (3.0 * G_SHEAR), 0.0)
        S *= f[:, None]
        r = r_new
        t += dt
        if t >= targets[0] * (1.0 - 1e-12):
            ke = 0.5 * float(np.sum(nmass * u * u))
            rows.append({"time": t, "outer_radius": float(r[-1]), "inner_radius": float(r[0]),
                         "kinetic_energy": ke, "total_energy": ke + float(np.sum(zmass * e)),
                         "mean_plastic_strain": float(np.sum(zmass * ep) / np.sum(zmass))})
            targets.pop(0)
    return rows


def decks(per_radius: int, t_end: float, r_in: float = R_IN, alpha: float = 1.0,
          beta: float = 2.0, switch: str = "none") -> dict[str, dict]:
    """The r-z slab and the planar quarter annulus (built from the full quarter disk,
    the hole removed in :func:`sph_run`) at spacing R / per_radius."""
    dx = R_OUT / per_radius
    H = 6 * dx
    common = {"time": {"end": t_end, "cfl": 0.3},
              "sph": {"kernel": "cubic_spline", "h_over_dx": 1.3, "neighbor_search": "amr",
                      "viscosity": {"alpha": alpha, "beta": beta, "switch": switch},
                      "artificial_stress": {"epsilon": 0.0, "n": 4}},
              "output": {"every": t_end}, "materials": {"cu": copy.deepcopy(MATERIAL)}}
    rz = copy.deepcopy(common)
    rz.update(title="tube r-z", dimension=2, geometry="axisymmetric")
    rz["bodies"] = [{"name": "tube", "material": "cu", "spacing": dx, "velocity": [0.0, 0.0],
                     "shape": {"type": "box", "min": [r_in, 0.0], "max": [R_OUT, H]}}]
    rz["boundaries"] = [{"type": "wall", "axis": "y", "position": 0.0},
                        {"type": "wall", "axis": "y", "position": H, "side": "negative"}]
    xy = copy.deepcopy(common)
    xy.update(title="tube x-y", dimension=2)
    xy["bodies"] = [{"name": "tube", "material": "cu", "spacing": dx, "velocity": [0.0, 0.0],
                     "shape": {"type": "sphere", "center": [0.0, 0.0], "radius": R_OUT}}]
    xy["boundaries"] = [{"type": "symmetry", "axis": "x", "position": 0.0},
                        {"type": "symmetry", "axis": "y", "position": 0.0}]
    return {"rz": rz, "xy": xy}


def sph_run(deck: dict, kind: str, spacing: float, frames: int, r_in: float = R_IN) -> dict:
    """Run one SPH twin from v_r = V0 r / R; the outer radius at ``frames`` times."""
    from impactsph import Simulation

    sim = Simulation.from_deck(deck)
    s = sim.state
    if kind == "xy":  # the quarter annulus: drop the particles of the hole
        s.permute(np.nonzero(np.hypot(s.x[:, 0], s.x[:, 1]) >= r_in)[0])
        s.arrays["v"][:] = V0 * s.x / R_OUT
    else:
        s.arrays["v"][:, 0] = V0 * s.x[:, 0] / R_OUT
        s.arrays["v"][:, 1] = 0.0
    t_end = float(deck["time"]["end"])
    t0 = time.perf_counter()
    rows = []
    for k in range(1, frames + 1):
        sv._run_to(sim, t_end * k / frames)
        s = sim.state
        r = s.x[:, 0] if kind == "rz" else np.hypot(s.x[:, 0], s.x[:, 1])
        rows.append({"time": s.time, "outer_radius": float(r.max() + 0.5 * spacing),
                     "inner_radius": float(r.min() - 0.5 * spacing) if r_in > 0 else 0.0,
                     "mean_plastic_strain": float(np.sum(s.mass * s.plastic_strain) / np.sum(s.mass))})
    return {"particles": int(s.n), "steps": int(s.step), "wall_s": time.perf_counter() - t0,
            "frames": rows}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-radius", default="10,20,40")
    ap.add_argument("--planar", action="store_true", help="also the planar x-y quarter annulus")
    ap.add_argument("--end", type=float, default=20e-6)
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--zones", type=int, default=800)
    ap.add_argument("--inner", type=float, default=0.5, help="inner radius / R (0: a solid cylinder)")
    ap.add_argument("--alpha", type=float, default=1.0, help="the SPH runs' viscosity alpha (beta = 2 alpha)")
    ap.add_argument("--switch", default="none", help="sph.viscosity.switch of the SPH runs (none, balsara)")
    ap.add_argument("--results", type=Path, default=None)
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    r_in = a.inner * R_OUT
    ref = reference_1d(a.end, a.zones, a.frames, r_in=r_in)
    ref_half = reference_1d(a.end, a.zones // 2, a.frames, r_in=r_in)
    out = {"command": "python scripts/tube_rz.py " + " ".join(argv if argv is not None else sys.argv[1:]),
           "machine": platform.processor() or platform.machine(),
           "reference_1d": {"zones": a.zones, "frames": ref, "wall_s": time.perf_counter() - t0,
                            "outer_radius_at_half_the_zones": [f["outer_radius"] for f in ref_half]},
           "runs": {}}
    print(f"1D reference ({a.zones} zones): outer radius "
          + ", ".join(f"{f['outer_radius'] * 1e3:.4f}" for f in ref) + " mm; "
          f"{a.zones // 2} zones: " + ", ".join(f"{f['outer_radius'] * 1e3:.4f}" for f in ref_half))
    for n in (int(v) for v in a.per_radius.split(",")):
        spacing = R_OUT / n
        for kind, deck in decks(n, a.end, r_in, a.alpha, 2.0 * a.alpha, a.switch).items():
            if kind == "xy" and not a.planar:
                continue
            run = sph_run(deck, kind, spacing, a.frames, r_in)
            for f, g in zip(run["frames"], ref):
                f["outer_growth_over_reference"] = ((f["outer_radius"] - R_OUT) / (g["outer_radius"] - R_OUT))
            out["runs"][f"{kind}_{n}"] = run
            print(f"{kind} {n} per radius ({run['particles']} particles, {run['steps']} steps, "
                  f"{run['wall_s']:.1f} s): outer radius "
                  + ", ".join(f"{f['outer_radius'] * 1e3:.4f}" for f in run["frames"])
                  + " mm; growth / reference "
                  + ", ".join(f"{f['outer_growth_over_reference']:.3f}" for f in run["frames"]), flush=True)
    if a.results is not None:
        a.results.parent.mkdir(parents=True, exist_ok=True)
        tmp = a.results.with_suffix(".tmp")
        tmp.write_text(json.dumps(out, indent=1) + "\n")
        tmp.replace(a.results)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
