"""The ``sphconv`` command: a thin click layer over config, study, store, analysis and plots.

Exit codes: 0 every case ran, 1 some case failed (or a claim failed, for ``check``),
2 a usage or configuration error (a damaged or foreign results folder, a path that
cannot be written as given), 3 the system refused a write (disk full, file-size limit,
read-only, permission: see sphconv.results.fileio; finished cases are kept and the lock is
released), 130 interrupted (finished cases are kept).
"""
from __future__ import annotations

import sys
from pathlib import Path

import click

from sphconv.cli.common import EXIT_FAILED, EXIT_INTERRUPTED, FiniteFloat, echo_json
from sphconv.cli.init import init
from sphconv.cli.methods import verify_method
from sphconv.cli.results import compare_cmd, merge_cmd
from sphconv.config.run_table import EXECUTORS
from sphconv.errors import UserError
from sphconv.limits import MAX_BUDGET_S, MAX_RETRIES, MAX_WORKERS
from sphconv.results.fileio import WriteError
from sphconv.results.store import atomic_write

class _Group(click.Group):
    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except UserError as e:
            click.echo(f"error: {e}", err=True)
            sys.exit(e.exit_code)
        except OSError as e:  # a read or write no site turned into a UserError: 2 or 3
            from sphconv.results.fileio import os_error

            err = os_error(e)
            click.echo(f"error: {err}", err=True)
            sys.exit(err.exit_code)


def _nonempty_path(ctx, param, value):
    """Refuse an empty path option: it would silently mean the default folder."""
    if value is not None and not str(value).strip():
        raise click.BadParameter("the path is empty; name a path or leave the option out",
                                 ctx, param)
    return value


def _default_results() -> Path:
    found = sorted((p for p in Path("results").glob("*/manifest.json") if p.is_file()),
                   key=lambda p: p.stat().st_mtime)
    if not found:
        raise UserError("no results folder given and none found under results/; "
                        "run `sphconv run CONFIG` first or name the folder")
    return found[-1].parent


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="sphconv")
def main():
    """Benchmark corrected SPH kernel gradients: run studies, plot them, check claims.

    \b
    Example:
      sphconv run configs/paper.toml     # compute results/paper/cases.parquet
      sphconv plot results/paper         # figures into results/paper/figures
      sphconv check results/paper        # verify the claims in the config
    """


@main.command()
@click.argument("config", type=click.Path(dir_okay=False))
@click.option("--out", "out", type=click.Path(file_okay=False), default=None,
              callback=_nonempty_path,
              help="Results folder (default: the study's `out`, else results/<study name>).")
@click.option("--force", is_flag=True, help="Recompute every case, ignoring the cache.")
@click.option("--dry-run", is_flag=True, help="List the cases and which would run; compute nothing.")
@click.option("--quiet", "-q", is_flag=True,
              help="Print nothing but errors (no progress, notes, warnings or summary).")
@click.option("--particles", default=None, metavar="SELECT",
              help="Also write per-particle values for the cases matching SELECT: 'all' or "
                   "key=value pairs, e.g. 'method=rk2,eta=3,dx=0.025'.")
@click.option("--threads", type=click.IntRange(min=1), default=None,
              help="Numba threads (default: all cores).")
@click.option("--allow-large", is_flag=True,
              help="Run even when the memory estimate exceeds half of the available memory.")
@click.option("--max-levels", type=click.IntRange(min=1), default=None,
              help="Keep only the N coarsest dx levels of every scene (a reduced run).")
@click.option("--budget", type=FiniteFloat(min=0.0, max=MAX_BUDGET_S), default=None,
              help="Override every scene's timing budget in seconds (0: the quickest timing, the "
                   "minimum repeats of one call each, uncalibrated; for smoke runs).")
@click.option("--executor", type=click.Choice(EXECUTORS), default=None,
              help="Where cases run: in this process (default), a local pool of worker "
              "processes, or a dask cluster (pip install 'sphconv[dask]'); the study's [run] "
              "table may set it.")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Dask scheduler address, e.g. tcp://HOST:8786, or the JSON file of `dask "
                   "scheduler --scheduler-file` (default: start a local cluster of --jobs worker "
                   "processes).")
@click.option("--jobs", "-j", type=click.IntRange(min=1, max=MAX_WORKERS), default=None,
              help="Worker processes for --executor processes, or for the local dask cluster "
                   "(default: one per core).")
@click.option("--threads-per-worker", type=click.IntRange(min=1, max=MAX_WORKERS), default=None,
              help="Numba threads per case on a worker (default: the host's cores divided by the "
                   "cases it runs at once, at least 1).")
@click.option("--exclusive-timing/--shared-timing", default=None,
              help="Run one case per worker at a time (dask: workers need --resources timing=1; "
                   "processes: single-threaded workers, one per core).")
