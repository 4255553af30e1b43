"""The library's layers (README "Architecture"): every import points down, none up or sideways.

``workbench/`` is built in layers; a module may import only from a lower layer or from its
own package (acyclically)::

    app          spec, build, review, compare, report, cli      (the tools over the library)
    simulation   analysis                                       (the one simulator; analyses)
    loop                                                        (true plant + mismatch)
    estimation   problems                                       (observers; MPC-QP / MPC-LP)
    design       identification                                 (controllers; models from data)
    model                                                       (plants, the dual model)
    base                                                        (checks, signals, spectra)

Siblings of one layer never import each other.  The face (``workbench/__init__.py``, the
flat API, and ``__main__``) may import anything; nothing in the library imports the face.
The thesis (its cases, printed numbers and claims) lives under ``studies/``.

Everything is read with :mod:`ast`, nothing is imported, so a violation is found even in a
module whose import would fail.  ``KNOWN`` lists the violations the redesign has not yet
removed: it may only shrink (an entry that no longer occurs fails the suite, so that it is
deleted), and it is empty when issue 15 is done.
"""

from __future__ import annotations

import ast
import functools
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Layer of each package of ``workbench/`` (lower = more basic).
LAYERS: dict[str, int] = {
    "workbench.base": 0,
    "workbench.model": 1,
    "workbench.design": 2,
    "workbench.identification": 2,
    "workbench.estimation": 3,
    "workbench.problems": 3,
    "workbench.loop": 4,
    "workbench.simulation": 5,
    "workbench.analysis": 5,
    "workbench.app": 6,
}
#: The face: the flat ``import workbench as wb`` API and ``python -m workbench``.
FACE = frozenset({"workbench", "workbench.__main__"})
#: Modules whose function-local imports are allowed: the CLI defers its sub-commands'
#: imports so that ``workbench --help`` starts fast (still downward: checked like any edge).
LAZY_OK = frozenset({"workbench.app.cli"})
#: Module-level names that would carry the thesis's own data into the library.
THESIS_NAME = re.compile(r"^_?(THESIS_|TABLE_?\d|SEC_?\d|FIG_?\d|FIXED_CASES)")


@dataclass(frozen=True)
class Edge:
    """One import of a ``workbench`` module by another."""

    source: str
    target: str
    line: int
    local: bool          # inside a function body (a deferred import)
    typing_only: bool    # under ``if TYPE_CHECKING:`` (no run-time edge)
    names: tuple[str, ...]


@functools.cache
def _parse_text(text: str) -> ast.Module:
    return ast.parse(text)


def _tree(path: Path) -> ast.Module:
    """The module's syntax tree (parsed once per distinct text: the planted copies share it)."""
    return _parse_text(path.read_text())


def modules(root: Path = ROOT) -> dict[str, Path]:
    """Dotted name -> file of every module under ``root/workbench``."""
    out = {}
    for path in sorted((root / "workbench").rglob("*.py")):
        parts = path.relative_to(root).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


