"""The free response of a perturbed robot: the gravity sag that the nominal-parameter IDC leaves.

With u = 0 the robot starts at rest at X0 = (phi0, gamma0) under the IDC + PD inner loop. The IDC
uses the nominal parameters, so on a perturbed robot gravity is compensated imperfectly: at rest
J^T tau = M̂(X) Kp (X0 - X) + Ĝ(X), so the robot moves until M̂(X) Kp (X0 - X) = G(X) - Ĝ(X)
(`static_sag`). On the nominal robot G = Ĝ and nothing moves.

* `free_response(config)`: y after each step of the simulated free response (`Plant`, the FMU's
  equations); `gravity_sag(config)`: per channel the largest |y| within t_end, signed.
* `gravity_sensitivities(channel)`: d(static sag)/d(factor) at the nominal robot, from the exact
  difference of the gravity torque mismatch (G is linear in each mass and CoM factor; the inertia
  factors do not enter G, so theirs is 0).
* `worst_corner(channel)`: the corner of the ±10 % box with the largest sag on one channel. The
  2^12 corners are too many to simulate, so the search starts at the two corners the sensitivities
  point to (each mass/CoM factor at the end that moves the channel up, or down; the inertia factors,
  which act only through the transient, at the upper end) and from each simulates the 12 neighbours
  (one factor flipped each), moving to the worst while it sags more; the larger of the two ends is
  returned. It sags at least as much as each of its 12 neighbours (a local maximum; the linear
  sensitivities alone miss the worst φ corner, because the large γ sag changes the φ gravity torque).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Mapping, NamedTuple

from .runtime.datasheet import Datasheet, load_datasheet
from .runtime.dynamics import FastDynamics
from .runtime.factors import FACTORS, PERTURBATION_FACTORS, link_factors
from .runtime.robot import INPUT_MODE_SETPOINT, Plant, PlantConfig
from .variants import PERTURBATION_RANGE

__all__ = ["Sag", "Corner", "FreeResponseError", "inner_loop_channels", "free_response", "gravity_sag", "static_sag", "gravity_sensitivities",
           "worst_corner", "SAG_TIME", "SAG_STEP"]

#: The free run's length [s] and communication step [s]: the paper's 3 s runs at 1 kHz.
SAG_TIME = 3.0
SAG_STEP = 1e-3

# Newton on the static equation stops when a step is below this [rad] (1e3 ulp of the 0.87 rad pose)
# or after this many iterations (the equation is smooth and its Jacobian close to M̂ Kp).
_NEWTON_STEP = 1e-13
_NEWTON_ITERATIONS = 50


class FreeResponseError(ValueError):
    """A configuration that does not describe a free response from rest (the field is named)."""


class Sag(NamedTuple):
    """Per channel the value of y with the largest |y| [rad] (signed; 0 when the robot stays put)."""

    y1: float
    y2: float


class Corner(NamedTuple):
    """A corner of the perturbation box and its sag, with the sags of its 12 neighbours."""

    factors: dict[str, float]          # every factor at the box's lower or upper end
    sag: Sag
    neighbours: dict[str, Sag]         # {flipped factor: sag of the corner with it flipped}
    start: dict[str, float]            # the corner the sensitivities point to
    moves: int                         # neighbour moves from `start` (0: the start was the worst)
    simulations: int                   # free runs simulated


def _from_rest(config: PlantConfig) -> PlantConfig:
    for name, expected in (("input_mode", INPUT_MODE_SETPOINT), ("phi_dot0", 0.0), ("gamma_dot0", 0.0)):
        if getattr(config, name) != expected:
            raise FreeResponseError(f"free response from rest: PlantConfig.{name} = "
                                    f"{getattr(config, name)!r}; expected {expected!r}")
    return config


def inner_loop_channels(config: PlantConfig | None = None) -> tuple[tuple[tuple[float, ...], tuple[float, ...]], ...]:
    """Per channel (φ, γ) the transfer function u → y of the nominal robot under its IDC + PD, as
    (numerator, denominator) coefficients in descending powers of s: Kp/(s² + Kd s + Kp). The IDC
    cancels the nominal dynamics exactly, so this is the nominal robot, not a linearization."""
    cfg = config if config is not None else PlantConfig()
    return (((float(cfg.Kp1),), (1.0, float(cfg.Kd1), float(cfg.Kp1))),
            ((float(cfg.Kp2),), (1.0, float(cfg.Kd2), float(cfg.Kp2))))


def free_response(config: PlantConfig | None = None, t_end: float = SAG_TIME, h: float = SAG_STEP,
                  datasheet: Datasheet | None = None):
    """(y1, y2) [rad] after each of the `t_end / h` steps of `h` [s] with u = 0, from rest at
    (phi0, gamma0) (a generator: the plant model is stepped as it is consumed)."""
    plant = Plant(_from_rest(config if config is not None else PlantConfig()), datasheet)
    steps = round(t_end / h) if h > 0.0 and math.isfinite(t_end) and math.isfinite(h) else 0
    if steps < 1:
        raise FreeResponseError(f"free response: t_end = {t_end!r} s, h = {h!r} s; expected t_end >= h > 0")
    for _ in range(steps):
        plant.do_step(h)
        yield plant.y1, plant.y2


def gravity_sag(config: PlantConfig | None = None, t_end: float = SAG_TIME, h: float = SAG_STEP,
                datasheet: Datasheet | None = None) -> Sag:
    """Per channel the y with the largest |y| over the free response (`free_response`) [rad]."""
    peak1 = peak2 = 0.0
    for y1, y2 in free_response(config, t_end, h, datasheet):
        if abs(y1) > abs(peak1):
            peak1 = y1
        if abs(y2) > abs(peak2):
            peak2 = y2
    return Sag(peak1, peak2)


def _solve2(m: tuple, v: tuple[float, float]) -> tuple[float, float]:
    (a, b), (c, d) = m
    det = a * d - b * c
    return (d * v[0] - b * v[1]) / det, (a * v[1] - c * v[0]) / det


def static_sag(config: PlantConfig | None = None, datasheet: Datasheet | None = None) -> tuple[float, float]:
    """(y1, y2) [rad] where the free response comes to rest: M̂(X) Kp (X0 - X) = G(X) - Ĝ(X), by
    Newton's method with a finite-difference Jacobian."""
    cfg = _from_rest(config if config is not None else PlantConfig())
    sheet = datasheet if datasheet is not None else load_datasheet()
    robot = FastDynamics(sheet, cfg.link_factors(), cfg.gravity_on)
    nominal = FastDynamics(sheet, None, cfg.gravity_on, robot.geometry)
    kp = (cfg.Kp1, cfg.Kp2)

    def residual(x):
        (m11, m12), (_, m22) = nominal.mass_matrix(*x)
        e1, e2 = kp[0] * (cfg.phi0 - x[0]), kp[1] * (cfg.gamma0 - x[1])
        g, g_hat = robot.gravity_vector(*x), nominal.gravity_vector(*x)
        return m11 * e1 + m12 * e2 - (g[0] - g_hat[0]), m12 * e1 + m22 * e2 - (g[1] - g_hat[1])

    x = [cfg.phi0, cfg.gamma0]
    for _ in range(_NEWTON_ITERATIONS):
        r = residual(x)
        step = math.sqrt(2.2e-16)  # forward differences: half the digits of the Jacobian
        columns = []
        for k in range(2):
            shifted = list(x)
            shifted[k] += step
            rk = residual(shifted)
            columns.append(((rk[0] - r[0]) / step, (rk[1] - r[1]) / step))
        jacobian = ((columns[0][0], columns[1][0]), (columns[0][1], columns[1][1]))
        dx = _solve2(jacobian, (-r[0], -r[1]))
        x = [x[0] + dx[0], x[1] + dx[1]]
        if max(abs(dx[0]), abs(dx[1])) < _NEWTON_STEP:
            return x[0] - cfg.phi0, x[1] - cfg.gamma0
    raise FreeResponseError(f"static_sag: Newton's method did not converge in {_NEWTON_ITERATIONS} iterations "
                            f"(last step {max(abs(dx[0]), abs(dx[1])):.3g} rad)")


