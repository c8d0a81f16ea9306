"""mu-synthesis by D-K iteration for one SISO channel (Sec. IV, Eq. 12-14).

K step: H-infinity synthesis (`hinf.hinf_bisection`) on the D-scaled interconnection
diag(D, I) P diag(D^-1, I). D step: the optimal D-scale of the current closed loop on a fixed grid
(closed form for this rank-one problem, `mu.rp_dscale`), fitted by a stable, minimum-phase, biproper
rational function whose zeros and poles are parametrized as -exp(theta) (so both stay in the left
half-plane) and bounded to a band of frequencies (a far pole makes the Riccati solve fail). The fit is
weighted by (mu/peak mu)^q, i.e. most strongly where mu is near its peak, which is where the scale matters.
The closed loop is always formed with the unscaled plant; the best iterate is kept.
"""
from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
from scipy.optimize import least_squares

from .hinf import augmented_plant, hinf_bisection
from .loops import StateSpaceData, default_grid, loop_response
from .mu import rp_dscale, rp_mu
from .problem import ChannelProblem, SynthesisError
from .weights import effort_weight, performance_weight

__all__ = ["DScaleFit", "DKIterate", "DKResult", "fit_dscale", "scaled_plant", "dk_iteration"]


@dataclass(frozen=True)
class DScaleFit:
    """D(s) = gain * prod (s + z_i) / (s + p_i), all z_i, p_i > 0 (stable, minimum phase, biproper)."""

    gain: float
    zeros: tuple  # the z_i (D has zeros at -z_i)
    poles: tuple  # the p_i

    @property
    def order(self) -> int:
        return len(self.poles)

    def magnitude(self, omega: np.ndarray) -> np.ndarray:
        s = 1j * np.asarray(omega, dtype=float)
        value = np.full(s.shape, self.gain, dtype=complex)
        for z, p in zip(self.zeros, self.poles, strict=False):
            value *= (s + z) / (s + p)
        return np.abs(value)

    def transfer_function(self) -> control.TransferFunction:
        num = np.array([self.gain])
        den = np.array([1.0])
        for z, p in zip(self.zeros, self.poles, strict=False):
            num = np.polymul(num, [1.0, z])
            den = np.polymul(den, [1.0, p])
        return control.tf(num, den)

    def state_space(self, inverse: bool = False) -> StateSpaceData:
        """D (or 1/D) as a cascade of first-order sections, well conditioned for any spread of corners."""
        gain = 1.0 / self.gain if inverse else self.gain
        pairs = [(p, z) if inverse else (z, p) for z, p in zip(self.zeros, self.poles, strict=False)]
        A = np.zeros((0, 0))
        B = np.zeros((0, 1))
        C = np.zeros((1, 0))
        D = np.array([[gain]])
        for z, p in pairs:  # section (s + z)/(s + p) = 1 + (z - p)/(s + p)
            a, b, c, d = np.array([[-p]]), np.array([[1.0]]), np.array([[z - p]]), np.array([[1.0]])
            # series: new = section * current
            n = A.shape[0]
            A = np.block([[A, np.zeros((n, 1))], [b @ C, a]])
            B = np.vstack([B, b @ D])
            C = np.hstack([d @ C, c])
            D = d @ D
        return StateSpaceData(A, B, C, D)


def fit_dscale(
    omega: np.ndarray,
    d: np.ndarray,
    weight: np.ndarray,
    order: int,
    *,
    band: tuple[float, float] = (1e-3, 1e5),
) -> DScaleFit:
    """Weighted least-squares fit of log|D(jw)| to log d(w) by a stable minimum-phase D of ``order``."""
    if order < 0:
        raise SynthesisError(f"D-scale fit: order must be >= 0; got {order}")
    omega = np.asarray(omega, dtype=float)
    logd = np.log(np.asarray(d, dtype=float))
    sw = np.sqrt(np.asarray(weight, dtype=float))
    gain0 = float(np.exp(np.sum(sw**2 * logd) / np.sum(sw**2)))
    if order == 0:
        return DScaleFit(gain=gain0, zeros=(), poles=())
    lo, hi = np.log(band[0]), np.log(band[1])
    # Start: corners spread over the weighted part of the grid, zero and pole slightly apart.
    active = omega[weight >= 0.05 * np.max(weight)]
    w_lo, w_hi = np.log(active.min()), np.log(active.max())
    centres = np.linspace(w_lo - 0.5, w_hi + 0.5, order)
    slope = np.sign(np.polyfit(np.log(omega), logd, 1, w=sw)[0]) or 1.0
    z0 = np.clip(centres + 0.3 * slope, lo + 1e-6, hi - 1e-6)
    p0 = np.clip(centres - 0.3 * slope, lo + 1e-6, hi - 1e-6)
    theta0 = np.concatenate([[np.log(gain0)], z0, p0])

    s = 1j * omega

    def residual(theta: np.ndarray) -> np.ndarray:
        z = np.exp(theta[1:1 + order])
        p = np.exp(theta[1 + order:])
        logmag = theta[0] + np.sum(
            np.log(np.abs(s[:, None] + z[None, :])) - np.log(np.abs(s[:, None] + p[None, :])), axis=1
        )
        return sw * (logmag - logd)

    lower = np.concatenate([[-np.inf], np.full(2 * order, lo)])
    upper = np.concatenate([[np.inf], np.full(2 * order, hi)])
    result = least_squares(residual, theta0, bounds=(lower, upper), method="trf", x_scale=1.0,
                           xtol=1e-10, ftol=1e-10, max_nfev=400)
    theta = result.x
    return DScaleFit(
        gain=float(np.exp(theta[0])),
        zeros=tuple(float(v) for v in np.exp(theta[1:1 + order])),
        poles=tuple(float(v) for v in np.exp(theta[1 + order:])),
    )


