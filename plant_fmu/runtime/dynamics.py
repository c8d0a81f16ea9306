"""Rigid-body dynamics of the ARAS-Diamond in task coordinates X = (φ, γ):

    M(X) Ẍ + C(X, Ẋ) Ẋ + G(X) = J(X)ᵀ τ,

with τ the actuator torques on θ1, θ2 and J = dθ/dX. Two formulations, tested against each other:

`plant_fmu.reference_dynamics.ReferenceDynamics` (not shipped in the FMU: the tests' reference) — general and plain: each link's rotation matrix R_i from its frame
(z = axis p, y = p × q/|p × q|, x = y × p; README), inertia about O by the parallel-axis theorem
I_O = I_com + m (|ρ|² E − ρ ρᵀ), angular velocities ω_i = vee(Ṙ_i R_iᵀ) and the Jacobians J_ωi from
exact Taylor jets (`taylor.py`), M = Σ J_ωᵢᵀ R I_O Rᵀ J_ωᵢ, velocity terms by Newton–Euler about the
fixed point O, C Ẋ = Σ J_ωᵢᵀ (I_i J̇_ωᵢ Ẋ + ω_i × I_i ω_i), and G = ∇V, V = −Σ m_i gᵀ R_i ρ_i.

`FastDynamics` — the same physics reduced by the mechanism's structure (derivation in docs/model.md):
  * M depends on γ only (turning the mechanism about a changes no inertia about O);
  * proximal links turn about their fixed axis a: ω = θ̇ a, so they add J_zz,O θ̇²/2;
  * a distal link turns with ω = θ̇ a + ψ̇ c; expressed in its own frame a = (sin α cos C, ∓sin α
    sin C, cos α) with C the elbow angle, ψ̇ = ±C'(γ) γ̇, so its energy is a quadratic in cos C;
  * parameters enter linearly: each robot is 11 inertia and 3 gravity coefficients, so one geometric
    evaluation serves the perturbed robot and the nominal IDC model alike;
  * C Ẋ from M' = dM/dγ by the Christoffel symbols (only ∂/∂γ ≠ 0):
    (C Ẋ)_φ = γ̇ (M'_φφ φ̇ + M'_φγ γ̇), (C Ẋ)_γ = (M'_γγ γ̇² − M'_φφ φ̇²)/2;
  * every centre of mass is a fixed combination k_a a + k_b b + k_c c + k_d d of the axes, so
    V = −gᵀ(k_b b + k_c c + k_d d) + const and G is a few products of sines and cosines.

Perturbations: per link, factors on the mass, the CoM distance and the inertia about the CoM
(`LinkFactors`); gravity can be switched off.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, NamedTuple

from .datasheet import LINK_NAMES, Datasheet, LinkData
from .kinematics import check_workspace

__all__ = [
    "LinkFactors",
    "perturbed_links",
    "DynamicsCoefficients",
    "dynamics_coefficients",
    "FastGeometry",
    "FastDynamics",
    "make_terms_evaluator",
]

Matrix2 = tuple[tuple[float, float], tuple[float, float]]


class LinkFactors(NamedTuple):
    """Perturbation factors of one link: on its mass, its CoM distance and its inertia about the CoM."""

    mass: float = 1.0
    com: float = 1.0
    inertia: float = 1.0


def perturbed_links(datasheet: Datasheet,
                    factors: Mapping[str, LinkFactors] | None = None) -> tuple[LinkData, ...]:
    """The data sheet's links with the given factors applied (missing links keep factors 1)."""
    factors = factors or {}
    unknown = sorted(set(factors) - set(LINK_NAMES))
    if unknown:
        raise ValueError(f"perturbation factors for unknown link(s) {unknown}; expected names from "
                         f"{list(LINK_NAMES)}")
    links = []
    for link in datasheet.links:
        f = LinkFactors(*factors.get(link.name, LinkFactors()))
        links.append(LinkData(
            name=link.name, axis=link.axis, toward=link.toward,
            mass=link.mass * f.mass,
            com_distance=link.com_distance * f.com,
            com_arc=link.com_arc,
            inertia_com=tuple(moment * f.inertia for moment in link.inertia_com),
        ))
    return tuple(links)


# --------------------------------------------------------------------------------------------------
# The fast formulation.