def _resolve(node: ast.ImportFrom, module: str, is_package: bool) -> str:
    if not node.level:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def _targets(node: ast.AST, module: str, path: Path, mods: dict[str, Path]):
    """(target module, imported names) of one import statement, workbench targets only."""
    if isinstance(node, ast.Import):
        for alias in node.names:
            name = alias.name
            while name and name not in mods:
                name = name.rpartition(".")[0]
            if name:
                yield name, ()
        return
    base = _resolve(node, module, path.name == "__init__.py")
    plain = []
    for alias in node.names:
        sub = f"{base}.{alias.name}"
        if sub in mods:                       # ``from pkg import submodule``
            yield sub, ()
        else:
            plain.append(alias.name)
    if plain and base in mods:
        yield base, tuple(plain)


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _module_edges(module: str, path: Path, mods: dict[str, Path]) -> list[Edge]:
    out = []

    def visit(node: ast.AST, local: bool, typing_only: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                for target, names in _targets(child, module, path, mods):
                    if target != module:
                        out.append(Edge(module, target, child.lineno, local, typing_only,
                                        names))
                continue
            inner = local or isinstance(
                child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            guarded = typing_only or (
                isinstance(child, ast.If) and _is_type_checking(child.test))
            visit(child, inner, guarded)

    visit(_tree(path), False, False)
    return out


def edges(root: Path = ROOT) -> list[Edge]:
    """Every import between two ``workbench`` modules."""
    mods = modules(root)
    return [e for module, path in mods.items() for e in _module_edges(module, path, mods)]


def package(module: str) -> str | None:
    """The layered package a module belongs to (None for the face)."""
    if module in FACE:
        return None
    for pkg in sorted(LAYERS, key=len, reverse=True):
        if module == pkg or module.startswith(pkg + "."):
            return pkg
    return "?"                                # a module outside every layer


def violations(found: list[Edge]) -> set[tuple[str, str, str]]:
    """(kind, source, target) of every import that breaks the layering."""
    bad = set()
    for e in found:
        src, tgt = package(e.source), package(e.target)
        if src is None:                       # the face may import anything
            continue
        if tgt is None:
            bad.add(("imports the face", e.source, e.target))
        elif "?" in (src, tgt):
            bad.add(("outside every layer", e.source, e.target))
        elif src != tgt and LAYERS[tgt] >= LAYERS[src]:
            kind = "sideways" if LAYERS[tgt] == LAYERS[src] else "upward"
            bad.add((kind, e.source, e.target))
        if e.local and e.source not in LAZY_OK:
            bad.add(("function-local", e.source, e.target))
        for name in e.names:
            if name.startswith("_") and not name.startswith("__"):
                bad.add(("private name " + name, e.source, e.target))
    return bad


def private_attributes(root: Path = ROOT) -> set[tuple[str, str, str]]:
    """``alias._name`` where ``alias`` is another workbench module (a private reach-in)."""
    mods = modules(root)
    bad = set()
    for module, path in mods.items():
        tree = _tree(path)
        aliases = {}
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for a in node.names:
                    if a.name in mods and a.asname:
                        aliases[a.asname] = a.name
            elif isinstance(node, ast.ImportFrom):
                base = _resolve(node, module, path.name == "__init__.py")
                for a in node.names:
                    if f"{base}.{a.name}" in mods:
                        aliases[a.asname or a.name] = f"{base}.{a.name}"
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id in aliases and node.attr.startswith("_")
                    and not node.attr.startswith("__")
                    and aliases[node.value.id] != module):
                bad.add((f"private attribute {node.attr}", module, aliases[node.value.id]))
    return bad


def cycles(found: list[Edge]) -> list[list[str]]:
    """Strongly connected components (size > 1) of the run-time import graph (Tarjan)."""
    graph: dict[str, set[str]] = {}
    for e in found:
        if not e.typing_only:
            graph.setdefault(e.source, set()).add(e.target)
            graph.setdefault(e.target, set())
    index, low, stack, on, comps, counter = {}, {}, [], set(), [], [0]

    def strong(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                strong(w)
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
                comps.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return comps


def thesis_constants(root: Path = ROOT) -> set[tuple[str, str, str]]:
    """Module-level thesis names, and the coefficients of studies/cases.py, under workbench/."""
    cases = ast.parse((root / "studies" / "cases.py").read_text())
    coefficients = {abs(n.value) for n in ast.walk(cases)
                    if isinstance(n, ast.Constant) and isinstance(n.value, float)
                    and len(repr(abs(n.value)).strip("0.").replace(".", "")) >= 3}
    bad = set()
    for module, path in modules(root).items():
        tree = _tree(path)
        for node in tree.body:
            targets = (node.targets if isinstance(node, ast.Assign)
                       else [node.target] if isinstance(node, ast.AnnAssign) else [])
            for t in targets:
                if isinstance(t, ast.Name) and THESIS_NAME.match(t.id):
                    bad.add(("thesis name " + t.id, module, ""))
        for node in ast.walk(tree):
            if (isinstance(node, ast.Constant) and isinstance(node.value, float)
                    and abs(node.value) in coefficients):
                bad.add((f"thesis coefficient {node.value!r}", module, ""))
    return bad


def everything(root: Path = ROOT) -> set[tuple[str, str, str]]:
    found = edges(root)
    return (violations(found) | private_attributes(root) | thesis_constants(root)
            | {("cycle", " -> ".join(c), "") for c in cycles(found)})


#: Violations the redesign has not removed yet (issue 15).  May only shrink.
KNOWN: set[tuple[str, str, str]] = set()


def test_imports_follow_the_layers():
    new = everything() - KNOWN
    assert not new, "imports that break the layering:\n" + "\n".join(
        f"  {k}: {s} -> {t}" for k, s, t in sorted(new))


def test_known_violations_are_still_there():
    """A violation that was fixed is deleted from KNOWN, so the list only shrinks."""
    gone = KNOWN - everything()
    assert not gone, "fixed, delete from KNOWN:\n" + "\n".join(
        f"  {k}: {s} -> {t}" for k, s, t in sorted(gone))


@pytest.mark.parametrize("planted, kind", [
    ("import workbench.app.compare\n", "upward"),
    ("def f():\n    from workbench.model import plants\n", "function-local"),
    ("from workbench.base.errors import _hidden\n", "private name _hidden"),
    ("THESIS_DESIGNS = (1, 2)\n", "thesis name THESIS_DESIGNS"),
    ("den = [1.0, -1.94, 0.9527]\n", "thesis coefficient 0.9527"),
    ("import workbench\n", "imports the face"),
])
def test_a_planted_violation_is_found(tmp_path, planted, kind):
    """The checker itself: each rule fires on a planted line (in a small tree of stubs)."""
    for stub in ("__init__", "base/__init__", "base/errors", "model/__init__", "model/plants",
                 "app/__init__", "app/compare"):
        path = tmp_path / "workbench" / f"{stub}.py"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("")
    (tmp_path / "studies").mkdir()
    (tmp_path / "studies" / "cases.py").write_text((ROOT / "studies" / "cases.py").read_text())
    (tmp_path / "workbench" / "base" / "planted.py").write_text(planted)
    kinds = {k for k, s, _ in everything(tmp_path) if s == "workbench.base.planted"}
    assert kind in kinds, kinds


def test_a_planted_cycle_is_found(tmp_path):
    pkg = tmp_path / "workbench" / "base"
    pkg.mkdir(parents=True)
    (tmp_path / "workbench" / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from workbench.base import b\n")
    (pkg / "b.py").write_text("import workbench.base.a\n")
    assert cycles(edges(tmp_path)) == [["workbench.base.a", "workbench.base.b"]]
