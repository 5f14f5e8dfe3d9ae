"""Checks of user values: the one rule for what a number is, and the checks of
configuration values whose errors name a key path.

The rule (every validator of sphconv uses it: the study reader, the claims and figure
entries, the API's arguments, the layouts' and functions' parameters, the command-line
options):

* a **number** is a real number: a Python or NumPy int or float (:data:`REAL_TYPES`);
  never a bool (``True`` is an int to Python, but TOML and JSON tell them apart), a
  complex, a string or None (:func:`is_real`);
* NaN is never accepted, and neither is inf, except as the open end of a range that
  says so (``allow_inf``: a claim's ``range = [1.5, inf]``) (:func:`is_finite_real`);
* a **whole number** is a Python or NumPy int, never a bool (:func:`is_whole`).

The key-path checks (:func:`number`, :func:`integer`, :func:`choice`, ...) serve every
reader of a study: the TOML reader (sphconv.config), the claims (sphconv.claims.schema),
the figure entries (sphconv.plots.figures) and the particle-file scenes
(sphconv.config.particle_files).  Each takes the value and its key path (e.g.
``scenes[1].eta[2]``), returns the value normalised (numbers as float) and raises
:class:`sphconv.errors.ConfigError` with ``key`` set and no file path: the config reader
adds the path of the file it reads (so the same validator serves a manifest entry,
which has no file).  The validators that raise ValueError naming an argument (the API,
the registries) keep their own messages and test with the predicates above.

Messages say what was given and what is allowed, with the closest valid name
suggested (``did you mean``) where a name is wrong.

This module is on the ground floor: it imports only :mod:`sphconv.errors`,
:mod:`sphconv.util` and NumPy, so every package may use it.
"""
from __future__ import annotations

import math
from typing import NoReturn

import numpy as np

from sphconv.errors import ConfigError
from sphconv.util import unknown_name

__all__ = ["REAL_TYPES", "is_real", "is_finite_real", "is_whole", "fail", "number",
           "integer", "string", "boolean", "choice", "listed",
           "pair", "check_keys"]


def fail(key: str | None, message: str) -> NoReturn:
    """Raise the error of a bad value.

    Parameters
    ----------
    key : str or None
        The key path of the value (None or "" for the whole file).
    message : str
        What was given and what is allowed.

    Raises
    ------
    ConfigError
        Always, with ``key`` set and no file path.
    """
    raise ConfigError(message, key=key)


#: The types of a real number: Python's and NumPy's ints and floats (a bool is an int to
#: Python, and NumPy's bool is neither: :func:`is_real` refuses both).
REAL_TYPES = (int, float, np.integer, np.floating)


def is_real(v) -> bool:
    """Whether ``v`` is a real number: an int or a float, Python's or NumPy's; not a bool,
    not a complex (finite or not: see :func:`is_finite_real`).

    Parameters
    ----------
    v
        Any value.

    Returns
    -------
    bool
    """
    return isinstance(v, REAL_TYPES) and not isinstance(v, bool)


def is_finite_real(v) -> bool:
    """Whether ``v`` is a real number (:func:`is_real`) that is neither NaN nor inf.

    Parameters
    ----------
    v
        Any value.

    Returns
    -------
    bool
    """
    return is_real(v) and math.isfinite(v)


def is_whole(v) -> bool:
    """Whether ``v`` is a whole number: an int, Python's or NumPy's, not a bool (a float
    such as ``2.0`` is not).

    Parameters
    ----------
    v
        Any value.

    Returns
    -------
    bool
    """
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)



def number(v, key: str, *, positive: bool = False, lo: float | None = None,
           hi: float | None = None, hi_open: bool = False, allow_inf: bool = False) -> float:
    """Check a number and return it as a float.

    Parameters
    ----------
    v
        The value given.
    key : str
        Its key path, named by the error.
    positive : bool, optional
        Require ``v > 0``.
    lo, hi : float, optional
        Require ``lo <= v`` and ``v <= hi`` (``v < hi`` with ``hi_open``).
    allow_inf : bool, optional
        Accept ``inf`` and ``-inf`` (an open bound of a range); NaN is never accepted.

    Raises
    ------
    ConfigError
        "expected a number", "expected a finite number", "must be positive",
        "must be >= lo", "must be <= hi" / "must be < hi".
    """
    if not is_real(v):
        fail(key, f"expected a number; got {v!r}")
    v = float(v)
    if math.isnan(v) or (math.isinf(v) and not allow_inf):
        fail(key, f"expected a finite number; got {v!r}")
    if positive and not v > 0:
        fail(key, f"must be positive; got {v!r}")
    if lo is not None and v < lo:
        fail(key, f"must be >= {lo}; got {v!r}")
    if hi is not None and (v >= hi if hi_open else v > hi):
        fail(key, f"must be {'<' if hi_open else '<='} {hi}; got {v!r}")
    return v


