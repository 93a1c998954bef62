"""The shape of hftpc_bench/, read from its source (ast, nothing imported): no module over
the hard size limit, no import cycle, nothing private used across modules, no test hook.

How the import graph is built (check b):

* every import statement counts, at module level and inside functions, plus
  ``importlib.import_module("hftpc_bench....")`` with a literal name; imports under
  ``if TYPE_CHECKING:`` do not (they never run);
* ``import a.b.c`` and ``from a.b.c import name`` are an edge to the module a.b.c (the
  deepest module of the package the name resolves to; ``from a.b import c`` with c a module
  is an edge to a.b.c, not to a.b);
* a package's ``__init__`` is a module like any other: its edges are the imports it writes.
  Python initialises the packages a and a.b on the way to a.b.c, but that is no edge of the
  importer, so an ``__init__`` that re-exports its children closes no cycle by itself; a
  child that imports a name its own package re-exports (``from a.b import f``, f defined in
  a.b.c) is an edge to a.b and does close one, as it would at import time.
"""

from __future__ import annotations

import ast
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "hftpc_bench"
MAX_LINES = 600
#: private-looking names of other modules that are documented public API
DOCUMENTED_UNDERSCORE = {("os", "_exit"), ("sys", "_getframe")}
TEST_WORD = re.compile(r"TEST")


@dataclass
class Module:
    name: str  # dotted, e.g. hftpc_bench.loop.closed_loop; a package by its own name
    path: Path
    is_package: bool
    tree: ast.Module = field(repr=False)

    @property
    def where(self) -> str:
        return str(self.path.relative_to(PACKAGE.parent))


def _modules() -> dict[str, Module]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        if is_package:
            parts = parts[:-1]
        name = ".".join(parts)
        out[name] = Module(name, path, is_package,
                           ast.parse(path.read_text(encoding="utf-8"), filename=str(path)))
    return out


MODULES = _modules()


def _type_checking_nodes(tree: ast.Module) -> set[int]:
    """ids of the nodes under `if TYPE_CHECKING:` (typing only, never executed)."""
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If):
            test = node.test
            name = test.id if isinstance(test, ast.Name) else (
                test.attr if isinstance(test, ast.Attribute) else None)
            if name == "TYPE_CHECKING":
                for child in node.body:
                    skip.update(id(n) for n in ast.walk(child))
    return skip


def _absolute(mod: Module, node: ast.ImportFrom) -> str:
    """The absolute module name of a `from ... import` (relative imports resolved)."""
    if not node.level:
        return node.module or ""
    base = mod.name.split(".")
    if not mod.is_package:
        base = base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _deepest_module(dotted: str) -> str | None:
    """The longest prefix of `dotted` that is a module of hftpc_bench, if any."""
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        if ".".join(parts[:i]) in MODULES:
            return ".".join(parts[:i])
    return None


@dataclass(frozen=True)
class Edge:
    source: str
    target: str
    line: int


def _imports(mod: Module) -> Iterator[Edge]:
    skip = _type_checking_nodes(mod.tree)
    for node in ast.walk(mod.tree):
        if id(node) in skip:
            continue
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _absolute(mod, node)
            for a in node.names:
                sub = f"{base}.{a.name}"
                targets.append(sub if sub in MODULES else base)
        elif (isinstance(node, ast.Call) and isinstance(node.func, (ast.Attribute, ast.Name))
              and (node.func.attr if isinstance(node.func, ast.Attribute) else node.func.id)
              == "import_module" and node.args and isinstance(node.args[0], ast.Constant)
              and isinstance(node.args[0].value, str)):
            targets = [node.args[0].value]
        for t in targets:
            target = _deepest_module(t)
            if target is not None and target != mod.name:
                yield Edge(mod.name, target, node.lineno)


