"""One run's state, shared by the master (which builds it) and the algorithms (which step it).

`RunState` holds the instances in run order, the one float64 array of exchanged values, the links
that give each driven input its value (`Link`), the observers (the built-in `Recorder` first) and the
grid; its methods are the exchange, the checked FMI reads and writes, the recording, and the
initialization (`RunState.initial_exchange`, which resolves every connection in dependency order).
An algorithm (`orchestrator.cosim.algorithms`) steps a `RunState` and knows nothing of the master
(libcosim's algorithm / execution split); the master (`orchestrator.cosim.master`) turns a
`RunConfig` into a `RunState` and the recorded arrays into a `RunResult`.
"""
from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass
from typing import Any, NamedTuple, Sequence

import numpy as np

from .blocks import Observer, SaturationBlock, ValueView
from .fmi2_cffi import Fmi2Instance, FmiCallError, FmiFailure, RealBuffer, ffi
from .fmu_files import FmuInfo

__all__ = ["NonFiniteValueError", "non_finite", "REFERENCE", "COPY", "BLOCK", "Link", "Layout", "Recorder",
           "RunInstance", "RunState", "dependency_order"]


class NonFiniteValueError(FloatingPointError):
    """An exchanged value became NaN or inf; the message names the variable and the time."""

    def __init__(self, variable: str, value: float, time: float):
        super().__init__(f"{variable} = {value} at t = {time!r} s (non-finite value; the run is stopped)")
        self.variable = variable
        self.value = value
        self.time = time


def non_finite(values: np.ndarray, names: Sequence[str], lo: int, hi: int, t: float) -> None:
    """`NonFiniteValueError` for the first NaN / inf among ``values[lo:hi]`` (read at ``t``)."""
    for j in range(lo, hi):
        v = float(values[j])
        if not math.isfinite(v):
            raise NonFiniteValueError(names[j], v, t)


REFERENCE, COPY, BLOCK = 0, 1, 2  # how a driven input gets its value (`Link.kind`)


class Link(NamedTuple):
    """How one driven input gets its value: ``values[target]`` from ``values[source]`` (a plain copy, or
    through ``block``), or from a reference evaluated on the grid (``table[k]``, ``source`` = -1)."""

    kind: int  # REFERENCE, COPY or BLOCK
    target: int
    source: int
    block: SaturationBlock | None = None
    table: Sequence[float] | None = None


@dataclass
class Layout:
    """Where each exchanged value lives: per instance [driven inputs][read outputs, direct ones last]."""

    names: list[str]
    units: list[str]
    index: dict[tuple[str, str], int]
    spans: dict[str, tuple[int, int, int, list]]  # instance -> (start_in, start_out, end, driven keys)
    read: dict[str, list[str]]  # instance -> the outputs read, in the order of the array
    wanted: list[tuple[str, str]]  # the recorded (instance, variable)
    driven: set[tuple[str, str]]  # the driven inputs (instance, variable)


class Recorder:
    """The built-in observer: copies every exchanged value at recorded points into preallocated arrays."""

    def start(self, view: ValueView, n_rows: int) -> None:
        n = self._width = len(view.names)
        self.outputs = np.full((n_rows, n), np.nan)
        self.inputs = np.full((n_rows, n), np.nan)
        # a row copy per recorded point is the hot part: cffi slice assignment (a memcpy) into
        # double[] views of the arrays, ~25 % cheaper than numpy's row assignment
        self._values: Any = ffi.from_buffer("double[]", view.values) if n else None
        self._outputs: Any = ffi.from_buffer("double[]", self.outputs) if n else None
        self._inputs: Any = ffi.from_buffer("double[]", self.inputs) if n else None

    def outputs_at(self, row: int, view: ValueView) -> None:
        if self._width:
            lo = row * self._width
            self._outputs[lo:lo + self._width] = self._values

    def inputs_at(self, row: int, view: ValueView) -> None:
        if self._width:
            lo = row * self._width
            self._inputs[lo:lo + self._width] = self._values

    def finish(self) -> None:
        pass


class RunInstance(Fmi2Instance):
    """An FMU instance of a run with its exchange layout: buffers into the value array and its links."""

    def __init__(self, name: str, info: FmuInfo, unzip_dir: str, layout: Layout, values: np.ndarray,
                 links: Sequence[Link]):
        super().__init__(name, info, unzip_dir)
        start_in, start_out, end, ins = layout.spans[name]
        read = layout.read[name]
        direct = [v for v in read if info.variable(v).feedthrough]

        def refs(variables):
            return [info.variable(v).value_reference for v in variables]

        self.inputs = RealBuffer(refs(k[1] for k in ins), values, start_in)
        self.outputs = RealBuffer(refs(read), values, start_out)
        # the read outputs split: without direct feedthrough first, then those with it
        self.other = RealBuffer(refs(v for v in read if v not in direct), values, start_out)
        self.direct = RealBuffer(refs(direct), values, end - len(direct))
        self.n_in, self.n_out, self.n_other, self.n_direct = self.inputs.n, self.outputs.n, self.other.n, self.direct.n
        self.links = tuple(links)
        # the hot loop's exchange: plain copies (target, source) apart from blocks and references; the
        # order between them is moot (targets are this instance's inputs, sources are outputs)
        self.copies = tuple((link.target, link.source) for link in self.links if link.kind == COPY)
        self.actions = tuple(link for link in self.links if link.kind != COPY)

    def bind(self) -> None:
        """After fmi2Instantiate: the hot loop's calls bound to component and buffers (see fmi2_cffi)."""
        self.set_inputs = self.bound_set_real(self.inputs)
        self.get_outputs = self.bound_get_real(self.outputs)
        self.get_other = self.bound_get_real(self.other)
        self.get_direct = self.bound_get_real(self.direct)
        self.step = self.bound_do_step()


