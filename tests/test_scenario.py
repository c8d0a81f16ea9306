"""Scenario files: a table of bad scenarios (each a ScenarioError naming file, field and line),
sweep expansion (the paper's 480 runs), checks against model descriptions, the documented schema."""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from orchestrator.cosim.config import RunConfig, SaturationConfig
from orchestrator.scenario import (
    BUILTIN_FMUS,
    SCHEMA,
    ScenarioError,
    check_against_model_descriptions,
    expand_runs,
    load_scenario,
    parse_scenario,
    schema_markdown,
)
from plant_fmu import variants

ROOT = Path(__file__).resolve().parent.parent

BASE = '''\
[scenario]
name = "base"

[simulation]
start_time = 0.0
stop_time = 1.0
step_size = 0.001
algorithm = "gauss-seidel"
record = ["plant.y1", "controller.u1"]

[fmus.plant]
fmu = "DiamondRobot"
parameters = { phi0 = 1.5, Kp1 = 32.32 }

[fmus.controller]
fmu = "Hinf"

[[connections]]
from = "controller.u1"
to = "plant.u1"
saturation = "sweep"

[[connections]]
from = "plant.y1"
to = "controller.y1"

[references.step_phi]
"controller.r1" = { kind = "step", amplitude = 0.1 }

[references.traj]
"controller.r2" = { kind = "csv", file = "traj.csv", column = "phi" }

[sweep]
controller = ["Hinf", "PID"]
saturation = ["none", 2.5, { lower = -1.5, upper = 1.5 }]
reference = ["step_phi", "traj"]
"plant.Kp1" = [30.0, 32.32]
'''


@pytest.fixture
def workdir(tmp_path):
    """A folder with fake built FMUs (existence is all the loader checks) and a CSV table."""
    fmus = tmp_path / "fmus"
    fmus.mkdir()
    for name in BUILTIN_FMUS:
        (fmus / f"{name}.fmu").write_bytes(b"PK")
    (tmp_path / "traj.csv").write_text("time,phi\n0,0\n1,0.1\n")
    (tmp_path / "bad.csv").write_text('time,phi\n0,0\n1,"0,1"\n')
    return tmp_path


def _load(workdir, text, name="s.toml"):
    path = workdir / name
    path.write_text(text)
    return load_scenario(path, fmu_dir=workdir / "fmus")


def _mutate(old, new):
    assert old in BASE, old
    return BASE.replace(old, new, 1)


