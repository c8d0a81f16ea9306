"""Write results: a CSV per run, one HDF5 and one MATLAB file per sweep, and ``manifest.json``.

Every file is written atomically by `fmibuild.atomic` (a temporary file in the same directory with
the user's umask, then moved into place with ``os.replace``): a failure or a KeyboardInterrupt while
writing removes the temporary file and leaves any previous version untouched, so a reader never sees
a partial file. (`atomic_path`/`atomic_open` are re-exported here for the orchestrator's writers.)

* CSV: ``time [s]`` then one column per recorded variable, ``plant.y1 [rad]`` (the unit in brackets
  when the FMU declares one); values written with ``repr`` so they read back bit-exactly.
* HDF5 (h5py): group ``/runs/<run_id>`` per run; its attributes are status, error, timings, labels
  (``label.<axis>``) and the run configuration as JSON; one dataset per variable with a ``unit``
  attribute, plus ``time``.
* MAT (the file scipy.io.savemat writes, compressed on two threads): one struct per run, named by a
  valid MATLAB identifier derived from the run id; fields ``run_id``, ``status``, ``error``, ``time``,
  ``labels``, ``signals``, ``units`` and ``variables`` (the original ``instance.variable`` names, in the
  order of ``signals``' fields).
* `write_run_csvs` and `write_hdf5_and_mat` write the same files over forked processes
  (`orchestrator.results.forked`).
* ``manifest.json``: scenario text, SHA-256 of every FMU, package and dependency versions, git
  revision, per-run status and timing (and its CSV), seed, and ``files``: every file of the result
  set (relative paths; the resumable run store ``store/`` aside), written last.
"""
from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import json
import os
import platform
import re
import subprocess
import sys
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from fmibuild.atomic import atomic_open, atomic_path
from orchestrator.cosim.config import RunConfig, RunResult

from .forked import Forked, can_fork, in_processes
from .mat import matlab_name, write_mat
from .run_file import hdf5_text

__all__ = [
    "ExportError",
    "atomic_path",
    "atomic_open",
    "csv_header",
    "write_run_csv",
    "write_hdf5",
    "write_mat",
    "write_run_csvs",
    "write_hdf5_and_mat",
    "matlab_name",
    "package_versions",
    "git_revision",
    "build_manifest",
    "run_csv_name",
    "write_manifest",
    "config_json",
    "MANIFEST_FORMAT",
]

MANIFEST_FORMAT = "eyecosim-manifest"
_DEPENDENCIES = ("numpy", "scipy", "control", "slycot", "fmpy", "pythonfmu", "h5py", "matplotlib")


class ExportError(ValueError):
    """A result that cannot be exported as asked (e.g. a CSV for a failed run)."""


def _column_title(name: str, unit: str) -> str:
    return f"{name} [{unit}]" if unit else name


def csv_header(result: RunResult) -> list[str]:
    """The CSV column titles of a run: ``time [s]`` then ``name [unit]`` per recorded variable."""
    return ["time [s]"] + [_column_title(name, result.units.get(name, "")) for name in result.signals]


def _format_row(row: Sequence[float]) -> str:
    return ",".join(repr(value) for value in row)


def write_run_csv(result: RunResult, path: str | os.PathLike) -> Path:
    """One run as CSV (time plus recorded variables, units in the header); atomically."""
    if result.status != "ok" or result.time is None:
        raise ExportError(f"run '{result.run_id}': status '{result.status}'; only successful runs have a CSV")
    for name, column in result.signals.items():
        if len(column) != len(result.time):
            raise ExportError(f"run '{result.run_id}': signal '{name}' has {len(column)} samples; "
                              f"expected {len(result.time)} (the length of time)")
    for name in result.signals:
        if "," in name or "\n" in name:
            raise ExportError(f"run '{result.run_id}': variable name {name!r} cannot be a CSV column title")
    table = np.column_stack([result.time, *result.signals.values()]) if result.signals else result.time[:, None]
    with atomic_open(path, "w") as handle:
        handle.write(",".join(csv_header(result)) + "\n")
        for row in table.tolist():
            handle.write(_format_row(row) + "\n")
    return Path(path)


def write_run_csvs(items: Sequence[tuple[RunResult, str | os.PathLike]], jobs: int | None = None) -> list[Path]:
    """`write_run_csv` of each (result, path), spread over ``jobs`` processes (default: the cores;
    `orchestrator.results.forked`). Why: ``repr`` of a float64 costs ~1.7 µs, so the paper sweep's 480
    CSVs (17 M numbers) take ~20 s in one process."""
    items = list(items)
    batches = [items[i:i + 8] for i in range(0, len(items), 8)]
    in_processes([lambda b=batch: [write_run_csv(r, p) for r, p in b] for batch in batches], jobs)
    return [Path(path) for _, path in items]