@dataclass(frozen=True)
class DynamicsCoefficients:
    """The 14 numbers through which one robot's parameters enter the fast dynamics.

    With w = cos C: M_φφ = m0 + m1 w + m2 w²; M_φγ = A'(n0 + n1 w + n2 w²) + C'(f0 + f1 w);
    M_γγ = A'² M_φφ + 2 A' C'(e0 + e1 w) + C'² hz; V = −gᵀ(k_b b + k_c c + k_d d) + const, stored as
    kb = k_b sin α, kc = k_c sin α, kd = k_d (zero when gravity is off).
    """

    m0: float
    m1: float
    m2: float
    n0: float
    n1: float
    n2: float
    e0: float
    e1: float
    f0: float
    f1: float
    hz: float
    kb: float
    kc: float
    kd: float
    k_const: float  # k_a gᵀa + cos α (k_b + k_c) g_z: the constant part of −V


def dynamics_coefficients(datasheet: Datasheet, factors: Mapping[str, LinkFactors] | None = None,
                          gravity_on: bool = True) -> DynamicsCoefficients:
    """The coefficients of the (perturbed) robot: link inertias about O in their own frames and the
    first moments m L of the links (docs/model.md, "Fast formulation")."""
    sa, ca = math.sin(datasheet.proximal_arc), math.cos(datasheet.proximal_arc)
    sb, cb = math.sin(datasheet.distal_arc), math.cos(datasheet.distal_arc)
    inertia = {}
    moment = {}
    for link in perturbed_links(datasheet, factors):
        s, c = math.sin(link.com_arc), math.cos(link.com_arc)
        ml2 = link.mass * link.com_distance ** 2
        ixx, iyy, izz = link.inertia_com
        inertia[link.name] = (ixx + ml2 * c * c, iyy + ml2, izz + ml2 * s * s, -ml2 * s * c)
        moment[link.name] = (link.mass * link.com_distance * s, link.mass * link.com_distance * c)
    jz_p1 = inertia["proximal_1"][2]
    jz_p2 = inertia["proximal_2"][2]
    q = {}
    for name in ("distal_1", "distal_2"):
        jxx, jyy, jzz, jxz = inertia[name]
        q[name] = (jyy * sa * sa + jzz * ca * ca, 2.0 * jxz * sa * ca, (jxx - jyy) * sa * sa)
    q1, q2 = q["distal_1"], q["distal_2"]
    jzz1, jxz1 = inertia["distal_1"][2], inertia["distal_1"][3]
    jzz2, jxz2 = inertia["distal_2"][2], inertia["distal_2"][3]

    # Centres of mass: proximal μ(sδ (p − cos α a)/sin α + cδ a) with p = c or b; distal
    # μ(sδ (d − cos β p)/sin β + cδ p) with p = c or b (μ sδ, μ cδ = moment[...]).
    k_a = k_b = k_c = k_d = 0.0
    ms, mc = moment["proximal_1"]
    k_c += ms / sa
    k_a += mc - ms * ca / sa
    ms, mc = moment["proximal_2"]
    k_b += ms / sa
    k_a += mc - ms * ca / sa
    ms, mc = moment["distal_1"]
    k_d += ms / sb
    k_c += mc - ms * cb / sb
    ms, mc = moment["distal_2"]
    k_d += ms / sb
    k_b += mc - ms * cb / sb
    gx, gy, gz = datasheet.gravity if gravity_on else (0.0, 0.0, 0.0)
    return DynamicsCoefficients(
        m0=jz_p1 + jz_p2 + q1[0] + q2[0], m1=q1[1] + q2[1], m2=q1[2] + q2[2],
        n0=jz_p1 - jz_p2 + q1[0] - q2[0], n1=q1[1] - q2[1], n2=q1[2] - q2[2],
        e0=ca * (jzz1 + jzz2), e1=sa * (jxz1 + jxz2),
        f0=ca * (jzz1 - jzz2), f1=sa * (jxz1 - jxz2),
        hz=jzz1 + jzz2,
        kb=k_b * sa if gravity_on else 0.0,
        kc=k_c * sa if gravity_on else 0.0,
        kd=k_d if gravity_on else 0.0,
        k_const=(k_a + ca * (k_b + k_c)) * gz,
    )


