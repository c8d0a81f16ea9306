"""The thin slave of Reference.fmu: output ``r`` = signal(t_k) at every communication point.

Built by `orchestrator.reference_fmu.build` under the unique module names ``eyecosim_reference_slave``
(this file) and ``eyecosim_reference_signals`` (`signals.py`). The signal is the String parameter
``signal``: JSON ``{"kind": ..., "params": {...}}`` with the normalized parameters of
`orchestrator.references`. Time is kept as a step counter, t_k = t0 + k h, as our master keeps it,
so a step at a grid point switches at the same k as in the master.
"""
import json

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real, String

try:  # inside the FMU the signal code is shipped as a top-level module of a unique name
    from eyecosim_reference_signals import runtime_signal
except ImportError:  # imported from the source tree (tests, build-time checks)
    from orchestrator.reference_fmu.signals import runtime_signal

__all__ = ["EyecosimReference"]


class EyecosimReference(Fmi2Slave):
    """One reference signal as an FMU output; stateless apart from the time counter."""

    author = "eyecosim"
    description = "Reference signal r(t) of an eyecosim scenario (constant, step, multistep, sine, ramp, cone, csv)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.signal = json.dumps({"kind": "constant", "params": {"value": 0.0}})
        self._compiled_text = None
        self._compiled = None
        self._t0 = 0.0
        self._h = 0.0
        self._k = 0
        self.register_variable(String(
            "signal", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
            description="JSON {kind, params} of the reference (orchestrator.references kinds, normalized)"))
        self.register_variable(Real(
            "r", causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
            getter=self._value, description="reference value r(t) at the current communication point"))

    def _function(self):
        if self._compiled_text != self.signal:
            spec = json.loads(self.signal)
            self._compiled = runtime_signal(spec["kind"], spec["params"])
            self._compiled_text = self.signal
        return self._compiled

    def _value(self):
        return float(self._function()(self._t0 + self._k * self._h))

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._t0, self._h, self._k = float(start_time), 0.0, 0

    def exit_initialization_mode(self):
        self._function()  # a bad signal description fails at initialization, not mid-run

    def do_step(self, current_time, step_size):
        # Stay on the grid t0 + k h while the host steps on it; hosts with integer time (libcosim) hand
        # over step sizes and times that differ from it in the last bits. A host that really changes
        # the step, or jumps, starts a new grid here.
        tolerance = 1e-9 * abs(step_size)
        on_grid = (self._h > 0.0 and abs(step_size - self._h) <= tolerance
                   and abs(current_time - (self._t0 + self._k * self._h)) <= tolerance)
        if not on_grid:
            self._t0, self._h, self._k = float(current_time), float(step_size), 0
        self._k += 1
        return True
