"""benchmarks/optimal.py's penalised rows and refinement measurement (issue 19), on a coarse grid."""

from __future__ import annotations

import dataclasses
import importlib.util
from pathlib import Path

import pytest

from dualopt import optimal

COARSE = optimal.Grid(n_eta=9, n_beta=7, n_gamma=6, n_quad=6, n_v=9, golden_iters=6)


@pytest.fixture()
def bench(monkeypatch):
    spec = importlib.util.spec_from_file_location("bench_optimal", Path(__file__).parent.parent / "benchmarks" / "optimal.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    monkeypatch.setattr(optimal, "PENALTY_GRID", COARSE)  # the rows read it when called
    return mod


def test_penalty_rows_one_per_horizon_with_wall_and_cpu(bench):
    lines = []
    rows = bench.penalty_cases(lines.append, (2, 3), t10=1.0)
    assert [r.case for r in rows] == ["optimal-dp-penalty-T2", "optimal-dp-penalty-T3"]
    points = COARSE.n_eta * COARSE.n_beta * COARSE.n_gamma
    for r, T in zip(rows, (2, 3)):
        assert (r.runs, r.steps) == (points, T)
        assert r.per_unit_us == pytest.approx(r.seconds / (T * points) * 1e6)
        assert r.reference is None  # only the T = 10 row is compared with the 2-D T = 10 solve
        assert r.notes["cpu_s"] > 0 and r.notes["grid"]["n_gamma"] == COARSE.n_gamma
    assert len(lines) == 2 and "T=3" in lines[1]


def test_refinement_compares_the_loss_on_the_grid_refined_in_eta_and_beta(bench):
    out = bench.penalty_refinement(4, log=lambda *_: None)  # T >= 3: V_1 is exact in eta^2 on any eta nodes
    fine = dataclasses.replace(COARSE, n_eta=17, n_beta=13)
    b, rho = 0.5, 1.0
    expect = optimal.solve(4, fine, penalty=True).optimal_loss(b, 0.0, float(optimal.gamma_of(rho, b, 1.0)))
    assert out["losses"]["eta-beta x2"][(b, rho)] == pytest.approx(expect, rel=1e-12)
    assert set(out["change"]) == {(b, r) for b in bench.REFINE_BETA0 for r in bench.REFINE_RHO}
    worst = max(abs(c) for c in out["change"].values())
    assert abs(out["change"][out["worst"]]) == worst > 0
