"""Golden vectors (derive/golden.py): every target against them, and the semantic check.

The committed vectors under dualopt/_generated/golden/ hold high-precision values of the
symbolic expressions; here the numpy modules, the scalar kernels (plain and numba-compiled)
and the C99 library (through the generated harness, strict C99 flags) must reproduce them
within :data:`derive.golden_check.BOUND`, and ``python -m derive --check`` must tell its
three outcomes apart.  Nothing here evaluates in high precision except a small spot check.
"""

from __future__ import annotations

import importlib
import math
import shutil
import subprocess

import numpy as np
import pytest

from derive import build
from derive import golden as G
from derive import golden_check as GC
from derive.topics import derive_all

ROOT = build.ROOT
GEN = ROOT / build.GEN_DIR
MODS = build.golden_modules()


@pytest.fixture(scope="module")
def state():
    return build.golden_state(ROOT)


@pytest.fixture(scope="module")
def golds(state):
    return {t: st.parsed for t, st in state.items()}


def _assert_all_ok(results, n_expected):
    assert len(results) == n_expected
    bad = [r for r in results if not r.ok]
    assert not bad, GC.format_table(bad)


def test_every_topic_has_current_vectors(state):
    assert set(state) == {m.name for m in MODS}
    for t, st in state.items():
        assert st.stale is None, (t, st.stale)
        g = st.parsed
        assert g.header["generator"] == G.GENERATOR
        assert g.header["sympy"] and g.header["mpmath"]
        # every function has random cases and edge cases
        by = g.by_func()
        m = next(m for m in MODS if m.name == t)
        assert set(by) == {f.name for f in m.funcs}
        for f, cs in by.items():
            labels = {c.label for c in cs}
            assert sum(lb.startswith("random-") for lb in labels) == G.N_RANDOM, (t, f)
            assert "base" in labels and len(labels) > G.N_RANDOM + 3, (t, f)
            for c in cs:
                assert all(len(v.replace("-", "").split("e")[0].replace(".", "")) >= G.DIGITS
                           for v in c.values if v not in ("0", "inf", "-inf")), (t, f, c)


def test_vector_files_are_small():
    total = sum((ROOT / build.golden_rel(m.name)).stat().st_size for m in MODS)
    assert total < 400_000, total
    assert (GEN / f"{GC.HARNESS}.c").stat().st_size < 800_000


def test_numpy_modules_reproduce_vectors(golds):
    res = []
    for m in MODS:
        mod = importlib.import_module(f"dualopt._generated.{m.name}")
        res += GC.numpy_results(m, golds[m.name], mod)
    _assert_all_ok(res, sum(len(m.funcs) for m in MODS))


def test_scalar_kernels_reproduce_vectors(golds):
    from dualopt._generated import kernels

    res = []
    for m in derive_all():
        res += GC.scalar_results(m, golds[m.name], lambda n: getattr(kernels, n), "kernels")
    _assert_all_ok(res, len(kernels.__all__))


def test_numba_compiled_kernels_reproduce_vectors_and_catch_a_changed_kernel(golds):
    """The kernels compiled with numba as ``derive --check`` does (one compile, ~6 s): all pass,
    except one kernel whose formula was changed in the text handed to the compiler."""
    pytest.importorskip("numba")
    text = (GEN / "kernels.py").read_text(encoding="utf-8")
    fn = "def dual_projection_cost("
    head, tail = text.split(fn, 1)
    body, rest = tail.split("\n\n\n", 1)
    assert "b1*u" in body
    changed = head + fn + body.replace("b1*u", "1.0000001*b1*u", 1) + "\n\n\n" + rest
    res = GC.numba_results(derive_all(), golds, changed)
    assert len(res) == len(GC.load_module(text, "k").__all__)
    assert {(r.topic, r.func) for r in res if not r.ok} == {("dual_projection", "cost")}
    assert all(r.target == "numba" for r in res)


needs_cc = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not found")


