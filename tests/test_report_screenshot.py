"""The report in a real browser (issue 17 item 6): headless Chromium renders index.html, and a blank
or title-less screenshot fails (scripts/report_screenshot.py)."""
import importlib.util
import shutil
from pathlib import Path

import pytest

from orchestrator.study.claims import Claim
from orchestrator.study.report import write_report

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "report_screenshot.py"


def _module():
    spec = importlib.util.spec_from_file_location("report_screenshot", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.skipif(shutil.which("chromium") is None, reason="no chromium on this machine")
def test_the_report_renders_in_headless_chromium(tmp_path):
    claims = [Claim("paper", "hinf_gamma", "H∞ optimal γ, channel φ (Sec. V)", "0.9987", "0.99868", "reproduced", "ok")]
    write_report(tmp_path, claims, [], revision="0123456789ab")
    module = _module()
    assert module.main([str(tmp_path)]) == 0
    assert module.check_screenshot(tmp_path / "screenshot.png") == []


def test_a_blank_screenshot_is_rejected(tmp_path):
    import numpy as np
    from matplotlib.image import imsave

    module = _module()
    blank = tmp_path / "blank.png"
    imsave(blank, np.ones((module.HEIGHT, module.WIDTH, 3)))
    problems = module.check_screenshot(blank)
    assert any("blank" in p for p in problems) and any("no dark pixels" in p for p in problems)
