"""Saturated sampled step (`windup`): the exact sampled loop without a limit, the slow/fast split, and
a PI loop whose windup under a limit is undone by holding its integrator."""
from __future__ import annotations

import math

import control
import numpy as np
import pytest

from controller_fmu.loops import freqresp
from controller_fmu.printed import printed_controller
from orchestrator.study.windup import SLOW_MODE, _split_slow, saturated_step

H = 1e-3
PLANT = control.tf([25.0], [1.0, 8.0, 25.0])        # an inner loop like the robot's: ωn 5 rad/s, ζ 0.8
PI = control.tf([4.0, 12.0], [1.0, 0.0])              # kp 4, ki 12: one mode at 0 rad/s
LAG = control.tf([30.0, 60.0], [1.0, 200.0]) * control.tf([1.0, 0.5], [1.0, 1e-3])  # a fast and a slow mode


def _sampled_loop_overshoot(plant, controller, step, t_end=3.0):
    """The same loop by python-control: y_k of the ZOH plant under u_k = K_d(r − y_k)."""
    loop = control.feedback(control.c2d(control.ss(plant), H, "zoh") * control.c2d(control.ss(controller), H, "zoh"))
    t = np.arange(int(round(t_end / H))) * H
    y = control.forced_response(loop, t, step * np.ones_like(t)).outputs
    return max(0.0, 100.0 * (float(np.max(np.sign(step) * y)) - abs(step)) / abs(step))


@pytest.mark.parametrize("controller", [PI, LAG])
def test_without_a_limit_it_is_the_sampled_loop_of_python_control(controller):
    for hold in (False, True):  # nothing is clipped, so holding changes nothing
        ours = saturated_step(PLANT, controller, H, 1.0, math.inf, hold_slow=hold)
        assert ours.clipped_fraction == 0.0
        # both are exact ZOH recursions of the same loop; they differ by rounding only
        assert ours.overshoot_pct == pytest.approx(_sampled_loop_overshoot(PLANT, controller, 1.0), abs=1e-8)


def test_the_split_keeps_the_transfer_function_and_counts_the_slow_modes():
    omega = np.logspace(-3, 3, 50)
    for controller, slow in ((PI, 1), (LAG, 1)):
        A, B, C, D, n_slow = _split_slow(controller, SLOW_MODE)
        assert n_slow == slow
        assert np.allclose(A[n_slow:, :n_slow], 0.0) and np.allclose(A[:n_slow, n_slow:], 0.0, atol=1e-9)
        split = control.ss(A, B, C, D)
        assert np.allclose(freqresp(split, omega), freqresp(controller, omega), rtol=1e-9, atol=1e-12)


def test_the_printed_mu_controller_winds_up_under_the_limit_and_holding_its_slow_modes_undoes_it():
    # The paper's own loop (G1 of Eq. 3, Cμ1 of Eq. 15; two modes at 0.04 and 0.001 rad/s), unit step
    # as the paper's Sec. V writes it, and a ±1.5 rad limit on the command.
    g1, k1 = control.tf([25.86], [1.0, 9.058, 32.32]), printed_controller("phi")
    free = saturated_step(g1, k1, H, 1.0, math.inf)
    clipped = saturated_step(g1, k1, H, 1.0, 1.5)
    held = saturated_step(g1, k1, H, 1.0, 1.5, hold_slow=True)
    assert clipped.clipped_fraction > 0.0 and clipped.slow_modes == 2
    # the slow modes keep integrating the error while the command is clipped, so the command stays at
    # the limit past the target: far more overshoot than without a limit; held while clipped, none
    assert clipped.overshoot_pct > 5 * free.overshoot_pct
    assert held.overshoot_pct <= free.overshoot_pct


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="step = 0.0"):
        saturated_step(PLANT, PI, H, 0.0, 1.0)
    with pytest.raises(ValueError, match="limit = -1"):
        saturated_step(PLANT, PI, H, 1.0, -1.0)
