"""Median wall time of one `LtiController` step (two channels φ, γ; h = 1 ms), in microseconds.

Run: .venv/bin/python benchmarks/controller_runtime.py [--steps N] [--repeats N]
Pure runtime (no FMU): `step([e1, e2])` = output(e) then advance(e) on both channels, for order 4
(the paper's C_μ1, Eq. 15, realized by python-control) and order 14 (a stiff modal controller with
poles from 1e-3 to 1e6 rad/s, as near-optimal μ controllers have), plus the PID channel and the
one-time discretization cost.
"""
from __future__ import annotations

import argparse
import math
import statistics
import time

import control
import numpy as np

from controller_fmu.runtime.lti import LtiChannel, LtiController
from controller_fmu.runtime.pid import PidChannel, PidController

__all__ = ["median_step_time", "main"]


def _c_mu1() -> control.StateSpace:
    num = 33730 * np.polymul([1, 0.03857], [1, 12.95, 43.93])
    den = np.polymul(np.polymul([1, 1153], [1, 116.3]), np.polymul([1, 0.0406], [1, 0.001]))
    return control.ss(control.tf(num, den))


def _stiff(order: int) -> control.StateSpace:
    rng = np.random.default_rng(order)
    q, _ = np.linalg.qr(rng.standard_normal((order, order)))
    a = q @ np.diag(-np.logspace(-3, 6, order)) @ q.T
    return control.ss(a, rng.standard_normal((order, 1)), rng.standard_normal((1, order)), [[0.5]])


def _lti_controller(system: control.StateSpace) -> LtiController:
    matrices = [m.tolist() for m in (system.A, system.B, system.C, system.D)]
    return LtiController([LtiChannel(*matrices, name="phi"), LtiChannel(*matrices, name="gamma")])


def median_step_time(controller, steps: int = 5000, h: float = 1e-3, repeats: int = 7) -> float:
    """Median over `repeats` runs of the mean time [s] of one controller step of a sine input."""
    controller.set_step(h)
    inputs = [[0.01 * math.sin(0.01 * k), 0.01 * math.cos(0.01 * k)] for k in range(steps)]
    step = controller.step
    per_step = []
    for _ in range(repeats):
        controller.reset()
        start = time.perf_counter()
        for errors in inputs:
            step(errors)
        per_step.append((time.perf_counter() - start) / steps)
    return statistics.median(per_step)


def _discretization_time(system: control.StateSpace, h: float = 1e-3) -> float:
    channel = LtiChannel(*[m.tolist() for m in (system.A, system.B, system.C, system.D)])
    start = time.perf_counter()
    channel.set_step(h)
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args(argv)
    cases = [("order 4 (C_mu1, Eq. 15)", _c_mu1()), ("order 14 (stiff, poles to 1e6 rad/s)", _stiff(14))]
    for label, system in cases:
        per_step = median_step_time(_lti_controller(system), args.steps, repeats=args.repeats)
        print(f"LtiController {label}: {per_step * 1e6:.2f} us per step (2 channels); "
              f"set_step(1 ms) once: {_discretization_time(system) * 1e3:.2f} ms per channel")
    pid = PidController([PidChannel(2.0, 3.0, 0.1, 0.01, u_min=-1.0, u_max=1.0, name=n) for n in ("phi", "gamma")])
    print(f"PidController with limits: {median_step_time(pid, args.steps, repeats=args.repeats) * 1e6:.2f} "
          f"us per step (2 channels)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
