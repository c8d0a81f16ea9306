"""Step-family titles (orchestrator.results.plots.step_family_title): the numbers named for what they are."""
from __future__ import annotations

import math

import numpy as np

from orchestrator.results.plots import Curve, StepFamily, step_family_title


def _family(saturation: str, **extra) -> StepFamily:
    t = np.linspace(0.0, 1.0, 5)
    curve = Curve(run_id="r", plant="nominal", time=t, reference=t * 0, output=t, command=t, received=t)
    return StepFamily("MuReduced", "phi", saturation, (curve, curve),
                      {"overshoot_pct": 12.345, "settling_time_s": math.nan, "peak_u": 49.2}, **extra)


def test_a_limited_command_s_peak_is_named_the_controller_output_before_the_limit():
    title = step_family_title(_family("1.5"), received=True)
    assert title == ("MuReduced: step on φ, saturation ±1.5 rad\nworst over the 2 robots: overshoot 12.3 %, "
                     "controller output up to 49.20 rad before the ±1.5 rad limit")


def test_without_a_limit_or_received_command_it_is_the_peak_of_u():
    assert step_family_title(_family("none"), received=True).endswith("overshoot 12.3 %, peak |u| 49.20 rad")
    assert step_family_title(_family("1.5"), received=False).endswith("peak |u| 49.20 rad")


def test_the_caller_names_the_controller_in_words():
    family = _family("none", controller_title="reduced μ (order 4)")
    assert step_family_title(family, received=True).startswith("reduced μ (order 4): step on φ, no saturation")
