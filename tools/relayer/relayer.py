"""Step 0 of issue 15: move modules and top-level definitions by NAME, rewrite every reference.

Usage::

    python tools/relayer/relayer.py REPO [--map tools/relayer/MAP.py] [--no-ruff] [--dry-run]

Applied to a clean checkout it

1. moves the top-level definitions of ``MAP.DEFINITIONS`` (whole statements, with their
   decorators, the comment block above and the attribute docstring below) into their target
   modules, whose import header is the source's (``ruff --select F401`` drops the unused
   ones); it refuses when a moved definition uses a top-level name of the source that stays
   behind (that would be an upward import);
2. ``git mv``-s the modules and packages of ``MAP.MODULES`` (history kept) and creates the
   packages of ``MAP.PACKAGES`` and the files of ``MAP.FILES``;
3. rewrites every reference in ``MAP.SCOPE``: ``import`` / ``from ... import`` statements
   (a moved definition is imported from its new module, a renamed one under its new name),
   attribute uses ``alias.name`` of a moved definition through a module alias, dotted names
   in strings, comments and docstrings (``"workbench.x.y"``, ``:mod:`workbench.x```,
   ``python -m workbench.cli``, ``workbench.cli:main``) and paths (``workbench/x.py``);
   under ``workbench/`` an import of ``studies`` becomes ``importlib.import_module``;
4. runs ``ruff check --fix --select F401,I`` on the Python of the scope.

A second run on the moved tree finds nothing left to move and rewrites nothing (the new names
never contain an old one); it says so and exits 0.
"""

from __future__ import annotations

import argparse
import ast
import importlib.util
import io
import re
import subprocess
import sys
import time
import tokenize
from dataclasses import dataclass, field
from pathlib import Path

LINE = 100


class RelayerError(Exception):
    """A move the relayer refuses to do (the message says which and why)."""


def log(msg: str) -> None:
    print(f"relayer: {msg}", flush=True)


# ----------------------------------------------------------------------------- map


