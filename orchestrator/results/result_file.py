"""``results.h5``: the sweep's one result file, made of the run store's files, and read back for exports.

Each successful run's signals are written once, into its run file ``store/<entry>.h5``
(`orchestrator.results.run_file`, written as the run comes back). ``results.h5`` holds, per run in
``/runs/<run_id>``, an HDF5 external link to that file's root group (h5py, MATLAB's ``h5read``, pandas
through h5py follow it: ``f["runs/<id>/plant.y1"]`` reads the stored dataset), or, for a failed run or
one the store could not hold, the group itself in the same layout. Root attributes: ``scenario``,
``store_format``, ``eyecosim`` (the version that wrote it) and ``run_order`` (JSON: the run ids in
sweep order). Nothing is re-encoded: the result is the store.

`read_results(folder)` gives the runs back in sweep order as `RunResult`s for the MAT and CSV
exports (`eyecosim export`), refusing a folder written by another eyecosim version with both named.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Iterator, Mapping, Sequence

from fmibuild.atomic import atomic_path
from orchestrator.cosim.config import RunConfig, RunResult

from .run_file import RUN_FILE_FORMAT, RunFileError, eyecosim_version, hdf5_text, read_run_group, write_run_group

__all__ = ["ResultFileError", "write_results_h5", "read_results", "result_version"]


class ResultFileError(ValueError):
    """A result folder that cannot be read back: missing, damaged, or written by another version."""


def write_results_h5(path: str | os.PathLike, results: Sequence[RunResult], stored: Mapping[str, str],
                     configs: Sequence[RunConfig] | None = None, attributes: Mapping[str, str] | None = None,
                     signals: bool = True, store_prefix: str = "") -> Path:
    """``results.h5`` at ``path``: a link per run in ``stored`` (run id -> its run file, relative to
    ``path``'s folder; for spooled results their own entry, ``store_prefix`` + its name), the whole
    group for every other run; atomically."""
    import h5py

    from .export import ExportError, config_json

    by_id = {c.run_id: c for c in configs} if isinstance(configs, (list, tuple)) else None
    with atomic_path(path) as temporary:
        with h5py.File(temporary, "w") as h5:
            for key, value in (attributes or {}).items():
                h5.attrs[key] = hdf5_text(value)
            h5.attrs["store_format"] = RUN_FILE_FORMAT
            h5.attrs["eyecosim"] = eyecosim_version()
            h5.attrs["run_order"] = hdf5_text(_json_ids(results))
            runs = h5.create_group("runs")
            for result, entry in _with_stored(results, stored, store_prefix):
                if "/" in result.run_id or result.run_id in (".", ""):
                    raise ExportError(f"run id {result.run_id!r} cannot be an HDF5 group name")
                if entry is not None:
                    runs[result.run_id] = h5py.ExternalLink(entry, "/")
                    continue
                config = by_id.get(result.run_id) if by_id is not None else None
                write_run_group(runs.create_group(result.run_id), result, config_json=config_json(config),
                                signals=signals)
    return Path(path)


def _json_ids(results) -> str:
    """``json.dumps([r.run_id for r in results], ensure_ascii=False)``, built without the list of ids
    (the text only: a spooled sweep's memory at its end grows by the text, not by an object a run)."""
    import io

    text = io.StringIO()
    text.write("[")
    for index, result in enumerate(results):
        text.write((", " if index else "") + json.dumps(result.run_id, ensure_ascii=False))
    text.write("]")
    return text.getvalue()


def _with_stored(results, stored: Mapping[str, str], prefix: str):
    """(result, its run file relative to results.h5 or None) in sweep order; spooled results
    (`orchestrator.sweep.spool.SpooledResults`) carry their store entry's name (``prefix`` + name)."""
    if hasattr(results, "with_stored"):
        for result, name in results.with_stored():
            yield result, (prefix + name if name is not None else None)
        return
    for result in results:
        yield result, stored.get(result.run_id)


def result_version(path: str | os.PathLike) -> str:
    """The eyecosim version that wrote a ``results.h5`` ('unknown' when it does not say)."""
    import h5py

    with h5py.File(path, "r") as h5:
        value = h5.attrs.get("eyecosim", "unknown")
        return value.decode("utf-8", "replace") if isinstance(value, bytes) else str(value)


def read_results(folder: str | os.PathLike, signals: bool = True) -> Iterator[RunResult]:
    """The runs of a sweep folder's ``results.h5`` in sweep order; `ResultFileError` when the file is
    missing or damaged, or was written by another eyecosim version (both versions named)."""
    import h5py

    path = Path(folder) / "results.h5"
    if not path.is_file():
        raise ResultFileError(f"'{folder}' holds no results.h5: not the folder of an eyecosim sweep")
    try:
        h5 = h5py.File(path, "r")
    except OSError as exc:
        raise ResultFileError(f"'{path}' cannot be read: {exc}") from None
    with h5:
        written_by, ours = str(h5.attrs.get("eyecosim", "unknown")), eyecosim_version()
        if written_by != ours or h5.attrs.get("store_format") != RUN_FILE_FORMAT:
            raise ResultFileError(f"'{path}' was written by eyecosim {written_by} (store format "
                                  f"{h5.attrs.get('store_format', 'unknown')}); this is eyecosim {ours} "
                                  f"(store format {RUN_FILE_FORMAT}): export it with eyecosim {written_by}, or "
                                  f"rerun the sweep with this version")
        try:
            order = json.loads(h5.attrs["run_order"])
            for run_id in order:
                _, result = read_run_group(h5["runs"][run_id], f"{path}:/runs/{run_id}", signals)
                yield result
        except (KeyError, ValueError, RunFileError, OSError) as exc:
            raise ResultFileError(f"'{path}' is damaged or incomplete: {exc}") from None
