"""``sphconv compare`` and ``sphconv merge``: results folders as data (issue 15, item 6).

Thin click layers over :mod:`sphconv.results.compare` and :mod:`sphconv.results.merge`; the rules
(what counts as a change, which row a merge keeps) are documented there.
"""
from __future__ import annotations

import sys

import click

from sphconv.results.compare import DEFAULT_ATOL, DEFAULT_RTOL
from sphconv.limits import MAX_ROWS
from sphconv.values import is_finite_real


class _Finite(click.FloatRange):
    """A FloatRange that refuses NaN and inf (click's own lets NaN pass every bound);
    the same rule as the ``_FiniteFloat`` of sphconv.cli.main, defined here so this module
    imports without the CLI."""

    def convert(self, value, param, ctx):
        v = super().convert(value, param, ctx)
        if not is_finite_real(v):
            self.fail(f"{v!r} is not a finite number.", param, ctx)
        return v


_RTOL_HELP = ("Relative tolerance of an error column (the default is three orders above the "
              "round-off differences between machines, far below a real change).")
_ATOL_HELP = ("Absolute floor of an error column (each row's round-off floor applies as "
              "well, unless --no-roundoff-floor).")


def _nonempty(ctx, param, value):
    """Refuse an empty path argument: it would silently mean the current folder."""
    values = value if isinstance(value, tuple) else (value,)
    if any(v is not None and not str(v).strip() for v in values):
        raise click.BadParameter("a path is empty; name a results folder", ctx, param)
    return value


@click.command("compare")
@click.argument("a", type=click.Path(file_okay=False), callback=_nonempty)
@click.argument("b", type=click.Path(file_okay=False), callback=_nonempty)
@click.option("--rtol", type=_Finite(min=0.0), default=DEFAULT_RTOL, show_default=True,
              help=_RTOL_HELP)
@click.option("--atol", type=_Finite(min=0.0), default=DEFAULT_ATOL, show_default=True,
              help=_ATOL_HELP)
@click.option("--roundoff-floor/--no-roundoff-floor", default=True, show_default=True,
              help="Treat differences below the larger of the two rows' roundoff_floor as "
                   "equal (digits below round-off are noise).")
@click.option("--time-ratio", type=_Finite(min=1.0, min_open=True), default=None, metavar="R",
              help="Also compare run time: a case more than R times slower in B (samples not "
                   "overlapping) is a change; faster is reported only. Off by default.")
@click.option("--strict", is_flag=True,
              help="Cases found in only one folder are a change too (default: listed only).")
@click.option("--limit", type=click.IntRange(min=1, max=MAX_ROWS), default=20,
              show_default=True,
              help="Lines per list in the text report (the rest are counted).")
@click.option("--json", "as_json", is_flag=True,
              help="Print one JSON document on stdout instead of the text (shape: see above).")
def compare_cmd(a, b, rtol, atol, roundoff_floor, time_ratio, strict, limit, as_json):
    """Compare the results folders A and B case by case; exit 1 if something changed.

    Cases are matched by scene and case columns (not case_id, which also hashes the
    code version).  A matched case has changed when an error column (rmse,
    rmse_finite, rmse_interior, rmse_face, rmse_edge_corner, max_error, l1) differs
    beyond max(atol, rtol * max(|a|, |b|), round-off floor) (NaN equals NaN only), a
    flag count (n_nonfinite, n_singular, n_few, n_overflow, n_illcond, n_fixed)
    differs, or its status or fallback differs (roundoff and ok count as one status
    when the errors agree).  Run time only with --time-ratio.  Cases of one folder
    only are listed, and are a change with --strict.

    Exit codes: 0 nothing changed beyond tolerance, 1 something did, 2 bad input (a
    folder missing, not a results folder, unreadable, or no case in common).

    \b
    --json prints {"a": {...}, "b": {...}, "options": {...}, "changed": [...],
    "slower": [...], "faster": [...], "only_a": [...], "only_b": [...],
    "summary": {n_matched, n_changed, n_slower, n_faster, n_only_a, n_only_b,
    any_change}}; a changed entry is {case (scene and case columns), case_id_a,
    case_id_b, changes: [{column, kind (error, count, status, time), a, b, rel}]}
    (NaN as null).  The exit code is the same with or without --json.

    \b
    Example: gate a change of method in CI against the committed results
      sphconv run configs/paper.toml --out /tmp/new --max-levels 6 --budget 0
      sphconv compare results/paper /tmp/new    # exit 1 names what moved
      sphconv compare results/paper /tmp/new --rtol 1e-6 --time-ratio 1.5 --json
    """
    from sphconv.cli.main import EXIT_FAILED, _echo_json
    from sphconv.results.compare import compare_folders, comparison_document, format_comparison

    options = {"rtol": rtol, "atol": atol, "time_ratio": time_ratio,
               "roundoff_floor": roundoff_floor}
    ma, mb, cmp = compare_folders(a, b, strict=strict, **options)
    if as_json:
        _echo_json(comparison_document(a, b, ma, mb, cmp, options))
    else:
        click.echo(format_comparison(a, b, ma, mb, cmp, options, limit=limit))
    if cmp.any_change:
        sys.exit(EXIT_FAILED)


