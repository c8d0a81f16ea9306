"""Slave of the LTI controller FMUs (Hinf, MuFull, MuReduced, MuPaper): a kind-"lti" spec."""
from __future__ import annotations

from .controller_slave import ControllerSlave

__all__ = ["LtiControllerSlave"]


class LtiControllerSlave(ControllerSlave):
    """u_i = K_i(s)(r_i − y_i) from continuous (A, B, C, D), exact ZOH at the communication step."""

    KIND = "lti"
