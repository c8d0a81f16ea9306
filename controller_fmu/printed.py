"""The paper's printed reduced mu controllers C_mu1, C_mu2 (Eq. 15-16), analysed exactly like ours.

They are shipped as the `MuPaper` controller. The analysis compares what they give on the printed
problem (RP mu with W_s(0.75), step response on the printed G1, G2) with what the paper claims for
them: RP mu < 1 at all frequencies (Fig. 12), overshoot < 20 % and settling time < 1 s (Sec. V).
"""
from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from .loops import StateSpaceData, step_metrics
from .mu import analyse_controller
from .problem import ChannelProblem
from .reduction import modal_realization

__all__ = ["PAPER_CLAIMS", "printed_controller", "PrintedAnalysis", "analyse_printed"]

#: What Sec. V and Fig. 12 claim for the reduced mu controllers.
PAPER_CLAIMS = {"rp_mu_below": 1.0, "overshoot_pct_below": 20.0, "settling_time_below_s": 1.0}


def _zpk(gain: float, zeros_polys, poles_polys) -> control.TransferFunction:
    num = np.array([gain])
    for factor in zeros_polys:
        num = np.polymul(num, factor)
    den = np.array([1.0])
    for factor in poles_polys:
        den = np.polymul(den, factor)
    return control.tf(num, den)


def printed_controller(channel: str) -> control.TransferFunction:
    """C_mu1 (channel "phi", Eq. 15) or C_mu2 (channel "gamma", Eq. 16) as printed."""
    if channel == "phi":
        return _zpk(33730.0, [[1, 0.03857], [1, 12.95, 43.93]],
                    [[1, 1153.0], [1, 116.3], [1, 0.0406], [1, 0.001]])
    if channel == "gamma":
        return _zpk(81717.0, [[1, 108.9], [1, 1.139], [1, 0.0015]],
                    [[1, 2381.0], [1, 467.1], [1, 0.00153], [1, 0.001]])
    raise ValueError(f"no printed mu controller for channel {channel!r}; expected 'phi' or 'gamma'")


@dataclass(frozen=True)
class PrintedAnalysis:
    """Our numbers for a printed controller, and the paper's claims they contradict (plain sentences)."""

    channel: str
    K: StateSpaceData
    peak_mu: float
    peak_frequency: float
    overshoot_pct: float
    settling_time: float
    nominal_stable: bool
    perturbed_stable: tuple
    disagreements: tuple  # sentences


def analyse_printed(channel: ChannelProblem) -> PrintedAnalysis:
    """RP mu, stability and step response of the printed controller of ``channel``."""
    K = modal_realization(printed_controller(channel.name))
    analysis = analyse_controller(channel, K)
    step = step_metrics(channel.G, K)
    label = "C_mu1 (Eq. 15)" if channel.name == "phi" else "C_mu2 (Eq. 16)"
    notes = []
    if analysis.peak_mu >= PAPER_CLAIMS["rp_mu_below"]:
        notes.append(
            f"{label}: peak RP mu {analysis.peak_mu:.3f} at {analysis.peak_frequency:.3g} rad/s "
            f"(a = {channel.a_mu}), but Fig. 12 claims mu < 1 at all frequencies"
        )
    if step.overshoot_pct >= PAPER_CLAIMS["overshoot_pct_below"]:
        notes.append(
            f"{label}: {step.overshoot_pct:.1f} % overshoot on the nominal model, but Sec. V claims < 20 %"
        )
    if step.settling_time >= PAPER_CLAIMS["settling_time_below_s"]:
        notes.append(
            f"{label}: 2 % settling time {step.settling_time:.2f} s on the nominal model, but Sec. V "
            "claims < 1 s"
        )
    if not analysis.all_stable:
        notes.append(f"{label}: a closed loop with the nominal or a perturbed model is unstable")
    return PrintedAnalysis(
        channel=channel.name,
        K=K,
        peak_mu=analysis.peak_mu,
        peak_frequency=analysis.peak_frequency,
        overshoot_pct=step.overshoot_pct,
        settling_time=step.settling_time,
        nominal_stable=analysis.nominal_stable,
        perturbed_stable=analysis.perturbed_stable,
        disagreements=tuple(notes),
    )
