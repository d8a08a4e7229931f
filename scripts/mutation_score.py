"""Mutation score per module with mutmut, one module at a time, each with a narrow test selection.

Usage (from the repository root; see docs in README "Mutation testing")::

    nice -n 10 python scripts/mutation_score.py weights references          # run and print the scores
    python scripts/mutation_score.py --list                                 # modules and their tests
    python scripts/mutation_score.py weights --survivors                    # also list surviving mutants
    python scripts/mutation_score.py weights --json out.json                # scores as JSON (written atomically)
    python scripts/mutation_score.py weights --record                       # and store the pass (see --status)
    python scripts/mutation_score.py --status                               # which stored scores are current

A long module in chunks (the machine is shared): each call runs at most ``--max-time`` seconds and
a later call with the same ``--keep`` directory goes on with the mutants not checked yet;
``--functions`` narrows a call to some functions (mangled names, fnmatch patterns)::

    nice -n 10 python scripts/mutation_score.py solver --keep /tmp/mm-solver --max-time 540
    nice -n 10 python scripts/mutation_score.py solver --keep /tmp/mm-solver --functions 'x_bisect*,x__start'

For every module named, the script copies ``dualopt/``, ``derive/``, ``tests/`` and
``pyproject.toml`` into a scratch directory, narrows ``[tool.mutmut]`` there to
that module (``only_mutate``) and to the module's tests (:data:`MODULES`), runs
``mutmut run`` (one worker by default: the machine is shared) and reads mutmut's
per-file results.  The repository itself is never modified.

The score is ``(killed + timeout) / (killed + survived + no tests + timeout + suspicious)``:
a mutant that no selected test runs counts as a survivor, not as excluded, and one that makes its
tests run past the time limit (a hang or an endless loop) counts as detected, as PIT ("timed out")
and Stryker ("Timeout") count it; the timeouts keep their own column, so that a limit set too tight
for the machine's load shows.
Mutants listed in ``scripts/mutation_exclusions.toml`` (each with its reason) are left
out of the denominator and counted separately, by their ``kind`` (:data:`KINDS`):
``equivalent`` (the default: no behaviour changes), ``numpy-form-only`` (an argument the
numpy form of an elementwise primitive ignores but its compiled form reads: untested for
the compiled engine, which is outside the mutation selection) and ``round-off`` (changes
results only at round-off).  The score is printed both ways: with every listed mutant
left out (``score``), and with the listed mutants of the kinds other than ``equivalent``
counted by their verdict, as survivors unless mutmut killed them (``strict``).

An exclusion is keyed by the text of the change, not only by mutmut's number: its
``line`` is the source line(s) the mutant changes and ``mutant`` what it makes of
them (whitespace-normalised, from the diff of the mutant and the unmutated copy of
its function).  mutmut numbers mutants per function, so an edit of the function
renumbers them; an entry whose number now names another change is matched by its
text instead (reported as renumbered), and an entry whose text no mutant of its
function makes any more is reported as stale and excludes nothing.  Check the list
against the current source without running any test (it only generates mutants)::

    nice -n 19 python scripts/mutation_score.py --check-exclusions laws decision

``--rerun-survivors`` (with ``--keep``, after adding tests) runs the survivors again, never the
listed mutants, and before the mutants not checked yet: mutmut 3.10 orders the mutants of one
call itself (those with the fastest tests first, then file order) whatever the order of the
names it is given, so the order is made by calls, one mutmut call for the survivors, then one
for the mutants not checked after it (mutmut resets, when it starts, the verdicts of the functions
whose tests changed), both within ``--max-time``.
"""

from __future__ import annotations

import argparse
import ast
import difflib
import fnmatch
import hashlib
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

from dualopt.atomic import write_json

ROOT = Path(__file__).resolve().parents[1]
EXCLUSIONS = ROOT / "scripts" / "mutation_exclusions.toml"
#: the last full pass of each module (``--record``): its counts and the hashes of the source and tests it ran on
RECORD = ROOT / "scripts" / "mutation_scores.json"

