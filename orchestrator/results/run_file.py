"""One run as one HDF5 file: the entry of the run store and the group ``results.h5`` links to.

A run file holds data only (HDF5 attributes and float64 datasets; nothing in it is ever executed or
unpickled): the root group's attributes are the run's ``run_id``, ``status``, ``error``, timings, ``loop``,
``labels`` (JSON) and ``label.<axis>``, ``config`` (the `RunConfig` as JSON), ``variables`` (JSON: the
recorded names in recording order), ``store_format``, ``eyecosim`` (the version that wrote it) and
``key`` (`orchestrator.sweep.resume.run_key`); its datasets are ``time`` and one per recorded
variable, each with a ``unit`` attribute, compressed losslessly (byte shuffle + deflate; float64
bit for bit) and checksummed (Fletcher-32; the file format 1.8's metadata checksums cover the rest),
so a run file is written without an fsync: one damaged by a crash fails its read and is run again. `read_run_file` checks every field's type and shape and raises `RunFileError` for
anything else (a truncated, foreign or hostile file is a missing entry to the store).
"""
from __future__ import annotations

import functools
import json
import os
from pathlib import Path

import numpy as np

from fmibuild.atomic import atomic_path
from orchestrator.cosim.config import RunResult

__all__ = ["RUN_FILE_FORMAT", "RunFileError", "write_run_file", "read_run_file", "read_run_key", "eyecosim_version",
           "read_run_metrics",
           "hdf5_text", "write_run_group", "read_run_group"]

RUN_FILE_FORMAT = "eyecosim-run-2"
#: deflate level of the signals: level 1 (after the byte shuffle) gives 95 % of level 6's gain at a
#: third of its time on our signals (docs/benchmarks.md, "Result store")
DEFLATE_LEVEL = 1
_CHUNK = 1 << 17  # samples per chunk (1 MiB of float64)


class RunFileError(ValueError):
    """A run file that is not one we wrote (damaged, truncated, foreign, another format)."""


@functools.lru_cache(maxsize=1)
def eyecosim_version() -> str:
    """The installed eyecosim version ('unknown' outside an installation); looked up once (importlib's
    metadata search costs ~18 ms a call, more than writing a run file)."""
    from importlib import metadata

    try:
        return metadata.version("eyecosim")
    except metadata.PackageNotFoundError:
        return "unknown"


def write_run_file(path: str | os.PathLike, result: RunResult, *, config_json: str = "null",
                   key: str = "", signals: bool = True, metrics: list | None = None) -> Path:
    """Write ``result`` as a run file at ``path``, atomically (a full disk leaves no partial file).

    ``signals=False`` writes the attributes only (``--signals none``)."""
    import h5py

    with atomic_path(path, durable=False) as temporary:  # no fsync per run: every dataset is checksummed
        with h5py.File(temporary, "w", libver=("v108", "latest")) as h5:  # and so is the metadata
            write_run_group(h5, result, config_json=config_json, key=key, signals=signals)
            if metrics is not None:  # the run's metric rows: a --signals none entry keeps its numbers
                _Objects.get().text(h5.id, "metrics", json.dumps(metrics, allow_nan=True, default=str))
    return Path(path)


def write_run_group(group, result: RunResult, *, config_json: str = "null", key: str = "",
                    signals: bool = True) -> None:
    """The attributes and datasets of a run file into an HDF5 group (a run file's root, or a failed
    run's group in ``results.h5``), through h5py's low-level API (`_Objects`)."""
    objects, gid = _Objects.get(), group.id
    recorded = signals and result.time is not None
    text = {"run_id": result.run_id, "status": result.status, "error": result.error or "",
            "labels": json.dumps(dict(result.labels), ensure_ascii=False),  # in order: MAT field order
            "config": config_json, "store_format": RUN_FILE_FORMAT, "key": key, "eyecosim": eyecosim_version(),
            "loop": result.loop,
            "variables": json.dumps(list(result.signals) if recorded else [], ensure_ascii=False)}
    for name, value in text.items():
        objects.text(gid, name, value)
    objects.number(gid, "wall_time_s", result.wall_time_s)
    objects.number(gid, "fmu_time_s", result.fmu_time_s)
    for axis, label in result.labels.items():
        objects.text(gid, f"label.{axis}", label)
    if recorded:
        objects.column(gid, "time", result.time, "s")
        for name, column in result.signals.items():
            objects.column(gid, name, column, result.units.get(name, ""))


