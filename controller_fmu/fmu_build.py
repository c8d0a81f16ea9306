"""Build the controller FMUs (Hinf, MuFull, MuReduced, MuPaper, PID) and Saturation.fmu.

A controller FMU ships its spec verbatim as ``resources/controller.json`` with
``controller_fmu.runtime`` as its model package; the spec is validated here first, so a bad spec
(inconsistent dimensions, a non-finite entry, ...) is rejected with the runtime's message naming the
spec and the matrix, and nothing is written.
"""
from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Any, Mapping

from fmibuild import FmuBuildError, FmuSource, build_fmu

from .runtime.spec import ControllerSpec, SpecError, load_spec

__all__ = ["build_controller_fmu", "build_saturation_fmu", "controller_documentation",
           "build_native_controller_fmu", "build_native_saturation_fmu", "SATURATION_DOCUMENTATION"]

_HERE = Path(__file__).resolve().parent
_RUNTIME = _HERE / "runtime"
_SLAVES = _HERE / "slaves"
_SLAVE_OF_KIND = {"lti": ("lti_slave.py", "LtiControllerSlave"),
                  "pid": ("pid_slave.py", "PidControllerSlave")}


def _polynomial(coefficients, variable: str = "s") -> str:
    terms = []
    degree = len(coefficients) - 1
    for power, value in zip(range(degree, -1, -1), coefficients, strict=False):
        if value == 0.0:
            continue
        monomial = "" if power == 0 else (variable if power == 1 else f"{variable}^{power}")
        terms.append(f"{value:.6g}" + (f" {monomial}" if monomial else ""))
    return " + ".join(terms) if terms else "0"


def _channel_rows(spec: ControllerSpec) -> str:
    import numpy as np

    rows = []
    for i, ch in enumerate(spec.channels, start=1):
        if ch.order:
            # K(s) = C (sI - A)^-1 B + D = (det(sI - A + B C) + (D - 1) det(sI - A)) / det(sI - A) for SISO
            # (what scipy.signal.ss2tf computes; numpy only, so building an FMU need not import scipy.signal)
            a, b, c, d = (np.array(m, dtype=float) for m in (ch.a, ch.b, ch.c, ch.d))
            den = np.poly(a)
            num = np.poly(a - b @ c) + (d[0, 0] - 1.0) * den
            poles = np.roots(den)
        else:
            num, den, poles = np.array([ch.d[0][0]]), np.array([1.0]), np.array([])
        pole_text = ", ".join(f"{p.real:.4g}{p.imag:+.4g}j" for p in poles) or "none"
        gains = ""
        if spec.kind == "pid":
            gains = (f"<br>kp = {ch.pid.kp:.6g}, ki = {ch.pid.ki:.6g}, kd = {ch.pid.kd:.6g}, "
                     f"tf = {ch.pid.tf:.6g} s")
        limits = ""
        if ch.u_min is not None or ch.u_max is not None:
            limits = f"<br>output limits [{ch.u_min}, {ch.u_max}] rad"
        rows.append(
            f"<tr><td>{i} ({html.escape(ch.name)})</td><td>{ch.order}</td>"
            f"<td>K(s) = ({html.escape(_polynomial(num))}) / ({html.escape(_polynomial(den))})"
            f"{gains}{limits}</td><td>{html.escape(pole_text)}</td></tr>")
    return "\n".join(rows)


def _design_rows(design: Mapping[str, Any]) -> str:
    rows = []
    for key in sorted(design):
        text = json.dumps(design[key], sort_keys=True)
        if len(text) > 400:
            text = text[:400] + " …"
        rows.append(f"<tr><td>{html.escape(str(key))}</td><td><code>{html.escape(text)}</code></td></tr>")
    return "\n".join(rows) or "<tr><td colspan=2>none</td></tr>"