def load_map(path: Path):
    spec = importlib.util.spec_from_file_location("relayer_map", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def mod_path(root: Path, dotted: str) -> Path:
    """The file (``x.py``) or package directory of a dotted module under root."""
    base = root.joinpath(*dotted.split("."))
    if base.is_dir():
        return base
    return base.with_suffix(".py")


def rel_py(dotted: str, package: bool) -> str:
    return "/".join(dotted.split(".")) + ("" if package else ".py")


@dataclass
class NameMap:
    """Old fully qualified names -> new ones (modules, packages, definitions)."""

    modules: dict[str, str]  # module or package -> new dotted
    defs: dict[str, str] = field(default_factory=dict)  # old mod.name -> new mod.name
    packages: set[str] = field(default_factory=set)  # old dotted names that are packages
    def_sources: dict[str, dict[str, str]] = field(
        default_factory=dict
    )  # old mod -> {name: new full}

    def module(self, dotted: str) -> str:
        """A module's new dotted name (longest moved prefix), or itself."""
        best = None
        for old in self.modules:
            if dotted == old or dotted.startswith(old + "."):
                if best is None or len(old) > len(best):
                    best = old
        if best is None:
            return dotted
        return self.modules[best] + dotted[len(best) :]

    def full(self, dotted: str) -> str:
        """Any dotted name (module, module.attr): its new name."""
        if dotted in self.defs:
            return self.defs[dotted]
        return self.module(dotted)

    def check(self) -> None:
        keys = list(self.modules) + list(self.defs)
        pat = dotted_pattern(keys)
        for new in list(self.modules.values()) + list(self.defs.values()):
            if pat.search(new):
                raise RelayerError(
                    f"new name {new} contains an old one: the rewrite is not idempotent"
                )


def dotted_pattern(keys) -> re.Pattern:
    alts = "|".join(re.escape(k) for k in sorted(keys, key=len, reverse=True))
    return re.compile(rf"(?<![\w.])({alts})(?!\w)")


def expand_patterns(root: Path, M) -> None:
    """Add to M.MODULES a module of each MODULE_PATTERNS glob (``a.b_*`` -> ``c.*``) not named."""
    for old, new in getattr(M, "MODULE_PATTERNS", {}).items():
        old_dir, old_glob = old.rsplit(".", 1)
        new_dir, new_glob = new.rsplit(".", 1)
        found = {}
        for f in sorted(root.joinpath(*old_dir.split(".")).glob(old_glob + ".py")):
            stem = f.stem[len(old_glob) - 1 :]
            found[f"{old_dir}.{f.stem}"] = f"{new_dir}.{new_glob.replace('*', stem)}"
        if not found:  # already moved: the names are still needed for the map's keys
            for f in sorted(root.joinpath(*new_dir.split(".")).glob(new_glob + ".py")):
                stem = f.stem[len(new_glob) - 1 :]
                found[f"{old_dir}.{old_glob.replace('*', stem)}"] = f"{new_dir}.{f.stem}"
        for k, v in found.items():
            if k not in M.MODULES and v not in M.MODULES.values():
                M.MODULES[k] = v
                log(f"pattern {old}: {k} -> {v}")


def build_namemap(root: Path, M) -> NameMap:
    expand_patterns(root, M)
    nm = NameMap(modules=dict(M.MODULES))
    for old in M.MODULES:
        p = root.joinpath(*old.split("."))
        new_p = root.joinpath(*M.MODULES[old].split("."))
        if p.is_dir() or new_p.is_dir():
            nm.packages.add(old)
    for src, dst, names, renames, _doc in M.DEFINITIONS:
        d = nm.def_sources.setdefault(src, {})
        for n in names:
            new = f"{dst}.{renames.get(n, n)}"
            nm.defs[f"{src}.{n}"] = new
            d[n] = new
    nm.check()
    return nm


# ----------------------------------------------------------------------------- text helpers


class Text:
    """Source text with line/col -> offset conversion and non-overlapping edits."""

    def __init__(self, src: str):
        self.src = src
        self.starts = [0]
        for i, ch in enumerate(src):
            if ch == "\n":
                self.starts.append(i + 1)
        self.edits: list[tuple[int, int, str]] = []

    def off(self, line: int, col: int) -> int:
        # ast columns are UTF-8 byte offsets
        start = self.starts[line - 1]
        end = self.starts[line] if line < len(self.starts) else len(self.src)
        return start + len(self.src[start:end].encode()[:col].decode())

    def node_span(self, node) -> tuple[int, int]:
        return (
            self.off(node.lineno, node.col_offset),
            self.off(node.end_lineno, node.end_col_offset),
        )

    def replace(self, a: int, b: int, text: str) -> None:
        self.edits.append((a, b, text))

    def result(self) -> str:
        out = self.src
        last = None
        for a, b, t in sorted(self.edits, key=lambda e: e[0], reverse=True):
            if last is not None and b > last:
                raise RelayerError(f"overlapping edits at offset {a}")
            out = out[:a] + t + out[b:]
            last = a
        return out


def format_from(module: str, names: list[tuple[str, str | None]], indent: str) -> str:
    parts = [n if a is None or a == n else f"{n} as {a}" for n, a in names]
    one = f"from {module} import {', '.join(parts)}"
    if len(indent) + len(one) <= LINE:
        return one
    body = "".join(f"{indent}    {p},\n" for p in parts)
    return f"from {module} import (\n{body}{indent})"


def top_insert_offset(tree: ast.Module, text: Text) -> int:
    """Offset just after the last top-level import (else after docstring / future)."""
    last = None
    for stmt in tree.body:
        if isinstance(stmt, (ast.Import, ast.ImportFrom)):
            last = stmt
        elif last is not None:
            break
    if last is None:
        body = tree.body
        if (
            body
            and isinstance(body[0], ast.Expr)
            and isinstance(getattr(body[0], "value", None), ast.Constant)
        ):
            last = body[0]
    if last is None:
        return 0
    return text.starts[last.end_lineno] if last.end_lineno < len(text.starts) else len(text.src)


# ----------------------------------------------------------------------------- definition moves


def _defined(stmt) -> list[str]:
    if isinstance(stmt, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
        return [stmt.name]
    if isinstance(stmt, ast.Assign):
        return [t.id for t in stmt.targets if isinstance(t, ast.Name)]
    if isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name):
        return [stmt.target.id]
    return []


def _attr_owner(stmt) -> str | None:
    """``X.attr = ...`` at top level: X."""
    if isinstance(stmt, ast.Assign) and len(stmt.targets) == 1:
        t = stmt.targets[0]
        if isinstance(t, ast.Attribute) and isinstance(t.value, ast.Name):
            return t.value.id
    return None


def _is_docstring(stmt) -> bool:
    return (
        isinstance(stmt, ast.Expr)
        and isinstance(stmt.value, ast.Constant)
        and isinstance(stmt.value.value, str)
    )


def _loads(node) -> set[str]:
    """Names a statement reads and does not bind (conservative: any binding inside counts)."""
    loads, stores = set(), set()
    for n in ast.walk(node):
        if isinstance(n, ast.Name):
            (loads if isinstance(n.ctx, ast.Load) else stores).add(n.id)
        elif isinstance(n, ast.arg):
            stores.add(n.arg)
        elif isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and n is not node:
            stores.add(n.name)
    return loads - stores


def rename_words(src: str, renames: dict[str, str]) -> str:
    for old, new in renames.items():
        src = re.sub(rf"(?<![\w.]){re.escape(old)}\b", new, src)
    return src


def move_definitions(root: Path, M, nm: NameMap, check_only: bool = False) -> list[str]:
    touched = []
    for src_mod, dst_mod, names, renames, doc in M.DEFINITIONS:
        src_path = mod_path(root, src_mod)
        if not src_path.exists():
            moved = M.MODULES.get(src_mod)
            src_path = mod_path(root, moved) if moved else src_path
        dst_path = mod_path(root, dst_mod)
        src = src_path.read_text()
        tree = ast.parse(src)
        text = Text(src)
        lines = src.splitlines(keepends=True)
        top = {}
        for i, stmt in enumerate(tree.body):
            for n in _defined(stmt):
                top.setdefault(n, i)
        missing = [n for n in names if n not in top]
        if missing:
            target_names = set()
            if dst_path.exists():
                target_names = {
                    n for s in ast.parse(dst_path.read_text()).body for n in _defined(s)
                }
            done = [renames.get(n, n) for n in missing]
            if (
                dst_path.exists()
                and all(n in target_names for n in done)
                and len(missing) == len(names)
            ):
                log(f"definitions of {src_mod} already in {dst_mod}: skipped")
                continue
            raise RelayerError(
                f"{src_mod}: no top-level definition {', '.join(missing)} (map entry for {dst_mod})"
            )
        chosen: set[int] = {top[n] for n in names}
        for i, stmt in enumerate(tree.body):
            owner = _attr_owner(stmt)
            if owner in names:
                chosen.add(i)
            if (
                i - 1 in chosen
                and _is_docstring(stmt)
                and isinstance(tree.body[i - 1], (ast.Assign, ast.AnnAssign))
            ):
                chosen.add(i)
        # statements that define several names must be wholly in the map
        for i in chosen:
            extra = [n for n in _defined(tree.body[i]) if n not in names]
            if extra:
                raise RelayerError(
                    f"{src_mod}: a statement defining {names} also defines {extra}; "
                    "list them in the map"
                )
        # refuse upward references
        defined_here = {
            n
            for s in tree.body
            if not isinstance(s, (ast.Import, ast.ImportFrom))
            for n in _defined(s)
        }
        imported = set()
        for s in tree.body:
            if isinstance(s, (ast.Import, ast.ImportFrom)):
                for a in s.names:
                    imported.add((a.asname or a.name).split(".")[0])
        problems = []
        for i in sorted(chosen):
            stmt = tree.body[i]
            for n in sorted(_loads(stmt)):
                if n in defined_here and n not in names and n not in imported:
                    problems.append(
                        f"{'/'.join(_defined(stmt)) or 'statement'} (line {stmt.lineno}) uses {n}"
                    )
        allow = (src_mod, dst_mod) in getattr(M, "IMPORT_FROM_SOURCE", set())
        if problems and allow:
            # the target is ABOVE the source (a move up a layer): the moved definitions import
            # what they use from the source, which is a downward edge
            if not check_only:
                used = sorted({p.rsplit(" uses ", 1)[1] for p in problems})
                log(f"{dst_mod} imports {', '.join(used)} from {src_mod}")
                extra_import = f"from {src_mod} import {', '.join(used)}"
            problems = []
        else:
            extra_import = None
        if problems:
            raise RelayerError(
                f"refusing to move from {src_mod} to {dst_mod}: moved definitions use names "
                f"that stay behind in {src_mod} (an upward import); add them to the map "
                "or move them first:\n  " + "\n  ".join(problems)
            )
        if check_only:
            continue

        # spans: decorators, the comment block directly above; consecutive statements of the
        # source form one run, kept with the text between them (attribute docstrings, comments)
        def start_line(stmt, lines=lines) -> int:
            first = min([stmt.lineno] + [d.lineno for d in getattr(stmt, "decorator_list", [])])
            k = first - 1  # 1-based line above
            while k >= 1 and lines[k - 1].lstrip().startswith("#"):
                k -= 1
            return k + 1

        spans = []
        for i in sorted(chosen):
            stmt = tree.body[i]
            if spans and i - 1 in chosen:
                spans[-1] = (spans[-1][0], stmt.end_lineno)
            else:
                spans.append((start_line(stmt), stmt.end_lineno))
        # the header: every top-level import
        header = [
            ast.get_source_segment(src, s)
            for s in tree.body
            if isinstance(s, (ast.Import, ast.ImportFrom))
            and not (isinstance(s, ast.ImportFrom) and s.module == dst_mod)  # no self-import
        ]
        if extra_import:
            header.append(extra_import)
        moved_text = "\n\n\n".join("".join(lines[a - 1 : b]).rstrip("\n") + "\n" for a, b in spans)
        moved_text = rename_words(moved_text, renames)
        new_names = [renames.get(n, n) for n in names]
        # source __all__
        src_all = None
        for s in tree.body:
            if isinstance(s, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == "__all__" for t in s.targets
            ):
                src_all = s
        exported = []
        if src_all is not None and isinstance(src_all.value, (ast.List, ast.Tuple)):
            old_all = [e.value for e in src_all.value.elts if isinstance(e, ast.Constant)]
            exported = [renames.get(n, n) for n in old_all if n in names]
            kept = [n for n in old_all if n not in names]
            a, b = text.node_span(src_all)
            text.replace(a, b, "__all__ = [\n" + "".join(f'    "{n}",\n' for n in kept) + "]")
        # remove the moved spans
        for a, b in spans:
            start = text.starts[a - 1]
            end = text.starts[b] if b < len(text.starts) else len(src)
            text.replace(start, end, "")
        remaining = text.result()
        remaining = rename_words(remaining, renames)
        remaining = re.sub(r"\n{4,}", "\n\n\n", remaining)
        # the source imports what it still uses from the target
        rtree = ast.parse(remaining)
        used = {n.id for n in ast.walk(rtree) if isinstance(n, ast.Name)}
        need = [n for n in new_names if n in used]
        if need:
            rt = Text(remaining)
            at = top_insert_offset(rtree, rt)
            rt.replace(at, at, format_from(dst_mod, [(n, None) for n in need], "") + "\n")
            remaining = rt.result()
        src_path.write_text(remaining)
        # the target
        all_text = ""
        if exported:
            all_text = "__all__ = [\n" + "".join(f'    "{n}",\n' for n in exported) + "]\n\n\n"
        if dst_path.exists():
            old = dst_path.read_text()
            dtree = ast.parse(old)
            dt = Text(old)
            at = top_insert_offset(dtree, dt)
            dt.replace(at, at, "".join(h + "\n" for h in header if h not in old))
            new = dt.result().rstrip("\n") + "\n\n\n" + moved_text
        else:
            future = [h for h in header if h.startswith("from __future__")]
            rest = [h for h in header if not h.startswith("from __future__")]
            new = f'"""{doc}\n\nMoved from :mod:`{src_mod}` (issue 15, step 0).\n"""\n\n'
            if future:
                new += "\n".join(future) + "\n\n"
            new += "\n".join(rest) + "\n\n" + all_text + moved_text
        dst_path.parent.mkdir(parents=True, exist_ok=True)
        dst_path.write_text(new)
        touched += [str(src_path.relative_to(root)), str(dst_path.relative_to(root))]
        log(f"moved {len(names)} definitions {src_mod} -> {dst_mod}")
    return touched


# ----------------------------------------------------------------------------- module moves


def git(root: Path, *args: str) -> None:
    subprocess.run(["git", "-C", str(root), *args], check=True, stdout=subprocess.DEVNULL)


def ensure_package(root: Path, dotted: str, doc: str) -> None:
    d = root.joinpath(*dotted.split("."))
    d.mkdir(parents=True, exist_ok=True)
    init = d / "__init__.py"
    if not init.exists():
        init.write_text(f'"""{doc}"""\n')
        log(f"created {init.relative_to(root)}")


def move_modules(root: Path, M, nm: NameMap) -> dict[str, str]:
    """git mv every module of the map; returns new path -> old dotted module of every moved file."""
    for pkg, doc in M.PACKAGES.items():
        ensure_package(root, pkg, doc)
    # packages first, then modules (a submodule entry of a moved package after its package)
    order = sorted(M.MODULES, key=lambda k: (k.count("."), k))
    for old in order:
        new = M.MODULES[old]
        # where the old module is now (its package may have moved already)
        parent_new = nm.module(old.rsplit(".", 1)[0]) if "." in old else old
        cur = f"{parent_new}.{old.rsplit('.', 1)[1]}"
        cur_p = mod_path(root, cur)
        new_p = mod_path(root, new)
        if not cur_p.exists():
            if new_p.exists():
                log(f"{old} already at {new}: skipped")
                continue
            raise RelayerError(f"module {old} not found at {cur_p.relative_to(root)}")
        if cur_p.is_dir():
            new_p = root.joinpath(*new.split("."))
        new_parent = new.rsplit(".", 1)[0]
        if new_parent not in M.PACKAGES and not root.joinpath(*new_parent.split(".")).is_dir():
            raise RelayerError(
                f"target package {new_parent} of {old} does not exist; add it to PACKAGES"
            )
        git(root, "mv", str(cur_p.relative_to(root)), str(new_p.relative_to(root)))
        log(f"git mv {cur_p.relative_to(root)} {new_p.relative_to(root)}")
    for path, content in M.FILES.items():
        p = root / path
        if not p.exists():
            p.write_text(content)
            log(f"created {path}")
    return {}


# ----------------------------------------------------------------------------- reference rewrite


def _module_bindings(tree: ast.Module, nm: NameMap) -> dict[str, str]:
    """Local names bound to a source module of a definition move (old dotted name)."""
    out = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.asname and a.name in nm.def_sources:
                    out[a.asname] = a.name
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            for a in node.names:
                full = f"{node.module}.{a.name}"
                if full in nm.def_sources:
                    out[a.asname or a.name] = full
    return out


def rewrite_python(
    src: str, nm: NameMap, in_workbench: bool, dynamic: tuple[str, ...], where: str
) -> str:
    try:
        tree = ast.parse(src)
    except SyntaxError:
        return src
    text = Text(src)
    renames: dict[str, str] = {}
    add_top: list[str] = []
    bound_names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    bound_names |= {
        a.asname or a.name.split(".")[0]
        for n in ast.walk(tree)
        if isinstance(n, (ast.Import, ast.ImportFrom))
        for a in n.names
    }

    def dynamic_lines(module: str, pairs, indent: str) -> str:
        var = "_" + module.replace(".", "_")
        add_top.append("import importlib")
        out = [f'{var} = importlib.import_module("{module}")']
        out += [f"{local} = {var}.{name}" for name, local in pairs]
        return ("\n" + indent).join(out)

    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            groups: dict[str, list[tuple[str, str | None]]] = {}
            changed = False
            for a in node.names:
                full = f"{node.module}.{a.name}"
                new_full = nm.full(full)
                if a.name == "*":
                    new_mod, new_name = nm.module(node.module), "*"
                elif new_full != full and (full in nm.defs or full in nm.modules):
                    new_mod, new_name = new_full.rsplit(".", 1)
                else:
                    new_mod, new_name = nm.module(node.module), a.name
                asname = a.asname
                if new_name != a.name and asname is None:
                    if full in nm.defs:
                        renames[a.name] = new_name  # a promoted name: use it under its new name
                    else:
                        asname = a.name  # a module whose leaf changed: keep the local name
                if new_mod != node.module or new_name != a.name:
                    changed = True
                groups.setdefault(new_mod, []).append((new_name, asname))
            dyn = in_workbench and any(m.split(".")[0] in dynamic for m in groups)
            if not changed and not dyn:
                continue
            a_, b_ = text.node_span(node)
            line_start = text.starts[node.lineno - 1]
            indent = src[line_start:a_]
            stmts = []
            for mod, names in groups.items():
                if in_workbench and mod.split(".")[0] in dynamic:
                    pkg, leaf = mod, None
                    pairs = []
                    for n, a in names:
                        if f"{mod}.{n}" in nm.modules.values():  # a module imported from a package
                            add_top.append("import importlib")
                            stmts.append(f'{a or n} = importlib.import_module("{mod}.{n}")')
                        else:
                            pairs.append((n, a or n))
                    if pairs:
                        stmts.append(dynamic_lines(pkg, pairs, indent))
                    del leaf
                else:
                    stmts.append(format_from(mod, names, indent))
            first = src[
                a_ : text.starts[node.lineno] if node.lineno < len(text.starts) else len(src)
            ]
            comment = re.search(r"#.*$", first.rstrip("\n"))
            inner = re.findall(r"#.*", src[a_:b_])
            out = ("\n" + indent).join(stmts)
            if comment and node.end_lineno > node.lineno:
                inner = inner[1:]
                head, sep, tail = out.partition("\n")
                out = f"{head}  {comment.group(0)}{sep}{tail}"
            if inner:
                log(f"WARNING {where}:{node.lineno}: comments inside an import dropped: {inner}")
            text.replace(a_, b_, out)
        elif isinstance(node, ast.Import) and in_workbench:
            for a in node.names:
                new = nm.module(a.name)
                if new.split(".")[0] in dynamic:
                    if not a.asname or len(node.names) != 1:
                        raise RelayerError(
                            f"{where}:{node.lineno}: 'import {a.name}' without alias "
                            "would import studies statically"
                        )
                    a_, b_ = text.node_span(node)
                    add_top.append("import importlib")
                    text.replace(a_, b_, f'{a.asname} = importlib.import_module("{new}")')

    # attribute uses through a module alias: alias.moved -> newalias.newname
    binds = _module_bindings(tree, nm)
    added_alias: dict[str, str] = {}
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name)
            and node.value.id in binds
        ):
            src_mod = binds[node.value.id]
            new_full = nm.def_sources[src_mod].get(node.attr)
            if new_full is None:
                continue
            new_mod, new_name = new_full.rsplit(".", 1)
            alias = added_alias.get(new_mod)
            if alias is None:
                parent, leaf = new_mod.rsplit(".", 1)
                alias = leaf
                if alias in bound_names:
                    alias = f"{parent.rsplit('.', 1)[-1]}_{leaf}"
                added_alias[new_mod] = alias
                bound_names.add(alias)
                add_top.append(
                    f"from {parent} import {leaf}" + ("" if alias == leaf else f" as {alias}")
                )
            a_, b_ = text.node_span(node)
            text.replace(a_, b_, f"{alias}.{new_name}")

    # setattr(module_alias, "moved_name", ...) would patch a name the module no longer uses
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Call)
            and isinstance(node.func, (ast.Attribute, ast.Name))
            and getattr(node.func, "attr", getattr(node.func, "id", None)) == "setattr"
            and len(node.args) >= 2
            and isinstance(node.args[0], ast.Name)
            and node.args[0].id in binds
            and isinstance(node.args[1], ast.Constant)
            and node.args[1].value in nm.def_sources[binds[node.args[0].id]]
        ):
            log(
                f"WARNING {where}:{node.lineno}: setattr on {binds[node.args[0].id]} of a moved "
                f"name {node.args[1].value!r}: patch it where it is used now (fix by hand)"
            )

    # promoted names imported without alias: rename their uses in this file
    if renames:
        for node in ast.walk(tree):
            if isinstance(node, ast.Name) and node.id in renames:
                a_, b_ = text.node_span(node)
                text.replace(a_, b_, renames[node.id])

    out = text.result()
    if add_top:
        extra = [line for line in dict.fromkeys(add_top) if line not in out.splitlines()]
        if extra:
            otree = ast.parse(out)
            ot = Text(out)
            at = top_insert_offset(otree, ot)
            ot.replace(at, at, "".join(e + "\n" for e in extra))
            out = ot.result()
    return out


