"""`dualopt bench --quick` runs and writes valid JSON (no timing is asserted)."""

import json

import pytest

from dualopt.bench import CaseResult, format_table
from dualopt.cli import main


def test_bench_quick_writes_valid_json(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["quick"] is True and doc["machine"]["cpu_count"] >= 1
    names = {r["case"] for r in doc["results"]}
    assert {"closed-loop-batch", "closed-loop-single", "dual-solve-batch", "ipopt-per-problem",
            "batch-equals-single"} <= names
    for r in doc["results"]:
        assert {"case", "runs", "steps", "per_unit_us", "unit", "reference", "ratio", "target", "met"} <= set(r)
    printed = capsys.readouterr().out
    assert "closed-loop-batch" in printed and "ratio" in printed
    for r in doc["results"]:
        if r["case"].startswith("horizon-newton-compiled-"):  # IPOPT / Newton summed over the slices: a weighted
            lo, hi = r["notes"]["ratio_interleaved_range"]  # mean of the slices' ratios, so between them
            assert r["notes"]["interleaved_chunks"] == 2 and lo * (1 - 1e-12) <= r["ratio"] <= hi * (1 + 1e-12)
    for r in doc["results"]:
        if r["case"] == "laws not on the fast engine":  # dual-horizon is not asked there; the rest counts
            missing, only = r["notes"]["missing"], r["notes"]["numpy_engine_only"]
            assert "dual-horizon" not in missing and set(missing) <= set(only) and r["met"] == (not missing)
    lanes = [r for r in doc["results"] if r["case"].startswith("hand-written anchor, two runs")]
    if lanes:  # (numba installed)
        assert lanes[0]["notes"]["bit_identical_to_anchor"] is True


def test_anchor_two_lanes_is_the_anchor_bit_for_bit():
    """The anchor on two runs in lock-step computes each run's y and u with the same operations (an odd last
    run alone); a mix-up of the two runs' states would change them."""
    import sys
    from pathlib import Path

    import numpy as np

    pytest.importorskip("numba")
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
    import anchor

    rng = np.random.default_rng(4)
    theta0 = np.column_stack([rng.uniform(1.5, 2.5, 7), rng.uniform(-1.5, -0.5, 7), rng.uniform(0.5, 1.5, 7),
                              rng.uniform(0.5, 1.5, 7)])
    yref = np.where((np.arange(60) // 10) % 2 == 0, 1.0, -1.0)
    y1, u1 = anchor.run(theta0, yref, 0.1, 1.0)
    y2, u2 = anchor.run(theta0, yref, 0.1, 1.0, lanes=2)
    assert np.array_equal(y1, y2) and np.array_equal(u1, u2)
    assert len({float(x) for x in u1[:, 5]}) == 7  # the runs differ, so a swap would show
    with pytest.raises(ValueError, match="lanes"):
        anchor.run(theta0, yref, 0.1, 1.0, lanes=3)


def test_table_format():
    rows = [CaseResult("a", 10, 5, 1.0, 0.25, reference="b", ratio=4.0, target="<= 0.5 us/run-step", met=True),
            CaseResult("b", 1, 5, 1.0, 1.0)]
    text = format_table(rows)
    assert "4x" in text and "met" in text and text.count("\n") == 3


def test_missing_cases_file_exits_2(tmp_path, capsys):
    assert main(["bench", "--quick", "--cases", str(tmp_path / "nope.py"), "--out", str(tmp_path / "b.json")]) == 2
    assert "--cases" in capsys.readouterr().err


def test_anchor_loads_from_the_disk_cache_in_a_second_process(tmp_path):
    """The hand-written anchor is compiled into the disk cache by one process and loaded by the next
    (numba pickles its globals' module name; a namespace without ``__name__`` failed to load)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    pytest.importorskip("numba")
    root = Path(__file__).resolve().parent.parent
    code = ("import sys, numpy as np; sys.path.insert(0, 'benchmarks'); import anchor; "
            "y, u = anchor.run(np.tile([1.0, 1.0], (2, 1)), np.ones(5), 0.1, 1.0); print(repr(float(u.sum())))")
    env = dict(os.environ, DUALOPT_CACHE_DIR=str(tmp_path), PYTHONPATH=str(root))
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root, env=env)
            for _ in range(2)]
    assert [r.returncode for r in runs] == [0, 0], runs[1].stderr[-2000:]
    assert runs[0].stdout == runs[1].stdout
    assert any(tmp_path.rglob("*.nbi")), "the anchor was not written to the disk cache"
