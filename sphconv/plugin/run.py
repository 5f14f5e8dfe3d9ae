"""Running a user method (``sphconv.plugin``) as a registered ``Method``.

``find_method(name)`` resolves a name that is not built in: a ``"module:attr"`` spec or
an entry point of the group ``sphconv.methods`` (``sphconv.plugin.discover``) naming a
``UserMethod``; it returns a ``Method`` with ``engine = "plugin"`` whose ``nd_routine``
is a ``PluginRoutine``.  ``sphconv.api.core.evaluate_into`` calls ``PluginRoutine.run``, the
plugin's counterpart of the cells engine's routine call: the field is gathered into cell
order, the user's function fills fresh outputs (NaN, NaN, 0), and the results are
written back in the caller's order, flagged particles set to NaN and non-finite
unflagged ones flagged ``overflow`` (``checks.flag_overflow_rows``).
"""
from __future__ import annotations

import functools

import numpy as np

from sphconv.api.nd import take_rows
from sphconv.api.checks import flag_overflow_rows
from sphconv.plugin.contract import Context, UserMethod, read_only
from sphconv.plugin.discover import METHOD_GROUP, is_spec, load_entry_point, load_object
from sphconv.statuses import FLAG_ILLCOND

__all__ = ["PluginRoutine", "find_method", "as_method", "installed_methods"]


class PluginRoutine:
    """The routine of a plugin method: ``run(prepared, f, cond_limit, out)``."""

    def __init__(self, user: UserMethod, name: str):
        self.user = user
        self.__name__ = name

    def run(self, prepared, f, cond_limit, out) -> None:
        """Evaluate on a ``PreparedND`` with ``f`` (n, m) in the caller's order, into
        ``out`` (a ``GradientResult`` of ``bind_nd``)."""
        grad3, fs = out.work
        order = prepared.neighbours.order
        take_rows(f, order, fs)
        n, m, d = grad3.shape
        g = np.full((n, m, d), np.nan)
        c = np.full(n, np.nan)
        fl = np.zeros(n, dtype=np.int8)
        self.user(Context(prepared, read_only(fs), float(cond_limit), g, c, fl))
        bad = (fl < 0) | (fl > FLAG_ILLCOND)
        if bad.any():
            i = int(np.argmax(bad))
            raise RuntimeError(f"method {self.__name__!r} wrote flag {int(fl[i])} at particle "
                               f"{int(order[i])}; a method's flags are 0 (ok) to "
                               f"{FLAG_ILLCOND} (sphconv.statuses)")
        grad3[order] = g
        out.cond[order] = c
        out.flag[order] = fl
        grad3[out.flag != 0] = np.nan  # rule 6: a flagged particle returns NaN
        flag_overflow_rows(grad3.reshape(n, -1), out.flag)


def as_method(name: str, user: UserMethod):
    """The ``Method`` of a ``UserMethod`` registered as ``name``."""
    from sphconv.methods.registry import Method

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


def installed_methods() -> list:
    """The ``Method`` of every installed plugin (entry-point group ``sphconv.methods``);
    one that fails to load is listed with form "broken" and the error as description."""
    from sphconv.methods.registry import Method
    from sphconv.plugin.discover import entry_point_names

    out = []
    for name in entry_point_names(METHOD_GROUP):
        try:
            out.append(find_method(name))
        except ValueError as e:
            out.append(Method(name, None, "(plugin)", -1, 1, 0, f"cannot load: {e}", "broken",
                              engine="plugin"))
    return out
