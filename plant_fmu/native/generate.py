"""Generate the DiamondRobot model's data header ``robot_data.h`` for the hand-written C in ``c/``.

Nothing numeric is typed twice: the data sheet (`plant_fmu.runtime.datasheet`, in SI units), the
`PlantConfig` fields (their order, FMI types, defaults, ranges and range texts from
`robot.PARAMETER_INFO`), the inputs and outputs (`INPUT_INFO`, `OUTPUT_INFO`), Python's own error
texts and the substep rule's constants (`inner_loop.closed_loop_rate`, `integrator`) are read from the
package and written as C data. The code is ``c/diamond_robot.{h,c}``, written by hand with the
formulas of `dynamics.make_terms_evaluator`, `dynamics.dynamics_coefficients`, `robot.Plant` and
`integrator.rk4_second_order` in the same order of operations, so the C agrees with the Python
flavour bit for bit against the same libm (docs/model.md, "The model in C").

    python -m plant_fmu.native OUT_DIR    # writes OUT_DIR/diamond_robot.{h,c} and robot_data.h
"""
from __future__ import annotations

import inspect
import math
import re
import sys
from dataclasses import fields
from pathlib import Path

from ..runtime.datasheet import LINK_NAMES, Datasheet, load_datasheet
from ..runtime.inner_loop import CORIOLIS_RATE_MARGIN, GRAVITY_RATE, TORQUE_RATE, VISCOUS_RATE
from ..runtime.integrator import MAX_RATE_TIMES_STEP, MAX_SUBSTEPS
from ..runtime.robot import (
    INPUT_INFO,
    INPUT_MODE_SETPOINT,
    OUTPUT_INFO,
    PARAMETER_INFO,
    Plant,
    PlantConfig,
    _range_text,
)
from ..runtime.states import ACCELERATIONS, STATES
from .files import C_DIR, DATA_NAME, HEADER_NAME, MODEL_FILES, SOURCE_NAME

__all__ = ["GenerationError", "HEADER_NAME", "SOURCE_NAME", "DATA_NAME", "MODEL_FILES", "C_DIR", "robot_data_header",
           "robot_sources", "write_robot_sources", "main"]

_FMI_TYPES = ("Real", "Integer", "Boolean")
_TYPE_PREFIX = {"Real": "REAL", "Integer": "INT", "Boolean": "BOOL"}


class GenerationError(ValueError):
    """The Python model has something the C templates cannot express (a new output, a bad name)."""


def _c_double(value: float) -> str:
    """An exact C double literal (repr round-trips; C compilers round decimal literals correctly)."""
    value = float(value)
    if not math.isfinite(value):
        raise GenerationError(f"cannot write the non-finite number {value!r} as a C literal")
    text = repr(value)
    return text if any(c in text for c in ".en") else text + ".0"


def _c_string(text: str) -> str:
    if not text.isascii() or not text.isprintable():
        raise GenerationError(f"string {text!r} is not printable ASCII; the C messages are ASCII")
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _identifier(prefix: str, name: str) -> str:
    ident = f"{prefix}_{name}".upper()
    if not ident.replace("_", "").isalnum() or not ident.isascii():
        raise GenerationError(f"name {name!r} does not make a C identifier ({ident!r})")
    return ident


def _python_error_text(action) -> str:
    try:
        action()
    except (ArithmeticError, ValueError) as error:
        return str(error)
    raise GenerationError(f"{action!r} did not raise")  # pragma: no cover


def _parameters_by_type() -> dict[str, list[str]]:
    names = [f.name for f in fields(PlantConfig)]
    if list(PARAMETER_INFO) != names:
        raise GenerationError("PARAMETER_INFO and the PlantConfig fields differ in names or order")
    by_type = {kind: [] for kind in _FMI_TYPES}
    for name in names:
        kind = PARAMETER_INFO[name].type
        if kind not in by_type:
            raise GenerationError(f"parameter {name}: FMI type {kind!r}; expected one of {_FMI_TYPES}")
        by_type[kind].append(name)
    return by_type


