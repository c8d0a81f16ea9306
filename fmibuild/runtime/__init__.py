"""FMU-side support shipped inside every eyecosim FMU (standard library + pythonfmu only).

`fmibuild.build` copies this package into each archive as ``<unique package>/fmi`` so that a slave
script imports it relatively (``from .fmi.slave_base import EyecosimSlave``) and never reaches the
host's copy.
"""
__all__: list[str] = []
