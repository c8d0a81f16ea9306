"""The MATLAB export: every run of a sweep as a struct in one MAT 5 file (what scipy.io.savemat writes,
compressed on two threads), text as UTF-8 so that any character of a message reaches MATLAB.

One struct per run, named by a valid MATLAB identifier derived from the run id (`matlab_name`);
fields ``run_id``, ``status``, ``error``, ``time``, ``labels``, ``signals``, ``units``, ``variables``
(the original ``instance.variable`` names, in the order of ``signals``' fields), ``wall_time_s``,
``fmu_time_s``; the cell array ``run_names`` lists the struct names in run order.
"""
from __future__ import annotations

import os
import re
import struct
import time
import zlib
from typing import Mapping, Sequence

import numpy as np

from fmibuild.atomic import atomic_open
from orchestrator.cosim.config import RunResult

__all__ = ["MatExportError", "matlab_name", "mat_text", "mat_content", "write_mat", "write_mat_content", "mat_file_header",
           "MAT_ZLIB_LEVEL"]

_MATLAB_MAX = 63  # namelengthmax


class MatExportError(ValueError):
    """A value the MAT writer does not write (only our own run structs reach it)."""





def matlab_name(text: str, taken: set[str] | None = None, prefix: str = "r") -> str:
    """A valid MATLAB identifier for ``text`` (letters, digits, _; starts with a letter; <= 63 chars),
    made unique against ``taken`` (which it updates)."""
    name = re.sub(r"[^A-Za-z0-9_]", "_", text)
    if not name or not name[0].isalpha():
        name = f"{prefix}_{name}"
    name = name[:_MATLAB_MAX]
    if taken is not None:
        base, counter = name, 2
        while name in taken:
            suffix = f"_{counter}"
            name = base[: _MATLAB_MAX - len(suffix)] + suffix
            counter += 1
        taken.add(name)
    return name


def _mat_struct(result: RunResult) -> dict:
    field_names: set[str] = set()
    signals, units, variables = {}, {}, []
    for name, column in result.signals.items():
        field = matlab_name(name, field_names, prefix="v")
        signals[field] = np.asarray(column, dtype=np.float64).reshape(-1, 1)
        units[field] = result.units.get(name, "")
        variables.append(name)
    label_names: set[str] = set()
    return {
        "run_id": result.run_id,
        "status": result.status,
        "error": result.error or "",
        "time": np.zeros((0, 1)) if result.time is None else np.asarray(result.time).reshape(-1, 1),
        "labels": {matlab_name(k, label_names, prefix="l"): v for k, v in result.labels.items()},
        "signals": signals,
        "units": units,
        "variables": np.array(variables, dtype=object).reshape(-1, 1),
        "wall_time_s": result.wall_time_s,
        "fmu_time_s": result.fmu_time_s,
    }


def mat_content(results: Sequence[RunResult]) -> tuple[dict[str, str], dict[str, object]]:
    """({run_id: struct name}, the MAT file's variables: a struct per run and ``run_names``)."""
    taken: set[str] = set()
    names = {result.run_id: matlab_name(result.run_id, taken) for result in results}
    content: dict[str, object] = {names[r.run_id]: _mat_struct(r) for r in results}
    content["run_names"] = np.array([names[r.run_id] for r in results], dtype=object).reshape(-1, 1)
    return names, content


def write_mat(results: Sequence[RunResult], path: str | os.PathLike) -> dict[str, str]:
    """All runs as MATLAB structs in one .mat file; returns {run_id: struct name}. Atomically."""
    names, content = mat_content(results)
    with atomic_open(path, "wb") as handle:
        write_mat_content(content, handle)
    return names


#: zlib level of the MAT file's compressed elements: our float64 signals compress to ~55 % at every
#: level (measured 70.5 MB at 1, 70.6 MB at 6 for the paper sweep), and level 1 costs 0.4x the time of 6.
MAT_ZLIB_LEVEL = 1
_MI_COMPRESSED = 15


def mat_file_header() -> bytes:
    """The 128-byte header of a MAT 5 file, as scipy.io.savemat writes it (text, subsystem offset 0,
    version 0x0100, native byte order mark)."""
    text = f"MATLAB 5.0 MAT-file Platform: {os.name}, Created on: {time.asctime()}".encode("latin1")
    return text[:116].ljust(116, b"\0") + b"\0" * 8 + struct.pack("=H", 0x0100) + struct.pack("=H", 0x4D49)


def _compressed_elements(content: Mapping[str, object]):
    """Each variable's miMATRIX element (`_mat_matrix`), zlib-compressed on two threads (zlib releases
    the GIL) while the next ones are serialized, in order."""
    from collections import deque
    from concurrent.futures import ThreadPoolExecutor

    pending: deque = deque()
    with ThreadPoolExecutor(max_workers=2) as pool:
        for name, value in content.items():
            try:
                element = _mat_matrix(value, name.encode("ascii"))
            except (_NotPlain, UnicodeEncodeError):  # only our own _mat_struct values reach here
                raise MatExportError(f"MAT variable '{name}' holds a value the MAT writer does not write") from None
            pending.append(pool.submit(zlib.compress, element, MAT_ZLIB_LEVEL))
            while len(pending) > 4 or (pending and pending[0].done()):
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()


