"""Sweeps are never expanded up-front (orchestrator.scenario.run_space): a lazy RunSpace equals expand_runs
run for run; a 10⁷-run sweep is prepared in the memory of its axes and its first run starts about
as soon as a 2-run sweep's."""
from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest
from toy_fmus import build_toy_controller, build_toy_robot, isolated_fmu_cache, toy_loop_scenario

from orchestrator.scenario import expand_runs, parse_scenario
from orchestrator.scenario.run_space import RunSpace

_fmu_cache = pytest.fixture(scope="module", autouse=True)(isolated_fmu_cache)

ROOT = Path(__file__).resolve().parent.parent
GAINS, BS = 3200, 1600  # x 2 saturation levels = 10 240 000 runs


def _scenario_text(gains: int, bs: int) -> str:
    text = toy_loop_scenario("RSP", stop_time=0.05, step_size=0.001, gains=[float(g) for g in range(1, gains + 1)],
                             output_interval=10)
    return text.rstrip() + '\n"plant.b" = [' + ", ".join(repr(0.1 + i * 1e-4) for i in range(bs)) + "]\n"


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("space")
    build_toy_robot(folder, "RSP")
    build_toy_controller(folder, "RSP")
    (folder / "huge.toml").write_text(_scenario_text(GAINS, BS))
    (folder / "small.toml").write_text(_scenario_text(1, 1))
    return folder


def test_the_lazy_space_is_expand_runs_run_for_run(folder):
    scenario = parse_scenario(_scenario_text(3, 4), folder / "mid.toml")
    space, runs = RunSpace(scenario), expand_runs(scenario)
    assert len(space) == len(runs) == 2 * 3 * 4
    assert list(space) == runs
    assert [space[i] for i in range(len(runs))] == runs and space[-1] == runs[-1] and space[2:5] == runs[2:5]
    with pytest.raises(IndexError):
        space[len(runs)]
    sample = space.sample()
    assert len(sample) == 1 + 1 + 2 + 3  # each axis varied alone
    for axis in scenario.axes:  # every value of every axis is in the sample the checks use
        assert {run.labels[axis.name] for run in sample} == set(axis.labels)


_PREPARE = """
import resource, sys
from orchestrator.sweep.pipeline import prepare
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
prepared = prepare(sys.argv[1])
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
last = prepared.runs[-1]
print(type(prepared.runs).__name__, len(prepared.runs), (after - before) * 1024, last.run_id)
"""


