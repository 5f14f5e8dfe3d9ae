"""TOML study files to frozen, validated dataclasses.

Contract
--------
``load_study(path)`` returns a ``Study`` or raises ``ConfigError`` whose message
names the file, the key path (e.g. ``scenes[1].eta[2]``), what was given and what
is allowed, with the closest valid name suggested; TOML syntax errors give the
line and column.  Nothing is computed here: ``study.expand`` turns scenes into cases.

Every size a study asks for is bounded before anything is built or expanded: the
file's length, the dx levels and the intervals of each spacing, the support radius,
the swept layout parameters and the number of cases (sphconv.config.sizes, against the caps
of sphconv.limits); so any file gives a ``Study`` that expands within
``limits.MAX_ROWS`` cases, or a ``ConfigError`` at once (tests/test_config_fuzz.py).
Each setting is checked by sphconv.config.scene; a setting of ``[defaults]`` is
checked even where every scene overrides it.

File layout (docs/configuration.md explains every key)::

    [study]            name, description, out
    [defaults]         any scene setting below, applied to every scene
    [[scenes]]         name, title, description, functions, methods, eta, dx,
                       domain, layout and its parameters (jitter, base, ratio,
                       gap: see sphconv.particles.LAYOUTS; or particle files,
                       layout = { file(s) = ... }: sphconv.config.particle_files), seeds, kernel,
                       kappa, volumes, cond_limit, singular, timing, figures, expect
"""
from __future__ import annotations

import hashlib
import itertools
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from sphconv.claims import validate_expectation
from sphconv.errors import ConfigError
from sphconv.plots.figures import MAP_KINDS, near
from sphconv.config import scene as setting
from sphconv.fields.registry import FieldSpec
from sphconv.kernels import KERNELS
from sphconv.limits import MAX_BUDGET_S, MAX_REPEATS, MAX_ROWS, MAX_STUDY_BYTES
from sphconv.config.particle_files import file_layout
from sphconv.particles import LAYOUTS_ND, layout_param_defaults, layouts_in
from sphconv.plugin.discover import add_study_folder
from sphconv.config.run_table import run_table
from sphconv.config.sizes import check_product, check_support, dx_levels, scene_rows
from sphconv.timing import Timing
from sphconv.values import check_keys, choice, fail, integer, number, string

__all__ = ["Study", "Scene", "Timing", "load_study", "parse_study", "reduced", "SCENE_KEYS"]

@dataclass(frozen=True)
class Scene:
    name: str
    title: str
    description: str
    functions: tuple[FieldSpec, ...]
    methods: tuple[str, ...]
    eta: dict            # method -> tuple of eta values
    dx: tuple[float, ...]
    box: tuple           # the domain: ((a_0, b_0), ...), one pair per axis; ((a, b),) in 1D
    layout: str
    layout_params: tuple[str, ...]  # one JSON text per combination of swept values
    seeds: tuple[int, ...]
    kernels: tuple[str, ...]
    kappa: float | None
    volumes: str | None
    cond_limit: float
    singular: str
    timing: Timing
    figures: tuple = ()
    expect: tuple = ()
    dim: int = 1


@dataclass(frozen=True)
class Study:
    name: str
    description: str
    out: str | None
    path: str
    text: str
    scenes: tuple[Scene, ...] = field(default_factory=tuple)
    run: dict = field(default_factory=dict)  # where to run: the [run] table

    @property
    def config_hash(self) -> str:
        return hashlib.sha256(self.text.encode()).hexdigest()[:16]


# ------------------------------------------------------------------- parsing
# Values are checked by sphconv.values, whose errors name the key path; parse_study
# adds the path of the file to every ConfigError raised while it reads one.

#: The parameters of every layout are scene keys of their own (jitter, base, ratio, gap,
#: aspect, twins): the layout registry (sphconv.particles.LAYOUTS)
#: declares them with their defaults.
_LAYOUT_KEYS = layout_param_defaults()
SCENE_KEYS = ("name", "title", "description", "dim", "functions", "methods", "eta", "dx",
              "domain",
              "layout", *_LAYOUT_KEYS, "seeds", "kernel", "kappa", "volumes",
              "cond_limit", "singular", "timing", "figures", "expect")
_DEFAULTABLE = tuple(k for k in SCENE_KEYS if k not in ("name", "title", "description", "expect"))
_BUILTIN_DEFAULTS = {
    "dim": 1,
    "domain": [0.0, 2.0],
    "layout": "nodes",
    **_LAYOUT_KEYS,
    "singular": "nan",
    "seeds": [0],
    "kernel": "cubic_spline",
    "cond_limit": 1e12,
    "timing": {},
    "figures": ["rmse_dx"],
}


