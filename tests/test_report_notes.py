"""The report's Notes (orchestrator.study.notes) say what the numbers they are given say."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from orchestrator.study.notes import from_rest_motion, from_rest_note, gravity_note, large_step_note
from plant_fmu.free_response import Corner, Sag
from plant_fmu.runtime.factors import PERTURBATION_FACTORS


def _run(run_id, y1, y2, step_at, channel="phi", status="ok"):
    t = np.arange(len(y1)) * 1e-3
    r = np.where(np.arange(len(y1)) >= step_at, 0.1, 0.0)
    zero = np.zeros_like(r)
    return SimpleNamespace(run_id=run_id, status=status, time=t, labels={"reference": f"step_{channel}"},
                           signals={"plant.y1": np.asarray(y1), "plant.y2": np.asarray(y2),
                                    "controller.r1": r if channel == "phi" else zero,
                                    "controller.r2": zero if channel == "phi" else r})


def test_from_rest_motion_is_the_largest_move_before_the_step_and_what_is_left_at_it():
    runs = [_run("a", [0.0, 0.01, -0.03, 0.002, 0.5], [0.0, 0.0, 0.0, 0.0, 0.0], step_at=4),
            _run("b", [0.0, 0.0, 0.0, -0.004, 0.5], [0.0, 0.02, 0.01, 0.0, 0.0], step_at=4),
            _run("failed", [0.0, 9.0, 9.0, 9.0, 9.0], [0.0] * 5, step_at=4, status="failed")]
    motion = from_rest_motion(runs)
    assert motion == {"moved": 0.03, "run": "a", "left": 0.004}
    text = from_rest_note(motion)
    assert "y = 0" in text and "not its own equilibrium" in text and "0.030 rad (a)" in text


def test_the_gravity_note_names_the_largest_sags_and_the_corners():
    sags = {"nominal": Sag(0.0, 0.0), "pert07": Sag(-0.0375, -0.2146), "pert05": Sag(0.0892, -0.017)}
    every_high = {name: 1.1 for name in PERTURBATION_FACTORS}
    one_low = dict(every_high, mass_factor_proximal_2=0.9)
    corners = {1: Corner(one_low, Sag(0.265, -0.44), {}, one_low, 2, 50),
               2: Corner(every_high, Sag(0.05, -0.497), {}, every_high, 0, 26)}
    text = gravity_note(sags, corners, 3.0)
    assert "φ +0.089 rad (pert05)" in text and "γ -0.215 rad (pert07)" in text
    assert "γ -0.497 rad with every factor at 1.1" in text
    assert "φ +0.265 rad with the mass of proximal link 2 at 0.9, every other factor at 1.1" in text
    assert "(76 free runs" in text and "over the 2 sampled robots" in text


def test_the_step_size_note_says_the_windup_numbers():
    def rows(sat, os_, frac, peak):
        return [{"controller": c, "plant": "nominal", "saturation": sat, "channel": "phi", "reference": "step_phi",
                 "overshoot_pct": str(os_), "saturated_fraction": str(frac), "peak_u": str(peak)}
                for c in ("Hinf", "MuReduced")]
    small = rows("1.5", 17.0, 0.002, 2.7)
    large = rows("1.5", 39.9, 0.1, 26.9) + rows("none", 23.7, 0.0, 49.2)
    windup = {("Hinf", "phi", "1.5"): {"free": 17.0, "clipped": 32.7, "held": 1.0}}
    text = large_step_note(small, large, windup, {"phi": 1.0, "gamma": -0.5})
    assert "clips at most 0.2 %" in text and "worst overshoot over the 16 robots is 39.9 %" in text
    assert "32.7 % as shipped and 1.0 % with the controllers' slow modes held" in text
    assert "(+1 rad on φ, -0.5 rad on γ;" in text and "from 50° would pass the singularity at 90°" in text
