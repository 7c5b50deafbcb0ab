"""The package's shape: no import cycles, no studies inside, short functions in the hot path."""

from __future__ import annotations

import ast
from pathlib import Path

import grimp
import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "omnifault"

#: modules whose functions must read as one thing each (the loop, the NMPC step, the detector)
HOT_PATH = (
    "sim/loop.py", "sim/controllers.py", "runtime/navigator.py", "control/nmpc.py",
    "estimation/detector.py",
)
MAX_FUNCTION_LINES = 80


@pytest.fixture(scope="module")
def graph() -> grimp.ImportGraph:
    return grimp.build_graph("omnifault", include_external_packages=False)


def test_no_module_imports_itself_back(graph: grimp.ImportGraph) -> None:
    """No import cycle between any two modules of the package, lazy imports included."""
    cycles = []
    for module in sorted(graph.modules):
        for imported in graph.find_modules_directly_imported_by(module):
            if imported == module:
                continue
            back = graph.find_shortest_chain(importer=imported, imported=module)
            if back is not None:
                cycles.append(" -> ".join((module, *back)))
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


def test_no_studies_inside_the_package() -> None:
    named = [p for p in SRC.rglob("*.py") if "benchmark" in p.name or "validation" == p.stem]
    # model/validation.py is the argument checks, not a study
    assert [p for p in named if p.relative_to(SRC).as_posix() != "model/validation.py"] == []


@pytest.mark.parametrize("module", HOT_PATH)
def test_hot_path_functions_are_short(module: str) -> None:
    path = SRC / module
    assert path.exists(), f"{module} was moved: point HOT_PATH at its new place"
    tree = ast.parse(path.read_text())
    long = []
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            n = (node.end_lineno or node.lineno) - node.lineno + 1
            if n > MAX_FUNCTION_LINES:
                long.append(f"{node.name}: {n} lines")
    assert not long, f"{module}: " + ", ".join(long)