@click.option("--retries", type=click.IntRange(min=0, max=MAX_RETRIES), default=None,
              help="Times a case whose worker was lost (or whose task raised) is run again before "
                   "it is recorded as failed (default 1).")
def run(config, out, force, dry_run, quiet, particles, threads, allow_large, max_levels, budget,
        executor, scheduler, jobs, threads_per_worker, exclusive_timing, retries):
    """Run the study in CONFIG (a TOML file) and write tidy tables of error and run time.

    Cases already in the cache with the same parameters and code version are
    not recomputed; an interrupted run resumes where it stopped.

    \b
    Example:
      sphconv run configs/smoke.toml --out /tmp/smoke
      sphconv run configs/paper.toml --dry-run
      sphconv run configs/paper.toml --executor processes --jobs 4
      sphconv run configs/paper.toml --executor dask --scheduler tcp://HOST:8786
    """
    from sphconv.config.load import load_study, reduced
    from sphconv.run.executors import make_executor
    from sphconv.results.store import Store
    from sphconv.run.options import parse_particles_filter
    from sphconv.run.runner import run_study

    study = reduced(load_study(config), max_levels=max_levels, budget_s=budget)
    conds = parse_particles_filter(particles)
    root = Path(out or study.out or Path("results") / study.name)
    if max_levels is not None:  # never shrink the tables of a fuller run silently
        from sphconv.run.options import refuse_shrinking

        refuse_shrinking(study, root, max_levels)
    _set_threads(threads)
    kind, opts = _executor_options(study, executor=executor, scheduler=scheduler, jobs=jobs,
                                   threads_per_worker=threads_per_worker,
                                   exclusive_timing=exclusive_timing, retries=retries)
    executor = make_executor(kind, echo=_stderr(quiet), **opts)
    store = Store(root)
    if dry_run:  # list the cases and which would run (the requested output: stdout)
        run_study(study, store, dry_run=True, force=force, particles=conds, echo=click.echo)
        return
    summary = _run_locked(study, store, quiet, force=force, particles=conds,
                          allow_large=allow_large, executor=executor)
    _report(summary, root, quiet)


def _stderr(quiet):
    """Where notes, warnings and progress go: stderr, or nowhere with --quiet."""
    return (lambda *a, **k: None) if quiet else (lambda m: click.echo(m, err=True))


def _run_locked(study, store, quiet, **options):
    """``run_study`` holding the results folder's lock, with a progress display and the
    compile notes on stderr (none with --quiet)."""
    from sphconv import compilenote
    from sphconv.run.progress import Progress
    from sphconv.run.runner import run_study

    with store:
        progress = None if quiet else Progress()
        echo = progress.note if progress is not None else _stderr(quiet)
        compilenote.set_notifier(None if quiet else echo)
        try:
            return run_study(study, store, echo=echo, progress=progress, **options)
        finally:
            compilenote.set_notifier(None)
            if progress is not None:
                progress.finish()


def _set_threads(threads):
    """Apply ``--threads`` (None: leave Numba's default, all cores)."""
    if threads is None:
        return
    import numba

    if threads > numba.config.NUMBA_NUM_THREADS:
        raise UserError(f"--threads {threads} is more than the {numba.config.NUMBA_NUM_THREADS} "
                        "threads Numba was started with")
    numba.set_num_threads(threads)


def _executor_options(study, **given):
    """``(kind, options)`` for ``make_executor``: each option from the command line, else
    from the study's ``[run]`` table, else its default."""
    opts = {k: (v if v is not None else study.run.get(k)) for k, v in given.items()}
    kind = opts.pop("executor") or "inprocess"
    opts["exclusive_timing"] = bool(opts["exclusive_timing"])
    opts["retries"] = 1 if opts["retries"] is None else opts["retries"]
    return kind, opts


def _report(summary, root, quiet):
    """Print the summary of a run (stdout; nothing with --quiet) and exit with its code
    (see the module docstring); a failure is reported on stderr even with --quiet."""
    if not quiet:
        click.echo(f"{summary.n_cases} cases: {summary.n_run} computed, {summary.n_cached} "
                   f"from cache, {summary.n_failed} failed -> {root}")
    if summary.interrupted:
        sys.exit(EXIT_INTERRUPTED)
    if summary.n_failed:
        click.echo(f"{summary.n_failed} case(s) failed; see the status and message columns "
                   f"of {root / 'cases.csv'}", err=True)
        sys.exit(EXIT_FAILED)


_JSON_HELP = "Print one JSON document on stdout instead of the text (shape: see above)."


