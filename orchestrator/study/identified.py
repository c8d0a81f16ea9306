"""The `identified` design preset: the paper's Sec. II redone on our own robot.

`identify_robot` applies a step of ``step`` rad to u1, then (in a separate run) to u2, of the nominal
robot and of the 15 perturbed robots of `plant_fmu.variants.plant_variants()`, and identifies a
second-order model per channel and robot (`controller_fmu.identification`). It runs the plant FMU
itself (`DiamondRobot.fmu`) through the orchestrator's master, so what is identified is what is
shipped; with ``plant_fmu_path=None`` it runs the pure model `plant_fmu.runtime.robot.Plant` instead (the same
equations, no FMU; for development and as a cross-check).

Incremental responses. The inner loop's IDC uses the nominal parameters, so a perturbed robot at rest
at the operating point is not in equilibrium: its gravity is not exactly compensated and it drifts by
0.03 to 0.2 rad with u = 0 (the standard variants, 3 s). Every robot therefore also gets a run with u = 0, and the
identified step response is y(step) - y(u = 0), the response to the step alone, which is what the
linear model G_p describes (without it, the sag would be read as a gain error of tens of percent).

Then: the nominal model is the median one (`median_response_index` on the step responses per unit
step), the profiles |G_p/G_o - 1| (Eq. 5) of all 16 models are bounded by a fitted weight W (Eq. 6) on
a log grid and the bound is checked (and if need be restored by raising W's gain) on a 25x finer grid
computed from the models. `identified_problem` turns the result into the `DesignProblem` the synthesis
consumes; `cross_coupling_response` gives the data of the paper's Fig. 3.
"""
from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

from controller_fmu.identification import (
    IdentificationError,
    SecondOrderModel,
    WeightFit,
    fit_uncertainty_weight,
    median_response_index,
    multiplicative_profiles,
    second_order_from_step,
    weight_bound_margin,
)
from controller_fmu.problem import ChannelProblem, DesignProblem
from fmibuild.paths import fmu_dir
from orchestrator.cosim.config import FmuInstance, ReferenceConfig, RunConfig
from orchestrator.cosim.fmu_files import sha256_of
from orchestrator.cosim.master import simulate
from plant_fmu.runtime.robot import Plant, PlantConfig
from plant_fmu.variants import VARIANT_SEED, plant_variants

__all__ = [
    "CHANNELS",
    "ChannelIdentification",
    "IdentificationResult",
    "CrossCoupling",
    "identify_robot",
    "identified_problem",
    "cross_coupling_response",
    "default_omega",
    "default_plant_fmu",
]

#: (channel name, input driven, output read); channel 1 is phi, channel 2 is gamma.
CHANNELS: tuple[tuple[str, str, str], ...] = (("phi", "u1", "y1"), ("gamma", "u2", "y2"))

_INSTANCE = "robot"
_FINE_FACTOR = 25


def default_plant_fmu() -> Path | None:
    """``DiamondRobot.fmu`` of the FMU folder (`fmibuild.paths.fmu_dir`) if it has been built, else None."""
    path = fmu_dir() / "DiamondRobot.fmu"
    return path if path.is_file() else None


def default_omega() -> np.ndarray:
    """The fitting grid of the uncertainty weight: 241 points, 1e-3 to 1e3 rad/s (40 per decade)."""
    return np.logspace(-3, 3, 241)


@dataclass(frozen=True)
class ChannelIdentification:
    """Everything identified on one channel, for the 16 robots in ``variant_names`` order.

    ``responses`` are the incremental step responses per unit step (n_robots, len(t)); ``profiles``
    the Eq. 5 profiles of every model against the nominal on ``omega``; ``coupling`` per robot the
    largest |response of the other output| / step; ``fine_margin`` the weight's bound margin on the
    fine grid before any restoration (>= 1: the fit held between its grid points).
    """

    name: str
    variant_names: tuple[str, ...]
    models: tuple[SecondOrderModel, ...]
    t: np.ndarray
    responses: np.ndarray
    nominal_index: int
    omega: np.ndarray
    profiles: np.ndarray
    weight: WeightFit
    fine_margin: float
    coupling: tuple[float, ...]

    @property
    def nominal(self) -> SecondOrderModel:
        """The median model, G_o."""
        return self.models[self.nominal_index]

    @property
    def perturbed(self) -> tuple[SecondOrderModel, ...]:
        """The models other than the nominal (15 for the standard variants)."""
        return tuple(m for i, m in enumerate(self.models) if i != self.nominal_index)


