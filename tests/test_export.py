"""Export (orchestrator.results.export): CSV / HDF5 / MAT round trips, manifest content, atomic writes."""
from __future__ import annotations

import csv
import hashlib
import json
import re

import h5py
import numpy as np
import pytest
import scipy.io

from orchestrator.cosim.config import Connection, FmuInstance, RunConfig, RunResult
from orchestrator.results import export, mat
from orchestrator.results.export import (
    ExportError,
    atomic_open,
    build_manifest,
    matlab_name,
    write_hdf5,
    write_manifest,
    write_mat,
    write_run_csv,
)


def _result(run_id="Hinf__nominal__sat_0.5", n=7, seed=0):
    rng = np.random.default_rng(seed)  # arbitrary doubles: the round trip must keep every bit
    time = 0.1 + np.arange(n) * 0.01
    return RunResult(
        run_id=run_id, labels={"controller": "Hinf", "plant": "nominal"}, status="ok", time=time,
        signals={"plant.y1": rng.standard_normal(n), "ctrl.u1": rng.standard_normal(n) * 1e-300, "plant.n": rng.standard_normal(n)},
        units={"plant.y1": "rad", "ctrl.u1": "rad", "plant.n": ""}, wall_time_s=0.5, fmu_time_s=0.25,
    )


def _failed(run_id="PID__pert03__sat_none"):
    return RunResult(run_id=run_id, labels={"controller": "PID"}, status="failed",
                     error="run 'x': FmiCallError: boom", wall_time_s=0.1)


def test_csv_round_trip_is_bit_exact_with_units_in_the_header(tmp_path):
    result = _result()
    path = write_run_csv(result, tmp_path / "run.csv")
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == ["time [s]", "plant.y1 [rad]", "ctrl.u1 [rad]", "plant.n"]
    table = np.array([[float(x) for x in row] for row in rows[1:]])
    assert table[:, 0].tobytes() == result.time.tobytes()
    for j, name in enumerate(result.signals, start=1):
        assert table[:, j].tobytes() == result.signals[name].tobytes()


def test_csv_of_a_failed_run_is_refused(tmp_path):
    with pytest.raises(ExportError, match=r"run 'PID__pert03__sat_none': status 'failed'; only successful runs"):
        write_run_csv(_failed(), tmp_path / "x.csv")
    assert list(tmp_path.iterdir()) == []


def test_hdf5_round_trip_groups_attributes_and_units(tmp_path):
    results = [_result(), _result("MuFull__pert01__sat_0.5", seed=1), _failed()]
    config = RunConfig(run_id="Hinf__nominal__sat_0.5", fmus=(FmuInstance("plant", "/x/DiamondRobot.fmu", {"gravity_on": True}),),
                       connections=(Connection(("a", "b"), ("c", "d")),), references=(), start_time=0.0,
                       stop_time=1.0, step_size=0.001)
    path = write_hdf5(results, tmp_path / "sweep.h5", configs=[config], attributes={"scenario": "paper"})
    with h5py.File(path, "r") as h5:
        assert h5.attrs["scenario"] == "paper"
        assert list(h5["runs"]) == sorted(r.run_id for r in results)
        for result in results[:2]:
            group = h5["runs"][result.run_id]
            assert group.attrs["status"] == "ok" and group.attrs["label.controller"] == result.labels["controller"]
            assert json.loads(group.attrs["labels"]) == result.labels
            assert group["time"][()].tobytes() == result.time.tobytes() and group["time"].attrs["unit"] == "s"
            for name, column in result.signals.items():
                assert group[name][()].tobytes() == column.tobytes()
                assert group[name].attrs["unit"] == result.units[name]
        stored = json.loads(h5["runs/Hinf__nominal__sat_0.5"].attrs["config"])
        assert stored["fmus"][0]["parameters"] == {"gravity_on": True} and stored["step_size"] == 0.001
        failed = h5["runs"]["PID__pert03__sat_none"]
        assert failed.attrs["status"] == "failed" and failed.attrs["error"] == "run 'x': FmiCallError: boom"
        assert "time" not in failed