def _harness(tmp_path, c_source=None):
    """Compile the committed harness and C library with the strict flags; run it."""
    stem = build.C_STEM
    for name in (f"{stem}.h", f"{GC.HARNESS}.c"):
        shutil.copyfile(GEN / name, tmp_path / name)
    src = c_source if c_source is not None else (GEN / f"{stem}.c").read_text()
    (tmp_path / f"{stem}.c").write_text(src)
    exe = tmp_path / "harness"
    cmd = ["gcc", *GC.C_FLAGS, "-O2", str(tmp_path / f"{GC.HARNESS}.c"),
           str(tmp_path / f"{stem}.c"), "-o", str(exe), "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return subprocess.run([str(exe)], capture_output=True, text=True, timeout=60)


@needs_cc
def test_c_harness_strict_c99_passes(tmp_path, golds):
    r = _harness(tmp_path)
    assert r.returncode == 0, r.stdout
    assert r.stdout.splitlines()[-1] == "PASS"
    res = GC.parse_harness_output(r.stdout, golds)
    _assert_all_ok(res, sum(len(m.funcs) for m in derive_all()))


@needs_cc
def test_c_harness_catches_a_changed_formula(tmp_path, golds):
    src = (GEN / f"{build.C_STEM}.c").read_text()
    fn = "double dualopt_dual_projection_cost("
    head, tail = src.split(fn, 1)
    body, rest = tail.split("\n}\n", 1)
    body = body.replace("pow(b1*u", "pow(1.0000001*b1*u", 1)
    r = _harness(tmp_path, head + fn + body + "\n}\n" + rest)
    assert r.returncode == 1
    assert r.stdout.splitlines()[-1] == "FAIL"
    bad = [x for x in GC.parse_harness_output(r.stdout, golds) if not x.ok]
    assert [(x.topic, x.func) for x in bad] == [("dual_projection", "cost")]


def test_scaled_error_rules():
    want = np.array([1.0, np.inf, 0.0, 0.0, 2.0])
    scale = np.array([1.0, np.inf, 0.0, 1.0, 4.0])
    got = np.array([1.0 + 1e-12, np.inf, 1e-300, 1e-3, np.nan])
    err = G.scaled_error(got, want, scale)
    assert err[0] == pytest.approx(1e-12, rel=1e-3)
    assert err[1] == 0.0  # an exact infinity met
    assert err[2] == np.inf  # a locally constant zero must be exact
    assert err[3] == pytest.approx(1e-3)  # a zero crossing: absolute, scaled
    assert err[4] == np.inf  # NaN
    assert G.scaled_error(np.array([-np.inf]), np.array([np.inf]), np.array([np.inf]))[0] == np.inf


def test_spot_check_high_precision(golds):
    """A few committed values recomputed from the symbolic expressions (mpmath)."""
    for m in MODS:
        funcs = {f.name: f for f in m.funcs}
        g = golds[m.name]
        for c in (g.cases[0], g.cases[-1]):
            got = G.hp_values(funcs[c.func], c.inputs)
            with G.mpmath.workdps(60):
                for v, want in zip(got, c.values):
                    w = G.mpmath.mpf(want)
                    assert v == w or abs(v - w) <= G.mpmath.mpf(10) ** -38 * abs(w), (m.name, c)


def test_high_precision_rejects_poles():
    m = next(m for m in MODS if m.name == "closed_forms")
    f = next(f for f in m.funcs if f.name == "one_step_ahead")
    with pytest.raises(G.NotReal):
        G.hp_values(f, (0.0, 1.0))  # b1 = 0: -free_err/b1


def test_render_parse_roundtrip(state):
    for st in state.values():
        assert G.render(st.parsed) == st.text
    with pytest.raises(ValueError, match="column line"):
        G.parse("# nothing\n", "x")


# --------------------------------------------------------------------------- semantic check


def _edit(path, old, new, count=1):
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, count))


def test_check_identical_and_version_lines(committed_copy):
    root = committed_copy
    res = build.semantic_check(root, c_check=False, numba_check=False)
    assert res.status == build.IDENTICAL, res.summary
    # another sympy/mpmath version recorded in the headers: still identical, not a failure
    for p in list((root / build.GEN_DIR).rglob("*.py")) + list((root / G.GOLDEN_DIR).glob("*.csv")):
        text = p.read_text()
        text = text.replace(f"# sympy {G.sympy.__version__}\n", "# sympy 1.13.3\n")
        p.write_text(text.replace(f"# mpmath {G.mpmath.__version__}\n", "# mpmath 1.2.1\n"))
    res = build.semantic_check(root, c_check=False, numba_check=False)
    assert res.status == build.IDENTICAL, res.summary
    assert "only sympy/mpmath version lines differ" in res.summary
    assert "# sympy 1.13.3" in res.diff


def test_check_harmless_text_change(committed_copy):
    root = committed_copy
    p = root / build.GEN_DIR / "dual_projection.py"
    _edit(p, "_t0 = ", "_t0 = +")  # same value, different text
    res = build.semantic_check(root, c_check=False, numba_check=False)
    assert res.status == build.HARMLESS, res.summary
    assert "harmless" in res.summary and len(res.summary.splitlines()) == 1
    assert "a/dualopt/_generated/dual_projection.py" in res.diff
    assert any(r.target == "numpy (committed)" for r in res.results)


