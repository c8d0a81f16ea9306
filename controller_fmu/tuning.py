"""Order-n controller tuning: gain, zeros and poles adjusted directly for the peak RP mu.

`tune_reduced` minimizes the peak robust-performance mu of a fixed-order controller over its
zero-pole-gain parameters, with the poles kept in the left half-plane by construction and the closed
loops with the nominal and every perturbed model stable. With ``sample_time`` the criterion is the
larger of the continuous RP mu (`mu.RpMuGrid`) and the RP mu of the 1 kHz sampled loop the controller
runs in (its exact ZOH with the ZOH plant, `sampled.SampledRpMuGrid`), and the sampled loops must be
stable too (`sampled.SampledLoopFamily`): the order-4 controller is then robust in both loops at once
(docs/design.md, "Tuned for the loop it runs in"). `best_tuned_reduction` picks the start among the
reductions of every D-K iterate (`reduction.reduction_candidates`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
from scipy.optimize import minimize

from .loops import LoopFamily, StateSpaceData, as_ss, default_grid
from .mu import RpMuGrid, analyse_controller
from .problem import ChannelProblem
from .reduction import ReducedController, ReductionError, modal_realization, reduction_candidates
from .sampled import SampledLoopFamily, SampledRpMuGrid, sampled_grid, sampled_rp_mu

__all__ = [
    "ROOT_MAGNITUDE_BAND",
    "SAMPLED_TUNING_LOW",
    "ZpkController",
    "zoh_realization",
    "zoh_response",
    "tune_reduced",
    "tuning_peak",
    "best_tuned_reduction",
]

#: Magnitudes [rad/s] within which `tune_reduced` keeps every zero and pole of the controller.
ROOT_MAGNITUDE_BAND: tuple[float, float] = (1e-4, 1e7)

#: Lowest frequency [rad/s] of the sampled RP mu curve inside the tuning. Below it the sampled loop is
#: the continuous one to O(w h) <= 1e-3 relative (ZOH keeps the DC gain), and the continuous curve,
#: part of the criterion, covers it; the z-polynomials lose digits as z -> 1 (|z - 1| = w h).
SAMPLED_TUNING_LOW: float = 0.5


@dataclass(frozen=True)
class ZpkController:
    """K(s) = gain * prod(s - z) / prod(s - p), real coefficients (conjugate pairs kept together)."""

    gain: float
    zeros: tuple  # complex
    poles: tuple  # complex

    def polynomials(self) -> tuple[np.ndarray, np.ndarray]:
        num = self.gain * np.real(np.poly(np.array(self.zeros))) if self.zeros else np.array([self.gain])
        if len(self.zeros) > len(self.poles):
            raise ReductionError(f"controller with {len(self.zeros)} zeros and {len(self.poles)} poles is improper")
        den = np.real(np.poly(np.array(self.poles))) if self.poles else np.array([1.0])
        return np.atleast_1d(num), np.atleast_1d(den)

    def state_space(self) -> StateSpaceData:
        """A balanced-modal realization (well conditioned for wide pole spreads)."""
        num, den = self.polynomials()
        return modal_realization(as_ss(control.tf(num, den)))


def _zpk_of(K: StateSpaceData) -> ZpkController:
    tf = control.tf(K.to_control())
    num = np.trim_zeros(np.asarray(tf.num[0][0], dtype=float), "f")
    den = np.asarray(tf.den[0][0], dtype=float)
    gain = num[0] / den[0]
    return ZpkController(float(gain), tuple(np.roots(num)), tuple(np.roots(den)))


class _RootCodec:
    """Map roots to unconstrained parameters: real roots by log|r| (sign fixed), pairs by (log|l|, damping).

    A pair with magnitude m and damping z is the real factor s^2 + 2 z m s + m^2; the damping is a
    sigmoid of its parameter for stable roots (0 < z < 1) and a tanh otherwise (-1 < z < 1).
    """

    def __init__(self, roots, stable: bool):
        roots = np.asarray(roots, dtype=complex)
        self.stable = stable
        reals, pairs = [], []
        for r in roots:
            if abs(r.imag) <= 1e-9 * max(1.0, abs(r)):
                reals.append(r.real)
            elif r.imag > 0:
                pairs.append(r)
        self.real_signs = [(-1.0 if stable else float(np.sign(r) or -1.0)) for r in reals]
        self.reals0 = np.array(reals)
        self.pairs0 = np.array(pairs)
        self.n_real = len(reals)
        self.n_pairs = len(pairs)

    def encode(self) -> np.ndarray:
        values = [np.log(max(abs(r), 1e-12)) for r in self.reals0]
        for p in self.pairs0:
            mag = abs(p)
            zeta = -p.real / mag
            if self.stable:
                zeta = np.clip(zeta, 1e-6, 1 - 1e-6)
                values += [np.log(mag), np.log(zeta / (1 - zeta))]
            else:
                zeta = np.clip(zeta, -1 + 1e-6, 1 - 1e-6)
                values += [np.log(mag), np.arctanh(zeta)]
        return np.array(values, dtype=float)

    def _parts(self, theta) -> tuple[list[float], list[float], list[float]]:
        """Real roots, pair magnitudes and pair dampings (plain floats: a handful per controller)."""
        nr = self.n_real
        reals = [sign * math.exp(t) for sign, t in zip(self.real_signs, theta[:nr], strict=False)]
        mags = [math.exp(t) for t in theta[nr::2]]
        if self.stable:
            zetas = [1.0 / (1.0 + math.exp(-t)) if t > -700 else 0.0 for t in theta[nr + 1::2]]
        else:
            zetas = [math.tanh(t) for t in theta[nr + 1::2]]
        return reals, mags, zetas

    def factors(self, theta) -> tuple[list[float], list[tuple[float, float]]]:
        """The real roots r (factors s - r) and the pairs' (b, c) (factors s^2 + b s + c)."""
        reals, mags, zetas = self._parts(theta)
        return reals, [(2.0 * zeta * mag, mag * mag) for mag, zeta in zip(mags, zetas, strict=False)]

    def decode(self, theta: np.ndarray) -> list[complex]:
        reals, mags, zetas = self._parts(theta)
        roots = [complex(r) for r in reals]
        for mag, zeta in zip(mags, zetas, strict=False):
            re, im = -zeta * mag, mag * math.sqrt(max(1 - zeta * zeta, 0.0))
            roots += [complex(re, im), complex(re, -im)]
        return roots

    @staticmethod
    def polynomial(factors) -> np.ndarray:
        """prod (s - r) prod (s^2 + b s + c), real coefficients, highest power first."""
        reals, quadratics = factors
        poly = np.array([1.0])
        for r in reals:
            poly = np.convolve(poly, [1.0, -r])
        for b, c in quadratics:
            poly = np.convolve(poly, [1.0, b, c])
        return poly

    @staticmethod
    def response(factors, s: np.ndarray, s_squared: np.ndarray) -> np.ndarray:
        """The product of the factors at ``s`` (N,); ``s_squared`` = s**2 (real on the imaginary axis)."""
        reals, quadratics = factors
        value = np.ones(s.shape, dtype=complex)
        for r in reals:
            value *= s - r
        for b, c in quadratics:
            value *= (s_squared + c) + b * s
        return value

    @property
    def size(self) -> int:
        return self.n_real + 2 * self.n_pairs


