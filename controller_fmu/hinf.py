"""H-infinity mixed-sensitivity synthesis (Eq. 7) by gamma bisection over slycot's fixed-gamma `sb10fd`.

Why not `control.hinfsyn`: its `sb10ad` gamma search checks closed-loop stability only and can return
a gamma far below the true closed-loop norm (docs/design.md, Algorithms). Here every candidate
controller is accepted only if the closed loop is stable *and* its H-infinity norm, computed
independently (`ab13dd`), does not exceed the gamma it was designed for.
"""
from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import slycot

from .loops import StateSpaceData, as_ss
from .problem import ChannelProblem, SynthesisError
from .weights import check_weight, effort_weight, performance_weight

__all__ = [
    "HinfResult",
    "MixedSensitivityDesign",
    "augmented_plant",
    "lower_lft",
    "hinf_norm",
    "hinf_bisection",
    "mixed_sensitivity",
    "design_hinf",
    "GAMMA_LADDER",
    "DigitalController",
    "digital_controller",
]


@dataclass(frozen=True)
class HinfResult:
    """A controller from the bisection, the smallest accepted gamma and the number of sb10fd calls."""

    K: StateSpaceData
    gamma: float
    closed_loop_norm: float
    calls: int


@dataclass(frozen=True)
class MixedSensitivityDesign:
    """The H-infinity design of one channel: controller, gamma, and the peaks of its three blocks."""

    channel: str
    K: StateSpaceData
    gamma: float
    ws_s_peak: float
    wu_ks_peak: float
    wt_peak: float
    calls: int


def _channel_label(channel: str | None) -> str:
    return f"channel {channel!r}" if channel else "plant"


def augmented_plant(G, Ws, Wu, W, *, uncertainty_input: bool = False, channel: str | None = None) -> StateSpaceData:
    """Generalized plant of Fig. 5 with inputs (w, u) and outputs (W_s e, W_u u, W G u, e), e = w - G u.

    With ``uncertainty_input`` it gets a first input w_D entering at the plant output (G_p = (1 + D W) G,
    Eq. 4): inputs (w_D, w, u), outputs (W G u, W_s e, W_u u, e) with e = w - G u - w_D. This is the
    mu-synthesis interconnection M of Fig. 7 (its first output/input pair closes through the
    uncertainty).
    """
    where = _channel_label(channel)
    for name, weight in (("W_s", Ws), ("W_u", Wu), ("W", W)):
        check_weight(control.tf(weight) if not isinstance(weight, control.TransferFunction) else weight, name, channel or "?")
    g = as_ss(G)
    if g.D.shape != (1, 1):
        raise SynthesisError(f"{where}: plant G must be SISO; got {g.D.shape[0]}x{g.D.shape[1]}")
    poles = np.linalg.eigvals(g.A) if g.order else np.array([])
    for pole in poles:
        if abs(pole.real) <= 1e-9 * max(1.0, abs(pole)):
            raise SynthesisError(
                f"{where}: plant G has a pole on the imaginary axis at {complex(pole):.6g}; "
                "the mixed-sensitivity problem needs none there (assumption A3/A4 of sb10fd)"
            )
    if abs(g.D[0, 0]) > 0:
        raise SynthesisError(f"{where}: plant G must be strictly proper (D22 = 0); got D = {g.D[0, 0]:.6g}")
    ws, wu, w = as_ss(Ws), as_ss(Wu), as_ss(W)
    ng, ns, nu, nw = g.order, ws.order, wu.order, w.order
    n = ng + ns + nu + nw
    ig, is_, iu, iw = 0, ng, ng + ns, ng + ns + nu
    m_ext = 2 if uncertainty_input else 1  # exogenous inputs
    m = m_ext + 1
    ju = m_ext  # column of u
    jw = m_ext - 1  # column of w
    A = np.zeros((n, n))
    B = np.zeros((n, m))
    # Signals as rows over [x; inputs]: y_G = Cg xg ; e = w - y_G (- w_D)
    yG_x = np.zeros((1, n))
    yG_x[:, ig:ig + ng] = g.C
    e_x = -yG_x
    e_in = np.zeros((1, m))
    e_in[0, jw] = 1.0
    if uncertainty_input:
        e_in[0, 0] = -1.0
    A[ig:ig + ng, ig:ig + ng] = g.A
    B[ig:ig + ng, ju:ju + 1] = g.B
    A[is_:is_ + ns, :] += ws.B @ e_x
    A[is_:is_ + ns, is_:is_ + ns] += ws.A
    B[is_:is_ + ns, :] += ws.B @ e_in
    A[iu:iu + nu, iu:iu + nu] = wu.A
    B[iu:iu + nu, ju:ju + 1] = wu.B
    A[iw:iw + nw, :] += w.B @ yG_x
    A[iw:iw + nw, iw:iw + nw] += w.A
    z_s_x = ws.D @ e_x
    z_s_x[:, is_:is_ + ns] += ws.C
    z_s_in = ws.D @ e_in
    z_u_x = np.zeros((1, n))
    z_u_x[:, iu:iu + nu] = wu.C
    z_u_in = np.zeros((1, m))
    z_u_in[0, ju] = wu.D[0, 0]
    z_w_x = w.D @ yG_x
    z_w_x[:, iw:iw + nw] += w.C
    z_w_in = np.zeros((1, m))
    if uncertainty_input:
        rows_x = [z_w_x, z_s_x, z_u_x, e_x]
        rows_in = [z_w_in, z_s_in, z_u_in, e_in]
    else:
        rows_x = [z_s_x, z_u_x, z_w_x, e_x]
        rows_in = [z_s_in, z_u_in, z_w_in, e_in]
    C = np.vstack(rows_x)
    D = np.vstack(rows_in)
    return StateSpaceData(A, B, C, D)


