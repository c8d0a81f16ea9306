"""The PID baseline of the paper's Fig. 14, tuned per channel by a rule that makes the comparison fair.

K(s) = kp + ki/s + kd s/(tf s + 1) (parallel form, docs/interfaces.md). The rule (`tune_pid`):

    minimize   IAE = int_0^T |e(t)| dt   of the nominal loop's unit-step tracking error e = S r
    subject to Ms = ||S||_inf <= ms_bound        (2 by default, or the mu controller's Ms)
               ||W_u K S||_inf <= effort_bound, W_u = alpha (the effort weight the H-inf / mu designs
                                                use; effort_bound 1 by default, or the mu controller's)
               the loop stable with the nominal plant and with every perturbed plant
               optionally ||W T||_inf <= 1 (robust stability for the uncertainty weight W, which the
               H-inf / mu designs also guarantee)
               kp, ki, kd >= 0, tf >= tf_min

so the PID gets the same effort budget and a robustness bound no looser than the robust controllers'.
The search is Nelder-Mead on log-gains from fixed, deterministic start points, with an infeasible point
valued above every feasible one (a barrier); the norms are taken on a log grid with a 0.1 % margin
during the search and refined between grid points for the reported numbers.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import control
import numpy as np
import scipy.optimize
import scipy.signal

from .loops import LoopFamily
from .runtime.spec import PidGains

__all__ = [
    "PidTuningError",
    "PidTuning",
    "LoopBudget",
    "pid_transfer_function",
    "tune_pid",
    "evaluate_pid",
    "controller_budget",
]


class PidTuningError(ValueError):
    """Bad input to the PID tuning, or no gains meet the constraints (the message says which)."""


@dataclass(frozen=True)
class PidTuning:
    """The tuned PID of one channel (``gains``, the one PID type `runtime.spec.PidGains`) and the numbers
    it achieves on the tuning problem.

    ``iae`` is on the nominal plant over [0, ``horizon``] s; ``ms`` = ||S||_inf and ``effort_norm`` =
    ||alpha K S||_inf on the nominal plant; ``max_pole_real`` is the largest closed-loop pole real part
    over the nominal and every perturbed plant (< 0: all stable); ``wt_norm`` = ||W T||_inf for the
    uncertainty weight W when one was given (None otherwise).
    """

    gains: PidGains
    iae: float
    ms: float
    effort_norm: float
    max_pole_real: float
    ms_bound: float
    alpha: float
    horizon: float
    wt_norm: float | None = None

    def transfer_function(self) -> control.TransferFunction:
        """K(s) = kp + ki/s + kd s/(tf s + 1) as one transfer function."""
        g = self.gains
        return pid_transfer_function(g.kp, g.ki, g.kd, g.tf)


@dataclass(frozen=True)
class LoopBudget:
    """What a controller spends on a plant: Ms = ||S||_inf and ||alpha K S||_inf (``effort_norm``)."""

    ms: float
    effort_norm: float


def controller_budget(G, K, alpha: float) -> LoopBudget:
    """Ms and ||alpha K S||_inf of any SISO controller K on G (e.g. the reduced mu controller), so the
    PID can be given the same budget: ``tune_pid(G, alpha, ..., ms_bound=b.ms, effort_bound=b.effort_norm)``.

    Evaluated in state space (`controller_fmu.loops`, exact for controllers with poles up to 1e6 rad/s)
    on 12001 points from 1e-4 to 1e8 rad/s, each peak refined on a 401-point grid between the
    neighbours of its grid maximum, and the limits at infinity (S -> 1, K S -> K(inf)) included.
    """
    from .loops import as_ss, loop_response

    if not (isinstance(alpha, (int, float)) and math.isfinite(alpha) and alpha > 0):
        raise PidTuningError(f"controller budget: alpha must be a finite positive number; got {alpha!r}")
    _plant_polynomials(G, "controller budget: G")
    if not isinstance(K, control.LTI):
        raise PidTuningError(f"controller budget: K must be a python-control LTI system; got {type(K).__name__}")
    omega = np.logspace(-4, 8, 12001)
    response = loop_response(G, K, omega)

    def peak(pick, limit: float) -> float:
        values = np.abs(pick(response))
        k = int(np.argmax(values))
        local = np.logspace(math.log10(omega[max(k - 1, 0)]), math.log10(omega[min(k + 1, omega.size - 1)]), 401)
        return max(float(values[k]), float(np.max(np.abs(pick(loop_response(G, K, local))))), limit)

    peaks = (peak(lambda r: r.S, 1.0), peak(lambda r: r.KS, abs(float(as_ss(K).D[0, 0]))))
    return LoopBudget(ms=peaks[0], effort_norm=alpha * peaks[1])


def _pid_polynomials(kp: float, ki: float, kd: float, tf: float) -> tuple[np.ndarray, np.ndarray]:
    num = np.array([kp * tf + kd, kp + ki * tf, ki])
    den = np.array([tf, 1.0, 0.0])
    return num, den


def pid_transfer_function(kp: float, ki: float, kd: float, tf: float) -> control.TransferFunction:
    """K(s) = kp + ki/s + kd s/(tf s + 1); tf > 0."""
    for name, value in (("kp", kp), ("ki", ki), ("kd", kd), ("tf", tf)):
        if not math.isfinite(value):
            raise PidTuningError(f"PID: {name} must be finite; got {value!r}")
    if tf <= 0.0:
        raise PidTuningError(f"PID: tf must be > 0 (the derivative filter time constant); got {tf!r}")
    num, den = _pid_polynomials(kp, ki, kd, tf)
    return control.tf(num, den)


def _plant_polynomials(G, what: str) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(G, control.LTI):
        raise PidTuningError(f"{what} must be a python-control LTI system; got {type(G).__name__}")
    tf = control.tf(G)
    if tf.ninputs != 1 or tf.noutputs != 1:
        raise PidTuningError(f"{what} must be SISO; got {tf.noutputs} outputs x {tf.ninputs} inputs")
    if not tf.isctime():
        raise PidTuningError(f"{what} must be continuous-time; got sampling time {tf.dt}")
    num = np.trim_zeros(np.asarray(tf.num[0][0], dtype=float), "f")
    den = np.trim_zeros(np.asarray(tf.den[0][0], dtype=float), "f")
    if num.size == 0:
        raise PidTuningError(f"{what} is zero")
    if num.size >= den.size:
        raise PidTuningError(
            f"{what} must be strictly proper; numerator degree {num.size - 1} >= denominator degree {den.size - 1}"
        )
    return num, den


class _Loop:
    """Fast evaluation of one plant's loop with a PID, by polynomials (the orders here are <= 5)."""

    def __init__(self, num: np.ndarray, den: np.ndarray, omega: np.ndarray):
        self.num, self.den = num, den
        s = 1j * omega
        self.g_num = np.polyval(num, s)
        self.g_den = np.polyval(den, s)
        self.s = s
        self.s_squared = -omega * omega  # s^2 at s = jw, exactly real

    def sensitivities(self, k_num, k_den) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """|S(jw)|, |K S(jw)| and |T(jw)| on the grid (K's polynomials have 3 coefficients)."""
        kn = (k_num[0] * self.s_squared + k_num[2]) + k_num[1] * self.s
        kd = (k_den[0] * self.s_squared + k_den[2]) + k_den[1] * self.s
        g_den_kd = self.g_den * kd
        inverse = 1.0 / (g_den_kd + self.g_num * kn)
        return np.abs(g_den_kd * inverse), np.abs(self.g_den * kn * inverse), np.abs(self.g_num * kn * inverse)


