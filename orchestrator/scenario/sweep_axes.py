"""The sweep axes of a scenario, checked: `SweepAxesMixin.axes` builds the controller, plant, saturation,
reference and parameter axes of ``[sweep]`` (each value checked, no value twice, the instances they fill
known) for `parse._Builder`; `saturation_block` reads a {lower, upper, rate_limit} table."""
from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Mapping, Sequence

from orchestrator.cosim.config import SaturationConfig

from .parsed import SaturationLevel, ScenarioConnection, SweepAxis, format_number, id_part, saturation_label
from .schema import PARAMETER_AXIS_PATTERN, Checker, did_you_mean, field_path
from .variants import LAZY_MONTE_CARLO_FROM, ChainedSequence, MonteCarloAxis, monte_carlo_robots, plant_axis_variants

__all__ = ["SweepAxesMixin", "saturation_block"]


def saturation_block(value: object, where: str, check: Checker) -> SaturationConfig | None:
    """A Saturation from a table {lower, upper, rate_limit} (types already checked)."""
    assert isinstance(value, dict)
    lower = float(value.get("lower", -math.inf))
    upper = float(value.get("upper", math.inf))
    rate = value.get("rate_limit")
    if math.isnan(lower) or math.isnan(upper):
        check.error(where, "lower and upper must be numbers, not nan")
        return None
    if lower > upper:
        check.error(field_path(where, "lower"), f"must be <= upper ({upper:g}); got {lower:g}")
        return None
    if "lower" not in value and "upper" not in value and rate is None:
        check.error(where, "a saturation table needs lower, upper or rate_limit; got an empty table")
        return None
    return SaturationConfig(lower=lower, upper=upper, rate_limit=None if rate is None else float(rate))