def lower_lft(P: StateSpaceData, K: StateSpaceData, nmeas: int = 1, ncon: int = 1) -> StateSpaceData:
    """F_l(P, K): the closed loop from the exogenous inputs to the error outputs (needs D22 = 0)."""
    m1 = P.B.shape[1] - ncon
    p1 = P.C.shape[0] - nmeas
    B1, B2 = P.B[:, :m1], P.B[:, m1:]
    C1, C2 = P.C[:p1], P.C[p1:]
    D11, D12 = P.D[:p1, :m1], P.D[:p1, m1:]
    D21, D22 = P.D[p1:, :m1], P.D[p1:, m1:]
    if np.any(D22 != 0):
        raise SynthesisError("lower_lft: D22 must be zero")
    Ak, Bk, Ck, Dk = K.A, K.B, K.C, K.D
    A = np.block([[P.A + B2 @ Dk @ C2, B2 @ Ck], [Bk @ C2, Ak]]) if K.order else P.A + B2 @ Dk @ C2
    Bc = np.vstack([B1 + B2 @ Dk @ D21, Bk @ D21]) if K.order else B1 + B2 @ Dk @ D21
    Cc = np.hstack([C1 + D12 @ Dk @ C2, D12 @ Ck]) if K.order else C1 + D12 @ Dk @ C2
    Dc = D11 + D12 @ Dk @ D21
    return StateSpaceData(A, Bc, Cc, Dc)


def hinf_norm(sys: StateSpaceData) -> float:
    """The H-infinity norm (peak gain over frequency) of a stable system, by slycot `ab13dd`."""
    n = sys.order
    p, m = sys.D.shape
    if n == 0:
        return float(np.linalg.norm(sys.D, 2))
    gpeak, _ = slycot.ab13dd("C", "I", "S", "D", n, m, p, sys.A, np.eye(n), sys.B, sys.C, sys.D)
    return float(gpeak)


def _check_rank(P: StateSpaceData, nmeas: int, ncon: int, where: str) -> None:
    p1 = P.C.shape[0] - nmeas
    m1 = P.B.shape[1] - ncon
    D12 = P.D[:p1, m1:]
    D21 = P.D[p1:, :m1]
    if np.linalg.matrix_rank(D12) < ncon:
        raise SynthesisError(
            f"{where}: D12 is rank deficient (rank {np.linalg.matrix_rank(D12)}, expected {ncon}); "
            "the control effort must be weighted directly (W_u with a nonzero feedthrough, alpha > 0)"
        )
    if np.linalg.matrix_rank(D21) < nmeas:
        raise SynthesisError(
            f"{where}: D21 is rank deficient (rank {np.linalg.matrix_rank(D21)}, expected {nmeas}); "
            "every measurement must see the exogenous input directly"
        )