def integer(v, key: str, *, lo: int | None = None, hi: int | None = None,
            why: str = "") -> int:
    """Check a whole number (:func:`is_whole`: an int, not a bool or a float).

    Parameters
    ----------
    v
        The value given.
    key : str
        Its key path.
    lo, hi : int, optional
        The smallest and the largest value allowed.
    why : str, optional
        Said after "must be <= hi": the reason for the cap (e.g. " (sphconv.limits)").

    Returns
    -------
    int
        ``v`` as a Python int.

    Raises
    ------
    ConfigError
        "expected a whole number", "must be >= lo" or "must be <= hi".
    """
    if not is_whole(v):
        fail(key, f"expected a whole number; got {v!r}")
    if lo is not None and v < lo:
        fail(key, f"must be >= {lo}; got {v!r}")
    if hi is not None and v > hi:
        fail(key, f"must be <= {hi:,}{why}; got {v:,}")
    return int(v)


def string(v, key: str, *, nonempty: bool = False) -> str:
    """Check a string.

    Parameters
    ----------
    v
        The value given.
    key : str
        Its key path.
    nonempty : bool, optional
        Require more than white space.

    Returns
    -------
    str
        ``v`` unchanged.

    Raises
    ------
    ConfigError
        "expected a string" or "expected a non-empty string".
    """
    if nonempty and (not isinstance(v, str) or not v.strip()):
        fail(key, f"expected a non-empty string; got {v!r}")
    if not isinstance(v, str):
        fail(key, f"expected a string; got {v!r}")
    return v


def boolean(v, key: str) -> bool:
    """Check ``true`` or ``false`` (not 0 or 1, not a string).

    Parameters
    ----------
    v
        The value given.
    key : str
        Its key path.

    Returns
    -------
    bool
        ``v`` unchanged.

    Raises
    ------
    ConfigError
        "expected true or false".
    """
    if not isinstance(v, bool):
        fail(key, f"expected true or false; got {v!r}")
    return v


def choice(v, key: str, allowed, what: str = "value") -> str:
    """Check that ``v`` is one of the names ``allowed``.

    Parameters
    ----------
    v
        The value given.
    key : str
        Its key path.
    allowed : iterable of str
        The valid names (a registry dict works: its keys).
    what : str, optional
        What the name names, for the message: "unknown <what> 'x' (did you mean
        'y'?); allowed: ...".

    Returns
    -------
    str
        ``v`` unchanged.
    """
    allowed = tuple(allowed)
    if not isinstance(v, str):
        fail(key, f"expected one of {', '.join(allowed)}; got {v!r}")
    if v not in allowed:
        fail(key, unknown_name(what, v, allowed))
    return v


def listed(v, key: str, *, scalar_ok: bool = True, what: str = "values") -> list:
    """Check a non-empty list (its items are the caller's to check).

    Parameters
    ----------
    v
        The value given.
    key : str
        Its key path.
    scalar_ok : bool, optional
        Accept a single value as the list ``[v]`` (``methods = "kgc"``).  A table is
        never a single value: the error names ``key`` itself, not an item ``key[0]``
        that the file does not have.
    what : str, optional
        What the list holds, for the message ("expected a list of <what>").

    Returns
    -------
    list

    Raises
    ------
    ConfigError
        "must not be empty", or "expected a list" (for a table, or any single value
        when ``scalar_ok`` is false).
    """
    if isinstance(v, list):
        if not v:
            fail(key, "must not be empty")
        return v
    if isinstance(v, dict):
        fail(key, f"expected a list of {what}; got a table {v!r}")
    if scalar_ok:
        return [v]
    fail(key, f"expected a list of {what}; got {v!r}")


def pair(v, key: str, *, form: str = "[lo, hi]", allow_inf: bool = False) -> list[float]:
    """Check two numbers ``[a, b]`` (their order is the caller's to check).

    Parameters
    ----------
    v
        The value given.
    key : str
        Its key path; the items are checked as ``key[0]`` and ``key[1]``.
    form : str, optional
        How the message spells the pair: "expected [lo, hi]; got ...".
    allow_inf : bool, optional
        Accept infinite items (an open bound).

    Returns
    -------
    list of float
        ``[a, b]``.

    Raises
    ------
    ConfigError
        "expected <form>", or an error of :func:`number` naming the item.
    """
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        fail(key, f"expected {form}; got {v!r}")
    return [number(x, f"{key}[{i}]", allow_inf=allow_inf) for i, x in enumerate(v)]


def check_keys(table, key: str | None, allowed, *, what: str = "key", hints=None,
               expected: str = "a table") -> dict:
    """Check that ``table`` is a dict whose keys are all in ``allowed``.

    Parameters
    ----------
    table
        The value given.
    key : str or None
        Its key path; an unknown key ``k`` is reported at ``<key>.<k>`` (at ``k``
        for the top level, ``key`` empty or None).
    allowed : iterable of str
        The valid keys.
    what : str, optional
        What a key is, for the message ("key", "figure key", "selection key").
    hints : dict, optional
        Key -> text to say instead of the did-you-mean suggestion for that unknown
        key (e.g. why a key that exists elsewhere is not allowed here).
    expected : str, optional
        What the value should be when it is not a table, for the message.

    Returns
    -------
    dict
        ``table`` unchanged.
    """
    if not isinstance(table, dict):
        fail(key, f"expected {expected}; got {table!r}")
    allowed = tuple(allowed)
    for k in table:
        if k not in allowed:
            where = f"{key}.{k}" if key else k
            if hints and k in hints:
                fail(where, f"unknown {what} {k!r}{hints[k]}; allowed: {', '.join(allowed)}")
            fail(where, unknown_name(what, k, allowed))
    return table
