"""Wall time, memory and disk of an N-robot Monte Carlo sweep through `eyecosim sweep` (execution + store + aggregate).

The scenario is scenarios/paper.toml with its sweep replaced by one controller (MuReduced), the
plant axis ``monte_carlo:N:seed`` (N robots with every perturbation factor uniform in [0.9, 1.1]),
no saturation and the 0.1 rad step on channel 1 (φ): N runs of 3 s at h = 1 ms (3000 steps), the
built FMUs of ``fmus/`` (``eyecosim build``). Reports the command's total wall time, the execution
time it prints, the workers' CPU time, and the worst / p95 of the overshoot and settling time from
``aggregate.csv``.

Also reports the peak resident memory (the command's process and its largest worker) and the output
folder's size on disk. ``--signals none`` stores the numbers only; ``--stop-after S`` first runs the
sweep as a subprocess, stops it with SIGINT after S seconds, then reruns it and reports how many runs
were resumed (a stopped study resumes).

Run: .venv/bin/python benchmarks/monte_carlo.py [-n 1000] [--seed 2021] [-j 2] [--fmu-dir fmus]
     [--out DIR] [--csv] [--signals none] [--stop-after S] [--scheduler ADDRESS | --local-cluster]
``--local-cluster`` starts a Dask LocalCluster of -j worker processes (1 thread each) and runs the
sweep on it through ``--scheduler``.
"""
from __future__ import annotations

import argparse
import csv
import re
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

__all__ = ["monte_carlo_scenario", "main"]


def monte_carlo_scenario(n: int, seed: int, controller: str = "MuReduced") -> str:
    """The paper scenario's text with a Monte Carlo sweep of ``n`` robots for one controller."""
    text = (ROOT / "scenarios" / "paper.toml").read_text(encoding="utf-8")
    head, found, _ = text.partition("\n[sweep]\n")
    if not found:
        raise ValueError("scenarios/paper.toml: no [sweep] table to replace")
    head = re.sub(r'name = "paper"', 'name = "monte_carlo"', head, count=1)
    return (head + "\n[sweep]\n"
            f'controller = ["{controller}"]\n'
            f'plant = "monte_carlo:{n}:{seed}"\n'
            'saturation = ["none"]\n'
            'reference = ["step_phi"]\n')


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-n", type=int, default=1000, help="number of robots (default 1000)")
    parser.add_argument("--seed", type=int, default=2021)
    parser.add_argument("-j", "--jobs", type=int, default=2)
    parser.add_argument("--fmu-dir", default=str(ROOT / "fmus"))
    parser.add_argument("--out", default=None, help="output folder (default: a temporary one, removed)")
    parser.add_argument("--csv", action="store_true", help="also write a CSV per run")
    parser.add_argument("--signals", choices=("all", "none"), default="all")
    parser.add_argument("--stop-after", type=float, default=None, metavar="S",
                        help="first stop a run of the sweep with SIGINT after S seconds, then resume it")
    parser.add_argument("--scheduler", default=None, help="a Dask scheduler address instead of -j")
    parser.add_argument("--local-cluster", action="store_true",
                        help="start a Dask LocalCluster of -j workers and run on it")
    args = parser.parse_args(argv)
    if args.local_cluster:
        from distributed import LocalCluster

        with LocalCluster(n_workers=args.jobs, threads_per_worker=1, processes=True,
                          dashboard_address=None, silence_logs=40) as cluster:
            rest = [a for a in (argv if argv is not None else sys.argv[1:]) if a != "--local-cluster"]
            return main([*rest, "--scheduler", cluster.scheduler_address])

    from orchestrator.cli.main import main as eyecosim

    work = Path(tempfile.mkdtemp(prefix="eyecosim-mc-"))
    try:
        scenario = work / "monte_carlo.toml"
        scenario.write_text(monte_carlo_scenario(args.n, args.seed), encoding="utf-8")
        out = Path(args.out) if args.out else work / "out"
        command = ["sweep", str(scenario), "--out", str(out), "--fmu-dir", args.fmu_dir, "--signals", args.signals]
        command += ["--scheduler", args.scheduler] if args.scheduler else ["-j", str(args.jobs)]
        command += ["--csv"] if args.csv else []
        if args.stop_after is not None:
            _stop_after(command, args.stop_after)
        else:
            command.append("--fresh")
        cpu_before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        status = eyecosim(command)
        wall = time.perf_counter() - start
        cpu_after = resource.getrusage(resource.RUSAGE_CHILDREN)
        worker_cpu = (cpu_after.ru_utime - cpu_before.ru_utime) + (cpu_after.ru_stime - cpu_before.ru_stime)
        print(f"\nmonte carlo: {args.n} robots, eyecosim {' '.join(command[2:])}", file=sys.stderr)
        print(f"exit status {status}; total wall time {wall:.1f} s (execution, export, metrics, aggregate); "
              f"worker CPU {'not measured (Dask workers)' if args.scheduler else f'{worker_cpu:.1f} s'}",
              file=sys.stderr)
        own, child = (resource.getrusage(w).ru_maxrss / 1024 for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
        disk = sum(p.stat().st_blocks * 512 for p in out.rglob("*") if p.is_file()) / 1e6
        print(f"peak resident memory: {own:.0f} MB (this process), {child:.0f} MB (largest worker); "
              f"on disk: {disk:.1f} MB in {out}", file=sys.stderr)
        aggregate = out / "aggregate.csv"
        if aggregate.is_file():
            with open(aggregate, newline="") as handle:
                for row in csv.DictReader(handle):
                    if row["channel"] == "phi" and row["metric"] in ("overshoot_pct", "settling_time_s", "iae"):
                        print(f"  {row['controller']} {row['channel']} {row['metric']}: n={row['n']} "
                              f"failed={row['failed']} worst={row['worst']} mean={row['mean']} "
                              f"p95={row['p95']} p99={row['p99']}", file=sys.stderr)
        return status
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _stop_after(command: list[str], seconds: float) -> None:
    """Run the sweep as a subprocess and stop it with SIGINT after ``seconds`` (a stopped study)."""
    import signal
    import subprocess

    process = subprocess.Popen([sys.executable, "-m", "orchestrator", *command, "--fresh"], cwd=ROOT,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    time.sleep(seconds)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=300)
    print(f"stopped after {seconds:.0f} s (exit {process.returncode}): {err.strip().splitlines()[-1:]}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
