"""The repository's import graph: the library's modules form no circle, each layer imports
only the layers below it (csid_jax < experiments < benchmarks < tests), nothing outside
the library reaches into its private modules, and inside the library the solve knows no
model and neither model knows the other (they meet in the protocol, csid_jax._model)."""

import ast
from pathlib import Path

import pytest

pytestmark = pytest.mark.loop  # the development loop (docs/tests.md)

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


# Rules inside the library, on its family sub-packages (csid_jax/_planar/, _spatial/,
# _solve/, ...): each family and the library modules it must not import (directly). The
# model protocol (csid_jax._model) stands between the models and the rest.
def _family(*prefixes: str):
    """A family: the private module names (`_solve._simulate`) under any of `prefixes`."""
    return lambda name: any(name == p or name.startswith(p + ".") for p in prefixes)


PLANAR = _family("_planar")
SPATIAL = _family("_spatial")
MODELS = _family("_planar", "_spatial")
SOLVE = _family("_solve", "_model", "_shared", "_structure")
OPTIMIZERS = _family("_optimizers", "_problem")
SIMULATION = _family("_solve._simulate", "_solve._discrete_adjoint", "_solve._stiffness", "_performance",
                     "_planar", "_spatial", "_model", "_shared")  # fmt: skip
RULES = {
    "the solve, the structure and the protocol know no model": (SOLVE, MODELS),
    "the 3-D model does not know the planar one": (SPATIAL, PLANAR),
    "the planar model does not know the 3-D one": (PLANAR, SPATIAL),
}
# Rules on everything a module imports, directly or through others.
TRANSITIVE_RULES = {"the optimizers know no simulation": (OPTIMIZERS, SIMULATION)}


def _library_graph() -> dict[str, set[str]]:
    """Private module name (`_solve._simulate`; a family's `__init__` is `_planar`) -> the
    private library modules it imports."""
    modules = _modules("csid_jax")
    strip = len("csid_jax.")
    return {
        m[strip:]: {n[strip:] for n in _imports(m, p) if n in modules}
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
        for module in sorted(filter(family, graph))
        for name in sorted(filter(forbidden, graph[module]))
    ]
    return direct + [
        f"{rule}: {module} reaches {name}"
        for rule, (family, forbidden) in TRANSITIVE_RULES.items()
        for module in sorted(filter(family, graph))
        for name in sorted(filter(forbidden, _reach(graph, module)))
    ]


def test_each_family_is_a_sub_package_the_rules_see():
    graph = _library_graph()
    for family in (PLANAR, SPATIAL, SOLVE, OPTIMIZERS):
        assert len(list(filter(family, graph))) >= 3, "a family named in the rules is gone"
    assert not [m for m in graph if "." not in m and m not in {"_model", "_shared", "_saturation", "_arguments", "_runtime"}
                and not (ROOT / "csid_jax" / m).is_dir()], "a flat module outside the families"  # fmt: skip


def test_the_library_families_keep_their_import_rules():
    graph = _library_graph()
    assert not _violations(graph), "\n".join(_violations(graph))


def test_a_planted_violation_of_a_family_rule_is_found():
    """The rules are live: the 3-D loop importing the planar closed loop, or the solve
    importing the 3-D model, is reported."""
    graph = _library_graph()
    planted = {
        **graph,
        "_spatial._closed_loop": graph["_spatial._closed_loop"] | {"_planar._closed_loop"},
    }
    assert _violations(planted) == [
        "the 3-D model does not know the planar one: _spatial._closed_loop imports _planar._closed_loop"
    ]
    planted = {**graph, "_solve._simulate": graph["_solve._simulate"] | {"_spatial._closed_loop"}}
    assert _violations(planted) == [
        "the solve, the structure and the protocol know no model: _solve._simulate imports _spatial._closed_loop"
    ]
    planted = {
        **graph,
        "_problem._problem": graph["_problem._problem"] | {"_performance._objective"},
    }  # as before the split
    found = _violations(planted)
    assert "the optimizers know no simulation: _problem._problem reaches _solve._simulate" in found
    assert all(line.startswith("the optimizers know no simulation") for line in found)


def _script_violations(graph: dict[str, set[str]]) -> list[str]:
    """Outside the library: the task engine knows no paper case nor the sweep, and no
    benchmark script imports another script (shared pieces live in `benchmarks._*`)."""
    wrong = []
    for module, names in sorted(graph.items()):
        if module.startswith("experiments.engine"):
            wrong += [f"{module} imports {n} (the engine knows no case)" for n in sorted(names)
                      if n.startswith("experiments.") and not n.startswith("experiments.engine")]  # fmt: skip
        if (
            module.startswith("benchmarks.")
            and module.count(".") == 1
            and not module.startswith("benchmarks._")
        ):
            scripts = {n for n in names if n.count(".") == 1 and n.startswith("benchmarks.")}
            wrong += [f"{module} imports the script {n}" for n in sorted(scripts)
                      if not n.startswith("benchmarks._") and n != "benchmarks.peers"]  # fmt: skip
            wrong += [
                f"{module} imports the sweep's {n}" for n in sorted(names) if n == "experiments.cli"
            ]
    return wrong


def _script_graph() -> dict[str, set[str]]:
    """Module -> the experiments/benchmarks modules it imports (names resolved to modules)."""
    modules = {**_modules("experiments"), **_modules("benchmarks")}
    return {m: {n for n in _imports(m, p) if n in modules} for m, p in modules.items()}


def test_the_engine_knows_no_case_and_no_benchmark_imports_another_script():
    graph = _script_graph()
    assert "experiments.engine.tasks" in graph and "benchmarks.gradients" in graph
    assert not _script_violations(graph), "\n".join(_script_violations(graph))
    planted = {
        **graph,
        "benchmarks.gradients": graph["benchmarks.gradients"] | {"benchmarks.simulation"},
    }
    assert _script_violations(planted) == [
        "benchmarks.gradients imports the script benchmarks.simulation"
    ]
    planted = {
        **graph,
        "experiments.engine.tasks": graph["experiments.engine.tasks"] | {"experiments.paper"},
    }
    assert _script_violations(planted) == [
        "experiments.engine.tasks imports experiments.paper (the engine knows no case)"
    ]
