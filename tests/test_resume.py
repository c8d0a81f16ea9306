"""Resumable sweeps (orchestrator.sweep.resume): `eyecosim sweep` killed (SIGKILL) or interrupted
(SIGINT) mid-way keeps its finished runs; rerunning it skips them and writes the same files as an
uninterrupted sweep (timing fields aside). Stale entries (another configuration) are not reused."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import scipy.io
from toy_fmus import build_toy_controller, build_toy_robot, isolated_fmu_cache, sigint_as_ctrl_c, toy_loop_scenario

from orchestrator.cosim.config import FmuInstance, RunConfig, RunResult
from orchestrator.sweep.resume import ResumingExecutor, RunStore, RunStoreError, run_key

_fmu_cache = pytest.fixture(scope="module", autouse=True)(isolated_fmu_cache)

ROOT = Path(__file__).resolve().parent.parent
TIMING = {"wall_time_s", "fmu_time_s"}

# 24 runs of ~0.25 s: when the second run is stored, ~5 s of runs are left, so the signal lands in
# the middle of the sweep even on a loaded machine (with 8 runs a CI worker saw the sweep finish first)
GAINS = tuple(float(g) for g in range(1, 13))
SCENARIO = toy_loop_scenario("RS", stop_time=20.0, step_size=0.001, gains=GAINS, output_interval=50)
N_RUNS = 2 * len(GAINS)  # x the two saturation levels


@pytest.fixture(scope="module")
def scenario(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("resume")
    build_toy_robot(folder, "RS")
    build_toy_controller(folder, "RS")
    path = folder / "toy.toml"
    path.write_text(SCENARIO)
    return path


def _command(scenario: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "orchestrator", "sweep", str(scenario), "--out", str(out), "-j", "1", "--no-plots", "--csv", "--mat"]


def _sweep(scenario: Path, out: Path) -> subprocess.CompletedProcess:
    return subprocess.run(_command(scenario, out), capture_output=True, text=True, timeout=120, cwd=ROOT)


@pytest.fixture(scope="module")
def uninterrupted(scenario) -> Path:
    out = scenario.parent / "uninterrupted"
    done = _sweep(scenario, out)
    assert done.returncode == 0, done.stderr
    assert "resumed" not in done.stderr
    return out


def _live_group_members(group: int) -> list[int]:
    """Processes of a process group that are still running (not zombies), from /proc."""
    members = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == group and fields[0] != "Z":
            members.append(int(stat.parent.name))
    return members


def _stop_midway(scenario: Path, out: Path, how: signal.Signals, log: Path) -> subprocess.Popen:
    """Start the sweep, wait until 2 runs are stored, send ``how``; return the stopped process.

    The sweep runs in its own session; afterwards whatever is left of that process group (a
    worker orphaned by SIGKILL of its parent, blocked on its pipe) is killed.
    """
    with open(log, "w") as stream:
        process = subprocess.Popen(_command(scenario, out), cwd=ROOT, stdout=stream, stderr=stream,
                                   text=True, start_new_session=True, preexec_fn=sigint_as_ctrl_c)
    deadline = time.monotonic() + 90
    try:
        while len(list((out / "store").glob("*.h5"))) < 2:
            assert process.poll() is None, f"the sweep ended before it could be stopped: {log.read_text()}"
            assert time.monotonic() < deadline, "no run was stored within 90 s"
            time.sleep(0.01)
        process.send_signal(how)
        process.wait(timeout=60)
        deadline = time.monotonic() + 10
        while _live_group_members(process.pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        process.survivors = _live_group_members(process.pid)
    finally:
        try:
            os.killpg(process.pid, signal.SIGKILL)  # our sweep's own process group only
        except ProcessLookupError:
            pass
        process.wait()
    return process


def _h5(path: Path) -> dict:
    content = {}
    with h5py.File(path) as h5:
        content["attrs"] = dict(h5.attrs)
        for run in h5["runs"]:
            group = h5["runs"][run]
            content[run] = {k: v for k, v in group.attrs.items() if k not in TIMING}
            content[run]["data"] = {name: (group[name][()].tobytes(), dict(group[name].attrs)) for name in group}
    return content


def _mat(path: Path) -> dict:
    data = scipy.io.loadmat(path, simplify_cells=True)
    out = {}
    for key, value in data.items():
        if key.startswith("__"):
            continue
        if isinstance(value, dict):
            value = {k: v for k, v in value.items() if k not in TIMING}
        out[key] = repr(value) if not isinstance(value, dict) else {
            k: (v.tobytes() if isinstance(v, np.ndarray) and v.dtype != object else repr(v)) for k, v in value.items()}
    return out


def _manifest(path: Path) -> dict:
    manifest = json.loads(path.read_text())
    for key in ("created", "wall_time_s", "fmu_time_s", "master_time_s", "git"):  # git: others commit meanwhile
        manifest.pop(key, None)
    for run in manifest["runs"]:
        for key in TIMING:
            run.pop(key)
    return manifest


def _same_outputs(a: Path, b: Path) -> None:
    assert (a / "metrics.csv").read_bytes() == (b / "metrics.csv").read_bytes()
    names = sorted(p.name for p in (a / "runs").glob("*.csv"))
    assert len(names) == N_RUNS and names == sorted(p.name for p in (b / "runs").glob("*.csv"))
    for name in names:
        assert (a / "runs" / name).read_bytes() == (b / "runs" / name).read_bytes(), name
    assert _h5(a / "results.h5") == _h5(b / "results.h5")
    assert _mat(a / "results.mat") == _mat(b / "results.mat")
    assert _manifest(a / "manifest.json") == _manifest(b / "manifest.json")


@pytest.mark.slow
@pytest.mark.parametrize("how, exit_code", [(signal.SIGKILL, -signal.SIGKILL), (signal.SIGINT, 130)], ids=["SIGKILL", "SIGINT"])
def test_a_stopped_sweep_resumes_to_the_files_of_an_uninterrupted_one(scenario, uninterrupted, tmp_path, how, exit_code):
    out = tmp_path / "out"
    stopped = _stop_midway(scenario, out, how, tmp_path / "stopped.log")
    assert stopped.returncode == exit_code
    assert stopped.survivors == []  # no worker outlives the sweep, even a SIGKILLed one
    if how == signal.SIGINT:
        assert "interrupted; nothing was written; the finished runs are kept in" in (tmp_path / "stopped.log").read_text()
    stored = len(list((out / "store").glob("*.h5")))
    assert 2 <= stored < N_RUNS
    assert not (out / "metrics.csv").exists()  # nothing was exported by the stopped sweep
    rerun = _sweep(scenario, out)
    assert rerun.returncode == 0, rerun.stderr
    resumed = int(rerun.stderr.split("resumed ")[1].split(" of ")[0])
    assert stored <= resumed < N_RUNS and f"resumed {resumed} of {N_RUNS} run(s)" in rerun.stderr
    assert f"runs {N_RUNS - resumed}/{N_RUNS - resumed} done, 0 failed" in rerun.stderr
    _same_outputs(uninterrupted, out)


def _config(run_id: str, fmu: str, gain: float) -> RunConfig:
    return RunConfig(run_id=run_id, fmus=(FmuInstance("controller", fmu, {"g": gain}),), connections=(),
                     references=(), start_time=0.0, stop_time=1.0, step_size=0.1)


class _Counting:
    """An executor that records what it was asked to run and returns marked results."""

    def __init__(self):
        self.asked: list[str] = []

    def run(self, configs, progress=None):
        self.asked.extend(c.run_id for c in configs)
        results = [RunResult(run_id=c.run_id, labels={}, status="ok", time=np.array([0.0, 0.1]),
                             signals={"x.y": np.array([1.0, float(c.fmus[0].parameters["g"])])}) for c in configs]
        for result in results:
            if progress is not None:
                progress.update(result)
        return results


def test_only_entries_of_the_same_configuration_and_fmu_bytes_are_reused(tmp_path):
    hashes = {"A.fmu": "a" * 64}
    store = RunStore(tmp_path / "store", hashes)
    first = _Counting()
    ResumingExecutor(first, store).run([_config("r1", "A.fmu", 1.0), _config("r2", "A.fmu", 2.0)])
    assert first.asked == ["r1", "r2"] and len(list((tmp_path / "store").glob("*.h5"))) == 2
    again = _Counting()
    results = ResumingExecutor(again, store).run([_config("r1", "A.fmu", 1.0), _config("r2", "A.fmu", 2.5)])
    assert again.asked == ["r2"]  # r2's gain changed: its entry is stale
    assert results[1].signals["x.y"][1] == 2.5
    rebuilt = _Counting()
    ResumingExecutor(rebuilt, RunStore(tmp_path / "store", {"A.fmu": "b" * 64})).run([_config("r1", "A.fmu", 1.0)])
    assert rebuilt.asked == ["r1"]  # same configuration, another FMU archive
    fresh = _Counting()
    ResumingExecutor(fresh, store, reuse=False).run([_config("r1", "A.fmu", 1.0), _config("r2", "A.fmu", 2.5)])
    assert fresh.asked == ["r1", "r2"]  # --fresh: everything runs again ...
    assert store.load(_config("r1", "A.fmu", 1.0)) is not None  # ... and is stored again
    assert run_key(_config("r1", "A.fmu", 1.0), hashes) != run_key(_config("r1", "A.fmu", 1.0 + 2**-52), hashes)


def test_failed_runs_are_not_stored_odd_ids_are_hashed_and_bad_input_is_named(tmp_path):
    store = RunStore(tmp_path / "store", {"A.fmu": "a" * 64})
    assert store.save(_config("r1", "A.fmu", 1.0), RunResult(run_id="r1", labels={}, status="failed", error="x")) is None
    assert store.load(_config("r1", "A.fmu", 1.0)) is None
    odd = _config("../a b", "A.fmu", 1.0)  # not a plain file name: stored under a hash of the id
    assert store.path(odd).parent == store.folder and store.path(odd).name.startswith("_")
    ResumingExecutor(_Counting(), store).run([odd])
    assert store.load(odd).run_id == "../a b"
    with pytest.raises(RunStoreError, match=r"result 'r2' given for run 'r1'"):
        store.save(_config("r1", "A.fmu", 1.0), RunResult(run_id="r2", labels={}, status="ok"))
    with pytest.raises(RunStoreError, match=r"FMU 'B.fmu' of instance 'controller' has no SHA-256"):
        run_key(_config("r1", "B.fmu", 1.0), {"A.fmu": "a" * 64})


def test_a_store_that_cannot_be_written_does_not_stop_the_sweep(tmp_path):
    import io

    (tmp_path / "file").write_text("a file where the store's parent folder should be")
    stream = io.StringIO()
    executor = ResumingExecutor(_Counting(), RunStore(tmp_path / "file" / "store", {"A.fmu": "a" * 64}), stream=stream)
    results = executor.run([_config("r1", "A.fmu", 1.0), _config("r2", "A.fmu", 2.0)])
    assert [r.status for r in results] == ["ok", "ok"] and results[1].signals["x.y"][1] == 2.0
    assert f"run store '{tmp_path / 'file' / 'store'}': cannot write" in stream.getvalue()
    assert stream.getvalue().count("cannot write") == 1  # said once, not per run
    with pytest.raises(RunStoreError, match=r"run store '.*file': exists and is not a folder"):
        RunStore(tmp_path / "file", {})


def test_a_huge_sweep_resumes_a_chunk_at_a_time(tmp_path, monkeypatch):
    """Over RESUME_CHUNK runs the store is looked up chunk by chunk: the first runs start after the
    first chunk was looked up, not after every run; results keep the order, stored runs are reused."""
    import orchestrator.sweep.resume as resume

    monkeypatch.setattr(resume, "RESUME_CHUNK", 3)
    store = RunStore(tmp_path / "store", {"A.fmu": "a" * 64})
    ResumingExecutor(_Counting(), store).run([_config("r1", "A.fmu", 1.0), _config("r5", "A.fmu", 5.0)])

    class Lazy:
        """Ten runs built on demand, counting how many were built."""
        built = 0

        def __len__(self):
            return 10

        def __iter__(self):
            for i in range(10):
                Lazy.built += 1
                yield _config(f"r{i}", "A.fmu", float(i))

    class Watching(_Counting):
        def __init__(self):
            super().__init__()
            self.built_at_call = []

        def run(self, configs, progress=None):
            self.built_at_call.append(Lazy.built)
            return super().run(configs, progress)

    inner = Watching()
    results = ResumingExecutor(inner, store, stream=__import__("io").StringIO()).run(Lazy())
    assert [r.run_id for r in results] == [f"r{i}" for i in range(10)]
    assert inner.built_at_call[0] == 3  # the first chunk only
    assert sorted(inner.asked) == sorted(f"r{i}" for i in range(10) if i not in (1, 5))
    assert [float(r.signals["x.y"][1]) for r in results] == [float(i) for i in range(10)]
