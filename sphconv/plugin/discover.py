"""Finding what a user brings: ``module:attr`` specs, entry points, and their fingerprints.

A study file names a user's method or test function in one of two ways:

* ``"package.module:attr"``, a *spec*: the module is imported (the folder of the study
  file being loaded is on ``sys.path``, so a ``mymethods.py`` beside the study works)
  and ``attr`` is looked up in it, dots allowed (``"mod:Class.attr"``);
* a plain name registered by an installed distribution under an entry-point group
  (``sphconv.methods`` for methods), as ``[project.entry-points."sphconv.methods"]
  cspm = "sphconv_cspm:cspm"`` in its pyproject.toml.

Either way the object's code is part of every case's cache key
(:func:`source_fingerprint`): the SHA-256 of the module's source file (of every ``*.py``
of its top-level package when it is a package), plus the version of the distribution that
installed it when there is one.  Editing the plugin, or upgrading it, recomputes its cases;
nothing else does.  Built-in names never reach this module's fingerprints, so their
cache keys are what they always were.
"""
from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.metadata as md
import re
import sys
from pathlib import Path

__all__ = ["is_spec", "load_object", "source_fingerprint", "entry_point_names",
           "load_entry_point", "add_study_folder", "plugin_fingerprint", "METHOD_GROUP"]

#: The entry-point group of installed method plugins.
METHOD_GROUP = "sphconv.methods"

_SPEC_RE = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")


def is_spec(name) -> bool:
    """Whether ``name`` is a ``"module:attr"`` spec (identifiers separated by dots)."""
    return isinstance(name, str) and bool(_SPEC_RE.match(name))


def add_study_folder(path) -> None:
    """Put the folder of the study file ``path`` at the end of ``sys.path`` (once), so
    that a plugin module beside the study imports; at the end, so that a file beside
    the study never shadows an installed package (a ``pandas.py`` there stays a
    stranger).  Worker processes on this machine inherit ``sys.path``."""
    folder = str(Path(path).resolve().parent)
    if folder not in sys.path:
        sys.path.append(folder)


def load_object(spec: str, what: str):
    """Import ``"module:attr"`` and return the attribute; ValueError naming ``spec`` and
    what went wrong (not a spec, the module not found or failing to import, the
    attribute missing), for ``what`` (e.g. "method")."""
    if not is_spec(spec):
        raise ValueError(f"{what} {spec!r} is not of the form \"package.module:name\"")
    mod_name, attr = spec.split(":")
    try:
        obj = importlib.import_module(mod_name)
    except ModuleNotFoundError as e:
        raise ValueError(f"{what} {spec!r}: no module named {e.name!r} (put {mod_name}.py "
                         f"beside the study file, install its package, or add its folder "
                         f"to PYTHONPATH)") from None
    except Exception as e:  # the user's module failed while importing
        raise ValueError(f"{what} {spec!r}: importing {mod_name} failed: "
                         f"{type(e).__name__}: {e}") from None
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ValueError(f"{what} {spec!r}: module {mod_name} has no attribute "
                             f"{attr!r}") from None
    return obj


def _entry_points(group: str) -> dict:
    return {ep.name: ep for ep in md.entry_points(group=group)}


def entry_point_names(group: str = METHOD_GROUP) -> list[str]:
    """The names installed distributions register under ``group``, sorted."""
    return sorted(_entry_points(group))


def load_entry_point(name: str, group: str = METHOD_GROUP):
    """``(obj, value)``: the object the entry point ``name`` of ``group`` names, and its
    ``"module:attr"`` value; KeyError if no distribution registers ``name``; ValueError
    if loading it fails."""
    ep = _entry_points(group)[name]
    try:
        return ep.load(), ep.value
    except Exception as e:
        raise ValueError(f"the plugin {name!r} (entry point {ep.value!r} of group "
                         f"{group!r}) failed to load: {type(e).__name__}: {e}") from None


@functools.cache
def _distribution_versions() -> dict:
    """Top-level module name -> "dist==version" of the distributions providing it."""
    out = {}
    for top, dists in md.packages_distributions().items():
        versions = []
        for d in sorted(set(dists)):
            try:
                versions.append(f"{d}=={md.version(d)}")
            except md.PackageNotFoundError:
                continue
        out[top] = ",".join(versions)
    return out


def _module_files(mod) -> tuple[Path | None, list[Path]]:
    """``(base, files)``: the source files behind ``mod``, all ``*.py`` of its top-level
    package (subpackages included) when it is in one, else its one file, and the folder
    their names are taken relative to; ``(None, [])`` for a module without a file."""
    top = sys.modules.get(mod.__name__.split(".")[0], mod)
    for m in (top, mod):
        f = getattr(m, "__file__", None)
        if not f:
            continue
        p = Path(f).resolve()
        if p.name == "__init__.py":
            return p.parent, sorted(p.parent.rglob("*.py"))
        if m is mod:
            return p.parent, [p]
    return None, []


@functools.cache
def source_fingerprint(spec: str) -> str:
    """16 hex digits identifying the code behind ``spec`` ("module:attr", importable):
    the SHA-256 of its source files (:func:`_module_files`, each as its name and bytes in
    sorted order) and of its distribution's version, if an installed distribution
    provides the module.  A module without source files (built in, or compiled) hashes
    its name and version only.  Computed once per process, like ``study.code_version``:
    the code a process runs is the code it loaded."""
    mod_name = spec.split(":")[0]
    mod = importlib.import_module(mod_name)
    h = hashlib.sha256(spec.encode() + b"\0")
    base, files = _module_files(mod)
    for p in files:
        h.update(p.relative_to(base).as_posix().encode() + b"\0" + p.read_bytes() + b"\0")
    h.update(_distribution_versions().get(mod_name.split(".")[0], "").encode())
    return h.hexdigest()[:16]


@functools.cache
def plugin_fingerprint(name: str, group: str = METHOD_GROUP) -> str:
    """:func:`source_fingerprint` of a user's ``name``: a spec, or an entry point of
    ``group`` (its value is the spec; the distribution's version joins the hash).  Once
    per process, as :func:`source_fingerprint` (``Case.key`` asks for it per case)."""
    if is_spec(name):
        return source_fingerprint(name)
    _, value = load_entry_point(name, group)
    return source_fingerprint(value)
