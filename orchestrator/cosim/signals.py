"""The reference signals r(t): `make_signal(reference)` turns an `orchestrator.cosim.config.ReferenceConfig`
(or a ``kind`` and its ``params``, validated by `orchestrator.cosim.references.validate_params`) into a
callable ``signal(t)`` that accepts a float (returns a float) or a numpy array (returns an array of
the same shape), a pure function of t: `orchestrator.cosim.reference_formulas`, the code Reference.fmu
runs, so a reference gives the same double whether the master or the FMU evaluates it. The signal
objects are picklable, so a run can be sent to another process. `step_info` says whether a reference
is a step (the metrics' "stepped channel"); `tool_axis`, `task_from_axis` and `cone_directions` are the geometry of the ``cone`` kind.

Tool axis convention (`plant_fmu.runtime.kinematics`):
d(phi, gamma) = (sin gamma cos phi, sin gamma sin phi, cos gamma).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from .config import ReferenceConfig
from .reference_formulas import PiecewiseConstant, compile_signal, typed_parameters
from .references import validate_params

__all__ = ["make_signal", "step_info", "tool_axis", "task_from_axis", "cone_directions"]


# --------------------------------------------------------------------------------------------
# geometry of the cone


def tool_axis(phi, gamma):
    """Unit tool axis d(phi, gamma) = (sin g cos p, sin g sin p, cos g); arrays broadcast."""
    phi, gamma = np.asarray(phi, dtype=float), np.asarray(gamma, dtype=float)
    return np.stack([np.sin(gamma) * np.cos(phi), np.sin(gamma) * np.sin(phi), np.cos(gamma)], axis=-1)


def task_from_axis(direction, phi_near=0.0):
    """(phi, gamma) of unit vectors ``direction[..., 3]``; phi is the branch nearest ``phi_near``."""
    d = np.asarray(direction, dtype=float)
    gamma = np.arccos(np.clip(d[..., 2], -1.0, 1.0))
    phi = np.arctan2(d[..., 1], d[..., 0])
    phi = phi_near + np.mod(phi - phi_near + np.pi, 2.0 * np.pi) - np.pi
    return phi, gamma


def cone_directions(t, half_angle, period, phi0, gamma0, phase=0.0, ramp_time=0.0):
    """Tool axis directions on the cone about d(phi0, gamma0) at times ``t`` (angles in rad).

    d(t) = cos(psi) d0 + sin(psi) (cos(th) e_gamma + sin(th) e_phi), th = 2 pi t / period + phase,
    with e_gamma = dd/dgamma and e_phi = (dd/dphi)/sin(gamma0) the unit tangents at d0, and
    psi = half_angle min(1, t / ramp_time) (psi = half_angle when ramp_time is 0).
    """
    t = np.asarray(t, dtype=float)
    d0 = tool_axis(phi0, gamma0)
    e_gamma = np.array([math.cos(gamma0) * math.cos(phi0), math.cos(gamma0) * math.sin(phi0),
                        -math.sin(gamma0)])
    e_phi = np.array([-math.sin(phi0), math.cos(phi0), 0.0])
    if ramp_time > 0:
        psi = half_angle * np.clip(t / ramp_time, 0.0, 1.0)
    else:
        psi = np.full_like(t, half_angle)
    theta = 2.0 * np.pi * t / period + phase
    radial = np.cos(theta)[..., None] * e_gamma + np.sin(theta)[..., None] * e_phi
    return np.cos(psi)[..., None] * d0 + np.sin(psi)[..., None] * radial


# --------------------------------------------------------------------------------------------
# signals


class ReferenceSignal:
    """r(t) of one reference: `reference_formulas.compile_signal` of its typed parameters (the code
    Reference.fmu runs), evaluated at a float or elementwise on an array. Picklable (the compiled
    function is rebuilt after unpickling)."""

    def __init__(self, kind: str, params: Mapping[str, object]):
        self.kind = kind
        self.params = dict(params)
        self._typed = typed_parameters(kind, self.params)
        self._function = compile_signal(self._typed)

    def __call__(self, t):
        function = self._function
        if np.ndim(t) == 0:
            return float(function(float(t)))
        t = np.asarray(t, dtype=float)
        if isinstance(function, PiecewiseConstant):  # its own rule on every sample at once: bisect_right
            index = np.searchsorted(np.asarray(function.thresholds, dtype=float), t, side="right")
            return np.asarray(function.levels, dtype=float)[index]
        return np.fromiter(map(function, t.ravel().tolist()), dtype=float, count=t.size).reshape(t.shape)

    def __getstate__(self):
        return {"kind": self.kind, "params": self.params}

    def __setstate__(self, state):
        type(self).__init__(self, state["kind"], state["params"])

    def __repr__(self) -> str:
        shown = {k: v for k, v in self.params.items() if k not in ("times", "values") or
                 self.kind == "multistep"}
        return f"{type(self).__name__}({self.kind!r}, {shown})"


def make_signal(reference: ReferenceConfig | str, params: Mapping[str, object] | None = None,
                base_dir: str | Path | None = None) -> Callable:
    """The signal r(t) of a `ReferenceConfig` (or of ``kind`` and ``params``), validated first.

    The returned callable takes a float or a numpy array of times and returns a float or an array.
    """
    if isinstance(reference, ReferenceConfig):
        kind, params = reference.kind, reference.params
    else:
        kind, params = reference, (params if params is not None else {})
    normalized = validate_params(kind, params, base_dir)
    return ReferenceSignal(kind, normalized)


def step_info(reference: ReferenceConfig) -> tuple[float, float, float] | None:
    """(step time, value before, value after) of a non-zero ``step`` reference, else None.

    The metrics use it: a channel whose reference is such a step is "stepped".
    """
    if reference.kind != "step":
        return None
    p = validate_params("step", reference.params)
    time, initial, amplitude = (float(p[name]) for name in ("time", "initial", "amplitude"))  # type: ignore[arg-type]
    if amplitude == 0:
        return None
    return time, initial, initial + amplitude
