"""Value tests of :mod:`dualopt.decision`: rules 1-5 on hand-made dual-projection problems.

The problems are (3.14), V(u) = (b1 u + e)^2 + alpha u^2 + lam / (M + u^2),
built from the generated cost, quintic (3.22) and bracket (4.10)-(4.11); the
expected u comes from an independent bounded scalar minimiser on V (scipy),
not from the quintic the decision uses.
"""

from __future__ import annotations

import dataclasses

import re

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from dualopt import decision as dc
from dualopt import solver
from dualopt._generated import dual_projection as dp
from dualopt.problem import StepProblem

NAMES = ("b1", "free_err", "alpha", "lam", "M")


def problem(b1, free_err, alpha, lam, M, bounds=None, d2=True, k=7):
    """The (3.14) StepProblem of the given runs (bounds default to Lemma 1's (u_c, u_l))."""
    p = {n: np.atleast_1d(np.asarray(v, float)) for n, v in zip(NAMES, (b1, free_err, alpha, lam, M))}
    R = max(v.size for v in p.values())
    p = {n: np.broadcast_to(v, (R,)).copy() for n, v in p.items()}
    args = [p[n] for n in NAMES]
    b = dp.bounds(*args) if bounds is None else bounds
    return StepProblem(law="dual-projection", cost_ref="dualopt._generated.dual_projection:cost",
                       dcost_ref="dualopt._generated.dual_projection:dcost",
                       d2cost_ref="dualopt._generated.dual_projection:d2cost" if d2 else None,
                       param_names=NAMES, params=p, quintic=dp.quintic(*args),
                       bounds=tuple(np.broadcast_to(np.asarray(x, float), (R,)) for x in b), k=k)


def V_of(pr: StepProblem, r: int):
    return lambda u: float(pr.subset([r]).V(np.array([u]))[0])


def scipy_min(pr: StepProblem, r: int, lo, hi):
    """The minimiser of V on [lo, hi] by a dense grid then a bounded scalar minimiser around its best point."""
    f = V_of(pr, r)
    grid = np.linspace(lo, hi, 4001)
    i = int(np.argmin(pr.subset([r]).V(grid[None, :])[0]))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    return minimize_scalar(f, bounds=(a, b), method="bounded", options={"xatol": 1e-13}).x


#: three runs of a well-posed (3.14) problem (Lemma 1 holds: the bracketed root is the global minimiser)
WELL = dict(b1=[1.0, 0.6, -0.8], free_err=[0.7, -1.3, 0.4], alpha=[0.05, 0.2, 0.1], lam=[0.5, 1.0, 0.3],
            M=[1.5, 2.0, 1.2])
#: one run whose V has a local maximum near 0 (lam large): bounds [-0.5, 0.5] bracket that maximum
BIMODAL = dict(b1=1.0, free_err=0.01, alpha=0.1, lam=5.0, M=1.0)


@pytest.mark.parametrize("method", ["chandrupatla", "bisect", "newton"])
def test_bracketed_root_is_the_independent_minimiser(method):
    pr = problem(**WELL)
    d = dc.decide(pr, dc.DecideOptions(method=method))
    for r in range(3):
        lo, hi = sorted(float(b[r]) for b in pr.bounds)
        assert abs(d.u[r] - scipy_min(pr, r, lo, hi)) < 1e-7
        assert lo <= d.u[r] <= hi
    np.testing.assert_array_equal(d.status, np.zeros(3, np.int8))
    assert d.bracket_valid.all() and not d.degenerate.any() and not d.not_global.any() and not d.fell_back.any()
    np.testing.assert_array_equal(d.u, d.u_bracket)
    assert (d.iterations > 0).all() and d.method == method and d.policy == "bracket"
    assert list(d.reason) == ["bracketed root"] * 3
    assert d.u.dtype == float and d.status.dtype == np.int8 and d.iterations.dtype == np.int64


