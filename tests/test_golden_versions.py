"""``python -m derive --check`` under another sympy (throwaway venv, needs PyPI once).

Opt-in: set ``DUALOPT_SYMPY_VERSIONS`` to a comma-separated list (e.g. ``1.13.3``); the
venvs go to ``DUALOPT_SYMPY_VENVS`` when set (reused across runs), else a temporary folder.
Skipped otherwise, since the default suite runs without network access.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import sympy

from derive import build
from derive.golden_versions import run_version

VERSIONS = [v for v in os.environ.get("DUALOPT_SYMPY_VERSIONS", "").split(",") if v]

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not VERSIONS, reason="set DUALOPT_SYMPY_VERSIONS=1.13.3 to run"),
]


@pytest.mark.parametrize("version", VERSIONS or ["-"])
def test_other_sympy_gives_no_value_change(version, tmp_path):
    venvs = Path(os.environ.get("DUALOPT_SYMPY_VENVS", tmp_path))
    rc, got, line = run_version(version, venvs, build.ROOT)
    assert got == version
    assert got != sympy.__version__ or version == sympy.__version__
    # 0: identical apart from the '# sympy X' lines; 3: other text, same values
    assert rc in (build.IDENTICAL, build.HARMLESS), line
    assert "VALUES CHANGED" not in line
