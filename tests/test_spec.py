"""Controller specs: the runtime validator's messages (table of bad specs), write_spec / read_spec.

Round trips are checked by frequency response (a spec read back is the same controller as the
design), determinism byte by byte, atomic writing by the folder's contents.
"""
from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import control
import numpy as np
import pytest
from tolerances import EPS, SAFETY, evalfr_error, recursion_bound, rel_fro, zoh_bounds

from controller_fmu.runtime.controller import controller_from_spec, load_controller
from controller_fmu.runtime.lti import LtiController
from controller_fmu.runtime.pid import PidController
from controller_fmu.runtime.spec import SpecError, load_spec, parse_spec, validate_spec
from controller_fmu.spec import PidGains, read_spec, spec_to_json, write_spec

SOURCE = "designs/paper/MuReduced.json"
CREATED = "2026-12-13T06:00:00Z"
OMEGA = np.logspace(-4, 7, 60)


def _paper_c_mu1() -> control.TransferFunction:
    """C_μ1(s) of the paper, Eq. (15): order 4, poles from 0.001 to 1153 rad/s."""
    num = 33730 * np.polymul([1, 0.03857], [1, 12.95, 43.93])
    den = np.polymul(np.polymul([1, 1153], [1, 116.3]), np.polymul([1, 0.0406], [1, 0.001]))
    return control.tf(num, den)


def _valid_lti() -> dict:
    """A small valid kind-lti spec: channel φ of order 2, channel γ a static gain."""
    return {
        "format": "eyecosim-controller", "format_version": 1, "name": "MuReduced", "kind": "lti",
        "method": "test", "preset": "paper",
        "channels": [
            {"name": "phi", "A": [[-1.0, 0.0], [0.0, -2.0]], "B": [[1.0], [1.0]], "C": [[1.0, 2.0]],
             "D": [[0.5]]},
            {"name": "gamma", "A": [], "B": [], "C": [], "D": [[2.0]]},
        ],
        "design": {}, "package_version": "0.1.0", "created": CREATED,
    }


def _valid_pid() -> dict:
    """kp = 2, ki = 3, kd = 0.1, tf = 0.01 with the minimal state space of pid_state_space."""
    spec = _valid_lti()
    spec["name"], spec["kind"] = "PID", "pid"
    pid = {"kp": 2.0, "ki": 3.0, "kd": 0.1, "tf": 0.01, "A": [[0.0, 0.0], [0.0, -100.0]],
           "B": [[1.0], [100.0]], "C": [[3.0, -10.0]], "D": [[12.0]]}
    spec["channels"] = [{"name": "phi", **pid}, {"name": "gamma", **pid, "u_min": -1.0, "u_max": 1.0}]
    return spec


def _with(base, change):
    spec = copy.deepcopy(base())
    change(spec)
    return spec


def _set(path, value):
    def change(spec):
        target = spec
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value
    return change


def _delete(path):
    def change(spec):
        target = spec
        for key in path[:-1]:
            target = target[key]
        del target[path[-1]]
    return change


PREFIX = r"controller spec 'MuReduced' \(designs/paper/MuReduced\.json\)"
PHI = PREFIX + r", channel 1 'phi': "
PID_PHI = r"controller spec 'PID' \(designs/paper/MuReduced\.json\), channel 1 'phi': "

