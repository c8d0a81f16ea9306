"""The paper sweep's metrics with the native FMUs equal those with the pythonfmu flavour (issue 10
item 5, on a subset: 2 controllers x 2 robots x 2 saturation levels x 1 reference, 1.5 s).

Both flavours compute the same numbers (tests/test_native_fmus.py: equal to 1e-12 step by step);
a metric is a smooth function of the recorded signals except at thresholds (settling time, a
discrete crossing), so the comparison allows the issue's 1e-9 relative, and the runs' CSV columns
the issue's 1e-12 relative to each column's size.
"""
from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
import pytest

from orchestrator.cli.main import main

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parent.parent
FMUS = ROOT / "fmus"
NEEDED = ("DiamondRobot", "PID", "MuFull")


def _subset(tmp_path: Path) -> Path:
    text = (ROOT / "scenarios" / "paper.toml").read_text()
    text = re.sub(r"(?m)^controller = \[.*\]$", 'controller = ["PID", "MuFull"]', text)
    text = re.sub(r'(?m)^plant = "all".*$', 'plant = ["nominal", "pert07"]', text)
    text = re.sub(r"(?m)^saturation = \[.*\].*$", 'saturation = ["none", 1.5]', text)
    text = re.sub(r"(?m)^reference = \[.*\]$", 'reference = ["step_gamma"]', text)
    text = re.sub(r"(?m)^stop_time = .*$", "stop_time = 1.5", text)
    path = tmp_path / "paper_subset.toml"
    path.write_text(text)
    return path


@pytest.mark.skipif(not all((FMUS / f"{n}.fmu").is_file() and (FMUS / "python" / f"{n}.fmu").is_file()
                            for n in NEEDED), reason="fmus/ and fmus/python/ are not built (eyecosim build)")
def test_paper_sweep_metrics_are_the_same_with_either_flavour(tmp_path, capsys):
    scenario = _subset(tmp_path)
    for flavour, folder in (("native", FMUS), ("python", FMUS / "python")):
        assert main(["sweep", str(scenario), "--out", str(tmp_path / flavour), "--fmu-dir", str(folder),
                     "--no-plots", "--csv", "-j", "2"]) == 0
    capsys.readouterr()
    rows = {}
    for flavour in ("native", "python"):
        with open(tmp_path / flavour / "metrics.csv", newline="") as handle:
            rows[flavour] = list(csv.DictReader(handle))
    assert len(rows["native"]) == len(rows["python"]) >= 8
    compared = 0
    for native, python in zip(rows["native"], rows["python"], strict=False):
        assert native.keys() == python.keys()
        for key, value in python.items():
            try:
                expected, actual = float(value), float(native[key])
            except ValueError:
                assert native[key] == value, key  # labels, statuses
                continue
            if np.isnan(expected):
                assert np.isnan(actual), key
                continue
            assert abs(actual - expected) <= 1e-9 * max(abs(expected), 1e-300) + 1e-300, (key, actual, expected)
            compared += 1
    assert compared > 50
    runs = sorted((tmp_path / "python" / "runs").glob("*.csv"))
    assert len(runs) == len(rows["python"]) // 2 or len(runs) >= 8, runs  # one CSV per run
    for path in runs:
        python = np.genfromtxt(path, delimiter=",", names=True)
        native = np.genfromtxt(tmp_path / "native" / "runs" / path.name, delimiter=",", names=True)
        for column in python.dtype.names:
            scale = max(np.max(np.abs(python[column])), 1e-300)
            assert np.max(np.abs(native[column] - python[column])) <= 1e-12 * scale, (path.name, column)
