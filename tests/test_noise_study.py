"""The sensor-noise study (issue 17 item 3): exact stationary RMS and seeded peaks of the 1 kHz loop."""
import math

import control
import numpy as np
import pytest

from orchestrator.study.noise import noise_claims, noise_response

H = 1e-3


def test_rms_of_a_first_order_loop_with_a_static_gain_is_the_closed_form():
    """G = a/(s + a) sampled: y+ = q y + (1 - q) u, u = -k (y + n): y+ = p y - k (1 - q) n with
    p = q - k (1 - q), so var y = k^2 (1 - q)^2 s^2 / (1 - p^2) and var u = k^2 (var y + s^2)."""
    a, k, sigma = 50.0, 3.0, 1e-4
    q = math.exp(-a * H)
    p = q - k * (1 - q)
    var_y = k * k * (1 - q) ** 2 * sigma ** 2 / (1 - p * p)
    (row,) = noise_response([control.tf([a], [1.0, a])], control.tf([k], [1.0]), H, np.zeros(10), sigma)
    # the Lyapunov solve is backward stable: a few eps of relative error on a well-conditioned 1x1 problem
    assert row["rms_y"] == pytest.approx(math.sqrt(var_y), rel=1e-12)
    assert row["rms_u"] == pytest.approx(math.sqrt(k * k * (var_y + sigma ** 2)), rel=1e-12)


def test_seeded_peaks_are_those_of_the_recursion():
    a, k, sigma = 50.0, 3.0, 1e-4
    q = math.exp(-a * H)
    noise = np.random.default_rng(5).standard_normal(300)
    y, peak_u, peak_y = 0.0, 0.0, 0.0
    for n in noise * sigma:
        u = -k * (y + n)
        peak_u, peak_y = max(peak_u, abs(u)), max(peak_y, abs(y))
        y = q * y + (1 - q) * u
    (row,) = noise_response([control.tf([a], [1.0, a])], control.tf([k], [1.0]), H, noise, sigma)
    assert row["peak_u"] == pytest.approx(peak_u, rel=1e-12) and row["peak_y"] == pytest.approx(peak_y, rel=1e-12)


def test_claim_status_follows_the_command_rms():
    row = lambda u: {"rms_u": u, "rms_y": 1e-6, "peak_u": 3 * u, "peak_y": 3e-6, "models": 16, "sigma": 1e-4}  # noqa: E731
    (ok,) = noise_claims("paper", {"phi": {"Hinf": row(3e-3), "MuFull": row(2e-3), "MuReduced": row(2e-3)}})
    assert ok.status == "reproduced" and "σ = 0.0001 rad" in ok.claim
    (louder,) = noise_claims("paper", {"phi": {"Hinf": row(3e-3), "MuFull": row(2e-3), "MuReduced": row(4e-3)}})
    assert louder.status == "differs" and "MuReduced moves" in louder.reason
    (ours,) = noise_claims("identified", {"gamma": {"Hinf": row(3e-3), "MuReduced": row(4e-3)}})
    assert ours.status == "ours"
