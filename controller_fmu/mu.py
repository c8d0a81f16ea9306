"""Robust-performance mu of the SISO loop: closed form and a general D-scaled upper bound.

The uncertainty is one complex 1x1 block (G_p = (1 + D W) G, Eq. 4) and the performance block is full
complex from (W_s e, W_u u) back to the reference. With e = S (r - w_D) the interconnection is rank
one, M = [W T; W_s S; W_u K S] [-1, 1], and for rank-one M mu equals its D-scaled bound:

    mu(w) = |W T| + sqrt(|W_s S|^2 + |W_u K S|^2).

`mu_upper_bound` computes min_D sigma_max(D_L M D_R^-1) numerically for any block structure, so the
closed form is checked against it (tests), and both give the D-scales D-K iteration fits.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.optimize import minimize, minimize_scalar

from .loops import LoopResponse, default_grid, freqresp, is_stable, loop_response
from .problem import ChannelProblem, SynthesisError
from .weights import effort_weight, performance_weight

__all__ = [
    "RP_BLOCKS",
    "rp_interconnection",
    "rp_mu",
    "rp_dscale",
    "mu_upper_bound",
    "MuAnalysis",
    "analyse_controller",
    "RpMuGrid",
]

#: Block structure of robust performance as (rows of M, columns of M) per block: the 1x1 uncertainty
#: block (z_D -> w_D) and the full performance block (W_s e, W_u u) -> r.
RP_BLOCKS: tuple[tuple[int, int], ...] = ((1, 1), (2, 1))


def rp_interconnection(loop: LoopResponse, W, Ws, Wu) -> np.ndarray:
    """M(jw) of Fig. 7 closed with K: outputs (z_D, W_s e, W_u u), inputs (w_D, r); shape (N, 3, 2)."""
    w = freqresp(W, loop.omega)[:, 0, 0]
    ws = freqresp(Ws, loop.omega)[:, 0, 0]
    wu = freqresp(Wu, loop.omega)[:, 0, 0]
    column = np.stack([w * loop.T, ws * loop.S, wu * loop.KS], axis=1)  # (N, 3)
    row = np.array([-1.0, 1.0])
    return column[:, :, None] * row[None, None, :]


def _parts(loop: LoopResponse, W, Ws, Wu) -> tuple[np.ndarray, np.ndarray]:
    w = freqresp(W, loop.omega)[:, 0, 0]
    ws = freqresp(Ws, loop.omega)[:, 0, 0]
    wu = freqresp(Wu, loop.omega)[:, 0, 0]
    robust = np.abs(w * loop.T)
    nominal = np.sqrt(np.abs(ws * loop.S) ** 2 + np.abs(wu * loop.KS) ** 2)
    return robust, nominal


def rp_mu(loop: LoopResponse, W, Ws, Wu) -> np.ndarray:
    """Closed-form robust-performance mu: |W T| + sqrt(|W_s S|^2 + |W_u K S|^2) on the loop's grid."""
    robust, nominal = _parts(loop, W, Ws, Wu)
    return robust + nominal


def rp_dscale(loop: LoopResponse, W, Ws, Wu) -> np.ndarray:
    """Optimal D-scale |d(jw)| on the uncertainty channel: d^2 = sqrt(|W_s S|^2 + |W_u K S|^2) / |W T|.

    (Cauchy-Schwarz on sigma(D_L a b^T D_R^-1) = |D_L a| |D_R^-1 b| for the rank-one M.)
    """
    robust, nominal = _parts(loop, W, Ws, Wu)
    tiny = np.finfo(float).tiny
    return np.sqrt(np.maximum(nominal, tiny) / np.maximum(robust, tiny))


def _scaled_norm(M: np.ndarray, log_d: np.ndarray, blocks: Sequence[tuple[int, int]]) -> float:
    d = np.exp(np.append(log_d, 0.0))
    left = np.concatenate([np.full(r, dk) for (r, _), dk in zip(blocks, d, strict=False)])
    right = np.concatenate([np.full(c, dk) for (_, c), dk in zip(blocks, d, strict=False)])
    return float(np.linalg.norm(left[:, None] * M / right[None, :], 2))


