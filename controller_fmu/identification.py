"""Second-order identification from step responses and multiplicative uncertainty weights (paper Sec. II).

Pure functions on arrays, no robot and no FMU: the robot-facing driver is `orchestrator.study.identified`.

* `second_order_from_step` reads the overshoot M_p and the peak time P of a step response (the peak
  located between samples by parabolic interpolation) and turns them into zeta and omega_n by the
  paper's Eq. 2, with the sign that makes zeta positive:
  zeta = -ln(M_p/100) / sqrt(pi^2 + ln^2(M_p/100)), omega_n = pi / (P sqrt(1 - zeta^2)); the static
  gain K comes from the final value, and G = K omega_n^2 / (s^2 + 2 zeta omega_n s + omega_n^2) (Eq. 1).
* `median_response_index` picks the paper's nominal model, "nearly the median of all responses".
* `multiplicative_profiles` evaluates |G_p(jw)/G_o(jw) - 1| (Eq. 5).
* `fit_uncertainty_weight` finds the least upper bound W = k prod (s + z_i)/(s + p_i) of those profiles
  (Eq. 6), stable and minimum phase.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import control
import numpy as np
import scipy.optimize

__all__ = ["IdentificationError", "SecondOrderModel", "WeightFit", "second_order_from_step",
           "second_order_step_response", "median_response_index", "multiplicative_profiles",
           "fit_uncertainty_weight", "weight_bound_margin"]


class IdentificationError(ValueError):
    """A response or profile set that cannot be identified (names the culprit, expected and actual)."""


@dataclass(frozen=True)
class SecondOrderModel:
    """G(s) = gain * wn^2 / (s^2 + 2 zeta wn s + wn^2), with the step features it was read from.

    ``method`` says how zeta and wn were obtained: ``"peak"`` (overshoot and peak time, Eq. 2) or
    ``"least_squares"`` (fit of the closed-form step, the fallback for responses without overshoot).
    For a least-squares model without a peak, ``overshoot_pct`` is 0 and ``peak_time`` is inf.
    """

    zeta: float
    wn: float
    gain: float
    overshoot_pct: float
    peak_time: float
    method: str = "peak"

    def tf(self) -> control.TransferFunction:
        """The model as a python-control transfer function (Eq. 1 with the static gain)."""
        wn2 = self.wn * self.wn
        return control.tf([self.gain * wn2], [1.0, 2.0 * self.zeta * self.wn, wn2])

    def step_response(self, t: np.ndarray, amplitude: float = 1.0) -> np.ndarray:
        """Closed-form response to a step of ``amplitude`` applied at t = 0."""
        return amplitude * second_order_step_response(t, self.zeta, self.wn, self.gain)


@dataclass(frozen=True)
class WeightFit:
    """A fitted multiplicative uncertainty weight W(s) = gain * prod (s + zeros_i) / (s + poles_i).

    ``excess`` is the mean over log-frequency of ln(|W(jw)| / max_profile(w)) on the fitting grid
    (0 would be a perfect fit); ``margin`` is min over the grid of |W| / max_profile (>= 1: W bounds).
    """

    W: control.TransferFunction
    gain: float
    zeros: tuple[float, ...]
    poles: tuple[float, ...]
    excess: float
    margin: float
    omega: np.ndarray

    def magnitude(self, omega: np.ndarray) -> np.ndarray:
        """|W(j omega)| evaluated in closed form."""
        return self.gain * _factor_magnitude(np.asarray(omega, dtype=float), self.zeros, self.poles)

    def bounding(self, omega, profiles) -> "WeightFit":
        """This weight if it bounds ``profiles`` on ``omega``, else its gain raised just enough that it does."""
        margin = weight_bound_margin(self.W, omega, profiles)
        return self if margin >= 1.0 else self.scaled((1.0 + 1e-12) / margin)

    def scaled(self, factor: float) -> "WeightFit":
        """The same weight with its gain multiplied by ``factor`` (used to restore a bound on a finer grid)."""
        gain = self.gain * factor
        return WeightFit(
            W=_weight_tf(gain, self.zeros, self.poles),
            gain=gain,
            zeros=self.zeros,
            poles=self.poles,
            excess=self.excess + math.log(factor),
            margin=self.margin * factor,
            omega=self.omega,
        )


# --------------------------------------------------------------------------------------------------
# Step responses
# --------------------------------------------------------------------------------------------------


def second_order_step_response(t, zeta: float, wn: float, gain: float = 1.0) -> np.ndarray:
    """Unit-step response of gain*wn^2/(s^2 + 2 zeta wn s + wn^2) in closed form, for any zeta >= 0.

    Written as y = gain*(1 - e^{-zeta wn t} (c(t) + zeta wn s(t))) with c = cos(wd t), s = sin(wd t)/wd
    for zeta < 1 and their hyperbolic counterparts for zeta > 1 (both tend to 1 and t at zeta = 1), so
    it is continuous in zeta, which the least-squares fallback needs.
    """
    t = np.asarray(t, dtype=float)
    if not (math.isfinite(zeta) and zeta >= 0.0):
        raise IdentificationError(f"second-order step: zeta must be finite and >= 0; got {zeta!r}")
    if not (math.isfinite(wn) and wn > 0.0):
        raise IdentificationError(f"second-order step: wn must be finite and > 0; got {wn!r}")
    sigma = zeta * wn
    disc = 1.0 - zeta * zeta
    if disc > 0.0:
        wd = wn * math.sqrt(disc)
        decay = np.exp(-sigma * t)
        transient = decay * (np.cos(wd * t) + sigma * np.sin(wd * t) / wd) if wd > 0 else decay * (1 + sigma * t)
    elif disc == 0.0:
        transient = np.exp(-sigma * t) * (1.0 + sigma * t)
    else:
        a = wn * math.sqrt(-disc)  # 0 < a < sigma: both exponents negative
        slow = np.exp(-(sigma - a) * t)
        fast = np.exp(-(sigma + a) * t)
        cosh_part = 0.5 * (slow + fast)
        # e^{-sigma t} sinh(a t)/a, with its small-a limit t e^{-sigma t} where a t is tiny
        at = a * t
        small = np.abs(at) < 1e-4
        sinh_part = np.where(
            small,
            t * np.exp(-sigma * t) * (1.0 + at * at / 6.0),
            (slow - fast) / (2.0 * a),
        )
        transient = cosh_part + sigma * sinh_part
    return gain * (1.0 - transient)


def _as_response(t, y, amplitude) -> tuple[np.ndarray, np.ndarray, float]:
    t_arr = np.asarray(t, dtype=float)
    y_arr = np.asarray(y, dtype=float)
    if t_arr.ndim != 1 or y_arr.ndim != 1:
        raise IdentificationError(
            f"step response: t and y must be 1-D arrays; got shapes {t_arr.shape} and {y_arr.shape}"
        )
    if t_arr.shape != y_arr.shape:
        raise IdentificationError(
            f"step response: y has {y_arr.size} samples; expected {t_arr.size} (the length of t)"
        )
    if t_arr.size < 10:
        raise IdentificationError(f"step response: need at least 10 samples; got {t_arr.size}")
    for name, arr in (("t", t_arr), ("y", y_arr)):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise IdentificationError(
                f"step response: {name}[{bad[0]}] is {float(arr[bad[0]])}; expected finite values"
            )
    steps = np.diff(t_arr)
    if np.any(steps <= 0.0):
        k = int(np.flatnonzero(steps <= 0.0)[0])
        raise IdentificationError(
            f"step response: t must be strictly increasing; t[{k + 1}] = {t_arr[k + 1]!r} <= t[{k}] = {t_arr[k]!r}"
        )
    try:
        amp = float(amplitude)
    except (TypeError, ValueError) as exc:
        raise IdentificationError(f"step response: amplitude must be a number; got {amplitude!r}") from exc
    if not math.isfinite(amp) or amp == 0.0:
        raise IdentificationError(f"step response: amplitude must be finite and nonzero; got {amplitude!r}")
    return t_arr, y_arr, amp


def _parabolic_peak(t: np.ndarray, y: np.ndarray, k: int) -> tuple[float, float]:
    """Sub-sample peak around the largest sample k: the vertex of the parabola through k-1, k, k+1,
    then, where k has two samples on each side, the stationary point of the quartic through k-2 .. k+2
    nearest that vertex (error O(h^4) instead of the parabola's O(h^2)). Any spacing of t.
    """
    scale = 0.5 * (t[k + 1] - t[k - 1])
    u3 = (t[k - 1 : k + 2] - t[k]) / scale
    c2, c1, c0 = np.polyfit(u3, y[k - 1 : k + 2], 2)
    if c2 >= 0.0:  # flat top: no vertex, keep the sample
        return float(t[k]), float(y[k])
    u_peak = min(max(-c1 / (2.0 * c2), u3[0]), u3[2])
    value = c0 + c1 * u_peak + c2 * u_peak * u_peak
    if 2 <= k <= y.size - 3:
        u5 = (t[k - 2 : k + 3] - t[k]) / scale
        quartic = np.polyfit(u5, y[k - 2 : k + 3], 4)
        stationary = np.roots(np.polyder(quartic))
        real = stationary[np.abs(stationary.imag) < 1e-9].real
        real = real[(real >= u3[0]) & (real <= u3[2])]
        if real.size:
            u_q = float(real[np.argmin(np.abs(real - u_peak))])
            v_q = float(np.polyval(quartic, u_q))
            if v_q >= y[k]:
                u_peak, value = u_q, v_q
    return float(t[k] + u_peak * scale), float(value)


def _zeta_from_overshoot(overshoot_fraction: float) -> float:
    """Eq. 2 with the sign that makes zeta positive: zeta = -ln(Mp) / sqrt(pi^2 + ln^2(Mp))."""
    log_mp = math.log(overshoot_fraction)
    return -log_mp / math.sqrt(math.pi**2 + log_mp**2)


def second_order_from_step(
    t,
    y,
    amplitude: float,
    *,
    settle_tolerance: float = 0.02,
    settle_window: float = 0.1,
    fallback: str | None = None,
) -> SecondOrderModel:
    """Identify a second-order model from the response ``y(t)`` to a step of ``amplitude`` at t[0].

    The response is taken relative to y[0]. Its final value is the mean over the last ``settle_window``
    fraction of the record, and the record must have settled: every sample of that window within
    ``settle_tolerance`` (relative) of the final value, else `IdentificationError`. The peak is the
    largest sample refined between samples (parabola through it and its two neighbours, then the
    quartic through five, `_parabolic_peak`); M_p = 100 (peak/final - 1)
    and P = peak time - t[0] then give zeta and wn by Eq. 2.

    A response with no overshoot (its peak is not above the final value, or is at the record's end)
    has no Eq. 2 model: with ``fallback=None`` that raises `IdentificationError`; with
    ``fallback="least_squares"`` zeta, wn and the gain are instead fitted to the whole record by least
    squares on the closed-form step (any zeta >= 0, so overdamped responses are covered).
    """
    if fallback not in (None, "least_squares"):
        raise IdentificationError(f"step response: fallback must be None or 'least_squares'; got {fallback!r}")
    if not (0.0 < settle_tolerance < 1.0):
        raise IdentificationError(f"step response: settle_tolerance must be in (0, 1); got {settle_tolerance!r}")
    if not (0.0 < settle_window < 0.5):
        raise IdentificationError(f"step response: settle_window must be in (0, 0.5); got {settle_window!r}")
    t_arr, y_arr, amp = _as_response(t, y, amplitude)
    t0 = t_arr[0]
    rel = y_arr - y_arr[0]
    n_tail = max(3, int(round(settle_window * rel.size)))
    tail = rel[-n_tail:]
    final = float(np.mean(tail))
    scale = float(np.max(np.abs(rel)))
    if scale == 0.0 or abs(final) <= 1e-9 * scale:
        raise IdentificationError(
            f"step response: the final value {final:.3g} is zero; the output does not follow the step "
            f"(largest deviation {scale:.3g})"
        )
    spread = float(np.max(np.abs(tail - final)) / abs(final))
    if spread > settle_tolerance:
        raise IdentificationError(
            f"step response has not settled: over the last {n_tail} samples (t >= {t_arr[-n_tail]:.4g}) it "
            f"deviates {100 * spread:.3g} % from its mean {final:.4g}; expected at most "
            f"{100 * settle_tolerance:.3g} % (record longer, or raise settle_tolerance)"
        )
    gain = final / amp
    normalized = rel / final
    k = int(np.argmax(normalized))
    has_peak = 0 < k < normalized.size - 1 and normalized[k] > 1.0
    if has_peak:
        peak_time, peak_value = _parabolic_peak(t_arr, normalized, k)
        overshoot = peak_value - 1.0
        if overshoot > 0.0:
            zeta = _zeta_from_overshoot(overshoot)
            P = peak_time - t0
            wn = math.pi / (P * math.sqrt(1.0 - zeta * zeta))
            return SecondOrderModel(zeta, wn, gain, 100.0 * overshoot, P, "peak")
    if fallback is None:
        where = "at the end of the record" if k == normalized.size - 1 else f"at t = {t_arr[k]:.4g}"
        raise IdentificationError(
            f"step response has no overshoot (largest value {normalized[k]:.6g} x final, {where}); "
            "Eq. 2 needs M_p > 0. Use fallback='least_squares' for an overdamped fit"
        )
    return _least_squares_fit(t_arr - t0, rel, amp, gain)


def _least_squares_fit(tau: np.ndarray, rel: np.ndarray, amp: float, gain0: float) -> SecondOrderModel:
    """Fit (gain, zeta, wn) of the closed-form step to a response; deterministic fixed starts."""
    duration = float(tau[-1])
    # the 63 % rise time gives a first scale of wn
    crossing = np.flatnonzero(rel / (gain0 * amp) >= 0.63)
    t63 = float(tau[crossing[0]]) if crossing.size else duration / 2.0
    wn_guess = 2.0 / max(t63, duration / rel.size)

    def residual(p):
        g, log_zeta, log_wn = p
        return amp * second_order_step_response(tau, math.exp(log_zeta), math.exp(log_wn), g) - rel

    best = None
    for zeta_start in (0.7, 1.0, 2.0, 5.0):
        fit = scipy.optimize.least_squares(
            residual, [gain0, math.log(zeta_start), math.log(wn_guess * zeta_start)], method="lm", xtol=1e-14,
            ftol=1e-14, gtol=1e-14, max_nfev=4000,
        )
        if best is None or fit.cost < best.cost:
            best = fit
    g, log_zeta, log_wn = best.x
    zeta, wn = math.exp(log_zeta), math.exp(log_wn)
    if zeta < 1.0:
        overshoot = math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta))
        peak_time = math.pi / (wn * math.sqrt(1.0 - zeta * zeta))
    else:
        overshoot, peak_time = 0.0, math.inf
    return SecondOrderModel(zeta, wn, float(g), 100.0 * overshoot, peak_time, "least_squares")


# --------------------------------------------------------------------------------------------------
# Nominal model and uncertainty profiles
# --------------------------------------------------------------------------------------------------


def median_response_index(responses) -> int:
    """Index of the response closest (RMS over the samples) to the pointwise median of all of them.

    ``responses`` is (n_models, n_samples), all on one time grid (normalize them by the step amplitude
    first). The pointwise median is numpy's (mean of the two middle values for an even count); ties go
    to the lowest index. This is our precise reading of the paper's "nearly the median of all responses".
    """
    arr = np.asarray(responses, dtype=float)
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise IdentificationError(
            f"median response: responses must be a 2-D array (n_models, n_samples); got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise IdentificationError("median response: responses contain non-finite values")
    median = np.median(arr, axis=0)
    distance = np.sqrt(np.mean((arr - median) ** 2, axis=1))
    return int(np.argmin(distance))


def _frequency_response(G, omega: np.ndarray) -> np.ndarray:
    num, den = _siso_polynomials(G)
    s = 1j * omega
    return np.polyval(num, s) / np.polyval(den, s)


def _siso_polynomials(G) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(G, SecondOrderModel):
        G = G.tf()
    try:
        # a transfer function is used as it is (control.tf would copy it: ~0.2 ms, thousands of calls)
        tf = G if isinstance(G, control.TransferFunction) else control.tf(G)
    except Exception as exc:  # python-control raises several types for non-LTI input
        raise IdentificationError(f"expected a SISO LTI model or SecondOrderModel; got {type(G).__name__}") from exc
    if tf.ninputs != 1 or tf.noutputs != 1:
        raise IdentificationError(f"expected a SISO model; got {tf.noutputs} outputs x {tf.ninputs} inputs")
    return np.asarray(tf.num[0][0], dtype=float), np.asarray(tf.den[0][0], dtype=float)


def _as_omega(omega, min_points: int = 2) -> np.ndarray:
    w = np.asarray(omega, dtype=float)
    if w.ndim != 1 or w.size < min_points:
        raise IdentificationError(
            f"frequency grid: omega must be 1-D with >= {min_points} points; got shape {w.shape}"
        )
    if not np.all(np.isfinite(w)) or np.any(w <= 0.0):
        raise IdentificationError("frequency grid: omega must be finite and > 0 [rad/s]")
    if np.any(np.diff(w) <= 0.0):
        raise IdentificationError("frequency grid: omega must be strictly increasing")
    return w


def multiplicative_profiles(nominal, perturbed: Sequence, omega) -> np.ndarray:
    """|G_p(jw)/G_o(jw) - 1| for every perturbed model (Eq. 5): shape (len(perturbed), len(omega))."""
    w = _as_omega(omega, min_points=1)
    g_o = _frequency_response(nominal, w)
    if np.any(g_o == 0.0):
        raise IdentificationError("multiplicative profiles: the nominal model has a zero on the grid")
    return np.array([np.abs(_frequency_response(g, w) / g_o - 1.0) for g in perturbed]).reshape(len(perturbed), w.size)


# --------------------------------------------------------------------------------------------------
# Uncertainty weight
# --------------------------------------------------------------------------------------------------


def _factor_magnitude(omega: np.ndarray, zeros: Sequence[float], poles: Sequence[float]) -> np.ndarray:
    w2 = omega * omega
    mag = np.ones_like(omega)
    for z, p in zip(zeros, poles, strict=False):
        mag = mag * np.sqrt((w2 + z * z) / (w2 + p * p))
    return mag


def _weight_tf(gain: float, zeros: Sequence[float], poles: Sequence[float]) -> control.TransferFunction:
    num = gain * np.poly([-z for z in zeros]) if zeros else np.array([gain])
    den = np.poly([-p for p in poles]) if poles else np.array([1.0])
    return control.tf(num, den)


def weight_bound_margin(W, omega, profiles) -> float:
    """min over omega of |W(jw)| / max_i profile_i(w): >= 1 exactly when W bounds every profile there."""
    w = _as_omega(omega)
    prof = np.atleast_2d(np.asarray(profiles, dtype=float))
    if prof.shape[1] != w.size:
        raise IdentificationError(
            f"weight bound: profiles have {prof.shape[1]} frequencies; expected {w.size} (the length of omega)"
        )
    upper = np.max(prof, axis=0)
    mag = np.abs(_frequency_response(W, w))
    with np.errstate(divide="ignore"):
        ratio = np.where(upper > 0.0, mag / np.where(upper > 0.0, upper, 1.0), np.inf)
    return float(np.min(ratio))


class _WeightObjective:
    """Mean log-excess of |W| over the profiles' maximum m, corners box-bounded by a sigmoid."""

    def __init__(self, w: np.ndarray, log_m: np.ndarray, order: int):
        self.w, self.log_m, self.order, self.w2 = w, log_m, order, w * w
        log_w = np.log(w)
        # trapezoid weights in log-frequency, normalized: the objective is a mean over the log band
        quad = np.zeros_like(log_w)
        dl = np.diff(log_w)
        quad[:-1] += dl / 2.0
        quad[1:] += dl / 2.0
        self.quad = quad / quad.sum()
        self.lo, self.hi = math.log(w[0] / 100.0), math.log(w[-1] * 100.0)

    def corners(self, theta: np.ndarray) -> np.ndarray:
        return np.exp(self.lo + (self.hi - self.lo) / (1.0 + np.exp(-theta)))  # box-bounded, smooth

    def to_theta(self, c: np.ndarray) -> np.ndarray:
        x = np.clip((np.log(c) - self.lo) / (self.hi - self.lo), 1e-9, 1 - 1e-9)
        return np.log(x / (1 - x))

    def excess_of(self, c: np.ndarray) -> tuple[float, float]:
        """(mean log-excess, log of the gain that makes the bound touch) of corners ``c``."""
        shape = np.zeros_like(self.w)
        for z, p in zip(c[:self.order], c[self.order:], strict=False):
            shape += 0.5 * (np.log(self.w2 + z * z) - np.log(self.w2 + p * p))
        log_k = float(np.max(self.log_m - shape))
        return float(self.quad @ (log_k + shape - self.log_m)), log_k

    def objective(self, theta: np.ndarray) -> float:
        return self.excess_of(self.corners(theta))[0]


def _best_corners(obj: _WeightObjective) -> np.ndarray:
    """Nelder-Mead from fixed starts: a 5 x 5 grid of corners for order 1; for order r the best order-(r-1)
    corners with one neutral factor added (5 starts), so a higher order is never worse."""
    if obj.order == 0:
        return np.zeros(0)
    starts_grid = np.exp(np.linspace(math.log(obj.w[0]), math.log(obj.w[-1]), 5))
    previous = np.zeros(0)
    for r in range(1, obj.order + 1):
        if r == 1:
            starts = [np.array([z, p]) for z in starts_grid for p in starts_grid if z != p]
        else:
            starts = [np.concatenate([previous[: r - 1], [c], previous[r - 1:], [c * 1.01]]) for c in starts_grid]
        best_val, best_c = math.inf, None
        for c0 in starts:
            res = scipy.optimize.minimize(
                obj.objective, obj.to_theta(c0), method="Nelder-Mead",
                options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 4000 * r, "maxfev": 8000 * r},
            )
            if res.fun < best_val:
                best_val, best_c = float(res.fun), obj.corners(res.x)
        previous = best_c
    return previous


def fit_uncertainty_weight(omega, profiles, order: int = 1) -> WeightFit:
    """Least upper bound W = k prod_{i<order} (s + z_i)/(s + p_i) of the profiles on the grid ``omega``.

    Minimizes the mean over log-frequency of ln(|W(jw)| / m(w)), m = the pointwise maximum of the
    profiles, subject to |W(jw)| >= m(w) at every grid point, with z_i, p_i > 0 (W stable and minimum
    phase) kept within [omega_min/100, 100 omega_max]. For given z, p the best gain is the one that makes
    the bound touch, k = max_w m/|prod|, so the search is over z, p only (`_best_corners`). Grid points
    where m = 0 are floored at 1e-12 max(m).
    Check the result on a finer grid with `weight_bound_margin` (a bound on a grid is not a bound between
    its points) and, if needed, restore it with `WeightFit.scaled`.
    """
    w = _as_omega(omega)
    if not isinstance(order, (int, np.integer)) or isinstance(order, bool) or order < 0:
        raise IdentificationError(f"uncertainty weight: order must be an integer >= 0; got {order!r}")
    prof = np.atleast_2d(np.asarray(profiles, dtype=float))
    if prof.ndim != 2 or prof.shape[1] != w.size:
        raise IdentificationError(
            f"uncertainty weight: profiles must be (n_profiles, {w.size}) (one column per frequency); "
            f"got shape {prof.shape}"
        )
    if not np.all(np.isfinite(prof)) or np.any(prof < 0.0):
        raise IdentificationError("uncertainty weight: profiles must be finite and >= 0")
    upper = np.max(prof, axis=0)
    top = float(np.max(upper))
    if top == 0.0:
        raise IdentificationError("uncertainty weight: every profile is zero; there is no uncertainty to bound")
    log_m = np.log(np.maximum(upper, 1e-12 * top))
    obj = _WeightObjective(w, log_m, int(order))
    best_c = _best_corners(obj)
    excess, log_k = obj.excess_of(best_c)
    zeros = tuple(float(z) for z in best_c[:order])
    poles = tuple(float(p) for p in best_c[order:])
    gain = math.exp(log_k) * (1.0 + 1e-12)  # touch from above despite rounding
    margin = float(np.min(gain * _factor_magnitude(w, zeros, poles) / np.exp(log_m)))
    return WeightFit(
        W=_weight_tf(gain, zeros, poles), gain=gain, zeros=zeros, poles=poles, excess=excess,
        margin=margin, omega=w,
    )
