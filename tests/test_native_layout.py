"""One layout for native code in every FMU package (issue 19 item 3): ``<package>/native/`` holds the
Python that builds and generates, ``<package>/native/c/`` the hand-written C, and every C file there is
shipped by that package's source builder (so a listing that forgets a file, or a file left behind by a
move, fails here rather than in a link error on some host)."""
from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
NATIVE_ROOMS = ("fmibuild/native", "plant_fmu/native", "controller_fmu/native", "orchestrator/reference_fmu/native")


@pytest.mark.parametrize("room", NATIVE_ROOMS)
def test_native_room_holds_python_and_its_c_folder_holds_c(room):
    folder = ROOT / room
    assert (folder / "__init__.py").is_file(), f"{room} is not a package"
    stray = [p.name for p in folder.iterdir() if p.name not in ("c", "__pycache__") and p.suffix != ".py"]
    assert stray == [], f"{room}: {stray} belong in {room}/c/"
    c_files = [p for p in (folder / "c").iterdir() if p.name != "__pycache__"]
    assert c_files and all(p.suffix in (".c", ".h") for p in c_files), f"{room}/c: {[p.name for p in c_files]}"
    assert not any((ROOT / room).parent.glob("*.c")), f"C next to {room}"


def _shipped(sources) -> set[bytes]:
    return {data for source in sources for data in source.files.values()}


def _c_contents(room: str) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((ROOT / room / "c").glob("*.[ch]"))}


def _controller_spec():
    from controller_fmu.runtime.spec import ChannelSpec, ControllerSpec

    channel = ChannelSpec("c", ((-1.0,),), ((1.0,),), ((1.0,),), ((0.0,),))
    return ControllerSpec(name="layout", kind="hinf", method="test", preset="test", channels=(channel, channel))


def _sources_of(room: str):
    if room == "fmibuild/native":
        from fmibuild.native import glue_files

        return [type("Glue", (), {"files": glue_files()})()]
    if room == "plant_fmu/native":
        from plant_fmu.native.fmu import robot_native_source

        return [robot_native_source("<p>doc</p>", "title")]
    if room == "controller_fmu/native":
        from controller_fmu.native import controller_native_source, saturation_native_source

        return [controller_native_source(_controller_spec(), "Layout", "<p>doc</p>", "title"),
                saturation_native_source("<p>doc</p>", "title")]
    from orchestrator.reference_fmu.native import reference_native_source

    return [reference_native_source("<p>doc</p>", "title")]


@pytest.mark.parametrize("room", NATIVE_ROOMS)
def test_every_c_file_is_shipped_by_its_builder(room):
    shipped = _shipped(_sources_of(room))
    missing = [name for name, data in _c_contents(room).items() if data not in shipped]
    assert missing == [], f"{room}/c: {missing} are in no NativeSource of the package"


def test_plant_sources_are_listed_in_one_place():
    """plant_fmu.native.files names every hand-written C file of the FMU, model and face alike."""
    from plant_fmu.native import files

    listed = {*files.MODEL_FILES, *files.FMU_FILES, files.FMU_HEADER}
    assert listed == set(_c_contents("plant_fmu/native")), "plant_fmu/native/files.py and c/ disagree"
    assert {files.DATA_NAME, files.MAP_NAME}.isdisjoint(listed), "a generated header is checked in"
