"""The initialization exchange resolves every connection in dependency order (issue 20 item 8).

A chain Reference.fmu -> Saturation.fmu -> Saturation.fmu -> Saturation.fmu -> plant, listed in the
reverse order: each saturation's output answers its input directly (direct feedthrough), so in FMI's
initialization mode the plant's input at t0 is the whole chain applied to r(t0), whatever the order
the instances are listed in. Under Jacobi the plant steps over [t0, t0 + h] on that input, so its output
at t1 is the closed form a x0 + b clamp(r0). Exact in floating point: a clamp is exact, a x0 + b u is the
plant's own one multiply-add sequence (the same operations in the same order), so equality is asserted.
"""
from __future__ import annotations

from dataclasses import replace

import pytest
from toy_fmus import build_toy_plant, have_c_compiler, isolated_fmu_cache

from orchestrator.cosim.config import Connection, FmuInstance, ReferenceConfig, RunConfig
from orchestrator.cosim.master import simulate
from orchestrator.cosim.run_state import dependency_order
from orchestrator.interop.ssp import as_components

_fmu_cache = pytest.fixture(scope="module", autouse=True)(isolated_fmu_cache)
A, B, X0, R0 = 0.9, 0.2, 0.3, 0.7
LIMITS = (0.6, 0.5, 0.45)  # each saturation clamps harder than the one before it: every link matters


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    if not have_c_compiler():
        pytest.skip("Saturation.fmu is compiled with the system C compiler")
    from controller_fmu.fmu_build import build_saturation_fmu
    from orchestrator.reference_fmu.build import build_reference_fmu

    out = tmp_path_factory.mktemp("chain")
    return {"plant": str(build_toy_plant(out, "Chain")), "sat": str(build_saturation_fmu(out)),
            "ref": str(build_reference_fmu(out))}


def chain(fmus, n_sat: int, algorithm: str, step_time: float = 0.0, reverse: bool = True) -> RunConfig:
    """ref -> sat1 -> ... -> sat<n> -> plant (channel 1), listed from the plant back (``reverse``) or
    forward; the reference is a Reference.fmu instance (`as_components`, as an SSP export makes it)."""
    sats = [f"sat{i}" for i in range(1, n_sat + 1)]
    instances = [FmuInstance(name, fmus["sat"], {"lower1": -LIMITS[i % 3], "upper1": LIMITS[i % 3]})
                 for i, name in enumerate(sats)]
    instances.append(FmuInstance("plant", fmus["plant"], {"a": A, "b": B, "x0": X0}))
    sources = [(name, "out1") for name in sats]
    targets = [(name, "in1") for name in sats[1:]] + [("plant", "u")]
    run = RunConfig(
        run_id="chain", fmus=tuple(instances), connections=tuple(Connection(s, t) for s, t in zip(sources, targets, strict=True)),
        references=(ReferenceConfig(("sat1", "in1"), "step", {"amplitude": R0, "time": step_time}),),
        start_time=0.0, stop_time=0.01, step_size=0.001, algorithm=algorithm,
        record=(("plant", "u"), ("plant", "y")))
    system = as_components(run, fmus["sat"], fmus["ref"])
    forward = [name for name in system.order if name.startswith("ref_")] + sats + ["plant"]
    return replace(system, order=tuple(reversed(forward) if reverse else forward))


def _clamped(n_sat: int) -> float:
    value = R0
    for i in range(n_sat):
        value = min(max(value, -LIMITS[i % 3]), LIMITS[i % 3])
    return value


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel", "sampled"])
@pytest.mark.parametrize("n_sat", [1, 3, 4])
@pytest.mark.parametrize("reverse", [True, False], ids=["reverse order", "dependency order"])
def test_initialization_hands_r0_through_the_whole_chain(fmus, algorithm, n_sat, reverse):
    """Jacobi steps on the inputs of the initialization; Gauss-Seidel and sampled, stepping the plant
    first in the reverse order, read the chain's outputs as the initialization left them: with every
    connection resolved all three give the plant clamp(r0) over the first step."""
    result = simulate(chain(fmus, n_sat, algorithm, reverse=reverse))
    u0 = _clamped(n_sat)
    assert result.signals["plant.u"][0] == u0
    assert result.signals["plant.y"][0] == X0
    assert result.signals["plant.y"][1] == A * X0 + B * u0  # the plant moved in the first step


def test_a_step_after_t0_is_not_seen_at_initialization(fmus):
    result = simulate(chain(fmus, 3, "jacobi", step_time=0.005))
    assert result.signals["plant.u"][0] == 0.0 and result.signals["plant.y"][1] == A * X0


def test_dependency_order_follows_feedthrough_and_keeps_the_run_order_elsewhere(fmus, monkeypatch):
    from orchestrator.cosim.run_state import RunState

    seen: list[str] = []
    original = RunState.initial_exchange

    def spy(run):
        seen.extend(inst.name for inst in dependency_order(run.instances))
        original(run)

    monkeypatch.setattr(RunState, "initial_exchange", spy)
    simulate(chain(fmus, 3, "jacobi"))
    # run order plant, sat3, sat2, sat1, ref: each instance follows the one whose direct-feedthrough
    # output drives it; the reference's r answers no input (it is read before the pass), so nothing
    # holds it back and nothing waits for it: it keeps its place (last)
    assert seen == ["sat1", "sat2", "sat3", "plant", "ref_sat1_in1"]
    assert seen.index("sat1") < seen.index("sat2") < seen.index("sat3") < seen.index("plant")
