"""How long the scenario checks take on long lists, and how large their report is (issue 20, item 4).

    .venv/bin/python benchmarks/scenario_checks.py

For n = 10³, 3·10⁴, 10⁶ record names: reading the TOML (tomllib), `parse_scenario` on n duplicates of
one name (refused), and `check_against_model_descriptions` on n unknown variable names (refused), with
the report's size and the process's peak resident memory. Before (eaa7583): 10³ unknown names 1 s,
3·10⁴ 26 s, 10⁶ no answer in 120 s; 10⁶ duplicates 49 s, 1 GB, a 135 MB report.
"""
from __future__ import annotations

import resource
import time
import tomllib

from orchestrator.scenario import ScenarioError, check_against_model_descriptions, expand_runs, parse_scenario

_TEXT = """
[simulation]
stop_time = 1.0
step_size = 0.001
record = [{record}]
[fmus.plant]
fmu = "DiamondRobot"
"""


def _refused(call) -> tuple[float, int]:
    started = time.perf_counter()
    try:
        call()
    except ScenarioError as exc:
        return time.perf_counter() - started, len(str(exc))
    raise AssertionError("not refused")


def main() -> None:
    variables = {f"y{i}": ("output", "Real") for i in range(100)}
    print("n, read TOML [s], duplicates: check [s], report [bytes], unknown: check [s], report [bytes], peak RSS [MB]")
    for n in (1_000, 30_000, 1_000_000):
        duplicates = _TEXT.format(record=", ".join(['"plant.y1"'] * n))
        started = time.perf_counter()
        tomllib.loads(duplicates)
        reading = time.perf_counter() - started
        dup_s, dup_bytes = _refused(lambda: parse_scenario(duplicates, "bench.toml", check_files=False))
        unknown = parse_scenario(_TEXT.format(record=", ".join(f'"plant.q{i}"' for i in range(n))), "bench.toml",
                                 check_files=False)
        runs = expand_runs(unknown)
        unk_s, unk_bytes = _refused(lambda: check_against_model_descriptions(runs, lambda path: variables))
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"{n}, {reading:.2f}, {dup_s:.2f}, {dup_bytes}, {unk_s:.2f}, {unk_bytes}, {peak:.0f}")


if __name__ == "__main__":
    main()
