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
    assert r["score"] == 2 / 5  # a mutant no test runs counts against the score
    assert r["survivors"] == ["m.x_f__mutmut_2", "m.x_f__mutmut_3"]
    assert ms._function("dualopt.experiments.base.x_compare__mutmut_12") == "x_compare"


def test_exclusions_have_reasons_and_known_modules():
    with open(ms.EXCLUSIONS, "rb") as f:
        eq = tomllib.load(f)["equivalent"]
    assert eq and all(isinstance(v, str) and len(v) > 10 for v in eq.values())
    mods = {m.replace("/", ".") for m in ms.MODULES}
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
