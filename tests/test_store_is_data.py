"""The run store is data, never code (issue 20 item 1): a hostile pickle planted in ``OUT/store/``
(under the old ``.pkl`` name or the new ``.h5`` one), a truncated entry and a foreign HDF5 file are
missing entries: nothing in them runs, their runs run again, and they are named once."""
from __future__ import annotations

import io
import os
import pickle

import h5py
import numpy as np

from orchestrator.cosim.config import FmuInstance, RunConfig, RunResult
from orchestrator.sweep.resume import ResumingExecutor, RunStore

HASHES = {"A.fmu": "a" * 64}


def _config(run_id: str, gain: float) -> RunConfig:
    return RunConfig(run_id=run_id, fmus=(FmuInstance("controller", "A.fmu", {"g": gain}),), connections=(),
                     references=(), start_time=0.0, stop_time=1.0, step_size=0.1)


class _Counting:
    """An executor that records what it was asked to run and returns marked results."""

    def __init__(self):
        self.asked: list[str] = []

    def run(self, configs, progress=None):
        self.asked.extend(c.run_id for c in configs)
        results = [RunResult(run_id=c.run_id, labels={"g": "x ≤ y"}, status="ok", time=np.array([0.0, 0.1]),
                             signals={"x.y": np.array([1.0, float(c.fmus[0].parameters["g"])])},
                             units={"x.y": "rad"}) for c in configs]
        for result in results:
            if progress is not None:
                progress.update(result)
        return results


class _Hostile:
    """Unpickled, this would create the folder ``marker``: proof that something ran."""

    def __init__(self, marker: str):
        self.marker = marker

    def __reduce__(self):
        return os.mkdir, (self.marker,)


def test_hostile_truncated_and_foreign_entries_are_missing_entries_and_nothing_runs(tmp_path):
    configs = [_config(f"r{i}", float(i)) for i in range(5)]
    store = RunStore(tmp_path / "store", HASHES)
    ResumingExecutor(_Counting(), store).run(configs)
    assert all(store.load(c) is not None for c in configs)  # every run stored, as data
    marker = tmp_path / "code-ran"
    payload = pickle.dumps(_Hostile(str(marker)))
    folder = tmp_path / "store"
    entry = [store.path(c) for c in configs]
    entry[0].write_bytes(payload)  # a pickle under the entry's own name
    (folder / "r1.pkl").write_bytes(payload)  # the old format's name (what eaa7583 unpickled)
    good = entry[2].read_bytes()
    entry[2].write_bytes(good[: len(good) // 2])  # truncated
    with h5py.File(entry[3], "w") as foreign:  # valid HDF5, not a run file
        foreign.attrs["store_format"] = np.arange(3)
        foreign["time"] = np.zeros(2)
    stream = io.StringIO()
    again = _Counting()
    results = ResumingExecutor(again, RunStore(folder, HASHES), stream=stream).run(configs)
    assert not marker.exists()  # nothing was unpickled or executed
    assert again.asked == ["r0", "r2", "r3"]  # the unusable entries' runs ran again; r1, r4 were resumed
    assert [r.run_id for r in results] == [c.run_id for c in configs]
    assert [float(r.signals["x.y"][1]) for r in results] == [0.0, 1.0, 2.0, 3.0, 4.0]
    said = stream.getvalue()
    assert said.count("damaged or foreign") == 1  # named once, in one line
    for name in (entry[0].name, "r1.pkl", entry[2].name, entry[3].name):
        assert said.count(name) == 1, said
    assert "resumed 2 of 5 run(s)" in said
    assert not marker.exists()


def test_a_stored_entry_reads_back_bit_for_bit_with_its_text(tmp_path):
    store = RunStore(tmp_path / "store", HASHES)
    config = _config("r", 0.1)
    time = np.linspace(0.0, 1.0, 1001)
    result = RunResult(run_id="r", labels={"plant": "nominal ≤ ∞"}, status="ok", time=time,
                       signals={"b.y": np.sin(time) * 1e-300, "a.y": np.array([np.nan, np.inf, -0.0] * 333 + [1.0, 2.0])},
                       units={"b.y": "N·m", "a.y": ""}, wall_time_s=0.5, fmu_time_s=0.25)
    store.save(config, result)
    back = store.load(config)
    assert list(back.signals) == ["b.y", "a.y"]  # the recording order, not HDF5's alphabetical one
    for name in result.signals:
        assert back.signals[name].tobytes() == result.signals[name].tobytes()
    assert back.time.tobytes() == time.tobytes()
    assert back.units == result.units and dict(back.labels) == dict(result.labels)
    assert (back.wall_time_s, back.fmu_time_s) == (0.5, 0.25)