def write_hdf5_and_mat(results: Sequence[RunResult], hdf5_path: str | os.PathLike, mat_path: str | os.PathLike,
                       configs: Sequence[RunConfig] | None = None,
                       attributes: Mapping[str, str] | None = None) -> dict[str, str]:
    """`write_hdf5` here while a forked process writes `write_mat` (the two are ~2.4 s and ~4 s of one
    core each for the paper sweep); returns `write_mat`'s names. Without fork: one after the other."""
    if not can_fork():
        write_hdf5(results, hdf5_path, configs=configs, attributes=attributes)
        return write_mat(results, mat_path)
    child = Forked(write_mat, results, mat_path)
    try:
        write_hdf5(results, hdf5_path, configs=configs, attributes=attributes)
        return child.join()
    finally:
        child.kill()


_TABLE_IN_FULL = 1000  # numbers of a CSV reference column written out in the HDF5 config; longer: its repr


def _json_default(value: object) -> object:
    """A CSV reference's column as its numbers when short, else ``FloatTable(n=..., sha256=...)``
    (an HDF5 attribute should stay small; the file and its hash identify the data)."""
    if hasattr(value, "tolist") and hasattr(value, "sha256") and len(value) <= _TABLE_IN_FULL:
        return value.tolist()
    return str(value)


def config_json(config: RunConfig | None) -> str:
    """A run's configuration as JSON (``null`` for none): the ``config`` attribute of its HDF5 group."""
    if config is None:
        return "null"
    return json.dumps(dataclasses.asdict(config), sort_keys=True, default=_json_default)


def write_hdf5(results: Sequence[RunResult], path: str | os.PathLike,
               configs: Sequence[RunConfig] | None = None,
               attributes: Mapping[str, str] | None = None) -> Path:
    """All runs of a sweep in one HDF5 file (a group per run); atomically."""
    import h5py

    by_id = {c.run_id: c for c in (configs or ())}
    with atomic_path(path) as temporary:
        with h5py.File(temporary, "w") as h5:
            for key, value in (attributes or {}).items():
                h5.attrs[key] = value
            runs = h5.create_group("runs")
            objects = _H5Objects()
            for result in results:
                if "/" in result.run_id or result.run_id in (".", ""):
                    raise ExportError(f"run id {result.run_id!r} cannot be an HDF5 group name")
                for name in result.signals if result.time is not None else ():
                    if "/" in name or name == "time":
                        raise ExportError(f"run '{result.run_id}': variable {name!r} cannot be an HDF5 dataset name")
                _write_run_group(objects, runs.create_group(result.run_id), result, by_id.get(result.run_id))
    return Path(path)


def _write_run_group(objects: "_H5Objects", group, result: RunResult, config: RunConfig | None) -> None:
    """One run's group: its attributes, then ``time`` and a dataset per signal, each with its unit."""
    gid = group.id
    objects.text(gid, "run_id", result.run_id)
    objects.text(gid, "status", result.status)
    objects.text(gid, "error", result.error or "")
    objects.number(gid, "wall_time_s", result.wall_time_s)
    objects.number(gid, "fmu_time_s", result.fmu_time_s)
    objects.text(gid, "labels", json.dumps(dict(result.labels), sort_keys=True))
    for axis, label in result.labels.items():
        objects.text(gid, f"label.{axis}", label)
    objects.text(gid, "config", config_json(config))
    if result.time is None:
        return
    objects.column(gid, "time", result.time, "s")
    for name, column in result.signals.items():
        objects.column(gid, name, column, result.units.get(name, ""))


class _H5Objects:
    """Attributes and datasets through h5py's low-level API with the types, spaces and creation
    properties its high-level ``attrs[name] = value`` / ``create_dataset(name, data=array)`` use (a
    str: a scalar variable-length UTF-8 string; a float: a scalar float64; an array: contiguous, no
    time stamps), without their per-call Python work (the paper sweep's file: 2.9 s -> 2.4 s; the
    rest is libhdf5's own cost per object)."""

    def __init__(self):
        import h5py
        from h5py import h5p, h5s, h5t

        self._h5a, self._h5d, self._h5s, self._h5t = h5py.h5a, h5py.h5d, h5s, h5t
        self._string = h5t.string_dtype()
        self._string_file, self._string_memory = h5t.py_create(self._string, logical=True), h5t.py_create(self._string)
        float64 = np.dtype("float64")
        self._float_file, self._float_memory = h5t.py_create(float64, logical=True), h5t.py_create(float64)
        self._scalar = h5s.create_simple(())
        self._dcpl = h5p.create(h5p.DATASET_CREATE)
        self._dcpl.set_obj_track_times(False)

    def text(self, oid, name: str, value: str) -> None:
        value = hdf5_text(value)
        attribute = self._h5a.create(oid, name.encode("utf-8"), self._string_file, self._scalar)
        try:
            attribute.write(np.array(value, dtype=self._string), mtype=self._string_memory)
        finally:
            attribute.close()

    def number(self, oid, name: str, value: float) -> None:
        attribute = self._h5a.create(oid, name.encode("utf-8"), self._float_file, self._scalar)
        try:
            attribute.write(np.array(value, dtype=np.float64), mtype=self._float_memory)
        finally:
            attribute.close()

    def column(self, gid, name: str, values: np.ndarray, unit: str) -> None:
        data = np.ascontiguousarray(values)
        space = self._h5s.create_simple(data.shape)
        dataset = self._h5d.create(gid, name.encode("utf-8"), self._h5t.py_create(data.dtype, logical=1), space,
                                   dcpl=self._dcpl)
        try:
            dataset.write(self._h5s.ALL, self._h5s.ALL, data)
            self.text(dataset, "unit", unit)
        finally:
            dataset.close()


