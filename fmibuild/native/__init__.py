"""The native (C) flavour of the eyecosim FMUs: generic FMI 2.0 glue + generated tables + model C.

`build_native_fmu` takes a model's C sources and the pythonfmu flavour's archive (for its model
description: one source of truth for the variables) and writes a native FMU that needs only libc
and libm. See `fmibuild.native.build` for the archive layout and docs/interop.md for hosts.
"""
from .build import (
                    ALLOWED_LIBRARIES,
                    GLUE_C_FILES,
                    NativeSource,
                    build_native_fmu,
                    c_compiler,
                    compile_flags,
                    fmi_headers,
                    glue_files,
                    native_problems,
)
from .guid import description_guid
from .variables import NativeVariable, c_double, c_string, read_variables, variables_header

__all__ = ["ALLOWED_LIBRARIES", "GLUE_C_FILES", "description_guid", "NativeSource", "build_native_fmu", "c_compiler", "compile_flags",
           "fmi_headers", "glue_files", "native_problems", "NativeVariable", "c_double", "c_string",
           "read_variables", "variables_header"]
