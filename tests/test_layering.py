"""Layers import downwards only (ARCHITECTURE.md): engine/ <- cad/ <- gui/ <- the faces (cli.py,
Init*.py, freecadcmd). Every import statement of every module under RemanuWorkbench/engine and
RemanuWorkbench/cad is read with ``ast`` (top-level or inside a function, absolute or relative)
and resolved to the module it names; none may reach a layer above its own, and the engine may
not import a B-rep kernel or FreeCAD at all (a face hands it what it needs)."""
import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "RemanuWorkbench"
#: What each layer must not import: the layers above it and, for the engine, the kernels.
FORBIDDEN = {
    "engine": ("RemanuWorkbench.cad", "RemanuWorkbench.gui", "RemanuWorkbench.cli",
               "FreeCAD", "FreeCADGui", "Part", "OCP", "cadquery", "build123d"),
    "cad": ("RemanuWorkbench.gui", "RemanuWorkbench.cli"),
}


def module_name(path: Path) -> str:
    """RemanuWorkbench/engine/post/krl.py -> RemanuWorkbench.engine.post.krl (a package's
    __init__.py -> the package)."""
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(source: str, module: str, is_package: bool = False) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in ``source``, the source of ``module``:
    ``import a.b`` -> a.b; ``from ..x import y`` -> the package two up, .x, and .x.y (y may be a
    submodule); nested imports included."""
    package = module.split(".") if is_package else module.split(".")[:-1]
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                origin = ".".join(base + ([node.module] if node.module else []))
            else:
                origin = node.module
            found.append((node.lineno, origin))
            found += [(node.lineno, f"{origin}.{alias.name}") for alias in node.names if alias.name != "*"]
    return found


def reaches(name: str, forbidden: str) -> bool:
    return name == forbidden or name.startswith(forbidden + ".")


def violations(layer: str) -> list[str]:
    found = []
    for path in sorted((PACKAGE / layer).rglob("*.py")):
        module = module_name(path)
        for line, name in imported_modules(path.read_text(), module, path.name == "__init__.py"):
            if any(reaches(name, f) for f in FORBIDDEN[layer]):
                found.append(f"{path.relative_to(PACKAGE.parent)}:{line} imports {name}")
    return found


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_layer_imports_only_downwards(layer):
    assert list((PACKAGE / layer).rglob("*.py")), f"no modules under {layer}/"
    assert violations(layer) == []


@pytest.mark.parametrize("statement,expected", [
    ("from ..cad import brep_ocp", "RemanuWorkbench.cad.brep_ocp"),
    ("from .. import gui", "RemanuWorkbench.gui"),
    ("from ...gui.objects import build_job", "RemanuWorkbench.gui.objects"),
    ("import RemanuWorkbench.cad.document as d", "RemanuWorkbench.cad.document"),
    ("def later():\n    if True:\n        from ..cad.brep import read_face\n", "RemanuWorkbench.cad.brep"),
])
def test_the_check_sees_every_form_of_import(statement, expected):
    """The resolver is what the layer test relies on: relative (one and two levels up, from a
    subpackage), absolute and nested imports all come out as the absolute module they name."""
    module = "RemanuWorkbench.engine.post.krl" if statement.startswith("from ...") else "RemanuWorkbench.engine.job"
    names = [name for _, name in imported_modules(statement, module)]
    assert expected in names
    assert any(reaches(n, f) for n in names for f in FORBIDDEN["engine"])


def test_sibling_imports_are_not_flagged():
    names = [name for _, name in imported_modules("from . import cloud\nfrom .post import krl\nimport numpy",
                                                  "RemanuWorkbench.engine.job")]
    assert names == ["RemanuWorkbench.engine", "RemanuWorkbench.engine.cloud", "RemanuWorkbench.engine.post",
                     "RemanuWorkbench.engine.post.krl", "numpy"]
    assert not any(reaches(n, f) for n in names for f in FORBIDDEN["engine"])
