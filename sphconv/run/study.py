"""Scenes to cases, shared set-up, evaluation and timing of one group of cases.

Contract
--------
``expand(study)`` turns every scene into exactly the cases it asks for (the
per-method eta lists are honoured, a layout's swept parameters and seeds multiply
only the layouts that take them) and merges identical cases across scenes.
``compute_group`` computes one group of cases that share their particles: particles
once, neighbour windows once per (kernel, kappa, eta), each field once, then times
every method on them and returns one row per case (the columns of
``sphconv.results.schema``).  Running a whole study into a results folder (cache, plan,
signals, tables) is ``sphconv.run.runner.run_study``.

One row per (scene, case) goes into the tables; a case shared by two scenes is
computed once and appears under both scene names with the same ``case_id``.
"""
from __future__ import annotations

import functools
import hashlib
import json
import math
from dataclasses import asdict, make_dataclass
from pathlib import Path

import numpy as np

from sphconv.api import bind, prepare
from sphconv.fields.registry import FIELDS, FieldSpec, make_field
from sphconv.kernels import get_kernel
from sphconv.methods import METHODS
from sphconv.plugin.run import get_method
from sphconv.run.norms import error_norms, roundoff_floor
from sphconv.particles.files import FILE_LAYOUT, case_count, case_particles, file_entry
from sphconv.particles import get_layout, make_particles, n_intervals, shepard_volumes
from sphconv.plugin.pairs import pair_list_bytes
from sphconv.plugin.discover import plugin_fingerprint
from sphconv.api.policy import apply_policy
from sphconv.results.schema import COLUMNS, box_text, failed_row, result_row, v4_domain
from sphconv.config.sizes import memory_estimate
from sphconv.statuses import FLAG_FEW, FLAG_ILLCOND, FLAG_OVERFLOW, FLAG_SINGULAR, ROUNDOFF_FACTOR
from sphconv.threads import limit_threads
from sphconv.timing import Timing, measure

__all__ = ["Case", "expand", "evaluate_case", "compute_group", "group_cases", "by_windows",
           "failed_case_row", "code_version", "source_hash", "COMPUTING_SOURCES", "NOT_COMPUTING"]

#: The sources whose code computes a row's numbers (its errors, flags, statuses, times,
#: counts), relative to the package folder (a folder: every ``*.py`` below it), each
#: with the reason it is here.  :func:`code_version` hashes exactly these, so an edit
#: of any of them recomputes every case, and an edit elsewhere (the CLI, plots, claims,
#: analysis, configuration reading, docs) keeps the cache.
#: ``tests/test_code_version.py`` checks that every sphconv module a case's evaluation
#: loads is here or in :data:`NOT_COMPUTING`.
COMPUTING_SOURCES = {
    "kernels": "the kernel shapes and their normalisation per dimension",
    "neighbours": "the neighbour windows (1D) and cell lists (2D/3D)",
    "methods": "the corrections and the two engines that evaluate them",
    "particles": "the particle positions and volumes of every layout and file",
    "fields": "the test functions and their exact gradients",
    "api": "prepare and gradient: engine choice, input checks, singular policies",
    "plugin": "a user's method: its discovery (fingerprint), runner and pair lists",
    "run/study.py": "the evaluation of a case into its row",
    "run/norms.py": "the error norms and the round-off floor",
    "results/schema.py": "the columns of a row and how a row is built",
    "_jit.py": "the Numba options every kernel is compiled with (fastmath off), and "
               "numba_svml(), which picks the fields' compiled or Python loops",
    "statuses.py": "the flag bits, statuses and round-off factor a row records",
    "threads.py": "the thread count a case is timed at (limit_threads)",
    "timing.py": "the timing loop that gives a row's time columns",
    "util.py": "the registry lookup that turns a name into a kernel, method or field",
    "limits.py": "the bounds on sizes and counts that decide whether a case runs",
    "values.py": "the value checks (finite, real, whole) that decide whether inputs are taken",
    "config/sizes.py": "the memory model behind a row's mem_bytes (memory_estimate)",
    "errors.py": "the error types whose text a failed row records",
}

