"""CrossCheckController's wiring, step by step with hand-made laws and solvers (no closed loop).

What the wrapper must do with a law's problem (dualopt.crosscheck module docstring): hand the law's
own StepProblem object on (the same object when every run is active, its active rows otherwise),
record the input the law applied as a float array, count a step without a fresh problem as "no
per-step problem", and count a solver whose applicability check raises as not applicable, naming
the exception, without calling it.
"""

from __future__ import annotations

from collections import Counter
from types import SimpleNamespace

import numpy as np
import pytest

from dualopt.controllers.base import ControlOutput
from dualopt.crosscheck import CrossCheckController
from dualopt.crosscheck_solvers import Outcome
from dualopt.problem import quadratic_problem

NO_PROBLEM = "no per-step problem exposed by the controller"
U = np.array([1, 2, -1])  # an integer input: the wrapper must record it as floats


class Law:
    """Applies U; builds a fresh quadratic problem every step (``fresh``), once (``once``), or none (``none``)."""

    name = "hand-made"

    def __init__(self, mode="fresh", u_in_problem=None):
        self.mode, self.u_in_problem, self.calls = mode, u_in_problem, 0
        if mode != "none":
            self.last_problem = None

    def helper(self):
        return "the law's own helper"

    def control(self, ctx):
        self.calls += 1
        if self.mode == "fresh" or (self.mode == "once" and self.calls == 1):
            # V = (u - 1)^2 + 3 = u^2 - 2u + 4, u not set (None) unless the law sets it
            self.last_problem = quadratic_problem("str", ctx.k, np.ones(3), -2.0 * np.ones(3), 4.0 * np.ones(3),
                                                  np.zeros(3))
            self.last_problem.u = self.u_in_problem
        return ControlOutput(u=U.copy())


class Solver:
    """A solver that agrees with the applied input; or whose applicability check raises."""

    def __init__(self, name="agree", raises=False):
        self.name, self.raises, self.solved = name, raises, []

    def applicable(self, sub):
        if self.raises:
            raise ValueError("cannot tell")
        return True, ""

    def solve(self, sub, u_max=None):
        self.solved.append(sub)
        R = sub.R
        return Outcome(self.name, np.asarray(sub.u, float), sub.V(np.asarray(sub.u, float)),
                       np.array(["ok"] * R, dtype=object), np.ones(R, bool), np.zeros(R))


def _ctx(k, active=(True, True, True)):
    return SimpleNamespace(k=k, active=np.array(active))


def _steps(cc, n=3, active=(True, True, True)):
    for k in range(1, n + 1):
        out = cc.control(_ctx(k, active))
        np.testing.assert_array_equal(out.u, U)  # passed on unchanged
    return cc


def test_the_laws_own_problem_with_the_applied_input_as_floats():
    law = Law()
    cc = _steps(CrossCheckController(law, solvers=[Solver()]))
    assert len(cc.records) == 3 and "problem-errors" not in cc.reports
    rec = cc.records[-1]
    assert rec["problem"] is law.last_problem  # the same object, not a copy (every run active)
    assert law.last_problem.u.dtype == np.float64 and rec["u"].dtype == np.float64
    np.testing.assert_array_equal(law.last_problem.u, [1.0, 2.0, -1.0])
    np.testing.assert_array_equal(rec["u"], [1.0, 2.0, -1.0])
    np.testing.assert_allclose(rec["V"], [3.0, 4.0, 7.0])  # (u - 1)^2 + 3
    np.testing.assert_array_equal(rec["rows"], [0, 1, 2])


def test_only_the_active_runs_are_handed_on():
    law, solver = Law(), Solver()
    cc = _steps(CrossCheckController(law, solvers=[solver]), active=(True, False, True))
    rec = cc.records[-1]
    np.testing.assert_array_equal(rec["rows"], [0, 2])
    assert rec["problem"].R == 2 and solver.solved[-1] is rec["problem"]
    np.testing.assert_array_equal(rec["u"], [1.0, -1.0])
    np.testing.assert_allclose(rec["V"], [3.0, 7.0])
    # the law's full problem records the input applied to every run
    np.testing.assert_array_equal(law.last_problem.u, [1.0, 2.0, -1.0])
    assert law.last_problem.u.dtype == np.float64
    cc.control(_ctx(9, (False, False, False)))  # no active run: nothing recorded
    assert len(cc.records) == 3


def test_an_input_the_law_put_in_its_problem_is_kept_and_recorded_as_floats():
    law = Law(u_in_problem=np.array([4, 5, 6]))  # integers, as a law might set them
    cc = _steps(CrossCheckController(law, solvers=[Solver()]), n=1)
    rec = cc.records[0]
    np.testing.assert_array_equal(rec["u"], [4.0, 5.0, 6.0])
    assert rec["u"].dtype == np.float64
    np.testing.assert_allclose(rec["V"], [12.0, 19.0, 28.0])


