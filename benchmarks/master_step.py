"""Cost of one communication step of our master (`orchestrator.cosim.master`) on a two-FMU loop.

Run: .venv/bin/python benchmarks/master_step.py [--fmu A.fmu [B.fmu]] [--steps N] [--repeats N]
     .venv/bin/python benchmarks/master_step.py --scenario scenarios/paper.toml [--run 0]

Goal (issue 10 item 8): the master's two-FMU step <= 6 us on native FMUs, i.e. the 6 FMI calls of a
closed loop (fmi2SetReal, fmi2DoStep, fmi2GetReal per FMU) plus the master's own work.

Pair mode (default): two C FMUs in a loop, a.out -> b.in and b.out -> a.in (the first Real output
and input of each FMU, by value reference), 1 value each way, both outputs recorded. The FMUs are
``--fmu`` (e.g. the Reference-FMUs' Feedthrough.fmu, see docs/benchmarks.md) or, by default, the
tests' C toy plant (x+ = a x + b u, built with gcc into a temporary folder). Measured, each in the
same process on the same FMUs:
  master      `simulate` per algorithm, output_interval 1 and 100 (recording every point or not)
  cffi        the 6 bare cffi calls per step (no status check): the floor of the master's step
  ctypes      the 6 calls through the library's functions as FMPy's ctypes binding declares them
  FMU2Slave   the 6 calls through FMPy's ``FMU2Slave`` wrappers (setReal / doStep / getReal)

Scenario mode: the master's step on one run of a scenario (e.g. the paper's robot + controller with
saturation blocks and references), and the share of it spent inside FMI calls (``fmu_time_s``).
"sampled" is measured twice where the C kernel is built: in C (`orchestrator.cosim.kernel`, the whole
loop one call; all of it counts as inside FMI calls) and in the Python loop (the reference).

Method: time.perf_counter around whole loops. A master step is (T(N) - T(N/10)) / (0.9 N), T(n) =
wall time of `simulate` for n steps, so instantiation, extraction and result building cancel; each
number is the minimum over --repeats repetitions (the least disturbed one). The report names the
machine (CPU, cores, load average before and after), Python, cffi and FMPy versions.
"""
from __future__ import annotations

import argparse
import ctypes
import dataclasses
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

__all__ = ["main"]


def machine() -> dict:
    """Where the numbers were taken: CPU model, cores, load, versions."""
    import cffi
    import fmpy

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "load_average": os.getloadavg(), "python": platform.python_version(),
            "cffi": cffi.__version__, "fmpy": fmpy.__version__, "platform": platform.platform()}


def _first_real(info, causality: str) -> str:
    reals = sorted((v for v in info.by_causality(causality) if v.type == "Real"), key=lambda v: v.value_reference)
    if not reals:
        raise SystemExit(f"{info.path}: no Real {causality}; a two-FMU loop needs one of each")
    return reals[0].name


def pair_config(fmu_a: str, fmu_b: str, steps: int, algorithm: str, output_interval: int, h: float = 1e-3):
    """Two FMUs in a loop: a's first Real output drives b's first Real input and back."""
    from orchestrator.cosim.config import Connection, FmuInstance, RunConfig
    from orchestrator.cosim.fmu_files import read_fmu_info

    ia, ib = read_fmu_info(fmu_a), read_fmu_info(fmu_b)
    out_a, in_a, out_b, in_b = _first_real(ia, "output"), _first_real(ia, "input"), _first_real(ib, "output"), _first_real(ib, "input")
    return RunConfig(
        run_id=f"bench-{algorithm}", fmus=(FmuInstance("a", fmu_a), FmuInstance("b", fmu_b)),
        connections=(Connection(("a", out_a), ("b", in_b)), Connection(("b", out_b), ("a", in_a))),
        references=(), start_time=0.0, stop_time=steps * h, step_size=h, algorithm=algorithm,
        record=(("a", out_a), ("b", out_b)), order=("a", "b"), output_interval=output_interval)