def dependency_order(instances: Sequence[RunInstance]) -> list[RunInstance]:
    """The instances ordered so that each comes after every instance whose direct-feedthrough output
    drives one of its inputs (FMI's initialization: an output that answers its inputs is read only
    after they are set). Stable: ties keep the run order; the instances of an algebraic loop (a cycle
    of feedthrough connections, which no order resolves) follow in run order."""
    owner = {}
    for position, inst in enumerate(instances):
        for j in range(inst.direct.lo, inst.direct.hi):
            owner[j] = position
    after: list[set[int]] = [set() for _ in instances]  # after[b]: the positions b must follow
    for position, inst in enumerate(instances):
        for link in inst.links:
            if link.kind != REFERENCE and link.source in owner and owner[link.source] != position:
                after[position].add(owner[link.source])
    done: list[int] = []
    placed: set[int] = set()
    while len(done) < len(instances):
        ready = [p for p in range(len(instances)) if p not in placed and after[p] <= placed]
        if not ready:  # an algebraic loop: the rest in run order
            ready = [p for p in range(len(instances)) if p not in placed]
        done.append(ready[0])
        placed.add(ready[0])
    return [instances[p] for p in done]


class RunState:
    """One run's state that the algorithms step: instances in order, the values, observers, the grid.

    ``loop`` says which loop stepped it ("C kernel", or "Python: <why not the kernel>"), set by the algorithm.
    """

    def __init__(self, instances: list[RunInstance], values: np.ndarray, names: list[str], flat, view: ValueView,
                 observers: Sequence[Observer], t0: float, h: float, n_steps: int, interval: int):
        self.instances, self.values, self.names, self.flat, self.view = instances, values, names, flat, view
        self.observers = list(observers)
        self.t0, self.h, self.n_steps, self.interval = t0, h, n_steps, interval
        self.fmu_time = 0.0
        self.loop = ""

    def exchange(self, inst: RunInstance, k: int) -> None:
        """Compute the instance's driven inputs for step index k (connections, blocks, references)."""
        flat = self.flat  # a cffi view of values (faster items)
        for tgt, src in inst.copies:
            flat[tgt] = flat[src]
        if inst.actions:
            self.act(inst, k)

    def act(self, inst: RunInstance, k: int) -> None:
        """The blocks and references among the instance's driven inputs, for step index k."""
        flat = self.flat
        for kind, tgt, src, block, table in inst.actions:
            if kind == BLOCK:
                block.apply(k, flat[src])  # type: ignore[union-attr]  # a BLOCK link has its block
            else:
                flat[tgt] = table[k]  # type: ignore[index]  # a REFERENCE link has its table

    def non_finite(self, lo: int, hi: int, t: float) -> None:
        """`NonFiniteValueError` for the first NaN / inf among ``values[lo:hi]`` (read at ``t``)."""
        non_finite(self.values, self.names, lo, hi, t)

    def read(self, inst: RunInstance, buffer: RealBuffer, get, t: float) -> None:
        """``get()`` (a bound fmi2GetReal into ``buffer``), then `NonFiniteValueError` for a NaN / inf."""
        status = get()
        if status:
            inst.raise_for("fmi2GetReal", status)
        if not math.isfinite(buffer.values[0] if buffer.n == 1 else sum(buffer.values)):
            non_finite(self.values, self.names, buffer.lo, buffer.hi, t)

    def set_inputs(self, inst: RunInstance) -> None:
        if inst.n_in:
            status = inst.set_inputs()
            if status:
                inst.raise_for("fmi2SetReal", status)

    def step_all(self, t: float) -> None:
        """fmi2DoStep on every instance from t; one FmiCallError naming every instance that failed."""
        failures: list[FmiFailure] = []
        h = self.h
        for inst in self.instances:
            status = inst.step(t, h, 1)
            if status:
                try:
                    inst.raise_for("fmi2DoStep", status)
                except FmiCallError as exc:
                    failures.extend(exc.failures)
                    if inst.fatal:  # FMI 2.0: after fmi2Fatal no further call this step
                        break
        if failures:
            raise FmiCallError(failures, t)

    def resolve_point(self, k: int, t: float) -> None:
        """Set every instance's inputs at t_k in order; read its direct-feedthrough outputs (sampled)."""
        for inst in self.instances:
            self.exchange(inst, k)
            self.set_inputs(inst)
            if inst.n_direct:
                self.read(inst, inst.direct, inst.get_direct, t)

    def outputs_at(self, row: int) -> None:
        for obs in self.observers:
            obs.outputs_at(row, self.view)

    def inputs_at(self, row: int) -> None:
        for obs in self.observers:
            obs.inputs_at(row, self.view)

    def initial_exchange(self) -> None:
        """At t0 in initialization mode: every instance's initial outputs, then its inputs set and its
        outputs read in dependency order (`dependency_order`: a chain of feedthrough connections of any
        length is resolved, as FMI's initialization mode intends and libcosim and ecos do); then leave
        initialization mode, in run order."""
        tic = _time.perf_counter()
        t0 = self.t0
        for inst in self.instances:  # first every instance's initial outputs, so no input reads a blank
            if inst.n_out:
                self.read(inst, inst.outputs, inst.get_outputs, t0)
        for inst in dependency_order(self.instances):
            self.exchange(inst, 0)
            self.set_inputs(inst)
            if inst.n_out:
                self.read(inst, inst.outputs, inst.get_outputs, t0)
        for inst in self.instances:
            inst.call("fmi2ExitInitializationMode")
            inst.initialized = True
        self.fmu_time += _time.perf_counter() - tic