def test_check_value_changed_names_function_and_input(committed_copy, capsys):
    root = committed_copy
    _edit(root / build.GEN_DIR / "dual_ls.py", "2*Pbc_z", "2.001*Pbc_z")
    from derive.__main__ import main  # in this process: the CLI's entry is run in a subprocess by test_derive

    rc = main(["--check", "--no-c", "--no-numba", "--root", str(root)])
    out, err = capsys.readouterr()
    assert rc == build.VALUE_CHANGED, out + err
    assert err.strip().count("\n") == 0 and "VALUES CHANGED" in err
    rows = [ln for ln in out.splitlines() if ln.startswith("numpy (committed)")]
    assert rows and all("dual_ls." in ln for ln in rows)
    assert any("(" in ln and ")" in ln for ln in rows)  # the worst input is shown


def test_check_changed_golden_value(committed_copy):
    root = committed_copy
    p = root / build.golden_rel("dual_taylor")
    lines = p.read_text().splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith("law,base,"))
    parts = lines[i].split(",")
    v = parts[3]
    parts[3] = repr(float(v) * (1 + 1e-9))
    lines[i] = ",".join(parts)
    p.write_text("\n".join(lines) + "\n")
    res = build.semantic_check(root, c_check=False, numba_check=False)
    assert res.status == build.VALUE_CHANGED
    assert {(r.topic, r.func) for r in res.failing} == {("dual_taylor", "law")}
    assert {r.target for r in res.failing} == {"numpy", "kernels"}


def test_stale_vectors_detected_without_high_precision(committed_copy):
    root = committed_copy
    p = root / build.golden_rel("dual_minmax")
    _edit(p, "sha256 of the evaluated expressions: ", "sha256 of the evaluated expressions: 0")
    st = build.golden_state(root)
    assert st["dual_minmax"].stale == "expressions hash differs"
    res = build.semantic_check(root, c_check=False, numba_check=False)
    assert res.status == build.HARMLESS  # values still reproduced
    assert any("dual_minmax" in n and "--write" in n for n in res.notes)
    (root / build.golden_rel("dual_gain")).unlink()
    res = build.semantic_check(root, c_check=False, numba_check=False)
    assert res.status == build.VALUE_CHANGED
    assert "golden dual_gain missing" in res.summary


def test_write_keeps_current_vectors_without_recomputing(committed_copy, monkeypatch):
    root = committed_copy
    monkeypatch.setattr(G, "compute", lambda m: pytest.fail(f"recomputed {m.name}"))
    assert build.write(root) == []
    assert not any(p.name.endswith(".tmp") for p in root.rglob("*"))


def test_bound_is_meaningful():
    """The bound separates rounding (measured ~1e-16) from a relative change of 1e-9."""
    assert 1e-15 < GC.BOUND < 1e-9
    assert math.isclose(GC.BOUND, 1e-11)


# --------------------------------------------------------------------------- accuracy table


def test_accuracy_table_is_current_and_stale_check_works(tmp_path, derived_files):
    from derive import golden_accuracy as A

    files = dict(derived_files)  # nothing is stale (test_every_topic_has_current_vectors): no recompute
    assert build.accuracy_state(ROOT, files).stale is None
    text = (ROOT / A.DOC).read_text()
    for m in MODS:
        for f in m.funcs:
            assert f"| {m.name}.{f.name} |" in text
    assert "## Better-conditioned forms (before / after)" in text
    other = dict(files)  # other numpy code than the table was measured on
    rel = f"{build.GEN_DIR}/dual_minmax.py"
    other[rel] = other[rel].replace("_t0 = ", "_t0 = +", 1)
    assert build.accuracy_state(ROOT, other).stale
    for rel in (f"{build.GEN_DIR}/{build.KERNELS}.py", f"{build.GEN_DIR}/{build.C_STEM}.c"):
        other = dict(files)  # other kernels or C code: every target is in the table, so it is stale too
        other[rel] = other[rel].replace("_t0", "_t00")
        assert build.accuracy_state(ROOT, other).stale, rel
    for t in A.OTHER_TARGETS:  # every target measured, in ULPs, not only numpy
        section = text.split(f"### Target {t}\n", 1)[1].split("\n## ", 1)[0].split("\n### ", 1)[0]
        if "Not measured" not in section:
            assert sum(f"| {m.name}.{f.name} |" in section for m in derive_all() for f in m.funcs) == \
                sum(len(m.funcs) for m in derive_all()), t
    assert A.stale_reason(None, "0" * 64) == "missing"
    assert A.stale_reason(text.replace("fingerprint: ", "fingerprint: x"), "0" * 64)


