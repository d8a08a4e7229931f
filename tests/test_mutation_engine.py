"""scripts/mutation_engine.py: the compiled engine's mutants, put into its source (no test run here)."""

from __future__ import annotations

import ast
import importlib.util
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(importlib.util.find_spec("mutmut") is None, reason="mutmut not installed")


@pytest.fixture(scope="module")
def harness():
    keys = ("NUMBA_DISABLE_JIT", "DUALOPT_NUMBA_CACHE", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
    saved = {k: os.environ.get(k) for k in keys}
    spec = importlib.util.spec_from_file_location("mutation_engine", ROOT / "scripts" / "mutation_engine.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    for k, v in saved.items():  # the script sets them for its own process; this one compiles as usual
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v
    return mod


def _span(source: str, name: str) -> tuple[int, int]:
    node = next(n for n in ast.parse(source).body if isinstance(n, ast.FunctionDef) and n.name == name)
    return node.lineno, node.end_lineno


def test_mutants_map_to_their_lines_in_the_whole_source(harness, tmp_path, monkeypatch):
    """Mutated alone, a function's mutants keep mutmut's numbers and their lines are those of the whole file:
    putting a mutant in changes the source at exactly those lines and nowhere else."""
    monkeypatch.setattr(harness, "FUNCTIONS", ["x__put", "x__flagged"])
    source = harness.SOURCE.read_text(encoding="utf-8")
    mutants = harness.generate(source, tmp_path)
    assert mutants and {m["function"] for m in mutants.values()} == {"x__put", "x__flagged"}
    assert all(name.startswith("dualopt.compiled.x__") and "__mutmut_" in name for name in mutants)
    assert harness.generate(source, tmp_path) == mutants  # the second call reads the cache
    assert {m["hash"] for m in mutants.values() if m["function"] == "x__put"} == {harness._functions(source)["x__put"][1]}
    lines = source.splitlines()
    for m in mutants.values():
        lo, hi = _span(source, m["function"][2:])
        assert lo <= m["lines"][0] <= m["lines"][1] <= hi
        new = harness.mutated_source(source, m["function"], m["text"]).splitlines()
        assert len(new) == len(lines)  # these mutants change one line each
        changed = [i + 1 for i, (a, b) in enumerate(zip(lines, new)) if a != b]
        assert changed == list(range(m["lines"][0], m["lines"][1] + 1)), (m["line"], m["mutant"])
        assert " ".join(new[changed[0] - 1].split()) in m["mutant"]


def test_mutated_source_replaces_only_the_named_function(harness):
    source = "def f(x):\n    return x + 1\n\n\ndef g(x):\n    return x - 1\n"
    out = harness.mutated_source(source, "x_g", "def g(x):\n    return x * 1")
    assert out == "def f(x):\n    return x + 1\n\n\ndef g(x):\n    return x * 1\n"
    with pytest.raises(KeyError):
        harness.mutated_source(source, "x_h", "def h(): pass")


def test_score_counts_outcomes_and_leaves_listed_out(harness, monkeypatch):
    mutants = {f"dualopt.compiled.x_f__mutmut_{i}": {"function": "x_f", "line": "a", "mutant": f"b{i}"}
               for i in range(1, 7)}
    mutants["dualopt.compiled.x_g__mutmut_1"] = {"function": "x_g", "line": "a", "mutant": "c"}
    results = {"dualopt.compiled.x_f__mutmut_1": {"outcome": "killed"},
               "dualopt.compiled.x_f__mutmut_2": {"outcome": "killed"},
               "dualopt.compiled.x_f__mutmut_3": {"outcome": "survived"},
               "dualopt.compiled.x_f__mutmut_4": {"outcome": "no tests"},
               "dualopt.compiled.x_f__mutmut_5": {"outcome": "killed"},
               "dualopt.compiled.x_g__mutmut_1": {"outcome": "survived"}}
    listed = {"dualopt.compiled.x_f__mutmut_5": {"reason": "r", "line": "a", "mutant": "b5"},
              "dualopt.compiled.x_f__mutmut_6": {"reason": "r", "line": "a", "mutant": "b6", "kind": "round-off"}}
    monkeypatch.setattr(harness.mutation_score, "exclusions", lambda: listed)
    out = harness.score(mutants, results, ["x_f"])
    assert out["counts"] == {"mutants": 6, "listed": {"equivalent": 1, "numpy-form-only": 0, "round-off": 1,
                                                      "compile-error": 0},
                             "equivalent": 2, "not_checked": 0, "killed": 2, "survived": 1, "no_tests": 1,
                             "timeout": 0, "suspicious": 0, "score": 0.5, "strict": 0.5}
    assert out["survivors"] == ["dualopt.compiled.x_f__mutmut_3", "dualopt.compiled.x_f__mutmut_4"]
    assert out["stale"] == {}  # x_g's mutants are not scored here
    listed["dualopt.compiled.x_g__mutmut_9"] = {"reason": "r", "line": "gone", "mutant": "x"}
    listed["dualopt.compiled.x_f__mutmut_9"] = {"reason": "r", "line": "gone", "mutant": "x"}
    assert set(harness.score(mutants, results, ["x_f"])["stale"]) == {"dualopt.compiled.x_f__mutmut_9"}
    del listed["dualopt.compiled.x_g__mutmut_9"], listed["dualopt.compiled.x_f__mutmut_9"]
    results["dualopt.compiled.x_f__mutmut_6"] = {"outcome": "survived"}  # a listed round-off mutant, run
    assert harness.score(mutants, results, ["x_f"])["counts"]["strict"] == 0.4
    results["dualopt.compiled.x_f__mutmut_6"] = {"outcome": "killed"}
    assert harness.score(mutants, results, ["x_f"])["counts"]["strict"] == 0.6
    results["dualopt.compiled.x_f__mutmut_4"] = {"outcome": "timeout"}  # a hang: detected, in a column of its own
    c = harness.score(mutants, results, ["x_f"])["counts"]
    assert (c["timeout"], c["no_tests"], c["score"], c["strict"]) == (1, 0, 0.75, 0.8)
    assert harness.score(mutants, results, ["x_f"])["survivors"] == ["dualopt.compiled.x_f__mutmut_3"]
    results["dualopt.compiled.x_f__mutmut_6"] = {"outcome": "timeout"}  # a listed round-off mutant that hangs
    assert harness.score(mutants, results, ["x_f"])["counts"]["strict"] == 0.8


def test_statement_starts_cover_lines_the_tracer_never_reports(harness):
    """A folded constant's continuation line holds no bytecode, so the clean pass's line tracer never reports it
    although its statement runs: a mutant there is given the tests of its statement's first line."""
    import sys

    source = 'def f(x):\n    if x:\n        return ("a "\n                "b")\n    return (1,\n            2)\n'
    ns: dict = {}
    exec(compile(source, "<f>", "exec"), ns)  # noqa: S102
    hit: set[int] = set()

    def tracer(frame, event, arg):
        if frame.f_code.co_filename == "<f>" and event == "line":
            hit.add(frame.f_lineno)
        return tracer

    sys.settrace(tracer)
    try:
        assert ns["f"](True) == "a b" and ns["f"](False) == (1, 2)
    finally:
        sys.settrace(None)
    assert 4 not in hit and 6 not in hit and {2, 3, 5} <= hit
    starts = harness.statement_starts(source)
    assert (starts[3], starts[4], starts[5], starts[6], starts[2], starts[1]) == (3, 3, 5, 5, 2, 1)


def test_cached_mutants_move_with_their_function(harness, tmp_path, monkeypatch):
    """An edit above a function moves its lines, not its text: its cached mutants (keyed by the text) are given
    the lines the function has now, so each still names the lines it changes."""
    monkeypatch.setattr(harness, "FUNCTIONS", ["x__put"])
    source = harness.SOURCE.read_text(encoding="utf-8")
    before = harness.generate(source, tmp_path)
    moved_source = "# one\n# two\n# three\n" + source
    after = harness.generate(moved_source, tmp_path)  # from the cache: the function's text is the same
    assert len(list(tmp_path.glob("mutants-x__put-*.json"))) == 1
    assert set(after) == set(before)
    lines = moved_source.splitlines()
    for name, m in after.items():
        assert m["lines"] == [x + 3 for x in before[name]["lines"]]
        new = harness.mutated_source(moved_source, m["function"], m["text"]).splitlines()
        changed = [i + 1 for i, (a, b) in enumerate(zip(lines, new)) if a != b]
        assert changed == list(range(m["lines"][0], m["lines"][1] + 1))


def test_lines_run_in_a_thread_pool_are_traced(harness, tmp_path):
    """The clean pass sees the lines a test runs in worker threads too (the compiled driver's thread split)."""
    from concurrent.futures import ThreadPoolExecutor

    path = tmp_path / "work.py"
    path.write_text("def work(x):\n    y = x + 1\n    return y\n", encoding="utf-8")
    ns: dict = {}
    exec(compile(path.read_text(encoding="utf-8"), str(path), "exec"), ns)  # noqa: S102
    hit: set[int] = set()
    with harness.trace_lines(str(path), hit):
        with ThreadPoolExecutor(2) as pool:
            assert list(pool.map(ns["work"], [1, 2])) == [2, 3]
    assert {2, 3} <= hit
    ns["work"](5)  # after the block nothing is traced
    assert hit == {2, 3}
