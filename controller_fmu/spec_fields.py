"""What the design writes into each controller spec besides the matrices: its `design` field and method text.

Split from `controller_fmu.design` (the pipeline): the discretization every spec states, the weights and
models per channel, and the one-line method of each controller.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from .runtime.spec import PID_GAINS

__all__ = ["DISCRETIZATION", "METHODS", "spec_design", "tf_json"]


def round_number(value: float, digits: int = 12) -> float:
    """A number to 12 significant digits (identical text for identical computations)."""
    return float(f"{float(value):.{digits}g}")


#: How every shipped controller is meant to be discretized (and is, by the controller FMUs' runtime):
#: the design's sampled-loop numbers are computed for exactly this (docs/design.md, "Which discretization").
DISCRETIZATION = "zoh"


def spec_design(name: str, channel, design) -> dict[str, Any]:
    """The spec's `design` entry of one channel: weights, models, discretization and what the controller's design
    gives (``design`` a `controller_fmu.design.ChannelDesign`)."""
    base = {"a": channel.a_mu, "alpha": channel.alpha, "W": tf_json(channel.W), "G": tf_json(channel.G),
            "discretization": DISCRETIZATION}
    if name == "Hinf":
        return {**base, "a": channel.a_hinf, "gamma": round_number(design.hinf.gamma), "wt_peak": round_number(design.hinf.wt_peak),
                "gamma_shipped": round_number(design.hinf_digital.gamma)}
    if name == "MuFull":
        return {**base, "mu_history": [round_number(v) for v in design.dk.history], "order": int(design.mu_full.order),
                "gamma_above_optimum": round_number(design.mu_full_digital.ladder_step)}
    if name == "MuReduced":
        return {**base, "order": int(design.mu_reduced.order), "order_full": int(design.mu_full.order),
                "reduced_from": design.reduced_from}
    if name == "MuPaper":
        return {**base, "equation": "Eq. 15" if channel.name == "phi" else "Eq. 16"}
    return {**base, **{k: round_number(getattr(design.pid.gains, k)) for k in PID_GAINS}}


def tf_json(sys) -> dict[str, list[float]]:
    import control

    tf = control.tf(sys)
    return {"num": [float(v) for v in np.atleast_1d(tf.num[0][0])],
            "den": [float(v) for v in np.atleast_1d(tf.den[0][0])]}


METHODS = {
    "Hinf": "H-infinity mixed sensitivity (Eq. 7), gamma bisection over sb10fd; shipped at the smallest gamma "
            "just above the optimum whose controller has every mode below pi/h",
    "MuFull": "mu-synthesis by D-K iteration (full order), last K step just above its optimal gamma so that "
              "every mode is below pi/h",
    "MuReduced": "mu-synthesis D-K, balanced reduction to order 4, order-4 parameters tuned for the larger of "
                 "the continuous and the 1 kHz sampled-loop (exact ZOH) peak RP mu, poles and zeros below pi/h",
    "MuPaper": "the paper's printed reduced mu controllers (Eq. 15-16)",
    "PID": "PID tuned for step IAE within the reduced mu controller's Ms and effort budget and ||WT|| <= 1 "
           "(controller_fmu.pid_tuning)",
}
