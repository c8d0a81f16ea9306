"""The paper's facts, in one place: its numbers (references only), its thresholds, its experiment.

Bataleblu, Motaharifar, Abedlu, Taghirad: *Robust H∞ Control of a 2RT Parallel Robot For Eye
Surgery*. Everything the report compares against comes from here; every number of ours is computed
in the run. The thresholds of Sec. V / Fig. 12 are owned by `controller_fmu.printed` (the design
judges the printed controllers with them) and the controller names and presets by
`controller_fmu.design`; this module re-exports them so that the study has one place to look.
"""
from __future__ import annotations

from controller_fmu.design import CONTROLLER_NAMES, PRESETS
from controller_fmu.printed import PAPER_CLAIMS

__all__ = ["TITLE", "AUTHORS", "PAPER", "CONTROLLER_TITLES", "CHANNEL_SYMBOLS", "CONTROLLER_NAMES", "PRESETS", "OVERSHOOT_LIMIT_PCT", "SETTLING_LIMIT_S",
           "RP_MU_LIMIT", "WT_PEAK_ABOUT", "SPEC_CONTROLLERS", "ROBOTS", "meets_step_spec"]

TITLE = "Robust H∞ Control of a 2RT Parallel Robot For Eye Surgery"
AUTHORS = "Bataleblu, Motaharifar, Abedlu, Taghirad"

#: Per channel, the paper's numbers (Sec. V; Figs. 8, 12): γ_opt, the D-K peak μ at the first and last
#: iteration and the iterations, the order of the full μ controller (the reduced one is 4).
PAPER: dict[str, dict[str, float | int]] = {
    "phi": {"gamma": 0.9987, "mu_initial": 1.197, "mu_final": 0.892, "mu_iterations": 3, "order_full": 27,
            "order_reduced": 4},
    "gamma": {"gamma": 0.9953, "mu_initial": 1.072, "mu_final": 0.833, "mu_iterations": 4, "order_full": 24,
              "order_reduced": 4},
}

#: How the report names the controllers and channels in words.
CONTROLLER_TITLES = {"Hinf": "H∞", "MuFull": "full-order μ", "MuReduced": "reduced μ (order 4)",
                     "MuPaper": "printed μ (Eq. 15–16)", "PID": "PID"}
CHANNEL_SYMBOLS = {"phi": "φ", "gamma": "γ"}

#: Fig. 8: ‖W T‖∞ of the H∞ loop on φ is "about 0.45"; γ's plot is "very similar".
WT_PEAK_ABOUT = 0.45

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
