"""One check per setting of a scene: ``check(value, key, ...)`` returns the value
normalised or raises :class:`sphconv.errors.ConfigError` naming ``key``.

Shared by the scenes of a study file and its ``[defaults]`` (config.py); built on the
generic checks of :mod:`sphconv.config.validate`.  A list setting given a table is an error at
the setting's own key (``validate.listed``), and each item is checked at its own key
(``methods[1]``, ``functions[0].p``).
"""
from __future__ import annotations

import math
import re

from sphconv.fields.registry import FIELDS, check_field_param, check_label, make_field
from sphconv.plots.figures import validate_figures
from sphconv.kernels import KERNELS
from sphconv.errors import ConfigError
from sphconv.limits import MAX_SEED
from sphconv.methods import METHODS
from sphconv.plugin.discover import is_spec
from sphconv.api.policy import POLICIES, check_policy
from sphconv.config.validate import check_keys, choice, fail, integer, listed, number, pair, string

__all__ = ["functions", "eta", "param_values", "seeds", "positive", "volumes", "figures",
           "name", "domain", "methods", "singular", "kernels"]

_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


def functions(v, key, dim=1, box=None):
    """The scene's functions: names, or tables of a name, parameters and an optional
    ``label`` (replacing the generated one, see ``sphconv.fields.registry.check_label``), each
    parameter checked at its own key (``functions[0].p``).  Every function must accept
    the scene's ``dim`` (its error names the function, the dim and the dims it accepts;
    ``dim=None`` skips that check, for a ``[defaults]`` list that scenes of several
    dims may use); a label may not repeat the label of another function of the scene.
    A name ``"package.module:function"`` is a user's function: it must load, and with
    ``dim`` and ``box`` (the scene's ``(lo, hi)``) it is checked on the domain
    (``sphconv.fields.user.check_function``: shapes, finiteness, gradient)."""
    out = []
    for i, item in enumerate(listed(v, key, what="functions (names or tables)")):
        k = f"{key}[{i}]"
        label = None
        if isinstance(item, str):
            name, params = item, {}
        elif isinstance(item, dict):
            if "name" not in item:
                fail(k, f"a function table needs a 'name'; allowed names: {', '.join(FIELDS)}")
            params = dict(item)
            name = params.pop("name")
            label = params.pop("label", None)
        else:
            fail(k, f"expected a function name or table; got {item!r}")
        if label is not None:
            try:
                check_label(label)
            except ValueError as e:
                fail(f"{k}.label", str(e))
        if is_spec(name):
            out.append(_user_function(k, name, label, params, dim, box))
            continue
        choice(name, f"{k}.name" if isinstance(item, dict) else k, FIELDS, "function")
        for p, value in params.items():
            try:
                check_field_param(name, p, value)
            except ValueError as e:
                fail(f"{k}.{p}", str(e))
        try:
            spec = make_field(name, label=label, **params)
        except ValueError as e:  # parameters whose lengths disagree on the dimension
            fail(k, str(e))
        if dim is not None and dim not in spec.dims:
            fail(k, f"function {name!r} does not accept dim = {dim}: it accepts dim "
                    f"{spec.dims_text()}")
        out.append(spec)
    _distinct_labels(v, key, out)
    return tuple(out)


def _user_function(k, name, label, params, dim, box):
    """A user's ``"module:function"`` entry at ``k`` (its label already checked), loaded
    and checked (see functions)."""
    from sphconv.fields import user as user_fields

    try:
        spec = make_field(name, label=label, **params)
        user_fields.load(name)
        if dim is not None and box is not None:
            user_fields.check_function(name, dim, box[0], box[1], spec.params)
        elif dim is not None and dim not in spec.dims:
            raise ValueError(f"test function {name!r} declares dims = {spec.dims}, not dim "
                             f"{dim}")
    except ValueError as e:
        fail(k, str(e))
    return spec


def _distinct_labels(v, key, specs):
    """A ``label`` given must not name two functions of a scene (the tables tell
    functions apart by label)."""
    for i, spec in enumerate(specs):
        if spec.given_label is None:
            continue
        for j, other in enumerate(specs):
            if j != i and other.label == spec.label:
                fail(f"{key}[{i}].label", f"label {spec.label!r} also names "
                     f"{key}[{j}] ({other.name}); give each function its own label")