BAD_SPECS = [
    # (id, base, change, message pattern)
    ("A not square", _valid_lti, _set(["channels", 0, "A"], [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]),
     PHI + r"matrix A is 2×3; expected a square matrix \(n×n\)$"),
    ("A ragged", _valid_lti, _set(["channels", 0, "A"], [[1.0, 2.0], [4.0]]),
     PHI + r"matrix A row 1 has 1 entries; expected 2 \(as row 0\)$"),
    ("B rows", _valid_lti, _set(["channels", 0, "B"], [[1.0], [1.0], [1.0]]),
     PHI + r"matrix B has 3 rows; expected 2 \(the order of A\)$"),
    ("B columns (not SISO)", _valid_lti, _set(["channels", 0, "B"], [[1.0, 0.0], [1.0, 0.0]]),
     PHI + r"matrix B has 2 columns; expected 1 \(SISO: one input e\)$"),
    ("C rows (not SISO)", _valid_lti, _set(["channels", 0, "C"], [[1.0, 2.0], [3.0, 4.0]]),
     PHI + r"matrix C has 2 rows; expected 1 \(SISO: one output u\)$"),
    ("C columns", _valid_lti, _set(["channels", 0, "C"], [[1.0, 2.0, 3.0]]),
     PHI + r"matrix C has 3 columns; expected 2 \(the order of A\)$"),
    ("D shape (not SISO)", _valid_lti, _set(["channels", 0, "D"], [[0.5, 0.0], [0.0, 0.5]]),
     PHI + r"matrix D is 2×2; expected 1×1 \(SISO: one input, one output\)$"),
    ("D empty", _valid_lti, _set(["channels", 1, "D"], []),
     PREFIX + r", channel 2 'gamma': matrix D is 0×0; expected 1×1"),
    ("NaN entry", _valid_lti, _set(["channels", 0, "A", 1, 0], math.nan),
     PHI + r"matrix A entry \[1\]\[0\] is nan; expected a finite number$"),
    ("inf entry", _valid_lti, _set(["channels", 0, "C", 0, 1], -math.inf),
     PHI + r"matrix C entry \[0\]\[1\] is -inf; expected a finite number$"),
    ("huge entry", _valid_lti, _set(["channels", 0, "A", 0, 1], 1e300),
     PHI + r"matrix A entry \[0\]\[1\] is 1e\+300; expected a magnitude ≤ 1e\+100 \(products of entries would "
           r"overflow\)$"),
    ("huge PID gain", _valid_pid, _set(["channels", 0, "kd"], 1e300),
     PID_PHI + r"PID gain kd is 1e\+300; expected a magnitude ≤ 1e\+100$"),
    ("text entry", _valid_lti, _set(["channels", 0, "B", 0, 0], "1.0"),
     PHI + r"matrix B entry \[0\]\[0\] is a string '1\.0'; expected a number$"),
    ("missing field", _valid_lti, _delete(["method"]), PREFIX + r": missing field 'method'$"),
    ("missing matrix", _valid_lti, _delete(["channels", 0, "D"]), PHI + r"missing field 'D'$"),
    ("unknown field", _valid_lti, _set(["gain"], 1.0), PREFIX + r": unknown field 'gain'; expected fields"),
    ("missing channel", _valid_lti, lambda s: s["channels"].pop(),
     PREFIX + r": channel 2 'gamma' is missing; expected channels 'phi', 'gamma' in this order, found 'phi'$"),
    ("channel order", _valid_lti, lambda s: s["channels"].reverse(),
     PREFIX + r": channels are 'gamma', 'phi'; expected 'phi', 'gamma' in this order$"),
    ("duplicate channel", _valid_lti, _set(["channels", 1, "name"], "phi"),
     PREFIX + r": channel names 'phi' occur more than once"),
    ("no channels", _valid_lti, _set(["channels"], []), PREFIX + r": field 'channels' is a list \[\]; expected a non-empty"),
    ("wrong kind", _valid_lti, _set(["kind"], "mpc"),
     PREFIX + r": field 'kind' is a string 'mpc'; expected one of 'lti', 'pid'$"),
    ("unknown version", _valid_lti, _set(["format_version"], 2),
     PREFIX + r": unsupported format_version 2; expected 1"),
    ("wrong format", _valid_lti, _set(["format"], "fmu"),
     PREFIX + r": field 'format' is a string 'fmu'; expected 'eyecosim-controller'$"),
    ("empty name", _valid_lti, _set(["name"], ""),
     r"^controller spec \(designs/paper/MuReduced\.json\): field 'name' is a string ''; expected a non-empty string$"),
    ("PID gains in lti", _valid_lti, _set(["channels", 0, "kp"], 1.0),
     PHI + r"unknown field 'kp' \(PID gains belong to kind 'pid'\)"),
    ("limits reversed", _valid_lti, lambda s: s["channels"][0].update(u_min=1.0, u_max=-1.0),
     PHI + r"output limits u_min = 1\.0 > u_max = -1\.0; expected u_min ≤ u_max$"),
    ("negative PID gain", _valid_pid, _set(["channels", 0, "ki"], -0.5),
     PID_PHI + r"PID gain ki is -0\.5; expected a finite number ≥ 0$"),
    ("PID tf zero", _valid_pid, _set(["channels", 0, "tf"], 0.0),
     PID_PHI + r"PID derivative filter time constant tf is 0\.0; expected a finite number > 0$"),
    ("PID gain missing", _valid_pid, _delete(["channels", 0, "kd"]), PID_PHI + r"missing field 'kd'$"),
    ("PID boolean gain", _valid_pid, _set(["channels", 0, "kp"], True),
     PID_PHI + r"PID gain kp is a boolean True; expected a number$"),
    ("PID state space not its gains", _valid_pid, _set(["channels", 0, "kp"], 2.5),
     PID_PHI + r"A, B, C, D are not the controller kp \+ ki/s \+ kd s/\(tf s \+ 1\) of the channel's gains"),
]


