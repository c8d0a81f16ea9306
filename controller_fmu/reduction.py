"""Controller order reduction: Hankel singular values (Fig. 10), balanced reduction, order-4 tuning.

Near-optimal D-K controllers have poles from 1e-3 to 1e6 rad/s and are badly scaled as returned by
sb10fd; Gramians of that realization are computed with no correct digit (SLICOT's `hsvd` returns NaN
or complex values for them). We first move to a diagonal (modal) realization with every mode's input
and output gains equalized, where the Gramians have the closed form P_ij = -b_i b_j^* / (l_i + l_j^*),
and compute the Hankel singular values from that, and balanced truncation / singular perturbation on
the same well-conditioned real realization.

`tune_reduced` then adjusts an order-n controller's gain, zeros and poles directly to minimize the
peak robust-performance mu, with the controller's poles kept in the left half-plane by construction
and closed-loop stability with the nominal and every perturbed model enforced.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
from scipy.optimize import minimize

from .loops import LoopFamily, StateSpaceData, as_ss, default_grid
from .mu import RpMuGrid, analyse_controller
from .problem import ChannelProblem, SynthesisError

__all__ = [
    "ReductionError",
    "ROOT_MAGNITUDE_BAND",
    "modal_realization",
    "hankel_singular_values",
    "balanced_realization",
    "balanced_reduction",
    "fast_modes",
    "residualize_fast_modes",
    "ReducedController",
    "best_reduction",
    "reduction_candidates",
    "best_tuned_reduction",
    "ZpkController",
    "tune_reduced",
]


#: Magnitudes [rad/s] within which `tune_reduced` keeps every zero and pole of the controller.
ROOT_MAGNITUDE_BAND: tuple[float, float] = (1e-4, 1e7)


class ReductionError(SynthesisError):
    """A controller that cannot be reduced as asked (names the controller and the reason)."""


def _complex_modal(K: StateSpaceData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    eigvals, vecs = np.linalg.eig(K.A)
    if np.linalg.cond(vecs) > 1e12:
        raise ReductionError(
            f"controller of order {K.order} is not diagonalizable to working precision "
            f"(eigenvector condition {np.linalg.cond(vecs):.3g})"
        )
    b = np.linalg.solve(vecs, K.B)[:, 0]
    c = (K.C @ vecs)[0]
    # Equalize |b_i| = |c_i| (a diagonal similarity), which is what balancing does mode by mode.
    scale = np.sqrt(np.abs(c) / np.maximum(np.abs(b), 1e-300))
    scale[~np.isfinite(scale) | (scale == 0)] = 1.0
    return eigvals, b * scale, c / scale


#: Largest rounding amplification `modal_realization` accepts from the modal form: the sum of the
#: modes' DC-gain magnitudes sum |b_i c_i / Re l_i| over the balanced bound 2 sum(sigma_i) (which
#: bounds the states' weighted sum in a balanced realization, where the ratio is ~1). Any relative
#: perturbation of the state update reaches u amplified by about this ratio: rounding (eps), and the
#: step size a host hands over, which hosts that take h as a difference of two double time points
#: (libcosim) perturb by up to ulp(t)/h (5.6e-14 at t = 0.4 s, h = 1 ms). With nearly coincident
#: poles and large cancelling residues the ratio grows: a tuned order-4 controller (poles -161.805 and
#: -161.808, residues +-9.4e7) had 111, and its u differed by 8e-11 between libcosim and our master;
#: balanced, by 1e-14. So the modal form is kept only when it is about as well conditioned as the
#: balanced one; otherwise the Gramian-balanced realization is shipped.
MAX_MODAL_AMPLIFICATION = 2.0


def modal_realization(K) -> StateSpaceData:
    """A real block-diagonal realization of SISO ``K`` with each mode's input/output gains equalized,
    or `balanced_realization(K)` when the modal form would amplify rounding by more than
    `MAX_MODAL_AMPLIFICATION` (nearly coincident poles with cancelling residues)."""
    K = as_ss(K)
    if K.order == 0:
        return K
    try:
        eigvals, b, c = _complex_modal(K)
    except ReductionError:
        return _diagonally_balanced(K)  # defective A: no modal form; balance the given realization
    if np.all(eigvals.real < 0):
        hsv = hankel_singular_values(K)
        amplification = float(np.sum(np.abs(b * c) / np.abs(eigvals.real))) / max(2.0 * float(np.sum(hsv)), 1e-300)
        if amplification > MAX_MODAL_AMPLIFICATION:
            return balanced_realization(K)
    order = np.lexsort((eigvals.imag, np.abs(eigvals)))
    eigvals, b, c = eigvals[order], b[order], c[order]
    A = np.zeros((K.order, K.order))
    B = np.zeros((K.order, 1))
    C = np.zeros((1, K.order))
    i = 0
    used = np.zeros(K.order, dtype=bool)
    for k in range(K.order):
        if used[k]:
            continue
        lam = eigvals[k]
        if abs(lam.imag) <= 1e-12 * max(1.0, abs(lam)):
            A[i, i] = lam.real
            # b*c is real for a real mode; put the sign on c
            prod = b[k] * c[k]
            mag = np.sqrt(abs(prod))
            B[i, 0] = mag
            C[0, i] = np.sign(prod.real) * mag if prod.real != 0 else 0.0
            used[k] = True
            i += 1
            continue
        # find its conjugate partner
        partners = [j for j in range(K.order) if not used[j] and j != k and np.isclose(eigvals[j], np.conj(lam), rtol=1e-8, atol=1e-12)]
        if not partners:
            raise ReductionError(f"controller mode {lam:.6g} has no complex-conjugate partner")
        j = partners[0]
        # x = [Re z, Im z] of the complex mode z' = lam z + b u, y = 2 Re(c z)
        sigma, omega = lam.real, lam.imag
        A[i:i + 2, i:i + 2] = [[sigma, -omega], [omega, sigma]]
        B[i:i + 2, 0] = [b[k].real, b[k].imag]
        C[0, i:i + 2] = [2.0 * c[k].real, -2.0 * c[k].imag]
        # equalize the pair's gains
        nb, nc = np.linalg.norm(B[i:i + 2, 0]), np.linalg.norm(C[0, i:i + 2])
        if nb > 0 and nc > 0:
            f = np.sqrt(nc / nb)
            B[i:i + 2, 0] *= f
            C[0, i:i + 2] /= f
        used[k] = used[j] = True
        i += 2
    return StateSpaceData(A, B, C, K.D.copy())


def _diagonally_balanced(K: StateSpaceData) -> StateSpaceData:
    """(A, B, C) under the diagonal similarity that balances A's row and column norms (LAPACK gebal)."""
    from scipy.linalg import matrix_balance

    _, (scale, _) = matrix_balance(K.A, permute=False, separate=True)
    A = K.A * scale[None, :] / scale[:, None]
    return StateSpaceData(A, K.B / scale[:, None], K.C * scale[None, :], K.D.copy())


