"""What a deck will cost before anything is built: particles per body and the
run's memory, against what this machine has.

A body's lattice is the cubic lattice of its ``spacing`` clipped to its shape
and to the kept side of the symmetry planes (``setup.build_state``).  Its count
is estimated from the lattice's extent over the shape's bounding box times the
fraction of the box inside the shape (and kept), measured on a coarse
stratified sample of the box: exact for boxes, within ~1 % for spheres and
cylinders at the sample sizes below, and computed in O(sample), whatever the
spacing.  Where the lattice over the box is small, it is simply counted.

The memory model is empirical: the peak resident memory per particle of the
step-throughput benchmark at 1e6 particles (``benchmarks/step_throughput.py``,
docs/benchmarks/throughput.jsonl; 1D solid 2.37 KiB, 2D 1.2-1.5 KiB, 3D
1.9-2.0 KiB, the interpreter's ~0.2 GB excluded) with a 10 % margin, plus a
fixed base for the interpreter and the compiled kernels.
"""

from __future__ import annotations

import math
import os

import numpy as np

from .boundaries import kept_by_symmetry
from .shapes import contains, lattice_axes

BYTES_PER_PARTICLE = {1: 2.6 * 1024, 2: 1.7 * 1024, 3: 2.2 * 1024}  # [B] at h = 1.3 dx, see above
# the neighbor-list part of it: lattice neighbors within (1 + skin) 2 h at h = 1.3 dx
# (about 6 / 26 / 98 in 1D / 2D / 3D) at 8 B each (the int32 index, the row scratch);
# it grows like (h_over_dx / 1.3)^dim
LIST_BYTES_AT_1_3 = {1: 6 * 8.0, 2: 26 * 8.0, 3: 98 * 8.0}
BASE_BYTES = 0.3e9  # interpreter, numpy, numba and its compiled kernels [B]
MEMORY_LIMIT_ENV = "IMPACTSPH_MEMORY_LIMIT"  # bytes a run may use (default: the machine's)
EXACT_COUNT_MAX = 2_000_000  # lattices up to this many box points are counted, not sampled
SAMPLE_PER_AXIS = {1: 200_000, 2: 1_024, 3: 128}


def machine_memory_bytes() -> float:
    """Memory a run may use [B]: ``$IMPACTSPH_MEMORY_LIMIT`` if set, else the
    smaller of the physical memory and the control group's limit."""
    env = os.environ.get(MEMORY_LIMIT_ENV)
    if env:
        return float(env)
    total = float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    for path in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            with open(path) as f:
                text = f.read().strip()
        except OSError:
            continue
        if text.isdigit():
            total = min(total, float(text))
    return total


def bytes_per_particle(dim: int, h_over_dx: float = 1.3) -> float:
    """Estimated peak memory per particle [B] at the initial h / spacing."""
    return BYTES_PER_PARTICLE[dim] + LIST_BYTES_AT_1_3[dim] * ((h_over_dx / 1.3) ** dim - 1.0)


def run_memory_bytes(n_particles: float, dim: int, h_over_dx: float = 1.3) -> float:
    """Estimated peak memory [B] of a run of ``n_particles`` in ``dim`` D."""
    return BASE_BYTES + float(n_particles) * bytes_per_particle(dim, h_over_dx)


