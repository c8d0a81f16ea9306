"""The master algorithms, one class each behind the `Algorithm` protocol: `GaussSeidel`, `Jacobi`,
`Sampled` (`RunConfig.algorithm`, `ALGORITHM_CLASSES` by name). Each steps the instances of a
`run_state.RunState` from t_0 to t_N on the integer grid t_k = t0 + k·h and calls the observers; the
exchange, the FMI calls and the recording are the run state's (`orchestrator.cosim.run_state`). An
algorithm knows nothing of the master. Gauss-Seidel and sampled try the C kernel first
(`orchestrator.cosim.kernel`, one way to step the same run state) and step in Python when it cannot run;
``RunState.loop`` says which loop ran and why."""
from __future__ import annotations

import math
import time as _time
from typing import Protocol

from . import kernel
from .fmi2_cffi import FmiCallError, FmiFailure
from .run_state import RunState

__all__ = ["Algorithm", "GaussSeidel", "Jacobi", "Sampled", "ALGORITHM_CLASSES"]


class Algorithm(Protocol):
    """How a run steps its instances from t_0 to t_N and when the observers see the values."""

    name: str
    # direct-feedthrough outputs are recorded with the inputs (the value applied from t_k on)
    feedthrough_at_point: bool

    def after_initialization(self, run: RunState) -> None:
        """Observer calls right after the initial exchange (its outputs are already given)."""

    def run(self, run: RunState) -> None:
        """Steps k = 0 … N-1 with the observer calls, then the final exchange of the inputs at t_N."""


