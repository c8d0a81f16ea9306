"""fmibuild: clean archives, unique runtime names, libpython, atomic writes, a Python-free host.

Uses the fixture slave in tests/fixtures (an exact integrator y = gain·∫u dt + OFFSET), so it does
not depend on the robot or the controllers.
"""
from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmu_harness import ECOS_CSV_RESOLUTION, FmuRunner, ecos_binary, instantiate, run_ecos, run_fmpy

from fmibuild import FmuBuildError, FmuSource, build_fmu, check_fmu, our_rules, unique_package_name
from fmibuild.libpython import libpython_soname, needed_libraries

FIXTURES = Path(__file__).resolve().parent / "fixtures"


def _source(model_package: Path = FIXTURES / "fixture_model", name: str = "Fix", gain: float = 2.0,
            json_name: str | None = None) -> FmuSource:
    return FmuSource(
        model_name=name,
        slave_script=FIXTURES / "fixture_slave.py",
        slave_class="FixtureIntegrator",
        model_package=model_package,
        resource_files={"fixture.json": json.dumps({"name": json_name or name, "gain": gain}).encode()},
        documentation_html="<p>fixture integrator</p>",
    )


def _model_with_offset(tmp: Path, offset: float) -> Path:
    """A copy of the fixture model whose code constant OFFSET differs (a "new build" of the code)."""
    target = tmp / f"model_offset_{offset:g}"
    shutil.copytree(FIXTURES / "fixture_model", target)
    code = (target / "integrator.py").read_text().replace("OFFSET = 0.0", f"OFFSET = {offset!r}")
    (target / "integrator.py").write_text(code)
    return target


@pytest.fixture(scope="session")
def fixture_fmus(tmp_path_factory) -> dict[str, Path]:
    """Fix (gain 2, OFFSET 0), Fix3 (same script, gain 3) and Fix in a new build (OFFSET 5)."""
    root = tmp_path_factory.mktemp("fixture_fmus")
    return {
        "old": build_fmu(_source(), root / "old"),
        "data": build_fmu(_source(name="Fix3", gain=3.0), root / "data"),
        "new": build_fmu(_source(_model_with_offset(root, 5.0)), root / "new"),
    }


def test_built_fixture_has_no_problem(fixture_fmus):
    for path in fixture_fmus.values():
        assert check_fmu(path) == []


def test_unique_names_follow_code_and_data(fixture_fmus, tmp_path):
    modules = {key: zipfile.ZipFile(p).read("resources/slavemodule.txt").decode()
               for key, p in fixture_fmus.items()}
    assert len(set(modules.values())) == 3
    for _key, module in modules.items():
        assert module.startswith("eyecosim_Fix")
        assert module.endswith("_slave")
    # Identical content gives the identical name (a rebuild does not change what is imported).
    assert unique_package_name(_source()) == unique_package_name(_source())
    assert modules["old"] == unique_package_name(_source()) + "_slave"


def test_fmus_in_one_process_run_their_own_code_and_data(fixture_fmus):
    """y(t) = gain·u·t + OFFSET for each FMU, all loaded together; modules come from each archive."""
    u, h, steps = 1.5, 0.01, 20
    expected = {"old": (2.0, 0.0), "data": (3.0, 0.0), "new": (2.0, 5.0)}
    runners = {key: FmuRunner(path, instance_name=key) for key, path in fixture_fmus.items()}
    try:
        for runner in runners.values():
            runner.set("u", u)
        for k in range(steps):
            for runner in runners.values():
                runner.slave.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
        for key, runner in runners.items():
            gain, offset = expected[key]
            (y,) = runner.real(["y"])
            assert y == pytest.approx(gain * u * steps * h + offset, abs=1e-12)
            package = zipfile.ZipFile(fixture_fmus[key]).read(
                "resources/slavemodule.txt").decode()[: -len("_slave")]
            module = sys.modules[f"{package}.model.integrator"]
            assert Path(module.__file__).resolve().is_relative_to(Path(runner.directory).resolve())
    finally:
        for runner in runners.values():
            runner.close()
    # The host's copy of the fixture model was never imported by the FMUs.
    assert not any(name.startswith("fixture_model") for name in sys.modules)


def test_repeated_instantiation_in_one_process(fixture_fmus):
    """pythonfmu 0.7.0 frees the entry module's dict per instantiation unless fmibuild compensates."""
    for _ in range(4):
        runner = FmuRunner(fixture_fmus["old"])
        runner.set("u", 1.0)
        runner.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.5)
        assert runner.real(["y"]) == [pytest.approx(1.0, abs=1e-15)]
        runner.close()