class _Objects:
    """Attributes and datasets with the types h5py's ``attrs[name] = value`` and ``create_dataset``
    use (a str: a scalar variable-length UTF-8 string; a float: a scalar float64; an array: float64,
    one chunk of up to `_CHUNK` samples, byte shuffle + deflate `DEFLATE_LEVEL`, no time stamps),
    without their per-call Python work (about half the time of a run file at the same load)."""

    _instance: "_Objects | None" = None

    @classmethod
    def get(cls) -> "_Objects":
        if cls._instance is None:
            cls._instance = cls()
        return cls._instance

    def __init__(self):
        import h5py
        from h5py import h5s, h5t

        self._h5a, self._h5d, self._h5p, self._h5s = h5py.h5a, h5py.h5d, h5py.h5p, h5s
        self._string = h5t.string_dtype()
        self._string_file, self._string_memory = h5t.py_create(self._string, logical=True), h5t.py_create(self._string)
        float64 = np.dtype("float64")
        self._float_file, self._float_memory = h5t.py_create(float64, logical=True), h5t.py_create(float64)
        self._scalar = h5s.create_simple(())

    def text(self, oid, name: str, value: str) -> None:
        attribute = self._h5a.create(oid, name.encode("utf-8"), self._string_file, self._scalar)
        try:
            attribute.write(np.array(hdf5_text(value), dtype=self._string), mtype=self._string_memory)
        finally:
            attribute.close()

    def number(self, oid, name: str, value: float) -> None:
        attribute = self._h5a.create(oid, name.encode("utf-8"), self._float_file, self._scalar)
        try:
            attribute.write(np.array(float(value), dtype=np.float64), mtype=self._float_memory)
        finally:
            attribute.close()

    def column(self, gid, name: str, values, unit: str) -> None:
        data = np.ascontiguousarray(values, dtype=np.float64)
        if data.ndim != 1:
            raise RunFileError(f"signal '{name}' has shape {data.shape}; expected one dimension")
        dcpl = self._h5p.create(self._h5p.DATASET_CREATE)
        dcpl.set_obj_track_times(False)
        if data.size:
            dcpl.set_chunk((min(data.size, _CHUNK),))
            dcpl.set_shuffle()
            dcpl.set_deflate(DEFLATE_LEVEL)
            dcpl.set_fletcher32()  # a damaged chunk (a crash before the data reached the disk) fails its read
        dataset = self._h5d.create(gid, name.encode("utf-8"), self._float_file, self._h5s.create_simple(data.shape),
                                   dcpl=dcpl)
        try:
            dataset.write(self._h5s.ALL, self._h5s.ALL, data, mtype=self._float_memory)
            self.text(dataset, "unit", unit)
        finally:
            dataset.close()


def hdf5_text(text: str) -> str:
    """Text HDF5 can hold as UTF-8: lone surrogates (an OS message decoded with surrogateescape)
    become ``\\udcxx`` escapes, NUL becomes ``\\x00`` (HDF5 strings end at NUL)."""
    text = str(text)
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        text = text.encode("utf-8", "backslashreplace").decode("utf-8")
    return text.replace("\0", "\\x00")


def _text(attrs, name: str) -> str:
    value = attrs.get(name)
    if isinstance(value, bytes):
        value = value.decode("utf-8", "backslashreplace")
    if not isinstance(value, str):
        raise RunFileError(f"attribute '{name}' is {type(value).__name__}; expected text")
    return value


def _number(attrs, name: str) -> float:
    value = attrs.get(name)
    if not isinstance(value, (float, np.floating)) or np.ndim(value) != 0:
        raise RunFileError(f"attribute '{name}' is not a number")
    return float(value)


