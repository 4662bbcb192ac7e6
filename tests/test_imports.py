"""No import cycle in the package it2exp/, checked by walking its imports with `ast`.

Every `import`/`from ... import` counts wherever it stands (module level, inside a function
or a class, under a condition), except under `if TYPE_CHECKING:`, which never runs. Relative
imports are resolved against the importing module's package. `from pkg import name` is an
edge to the submodule pkg.name when there is one, else to pkg (its __init__). Importing
pkg.sub runs pkg/__init__ first, but that implied edge is not drawn: it would make every
package that re-exports a submodule a "cycle" with each sibling that submodule imports.
Dynamic imports (importlib.import_module, __import__) cannot be walked: the package must have
none, and the test says so. One shortest cycle is named per knot of mutually importing modules.

Oracle for the walker: small synthetic packages in tmp_path whose import graphs and cycles
are known by construction (a cycle at module level, one closed by a function-level import,
relative imports two levels up, an acyclic package with the same shapes of import).
"""
from __future__ import annotations

import ast
import textwrap
from collections import deque
from pathlib import Path

import pytest

from conftest import REPO


def modules(root: Path) -> dict[str, Path]:
    """Dotted name -> file, for every module of the package directory `root`."""
    names = {}
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(root.parent).with_suffix("").parts
        names[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return names


def _type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST):
    """Every Import/ImportFrom node of the tree, at any depth, outside `if TYPE_CHECKING:`."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        children = list(ast.iter_child_nodes(node))
        if isinstance(node, ast.If) and _type_checking(node):
            children = node.orelse
        stack.extend(children)


def imports_of(name: str, path: Path, known: set[str]) -> dict[str, int]:
    """The modules of `known` that module `name` (file `path`) imports -> the first line doing so."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: dict[str, int] = {}

    def add(target: str, line: int):
        if target in known and target != name:
            found[target] = min(line, found.get(target, line))

    for node in _imports(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                add(alias.name, node.lineno)
            continue
        if node.level:
            parts = package.split(".")
            if node.level - 1 >= len(parts):
                raise ImportError(f"{path}:{node.lineno}: relative import beyond the top-level package")
            base = ".".join(parts[:len(parts) - (node.level - 1)])
            origin = f"{base}.{node.module}" if node.module else base
        else:
            origin = node.module
        for alias in node.names:
            sub = f"{origin}.{alias.name}"
            add(sub if sub in known else origin, node.lineno)
    return found


def import_graph(root: Path) -> dict[str, dict[str, int]]:
    """module -> {imported module of the same package: line}."""
    names = modules(root)
    return {name: imports_of(name, path, set(names)) for name, path in names.items()}


def cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """One shortest cycle [a, b, ..., a] per strongly connected component that has one."""
    reach = {}
    for start in graph:
        seen, todo = set(), [start]
        while todo:
            for nxt in graph[todo.pop()]:
                if nxt not in seen:
                    seen.add(nxt)
                    todo.append(nxt)
        reach[start] = seen
    found, done = [], set()
    for start in sorted(graph):
        if start in done or start not in reach[start]:
            continue
        component = {n for n in reach[start] if start in reach[n]}
        done |= component
        found.append(shortest_cycle(graph, start, component))
    return found


def shortest_cycle(graph: dict[str, dict[str, int]], start: str, component: set[str]) -> list[str]:
    """[start, ..., start], by breadth-first search inside the component (imports in name order)."""
    parent, queue = {start: None}, deque([start])
    while queue:
        node = queue.popleft()
        for nxt in sorted(graph[node]):
            if nxt == start:
                chain = [node]
                while chain[-1] != start:
                    chain.append(parent[chain[-1]])
                return [*reversed(chain), start]
            if nxt in component and nxt not in parent:
                parent[nxt] = node
                queue.append(nxt)
    raise AssertionError(f"{start} has no cycle through it")


def describe(graph: dict[str, dict[str, int]], cycle: list[str]) -> str:
    return " -> ".join(f"{a} (line {graph[a][b]})" for a, b in zip(cycle, cycle[1:])) + f" -> {cycle[-1]}"


def dynamic_imports(root: Path) -> list[str]:
    """Calls of importlib.import_module or __import__, which the walk cannot follow."""
    calls = []
    for name, path in modules(root).items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call):
                func = node.func
                called = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
                if called in {"import_module", "__import__"}:
                    calls.append(f"{name}:{node.lineno}")
    return calls


