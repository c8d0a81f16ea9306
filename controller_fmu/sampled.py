"""Robust-performance mu of the sampled-data loop: the ZOH controller with the ZOH plant at step h.

The controller FMUs run K(s) discretized by exact zero-order hold at the communication step h
(docs/interfaces.md), and the robot sees the held command: the loop the robot is in is therefore
u = K_d(z) (r - y), y = G_d(z) u with K_d, G_d the ZOH discretizations. Its loop functions
S_d = 1/(1 + G_d K_d), T_d = G_d K_d S_d, K_d S_d are evaluated at z = e^{jwh} on a grid up to the
Nyquist frequency pi/h, and the weights W, W_s, W_u (frequency-domain specifications) at s = jw, so that

    mu_d(w) = |W T_d| + sqrt(|W_s S_d|^2 + |W_u K_d S_d|^2)

is the continuous closed form (`mu.rp_mu`) with the sampled loop in place of the continuous one. A
controller mode above pi/h has no meaning in such a loop (ZOH turns it into a one-sample-delayed
gain), which is why the design ships none (`reduction.residualize_fast_modes`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from .loops import StateSpaceData, as_ss, feedback_matrix, freqresp
from .problem import ChannelProblem, SynthesisError
from .weights import effort_weight, performance_weight

__all__ = [
    "DESIGN_SAMPLE_TIME",
    "nyquist_frequency",
    "zoh",
    "discrete_freqresp",
    "sampled_grid",
    "sampled_is_stable",
    "SampledMuAnalysis",
    "sampled_rp_mu",
    "sampled_peak_terms",
    "SampledRpMuGrid",
    "SampledLoopFamily",
]

#: The sample time [s] the controllers are designed for: the paper scenarios' 1 kHz loop.
DESIGN_SAMPLE_TIME: float = 1e-3


def _check_h(h: float) -> float:
    if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
        raise SynthesisError(f"sample time h is {h!r}; expected a finite number > 0 [s]")
    return float(h)


def nyquist_frequency(h: float) -> float:
    """pi/h [rad/s]: the highest frequency a loop sampled every ``h`` seconds can represent."""
    return math.pi / _check_h(h)


def zoh(sys, h: float) -> StateSpaceData:
    """Exact zero-order-hold discretization (Ad, Bd, C, D) of a continuous system at step ``h``.

    [Ad Bd; 0 I] = expm([A B; 0 0] h): the input is held constant over each step.
    """
    data = as_ss(sys)
    h = _check_h(h)
    n, m = data.B.shape
    if n == 0:
        return data
    block = np.zeros((n + m, n + m))
    block[:n, :n] = data.A * h
    block[:n, n:] = data.B * h
    phi = expm(block)
    return StateSpaceData(phi[:n, :n], phi[:n, n:], data.C.copy(), data.D.copy())


def discrete_freqresp(sys: StateSpaceData, omega: np.ndarray, h: float) -> np.ndarray:
    """C (zI - Ad)^-1 Bd + D at z = e^{jwh} of a discrete SISO system, shape (len(omega),)."""
    omega = np.asarray(omega, dtype=float)
    d = complex(sys.D[0, 0])
    if sys.order == 0:
        return np.full(omega.shape, d, dtype=complex)
    z = np.exp(1j * omega * _check_h(h))
    eye = np.eye(sys.order)
    lhs = z[:, None, None] * eye[None] - sys.A[None]
    sol = np.linalg.solve(lhs, np.broadcast_to(sys.B, (omega.size,) + sys.B.shape))
    return np.einsum("n,knm->k", sys.C[0], sol) + d


def sampled_grid(h: float, points: int = 600, low: float = 1e-4) -> np.ndarray:
    """Log-spaced grid [rad/s] from ``low`` up to the Nyquist frequency pi/h (the last point)."""
    return np.logspace(np.log10(low), np.log10(nyquist_frequency(h)), points)


def sampled_is_stable(plant, controller, h: float) -> bool:
    """True when the sampled loop u = K_d (r - y), y = G_d u has every pole strictly inside |z| = 1."""
    return _discrete_loop_stable(zoh(plant, h), zoh(controller, h))


def _discrete_loop_stable(plant_d: StateSpaceData, controller_d: StateSpaceData) -> bool:
    poles = np.linalg.eigvals(feedback_matrix(plant_d, controller_d))
    return bool(np.all(np.abs(poles) < 1.0))


@dataclass(frozen=True)
class SampledMuAnalysis:
    """RP mu of the sampled loop of one controller on one channel (grid up to pi/h)."""

    channel: str
    h: float
    a: float
    omega: np.ndarray
    mu: np.ndarray
    peak_mu: float
    peak_frequency: float
    robust_stability: float  # max |W T_d|
    nominal_performance: float  # max sqrt(|W_s S_d|^2 + |W_u K_d S_d|^2)
    nominal_stable: bool
    perturbed_stable: tuple

    @property
    def all_stable(self) -> bool:
        return self.nominal_stable and all(self.perturbed_stable)


def sampled_rp_mu(channel: ChannelProblem, K, h: float = DESIGN_SAMPLE_TIME, a: float | None = None,
                  omega: np.ndarray | None = None) -> SampledMuAnalysis:
    """RP mu of the loop of ZOH(K) with ZOH(G) at step ``h`` (W_s(a), a = a_mu by default)."""
    h = _check_h(h)
    a_value = channel.a_mu if a is None else float(a)
    grid = sampled_grid(h) if omega is None else np.asarray(omega, dtype=float)
    if grid.size and np.max(grid) > nyquist_frequency(h) * (1 + 1e-12):
        raise SynthesisError(f"channel {channel.name!r}: sampled mu grid reaches {np.max(grid):.6g} rad/s, "
                             f"above the Nyquist frequency pi/h = {nyquist_frequency(h):.6g} rad/s")
    Gd, Kd = zoh(channel.G, h), zoh(K, h)  # K's once for the nominal and every perturbed loop below
    g = discrete_freqresp(Gd, grid, h)
    k = discrete_freqresp(Kd, grid, h)
    w = freqresp(channel.W, grid)[:, 0, 0]
    ws = freqresp(performance_weight(a_value), grid)[:, 0, 0]
    wu = freqresp(effort_weight(channel.alpha), grid)[:, 0, 0]
    sens = 1.0 / (1.0 + g * k)
    robust = np.abs(w * g * k * sens)
    nominal = np.sqrt(np.abs(ws * sens) ** 2 + np.abs(wu * k * sens) ** 2)
    mu = robust + nominal
    peak = int(np.argmax(mu))
    return SampledMuAnalysis(
        channel=channel.name, h=h, a=a_value, omega=grid, mu=mu, peak_mu=float(mu[peak]),
        peak_frequency=float(grid[peak]), robust_stability=float(np.max(robust)),
        nominal_performance=float(np.max(nominal)),
        nominal_stable=_discrete_loop_stable(Gd, Kd),
        perturbed_stable=tuple(_discrete_loop_stable(zoh(Gp, h), Kd) for Gp in channel.perturbed),
    )


def sampled_peak_terms(channel: ChannelProblem, K, analysis: SampledMuAnalysis) -> dict[str, float]:
    """What makes the sampled RP mu at its peak, and the controller's effort there and at pi/h.

    ``omega`` (the peak), the terms |W T_d| (``robust``), |W_s S_d| (``performance``) and
    alpha |K_d S_d| (``effort``), |S_d| (``sensitivity``); |K_d(e^{j pi})| = |K_d(-1)| (``k_at_nyquist``,
    the ZOH controller's gain at pi/h), |K(j pi/h)| (``k_continuous_at_nyquist``) and the direct
    feedthrough D = u(0+)/r, the first command per radian of a step from rest (``first_command_per_rad``).
    """
    h = analysis.h
    w = np.array([analysis.peak_frequency, nyquist_frequency(h)])
    g = discrete_freqresp(zoh(channel.G, h), w, h)
    k = discrete_freqresp(zoh(K, h), w, h)
    sens = 1.0 / (1.0 + g[0] * k[0])
    weight, ws = (complex(freqresp(sys, w[:1])[0, 0, 0]) for sys in (channel.W, performance_weight(analysis.a)))
    return {"omega": float(w[0]), "robust": abs(weight * g[0] * k[0] * sens), "performance": abs(ws * sens),
            "effort": abs(channel.alpha * k[0] * sens), "sensitivity": abs(sens), "k_at_nyquist": abs(k[1]),
            "k_continuous_at_nyquist": abs(complex(freqresp(K, w[1:])[0, 0, 0])),
            "first_command_per_rad": float(as_ss(K).D[0, 0])}


class SampledRpMuGrid:
    """The sampled loop's RP mu on a fixed grid for any K_d(e^{jwh}) there, with G_d and the weights
    evaluated once (the order-4 tuning evaluates it for thousands of controllers; `mu.RpMuGrid` is
    the continuous twin)."""

    def __init__(self, channel: ChannelProblem, a: float, h: float, grid: np.ndarray):
        h = _check_h(h)
        grid = np.asarray(grid, dtype=float)
        if grid.size and np.max(grid) > nyquist_frequency(h) * (1 + 1e-12):
            raise SynthesisError(f"channel {channel.name!r}: sampled mu grid reaches {np.max(grid):.6g} rad/s, "
                                 f"above the Nyquist frequency pi/h = {nyquist_frequency(h):.6g} rad/s")
        self.h = h
        self.zeta = np.expm1(1j * grid * h)  # z - 1 at z = e^{jwh}, without cancellation near z = 1
        self.g = discrete_freqresp(zoh(channel.G, h), grid, h)
        self.w = freqresp(channel.W, grid)[:, 0, 0]
        self.ws = freqresp(performance_weight(a), grid)[:, 0, 0]
        self.wu = freqresp(effort_weight(channel.alpha), grid)[:, 0, 0]

    def curve(self, k: np.ndarray) -> np.ndarray:
        """mu_d(w) = |W T_d| + sqrt(|W_s S_d|^2 + |W_u K_d S_d|^2) for K_d(e^{jwh}) = ``k`` on the grid."""
        sens = 1.0 / (1.0 + self.g * k)
        return np.abs(self.w * self.g * k * sens) + np.sqrt(np.abs(self.ws * sens) ** 2 + np.abs(self.wu * k * sens) ** 2)


class SampledLoopFamily:
    """Stability of the sampled loops of many plants (each ZOH at step h) with one discrete controller
    (Ad, Bd, C, D): every closed-loop state matrix [[A_g - B_g D C_g, B_g C], [-Bd C_g, Ad]] at once,
    one batched eigenvalue call per plant order."""

    def __init__(self, plants, h: float):
        groups: dict[int, list[StateSpaceData]] = {}
        for G in plants:
            Gd = zoh(G, h)
            if np.any(Gd.D != 0):
                raise SynthesisError("SampledLoopFamily: a plant with a direct feedthrough (expected strictly proper)")
            groups.setdefault(Gd.order, []).append(Gd)
        self.groups = [(np.stack([g.A for g in gs]), np.stack([g.B for g in gs]), np.stack([g.C for g in gs]))
                       for gs in groups.values()]

    def stable(self, Ad: np.ndarray, Bd: np.ndarray, C: np.ndarray, D: float) -> bool:
        """True when every sampled closed-loop pole of every plant lies strictly inside |z| = 1."""
        n = Ad.shape[0]
        for A, B, Cg in self.groups:
            count, m = A.shape[0], A.shape[1]
            M = np.zeros((count, m + n, m + n))
            M[:, :m, :m] = A - D * B @ Cg
            M[:, :m, m:] = B @ C[None]
            M[:, m:, :m] = -Bd[None] @ Cg
            M[:, m:, m:] = Ad
            if not np.all(np.abs(np.linalg.eigvals(M)) < 1.0):
                return False
        return True