def _json(text: str, kind: type, what: str):
    try:
        value = json.loads(text)
    except ValueError as exc:
        raise RunFileError(f"attribute '{what}' is not JSON ({exc})") from None
    if not isinstance(value, kind):
        raise RunFileError(f"attribute '{what}' is {type(value).__name__}; expected {kind.__name__}")
    return value


def _open(path: str | os.PathLike):
    import h5py

    try:
        return h5py.File(path, "r")
    except (OSError, ValueError) as exc:  # truncated, not HDF5, unreadable
        raise RunFileError(f"'{path}' is not a readable run file ({exc})") from None


def read_run_key(path: str | os.PathLike) -> tuple[str, str]:
    """(run_id, key) of a run file, checked to be ours and of this format; `RunFileError` otherwise."""
    with _open(path) as h5:
        attrs = h5.attrs
        if _text(attrs, "store_format") != RUN_FILE_FORMAT:
            raise RunFileError(f"'{path}': format {_text(attrs, 'store_format')!r}; expected {RUN_FILE_FORMAT!r}")
        return _text(attrs, "run_id"), _text(attrs, "key")


def read_run_file(path: str | os.PathLike, signals: bool = True) -> tuple[str, RunResult]:
    """(key, result) of a run file; every field checked, `RunFileError` for anything not ours.
    ``signals=False``: the attributes only (time None, no signals)."""
    with _open(path) as h5:
        return read_run_group(h5, path, signals)


def read_run_group(group, where, signals: bool = True) -> tuple[str, RunResult]:
    """(key, result) of a run group (see `read_run_file`); ``where`` names it in errors."""
    try:
        return _read(group, where, signals)
    except RunFileError:
        raise
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:  # h5py on a damaged file
        raise RunFileError(f"'{where}': {type(exc).__name__}: {exc}") from None


def _read(h5, path, with_signals: bool = True) -> tuple[str, RunResult]:
    attrs = h5.attrs
    if _text(attrs, "store_format") != RUN_FILE_FORMAT:
        raise RunFileError(f"'{path}': not a run file of format {RUN_FILE_FORMAT!r}")
    labels = _json(_text(attrs, "labels"), dict, "labels")
    variables = _json(_text(attrs, "variables"), list, "variables")
    if not all(isinstance(v, str) for v in labels.values()) or not all(isinstance(v, str) for v in variables):
        raise RunFileError(f"'{path}': labels or variables that are not text")
    time, signals, units = None, {}, {}
    if with_signals and "time" in h5:
        time = _dataset(h5, "time", path)
        for name in variables:
            signals[name] = _dataset(h5, name, path, len(time))
            units[name] = _text(h5[name].attrs, "unit")
    elif with_signals and variables:
        raise RunFileError(f"'{path}': variables without a time dataset")
    result = RunResult(run_id=_text(attrs, "run_id"), labels=labels, status=_text(attrs, "status"), time=time,
                       signals=signals, units=units, error=_text(attrs, "error") or None,
                       wall_time_s=_number(attrs, "wall_time_s"), fmu_time_s=_number(attrs, "fmu_time_s"),
                       loop=_text(attrs, "loop") if "loop" in attrs else "")
    return _text(attrs, "key"), result


def _dataset(h5, name: str, path, length: int | None = None) -> np.ndarray:
    import h5py

    dataset = h5.get(name)
    if not isinstance(dataset, h5py.Dataset) or dataset.dtype != np.float64 or dataset.ndim != 1:
        raise RunFileError(f"'{path}': '{name}' is not a 1-D float64 dataset")
    if length is not None and dataset.shape[0] != length:
        raise RunFileError(f"'{path}': '{name}' has {dataset.shape[0]} samples; time has {length}")
    return dataset[()]


def read_run_metrics(path: str | os.PathLike) -> list | None:
    """The metric rows stored with a run (None when the entry holds none); `RunFileError` if unreadable."""
    with _open(path) as h5:
        if "metrics" not in h5.attrs:
            return None
        rows = _json(_text(h5.attrs, "metrics"), list, "metrics")
    if not all(isinstance(row, dict) for row in rows):
        raise RunFileError(f"'{path}': metric rows that are not tables")
    return rows
