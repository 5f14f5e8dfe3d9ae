"""A scene on particle files: ``layout = { file = "..." }`` or ``{ files = [...] }``.

Contract
--------
The study reader (:mod:`sphconv.config.load`) calls :func:`file_layout` for a scene whose ``layout`` is a
table, and gets what it needs for the Scene: the domain, the layout entry
(``sphconv.particles.files.file_entry``), the one ``layout_params`` text, the dx levels
and the volume rule; or a :class:`sphconv.errors.ConfigError` naming the key.

* ``file = "p.npz"`` is one level; ``files = ["coarse.npz", "fine.npz"]`` (or a list
  under ``file``) a resolution series, one level per file.  Paths are relative to the
  study file's folder (or absolute).  Each file is read and validated now
  (:func:`sphconv.particles.files.load_particles`, with the scene's ``dim``).
* ``domain``: when the scene (or ``[defaults]``) gives one, every particle must lie in
  it; otherwise it is the bounding box of the particles of all the scene's files (an
  axis on which they all have one coordinate is an error: give the domain).  Its faces
  give the error classes (interior, face, edge_corner), as on the built-in layouts.
* ``dx``: optional, one number per file (its spacing, ``h = eta dx``); by default each
  file's mean spacing ``(domain volume / N)^(1/d)``.  The levels must differ.
* volumes: the file's ``volume`` column (``volumes = "file"`` in the tables) unless the
  scene gives a ``volumes`` rule, which then replaces them; a file without volumes takes
  the scene's rule, by default ``voronoi`` in 1D (half-gaps clipped to the domain) and
  ``uniform`` in 2D and 3D (domain volume / N each); ``shepard`` in 2D and 3D.  The files
  of a series must all hold volumes, or none.

The ``layout_params`` of every case of the scene is one JSON text (so that the levels
form one series in the analysis and figures): ``{"files": [{"dx", "n", "path",
"sha256"}, ...]}``, ``path`` as the study file gives it and ``sha256`` 16 hex digits of
the file's content.  The content, not the place, is in the case's key: a changed file
recomputes, and the same study in another checkout keeps its keys.  A worker finds the
file by its path relative to the study's folder (``particle_files.resolve``).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from sphconv.particles import files as pf
from sphconv.limits import MAX_DX_LEVELS
from sphconv.values import check_keys, fail, listed, number, string

__all__ = ["file_layout", "study_folder"]


def study_folder(path: str) -> Path:
    """The folder relative particle paths start from: the study file's, or the working
    directory for a text without a file (``parse_study(text)``)."""
    if not path or path.startswith("<"):
        return Path.cwd()
    return Path(path).resolve().parent


def _paths(v, key) -> list[tuple[str, str]]:
    """(key of the item, path text) of each file the layout table names."""
    check_keys(v, key, ("file", "files"), what="particle file key")
    if ("file" in v) == ("files" in v):
        fail(key, "a particle layout needs file = \"path\" or files = [\"a\", \"b\", ...] "
                  "(one of them)")
    name = "file" if "file" in v else "files"
    raw = v[name]
    if not isinstance(raw, (str, list)):
        fail(f"{key}.{name}", f"expected a path or a list of paths; got {raw!r:.80}")
    items = [(f"{key}.{name}", raw)] if isinstance(raw, str) else [
        (f"{key}.{name}[{i}]", p) for i, p in enumerate(listed(raw, f"{key}.{name}",
                                                                  what="file paths"))]
    if not items:
        fail(f"{key}.{name}", "lists no files")
    if len(items) > MAX_DX_LEVELS:
        fail(f"{key}.{name}", f"lists {len(items)} files; a series has at most "
                              f"{MAX_DX_LEVELS} levels (sphconv.limits.MAX_DX_LEVELS)")
    return [(k, Path(string(p, k, nonempty=True)).as_posix()) for k, p in items]


def _bounding_box(sets, key):
    lo = np.min([x.reshape(x.shape[0], -1).min(axis=0) for x in sets], axis=0)
    hi = np.max([x.reshape(x.shape[0], -1).max(axis=0) for x in sets], axis=0)
    for k in range(lo.size):
        if not hi[k] > lo[k]:
            fail(key, f"the particles all have coordinate {lo[k]!r} on axis {k}, so their "
                      "bounding box is empty; give the scene a domain")
    return tuple(float(v) for v in lo), tuple(float(v) for v in hi)


def _dx(dx_raw, dx_key, files, n, lo, hi):
    if dx_raw is None:
        return [pf.mean_spacing(k, lo, hi) for k in n]
    if isinstance(dx_raw, dict):
        fail(dx_key, "on particle files dx is a list, one spacing per file (or leave it out: "
                     "each file's mean spacing)")
    values = [number(d, f"{dx_key}[{i}]", positive=True)
              for i, d in enumerate(listed(dx_raw, dx_key, what="spacings"))]
    if len(values) != len(files):
        fail(dx_key, f"gives {len(values)} spacings for {len(files)} particle files; give one "
                     "per file, in the order of the files, or leave dx out")
    return values


def file_layout(v, key, *, dim, box, domain_given, dx_raw, dx_key, volumes, path):
    """Read the particle files of a scene's layout table ``v`` at ``key`` (module
    docstring).  ``box``: the scene's ``(lo, hi)`` (used when ``domain_given``);
    ``dx_raw`` (None when the scene gives none) at ``dx_key``; ``volumes``: the scene's
    rule, checked, or None; ``path``: the study file.

    Returns ``(lo, hi, entry, layout_params, dx, volumes)``: the domain as tuples of
    ``dim`` floats, the layout entry, a tuple of one JSON text, the dx levels (a tuple,
    in the order of the files) and the volume rule of the cases."""
    folder = study_folder(path)
    items = _paths(v, key)
    domain = (box if domain_given else None)
    sets, has_vol, shas = [], [], []
    for k, rel in items:
        full = Path(rel) if Path(rel).is_absolute() else folder / rel
        try:
            x, vol = pf.load_particles(full, dim, domain)
            shas.append(pf.file_sha256(full))
        except (ValueError, OSError) as e:
            fail(k, str(e))
        sets.append(x)
        has_vol.append(vol is not None)
    if len(set(has_vol)) > 1:
        fail(key, "some of the files hold volumes and some do not; give every level a volume "
                  "column, or none (the scene's volume rule then applies)")
    lo, hi = box if domain_given else _bounding_box(sets, key)
    n = [x.shape[0] for x in sets]
    dx = _dx(dx_raw, dx_key, items, n, lo, hi)
    for i, d in enumerate(dx):
        if d in dx[:i]:
            fail(dx_key, f"files {dx.index(d)} and {i} have the same dx = {d!r} (the level of "
                         "a series is told by its dx); give dx = [...] with one distinct value "
                         "per file")
    rule = volumes or ("file" if has_vol[0] else "voronoi" if dim == 1 else "uniform")
    pf.add_root(folder)
    files = [{"dx": float(d), "n": int(k), "path": rel, "sha256": sha}
             for d, k, (_, rel), sha in zip(dx, n, items, shas)]
    params = json.dumps({"files": files}, sort_keys=True)
    return lo, hi, pf.file_entry(dim), (params,), tuple(float(d) for d in dx), rule