def _tuning_start(channel: ChannelProblem, K: StateSpaceData, root_band, biproper: bool) -> ZpkController:
    """``K`` in zero-pole-gain form, zeros beyond the band folded into the gain, optionally made biproper."""
    start = _zpk_of(K)
    if any(p.real >= 0 for p in start.poles):
        raise ReductionError(f"channel {channel.name!r}: tune_reduced needs a stable controller")
    # a zero beyond the band (e.g. at 1e12 rad/s from a D that is zero up to rounding) acts as the
    # constant -z over the whole band: fold it into the gain instead of clipping it onto the band's edge
    far = [z for z in start.zeros if abs(z) > root_band[1]]
    if far:
        kept = tuple(z for z in start.zeros if abs(z) <= root_band[1])
        start = ZpkController(float(np.real(start.gain * np.prod([-z for z in far]))), kept, start.poles)
    if biproper and len(start.zeros) < len(start.poles) and np.isfinite(root_band[1]):
        corner = 0.5 * root_band[1]
        start = ZpkController(start.gain / corner, tuple(start.zeros) + (complex(-corner),), start.poles)
    return start


class _ZpkParameters:
    """theta = (log|gain|, zero parameters, pole parameters) of a controller, with its bounds: root
    magnitudes within ``root_band`` (a pole at the origin is not stable), damping and gain within +-40."""

    def __init__(self, start: ZpkController, root_band: tuple[float, float]):
        self.zeros = _RootCodec(start.zeros, stable=False)
        self.poles = _RootCodec(start.poles, stable=True)
        self.gain_sign = np.sign(start.gain) or 1.0
        self.nz = self.zeros.size
        theta0 = np.concatenate([[np.log(abs(start.gain))], self.zeros.encode(), self.poles.encode()])
        self.lower = np.full(theta0.size, -40.0)
        self.upper = np.full(theta0.size, 40.0)
        for offset, codec in ((1, self.zeros), (1 + self.nz, self.poles)):
            mags = [offset + k for k in range(codec.n_real)] + [offset + codec.n_real + 2 * k for k in range(codec.n_pairs)]
            self.lower[mags] = np.log(root_band[0])
            self.upper[mags] = np.log(root_band[1])
        self.theta0 = np.clip(theta0, self.lower + 1e-9, self.upper - 1e-9)

    def controller(self, theta: np.ndarray) -> ZpkController:
        return ZpkController(float(self.gain_sign * np.exp(theta[0])), tuple(self.zeros.decode(theta[1:1 + self.nz])),
                             tuple(self.poles.decode(theta[1 + self.nz:])))

    def factors(self, theta: np.ndarray):
        """(gain, the zeros' factors, the poles' factors) of ``theta`` (`_RootCodec.factors`)."""
        return (self.gain_sign * math.exp(theta[0]), self.zeros.factors(theta[1:1 + self.nz]),
                self.poles.factors(theta[1 + self.nz:]))

    @staticmethod
    def polynomials(factors) -> tuple[np.ndarray, np.ndarray]:
        gain, zeros, poles = factors
        return gain * _RootCodec.polynomial(zeros), _RootCodec.polynomial(poles)

    @staticmethod
    def response(factors, s: np.ndarray, s_squared: np.ndarray) -> np.ndarray:
        """K(s) on ``s`` (``s_squared`` = s**2)."""
        gain, zeros, poles = factors
        return gain * (_RootCodec.response(zeros, s, s_squared) / _RootCodec.response(poles, s, s_squared))


