"""Tiny FMUs for the orchestrator's tests, built on the fly (pythonfmu, and one C FMU with gcc).

* ``ToyPlant`` (pythonfmu): x_{k+1} = a·x_k + b·u_k, output y = x after the step, ``last_time`` = the
  communication point the master passed to doStep. Fault switches: output NaN from ``nan_time`` on,
  return Discard (do_step returns False) from ``discard_time`` on, log an error and raise (Fatal)
  from ``fail_time`` on, kill its own process (a crash) from ``crash_time`` on.
* ``ToyGain`` (pythonfmu): u = g·(r - y), computed in do_step from the inputs set before it.
* ``ToyRobot`` / ``ToyController`` (pythonfmu): the same two, per channel i = 1, 2 with the variable
  names of DiamondRobot.fmu and the controller FMUs (``u<i>``, ``y<i>``, ``r<i>``), for scenarios.
  ToyRobot's fault switches: raise (Fatal) from ``fail_time``, NaN from ``nan_time``, SIGSEGV from
  ``crash_time`` and hang in fmi2DoStep forever (sleeping) from ``hang_time`` on.
* ``CToy`` (C, gcc): the same plant as ToyPlant in C, whose doStep returns the status in parameter
  ``fail_status`` (2 = Discard, 3 = Error) with a logged message from ``fail_time`` on. It exists
  because a pythonfmu slave cannot return fmi2Error (an exception becomes fmi2Fatal).

Every slave script has a unique module name, as all pythonfmu FMUs in one process share
``sys.modules``. Units are added to the model description afterwards (pythonfmu writes none).
"""
from __future__ import annotations

import re
import shutil
import subprocess
import zipfile
from pathlib import Path

__all__ = ["isolated_fmu_cache", "toy_loop_scenario", "build_toy_plant", "build_toy_gain", "build_toy_robot", "build_toy_controller", "build_c_toy", "add_units", "have_c_compiler", "rewrite_archive", "sigint_as_ctrl_c"]

_PLANT = '''
import math
import os
import signal
from pythonfmu.fmi2slave import Fmi2Slave, Fmi2Causality, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status


class {cls}(Fmi2Slave):
    """First-order discrete plant with fault switches (test fixture)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.a = 0.5
        self.b = 1.0
        self.x0 = 0.0
        self.nan_time = 1e300
        self.discard_time = 1e300
        self.fail_time = 1e300
        self.crash_time = 1e300
        self.u = 0.0
        self.y = 0.0
        self.last_time = -1.0
        for name in ("a", "b", "x0", "nan_time", "discard_time", "fail_time", "crash_time"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Real("last_time", causality=Fmi2Causality.output))

    def exit_initialization_mode(self):
        self.y = self.x0

    def enter_initialization_mode(self):
        self.y = self.x0

    def do_step(self, current_time, step_size):
        self.last_time = current_time
        if current_time >= self.crash_time:
            os.kill(os.getpid(), signal.SIGKILL)  # a crashing FMU takes its host process down
        if current_time >= self.fail_time:
            self.log(f"plant left its workspace at t={{current_time!r}}", Fmi2Status.error)
            raise RuntimeError("left the workspace")
        if current_time >= self.discard_time:
            self.log(f"cannot step at t={{current_time!r}}", Fmi2Status.discard)
            return False
        self.y = self.a * self.y + self.b * self.u
        if current_time >= self.nan_time:
            self.y = math.nan
        return True
'''

_GAIN = '''
from pythonfmu.fmi2slave import Fmi2Slave, Fmi2Causality, Fmi2Variability, Real


class {cls}(Fmi2Slave):
    """u = g (r - y), computed in do_step (test fixture)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.g = 1.0
        self.r = 0.0
        self.y = 0.0
        self.u = 0.0
        self.register_variable(Real("g", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("r", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.input))
        self.register_variable(Real("u", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        self.u = self.g * (self.r - self.y)
        return True
'''


