"""The perturbed robots: the paper's "fifteen different models" as a seeded design of experiments.

The paper perturbs "all the parameters of the robot by 10 %" (Sec. II) and identifies 15 perturbed
models. Our parameters are the 12 factors of `PERTURBATION_FACTORS` (listed once in `factors.py`:
mass, CoM distance and inertia about the CoM of each of the four links), each in [0.9, 1.1].

`plant_variants` is a maximin Latin hypercube: for each factor the 15 robots take one value in each
of 15 equal slices of [0.9, 1.1] (so every factor's whole ±10 % range is covered evenly, both ends
included to within 1/15 of the range, which 15 random draws do not guarantee), the slices are paired
at random across factors, and of `CANDIDATES` such designs the one whose closest two robots are
farthest apart is kept (no two robots nearly alike, the box filled rather than one region). All
randomness is `random.Random(seed)`, so the same seed gives the same list on every machine and run.
"""
from __future__ import annotations

import math
import random

from .runtime.factors import PERTURBATION_FACTORS

__all__ = [
    "VariantError",
    "PERTURBATION_FACTORS",
    "PERTURBATION_RANGE",
    "VARIANT_SEED",
    "N_VARIANTS",
    "CANDIDATES",
    "plant_variants",
    "monte_carlo_variants",
]

#: Every factor lies in this closed interval (±10 %, the paper's Sec. II).
PERTURBATION_RANGE = (0.9, 1.1)

#: The default seed of `plant_variants` and `monte_carlo_variants` (the sweeps record it with their
#: results, so a study names the robots it ran).
VARIANT_SEED = 2021

#: Perturbed robots in `plant_variants` (the paper's fifteen).
N_VARIANTS = 15

#: Latin hypercubes drawn; the maximin one is kept.
CANDIDATES = 200


class VariantError(ValueError):
    """A bad argument to a variant generator."""


def _latin_hypercube(rng: random.Random, n: int, dims: int) -> list[list[float]]:
    """n points in [0, 1)^dims, one per slice [k/n, (k+1)/n) in every coordinate."""
    columns = []
    for _ in range(dims):
        slices = list(range(n))
        rng.shuffle(slices)
        columns.append([(k + rng.random()) / n for k in slices])
    return [[columns[d][i] for d in range(dims)] for i in range(n)]


def _min_distance(points: list[list[float]]) -> float:
    best = math.inf
    for i in range(len(points)):
        for j in range(i + 1, len(points)):
            best = min(best, sum((a - b) ** 2 for a, b in zip(points[i], points[j], strict=False)))
    return math.sqrt(best)


def _to_factors(unit_point: list[float]) -> dict[str, float]:
    low, high = PERTURBATION_RANGE
    return {name: round(low + (high - low) * x, 6) for name, x in zip(PERTURBATION_FACTORS, unit_point, strict=False)}


def plant_variants(seed: int = VARIANT_SEED) -> list[tuple[str, dict[str, float]]]:
    """[("nominal", {}), ("pert01", {factor: value}), ..., ("pert15", {...})] (maximin LHS)."""
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise VariantError(f"plant_variants: seed = {seed!r}; expected an integer")
    rng = random.Random(seed)
    best_points, best_score = None, -1.0
    for _ in range(CANDIDATES):
        points = _latin_hypercube(rng, N_VARIANTS, len(PERTURBATION_FACTORS))
        score = _min_distance(points)
        if score > best_score:
            best_points, best_score = points, score
    variants: list[tuple[str, dict[str, float]]] = [("nominal", {})]
    variants += [(f"pert{index:02d}", _to_factors(point)) for index, point in enumerate(best_points, 1)]
    return variants


def monte_carlo_variants(n: int, seed: int = VARIANT_SEED) -> list[tuple[str, dict[str, float]]]:
    """n robots with every factor drawn independently and uniformly from [0.9, 1.1]: names
    "mc0001", ... (zero-padded to the width of n, at least 4), for large robustness sweeps."""
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise VariantError(f"monte_carlo_variants: n = {n!r}; expected an integer >= 1")
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise VariantError(f"monte_carlo_variants: seed = {seed!r}; expected an integer")
    return list(iter_monte_carlo_variants(n, seed))


def iter_monte_carlo_variants(n: int, seed: int = VARIANT_SEED):
    """`monte_carlo_variants` one robot at a time (a sweep of 10⁷ robots never holds them all)."""
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise VariantError(f"monte_carlo_variants: n = {n!r}; expected an integer >= 1")
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise VariantError(f"monte_carlo_variants: seed = {seed!r}; expected an integer")
    rng = random.Random(seed)
    width = max(4, len(str(n)))
    for index in range(1, n + 1):
        yield f"mc{index:0{width}d}", _to_factors([rng.random() for _ in PERTURBATION_FACTORS])