def _array(items: list[str]) -> tuple[str, int]:
    """(initializer text, dimension): C99 has no zero-length arrays, so an empty list is {0}."""
    return (", ".join(items), len(items)) if items else ("0", 1)


def _enum(prefix: str, names: list[str], comment: str) -> str:
    if not names:
        return f"/* no {comment} */"
    entries = ",\n".join(f"    {_identifier(prefix, name)} = {index}" for index, name in enumerate(names))
    return f"enum {{  /* {comment} */\n{entries}\n}};"


def _check_interface(source: str) -> None:
    """The hand-written C assigns every output of OUTPUT_INFO, and no other, in its order."""
    assigned = [name.lower() for name in re.findall(r"outputs\[ROBOT_OUTPUT_([A-Z0-9_]+)\]\s*=", source)]
    if assigned != list(OUTPUT_INFO):
        raise GenerationError(f"OUTPUT_INFO is {list(OUTPUT_INFO)}; {SOURCE_NAME} computes {assigned} "
                              f"(update robot_outputs in {C_DIR / SOURCE_NAME})")
    step_inputs = [p for p in inspect.signature(Plant.do_step).parameters if p not in ("self", "h")]
    if step_inputs != list(INPUT_INFO):
        raise GenerationError(f"Plant.do_step takes the inputs {step_inputs}, INPUT_INFO lists "
                              f"{list(INPUT_INFO)}; the C checks them in INPUT_INFO order")


def _interface_block() -> str:
    """Counts, indices, names and defaults of the parameters, inputs and outputs."""
    by_type = _parameters_by_type()
    defaults = PlantConfig()
    lines = []
    for key, kind in (("REAL", "Real"), ("INT", "Integer"), ("BOOL", "Boolean")):
        lines.append(f"#define ROBOT_N_{key}_PARAMS {len(by_type[kind])}")
    lines += [f"#define ROBOT_N_INPUTS {len(INPUT_INFO)}", f"#define ROBOT_N_OUTPUTS {len(OUTPUT_INFO)}",
              "/* array dimensions: C99 has no zero-length arrays, so an empty list has one entry */"]
    for key, kind in (("REAL", "Real"), ("INT", "Integer"), ("BOOL", "Boolean")):
        lines.append(f"#define ROBOT_{key}_DIM {_array(by_type[kind])[1]}")
    link_enum = ",\n".join(f"    {_identifier('ROBOT_LINK', name)} = {i}" for i, name in enumerate(LINK_NAMES))
    lines += [f"#define ROBOT_N_LINKS {len(LINK_NAMES)}", f"enum {{  /* datasheet.LINK_NAMES */\n{link_enum}\n}};"]
    lines += ["", "/* Indices into the parameter, input and output arrays (PlantConfig field order per FMI type). */"]
    lines += [_enum("ROBOT_" + _TYPE_PREFIX[kind], by_type[kind], f"{kind} parameters") for kind in _FMI_TYPES]
    lines.append(_enum("ROBOT_INPUT", list(INPUT_INFO), "inputs"))
    lines.append(_enum("ROBOT_OUTPUT", list(OUTPUT_INFO), "outputs"))
    lines += [f"#define ROBOT_N_STATES {len(STATES)}  /* the continuous states (plant_fmu.runtime.states) */",
              f"#define ROBOT_N_ACCELERATIONS {len(ACCELERATIONS)}"]
    lines += ["", "/* Names of the DiamondRobot.fmu variables, in the order of the arrays above. */"]
    for key, names in (("real_param", by_type["Real"]), ("int_param", by_type["Integer"]),
                       ("bool_param", by_type["Boolean"]), ("input", list(INPUT_INFO)),
                       ("output", list(OUTPUT_INFO)), ("state", list(STATES)),
                       ("acceleration", list(ACCELERATIONS))):
        text, dim = _array([_c_string(n) for n in names])
        lines.append(f"static const char *const robot_{key}_names[{dim}] = {{{text}}};")
    lines += ["", "/* PlantConfig defaults (the FMU's start values). */"]
    for key, kind, c_type in (("real", "Real", "double"), ("int", "Integer", "int"), ("bool", "Boolean", "int")):
        names = by_type[kind]
        if kind == "Real":
            items = [_c_double(getattr(defaults, n)) for n in names]
        elif kind == "Integer":
            items = [str(int(getattr(defaults, n))) for n in names]
        else:
            items = ["1" if getattr(defaults, n) else "0" for n in names]
        text, dim = _array(items)
        lines.append(f"static const {c_type} robot_{key}_param_defaults[{dim}] = {{{text}}};")
    return "\n".join(lines)