def controller_documentation(spec: ControllerSpec) -> str:
    """HTML body: method, per-channel transfer function, order, poles and the design numbers."""
    return (
        f"<p>Controller <b>{html.escape(spec.name)}</b> (kind {spec.kind}, preset "
        f"{html.escape(spec.preset)}): {html.escape(spec.method)}.</p>\n"
        "<p>Inputs r1, r2, y1, y2 [rad]; outputs u1, u2 [rad]; u_i = K_i(s) (r_i - y_i). Channel 1 "
        "is φ, channel 2 is γ. The continuous controller is discretized exactly (zero-order hold) "
        "for the communication step used; the state is reset at initialization. Output limits "
        "with anti-windup are off unless <code>limits_on</code> is set (default: on only if the "
        "spec gives limits). Errors are logged and kept in the String output "
        "<code>last_error</code>.</p>\n"
        "<h2>Channels</h2>\n<table border=1><tr><th>channel</th><th>order</th>"
        "<th>transfer function</th><th>poles</th></tr>\n"
        f"{_channel_rows(spec)}\n</table>\n"
        f"<h2>Design</h2>\n<table border=1><tr><th>item</th><th>value</th></tr>\n"
        f"{_design_rows(spec.design)}\n</table>\n"
        f"<p>Spec package version {html.escape(spec.package_version)}, created "
        f"{html.escape(spec.created)}.</p>")


def _load(spec_path: Path, name: str | None) -> ControllerSpec:
    try:
        return load_spec(str(spec_path))
    except SpecError as exc:
        raise FmuBuildError(f"FMU '{name or spec_path.stem}': {exc}") from exc


def build_controller_fmu(spec_path: Path | str, out_dir: Path | str,
                         name: str | None = None) -> Path:
    """Build ``<out_dir>/<name>.fmu`` (name defaults to the spec's name) from a controller spec:
    the pythonfmu flavour (the reference)."""
    spec_path = Path(spec_path)
    spec = _load(spec_path, name)
    name = name or spec.name
    script, class_name = _SLAVE_OF_KIND[spec.kind]
    source = FmuSource(
        model_name=name,
        slave_script=_SLAVES / script,
        slave_class=class_name,
        slave_modules=(_SLAVES / "controller_slave.py",),
        model_package=_RUNTIME,
        model_files=("*.py",),
        resource_files={"controller.json": spec_path.read_bytes(),
                        "model_name.txt": name.encode()},
        documentation_html=controller_documentation(spec),
        title=f"{name}: {spec.method}",
    )
    return build_fmu(source, out_dir)


SATURATION_DOCUMENTATION = (
    "<p>Two independent saturations: out_i = min(max(in_i, lower_i), upper_i) [rad], with "
    "direct feedthrough and no state. Parameters lower1, upper1, lower2, upper2 (default "
    "∓π rad); initialization fails, naming the channel and both values, unless "
    "lower_i ≤ upper_i.</p>")


def build_saturation_fmu(out_dir: Path | str) -> Path:
    """Build ``<out_dir>/Saturation.fmu`` (in1, in2 -> out1, out2 clamped to the parameters)."""
    source = FmuSource(
        model_name="Saturation",
        slave_script=_SLAVES / "saturation_slave.py",
        slave_class="SaturationSlave",
        model_package=_RUNTIME,
        model_files=("*.py",),
        documentation_html=SATURATION_DOCUMENTATION,
        title="Saturation",
    )
    return build_fmu(source, out_dir)


def build_native_controller_fmu(spec_path: Path | str, python_fmu: Path | str, out_dir: Path | str,
                                name: str | None = None) -> Path:
    """Build the native flavour ``<out_dir>/<name>.fmu`` of a controller spec; ``python_fmu`` is the
    pythonfmu flavour built from the same spec (its model description is reused)."""
    from fmibuild.native import build_native_fmu

    from .native import controller_native_source

    spec_path = Path(spec_path)
    spec = _load(spec_path, name)
    name = name or spec.name
    source = controller_native_source(spec, name, controller_documentation(spec),
                                      f"{name}: {spec.method}")
    return build_native_fmu(python_fmu, source, out_dir)


def build_native_saturation_fmu(python_fmu: Path | str, out_dir: Path | str) -> Path:
    """Build the native ``<out_dir>/Saturation.fmu`` (model description from ``python_fmu``)."""
    from fmibuild.native import build_native_fmu

    from .native import saturation_native_source

    return build_native_fmu(python_fmu, saturation_native_source(SATURATION_DOCUMENTATION, "Saturation"),
                            out_dir)
