"""``eyecosim export D --mat --csv``: the MAT file and per-run CSVs of a finished sweep, from its store.

The runs are read back from ``D/results.h5`` (`orchestrator.results.result_file.read_results`, which
refuses a folder written by another eyecosim version, naming both) and written by the same writers a
sweep's ``--mat`` / ``--csv`` use, so the files are byte for byte those the sweep would have written
(the MAT header's creation time aside). Each file is written atomically; ``manifest.json`` is then
rewritten (atomically) to list them. A write that fails (a full disk) names the file, and the files
already there stay whole.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

from .export import run_csv_name, write_manifest, write_run_csvs
from .mat import write_mat
from .result_file import ResultFileError, read_results
from .write_errors import write_or_name

__all__ = ["ResultFileError", "export_folder"]


def export_folder(folder: str | os.PathLike, *, mat: bool = False, csv: bool = False) -> list[Path]:
    """Write ``folder/results.mat`` and/or ``folder/runs/<run_id>.csv``; returns the files written."""
    folder = Path(folder)
    results = list(read_results(folder))  # refuses another version before anything is written
    if any(r.status == "ok" and r.time is None for r in results):
        raise ResultFileError(f"'{folder}' was written with --signals none: it holds no signals to export "
                              f"(rerun the sweep without --signals none)")
    written: list[Path] = []
    csv_files: dict[str, str] = {}
    if mat:
        written.append(write_or_name(folder / "results.mat", lambda path: (write_mat(results, path), path)[1]))
    if csv:
        items = []
        for result in results:
            if result.status == "ok":
                name = run_csv_name(result.run_id)
                items.append((result, folder / "runs" / name))
                csv_files[result.run_id] = f"runs/{name}"
        written.extend(write_or_name(folder / "runs", lambda _: write_run_csvs(items)))
    _update_manifest(folder, written, csv_files)
    return written


def _update_manifest(folder: Path, written: list[Path], csv_files: dict[str, str]) -> None:
    path = folder / "manifest.json"
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return  # no manifest to keep up to date
    files = set(manifest.get("files", []))
    files.update(p.relative_to(folder).as_posix() for p in written)
    manifest["files"] = sorted(files)
    for run in manifest.get("runs", []):
        if run.get("run_id") in csv_files:
            run["csv"] = csv_files[run["run_id"]]
    write_or_name(path, lambda target: write_manifest(target, manifest))