def _timing(key, v):
    check_keys(v, key, ("budget_s", "min_repeats", "max_repeats", "min_sample_s", "warmup"))
    t = Timing()
    budget = number(v.get("budget_s", t.budget_s), f"{key}.budget_s", lo=0.0, hi=MAX_BUDGET_S)
    cap = {"hi": MAX_REPEATS, "why": " (sphconv.limits.MAX_REPEATS)"}
    lo = integer(v.get("min_repeats", t.min_repeats), f"{key}.min_repeats", lo=1, **cap)
    hi = integer(v.get("max_repeats", t.max_repeats), f"{key}.max_repeats", lo=1, **cap)
    if hi < lo:
        fail(f"{key}.max_repeats", f"must be >= min_repeats ({lo}); got {hi}")
    sample = number(v.get("min_sample_s", t.min_sample_s), f"{key}.min_sample_s", lo=0.0,
                    hi=MAX_BUDGET_S)
    warmup = integer(v.get("warmup", t.warmup), f"{key}.warmup", lo=0, **cap)
    return Timing(budget, lo, hi, sample, warmup)


def _layout_params(k, layout, merged) -> tuple[str, ...]:
    """The scene's ``layout_params``: one canonical JSON text per combination of the
    values given for the parameters ``layout`` (a registry entry) declares, each checked
    by the entry; a list sweeps a parameter that allows it (e.g. ``jitter``).  Keys of
    other layouts' parameters are ignored, as [defaults] may set them for every scene."""
    lists = []
    for p in layout.params:
        lists.append(setting.param_values(p, merged[p.name], k(p.name)))
    check_product(k("layout"), {p.name: len(c) for p, c in zip(layout.params, lists)},
                  "layout parameter sets")
    names = [p.name for p in layout.params]
    return tuple(layout.params_json(**dict(zip(names, combo)))
                 for combo in itertools.product(*lists))


def _default_domain(v, key):
    """[defaults] domain: one interval, or one per axis (its length is the dim)."""
    per_axis = isinstance(v, list) and v and all(isinstance(i, list) for i in v)
    setting.domain(v, key, len(v) if per_axis else 1)


def _check_defaults(defaults: dict) -> None:
    """Check, at ``defaults.<key>``, every [defaults] setting that needs no scene to be
    checked: a default that every scene overrides is never used, but a typo in it is
    still an error.  (eta, dx and singular depend on the scene: checked where used.)"""
    params = {p.name: p for lay in (*LAYOUTS_ND.values(), *layouts_in(1).values())
              for p in lay.params}
    checks = {"timing": lambda v, key: _timing(key, v),  # functions: dim checked per scene
              "functions": lambda v, key: setting.functions(v, key, dim=None),
              "figures": setting.figures, "kernel": setting.kernels,
              "methods": lambda v, key: setting.methods(v, key, dim=None),
              "dim": setting.dim, "seeds": setting.seeds, "domain": _default_domain,
              "volumes": lambda v, key: setting.volumes(v, key, dim=None),
              "layout": lambda v, key: None if isinstance(v, dict) else choice(  # files:
                  v, key, {**LAYOUTS_ND, **layouts_in(1)}, "layout"),  # checked per scene
              "kappa": setting.positive,
              "cond_limit": setting.positive,
              **{name: (lambda p: lambda v, key: setting.param_values(p, v, key))(p)
                 for name, p in params.items()}}
    for name, v in defaults.items():
        if name in checks:
            checks[name](v, f"defaults.{name}")


def _merged(key, raw, defaults):
    """A scene's settings (built-in defaults, then [defaults], then the scene's own) and
    ``k(name)``: the key path to blame for a setting, where it was given."""
    check_keys(raw, key, SCENE_KEYS)
    merged = {**_BUILTIN_DEFAULTS, **defaults, **raw}
    for req in ("name", "functions", "methods", "eta", "dx"):
        if req not in merged and not (req == "dx" and isinstance(merged["layout"], dict)):
            fail(key, f"missing required key '{req}'")

    def k(name):
        return f"{key}.{name}" if name in raw else f"defaults.{name}" if name in defaults else f"{key}.{name}"
    return merged, k


def _figures_and_claims(key, k, raw, merged):
    """The scene's figure entries and expectations, normalised."""
    expect = raw.get("expect", [])
    if not isinstance(expect, list):
        fail(f"{key}.expect", "expected a list of tables ([[scenes.expect]])")
    figs = setting.figures(merged["figures"], k("figures"))
    exps = tuple(validate_expectation(e, f"{key}.expect[{j}]") for j, e in enumerate(expect))
    return figs, exps


