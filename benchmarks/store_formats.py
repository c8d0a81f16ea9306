"""HDF5 against Parquet for the result store: write time and size of a sweep's signals, lossless float64.

Reads the runs of a finished sweep folder (``DIR/results.h5``), then writes the same signals
(a) as the run store does: one HDF5 run file per run, a dataset per signal, byte shuffle + deflate
at several levels; (b) as one Parquet file in long format (run_id, time, one column per signal),
BYTE_STREAM_SPLIT + zstd or deflate, row group per run batch (pyarrow, if importable). Prints one
line per variant: seconds to write, MB on disk, and whether it reads back bit for bit.

    python benchmarks/store_formats.py results/paper   # after: eyecosim sweep scenarios/paper.toml --out results/paper
"""
from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np


def _size(path: Path) -> float:
    if path.is_file():
        return path.stat().st_size / 1e6
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) / 1e6


def hdf5_variant(results, folder: Path, level: int) -> tuple[float, float]:
    import orchestrator.results.run_file as run_file

    run_file.DEFLATE_LEVEL = level
    folder.mkdir()
    start = time.perf_counter()
    for index, result in enumerate(results):
        run_file.write_run_file(folder / f"{index}.h5", result)
    seconds = time.perf_counter() - start
    _, back = run_file.read_run_file(folder / "0.h5")
    assert all(back.signals[k].tobytes() == v.tobytes() for k, v in results[0].signals.items())
    return seconds, _size(folder)


def parquet_variant(results, path: Path, compression: str, level: int | None) -> tuple[float, float]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    names = list(results[0].signals)
    start = time.perf_counter()
    writer = None
    for batch in range(0, len(results), 16):
        chunk = results[batch:batch + 16]
        columns = {"run_id": pa.array(np.repeat([r.run_id for r in chunk], [len(r.time) for r in chunk])),
                   "time": pa.array(np.concatenate([r.time for r in chunk]))}
        for name in names:
            columns[name] = pa.array(np.concatenate([r.signals[name] for r in chunk]))
        table = pa.table(columns)
        if writer is None:
            writer = pq.ParquetWriter(path, table.schema, compression=compression, compression_level=level,
                                      use_byte_stream_split=["time", *names], use_dictionary=["run_id"])
        writer.write_table(table)
    writer.close()
    seconds = time.perf_counter() - start
    back = pq.read_table(path, columns=[names[0]]).column(0).to_numpy()
    assert back[:len(results[0].time)].tobytes() == results[0].signals[names[0]].tobytes()
    return seconds, _size(path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="a finished sweep's output folder")
    args = parser.parse_args()
    from orchestrator.results.result_file import read_results

    results = [r for r in read_results(args.folder) if r.status == "ok"]
    raw = sum((1 + len(r.signals)) * len(r.time) * 8 for r in results) / 1e6
    print(f"{len(results)} runs, {raw:.1f} MB of float64 (time + signals)")
    work = Path(tempfile.mkdtemp(prefix="store-formats-"))
    try:
        for level in (1, 4, 9):
            seconds, size = hdf5_variant(results, work / f"h5-{level}", level)
            print(f"HDF5 run files, shuffle+deflate {level}: {seconds:.2f} s, {size:.1f} MB")
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            print("Parquet: pyarrow is not installed (pip install pyarrow)")
            return
        for compression, level in (("zstd", 1), ("zstd", 9), ("gzip", 1)):
            seconds, size = parquet_variant(results, work / f"{compression}{level}.parquet", compression, level)
            print(f"Parquet, BYTE_STREAM_SPLIT+{compression} {level}: {seconds:.2f} s, {size:.1f} MB")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
