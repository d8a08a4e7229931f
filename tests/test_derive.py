"""derive: drift check, determinism, headers, the printed-vs-derived table."""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
import sympy

from derive import build, codegen, errata, printed
from derive.topics import derive_all

ROOT = build.ROOT


def _run(*args, env=None, cwd=ROOT):
    e = dict(os.environ)
    e.update(env or {})
    return subprocess.run([sys.executable, "-m", "derive", *args], cwd=cwd, env=e,
                          capture_output=True, text=True, timeout=120)


def test_check_passes_on_committed_tree():
    """``--check`` in a fresh process under its own hash seed. The numba target is left to
    tests/test_golden.py (the same ``numba_results`` on the committed kernels, ~11 s of compiling);
    that ``--check`` runs it is :func:`test_check_runs_the_numba_target_unless_told_not_to`."""
    r = _run("--check", "--no-numba", env={"PYTHONHASHSEED": "4242"})
    assert r.returncode == 0, r.stdout + r.stderr
    assert "numpy" in r.stdout and "c99" in r.stdout and "numba" not in r.stdout.split("checked:")[-1]
    # how long --check takes is a benchmark's business, not a test's: a loaded machine fails any bound


def test_check_runs_the_numba_target_unless_told_not_to(monkeypatch, derived_files):
    calls = []
    monkeypatch.setattr(build, "numba_results", lambda mods, golds, text, target: calls.append(target) or [])
    kernels = {f"{build.GEN_DIR}/{build.KERNELS}.py"}
    golds = {t: st.parsed for t, st in build.golden_state(ROOT).items()}
    build.target_results(dict(derived_files), golds, c_check=False, only=kernels)
    assert calls == ["numba"]
    build.target_results(dict(derived_files), golds, c_check=False, only=kernels, numba_check=False)
    assert calls == ["numba"]


def test_check_fails_with_diff_after_tampering(committed_copy, derived_files):
    # the copy holds the committed golden vectors and accuracy table, so its derivation is this
    # checkout's (derived_files); the subprocess below derives it afresh from the copy
    tmp_path, files = committed_copy, dict(derived_files)
    assert build.check(tmp_path, files)[0]
    target = tmp_path / "dualopt/_generated/dual_projection.py"
    text = target.read_text()
    target.write_text(text.replace("2*b1", "3*b1", 1))
    (tmp_path / "dualopt/_generated/dual_ls.py").unlink()
    r = _run("--check", "--no-numba", "--root", str(tmp_path))
    assert r.returncode == 1
    assert "--- a/dualopt/_generated/dual_projection.py" in r.stdout
    assert "+++ b/dualopt/_generated/dual_projection.py" in r.stdout
    assert "-" in r.stdout and "3*b1" in r.stdout
    assert "a/dualopt/_generated/dual_ls.py" in r.stdout
    # --write repairs the copy, and only the copy
    changed = build.write(tmp_path, files)
    assert sorted(changed) == ["dualopt/_generated/dual_ls.py",
                               "dualopt/_generated/dual_projection.py"]
    assert build.check(tmp_path, files)[0]
    assert build.check(ROOT, files)[0]


def test_deterministic_in_process(derived_files):
    """Two fresh derivations (caches cleared) give the same bytes."""
    from derive import errata as er
    from derive import topics

    first = dict(derived_files)
    for fn in list(topics.TOPICS.values()) + [topics._taylor, topics.closed_form_costs,
                                              topics.learning_bound_square, er.comparisons,
                                              er.render_table]:
        fn.cache_clear()
    assert build.generate() == first


@pytest.mark.slow
def test_deterministic_across_processes(tmp_path):
    """--write into an empty root under hash seed 1 gives the committed tree: the same code, golden vectors
    and harness, byte for byte apart from the lines that record the sympy/mpmath version. The committed tree
    was written under another (random) seed, and test_check_passes_on_committed_tree derives it again
    under seed 4242. The committed accuracy table is copied in: it stays current exactly when the recomputed
    vectors equal the committed ones (its fingerprint), and remeasuring it (numba, C, mpmath) would cost a
    minute."""
    (tmp_path / "derive").mkdir()
    shutil.copyfile(ROOT / "derive" / "ACCURACY.md", tmp_path / "derive" / "ACCURACY.md")
    r = _run("--write", "--root", str(tmp_path), env={"PYTHONHASHSEED": "1"})
    assert r.returncode == 0, r.stderr
    assert "wrote derive/ACCURACY.md" not in r.stdout  # the vectors came out as committed: table current
    files = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file())
    assert f"{build.GEN_DIR}/{build.C_STEM}.c" in {str(f) for f in files}
    assert any(str(f).startswith(f"{build.GEN_DIR}/golden/") for f in files)
    for rel in files:
        fresh, committed = (tmp_path / rel).read_text(encoding="utf-8"), (ROOT / rel).read_text(encoding="utf-8")
        assert build._without_versions(fresh) == build._without_versions(committed), rel