@pytest.mark.parametrize(("base", "change", "pattern"), [case[1:] for case in BAD_SPECS],
                         ids=[case[0] for case in BAD_SPECS])
def test_bad_spec_is_rejected_with_its_message(base, change, pattern):
    spec = _with(base, change)
    with pytest.raises(SpecError, match=pattern):
        validate_spec(spec, source=SOURCE)


def test_the_brief_s_example_message_verbatim():
    spec = _valid_lti()
    spec["channels"][0]["A"] = [[-1.0, 0, 0, 0], [0, -2.0, 0, 0], [0, 0, -3.0, 0], [0, 0, 0, -4.0]]
    spec["channels"][0]["B"] = [[1.0], [1.0], [1.0]]
    with pytest.raises(SpecError) as info:
        validate_spec(spec, source=SOURCE)
    assert str(info.value) == ("controller spec 'MuReduced' (designs/paper/MuReduced.json), channel 1 'phi': "
                               "matrix B has 3 rows; expected 4 (the order of A)")


def test_valid_specs_are_accepted_as_written():
    spec = validate_spec(_valid_lti(), source=SOURCE)
    assert [c.name for c in spec.channels] == ["phi", "gamma"]
    assert spec.channels[0].order == 2 and spec.channels[1].order == 0
    assert spec.channels[1].c == ((),) and spec.channels[1].d == ((2.0,),)
    pid = validate_spec(_valid_pid())
    assert (pid.channels[1].u_min, pid.channels[1].u_max) == (-1.0, 1.0)
    assert isinstance(controller_from_spec(pid), PidController)
    assert isinstance(controller_from_spec(spec), LtiController)
    # Any channel names when the caller does not require φ, γ.
    renamed = _with(_valid_lti, _set(["channels", 1, "name"], "x"))
    assert validate_spec(renamed, channel_names=None).channels[1].name == "x"


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ("{", r"^controller spec \(f\.json\): not valid JSON: .* at line 1 column 2$"),
        ("[1, 2]", r"^controller spec \(f\.json\): top level is a list \[1, 2\]; expected a JSON object$"),
    ],
)
def test_parse_spec_rejects_non_specs(text, pattern):
    with pytest.raises(SpecError, match=pattern):
        parse_spec(text, source="f.json")


def test_load_spec_names_a_missing_file(tmp_path):
    missing = tmp_path / "Nope.json"
    with pytest.raises(SpecError, match=r"controller spec \(.*Nope\.json\): cannot read the file"):
        load_spec(str(missing))


