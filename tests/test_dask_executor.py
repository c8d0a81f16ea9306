"""The Dask executor (orchestrator.sweep.dask_executor) on a LocalCluster: bit-identical to the local
executor, with or without shipping the FMU bytes, through `eyecosim sweep --scheduler` too."""
from __future__ import annotations

import io
import json

import h5py
import pytest
from dask_cluster import local_cluster
from toy_fmus import (
    build_toy_controller,
    build_toy_gain,
    build_toy_plant,
    build_toy_robot,
    isolated_fmu_cache,
    toy_loop_scenario,
)

from orchestrator.cli.main import main
from orchestrator.cosim.config import Connection, FmuInstance, RunConfig, SaturationConfig
from orchestrator.sweep.executors import LocalExecutor, Progress

pytestmark = pytest.mark.interop

_fmu_cache = pytest.fixture(scope="module", autouse=True)(isolated_fmu_cache)
client = pytest.fixture(scope="module")(local_cluster)


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("dask-fmus")
    return str(build_toy_plant(out, "D")), str(build_toy_gain(out, "D"))


def loops(fmus) -> list[RunConfig]:
    """Six saturated loops with different gains (the runs differ, so an identity check can fail)."""
    plant, gain = fmus
    return [RunConfig(
        run_id=f"g{i}", labels={"gain": str(g)},
        fmus=(FmuInstance("ctrl", gain, {"g": g, "r": 1.0}), FmuInstance("plant", plant, {"a": 0.9, "b": 0.2, "x0": 0.1 * i})),
        connections=(Connection(("plant", "y"), ("ctrl", "y")),
                     Connection(("ctrl", "u"), ("plant", "u"), SaturationConfig(-0.15, 0.15, 3.0))),
        references=(), start_time=0.0, stop_time=0.5, step_size=0.005, order=("ctrl", "plant"))
        for i, g in enumerate((0.1, 0.3, 0.5, 0.7, 0.9, 1.1))]


def _identical(a, b) -> None:
    assert [r.run_id for r in a] == [r.run_id for r in b]
    for x, y in zip(a, b, strict=False):
        assert (x.status, x.error, x.units) == (y.status, y.error, y.units)
        assert x.time.tobytes() == y.time.tobytes() and list(x.signals) == list(y.signals)
        for name in x.signals:
            assert x.signals[name].tobytes() == y.signals[name].tobytes(), (x.run_id, name)


@pytest.mark.parametrize("ship_fmus", [True, False])
def test_dask_results_are_bit_identical_to_the_local_executor(fmus, client, ship_fmus):
    from orchestrator.sweep.dask_executor import DaskExecutor

    configs = loops(fmus)
    local = LocalExecutor(jobs=2).run(configs)
    stream = io.StringIO()
    progress = Progress(len(configs), stream=stream, interactive=False)
    executor = DaskExecutor(client, ship_fmus=ship_fmus)
    remote = executor.run(configs, progress)
    _identical(local, remote)
    assert local[0].signals["plant.y"].tobytes() != local[1].signals["plant.y"].tobytes()
    assert stream.getvalue().splitlines()[-1].startswith("runs 6/6 done, 0 failed, ")
    assert executor.jobs == 2  # 2 workers x 1 thread


def test_dask_keeps_a_bounded_number_of_runs_in_flight(fmus, client, monkeypatch):
    """IN_FLIGHT_PER_THREAD per cluster thread are submitted, the next one as a result returns; configs
    are drawn one at a time (a lazy sweep is never expanded)."""
    from orchestrator.sweep import dask_executor

    monkeypatch.setattr(dask_executor, "IN_FLIGHT_PER_THREAD", 1)  # 2 threads: at most 2 runs in flight
    configs = loops(fmus) * 2
    configs = [RunConfig(**{**c.__dict__, "run_id": f"{c.run_id}-{i}"}) for i, c in enumerate(configs)]
    drawn, finished, most = [], [], [0]

    class Lazy:
        def __len__(self):
            return len(configs)

        def __iter__(self):
            for config in configs:
                drawn.append(config.run_id)
                most[0] = max(most[0], len(drawn) - len(finished))
                yield config

    class Counting(Progress):
        def update(self, result):
            finished.append(result.run_id)
            super().update(result)

    results = dask_executor.DaskExecutor(client).run(Lazy(), Counting(len(configs), stream=io.StringIO()))
    assert [r.run_id for r in results] == [c.run_id for c in configs] and all(r.status == "ok" for r in results)
    assert most[0] <= 3  # the 2 in flight, plus the one drawn as a result comes back
    _identical(results[:6], LocalExecutor(jobs=2).run(configs[:6]))


