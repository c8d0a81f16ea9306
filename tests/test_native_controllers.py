"""The controllers' C (controller_fmu/native/c) against the Python runtime, in process.

The C channel code (exact ZOH by scaling and squaring with Padé, the LTI and PID steps, limits with
anti-windup) is compiled together with a small harness into a shared library and driven through
ctypes on random stable controllers of orders 1 to 14, next to `LtiChannel` / `PidChannel` of
`controller_fmu.runtime` on the same inputs.

Tolerance (derived, not measured). Both sides perform the same IEEE-754 operations in the same
order (the C mirrors linalg.py line by line, -ffp-contract=off, the same libm), so equality is
expected bit for bit; the bound below is what two backward-stable implementations may differ by
when a libm rounds exp/pow/expm1 differently on another machine:

* the ZOH block [Ad Bd] = top rows of exp(M), M = [[A h, B h], [0, 0]]: each side within
  n·ε·κ_exp of the exact exponential of the balanced M (`tolerances.expm_bound`, Higham 2008 §3.1;
  both algorithms balance first), so they differ by at most twice that (relative, Frobenius);
* the outputs: a perturbation Δ of [Ad Bd] moves x_k to first order by Σ_j Ad^(k-1-j) Δ z_j with
  z_j = [x_j; e_j], hence |Δu_k| ≤ ‖Δ‖_F Σ_j ‖C Ad^(k-1-j)‖₂ ‖z_j‖₂, evaluated on the trajectory;
  the output sums themselves are the same operations on both sides.
Both bounds are also checked to lie within the issue's 1e-12 (relative), so passing the derived
bound implies the requirement.
"""
from __future__ import annotations

import ctypes
import json
import math
import subprocess
import zipfile

import numpy as np
import pytest
from tolerances import EPS, SAFETY, balance, expm_bound

pytestmark = pytest.mark.slow

MAX_ORDER = 14
STEPS = 300

HARNESS = r"""
#include <string.h>
#include "ec_channels.h"

static EcZohWork work;

int harness_lti(int n, const double *a, const double *b, const double *c, double d, double lower, double upper,
                int steps, const double *h, const double *e, double *u, double *adb, char *msg, size_t len) {
    static EcLti ch;
    int k, i;
    if (ec_lti_init(&ch, "channel 1 (phi)", n, a, b, c, d, lower, upper, msg, len) != 0) return -1;
    for (k = 0; k < steps; k++) {
        if (ec_lti_set_step(&ch, h[k], &work, msg, len) != 0) return -1;
        u[k] = ec_lti_output(&ch, e[k]);
        if (ec_lti_advance(&ch, e[k], msg, len) != 0) return -1;
    }
    for (i = 0; i < n * (n + 1); i++) adb[i] = ch.adb[i];
    return 0;
}

int harness_pid(double kp, double ki, double kd, double tf, double lower, double upper, int steps,
                const double *h, const double *e, double *u, char *msg, size_t len) {
    EcPid ch;
    int k;
    if (ec_pid_init(&ch, "channel 2 (gamma)", kp, ki, kd, tf, lower, upper, msg, len) != 0) return -1;
    for (k = 0; k < steps; k++) {
        if (ec_pid_set_step(&ch, h[k], msg, len) != 0) return -1;
        u[k] = ec_pid_output(&ch, e[k]);
        if (ec_pid_advance(&ch, e[k], msg, len) != 0) return -1;
    }
    return 0;
}
"""


def _spec(order: int) -> dict:
    channel = {"name": "phi", "A": (-np.eye(order)).tolist(), "B": [[1.0]] * order, "C": [[1.0] * order],
               "D": [[0.0]]}
    return {"format": "eyecosim-controller", "format_version": 1, "name": "Harness", "kind": "lti",
            "method": "test", "preset": "test", "design": {}, "package_version": "0", "created": "",
            "channels": [channel, {**channel, "name": "gamma"}]}


