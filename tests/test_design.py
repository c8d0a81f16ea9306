"""The design pipeline: specs on disk, summary contents, determinism, atomic output, the command."""
import json
from pathlib import Path

import numpy as np
import pytest
from design_run import paper_design
from tolerances import EPS, SAFETY, freqresp_error, tf_error

from controller_fmu.design import CONTROLLER_NAMES, write_design
from controller_fmu.loops import freqresp, is_stable
from controller_fmu.mu import analyse_controller
from controller_fmu.printed import printed_controller
from controller_fmu.problem import SynthesisError
from controller_fmu.spec import read_spec
from orchestrator.cli.design import format_table
from orchestrator.cli.design import run as run_command
from orchestrator.study import presets as design_module
from orchestrator.study.presets import design_preset, load_problem

pytestmark = pytest.mark.slow
OMEGA = np.logspace(-4, 6, 200)


@pytest.fixture(scope="module")
def run():
    return paper_design()


def test_every_controller_written_and_listed(run):
    assert sorted(p.name for p in run.folder.iterdir()) == sorted([f"{n}.json" for n in CONTROLLER_NAMES] + ["summary.json"])
    assert run.summary["controllers"] == list(CONTROLLER_NAMES)
    on_disk = json.loads((run.folder / "summary.json").read_text())
    assert on_disk == run.summary


@pytest.mark.parametrize("name", ["Hinf", "MuFull", "MuReduced", "MuPaper", "PID"])
def test_spec_read_back_has_the_designed_frequency_response(run, name):
    data, systems = read_spec(run.folder / f"{name}.json")
    assert data["name"] == name and data["preset"] == "paper"
    assert [c["name"] for c in data["channels"]] == ["phi", "gamma"]
    for ch, K in zip(run.problem.channels, systems, strict=False):
        designed = run.result.channels[ch.name]
        in_memory = {"Hinf": designed.hinf_digital.K, "MuFull": designed.mu_full, "MuReduced": designed.mu_reduced,
                     "MuPaper": designed.printed.K, "PID": designed.pid.transfer_function()}[name]
        # Two realizations of one controller (the spec's and memory's): each within freqresp_error.
        bound = freqresp_error(K, OMEGA) + freqresp_error(in_memory, OMEGA)
        assert np.all(np.abs(freqresp(K, OMEGA) - freqresp(in_memory, OMEGA)) <= bound)
        # the RP mu of the controller read back equals the one the summary recorded from memory
        assert analyse_controller(ch, K).peak_mu == pytest.approx(
            run.summary["channels"][ch.name]["rp_peak_mu"][name], rel=1e-9)


NYQUIST = np.pi / 1e-3  # the 1 kHz loop of the paper scenarios


@pytest.mark.parametrize("name", ["Hinf", "MuFull", "MuReduced", "MuPaper", "PID"])
def test_every_shipped_controller_has_its_modes_below_nyquist_and_states_the_sample_time(run, name):
    data, systems = read_spec(run.folder / f"{name}.json")
    assert data["sample_time"] == 1e-3
    for ch, K in zip(run.problem.channels, systems, strict=False):
        poles = np.linalg.eigvals(K.A) if K.nstates else np.zeros(0)
        assert np.all(np.abs(poles) < NYQUIST), (name, ch.name, poles)
        assert run.summary["channels"][ch.name]["max_pole_magnitude"][name] == pytest.approx(
            float(np.max(np.abs(poles))) if poles.size else 0.0, rel=1e-9)


@pytest.mark.parametrize("name", ["Hinf", "MuFull", "MuReduced", "MuPaper", "PID"])
def test_summary_sampled_mu_is_that_of_the_spec_read_back(run, name):
    from controller_fmu.sampled import sampled_rp_mu

    _, systems = read_spec(run.folder / f"{name}.json")
    for ch, K in zip(run.problem.channels, systems, strict=False):
        sampled = sampled_rp_mu(ch, K, 1e-3)
        assert sampled.omega[-1] == pytest.approx(NYQUIST, rel=1e-12)  # the grid reaches pi/h
        assert sampled.peak_mu == pytest.approx(run.summary["channels"][ch.name]["rp_peak_mu_sampled"][name], rel=1e-9)
        assert sampled.all_stable == run.summary["channels"][ch.name]["stable_with_all_models_sampled"][name]


