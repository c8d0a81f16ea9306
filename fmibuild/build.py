"""`build_fmu`: a thin pythonfmu slave script + its runtime package -> one clean FMU archive.

What the archive looks like (``<pkg>`` = ``eyecosim_<ModelName>_<sha12>``, unique to the FMU and its
content, so FMUs sharing one interpreter never import each other's code nor the host's copy)::

    resources/<pkg>_slave.py     entry module named in slavemodule.txt (imports the slave class)
    resources/<pkg>/slave.py     the slave script; imports only ``.fmi`` and ``.model`` relatively
    resources/<pkg>/fmi/         fmibuild.runtime (slave base, units)
    resources/<pkg>/model/       the runtime package (e.g. plant_fmu model modules)
    resources/<file>             data files (controller spec, ...), read via ``self.resources``
    binaries/linux64/<ModelName>.so   pythonfmu's binary, patched to declare libpython as needed
    documentation/index.html

Steps: stage the package, run `pythonfmu.builder.FmuBuilder.build_FMU`, check the model name,
patch the binary, add the documentation, validate with FMPy and our rules, then write atomically.
"""
from __future__ import annotations

import hashlib
import html
import re
import shutil
import sys
import tempfile
import threading
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping
from xml.etree import ElementTree

from .errors import FmuBuildError
from .libpython import add_needed_libpython, libpython_soname

__all__ = ["FmuSource", "build_fmu", "unique_package_name", "RUNTIME_DIR"]

RUNTIME_DIR = Path(__file__).resolve().parent / "runtime"
_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class FmuSource:
    """Everything one FMU is built from.

    ``model_files`` are glob patterns relative to ``model_package`` selecting what is shipped (the
    runtime modules only, never design code); ``slave_modules`` are helper modules of the slave
    script shipped next to it (imported as ``.name``); ``resource_files`` maps a file name in ``resources/``
    to its bytes; ``documentation_html`` is the body of ``documentation/index.html``.
    """

    model_name: str
    slave_script: Path
    slave_class: str
    model_package: Path
    model_files: tuple[str, ...] = ("*.py",)
    slave_modules: tuple[Path, ...] = ()
    resource_files: Mapping[str, bytes] = field(default_factory=dict)
    documentation_html: str = ""
    title: str = ""


def _selected_model_files(source: FmuSource) -> list[Path]:
    package = Path(source.model_package)
    if not package.is_dir():
        raise FmuBuildError(
            f"FMU '{source.model_name}': model package {package} is not a directory")
    files: set[Path] = set()
    for pattern in source.model_files:
        matched = [p for p in package.glob(pattern) if p.is_file() and "__pycache__" not in p.parts]
        if not matched:
            raise FmuBuildError(
                f"FMU '{source.model_name}': pattern {pattern!r} matches no file in {package}")
        files.update(matched)
    return sorted(files)


def _runtime_files() -> list[Path]:
    return sorted(p for p in RUNTIME_DIR.glob("*.py"))


def unique_package_name(source: FmuSource) -> str:
    """``eyecosim_<ModelName>_<sha12>``: the SHA-256 of the model name, the Python minor version
    and every shipped code and data file, so a changed build never shares a module name."""
    digest = hashlib.sha256()

    def feed(label: str, data: bytes) -> None:
        digest.update(label.encode() + b"\0" + len(data).to_bytes(8, "little") + data)

    feed("model", source.model_name.encode())
    feed("python", f"{sys.version_info.major}.{sys.version_info.minor}".encode())
    feed("slave", Path(source.slave_script).read_bytes())
    feed("class", source.slave_class.encode())
    for path in source.slave_modules:
        feed("slave/" + Path(path).name, Path(path).read_bytes())
    for path in _runtime_files():
        feed("fmi/" + path.name, path.read_bytes())
    package = Path(source.model_package)
    for path in _selected_model_files(source):
        feed("model/" + path.relative_to(package).as_posix(), path.read_bytes())
    for name in sorted(source.resource_files):
        feed("resource/" + name, bytes(source.resource_files[name]))
    return f"eyecosim_{source.model_name}_{digest.hexdigest()[:12]}"


