"""The simulated robot as the FMU sees it: `PlantConfig` (every FMU parameter) and `Plant`.

`Plant` integrates the perturbed robot M(X) Ẍ + C(X, Ẋ) Ẋ + G(X) = Jᵀ (τ + τ_friction) in task
coordinates X = (φ, γ) with fixed-step RK4 (`substeps` per communication step). In setpoint mode
(input_mode 0) τ comes from the nominal IDC + PD (`inner_loop.py`) with X* = (phi0 + u1, gamma0 + u2),
evaluated at every RK4 stage; in torque mode (1) τ = (tau_cmd1, tau_cmd2). Then τ is clamped to
±tau_max (0 = no limit), and joint friction τ_f,i = −viscous_i θ̇_i − coulomb_i sign(θ̇_i) acts on
θ1, θ2. Inputs are held constant over a step (zero-order hold).

The pose is checked after every substep: within `singularity_margin` of a singularity `do_step`
raises `WorkspaceError` (naming φ, γ and the margin) and the plant keeps its last good state (the
state before that `do_step`), so a host can retry or stop; no output is ever NaN.

Outputs (attributes named as the FMU outputs, `OUTPUT_INFO`): tau1, tau2 are the torques applied
at the current state with the last step's inputs; tip_x, tip_y, tip_z the tool tip at
`insertion_depth` from O along −d (into the eye, `kinematics.tool_tip`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, make_dataclass
from typing import Mapping, NamedTuple

from .datasheet import Datasheet, load_datasheet
from .dynamics import FastDynamics, FastGeometry, LinkFactors, make_terms_evaluator
from .factors import FACTORS, link_factors
from .inner_loop import DEFAULT_KD, DEFAULT_KP, InverseDynamicsController, closed_loop_rate, inertia_scales
from .integrator import MAX_RATE_TIMES_STEP, IntegratorError, rk4_second_order, substeps_for
from .kinematics import WorkspaceError, check_workspace, opening_angle, tool_tip, workspace_limits

__all__ = [
    "ParameterError",
    "StepError",
    "WorkspaceError",
    "ParameterInfo",
    "OutputInfo",
    "PlantConfig",
    "PARAMETER_INFO",
    "OUTPUT_INFO",
    "INPUT_INFO",
    "INPUT_MODE_SETPOINT",
    "INPUT_MODE_TORQUE",
    "Plant",
]

INPUT_MODE_SETPOINT = 0
INPUT_MODE_TORQUE = 1


class ParameterError(ValueError):
    """A plant parameter of the wrong type or outside its allowed range."""


class StepError(ValueError):
    """A `do_step` argument that is not a finite number (or a step size that is not positive)."""


class ParameterInfo(NamedTuple):
    """How a parameter appears in the model description: FMI type, unit, range, description."""

    type: str  # "Real" | "Integer" | "Boolean"
    unit: str  # "" when dimensionless
    min: float | None
    max: float | None
    description: str


class OutputInfo(NamedTuple):
    """Unit and description of an output (or an input) of the plant."""

    unit: str
    description: str


_FACTOR_MIN, _FACTOR_MAX = 0.1, 10.0
# Ranges of the other Real parameters (docs/interfaces.md): wide enough for any study of this robot,
# narrow enough that no value is lost in rounding (phi0 = 1e17 froze the response: φ* = φ0 + u
# rounds to φ0) or asks for more substeps than a run can take.
_PHI0_MAX = 2.0 * math.pi    # [rad] one turn either way covers every azimuth
_RATE_MAX = 50.0             # [rad/s] initial rates (the robot moves at ~1 rad/s)
_KP_MAX = 1e6                # [1/s²] |λ| up to 1000 1/s
_KD_MAX = 1e4                # [1/s]
_VISCOUS_MAX = 10.0          # [N m s/rad] (time constant M/b ~ 0.2 ms at the maximum)
_TORQUE_MAX = 100.0          # [N m] friction and torque limits (gravity needs ~0.5 N m)


@dataclass(frozen=True)
class _OperatingPoint:
    """`PlantConfig`'s fields before the perturbation factors (the field order is the FMU's
    value-reference order): input mode, operating point, initial rates, inner-loop gains."""

    input_mode: int = INPUT_MODE_SETPOINT
    phi0: float = math.radians(90.0)
    gamma0: float = math.radians(50.0)
    phi_dot0: float = 0.0
    gamma_dot0: float = 0.0
    Kp1: float = DEFAULT_KP[0]
    Kp2: float = DEFAULT_KP[1]
    Kd1: float = DEFAULT_KD[0]
    Kd2: float = DEFAULT_KD[1]


# The 12 perturbation factors as fields (default 1), generated from `factors.FACTORS`.
_PerturbationFactors = make_dataclass(
    "_PerturbationFactors", [(factor.name, float, 1.0) for factor in FACTORS], bases=(_OperatingPoint,),
    frozen=True, namespace={"__module__": __name__})


@dataclass(frozen=True)
class PlantConfig(_PerturbationFactors):
    """Every FMU parameter of DiamondRobot.fmu with its default (docs/interfaces.md); frozen, so a
    `Plant` built from it cannot drift from it (use `dataclasses.replace` for variations). Fields in
    order: those of `_OperatingPoint`, the factors of `factors.FACTORS`, then the ones below."""

    viscous1: float = 0.0
    viscous2: float = 0.0
    coulomb1: float = 0.0
    coulomb2: float = 0.0
    tau_max1: float = 0.0
    tau_max2: float = 0.0
    gravity_on: bool = True
    substeps: int = 1
    insertion_depth: float = 0.012
    singularity_margin: float = math.radians(5.0)

    @classmethod
    def from_parameters(cls, parameters: Mapping[str, object] | None = None) -> "PlantConfig":
        """A config from {FMU parameter name: value}; unknown names raise `ParameterError`."""
        parameters = dict(parameters or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(parameters) - known)
        if unknown:
            raise ParameterError(f"unknown plant parameter(s) {unknown}; expected names from "
                                 f"{sorted(known)}")
        return cls(**parameters)

    def link_factors(self) -> dict[str, LinkFactors]:
        """{link: LinkFactors(mass, com, inertia)} from the 12 perturbation factors."""
        return link_factors({factor.name: getattr(self, factor.name) for factor in FACTORS})

    def validate(self, datasheet: Datasheet | None = None) -> "PlantConfig":
        """Check every field's type and range (`PARAMETER_INFO`) and that (phi0, gamma0) lies inside
        the workspace margins of `datasheet` (default: the shipped one); returns self."""
        for field in fields(self):
            info = PARAMETER_INFO[field.name]
            value = getattr(self, field.name)
            if info.type == "Boolean":
                if not isinstance(value, bool):
                    raise ParameterError(f"parameter {field.name} = {value!r}; expected a Boolean "
                                         f"(True or False)")
                continue
            if info.type == "Integer":
                if not isinstance(value, int) or isinstance(value, bool):
                    raise ParameterError(f"parameter {field.name} = {value!r}; expected an Integer "
                                         f"in {_range_text(info)}")
            elif (not isinstance(value, (int, float)) or isinstance(value, bool)
                  or not math.isfinite(value)):
                raise ParameterError(f"parameter {field.name} = {_number(value)}; expected a finite Real "
                                     f"in {_range_text(info)}")
            if (info.min is not None and value < info.min) or (info.max is not None and value > info.max):
                raise ParameterError(f"parameter {field.name} = {_number(value)}; expected a value in "
                                     f"{_range_text(info)}")
        sheet = datasheet if datasheet is not None else load_datasheet()
        low, high = workspace_limits(sheet.proximal_arc, sheet.distal_arc)
        margin = self.singularity_margin
        if not high - low > 2.0 * margin:
            raise ParameterError(
                f"parameter singularity_margin = {_number(margin)} rad leaves no workspace: expected less "
                f"than half of alpha + beta - |alpha - beta| = {high - low:.6g} rad")
        if not low + margin < self.gamma0 < high - margin:
            raise ParameterError(
                f"parameter gamma0 = {_number(self.gamma0)} rad is within the singularity margin "
                f"{margin:.6g} rad; expected {low + margin:.6g} < gamma0 < {high - margin:.6g} rad "
                f"(singularities at gamma = {low:.6g} and {high:.6g} rad)")
        return self


def _number(value) -> str:
    """A number in a message as the C flavour writes it: a float as %.17g (reads back exactly), else repr."""
    return format(value, ".17g") if isinstance(value, float) else repr(value)


def _range_text(info: ParameterInfo) -> str:
    low = "-inf" if info.min is None else f"{info.min:g}"
    high = "inf" if info.max is None else f"{info.max:g}"
    return f"[{low}, {high}]" + (f" {info.unit}" if info.unit else "")


def _parameter_info() -> dict[str, ParameterInfo]:
    info = {
        "input_mode": ParameterInfo("Integer", "", 0, 1,
                                    "0 = setpoint: u1, u2 drive the nominal IDC + PD inner loop; "
                                    "1 = torque: tau_cmd1, tau_cmd2 are the actuator torques"),
        "phi0": ParameterInfo("Real", "rad", -_PHI0_MAX, _PHI0_MAX,
                              "operating point and initial azimuth of the tool axis (y1 = phi - phi0)"),
        "gamma0": ParameterInfo("Real", "rad", 0.0, math.pi,
                                "operating point and initial polar angle of the tool axis "
                                "(y2 = gamma - gamma0); must lie inside the singularity margins"),
        "phi_dot0": ParameterInfo("Real", "rad/s", -_RATE_MAX, _RATE_MAX, "initial azimuth rate"),
        "gamma_dot0": ParameterInfo("Real", "rad/s", -_RATE_MAX, _RATE_MAX, "initial polar-angle rate"),
        "Kp1": ParameterInfo("Real", "1/s2", 0.0, _KP_MAX, "inner-loop proportional gain, channel 1 (phi)"),
        "Kp2": ParameterInfo("Real", "1/s2", 0.0, _KP_MAX, "inner-loop proportional gain, channel 2 (gamma)"),
        "Kd1": ParameterInfo("Real", "1/s", 0.0, _KD_MAX, "inner-loop derivative gain, channel 1 (phi)"),
        "Kd2": ParameterInfo("Real", "1/s", 0.0, _KD_MAX, "inner-loop derivative gain, channel 2 (gamma)"),
    }
    for factor in FACTORS:
        info[factor.name] = ParameterInfo("Real", "", _FACTOR_MIN, _FACTOR_MAX, factor.description)
    info.update({
        "viscous1": ParameterInfo("Real", "N.m.s/rad", 0.0, _VISCOUS_MAX, "viscous friction on joint theta1"),
        "viscous2": ParameterInfo("Real", "N.m.s/rad", 0.0, _VISCOUS_MAX, "viscous friction on joint theta2"),
        "coulomb1": ParameterInfo("Real", "N.m", 0.0, _TORQUE_MAX, "Coulomb friction torque on joint theta1"),
        "coulomb2": ParameterInfo("Real", "N.m", 0.0, _TORQUE_MAX, "Coulomb friction torque on joint theta2"),
        "tau_max1": ParameterInfo("Real", "N.m", 0.0, _TORQUE_MAX, "torque limit of actuator 1 (0 = no limit)"),
        "tau_max2": ParameterInfo("Real", "N.m", 0.0, _TORQUE_MAX, "torque limit of actuator 2 (0 = no limit)"),
        "gravity_on": ParameterInfo("Boolean", "", None, None,
                                    "gravity acts on the robot (and the nominal IDC compensates it)"),
        "substeps": ParameterInfo("Integer", "", 1, 1000,
                                  "minimum RK4 substeps per communication step (more when the step "
                                  "size needs them: docs/model.md, substep rule)"),
        "insertion_depth": ParameterInfo("Real", "m", 0.0, 0.1,
                                         "distance of the tool tip from the remote centre of motion "
                                         "O, along the tool axis into the eye (-d)"),
        "singularity_margin": ParameterInfo("Real", "rad", 0.001, 0.5,
                                            "closest allowed distance of gamma to a singularity "
                                            "(gamma -> |alpha-beta| and gamma -> alpha+beta)"),
    })
    return info


#: Per PlantConfig field: FMI type, unit, min, max, description (the FMU builder's source).
PARAMETER_INFO: dict[str, ParameterInfo] = _parameter_info()

#: The plant's inputs.
INPUT_INFO: dict[str, OutputInfo] = {
    "u1": OutputInfo("rad", "setpoint mode: command for phi as deviation from phi0"),
    "u2": OutputInfo("rad", "setpoint mode: command for gamma as deviation from gamma0"),
    "tau_cmd1": OutputInfo("N.m", "torque mode: torque of actuator 1 (joint theta1)"),
    "tau_cmd2": OutputInfo("N.m", "torque mode: torque of actuator 2 (joint theta2)"),
}

#: The plant's outputs, named as the `Plant` attributes and the FMU variables.
OUTPUT_INFO: dict[str, OutputInfo] = {
    "phi": OutputInfo("rad", "azimuth of the tool axis d"),
    "gamma": OutputInfo("rad", "polar angle of the tool axis d from the base axis a"),
    "y1": OutputInfo("rad", "phi - phi0"),
    "y2": OutputInfo("rad", "gamma - gamma0"),
    "phi_dot": OutputInfo("rad/s", "azimuth rate"),
    "gamma_dot": OutputInfo("rad/s", "polar-angle rate"),
    "theta1": OutputInfo("rad", "actuated joint angle 1 (phi + A)"),
    "theta2": OutputInfo("rad", "actuated joint angle 2 (phi - A)"),
    "tau1": OutputInfo("N.m", "applied torque of actuator 1 (after the torque limit)"),
    "tau2": OutputInfo("N.m", "applied torque of actuator 2 (after the torque limit)"),
    "tip_x": OutputInfo("m", "tool tip x in the base frame"),
    "tip_y": OutputInfo("m", "tool tip y in the base frame (up)"),
    "tip_z": OutputInfo("m", "tool tip z in the base frame (along the base axis a)"),
}


class Plant:
    """The perturbed robot with its inner loop, stepped by `do_step` (pure Python, stdlib only)."""

    def __init__(self, config: PlantConfig | None = None, datasheet: Datasheet | None = None) -> None:
        self.datasheet = datasheet if datasheet is not None else load_datasheet()
        self.config = (config if config is not None else PlantConfig()).validate(self.datasheet)
        cfg = self.config
        self.geometry = FastGeometry(self.datasheet)
        self.dynamics = FastDynamics(self.datasheet, cfg.link_factors(), cfg.gravity_on, self.geometry)
        self.nominal = FastDynamics(self.datasheet, None, cfg.gravity_on, self.geometry)
        self.controller = InverseDynamicsController(self.nominal, (cfg.Kp1, cfg.Kp2), (cfg.Kd1, cfg.Kd2))
        low, high = workspace_limits(self.datasheet.proximal_arc, self.datasheet.distal_arc)
        self._gamma_low = low + cfg.singularity_margin
        self._gamma_high = high - cfg.singularity_margin
        self._held = [float(cfg.phi0), float(cfg.gamma0), 0.0, 0.0]
        self._acceleration, self._torques = self._make_model()
        self._scales = inertia_scales(cfg.link_factors())
        self._setpoint = cfg.input_mode == INPUT_MODE_SETPOINT
        self._rest_rate = self.rate_bound(0.0, 0.0)
        self._speed_rate = self.rate_bound(1.0, 0.0) - self._rest_rate
        self._torque_rate = self.rate_bound(0.0, 1.0) - self._rest_rate
        self._error_speed = math.sqrt(max(cfg.Kp1, cfg.Kp2, 0.0) / self._scales[0])
        self.reset()

    # -- state ------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the initial state (phi0, gamma0, phi_dot0, gamma_dot0) with zero inputs."""
        cfg = self.config
        self._held[:] = [float(cfg.phi0), float(cfg.gamma0), 0.0, 0.0]  # zero inputs
        self._set_state(float(cfg.phi0), float(cfg.gamma0), float(cfg.phi_dot0), float(cfg.gamma_dot0))
        self.steps = 0  # communication steps taken since the last reset (time is the host's: t0 + k h)
        self.last_substeps = 0  # RK4 substeps the last do_step took (the substep rule's choice)

    def _set_state(self, phi: float, gamma: float, phi_dot: float, gamma_dot: float) -> None:
        self.phi = phi
        self.gamma = gamma
        self.phi_dot = phi_dot
        self.gamma_dot = gamma_dot
        self.y1 = phi - self.config.phi0
        self.y2 = gamma - self.config.gamma0
        self._derived = None
        self._applied_torques = None

    @property
    def state(self) -> tuple[float, float, float, float]:
        """(φ, γ, φ̇, γ̇)."""
        return self.phi, self.gamma, self.phi_dot, self.gamma_dot

    # -- the model ---------------------------------------------------------------------------------
    def _make_model(self):
        """(acceleration, torques): Ẍ(X, Ẋ) and the applied (τ1, τ2) with the held inputs, as
        closures over precomputed constants. This is the hot path, so the IDC of `inner_loop`, the
        torque limits and the friction are written out here; tests check them against
        `InverseDynamicsController` and M Ẍ + C Ẋ + G = Jᵀ(τ + τ_f)."""
        cfg = self.config
        setpoint = cfg.input_mode == INPUT_MODE_SETPOINT
        terms = make_terms_evaluator(self.dynamics, self.nominal)
        held = self._held  # [φ*, γ*, τ_cmd1, τ_cmd2], updated in place by do_step
        kp1, kp2, kd1, kd2 = float(cfg.Kp1), float(cfg.Kp2), float(cfg.Kd1), float(cfg.Kd2)
        tmax1, tmax2 = float(cfg.tau_max1), float(cfg.tau_max2)
        limit1, limit2 = tmax1 > 0.0, tmax2 > 0.0
        b1, b2 = float(cfg.viscous1), float(cfg.viscous2)
        f1, f2 = float(cfg.coulomb1), float(cfg.coulomb2)
        friction = b1 > 0.0 or b2 > 0.0 or f1 > 0.0 or f2 > 0.0

        def torques(phi, gamma, phi_dot, gamma_dot):
            if setpoint:
                _, _, _, _, _, a1, n11, n12, n22, nh1, nh2 = terms(phi, gamma, phi_dot, gamma_dot)
                acc1 = kp1 * (held[0] - phi) - kd1 * phi_dot
                acc2 = kp2 * (held[1] - gamma) - kd2 * gamma_dot
                force = n11 * acc1 + n12 * acc2 + nh1
                ratio = (n12 * acc1 + n22 * acc2 + nh2) / a1
                t1 = 0.5 * (force + ratio)
                t2 = 0.5 * (force - ratio)
            else:
                t1 = held[2]
                t2 = held[3]
            if limit1:
                t1 = tmax1 if t1 > tmax1 else (-tmax1 if t1 < -tmax1 else t1)
            if limit2:
                t2 = tmax2 if t2 > tmax2 else (-tmax2 if t2 < -tmax2 else t2)
            return t1, t2

        def acceleration(phi, gamma, phi_dot, gamma_dot):
            m11, m12, m22, h1, h2, a1, n11, n12, n22, nh1, nh2 = terms(phi, gamma, phi_dot, gamma_dot)
            if setpoint:  # τ = J⁻ᵀ (M̂ (Kp (X* − X) − Kd Ẋ) + ĥ)
                acc1 = kp1 * (held[0] - phi) - kd1 * phi_dot
                acc2 = kp2 * (held[1] - gamma) - kd2 * gamma_dot
                force = n11 * acc1 + n12 * acc2 + nh1
                ratio = (n12 * acc1 + n22 * acc2 + nh2) / a1
                t1 = 0.5 * (force + ratio)
                t2 = 0.5 * (force - ratio)
            else:
                t1 = held[2]
                t2 = held[3]
            if limit1:
                t1 = tmax1 if t1 > tmax1 else (-tmax1 if t1 < -tmax1 else t1)
            if limit2:
                t2 = tmax2 if t2 > tmax2 else (-tmax2 if t2 < -tmax2 else t2)
            if friction:
                rate1 = phi_dot + a1 * gamma_dot
                rate2 = phi_dot - a1 * gamma_dot
                t1 -= b1 * rate1 + (f1 if rate1 > 0.0 else (-f1 if rate1 < 0.0 else 0.0))
                t2 -= b2 * rate2 + (f2 if rate2 > 0.0 else (-f2 if rate2 < 0.0 else 0.0))
            q1 = t1 + t2 - h1
            q2 = a1 * (t1 - t2) - h2
            det = m11 * m22 - m12 * m12
            return (m22 * q1 - m12 * q2) / det, (m11 * q2 - m12 * q1) / det

        return acceleration, torques

    # -- stepping -----------------------------------------------------------------------------------
    def rate_bound(self, speed: float, torque: float) -> float:
        """`inner_loop.closed_loop_rate` for this robot at task speed |φ̇| + |γ̇| = `speed` with the
        largest commanded |τ| = `torque` (torque mode) [1/s]: the substep rule's ρ."""
        cfg = self.config
        return closed_loop_rate((cfg.Kp1, cfg.Kp2), (cfg.Kd1, cfg.Kd2), cfg.input_mode == INPUT_MODE_SETPOINT,
                                cfg.gravity_on, self._scales, max(cfg.viscous1, cfg.viscous2),
                                cfg.singularity_margin, speed, torque)

    def substeps_for(self, h: float) -> int:
        """RK4 substeps `do_step(h)` takes from the current state and held inputs: the substep rule
        (`integrator.substeps_for`) with `substeps` as the minimum. The speed is the current one plus,
        in setpoint mode, the peak speed sqrt(max Kp / low)·|X* − X|₁ of the loop's response to its
        error; raises `IntegratorError` when h needs more than `MAX_SUBSTEPS`.

        `rate_bound(speed, torque)` written as rest rate + per-speed rate · speed + torque term (equal
        up to rounding; on the hot path, once per communication step)."""
        held = self._held
        speed = abs(self.phi_dot) + abs(self.gamma_dot)
        if self._setpoint:
            speed += self._error_speed * (abs(held[0] - self.phi) + abs(held[1] - self.gamma))
            rate = self._rest_rate + self._speed_rate * speed
        else:
            torque = max(abs(held[2]), abs(held[3]))
            rate = self._rest_rate + self._speed_rate * speed + self._torque_rate * math.sqrt(torque)
        need = h * rate / MAX_RATE_TIMES_STEP
        if need <= self.config.substeps:  # the common case: the user's substeps suffice
            return self.config.substeps
        return substeps_for(h, self.config.substeps, rate)

    def do_step(self, h: float, u1: float = 0.0, u2: float = 0.0, tau_cmd1: float = 0.0,
                tau_cmd2: float = 0.0) -> None:
        """Advance by the communication step h [s] with inputs held, in `substeps_for(h)` RK4 substeps
        (at least `substeps`, more when h is large for the dynamics' fastest rate).

        Raises `StepError` for a non-finite argument or h <= 0 and `WorkspaceError` when the pose
        comes within the singularity margin; in both cases the state stays as it was.
        """
        if not (h > 0.0 and math.isfinite(h)):
            raise StepError(f"do_step: step size h = {_number(h)}; expected a finite positive number of "
                            f"seconds")
        for name, value in (("u1", u1), ("u2", u2), ("tau_cmd1", tau_cmd1), ("tau_cmd2", tau_cmd2)):
            if not math.isfinite(value):
                raise StepError(f"do_step: input {name} = {_number(value)}; expected a finite number")
        held = self._held
        previous_inputs = held[:]
        held[0] = self.config.phi0 + u1
        held[1] = self.config.gamma0 + u2
        held[2] = tau_cmd1
        held[3] = tau_cmd2
        try:
            substeps = self.substeps_for(h)
        except IntegratorError as error:
            held[:] = previous_inputs
            raise StepError(f"do_step from phi = {self.phi:.6g} rad, gamma = {self.gamma:.6g} rad: {error}; "
                            f"the state is unchanged") from error
        dt = h / substeps
        acceleration = self._acceleration
        low, high = self._gamma_low, self._gamma_high
        phi, gamma, phi_dot, gamma_dot = self.phi, self.gamma, self.phi_dot, self.gamma_dot
        try:
            for _ in range(substeps):
                phi, gamma, phi_dot, gamma_dot = rk4_second_order(acceleration, phi, gamma, phi_dot,
                                                                  gamma_dot, dt)
                if not low < gamma < high:
                    check_workspace(phi, gamma, self.datasheet.proximal_arc, self.datasheet.distal_arc,
                                    self.config.singularity_margin)
        except WorkspaceError as error:
            held[:] = previous_inputs
            if error.margin == self.config.singularity_margin:
                raise
            # an RK4 stage left the open workspace: report it against the plant's own margin
            check_workspace(error.phi, error.gamma, self.datasheet.proximal_arc, self.datasheet.distal_arc,
                            self.config.singularity_margin)
            raise
        except (ZeroDivisionError, OverflowError, ValueError) as error:
            held[:] = previous_inputs
            raise StepError(f"do_step failed from phi = {self.phi:.6g} rad, gamma = {self.gamma:.6g} rad "
                            f"with h = {_number(h)}: {error}") from error
        if not (math.isfinite(phi) and math.isfinite(phi_dot) and math.isfinite(gamma_dot)):
            held[:] = previous_inputs
            raise StepError(f"do_step from phi = {self.phi:.6g} rad, gamma = {self.gamma:.6g} rad with "
                            f"h = {_number(h)} gave a non-finite state (phi = {_number(phi)}, "
                            f"phi_dot = {_number(phi_dot)}, gamma_dot = {_number(gamma_dot)}); the state "
                            f"is unchanged")
        self._set_state(phi, gamma, phi_dot, gamma_dot)
        self.steps += 1
        self.last_substeps = substeps

    def acceleration(self) -> tuple[float, float]:
        """Ẍ at the current state with the last step's inputs [rad/s^2]."""
        return self._acceleration(self.phi, self.gamma, self.phi_dot, self.gamma_dot)

    # -- outputs derived from the state (computed once per step, on first use) ---------------------
    def _derive(self) -> tuple:
        if self._derived is None:
            phi, gamma = self.phi, self.gamma
            opening = opening_angle(gamma, self.datasheet.proximal_arc, self.datasheet.distal_arc)
            self._derived = (phi + opening, phi - opening) + tool_tip(phi, gamma, self.config.insertion_depth)
        return self._derived

    def _applied(self) -> tuple[float, float]:
        if self._applied_torques is None:
            self._applied_torques = self._torques(self.phi, self.gamma, self.phi_dot, self.gamma_dot)
        return self._applied_torques

    theta1 = property(lambda self: self._derive()[0], doc="actuated joint angle 1 [rad]")
    theta2 = property(lambda self: self._derive()[1], doc="actuated joint angle 2 [rad]")
    tip_x = property(lambda self: self._derive()[2], doc="tool tip x [m]")
    tip_y = property(lambda self: self._derive()[3], doc="tool tip y [m]")
    tip_z = property(lambda self: self._derive()[4], doc="tool tip z [m]")
    tau1 = property(lambda self: self._applied()[0], doc="applied torque of actuator 1 [N m]")
    tau2 = property(lambda self: self._applied()[1], doc="applied torque of actuator 2 [N m]")

    def outputs(self) -> dict[str, float]:
        """{output name: value} for every name in `OUTPUT_INFO`."""
        return {name: float(getattr(self, name)) for name in OUTPUT_INFO}

    # -- energies (for tests and diagnostics) --------------------------------------------------------
    def kinetic_energy(self) -> float:
        """T = Ẋᵀ M Ẋ / 2 of the (perturbed) robot [J]."""
        return self.dynamics.kinetic_energy(self.phi, self.gamma, self.phi_dot, self.gamma_dot)

    def potential_energy(self) -> float:
        """Gravitational potential energy of the (perturbed) robot [J] (0 with gravity off)."""
        return self.dynamics.potential_energy(self.phi, self.gamma)