def _bound(value) -> tuple[str, str]:
    if value is None:
        return "0", "0.0"
    if float(value) != value:
        raise GenerationError(f"range bound {value!r} is not exactly a double")
    return "1", _c_double(value)


def _model_block(sheet: Datasheet) -> str:
    """The data sheet, the parameter table, the factor indices and Python's constants."""
    by_type = _parameters_by_type()
    if tuple(link.name for link in sheet.links) != LINK_NAMES:
        raise GenerationError(f"{sheet.source}: links {[l.name for l in sheet.links]}; expected {LINK_NAMES}")
    links = []
    for link in sheet.links:
        inertia = ", ".join(_c_double(x) for x in link.inertia_com)
        links.append(f"    {{{_c_string(link.name)}, {_c_double(link.mass)}, {_c_double(link.com_distance)}, "
                     f"{_c_double(link.com_arc)}, {{{inertia}}}}}")
    datasheet_block = "\n".join([
        f"/* The data sheet {Path(sheet.source).name} (plant_fmu.runtime.datasheet.load_datasheet, SI units). */",
        f"static const double robot_proximal_arc = {_c_double(sheet.proximal_arc)};  /* alpha [rad] */",
        f"static const double robot_distal_arc = {_c_double(sheet.distal_arc)};  /* beta [rad] */",
        "static const double robot_gravity[3] = {" + ", ".join(_c_double(g) for g in sheet.gravity)
        + "};  /* m/s^2 */",
        "static const RobotLinkData robot_links[ROBOT_N_LINKS] = {  /* name, mass, com_distance, "
        "com_arc, inertia_com */",
        ",\n".join(links),
        "};",
    ])
    index = {kind: {name: i for i, name in enumerate(names)} for kind, names in by_type.items()}
    type_code = {"Real": "ROBOT_TYPE_REAL", "Integer": "ROBOT_TYPE_INTEGER", "Boolean": "ROBOT_TYPE_BOOLEAN"}
    checks = []
    for name, info in PARAMETER_INFO.items():
        has_min, low = _bound(info.min)
        has_max, high = _bound(info.max)
        checks.append(f"    {{{type_code[info.type]}, {index[info.type][name]}, {_c_string(name)}, {has_min}, "
                      f"{has_max}, {low}, {high}, {_c_string(_range_text(info))}}}")
    factor_rows = []
    for link in LINK_NAMES:
        names = [f"{kind}_factor_{link}" for kind in ("mass", "com", "inertia")]
        for n in names:
            if n not in index["Real"]:
                raise GenerationError(f"PlantConfig has no Real parameter {n} (PlantConfig.link_factors)")
        factor_rows.append("    {" + ", ".join(_identifier("ROBOT_REAL", n) for n in names) + "}")
    constants_block = "\n".join([
        "/* Python's constants and error texts. */",
        f"#define ROBOT_INPUT_MODE_SETPOINT {int(INPUT_MODE_SETPOINT)}  /* robot.INPUT_MODE_SETPOINT */",
        f"#define ROBOT_RAD_TO_DEG {_c_double(math.degrees(1.0))}  /* math.degrees(x) = x * this */",
        f"#define ROBOT_ZERO_DIVISION_MESSAGE {_c_string(_python_error_text(lambda: 1.0 / 0.0))}",
        f"#define ROBOT_DOMAIN_MESSAGE {_c_string(_python_error_text(lambda: math.sqrt(-1.0)))}",
        "/* The substep rule's constants (integrator, inner_loop). */",
        f"#define ROBOT_MAX_RATE_TIMES_STEP ({_c_double(MAX_RATE_TIMES_STEP)})",
        f"#define ROBOT_MAX_RATE_TIMES_STEP_TEXT {_c_string(format(MAX_RATE_TIMES_STEP, 'g'))}",
        f"#define ROBOT_MAX_SUBSTEPS ({_c_double(MAX_SUBSTEPS)})",
        f"#define ROBOT_MAX_SUBSTEPS_TEXT {_c_string(str(MAX_SUBSTEPS))}",
        f"#define ROBOT_GRAVITY_RATE ({_c_double(GRAVITY_RATE)})",
        f"#define ROBOT_CORIOLIS_RATE_MARGIN ({_c_double(CORIOLIS_RATE_MARGIN)})",
        f"#define ROBOT_VISCOUS_RATE ({_c_double(VISCOUS_RATE)})",
        f"#define ROBOT_TORQUE_RATE ({_c_double(TORQUE_RATE)})",
    ])
    return "\n".join([
        datasheet_block, "",
        "/* Every PlantConfig field in its order (PlantConfig.validate checks them in this order). */",
        f"#define ROBOT_N_PARAMS {len(checks)}",
        "static const RobotParamCheck robot_param_checks[ROBOT_N_PARAMS] = {", ",\n".join(checks), "};", "",
        "/* Real-parameter index of the (mass, com, inertia) factor of each link. */",
        "static const int robot_factor_index[ROBOT_N_LINKS][3] = {", ",\n".join(factor_rows), "};", "",
        constants_block,
    ])


