"""What may act on a co-simulation besides the FMUs, split by what each role is allowed to do.

Three roles, after libcosim's observers / manipulators / algorithms:

* **Observers** (e.g. the recorder) see a `ValueView`: the names and current values of every exchanged
  variable, read only (the array they get is not writeable). They cannot change a run.
* **Manipulators** sit on a connection (saturation, rate limit, fault injection). They receive the
  value travelling on the connection and a *setter* for the target input; they decide what reaches the
  input and nothing else.
* **The master** (`orchestrator.cosim.master`) owns the FMU instances and is the only one that steps them.

Lifecycle, in the order the master calls it (and keeps true):

1. ``Manipulator.attach(setter, step_size)`` once per connection block (this resets its memory).
2. The master instantiates every FMU, sets its parameters and enters initialization mode;
   ``Observer.start(view, n_rows)`` once per observer.
3. Initialization exchange at t0 (step index 0): the master reads every instance's initial outputs,
   then for every instance in ``RunConfig.order`` computes its inputs (``Manipulator.apply(0, value)``
   on blocked connections), sets them and reads its outputs again. Then it leaves initialization mode.
4. Each communication step k = 0 … N-1 (t_k = t0 + k·h): inputs are computed for the time index the
   algorithm reads them at (``apply(k, value)`` for Gauss-Seidel before an instance steps, ``apply(k+1,
   value)`` for Jacobi after all have stepped), the instances are stepped, outputs are read. At every
   output_interval-th point the observers get ``outputs_at(row, view)`` (outputs at t_k) and
   ``inputs_at(row, view)`` (the inputs applied from t_k on).
5. After the last step a final exchange computes the inputs at t_N (so the last row has them), then
   ``Observer.finish()``; the instances are terminated and freed, also when the run failed.

``apply`` may be called more than once for the same step index (the Gauss-Seidel initialization
and step 0 both compute inputs at t0); a manipulator must give the same result for the same index and
value, so its memory advances only when the index does.
"""
from __future__ import annotations

import math
from typing import Callable, Protocol, Sequence, runtime_checkable

import numpy as np

from .config import SaturationConfig

__all__ = [
    "ValueView",
    "Observer",
    "Manipulator",
    "SaturationBlock",
    "BlockError",
    "make_block",
]


class BlockError(ValueError):
    """A connection block with settings that cannot work (e.g. lower > upper)."""


class ValueView:
    """Read-only access to the master's exchanged values: names, units and a non-writeable array."""

    __slots__ = ("names", "units", "_values", "_index")

    def __init__(self, names: Sequence[str], units: Sequence[str], values: np.ndarray):
        self.names = tuple(names)
        self.units = tuple(units)
        view = values.view()
        view.flags.writeable = False
        self._values = view
        self._index = {name: i for i, name in enumerate(self.names)}

    @property
    def values(self) -> np.ndarray:
        """The current values, in the order of ``names`` (read only)."""
        return self._values

    def value(self, name: str) -> float:
        """The current value of ``instance.variable``."""
        return float(self._values[self._index[name]])


@runtime_checkable
class Observer(Protocol):
    """Reads the run as it goes (recorders, live plots); never changes it."""

    def start(self, view: ValueView, n_rows: int) -> None: ...

    def outputs_at(self, row: int, view: ValueView) -> None: ...

    def inputs_at(self, row: int, view: ValueView) -> None: ...

    def finish(self) -> None: ...


@runtime_checkable
class Manipulator(Protocol):
    """Sits on one connection and decides, through its setter, the value that reaches the input."""

    def attach(self, setter: Callable[[float], None], step_size: float) -> None: ...

    def apply(self, step_index: int, value: float) -> None: ...


def _unattached(value: float) -> None:
    raise RuntimeError("saturation block: apply() before attach()")


class SaturationBlock:
    """Clamp to [lower, upper], then limit the change per step to rate_limit·h (units per second).

    The first value (step index 0) is only clamped; afterwards
    y_k = y_{k-1} + clip(clamp(x_k) - y_{k-1}, -r·h, r·h), which stays inside [lower, upper].
    """

    __slots__ = ("lower", "upper", "rate_limit", "_set", "_max_change", "_index", "_previous", "_current")

    def __init__(self, lower: float, upper: float, rate_limit: float | None = None):
        if math.isnan(lower) or math.isnan(upper) or lower > upper:
            raise BlockError(f"saturation block: lower {lower} must be <= upper {upper}")
        if rate_limit is not None and not (rate_limit > 0):
            raise BlockError(f"saturation block: rate_limit {rate_limit}; expected a positive number or none")
        self.lower = float(lower)
        self.upper = float(upper)
        self.rate_limit = None if rate_limit is None else float(rate_limit)
        self._set: Callable[[float], None] = _unattached
        self._max_change = math.inf
        self._index = -1
        self._previous: float | None = None
        self._current: float | None = None

    def attach(self, setter: Callable[[float], None], step_size: float) -> None:
        """Receive the setter of the target input and the communication step; reset the memory."""
        self._set = setter
        self._max_change = math.inf if self.rate_limit is None else self.rate_limit * step_size
        self._index = -1
        self._previous = None
        self._current = None

    def output(self, step_index: int, value: float) -> float:
        """The block's output for this step index (advances its memory when the index advances)."""
        if step_index != self._index:
            self._previous = self._current
            self._index = step_index
        clamped = min(max(value, self.lower), self.upper)
        previous = self._previous
        if previous is not None and self._max_change != math.inf:
            change = clamped - previous
            if change > self._max_change:
                clamped = previous + self._max_change
            elif change < -self._max_change:
                clamped = previous - self._max_change
        self._current = clamped
        return clamped

    def apply(self, step_index: int, value: float) -> None:
        """Compute the output and write it to the target input through the setter."""
        self._set(self.output(step_index, value))


def make_block(spec: SaturationConfig) -> SaturationBlock:
    """The manipulator for a connection's block settings (`orchestrator.cosim.config.SaturationConfig`)."""
    return SaturationBlock(spec.lower, spec.upper, spec.rate_limit)