# (case, replaced text, replacement, field named in the message, more of the message)
BAD = [
    ("unknown key", 'algorithm = "gauss-seidel"', 'algorithm = "gauss-seidel"\nstpo_time = 2.0',
     "simulation.stpo_time", r"unknown key 'stpo_time' \(did you mean 'stop_time'\?\)"),
    ("unknown top-level key", "[sweep]", "[sweeps]", "sweeps", r"did you mean 'sweep'"),
    ("wrong type", "step_size = 0.001", 'step_size = "0.001"', "simulation.step_size",
     r"expected a number; got '0.001' \(string\)"),
    ("wrong type of record", 'record = ["plant.y1", "controller.u1"]', 'record = "plant.y1"',
     "simulation.record", r"expected an array"),
    ("missing required field", "stop_time = 1.0\n", "", "simulation.stop_time", r"is required"),
    ("missing FMU file", 'fmu = "DiamondRobot"', 'fmu = "models/Nope.fmu"', "fmus.plant.fmu",
     r"FMU file not found: '.*models/Nope\.fmu'"),
    ("unknown built-in FMU", 'fmu = "Hinf"', 'fmu = "Hnf"', "fmus.controller.fmu",  # checked even so
     r"unknown FMU 'Hnf' \(did you mean 'Hinf'\?\)"),
    ("step = 0", "step_size = 0.001", "step_size = 0.0", "simulation.step_size", r"must be > 0; got 0.0"),
    ("step < 0", "step_size = 0.001", "step_size = -0.001", "simulation.step_size", r"must be > 0"),
    ("stop < start", "start_time = 0.0", "start_time = 2.0", "simulation.stop_time",
     r"must be > start_time \(2\); got 1"),
    ("non-integer number of steps", "step_size = 0.001", "step_size = 0.0003",
     "simulation.step_size", r"must be an integer within 1e-9; got \(1 - 0\) / 0.0003 = 3333.33"),
    ("unknown algorithm", 'algorithm = "gauss-seidel"', 'algorithm = "gauss"', "simulation.algorithm",
     r"expected one of gauss-seidel, jacobi, sampled; got 'gauss' \(did you mean 'gauss-seidel'\?\)"),
    ("output interval 0", "algorithm = ", "output_interval = 0\nalgorithm = ",
     "simulation.output_interval", r"must be >= 1; got 0"),
    ("sweep saturation lower > upper", "{ lower = -1.5, upper = 1.5 }", "{ lower = 2.0, upper = 1.0 }",
     "sweep.saturation[2].lower", r"must be <= upper \(1\); got 2"),
    ("connection saturation lower > upper", 'saturation = "sweep"\n\n[[connections]]\nfrom = "plant.y1"',
     'saturation = "sweep"\n\n[[connections]]\nfrom = "plant.y1"\nsaturation = { lower = 1.0, upper = -1.0 }',
     "connections[1].saturation.lower", r"must be <= upper \(-1\); got 1"),
    ("negative saturation level", "saturation = [\"none\", 2.5,", "saturation = [\"none\", -2.5,",
     "sweep.saturation[1]", r"a level x means \[-x, \+x\] and must be a finite number > 0; got -2.5"),
    ("unknown saturation word", "saturation = [\"none\",", "saturation = [\"off\",",
     "sweep.saturation[0]", r"expected one of none; got 'off'"),
    ("unreadable CSV", 'file = "traj.csv"', 'file = "missing.csv"', 'references.traj."controller.r2"',
     r"CSV file '.*missing\.csv' cannot be read"),
    ("CSV with a non-numeric cell", 'file = "traj.csv"', 'file = "bad.csv"',
     'references.traj."controller.r2"', r"CSV file '.*bad\.csv', row 3, column 'phi': not a number: '0,1'"),
    ("unknown reference parameter", 'column = "phi"', 'column = "phi", file2 = 1',
     'references.traj."controller.r2".file2', r"unknown parameter 'file2' \(did you mean 'file'\?\)"),
    ("unknown reference kind", 'kind = "step"', 'kind = "stpe"', 'references.step_phi."controller.r1".kind',
     r"expected one of constant, step, .*; got 'stpe' \(did you mean 'step'\?\)"),
    ("reference parameter of wrong type", "amplitude = 0.1", 'amplitude = "big"',
     'references.step_phi."controller.r1".amplitude', r"must be a finite number; got 'big'"),
    ("reference parameter missing", "amplitude = 0.1", "time = 0.5",
     'references.step_phi."controller.r1"', r"'amplitude' is required"),
    ("duplicate instance names", '[fmus.controller]\nfmu = "Hinf"',
     '[fmus.controller]\nfmu = "Hinf"\n\n[fmus.plant]\nfmu = "PID"', "fmus.plant",
     r"declared twice \(duplicate instance name\)"),
    ("connection to an unknown instance", 'to = "plant.u1"', 'to = "plnt.u1"', "connections[0].to",
     r"unknown instance 'plnt' in 'plnt.u1' \(did you mean 'plant'\?\); instances are plant, controller"),
    ("malformed inst.var", 'from = "controller.u1"', 'from = "controller-u1"', "connections[0].from",
     r"expected \"instance.variable\" \(e.g. \"plant.y1\"\); got 'controller-u1'"),
    ("malformed record", 'record = ["plant.y1", "controller.u1"]', 'record = ["plant.y1", "u1"]',
     "simulation.record[1]", r"expected \"instance.variable\""),
    ("input driven twice", 'to = "controller.y1"', 'to = "plant.u1"', "connections[1].to",
     r"input 'plant.u1' is already driven by connections\[0\]"),
    ("reference on a connected input", '"controller.r1" = { kind', '"controller.y1" = { kind',
     'references.step_phi."controller.y1"', r"driven by connections\[1\] already"),
    ("unknown reference set in sweep", 'reference = ["step_phi", "traj"]',
     'reference = ["step_phi", "trj"]', "sweep.reference[1]",
     r"unknown reference set 'trj' \(did you mean 'traj'\?\)"),
    ("duplicate axis value", 'controller = ["Hinf", "PID"]', 'controller = ["Hinf", "Hinf"]',
     "sweep.controller[1]", r"value 'Hinf' appears twice in the axis"),
    ("empty axis", 'controller = ["Hinf", "PID"]', "controller = []", "sweep.controller",
     r"an axis needs at least one value"),
    ("controllers with one name", 'controller = ["Hinf", "PID"]',
     'controller = ["Hinf", "models/Hinf.fmu"]', "sweep.controller[1]",
     r"'models/Hinf.fmu' has the same name 'Hinf' as 'Hinf'; run ids would collide"),
    ("unknown controller in sweep", 'controller = ["Hinf", "PID"]', 'controller = ["Hinf", "PDI"]',
     "sweep.controller[1]", r"unknown FMU 'PDI' \(did you mean 'PID'\?\)"),
    ("parameter axis on an unknown instance", '"plant.Kp1" = [30.0, 32.32]', '"plnt.Kp1" = [30.0]',
     'sweep."plnt.Kp1"', r"unknown instance 'plnt'"),
    ("parameter axis of mixed types", '"plant.Kp1" = [30.0, 32.32]', '"plant.Kp1" = [30.0, "x"]',
     'sweep."plant.Kp1"', r"all values of one parameter must have one type"),
    ("saturation sweep without connection", 'saturation = "sweep"', 'saturation = "none"',
     "sweep.saturation", r"no connection has saturation = \"sweep\""),
    ("sweep saturation without axis", 'saturation = ["none", 2.5, { lower = -1.5, upper = 1.5 }]\n', "",
     "connections[0].saturation", r"is \"sweep\" but \[sweep\] has no saturation axis"),
    ("several reference sets without axis", 'reference = ["step_phi", "traj"]\n', "",
     "sweep.reference", r"\[references\] has 2 sets \(step_phi, traj\)"),
    ("parameter of wrong type", "parameters = { phi0 = 1.5, Kp1 = 32.32 }",
     "parameters = { phi0 = [1.5], Kp1 = 32.32 }", "fmus.plant.parameters.phi0",
     r"expected a number or an integer or true or false or a string; got \[1.5\]"),
    ("order with an unknown instance", 'algorithm = "gauss-seidel"',
     'algorithm = "gauss-seidel"\norder = ["plant", "ctrl"]', "simulation.order[1]",
     r"unknown instance 'ctrl'"),
    ("order missing an instance", 'algorithm = "gauss-seidel"',
     'algorithm = "gauss-seidel"\norder = ["plant"]', "simulation.order",
     r"must list every instance once: plant, controller; got plant"),
    ("invalid TOML", "stop_time = 1.0", "stop_time = = 1.0", "", r"line 6: not valid TOML"),
    ("bad instance name", "[fmus.controller]", '[fmus."ctrl.1"]', 'fmus."ctrl.1"',
     r"invalid key 'ctrl.1'; expected a key <instance> matching"),
    ("swept controller slot missing", 'controller = ["Hinf", "PID"]',
     'controller = ["Hinf", "PID"]\ncontroller_instance = "ctrl"', "sweep.controller_instance",
     r"the controller axis fills instance 'ctrl', which is not in \[fmus\]"),
]


