"""scripts/mutation_score.py: its module table, its counting and its exclusions (mutmut itself is not run here)."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import mutation_score as ms  # noqa: E402


def test_count_and_score():
    codes = {"m.x_f__mutmut_1": 1, "m.x_f__mutmut_2": 0, "m.x_f__mutmut_3": 33, "m.x_f__mutmut_4": 36,
             "m.x_f__mutmut_5": None, "m.x_f__mutmut_6": 1}
    r = ms.count(codes)
    assert (r["killed"], r["survived"], r["no_tests"], r["timeout"], r["not_checked"]) == (2, 1, 1, 1, 1)
    assert r["score"] == 3 / 5  # a mutant no test runs counts against the score, a timeout is detected
    assert r["survivors"] == ["m.x_f__mutmut_2", "m.x_f__mutmut_3"]
    assert ms._function("dualopt.experiments.base.x_compare__mutmut_12") == "x_compare"


def test_exclusions_have_reasons_and_known_modules():
    with open(ms.EXCLUSIONS, "rb") as f:
        eq = tomllib.load(f)["equivalent"]
    assert eq and all(isinstance(v, dict) and len(v.get("reason", "")) > 10 for v in eq.values())
    # keyed by the text of the change, so that a renumbering cannot silently exclude another mutant
    assert all(v.get("line") and "mutant" in v and set(v) - {"kind"} == {"reason", "line", "mutant"}
               for v in eq.values())
    assert {v.get("kind", "equivalent") for v in eq.values()} <= set(ms.KINDS)
    mods = {m.replace("/", ".") for m in (*ms.MODULES, *ms.OTHER_HARNESSES)}
    assert all(any(k.startswith(f"dualopt.{m}.") for m in mods) for k in eq), "an exclusion of an unknown module"


def test_list_and_unknown_module():
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "mutation_score.py"), "--list"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "weights: tests/test_mutation_weights.py" in out.stdout
    bad = subprocess.run([sys.executable, str(ROOT / "scripts" / "mutation_score.py"), "no-such"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "unknown module" in bad.stderr
    for tests in ms.MODULES.values():
        assert all((ROOT / t).exists() for t in tests)


TOY = """
import numpy as np


def f(a, b):
    c = a + 1
    return np.where(a > b, c, 2 * b)