@click.command("merge")
@click.argument("out", type=click.Path(file_okay=False), callback=_nonempty)
@click.argument("sources", nargs=-1, required=True, type=click.Path(file_okay=False),
                callback=_nonempty)
@click.option("--force", is_flag=True,
              help="Write into a non-empty OUT, replacing its tables, manifest and cache "
                   "(nothing else in it is deleted).")
@click.option("--allow-different-studies", is_flag=True,
              help="Merge folders of different studies (a scene name they share must have "
                   "one definition).")
@click.option("--on-conflict", type=click.Choice(["refuse", "first"]), default="refuse",
              show_default=True,
              help="A case in several sources whose errors, flag counts or status disagree "
                   "beyond tolerance: refuse the merge, or keep the first source's row.")
@click.option("--rtol", type=_Finite(min=0.0), default=DEFAULT_RTOL, show_default=True,
              help="Relative tolerance of the duplicate check (as in `sphconv compare`).")
@click.option("--atol", type=_Finite(min=0.0), default=DEFAULT_ATOL, show_default=True,
              help="Absolute floor of the duplicate check (as in `sphconv compare`).")
def merge_cmd(out, sources, force, allow_different_studies, on_conflict, rtol, atol):
    """Merge the results folders SOURCES (e.g. from several machines) into OUT.

    OUT gets the union of the sources' rows, one per case (scene and case columns),
    with a column `source` naming the folder each row came from (each row also
    records its host and code_version), a manifest that lists every source's
    manifest (machine, versions, config) under "merged", and a case cache.  A case
    found in several sources keeps the first source's row; the others must agree
    with it within the tolerance of `sphconv compare` (--on-conflict first: keep it
    anyway).  The sources must be of one study unless --allow-different-studies.
    OUT must be new or empty unless --force; the sources are never changed.

    `sphconv plot OUT`, `sphconv check OUT` and `sphconv matrix OUT` work on the
    result.  `sphconv run CONFIG --out OUT` reuses every merged case its code still
    keys and writes the tables of CONFIG's cases as a run does (host kept per row,
    the source column and the merged list gone): give it the whole study's config.

    \b
    Example: a study split over two machines, then checked as one
      sphconv merge results/tiny results/tiny-hostA results/tiny-hostB
      sphconv check results/tiny && sphconv plot results/tiny
    """
    from sphconv.results.merge import merge_folders

    s = merge_folders(out, sources, force=force, allow_different_studies=allow_different_studies,
                      on_conflict=on_conflict, rtol=rtol, atol=atol)
    for note in s.notes:
        click.echo(f"note: {note}", err=True)
    if s.conflicts:
        click.echo(f"warning: {len(s.conflicts)} case(s) disagreed between sources; kept the "
                   "first source's row (listed under merged.conflicts in the manifest)", err=True)
    kept = ", ".join(f"{n} from {name}" for name, n in s.kept.items())
    click.echo(f"{s.n_rows} cases ({kept}; {s.duplicates} duplicate(s) dropped) -> {s.out}")