def gravity_sensitivities(channel: int, config: PlantConfig | None = None,
                          datasheet: Datasheet | None = None) -> dict[str, float]:
    """{factor: d y_channel / d factor} [rad per unit factor] of the static sag at `config`'s pose,
    to first order: -(M̂ Kp)^-1 dG/df with dG/df the exact difference of G over a unit factor change
    (G is linear in each mass and CoM factor; 0 for the inertia factors). channel: 1 (φ) or 2 (γ)."""
    if channel not in (1, 2):
        raise FreeResponseError(f"gravity_sensitivities: channel = {channel!r}; expected 1 (phi) or 2 (gamma)")
    cfg = _from_rest(config if config is not None else PlantConfig())
    sheet = datasheet if datasheet is not None else load_datasheet()
    nominal = FastDynamics(sheet, None, cfg.gravity_on)
    pose = (cfg.phi0, cfg.gamma0)
    g0 = nominal.gravity_vector(*pose)
    (m11, m12), (m21, m22) = nominal.mass_matrix(*pose)
    stiffness = ((m11 * cfg.Kp1, m12 * cfg.Kp2), (m21 * cfg.Kp1, m22 * cfg.Kp2))
    result = {}
    for factor in FACTORS:
        shifted = FastDynamics(sheet, link_factors({factor.name: 2.0}), cfg.gravity_on, nominal.geometry)
        g = shifted.gravity_vector(*pose)
        offset = _solve2(stiffness, (g0[0] - g[0], g0[1] - g[1]))
        result[factor.name] = offset[channel - 1]
    return result