def _hsv_from_lyapunov(K: StateSpaceData) -> np.ndarray:
    """Fallback for a defective A: Gramians by Bartels-Stewart on the diagonally balanced realization."""
    from scipy.linalg import solve_continuous_lyapunov

    bal = _diagonally_balanced(K)
    P = solve_continuous_lyapunov(bal.A, -bal.B @ bal.B.T)
    Q = solve_continuous_lyapunov(bal.A.T, -bal.C.T @ bal.C)
    return np.linalg.svd(_psd_factor(Q).T @ _psd_factor(P), compute_uv=False)


def hankel_singular_values(K) -> np.ndarray:
    """Hankel singular values of a stable SISO controller, largest first (Fig. 10).

    Closed-form Gramians in modal coordinates: P_ij = -b_i conj(b_j)/(l_i + conj(l_j)),
    Q_ij = -conj(c_i) c_j/(conj(l_i) + l_j); then sigma = sqrt(eig(P Q)) computed as the singular values
    of L_Q^* L_P with eigen-factors of P and Q (never NaN: tiny negative eigenvalues are clipped).
    """
    K = as_ss(K)
    if K.order == 0:
        return np.zeros(0)
    if np.any(np.linalg.eigvals(K.A).real >= 0):
        eigvals = np.linalg.eigvals(K.A)
        raise ReductionError(
            f"Hankel singular values need a stable controller; poles with Re >= 0: "
            f"{[complex(v) for v in eigvals[eigvals.real >= 0]]}"
        )
    try:
        eigvals, b, c = _complex_modal(K)
    except ReductionError:
        return _hsv_from_lyapunov(K)
    if np.any(eigvals.real >= 0):
        raise ReductionError(
            f"Hankel singular values need a stable controller; poles with Re >= 0: "
            f"{[complex(v) for v in eigvals[eigvals.real >= 0]]}"
        )
    P = -np.outer(b, np.conj(b)) / (eigvals[:, None] + np.conj(eigvals)[None, :])
    Q = -np.outer(np.conj(c), c) / (np.conj(eigvals)[:, None] + eigvals[None, :])
    LP = _psd_factor(P)
    LQ = _psd_factor(Q)
    return np.linalg.svd(LQ.conj().T @ LP, compute_uv=False)


