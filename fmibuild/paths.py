"""Where the project's folders are: the FMU folder, the designs folder, the shipped data.

One owner for these facts, so that every command works the same from a source checkout and from an
installed wheel run in any folder. Nothing else derives a folder from a module's ``__file__``.

The FMU folder (`fmu_dir`), first match wins:

1. the folder given explicitly (``--fmu-dir DIR``, or a command's ``--out DIR`` for `eyecosim build`);
2. the environment variable ``EYECOSIM_FMU_DIR``, if set and not empty;
3. ``fmus/`` in the current folder, if it is a folder;
4. ``fmus/`` of the source checkout the packages are imported from (`checkout_root`), if any;
5. otherwise ``fmus/`` in the current folder (where `eyecosim build` creates it).

The designs folder (`designs_dir`) follows the same order with ``EYECOSIM_DESIGNS_DIR`` and
``designs/``. Shipped data (the robot's data sheet, the paper's scenarios) is read as package data
(`importlib.resources`), which is the checkout's file in a checkout and the wheel's copy when
installed. Relative paths are kept relative (to the current folder), as the user wrote them.
"""
from __future__ import annotations

import os
import shutil
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path

__all__ = ["ENV_FMU_DIR", "ENV_DESIGNS_DIR", "checkout_root", "import_root", "fmu_dir", "designs_dir",
           "datasheet_file", "scenario_file", "has_fmus", "adopt_fmus"]

ENV_FMU_DIR = "EYECOSIM_FMU_DIR"
ENV_DESIGNS_DIR = "EYECOSIM_DESIGNS_DIR"
_SCENARIOS = ("orchestrator", "scenarios")  # the wheel's copy of scenarios/ (pyproject package-dir)


def import_root() -> Path:
    """The folder on ``sys.path`` that holds our packages (site-packages, or the checkout).

    A fresh interpreter (e.g. a Dask worker's run process) finds the packages there.
    """
    package = resources.files("fmibuild")
    return Path(str(package)).resolve().parent


def checkout_root() -> Path | None:
    """The source checkout the packages are imported from, or None when they are installed.

    A checkout is recognised by its ``pyproject.toml`` naming the ``eyecosim`` project next to the
    packages; an installed wheel has none.
    """
    root = import_root()
    project = root / "pyproject.toml"
    try:
        text = project.read_text(encoding="utf-8")
    except OSError:
        return None
    return root if 'name = "eyecosim"' in text else None


def _folder(explicit: str | os.PathLike[str] | None, variable: str, name: str) -> Path:
    if explicit is not None and str(explicit) != "":
        return Path(explicit)
    value = os.environ.get(variable, "")
    if value:
        return Path(value)
    here = Path(name)
    if here.is_dir():
        return here
    checkout = checkout_root()
    if checkout is not None and (checkout / name).is_dir():
        return checkout / name
    return here


def fmu_dir(explicit: str | os.PathLike[str] | None = None) -> Path:
    """The FMU folder: ``explicit``, else $EYECOSIM_FMU_DIR, ./fmus, the checkout's fmus/ (module doc)."""
    return _folder(explicit, ENV_FMU_DIR, "fmus")


def designs_dir(explicit: str | os.PathLike[str] | None = None) -> Path:
    """The designs folder: ``explicit``, else $EYECOSIM_DESIGNS_DIR, ./designs, the checkout's designs/."""
    return _folder(explicit, ENV_DESIGNS_DIR, "designs")


def datasheet_file() -> Traversable:
    """The robot's data sheet ``plant_fmu/data/diamond.toml`` (package data; open with ``.open("rb")``)."""
    return resources.files("plant_fmu") / "data" / "diamond.toml"


def scenario_file(name: str) -> Path:
    """The shipped scenario ``name`` (e.g. ``"paper.toml"``): the checkout's scenarios/, else the wheel's copy."""
    checkout = checkout_root()
    if checkout is not None and (checkout / "scenarios" / name).is_file():
        return checkout / "scenarios" / name
    package, folder = _SCENARIOS
    try:  # a regular package, so a real folder (a namespace package would give a MultiplexedPath)
        return Path(str(resources.files(package))) / folder / name
    except ModuleNotFoundError:
        return Path("scenarios") / name


def has_fmus(folder: str | os.PathLike[str]) -> bool:
    """Whether ``folder`` holds at least one ``*.fmu`` file."""
    path = Path(folder)
    return path.is_dir() and any(p.is_file() for p in path.glob("*.fmu"))


def adopt_fmus(source: str | os.PathLike[str], target: str | os.PathLike[str] | None = None) -> Path | None:
    """Make ``source``'s FMUs the default ones, if the FMU folder (``target``, default `fmu_dir`) has none.

    Hard-links (or copies) ``source/*.fmu`` and ``source/python/*.fmu`` into the target and returns it;
    returns None and touches nothing when the target already holds an FMU (never overwrites a build)
    or ``source`` holds none. `eyecosim reproduce` calls it so that `run`, `validate` and `export-ssp`
    find the reproduction's FMUs without ``--fmu-dir``.
    """
    source = Path(source)
    target = fmu_dir() if target is None else Path(target)
    if has_fmus(target) or not has_fmus(source):
        return None
    for sub in ("", "python"):
        files = sorted(p for p in (source / sub).glob("*.fmu") if p.is_file()) if (source / sub).is_dir() else []
        if not files:
            continue
        (target / sub).mkdir(parents=True, exist_ok=True)
        for path in files:
            link = target / sub / path.name
            try:
                os.link(path, link)
            except OSError:
                shutil.copy2(path, link)
    return target
