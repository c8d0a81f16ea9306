"""libcosim and ecos (`orchestrator.interop.engines`) against our Jacobi master on the same closed loop.

The system both engines run is `orchestrator.interop.ssp.as_components(run)`: the robot (DiamondRobot.fmu
at the paper's operating point) or a fixture plant, a controller,
a two-channel Saturation.fmu on the command and a Reference.fmu per step reference. Our master runs
the same system with ``algorithm = "jacobi"``; every recorded value must agree within 1e-9 at every
communication point (libcosim's integer-nanosecond time hands the FMUs step sizes that differ from
h in the last bits, hence not bit-exact).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from interop_fmus import DESIGNS, build_interop_fmus, closed_loop_run

from orchestrator.cosim.master import simulate
from orchestrator.interop.ssp import as_components
from orchestrator.interop.ssp_export import export_ssp

pytestmark = pytest.mark.interop

PAPER_RECORD = (("plant", "y1"), ("plant", "y2"), ("plant", "u1"), ("plant", "u2"),
                ("controller", "r1"), ("controller", "r2"), ("controller", "u1"), ("controller", "u2"))


def _engine(name):
    if name == "libcosim":
        from orchestrator.interop.engines.libcosim import simulate_libcosim
        return simulate_libcosim
    from orchestrator.interop.engines.ecos import simulate_ecos
    return simulate_ecos


def _controllers():
    params = [pytest.param("MuPaper", id="MuPaper"), pytest.param("pi", id="PI-fixture")]
    for name in ("Hinf", "MuFull", "MuReduced", "PID"):
        reason = f"no committed design {DESIGNS / (name + '.json')} to build {name}.fmu from"
        params.append(pytest.param(name, id=name, marks=pytest.mark.skipif(
            not (DESIGNS / f"{name}.json").is_file(), reason=reason)))
    return params


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return build_interop_fmus(tmp_path_factory.mktemp("engine_fmus"))


def _feedthrough_outputs(run) -> set[str]:
    """``instance.output`` of every output whose model description lists an input it depends on
    directly (or lists no dependencies at all, which FMI reads as "depends on every input")."""
    from fmpy import read_model_description

    names = set()
    for fmu in run.fmus:
        description = read_model_description(fmu.path)
        for unknown in description.outputs:
            dependencies = unknown.dependencies
            if dependencies is None or any(v.causality == "input" for v in dependencies):
                names.add(f"{fmu.name}.{unknown.variable.name}")
    return names


def _assert_close(ours, theirs, keys, tolerance=1e-9):
    assert np.array_equal(ours.time, theirs.time)
    worst = {k: float(np.max(np.abs(ours.signals[k] - theirs.signals[k]))) for k in keys}
    assert max(worst.values()) <= tolerance, worst


@pytest.mark.parametrize("engine", ["libcosim", "ecos"])
@pytest.mark.parametrize("controller", _controllers())
def test_engine_equals_our_jacobi_master(fmus, engine, controller):
    run = closed_loop_run(fmus, controller, plant="robot", stop_time=1.0, record=PAPER_RECORD)
    system = as_components(run, fmus["Saturation"], fmus["Reference"])
    ours = simulate(system)
    theirs = _engine(engine)(run, saturation_fmu=fmus["Saturation"], reference_fmu=fmus["Reference"])
    assert list(theirs.signals) == [f"{i}.{v}" for i, v in PAPER_RECORD]
    # ecos reads outputs after the transfer: a direct-feedthrough output (the PID's u) already
    # answers the new inputs there (see test_ecos_reads_feedthrough_outputs_after_the_transfer)
    skipped = _feedthrough_outputs(system) if engine == "ecos" else set()
    _assert_close(ours, theirs, [k for k in theirs.signals if k not in skipped])
    assert {"plant.y1", "plant.y2", "plant.u1", "plant.u2"} <= set(theirs.signals) - skipped
    # a loop that does something: both references switched, the plant answered
    assert theirs.signals["controller.r1"][-1] == 0.1 and theirs.signals["controller.r2"][-1] == -0.05
    assert np.max(np.abs(theirs.signals["plant.y1"])) > 1e-3


@pytest.mark.parametrize("engine", ["libcosim", "ecos"])
def test_engine_runs_the_exported_file(fmus, tmp_path, engine):
    run = closed_loop_run(fmus, "MuPaper", plant="robot", stop_time=0.5)
    path = export_ssp(run, tmp_path / "loop.ssp", saturation_fmu=fmus["Saturation"],
                      reference_fmu=fmus["Reference"])
    ours = simulate(as_components(run, fmus["Saturation"], fmus["Reference"]))
    theirs = _engine(engine)(path)
    keys = [k for k in ours.signals if not k.startswith("sat_")]
    assert sorted(theirs.signals) == sorted(ours.signals)
    _assert_close(ours, theirs, keys)


def test_libcosim_records_every_output_as_our_master(fmus):
    from orchestrator.interop.engines.libcosim import simulate_libcosim

    run = closed_loop_run(fmus, "pi", stop_time=0.5, limit=0.3)
    ours = simulate(as_components(run, fmus["Saturation"], fmus["Reference"]))
    theirs = simulate_libcosim(run, saturation_fmu=fmus["Saturation"], reference_fmu=fmus["Reference"])
    assert sorted(theirs.signals) == sorted(ours.signals)
    _assert_close(ours, theirs, ours.signals)


def test_ecos_reads_feedthrough_outputs_after_the_transfer(fmus):
    """ecos's post-step listener runs after the connections are transferred, so the Saturation's
    direct-feedthrough output it reads at t_k is already clamp(u(t_k)): our master's value at t_{k+1}."""
    from orchestrator.interop.engines.ecos import simulate_ecos

    run = closed_loop_run(fmus, "pi", stop_time=0.5, limit=0.3)
    ours = simulate(as_components(run, fmus["Saturation"], fmus["Reference"]))
    theirs = simulate_ecos(run, saturation_fmu=fmus["Saturation"], reference_fmu=fmus["Reference"])
    _assert_close(ours, theirs, [k for k in ours.signals if not k.startswith("sat_")], tolerance=0.0)
    for channel in ("out1", "out2"):
        key = f"sat_controller_plant.{channel}"
        assert np.array_equal(theirs.signals[key][:-1], ours.signals[key][1:])
        assert not np.array_equal(theirs.signals[key], ours.signals[key])