@pytest.mark.slow
def test_a_ten_million_run_sweep_is_prepared_without_materializing_its_runs(folder):
    """A list of 10⁷ runs would take 80 MB for its pointers alone (and ~10⁷ configurations of
    hundreds of bytes each behind them); preparing must grow the memory by less than that."""
    done = subprocess.run([sys.executable, "-c", _PREPARE, str(folder / "huge.toml")], capture_output=True,
                          text=True, timeout=600, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    kind, count, growth, last = done.stdout.split()
    assert kind == "RunSpace" and int(count) == 2 * GAINS * BS
    assert last.startswith("sat0.1__g=3200__b=")
    assert int(growth) < 8 * 2 * GAINS * BS, f"prepare grew the memory by {int(growth) / 1e6:.0f} MB"


def _seconds_to_first_stored_run(scenario: Path, out: Path) -> float:
    started = time.monotonic()
    process = subprocess.Popen([sys.executable, "-m", "orchestrator", "sweep", str(scenario), "--out", str(out),
                                "-j", "1", "--no-plots"], cwd=ROOT, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        while not list((out / "store").glob("*.h5")):
            assert process.poll() is None or list((out / "store").glob("*.h5")), "the sweep ended with no run stored"
            assert time.monotonic() - started < 600, "no run stored within 600 s"
            time.sleep(0.02)
        return time.monotonic() - started
    finally:
        import os
        import signal

        try:
            os.killpg(process.pid, signal.SIGKILL)  # this sweep's own process group only
        except ProcessLookupError:
            pass
        process.wait()


@pytest.mark.slow
def test_the_first_run_of_a_ten_million_run_sweep_starts_about_as_soon_as_a_small_sweep_s(folder, tmp_path):
    """Both commands start the same interpreter, import the same modules and load the same FMUs;
    the huge sweep only reads a longer scenario and checks a sample of 1 + 3199 + 1599 + 1 runs
    against the model descriptions. Expanding 10⁷ runs up-front took minutes; the bound allows
    three times the small sweep's latency plus 15 s."""
    small = _seconds_to_first_stored_run(folder / "small.toml", tmp_path / "small")
    huge = _seconds_to_first_stored_run(folder / "huge.toml", tmp_path / "huge")
    assert huge < 3 * small + 15, f"first run after {huge:.1f} s (a 2-run sweep: {small:.1f} s)"


def test_a_lazy_monte_carlo_axis_draws_the_same_robots_as_the_eager_one(monkeypatch):
    import orchestrator.scenario.sweep_axes as scenario_module
    from plant_fmu.variants import monte_carlo_variants

    text = (ROOT / "scenarios" / "paper.toml").read_text(encoding="utf-8").replace(
        'plant = "all"', 'plant = ["nominal", "monte_carlo:5:7"]')
    eager = expand_runs(parse_scenario(text, ROOT / "scenarios" / "paper.toml"))
    monkeypatch.setattr(scenario_module, "LAZY_MONTE_CARLO_FROM", 3)
    scenario = parse_scenario(text, ROOT / "scenarios" / "paper.toml")
    plant_axis = next(axis for axis in scenario.axes if axis.name == "plant")
    assert not isinstance(plant_axis.values, tuple)  # drawn on demand
    assert list(RunSpace(scenario)) == eager == expand_runs(scenario)
    drawn = dict(monte_carlo_variants(5, 7))
    assert [plant_axis.values[i] for i in (5, 2, 3)] == [drawn["mc0005"], drawn["mc0002"], drawn["mc0003"]]  # back and forth
    assert list(plant_axis.labels) == ["nominal", "mc0001", "mc0002", "mc0003", "mc0004", "mc0005"]


@pytest.mark.slow
def test_a_ten_million_robot_monte_carlo_sweep_is_prepared_at_once(tmp_path):
    """plant = "monte_carlo:10000000:1" (x 2 controllers x 3 saturations x 2 references): the
    robots are drawn as the sweep reaches them; preparing grows the memory by less than the
    pointers of a list of the runs (8 bytes each) and draws only the robots the checks use."""
    text = (ROOT / "scenarios" / "paper.toml").read_text(encoding="utf-8").replace(
        'plant = "all"', 'plant = "monte_carlo:10000000:1"').replace(
        'controller = ["PID", "Hinf", "MuFull", "MuReduced", "MuPaper"]', 'controller = ["PID", "Hinf"]')
    path = ROOT / "scenarios" / "paper.toml"
    script = _PREPARE.replace("prepare(sys.argv[1])", "prepare(sys.argv[1], sys.argv[2])").replace(
        "last = prepared.runs[-1]", "last = prepared.runs[12]")
    (tmp_path / "mc.toml").write_text(text, encoding="utf-8")
    done = subprocess.run([sys.executable, "-c", script, str(tmp_path / "mc.toml"), str(ROOT / "fmus")],
                          capture_output=True, text=True, timeout=600, cwd=path.parent)
    assert done.returncode == 0, done.stderr
    kind, count, growth, run_id = done.stdout.split()
    n = 2 * 10_000_000 * 3 * 2
    assert kind == "RunSpace" and int(count) == n
    assert run_id == "PID__mc00000003__satnone__step_phi"  # 6 runs a robot (the last axes vary fastest)
    assert int(growth) < 8 * n, f"prepare grew the memory by {int(growth) / 1e6:.0f} MB"
