"""Saturated step of the sampled loop: how much of the overshoot under a command limit is windup.

The report's check of a cause (the large-step rows): the controller FMUs run K(s) discretized by exact
zero-order hold at h, the command goes through the saturation and is held over the step
(`controller_fmu.sampled`). `saturated_step` simulates that
loop on a linear plant: x_{k+1} = Ad x_k + Bd e_k, u_k = C x_k + D e_k, the plant driven by
sat(u_k). With `hold_slow` the controller is split (block-diagonal real Schur form) into its slow
modes (|pole| < `SLOW_MODE`: the performance weight's near-integrator) and the rest, and the slow
states are held while the command is clipped — conditional integration. The difference between the
two overshoots is what the slow modes' windup adds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import schur, solve_sylvester

from controller_fmu.loops import StateSpaceData, as_ss
from controller_fmu.sampled import zoh

__all__ = ["SLOW_MODE", "SaturatedStep", "saturated_step", "windup_table"]

#: Controller modes slower than this [rad/s] count as integrating: the loops cross over at ~5 rad/s
#: (the inner loop's ωn = √Kp ≈ 5–6 rad/s), so such a mode changes by less than 1/5 over the loop's
#: time constant and acts as the integral action; the performance weights put theirs at ~1e-3 rad/s.
SLOW_MODE = 1.0


@dataclass(frozen=True)
class SaturatedStep:
    """Step of the sampled loop with a command limit: overshoot [%], share of samples clipped."""

    overshoot_pct: float
    clipped_fraction: float
    slow_modes: int


def _split_slow(sys, slow: float):
    """(A, B, C, D, n_slow): K in a basis where the first n_slow states are its modes with |pole| <
    slow and the others are decoupled from them (block-diagonal by a Sylvester equation)."""
    data = as_ss(sys)
    A, B, C, D = data.A, data.B, data.C, data.D
    if A.shape[0] == 0:
        return A, B, C, D, 0
    T, Z, n_slow = schur(A, output="real", sort=lambda re, im: math.hypot(re, im) < slow)
    B, C = Z.T @ B, C @ Z
    if 0 < n_slow < A.shape[0]:
        X = solve_sylvester(T[:n_slow, :n_slow], -T[n_slow:, n_slow:], -T[:n_slow, n_slow:])
        M = np.eye(A.shape[0])
        M[:n_slow, n_slow:] = X
        Minv = np.eye(A.shape[0])
        Minv[:n_slow, n_slow:] = -X
        T, B, C = Minv @ T @ M, Minv @ B, C @ M
    return T, B, C, D, n_slow


def saturated_step(plant, controller, h: float, step: float, limit: float, *, hold_slow: bool = False,
                   t_end: float = 3.0) -> SaturatedStep:
    """The sampled loop's response to r = `step` (≠ 0) from rest over `t_end` [s], the command clipped to
    ±`limit` (math.inf: no limit); `hold_slow`: the controller's slow modes stand still while clipped."""
    if not (step != 0.0 and math.isfinite(step) and limit > 0.0 and h > 0.0 and t_end >= h):
        raise ValueError(f"saturated_step: step = {step!r}, limit = {limit!r}, h = {h!r}, t_end = {t_end!r}; "
                         f"expected a finite step != 0, limit > 0 and t_end >= h > 0")
    A, B, C, D, n_slow = _split_slow(controller, SLOW_MODE)
    Kd = zoh(StateSpaceData(A, B, C, D), h)
    Gd = zoh(plant, h)
    Ak, Bk, Ck, Dk = Kd.A, Kd.B[:, 0], Kd.C[0], float(Kd.D[0, 0])
    Ag, Bg, Cg = Gd.A, Gd.B[:, 0], Gd.C[0]
    x, xg = np.zeros(Ak.shape[0]), np.zeros(Ag.shape[0])
    steps = int(round(t_end / h))
    peak, clipped = 0.0, 0
    for _ in range(steps):
        y = float(Cg @ xg)
        peak = max(peak, math.copysign(1.0, step) * y)
        e = step - y
        u = float(Ck @ x) + Dk * e
        held = min(limit, max(-limit, u))
        new = Ak @ x + Bk * e
        if held != u:
            clipped += 1
            if hold_slow:
                new[:n_slow] = x[:n_slow]
        x, xg = new, Ag @ xg + Bg * held
    return SaturatedStep(max(0.0, 100.0 * (peak - abs(step)) / abs(step)), clipped / steps, n_slow)


def windup_table(plants: dict, controllers: dict, steps: dict, limits, h: float,
                 t_end: float = 3.0) -> dict[tuple[str, str, str], dict[str, float]]:
    """{(controller, channel, limit label): {"free", "clipped", "held"} overshoots [%]} for every
    controller {name: {channel: K}}, channel plant {channel: G}, step {channel: r} and limit label
    ("1.5", ...: a float as text)."""
    table = {}
    for name, per_channel in controllers.items():
        for channel, K in per_channel.items():
            G, r = plants[channel], steps[channel]
            free = saturated_step(G, K, h, r, math.inf, t_end=t_end).overshoot_pct
            for label in limits:
                limit = float(label)
                table[(name, channel, label)] = {
                    "free": free, "clipped": saturated_step(G, K, h, r, limit, t_end=t_end).overshoot_pct,
                    "held": saturated_step(G, K, h, r, limit, hold_slow=True, t_end=t_end).overshoot_pct}
    return table