@pytest.fixture(scope="module")
def harness(tmp_path_factory):
    """The controller sources of a native FMU of order MAX_ORDER + the harness, as a ctypes library."""
    from controller_fmu.fmu_build import build_controller_fmu, build_native_controller_fmu
    from fmibuild.native import c_compiler

    compiler = c_compiler()
    if compiler is None:
        pytest.skip("no C compiler")
    root = tmp_path_factory.mktemp("controller_harness")
    spec = root / "Harness.json"
    spec.write_text(json.dumps(_spec(MAX_ORDER)))
    native = build_native_controller_fmu(spec, build_controller_fmu(spec, root / "python"), root)
    with zipfile.ZipFile(native) as archive:
        archive.extractall(root / "unzipped")
    sources = root / "unzipped" / "sources"
    (sources / "harness.c").write_text(HARNESS)
    library = root / "harness.so"
    files = [sources / f for f in ("harness.c", "ec_channels.c", "ec_linalg.c", "ec_limits.c", "eyecosim_fmi.c",
                                   "eyecosim_fmi_status.c", "eyecosim_fmi_state.c", "controller_model.c")]
    subprocess.run([compiler, "-std=c99", "-O2", "-fPIC", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off",
                    "-shared", "-I", str(sources), "-o", str(library), *map(str, files), "-lm"],
                   check=True, capture_output=True)
    lib = ctypes.CDLL(str(library))
    d, i, p, s = ctypes.c_double, ctypes.c_int, ctypes.POINTER(ctypes.c_double), ctypes.c_size_t
    lib.harness_lti.argtypes = [i, p, p, p, d, d, d, i, p, p, p, p, ctypes.c_char_p, s]
    lib.harness_pid.argtypes = [d, d, d, d, d, d, i, p, p, p, ctypes.c_char_p, s]
    return lib


def _ptr(array: np.ndarray):
    return array.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def _random_stable(order: int, rng: np.random.Generator):
    """A real stable (A, B, C, D): poles from 0.1 to 2000 rad/s (real and complex pairs, damping
    down to 0.05), a random orthogonal change of basis and a small non-normal part."""
    blocks, k = [], 0
    while k < order:
        if order - k >= 2 and rng.random() < 0.5:
            omega, zeta = 10 ** rng.uniform(-1, 3.3), rng.uniform(0.05, 1.0)
            blocks.append(np.array([[-zeta * omega, omega * math.sqrt(1 - zeta ** 2)],
                                    [-omega * math.sqrt(1 - zeta ** 2), -zeta * omega]]))
            k += 2
        else:
            blocks.append(np.array([[-(10 ** rng.uniform(-1, 3.3))]]))
            k += 1
    t = np.zeros((order, order))
    at = 0
    for block in blocks:
        size = block.shape[0]
        t[at:at + size, at:at + size] = block
        at += size
    t += np.triu(rng.normal(scale=0.3, size=(order, order)), 2)
    q, _ = np.linalg.qr(rng.normal(size=(order, order)))
    a = q @ t @ q.T
    return a, rng.normal(size=(order, 1)), rng.normal(size=(1, order)), float(rng.normal())


def _output_bound(ad, adb, c, x, e, delta) -> np.ndarray:
    """|Δu_k| ≤ ‖Δ‖_F Σ_j ‖C Ad^(k-1-j)‖₂ ‖z_j‖₂ with ‖Δ‖_F = delta·‖[Ad Bd]‖_F (module docstring)."""
    steps = len(e)
    gains = np.empty(steps)
    power = np.eye(ad.shape[0])
    for j in range(steps):
        gains[j] = np.linalg.norm(c @ power)
        power = ad @ power
    z = np.sqrt(np.sum(x ** 2, axis=1) + e ** 2)
    perturbation = delta * np.linalg.norm(adb)
    bound = np.zeros(steps)
    for k in range(1, steps):
        bound[k] = perturbation * np.dot(gains[:k][::-1], z[:k])
    return bound


