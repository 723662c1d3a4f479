"""The repository's import graph: the library's modules form no circle, each layer imports
only the layers below it (csid_jax < experiments < benchmarks < tests), and nothing outside
the library reaches into its private modules."""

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
