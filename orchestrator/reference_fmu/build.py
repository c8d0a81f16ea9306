"""Build Reference.fmu from `slave.py` and `signals.py` with pythonfmu (cached by source hash).

The two runtime files are staged under unique module names (``eyecosim_reference_slave``,
``eyecosim_reference_signals``) so that the FMU never imports the host's copy, nor another FMU's.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from pathlib import Path

__all__ = ["ReferenceFmuBuildError", "build_reference_fmu", "REFERENCE_FMU_NAME"]

REFERENCE_FMU_NAME = "Reference.fmu"
_HERE = Path(__file__).resolve().parent
_SLAVE_MODULE = "eyecosim_reference_slave"
_SIGNALS_MODULE = "eyecosim_reference_signals"


class ReferenceFmuBuildError(RuntimeError):
    """pythonfmu could not build Reference.fmu; the message carries its output."""


def _sources_digest() -> str:
    digest = hashlib.sha256()
    for name in ("slave.py", "signals.py", "build.py"):
        digest.update((_HERE / name).read_bytes())
    return digest.hexdigest()[:16]


def build_reference_fmu(dest_dir: str | os.PathLike | None = None) -> Path:
    """Return the path of a Reference.fmu built from the current sources.

    Without ``dest_dir`` the FMU is cached in the system temp folder under the sources' hash, so
    repeated exports build it once.
    """
    from pythonfmu.builder import FmuBuilder

    if dest_dir is None:
        dest_dir = Path(tempfile.gettempdir()) / f"eyecosim-reference-fmu-{_sources_digest()}"
    dest_dir = Path(dest_dir)
    target = dest_dir / REFERENCE_FMU_NAME
    if target.is_file():
        return target
    dest_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="eyecosim_reference_") as staging:
        staging = Path(staging)
        script = staging / f"{_SLAVE_MODULE}.py"
        script.write_text((_HERE / "slave.py").read_text(encoding="utf-8"), encoding="utf-8")
        shutil.copyfile(_HERE / "signals.py", staging / f"{_SIGNALS_MODULE}.py")
        built_dir = staging / "out"
        try:
            built = FmuBuilder.build_FMU(script, dest=built_dir,
                                         project_files=[staging / f"{_SIGNALS_MODULE}.py"])
        except Exception as exc:  # pythonfmu raises bare exceptions of several kinds
            raise ReferenceFmuBuildError(f"building {REFERENCE_FMU_NAME} from {script} failed: {exc}") from exc
        temporary = dest_dir / f".{REFERENCE_FMU_NAME}.{os.getpid()}.tmp"
        shutil.copyfile(built, temporary)
        os.replace(temporary, target)
    return target
