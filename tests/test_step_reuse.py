"""Controllers reuse their discretization for steps that equal the held one within the bound of
t_k = k H stepping (issue 18 item 6), in both flavours alike.

The bound is `time_tolerance(t, h)` = 8 DBL_EPSILON max(|t|, |h|). Why it suffices: a host such as
FMPy or fmusim computes t_k = fl(k H) and h_k = fl(t_{k+1} - t_k); each rounding errs by at most half
an ulp of its result, so |h_k - H| <= ulp(t_{k+1})/2 + ulp(t_k)/2 + ulp(h_k)/2 <= 1.5 DBL_EPSILON
max(|t|, |H|) (ulp(x) <= DBL_EPSILON |x|), well inside 8 DBL_EPSILON. The test checks that inequality on
the very steps it hands over. Within the bound the numbers are those of a constant step, bit for
bit; the change is at most what the rounding of the host's clock already is (a step that differs
from H by 10^-15 relative leaves the discretization unchanged up to that relative size).
"""
from __future__ import annotations

import shutil
import struct

import pytest
from fmu_harness import instantiate

H = 1e-3
STEPS = 1500   # to t = 1.5 s: the ulp of t grows past the ulp of H, so h_k really varies


def _outputs(fmu, points):
    slave, refs, description, directory = instantiate(fmu)
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        slave.setReal([refs["r1"], refs["r2"]], [0.1, -0.05])
        rows = []
        for t, h in points:
            slave.doStep(t, h)
            rows.append(struct.pack("<2d", *slave.getReal([refs["u1"], refs["u2"]])))
        return rows
    finally:
        slave.freeInstance()
        shutil.rmtree(directory, ignore_errors=True)


def _fmpy_style():
    times = [k * H for k in range(STEPS + 1)]
    return [(times[k], times[k + 1] - times[k]) for k in range(STEPS)]


def test_the_bound_covers_the_steps_of_a_k_h_host():
    from fmibuild.runtime.step_rules import time_tolerance

    points = _fmpy_style()
    assert sum(h != H for _, h in points) > STEPS // 10   # the steps do vary in their last bits
    assert all(abs(h - H) <= time_tolerance(t, H) for t, h in points)
    assert all(abs(h - H) <= 1.5 * 2.0 ** -52 * max(t + h, H) for t, h in points)   # the derivation's bound


@pytest.mark.parametrize("name", ["MuFull", "Hinf", "PID"])
def test_k_h_stepping_gives_the_constant_step_numbers_in_both_flavours(both_flavours, name):
    points = _fmpy_style()
    constant = [(t, H) for t, _ in points]
    native = _outputs(both_flavours["native"][name], points)
    assert native == _outputs(both_flavours["native"][name], constant)
    assert native == _outputs(both_flavours["python"][name], points)


def test_a_step_outside_the_bound_is_discretized_anew_in_both_flavours(both_flavours):
    """Every other step 10^-9 relative longer: far outside the bound, so each flavour rediscretizes
    (the two stay bit-identical, and differ from the constant step's numbers)."""
    points, t = [], 0.0
    for k in range(200):
        h = H * (1.0 + 1e-9) if k % 2 else H
        points.append((t, h))
        t += h
    native = _outputs(both_flavours["native"]["MuFull"], points)
    assert native == _outputs(both_flavours["python"]["MuFull"], points)
    assert native != _outputs(both_flavours["native"]["MuFull"], [(k * H, H) for k in range(200)])
