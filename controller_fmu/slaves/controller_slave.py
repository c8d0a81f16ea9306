"""`ControllerSlave`: the FMU face of a controller spec (LTI or PID), shared by both slaves.

Variables: inputs r1, r2, y1, y2 [rad]; outputs u1, u2 [rad] (u_i = K_i(s)(r_i − y_i), channel 1 φ,
channel 2 γ); parameters ``limits_on`` and ``u_min1 … u_max2`` (output limits with anti-windup,
off unless the spec sets limits); String output ``last_error``.

The spec is ``resources/controller.json`` and the FMU's model name ``resources/model_name.txt``, both
read through ``self.resources`` (never the working directory). Discretization is exact ZOH for the
communication step actually used: the runtime re-discretizes (cached) whenever ``do_step`` is called
with another step. The state is reset in ``exit_initialization_mode``; time is never accumulated.
"""
from __future__ import annotations

import math
import os

from pythonfmu.default_experiment import DefaultExperiment

from .fmi.slave_base import EyecosimSlave
from .fmi.step_rules import time_tolerance
from .model.channels import ControllerError
from .model.lti import LtiChannel, LtiController
from .model.numbers import number
from .model.pid import PidChannel, PidController
from .model.spec import SpecError, load_spec

__all__ = ["ControllerSlave", "SPEC_FILE", "MODEL_NAME_FILE", "DEFAULT_LIMIT", "ONE_SIDED_OPEN"]

SPEC_FILE = "controller.json"
MODEL_NAME_FILE = "model_name.txt"
# Output limit start values when the spec gives none (only used if limits_on is set) [rad].
DEFAULT_LIMIT = math.pi
# Start value of the side a one-sided spec limit leaves open (XML has no infinity) [rad].
ONE_SIDED_OPEN = 1e300


