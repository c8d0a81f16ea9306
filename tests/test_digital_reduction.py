"""The order-4 tuning for the 1 kHz loop: zeros and poles kept in their band, far zeros folded, never worse."""
import math

import control

from controller_fmu.loops import as_ss
from controller_fmu.mu import analyse_controller
from controller_fmu.printed import printed_controller
from controller_fmu.problem import paper_problem
from controller_fmu.tuning import _zpk_of, tune_reduced

PAPER = paper_problem()
NYQUIST = math.pi / 1e-3
BAND = (1e-4, NYQUIST * (1 - 1e-6))


def test_tuned_roots_stay_below_nyquist_and_a_far_zero_is_folded_not_clipped():
    ch = PAPER.channel("phi")
    # the printed C_mu1 with one extra zero at +1e12 rad/s: K is the same up to a factor (1 - s/1e12),
    # i.e. numerically what a D that is zero up to rounding gives
    K = printed_controller("phi") * control.tf([-1.0 / 1e12, 1.0], [1.0])
    tuned = tune_reduced(ch, as_ss(K), max_evaluations=60, rounds=1, root_band=BAND, biproper=True)
    zpk = _zpk_of(tuned)
    assert all(abs(p) < NYQUIST for p in zpk.poles) and all(p.real < 0 for p in zpk.poles)
    assert all(abs(z) < NYQUIST for z in zpk.zeros)
    # clipping the far zero onto the band's edge would have put a right-half-plane zero at +pi/h
    assert not any(z.real > 0.5 * NYQUIST for z in zpk.zeros)


def test_tuning_is_never_worse_than_its_start():
    ch = PAPER.channel("gamma")
    start = as_ss(printed_controller("gamma"))
    tuned = tune_reduced(ch, start, max_evaluations=60, rounds=1, root_band=BAND)
    assert analyse_controller(ch, tuned).peak_mu <= analyse_controller(ch, start).peak_mu