#: Sources of modules a case's evaluation loads that do not compute its numbers (paths
#: as in :data:`COMPUTING_SOURCES`), with the reason; a module loaded while computing a
#: row that is in neither table fails ``tests/test_code_version.py``.
NOT_COMPUTING = {
    "__init__.py": "the package's re-exports of the API (api/, kernels/, ...: hashed there)",
    "run/__init__.py": "a package docstring",
    "results/__init__.py": "a package docstring",
    "compilenote.py": "prints a note while Numba compiles; no value passes through it",
    "config/__init__.py": "a package docstring and re-exports",
    "config/load.py": "reads a study into frozen Scenes: every setting that reaches a case "
                      "is a field of the Case, so it is in the case's key already",
    "config/scene.py": "the checks of a scene's settings (what reaches a case is in its key)",
    "config/run_table.py": "the [run] table: where cases run, never what they compute",
    "config/particle_files.py": "a scene on particle files: the files' content hashes are "
                                "in the case's key",
    "claims/__init__.py": "validates a study's expectations at load; checked after the run",
    "claims/schema.py": "the vocabulary of those expectations",
    "plots/__init__.py": "a package docstring",
    "plots/figures.py": "validates a study's figure entries at load; drawn after the run",
    "analysis/__init__.py": "a package docstring",
    "analysis/series.py": "the series keys the figure and claim entries are checked against",
}


@functools.cache
def code_version() -> str:
    """Hash of the sources that compute a row (:data:`COMPUTING_SOURCES`, by
    :func:`source_hash`): a change to any of them, or one of their modules split or
    renamed, gives a new version, so the cache never serves a case computed by other
    code; a change anywhere else (the CLI, plots, claims, analysis, the reading of
    the configuration) keeps every cached case.  Computed once per process: the code
    a process runs is the code it loaded."""
    return source_hash(Path(__file__).resolve().parent.parent, COMPUTING_SOURCES)


def source_hash(root: Path, sources=None) -> str:
    """16 hex digits of the SHA-256 of ``*.py`` files below ``root``, each as its
    relative path and its bytes, in sorted order of the paths.

    ``sources`` (paths relative to ``root``: a folder stands for every ``*.py`` below
    it, subfolders included) restricts the files; None takes every ``*.py`` below
    ``root``.  A listed path that does not exist is a ValueError (a renamed module must
    not drop out of the hash unnoticed)."""
    root = Path(root)
    if sources is None:
        files = root.rglob("*.py")
    else:
        files = []
        for rel in sources:
            p = root / rel
            if not p.exists():
                raise ValueError(f"source_hash: {p} does not exist")
            files += p.rglob("*.py") if p.is_dir() else [p]
    h = hashlib.sha256()
    for rel in sorted({p.relative_to(root).as_posix() for p in files}):
        h.update(rel.encode() + b"\0" + (root / rel).read_bytes() + b"\0")
    return h.hexdigest()[:16]


