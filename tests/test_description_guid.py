"""A native FMU whose model description was edited after the build (y1 and y2's value references
swapped) is refused by `validate` and `run`'s archive check: its variables no longer hash to its GUID
(fmibuild.native.guid), and with the GUID recomputed the binary's compiled GUID no longer matches."""
from __future__ import annotations

import re
import zipfile
from pathlib import Path

import pytest

from fmibuild.archive import inspect_fmu
from fmibuild.native.guid import description_guid
from fmibuild.paths import fmu_dir


def _robot() -> Path:
    path = fmu_dir() / "DiamondRobot.fmu"
    if not path.is_file():
        pytest.skip(f"{path} not built (run `eyecosim build`)")
    return path


def _rewritten(source: Path, target: Path, edit) -> Path:
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "modelDescription.xml":
                data = edit(data)
            zout.writestr(info, data)
    return target


def _swap_outputs(xml: bytes) -> bytes:
    """y1 and y2's value references exchanged, nothing else."""
    text = xml.decode()
    vr = {name: re.search(rf'name="{name}"[^>]*valueReference="(\d+)"', text).group(1) for name in ("y1", "y2")}
    text = re.sub(r'(name="y1"[^>]*valueReference=")\d+"', rf'\g<1>{vr["y2"]}"', text)
    text = re.sub(r'(name="y2"[^>]*valueReference=")\d+"', rf'\g<1>{vr["y1"]}"', text)
    assert text != xml.decode()
    return text.encode()


def test_the_shipped_robot_passes():
    assert not [f for f in inspect_fmu(_robot()).findings if "GUID" in f]


def test_swapped_value_references_with_the_old_guid_are_refused(tmp_path):
    bad = _rewritten(_robot(), tmp_path / "DiamondRobot.fmu", _swap_outputs)
    findings = [f for f in inspect_fmu(bad).findings if "give the GUID" in f]
    assert len(findings) == 1 and "changed after the build" in findings[0]


def test_swapped_value_references_with_a_recomputed_guid_are_refused(tmp_path):
    def edit(xml: bytes) -> bytes:
        swapped = _swap_outputs(xml)
        old = re.search(rb'guid="([^"]+)"', swapped).group(1)
        return swapped.replace(b'guid="' + old + b'"', f'guid="{description_guid(swapped)}"'.encode(), 1)

    bad = _rewritten(_robot(), tmp_path / "DiamondRobot.fmu", edit)
    findings = inspect_fmu(bad).findings
    assert any("GUID mismatch" in f for f in findings), findings
