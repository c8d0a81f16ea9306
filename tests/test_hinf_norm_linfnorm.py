"""`hinf.hinf_norm` against python-control's `linfnorm` on the paper's closed loops (issue 19 item 5).

Both call SLICOT's ab13dd; ours passes the state-space arrays directly, linfnorm first converts to a
`control.StateSpace` (measured 1.6-2.7x slower per call on these order-6 closed loops, called ~20 times
a bisection: docs/benchmarks.md), so we keep ours and check here that it gives linfnorm's number.
"""
import control
import pytest

from controller_fmu.hinf import augmented_plant, design_hinf, hinf_norm, lower_lft
from controller_fmu.problem import paper_problem
from controller_fmu.weights import effort_weight, performance_weight


@pytest.mark.parametrize("index", [0, 1])
def test_hinf_norm_is_linfnorm_on_the_optimal_closed_loop(index):
    channel = paper_problem().channels[index]
    design = design_hinf(channel)
    P = augmented_plant(channel.G, performance_weight(channel.a_hinf), effort_weight(channel.alpha), channel.W,
                        channel=channel.name)
    closed = lower_lft(P, design.K)
    # ab13dd's peak search stops at relative tolerance 1e-10 (linfnorm's default) or at working
    # precision (ours): the two peaks agree to a few times 1e-10 relative; 1e-8 leaves margin
    assert hinf_norm(closed) == pytest.approx(control.linfnorm(closed.to_control())[0], rel=1e-8)
