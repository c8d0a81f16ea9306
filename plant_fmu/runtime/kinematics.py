"""Kinematics of the ARAS-Diamond spherical parallel mechanism (all axes through the centre O).

Axes (unit vectors, base frame; docs/model.md "Conventions"): a = (0, 0, 1) the base axis;
c = (sin α cos θ1, sin α sin θ1, cos α) and b = (sin α cos θ2, sin α sin θ2, cos α) at the ends of the
proximal links; d = (sin γ cos φ, sin γ sin φ, cos γ) the tool axis; the loop closes by
b·d = c·d = cos β. Task coordinates X = (φ, γ).

The points a, c, d on the unit sphere form a spherical triangle with sides α (a-c), β (c-d), γ (a-d).
Its angle at a is A = θ1 − φ, so the law of cosines cos β = cos α cos γ + sin α sin γ cos A gives the
inverse kinematics θ1 = φ + A, θ2 = φ − A (the makers' working mode, A in (0, π)). Its angle at c, C,
(cos γ = cos α cos β + sin α sin β cos C) is the elbow: the passive joint about c turns by ψ1 = C − π
(and ψ2 = π − C about b, by the mirror symmetry of the two limbs about the plane of a and d).
Because turning the whole mechanism about a changes nothing but φ, A, C and the joint Jacobian
dθ/dX = [[1, A'(γ)], [1, -A'(γ)]] depend on γ alone.

The triangle degenerates at γ → |α − β| (for α = β: γ → 0, tool axis on the base axis, φ undefined)
and at γ → α + β (proximal and distal links in line, A → 0, A' → ∞). Every function refuses poses
closer than a margin to either end with a `WorkspaceError` naming φ, γ and the margin — never NaN.
"""
from __future__ import annotations

import math
from typing import NamedTuple

__all__ = [
    "WorkspaceError",
    "Axes",
    "workspace_limits",
    "singularity_margins",
    "check_workspace",
    "opening_angle",
    "opening_angle_derivatives",
    "elbow_angle_derivatives",
    "inverse_kinematics",
    "forward_kinematics",
    "joint_jacobian",
    "axes",
    "passive_joint_angles",
    "tool_tip",
]

Vector = tuple[float, float, float]


class WorkspaceError(ValueError):
    """A pose is (or a motion came) closer than the singularity margin to a singularity.

    Attributes: ``phi``, ``gamma`` [rad] of the offending pose, ``margin`` [rad] the margin that was
    violated, ``distance`` [rad] the pose's distance to the nearer singularity (negative: outside).
    """

    def __init__(self, message: str, phi: float, gamma: float, margin: float, distance: float) -> None:
        super().__init__(message)
        self.phi = phi
        self.gamma = gamma
        self.margin = margin
        self.distance = distance


class Axes(NamedTuple):
    """The joint axes a, b, c and the tool axis d, as unit vectors in the base frame."""

    a: Vector
    b: Vector
    c: Vector
    d: Vector


def workspace_limits(alpha: float, beta: float) -> tuple[float, float]:
    """(γ_min, γ_max) = (|α − β|, α + β): the two singular values of the tool's polar angle."""
    return abs(alpha - beta), alpha + beta


def singularity_margins(gamma: float, alpha: float, beta: float) -> tuple[float, float]:
    """Distances [rad] of γ to the lower (γ → |α−β|) and the upper (γ → α+β) singularity."""
    low, high = workspace_limits(alpha, beta)
    return gamma - low, high - gamma


def check_workspace(phi: float, gamma: float, alpha: float, beta: float, margin: float = 0.0) -> None:
    """Raise `WorkspaceError` unless both singularity margins of (φ, γ) exceed `margin` [rad]."""
    low, high = workspace_limits(alpha, beta)
    lower, upper = gamma - low, high - gamma
    if lower > margin and upper > margin:
        return
    if not math.isfinite(gamma):
        raise WorkspaceError(f"pose phi = {phi:.17g} rad, gamma = {gamma:.17g} rad is not finite "
                             f"(singularity margin {margin:.6g} rad)", phi, gamma, margin, -math.inf)
    if lower <= upper:
        name = "gamma -> 0 (tool axis on the base axis)" if low == 0.0 else \
            f"gamma -> |alpha - beta| = {low:.6g} rad"
        distance = lower
    else:
        name = f"gamma -> alpha + beta = {high:.6g} rad (proximal and distal links in line)"
        distance = upper
    raise WorkspaceError(
        f"pose phi = {phi:.6g} rad, gamma = {gamma:.6g} rad ({math.degrees(gamma):.4g} deg) is "
        f"{distance:.6g} rad from the singularity {name}; the singularity margin is {margin:.6g} rad",
        phi, gamma, margin, distance)


