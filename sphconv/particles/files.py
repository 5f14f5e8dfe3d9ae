"""User particle sets: positions (and optionally volumes) read from CSV, Parquet or NPZ.

Contract
--------
:func:`load_particles` reads one file and validates it; a scene's ``layout = { file =
"..." }`` or ``{ files = [...] }`` runs on such files (:mod:`sphconv.config.particle_files`
reads that part of the study file; :func:`case_particles` builds a case's particles).

Formats, by the file's suffix:

* ``.csv``: a header line naming the columns, then one particle per line, comma
  separated; lines starting with ``#`` are comments.
* ``.parquet`` (or ``.pq``): the same columns (needs pyarrow).
* ``.npz``: arrays of the same names, or one array ``x`` of shape (N, d) holding every
  coordinate (then no ``y``, ``z``).

Columns: ``x`` (required), ``y`` (2D and 3D), ``z`` (3D): the coordinates, whose count
is the set's dimension; ``volume`` (optional): each particle's volume.  Other columns
are ignored (a simulation's dump may hold velocities, densities ...), except a name
close to one of these (``volumes``, ``X``: a typo), which is refused.

Validation (each failure a ValueError naming the file, the particle and what to do):
every value a finite real number; at least :data:`MIN_PARTICLES` and at most
``sphconv.limits.MAX_PARTICLES`` particles; the dimension the caller asks for; no two
particles at the same position (the two indices named, counted from 0 in the file's
order); volumes positive; every particle inside the ``domain`` when one is given
(closed box).

Order: in 1D the particles are returned sorted by x (the 1D engine needs increasing
positions), the volumes alongside; in 2D and 3D in the file's order.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

from sphconv.limits import MAX_PARTICLES
from sphconv.particles.registry import Layout
from sphconv.particles.volumes import voronoi_volumes
from sphconv.util import did_you_mean

__all__ = ["load_particles", "MIN_PARTICLES", "SUFFIXES", "FILE_LAYOUT", "file_sha256",
           "default_volumes", "mean_spacing", "resolve", "add_root", "ROOTS_ENV",
           "case_particles", "case_count", "file_entry"]

#: Fewest particles a file may hold (a degree-2 correction in 2D needs 6 neighbours).
MIN_PARTICLES = 8
#: Suffix -> format.
SUFFIXES = {".csv": "csv", ".parquet": "parquet", ".pq": "parquet", ".npz": "npz"}
#: The ``layout`` column of a case run on particle files.
FILE_LAYOUT = "file"
#: Folders (os.pathsep-separated) a case's relative file path is looked up in: the study
#: files' folders, set by :func:`add_root`, inherited by worker processes.
ROOTS_ENV = "SPHCONV_PARTICLE_ROOTS"
_COORDS = ("x", "y", "z")
_KNOWN = (*_COORDS, "volume")


# ------------------------------------------------------------------ reading


def _fmt_of(path: Path) -> str:
    fmt = SUFFIXES.get(path.suffix.lower())
    if fmt is None:
        raise ValueError(f"{path}: unknown particle file format {path.suffix or '(none)'!r}; "
                         f"use {', '.join(SUFFIXES)}")
    return fmt


def _pick(names, path) -> tuple[list[str], bool]:
    """(the coordinate columns, whether there is a volume column) of the names a file
    holds; ValueError for a missing x, a gap (y without x ...) or a near-miss name."""
    for n in names:
        if n not in _KNOWN and did_you_mean(n, _KNOWN):
            raise ValueError(f"{path}: column {n!r} is not one sphconv reads"
                             f"{did_you_mean(n, _KNOWN)}; the columns are x, y, z, volume")
    coords = [c for c in _COORDS if c in names]
    if coords != list(_COORDS[:len(coords)]) or not coords:
        raise ValueError(f"{path}: the coordinates must be columns x (1D), x, y (2D) or x, y, "
                         f"z (3D); the file has {', '.join(map(str, names)) or 'no columns'}")
    return coords, "volume" in names


def _real(arr, path, what) -> np.ndarray:
    arr = np.asarray(arr)
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"{path}: {what} must hold real numbers; got dtype {arr.dtype}")
    return np.asarray(arr, dtype=np.float64)


def _read_csv(path: Path):
    with open(path, encoding="utf-8") as fh:
        header = None
        for line in fh:
            if line.strip() and not line.lstrip().startswith("#"):
                header = [h.strip() for h in line.split(",")]
                break
        if header is None:
            raise ValueError(f"{path}: the file is empty (it needs a header line such as "
                             "'x,y,volume' and one line per particle)")
        coords, has_vol = _pick(header, path)
        want = coords + (["volume"] if has_vol else [])
        cols = [header.index(c) for c in want]
        try:
            data = np.loadtxt(fh, delimiter=",", comments="#", usecols=cols, ndmin=2,
                              dtype=np.float64)
        except ValueError as e:
            raise ValueError(f"{path}: cannot read the values (each line needs "
                             f"{len(header)} comma-separated numbers): {e}") from None
    return data[:, :len(coords)], (data[:, len(coords)] if has_vol else None)


def _read_parquet(path: Path):
    try:
        import pyarrow.parquet as pq
    except ImportError:
        raise ValueError(f"{path}: reading Parquet needs pyarrow (pip install pyarrow), or "
                         "save the particles as CSV or NPZ") from None
    try:
        table = pq.read_table(path)
    except Exception as e:
        raise ValueError(f"{path}: cannot read as Parquet: {e}") from None
    coords, has_vol = _pick(table.column_names, path)
    x = np.column_stack([_real(table.column(c).to_numpy(), path, f"column {c}")
                         for c in coords])
    vol = _real(table.column("volume").to_numpy(), path, "column volume") if has_vol else None
    return x, vol


def _read_npz(path: Path):
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as e:
        raise ValueError(f"{path}: cannot read as NPZ: {e}") from None
    x = arrays.get("x")
    if x is not None and np.ndim(x) == 2:
        if "y" in arrays or "z" in arrays:
            raise ValueError(f"{path}: x of shape {np.shape(x)} holds every coordinate; drop "
                             "the arrays y and z (or give x, y, z each of shape (N,))")
        for n in arrays:
            if n not in _KNOWN and did_you_mean(n, _KNOWN):
                _pick([n], path)
        coords = _real(x, path, "x")
    else:
        names, has_vol = _pick(list(arrays), path)
        cols = [_real(arrays[c], path, c) for c in names]
        if any(c.ndim != 1 for c in cols) or len({c.size for c in cols}) > 1:
            raise ValueError(f"{path}: the arrays {', '.join(names)} must each have shape (N,) "
                             f"with the same N; got shapes {[c.shape for c in cols]}")
        coords = np.column_stack(cols)
    vol = arrays.get("volume")
    if vol is not None:
        vol = _real(vol, path, "volume")
        if vol.ndim != 1:
            raise ValueError(f"{path}: volume must have shape (N,); got {vol.shape}")
    if coords.ndim != 2 or not 1 <= coords.shape[1] <= 3:
        raise ValueError(f"{path}: x must have shape (N,) or (N, d) with d = 1, 2 or 3; got "
                         f"{coords.shape}")
    return coords, vol


_READERS = {"csv": _read_csv, "parquet": _read_parquet, "npz": _read_npz}


# ------------------------------------------------------------------ validation


def _first(mask) -> int:
    return int(np.flatnonzero(mask)[0])


def _validate(path, x, vol, dim, domain):
    """The checks of the module docstring, on x (N, d) and vol (N,) or None."""
    n, d = x.shape
    if dim is not None and d != dim:
        raise ValueError(f"{path}: the particles have {d} coordinate{'s' * (d > 1)} "
                         f"({', '.join(_COORDS[:d])}) but the scene has dim = {dim}")
    if n < MIN_PARTICLES:
        raise ValueError(f"{path}: {n} particles; a particle set needs at least "
                         f"{MIN_PARTICLES}")
    if n > MAX_PARTICLES:
        raise ValueError(f"{path}: {n:,} particles, more than the {MAX_PARTICLES:,} allowed "
                         "(sphconv.limits.MAX_PARTICLES)")
    bad = ~np.isfinite(x).all(axis=1)
    if bad.any():
        i = _first(bad)
        raise ValueError(f"{path}: particle {i} (counting from 0) has a non-finite "
                         f"coordinate {x[i].tolist()}")
    if vol is not None:
        if vol.shape != (n,):
            raise ValueError(f"{path}: {vol.size} volumes for {n} particles")
        bad = ~(np.isfinite(vol) & (vol > 0))
        if bad.any():
            i = _first(bad)
            raise ValueError(f"{path}: particle {i} has volume {float(vol[i])!r}; volumes must be "
                             "positive and finite")
    order = np.lexsort(x.T[::-1])  # by x, then y, then z
    same = (x[order[1:]] == x[order[:-1]]).all(axis=1)
    if same.any():
        k = _first(same)
        i, j = sorted((int(order[k]), int(order[k + 1])))
        raise ValueError(f"{path}: particles {i} and {j} (counting from 0) are at the same "
                         f"position {x[i].tolist()}; remove one")
    if domain is not None:
        lo, hi = (np.atleast_1d(np.asarray(v, dtype=np.float64)) for v in domain)
        out = (x < lo) | (x > hi)
        if out.any():
            i = _first(out.any(axis=1))
            k = _first(out[i])
            raise ValueError(f"{path}: particle {i} at {x[i].tolist()} is outside the domain "
                             f"on axis {k} ([{lo[k]!r}, {hi[k]!r}]); widen the scene's "
                             "domain, or leave it out (it is then the particles' bounding box)")
    return order


def load_particles(path: str | os.PathLike, dim: int | None = None,
                   domain: tuple | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """Read and validate a particle file (the module docstring gives formats and checks).

    Parameters
    ----------
    path : str or path
        A ``.csv``, ``.parquet``/``.pq`` or ``.npz`` file.
    dim : {1, 2, 3}, optional
        The dimension the set must have (default: whatever the file holds).
    domain : (lo, hi), optional
        A box the particles must lie in: numbers in 1D, sequences of d numbers otherwise.

    Returns
    -------
    x : ndarray of float64
        (N,) in 1D, sorted increasing; (N, d) in 2D and 3D, C-contiguous, file order.
    volume : ndarray of float64 (N,) or None
        The file's volumes (aligned with ``x``), or None when it has none (a scene then
        applies its volume rule: :func:`default_volumes`).

    Raises
    ------
    ValueError
        Naming the file and what is wrong.
    """
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{p}: no such particle file")
    x, vol = _READERS[_fmt_of(p)](p)
    x = np.ascontiguousarray(x, dtype=np.float64)
    order = _validate(p, x, vol, dim, domain)
    if x.shape[1] == 1:
        x, vol = np.ascontiguousarray(x[order, 0]), (None if vol is None else vol[order])
    return x, (None if vol is None else np.ascontiguousarray(vol, dtype=np.float64))


def file_sha256(path) -> str:
    """16 hex digits of the SHA-256 of the file's bytes (its identity in a case's key)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()[:16]


