"""Weighting functions of the mixed-sensitivity problem: W_s(a) (Eq. 11), W_u = alpha, W1, W2 (Eq. 6).

`check_weight` rejects what the synthesis cannot use (an unstable or improper weight, a pole on the
imaginary axis) with a `SynthesisError` naming the weight and the channel.
"""
from __future__ import annotations

import control
import numpy as np

from .problem import SynthesisError, _paper_models

__all__ = [
    "performance_weight",
    "effort_weight",
    "paper_uncertainty_weight",
    "check_weight",
    "IMAG_AXIS_TOL",
]

#: A pole whose real part is within this of zero (relative to its size, at least absolute 1e-9) counts
#: as a pole on the imaginary axis.
IMAG_AXIS_TOL = 1e-9


def performance_weight(a: float) -> control.TransferFunction:
    """W_s = a (s^2 + 10 s + 100) / ((s + 0.001)(s + 10)(0.001 s + 1)), Eq. 11.

    1/S_id of the desired closed loop T_id = 100/(s^2 + 10 s + 100) (Eq. 8-10), with the integrator
    moved to -0.001 and a far pole at -1000 so that the weight is stable and strictly proper.
    """
    if not (np.isfinite(a) and a > 0):
        raise SynthesisError(f"performance weight W_s: coefficient a must be finite and > 0; got {a!r}")
    den = np.polymul(np.polymul([1.0, 0.001], [1.0, 10.0]), [0.001, 1.0])
    return control.tf([a, 10.0 * a, 100.0 * a], den)


def effort_weight(alpha: float) -> control.TransferFunction:
    """W_u = alpha (Sec. III): bounds the control effort |K S| by 1/alpha at every frequency."""
    if not (np.isfinite(alpha) and alpha > 0):
        raise SynthesisError(f"effort weight W_u: alpha must be finite and > 0; got {alpha!r}")
    return control.tf([float(alpha)], [1.0])


def paper_uncertainty_weight(channel: str) -> control.TransferFunction:
    """W1 (channel "phi") or W2 (channel "gamma") of Eq. 6."""
    models = _paper_models()
    if channel not in models:
        raise SynthesisError(f"no paper uncertainty weight for channel {channel!r}; expected one of {tuple(models)}")
    return models[channel][1]


def check_weight(weight: control.TransferFunction, name: str, channel: str) -> None:
    """Raise `SynthesisError` unless ``weight`` is a SISO, continuous, proper and stable transfer function."""
    where = f"channel {channel!r}: weight {name}"
    if not isinstance(weight, control.TransferFunction):
        raise SynthesisError(f"{where} must be a control.TransferFunction; got {type(weight).__name__}")
    if weight.ninputs != 1 or weight.noutputs != 1:
        raise SynthesisError(f"{where} must be SISO; got {weight.noutputs}x{weight.ninputs}")
    if not weight.isctime():
        raise SynthesisError(f"{where} must be continuous-time; got sampling time {weight.dt}")
    num = np.trim_zeros(np.atleast_1d(np.asarray(weight.num[0][0], dtype=float)), "f")
    den = np.trim_zeros(np.atleast_1d(np.asarray(weight.den[0][0], dtype=float)), "f")
    if den.size == 0:
        raise SynthesisError(f"{where} has a zero denominator")
    if num.size > den.size:
        raise SynthesisError(
            f"{where} is improper: numerator degree {num.size - 1} > denominator degree {den.size - 1}"
        )
    if not np.all(np.isfinite(num)) or not np.all(np.isfinite(den)):
        raise SynthesisError(f"{where} has non-finite coefficients")
    poles = np.roots(den)
    for pole in poles:
        if abs(pole.real) <= IMAG_AXIS_TOL * max(1.0, abs(pole)):
            raise SynthesisError(
                f"{where} has a pole on the imaginary axis at {complex(pole):.6g}; expected all poles "
                "in the open left half-plane (move it slightly left, as Eq. 11 does with s + 0.001)"
            )
        if pole.real > 0:
            raise SynthesisError(
                f"{where} is unstable: pole at {complex(pole):.6g}; expected all poles in the open "
                "left half-plane"
            )