@pytest.mark.parametrize("case, old, new, field, message", BAD, ids=[row[0] for row in BAD])
def test_bad_scenarios_name_file_field_and_problem(workdir, case, old, new, field, message):
    with pytest.raises(ScenarioError, match=r"scenario '.*s\.toml'") as info:
        _load(workdir, _mutate(old, new))
    text = str(info.value)
    if field:
        assert f"field '{field}'" in text, text
    assert re.search(message, text), text


def test_each_bad_case_is_its_own_problem(workdir):
    """The table tests what it says: the base scenario loads, each mutation changes it, and no two
    cases are refused with the same message (each finds a different problem)."""
    _load(workdir, BASE)  # the base is valid: every refusal above is the mutation's
    messages = {}
    for case, old, new, _, _ in BAD:
        assert _mutate(old, new) != BASE, case
        with pytest.raises(ScenarioError) as info:
            _load(workdir, _mutate(old, new))
        problems = str(info.value).split("\n", 1)[-1]  # without the first line (names only the file)
        assert problems not in messages, (case, messages.get(problems))
        messages[problems] = case


@pytest.mark.parametrize("csv_text, pattern", [
    ("time,phi\n0,0\n1,x1\n", r"CSV file '.*traj\.csv', row 3, column 'phi': not a number: 'x1'"),
    ("time,phi\n0,0\n0,1\n", r"row 3, column 'time': time must be strictly increasing"),
    ("time,gamma\n0,0\n1,1\n", r"no column 'phi'; columns are time, gamma"),
])
def test_bad_csv_tables_are_scenario_errors(workdir, csv_text, pattern):
    (workdir / "traj.csv").write_text(csv_text)
    with pytest.raises(ScenarioError, match=pattern) as info:
        _load(workdir, BASE)
    assert "field 'references.traj.\"controller.r2\"'" in str(info.value)


