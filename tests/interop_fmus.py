"""FMUs and runs for the SSP and engine tests (`test_ssp.py`, `test_engines.py`).

* ``robot``: DiamondRobot.fmu (plant_fmu.build), the paper's robot with its IDC + PD inner loop;
* ``plant``: `fixtures/interop/ecs_fixture_plant.py`, two first-order lags with the robot FMU's
  input/output names (u1, u2 -> y1, y2), exact ZOH per step (fast, and a model we can reason about);
* ``pi``: `fixtures/interop/ecs_fixture_controller.py`, two PI controllers (r, y -> u);
* ``MuPaper``: our LTI controller FMU (controller_fmu) with the paper's printed reduced mu
  controllers C_mu1, C_mu2 (Eq. 15-16), the spec written here;
* ``Hinf``, ``MuFull``, ``MuReduced``, ``PID``: built from ``designs/paper/<Name>.json`` when a design was committed;
* ``Saturation``: controller_fmu's Saturation.fmu; ``Reference``: orchestrator.reference_fmu.
"""
from __future__ import annotations

from pathlib import Path

from orchestrator.cosim.config import Connection, FmuInstance, ReferenceConfig, RunConfig, SaturationConfig

__all__ = ["build_interop_fmus", "closed_loop_run", "FIXTURES", "DESIGNS", "ROBOT_PARAMETERS"]

FIXTURES = Path(__file__).resolve().parent / "fixtures" / "interop"
DESIGNS = Path(__file__).resolve().parent.parent / "designs" / "paper"


def _pythonfmu(script: Path, dest: Path) -> Path:
    from pythonfmu.builder import FmuBuilder

    return Path(FmuBuilder.build_FMU(script, dest=dest))


def build_interop_fmus(dest: Path) -> dict[str, Path]:
    """Build every FMU the interop tests use into ``dest``; name -> path."""
    from controller_fmu.fmu_build import build_controller_fmu, build_saturation_fmu
    from controller_fmu.printed import printed_controller
    from controller_fmu.spec import write_spec
    from orchestrator.reference_fmu.build import build_reference_fmu
    from plant_fmu.build import build_plant_fmu

    dest.mkdir(parents=True, exist_ok=True)
    fmus = {
        "robot": build_plant_fmu(dest),
        "plant": _pythonfmu(FIXTURES / "ecs_fixture_plant.py", dest),
        "pi": _pythonfmu(FIXTURES / "ecs_fixture_controller.py", dest),
        "Saturation": build_saturation_fmu(dest),
        "Reference": build_reference_fmu(dest),
    }
    spec = write_spec(dest / "MuPaper.json", "MuPaper", "lti",
                      {"phi": printed_controller("phi"), "gamma": printed_controller("gamma")},
                      method="the paper's printed reduced mu controllers (Eq. 15-16)", preset="paper",
                      created="2026-01-01T00:00:00Z")
    fmus["MuPaper"] = build_controller_fmu(spec, dest)
    for name in ("Hinf", "MuFull", "MuReduced", "PID"):
        if (DESIGNS / f"{name}.json").is_file():
            fmus[name] = build_controller_fmu(DESIGNS / f"{name}.json", dest)
    return fmus


# The paper's operating point (phi0, gamma0) = (90 deg, 50 deg), setpoint mode (IDC + PD inner loop).
ROBOT_PARAMETERS = {"input_mode": 0, "phi0": 1.5707963267948966, "gamma0": 0.8726646259971648}


def closed_loop_run(fmus: dict[str, Path], controller: str = "MuPaper", *, plant: str = "plant",
                    limit: float = 0.5, algorithm: str = "jacobi", stop_time: float = 1.0,
                    run_id: str = "loop", record: tuple[tuple[str, str], ...] = ()) -> RunConfig:
    """The paper's loop shape: plant + controller, u saturated at +-limit, steps on r1 and r2.

    ``plant`` is ``"robot"`` (DiamondRobot.fmu at the paper's operating point) or ``"plant"`` (the
    fixture). The steps switch exactly at grid points (t = 0.05 s and 0.2 s at h = 1 ms), where an
    engine whose time is off the grid t0 + k h would switch one step early or late.
    """
    parameters = ROBOT_PARAMETERS if plant == "robot" else {"a1": 3.0, "b2": 2.0}
    return RunConfig(
        run_id=run_id,
        fmus=(FmuInstance("plant", str(fmus[plant]), dict(parameters)),
              FmuInstance("controller", str(fmus[controller]))),
        connections=(
            Connection(("controller", "u1"), ("plant", "u1"), SaturationConfig(-limit, limit)),
            Connection(("controller", "u2"), ("plant", "u2"), SaturationConfig(-0.8 * limit, limit)),
            Connection(("plant", "y1"), ("controller", "y1")),
            Connection(("plant", "y2"), ("controller", "y2")),
        ),
        references=(ReferenceConfig(("controller", "r1"), "step", {"amplitude": 0.1, "time": 0.05}),
                    ReferenceConfig(("controller", "r2"), "step", {"amplitude": -0.05, "time": 0.2})),
        start_time=0.0, stop_time=stop_time, step_size=0.001, algorithm=algorithm,
        order=("plant", "controller"), record=record)
