"""`dualopt bench --quick` runs and writes valid JSON (no timing is asserted)."""

import json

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


def test_table_format():
    rows = [CaseResult("a", 10, 5, 1.0, 0.25, reference="b", ratio=4.0, target="<= 0.5 us/run-step", met=True),
            CaseResult("b", 1, 5, 1.0, 1.0)]
    text = format_table(rows)
    assert "4x" in text and "met" in text and text.count("\n") == 3


def test_missing_cases_file_exits_2(tmp_path, capsys):
    assert main(["bench", "--quick", "--cases", str(tmp_path / "nope.py"), "--out", str(tmp_path / "b.json")]) == 2
    assert "--cases" in capsys.readouterr().err
