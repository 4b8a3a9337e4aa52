"""The package's import structure: no import circle between its subpackages.

Every ``import`` / ``from ... import`` statement of every module (lazy ones inside functions
too) is read with ``ast``; an arrow A → B means a module of subpackage A imports one of B
(top-level modules such as ``kinematics`` count as their own room). A cycle means two rooms
each reach into the other, so a change on one side can break the other in ways neither shows.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

PACKAGE = Path(__file__).parents[1] / "src" / "stylevla"


def _room(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def import_arrows() -> dict[str, dict[str, list[str]]]:
    """``{room: {imported room: ["module:line", ...]}}`` over the whole package."""
    arrows: dict[str, dict[str, list[str]]] = defaultdict(lambda: defaultdict(list))
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        module = ".".join(rel.parts).removesuffix(".__init__")
        src = _room(module)
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                if name.startswith("stylevla.") and _room(name) != src:
                    arrows[src][_room(name)].append(f"{module}:{node.lineno}")
    return arrows


def _cycles(arrows: dict[str, dict[str, list[str]]]) -> list[list[str]]:
    """Every elementary cycle, found by depth-first search from each room (rooms are few)."""
    found: set[tuple[str, ...]] = set()

    def walk(start: str, node: str, path: list[str]) -> None:
        for nxt in arrows.get(node, {}):
            if nxt == start:
                i = path.index(min(path))
                found.add(tuple(path[i:] + path[:i]))
            elif nxt not in path and nxt > start:
                walk(start, nxt, [*path, nxt])

    for room in sorted(arrows):
        walk(room, room, [room])
    return [list(c) for c in sorted(found)]


def test_no_import_cycle_between_subpackages():
    arrows = import_arrows()
    assert "dataset" in arrows and "eval" in arrows  # the reader sees the package
    problems = []
    for cycle in _cycles(arrows):
        legs = [
            f"{a} -> {b} ({', '.join(arrows[a][b][:3])})"
            for a, b in zip(cycle, [*cycle[1:], cycle[0]], strict=True)
        ]
        problems.append(" | ".join(legs))
    assert not problems, "import cycles:\n" + "\n".join(problems)


def test_the_cycle_finder_finds_a_cycle():
    arrows = {"a": {"b": ["a.x:1"]}, "b": {"c": ["b.y:2"]}, "c": {"a": ["c.z:3"]}, "d": {"a": []}}
    assert _cycles(arrows) == [["a", "b", "c"]]