"""

#: the same function with a statement put first: mutmut renumbers every mutant after it
TOY_EDITED = TOY.replace("    c = a + 1\n", "    b = b * 5\n    c = a + 1\n")


def _number_of(changes, line, mutant):
    names = [k for k, v in changes.items() if (v["line"], v["mutant"]) == (line, mutant)]
    assert len(names) == 1, names
    return names[0]


def test_mutant_changes_name_the_changed_line_and_what_it_becomes():
    ch = ms.generate_changes("toy", TOY)
    name = _number_of(ch, "c = a + 1", "c = a - 1")
    assert name.startswith("dualopt.toy.x_f__mutmut_") and ch[name]["function"] == "x_f"
    assert ms.change_of("x = 1\ny = a > b\n", "x = 1\ny = a >= b\n") == ("y = a > b", "y = a >= b")
    assert ms.change_of("y = (a +\n     b)", "y = (a -\n     b)") == ("y = (a +", "y = (a -")


def test_resolve_follows_a_renumbered_mutant_and_reports_a_stale_one():
    before, after = ms.generate_changes("toy", TOY), ms.generate_changes("toy", TOY_EDITED)
    old = _number_of(before, "c = a + 1", "c = a - 1")
    new = _number_of(after, "c = a + 1", "c = a - 1")
    assert old != new  # the edit shifted the numbers: a number alone would now name another mutant
    gone = _number_of(before, "return np.where(a > b, c, 2 * b)", "return np.where(a > b, c, 3 * b)")
    entries = {old: {"reason": "r", "line": "c = a + 1", "mutant": "c = a - 1"},
               gone: {"reason": "r", "line": "return np.where(a > b, c, 2 * b)",
                      "mutant": "return np.where(a > b, c, 3 * b)"},
               "dualopt.toy.x_f__mutmut_1": {"reason": "r"}}
    res = ms.resolve(entries, before, "toy")
    assert set(res["excluded"]) == {old, gone, "dualopt.toy.x_f__mutmut_1"} and not res["stale"]
    assert res["unkeyed"] == ["dualopt.toy.x_f__mutmut_1"]
    edited = TOY_EDITED.replace("2 * b", "2 + b")  # the listed change of that line cannot be made any more
    res = ms.resolve(entries, ms.generate_changes("toy", edited), "toy")
    assert res["renumbered"] == {old: new} and res["excluded"][new] == old
    assert set(res["stale"]) == {gone}
    # an exclusion only ever leaves out the mutant it describes: the score counts the others
    r = ms.count({new: 1, old: 0}, res["excluded"])
    assert (r["equivalent"], r["survived"], r["killed"]) == (1, 1, 0)


def test_check_exclusions_and_a_scored_run_report_in_the_same_words(capsys, monkeypatch):
    # one printer serves both paths: what --check-exclusions prints under a module line is what a scored run prints
    res = {"excluded": {}, "renumbered": {"dualopt.m.x_f__mutmut_3": "dualopt.m.x_f__mutmut_5"},
           "stale": {"dualopt.m.x_f__mutmut_9": "its line is gone"}, "unkeyed": ["dualopt.m.x_g__mutmut_1"]}
    ms.print_exclusion_report(res)
    direct = capsys.readouterr().out.splitlines()
    assert direct == ["    exclusion renumbered: dualopt.m.x_f__mutmut_3 is now dualopt.m.x_f__mutmut_5",
                      "    stale exclusion: dualopt.m.x_f__mutmut_9: its line is gone",
                      "    exclusion without line/mutant text (matched by number only): dualopt.m.x_g__mutmut_1"]
    monkeypatch.setattr(ms, "exclusions", lambda: {"dualopt.m.x_f__mutmut_3": {}})
    monkeypatch.setattr(ms, "generate_changes", lambda m, functions: {})
    monkeypatch.setattr(ms, "resolve", lambda excl, changes, m: res)
    assert ms.check_exclusions(["m"]) == 1  # a stale or unkeyed entry fails the check
    checked = capsys.readouterr().out.splitlines()
    assert checked[0].startswith("m: 1 listed, 0 matched, 1 renumbered, 1 stale, 1 unkeyed")
    assert checked[1:] == direct


#: a stand-in for mutmut: writes its results file whole, then truncates it when interrupted (as mutmut's
#: in-place rewrite after each mutant can be cut half-way by the interrupt)
_FAKE_MUTMUT = """
import json, signal, sys, time
meta = sys.argv[1]
def cut(*_):
    open(meta, "w").close()
    sys.exit(1)
signal.signal(signal.SIGINT, cut)
with open(meta, "w") as f:
    json.dump({"exit_code_by_key": {"dualopt.m.x_f__mutmut_1": 1, "dualopt.m.x_f__mutmut_2": None}}, f)
