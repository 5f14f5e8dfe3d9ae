"""The series keys as the readers of the tables (claims and figures) name them.

A series is what :data:`sphconv.results.schema.SERIES_KEYS` holds fixed.  Readers show and
select series by those keys, with one exception: the parameters of a layout, which
the tables hold in one JSON column ``layout_params`` (schema version 2; one column
each, jitter, ratio, base and gap, before).  :data:`LAYOUT_PARAM_KEYS` is the one
place that names them for the readers: :func:`reader_keys` puts these names in the
place of ``layout_params`` and :func:`expand_layout_params` adds them as columns, so a
claim says ``select = { jitter = 0.25 }`` and a legend reads ``jitter=0.25``.
"""
from __future__ import annotations

import json

from sphconv.results.schema import SERIES_KEYS
from sphconv.particles import layout_param_defaults
from sphconv.util import fmt_value

__all__ = ["LAYOUT_PARAM_KEYS", "LAYOUT_PARAMS_COLUMN", "reader_keys", "expand_layout_params",
           "key_text"]

#: The layout parameters a selection may name and a legend may show: every parameter
#: of every layout of the registry (sphconv.particles.LAYOUTS), in registry order.
LAYOUT_PARAM_KEYS = tuple(layout_param_defaults())
#: The JSON column that may hold them ({"jitter": 0.25, ...}).
LAYOUT_PARAMS_COLUMN = "layout_params"


def reader_keys(drop=("scene",)) -> tuple[str, ...]:
    """SERIES_KEYS without ``drop``, with ``layout_params`` spelt as LAYOUT_PARAM_KEYS.

    Parameters
    ----------
    drop : iterable of str, optional
        Keys to leave out (default the scene, which readers select separately).

    Returns
    -------
    tuple of str
        In the order of SERIES_KEYS; each layout parameter once.
    """
    out = []
    for k in SERIES_KEYS:
        names = LAYOUT_PARAM_KEYS if k == LAYOUT_PARAMS_COLUMN else (k,)
        out += [n for n in names if n not in drop and n not in out]
    return tuple(out)


def expand_layout_params(df):
    """``df`` with a column per layout parameter parsed from ``layout_params``.

    Parameters
    ----------
    df : pandas.DataFrame
        A cases, points or slopes table.

    Returns
    -------
    pandas.DataFrame
        ``df`` itself when it has no ``layout_params`` column; otherwise a copy with a
        column for each name of LAYOUT_PARAM_KEYS that it lacks (NaN where a row's
        layout has no such parameter).  Columns it already has are kept as they are.
    """
    if LAYOUT_PARAMS_COLUMN not in df.columns:
        return df
    missing = [k for k in LAYOUT_PARAM_KEYS if k not in df.columns]
    if not missing:
        return df
    parsed = [json.loads(s) if isinstance(s, str) and s else {} for s in df[LAYOUT_PARAMS_COLUMN]]
    new = {k: [p.get(k, float("nan")) for p in parsed] for k in missing}
    return df.assign(**new)


def key_text(key: str, value) -> str:
    """A series key's value as a label shows it: ``fmt_value``, and a ``box`` (JSON
    ``[[a_0, b_0], ...]``) with its numbers in %g, e.g. ``[[0, 2], [0, 1]]``."""
    if key == "box" and isinstance(value, str) and value.startswith("["):
        return fmt_value(json.loads(value))
    return fmt_value(value)
