"""`EyecosimSlave`: the pythonfmu slave base of every eyecosim FMU (stdlib + pythonfmu only).

Why a base class: pythonfmu writes an incomplete model description (no units, no min/max, no
`InitialUnknowns`, no output `dependencies`) and routes every get/set through generic type checks.
This base lets a thin slave declare each variable once, with its unit, range, description and
dependencies, and then

* writes the complete FMI 2.0 model description from those declarations (`to_xml`), and
* answers `fmi2Get*/fmi2Set*` through per-type lookup tables (the hot path of a co-simulation).

Lifecycle as pythonfmu drives it: ``__init__`` (fmi2Instantiate and fmi2Reset) ->
``setup_experiment`` -> ``enter_initialization_mode`` -> ``exit_initialization_mode`` ->
``do_step``... -> ``terminate``. A Python exception in any of them becomes fmi2Fatal in pythonfmu
0.7.0 (the only way to make fmi2ExitInitializationMode fail); a falsy ``do_step`` becomes
fmi2Discard. `report_error` keeps the last message in the String output ``last_error`` and logs it.

pythonfmu 0.7.0 releases its references to the slave class, the slave and its log queue once too
often when a Python exception reaches it; every entry point of this class therefore balances them
before an exception leaves it (`pythonfmu_references.balance_pythonfmu_references`).
"""
from __future__ import annotations

import functools
from typing import Any, Callable, Iterable, Mapping, Optional
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, String

from . import step_rules
from .pythonfmu_references import balance_pythonfmu_references
from .state_support import FmuStateSupport
from .units import UNIT_EXPONENTS

__all__ = ["EyecosimSlave", "SlaveDefinitionError", "SlaveInitializationError", "GENERATION_TOOL"]

GENERATION_TOOL = "eyecosim fmibuild"

_CAUSALITY = {
    "parameter": Fmi2Causality.parameter,
    "input": Fmi2Causality.input,
    "output": Fmi2Causality.output,
    "local": Fmi2Causality.local,
}
_VARIABILITY = {
    "fixed": Fmi2Variability.fixed,
    "tunable": Fmi2Variability.tunable,
    "discrete": Fmi2Variability.discrete,
    "continuous": Fmi2Variability.continuous,
}


# The methods pythonfmu's C++ side calls on a slave after constructing it.
_ENTRY_POINTS = (
    "setup_experiment", "enter_initialization_mode", "exit_initialization_mode", "do_step",
    "terminate", "get_real", "get_integer", "get_boolean", "get_string", "set_real",
    "set_integer", "set_boolean", "set_string", "_get_fmu_state", "_set_fmu_state",
)


def _guarded(method):
    """Wrap an FMI entry point so an escaping exception first balances pythonfmu's references.

    The lifecycle methods also run the FMI rules the native glue enforces (`_RULES`, see
    `fmibuild.runtime.step_rules`): pythonfmu 0.7 checks none of them.
    """
    rule = _RULES.get(method.__name__)

    @functools.wraps(method)
    def entry_point(self, *args, **kwargs):
        try:
            if rule is not None:
                return rule(self, method, *args, **kwargs)
            return method(self, *args, **kwargs)
        except BaseException:
            balance_pythonfmu_references(self)
            raise
    entry_point.__eyecosim_guarded__ = True  # type: ignore[attr-defined]
    return entry_point


def _setup_rule(slave, method, start_time, stop_time=None, tolerance=None):
    refusal = step_rules.start_time_refusal(start_time)
    if refusal is not None:
        slave.report_error(f"FMU '{slave.modelName}' instance '{slave.instance_name}': fmi2SetupExperiment: "
                           f"{refusal}")
        raise SlaveInitializationError(refusal)
    slave.fmi_start_time = float(start_time)
    return method(slave, start_time, stop_time, tolerance)


def _enter_rule(slave, method, *args):
    result = method(slave, *args)
    slave.fmi_state = step_rules.INITIALIZATION
    return result


def _exit_rule(slave, method, *args):
    try:
        result = method(slave, *args)   # raises on a failed initialization
    except BaseException:
        slave.fmi_state = step_rules.INIT_FAILED
        if slave.initialization_failure is None:   # a slave that raised without fail_initialization
            slave.initialization_failure = slave.last_error or "fmi2ExitInitializationMode failed"
        raise
    slave.fmi_state = step_rules.STEP_COMPLETE
    slave.fmi_next_time, slave.fmi_last_step, slave.last_step_discarded = slave.fmi_start_time, 0.0, False
    return result


