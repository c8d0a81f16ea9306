"""Rename the orchestrator's run-config classes whose names clashed with FMUs and runtime classes
(issue 19 item 8): ``Saturation`` -> ``SaturationConfig``, ``Reference`` -> ``ReferenceConfig``
(``SaturationBlock`` and ``ReferenceSignal`` are the runtime classes of ``cosim.blocks`` and ``cosim.signals``).

Mechanical and safe to rerun (after a merge): in every ``.py`` file that imports one of the old names
from ``orchestrator.cosim.config`` (or ``.config`` inside ``orchestrator/cosim``, or ``orchestrator``),
only the Python names are renamed — the import, every use of the name, and ``config.<old>`` attributes —
found by `ast`, never text in strings ("Saturation.fmu" stays). Files that import ``Saturation`` from
``controller_fmu`` (the runtime class) are left alone.

    python scripts/rename_config_classes.py [PATH ...]   # default: orchestrator tests benchmarks scripts
"""
from __future__ import annotations

import ast
import sys
from pathlib import Path

RENAMES = {"Saturation": "SaturationConfig", "Reference": "ReferenceConfig"}
CONFIG_MODULES = ("orchestrator.cosim.config", "orchestrator")


def _imports_old_names(tree: ast.AST, path: Path) -> set[str]:
    names = set()
    in_cosim = path.parent.name == "cosim"
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            module = node.module or ""
            ours = (node.level == 0 and module in CONFIG_MODULES) or (node.level == 1 and module == "config"
                                                                       and in_cosim)
            if ours:
                names |= {a.name for a in node.names if a.name in RENAMES and a.asname is None}
    return names


def _edits(tree: ast.AST, names: set[str], source_lines: list[bytes]) -> list[tuple[int, int, str, str]]:
    """(line, byte column, old, new) of every occurrence to rename (ast's columns count UTF-8 bytes)."""
    edits = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Name) and node.id in names:
            edits.append((node.lineno, node.col_offset, node.id, RENAMES[node.id]))
        elif isinstance(node, ast.Attribute) and node.attr in RENAMES and isinstance(node.value, ast.Name) \
                and node.value.id == "config":
            line = source_lines[node.end_lineno - 1]
            col = node.end_col_offset - len(node.attr)
            if line[col:node.end_col_offset] == node.attr.encode():
                edits.append((node.end_lineno, col, node.attr, RENAMES[node.attr]))
        elif isinstance(node, ast.ImportFrom):
            for alias in node.names:
                if alias.name in names:
                    edits.append((alias.lineno, alias.col_offset, alias.name, RENAMES[alias.name]))
    return edits


def rename_file(path: Path) -> bool:
    """Rename in ``path``; True if it changed."""
    text = path.read_text(encoding="utf-8")
    tree = ast.parse(text)
    names = _imports_old_names(tree, path)
    if not names:
        return False
    lines = text.encode("utf-8").splitlines(keepends=True)
    edits = sorted(set(_edits(tree, names, lines)), reverse=True)
    for line, col, old, new in edits:  # from the end, so earlier columns stay valid
        row, old_b = lines[line - 1], old.encode()
        if row[col:col + len(old_b)] != old_b:
            raise SystemExit(f"{path}:{line}:{col}: expected {old!r}, found {row[col:col + len(old_b)]!r}")
        lines[line - 1] = row[:col] + new.encode() + row[col + len(old_b):]
    new_text = b"".join(lines).decode("utf-8")
    ast.parse(new_text)
    path.write_text(new_text, encoding="utf-8")
    return new_text != text


def main(argv: list[str]) -> int:
    roots = [Path(a) for a in argv] or [Path(p) for p in ("orchestrator", "tests", "benchmarks", "scripts")]
    for root in roots:
        for path in sorted(root.rglob("*.py")) if root.is_dir() else [root]:
            if path.name != "config.py" or path.parent.name != "cosim":
                if rename_file(path):
                    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