class _CaseMethods:
    """What a ``Case`` derives from its fields."""

    __slots__ = ()

    @property
    def layout_kwargs(self) -> dict:
        """The layout parameters as keyword arguments of ``make_particles``."""
        return json.loads(self.layout_params)

    @property
    def particles_key(self) -> tuple:
        """Cases with equal keys have the same positions (Shepard volumes, which depend on
        h, are computed per neighbour windows: ``compute_group``)."""
        return (self.layout, self.layout_params, self.seed, self.dim, self.box, self.dx,
                self.volumes)

    @property
    def lo_hi(self) -> tuple:
        """The domain: ``(a, b)`` in 1D, ``(lo, hi)`` tuples per axis in 2D and 3D."""
        if self.dim == 1:
            return self.box[0]
        return tuple(ab[0] for ab in self.box), tuple(ab[1] for ab in self.box)

    def columns(self) -> dict:
        """The case columns as the table holds them (``box`` as its JSON text,
        ``sphconv.results.schema.box_text``), in table order."""
        return {**asdict(self), "box": box_text(self.box)}

    @property
    def layout_entry(self):
        """The layout's registry entry in this case's dimension (particle files: theirs)."""
        if self.layout == FILE_LAYOUT:
            return file_entry(self.dim)
        return get_layout(self.layout, self.dim)

    @property
    def windows_key(self) -> tuple:
        """Cases with equal keys have the same neighbour windows."""
        return self.particles_key + (self.kernel, self.kappa, self.eta)

    @property
    def h(self) -> float:
        return self.eta * self.dx

    @property
    def n_particles(self) -> int:
        if self.layout == FILE_LAYOUT:  # recorded in layout_params when the study loaded
            return case_count(self)
        lo, hi = self.lo_hi
        n = n_intervals(lo, hi, self.dx, self.dim)
        return self.layout_entry.count(n, self.layout_kwargs)

    def memory(self) -> int:
        """Estimated peak bytes (``sphconv.config.sizes.memory_estimate``) with one thread's
        scratch, so that rows do not depend on the machine's core count."""
        m, d = get_method(self.method), self.dim
        basis = {"one": 1, "linear": d}.get(m.need) or math.comb(m.order + d, d)
        total = memory_estimate(self.n_particles, d, basis, 1, self.kappa * self.eta)
        if m.engine == "plugin":  # a user's method gets the pair list of sphconv.plugin
            total += pair_list_bytes(self.n_particles, d, self.kappa * self.eta)
        return total

    def field(self) -> FieldSpec:
        return make_field(self.function_name, **json.loads(self.function_params))

    def key(self, version: str) -> str:
        """The cache key (and ``case_id``): a hash of every field and the code version,
        and of the code of a user's method or function (``sphconv.plugin.discover.
        source_fingerprint``: a changed plugin recomputes its cases; built-in names add
        nothing, so their keys are unchanged).

        The domain is hashed in its schema-4 form (``a``, ``b`` and a ``box`` text
        empty in 1D: ``sphconv.results.schema.v4_domain``), the fields a case had then,
        so a case keeps the id and cache key it had at schema 4 (and a committed
        schema-4 table's ``case_id`` is a fresh run's)."""
        fields = {**asdict(self), **v4_domain(self.box, self.dim)}
        blob = json.dumps(fields, sort_keys=True) + version
        blob += "".join(f"+{plugin_fingerprint(name)}" for name in (self.method,
                                                                    self.function_name)
                        if name not in METHODS and name not in FIELDS)
        return hashlib.sha256(blob.encode()).hexdigest()[:20]


#: One computation: a field, a method, and everything that fixes the particles.  A
#: frozen dataclass whose fields are the "case" columns of ``sphconv.results.schema`` (declared
#: there once, with their types and meaning), in table order; but ``box``, the domain, is
#: a tuple of ``(a_k, b_k)`` float pairs, one per axis (the table holds its JSON text:
#: :meth:`_CaseMethods.columns`).
Case = make_dataclass(
    "Case", [(c.name, tuple if c.name == "box" else c.type) for c in COLUMNS
             if c.group == "case"], bases=(_CaseMethods,),
    frozen=True, namespace={"__module__": __name__, "__doc__": "One computation: a field, a "
                            "method, and everything that fixes the particles (fields: the "
                            "'case' columns of sphconv.results.schema)."})


def _scene_cases(scene):
    """The cases of one scene (a ``sphconv.config.load.Scene``), in table order."""
    entry = (file_entry(scene.dim) if scene.layout == FILE_LAYOUT
             else get_layout(scene.layout, scene.dim))
    vol = scene.volumes or ("uniform" if entry.uniform_volumes else "voronoi")
    for fspec in scene.functions:
        for method in scene.methods:
            for eta in scene.eta[method]:
                for dx in scene.dx:
                    for kname in scene.kernels:
                        kern = get_kernel(kname)
                        kappa = kern.kappa if scene.kappa is None else scene.kappa
                        for layout_params in scene.layout_params:
                            for seed in scene.seeds:
                                yield Case(
                                    function=fspec.label, function_name=fspec.name,
                                    function_params=fspec.params_json, method=method,
                                    kernel=kname, kappa=float(kappa), eta=float(eta),
                                    layout=scene.layout, layout_params=layout_params,
                                    seed=int(seed), dim=scene.dim, box=scene.box,
                                    dx=float(dx), volumes=vol,
                                    cond_limit=float(scene.cond_limit),
                                    singular=scene.singular)