def _terminate_rule(slave, method, *args):
    result = method(slave, *args)
    slave.fmi_state = step_rules.TERMINATED
    return result


def _step_rule(slave, method, current_time, step_size, *args):
    prefix = f"FMU '{slave.modelName}' instance '{slave.instance_name}': fmi2DoStep: "
    if slave.initialization_failure is not None:   # logged; last_error keeps the failure itself
        slave.log(f"{prefix}refused: initialization failed: {slave.initialization_failure}",
                  status=Fmi2Status.discard)
        slave.last_step_discarded = True
        return False
    refusal: str | None
    if slave.fmi_state != step_rules.STEP_COMPLETE:
        refusal = step_rules.state_refusal(slave.fmi_state)
    else:
        refusal = step_rules.step_refusal(current_time, step_size, slave.fmi_next_time, slave.fmi_last_step)
    if refusal is not None:
        slave.last_error = prefix + refusal
        slave.log(prefix + refusal, status=Fmi2Status.discard)
        slave.last_step_discarded = True
        return False
    ok = bool(method(slave, current_time, step_size, *args))
    if ok:
        slave.fmi_next_time, slave.fmi_last_step = current_time + step_size, step_size
    slave.last_step_discarded = not ok
    return ok


_RULES = {"setup_experiment": _setup_rule, "enter_initialization_mode": _enter_rule,
          "exit_initialization_mode": _exit_rule, "terminate": _terminate_rule, "do_step": _step_rule}


class SlaveDefinitionError(ValueError):
    """A slave declared a variable inconsistently (unknown unit, missing dependencies, ...)."""


class SlaveInitializationError(ValueError):
    """fmi2ExitInitializationMode failed (a bad parameter); the message names it."""


class _Meta:
    """What pythonfmu's ScalarVariable does not carry: unit, range, dependencies."""

    __slots__ = ("unit", "minimum", "maximum", "dependencies", "dependencies_kind", "derivative_of")

    def __init__(self, unit, minimum, maximum, dependencies, dependencies_kind, derivative_of=None):
        self.unit = unit
        self.minimum = minimum
        self.maximum = maximum
        self.dependencies = dependencies
        self.dependencies_kind = dependencies_kind
        self.derivative_of = derivative_of   # the continuous state this Real is the derivative of


def _required(root: Element, tag: str) -> Element:
    """The child ``tag`` of a model description pythonfmu wrote (it always has it)."""
    node = root.find(tag)
    if node is None:
        raise ValueError(f"model description without {tag}")
    return node