def _cycles(edges: list[Edge]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    graph: dict[str, set[str]] = {}
    for e in edges:
        graph.setdefault(e.source, set()).add(e.target)
        graph.setdefault(e.target, set())
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:  # recursion depth is bounded by the module count (~100)
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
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
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


def _is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _module_aliases(mod: Module) -> dict[str, str]:
    """Local names bound to a module by an import: alias -> module name ("np" -> "numpy",
    "simulate" -> "hftpc_bench.loop.closed_loop"; `from pkg import mod` with mod a module)."""
    out: dict[str, str] = {}
    for node in ast.walk(mod.tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.asname:
                    out[a.asname] = a.name
                else:
                    out[a.name.split(".")[0]] = a.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom):
            base = _absolute(mod, node)
            for a in node.names:
                if f"{base}.{a.name}" in MODULES:
                    out[a.asname or a.name] = f"{base}.{a.name}"
    return out


def _dotted(node: ast.expr) -> str | None:
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        return ".".join([node.id, *reversed(parts)])
    return None


def _own_attributes(mod: Module) -> set[str]:
    """Attribute names the module itself assigns (`obj._marker = True`): its own markers."""
    names = set()
    for node in ast.walk(mod.tree):
        targets = node.targets if isinstance(node, ast.Assign) else (
            [node.target] if isinstance(node, (ast.AugAssign, ast.AnnAssign)) else [])
        names.update(t.attr for t in targets if isinstance(t, ast.Attribute))
    return names


def _private_uses(mod: Module) -> Iterator[str]:
    aliases = _module_aliases(mod)
    own = _own_attributes(mod)
    for node in ast.walk(mod.tree):
        if isinstance(node, ast.ImportFrom):
            base = _absolute(mod, node)
            for a in node.names:
                if _is_private(a.name) and base != mod.name:
                    yield f"{mod.where}:{node.lineno}: from {base} import {a.name}"
        elif isinstance(node, ast.Attribute) and _is_private(node.attr):
            value = _dotted(node.value)
            if value is None:
                continue
            head, _, rest = value.partition(".")
            if head not in aliases:
                continue
            module = aliases[head] + (f".{rest}" if rest else "")
            if module != mod.name and (module, node.attr) not in DOCUMENTED_UNDERSCORE:
                yield f"{mod.where}:{node.lineno}: {value}.{node.attr} (module {module})"
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
              and node.func.id in ("getattr", "hasattr", "setattr", "delattr")
              and len(node.args) >= 2 and isinstance(node.args[1], ast.Constant)
              and isinstance(node.args[1].value, str) and _is_private(node.args[1].value)):
            obj = node.args[0]
            if isinstance(obj, ast.Name) and obj.id in ("self", "cls"):
                continue
            if node.args[1].value in own:
                continue
            yield (f"{mod.where}:{node.lineno}: {node.func.id}({ast.unparse(obj)}, "
                   f"{node.args[1].value!r})")


def _string_constants(mod: Module) -> dict[str, str]:
    """Module-level NAME = "text" assignments of the module."""
    out = {}
    for node in mod.tree.body:
        if (isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant)
                and isinstance(node.value.value, str)):
            out.update({t.id: node.value.value for t in node.targets if isinstance(t, ast.Name)})
    return out


def _env_names(mod: Module) -> dict[str, str]:
    """What a Name in the module may stand for: its own string constants and the ones it
    imports from another module of hftpc_bench."""
    names = _string_constants(mod)
    for node in ast.walk(mod.tree):
        if isinstance(node, ast.ImportFrom):
            base = _absolute(mod, node)
            if base in MODULES:
                consts = _string_constants(MODULES[base])
                for a in node.names:
                    if a.name in consts:
                        names[a.asname or a.name] = consts[a.name]
    return names


def _is_environ(node: ast.expr) -> bool:
    return (isinstance(node, ast.Attribute) and node.attr == "environ") or (
        isinstance(node, ast.Name) and node.id == "environ")


def _env_reads(mod: Module) -> Iterator[tuple[int, str]]:
    """(line, variable) for every environment read whose variable name the source gives."""
    names = _env_names(mod)

    def value(expr: ast.expr) -> str | None:
        if isinstance(expr, ast.Constant) and isinstance(expr.value, str):
            return expr.value
        if isinstance(expr, ast.Name):
            return names.get(expr.id)
        return None

    for node in ast.walk(mod.tree):
        key = None
        if isinstance(node, ast.Call) and node.args:
            f = node.func
            if isinstance(f, ast.Attribute) and f.attr in ("get", "pop", "setdefault") \
                    and _is_environ(f.value):
                key = node.args[0]
            elif (isinstance(f, ast.Attribute) and f.attr == "getenv") or (
                    isinstance(f, ast.Name) and f.id == "getenv"):
                key = node.args[0]
        elif isinstance(node, ast.Subscript) and _is_environ(node.value):
            key = node.slice
        elif (isinstance(node, ast.Compare) and len(node.ops) == 1
              and isinstance(node.ops[0], (ast.In, ast.NotIn))
              and _is_environ(node.comparators[0])):
            key = node.left
        if key is not None and (name := value(key)) is not None:
            yield node.lineno, name