def mu_upper_bound(
    M: np.ndarray, blocks: Sequence[tuple[int, int]] = RP_BLOCKS, *, log_d_bound: float = 40.0
) -> tuple[np.ndarray, np.ndarray]:
    """min over D of sigma_max(D_L M D_R^-1) per frequency, for full complex blocks.

    ``M`` has shape (N, rows, cols); ``blocks`` lists (rows, cols) per block, in order. Returns the bound
    (N,) and the optimal scales (N, len(blocks)) with the last block's scale fixed to 1.
    """
    M = np.asarray(M)
    if M.ndim == 2:
        M = M[None]
    rows = sum(r for r, _ in blocks)
    cols = sum(c for _, c in blocks)
    if M.shape[1:] != (rows, cols):
        raise SynthesisError(
            f"mu_upper_bound: M has shape {M.shape[1:]} per frequency; the block structure {tuple(blocks)} "
            f"expects ({rows}, {cols})"
        )
    nfree = len(blocks) - 1
    bound = np.empty(M.shape[0])
    scales = np.ones((M.shape[0], len(blocks)))
    for k, Mk in enumerate(M):
        if nfree == 0:
            bound[k] = np.linalg.norm(Mk, 2)
            continue
        if nfree == 1:
            res = minimize_scalar(
                lambda x: _scaled_norm(Mk, np.array([x]), blocks),
                bounds=(-log_d_bound, log_d_bound),
                method="bounded",
                options={"xatol": 1e-12, "maxiter": 500},
            )
            x = np.array([res.x])
        else:
            res = minimize(
                lambda x: _scaled_norm(Mk, x, blocks),
                np.zeros(nfree),
                method="Nelder-Mead",
                options={"xatol": 1e-10, "fatol": 1e-14, "maxiter": 20000},
            )
            x = res.x
        bound[k] = _scaled_norm(Mk, x, blocks)
        scales[k, :nfree] = np.exp(x)
    return bound, scales


@dataclass(frozen=True)
class MuAnalysis:
    """Robustness numbers of one controller on one channel (a = the W_s coefficient used)."""

    channel: str
    a: float
    omega: np.ndarray
    mu: np.ndarray  # robust performance mu(w)
    peak_mu: float
    peak_frequency: float
    nominal_performance: float  # max_w sqrt(|W_s S|^2 + |W_u K S|^2)
    robust_stability: float  # ||W T||_inf on the grid
    nominal_stable: bool
    perturbed_stable: tuple  # one bool per perturbed model

    @property
    def all_stable(self) -> bool:
        return self.nominal_stable and all(self.perturbed_stable)


def analyse_controller(channel: ChannelProblem, K, a: float | None = None, omega: np.ndarray | None = None) -> MuAnalysis:
    """RP mu, NP and RS of controller ``K`` on ``channel`` (W_s(a), a = a_mu by default)."""
    a_value = channel.a_mu if a is None else float(a)
    grid = default_grid() if omega is None else np.asarray(omega, dtype=float)
    Ws, Wu = performance_weight(a_value), effort_weight(channel.alpha)
    loop = loop_response(channel.G, K, grid)
    robust, nominal = _parts(loop, channel.W, Ws, Wu)
    mu = robust + nominal
    k = int(np.argmax(mu))
    return MuAnalysis(
        channel=channel.name,
        a=a_value,
        omega=grid,
        mu=mu,
        peak_mu=float(mu[k]),
        peak_frequency=float(grid[k]),
        nominal_performance=float(np.max(nominal)),
        robust_stability=float(np.max(robust)),
        nominal_stable=is_stable(channel.G, K),
        perturbed_stable=tuple(is_stable(Gp, K) for Gp in channel.perturbed),
    )


class RpMuGrid:
    """The closed-form RP mu of one channel on a fixed grid for any K(jw) there, with G and the
    weights evaluated once (the order-4 tuning evaluates it for thousands of controllers)."""

    def __init__(self, channel: ChannelProblem, a: float, grid: np.ndarray):
        self.s = 1j * grid
        self.s_squared = -grid * grid  # s^2 at s = jw, exactly real
        self.g = freqresp(channel.G, grid)[:, 0, 0]
        self.w = freqresp(channel.W, grid)[:, 0, 0]
        self.ws = freqresp(performance_weight(a), grid)[:, 0, 0]
        self.wu = freqresp(effort_weight(channel.alpha), grid)[:, 0, 0]

    def curve(self, k: np.ndarray) -> np.ndarray:
        """mu(w) |W T| + sqrt(|W_s S|^2 + |W_u K S|^2) for K(jw) = ``k`` on the grid."""
        sens = 1.0 / (1.0 + self.g * k)
        return np.abs(self.w * self.g * k * sens) + np.sqrt(np.abs(self.ws * sens) ** 2 + np.abs(self.wu * k * sens) ** 2)
