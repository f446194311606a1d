"""The shape of the package (issue 19), read from the source tree with :mod:`ast`.

No import cycle inside ``taichi_ice``, no module over ``MAX_LINES`` lines, at most
``MAX_TOP_LEVEL`` modules directly in ``taichi_ice/``.  Nothing of the package is imported.

The import graph has an edge for every ``import`` and ``from ... import`` anywhere in a
module (inside functions too: a lazy import hides a cycle from Python, not from a reader),
with relative imports resolved.  ``from P import n`` is an edge to the submodule ``P.n``
where ``P/n.py`` (or ``P/n/``) exists, and to ``P`` itself (its ``__init__``) otherwise;
``import P.n`` is an edge to ``P.n``.  So ``from .. import backend`` depends on
``backend.py``, not on ``taichi_ice/__init__.py``.  That ``__init__`` is the API, on top of
everything: its functions import the package lazily by design (importing ``taichi_ice``
initialises nothing), so only its module-level imports are edges; a module that reads
``__version__`` from it still depends on it.
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "taichi_ice"
MAX_LINES = 600
MAX_TOP_LEVEL = 10


def module_files(root: Path) -> dict[str, Path]:
    """Dotted module name -> file, for every ``*.py`` under the package ``root``
    (``P/__init__.py`` is the module ``P``)."""
    mods = {}
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(root.parent).with_suffix("").parts
        if "__pycache__" in parts:
            continue
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods[".".join(parts)] = path
    return mods


def module_level(tree: ast.Module):
    """The nodes of a module outside its functions (class bodies and ``if`` blocks
    included)."""
    todo = list(tree.body)
    while todo:
        node = todo.pop()
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            continue
        yield node
        todo.extend(ast.iter_child_nodes(node))


def import_edges(root: Path) -> dict[str, dict[str, list[int]]]:
    """module -> {imported module of the package -> line numbers of its imports}."""
    mods = module_files(root)
    top = root.name
    graph: dict[str, dict[str, list[int]]] = {m: {} for m in mods}
    for mod, path in mods.items():
        is_package = path.name == "__init__.py"
        here = mod.split(".") if is_package else mod.split(".")[:-1]

        def add(target: str, line: int) -> None:
            if target != mod and line not in graph[mod].setdefault(target, []):
                graph[mod][target].append(line)

        tree = ast.parse(path.read_text(), filename=str(path))
        for node in (module_level(tree) if mod == top else ast.walk(tree)):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name == top or alias.name.startswith(top + "."):
                        add(alias.name, node.lineno)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = here[:len(here) - (node.level - 1)]
                    if node.module:
                        base = base + node.module.split(".")
                    source = ".".join(base)
                else:
                    source = node.module or ""
                if source != top and not source.startswith(top + "."):
                    continue                                  # numpy, taichi, ...
                for alias in node.names:
                    sub = f"{source}.{alias.name}"
                    add(sub if sub in mods else source, node.lineno)
    return graph


def cycles(graph: dict[str, dict[str, list[int]]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, {}):
            if w not in graph:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


def shortest_cycle(graph: dict[str, dict[str, list[int]]], comp: list[str]) -> list[str]:
    """One shortest cycle through the first module of a component, as a path back to it."""
    start, members = comp[0], set(comp)
    parent = {start: None}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph[v]):
                if w not in members:
                    continue
                if w == start:
                    path = [v]
                    while parent[path[-1]] is not None:
                        path.append(parent[path[-1]])
                    return path[::-1] + [start]
                if w not in parent:
                    parent[w] = v
                    nxt.append(w)
        frontier = nxt
    return comp


def describe(graph, comp: list[str], mods: dict[str, Path]) -> str:
    ring = shortest_cycle(graph, comp)
    steps = [f"    {a} -> {b}  ({mods[a].relative_to(PACKAGE.parent)}:"
             f"{','.join(map(str, sorted(graph[a][b])))})" for a, b in zip(ring, ring[1:])]
    return f"  {{{', '.join(comp)}}}, e.g.\n" + "\n".join(steps)


def test_import_graph_resolves_imports(tmp_path):
    """The rules of the graph on a small package: relative levels, submodules named in
    ``from P import``, names of an ``__init__``, imports inside functions."""
    pkg = tmp_path / "taichi_ice"
    (pkg / "sub").mkdir(parents=True)
    files = {
        "__init__.py": "from . import a\n\ndef run():\n    from .sub import b\n",
        "a.py": "import numpy\nfrom . import sub\nfrom .sub import NAME\n",
        "sub/__init__.py": "NAME = 1\n",
        "sub/b.py": "def f():\n    from .. import a\n    from ..sub import c\n",
        "sub/c.py": "import taichi_ice.a\nfrom taichi_ice import sub\n",
    }
    for name, text in files.items():
        (pkg / name).write_text(text)
    graph = import_edges(pkg)
    assert graph == {
        "taichi_ice": {"taichi_ice.a": [1]},           # not the import inside run()
        "taichi_ice.a": {"taichi_ice.sub": [2, 3]},
        "taichi_ice.sub": {},
        "taichi_ice.sub.b": {"taichi_ice.a": [2], "taichi_ice.sub.c": [3]},
        "taichi_ice.sub.c": {"taichi_ice.a": [1], "taichi_ice.sub": [2]},
    }
    assert cycles(graph) == []
    (pkg / "a.py").write_text("from .sub.b import f\n")
    graph = import_edges(pkg)
    ring = ["taichi_ice.a", "taichi_ice.sub.b", "taichi_ice.sub.c"]
    assert cycles(graph) == [ring]
    assert shortest_cycle(graph, ring) == ["taichi_ice.a", "taichi_ice.sub.b", "taichi_ice.a"]


def test_viz_depends_one_way():
    """render -> tide_figures -> maps and render -> maps; maps imports neither."""
    graph = import_edges(PACKAGE)
    render, tide, maps = (f"taichi_ice.viz.{m}" for m in ("render", "tide_figures", "maps"))
    assert tide in graph[render] and maps in graph[render]
    assert maps in graph[tide] and render not in graph[tide]
    assert render not in graph[maps] and tide not in graph[maps]
    viz = [c for c in cycles(graph) if any(m.startswith("taichi_ice.viz.") for m in c)]
    assert viz == []


def test_no_import_cycle():
    graph = import_edges(PACKAGE)
    found = cycles(graph)
    mods = module_files(PACKAGE)
    report = "\n".join(describe(graph, comp, mods) for comp in found)
    if found:
        print(f"{len(found)} import cycle(s) in taichi_ice:\n{report}")
    assert not found, f"import cycles in taichi_ice:\n{report}"


def test_no_module_over_max_lines():
    sizes = {path.relative_to(PACKAGE.parent): len(path.read_text().splitlines())
             for path in module_files(PACKAGE).values()}
    over = sorted((n, str(p)) for p, n in sizes.items() if n > MAX_LINES)
    report = "\n".join(f"  {p}: {n} lines" for n, p in reversed(over))
    if over:
        print(f"modules over {MAX_LINES} lines:\n{report}")
    assert not over, f"modules over {MAX_LINES} lines:\n{report}"


def test_few_top_level_modules():
    top = sorted(p.name for p in PACKAGE.glob("*.py"))
    assert len(top) <= MAX_TOP_LEVEL, (
        f"{len(top)} modules directly in taichi_ice/ (at most {MAX_TOP_LEVEL}): {top}")


# a test of the domain's kind: cfg["domain"]["kind"], d["kind"], or kind == "basin" ...
DOMAIN_KIND = re.compile(r'\["domain"\]\s*\[\s*"kind"\s*\]|\bd\["kind"\]'
                         r'|\bkind\s*(?:==|!=|in)\s*[("\']*(?:basin|lonlat|arctic)\b')
KIND_READERS = ("taichi_ice/schema.py",)             # it declares the key


def test_domain_kind_read_only_in_domain():
    """Only ``domain/`` reads ``domain.kind`` (its factory, and ``domain/keys.py``: the
    checks that tie other keys to it); everything else asks the Domain object (issue 19)."""
    found = []
    for path in module_files(PACKAGE).values():
        rel = path.relative_to(PACKAGE.parent).as_posix()
        if rel.startswith("taichi_ice/domain/") or rel in KIND_READERS:
            continue
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if DOMAIN_KIND.search(line):
                found.append(f"  {rel}:{n}: {line.strip()}")
    assert not found, "tests of the domain kind outside taichi_ice/domain/:\n" + "\n".join(found)