class FastGeometry:
    """The geometric part of the fast dynamics, shared by every parameter set of one mechanism."""

    __slots__ = ("alpha", "beta", "gravity", "evaluate")

    def __init__(self, datasheet: Datasheet) -> None:
        self.alpha = datasheet.proximal_arc
        self.beta = datasheet.distal_arc
        self.gravity = datasheet.gravity
        self.evaluate = self._make_evaluate()

    def _make_evaluate(self):
        alpha, beta = self.alpha, self.beta
        sa, ca, cb = math.sin(alpha), math.cos(alpha), math.cos(beta)
        sasb = sa * math.sin(beta)
        cb_ca, ca_cb = cb - ca, ca - cb
        k_low = 2.0 * math.sin(0.5 * (alpha - beta)) ** 2
        low, high = abs(alpha - beta), alpha + beta
        sin, cos, sqrt = math.sin, math.cos, math.sqrt

        def evaluate(phi: float, gamma: float) -> tuple:
            """(w, w', A', A'', C', C'', sin φ, cos φ, sin γ, cos γ, cos A, sin A) at the pose.

            w = cos C; ' = d/dγ. `WorkspaceError` outside the open workspace (never NaN).
            Differences of nearly equal cosines are written with s = sin(γ/2) (1 − cos γ = 2 s²),
            so that the small quantities near γ → |α − β| keep their relative accuracy.
            """
            if not low < gamma < high:
                check_workspace(phi, gamma, alpha, beta)
            cg = cos(gamma)
            sg = sin(gamma)
            half = sin(0.5 * gamma)
            half2 = half * half
            # opening angle A at a: cos A = (cos β − cos α cos γ)/(sin α sin γ)
            sa_sg = sa * sg
            cos_a = (cb_ca + 2.0 * ca * half2) / sa_sg
            sin_a = sqrt(1.0 - cos_a * cos_a)
            # d(cos A)/dγ = (cos α − cos β cos γ)/(sin α sin² γ); its derivative's numerator
            # cos β sin² γ − 2 cos γ (cos α − cos β cos γ) = 4 cos β s⁴ − 2 cos γ (cos α − cos β)
            dcos = (ca_cb + 2.0 * cb * half2) / (sa_sg * sg)
            ddcos = (4.0 * cb * half2 * half2 - 2.0 * cg * ca_cb) / (sa_sg * sg * sg)
            a1 = -dcos / sin_a
            a2 = (-ddcos - cos_a * a1 * a1) / sin_a
            # elbow angle C at c: cos C = (cos γ − cos α cos β)/(sin α sin β); 1 − cos C in closed form
            one_minus_w = (2.0 * half2 - k_low) / sasb
            w = 1.0 - one_minus_w
            sin_c = sqrt(one_minus_w * (2.0 - one_minus_w))
            dw = -sg / sasb
            c1 = -dw / sin_c
            c2 = (cg * sin_c + sg * w * dw / sin_c) / (sasb * sin_c * sin_c)
            return w, dw, a1, a2, c1, c2, sin(phi), cos(phi), sg, cg, cos_a, sin_a

        return evaluate


