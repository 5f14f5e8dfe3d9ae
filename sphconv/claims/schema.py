"""The vocabulary of an expectation (``[[scenes.expect]]``) and its validation.

:func:`validate_expectation` checks one table against :data:`KINDS` and the keys each
kind takes, and returns it normalised with the defaults filled in; every error names
the key path (e.g. ``scenes[1].expect[0].range``).  The keys and kinds are explained
in the docstring of :mod:`sphconv.claims`.
"""
from __future__ import annotations

from sphconv.results.schema import ERROR_COLUMNS
from sphconv.analysis.series import reader_keys
from sphconv.statuses import CLAIM_STATUSES
from sphconv.values import (boolean, check_keys, choice, fail, is_finite_real, is_real, number, pair,
                            string)

__all__ = ["check_scene_expectations", "KINDS", "STATUSES", "SELECT_KEYS", "GROUP_KEYS",
           "QUANTITIES", "SLOPE_QUANTITIES",
           "validate_expectation"]

STATUSES = CLAIM_STATUSES
#: Keys a selection may name: the series keys (layout parameters by name, see
#: sphconv.analysis.series) and two that vary within a series.
SELECT_KEYS = reader_keys() + ("function_name", "seed")
#: Keys that tell series apart (``across``, ``by``, the groups of agree and best).
GROUP_KEYS = reader_keys()
QUANTITIES = ("slope", "slope_all", *ERROR_COLUMNS, "time_s")
SLOPE_QUANTITIES = ("slope", "slope_all")
_COMMON = ("kind", "claim", "id", "status", "note")


# ------------------------------------------------------------------ value validators
# Each takes (value, key) and returns the value normalised.


def _scalar(v, key):
    if not (isinstance(v, str) or is_finite_real(v)):
        fail(key, f"expected a string or a number; got {v!r}")
    return v


def _select(v, key):
    check_keys(v, key, SELECT_KEYS, what="selection key",
               expected='a table like { method = "rk2", eta = [1.0, 2.0] }')
    out = {}
    for k, val in v.items():
        if isinstance(val, (list, tuple)):
            if not val:
                fail(f"{key}.{k}", "expected a value or a non-empty list of values; got []")
            out[k] = [_scalar(x, f"{key}.{k}[{i}]") for i, x in enumerate(val)]
        else:
            out[k] = _scalar(val, f"{key}.{k}")
    return out


def _scalars(v, key):
    """One string or number, or a non-empty list of them (the values that may win)."""
    if isinstance(v, (list, tuple)):
        if not v:
            fail(key, "expected a value or a non-empty list of values; got []")
        return [_scalar(x, f"{key}[{i}]") for i, x in enumerate(v)]
    return _scalar(v, key)


def _range(v, key):
    lo, hi = pair(v, key, form="[lo, hi]", allow_inf=True)
    if lo > hi:
        fail(key, f"expected lo <= hi; got [{lo!r}, {hi!r}]")
    return [lo, hi]


def _dx(v, key):
    if isinstance(v, str):
        return choice(v, key, ("finest", "coarsest"), "dx")
    if is_real(v):
        return [number(v, key, positive=True)] * 2
    rng = _range(v, key)
    if not (rng[0] >= 0 and rng[1] > 0):
        fail(key, f"dx bounds must be >= 0 and hi > 0; got {v!r}")
    return rng


def _group_key(v, key):
    return choice(v, key, GROUP_KEYS, "series key")


def _key_list(v, key):
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, (list, tuple)):
        fail(key, f"expected a list of series keys; got {v!r}")
    return [_group_key(x, f"{key}[{i}]") for i, x in enumerate(v)]


def _one_of(allowed, what):
    return lambda v, key: choice(v, key, allowed, what)


def _nonneg(v, key):
    return number(v, key, lo=0.0)


def _positive(v, key):
    return number(v, key, positive=True)


_column = _one_of(ERROR_COLUMNS, "error column")
_use = _one_of(("fit", "all"), "slope fit")
_quantity = _one_of(QUANTITIES, "quantity")

# kind -> (validators of its own keys, required keys, defaults)
_SPEC = {
    "slope": ({"select": _select, "column": _column, "range": _range, "use": _use,
               "ci": boolean}, ("range",), {"column": "rmse", "use": "fit", "ci": False}),
    "max_rmse": ({"select": _select, "column": _column, "dx": _dx, "max": _nonneg},
                 ("max",), {"column": "rmse"}),
    "exact": ({"select": _select, "column": _column, "dx": _dx, "max": _nonneg,
               "floor_factor": _positive}, (), {"column": "rmse"}),
    "agree": ({"select": _select, "column": _column, "dx": _dx, "across": _group_key,
               "factor": _positive, "slope_tol": _nonneg},
              (), {"column": "rmse", "across": "method"}),
    "singular": ({"select": _select, "dx": _dx, "expected": boolean}, (), {"expected": True}),
    "not_converge": ({"select": _select, "column": _column, "use": _use,
                      "below": lambda v, k: number(v, k)},
                     (), {"column": "rmse", "use": "fit", "below": 0.5}),
    "compare": ({"a": _select, "b": _select, "column": _column, "dx": _dx,
                 "quantity": _quantity, "relation": _one_of(("greater", "less"), "relation"),
                 "by": _key_list, "margin": _nonneg},
                ("a", "b"), {"column": "rmse", "quantity": "slope", "relation": "greater",
                             "by": []}),
    "best": ({"select": _select, "column": _column, "dx": _dx, "across": _group_key,
              "expected": _scalar, "quantity": _quantity},
             ("expected",), {"column": "rmse", "across": "eta", "quantity": "slope"}),
    # quantity is another name of column here (an error column): stored as column
    "cheapest": ({"select": _select, "column": _column, "quantity": _column,
                  "across": _group_key, "expected": _scalars, "target": _positive},
                 ("target", "expected"), {"column": "rmse", "across": "method"}),
}
#: The kinds of expectation, in the order the docstring of sphconv.claims explains them.
KINDS = tuple(_SPEC)


