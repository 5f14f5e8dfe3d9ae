"""The ``sphconv`` command: a thin click layer over config, study, store, analysis and plots.

Exit codes: 0 every case ran, 1 some case failed (or a claim failed, for ``check``),
2 a usage or configuration error (a damaged or foreign results folder, a path that
cannot be written as given), 3 the system refused a write (disk full, file-size limit,
read-only, permission: see sphconv.fileio; finished cases are kept and the lock is
released), 130 interrupted (finished cases are kept).
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import click

from .errors import UserError
from .limits import MAX_BUDGET_S, MAX_RETRIES, MAX_WORKERS
from .store import atomic_write

EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 1, 2, 130


class _Group(click.Group):
    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except UserError as e:
            click.echo(f"error: {e}", err=True)
            sys.exit(e.exit_code)
        except OSError as e:  # a read or write no site turned into a UserError: 2 or 3
            from .fileio import os_error

            err = os_error(e)
            click.echo(f"error: {err}", err=True)
            sys.exit(err.exit_code)


class _FiniteFloat(click.FloatRange):
    """A FloatRange that refuses NaN and inf (click's own lets NaN pass every bound)."""

    def convert(self, value, param, ctx):
        v = super().convert(value, param, ctx)
        if not math.isfinite(v):
            self.fail(f"{v!r} is not a finite number.", param, ctx)
        return v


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
@click.option("--budget", type=_FiniteFloat(min=0.0, max=MAX_BUDGET_S), default=None,
              help="Override every scene's timing budget in seconds (0: the quickest timing, the "
                   "minimum repeats of one call each, uncalibrated; for smoke runs).")
@click.option("--executor", type=click.Choice(["inprocess", "processes", "dask"]), default=None,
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
    from .config import load_study, reduced
    from .executors import make_executor
    from .store import Store
    from .runner import parse_particles_filter, run_study

    study = reduced(load_study(config), max_levels=max_levels, budget_s=budget)
    conds = parse_particles_filter(particles)
    root = Path(out or study.out or Path("results") / study.name)
    if max_levels is not None:  # never shrink the tables of a fuller run silently
        from .run_options import refuse_shrinking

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
    from . import compilenote
    from .progress import Progress
    from .runner import run_study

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


@main.command("list")
def list_cmd():
    """List the registered methods, kernels, test functions and layouts.

    \b
    Example:
      sphconv list
    """
    from .fields import FIELDS
    from .kernels import KERNELS
    from .methods import METHODS
    from .particles import LAYOUTS
    from .particles_nd import LAYOUTS_ND

    click.echo("methods (name, paper equation, exact polynomial degree, fewest neighbours, form, "
               "dimensions and engine):")
    for m in METHODS.values():
        deg = "none" if m.degree < 0 else str(m.degree)
        dims = ",".join(str(d) for d in m.dims)
        click.echo(f"  {m.name:<10} {m.equation:<34} degree {deg:<4} min nbrs {m.min_neighbours:<2} "
                   f"{m.form:<6} d={dims} {m.engine:<5} {m.description}")
    click.echo("\nkernels (name, natural kappa, 1D normalisation):")
    for k in KERNELS.values():
        click.echo(f"  {k.name:<15} kappa {k.kappa:<4g} sigma {k.sigma:<10.6g} {k.note}")
    click.echo("\nfunctions (name, dimensions, formula, parameters with defaults):")
    for f in FIELDS.values():
        dims = ",".join(str(d) for d in f.dims)
        click.echo(f"  {f.name:<6} d={dims:<5} {f.formula:<36} {f.params}")
    click.echo("\nlayouts (name, dimensions, parameters with defaults):")
    for name in dict.fromkeys([*LAYOUTS, *LAYOUTS_ND]):
        dims = ([1] if name in LAYOUTS else []) + list(LAYOUTS_ND[name].dims if name in
                                                       LAYOUTS_ND else ())
        params = {p.name: p.default for lay in (LAYOUTS.get(name), LAYOUTS_ND.get(name))
                  if lay is not None for p in lay.params}
        click.echo(f"  {name:<9} d={','.join(map(str, dims)):<5} {params}")


@main.command()
def info():
    """Print versions, CPU and thread count (what every manifest records).

    \b
    Example:
      sphconv info
    """
    from .machine import machine_info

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
    from .analysis import write_analysis
    from .plots import plot_results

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
def check(results_dir, exclude, report):
    """Check the claims (expectations) of the study against its tables; exit 1 if one fails.

    \b
    Example:
      sphconv check results/paper --report results/paper/report.md
    """
    from .claims import check as run_check, format_check, markdown_report

    root = Path(results_dir) if results_dir else _default_results()
    df = run_check(root)
    unknown = sorted(set(exclude) - set(df["id"])) if len(df) else sorted(exclude)
    if unknown:
        raise UserError(f"--exclude: no claim with id {', '.join(unknown)}; "
                        f"ids: {', '.join(df['id']) if len(df) else '(none)'}")
    if exclude:
        df = df[~df["id"].isin(exclude)].reset_index(drop=True)
    click.echo(format_check(df))
    if report:
        text = markdown_report(df)
        atomic_write(Path(report), lambda p: p.write_text(text))
    if (df["verdict"] == "fail").any():
        sys.exit(EXIT_FAILED)


@main.command()
@click.argument("results_dir", required=False, type=click.Path(file_okay=False),
                callback=_nonempty_path)
def matrix(results_dir):
    """Print the stability matrix (scene x method: worst status) and write stability.md.

    \b
    Example:
      sphconv run configs/stress.toml && sphconv matrix results/stress
    """
    from .stability import offset_table, stability_matrix
    from .store import read_cases

    root = Path(results_dir) if results_dir else _default_results()
    cases = read_cases(root)
    text = stability_matrix(cases)
    atomic_write(root / "stability.md", lambda p: p.write_text(text))
    click.echo(text)
    offsets = offset_table(cases)
    if offsets:
        atomic_write(root / "offset_digits.md", lambda p: p.write_text(offsets))
        click.echo(offsets)


if __name__ == "__main__":  # pragma: no cover
    main()
