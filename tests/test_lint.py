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


def _mypy_ini_without_pins(mypy: dict) -> tuple[str, list[str]]:
    """pyproject's [tool.mypy] as a mypy.ini with the pinned (ignore_errors) overrides left out, and the pins."""
    def ini(value):
        return ",".join(map(str, value)) if isinstance(value, list) else str(value)

    lines = ["[mypy]"] + [f"{k} = {ini(v)}" for k, v in mypy.items() if k != "overrides"]
    pinned: list[str] = []
    for override in mypy.get("overrides", []):
        modules = override["module"] if isinstance(override["module"], list) else [override["module"]]
        if override.get("ignore_errors"):
            pinned += modules
            continue
        lines += [f"[mypy-{','.join(modules)}]"] + [f"{k} = {ini(v)}" for k, v in override.items() if k != "module"]
    return "\n".join(lines) + "\n", pinned


def test_mypy_pins_are_left_out_of_the_config():
    ini, pinned = _mypy_ini_without_pins({
        "files": ["dualopt"], "ignore_missing_imports": True,
        "overrides": [{"module": ["dualopt.a", "dualopt.b"], "disallow_untyped_defs": True},
                      {"module": "dualopt.c", "ignore_errors": True}]})
    assert pinned == ["dualopt.c"]
    assert ini.splitlines() == ["[mypy]", "files = dualopt", "ignore_missing_imports = True",
                                "[mypy-dualopt.a,dualopt.b]", "disallow_untyped_defs = True"]


def _mypy_cache() -> Path:
    """mypy's incremental cache, kept per user beside the engine's numba cache (a sibling of
    :func:`dualopt.engine_cache.cache_root`). A cold run analyses numpy's and scipy's stubs again (~35 s of CPU);
    mypy revalidates every cached module against its source's hash and the options, so a warm cache gives the
    same verdict."""
    from dualopt.engine_cache import cache_root

    return cache_root().parent / "mypy" / f"py{sys.version_info.major}.{sys.version_info.minor}"


@pytest.mark.slow
def test_mypy(tmp_path):
    """mypy on all of dualopt/ (excluding _generated): no error outside the pinned modules of pyproject.toml.

    One mypy run reports every module's errors; those of the pinned modules (``ignore_errors``) are
    counted and shown as a warning, the others fail the test -- the same verdict as a plain ``mypy``
    with pyproject's configuration.
    """
    pytest.importorskip("mypy")
    import tomllib
    import warnings

    config, pinned = _mypy_ini_without_pins(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mypy"])
    (tmp_path / "mypy.ini").write_text(config)
    proc = subprocess.run([sys.executable, "-m", "mypy", "--config-file", str(tmp_path / "mypy.ini"),
                           "--cache-dir", str(_mypy_cache()), "--no-error-summary"],
                          capture_output=True, text=True, cwd=ROOT)
    errors = [line for line in proc.stdout.splitlines() if ": error:" in line]
    assert proc.returncode in (0, 1) and (errors or proc.returncode == 0), proc.stdout[-4000:] + proc.stderr[-2000:]

    def module(line):
        return line.split(":")[0].removesuffix(".py").removesuffix("/__init__").replace("/", ".")

    reported = [e for e in errors if module(e) not in pinned]
    assert not reported, (f"{len(reported)} mypy errors (fix the annotations, or pin the module as [tool.mypy] "
                          f"in pyproject.toml describes):\n" + "\n".join(reported[:40]))
    left = {m: sum(module(e) == m for e in errors) for m in pinned}
    if pinned:
        warnings.warn(f"mypy: {sum(left.values())} errors left in the {len(pinned)} pinned modules "
                      f"({', '.join(f'{m} {n}' for m, n in left.items())})", stacklevel=1)
    clean = [m for m, n in left.items() if n == 0]
    if clean:
        warnings.warn(f"mypy: pinned modules without errors (unpin them in pyproject.toml): {', '.join(clean)}",
                      stacklevel=1)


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