def test_order_4_mu_controllers_keep_their_robust_performance(run):
    # issue 17 (replacing issue 13's continuous-only 0.892): at most 0.900 (phi) / 0.830 (gamma) in
    # continuous time and in the 1 kHz sampled loop at once, every mode below pi/h
    bounds = {"phi": 0.900, "gamma": 0.830}
    for name, bound in bounds.items():
        assert run.summary["channels"][name]["rp_peak_mu"]["MuReduced"] <= bound
        assert run.summary["channels"][name]["rp_peak_mu_sampled"]["MuReduced"] <= bound
        assert run.summary["channels"][name]["mu"]["order_reduced"] == 4


def test_shipped_hinf_is_just_above_the_optimum(run):
    for ch in run.problem.channels:
        shipped = run.summary["channels"][ch.name]["hinf"]["shipped"]
        gamma_opt = run.summary["channels"][ch.name]["hinf"]["gamma"]
        assert gamma_opt <= shipped["gamma"] <= 1.01 * gamma_opt
        assert shipped["closed_loop_norm"] <= shipped["gamma"] * (1 + 1e-6)


def test_mu_paper_spec_is_the_printed_controller(run):
    _, systems = read_spec(run.folder / "MuPaper.json")
    for name, K in zip(("phi", "gamma"), systems, strict=False):
        printed = printed_controller(name)
        expected = np.array([complex(printed(1j * w)) for w in OMEGA])
        bound = freqresp_error(K, OMEGA)[:, 0, 0] + tf_error(printed, OMEGA)  # derived, both evaluations
        assert np.all(np.abs(freqresp(K, OMEGA)[:, 0, 0] - expected) <= bound)


def test_pid_spec_matches_its_gains(run):
    data, systems = read_spec(run.folder / "PID.json")
    assert data["kind"] == "pid"
    for channel, K in zip(data["channels"], systems, strict=False):
        s = 1j * OMEGA
        terms = (channel["kp"], channel["ki"] / s, channel["kd"] * s / (channel["tf"] * s + 1))
        expected = sum(terms)
        # Derived: the state space within freqresp_error, the gains' form within a few roundings per term.
        bound = freqresp_error(K, OMEGA)[:, 0, 0] + SAFETY * 8 * EPS * sum(np.abs(t) for t in terms)
        assert np.all(np.abs(freqresp(K, OMEGA)[:, 0, 0] - expected) <= bound)


@pytest.mark.parametrize("name", ["phi", "gamma"])
def test_summary_numbers_consistent_with_paper_and_each_other(run, name):
    ch = run.summary["channels"][name]
    # Sec. V: gamma_opt 0.9987 / 0.9953
    assert ch["hinf"]["gamma"] == pytest.approx(ch["paper"]["gamma"], abs=1e-3)
    assert ch["mu"]["peak_full"] <= ch["paper"]["mu_final"]
    assert ch["mu"]["peak_reduced"] < 1.0
    assert ch["rp_peak_mu"]["Hinf"] > 1.0  # Fig. 12: the H-infinity controllers miss RP
    assert ch["rp_peak_mu"]["MuReduced"] <= ch["mu"]["peak_reduced_before_tuning"] + 1e-12
    assert all(ch["stable_with_all_models"].values())
    assert ch["perturbed_models"] == 15
    for key in ("gamma", "wt_peak"):
        assert key in ch["hinf"]
    for key in ("history", "order_full", "order_reduced", "peak_full", "peak_reduced"):
        assert key in ch["mu"]
    assert ch["mu"]["order_reduced"] == 4


def test_printed_c_mu2_disagreement_is_stated(run):
    notes = run.summary["channels"]["gamma"]["printed"]["notes"]
    printed = run.summary["channels"]["gamma"]["printed"]
    # our computation of the printed C_mu2 on the printed G2 contradicts Fig. 12 and Sec. V
    assert printed["peak_mu"] > 1.0 and printed["overshoot_pct"] > 20.0
    assert any("Fig. 12 claims mu < 1" in n for n in notes)
    assert any("overshoot" in n for n in notes)


def test_stage_times_are_recorded_in_created(run):
    stages = run.summary["created"]["stage_seconds"]
    for channel in ("phi", "gamma"):
        for stage in ("hinf", "dk", "reduction", "printed", "pid"):
            assert stages[f"{channel}.{stage}"] >= 0.0
    assert stages["total"] >= max(v for k, v in stages.items() if k != "total")


