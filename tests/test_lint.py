"""The lint step of scripts/test.sh (issue 19 item 6): what it runs is configured in pyproject.toml and
passes, and the checks it configures do catch what they are for."""
from __future__ import annotations

import shlex
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent


def _lint_commands() -> list[list[str]]:
    """The mypy and ruff commands of scripts/test.sh (continuation lines joined)."""
    text = (ROOT / "scripts" / "test.sh").read_text(encoding="utf-8").replace("\\\n", " ")
    commands = [shlex.split(line) for line in text.splitlines()
                if line.startswith((".venv/bin/python -m mypy", ".venv/bin/ruff"))]
    assert len(commands) == 2, commands
    return commands


def _run(command: list[str]) -> subprocess.CompletedProcess:
    program = command[0].replace(".venv/bin/", "")
    argv = ([sys.executable, *command[1:]] if program == "python" else [str(BIN / program), *command[1:]])
    return subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=300)


def test_the_configured_checks_are_pyflakes_import_order_and_bugbear():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]
    assert set(config["ruff"]["lint"]["select"]) == {"F", "I", "B"}
    assert config["mypy"]["files"] == ["orchestrator/cosim", "fmibuild"]


def test_the_lint_step_of_the_test_command_passes():
    # mypy keeps its cache in .mypy_cache (warm after scripts/test.sh's own lint step)
    for command in _lint_commands():
        done = _run(command)
        assert done.returncode == 0, f"{' '.join(command)}:\n{done.stdout}{done.stderr}"


def test_ruff_and_mypy_catch_what_they_are_for(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("import sys\nimport os\n\n\ndef f(x=[]):\n    return undefined_name\n\n\n"
                   "def g() -> int:\n    return 'text'\n", encoding="utf-8")
    ruff = subprocess.run([str(BIN / "ruff"), "check", "--no-cache", "--config", str(ROOT / "pyproject.toml"),
                           "--output-format", "concise", str(bad)], capture_output=True, text=True, timeout=120)
    for code in ("F401", "F821", "I001", "B006"):
        assert code in ruff.stdout, ruff.stdout
    mypy = subprocess.run([sys.executable, "-m", "mypy", "--cache-dir", str(tmp_path / "mypy"), "--config-file",
                           str(ROOT / "pyproject.toml"), str(bad)], capture_output=True, text=True, timeout=300)
    assert "Incompatible return value type" in mypy.stdout, mypy.stdout
