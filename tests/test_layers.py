"""The package's layers: design math → systems → builders → scenarios → commands, no cycles.

Every ``import`` of the package (module level and inside functions) is read from the source
with ``ast``, mapped to its room, and checked against the order below
(docs/decisions/layout.md).  A room may import its own modules and any room below it.
"""

from __future__ import annotations

import ast
from pathlib import Path

import drake_pio

PACKAGE = Path(drake_pio.__file__).parent

#: Rooms from the bottom up; a room may import only rooms at its level or below.
LAYERS = [
    {"_version", "errors", "_validation", "signals", "tables"},
    {"design", "efl"},
    {"systems"},
    {"simulation", "plotting"},
    {"builders"},
    {"sweep"},                 # the engine: cases on executors; knows no scenario
    {"scenarios"},
    {"export"},
    {"reproduce", "bench", "sweep_cli"},
    {"cli", "__init__"},
]
LEVEL = {room: k for k, layer in enumerate(LAYERS) for room in layer}


def _room(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path) -> set[str]:
    """Package modules ``path`` imports (absolute names)."""
    me = _module_name(path)
    package = me if path.name == "__init__.py" else me.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.startswith("drake_pio"):
                found.add(target)
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("drake_pio")}
    return found


def _edges() -> dict[str, set[str]]:
    edges: dict[str, set[str]] = {}
    for path in PACKAGE.rglob("*.py"):
        src = _room(_module_name(path))
        for target in _imports(path):
            dst = _room(target)
            if dst != src:
                edges.setdefault(src, set()).add(dst)
    return edges


def test_every_room_is_placed_in_a_layer():
    rooms = {_room(_module_name(p)) for p in PACKAGE.rglob("*.py")}
    assert rooms <= set(LEVEL), f"rooms without a layer: {sorted(rooms - set(LEVEL))}"


def test_no_import_runs_upward():
    upward = sorted((src, dst) for src, dsts in _edges().items() for dst in dsts
                    if LEVEL[dst] > LEVEL[src])
    assert not upward, f"imports that run upward (room -> room): {upward}"


def test_rooms_form_no_cycle():
    edges = _edges()
    state: dict[str, int] = {}

    def visit(room, path):
        state[room] = 1
        for nxt in sorted(edges.get(room, ())):
            if state.get(nxt) == 1:
                raise AssertionError(f"import cycle: {' -> '.join(path + [room, nxt])}")
            if nxt not in state:
                visit(nxt, path + [room])
        state[room] = 2

    for room in sorted(edges):
        if room not in state:
            visit(room, [])


def test_equation_index():
    """Each row of the index in docs/decisions/layout.md names an object that exists and whose
    docstring cites the equation (or figure) of the row."""
    import importlib
    import inspect
    import re

    text = (PACKAGE.parent / "docs" / "decisions" / "layout.md").read_text()
    rows = re.findall(r"^\| (.+?) \| `([\w.]+):([\w.]+)` \|$", text, flags=re.M)
    assert len(rows) >= 20, "the equation index has too few rows"
    for label, module, name in rows:
        obj = importlib.import_module(module)
        for part in name.split("."):
            obj = getattr(obj, part)
        doc = inspect.getdoc(obj) or ""
        cited = re.findall(r"\((\d\.\d+)\)|(Fig\. \d\.\d+)", label)
        first = [a or b for a, b in cited][0]
        wanted = f"({first})" if not first.startswith("Fig") else first
        # a range "(2.5)–(2.8)" is cited by its first number or as written
        assert wanted in doc or first in doc, f"{module}:{name} does not cite {wanted}"