class GaussSeidel:
    """In order, each instance gets its inputs from the latest outputs, steps, and is read at t_{k+1}."""

    name = "gauss-seidel"
    feedthrough_at_point = False
    #: a run may stop after any step and go on from a saved state (`steps`, `finish`; cosim.checkpoint)
    resumable = True
    #: run the steps in C when `orchestrator.cosim.kernel` can (same calls, same numbers); False: in Python
    use_kernel = True

    def after_initialization(self, run: RunState) -> None:
        pass

    def run(self, run: RunState) -> None:
        self.steps(run, 0, run.n_steps)
        self.finish(run)

    def finish(self, run: RunState) -> None:
        """The final exchange: the inputs at t_N (recorded, not stepped)."""
        for inst in run.instances:
            run.exchange(inst, run.n_steps)
        if run.n_steps % run.interval == 0:
            run.inputs_at(run.n_steps // run.interval)

    def steps(self, run: RunState, k_begin: int, k_end: int) -> None:
        """Steps k = k_begin … k_end-1 (in C when the kernel can)."""
        run.loop = "Python: the C kernel is switched off for gauss-seidel (use_kernel = False)"
        if self.use_kernel and kernel.run_gauss_seidel(run, k_begin, k_end):
            return
        instances, flat, act = run.instances, run.flat, run.act
        t0, h, interval = run.t0, run.h, run.interval
        perf, isfinite = _time.perf_counter, math.isfinite
        fmu_time = 0.0
        for k in range(k_begin, k_end):
            t = t0 + k * h
            t_next = t0 + (k + 1) * h
            failures: list[FmiFailure] = []
            for inst in instances:
                for tgt, src in inst.copies:  # the exchange (run.exchange), inline
                    flat[tgt] = flat[src]
                if inst.actions:
                    act(inst, k)
                tic = perf()
                try:
                    if inst.n_in:
                        status = inst.set_inputs()
                        if status:
                            inst.raise_for("fmi2SetReal", status)
                    status = inst.step(t, h, 1)
                    if status:
                        inst.raise_for("fmi2DoStep", status)
                    if inst.n_out:
                        status = inst.get_outputs()
                        if status:
                            inst.raise_for("fmi2GetReal", status)
                        out = inst.outputs
                        if not isfinite(out.values[0] if out.n == 1 else sum(out.values)):
                            run.non_finite(out.lo, out.hi, t_next)
                except FmiCallError as exc:
                    failures.extend(exc.failures)
                    if inst.fatal:  # FMI 2.0: after fmi2Fatal no further call this step
                        fmu_time += perf() - tic
                        break
                fmu_time += perf() - tic
            if failures:
                raise FmiCallError(failures, t)
            if k % interval == 0:
                run.inputs_at(k // interval)
            if (k + 1) % interval == 0:
                run.outputs_at((k + 1) // interval)
        run.fmu_time += fmu_time


class Jacobi:
    """Every instance steps on the outputs of the previous point; then all are read, then all set."""

    name = "jacobi"
    feedthrough_at_point = False
    #: its inputs for step k+1 are set at the end of step k: no `steps` / `finish` split
    resumable = False

    def after_initialization(self, run: RunState) -> None:
        run.inputs_at(0)

    def run(self, run: RunState) -> None:
        run.loop = "Python: jacobi has no C kernel"
        instances, exchange, read, step_all, set_inputs = run.instances, run.exchange, run.read, run.step_all, run.set_inputs
        t0, h, n_steps, interval = run.t0, run.h, run.n_steps, run.interval
        perf = _time.perf_counter
        fmu_time = 0.0
        for k in range(n_steps):
            t = t0 + k * h
            t_next = t0 + (k + 1) * h
            tic = perf()
            step_all(t)
            for inst in instances:
                if inst.n_out:
                    read(inst, inst.outputs, inst.get_outputs, t_next)
            fmu_time += perf() - tic
            for inst in instances:
                exchange(inst, k + 1)
            tic = perf()
            if k + 1 < n_steps:
                for inst in instances:
                    set_inputs(inst)
            fmu_time += perf() - tic
            if (k + 1) % interval == 0:
                row = (k + 1) // interval
                for obs in run.observers:
                    obs.outputs_at(row, run.view)
                    obs.inputs_at(row, run.view)
        run.fmu_time += fmu_time


class Sampled:
    """At t_k: inputs set in order, direct-feedthrough outputs read; all step; the others read at t_{k+1}."""

    name = "sampled"
    feedthrough_at_point = True
    #: a run may stop after any step and go on from a saved state (`steps`, `finish`; cosim.checkpoint)
    resumable = True
    #: run the steps in C when `orchestrator.cosim.kernel` can (same calls, same numbers); False: in Python
    use_kernel = True

    def after_initialization(self, run: RunState) -> None:
        pass

    def run(self, run: RunState) -> None:
        self.steps(run, 0, run.n_steps)
        self.finish(run)

    def finish(self, run: RunState) -> None:
        """The values at t_N (recorded, not stepped)."""
        run.resolve_point(run.n_steps, run.t0 + run.n_steps * run.h)
        if run.n_steps % run.interval == 0:
            run.inputs_at(run.n_steps // run.interval)

    def steps(self, run: RunState, k_begin: int, k_end: int) -> None:
        """Steps k = k_begin … k_end-1 (in C when the kernel can)."""
        run.loop = "Python: the C kernel is switched off for sampled (use_kernel = False)"
        if self.use_kernel and kernel.run_sampled(run, k_begin, k_end):
            return
        instances, read, step_all, flat, act = run.instances, run.read, run.step_all, run.flat, run.act
        t0, h, interval = run.t0, run.h, run.interval
        perf = _time.perf_counter
        fmu_time = 0.0
        for k in range(k_begin, k_end):
            t = t0 + k * h
            t_next = t0 + (k + 1) * h
            tic = perf()
            for inst in instances:  # run.resolve_point(k, t), inline
                for tgt, src in inst.copies:
                    flat[tgt] = flat[src]
                if inst.actions:
                    act(inst, k)
                if inst.n_in:
                    status = inst.set_inputs()
                    if status:
                        inst.raise_for("fmi2SetReal", status)
                if inst.n_direct:
                    read(inst, inst.direct, inst.get_direct, t)
            if k % interval == 0:
                run.inputs_at(k // interval)
            try:
                step_all(t)
            except FmiCallError:
                run.fmu_time += fmu_time + perf() - tic
                raise
            for inst in instances:
                if inst.n_other:
                    read(inst, inst.other, inst.get_other, t_next)
            fmu_time += perf() - tic
            if (k + 1) % interval == 0:
                run.outputs_at((k + 1) // interval)
        run.fmu_time += fmu_time


ALGORITHM_CLASSES: dict[str, type[Algorithm]] = {cls.name: cls for cls in (GaussSeidel, Jacobi, Sampled)}
