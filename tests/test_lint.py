"""ruff and mypy pass on the tree (their configuration is in pyproject.toml)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def test_ruff():
    pytest.importorskip("ruff")
    ruff = shutil.which("ruff") or str(Path(sys.executable).with_name("ruff"))
    proc = subprocess.run([ruff, "check", "--no-cache", "."], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout[-4000:]


@pytest.mark.slow
def test_mypy(tmp_path):
    pytest.importorskip("mypy")
    proc = subprocess.run([sys.executable, "-m", "mypy", "--cache-dir", str(tmp_path / "cache")],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout[-4000:]


def test_project_files_agree_on_the_version():
    import tomllib

    import dualopt

    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert dualopt.__version__ == version
    cff = (ROOT / "CITATION.cff").read_text()
    assert f"\nversion: {version}\n" in cff and "title: \"A Dual Adaptive Control for Linear Systems\"" in cff
    yaml = pytest.importorskip("yaml")
    doc = yaml.safe_load(cff)
    assert doc["cff-version"] == "1.2.0" and doc["references"][0]["year"] == 1989
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    assert (ROOT / "dualopt" / "py.typed").exists()