def test_error_gives_the_line_of_the_field(workdir):
    text = _mutate("step_size = 0.001", "step_size = -1.0")
    line = text.splitlines().index("step_size = -1.0") + 1
    with pytest.raises(ScenarioError) as info:
        _load(workdir, text)
    assert info.value.problems == [("simulation.step_size", line, "must be > 0; got -1.0")]
    assert f"line {line}: field 'simulation.step_size'" in str(info.value)
    text = _mutate("{ lower = -1.5, upper = 1.5 }", "{ lower = 2.0, upper = 1.0 }")
    with pytest.raises(ScenarioError) as info:
        _load(workdir, text)
    [(field, line, _)] = info.value.problems
    assert field == "sweep.saturation[2].lower"
    assert "lower = 2.0" in text.splitlines()[line - 1]


def test_utf8_bom_is_accepted_as_crlf_is(workdir):
    """Windows editors save UTF-8 with a byte-order mark (and CRLF): same scenario, same line numbers."""
    plain = _load(workdir, BASE)
    path = workdir / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + BASE.replace("\n", "\r\n").encode("utf-8"))
    assert [r.run_id for r in expand_runs(load_scenario(path, fmu_dir=workdir / "fmus"))] == \
        [r.run_id for r in expand_runs(plain)]
    text = _mutate("step_size = 0.001", "step_size = -1.0")
    path.write_bytes(b"\xef\xbb\xbf" + text.encode("utf-8"))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, fmu_dir=workdir / "fmus")
    assert info.value.problems == [("simulation.step_size", text.splitlines().index("step_size = -1.0") + 1,
                                    "must be > 0; got -1.0")]


def test_all_problems_are_reported_together(workdir):
    text = _mutate("step_size = 0.001", "step_size = 0.0").replace('algorithm = "gauss-seidel"',
                                                                   'algorithm = "nope"')
    with pytest.raises(ScenarioError, match=r"^2 problems in scenario") as info:
        _load(workdir, text)
    assert [p[0] for p in info.value.problems] == ["simulation.step_size", "simulation.algorithm"]


def test_unquoted_dotted_keys_get_a_hint(workdir):
    text = _mutate('"plant.Kp1" = [30.0, 32.32]', "plant.Kp1 = [30.0, 32.32]")
    with pytest.raises(ScenarioError, match=r"field 'sweep.plant': expected a string or an array; "
                                            r"got .* \(an unquoted dotted key\? write a parameter "
                                            r"axis quoted: \"plant.Kp1\""):
        _load(workdir, text)
    text = _mutate('"controller.r1" = { kind', "controller.r1 = { kind")
    with pytest.raises(ScenarioError) as info:
        _load(workdir, text)
    [(field, line, message)] = info.value.problems
    assert field == "references.step_phi.controller"
    assert text.splitlines()[line - 1].startswith("controller.r1 = ")
    assert message.endswith('(an unquoted dotted key? quote it: "controller.r1")')


