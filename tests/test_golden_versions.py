"""``python -m derive --check`` under another sympy (throwaway venv, needs PyPI once).

The versions are ``DUALOPT_SYMPY_VERSIONS`` (a comma-separated list, e.g. ``1.13.3``) when set;
under ``CI=true`` (``.ci/run``) they default to ``derive.golden_versions.DEFAULT_VERSIONS``, so CI
runs the two-version check on every landing (issue 20, item 2). The venvs go to
``DUALOPT_SYMPY_VENVS`` when set (reused across runs), else a temporary folder. A local run
without the variable skips it (it downloads sympy). When no package index can be reached to make
the venv, the test is skipped with that reason rather than failed: the check did not run.
"""

from __future__ import annotations

import os
from pathlib import Path

import subprocess

import pytest
import sympy

from derive import build
from conftest import strict_ci  # tests/ is on sys.path under pytest: CI's one reading of CI=true
from derive.golden_versions import DEFAULT_VERSIONS, run_version

VERSIONS = ([v for v in os.environ.get("DUALOPT_SYMPY_VERSIONS", "").split(",") if v]
            or (list(DEFAULT_VERSIONS) if strict_ci() else []))

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not VERSIONS, reason="set DUALOPT_SYMPY_VERSIONS=1.13.3 (or CI=true) to run"),
]


@pytest.mark.parametrize("version", VERSIONS or ["-"])
def test_other_sympy_gives_no_value_change(version, tmp_path):
    venvs = Path(os.environ.get("DUALOPT_SYMPY_VENVS", tmp_path))
    try:
        rc, got, line = run_version(version, venvs, build.ROOT)
    except subprocess.CalledProcessError as exc:  # making the venv or pip's install of sympy failed
        pytest.skip(f"the throwaway venv for sympy=={version} could not be made (pip exit {exc.returncode}; "
                    f"is a package index reachable?)")
    assert got == version
    assert got != sympy.__version__ or version == sympy.__version__
    # 0: identical apart from the '# sympy X' lines; 3: other text, same values
    assert rc in (build.IDENTICAL, build.HARMLESS), line
    assert "VALUES CHANGED" not in line
