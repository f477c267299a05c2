"""The package's layers hold (docs/architecture.md): imports run one way, no private name crosses.

Every import of ``src/vbisi``, function-level ones included, is parsed from the source (nothing is
imported), so the rule holds for code paths no test runs. The rule:

- a module imports only from a lower layer or from its own layer's folder (never a sibling layer:
  ``inverse``, ``field`` and ``monitor`` are independent of each other, and so are
  ``experiments`` and ``present``);
- the imports inside one layer have no circle;
- no ``from x import _name`` across modules, and a private module (``_x.py``) is imported only
  from its own folder; ``from vbisi import __version__`` is the one name taken from the package.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"

#: (rank, name) of each layer; the same rank means siblings, which may not import each other
LAYERS: dict[str, tuple[int, str]] = {
    "vbisi.errors": (0, "base"),
    "vbisi.base": (0, "base"),
    "vbisi.model": (1, "model"),
    "vbisi.inverse": (2, "inverse"),
    "vbisi.field": (2, "field"),
    "vbisi.monitor": (2, "monitor"),
    "vbisi.synth": (3, "synth"),
    "vbisi.io": (4, "io"),
    "vbisi.app": (5, "app"),
    "vbisi.experiments": (6, "experiments"),
    "vbisi.present": (6, "present"),
    "vbisi.api": (7, "api"),
    "vbisi.cli": (8, "cli"),
    "vbisi.__main__": (8, "cli"),
}


@dataclass(frozen=True)
class Import:
    """One import statement's edge: ``module`` imports ``target`` (a module) for ``names``."""

    module: str
    target: str
    names: tuple[str, ...]
    line: int


def modules(root: Path = SRC) -> dict[str, Path]:
    """Dotted name -> file of every module under ``root / "vbisi"``."""
    found = {}
    for path in sorted((root / "vbisi").rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        found[".".join(parts)] = path
    return found


def imports(root: Path = SRC) -> Iterator[Import]:
    """Every ``vbisi`` import in the package, at any depth of the source (functions included)."""
    mods = modules(root)
    for name, path in mods.items():
        package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        for node in ast.walk(ast.parse(path.read_text("utf-8"), str(path))):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name.split(".")[0] == "vbisi":
                        yield Import(name, alias.name, (), node.lineno)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package[: len(package) - node.level + 1]
                    target = ".".join([*base, *([node.module] if node.module else [])])
                else:
                    target = node.module or ""
                if target.split(".")[0] != "vbisi":
                    continue
                for alias in node.names:
                    sub = f"{target}.{alias.name}"
                    if sub in mods:  # ``from vbisi.model import road``: the module itself
                        yield Import(name, sub, (), node.lineno)
                    else:
                        yield Import(name, target, (alias.name,), node.lineno)


def layer(module: str) -> tuple[int, str] | None:
    """The layer of a dotted module name (None for the package itself)."""
    for prefix, value in LAYERS.items():
        if module == prefix or module.startswith(prefix + "."):
            return value
    return None


def violations(root: Path = SRC) -> list[str]:
    """Every import that breaks the rule, as ``module:line -> target (why)``."""
    bad = []
    for imp in imports(root):
        where = f"{imp.module}:{imp.line} -> {imp.target}"
        if imp.target == "vbisi":
            if set(imp.names) - {"__version__"}:
                bad.append(f"{where} {imp.names} (only __version__ comes from the package)")
            continue
        mine, theirs = layer(imp.module), layer(imp.target)
        if mine is None or theirs is None:
            bad.append(f"{where} (a module outside every layer)")
            continue
        if theirs[0] > mine[0] or (theirs[0] == mine[0] and theirs[1] != mine[1]):
            bad.append(f"{where} ({mine[1]} may not import {theirs[1]})")
        private = [n for n in imp.names if n.startswith("_") and not n.startswith("__")]
        if private:
            bad.append(f"{where} {private} (a private name across modules)")
        leaf = imp.target.rsplit(".", 1)
        if leaf[-1].startswith("_") and not leaf[-1].startswith("__"):
            own = imp.module if imp.module in _packages(root) else imp.module.rsplit(".", 1)[0]
            if leaf[0] != own:
                bad.append(f"{where} (a private module outside its folder)")
    return bad


def _packages(root: Path) -> set[str]:
    return {name for name, path in modules(root).items() if path.name == "__init__.py"}


def cycles(root: Path = SRC) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), sorted."""
    mods = modules(root)
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for imp in imports(root):
        if imp.target in mods and imp.target != imp.module:
            graph[imp.module].add(imp.target)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return sorted(found)


def test_every_module_is_in_a_layer():
    outside = [m for m in modules() if m != "vbisi" and layer(m) is None]
    assert outside == []


def test_imports_run_down_the_layers_and_no_private_name_crosses():
    assert violations() == []


def test_no_import_circle():
    assert cycles() == []


def test_the_checker_sees_function_level_and_relative_imports(tmp_path):
    pkg = tmp_path / "vbisi"
    (pkg / "model").mkdir(parents=True)
    (pkg / "app").mkdir()
    for folder in (pkg, pkg / "model", pkg / "app"):
        (folder / "__init__.py").write_text("")
    (pkg / "model" / "a.py").write_text("def f():\n    from vbisi.app import b\n")
    (pkg / "app" / "b.py").write_text("from ..model.a import _hidden\nfrom . import c\n")
    (pkg / "app" / "c.py").write_text("import vbisi.app.b\n")
    bad = violations(tmp_path)
    assert any("vbisi.model.a:2 -> vbisi.app.b (model may not import app)" in b for b in bad)
    assert any("['_hidden'] (a private name" in b for b in bad)
    assert cycles(tmp_path) == [["vbisi.app.b", "vbisi.app.c", "vbisi.model.a"]]


def test_the_command_line_parser_loads_no_numerical_module():
    import json
    import subprocess
    import sys

    code = (
        "import sys, json\n"
        "from vbisi.cli.commands import build_parser\n"
        "build_parser()\n"
        "print(json.dumps(sorted(sys.modules)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = set(json.loads(out.stdout))
    assert not loaded & {"numpy", "scipy", "numba", "matplotlib", "sqlalchemy", "dask"}