def _registry() -> dict:
    """What ``sphconv list`` shows, as data (the shape in its help)."""
    from sphconv.fields.registry import FIELDS
    from sphconv.kernels import KERNELS
    from sphconv.methods import METHODS
    from sphconv.particles import LAYOUTS_ND, layouts_in
    LAYOUTS = layouts_in(1)

    from sphconv.plugin.run import installed_methods

    methods = [{"name": m.name, "equation": m.equation,
                "degree": None if m.degree < 0 else int(m.degree),
                "min_neighbours": int(m.min_neighbours), "form": m.form, "dims": list(m.dims),
                "engine": m.engine, "description": m.description}
               for m in [*METHODS.values(), *installed_methods()]]
    kernels = [{"name": k.name, "kappa": k.kappa, "sigma": k.sigma, "note": k.note}
               for k in KERNELS.values()]
    functions = [{"name": f.name, "dims": list(f.dims), "formula": f.formula,
                  "params": dict(f.params)} for f in FIELDS.values()]
    layouts = []
    for name in dict.fromkeys([*LAYOUTS, *LAYOUTS_ND]):
        dims = ([1] if name in LAYOUTS else []) + list(LAYOUTS_ND[name].dims if name in
                                                       LAYOUTS_ND else ())
        params = {p.name: p.default for lay in (LAYOUTS.get(name), LAYOUTS_ND.get(name))
                  if lay is not None for p in lay.params}
        layouts.append({"name": name, "dims": dims, "params": params})
    return {"methods": methods, "kernels": kernels, "functions": functions, "layouts": layouts}


@main.command("list")
@click.option("--json", "as_json", is_flag=True, help=_JSON_HELP)
def list_cmd(as_json):
    """List the registered methods (with installed plugins), kernels, test functions and
    layouts.

    \b
    --json prints {"methods": [...], "kernels": [...], "functions": [...],
    "layouts": [...]}, one object per entry:
      methods:   name, equation, degree (exactly reproduced polynomial degree;
                 null: none), min_neighbours, form, dims, engine, description
      kernels:   name, kappa (natural support radius / h), sigma (1D
                 normalisation), note
      functions: name, dims, formula, params (parameter -> default)
      layouts:   name, dims, params (parameter -> default)

    \b
    Example:
      sphconv list
      sphconv list --json
    """
    reg = _registry()
    if as_json:
        echo_json(reg)
        return
    click.echo("methods (name, paper equation, exact polynomial degree, fewest neighbours, form, "
               "dimensions and engine):")
    for m in reg["methods"]:
        deg = "none" if m["degree"] is None else str(m["degree"])
        dims = ",".join(str(d) for d in m["dims"])
        click.echo(f"  {m['name']:<10} {m['equation']:<34} degree {deg:<4} min nbrs "
                   f"{m['min_neighbours']:<2} {m['form']:<6} d={dims} {m['engine']:<5} "
                   f"{m['description']}")
    click.echo("\nkernels (name, natural kappa, 1D normalisation):")
    for k in reg["kernels"]:
        click.echo(f"  {k['name']:<15} kappa {k['kappa']:<4g} sigma {k['sigma']:<10.6g} "
                   f"{k['note']}")
    click.echo("\nfunctions (name, dimensions, formula, parameters with defaults):")
    for f in reg["functions"]:
        dims = ",".join(str(d) for d in f["dims"])
        click.echo(f"  {f['name']:<6} d={dims:<5} {f['formula']:<36} {f['params']}")
    click.echo("\nlayouts (name, dimensions, parameters with defaults):")
    for lay in reg["layouts"]:
        click.echo(f"  {lay['name']:<9} d={','.join(map(str, lay['dims'])):<5} {lay['params']}")


@main.command()
@click.option("--json", "as_json", is_flag=True, help=_JSON_HELP)
def info(as_json):
    """Print versions, CPU and thread count (what every manifest records).

    --json prints the same fields as one JSON object (the machine_info dict of
    sphconv.results.machine: name -> value; a value that is unknown here is null).

    \b
    Example:
      sphconv info
      sphconv info --json
    """
    from sphconv.results.machine import machine_info

    if as_json:
        echo_json(machine_info())
        return
    for k, v in machine_info().items():
        click.echo(f"{k:>16}: {v}")


@main.command()
@click.argument("results_dir", required=False, type=click.Path(file_okay=False),
                callback=_nonempty_path)
@click.option("--format", "formats", multiple=True, type=click.Choice(["png", "pdf", "svg"]),
              default=("png", "pdf"), show_default=True, help="Figure formats (repeatable).")
def plot(results_dir, formats):
    """Draw the figures of a finished run (and write its slopes table).

    RESULTS_DIR defaults to the most recently written folder under results/.

    \b
    Example:
      sphconv plot results/paper --format png --format svg
    """
    from sphconv.analysis.write import write_analysis
    from sphconv.plots.draw import plot_results

    root = Path(results_dir) if results_dir else _default_results()
    write_analysis(root)
    for path in plot_results(root, formats=tuple(formats)):
        click.echo(str(path))


