"""The project installs as a wheel and every command works from an empty folder outside the checkout
(issue 12 item 5).

The slow test builds the wheel from a copy of the sources, installs it (not editable) into a fresh
virtual environment that sees the dependencies of this one through a ``.pth`` file (no network), and
from an empty folder runs ``eyecosim design``, ``eyecosim build`` and a short ``eyecosim run``.
The design alone is about 80 s of CPU, so the slow test takes some 2 minutes on a quiet machine.
The fast test checks that pyproject.toml lists every package and data folder of the checkout.
"""
from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TOP_PACKAGES = ("fmibuild", "plant_fmu", "controller_fmu", "orchestrator")
#: Folders read at run time that hold no Python (listed as namespace packages, with package data).
DATA_FOLDERS = {"fmibuild.native.c": "fmibuild/native/c", "plant_fmu.data": "plant_fmu/data",
                "controller_fmu.native.c": "controller_fmu/native/c",
                "plant_fmu.native.c": "plant_fmu/native/c",
                "orchestrator.reference_fmu.native.c": "orchestrator/reference_fmu/native/c",
                "orchestrator.scenarios": "scenarios"}
TINY_SCENARIO = """\
[scenario]
name = "tiny"

[simulation]
stop_time = 0.05
step_size = 0.001
record = ["plant.y1", "plant.y2"]

[fmus.plant]
fmu = "DiamondRobot"

[fmus.controller]
fmu = "PID"

[[connections]]
from = "controller.u1"
to = "plant.u1"

[[connections]]
from = "controller.u2"
to = "plant.u2"

[[connections]]
from = "plant.y1"
to = "controller.y1"

[[connections]]
from = "plant.y2"
to = "controller.y2"

[references.step]
"controller.r1" = { kind = "step", amplitude = 0.1 }
"""


def _checkout_packages() -> set[str]:
    """Every folder with an ``__init__.py`` under the four top-level packages, as a dotted name."""
    found = set()
    for top in TOP_PACKAGES:
        for init in (ROOT / top).rglob("__init__.py"):
            if "__pycache__" not in init.parts:
                found.add(".".join(init.parent.relative_to(ROOT).parts))
    return found


def test_pyproject_lists_every_package_and_data_folder():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["setuptools"]
    listed = set(config["packages"])
    assert _checkout_packages() - listed == set(), "packages missing from pyproject.toml [tool.setuptools]"
    assert set(DATA_FOLDERS) <= listed
    assert config["package-dir"] == {"orchestrator.scenarios": "scenarios"}
    for package, folder in DATA_FOLDERS.items():
        assert (ROOT / folder).is_dir(), folder
        assert package in config["package-data"], f"no package-data for {package}"


def _wheel_build_command(source: Path, out: Path) -> list[str]:
    """``pip wheel`` without build isolation when this environment can build wheels offline
    (setuptools >= 70.1 has bdist_wheel; older needs the ``wheel`` package), else with isolation."""
    import setuptools

    major, minor = (int(x) for x in setuptools.__version__.split(".")[:2])
    offline = (major, minor) >= (70, 1) or importlib.util.find_spec("wheel") is not None
    return [sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", *(["--no-build-isolation"] if offline else []),
            str(source), "-w", str(out)]


def _run(command: list[str], cwd: Path, env: dict[str, str], timeout: float) -> subprocess.CompletedProcess:
    done = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, f"{' '.join(command)} exited {done.returncode}:\n{done.stdout}\n{done.stderr}"
    return done


