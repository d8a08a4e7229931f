"""Mutation score of the compiled engine's own code (``dualopt/compiled.py``), which mutmut cannot run.

Usage (from the repository root)::

    nice -n 10 python scripts/mutation_engine.py --keep /tmp/mm-engine --max-time 1800
    nice -n 10 python scripts/mutation_engine.py --keep /tmp/mm-engine --functions 'x__loop' --survivors

Why a harness of its own: :func:`dualopt.compiled.kernel` binds ``_loop``'s code object to a namespace that
holds the compile-time constants (law, estimator, n, m) and hands it to ``numba.njit``.  mutmut replaces a
function by a trampoline that calls the mutant through ``*args``: the rebound code would be the trampoline's,
and numba cannot compile it.  So the mutants are made by mutmut's own generator (the same names and the same
``line``/``mutant`` texts as ``scripts/mutation_score.py``, so ``scripts/mutation_exclusions.toml`` and its
matching serve both) and each is put into the module's *source*: the mutant's text replaces the function's.

How a mutant is run:

- ``NUMBA_DISABLE_JIT=1``: numba hands the Python functions back, so the loop runs as Python from the same
  source.  Python raises where numba's numpy error model gives inf or nan (a float division by zero), so the
  few tests that reach such a step fail unmutated here; they are left out (listed as not usable) and floating-
  point warnings are ignored, as in the compiled loop.
- One pytest process collects the engine's tests once and runs each one unmutated with a line tracer on
  ``compiled.py``; the numpy engine's side of each test is computed there once (:func:`memoise_numpy_engine`).  A mutant is then run in a forked child: the mutated source is executed into the module's
  namespace (every caller imports the engine's functions lazily, so they see the mutant), and only the tests
  whose unmutated run executed the mutated lines (from the first line of the statement that holds them:
  :func:`statement_starts`) are run, fastest first, stopping at the first failure.
- killed: a test fails (or errors, or the mutated module does not execute); survived: every selected test
  passes; no tests: no usable test executes its lines; timeout: the child ran past ``--timeout`` seconds.
  The score is ``(killed + timeout) / (killed + survived + no tests + timeout)``, listed equivalents left out: a
  timeout counts as detected (a mutant that hangs the loop, as PIT and Stryker count it) and keeps its own count.

Results go to ``<keep>/results.json`` (written atomically after every mutant), so a later call with the same
``--keep`` goes on where the last stopped. As with mutmut, a result stands while its function's text is
unchanged; after a change of the tests, ``--rerun-survivors`` runs the survivors again.
"""

from __future__ import annotations

import os

os.environ["NUMBA_DISABLE_JIT"] = "1"  # before numba is imported: the engine runs as Python
os.environ["DUALOPT_NUMBA_CACHE"] = "0"  # nothing to cache, and the user's cache stays untouched
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # forked children: no thread pools inherited mid-use

import argparse  # noqa: E402
import ast  # noqa: E402
import contextlib  # noqa: E402
import fnmatch  # noqa: E402
import hashlib  # noqa: E402
import json  # noqa: E402
import signal  # noqa: E402
import sys  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(ROOT))

import mutation_score  # noqa: E402  (the exclusion list, its matching and the mutant texts: one definition)

from dualopt.atomic import write_json  # noqa: E402

MODULE = "compiled"
SOURCE = ROOT / "dualopt" / "compiled.py"
#: the engine's tests (each compares the compiled engine with the numpy engine, or checks its wiring)
TESTS = ["tests/test_compiled.py", "tests/test_compiled_error_free.py", "tests/test_compiled_specialise.py",
         "tests/test_compiled_driver.py", "tests/test_compiled_events.py"]
