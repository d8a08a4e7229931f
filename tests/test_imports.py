"""Every module of dualopt and derive imports alone, in a fresh interpreter (no import circles).

An import circle shows only when the module at its far end is imported first
(``python -c "import dualopt.weights"`` failed this way), so each module is
imported in its own process, with no module of dualopt or derive loaded before it.

Starting ~90 interpreters that each import numpy, scipy, sympy and numba again cost
~60 s of CPU, so one fresh interpreter imports those third-party packages once and then
forks a child per module: each child starts with no dualopt or derive module loaded (the
parent checks that before every fork), which is all an import circle of ours depends on.
"""

from __future__ import annotations

import json
import os
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

#: third-party packages the parent imports once before forking (the costly ones; a missing one is skipped)
SHARED = ("numpy", "scipy", "scipy.linalg", "scipy.optimize", "scipy.stats", "sympy", "numba", "matplotlib",
          "casadi", "pandas")

# The parent: import SHARED, then per module fork a child that imports it and sends back "" or the error.
_FORKER = r"""
import importlib, json, os, sys
for dep in SHARED:
    try:
        importlib.import_module(dep)
    except ImportError:
        pass

def ours(name):
    return name.split(".")[0] in ("dualopt", "derive")

loaded = sorted(m for m in sys.modules if ours(m))
if loaded:
    sys.exit("loaded before forking: " + ", ".join(loaded))
for name in json.loads(sys.stdin.read()):
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(r)
        try:
            importlib.import_module(name)
            msg = ""
        except BaseException as exc:  # report every failure, SystemExit included
            msg = f"{type(exc).__name__}: {exc}"
        os.write(w, msg.encode())
        os._exit(0)
    os.close(w)
    with os.fdopen(r, "rb") as f:
        msg = f.read().decode()
    _, status = os.waitpid(pid, 0)
    if status and not msg:
        msg = f"child ended with wait status {status}"
    print(json.dumps([name, msg]), flush=True)
"""


def _modules(package: str) -> list[str]:
    pkg = __import__(package)
    names = [package]
    for info in pkgutil.walk_packages(pkg.__path__, prefix=package + "."):
        if not info.name.endswith(".__main__"):  # entry points run when imported, by design
            names.append(info.name)
    return sorted(names)


MODULES = _modules("dualopt") + _modules("derive")


def _import_each_alone(names: list[str], shared: tuple[str, ...] = SHARED) -> dict[str, str]:
    """``{module: ""}`` where it imported alone, else ``{module: the error}``."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    code = f"SHARED = {shared!r}\n{_FORKER}"
    proc = subprocess.run([sys.executable, "-c", code], input=json.dumps(names), capture_output=True,
                          text=True, env=env, cwd=str(ROOT), timeout=300)
    assert proc.returncode == 0, proc.stderr[-4000:]
    results = dict(json.loads(line) for line in proc.stdout.splitlines() if line.startswith("["))
    assert sorted(results) == sorted(names), proc.stdout[-2000:] + proc.stderr[-2000:]
    return results


def test_module_list_is_complete():
    assert {"dualopt.weights", "dualopt.simulate", "dualopt.compiled", "dualopt.controllers.dual_pp",
            "dualopt.decision", "derive.codegen"} <= set(MODULES)


def test_a_module_in_an_import_circle_is_reported(tmp_path, monkeypatch):
    """The check sees a circle: two modules that import a name from each other at import time."""
    pkg = tmp_path / "circlepkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from circlepkg.b import g\n\ndef f():\n    return 1\n")
    (pkg / "b.py").write_text("from circlepkg.a import f\n\ndef g():\n    return 2\n")
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]))
    got = _import_each_alone(["circlepkg.a", "circlepkg", "json"], shared=("json",))
    assert got["circlepkg"] == "" and got["json"] == ""
    assert got["circlepkg.a"].startswith("ImportError") and "circular import" in got["circlepkg.a"]


def test_every_module_imports_alone():
    failed = [f"{name}: {err}" for name, err in _import_each_alone(MODULES).items() if err]
    if failed:
        pytest.fail("modules that do not import alone:\n" + "\n".join(failed))
