"""The house has no circle: every import in src/flexarm points down the layers of docs/architecture.md.

The imports are read with ``ast`` from the source (nothing is imported), at module level and inside
functions alike (a lazy import is an import); only imports under ``if TYPE_CHECKING:`` are left out (they
never run: annotations, not dependencies). A unit is a top-level module or subpackage of flexarm; a unit
may import only units of a lower layer (units of one layer are independent of each other), and no two
modules may import each other, directly or round a longer loop. An exception has to be listed in
``ALLOWED`` with its reason. And no source file is over ``MAX_LINES`` (450) lines (issue 20).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "flexarm"

LAYERS: tuple[tuple[str, ...], ...] = (
    ("errors", "poles", "_threads", "_version"),  # no flexarm imports
    ("params",),  # parameters alone
    ("plant",),  # the arm, its sensors and actuator
    ("control", "ident"),  # LQG design and analysis; eigenvalue identification
    ("adapt", "sim"),  # the regulator (never sim: it runs in a user's loop); the engine over controller objects
    ("controllers", "feasibility"),  # the registry (names -> controllers); can an apparatus run the experiments
    ("sweep",),  # campaigns
    ("envs", "figures"),  # Gymnasium environments; plots
    ("cli",),  # the command (one module per sub-command)
    ("__init__",),  # the package's lazy facade, which loads every subpackage on first use
)
"""Lowest first. The order of Figure 3's loop: plant -> control/ident -> adapt; sim runs any controller."""

ALLOWED: dict[tuple[str, str], str] = {}
"""(importing module, imported module) -> why an import against the layers is accepted. None today."""

RANK = {unit: rank for rank, units in enumerate(LAYERS) for unit in units}


def _module_name(path: Path) -> str:
    parts = path.relative_to(SRC.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_module(name: str) -> bool:
    rel = Path(*name.split(".")[1:]) if "." in name else Path()
    return (SRC / rel).with_suffix(".py").is_file() or (SRC / rel / "__init__.py").is_file()


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(path: Path, source: str | None = None) -> list[tuple[str, int]]:
    """The flexarm modules ``path`` imports (resolved to a module, not a name in it), with line numbers;
    ``source`` instead of the file's text (the check's own test)."""
    module = _module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = []
    tree = ast.parse(path.read_text(encoding="utf-8") if source is None else source, filename=str(path))
    typing_only = {id(n) for block in ast.walk(tree) if isinstance(block, ast.If) and _is_type_checking(block.test)
                   for stmt in block.body for n in ast.walk(stmt)}
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names if a.name.split(".")[0] == "flexarm"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "flexarm":
                continue
            # 'from x import y': y is a module when x/y exists, otherwise a name defined in x
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                out.append((sub if _is_module(sub) else target, node.lineno))
    return out


def _unit(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _graph() -> dict[str, list[tuple[str, int]]]:
    return {_module_name(p): _imports(p) for p in sorted(SRC.rglob("*.py"))}


def test_every_unit_has_a_layer():
    units = {_unit(m) for m in _graph()}
    assert units <= set(RANK), f"units without a layer in LAYERS: {sorted(units - set(RANK))}"
    assert len(RANK) == sum(len(layer) for layer in LAYERS), "a unit is listed in two layers"


def test_no_import_points_up_or_sideways():
    bad = []
    for module, imports in _graph().items():
        for target, line in imports:
            a, b = _unit(module), _unit(target)
            if a == b or (module, target) in ALLOWED:
                continue
            if RANK[b] >= RANK[a]:
                bad.append(f"{module}:{line} imports {target} ({a}, layer {RANK[a]} -> {b}, layer {RANK[b]})")
    assert not bad, "imports against the layers:\n" + "\n".join(bad)


def test_no_module_cycle():
    # Within a unit too: a module and the package __init__ that re-exports it are not a cycle (the
    # __init__ imports its submodules; a submodule that imported its own package's __init__ would be).
    graph = {m: {t for t, _ in imports if t != m and (m, t) not in ALLOWED} for m, imports in _graph().items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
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
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert not cycles, f"import cycles: {cycles}"


@pytest.mark.parametrize(("source", "expected"), [
    ("from ..adapt import SelfTuningRegulator\n", ["flexarm.adapt"]),
    ("def f():\n    from ..controllers import make_controller\n", ["flexarm.controllers"]),
    ("from .. import sim\n", ["flexarm.sim"]),
    ("import flexarm.sweep.store\n", ["flexarm.sweep.store"]),
    ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from ..sim import Signals\nfrom ..sim import run\n",
     ["flexarm.sim"]),  # the annotation's import is left out, the other one found
])
def test_the_check_sees_module_level_and_lazy_imports(source, expected):
    # the parser itself, on fabricated source placed as flexarm/plant/_probe.py: each import is upward from plant
    found = [t for t, _ in _imports(SRC / "plant" / "_probe.py", source)]
    assert found == expected
    assert all(RANK[_unit(t)] > RANK["plant"] for t in found)


MAX_LINES = 450
"""Issue 20's acceptance: no source file of the package over 450 lines (one job per file)."""


def _too_long(root: Path, limit: int = MAX_LINES) -> list[str]:
    out = []
    for path in sorted(root.rglob("*.py")):
        n = len(path.read_text(encoding="utf-8").splitlines())
        if n > limit:
            out.append(f"{path.relative_to(root.parent)}: {n} lines")
    return out


def test_no_source_file_is_over_450_lines():
    bad = _too_long(SRC)
    assert not bad, f"source files over {MAX_LINES} lines (split them, one job each):\n" + "\n".join(bad)


def test_the_line_check_names_a_long_file(tmp_path):
    # the check itself, on fabricated files: one at the limit passes, one line more is named with its count
    pkg = tmp_path / "flexarm"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "ok.py").write_text("x = 1\n" * MAX_LINES, encoding="utf-8")
    (pkg / "sub" / "long.py").write_text("x = 1\n" * (MAX_LINES + 1), encoding="utf-8")
    assert _too_long(pkg) == [f"flexarm/sub/long.py: {MAX_LINES + 1} lines"]
