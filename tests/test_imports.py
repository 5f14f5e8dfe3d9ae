"""The package's imports run one way and keep private names at home.

* No import cycle among sphconv's modules.  Every import counts, wherever it stands
  (module level, inside a function, at the bottom of a file): a lazy import that keeps a
  cycle from failing at import time is still a cycle in the design.  Only imports under
  ``if TYPE_CHECKING:`` are left out, since they never run.
* No cycle among the packages either (api, kernels, ...; a ground-floor module is a
  package of its own): the packages form layers, each importing only those below it.
* No ``_private`` name is imported from another package: a name used across packages is
  part of its package's face and is named as such.  The packages are the folders of
  sphconv/ (api, kernels, methods, ...); each ground-floor module (util, statuses, ...)
  is a package of its own.  Tests may import private names: they test the insides.

Both checks are run on the real package and, as negative controls, on small synthetic
module sets that must fail them.
"""
from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "sphconv"


def module_name(path: Path, root: Path) -> str:
    """Dotted name of the module at ``path`` inside the package folder ``root``."""
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for sub in node.body:
                skip.update(id(n) for n in ast.walk(sub))
    return skip


def imports_of(source: str, name: str, is_package: bool, modules: set[str]):
    """``(target module, imported names)`` of every sphconv import in one module's
    source, relative imports resolved; ``from a import b`` targets the module ``a.b``
    when that is a module, else ``a``."""
    tree = ast.parse(source)
    skip = _type_checking_nodes(tree)
    here = name.split(".") if is_package else name.split(".")[:-1]
    root = name.split(".")[0]
    out = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            out += [(a.name, []) for a in node.names if a.name.split(".")[0] == root]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[: len(here) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != root:
                continue
            plain = []
            for a in node.names:
                sub = f"{target}.{a.name}"
                if sub in modules:
                    out.append((sub, []))
                else:
                    plain.append(a.name)
            if plain:
                out.append((target, plain))
    return out


def read_package(root: Path) -> dict[str, tuple[str, bool]]:
    """``{module name: (source, is_package)}`` of every module below ``root``."""
    return {module_name(p, root): (p.read_text(), p.name == "__init__.py")
            for p in sorted(root.rglob("*.py"))}


def import_graph(sources: dict[str, tuple[str, bool]]) -> dict[str, dict[str, list[str]]]:
    """``{module: {imported module: names taken}}`` over the modules of ``sources``."""
    modules = set(sources)
    graph: dict[str, dict[str, list[str]]] = {}
    for name, (text, is_pkg) in sources.items():
        edges = graph.setdefault(name, {})
        for target, names in imports_of(text, name, is_pkg, modules):
            if target in modules and target != name:
                edges.setdefault(target, []).extend(names)
    return graph


def cycles(graph: dict[str, dict]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, {}):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def package_of(module: str) -> str:
    """The package a module belongs to: its folder under sphconv/, or itself for a
    ground-floor module (``sphconv.util`` -> ``util``); ``""`` for sphconv itself."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def package_graph(graph: dict[str, dict]) -> dict[str, dict[str, list[str]]]:
    """``{package: {imported package: ["importer -> imported", ...]}}``: the module graph
    seen one package at a time (the package face ``sphconv`` itself left out)."""
    out: dict[str, dict[str, list[str]]] = {}
    for a, edges in graph.items():
        for b in edges:
            pa, pb = package_of(a), package_of(b)
            if pa and pb and pa != pb:
                out.setdefault(pa, {}).setdefault(pb, []).append(f"{a} -> {b}")
    return out


def private_imports(graph: dict[str, dict[str, list[str]]]) -> list[str]:
    """``importer -> module: name`` for every private name taken across packages."""
    out = []
    for importer, edges in graph.items():
        for target, names in edges.items():
            if package_of(importer) == package_of(target):
                continue
            for n in names:
                if n.startswith("_") and not (n.startswith("__") and n.endswith("__")):
                    out.append(f"{importer} -> {target}: {n}")
    return sorted(out)


def test_the_package_has_no_import_cycle():
    found = cycles(import_graph(read_package(PACKAGE)))
    assert found == [], "import cycles: " + "; ".join(" <-> ".join(c) for c in found)


def test_the_packages_form_layers():
    graph = package_graph(import_graph(read_package(PACKAGE)))
    found = cycles(graph)
    why = {c: [e for a in c for b in c if b in graph.get(a, {}) for e in graph[a][b]]
           for c in map(tuple, found)}
    assert found == [], f"package cycles: {why}"


def test_no_private_name_is_imported_across_packages():
    found = private_imports(import_graph(read_package(PACKAGE)))
    assert found == [], "private names across packages:\n" + "\n".join(found)


def test_the_checks_can_fail():
    """Negative controls: a cycle held by a lazy import, a cycle through a relative
    import, and a private name taken from another package are all found; the same
    names inside one package, and a TYPE_CHECKING import, are not."""
    sources = {
        "pkg": ("", True),
        "pkg.a": ("import pkg.b\n", True),
        "pkg.a.x": ("def f():\n    from pkg.a import y\n", False),
        "pkg.a.y": ("from . import x\nfrom .x import _inner\n", False),
        "pkg.b": ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import pkg.a\n"
                  "from pkg.a.y import _helper\n", True),
    }
    graph = import_graph(sources)
    assert cycles(graph) == [["pkg.a.x", "pkg.a.y"]]
    assert private_imports(graph) == ["pkg.b -> pkg.a.y: _helper"]
    sources["pkg.a.x"] = ("def f():\n    return 1\n", False)
    assert cycles(import_graph(sources)) == []
    # two packages importing each other through different modules: no module cycle,
    # but a package cycle
    layered = {"r": ("", True), "r.p": ("", True), "r.p.low": ("import r.q.top\n", False),
               "r.q": ("", True), "r.q.top": ("", False), "r.q.mid": ("import r.p\n", False)}
    assert cycles(import_graph(layered)) == []
    assert cycles(package_graph(import_graph(layered))) == [["p", "q"]]
