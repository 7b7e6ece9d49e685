"""The package layout is the architecture (issue 34): each package imports only packages below
it, and no modules import each other in a circle. The layers are listed once, here; each
package's __init__ says the same in words."""

from __future__ import annotations

import ast
from pathlib import Path

import coadapt_lab

PACKAGE = Path(coadapt_lab.__file__).parent
BASE = "base"  # coadapt_lab's own top-level modules: errors, files, resources, ray_session
LAYERS = (
    BASE,
    "robots",
    "episodes",
    "project",
    "adapters",
    "learn",
    "propose",
    "fabrication",
    "review",
    "trials",
    "studies",
    "cli",
)


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(path): path for path in PACKAGE.rglob("*.py")}


def imported_modules(path: Path) -> set[str]:
    """The coadapt_lab modules a file imports, anywhere in it (a lazy import inside a function
    is as much a dependency as one at the top)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names if alias.name.startswith("coadapt_lab")}
        elif (
            isinstance(node, ast.ImportFrom)
            and node.level == 0
            and (node.module or "").startswith("coadapt_lab")
        ):
            for alias in node.names:  # `from coadapt_lab.learn import compiled` imports a module
                submodule = f"{node.module}.{alias.name}"
                found.add(submodule if submodule in MODULES else node.module)
    return found


def layer_of(module: str) -> int:
    if module == "coadapt_lab.__main__":  # `python -m coadapt_lab`: the command line
        return LAYERS.index("cli")
    package = module.split(".")[1] if "." in module else BASE
    return LAYERS.index(package) if package in LAYERS else LAYERS.index(BASE)


def test_every_package_imports_only_the_layers_below_it():
    packages = {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    assert packages == set(LAYERS) - {BASE}  # a new package takes its place in the layers
    upward = [
        f"{module} ({LAYERS[layer_of(module)]}) imports {target} ({LAYERS[layer_of(target)]})"
        for module, path in sorted(MODULES.items())
        for target in sorted(imported_modules(path))
        if layer_of(target) > layer_of(module)
    ]
    assert not upward, "\n".join(upward)


def test_no_modules_import_each_other_in_a_circle():
    graph = {module: imported_modules(path) & set(MODULES) - {module} for module, path in MODULES.items()}
    circles = []

    def visit(module: str, trail: list[str], done: set[str]) -> None:
        for target in sorted(graph[module]):
            if target in trail:
                circles.append(" -> ".join(trail[trail.index(target) :] + [target]))
            elif target not in done:
                visit(target, trail + [target], done)
        done.add(module)

    done: set[str] = set()
    for module in sorted(graph):
        if module not in done:
            visit(module, [module], done)
    assert not circles, "\n".join(sorted(set(circles)))


def test_every_package_says_what_it_owns_and_what_it_may_import():
    for layer in LAYERS[1:]:
        doc = ast.get_docstring(ast.parse((PACKAGE / layer / "__init__.py").read_text())) or ""
        assert "May import" in doc, layer
