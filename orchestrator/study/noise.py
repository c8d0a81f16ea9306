"""Sensor noise through the 1 kHz loop (issue 17 item 3): how much each controller turns encoder-like
white noise on y into command and output motion, on the nominal and the 15 perturbed models.

The loop is the sampled one the FMUs run (ZOH plant and ZOH controller at h, `controller_fmu.sampled`)
with r = 0 and the measurement y + n, n white with standard deviation ``sigma`` (default 1e-4 rad, an
encoder-like level). The stationary RMS of u and y is exact (discrete Lyapunov equation of the closed
loop from n); the peak is that of a seeded simulation of ``steps`` samples (numpy's default generator,
``seed``), the same noise for every controller and model. The linear models, not the nonlinear robot:
the joint-angle motion y is what moves the tool tip.
"""
from __future__ import annotations

import statistics
from pathlib import Path
from typing import Mapping

import numpy as np
from scipy.linalg import solve_discrete_lyapunov

from controller_fmu.loops import as_ss
from controller_fmu.sampled import zoh
from controller_fmu.spec import read_spec

from .claims import SYMBOL, Claim

__all__ = ["SIGMA", "closed_loop_from_noise", "noise_response", "noise_table", "noise_claims"]

#: Encoder-like measurement noise [rad] (a 16-bit absolute encoder's quantization step is ~1e-4 rad).
SIGMA = 1e-4
CONTROLLERS = ("Hinf", "MuFull", "MuReduced", "MuPaper", "PID")


def closed_loop_from_noise(G, K, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C, D) of the sampled loop from the measurement noise n to (u, y), r = 0:
    u = K_d (-(y + n)), y = G_d u, states (plant, controller)."""
    Gd, Kd = zoh(G, h), zoh(K, h)
    if np.any(Gd.D != 0):
        raise ValueError("noise study: the plant must be strictly proper")
    Ag, Bg, Cg = Gd.A, Gd.B, Gd.C
    Ak, Bk, Ck, Dk = Kd.A, Kd.B, Kd.C, Kd.D
    A = np.block([[Ag - Bg @ Dk @ Cg, Bg @ Ck], [-Bk @ Cg, Ak]])
    B = np.vstack([-Bg @ Dk, -Bk])
    C = np.vstack([np.hstack([-Dk @ Cg, Ck]), np.hstack([Cg, np.zeros((1, Ak.shape[0]))])])
    D = np.vstack([-Dk, np.zeros((1, 1))])
    return A, B, C, D


def noise_response(plants, K, h: float, noise: np.ndarray, sigma: float) -> list[dict[str, float]]:
    """Per plant of ``plants``: {rms_u, rms_y} (exact, stationary) and {peak_u, peak_y} of the seeded
    run with ``noise`` (unit-variance samples, scaled by ``sigma``); the runs of plants of one order
    are stepped together (one batched product a sample)."""
    loops = [closed_loop_from_noise(G, K, h) for G in plants]
    out: list[dict[str, float] | None] = [None] * len(loops)
    for order in sorted({A.shape[0] for A, _, _, _ in loops}):
        index = [i for i, (A, _, _, _) in enumerate(loops) if A.shape[0] == order]
        A, B, C, D = (np.stack([loops[i][k] for i in index]) for k in range(4))
        if np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
            raise ValueError("noise study: a sampled loop is unstable")
        x = np.zeros((len(index), order))
        peaks = np.zeros((len(index), 2))
        for n in noise * sigma:
            peaks = np.maximum(peaks, np.abs(np.einsum("kij,kj->ki", C, x) + D[:, :, 0] * n))
            x = np.einsum("kij,kj->ki", A, x) + B[:, :, 0] * n
        for j, i in enumerate(index):
            P = solve_discrete_lyapunov(A[j], B[j] @ B[j].T)
            variance = np.diag(C[j] @ P @ C[j].T + D[j] @ D[j].T) * sigma * sigma
            out[i] = {"rms_u": float(np.sqrt(variance[0])), "rms_y": float(np.sqrt(variance[1])),
                      "peak_u": float(peaks[j, 0]), "peak_y": float(peaks[j, 1])}
    return out


def noise_table(problem, designs: Path, preset: str, *, sigma: float = SIGMA, h: float = 1e-3, steps: int = 2000,
                seed: int = 17) -> dict[str, dict[str, dict[str, float]]]:
    """{channel: {controller: median RMS of u and y over the 16 models, the largest peaks}}."""
    noise = np.random.default_rng(seed).standard_normal(steps)
    out: dict[str, dict[str, dict[str, float]]] = {}
    for index, channel in enumerate(problem.channels):
        out[channel.name] = {}
        for name in CONTROLLERS:
            path = Path(designs) / preset / f"{name}.json"
            if not path.is_file():
                continue
            K = as_ss(read_spec(path)[1][index])
            rows = noise_response((channel.G, *channel.perturbed), K, h, noise, sigma)
            out[channel.name][name] = {
                "rms_u": statistics.median(r["rms_u"] for r in rows), "rms_y": statistics.median(r["rms_y"] for r in rows),
                "peak_u": max(r["peak_u"] for r in rows), "peak_y": max(r["peak_y"] for r in rows),
                "models": len(rows), "sigma": sigma}
    return out


def noise_claims(preset: str, table: Mapping[str, Mapping[str, Mapping[str, float]]], source: str = "") -> list[Claim]:
    """One row per channel: the paper's "H∞ oscillates more" (Figs. 9, 11, 13) measured as the command's
    response to sensor noise."""
    claims = []
    for channel, rows in table.items():
        if "Hinf" not in rows:
            continue
        quieter = [k for k in ("MuFull", "MuReduced") if k in rows and rows[k]["rms_u"] < rows["Hinf"]["rms_u"]]
        louder = [k for k in ("MuFull", "MuReduced") if k in rows and k not in quieter]
        sigma = next(iter(rows.values()))["sigma"]
        models = next(iter(rows.values()))["models"]
        ours = "; ".join(f"{k} RMS u {v['rms_u']:.3g} rad (peak {v['peak_u']:.3g}), RMS y {v['rms_y']:.2g} rad"
                         for k, v in rows.items())
        status = ("reproduced" if not louder else "differs") if preset == "paper" else "ours"
        claims.append(Claim(
            preset, "sensor_noise", f"sensor noise σ = {sigma:g} rad on y, 1 kHz loop, channel {SYMBOL.get(channel, channel)} "
            "(Figs. 9, 11, 13)", "μ oscillates less than H∞ (less high-frequency gain)", ours, status,
            (f"median over the {models} models of the exact stationary RMS, the largest peak of a seeded "
             f"2000-sample run; " + ("H∞'s command moves most" if not louder else
                                     f"{' and '.join(louder)} move{'s' if len(louder) == 1 else ''} the command at "
                                     "least as much as H∞: their high-frequency gain near 1/α")),
            {k: dict(v) for k, v in rows.items()}, source))
    return claims
