"""The paper's facts, in one place: its numbers (references only), its thresholds, its experiment.

Bataleblu, Motaharifar, Abedlu, Taghirad: *Robust H∞ Control of a 2RT Parallel Robot For Eye
Surgery*. Everything the report compares against comes from here; every number of ours is computed
in the run. The thresholds of Sec. V / Fig. 12 are owned by `controller_fmu.printed` (the design
judges the printed controllers with them), the controller names, presets and the numbers the design
summary compares against by `controller_fmu.design` (a lower layer: it may not import the study); this
module re-exports them and adds the rest, so that the study has one place to look and every number
is written once.
"""
from __future__ import annotations

from controller_fmu.design import CONTROLLER_NAMES, PAPER_REFERENCE, PRESETS
from controller_fmu.printed import PAPER_CLAIMS

__all__ = ["TITLE", "AUTHORS", "PAPER", "CONTROLLER_TITLES", "CHANNEL_SYMBOLS", "CONTROLLER_NAMES", "PRESETS", "OVERSHOOT_LIMIT_PCT", "SETTLING_LIMIT_S",
           "RP_MU_LIMIT", "WT_PEAK_ABOUT", "SPEC_CONTROLLERS", "ROBOTS", "meets_step_spec"]

TITLE = "Robust H∞ Control of a 2RT Parallel Robot For Eye Surgery"
AUTHORS = "Bataleblu, Motaharifar, Abedlu, Taghirad"

# The paper's Sec. V numbers the design already compares against live in `controller_fmu.design`
# (PAPER_REFERENCE: γ_opt, the D-K peak μ at the first and last iteration, the full order, ‖WT‖ about
# 0.45); the study adds the ones only the report uses, so that every number is written once.
_ITERATIONS = {"phi": 3, "gamma": 4}  # Sec. V: D-K iterations to the final μ
_REDUCED_ORDER = 4  # Sec. V: the reduced μ controllers' order

#: Per channel, the paper's numbers (Sec. V; Figs. 8, 12): γ_opt, the D-K peak μ at the first and last
#: iteration and the iterations, the orders of the full and the reduced μ controller.
PAPER: dict[str, dict[str, float | int]] = {
    channel: {"gamma": ref["gamma"], "mu_initial": ref["mu_initial"], "mu_final": ref["mu_final"],
              "mu_iterations": _ITERATIONS[channel], "order_full": ref["order_full"], "order_reduced": _REDUCED_ORDER}
    for channel, ref in PAPER_REFERENCE.items()}

#: How the report names the controllers and channels in words.
CONTROLLER_TITLES = {"Hinf": "H∞", "MuFull": "full-order μ", "MuReduced": "reduced μ (order 4)",
                     "MuPaper": "printed μ (Eq. 15–16)", "PID": "PID"}
CHANNEL_SYMBOLS = {"phi": "φ", "gamma": "γ"}

#: Fig. 8: ‖W T‖∞ of the H∞ loop on φ is "about 0.45"; γ's plot is "very similar".
WT_PEAK_ABOUT: float = PAPER_REFERENCE["phi"]["wt_peak_about"]

#: Sec. V: the H∞ and reduced μ controllers give less than this overshoot [%] and 2 % settling time [s]
#: on the perturbed robots; Fig. 12: their RP μ stays below this.
OVERSHOOT_LIMIT_PCT: float = PAPER_CLAIMS["overshoot_pct_below"]
SETTLING_LIMIT_S: float = PAPER_CLAIMS["settling_time_below_s"]
RP_MU_LIMIT: float = PAPER_CLAIMS["rp_mu_below"]

#: The controllers the paper claims the step specification for.
SPEC_CONTROLLERS = ("Hinf", "MuReduced")

#: Sec. II: the nominal robot and the fifteen perturbed models.
ROBOTS = 16


def meets_step_spec(overshoot_pct: float, settling_time_s: float) -> bool:
    """Sec. V's specification: overshoot below 20 % and 2 % settling below 1 s (NaN: never settled)."""
    return overshoot_pct < OVERSHOOT_LIMIT_PCT and settling_time_s < SETTLING_LIMIT_S
