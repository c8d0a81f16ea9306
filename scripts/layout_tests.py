"""Lay the tests out like the code (issue 19 item 7): ``tests/<package or room>/test_*.py`` and the
shared helpers in ``tests/support/``. Written as a script for the lead to run once every branch is
merged (moving files while others add tests would only make conflicts).

    python scripts/layout_tests.py            # print the plan (nothing changes)
    python scripts/layout_tests.py --apply    # git mv + rewrite, then run the whole suite

What it does, all from the source (ast), nothing by hand:
* a test file goes to the folder of the product code it imports most: ``fmibuild``, ``plant_fmu``,
  ``controller_fmu`` or an orchestrator room ``orchestrator/<room>`` (ties: the lowest layer; a file
  importing no product code stays in ``tests/``);
* every helper module (a ``.py`` in ``tests/`` that is neither ``conftest.py`` nor ``test_*.py``) goes
  to ``tests/support/``, and ``import helper`` / ``from helper import ...`` become
  ``support.helper`` everywhere (``tests/conftest.py`` stays, so ``tests/`` is on ``sys.path``);
  ``from test_x import ...`` stays as it is: pytest puts a test file's own folder on ``sys.path``, so it
  works when both files land in one folder (today's three such imports do), and the plan refuses a
  move that would put them in different folders (move the shared code to ``tests/support/`` first);
* in a moved file, ``Path(__file__).resolve().parent`` (and ``Path(__file__).parent``,
  ``Path(__file__).resolve().parents[i]``) gains one level, so paths to ``tests/``, ``tests/data``
  and the repository root still point where they did;
* ``tests/<old name>`` in any text file of the repository (docs, scripts, pyproject) becomes the new
  path;
* refuses to run if two test files would share a module name, or a target exists.
"""
from __future__ import annotations

import ast
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TESTS = ROOT / "tests"
PACKAGES = ("fmibuild", "plant_fmu", "controller_fmu", "orchestrator")
ROOMS = ("cosim", "reference_fmu", "scenario", "results", "interop", "sweep", "fmu_build", "study", "cli")
TEXT_SUFFIXES = {".md", ".py", ".sh", ".toml", ".txt", ".cfg", ".ini", ".yml", ".yaml"}


def _place(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] not in PACKAGES:
        return None
    if parts[0] == "orchestrator" and len(parts) > 1 and parts[1] in ROOMS:
        return f"orchestrator/{parts[1]}"
    return parts[0]


def _imports(tree: ast.AST):
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module
            yield from (f"{node.module}.{alias.name}" for alias in node.names)


def _order(place: str) -> tuple[int, int]:
    top = place.split("/")[0]
    room = place.split("/")[1] if "/" in place else ""
    return PACKAGES.index(top), ROOMS.index(room) if room else -1


def plan() -> dict[Path, Path]:
    """{old path: new path} of every file to move."""
    moves = {}
    helpers = [p for p in sorted(TESTS.glob("*.py")) if p.name != "conftest.py" and not p.name.startswith("test_")]
    for helper in helpers:
        moves[helper] = TESTS / "support" / helper.name
    for test in sorted(TESTS.glob("test_*.py")):
        counts = Counter(p for m in _imports(ast.parse(test.read_text(encoding="utf-8"))) if (p := _place(m)))
        if counts:
            best = max(counts.values())
            place = min((p for p, n in counts.items() if n == best), key=_order)
            moves[test] = TESTS / place / test.name
    names = Counter(p.stem for p in [*moves.values(), *(p for p in TESTS.rglob("test_*.py") if p not in moves)])
    clashes = [name for name, n in names.items() if n > 1]
    if clashes:
        raise SystemExit(f"two test files would share a module name: {clashes}")
    apart = []
    for test in sorted(TESTS.glob("test_*.py")):
        for module in _imports(ast.parse(test.read_text(encoding="utf-8"))):
            other = TESTS / f"{module.split('.')[0]}.py"
            if module.startswith("test_") and other.is_file() and \
                    moves.get(other, other).parent != moves.get(test, test).parent:
                apart.append(f"{test.name} imports {other.name}")
    if apart:
        raise SystemExit(f"test files importing each other would land in different folders: {sorted(set(apart))}")
    existing = [str(new) for new in moves.values() if new.exists()]
    if existing:
        raise SystemExit(f"targets exist already: {existing}")
    return moves


def _deeper(text: str, levels: int) -> str:
    """``levels`` more levels up in every path derived from this file's folder."""
    text = re.sub(r"Path\(__file__\)(\.resolve\(\))?\.parents\[(\d+)\]",
                  lambda m: f"Path(__file__){m.group(1) or ''}.parents[{int(m.group(2)) + levels}]", text)
    return re.sub(r"Path\(__file__\)(\.resolve\(\))?\.parent\b(?!s)",
                  lambda m: f"Path(__file__){m.group(1) or ''}.parent" + ".parent" * levels, text)


def _rename_imports(text: str, modules: dict[str, str]) -> str:
    """``import m`` / ``from m import`` -> the module's new dotted name (only top-level names)."""
    for old, new in modules.items():
        text = re.sub(rf"^(\s*)from {old} import", rf"\1from {new} import", text, flags=re.M)
        text = re.sub(rf"^(\s*)import {old}\b(?! as)", rf"\1import {new} as {old}", text, flags=re.M)
    return text


def apply(moves: dict[Path, Path]) -> None:
    modules = {old.stem: ".".join(new.relative_to(TESTS).with_suffix("").parts) for old, new in moves.items()
               if not old.name.startswith("test_")}  # helpers only: a test imports a test of its own folder
    for folder in {new.parent for new in moves.values()}:
        folder.mkdir(parents=True, exist_ok=True)
    (TESTS / "support" / "__init__.py").write_text('"""Helpers shared by the tests (FMU builders, hosts)."""\n')
    for old, new in moves.items():
        subprocess.run(["git", "mv", str(old), str(new)], cwd=ROOT, check=True)
    moved = set(moves.values())
    for path in sorted(TESTS.rglob("*.py")):
        text = path.read_text(encoding="utf-8")
        changed = _rename_imports(text, modules)
        if path in moved:
            changed = _deeper(changed, len(path.relative_to(TESTS).parts) - 1)
        if changed != text:
            path.write_text(changed, encoding="utf-8")
    rel = {f"tests/{old.name}": f"tests/{new.relative_to(TESTS).as_posix()}" for old, new in moves.items()}
    pattern = re.compile(r"tests/(\w+\.py)\b")
    listed = subprocess.run(["git", "ls-files"], cwd=ROOT, check=True, capture_output=True, text=True).stdout
    for name in listed.splitlines():
        path = ROOT / name
        if path.suffix not in TEXT_SUFFIXES or not path.is_file():
            continue
        text = path.read_text(encoding="utf-8")
        changed = pattern.sub(lambda m: rel.get(m.group(0), m.group(0)), text)
        if changed != text:
            path.write_text(changed, encoding="utf-8")


def main(argv: list[str]) -> int:
    moves = plan()
    for old, new in moves.items():
        print(f"{old.relative_to(ROOT)} -> {new.relative_to(ROOT)}")
    if "--apply" in argv:
        apply(moves)
        print(f"moved {len(moves)} files; now run the whole test suite")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
