"""FMU state in every FMU, both flavours (issue 16 item 4): get/set, serialize into a fresh instance,
in another process and across the flavours, and refusal of foreign or mangled states.

Bit-identity is the claim, so outputs are compared with ``==`` on their bit patterns: a restored
state replays the same floating-point operations on the same numbers (the discretization of a
controller is recomputed from the saved h by the same code, which is deterministic).
"""
from __future__ import annotations

import random
import shutil
import struct
import subprocess
import sys
import textwrap

import pytest
from fmu_harness import instantiate

NAMES = ("Saturation", "Reference", "MuFull", "PID", "Limited", "DiamondRobot")
STEPS = {"DiamondRobot": 6}   # the pythonfmu robot takes milliseconds per step
H = 1e-3


def _bits(values) -> list[bytes]:
    return [struct.pack("<d", v) for v in values]


def _start(fmu, parameters=None):
    slave, refs, description, directory = instantiate(fmu)
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    for name, value in (parameters or {}).items():
        slave.setBoolean([refs[name]], [value])
    slave.exitInitializationMode()
    inputs = [refs[v.name] for v in description.modelVariables if v.causality == "input"]
    outputs = [refs[v.name] for v in description.modelVariables if v.causality == "output" and v.type == "Real"]
    return slave, inputs, outputs, directory


def _run(slave, inputs, outputs, first: int, steps: int, seed: int) -> list[bytes]:
    """Steps first .. first + steps - 1 on t_k = k H with seeded inputs; the outputs' bits after each."""
    rng = random.Random(seed)
    rows: list[bytes] = []
    for k in range(first, first + steps):
        if inputs:
            slave.setReal(inputs, [rng.uniform(-0.05, 0.05) for _ in inputs])
        slave.doStep(k * H, H)
        rows += _bits(slave.getReal(outputs))
    return rows


def _close(slave, directory):
    slave.freeInstance()
    shutil.rmtree(directory, ignore_errors=True)


def _parameters(name):
    return {"limits_on": True} if name == "Limited" else None


@pytest.mark.parametrize("flavour", ["native", "python"])
@pytest.mark.parametrize("name", NAMES)
def test_save_run_on_restore_run_again_is_bit_identical(both_flavours, flavour, name):
    steps = STEPS.get(name, 25)
    slave, inputs, outputs, directory = _start(both_flavours[flavour][name], _parameters(name))
    try:
        _run(slave, inputs, outputs, 0, steps, seed=1)
        state = slave.getFMUstate()
        first = _run(slave, inputs, outputs, steps, steps, seed=2)
        slave.setFMUstate(state)
        again = _run(slave, inputs, outputs, steps, steps, seed=2)
        slave.freeFMUstate(state)
        assert again == first
    finally:
        _close(slave, directory)


@pytest.mark.parametrize("source, target", [("native", "native"), ("python", "python"),
                                            ("native", "python"), ("python", "native")])
@pytest.mark.parametrize("name", NAMES)
def test_serialized_state_continues_bit_identically_in_a_fresh_instance(both_flavours, name, source, target):
    """Both flavours write one layout, so a state also crosses between them."""
    steps = STEPS.get(name, 25)
    slave, inputs, outputs, directory = _start(both_flavours[source][name], _parameters(name))
    try:
        _run(slave, inputs, outputs, 0, steps, seed=3)
        state = slave.getFMUstate()
        blob = slave.serializeFMUstate(state)
        slave.freeFMUstate(state)
        expected = _run(slave, inputs, outputs, steps, steps, seed=4)
    finally:
        _close(slave, directory)
    fresh, refs, description, directory = instantiate(both_flavours[target][name], "fresh")
    try:
        restored = fresh.deSerializeFMUstate(blob)
        fresh.setFMUstate(restored)
        fresh.freeFMUstate(restored)
        inputs = [refs[v.name] for v in description.modelVariables if v.causality == "input"]
        outputs = [refs[v.name] for v in description.modelVariables if v.causality == "output" and v.type == "Real"]
        assert _run(fresh, inputs, outputs, steps, steps, seed=4) == expected
    finally:
        _close(fresh, directory)


