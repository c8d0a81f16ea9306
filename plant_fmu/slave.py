"""Slave of DiamondRobot.fmu: registers `PlantConfig`/`INPUT_INFO`/`OUTPUT_INFO` and forwards to `Plant`.

Shipped by `plant_fmu.build` inside the FMU's unique package, next to ``fmi`` (fmibuild.runtime)
and ``model`` (the plant model modules), which it imports relatively; it is not meant to be
imported from the source tree.

* Parameters are the `PlantConfig` fields (a loop over `PARAMETER_INFO`, no hand copies); they are
  validated in ``exit_initialization_mode``: a bad one raises (pythonfmu: fmi2Fatal) after logging
  the message naming the parameter, its value and the allowed range, which also stays in the String
  output ``last_error``.
* ``do_step`` forwards the step size to `Plant.do_step` (time is never accumulated here); a
  `WorkspaceError` (φ, γ, margin) or `StepError` returns False (fmi2Discard) with the message in the
  log and in ``last_error``; the plant keeps its last good state, so no output is NaN.
* The data sheet is ``resources/diamond.toml``, read through ``self.resources``.
* fmi2Reset re-creates this object (pythonfmu), so instances never share state.
"""
from __future__ import annotations

import math
import os
from dataclasses import fields

from pythonfmu.default_experiment import DefaultExperiment

from .fmi.slave_base import EyecosimSlave
from .model.datasheet import load_datasheet
from .model.robot import (
    INPUT_INFO,
    OUTPUT_INFO,
    PARAMETER_INFO,
    ParameterError,
    Plant,
    PlantConfig,
    StepError,
    WorkspaceError,
)
from .model.states import ACCELERATIONS, STATE_DERIVATIVES, STATES

__all__ = ["DiamondRobot", "DATASHEET_FILE"]

DATASHEET_FILE = "diamond.toml"


def _unit(unit: str) -> str:
    return unit or "1"


def _depends_on(output: str) -> tuple[str, ...]:
    """Every output is a function of the state; the applied torques also of the inputs (declared
    for Model Exchange, where they are evaluated with the current inputs; in co-simulation they
    use the last step's, and the declaration only over-approximates)."""
    return STATES + (tuple(INPUT_INFO) if output in ("tau1", "tau2") else ())


class DiamondRobot(EyecosimSlave):
    """The ARAS-Diamond 2RT spherical parallel robot with its IDC + PD inner loop."""

    description = ("ARAS-Diamond eye-surgery robot (2RT spherical parallel mechanism): perturbable "
                   "rigid-body dynamics, joint friction, torque limits and the nominal IDC + PD inner "
                   "loop, fixed-step RK4")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=3.0, step_size=0.001)
    number_of_event_indicators = 2  # the singularity margin's two ends (native Model Exchange)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = "DiamondRobot"
        self.datasheet = load_datasheet(os.path.join(self.resources, DATASHEET_FILE))
        defaults = PlantConfig()
        for field in fields(PlantConfig):
            setattr(self, field.name, getattr(defaults, field.name))
        for name in INPUT_INFO:
            setattr(self, name, 0.0)
        self.plant = Plant(defaults, self.datasheet)
        for name, info in INPUT_INFO.items():
            self.add_real(name, causality="input", unit=_unit(info.unit), description=info.description)
        for name, info in OUTPUT_INFO.items():
            self.add_real(name, causality="output", unit=_unit(info.unit), depends_on=_depends_on(name),
                          derivative_of=STATE_DERIVATIVES.get(name), description=info.description,
                          getter=self._output_getter(name))
        for field in fields(PlantConfig):
            self._add_parameter(field.name, PARAMETER_INFO[field.name])
        self.add_last_error_output()
        for name, (state, description) in ACCELERATIONS.items():
            self.add_real(name, causality="local", unit="rad/s2", depends_on=STATES + tuple(INPUT_INFO),
                          derivative_of=state, description=description, getter=self._acceleration_getter(name))

    def _add_parameter(self, name, info):
        common = {"causality": "parameter", "description": info.description}
        if info.type == "Real":
            self.add_real(name, unit=_unit(info.unit), minimum=info.min, maximum=info.max, **common)
        elif info.type == "Integer":
            self.add_integer(name, minimum=info.min, maximum=info.max, **common)
        else:
            self.add_boolean(name, **common)

    def _acceleration_getter(self, name):
        index = list(ACCELERATIONS).index(name)

        def acceleration():
            return self.plant.acceleration()[index]
        return acceleration

    def _output_getter(self, name):
        def output():
            return getattr(self.plant, name)
        return output

    def exit_initialization_mode(self):
        """Build the plant from the parameters; a bad parameter fails initialization."""
        config = PlantConfig(**{field.name: getattr(self, field.name) for field in fields(PlantConfig)})
        try:
            self.plant = Plant(config, self.datasheet)
        except ParameterError as exc:
            self.fail_initialization(
                f"FMU 'DiamondRobot' instance '{self.instance_name}': bad parameter: {exc}")

    def do_step(self, current_time, step_size):
        """One communication step of the plant with the inputs held (zero-order hold)."""
        try:
            self.plant.do_step(step_size, self.u1, self.u2, self.tau_cmd1, self.tau_cmd2)
        except (WorkspaceError, StepError) as exc:
            self.report_error(f"FMU 'DiamondRobot' instance '{self.instance_name}': step from "
                              f"t = {current_time:.17g} s with h = {step_size:.17g} s failed: {exc}")
            return False
        return True

    # ----------------------------------------------------------------------------- FMU state
    def state_layout(self):
        """The native model's EC_MODEL_STATE_LAYOUT (native_fmu/ec_model_robot.h)."""
        return "robot v1: held phi*, gamma*, tau_cmd1, tau_cmd2; phi, gamma, phi_dot, gamma_dot"

    def save_model_state(self):
        """The held inputs and (φ, γ, φ̇, γ̇)."""
        return [*self.plant._held, *self.plant.state]

    def load_model_state(self, numbers, initialized):
        """The plant rebuilt from the restored parameters, then its held inputs and state."""
        if len(numbers) != 8 or not all(math.isfinite(x) for x in numbers):
            raise ValueError(f"FMU 'DiamondRobot' instance '{self.instance_name}': the FMU state's model numbers "
                             f"are not 8 finite numbers ({self.state_layout()})")
        config = PlantConfig(**{field.name: getattr(self, field.name) for field in fields(PlantConfig)})
        plant = Plant(config, self.datasheet)
        plant._held[:] = numbers[:4]
        plant._set_state(*numbers[4:])
        self.plant = plant