def test_scenario_error_pickles():
    import pickle

    error = ScenarioError("x.toml", [("simulation.step_size", 7, "must be > 0; got 0.0")])
    clone = pickle.loads(pickle.dumps(error))
    assert str(clone) == str(error) and clone.problems == error.problems


def test_unreadable_scenario_file(tmp_path):
    with pytest.raises(ScenarioError, match=r"scenario '.*nothere\.toml': cannot be read"):
        load_scenario(tmp_path / "nothere.toml")


def test_missing_built_fmu_is_named_unless_files_are_not_checked(workdir):
    (workdir / "fmus" / "PID.fmu").unlink()
    with pytest.raises(ScenarioError, match=r"field 'sweep.controller\[1\]': FMU 'PID' not found: "
                                            r"no file '.*PID\.fmu' \(build the FMUs"):
        _load(workdir, BASE)
    scenario = load_scenario(workdir / "s.toml", fmu_dir=workdir / "fmus", check_files=False)
    assert len(expand_runs(scenario)) == 24


# ------------------------------------------------------------------------------------------
# expansion


def test_base_expands_to_the_cartesian_product(workdir):
    runs = expand_runs(_load(workdir, BASE))
    assert len(runs) == 2 * 3 * 2 * 2
    ids = [run.run_id for run in runs]
    assert len(set(ids)) == len(ids)
    assert ids[:3] == ["Hinf__satnone__step_phi__Kp1=30", "Hinf__satnone__step_phi__Kp1=32.32",
                       "Hinf__satnone__traj__Kp1=30"]
    assert ids[-1] == "PID__sat1.5__traj__Kp1=32.32"  # {lower = -1.5, upper = 1.5} is +-1.5
    run = next(r for r in runs if r.run_id == "PID__sat2.5__step_phi__Kp1=30")
    assert isinstance(run, RunConfig)
    assert run.labels == {"controller": "PID", "plant": "nominal", "saturation": "2.5",
                          "reference": "step_phi", "plant.Kp1": "30"}
    fmus = {fmu.name: fmu for fmu in run.fmus}
    assert Path(fmus["controller"].path) == (workdir / "fmus" / "PID.fmu").resolve()
    assert fmus["plant"].parameters == {"phi0": 1.5, "Kp1": 30.0}  # the axis overrides the base
    assert run.connections[0].block == SaturationConfig(-2.5, 2.5)
    assert run.connections[1].block is None  # not a swept connection
    assert [r.target for r in run.references] == [("controller", "r1")]
    assert (run.start_time, run.stop_time, run.step_size, run.algorithm) == (0.0, 1.0, 0.001,
                                                                             "gauss-seidel")
    assert run.record == (("plant", "y1"), ("controller", "u1"))
    assert run.order == ("plant", "controller")
    traj = next(r for r in runs if r.labels["reference"] == "traj")
    assert traj.references[0].params["times"] == (0.0, 1.0)  # the run carries the CSV table


def test_expansion_is_deterministic(workdir):
    first = expand_runs(_load(workdir, BASE))
    second = expand_runs(_load(workdir, BASE))
    assert first == second


def test_relative_fmu_path_and_no_sweep(workdir):
    (workdir / "models").mkdir()
    (workdir / "models" / "Mine.fmu").write_bytes(b"PK")
    text = '''
[simulation]
stop_time = 0.5
step_size = 0.1
[fmus.ctrl]
fmu = "models/Mine.fmu"
[references.only]
"ctrl.r1" = { kind = "sine", amplitude = 1.0, frequency_hz = 2.0 }
'''
    [run] = expand_runs(_load(workdir, text, name="single.toml"))
    assert run.run_id == "single"
    assert Path(run.fmus[0].path) == (workdir / "models" / "Mine.fmu").resolve()
    assert run.labels == {"controller": "", "plant": "", "saturation": "none", "reference": "only"}
    assert run.references[0].kind == "sine"


def test_step_count_tolerance(workdir):
    """3 s / 1 ms is 2999.9999999999995 in floating point: an integer within 1e-9."""
    text = _mutate("stop_time = 1.0", "stop_time = 3.0")
    assert _load(workdir, text).n_steps == 3000


