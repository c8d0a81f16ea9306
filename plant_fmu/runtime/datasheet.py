"""The robot's data sheet: geometry, link inertias and check values, loaded from `data/diamond.toml`.

The TOML conventions are in docs/model.md ("Conventions"). Angles (keys ending in ``_deg``) are
converted to radians here, so every other module works in SI units. Every value is validated: a bad
entry raises `DatasheetError` naming the file, the key, the expected and the actual value.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "DatasheetError",
    "LINK_NAMES",
    "LINK_AXES",
    "LinkData",
    "CheckValues",
    "Datasheet",
    "DEFAULT_DATASHEET_PATH",
    "load_datasheet",
    "parse_datasheet",
]

#: The four rigid links in the order used everywhere (parameter names, variants, tables).
LINK_NAMES = ("proximal_1", "proximal_2", "distal_1", "distal_2")

#: The (axis, toward) pair each link must have: the model's kinematic structure (README "Links").
LINK_AXES = {
    "proximal_1": ("a", "c"),
    "proximal_2": ("a", "b"),
    "distal_1": ("c", "d"),
    "distal_2": ("b", "d"),
}

DEFAULT_DATASHEET_PATH = Path(__file__).resolve().parent.parent / "data" / "diamond.toml"


class DatasheetError(ValueError):
    """The data sheet is missing a key or holds a value outside its allowed range."""


@dataclass(frozen=True)
class LinkData:
    """One rigid link: mass [kg], |O -> CoM| [m], CoM arc from its axis [rad], principal moments about
    the CoM along the link frame's x, y, z [kg m^2]."""

    name: str
    axis: str
    toward: str
    mass: float
    com_distance: float
    com_arc: float
    inertia_com: tuple[float, float, float]


@dataclass(frozen=True)
class CheckValues:
    """Reference values at the operating point, for a first check of a derivation (README)."""

    mass_matrix: tuple[tuple[float, float], tuple[float, float]]
    gravity_vector: tuple[float, float]
    joint_jacobian: tuple[tuple[float, float], tuple[float, float]]


@dataclass(frozen=True)
class Datasheet:
    """The whole data sheet in SI units (angles in radians)."""

    proximal_arc: float  # alpha
    distal_arc: float  # beta
    gravity: tuple[float, float, float]
    links: tuple[LinkData, ...]  # in LINK_NAMES order
    operating_point: tuple[float, float]  # (phi, gamma)
    check_values: CheckValues | None
    source: str

    def link(self, name: str) -> LinkData:
        """The link called `name` (one of `LINK_NAMES`)."""
        for link in self.links:
            if link.name == name:
                return link
        raise DatasheetError(f"{self.source}: no link {name!r}; expected one of {LINK_NAMES}")


def load_datasheet(path: str | Path | None = None) -> Datasheet:
    """Read and validate a data sheet; `path=None` reads the copy shipped in `plant_fmu/data/`."""
    file_path = Path(path) if path is not None else DEFAULT_DATASHEET_PATH
    try:
        with open(file_path, "rb") as handle:
            document = tomllib.load(handle)
    except FileNotFoundError:
        raise DatasheetError(f"data sheet {str(file_path)!r} does not exist") from None
    except tomllib.TOMLDecodeError as error:
        raise DatasheetError(f"data sheet {str(file_path)!r} is not valid TOML: {error}") from None
    return parse_datasheet(document, source=str(file_path))


def parse_datasheet(document: dict, source: str = "<data sheet>") -> Datasheet:
    """Validate a data sheet already parsed from TOML (a dict) and convert it to SI units."""
    geometry = _table(document, "geometry", source)
    alpha_deg = _number(geometry, "proximal_arc_deg", "geometry", source, low=0.0, high=90.0,
                        low_open=True, high_open=True, unit="deg")
    beta_deg = _number(geometry, "distal_arc_deg", "geometry", source, low=0.0, high=90.0,
                       low_open=True, high_open=True, unit="deg")
    gravity = _vector(geometry, "gravity", "geometry", source, unit="m/s^2")

    links_table = _table(document, "links", source)
    unknown = sorted(set(links_table) - set(LINK_NAMES))
    if unknown:
        raise DatasheetError(f"{source}: [links] has unknown link(s) {unknown}; "
                             f"expected exactly {list(LINK_NAMES)}")
    links = tuple(_link(links_table, name, source) for name in LINK_NAMES)

    operating = _table(document, "operating_point", source)
    phi_deg = _number(operating, "phi_deg", "operating_point", source, unit="deg")
    gamma_deg = _number(operating, "gamma_deg", "operating_point", source,
                        low=abs(alpha_deg - beta_deg), high=alpha_deg + beta_deg,
                        low_open=True, high_open=True, unit="deg")

    check_values = None
    if "check_values" in document:
        check = _table(document, "check_values", source)
        check_values = CheckValues(
            mass_matrix=_matrix2(check, "mass_matrix", source),
            gravity_vector=_vector(check, "gravity_vector", "check_values", source, size=2),
            joint_jacobian=_matrix2(check, "joint_jacobian", source),
        )
    return Datasheet(
        proximal_arc=math.radians(alpha_deg),
        distal_arc=math.radians(beta_deg),
        gravity=gravity,
        links=links,
        operating_point=(math.radians(phi_deg), math.radians(gamma_deg)),
        check_values=check_values,
        source=source,
    )