# The two deliberate dynamic imports: a name from data, by design outside the static graph.
# kernel.resolve imports the plug-ins a config names (a plant class, a law: built-in or the
# user's), which import the loop's building blocks; a plug-in depends on the engine, the
# engine on no plug-in. report.cli.pages imports the page modules of the report package.
PLUG_IN_LOADERS = {"it2exp.compiled.kernel": "resolve", "it2exp.report.cli": "pages"}


def _enclosing_function(path: Path, line: int) -> str:
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.FunctionDef) and node.lineno <= line <= node.end_lineno:
            return node.name
    return ""


def test_the_package_has_no_import_cycle():
    paths = modules(REPO / "it2exp")
    unexpected = [call for call in dynamic_imports(REPO / "it2exp")
                  if PLUG_IN_LOADERS.get(call.split(":")[0]) != _enclosing_function(paths[call.split(":")[0]],
                                                                                    int(call.split(":")[1]))]
    assert unexpected == []  # so the walk below sees every other import
    graph = import_graph(REPO / "it2exp")
    assert len(graph) > 40 and sum(map(len, graph.values())) > 80  # the walker did see the package
    found = [describe(graph, c) for c in cycles(graph)]
    assert not found, "import cycles in it2exp/:\n" + "\n".join(found)


# --------------------------------------------------------------------------- the walker itself
def write_package(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))
    return root / next(iter(files)).split("/")[0]


ACYCLIC = {
    "pkg/__init__.py": "from .core import api\nfrom . import util\n",
    "pkg/core.py": "import json\nfrom .util import helper\n\ndef api():\n    from .sub import deep\n    return deep\n",
    "pkg/util.py": "import os.path\nfrom typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .core import api\n"
                   "def helper():\n    pass\n",
    "pkg/sub/__init__.py": "",
    "pkg/sub/deep.py": "from ..util import helper\nfrom .. import util as u\nimport pkg.util\n",
}


def test_relative_imports_resolve_and_outside_imports_are_left_out(tmp_path):
    graph = import_graph(write_package(tmp_path, ACYCLIC))
    assert graph == {
        "pkg": {"pkg.core": 1, "pkg.util": 2},           # `from . import util` is the module
        "pkg.core": {"pkg.util": 2, "pkg.sub.deep": 5},  # the function-level import counts
        "pkg.util": {},                                  # json, os.path and TYPE_CHECKING: none
        "pkg.sub": {},
        "pkg.sub.deep": {"pkg.util": 1},                 # `..` from pkg.sub.deep is pkg
    }


def test_an_acyclic_package_passes(tmp_path):
    assert cycles(import_graph(write_package(tmp_path, ACYCLIC))) == []


def test_a_module_level_cycle_is_found_and_named(tmp_path):
    files = {**ACYCLIC, "pkg/util.py": "import json\nfrom .sub import deep\n"}  # deep imports util
    graph = import_graph(write_package(tmp_path, files))
    assert cycles(graph) == [["pkg.sub.deep", "pkg.util", "pkg.sub.deep"]]
    assert describe(graph, cycles(graph)[0]) == "pkg.sub.deep (line 1) -> pkg.util (line 2) -> pkg.sub.deep"


def test_a_cycle_through_a_function_level_import_is_found(tmp_path):
    # util imports core only when called (the shape of the guard -> cli -> guard cycle issue 28 found)
    files = {**ACYCLIC, "pkg/util.py": "def helper():\n    from .core import api\n    return api\n"}
    graph = import_graph(write_package(tmp_path, files))
    assert graph["pkg.util"] == {"pkg.core": 2}
    assert cycles(graph) == [["pkg.core", "pkg.util", "pkg.core"]]


def test_two_separate_cycles_are_both_named(tmp_path):
    files = {"p/__init__.py": "", "p/a.py": "from . import b\n", "p/b.py": "from .a import f\n",
             "p/c.py": "def g():\n    import p.d\n", "p/d.py": "from p import c\n"}
    assert cycles(import_graph(write_package(tmp_path, files))) == [["p.a", "p.b", "p.a"], ["p.c", "p.d", "p.c"]]


def test_a_dynamic_import_is_found(tmp_path):
    root = write_package(tmp_path, {"p/__init__.py": "import importlib\n",
                                    "p/a.py": "def f(n):\n    return importlib.import_module(n)\n",
                                    "p/b.py": "x = __import__('json')\n"})
    assert dynamic_imports(root) == ["p.a:2", "p.b:1"]


def test_a_relative_import_beyond_the_package_is_an_error(tmp_path):
    root = write_package(tmp_path, {"p/__init__.py": "", "p/a.py": "from ... import x\n"})
    with pytest.raises(ImportError, match="beyond the top-level package"):
        import_graph(root)
