"""Geometric shapes of the deck (box, sphere/disk, cylinder) and lattice filling.

Each function takes a shape model with attribute access (``shape.type`` and
its keys as in INTERFACE.md section 3) and points (N, dim) [m].
"""

from __future__ import annotations

import math

import numpy as np


def _vec(values, dim: int) -> np.ndarray:
    return np.asarray(values, dtype=float)[:dim]


def bounding_box(shape, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounds (lo (dim,), hi (dim,)) [m]."""
    if shape.type == "box":
        return _vec(shape.min, dim), _vec(shape.max, dim)
    if shape.type == "sphere":
        c = _vec(shape.center, dim)
        return c - shape.radius, c + shape.radius
    if shape.type == "cylinder":
        base = _vec(shape.base_center, 3)
        axis = _vec(shape.axis, 3)
        axis = axis / np.linalg.norm(axis)
        top = base + shape.length * axis
        # radial extent along each coordinate: R sqrt(1 - a_k^2)
        ext = shape.radius * np.sqrt(np.clip(1.0 - axis**2, 0.0, 1.0))
        lo = np.minimum(base, top) - ext
        hi = np.maximum(base, top) + ext
        return lo, hi
    raise ValueError(f"unknown shape type {shape.type!r}")


def contains(shape, points: np.ndarray, tol: float = 0.0) -> np.ndarray:
    """Mask (N,) of points inside the shape, shrunk by ``tol`` [m] (tol > 0
    tests the interior only, so touching shapes do not count as overlap)."""
    dim = points.shape[1]
    if shape.type == "box":
        lo, hi = _vec(shape.min, dim), _vec(shape.max, dim)
        return np.all((points > lo + tol) & (points < hi - tol), axis=1)
    if shape.type == "sphere":
        c = _vec(shape.center, dim)
        r = np.linalg.norm(points - c, axis=1)
        inner = getattr(shape, "inner_radius", 0.0) or 0.0
        mask = r < shape.radius - tol
        if inner > 0.0:
            mask &= r >= inner + tol
        return mask
    if shape.type == "cylinder":
        base = _vec(shape.base_center, 3)
        axis = _vec(shape.axis, 3)
        axis = axis / np.linalg.norm(axis)
        rel = points - base
        t = rel @ axis
        radial = np.linalg.norm(rel - np.outer(t, axis), axis=1)
        inner = getattr(shape, "inner_radius", 0.0) or 0.0
        mask = (t > tol) & (t < shape.length - tol) & (radial < shape.radius - tol)
        if inner > 0.0:
            mask &= radial >= inner + tol
        return mask
    raise ValueError(f"unknown shape type {shape.type!r}")


LATTICE_CHUNK = 1 << 21  # lattice points tested at a time (bounded memory)


def lattice_axes(shape, dim: int, spacing: float, origin: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges [k0, k1) per axis of the lattice origin + (k + 1/2) spacing
    that covers the shape's bounding box (one layer beyond it on each side)."""
    lo, hi = bounding_box(shape, dim)
    out = []
    for d in range(dim):
        k0 = math.floor((lo[d] - origin[d]) / spacing) - 1
        k1 = math.ceil((hi[d] - origin[d]) / spacing) + 1
        out.append((k0, k1))
    return out


def lattice_points(shape, dim: int, spacing: float, origin: np.ndarray, keep=None) -> np.ndarray:
    """Points of the cubic lattice origin + (k + 1/2) spacing that fall inside
    the shape (and where ``keep(points) -> mask`` holds, if given): (M, dim) [m].
    ``origin`` (dim,) fixes the lattice phase (a symmetry plane position, or the
    shape's lower bound).

    The lattice over the bounding box is visited in chunks of ``LATTICE_CHUNK``
    points in C order, so memory is bounded by the chunk and the kept points,
    not by the box; the points come out in the same (C) order."""
    axes = lattice_axes(shape, dim, spacing, origin)
    sizes = tuple(k1 - k0 for k0, k1 in axes)
    k0 = np.array([a for a, _ in axes], dtype=np.int64)
    total = math.prod(sizes)
    parts = []
    for start in range(0, total, LATTICE_CHUNK):
        flat = np.arange(start, min(start + LATTICE_CHUNK, total), dtype=np.int64)
        idx = np.stack(np.unravel_index(flat, sizes), axis=1)
        pts = origin[:dim] + (idx + k0 + 0.5) * spacing
        mask = contains(shape, pts)
        if keep is not None:
            mask &= keep(pts)
        parts.append(pts[mask])
    if not parts:
        return np.zeros((0, dim))
    return np.concatenate(parts)
