"""Claims as data: the ``[[scenes.expect]]`` tables of a study, checked against its tables.

A scene states what the paper claims, and how to test it, as a list of tables::

    [[scenes.expect]]
    id = "fig2-w2-exact"
    claim = "The second-order kernel reproduces the quadratic's gradient to machine precision"
    kind = "exact"
    select = { method = "rk2", eta = [1.0, 2.0, 3.0] }

``sphconv check RESULTS_DIR`` evaluates every expectation on the run's tables
(:func:`check`), prints one block per claim (:func:`format_check`) and exits 1 if any
verdict is "fail".

The package: :mod:`~sphconv.claims.schema` (the vocabulary below and
:func:`validate_expectation`), :mod:`~sphconv.claims.kinds` (one function per kind,
:func:`evaluate`, :func:`check`; ``cheapest`` in :mod:`~sphconv.claims.cheapest`),
:mod:`~sphconv.claims.select` (selections and the texts of a verdict) and
:mod:`~sphconv.claims.report` (:func:`format_check`, :func:`markdown_report`).

Keys every kind accepts
-----------------------
* ``kind``    (required) one of the kinds below.
* ``claim``   (required) what the paper says, in a sentence.
* ``id``      a short name; default ``<scene>.<index>``.
* ``status``  "reproduced" (default), "not_reproduced" or "partial": what the author
  of the config found.  When the paper's claim fails, write the check for what WAS
  measured, set status to "not_reproduced" or "partial" and say what differs in
  ``note`` (required then).  The verdict always judges the check as written, so a
  "not_reproduced" claim that passes means the measured behaviour is still the one
  recorded; if the numbers move, it fails and someone has to look.
* ``note``    free text shown beside the verdict.

Selections
----------
``select`` is a table of series keys (function, function_name, method, kernel, kappa,
eta, layout, the layout parameters jitter, ratio, base and gap (named so also where the
tables hold them in one ``layout_params`` column; see :mod:`sphconv.analysis.series`), volumes,
box, cond_limit, singular, seed); each value is a scalar or a list of allowed values.  Numbers
match to a relative 1e-9, strings exactly.  A
missing ``select`` takes every case of the scene.  ``column`` picks the error column
(rmse, rmse_finite, rmse_interior, max_error, l1; default rmse).  ``dx`` restricts the
resolutions: a number, ``[lo, hi]`` (inclusive), or "finest" / "coarsest" (the finest
or coarsest dx of the selection).  Slope-based kinds (slope, not_converge, and
compare/best on a slope) use every dx and do not accept ``dx``.

A selection that matches nothing fails, and says which values the scene does have.

Kinds
-----
``slope``         every selected series' fitted slope lies in ``range = [lo, hi]``
                  (inclusive; ``inf``/``-inf`` allowed).  ``use = "fit"`` (default: the
                  fit window of sphconv.analysis.slopes) or ``"all"`` (the full-range slope).
                  ``ci = true`` asks the whole 95% interval to lie in the range.
``max_rmse``      every selected case has ``column`` <= ``max`` (NaN fails).
``exact``         machine-precision reproduction: every selected case has a finite
                  ``column`` <= ``max`` (if given) and <= ``floor_factor`` x its
                  roundoff_floor (if given; default 10 when ``max`` is absent, the
                  engine's definition of status "roundoff").
``agree``         the selected series agree across the values of ``across`` (default
                  "method") within each combination of the other keys (e.g. per eta):
                  ``factor`` bounds max/min of ``column`` at every common dx
                  (dx levels where a compared series is in round-off are left out: a
                  ratio of round-off noise means nothing), ``slope_tol`` bounds the
                  spread of their fitted slopes.  At least one of the two is needed;
                  a group with fewer than two series fails.
``singular``      ``expected = true`` (default): every selected case is flagged
                  singular (status "singular", or "fallback": flagged particles that
                  the fallback policy fixed, still counted); ``expected = false``: none
                  is.  (The select key ``singular`` is the policy, e.g. "fallback".)
``not_converge``  every selected series fails to converge: it has no slope because a
                  case is singular, non-finite or failed, or its fitted slope is below
                  ``below`` (default 0.5; ``use`` as for slope).  A series exact to
                  round-off converges; one with too few points is not evidence.
``compare``       series ``a`` beat series ``b``: ``quantity`` is "slope" (default),
                  "slope_all", an error column or "time_s"; ``relation`` "greater"
                  (default) or "less".  For slopes: a > b + margin (margin default 0);
                  for columns, at every common dx: a > margin * b, or a * margin < b
                  for "less" (margin default 1).  ``by = ["eta"]`` pairs a and b series
                  with equal values of those keys; without it every a meets every b.
``best``          among the selected series, the one whose ``across`` (default "eta")
                  equals ``expected`` is best, in each combination of the other keys:
                  the highest slope for quantity "slope"/"slope_all" (default "slope"),
                  the lowest value at every common dx for an error column or time_s.
``cheapest``      the value of ``across`` (default "method"; e.g. "eta") that reaches
                  ``target`` (an error value, required) most cheaply is one of
                  ``expected`` (a value or a list): among the selected seed-aggregated
                  points (broken statuses never count) whose ``column`` (or
                  ``quantity``, the same key here; default rmse) is <= ``target``, the
                  smallest time_s wins, per function as in cheapest.md.  ``measured``
                  names the winner (method, eta, dx, N, time) and the runner-up (the
                  fastest point of another ``across`` value) and says when the ranking
                  by time is unreliable (cheapest.md's marks).  A target nobody
                  reaches fails, with the smallest error reached.  Uses every dx.

Examples (one per kind)::

    [[scenes.expect]]
    kind = "slope"
    claim = "W1 converges at second order on the cubic"
    select = { method = "rk1", eta = 2.0 }
    range = [1.8, 2.2]

    [[scenes.expect]]
    kind = "max_rmse"
    claim = "kgc is accurate to 1e-4 at the finest level"
    select = { method = "kgc", eta = 2.0 }
    dx = "finest"
    max = 1e-4

    [[scenes.expect]]
    kind = "exact"
    claim = "W2 reproduces the quadratic's gradient to machine precision"
    select = { method = "rk2", eta = [1.0, 2.0, 3.0] }

    [[scenes.expect]]
    kind = "agree"
    claim = "The first-order corrections give almost the same RMSE and slope per eta"
    select = { method = ["kgc", "cgck", "rk1"], eta = [1.0, 2.0, 3.0] }
    across = "method"
    factor = 1.5
    slope_tol = 0.1

    [[scenes.expect]]
    kind = "singular"
    claim = "At eta = 0.5 W2 has too few neighbours"
    select = { method = "rk2", eta = 0.5 }

    [[scenes.expect]]
    kind = "not_converge"
    claim = "W2 does not converge at eta = 0.5"
    select = { method = "rk2", eta = 0.5 }

    [[scenes.expect]]
    kind = "compare"
    claim = "W2's RMSE slope is higher than W1's"
    a = { method = "rk2" }
    b = { method = "rk1" }
    by = ["eta"]

    [[scenes.expect]]
    kind = "best"
    claim = "eta = 3 is the best choice for W2"
    select = { method = "rk2" }
    across = "eta"
    expected = 3.0
    quantity = "rmse"
    dx = "finest"

    [[scenes.expect]]
    kind = "cheapest"
    claim = "In 2D, rk1 reaches an RMSE of 1e-6 at the least cost"
    target = 1e-6
    across = "method"
    expected = ["rk1", "kgc"]
"""
from __future__ import annotations

from sphconv.claims.schema import KINDS, SELECT_KEYS, STATUSES, validate_expectation

__all__ = ["KINDS", "STATUSES", "SELECT_KEYS", "validate_expectation", "evaluate", "check",
           "format_check", "markdown_report"]

# The evaluation (kinds, report) needs pandas; validating a study file needs only the
# schema.  Loading them on first use keeps `load_study` free of pandas and matplotlib.
_LAZY = {"check": "kinds", "evaluate": "kinds", "format_check": "report",
         "markdown_report": "report"}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
