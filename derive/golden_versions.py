"""Run ``python -m derive --check`` under other sympy versions, each in a throwaway venv.

    python -m derive.golden_versions [--sympy 1.13.3 ...] [--venvs DIR] [--root ROOT]

For each version it creates a virtual environment (``DIR/sympy-<version>``, reused when
present), installs ``sympy==<version>`` and numpy with pip (network access to PyPI, or a
configured index, is needed once), and runs the semantic check of this checkout with that
interpreter (``PYTHONPATH`` = the checkout, so only sympy and its mpmath differ).  It
prints one line per version with the outcome and exits 0 when no version reports a
changed value (outcome 0, identical apart from version lines, or 3, harmless), 1
otherwise, 2 when a venv cannot be made.  tests/test_golden_versions.py runs it when
``DUALOPT_SYMPY_VERSIONS`` is set (e.g. ``DUALOPT_SYMPY_VERSIONS=1.13.3``); CI can run the
module itself.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

__all__ = ["run_version", "main", "OUTCOMES"]

#: ``python -m derive --check`` exit status -> outcome name.
OUTCOMES = {0: "identical", 3: "harmless", 1: "value changed", 2: "bad input"}
DEFAULT_VERSIONS = ("1.13.3",)


def _venv(dir_: Path, version: str) -> Path:
    env = dir_ / f"sympy-{version}"
    py = env / ("Scripts" if os.name == "nt" else "bin") / "python"
    if not py.exists():
        subprocess.run([sys.executable, "-m", "venv", str(env)], check=True)
        subprocess.run([str(py), "-m", "pip", "install", "-q", f"sympy=={version}", "numpy"],
                       check=True)
    return py


def run_version(version: str, venvs: Path, root: Path) -> tuple[int, str, str]:
    """``(exit status, sympy version reported, summary line)`` of the check under ``version``."""
    py = _venv(venvs, version)
    env = dict(os.environ, PYTHONPATH=str(root))
    got = subprocess.run([str(py), "-c", "import sympy; print(sympy.__version__)"],
                         capture_output=True, text=True, env=env, check=True).stdout.strip()
    r = subprocess.run([str(py), "-m", "derive", "--check", "--root", str(root)], cwd=root,
                       capture_output=True, text=True, env=env, timeout=600)
    lines = [ln for ln in (r.stdout + r.stderr).splitlines() if ln.startswith("derive --check:")]
    return r.returncode, got, lines[-1] if lines else (r.stderr.strip().splitlines() or [""])[-1]


def main(argv: list[str] | None = None) -> int:
    from .build import ROOT

    p = argparse.ArgumentParser(prog="python -m derive.golden_versions", description=__doc__.split("\n")[0])
    p.add_argument("--sympy", action="append", default=None, metavar="VERSION")
    p.add_argument("--venvs", type=Path, default=None, help="folder for the venvs (default: a temporary one)")
    p.add_argument("--root", type=Path, default=ROOT)
    args = p.parse_args(argv)
    versions = args.sympy or list(DEFAULT_VERSIONS)
    with tempfile.TemporaryDirectory(prefix="derive-sympy-") as tmp:
        venvs = args.venvs or Path(tmp)
        worst = 0
        for v in versions:
            try:
                rc, got, line = run_version(v, venvs, args.root.resolve())
            except (subprocess.CalledProcessError, OSError) as exc:
                print(f"sympy {v}: cannot make the venv: {exc}", file=sys.stderr)
                return 2
            print(f"sympy {got}: exit {rc} ({OUTCOMES.get(rc, '?')}): {line}")
            if rc not in (0, 3):
                worst = 1
    return worst


if __name__ == "__main__":
    sys.exit(main())