def test_binary_declares_libpython_and_documentation_says_so(fixture_fmus, tmp_path):
    import pythonfmu

    with zipfile.ZipFile(fixture_fmus["old"]) as archive:
        (tmp_path / "Fix.so").write_bytes(archive.read("binaries/linux64/Fix.so"))
        documentation = archive.read("documentation/index.html").decode()
    assert libpython_soname() in needed_libraries(tmp_path / "Fix.so")
    original = (Path(pythonfmu.__file__).parent / "resources" / "binaries" / "linux64"
                / "libpythonfmu-export.so")
    assert not any(lib.startswith("libpython") for lib in needed_libraries(original))
    assert f"Python {sys.version_info.major}.{sys.version_info.minor}" in documentation
    assert "fixture integrator" in documentation


def test_model_description_is_complete(fixture_fmus):
    from fmpy import read_model_description

    description = read_model_description(str(fixture_fmus["old"]))
    by_name = {v.name: v for v in description.modelVariables}
    assert by_name["gain"].variability == "fixed" and by_name["gain"].initial == "exact"
    assert by_name["y"].unit == "rad" and by_name["u"].unit == "rad/s"
    assert by_name["gain"].min == "0"
    assert {u.name for u in description.unitDefinitions} == {"1", "rad", "rad/s"}
    assert [o.variable.name for o in description.outputs] == ["y", "last_error"]
    assert all(o.dependencies == [] for o in description.outputs)
    assert description.generationTool == "eyecosim fmibuild"
    assert description.defaultExperiment.stepSize == "0.01"


def test_our_rules_catch_a_plain_pythonfmu_archive(tmp_path):
    """A stock pythonfmu build breaks our rules (no units, no dependencies, no libpython)."""
    from pythonfmu.builder import FmuBuilder

    script = tmp_path / "plain_slave.py"
    script.write_text(
        "from pythonfmu import Fmi2Slave, Real, Fmi2Causality, Fmi2Variability\n"
        "class Plain(Fmi2Slave):\n"
        "    def __init__(self, **kw):\n"
        "        super().__init__(**kw)\n"
        "        self.y = 0.0\n"
        "        self.register_variable(Real('y', causality=Fmi2Causality.output,\n"
        "                               variability=Fmi2Variability.continuous))\n"
        "    def do_step(self, t, h):\n"
        "        return True\n")
    path = FmuBuilder.build_FMU(script, dest=tmp_path / "out")
    sys.modules.pop("plain_slave", None)
    problems = our_rules(path)
    for fragment in ("'y': no unit", "'y': no description", "'y': no dependencies",
                     "does not declare libpython", "no documentation/index.html",
                     "is not eyecosim_Plain"):
        assert any(fragment in p for p in problems), (fragment, problems)


