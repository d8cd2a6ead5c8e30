"""The package's structure: layers as folders, imports pointing one way, no import circles, no module
shadowed by a name of its package. Reads the source with ``ast``; compiles nothing."""

import ast
import importlib
import pkgutil
from pathlib import Path

import tcaacg_jax

ROOT = Path(tcaacg_jax.__file__).parent
# A module may import from its own layer and the layers before it.
LAYERS = {"model": 0, "hybrid": 1, "analysis": 2, "plots": 3, "paper": 4, "cli": 5}


def _modules():
    """``{dotted name: path}`` of every module of the package."""
    return {
        "tcaacg_jax." + ".".join(p.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__"): p
        for p in ROOT.rglob("*.py")
    }


def _imports(name: str, path: Path) -> set:
    """Every package module ``name`` imports, at module level or inside functions."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = package.split(".")[: len(package.split(".")) - node.level + 1]
            target = ".".join(base + ([node.module] if node.module else []))
            found.update(f"{target}.{a.name}" for a in node.names)
            found.add(target)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
            found.update(n for n in names if n.startswith("tcaacg_jax"))
    modules = _modules()
    return {t for t in found if t in modules and t != name}


def _layer(name: str):
    parts = name.split(".")
    return LAYERS.get(parts[1]) if len(parts) > 1 else None


def test_imports_point_from_a_layer_to_itself_or_the_layers_before_it():
    wrong = [
        f"{name} imports {target}"
        for name, path in _modules().items()
        if _layer(name) is not None
        for target in _imports(name, path)
        if _layer(target) is not None and _layer(target) > _layer(name)
    ]
    assert not wrong, wrong


def test_no_import_circles():
    graph = {name: _imports(name, path) for name, path in _modules().items()}
    state = {}

    def visit(node, trail):
        state[node] = "open"
        for nxt in sorted(graph[node]):
            if state.get(nxt) == "open":
                raise AssertionError("import circle: " + " -> ".join(trail + [node, nxt]))
            if nxt not in state:
                visit(nxt, trail + [node])
        state[node] = "done"

    for name in sorted(graph):
        if name not in state:
            visit(name, [])


def test_no_module_is_shadowed_by_a_name_of_its_package():
    shadowed = []
    for package in ["tcaacg_jax"] + [f"tcaacg_jax.{layer}" for layer in LAYERS if layer != "cli"]:
        mod = importlib.import_module(package)
        for info in pkgutil.iter_modules(mod.__path__):
            sub = importlib.import_module(f"{package}.{info.name}")
            if getattr(mod, info.name) is not sub:
                shadowed.append(f"{package}.{info.name}")
    assert not shadowed, shadowed


def test_sub_packages_re_export_nothing():
    for layer in LAYERS:
        init = ROOT / layer / "__init__.py"
        if init.exists():
            body = ast.parse(init.read_text()).body
            assert all(isinstance(n, ast.Expr) for n in body), f"{init} holds more than its docstring"
