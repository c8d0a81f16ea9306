"""`ReferenceDynamics`: the general, plain formulation of the robot's rigid-body dynamics, the
reference `plant_fmu.runtime.dynamics.FastDynamics` is tested against (not shipped in the FMU).

Each link's rotation matrix R_i from its frame (z = axis p, y = p × q/|p × q|, x = y × p; README),
inertia about O by the parallel-axis theorem I_O = I_com + m (|ρ|² E − ρ ρᵀ), angular velocities
ω_i = vee(Ṙ_i R_iᵀ) and the Jacobians J_ωi from exact Taylor jets (`taylor.py`),
M = Σ J_ωᵢᵀ R I_O Rᵀ J_ωᵢ, velocity terms by Newton–Euler about the fixed point O,
C Ẋ = Σ J_ωᵢᵀ (I_i J̇_ωᵢ Ẋ + ω_i × I_i ω_i), and G = ∇V, V = −Σ m_i gᵀ R_i ρ_i.
"""
from __future__ import annotations

import math
from typing import Mapping

from . import taylor
from .runtime.datasheet import Datasheet
from .runtime.dynamics import LinkFactors, Matrix2, perturbed_links
from .runtime.kinematics import check_workspace

__all__ = ["ReferenceDynamics"]


def _cross(u, v):
    return (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])


def _dot(u, v):
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def _matvec(m, v):
    return tuple(_dot(row, v) for row in m)


def _matmul(p, q):
    return tuple(tuple(sum(p[i][k] * q[k][j] for k in range(3)) for j in range(3)) for i in range(3))


def _transpose(m):
    return tuple(tuple(m[j][i] for j in range(3)) for i in range(3))


def _vee(w):
    """The axial vector of the skew-symmetric part of a 3x3 matrix."""
    return (0.5 * (w[2][1] - w[1][2]), 0.5 * (w[0][2] - w[2][0]), 0.5 * (w[1][0] - w[0][1]))


def _link_frame(p, q):
    """Rotation matrix (columns x, y, z) of the frame z = p, y = p × q/|p × q|, x = y × p."""
    n = _cross(p, q)
    norm = taylor.sqrt(_dot(n, n))
    y = (n[0] / norm, n[1] / norm, n[2] / norm)
    x = _cross(y, p)
    return ((x[0], y[0], p[0]), (x[1], y[1], p[1]), (x[2], y[2], p[2]))


def _coefficient(m, which):
    """Matrix of one Taylor coefficient (0, 1 or 2) of a matrix of jets."""
    attribute = ("c0", "c1", "c2")[which]
    return tuple(tuple(getattr(entry, attribute) if isinstance(entry, taylor.Jet)
                       else (entry if which == 0 else 0.0) for entry in row) for row in m)


