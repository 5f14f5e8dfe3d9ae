"""Options of ``sphconv run`` checked against the study and its results folder.

Contract
--------
* :func:`parse_particles_filter` reads ``--particles``: ``all`` or ``key=value`` pairs
  joined by commas.  Every key must be a case column or a layout parameter, and every
  value must be one the key can take (a registered method, kernel, function, layout,
  volume rule or singular policy; a finite number for a number column; a whole
  number for ``seed``; what the layout parameter's own check allows), else UserError
  (exit 2) naming the selector and the allowed names, the closest one suggested.
* :func:`select_particles` gives the cases a selector picks, and refuses (UserError)
  one that picks none, naming the condition and the values this study has for it.
* :func:`refuse_shrinking` refuses a reduced run (``--max-levels``) into a folder
  whose tables hold rows the reduced run would not write again (a finished full
  run, say): the tables are never shrunk silently.
"""
from __future__ import annotations

import math

from sphconv.errors import UserError
from sphconv.util import did_you_mean, fmt_value, unknown_name
from sphconv.values import is_finite_real

__all__ = ["parse_particles_filter", "matches", "select_particles", "refuse_shrinking"]


def _name_choices() -> dict:
    """Case column -> the names its value may take: the registries', the installed
    plugins' and the file layout (a user's ``"module:function"`` passes :func:`_value`
    by its form)."""
    from sphconv.fields.registry import FIELDS
    from sphconv.kernels import KERNELS
    from sphconv.methods import METHODS
    from sphconv.particles.files import FILE_LAYOUT
    from sphconv.particles import LAYOUTS_ND, layouts_in
    LAYOUTS = layouts_in(1)
    from sphconv.plugin.discover import entry_point_names
    from sphconv.api.policy import POLICIES

    return {"method": [*METHODS, *entry_point_names()], "kernel": KERNELS,
            "function_name": FIELDS, "layout": [*dict.fromkeys([*LAYOUTS, *LAYOUTS_ND]),
                                                FILE_LAYOUT],
            "volumes": ("uniform", "voronoi", "shepard", "file"), "singular": POLICIES}


def _layout_params() -> dict:
    """Layout parameter name -> its ``LayoutParam`` (the first layout declaring it)."""
    from sphconv.particles import LAYOUTS_ND, layouts_in
    LAYOUTS = layouts_in(1)

    out: dict = {}
    for lay in (*LAYOUTS.values(), *LAYOUTS_ND.values()):
        for p in lay.params:
            out.setdefault(p.name, p)
    return out


def _value(key: str, value: str, dtype: str | None, param) -> str:
    """``value`` normalised for :func:`matches`, or UserError saying what ``key`` takes."""
    where = f"--particles: {key}={value}"
    names = _name_choices().get(key)
    if not value:
        raise UserError(f"{where}: the value is empty")
    if names is not None:
        from sphconv.plugin.discover import is_spec

        if key in ("method", "function_name") and is_spec(value):
            return value  # a user's method or function
        if value not in names:
            raise UserError(f"--particles: {unknown_name(key, value, names)}")
        return value
    if param is not None:  # a layout parameter: its own check says what it allows
        number = isinstance(param.default, (int, float))
        try:
            checked = param.check(_number(where, value) if number else value)
        except ValueError as e:
            raise UserError(f"{where}: {e}") from None
        return repr(checked) if number else str(checked)
    if dtype == "float":
        return repr(_number(where, value))
    if dtype == "int":
        try:
            return str(int(value))
        except ValueError:
            raise UserError(f"{where}: expected a whole number") from None
    return value


def _number(where: str, value: str) -> float:
    try:
        v = float(value)
    except ValueError:
        raise UserError(f"{where}: expected a number") from None
    if not is_finite_real(v):
        raise UserError(f"{where}: expected a finite number")
    return v


