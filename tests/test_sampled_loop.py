"""The "sampled" master algorithm is the exact sampled-data loop of a digital controller.

With the nominal robot, the IDC inner loop makes each channel exactly Kp/(s² + Kd s + Kp); a controller
FMU discretizes K(s) by ZOH at the communication step. So the co-simulated closed loop must equal the
discrete-time loop written out by hand — u_k = Cc xc_k + Dc e_k, xc_{k+1} = Adc xc_k + Bdc e_k,
xp_{k+1} = Adp xp_k + Bdp sat(u_k), y_k = Cp xp_k — where Adp, Bdp are the exact ZOH of the inner loop.
The only difference allowed is the robot's RK4 error (~1e-12 per step at h = 1 ms). Both a controller
with direct feedthrough (D ≠ 0) and a strictly proper one are checked, with and without saturation.
"""
from __future__ import annotations

import control
import numpy as np
import pytest
from scipy.signal import cont2discrete

from controller_fmu.fmu_build import build_controller_fmu
from controller_fmu.spec import write_spec
from orchestrator.cosim.config import Connection, FmuInstance, ReferenceConfig, RunConfig, SaturationConfig
from orchestrator.cosim.master import simulate
from plant_fmu.build import build_plant_fmu
from plant_fmu.runtime.robot import PlantConfig

H = 1e-3
N = 600
STEP = 0.1

# u = K(s) e: a PI with a lead (D != 0) and a strictly proper filtered PI (D = 0), per channel
_PROPER = control.tf([0.6, 6.0, 20.0], [0.02, 1.0, 0.0])   # (0.6 s^2 + 6 s + 20) / (s (0.02 s + 1))
_STRICT = control.tf([120.0, 800.0], [1.0, 40.0, 0.0])       # (120 s + 800) / (s (s + 40))


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("sampled")
    built = {"plant": build_plant_fmu(out)}
    for name, K in (("Proper", _PROPER), ("Strict", _STRICT)):
        spec = write_spec(out / f"{name}.json", name, "lti", {"phi": K, "gamma": K}, "test controller", "test")
        built[name] = build_controller_fmu(spec, out, name)
    return built


def _zoh(sys):
    ss = control.ss(sys)
    return cont2discrete((ss.A, ss.B, ss.C, ss.D), H, method="zoh")[:4]


def _hand_loop(K, channel: int, lower: float, upper: float):
    """y and u of the discrete-time loop on one channel for a STEP on its reference at t = 0."""
    cfg = PlantConfig()
    kp, kd = (cfg.Kp1, cfg.Kd1) if channel == 1 else (cfg.Kp2, cfg.Kd2)
    Ap, Bp, Cp, _ = _zoh(control.tf([kp], [1.0, kd, kp]))
    Ac, Bc, Cc, Dc = _zoh(K)
    xp, xc = np.zeros((Ap.shape[0], 1)), np.zeros((Ac.shape[0], 1))
    ys, us = [], []
    for _ in range(N + 1):
        y = float((Cp @ xp)[0, 0])
        e = STEP - y
        u = float((Cc @ xc)[0, 0] + Dc[0, 0] * e)
        ys.append(y)
        us.append(u)
        applied = min(max(u, lower), upper)
        xp = Ap @ xp + Bp * applied
        xc = Ac @ xc + Bc * e
    return np.array(ys), np.array(us)


def _run(fmus, controller: str, channel: int, lower: float, upper: float):
    block = SaturationConfig(lower, upper) if np.isfinite(lower) else None
    other = 3 - channel
    config = RunConfig(
        run_id="sampled",
        fmus=(FmuInstance("controller", str(fmus[controller])), FmuInstance("plant", str(fmus["plant"]))),
        connections=(
            Connection(("controller", "u1"), ("plant", "u1"), block),
            Connection(("controller", "u2"), ("plant", "u2"), block),
            Connection(("plant", "y1"), ("controller", "y1")),
            Connection(("plant", "y2"), ("controller", "y2")),
        ),
        references=(ReferenceConfig(("controller", f"r{channel}"), "step", {"amplitude": STEP, "time": 0.0}),
                    ReferenceConfig(("controller", f"r{other}"), "constant", {"value": 0.0})),
        start_time=0.0, stop_time=N * H, step_size=H, algorithm="sampled",
        record=(("plant", f"y{channel}"), ("plant", f"y{other}"), ("controller", f"u{channel}")),
        order=("controller", "plant"),
    )
    result = simulate(config)
    assert result.status == "ok"
    return result


@pytest.mark.parametrize("controller, K", [("Proper", _PROPER), ("Strict", _STRICT)])
@pytest.mark.parametrize("channel", [1, 2])
@pytest.mark.parametrize("limit", [np.inf, 0.25])
def test_cosimulation_equals_the_discrete_time_loop(fmus, controller, K, channel, limit):
    result = _run(fmus, controller, channel, -limit, limit)
    y_ref, u_ref = _hand_loop(K, channel, -limit, limit)
    y = result.signals[f"plant.y{channel}"]
    u = result.signals[f"controller.u{channel}"]
    assert np.max(np.abs(y - y_ref)) < 1e-9
    assert np.max(np.abs(u - u_ref)) < 1e-8 * max(1.0, np.max(np.abs(u_ref)))
    assert np.max(np.abs(result.signals[f"plant.y{3 - channel}"])) < 1e-9  # IDC decouples the channels
    if np.isfinite(limit):
        assert np.max(np.abs(u_ref)) > limit  # the saturation was active


def test_sampled_differs_from_gauss_seidel_for_a_feedthrough_controller(fmus):
    """Gauss-Seidel (plant first) feeds the controller y_{k+1} for its step [t_k, t_{k+1}]: not the
    sampled-data loop. The difference is O(h), not round-off."""
    y_ref, _ = _hand_loop(_PROPER, 1, -np.inf, np.inf)
    gs = simulate(RunConfig(
        run_id="gs",
        fmus=(FmuInstance("controller", str(fmus["Proper"])), FmuInstance("plant", str(fmus["plant"]))),
        connections=(Connection(("controller", "u1"), ("plant", "u1")), Connection(("controller", "u2"), ("plant", "u2")),
                     Connection(("plant", "y1"), ("controller", "y1")), Connection(("plant", "y2"), ("controller", "y2"))),
        references=(ReferenceConfig(("controller", "r1"), "step", {"amplitude": STEP, "time": 0.0}),
                    ReferenceConfig(("controller", "r2"), "constant", {"value": 0.0})),
        start_time=0.0, stop_time=N * H, step_size=H, algorithm="gauss-seidel",
        record=(("plant", "y1"),), order=("plant", "controller")))
    assert np.max(np.abs(gs.signals["plant.y1"] - y_ref)) > 1e-5