@dataclass(frozen=True)
class IdentificationResult:
    """Both channels and where they came from (backend, FMU SHA-256, variants' seed, h, step)."""

    channels: tuple[ChannelIdentification, ...]
    source: dict = field(default_factory=dict)

    def channel(self, name: str) -> ChannelIdentification:
        """The channel called ``name`` ("phi" or "gamma")."""
        for ch in self.channels:
            if ch.name == name:
                return ch
        raise IdentificationError(
            f"identification result has no channel {name!r}; expected one of {[c.name for c in self.channels]}"
        )


@dataclass(frozen=True)
class CrossCoupling:
    """Paper Fig. 3: a sinusoid on u1 (u2 = 0) and the two outputs, y2 being the coupling."""

    variant: str
    t: np.ndarray
    u1: np.ndarray
    y1: np.ndarray
    y2: np.ndarray

    @property
    def coupling_ratio(self) -> float:
        """max |y2| / max |y1|: 0 for perfectly decoupled channels."""
        return float(np.max(np.abs(self.y2)) / np.max(np.abs(self.y1)))


# --------------------------------------------------------------------------------------------------
# running the robot
# --------------------------------------------------------------------------------------------------

#: signature of a backend: (variant name, parameters, reference per input, h, t_end) -> (t, y1, y2)
_Runner = Callable[[str, Mapping[str, object], Mapping[str, tuple[str, dict]], float, float], tuple]


def _check_grid(h: float, t_end: float) -> int:
    for name, value in (("h", h), ("t_end", t_end)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise IdentificationError(f"robot identification: {name} must be a finite positive number [s]; got {value!r}")
    n = int(round(t_end / h))
    if abs(n * h - t_end) > 1e-9 * t_end or n < 10:
        raise IdentificationError(
            f"robot identification: t_end = {t_end!r} s must be a whole number (>= 10) of steps h = {h!r} s"
        )
    return n


def _eval_signal(kind: str, params: dict, t: np.ndarray) -> np.ndarray:
    """The input signals identification uses, as the master's references define them (step at t = 0)."""
    if kind == "step":
        return np.full_like(t, float(params["amplitude"]))
    if kind == "sine":
        return float(params["amplitude"]) * np.sin(2 * math.pi * float(params["frequency_hz"]) * t)
    raise IdentificationError(f"robot identification: unsupported input kind {kind!r}")


def _pure_model_runner() -> _Runner:
    def run(name, parameters, inputs, h, t_end):
        n = _check_grid(h, t_end)
        plant = Plant(PlantConfig.from_parameters(dict(parameters)))
        t = np.arange(n + 1) * h
        u = {key: _eval_signal(kind, params, t) for key, (kind, params) in inputs.items()}
        zeros = np.zeros(n + 1)
        u1, u2 = u.get("u1", zeros), u.get("u2", zeros)
        y = np.zeros((n + 1, 2))
        y[0] = plant.y1, plant.y2
        for k in range(n):  # the FMU's input at t_k is held over [t_k, t_k+1]
            plant.do_step(h, float(u1[k]), float(u2[k]))
            y[k + 1] = plant.y1, plant.y2
        return t, y[:, 0], y[:, 1]

    return run


def _fmu_runner(path: str) -> _Runner:
    def run(name, parameters, inputs, h, t_end):
        _check_grid(h, t_end)
        config = RunConfig(
            run_id=f"identify-{name}-" + "-".join(f"{k}{kind}" for k, (kind, _) in sorted(inputs.items())),
            fmus=(FmuInstance(_INSTANCE, path, dict(parameters)),),
            connections=(),
            references=tuple(ReferenceConfig((_INSTANCE, key), kind, dict(params)) for key, (kind, params) in inputs.items()),
            start_time=0.0,
            stop_time=float(t_end),
            step_size=float(h),
            record=((_INSTANCE, "y1"), (_INSTANCE, "y2")),
            labels={"plant": name, "purpose": "identification"},
        )
        result = simulate(config)
        return result.time, result.signals[f"{_INSTANCE}.y1"], result.signals[f"{_INSTANCE}.y2"]

    return run


def _backend(plant_fmu_path) -> tuple[_Runner, dict]:
    if plant_fmu_path is None:
        return _pure_model_runner(), {"backend": "pure model plant_fmu.runtime.robot.Plant (no FMU)"}
    path = os.fspath(plant_fmu_path)
    if not os.path.isfile(path):
        raise IdentificationError(f"robot identification: plant FMU {path!r} does not exist (build it with `eyecosim build`)")
    return _fmu_runner(path), {
        "backend": "FMU via orchestrator.cosim.master",
        "fmu": os.path.basename(path),
        "fmu_sha256": sha256_of(path),
    }


def _variants(variants) -> tuple[list[tuple[str, dict]], dict]:
    if variants is None:
        chosen = list(plant_variants())
        info = {"variants": "plant_fmu.variants.plant_variants()", "variants_seed": VARIANT_SEED}
    else:
        chosen = list(variants)
        info = {"variants": "given", "variants_seed": None}
    if len(chosen) < 2:
        raise IdentificationError(f"robot identification: need at least 2 robots (a nominal and a perturbed); got {len(chosen)}")
    names = [_check_variant(item, f"variants[{index}]")[0] for index, item in enumerate(chosen)]
    if len(set(names)) != len(names):
        raise IdentificationError(f"robot identification: variant names must be unique; got {names}")
    return [(name, dict(params)) for name, params in chosen], info


def _check_variant(item, what: str) -> tuple[str, dict]:
    if not (isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], str) and isinstance(item[1], Mapping)):
        raise IdentificationError(f"robot identification: {what} must be (name, {{parameter: value}}); got {item!r}")
    return item[0], dict(item[1])