#: the functions scored by default: the loop, its helpers and the driver around it; left out are the
#: cache and compile plumbing (cache_dir, _jit, kernel, ...), which NUMBA_DISABLE_JIT does not exercise
FUNCTIONS = ["x__loop", "x__event", "x__law_event", "x__decision_rows", "x__put", "x__pack7_scalar",
             "x__flagged", "x__external_scalar", "x__as_coeffs_scalar", "x__singular_values_scalar", "x__svd_values_scalar",
             "x__solve_flagged_scalar", "x_simulate_compiled", "x__events", "x__decision_events", "x__info_layout",
             "x_unsupported", "x__plant_series", "x__gains", "x__noise", "x__per_run"]


def _functions(source: str) -> dict[str, tuple[int, str]]:
    """Each top-level function of ``source``: mangled name ``x_f`` -> (first line, hash of its text)."""
    lines = source.splitlines()
    return {"x_" + node.name: (node.lineno, hashlib.sha256(
                "\n".join(lines[node.lineno - 1:node.end_lineno]).encode()).hexdigest()[:16])
            for node in ast.parse(source).body if isinstance(node, ast.FunctionDef)}


def generate(source: str, keep: Path) -> dict:
    """mutmut's mutants of :data:`FUNCTIONS` in ``source``: ``{name: {"function", "hash", "line", "mutant",
    "lines", "text"}}``.

    ``hash`` is that of the function's text, ``lines`` the lines of ``source`` the mutant changes, ``text``
    the mutated function under its own name. Each function's mutants are cached in ``keep`` by its hash (as
    mutmut keeps a function's results until that function changes), so an edit elsewhere in the file
    re-makes only the edited functions' mutants. The functions are mutated alone
    (:func:`mutation_score.only_functions`: the same numbers as in the whole file, in a fraction of
    libcst's time), and the lines mapped back to ``source``. A cached function's mutants keep the first line
    the function had (``first``): an edit above it moves its lines, not its text, so they are moved with it
    (test selection goes by line).
    """
    here = _functions(source)
    wanted = [fn for fn in FUNCTIONS if fn in here]
    cached = {fn: keep / f"mutants-{fn}-{here[fn][1]}.json" for fn in wanted}

    def placed(path: Path) -> bool:  # a cache file that records where its function started
        return path.exists() and all("first" in m for m in json.loads(path.read_text(encoding="utf-8")).values())

    missing = [fn for fn in wanted if not placed(cached[fn])]
    if missing:
        from mutmut.mutation.file_mutation import mutate_file_contents

        part = mutation_score.only_functions(source, set(missing))
        there = _functions(part)
        mf = mutate_file_contents(f"dualopt/{MODULE}.py", part)
        changes = mutation_score.mutant_changes(mf.code, MODULE)  # name -> function, line, mutant
        code_lines = mf.code.splitlines()
        texts = {}
        for node in ast.parse(mf.code).body:
            if isinstance(node, ast.FunctionDef) and "__mutmut_" in node.name:
                texts[node.name] = "\n".join(code_lines[node.lineno - 1:node.end_lineno])
        made: dict[str, dict] = {fn: {} for fn in missing}
        for name, c in changes.items():
            short = name.rpartition(".")[2]
            span = mf.source_span_by_mutant_name.get(short)
            if span is None or short not in texts:
                continue
            fn = c["function"]
            shift = here[fn][0] - there[fn][0]
            text = texts[short].replace(f"def {short}(", f"def {fn[2:]}(", 1)  # x_f__mutmut_N -> f
            made[fn][name] = dict(c, hash=here[fn][1], first=here[fn][0],
                                  lines=[span.start_line + shift, span.end_line + shift], text=text)
        for fn in missing:
            write_json(cached[fn], made[fn])
    out = {}
    for fn in wanted:
        for name, m in json.loads(cached[fn].read_text(encoding="utf-8")).items():
            moved = here[fn][0] - m["first"]  # the function's lines now, wherever it started when made
            out[name] = dict(m, first=here[fn][0], lines=[x + moved for x in m["lines"]])
    return out


