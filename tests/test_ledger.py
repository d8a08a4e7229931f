"""The equation ledger (issue 9): schema, coverage of the thesis, every check, ERRATA.md freshness.

The expected equation ids are built by scanning ``../shared/thesis.md`` (relative
to the repository root) for equation tags ``(N.M[letter][']``) that follow
``\\dots``, ``...``, ``\\quad``/``\\qquad`` or a ``$`` between "Chapter Two" and
"Chapter 8" (see :data:`derive.ledger.TAG_RE`); references in running text
("see (4.10)") are not preceded by those and are not counted.  The coverage test
is skipped, with a reason, when the thesis is not there.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from derive import ledger
from derive.ledger.common import CHECKS, run_check

ROOT = Path(__file__).resolve().parents[1]
THESIS = ROOT / ledger.THESIS_REL

ENTRIES = ledger.load()
IDS = [e.id for e in ENTRIES]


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
    r = ledger.run_entry(e)
    assert r.status == e["status"], f"({eid}) computed {r.status}, ledger {e['status']}: {r.detail}"
    if e["status"] in ("erratum", "fails"):
        assert r.input and r.printed_value and r.derived_value, f"({eid}) needs a concrete input with both values"


def test_errata_md_not_stale(tmp_path):
    out = tmp_path / "ERRATA.md"
    entries = ledger.run_all(ledger.load())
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
