"""Session fixtures shared by several test files."""
from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def both_flavours(tmp_path_factory):
    """Both flavours of our FMUs (`native_fmus.build_both`), built once per session; skipped
    without a C compiler (the native flavour cannot be built then)."""
    from native_fmus import build_both

    from fmibuild.native import c_compiler

    if c_compiler() is None:
        pytest.skip("no C compiler: the native flavour is not built")
    return build_both(tmp_path_factory.mktemp("both_flavours"))