def _try_gamma(P: StateSpaceData, gamma: float, nmeas: int, ncon: int) -> tuple[StateSpaceData, float] | None:
    n = P.order
    p, m = P.D.shape
    try:
        Ak, Bk, Ck, Dk, _ = slycot.sb10fd(n, m, p, ncon, nmeas, gamma, P.A, P.B, P.C, P.D)
    except (ValueError, ArithmeticError, slycot.exceptions.SlycotError):
        return None
    K = StateSpaceData(np.asarray(Ak), np.asarray(Bk), np.asarray(Ck), np.asarray(Dk))
    if not all(np.all(np.isfinite(x)) for x in (K.A, K.B, K.C, K.D)):
        return None
    cl = lower_lft(P, K, nmeas, ncon)
    if not np.all(np.linalg.eigvals(cl.A).real < 0):
        return None
    norm = hinf_norm(cl)
    if not np.isfinite(norm) or norm > gamma * (1.0 + 1e-6):
        return None
    return K, norm


def hinf_bisection(
    P: StateSpaceData,
    nmeas: int = 1,
    ncon: int = 1,
    *,
    rtol: float = 1e-5,
    gamma_start: float = 1.0,
    gamma_max: float = 1e8,
    channel: str | None = None,
) -> HinfResult:
    """Smallest gamma (to relative ``rtol``) for which sb10fd gives an accepted controller.

    Accepted = finite matrices, internally stable closed loop, and closed-loop H-infinity norm
    <= gamma. The returned controller is the one of the smallest accepted gamma.
    """
    where = _channel_label(channel)
    _check_rank(P, nmeas, ncon, where)
    calls = 0
    hi = float(gamma_start)
    best = None
    while best is None:
        calls += 1
        best = _try_gamma(P, hi, nmeas, ncon)
        if best is None:
            hi *= 4.0
            if hi > gamma_max:
                raise SynthesisError(
                    f"{where}: no stabilizing H-infinity controller found up to gamma = {gamma_max:g} "
                    "(check stabilizability of the plant through u and detectability through e)"
                )
    best_gamma = hi
    # Every accepted gamma is >= the closed-loop norm it achieved; the optimum lies below that norm.
    hi = min(hi, best[1] * (1.0 + 1e-9))
    lo = 0.0
    # Lower end: shrink geometrically until a failure brackets the optimum.
    probe = hi / 2.0
    while probe > 1e-12:
        calls += 1
        trial = _try_gamma(P, probe, nmeas, ncon)
        if trial is None:
            lo = probe
            break
        best, best_gamma, hi = trial, probe, min(probe, trial[1] * (1.0 + 1e-9))
        probe = hi / 2.0
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        calls += 1
        trial = _try_gamma(P, mid, nmeas, ncon)
        if trial is None:
            lo = mid
        else:
            best, best_gamma = trial, mid
            hi = min(mid, trial[1] * (1.0 + 1e-9))
    K, norm = best
    return HinfResult(K=K, gamma=float(best_gamma), closed_loop_norm=float(norm), calls=calls)


def mixed_sensitivity(G, Ws, Wu, W, *, channel: str | None = None, rtol: float = 1e-5) -> MixedSensitivityDesign:
    """Minimize || [W_s S; W_u K S; W T] ||_inf (Eq. 7) for one SISO channel."""
    P = augmented_plant(G, Ws, Wu, W, channel=channel)
    result = hinf_bisection(P, channel=channel, rtol=rtol)
    closed = lower_lft(P, result.K)
    return MixedSensitivityDesign(
        channel=channel or "",
        K=result.K,
        gamma=result.gamma,
        ws_s_peak=hinf_norm(_row_of(closed, 0)),
        wu_ks_peak=hinf_norm(_row_of(closed, 1)),
        wt_peak=hinf_norm(_row_of(closed, 2)),
        calls=result.calls,
    )