def test_serialized_state_continues_bit_identically_in_another_process(both_flavours, tmp_path):
    fmu = both_flavours["native"]["MuFull"]
    slave, inputs, outputs, directory = _start(fmu)
    try:
        _run(slave, inputs, outputs, 0, 40, seed=5)
        state = slave.getFMUstate()
        (tmp_path / "state.bin").write_bytes(slave.serializeFMUstate(state))
        slave.freeFMUstate(state)
        expected = _run(slave, inputs, outputs, 40, 40, seed=6)
    finally:
        _close(slave, directory)
    script = textwrap.dedent(f"""
        import sys
        sys.path[:0] = {sys.path!r}
        from pathlib import Path
        from test_fmu_state import _run
        from fmu_harness import instantiate
        slave, refs, description, directory = instantiate(Path({str(fmu)!r}), "elsewhere")
        state = slave.deSerializeFMUstate(Path({str(tmp_path / "state.bin")!r}).read_bytes())
        slave.setFMUstate(state)
        inputs = [refs[v.name] for v in description.modelVariables if v.causality == "input"]
        outputs = [refs[v.name] for v in description.modelVariables if v.causality == "output" and v.type == "Real"]
        sys.stdout.write(b"".join(_run(slave, inputs, outputs, 40, 40, seed=6)).hex())
    """)
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    assert bytes.fromhex(result.stdout.strip()) == b"".join(expected)


def _mangled(blob: bytes, other: bytes) -> dict[str, tuple[bytes, str]]:
    """Hostile variants of a valid state and the words the refusal must contain."""
    version = bytearray(blob)
    version[8] += 1
    flipped = bytearray(blob)
    flipped[len(blob) // 2] ^= 0x5A
    rng = random.Random(7)
    return {
        "another FMU": (other, "model name"),
        "another version": (bytes(version), "format version 2"),
        "truncated": (blob[:-9], "truncated or resized"),
        "resized": (blob + b"\0\0\0\0", "truncated or resized"),
        "corrupted": (bytes(flipped), "checksum"),
        "random": (bytes(rng.randrange(256) for _ in range(len(blob))), "not an eyecosim FMU state"),
        "empty": (b"", "truncated"),
    }


def test_foreign_or_mangled_states_are_refused_with_a_message(both_flavours):
    from fmpy.fmi1 import FMICallException

    blobs = {}
    for name in ("MuFull", "Hinf"):
        slave, inputs, outputs, directory = _start(both_flavours["native"][name])
        try:
            _run(slave, inputs, outputs, 0, 3, seed=8)
            state = slave.getFMUstate()
            blobs[name] = slave.serializeFMUstate(state)
            slave.freeFMUstate(state)
        finally:
            _close(slave, directory)
    slave, refs, _, directory = instantiate(both_flavours["native"]["MuFull"])
    try:
        for case, (data, words) in _mangled(blobs["MuFull"], blobs["Hinf"]).items():
            with pytest.raises(FMICallException) as refused:
                slave.deSerializeFMUstate(data)
            assert refused.value.status == 3, case   # fmi2Error, the instance lives on
            (error,) = slave.getString([refs["last_error"]])
            assert "fmi2DeSerializeFMUstate" in error.decode() and words in error.decode(), (case, error)
        state = slave.deSerializeFMUstate(blobs["MuFull"])   # still usable
        slave.setFMUstate(state)
        slave.freeFMUstate(state)
    finally:
        _close(slave, directory)


def test_the_python_flavour_refuses_a_foreign_state_naming_it(both_flavours):
    """pythonfmu 0.7 turns the refusal into fmi2Fatal (it offers no fmi2Error); the message is ours."""
    from fmpy.fmi1 import FMICallException

    slave, inputs, outputs, directory = _start(both_flavours["native"]["Hinf"])
    try:
        state = slave.getFMUstate()
        other = slave.serializeFMUstate(state)
        slave.freeFMUstate(state)
    finally:
        _close(slave, directory)
    slave, refs, _, directory = instantiate(both_flavours["python"]["MuFull"])
    try:
        state = slave.deSerializeFMUstate(other)   # pythonfmu only wraps the bytes here
        with pytest.raises(FMICallException) as refused:
            slave.setFMUstate(state)
        assert refused.value.status == 4
        (error,) = slave.getString([refs["last_error"]])
        assert error.decode() == ("FMU 'MuFull' instance 'instance': fmi2SetFMUstate: the state's model name "
                                  "is 'Hinf'; this FMU's is 'MuFull'")
    finally:
        _close(slave, directory)


def test_state_codec_round_trips_and_never_unpickles():
    from fmibuild.runtime import fmu_state, state_support

    state = fmu_state.FmuState("M", "g", "layout", 4, True, 0.5, 1.25, 1e-3, [1.5, float("nan")], [-3],
                               [True, False], ["a\u00e9", ""], "failed", [0.1, 2.0])
    blob = fmu_state.encode(state)
    back = fmu_state.decode(blob, "M", "g", "layout", (2, 1, 2, 2), 8)
    assert _bits(back.reals) == _bits(state.reals) and back.strings == state.strings and back.model == state.model
    assert back.last_step_discarded and back.init_failure == "failed" and back.fmi_state == 4
    source = (fmu_state.__file__, state_support.__file__)
    assert not any("pickle" in open(path, encoding="utf-8").read().replace("never pickle", "") for path in source)
