"""The ``[run]`` table of a study file: where its cases run, and the names of the
executors.

:data:`EXECUTORS` is the one list of executor names: the study reader checks
``run.executor`` against it, the command line offers it (``--executor``) and
:func:`sphconv.run.executors.make_executor` builds one of them.  It lives here, below
the run package, so that reading a study never imports the code that runs it.
"""
from __future__ import annotations

from sphconv.limits import MAX_RETRIES, MAX_WORKERS
from sphconv.values import boolean, check_keys, choice, integer, string

__all__ = ["EXECUTORS", "run_table"]

#: The executors a study may name (``[run] executor``, ``--executor``): in this
#: process, a local pool of worker processes, or a dask cluster (sphconv.run.executors).
EXECUTORS = ("inprocess", "processes", "dask")


def run_table(raw) -> dict:
    """The ``[run]`` table of a study, checked: a dict of the keys given (command-line
    options win over it).  ``executor`` one of :data:`EXECUTORS`, ``scheduler`` a string,
    ``jobs`` and ``threads_per_worker`` in [1, MAX_WORKERS], ``retries`` in [0,
    MAX_RETRIES], ``exclusive_timing`` true or false; ConfigError at ``run.<key>``
    otherwise."""
    check_keys(raw, "run", ("executor", "scheduler", "jobs", "threads_per_worker",
                            "exclusive_timing", "retries"))
    out = {}
    if "executor" in raw:
        out["executor"] = choice(raw["executor"], "run.executor", EXECUTORS, "executor")
    if "scheduler" in raw:
        out["scheduler"] = string(raw["scheduler"], "run.scheduler")
    for k in ("jobs", "threads_per_worker"):
        if k in raw:
            out[k] = integer(raw[k], f"run.{k}", lo=1, hi=MAX_WORKERS,
                             why=" (sphconv.limits.MAX_WORKERS)")
    if "retries" in raw:
        out["retries"] = integer(raw["retries"], "run.retries", lo=0, hi=MAX_RETRIES,
                                 why=" (sphconv.limits.MAX_RETRIES)")
    if "exclusive_timing" in raw:
        out["exclusive_timing"] = boolean(raw["exclusive_timing"], "run.exclusive_timing")
    return out
