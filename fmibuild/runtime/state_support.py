"""FMU state of the pythonfmu flavour: `FmuStateSupport`, mixed into `EyecosimSlave`.

pythonfmu 0.7 calls ``_get_fmu_state`` (fmi2GetFMUstate), ``_set_fmu_state`` (fmi2SetFMUstate),
and the class's ``_fmu_state_to_bytes`` / ``_fmu_state_from_bytes`` for (de)serialization; its
defaults go through JSON of every attribute. Here the state *is* the serialized form of
`fmibuild.runtime.fmu_state` (bytes; never pickle, never setattr of names read from a blob):
to/from bytes only check the type, and ``_set_fmu_state`` decodes and checks everything before it
changes anything. A slave describes its own state with three hooks: ``state_layout()`` (a text the
native model's EC_MODEL_STATE_LAYOUT repeats), ``save_model_state()`` (list of floats) and
``load_model_state(numbers, initialized)``. An exception here is fmi2Fatal in pythonfmu 0.7 (it
offers no fmi2Error); the message is logged and kept in ``last_error`` first.
"""
from __future__ import annotations

from pythonfmu.variables import Boolean, Integer, Real, String

from . import step_rules
from .fmu_state import FmuState, FmuStateError, decode, encode
from .identity import variable_table_guid

__all__ = ["FmuStateSupport"]

_KINDS = (Real, Integer, Boolean, String)
_MAX_MODEL_NUMBERS = 1 << 16


class FmuStateSupport:
    """fmi2Get/SetFMUstate and (de)serialization in the native flavour's byte format."""

    # what the slave class this is mixed into (EyecosimSlave, an Fmi2Slave) provides
    vars: dict
    modelName: str
    instance_name: str
    fmi_state: int
    last_step_discarded: bool
    fmi_start_time: float
    fmi_next_time: float
    fmi_last_step: float
    initialization_failure: str | None

    def report_error(self, message: str) -> None:  # pragma: no cover - EyecosimSlave's own replaces it
        raise NotImplementedError

    def state_layout(self) -> str:  # pragma: no cover - every slave overrides it
        raise NotImplementedError

    def save_model_state(self) -> list:  # pragma: no cover
        raise NotImplementedError

    def load_model_state(self, numbers: list, initialized: bool) -> None:  # pragma: no cover
        raise NotImplementedError

    def table_guid(self) -> str:
        """The GUID of this slave's variable table (the native binary's EC_GUID)."""
        rows = [(v.name, v.value_reference, type(v).__name__, v.causality.name, v.variability.name)
                for v in self.vars.values()]
        return variable_table_guid(self.modelName, rows)

    def _by_kind(self):
        return [[v for v in self.vars.values() if isinstance(v, kind)] for kind in _KINDS]

    def _get_fmu_state(self) -> bytes:
        reals, integers, booleans, strings = self._by_kind()
        state = FmuState(
            self.modelName, self.table_guid(), self.state_layout(), self.fmi_state,
            self.last_step_discarded, self.fmi_start_time, self.fmi_next_time, self.fmi_last_step,
            [float(v.getter()) for v in reals], [int(v.getter()) for v in integers],
            [bool(v.getter()) for v in booleans], [str(v.getter()) for v in strings],
            self.initialization_failure or "", [float(x) for x in self.save_model_state()])
        return encode(state)

    def _set_fmu_state(self, state) -> None:
        groups = self._by_kind()
        try:
            if not isinstance(state, (bytes, bytearray)):
                raise FmuStateError(f"the state is a {type(state).__name__}; expected the bytes of "
                                    f"fmi2GetFMUstate or fmi2DeSerializeFMUstate")
            counts = (len(groups[0]), len(groups[1]), len(groups[2]), len(groups[3]))
            loaded = decode(bytes(state), self.modelName, self.table_guid(), self.state_layout(), counts,
                            _MAX_MODEL_NUMBERS)
        except FmuStateError as exc:
            self.report_error(f"FMU '{self.modelName}' instance '{self.instance_name}': fmi2SetFMUstate: {exc}")
            raise
        for variables, values in zip(groups, (loaded.reals, loaded.integers, loaded.booleans, loaded.strings), strict=False):
            for variable, value in zip(variables, values, strict=False):
                if variable.name == "last_error":
                    self.last_error = value
                elif variable.causality.name != "output" and variable.setter is not None:
                    variable.setter(value)
        self.fmi_state = loaded.fmi_state
        self.last_step_discarded = loaded.last_step_discarded
        self.fmi_start_time = loaded.start_time
        self.fmi_next_time = loaded.last_successful_time
        self.fmi_last_step = loaded.last_step
        self.initialization_failure = loaded.init_failure or None
        initialized = loaded.fmi_state in (step_rules.STEP_COMPLETE, step_rules.TERMINATED)
        self.load_model_state(loaded.model, initialized)

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        if not isinstance(state, bytes):
            raise FmuStateError(f"the state is a {type(state).__name__}; expected bytes")
        return state

    @staticmethod
    def _fmu_state_from_bytes(state) -> bytes:
        return bytes(state)