def wrap_long(src: str, before: str, where: str) -> str:
    """Re-wrap lines a rewrite made longer than LINE: docstring lines and whole-line comments."""
    old_long = {ln for ln in before.splitlines() if len(ln) > LINE}
    lines = src.splitlines(keepends=True)
    if not any(len(ln.rstrip("\n")) > LINE and ln.rstrip("\n") not in old_long for ln in lines):
        return src
    in_string: set[int] = set()
    try:
        for tok in tokenize.generate_tokens(io.StringIO(src).readline):
            if tok.type == tokenize.STRING and tok.string.lstrip("rbuRBU")[:3] in ('"""', "'''"):
                in_string.update(
                    range(tok.start[0], tok.end[0] + 1)
                )  # triple-quoted: split at a space
    except (tokenize.TokenError, SyntaxError):
        return src
    out = []
    for i, ln in enumerate(lines, start=1):
        body = ln.rstrip("\n")
        nl = ln[len(body) :]
        if len(body) <= LINE or body in old_long:
            out.append(ln)
            continue
        indent = body[: len(body) - len(body.lstrip())]
        comment = body.lstrip().startswith("#")
        cut = body.rfind(" ", len(indent) + 8, LINE + 1)
        if (comment or i in in_string) and cut > 0:
            prefix = indent + ("# " if comment else "")
            out.append(body[:cut] + "\n")
            out.append(prefix + body[cut + 1 :] + nl)
        else:
            log(f"WARNING {where}:{i}: line longer than {LINE} after the rewrite (fix by hand)")
            out.append(ln)
    return "".join(out)


