"""Runs that share their start, simulated once (orchestrator.cosim.checkpoint, orchestrator.sweep.grouping).

The claim is exactness: a run started from another run's saved state at t_k gives bit-identical
signals and metrics to the same run simulated from t_0 (the same FMI calls with the same numbers from
t_k on; no tolerance: any difference in the restored state would show up). Checked on a from-rest
selection of scenarios/paper_settled.toml with the C kernel in a worker process, with the Python loop,
with Gauss-Seidel and with the pythonfmu flavour; and on bad input: a state an FMU refuses, a state that
cannot be saved, an FMU that does not offer FMU state.
"""
from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

import numpy as np
import pytest

from orchestrator.cosim import checkpoint
from orchestrator.cosim.config import ReferenceConfig
from orchestrator.cosim.master import run_safely
from orchestrator.results.metrics import compute_metrics
from orchestrator.sweep.executors import InProcessExecutor, LocalExecutor
from orchestrator.sweep.grouping import REUSE_ENV, GroupingExecutor, _expand, group_runs
from orchestrator.sweep.pipeline import prepare

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "scenarios" / "paper_settled.toml"

pytestmark = pytest.mark.skipif(not (ROOT / "fmus" / "DiamondRobot.fmu").is_file(), reason="FMUs not built")


@pytest.fixture(scope="module")
def settled():
    return prepare(SCENARIO)


def _select(prepared, controllers=("PID", "MuReduced"), plants=("nominal", "pert07"), saturations=None):
    return [r for r in prepared.runs if r.labels["controller"] in controllers and r.labels["plant"] in plants
            and (saturations is None or r.labels["saturation"] in saturations)]