def master_step_us(config, steps: int, repeats: int) -> tuple[float, float]:
    """(per-step wall time [us], its share inside FMI calls [us]) of `simulate`, by differencing."""
    from orchestrator.cosim.master import simulate

    h = config.step_size
    short = max(steps // 10, 1)
    best_step, fmu_share = float("inf"), float("nan")
    simulate(dataclasses.replace(config, stop_time=config.start_time + short * h))  # warm: extraction, loading
    for _ in range(repeats):
        tic = time.perf_counter()
        simulate(dataclasses.replace(config, stop_time=config.start_time + short * h))
        t_short = time.perf_counter() - tic
        tic = time.perf_counter()
        result = simulate(dataclasses.replace(config, stop_time=config.start_time + steps * h))
        t_long = time.perf_counter() - tic
        step = (t_long - t_short) / (steps - short)
        if step < best_step:
            best_step, fmu_share = step, result.fmu_time_s / steps
    return best_step * 1e6, fmu_share * 1e6


def _loop_us(one_step, steps: int, repeats: int) -> float:
    """Minimum over repeats of the mean time of ``one_step(k)`` over ``steps`` steps [us]."""
    best = float("inf")
    for _ in range(repeats):
        tic = time.perf_counter()
        one_step(steps)
        best = min(best, (time.perf_counter() - tic) / steps)
    return best * 1e6


def baselines_us(fmu_a: str, fmu_b: str, steps: int, repeats: int) -> dict[str, float]:
    """The 6 calls per step with nothing else: bare cffi, FMPy's ctypes functions, FMU2Slave wrappers."""
    from fmpy.fmi2 import FMU2Slave

    from orchestrator.cosim import fmi2_cffi
    from orchestrator.cosim.fmu_files import extract_fmu

    h = 1e-3
    results: dict[str, float] = {}
    pairs = []
    for name, path in (("a", fmu_a), ("b", fmu_b)):
        info, unzip_dir = extract_fmu(path)
        pairs.append((name, info, unzip_dir, info.variable(_first_real(info, "input")).value_reference,
                      info.variable(_first_real(info, "output")).value_reference))

    # bare cffi: the master's own binding, no status check
    ffi = fmi2_cffi.ffi
    callbacks = fmi2_cffi.callback_functions()
    insts = []
    for name, info, unzip_dir, vr_in, vr_out in pairs:
        inst = fmi2_cffi.Fmi2Instance(f"cffi-{name}", info, unzip_dir)
        inst.instantiate(callbacks)
        inst.call("fmi2SetupExperiment", 0, 0.0, 0.0, 0, 0.0)
        inst.call("fmi2EnterInitializationMode")
        inst.call("fmi2ExitInitializationMode")
        inst.initialized = True
        insts.append((inst, ffi.new("unsigned int[1]", [vr_in]), ffi.new("unsigned int[1]", [vr_out]), ffi.new("double[1]")))
    (ia, vin_a, vout_a, buf_a), (ib, vin_b, vout_b, buf_b) = insts
    ca, cb = ia.component, ib.component
    sa, da, ga, sb, db, gb = ia._set_real, ia._do_step, ia._get_real, ib._set_real, ib._do_step, ib._get_real
    clock = [0]

    def bare_cffi(n):
        k0 = clock[0]
        for k in range(k0, k0 + n):
            t = k * h
            sa(ca, vin_a, 1, buf_b); da(ca, t, h, 1); ga(ca, vout_a, 1, buf_a)
            sb(cb, vin_b, 1, buf_a); db(cb, t, h, 1); gb(cb, vout_b, 1, buf_b)
        clock[0] = k0 + n

    results["cffi (6 bare calls)"] = _loop_us(bare_cffi, steps, repeats)
    for inst, *_ in insts:
        inst.release()

    # FMPy: its ctypes functions, then its FMU2Slave wrappers
    slaves = []
    for name, info, unzip_dir, vr_in, vr_out in pairs:
        slave = FMU2Slave(guid=info.guid, unzipDirectory=unzip_dir, modelIdentifier=info.model_identifier,
                          instanceName=f"fmpy-{name}")
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        slaves.append((slave, vr_in, vr_out))
    (pa, in_a, out_a), (pb, in_b, out_b) = slaves
    va, vb = (ctypes.c_uint * 1)(in_a), (ctypes.c_uint * 1)(in_b)
    wa, wb = (ctypes.c_uint * 1)(out_a), (ctypes.c_uint * 1)(out_b)
    xa, xb = (ctypes.c_double * 1)(), (ctypes.c_double * 1)()
    fa, fb = pa.dll, pb.dll
    clock = [0]

    def bare_ctypes(n):
        k0 = clock[0]
        for k in range(k0, k0 + n):
            t = k * h
            fa.fmi2SetReal(pa.component, va, 1, xb); fa.fmi2DoStep(pa.component, t, h, 1); fa.fmi2GetReal(pa.component, wa, 1, xa)
            fb.fmi2SetReal(pb.component, vb, 1, xa); fb.fmi2DoStep(pb.component, t, h, 1); fb.fmi2GetReal(pb.component, wb, 1, xb)
        clock[0] = k0 + n

    def wrappers(n):
        k0 = clock[0]
        ya = yb = 0.0
        for k in range(k0, k0 + n):
            t = k * h
            pa.setReal([in_a], [yb]); pa.doStep(t, h); ya = pa.getReal([out_a])[0]
            pb.setReal([in_b], [ya]); pb.doStep(t, h); yb = pb.getReal([out_b])[0]
        clock[0] = k0 + n

    results["ctypes (6 calls, FMPy's declarations)"] = _loop_us(bare_ctypes, steps, repeats)
    results["FMPy FMU2Slave (6 wrapper calls)"] = _loop_us(wrappers, max(steps // 4, 1), repeats)
    for p, *_ in slaves:
        p.terminate()
        p.freeInstance()
    return results


def _c_toy(work: Path) -> str:
    sys.path.insert(0, str(ROOT / "tests"))
    from toy_fmus import build_c_toy, have_c_compiler

    if not have_c_compiler():
        raise SystemExit("no gcc: pass two native FMUs with --fmu A.fmu B.fmu")
    return str(build_c_toy(work))


def _loops(algorithm: str) -> list[tuple[str, bool]]:
    """The loops measured: "sampled" in C (`orchestrator.cosim.kernel`, when it is built) and in Python."""
    from orchestrator.cosim.kernel import kernel_library

    if algorithm != "sampled" or kernel_library() is None:
        return [("", False)]
    return [(" (C kernel)", True), (" (Python loop)", False)]


class _kernel:
    """``with _kernel(flag):`` the sampled loop in C (True) or in Python (False)."""

    def __init__(self, use: bool):
        self.use = use

    def __enter__(self):
        from orchestrator.cosim.algorithms import Sampled

        self.before, Sampled.use_kernel = Sampled.use_kernel, self.use

    def __exit__(self, *exc):
        from orchestrator.cosim.algorithms import Sampled

        Sampled.use_kernel = self.before


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--fmu", nargs="+", metavar="FMU", help="one or two native FMUs (default: the tests' C toy plant)")
    parser.add_argument("--scenario", help="measure one run of this scenario instead of a pair")
    parser.add_argument("--run", type=int, default=0, help="index of the scenario's run (default 0)")
    parser.add_argument("--fmu-dir", default=str(ROOT / "fmus"), help="FMU folder for --scenario")
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", help="also write the numbers to this file")
    args = parser.parse_args(argv)
    os.environ.setdefault("EYECOSIM_FMU_CACHE", tempfile.mkdtemp(prefix="eyecosim-bench-cache-"))
    report = {"machine_before": machine(), "steps": args.steps, "repeats": args.repeats, "master_us": {}}
    if args.scenario:
        from orchestrator.sweep.pipeline import prepare

        config = prepare(args.scenario, args.fmu_dir).runs[args.run]
        config = dataclasses.replace(config, stop_time=config.start_time + args.steps * config.step_size)
        report["scenario"] = {"path": args.scenario, "run": config.run_id, "algorithm": config.algorithm,
                              "fmus": [f.path for f in config.fmus]}
        for label, use_kernel in _loops(config.algorithm):
            with _kernel(use_kernel):
                step, inside = master_step_us(config, args.steps, args.repeats)
            report["master_us"][config.algorithm + label] = {"step": step, "inside_fmi_calls": inside}
    else:
        with tempfile.TemporaryDirectory(prefix="master-step-") as work:
            fmus = args.fmu or [_c_toy(Path(work))]
            fmu_a, fmu_b = fmus[0], fmus[-1]
            report["fmus"] = [fmu_a, fmu_b]
            for algorithm in ("gauss-seidel", "jacobi", "sampled"):
                for interval in (1, 100):
                    config = pair_config(fmu_a, fmu_b, args.steps, algorithm, interval)
                    for label, use_kernel in _loops(algorithm):
                        with _kernel(use_kernel):
                            step, inside = master_step_us(config, args.steps, args.repeats)
                        report["master_us"][f"{algorithm}{label}, output_interval {interval}"] = {
                            "step": step, "inside_fmi_calls": inside}
            report["baselines_us"] = baselines_us(fmu_a, fmu_b, args.steps, args.repeats)
    report["machine_after"] = {"load_average": os.getloadavg()}
    m = report["machine_before"]
    print(f"machine: {m['cpu']}, {m['cores']} cores, load {m['load_average'][0]:.2f} before, "
          f"{report['machine_after']['load_average'][0]:.2f} after; Python {m['python']}, cffi {m['cffi']}, FMPy {m['fmpy']}")
    print(f"FMUs: {', '.join(report.get('fmus', report.get('scenario', {}).get('fmus', [])))}")
    print(f"{'case':<44} {'us/step':>9} {'inside FMI calls':>17}")
    for case, numbers in report["master_us"].items():
        print(f"master, {case:<36} {numbers['step']:9.2f} {numbers['inside_fmi_calls']:17.2f}")
    for case, value in report.get("baselines_us", {}).items():
        print(f"{case:<44} {value:9.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