def _row_of(sys: StateSpaceData, row: int) -> StateSpaceData:
    return StateSpaceData(sys.A, sys.B, sys.C[row:row + 1], sys.D[row:row + 1])


def design_hinf(channel: ChannelProblem, a: float | None = None, *, rtol: float = 1e-5) -> MixedSensitivityDesign:
    """The paper's H-infinity design of one channel: W_s(a) (a = a_hinf by default), W_u = alpha, W."""
    a_value = channel.a_hinf if a is None else a
    return mixed_sensitivity(
        channel.G,
        performance_weight(a_value),
        effort_weight(channel.alpha),
        channel.W,
        channel=channel.name,
        rtol=rtol,
    )


#: Relative steps above the optimal gamma tried, in order, by `digital_controller` (a 1-2-5 ladder).
GAMMA_LADDER: tuple[float, ...] = (0.0, 1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3, 1e-2, 2e-2, 5e-2, 0.1)
#: Largest relative change of the ZOH controller's frequency response (grid up to pi/h) that
#: residualizing the modes above pi/h may cause for the controller to be shipped that way.
RESIDUAL_RTOL = 1e-2


@dataclass(frozen=True)
class DigitalController:
    """A controller fit for a loop sampled every ``sample_time``: every mode below pi/h.

    ``gamma`` is the gamma it was synthesized for (gamma_opt * (1 + ``ladder_step``)), ``norm`` the
    closed-loop H-infinity norm of the shipped controller, ``residualized`` the poles [rad/s] that were
    replaced by their DC gain (singular perturbation) because they lie above pi/h.
    """

    K: StateSpaceData
    gamma: float
    ladder_step: float
    norm: float
    residualized: tuple
    sample_time: float


def digital_controller(P: StateSpaceData, gamma_opt: float, sample_time: float, *, nmeas: int = 1,
                       ncon: int = 1, channel: str | None = None) -> DigitalController:
    """The controller of the smallest gamma = gamma_opt (1 + d), d on `GAMMA_LADDER`, that fits the loop.

    At the optimum the controller carries a mode far above the Nyquist frequency pi/h (its
    high-frequency gain ~ 1/alpha is what the optimum needs); in a loop sampled every h, ZOH turns such
    a mode into a one-sample-delayed gain. A little above the optimum that mode comes down. A candidate
    fits when it has no mode above pi/h, or when the ones left (e.g. poles of a D-scale, nearly
    cancelled) can be residualized with the ZOH controller's response up to pi/h changing by at most
    `RESIDUAL_RTOL` (relative): then they carry no meaning in the sampled loop and are removed.
    """
    from .reduction import fast_modes, residualize_fast_modes
    from .sampled import discrete_freqresp, nyquist_frequency, sampled_grid, zoh

    where = _channel_label(channel)
    limit = nyquist_frequency(sample_time)
    grid = sampled_grid(sample_time, 300)
    for step in GAMMA_LADDER:
        gamma = gamma_opt * (1.0 + step)
        trial = _try_gamma(P, gamma, nmeas, ncon)
        if trial is None:
            continue
        K = trial[0]
        fast = fast_modes(K, limit)
        if fast.size:
            try:
                Kr = residualize_fast_modes(K, limit)
            except (SynthesisError, np.linalg.LinAlgError, ValueError):
                continue
            full = discrete_freqresp(zoh(K, sample_time), grid, sample_time)
            reduced = discrete_freqresp(zoh(Kr, sample_time), grid, sample_time)
            if np.max(np.abs(reduced - full) / np.abs(full)) > RESIDUAL_RTOL:
                continue
            K = Kr
        closed = lower_lft(P, K, nmeas, ncon)
        if not np.all(np.linalg.eigvals(closed.A).real < 0):
            continue
        return DigitalController(K=K, gamma=float(gamma), ladder_step=float(step), norm=hinf_norm(closed),
                                 residualized=tuple(sorted(float(abs(p)) for p in fast)),
                                 sample_time=float(sample_time))
    raise SynthesisError(
        f"{where}: no controller within {100 * GAMMA_LADDER[-1]:g} % of gamma_opt = {gamma_opt:.6g} has all its "
        f"modes below pi/h = {limit:.6g} rad/s (sample time {sample_time:g} s)"
    )