def _bits(array: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(array, dtype=np.float64).view(np.uint64)


def _assert_identical(plain, reused) -> None:
    """Every recorded signal (and the time axis) bit for bit, run by run, in the same order."""
    assert [r.run_id for r in plain] == [r.run_id for r in reused]
    for a, b in zip(plain, reused, strict=True):
        assert a.status == b.status == "ok", (a.error, b.error)
        assert np.array_equal(_bits(a.time), _bits(b.time))
        assert a.signals.keys() == b.signals.keys() and a.units == b.units
        for name in a.signals:
            assert np.array_equal(_bits(a.signals[name]), _bits(b.signals[name])), (a.run_id, name)


def test_grouping_of_the_settled_sweep(settled):
    """step_phi and step_gamma of each controller, robot and saturation share t_0 ... t_1499 (the step
    is at t_1500 = 1.5 s, where the two tables first differ); nothing else is equal."""
    tasks, why = group_runs(list(settled.runs), jobs=2)
    assert why is None and len(tasks) == len(settled.runs) // 2
    for task in tasks:
        assert isinstance(task, checkpoint.RunGroup) and task.split == 1500
        assert {c.labels["reference"] for c in task.configs} == {"step_phi", "step_gamma"}
        assert len({tuple(sorted((k, v) for k, v in c.labels.items() if k != "reference"))
                    for c in task.configs}) == 1


def test_sweep_with_reuse_is_bit_identical_in_a_worker(settled):
    """The C kernel in a worker process (RunGroup and GroupResult pickled both ways); the metrics too."""
    runs = _select(settled)
    plain = InProcessExecutor().run(runs)
    grouped = GroupingExecutor(LocalExecutor(jobs=1))
    reused = grouped.run(runs)
    assert grouped.note is None
    _assert_identical(plain, reused)
    assert compute_metrics(plain, runs).to_csv_text() == compute_metrics(reused, runs).to_csv_text()
    followers = [r for r in reused if r.start.startswith("from the state of run")]
    assert len(followers) == len(runs) // 2 and all(r.loop == "C kernel" for r in reused)


def test_python_loop_and_gauss_seidel_are_bit_identical(settled, monkeypatch):
    runs = _select(settled, controllers=("MuPaper",), plants=("pert03",), saturations=("1.5",))
    assert len(runs) == 2
    gauss_seidel = [dataclasses.replace(r, algorithm="gauss-seidel") for r in runs]
    _assert_identical([run_safely(r) for r in gauss_seidel], checkpoint.run_group(gauss_seidel, 1500))
    monkeypatch.setenv("EYECOSIM_KERNEL", "python")
    reused = checkpoint.run_group(runs, 1500)
    assert all(r.loop.startswith("Python") for r in reused) and "from the state" in reused[1].start
    _assert_identical([run_safely(r) for r in runs], reused)


def test_pythonfmu_flavour_is_bit_identical(settled):
    runs = _select(settled, controllers=("PID",), plants=("nominal",), saturations=("none",))
    python_dir = ROOT / "fmus" / "python"
    flavour = [dataclasses.replace(r, stop_time=1.8,  # the settling and 0.3 s of the step: fast enough
                                   fmus=tuple(dataclasses.replace(f, path=str(python_dir / Path(f.path).name))
                                              for f in r.fmus)) for r in runs]
    assert all(Path(f.path).is_file() for r in flavour for f in r.fmus)
    reused = checkpoint.run_group(flavour, 1500)
    assert "from the state" in reused[1].start
    _assert_identical([run_safely(r) for r in flavour], reused)


def _corrupt(saved: checkpoint.Checkpoint) -> checkpoint.Checkpoint:
    name, guid, blob = saved.states[-1]
    flipped = bytes(blob[:-9]) + bytes([blob[-9] ^ 0xFF]) + bytes(blob[-8:])
    return dataclasses.replace(saved, states=(*saved.states[:-1], (name, guid, flipped)))


def test_a_refused_state_means_a_run_from_t0(settled, monkeypatch, caplog):
    """A corrupted blob (the native FMU's checksum refuses it): the follower runs from t_0, said once."""
    runs = _select(settled, controllers=("Hinf",), plants=("pert11",), saturations=("2.5",))
    save = checkpoint.save_checkpoint
    monkeypatch.setattr(checkpoint, "save_checkpoint", lambda run, k: _corrupt(save(run, k)))
    with caplog.at_level(logging.WARNING, logger="orchestrator.cosim.checkpoint"):
        reused = checkpoint.run_group(runs, 1500)
    assert "simulated from t = 0 (the saved state did not restore" in reused[1].start
    assert "fmi2DeSerializeFMUstate" in reused[1].start
    assert len([r for r in caplog.records if "did not restore" in r.getMessage()]) == 1
    _assert_identical([run_safely(r) for r in runs], reused)


def test_a_checkpoint_that_does_not_fit_is_refused(settled):
    runs = _select(settled, controllers=("PID",), plants=("nominal",), saturations=("none",))
    saved = []
    run_safely(runs[0], save_at=(10, lambda run: saved.append(checkpoint.save_checkpoint(run, 10))))
    [good] = saved
    bad_cases = {
        "instances": dataclasses.replace(good, states=good.states[::-1]),
        "value layout": dataclasses.replace(good, values=good.values[:-1]),
        "outside the run": dataclasses.replace(good, k=10 ** 6),
    }
    for words, bad in bad_cases.items():
        problems = []

        def restore(run, bad=bad, problems=problems):
            try:
                return checkpoint.restore_checkpoint(run, bad)
            except checkpoint.CheckpointError as exc:
                problems.append(str(exc))
                raise

        assert run_safely(runs[1], resume=restore).status == "failed"
        assert words in problems[0], (words, problems)


def test_a_state_that_cannot_be_saved_lets_the_others_run_from_t0(settled, monkeypatch):
    runs = _select(settled, controllers=("MuFull",), plants=("nominal",), saturations=("none",))

    def refuse(run, k):
        raise checkpoint.CheckpointError("FMU instance 'plant': fmi2GetFMUstate returned fmi2Error")

    monkeypatch.setattr(checkpoint, "save_checkpoint", refuse)
    reused = checkpoint.run_group(runs, 1500)
    assert "simulated from t = 0 (FMU instance 'plant': fmi2GetFMUstate" in reused[1].start
    _assert_identical([run_safely(r) for r in runs], reused)


def test_no_group_without_fmu_state_or_with_jacobi(settled, tmp_path, monkeypatch):
    from toy_fmus import rewrite_archive

    runs = _select(settled, controllers=("PID",), plants=("nominal",), saturations=("none",))
    robot = Path(next(f.path for f in runs[0].fmus if f.name == "plant"))

    def no_state(name, data):
        if name == "modelDescription.xml":
            data = data.replace(b'canGetAndSetFMUstate="true"', b'canGetAndSetFMUstate="false"')
        return name, data

    third_party = rewrite_archive(robot, tmp_path / robot.name, no_state)
    assert "canGetAndSetFMUstate" in checkpoint.state_problem(str(third_party))
    assert checkpoint.state_problem(str(robot)) is None
    foreign = [dataclasses.replace(r, fmus=tuple(dataclasses.replace(f, path=str(third_party)) if f.name == "plant"
                                                 else f for f in r.fmus)) for r in runs]
    tasks, why = group_runs(foreign)
    assert tasks == foreign and "canGetAndSetFMUstate false" in why
    tasks, why = group_runs([dataclasses.replace(r, algorithm="jacobi") for r in runs])
    assert len(tasks) == 2 and "jacobi" in why
    monkeypatch.setenv(REUSE_ENV, "off")
    assert group_runs(runs) == (runs, f"{REUSE_ENV}=off")


def test_an_executor_of_single_runs_gets_single_runs(settled):
    """Dask's executor rewrites each RunConfig's FMU paths: it is handed the runs as they are."""
    runs = _select(settled, controllers=("PID",), plants=("nominal",), saturations=("none",))

    class SingleRuns:
        def run(self, configs, progress=None):
            assert all(type(c).__name__ == "RunConfig" for c in configs)
            return InProcessExecutor().run(configs, progress)

    grouped = GroupingExecutor(SingleRuns())
    assert [r.status for r in grouped.run(runs)] == ["ok", "ok"] and "single runs" in grouped.note


def test_split_is_the_first_differing_reference_value(settled):
    """A step at 3.0 s against one at 1.5 s splits at 1.5 s; one at 0.3 s (6.7 % of the 4.5 s run, below
    MIN_SHARED_FRACTION) joins no group; -0.0 against 0.0 differs (bits, not ==)."""
    [base, _] = _select(settled, controllers=("PID",), plants=("nominal",), saturations=("none",))

    def with_step(run_id, time, value=0.0):
        refs = (ReferenceConfig(("controller", "r1"), "step", {"amplitude": 0.1, "time": time}),
                ReferenceConfig(("controller", "r2"), "constant", {"value": value}))
        return dataclasses.replace(base, run_id=run_id, references=refs)

    tasks, _ = group_runs([with_step("a", 1.5), with_step("b", 3.0), with_step("c", 0.3)])
    assert [(t.split, [c.run_id for c in t.configs]) for t in tasks if isinstance(t, checkpoint.RunGroup)] == \
        [(1500, ["a", "b"])]
    tasks, why = group_runs([with_step("a", 1.5, 0.0), with_step("b", 1.5, -0.0)])
    assert len(tasks) == 2 and why == "no two runs share their start"


def test_a_lost_task_is_a_failure_of_each_of_its_runs(settled):
    runs = _select(settled, controllers=("PID",), plants=("nominal",), saturations=("none",))
    group = checkpoint.RunGroup(tuple(runs), 1500)
    from orchestrator.cosim.config import RunResult

    lost = RunResult(run_id=group.run_id, labels={}, status="failed", error="the worker process was killed by SIGKILL")
    expanded = _expand(group, lost)
    assert [r.run_id for r in expanded] == [r.run_id for r in runs]
    assert all(r.status == "failed" and "SIGKILL" in r.error and group.run_id in r.error for r in expanded)


def test_a_recording_interval_that_does_not_divide_the_split(settled):
    """Every 7th point recorded (1500 = 7 * 214 + 2): the rows saved and restored are those written so far."""
    runs = [dataclasses.replace(r, output_interval=7, stop_time=2.1)
            for r in _select(settled, controllers=("MuReduced",), plants=("pert15",), saturations=("1.5",))]
    reused = checkpoint.run_group(runs, 1500)
    assert "from the state" in reused[1].start
    _assert_identical([run_safely(r) for r in runs], reused)


def test_run_sweep_groups_and_writes_the_same_metrics(tmp_path, monkeypatch):
    """Through `run_sweep` (the run store's ResumingExecutor around the grouping): the runs share their
    start, and metrics.csv is byte-identical to the sweep without reuse."""
    from orchestrator.sweep.run import SweepOptions, run_sweep

    def pick(runs):
        return _select(type("P", (), {"runs": runs}), controllers=("Hinf",), plants=("nominal", "pert02"))

    def sweep(out):
        return run_sweep(SweepOptions(scenario=SCENARIO, out=tmp_path / out, select=pick,
                                      executor=InProcessExecutor(), aggregate=False))

    reused = sweep("reused")
    monkeypatch.setenv(REUSE_ENV, "off")
    plain = sweep("plain")
    assert reused.status == plain.status == "ok"
    starts = [r.start for r in reused.sweep.results]
    assert sum(start.startswith("from the state of run") for start in starts) == len(starts) // 2 == 6
    assert not any(r.start for r in plain.sweep.results)
    assert [r.loop for r in reused.sweep.results] == [r.loop for r in plain.sweep.results]
    assert (tmp_path / "reused" / "metrics.csv").read_bytes() == (tmp_path / "plain" / "metrics.csv").read_bytes()