def _high_level_hdf5(results, path, configs):
    """The HDF5 file as h5py's high-level API writes it (the layout `write_hdf5` must keep)."""
    by_id = {c.run_id: c for c in configs}
    with h5py.File(path, "w") as h5:
        h5.attrs["scenario"] = "paper"
        runs = h5.create_group("runs")
        for result in results:
            group = runs.create_group(result.run_id)
            group.attrs["run_id"] = result.run_id
            group.attrs["status"] = result.status
            group.attrs["error"] = result.error or ""
            group.attrs["wall_time_s"] = result.wall_time_s
            group.attrs["fmu_time_s"] = result.fmu_time_s
            group.attrs["labels"] = json.dumps(dict(result.labels), sort_keys=True)
            for axis, label in result.labels.items():
                group.attrs[f"label.{axis}"] = label
            group.attrs["config"] = export.config_json(by_id.get(result.run_id))
            if result.time is not None:
                group.create_dataset("time", data=result.time).attrs["unit"] = "s"
                for name, column in result.signals.items():
                    group.create_dataset(name, data=column).attrs["unit"] = result.units.get(name, "")


def _h5_objects(path):
    """Every object of an HDF5 file: (path, kind, dtype, HDF5 type class/cset/vlen, shape, data, attributes)."""
    found = []

    def attribute_list(obj):
        return [(name, obj.attrs.get_id(name).dtype, obj.attrs.get_id(name).get_type().get_class(),
                 obj.attrs.get_id(name).shape, repr(obj.attrs[name])) for name in sorted(obj.attrs)]

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            plist = obj.id.get_create_plist()
            found.append((name, "dataset", obj.dtype, obj.shape, obj[()].tobytes(), plist.get_layout(),
                          plist.get_obj_track_times(), attribute_list(obj)))
        else:
            found.append((name, "group", attribute_list(obj)))
    with h5py.File(path, "r") as h5:
        found.append(("/", "root", attribute_list(h5)))
        h5.visititems(visit)
        strings = [h5py.check_string_dtype(h5["runs"][g].attrs.get_id("status").dtype) for g in h5["runs"]]
    return found, strings


def test_hdf5_objects_are_those_of_h5py_s_high_level_api(tmp_path):
    results = [_result(), _result("MuFull__pert01__sat_0.5", seed=1), _failed()]
    configs = [RunConfig(run_id="Hinf__nominal__sat_0.5", fmus=(FmuInstance("plant", "/x/D.fmu", {"g": 1.5}),),
                         connections=(), references=(), start_time=0.0, stop_time=1.0, step_size=0.001)]
    write_hdf5(results, tmp_path / "ours.h5", configs=configs, attributes={"scenario": "paper"})
    _high_level_hdf5(results, tmp_path / "reference.h5", configs)
    ours, reference = _h5_objects(tmp_path / "ours.h5"), _h5_objects(tmp_path / "reference.h5")
    assert ours == reference
    assert {s.encoding for s in ours[1]} == {"utf-8"} and {s.length for s in ours[1]} == {None}  # vlen UTF-8


def _text(value):
    """MATLAB stores '' as a 0x0 char array; loadmat gives it back as an empty array."""
    return "" if isinstance(value, np.ndarray) and value.size == 0 else value


def test_mat_round_trip_structs_with_valid_matlab_names(tmp_path):
    results = [_result("Hinf__nominal__sat_0.5"), _result("9lives-run", seed=2), _result("9lives_run", seed=3), _failed()]
    names = write_mat(results, tmp_path / "sweep.mat")
    identifier = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,62}$")
    assert all(identifier.match(n) for n in names.values())
    assert len(set(names.values())) == len(results)  # "9lives-run" and "9lives_run" do not collide
    data = scipy.io.loadmat(tmp_path / "sweep.mat", simplify_cells=True)
    assert list(data["run_names"]) == [names[r.run_id] for r in results]
    for result in results[:3]:
        struct = data[names[result.run_id]]
        assert struct["run_id"] == result.run_id and struct["status"] == "ok"
        assert struct["time"].tobytes() == result.time.tobytes()
        assert list(struct["variables"]) == list(result.signals)
        for field, name in zip(struct["signals"], result.signals, strict=False):
            assert identifier.match(field)
            assert struct["signals"][field].tobytes() == result.signals[name].tobytes()
            assert _text(struct["units"][field]) == result.units[name]
        assert struct["labels"] == result.labels
    assert data[names["PID__pert03__sat_none"]]["error"] == "run 'x': FmiCallError: boom"


