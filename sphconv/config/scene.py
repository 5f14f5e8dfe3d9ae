"""One check per setting of a scene, in every dimension: ``check(value, key, ...)``
returns the value normalised or raises :class:`sphconv.errors.ConfigError` naming ``key``.

Shared by the scenes of a study file and its ``[defaults]`` (sphconv.config.load); built
on the generic checks of :mod:`sphconv.values`.  A list setting given a table is an error
at the setting's own key (``listed``), and each item is checked at its own key
(``methods[1]``, ``functions[0].p``).

The checks whose allowed values depend on the scene's dimension take ``dim`` (1, 2 or
3; ``dim=None`` for a ``[defaults]`` setting that scenes of several dims may use, which
skips what only a scene can tell).  With ``dim=1`` each gives what the 1D check gave
before 2D and 3D existed (the same values, the same messages), so every 1D study file
reads as it did:

* :func:`dim`       1, 2 or 3 (default 1);
* :func:`domain`    ``[a, b]`` (every axis) or ``[[a_0, b_0], [a_1, b_1], ...]`` (one
                    interval per axis, 2D and 3D only): ``(lo, hi)`` tuples of ``dim``
                    floats;
* :func:`layout`    the registry entry of the layout in ``dim``
                    (:func:`sphconv.particles.get_layout`);
* :func:`volumes`   uniform or voronoi in 1D, uniform or shepard in 2D and 3D;
* :func:`methods`   registered or user methods, each running in ``dim`` (``Method.dims``);
* :func:`singular`  a policy every method allows; 2D and 3D have only ``nan`` (the
                    fallback and lstsq policies are built on the 1D engine);
* :func:`functions` every function accepts ``dim`` (and a user's is checked on the box).

The other settings (eta, seeds, kernels, kappa, figures, names, layout parameters) are
checked the same way in every dimension.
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
from sphconv.plugin.run import get_method
from sphconv.fields import user as user_fields
from sphconv.plugin.discover import entry_point_names, is_spec
from sphconv.plugin.run import find_method
from sphconv.api.policy import POLICIES, check_policy
from sphconv.particles import DIMS, get_layout
from sphconv.values import check_keys, choice, fail, integer, listed, number, pair, string

__all__ = ["dim", "domain", "layout", "functions", "eta", "param_values", "seeds", "positive",
           "volumes", "figures", "name", "methods", "singular", "kernels"]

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


def volumes(v, key, dim=1):
    """A volume rule, or None (the layout's default): uniform or voronoi in 1D, uniform
    or shepard (1 / sum_j W_ij with the scene's kernel and h) in 2D and 3D; any of the
    three for ``dim=None`` (a ``[defaults]`` rule)."""
    if dim is None:
        return None if v is None else choice(v, key, ("uniform", "voronoi", "shepard"),
                                             "volume rule")
    if dim == 1:
        return None if v is None else choice(v, key, ("uniform", "voronoi"), "volume rule")
    if v == "voronoi":
        fail(key, f"volumes = \"voronoi\" is 1D only (sphconv has no Voronoi volumes in "
                  f"dim {dim}); use \"uniform\" or \"shepard\"")
    return None if v is None else choice(v, key, ("uniform", "shepard"), "volume rule")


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


def dim(v, key) -> int:
    """The scene's dimension: 1, 2 or 3."""
    return integer(v, key, lo=min(DIMS), hi=max(DIMS), why=" (sphconv runs in 1, 2 and 3 "
                   "dimensions)")


def domain(v, key, dim=1):
    """``(lo, hi)``, two tuples of ``dim`` floats.  ``[a, b]`` is the same interval on
    every axis; in 2D and 3D a list of ``dim`` intervals gives one per axis (``key[k]``
    is named for a bad one).  Each interval finite, ``a < b``, ``b - a`` finite."""
    if isinstance(v, (list, tuple)) and v and all(isinstance(i, (list, tuple)) for i in v):
        if dim == 1:
            fail(key, f"one interval per axis is for dim 2 and 3; in 1D give domain = "
                      f"[a, b]; got {v!r:.80}")
        if len(v) != dim:
            fail(key, f"dim = {dim} needs {dim} intervals [[a_0, b_0], ...] (one per axis) "
                      f"or one [a, b] for every axis; got {len(v)}")
        ends = [_interval(iv, f"{key}[{k}]") for k, iv in enumerate(v)]
    else:
        ends = [_interval(v, key)] * dim
    return tuple(float(a) for a, _ in ends), tuple(float(b) for _, b in ends)


def _interval(v, key):
    """One interval ``(a, b)``: finite, ``a < b``, ``b - a`` finite."""
    a, b = pair(v, key, form="[a, b]")
    if not b > a:
        fail(key, f"the domain [{a!r}, {b!r}] is empty or reversed; need a < b")
    if not math.isfinite(b - a):
        fail(key, f"the domain length b - a = {b!r} - {a!r} overflows float64; choose ends "
                  "closer together")
    return a, b


def layout(v, key, dim=1):
    """The registry entry of layout ``v`` in dimension ``dim``."""
    if not isinstance(v, str):
        fail(key, f"expected a layout name; got {v!r:.80}")
    try:
        return get_layout(v, dim)
    except ValueError as e:
        fail(key, str(e))


def methods(v, key, dim=1):
    """Method names, none twice: registered ones, ``"module:attr"`` specs of user
    methods, or the names installed plugins register (``sphconv.plugin``); each runs in
    dimension ``dim`` (``Method.dims``; ``dim=None`` skips that check)."""
    methods = tuple(_method(m, f"{key}[{j}]")
                    for j, m in enumerate(listed(v, key, what="method names")))
    if len(set(methods)) != len(methods):
        fail(key, f"lists a method twice: {list(methods)}")
    for j, m in enumerate(methods if dim is not None else ()):
        dims = get_method(m).dims
        if dim not in dims:
            fail(f"{key}[{j}]", f"method {m!r} runs in dim {', '.join(map(str, dims))}"
                                f", not in dim {dim}")
    return methods


def _method(m, key):
    """One method name: a built-in one, else a user's, loaded now (so that a wrong spec or
    a broken plugin is reported with its key path, before anything runs)."""
    if isinstance(m, str) and m not in METHODS:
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


def singular(v, key, methods, dim=1):
    """The singular policy, which every method of the scene must allow; in 2D and 3D
    only ``nan``."""
    singular = choice(v, key, POLICIES, "singular policy")
    for m in methods:
        why = check_policy(singular, m)
        if why:
            fail(key, why + "; use singular = \"fallback\" or \"nan\" for it")
    if dim is not None and dim > 1 and singular != "nan":
        fail(key, f"singular = {singular!r} is 1D only (its fallback and least-squares "
                  f"solves are built on the 1D engine); in dim {dim} use singular = \"nan\": "
                  "flagged particles are NaN and counted")
    return singular


def kernels(v, key):
    """Registered kernel names: one, or a list."""
    return tuple(choice(kn, f"{key}[{j}]" if isinstance(v, list) else key, KERNELS, "kernel")
                 for j, kn in enumerate(listed(v, key, what="kernel names")))
