"""dualopt.crosscheck.summarise on hand-made records: the cases the first mutation run left open (issue 16).

Each record is written by hand (no closed loop, no solver): a solver missing from an earlier record,
a solver that is not applicable listed before one that ran, infinite inputs (inf - inf), a solver
name without a tolerance of its own, differences exactly on a tolerance, a solver that never
succeeds, and zero times.
"""

from __future__ import annotations

import warnings
from collections import Counter
from types import SimpleNamespace

import numpy as np

from dualopt.crosscheck import summarise
from dualopt.crosscheck_solvers import Outcome


class _Prob:
    def to_dict(self, r):
        return {"row": r}


def _o(name, u, V, success=None, seconds=None, status=None):
    n = len(u)
    return Outcome(name, np.asarray(u, float), np.asarray(V, float),
                   np.asarray(status or ["converged"] * n, dtype=object),
                   np.asarray([True] * n if success is None else success, bool),
                   np.asarray([0.1] * n if seconds is None else seconds, float))


def _rec(k, u, V, **outcomes):
    u = np.asarray(u, float)
    return {"k": k, "rows": np.arange(u.size), "problem": _Prob(), "u": u, "V": np.asarray(V, float),
            "outcomes": outcomes}


def _cc(records, names, not_applicable=None):
    return SimpleNamespace(solvers=[SimpleNamespace(name=n) for n in names], records=records,
                           not_applicable=not_applicable or {})


def test_a_solver_missing_from_an_earlier_record_is_counted_in_the_later():
    r1 = _rec(1, [1.0], [2.0], bracket=_o("bracket", [1.0], [2.0]))
    r2 = _rec(2, [0.5, 0.25], [1.0, 1.0], bracket=_o("bracket", [0.5, 0.25], [1.0, 1.0]),
              late=_o("late", [0.5, 0.25], [1.0, 1.0]))
    s = summarise(_cc([r1, r2], ["bracket", "late"]))
    assert s["late"]["attempted"] == 2 and s["late"]["agreeing"] == 2
    assert [(w["k"], w["run"]) for w in s["late"]["worst"]] == [(2, 0), (2, 1)]
    assert s["bracket"]["attempted"] == 3


def test_a_solver_not_run_is_listed_and_the_next_still_summarised():
    r = _rec(1, [1.0], [2.0], bracket=_o("bracket", [1.0], [2.0]))
    s = summarise(_cc([r], ["osqp", "bracket"], {"osqp": Counter({"not a quadratic program": 1})}))
    assert list(s) == ["osqp", "bracket"]
    assert s["osqp"]["attempted"] == 0 and s["osqp"]["not_applicable"] == {"not a quadratic program": 1}
    assert s["bracket"]["agreeing"] == 1


def test_infinite_inputs_raise_no_warning():
    # inf - inf in du and dV: NaN, counted as a success that does not agree, without a floating-point warning
    r = _rec(1, [np.inf, 1.0], [np.inf, 2.0], bracket=_o("bracket", [np.inf, 1.0], [np.inf, 2.0]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        e = summarise(_cc([r], ["bracket"]))["bracket"]
    assert (e["attempted"], e["solved"], e["agreeing"]) == (2, 2, 1)
    assert e["agree_mask"].tolist() == [False, True]


def test_a_solver_without_a_tolerance_of_its_own_gets_1e_6():
    r = _rec(1, [1.0, 1.0], [2.0, 2.0], other=_o("other", [1.0 + 5e-7, 1.0 + 2e-6], [2.0, 2.0]))
    e = summarise(_cc([r], ["other"]))["other"]
    assert e["tol_u"] == 1e-6 and e["agree_mask"].tolist() == [True, False]


def test_differences_exactly_on_the_tolerances_agree():
    t = 2.0 ** -20  # exact in binary: du and dV below land exactly on their thresholds
    r = _rec(1, [1.0, 1.0, 1.0], [1.0, 1.0, 1.0],
             x=_o("x", [1.0 + t, 1.0, 1.0], [1.0, 1.0 - 2 * t, 1.0 - 2.5 * t]))
    e = summarise(_cc([r], ["x"]), tol_u={"x": t}, tol_V=t)["x"]
    # run 0: du = t = tol_u; run 1: dV = 2t = tol_V (1 + |V|); run 2: dV = 2.5 t > 2t
    assert e["agree_mask"].tolist() == [True, True, False]
    assert e["max_du"] == t and e["max_dV"] == 2.5 * t


def test_a_solver_that_never_succeeds_and_zero_times():
    r = _rec(1, [1.0, 2.0], [2.0, 3.0],
             bad=_o("bad", [np.nan, np.nan], [np.nan, np.nan], success=[False, False], seconds=[0.3, 0.5],
                    status=["failed", "infeasible"]),
             fast=_o("fast", [1.0, 2.0], [2.0, 3.0], seconds=[0.0, 0.0]))
    s = summarise(_cc([r], ["bad", "fast"]))
    b = s["bad"]
    assert (b["solved"], b["agreeing"], b["max_du"], b["max_dV"]) == (0, 0, None, None)
    assert b["failures"] == {"failed": 1, "infeasible": 1} and b["median_time_s"] == 0.4
    assert [w["success"] for w in b["worst"]] == [False, False]
    f = s["fast"]
    assert f["median_time_s"] == 0.0 and f["max_du"] == 0.0


def test_worst_lists_five_by_default():
    n = 7
    u = np.arange(1.0, n + 1)
    r = _rec(1, u, u, x=_o("x", u * (1 + 1e-12 * np.arange(n)), u))
    w = summarise(_cc([r], ["x"]))["x"]["worst"]
    assert len(w) == 5
    assert [x["run"] for x in w] == [6, 5, 4, 3, 2]  # largest du first


def test_a_success_with_a_nan_input_is_the_worst():
    # a solver that reports success with u = NaN: du is NaN, ranked as infinitely far (first among the worst)
    u = np.array([1.0, 2.0, 3.0])
    r = _rec(1, u, u, x=_o("x", [1.0 + 1e-3, np.nan, 3.0], [1.0, 2.0, 3.0]))
    w = summarise(_cc([r], ["x"]), worst=2)["x"]["worst"]
    assert [x["run"] for x in w] == [1, 0]