def path_map(nm: NameMap) -> dict[str, str]:
    out = {}
    for old, new in nm.modules.items():
        pkg = old in nm.packages
        out[rel_py(old, pkg)] = rel_py(new, pkg)
    return out


def rewrite_text(
    src: str, dotted: re.Pattern, nm: NameMap, paths: re.Pattern, pmap: dict[str, str]
) -> str:
    src = dotted.sub(lambda m: nm.full(m.group(1)), src)
    if not pmap:  # no module moved: no path to rewrite
        return src

    def repl(m: re.Match) -> str:
        new = pmap[m.group(1)]
        pad = m.group(2) or ""
        if len(pad) >= 2:  # a column of a table: keep the next column where it was
            pad = " " * max(2, len(pad) - (len(new) - len(m.group(1))))
        return new + pad

    return paths.sub(repl, src)


def scope_files(root: Path, M) -> list[Path]:
    files = []
    excl = [root / e for e in M.EXCLUDE]
    for entry in M.SCOPE:
        p = root / entry
        if p.is_file():
            files.append(p)
        elif p.is_dir():
            for f in sorted(p.rglob("*")):
                if (
                    f.is_file()
                    and "__pycache__" not in f.parts
                    and f.suffix not in (".pyc", ".png", ".svg")
                ):
                    files.append(f)
    return [f for f in files if not any(f == e or e in f.parents for e in excl)]


