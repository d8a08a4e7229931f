"""The equation ledger (issue 9): schema, coverage of the thesis, every check, ERRATA.md freshness.

The expected equation ids are built by scanning ``../shared/thesis.md`` (relative
to the repository root) for equation tags ``(N.M[letter][']``) that follow
``\\dots``, ``...``, ``\\quad``/``\\qquad`` or a ``$`` between "Chapter Two" and
"Chapter 8" (see :data:`derive.ledger.TAG_RE`); references in running text
("see (4.10)") are not preceded by those and are not counted.  The coverage test
is skipped, with a reason, when the thesis is not there.
"""

from __future__ import annotations

import functools
from pathlib import Path

import pytest

from derive import ledger
from derive.ledger import common
from derive.ledger.common import CHECKS, run_check

ROOT = Path(__file__).resolve().parents[1]
THESIS = ROOT / ledger.THESIS_REL

ENTRIES = ledger.load()
IDS = [e.id for e in ENTRIES]


@functools.cache
def _result(eid: str) -> ledger.Result:
    """Entry ``eid``'s check, run once per test process (the status test, the ERRATA.md and the printed-field
    tests read the same results; each check is deterministic)."""
    return ledger.run_entry(ENTRIES[IDS.index(eid)])


def _run_all() -> list:
    """:func:`derive.ledger.run_all` on a fresh load, from the results of :func:`_result`."""
    entries = ledger.load()
    for e in entries:
        e.result = _result(e.id)
    return entries


def test_schema():
    assert ledger.validate(ENTRIES) == []
    assert len(IDS) == len(set(IDS))


def test_checks_registered():
    for e in ENTRIES:
        if e.get("check"):
            assert e["check"].partition(":")[0] in CHECKS, e.id


@pytest.mark.skipif(not THESIS.exists(), reason=f"thesis not found at {ledger.THESIS_REL} (relative to the repo root)")
def test_every_numbered_equation_present():
    expected = ledger.expected_ids(THESIS)
    assert len(expected) > 150, "tag scan found too few equations"
    numbered = {e.id for e in ENTRIES if not e.get("unnumbered")}
    assert sorted(set(expected) - numbered, key=ledger.sort_key) == []
    assert sorted(numbered - set(expected), key=ledger.sort_key) == []


@pytest.mark.parametrize("eid", IDS)
def test_check_status_matches_ledger(eid):
    e = ENTRIES[IDS.index(eid)]
    r = _result(eid)
    assert r.status == e["status"], f"({eid}) computed {r.status}, ledger {e['status']}: {r.detail}"
    if e["status"] in ("erratum", "fails"):
        assert r.input and r.printed_value and r.derived_value, f"({eid}) needs a concrete input with both values"


def test_errata_md_not_stale(tmp_path):
    out = tmp_path / "ERRATA.md"
    entries = _run_all()
    out.write_text(ledger.render(entries), encoding="utf-8")
    committed = (ROOT / "derive" / "ERRATA.md").read_text(encoding="utf-8")
    assert out.read_text(encoding="utf-8") == committed, "derive/ERRATA.md is stale: run `python -m derive ledger`"


def test_cli_only(capsys):
    import argparse

    rc = ledger.main(argparse.Namespace(out=None, only="2.6',3.22"))
    assert rc == 0
    assert "(2.6') erratum ok" in capsys.readouterr().out


def test_run_check_unknown():
    with pytest.raises(KeyError):
        run_check("no_such_check")


def test_every_printed_field_is_compared():
    """A ``printed`` field is read by its check or equals S's transcription (derive/printed.py)."""
    entries = _run_all()
    assert ledger.printed_problems(entries) == []
    assert sum(bool(e.get("printed")) for e in entries) >= 25


def test_a_changed_printed_field_is_caught():
    """Change one printed field compared with S's transcription and one read by its check."""
    common.register_printed({"3.12": "-(Cz + y_ref)/b1"})
    try:
        assert common.printed_use("3.12", "s_compare:(3.12) one-step-ahead").startswith("differs")
    finally:
        ledger.load()  # restores the fields
    common.register_printed({"3.19": "e - hh*e/(2 + hh)"})
    try:
        assert CHECKS["eta_ratio"]("3.19").status != "verified"  # uncached: reads the changed field
    finally:
        ledger.load()


def test_num_compare_needs_finite_points():
    import numpy as np
    import sympy

    x = sympy.Symbol("x", real=True)
    r = np.random.default_rng(0)
    # equal where finite, but sqrt(x - 1.9) is nan on 97% of x in [-2, 2]: no evidence, inf
    err, _ = common._num_compare(sympy.sqrt(x - 1.9), sympy.sqrt(x - 1.9), r)
    assert err == np.inf
    # nan on one side at a few points (x < -1.9, about 2.5%): those points are infinitely wrong, not 0
    err, _ = common._num_compare(sympy.sqrt(x + 1.9), sympy.sqrt(abs(x + 1.9)), r)
    assert err == np.inf
    err, _ = common._num_compare(x**2, x * x, r)
    assert err == 0


def test_no_status_written_into_a_check():
    """Every ``Result(...)`` of a check computes its status (``status if test else other``).

    ``s_compare`` returns its three outcomes from three branches of computed tests
    and ``not_checkable`` is not a check; no other check may state a constant.
    """
    import ast

    for path in sorted((ROOT / "derive" / "ledger").glob("ch*.py")) + [ROOT / "derive" / "ledger" / "common.py"]:
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for fn in ast.walk(tree):
            if not isinstance(fn, ast.FunctionDef) or fn.name in ("not_checkable", "s_compare"):
                continue
            for node in ast.walk(fn):
                if (isinstance(node, ast.Call) and getattr(node.func, "id", "") == "Result" and node.args
                        and isinstance(node.args[0], ast.Constant)):
                    raise AssertionError(f"{path.name}:{node.lineno}: fixed status {node.args[0].value!r} "
                                         f"in {fn.name}")


def test_notation_entries_state_their_convention():
    entries = ledger.load()
    notation = [e for e in entries if e["status"] == "notation"]
    assert {e.id for e in notation} >= {"3.7", "5.3", "5.4", "6.2"}
    assert all(e.get("convention") and e.get("corrected") for e in notation)


def test_code_generation_does_not_import_dualopt():
    """derive's code generation stays free of dualopt; only the ledger checks the implementation."""
    import subprocess
    import sys

    code = ("import sys, derive, derive.codegen, derive.topics, derive.build, derive.errata, derive.printed; "
            "bad = sorted(m for m in sys.modules if m.split('.')[0] == 'dualopt'); print(bad); "
            "sys.exit(1 if bad else 0)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
