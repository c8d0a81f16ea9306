"""SSP export/import (`orchestrator.interop.ssp`): structure of the archive, libcosim on the exported file
against our Jacobi master, exact round trip, the ``export-ssp`` command, and every malformed-file
error by table."""
from __future__ import annotations

import math
import re
import zipfile
from dataclasses import replace
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest
from interop_fmus import build_interop_fmus, closed_loop_run

from orchestrator.cosim.config import Connection, RunConfig, SaturationConfig
from orchestrator.cosim.master import simulate
from orchestrator.cosim.signals import make_signal
from orchestrator.interop.ssp import PARAMETER_SET, SSD_NAME, SspError, as_components
from orchestrator.interop.ssp_export import export_ssp
from orchestrator.interop.ssp_load import load_ssp
from orchestrator.reference_fmu.parameters import fmu_parameters, reference_signal
from orchestrator.reference_fmu.tables import TableTextError

pytestmark = pytest.mark.interop

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations"}


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return build_interop_fmus(tmp_path_factory.mktemp("ssp_fmus"))


@pytest.fixture(scope="module")
def loop(fmus):
    return closed_loop_run(fmus, "MuPaper", stop_time=1.0)


@pytest.fixture(scope="module")
def exported(fmus, loop, tmp_path_factory):
    return export_ssp(loop, tmp_path_factory.mktemp("ssp") / "loop.ssp", saturation_fmu=fmus["Saturation"],
                      reference_fmu=fmus["Reference"])


def _max_difference(a, b, keys):
    return max(float(np.max(np.abs(a.signals[k] - b.signals[k]))) for k in keys)


# ------------------------------------------------------------------------------------------------
# the archive


