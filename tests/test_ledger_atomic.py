"""derive/ledger writes derive/ERRATA.md atomically, and refuses an --out it cannot write before any check runs."""

from __future__ import annotations

import argparse
import os

import pytest

from derive import ledger


def test_write_atomic_replaces_the_file_and_leaves_no_temporary(tmp_path):
    out = tmp_path / "ERRATA.md"
    out.write_text("old ledger\n", encoding="utf-8")
    ledger.write_atomic(out, "new ledger\n")
    assert out.read_text(encoding="utf-8") == "new ledger\n"
    assert [p.name for p in tmp_path.iterdir()] == ["ERRATA.md"]


def test_a_write_that_fails_keeps_the_old_file_whole(tmp_path, monkeypatch):
    """With the rename failing (a write cut off before it completes), the old ledger is intact and no
    partial file is left; a plain Path.write_text would have truncated it first."""
    import dualopt.atomic as atomic

    out = tmp_path / "ERRATA.md"
    out.write_text("old ledger\n", encoding="utf-8")

    def fail(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(atomic.os, "replace", fail)
    with pytest.raises(OSError):
        ledger.write_atomic(out, "new ledger that never lands\n" * 100)
    assert out.read_text(encoding="utf-8") == "old ledger\n"
    assert [p.name for p in tmp_path.iterdir()] == ["ERRATA.md"]


@pytest.mark.parametrize("case", ["missing-folder", "folder", "read-only"])
def test_cli_refuses_an_unwritable_out_before_running_the_checks(tmp_path, monkeypatch, capsys, case):
    ran = []
    monkeypatch.setattr(ledger, "run_all", lambda *a, **k: ran.append(1) or [])
    if case == "missing-folder":
        out = tmp_path / "no-such" / "ERRATA.md"
    elif case == "folder":
        out = tmp_path
    else:
        # a read-only folder (as os.access reports it: root may write a chmod 500 folder anyway)
        monkeypatch.setattr(os, "access", lambda path, mode: False)
        out = tmp_path / "ERRATA.md"
    rc = ledger.main(argparse.Namespace(out=out, only=None))
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and not ran
    assert len(err) == 1 and err[0].startswith(f"--out {out}:")
