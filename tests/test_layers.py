"""The package layout is the design: imports point down the layers only, and no two modules import each other.

Every import in ``cosim`` counts, including those inside functions (lazy) and
under ``TYPE_CHECKING`` (type-only): each is a dependency of the module.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "cosim"

#: lowest first; a module may import from its own layer and the layers before it
LAYERS: tuple[tuple[str, ...], ...] = (
    ("cosim.errors", "cosim.atomic_files", "cosim.input_limits", "cosim.fmu_build", "cosim.fmu_guard", "cosim.models"),
    ("cosim.master",),
    ("cosim.scenario",),
    ("cosim.xy",),
    ("cosim.runs",),
    ("cosim.processes",),
    ("cosim.interop", "cosim.studies"),
    ("cosim.cli", "cosim.__main__", "cosim"),
)


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def layer(module: str) -> int:
    best = None
    for index, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            if module == prefix or module.startswith(prefix + "."):
                if best is None or len(prefix) > best[1]:
                    best = (index, len(prefix))
    if best is None:
        raise AssertionError(f"{module} is in no layer: add it to LAYERS")
    return best[0]


def imports(module: str, path: Path, known: set[str]) -> set[str]:
    """Every cosim module that ``module`` imports, wherever the import stands."""
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                origin = ".".join(base + ([node.module] if node.module else []))
            else:
                origin = node.module or ""
            # `from package import module` names a module; `from module import name` the module itself
            names = [f"{origin}.{alias.name}" if f"{origin}.{alias.name}" in known else origin
                     for alias in node.names]
        else:
            continue
        for name in names:
            while name and name not in known:
                name = name.rpartition(".")[0]
            if name and name != module:
                found.add(name)
    return found


def graph() -> dict[str, set[str]]:
    known = modules()
    return {name: imports(name, path, set(known)) for name, path in known.items()}


def test_every_import_points_down_the_layers() -> None:
    upward = [f"{m} (layer {layer(m)}) imports {d} (layer {layer(d)})"
              for m, deps in graph().items() for d in sorted(deps) if layer(d) > layer(m)]
    assert not upward, "imports that point up:\n" + "\n".join(upward)


def test_the_models_import_only_each_other_since_every_fmu_bundles_a_copy_of_them() -> None:
    outside = [f"{m} imports {d}" for m, deps in graph().items() if m.startswith("cosim.models")
               for d in sorted(deps) if not d.startswith("cosim.models")]
    assert not outside, outside


#: inside the master, lowest first: the FMI layer, the names and the recorders; what fills inputs and steps (the
#: compiled loop too); the execution; what drives it
MASTER_LAYERS: tuple[tuple[str, ...], ...] = (
    ("cosim.master.system_spec", "cosim.master.timebase", "cosim.master.fmi", "cosim.master.instances",
     "cosim.master.history", "cosim.master.observers", "cosim.master.parameters",
     "cosim.master.algorithms.dependencies", "cosim.master.algorithms.events", "cosim.master.declared_units",
     "cosim.master.series", "cosim.master.texts", "cosim.master.block_recorder"),
    ("cosim.master.feeds", "cosim.master.connections", "cosim.master.manipulators", "cosim.master.algorithms.base",
     "cosim.master.algorithms.fixed_step", "cosim.master.algorithms.error_control", "cosim.master.kernel"),
    ("cosim.master.execution",),
    ("cosim.master.preflight", "cosim.master.stepping", "cosim.master", "cosim.master.algorithms"),
)


def test_inside_the_master_imports_point_down_too() -> None:
    def sublayer(module: str) -> int:
        matches = [(i, len(p)) for i, prefixes in enumerate(MASTER_LAYERS) for p in prefixes
                   if module == p or module.startswith(p + ".")]
        assert matches, f"{module} is in no layer of the master: add it to MASTER_LAYERS"
        return max(matches, key=lambda m: m[1])[0]

    edges = {m: d for m, d in graph().items() if m.startswith("cosim.master")}
    upward = [f"{m} imports {d}" for m, deps in edges.items() for d in sorted(deps)
              if d.startswith("cosim.master") and sublayer(d) > sublayer(m)]
    assert not upward, upward


def test_no_two_modules_import_each_other_even_indirectly() -> None:
    edges = graph()
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(node: str) -> None:           # Tarjan's strongly connected components
        index[node] = low[node] = len(index)
        stack.append(node)
        for nxt in edges[node]:
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                top = stack.pop()
                component.append(top)
                if top == node:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for node in sorted(edges):
        if node not in index:
            visit(node)
    assert not cycles, "modules that import each other: " + "; ".join(", ".join(c) for c in cycles)


@pytest.mark.parametrize("source, expected", [
    ("from cosim.xy import metrics\n", {"cosim.xy.metrics"}),
    ("def f():\n    from cosim.runs.cosimulation import simulate\n", {"cosim.runs.cosimulation"}),
    ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from cosim.cli import main\n", {"cosim.cli"}),
    ("from ..errors import CosimError\n", {"cosim.errors"}),
])
def test_the_walk_sees_plain_lazy_type_only_and_relative_imports(tmp_path: Path, source: str, expected) -> None:
    path = tmp_path / "probe.py"
    path.write_text(source)
    known = set(modules())
    assert imports("cosim.master.probe", path, known) == expected


def test_a_module_outside_every_layer_is_an_error() -> None:
    with pytest.raises(AssertionError, match="in no layer"):
        layer("cosim_other.thing")


def test_the_readme_architecture_table_lists_every_module_once() -> None:
    import re

    text = (PACKAGE.parent / "README.md").read_text()
    section = text[text.index("## Architecture"):text.index("\n## ", text.index("## Architecture") + 1)]
    listed = [m.group(1) for m in re.finditer(r"^\| `([\w/]+\.py)` \|", section, flags=re.M)]
    tree = sorted(str(p.relative_to(PACKAGE)) for p in PACKAGE.rglob("*.py")
                  if p.name != "__init__.py" or p.parent == PACKAGE)
    assert sorted(listed) == tree, {"not in the README": sorted(set(tree) - set(listed)),
                                    "not in the tree": sorted(set(listed) - set(tree)),
                                    "twice": sorted({m for m in listed if listed.count(m) > 1})}


#: names of the public API's functions (``cosim.run``, ``cosim.load``, ``cosim.fit``, ...) that no module or package
#: may take: ``cosim.run`` would be the module, not the function
PUBLIC_FUNCTIONS = ("run", "load", "fit", "simulate", "plot")


def test_every_module_name_is_unique_and_none_is_named_like_a_public_function() -> None:
    names: dict[str, list[str]] = {}
    for path in PACKAGE.rglob("*.py"):
        if path.name != "__init__.py":
            names.setdefault(path.stem, []).append(str(path.relative_to(PACKAGE)))
    assert not {n: p for n, p in names.items() if len(p) > 1}
    packages = {p.name for p in PACKAGE.rglob("*") if p.is_dir() and (p / "__init__.py").exists()}
    assert not (set(names) | packages) & set(PUBLIC_FUNCTIONS)


def test_the_execution_asks_its_parts_what_they_can_do_and_tests_no_type() -> None:
    """The compiled loop is a capability the algorithm, the manipulators and the observers declare: the execution
    compares no ``type(...)`` and counts no manipulator by position."""
    tree = ast.parse((PACKAGE / "master" / "execution.py").read_text())
    compared_types = [node.lineno for node in ast.walk(tree) if isinstance(node, ast.Compare)
                      and any(isinstance(side, ast.Call) and getattr(side.func, "id", None) == "type"
                              for side in (node.left, *node.comparators))]
    assert not compared_types, f"type() compared at lines {compared_types}"
    counted = [node.lineno for node in ast.walk(tree) if isinstance(node, ast.Call)
               and getattr(node.func, "id", None) == "len" and "manipulators" in ast.unparse(node)]
    assert not counted, f"manipulators counted at lines {counted}"
