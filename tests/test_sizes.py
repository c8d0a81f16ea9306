"""Sizes (issue 19 item 9, STYLE.md): no product module over 500 lines and no function over 80, measured
with `ast` over every ``.py`` file of the four product packages (tests and benchmarks are not product).

A function's size is its whole definition, decorators and docstring included (``lineno`` of the first
decorator to ``end_lineno``); a nested function counts inside its parent and on its own."""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PRODUCT = ("fmibuild", "plant_fmu", "controller_fmu", "orchestrator")
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 80


def _modules() -> list[Path]:
    found = [p for package in PRODUCT for p in sorted((ROOT / package).rglob("*.py")) if "__pycache__" not in p.parts]
    assert len(found) > 100, "the product packages were not found"  # the scan looks where the code is
    return found


def _function_sizes(tree: ast.AST):
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            first = min([node.lineno, *(d.lineno for d in node.decorator_list)])
            yield node.name, node.lineno, node.end_lineno - first + 1


def module_sizes() -> dict[str, int]:
    """{module path: lines} of every product module."""
    return {str(p.relative_to(ROOT)): len(p.read_text(encoding="utf-8").splitlines()) for p in _modules()}


def function_sizes() -> dict[str, int]:
    """{"path:line name": lines} of every function and method of the product modules."""
    sizes = {}
    for path in _modules():
        for name, line, size in _function_sizes(ast.parse(path.read_text(encoding="utf-8"))):
            sizes[f"{path.relative_to(ROOT)}:{line} {name}"] = size
    return sizes


def test_the_measure_counts_a_function_whole():
    tree = ast.parse("@decorator\ndef f():\n    '''doc'''\n    def g():\n        pass\n    return g\n")
    assert sorted((name, size) for name, _, size in _function_sizes(tree)) == [("f", 6), ("g", 2)]


def test_no_product_module_over_500_lines():
    over = {path: n for path, n in module_sizes().items() if n > MAX_MODULE_LINES}
    assert over == {}, f"modules over {MAX_MODULE_LINES} lines: {over}"


def test_no_product_function_over_80_lines():
    over = {where: n for where, n in function_sizes().items() if n > MAX_FUNCTION_LINES}
    assert over == {}, f"functions over {MAX_FUNCTION_LINES} lines: {over}"
