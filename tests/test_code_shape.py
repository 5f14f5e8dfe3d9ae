"""The code stays in pieces a new maintainer can read: no module of sphconv/ over 500
lines and no function over 80, unless its docstring says why (a paragraph beginning
"Why this is long:"), as an unrolled jitted loop may need to."""
import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "sphconv"
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 80
MARK = "Why this is long:"
SOURCES = sorted(PACKAGE.rglob("*.py"))


def _excused(node) -> bool:
    doc = ast.get_docstring(node) or ""
    return MARK in doc


def _problems(text: str) -> list[str]:
    """What breaks the limits in a module's source text (empty if nothing does)."""
    tree = ast.parse(text)
    problems = []
    n_lines = len(text.splitlines())
    if n_lines > MAX_MODULE_LINES and not _excused(tree):
        problems.append(f"module has {n_lines} lines")
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            length = node.end_lineno - node.lineno + 1
            if length > MAX_FUNCTION_LINES and not _excused(node):
                problems.append(f"{node.name} (line {node.lineno}) has {length} lines")
    return problems


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_module_and_function_sizes(path):
    problems = _problems(path.read_text())
    assert not problems, (f"{path.relative_to(PACKAGE.parent)}: " + "; ".join(problems)
                          + f" (limit {MAX_MODULE_LINES}/{MAX_FUNCTION_LINES}; split it, or "
                          f"explain in the docstring with {MARK!r})")


def test_the_size_check_can_fail():
    """Negative control: the same check flags a long function and a long module, and
    lets them pass once their docstring says why."""
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_FUNCTION_LINES))
    assert _problems(f"def f():\n{body}\n") == ["f (line 1) has 81 lines"]
    assert _problems(f'def f():\n    """{MARK} unrolled."""\n{body}\n') == []
    module = "\n".join(f"x{i} = {i}" for i in range(MAX_MODULE_LINES + 1))
    assert _problems(module) == [f"module has {MAX_MODULE_LINES + 1} lines"]
    assert _problems(f'"""{MARK} generated."""\n' + module) == []
