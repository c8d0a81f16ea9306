"""The public Python API (`orchestrator.__init__`): every name resolves to its owning module's object,
``import orchestrator`` imports none of the heavy modules, and the example of docs/interfaces.md
"Python API" runs as written from an empty folder (a short run: two runs of the paper's sweep)."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

import orchestrator

ROOT = Path(__file__).resolve().parent.parent
BUILT = ROOT / "fmus"


def test_every_public_name_is_its_owners_object():
    import importlib

    for name, module in orchestrator._API.items():
        assert getattr(orchestrator, name) is getattr(importlib.import_module(module), name), name
    assert sorted(orchestrator.__all__) == sorted(orchestrator._API)
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        orchestrator.nope  # noqa: B018


def test_import_orchestrator_stays_light():
    """The API is imported on first use: `eyecosim --help` must not pay for numpy, cffi or matplotlib."""
    code = ("import sys, orchestrator; print(sorted(m for m in ('numpy', 'cffi', 'matplotlib', "
            "'orchestrator.cosim.master') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert done.stdout.strip() == "[]"


def test_eyecosim_help_imports_no_command_module():
    """`eyecosim --help` builds the subcommand list without importing any subcommand (nor numpy)."""
    code = ("import sys; from orchestrator.cli.main import main\n"
            "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
            "print(sorted(m for m in sys.modules if m.startswith('orchestrator.cli.') and m != 'orchestrator.cli.main'"
            " or m == 'numpy'))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert done.stdout.strip().splitlines()[-1] == "[]"


@pytest.mark.skipif(not all((BUILT / f"{n}.fmu").is_file() for n in ("DiamondRobot", "PID", "Saturation")),
                    reason="needs the built FMUs (eyecosim build)")
def test_the_documented_example_runs(tmp_path):
    text = (ROOT / "docs" / "interfaces.md").read_text(encoding="utf-8")
    block = re.search(r"^## Python API.*?^```python\n(.*?)^```", text, re.S | re.M).group(1)
    done = subprocess.run([sys.executable, "-c", block], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0].startswith("PID__nominal__satnone__step_phi ")
    assert lines[1] == "ok results/first_two"
    assert (tmp_path / "results" / "first_two" / "metrics.csv").is_file()
    assert (tmp_path / "results" / "first_two" / "results.mat").is_file()  # mat=True: the export asked for
    assert "overshoot_pct" in done.stdout
    assert "runs 2/2 done" not in done.stderr and "run(s) of" not in done.stderr  # a library call prints nothing
