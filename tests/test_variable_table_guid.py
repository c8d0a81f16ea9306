"""The GUID of the variable table (issue 20 item 7, native part): computed by one function for the
build, the binary and the pythonfmu slaves; a model description whose variables are not the
binary's is refused at fmi2Instantiate when the host passes the GUID computed from it."""
from __future__ import annotations

import subprocess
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


HOST = r"""
#include <stdarg.h>
#include <stdio.h>
#include "fmi2Functions.h"
static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...) {
    va_list args;
    (void)e; (void)n; (void)s; (void)c;
    va_start(args, m);
    vprintf(m, args);
    va_end(args);
    printf("\n");
}
int main(int argc, char **argv) {
    fmi2CallbackFunctions cb = {logger, NULL, NULL, NULL, NULL};
    fmi2Component c = fmi2Instantiate("i", fmi2CoSimulation, argv[1], "", &cb, 0, 0);
    printf(c == NULL ? "refused\n" : "instantiated\n");
    if (c != NULL) fmi2FreeInstance(c);
    return argc != 2;
}
"""


def test_swapped_value_references_are_refused_at_instantiate_with_a_message(both_flavours, tmp_path):
    from fmibuild.native import c_compiler
    from fmibuild.native.guid import description_guid

    fmu = both_flavours["native"]["MuFull"]
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(tmp_path)
        xml = archive.read("modelDescription.xml")
    root = ElementTree.fromstring(xml)
    sources = tmp_path / "sources"
    (sources / "host.c").write_text(HOST)
    program = tmp_path / "host"
    subprocess.run([c_compiler(), "-std=c99", "-I", str(sources), "-o", str(program), str(sources / "host.c"),
                    *[str(sources / f.get("name")) for f in root.iter("File")], "-lm"], check=True)
    tampered_guid = description_guid(_swapped(xml, "y1", "y2"))
    refused = subprocess.run([str(program), tampered_guid], capture_output=True, text=True, check=True).stdout
    assert refused.endswith("refused\n")
    assert "does not match this binary's" in refused and "variable table" in refused and tampered_guid in refused
    accepted = subprocess.run([str(program), description_guid(xml)], capture_output=True, text=True, check=True)
    assert accepted.stdout == "instantiated\n"


def test_a_description_without_variables_is_named(tmp_path):
    from fmibuild.errors import FmuBuildError
    from fmibuild.native.guid import description_guid

    with pytest.raises(FmuBuildError, match="no ModelVariables"):
        description_guid(b'<fmiModelDescription modelName="X"/>', "X.fmu")