def test_a_stale_problem_is_not_checked_again():
    cc = _steps(CrossCheckController(Law("once"), solvers=[Solver("a"), Solver("b")]), n=4)
    assert len(cc.records) == 1 and cc.records[0]["k"] == 1
    assert cc.not_applicable == {"a": Counter({NO_PROBLEM: 3}), "b": Counter({NO_PROBLEM: 3})}


def test_a_law_without_problems_is_counted_not_reported_as_an_error():
    cc = _steps(CrossCheckController(Law("none"), solvers=[Solver()]), n=3)
    assert cc.records == [] and "problem-errors" not in cc.reports
    assert cc.not_applicable == {"agree": Counter({NO_PROBLEM: 3})}


def test_a_solver_whose_applicability_check_raises_is_not_applicable_and_not_called():
    bad, good = Solver("bad", raises=True), Solver("good")
    cc = _steps(CrossCheckController(Law(), solvers=[bad, good]), n=3)
    assert bad.solved == [] and len(good.solved) == 3
    assert cc.not_applicable["bad"] == Counter({"applicability check failed: ValueError": 3})
    assert all(set(r["outcomes"]) == {"good"} for r in cc.records)


def test_attributes_pass_through_and_an_uninitialised_wrapper_does_not_recurse():
    cc = CrossCheckController(Law(), solvers=[])
    assert cc.helper() == "the law's own helper"
    bare = CrossCheckController.__new__(CrossCheckController)  # as copy/pickle make it, before __init__
    with pytest.raises(AttributeError):
        bare.inner  # noqa: B018
    assert not hasattr(bare, "helper")  # AttributeError, not a RecursionError


class Inapplicable(Solver):
    def applicable(self, sub):
        return False, "not a quadratic program"


class Raising(Solver):
    def solve(self, sub, u_max=None):
        raise RuntimeError("solver blew up")


def test_an_inapplicable_solver_is_counted_and_the_next_one_still_runs():
    first, second = Inapplicable("first"), Solver("second")
    cc = _steps(CrossCheckController(Law(), solvers=[first, second]), n=3)
    assert cc.not_applicable["first"] == Counter({"not a quadratic program": 3})
    assert first.solved == [] and len(second.solved) == 3
    assert all(set(r["outcomes"]) == {"second"} for r in cc.records)


def test_a_solver_that_raises_gives_an_empty_outcome_naming_the_exception():
    cc = _steps(CrossCheckController(Law(), solvers=[Raising("boom"), Solver("after")]), n=2,
                active=(True, False, True))
    for r in cc.records:
        o = r["outcomes"]["boom"]
        assert o.solver == "boom" and o.u.shape == (2,) and np.all(np.isnan(o.u))
        assert list(o.status) == ["error:RuntimeError"] * 2 and not np.any(o.success)
        assert "after" in r["outcomes"]


def test_the_full_dual_report_once_on_run_0_of_the_first_non_quadratic_problem(monkeypatch):
    import dualopt.crosscheck as cc_mod

    seen = []
    monkeypatch.setattr(cc_mod, "cvxpy_full_dual", lambda p: seen.append(p) or {"status": "optimal"})
    _steps(CrossCheckController(Law(), solvers=[Solver()]), n=2)
    assert seen == []  # quadratic problems: no full-dual report

    class Rows(Law):  # three runs with different costs, so that run 0 is recognisable
        def control(self, ctx):
            out = super().control(ctx)
            self.last_problem = quadratic_problem("str", ctx.k, np.array([1.0, 2.0, 3.0]), np.zeros(3),
                                                  np.zeros(3), np.zeros(3))
            return out

    monkeypatch.setattr(cc_mod, "quadratic_form", lambda sub: None)  # as for a dual law's problem
    cc = _steps(CrossCheckController(Rows(), solvers=[Solver()]), n=3)
    assert len(seen) == 1 and cc.reports["cvxpy-full-dual"] == {"status": "optimal"}
    assert seen[0].R == 1 and float(seen[0].V(np.array([1.0]))[0]) == pytest.approx(1.0)  # run 0: V = u^2


def test_the_run_check_is_the_wrapped_laws():
    """check_run reaches the wrapped law with every argument (its refusal is the run's); a law without one passes."""
    got = {}

    class Checks(Law):
        def check_run(self, **run):
            got.update(run)

    wrapper = CrossCheckController(Checks("fresh"), solvers=[])
    wrapper.check_run(steps=4, y_ref=None, theta0=None, free=None, uses_P=True)
    assert got == {"steps": 4, "y_ref": None, "theta0": None, "free": None, "uses_P": True}
    CrossCheckController(Law("fresh"), solvers=[]).check_run(steps=4)  # no check_run: nothing to refuse