class FastDynamics:
    """Fast formulation for simulation (same interface as `ReferenceDynamics`, plus M' and C)."""

    def __init__(self, datasheet: Datasheet, factors: Mapping[str, LinkFactors] | None = None,
                 gravity_on: bool = True, geometry: FastGeometry | None = None) -> None:
        self.datasheet = datasheet
        self.geometry = geometry or FastGeometry(datasheet)
        self.coefficients = dynamics_coefficients(datasheet, factors, gravity_on)
        self.gravity = datasheet.gravity if gravity_on else (0.0, 0.0, 0.0)

    def terms(self, geo: tuple, phi_dot: float, gamma_dot: float) -> tuple:
        """(M_φφ, M_φγ, M_γγ, h_φ, h_γ) with h = C Ẋ + G, from `FastGeometry.evaluate` output."""
        k = self.coefficients
        w, dw, a1, a2, c1, c2, sp, cp, sg, cg, cos_a, sin_a = geo
        m11 = k.m0 + w * (k.m1 + k.m2 * w)
        p = k.n0 + w * (k.n1 + k.n2 * w)
        fr = k.f0 + k.f1 * w
        e = k.e0 + k.e1 * w
        m12 = a1 * p + c1 * fr
        m22 = a1 * a1 * m11 + 2.0 * a1 * c1 * e + c1 * c1 * k.hz
        d11 = dw * (k.m1 + 2.0 * k.m2 * w)
        d12 = a2 * p + a1 * dw * (k.n1 + 2.0 * k.n2 * w) + c2 * fr + c1 * k.f1 * dw
        d22 = (2.0 * a1 * a2 * m11 + a1 * a1 * d11 + 2.0 * (a2 * c1 + a1 * c2) * e
               + 2.0 * a1 * c1 * k.e1 * dw + 2.0 * c1 * c2 * k.hz)
        h1 = gamma_dot * (d11 * phi_dot + d12 * gamma_dot)
        h2 = 0.5 * (d22 * gamma_dot * gamma_dot - d11 * phi_dot * phi_dot)
        g1, g2 = self._gravity(geo)
        return m11, m12, m22, h1 + g1, h2 + g2

    def _gravity(self, geo: tuple) -> tuple[float, float]:
        k = self.coefficients
        gx, gy, gz = self.gravity
        w, dw, a1, a2, c1, c2, sp, cp, sg, cg, cos_a, sin_a = geo
        st1, ct1 = sp * cos_a + cp * sin_a, cp * cos_a - sp * sin_a
        st2, ct2 = sp * cos_a - cp * sin_a, cp * cos_a + sp * sin_a
        gc = k.kc * (gy * ct1 - gx * st1)  # k_c g·∂c/∂θ1
        gb = k.kb * (gy * ct2 - gx * st2)  # k_b g·∂b/∂θ2
        g1 = -(gc + gb + k.kd * sg * (gy * cp - gx * sp))
        g2 = -(a1 * (gc - gb) + k.kd * (cg * (gx * cp + gy * sp) - gz * sg))
        return g1, g2

    def mass_matrix(self, phi: float, gamma: float) -> Matrix2:
        """M(γ) [kg m^2] (φ only names the pose in errors: M does not depend on it)."""
        m11, m12, m22, _, _ = self.terms(self.geometry.evaluate(phi, gamma), 0.0, 0.0)
        return (m11, m12), (m12, m22)

    def mass_matrix_derivative(self, phi: float, gamma: float) -> Matrix2:
        """M'(γ) = dM/dγ [kg m^2/rad]."""
        k = self.coefficients
        w, dw, a1, a2, c1, c2 = self.geometry.evaluate(phi, gamma)[:6]
        m11 = k.m0 + w * (k.m1 + k.m2 * w)
        p = k.n0 + w * (k.n1 + k.n2 * w)
        fr = k.f0 + k.f1 * w
        e = k.e0 + k.e1 * w
        d11 = dw * (k.m1 + 2.0 * k.m2 * w)
        d12 = a2 * p + a1 * dw * (k.n1 + 2.0 * k.n2 * w) + c2 * fr + c1 * k.f1 * dw
        d22 = (2.0 * a1 * a2 * m11 + a1 * a1 * d11 + 2.0 * (a2 * c1 + a1 * c2) * e
               + 2.0 * a1 * c1 * k.e1 * dw + 2.0 * c1 * c2 * k.hz)
        return (d11, d12), (d12, d22)

    def coriolis_matrix(self, phi: float, gamma: float, phi_dot: float, gamma_dot: float) -> Matrix2:
        """C(X, Ẋ) from the Christoffel symbols of M(γ): C_kj = Σ_i Γ_kji Ẋ_i (so Ṁ − 2C is skew)."""
        (d11, d12), (_, d22) = self.mass_matrix_derivative(phi, gamma)
        # Γ_kji = (∂_i M_kj + ∂_j M_ki − ∂_k M_ij)/2 with only ∂_γ = M' nonzero.
        c11 = 0.5 * d11 * gamma_dot
        c12 = 0.5 * d11 * phi_dot + d12 * gamma_dot
        c21 = -0.5 * d11 * phi_dot
        c22 = 0.5 * d22 * gamma_dot
        return (c11, c12), (c21, c22)

    def velocity_terms(self, phi: float, gamma: float, phi_dot: float, gamma_dot: float) -> tuple[float, float]:
        """C(X, Ẋ) Ẋ [N m]."""
        (d11, d12), (_, d22) = self.mass_matrix_derivative(phi, gamma)
        return (gamma_dot * (d11 * phi_dot + d12 * gamma_dot),
                0.5 * (d22 * gamma_dot * gamma_dot - d11 * phi_dot * phi_dot))

    def gravity_vector(self, phi: float, gamma: float) -> tuple[float, float]:
        """G(X) = ∂V/∂X [N m]."""
        return self._gravity(self.geometry.evaluate(phi, gamma))

    def potential_energy(self, phi: float, gamma: float) -> float:
        """V = −gᵀ Σ mᵢ (CoM of link i) [J], the same zero as `ReferenceDynamics`."""
        k = self.coefficients
        gx, gy, gz = self.gravity
        geo = self.geometry.evaluate(phi, gamma)
        sp, cp, sg, cg, cos_a, sin_a = geo[6:]
        st1, ct1 = sp * cos_a + cp * sin_a, cp * cos_a - sp * sin_a
        st2, ct2 = sp * cos_a - cp * sin_a, cp * cos_a + sp * sin_a
        # −V = k_const + kc (gx cos θ1 + gy sin θ1) + kb (gx cos θ2 + gy sin θ2) + kd g·d
        return -(k.k_const + k.kc * (gx * ct1 + gy * st1) + k.kb * (gx * ct2 + gy * st2)
                 + k.kd * (sg * (gx * cp + gy * sp) + gz * cg))

    def kinetic_energy(self, phi: float, gamma: float, phi_dot: float, gamma_dot: float) -> float:
        """T = Ẋᵀ M(γ) Ẋ / 2 [J]."""
        (m11, m12), (_, m22) = self.mass_matrix(phi, gamma)
        return 0.5 * (m11 * phi_dot * phi_dot + 2.0 * m12 * phi_dot * gamma_dot + m22 * gamma_dot * gamma_dot)