def _without_created(folder: Path) -> dict:
    out = {}
    for path in sorted(folder.iterdir()):
        data = json.loads(path.read_text())
        data.pop("created")
        out[path.name] = data
    return out


def test_second_run_identical_except_created(run, tmp_path):
    design_preset("paper", tmp_path)
    first, second = _without_created(run.folder), _without_created(tmp_path / "paper")
    assert first.keys() == second.keys()
    for name in first:
        assert first[name] == second[name], name
    # the specs are byte-identical apart from their one "created" line
    for name in CONTROLLER_NAMES:
        a = [l for l in (run.folder / f"{name}.json").read_text().splitlines() if '"created"' not in l]
        b = [l for l in (tmp_path / "paper" / f"{name}.json").read_text().splitlines() if '"created"' not in l]
        assert a == b, name


def test_failure_leaves_previous_output_untouched(run, tmp_path, monkeypatch):
    import controller_fmu.spec as spec_module

    write_design(run.result, tmp_path)
    before = {p.name: p.read_bytes() for p in (tmp_path / "paper").iterdir()}
    calls = {"n": 0}
    real = spec_module.write_spec

    def failing(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise OSError("disk full (simulated)")
        return real(*args, **kwargs)

    monkeypatch.setattr(spec_module, "write_spec", failing)
    with pytest.raises(OSError, match="simulated"):
        write_design(run.result, tmp_path)
    after = {p.name: p.read_bytes() for p in (tmp_path / "paper").iterdir()}
    assert after == before
    assert [p.name for p in tmp_path.iterdir()] == ["paper"]  # no staging folder left behind


def test_identified_preset_problem_and_hinf(run):
    from controller_fmu.hinf import design_hinf

    problem = load_problem("identified")  # identification is cached from the paper preset's run
    assert problem.preset == "identified"
    for ch in problem.channels:
        assert len(ch.perturbed) == 15
        design = design_hinf(ch)
        assert design.gamma < 1.0 + 1e-9  # the identified problem is feasible with gamma <= 1
        assert all(is_stable(Gp, design.K) for Gp in (ch.G,) + ch.perturbed)


def test_unknown_preset():
    with pytest.raises(SynthesisError, match=r"design preset 'robot' is unknown; expected one of \('paper', 'identified'\)"):
        load_problem("robot")


def test_missing_plant_fmu():
    with pytest.raises(SynthesisError, match=r"plant FMU '/nonexistent/DiamondRobot.fmu' does not exist"):
        load_problem("paper", "/nonexistent/DiamondRobot.fmu")


def test_command_prints_a_table(run, monkeypatch, capsys):
    import argparse

    monkeypatch.setattr(design_module, "design_preset", lambda preset, out: run.summary)
    assert run_command(argparse.Namespace(preset="paper", out=str(run.out_root))) == 0
    text = capsys.readouterr().out
    assert text.startswith(format_table(run.summary))
    for line in ("channel phi:", "channel gamma:", "H-inf gamma", "D-K peak mu", "RP peak mu"):
        assert line in text


def test_command_reports_synthesis_error(monkeypatch, capsys, tmp_path):
    import argparse

    def broken(preset, out):
        raise SynthesisError("channel 'phi': weight W_s is unstable")

    monkeypatch.setattr(design_module, "design_preset", broken)
    # under tmp_path: the command locks <out>/.<preset>.eyecosim-lock, which a relative "x" left in the cwd
    assert run_command(argparse.Namespace(preset="paper", out=str(tmp_path / "x"))) == 1
    assert "weight W_s is unstable" in capsys.readouterr().err


def test_blas_runs_on_one_thread_inside_and_is_restored_after():
    from threadpoolctl import threadpool_info

    from controller_fmu.design import single_threaded_blas

    before = [pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"]
    assert before  # numpy's BLAS at least is found
    with single_threaded_blas():
        assert all(pool["num_threads"] == 1 for pool in threadpool_info() if pool["user_api"] == "blas")
    assert [pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"] == before


def test_a_design_crosses_process_boundaries_unchanged(run):
    # run_designs returns each preset's PresetDesign from a worker process: it must pickle whole
    import pickle

    back = pickle.loads(pickle.dumps(run.result))
    assert back.summaries == run.result.summaries
    assert back.problem.preset == "paper" and set(back.channels) == {"phi", "gamma"}