# -------------------------------------------------------------------------------------- write / read

def _frequency_response(system, omega=OMEGA) -> np.ndarray:
    return np.array([complex(system(1j * w)) for w in omega])


def test_lti_round_trip_has_the_same_frequency_response(tmp_path):
    rng = np.random.default_rng(7)
    c_mu1 = _paper_c_mu1()
    stiff = control.ss(np.diag(-np.logspace(-3, 6, 14)), rng.standard_normal((14, 1)),
                       rng.standard_normal((1, 14)), [[0.3]])
    path = write_spec(tmp_path / "MuReduced.json", "MuReduced", "lti", {"phi": c_mu1, "gamma": stiff},
                      method="paper Eq. (15) and a stiff test controller", preset="paper",
                      design={"mu_peak": np.float64(0.892), "orders": np.array([27, 4])}, created=CREATED)
    data, systems = read_spec(path)
    assert data["name"] == "MuReduced" and data["design"] == {"mu_peak": 0.892, "orders": [27, 4]}
    assert systems[0].nstates == 4 and systems[1].nstates == 14
    for original, restored in zip((c_mu1, stiff), systems, strict=False):
        expected = _frequency_response(original)
        # repr of a float round-trips exactly; the tf → ss realization (one similarity, balanced) and
        # the two evaluations round: derived bound of each evaluation, the realization's counted like one.
        bound = 2 * evalfr_error(restored, OMEGA) + evalfr_error(original, OMEGA)
        assert np.all(np.abs(_frequency_response(restored) - expected) <= bound)
    assert np.array_equal(systems[1].A, stiff.A) and np.array_equal(systems[1].B, stiff.B)


def test_static_gain_round_trip(tmp_path):
    path = write_spec(tmp_path / "K.json", "K", "lti", [("phi", control.tf([2.5], [1.0])),
                                                        ("gamma", control.ss([], [], [], [[-1.0]]))],
                      method="static", preset="test", created=CREATED)
    data, systems = read_spec(path)
    assert data["channels"][1] == {"name": "gamma", "A": [], "B": [], "C": [], "D": [[-1.0]]}
    assert [s.nstates for s in systems] == [0, 0]
    assert [float(s.D[0, 0]) for s in systems] == [2.5, -1.0]


def test_pid_round_trip_is_the_parallel_pid(tmp_path):
    gains = PidGains(kp=2.0, ki=3.0, kd=0.1, tf=0.01, u_min=-0.5, u_max=0.5)
    path = write_spec(tmp_path / "PID.json", "PID", "pid", {"phi": gains, "gamma": {"kp": 1.0, "ki": 0.5,
                      "kd": 0.0, "tf": 1.0}}, method="tuned", preset="paper", created=CREATED)
    data, systems = read_spec(path)
    assert data["channels"][0]["u_max"] == 0.5 and "u_max" not in data["channels"][1]
    s = 1j * OMEGA
    # Derived: the state space's evaluation bound plus a few roundings of each term of the gains' form.
    terms = (2.0, 3.0 / s, 0.1 * s / (0.01 * s + 1))
    assert np.all(np.abs(_frequency_response(systems[0]) - sum(terms)) <=
                  evalfr_error(systems[0], OMEGA) + SAFETY * 8 * EPS * sum(np.abs(t) for t in terms))
    assert np.all(np.abs(_frequency_response(systems[1]) - (1.0 + 0.5 / s)) <=
                  evalfr_error(systems[1], OMEGA) + SAFETY * 4 * EPS * (1.0 + np.abs(0.5 / s)))
    controller = load_controller(str(path), 1e-3)
    assert isinstance(controller, PidController)
    assert controller.step([1.0, 1.0]) == [0.5, 1.0]  # φ clamped at u_max; γ: kp e at t = 0