def _same(a, b) -> bool:
    """Two loadmat values equal bit for bit (structs field by field, object arrays item by item)."""
    if not isinstance(a, np.ndarray):
        return type(a) is type(b) and a == b
    if a.dtype != b.dtype or a.shape != b.shape:
        return False
    if a.dtype.names:
        return all(_same(a[n][i], b[n][i]) for n in a.dtype.names for i in np.ndindex(a.shape))
    if a.dtype == object:
        return all(_same(a[i], b[i]) for i in np.ndindex(a.shape))
    return a.tobytes() == b.tobytes()


def _savemat(results, path) -> None:
    """The same variables written by scipy's public savemat (the reference for ours)."""
    _, content = mat.mat_content(results)
    scipy.io.savemat(path, content, long_field_names=True, do_compression=True, oned_as="column")


def test_mat_file_reads_back_as_scipy_savemat_s(tmp_path):
    """Our writer's file holds what savemat's holds (only zlib's level differs)."""
    results = [_result("Hinf__nominal__sat_0.5", n=5000), _result("9lives-run", seed=2), _failed()]
    write_mat(results, tmp_path / "ours.mat")
    _savemat(results, tmp_path / "savemat.mat")
    ours, reference = (scipy.io.loadmat(tmp_path / name) for name in ("ours.mat", "savemat.mat"))
    assert ours.keys() == reference.keys()
    assert all(_same(ours[k], reference[k]) for k in ours if not k.startswith("__"))


def _elements(path) -> list[bytes]:
    """The decompressed elements of a MAT 5 file after its 128-byte header (the format's own layout:
    an 8-byte tag, miCOMPRESSED = 15, then the zlib stream)."""
    import struct
    import zlib

    data, elements, at = path.read_bytes(), [], 128
    while at < len(data):
        kind, size = struct.unpack_from("=II", data, at)
        assert kind == 15
        elements.append(zlib.decompress(data[at + 8:at + 8 + size]))
        at += 8 + size
    return elements


def test_mat_file_is_scipy_savemat_s_bytes(tmp_path):
    """Without scipy's private writer (issue 19): the header and every decompressed element are the
    bytes scipy.io.savemat writes (ok and failed runs, no labels, empty strings, tiny numbers). If a
    scipy release changes what savemat writes, this fails and names the element."""
    bare = RunResult(run_id="a", labels={}, status="ok", time=np.zeros(1), signals={"x.y": np.ones(1)},
                     units={"x.y": ""}, wall_time_s=0.0, fmu_time_s=1e-300)
    results = [_result(), _failed(), bare, _result("b", n=1, seed=3)]
    write_mat(results, tmp_path / "ours.mat")
    _savemat(results, tmp_path / "savemat.mat")
    ours, reference = _elements(tmp_path / "ours.mat"), _elements(tmp_path / "savemat.mat")
    assert len(ours) == len(reference) == len(results) + 1
    for index, (a, b) in enumerate(zip(ours, reference, strict=False)):
        assert a == b, f"element {index} differs from scipy.io.savemat's"
    header_ours, header_reference = ((tmp_path / n).read_bytes()[:128] for n in ("ours.mat", "savemat.mat"))
    assert header_ours[:49] == header_reference[:49] and header_ours[116:] == header_reference[116:]
    for other in ({"_x": 1.0}, np.zeros(3, dtype=np.int32), 1):
        with pytest.raises(mat._NotPlain):
            mat._mat_matrix(other)


def test_any_text_of_a_message_reaches_the_mat_file(tmp_path):
    """Issue 20 item 2: a message with "≤" (what our FMUs write), NUL, a lone surrogate and a
    character beyond U+FFFF: written (BMP as UTF-8, the rest escaped), read back by loadmat."""
    failed = RunResult(run_id="f", labels={"plant": "nominal ≤ ∞"}, status="failed",
                       error="expected u_min ≤ u_max; got \0 \udc80 \U0001f600 end")
    write_mat([failed, _result()], tmp_path / "r.mat")
    back = scipy.io.loadmat(tmp_path / "r.mat", simplify_cells=True)
    assert back["f"]["error"] == "expected u_min ≤ u_max; got \\x00 \\udc80 \\U0001f600 end"
    assert back["f"]["labels"]["plant"] == "nominal ≤ ∞"
    assert back["Hinf__nominal__sat_0_5"]["signals"]["plant_y1"].tobytes() == _result().signals["plant.y1"].tobytes()