def opening_angle(gamma: float, alpha: float, beta: float) -> float:
    """A in (0, π), the angle at a of the triangle (a, c, d): θ1 = φ + A, θ2 = φ − A."""
    cos_a = (math.cos(beta) - math.cos(alpha) * math.cos(gamma)) / (math.sin(alpha) * math.sin(gamma))
    return math.acos(max(-1.0, min(1.0, cos_a)))


def opening_angle_derivatives(gamma: float, alpha: float, beta: float) -> tuple[float, float, float, float]:
    """(cos A, sin A, A', A'') with ' = d/dγ, from the law of cosines (inside the workspace only).

    d(cos A)/dγ = (cos α − cos β cos γ) / (sin α sin² γ), A' = −d(cos A)/dγ / sin A.
    """
    ca, sa, cb = math.cos(alpha), math.sin(alpha), math.cos(beta)
    cg, sg = math.cos(gamma), math.sin(gamma)
    cos_a = (cb - ca * cg) / (sa * sg)
    sin_a = math.sqrt(1.0 - cos_a * cos_a)
    dcos = (ca - cb * cg) / (sa * sg * sg)
    ddcos = (cb * sg * sg - 2.0 * cg * (ca - cb * cg)) / (sa * sg * sg * sg)
    a1 = -dcos / sin_a
    a2 = -ddcos / sin_a - cos_a * dcos * dcos / (sin_a * sin_a * sin_a)
    return cos_a, sin_a, a1, a2


def elbow_angle_derivatives(gamma: float, alpha: float, beta: float) -> tuple[float, float, float, float]:
    """(cos C, sin C, C', C'') for the angle C at c (and at b) of the triangle, ' = d/dγ.

    cos C = (cos γ − cos α cos β) / (sin α sin β), so C' = sin γ / (sin α sin β sin C).
    """
    sasb = math.sin(alpha) * math.sin(beta)
    cg, sg = math.cos(gamma), math.sin(gamma)
    cos_c = (cg - math.cos(alpha) * math.cos(beta)) / sasb
    sin_c = math.sqrt(1.0 - cos_c * cos_c)
    c1 = sg / (sasb * sin_c)
    dsin_c = cos_c * sg / (sasb * sin_c)  # d(sin C)/dγ = -cos C d(cos C)/dγ / sin C
    c2 = (cg * sin_c - sg * dsin_c) / (sasb * sin_c * sin_c)
    return cos_c, sin_c, c1, c2


def inverse_kinematics(phi: float, gamma: float, alpha: float, beta: float,
                       margin: float = 0.0) -> tuple[float, float]:
    """(θ1, θ2) = (φ + A, φ − A) of the tool pose (φ, γ); `WorkspaceError` within `margin`."""
    check_workspace(phi, gamma, alpha, beta, margin)
    opening = opening_angle(gamma, alpha, beta)
    return phi + opening, phi - opening


