"""Slave of PID.fmu: a kind-"pid" spec (parallel PID with derivative filter and anti-windup)."""
from __future__ import annotations

from .controller_slave import ControllerSlave

__all__ = ["PidControllerSlave"]


class PidControllerSlave(ControllerSlave):
    """u_i = (kp + ki/s + kd s/(tf s + 1))(r_i − y_i), exact ZOH; integrator clamping if limited."""

    KIND = "pid"