@pytest.mark.parametrize("change, message", [
    ({"model_name": "2bad"}, r"FMU model name '2bad' is not a valid identifier"),
    ({"slave_script": FIXTURES / "missing.py"}, r"FMU 'Fix': slave script .*missing.py does not exist"),
    ({"model_files": ("*.nothing",)}, r"FMU 'Fix': pattern '\*.nothing' matches no file"),
    ({"resource_files": {"sub/x.json": b"{}"}}, r"FMU 'Fix': resource file name 'sub/x.json'"),
    ({"slave_class": "Missing"}, r"FMU 'Fix': pythonfmu build failed: ImportError"),
])
def test_bad_sources_are_rejected_naming_the_fmu(change, message, tmp_path):
    import dataclasses

    source = dataclasses.replace(_source(), **change)
    with pytest.raises(FmuBuildError, match=message):
        build_fmu(source, tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_model_name_mismatch_is_rejected_and_old_archive_kept(tmp_path, fixture_fmus):
    """The slave reports modelName 'Other': nothing replaces the existing Fix.fmu."""
    shutil.copy2(fixture_fmus["old"], tmp_path / "Fix.fmu")
    before = (tmp_path / "Fix.fmu").read_bytes()
    with pytest.raises(FmuBuildError, match=r"FMU 'Fix': the slave class FixtureIntegrator reports "
                                            r"modelName 'Other'.*expected 'Fix'"):
        build_fmu(_source(json_name="Other"), tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["Fix.fmu"]
    assert (tmp_path / "Fix.fmu").read_bytes() == before


def test_failing_slave_init_fails_the_build(tmp_path):
    """A slave that raises while pythonfmu instantiates it at build time (gain read as text)."""
    source = _source()
    source = FmuSource(**{**source.__dict__, "resource_files": {"fixture.json": b"{}"}})
    with pytest.raises(FmuBuildError, match=r"FMU 'Fix': pythonfmu build failed: KeyError"):
        build_fmu(source, tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_bad_parameter_fails_initialization_with_message(fixture_fmus):
    """pythonfmu maps the slave's exception to fmi2Fatal; the message stays in `last_error`."""
    from fmpy.fmi1 import FMICallException

    slave, refs, _, directory = instantiate(fixture_fmus["old"])
    try:
        slave.setupExperiment(startTime=0.0)
        slave.setReal([refs["gain"]], [-1.0])
        slave.enterInitializationMode()
        with pytest.raises(FMICallException, match="fmi2ExitInitializationMode"):
            slave.exitInitializationMode()
        (message,) = slave.getString([refs["last_error"]])
        assert b"parameter 'gain' = -1.0; expected > 0" in message
    finally:
        slave.freeInstance()
        shutil.rmtree(directory, ignore_errors=True)


def test_steps_after_a_failed_initialization_are_refused(fixture_fmus):
    """A host that ignores the failed fmi2ExitInitializationMode (ecos does) gets fmi2Discard."""
    from fmpy.fmi1 import FMICallException

    slave, refs, _, directory = instantiate(fixture_fmus["old"])
    try:
        slave.setReal([refs["gain"]], [-3.0])
        slave.enterInitializationMode()
        with pytest.raises(FMICallException):
            slave.exitInitializationMode()
        with pytest.raises(FMICallException) as refused:
            slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.1)
        assert refused.value.status == 2
        (message,) = slave.getString([refs["last_error"]])
        assert b"parameter 'gain' = -3.0" in message
    finally:
        slave.freeInstance()
        shutil.rmtree(directory, ignore_errors=True)


@pytest.mark.slow
@pytest.mark.interop
def test_ecos_shows_the_initialization_error(tmp_path):
    """In the Python-free host the message of a failed initialization is in the CSV's last_error."""
    fmu = build_fmu(_source(name="Bad", gain=-1.0), tmp_path / "fmu")
    work = tmp_path / "run"
    work.mkdir()
    shutil.copy2(fmu, work / "Bad.fmu")
    result = subprocess.run(["env", "-i", str(ecos_binary(work)), "simulate", "--path", "Bad.fmu",
                             "--stopTime", "0.02", "--stepSize", "0.001"], cwd=work,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    with open(work / "Bad.csv", newline="") as handle:
        rows = list(csv.reader(handle, skipinitialspace=True))
    column = rows[0].index("instance::last_error[STR]")
    assert all("parameter 'gain' = -1.0; expected > 0" in row[column] for row in rows[1:])
    y = rows[0].index("instance::y[REAL]")
    assert {row[y] for row in rows[1:]} == {"0.000000"}  # refused steps: the state never moved


@pytest.mark.slow
def test_many_failed_initializations_keep_the_process_sound(fixture_fmus):
    """pythonfmu releases the slave class, instance and log queue twice after an exception; the
    slave base compensates, so after many failures (and a full GC) the FMU still works."""
    import gc

    from fmpy.fmi1 import FMICallException

    for _ in range(12):
        slave, refs, _, directory = instantiate(fixture_fmus["data"])
        slave.setReal([refs["gain"]], [0.0])
        slave.enterInitializationMode()
        with pytest.raises(FMICallException):
            slave.exitInitializationMode()
        slave.freeInstance()
        shutil.rmtree(directory, ignore_errors=True)
        gc.collect()
    runner = FmuRunner(fixture_fmus["data"])
    runner.set("u", 2.0)
    runner.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.25)
    assert runner.real(["y"]) == [pytest.approx(1.5, abs=1e-15)]
    runner.close()


@pytest.mark.slow
@pytest.mark.interop
def test_ecos_runs_the_fixture_without_python(fixture_fmus, tmp_path):
    """`env -i ecos simulate`: a host process with no Python; its CSV equals FMPy's run."""
    actions = [(0.0, "u", 1.0), (0.25, "u", -2.0)]
    ecos = run_ecos(fixture_fmus["new"], tmp_path, 0.5, 0.001, actions)
    fmpy = run_fmpy(fixture_fmus["new"], 0.5, 0.001, actions)
    assert ecos["time"].shape == fmpy["time"].shape == (500,)
    np.testing.assert_allclose(ecos["time"], fmpy["time"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(ecos["y"], fmpy["y"], rtol=0, atol=ECOS_CSV_RESOLUTION)
    # and the physics: y = OFFSET + gain·∫u dt, with u = 1 then −2 from t = 0.25
    t = fmpy["time"]
    exact = 5.0 + 2.0 * np.where(t <= 0.25, t, 0.25 - 2.0 * (t - 0.25))
    np.testing.assert_allclose(fmpy["y"], exact, rtol=0, atol=1e-12)
