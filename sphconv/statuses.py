"""The one vocabulary of outcomes: per-particle flags, per-case statuses, claim statuses.

Every module that writes, orders or explains one of these names imports it from here.

Particle flags (int8, one per particle, written by the gradient routines)
--------------------------------------------------------------------------
0 ok, 1 too few neighbours for the method, 2 singular (a zero or non-positive pivot),
3 ill-conditioned (scaled condition number above ``cond_limit``), 4 overflow (the
method's arithmetic left float64 although nothing was singular: field values near the
largest double, or a spacing so small that ``f / h`` overflows; set by the API after
every routine, ``sphconv.api.checks.flag_overflow``).  A flagged particle's gradient is NaN
unless the scene's singular policy gives it a counted value.

Case statuses (one per row of the tables), best first
-----------------------------------------------------
``STATUSES`` is the single order used everywhere a worst status is taken (the
stability matrix, the aggregation of seeds in the analysis):

    roundoff < ok < fallback < singular < overflow < nonfinite < failed

``roundoff`` is ranked *better* than ``ok``: both are finite everywhere, and
``roundoff`` is the stronger statement (the error is at the round-off floor).  So
a point with one seed above the floor is ``ok``, and a stability-matrix cell is
``roundoff`` only when every case of it is.

Claim statuses (what a study records about one of the paper's claims)
--------------------------------------------------------------------
``CLAIM_STATUSES``: reproduced, not_reproduced, partial.
"""
from __future__ import annotations

__all__ = [
    "FLAG_OK", "FLAG_FEW", "FLAG_SINGULAR", "FLAG_ILLCOND", "FLAG_OVERFLOW", "FLAG_NAMES",
    "STATUSES", "STATUS_LEGEND", "BROKEN_STATUSES", "ROUNDOFF_FACTOR", "status_rank",
    "worst_status", "CLAIM_STATUSES",
]

FLAG_OK, FLAG_FEW, FLAG_SINGULAR, FLAG_ILLCOND, FLAG_OVERFLOW = 0, 1, 2, 3, 4
FLAG_NAMES = {FLAG_OK: "ok", FLAG_FEW: "too_few_neighbours", FLAG_SINGULAR: "singular",
              FLAG_ILLCOND: "ill_conditioned", FLAG_OVERFLOW: "overflow"}

#: Case statuses, best first (see the module docstring for why roundoff precedes ok).
STATUSES = ("roundoff", "ok", "fallback", "singular", "overflow", "nonfinite", "failed")
STATUS_LEGEND = {
    "roundoff": "every particle finite; error within 10x of the estimated round-off floor",
    "ok": "every particle finite; error above the round-off floor",
    "fallback": "some particles flagged, given a value by the scene's singular policy (counted)",
    "singular": "some particles flagged (too few neighbours, singular or ill-conditioned): "
                "NaN there, counted",
    "overflow": "some particles flagged because the method's sums overflowed float64 (field "
                "values near the largest double, or a spacing below what float64 resolves): "
                "NaN there, counted",
    "nonfinite": "a non-finite gradient that no flag explains (a bug if it ever appears)",
    "failed": "the case raised an exception (message recorded); the run went on",
}
#: A case (and a fitted point) is ``roundoff`` when its error is at most this many times
#: its estimated round-off floor: the floor is an order-of-magnitude estimate, and 10
#: covers its constant while staying far below any truncation error that is resolved.
ROUNDOFF_FACTOR = 10.0
#: Statuses whose error is not a finite number at every particle: never fitted.
BROKEN_STATUSES = ("singular", "overflow", "nonfinite", "failed")

CLAIM_STATUSES = ("reproduced", "not_reproduced", "partial")

_RANK = {s: i for i, s in enumerate(STATUSES)}


def status_rank(status: str) -> int:
    """Position of ``status`` in ``STATUSES`` (0 best); ValueError for an unknown one."""
    try:
        return _RANK[status]
    except KeyError:
        raise ValueError(f"unknown status {status!r}; allowed: {', '.join(STATUSES)}") from None


def worst_status(statuses) -> str:
    """The worst of an iterable of statuses (ValueError if it is empty)."""
    return STATUSES[max(status_rank(s) for s in statuses)]
