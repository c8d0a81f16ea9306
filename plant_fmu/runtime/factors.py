"""The 12 perturbation factors, listed once: `PlantConfig`'s fields, the FMU parameters and the
variants are all generated from `FACTORS`.

Per link of the data sheet (`LINK_NAMES` order) one factor on each `LinkFactors` field — the mass,
the distance from O to the centre of mass, the inertia about the centre of mass — named
``<kind>_factor_<link>`` (the FMU parameter name). 1 is the data sheet's value.
"""
from __future__ import annotations

from typing import Mapping, NamedTuple

from .datasheet import LINK_NAMES
from .dynamics import LinkFactors

__all__ = ["Factor", "FACTORS", "PERTURBATION_FACTORS", "link_factors"]


class Factor(NamedTuple):
    """One perturbation factor: its FMU parameter name, link, `LinkFactors` field and description."""

    name: str
    link: str
    kind: str
    description: str


# What each `LinkFactors` field scales, as the FMU's parameter descriptions word it.
_SCALES = {
    "mass": "factor on the mass of the {link} (1 = data sheet)",
    "com": "factor on the distance from O to the centre of mass of the {link} (1 = data sheet)",
    "inertia": "factor on the inertia about the centre of mass of the {link} (1 = data sheet)",
}
if tuple(_SCALES) != LinkFactors._fields:  # pragma: no cover - a guard for whoever edits LinkFactors
    raise ImportError(f"plant_fmu.runtime.factors describes {tuple(_SCALES)}; LinkFactors has "
                      f"{LinkFactors._fields}")

#: The 12 factors in their fixed order (also the FMU's value-reference order): link by link, then
#: mass, com, inertia.
FACTORS: tuple[Factor, ...] = tuple(
    Factor(f"{kind}_factor_{link}", link, kind, text.format(link=link.replace("_", " link ")))
    for link in LINK_NAMES for kind, text in _SCALES.items())

#: The factors' names (FMU parameter names), in `FACTORS` order.
PERTURBATION_FACTORS: tuple[str, ...] = tuple(factor.name for factor in FACTORS)


def link_factors(values: Mapping[str, float]) -> dict[str, LinkFactors]:
    """{link: LinkFactors} from {factor name: value}; a factor missing from `values` is 1."""
    kinds: dict[str, dict[str, float]] = {link: {} for link in LINK_NAMES}
    for factor in FACTORS:
        if factor.name in values:
            kinds[factor.link][factor.kind] = float(values[factor.name])
    return {link: LinkFactors(**given) for link, given in kinds.items()}