#: module (under dualopt/) -> the tests that exercise it (narrow on purpose: the machine is shared)
MODULES: dict[str, list[str]] = {
    "weights": ["tests/test_mutation_weights.py"],
    "references": ["tests/test_mutation_references.py"],
    "estimators": ["tests/test_mutation_estimators.py", "tests/test_known_mask.py"],
    "plants": ["tests/test_mutation_plants.py", "tests/test_plants.py", "tests/test_any_plant.py"],
    "error_free": ["tests/test_error_free.py", "tests/test_mutation_error_free.py"],
    "crosscheck": ["tests/test_mutation_crosscheck_wiring.py", "tests/test_mutation_crosscheck_table.py",
                   "tests/test_mutation_crosscheck.py", "tests/test_mutation_crosscheck_summarise.py"],
    "experiments/base": ["tests/test_mutation_verdicts.py"],
    "objectives": ["tests/test_mutation_objectives.py"],
    "decision": ["tests/test_mutation_decision.py"],
    "laws": ["tests/test_mutation_laws.py", "tests/test_mutation_certainty.py", "tests/test_mutation_dual.py",
             "tests/test_mutation_dual_pp.py"],
    "problem": ["tests/test_mutation_problem.py"],
    "solver": ["tests/test_solver.py", "tests/test_mutation_solver.py", "tests/test_mutation_decision.py",
               "tests/test_mutation_problem.py"],
    "atomic": ["tests/test_atomic_paths.py", "tests/test_ledger_atomic.py", "tests/test_reliability.py"],
    "controllers/certainty": ["tests/test_mutation_certainty.py"],
    "controllers/dual": ["tests/test_mutation_dual.py"],
    "controllers/dual_pp": ["tests/test_mutation_dual_pp.py"],
    "engine_cache": ["tests/test_engine_cache.py"],
    "simulate": ["tests/test_mutation_simulate.py"],
}

#: tests left out of a module's selection, by node id (every parametrisation of each): error_free's closed
#: loops of 400 steps and its slow random searches (each 1-4 s, 44 s in all; the rest take about 2 s)
DESELECT: dict[str, list[str]] = {
    "error_free": [f"tests/test_error_free.py::{name}" for name in (
        "test_continuous_windows_perturb_tracking", "test_noise_gives_finite_estimates",
        "test_jump_at_230_identified_again", "test_registered_and_cli",
        "test_independence_test_never_accepts_dependent_sets",
        "test_every_window_of_random_loops_is_well_conditioned")],
}


def deselect_args(node_ids: list[str]) -> list[str]:
    """pytest arguments that leave out the tests ``node_ids`` (``--deselect``: by node id, not by a ``-k``
    substring of a name, which also caught a fast unit test whose name contained one of them).

    ``--deselect`` leaves out every node id that starts with one given (a test's parametrisations); the
    suite checks that a module's selection leaves out no test but those named."""
    return [arg for node in node_ids for arg in ("--deselect", node)]


#: further pytest arguments of a module's selection
PYTEST_ARGS: dict[str, list[str]] = {m: deselect_args(nodes) for m, nodes in DESELECT.items()}

#: modules scored on part of their functions only (fnmatch patterns on the mutant's function):
#: for experiments/base, the verdict code (checks, their fold, the measured helpers), not the
#: report writing and plotting that share the file
FUNCTIONS: dict[str, list[str]] = {
    "experiments/base": ["x_compare", "x_relative_margin", "xǁVerdictǁ*", "xǁCheckǁto_dict", "x_tracking_sse",
                         "x_max_abs_error", "x_param_error", "x_mean_param_error", "x_param_error_at",
                         "x_first_k_below"],
    # the cross-check's own logic: the wrapper that collects each step's problem and the agreement table
    "crosscheck": ["xǁCrossCheckControllerǁ*", "x_summarise"],
    # the writer and the path checks, not the plot-format listing and figure saving that share the file
    # (temp_path and atomic_open are decorated, and mutmut leaves decorated functions alone)
    "atomic": ["x__temp_head", "x__name_max", "x_is_special_file", "x_check_output", "x_remove_dead_temporaries",
               "x__alive"],
}

#: mutmut exit codes (mutmut.stats.status_by_exit_code), grouped for the score
KILLED = {1, 3, 37}
SURVIVED = {0}
NO_TESTS = {5, 33}
TIMEOUT = {36, -24, 24, 152, 255}
NOT_CHECKED = {None, 2, 34}


#: the kinds of a listed mutant (an exclusion's ``kind``; default ``equivalent``); ``compile-error``: a mutant
#: that numba refuses to type (``None`` stored in a float array, ...), so the compiled engine cannot run it,
#: while as Python (scripts/mutation_engine.py) it runs
KINDS = ("equivalent", "numpy-form-only", "round-off", "compile-error")