_ROBOT = '''
import ctypes
import math
import time
from pythonfmu.fmi2slave import Fmi2Slave, Fmi2Causality, Fmi2Variability, Real


class {cls}(Fmi2Slave):
    """Two first-order channels x_i+ = a x_i + b u_i, y_i = x_i (test fixture)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.a = 0.9
        self.b = 0.1
        self.nan_time = 1e300
        self.fail_time = 1e300
        self.crash_time = 1e300
        self.hang_time = 1e300
        self.u1 = self.u2 = self.y1 = self.y2 = 0.0
        for name in ("a", "b", "nan_time", "fail_time", "crash_time", "hang_time"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        for name in ("u1", "u2"):
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        for name in ("y1", "y2"):
            self.register_variable(Real(name, causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        if current_time >= self.crash_time:
            ctypes.string_at(0)  # SIGSEGV: a crashing FMU takes its host process down
        if current_time >= self.hang_time:
            while True:  # an FMU that never returns from fmi2DoStep
                time.sleep(3600)
        if current_time >= self.fail_time:
            raise RuntimeError("toy robot failed")
        self.y1 = self.a * self.y1 + self.b * self.u1
        self.y2 = self.a * self.y2 + self.b * self.u2
        if current_time >= self.nan_time:
            self.y1 = math.nan
        return True
'''

_CONTROLLER = '''
from pythonfmu.fmi2slave import Fmi2Slave, Fmi2Causality, Fmi2Variability, Real


class {cls}(Fmi2Slave):
    """u_i = g (r_i - y_i) per channel (test fixture)."""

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
        self.u1 = self.g * (self.r1 - self.y1)
        self.u2 = self.g * (self.r2 - self.y2)
        return True
'''


def toy_loop_scenario(tag: str, *, stop_time: float, step_size: float, gains, output_interval: int = 1) -> str:
    """The toy robot + controller loop (build_toy_robot / build_toy_controller with ``tag``) as a
    scenario: the command u1 saturated by the swept level (none, 0.1), a step on r1, the controller
    gain g swept over ``gains``."""
    return f"""
[scenario]
name = "toy"

[simulation]
stop_time = {stop_time!r}
step_size = {step_size!r}
output_interval = {output_interval}
order = ["plant", "controller"]
record = ["plant.y1", "plant.y2", "controller.u1", "controller.r1"]

[fmus.plant]
fmu = "ToyRobot{tag}.fmu"

[fmus.controller]
fmu = "ToyController{tag}.fmu"

[[connections]]
from = "controller.u1"
to = "plant.u1"
saturation = "sweep"

[[connections]]
from = "controller.u2"
to = "plant.u2"

[[connections]]
from = "plant.y1"
to = "controller.y1"

[[connections]]
from = "plant.y2"
to = "controller.y2"

[references.step_phi]
"controller.r1" = {{ kind = "step", amplitude = 0.1 }}
"controller.r2" = {{ kind = "constant", value = 0.0 }}

[sweep]
saturation = ["none", 0.1]
"controller.g" = [{", ".join(repr(float(g)) for g in gains)}]
"""


def isolated_fmu_cache(tmp_path_factory):
    """Generator for a module-scoped autouse fixture: extract FMUs into a pytest temp folder, so
    the FMUs built by every test session do not pile up in the shared cache."""
    import pytest

    patch = pytest.MonkeyPatch()
    patch.setenv("EYECOSIM_FMU_CACHE", str(tmp_path_factory.mktemp("fmu-cache")))
    yield
    patch.undo()


