"""``sphconv verify-method``: hold a method to the method contract (``sphconv.testing``)."""
from __future__ import annotations

import sys

import click

from sphconv.cli.common import echo_json
from sphconv.errors import UserError

__all__ = ["verify_method"]


@click.command("verify-method")
@click.argument("name")
@click.option("--dim", "dims", multiple=True, type=click.IntRange(1, 3),
              help="Check only this dimension (repeatable; default: every one it claims).")
@click.option("--json", "as_json", is_flag=True,
              help='Print {"method", "ok", "findings": [{check, where, ok, detail}]} as JSON.')
def verify_method(name, dims, as_json):
    """Check that method NAME honours the method contract; exit 1 if it does not.

    NAME is a built-in method, a user's method as "module:function" (the module
    importable from the working directory or PYTHONPATH), or the name an installed
    plugin registers.  Checked in each dimension it claims: reproduction of its
    declared degree at every particle on a lattice and on jittered particles, no
    flags on healthy supports, result shapes and dtypes, several fields at once,
    too_few_neighbours flags (NaN) on starved supports, the same bits on one and on
    all threads, and for a user's method its raw flags and NaN.  Each failure names
    the particle, its position, its error and tolerance.

    \b
    Example:
      sphconv verify-method cspm
      sphconv verify-method mymethods:my_correction --dim 2
    """
    import os

    from sphconv.plugin.run import get_method
    from sphconv.testing import check_method

    if os.getcwd() not in sys.path:  # "module:function" beside the user, as in a study
        sys.path.append(os.getcwd())
    try:
        get_method(name)
        report = check_method(name, dims=dims or None)
    except ValueError as e:
        raise UserError(str(e)) from None
    if as_json:
        echo_json(report.as_dict())
    else:
        click.echo(report.text(), nl=False)
    if not report.ok:
        sys.exit(1)