def _roots(coeffs: np.ndarray) -> np.ndarray:
    """Roots of a polynomial with a nonzero leading coefficient (companion eigenvalues, no trimming)."""
    n = coeffs.size - 1
    companion = np.zeros((n, n))
    companion[0, :] = -coeffs[1:] / coeffs[0]
    companion[np.arange(1, n), np.arange(n - 1)] = 1.0
    return np.linalg.eigvals(companion)


def _step_error(num: np.ndarray, den: np.ndarray, k_num: np.ndarray, k_den: np.ndarray, t: np.ndarray) -> np.ndarray:
    """e(t) for a unit step reference: the inverse Laplace transform of S(s)/s, by residues.

    S/s = den_G den_K / (s char); den_K = s (tf s + 1), so S/s = den_G (tf s + 1) / char, strictly
    proper. Distinct poles give e(t) = sum_i Q(l_i)/char'(l_i) e^{l_i t}; near-repeated poles fall back
    to the exact (matrix-exponential) impulse response of Q/char by scipy.
    """
    char = np.convolve(den, k_den)
    kn = np.convolve(num, k_num)
    char[char.size - kn.size :] += kn
    q = np.convolve(den, k_den[:-1])  # den_G (tf s + 1)
    roots = _roots(char)
    gaps = np.abs(roots[:, None] - roots[None, :])
    np.fill_diagonal(gaps, np.inf)
    if np.min(gaps) > 1e-6 * max(1.0, float(np.max(np.abs(roots)))):
        dchar = char[:-1] * np.arange(char.size - 1, 0, -1)
        residues = np.polyval(q, roots) / np.polyval(dchar, roots)
        return np.real(np.exp(np.outer(t, roots)) @ residues)
    _, e = scipy.signal.impulse((q, char), T=t)
    return np.asarray(e, dtype=float)


