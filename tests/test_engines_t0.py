"""libcosim and ecos against our Jacobi master from t = 0 (issue 20 item 8).

A step at t = 0 is seen by the initialization exchange: r(t0) must reach the plant through every
direct-feedthrough component in between (Reference.fmu -> controller -> Saturation.fmu -> robot), as it
does in both engines, so the robot moves in the first step. The comparison bound is test_engines.py's
1e-9: libcosim's integer-nanosecond time hands the FMUs step sizes that differ from h in the last bits.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from interop_fmus import DESIGNS, build_interop_fmus, closed_loop_run

from orchestrator.cosim.config import Connection, FmuInstance, ReferenceConfig, RunConfig
from orchestrator.cosim.master import simulate
from orchestrator.interop.ssp import as_components
from orchestrator.interop.ssp_export import export_ssp

pytestmark = pytest.mark.interop
ROOT = __import__("pathlib").Path(__file__).resolve().parent.parent
RECORD = (("plant", "y1"), ("plant", "y2"), ("plant", "u1"), ("plant", "u2"), ("controller", "u1"))


def _engine(name):
    if name == "libcosim":
        from orchestrator.interop.engines.libcosim import simulate_libcosim
        return simulate_libcosim
    from orchestrator.interop.engines.ecos import simulate_ecos
    return simulate_ecos


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return build_interop_fmus(tmp_path_factory.mktemp("engine_t0_fmus"))


def _close(ours, theirs, keys, tolerance=1e-9):
    assert np.array_equal(ours.time, theirs.time)
    worst = {k: float(np.max(np.abs(ours.signals[k] - theirs.signals[k]))) for k in keys}
    assert max(worst.values()) <= tolerance, worst


def _steps_at_t0(run: RunConfig) -> RunConfig:
    return replace(run, references=tuple(replace(r, params={**r.params, "time": 0.0}) for r in run.references))


@pytest.mark.parametrize("engine", ["libcosim", "ecos"])
@pytest.mark.parametrize("controller, plant", [
    ("MuPaper", "robot"), ("pi", "plant"),
    pytest.param("MuReduced", "robot", marks=pytest.mark.skipif(
        not (DESIGNS / "MuReduced.json").is_file(), reason="no designs/paper/MuReduced.json (eyecosim build)"))])
def test_a_step_at_t0_moves_the_plant_in_the_first_step_in_every_engine(fmus, engine, controller, plant):
    run = _steps_at_t0(closed_loop_run(fmus, controller, plant=plant, stop_time=0.1, record=RECORD))
    system = as_components(run, fmus["Saturation"], fmus["Reference"])
    ours = simulate(system)
    theirs = _engine(engine)(run, saturation_fmu=fmus["Saturation"], reference_fmu=fmus["Reference"])
    # ecos reads a direct-feedthrough output after the transfer (test_engines.py): the controller's u
    keys = [k for k in theirs.signals if not (engine == "ecos" and k.startswith("controller."))]
    _close(ours, theirs, keys)
    if controller == "MuReduced":  # (MuPaper and the PI fixture answer their inputs only in a step: u(0) = 0)
        assert ours.signals["plant.u1"][0] != 0.0  # the initialization handed r(0) through the chain
        assert ours.signals["plant.y1"][1] != ours.signals["plant.y1"][0]  # and the plant moved at t = h


def _saturation_chain(fmus, n: int) -> RunConfig:
    """Reference.fmu -> Saturation.fmu x n -> fixture plant (channel 1), listed from the plant back."""
    sats = [f"s{i}" for i in range(n)]
    instances = [FmuInstance(name, str(fmus["Saturation"]), {"lower1": -0.5 + 0.05 * i, "upper1": 0.5 - 0.05 * i})
                 for i, name in enumerate(sats)]
    instances.append(FmuInstance("plant", str(fmus["plant"]), {"a1": 3.0, "b2": 2.0}))
    connections = [Connection((a, "out1"), (b, "in1")) for a, b in zip(sats, sats[1:], strict=False)]
    connections.append(Connection((sats[-1], "out1"), ("plant", "u1")))
    run = RunConfig(run_id="chain", fmus=tuple(instances), connections=tuple(connections),
                    references=(ReferenceConfig((sats[0], "in1"), "step", {"amplitude": 0.7, "time": 0.0}),),
                    start_time=0.0, stop_time=0.05, step_size=0.001, algorithm="jacobi",
                    record=(("plant", "y1"), ("plant", "u1")))
    system = as_components(run, fmus["Saturation"], fmus["Reference"])
    return replace(system, order=tuple(reversed(system.order)))


@pytest.mark.parametrize("engine", ["libcosim", "ecos"])
@pytest.mark.parametrize("n", [3, 5])
def test_a_chain_of_components_in_reverse_order_equals_the_engines(fmus, engine, n):
    system = _saturation_chain(fmus, n)
    ours = simulate(system)
    theirs = _engine(engine)(system)
    _close(ours, theirs, ["plant.y1", "plant.u1"])
    assert ours.signals["plant.u1"][0] == 0.5 - 0.05 * (n - 1)  # the tightest clamp, already at t0


def test_the_exported_paper_scenario_runs_in_libcosim_with_our_component_numbers(fmus, tmp_path):
    from orchestrator.interop.engines.libcosim import simulate_libcosim
    from orchestrator.scenario.expand import expand_runs
    from orchestrator.scenario.parse import load_scenario

    runs = expand_runs(load_scenario(ROOT / "scenarios" / "paper.toml", check_files=False))
    run = next(r for r in runs if r.labels.get("saturation", "") not in ("", "none"))
    assert any(ref.params.get("time") == 0.0 for ref in run.references)  # the paper's step at t = 0
    # a controller with direct feedthrough (MuReduced, when designed) carries r(0) into u(0)
    fmu_of = {"plant": fmus["robot"], "controller": fmus.get("MuReduced", fmus["MuPaper"])}
    run = replace(run, stop_time=0.3, fmus=tuple(replace(f, path=str(fmu_of[f.name])) for f in run.fmus))
    path = export_ssp(run, tmp_path / "paper.ssp", saturation_fmu=fmus["Saturation"],
                      reference_fmu=fmus["Reference"])
    theirs = simulate_libcosim(path)
    ours = simulate(as_components(replace(run, algorithm="jacobi"), fmus["Saturation"], fmus["Reference"]))
    keys = [k for k in theirs.signals if k in ours.signals]
    assert {"plant.y1", "plant.y2", "plant.u1", "plant.u2"} <= set(keys)
    _close(ours, theirs, keys)
