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
                       domain, layout, jitter, ratio, base, gap, seeds, kernel,
                       kappa, volumes, cond_limit, singular, timing, figures, expect
"""
from __future__ import annotations

import hashlib
import math
import re
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from .errors import ConfigError
from .fields import FIELDS, FieldSpec, make_field
from .kernels import KERNELS
from .methods import METHODS
from .particles import LAYOUTS, n_intervals
from .policy import POLICIES, check_policy
from .util import did_you_mean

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
    jitter: tuple[float, ...]
    ratio: float
    base: str
    gap: float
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


# ------------------------------------------------------------------ helpers


class _Ctx:
    def __init__(self, path):
        self.path = path

    def fail(self, key, msg):
        raise ConfigError(msg, path=self.path, key=key)


def _is_num(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _number(ctx, key, v, *, positive=False, lo=None, hi=None, hi_open=False):
    if not _is_num(v):
        ctx.fail(key, f"expected a number; got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        ctx.fail(key, f"expected a finite number; got {v!r}")
    if positive and not v > 0:
        ctx.fail(key, f"must be positive; got {v!r}")
    if lo is not None and v < lo:
        ctx.fail(key, f"must be >= {lo}; got {v!r}")
    if hi is not None and (v >= hi if hi_open else v > hi):
        ctx.fail(key, f"must be {'<' if hi_open else '<='} {hi}; got {v!r}")
    return v


def _int(ctx, key, v, *, lo=None):
    if isinstance(v, bool) or not isinstance(v, int):
        ctx.fail(key, f"expected a whole number; got {v!r}")
    if lo is not None and v < lo:
        ctx.fail(key, f"must be >= {lo}; got {v!r}")
    return v


def _str(ctx, key, v):
    if not isinstance(v, str):
        ctx.fail(key, f"expected a string; got {v!r}")
    return v


def _choice(ctx, key, v, allowed, what):
    _str(ctx, key, v)
    if v not in allowed:
        ctx.fail(key, f"unknown {what} {v!r}{did_you_mean(v, allowed)}; allowed: {', '.join(allowed)}")
    return v


def _list(ctx, key, v, *, scalar_ok=True):
    if isinstance(v, list):
        if not v:
            ctx.fail(key, "must not be empty")
        return v
    if scalar_ok:
        return [v]
    ctx.fail(key, f"expected a list; got {v!r}")


def _check_keys(ctx, key, table, allowed):
    if not isinstance(table, dict):
        ctx.fail(key, f"expected a table; got {table!r}")
    for k in table:
        if k not in allowed:
            prefix = f"{key}." if key else ""
            ctx.fail(f"{prefix}{k}", f"unknown key{did_you_mean(k, allowed)}; allowed: {', '.join(allowed)}")


# ------------------------------------------------------------------- parsing

SCENE_KEYS = ("name", "title", "description", "functions", "methods", "eta", "dx", "domain",
              "layout", "jitter", "ratio", "base", "gap", "seeds", "kernel", "kappa", "volumes",
              "cond_limit", "singular", "timing", "figures", "expect")
_DEFAULTABLE = tuple(k for k in SCENE_KEYS if k not in ("name", "title", "description", "expect"))
_BUILTIN_DEFAULTS = {
    "domain": [0.0, 2.0],
    "layout": "nodes",
    "jitter": 0.25,
    "ratio": 1.05,
    "base": "nodes",
    "gap": 1e-12,
    "singular": "nan",
    "seeds": [0],
    "kernel": "cubic_spline",
    "cond_limit": 1e12,
    "timing": {},
    "figures": ["rmse_dx"],
}


def _functions(ctx, key, v):
    out = []
    for i, item in enumerate(_list(ctx, key, v)):
        k = f"{key}[{i}]"
        if isinstance(item, str):
            name, params = item, {}
        elif isinstance(item, dict):
            if "name" not in item:
                ctx.fail(k, f"a function table needs a 'name'; allowed names: {', '.join(FIELDS)}")
            params = dict(item)
            name = params.pop("name")
        else:
            ctx.fail(k, f"expected a function name or table; got {item!r}")
        _choice(ctx, f"{k}.name" if isinstance(item, dict) else k, name, FIELDS, "function")
        try:
            out.append(make_field(name, **params))
        except ValueError as e:
            ctx.fail(k, str(e))
    return tuple(out)


def _dx_levels(ctx, key, v, domain):
    if isinstance(v, dict):
        _check_keys(ctx, key, v, ("start", "ratio", "levels"))
        for req in ("start", "levels"):
            if req not in v:
                ctx.fail(key, f"a dx refinement rule needs '{req}' (keys: start, ratio, levels)")
        start = _number(ctx, f"{key}.start", v["start"], positive=True)
        ratio = _number(ctx, f"{key}.ratio", v.get("ratio", 0.5), positive=True, hi=1.0, hi_open=True)
        levels = _int(ctx, f"{key}.levels", v["levels"], lo=1)
        values = [start * ratio ** k for k in range(levels)]
        keys = [f"{key} (level {k})" for k in range(levels)]
    else:
        values = [_number(ctx, f"{key}[{i}]", d, positive=True)
                  for i, d in enumerate(_list(ctx, key, v))]
        keys = [f"{key}[{i}]" for i in range(len(values))]
    a, b = domain
    for k, d in zip(keys, values):
        if d > b - a:
            ctx.fail(k, f"dx = {d!r} is larger than the domain length {b - a!r}")
        try:
            n_intervals(a, b, d)
        except ValueError as e:
            ctx.fail(k, str(e))
    return tuple(values)


def _eta(ctx, key, v, methods):
    if isinstance(v, dict):
        _check_keys(ctx, key, v, methods)
        missing = [m for m in methods if m not in v]
        if missing:
            ctx.fail(key, f"per-method eta lists no values for {', '.join(missing)}")
        return {m: tuple(_number(ctx, f"{key}.{m}[{i}]", e, positive=True)
                         for i, e in enumerate(_list(ctx, f"{key}.{m}", v[m]))) for m in methods}
    values = tuple(_number(ctx, f"{key}[{i}]", e, positive=True)
                   for i, e in enumerate(_list(ctx, key, v)))
    return {m: values for m in methods}


def _timing(ctx, key, v):
    _check_keys(ctx, key, v, ("budget_s", "min_repeats", "max_repeats"))
    t = Timing()
    budget = _number(ctx, f"{key}.budget_s", v.get("budget_s", t.budget_s), lo=0.0)
    lo = _int(ctx, f"{key}.min_repeats", v.get("min_repeats", t.min_repeats), lo=1)
    hi = _int(ctx, f"{key}.max_repeats", v.get("max_repeats", t.max_repeats), lo=1)
    if hi < lo:
        ctx.fail(f"{key}.max_repeats", f"must be >= min_repeats ({lo}); got {hi}")
    return Timing(budget, lo, hi)


def _scene(ctx, i, raw, defaults):
    key = f"scenes[{i}]"
    _check_keys(ctx, key, raw, SCENE_KEYS)
    merged = dict(_BUILTIN_DEFAULTS)
    merged.update(defaults)
    merged.update(raw)
    for req in ("name", "functions", "methods", "eta", "dx"):
        if req not in merged:
            ctx.fail(key, f"missing required key '{req}'")

    def k(name):
        return f"{key}.{name}" if name in raw else f"defaults.{name}" if name in defaults else f"{key}.{name}"

    name = _str(ctx, k("name"), merged["name"])
    if not _NAME_RE.match(name):
        ctx.fail(k("name"), f"scene names may hold letters, digits, '_', '-', '.'; got {name!r}")
    dom = _list(ctx, k("domain"), merged["domain"], scalar_ok=False)
    if len(dom) != 2:
        ctx.fail(k("domain"), f"expected [a, b]; got {dom!r}")
    a = _number(ctx, f"{k('domain')}[0]", dom[0])
    b = _number(ctx, f"{k('domain')}[1]", dom[1])
    if not b > a:
        ctx.fail(k("domain"), f"the domain [{a!r}, {b!r}] is empty or reversed; need a < b")
    methods = tuple(_choice(ctx, f"{k('methods')}[{j}]", m, METHODS, "method")
                    for j, m in enumerate(_list(ctx, k("methods"), merged["methods"])))
    if len(set(methods)) != len(methods):
        ctx.fail(k("methods"), f"lists a method twice: {list(methods)}")
    kernels = tuple(_choice(ctx, f"{k('kernel')}[{j}]" if isinstance(merged["kernel"], list) else k("kernel"),
                            kn, KERNELS, "kernel")
                    for j, kn in enumerate(_list(ctx, k("kernel"), merged["kernel"])))
    layout = _choice(ctx, k("layout"), merged["layout"], LAYOUTS, "layout")
    jitter = tuple(_number(ctx, f"{k('jitter')}", j, lo=0.0, hi=0.5, hi_open=True)
                   for j in _list(ctx, k("jitter"), merged["jitter"]))
    seeds = tuple(_int(ctx, f"{k('seeds')}[{j}]", s, lo=0)
                  for j, s in enumerate(_list(ctx, k("seeds"), merged["seeds"])))
    kappa = merged.get("kappa")
    if kappa is not None:
        kappa = _number(ctx, k("kappa"), kappa, positive=True)
    volumes = merged.get("volumes")
    if volumes is not None:
        volumes = _choice(ctx, k("volumes"), volumes, ("uniform", "voronoi"), "volume rule")
    singular = _choice(ctx, k("singular"), merged["singular"], POLICIES, "singular policy")
    for j, m in enumerate(methods):
        why = check_policy(singular, m)
        if why:
            ctx.fail(k("singular"), why + "; use singular = \"fallback\" or \"nan\" for it")
    figures = merged["figures"]
    expect = raw.get("expect", [])
    from . import claims, plots  # late: they import pandas and matplotlib

    if not isinstance(expect, list):
        ctx.fail(f"{key}.expect", "expected a list of tables ([[scenes.expect]])")
    try:  # the validators name the key; add the file
        if figures == []:  # a scene that only holds claims draws nothing
            figs = ()
        else:
            figs = tuple(plots.validate_figures(_list(ctx, k("figures"), figures), k("figures")))
        exps = tuple(claims.validate_expectation(e, f"{key}.expect[{j}]") for j, e in enumerate(expect))
    except ConfigError as e:
        raise ConfigError(str(e), path=ctx.path) from None
    return Scene(
        name=name,
        title=_str(ctx, k("title"), merged.get("title", name)),
        description=_str(ctx, k("description"), merged.get("description", "")),
        functions=_functions(ctx, k("functions"), merged["functions"]),
        methods=methods,
        eta=_eta(ctx, k("eta"), merged["eta"], methods),
        dx=_dx_levels(ctx, k("dx"), merged["dx"], (a, b)),
        domain=(a, b),
        layout=layout,
        jitter=jitter if layout == "jittered" else (0.0,),
        ratio=_number(ctx, k("ratio"), merged["ratio"], positive=True) if layout == "graded" else 1.0,
        base=_choice(ctx, k("base"), merged["base"], ("nodes", "cells"), "jitter base"),
        gap=_number(ctx, k("gap"), merged["gap"], positive=True, hi=1.0, hi_open=True)
        if layout == "pinched" else 0.0,
        singular=singular,
        seeds=seeds if layout in ("jittered", "random") else (0,),
        kernels=kernels,
        kappa=kappa,
        volumes=volumes,
        cond_limit=_number(ctx, k("cond_limit"), merged["cond_limit"], positive=True),
        timing=_timing(ctx, k("timing"), merged["timing"]),
        figures=figs,
        expect=exps,
    )


def parse_study(text: str, path: str = "<string>") -> Study:
    """Parse and validate the text of a study file."""
    ctx = _Ctx(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"TOML syntax error: {e}", path=path) from None
    _check_keys(ctx, "", data, ("study", "defaults", "scenes", "run"))
    st = data.get("study")
    if st is None:
        ctx.fail("study", "missing the [study] table (it needs at least name = \"...\")")
    _check_keys(ctx, "study", st, ("name", "description", "out"))
    if "name" not in st:
        ctx.fail("study", "missing required key 'name'")
    name = _str(ctx, "study.name", st["name"])
    if not _NAME_RE.match(name):
        ctx.fail("study.name", f"study names may hold letters, digits, '_', '-', '.'; got {name!r}")
    defaults = data.get("defaults", {})
    _check_keys(ctx, "defaults", defaults, _DEFAULTABLE)
    scenes_raw = data.get("scenes")
    if not scenes_raw:
        ctx.fail("scenes", "no [[scenes]] given; a study needs at least one scene")
    if not isinstance(scenes_raw, list):
        ctx.fail("scenes", "expected a list of tables ([[scenes]])")
    scenes = tuple(_scene(ctx, i, s, defaults) for i, s in enumerate(scenes_raw))
    names = [s.name for s in scenes]
    for i, n in enumerate(names):
        if n in names[:i]:
            ctx.fail(f"scenes[{i}].name", f"scene name {n!r} is used twice")
    out = st.get("out")
    if out is not None:
        _str(ctx, "study.out", out)
    return Study(name=name, description=_str(ctx, "study.description", st.get("description", "")),
                 out=out, path=str(path), text=text, scenes=scenes,
                 run=_run_table(ctx, data.get("run", {})))


def _run_table(ctx, raw):
    """[run]: where the cases run (command-line options win over it)."""
    _check_keys(ctx, "run", raw, ("executor", "scheduler", "jobs", "threads_per_worker",
                                  "exclusive_timing", "retries"))
    out = {}
    if "executor" in raw:
        out["executor"] = _choice(ctx, "run.executor", raw["executor"],
                                  ("inprocess", "processes", "dask"), "executor")
    if "scheduler" in raw:
        out["scheduler"] = _str(ctx, "run.scheduler", raw["scheduler"])
    for k in ("jobs", "threads_per_worker"):
        if k in raw:
            out[k] = _int(ctx, f"run.{k}", raw[k], lo=1)
    if "retries" in raw:
        out["retries"] = _int(ctx, "run.retries", raw["retries"], lo=0)
    if "exclusive_timing" in raw:
        if not isinstance(raw["exclusive_timing"], bool):
            ctx.fail("run.exclusive_timing", f"expected true or false; got {raw['exclusive_timing']!r}")
        out["exclusive_timing"] = raw["exclusive_timing"]
    return out


def reduced(study: Study, max_levels: int | None = None, budget_s: float | None = None) -> Study:
    """The same study with only the ``max_levels`` coarsest dx of each scene and/or
    another timing budget (a quick run); the config text is kept, marked as reduced."""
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
    """Read and validate a study file (see the module docstring)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError("no such file", path=str(path)) from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"cannot read: {e}", path=str(path)) from None
    return parse_study(text, str(path))