def box_volume(lo, hi) -> float:
    """The volume of the box: the product of its side lengths, axis 0 first."""
    out = 1.0
    for a, b in zip(np.atleast_1d(lo), np.atleast_1d(hi)):
        out = out * (float(b) - float(a))
    return out


def mean_spacing(n: int, lo, hi) -> float:
    """``(box volume / n)^(1/d)``: the spacing of n particles filling the box evenly
    (``sqrt`` in 2D, a correctly rounded IEEE operation)."""
    d = np.atleast_1d(lo).size
    v = box_volume(lo, hi) / n
    return v if d == 1 else math.sqrt(v) if d == 2 else float(v ** (1.0 / 3.0))


def default_volumes(x, lo, hi, rule: str) -> np.ndarray:
    """Volumes by ``rule``: ``uniform`` = box volume / N for every particle, ``voronoi``
    (1D, x sorted) = half-gaps clipped to [lo, hi] (``sphconv.particles.volumes.voronoi_volumes``)."""
    n = x.shape[0]
    if rule == "voronoi":
        return voronoi_volumes(x, float(np.ravel(lo)[0]), float(np.ravel(hi)[0]))
    return np.full(n, box_volume(lo, hi) / n)


# ------------------------------------------------------------------ cases


def add_root(folder) -> None:
    """Add ``folder`` (absolute) to the folders relative file paths are looked up in: the
    environment variable :data:`ROOTS_ENV`, which worker processes inherit."""
    folder = str(Path(folder).resolve())
    roots = [r for r in os.environ.get(ROOTS_ENV, "").split(os.pathsep) if r]
    if folder not in roots:
        os.environ[ROOTS_ENV] = os.pathsep.join([folder, *roots])