@main.command()
@click.argument("results_dir", required=False, type=click.Path(file_okay=False),
                callback=_nonempty_path)
@click.option("--exclude", multiple=True, metavar="ID",
              help="Leave out the claim with this id (repeatable), e.g. for a reduced run.")
@click.option("--report", type=click.Path(dir_okay=False), default=None,
              callback=_nonempty_path,
              help="Also write the reproduction report (Markdown) to this file.")
@click.option("--json", "as_json", is_flag=True, help=_JSON_HELP)
def check(results_dir, exclude, report, as_json):
    """Check the claims (expectations) of the study against its tables; exit 1 if one fails.

    The claim table (one row per claim: scene, id, claim, kind, expected, measured,
    verdict, status, note; after --exclude) is also written as claims.csv in
    RESULTS_DIR; where the folder cannot be written a warning says so and the check
    still exits by its verdicts (--report, asked for, is an error then: exit 3, or 2
    for a path that is wrong as given).

    \b
    --json prints {"claims": [...], "summary": {...}} instead of the text:
      claims:  one object per row of claims.csv (the nine columns above)
      summary: n_claims, n_pass, n_fail, and status: {"reproduced": n,
               "partial": n, "not_reproduced": n} (the statuses as recorded)
    The exit code is the same with or without --json.

    \b
    Example:
      sphconv check results/paper --report results/paper/report.md
      sphconv check results/paper --json
    """
    from sphconv.claims import check as run_check, format_check, markdown_report

    root = Path(results_dir) if results_dir else _default_results()
    df = run_check(root)
    unknown = sorted(set(exclude) - set(df["id"])) if len(df) else sorted(exclude)
    if unknown:
        raise UserError(f"--exclude: no claim with id {', '.join(unknown)}; "
                        f"ids: {', '.join(df['id']) if len(df) else '(none)'}")
    if exclude:
        df = df[~df["id"].isin(exclude)].reset_index(drop=True)
    if as_json:
        echo_json(_check_document(df))
    else:
        click.echo(format_check(df))
    try:  # a by-product: a read-only results folder is still checked
        atomic_write(root / "claims.csv", lambda p: _claims_frame(df).to_csv(p, index=False))
    except WriteError as e:
        click.echo(f"warning: {e}; the check above is complete, only claims.csv is not "
                   "written", err=True)
    if report:
        text = markdown_report(df)
        atomic_write(Path(report), lambda p: p.write_text(text))
    if len(df) and (df["verdict"] == "fail").any():
        sys.exit(EXIT_FAILED)


#: The columns of claims.csv and of the rows of ``check --json``, in order.
CLAIM_COLUMNS = ("scene", "id", "claim", "kind", "expected", "measured", "verdict", "status",
                 "note")


def _claims_frame(df):
    """The claim table with exactly :data:`CLAIM_COLUMNS` (an empty check: no rows)."""
    import pandas as pd

    if df.empty:
        return pd.DataFrame(columns=list(CLAIM_COLUMNS))
    return df[list(CLAIM_COLUMNS)]


def _check_document(df) -> dict:
    """``check --json``'s document: {"claims": rows, "summary": counts} (see its help)."""
    from sphconv.claims.schema import STATUSES

    rows = _claims_frame(df).to_dict(orient="records")
    n_fail = sum(r["verdict"] == "fail" for r in rows)
    status = {s: sum(r["status"] == s for r in rows) for s in STATUSES}
    return {"claims": rows, "summary": {"n_claims": len(rows), "n_pass": len(rows) - n_fail,
                                        "n_fail": n_fail, "status": status}}


@main.command()
@click.argument("results_dir", required=False, type=click.Path(file_okay=False),
                callback=_nonempty_path)
def matrix(results_dir):
    """Print the stability matrix (scene x method: worst status) and write stability.md.

    \b
    Example:
      sphconv run configs/stress.toml && sphconv matrix results/stress
    """
    from sphconv.analysis.stability import offset_table, stability_matrix
    from sphconv.results.store import read_cases

    root = Path(results_dir) if results_dir else _default_results()
    cases = read_cases(root)
    text = stability_matrix(cases)
    atomic_write(root / "stability.md", lambda p: p.write_text(text))
    click.echo(text)
    offsets = offset_table(cases)
    if offsets:
        atomic_write(root / "offset_digits.md", lambda p: p.write_text(offsets))
        click.echo(offsets)


# The commands defined in their own modules (init, compare, merge, verify-method).
for _command in (init, compare_cmd, merge_cmd, verify_method):
    main.add_command(_command)

if __name__ == "__main__":  # pragma: no cover
    main()
