#!/usr/bin/env python
"""Where the debris behind a Whipple bumper sits: its mass in radial bands about the
shot axis and their mean radial and axial speeds, for an r-z run or a 3D run whose
shot axis is the z axis (a quarter model's masses times 4 with ``--full-factor 4``).

    PYTHONPATH=src python scripts/debris_axis_profile.py RUN_DIR --times 1e-5,2e-5 \
        [--between -0.1032,-0.0016] [--full-factor 4] [--json OUT.json]

Debris: every particle with its axial coordinate strictly between the two planes
(the bumper's back face and the rear wall's front face of examples/whipple_rz.toml
by default).  Bands in mm: 0-1, 1-3, 3-6, 6-10, > 10.  For each band the mass [kg]
(full model), the mass-weighted v_r and v_z [m/s], and for the band 0-1 mm the
initial radii of its particles (where the axis material came from).  Used by
docs/ballistic_limit.md ("Is it the axis?").
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from impactsph.io.load import load_run

BANDS_MM = [(0.0, 1.0), (1.0, 3.0), (3.0, 6.0), (6.0, 10.0), (10.0, np.inf)]


def radial(x: np.ndarray, v: np.ndarray, rz: bool):
    """(r, z, v_r, v_z) about the z axis (r-z: x = r, y = z)."""
    if rz:
        return np.abs(x[:, 0]), x[:, 1], v[:, 0], v[:, 1]
    r = np.hypot(x[:, 0], x[:, 1])
    vr = (x[:, 0] * v[:, 0] + x[:, 1] * v[:, 1]) / np.maximum(r, 1e-300)
    return r, x[:, 2], vr, v[:, 2]


def profile(run_dir: str, times: list[float], lo: float, hi: float, full_factor: float) -> dict:
    run = load_run(run_dir)
    rz = run.deck.get("geometry") == "axisymmetric"
    s0 = run.snapshot_at(0.0)
    where0 = {int(k): i for i, k in enumerate(s0["id"])}
    r0_all = radial(s0["points"], s0["velocity"], rz)[0]
    out = {"run_dir": str(run_dir), "geometry": "axisymmetric" if rz else "cartesian",
           "full_factor": full_factor, "between": [lo, hi], "times": []}
    for t in times:
        s = run.snapshot_at(t)
        r, z, vr, vz = radial(s["points"], s["velocity"], rz)
        m = s["mass"] * full_factor
        deb = (z > lo) & (z < hi)
        rows = []
        for a, b in BANDS_MM:
            k = deb & (r >= a * 1e-3) & (r < b * 1e-3)
            mk = float(m[k].sum())
            row = {"band_mm": [a, b if np.isfinite(b) else None], "particles": int(k.sum()), "mass": mk,
                   "v_r": float(np.average(vr[k], weights=m[k])) if mk > 0 else None,
                   "v_z": float(np.average(vz[k], weights=m[k])) if mk > 0 else None}
            if a == 0.0:
                idx = [where0[int(i)] for i in s["id"][k]]
                row["initial_radii_mm"] = sorted(float(v) for v in np.round(r0_all[idx] * 1e3, 3))
            rows.append(row)
        out["times"].append({"time": float(run.times[run.index_at(t)]), "debris_mass": float(m[deb].sum()),
                             "bands": rows})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run_dir")
    ap.add_argument("--times", default="1e-5,2e-5")
    ap.add_argument("--between", default="-0.1032,-0.0016", help="axial range of the debris [m]")
    ap.add_argument("--full-factor", type=float, default=1.0, help="mass factor to the full body (quarter: 4)")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    lo, hi = sorted(float(v) for v in a.between.split(","))
    rep = profile(a.run_dir, [float(t) for t in a.times.split(",")], lo, hi, a.full_factor)
    for tt in rep["times"]:
        print(f"t = {tt['time'] * 1e6:.1f} us, debris {tt['debris_mass']:.3e} kg")
        for row in tt["bands"]:
            b = row["band_mm"]
            vr = "-" if row["v_r"] is None else f"{row['v_r']:.0f}"
            vz = "-" if row["v_z"] is None else f"{row['v_z']:.0f}"
            print(f"  r {b[0]:4.0f}-{'inf' if b[1] is None else f'{b[1]:.0f}':>4} mm: {row['particles']:4d} particles, "
                  f"{row['mass']:.3e} kg, v_r {vr}, v_z {vz} m/s")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(rep, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
