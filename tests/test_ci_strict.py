"""The CI=true rule of tests/conftest.py: a skip that hides a missing dependency or file fails.

Under ``CI=true`` a test skipped for a missing optional dependency (``importorskip``,
``skipif(find_spec(...) is None)``), a missing gcc or a missing thesis file must
fail; other skips stay skips; without ``CI`` nothing changes.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

sys.path.insert(0, str(ROOT / "tests"))
import conftest  # noqa: E402

SAMPLE = '''
import pytest

def test_missing_module():
    pytest.importorskip("no_such_module_for_ci_rule")

@pytest.mark.skipif(True, reason="gcc not found: the C99 output is not compiled")
def test_missing_gcc():
    pass

@pytest.mark.skipif(True, reason="thesis not found at ../shared/thesis.md (relative to the repo root)")
def test_missing_thesis():
    pass

def test_not_applicable():
    pytest.skip("lam is switched by the on-line test")
'''


@pytest.mark.parametrize("env, strict", [({"CI": "true"}, True), ({"CI": "1"}, True), ({"CI": "false"}, False),
                                         ({"CI": ""}, False), ({}, False)])
def test_strict_ci_reads_the_variable(env, strict):
    assert conftest.strict_ci(env) is strict


@pytest.mark.parametrize("reason, fails", [
    ("could not import 'numba': No module named 'numba'", True),
    ("numba not installed (optional extra dualopt[fast])", True),
    ("gcc not found: the C99 output is not compiled", True),
    ("thesis not found at ../shared/thesis.md", True),
    ("controller dual-horizon not available: No module named 'casadi'", True),
    ("lam is switched by the on-line test", False),
])
def test_which_skips_fail_under_ci(reason, fails):
    assert conftest.must_fail(reason, {"CI": "true"}) is fails
    assert conftest.must_fail(reason, {}) is False


def _run_sample(tmp_path, ci):
    (tmp_path / "test_sample.py").write_text(SAMPLE, encoding="utf-8")
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    if ci:
        env["CI"] = "true"
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "tests"), env.get("PYTHONPATH", "")])
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "conftest", "-p", "no:cacheprovider",
                           str(tmp_path / "test_sample.py")], cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=120)


def test_ci_turns_hidden_skips_into_failures(tmp_path):
    r = _run_sample(tmp_path, ci=True)
    assert r.returncode == 1, r.stdout + r.stderr
    # importorskip fails in the call phase (failed), skipif marks in setup (error): both fail the run
    assert "1 failed, 1 skipped, 2 errors" in r.stdout, r.stdout


def test_without_ci_they_stay_skips(tmp_path):
    r = _run_sample(tmp_path, ci=False)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "4 skipped" in r.stdout, r.stdout
