"""Our controllers in readable form, like the paper's Eqs. 3, 6, 15 and 16 (issue 17 item 4).

`controller_notes` gives, per preset, one paragraph per shipped controller: per channel its transfer
function as gain, zeros and poles to 4 significant digits, its high-frequency gain in the 1 kHz loop
|K_d(e^{jπ})| and the first command of a step from rest u(0+) = D·r (the ZOH controller's first
sample: e(0+) = r), the control weight α; and the preset's nominal models G and weights W (for the
identified preset these are ours, its Eqs. 3 and 6). Read from the specs and summary.json the report
is built from, so that text and files cannot disagree.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import control
import numpy as np

from controller_fmu.names import CONTROLLER_NAMES
from controller_fmu.spec import read_spec

from .claims import SYMBOL

__all__ = ["sig4", "polynomial_text", "zpk_text", "controller_notes"]

#: The step of the paper study (scenarios/paper.toml) whose first command the notes give.
STUDY_STEP = 0.1


def sig4(value: float) -> str:
    """``value`` to 4 significant digits."""
    return f"{value:.4g}"


def _root_factor(root: complex, scale: float) -> str:
    """One factor; a root within rounding of 0 (|r| <= 1e-12 of the largest root, e.g. a PID's
    integrator after a state-space round trip) is the factor s."""
    if abs(root) <= 1e-12 * scale:
        return "s"
    if abs(root.imag) <= 1e-9 * max(1.0, abs(root)):
        r = root.real
        return "s" if r == 0 else f"(s {'+' if r < 0 else '−'} {sig4(abs(r))})"
    zeta, mag = -root.real / abs(root), abs(root)
    return f"(s² + {sig4(2 * zeta * mag)} s + {sig4(mag * mag)})"


def zpk_text(system) -> str:
    """K(s) = k · ∏(s − z)/∏(s − p) with conjugate pairs as real quadratics, 4 significant digits."""
    tf = control.tf(system)
    num = np.trim_zeros(np.asarray(tf.num[0][0], dtype=float), "f")
    den = np.asarray(tf.den[0][0], dtype=float)
    if num.size == 0:
        return "0"
    gain = num[0] / den[0]

    def factors(coefficients) -> str:
        roots = np.roots(coefficients)
        scale = float(np.max(np.abs(roots))) if roots.size else 1.0
        kept = [r for r in roots if r.imag >= -1e-9 * max(1.0, abs(r))]
        kept.sort(key=lambda r: (abs(r), r.imag))
        return " ".join(_root_factor(complex(r), scale) for r in kept) or "1"

    return f"{sig4(gain)} · {factors(num)} / {factors(den)}"


def polynomial_text(num: Sequence[float], den: Sequence[float]) -> str:
    """(b0 sⁿ + …) / (a0 sᵐ + …) with 4 significant digits (the paper's form of Eqs. 3 and 6)."""
    def poly(c) -> str:
        c = list(np.trim_zeros(np.asarray(c, dtype=float), "f")) or [0.0]
        n = len(c) - 1
        terms = []
        for k, v in enumerate(c):
            power = n - k
            if v == 0:
                continue
            s = "" if power == 0 else ("s" if power == 1 else f"s^{power}")
            coefficient = "" if (v == 1 and s) else (f"{sig4(v)} " if s else sig4(v))
            terms.append(f"{coefficient}{s}")
        return " + ".join(terms).replace("+ -", "− ") or "0"
    return f"({poly(num)}) / ({poly(den)})"


def _effort(system, h: float) -> tuple[float, float]:
    """(|K_d(e^{jπ})| of the ZOH controller at step h, its direct feedthrough D)."""
    from controller_fmu.loops import as_ss
    from controller_fmu.sampled import discrete_freqresp, nyquist_frequency, zoh

    K = as_ss(system)
    return (abs(complex(discrete_freqresp(zoh(K, h), np.array([nyquist_frequency(h)]), h)[0])),
            float(K.D[0, 0]))


def controller_notes(designs: Path, preset: str, summary: Mapping,
                     large_steps: Mapping[str, float] | None = None) -> list[str]:
    """One paragraph per shipped controller of ``preset`` and one for its models and weights;
    ``large_steps`` (channel -> step [rad], the large-step study's) adds u(0+) of that step too."""
    h = float(summary.get("sample_time", 1e-3))
    out = []
    specs = {}
    for name in CONTROLLER_NAMES:
        path = Path(designs) / preset / f"{name}.json"
        if path.is_file():
            specs[name] = read_spec(path)
    for name, (spec, systems) in specs.items():
        parts = []
        for channel, system in zip(("phi", "gamma"), systems, strict=False):
            design = spec["design"].get(channel, {}) if isinstance(spec.get("design"), Mapping) else {}
            hf, d = _effort(system, h)
            text = f"{SYMBOL[channel]}: K(s) = {zpk_text(system)}; |K_d(e^{{jπ}})| {sig4(hf)}, u(0+) of a " \
                   f"{STUDY_STEP:g} rad step {sig4(d * STUDY_STEP)} rad (D = {sig4(d)} rad/rad)"
            if large_steps and channel in large_steps:
                step = abs(float(large_steps[channel]))
                text += f", of the largest step ({step:g} rad) {sig4(d * step)} rad"
            if "alpha" in design:
                text += f", α = {sig4(design['alpha'])}"
            if spec["kind"] == "pid":
                text += ", gains " + ", ".join(f"{k} {sig4(design[k])}" for k in ("kp", "ki", "kd", "tf") if k in design)
            parts.append(text)
        out.append(f"Controller {name} ({preset}; {spec['method']}; run by {_discretization(spec)} at h = "
                   f"{h * 1e3:g} ms): " + "; ".join(parts) + ".")
    any_spec = next(iter(specs.values()), None)
    if any_spec is not None:
        models = []
        for channel in ("phi", "gamma"):
            design = any_spec[0]["design"].get(channel, {})
            if "G" in design and "W" in design:
                models.append(f"{SYMBOL[channel]}: G(s) = {polynomial_text(design['G']['num'], design['G']['den'])}, "
                              f"W(s) = {polynomial_text(design['W']['num'], design['W']['den'])}")
        if models:
            out.append(f"Models and uncertainty weights of the {preset} preset (its Eqs. 3 and 6): "
                       + "; ".join(models) + ".")
    return out


def _discretization(spec: Mapping) -> str:
    kinds = {d.get("discretization", "zoh") for d in spec["design"].values() if isinstance(d, Mapping)}
    return "exact zero-order hold" if kinds <= {"zoh"} else ", ".join(sorted(kinds))
