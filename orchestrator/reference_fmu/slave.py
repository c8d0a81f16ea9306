"""The thin slave of Reference.fmu: output ``r`` = signal(t_k) at every communication point.

Built by `orchestrator.reference_fmu.build` with `fmibuild` (staged as ``<unique package>/slave.py``, the
shared formulas `orchestrator.cosim.reference_formulas` next to it, `tables.py` as
``<unique package>/model/tables.py``), so it imports only relatively. The signal is given by typed
parameters: Integer ``kind``, the Real parameters of `reference_formulas.REALS`, Integer ``channel``,
Boolean ``deviation`` and the String tables ``times`` and ``values``; they are read and checked at
fmi2ExitInitializationMode (a bad one fails it, named). Time is a step counter, t_k = t0 + k h, as in
our master, so a step at a grid point switches at the same k.
"""
from __future__ import annotations

import math

from pythonfmu.default_experiment import DefaultExperiment

from .fmi.slave_base import EyecosimSlave
from .model.tables import TableTextError, read_table
from .reference_formulas import KINDS, REALS, TABULATED, ReferenceParameterError, compile_signal

__all__ = ["EyecosimReference"]

_KIND_HELP = ", ".join(f"{i} {name}" for i, name in enumerate(KINDS, start=1))


class EyecosimReference(EyecosimSlave):
    """One reference signal as an FMU output; no state but the time counter."""

    description = "reference signal r(t) of an eyecosim scenario (constant, step, multistep, sine, ramp, cone, csv)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.001)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = "Reference"
        self.kind, self.channel, self.deviation = 1, 1, True
        self.times = self.values = ""
        self._signal = None
        self._t0 = 0.0
        self._h = 0.0
        self._k = 0
        self.add_integer("kind", causality="parameter", minimum=1, maximum=len(KINDS),
                         description=f"the reference kind: {_KIND_HELP}")
        for name, start, unit, what in REALS:
            setattr(self, name, start)
            self.add_real(name, causality="parameter", unit=unit, description=what)
        self.add_integer("channel", causality="parameter", minimum=1, maximum=2,
                         description="cone: the tool-axis coordinate, 1 phi or 2 gamma")
        self.add_boolean("deviation", causality="parameter",
                         description="cone: subtract phi0/gamma0 (the plant's u/y convention)")
        for name, what in (("times", "multistep: switching times; csv: row times [s]"),
                           ("values", "multistep: value from each switching time on; csv: row values [rad]")):
            self.add_string(name, causality="parameter",
                            description=f"{what}: decimal numbers ('.' as decimal point) separated by spaces")
        self.add_real("r", causality="output", unit="rad", depends_on=(), getter=self._value,
                      description="reference value r(t_k) at the current communication point [rad]")
        self.add_last_error_output()

    def _compiled(self):
        """The signal of the current parameters (raises a named error if they cannot be evaluated)."""
        typed = {name: getattr(self, name) for name, _start, _unit, _what in REALS}
        typed.update(kind=self.kind, channel=self.channel, deviation=self.deviation, times=[], values=[])
        if 1 <= self.kind <= len(KINDS) and KINDS[self.kind - 1] in TABULATED:
            typed["times"], typed["values"] = read_table("times", self.times), read_table("values", self.values)
        return compile_signal(typed)

    def _value(self):
        signal = self._signal  # fixed from fmi2ExitInitializationMode on; before, the current parameters'
        if signal is None:
            try:
                signal = self._compiled()
            except (ReferenceParameterError, TableTextError):
                return 0.0  # read in initialization mode: 0 until fmi2ExitInitializationMode names the error
        t = self._t0 + self._k * self._h
        if not math.isfinite(t):
            return math.nan
        try:
            return float(signal(t))
        except (ValueError, OverflowError):  # math's domain errors: C's libm gives NaN
            return math.nan

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        """Start the grid at the experiment's start time."""
        self._t0, self._h, self._k = float(start_time), 0.0, 0

    def enter_initialization_mode(self):
        """Parameters may change until the exit (also after fmi2Reset)."""
        self._signal = None

    def exit_initialization_mode(self):
        """A bad parameter fails initialization, named with its value."""
        try:
            self._signal = self._compiled()
        except (ReferenceParameterError, TableTextError) as exc:
            self.fail_initialization(f"FMU 'Reference' instance '{self.instance_name}': bad {exc}")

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