def resolve(rel: str, sha: str) -> Path:
    """The file ``rel`` (a case's path: relative to its study's folder, or absolute) whose
    content has the SHA-256 ``sha``, looked up in the folders of :data:`ROOTS_ENV`, then
    ``sys.path``, then the working directory.  ValueError when none has it: changed since
    the study was loaded (run again: a changed file is a new case) or not found."""
    if Path(rel).is_absolute():
        candidates = [Path(rel)]
    else:
        roots = [r for r in os.environ.get(ROOTS_ENV, "").split(os.pathsep) if r]
        roots += [r for r in sys.path if r and os.path.isdir(r)] + [os.getcwd()]
        candidates = [Path(r) / rel for r in dict.fromkeys(roots)]
    found = [p for p in candidates if p.is_file()]
    for p in found:
        if file_sha256(p) == sha:
            return p
    if found:
        raise ValueError(f"particle file {found[0]} changed since the study was loaded (its "
                         f"sha256 is {file_sha256(found[0])}, the case's {sha}); run the study "
                         "again: its cases are then new ones")
    raise ValueError(f"particle file {rel!r} not found (looked in the study's folder and the "
                     f"working directory); a worker on another machine needs the files on a shared file "
                     f"system and {ROOTS_ENV} set to the study's folder there")