@pytest.mark.parametrize("engine", ["libcosim", "ecos"])
@pytest.mark.parametrize("change, message", [
    (lambda run: replace(run, fmus=(replace(run.fmus[0], path="/nonexistent/Robot.fmu"), run.fmus[1])),
     r"{engine}: FMU instance 'plant': .*Robot\.fmu"),
    (lambda run: replace(run, fmus=(replace(run.fmus[0], parameters={"mass": 2.0}), run.fmus[1])),
     r"{engine}: FMU instance 'plant' \(EcsFixturePlant\) has no variable 'mass' to set"),
    (lambda run: replace(run, record=(("plant", "torque"),)),
     r"{engine}: recorded variable 'plant\.torque': FMU instance 'plant' \(EcsFixturePlant\) has no variable "
     r"'torque'"),
], ids=["missing FMU", "unknown parameter", "unknown recorded variable"])
def test_engine_errors_name_the_instance_and_variable(fmus, engine, change, message):
    from orchestrator.interop.engines.common import EngineError

    run = change(closed_loop_run(fmus, "pi", stop_time=0.01))
    with pytest.raises(EngineError, match=message.format(engine=engine)):
        _engine(engine)(run, saturation_fmu=fmus["Saturation"], reference_fmu=fmus["Reference"])


def test_libcosim_refuses_a_step_off_the_nanosecond_grid(fmus):
    from orchestrator.interop.engines.common import EngineError
    from orchestrator.interop.engines.libcosim import simulate_libcosim

    run = replace(closed_loop_run(fmus, "pi", stop_time=0.01), step_size=1e-3 / 3, stop_time=1e-3)
    with pytest.raises(EngineError, match=r"libcosim: step size 0\.000333\d+ s is not a whole number of nanoseconds"):
        simulate_libcosim(run, saturation_fmu=fmus["Saturation"], reference_fmu=fmus["Reference"])


