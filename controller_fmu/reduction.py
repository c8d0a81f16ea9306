"""Controller order reduction: Hankel singular values (Fig. 10), balanced reduction, fast modes.

Near-optimal D-K controllers have poles from 1e-3 to 1e6 rad/s and are badly scaled as returned by
sb10fd; Gramians of that realization are computed with no correct digit (SLICOT's `hsvd` returns NaN
or complex values for them). We first move to a diagonal (modal) realization with every mode's input
and output gains equalized, where the Gramians have the closed form P_ij = -b_i b_j^* / (l_i + l_j^*),
and compute the Hankel singular values from that, and balanced truncation / singular perturbation on
the same well-conditioned real realization.

The reductions are the starts of the order-4 tuning (`tuning.tune_reduced`, `tuning.best_tuned_reduction`),
which adjusts the controller's gain, zeros and poles directly for the peak robust-performance mu.
"""
from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from .loops import StateSpaceData, as_ss
from .mu import analyse_controller
from .problem import ChannelProblem, SynthesisError

__all__ = [
    "ReductionError",
    "modal_realization",
    "hankel_singular_values",
    "balanced_realization",
    "balanced_reduction",
    "fast_modes",
    "residualize_fast_modes",
    "ReducedController",
    "best_reduction",
    "reduction_candidates",
]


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