@pytest.mark.parametrize("order", range(1, MAX_ORDER + 1))
@pytest.mark.parametrize("limited", [False, True])
def test_lti_channel_equals_the_python_runtime(harness, order, limited):
    from controller_fmu.runtime.lti import LtiChannel

    rng = np.random.default_rng(1000 * order + limited)
    a, b, c, d = _random_stable(order, rng)
    h = np.where(np.arange(STEPS) < 200, 1e-3, 2.5e-4)  # a change of step: a new exact ZOH
    e = rng.normal(scale=0.1, size=STEPS)
    lower, upper = -math.inf, math.inf
    if limited:  # limits at a fraction of the unlimited output, so that both are hit
        free = LtiChannel(a.tolist(), b.tolist(), c.tolist(), [[d]])
        size = max(abs(free.step(float(e[k]))) for k in range(STEPS) if free.set_step(float(h[k])) is None)
        lower, upper = -0.3 * size, 0.4 * size
    channel = LtiChannel(a.tolist(), b.tolist(), c.tolist(), [[d]], name="channel 1 (phi)",
                         u_min=lower if limited else None, u_max=upper if limited else None)
    expected, states = np.empty(STEPS), np.empty((STEPS, order))
    for k in range(STEPS):
        channel.set_step(float(h[k]))
        states[k] = channel.state
        expected[k] = channel.step(float(e[k]))
    ad_py, bd_py = (np.array(m) for m in channel.discrete)
    adb_py = np.hstack([ad_py, bd_py[:, None]])

    u, adb = np.empty(STEPS), np.empty(order * (order + 1))
    message = ctypes.create_string_buffer(512)
    assert harness.harness_lti(order, _ptr(np.ascontiguousarray(a)), _ptr(np.ascontiguousarray(b[:, 0])),
                               _ptr(np.ascontiguousarray(c[0])), d, lower, upper, STEPS, _ptr(h), _ptr(e),
                               _ptr(u), _ptr(adb), message, 512) == 0, message.value
    adb = adb.reshape(order, order + 1)

    m = np.zeros((order + 1, order + 1))
    m[:order, :order], m[:order, order] = a * h[-1], b[:, 0] * h[-1]
    delta = 2 * expm_bound(balance(m)[0])
    assert delta <= 1e-12  # so the derived bounds below imply the 1e-12
    assert np.linalg.norm(adb - adb_py) <= delta * np.linalg.norm(adb_py)
    bound = _output_bound(ad_py, adb_py, c, states, e, delta) + SAFETY * (order + 1) * EPS * np.abs(expected)
    assert np.all(np.abs(u - expected) <= bound)
    assert np.max(np.abs(u - expected)) <= 1e-12 * np.max(np.abs(expected))
    if limited:
        assert np.any(u == upper) and np.any(u == lower)  # the limits were active


@pytest.mark.parametrize("gains", [dict(kp=2.0, ki=1.0, kd=0.1, tf=0.01), dict(kp=0.5, ki=30.0, kd=0.0, tf=1.0),
                                   dict(kp=0.0, ki=0.0, kd=0.02, tf=1e-4)])
