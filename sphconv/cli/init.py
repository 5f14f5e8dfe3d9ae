"""``sphconv init``: write one of the example studies shipped with the package.

The studies are package data, ``sphconv/templates/<name>.toml`` (read with
:mod:`importlib.resources`, so they are found in an installed wheel or a zip as well as
in a checkout).  :data:`TEMPLATES` names them, one line each; a test keeps it and the
files in step, and keeps ``templates/paper.toml`` byte-identical to configs/paper.toml.

Contract of ``sphconv init [--template NAME] [--force] [DEST]``:

* writes the template's bytes unchanged to DEST, else ``<NAME>.toml`` in the working
  directory (DEST an existing folder: ``DEST/<NAME>.toml``);
* refuses (exit 2, a message saying ``--force``) when that file exists, unless
  ``--force``; the write is atomic (a failure leaves no part of a file);
* prints the file written and the commands that run, plot and check it from the working
  directory: ``sphconv run DEST``, then ``plot`` and ``check`` of the folder ``run``
  writes (``results/<study name>`` below the working directory, or the study's ``out``);
* ``--list`` prints the templates, one line each, and writes nothing.
"""
from __future__ import annotations

import shlex
import sys
from importlib import resources
from pathlib import Path

import click

from sphconv.errors import UserError
from sphconv.results.fileio import atomic_write

__all__ = ["TEMPLATES", "DEFAULT_TEMPLATE", "template_bytes", "results_folder", "init"]

#: name -> what the template is, in one line (``sphconv init --list`` and the help).
TEMPLATES = {
    "smoke": "1D: W1 against W2 on a cubic, 20 cases, 2 claims (seconds)",
    "paper": "the paper's 1D study, full size: figures 2, 3a, 3b, its claims (~1 min)",
    "2d": "2D: kgc, rk1, rk2 on a quadratic, error maps, 2 claims (~20 s, compiling)",
}
DEFAULT_TEMPLATE = "smoke"


def template_bytes(name: str) -> bytes:
    """The bytes of the shipped template ``name`` (a key of :data:`TEMPLATES`)."""
    if name not in TEMPLATES:
        raise KeyError(name)
    return resources.files("sphconv").joinpath("templates").joinpath(f"{name}.toml").read_bytes()


def results_folder(text: str) -> str:
    """Where ``sphconv run`` (without ``--out``) writes the study in the TOML ``text``,
    relative to the working directory as the CLI resolves it: the study's ``out``, else
    ``results/<study name>``."""
    if sys.version_info >= (3, 11):
        import tomllib
    else:                                   # pragma: no cover - Python 3.10
        import tomli as tomllib
    study = tomllib.loads(text).get("study", {})
    return str(study.get("out") or Path("results") / study["name"])


def _help() -> str:
    """The command's help text, with one line per template of :data:`TEMPLATES`."""
    rows = "\n".join(f"  {n:<6} {line}" for n, line in TEMPLATES.items())
    return (
        "Write an example study (a TOML file) to start from, then print how to run it.\n\n"
        "DEST defaults to <template>.toml in the working directory (a folder: the file "
        "goes in it). An existing file is kept unless --force is given.\n\n"
        f"\b\nTemplates:\n{rows}\n\n"
        "\b\nExample:\n"
        "  sphconv init                        # writes smoke.toml\n"
        "  sphconv init --template 2d mine.toml\n"
        "  sphconv init --list\n")


def _echo_next(dest: Path, text: str):
    """Print the commands that run, plot and check the study written to ``dest``."""
    out = results_folder(text)
    q = shlex.quote
    steps = [(f"sphconv run {q(str(dest))}", f"tables into {out}/"),
             (f"sphconv plot {q(out)}", f"figures into {out}/figures/"),
             (f"sphconv check {q(out)}", "the study's claims; exit 1 if one fails")]
    width = max(len(cmd) for cmd, _ in steps)
    click.echo("next:")
    for cmd, what in steps:
        click.echo(f"  {cmd:<{width}}   # {what}")


@click.command("init", help=_help())
@click.argument("dest", required=False, type=click.Path())
@click.option("--template", "-t", "name", type=click.Choice(list(TEMPLATES)),
              default=DEFAULT_TEMPLATE, show_default=True, help="Which example study.")
@click.option("--force", is_flag=True, help="Overwrite DEST if it exists.")
@click.option("--list", "list_only", is_flag=True, help="List the templates and exit.")
def init(dest, name, force, list_only):
    """Write the template ``name`` to ``dest`` (contract: the module docstring); a
    refused overwrite or an empty DEST is a UserError (exit 2), a refused write
    :func:`~sphconv.results.fileio.atomic_write`'s error (exit 2 or 3)."""
    if list_only:
        for n, line in TEMPLATES.items():
            click.echo(f"{n:<6} {line}")
        return
    if dest is not None and not str(dest).strip():
        raise UserError("DEST is empty; name a file or leave it out (default: "
                        f"{name}.toml)")
    path = Path(dest) if dest else Path(f"{name}.toml")
    if path.is_dir():
        path = path / f"{name}.toml"
    if path.exists() and not force:
        raise UserError(f"{path} exists; not overwritten. Pass --force to replace it, or "
                        f"name another file: sphconv init --template {name} OTHER.toml")
    data = template_bytes(name)
    atomic_write(path, lambda p: p.write_bytes(data))
    click.echo(f"wrote {path} (template {name}: {TEMPLATES[name]})")
    _echo_next(path, data.decode("utf-8"))
