"""The C kernel (sampled and Gauss-Seidel loops) built with AddressSanitizer + UBSan (every finding fatal) and
driven by the paper loop on the native FMUs and by failing C FMUs, in a subprocess (the sanitizer runtime preloaded into
Python): no report, and the same numbers and errors as the Python loop."""
from __future__ import annotations

import dataclasses
import os
import pickle
import subprocess
import sys
from pathlib import Path

import pytest
from toy_fmus import build_c_toy, have_c_compiler

from orchestrator.cosim.config import Connection, FmuInstance, RunConfig

ROOT = Path(__file__).resolve().parent.parent
pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not have_c_compiler(), reason="the kernel is compiled with the system C compiler")]

CHILD = r"""
import pickle, sys
from orchestrator.cosim import algorithms, kernel, kernel_cache
kernel_cache.FLAGS = kernel_cache.FLAGS + ("-g", "-fno-omit-frame-pointer", "-fsanitize=address,undefined",
                                           "-fno-sanitize-recover=all")
assert kernel.kernel_problem() is None, kernel.kernel_problem()
from orchestrator.cosim.master import run_safely
used = []

def counted(original):
    def run_in_c(run, *segment):
        used.append(None)  # the C loop raises for a failing run; None stays then
        used[-1] = original(run, *segment)
        return used[-1]
    return run_in_c
kernel.run_sampled, kernel.run_gauss_seidel = counted(kernel.run_sampled), counted(kernel.run_gauss_seidel)

def outcome(config, use_kernel):
    algorithms.Sampled.use_kernel = algorithms.GaussSeidel.use_kernel = use_kernel
    result = run_safely(config)
    data = None if result.time is None else [result.time.tobytes()] + [v.tobytes() for v in result.signals.values()]
    return result.status, result.error, data

configs = pickle.load(open(sys.argv[1], "rb"))
for config in configs:
    compiled, python = outcome(config, True), outcome(config, False)
    assert compiled == python, (config.run_id, compiled[:2], python[:2])
    print(config.run_id, compiled[0])
assert len(used) == len(configs) and False not in used, used  # every run went through the sanitized C loop
print("ok", len(configs))
"""


def _sanitizer_runtime() -> str | None:
    from fmibuild.native import c_compiler

    found = subprocess.run([c_compiler(), "-print-file-name=libasan.so"], capture_output=True, text=True).stdout.strip()
    return found if os.path.isabs(found) and os.path.isfile(found) else None


def _runs(tmp_path) -> list[RunConfig]:
    ctoy = str(build_c_toy(tmp_path))
    failing = RunConfig(
        run_id="two-failing", algorithm="sampled", start_time=0.0, stop_time=1.0, step_size=0.1,
        fmus=(FmuInstance("left", ctoy, {"fail_time": 0.5}), FmuInstance("right", ctoy, {"fail_time": 0.5, "fail_status": 2.0})),
        connections=(Connection(("left", "y"), ("right", "u")), Connection(("right", "y"), ("left", "u"))), references=())
    runs = [failing, dataclasses.replace(failing, run_id="two-failing-gs", algorithm="gauss-seidel")]
    if (ROOT / "fmus" / "DiamondRobot.fmu").is_file():
        from orchestrator.sweep.pipeline import prepare

        paper = [r for r in prepare(ROOT / "scenarios" / "paper.toml").runs if r.labels.get("saturation") == "1.5"
                 and r.labels.get("plant") in ("nominal", "pert07") and r.labels.get("controller") in ("PID", "MuReduced")]
        runs += paper + [dataclasses.replace(r, run_id=r.run_id + "-gs", algorithm="gauss-seidel") for r in paper[:2]]
    return runs


def test_the_kernel_under_sanitizers_gives_the_python_loop_s_results(tmp_path):
    runtime = _sanitizer_runtime()
    if runtime is None:
        pytest.skip("the compiler has no AddressSanitizer runtime")
    runs = _runs(tmp_path)
    (tmp_path / "runs.pkl").write_bytes(pickle.dumps(runs))
    env = {**os.environ, "LD_PRELOAD": runtime, "XDG_CACHE_HOME": str(tmp_path / "cache"),
           "EYECOSIM_FMU_CACHE": str(tmp_path / "fmu-cache"), "PYTHONPATH": str(ROOT),
           "ASAN_OPTIONS": "detect_leaks=0:halt_on_error=1", "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1"}
    done = subprocess.run([sys.executable, "-c", CHILD, str(tmp_path / "runs.pkl")], capture_output=True, text=True,
                          env=env, timeout=600, cwd=ROOT)
    report = done.stdout + done.stderr
    assert done.returncode == 0, report[-4000:]
    assert "runtime error" not in report and "Sanitizer" not in report, report[-4000:]
    assert done.stdout.splitlines()[:2] == ["two-failing failed", "two-failing-gs failed"]
    assert f"ok {len(runs)}" in done.stdout