def test_ecos_program_without_python_runs_the_exported_file(fmus, tmp_path):
    """The ``ecos`` program is a C++ host with no Python loaded and a bare environment: our FMUs load
    only because their binaries declare libpython. Its CSV has 6 decimals, hence the tolerance."""
    from orchestrator.interop.engines.ecos import simulate_ecos_cli

    run = closed_loop_run(fmus, "MuPaper", plant="robot", stop_time=0.3)
    record = [("plant", "y1"), ("plant", "y2"), ("plant", "tau1"), ("controller", "u1"), ("controller", "u2")]
    path = export_ssp(run, tmp_path / "loop.ssp", saturation_fmu=fmus["Saturation"],
                      reference_fmu=fmus["Reference"])
    ours = simulate(replace(as_components(run, fmus["Saturation"], fmus["Reference"]), record=tuple(record)))
    theirs = simulate_ecos_cli(path, record)
    _assert_close(ours, theirs, ours.signals, tolerance=5e-7 + 1e-12)
    assert np.max(np.abs(theirs.signals["controller.u1"])) > 0.05


@pytest.fixture(scope="module")
def failing_plant(tmp_path_factory):
    from toy_fmus import build_toy_plant

    return build_toy_plant(tmp_path_factory.mktemp("failing"), "Interop")


def _toy_run(plant, parameters, stop_time=0.02):
    from orchestrator.cosim.config import FmuInstance, RunConfig

    return RunConfig(run_id="toy", fmus=(FmuInstance("plant", str(plant), parameters),), connections=(),
                     references=(), start_time=0.0, stop_time=stop_time, step_size=1e-3)


@pytest.mark.parametrize("engine", ["libcosim", "ecos"])
def test_engine_reports_a_non_finite_value_naming_variable_and_time(failing_plant, engine):
    from orchestrator.interop.engines.common import EngineError

    with pytest.raises(EngineError, match=rf"{engine}: plant\.y = nan at t = 0\.00[56] s \(non-finite value\)"):
        _engine(engine)(_toy_run(failing_plant, {"nan_time": 0.005}), isolated=True)


def test_libcosim_names_the_instance_whose_step_failed(failing_plant):
    """Isolated: a pythonfmu FMU failing inside libcosim can corrupt the heap at teardown (it killed a
    CI test worker), so the failing runs of this file go to a child process, as the product's do."""
    from orchestrator.interop.engines.common import EngineError
    from orchestrator.interop.engines.libcosim import simulate_libcosim

    with pytest.raises(EngineError, match=r"libcosim: the simulation failed at t = 0\.005 s: .*plant: Model error"):
        simulate_libcosim(_toy_run(failing_plant, {"fail_time": 0.005}), isolated=True)


def test_ecos_crash_on_a_fatal_fmu_becomes_an_error_when_isolated(failing_plant):
    """ecos 0.7.2 dies with SIGSEGV when an FMU's doStep returns fmi2Fatal; isolated, we report it."""
    from orchestrator.interop.engines.common import EngineError
    from orchestrator.interop.engines.ecos import simulate_ecos

    with pytest.raises(EngineError, match=r"ecos: the engine process died \(SIGSEGV\)"):
        simulate_ecos(_toy_run(failing_plant, {"fail_time": 0.005}), isolated=True)


def test_isolated_run_returns_the_same_result(fmus):
    from orchestrator.interop.engines.libcosim import simulate_libcosim

    run = closed_loop_run(fmus, "pi", stop_time=0.1)
    here = simulate_libcosim(run, saturation_fmu=fmus["Saturation"], reference_fmu=fmus["Reference"])
    there = simulate_libcosim(run, saturation_fmu=fmus["Saturation"], reference_fmu=fmus["Reference"],
                              isolated=True)
    assert sorted(here.signals) == sorted(there.signals)
    assert all(np.array_equal(here.signals[k], there.signals[k]) for k in here.signals)