def _refined_peak(magnitude_of, omega: np.ndarray, values: np.ndarray, limit: float) -> float:
    """Peak of a smooth magnitude from grid values, refined between the neighbours of the grid maximum."""
    k = int(np.argmax(values))
    peak = float(values[k])
    lo = math.log(omega[max(k - 1, 0)])
    hi = math.log(omega[min(k + 1, omega.size - 1)])
    if hi > lo:
        res = scipy.optimize.minimize_scalar(
            lambda x: -magnitude_of(math.exp(x)), bounds=(lo, hi), method="bounded", options={"xatol": 1e-10}
        )
        peak = max(peak, float(-res.fun))
    return max(peak, limit)


def evaluate_pid(
    G,
    alpha: float,
    kp: float,
    ki: float,
    kd: float,
    tf: float,
    perturbed: Sequence = (),
    *,
    ms_bound: float = 2.0,
    horizon: float = 3.0,
    dt: float = 1e-3,
    weight=None,
) -> PidTuning:
    """The numbers of `PidTuning` for given gains: IAE, Ms, ||alpha K S||_inf, ||W T||_inf (peaks refined
    between grid points), worst closed-loop pole over all plants."""
    num, den = _plant_polynomials(G, "PID tuning: G")
    omega = _omega_grid()
    loop = _Loop(num, den, omega)
    k_num, k_den = _pid_polynomials(kp, ki, kd, tf)
    plants = [(num, den)] + [_plant_polynomials(g, f"PID tuning: perturbed[{i}]") for i, g in enumerate(perturbed)]
    worst = max(float(np.max(np.roots(np.polyadd(np.polymul(d, k_den), np.polymul(n, k_num))).real)) for n, d in plants)
    s_mag, ks_mag, t_mag = loop.sensitivities(k_num, k_den)
    w_num, w_den = _weight_polynomials(weight)

    def at(w: float) -> tuple[float, float, float]:
        single = _Loop(num, den, np.array([w]))
        a, b, c = single.sensitivities(k_num, k_den)
        weight_mag = abs(np.polyval(w_num, 1j * w) / np.polyval(w_den, 1j * w))
        return float(a[0]), float(b[0]), float(c[0]) * weight_mag

    ms = _refined_peak(lambda w: at(w)[0], omega, s_mag, 1.0)
    ks = _refined_peak(lambda w: at(w)[1], omega, ks_mag, abs(kp + kd / tf))
    wt = None
    if weight is not None:
        weight_mag = np.abs(np.polyval(w_num, 1j * omega) / np.polyval(w_den, 1j * omega))
        wt = _refined_peak(lambda w: at(w)[2], omega, t_mag * weight_mag, 0.0)
    t = np.arange(int(round(horizon / dt)) + 1) * dt
    iae = float(np.trapezoid(np.abs(_step_error(num, den, k_num, k_den, t)), t)) if worst < 0 else math.inf
    return PidTuning(
        gains=PidGains(kp=float(kp), ki=float(ki), kd=float(kd), tf=float(tf)), iae=iae, ms=ms,
        effort_norm=alpha * ks, max_pole_real=worst, ms_bound=float(ms_bound), alpha=float(alpha), horizon=float(horizon), wt_norm=wt,
    )