def forward_kinematics(theta1: float, theta2: float, alpha: float, beta: float,
                       margin: float = 0.0) -> tuple[float, float]:
    """(φ, γ) of the joint angles (θ1, θ2), in the working mode 0 < A = (θ1 − θ2)/2 < π.

    φ = (θ1 + θ2)/2; γ solves cos α cos γ + sin α cos A sin γ = cos β, i.e.
    R cos(γ − δ) = cos β with R = hypot(cos α, sin α cos A), δ = atan2(sin α cos A, cos α). Of its two
    roots the one whose inverse kinematics gives back A is returned (for α = β the other root is
    the singular γ = 0).
    """
    phi = 0.5 * (theta1 + theta2)
    opening = 0.5 * (theta1 - theta2)
    if not 0.0 < opening < math.pi:
        raise WorkspaceError(
            f"joint angles theta1 = {theta1:.6g} rad, theta2 = {theta2:.6g} rad give the opening "
            f"A = (theta1 - theta2)/2 = {opening:.6g} rad; expected 0 < A < pi (the working mode)",
            phi, math.nan, margin, -math.inf)
    ca, sa = math.cos(alpha), math.sin(alpha)
    cos_open = math.cos(opening)
    radius = math.hypot(ca, sa * cos_open)
    ratio = math.cos(beta) / radius
    if ratio > 1.0:
        raise WorkspaceError(
            f"joint angles theta1 = {theta1:.6g} rad, theta2 = {theta2:.6g} rad (A = {opening:.6g} "
            f"rad) cannot close the loop: no tool axis d with b.d = c.d = cos(beta)",
            phi, math.nan, margin, -math.inf)
    delta = math.atan2(sa * cos_open, ca)
    spread = math.acos(ratio)
    low, high = workspace_limits(alpha, beta)
    best = None
    for gamma in (delta + spread, delta - spread):
        if low < gamma < high:
            error = abs(opening_angle(gamma, alpha, beta) - opening)
            if error < 1e-8 and (best is None or error < best[0]):
                best = (error, gamma)
    if best is None:
        raise WorkspaceError(
            f"joint angles theta1 = {theta1:.6g} rad, theta2 = {theta2:.6g} rad give no tool axis "
            f"inside the workspace {low:.6g} < gamma < {high:.6g} rad", phi, math.nan, margin, -math.inf)
    gamma = best[1]
    check_workspace(phi, gamma, alpha, beta, margin)
    return phi, gamma


def joint_jacobian(phi: float, gamma: float, alpha: float,
                   beta: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """dθ/dX = [[1, A'], [1, −A']] (rows θ1, θ2; columns φ, γ); φ only names the pose in errors,
    since the Jacobian depends on γ alone."""
    check_workspace(phi, gamma, alpha, beta)
    a1 = opening_angle_derivatives(gamma, alpha, beta)[2]
    return (1.0, a1), (1.0, -a1)


def axes(phi: float, gamma: float, alpha: float, beta: float) -> Axes:
    """The unit axes a, b, c, d of the pose (φ, γ)."""
    theta1, theta2 = inverse_kinematics(phi, gamma, alpha, beta)
    sa, ca = math.sin(alpha), math.cos(alpha)
    return Axes(
        a=(0.0, 0.0, 1.0),
        b=(sa * math.cos(theta2), sa * math.sin(theta2), ca),
        c=(sa * math.cos(theta1), sa * math.sin(theta1), ca),
        d=(math.sin(gamma) * math.cos(phi), math.sin(gamma) * math.sin(phi), math.cos(gamma)),
    )


def passive_joint_angles(phi: float, gamma: float, alpha: float, beta: float) -> tuple[float, float, float]:
    """(ψ1, ψ2, ψ3) [rad]: the passive joints about c, b and d.

    Each is the signed angle, about the joint's axis, from the y axis of the link frame before the
    joint to that of the link after it (link frames of the README: y = p × q / |p × q|):
    ψ1 about c from proximal_1 to distal_1, ψ2 about b from proximal_2 to distal_2, ψ3 about d from
    distal_1 to distal_2.
    """
    a, b, c, d = axes(phi, gamma, alpha, beta)
    psi1 = _signed_angle(_unit(_cross(a, c)), _unit(_cross(c, d)), c)
    psi2 = _signed_angle(_unit(_cross(a, b)), _unit(_cross(b, d)), b)
    psi3 = _signed_angle(_unit(_cross(c, d)), _unit(_cross(b, d)), d)
    return psi1, psi2, psi3


def tool_tip(phi: float, gamma: float, insertion_depth: float) -> Vector:
    """Tool tip [m]: the point at `insertion_depth` from O along −d, i.e. on the far side of the
    remote centre of motion from the mechanism (into the eye). Depth 0 puts the tip at O."""
    sg = math.sin(gamma)
    return (-insertion_depth * sg * math.cos(phi), -insertion_depth * sg * math.sin(phi),
            -insertion_depth * math.cos(gamma))


def _cross(u: Vector, v: Vector) -> Vector:
    return (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])


def _unit(u: Vector) -> Vector:
    norm = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    return (u[0] / norm, u[1] / norm, u[2] / norm)


def _signed_angle(u: Vector, v: Vector, axis: Vector) -> float:
    cross = _cross(u, v)
    return math.atan2(cross[0] * axis[0] + cross[1] * axis[1] + cross[2] * axis[2],
                      u[0] * v[0] + u[1] * v[1] + u[2] * v[2])
