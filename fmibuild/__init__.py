"""Build tooling shared by all eyecosim FMUs (build time only).

`build_fmu` turns a thin pythonfmu slave script and its runtime package into a clean FMU: unique
runtime module names, a complete model description (written by `fmibuild.runtime.slave_base`),
documentation, a binary that declares libpython, FMPy validation and an atomic write.
"""
from .build import FmuSource, build_fmu, unique_package_name
from .checks import check_fmu, our_rules
from .errors import FmuBuildError

__all__ = ["FmuSource", "build_fmu", "unique_package_name", "check_fmu", "our_rules",
           "FmuBuildError"]
