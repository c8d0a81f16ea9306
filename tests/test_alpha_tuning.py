"""`eyecosim design --tune-alpha` (orchestrator.study.alpha): the rule that picks a rung, its refusals, and the
co-simulated measurement of the command on the plant FMU (a static-gain controller, whose first command is
known exactly)."""
from __future__ import annotations

import math

import control
import pytest

from controller_fmu.problem import SynthesisError, paper_problem
from orchestrator.study import alpha


def _rung(rp_mu, peak_u, clipped, stable=True):
    return {"rp_mu": rp_mu, "peak_u": peak_u, "clipped_fraction": clipped, "stable": stable}


def test_the_smallest_rp_mu_within_the_limit_is_chosen():
    ladder = [_rung(0.90, 3.1, 0.002), _rung(0.92, 1.6, 0.001), _rung(0.94, 1.4, 0.0), _rung(0.96, 1.2, 0.0)]
    assert alpha._choose(ladder, 1.5, 0.0) == (2, "")
    # a rung with a smaller mu but an unstable loop is never admissible
    ladder[3] = _rung(0.80, 1.0, 0.0, stable=False)
    assert alpha._choose(ladder, 1.5, 0.0) == (2, "")


def test_a_clipped_share_admits_rungs_beyond_the_limit():
    ladder = [_rung(0.90, 3.1, 0.002), _rung(0.92, 1.6, 0.0005), _rung(0.94, 1.4, 0.0)]
    assert alpha._choose(ladder, 1.5, 0.001) == (1, "")


def test_no_admissible_rung_ships_the_least_clipping_and_says_so():
    ladder = [_rung(0.90, 3.1, 0.002), _rung(0.92, 2.0, 0.001)]
    index, note = alpha._choose(ladder, 1.5, 0.0)
    assert index == 1 and "no rung keeps the command within +-1.5 rad" in note


@pytest.mark.parametrize("factors", [(), (1.0, 1.0), (1.0, -2.0), (1.0, math.nan)])
def test_a_bad_ladder_is_refused_before_any_design(factors):
    with pytest.raises(SynthesisError, match="ladder's factors"):
        alpha.tune_alpha(paper_problem(), factors=factors)


def test_a_bad_clipped_share_is_refused():
    with pytest.raises(SynthesisError, match="clipped share"):
        alpha.tune_alpha(paper_problem(), max_clipped=1.5)


def test_cli_refuses_a_ladder_that_is_not_numbers(capsys):
    from orchestrator.cli.main import main

    with pytest.raises(SystemExit) as exc:
        main(["design", "--tune-alpha", "--alpha-factors", "1,two"])
    assert exc.value.code == 2 and "--alpha-factors" in capsys.readouterr().err


def test_the_command_is_measured_before_the_limit_on_the_robot_fmu(tmp_path):
    """A static gain K = d: from rest at the operating point (y = 0 at t = 0) the first command of the
    0.1 rad step is exactly d * 0.1 (one multiplication, u_0 = D e_0 with e_0 = 0.1 - 0), above the
    +-1.5 rad limit for d = 20, so at least that sample counts as clipped; the peak is never below it."""
    try:
        runs, limit = alpha._experiment(None)
    except SynthesisError as exc:
        pytest.skip(str(exc))
    from fmibuild.native import c_compiler

    if c_compiler() is None:
        pytest.skip("no C compiler")
    d = 20.0
    gain = control.ss([], [], [], [[d]])
    with alpha._host_binary_only():
        fmu = alpha._build_rung_fmu(0, {"phi": gain, "gamma": gain}, "paper", tmp_path, 1e-3)
    nominal = [r for r in runs if r.labels["plant"] == "nominal"]
    measured = alpha._measure(nominal, fmu, limit)
    n = round((nominal[0].stop_time - nominal[0].start_time) / nominal[0].step_size) + 1
    for channel in ("phi", "gamma"):
        row = measured[channel]
        assert row["runs"] == 1
        assert row["u0"] == d * 0.1
        assert row["peak_u"] >= row["u0"] > limit
        assert 1.0 / n <= row["clipped_fraction"] <= 1.0


def _summary(tuning=None):
    channels = {name: {"mu": {"alpha": a}, "sampled_peak": {"MuReduced": {"first_command_per_rad": d}}}
                for name, a, d in (("phi", 0.018, 31.0), ("gamma", 0.02, 24.4))}
    return {"channels": channels, **({"alpha_tuning": tuning} if tuning else {})}


def test_the_report_says_which_alpha_and_why_without_a_ladder():
    text = alpha.alpha_note("paper", _summary())
    assert "φ 0.018, γ 0.02" in text and "the paper's values" in text
    assert "φ 3.1 rad, γ 2.44 rad" in text and "--tune-alpha" in text


def test_the_report_gives_every_rung_of_the_ladder():
    ladder = [{"factor": f, "alpha": 0.018 * f, "rp_mu_continuous": mu, "rp_mu_sampled": mu, "rp_mu": mu,
               "peak_u": u, "u0": u, "clipped_fraction": c, "stable": True}
              for f, mu, u, c in ((1.0, 0.8988, 3.103, 0.0023), (2.5, 0.9573, 1.475, 0.0))]
    tuning = {"scenario": "paper.toml", "limit": 1.5, "max_clipped": 0.0, "controller": "MuReduced", "robots": 16,
              "step": {"phi": 0.1}, "channels": {"phi": {"ladder": ladder, "chosen": 1, "alpha": 0.045, "note": ""}}}
    text = alpha.alpha_note("paper", _summary(tuning))
    assert "α 0.018: RP μ 0.8988 (1 kHz 0.8988), peak |u| 3.103 rad" in text
    assert "α 0.045: RP μ 0.9573 (1 kHz 0.9573), peak |u| 1.475 rad, u(0+) 1.475 rad, clipped 0.00 % ← chosen" in text
    assert "the command within the limit on the 16 robots" in text