def eta(v, key, methods):
    """method -> tuple of eta values: one list for every method, or a table of a list
    per method (every method of the scene, no other)."""
    if isinstance(v, dict):
        check_keys(v, key, methods)
        missing = [m for m in methods if m not in v]
        if missing:
            fail(key, f"per-method eta lists no values for {', '.join(missing)}")
        return {m: tuple(number(e, f"{key}.{m}[{i}]", positive=True)
                         for i, e in enumerate(listed(v[m], f"{key}.{m}", what="eta values")))
                for m in methods}
    values = tuple(number(e, f"{key}[{i}]", positive=True)
                   for i, e in enumerate(listed(v, key, what="eta values")))
    return {m: values for m in methods}


def param_values(p, v, key) -> list:
    """The values of the layout parameter ``p`` (a ``LayoutParam``) given at ``key``: one,
    or a list of them if ``p`` is swept, each checked by ``p.check``."""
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
    return checked


def seeds(v, key):
    """Seeds: whole numbers in [0, MAX_SEED] (the tables store them as int64)."""
    return tuple(integer(s, f"{key}[{j}]", lo=0, hi=MAX_SEED)
                 for j, s in enumerate(listed(v, key, what="seeds")))


def positive(v, key):
    """A positive finite number, or None (the setting is not given)."""
    return None if v is None else number(v, key, positive=True)


def volumes(v, key):
    """A volume rule, or None (the layout's default)."""
    return None if v is None else choice(v, key, ("uniform", "voronoi"), "volume rule")


def figures(v, key):
    """The figure entries of a scene, normalised by ``sphconv.plots.figures``."""
    # figures = [] (a scene that only holds claims) draws nothing
    return () if v == [] else tuple(validate_figures(
        listed(v, key, what="figures (kinds or tables)"), key))


def name(v, key, what):
    """A name of a study or scene: letters, digits, '_', '-', '.' (it names files)."""
    name = string(v, key)
    if not _NAME_RE.match(name):
        fail(key, f"{what} names may hold letters, digits, '_', '-', '.'; got {name!r}")
    return name


def domain(v, key):
    """The domain ``(a, b)``: finite, ``a < b``, ``b - a`` finite."""
    a, b = pair(v, key, form="[a, b]")
    if not b > a:
        fail(key, f"the domain [{a!r}, {b!r}] is empty or reversed; need a < b")
    if not math.isfinite(b - a):
        fail(key, f"the domain length b - a = {b!r} - {a!r} overflows float64; choose ends "
                  "closer together")
    return a, b


def methods(v, key):
    """Method names, none twice: registered ones, ``"module:attr"`` specs of user
    methods, or the names installed plugins register (``sphconv.plugin``)."""
    methods = tuple(_method(m, f"{key}[{j}]")
                    for j, m in enumerate(listed(v, key, what="method names")))
    if len(set(methods)) != len(methods):
        fail(key, f"lists a method twice: {list(methods)}")
    return methods


def _method(m, key):
    """One method name: a built-in one, else a user's, loaded now (so that a wrong spec or
    a broken plugin is reported with its key path, before anything runs)."""
    if isinstance(m, str) and m not in METHODS:
        from sphconv.plugin.run import find_method
        from sphconv.plugin.discover import entry_point_names

        try:
            find_method(m)
            return m
        except ValueError as e:
            fail(key, str(e))
        except KeyError:
            plugins = entry_point_names()
            extra = f"; installed plugins: {', '.join(plugins)}" if plugins else ""
            try:
                choice(m, key, METHODS, "method")
            except ConfigError as e:
                fail(key, f"{e.message}{extra}; or name a user method as \"module:function\"")
    return choice(m, key, METHODS, "method")


def singular(v, key, methods):
    """The singular policy, which every method of the scene must allow."""
    singular = choice(v, key, POLICIES, "singular policy")
    for m in methods:
        why = check_policy(singular, m)
        if why:
            fail(key, why + "; use singular = \"fallback\" or \"nan\" for it")
    return singular


def kernels(v, key):
    """Registered kernel names: one, or a list."""
    return tuple(choice(kn, f"{key}[{j}]" if isinstance(v, list) else key, KERNELS, "kernel")
                 for j, kn in enumerate(listed(v, key, what="kernel names")))