def _check_source(source: FmuSource) -> None:
    name = source.model_name
    if not _IDENTIFIER.match(name or ""):
        raise FmuBuildError(f"FMU model name {name!r} is not a valid identifier")
    if not Path(source.slave_script).is_file():
        raise FmuBuildError(f"FMU '{name}': slave script {source.slave_script} does not exist")
    for path in source.slave_modules:
        path = Path(path)
        if not path.is_file() or path.suffix != ".py" or path.stem in ("slave", "fmi", "model"):
            raise FmuBuildError(f"FMU '{name}': slave module {path} must be an existing .py file "
                                f"not named slave/fmi/model")
    if not _IDENTIFIER.match(source.slave_class or ""):
        raise FmuBuildError(f"FMU '{name}': slave class {source.slave_class!r} is not an identifier")
    for resource in source.resource_files:
        if "/" in resource or "\\" in resource or resource.endswith(".py") or resource in (
                "slavemodule.txt", "pythonfmu"):
            raise FmuBuildError(
                f"FMU '{name}': resource file name {resource!r} must be a plain non-Python file name")


# pythonfmu 0.7.0 finds the slave class by re-executing this module's source in the module's own
# dict and then Py_DECREFs that dict (a borrowed reference from PyModule_GetDict) at every
# fmi2Instantiate; after the first instance the dict is freed and the next instantiation fails
# ("module has no attribute ...") or crashes. Each execution therefore adds one reference to the dict
# that nothing owns (Py_IncRef), which balances the stolen one exactly. Where ctypes cannot be
# imported (a C host, which loads libpython privately so extension modules do not load) the
# reference is parked in the dict itself instead, which is exact while the process runs; any
# exception here would crash pythonfmu, hence the broad fallback.
_ENTRY_TEMPLATE = '''"""Entry module of FMU {model} (named in resources/slavemodule.txt)."""
from {package}.slave import {cls}


def _balance_pythonfmu_dict_reference(namespace):
    try:
        import ctypes

        ctypes.pythonapi.Py_IncRef(ctypes.py_object(namespace))
    except Exception:
        namespace.setdefault("_pythonfmu_dict_references", []).append(namespace)


_balance_pythonfmu_dict_reference(globals())

__all__ = ["{cls}"]
'''


def _stage(source: FmuSource, package: str, stage: Path) -> Path:
    """Write the staged package and entry module; returns the entry module's path."""
    root = stage / package
    (root / "fmi").mkdir(parents=True)
    (root / "__init__.py").write_text(
        f'"""FMU {source.model_name}: slave, runtime model and FMU support, shipped under a unique '
        f'name."""\n__all__: list[str] = []\n')
    for path in _runtime_files():
        shutil.copy2(path, root / "fmi" / path.name)
    package_dir = Path(source.model_package)
    model_root = root / "model"
    model_root.mkdir()
    for path in _selected_model_files(source):
        target = model_root / path.relative_to(package_dir)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(path, target)
    for directory in [model_root, *[p for p in model_root.rglob("*") if p.is_dir()]]:
        init = directory / "__init__.py"
        if not init.exists():
            init.write_text('"""Runtime model package shipped in the FMU."""\n')
    shutil.copy2(source.slave_script, root / "slave.py")
    for path in source.slave_modules:
        shutil.copy2(path, root / Path(path).name)
    entry = stage / f"{package}_slave.py"
    entry.write_text(_ENTRY_TEMPLATE.format(model=source.model_name, package=package,
                                            cls=source.slave_class))
    resources = stage / "resource_files"
    resources.mkdir()
    for name, data in source.resource_files.items():
        (resources / name).write_bytes(bytes(data))
    return entry


#: pythonfmu's build imports the staged slave through sys.path, and `_forget_modules` rewrites sys.path:
#: two builds in threads (reproduce builds the controller FMUs two at a time) would drop each other's
#: path ("No module named 'eyecosim_MuPaper_...'"), so that part runs under this lock.
_PYTHONFMU_LOCK = threading.Lock()


def _forget_modules(package: str, stage: Path) -> None:
    """Drop the staged modules and paths so a later load imports the archive's own copy."""
    for module in list(sys.modules):
        if module == package or module.startswith(package + ".") or module == package + "_slave":
            del sys.modules[module]
    staged = {str(stage), str(stage.resolve())}
    sys.path[:] = [p for p in sys.path if p not in staged]


