"""The GUID of the variable table (issue 20 item 7, native part): computed by one function for the
build, the binary and the pythonfmu slaves; a model description whose variables are not the
binary's is refused at fmi2Instantiate when the host passes the GUID computed from it."""
from __future__ import annotations

import shutil
import zipfile
from xml.etree import ElementTree

import pytest


def _swapped(xml: bytes, first: str, second: str) -> bytes:
    root = ElementTree.fromstring(xml)
    nodes = {node.get("name"): node for node in root.find("ModelVariables")}
    a, b = nodes[first].get("valueReference"), nodes[second].get("valueReference")
    nodes[first].set("valueReference", b)
    nodes[second].set("valueReference", a)
    return ElementTree.tostring(root)


def test_the_guid_is_the_variable_tables_in_both_flavours(both_flavours):
    from fmibuild.native.guid import description_guid

    for name in ("MuFull", "Saturation", "Reference", "DiamondRobot"):
        with zipfile.ZipFile(both_flavours["native"][name]) as archive:
            native = archive.read("modelDescription.xml")
        with zipfile.ZipFile(both_flavours["python"][name]) as archive:
            python = archive.read("modelDescription.xml")
        guid = ElementTree.fromstring(native).get("guid")
        assert description_guid(native) == guid == description_guid(python), name


def test_any_change_of_the_table_changes_the_guid(both_flavours):
    from fmibuild.native.guid import description_guid

    with zipfile.ZipFile(both_flavours["native"]["MuFull"]) as archive:
        xml = archive.read("modelDescription.xml")
    renamed = xml.replace(b'name="r1"', b'name="r0"')
    retyped = ElementTree.fromstring(xml)
    for node in retyped.find("ModelVariables"):
        if node.get("name") == "limits_on":
            node.set("causality", "input")
    guids = {description_guid(v) for v in (xml, _swapped(xml, "y1", "y2"), renamed, ElementTree.tostring(retyped))}
    assert len(guids) == 4


def test_swapped_value_references_are_refused_at_instantiate_with_a_message(both_flavours, tmp_path):
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

    from fmibuild.native.guid import description_guid

    fmu = both_flavours["native"]["MuFull"]
    with zipfile.ZipFile(fmu) as archive:
        xml = archive.read("modelDescription.xml")
    tampered_guid = description_guid(_swapped(xml, "y1", "y2"))
    directory = extract(str(fmu), unzipdir=str(tmp_path / "x"))
    slave = FMU2Slave(guid=tampered_guid, unzipDirectory=directory, modelIdentifier="MuFull", instanceName="i")
    messages = []

    def logger(environment, instance, status, category, message):
        messages.append(message.decode())

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    try:
        assert not slave.fmi2Instantiate(b"i", 1, tampered_guid.encode(), b"", callbacks, 0, 0)
        assert any("does not match this binary's" in m and "variable table" in m and tampered_guid in m
                   for m in messages), messages
        good = slave.fmi2Instantiate(b"i", 1, description_guid(xml).encode(), b"", callbacks, 0, 0)
        assert good
        slave.fmi2FreeInstance(good)
    finally:
        shutil.rmtree(directory, ignore_errors=True)


def test_a_description_without_variables_is_named(tmp_path):
    from fmibuild.errors import FmuBuildError
    from fmibuild.native.guid import description_guid

    with pytest.raises(FmuBuildError, match="no ModelVariables"):
        description_guid(b'<fmiModelDescription modelName="X"/>', "X.fmu")
