"""The 12 perturbation factors are listed once (`plant_fmu.runtime.factors`): PlantConfig's fields, the FMU
parameters and the variants all come from that list, in its order."""
from __future__ import annotations

import dataclasses
import inspect

from plant_fmu import variants
from plant_fmu.runtime.datasheet import LINK_NAMES
from plant_fmu.runtime.dynamics import LinkFactors
from plant_fmu.runtime.factors import FACTORS, PERTURBATION_FACTORS, link_factors
from plant_fmu.runtime.robot import PARAMETER_INFO, PlantConfig


def test_the_factors_are_every_link_times_every_linkfactors_field_in_that_order():
    expected = [f"{kind}_factor_{link}" for link in LINK_NAMES for kind in LinkFactors._fields]
    assert list(PERTURBATION_FACTORS) == expected
    assert [(f.link, f.kind) for f in FACTORS] == [(link, kind) for link in LINK_NAMES
                                                  for kind in LinkFactors._fields]


def test_plantconfig_holds_the_factors_as_consecutive_fields_with_default_one():
    names = [field.name for field in dataclasses.fields(PlantConfig)]
    start = names.index(PERTURBATION_FACTORS[0])
    assert names[start:start + len(PERTURBATION_FACTORS)] == list(PERTURBATION_FACTORS)
    assert names[start - 1] == "Kd2" and names[start + len(PERTURBATION_FACTORS)] == "viscous1"
    defaults = PlantConfig()
    assert all(getattr(defaults, name) == 1.0 for name in PERTURBATION_FACTORS)


def test_the_fmu_parameters_follow_plantconfig_and_describe_each_factor():
    assert list(PARAMETER_INFO) == [field.name for field in dataclasses.fields(PlantConfig)]
    for factor in FACTORS:
        info = PARAMETER_INFO[factor.name]
        assert info.description == factor.description
        assert factor.link.replace("_", " link ") in info.description


def test_link_factors_route_each_value_to_its_link_and_field():
    values = {name: 1.0 + 0.01 * (index + 1) for index, name in enumerate(PERTURBATION_FACTORS)}
    grouped = PlantConfig(**values).link_factors()
    for factor in FACTORS:
        assert getattr(grouped[factor.link], factor.kind) == values[factor.name]
    assert link_factors({}) == {link: LinkFactors() for link in LINK_NAMES}


def test_the_variants_perturb_exactly_the_listed_factors_with_the_named_seed():
    assert variants.PERTURBATION_FACTORS is PERTURBATION_FACTORS
    for _, factors in variants.plant_variants()[1:]:
        assert list(factors) == list(PERTURBATION_FACTORS)
    for function in (variants.plant_variants, variants.monte_carlo_variants):
        assert inspect.signature(function).parameters["seed"].default == variants.VARIANT_SEED
    assert variants.plant_variants() == variants.plant_variants(variants.VARIANT_SEED)
