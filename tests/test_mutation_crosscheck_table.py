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


# ------------------------------------------------------------------ the wrapper on a real law's problems
class _Solver:
    """Records what the wrapper hands it; agrees with the law."""

    def __init__(self, name="fake", applicable=True):
        self.name, self._ok, self.calls = name, applicable, []

    def applicable(self, sub):
        return (True, "") if self._ok else (False, "not for this law")

    def solve(self, sub, u_max=None):
        self.calls.append({"R": sub.R, "u_max": u_max, "u": np.array(sub.u, float)})
        R = sub.R
        return Outcome(self.name, np.array(sub.u, float), sub.V(np.array(sub.u, float)), np.full(R, "ok", object),
                       np.ones(R, bool), np.full(R, 0.01))


def _law_and_ctx(R=3):
    from dualopt.controllers.base import StepContext
    from dualopt.simulate import RunConfig

    rc = RunConfig.from_dict({"plant": "eq3.37", "controller": "dual-projection", "estimator": "projection",
                              "alpha": 0.1, "lam": 1.0, "steps": 5})
    law = rc.build()[2]
    law.reset(R, 2, 2)
    rng = np.random.default_rng(4)
    th = np.c_[rng.uniform(1, 2, (R, 2)), rng.uniform(0.5, 1.5, (R, 2))]
    ctx = StepContext.from_arrays(th, rng.normal(size=(R, 3)), rng.normal(size=R), 2, 2, k=7)
    return law, ctx


def test_wrapper_hands_each_step_problem_to_the_solvers(monkeypatch):
    import dualopt.crosscheck as CC

    monkeypatch.setattr(CC, "cvxpy_full_dual", lambda sub: {"status": "seen", "R": sub.R})
    law, ctx = _law_and_ctx()
    s, na = _Solver(), _Solver("skip", applicable=False)
    cc = CrossCheckController(law, solvers=[s, na], u_max=0.7)
    out = cc.control(ctx)
    assert len(cc.records) == 1 and len(s.calls) == 1
    rec = cc.records[0]
    assert rec["k"] == 7 and rec["rows"].tolist() == [0, 1, 2]
    np.testing.assert_array_equal(rec["u"], out.u)
    np.testing.assert_allclose(rec["V"], rec["problem"].V(np.asarray(out.u, float)))
    assert s.calls[0]["u_max"] == 0.7 and s.calls[0]["R"] == 3  # the override reaches the solver
    assert set(rec["outcomes"]) == {"fake"} and cc.not_applicable["skip"] == Counter({"not for this law": 1})
    assert cc.reports["cvxpy-full-dual"] == {"status": "seen", "R": 1}  # one run of the full dual cost
    # the same problem object again (the law built none this step) is stale: not re-solved
    cc._last = law.last_problem
    monkeypatch.setattr(law, "control", lambda c: out)
    cc.control(ctx)
    assert len(cc.records) == 1
    assert cc.not_applicable["fake"] == Counter({"no per-step problem exposed by the controller": 1})


def test_wrapper_solves_only_active_runs_and_survives_errors(monkeypatch):
    import dualopt.crosscheck as CC

    def boom(sub):
        raise RuntimeError("no cvxpy here")

    monkeypatch.setattr(CC, "cvxpy_full_dual", boom)
    law, ctx = _law_and_ctx()
    ctx.active = np.array([True, False, True])
    s = _Solver()
    cc = CrossCheckController(law, solvers=[s])
    out = cc.control(ctx)
    rec = cc.records[0]
    assert rec["rows"].tolist() == [0, 2] and s.calls[0]["R"] == 2 and s.calls[0]["u_max"] is None
    np.testing.assert_array_equal(rec["u"], np.asarray(out.u)[[0, 2]])
    assert cc.reports["cvxpy-full-dual"] == {"status": "error", "error": "RuntimeError"}
    ctx.active = np.zeros(3, bool)  # nothing active: nothing recorded
    cc.control(ctx)
    assert len(cc.records) == 1

    class Broken:
        name = "broken"

        @property
        def last_problem(self):
            raise ValueError("bad problem")

        def control(self, c):
            return SimpleNamespace(u=np.zeros(c.R))

    cb = CrossCheckController(Broken(), solvers=[_Solver()])
    cb.control(SimpleNamespace(R=2, k=3, active=np.ones(2, bool)))
    assert cb.reports["problem-errors"] == [{"k": 3, "error": "ValueError('bad problem')"}]
    assert cb.records == []


def test_wrapper_defaults():
    class Bare:
        def control(self, c):
            return SimpleNamespace(u=np.zeros(1))

    cc = CrossCheckController(Bare(), solvers=[])
    assert cc.name == "controller" and cc.requires_P is False and cc._last is None
    assert [s.name for s in CrossCheckController(Bare()).solvers] == ["bracket", "global-roots", "ipopt", "osqp",
                                                                      "cvxpy"]
    with pytest.raises(AttributeError, match="inner"):
        CrossCheckController.__getattr__(cc, "inner")