#: Cost of a parameter vector that leaves the bounds or destabilizes a loop (above every mu reached).
_REJECTED = 1e6


def _expm_minus_identity(M: np.ndarray) -> np.ndarray:
    """e^M - I of a small matrix, without forming e^M (whose identity part would swamp the small
    entries of a slow mode): order-16 Taylor series of (e^X - I) for X = M / 2^s with ||X||_1 <= 1/2
    (truncation <= 2^-17/17! < 1e-19), then s times E -> 2E + E^2 (the squaring of I + E). scipy's
    expm spends ~2 ms of set-up on a 5 x 5 matrix; this takes ~30 us, for thousands of tuning steps."""
    norm = float(np.max(np.sum(np.abs(M), axis=0))) if M.size else 0.0
    squarings = max(0, math.ceil(math.log2(norm / 0.5))) if norm > 0.5 else 0
    X = M / (2.0 ** squarings)
    term = X.copy()
    out = X.copy()
    for k in range(2, 17):
        term = term @ X / k
        out += term
    for _ in range(squarings):
        out = 2.0 * out + out @ out
    return out


def zoh_realization(factors, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(Ad - I, Bd, C, D) of the exact ZOH at step ``h`` of the controller given by
    `_ZpkParameters.factors` (gain, zero factors, pole factors): K_d(z) = D + C ((z - 1) I - (Ad - I))^-1 Bd.

    The realization is the companion form in sigma = s h (roots times h, magnitudes <= pi for a band
    below pi/h: well scaled); [Ad - I, Bd] from `_expm_minus_identity` of [A B; 0 0]. Ad - I, not Ad:
    the slow modes (e^{p h} within 1e-6 of 1) and the loop's frequencies (|z - 1| = w h) sit near
    z = 1, where I + (Ad - I) would round the small entries away. (Polynomial coefficients, in z or in
    z - 1, lose up to six digits here: their small trailing coefficients carry absolute rounding.)
    """
    gain, (zero_reals, zero_pairs), (pole_reals, pole_pairs) = factors
    n_zeros, n_poles = len(zero_reals) + 2 * len(zero_pairs), len(pole_reals) + 2 * len(pole_pairs)
    scaled = lambda reals, pairs: ([r * h for r in reals], [(b * h, c * h * h) for b, c in pairs])  # noqa: E731
    num = gain * h ** (n_poles - n_zeros) * _RootCodec.polynomial(scaled(zero_reals, zero_pairs))
    den = _RootCodec.polynomial(scaled(pole_reals, pole_pairs))
    num = np.concatenate([np.zeros(n_poles + 1 - num.size), num])
    d = float(num[0])
    block = np.zeros((n_poles + 1, n_poles + 1))
    block[0, :n_poles] = -den[1:]
    block[1:n_poles, :n_poles - 1] = np.eye(n_poles - 1)
    block[0, n_poles] = 1.0
    phi = _expm_minus_identity(block)  # [Ad - I, Bd; 0, 0]
    return phi[:n_poles, :n_poles], phi[:n_poles, n_poles:], num[1:] - d * den[1:], d


def zoh_response(realization, zeta: np.ndarray) -> np.ndarray:
    """K_d at z = 1 + ``zeta`` of a `zoh_realization` (batched solves: no polynomial in z is formed)."""
    E, Bd, C, d = realization
    n = E.shape[0]
    if n == 0:
        return np.full(zeta.shape, d, dtype=complex)
    lhs = zeta[:, None, None] * np.eye(n)[None] - E[None]
    sol = np.linalg.solve(lhs, np.broadcast_to(Bd, (zeta.size, n, 1)))[:, :, 0]
    return sol @ C + d


class _Criterion:
    """The tuning's peak-mu criterion on fixed grids: the continuous RP mu, and with a sample time h
    also the sampled loop's (weights at s = jw, loop at z = e^{jwh}); stability of every loop."""

    def __init__(self, channel: ChannelProblem, a: float, grid: np.ndarray, degree: int, h: float | None):
        self.channel, self.a, self.grid, self.h = channel, a, grid, h
        self.rp = RpMuGrid(channel, a, grid)
        plants = [channel.G, *channel.perturbed]
        self.stability = LoopFamily.of_systems(plants, controller_degree=degree)
        if h is not None:
            self.sampled_grid = sampled_grid(h)[sampled_grid(h) >= SAMPLED_TUNING_LOW]
            self.rp_d = SampledRpMuGrid(channel, a, h, self.sampled_grid)
            self.stability_d = SampledLoopFamily(plants, h)

    def curve(self, factors, zoh_d: tuple | None = None) -> np.ndarray:
        """The criterion's curve (continuous, then sampled; ``zoh_d``: its `zoh_realization` if known)."""
        continuous = self.rp.curve(_ZpkParameters.response(factors, self.rp.s, self.rp.s_squared))
        if self.h is None:
            return continuous
        realization = zoh_realization(factors, self.h) if zoh_d is None else zoh_d
        return np.concatenate([continuous, self.rp_d.curve(zoh_response(realization, self.rp_d.zeta))])

    def stable_curve(self, factors) -> np.ndarray | None:
        """The curve when every loop (continuous and, with h, sampled) is stable, else None."""
        if not self.stability.stable(*_ZpkParameters.polynomials(factors)):
            return None
        if self.h is None:
            return self.curve(factors)
        E, Bd, C, d = zoh_d = zoh_realization(factors, self.h)
        return self.curve(factors, zoh_d) if self.stability_d.stable(E + np.eye(E.shape[0]), Bd, C, d) else None

    def peak(self, K) -> tuple[float, bool]:
        """(the criterion's peak, stable everywhere) of a state-space controller ``K``."""
        return tuning_peak(self.channel, K, a=self.a, omega=self.grid, sample_time=self.h)


def tuning_peak(channel: ChannelProblem, K, *, a: float | None = None, omega: np.ndarray | None = None,
                sample_time: float | None = None) -> tuple[float, bool]:
    """(peak RP mu, stable with every model) of ``K``: continuous, or with ``sample_time`` the larger of
    the continuous and the sampled loop's peak (`sampled.sampled_rp_mu`), stable in both loops."""
    continuous = analyse_controller(channel, K, a=a, omega=omega)
    if sample_time is None:
        return continuous.peak_mu, continuous.all_stable
    sampled = sampled_rp_mu(channel, K, sample_time, a=a)
    return max(continuous.peak_mu, sampled.peak_mu), continuous.all_stable and sampled.all_stable


def _minimize_peak(cost, curve, theta0, lower, upper, max_evaluations: int, rounds: int) -> tuple[np.ndarray, float]:
    """Rounds of Nelder-Mead on ``cost`` (robust to the kinks of a peak), each followed by SLSQP on the
    epigraph form min t s.t. mu(w_k) = ``curve(theta)[k]`` <= t on the grid (smooth in theta), each from
    the best point so far."""
    best_theta, best_cost = theta0, cost(theta0)
    bounds = [(lo_, hi_) for lo_, hi_ in zip(lower, upper, strict=False)] + [(0.0, None)]
    for _ in range(rounds):
        res = minimize(cost, best_theta, method="Nelder-Mead",
                       options={"maxfev": max_evaluations // rounds, "xatol": 1e-7, "fatol": 1e-9, "adaptive": True})
        if res.fun < best_cost:
            best_theta, best_cost = res.x, float(res.fun)
        try:
            # the constraints' Jacobian by finite differences: with the exact one SLSQP's longer steps
            # end some starts far worse (one paper-gamma start: at 0.95 instead of 0.82 after the short tuning)
            res = minimize(lambda x: x[-1], np.append(best_theta, best_cost),
                           jac=lambda x: np.append(np.zeros(x.size - 1), 1.0), method="SLSQP",
                           constraints=[{"type": "ineq", "fun": lambda x: x[-1] - curve(x[:-1])}],
                           bounds=bounds, options={"maxiter": 100, "ftol": 1e-10})
            polished = cost(res.x[:-1])
            if polished < best_cost:
                best_theta, best_cost = res.x[:-1], polished
        except (ValueError, np.linalg.LinAlgError):
            pass
    return best_theta, best_cost


def tune_reduced(
    channel: ChannelProblem,
    K,
    *,
    a: float | None = None,
    omega: np.ndarray | None = None,
    max_evaluations: int = 1500,
    rounds: int = 3,
    root_band: tuple[float, float] = ROOT_MAGNITUDE_BAND,
    biproper: bool = False,
    sample_time: float | None = None,
) -> StateSpaceData:
    """Minimize peak RP mu over the gain, zeros and poles of ``K`` (order kept, poles stable).

    Nelder-Mead on the log-parametrized roots, from ``K``, then SLSQP (`_minimize_peak`); any
    candidate whose closed loop with the nominal or a perturbed model is unstable is rejected
    (Routh's test, `loops.LoopFamily`). Returns ``K`` itself if nothing improves.
    Every zero and pole magnitude stays within ``root_band`` [rad/s] (the design passes pi/h as its
    upper end: no mode above the Nyquist frequency of the 1 kHz loop).
    With ``biproper`` a strictly proper ``K`` first gets one more zero, at half the band's upper end
    (its gain rescaled so that K is unchanged well below it): the tuning may then give K a direct
    feedthrough instead of pushing a pole to the band's edge to mimic one.
    With ``sample_time`` h the criterion is max(continuous, sampled ZOH) RP mu and the sampled loops
    with every model must be stable too (`_Criterion`).
    """
    a_value = channel.a_mu if a is None else float(a)
    grid = default_grid() if omega is None else np.asarray(omega, dtype=float)
    K = as_ss(K)
    start = _tuning_start(channel, K, root_band, biproper)
    params = _ZpkParameters(start, root_band)
    criterion = _Criterion(channel, a_value, grid, len(start.poles), sample_time)

    def curve(theta) -> np.ndarray:
        return criterion.curve(params.factors(theta))

    def cost(theta) -> float:
        if not np.all(np.isfinite(theta)) or np.any(theta < params.lower) or np.any(theta > params.upper):
            return _REJECTED
        values = criterion.stable_curve(params.factors(theta))
        value = _REJECTED if values is None else float(np.max(values))
        return value if math.isfinite(value) else _REJECTED

    best_theta, best_cost = _minimize_peak(cost, curve, params.theta0, params.lower, params.upper,
                                           max_evaluations, rounds)
    if best_cost >= _REJECTED:
        raise ReductionError(f"channel {channel.name!r}: the controller to tune has an unstable closed loop")
    tuned = params.controller(best_theta).state_space()
    # never worse than the controller given (the folded start differs from it by rounding only)
    given_peak, given_stable = criterion.peak(K)
    if given_stable and given_peak <= criterion.peak(tuned)[0]:
        return K
    return tuned


def best_tuned_reduction(channel: ChannelProblem, controllers, order: int = 4, *, max_evaluations: int = 1500,
                         root_band: tuple[float, float] = ROOT_MAGNITUDE_BAND, biproper: bool = True,
                         sample_time: float | None = None, sampled_evaluations: int = 2000
                         ) -> tuple[ReducedController, StateSpaceData, float]:
    """Tune every reduction candidate briefly, then the best one fully: (its candidate, K, peak).

    Which start the order-4 tuning ends best from is not predicted by the untuned peak mu (a start at
    1.08 can end at 0.824 while one at 0.857 ends at 0.831), so every candidate gets a short tuning
    (a fifth of the budget, one round) and the best result is tuned again with the whole budget, both
    for the continuous RP mu. With ``sample_time`` that continuous optimum is the start of a last
    tuning for max(continuous, sampled) RP mu (``sampled_evaluations``, four rounds): from there it
    ends lower (paper gamma: 0.8299) than the same criterion from the reductions themselves (0.8302,
    their sampled mu up to 1.1 pulls the search elsewhere), at a fraction of the cost. The peak
    returned is `tuning_peak`'s with ``sample_time``.
    """
    results = []
    for candidate in reduction_candidates(channel, controllers, order):
        try:
            K = tune_reduced(channel, candidate.K, max_evaluations=max(max_evaluations // 5, 50), rounds=1,
                             root_band=root_band, biproper=biproper)
        except ReductionError:
            continue
        analysis = analyse_controller(channel, K)
        if analysis.all_stable:
            results.append((analysis.peak_mu, candidate.source_iterate, candidate.method, candidate, K))
    if not results:
        raise ReductionError(f"channel {channel.name!r}: no reduction candidate could be tuned")
    _, _, _, candidate, K = min(results, key=lambda r: r[:3])
    tuned = tune_reduced(channel, K, max_evaluations=max_evaluations, root_band=root_band, biproper=biproper)
    if sample_time is not None:
        tuned = tune_reduced(channel, tuned, max_evaluations=sampled_evaluations, rounds=4, root_band=root_band,
                             biproper=biproper, sample_time=sample_time)
    return candidate, tuned, tuning_peak(channel, tuned, sample_time=sample_time)[0]
