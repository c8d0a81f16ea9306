"""The paper's inner loop: inverse dynamics control (IDC) plus PD in task space (Fig. 2).

    τ = J⁻ᵀ ( M̂ (Kp (X* − X) − Kd Ẋ) + Ĉ Ẋ + Ĝ ),   X* = X0 + u,

computed with the robot's NOMINAL parameters (hats) while the simulated robot may be perturbed.
On the nominal robot M Ẍ + C Ẋ + G = Jᵀ τ then reduces exactly to Ẍ = Kp (X* − X) − Kd Ẋ: two
decoupled channels Kp_i / (s² + Kd_i s + Kp_i) from u_i to y_i = X_i − X0_i. The nominal model has no
friction and no torque limit (those are the real robot's, unknown to the controller).

J = dθ/dX = [[1, A'], [1, −A']], so Jᵀ τ = F is solved in closed form:
τ1 = (F_φ + F_γ/A')/2, τ2 = (F_φ − F_γ/A')/2.
"""
from __future__ import annotations

import math
from typing import Mapping

from .dynamics import FastDynamics, LinkFactors

__all__ = [
    "DEFAULT_KP",
    "DEFAULT_KD",
    "pd_acceleration",
    "task_to_joint_torque",
    "InverseDynamicsController",
    "GRAVITY_RATE",
    "CORIOLIS_RATE_MARGIN",
    "VISCOUS_RATE",
    "TORQUE_RATE",
    "inertia_scales",
    "closed_loop_rate",
]

#: Default PD gains per channel (φ, γ): the denominators of the paper's Eq. (3).
DEFAULT_KP = (32.32, 25.47)
DEFAULT_KD = (9.058, 8.432)


def pd_acceleration(phi: float, gamma: float, phi_dot: float, gamma_dot: float, target_phi: float,
                    target_gamma: float, kp: tuple[float, float],
                    kd: tuple[float, float]) -> tuple[float, float]:
    """The commanded task acceleration Kp (X* − X) − Kd Ẋ [rad/s^2]."""
    return (kp[0] * (target_phi - phi) - kd[0] * phi_dot,
            kp[1] * (target_gamma - gamma) - kd[1] * gamma_dot)


def task_to_joint_torque(force_phi: float, force_gamma: float, a_prime: float) -> tuple[float, float]:
    """τ = J⁻ᵀ F for J = [[1, A'], [1, −A']] (A' = dA/dγ ≠ 0 inside the workspace)."""
    ratio = force_gamma / a_prime
    return 0.5 * (force_phi + ratio), 0.5 * (force_phi - ratio)


class InverseDynamicsController:
    """IDC + PD with the model `nominal` (a `FastDynamics`) and per-channel gains."""

    def __init__(self, nominal: FastDynamics, kp: tuple[float, float] = DEFAULT_KP,
                 kd: tuple[float, float] = DEFAULT_KD) -> None:
        self.nominal = nominal
        self.kp = (float(kp[0]), float(kp[1]))
        self.kd = (float(kd[0]), float(kd[1]))

    def torque(self, geo: tuple, phi: float, gamma: float, phi_dot: float, gamma_dot: float,
               target_phi: float, target_gamma: float) -> tuple[float, float]:
        """Actuator torques (τ1, τ2) [N m] at the state, `geo` = `FastGeometry.evaluate(φ, γ)`."""
        acc_phi, acc_gamma = pd_acceleration(phi, gamma, phi_dot, gamma_dot, target_phi, target_gamma,
                                             self.kp, self.kd)
        m11, m12, m22, h1, h2 = self.nominal.terms(geo, phi_dot, gamma_dot)
        return task_to_joint_torque(m11 * acc_phi + m12 * acc_gamma + h1,
                                    m12 * acc_phi + m22 * acc_gamma + h2, geo[2])


