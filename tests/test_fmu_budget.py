"""A model description is parsed with an element budget (issue 20, item 4): a small archive whose
modelDescription.xml expands to millions of elements (60 M cost 5.6 GB parsed) is refused, naming the
FMU, by `run` and by `validate`, before any tree is built."""
from __future__ import annotations

import resource
import subprocess
import sys
from pathlib import Path

import pytest
from toy_fmus import isolated_fmu_cache, rewrite_archive

from fmibuild.archive import MAX_XML_ELEMENTS, inspect_fmu
from orchestrator.cosim.fmu_files import FmuFileError, read_fmu_info

ROOT = Path(__file__).resolve().parent.parent
_cache = pytest.fixture(scope="module", autouse=True)(isolated_fmu_cache)


@pytest.fixture(scope="module")
def bloated(tmp_path_factory) -> Path:
    """Saturation.fmu with 1.5 x MAX_XML_ELEMENTS empty elements in its VendorAnnotations (~9 MB of XML,
    a few KB zipped)."""
    source = ROOT / "fmus" / "Saturation.fmu"
    if not source.is_file():
        pytest.skip("no fmus/Saturation.fmu (run `eyecosim build`)")
    extra = b"<VendorAnnotations><Tool name='x'>" + b"<a/>" * (MAX_XML_ELEMENTS * 3 // 2) + b"</Tool></VendorAnnotations>"

    def edit(name, data):
        if name == "modelDescription.xml":
            head, sep, tail = data.partition(b"<ModelVariables")
            return name, head + extra + sep + tail
        return name, data

    out = tmp_path_factory.mktemp("bloated") / "Saturation.fmu"
    rewrite_archive(source, out, edit)
    assert out.stat().st_size < 200_000
    return out


def test_run_refuses_it_naming_the_fmu_and_the_budget(bloated):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(FmuFileError) as info:
        read_fmu_info(bloated)
    message = str(info.value)
    assert message.startswith(f"FMU '{bloated}': modelDescription.xml has more than {MAX_XML_ELEMENTS} XML elements")
    # the count stops at the budget: no tree of 3 M elements (~300 MB) was built
    grown_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before
    assert grown_kb < 150_000, f"peak grew by {grown_kb} kB"


def test_validate_prints_one_line(bloated):
    report = inspect_fmu(bloated)
    assert report.fatal and len(report.findings) == 1
    done = subprocess.run([sys.executable, "-m", "orchestrator", "validate", str(bloated)], capture_output=True,
                          text=True, timeout=120, cwd=ROOT)
    assert done.returncode == 1
    assert done.stdout.strip() == (f"{bloated}: modelDescription.xml has more than {MAX_XML_ELEMENTS} XML elements "
                                   "(the budget of a model description; refused before it is parsed into memory)")


def test_our_own_fmus_are_far_below_the_budget():
    import zipfile
    from xml.etree import ElementTree

    for fmu in sorted((ROOT / "fmus").glob("*.fmu")):
        with zipfile.ZipFile(fmu) as archive:
            count = sum(1 for _ in ElementTree.fromstring(archive.read("modelDescription.xml")).iter())
        assert count < MAX_XML_ELEMENTS / 1000, (fmu, count)
