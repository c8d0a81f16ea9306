"""The runs of a sweep as a lazy sequence: nothing is expanded up-front.

`RunSpace(scenario)` is a `Sequence[RunConfig]` over the cartesian product of the scenario's axes
(the order of `orchestrator.scenario.expand_runs`, the last axis varying fastest): ``len`` is the
product of the axis lengths, ``space[i]`` builds run i from its mixed-radix digits
(`orchestrator.scenario.run_of`, O(number of axes)), iteration builds one run at a time. A sweep of
10⁷ runs takes the memory of its axes, not of 10⁷ configurations, and its first run can start at
once.

`RunSpace.sample()` is the runs that use every value of every axis at least once (each axis
varied alone, the others at their first value): `orchestrator.sweep.pipeline.prepare` checks these against
the FMUs when the space is too large to check run by run (`CHECK_EVERY_RUN_UP_TO`).
"""
from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Iterator

from orchestrator.cosim.config import RunConfig

from .expand import default_labels, run_of

__all__ = ["RunSpace", "CHECK_EVERY_RUN_UP_TO"]

CHECK_EVERY_RUN_UP_TO = 20_000  # runs; above it prepare() checks RunSpace.sample() instead


class RunSpace(Sequence):
    """Every run of ``scenario``'s sweep, built on demand (see the module docstring)."""

    def __init__(self, scenario):
        self.scenario = scenario
        self.sizes = tuple(len(axis.values) for axis in scenario.axes)
        self._base_labels = default_labels(scenario)
        total = 1
        for size in self.sizes:
            total *= size
        self._len = total

    def __len__(self) -> int:
        return self._len

    def combination(self, index: int) -> tuple[int, ...]:
        """The value index per axis of run ``index`` (the last axis varying fastest)."""
        digits = []
        for size in reversed(self.sizes):
            index, digit = divmod(index, size)
            digits.append(digit)
        return tuple(reversed(digits))

    def _run(self, combination) -> RunConfig:
        return run_of(self.scenario, combination, self._base_labels)

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(self._len))]
        if index < 0:
            index += self._len
        if not 0 <= index < self._len:
            raise IndexError(f"run {index} of a sweep of {self._len}")
        return self._run(self.combination(index))

    def __iter__(self) -> Iterator[RunConfig]:
        for combination in itertools.product(*(range(size) for size in self.sizes)):
            yield self._run(combination)

    def sample(self) -> list[RunConfig]:
        """Runs that together use every value of every axis (each axis varied alone); of a
        homogeneous axis (a large Monte Carlo plant axis: every value sets the same parameters from
        the same range) its first two values (the later ones are drawn only as the sweep reaches them)."""
        first = [0] * len(self.sizes)
        runs = [self._run(tuple(first))]
        for axis, size in enumerate(self.sizes):
            homogeneous = getattr(self.scenario.axes[axis].values, "homogeneous", False)
            for value in ((1,) if homogeneous and size > 1 else range(1, size)):
                combination = list(first)
                combination[axis] = value
                runs.append(self._run(tuple(combination)))
        return runs

    def id_problem(self) -> str | None:
        """Why two runs would get the same id, or None: ids join one part per axis with ``__``, so
        they are distinct when each axis's parts are and no part holds ``__``."""
        for axis in self.scenario.axes:
            parts = axis.id_parts
            if getattr(parts, "distinct", False):  # Monte Carlo names: distinct, no "__", by construction
                continue
            if len(set(parts)) != len(parts):
                seen: set[str] = set()
                duplicate = next(p for p in parts if p in seen or seen.add(p))
                return f"two values of axis '{axis.name}' give the id part {duplicate!r}"
            if any("__" in part for part in parts):
                return "ambiguous"
        return None

    def __repr__(self) -> str:
        return f"RunSpace({self.scenario.name!r}, {self._len} runs, axes {self.sizes})"