def parse_particles_filter(text: str | None):
    """The conditions of a ``--particles`` value (see the module docstring).

    Parameters
    ----------
    text : str or None
        ``None`` (no per-particle values), ``"all"``, or ``key=value`` pairs joined by
        commas, e.g. ``"method=rk2,eta=3,dx=0.025"``; the keys are the case columns and
        the layout parameters (``jitter=0.25`` matches the cases whose layout takes that
        jitter).

    Returns
    -------
    list of (str, str) or None
        ``None``, ``[]`` for ``all``, else the (key, normalised value) pairs.

    Raises
    ------
    UserError
        Naming the selector and what its key takes.
    """
    from sphconv.results.schema import COLUMNS

    if text is None:
        return None
    if text.strip() == "all":
        return []
    dtypes = {c.name: c.dtype for c in COLUMNS if c.group == "case"}
    params = _layout_params()
    names = sorted(set(dtypes) | set(params))
    conds = []
    for part in text.split(","):
        if "=" not in part:
            raise UserError(f"--particles: expected key=value pairs or 'all'; got {part!r}")
        k, v = (s.strip() for s in part.split("=", 1))
        if k not in names:
            raise UserError(f"--particles: {unknown_name('key', k, names)}")
        conds.append((k, _value(k, v, dtypes.get(k), params.get(k))))
    return conds


def _ident(case) -> dict:
    return {**case.layout_kwargs, **case.columns()}


def _holds(have, value: str) -> bool:
    if isinstance(have, float):
        try:
            return math.isclose(have, float(value), rel_tol=1e-12)
        except ValueError:
            return False
    return str(have) == value


def matches(case, conditions) -> bool:
    """Whether ``case`` meets every (key, value) condition (numbers to 1e-12 relative)."""
    ident = _ident(case)
    return all(_holds(ident.get(key), value) for key, value in conditions)


def select_particles(conditions, cases) -> set:
    """The cases of ``cases`` that ``conditions`` (of :func:`parse_particles_filter`)
    pick: none for ``None``, all for ``[]``.

    Raises
    ------
    UserError
        When conditions are given and no case meets them all: naming the first
        condition no case meets, with the values the study has for its key (the
        closest suggested), or saying that they meet nowhere together.
    """
    if conditions is None:
        return set()
    hit = {c for c in cases if matches(c, conditions)}
    if hit or not conditions:
        return hit
    idents = [_ident(c) for c in cases]
    for key, value in conditions:
        if not any(_holds(i.get(key), value) for i in idents):
            values = [i[key] for i in idents if i.get(key) is not None]
            have = sorted({fmt_value(v, 12) for v in values})
            numeric = bool(values) and isinstance(values[0], float)
            shown = fmt_value(float(value), 12) if numeric else value
            raise UserError(
                f"--particles: no case of this study has {key}={shown}"
                f"{did_you_mean(shown, have)}; its {key} values: "
                f"{', '.join(have) if have else '(none: no layout of the study takes it)'}")
    together = ", ".join(f"{k}={v}" for k, v in conditions)
    raise UserError(f"--particles: each of {together} holds for some case, but no case "
                    "meets them all together")


def refuse_shrinking(study, root, max_levels: int) -> None:
    """UserError when the tables in ``root`` hold rows that ``study`` (reduced to
    ``max_levels`` dx levels) would not write again: a reduced run into a folder
    holding a full run would silently replace the full tables by fewer rows.

    Rows are compared by scene and case columns (not ``case_id``, which hashes the
    code version).  A folder with no readable table has nothing to lose: no error.
    """
    from sphconv.results.schema import CASE_COLUMNS
    from sphconv.results.store import read_cases
    from sphconv.run.study import expand

    try:
        have = read_cases(root)
    except UserError:
        return
    rows, _ = expand(study)
    want = {(scene, *(case.columns()[c] for c in CASE_COLUMNS)) for scene, case in rows}
    cols = ["scene", *CASE_COLUMNS]
    if not set(cols) <= set(have.columns):
        return
    kept = sum(1 for r in have[cols].astype(object).itertuples(index=False, name=None)
               if r in want)
    dropped = len(have) - kept
    if dropped:
        raise UserError(
            f"{root} holds tables of {len(have)} rows; this reduced run (--max-levels "
            f"{max_levels}) would shrink them to {len(rows)}, dropping {dropped} it does not "
            "compute. Run the reduced study into another folder (--out), or run it without "
            "--max-levels")