def test_plant_axis_uses_the_seeded_variants(workdir):
    text = _mutate('"plant.Kp1" = [30.0, 32.32]', 'plant = ["nominal", "pert03"]')
    runs = expand_runs(_load(workdir, text))
    expected = dict(variants.plant_variants())
    run = next(r for r in runs if r.run_id == "Hinf__pert03__sat1.5__step_phi")
    plant = next(f for f in run.fmus if f.name == "plant")
    assert {k: plant.parameters[k] for k in expected["pert03"]} == expected["pert03"]
    assert run.labels["plant"] == "pert03"


def test_unknown_plant_variant(workdir):
    text = _mutate('"plant.Kp1" = [30.0, 32.32]', 'plant = ["nominal", "pert99"]')
    with pytest.raises(ScenarioError, match=r"field 'sweep.plant\[1\]': unknown plant variant 'pert99'"):
        _load(workdir, text)
    text = _mutate('"plant.Kp1" = [30.0, 32.32]', 'plant = "monte_carlo:x"')
    with pytest.raises(ScenarioError, match=r"field 'sweep.plant': expected \"monte_carlo:N:seed\""):
        _load(workdir, text)


def test_paper_scenario_expands_to_480_runs(workdir):
    scenario = load_scenario(ROOT / "scenarios" / "paper.toml", fmu_dir=workdir / "fmus")
    runs = expand_runs(scenario)
    assert len(runs) == 5 * 16 * 3 * 2
    ids = [run.run_id for run in runs]
    assert len(set(ids)) == 480
    assert runs == expand_runs(load_scenario(ROOT / "scenarios" / "paper.toml",
                                             fmu_dir=workdir / "fmus"))
    names = [name for name, _ in variants.plant_variants()]
    assert names[0] == "nominal" and len(names) == 16
    assert {run.labels["plant"] for run in runs} == set(names)
    assert {run.labels["controller"] for run in runs} == {"PID", "Hinf", "MuFull", "MuReduced", "MuPaper"}
    assert {run.labels["saturation"] for run in runs} == {"none", "2.5", "1.5"}
    run = runs[ids.index("Hinf__pert03__sat1.5__step_phi")]
    assert run.connections[0].block == SaturationConfig(-1.5, 1.5) == run.connections[1].block
    assert run.connections[2].block is None
    plant = next(f for f in run.fmus if f.name == "plant")
    assert plant.parameters["phi0"] == pytest.approx(math.radians(90))
    assert plant.parameters["gamma0"] == pytest.approx(math.radians(50))
    step = {r.target: r for r in run.references}
    assert step[("controller", "r1")].params["amplitude"] == 0.1
    assert step[("controller", "r2")].kind == "constant"
    assert (run.stop_time, run.step_size) == (3.0, 0.001)


@pytest.mark.parametrize("name", ["cone.toml", "gain_sweep.toml"])
def test_example_scenarios_load(workdir, name):
    runs = expand_runs(load_scenario(ROOT / "scenarios" / name, fmu_dir=workdir / "fmus"))
    assert runs and len({r.run_id for r in runs}) == len(runs)


def test_csv_example_scenario_loads(workdir):
    runs = expand_runs(load_scenario(ROOT / "scenarios" / "csv_trajectory.toml",
                                     fmu_dir=workdir / "fmus"))
    assert len(runs) == 6
    assert runs[0].references[0].params["times"][-1] == 3.0


# ------------------------------------------------------------------------------------------
# checks against model descriptions

PLANT_VARS = {"u1": ("input", "Real"), "u2": ("input", "Real"), "y1": ("output", "Real"),
              "y2": ("output", "Real"), "phi0": ("parameter", "Real"), "Kp1": ("parameter", "Real"),
              "input_mode": ("parameter", "Integer")}
CONTROLLER_VARS = {"r1": ("input", "Real"), "r2": ("input", "Real"), "y1": ("input", "Real"),
                   "y2": ("input", "Real"), "u1": ("output", "Real"), "u2": ("output", "Real")}