# --------------------------------------------------------------------------------------------------
# identification
# --------------------------------------------------------------------------------------------------


def identify_robot(
    plant_fmu_path,
    variants: Sequence[tuple[str, Mapping[str, object]]] | None = None,
    step: float = 0.1,
    h: float = 1e-3,
    t_end: float = 3.0,
    *,
    weight_order: int = 1,
    omega: np.ndarray | None = None,
) -> IdentificationResult:
    """Identify both channels of every robot in ``variants`` (default: nominal + 15 perturbed).

    ``plant_fmu_path`` is DiamondRobot.fmu (or None for the pure model). Per robot three runs of
    ``t_end`` s at step ``h``: u = 0, a step of ``step`` rad on u1, a step on u2. Raises
    `IdentificationError` if a response cannot be identified (naming robot and channel).
    """
    if not (isinstance(step, (int, float)) and math.isfinite(step) and step != 0):
        raise IdentificationError(f"robot identification: step must be a finite nonzero angle [rad]; got {step!r}")
    _check_grid(h, t_end)
    runner, source = _backend(plant_fmu_path)
    chosen, variant_info = _variants(variants)
    source.update(variant_info)
    grid = default_omega() if omega is None else np.asarray(omega, dtype=float)
    fine = np.logspace(math.log10(grid[0]), math.log10(grid[-1]), _FINE_FACTOR * (grid.size - 1) + 1)

    runs = {}
    for name, params in chosen:
        free = runner(name, params, {}, h, t_end)
        steps = {inp: runner(name, params, {inp: ("step", {"amplitude": float(step)})}, h, t_end) for _, inp, _ in CHANNELS}
        runs[name] = (free, steps)

    channels = [_identify_channel(index, chosen, runs, step, grid, fine, weight_order)
                for index in range(len(CHANNELS))]
    source.update(
        {
            "h": float(h),
            "step": float(step),
            "t_end": float(t_end),
            "weight_order": int(weight_order),
            "omega": [float(grid[0]), float(grid[-1]), int(grid.size)],
            "fine_omega_points": int(fine.size),
            "nominal": {ch.name: ch.variant_names[ch.nominal_index] for ch in channels},
            "method": "Eq. 2 from overshoot and peak time of incremental step responses (step - free run); "
            "median model; Eq. 5 profiles; least upper bound first-order weight (Eq. 6)",
        }
    )
    return IdentificationResult(channels=tuple(channels), source=source)


