"""The paper-preset design pipeline, run at most once per test session (shared by the design tests).

Synthesis is the expensive part of the design tests, so every test file that needs designed
controllers asks `paper_design()`; the first call runs `design_preset("paper")` into a temporary
folder and every later call returns the same result.
"""
from __future__ import annotations

import atexit
import functools
import shutil
import tempfile
from pathlib import Path

import control
import numpy as np

__all__ = ["PaperDesign", "paper_design", "uncertainty_set_members"]


class PaperDesign:
    """The summary, the output folder and the problem of one paper-preset run."""

    def __init__(self, out_root: Path):
        from controller_fmu.design import write_design
        from orchestrator.study.presets import run_design

        self.out_root = out_root
        self.result = run_design("paper")  # what design_preset("paper", out_root) does, kept in memory
        self.summary = write_design(self.result, out_root)
        self.folder = out_root / "paper"
        self.problem = self.result.problem


@functools.lru_cache(maxsize=1)
def paper_design() -> PaperDesign:
    root = Path(tempfile.mkdtemp(prefix="eyecosim-design-test-"))
    atexit.register(shutil.rmtree, root, ignore_errors=True)
    return PaperDesign(root)


def uncertainty_set_members(G, W) -> list:
    """Real-rational members G (1 + delta W) of the multiplicative set of Eq. 4, |delta| <= 1.

    Robust performance mu < 1 implies robust stability for every member (small-gain theorem), so
    a controller with RP mu < 1 must stabilize all of them.
    """
    return [control.minreal(G * (1 + delta * W), verbose=False) for delta in np.linspace(-0.99, 0.99, 7)]