def _psd_factor(X: np.ndarray) -> np.ndarray:
    X = 0.5 * (X + X.conj().T)
    w, V = np.linalg.eigh(X)
    return V * np.sqrt(np.clip(w, 0.0, None))[None, :]


def balanced_realization(K) -> StateSpaceData:
    """The square-root balanced realization of stable SISO ``K`` (equal, diagonal Gramians), from
    Lyapunov Gramians of its diagonally balanced form: every state carries its Hankel singular value,
    so no pair of states cancels in the output."""
    from scipy.linalg import solve_continuous_lyapunov

    bal = _diagonally_balanced(as_ss(K))
    P = solve_continuous_lyapunov(bal.A, -bal.B @ bal.B.T)
    Q = solve_continuous_lyapunov(bal.A.T, -bal.C.T @ bal.C)
    LP, LQ = _psd_factor(P), _psd_factor(Q)
    U, sigma, Vt = np.linalg.svd(LQ.T @ LP)
    if not np.all(sigma > 1e-14 * sigma[0]):
        raise ReductionError(f"controller of order {bal.order} is not minimal (Hankel singular values "
                             f"{sigma.tolist()}); expected a minimal realization to balance")
    root = 1.0 / np.sqrt(sigma)
    T = LP @ Vt.T * root[None, :]
    T_inv = (root[:, None] * U.T) @ LQ.T
    return StateSpaceData(T_inv @ bal.A @ T, T_inv @ bal.B, bal.C @ T, bal.D.copy())


def balanced_reduction(K, order: int, method: str = "truncate") -> StateSpaceData:
    """Balanced truncation (``"truncate"``) or singular perturbation (``"matchdc"``) of stable ``K``."""
    K = as_ss(K)
    if method not in ("truncate", "matchdc"):
        raise ReductionError(f"reduction method {method!r} is not 'truncate' or 'matchdc'")
    if not 0 <= order <= K.order:
        raise ReductionError(f"reduced order {order} is outside 0..{K.order} (the controller's order)")
    if order == K.order:
        return K
    modal = modal_realization(K)
    if np.any(np.linalg.eigvals(modal.A).real >= 0):
        raise ReductionError("balanced reduction needs a stable controller")
    reduced = control.balred(modal.to_control(), order, method=method)
    return as_ss(reduced)


def fast_modes(K, omega_max: float) -> np.ndarray:
    """The poles of ``K`` with magnitude >= ``omega_max`` [rad/s] (e.g. the Nyquist frequency pi/h)."""
    K = as_ss(K)
    poles = np.linalg.eigvals(K.A) if K.order else np.zeros(0, dtype=complex)
    return poles[np.abs(poles) >= omega_max]