def package_versions() -> dict[str, str]:
    """Installed versions of eyecosim and its dependencies (``not installed`` where missing)."""
    from importlib import metadata

    versions = {}
    for name in ("eyecosim", *_DEPENDENCIES):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def git_revision(directory: str | os.PathLike | None = None) -> dict[str, object] | None:
    """The git commit of the source tree and whether it has uncommitted changes (None outside git)."""
    where = Path(directory) if directory else Path(__file__).resolve().parent
    try:
        revision = subprocess.run(["git", "rev-parse", "HEAD"], cwd=where, capture_output=True,
                                  text=True, timeout=10, check=True).stdout.strip()
        status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=where,
                                capture_output=True, text=True, timeout=10, check=True).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    return {"revision": revision, "dirty": bool(status.strip())}


def run_csv_name(run_id: str) -> str:
    """The file name of a run's CSV: ``<run_id>.csv``; an id that is not a plain file name (a slash,
    a space, a leading dot) or is too long for one gets a sanitized, shortened name tagged with a hash
    of the id (`orchestrator.results.output_folder.file_name`), so no id writes outside ``runs/``."""
    from .output_folder import file_name

    plain = re.sub(r"[^A-Za-z0-9_.=+,-]", "_", run_id)
    if plain != run_id or plain.startswith(".") or not plain:
        plain = f"{plain.lstrip('.')}~{hashlib.sha256(run_id.encode('utf-8')).hexdigest()[:16]}"
    return file_name(plain, ".csv")


def build_manifest(*, scenario_text: str, scenario_path: str, fmu_hashes: Mapping[str, str],
                   results: Sequence[RunResult], seed: int | None = None, jobs: int | None = None,
                   wall_time_s: float | None = None, extra: Mapping[str, object] | None = None,
                   files: Sequence[str] | None = None, csv_files: Mapping[str, str] | None = None) -> dict:
    """The manifest of a sweep as a plain dict (see the module docstring for its content).

    ``files``: every file of the result set (relative paths, the manifest included), so a reader can
    tell the set is complete; ``csv_files``: run id -> its CSV's relative path."""
    csv_files = dict(csv_files or {})
    return {
        "format": MANIFEST_FORMAT,
        "format_version": 1,
        "created": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "scenario": {
            "path": scenario_path,
            "sha256": hashlib.sha256(scenario_text.encode("utf-8")).hexdigest(),
            "text": scenario_text,
        },
        "fmus": {path: digest for path, digest in sorted(fmu_hashes.items())},
        "versions": package_versions(),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "git": git_revision(),
        "seed": seed,
        "jobs": jobs,
        "wall_time_s": wall_time_s,
        "runs": [_manifest_run(r, csv_files) for r in results],
        "summary": {
            "runs": len(results),
            "failed": sum(1 for r in results if r.status != "ok"),
        },
        **({"files": sorted(files)} if files is not None else {}),
        **dict(extra or {}),
    }


def _manifest_run(r: RunResult, csv_files: Mapping[str, str]) -> dict:
    return {"run_id": r.run_id, "labels": dict(r.labels), "status": r.status, "error": r.error,
            "wall_time_s": r.wall_time_s, "fmu_time_s": r.fmu_time_s, "loop": r.loop,
            **({"csv": csv_files[r.run_id]} if r.run_id in csv_files else {})}


def write_manifest_streamed(path: str | os.PathLike, manifest: Mapping[str, object], results: Iterable[RunResult],
                            csv_files: Mapping[str, str] | None = None) -> Path:
    """`write_manifest` with the ``runs`` entries of ``results`` written one at a time (the same JSON
    as the manifest holding them: a sweep's memory does not grow with its runs); atomically."""
    marker = "\u0000runs\u0000"
    head, tail = json.dumps({**manifest, "runs": [marker]}, indent=2).split(json.dumps(marker))
    csv_files = dict(csv_files or {})
    with atomic_open(path, "w") as handle:
        handle.write(head.rstrip(" \n"))
        first = True
        for result in results:
            entry = json.dumps(_manifest_run(result, csv_files), indent=2).replace("\n", "\n    ")
            handle.write(("\n    " if first else ",\n    ") + entry)
            first = False
        handle.write(tail.lstrip() if first else "\n  " + tail.lstrip())
        handle.write("\n")
    return Path(path)


def write_manifest(path: str | os.PathLike, manifest: Mapping[str, object]) -> Path:
    """Write a manifest dict as JSON; atomically."""
    with atomic_open(path, "w") as handle:
        json.dump(manifest, handle, indent=2, sort_keys=False)
        handle.write("\n")
    return Path(path)
