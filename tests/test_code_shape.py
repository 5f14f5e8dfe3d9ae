"""The code stays in pieces a new maintainer can read: no function of sphconv/ over 80
lines unless its docstring says why (a paragraph beginning "Why this is long:"), as an
unrolled jitted loop may need to.  Modules are split by concept, not by size, so there
is no cap on a module's length (tests/test_imports.py holds the concepts apart: no
import cycle, no private name across packages)."""
import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "sphconv"
MAX_FUNCTION_LINES = 80
MARK = "Why this is long:"
SOURCES = sorted(PACKAGE.rglob("*.py"))


def _excused(node) -> bool:
    doc = ast.get_docstring(node) or ""
    return MARK in doc


def _problems(text: str) -> list[str]:
    """What breaks the limit in a module's source text (empty if nothing does)."""
    problems = []
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            length = node.end_lineno - node.lineno + 1
            if length > MAX_FUNCTION_LINES and not _excused(node):
                problems.append(f"{node.name} (line {node.lineno}) has {length} lines")
    return problems


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_function_sizes(path):
    problems = _problems(path.read_text())
    assert not problems, (f"{path.relative_to(PACKAGE.parent)}: " + "; ".join(problems)
                          + f" (limit {MAX_FUNCTION_LINES} lines; split it, or explain in "
                          f"the docstring with {MARK!r})")


def test_the_size_check_can_fail():
    """Negative control: the same check flags a long function and lets it pass once
    its docstring says why; a long module of short functions passes."""
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_FUNCTION_LINES))
    assert _problems(f"def f():\n{body}\n") == ["f (line 1) has 81 lines"]
    assert _problems(f'def f():\n    """{MARK} unrolled."""\n{body}\n') == []
    module = "\n".join(f"def f{i}():\n    return {i}" for i in range(600))
    assert _problems(module) == []


def test_every_package_says_what_it_is():
    """Each package's __init__ has a docstring that states its contract (more than a
    placeholder line)."""
    thin = [str(p.relative_to(PACKAGE.parent)) for p in PACKAGE.rglob("__init__.py")
            if len((ast.get_docstring(ast.parse(p.read_text())) or "").split()) < 12]
    assert thin == [], f"packages without a real docstring: {thin}"
