"""`dualopt bench`'s reproduce rows: median wall time of `dualopt reproduce` at the defaults and with the sweep.

No time is asserted (the machine is shared): the rows are built, judged
against the limits they are given, and the sweep's ratio is against the
defaults measured beside it.
"""

from __future__ import annotations

from dualopt import bench


def test_reproduce_rows_time_both_runs_and_judge_them_against_their_limits(monkeypatch):
    # one cheap analytic figure instead of --all; limits that one row must meet and the other cannot
    monkeypatch.setattr(bench, "REPRODUCE_LIMITS", ((["--no-sensitivity"], "defaults", 1e9), ([], "sweep", 0.0)))
    lines = []
    rows = bench.reproduce_timings(lines.append, repeat=1, ids=["fig4.1"])
    assert [r.case for r in rows] == ["defaults", "sweep"]
    assert all(r.notes["exit_codes"] == [0] and r.seconds > 0 for r in rows)
    assert rows[0].met is True and rows[1].met is False
    assert rows[0].notes["command"] == "dualopt reproduce fig4.1 --no-progress --no-sensitivity"
    assert rows[1].reference == "defaults"
    assert rows[1].ratio == rows[0].per_unit_us / rows[1].per_unit_us
    assert len(lines) == 2 and "median" in lines[0]
    assert "defaults" in bench.format_table(rows)


def test_a_failing_reproduce_never_meets_its_limit(monkeypatch):
    monkeypatch.setattr(bench, "REPRODUCE_LIMITS", ((["--no-sensitivity"], "a", 1e9), ([], "b", 1e9)))
    rows = bench.reproduce_timings(lambda _: None, repeat=1, ids=["no-such-figure"])
    assert all(r.notes["exit_codes"] == [2] and r.met is False for r in rows)
