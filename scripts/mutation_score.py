"""Mutation score per module with mutmut, one module at a time, each with a narrow test selection.

Usage (from the repository root; see docs in README "Mutation testing")::

    nice -n 10 python scripts/mutation_score.py weights references          # run and print the scores
    python scripts/mutation_score.py --list                                 # modules and their tests
    python scripts/mutation_score.py weights --survivors                    # also list surviving mutants
    python scripts/mutation_score.py weights --json out.json                # scores as JSON (written atomically)

For every module named, the script copies ``dualopt/``, ``derive/``, ``tests/`` and
``pyproject.toml`` into a scratch directory, narrows ``[tool.mutmut]`` there to
that module (``only_mutate``) and to the module's tests (:data:`MODULES`), runs
``mutmut run`` (one worker by default: the machine is shared) and reads mutmut's
per-file results.  The repository itself is never modified.

The score is ``killed / (killed + survived + no tests + timeout + suspicious)``:
a mutant that no selected test runs counts as a survivor, not as excluded.
Mutants listed in ``scripts/mutation_exclusions.toml`` (equivalent mutants, each
with its reason) are left out of the denominator and counted separately.
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import os
import shutil
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXCLUSIONS = ROOT / "scripts" / "mutation_exclusions.toml"

#: module (under dualopt/) -> the tests that exercise it (narrow on purpose: the machine is shared)
MODULES: dict[str, list[str]] = {
    "weights": ["tests/test_mutation_weights.py"],
    "references": ["tests/test_mutation_references.py"],
    "estimators": ["tests/test_mutation_estimators.py"],
    "plants": ["tests/test_mutation_plants.py", "tests/test_plants.py", "tests/test_any_plant.py"],
    "error_free": ["tests/test_error_free.py"],
    "crosscheck": ["tests/test_mutation_crosscheck.py", "tests/test_mutation_crosscheck_table.py"],
    "experiments/base": ["tests/test_mutation_verdicts.py"],
    "objectives": ["tests/test_mutation_objectives.py"],
    "decision": ["tests/test_mutation_decision.py"],
    "laws": ["tests/test_mutation_laws.py"],
    "problem": ["tests/test_mutation_problem.py"],
    "solver": ["tests/test_solver.py", "tests/test_mutation_decision.py", "tests/test_mutation_problem.py"],
}

#: modules scored on part of their functions only (fnmatch patterns on the mutant's function):
#: for experiments/base, the verdict code (checks, their fold, the measured helpers), not the
#: report writing and plotting that share the file
FUNCTIONS: dict[str, list[str]] = {
    "experiments/base": ["x_compare", "x_relative_margin", "xǁVerdictǁ*", "xǁCheckǁto_dict", "x_tracking_sse",
                         "x_max_abs_error", "x_param_error", "x_mean_param_error", "x_param_error_at",
                         "x_first_k_below"],
    # the cross-check's own logic: the wrapper that collects each step's problem and the agreement table
    "crosscheck": ["xǁCrossCheckControllerǁ*", "x_summarise"],
}

#: mutmut exit codes (mutmut.stats.status_by_exit_code), grouped for the score
KILLED = {1, 3, 37}
SURVIVED = {0}
NO_TESTS = {5, 33}
TIMEOUT = {36, -24, 24, 152, 255}
NOT_CHECKED = {None, 2, 34}


def exclusions() -> dict[str, str]:
    """Equivalent mutants ``{mutant name: reason}``."""
    if not EXCLUSIONS.exists():
        return {}
    with open(EXCLUSIONS, "rb") as f:
        return dict(tomllib.load(f).get("equivalent", {}))


def _scratch_pyproject(module: str, tests: list[str]) -> str:
    with open(ROOT / "pyproject.toml", "rb") as f:
        data = tomllib.load(f)
    base = data.get("tool", {}).get("mutmut", {})
    cfg = {
        "source_paths": ["dualopt"],
        "only_mutate": [f"dualopt/{module}.py"],
        "also_copy": ["derive"],
        "pytest_add_cli_args": base.get("pytest_add_cli_args", ["-q", "-p", "no:cacheprovider"]),
        "pytest_add_cli_args_test_selection": tests,
        "use_git_change_detection": False,
    }
    lines = [
        "[tool.pytest.ini_options]",
        'testpaths = ["tests"]',
        'markers = ["slow: long-running tests"]',
        "",
        "[tool.mutmut]",
    ]
    lines += [f"{k} = {json.dumps(v)}" for k, v in cfg.items()]
    return "\n".join(lines) + "\n"


def run_module(module: str, tests: list[str], workers: int, keep: Path | None) -> dict:
    """Run mutmut on ``dualopt/<module>.py`` with ``tests``; return its counts."""
    scratch = Path(tempfile.mkdtemp(prefix=f"mutmut-{module.replace('/', '-')}-")) if keep is None else keep
    try:
        for d in ("dualopt", "derive", "tests"):
            shutil.copytree(ROOT / d, scratch / d, dirs_exist_ok=True,
                            ignore=shutil.ignore_patterns("__pycache__", "*.so", "mutants"))
        (scratch / "pyproject.toml").write_text(_scratch_pyproject(module, tests), encoding="utf-8")
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "CI")}
        mutmut = Path(sys.executable).with_name("mutmut")
        cmd = [str(mutmut), "run", "--max-children", str(workers)]
        if module in FUNCTIONS:  # run only the mutants of the listed functions
            dotted = "dualopt." + module.replace("/", ".")
            cmd += [f"{dotted}.{pat}__mutmut_*" for pat in FUNCTIONS[module]]
        proc = subprocess.run(cmd, cwd=scratch, env=env, capture_output=True, text=True)
        meta = scratch / "mutants" / "dualopt" / f"{module}.py.meta"
        if not meta.exists():
            return {"module": module, "error": (proc.stdout + proc.stderr)[-2000:]}
        codes = json.loads(meta.read_text(encoding="utf-8")).get("exit_code_by_key", {})
        if module in FUNCTIONS:
            codes = {k: v for k, v in codes.items()
                     if any(fnmatch.fnmatchcase(_function(k), pat) for pat in FUNCTIONS[module])}
        return {"module": module, "tests": tests, **count(codes)}
    finally:
        if keep is None:
            shutil.rmtree(scratch, ignore_errors=True)


def _function(mutant: str) -> str:
    """``dualopt.m.x_f__mutmut_3`` -> ``x_f`` (the mangled function the mutant belongs to)."""
    return mutant.rsplit(".", 1)[-1].rsplit("__mutmut_", 1)[0]


def count(codes: dict) -> dict:
    """Counts and score from mutmut's ``{mutant: exit code}``, leaving out the listed equivalents."""
    excl = exclusions()
    groups = {"killed": KILLED, "survived": SURVIVED, "no_tests": NO_TESTS, "timeout": TIMEOUT,
              "not_checked": NOT_CHECKED}
    out = {g: 0 for g in groups} | {"suspicious": 0, "equivalent": 0}
    survivors = []
    for name, code in sorted(codes.items()):
        if name in excl:
            out["equivalent"] += 1
            continue
        for g, members in groups.items():
            if code in members:
                out[g] += 1
                break
        else:
            out["suspicious"] += 1
        if code in SURVIVED or code in NO_TESTS:
            survivors.append(name)
    denom = out["killed"] + out["survived"] + out["no_tests"] + out["timeout"] + out["suspicious"]
    out["score"] = out["killed"] / denom if denom else float("nan")
    out["survivors"] = survivors
    return out