def _corner(config: PlantConfig, values: Mapping[str, float]) -> PlantConfig:
    return dataclasses.replace(config, **values)


def worst_corner(channel: int, config: PlantConfig | None = None, box: tuple[float, float] = PERTURBATION_RANGE,
                 t_end: float = SAG_TIME, h: float = SAG_STEP, datasheet: Datasheet | None = None) -> Corner:
    """The corner of `box` (every factor at its lower or upper end) with the largest |sag| on
    `channel` (1: φ, 2: γ), found from the sensitivities' signs and checked against its 12
    neighbours (module docstring)."""
    cfg = config if config is not None else PlantConfig()
    low, high = box
    if not low < 1.0 < high:
        raise FreeResponseError(f"worst_corner: box = {box!r}; expected (low, high) with low < 1 < high")
    slopes = gravity_sensitivities(channel, cfg, datasheet)
    simulations = 0

    def sag_of(values):
        nonlocal simulations
        simulations += 1
        return gravity_sag(_corner(cfg, values), t_end, h, datasheet)

    def size(sag):
        return abs(sag[channel - 1])

    def climb(values):
        """Move to the worst of the 12 neighbours while it sags more; (corner, sag, neighbours, moves)."""
        sag, moves = sag_of(values), 0
        while True:
            flipped = {name: {**values, name: low if values[name] == high else high} for name in PERTURBATION_FACTORS}
            neighbours = {name: sag_of(corner) for name, corner in flipped.items()}
            worse = max(neighbours, key=lambda name: size(neighbours[name]))
            if size(neighbours[worse]) <= size(sag):
                return values, sag, neighbours, moves
            values, sag, moves = flipped[worse], neighbours[worse], moves + 1

    results = []
    for direction in (1.0, -1.0):
        start = {name: (high if direction * slope > 0.0 or slope == 0.0 else low) for name, slope in slopes.items()}
        results.append((start, climb(start)))
    start, (values, sag, neighbours, moves) = max(results, key=lambda result: size(result[1][1]))
    return Corner(values, sag, neighbours, start, moves, simulations)