def robot_data_header(datasheet: Datasheet | None = None) -> str:
    """The text of ``robot_data.h`` for `datasheet` (default: the shipped data sheet)."""
    sheet = datasheet if datasheet is not None else load_datasheet()
    return "\n".join([
        f"/* {DATA_NAME}: the data of the DiamondRobot model (diamond_robot.c) in C99.",
        " *",
        " * GENERATED by plant_fmu.native.generate from the plant_fmu package (PlantConfig, INPUT_INFO,",
        f" * OUTPUT_INFO, the data sheet {Path(sheet.source).name}); do not edit, regenerate.",
        " * Included by diamond_robot.h after the RobotLinkData and RobotParamCheck types. */",
        "#ifndef ROBOT_DATA_H", "#define ROBOT_DATA_H", "",
        _interface_block(), "",
        "#ifdef ROBOT_MODEL_DATA   /* the model's own tables: diamond_robot.c only */",
        _model_block(sheet),
        "#endif", "", "#endif /* ROBOT_DATA_H */", ""])


def robot_sources(datasheet: Datasheet | None = None) -> dict[str, str]:
    """{file name: C text} of the model for `datasheet` (default: the shipped data sheet): the
    hand-written `MODEL_FILES` (``diamond_robot.h`` is the API) and the generated ``robot_data.h``.
    Pure: writes nothing. Raises GenerationError if the C and the Python interface disagree."""
    files = {name: (C_DIR / name).read_text(encoding="utf-8") for name in MODEL_FILES}
    _check_interface(files[SOURCE_NAME])
    files[DATA_NAME] = robot_data_header(datasheet)
    return files


def write_robot_sources(out_dir: str | Path, datasheet: Datasheet | None = None) -> tuple[Path, ...]:
    """Write the model's files (`robot_sources`) into `out_dir` (created if missing); returns their
    paths, the .c files to compile among them."""
    from fmibuild.atomic import write_text  # each file whole or not at all, with the user's umask

    out = Path(out_dir)
    sources = robot_sources(datasheet)  # everything generated before anything is written
    out.mkdir(parents=True, exist_ok=True)
    return tuple(write_text(out / name, text) for name, text in sources.items())


def main(argv: list[str] | None = None) -> int:
    """``python -m plant_fmu.native OUT_DIR``."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m plant_fmu.native OUT_DIR", file=sys.stderr)
        return 2
    for path in write_robot_sources(args[0]):
        print(path)
    return 0
