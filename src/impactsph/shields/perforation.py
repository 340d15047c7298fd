"""Rear-wall perforation of a run (``impactsph perforation RUN_DIR --rear-wall NAME``).

Perforation in NASA's sense (Christiansen 1993; NASA/TM-2009-214785 sec. 4):
a through-thickness hole in the rear wall, or material detached from its
back face (spall).  Decided from the run's LAST snapshot, by two tests whose
thresholds are lengths and masses of the wall, not particle counts, so the
verdict of a given physical state does not change with the spacing (see
docs/perforation.md and tests/test_perforation.py: the same synthetic walls
at two spacings).

The wall frame (from ``deck.resolved.toml``): the rear-wall body's shape, a
``box`` (its thinnest axis is the normal) or a ``cylinder`` (its axis);
the normal n points away from the threat (the moving bodies' initial
centres), the front and back faces are x . n = front, back (t_w = back -
front); the wall's footprint is the shape's extent in the plane across n.

Hole rules (``PerforationOptions.hole_rule``, ``--hole-rule``): "failed" (the
default) counts failed wall particles (damage 1) as open; "moved" lets failed
wall particles still inside the wall's original slab (within one wall spacing
of its faces) cover too, so that a hole is where the wall material has moved
away (a plug that failed in place is not a hole; one pushed out is).

The wall's pieces: the connected pieces of the rear wall's intact particles
(damage < ``damage_threshold`` = 1) under the linking rule of
analysis/fragments.py (|x_i - x_j| < kappa (h_i + h_j) / 2; symmetry planes
mirrored as there), the largest first (the main fragment).  Intact wall =
every piece except the detached spall (test 2): the main fragment and the
pieces still in the wall's place (a 2D planar wall cut by a hole is two
pieces, both intact wall).  Only rear-wall particles count: projectile or
bumper debris lying on the wall neither plugs a hole nor links to it.

1. Hole.  The footprint is sampled on a grid of cells of side
   ``sample_spacings`` x s (s = the wall's deck spacing; 0.5 s) in the wall
   plane.  A cell is covered when the projection across n of some intact
   particle (mirror images across symmetry planes, and across the axis of an
   r-z run, included) lies within r_c = ``cover_spacings`` x s (1 s) of its
   centre; a lattice of spacing s covers every cell, stretched up to 2x (2D)
   or 1.41x (3D) it still does, so only a gap of about 2 r_c or wider through
   the whole thickness leaves cells uncovered.  Uncovered cells are joined
   into connected regions; a region is a hole when it reaches the core of
   the footprint: farther than ``edge_fraction`` (0.1) x the footprint's
   smallest width from its free outer edge (edge pull-in of a bulged wall is
   not a hole; the symmetry planes and the r-z axis are not edges).  The hole
   area A is the cells' area (r-z: rings 2 pi r dr; full model: times 2 per
   symmetry plane); its diameter is that of the circle of area A (3D, r-z;
   in 2D planar the width A per unit depth) plus 2 (r_c - s/2): the uncovered
   region ends r_c short of the first remaining particle, whose own cell
   reaches s/2 beyond its centre, so a cleanly punched hole is measured to
   within a spacing.
2. Detached spall.  The pieces other than the main fragment whose centre of
   mass lies behind the original back face (x . n > back) are detached spall; their full-model mass is
   ``detached_spall_mass``.  It perforates when it is at least
   ``spall_fraction`` (0.1) x m_ref, m_ref = rho_w pi t_w^3 / 4 (a disk of
   the wall's thickness as diameter, full revolution in r-z) or rho_w t_w^2
   per unit depth in 2D planar.  Failed particles (damage >= 1) behind the
   back face are reported (``failed_mass_behind_back_face``) but do not
   decide: failed material through the thickness is already a hole by test 1.

``max_back_face_deflection`` [m]: max over the intact wall of x . n + s/2 -
back (0 for the undeformed wall; the s/2 is the particle's own half cell).

Units SI; masses for the full model (the planar symmetry factor applied; r-z
masses are the full revolution already).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.fragments import find_fragments, kernel_kappa
from ..analysis.geometry import _pad3, _plate_faces, _shape_center
from ..io.load import RunData, load_run_for_analysis

AXES = {"x": 0, "y": 1, "z": 2}
#: how failed wall particles count in the hole test (PerforationOptions.hole_rule)
HOLE_RULES = ("failed", "moved")


@dataclass
class PerforationOptions:
    """Thresholds of the criterion (module docstring); lengths in wall spacings s
    only where they measure the sampling itself."""

    cover_spacings: float = 1.0  # r_c / s: a cell is covered by a particle this close
    sample_spacings: float = 0.5  # cell side / s
    edge_fraction: float = 0.1  # the footprint's outer band ignored, x its smallest width
    spall_fraction: float = 0.1  # spall threshold / m_ref
    damage_threshold: float = 1.0  # failed: damage >= this
    #: "failed": failed wall particles never cover a hole cell; "moved": failed wall
    #: particles still inside the wall's original slab (within one wall spacing of
    #: its faces) cover, so a hole is where the wall material has moved away
    hole_rule: str = "failed"

    def __post_init__(self):
        if self.hole_rule not in HOLE_RULES:
            raise ValueError(f"hole rule {self.hole_rule!r}: one of {', '.join(HOLE_RULES)}")


@dataclass
class WallFrame:
    """Where the rear wall is (SI): normal n (3,) away from the threat, faces
    x . n = front, back, in-plane unit vectors (dim - 1 of them, (3,) each)."""

    body: int
    name: str
    dim: int
    axisymmetric: bool
    normal: np.ndarray
    front: float
    back: float
    axes: list[np.ndarray]
    shape: dict
    spacing: float
    density: float
    planes: list[tuple[int, float, str]] = field(default_factory=list)  # in-plane mirrors

    @property
    def thickness(self) -> float:
        return self.back - self.front

    def to_json(self) -> dict:
        return {"body": self.name, "normal": [float(t) for t in self.normal],
                "front_face": self.front, "back_face": self.back, "thickness": self.thickness,
                "spacing": self.spacing, "density": self.density}


def _body_index(deck: dict, name: str) -> int:
    names = [b.get("name", f"body{i}") for i, b in enumerate(deck.get("bodies") or [])]
    if name not in names:
        raise KeyError(f"no body named {name!r}; bodies: {', '.join(names)}")
    return names.index(name)


def _threat_point(deck: dict, wall: int) -> np.ndarray:
    """Where the threat comes from: the mean initial centre of the moving bodies
    (else of every other body)."""
    bodies = deck["bodies"]
    others = [i for i in range(len(bodies)) if i != wall]
    moving = [i for i in others if np.any(np.asarray(bodies[i].get("velocity") or [0.0]) != 0.0)]
    pick = moving or others
    if not pick:
        raise ValueError("the rear wall is the only body: no side to tell the threat from")
    return np.mean([_shape_center(bodies[i]["shape"]) for i in pick], axis=0)


def wall_frame(deck: dict, name: str) -> WallFrame:
    """The frame of the rear-wall body ``name`` of a resolved deck dict."""
    ib = _body_index(deck, name)
    body = deck["bodies"][ib]
    dim = int(deck.get("dimension", 3))
    if dim < 2:
        raise ValueError("perforation needs a 2D or 3D deck (a wall with a plane)")
    rz = deck.get("geometry", "cartesian") == "axisymmetric"
    shape = dict(body["shape"])
    n, front, back = _plate_faces(shape, _threat_point(deck, ib))
    if shape["type"] == "box":
        k = int(np.argmax(np.abs(n)))
        axes = [np.eye(3)[j] for j in range(dim) if j != k]
    else:  # cylinder (3D): two in-plane vectors, global axes where the axis is one
        k = int(np.argmax(np.abs(n)))
        if abs(abs(n[k]) - 1.0) < 1e-12:
            axes = [np.eye(3)[j] for j in range(3) if j != k]
        else:
            e1 = np.cross(n, np.eye(3)[int(np.argmin(np.abs(n)))])
            e1 /= np.linalg.norm(e1)
            axes = [e1, np.cross(n, e1)]
    planes = []
    for b in deck.get("boundaries") or []:
        if b.get("type") == "symmetry" and abs(n[AXES[b["axis"]]]) < 1e-12:
            planes.append((AXES[b["axis"]], float(b.get("position", 0.0)),
                           b.get("side", "positive")))
    if rz:
        planes.append((0, 0.0, "positive"))  # the axis r = 0
    mat = (deck.get("materials") or {}).get(body["material"], {})
    return WallFrame(body=ib, name=name, dim=dim, axisymmetric=rz, normal=n, front=float(front),
                     back=float(back), axes=axes, shape=shape, spacing=float(body["spacing"]),
                     density=float(mat.get("density", 0.0)), planes=planes)


def _reflections(x3: np.ndarray, planes: list[tuple[int, float, str]]) -> np.ndarray:
    """x3 (N, 3) and its images under every subset of the mirror planes (2^p N, 3)."""
    out = [x3]
    for axis, pos, _side in planes:
        more = []
        for y in out:
            z = y.copy()
            z[:, axis] = 2.0 * pos - z[:, axis]
            more.append(z)
        out += more
    return np.concatenate(out)


def _kept(p3: np.ndarray, planes) -> np.ndarray:
    ok = np.ones(p3.shape[0], bool)
    for axis, pos, side in planes:
        sgn = 1.0 if side == "positive" else -1.0
        ok &= sgn * (p3[:, axis] - pos) >= 0.0
    return ok


def _inside_footprint(p3: np.ndarray, frame: WallFrame) -> np.ndarray:
    s = frame.shape
    if s["type"] == "box":
        lo, hi = _pad3(s["min"]), _pad3(s["max"])
        ok = np.ones(p3.shape[0], bool)
        for e in frame.axes:
            j = int(np.argmax(np.abs(e)))
            ok &= (p3[:, j] >= lo[j]) & (p3[:, j] <= hi[j])
        return ok
    axis = _pad3(s["axis"]) / np.linalg.norm(_pad3(s["axis"]))
    d = p3 - _pad3(s["base_center"])
    r = np.linalg.norm(d - (d @ axis)[:, None] * axis, axis=1)
    return (r <= float(s["radius"])) & (r >= float(s.get("inner_radius", 0.0)))


def _footprint_box(frame: WallFrame) -> tuple[np.ndarray, np.ndarray, float]:
    """In-plane bounding range (lo, hi) (dim - 1,) of the full footprint and its
    smallest full width [m]."""
    s = frame.shape
    if s["type"] == "box":
        lo3, hi3 = _pad3(s["min"]), _pad3(s["max"])
        lo = np.array([min(lo3 @ e, hi3 @ e) for e in frame.axes])
        hi = np.array([max(lo3 @ e, hi3 @ e) for e in frame.axes])
        width = float(np.min(hi - lo))
        if frame.axisymmetric:  # a disk of radius max r
            width = 2.0 * float(hi[0])
        return lo, hi, width
    c = _pad3(s["base_center"])
    r = float(s["radius"])
    cu = np.array([c @ e for e in frame.axes])
    return cu - r, cu + r, 2.0 * r


def analyse_snapshot(snap: dict, deck: dict, rear_wall: str,
                     options: PerforationOptions | None = None) -> dict[str, Any]:
    """Perforation verdict (JSON-ready) of one snapshot of a run of ``deck``
    (resolved deck dict) for its body ``rear_wall`` (module docstring)."""
    from scipy import ndimage
    from scipy.spatial import cKDTree

    opt = options or PerforationOptions()
    fr_ = wall_frame(deck, rear_wall)
    dim, n, s = fr_.dim, fr_.normal, fr_.spacing
    for key in ("points", "smoothing_length", "mass", "body"):
        if key not in snap:
            raise KeyError(f"snapshot has no field {key!r}")
    sel = np.asarray(snap["body"]) == fr_.body
    x3 = np.asarray(snap["points"], float)[sel]
    x3 = np.concatenate([x3, np.zeros((x3.shape[0], 3 - x3.shape[1]))], axis=1)
    h = np.asarray(snap["smoothing_length"], float)[sel]
    m = np.asarray(snap["mass"], float)[sel]
    v = np.asarray(snap.get("velocity", np.zeros((sel.size, 3))), float)[sel]
    dmg = np.asarray(snap["damage"], float)[sel] if "damage" in snap else np.zeros(x3.shape[0])
    failed = dmg >= opt.damage_threshold
    planar = [(a, p) for a, p, _ in fr_.planes] if not fr_.axisymmetric else []
    sym = 2 ** len(planar)
    kappa = kernel_kappa(deck)
    # the wall's intact pieces; the largest is the main fragment
    ok = np.flatnonzero(~failed)
    if ok.size:
        frag = find_fragments(x3[ok, :dim], h[ok], m[ok], v[ok], kappa=kappa, planes=planar)
        spall_k = [k for k in range(1, frag.count) if float(frag.center[k] @ n) > fr_.back]
        spall_mass = float(sum(frag.mass[k] for k in spall_k))
        main = ok[~np.isin(frag.labels, spall_k)]
        n_pieces = frag.count
    else:
        main = ok
        spall_k, spall_mass, n_pieces = [], 0.0, 0
    depth = x3 @ n
    failed_behind = float(m[failed & (depth > fr_.back)].sum()) * sym
    deflection = max(0.0, float(depth[main].max()) + 0.5 * s - fr_.back) if main.size else None
    # 1. hole: the footprint grid, cells covered by the intact wall's projections
    step = opt.sample_spacings * s
    r_c = opt.cover_spacings * s
    lo, hi, width = _footprint_box(fr_)
    axes_c = [lo[j] - step + step * (0.5 + np.arange(int(math.ceil((hi[j] - lo[j]) / step)) + 2))
              for j in range(dim - 1)]
    grid = np.meshgrid(*axes_c, indexing="ij")
    shape = grid[0].shape
    u = np.stack([g.ravel() for g in grid], axis=1)  # (C, dim - 1) in-plane coordinates
    mid = 0.5 * (fr_.front + fr_.back)
    p3 = mid * n + sum(u[:, j, None] * fr_.axes[j] for j in range(dim - 1))
    kept = _kept(p3, fr_.planes)
    inside = _inside_footprint(p3, fr_) & kept
    outside = kept & ~inside  # beyond the free outer edge (mirror sides are not edges)
    covered = np.zeros(u.shape[0], bool)
    cover = main
    if opt.hole_rule == "moved":  # failed wall material still in the wall's slab covers too
        in_slab = failed & (depth >= fr_.front - s) & (depth <= fr_.back + s)
        cover = np.union1d(main, np.flatnonzero(in_slab))
    if cover.size:
        imgs = _reflections(x3[cover], fr_.planes)
        pu = np.stack([imgs @ e for e in fr_.axes], axis=1)
        dist, _ = cKDTree(pu).query(u[inside], distance_upper_bound=r_c * (1 + 1e-9))
        covered[np.flatnonzero(inside)] = np.isfinite(dist)
    open_ = inside & ~covered
    edge_dist = ndimage.distance_transform_edt(~outside.reshape(shape), sampling=step).ravel()
    core = edge_dist > opt.edge_fraction * width
    lab, nlab = ndimage.label(open_.reshape(shape), structure=np.ones((3,) * (dim - 1)))
    lab = lab.ravel()
    hole_labels = np.unique(lab[open_ & core])
    hole_labels = hole_labels[hole_labels > 0]
    in_hole = np.isin(lab, hole_labels) & open_
    if fr_.axisymmetric:
        weight = 2.0 * math.pi * np.abs(u[:, 0]) * step
    else:
        weight = np.full(u.shape[0], step ** (dim - 1))
    area = float(weight[in_hole].sum()) * (1 if fr_.axisymmetric else sym)
    edge_area = float(weight[open_ & ~in_hole].sum()) * (1 if fr_.axisymmetric else sym)
    if area > 0.0:
        d_eq = area if (dim == 2 and not fr_.axisymmetric) else 2.0 * math.sqrt(area / math.pi)
        hole_diameter = d_eq + 2.0 * (r_c - 0.5 * s)
    else:
        hole_diameter = 0.0
    # 2. spall threshold
    t = fr_.thickness
    m_ref = fr_.density * (t * t if (dim == 2 and not fr_.axisymmetric) else math.pi * t**3 / 4)
    spall_min = opt.spall_fraction * m_ref
    by_hole = area > 0.0
    by_spall = spall_mass >= spall_min and spall_mass > 0.0
    reasons = []
    if by_hole:
        reasons.append(f"through-thickness hole in the rear wall, diameter {hole_diameter:.4g} m")
    if by_spall:
        reasons.append(f"spall detached from the back face, {spall_mass:.4g} kg "
                       f">= {spall_min:.4g} kg")
    if not reasons:
        reasons.append(f"no through-thickness hole; detached spall {spall_mass:.4g} kg "
                       f"< {spall_min:.4g} kg")
    return {
        "perforated": bool(by_hole or by_spall),
        "reason": "; ".join(reasons),
        "hole_diameter": float(hole_diameter),
        "max_back_face_deflection": deflection,
        "detached_spall_mass": spall_mass,
        "by_hole": bool(by_hole),
        "by_spall": bool(by_spall),
        "hole_area": area,
        "holes": int(hole_labels.size),
        "edge_uncovered_area": edge_area,
        "spall_threshold_mass": spall_min,
        "reference_mass": m_ref,
        "spall_pieces": len(spall_k),
        "wall_pieces": int(n_pieces),
        "intact_wall_mass": float(m[main].sum()) * sym,
        "failed_mass_behind_back_face": failed_behind,
        "symmetry_factor": 1 if fr_.axisymmetric else sym,
        "wall": fr_.to_json(),
        "criterion": ("hole: a region of the wall plane (cells of "
                      f"{opt.sample_spacings:g} s) with no intact wall particle (not spall) "
                      f"projected within {opt.cover_spacings:g} s, reaching farther than "
                      f"{opt.edge_fraction:g} x the footprint width from its free edge; spall: "
                      "intact wall pieces other than the main one behind the back face, >= "
                      f"{opt.spall_fraction:g} x rho_w pi t_w^3 / 4 (2D: rho_w t_w^2)"),
        "options": asdict(opt),
    }


def analyse_run(run_dir: str | os.PathLike | RunData, rear_wall: str,
                options: PerforationOptions | None = None) -> dict[str, Any]:
    """Perforation verdict of the LAST snapshot of a run directory (JSON-ready)."""
    run = load_run_for_analysis(run_dir)
    rep = analyse_snapshot(run[-1], run.deck, rear_wall, options)
    status = (run.summary or {}).get("status")
    return {**rep, "time": float(run.times[-1]), "run_dir": str(run.run_dir),
            "snapshot": str(run.files[-1]), "run_status": status}


def write_report(report: dict, path: str | os.PathLike) -> Path:
    from ..io.atomic import atomic_write_text

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(report, indent=1) + "\n")
    return path


__all__ = ["PerforationOptions", "WallFrame", "analyse_run", "analyse_snapshot", "wall_frame",
           "write_report"]