class EyecosimSlave(FmuStateSupport, Fmi2Slave):
    """Fmi2Slave with declared units/ranges/dependencies and table-driven get/set.

    Subclasses call `add_real`/`add_integer`/`add_boolean`/`add_string` in ``__init__`` and set the
    class attributes ``author``/``description``/``default_experiment``.
    """

    author = "eyecosim"
    #: event indicators of the model (declared for a native flavour that also offers Model Exchange)
    number_of_event_indicators = 0

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        for name in _ENTRY_POINTS:
            method = cls.__dict__.get(name)
            if method is not None and not getattr(method, "__eyecosim_guarded__", False):
                setattr(cls, name, _guarded(method))

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._meta: dict[str, _Meta] = {}
        self._getters: dict[type, dict[int, Callable[[], Any]]] = {
            Real: {}, Integer: {}, Boolean: {}, String: {}
        }
        self._setters: dict[type, dict[int, Callable[[object], None]]] = {
            Real: {}, Integer: {}, Boolean: {}, String: {}
        }
        self.last_error = ""
        self.initialization_failure: Optional[str] = None
        # the FMI state as the native glue tracks it (step_rules; stored in FMU states)
        self.fmi_state = step_rules.INSTANTIATED
        self.fmi_start_time = 0.0
        self.fmi_next_time = 0.0      # the start time, then t + h after each successful step
        self.fmi_last_step = 0.0
        self.last_step_discarded = False

    # ----------------------------------------------------------------------------- declaration
    def add_real(self, name: str, *, causality: str, description: str, unit: str,
                 variability: Optional[str] = None, minimum: Optional[float] = None,
                 maximum: Optional[float] = None, depends_on: Optional[Iterable[str]] = None,
                 dependencies_kind: str = "dependent", derivative_of: Optional[str] = None,
                 getter: Optional[Callable[[], float]] = None,
                 setter: Optional[Callable[[float], None]] = None) -> None:
        """Declare a Real variable; outputs must say which inputs (and states) they depend on
        directly. ``derivative_of`` names the continuous state (declared before) this variable is the
        time derivative of: the model description gets ``derivative`` and ModelStructure/Derivatives
        (with ``depends_on``: the states and inputs it depends on)."""
        if derivative_of is not None and derivative_of not in self._meta:
            raise SlaveDefinitionError(
                f"FMU '{self.modelName}': variable '{name}' is the derivative of '{derivative_of}', "
                f"which is not declared before it")
        if derivative_of is not None and depends_on is None:
            raise SlaveDefinitionError(
                f"FMU '{self.modelName}': derivative '{name}' must declare depends_on (its states and "
                f"inputs)")
        if unit not in UNIT_EXPONENTS:
            raise SlaveDefinitionError(
                f"FMU '{self.modelName}': variable '{name}' has unit {unit!r}; expected one of "
                f"{sorted(UNIT_EXPONENTS)}")
        if minimum is not None and maximum is not None and minimum > maximum:
            raise SlaveDefinitionError(
                f"FMU '{self.modelName}': variable '{name}' has min {minimum} > max {maximum}")
        self._add(Real, name, causality, description, variability, getter, setter,
                  _Meta(unit, minimum, maximum, depends_on, dependencies_kind, derivative_of))

    def add_integer(self, name: str, *, causality: str, description: str,
                    minimum: Optional[int] = None, maximum: Optional[int] = None,
                    variability: Optional[str] = None,
                    depends_on: Optional[Iterable[str]] = None,
                    getter: Optional[Callable[[], int]] = None,
                    setter: Optional[Callable[[int], None]] = None) -> None:
        """Declare an Integer variable (parameters are ``fixed``)."""
        self._add(Integer, name, causality, description, variability, getter, setter,
                  _Meta(None, minimum, maximum, depends_on, "dependent"))

    def add_boolean(self, name: str, *, causality: str, description: str,
                    variability: Optional[str] = None,
                    depends_on: Optional[Iterable[str]] = None,
                    getter: Optional[Callable[[], bool]] = None,
                    setter: Optional[Callable[[bool], None]] = None) -> None:
        """Declare a Boolean variable (parameters are ``fixed``)."""
        self._add(Boolean, name, causality, description, variability, getter, setter,
                  _Meta(None, None, None, depends_on, "dependent"))

    def add_string(self, name: str, *, causality: str, description: str,
                   variability: Optional[str] = None,
                   depends_on: Optional[Iterable[str]] = None,
                   getter: Optional[Callable[[], str]] = None,
                   setter: Optional[Callable[[str], None]] = None) -> None:
        """Declare a String variable."""
        self._add(String, name, causality, description, variability, getter, setter,
                  _Meta(None, None, None, depends_on, "dependent"))

    def add_last_error_output(self) -> None:
        """Declare the String output ``last_error``: the message of the last failed call, or ""."""
        self.add_string("last_error", causality="output", variability="discrete", depends_on=(),
                        description="message of the last failed initialization or step "
                                    "(empty if none); also sent to the FMI logger")

    def _add(self, kind, name, causality, description, variability, getter, setter, meta):
        if causality not in _CAUSALITY:
            raise SlaveDefinitionError(
                f"FMU '{self.modelName}': variable '{name}' has causality {causality!r}; "
                f"expected one of {sorted(_CAUSALITY)}")
        if not description:
            raise SlaveDefinitionError(f"FMU '{self.modelName}': variable '{name}' has no description")
        if variability is None:
            if causality == "parameter":
                variability = "fixed"
            else:
                variability = "continuous" if kind is Real else "discrete"
        if variability not in _VARIABILITY:
            raise SlaveDefinitionError(
                f"FMU '{self.modelName}': variable '{name}' has variability {variability!r}; "
                f"expected one of {sorted(_VARIABILITY)}")
        if kind is not Real and variability == "continuous":
            raise SlaveDefinitionError(
                f"FMU '{self.modelName}': {kind.__name__} variable '{name}' cannot be continuous")
        if causality == "output" and meta.dependencies is None:
            raise SlaveDefinitionError(
                f"FMU '{self.modelName}': output '{name}' must declare depends_on (the inputs it "
                f"depends on directly; () for none)")
        if name in self._meta:
            raise SlaveDefinitionError(f"FMU '{self.modelName}': variable '{name}' declared twice")
        # FMI 2.0 forbids the attribute `initial` on inputs; parameters are exact, outputs and locals
        # (state derivatives) calculated.
        initial = {"parameter": Fmi2Initial.exact, "output": Fmi2Initial.calculated,
                   "local": Fmi2Initial.calculated}.get(causality)
        variable = kind(name, causality=_CAUSALITY[causality], description=description,
                        variability=_VARIABILITY[variability], initial=initial,
                        getter=getter, setter=setter)
        self.register_variable(variable)
        if variable.setter is None and causality not in ("output", "local"):
            raise SlaveDefinitionError(
                f"FMU '{self.modelName}': {causality} '{name}' has no setter and no attribute")
        self._meta[name] = meta
        vr = variable.value_reference
        self._getters[kind][vr] = variable.getter
        if causality not in ("output", "local"):
            self._setters[kind][vr] = variable.setter

    # ----------------------------------------------------------------------------- errors
    def report_error(self, message: str) -> None:
        """Remember `message` in ``last_error`` and send it to the FMI logger as an error."""
        self.last_error = message
        self.log(message, status=Fmi2Status.error)

    def fail_initialization(self, message: str):
        """Report `message`, refuse every later step, and raise (pythonfmu: fmi2Fatal)."""
        self.report_error(message)
        self.initialization_failure = message
        self.fmi_state = step_rules.INIT_FAILED
        raise SlaveInitializationError(message)

    # ----------------------------------------------------------------------------- get / set
    def _lookup(self, table, kind, vr):
        try:
            return table[kind][vr]
        except KeyError:
            raise TypeError(f"FMU '{self.modelName}': valueReference {vr} is not a settable/"
                            f"readable {kind.__name__} variable") from None

    def get_real(self, vrs):
        getters = self._getters[Real]
        try:
            return [float(getters[vr]()) for vr in vrs]
        except KeyError as exc:
            self._lookup(self._getters, Real, exc.args[0])
            raise

    def set_real(self, vrs, values):
        setters = self._setters[Real]
        try:
            for vr, value in zip(vrs, values, strict=False):
                setters[vr](value)
        except KeyError as exc:
            self._lookup(self._setters, Real, exc.args[0])
            raise

    def get_integer(self, vrs):
        return [int(self._lookup(self._getters, Integer, vr)()) for vr in vrs]

    def set_integer(self, vrs, values):
        for vr, value in zip(vrs, values, strict=False):
            self._lookup(self._setters, Integer, vr)(int(value))

    def get_boolean(self, vrs):
        return [bool(self._lookup(self._getters, Boolean, vr)()) for vr in vrs]

    def set_boolean(self, vrs, values):
        for vr, value in zip(vrs, values, strict=False):
            self._lookup(self._setters, Boolean, vr)(bool(value))

    def get_string(self, vrs):
        return [str(self._lookup(self._getters, String, vr)()) for vr in vrs]

    def set_string(self, vrs, values):
        for vr, value in zip(vrs, values, strict=False):
            self._lookup(self._setters, String, vr)(str(value))

    # ----------------------------------------------------------------------------- description
    def to_xml(self, model_options: Optional[Mapping[str, str]] = None) -> Element:
        """pythonfmu's description plus units, ranges, complete ModelStructure and our tool name."""
        options = {"canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true", **(model_options or {})}
        root = super().to_xml(options)
        root.set("generationTool", GENERATION_TOOL)
        if self.number_of_event_indicators:  # for a native flavour's Model Exchange (same description)
            root.set("numberOfEventIndicators", str(self.number_of_event_indicators))
        self._add_unit_definitions(root)
        self._annotate_variables(root)
        self._write_model_structure(root)
        return root

    def _used_units(self) -> list[str]:
        return sorted({m.unit for m in self._meta.values() if m.unit is not None})

    def _add_unit_definitions(self, root: Element) -> None:
        units = Element("UnitDefinitions")
        for unit in self._used_units():
            node = SubElement(units, "Unit", {"name": unit})
            SubElement(node, "BaseUnit", {k: str(v) for k, v in UNIT_EXPONENTS[unit].items()})
        # FMI 2.0 order: ModelExchange?, CoSimulation?, UnitDefinitions?, TypeDefinitions?, ...
        position = [child.tag for child in root].index("CoSimulation") + 1
        root.insert(position, units)

    def _annotate_variables(self, root: Element) -> None:
        by_name = {v.name: v for v in self.vars.values()}
        index = self._index_of()
        for node in _required(root, "ModelVariables"):
            meta = self._meta[node.get("name", "")]
            typed = node[0]
            if meta.unit is not None:
                typed.set("unit", meta.unit)
            if meta.derivative_of is not None:
                typed.set("derivative", str(index[meta.derivative_of]))
            if meta.minimum is not None:
                typed.set("min", _xml_number(meta.minimum))
            if meta.maximum is not None:
                typed.set("max", _xml_number(meta.maximum))
            # FMI 2.0 attribute order inside <Real>: unit before min/max before start (cosmetic).
            start = typed.attrib.pop("start", None)
            if start is not None:
                # pythonfmu writes a Real start with 16 digits (math.pi / 2 -> 1.570796326794897, 2 ulps
                # off): write the slave's value so that it reads back exactly (a host, the native flavour)
                value = by_name[node.get("name")].start if typed.tag == "Real" else None
                typed.set("start", _xml_number(value) if isinstance(value, float) else start)

    def _index_of(self) -> dict[str, int]:
        return {v.name: position + 1 for position, v in enumerate(self.vars.values())}

    def _write_model_structure(self, root: Element) -> None:
        root.remove(_required(root, "ModelStructure"))
        structure = SubElement(root, "ModelStructure")
        index = self._index_of()
        inputs = {v.name for v in self.vars.values() if v.causality == Fmi2Causality.input}
        states = {m.derivative_of for m in self._meta.values() if m.derivative_of is not None}
        outputs = [v for v in self.vars.values() if v.causality == Fmi2Causality.output]
        derivatives = [v for v in self.vars.values() if self._meta[v.name].derivative_of is not None]
        for tag, unknowns in (("Outputs", outputs), ("Derivatives", derivatives)):
            if unknowns:
                self._write_unknowns(SubElement(structure, tag), unknowns, index, inputs | states)
        # FMI 2.0: InitialUnknowns are the outputs with initial approx/calculated and the states and
        # derivatives (in index order); without a dependencies attribute each may depend on every
        # exact parameter and input.
        initial = {index[v.name] for v in outputs if v.initial in (Fmi2Initial.calculated, Fmi2Initial.approx)}
        initial |= {index[name] for name in states} | {index[v.name] for v in derivatives}
        if initial:
            node = SubElement(structure, "InitialUnknowns")
            for position in sorted(initial):
                SubElement(node, "Unknown", {"index": str(position)})

    def _write_unknowns(self, node: Element, unknowns, index: dict[str, int], knowns: set[str]) -> None:
        for v in unknowns:
            meta = self._meta[v.name]
            deps = list(meta.dependencies if meta.dependencies is not None else ())
            unknown = [d for d in deps if d not in knowns]
            if unknown:
                raise SlaveDefinitionError(
                    f"FMU '{self.modelName}': '{v.name}' depends on {unknown}, which are not inputs "
                    f"or states; those are {sorted(knowns)}")
            refs = sorted(index[d] for d in deps)
            SubElement(node, "Unknown", {
                "index": str(index[v.name]),
                "dependencies": " ".join(map(str, refs)),
                "dependenciesKind": " ".join([meta.dependencies_kind] * len(refs)),
            })


def _xml_number(value) -> str:
    """An XML number that reads back as exactly ``value``: 16 significant digits where they do, else
    repr (17 at most, the shortest that round-trips)."""
    if isinstance(value, int) and not isinstance(value, bool):
        return str(value)
    text = f"{value:.16g}"
    return text if float(text) == value else repr(float(value))


for _name in _ENTRY_POINTS:
    setattr(EyecosimSlave, _name, _guarded(getattr(EyecosimSlave, _name)))
del _name