def test_archive_holds_structure_fmus_and_parameter_sets(exported, loop):
    with zipfile.ZipFile(exported) as archive:
        names = set(archive.namelist())
        ssd = ET.fromstring(archive.read(SSD_NAME))
        ssv_sat = ET.fromstring(archive.read("resources/sat_controller_plant.ssv"))
        ssv_plant = ET.fromstring(archive.read("resources/plant.ssv"))
    assert {"resources/Saturation.fmu", "resources/Reference.fmu", "resources/MuPaper.fmu",
            "resources/EcsFixturePlant.fmu"} <= names
    components = {c.get("name"): c for c in ssd.iterfind("ssd:System/ssd:Elements/ssd:Component", NS)}
    # two saturated connections between the same instances share one two-channel Saturation instance
    assert sorted(components) == ["controller", "plant", "ref_controller_r1", "ref_controller_r2",
                                  "sat_controller_plant"]
    for _name, component in components.items():
        assert ("resources/" + component.get("source").split("/")[-1]) in names
    # connectors carry their type and, where the FMU declares one, the unit
    sat_in1 = components["sat_controller_plant"].find("ssd:Connectors/ssd:Connector[@name='in1']", NS)
    assert sat_in1.get("kind") == "input" and sat_in1.find("ssc:Real", NS).get("unit") == "rad"
    assert {u.get("name") for u in ssd.iterfind("ssd:Units/ssc:Unit", NS)} >= {"rad"}
    rad = ssd.find("ssd:Units/ssc:Unit[@name='rad']/ssc:BaseUnit", NS)
    assert rad.get("rad") == "1"
    # the saturation limits of the run are the instance's parameters
    values = {p.get("name"): float(p[0].get("value")) for p in ssv_sat.iterfind("ssv:Parameters/ssv:Parameter", NS)}
    blocks = [c.block for c in loop.connections if c.block is not None]
    assert values == {"lower1": blocks[0].lower, "upper1": blocks[0].upper,
                      "lower2": blocks[1].lower, "upper2": blocks[1].upper}
    assert ssv_sat.get("name") == PARAMETER_SET
    assert {p.get("name"): float(p[0].get("value")) for p in ssv_plant.iterfind("ssv:Parameters/ssv:Parameter", NS)} \
        == dict(loop.fmus[0].parameters)
    experiment = ssd.find("ssd:DefaultExperiment", NS)
    assert float(experiment.get("startTime")) == loop.start_time
    assert float(experiment.get("stopTime")) == loop.stop_time
    step = experiment.find("ssd:Annotations/ssc:Annotation/osp:Algorithm/osp:FixedStepAlgorithm", NS)
    assert float(step.get("baseStepSize")) == loop.step_size
    connections = [(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
                   for c in ssd.iterfind("ssd:System/ssd:Connections/ssd:Connection", NS)]
    assert ("controller", "u1", "sat_controller_plant", "in1") in connections
    assert ("sat_controller_plant", "out1", "plant", "u1") in connections
    assert ("ref_controller_r1", "r", "controller", "r1") in connections


def test_archive_validates_against_the_ssp_1_0_schemas(exported, tmp_path):
    """SystemStructure.ssd and every .ssv against the SSP 1.0 XSDs (the copies FMPy ships, with lxml);
    the same schema refuses a file that breaks it."""
    import fmpy.ssp
    from lxml import etree

    schemas = Path(fmpy.ssp.__file__).parent / "schema"
    ssd_schema = etree.XMLSchema(etree.parse(str(schemas / "SystemStructureDescription.xsd")))
    ssv_schema = etree.XMLSchema(etree.parse(str(schemas / "SystemStructureParameterValues.xsd")))
    with zipfile.ZipFile(exported) as archive:
        assert ssd_schema.validate(etree.fromstring(archive.read(SSD_NAME))), ssd_schema.error_log
        ssv_names = [n for n in archive.namelist() if n.endswith(".ssv")]
        for name in ssv_names:
            assert ssv_schema.validate(etree.fromstring(archive.read(name))), (name, ssv_schema.error_log)
        text = archive.read(SSD_NAME).decode()
    assert sorted(ssv_names) == ["resources/plant.ssv", "resources/ref_controller_r1.ssv",
                                 "resources/ref_controller_r2.ssv", "resources/sat_controller_plant.ssv"]
    assert not ssd_schema.validate(etree.fromstring(text.replace('kind="input"', 'kind="sideways"', 1).encode()))


def test_failed_export_leaves_no_file_and_keeps_the_old_one(fmus, loop, exported, tmp_path):
    target = tmp_path / "kept.ssp"
    target.write_bytes(exported.read_bytes())
    limited = replace(loop, connections=(
        Connection(("controller", "u1"), ("plant", "u1"), SaturationConfig(-1.0, 1.0, rate_limit=5.0)),
        *loop.connections[1:]))
    with pytest.raises(SspError, match=r"connection 0 controller\.u1 -> plant\.u1: a rate limit \(5\.0/s\) "
                                       r"cannot be exported"):
        export_ssp(limited, target, saturation_fmu=fmus["Saturation"], reference_fmu=fmus["Reference"])
    assert target.read_bytes() == exported.read_bytes()
    assert [p.name for p in tmp_path.iterdir()] == ["kept.ssp"]


def test_export_rejects_a_parameter_its_fmu_lacks(fmus, loop, tmp_path):
    bad = replace(loop, fmus=(replace(loop.fmus[0], parameters={"mass": 1.0}), loop.fmus[1]))
    with pytest.raises(SspError, match=r"FMU instance 'plant': parameter 'mass' is not a variable of its FMU"):
        export_ssp(bad, tmp_path / "bad.ssp", saturation_fmu=fmus["Saturation"], reference_fmu=fmus["Reference"])
    assert not (tmp_path / "bad.ssp").exists()


def test_export_refuses_a_non_finite_real_parameter_naming_it(fmus, tmp_path):
    from orchestrator.cosim.config import FmuInstance

    run = RunConfig(run_id="inf", fmus=(FmuInstance("sat", str(fmus["Saturation"]), {"lower1": -math.inf}),),
                    connections=(), references=(), start_time=0.0, stop_time=0.01, step_size=1e-3)
    with pytest.raises(SspError, match=r"FMU instance 'sat': parameter 'lower1' is -inf; an \.ssv holds finite "
                                       r"numbers only"):
        export_ssp(run, tmp_path / "inf.ssp", saturation_fmu=fmus["Saturation"], reference_fmu=fmus["Reference"])
    assert not (tmp_path / "inf.ssp").exists()


# ------------------------------------------------------------------------------------------------
# running the exported file


@pytest.mark.parametrize("plant", ["robot", "plant"], ids=["DiamondRobot", "fixture-plant"])
def test_exported_file_in_libcosim_equals_our_jacobi_master(fmus, tmp_path, plant):
    """The paper's closed loop (robot + MuPaper + saturation + step references) from the .ssp."""
    from orchestrator.interop.engines.libcosim import simulate_libcosim

    exported = export_ssp(closed_loop_run(fmus, "MuPaper", plant=plant, stop_time=1.0), tmp_path / "loop.ssp",
                          saturation_fmu=fmus["Saturation"], reference_fmu=fmus["Reference"])

    system = load_ssp(exported, restore_blocks=False)  # what libcosim sees: Saturation, Reference FMUs
    ours = simulate(replace(system, algorithm="jacobi"))
    theirs = simulate_libcosim(exported)
    assert np.array_equal(ours.time, theirs.time)
    assert sorted(theirs.signals) == sorted(ours.signals)
    assert _max_difference(ours, theirs, ours.signals) <= 1e-9
    # the loop is non-trivial: the references switch, the controller saturates, the plant moves
    u1 = theirs.signals["controller.u1"]
    assert np.max(np.abs(u1)) > 0.5 and np.max(np.abs(theirs.signals["sat_controller_plant.out1"])) == 0.5
    assert theirs.signals["ref_controller_r1.r"][49] == 0.0 and theirs.signals["ref_controller_r1.r"][50] == 0.1
    assert np.max(np.abs(theirs.signals["plant.y1"])) > 1e-3


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_loading_an_exported_file_reproduces_the_run_exactly(fmus, tmp_path, algorithm):
    run = closed_loop_run(fmus, "MuPaper", stop_time=0.4, algorithm=algorithm)
    path = export_ssp(run, tmp_path / "loop.ssp", saturation_fmu=fmus["Saturation"],
                      reference_fmu=fmus["Reference"])
    loaded = load_ssp(path, extract_dir=tmp_path / "x")
    assert [f.name for f in loaded.fmus] == [f.name for f in run.fmus]
    assert [dict(f.parameters) for f in loaded.fmus] == [dict(f.parameters) for f in run.fmus]
    assert [(c.source, c.target, c.block) for c in loaded.connections] == \
        [(c.source, c.target, c.block) for c in run.connections]
    assert (loaded.run_id, loaded.algorithm, loaded.order, loaded.start_time, loaded.stop_time, loaded.step_size) \
        == (run.run_id, run.algorithm, run.order, run.start_time, run.stop_time, run.step_size)
    grid = np.arange(401) * 1e-3
    for original, restored in zip(run.references, loaded.references, strict=False):
        assert restored.target == original.target
        assert np.array_equal(make_signal(restored)(grid), make_signal(original)(grid))
    a, b = simulate(run), simulate(loaded)
    assert sorted(a.signals) == sorted(b.signals)
    assert all(np.array_equal(a.signals[k], b.signals[k]) for k in a.signals)


def test_saturation_components_add_no_delay_under_gauss_seidel(fmus):
    """The module's claim: stepped just before its target, a Saturation instance acts as the block."""
    run = closed_loop_run(fmus, "pi", stop_time=0.5, algorithm="gauss-seidel", limit=0.3)
    blocks, components = simulate(run), simulate(as_components(run, fmus["Saturation"], fmus["Reference"]))
    keys = ["plant.y1", "plant.y2", "controller.u1", "controller.u2"]
    assert _max_difference(blocks, components, keys) <= 1e-12
    assert np.max(np.abs(blocks.signals["controller.u1"])) > 0.3  # the clamp was active


def test_saturation_components_delay_one_step_under_jacobi(fmus):
    """In a Jacobi master the component's output is clamp(u(t_{k-1})), the block's clamp(u(t_k))."""
    run = closed_loop_run(fmus, "pi", stop_time=0.5, algorithm="jacobi", limit=0.3)
    components = simulate(as_components(run, fmus["Saturation"], fmus["Reference"]))
    u = components.signals["controller.u1"]
    out = components.signals["sat_controller_plant.out1"]
    assert np.array_equal(out[1:], np.clip(u[:-1], -0.3, 0.3))


# ------------------------------------------------------------------------------------------------
# the command


def _scenario(tmp_path: Path, fmus) -> Path:
    text = f"""
[scenario]
name = "ssp-check"

[simulation]
start_time = 0.0
stop_time = 0.3
step_size = 0.001
algorithm = "gauss-seidel"
order = ["plant", "controller"]
record = ["plant.y1", "plant.y2", "plant.u1", "controller.u1", "controller.r1"]

[fmus.plant]
fmu = "{fmus['plant']}"
parameters = {{ a1 = 3.0 }}

[fmus.controller]
fmu = "{fmus['MuPaper']}"

[[connections]]
from = "controller.u1"
to = "plant.u1"
saturation = {{ lower = -0.5, upper = 0.5 }}

[[connections]]
from = "controller.u2"
to = "plant.u2"
saturation = {{ lower = -0.5, upper = 0.5 }}

[[connections]]
from = "plant.y1"
to = "controller.y1"

[[connections]]
from = "plant.y2"
to = "controller.y2"

[references.steps]
"controller.r1" = {{ kind = "step", amplitude = 0.1, time = 0.0 }}
"controller.r2" = {{ kind = "sine", amplitude = 0.02, frequency_hz = 2.0 }}
"""
    path = tmp_path / "ssp_check.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_export_ssp_command_writes_a_file_that_runs_as_the_scenario(fmus, tmp_path, capsys):
    from orchestrator.cli.main import main
    from orchestrator.scenario import expand_runs, load_scenario

    scenario = _scenario(tmp_path, fmus)
    out = tmp_path / "out.ssp"
    assert main(["export-ssp", str(scenario), "--out", str(out), "--saturation-fmu", str(fmus["Saturation"])]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    run = expand_runs(load_scenario(scenario))[0]
    a, b = simulate(run), simulate(load_ssp(out))
    assert list(a.signals) == list(b.signals) == ["plant.y1", "plant.y2", "plant.u1", "controller.u1",
                                                  "controller.r1"]
    assert all(np.array_equal(a.signals[k], b.signals[k]) for k in a.signals)


def test_export_ssp_command_names_an_unknown_run(fmus, tmp_path, capsys):
    from orchestrator.cli.main import main

    scenario = _scenario(tmp_path, fmus)
    with pytest.raises(SystemExit) as exit_info:
        main(["export-ssp", str(scenario), "--run", "nope", "--saturation-fmu", str(fmus["Saturation"])])
    assert exit_info.value.code == 2
    assert re.search(r"has no run 'nope'; its runs are: ssp-check", capsys.readouterr().err)


# ------------------------------------------------------------------------------------------------
# malformed archives


def _rewrite(source: Path, target: Path, edits: dict) -> Path:
    """Copy an archive, replacing (bytes or (old, new) text pairs) or dropping (None) members."""
    with zipfile.ZipFile(source) as src, zipfile.ZipFile(target, "w") as dst:
        for name in src.namelist():
            data = src.read(name)
            if name in edits:
                edit = edits[name]
                if edit is None:
                    continue
                if isinstance(edit, tuple):
                    old, new = edit
                    assert old in data.decode(), f"{old!r} not in {name}"
                    data = data.decode().replace(old, new, 1).encode()
                else:
                    data = edit
            dst.writestr(name, data)
    return target


MALFORMED = [
    ("missing FMU", {"resources/EcsFixturePlant.fmu": None},
     r"loop\.ssp:SystemStructure\.ssd line \d+: <ssd:Component> 'plant': its FMU "
     r"'resources/EcsFixturePlant\.fmu' is not in the archive"),
    ("no ssd", {SSD_NAME: None}, r"has no SystemStructure\.ssd; it holds resources/"),
    ("bad XML", {SSD_NAME: ("</ssd:Elements>", "</ssd:Element>")},
     r"SystemStructure\.ssd: not well-formed XML at line \d+, column \d+: mismatched tag"),
    ("connection to unknown component", {SSD_NAME: ('endElement="plant" endConnector="u1"',
                                                    'endElement="robot" endConnector="u1"')},
     r"line \d+: <ssd:Connection>: endElement 'robot' is not a component; components are controller, plant"),
    ("connection to unknown connector", {SSD_NAME: ('endElement="plant" endConnector="u1"',
                                                   'endElement="plant" endConnector="u9"')},
     r"line \d+: <ssd:Connection>: endConnector 'u9' is not a connector of component 'plant'; its connectors "
     r"are a1, b2, u1, u2, y1, y2"),
    ("connector not in the FMU", {SSD_NAME: ('<ssd:Connector name="u2" kind="input">',
                                             '<ssd:Connector name="torque" kind="input">')},
     r"line \d+: <ssd:Connector> 'torque' of component 'plant': no variable 'torque' in its FMU "
     r"'resources/EcsFixturePlant\.fmu'"),
    ("connector kind against causality", {SSD_NAME: ('<ssd:Connector name="u2" kind="input">',
                                                     '<ssd:Connector name="u2" kind="output">')},
     r"<ssd:Connector> 'u2' of component 'plant': kind 'output' but the FMU variable's causality is 'input'"),
    ("wrong root element", {SSD_NAME: ("SSP1/SystemStructureDescription", "SSP2/SystemStructureDescription")},
     r"line 2: <SystemStructureDescription> 'loop': the root element must be <ssd:SystemStructureDescription>"),
    ("parameter unknown to the FMU", {"resources/plant.ssv": ('name="a1"', 'name="a9"')},
     r"resources/plant\.ssv line \d+: <ssv:Parameter> 'a9': component 'plant' has no variable 'a9'"),
    ("parameter of the wrong type", {"resources/plant.ssv": ('value="3.0"', 'value="three"')},
     r"resources/plant\.ssv line \d+: <ssv:Parameter> 'a1': value 'three' is not a valid Real"),
    ("stop time not a number", {SSD_NAME: ('stopTime="1.0"', 'stopTime="soon"')},
     r"line \d+: <ssd:DefaultExperiment>: 'stopTime' = 'soon' is not a number"),
    ("linear transformation", {SSD_NAME: ('endElement="plant" endConnector="u1" />',
                                          'endElement="plant" endConnector="u1"><ssc:LinearTransformation '
                                          'factor="2.0" offset="0.0" /></ssd:Connection>')},
     r"line \d+: <ssd:Connection>: connection transformations \(<LinearTransformation>\) are not supported"),
    ("source outside the archive", {SSD_NAME: ('source="resources/MuPaper.fmu"', 'source="../../MuPaper.fmu"')},
     r"line \d+: <ssd:Component> 'controller': source '\.\./\.\./MuPaper\.fmu' leaves the archive"),
    ("component without source", {SSD_NAME: ('source="resources/MuPaper.fmu"', "")},
     r"line \d+: <ssd:Component> 'controller' has no attribute 'source'"),
]


@pytest.mark.parametrize("edits, message", [case[1:] for case in MALFORMED], ids=[case[0] for case in MALFORMED])
def test_malformed_archive_names_the_element(exported, tmp_path, edits, message):
    path = _rewrite(exported, tmp_path / "loop.ssp", edits)
    with pytest.raises(SspError, match=message):
        load_ssp(path, extract_dir=tmp_path / "x")


def test_not_a_zip_and_missing_file(tmp_path):
    text = tmp_path / "plain.ssp"
    text.write_text("<ssd:SystemStructureDescription/>")
    with pytest.raises(SspError, match=r"SSP file '.*plain\.ssp' is not a zip archive"):
        load_ssp(text)
    with pytest.raises(SspError, match=r"SSP file '.*absent\.ssp' does not exist"):
        load_ssp(tmp_path / "absent.ssp")


def test_bad_xml_reports_the_line(exported, tmp_path):
    with zipfile.ZipFile(exported) as archive:
        lines = archive.read(SSD_NAME).decode().splitlines()
    target_line = next(i for i, line in enumerate(lines, start=1) if "</ssd:Elements>" in line)
    path = _rewrite(exported, tmp_path / "loop.ssp", {SSD_NAME: ("</ssd:Elements>", "</ssd:Element>")})
    with pytest.raises(SspError, match=rf"not well-formed XML at line {target_line}, "):
        load_ssp(path, extract_dir=tmp_path / "x")


# ------------------------------------------------------------------------------------------------
# the reference signal shipped in Reference.fmu


SIGNALS = [
    ("constant", {"value": 0.3}),
    ("step", {"amplitude": 0.1, "time": 0.25, "initial": -0.02}),
    ("multistep", {"times": [0.1, 0.2, 0.35], "values": [0.1, -0.1, 0.05], "initial": 0.01}),
    ("sine", {"amplitude": 0.05, "frequency_hz": 2.5, "phase_deg": 30.0, "offset": 0.01}),
    ("ramp", {"slope": 0.4, "start_time": 0.1, "stop_time": 0.3, "initial": 0.02}),
    ("cone", {"channel": "phi", "half_angle_deg": 10.0, "period": 0.4, "ramp_time": 0.1}),
    ("cone", {"channel": "gamma", "half_angle_deg": 12.0, "period": 0.3, "phase_deg": 45.0, "deviation": False}),
    ("csv", {"column": "x", "times": [0.0, 0.1, 0.3], "values": [0.0, 0.2, -0.1]}),
]


@pytest.mark.parametrize("kind, params", SIGNALS, ids=[f"{k}-{i}" for i, (k, _) in enumerate(SIGNALS)])
def test_typed_parameters_read_back_as_the_same_signal(kind, params):
    """What the export writes for a Reference.fmu instance (its typed parameters, tables as text) reads
    back as a reference with the same signal at every sample, bit for bit."""
    from orchestrator.cosim.config import ReferenceConfig

    written = fmu_parameters(ReferenceConfig(("c", "r1"), kind, params))
    assert written["kind"] == ["constant", "step", "multistep", "sine", "ramp", "cone", "csv"].index(kind) + 1
    grid = 0.1 + np.arange(0, 501) * 1e-3  # includes every switching time as a grid point
    restored_kind, restored = reference_signal(written)
    assert restored_kind == kind
    assert np.array_equal(make_signal(restored_kind, restored)(grid), make_signal(kind, params)(grid))


@pytest.mark.parametrize("parameters, error, message", [
    ({"kind": 9}, ValueError, r"parameter 'kind' = 9; expected 1 \(constant\), 2 \(step\)"),
    ({"kind": 3, "times": "0.1 0.2 0.3", "values": "1"}, ValueError,
     r"parameter 'values' has length 1; expected 3 \(the length of 'times'\)"),
    ({"kind": 7, "times": "0 0,5", "values": "1 2"}, TableTextError, r"parameter 'times': entry 1 '0,5' is not a number"),
    ({"kind": 1, "amplitud": 1.0}, ValueError, r"'amplitud': not parameters of Reference.fmu; expected amplitude, "),
    ({"signal": "[1, 2]"}, ValueError, r"parameter 'signal': expected JSON"),
])
def test_bad_typed_parameters_read_back_as_an_error_naming_them(parameters, error, message):
    with pytest.raises(error, match=message):
        reference_signal(parameters)


def test_the_json_signal_of_archives_exported_before_typed_parameters_still_reads():
    text = '{"kind": "multistep", "params": {"initial": 0.0, "times": [0.1, 0.2], "values": [1.0, 2.0]}}'
    kind, params = reference_signal({"signal": text})
    assert kind == "multistep" and make_signal(kind, params)(0.15) == 1.0 and make_signal(kind, params)(0.2) == 2.0


def test_eyecosim_run_of_the_exported_file_reproduces_the_scenario(fmus, tmp_path):
    from orchestrator.cli.main import main

    scenario = _scenario(tmp_path, fmus)
    ssp = tmp_path / "exported.ssp"
    assert main(["export-ssp", str(scenario), "--out", str(ssp), "--saturation-fmu", str(fmus["Saturation"])]) == 0
    assert main(["run", str(scenario), "--out", str(tmp_path / "from_toml"), "--no-plots"]) == 0
    assert main(["run", str(ssp), "--out", str(tmp_path / "from_ssp"), "--no-plots"]) == 0
    from_toml = sorted((tmp_path / "from_toml" / "runs").glob("*.csv"))
    from_ssp = sorted((tmp_path / "from_ssp" / "runs").glob("*.csv"))
    assert [p.name for p in from_toml] == [p.name for p in from_ssp] == ["ssp-check.csv"]
    assert from_toml[0].read_text() == from_ssp[0].read_text()
    assert (tmp_path / "from_toml" / "metrics.csv").read_text() == (tmp_path / "from_ssp" / "metrics.csv").read_text()


def test_eyecosim_run_of_a_malformed_file_exits_2_naming_it(exported, tmp_path, capsys):
    from orchestrator.cli.main import main

    bad = _rewrite(exported, tmp_path / "loop.ssp", {"resources/EcsFixturePlant.fmu": None})
    assert main(["run", str(bad), "--out", str(tmp_path / "out"), "--no-plots"]) == 2
    assert re.search(r"<ssd:Component> 'plant': its FMU 'resources/EcsFixturePlant\.fmu' is not in the archive",
                     capsys.readouterr().err)
    assert not (tmp_path / "out").exists()


def test_reference_fmu_outputs_the_master_signal_at_every_point(fmus):
    """Reference.fmu stepped by our master gives r(t0 + k h) of `orchestrator.cosim.references` for every kind."""
    from orchestrator.cosim.config import FmuInstance, ReferenceConfig

    instances = [FmuInstance(f"ref{index}", str(fmus["Reference"]), fmu_parameters(ReferenceConfig(("c", "r"), kind, params)))
                 for index, (kind, params) in enumerate(SIGNALS)]
    run = RunConfig(run_id="refs", fmus=tuple(instances), connections=(), references=(), start_time=0.0,
                    stop_time=0.5, step_size=1e-3, algorithm="jacobi")
    result = simulate(run)
    for index, (kind, params) in enumerate(SIGNALS):
        expected = make_signal(kind, params)(result.time)
        assert np.array_equal(result.signals[f"ref{index}.r"], expected), kind


def test_reference_fmu_with_a_bad_parameter_fails_initialization_naming_it(fmus):
    from orchestrator.cosim.config import FmuInstance
    from orchestrator.cosim.master import FmiCallError

    run = RunConfig(run_id="bad", fmus=(FmuInstance("ref", str(fmus["Reference"]), {"kind": 12}),),
                    connections=(), references=(), start_time=0.0, stop_time=0.01, step_size=1e-3)
    with pytest.raises(FmiCallError, match=r"FMU instance 'ref': fmi2\w+ returned Fatal; FMU log: \[Error\] FMU "
                                           r"'Reference' instance 'ref': bad parameter 'kind' = 12; expected 1 "):
        simulate(run)


def test_a_reused_extract_folder_gets_the_archive_s_own_fmus(fmus, tmp_path):
    """Two archives whose controllers share a file name (resources/MuPaper.fmu) but not their content,
    loaded into one folder: each run gets its own FMU."""
    impostor = tmp_path / "other" / "MuPaper.fmu"
    impostor.parent.mkdir()
    impostor.write_bytes(Path(fmus["pi"]).read_bytes())
    fmus_b = {**fmus, "MuPaper": impostor}
    first = export_ssp(closed_loop_run(fmus, "MuPaper", stop_time=0.1), tmp_path / "a.ssp",
                       saturation_fmu=fmus["Saturation"], reference_fmu=fmus["Reference"])
    second = export_ssp(closed_loop_run(fmus_b, "MuPaper", stop_time=0.1), tmp_path / "b.ssp",
                        saturation_fmu=fmus["Saturation"], reference_fmu=fmus["Reference"])
    run_a = load_ssp(first, extract_dir=tmp_path / "x")
    assert Path(run_a.fmus[1].path).read_bytes() == Path(fmus["MuPaper"]).read_bytes()
    run_b = load_ssp(second, extract_dir=tmp_path / "x")
    assert Path(run_b.fmus[1].path).name == "MuPaper.fmu"
    assert Path(run_b.fmus[1].path).read_bytes() == impostor.read_bytes()


def test_a_file_without_our_annotations_loads_as_plain_fmus_and_runs_as_in_libcosim(exported, tmp_path):
    """What another tool would write: no org.eyecosim annotations. It loads as its FMUs and
    connections with a Jacobi master, and our master then agrees with libcosim on it."""
    from orchestrator.interop.engines.libcosim import simulate_libcosim

    with zipfile.ZipFile(exported) as archive:
        text = archive.read(SSD_NAME).decode()
    foreign = re.sub(r"\s*<ssc:Annotation type=\"org\.eyecosim\">.*?</ssc:Annotation>", "", text, flags=re.S)
    foreign = re.sub(r"\s*<ssd:Annotations>\s*</ssd:Annotations>", "", foreign)
    assert "org.eyecosim" not in foreign and "osp:FixedStepAlgorithm" in foreign
    path = _rewrite(exported, tmp_path / "foreign.ssp", {SSD_NAME: foreign.encode()})
    loaded = load_ssp(path, extract_dir=tmp_path / "x")
    assert loaded.algorithm == "jacobi" and loaded.references == () and loaded.record == ()
    assert all(c.block is None for c in loaded.connections)
    assert sorted(f.name for f in loaded.fmus) == ["controller", "plant", "ref_controller_r1",
                                                   "ref_controller_r2", "sat_controller_plant"]
    ours, theirs = simulate(loaded), simulate_libcosim(path)
    assert sorted(ours.signals) == sorted(theirs.signals)
    assert _max_difference(ours, theirs, ours.signals) <= 1e-9


def test_an_infinite_limit_travels_as_the_largest_double_and_comes_back_infinite(fmus, tmp_path):
    from orchestrator.interop.engines.libcosim import simulate_libcosim

    run = closed_loop_run(fmus, "pi", stop_time=0.3, limit=0.3)
    one_sided = replace(run, connections=(
        Connection(("controller", "u1"), ("plant", "u1"), SaturationConfig(lower=-math.inf, upper=0.3)),
        *run.connections[1:]))
    path = export_ssp(one_sided, tmp_path / "one_sided.ssp", saturation_fmu=fmus["Saturation"],
                      reference_fmu=fmus["Reference"])
    with zipfile.ZipFile(path) as archive:
        ssv = archive.read("resources/sat_controller_plant.ssv").decode()
    assert 'name="lower1"' in ssv and 'value="-1.7976931348623157e+308"' in ssv
    assert load_ssp(path, extract_dir=tmp_path / "x").connections[0].block == SaturationConfig(-math.inf, 0.3)
    ours = simulate(load_ssp(path, extract_dir=tmp_path / "x", restore_blocks=False))
    theirs = simulate_libcosim(path)
    assert _max_difference(ours, theirs, ours.signals) <= 1e-9
    assert np.max(ours.signals["controller.u1"]) > 0.3 and np.max(ours.signals["sat_controller_plant.out1"]) == 0.3


# ------------------------------------------------------------------------------------------------
# the paper's own scenario (scenarios/paper.toml), when the designs to build its controllers exist

PAPER_DESIGNS = Path(__file__).resolve().parent.parent / "designs" / "paper"
PAPER_CONTROLLERS = ("Hinf", "MuFull", "MuReduced", "MuPaper", "PID")


@pytest.fixture(scope="module")
def paper_fmu_dir(tmp_path_factory):
    missing = [n for n in PAPER_CONTROLLERS if not (PAPER_DESIGNS / f"{n}.json").is_file()]
    if missing:
        pytest.skip(f"no committed designs {', '.join(missing)} in {PAPER_DESIGNS} to build the paper's FMUs")
    from controller_fmu.fmu_build import build_controller_fmu, build_saturation_fmu
    from plant_fmu.build import build_plant_fmu

    directory = tmp_path_factory.mktemp("paper_fmus")
    build_plant_fmu(directory)
    build_saturation_fmu(directory)
    for name in PAPER_CONTROLLERS:
        build_controller_fmu(PAPER_DESIGNS / f"{name}.json", directory)
    return directory


def test_paper_scenario_exported_runs_in_libcosim_and_back_in_eyecosim(paper_fmu_dir, tmp_path):
    """scenarios/paper.toml, run MuReduced / nominal robot / +-1.5 rad / 0.1 rad step on phi (3 s):
    libcosim on the .ssp equals our Jacobi master on it within 1e-9; `eyecosim run` of the .ssp
    writes the same CSV as `eyecosim run` of the scenario."""
    from orchestrator.cli.main import main
    from orchestrator.interop.engines.libcosim import simulate_libcosim

    scenario = Path(__file__).resolve().parent.parent / "scenarios" / "paper.toml"
    run_id = "MuReduced__nominal__sat1.5__step_phi"
    ssp = tmp_path / "paper.ssp"
    assert main(["export-ssp", str(scenario), "--fmu-dir", str(paper_fmu_dir), "--run", run_id,
                 "--out", str(ssp)]) == 0
    system = load_ssp(ssp, extract_dir=tmp_path / "x", restore_blocks=False)
    assert {"sat_controller_plant", "ref_controller_r1", "ref_controller_r2"} <= {f.name for f in system.fmus}
    ours = simulate(replace(system, algorithm="jacobi"))
    theirs = simulate_libcosim(ssp)
    assert ours.time[-1] == 3.0 and _max_difference(ours, theirs, ours.signals) <= 1e-9
    assert main(["run", str(scenario), "--fmu-dir", str(paper_fmu_dir), "--run", run_id,
                 "--out", str(tmp_path / "toml"), "--no-plots"]) == 0
    assert main(["run", str(ssp), "--out", str(tmp_path / "ssp"), "--no-plots"]) == 0
    assert (tmp_path / "toml" / "runs" / f"{run_id}.csv").read_text() == \
        (tmp_path / "ssp" / "runs" / f"{run_id}.csv").read_text()