def residualize_fast_modes(K, omega_max: float) -> StateSpaceData:
    """``K`` with every mode of magnitude >= ``omega_max`` replaced by its DC gain (singular perturbation).

    An ordered real Schur form puts the slow modes first; a Sylvester solve decouples the fast block
    (A = diag(A_s, A_f)); the fast part C_f (sI - A_f)^-1 B_f is then replaced by its value at s = 0,
    -C_f A_f^-1 B_f, added to D. The result matches ``K`` exactly at DC and differs from it by at most
    about |C_f (jw - A_f)^-1 B_f - C_f (-A_f)^-1 B_f| ~ (w/|p_f|) |C_f A_f^-1 B_f| well below the fast
    poles p_f. Returned in the balanced modal realization; ``K`` itself if it has no such mode. The
    fast modes must be stable (a fast unstable mode has no residual to keep).
    """
    from scipy.linalg import schur, solve_sylvester

    K = as_ss(K)
    fast = fast_modes(K, omega_max)
    if fast.size == 0:
        return K
    if np.any(fast.real >= 0):
        raise ReductionError(f"cannot residualize unstable fast modes {[complex(v) for v in fast]}")
    n = K.order
    T, Z, slow_count = schur(K.A, output="real", sort=lambda re, im: np.hypot(re, im) < omega_max)
    B, C = Z.T @ K.B, K.C @ Z
    k = slow_count
    A11, A12, A22 = T[:k, :k], T[:k, k:], T[k:, k:]
    # x1 = w1 + X w2 decouples the blocks when A11 X - X A22 = -A12
    X = solve_sylvester(A11, -A22, -A12) if k else np.zeros((0, n - k))
    B1 = B[:k] - X @ B[k:]
    B2 = B[k:]
    C1 = C[:, :k]
    C2 = C[:, k:] + C1 @ X
    D = K.D - C2 @ np.linalg.solve(A22, B2)
    reduced = StateSpaceData(A11, B1, C1, D)
    return modal_realization(reduced) if k else reduced


@dataclass(frozen=True)
class ReducedController:
    """A reduced controller, where it came from and its RP mu on the nominal model."""

    K: StateSpaceData
    source_iterate: int
    method: str
    peak_mu: float
    stable_all: bool


def _reductions(channel: ChannelProblem, controllers, order: int, a: float | None):
    """Truncation and singular perturbation to ``order`` of every stable controller of ``controllers``
    (None entries are skipped, keeping the others' indices), each with its RP mu analysis."""
    for index, K in enumerate(controllers):
        if K is None:  # a placeholder keeps the iterate numbering
            continue
        K = as_ss(K)
        if K.order < order or np.any(np.linalg.eigvals(K.A).real >= 0):
            continue
        for method in ("truncate", "matchdc"):
            try:
                Kr = balanced_reduction(K, order, method)
            except (ReductionError, ValueError, np.linalg.LinAlgError):
                continue
            analysis = analyse_controller(channel, Kr, a=a)
            yield ReducedController(Kr, index, method, analysis.peak_mu, analysis.all_stable)


def best_reduction(channel: ChannelProblem, controllers, order: int = 4, a: float | None = None) -> ReducedController:
    """Best of truncation and singular perturbation of every stable controller in ``controllers``.

    Ranked by: closed loops stable with the nominal and all perturbed models, then peak RP mu.
    """
    candidates = list(_reductions(channel, controllers, order, a))
    if not candidates:
        raise ReductionError(f"channel {channel.name!r}: no stable controller of order >= {order} to reduce")
    return min(candidates, key=lambda c: (not c.stable_all, c.peak_mu, c.source_iterate, c.method))


def reduction_candidates(channel: ChannelProblem, controllers, order: int = 4,
                         a: float | None = None) -> list[ReducedController]:
    """Truncation and singular perturbation to ``order`` of every stable controller (None entries are
    skipped, keeping the others' indices), stable closed loops only."""
    out = [c for c in _reductions(channel, controllers, order, a) if c.stable_all]
    if not out:
        raise ReductionError(f"channel {channel.name!r}: no stable reduction to order {order}")
    return out


