"""Keep the README's generated blocks equal to the files in results/ that they show.

A block is the text between ``<!-- BEGIN name -->`` and ``<!-- END name -->``;
``BLOCKS`` maps each name to the generated file it shows.  ``python -m tools.readme``
rewrites the blocks whose files exist (``make paper``, ``make stress`` and
``make bench`` call it); tests/test_readme.py checks that they agree.
"""
from __future__ import annotations

import re
import sys
from pathlib import Path

from sphconv.errors import UserError
from sphconv.results.fileio import atomic_write_text, read_text

BLOCKS = {
    "paper-report": "results/paper/report.md",
    "paper-cheapest": "results/paper/cheapest.md",
    "paper2d-report": "results/paper2d/report.md",
    "paper2d-cheapest": "results/paper2d/cheapest.md",
    "paper3d-report": "results/paper3d/report.md",
    "paper3d-cheapest": "results/paper3d/cheapest.md",
    "stability": "results/stress/stability.md",
    "offset-digits": "results/stress/offset_digits.md",
    "stability-nd": "results/stress_nd/stability.md",
    "bench-targets": "results/bench/targets.md",
    "cspm-methods": "results/cspm/methods.md",
    "cspm-report": "results/cspm/report.md",
}
#: Blocks generated from the code itself rather than from a results file.
CODE_BLOCKS = {
    "columns": ("sphconv.results.schema", "column_reference"),
}


def code_block(name: str) -> str:
    """The text of the code-generated block ``name`` (a key of :data:`CODE_BLOCKS`)."""
    import importlib

    module, func = CODE_BLOCKS[name]
    return getattr(importlib.import_module(module), func)().rstrip("\n") + "\n"


def _pattern(name):
    return re.compile(rf"(<!-- BEGIN {re.escape(name)} -->\n)(.*?)(<!-- END {re.escape(name)} -->)",
                      re.S)


def block(text: str, name: str) -> str | None:
    """The body of the generated block ``name`` of a README.

    Parameters
    ----------
    text : str
        The README's text.
    name : str
        A block name (a key of :data:`BLOCKS`).

    Returns
    -------
    str or None
        The text between the block's BEGIN and END lines (each line ending with a
        newline), or None when the README has no such block.
    """
    m = _pattern(name).search(text)
    return None if m is None else m.group(2)


def splice(text: str, root: Path) -> str:
    """The README's text with each generated block replaced by the file it shows.

    Parameters
    ----------
    text : str
        The README's text.
    root : Path
        The repository root, which the paths of :data:`BLOCKS` are relative to.

    Returns
    -------
    str
        ``text`` with the body of every block whose file exists set to that file's
        text (with one final newline); blocks whose file is missing are left as
        they are.
    """
    bodies = {name: (lambda p=root / rel: read_text(p, "write it again").rstrip("\n") + "\n")
              for name, rel in BLOCKS.items() if (root / rel).exists()}
    bodies.update({name: (lambda n=name: code_block(n)) for name in CODE_BLOCKS})
    for name, body in bodies.items():
        pattern = _pattern(name)
        if pattern.search(text):
            text = pattern.sub(lambda m, b=body(): m.group(1) + b + m.group(3), text)
    return text


def main(argv=None):
    """``python -m tools.readme [ROOT]``: rewrite the README's generated blocks.

    Parameters
    ----------
    argv : list of str, optional
        ``[ROOT]``, the repository root (default the current folder).

    Writes ``ROOT/README.md`` (atomically) only when a block changed, and says so.  A
    missing, unreadable or unwritable file: the message on stderr and exit 2 or 3, as
    ``sphconv`` (see sphconv.results.fileio).
    """
    root = Path(argv[0] if argv else ".")
    readme = root / "README.md"
    try:
        old = read_text(readme, "run this from the repository root or name it")
        new = splice(old, root)
        if new != old:
            atomic_write_text(readme, new, "run this again")
            print(f"updated the generated blocks of {readme}")
    except UserError as e:  # a missing or unwritable file: the message, no traceback
        print(f"error: {e}", file=sys.stderr)
        sys.exit(e.exit_code)


if __name__ == "__main__":
    main(sys.argv[1:])
