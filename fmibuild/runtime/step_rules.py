"""The FMI 2.0 calling rules the pythonfmu flavour enforces exactly as the native glue does.

pythonfmu 0.7 checks none of them; `EyecosimSlave` runs these around the slave's own methods so that
both flavours refuse the same calls with the same words (``fmibuild/native/c/eyecosim_fmi.c``):

* ``fmi2SetupExperiment`` with a non-finite start time (native fmi2Error; here an exception, which
  pythonfmu 0.7 turns into fmi2Fatal, the only failure it offers outside fmi2DoStep);
* ``fmi2DoStep`` outside step complete (native fmi2Error, here fmi2Discard), after a failed initialization, at a non-finite communication point, with h ≤ 0,
  NaN or ±inf, or at a point that is not the start time / the last point plus the last step within
  `time_tolerance` (fmi2Discard in both flavours; ``fmi2Terminated`` then answers true).

Numbers are worded ``format(x, ".17g")``, the C glue's "%.17g".
"""
from __future__ import annotations

import math
import sys

__all__ = ["time_tolerance", "start_time_refusal", "step_refusal", "state_refusal", "INSTANTIATED", "INITIALIZATION",
           "STEP_COMPLETE", "TERMINATED", "INIT_FAILED"]

# The FMI states, the native glue's bits (they are stored in FMU states).
INSTANTIATED, INITIALIZATION, STEP_COMPLETE, TERMINATED, INIT_FAILED = 0x01, 0x02, 0x04, 0x08, 0x10

_EIGHT_EPSILON = 8.0 * sys.float_info.epsilon


def time_tolerance(a: float, b: float) -> float:
    """8 DBL_EPSILON max(|a|, |b|): the bound within which two times or steps of a host count as equal.

    A host stepping t_k = t0 + k H rounds k H, t0 + k H and t_{k+1} − t_k, each by half an ulp of
    max(|t|, |t0|, |H|): t_k and h_k differ from t_{k−1} + h_{k−1} and from H by at most about 2.5 ulp
    of that; 8 DBL_EPSILON (= 8 ulp of 1) covers it with a margin (ec_time_tolerance in C).
    """
    return _EIGHT_EPSILON * max(abs(a), abs(b))


_STATE_NAMES = {INSTANTIATED: "instantiated", INITIALIZATION: "initialization mode",
                STEP_COMPLETE: "step complete", TERMINATED: "terminated", INIT_FAILED: "failed initialization"}


def state_refusal(state: int) -> str:
    """Why fmi2DoStep is refused in this FMI state (the native glue's words; it answers fmi2Error)."""
    return (f"called in state {_STATE_NAMES.get(state, 'unknown')}; expected step complete (after "
            f"fmi2ExitInitializationMode)")


def start_time_refusal(start_time: float) -> str | None:
    """Why fmi2SetupExperiment refuses this start time, or None."""
    if math.isfinite(start_time):
        return None
    return f"startTime is {start_time:.17g}; expected a finite number"


def step_refusal(t: float, h: float, expected: float, last_step: float) -> str | None:
    """Why fmi2DoStep(t, h) is refused when the last point plus the last step is ``expected``, or None."""
    if not math.isfinite(t):
        return f"currentCommunicationPoint is {t:.17g}; expected a finite number"
    if not (math.isfinite(h) and h > 0.0):
        return f"communicationStepSize is {h:.17g}; expected a finite number > 0"
    tolerance = time_tolerance(expected, last_step)
    if abs(t - expected) > tolerance:
        return (f"currentCommunicationPoint is {t:.17g}; expected {expected:.17g} (the start time or the "
                f"last communication point plus the last step, within {tolerance:.17g})")
    return None
