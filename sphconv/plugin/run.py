"""Method names resolved, a user method (``sphconv.plugin``) included, as a ``Method``.

``get_method(name)`` is the one lookup of a method name (``sphconv.get_method``): a
built-in name of the low-level table ``sphconv.methods.registry.METHODS``, else
``find_method(name)``, which resolves a ``"module:attr"`` spec or an entry point of the
group ``sphconv.methods`` (``sphconv.plugin.discover``) naming a ``UserMethod``: a
``Method`` with ``engine = "plugin"`` whose ``nd_routine`` is a ``PluginRoutine``.
The registry does not know plugins; this module imports it, never the other way round.
``sphconv.api.evaluate`` runs a ``PluginRoutine`` on the cells engine's particles.
"""
from __future__ import annotations

import functools

from sphconv.methods.registry import METHODS, Method
from sphconv.plugin.contract import UserMethod
from sphconv.plugin.discover import (METHOD_GROUP, entry_point_names, is_spec, load_entry_point,
                                     load_object)
from sphconv.util import lookup

__all__ = ["PluginRoutine", "get_method", "find_method", "as_method", "installed_methods"]

class PluginRoutine:
    """The routine of a plugin method: the ``UserMethod`` and the registered name.
    ``sphconv.api.evaluate`` runs it on the cells engine's particles."""

    def __init__(self, user: UserMethod, name: str):
        self.user = user
        self.__name__ = name

def as_method(name: str, user: UserMethod):
    """The ``Method`` of a ``UserMethod`` registered as ``name``."""
    probe = Method(name, None, "", user.degree, 1, user.order, "", "plugin",
                   need=user.needs)
    return Method(name, None, user.reference or "(plugin)", user.degree,
                  probe.min_neighbours_for(1), user.order,
                  user.description or f"user method {user.name}", "plugin", dims=user.dims,
                  engine="plugin", nd_routine=PluginRoutine(user, name), need=user.needs)

@functools.cache
def find_method(name: str):
    """The ``Method`` for a user method ``name`` (a spec or an entry-point name);
    ValueError naming what is wrong; KeyError if ``name`` is neither."""
    if is_spec(name):
        obj = load_object(name, "method")
        where = name
    else:
        obj, where = load_entry_point(name, METHOD_GROUP)
    if not isinstance(obj, UserMethod):
        raise ValueError(f"method {name!r}: {where} is a {type(obj).__name__}, not a sphconv "
                         "method; decorate the function with @sphconv.plugin.method(degree="
                         "..., needs=...)")
    return as_method(name, obj)

def get_method(name: str) -> Method:
    """Look a method up by name: a built-in one of ``METHODS``, else a user's (a
    ``"module:attr"`` spec, or the name of an installed plugin of the entry-point group
    ``sphconv.methods``); ValueError names the allowed ones, or what is wrong with the
    user's.  This is ``sphconv.get_method``, what the API and a study resolve names with."""
    if isinstance(name, str) and name not in METHODS:
        try:
            return find_method(name)
        except KeyError:
            pass
    return lookup(METHODS, name, "method")

def installed_methods() -> list:
    """The ``Method`` of every installed plugin (entry-point group ``sphconv.methods``);
    one that fails to load is listed with form "broken" and the error as description."""
    out = []
    for name in entry_point_names(METHOD_GROUP):
        try:
            out.append(find_method(name))
        except ValueError as e:
            out.append(Method(name, None, "(plugin)", -1, 1, 0, f"cannot load: {e}", "broken",
                              engine="plugin"))
    return out
