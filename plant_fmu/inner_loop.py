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

from .dynamics import FastDynamics

__all__ = [
    "DEFAULT_KP",
    "DEFAULT_KD",
    "pd_acceleration",
    "task_to_joint_torque",
    "InverseDynamicsController",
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