def _describe(path):
    return PLANT_VARS if Path(path).stem == "DiamondRobot" else CONTROLLER_VARS


def test_model_description_check_passes_on_a_good_scenario(workdir):
    calls = []

    def describe(path):
        calls.append(path)
        return _describe(path)

    check_against_model_descriptions(expand_runs(_load(workdir, BASE)), describe)
    assert len(calls) == len(set(calls)) == 3  # once per FMU file


@pytest.mark.parametrize("old, new, field, message", [
    ("Kp1 = 32.32 }", "Kp9 = 32.32 }", "fmus.plant.parameters.Kp9",
     r"instance 'plant' \(FMU 'DiamondRobot.fmu', run '.*'\) has no variable 'Kp9' \(did you mean 'Kp1'\?\)"),
    ('"plant.Kp1" = [30.0, 32.32]', '"plant.Kq1" = [30.0, 32.32]', 'sweep."plant.Kq1"',
     r"has no variable 'Kq1'"),
    ('from = "controller.u1"', 'from = "controller.r2"', "connections[0].from",
     r"variable 'r2' has causality 'input'; expected output"),
    ('to = "controller.y1"', 'to = "plant.y2"', "connections[1].to",
     r"variable 'y2' has causality 'output'; expected input"),
    ('"controller.r1" = { kind', '"controller.u2" = { kind', 'references.step_phi."controller.u2"',
     r"causality 'output'; expected input"),
    ('record = ["plant.y1", "controller.u1"]', 'record = ["plant.y1", "controller.u7"]',
     "simulation.record[1]", r"has no variable 'u7'.*; its variables are r1, r2, u1, u2, y1, y2$"),
    ("phi0 = 1.5,", "phi0 = 1.5, input_mode = 0.5,", "fmus.plant.parameters.input_mode",
     r"parameter 'input_mode' is of type Integer; got 0.5 \(float\)"),
    ("phi0 = 1.5,", 'phi0 = "high",', "fmus.plant.parameters.phi0",
     r"parameter 'phi0' is of type Real; got 'high' \(str\)"),
])
def test_model_description_problems_name_the_field(workdir, old, new, field, message):
    path = workdir / "s.toml"
    runs = expand_runs(_load(workdir, _mutate(old, new)))
    with pytest.raises(ScenarioError) as info:
        check_against_model_descriptions(runs, _describe, scenario_file=path)
    text = str(info.value)
    assert f"field '{field}'" in text and re.search(message, text), text
    assert "line " in text  # found in the file


# ------------------------------------------------------------------------------------------
# documentation


def test_docs_print_the_schema():
    docs = (ROOT / "docs" / "scenarios.md").read_text(encoding="utf-8")
    assert schema_markdown() in docs, "docs/scenarios.md is out of date: paste schema_markdown()"
    for item in SCHEMA:
        assert f"`{item.path}`" in docs


def test_parse_scenario_from_text(workdir):
    scenario = parse_scenario(BASE, workdir / "virtual.toml", fmu_dir=workdir / "fmus")
    assert scenario.name == "base" and len(scenario.axes) == 4


def test_swept_controller_slot_needs_no_own_file(workdir):
    """The controller axis replaces the slot's FMU in every run, so only the axis' files count."""
    (workdir / "fmus" / "MuPaper.fmu").unlink()
    text = _mutate('[fmus.controller]\nfmu = "Hinf"', '[fmus.controller]\nfmu = "MuPaper"')
    runs = expand_runs(_load(workdir, text))
    assert {Path(f.path).stem for r in runs for f in r.fmus if f.name == "controller"} == {"Hinf", "PID"}


def test_monte_carlo_plant_axis(workdir):
    text = _mutate('"plant.Kp1" = [30.0, 32.32]', 'plant = ["nominal", "monte_carlo:3:7"]')
    runs = expand_runs(_load(workdir, text))
    drawn = variants.monte_carlo_variants(3, 7)
    assert len(runs) == 2 * 4 * 3 * 2
    assert [r.labels["plant"] for r in runs[:4 * 6:6]] == ["nominal"] + [name for name, _ in drawn]
    run = next(r for r in runs if r.labels["plant"] == drawn[1][0])
    plant = next(f for f in run.fmus if f.name == "plant")
    assert {k: plant.parameters[k] for k in drawn[1][1]} == drawn[1][1]