def _check_maps(k, figures, dx, eta, functions) -> None:
    """A map entry's ``dx``, ``eta`` and ``function`` must be the scene's (a relative
    1e-9 for numbers; a function by its label or its registry name)."""
    etas = sorted({e for v in eta.values() for e in v})
    names = {f.label for f in functions} | {f.name for f in functions}
    for j, spec in enumerate(figures):
        if spec.get("kind") not in MAP_KINDS:
            continue
        for key, allowed in (("dx", dx), ("eta", etas)):
            v = spec.get(key)
            if v is not None and not any(near(a, v) for a in allowed):
                fail(f"{k('figures')}[{j}].{key}", f"{v!r} is not a {key} of the scene; its "
                     f"{key}: {', '.join(f'{a:g}' for a in allowed)}")
        if spec.get("function") is not None and spec["function"] not in names:
            fail(f"{k('figures')}[{j}].function", f"{spec['function']!r} is not a function "
                 f"of the scene; its functions: {', '.join(sorted(names))}")


def _scene(i, raw, defaults, path="<string>"):
    """Why this is long: one scene's settings, read in the order their checks depend on
    each other (dim first: the domain, layout, volumes, methods and functions allowed
    follow from it), into one Scene."""
    key = f"scenes[{i}]"
    merged, k = _merged(key, raw, defaults)
    name = setting.name(merged["name"], k("name"), "scene")
    dim = setting.dim(merged["dim"], k("dim"))
    lo, hi = setting.domain(merged["domain"], k("domain"), dim)
    methods = setting.methods(merged["methods"], k("methods"), dim)
    kernels = setting.kernels(merged["kernel"], k("kernel"))
    files = isinstance(merged["layout"], dict)  # particle files: sphconv.config.particle_files
    layout = None if files else setting.layout(merged["layout"], k("layout"), dim)
    seeds = setting.seeds(merged["seeds"], k("seeds"))
    kappa = setting.positive(merged.get("kappa"), k("kappa"))
    volumes = setting.volumes(merged.get("volumes"), k("volumes"), dim)
    singular = setting.singular(merged["singular"], k("singular"), methods, dim)
    figs, exps = _figures_and_claims(key, k, raw, merged)
    eta = setting.eta(merged["eta"], k("eta"), methods)
    if files:
        lo, hi, layout, layout_params, dx, volumes = file_layout(
            merged["layout"], k("layout"), dim=dim, box=(lo, hi), dx_raw=merged.get("dx"),
            domain_given="domain" in raw or "domain" in defaults, dx_key=k("dx"),
            volumes=volumes, path=path)
    else:
        layout_params = _layout_params(k, layout, merged)
        domain = (lo[0], hi[0]) if dim == 1 else (lo, hi)
        dx = dx_levels(k("dx"), merged["dx"], domain, layout, layout_params)
    check_support(k("eta"), merged["eta"], eta, dx,
                  [KERNELS[kn].kappa if kappa is None else kappa for kn in kernels])
    functions = setting.functions(merged["functions"], k("functions"), dim=dim, box=(lo, hi))
    _check_maps(k, figs, dx, eta, functions)
    return Scene(
        name=name,
        title=string(merged.get("title", name), k("title")),
        description=string(merged.get("description", ""), k("description")),
        functions=functions,
        methods=methods,
        eta=eta,
        dx=dx,
        box=tuple(zip(lo, hi)),
        layout=layout.name,
        layout_params=layout_params,
        singular=singular,
        seeds=seeds if layout.seeded else (0,),
        kernels=kernels,
        kappa=kappa,
        volumes=volumes,
        cond_limit=number(merged["cond_limit"], k("cond_limit"), positive=True),
        timing=_timing(k("timing"), merged["timing"]),
        figures=figs,
        expect=exps,
        dim=dim,
    )


def parse_study(text: str, path: str = "<string>") -> Study:
    """Parse and validate the text of a study file.

    Parameters
    ----------
    text : str
        The TOML text.
    path : str, optional
        The file it came from, named by every error.

    Returns
    -------
    Study
        Frozen and validated; ``study.expand`` turns its scenes into cases.

    Raises
    ------
    ConfigError
        ``"<path>: <key path>: <what is wrong>"``; for a TOML syntax error, the line
        and column.
    """
    if not isinstance(text, str):
        raise ConfigError(f"expected the TOML text as a string; got {type(text).__name__}",
                          path=path)
    if len(text) > MAX_STUDY_BYTES:
        raise ConfigError(f"the study is {len(text):,} characters long, more than the "
                          f"{MAX_STUDY_BYTES:,} allowed (sphconv.limits.MAX_STUDY_BYTES)",
                          path=path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"TOML syntax error: {e}", path=path) from None
    except RecursionError:
        raise ConfigError("TOML nested too deeply to read", path=path) from None
    try:
        return _study(data, text, str(path))
    except ConfigError as e:  # the validators name the key; add the file
        raise (e if e.path else e.in_file(path)) from None