def _documentation(source: FmuSource, package: str) -> str:
    major, minor = sys.version_info[:2]
    title = html.escape(source.title or source.model_name)
    return (
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\">"
        f"<title>{title}</title></head><body>\n<h1>{title}</h1>\n"
        f"{source.documentation_html}\n"
        "<h2>Requirements</h2>\n"
        f"<p>This FMU embeds CPython through pythonfmu and needs <b>Python {major}.{minor}</b>: its "
        f"Linux binary declares <code>{html.escape(libpython_soname())}</code> as a needed library, "
        "so a host without Python (a C/C++ master) loads the system's libpython of that minor "
        "version. The shipped code uses the Python standard library only; no virtual environment "
        "is needed.</p>\n"
        f"<p>Runtime package: <code>{package}</code> (unique to this build, so several FMUs can "
        "share one interpreter).</p>\n</body></html>\n")


def _model_name_of(xml_bytes: bytes) -> tuple[str, str]:
    root = ElementTree.fromstring(xml_bytes)
    cosim = root.find("CoSimulation")
    return root.get("modelName", ""), (cosim.get("modelIdentifier", "") if cosim is not None else "")


def _postprocess(source: FmuSource, package: str, built: Path, target_tmp: Path,
                 work: Path) -> None:
    name = source.model_name
    with zipfile.ZipFile(built) as zin:
        model_name, identifier = _model_name_of(zin.read("modelDescription.xml"))
        if model_name != name or identifier != name:
            raise FmuBuildError(
                f"FMU '{name}': the slave class {source.slave_class} reports modelName "
                f"{model_name!r} / modelIdentifier {identifier!r}; expected {name!r}")
        binary = f"binaries/linux64/{name}.so"
        if binary not in zin.namelist():
            raise FmuBuildError(f"FMU '{name}': pythonfmu wrote no {binary}")
        patched = work / f"{name}.so"
        patched.write_bytes(zin.read(binary))
        add_needed_libpython(patched, name)
        with zipfile.ZipFile(target_tmp, "w", zipfile.ZIP_DEFLATED) as zout:
            for info in zin.infolist():
                if info.filename.endswith("/") or info.filename.startswith("documentation/"):
                    continue
                data = patched.read_bytes() if info.filename == binary else zin.read(info)
                zout.writestr(info.filename, data)
            zout.writestr("documentation/index.html", _documentation(source, package))


def build_fmu(source: FmuSource, out_dir: Path | str) -> Path:
    """Build ``<out_dir>/<model_name>.fmu`` from `source` and return its path.

    The archive is validated (FMPy's `validate_fmu` and `fmibuild.checks`) before it replaces any
    previous file; on any error nothing is written and `FmuBuildError` names the FMU.
    """
    from pythonfmu.builder import FmuBuilder

    from .checks import check_fmu

    _check_source(source)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    package = unique_package_name(source)
    final = out_dir / f"{source.model_name}.fmu"
    with tempfile.TemporaryDirectory(prefix=f"fmibuild_{source.model_name}_") as tmp:
        work = Path(tmp)
        stage = work / "stage"
        stage.mkdir()
        entry = _stage(source, package, stage)
        project_files = [stage / package,
                         *sorted((stage / "resource_files").iterdir())]
        built = work / "pythonfmu" / f"{source.model_name}.fmu"
        built.parent.mkdir()
        with _PYTHONFMU_LOCK:  # it edits sys.path and sys.modules: one build at a time per process
            dont_write = sys.dont_write_bytecode
            sys.dont_write_bytecode = True
            try:
                FmuBuilder.build_FMU(entry, dest=built, project_files=project_files)
            except FmuBuildError:
                raise
            except Exception as exc:  # pythonfmu raises bare exceptions; name the FMU at fault
                raise FmuBuildError(
                    f"FMU '{source.model_name}': pythonfmu build failed: "
                    f"{type(exc).__name__}: {exc}") from exc
            finally:
                sys.dont_write_bytecode = dont_write
                _forget_modules(package, stage)
        from .atomic import atomic_path

        with atomic_path(final, suffix=".fmu.tmp") as target_tmp:  # the user's umask, not 0600
            _postprocess(source, package, built, target_tmp, work)
            problems = check_fmu(target_tmp)
            if problems:
                raise FmuBuildError(
                    f"FMU '{source.model_name}': the built archive has problems:\n  "
                    + "\n  ".join(problems))
    return final