def test_written_spec_steps_like_its_zoh_discretization(tmp_path):
    """The FMU path end to end: write_spec → load_controller → steps equal scipy's ZOH simulation."""
    import scipy.signal

    c_mu1 = control.ss(_paper_c_mu1())
    path = write_spec(tmp_path / "C.json", "C", "lti", {"phi": c_mu1, "gamma": c_mu1}, method="m",
                      preset="p", created=CREATED)
    controller = load_controller(str(path), 1e-3)
    errors = np.sin(np.arange(200) * 0.05)
    ours = np.array([controller.step([e, -e]) for e in errors])
    discrete = scipy.signal.cont2discrete((c_mu1.A, c_mu1.B, c_mu1.C, c_mu1.D), 1e-3, method="zoh")
    _, reference, _ = scipy.signal.dlsim((*discrete[:4], 1e-3), errors)
    # Derived: both discretizations within 2·zoh_bounds, both recursions within recursion_bound.
    bound_ad, bound_bd = zoh_bounds(c_mu1.A, c_mu1.B, 1e-3)
    bound = 2 * recursion_bound(*discrete[:4], errors, rel_ad=2 * bound_ad, rel_bd=2 * bound_bd)
    assert np.all(np.abs(ours[:, 0] - reference[:, 0]) <= bound)
    assert np.array_equal(ours[:, 1], -ours[:, 0])


def test_lti_limits_are_written_and_clamp_the_loaded_controller(tmp_path):
    integrator = control.tf([2.0], [1.0, 0.0])
    path = write_spec(tmp_path / "L.json", "L", "lti", {"phi": integrator, "gamma": integrator}, method="m",
                      preset="p", limits={"phi": (-0.25, 0.5)}, created=CREATED)
    data, _ = read_spec(path)
    assert (data["channels"][0]["u_min"], data["channels"][0]["u_max"]) == (-0.25, 0.5)
    assert "u_max" not in data["channels"][1]
    controller = load_controller(str(path), 0.1)
    outputs = [controller.step([1.0, 1.0]) for _ in range(10)]
    assert outputs[-1][0] == 0.5 and outputs[-1][1] == pytest.approx(1.8, rel=1e-12)  # 2·Σ h e after 9 steps
    with pytest.raises(SpecError, match=r"limits for unknown channels \['theta'\]"):
        spec_to_json("L", "lti", {"phi": integrator, "gamma": integrator}, "m", "p", limits={"theta": (0, 1)})


def test_output_is_deterministic_except_created(tmp_path):
    systems = {"phi": _paper_c_mu1(), "gamma": control.tf([1.0, 2.0], [1.0, 3.0])}
    first = spec_to_json("X", "lti", systems, "m", "p", {"a": [1.5, 2]}, created=CREATED)
    second = spec_to_json("X", "lti", systems, "m", "p", {"a": (1.5, 2)}, created=CREATED)
    later = spec_to_json("X", "lti", systems, "m", "p", {"a": [1.5, 2]}, created="2030-01-01T00:00:00Z")
    assert first == second
    changed = [(a, b) for a, b in zip(first.splitlines(), later.splitlines(), strict=False) if a != b]
    assert changed == [('  "created": "2026-12-13T06:00:00Z",', '  "created": "2030-01-01T00:00:00Z",')]
    data = json.loads(first)
    assert list(data) == sorted(data)
    stamp = json.loads(spec_to_json("X", "lti", systems, "m", "p"))["created"]
    assert len(stamp) == 20 and stamp.endswith("Z") and stamp[10] == "T"


