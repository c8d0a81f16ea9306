"""The report's verdict: five sentences computed from the claim rows (the paper preset's), then the
claim counts, so the summary at the top can never say more than the rows below it show."""
from __future__ import annotations

from typing import Sequence

from .claims import NOTE_GRAVITY_START, NOTE_LIMITS, NOTE_WINDUP, STATUSES, Claim
from .paper import CONTROLLER_NAMES, OVERSHOOT_LIMIT_PCT, ROBOTS, RP_MU_LIMIT, SETTLING_LIMIT_S

__all__ = ["verdict", "sentences", "counts", "SETUP_NOTES"]

#: The shared notes that mark a row as differing because of the study's set-up (the gravity sag of a
#: perturbed robot started at the operating point, our ±1.5 rad limit and its windup on large steps),
#: not because our reproduction disagrees with the paper.
SETUP_NOTES = (NOTE_GRAVITY_START, NOTE_LIMITS, NOTE_WINDUP)

# How the design rows are named in a sentence.
_DESIGN_NAMES = {"hinf_gamma": "γ_opt", "wt_peak": "‖WT‖∞", "hinf_rp": "H∞ missing robust performance",
                 "mu_history": "the D-K μ", "mu_order": "the full μ controller's order",
                 "mu_reduced_rp": "the order-4 μ controller's RP μ"}


def _channel(claim: Claim) -> str:
    return "γ" if "channel γ" in claim.claim else "φ"


def _names(items: Sequence[str]) -> str:
    items = list(items)
    if not items:
        return "none"
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def _status_counts(rows: Sequence[Claim]) -> str:
    setup = sum(1 for c in rows if c.status == "differs" and any(n in SETUP_NOTES for n in c.notes))
    parts = []
    for st in STATUSES:
        n = sum(1 for c in rows if c.status == st)
        if st == "differs":
            parts += [f"{n - setup} differ from the paper", f"{setup} differ because of the study's set-up"]
        else:
            parts.append(f"{n} {st}")
    return ", ".join(parts)


def counts(claims: Sequence[Claim]) -> str:
    """'paper: 17 reproduced, 2 better, 3 differ from the paper, 4 differ because of the study's set-up,
    …; identified: …' (set-up: the rows with a `SETUP_NOTES` note)."""
    return "; ".join(f"{preset}: " + _status_counts([c for c in claims if c.preset == preset])
                     for preset in dict.fromkeys(c.preset for c in claims))


def _levels(claim: Claim) -> list[str]:
    """The saturation levels a step-specification row covers ('X, saturation none / 2.5: ...')."""
    return claim.claim.split(", saturation ", 1)[-1].split(":", 1)[0].split(" / ")


def _meeting(rows: Sequence[Claim]) -> tuple[list[str], list[str]]:
    """(controllers meeting the specification at every saturation level, those that do not)."""
    controllers = list(dict.fromkeys(c.claim.split(",")[0] for c in rows))
    ok = [n for n in controllers if all(c.status == "reproduced" for c in rows if c.claim.split(",")[0] == n)]
    return ok, [n for n in controllers if n not in ok]


def _design_sentence(of) -> str:
    design = [c for kind in _DESIGN_NAMES for c in of(kind)]
    agree = [c for c in design if c.status in ("reproduced", "better")]
    differ: dict[str, list[str]] = {}
    for c in design:
        if c.status == "differs":
            differ.setdefault(_DESIGN_NAMES[c.kind], []).append(_channel(c))
    named = [f"{name} ({', '.join(channels)})" for name, channels in differ.items()]
    return (f"On the paper's own models (Eq. 3, 6) our H∞ and μ designs agree with {len(agree)} of its "
            f"{len(design)} design results or do better" + (f"; they differ in {_names(named)}" if named else "")
            + ".")