def rewrite_references(root: Path, M, nm: NameMap) -> list[Path]:
    dotted = dotted_pattern(list(nm.modules) + list(nm.defs))
    pmap = path_map(nm)
    alts = "|".join(re.escape(k) for k in sorted(pmap, key=len, reverse=True))
    paths = re.compile(rf"(?<![\w/.])({alts})(?![\w])( {{2,}})?")
    changed = []
    for f in scope_files(root, M):
        try:
            src = f.read_text()
        except UnicodeDecodeError:
            continue
        new = src
        rel = f.relative_to(root).as_posix()
        if f.suffix == ".py":
            new = rewrite_python(new, nm, rel.startswith("workbench/"), M.DYNAMIC_PREFIXES, rel)
        for pat, repl in getattr(M, "TEXT_RULES", []):
            new = re.sub(pat, repl, new)
        new = rewrite_text(new, dotted, nm, paths, pmap)
        if f.suffix == ".py" and new != src:
            new = wrap_long(new, src, rel)
        if new != src:
            f.write_text(new)
            changed.append(f)
    log(f"rewrote references in {len(changed)} files")
    left = []
    for f in scope_files(root, M):
        try:
            txt = f.read_text()
        except UnicodeDecodeError:
            continue
        for i, line in enumerate(txt.splitlines(), start=1):
            if dotted.search(line) or paths.search(line):
                left.append(f"{f.relative_to(root)}:{i}: {line.strip()[:80]}")
    for x in left:
        log(f"WARNING old name left: {x}")
    log(f"old module / definition names left in the scope: {len(left)}")
    return changed