# ------------------------------------------------------------------------------ the checks


def test_no_module_over_the_hard_size_limit() -> None:
    sizes = {m.where: len(m.path.read_text(encoding="utf-8").splitlines())
             for m in MODULES.values()}
    over = sorted((n, w) for w, n in sizes.items() if n > MAX_LINES)
    assert not over, f"modules over {MAX_LINES} lines:\n" + "\n".join(
        f"  {w}: {n} lines" for n, w in reversed(over))


@pytest.mark.slow
def test_no_import_cycle_counting_imports_inside_functions() -> None:
    edges = [e for m in MODULES.values() for e in _imports(m)]
    cycles = _cycles(edges)
    lines = []
    for comp in cycles:
        inside = sorted({(e.source, e.target, e.line) for e in edges
                         if e.source in comp and e.target in comp})
        lines.append(f"  cycle through {len(comp)} modules: {', '.join(comp)}")
        lines += [f"    {MODULES[s].where}:{ln} imports {t}" for s, t, ln in inside]
    assert not cycles, "import cycles (module-level and function-level imports):\n" + \
        "\n".join(lines)


@pytest.mark.slow
def test_nothing_private_is_used_across_modules() -> None:
    uses = [u for m in MODULES.values() for u in _private_uses(m)]
    assert not uses, "private names used across modules:\n" + "\n".join(f"  {u}" for u in uses)


@pytest.mark.slow
def test_no_test_hook_in_production_code() -> None:
    hooks = [f"  {m.where}:{line}: reads ${name}" for m in MODULES.values()
             for line, name in _env_reads(m) if TEST_WORD.search(name)]
    assert not hooks, ("environment variables read only as test hooks (inject a controller "
                       "or a clock instead):\n" + "\n".join(hooks))


# ----------------------------------------------------------------- the checks can fail


def _parsed(name: str, source: str, *, package: bool = False) -> Module:
    return Module(name, PACKAGE / (name.replace(".", "/") + ".py"), package, ast.parse(source))


def test_the_walkers_see_what_the_checks_look_for() -> None:
    """Each check on a small source that breaks its rule, so a walker that saw nothing would
    not pass the checks above by accident."""
    loop = _parsed("hftpc_bench.loop.closed_loop", (
        "import os\nfrom typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from hftpc_bench.studies import run\n"
        "HOOK = 'HFTPC_BENCH_TEST_SLEEP'\n"
        "def f():\n    from hftpc_bench.studies.run import wall_partition\n"
        "    from hftpc_bench.reporting.table import _row\n"
        "    import hftpc_bench.storage.run_dir as rd\n"
        "    rd._umask()\n    getattr(pool, '_processes')\n"
        "    return os.environ.get(HOOK), os.environ['HOME']\n"))
    assert sorted((e.target, e.line) for e in _imports(loop)) == [
        ("hftpc_bench.reporting.table", 8), ("hftpc_bench.storage.run_dir", 9),
        ("hftpc_bench.studies.run", 7)]  # the TYPE_CHECKING import is no edge
    assert sorted(u.split(": ", 1)[1] for u in _private_uses(loop)) == [
        "from hftpc_bench.reporting.table import _row", "getattr(pool, '_processes')",
        "rd._umask (module hftpc_bench.storage.run_dir)"]
    assert sorted(_env_reads(loop)) == [(12, "HFTPC_BENCH_TEST_SLEEP"), (12, "HOME")]
    assert _cycles([Edge("x.a", "x.b", 1), Edge("x.b", "x.a", 2), Edge("x.c", "x.a", 3),
                    Edge("x.pkg", "x.pkg.child", 4)]) == [["x.a", "x.b"]]