def statement_starts(source: str) -> dict[int, int]:
    """``{line: first line of the innermost statement holding it}`` for every line of a statement in ``source``.

    The line tracer of the clean pass sees only lines that hold bytecode: a continuation line of a folded
    constant (the second line of an implicitly concatenated string, a tuple of literals) is never reported,
    although the statement that holds it runs. A mutant's tests are chosen from its statement's first line on.
    """
    out: dict[int, int] = {}
    for node in ast.walk(ast.parse(source)):  # breadth first: an inner statement overwrites its parent's lines
        if isinstance(node, ast.stmt):
            for line in range(node.lineno, (node.end_lineno or node.lineno) + 1):
                out[line] = node.lineno
    return out


def mutated_source(source: str, function: str, text: str) -> str:
    """``source`` with the top-level function ``function`` (mangled, ``x_f``) replaced by ``text``."""
    lines = source.splitlines()
    for node in ast.parse(source).body:
        if isinstance(node, ast.FunctionDef) and "x_" + node.name == function:
            return "\n".join(lines[:node.lineno - 1] + text.splitlines() + lines[node.end_lineno:]) + "\n"
    raise KeyError(function)


def memoise_numpy_engine() -> None:
    """Run each numpy-engine simulation once in this process and hand out copies afterwards.

    The reference side of every engine test does not depend on ``compiled.py`` (``engine="numpy"`` never
    reaches it: :func:`dualopt.simulate.choose_engine`), and it is most of each test's time (about 1 s
    against 0.1 s for the loop run as Python, 300 steps). The clean pass fills the memo before the children
    fork. Calls are keyed by their pickled arguments; a call that does not pickle simply runs.
    """
    import copy
    import importlib
    import pickle

    sim = importlib.import_module("dualopt.simulate")  # the module (the package's attribute is the function)

    run = sim.simulate
    memo: dict[bytes, object] = {}

    def simulate(*args, **kwargs):
        if kwargs.get("engine") != "numpy":
            return run(*args, **kwargs)
        try:
            key = pickle.dumps((args, sorted(kwargs.items())))
        except Exception:  # noqa: BLE001  (a callable weight, ...): not memoised
            return run(*args, **kwargs)
        if key not in memo:
            memo[key] = run(*args, **kwargs)
        return copy.deepcopy(memo[key])

    sim.simulate = simulate  # run_config looks it up at each call


@contextlib.contextmanager
def trace_lines(path: str, hit: set[int]):
    """Add to ``hit`` the lines of the file ``path`` that run inside the block, in this thread and in the threads
    started inside it (the compiled driver splits a batch over a thread pool: :func:`threading.settrace`)."""
    def tracer(frame, event, arg):
        if frame.f_code.co_filename != path:
            return None

        def line(frame, event, arg):
            if event == "line":
                hit.add(frame.f_lineno)
            return line
        return line

    sys.settrace(tracer)
    threading.settrace(tracer)
    try:
        yield hit
    finally:
        sys.settrace(None)
        threading.settrace(None)  # type: ignore[arg-type]