def _same_geometry(robot: FastDynamics, model: FastDynamics) -> FastDynamics:
    """``model``, after checking it shares the robot's geometry and gravity (one evaluation serves both)."""
    if model.datasheet.proximal_arc != robot.datasheet.proximal_arc or \
            model.datasheet.distal_arc != robot.datasheet.distal_arc:
        raise ValueError("make_terms_evaluator: robot and model must have the same geometry (alpha, beta)")
    if model.gravity != robot.gravity:
        raise ValueError("make_terms_evaluator: robot and model must have the same gravity setting")
    return model


def _constants(k: DynamicsCoefficients) -> tuple[float, ...]:
    """One parameter set's 14 coefficients and the doubles used in M' (make_terms_evaluator)."""
    return (k.m0, k.m1, k.m2, k.n0, k.n1, k.n2, k.e0, k.e1, k.f0, k.f1, k.hz, k.kb, k.kc, k.kd,
            2.0 * k.m2, 2.0 * k.n2, 2.0 * k.e1, 2.0 * k.hz)


def make_terms_evaluator(robot: FastDynamics, model: FastDynamics | None = None):
    """The simulation's hot path: one function of (φ, γ, φ̇, γ̇) returning
    (M_φφ, M_φγ, M_γγ, h_φ, h_γ, A', M̂_φφ, M̂_φγ, M̂_γγ, ĥ_φ, ĥ_γ), h = C Ẋ + G, for the robot and (hats)
    for the model (the nominal one of the IDC; default: the robot), from ONE geometric evaluation:
    `FastGeometry.evaluate` and `FastDynamics.terms` (tested equal) on local constants, in one
    function because it runs four times per RK4 step."""
    model = _same_geometry(robot, robot if model is None else model)
    alpha, beta = robot.datasheet.proximal_arc, robot.datasheet.distal_arc
    sa, ca, cb = math.sin(alpha), math.cos(alpha), math.cos(beta)
    sasb = sa * math.sin(beta)
    cb_ca, ca_cb = cb - ca, ca - cb
    k_low = 2.0 * math.sin(0.5 * (alpha - beta)) ** 2
    low, high = abs(alpha - beta), alpha + beta
    sin, cos, sqrt = math.sin, math.cos, math.sqrt
    gx, gy, gz = robot.gravity
    (m0, m1, m2, n0, n1, n2, e0, e1, f0, f1, hz, kb, kc, kd,
     two_m2, two_n2, two_e1, two_hz) = _constants(robot.coefficients)
    (qm0, qm1, qm2, qn0, qn1, qn2, qe0, qe1, qf0, qf1, qhz, qkb, qkc, qkd,
     two_qm2, two_qn2, two_qe1, two_qhz) = _constants(model.coefficients)

    def robot_and_model_terms(phi, gamma, phi_dot, gamma_dot):
        if not low < gamma < high:
            check_workspace(phi, gamma, alpha, beta)
        # geometry (FastGeometry.evaluate)
        cg, sg = cos(gamma), sin(gamma)
        half = sin(0.5 * gamma)
        half2 = half * half
        sa_sg = sa * sg
        cos_a = (cb_ca + 2.0 * ca * half2) / sa_sg
        sin_a = sqrt(1.0 - cos_a * cos_a)
        dcos = (ca_cb + 2.0 * cb * half2) / (sa_sg * sg)
        ddcos = (4.0 * cb * half2 * half2 - 2.0 * cg * ca_cb) / (sa_sg * sg * sg)
        a1 = -dcos / sin_a
        a2 = (-ddcos - cos_a * a1 * a1) / sin_a
        one_minus_w = (2.0 * half2 - k_low) / sasb
        w = 1.0 - one_minus_w
        sin_c = sqrt(one_minus_w * (2.0 - one_minus_w))
        dw = -sg / sasb
        c1 = -dw / sin_c
        c2 = (cg * sin_c + sg * w * dw / sin_c) / (sasb * sin_c * sin_c)
        sp, cp = sin(phi), cos(phi)
        # products shared by both parameter sets
        a1a1, a1c1, c1c1 = a1 * a1, a1 * c1, c1 * c1
        a1a2 = 2.0 * a1 * a2
        mixed = 2.0 * (a2 * c1 + a1 * c2)
        a1c1dw, c1c2 = a1c1 * dw, c1 * c2
        a1dw, c1dw = a1 * dw, c1 * dw
        st1, ct1 = sp * cos_a + cp * sin_a, cp * cos_a - sp * sin_a
        st2, ct2 = sp * cos_a - cp * sin_a, cp * cos_a + sp * sin_a
        gc1 = gy * ct1 - gx * st1
        gb2 = gy * ct2 - gx * st2
        gd_phi = sg * (gy * cp - gx * sp)
        gd_gamma = cg * (gx * cp + gy * sp) - gz * sg
        pd2, gd2, pdgd = phi_dot * phi_dot, gamma_dot * gamma_dot, phi_dot * gamma_dot
        # the robot
        m11 = m0 + w * (m1 + m2 * w)
        p = n0 + w * (n1 + n2 * w)
        fr = f0 + f1 * w
        e = e0 + e1 * w
        d11 = dw * (m1 + two_m2 * w)
        d12 = a2 * p + a1dw * (n1 + two_n2 * w) + c2 * fr + c1dw * f1
        d22 = a1a2 * m11 + a1a1 * d11 + mixed * e + two_e1 * a1c1dw + two_hz * c1c2
        # the model
        qm11 = qm0 + w * (qm1 + qm2 * w)
        qp = qn0 + w * (qn1 + qn2 * w)
        qfr = qf0 + qf1 * w
        qe = qe0 + qe1 * w
        qd11 = dw * (qm1 + two_qm2 * w)
        qd12 = a2 * qp + a1dw * (qn1 + two_qn2 * w) + c2 * qfr + c1dw * qf1
        qd22 = a1a2 * qm11 + a1a1 * qd11 + mixed * qe + two_qe1 * a1c1dw + two_qhz * c1c2
        return (m11, a1 * p + c1 * fr, a1a1 * m11 + 2.0 * a1c1 * e + c1c1 * hz,
                d11 * pdgd + d12 * gd2 - (kc * gc1 + kb * gb2 + kd * gd_phi),
                0.5 * (d22 * gd2 - d11 * pd2) - (a1 * (kc * gc1 - kb * gb2) + kd * gd_gamma),
                a1,
                qm11, a1 * qp + c1 * qfr, a1a1 * qm11 + 2.0 * a1c1 * qe + c1c1 * qhz,
                qd11 * pdgd + qd12 * gd2 - (qkc * gc1 + qkb * gb2 + qkd * gd_phi),
                0.5 * (qd22 * gd2 - qd11 * pd2) - (a1 * (qkc * gc1 - qkb * gb2) + qkd * gd_gamma))

    return robot_and_model_terms