@pytest.mark.parametrize("text, expected", [
    ("plant.y1", "plant_y1"), ("1st", "r_1st"), ("_x", "r__x"), ("a" * 80, "a" * 63), ("é-ß", "r____"),
])
def test_matlab_name(text, expected):
    assert matlab_name(text) == expected


def test_manifest_records_scenario_hashes_versions_git_runs_and_seed(tmp_path):
    fmu = tmp_path / "Plant.fmu"
    fmu.write_bytes(b"not really an fmu")
    text = "[simulation]\nstop_time = 1.0\n"
    results = [_result(), _failed()]
    manifest = build_manifest(scenario_text=text, scenario_path="scenarios/x.toml",
                              fmu_hashes={str(fmu): hashlib.sha256(fmu.read_bytes()).hexdigest()},
                              results=results, seed=1234, jobs=2, wall_time_s=3.5)
    path = write_manifest(tmp_path / "manifest.json", manifest)
    loaded = json.loads(path.read_text())
    assert loaded["scenario"]["text"] == text
    assert loaded["scenario"]["sha256"] == hashlib.sha256(text.encode()).hexdigest()
    assert loaded["fmus"] == {str(fmu): hashlib.sha256(b"not really an fmu").hexdigest()}
    assert loaded["seed"] == 1234 and loaded["jobs"] == 2
    assert loaded["versions"]["numpy"] == np.__version__ and loaded["versions"]["h5py"] == h5py.__version__
    assert re.fullmatch(r"[0-9a-f]{40}", loaded["git"]["revision"])
    assert [(r["run_id"], r["status"]) for r in loaded["runs"]] == [(r.run_id, r.status) for r in results]
    assert loaded["runs"][0]["fmu_time_s"] == 0.25 and loaded["summary"] == {"runs": 2, "failed": 1}


# ---- atomic writes ------------------------------------------------------------------------------------

def _interrupt_after(calls: int):
    state = {"n": 0}

    def maybe_interrupt(*args, **kwargs):
        state["n"] += 1
        if state["n"] > calls:
            raise KeyboardInterrupt
        return maybe_interrupt.original(*args, **kwargs)
    return maybe_interrupt


def _csv_interrupted(tmp_path, monkeypatch):
    hook = _interrupt_after(3)
    hook.original = export._format_row
    monkeypatch.setattr(export, "_format_row", hook)
    write_run_csv(_result(), tmp_path / "out")


def _hdf5_interrupted(tmp_path, monkeypatch):
    hook = _interrupt_after(2)
    hook.original = export._H5Objects.column
    monkeypatch.setattr(export._H5Objects, "column", lambda self, *a, **k: hook(self, *a, **k))
    write_hdf5([_result()], tmp_path / "out")


def _mat_interrupted(tmp_path, monkeypatch):
    def partial_then_interrupt(content, handle):
        handle.write(b"MATLAB 5.0 MAT-file, partial")
        raise KeyboardInterrupt
    monkeypatch.setattr(mat, "write_mat_content", partial_then_interrupt)
    write_mat([_result()], tmp_path / "out")


def _manifest_interrupted(tmp_path, monkeypatch):
    def partial_then_interrupt(obj, handle, **kwargs):
        handle.write('{"format": ')
        raise KeyboardInterrupt
    monkeypatch.setattr(json, "dump", partial_then_interrupt)
    write_manifest(tmp_path / "out", {"format": "x"})


@pytest.mark.parametrize("writer", [_csv_interrupted, _hdf5_interrupted, _mat_interrupted, _manifest_interrupted],
                         ids=["csv", "hdf5", "mat", "manifest"])
def test_interrupted_write_leaves_no_partial_file_and_keeps_the_old_one(tmp_path, monkeypatch, writer):
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    with pytest.raises(KeyboardInterrupt):
        writer(fresh, monkeypatch)
    assert list(fresh.iterdir()) == []  # neither the target nor a temporary file
    kept = tmp_path / "kept"
    kept.mkdir()
    (kept / "out").write_text("previous version")
    with pytest.raises(KeyboardInterrupt):
        writer(kept, monkeypatch)
    assert [p.name for p in kept.iterdir()] == ["out"] and (kept / "out").read_text() == "previous version"