def _printed_sentence(of) -> str:
    parts = []
    for c in of("printed_rp"):
        eq = "Cμ1 (Eq. 15)" if _channel(c) == "φ" else "Cμ2 (Eq. 16)"
        parts.append(f"the printed {eq} " + ("meets the paper's claims" if c.status == "reproduced" else
                                             f"does not (RP μ, overshoot, settling: {c.ours})"))
    return (_names(parts)[0].upper() + _names(parts)[1:] + ".") if parts else "The printed controllers were not analysed."


def _robot_sentence(of) -> str:
    spec = f"< {OVERSHOOT_LIMIT_PCT:g} % overshoot and < {SETTLING_LIMIT_S:g} s settling"
    rest_ok, rest_bad = _meeting(of("step_specs_settled"))
    large = of("step_specs_large")
    large_ok, _ = _meeting(large)
    unlimited_ok, _ = _meeting([c for c in large if "none" in _levels(c)])
    paper_ok, _ = _meeting(of("step_specs"))
    if not of("step_specs_settled"):
        return f"The from-rest study was not run; started at the operating point, {_names(paper_ok)} meet {spec}."
    windup = any(NOTE_WINDUP in c.notes for c in large)
    gravity = any(NOTE_GRAVITY_START in c.notes for c in of("step_specs"))
    return (f"On the {ROBOTS} nonlinear robots started from rest, {_names(rest_ok)} meet {spec} at every "
            f"saturation level and {_names(rest_bad)} do not; with the largest steps the workspace allows "
            f"{_names(large_ok)} do at every level ({_names(unlimited_ok)} without a limit"
            + ("; under the limits their slow modes wind up" if windup else "") + "), and started at the operating "
            f"point (our reading of the paper's experiment) {_names(paper_ok)} do"
            + (" (the gravity sag of the perturbed robots)" if gravity else "") + ".")


def _sampled_sentence(of) -> str:
    over_continuous, over_sampled = set(), set()
    for c in of("rp_sampled"):
        for name, value in c.values.get("sampled", {}).items():
            if value >= RP_MU_LIMIT:
                (over_continuous if c.values.get("continuous", {}).get(name, 0.0) >= RP_MU_LIMIT else over_sampled).add(name)
    if not of("rp_sampled"):
        return "The 1 kHz sampled loop was not analysed."
    over_sampled -= over_continuous
    return (f"In the 1 kHz loop the robust-performance μ exceeds 1 for {_names(sorted(over_continuous))} (already "
            f"in continuous time)" + (f" and for {_names(sorted(over_sampled))} (only sampled)" if over_sampled else "")
            + ".")


def _pid_sentence(of) -> str:
    rows = of("pid_vs_mu")
    if not rows:
        return "PID was not compared."
    better = [_channel(c) for c in rows if "pid" in c.values and c.values["pid"]["iae"] < c.values["mu"]["iae"]]
    robust = [name for name in CONTROLLER_NAMES
              if of("rp_sampled") and all(c.values.get("continuous", {}).get(name, 2.0) < RP_MU_LIMIT for c in of("rp_sampled"))]
    return (f"Our PID baseline tracks with less error (median IAE, Fig. 14) than the reduced μ controller on "
            f"{_names(better) if better else 'no channel'}, but by robust-performance μ in continuous "
            f"time only {_names(robust)} stay below 1 on both channels.")


def sentences(claims: Sequence[Claim]) -> list[str]:
    """The five sentences of the verdict (the paper preset's rows): design, printed controllers, the robot,
    the 1 kHz loop, PID."""
    def of(kind: str) -> list[Claim]:
        return [c for c in claims if c.kind == kind and c.preset == "paper"]

    return [_design_sentence(of), _printed_sentence(of), _robot_sentence(of), _sampled_sentence(of), _pid_sentence(of)]


def verdict(claims: Sequence[Claim]) -> list[str]:
    """The summary: the five sentences as five bullets ("- …"), then the claim counts of every preset."""
    return [f"- {sentence}" for sentence in sentences(claims)] + [f"Claims by status — {counts(claims)}."]