def _identify_channel(index: int, chosen, runs, step: float, grid: np.ndarray, fine: np.ndarray,
                      weight_order: int) -> ChannelIdentification:
    """Channel ``index`` of `CHANNELS` over every robot of ``chosen`` (``runs``: its free and step runs):
    the models of Eq. 2, the median nominal, the Eq. 5 profiles and the weight, the coupling."""
    ch_name, inp, out = CHANNELS[index]
    models, responses, coupling = [], [], []
    t = None
    for name, _ in chosen:
        (_, y1_free, y2_free), steps = runs[name]
        t_run, y1, y2 = steps[inp]
        free_out = (y1_free, y2_free)
        stepped = (y1, y2)
        incremental = stepped[index] - free_out[index]
        try:
            model = second_order_from_step(t_run, incremental, step)
        except IdentificationError as exc:
            raise IdentificationError(f"robot {name!r}, channel {ch_name} ({inp} -> {out}): {exc}") from exc
        models.append(model)
        responses.append(incremental / step)
        coupling.append(float(np.max(np.abs(stepped[1 - index] - free_out[1 - index])) / abs(step)))
        t = t_run
    responses = np.array(responses)
    k = median_response_index(responses)
    nominal = models[k]
    profiles = multiplicative_profiles(nominal, models, grid)
    weight = fit_uncertainty_weight(grid, profiles, order=weight_order)
    fine_margin = _continuous_margin(weight, nominal, models, fine)
    if fine_margin < 1.0:
        weight = weight.scaled((1.0 + 1e-12) / fine_margin)
    return ChannelIdentification(
        name=ch_name,
        variant_names=tuple(name for name, _ in chosen),
        models=tuple(models),
        t=np.asarray(t),
        responses=responses,
        nominal_index=k,
        omega=grid,
        profiles=profiles,
        weight=weight,
        fine_margin=fine_margin,
        coupling=tuple(coupling),
    )


def _continuous_margin(weight: WeightFit, nominal: SecondOrderModel, models, fine: np.ndarray) -> float:
    """min over omega in [fine[0], fine[-1]] of |W| / max_i profile_i: the fine grid's minimum for each
    model refined by a bounded scalar search between the neighbours of its worst point (the ratios are
    smooth), so the bound holds between the grid points too, not only on them."""
    import scipy.optimize

    profiles = multiplicative_profiles(nominal, models, fine)
    mag = weight.magnitude(fine)
    margin = weight_bound_margin(weight.W, fine, profiles)
    for model, profile in zip(models, profiles, strict=False):
        if not np.any(profile > 0):
            continue
        k = int(np.argmax(profile / mag))
        lo, hi = math.log(fine[max(k - 1, 0)]), math.log(fine[min(k + 1, fine.size - 1)])

        def ratio(log_w: float) -> float:
            w = np.array([math.exp(log_w)])
            return float(weight.magnitude(w)[0] / max(multiplicative_profiles(nominal, [model], w)[0, 0], 1e-300))

        best = scipy.optimize.minimize_scalar(ratio, bounds=(lo, hi), method="bounded", options={"xatol": 1e-12})
        margin = min(margin, float(best.fun))
    return margin


def _pair(value, name: str) -> tuple[float, float]:
    if isinstance(value, (int, float)):
        return float(value), float(value)
    pair = tuple(value)
    if len(pair) != 2:
        raise IdentificationError(f"identified_problem: {name} must be a number or a (phi, gamma) pair; got {value!r}")
    return float(pair[0]), float(pair[1])