def write_mat_content(content: Mapping[str, object], handle) -> None:
    """What ``scipy.io.savemat(..., do_compression=True, long_field_names=True, oned_as="column")``
    writes for ``content`` (a MAT 5 file, one miCOMPRESSED element per variable), by our own
    `_mat_matrix` (scipy's writer has no public per-element API; its private one, used before, is
    gone: issue 19). Paper sweep: 2.8 s instead of savemat's 6.6 s. `scipy.io.loadmat` and MATLAB
    read it as they read savemat's (a test compares the decompressed elements with savemat's)."""
    handle.write(mat_file_header())
    for compressed in _compressed_elements(content):
        handle.write(struct.pack("=II", _MI_COMPRESSED, len(compressed)))
        handle.write(compressed)


# MAT 5 data and array types (the MAT-file format's numbers, as scipy.io.matlab names them)
_MI_INT8, _MI_INT32, _MI_UINT32, _MI_DOUBLE, _MI_MATRIX, _MI_UTF8 = 1, 5, 6, 9, 14, 16
_MX_CELL, _MX_STRUCT, _MX_CHAR, _MX_DOUBLE = 1, 2, 4, 6


class _NotPlain(Exception):
    """A value `_mat_matrix` does not write itself (scipy's writer takes it)."""


def _mat_data(data_type: int, payload: bytes) -> bytes:
    """A data element: up to 4 bytes packed into the tag, else tag + data padded to 8 bytes."""
    if len(payload) <= 4:
        return struct.pack("=I", (len(payload) << 16) + data_type) + payload.ljust(4, b"\0")
    return struct.pack("=II", data_type, len(payload)) + payload + b"\0" * (-len(payload) % 8)


def _mat_matrix(value, name: bytes = b"") -> bytes:
    """The miMATRIX element of ``value`` byte for byte as scipy's ``VarWriter5.write_top`` writes it
    (``oned_as="column"``, ``long_field_names=True``; text as UTF-8, `mat_text`) for what `_mat_struct` holds: dicts
    of valid field names, str, float, 2-D float64 and object (cell) arrays; `_NotPlain` for anything
    else. Why: scipy's writer spends ~3.6 ms of Python per run struct, this ~0.3 ms (a test checks
    the bytes are scipy's)."""
    if isinstance(value, dict):
        keys = list(value)
        if not all(isinstance(k, str) and k and k[0] not in "_0123456789" and k.isascii() for k in keys):
            raise _NotPlain
        if not keys:  # scipy's empty struct: field name length 1, no names
            return _mat_header(name, _MX_STRUCT, (1, 1), [_mat_data(_MI_INT32, struct.pack("=i", 1)),
                                                          _mat_data(_MI_INT8, b"")])
        length = max(len(k) for k in keys) + 1
        if length > 64:
            raise _NotPlain
        names = b"".join(k.encode("ascii").ljust(length, b"\0") for k in keys)
        return _mat_header(name, _MX_STRUCT, (1, 1), [_mat_data(_MI_INT32, struct.pack("=i", length)),
                                                      _mat_data(_MI_INT8, names),
                                                      *(_mat_matrix(value[k]) for k in keys)])
    if type(value) is str:
        value = mat_text(value)
        shape = (1, len(value)) if value else (0, 0)
        return _mat_header(name, _MX_CHAR, shape, [_mat_data(_MI_UTF8, value.encode("utf-8"))])
    if isinstance(value, (float, np.floating)) and np.ndim(value) == 0:
        return _mat_header(name, _MX_DOUBLE, (1, 1), [_mat_data(_MI_DOUBLE, struct.pack("=d", float(value)))])
    if isinstance(value, np.ndarray) and value.ndim == 2 and value.dtype.isnative:
        if value.dtype == np.float64:
            return _mat_header(name, _MX_DOUBLE, value.shape, [_mat_data(_MI_DOUBLE, value.tobytes(order="F"))])
        if value.dtype == object:
            return _mat_header(name, _MX_CELL, value.shape, [_mat_matrix(v) for v in value.flatten("F")])
    raise _NotPlain


def mat_text(text: str) -> str:
    """``text`` as a MAT char array holds it: every character of the Basic Multilingual Plane as is
    (UTF-8 in the file, one MATLAB char each: "u_min ≤ u_max" stays that), NUL, lone surrogates (an
    OS message decoded with surrogateescape) and characters beyond U+FFFF (two UTF-16 units, which
    scipy and MATLAB would count differently) as ``\\x00`` / ``\\udcxx`` / ``\\U0001f600`` escapes."""
    if text.isascii() and "\0" not in text:
        return text
    return "".join(c if "\0" < c < "\ud800" or "\udfff" < c <= "\uffff" else c.encode("unicode_escape").decode("ascii")
                   for c in text)


def _mat_header(name: bytes, array_class: int, shape: Sequence[int], parts: Sequence[bytes]) -> bytes:
    content = b"".join([struct.pack("=IIII", _MI_UINT32, 8, array_class, 0),
                        _mat_data(_MI_INT32, np.asarray(shape, dtype="=i4").tobytes()),
                        _mat_data(_MI_INT8, name), *parts])
    return struct.pack("=II", _MI_MATRIX, len(content)) + content