class ReferenceDynamics:
    """General formulation (rotation matrices, exact jets): clarity over speed; the test oracle."""

    def __init__(self, datasheet: Datasheet, factors: Mapping[str, LinkFactors] | None = None,
                 gravity_on: bool = True) -> None:
        self.datasheet = datasheet
        self.alpha = datasheet.proximal_arc
        self.beta = datasheet.distal_arc
        self.gravity = datasheet.gravity if gravity_on else (0.0, 0.0, 0.0)
        self.links = perturbed_links(datasheet, factors)
        self._com = []  # ρ in the link frame
        self._inertia_o = []  # I_O in the link frame
        for link in self.links:
            s, c = math.sin(link.com_arc), math.cos(link.com_arc)
            rho = (link.com_distance * s, 0.0, link.com_distance * c)
            rho2 = _dot(rho, rho)
            inertia = tuple(
                tuple((link.inertia_com[i] if i == j else 0.0)
                      + link.mass * ((rho2 if i == j else 0.0) - rho[i] * rho[j]) for j in range(3))
                for i in range(3))
            self._com.append(rho)
            self._inertia_o.append(inertia)

    def _frames(self, phi, gamma):
        """Rotation matrices of the four links (floats or jets), in LINK_NAMES order."""
        sa, ca = math.sin(self.alpha), math.cos(self.alpha)
        # cos β − cos α cos γ written without cancellation near γ = 0: (cos β − cos α) + 2 cos α sin²(γ/2)
        half = taylor.sin(0.5 * gamma)
        numerator = (math.cos(self.beta) - ca) + 2.0 * ca * half * half
        cos_open = numerator / (sa * taylor.sin(gamma))
        opening = taylor.acos(cos_open)
        theta1, theta2 = phi + opening, phi - opening
        a = (0.0, 0.0, 1.0)
        b = (sa * taylor.cos(theta2), sa * taylor.sin(theta2), ca)
        c = (sa * taylor.cos(theta1), sa * taylor.sin(theta1), ca)
        d = (taylor.sin(gamma) * taylor.cos(phi), taylor.sin(gamma) * taylor.sin(phi), taylor.cos(gamma))
        named = {"a": a, "b": b, "c": c, "d": d}
        return [_link_frame(named[link.axis], named[link.toward]) for link in self.links]

    def _motion(self, phi, gamma, phi_dot, gamma_dot):
        """Per link (R, ω, ω̇ at Ẍ = 0) along the straight path X + Ẋ t."""
        check_workspace(phi, gamma, self.alpha, self.beta)
        frames = self._frames(taylor.Jet(phi, phi_dot), taylor.Jet(gamma, gamma_dot))
        motion = []
        for frame in frames:
            r0, r1, r2 = (_coefficient(frame, k) for k in range(3))
            r0t = _transpose(r0)
            omega = _vee(_matmul(r1, r0t))
            omega_dot = _vee(_matmul(tuple(tuple(2.0 * x for x in row) for row in r2), r0t))
            motion.append((r0, omega, omega_dot))
        return motion

    def _world_inertia(self, index, rotation):
        return _matmul(_matmul(rotation, self._inertia_o[index]), _transpose(rotation))

    def angular_velocities(self, phi: float, gamma: float, phi_dot: float,
                           gamma_dot: float) -> dict[str, tuple[float, float, float]]:
        """{link name: ω [rad/s] in the base frame}."""
        motion = self._motion(phi, gamma, phi_dot, gamma_dot)
        return {link.name: m[1] for link, m in zip(self.links, motion, strict=False)}

    def kinetic_energy(self, phi: float, gamma: float, phi_dot: float, gamma_dot: float) -> float:
        """T = Σ ωᵢᵀ I_O,i ωᵢ / 2 [J]."""
        total = 0.0
        for index, (rotation, omega, _) in enumerate(self._motion(phi, gamma, phi_dot, gamma_dot)):
            total += 0.5 * _dot(omega, _matvec(self._world_inertia(index, rotation), omega))
        return total

    def potential_energy(self, phi: float, gamma: float) -> float:
        """V = −Σ mᵢ gᵀ Rᵢ ρᵢ [J] (zero at O)."""
        check_workspace(phi, gamma, self.alpha, self.beta)
        return self._potential(self._frames(phi, gamma))

    def _potential(self, frames):
        total = 0.0
        for link, rho, frame in zip(self.links, self._com, frames, strict=False):
            total = total - link.mass * _dot(self.gravity, _matvec(frame, rho))
        return total

    def mass_matrix(self, phi: float, gamma: float) -> Matrix2:
        """M(X) = Σ J_ωᵢᵀ (R I_O Rᵀ) J_ωᵢ [kg m^2]."""
        columns = [self._motion(phi, gamma, 1.0, 0.0), self._motion(phi, gamma, 0.0, 1.0)]
        entries = [[0.0, 0.0], [0.0, 0.0]]
        for index in range(len(self.links)):
            inertia = self._world_inertia(index, columns[0][index][0])
            for j in range(2):
                for k in range(2):
                    entries[j][k] += _dot(columns[j][index][1], _matvec(inertia, columns[k][index][1]))
        return (entries[0][0], entries[0][1]), (entries[1][0], entries[1][1])

    def velocity_terms(self, phi: float, gamma: float, phi_dot: float, gamma_dot: float) -> tuple[float, float]:
        """C(X, Ẋ) Ẋ [N m] by Newton–Euler about O projected on the J_ωᵢ (Kane's equations)."""
        jacobians = [self._motion(phi, gamma, 1.0, 0.0), self._motion(phi, gamma, 0.0, 1.0)]
        motion = self._motion(phi, gamma, phi_dot, gamma_dot)
        result = [0.0, 0.0]
        for index, (rotation, omega, omega_dot) in enumerate(motion):
            inertia = self._world_inertia(index, rotation)
            moment = _matvec(inertia, omega_dot)
            gyro = _cross(omega, _matvec(inertia, omega))
            torque = (moment[0] + gyro[0], moment[1] + gyro[1], moment[2] + gyro[2])
            for j in range(2):
                result[j] += _dot(jacobians[j][index][1], torque)
        return result[0], result[1]

    def gravity_vector(self, phi: float, gamma: float) -> tuple[float, float]:
        """G(X) = ∂V/∂X [N m], differentiated exactly with jets."""
        check_workspace(phi, gamma, self.alpha, self.beta)
        d_phi = self._potential(self._frames(taylor.Jet(phi, 1.0), taylor.Jet(gamma, 0.0)))
        d_gamma = self._potential(self._frames(taylor.Jet(phi, 0.0), taylor.Jet(gamma, 1.0)))
        return taylor.first(d_phi), taylor.first(d_gamma)