def _weight_polynomials(weight) -> tuple[np.ndarray, np.ndarray]:
    """(num, den) of the uncertainty weight (1 when None); it must be stable and proper."""
    if weight is None:
        return np.array([1.0]), np.array([1.0])
    if not isinstance(weight, control.LTI):
        raise PidTuningError(f"PID tuning: weight must be a python-control LTI system; got {type(weight).__name__}")
    tf = control.tf(weight)
    if tf.ninputs != 1 or tf.noutputs != 1 or not tf.isctime():
        raise PidTuningError("PID tuning: weight must be a SISO continuous-time system")
    num = np.trim_zeros(np.asarray(tf.num[0][0], dtype=float), "f")
    den = np.trim_zeros(np.asarray(tf.den[0][0], dtype=float), "f")
    if num.size > den.size:
        raise PidTuningError(
            f"PID tuning: weight must be proper; numerator degree {num.size - 1} > denominator degree {den.size - 1}"
        )
    return num, den


def _omega_grid() -> np.ndarray:
    return np.logspace(-3, 5, 801)


def _check_tuning_numbers(**values: float) -> None:
    """Every number finite and > 0, ms_bound > 1, dt < horizon (PidTuningError naming the first that is not)."""
    for name, value in values.items():
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise PidTuningError(f"PID tuning: {name} must be a finite positive number; got {value!r}")
    if values["ms_bound"] <= 1.0:
        raise PidTuningError(f"PID tuning: ms_bound must exceed 1 (||S||_inf >= 1 always); got {values['ms_bound']!r}")
    if values["dt"] >= values["horizon"]:
        raise PidTuningError(f"PID tuning: dt ({values['dt']}) must be smaller than horizon ({values['horizon']})")


def _trapezoid_weights(t: np.ndarray) -> np.ndarray:
    """w with w @ y = the trapezoid rule's integral of y over t (np.trapezoid's sum, rearranged)."""
    steps = np.diff(t)
    weights = np.zeros(t.size)
    weights[:-1] += 0.5 * steps
    weights[1:] += 0.5 * steps
    return weights


def _multistart(objective, violation, static_gain: float, tf_min: float, penalty_base: float):
    """The best Nelder-Mead result over the fixed start points (None if no start is feasible).

    Each start (kp, ki, kd, tf), in units of 1/``static_gain``, is halved until ``violation`` is 0;
    a start that never gets there is skipped. ``objective`` takes the log-parameters
    (log kp, log ki, log kd, log(tf - ``tf_min``)) and is ``penalty_base`` or more where infeasible.
    """
    starts = [(0.5, 2.0, 0.05, 0.02), (2.0, 5.0, 0.2, 0.01), (1.0, 10.0, 0.02, 0.05), (5.0, 10.0, 0.5, 0.02)]
    best = None
    for kp0, ki0, kd0, tf0 in starts:
        scale = 1.0 / static_gain
        kp0, ki0, kd0 = kp0 * scale, ki0 * scale, kd0 * scale
        tf0 = max(tf0, 2 * tf_min)
        for _ in range(40):
            if violation(kp0, kd0, tf0, *_pid_polynomials(kp0, ki0, kd0, tf0)) == 0.0:
                break
            kp0, ki0, kd0 = kp0 / 2, ki0 / 2, kd0 / 2
        else:
            continue
        x0 = np.array([math.log(kp0), math.log(ki0), math.log(kd0), math.log(tf0 - tf_min)])
        res = scipy.optimize.minimize(
            objective, x0, method="Nelder-Mead", options={"xatol": 1e-7, "fatol": 1e-9, "maxiter": 4000, "maxfev": 6000}
        )
        # one restart from the result: Nelder-Mead's simplex often collapses on a constraint boundary
        res = scipy.optimize.minimize(
            objective, res.x, method="Nelder-Mead", options={"xatol": 1e-8, "fatol": 1e-10, "maxiter": 4000, "maxfev": 6000}
        )
        if res.fun < penalty_base and (best is None or res.fun < best.fun):
            best = res
    return best