def test_methods_agree_and_bisection_needs_more_iterations():
    pr = problem(**WELL)
    out = {m: dc.decide(pr, dc.DecideOptions(method=m)) for m in ("chandrupatla", "bisect", "newton")}
    np.testing.assert_allclose(out["bisect"].u, out["chandrupatla"].u, atol=1e-11)
    np.testing.assert_allclose(out["newton"].u, out["chandrupatla"].u, atol=1e-11)
    assert (out["bisect"].iterations > out["chandrupatla"].iterations).all()
    # the iteration cap is passed through: one bisection step is not enough
    capped = dc.decide(pr, dc.DecideOptions(method="bisect", maxiter=1))
    assert (capped.status == solver.MAX_ITERATIONS).all()
    # a loose xtol stops earlier
    loose = dc.decide(pr, dc.DecideOptions(method="bisect", xtol=1e-3))
    assert (loose.iterations < out["bisect"].iterations).all()
    assert np.abs(loose.u - out["bisect"].u).max() < 2e-3
    loose_r = dc.decide(pr, dc.DecideOptions(method="bisect", xtol=0.0, rtol=1e-3))
    assert (loose_r.iterations < out["bisect"].iterations).all()


def test_newton_without_d2cost_falls_back_to_chandrupatla():
    pr = problem(**WELL, d2=False)
    d = dc.decide(pr, dc.DecideOptions(method="newton"))
    ref = dc.decide(pr, dc.DecideOptions(method="chandrupatla"))
    assert d.method == "chandrupatla"
    np.testing.assert_array_equal(d.u, ref.u)
    np.testing.assert_array_equal(d.iterations, ref.iterations)


def test_u_max_clips_the_root():
    pr = problem(**WELL)
    free = dc.decide(pr, dc.DecideOptions())
    umax = 0.5 * float(np.abs(free.u).min())
    d = dc.decide(pr, dc.DecideOptions(u_max=umax))
    np.testing.assert_allclose(np.abs(d.u), umax, rtol=1e-12)
    np.testing.assert_array_equal(np.sign(d.u), np.sign(free.u))


def test_closed_rows_use_the_closed_form_clipped():
    pr = problem(**WELL)
    closed = np.array([True, False, True])
    d = dc.decide(pr, dc.DecideOptions(), closed=closed, u_closed=np.array([3.0, 99.0, -0.25]))
    free = dc.decide(pr, dc.DecideOptions())
    assert d.u[0] == 3.0 and d.u[2] == -0.25 and d.u[1] == free.u[1]
    assert d.iterations[0] == 0 and d.iterations[2] == 0 and d.iterations[1] > 0
    assert (d.status == solver.CONVERGED).all()
    d = dc.decide(pr, dc.DecideOptions(u_max=1.0), closed=closed, u_closed=np.array([3.0, 99.0, -0.25]))
    assert d.u[0] == 1.0 and d.u[2] == -0.25


def test_all_closed_rows_only_check_the_bracket():
    good = problem(**WELL)
    bad = problem(**WELL, bounds=(np.array([5.0, 5.0, 5.0]), np.array([6.0, 6.0, 6.0])))  # dV > 0 on both ends
    for pr, valid in ((good, True), (bad, False)):
        d = dc.decide(pr, dc.DecideOptions(), closed=True, u_closed=0.125)
        np.testing.assert_array_equal(d.u, np.full(3, 0.125))
        assert (d.status == solver.CONVERGED).all() and (d.iterations == 0).all()
        assert (d.bracket_valid == valid).all()


def test_invalid_bracket_gives_the_global_minimiser_and_reason():
    pr = problem(**WELL, bounds=(np.array([5.0, 5.0, 5.0]), np.array([6.0, 6.0, 6.0])))
    d = dc.decide(pr, dc.DecideOptions())
    ref = dc.decide(problem(**WELL), dc.DecideOptions())
    np.testing.assert_allclose(d.u, ref.u, atol=1e-9)
    assert (d.status == solver.BRACKET_INVALID).all() and not d.bracket_valid.any()
    assert list(d.reason) == ["global minimiser (bracket-invalid)"] * 3