@functools.lru_cache(maxsize=4)
def _default_identification(path: str | None, sha256: str | None) -> IdentificationResult:
    """`identify_robot` with every default, once per process and FMU content (sha256 in the key)."""
    return identify_robot(path)


def identified_problem(result: IdentificationResult | None = None, alpha=(0.018, 0.02), a_hinf=1.0, a_mu=0.75):
    """The `DesignProblem` of the ``identified`` preset: per channel G = the median model, W = the fitted
    weight, perturbed = the other 15 models; ``alpha``, ``a_hinf``, ``a_mu`` a number or a (phi, gamma) pair.

    Without ``result`` the robot is identified with the defaults of `identify_robot`, on
    `default_plant_fmu()` when it is built, else on the pure model (``source["backend"]`` says which);
    that identification is cached per process.
    """
    if result is None:
        fmu = default_plant_fmu()
        if fmu is None:
            result = _default_identification(None, None)
        else:
            result = _default_identification(str(fmu), sha256_of(fmu))

    alphas, a_h, a_m = _pair(alpha, "alpha"), _pair(a_hinf, "a_hinf"), _pair(a_mu, "a_mu")
    channels = []
    for i, name in enumerate(("phi", "gamma")):
        ch = result.channel(name)
        channels.append(
            ChannelProblem(
                name=name,
                G=ch.nominal.tf(),
                W=ch.weight.W,
                perturbed=tuple(m.tf() for m in ch.perturbed),
                alpha=alphas[i],
                a_hinf=a_h[i],
                a_mu=a_m[i],
            )
        )
    source = dict(result.source)
    source.update(
        {
            "nominal_models": {
                ch.name: {"zeta": ch.nominal.zeta, "wn": ch.nominal.wn, "gain": ch.nominal.gain} for ch in result.channels
            },
            "uncertainty_weights": {
                ch.name: {"gain": ch.weight.gain, "zeros": list(ch.weight.zeros), "poles": list(ch.weight.poles)}
                for ch in result.channels
            },
            "alpha": list(alphas),
            "alpha_why": "the paper's alpha (Sec. III) unless given: the same effort weights as the paper preset, "
                         "so that the two presets compare (eyecosim design --tune-alpha chooses it by co-simulation)",
            "a_hinf": list(a_h),
            "a_mu": list(a_m),
        }
    )
    return DesignProblem(preset="identified", channels=tuple(channels), source=source)


def cross_coupling_response(
    plant_fmu_path,
    variant: tuple[str, Mapping[str, object]] | None = None,
    amplitude: float = 0.1,
    frequency_hz: float = 0.5,
    h: float = 1e-3,
    t_end: float = 6.0,
) -> CrossCoupling:
    """Paper Fig. 3: u1 = amplitude sin(2 pi f t), u2 = 0, on one robot (``variant`` = (name,
    {parameter: value}); None = the nominal robot); returns t, u1, y1, y2.

    For a perturbed robot the free response (u = 0) is subtracted, as in `identify_robot`, so y2 shows
    the coupling and not the sag of the imperfect gravity compensation.
    """
    if not (isinstance(amplitude, (int, float)) and math.isfinite(amplitude) and amplitude != 0):
        raise IdentificationError(f"cross coupling: amplitude must be a finite nonzero angle [rad]; got {amplitude!r}")
    if not (isinstance(frequency_hz, (int, float)) and math.isfinite(frequency_hz) and frequency_hz > 0):
        raise IdentificationError(f"cross coupling: frequency_hz must be a finite positive number; got {frequency_hz!r}")
    runner, _ = _backend(plant_fmu_path)
    name, params = ("nominal", {}) if variant is None else _check_variant(variant, "variant")
    sine = {"u1": ("sine", {"amplitude": float(amplitude), "frequency_hz": float(frequency_hz)})}
    t, y1, y2 = runner(name, params, sine, h, t_end)
    _, f1, f2 = runner(name, params, {}, h, t_end)
    return CrossCoupling(variant=name, t=np.asarray(t), u1=_eval_signal(*sine["u1"], np.asarray(t)), y1=y1 - f1, y2=y2 - f2)