class Harness:
    """The pytest plugin that runs the clean pass and then every mutant (in :meth:`pytest_runtestloop`)."""

    def __init__(self, args, source: str, mutants: dict, todo: list[str], results: dict, results_path: Path):
        self.args, self.source, self.mutants, self.todo = args, source, mutants, todo
        self.results, self.results_path = results, results_path

    def _clean_pass(self, items) -> dict:
        from _pytest.runner import runtestprotocol

        memoise_numpy_engine()
        path = str(SOURCE)
        usable = {}
        for item in items:
            hit: set[int] = set()
            t0 = time.perf_counter()
            with trace_lines(path, hit):
                reports = runtestprotocol(item, log=False, nextitem=None)
            if all(r.passed for r in reports):
                usable[item.nodeid] = (time.perf_counter() - t0, hit, item)
            else:
                print(f"not usable (fails or skips unmutated under NUMBA_DISABLE_JIT): {item.nodeid}", flush=True)
        return usable

    def _run_child(self, source: str, items) -> str:
        from _pytest.runner import runtestprotocol

        pid = os.fork()
        if pid == 0:  # the child: the mutant in the module, the selected tests, then out without cleanup
            code = 3
            try:
                devnull = os.open(os.devnull, os.O_WRONLY)
                os.dup2(devnull, 1)
                os.dup2(devnull, 2)
                signal.alarm(int(self.args.timeout))
                import dualopt.compiled as engine

                exec(compile(source, str(SOURCE), "exec"), engine.__dict__)  # noqa: S102
                code = 0
                for item in items:
                    if any(r.failed for r in runtestprotocol(item, log=False, nextitem=None)):
                        code = 1
                        break
            except BaseException:  # the mutated module does not execute, or the harness itself breaks
                code = 3
            finally:
                os._exit(code)
        _, status = os.waitpid(pid, 0)
        if os.WIFSIGNALED(status):
            return "timeout" if os.WTERMSIG(status) == signal.SIGALRM else "killed"
        return {0: "survived", 1: "killed"}.get(os.WEXITSTATUS(status), "killed")

    def pytest_runtestloop(self, session):
        if SOURCE.read_text(encoding="utf-8") != self.source:
            raise SystemExit(f"{SOURCE} changed after its mutants were made: run again")
        source = self.source
        usable = self._clean_pass(session.items)
        starts = statement_starts(source)
        print(f"{len(usable)} of {len(session.items)} tests usable; {len(self.todo)} mutants to run", flush=True)
        start = time.monotonic()
        for i, name in enumerate(self.todo):
            if self.args.max_time is not None and time.monotonic() - start > self.args.max_time:
                print(f"--max-time reached after {i} mutants", flush=True)
                break
            m = self.mutants[name]
            lo, hi = m["lines"]
            lo = starts.get(lo, lo)  # from the mutated statement's first line (see statement_starts)
            chosen = sorted((u for u in usable.values() if any(lo <= x <= hi for x in u[1])), key=lambda u: u[0])
            t0 = time.perf_counter()
            if not chosen:
                outcome = "no tests"
            else:
                outcome = self._run_child(mutated_source(source, m["function"], m["text"]), [u[2] for u in chosen])
            self.results[name] = {"outcome": outcome, "hash": m["hash"], "tests": len(chosen),
                                  "s": round(time.perf_counter() - t0, 3)}
            write_json(self.results_path, {"results": self.results})
        return True


def listed(mutants: dict, res: dict | None = None) -> dict[str, str]:
    """The listed mutants among ``mutants`` and their kinds, ``{mutant: kind}`` (matched as mutation_score does;
    ``res``: that matching, :func:`mutation_score.resolve`, if made already)."""
    excl = mutation_score.exclusions()
    res = mutation_score.resolve(excl, mutants, MODULE) if res is None else res
    return {m: excl[e].get("kind", "equivalent") for m, e in res["excluded"].items()}


#: a harness outcome as the mutmut exit code that mutation_score counts it by (not run: None)
EXIT_CODES = {"killed": 1, "survived": 0, "no tests": 33, "timeout": 36}