#: modules scored by a harness of their own, whose listed mutants share this list: the compiled engine's
#: loop, which mutmut's trampolines cannot run
OTHER_HARNESSES: dict[str, str] = {"compiled": "scripts/mutation_engine.py"}


def exclusions() -> dict[str, dict]:
    """Listed mutants ``{mutant name: {"reason", "line", "mutant"[, "kind"]}}`` (a bare reason string reads as
    unkeyed)."""
    if not EXCLUSIONS.exists():
        return {}
    with open(EXCLUSIONS, "rb") as f:
        raw = tomllib.load(f).get("equivalent", {})
    return {k: (dict(v) if isinstance(v, dict) else {"reason": v}) for k, v in raw.items()}


def _norm(lines: list[str]) -> str:
    """Source lines as one whitespace-normalised string (`` / `` between lines)."""
    return " / ".join(" ".join(x.split()) for x in lines if x.strip())


def change_of(orig: str, mutant: str) -> tuple[str, str]:
    """``(line, mutant)``: the lines of ``orig`` that ``mutant`` changes, and what it makes of them."""
    a, b = orig.splitlines(), mutant.splitlines()
    removed: list[str] = []
    added: list[str] = []
    for op, i1, i2, j1, j2 in difflib.SequenceMatcher(a=a, b=b, autojunk=False).get_opcodes():
        if op != "equal":
            removed += a[i1:i2]
            added += b[j1:j2]
    return _norm(removed), _norm(added)


