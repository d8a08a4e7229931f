"""Every module of dualopt and derive imports alone, in a fresh interpreter (no import circles).

An import circle shows only when the module at its far end is imported first
(``python -c "import dualopt.weights"`` failed this way), so each module is
imported in its own interpreter.
"""

from __future__ import annotations

import os
import pkgutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _modules(package: str) -> list[str]:
    pkg = __import__(package)
    names = [package]
    for info in pkgutil.walk_packages(pkg.__path__, prefix=package + "."):
        if not info.name.endswith(".__main__"):  # entry points run when imported, by design
            names.append(info.name)
    return sorted(names)


MODULES = _modules("dualopt") + _modules("derive")


def _import_alone(name: str) -> tuple[str, int, str]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.run([sys.executable, "-c", f"import {name}"], capture_output=True, text=True, env=env,
                          cwd=str(ROOT), timeout=120)
    return name, proc.returncode, proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else ""


def test_module_list_is_complete():
    assert {"dualopt.weights", "dualopt.simulate", "dualopt.compiled", "dualopt.controllers.dual_pp",
            "dualopt.decision", "derive.codegen"} <= set(MODULES)


def test_every_module_imports_alone():
    with ThreadPoolExecutor(max_workers=4) as pool:
        results = list(pool.map(_import_alone, MODULES))
    failed = [f"{name}: {err}" for name, rc, err in results if rc != 0]
    if failed:
        pytest.fail("modules that do not import alone:\n" + "\n".join(failed))
