"""Weights of the mixed-sensitivity problem: W_s(a) (Eq. 11), W_u = alpha, W1, W2 (Eq. 6)."""
import control
import numpy as np
import pytest
from tolerances import EPS, SAFETY, tf_error

from controller_fmu.problem import ChannelProblem, SynthesisError, paper_problem
from controller_fmu.weights import check_weight, effort_weight, paper_uncertainty_weight, performance_weight

OMEGA = np.logspace(-4, 5, 200)


def _at(sys, omega):
    return np.array([complex(sys(1j * w)) for w in omega])


@pytest.mark.parametrize("a", [0.75, 1.0, 2.5])
def test_performance_weight_is_inverse_ideal_sensitivity_with_moved_poles(a):
    # Eq. 10-11: W_s (s + 0.001)(0.001 s + 1) / s = a / S_id with S_id = s (s + 10)/(s^2 + 10 s + 100)
    s = 1j * OMEGA
    Ws = _at(performance_weight(a), OMEGA)
    s_id = s * (s + 10) / (s**2 + 10 * s + 100)
    # Derived: Ws(jω) (Horner on its polynomials) is known to tf_error, and each side adds a handful
    # of complex operations (≤ 10 roundings of ε each).
    factor = (s + 0.001) * (0.001 * s + 1) / s
    bound = tf_error(performance_weight(a), OMEGA) * np.abs(factor) + \
        SAFETY * 10 * EPS * np.abs(a / s_id)
    assert np.all(np.abs(Ws * factor - a / s_id) <= bound)


def test_performance_weight_stable_strictly_proper_dc_gain():
    Ws = performance_weight(0.75)
    check_weight(Ws, "W_s", "phi")
    assert np.all(np.real(Ws.poles()) < 0)
    assert abs(complex(Ws(1e9j))) < 1e-3  # strictly proper
    assert complex(Ws(0)).real == pytest.approx(0.75 * 100 / (0.001 * 10))


def test_effort_weight_is_constant():
    Wu = effort_weight(0.018)
    np.testing.assert_allclose(np.abs(_at(Wu, OMEGA)), 0.018)


@pytest.mark.parametrize("channel, gain, zero, pole", [("phi", 0.7556, 0.0017, 11.71), ("gamma", 0.4228, 0.0024, 9.225)])
def test_paper_uncertainty_weights_eq6(channel, gain, zero, pole):
    W = paper_uncertainty_weight(channel)
    assert complex(W(0)).real == pytest.approx(gain * zero / pole)
    assert abs(complex(W(1e9j))) == pytest.approx(gain, rel=1e-6)
    np.testing.assert_allclose(sorted(-np.real(W.zeros())), [zero])
    np.testing.assert_allclose(sorted(-np.real(W.poles())), [pole])


BAD_WEIGHTS = [
    (control.tf([1.0], [1.0, -2.0]), "unstable"),
    (control.tf([1.0, 0.0, 1.0], [1.0, 1.0]), "improper"),
    (control.tf([1.0], [1.0, 0.0]), "imaginary axis"),
    (control.tf([1.0], [1.0, 0.0, 4.0]), "imaginary axis"),
    (control.tf([[[1.0], [1.0]]], [[[1.0, 1.0], [1.0, 2.0]]]), "SISO"),
    (control.tf([1.0], [1.0, 1.0], 0.1), "continuous-time"),
    (control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]]), "TransferFunction"),
]


@pytest.mark.parametrize("weight, message", BAD_WEIGHTS)
def test_check_weight_rejects_with_name_and_channel(weight, message):
    with pytest.raises(SynthesisError, match=rf"channel 'gamma': weight W_s.*{message}"):
        check_weight(weight, "W_s", "gamma")


@pytest.mark.parametrize("factory, value, message", [
    (performance_weight, 0.0, "coefficient a"),
    (performance_weight, float("nan"), "coefficient a"),
    (effort_weight, -1.0, "alpha"),
    (effort_weight, float("inf"), "alpha"),
])
def test_weight_factories_reject_bad_coefficients(factory, value, message):
    with pytest.raises(SynthesisError, match=message):
        factory(value)


def test_unknown_paper_weight_channel():
    with pytest.raises(SynthesisError, match="no paper uncertainty weight for channel 'theta'"):
        paper_uncertainty_weight("theta")


@pytest.mark.parametrize("kwargs, message", [
    ({"name": "x"}, "channel name 'x'"),
    ({"alpha": 0.0}, "alpha must be a finite positive number"),
    ({"a_mu": -1.0}, "a_mu must be a finite positive number"),
    ({"G": control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]])}, "G must be a control.TransferFunction"),
    ({"perturbed": [control.tf([1.0], [1.0, 1.0])]}, "perturbed must be a tuple"),
    ({"perturbed": (control.tf([1.0], [1.0, 1.0]), "G3")}, r"perturbed\[1\] must be a control.TransferFunction"),
])
def test_channel_problem_validation(kwargs, message):
    base = paper_problem().channels[0]
    fields = {"name": base.name, "G": base.G, "W": base.W, "perturbed": (), "alpha": 0.018}
    fields.update(kwargs)
    with pytest.raises(SynthesisError, match=message):
        ChannelProblem(**fields)


def test_paper_problem_perturbed_argument_forms():
    G = control.tf([1.0], [1.0, 2.0, 1.0])
    by_name = paper_problem({"phi": [G], "gamma": [G, G]})
    by_pair = paper_problem(([G], [G, G]))
    assert [len(c.perturbed) for c in by_name.channels] == [1, 2]
    assert [len(c.perturbed) for c in by_pair.channels] == [1, 2]
    with pytest.raises(SynthesisError, match="lack channel"):
        paper_problem({"phi": [G]})
    with pytest.raises(SynthesisError, match="must hold 2 channels"):
        paper_problem([[G]])