def _study(data: dict, text: str, path: str) -> Study:
    check_keys(data, "", ("study", "defaults", "scenes", "run"))
    st = data.get("study")
    if st is None:
        fail("study", "missing the [study] table (it needs at least name = \"...\")")
    check_keys(st, "study", ("name", "description", "out"))
    if "name" not in st:
        fail("study", "missing required key 'name'")
    name = setting.name(st["name"], "study.name", "study")
    per_scene = {k: " (it is set per scene)" for k in SCENE_KEYS if k not in _DEFAULTABLE}
    defaults = check_keys(data.get("defaults", {}), "defaults", _DEFAULTABLE, hints=per_scene)
    _check_defaults(defaults)
    scenes_raw = data.get("scenes")
    if scenes_raw is None or scenes_raw == []:
        fail("scenes", "no [[scenes]] given; a study needs at least one scene")
    if not isinstance(scenes_raw, list):
        fail("scenes", f"expected a list of tables ([[scenes]]); got {scenes_raw!r:.80}")
    scenes, rows = [], 0
    for i, raw in enumerate(scenes_raw):
        scenes.append(_scene(i, raw, defaults, path))
        rows += check_product(f"scenes[{i}]", scene_rows(scenes[-1]))
        if rows > MAX_ROWS:
            fail(f"scenes[{i}]", f"brings the study to {rows:,} cases, more than the "
                                 f"{MAX_ROWS:,} allowed (sphconv.limits.MAX_ROWS)")
    names = [s.name for s in scenes]
    for i, n in enumerate(names):
        if n in names[:i]:
            fail(f"scenes[{i}].name", f"scene name {n!r} is used twice")
    out = st.get("out")
    if out is not None:
        string(out, "study.out", nonempty=True)
    return Study(name=name, description=string(st.get("description", ""), "study.description"),
                 out=out, path=path, text=text, scenes=tuple(scenes),
                 run=run_table(data.get("run", {})))


def reduced(study: Study, max_levels: int | None = None, budget_s: float | None = None) -> Study:
    """The same study, made quicker to run.

    Parameters
    ----------
    study : Study
        A loaded study.
    max_levels : int, optional
        Keep only the ``max_levels`` coarsest dx of each scene.
    budget_s : float, optional
        Another timing budget for every scene; 0 is the quickest timing: the minimum
        repeats of one call each, no calibration (``sphconv.timing``), for smoke runs.

    Returns
    -------
    Study
        ``study`` itself when both are None; otherwise a copy whose config text is
        kept, with a first line saying it was reduced and how.
    """
    if max_levels is None and budget_s is None:
        return study
    scenes = []
    for s in study.scenes:
        dx = tuple(sorted(s.dx, reverse=True)[:max_levels]) if max_levels else s.dx
        timing = s.timing if budget_s is None else replace(
            s.timing, budget_s=budget_s, **({"min_sample_s": 0.0} if budget_s == 0 else {}))
        figures = tuple({**f, "dx": None} if f.get("kind") in MAP_KINDS and f.get("dx")
                        is not None and not any(near(d, f["dx"]) for d in dx)
                        else f for f in s.figures)  # a map at a dropped dx: the default
        scenes.append(replace(s, dx=dx, timing=timing, figures=figures))
    note = f"# reduced run: max_levels={max_levels}, budget_s={budget_s}\n"
    return replace(study, scenes=tuple(scenes), text=note + study.text)


def load_study(path) -> Study:
    """Read and validate a study file (see the module docstring).

    Parameters
    ----------
    path : str or path
        A TOML study file.

    Returns
    -------
    Study
        As :func:`parse_study`.  Loading does not import matplotlib (the figure
        entries are checked by sphconv.plots.figures; tests/test_config.py holds it to that).

    Raises
    ------
    ConfigError
        Naming the file: it is missing or unreadable, or as :func:`parse_study`.
    """
    p = Path(path)
    add_study_folder(p)  # a user's plugin module beside the study imports (sphconv.plugin.discover)
    try:
        if p.is_file() and p.stat().st_size > MAX_STUDY_BYTES:
            raise ConfigError(f"the file is {p.stat().st_size:,} bytes, more than the "
                              f"{MAX_STUDY_BYTES:,} a study may have (sphconv.limits."
                              "MAX_STUDY_BYTES)", path=str(path))
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError("no such file", path=str(path)) from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"cannot read: {e}", path=str(path)) from None
    return parse_study(text, str(path))
