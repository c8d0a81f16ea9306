"""The report's readable controllers (issue 17 item 4): transfer functions to 4 significant digits."""
import control

from orchestrator.study.readable import polynomial_text, sig4, zpk_text


def test_zpk_text_of_a_known_transfer_function():
    # 2 (s + 1) / (s (s^2 + 2 s + 5)): gain, a real zero, an integrator and a complex pair
    K = control.tf([2.0, 2.0], [1.0, 2.0, 5.0, 0.0])
    assert zpk_text(K) == "2 · (s + 1) / s (s² + 2 s + 5)"
    assert zpk_text(control.ss(K)) == "2 · (s + 1) / s (s² + 2 s + 5)"  # a state-space round trip too


def test_zpk_text_right_half_plane_zero_and_four_digits():
    K = control.tf([3.14159, -3.14159 * 12.3456], [1.0, 1234.567])
    assert zpk_text(K) == "3.142 · (s − 12.35) / (s + 1235)"


def test_polynomial_text_as_the_paper_prints_eq_3():
    assert polynomial_text([25.86], [1.0, 9.058, 32.32]) == "(25.86) / (s^2 + 9.058 s + 32.32)"
    assert sig4(0.0012849) == "0.001285"
