"""The structure stays as docs/architecture.md draws it: imports point down the layers, no import
cycle (lazy imports inside functions count too), and no function over 100 lines of code."""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "handeye"

#: The layer of each top-level part of the package (docs/architecture.md); a module may import
#: from its own layer's part or from a lower layer, never from a higher one.
LAYERS = {
    "errors": 0,
    "_version": 0,
    "geometry": 1,
    "validation": 1,
    "frames": 1,
    "motions": 2,
    "poses": 2,
    "keyframes": 2,
    "solvers": 3,
    "estimation": 4,
    "diagnostics": 5,
    "records": 6,
    "result": 6,
    "calibration": 6,
    "cameras": 6,
    "compare": 6,
    "planning": 6,
    "streams": 6,
    "robot_model": 6,
    "handeye": 7,  # the package's __init__: the public names of layers 0-6
    "io": 8,
    "vision": 9,
    "sim": 10,
    "report": 10,
    "batch": 10,
    "cli": 11,
    "__main__": 12,
}
#: Longest function body allowed (lines of code, its docstring not counted).
MAX_FUNCTION_LINES = 100


def module_name(path: Path) -> str:
    parts = path.relative_to(SRC).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in PACKAGE.rglob("*.py")}


def part(module: str) -> str:
    """The top-level part of a module: ``handeye.vision.pnp`` -> ``vision``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "handeye"


def imports(module: str) -> Iterator[tuple[str, int]]:
    """The handeye modules ``module`` imports (at any depth of its code), with line numbers;
    ``from handeye.x import y`` counts as an import of ``handeye.x.y`` when that is a module."""
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "handeye":
                    yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0]
                target = f"{base}.{node.module}" if node.module else base
            else:
                target = node.module or ""
            if target.split(".")[0] != "handeye":
                continue
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                yield (sub if sub in MODULES else target), node.lineno


def test_every_part_has_a_layer() -> None:
    assert {part(m) for m in MODULES} <= set(LAYERS), "add the new part to LAYERS and the docs"


def test_imports_point_down() -> None:
    upward = [
        f"{MODULES[m].relative_to(SRC)}:{line} imports {target} "
        f"(layer {LAYERS[part(target)]} above {LAYERS[part(m)]})"
        for m in MODULES
        for target, line in imports(m)
        if LAYERS[part(target)] > LAYERS[part(m)]
    ]
    assert not upward, "\n".join(upward)


def test_no_import_cycle() -> None:
    graph = {m: {t for t, _ in imports(m) if t in MODULES and t != m} for m in MODULES}
    cycles = []
    for start in graph:
        stack, seen = [(start, [start])], set()
        while stack:
            node, trail = stack.pop()
            for nxt in graph[node]:
                if nxt == start:
                    cycles.append(" -> ".join([*trail, nxt]))
                elif nxt not in seen:
                    seen.add(nxt)
                    stack.append((nxt, [*trail, nxt]))
    assert not cycles, "\n".join(sorted(set(cycles)))


def functions() -> Iterator[tuple[str, str, int]]:
    for module, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1  # type: ignore[operator]
                first = node.body[0]
                if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                    lines -= first.end_lineno - first.lineno + 1  # type: ignore[operator]
                yield f"{path.relative_to(SRC)}:{node.lineno} {node.name}", module, lines


def test_no_function_over_100_lines() -> None:
    long = [
        f"{name} ({lines} lines)" for name, _, lines in functions() if lines > MAX_FUNCTION_LINES
    ]
    assert not long, "split into named steps: " + "; ".join(long)


@pytest.mark.parametrize(
    ("module", "expected"),
    [("handeye.vision.pnp", "vision"), ("handeye", "handeye"), ("handeye.cli", "cli")],
)
def test_part(module: str, expected: str) -> None:
    assert part(module) == expected