def test_degenerate_bracket_takes_the_global_minimiser_where_lower():
    # e = 0: both printed bounds are 0, V is even; with lam > alpha M^2 + b1^2 M^2 (here 5 > 1.1) u = 0 is a maximum
    pr = problem(b1=[1.0, 1.0], free_err=[0.0, 0.0], alpha=[0.1, 0.1], lam=[5.0, 0.5], M=[1.0, 1.0])
    np.testing.assert_array_equal(pr.bounds[0], pr.bounds[1])
    d = dc.decide(pr, dc.DecideOptions())
    g = scipy_min(pr, 0, 0.0, 3.0)
    assert d.degenerate.tolist() == [True, False] and not d.not_global.any()
    assert abs(abs(d.u[0]) - g) < 1e-7 and d.u[1] == 0.0 and d.u_bracket[0] == 0.0
    assert d.reason[0] == "global minimiser (degenerate bracket)" and d.reason[1] == "bracketed root"
    ev = dc.decision_events(pr, d, np.array([True, True]))
    assert [e.kind for e in ev] == ["bracket-degenerate"]
    assert ev[0].message.startswith("dual-projection: ")
    assert ev[0].run == 0 and ev[0].k == 7 and re.search(r"printed bounds coincide at -?0 ", ev[0].message)
    assert f"u = {d.u[0]:.6g}" in ev[0].message and ev[0].data["u"] == [0.0]
    assert ev[0].data == dataclasses.replace(pr, u=d.u_bracket, status=d.status).to_dict(0)  # the whole run's problem
    assert dc.decision_events(pr, d, np.array([False, True])) == []


def test_degenerate_margin_keeps_an_equal_cost():
    # a constant V (b1 = alpha = lam = 0): the global "minimiser" is no lower than u = 0 by the margin
    pr = problem(b1=1e-300, free_err=0.0, alpha=0.0, lam=0.0, M=1.0)
    d = dc.decide(pr, dc.DecideOptions())
    assert not d.degenerate.any() and d.u[0] == 0.0


def test_verify_global_flags_a_bracketed_maximum():
    pr = problem(**BIMODAL, bounds=(np.array([-0.5]), np.array([0.5])))
    assert pr.dV(np.array([-0.5]))[0] > 0 > pr.dV(np.array([0.5]))[0]  # a maximum between the bounds
    d = dc.decide(pr, dc.DecideOptions(verify_global=True))
    g = scipy_min(pr, 0, -3.0, 3.0)
    assert d.not_global[0] and abs(d.u[0]) < 0.5 and d.u[0] == d.u_bracket[0]
    ev = dc.decision_events(pr, d, [True], verify_global=True)
    assert [e.kind for e in ev] == ["bracket-not-global"]
    assert "kept the bracketed one" in ev[0].message and f"global minimiser u = {g:.6g}"[:-2] in ev[0].message
    assert dc.decision_events(pr, d, [True], verify_global=False) == []
    assert dc.decision_events(pr, d, [True]) == []  # verify_global is off by default
    assert ev[0].k == 7 and ev[0].run == 0 and ev[0].message.startswith("dual-projection: bracketed root u = ")
    assert ev[0].data["u"] == [d.u_bracket[0]] and ev[0].data["params"]["lam"] == [5.0] and ev[0].data["k"] == 7
    pol = dc.decide(pr, dc.DecideOptions(policy="global"))
    assert pol.not_global[0] and abs(pol.u[0] - g) < 1e-7 and pol.policy == "global"
    assert list(pol.reason) == ["global minimiser (policy)"]
    ev = dc.decision_events(pr, pol, [True], verify_global=True)
    assert "kept the global one" in ev[0].message
    plain = dc.decide(pr, dc.DecideOptions())
    assert not plain.not_global[0] and plain.u[0] == d.u[0]


def test_verify_global_silent_where_lemma_1_holds():
    pr = problem(**WELL)
    d = dc.decide(pr, dc.DecideOptions(verify_global=True))
    assert not d.not_global.any()
    pol = dc.decide(pr, dc.DecideOptions(policy="global"))
    np.testing.assert_allclose(pol.u, d.u, atol=1e-9)
    assert not pol.not_global.any()