def tune_pid(
    G,
    alpha: float,
    perturbed: Sequence = (),
    *,
    ms_bound: float = 2.0,
    horizon: float = 3.0,
    dt: float = 1e-3,
    tf_min: float = 1e-3,
    weight=None,
    effort_bound: float = 1.0,
) -> PidTuning:
    """PID gains minimizing the nominal step IAE under the Ms, effort and stability constraints.

    ``G`` and ``perturbed`` are SISO, strictly proper, continuous-time python-control systems;
    ``alpha`` is W_u; ``ms_bound`` the sensitivity peak allowed; the IAE is over [0, ``horizon``] s on a
    grid of ``dt``; tf >= ``tf_min`` (default one communication step, 1 ms); ||alpha K S||_inf <=
    ``effort_bound`` (1 = the synthesis' constraint; pass the mu controller's achieved value, and its
    Ms as ``ms_bound``, to give the PID exactly the robust design's budget); with ``weight`` (the
    channel's multiplicative uncertainty weight W) also ||W T||_inf <= 1. Deterministic: fixed start
    points scaled by the plant's static gain, no randomness.
    """
    _check_tuning_numbers(alpha=alpha, ms_bound=ms_bound, horizon=horizon, dt=dt, tf_min=tf_min,
                          effort_bound=effort_bound)
    num, den = _plant_polynomials(G, "PID tuning: G")
    plants = [(num, den)] + [_plant_polynomials(g, f"PID tuning: perturbed[{i}]") for i, g in enumerate(perturbed)]
    omega = _omega_grid()
    loop = _Loop(num, den, omega)
    stability = LoopFamily(plants, controller_degree=2)
    w_num, w_den = _weight_polynomials(weight)
    weight_mag = np.abs(np.polyval(w_num, 1j * omega) / np.polyval(w_den, 1j * omega)) if weight is not None else None
    # the search integrates on a coarser grid (at most 600 intervals); the reported IAE uses dt
    search_dt = max(dt, horizon / 600)
    t = np.arange(int(round(horizon / search_dt)) + 1) * search_dt
    margin = 1.0 - 1e-3
    static_gain = abs(float(np.polyval(num, 0.0) / np.polyval(den, 0.0))) if np.polyval(den, 0.0) != 0 else 1.0
    penalty_base = 1e6

    def gains(x: np.ndarray) -> tuple[float, float, float, float]:
        return math.exp(x[0]), math.exp(x[1]), math.exp(x[2]), tf_min + math.exp(x[3])

    trapezoid = _trapezoid_weights(t)

    def violation(kp, kd, tf, k_num, k_den) -> float:
        if not stability.stable(k_num, k_den, margin=1e-9):  # Routh's test; the poles only when it fails
            return 1.0 + stability.max_pole_real(k_num, k_den)
        s_mag, ks_mag, t_mag = loop.sensitivities(k_num, k_den)
        ms = max(float(np.max(s_mag)), 1.0)
        ks = max(float(np.max(ks_mag)), kp + kd / tf) * alpha
        wt = float(np.max(t_mag * weight_mag)) if weight_mag is not None else 0.0
        return max(0.0, ms - margin * ms_bound) + max(0.0, ks - margin * effort_bound) + max(0.0, wt - margin)

    def objective(x: np.ndarray) -> float:
        if np.any(np.abs(x) > 50):
            return penalty_base * 10
        kp, ki, kd, tf = gains(x)
        k_num, k_den = _pid_polynomials(kp, ki, kd, tf)
        v = violation(kp, kd, tf, k_num, k_den)
        if v > 0.0:
            return penalty_base * (1.0 + v)
        return float(np.abs(_step_error(num, den, k_num, k_den, t)) @ trapezoid)

    best = _multistart(objective, violation, static_gain, tf_min, penalty_base)
    if best is None:
        raise PidTuningError(
            f"PID tuning: no start point meets Ms <= {ms_bound}, ||alpha K S|| <= {effort_bound} (alpha = {alpha})"
            + (", ||W T|| <= 1" if weight is not None else "")
            + f" and stability with all {len(plants) - 1} perturbed plants"
        )
    kp, ki, kd, tf = gains(best.x)
    return evaluate_pid(G, alpha, kp, ki, kd, tf, perturbed, ms_bound=ms_bound, horizon=horizon, dt=dt, weight=weight)
