"""Bit-identical before and after (issue 19 item 3): the robot's outputs equal a run stored from the
code before the plain-C rewrite (tests/robot_stored_run.py says how it was written), bit for bit,
in both flavours: the Python `Plant` and the native C model (hand-written C + generated data).

No tolerance: the rewrite moved code and data, it changed no operation, so every bit must stay
(float.hex compared). Like the flavour comparison, this holds against the same libm (glibc's
correctly rounded sin/cos/pow on x86-64 and aarch64).
"""
from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import pytest
from robot_stored_run import CASES, run
from test_native_robot import NativeRobot, compile_library, load_library

from plant_fmu.runtime.robot import OUTPUT_INFO, Plant, PlantConfig

STORED = json.loads((Path(__file__).parent / "data" / "robot_stored_run.json").read_text(encoding="utf-8"))


def test_the_stored_run_covers_every_case_and_output():
    assert STORED["outputs"] == list(OUTPUT_INFO)
    assert list(STORED["cases"]) == [name for name, *_ in CASES]


@pytest.mark.parametrize("name, overrides, steps, inputs", CASES, ids=[c[0] for c in CASES])
def test_the_python_plant_gives_the_stored_bits(name, overrides, steps, inputs):
    assert run(Plant, PlantConfig, list(OUTPUT_INFO), overrides, steps, inputs) == STORED["cases"][name]


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs a C compiler (gcc)")
def test_the_native_model_gives_the_stored_bits(tmp_path):
    lib = load_library(compile_library(tmp_path))
    for name, overrides, steps, inputs in CASES:
        native = NativeRobot(lib)
        assert native.initialize(replace(PlantConfig(), **overrides)) == (0, "")
        rows = [[x.hex() for x in native.outputs()]]
        for k in range(1, steps + 1):
            assert native.step((k - 1) * STORED["h"], STORED["h"], inputs)[0] == 0
            if k % STORED["every"] == 0:
                rows.append([x.hex() for x in native.outputs()])
        assert rows == STORED["cases"][name], name