def estimate_lattice_count(shape, dim: int, spacing: float, origin: np.ndarray,
                           planes=()) -> float:
    """Estimated number of lattice points (``shapes.lattice_points``) inside
    ``shape`` and on the kept side of the symmetry ``planes``; a float, since it
    may exceed any integer array a machine can hold."""
    if not (spacing > 0.0 and math.isfinite(spacing)):
        return math.inf
    try:
        axes = lattice_axes(shape, dim, spacing, origin)
    except (OverflowError, ValueError):  # extent / spacing beyond any float
        return math.inf
    sizes = [k1 - k0 for k0, k1 in axes]
    box_count = math.prod(float(s) for s in sizes)
    if box_count <= EXACT_COUNT_MAX:
        coords = [origin[d] + (np.arange(k0, k1) + 0.5) * spacing for d, (k0, k1) in enumerate(axes)]
        pts = np.stack([g.ravel() for g in np.meshgrid(*coords, indexing="ij")], axis=1)
        return float(np.count_nonzero(contains(shape, pts) & kept_by_symmetry(pts, planes)))
    # stratified sample: the centres of m^dim equal sub-boxes of the lattice's box
    lo = np.array([origin[d] + k0 * spacing for d, (k0, _) in enumerate(axes)])
    hi = np.array([origin[d] + k1 * spacing for d, (_, k1) in enumerate(axes)])
    m = [min(SAMPLE_PER_AXIS[dim], s) for s in sizes]
    coords = [lo[d] + (np.arange(m[d]) + 0.5) * (hi[d] - lo[d]) / m[d] for d in range(dim)]
    pts = np.stack([g.ravel() for g in np.meshgrid(*coords, indexing="ij")], axis=1)
    inside = np.count_nonzero(contains(shape, pts) & kept_by_symmetry(pts, planes))
    return box_count * inside / pts.shape[0]


def _fmt_bytes(b: float) -> str:
    if not math.isfinite(b):
        return "beyond any machine"
    for unit, size in (("PiB", 2**50), ("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20)):
        if b >= size:
            return f"{b / size:.3g} {unit}"
    return f"{b / 1024:.3g} KiB"


def _limit_source() -> str:
    return f"${MEMORY_LIMIT_ENV}" if os.environ.get(MEMORY_LIMIT_ENV) else "this machine"


def check_deck_fits(deck, planes, body_origins) -> list[float]:
    """Raise ``DeckError`` naming the costliest body's ``spacing`` when the
    run's estimated memory exceeds ``machine_memory_bytes()``; return the
    estimated particle count of each body.

    body_origins: one lattice origin (dim,) per body, as ``build_state`` uses."""
    from .deck import DeckError

    dim = deck.dimension
    counts = [estimate_lattice_count(body.shape, dim, float(body.spacing), origin, planes)
              for body, origin in zip(deck.bodies, body_origins)]
    total = sum(counts)
    h_over_dx = float(deck.sph.h_over_dx)
    need = run_memory_bytes(total, dim, h_over_dx)
    limit = machine_memory_bytes()
    if not need <= limit and bytes_per_particle(dim, h_over_dx) > 2.0 * BYTES_PER_PARTICLE[dim]:
        lattice = LIST_BYTES_AT_1_3[dim] / 8.0
        raise DeckError(
            None, "sph.h_over_dx",
            f"{h_over_dx:g} gives about {lattice * (h_over_dx / 1.3) ** dim:.3g} neighbors per particle "
            f"(about {lattice:.0f} at 1.3), which for the run's {total:.3g} particles would need about "
            f"{_fmt_bytes(need)} of memory; {_limit_source()} has {_fmt_bytes(limit)}")
    if not need <= limit:
        ib = int(np.argmax(counts))
        body = deck.bodies[ib]
        others = f", {total:.3g} in the run" if len(counts) > 1 else ""
        raise DeckError(
            None, f"bodies[{ib}].spacing",
            f"{float(body.spacing):g} m gives about {counts[ib]:.3g} particles in body "
            f"{body.name!r}{others}, which would need about {_fmt_bytes(need)} of memory; "
            f"{_limit_source()} has {_fmt_bytes(limit)} (at most about "
            f"{max(limit - BASE_BYTES, 0.0) / bytes_per_particle(dim, h_over_dx):.3g} particles in {dim}D"
            f"{'' if h_over_dx <= 1.3 else f' at sph.h_over_dx = {h_over_dx:g}'}): use a coarser spacing")
    return counts