def score(mutants: dict, results: dict, patterns: list[str]) -> dict:
    """Counts over the mutants of ``patterns``, by :func:`mutation_score.count` (one definition of the score).

    ``score`` leaves every listed mutant out; ``strict`` counts those of a kind other than ``equivalent``
    by their verdict (they are run: killed, or a survivor); ``not_checked``: neither run nor listed.
    ``stale``: exclusions of the scored functions that no mutant makes now.
    """
    chosen = {k: v for k, v in mutants.items() if any(fnmatch.fnmatchcase(v["function"], p) for p in patterns)}
    res = mutation_score.resolve(mutation_score.exclusions(), chosen, MODULE)
    codes = {k: EXIT_CODES.get(results.get(k, {}).get("outcome")) for k in chosen}
    counts = mutation_score.count(codes, listed(chosen, res))
    survivors = counts.pop("survivors")
    functions = {v["function"] for v in chosen.values()}  # a listed mutant of a function not scored is not stale
    stale = {e: why for e, why in res["stale"].items() if mutation_score._function(e) in functions}
    return {"counts": dict(counts, mutants=len(chosen)), "survivors": survivors, "stale": stale}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--keep", type=Path, required=True, help="folder for the generated mutants and the results")
    p.add_argument("--functions", default=",".join(FUNCTIONS), help="fnmatch patterns on the mangled names")
    p.add_argument("--max-time", type=float, default=None, help="stop starting mutants after this many seconds")
    p.add_argument("--timeout", type=float, default=60.0, help="seconds one mutant's tests may take")
    p.add_argument("--survivors", action="store_true", help="list the survivors with their change")
    p.add_argument("--rerun-survivors", action="store_true", help="run survived / no-tests mutants again")
    p.add_argument("--lines", default=None, metavar="A-B",
                   help="only the mutants that change a line of compiled.py in A..B (e.g. the lines of one edit)")
    p.add_argument("--only", default=None, metavar="NAMES",
                   help="only these mutants (comma-separated, e.g. x__loop__mutmut_43), with --rerun-survivors to "
                        "check survivors against new tests")
    p.add_argument("--shuffle", type=int, default=None, metavar="SEED",
                   help="run the mutants in a random order (a call cut by --max-time then scores a uniform sample)")
    p.add_argument("--json", type=Path, default=None, help="also write the score as JSON here (atomically)")
    args = p.parse_args(argv)
    patterns = [x.strip() for x in args.functions.split(",") if x.strip()]
    args.keep.mkdir(parents=True, exist_ok=True)
    source = SOURCE.read_text(encoding="utf-8")
    mutants = generate(source, args.keep)
    results_path = args.keep / "results.json"
    results = {}
    if results_path.exists():  # a result stands while its function is unchanged (and the tests, see the docs)
        saved = json.loads(results_path.read_text(encoding="utf-8"))["results"]
        results = {k: v for k, v in saved.items() if k in mutants and v.get("hash") == mutants[k]["hash"]}
    equivalent = {m for m, kind in listed(mutants).items() if kind == "equivalent"}  # the other kinds run
    redo = {"survived", "no tests", "timeout"} if args.rerun_survivors else set()
    todo = [k for k, v in mutants.items() if any(fnmatch.fnmatchcase(v["function"], pat) for pat in patterns)
            and k not in equivalent and (k not in results or results[k]["outcome"] in redo)]
    if args.lines is not None:
        lo, _, hi = args.lines.partition("-")
        lo, hi = int(lo), int(hi or lo)
        todo = [k for k in todo if mutants[k]["lines"][0] <= hi and mutants[k]["lines"][1] >= lo]
    if args.only is not None:
        only = {x.strip().rpartition(".")[2] for x in args.only.split(",") if x.strip()}
        todo = [k for k in todo if k.rpartition(".")[2] in only]
    if args.shuffle is not None:
        import random

        random.Random(args.shuffle).shuffle(todo)
    if todo:
        import pytest

        pytest.main(["-q", "-n", "0", "-p", "no:cacheprovider", "-W", "ignore::RuntimeWarning", *TESTS],
                    plugins=[Harness(args, source, mutants, todo, results, results_path)])
    out = score(mutants, results, patterns)
    print(json.dumps(out["counts"]))
    if args.survivors:
        for name in out["survivors"]:
            m = mutants[name]
            print(f"{name} [{results[name]['outcome']}] line {m['lines'][0]}: {m['line']}  ->  {m['mutant']}")
    for entry, why in out["stale"].items():
        print(f"stale exclusion {entry}: {why}")
    if args.json is not None:
        write_json(args.json, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