def test_write_is_atomic_and_validated_first(tmp_path):
    target = tmp_path / "designs" / "K.json"
    write_spec(target, "K", "lti", {"phi": control.tf([1.0], [1.0, 1.0]), "gamma": control.tf([2.0], [1.0])},
               method="m", preset="p", created=CREATED)
    before = target.read_bytes()
    with pytest.raises(SpecError, match=r"channel 2 'gamma' is missing"):
        write_spec(target, "K", "lti", {"phi": control.tf([1.0], [1.0, 1.0])}, method="m", preset="p")
    assert target.read_bytes() == before
    assert sorted(p.name for p in target.parent.iterdir()) == ["K.json"]  # no temporary files left
    assert target.stat().st_mode & 0o777 == 0o644


@pytest.mark.parametrize(
    ("kind", "channels", "design", "pattern"),
    [
        ("lti", {"phi": control.tf([[[1.0], [1.0]]], [[[1.0, 1.0], [1.0, 2.0]]]), "gamma": control.tf(1, 1)}, None,
         r"channel 1 'phi': system has 2 inputs and 1 outputs; expected 1 and 1 \(each channel is SISO\)"),
        ("lti", {"phi": control.tf([1.0], [1.0, 0.5], 0.01), "gamma": control.tf(1, 1)}, None,
         r"channel 1 'phi': system is discrete-time \(dt = 0\.01\); expected continuous-time"),
        ("lti", {"phi": np.eye(1), "gamma": control.tf(1, 1)}, None,
         r"system is ndarray; expected a control\.StateSpace or control\.TransferFunction"),
        ("lti", {"phi": control.tf(1, 1), "gamma": control.tf(1, 1)}, {"gamma": math.inf},
         r"design\['gamma'\] is inf; expected a finite number"),
        ("pid", {"phi": PidGains(1.0, -1.0, 0.0, 1.0), "gamma": PidGains(1.0, 0.0, 0.0, 1.0)}, None,
         r"channel 1 'phi': pid_state_space: PID gain ki is -1\.0"),
        ("pid", {"phi": {"kp": 1.0}, "gamma": PidGains(1.0, 0.0, 0.0, 1.0)}, None,
         r"channel 1 'phi': missing PID gains \['ki', 'kd', 'tf'\]"),
        ("mpc", {}, None, r"kind is 'mpc'; expected one of 'lti', 'pid'"),
    ],
)
def test_write_spec_rejects_bad_designs(tmp_path, kind, channels, design, pattern):
    with pytest.raises(SpecError, match=pattern):
        write_spec(tmp_path / "Bad.json", "Bad", kind, channels, method="m", preset="p", design=design)
    assert not (tmp_path / "Bad.json").exists()


DESIGN_SPECS = sorted(p for p in (Path(__file__).resolve().parents[1] / "designs").glob("*/*.json")
                      if p.name != "summary.json")


@pytest.mark.skipif(not DESIGN_SPECS, reason="no committed designs/<preset>/*.json yet")
@pytest.mark.parametrize("path", DESIGN_SPECS, ids=[f"{p.parent.name}/{p.stem}" for p in DESIGN_SPECS])
def test_committed_design_specs_load_and_discretize_like_scipy(path):
    """Every shipped spec validates, and its 1 ms ZOH matches scipy (within both ZOH error bounds)."""
    import scipy.signal

    spec = load_spec(str(path))
    controller = controller_from_spec(spec)
    controller.set_step(1e-3)
    for channel, runtime in zip(spec.channels, controller.channels, strict=False):
        if channel.order == 0 or spec.kind == "pid":
            continue
        reference = scipy.signal.cont2discrete(
            tuple(np.array(m, dtype=float) for m in (channel.a, channel.b, channel.c, channel.d)), 1e-3, "zoh")
        ad, bd = runtime.discrete
        # Derived: ours and scipy's are each within zoh_bounds (n·ε·κ_exp of the augmented matrix;
        # scipy does not balance, so for the stiff H-infinity realization that is the looser one).
        bound_ad, bound_bd = zoh_bounds(channel.a, channel.b, 1e-3)
        assert rel_fro(ad, reference[0]) <= 2 * bound_ad
        assert rel_fro(np.array(bd), reference[1][:, 0]) <= 2 * bound_bd