def _level(case) -> dict:
    """The file entry of the case's level: the one whose dx is the case's."""
    files = json.loads(case.layout_params)["files"]
    for entry in files:
        if entry["dx"] == case.dx:
            return entry
    raise ValueError(f"no particle file of this series has dx = {case.dx!r}")


def case_count(case) -> int:
    """The number of particles of a case on particle files (recorded at study load)."""
    return int(_level(case)["n"])


def case_particles(case):
    """``(x, volume)`` of a case on particle files: its level's file found
    (:func:`resolve`), read and validated on the case's domain, volumes from the file or
    by the case's rule (``uniform`` where the rule is ``shepard``: those depend on h and
    are computed per neighbour windows by ``sphconv.run.study.compute_group``)."""
    entry = _level(case)
    lo, hi = case.lo_hi
    x, vol = load_particles(resolve(entry["path"], entry["sha256"]), case.dim, (lo, hi))
    if case.volumes == "file":
        return x, vol
    rule = "uniform" if case.volumes == "shepard" else case.volumes
    return x, default_volumes(x, lo, hi, rule)


def file_entry(dim: int):
    """The layout form of particle files in ``dim``: not in the registry (no name to
    give ``layout =``), used for the error classes: the box rule on the scene's domain
    (``Layout.classify`` of an interval form in 1D, of a box form in 2D and 3D)."""
    return _ENTRIES[dim]


def _no_build(*args, **kwargs):
    raise ValueError("particle files are read, not built: use sphconv.load_particles")


def _entries():
    doc = "particles read from files (layout = { file = ... })"
    one = Layout(FILE_LAYOUT, _no_build, doc, count=lambda n, p: 0)
    nd = Layout(FILE_LAYOUT, _no_build, doc, count=lambda n, p: 0, dims=(2, 3))
    return {1: one, 2: nd, 3: nd}


_ENTRIES = _entries()
