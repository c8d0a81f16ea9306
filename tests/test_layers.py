"""The import direction of issue 12: packages import only downward (fmibuild <- plant_fmu <-
controller_fmu <- orchestrator), and inside orchestrator each room only from rooms below it, at module
level and inside functions alike (read from the source, so an import hidden in a function counts); and
inside one room (or one other package) no two files import each other, directly or around a cycle
(issue 19 item 4: master -> algorithms -> kernel -> master was one)."""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("fmibuild", "plant_fmu", "controller_fmu", "orchestrator")
#: the rooms of orchestrator and their level: a room imports only rooms of a lower level
ROOMS = {"cosim": 0, "reference_fmu": 1, "scenario": 1, "results": 2, "interop": 2, "sweep": 3, "fmu_build": 3,
         "study": 4, "cli": 5}


def _imported(path: Path):
    """(line, absolute module name) of every import in ``path``, relative ones resolved."""
    module = ".".join(path.relative_to(ROOT).with_suffix("").parts)
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[:len(parts) - node.level + 1] + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            yield node.lineno, base
            for alias in node.names:  # `from orchestrator import study` imports the room
                yield node.lineno, f"{base}.{alias.name}"


def _sources():
    for package in PACKAGES:
        yield from sorted((ROOT / package).rglob("*.py"))


def test_packages_import_only_downward():
    bad = []
    for path in _sources():
        own = PACKAGES.index(path.relative_to(ROOT).parts[0])
        for line, name in _imported(path):
            top = name.split(".")[0]
            if top in PACKAGES and PACKAGES.index(top) > own:
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {name}")
    assert not bad, "\n".join(bad)


def test_orchestrator_rooms_import_only_lower_rooms():
    bad = []
    for path in sorted((ROOT / "orchestrator").rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        own = parts[1] if len(parts) > 1 else None
        if own not in ROOMS:
            continue  # orchestrator/__init__.py (the lazy public API) and __main__.py sit above every room
        for line, name in _imported(path):
            segments = name.split(".")
            if segments[0] != "orchestrator" or len(segments) < 2 or segments[1] not in ROOMS:
                continue
            room = segments[1]
            if room != own and ROOMS[room] >= ROOMS[own]:
                bad.append(f"{path.relative_to(ROOT)}:{line} ({own}) imports {name} ({room})")
    assert not bad, "\n".join(bad)


def _module_of(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph`` (module -> modules it imports) as [a, b, ..., a], or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def _room_of(module: str) -> str:
    """The room of an orchestrator module (orchestrator.<room>), else its package."""
    parts = module.split(".")
    return ".".join(parts[:2]) if parts[0] == "orchestrator" and len(parts) > 2 else parts[0]


def _room_graphs() -> dict[str, dict[str, set[str]]]:
    """Per room of orchestrator (sub-packages included) and per other package: which of its files import
    which (at module level, inside functions and under TYPE_CHECKING alike; an ``__init__`` is left out,
    it only re-exports)."""
    modules = {_module_of(p): p for p in _sources() if p.name != "__init__.py"}
    graphs: dict[str, dict[str, set[str]]] = {}
    for module, path in modules.items():
        room = _room_of(module)
        targets = set()
        for _, name in _imported(path):
            target = name if name in modules else name.rsplit(".", 1)[0]
            if target in modules and target != module and _room_of(target) == room:
                targets.add(target)
        graphs.setdefault(room, {})[module] = targets
    return graphs


def test_cycle_finder_finds_a_cycle_and_only_one():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


def test_no_import_cycle_between_files_of_one_room():
    cycles = {folder: cycle for folder, graph in _room_graphs().items() if (cycle := _cycle(graph))}
    assert not cycles, "\n".join(f"{folder}: {' -> '.join(cycle)}" for folder, cycle in cycles.items())
