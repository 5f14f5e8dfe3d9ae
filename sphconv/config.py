"""TOML study files to frozen, validated dataclasses.

Contract
--------
``load_study(path)`` returns a ``Study`` or raises ``ConfigError`` whose message
names the file, the key path (e.g. ``scenes[1].eta[2]``), what was given and what
is allowed, with the closest valid name suggested; TOML syntax errors give the
line and column.  Nothing is computed here: ``study.expand`` turns scenes into cases.

File layout (the README's configuration reference explains every key)::

    [study]            name, description, out
    [defaults]         any scene setting below, applied to every scene
    [[scenes]]         name, title, description, functions, methods, eta, dx,
                       domain, layout and its parameters (jitter, base, ratio,
                       gap: see sphconv.particles.LAYOUTS), seeds, kernel,
                       kappa, volumes, cond_limit, singular, timing, figures, expect
"""
from __future__ import annotations

import hashlib
import itertools
import re
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from .claims import validate_expectation
from .errors import ConfigError
from .figures import validate_figures
from .fields import FIELDS, FieldSpec, make_field
from .kernels import KERNELS
from .methods import METHODS
from .particles import LAYOUTS, layout_param_defaults, n_intervals
from .policy import POLICIES, check_policy
from .validate import boolean, check_keys, choice, fail, integer, listed, number, pair, string

__all__ = ["Study", "Scene", "Timing", "load_study", "parse_study", "reduced", "SCENE_KEYS"]

_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


@dataclass(frozen=True)
class Timing:
    """How the gradient evaluation of a case is timed (the compiling call excluded)."""

    budget_s: float = 0.2      # stop repeating once this much time has been spent
    min_repeats: int = 3
    max_repeats: int = 50


@dataclass(frozen=True)
class Scene:
    name: str
    title: str
    description: str
    functions: tuple[FieldSpec, ...]
    methods: tuple[str, ...]
    eta: dict            # method -> tuple of eta values
    dx: tuple[float, ...]
    domain: tuple[float, float]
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
# Values are checked by sphconv.validate, whose errors name the key path; parse_study
# adds the path of the file to every ConfigError raised while it reads one.

#: The parameters of every layout are scene keys of their own (jitter, base, ratio, gap):
#: the layout registry (sphconv.particles.LAYOUTS) declares them with their defaults.
_LAYOUT_KEYS = layout_param_defaults()
SCENE_KEYS = ("name", "title", "description", "functions", "methods", "eta", "dx", "domain",
              "layout", *_LAYOUT_KEYS, "seeds", "kernel", "kappa", "volumes",
              "cond_limit", "singular", "timing", "figures", "expect")