# -- the rate bound of the substep rule (docs/model.md, "Substep rule") ----------------------------
# Bounds on the fastest |λ| of the linearised dynamics (x = (X, Ẋ), x' = (Ẋ, Ẍ)) of the NOMINAL robot
# over its workspace, from the data sheet (diamond.toml); tests/test_plant_model.py checks that
# `closed_loop_rate` bounds the Jacobian's spectral radius on a workspace grid, for the paper's robots
# and for factors, gains, margins, speeds, torques and friction at the ends of their ranges.

#: [1/s] sup of sqrt|eig(M⁻¹ ∂G/∂X)| at rest, down to a singularity margin of 0.001 rad (16.6 1/s).
GRAVITY_RATE = 20.0
#: [rad] Coriolis rate <= CORIOLIS_RATE_MARGIN / singularity_margin · (|φ̇| + |γ̇|): M'/M grows as
#: 1/(distance to γ = α + β); the sampled coefficient is 0.36–0.7 rad.
CORIOLIS_RATE_MARGIN = 1.0
#: [1/s per N m s/rad] sup of |eig(M⁻¹ Jᵀ diag(b) J)| / max(b) (392 on the workspace grid).
VISCOUS_RATE = 450.0
#: [1/s per sqrt(N m)] torque-mode rate <= TORQUE_RATE · sqrt(max|τ| / margin): the pose dependence
#: of M⁻¹ Jᵀ τ, which grows as 1/(distance to γ = α + β).
TORQUE_RATE = 10.0


def inertia_scales(factors: Mapping[str, LinkFactors] | None) -> tuple[float, float, float]:
    """(low, high, gravity) with low·M̂ ⪯ M ⪯ high·M̂ and |G| <= gravity·|Ĝ| in the sense of each link's
    share: a link's inertia about O is f_I·I_com + f_m·f_L²·(point mass part), both positive
    semi-definite, and its gravity moment scales with f_m·f_L. None (or {}) is the nominal robot."""
    low, high, gravity = 1.0, 1.0, 1.0
    if factors:
        low = min(min(f.inertia, f.mass * f.com * f.com) for f in factors.values())
        high = max(max(f.inertia, f.mass * f.com * f.com) for f in factors.values())
        gravity = max(f.mass * f.com for f in factors.values())
        low, high, gravity = min(low, 1.0), max(high, 1.0), max(gravity, 1.0)
    return low, high, gravity


def closed_loop_rate(kp: tuple[float, float], kd: tuple[float, float], setpoint: bool, gravity_on: bool,
                     scales: tuple[float, float, float], viscous: float, margin: float, speed: float,
                     torque: float) -> float:
    """A bound [1/s] on the fastest |λ| of the linearised robot + inner loop, for the substep rule.

    Sum of: the PD loop μ·max(Kd) + sqrt(μ·max(Kp)) with μ = 1/low >= |eig(M⁻¹M̂)| (setpoint mode;
    |s|² <= μ·Kp + |s|·μ·Kd for s² + s·μKd + μKp), gravity GRAVITY_RATE·sqrt(gravity/low),
    Coriolis CORIOLIS_RATE_MARGIN/margin·(high/low)·speed, viscous friction VISCOUS_RATE·viscous/low
    and the torque term TORQUE_RATE·sqrt(torque/(low·margin)). `scales` from `inertia_scales`,
    `viscous` the largest viscous coefficient, `speed` = |φ̇| + |γ̇|, `torque` the largest |τ|
    commanded in torque mode (0 in setpoint mode).
    """
    low, high, gravity = scales
    mu = 1.0 / low
    rate = 0.0
    if setpoint:
        rate += mu * max(kd[0], kd[1], 0.0) + math.sqrt(mu * max(kp[0], kp[1], 0.0))
    if gravity_on:
        rate += GRAVITY_RATE * math.sqrt(gravity * mu)
    rate += CORIOLIS_RATE_MARGIN / margin * high * mu * speed
    rate += VISCOUS_RATE * viscous * mu
    rate += TORQUE_RATE * math.sqrt(torque * mu / margin)
    return rate