@pytest.mark.parametrize("limited", [False, True])
def test_pid_channel_equals_the_python_runtime(harness, gains, limited):
    """The PID's ZOH is closed form (exp, expm1 of −h/tf): a libm may differ by an ulp in each, so
    δ = 2ε relative in the filter coefficients, propagated as for the LTI channels."""
    from controller_fmu.runtime.pid import PidChannel

    rng = np.random.default_rng(7 + limited)
    h = np.where(np.arange(STEPS) < 150, 1e-3, 4e-4)
    e = rng.normal(scale=0.1, size=STEPS)
    lower, upper = (-0.05, 0.05) if limited else (-math.inf, math.inf)
    channel = PidChannel(**gains, name="channel 2 (gamma)", u_min=lower if limited else None,
                         u_max=upper if limited else None)
    expected, states = np.empty(STEPS), np.empty((STEPS, 2))
    for k in range(STEPS):
        channel.set_step(float(h[k]))
        states[k] = channel.state
        expected[k] = channel.step(float(e[k]))
    u = np.empty(STEPS)
    message = ctypes.create_string_buffer(512)
    assert harness.harness_pid(gains["kp"], gains["ki"], gains["kd"], gains["tf"], lower, upper, STEPS,
                               _ptr(h), _ptr(e), _ptr(u), message, 512) == 0, message.value
    decay = math.exp(-h[-1] / gains["tf"])
    ad = np.diag([1.0, decay])
    adb = np.array([[1.0, 0.0, h[-1]], [0.0, decay, 1.0 - decay]])
    c = np.array([[gains["ki"], -gains["kd"] / gains["tf"]]])
    bound = _output_bound(ad, adb, c, states, e, 2 * EPS) + SAFETY * 3 * EPS * np.abs(expected)
    assert np.all(np.abs(u - expected) <= bound)


def test_c_messages_are_the_python_messages(harness):
    """A bad step, a non-finite input and bad limits are refused with the runtime's own words."""
    from controller_fmu.runtime.channels import ControllerError
    from controller_fmu.runtime.lti import LtiChannel

    a, b, c = np.array([[-1.0]]), np.array([1.0]), np.array([1.0])
    cases = [(1, [-1e-3], [0.0], -math.inf, math.inf), (1, [1e-3], [math.nan], -math.inf, math.inf),
             (1, [1e-3], [-math.inf], -math.inf, math.inf), (1, [1e-3], [0.0], 1.0, 0.5),
             (1, [1e-3], [0.0], math.nan, 1.0), (1, [1e-3], [0.0], math.inf, math.inf)]
    for steps, h, e, lower, upper in cases:
        message = ctypes.create_string_buffer(512)
        status = harness.harness_lti(1, _ptr(a), _ptr(b), _ptr(c), 0.5, lower, upper, steps,
                                     _ptr(np.array(h)), _ptr(np.array(e)), _ptr(np.empty(1)),
                                     _ptr(np.empty(2)), message, 512)
        with pytest.raises(ControllerError) as python:
            channel = LtiChannel([[-1.0]], [[1.0]], [[1.0]], [[0.5]], name="channel 1 (phi)",
                                 u_min=None if lower == -math.inf else lower,
                                 u_max=None if upper == math.inf else upper)
            channel.set_step(h[0])
            channel.step(e[0])
        assert status == -1 and message.value.decode() == str(python.value)


def test_c_numbers_are_pythons_17g(harness):
    """Messages word numbers with "%.17g" in C (ec_format_number) and format(x, ".17g") in Python: the
    same text, which reads back exactly: random bit patterns, powers of ten, specials."""
    import struct

    repr_double = harness.ec_format_number
    repr_double.argtypes = [ctypes.c_double, ctypes.c_char_p, ctypes.c_size_t]
    rng = np.random.default_rng(5)
    values = [struct.unpack("<d", struct.pack("<Q", int(bits)))[0]
              for bits in rng.integers(0, 2 ** 63, size=3000, dtype=np.uint64)]
    values += [float(x) for x in rng.normal(size=500) * 10.0 ** rng.integers(-8, 20, size=500)]
    values += [10.0 ** k for k in range(-7, 18)] + [-(10.0 ** k) * 1.5 for k in range(-7, 18)]
    values += [0.0, -0.0, math.inf, -math.inf, math.nan, 5e-324, 1.7976931348623157e308, 0.1, 1e-3, 2.5e-4]
    buffer = ctypes.create_string_buffer(64)
    for value in values:  # (random bit patterns include NaNs with payloads and signs: both say "nan")
        repr_double(value, buffer, 64)
        assert buffer.value.decode() == format(value, ".17g"), value
        assert math.isnan(value) or float(buffer.value.decode()) == value