def mutant_changes(code: str, module: str) -> dict[str, dict]:
    """``{mutant name: {"function", "line", "mutant"}}`` from mutmut's mutated file ``code`` of ``dualopt/<module>.py``.

    The mutated file holds, for each function ``x_f`` (``xǁCǁm`` for a method), an unmutated copy
    ``x_f__mutmut_orig`` and one copy per mutant ``x_f__mutmut_N``, each with its own name.
    """
    dotted = "dualopt." + module.replace("/", ".")
    lines = code.splitlines()
    funcs: dict[str, str] = {}
    for node in ast.walk(ast.parse(code)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and "__mutmut_" in node.name:
            text = "\n".join(lines[node.lineno - 1:node.end_lineno])
            funcs[node.name] = text.replace(node.name, "F", 1)  # the def line carries the copy's own name
    out = {}
    for name, text in funcs.items():
        fn, _, num = name.rpartition("__mutmut_")
        if num == "orig" or fn + "__mutmut_orig" not in funcs:
            continue
        line, mut = change_of(funcs[fn + "__mutmut_orig"], text)
        out[f"{dotted}.{name}"] = {"function": fn, "line": line, "mutant": mut}
    return out


def only_functions(source: str, functions: set[str]) -> str:
    """The part of ``source`` that defines ``functions`` (mangled: ``x_f``, ``xǁCǁm``), each method in its class.

    mutmut numbers the mutants of each function on their own, so the functions mutated alone get the
    numbers they get in the whole file, in a fraction of the time (libcst is slow on a large file).
    """
    tree = ast.parse(source)
    lines = source.splitlines()

    def seg(node) -> list[str]:
        start = min([node.lineno] + [d.lineno for d in node.decorator_list])
        return lines[start - 1:node.end_lineno]

    out: list[str] = []
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and "x_" + node.name in functions:
            out += seg(node) + [""]
        elif isinstance(node, ast.ClassDef):
            methods = [sub for sub in node.body if isinstance(sub, (ast.FunctionDef, ast.AsyncFunctionDef))
                       and f"xǁ{node.name}ǁ{sub.name}" in functions]
            if methods:
                out.append(f"class {node.name}:")
                for sub in methods:
                    out += seg(sub) + [""]
    return "\n".join(out) + "\n"


def generate_changes(module: str, source: str | None = None, functions: set[str] | None = None) -> dict[str, dict]:
    """Generate the mutants of ``dualopt/<module>.py`` (no test runs); of ``functions`` only, if given."""
    from mutmut.mutation.file_mutation import mutate_file_contents

    path = f"dualopt/{module}.py"
    text = (ROOT / path).read_text(encoding="utf-8") if source is None else source
    if functions is not None:
        text = only_functions(text, functions)
    return mutant_changes(mutate_file_contents(path, text).code, module)


def resolve(excl: dict[str, dict], changes: dict[str, dict], module: str) -> dict:
    """Match the exclusions of ``module`` with the mutants made now (``changes``, :func:`mutant_changes`).

    Returns ``{"excluded": {mutant now: entry name}, "renumbered": {entry: mutant now},
    "stale": {entry: why}, "unkeyed": [entries without line/mutant, matched by number]}``.
    """
    prefix = "dualopt." + module.replace("/", ".") + "."
    by_key: dict[tuple, list[str]] = {}
    for name, c in changes.items():
        by_key.setdefault((c["function"], c["line"], c["mutant"]), []).append(name)
    res: dict = {"excluded": {}, "renumbered": {}, "stale": {}, "unkeyed": []}
    for entry, e in excl.items():
        if not entry.startswith(prefix) or "__mutmut_" not in entry:
            continue
        if "line" not in e or "mutant" not in e:
            res["unkeyed"].append(entry)
            if entry in changes:
                res["excluded"][entry] = entry
            else:
                res["stale"][entry] = "no such mutant now (and no line/mutant text to find it by)"
            continue
        fn = entry[len(prefix):].rsplit("__mutmut_", 1)[0]
        here = changes.get(entry)
        if here is not None and (here["line"], here["mutant"]) == (e["line"], e["mutant"]):
            res["excluded"][entry] = entry
            continue
        matches = [m for m in by_key.get((fn, e["line"], e["mutant"]), []) if m not in res["excluded"]]
        if len(matches) == 1:
            res["excluded"][matches[0]] = entry
            res["renumbered"][entry] = matches[0]
        elif matches:
            res["stale"][entry] = f"its change is made by {len(matches)} mutants now: {', '.join(sorted(matches))}"
        else:
            res["stale"][entry] = ("no mutant of its function makes this change now"
                                   + (f" (that number is now: {here['line']!r} -> {here['mutant']!r})"
                                      if here else ""))
    return res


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
    # the suite's warning filters too (RuntimeWarning from dualopt is an error): a mutant that only lets a
    # floating-point warning out is killed here as it would be by the suite
    warn = data.get("tool", {}).get("pytest", {}).get("ini_options", {}).get("filterwarnings", [])
    lines = [
        "[tool.pytest.ini_options]",
        'testpaths = ["tests"]',
        'markers = ["slow: long-running tests"]',
        f"filterwarnings = {json.dumps(warn)}",
        "",
        "[tool.mutmut]",
    ]
    lines += [f"{k} = {json.dumps(v)}" for k, v in cfg.items()]
    return "\n".join(lines) + "\n"


def unchecked(module: str, scratch: Path, patterns: list[str], survivors: bool = False,
              listed=()) -> list[list[str]] | None:
    """The mutants of ``patterns`` to run in a kept ``scratch``, as mutmut calls in order (``None`` before its
    first run): those not checked yet.

    ``survivors``: the survivors (survived, no test) first, in a call of their own, then those not checked
    yet; never the mutants ``listed`` (the exclusion list's, :func:`listed_kinds`): they are not survivors.
    """
    meta = scratch / "mutants" / "dualopt" / f"{module}.py.meta"
    if not meta.exists():
        return None
    codes = json.loads(meta.read_text(encoding="utf-8")).get("exit_code_by_key", {})

    def of(group) -> list[str]:
        return sorted(k for k, v in codes.items()
                      if v in group and any(fnmatch.fnmatchcase(_function(k), pat) for pat in patterns))

    calls = ([[k for k in of(SURVIVED | NO_TESTS) if k not in listed]] if survivors else []) + [of(NOT_CHECKED)]
    return [c for c in calls if c]


def run_module(module: str, tests: list[str], workers: int, keep: Path | None,
               functions: list[str] | None = None, max_time: float | None = None, rerun: bool = False) -> dict:
    """Run mutmut on ``dualopt/<module>.py`` with ``tests``; return its counts.

    ``functions`` (fnmatch patterns on the mangled names, ``x_f``, ``xǁCǁm``) narrows the run to
    those functions' mutants (default: :data:`FUNCTIONS`, else all).  With ``keep`` the scratch
    directory is reused: a later run starts only the mutants not yet checked there, so a long module
    is scored in chunks (``max_time``: mutmut is interrupted after that many seconds; the
    mutants it finished keep their results). ``rerun``: a kept run starts its survivors again too.
    """
    scratch = Path(tempfile.mkdtemp(prefix=f"mutmut-{module.replace('/', '-')}-")) if keep is None else keep
    patterns = functions or FUNCTIONS.get(module)
    try:
        for d in ("dualopt", "derive", "tests"):
            shutil.copytree(ROOT / d, scratch / d, dirs_exist_ok=True,
                            ignore=shutil.ignore_patterns("__pycache__", "*.so", "mutants"))
        (scratch / "pyproject.toml").write_text(_scratch_pyproject(module, tests), encoding="utf-8")
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "CI")}
        mutmut = Path(sys.executable).with_name("mutmut")
        cmd = [str(mutmut), "run", "--max-children", str(workers)]
        meta = scratch / "mutants" / "dualopt" / f"{module}.py.meta"
        listed = listed_kinds(module, scratch) if rerun and meta.exists() else ()
        todo = unchecked(module, scratch, patterns or ["*"], survivors=rerun, listed=listed)
        if todo == []:
            return score_scratch(module, scratch, tests, patterns)
        if todo is not None and (patterns or rerun):
            call = cmd + todo[0]  # a kept run goes on (without names, mutmut does so itself)
        elif patterns:  # run only the mutants of the listed functions
            dotted = "dualopt." + module.replace("/", ".")
            call = cmd + [f"{dotted}.{pat}__mutmut_*" for pat in patterns]
        else:
            call = cmd
        log = scratch / "mutmut.log"
        start = time.monotonic()
        again = rerun and todo is not None  # after the survivors' call, one for the mutants not checked then
        with open(log, "w", encoding="utf-8") as f:
            while True:
                left = None if max_time is None else max_time - (time.monotonic() - start)
                if left is not None and left <= 0:
                    break
                proc = subprocess.Popen(call, cwd=scratch, env=env, stdout=f, stderr=subprocess.STDOUT,
                                        start_new_session=True)
                _wait_keeping_results(proc, meta, left)
                if not again:
                    break
                again = False
                # read again: mutmut, when it starts, resets the verdicts of the functions whose tests changed,
                # so the mutants not checked are only known after the survivors' call
                rest = unchecked(module, scratch, patterns or ["*"])
                if not rest or cmd + rest[0] == call:
                    break
                call = cmd + rest[0]
        if not meta.exists():
            return {"module": module, "error": log.read_text(encoding="utf-8", errors="replace")[-2000:]}
        return score_scratch(module, scratch, tests, patterns)
    finally:
        if keep is None:
            shutil.rmtree(scratch, ignore_errors=True)