def best_tuned_reduction(channel: ChannelProblem, controllers, order: int = 4, *, max_evaluations: int = 1500,
                         root_band: tuple[float, float] = ROOT_MAGNITUDE_BAND, biproper: bool = True
                         ) -> tuple[ReducedController, StateSpaceData, float]:
    """Tune every reduction candidate briefly, then the best one fully: (its candidate, K, peak mu).

    Which start the order-4 tuning ends best from is not predicted by the untuned peak mu (a start at
    1.08 can end at 0.824 while one at 0.857 ends at 0.831), so every candidate gets a short tuning
    (a fifth of the budget, one round) and the best result is tuned again with the whole budget.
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
    return candidate, tuned, analyse_controller(channel, tuned).peak_mu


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
        reals = [sign * math.exp(t) for sign, t in zip(self.real_signs, theta[:nr])]
        mags = [math.exp(t) for t in theta[nr::2]]
        if self.stable:
            zetas = [1.0 / (1.0 + math.exp(-t)) if t > -700 else 0.0 for t in theta[nr + 1::2]]
        else:
            zetas = [math.tanh(t) for t in theta[nr + 1::2]]
        return reals, mags, zetas

    def factors(self, theta) -> tuple[list[float], list[tuple[float, float]]]:
        """The real roots r (factors s - r) and the pairs' (b, c) (factors s^2 + b s + c)."""
        reals, mags, zetas = self._parts(theta)
        return reals, [(2.0 * zeta * mag, mag * mag) for mag, zeta in zip(mags, zetas)]

    def decode(self, theta: np.ndarray) -> list[complex]:
        reals, mags, zetas = self._parts(theta)
        roots = [complex(r) for r in reals]
        for mag, zeta in zip(mags, zetas):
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


def _minimize_peak(cost, curve, theta0, lower, upper, max_evaluations: int, rounds: int) -> tuple[np.ndarray, float]:
    """Rounds of Nelder-Mead on ``cost`` (robust to the kinks of a peak), each followed by SLSQP on the
    epigraph form min t s.t. mu(w_k) = ``curve(theta)[k]`` <= t on the grid (smooth in theta), each from
    the best point so far."""
    best_theta, best_cost = theta0, cost(theta0)
    bounds = [(lo_, hi_) for lo_, hi_ in zip(lower, upper)] + [(0.0, None)]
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
    """
    a_value = channel.a_mu if a is None else float(a)
    grid = default_grid() if omega is None else np.asarray(omega, dtype=float)
    K = as_ss(K)
    start = _tuning_start(channel, K, root_band, biproper)
    params = _ZpkParameters(start, root_band)
    rp = RpMuGrid(channel, a_value, grid)
    stability = LoopFamily.of_systems([channel.G, *channel.perturbed], controller_degree=len(start.poles))

    def curve(theta) -> np.ndarray:
        return rp.curve(params.response(params.factors(theta), rp.s, rp.s_squared))

    def cost(theta) -> float:
        if not np.all(np.isfinite(theta)) or np.any(theta < params.lower) or np.any(theta > params.upper):
            return _REJECTED
        factors = params.factors(theta)
        if not stability.stable(*params.polynomials(factors)):
            return _REJECTED
        return float(np.max(rp.curve(params.response(factors, rp.s, rp.s_squared))))

    best_theta, best_cost = _minimize_peak(cost, curve, params.theta0, params.lower, params.upper,
                                           max_evaluations, rounds)
    if best_cost >= _REJECTED:
        raise ReductionError(f"channel {channel.name!r}: the controller to tune has an unstable closed loop")
    tuned = params.controller(best_theta).state_space()
    # never worse than the controller given (the folded start differs from it by rounding only)
    given = analyse_controller(channel, K, a=a_value, omega=grid)
    if given.all_stable and given.peak_mu <= analyse_controller(channel, tuned, a=a_value, omega=grid).peak_mu:
        return K
    return tuned
