"""The time grid of ``[simulation]``, checked before anything runs: `check_time_grid`.

Beyond stop > start and an integer number of steps, a grid must be one the master can simulate:

* at most `MAX_STEPS` communication steps: the master tabulates every reference on the whole grid
  (8 bytes a step each) and each step costs about a microsecond at best, so stop_time 1e9 at 1 ms
  (10¹² steps, a 7.3 TiB time axis) is refused here, with one line, not by an ``OverflowError`` or an
  allocation in the worker;
* steps that doubles can tell apart: t_k = t0 + k·h is rounded to the doubles near the largest time
  T = max(|start|, |stop|), which are ulp(T) apart, so each step's length is h to within 2·ulp(T);
  that must stay below `GRID_RESOLUTION` · h (t0 = 1e15 with h = 0.1 is refused: doubles are 0.125
  apart there);
* an ``output_interval`` no longer than the run, and at most `MAX_RECORDED_POINTS` recorded points
  a run (each recorded signal keeps 8 bytes a point for the outputs and as many for the inputs).
"""
from __future__ import annotations

import math

from .schema import STEP_TOLERANCE, Checker

__all__ = ["check_time_grid", "MAX_STEPS", "MAX_RECORDED_POINTS", "GRID_RESOLUTION"]

#: Communication steps a run may have (10⁸: 800 MB per tabulated reference, minutes of master time).
MAX_STEPS = 10 ** 8
#: Points a run may record, (steps // output_interval) + 1 (10⁷: 160 MB per recorded signal).
MAX_RECORDED_POINTS = 10 ** 7
#: The largest relative error float rounding may put on a step's length.
GRID_RESOLUTION = 1e-6


def check_time_grid(sim: dict, check: Checker) -> tuple[float, float, float]:
    """(start, stop, step) of a structurally valid ``[simulation]`` table; problems go to ``check``."""
    start = float(sim.get("start_time", 0.0))
    stop = float(sim["stop_time"])
    step = float(sim["step_size"])
    for key, value in (("start_time", start), ("stop_time", stop)):
        if not math.isfinite(value):
            check.error(f"simulation.{key}", f"must be a finite number; got {value!r}")
    if not (math.isfinite(start) and math.isfinite(stop)):
        return start, stop, step
    if not stop > start:
        check.error("simulation.stop_time", f"must be > start_time ({start:g}); got {stop:g}")
    elif step > 0:
        steps = _step_count(start, stop, step, check)
        if steps is not None:
            _check_output_interval(int(sim.get("output_interval", 1)), steps, check)
    return start, stop, step


def _step_count(start: float, stop: float, step: float, check: Checker) -> int | None:
    """The number of steps, or None after the one problem that makes the grid unusable."""
    n = (stop - start) / step  # inf when stop - start overflows
    if not n <= MAX_STEPS:
        check.error("simulation.step_size",
                    f"(stop_time - start_time) / step_size = ({stop:g} - {start:g}) / {step:g} = {n:.3g} "
                    f"communication steps; at most {MAX_STEPS:.0e} can be simulated in a run (a longer "
                    f"step_size or a shorter run)")
        return None
    largest = max(abs(start), abs(stop))
    if 2 * math.ulp(largest) > GRID_RESOLUTION * step:
        check.error("simulation.step_size",
                    f"{step:g} s is below the float resolution of the time grid: near t = {largest:g} s "
                    f"doubles are {math.ulp(largest):.3g} s apart, so a step's length would be off by up to "
                    f"{2 * math.ulp(largest) / step:.3g} of it (at most {GRID_RESOLUTION:g}); use a "
                    f"step_size >= {2 * math.ulp(largest) / GRID_RESOLUTION:.3g} s or times nearer 0")
        return None
    if abs(n - round(n)) > STEP_TOLERANCE * max(1.0, abs(n)):
        check.error("simulation.step_size",
                    f"(stop_time - start_time) / step_size must be an integer within 1e-9; "
                    f"got ({stop:g} - {start:g}) / {step:g} = {n!r}")
        return None
    return int(round(n))


def _check_output_interval(interval: int, steps: int, check: Checker) -> None:
    if interval > steps:
        check.error("simulation.output_interval",
                    f"must be <= the run's {steps} communication step(s) (nothing after t0 would be "
                    f"recorded); got {interval}")
    elif steps // interval + 1 > MAX_RECORDED_POINTS:
        needed = math.ceil(steps / (MAX_RECORDED_POINTS - 1))
        check.error("simulation.output_interval",
                    f"{interval} records {steps // interval + 1} points of the run's {steps} steps; at most "
                    f"{MAX_RECORDED_POINTS:.0e} fit a run's memory: use an output_interval >= {needed}")
