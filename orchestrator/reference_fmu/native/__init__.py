"""The native (C) flavour of Reference.fmu: its sources, listed here, and the hand-written C in ``c/``.

``c/ec_signal.c`` computes the reference kinds of `orchestrator.cosim.reference_formulas` operation by
operation, ``c/ec_number.c`` is our locale-independent number reader and writer, ``c/reference_model.c``
with ``c/ec_model_reference.h`` the model face the generic glue of `fmibuild.native` calls.
"""
from __future__ import annotations

from pathlib import Path

__all__ = ["C_DIR", "MODEL_HEADER", "MODEL_FILES", "reference_native_source"]

#: The hand-written C of the native Reference.fmu.
C_DIR = Path(__file__).resolve().parent / "c"
#: The model's ``ec_model.h`` (the glue includes it under that name).
MODEL_HEADER = "ec_model_reference.h"
#: Every other C file of the FMU, shipped under its own name.
MODEL_FILES = ("ec_number.c", "ec_number.h", "ec_signal.c", "ec_signal.h", "reference_model.c")


def reference_native_source(documentation_html: str, title: str):
    """The `fmibuild.native.NativeSource` of the native Reference.fmu."""
    from fmibuild.native import NativeSource

    files = {name: (C_DIR / name).read_bytes() for name in MODEL_FILES}
    files["ec_model.h"] = (C_DIR / MODEL_HEADER).read_bytes()
    return NativeSource(model_name="Reference", files=files, documentation_html=documentation_html, title=title)