def _write_json(path: Path, data) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("modules", nargs="*", help=f"modules under dualopt/ (default: all of {', '.join(MODULES)})")
    p.add_argument("--workers", type=int, default=1, help="mutmut --max-children (default 1)")
    p.add_argument("--survivors", action="store_true", help="list surviving mutants (mutmut show NAME in --keep)")
    p.add_argument("--keep", type=Path, default=None, help="scratch directory to keep (one module only)")
    p.add_argument("--json", type=Path, default=None, help="also write the scores as JSON here")
    p.add_argument("--list", action="store_true", help="print the modules and their tests")
    a = p.parse_args(argv)
    if a.list:
        for m, t in MODULES.items():
            only = f" (functions {', '.join(FUNCTIONS[m])})" if m in FUNCTIONS else ""
            print(f"{m}: {' '.join(t)}{only}")
        return 0
    mods = a.modules or list(MODULES)
    unknown = [m for m in mods if m not in MODULES]
    if unknown:
        print(f"unknown module(s): {', '.join(unknown)}; known: {', '.join(MODULES)}", file=sys.stderr)
        return 2
    if a.keep is not None and len(mods) != 1:
        print("--keep needs exactly one module", file=sys.stderr)
        return 2
    rows = []
    print(f"{'module':<20} {'score':>7} {'killed':>7} {'survived':>9} {'no tests':>9} {'timeout':>8} "
          f"{'equiv.':>7}")
    for m in mods:
        r = run_module(m, MODULES[m], a.workers, a.keep)
        rows.append(r)
        if "error" in r:
            print(f"{m:<20} mutmut failed: {r['error']}")
            continue
        print(f"{m:<20} {r['score']:>7.1%} {r['killed']:>7} {r['survived']:>9} {r['no_tests']:>9} "
              f"{r['timeout']:>8} {r['equivalent']:>7}", flush=True)
        if a.survivors:
            for s in r["survivors"]:
                print(f"    survived: {s}")
    if a.json:
        _write_json(a.json, rows)
    return 1 if any("error" in r for r in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
