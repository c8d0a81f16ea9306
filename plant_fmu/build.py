"""Build DiamondRobot.fmu: the plant model (`plant_fmu.runtime`) + `plant_fmu/slave.py` via `fmibuild`."""
from __future__ import annotations

import html
import math
from pathlib import Path

from fmibuild import FmuSource, build_fmu

__all__ = ["build_plant_fmu", "build_native_plant_fmu", "MODEL_FILES", "TITLE"]

_HERE = Path(__file__).resolve().parent
#: The runtime modules shipped in the FMU (stdlib only); the data sheet goes to resources/.
TITLE = "DiamondRobot: ARAS-Diamond eye-surgery robot"
MODEL_FILES = ("datasheet.py", "kinematics.py", "dynamics.py", "factors.py", "inner_loop.py", "integrator.py",
               "robot.py", "states.py")


def _documentation() -> str:
    from .runtime.robot import INPUT_INFO, OUTPUT_INFO, PARAMETER_INFO, PlantConfig

    defaults = PlantConfig()

    def rows(table, with_default):
        out = []
        for name, info in table.items():
            default = getattr(defaults, name) if with_default else ""
            if isinstance(default, float):
                default = f"{default:.6g}"
            out.append(f"<tr><td>{name}</td><td>{html.escape(info.unit or '1')}</td>"
                       f"<td>{html.escape(str(default))}</td><td>{html.escape(info.description)}</td></tr>")
        return "\n".join(out)

    header = "<tr><th>name</th><th>unit</th><th>default</th><th>description</th></tr>"
    return (
        "<p>The ARAS-Diamond eye-surgery robot, a 2RT spherical parallel mechanism, in task "
        "coordinates X = (φ, γ): M(X) Ẍ + C(X, Ẋ) Ẋ + G(X) = Jᵀ(τ + τ_friction), integrated by "
        "fixed-step RK4 (at least <code>substeps</code> per communication step, more when the step "
        "size needs them: every RK4 step keeps rate·dt ≤ 0.1) with the inputs held over the step. "
        "In setpoint mode (input_mode 0) τ comes from the nominal inverse-dynamics "
        "controller with PD gains Kp, Kd tracking (phi0 + u1, gamma0 + u2); in torque mode (1) "
        "τ = (tau_cmd1, tau_cmd2). Outputs have no direct feedthrough from the inputs.</p>\n"
        "<p>Errors: a parameter outside its range fails fmi2ExitInitializationMode; a step that "
        "would come within <code>singularity_margin</code> of a singularity returns fmi2Discard "
        "and keeps the last good state. Both messages (naming the parameter and its range, or φ, "
        "γ and the margin) go to the FMI logger and to the String output "
        "<code>last_error</code>.</p>\n"
        f"<h2>Inputs</h2><table border=1>{header}\n{rows(INPUT_INFO, False)}</table>\n"
        f"<h2>Outputs</h2><table border=1>{header}\n{rows(OUTPUT_INFO, False)}</table>\n"
        f"<h2>Parameters</h2><table border=1>{header}\n{rows(PARAMETER_INFO, True)}</table>\n"
        f"<p>Operating point (default): φ0 = {math.degrees(defaults.phi0):.4g}°, "
        f"γ0 = {math.degrees(defaults.gamma0):.4g}°.</p>")


def build_plant_fmu(out_dir: Path | str) -> Path:
    """Build ``<out_dir>/DiamondRobot.fmu`` and return its path."""
    source = FmuSource(
        model_name="DiamondRobot",
        slave_script=_HERE / "slave.py",
        slave_class="DiamondRobot",
        model_package=_HERE / "runtime",
        model_files=MODEL_FILES,
        resource_files={"diamond.toml": (_HERE / "data" / "diamond.toml").read_bytes()},
        documentation_html=_documentation(),
        title=TITLE,
    )
    return build_fmu(source, out_dir)


def build_native_plant_fmu(python_fmu: Path | str, out_dir: Path | str) -> Path:
    """Build the native ``<out_dir>/DiamondRobot.fmu`` (the generated C model, `plant_fmu.native`)
    with the model description of the pythonfmu flavour ``python_fmu``."""
    from fmibuild.native import build_native_fmu

    from .native.fmu import robot_native_source

    return build_native_fmu(python_fmu, robot_native_source(_documentation(), TITLE), out_dir)