def rewrite_archive(src: Path, dest: Path, edit) -> Path:
    """Copy a zip, letting ``edit(name, data) -> (name, data) | None`` change or drop entries."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            changed = edit(item.filename, zin.read(item.filename))
            if changed is None:
                continue
            name, data = changed
            info = zipfile.ZipInfo(name, date_time=item.date_time)
            info.external_attr = item.external_attr
            info.compress_type = zipfile.ZIP_DEFLATED
            zout.writestr(info, data)
    return dest


def add_units(fmu: Path, units: dict[str, str]) -> Path:
    """Add ``unit="..."`` to the Real element of the named variables (in place)."""
    def edit(name, data):
        if name != "modelDescription.xml":
            return name, data
        text = data.decode("utf-8")
        for var, unit in units.items():
            pattern = re.compile(r'(<ScalarVariable name="%s"[^>]*>\s*<Real)' % re.escape(var))
            text, count = pattern.subn(r'\1 unit="%s"' % unit, text)
            assert count == 1, f"variable {var} not found in {fmu}"
        return name, text.encode("utf-8")

    tmp = fmu.with_suffix(".tmp.fmu")
    rewrite_archive(fmu, tmp, edit)
    tmp.replace(fmu)
    return fmu


def _build(source: str, module: str, cls: str, out_dir: Path) -> Path:
    from pythonfmu.builder import FmuBuilder

    src_dir = out_dir / f"src_{module}"
    src_dir.mkdir(parents=True, exist_ok=True)
    script = src_dir / f"{module}.py"
    script.write_text(source.format(cls=cls))
    return Path(FmuBuilder.build_FMU(script, dest=out_dir / f"{cls}.fmu"))


def build_toy_plant(out_dir: Path, tag: str = "") -> Path:
    """Build ToyPlant{tag}.fmu into out_dir (y in rad, u in rad, last_time in s)."""
    cls = f"ToyPlant{tag}"
    fmu = _build(_PLANT, f"eyecosim_toy_plant{tag.lower()}", cls, out_dir)
    return add_units(fmu, {"y": "rad", "u": "rad", "last_time": "s"})


def build_toy_gain(out_dir: Path, tag: str = "") -> Path:
    """Build ToyGain{tag}.fmu into out_dir."""
    cls = f"ToyGain{tag}"
    fmu = _build(_GAIN, f"eyecosim_toy_gain{tag.lower()}", cls, out_dir)
    return add_units(fmu, {"r": "rad", "y": "rad", "u": "rad"})


def build_toy_robot(out_dir: Path, tag: str = "") -> Path:
    """Build ToyRobot{tag}.fmu (two channels, DiamondRobot's names) into out_dir."""
    cls = f"ToyRobot{tag}"
    fmu = _build(_ROBOT, f"eyecosim_toy_robot{tag.lower()}", cls, out_dir)
    return add_units(fmu, {"u1": "rad", "u2": "rad", "y1": "rad", "y2": "rad"})


def build_toy_controller(out_dir: Path, tag: str = "") -> Path:
    """Build ToyController{tag}.fmu (two channels, the controller FMUs' names) into out_dir."""
    cls = f"ToyController{tag}"
    fmu = _build(_CONTROLLER, f"eyecosim_toy_controller{tag.lower()}", cls, out_dir)
    return add_units(fmu, {n: "rad" for n in ("r1", "r2", "y1", "y2", "u1", "u2")})


def have_c_compiler() -> bool:
    """Whether gcc is on PATH (the C fixture FMU needs it)."""
    return shutil.which("gcc") is not None


_C_SOURCE = r'''
#include <stdlib.h>
#include <string.h>
#include <math.h>
#include "fmi2Functions.h"

typedef struct { double a, b, x0, fail_time, fail_status, u, y, last; const fmi2CallbackFunctions *cb; char name[64]; } Toy;

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    Toy *t = calloc(1, sizeof(Toy));
    t->a = 0.5; t->b = 1.0; t->fail_time = 1e300; t->fail_status = 3; t->last = -1; t->cb = cb;
    strncpy(t->name, name, 63);
    return t;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd, fmi2Real t1) { return fmi2OK; }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { Toy *t = c; t->y = t->x0; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { return fmi2OK; }
static double *slot(Toy *t, fmi2ValueReference vr) {
    switch (vr) { case 0: return &t->a; case 1: return &t->b; case 2: return &t->x0; case 3: return &t->fail_time;
                  case 4: return &t->fail_status; case 5: return &t->u; case 6: return &t->y; case 7: return &t->last; }
    return NULL;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    for (size_t i = 0; i < n; i++) { double *p = slot(c, vr[i]); if (!p) return fmi2Error; *p = v[i]; } return fmi2OK;
}
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    for (size_t i = 0; i < n; i++) { double *p = slot(c, vr[i]); if (!p) return fmi2Error; v[i] = *p; } return fmi2OK;
}
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t0, fmi2Real h, fmi2Boolean nsp) {
    Toy *t = c; t->last = t0;
    if (t0 >= t->fail_time) {
        t->cb->logger(t->cb->componentEnvironment, t->name, (fmi2Status)(int)t->fail_status, "logStatusError",
                      "ctoy: joint limit hit at t=%g", t0);
        return (fmi2Status)(int)t->fail_status;
    }
    t->y = t->a * t->y + t->b * t->u; return fmi2OK;
}
const char *fmi2GetTypesPlatform(void) { return "default"; }
const char *fmi2GetVersion(void) { return "2.0"; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) { return fmi2OK; }
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) { return fmi2Error; }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) { return fmi2Error; }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) { return fmi2Error; }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) { return fmi2Error; }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) { return fmi2Error; }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) { return fmi2Error; }
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) { return fmi2Error; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) { return fmi2Error; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference a[], size_t na, const fmi2ValueReference b[], size_t nb, const fmi2Real d[], fmi2Real r[]) { return fmi2Error; }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], const fmi2Real v[]) { return fmi2Error; }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], fmi2Real v[]) { return fmi2Error; }
fmi2Status fmi2CancelStep(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) { return fmi2Error; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) { return fmi2Error; }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) { return fmi2Error; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) { return fmi2Error; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) { return fmi2Error; }
'''

_C_MODEL_DESCRIPTION = '''<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="CToy" guid="{{c-toy-0001}}" generationTool="eyecosim tests">
  <CoSimulation modelIdentifier="CToy" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <ScalarVariable name="a" valueReference="0" causality="parameter" variability="fixed"><Real start="0.5"/></ScalarVariable>
    <ScalarVariable name="b" valueReference="1" causality="parameter" variability="fixed"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="x0" valueReference="2" causality="parameter" variability="fixed"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="fail_time" valueReference="3" causality="parameter" variability="fixed"><Real start="1e300"/></ScalarVariable>
    <ScalarVariable name="fail_status" valueReference="4" causality="parameter" variability="fixed"><Real start="3"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="5" causality="input"><Real start="0" unit="rad"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="6" causality="output"><Real unit="rad"/></ScalarVariable>
    <ScalarVariable name="last_time" valueReference="7" causality="output"><Real unit="s"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="7"/><Unknown index="8"/></Outputs></ModelStructure>
</fmiModelDescription>
'''


def build_c_toy(out_dir: Path) -> Path:
    """Compile CToy.fmu with gcc against FMPy's FMI 2.0 headers."""
    import fmpy

    headers = Path(fmpy.__file__).parent / "c-code"
    work = out_dir / "ctoy_src"
    work.mkdir(parents=True, exist_ok=True)
    (work / "ctoy.c").write_text(_C_SOURCE)
    library = work / "CToy.so"
    subprocess.run(
        ["gcc", "-shared", "-fPIC", "-O2", f"-I{headers}", str(work / "ctoy.c"), "-o", str(library), "-lm"],
        check=True, capture_output=True,
    )
    fmu = out_dir / "CToy.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("modelDescription.xml", _C_MODEL_DESCRIPTION)
        archive.write(library, f"binaries/{fmpy.platform}/CToy.so")
    return fmu


def sigint_as_ctrl_c() -> None:
    """In the child before exec: SIGINT back to its default, so the sweep takes it as a user's Ctrl-C even
    when the tests run with SIGINT ignored (inherited by a background job of a non-interactive shell,
    e.g. ``nohup bash .ci/run &``: Python then keeps it ignored and the sweep ran to its end)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)