@needs_cc
def test_c_evaluator_gives_the_harness_values(golds):
    """The C program that measures the C target at any point (derive/ACCURACY.md) returns the C
    library's values: within the bound of the golden values at their inputs."""
    mods = derive_all()
    req = []
    for m in mods[:2]:
        by = golds[m.name].by_func()
        req += [(m.name, f.name, np.array([c.inputs for c in by[f.name]])) for f in m.funcs]
    got = GC.c_evaluations((GEN / f"{build.C_STEM}.c").read_text(), (GEN / f"{build.C_STEM}.h").read_text(),
                           build.C_STEM, mods, req)
    for topic, func, x in req:
        cases = golds[topic].by_func()[func]
        want, scale = G.want_arrays(cases)
        assert got[(topic, func)].shape == want.shape
        assert G.scaled_error(got[(topic, func)], want, scale).max() <= GC.BOUND, (topic, func)


def test_rewritten_forms_are_identities_and_listed():
    from derive.golden_conditioning import REWRITTEN

    text = (ROOT / "derive/ACCURACY.md").read_text()
    assert ("dual_gain", "quintic") in REWRITTEN and ("closed_forms", "wittenmark_P_next") in REWRITTEN
    from derive.golden_conditioning import positive_identity

    assert ("dual_projection", "bounds") in REWRITTEN and ("dual_pole_placement", "bounds") in REWRITTEN
    for (topic, func), rw in REWRITTEN.items():
        assert f"| {topic}.{func} | {rw.why} |" in text
        if rw.part is not None:  # one subexpression replaced by an equal one (for positive symbols)
            old, new = rw.part
            assert positive_identity(old, new) and not positive_identity(old, new + 1e-9)
            assert tuple(b.xreplace({old: new}) for b in rw.before) == rw.after
            continue
        for b, a in zip(rw.before, rw.after):
            assert G.sympy.cancel(b - a.doit()) == 0


# --------------------------------------------------------------------------- export


def test_export_json_and_csv(tmp_path, golds):
    import csv
    import json

    from derive import golden_export

    paths = golden_export.export(tmp_path / "out", ["dual_ls"])
    g = golds["dual_ls"]
    assert sorted(p.name for p in paths) == sorted(
        ["dual_ls.json"] + [f"dual_ls.{f}.csv" for f in g.signatures])
    doc = json.loads((tmp_path / "out/dual_ls.json").read_text())
    assert doc["header"]["input_hash"] == g.header["input_hash"]
    assert doc["bound"] == GC.BOUND
    bounds = doc["functions"]["bounds"]
    assert bounds["args"] == list(g.signatures["bounds"][0])
    want = [c for c in g.cases if c.func == "bounds"]
    assert [c["inputs"] for c in bounds["cases"]] == [list(c.inputs) for c in want]
    assert [c["values"] for c in bounds["cases"]] == [list(c.values) for c in want]
    rows = list(csv.DictReader((tmp_path / "out/dual_ls.bounds.csv").open()))
    assert len(rows) == len(want)
    assert float(rows[0]["b1"]) == want[0].inputs[0] and rows[0]["u_pol"] == want[0].values[0]
    # a port checks itself against the export: the numpy module passes, a perturbed one fails
    from dualopt._generated import dual_ls

    x = [[float(r[a]) for a in bounds["args"]] for r in rows]
    got = np.stack(dual_ls.bounds(*np.array(x).T), axis=-1)
    w = np.array([[float(v) for v in c["values"]] for c in bounds["cases"]])
    s = np.array([[float(v) for v in c["scales"]] for c in bounds["cases"]])
    assert G.scaled_error(got, w, s).max() <= doc["bound"]
    assert G.scaled_error(got * (1 + 1e-9), w, s).max() > doc["bound"]


def _cli(capsys, *args):
    """``python -m derive ARGS`` in-process: (exit status, stdout, stderr)."""
    from derive.__main__ import main

    try:
        rc = main(list(args))
    except SystemExit as exc:  # argparse
        rc = exc.code
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_cli_golden_bad_input_one_line_exit_2(tmp_path, capsys):
    rc, _, err = _cli(capsys, "golden", "--out", str(tmp_path), "--topic", "no_such_topic")
    assert rc == 2 and err.count("\n") == 1 and "no_such_topic" in err
    f = tmp_path / "a_file"
    f.write_text("")
    rc, _, err = _cli(capsys, "golden", "--out", str(f))
    assert rc == 2 and err.count("\n") == 1 and "not a directory" in err
    rc, _, err = _cli(capsys, "golden", "--out", str(f / "sub"))
    assert rc == 2 and err.count("\n") == 1 and "--out" in err and "cannot create or write" in err
    rc, _, err = _cli(capsys, "golden")
    assert rc == 2 and err.count("\n") == 1 and "--out" in err
    rc, _, err = _cli(capsys, "--check", "--root", str(tmp_path / "missing"))
    assert rc == 2 and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == [f]  # nothing written
    rc, out, err = _cli(capsys, "golden", "--out", str(tmp_path / "ok"), "--topic", "dual_minmax")
    assert rc == 0, err
    assert (tmp_path / "ok/dual_minmax.json").exists() and "wrote" in out