# ------------------------------------------------------------------ validation


def validate_expectation(entry, key: str) -> dict:
    """Check one ``[[scenes.expect]]`` table and return it normalised.

    Parameters
    ----------
    entry : dict
        The table as read from TOML (or from a manifest, already normalised).
    key : str
        Its key path, e.g. ``scenes[1].expect[0]``.

    Returns
    -------
    dict
        kind, claim, status, note (``""`` when absent), id (when given) and the keys
        of the kind, with its defaults filled in.  Idempotent: a normalised entry
        validates to itself.

    Raises
    ------
    ConfigError
        With ``key`` set to the offending key (no file path), for an unknown kind
        or key, a missing key, or a value of the wrong type.
    """
    kind = _kind(entry, key)
    validators, required, defaults = _SPEC[kind]
    allowed = (*_COMMON, *validators)
    check_keys(entry, key, allowed, hints={"dx": f" (kind {kind!r} uses every dx)"})
    out = _common_keys(entry, key, kind)
    for k in required:
        if k not in entry:
            fail(key, f"kind {kind!r} needs {k!r}")
    for k, fn in validators.items():
        if k in entry:
            out[k] = fn(entry[k], f"{key}.{k}")
        elif k in defaults:
            out[k] = defaults[k]
    _check_combination(out, key, entry)
    return out


def _kind(entry, key) -> str:
    if not isinstance(entry, dict):
        fail(key, f"expected a table ([[scenes.expect]]); got {entry!r}")
    kind = entry.get("kind")
    if kind is None:
        fail(key, f"missing kind; one of {', '.join(KINDS)}")
    return choice(kind, f"{key}.kind", KINDS, "kind")


def _common_keys(entry, key, kind) -> dict:
    """kind, claim, id, status and note: the keys every kind takes."""
    if "claim" not in entry:
        fail(key, "missing claim: say in a sentence what the paper claims")
    out = {"kind": kind, "claim": string(entry["claim"], f"{key}.claim", nonempty=True)}
    if entry.get("id") is not None:
        out["id"] = string(entry["id"], f"{key}.id", nonempty=True)
    out["status"] = choice(entry.get("status", "reproduced"), f"{key}.status", STATUSES,
                           "status")
    note = entry.get("note")
    if note not in (None, ""):
        note = string(note, f"{key}.note", nonempty=True)
    if out["status"] != "reproduced" and not note:
        fail(f"{key}.note", f"status = {out['status']!r} needs a note saying what was measured")
    out["note"] = note or ""
    return out


def _check_combination(out, key, entry):
    """Rules between keys: agree needs a bound; slope quantities use every dx; margin;
    cheapest's quantity is its column."""
    kind = out["kind"]
    if kind == "cheapest" and "quantity" in out:
        q = out.pop("quantity")
        if "column" in entry and out["column"] != q:
            fail(f"{key}.quantity", f"quantity {q!r} and column {out['column']!r} name two "
                                    "error columns; give one")
        out["column"] = q
    if kind == "agree" and "factor" not in out and "slope_tol" not in out:
        fail(key, "kind 'agree' needs factor (ratio of errors) or slope_tol (slope spread), "
                  "or both")
    if kind in ("compare", "best"):
        slope_q = out["quantity"] in SLOPE_QUANTITIES
        if slope_q and "dx" in out:
            fail(f"{key}.dx", f"quantity {out['quantity']!r} uses every dx; drop dx")
        if kind == "compare":
            out.setdefault("margin", 0.0 if slope_q else 1.0)
            if not slope_q and out["margin"] <= 0:
                fail(f"{key}.margin", "margin is a factor for column quantities; give > 0")


def check_scene_expectations(i: int, scene: dict) -> None:
    """The ``check_scene`` of :func:`sphconv.results.store.read_manifest` for a reader
    that checks claims: every expectation of scene ``i`` validated
    (:func:`validate_expectation`); a ConfigError naming the entry otherwise."""
    for j, e in enumerate(scene.get("expect") or []):
        validate_expectation(e, f"scenes[{i}].expect[{j}]")
