"""Run ``eyecosim run`` N times in a row and count the exit codes (issue 11 item 12).

    .venv/bin/python benchmarks/repeat_run.py [-n 200] [--scenario scenarios/paper.toml]
                                              [--out /tmp/repeat-run] [-- extra eyecosim run args]

Each run is a fresh process writing into the same ``--out`` (results are replaced each time); its exit
code is recorded and, for a non-zero one, the last lines of its stderr are kept in
``OUT/failures/<i>.log``. Prints one line per 10 runs and a final histogram of exit codes; exits 1
when any run did not exit 0. A paper run of 3 s exited 134 (``corrupted double-linked list``) in
about 11 % of runs before every run went to a worker process.
"""
from __future__ import annotations

import argparse
import collections
import subprocess
import sys
import time
from pathlib import Path

__all__ = ["main"]

ROOT = Path(__file__).resolve().parent.parent


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-n", type=int, default=200, help="number of consecutive runs (default 200)")
    parser.add_argument("--scenario", default=str(ROOT / "scenarios" / "paper.toml"))
    parser.add_argument("--out", default="/tmp/eyecosim-repeat-run")
    parser.add_argument("extra", nargs="*", help="more arguments for eyecosim run (after --)")
    args = parser.parse_args(argv)
    out = Path(args.out)
    (out / "failures").mkdir(parents=True, exist_ok=True)
    command = [sys.executable, "-m", "orchestrator", "run", args.scenario, "--out", str(out / "result"),
               *args.extra]
    codes: collections.Counter[int] = collections.Counter()
    start = time.monotonic()
    for index in range(1, args.n + 1):
        done = subprocess.run(command, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        codes[done.returncode] += 1
        if done.returncode != 0:
            (out / "failures" / f"{index}.log").write_text("\n".join(done.stderr.splitlines()[-20:]) + "\n")
        if index % 10 == 0 or index == args.n:
            print(f"{index}/{args.n} runs, exit codes {dict(sorted(codes.items()))}, "
                  f"{time.monotonic() - start:.0f} s", flush=True)
    print(f"exit codes over {args.n} consecutive runs: " +
          ", ".join(f"{code}: {count}" for code, count in sorted(codes.items())))
    return 0 if set(codes) == {0} else 1


if __name__ == "__main__":
    sys.exit(main())
