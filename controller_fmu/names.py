"""The design presets and the controllers each preset ships, by name (standard library only: code that
needs the names, e.g. `eyecosim build` or a scenario's FMU list, need not import the design modules,
which load numpy, scipy and python-control)."""
from __future__ import annotations

__all__ = ["PRESETS", "CONTROLLER_NAMES"]

#: `paper`: the paper's printed models (Eq. 3, 6); `identified`: ours, identified on the robot FMU.
PRESETS: tuple[str, ...] = ("paper", "identified")
#: The controller specs (designs/<preset>/<Name>.json) and controller FMUs of a preset.
CONTROLLER_NAMES: tuple[str, ...] = ("Hinf", "MuFull", "MuReduced", "MuPaper", "PID")