def test_atomic_open_on_error_removes_the_temporary_file(tmp_path):
    with pytest.raises(ZeroDivisionError):
        with atomic_open(tmp_path / "a.txt") as handle:
            handle.write("half")
            raise ZeroDivisionError
    assert list(tmp_path.iterdir()) == []
    with atomic_open(tmp_path / "a.txt") as handle:
        handle.write("whole")
    assert (tmp_path / "a.txt").read_text() == "whole" and len(list(tmp_path.iterdir())) == 1


def test_a_csv_reference_in_the_hdf5_config_is_its_numbers_when_short_its_hash_when_long(tmp_path):
    from orchestrator.cosim.config import ReferenceConfig
    from orchestrator.cosim.references import FloatTable

    def config(n):
        table = FloatTable(np.arange(n, dtype=float))
        reference = ReferenceConfig(("c", "r"), "csv", {"file": "t.csv", "column": "x", "times": table, "values": table})
        return RunConfig(run_id=f"r{n}", fmus=(), connections=(), references=(reference,), start_time=0.0,
                         stop_time=1.0, step_size=0.1)

    short, long = config(3), config(export._TABLE_IN_FULL + 1)
    assert json.loads(export.config_json(short))["references"][0]["params"]["times"] == [0.0, 1.0, 2.0]
    text = export.config_json(long)
    assert f"FloatTable(n={export._TABLE_IN_FULL + 1}, sha256=" in text and len(text) < 2000


# ---- writing in forked processes ---------------------------------------------------------------------

def test_csvs_written_by_several_processes_are_those_of_one(tmp_path):
    results = [_result(f"run{i}", n=50, seed=i) for i in range(20)]
    serial = [write_run_csv(r, tmp_path / "one" / f"{r.run_id}.csv") for r in results]
    written = export.write_run_csvs([(r, tmp_path / "many" / f"{r.run_id}.csv") for r in results], jobs=3)
    assert [p.name for p in written] == [p.name for p in serial]
    assert all(a.read_bytes() == b.read_bytes() for a, b in zip(serial, written, strict=False))
    assert sorted(p.name for p in (tmp_path / "many").iterdir()) == sorted(p.name for p in serial)  # no temporaries


def test_an_error_in_a_csv_writing_process_is_raised_here(tmp_path):
    results = [_result(f"run{i}", n=5, seed=i) for i in range(20)]
    results[7] = _failed("bad")  # written by the second process of three
    with pytest.raises(ExportError, match=r"run 'bad': status 'failed'; only successful runs have a CSV"):
        export.write_run_csvs([(r, tmp_path / f"{r.run_id}.csv") for r in results], jobs=3)


def test_hdf5_and_mat_together_are_the_files_written_one_after_the_other(tmp_path):
    results = [_result(), _result("MuFull__pert01__sat_0.5", seed=1), _failed()]
    names = export.write_hdf5_and_mat(results, tmp_path / "a.h5", tmp_path / "a.mat", attributes={"scenario": "paper"})
    write_hdf5(results, tmp_path / "b.h5", attributes={"scenario": "paper"})
    assert names == write_mat(results, tmp_path / "b.mat")
    assert _h5_objects(tmp_path / "a.h5") == _h5_objects(tmp_path / "b.h5")
    ours, reference = scipy.io.loadmat(tmp_path / "a.mat"), scipy.io.loadmat(tmp_path / "b.mat")
    assert all(_same(ours[k], reference[k]) for k in ours if not k.startswith("__"))


def test_an_error_writing_the_mat_file_in_its_process_is_raised_here(tmp_path):
    (tmp_path / "file").write_text("x")  # a file where the MAT file's folder should be
    with pytest.raises(OSError) as serial:
        write_mat([_result()], tmp_path / "file" / "a.mat")
    with pytest.raises(type(serial.value), match=re.escape(str(serial.value))):
        export.write_hdf5_and_mat([_result()], tmp_path / "a.h5", tmp_path / "file" / "a.mat")