time.sleep(60)
"""


def test_an_interrupted_chunk_keeps_the_results_it_finished(tmp_path):
    meta = tmp_path / "mutants" / "dualopt" / "m.py.meta"
    meta.parent.mkdir(parents=True)
    proc = subprocess.Popen([sys.executable, "-c", _FAKE_MUTMUT, str(meta)], start_new_session=True)
    ms._wait_keeping_results(proc, meta, max_time=1.0, poll=0.05)
    assert proc.returncode is not None  # stopped at max_time, not after its 60 s
    assert ms._codes("m", tmp_path) == {"dualopt.m.x_f__mutmut_1": 1, "dualopt.m.x_f__mutmut_2": None}
    # the next chunk starts only what is left of the selected functions
    assert ms.unchecked("m", tmp_path, ["x_f"]) == [["dualopt.m.x_f__mutmut_2"]]
    assert ms.unchecked("m", tmp_path, ["x_g"]) == []
    assert ms.unchecked("m", tmp_path / "none", ["x_f"]) is None  # no run yet: mutmut generates the mutants


def test_a_rerun_runs_the_survivors_first_and_never_the_listed_ones(tmp_path):
    meta = tmp_path / "mutants" / "dualopt" / "m.py.meta"
    meta.parent.mkdir(parents=True)
    # in mutmut's file order the not-checked 1 comes before the survivors
    meta.write_text('{"exit_code_by_key": {"dualopt.m.x_f__mutmut_1": null, "dualopt.m.x_f__mutmut_2": 0, '
                    '"dualopt.m.x_f__mutmut_3": 33, "dualopt.m.x_f__mutmut_4": 1, "dualopt.m.x_f__mutmut_5": 0}}',
                    encoding="utf-8")
    assert ms.unchecked("m", tmp_path, ["x_f"]) == [["dualopt.m.x_f__mutmut_1"]]
    # survivors in a mutmut call of their own, before the not-checked (mutmut orders one call's mutants itself);
    # never the killed one, nor the listed survivor 5
    assert ms.unchecked("m", tmp_path, ["x_f"], survivors=True, listed={"dualopt.m.x_f__mutmut_5": "equivalent"}) \
        == [["dualopt.m.x_f__mutmut_2", "dualopt.m.x_f__mutmut_3"], ["dualopt.m.x_f__mutmut_1"]]
    assert ms.unchecked("m", tmp_path, ["x_f"], survivors=True)[0][-1] == "dualopt.m.x_f__mutmut_5"


def test_a_rerun_gives_the_survivors_call_the_time_first(tmp_path, monkeypatch):
    # run_module's calls, in order, with the time each is given: the survivors' call starts first
    scratch = tmp_path / "keep"
    meta = scratch / "mutants" / "dualopt" / "toy.py.meta"
    meta.parent.mkdir(parents=True)
    meta.write_text('{"exit_code_by_key": {"dualopt.toy.x_f__mutmut_1": null, "dualopt.toy.x_f__mutmut_2": 0, '
                    '"dualopt.toy.x_f__mutmut_3": 1}}', encoding="utf-8")
    calls = []

    def popen(cmd, **kw):  # a stand-in for mutmut: its first call resets the verdict of mutant 3 (tests changed)
        if not calls:
            meta.write_text('{"exit_code_by_key": {"dualopt.toy.x_f__mutmut_1": null, "dualopt.toy.x_f__mutmut_2": 1, '
                            '"dualopt.toy.x_f__mutmut_3": null}}', encoding="utf-8")
        calls.append(cmd[4:])
        return object()

    monkeypatch.setattr(ms, "ROOT", tmp_path / "src")
    for d in ("dualopt", "derive", "tests"):
        (tmp_path / "src" / d).mkdir(parents=True)
    (tmp_path / "src" / "pyproject.toml").write_text("", encoding="utf-8")
    monkeypatch.setattr(ms, "listed_kinds", lambda module, scratch: {})
    monkeypatch.setattr(ms, "score_scratch", lambda *a, **k: {"module": "toy"})
    monkeypatch.setattr(ms.subprocess, "Popen", popen)
    monkeypatch.setattr(ms, "_wait_keeping_results", lambda proc, meta, left: None)
    ms.run_module("toy", [], 1, scratch, ["x_f"], max_time=100.0, rerun=True)
    # the survivor first, then what is not checked after that call: 1 and the reset 3
    assert calls == [["dualopt.toy.x_f__mutmut_2"], ["dualopt.toy.x_f__mutmut_1", "dualopt.toy.x_f__mutmut_3"]]


def test_a_score_short_of_one_never_prints_as_100_percent():
    # 2241 killed of 2242 (one survivor) would print as 100.0 % rounded to the nearest
    assert ms.percent(2241 / 2242) == "99.9%" and ms.percent(1.0) == "100.0%" and ms.percent(0.5) == "50.0%"
    assert ms.percent(float("nan")) == "nan"


def test_listed_kinds_are_scored_both_ways():
    codes = {"m.x_f__mutmut_1": 1, "m.x_f__mutmut_2": 0, "m.x_f__mutmut_3": 0, "m.x_f__mutmut_4": 0,
             "m.x_f__mutmut_5": 1, "m.x_f__mutmut_6": None, "m.x_f__mutmut_7": 33}
    kinds = {"m.x_f__mutmut_3": "equivalent", "m.x_f__mutmut_4": "numpy-form-only", "m.x_f__mutmut_5": "round-off",
             "m.x_f__mutmut_6": "round-off", "m.x_f__mutmut_7": "numpy-form-only"}
    r = ms.count(codes, kinds)
    assert r["equivalent"] == 5 and r["listed"] == {"equivalent": 1, "numpy-form-only": 2, "round-off": 2,
                                                    "compile-error": 0}
    assert r["score"] == 1 / 2  # every listed mutant left out: 1 killed, 1 survived
    # strict: the two numpy-form-only survivors count as survivors, the killed round-off one as killed, the
    # unchecked one not at all, the equivalent one stays out
    assert r["strict"] == 2 / 5
    assert ms.count(codes, set(kinds))["strict"] == 1 / 2  # names only: all equivalent, both scores agree


def test_error_free_deselects_exactly_the_closed_loop_tests_it_names():
    # by node id: each named test with all its parametrisations, and no other test (a -k substring of a name
    # had also left out a fast unit test whose name contained one of them)
    args = ms.PYTEST_ARGS["error_free"]
    assert "-k" not in args and args == ms.deselect_args(ms.DESELECT["error_free"])

    def collected(extra):
        out = subprocess.run([sys.executable, "-m", "pytest", "--co", "-q", "-p", "no:cacheprovider", "-n", "0",
                              *ms.MODULES["error_free"], *extra], capture_output=True, text=True, cwd=ROOT,
                             timeout=120)
        assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
        return {x for x in out.stdout.splitlines() if "::" in x}

    every, kept = collected([]), collected(args)
    left_out = every - kept
    assert {x.split("[")[0] for x in left_out} == set(ms.DESELECT["error_free"])
    assert len(kept) > 40  # the fast unit tests stay


def test_scratch_config_keeps_the_suites_warning_filters():
    cfg = tomllib.loads(ms._scratch_pyproject("weights", ["tests/test_mutation_weights.py"]))
    with open(ROOT / "pyproject.toml", "rb") as f:
        suite = tomllib.load(f)["tool"]["pytest"]["ini_options"]["filterwarnings"]
    assert suite and cfg["tool"]["pytest"]["ini_options"]["filterwarnings"] == suite
    assert cfg["tool"]["mutmut"]["only_mutate"] == ["dualopt/weights.py"]


def _tree(tmp_path, module):
    """A copy of the files a module's fingerprint reads."""
    root = tmp_path / "repo"
    for rel in [f"dualopt/{module}.py", *ms.MODULES[module]]:
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_bytes((ROOT / rel).read_bytes())
    return root


