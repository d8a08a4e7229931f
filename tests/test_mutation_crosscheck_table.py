"""The cross-check's agreement table (dualopt.crosscheck.summarise) on hand-made records.

Two steps, three solvers: ``bracket`` agrees except where |du| exceeds its
tolerance, ``ipopt`` agrees on one run and fails on the other, ``osqp`` is not
applicable.  Every number of the table is computed by hand in the comments.
"""

from __future__ import annotations

from collections import Counter
from types import SimpleNamespace

import numpy as np
import pytest

from dualopt.crosscheck import CrossCheckController, summarise
from dualopt.crosscheck_solvers import Outcome


class _Prob:
    def to_dict(self, r):
        return {"row": r}


def _outcome(name, u, V, success, status, seconds):
    return Outcome(name, np.asarray(u, float), np.asarray(V, float), np.asarray(status, dtype=object),
                   np.asarray(success, bool), np.asarray(seconds, float))


def _cc():
    r1 = {"k": 5, "rows": np.array([0, 1]), "problem": _Prob(), "u": np.array([1.0, -3.0]), "V": np.array([2.0, 4.0]),
          "outcomes": {"bracket": _outcome("bracket", [1.0, -3.0], [2.0, 4.0], [1, 1], ["converged"] * 2, [0.2, 0.2]),
                       "ipopt": _outcome("ipopt", [1.0 + 1e-7, np.nan], [2.0, np.nan], [1, 0],
                                         ["Solve_Succeeded", "Infeasible_Problem_Detected"], [0.5, 0.0])}}
    r2 = {"k": 6, "rows": np.array([0, 2]), "problem": _Prob(), "u": np.array([0.5, 2.0]), "V": np.array([1.0, 1.0]),
          "outcomes": {"bracket": _outcome("bracket", [0.5 + 5e-10, 2.0 + 4e-9], [1.0, 1.0 - 1e-6], [1, 1],
                                           ["converged"] * 2, [0.2, 0.2])}}
    return SimpleNamespace(solvers=[SimpleNamespace(name=n) for n in ("bracket", "ipopt", "osqp")], records=[r1, r2],
                           not_applicable={"osqp": Counter({"not a quadratic program": 2})})


def test_bracket_row():
    e = summarise(_cc(), worst=2)["bracket"]
    # du: 0, 0 | 5e-10/1, 4e-9/2 = 2e-9 > 1e-9 (tol_u of bracket); dV: 0, 0 | 0, 1e-6
    assert (e["tol_u"], e["tol_V"], e["attempted"], e["solved"], e["agreeing"]) == (1e-9, 1e-9, 4, 4, 3)
    assert e["max_du"] == pytest.approx(2e-9, rel=1e-6) and e["max_dV"] == pytest.approx(1e-6, rel=1e-6)
    assert e["failures"] == {} and e["statuses"] == {"converged": 4} and e["median_time_s"] == pytest.approx(0.2)
    assert e["not_applicable"] == {}
    np.testing.assert_array_equal(e["agree_mask"], [True, True, True, False])
    w = e["worst"]
    assert len(w) == 2
    assert w[0] == {"k": 6, "run": 2, "u_project": 2.0, "V_project": 1.0, "u_solver": 2.0 + 4e-9,
                    "V_solver": 1.0 - 1e-6, "du": pytest.approx(2e-9, rel=1e-6), "dV": pytest.approx(1e-6, rel=1e-6),
                    "status": "converged", "success": True, "problem": {"row": 1}}
    assert (w[1]["k"], w[1]["run"], w[1]["problem"]) == (6, 0, {"row": 0})


def test_ipopt_row_with_a_failure():
    e = summarise(_cc(), worst=2)["ipopt"]
    assert (e["tol_u"], e["attempted"], e["solved"], e["agreeing"]) == (1e-6, 2, 1, 1)
    assert e["max_du"] == pytest.approx(1e-7) and e["max_dV"] == 0.0
    assert e["failures"] == {"Infeasible_Problem_Detected": 1}
    assert e["statuses"] == {"Solve_Succeeded": 1, "Infeasible_Problem_Detected": 1}
    assert e["median_time_s"] == 0.5  # runs with no time (0 s) are left out
    assert [(x["run"], x["success"], x["status"]) for x in e["worst"]] == [
        (0, True, "Solve_Succeeded"), (1, False, "Infeasible_Problem_Detected")]
    assert np.isnan(e["worst"][1]["u_solver"]) and np.isnan(e["worst"][1]["du"])


def test_not_applicable_row():
    e = summarise(_cc())["osqp"]
    assert e == {"tol_u": 1e-5, "tol_V": 1e-9, "attempted": 0, "not_applicable": {"not a quadratic program": 2},
                 "solved": 0, "agreeing": 0, "max_du": None, "max_dV": None, "failures": {},
                 "median_time_s": None, "worst": []}


@pytest.mark.parametrize("tol_u, tol_V, agreeing", [(1e-8, 1e-9, 3), (1e-8, 1e-6, 4), (2e-9, 1e-6, 4),
                                                    (1.9e-9, 1e-6, 3)])
def test_tolerances(tol_u, tol_V, agreeing):
    """The last bracket run: du = 2e-9, dV = 1e-6 <= tol_V (1 + |V| = 2) iff tol_V >= 5e-7."""
    e = summarise(_cc(), tol_u={"bracket": tol_u}, tol_V=tol_V)["bracket"]
    assert e["agreeing"] == agreeing and e["tol_u"] == tol_u and e["tol_V"] == tol_V


def test_worst_default_lists_five():
    assert len(summarise(_cc())["bracket"]["worst"]) == 4  # 4 successes, none failed, at most 5
    assert len(summarise(_cc(), worst=1)["ipopt"]["worst"]) == 2  # 1 worst success + 1 failure


class _Law:
    name = "fake"
    requires_P = True

    def __init__(self):
        self.last_problem = None
        self.resets = []

    def reset(self, R, n, m):
        self.resets.append((R, n, m))

    def config(self):
        return {"name": "fake", "x": 1}

    def control(self, ctx):
        return SimpleNamespace(u=np.zeros(ctx.R))

    def helper(self):
        return "forwarded"


def test_wrapper_passes_through_and_counts_missing_problems():
    inner = _Law()
    cc = CrossCheckController(inner, solvers=[SimpleNamespace(name="bracket")])
    assert (cc.name, cc.requires_P, cc.records, cc.reports, cc.u_max) == ("fake", True, [], {}, None)
    assert cc.config() == {"name": "fake", "x": 1} and cc.helper() == "forwarded"
    cc.reset(3, 2, 1)
    assert inner.resets == [(3, 2, 1)] and (cc.R, cc.n, cc.m) == (3, 2, 1)
    ctx = SimpleNamespace(R=3, k=4, active=np.ones(3, bool))
    out = cc.control(ctx)
    np.testing.assert_array_equal(out.u, np.zeros(3))
    assert cc.not_applicable == {"bracket": Counter({"no per-step problem exposed by the controller": 1})}
    assert cc.records == []
    with pytest.raises(AttributeError):
        cc.no_such_attribute