def _series(first: StateSpaceData, second: StateSpaceData) -> StateSpaceData:
    """second * first (the output of ``first`` feeds ``second``)."""
    n1, n2 = first.order, second.order
    A = np.block([[first.A, np.zeros((n1, n2))], [second.B @ first.C, second.A]])
    B = np.vstack([first.B, second.B @ first.D])
    C = np.hstack([second.D @ first.C, second.C])
    D = second.D @ first.D
    return StateSpaceData(A, B, C, D)


def _block_diag(a: StateSpaceData, identity: int) -> StateSpaceData:
    n = a.order
    p, m = a.D.shape
    A = a.A
    B = np.hstack([a.B, np.zeros((n, identity))])
    C = np.vstack([a.C, np.zeros((identity, n))])
    D = np.block([[a.D, np.zeros((p, identity))], [np.zeros((identity, m)), np.eye(identity)]])
    return StateSpaceData(A, B, C, D)


def scaled_plant(P: StateSpaceData, D: DScaleFit) -> StateSpaceData:
    """diag(D, I_3) P diag(D^-1, I_2) for the mu interconnection (first input/output = uncertainty)."""
    if D.order == 0:
        scale = D.gain
        left = np.diag([scale, 1.0, 1.0, 1.0])
        right = np.diag([1.0 / scale, 1.0, 1.0])
        return StateSpaceData(P.A, P.B @ right, left @ P.C, left @ P.D @ right)
    right = _block_diag(D.state_space(inverse=True), 2)
    left = _block_diag(D.state_space(), 3)
    return _series(_series(right, P), left)


@dataclass(frozen=True)
class DKIterate:
    """One K step: its controller, the H-infinity gamma of the scaled problem and the resulting peak mu."""

    K: StateSpaceData
    gamma: float
    peak_mu: float
    dscale: DScaleFit | None  # the D used for this K step (None: unscaled first step)


@dataclass(frozen=True)
class DKResult:
    """The D-K run: every iterate, the best one and the best-so-far peak-mu history."""

    channel: str
    a: float
    iterates: tuple  # DKIterate, in order
    best_index: int
    history: tuple  # best-so-far peak mu after each iterate (non-increasing)

    @property
    def best(self) -> DKIterate:
        return self.iterates[self.best_index]

    @property
    def order(self) -> int:
        return self.best.K.order


def dk_iteration(
    channel: ChannelProblem,
    *,
    a: float | None = None,
    dscale_order: int = 4,
    max_iterations: int = 8,
    improvement_rtol: float = 1e-3,
    weight_power: float = 8.0,
    omega: np.ndarray | None = None,
    gamma_rtol: float = 1e-4,
    dscale_band: tuple[float, float] = (1e-3, 1e5),
) -> DKResult:
    """D-K iteration from D = 1; stops when the peak mu improves by less than ``improvement_rtol``.

    ``dscale_band`` [rad/s] bounds the D-scale fit's zeros and poles (the design passes pi/(2h) as the upper
    end: a D-scale pole becomes a controller mode, and none may lie above the Nyquist frequency).
    """
    a_value = channel.a_mu if a is None else float(a)
    grid = default_grid(400, 1e-3, 1e5) if omega is None else np.asarray(omega, dtype=float)
    Ws, Wu = performance_weight(a_value), effort_weight(channel.alpha)
    P = augmented_plant(channel.G, Ws, Wu, channel.W, uncertainty_input=True, channel=channel.name)
    iterates: list[DKIterate] = []
    history: list[float] = []
    dscale: DScaleFit | None = None
    best_index = 0
    for _ in range(max_iterations):
        Pd = P if dscale is None else scaled_plant(P, dscale)
        result = hinf_bisection(Pd, rtol=gamma_rtol, channel=channel.name)
        loop = loop_response(channel.G, result.K, grid)
        mu = rp_mu(loop, channel.W, Ws, Wu)
        peak = float(np.max(mu))
        iterates.append(DKIterate(K=result.K, gamma=result.gamma, peak_mu=peak, dscale=dscale))
        previous_best = history[-1] if history else np.inf
        if peak < previous_best:
            best_index = len(iterates) - 1
        history.append(min(peak, previous_best))
        if len(history) >= 2 and history[-1] > previous_best * (1.0 - improvement_rtol):
            break
        d = rp_dscale(loop, channel.W, Ws, Wu)
        weight = (mu / peak) ** weight_power
        dscale = fit_dscale(grid, d, weight, dscale_order, band=dscale_band)
    return DKResult(
        channel=channel.name,
        a=a_value,
        iterates=tuple(iterates),
        best_index=best_index,
        history=tuple(history),
    )
