"""Slave of Saturation.fmu: out_i = clamp(in_i, lower_i, upper_i), validated lower_i ≤ upper_i; a step
with a NaN or ±inf input is discarded (fmi2Discard, named in last_error)."""
from __future__ import annotations

import math

from pythonfmu.default_experiment import DefaultExperiment

from .fmi.slave_base import EyecosimSlave
from .model.channels import ControllerError
from .model.numbers import number
from .model.saturation import Saturation

__all__ = ["SaturationSlave", "DEFAULT_LIMIT"]

# Start values of the limits [rad]; a scenario sets its own.
DEFAULT_LIMIT = math.pi


class SaturationSlave(EyecosimSlave):
    """Two independent clamps with direct feedthrough (no state, no rate limit)."""

    description = "two-channel saturation: out_i = clamp(in_i, lower_i, upper_i)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.001)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = "Saturation"
        self.in1 = self.in2 = 0.0
        self.lower1 = self.lower2 = -DEFAULT_LIMIT
        self.upper1 = self.upper2 = DEFAULT_LIMIT
        self._blocks = self._make_blocks()
        self._limits = (self.lower1, self.upper1, self.lower2, self.upper2)
        for i in (1, 2):
            self.add_real(f"in{i}", causality="input", unit="rad",
                          description=f"signal {i} to clamp [rad]")
        for i in (1, 2):
            self.add_real(f"out{i}", causality="output", unit="rad", depends_on=(f"in{i}",),
                          description=f"in{i} clamped to [lower{i}, upper{i}] [rad]",
                          getter=self._output_getter(i))
        for i in (1, 2):
            self.add_real(f"lower{i}", causality="parameter", unit="rad",
                          description=f"lower limit of channel {i} (≤ upper{i})")
            self.add_real(f"upper{i}", causality="parameter", unit="rad",
                          description=f"upper limit of channel {i} (≥ lower{i})")
        self.add_last_error_output()

    def _make_blocks(self):
        return tuple(Saturation(getattr(self, f"lower{i}"), getattr(self, f"upper{i}"),
                                name=f"channel {i} (lower{i}, upper{i})") for i in (1, 2))

    def _output_getter(self, i):
        def output():
            return self._current_blocks()[i - 1].output(self.in1 if i == 1 else self.in2)
        return output

    def _current_blocks(self):
        """The blocks for the current limits: in initialization mode the host may read out_i after
        setting lower_i/upper_i (FMI 2.0 3.2.3); a bad pair keeps the old blocks (exit reports it)."""
        limits = (self.lower1, self.upper1, self.lower2, self.upper2)
        if limits != self._limits:
            try:
                self._blocks = self._make_blocks()
            except ControllerError:
                return self._blocks
            self._limits = limits
        return self._blocks

    def exit_initialization_mode(self):
        """Validate lower_i ≤ upper_i (a bad pair fails initialization with its values)."""
        try:
            self._blocks = self._make_blocks()
            self._limits = (self.lower1, self.upper1, self.lower2, self.upper2)
        except ControllerError as exc:
            self.fail_initialization(f"FMU 'Saturation' instance '{self.instance_name}': bad "
                                     f"parameter: {exc}")

    def do_step(self, current_time, step_size):
        """Stateless: nothing to advance; a NaN or ±inf input discards the step with its name."""
        try:
            for i, block in enumerate(self._current_blocks(), start=1):
                block.check_input(self.in1 if i == 1 else self.in2, f"in{i}")
        except ControllerError as exc:
            self.report_error(f"FMU 'Saturation' instance '{self.instance_name}' at t = {number(current_time)}: {exc}")
            return False
        return True

    # ----------------------------------------------------------------------------- FMU state
    def state_layout(self):
        """The native model's EC_MODEL_STATE_LAYOUT (controller_fmu/native/c/ec_model_saturation.h)."""
        return "saturation v1: no model state"

    def save_model_state(self):
        """No state beyond the variables."""
        return []

    def load_model_state(self, numbers, initialized):
        """Blocks rebuilt from the restored limits (in initialization mode a bad pair keeps the old)."""
        if numbers:
            raise ControllerError(f"FMU 'Saturation' instance '{self.instance_name}': the FMU state holds "
                                  f"{len(numbers)} model numbers; expected 0")
        if initialized:
            self._blocks = self._make_blocks()
            self._limits = (self.lower1, self.upper1, self.lower2, self.upper2)
        else:
            self._current_blocks()
