"""What the commands of ``sphconv`` share: exit codes, strict JSON output, a finite float.

The modules of sphconv.cli import these from here; :mod:`sphconv.cli.main` assembles
the command group from the commands of :mod:`sphconv.cli.init`,
:mod:`sphconv.cli.methods` and :mod:`sphconv.cli.results`, none of which imports
:mod:`sphconv.cli.main`.
"""
from __future__ import annotations

import json
import math

import click

from sphconv.values import is_finite_real

__all__ = ["EXIT_FAILED", "EXIT_USAGE", "EXIT_INTERRUPTED", "FiniteFloat", "json_value",
           "echo_json"]

#: Exit codes beside 0 (success) and 3 (a refused write, sphconv.results.fileio): 1 some
#: case or claim failed (or a comparison found a change), 2 a usage or configuration
#: error, 130 interrupted.
EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 1, 2, 130


class FiniteFloat(click.FloatRange):
    """A FloatRange that refuses NaN and inf (click's own lets NaN pass every bound)."""

    def convert(self, value, param, ctx):
        v = super().convert(value, param, ctx)
        if not is_finite_real(v):  # the one rule of sphconv.values
            self.fail(f"{v!r} is not a finite number.", param, ctx)
        return v


def json_value(v):
    """``v`` as plain JSON data: dicts, lists and tuples element by element, NumPy scalars
    as Python ones, a non-finite number (NaN, inf, -inf) as None (JSON null; strict JSON
    has no such number), anything else not JSON-native as its str."""
    if isinstance(v, dict):
        return {str(k): json_value(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [json_value(x) for x in v]
    if hasattr(v, "item") and not isinstance(v, (str, bytes)):  # a NumPy scalar
        v = v.item()
    if v is None or isinstance(v, (bool, int, str)):
        return v
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    return str(v)


def echo_json(doc):
    """Print ``doc`` on stdout as one JSON document (:func:`json_value`; strict JSON)."""
    click.echo(json.dumps(json_value(doc), indent=2, allow_nan=False))
