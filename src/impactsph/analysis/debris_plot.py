"""Annotated side views of debris clouds (the paper's Figs. 7-8): ``debris_figure``.

Split out of :mod:`impactsph.analysis.debris` (unchanged; ``debris`` re-exports
``debris_figure``).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..io.load import load_run
from .geometry import ImpactGeometry, impact_geometry


def _view_axes(geom: ImpactGeometry) -> tuple[int, int, int, float | None]:
    """(slice normal axis, horizontal axis, vertical axis, mirror position or None)
    for the side view through the symmetry plane that contains the shot line."""
    vert = int(np.argmax(np.abs(geom.normal)))
    sym = dict(geom.symmetry)
    candidates = [a for a in (1, 0, 2) if a != vert]
    # the slice plane must contain the shot line: its normal has no shot component
    cut = next((a for a in candidates if a in sym and abs(geom.shot[a]) < 1e-9),
               next(a for a in candidates if abs(geom.shot[a]) < 1e-9))
    horiz = next(a for a in (0, 1, 2) if a not in (vert, cut))
    return cut, horiz, vert, sym.get(horiz)


def _slice(snap: dict, geom: ImpactGeometry) -> dict[str, np.ndarray]:
    """Particles within one smoothing length of the view plane, mirrored across a
    symmetry plane normal to the horizontal axis (the full side view)."""
    cut, horiz, vert, mirror = _view_axes(geom)
    x = np.asarray(snap["points"], float)
    sym = dict(geom.symmetry)
    pos = sym.get(cut, float(geom.apex[cut]))
    h = np.asarray(snap["smoothing_length"], float)
    keep = np.abs(x[:, cut] - pos) <= h
    idx = np.flatnonzero(keep)
    idx = idx[np.argsort(-np.abs(x[idx, cut] - pos), kind="stable")]  # nearest on top
    hc, vc = x[idx, horiz], x[idx, vert]
    spacing = (np.asarray(snap["mass"], float) / np.asarray(snap["density"], float)) ** (1 / 3)
    out = {"h": hc, "v": vc, "idx": idx, "spacing": spacing[idx]}
    if mirror is not None:
        out = {"h": np.concatenate([hc, 2 * mirror - hc]), "v": np.concatenate([vc, vc]),
               "idx": np.concatenate([idx, idx]),
               "spacing": np.concatenate([spacing[idx], spacing[idx]])}
    return out


def _draw_overlay(ax, rep: dict, geom: ImpactGeometry, scale: float,
                  mirror: float | None) -> list[str]:
    """Measured edges, centres of mass and cones drawn on a side view (lengths
    multiplied by ``scale``); returns the numbers as short text lines."""
    cut, horiz, vert, _ = _view_axes(geom)
    n = geom.normal
    a = geom.apex
    t = geom.thickness
    for depth in (0.0, t):  # the plate's original faces
        z = (a + depth * n)[vert] * scale
        ax.axhline(z, color="0.5", lw=0.6, ls=":", zorder=4)
    c = rep.get("cloud", {})
    txt = []
    if c.get("particles"):
        ze = c["edge"]["position"][vert] * scale
        ax.axhline(ze, color="k", lw=0.8, ls="--", zorder=5)
        r = c["radial"]["extent"]
        zr = (a + c["radial"]["depth_at_extent"] * n)[vert] * scale
        x0 = a[horiz]
        lo = (2 * mirror - (x0 + r) if mirror is not None else x0 - r) * scale
        ax.annotate("", xy=(lo, zr), xytext=((x0 + r) * scale, zr),
                    arrowprops=dict(arrowstyle="<->", lw=0.8, color="k"), zorder=5)
        com = c["center_of_mass"]
        ax.plot(com[horiz] * scale, com[vert] * scale, "o", mfc="none", mec="k", ms=5, zorder=6)
        txt.append(f"edge {c['edge']['velocity_from_particles'] / 1e3:.2f} km/s, "
                   f"R {r * 1e3:.1f} mm, cloud CoM {c['center_of_mass_axial_velocity'] / 1e3:.2f} km/s")
    b = rep.get("back_spray", {})
    if b.get("particles"):
        zb = b["edge"]["position"][vert] * scale
        ax.axhline(zb, color="k", lw=0.8, ls="-.", zorder=5)
    f = rep.get("residual_fragment", {})
    if f.get("particles"):
        p = f["center_of_mass"]
        ax.plot(p[horiz] * scale, p[vert] * scale, "x", color="k", ms=6, mew=1.2, zorder=6)
        txt.append(f"fragment {f['axial_velocity'] / 1e3:.2f} km/s "
                   f"({100 * (f['mass_fraction_of_projectile'] or 0):.0f}% of projectile)")
    if geom.obliquity_deg > 0.5:
        for key in ("forward_cone", "backward_cone"):
            cone = rep.get(key, {})
            if "direction" not in cone:
                continue
            ap = np.asarray(cone["apex"])
            d = np.asarray(cone["direction"])
            length = 1.2 * np.linalg.norm(np.asarray((c if key == "forward_cone" else b)
                                                      .get("center_of_mass", ap)) - ap)
            ang = math.radians(cone["half_angle_deg"])
            # rotate d in the view plane by +/- the half-angle
            e_h, e_v = np.zeros(3), np.zeros(3)
            e_h[horiz], e_v[vert] = 1.0, 1.0
            dh, dv = d @ e_h, d @ e_v
            for sgn in (-1.0, 0.0, 1.0):
                ca, sa = math.cos(sgn * ang), math.sin(sgn * ang)
                rh, rv = ca * dh - sa * dv, sa * dh + ca * dv
                ax.plot([ap[horiz] * scale, (ap[horiz] + length * rh) * scale],
                        [ap[vert] * scale, (ap[vert] + length * rv) * scale],
                        color="k", lw=0.9 if sgn else 0.6, ls="-" if sgn else ":", zorder=5)
            txt.append(f"{key.split('_')[0]} cone {cone['half_angle_deg']:.0f} deg about "
                       f"{cone['direction_angle_deg']:.0f} deg")
    return txt


def debris_figure(run_dirs, labels=None, times=None, out="debris.png", field: str = "density",
                  reports: list[dict] | None = None, dpi: int = 150) -> Path:
    """Side views through the symmetry plane like the paper's Figs. 7-8: one row per
    run (e.g. EOS only, Johnson-Cook), one column per time (shared axis limits
    within a column), coloured by ``field`` ("density", another scalar field, or
    "material"), with the debris measurements of ``reports`` (``analyse_run``
    output, one per run; computed when None) drawn on top.  A quarter model is
    mirrored across its symmetry plane x = 0 to show the whole side view."""
    from matplotlib import colormaps
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import BoundaryNorm, ListedColormap, Normalize
    from matplotlib.figure import Figure

    from ..io.atomic import atomic_path

    run_dirs = [Path(d) for d in run_dirs]
    runs = [load_run(d) for d in run_dirs]
    labels = list(labels) if labels is not None else [d.name for d in run_dirs]
    if reports is None:
        from .debris import analyse_run

        reports = [analyse_run(r) for r in runs]
    geoms = [impact_geometry(r.deck) for r in runs]
    if times is None:
        times = [t for t in runs[0].times if t > 0]
    scale = 1e3  # mm
    panels = []  # [run][time] -> (time, slice, values)
    for run, geom in zip(runs, geoms):
        row = []
        for t in times:
            k = run.index_at(float(t))
            snap = run[k]
            sl = _slice(snap, geom)
            key = "material" if field == "material" else field
            vals = np.asarray(snap[key])[sl["idx"]]
            row.append((run.times[k], sl, vals))
        panels.append(row)
    limits = []
    for j in range(len(times)):
        h = np.concatenate([row[j][1]["h"] for row in panels]) * scale
        v = np.concatenate([row[j][1]["v"] for row in panels]) * scale
        extra = []
        for rep, geom, row in zip(reports, geoms, panels):
            vert = _view_axes(geom)[2]
            for srep in rep.get("snapshots", []):
                if abs(srep["time"] - row[j][0]) <= 1e-9 * max(row[j][0], 1e-300):
                    for grp in ("cloud", "back_spray"):
                        if srep[grp].get("particles"):
                            extra.append(srep[grp]["edge"]["position"][vert] * scale)
        v = np.concatenate([v, np.asarray(extra, float)])
        pad = 1.0
        limits.append(((float(np.percentile(h, 0.02)) - pad, float(np.percentile(h, 99.98)) + pad),
                       (float(min(np.percentile(v, 0.02), min(extra, default=np.inf))) - pad,
                        float(max(np.percentile(v, 99.98), max(extra, default=-np.inf))) + pad)))
    names: dict[int, str] = {}
    if field == "material":
        cats = np.unique(np.concatenate([p[2] for row in panels for p in row]).astype(int))
        for run in runs:  # material ids are the order of first use by the bodies
            seen: list[str] = []
            for b in (run.deck or {}).get("bodies") or []:
                if b["material"] not in seen:
                    seen.append(b["material"])
            for i, nm in enumerate(seen):
                names.setdefault(i, nm.removesuffix("-eos"))
        base = colormaps["tab10"]
        cmap = ListedColormap([base(i % 10) for i in range(len(cats))])
        norm = BoundaryNorm(np.arange(len(cats) + 1) - 0.5, len(cats))
    else:
        vals = np.concatenate([p[2] for row in panels for p in row]).astype(float)
        lo, hi = np.percentile(vals, [0.5, 99.5]) if vals.size else (0.0, 1.0)
        cmap, norm = colormaps["turbo"], Normalize(float(lo), float(hi))
    nrow, ncol = len(runs), len(times)
    panel_h = 3.0  # [in]
    widths = [float(np.clip(panel_h * (hl[1] - hl[0]) / (vl[1] - vl[0]), 2.6, 6.0))
              for hl, vl in limits]
    fig = Figure(figsize=(sum(widths) + 1.6, panel_h * nrow + 0.9), layout="constrained")
    FigureCanvasAgg(fig)
    gs = fig.add_gridspec(nrow, ncol, width_ratios=widths)
    scatters = []
    for i, (row, geom, rep, lab) in enumerate(zip(panels, geoms, reports, labels)):
        cut, horiz, vert, mirror = _view_axes(geom)
        by_time = {round(s["time"], 12): s for s in rep.get("snapshots", [])}
        for j, (tk, sl, vals) in enumerate(row):
            ax = fig.add_subplot(gs[i, j])
            hl, vl = limits[j]
            c = np.searchsorted(cats, vals.astype(int)) if field == "material" else vals
            sc = ax.scatter(sl["h"] * scale, sl["v"] * scale, c=c, s=1.0, cmap=cmap, norm=norm,
                            linewidths=0, rasterized=True, zorder=2)
            scatters.append((ax, sc, sl["spacing"] * scale))
            ax.set_xlim(*hl)
            ax.set_ylim(*vl)
            ax.set_aspect("equal", adjustable="box")
            ax.set_title(f"{lab}, t = {tk * 1e6:.3g} µs", fontsize=7)
            ax.tick_params(labelsize=6)
            ax.set_xlabel(f"{'xyz'[horiz]} [mm]", fontsize=7)
            ax.set_ylabel(f"{'xyz'[vert]} [mm]", fontsize=7)
            srep = by_time.get(round(tk, 12))
            if srep is not None:
                lines = _draw_overlay(ax, srep, geom, scale, mirror)
                ax.set_title(f"{lab}, t = {tk * 1e6:.3g} µs\n" + "\n".join(lines), fontsize=7)
    cb = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=fig.axes, shrink=0.8, aspect=30)
    if field == "material":
        cb.set_ticks(np.arange(len(cats)))
        cb.set_ticklabels([names.get(int(k), str(k)) for k in cats])
    else:
        cb.set_label(f"{field} [kg/m³]" if field == "density" else field)
    title = (runs[0].deck or {}).get("title", "")
    if title:
        fig.suptitle(title.split(",")[0] + " — " + ", ".join(labels), fontsize=9)
    fig.supxlabel("slice through the symmetry plane (one smoothing length thick); dotted: plate faces "
                  "at t = 0; dashed: cloud leading edge; dash-dot: back-spray edge; arrow: cloud "
                  "radial extent; o: cloud centre of mass; x: residual fragment", fontsize=6)
    fig.draw_without_rendering()
    for ax, sc, sp in scatters:
        width_pt = ax.get_window_extent().width / fig.dpi * 72.0
        x0, x1 = ax.get_xlim()
        sc.set_sizes((1.4 * sp * width_pt / (x1 - x0)) ** 2)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
    return out


__all__ = ["debris_figure"]