def test_not_global_needs_both_a_lower_cost_and_a_distant_point():
    # decide_core on an external V: the bracketed root u* = 0.5 vs the quintic's root 0.5 + tiny
    which = 0
    pr_u = 0.5

    def run(other, V_gap):
        def V(u):
            return np.where(np.abs(u - other) < 1e-15, 1.0 - V_gap, 1.0 + 0 * u) + 0 * (u - pr_u)

        def dV(u):
            return u - pr_u

        from dualopt.objectives import external
        pr = external(V, dV, None, 1)
        coeffs = np.array([[0, 0, 0, 0, 1.0, -other]])
        out = dc.decide_core(solver.CHANDRUPATLA, which, pr, coeffs, np.array([0.0]), np.array([1.0]),
                             np.array([False]), np.array([np.nan]), np.array([0.0]), 1e-12, 4e-16, 200, False, 0.0,
                             False, True, dc.ROUNDOFF_TOL)
        return bool(np.asarray(out[6]).ravel()[0])

    assert run(2.0, 1e-3)  # lower and far
    assert not run(2.0, 1e-13)  # lower by less than the cost margin
    assert not run(0.5 + 1e-10, 1e-3)  # lower, but within the distance margin
    assert run(0.5 + 1e-8, 1e-3)


def test_non_finite_decision_falls_back():
    pr = problem(b1=[np.nan, 1.0], free_err=[0.5, 0.5], alpha=[0.1, 0.1], lam=[0.5, 0.5], M=[1.5, 1.5])
    d = dc.decide(pr, dc.DecideOptions(), fallback=np.array([0.75, 0.75]))
    assert d.fell_back.tolist() == [True, False] and d.u[0] == 0.75 and d.u[1] != 0.75
    assert d.reason[0] == "fallback (non-finite)"
    d = dc.decide(pr, dc.DecideOptions(), fallback=np.array([np.nan, 0.0]))
    assert d.u[0] == 0.0 and np.isfinite(d.u).all()
    d = dc.decide(pr, dc.DecideOptions())  # default fallback 0
    assert d.u[0] == 0.0


def test_decide_options_defaults():
    o = dc.DecideOptions()
    assert (o.method, o.xtol, o.rtol, o.maxiter, o.u_max, o.policy, o.verify_global, o.roundoff_tol) == (
        "chandrupatla", 1e-12, 4 * np.finfo(float).eps, 200, None, "bracket", False, 1e-9)
    assert dc.ROUNDOFF_TOL == 1e-9 and dc.DEGENERATE_MARGIN == 1e-14
    assert (dc.NOT_GLOBAL_COST, dc.NOT_GLOBAL_DIST) == (1e-12, 1e-9)


def test_decision_of_broadcasts_and_types():
    d = dc.decision_of((1, 0, 3, True, False, 2.0, False, False, "extra"), 3, "global", "bisect")
    np.testing.assert_array_equal(d.u, [1.0, 1.0, 1.0])
    assert d.u.dtype == float and d.status.dtype == np.int8 and d.iterations.dtype == np.int64
    assert d.bracket_valid.dtype == bool and d.degenerate.dtype == bool and d.not_global.dtype == bool
    assert d.fell_back.dtype == bool and d.u_bracket.tolist() == [2.0] * 3 and d.iterations.tolist() == [3] * 3
    assert d.policy == "global" and d.method == "bisect"
    d.u[0] = 5.0  # a copy, writable


def test_invalid_bracket_events_carry_the_bracketed_u():
    pr = problem(**WELL, bounds=(np.array([5.0, 5.0, 5.0]), np.array([6.0, 6.0, 6.0])))
    d = dc.decide(pr, dc.DecideOptions())
    ev = dc.decision_events(pr, d, np.array([True, False, True]))
    assert [(e.kind, e.run) for e in ev] == [("bracket-invalid", 0), ("bracket-invalid", 2)]
    assert ev[0].data["u"] == [d.u_bracket[0]]
    assert pr.status is None  # the problem itself is not modified
    assert dc.decision_events(pr, d, True)[1].run == 1