def test_headers_and_hashes(derived_files):
    files = derived_files
    for m in derive_all():
        text = files[f"dualopt/_generated/{m.name}.py"]
        head = text.splitlines()[:4]
        assert head[0] == f"# Generated by {m.generator} -- DO NOT EDIT."
        assert head[2] == f"# sympy {sympy.__version__}"
        assert head[3].endswith(codegen.input_hash(m.inputs))
        assert "import sympy" not in text
        for f in m.funcs:
            assert f"def {f.name}(" in text
            assert f.equations.split(",")[0].split("-")[0].strip() in text
    for ext in ("h", "c"):
        t = files[f"dualopt/_generated/{build.C_STEM}.{ext}"]
        assert t.startswith("// Generated by derive.codegen.render_c -- DO NOT EDIT.")
    for rel, text in files.items():
        assert "/work/" not in text and "/home/" not in text, rel


def test_no_sympy_at_runtime():
    code = (
        "import sys, importlib\n"
        "import dualopt._generated as g\n"
        "for n in g.MODULES: importlib.import_module('dualopt._generated.' + n)\n"
        "print('sympy' in sys.modules)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "False"


def test_contract_signatures():
    """Names and argument order other modules code against."""
    import inspect

    from dualopt._generated import (closed_forms, dual_gain, dual_ls, dual_minmax,
                                    dual_pole_placement, dual_projection, dual_taylor)

    def sig(fn):
        return list(inspect.signature(fn).parameters)

    P5 = ["b1", "free_err", "alpha", "lam", "M"]
    for fn in ("cost", "dcost", "d2cost"):
        assert sig(getattr(dual_projection, fn)) == ["u"] + P5
    assert sig(dual_projection.quintic) == P5 == sig(dual_projection.bounds)
    L7 = ["b1", "free_err", "alpha", "lam", "P_bb", "Pbc_z", "zPccz"]
    for fn in ("cost", "dcost", "d2cost"):
        assert sig(getattr(dual_ls, fn)) == ["u"] + L7
    assert sig(dual_ls.quintic) == L7 == sig(dual_ls.bounds)
    assert sig(dual_gain.cost) == ["u"] + P5 and sig(dual_gain.quintic) == P5
    for fn in ("coefficients", "quadratic", "law"):
        assert sig(getattr(dual_taylor, fn)) == P5
    assert sig(dual_minmax.crossing_poly) == P5
    assert sig(dual_minmax.vc)[0] == "u" and sig(dual_minmax.v1)[0] == "u"
    S5 = ["s1", "s0", "alpha", "lam", "M"]
    for fn in ("stationarity", "cost", "dcost"):
        assert sig(getattr(dual_pole_placement, fn)) == ["u"] + S5
    assert sig(dual_pole_placement.quintic) == S5 == sig(dual_pole_placement.bounds)
    cf = closed_forms
    assert sig(cf.weighted_one_step) == ["b1", "free_err", "alpha"]
    assert sig(cf.one_step_ahead) == ["b1", "free_err"]
    assert sig(cf.cautious) == ["b1", "free_err", "P_bb", "Pbc_z"]
    assert sig(cf.goodwin) == ["b1", "free_err", "alpha", "lam", "P_bb", "Pbc_z"]
    assert sig(cf.goodwin_curvature) == ["b1", "alpha", "lam", "P_bb"]
    assert sig(cf.padilla) == ["b1", "free_err", "lam", "P_bb", "Pbc_z"]
    assert sig(cf.plant_model) == ["b1", "Cz_p", "Cz_m", "y_ref", "alpha", "lam"]
    assert sig(cf.wittenmark_cost) == ["u"] + L7 == sig(cf.wittenmark_dcost)
    for q in ("weighted_one_step", "cautious", "goodwin", "padilla", "taylor"):
        assert callable(getattr(cf, f"{q}_quadratic"))


# --------------------------------------------------------------------------- errata table


@pytest.mark.parametrize("c", errata.comparisons(), ids=lambda c: c.key)
def test_printed_vs_derived_outcome(c):
    pv = errata.evaluate(c.printed, c.point)
    dv = errata.evaluate(c.derived, c.point)
    same = all(abs(complex(a) - complex(b)) <= 1e-12 * max(1.0, abs(complex(b)))
               for a, b in zip(pv, dv))
    assert same != c.differs, (c.key, pv, dv)


def test_known_slips_listed():
    diffs = {c.key.split(" ")[0] for c in errata.comparisons() if c.differs}
    for eq in ("(2.6')", "(3.15)", "(3.21)", "(4.9)", "(3.24)", "(3.35)", "(3.5)", "(3.6)",
               "(5.3)", "(5.7)", "(5.13)", "(5.18)"):
        assert eq in diffs, eq


def test_agreeing_forms_agree_symbolically():
    """Rows marked as agreeing are identities, not just equal at one point."""
    for c in errata.comparisons():
        if c.differs or c.key.startswith(("(4.11)", "(3.25)", "(3.24)")):
            continue
        for a, b in zip(errata._as_tuple(c.printed), errata._as_tuple(c.derived)):
            assert sympy.cancel(sympy.sympify(a) - sympy.sympify(b)) == 0, c.key


def test_rls_update_identity_matrix():
    """(2.6') vs (5.2) on a symbolic 2x2 P: only the '-' sign inverts P^-1 + h h'."""
    p11, p12, p22, h1, h2 = sympy.symbols("p11 p12 p22 h1 h2", real=True)
    P = sympy.Matrix([[p11, p12], [p12, p22]])
    h = sympy.Matrix([h1, h2])
    d = 1 + (h.T * P * h)[0]
    minus = P - P * h * h.T * P / d
    plus = P + P * h * h.T * P / d
    target = P.inv() + h * h.T
    assert sympy.simplify(minus * target - sympy.eye(2)) == sympy.zeros(2)
    assert sympy.simplify(plus * target - sympy.eye(2)) != sympy.zeros(2)
    assert printed.PRINTED["(2.6') P update"].has(printed.p_s)


def test_table_committed_and_mentions_counterexamples(derived_files):
    text = (ROOT / "derive/PRINTED_VS_DERIVED.md").read_text()
    assert text == derived_files["derive/PRINTED_VS_DERIVED.md"]
    assert "does NOT bracket" in text


def test_cli_has_subcommand_hook(monkeypatch):
    from derive import __main__ as cli

    calls = []

    def configure(p: argparse.ArgumentParser) -> None:
        p.add_argument("--x", default="1")

    monkeypatch.setitem(cli.SUBCOMMANDS, "dummy", (configure, lambda a: calls.append(a.x) or 0))
    assert cli.main(["dummy", "--x", "7"]) == 0
    assert calls == ["7"]
    assert cli.build_parser().parse_args(["--check"]).check


def test_generated_init_lists_modules():
    import dualopt._generated as g

    assert set(g.MODULES) == {m.name for m in derive_all()}
    np.testing.assert_equal(len(g.MODULES), 7)


def test_write_goes_through_the_shared_atomic_writer(tmp_path, monkeypatch):
    """``derive --write`` writes like every other writer (dualopt.atomic): mode from the umask,
    ``\\n`` line ends, and a write that fails leaves the old file and no temporary."""
    from dualopt import atomic

    p = tmp_path / "gen" / "mod.py"
    build.write_text_atomic(p, "a = 1\n")
    assert p.read_bytes() == b"a = 1\n"
    assert p.stat().st_mode & 0o777 == 0o666 & ~atomic._umask()  # mkstemp's 0600 would not be readable by others

    def fail(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(atomic.os, "replace", fail)
    with pytest.raises(OSError, match="disk full"):
        build.write_text_atomic(p, "a = 2\n")
    assert p.read_text() == "a = 1\n"
    assert sorted(x.name for x in p.parent.iterdir()) == ["mod.py"]
