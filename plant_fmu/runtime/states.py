"""The robot's continuous states and their derivatives, as the FMU declares them.

x = (phi, gamma, phi_dot, gamma_dot), outputs of the FMU; dx/dt = (phi_dot, gamma_dot, phi_ddot,
gamma_ddot), the last two FMU locals (the acceleration at the current state with the applied
inputs: in co-simulation those of the last step, in the native flavour's Model Exchange the current
ones). Both flavours declare them (``derivative`` attributes, ModelStructure/Derivatives), so their
model descriptions differ by the native flavour's <ModelExchange> element alone.
"""
from __future__ import annotations

__all__ = ["STATES", "STATE_DERIVATIVES", "ACCELERATIONS"]

#: The continuous states, in the FMU's state-vector order.
STATES = ("phi", "gamma", "phi_dot", "gamma_dot")
#: {variable: the state it is the derivative of} for the derivatives that are states themselves.
STATE_DERIVATIVES = {"phi_dot": "phi", "gamma_dot": "gamma"}
#: {acceleration local: (the state it is the derivative of, description)}.
ACCELERATIONS = {"phi_ddot": ("phi_dot", "azimuth acceleration (derivative of phi_dot)"),
                 "gamma_ddot": ("gamma_dot", "polar-angle acceleration (derivative of gamma_dot)")}