# ------------------------------------------------------------------------------------------
# end to end with real FMUs: scenario -> master -> metrics -> plots


@pytest.fixture(scope="module")
def built_fmus(tmp_path_factory):
    """DiamondRobot.fmu and a PID.fmu (a hand-set PID spec) built into one folder."""
    from controller_fmu.fmu_build import build_controller_fmu
    from controller_fmu.spec import write_spec
    from plant_fmu.build import build_plant_fmu

    folder = tmp_path_factory.mktemp("fmus")
    gains = {"kp": 1.5, "ki": 3.0, "kd": 0.05, "tf": 0.01}
    spec = write_spec(folder / "PID.json", "PID", "pid", {"phi": gains, "gamma": gains},
                      "hand-set PID for the scenario end-to-end test", "test")
    build_controller_fmu(spec, folder)
    build_plant_fmu(folder)
    return folder


@pytest.mark.slow
def test_paper_scenario_end_to_end_on_real_fmus(built_fmus, tmp_path):
    """A slice of paper.toml (PID, nominal, +-1.5 rad, both steps, 1 s) through the real master:
    names and causalities check against the FMUs, the metrics see the physics (the nominal IDC
    decouples the channels; the plant's own tip outputs match the metrics' tip kinematics)."""
    from orchestrator.cosim.master import run_safely
    from orchestrator.results.metrics import compute_metrics, tip_positions
    from orchestrator.results.plots import plot_sweep
    from orchestrator.sweep.pipeline import prepare

    text = (ROOT / "scenarios" / "paper.toml").read_text()
    text = re.sub(r"(?m)^controller = \[.*\]$", 'controller = ["PID"]', text)
    text = re.sub(r"(?m)^plant = .*$", 'plant = ["nominal"]', text)
    text = re.sub(r"(?m)^saturation = \[.*\].*$", "saturation = [1.5]", text)
    text = text.replace("stop_time = 3.0", "stop_time = 1.0")
    assert '"plant.u1", "plant.u2",' in text
    text = text.replace('"plant.u1", "plant.u2",', '"plant.u1", "plant.u2", "plant.tip_x", '
                                                  '"plant.tip_y", "plant.tip_z",')
    path = tmp_path / "slice.toml"
    path.write_text(text)
    prepared = prepare(path, built_fmus)  # load + check_against_model_descriptions
    runs = list(prepared.runs)
    assert [r.run_id for r in runs] == ["PID__nominal__sat1.5__step_phi", "PID__nominal__sat1.5__step_gamma"]
    results = [run_safely(run) for run in runs]
    assert [r.status for r in results] == ["ok", "ok"], [r.error for r in results]
    table = compute_metrics(results, runs)
    rows = {(row["reference"], row["channel"]): row for row in table.rows}
    for stepped, other in (("phi", "gamma"), ("gamma", "phi")):
        moved, still = rows[(f"step_{stepped}", stepped)], rows[(f"step_{stepped}", other)]
        assert moved["iae"] > 0 and math.isnan(still["overshoot_pct"])
        assert still["iae"] < 1e-6 * moved["iae"]  # nominal IDC + PD: decoupled channels
    for result in results:
        s = result.signals
        np.testing.assert_allclose(
            tip_positions(s["plant.phi"], s["plant.gamma"], _depth()),
            np.stack([s["plant.tip_x"], s["plant.tip_y"], s["plant.tip_z"]], axis=-1),
            rtol=0, atol=1e-12)
        assert np.max(np.abs(s["plant.u1"])) <= 1.5 and np.max(np.abs(s["plant.u2"])) <= 1.5
    paths = plot_sweep(results, runs, tmp_path / "plots", metrics=table)
    assert sorted(p.name for p in paths) == sorted(
        f"step_PID_{ch}_sat1.5.{ext}" for ch in ("phi", "gamma") for ext in ("png", "pdf"))


def _depth():
    from plant_fmu.runtime.robot import PlantConfig

    return PlantConfig().insertion_depth
