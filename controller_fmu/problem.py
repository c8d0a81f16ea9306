"""The controller design problem: per channel a nominal plant, an uncertainty weight, perturbed plants.

`DesignProblem` is the contract between identification (which produces the models) and synthesis
(H-infinity, mu by D-K, reduction), and `paper_problem` builds it from the paper's printed models
(Eq. 3) and uncertainty weights (Eq. 6).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import control

__all__ = [
    "SynthesisError",
    "ChannelProblem",
    "DesignProblem",
    "CHANNEL_NAMES",
    "PAPER_ALPHA",
    "paper_problem",
]

#: Channel 1 is phi, channel 2 is gamma (docs/interfaces.md).
CHANNEL_NAMES: tuple[str, str] = ("phi", "gamma")

#: W_u = alpha of the paper's final designs (Sec. III): 0.018 for channel 1, 0.02 for channel 2.
PAPER_ALPHA: Mapping[str, float] = {"phi": 0.018, "gamma": 0.02}


class SynthesisError(ValueError):
    """A design problem violates an assumption of the synthesis (the message names channel and cause)."""


@dataclass(frozen=True)
class ChannelProblem:
    """One SISO channel: nominal plant G, multiplicative weight W, perturbed plants and W_s, W_u settings."""

    name: str  # "phi" (channel 1) or "gamma" (channel 2)
    G: control.TransferFunction  # nominal plant model
    W: control.TransferFunction  # multiplicative uncertainty weight
    perturbed: tuple = ()  # the perturbed plant models (control.TransferFunction)
    alpha: float = 0.018  # W_u = alpha
    a_hinf: float = 1.0  # W_s(a) coefficient for H-infinity (paper 1)
    a_mu: float = 0.75  # W_s(a) coefficient for mu (paper 0.75)

    def __post_init__(self) -> None:
        if self.name not in CHANNEL_NAMES:
            raise SynthesisError(
                f"channel name {self.name!r} is not one of {CHANNEL_NAMES}"
            )
        for label, value in (("alpha", self.alpha), ("a_hinf", self.a_hinf), ("a_mu", self.a_mu)):
            if not (isinstance(value, (int, float)) and value > 0 and value < float("inf")):
                raise SynthesisError(
                    f"channel {self.name!r}: {label} must be a finite positive number; got {value!r}"
                )
        for label, sys in (("G", self.G), ("W", self.W)):
            _require_siso_tf(sys, f"channel {self.name!r}: {label}")
        if not isinstance(self.perturbed, tuple):
            raise SynthesisError(
                f"channel {self.name!r}: perturbed must be a tuple of transfer functions; "
                f"got {type(self.perturbed).__name__}"
            )
        for index, sys in enumerate(self.perturbed):
            _require_siso_tf(sys, f"channel {self.name!r}: perturbed[{index}]")


@dataclass(frozen=True)
class DesignProblem:
    """Both channels of a preset plus a record of where the models came from."""

    preset: str  # "paper" | "identified"
    channels: tuple  # (ChannelProblem phi, ChannelProblem gamma)
    source: dict = field(default_factory=dict)  # equations, FMU hash, seed ...

    def __post_init__(self) -> None:
        names = tuple(getattr(ch, "name", None) for ch in self.channels)
        if names != CHANNEL_NAMES:
            raise SynthesisError(
                f"design problem {self.preset!r}: channels must be named {CHANNEL_NAMES} in that "
                f"order; got {names}"
            )

    def channel(self, name: str) -> ChannelProblem:
        """The channel called ``name`` ("phi" or "gamma")."""
        for ch in self.channels:
            if ch.name == name:
                return ch
        raise SynthesisError(f"design problem {self.preset!r} has no channel {name!r}")


def _require_siso_tf(sys: object, what: str) -> None:
    if not isinstance(sys, control.TransferFunction):
        raise SynthesisError(f"{what} must be a control.TransferFunction; got {type(sys).__name__}")
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise SynthesisError(f"{what} must be SISO; got {sys.noutputs}x{sys.ninputs}")
    if not sys.isctime():
        raise SynthesisError(f"{what} must be continuous-time; got sampling time {sys.dt}")


def _paper_models() -> dict[str, tuple[control.TransferFunction, control.TransferFunction]]:
    """Eq. 3 (nominal plants) and Eq. 6 (uncertainty weights) of the paper."""
    G1 = control.tf([25.86], [1.0, 9.058, 32.32])
    G2 = control.tf([25.47], [1.0, 8.432, 25.47])
    W1 = control.tf([0.7556, 0.7556 * 0.0017], [1.0, 11.71])
    W2 = control.tf([0.4228, 0.4228 * 0.0024], [1.0, 9.225])
    return {"phi": (G1, W1), "gamma": (G2, W2)}


def paper_problem(perturbed: Mapping[str, Sequence] | Sequence | None = None) -> DesignProblem:
    """The paper's problem: G1, G2 of Eq. 3, W1, W2 of Eq. 6, alpha = 0.018 / 0.02, a = 1 / 0.75.

    The paper does not print its 15 perturbed models; pass ours (identified from the perturbed robot
    FMUs) as ``{"phi": [...], "gamma": [...]}`` or as a pair of sequences. Without them the problem
    has no perturbed models and only nominal checks can be made.
    """
    models = _paper_models()
    if perturbed is None:
        per_channel = {name: () for name in CHANNEL_NAMES}
        origin = "none given"
    elif isinstance(perturbed, Mapping):
        missing = [name for name in CHANNEL_NAMES if name not in perturbed]
        if missing:
            raise SynthesisError(f"paper_problem: perturbed models lack channel(s) {missing}")
        per_channel = {name: tuple(perturbed[name]) for name in CHANNEL_NAMES}
        origin = "given"
    else:
        seq = tuple(perturbed)
        if len(seq) != 2:
            raise SynthesisError(
                f"paper_problem: perturbed must hold 2 channels (phi, gamma); got {len(seq)}"
            )
        per_channel = dict(zip(CHANNEL_NAMES, (tuple(seq[0]), tuple(seq[1])), strict=False))
        origin = "given"
    channels = tuple(
        ChannelProblem(
            name=name,
            G=models[name][0],
            W=models[name][1],
            perturbed=per_channel[name],
            alpha=PAPER_ALPHA[name],
            a_hinf=1.0,
            a_mu=0.75,
        )
        for name in CHANNEL_NAMES
    )
    source = {
        "nominal": "paper Eq. 3 (G1, G2)",
        "uncertainty_weight": "paper Eq. 6 (W1, W2)",
        "alpha": "paper Sec. III (0.018, 0.02), kept: the paper's design problem, whose numbers are stated at it "
                 "(eyecosim design --tune-alpha chooses alpha by co-simulation instead)",
        "a": "paper Sec. III (1, H-infinity) and Sec. IV (0.75, mu)",
        "perturbed": origin,
    }
    return DesignProblem(preset="paper", channels=channels, source=source)