def expand(study):
    """Return ``(rows, unique)`` of a ``sphconv.config.load.Study`` (frozen and validated
    at its load): (scene name, case) pairs and the merged case -> Timing.

    The Study is taken as it is (not imported: sphconv.config reads the study and
    imports the executors' names, whose module calls this one)."""
    rows, unique = [], {}
    for scene in study.scenes:
        for case in _scene_cases(scene):
            rows.append((scene.name, case))
            unique.setdefault(case, scene.timing)
    return rows, unique


# --------------------------------------------------------------- evaluation


def evaluate_case(case: Case, prepared, f, exact, timing: Timing, x=None, classes=None):
    """Run and time one case on prepared particles; return ``(row, result)``.

    ``x``: the positions in the order of ``f`` and ``exact`` (default ``prepared.x``,
    which is that order in 1D; the 2D/3D ``prepared.x`` is in cell order);
    ``classes``: each particle's class (:func:`particle_classes`; computed if None)."""
    x = prepared.x if x is None else x
    if classes is None:
        classes = particle_classes(case, x, prepared.radius)
    call, res = bind(case.method, prepared, f, case.cond_limit)
    fixed = {"n": 0, "used": "", "grad": None}

    def evaluate():  # what is timed: the jitted gradient and the singular policy
        call()
        fixed["n"], fixed["used"] = apply_policy(case.singular, case.method, prepared, f,
                                                 case.cond_limit, res)
        if fixed["grad"] is None:  # the first call's result is the one kept
            fixed["grad"] = res.grad.copy()

    with limit_threads(call.threads):  # the whole timing at the thread count it uses
        timed = measure(evaluate, timing)
    grad = fixed["grad"]
    if not np.array_equal(grad, res.grad, equal_nan=True):
        raise RuntimeError("repeated evaluations gave different results")
    with np.errstate(all="ignore"):  # inf and NaN are counted below, never warned about
        err = grad - exact
        finite = np.isfinite(grad) if grad.ndim == 1 else np.isfinite(grad).all(axis=1)
        cond = res.cond[~np.isnan(res.cond)]
        cond_max = float(np.max(cond)) if cond.size else math.nan
        floor = roundoff_floor(prepared, f, case.h, cond)
        norms = error_norms(err, classes, x, finite)
        status = _status(res.flag, finite, fixed["n"], norms["rmse_finite"], floor)
    row = result_row(
        n_particles=int(x.shape[0]), h=case.h, **norms,
        n_nonfinite=int(np.count_nonzero(~finite)), n_singular=res.n_singular,
        n_few=int(np.count_nonzero(res.flag == FLAG_FEW)),
        n_overflow=int(np.count_nonzero(res.flag == FLAG_OVERFLOW)),
        n_illcond=int(np.count_nonzero((res.flag == FLAG_SINGULAR) | (res.flag == FLAG_ILLCOND))),
        cond_max=cond_max, nbr_min=int(res.n_neighbours.min()), nbr_max=int(res.n_neighbours.max()),
        n_pairs=prepared.neighbours.n_pairs, roundoff_floor=floor,
        mem_bytes=case.memory(),
        time_s=timed.median, time_min_s=timed.min, time_max_s=timed.max,
        time_iqr_s=timed.iqr, repeats=timed.samples, loops=timed.loops,
        time_unstable=int(timed.unstable), compile_s=max(0.0, timed.first_s - timed.median),
        threads=int(call.threads),
        n_fixed=int(fixed["n"]), fallback=fixed["used"],
        status=status, message="",
    )
    return row, res


def particle_classes(case: Case, x, radius: float) -> np.ndarray:
    """Each particle's class (0 interior, 1 face, 2 edge_corner): the faces of the
    case's domain its support ball of ``radius`` crosses, as the layout's
    ``classify`` counts them (docs/conventions.md, 11.7)."""
    lo, hi = case.lo_hi
    return np.asarray(case.layout_entry.classify(x, lo, hi, radius), dtype=np.int8)


