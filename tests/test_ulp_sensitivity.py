"""Results that must not hinge on ulp-level differences between hosts.

1. `modal_realization` of a controller with nearly coincident poles and large cancelling residues
   (what the order-4 tuning produced for the paper's MuReduced phi channel: poles -72.80946 and
   -72.80948 with residues ~2.2e9) returns a balanced realization: libcosim steps with
   h_k = fl(t_{k+1}) - fl(t_k), off h by up to ulp(t), and the modal form amplified that to 1e-8
   in u (tests/test_engines.py and tests/test_native_fmus.py against libcosim).
2. The Saturation FMU (both flavours) answers out_i in initialization mode with the limits already
   set, not its start values ±pi (libcosim and our master read it there; the paper's SSP run
   differed by pi - 1.5 at t = 0).
"""
from __future__ import annotations

import shutil

import control
import numpy as np
import pytest
from fmu_harness import instantiate
from scipy.linalg import solve_continuous_lyapunov

from controller_fmu.loops import StateSpaceData, as_ss
from controller_fmu.reduction import MAX_MODAL_AMPLIFICATION, modal_realization
from controller_fmu.runtime.lti import LtiChannel

EPS = np.finfo(float).eps


def _near_pair_controller():
    """D + r/(s+a) - r/(s+a+delta) + slow and fast modes: a near pole-zero cancellation."""
    num_den = [([3.3 ** 2], [1.0, 1.05e-3]), ([2.2e9], [1.0, 72.80946]), ([-2.2e9], [1.0, 72.80948]),
               ([2.5e4], [1.0, 1022.9])]
    total = control.tf([49.4], [1.0])
    for num, den in num_den:
        total = total + control.tf(num, den)
    return control.minreal(total, verbose=False)


def _step_response(K: StateSpaceData, steps_h, errors) -> np.ndarray:
    channel = LtiChannel(K.A.tolist(), K.B.tolist(), K.C.tolist(), K.D.tolist(), name="test")
    out = []
    for h, e in zip(steps_h, errors, strict=False):
        channel.set_step(float(h))
        out.append(channel.output(float(e)))
        channel.advance(float(e))
    return np.array(out)


def test_near_coincident_poles_get_a_balanced_realization():
    K = _near_pair_controller()
    M = modal_realization(K)
    # balanced: equal diagonal Gramians (relative to the largest, within the solve's cond * eps)
    P = solve_continuous_lyapunov(M.A, -M.B @ M.B.T)
    Q = solve_continuous_lyapunov(M.A.T, -M.C.T @ M.C)
    scale = np.max(np.abs(P))
    assert np.max(np.abs(P - Q)) <= 1e6 * EPS * scale
    assert np.max(np.abs(P - np.diag(np.diag(P)))) <= 1e6 * EPS * scale
    # the same controller: at each omega the responses agree within the evaluation's rounding,
    # which for the original (cancelling) form is ~ eps * |residue| / |pole| = 2.2e9/72.8 * eps ~ 7e-9
    omega = np.logspace(-3, 4, 50)
    ours = np.array([complex(control.evalfr(M.to_control(), 1j * w)) for w in omega])
    ref = np.array([complex(control.evalfr(K, 1j * w)) for w in omega])
    assert np.max(np.abs(ours - ref)) <= 1e3 * 2.2e9 / 72.8 * EPS


def test_balanced_realization_does_not_amplify_libcosim_step_rounding():
    """Steps h_k = fl((k+1) h) - fl(k h) (libcosim's double time from integer nanoseconds) against
    h: the discrete systems differ by |h_k - h| <= ulp(t) ~ 2.2e-16 at t ~ 1 s, a relative change of
    at most 2.2e-13 in h per step; in a realization without cancellation the output moves by at
    most that relative change per step of memory, |du| <= 2.2e-13 * steps * max|u|. The modal form
    of the same controller exceeds that ~100-fold (its cancelling residues amplify it ~1e6-fold)."""
    K = as_ss(_near_pair_controller())
    M = modal_realization(K)
    h = 1e-3
    steps = 1000
    errors = np.concatenate([np.zeros(50), 0.1 * np.exp(-0.01 * np.arange(steps - 50))])
    exact = _step_response(M, [h] * steps, errors)
    libcosim = _step_response(M, [(k + 1) * h - k * h for k in range(steps)], errors)
    bound = 2.2e-13 * steps * np.max(np.abs(exact))
    assert np.max(np.abs(exact - libcosim)) <= bound
    assert MAX_MODAL_AMPLIFICATION * EPS <= 1e-12  # what the fallback rule promises


@pytest.fixture(scope="module")
def saturation_fmus(tmp_path_factory):
    from controller_fmu.fmu_build import build_native_saturation_fmu, build_saturation_fmu

    python = build_saturation_fmu(tmp_path_factory.mktemp("saturation_python"))
    return {"python": python, "native": build_native_saturation_fmu(python, tmp_path_factory.mktemp("saturation_native"))}


def test_saturation_output_in_initialization_mode_uses_the_set_limits(saturation_fmus):
    for flavour, fmu in saturation_fmus.items():
        slave, refs, _, directory = instantiate(fmu)
        try:
            slave.setupExperiment(startTime=0.0)
            slave.setReal([refs["lower1"], refs["upper1"], refs["lower2"], refs["upper2"]], [-1.5, 1.5, -0.5, 0.25])
            slave.enterInitializationMode()
            slave.setReal([refs["in1"], refs["in2"]], [4.0, -4.0])
            assert slave.getReal([refs["out1"], refs["out2"]]) == [1.5, -0.5], flavour
            slave.exitInitializationMode()
            assert slave.getReal([refs["out1"], refs["out2"]]) == [1.5, -0.5], flavour
        finally:
            slave.terminate()
            slave.freeInstance()
            shutil.rmtree(directory, ignore_errors=True)