def test_record_and_status_say_when_a_score_is_no_longer_current(tmp_path, monkeypatch, capsys):
    """A full pass is recorded with the hashes of its source and tests; --status then says "current" until
    either is edited or the selection changes; a partial pass is never recorded."""
    root = _tree(tmp_path, "weights")
    monkeypatch.setattr(ms, "ROOT", root)
    (root / "scripts").mkdir()
    monkeypatch.setattr(ms, "RECORD", root / "scripts" / "mutation_scores.json")
    r = {"module": "weights", "score": 0.99, "strict": 0.98, "killed": 99, "survived": 1, "no_tests": 0,
         "timeout": 0, "equivalent": 3, "listed": {"equivalent": 3}, "not_checked": 0}
    assert ms.record("weights", dict(r, not_checked=2), None).startswith("not recorded")
    assert ms.record("weights", r, ["x_schedule_core"]).startswith("not recorded")
    assert not ms.RECORD.exists()
    assert ms.record("weights", r, None) == "recorded in scripts/mutation_scores.json"
    assert ms.print_status(["weights"]) == 0
    assert capsys.readouterr().out.splitlines()[0].endswith(": current")
    src = root / "dualopt" / "weights.py"
    src.write_text(src.read_text() + "\n# edited\n")
    assert ms.print_status(["weights"]) == 1
    assert "source changed since: run it again" in capsys.readouterr().out
    assert ms.print_status(["references"]) == 1 and "never recorded" in capsys.readouterr().out
    other = _tree(tmp_path / "kept", "weights")  # a kept directory that ran on the unedited source
    assert ms.record("weights", r, None, scratch=other).startswith("not recorded: the kept directory")
