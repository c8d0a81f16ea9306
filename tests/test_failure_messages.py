"""Every failure message is data (issue 20 item 2): a sweep of 16 runs, one of which fails with the
message our own FMUs write ("expected u_min ≤ u_max"), writes the 15 good runs and the failed one to
every export — results.mat, results.h5, the per-run CSVs, metrics.csv, manifest.json — and prints
its summary, under a C locale whose stdio is ASCII and under a UTF-8 one (a subprocess each)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import h5py
import pytest
import scipy.io
from toy_fmus import _build, add_units, build_toy_robot, isolated_fmu_cache, toy_loop_scenario

_fmu_cache = pytest.fixture(scope="module", autouse=True)(isolated_fmu_cache)

ROOT = Path(__file__).resolve().parent.parent
MESSAGE = "expected u_min ≤ u_max"

_CONTROLLER = '''
from pythonfmu.fmi2slave import Fmi2Slave, Fmi2Causality, Fmi2Status, Fmi2Variability, Real


class {cls}(Fmi2Slave):
    """u_i = g (r_i - y_i); a negative g is refused with a non-ASCII message (test fixture)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.g = 2.0
        self.r1 = self.r2 = self.y1 = self.y2 = self.u1 = self.u2 = 0.0
        self.register_variable(Real("g", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        for name in ("r1", "r2", "y1", "y2"):
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        for name in ("u1", "u2"):
            self.register_variable(Real(name, causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        if self.g < 0:
            self.log("''' + MESSAGE + ''' (g = " + repr(self.g) + ")", Fmi2Status.error)
            raise RuntimeError("''' + MESSAGE + '''")
        self.u1 = self.g * (self.r1 - self.y1)
        self.u2 = self.g * (self.r2 - self.y2)
        return True
'''


@pytest.fixture(scope="module")
def scenario(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("messages")
    build_toy_robot(folder, "FM")
    fmu = _build(_CONTROLLER, "eyecosim_toy_controller_fm", "ToyControllerFM", folder)
    add_units(fmu, {n: "rad" for n in ("r1", "r2", "y1", "y2", "u1", "u2")})
    gains = (-1.0, *range(1, 16))
    text = toy_loop_scenario("FM", stop_time=0.2, step_size=0.01, gains=gains)
    text = text.replace('saturation = ["none", 0.1]', 'saturation = ["none"]')
    path = folder / "messages.toml"
    path.write_text(text)
    return path


LOCALES = {
    "ascii-C": {"LC_ALL": "C", "LANG": "C", "PYTHONCOERCECLOCALE": "0", "PYTHONUTF8": "0"},
    "utf-8": {"LC_ALL": "C.UTF-8", "LANG": "C.UTF-8"},
}


@pytest.mark.parametrize("locale", sorted(LOCALES))
def test_a_non_ascii_failure_message_reaches_every_export_and_the_good_runs_are_written(scenario, tmp_path, locale):
    out = tmp_path / "out"
    env = {k: v for k, v in os.environ.items() if not k.startswith("LC_")} | LOCALES[locale]
    done = subprocess.run([sys.executable, "-m", "orchestrator", "sweep", str(scenario), "--out", str(out),
                           "-j", "2", "--csv", "--mat"], capture_output=True, timeout=300, cwd=ROOT, env=env)
    stderr = done.stderr.decode("utf-8")
    assert done.returncode == 1, stderr  # one run failed: exit 1, no traceback
    assert "Traceback" not in stderr and "15 ok, 1 failed" in stderr
    assert MESSAGE in stderr or "expected u_min \\u2264 u_max" in stderr  # printed, or escaped by an ASCII stderr
    failed_id = "satnone__g=-1"
    mat = scipy.io.loadmat(out / "results.mat", simplify_cells=True)
    assert len(mat["run_names"]) == 16
    by_id = {mat[name]["run_id"]: mat[name] for name in mat["run_names"]}
    assert by_id[failed_id]["status"] == "failed" and MESSAGE in by_id[failed_id]["error"]
    assert sum(run["status"] == "ok" for run in by_id.values()) == 15
    with h5py.File(out / "results.h5") as h5:
        assert len(h5["runs"]) == 16
        assert MESSAGE in h5["runs"][failed_id].attrs["error"]
        assert all(len(h5["runs"][r]["time"]) == 21 for r in h5["runs"] if r != failed_id)
    assert len(list((out / "runs").glob("*.csv"))) == 15
    manifest = json.loads((out / "manifest.json").read_text(encoding="utf-8"))
    errors = {run["run_id"]: run["error"] for run in manifest["runs"]}
    assert MESSAGE in errors[failed_id] and sum(e is None for e in errors.values()) == 15
    metrics = (out / "metrics.csv").read_text(encoding="utf-8").splitlines()
    assert len(metrics) == 1 + 15 * 2  # a row per good run and channel