#: seconds mutmut gets after the SIGINT of ``--max-time`` before its process group is killed: mutmut 3.10 may
#: go on starting mutants after a SIGINT (workers started 90 s after it were seen), which kept a chunk of
#: ``--max-time`` running up to two minutes longer; a mutant cut off there simply stays unchecked
INTERRUPT_GRACE = 15.0


def _wait_keeping_results(proc: subprocess.Popen, meta: Path, max_time: float | None, poll: float = 5.0) -> None:
    """Wait for mutmut; ``max_time`` seconds after its mutants exist, interrupt it (SIGINT, then kill).

    The clock starts when mutmut has written its results file (``meta``), i.e. after generating the
    mutants: that is done once per kept directory, and an interrupt during it would waste it.
    mutmut rewrites ``meta`` in place after every mutant, so an interrupt can leave it truncated: the
    last copy that parsed is kept beside it and put back if so.
    """
    good = meta.with_name(meta.name + ".good")
    start = time.monotonic() if meta.exists() else None

    def keep() -> None:
        try:
            text = meta.read_text(encoding="utf-8")
            json.loads(text)
        except (OSError, ValueError):
            return
        good.write_text(text, encoding="utf-8")

    while proc.poll() is None:
        if start is None and meta.exists():
            start = time.monotonic()
        if max_time is not None and start is not None and time.monotonic() - start > max_time:
            proc.send_signal(signal.SIGINT)  # mutmut stops its workers
            try:
                proc.wait(timeout=INTERRUPT_GRACE)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)  # its workers too
                proc.wait()
            break
        keep()
        time.sleep(poll)
    try:
        json.loads(meta.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        if good.exists():
            shutil.copyfile(good, meta)


def _codes(module: str, scratch: Path) -> dict:
    meta = scratch / "mutants" / "dualopt" / f"{module}.py.meta"
    return json.loads(meta.read_text(encoding="utf-8")).get("exit_code_by_key", {})


def score_scratch(module: str, scratch: Path, tests: list[str] | None = None,
                  functions: list[str] | None = None) -> dict:
    """Score a finished (or interrupted) mutmut run in ``scratch``; also what the exclusion list matched.

    ``functions``: score only those functions' mutants (default :data:`FUNCTIONS`, else all).
    """
    codes = _codes(module, scratch)
    patterns = functions or FUNCTIONS.get(module)
    if patterns:
        codes = {k: v for k, v in codes.items() if any(fnmatch.fnmatchcase(_function(k), pat) for pat in patterns)}
    res = _resolve_scratch(module, scratch)
    kinds = _kinds(res["excluded"])
    out = {"module": module, "tests": tests or MODULES.get(module, []), **count(codes, kinds)}
    out |= {"renumbered": res["renumbered"], "stale": res["stale"], "unkeyed": res["unkeyed"]}
    return out


def _resolve_scratch(module: str, scratch: Path) -> dict:
    """:func:`resolve` of the exclusion list with the mutants of a kept ``scratch``."""
    code = (scratch / "mutants" / "dualopt" / f"{module}.py").read_text(encoding="utf-8")
    return resolve(exclusions(), mutant_changes(code, module), module)


def _kinds(excluded: dict[str, str]) -> dict[str, str]:
    """``{mutant: kind}`` of :func:`resolve`'s ``{mutant: entry}``."""
    excl = exclusions()
    return {m: excl.get(e, {}).get("kind", "equivalent") for m, e in excluded.items()}


def listed_kinds(module: str, scratch: Path) -> dict[str, str]:
    """The listed mutants of a kept ``scratch`` and their kinds, ``{mutant: kind}``."""
    return _kinds(_resolve_scratch(module, scratch)["excluded"])


def check_exclusions(modules: list[str]) -> int:
    """Print, per module, the exclusions matched, renumbered, stale or unkeyed; 1 if any is stale or unkeyed."""
    excl = exclusions()
    bad = 0
    for m in modules:
        prefix = "dualopt." + m.replace("/", ".") + "."
        mine = {k: v for k, v in excl.items() if k.startswith(prefix)}
        if not mine:
            continue
        res = resolve(mine, generate_changes(m, functions={_function(k) for k in mine}), m)
        print(f"{m}: {len(mine)} listed, {len(res['excluded'])} matched, {len(res['renumbered'])} renumbered, "
              f"{len(res['stale'])} stale, {len(res['unkeyed'])} unkeyed", flush=True)
        print_exclusion_report(res)
        bad += len(res["stale"]) + len(res["unkeyed"])
    return 1 if bad else 0


def print_exclusion_report(res: dict) -> None:
    """Print what :func:`resolve` found beyond the matched exclusions: renumbered, stale and unkeyed entries.

    One wording for ``--check-exclusions`` and for a scored run, so the two reports read the same.
    """
    for k, v in res["renumbered"].items():
        print(f"    exclusion renumbered: {k} is now {v}")
    for k, v in res["stale"].items():
        print(f"    stale exclusion: {k}: {v}")
    for k in res["unkeyed"]:
        print(f"    exclusion without line/mutant text (matched by number only): {k}")


def _function(mutant: str) -> str:
    """``dualopt.m.x_f__mutmut_3`` -> ``x_f`` (the mangled function the mutant belongs to)."""
    return mutant.rsplit(".", 1)[-1].rsplit("__mutmut_", 1)[0]


def count(codes: dict, excluded=None) -> dict:
    """Counts and scores from mutmut's ``{mutant: exit code}``, leaving out the listed mutants.

    ``excluded``: the listed mutants, ``{mutant: kind}`` (:func:`listed_kinds`) or just their names (then
    all of kind ``equivalent``); by default the exclusion list's names and kinds as they stand.
    ``equivalent`` counts every listed mutant, ``listed`` them by kind.  ``score`` leaves them all out;
    ``strict`` counts those of a kind other than ``equivalent`` by their verdict (detected if mutmut killed
    them or they timed out, not at all if not checked, else as survivors).  A timeout counts as detected in
    both scores (see the module docstring) and is counted in ``timeout``.
    """
    if excluded is None:
        excluded = {k: v.get("kind", "equivalent") for k, v in exclusions().items()}
    kinds = dict(excluded) if isinstance(excluded, dict) else dict.fromkeys(excluded, "equivalent")
    groups = {"killed": KILLED, "survived": SURVIVED, "no_tests": NO_TESTS, "timeout": TIMEOUT,
              "not_checked": NOT_CHECKED}
    out = {g: 0 for g in groups} | {"suspicious": 0, "equivalent": 0, "listed": dict.fromkeys(KINDS, 0)}
    survivors = []
    strict_killed = strict_other = 0  # the listed mutants of the other kinds, by verdict
    for name, code in sorted(codes.items()):
        if name in kinds:
            out["equivalent"] += 1
            out["listed"][kinds[name]] = out["listed"].get(kinds[name], 0) + 1
            if kinds[name] != "equivalent" and code not in NOT_CHECKED:
                strict_killed += code in KILLED or code in TIMEOUT
                strict_other += code not in KILLED and code not in TIMEOUT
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
    detected = out["killed"] + out["timeout"]  # a timeout is detected (PIT's and Stryker's rule)
    out["score"] = detected / denom if denom else float("nan")
    sdenom = denom + strict_killed + strict_other
    out["strict"] = (detected + strict_killed) / sdenom if sdenom else float("nan")
    out["survivors"] = survivors
    return out




def percent(score: float) -> str:
    """``score`` as a percentage to one decimal, rounded down: a score short of 1 never prints as 100.0 %."""
    return "nan" if score != score else f"{math.floor(score * 1000) / 10:.1f}%"


def fingerprint(module: str, root: Path | None = None) -> dict:
    """sha256 of ``dualopt/<module>.py`` and of its selection's test files (their contents, in order), under
    ``root`` (default the repository; or a scratch copy of it)."""
    root = ROOT if root is None else root
    tests = hashlib.sha256()
    for t in MODULES[module]:
        tests.update(t.encode() + b"\0" + (root / t).read_bytes())
    return {"source_sha256": hashlib.sha256((root / "dualopt" / f"{module}.py").read_bytes()).hexdigest(),
            "tests_sha256": tests.hexdigest()}


def read_record() -> dict:
    """:data:`RECORD` as ``module -> its last full pass`` (empty before the first ``--record``)."""
    return json.loads(RECORD.read_text(encoding="utf-8")) if RECORD.exists() else {}


def record(module: str, r: dict, functions: list[str] | None, scratch: Path | None = None) -> str:
    """Store ``r`` as ``module``'s last full pass in :data:`RECORD` (atomically); say what was done.

    Only a pass of every mutant counts (no ``--functions``, nothing left unchecked; :data:`FUNCTIONS` is
    what a module's pass covers): a partial pass says nothing of the functions it left out. The hashes are
    of the repository's files as they are now; a kept directory (``scratch``) whose copies differ from them
    is refused, so a record always names the source and tests its verdicts came from.
    """
    if "error" in r or functions or r["not_checked"]:  # (FUNCTIONS' narrowing is the module's full pass)
        return "not recorded: not a full pass of the module"
    now = fingerprint(module)
    if scratch is not None and fingerprint(module, scratch) != now:
        return "not recorded: the kept directory ran on another source or other tests than the repository's"
    rows = read_record()
    keep = ("score", "strict", "killed", "survived", "no_tests", "timeout", "equivalent", "listed")
    rows[module] = {**{k: r[k] for k in keep}, **now, "tests": MODULES[module],
                    "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}
    write_json(RECORD, dict(sorted(rows.items())), indent=2)
    return f"recorded in {RECORD.relative_to(ROOT)}"


def print_status(modules: list[str]) -> int:
    """One line per module: its recorded score and date, and ``current`` or what changed since."""
    rows = read_record()
    stale = 0
    for m in modules:
        if m not in MODULES:
            print(f"{m:<22} unknown module")
            stale += 1
            continue
        r = rows.get(m)
        if r is None:
            print(f"{m:<22} {'':>7} never recorded")
            stale += 1
            continue
        now = fingerprint(m)
        changed = [what for what, key in (("source", "source_sha256"), ("tests", "tests_sha256"))
                   if r.get(key) != now[key]]
        if r.get("tests") != MODULES[m]:
            changed.append("test selection")
        stale += bool(changed)
        state = "current" if not changed else f"{' and '.join(changed)} changed since: run it again"
        print(f"{m:<22} {percent(r['score']):>7} (strict {percent(r['strict'])}, {r['survived']} survived, "
              f"{r['no_tests']} no tests) {r['date']}: {state}")
    for m, script in OTHER_HARNESSES.items():
        print(f"{m:<22} scored by {script} (not recorded here)")
    return 1 if stale else 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("modules", nargs="*", help=f"modules under dualopt/ (default: all of {', '.join(MODULES)})")
    p.add_argument("--workers", type=int, default=1, help="mutmut --max-children (default 1)")
    p.add_argument("--survivors", action="store_true", help="list surviving mutants (mutmut show NAME in --keep)")
    p.add_argument("--keep", type=Path, default=None, help="scratch directory to keep (one module only)")
    p.add_argument("--json", type=Path, default=None, help="also write the scores as JSON here")
    p.add_argument("--list", action="store_true", help="print the modules and their tests")
    p.add_argument("--check-exclusions", action="store_true",
                   help="match the exclusion list with the mutants of the current source (runs no test)")
    p.add_argument("--functions", default=None,
                   help="comma-separated fnmatch patterns of mangled function names (x_f, xǁCǁm): run and "
                        "score only their mutants")
    p.add_argument("--max-time", type=float, default=None,
                   help="interrupt mutmut after this many seconds; with --keep the next run goes on "
                        "with the mutants not checked yet")
    p.add_argument("--rerun-survivors", action="store_true",
                   help="with --keep: run the surviving mutants again (after adding tests), before the "
                        "mutants not checked yet; never the listed ones")
    p.add_argument("--rescore", type=Path, default=None,
                   help="score a kept scratch directory (--keep) again, e.g. after editing the exclusions")
    p.add_argument("--record", action="store_true",
                   help=f"store each module's counts with the hashes of its source and tests in "
                        f"{RECORD.relative_to(ROOT)} (only a pass that checked every mutant)")
    p.add_argument("--status", action="store_true",
                   help="print each module's recorded score and whether its source or tests changed since "
                        "(runs nothing; exit 1 when one is not current)")
    a = p.parse_args(argv)
    if a.status:
        return print_status(a.modules or list(MODULES))
    if a.list:
        for m, t in MODULES.items():
            only = f" (functions {', '.join(FUNCTIONS[m])})" if m in FUNCTIONS else ""
            print(f"{m}: {' '.join(t + PYTEST_ARGS.get(m, []))}{only}")
        for m, script in OTHER_HARNESSES.items():
            print(f"{m}: scored by {script}")
        return 0
    mods = a.modules or list(MODULES)
    unknown = [m for m in mods if m not in MODULES]
    if unknown:
        print(f"unknown module(s): {', '.join(unknown)}; known: {', '.join(MODULES)}", file=sys.stderr)
        return 2
    if (a.keep is not None or a.rescore is not None) and len(mods) != 1:
        print("--keep and --rescore need exactly one module", file=sys.stderr)
        return 2
    if a.check_exclusions:
        return check_exclusions(mods)
    rows = []
    print(f"{'module':<20} {'score':>7} {'strict':>7} {'killed':>7} {'survived':>9} {'no tests':>9} "
          f"{'timeout':>8} {'listed':>7} {'unchecked':>9}")
    for m in mods:
        funcs = a.functions.split(",") if a.functions else None
        r = (score_scratch(m, a.rescore, functions=funcs) if a.rescore is not None
             else run_module(m, MODULES[m] + PYTEST_ARGS.get(m, []), a.workers, a.keep, funcs, a.max_time,
                             a.rerun_survivors))
        rows.append(r)
        if "error" in r:
            print(f"{m:<20} mutmut failed: {r['error']}")
            continue
        print(f"{m:<20} {percent(r['score']):>7} {percent(r['strict']):>7} {r['killed']:>7} {r['survived']:>9} "
              f"{r['no_tests']:>9} {r['timeout']:>8} {r['equivalent']:>7} {r['not_checked']:>9}", flush=True)
        print("    listed: " + ", ".join(f"{n} {k}" for k, n in r["listed"].items())
              + " (strict: the kinds other than equivalent counted by their verdict)")
        if a.survivors:
            for s in r["survivors"]:
                print(f"    survived: {s}")
        print_exclusion_report(r)
        if a.record:
            print(f"    {record(m, r, funcs, a.rescore if a.rescore is not None else a.keep)}")
    if a.json:
        write_json(a.json, rows, indent=2)  # atomic: a killed run never leaves half a file
    return 1 if any("error" in r for r in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