@pytest.mark.slow
def test_the_wheel_runs_design_build_and_run_from_an_empty_folder(tmp_path):
    source = tmp_path / "source"
    source.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in (*TOP_PACKAGES, "scenarios"):
        shutil.copytree(ROOT / name, source / name, ignore=ignore)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, source / name)
    env = {k: v for k, v in os.environ.items() if not k.startswith("EYECOSIM_") and k != "PYTHONPATH"}
    wheels = tmp_path / "wheels"
    built = subprocess.run(_wheel_build_command(source, wheels), cwd=tmp_path, env=env, capture_output=True,
                           text=True, timeout=300)
    assert built.returncode == 0, built.stdout + built.stderr
    assert "warning" not in built.stderr.lower(), built.stderr  # e.g. "Package would be ignored"
    (wheel,) = wheels.glob("eyecosim-*.whl")
    with zipfile.ZipFile(wheel) as archive:
        members = set(archive.namelist())
    for package in _checkout_packages():
        assert f"{package.replace('.', '/')}/__init__.py" in members, f"{package} not in the wheel"
    assert "orchestrator/scenarios/paper.toml" in members and "plant_fmu/data/diamond.toml" in members

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    python = venv / "bin" / "python"
    _run([sys.executable, "-m", "pip", "--python", str(python), "install", "--quiet", "--no-index", "--no-deps",
          str(wheel)], tmp_path, env, 300)
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    # the dependencies of this environment, after the fresh one's own site-packages (no network)
    (site / "zz_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n", encoding="utf-8")
    # console programs of the dependencies (patchelf) come from this environment's bin/ too, after the fresh one's
    env["PATH"] = os.pathsep.join((str(venv / "bin"), sysconfig.get_paths()["scripts"], env.get("PATH", "")))
    eyecosim = str(venv / "bin" / "eyecosim")

    work = tmp_path / "empty"
    work.mkdir()
    where = _run([str(python), "-c", "import fmibuild, plant_fmu, controller_fmu, orchestrator\n"
                  "from fmibuild import paths\n"
                  "for m in (fmibuild, plant_fmu, controller_fmu, orchestrator): print(m.__file__)\n"
                  "print(paths.checkout_root()); print(paths.scenario_file('paper.toml'))"], work, env, 60)
    *modules, checkout, scenario = where.stdout.split()
    for module in modules:
        assert Path(module).resolve().is_relative_to(site.resolve()), f"{module} is not the installed copy"
    assert checkout == "None"
    assert Path(scenario).resolve() == (site / "orchestrator" / "scenarios" / "paper.toml").resolve()

    _run([eyecosim, "design", "--preset", "paper", "--out", "D2"], work, env, 900)
    specs = sorted(p.name for p in (work / "D2" / "paper").glob("*.json"))
    assert {"Hinf.json", "MuFull.json", "MuReduced.json", "MuPaper.json", "PID.json"} <= set(specs)
    # build reads the designs just made (EYECOSIM_DESIGNS_DIR), so it does not design again
    _run([eyecosim, "build", "--out", "DIR"], work, {**env, "EYECOSIM_DESIGNS_DIR": str(work / "D2")}, 900)
    for name in ("DiamondRobot", "Saturation", "Reference", "Hinf", "MuFull", "MuReduced", "MuPaper", "PID"):
        assert (work / "DIR" / "python" / f"{name}.fmu").is_file(), f"python flavour of {name} not built"
        if shutil.which("cc") or shutil.which("gcc"):
            assert (work / "DIR" / f"{name}.fmu").is_file(), f"native {name} not built"
    assert not (work / "fmus").exists() and not (work / "designs").exists()

    (work / "tiny.toml").write_text(TINY_SCENARIO, encoding="utf-8")
    _run([eyecosim, "run", "tiny.toml", "--fmu-dir", "DIR", "--out", "R1", "--no-plots"], work, env, 300)
    _run([eyecosim, "run", "tiny.toml", "--out", "R2", "--no-plots"], work,
         {**env, "EYECOSIM_FMU_DIR": str(work / "DIR")}, 300)
    for out in ("R1", "R2"):
        assert (work / out / "metrics.csv").is_file() and (work / out / "manifest.json").is_file(), out
    _run([eyecosim, "validate"], work, {**env, "EYECOSIM_FMU_DIR": str(work / "DIR")}, 300)