# ----------------------------------------------------------------------------- main


def ruff(root: Path, ruff_bin: str, targets: list[str]) -> None:
    targets = [t for t in targets if (root / t).exists()]
    cmd = [ruff_bin, "check", "--fix", "--select", "F401,I", "--quiet", *targets]
    r = subprocess.run(cmd, cwd=root)
    log(f"{' '.join(cmd)} -> exit {r.returncode}")


def main(argv: list[str] | None = None) -> int:
    here = Path(__file__).resolve().parent
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("repo", type=Path)
    ap.add_argument("--map", type=Path, default=here / "MAP.py")
    ap.add_argument("--ruff", default="ruff", help="ruff executable (default: ruff on PATH)")
    ap.add_argument("--no-ruff", action="store_true")
    args = ap.parse_args(argv)
    root = args.repo.resolve()
    t0 = time.process_time()
    w0 = time.time()
    M = load_map(args.map)
    try:
        status = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
        if status.strip() and not all(mod_path(root, new).exists() for new in M.MODULES.values()):
            raise RelayerError(f"{root} has uncommitted changes; apply the relayer to a clean tree")
        nm = build_namemap(root, M)
        move_definitions(root, M, nm, check_only=True)  # refuse before writing anything
        for pkg, doc in M.PACKAGES.items():
            ensure_package(root, pkg, doc)
        move_definitions(root, M, nm)
        move_modules(root, M, nm)
        rewrite_references(root, M, nm)
    except RelayerError as exc:
        print(f"relayer: REFUSED: {exc}", file=sys.stderr)
        return 2
    if not args.no_ruff:
        ruff(root, args.ruff, ["workbench", "studies", "tests", "benchmarks", "examples", "tools"])
    git(root, "add", "-A", "workbench", "studies")
    log(f"done in {time.time() - w0:.1f} s wall, {time.process_time() - t0:.1f} s CPU")
    return 0


if __name__ == "__main__":
    sys.exit(main())
