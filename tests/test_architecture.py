"""The repository's import graph: the library's modules form no circle, each layer imports
only the layers below it (csid_jax < experiments < benchmarks < tests), nothing outside
the library reaches into its private modules, and inside the library the solve knows no
model and neither model knows the other (they meet in the protocol, csid_jax._model)."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# Each package and what it may import of the repository's own packages.
LAYERS = {
    "csid_jax": set(),
    "experiments": {"csid_jax"},
    "benchmarks": {"csid_jax", "experiments"},
    "examples": {"csid_jax"},
    "tools": {"csid_jax"},
}
OWN = {"csid_jax", "experiments", "benchmarks", "tests", "examples", "tools"}


def _modules(package: str) -> dict[str, Path]:
    """Dotted module name -> file, for every .py file under `package`."""
    out = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _imports(module: str, path: Path) -> set[str]:
    """The absolute names `module` imports (relative imports resolved)."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module
            names.add(stem)
            names.update(f"{stem}.{alias.name}" for alias in node.names)
    return names


def test_the_library_has_no_import_circle():
    modules = _modules("csid_jax")
    graph = {
        m: {n for n in _imports(m, p) if n in modules and n != m and n != "csid_jax"}
        for m, p in modules.items()
        if m != "csid_jax"
    }
    state: dict[str, str] = {}

    def visit(m, path):
        state[m] = "open"
        for n in sorted(graph.get(m, ())):
            assert state.get(n) != "open", f"import circle: {' -> '.join(path + [m, n])}"
            if n not in state:
                visit(n, path + [m])
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m, [])


@pytest.mark.parametrize("package", sorted(LAYERS))
def test_each_layer_imports_only_the_layers_below_it_and_no_private_module(package):
    wrong = []
    for module, path in _modules(package).items():
        for name in _imports(module, path):
            top = name.split(".")[0]
            if top in OWN and top != package and top not in LAYERS[package]:
                wrong.append(f"{path.relative_to(ROOT)} imports {name} (upward)")
            if top == "csid_jax" and package != "csid_jax":
                if any(part.startswith("_") for part in name.split(".")[1:2]):
                    wrong.append(f"{path.relative_to(ROOT)} imports the private {name}")
    assert not wrong, "\n".join(wrong)


# Rules inside the library: each family of modules and the library modules it must not
# import (directly). The model protocol (csid_jax._model) stands between them.
PLANAR = {"_closed_loop", "_dynamics", "_integrals", "_planar_model", "_planar_slew", "_planar_trajectory"}
SPATIAL = {"_spatial_dynamics", "_spatial_loop", "_spatial_model", "_spatial_scenario", "_spatial_slew",
           "_spatial_trajectory", "_frame", "_rotation"}  # fmt: skip
SOLVE = {"_model", "_shared", "_simulate", "_discrete_adjoint", "_sensitivity", "_performance", "_stiffness", "_slew"}
OPTIMIZERS = {"_bfgs", "_gauss_newton", "_newton", "_spg", "_two_metric", "_paper_descent", "_optax_projected",
              "_optimizer", "_line_search", "_minimize", "_record", "_registry", "_run_checks", "_problem", "_stop"}  # fmt: skip
SIMULATION = SOLVE - {"_slew"} | {"_performance_objective"} | PLANAR | SPATIAL
RULES = {
    "the solve and the protocol know no model": (SOLVE, PLANAR | SPATIAL),
    "the 3-D model does not know the planar one": (SPATIAL, PLANAR),
    "the planar model does not know the 3-D one": (PLANAR, SPATIAL),
}
# Rules on everything a module imports, directly or through others.
TRANSITIVE_RULES = {"the optimizers know no simulation": (OPTIMIZERS, SIMULATION)}


def _library_graph() -> dict[str, set[str]]:
    """Private module name (`_simulate`) -> the private library modules it imports."""
    modules = _modules("csid_jax")
    return {
        m.split(".")[-1]: {n.split(".")[1] for n in _imports(m, p) if n.startswith("csid_jax._")}
        for m, p in modules.items()
        if m != "csid_jax"
    }


def _reach(graph: dict[str, set[str]], module: str) -> set[str]:
    """Every module `module` imports, directly or through others."""
    seen, todo = set(), [module]
    while todo:
        for name in graph.get(todo.pop(), ()):
            if name not in seen:
                seen.add(name)
                todo.append(name)
    return seen


def _violations(graph: dict[str, set[str]]) -> list[str]:
    direct = [
        f"{rule}: {module} imports {name}"
        for rule, (family, forbidden) in RULES.items()
        for module in sorted(family & set(graph))
        for name in sorted(graph[module] & forbidden)
    ]
    return direct + [
        f"{rule}: {module} reaches {name}"
        for rule, (family, forbidden) in TRANSITIVE_RULES.items()
        for module in sorted(family & set(graph))
        for name in sorted(_reach(graph, module) & forbidden)
    ]


def test_the_library_families_keep_their_import_rules():
    graph = _library_graph()
    assert set().union(PLANAR, SPATIAL, SOLVE, OPTIMIZERS, SIMULATION) <= set(graph), "a module named in the rules is gone"
    assert not _violations(graph), "\n".join(_violations(graph))


def test_a_planted_violation_of_a_family_rule_is_found():
    """The rules are live: the 3-D loop importing the planar closed loop, or the solve
    importing the 3-D model, is reported."""
    graph = _library_graph()
    planted = {**graph, "_spatial_loop": graph["_spatial_loop"] | {"_closed_loop"}}
    assert _violations(planted) == ["the 3-D model does not know the planar one: _spatial_loop imports _closed_loop"]
    planted = {**graph, "_simulate": graph["_simulate"] | {"_spatial_loop"}}
    assert _violations(planted) == ["the solve and the protocol know no model: _simulate imports _spatial_loop"]
    planted = {**graph, "_problem": graph["_problem"] | {"_performance_objective"}}  # as it did before the split
    found = _violations(planted)
    assert "the optimizers know no simulation: _problem reaches _simulate" in found
    assert all(line.startswith("the optimizers know no simulation") for line in found)