_DEFAULTABLE = tuple(k for k in SCENE_KEYS if k not in ("name", "title", "description", "expect"))
_BUILTIN_DEFAULTS = {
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


def _functions(key, v):
    out = []
    for i, item in enumerate(listed(v, key)):
        k = f"{key}[{i}]"
        if isinstance(item, str):
            name, params = item, {}
        elif isinstance(item, dict):
            if "name" not in item:
                fail(k, f"a function table needs a 'name'; allowed names: {', '.join(FIELDS)}")
            params = dict(item)
            name = params.pop("name")
        else:
            fail(k, f"expected a function name or table; got {item!r}")
        choice(name, f"{k}.name" if isinstance(item, dict) else k, FIELDS, "function")
        try:
            out.append(make_field(name, **params))
        except ValueError as e:
            fail(k, str(e))
    return tuple(out)


def _dx_levels(key, v, domain):
    if isinstance(v, dict):
        check_keys(v, key, ("start", "ratio", "levels"))
        for req in ("start", "levels"):
            if req not in v:
                fail(key, f"a dx refinement rule needs '{req}' (keys: start, ratio, levels)")
        start = number(v["start"], f"{key}.start", positive=True)
        ratio = number(v.get("ratio", 0.5), f"{key}.ratio", positive=True, hi=1.0, hi_open=True)
        levels = integer(v["levels"], f"{key}.levels", lo=1)
        values = [start * ratio ** k for k in range(levels)]
        keys = [f"{key} (level {k})" for k in range(levels)]
    else:
        values = [number(d, f"{key}[{i}]", positive=True) for i, d in enumerate(listed(v, key))]
        keys = [f"{key}[{i}]" for i in range(len(values))]
    a, b = domain
    for k, d in zip(keys, values):
        if d > b - a:
            fail(k, f"dx = {d!r} is larger than the domain length {b - a!r}")
        try:
            n_intervals(a, b, d)
        except ValueError as e:
            fail(k, str(e))
    return tuple(values)


def _eta(key, v, methods):
    if isinstance(v, dict):
        check_keys(v, key, methods)
        missing = [m for m in methods if m not in v]
        if missing:
            fail(key, f"per-method eta lists no values for {', '.join(missing)}")
        return {m: tuple(number(e, f"{key}.{m}[{i}]", positive=True)
                         for i, e in enumerate(listed(v[m], f"{key}.{m}"))) for m in methods}
    values = tuple(number(e, f"{key}[{i}]", positive=True) for i, e in enumerate(listed(v, key)))
    return {m: values for m in methods}


def _timing(key, v):
    check_keys(v, key, ("budget_s", "min_repeats", "max_repeats"))
    t = Timing()
    budget = number(v.get("budget_s", t.budget_s), f"{key}.budget_s", lo=0.0)
    lo = integer(v.get("min_repeats", t.min_repeats), f"{key}.min_repeats", lo=1)
    hi = integer(v.get("max_repeats", t.max_repeats), f"{key}.max_repeats", lo=1)
    if hi < lo:
        fail(f"{key}.max_repeats", f"must be >= min_repeats ({lo}); got {hi}")
    return Timing(budget, lo, hi)


def _layout_params(k, layout, merged) -> tuple[str, ...]:
    """The scene's ``layout_params``: one canonical JSON text per combination of the
    values given for the parameters ``layout`` (a registry entry) declares, each checked
    by the entry; a list sweeps a parameter that allows it (e.g. ``jitter``).  Keys of
    other layouts' parameters are ignored, as [defaults] may set them for every scene."""
    lists = []
    for p in layout.params:
        v, key = merged[p.name], k(p.name)
        if isinstance(v, list) and not p.sweep:
            fail(key, f"{p.name} takes one value (it is not swept); got {v!r}")
        if isinstance(v, list) and not v:
            fail(key, "must not be empty")
        items = [(f"{key}[{j}]", x) for j, x in enumerate(v)] if isinstance(v, list) else [(key, v)]
        checked = []
        for item_key, x in items:
            try:
                checked.append(p.check(x))
            except ValueError as e:
                fail(item_key, str(e))
        lists.append(checked)
    names = [p.name for p in layout.params]
    return tuple(layout.params_json(**dict(zip(names, combo)))
                 for combo in itertools.product(*lists))


def _merged(key, raw, defaults):
    """A scene's settings (built-in defaults, then [defaults], then the scene's own) and
    ``k(name)``: the key path to blame for a setting, where it was given."""
    check_keys(raw, key, SCENE_KEYS)
    merged = {**_BUILTIN_DEFAULTS, **defaults, **raw}
    for req in ("name", "functions", "methods", "eta", "dx"):
        if req not in merged:
            fail(key, f"missing required key '{req}'")

    def k(name):
        return f"{key}.{name}" if name in raw else f"defaults.{name}" if name in defaults else f"{key}.{name}"
    return merged, k


def _name(v, key, what):
    name = string(v, key)
    if not _NAME_RE.match(name):
        fail(key, f"{what} names may hold letters, digits, '_', '-', '.'; got {name!r}")
    return name


def _domain(v, key):
    a, b = pair(v, key, form="[a, b]")
    if not b > a:
        fail(key, f"the domain [{a!r}, {b!r}] is empty or reversed; need a < b")
    return a, b


def _methods(v, key):
    methods = tuple(choice(m, f"{key}[{j}]", METHODS, "method") for j, m in enumerate(listed(v, key)))
    if len(set(methods)) != len(methods):
        fail(key, f"lists a method twice: {list(methods)}")
    return methods


def _singular(v, key, methods):
    """The singular policy, which every method of the scene must allow."""
    singular = choice(v, key, POLICIES, "singular policy")
    for m in methods:
        why = check_policy(singular, m)
        if why:
            fail(key, why + "; use singular = \"fallback\" or \"nan\" for it")
    return singular


def _kernels(v, key):
    return tuple(choice(kn, f"{key}[{j}]" if isinstance(v, list) else key, KERNELS, "kernel")
                 for j, kn in enumerate(listed(v, key)))


def _figures_and_claims(key, k, raw, merged):
    """The scene's figure entries and expectations, normalised."""
    figures = merged["figures"]
    expect = raw.get("expect", [])
    if not isinstance(expect, list):
        fail(f"{key}.expect", "expected a list of tables ([[scenes.expect]])")
    # figures = [] (a scene that only holds claims) draws nothing
    figs = () if figures == [] else tuple(validate_figures(listed(figures, k("figures")),
                                                           k("figures")))
    exps = tuple(validate_expectation(e, f"{key}.expect[{j}]") for j, e in enumerate(expect))
    return figs, exps


def _scene(i, raw, defaults):
    key = f"scenes[{i}]"
    merged, k = _merged(key, raw, defaults)
    name = _name(merged["name"], k("name"), "scene")
    a, b = _domain(merged["domain"], k("domain"))
    methods = _methods(merged["methods"], k("methods"))
    kernels = _kernels(merged["kernel"], k("kernel"))
    layout = choice(merged["layout"], k("layout"), LAYOUTS, "layout")
    seeds = tuple(integer(s, f"{k('seeds')}[{j}]", lo=0)
                  for j, s in enumerate(listed(merged["seeds"], k("seeds"))))
    kappa = merged.get("kappa")
    if kappa is not None:
        kappa = number(kappa, k("kappa"), positive=True)
    volumes = merged.get("volumes")
    if volumes is not None:
        volumes = choice(volumes, k("volumes"), ("uniform", "voronoi"), "volume rule")
    singular = _singular(merged["singular"], k("singular"), methods)
    figs, exps = _figures_and_claims(key, k, raw, merged)
    return Scene(
        name=name,
        title=string(merged.get("title", name), k("title")),
        description=string(merged.get("description", ""), k("description")),
        functions=_functions(k("functions"), merged["functions"]),
        methods=methods,
        eta=_eta(k("eta"), merged["eta"], methods),
        dx=_dx_levels(k("dx"), merged["dx"], (a, b)),
        domain=(a, b),
        layout=layout,
        layout_params=_layout_params(k, LAYOUTS[layout], merged),
        singular=singular,
        seeds=seeds if LAYOUTS[layout].seeded else (0,),
        kernels=kernels,
        kappa=kappa,
        volumes=volumes,
        cond_limit=number(merged["cond_limit"], k("cond_limit"), positive=True),
        timing=_timing(k("timing"), merged["timing"]),
        figures=figs,
        expect=exps,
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
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"TOML syntax error: {e}", path=path) from None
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
    name = _name(st["name"], "study.name", "study")
    defaults = check_keys(data.get("defaults", {}), "defaults", _DEFAULTABLE)
    scenes_raw = data.get("scenes")
    if not scenes_raw:
        fail("scenes", "no [[scenes]] given; a study needs at least one scene")
    if not isinstance(scenes_raw, list):
        fail("scenes", "expected a list of tables ([[scenes]])")
    scenes = tuple(_scene(i, s, defaults) for i, s in enumerate(scenes_raw))
    names = [s.name for s in scenes]
    for i, n in enumerate(names):
        if n in names[:i]:
            fail(f"scenes[{i}].name", f"scene name {n!r} is used twice")
    out = st.get("out")
    if out is not None:
        string(out, "study.out")
    return Study(name=name, description=string(st.get("description", ""), "study.description"),
                 out=out, path=path, text=text, scenes=scenes,
                 run=_run_table(data.get("run", {})))


def _run_table(raw):
    """[run]: where the cases run (command-line options win over it)."""
    check_keys(raw, "run", ("executor", "scheduler", "jobs", "threads_per_worker",
                            "exclusive_timing", "retries"))
    out = {}
    if "executor" in raw:
        from .executors.base import EXECUTORS  # light: no dask, no worker code

        out["executor"] = choice(raw["executor"], "run.executor", EXECUTORS, "executor")
    if "scheduler" in raw:
        out["scheduler"] = string(raw["scheduler"], "run.scheduler")
    for k in ("jobs", "threads_per_worker"):
        if k in raw:
            out[k] = integer(raw[k], f"run.{k}", lo=1)
    if "retries" in raw:
        out["retries"] = integer(raw["retries"], "run.retries", lo=0)
    if "exclusive_timing" in raw:
        out["exclusive_timing"] = boolean(raw["exclusive_timing"], "run.exclusive_timing")
    return out


def reduced(study: Study, max_levels: int | None = None, budget_s: float | None = None) -> Study:
    """The same study, made quicker to run.

    Parameters
    ----------
    study : Study
        A loaded study.
    max_levels : int, optional
        Keep only the ``max_levels`` coarsest dx of each scene.
    budget_s : float, optional
        Another timing budget for every scene.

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
        timing = s.timing if budget_s is None else replace(s.timing, budget_s=budget_s)
        scenes.append(replace(s, dx=dx, timing=timing))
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
        entries are checked by sphconv.figures; tests/test_config.py holds it to that).

    Raises
    ------
    ConfigError
        Naming the file: it is missing or unreadable, or as :func:`parse_study`.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError("no such file", path=str(path)) from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"cannot read: {e}", path=str(path)) from None
    return parse_study(text, str(path))