class ControllerSlave(EyecosimSlave):
    """Two SISO channels from the spec; subclasses fix the accepted ``KIND``."""

    KIND = ""
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=3.0, step_size=0.001)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        spec_path = os.path.join(self.resources, SPEC_FILE)
        with open(os.path.join(self.resources, MODEL_NAME_FILE), encoding="utf-8") as handle:
            self.modelName = handle.read().strip()
        self.spec = load_spec(spec_path)
        if self.spec.kind != self.KIND:
            raise SpecError(f"controller spec {self.spec.name!r} ({spec_path}): kind is "
                            f"{self.spec.kind!r}; FMU '{self.modelName}' expects {self.KIND!r}")
        self.description = f"controller {self.spec.name}: {self.spec.method}"
        self.r1 = self.r2 = self.y1 = self.y2 = 0.0
        channels = self.spec.channels
        self.limits_on = any(ch.u_min is not None or ch.u_max is not None for ch in channels)
        for i, ch in enumerate(channels, start=1):
            # a side the spec leaves open stays open in practice when the other side is given
            open_side = DEFAULT_LIMIT if ch.u_min is None and ch.u_max is None else ONE_SIDED_OPEN
            setattr(self, f"u_min{i}", -open_side if ch.u_min is None else ch.u_min)
            setattr(self, f"u_max{i}", open_side if ch.u_max is None else ch.u_max)
        self._h = None
        self._controller = self._make_controller(limited=False)
        for i in range(1, len(channels) + 1):
            label = "φ" if i == 1 else "γ"
            self.add_real(f"r{i}", causality="input", unit="rad",
                          description=f"reference of channel {i} ({label}) [rad]")
        for i in range(1, len(channels) + 1):
            label = "φ" if i == 1 else "γ"
            self.add_real(f"y{i}", causality="input", unit="rad",
                          description=f"measured output of channel {i} ({label}) [rad]")
        for i, ch in enumerate(channels, start=1):
            label = "φ" if i == 1 else "γ"
            feedthrough = ch.d[0][0] != 0.0
            self.add_real(f"u{i}", causality="output", unit="rad",
                          depends_on=(f"r{i}", f"y{i}") if feedthrough else (),
                          dependencies_kind="constant",
                          description=f"controller output of channel {i} ({label}): "
                                      f"K{i}(s) (r{i} - y{i}) [rad]",
                          getter=self._output_getter(i - 1))
        self.add_boolean("limits_on", causality="parameter",
                         description="clamp u_i to [u_min_i, u_max_i] with anti-windup")
        for i, _ in enumerate(channels, start=1):
            self.add_real(f"u_min{i}", causality="parameter", unit="rad",
                          description=f"lower output limit of channel {i} (if limits_on)")
            self.add_real(f"u_max{i}", causality="parameter", unit="rad",
                          description=f"upper output limit of channel {i} (if limits_on)")
        self.add_last_error_output()

    def _output_getter(self, index):
        def output():
            channel = self._channels[index]
            if index == 0:
                return channel.output(self.r1 - self.y1)
            return channel.output(self.r2 - self.y2)
        return output

    def _make_controller(self, limited: bool):
        spec = self.spec
        channels = []
        for i, ch in enumerate(spec.channels, start=1):
            limits = {}
            if limited:
                limits = {"u_min": getattr(self, f"u_min{i}"), "u_max": getattr(self, f"u_max{i}")}
            name = f"channel {i} ({ch.name})"
            if spec.kind == "pid":
                gains = ch.pid
                channels.append(PidChannel(gains.kp, gains.ki, gains.kd, gains.tf, name=name, **limits))
            else:
                channels.append(LtiChannel(ch.a, ch.b, ch.c, ch.d, name=name, **limits))
        bank = (PidController if spec.kind == "pid" else LtiController)(
            channels, name=f"FMU '{self.modelName}'")
        self._channels = bank.channels
        return bank

    def exit_initialization_mode(self):
        """Build the channels with the parameters' limits and a zero state."""
        try:
            self._controller = self._make_controller(limited=bool(self.limits_on))
        except ControllerError as exc:
            self.fail_initialization(f"FMU '{self.modelName}' instance '{self.instance_name}': bad "
                                     f"parameter: {exc}")
        self._h = None

    def do_step(self, current_time, step_size):
        """x_{k+1} from x_k and e_k = r_k − y_k (exact ZOH for this step size).

        The discretization held is reused while the step equals its h within
        ``time_tolerance(t, h)`` (a host stepping t_k = t0 + k H hands over steps that differ from H
        in the last bits); the native model makes the same comparison.
        """
        c1, c2 = self._channels
        try:
            if self._h is None or not abs(step_size - self._h) <= time_tolerance(current_time, self._h):
                c1.set_step(step_size)
                c2.set_step(step_size)
                self._h = step_size
            c1.advance(self.r1 - self.y1)
            c2.advance(self.r2 - self.y2)
        except ControllerError as exc:
            self.report_error(f"FMU '{self.modelName}' instance '{self.instance_name}' at "
                              f"t = {number(current_time)}: {exc}")
            return False
        return True

    # ----------------------------------------------------------------------------- FMU state
    def state_layout(self):
        """The native model's EC_MODEL_STATE_LAYOUT (controller_fmu/native/c/ec_model_controller.h)."""
        if self.spec.kind == "pid":
            return "controller pid v1: has_step, h, integral and filtered of channels 1 and 2"
        n1, n2 = (len(ch.a) for ch in self.spec.channels)
        return f"controller lti v1: has_step, h, x of channel 1 ({n1}) and channel 2 ({n2})"

    def save_model_state(self):
        """[has_step, h, channel 1's state, channel 2's state]."""
        values = [0.0 if self._h is None else 1.0, 0.0 if self._h is None else self._h]
        for channel in self._channels:
            values += list(channel.state)
        return values

    def load_model_state(self, numbers, initialized):
        """Channels rebuilt with the restored limits, discretized at the saved h, state restored."""
        expected = len(self.save_model_state())
        if len(numbers) != expected or numbers[0] not in (0.0, 1.0) or (numbers[0] == 1.0 and not numbers[1] > 0):
            raise ControllerError(f"FMU '{self.modelName}' instance '{self.instance_name}': the FMU state's "
                                  f"model numbers are not valid ({self.state_layout()})")
        self._controller = self._make_controller(limited=initialized and bool(self.limits_on))
        self._h = None
        if numbers[0] == 1.0:
            for channel in self._channels:
                channel.set_step(numbers[1])
            self._h = numbers[1]
        at = 2
        for channel in self._channels:
            size = len(channel.state)
            channel.set_state(numbers[at:at + size])
            at += size
