"""The Fig. 13 claim row (issue 17 item 3): controller gain at and above crossover up to π/h."""
import control
import pytest

from orchestrator.study.analyses import high_frequency_gain
from orchestrator.study.design_claims import _hf_gain_claim


def test_crossover_and_gain_of_an_integrator_loop():
    # G = 1/s, K = 50: |G K| = 1 at w = 50 rad/s; |K| = 50 everywhere
    out = high_frequency_gain(control.tf([1.0], [1.0, 0.0]), control.tf([50.0], [1.0]), 1e-3)
    # the 800-point log grid from 1e-2 to pi/h has a ratio 1.0164 per step: crossover within one step
    assert out["crossover"] == pytest.approx(50.0, rel=0.0165)
    assert out["k_at_crossover"] == pytest.approx(50.0)
    assert out["k_above_crossover"] == pytest.approx(50.0)


def _details(hinf, reduced, hinf_d=30.0, reduced_d=20.0):
    row = lambda k, kd: {"k_above_crossover": k, "k_at_nyquist": kd}  # noqa: E731
    return {"Hinf": row(hinf, hinf_d), "MuFull": row(hinf - 1, 25.0), "MuReduced": row(reduced, reduced_d),
            "MuPaper": row(10.0, 10.0)}


def test_claim_reproduced_when_hinf_has_the_most_gain_and_differs_otherwise():
    (ok,) = _hf_gain_claim("paper", "phi", _details(40.0, 30.0), "")
    assert ok.status == "reproduced" and "exceeds" not in ok.reason
    (louder,) = _hf_gain_claim("paper", "phi", _details(40.0, 45.0), "")
    assert louder.status == "differs" and "MuReduced" in louder.reason
    (sampled,) = _hf_gain_claim("paper", "gamma", _details(40.0, 30.0, hinf_d=30.0, reduced_d=35.0), "")
    assert sampled.status == "reproduced" and "35 against 30" in sampled.reason
    (identified,) = _hf_gain_claim("identified", "phi", _details(40.0, 45.0), "")
    assert identified.status == "ours"
    assert _hf_gain_claim("paper", "phi", None, "") == []