@pytest.mark.parametrize("b1_hat, sign, b1_min, used, changed", [
    (0.5, 0, 0.1, 0.5, False), (-0.5, 0, 0.1, -0.5, False),  # free sign, large enough: kept
    (0.05, 0, 0.1, 0.1, True), (-0.05, 0, 0.1, -0.1, True), (0.0, 0, 0.1, 0.1, True),  # too small: its sign
    (0.1, 0, 0.1, 0.1, False),  # exactly b1_min: kept
    (0.0, 0, 0.0, 0.0, False),  # b1_min = 0 and a free sign: 0 is kept (its sign is taken as +)
    (0.5, 1, 0.1, 0.5, False), (-0.5, 1, 0.1, 0.1, True),  # known sign +
    (0.5, -1, 0.1, -0.1, True), (-0.5, -1, 0.1, -0.5, False), (-0.05, -1, 0.1, -0.1, True),
    (0.5, 2, 0.1, 0.5, False), (-0.5, -3, 0.1, -0.5, False),  # only the sign of b1_sign counts
])
def test_b1_guard(b1_hat, sign, b1_min, used, changed):
    u, c = dc.b1_guard_core(np.array([b1_hat]), np.array([sign]), b1_min)
    assert u[0] == used and bool(c[0]) == changed


@pytest.mark.parametrize("q2, q1, u_free, has, umax, want, end", [
    (1.0, 0.0, 0.3, True, 1.0, 0.3, False),
    (1.0, 0.0, 3.0, True, 1.0, 1.0, False), (1.0, 0.0, -3.0, True, 1.0, -1.0, False),
    (1.0, 0.0, 3.0, False, 1.0, 3.0, False),
    (-1.0, 2.0, 0.3, True, 1.0, -1.0, True), (-1.0, -2.0, 0.3, True, 1.0, 1.0, True),
    (-1.0, -2.0, -0.3, True, 1.0, 1.0, True), (-1.0, 0.5, 0.3, True, 1.0, -1.0, True),
    (0.0, 2.0, 0.3, True, 1.0, -1.0, True),
    (-1.0, 0.0, -0.3, True, 1.0, -1.0, True), (-1.0, 0.0, 0.3, True, 1.0, 1.0, True),
    (-1.0, 0.0, 0.0, True, 1.0, 1.0, True),
    (-1.0, 2.0, 0.3, False, 1.0, 0.3, False),
    (np.nan, 2.0, 0.3, True, 1.0, 0.3, False), (-1.0, np.inf, 3.0, True, 1.0, 1.0, False),
])
def test_box_minimiser(q2, q1, u_free, has, umax, want, end):
    u, e = dc.box_minimiser(np.array([q2]), np.array([q1]), np.array([u_free]), has, umax)
    assert u[0] == want and bool(e[0]) == end


def test_elementwise_names():
    assert dc.ELEMENTWISE == ("decide_core", "b1_guard_core", "box_minimiser")


def test_not_global_events_only_for_the_flagged_runs():
    two = {k: [v, WELL[k][0]] for k, v in BIMODAL.items()}
    lo, hi = problem(**WELL).bounds
    pr = problem(**two, bounds=(np.array([-0.5, lo[0]]), np.array([0.5, hi[0]])))
    d = dc.decide(pr, dc.DecideOptions(verify_global=True))
    assert d.not_global.tolist() == [True, False]
    ev = dc.decision_events(pr, d, [True, True], verify_global=True)
    assert [(e.kind, e.run) for e in ev] == [("bracket-not-global", 0)]
    assert ev[0].data["params"]["lam"] == [5.0] and ev[0].data["u"] == [d.u_bracket[0]]  # that run's problem only
    assert ev[0].data == dataclasses.replace(pr, u=d.u_bracket, status=d.status).to_dict(0)
    assert dc.decision_events(pr, d, [False, True], verify_global=True) == []


def test_degenerate_rule_skips_closed_rows_and_respects_the_box():
    pr = problem(b1=[1.0, 1.0], free_err=[0.0, 0.0], alpha=[0.1, 0.1], lam=[5.0, 5.0], M=[1.0, 1.0])
    d = dc.decide(pr, dc.DecideOptions(), closed=np.array([True, False]), u_closed=np.array([0.0, 0.0]))
    assert d.degenerate.tolist() == [False, True] and d.u[0] == 0.0 and abs(d.u[1]) > 0.5
    # with a box the solve already gives the box's minimiser (an end, V is even): rule 3 must look in the box
    # too, and finds nothing lower there
    d = dc.decide(pr, dc.DecideOptions(u_max=0.3))
    assert not d.degenerate.any() and (np.abs(d.u) == 0.3).all()


