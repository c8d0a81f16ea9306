"""SISO feedback-loop algebra on state-space data: frequency responses, closed loops, stability.

Everything downstream (H-infinity acceptance, mu analysis, reduction) evaluates loops here, in state
space, because near-optimal controllers have poles from 1e-3 to 1e6 rad/s where polynomial
(transfer-function) arithmetic loses the digits.
"""
from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import control
import numpy as np

__all__ = [
    "StateSpaceData",
    "as_ss",
    "freqresp",
    "feedback_matrix",
    "closed_loop_poles",
    "is_stable",
    "hurwitz_stable",
    "LoopFamily",
    "default_grid",
    "LoopResponse",
    "loop_response",
    "StepMetrics",
    "step_metrics",
]


@dataclass(frozen=True)
class StateSpaceData:
    """Plain (A, B, C, D) arrays of a continuous-time system."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    @property
    def order(self) -> int:
        return self.A.shape[0]

    def to_control(self) -> control.StateSpace:
        return control.ss(self.A, self.B, self.C, self.D)


_AS_SS_CACHE: "OrderedDict[int, tuple[object, StateSpaceData]]" = OrderedDict()
_AS_SS_CACHE_SIZE = 512


def as_ss(sys) -> StateSpaceData:
    """Any python-control LTI system (or a StateSpaceData) as plain arrays.

    Transfer functions are realized by `control.ss` once and remembered (the same plant objects are
    converted thousands of times in stability checks); the cache holds a reference to the system, so
    its id cannot be reused while cached.
    """
    if isinstance(sys, StateSpaceData):
        return sys
    if isinstance(sys, control.TransferFunction):
        hit = _AS_SS_CACHE.get(id(sys))
        if hit is not None and hit[0] is sys:
            _AS_SS_CACHE.move_to_end(id(sys))
            return hit[1]
        data = _as_ss_uncached(sys)
        _AS_SS_CACHE[id(sys)] = (sys, data)
        if len(_AS_SS_CACHE) > _AS_SS_CACHE_SIZE:
            _AS_SS_CACHE.popitem(last=False)
        return data
    return _as_ss_uncached(sys)


def _as_ss_uncached(sys) -> StateSpaceData:
    ss = control.ss(sys) if not isinstance(sys, control.StateSpace) else sys
    A = np.asarray(ss.A, dtype=float).reshape(ss.nstates, ss.nstates)
    B = np.asarray(ss.B, dtype=float).reshape(ss.nstates, ss.ninputs)
    C = np.asarray(ss.C, dtype=float).reshape(ss.noutputs, ss.nstates)
    D = np.asarray(ss.D, dtype=float).reshape(ss.noutputs, ss.ninputs)
    return StateSpaceData(A, B, C, D)


def freqresp(sys, omega: np.ndarray) -> np.ndarray:
    """Frequency response C (jwI - A)^-1 B + D, shape (len(omega), outputs, inputs)."""
    data = as_ss(sys)
    omega = np.asarray(omega, dtype=float)
    p, m = data.D.shape
    n = data.order
    if n == 0:
        return np.broadcast_to(data.D, (omega.size, p, m)).astype(complex)
    # Diagonalize when well conditioned (fast); otherwise solve at every frequency.
    eigvals, vecs = np.linalg.eig(data.A)
    if np.linalg.cond(vecs) < 1e8:
        Bm = np.linalg.solve(vecs, data.B)
        Cm = data.C @ vecs
        inv = 1.0 / (1j * omega[:, None] - eigvals[None, :])  # (N, n)
        return np.einsum("pn,kn,nm->kpm", Cm, inv, Bm) + data.D[None, :, :]
    eye = np.eye(n)
    lhs = 1j * omega[:, None, None] * eye[None] - data.A[None]
    sol = np.linalg.solve(lhs, np.broadcast_to(data.B, (omega.size, n, m)))
    return np.einsum("pn,knm->kpm", data.C, sol) + data.D[None, :, :]


def feedback_matrix(plant, controller) -> np.ndarray:
    """State matrix of the SISO loop u = K (r - y), y = G u (plant states first)."""
    G = as_ss(plant)
    K = as_ss(controller)
    dg = float(G.D[0, 0])
    dk = float(K.D[0, 0])
    denom = 1.0 + dk * dg
    if abs(denom) < 1e-12:
        raise ValueError("feedback loop is ill-posed: 1 + D_K D_G = 0")
    # u = dk (r - y) + Ck xk ; y = Cg xg + dg u  ->  u = (dk r - dk Cg xg + Ck xk) / denom
    ug = -dk * G.C / denom  # du/dxg
    uk = K.C / denom  # du/dxk
    y_g = G.C + dg * ug  # dy/dxg
    y_k = dg * uk  # dy/dxk
    top = np.hstack([G.A + G.B @ ug, G.B @ uk])
    bottom = np.hstack([-K.B @ y_g, K.A - K.B @ y_k])
    return np.vstack([top, bottom])


def closed_loop_poles(plant, controller) -> np.ndarray:
    """Poles of the SISO loop u = K (r - y)."""
    return np.linalg.eigvals(feedback_matrix(plant, controller))


def is_stable(plant, controller, margin: float = 0.0) -> bool:
    """True when every closed-loop pole has real part < -margin."""
    poles = closed_loop_poles(plant, controller)
    return bool(np.all(poles.real < -margin))


def hurwitz_stable(coeffs: np.ndarray) -> np.ndarray:
    """Per row of ``coeffs`` (polynomial coefficients, highest power first): True when every root has
    Re s < 0, by Routh's array (every first-column entry of the leading coefficient's sign, none zero).

    Exact arithmetic gives the same answer as the roots' real parts; with rounding the two can differ
    only for a root within rounding of the imaginary axis. All rows at once, O(degree) array steps
    (many small polynomials: faster than one batched eigenvalue call).
    """
    c = np.atleast_2d(np.asarray(coeffs, dtype=float))
    c = c * np.sign(c[:, :1])  # leading coefficient > 0 (a zero one fails below: its pivots are nan)
    degree = c.shape[1] - 1
    routh = np.zeros((c.shape[0], max(degree, 1) + 1, degree // 2 + 2))  # [:, i]: Routh's row i
    routh[:, 0, :(degree + 2) // 2] = c[:, 0::2]
    routh[:, 1, :(degree + 1) // 2] = c[:, 1::2]
    with np.errstate(divide="ignore", invalid="ignore"):
        for i in range(2, degree + 1):
            above, pivot_row = routh[:, i - 2], routh[:, i - 1]
            routh[:, i, :-2] = above[:, 1:-1] - (above[:, :1] / pivot_row[:, :1]) * pivot_row[:, 1:-1]
        return np.all(routh[:, :degree + 1, 0] > 0, axis=1) & np.all(np.isfinite(c), axis=1)


def _convolution_matrix(poly: np.ndarray, length: int) -> np.ndarray:
    """Matrix M with M @ x = np.convolve(poly, x) for every x of ``length`` coefficients."""
    out = np.zeros((poly.size + length - 1, length))
    for j in range(length):
        out[j:j + poly.size, j] = poly
    return out


class LoopFamily:
    """Closed-loop characteristic polynomials den_G den_K + num_G num_K of many SISO plants with one
    controller of degree <= ``controller_degree``, and their stability, all plants at once.

    The coefficients are linear in the controller's, so they are one matrix product (convolution
    matrices built once); stability is `hurwitz_stable` of them, optionally shifted by a margin.
    """

    def __init__(self, plant_polys, controller_degree: int):
        length = controller_degree + 1
        dens = [np.atleast_1d(np.asarray(d, dtype=float)) for _, d in plant_polys]
        nums = [np.atleast_1d(np.asarray(n, dtype=float)) for n, _ in plant_polys]
        self.rows = max(d.size for d in dens) + length - 1
        self.length = length
        self.den_maps = np.stack([self._padded(_convolution_matrix(d, length)) for d in dens])
        self.num_maps = np.stack([self._padded(_convolution_matrix(n, length)) for n in nums])
        self._shifts: dict[float, np.ndarray] = {}

    @classmethod
    def of_systems(cls, systems, controller_degree: int) -> "LoopFamily":
        """The family of python-control SISO plants ``systems`` (their transfer functions' polynomials)."""
        polys = [(np.asarray(tf.num[0][0], dtype=float), np.asarray(tf.den[0][0], dtype=float))
                 for tf in (control.tf(G) for G in systems)]
        return cls(polys, controller_degree)

    def _padded(self, matrix: np.ndarray) -> np.ndarray:
        return np.vstack([np.zeros((self.rows - matrix.shape[0], matrix.shape[1])), matrix])

    def coefficients(self, num: np.ndarray, den: np.ndarray) -> np.ndarray:
        """(plants, degree + 1) characteristic coefficients, highest power first."""
        num = np.concatenate([np.zeros(self.length - num.size), num])
        den = np.concatenate([np.zeros(self.length - den.size), den])
        return self.den_maps @ den + self.num_maps @ num

    def _shift(self, margin: float) -> np.ndarray:
        """The matrix taking the coefficients of p(s) to those of p(s - margin) (roots moved by +margin)."""
        if margin not in self._shifts:
            degree = self.rows - 1
            shift = np.zeros((self.rows, self.rows))
            for k in range(degree + 1):  # column of s^k: (s - margin)^k, highest power first, right-aligned
                shift[degree - k:, degree - k] = np.poly(np.full(k, margin)) if k else [1.0]
            self._shifts[margin] = shift
        return self._shifts[margin]

    def stable(self, num: np.ndarray, den: np.ndarray, margin: float = 0.0) -> bool:
        """True when every closed-loop pole of every plant has Re s < -margin."""
        chars = self.coefficients(num, den)
        if margin:
            chars = chars @ self._shift(margin).T
        return bool(np.all(hurwitz_stable(chars)))

    def max_pole_real(self, num: np.ndarray, den: np.ndarray) -> float:
        """The largest closed-loop pole real part over the plants (inf when a leading coefficient is 0)."""
        chars = self.coefficients(num, den)
        lead = chars[:, 0]
        if np.any(lead == 0):
            return float("inf")
        degree = self.rows - 1
        companions = np.zeros((chars.shape[0], degree, degree))
        companions[:, 0, :] = -chars[:, 1:] / lead[:, None]
        companions[:, 1:, :-1] = np.eye(degree - 1)
        return float(np.max(np.linalg.eigvals(companions).real))


def default_grid(points: int = 600, low: float = 1e-4, high: float = 1e5) -> np.ndarray:
    """The fixed log-spaced frequency grid [rad/s] used by analysis and D-K (deterministic)."""
    return np.logspace(np.log10(low), np.log10(high), points)


@dataclass(frozen=True)
class LoopResponse:
    """Loop functions of one SISO loop on a grid: G, K, S = 1/(1+GK), T = GK S, KS."""

    omega: np.ndarray
    G: np.ndarray
    K: np.ndarray
    S: np.ndarray
    T: np.ndarray
    KS: np.ndarray


def loop_response(plant, controller, omega: np.ndarray) -> LoopResponse:
    """S, T and KS of the loop on ``omega``."""
    g = freqresp(plant, omega)[:, 0, 0]
    k = freqresp(controller, omega)[:, 0, 0]
    s = 1.0 / (1.0 + g * k)
    return LoopResponse(omega=np.asarray(omega), G=g, K=k, S=s, T=g * k * s, KS=k * s)


@dataclass(frozen=True)
class StepMetrics:
    """Unit-step tracking of the linear loop: overshoot [%], 2 % settling time [s], peak |u|."""

    overshoot_pct: float
    settling_time: float
    peak_effort: float
    final_value: float


def step_metrics(plant, controller, t_final: float = 3.0, dt: float = 1e-4) -> StepMetrics:
    """Step r = 1 into the loop u = K (r - y), sampled every ``dt`` on [0, t_final], computed exactly
    (modal closed form when the closed loop is diagonalizable, exact ZOH stepping otherwise).

    Settling time: the last time |y - y_final| exceeds 2 % of y_final, with y_final the DC gain of T.
    """
    A = feedback_matrix(plant, controller)
    G, K = as_ss(plant), as_ss(controller)
    dg, dk = float(G.D[0, 0]), float(K.D[0, 0])
    denom = 1.0 + dk * dg
    # input r: u = (dk r - dk Cg xg + Ck xk)/denom ; xg' gets Bg u ; xk' gets Bk (r - y), y = Cg xg + dg u
    u_x = np.hstack([-dk * G.C, K.C]) / denom
    u_r = dk / denom
    y_x = np.hstack([G.C, np.zeros((1, K.order))]) + dg * u_x
    y_r = dg * u_r
    B = np.vstack([G.B * u_r, K.B * (1.0 - y_r)])
    n = A.shape[0]
    eigvals, vecs = np.linalg.eig(A)
    if not np.all(eigvals.real < 0):
        return StepMetrics(float("inf"), float("inf"), float("inf"), float("nan"))
    steps = int(round(t_final / dt))
    t = np.arange(steps + 1) * dt
    if np.linalg.cond(vecs) < 1e8:
        # x(t) = V diag((e^{l t} - 1)/l) V^-1 B: the exact step response, no time stepping
        coeff = np.linalg.solve(vecs, B)[:, 0]
        small = np.abs(eigvals) < 1e-300
        safe = np.where(small, 1.0, eigvals)
        growth = np.where(small[None, :], t[:, None], np.expm1(np.outer(t, eigvals)) / safe[None, :])
        states = np.real((growth * coeff[None, :]) @ vecs.T)  # (steps + 1, n)
    else:
        from scipy.linalg import expm

        aug = np.zeros((n + 1, n + 1))
        aug[:n, :n] = A * dt
        aug[:n, n:] = B * dt
        phi = expm(aug)
        Ad, Bd = phi[:n, :n], phi[:n, n]
        states = np.empty((steps + 1, n))
        x = np.zeros(n)
        for k in range(steps + 1):
            states[k] = x
            x = Ad @ x + Bd
    ys = states @ y_x[0] + y_r
    us = states @ u_x[0] + u_r
    try:
        final = float(-(y_x @ np.linalg.solve(A, B))[0, 0] + y_r)
    except np.linalg.LinAlgError:
        final = float(ys[-1])
    overshoot = max(0.0, (float(np.max(ys)) - final) / abs(final) * 100.0) if final != 0 else float("inf")
    outside = np.nonzero(np.abs(ys - final) > 0.02 * abs(final))[0]
    settling = float((outside[-1] + 1) * dt) if outside.size else 0.0
    return StepMetrics(overshoot, settling, float(np.max(np.abs(us))), final)
