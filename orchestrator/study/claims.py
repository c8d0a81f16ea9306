"""A claim of the report: the paper's statement beside our computed number, with a status and why.

`Claim` is one row. Its ``reason`` says what is particular to the row; an explanation that several
rows share goes in ``notes`` (the report prints each such note once, numbered, and the rows point to
it). The shared explanations are the `NOTE_*` texts below, so one explanation has one wording.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

from .paper import OVERSHOOT_LIMIT_PCT, SETTLING_LIMIT_S

__all__ = ["STATUSES", "STATUS_MEANING", "CLAIM_KINDS", "Claim", "SYMBOL", "fmt", "NOTE_IDENTIFIED",
           "NOTE_GRAVITY_START", "NOTE_ROBUSTNESS", "NOTE_WINDUP", "NOTE_LIMITS", "NOTE_SAMPLED_HF",
           "NOTE_PID_TUNING", "NOTE_DSCALE_ORDER", "NOTE_MUSYN_START", "SPEC_TEXT"]

STATUSES = ("reproduced", "better", "differs", "ours")
#: What each status means (the report prints this legend).
STATUS_MEANING = {
    "reproduced": "ours agrees with the paper within the stated tolerance",
    "better": "ours is better by the paper's own measure, on the paper's problem",
    "differs": "ours disagrees with the paper; the row says why",
    "ours": "a number of ours that the paper has no counterpart for, or a number on a different problem "
            "(the identified preset's own models and weights): not compared. On the identified preset only "
            "the paper's qualitative claims (μ < 1, H∞ misses robust performance, the step specification) "
            "are checked",
}
#: Every kind of claim the report must carry (the report tests check each has a row per preset).
CLAIM_KINDS = ("model_gain", "uncertainty_bound", "hinf_gamma", "wt_peak", "hinf_rp", "mu_history", "mu_order",
               "mu_reduced_rp", "printed_rp", "hf_gain", "rp_sampled", "sensor_noise", "step_size", "step_specs", "step_specs_settled", "step_specs_large",
               "saturation_active", "saturation_active_large", "effort_hf", "pid_vs_mu")
SYMBOL = {"phi": "φ", "gamma": "γ"}

# -- shared explanations (each printed once in the report) ----------------------------------------
NOTE_IDENTIFIED = ("The identified preset designs for our own identified models and weights, not the paper's "
                   "(Eq. 3, 6): a different problem, so its numbers are not compared with the paper's.")
NOTE_GRAVITY_START = ("Started at the operating point, as we read the paper's experiment (the paper does not say how its runs start): the IDC uses the nominal "
                      "parameters, so on a perturbed robot the gravity residual pulls the pose away from t = 0 "
                      "(the free sag is in the Notes) and the outer loop removes that sag while it tracks the "
                      "step, which is small against the sag; the from-rest rows remove that start.")
NOTE_ROBUSTNESS = ("From rest the start is gone, so what is left is robustness: the controller's "
                   "robust-performance μ above 1 means the design does not guarantee the performance over the "
                   "uncertainty set (the paper's Fig. 12 shows this for H∞).")
NOTE_WINDUP = ("Windup: with a step larger than the limit allows, the command stays clipped for a few tenths of a "
               "second; the controller's slow, nearly integrating modes (from the performance weight's "
               "near-integrator) keep integrating the unclipped error meanwhile and hold the command at the limit "
               "past the target. The row gives the linear nominal loop (exact nominal inner loop, 1 kHz, the "
               "same limit) as shipped and with those modes held while the command is clipped (conditional "
               "integration): the difference is the windup.")
NOTE_LIMITS = ("The limits ±1.5 / ±2.5 rad are ours: the paper prints none and chose α \"to avoid reaching the "
               "saturation limit\" (Sec. III). How much they act depends on the step size.")
NOTE_SAMPLED_HF = ("A controller tuned on the paper's continuous-time criterion alone wants a high-frequency gain "
                   "near 1/α (W_u = α is flat). In the 1 kHz loop the plant's gain near π/h is ~1e-8 and |S| = 1, "
                   "so the sampled μ there is the control-effort term α|K_d(e^{jπ})|, and the zero-order hold of a "
                   "fast controller mode adds in phase with the direct feedthrough at z = −1 (|K_d(e^{jπ})| > "
                   "|K(jπ/h)|). Our order-4 μ controllers are therefore tuned on the larger of the continuous and "
                   "the sampled RP μ (docs/design.md, \"Tuned for the loop it runs in\").")
NOTE_PID_TUNING = ("The paper does not say how its PID was tuned; ours minimizes the nominal step IAE within the "
                   "reduced μ controller's own budget (its sensitivity peak and ‖W_u K S‖∞) with ‖W T‖∞ ≤ 1, a "
                   "strong baseline that is not designed for robust performance, so its RP μ exceeds 1.")
NOTE_DSCALE_ORDER = ("Our D-scales are fitted by order-4 rational functions (plant 2 + weights 4 + 2 × 4 = 14 "
                     "states); the paper's higher order comes from MATLAB musyn's D fits.")
NOTE_MUSYN_START = ("Our first D-K value is the H∞ design at a = 0.75, which the paper's MATLAB musyn may start "
                    "differently.")

SPEC_TEXT = f"< {OVERSHOOT_LIMIT_PCT:g} % overshoot, < {SETTLING_LIMIT_S:g} s settling"


@dataclass(frozen=True)
class Claim:
    """One row of the report's table."""

    preset: str
    kind: str
    claim: str
    paper: str
    ours: str
    status: str
    reason: str
    values: Mapping[str, object] = field(default_factory=dict)  # the numbers ``ours`` shows, unrounded
    source: str = ""  # the file the numbers come from
    notes: tuple[str, ...] = ()  # explanations shared with other rows (NOTE_* texts), each printed once

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"claim {self.claim!r}: status {self.status!r}; expected one of {STATUSES}")
        if not self.reason:
            raise ValueError(f"claim {self.claim!r}: empty reason; every row says why")


def fmt(x: float | None, digits: int = 4) -> str:
    """x with `digits` significant digits, "—" for None or NaN."""
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}g}"