def test_a_shipped_fmu_is_checked_against_its_sha256(tmp_path):
    from orchestrator.sweep.dask_executor import DaskExecutorError, shipped_fmu_path

    data = b"not really an FMU"
    import hashlib

    digest = hashlib.sha256(data).hexdigest()
    path = shipped_fmu_path(digest, "X.fmu", data, root=tmp_path)
    assert path.read_bytes() == data and path.parent.name == digest
    with pytest.raises(DaskExecutorError, match=r"shipped FMU 'X.fmu': SHA-256 [0-9a-f]{64}; expected 0{64}"):
        shipped_fmu_path("0" * 64, "X.fmu", data, root=tmp_path)


def test_an_unreachable_scheduler_is_named_by_the_sweep_command(tmp_path, capsys):
    import dask
    import distributed  # noqa: F401 - its config first: leaving dask.config.set would drop what it adds meanwhile

    build_toy_robot(tmp_path, "DS")
    build_toy_controller(tmp_path, "DS")
    scenario = tmp_path / "toy.toml"
    scenario.write_text(SCENARIO)
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        status = main(["sweep", str(scenario), "--out", str(tmp_path / "out"), "--scheduler", "tcp://127.0.0.1:9"])
    assert status == 2
    assert "eyecosim sweep: dask executor: cannot connect to the scheduler 'tcp://127.0.0.1:9'" in capsys.readouterr().err
    assert not (tmp_path / "out" / "metrics.csv").exists()


def test_an_unreachable_scheduler_is_named():
    from orchestrator.sweep.dask_executor import DaskExecutor, DaskExecutorError

    configs = [RunConfig(run_id="x", fmus=(), connections=(), references=(), start_time=0.0,
                         stop_time=0.1, step_size=0.1)]
    with pytest.raises(DaskExecutorError, match=r"cannot connect to the scheduler 'tcp://127.0.0.1:9'"):
        DaskExecutor("tcp://127.0.0.1:9", connect_timeout_s=1.0).run(configs)


SCENARIO = toy_loop_scenario("DS", stop_time=0.3, step_size=0.01, gains=(1.0, 3.0))


def test_eyecosim_sweep_with_scheduler_writes_the_same_files_as_the_local_pool(tmp_path, client, capsys):
    build_toy_robot(tmp_path, "DS")
    build_toy_controller(tmp_path, "DS")
    scenario = tmp_path / "toy.toml"
    scenario.write_text(SCENARIO)
    address = client.scheduler.address
    assert main(["sweep", str(scenario), "--out", str(tmp_path / "local"), "-j", "2", "--no-plots", "--csv"]) == 0
    assert main(["sweep", str(scenario), "--out", str(tmp_path / "dask"), "--scheduler", address, "--no-plots", "--csv"]) == 0
    assert "4 ok, 0 failed" in capsys.readouterr().err
    assert (tmp_path / "local/metrics.csv").read_bytes() == (tmp_path / "dask/metrics.csv").read_bytes()
    assert not (tmp_path / "dask/aggregate.csv").exists()  # one plant: nothing to aggregate over
    assert json.loads((tmp_path / "dask/manifest.json").read_text())["jobs"] == 2  # the cluster's threads
    local_csvs = sorted(p.name for p in (tmp_path / "local/runs").glob("*.csv"))
    assert len(local_csvs) == 4
    for name in local_csvs:
        assert (tmp_path / "local/runs" / name).read_bytes() == (tmp_path / "dask/runs" / name).read_bytes()
    with h5py.File(tmp_path / "local/results.h5") as a, h5py.File(tmp_path / "dask/results.h5") as b:
        assert sorted(a["runs"]) == sorted(b["runs"])
        for run in a["runs"]:
            for name in a["runs"][run]:
                assert a["runs"][run][name][()].tobytes() == b["runs"][run][name][()].tobytes()