def _link(links_table: dict, name: str, source: str) -> LinkData:
    section = f"links.{name}"
    table = _table(links_table, name, source, where=section)
    expected_axis, expected_toward = LINK_AXES[name]
    for key, expected in (("axis", expected_axis), ("toward", expected_toward)):
        if key not in table:
            raise DatasheetError(f"{source}: [{section}] has no key {key!r}; expected {expected!r}")
        if table[key] != expected:
            raise DatasheetError(f"{source}: [{section}] {key} = {table[key]!r}; expected {expected!r} "
                                 f"(the model's kinematic structure, README 'Links')")
    inertia = _vector(table, "inertia_com", section, source, unit="kg m^2")
    for index, moment in enumerate(inertia):
        if not moment > 0.0:
            raise DatasheetError(f"{source}: [{section}] inertia_com[{index}] = {moment!r}; "
                                 f"expected a positive number (kg m^2)")
    return LinkData(
        name=name,
        axis=expected_axis,
        toward=expected_toward,
        mass=_number(table, "mass", section, source, low=0.0, low_open=True, unit="kg"),
        com_distance=_number(table, "com_distance", section, source, low=0.0, unit="m"),
        com_arc=math.radians(_number(table, "com_arc_deg", section, source, low=-180.0, high=180.0,
                                     unit="deg")),
        inertia_com=inertia,
    )


def _table(document: dict, key: str, source: str, where: str | None = None) -> dict:
    where = where or key
    if key not in document:
        raise DatasheetError(f"{source}: missing table [{where}]")
    value = document[key]
    if not isinstance(value, dict):
        raise DatasheetError(f"{source}: [{where}] must be a table; got {type(value).__name__}")
    return value


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _number(table: dict, key: str, section: str, source: str, low: float | None = None,
            high: float | None = None, low_open: bool = False, high_open: bool = False,
            unit: str = "") -> float:
    if key not in table:
        raise DatasheetError(f"{source}: [{section}] has no key {key!r}")
    value = table[key]
    if not _is_number(value):
        raise DatasheetError(f"{source}: [{section}] {key} = {value!r}; expected a finite number ({unit})")
    value = float(value)
    too_low = low is not None and (value <= low if low_open else value < low)
    too_high = high is not None and (value >= high if high_open else value > high)
    if too_low or too_high:
        left = "(" if low_open or low is None else "["
        right = ")" if high_open or high is None else "]"
        low_text = "-inf" if low is None else f"{low:g}"
        high_text = "inf" if high is None else f"{high:g}"
        raise DatasheetError(f"{source}: [{section}] {key} = {value!r}; expected a value in "
                             f"{left}{low_text}, {high_text}{right} {unit}".rstrip())
    return value


def _vector(table: dict, key: str, section: str, source: str, size: int = 3, unit: str = "") -> tuple:
    if key not in table:
        raise DatasheetError(f"{source}: [{section}] has no key {key!r}")
    value = table[key]
    if not isinstance(value, list) or len(value) != size or not all(_is_number(x) for x in value):
        raise DatasheetError(f"{source}: [{section}] {key} = {value!r}; expected a list of {size} "
                             f"finite numbers ({unit})".replace(" ()", ""))
    return tuple(float(x) for x in value)


def _matrix2(table: dict, key: str, source: str) -> tuple:
    if key not in table:
        raise DatasheetError(f"{source}: [check_values] has no key {key!r}")
    value = table[key]
    if (not isinstance(value, list) or len(value) != 2
            or not all(isinstance(row, list) and len(row) == 2 and all(_is_number(x) for x in row)
                       for row in value)):
        raise DatasheetError(f"{source}: [check_values] {key} = {value!r}; expected a 2x2 list of "
                             f"finite numbers")
    return tuple(tuple(float(x) for x in row) for row in value)