class SweepAxesMixin:
    """The ``[sweep]`` part of `parse._Builder`: needs ``sweep``, ``check``, ``names`` and ``fmu()``."""

    sweep: dict
    check: Checker
    names: dict[str, None]  # the instances, in file order

    def fmu(self, value: str, where: str, check_file: bool = True) -> str | None:
        raise NotImplementedError  # the builder's: resolves an FMU name or path

    def unique(self, values: Sequence[str], where: str) -> bool:
        """An axis has at least one value and no value twice (the first repeat is named)."""
        if not values:
            self.check.error(where, "an axis needs at least one value; got an empty array")
            return False
        seen: set[str] = set()
        for index, value in enumerate(values):
            if value in seen:
                self.check.error(field_path(where, index), f"value {value!r} appears twice in the axis")
                return False
            seen.add(value)
        return True

    def slot(self, axis: str) -> str:
        """The instance an axis (controller, plant) acts on, checked when the axis exists."""
        key = f"{axis}_instance"
        instance = self.sweep.get(key, axis)
        if axis in self.sweep and instance not in self.names:
            self.check.error(f"sweep.{key}" if key in self.sweep else f"sweep.{axis}",
                             f"the {axis} axis fills instance {instance!r}, which is not in [fmus]"
                             f"{did_you_mean(instance, self.names)}; instances are "
                             f"{', '.join(self.names)}")
        return instance

    def controller_axis(self) -> SweepAxis | None:
        values = self.sweep["controller"]
        if not self.unique(values, "sweep.controller"):
            return None
        resolved = [self.fmu(v, field_path("sweep.controller", i)) for i, v in enumerate(values)]
        labels = [Path(v).stem if v.endswith(".fmu") else v for v in values]
        for index, label in enumerate(labels):
            if labels.index(label) != index:
                self.check.error(field_path("sweep.controller", index),
                                 f"{values[index]!r} has the same name {label!r} as "
                                 f"{values[labels.index(label)]!r}; run ids would collide")
        return SweepAxis("controller", "sweep.controller",
                         tuple(r or v for r, v in zip(resolved, values, strict=True)), tuple(labels),
                         tuple(id_part(label) for label in labels))

    def plant_axis(self) -> SweepAxis | None:
        raw = self.sweep["plant"]
        items = [raw] if isinstance(raw, str) else list(raw)
        known = plant_axis_variants()
        by_name = dict(known)
        variants: list[tuple[str, dict]] = []
        lazy: list[tuple[str, int, int]] = []  # (where, n, seed) of large monte_carlo items
        for index, item in enumerate(items):
            where = "sweep.plant" if isinstance(raw, str) else field_path("sweep.plant", index)
            if item == "all":
                variants.extend(known)
            elif item.startswith("monte_carlo"):
                match = re.fullmatch(r"monte_carlo:(\d+):(\d+)", item)
                if not match or int(match.group(1)) < 1:
                    self.check.error(where, f"expected \"monte_carlo:N:seed\" with integers N >= 1 "
                                            f"and seed >= 0; got {item!r}")
                    continue
                if int(match.group(1)) >= LAZY_MONTE_CARLO_FROM:
                    lazy.append((where, int(match.group(1)), int(match.group(2))))
                    continue
                try:
                    variants.extend(monte_carlo_robots(int(match.group(1)), int(match.group(2))))
                except ValueError as exc:
                    self.check.error(where, f"{item!r} cannot be expanded: {exc}")
            elif item in by_name:
                variants.append((item, by_name[item]))
            else:
                self.check.error(where, f"unknown plant variant {item!r}"
                                        f"{did_you_mean(item, by_name)}; expected \"all\", "
                                        f"\"monte_carlo:N:seed\" or one of {', '.join(by_name)}")
        names = [name for name, _ in variants]
        if lazy:
            return self._lazy_plant_axis(variants, lazy)
        if not self.unique(names, "sweep.plant"):
            return None
        return SweepAxis("plant", "sweep.plant", tuple(params for _, params in variants),
                         tuple(names), tuple(id_part(name) for name in names))

    def _lazy_plant_axis(self, variants: list[tuple[str, dict]], lazy: list[tuple[str, int, int]]
                         ) -> SweepAxis | None:
        """The plant axis with large Monte Carlo parts drawn on demand; names checked without
        listing them (Monte Carlo names are mc + the index padded to the width of N)."""
        widths = [max(4, len(str(n))) for _, n, _ in lazy]
        for (where, n, _), width in zip(lazy, widths, strict=True):
            clash = next((name for name, _ in variants if re.fullmatch(rf"mc\d{{{width}}}", name)
                          and 1 <= int(name[2:]) <= n), None)
            if clash is not None or widths.count(width) > 1:
                self.check.error(where, f"value {clash or 'mc' + '1'.zfill(width)!r} appears twice in the axis")
                return None
        names = [name for name, _ in variants]
        if names and not self.unique(names, "sweep.plant"):
            return None
        values = ChainedSequence([tuple(params for _, params in variants),
                         *(MonteCarloAxis(n, seed, "values") for _, n, seed in lazy)])
        labels = ChainedSequence([tuple(names), *(MonteCarloAxis(n, seed, "names") for _, n, seed in lazy)])
        id_parts = ChainedSequence([tuple(id_part(name) for name in names),
                           *(MonteCarloAxis(n, seed, "names") for _, n, seed in lazy)])
        return SweepAxis("plant", "sweep.plant", values, labels, id_parts)

    def saturation_axis(self) -> SweepAxis | None:
        levels: list[SaturationLevel] = []
        for index, item in enumerate(self.sweep["saturation"]):
            where = field_path("sweep.saturation", index)
            if isinstance(item, str):  # "none", the only word the schema lets through
                levels.append(SaturationLevel("none", None))
            elif isinstance(item, dict):
                block = saturation_block(item, where, self.check)
                if block is not None:
                    levels.append(SaturationLevel(saturation_label(block), block))
            elif not (item > 0 and math.isfinite(item)):
                self.check.error(where, f"a level x means [-x, +x] and must be a finite number > 0; "
                                        f"got {item!r}")
            else:
                block = SaturationConfig(lower=-float(item), upper=float(item))
                levels.append(SaturationLevel(saturation_label(block), block))
        labels = [level.label for level in levels]
        if not self.unique(labels, "sweep.saturation"):
            return None
        return SweepAxis("saturation", "sweep.saturation", tuple(lv.block for lv in levels),
                         tuple(labels), tuple("sat" + id_part(label) for label in labels))

    def reference_axis(self, sets: Mapping[str, object]) -> SweepAxis | None:
        values = self.sweep["reference"]
        unknown = [(i, v) for i, v in enumerate(values) if v not in sets]
        for index, value in unknown:
            self.check.error(field_path("sweep.reference", index),
                             f"unknown reference set {value!r}{did_you_mean(value, sets)}; "
                             f"[references] has {', '.join(sets) or 'no sets'}")
        if unknown or not self.unique(values, "sweep.reference"):
            return None
        return SweepAxis("reference", "sweep.reference", tuple(values), tuple(values),
                         tuple(id_part(v) for v in values))

    def parameter_axes(self) -> list[SweepAxis]:
        keys = [k for k in self.sweep if PARAMETER_AXIS_PATTERN.fullmatch(k)]
        short_names = [k.split(".", 1)[1] for k in keys]
        axes = []
        for key in keys:
            where = field_path("sweep", key)
            instance, parameter = key.split(".", 1)
            if instance not in self.names:
                self.check.error(where, f"unknown instance {instance!r}"
                                        f"{did_you_mean(instance, self.names)}; instances are "
                                        f"{', '.join(self.names)}")
                continue
            values = self.sweep[key]
            texts = [str(v).lower() if isinstance(v, bool) else
                     format_number(v) if isinstance(v, float) else str(v) for v in values]
            for index, value in enumerate(values):
                if isinstance(value, float) and not math.isfinite(value):
                    self.check.error(field_path(where, index), f"must be a finite number; got {value!r}")
            if not self.unique(texts, where):
                continue
            numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
            if len({type(v) for v in values}) > 1 and not numeric:
                self.check.error(where, f"all values of one parameter must have one type; got "
                                        f"{', '.join(type(v).__name__ for v in values)}")
                continue
            label_name = parameter if short_names.count(parameter) == 1 else key
            axes.append(SweepAxis(key, where, tuple(values), tuple(texts),
                                  tuple(id_part(f"{label_name}={t}") for t in texts)))
        return axes

    def axes(self, connections: Sequence[ScenarioConnection],
             sets: Mapping[str, object]) -> list[SweepAxis]:
        """The axes in their fixed order: controller, plant, saturation, reference, parameters."""
        axes: list[SweepAxis | None] = []
        if "controller" in self.sweep:
            axes.append(self.controller_axis())
        if "plant" in self.sweep:
            axes.append(self.plant_axis())
        swept = [index for index, c in enumerate(connections) if c.swept]
        if "saturation" in self.sweep:
            axes.append(self.saturation_axis())
            if not swept:
                self.check.error("sweep.saturation", "no connection has saturation = \"sweep\"; "
                                                     "the axis would change nothing")
        elif swept:
            self.check.error(f"connections[{swept[0]}].saturation",
                             "is \"sweep\" but [sweep] has no saturation axis")
        if "reference" in self.sweep:
            axes.append(self.reference_axis(sets))
        elif len(sets) > 1:
            self.check.error("sweep.reference", f"[references] has {len(sets)} sets "
                                                f"({', '.join(sets)}); name the ones to run in "
                                                f"sweep.reference")
        return [axis for axis in axes if axis is not None] + self.parameter_axes()

