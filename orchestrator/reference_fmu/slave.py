"""The thin slave of Reference.fmu: output ``r`` = signal(t_k) at every communication point.

Built by `orchestrator.reference_fmu.build` with `fmibuild` (staged as ``<unique package>/slave.py``,
`signals.py` as ``<unique package>/model/signals.py``), so it imports only relatively. The signal
is the String parameter ``signal``: JSON ``{"kind": ..., "params": {...}}`` with the normalized
parameters of `orchestrator.cosim.references`. Time is a step counter, t_k = t0 + k h, as in our master,
so a step at a grid point switches at the same k.
"""
from __future__ import annotations

import json
import math

from pythonfmu.default_experiment import DefaultExperiment

from .fmi.slave_base import EyecosimSlave
from .model.signals import RuntimeSignalError, runtime_signal

__all__ = ["EyecosimReference"]


class EyecosimReference(EyecosimSlave):
    """One reference signal as an FMU output; no state but the time counter."""

    description = "reference signal r(t) of an eyecosim scenario (constant, step, multistep, sine, ramp, cone, csv)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.001)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = "Reference"
        self.signal = json.dumps({"kind": "constant", "params": {"value": 0.0}})
        self._compiled_text = None
        self._compiled = None
        self._t0 = 0.0
        self._h = 0.0
        self._k = 0
        self.add_string("signal", causality="parameter", variability="fixed",
                        description="JSON {kind, params}: an orchestrator.cosim.references kind with its "
                                    "normalized parameters")
        self.add_real("r", causality="output", unit="rad", depends_on=(), getter=self._value,
                      description="reference value r(t_k) at the current communication point [rad]")
        self.add_last_error_output()

    def _function(self):
        if self._compiled_text != self.signal:
            try:
                spec = json.loads(self.signal)
                self._compiled = runtime_signal(spec["kind"], spec["params"])
            except (ValueError, KeyError, TypeError, RuntimeSignalError) as exc:
                self.report_error(f"FMU 'Reference' instance '{self.instance_name}': bad parameter "
                                  f"'signal' {self.signal!r}: {exc}")
                raise
            self._compiled_text = self.signal
        return self._compiled

    def _value(self):
        return float(self._function()(self._t0 + self._k * self._h))

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        """Start the grid at the experiment's start time."""
        self._t0, self._h, self._k = float(start_time), 0.0, 0

    def exit_initialization_mode(self):
        """A bad signal description fails initialization, naming the parameter."""
        self._function()

    def do_step(self, current_time, step_size):
        """Advance the counter; stay on the grid t0 + k h while the host steps on it.

        Hosts with integer time (libcosim) hand over times and step sizes that differ from the
        grid in the last bits; a host that really changes the step, or jumps, starts a new grid.
        """
        tolerance = 1e-9 * abs(step_size)
        on_grid = (self._h > 0.0 and abs(step_size - self._h) <= tolerance
                   and abs(current_time - (self._t0 + self._k * self._h)) <= tolerance)
        if not on_grid:
            self._t0, self._h, self._k = float(current_time), float(step_size), 0
        self._k += 1
        return True

    # ----------------------------------------------------------------------------- FMU state
    def state_layout(self):
        """The native model's EC_MODEL_STATE_LAYOUT (native/ec_model_reference.h)."""
        return "reference v1: t0, h, k"

    def save_model_state(self):
        """The time grid t0 + k h."""
        return [self._t0, self._h, float(self._k)]

    def load_model_state(self, numbers, initialized):
        """The time grid back; the signal is compiled again from the restored parameter when read."""
        valid = (len(numbers) == 3 and all(math.isfinite(x) for x in numbers) and numbers[1] >= 0.0
                 and 0.0 <= numbers[2] <= 2.0 ** 53 and numbers[2] == math.floor(numbers[2]))
        if not valid:
            raise ValueError(f"FMU 'Reference' instance '{self.instance_name}': the FMU state's model numbers "
                             f"are not t0, h >= 0 and an integer k >= 0 (reference v1: t0, h, k)")
        self._t0, self._h, self._k = numbers[0], numbers[1], int(numbers[2])
