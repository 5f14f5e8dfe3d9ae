"""Small helpers shared by the registries, the configuration reader and the report writers."""
from __future__ import annotations

import difflib
import math

import numpy as np


def did_you_mean(name, allowed) -> str:
    """The suggestion of the closest valid name, for an error message.

    Parameters
    ----------
    name
        The name given (a non-string gets no suggestion).
    allowed : iterable of str
        The valid names.

    Returns
    -------
    str
        ``" (did you mean 'x'?)"`` for the closest name of ``allowed`` (difflib ratio
        at least 0.5), or ``""``.
    """
    if not isinstance(name, str):
        return ""
    close = difflib.get_close_matches(name, list(allowed), n=1, cutoff=0.5)
    return f" (did you mean {close[0]!r}?)" if close else ""


def unknown_name(what: str, name, allowed) -> str:
    """The message for a name that is not in ``allowed``.

    Parameters
    ----------
    what : str
        What the name names ("kernel", "figure kind", "selection key", ...).
    name
        The name given.
    allowed : iterable of str
        The valid names, in the order they are listed.

    Returns
    -------
    str
        ``"unknown <what> '<name>' (did you mean 'x'?); allowed: a, b, c"``, the
        suggestion only when a close name exists.
    """
    allowed = list(allowed)
    return f"unknown {what} {name!r}{did_you_mean(name, allowed)}; allowed: {', '.join(allowed)}"


def fmt_value(v, digits: int = 6) -> str:
    """A table value as text: floats with ``digits`` significant digits (``%g``), lists
    as ``[a, b]``, anything else with ``str``.

    Parameters
    ----------
    v
        A number, string or list of them (a list is formatted item by item).
    digits : int, optional
        Significant digits of a float; 6 (``%g``) for labels and messages.  A series
        id wants more (12) so that two dx or eta values never print alike.

    Returns
    -------
    str
        E.g. ``fmt_value(0.1)`` -> ``"0.1"``, ``fmt_value(2.0)`` -> ``"2"``,
        ``fmt_value([1.0, 2.5])`` -> ``"[1, 2.5]"``, ``fmt_value(float("nan"))`` -> ``"nan"``.
    """
    if isinstance(v, list):
        return "[" + ", ".join(fmt_value(x, digits) for x in v) + "]"
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.{digits}g}"
    return str(v)



def fmt_time(t: float) -> str:
    """A duration in seconds as the tables print it: three significant digits in the
    largest unit it reaches (s, ms, us, else ns), ``"-"`` when not finite.

    E.g. ``fmt_time(0.0123)`` -> ``"12.3 ms"``, ``fmt_time(float("nan"))`` -> ``"-"``.
    The one time formatter of cheapest.md, methods.md and the claims' verdicts.
    """
    if not math.isfinite(t):
        return "-"
    for unit, scale in (("s", 1.0), ("ms", 1e-3), ("us", 1e-6)):
        if t >= scale:
            return f"{t / scale:.3g} {unit}"
    return f"{t * 1e9:.3g} ns"

def lookup(registry: dict, name, what: str):
    """``registry[name]``, or ValueError with :func:`unknown_name`'s message (the closest
    name suggested, the allowed ones listed): the one lookup of every registry."""
    try:
        return registry[name]
    except (KeyError, TypeError):
        raise ValueError(unknown_name(what, name, registry)) from None
