"""The layers of docs/architecture.md hold: imports point only down, and no two packages import each other.

cli -> app -> report -> algorithms (chain, mapping, planning, calibration, evaluation, synth) -> io -> config
-> core, errors. Every import counts, those inside functions too.
"""

from __future__ import annotations

import ast
import itertools
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "tofnav_cli"
LAYER = {
    "errors": 0,
    "text": 0,
    "core": 0,
    "config": 1,
    "io": 2,
    "mapping": 3,
    "chain": 3,
    "planning": 3,
    "calibration": 3,
    "evaluation": 3,
    "synth": 3,
    "report": 4,
    "app": 5,
    "cli": 6,
    "__main__": 6,
}


def _part(module: str) -> str | None:
    """The first name below tofnav_cli of a dotted module name, None outside the package."""
    names = module.split(".")
    if names[0] != "tofnav_cli":
        return None
    return names[1] if len(names) > 1 else "__init__"


def _imports() -> list[tuple[str, str, str]]:
    """(importing file, its part, imported part) for every import of a project module."""
    edges = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE)
        source = rel.parts[0].removesuffix(".py")
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [node.module] + [f"{node.module}.{alias.name}" for alias in node.names]
            for target in targets:
                part = _part(target)
                if part is not None and part != source and part in LAYER:
                    edges.append((str(rel), source, part))
    return edges


def test_every_part_has_a_layer() -> None:
    parts = {p.stem for p in PACKAGE.iterdir() if p.suffix == ".py" or (p / "__init__.py").is_file()}
    missing = parts - set(LAYER) - {"__init__"}
    assert not missing, f"parts without a layer: {sorted(missing)}"


def test_imports_point_down() -> None:
    upward = sorted({(f, s, t) for f, s, t in _imports() if LAYER[t] > LAYER[s]})
    assert not upward, "imports of a higher layer:\n" + "\n".join(f"{f}: {s} -> {t}" for f, s, t in upward)


def test_no_two_parts_import_each_other() -> None:
    graph: dict[str, set[str]] = {}
    for _, source, target in _imports():
        graph.setdefault(source, set()).add(target)

    def reaches(start: str, goal: str) -> bool:
        seen, todo = set(), [start]
        while todo:
            node = todo.pop()
            if node == goal:
                return True
            if node not in seen:
                seen.add(node)
                todo.extend(graph.get(node, ()))
        return False

    cycles = sorted((a, b) for a, b in itertools.combinations(sorted(graph), 2) if reaches(a, b) and reaches(b, a))
    assert not cycles, f"parts on a cycle: {cycles}"
