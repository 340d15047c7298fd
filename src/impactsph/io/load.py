"""Read a run directory back: ``impactsph.load_run(RUN_DIR)`` (INTERFACE.md section 5).

>>> run = load_run("runs/sphere_on_plate")       # doctest: +SKIP
>>> run.times                                     # [s], from snapshots.pvd
>>> snap = run.snapshot_at(4.0e-6)                # nearest snapshot
>>> snap["density"], snap["points"]               # (N,), (N, 3)
>>> run.stats["time"], run.summary["status"]
"""

from __future__ import annotations

import bisect
import mmap
import os
import re
import tomllib
import warnings
import xml.etree.ElementTree as ET
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from .stats import read_stats
from .summary import read_summary
from .vtk import PVD_NAME, SNAPSHOT_DIR, VTK_TO_NUMPY, read_pvd, step_of_snapshot

_CELL_ARRAYS = ("connectivity", "offsets", "types", "faces", "faceoffsets")


# --------------------------------------------------------------------------- files


class _NotRawAppended(Exception):
    """The file is valid VTK XML but not raw-appended: let meshio read it."""


def _read_raw_appended(path: Path) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]] | None:
    """Fast path for raw-appended .vtu (ours, and ParaView's uncompressed ones).

    Returns (point arrays incl. "points", field data) or None when the file
    uses another encoding (the caller then falls back to meshio).
    """
    with open(path, "rb") as f:
        if os.fstat(f.fileno()).st_size == 0:
            raise OSError(f"{path}: empty file")
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as mm:
            tag = mm.find(b"<AppendedData")
            if tag < 0:
                return None
            tag_end = mm.find(b">", tag)
            if b'encoding="raw"' not in mm[tag:tag_end]:
                return None
            start = mm.find(b"_", tag_end) + 1
            root = ET.fromstring(mm[:tag] + b"</VTKFile>")
            if root.get("type") != "UnstructuredGrid" or "compressor" in root.attrib:
                return None
            header_dtype = VTK_TO_NUMPY[root.get("header_type", "UInt32")]
            order = "<" if root.get("byte_order", "LittleEndian") == "LittleEndian" else ">"
            header_dtype = header_dtype.newbyteorder(order)

            def read(da: ET.Element) -> np.ndarray:
                if da.get("format") != "appended":
                    raise _NotRawAppended
                off = start + int(da.get("offset"))
                nbytes = int(np.frombuffer(mm, header_dtype, 1, off)[0])
                dtype = VTK_TO_NUMPY[da.get("type")].newbyteorder(order)
                a = np.frombuffer(mm, dtype, nbytes // dtype.itemsize, off + header_dtype.itemsize)
                a = a.astype(dtype.newbyteorder("="), copy=True)
                ncomp = int(da.get("NumberOfComponents", "1") or 1)
                return a.reshape(-1, ncomp) if ncomp != 1 else a

            try:
                grid = root.find("UnstructuredGrid")
                pieces = grid.findall("Piece")
                field = {da.get("Name"): read(da) for da in grid.findall("FieldData/DataArray")}
                per_piece = []
                for piece in pieces:
                    d = {da.get("Name"): read(da) for da in piece.findall("PointData/DataArray")}
                    pts = piece.find("Points/DataArray")
                    n = int(piece.get("NumberOfPoints"))
                    d["points"] = read(pts) if pts is not None else np.zeros((n, 3))
                    if d["points"].shape != (n, 3):
                        raise OSError(
                            f"{path}: points have shape {d['points'].shape}, expected ({n}, 3)"
                        )
                    per_piece.append(d)
            except _NotRawAppended:
                return None
    return _concat(per_piece, path), field


def _read_with_meshio(path: Path) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    import meshio

    mesh = meshio.read(path)
    out = {name: np.asarray(a) for name, a in (mesh.point_data or {}).items()}
    out["points"] = np.asarray(mesh.points, dtype=np.float64)
    return out, {k: np.asarray(v) for k, v in (mesh.field_data or {}).items()}


def _concat(pieces: list[dict[str, np.ndarray]], where: Path) -> dict[str, np.ndarray]:
    if not pieces:
        raise OSError(f"{where}: no pieces")
    if len(pieces) == 1:
        return pieces[0]
    names = list(pieces[0])
    for p in pieces[1:]:
        if set(p) != set(names):
            raise OSError(f"{where}: pieces carry different fields: {sorted(names)} vs {sorted(p)}")
    return {name: np.concatenate([p[name] for p in pieces]) for name in names}


def _read_vtu(path: Path) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    got = _read_raw_appended(path)
    return got if got is not None else _read_with_meshio(path)


def read_snapshot(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Point fields of one .vtu or .pvtu (pieces concatenated in file order), plus "points" (N, 3).

    Multi-component fields are (N, k) (``velocity`` (N, 3), ``deviatoric_stress``
    (N, 6)); scalars (N,). Dtypes are as written (``id`` int64, ``material`` int32).
    Particle order across MPI pieces is rank order; sort by ``id`` to compare
    with a serial run.
    """
    path = Path(path)
    if path.suffix == ".pvtu":
        root = ET.parse(path).getroot()
        sources = [p.get("Source") for p in root.iter("Piece")]
        pieces = [_read_vtu(path.parent / s)[0] for s in sources]
        return _concat(pieces, path)
    return _read_vtu(path)[0]


def snapshot_time(path: str | os.PathLike) -> float | None:
    """The FieldData ``TimeValue`` [s] stored in a .vtu, or None."""
    path = Path(path)
    if path.suffix == ".pvtu":
        root = ET.parse(path).getroot()
        src = [p.get("Source") for p in root.iter("Piece")]
        if not src:
            return None
        path = path.parent / src[0]
    _, field = _read_vtu(path)
    tv = field.get("TimeValue")
    return float(np.ravel(tv)[0]) if tv is not None and np.size(tv) else None


# --------------------------------------------------------------------------- run


class RunData:
    """Snapshots, stats and summary of one run directory (read lazily).

    times: [s] per snapshot, ascending (from ``snapshots.pvd``).
    files: absolute Paths of the snapshot files (.vtu or .pvtu).
    ``run[k]`` -> dict field -> ndarray plus "points" (N, 3), read from disk on
    each access (fresh arrays, nothing cached); negative k allowed.
    """

    def __init__(self, run_dir: str | os.PathLike):
        self.run_dir = Path(run_dir)
        if not self.run_dir.is_dir():
            raise FileNotFoundError(f"run directory not found: {self.run_dir}")
        pvd = self.run_dir / PVD_NAME
        if pvd.exists():
            entries = read_pvd(pvd)
            entries = [(t, (pvd.parent / f).resolve()) for t, f in entries]
        else:  # no collection (e.g. killed before the first one): scan snapshots/
            entries = self._scan()
        entries.sort(key=lambda e: e[0])
        self.times: list[float] = [float(t) for t, _ in entries]
        self.files: list[Path] = [f for _, f in entries]

    def _scan(self) -> list[tuple[float, Path]]:
        d = self.run_dir / SNAPSHOT_DIR
        if not d.is_dir():
            return []
        files = sorted(
            (step_of_snapshot(p.name), p.resolve())
            for p in d.iterdir()
            if step_of_snapshot(p.name) is not None
        )
        out = []
        for _, p in files:
            try:
                t = snapshot_time(p)
            except (OSError, ValueError, ET.ParseError) as exc:
                warnings.warn(f"skipping unreadable snapshot {p}: {exc}", stacklevel=3)
                continue
            out.append((float("nan") if t is None else t, p))
        return out

    def __len__(self) -> int:
        return len(self.files)

    def __getitem__(self, k: int) -> dict[str, np.ndarray]:
        n = len(self.files)
        if not isinstance(k, (int, np.integer)):
            raise TypeError(f"snapshot index must be an int, not {type(k).__name__}")
        if not -n <= k < n:
            raise IndexError(f"snapshot {k} out of range: the run has {n}")
        return read_snapshot(self.files[int(k) % n])

    def __iter__(self):
        for k in range(len(self)):
            yield self[k]

    def index_at(self, time: float) -> int:
        """Index of the snapshot nearest in time to ``time`` [s] (the earlier one on a tie)."""
        if not self.times:
            raise IndexError(f"{self.run_dir}: no snapshots")
        i = bisect.bisect_left(self.times, time)
        if i == 0:
            return 0
        if i == len(self.times):
            return len(self.times) - 1
        return i if self.times[i] - time < time - self.times[i - 1] else i - 1

    def snapshot_at(self, time: float) -> dict[str, np.ndarray]:
        """The snapshot nearest in time to ``time`` [s]."""
        return self[self.index_at(time)]

    def step_of(self, k: int) -> int | None:
        """Step number in snapshot k's file name (``step_NNNNNNN``), or None."""
        m = re.match(r"step_(\d+)", self.files[k].name)
        return int(m.group(1)) if m else None

    @cached_property
    def summary(self) -> dict[str, Any] | None:
        """summary.json as a dict, or None."""
        return read_summary(self.run_dir / "summary.json")

    @cached_property
    def stats(self) -> dict[str, np.ndarray] | None:
        """stats.csv as column -> array, or None."""
        return read_stats(self.run_dir / "stats.csv")

    @cached_property
    def deck(self) -> dict[str, Any] | None:
        """deck.resolved.toml as a dict, or None."""
        p = self.run_dir / "deck.resolved.toml"
        try:
            with open(p, "rb") as f:
                return tomllib.load(f)
        except (FileNotFoundError, tomllib.TOMLDecodeError):
            return None

    def __repr__(self) -> str:
        span = f"{self.times[0]:.4g}..{self.times[-1]:.4g} s" if self.times else "empty"
        return f"RunData({str(self.run_dir)!r}, {len(self)} snapshots, {span})"


def load_run(run_dir: str | os.PathLike) -> RunData:
    """Open a run directory: snapshots (times, fields), ``.stats``, ``.summary``, ``.deck``."""
    return RunData(run_dir)


def load_run_for_analysis(run_dir: str | os.PathLike | RunData) -> RunData:
    """A run (directory or RunData) that has snapshots and its resolved deck, as the
    analyses (``debris``, ``fragments``) need; FileNotFoundError naming what is missing."""
    run = run_dir if isinstance(run_dir, RunData) else load_run(run_dir)
    if len(run) == 0:
        raise FileNotFoundError(f"{run.run_dir}: no snapshots")
    if run.deck is None:
        raise FileNotFoundError(f"{run.run_dir}: no deck.resolved.toml")
    return run