def test_policy_global_respects_the_box():
    pr = problem(**BIMODAL, bounds=(np.array([-0.5]), np.array([0.5])))
    d = dc.decide(pr, dc.DecideOptions(policy="global", u_max=0.2))
    g = scipy_min(pr, 0, -0.2, 0.2)
    assert abs(d.u[0] - g) < 1e-7 and abs(d.u[0]) <= 0.2


def test_closed_rows_clip_from_below_and_report_converged():
    bad = (np.array([5.0, 5.0, 5.0]), np.array([6.0, 6.0, 6.0]))  # no sign change of dV: the solver says invalid
    pr = problem(**WELL, bounds=bad)
    d = dc.decide(pr, dc.DecideOptions(u_max=1.0), closed=np.array([True, False, False]),
                  u_closed=np.array([-3.0, 0.0, 0.0]))
    assert d.u[0] == -1.0
    assert d.status.tolist() == [solver.CONVERGED, solver.BRACKET_INVALID, solver.BRACKET_INVALID]


def test_numpy_errors_are_silenced_inside_decide():
    import warnings

    # M = 0 and e = 0: V = (1 + alpha) u^2 + lam / u^2, dV/du is 0/0 at the printed bounds (both 0)
    pr = problem(b1=1.0, free_err=0.0, alpha=0.1, lam=0.5, M=0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        d = dc.decide(pr, dc.DecideOptions())
    assert np.isfinite(d.u).all()


# ---- decide_core directly: the law codes (as the laws call it) and the margins at their edges
def _core(which, pr, coeffs, lo, hi, closed=False, verify=True, policy=False, has_umax=False, u_max=0.0,
          xtol=1e-12, rtol=4e-16):
    R = np.shape(lo)[0]
    return dc.decide_core(solver.CHANDRUPATLA, which, pr, np.atleast_2d(coeffs), lo, hi, np.full(R, closed),
                          np.full(R, np.nan), np.zeros(R), xtol, rtol, 200, has_umax, u_max, policy, verify,
                          dc.ROUNDOFF_TOL)


def _as_law(pr: StepProblem):
    from dualopt.objectives import DUAL_PROJECTION, pack7

    p = pr.params
    return DUAL_PROJECTION, pack7(p["b1"], p["free_err"], p["alpha"], p["lam"], p["M"], 0.0, 0.0)


@pytest.mark.parametrize("case", ["well", "bimodal", "degenerate", "closed", "invalid"])
def test_law_code_gives_the_external_decision(case):
    if case == "well":
        pr = problem(**WELL)
    elif case == "bimodal":
        pr = problem(**BIMODAL, bounds=(np.array([-0.5]), np.array([0.5])))
    elif case == "degenerate":
        pr = problem(b1=1.0, free_err=0.0, alpha=0.1, lam=5.0, M=1.0)
    else:
        pr = problem(**WELL, bounds=(np.array([5.0, 5.0, 5.0]), np.array([6.0, 6.0, 6.0])))
    closed = case == "closed"
    which, law_pr = _as_law(pr)
    for policy in (False, True):
        got = _core(which, law_pr, pr.quintic, *pr.bounds, closed=closed, policy=policy)
        from dualopt.objectives import external
        ext = _core(0, external(pr.V, pr.dV, pr.d2V, pr.R), pr.quintic, *pr.bounds, closed=closed, policy=policy)
        for a, b in zip(got, ext):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        assert all(np.asarray(x).dtype == bool for i, x in enumerate(got) if i in (3, 4, 6, 7))
        quiet = _core(which, law_pr, pr.quintic, *pr.bounds, closed=closed, verify=False)
        assert np.asarray(quiet[6]).dtype == bool and np.shape(quiet[6]) == (pr.R,) and not np.any(quiet[6])
        assert all(np.shape(x) == (pr.R,) for i, x in enumerate(got) if i in (0, 4, 6, 7))
    if case == "bimodal":
        assert bool(got[6][0])
    if case == "degenerate":
        assert bool(got[4][0])


def _external_step(V0, g, gV, lo=0.0, hi=0.0):
    """An external V with V(0) = V0 (the bracketed root: dV = u) and V(g) = gV at the quintic's only root g."""
    from dualopt.objectives import external

    def V(u):
        return np.where(u == g, gV, np.where(u == 0.0, V0, 1e300))

    pr = external(V, lambda u: np.asarray(u, float), None, 1)
    return pr, np.array([[0, 0, 0, 0, 1.0, -g]]), np.array([lo]), np.array([hi])


def _fixed(f, x):
    for _ in range(200):
        x = f(x)
    return x


@pytest.mark.parametrize("V0, gV, degenerate", [
    (0.0, -1.5e-14, True), (0.0, -0.5e-14, False),  # the margin 1e-14 (1 + |gV|) at |gV| ~ 0
    (1e6 + 2e-10, 1e6, False), (1e6 + 2e-8, 1e6, True),  # at |gV| = 1e6 the margin is 1e-8
    (1e6 - 1e-9, 1e6, False),
])
def test_degenerate_margin_edges(V0, gV, degenerate):
    out = _core(0, *_external_step(V0, 2.0, gV), verify=False)
    assert bool(np.asarray(out[4]).ravel()[0]) == degenerate
    assert float(np.asarray(out[0]).ravel()[0]) == (2.0 if degenerate else 0.0)


def test_degenerate_margin_at_equality_keeps_the_bracketed_root():
    gV = _fixed(lambda c: 1.0 - dc.DEGENERATE_MARGIN * (1 + abs(c)), 1.0)
    assert gV == 1.0 - dc.DEGENERATE_MARGIN * (1 + abs(gV))
    out = _core(0, *_external_step(1.0, 2.0, gV), verify=False)
    assert not bool(np.asarray(out[4]).ravel()[0])


@pytest.mark.parametrize("Vu, gV, flagged", [
    (0.0, -1.5e-12, True), (0.0, -0.5e-12, False),  # the cost margin 1e-12 (1 + |gV|) near 0
    (1e6 + 2e-8, 1e6, False), (1e6 + 2e-6, 1e6, True),  # and at |gV| = 1e6: 1e-6
])
def test_not_global_cost_margin_edges(Vu, gV, flagged):
    # bracket [-1, 1] with the root u = 0 (dV = u), the quintic's root g = 2.0 of cost gV
    pr, coeffs, _, _ = _external_step(Vu, 2.0, gV)
    out = _core(0, pr, coeffs, np.array([-1.0]), np.array([1.0]))
    assert bool(np.asarray(out[6]).ravel()[0]) == flagged


def test_not_global_cost_margin_at_equality():
    gV = _fixed(lambda c: 1.0 - dc.NOT_GLOBAL_COST * (1 + abs(c)), 1.0)
    assert gV + dc.NOT_GLOBAL_COST * (1 + abs(gV)) == 1.0
    pr, coeffs, _, _ = _external_step(1.0, 2.0, gV)
    assert not bool(np.asarray(_core(0, pr, coeffs, np.array([-1.0]), np.array([1.0]))[6]).ravel()[0])


@pytest.mark.parametrize("g, flagged", [
    (1.5e-9, True), (0.5e-9, False),  # the distance margin 1e-9 (1 + |g|) near 0
])
def test_not_global_distance_margin_edges(g, flagged):
    pr, coeffs, _, _ = _external_step(1.0, g, 0.0)
    out = _core(0, pr, coeffs, np.array([-1.0]), np.array([1.0]))
    assert bool(np.asarray(out[6]).ravel()[0]) == flagged


def test_not_global_distance_margin_scales_with_g():
    # u = 0 vs g = 1e-9 (1 + g) exactly: not farther than the margin; 1.5x that is
    g = _fixed(lambda x: dc.NOT_GLOBAL_DIST * (1 + abs(x)), 1e-9)
    assert abs(0.0 - g) == dc.NOT_GLOBAL_DIST * (1 + abs(g))
    for gg, flagged in ((g, False), (1.5 * g, True)):
        pr, coeffs, _, _ = _external_step(1.0, gg, 0.0)
        assert bool(np.asarray(_core(0, pr, coeffs, np.array([-1.0]), np.array([1.0]))[6]).ravel()[0]) == flagged


@pytest.mark.parametrize("delta, flagged", [(0.5e-3, False), (1.5e-3, True)])
def test_not_global_distance_margin_at_large_u(delta, flagged):
    # bracketed root u0 = 1e6 (dV = u - u0), the quintic's root g = u0 + delta of lower cost: the margin is
    # 1e-9 (1 + |g|) ~ 1e-3
    from dualopt.objectives import external

    u0, g = 1e6, 1e6 + delta

    def V(u):
        return np.where(np.abs(u - g) < 1e-6, 0.0, 1.0 + (u - u0) ** 2)

    pr = external(V, lambda u: np.asarray(u, float) - u0, None, 1)
    out = _core(0, pr, np.array([[0, 0, 0, 0, 1.0, -g]]), np.array([u0 - 1.0]), np.array([u0 + 1.0]))
    assert abs(float(np.asarray(out[0]).ravel()[0]) - u0) < 1e-6
    assert bool(np.asarray(out[6]).ravel()[0]) == flagged


@pytest.mark.parametrize("g, flagged", [(1.9e-3, False), (2.1e-3, True), (2.0, True)])
def test_not_global_distance_margin_is_at_least_the_solver_tolerance(g, flagged):
    """With xtol = 1e-3 the bracketed root is only that close to a root: a global minimiser within twice
    xtol + rtol |g| of it is the same minimiser to the accuracy asked, not a "bracket-not-global" step."""
    pr, coeffs, _, _ = _external_step(1.0, g, 0.0)
    out = _core(0, pr, coeffs, np.array([-1.0]), np.array([1.0]), xtol=1e-3)
    assert bool(np.asarray(out[6]).ravel()[0]) == flagged


def test_a_coarse_solver_tolerance_flags_no_dual_projection_step():
    """Dual projection at xtol = 1e-2 with verify_global: its bracket holds the global minimiser (Lemma 1), so
    no step is flagged, though every bracketed root is up to 1e-2 from it (the 1e-9 margin alone flagged most)."""
    from dualopt.laws import dual_projection_law

    rng = np.random.default_rng(3)
    R = 4000
    b1, fe, M = rng.uniform(0.2, 2, R), rng.uniform(-3, 3, R), 1 + rng.uniform(0, 10, R)
    out = dual_projection_law(b1, fe, 0.1, 1.0, M, solver.CHANDRUPATLA, 1e-2, 4e-16, 200, False, 0.0, False, True,
                              dc.ROUNDOFF_TOL)
    u, not_global = out[0], np.asarray(out[6])
    g = dual_projection_law(b1, fe, 0.1, 1.0, M, solver.CHANDRUPATLA, 1e-2, 4e-16, 200, False, 0.0, True, False,
                            dc.ROUNDOFF_TOL)[0]
    assert 0.1 * 1e-2 < np.max(np.abs(u - g)) <= 1e-2 + 1e-12  # the roots are coarse, within the tolerance
    assert not not_global.any()


@pytest.mark.parametrize("delta, flagged", [(1.9, False), (2.1, True)])
def test_not_global_distance_margin_grows_with_rtol(delta, flagged):
    """xtol = 0, rtol = 1e-3: the stopping width at u ~ 1000 is rtol |g| ~ 1, so a global minimiser 1.9 from
    the bracketed root u0 = 1000 is within twice it, 2.1 is not (the 1e-9 (1 + |g|) margin is 1e-6 there)."""
    from dualopt.objectives import external

    u0 = 1000.0
    g = u0 + delta

    def V(u):
        return np.where(np.abs(u - g) < 1e-9, 0.0, 1.0 + (u - u0) ** 2)

    pr = external(V, lambda u: np.asarray(u, float) - u0, None, 1)
    out = _core(0, pr, np.array([[0, 0, 0, 0, 1.0, -g]]), np.array([u0 - 1.0]), np.array([u0 + 1.0]), xtol=0.0,
                rtol=1e-3)
    assert abs(float(np.asarray(out[0]).ravel()[0]) - u0) < 2.0
    assert bool(np.asarray(out[6]).ravel()[0]) == flagged
