"""Thin pythonfmu slaves of the controller FMUs (shipped inside the FMUs by `fmibuild`).

Inside an archive each slave sits in the FMU's unique package next to ``fmi`` (fmibuild.runtime)
and ``model`` (controller_fmu.runtime), which it imports relatively; these modules are meant to be
imported there, not from the source tree.
"""
__all__: list[str] = []
