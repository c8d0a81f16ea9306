"""The runtime controller of a spec: LTI channels for kind lti, PID channels for kind pid."""
from __future__ import annotations

from typing import Sequence

from .lti import LtiController
from .pid import PidController
from .spec import CHANNEL_NAMES, ControllerSpec, load_spec

__all__ = ["controller_from_spec", "load_controller"]


def controller_from_spec(spec: ControllerSpec) -> LtiController | PidController:
    """The step object of a validated spec (PID channels keep their integrator clamping)."""
    if spec.kind == "pid":
        return PidController.from_spec(spec)
    return LtiController.from_spec(spec)


def load_controller(path: str, h: float,
                    channel_names: Sequence[str] | None = CHANNEL_NAMES) -> LtiController | PidController:
    """Load and validate the spec at ``path`` and return its controller, discretized for step h."""
    controller = controller_from_spec(load_spec(path, channel_names=channel_names))
    controller.set_step(h)
    return controller