def _status(flag, finite, n_fixed, rmse_finite, floor) -> str:
    """The case status (``sphconv.statuses``, the worst that applies): a non-finite
    gradient no flag explains is ``nonfinite``; else overflow-flagged particles make it
    ``overflow``, other flagged NaN ``singular``, flagged particles given values
    ``fallback``; a finite case is ``roundoff`` within ROUNDOFF_FACTOR of its floor."""
    flagged = flag != 0
    if np.any(~finite & ~flagged):
        return "nonfinite"
    if np.any(~finite):
        return "overflow" if np.any(~finite & (flag == FLAG_OVERFLOW)) else "singular"
    if n_fixed and flagged.any():
        return "fallback"
    return "roundoff" if rmse_finite <= ROUNDOFF_FACTOR * floor else "ok"


def by_windows(cases) -> list[list]:
    """``cases`` (sharing particles) grouped by the neighbour windows they share, in
    order of first appearance."""
    groups: dict = {}
    for c in cases:
        groups.setdefault(c.windows_key, []).append(c)
    return list(groups.values())


def failed_case_row(case: Case, exc: BaseException, threads: int):
    """The row of a case that raised ``exc`` (``sphconv.results.schema.failed_row``)."""
    return failed_row(case.n_particles, case.h, threads, f"{type(exc).__name__}: {exc}")


# -------------------------------------------------------------------- groups


def group_cases(cases):
    """Cases grouped so each group shares its particles: the unit of work of a run."""
    groups: dict = {}
    for c in cases:
        groups.setdefault(c.particles_key, []).append(c)
    return list(groups.values())


def compute_group(cases, timings, threads, want_particles=(), on_start=None):
    """Compute one group of cases sharing particles; yield ``(case, row, payload)``.

    Particles are built once, neighbour windows once per (kernel, kappa, eta), each
    field once (Shepard volumes, which depend on h, once per windows).  An exception
    fails only the cases it touches (status "failed").  ``payload`` holds the
    per-particle arrays ``(x, vol, f, exact, res, classes)`` for the cases in
    ``want_particles``.  ``on_start(case)``, if given, is called as each case starts
    (before its set-up).  Everything here is plain data in and out, so an executor
    may run it elsewhere.
    """
    first = cases[0]
    if on_start is not None:
        on_start(first)
    try:
        x, vol = _positions(first)
    except Exception as exc:  # a failed set-up fails its cases, the run goes on
        for c in cases:
            yield c, failed_case_row(c, exc, threads), None
        return
    fields: dict = {}
    for group in by_windows(cases):
        c0 = group[0]
        try:
            if c0.volumes == "shepard":
                vol = shepard_volumes(x, c0.h, c0.kernel, c0.kappa)
            prep, prep_exc = prepare(x, vol, c0.h, c0.kernel, c0.kappa), None
            classes = particle_classes(c0, x, prep.radius)
        except Exception as exc:
            prep, prep_exc = None, exc
        for c in group:
            payload = None
            if on_start is not None and c is not first:
                on_start(c)
            try:
                if prep_exc is not None:
                    raise prep_exc
                fkey = (c.function_name, c.function_params)
                if fkey not in fields:
                    fields[fkey] = c.field()(x)
                f, exact = fields[fkey]
                row, res = evaluate_case(c, prep, f, exact, timings[c], x, classes)
                if c in want_particles:
                    payload = (x, vol, f, exact, res, classes)
            except (KeyboardInterrupt, MemoryError):
                raise
            except Exception as exc:
                row = failed_case_row(c, exc, threads)
            yield c, row, payload


def _positions(case: Case):
    """The case's particles, ``make_particles`` on its layout and domain (uniform volumes
    where the case's are Shepard's: those are computed per h)."""
    if case.layout == FILE_LAYOUT:  # read from the user's file (sphconv.particles.files)
        return case_particles(case)
    lo, hi = case.lo_hi
    vol = "uniform" if case.volumes == "shepard" else case.volumes
    return make_particles(case.layout, lo, hi, case.dx, dim=case.dim, seed=case.seed,
                          volumes=vol, **case.layout_kwargs)
