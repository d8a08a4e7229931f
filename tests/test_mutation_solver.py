"""Value tests of dualopt.solver written against the survivors of its mutation run (issue 16).

Each pins a number the code computes (a root, an iteration or call count, a status) on small
hand-made problems, so that a one-token change of the solver shows.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from dualopt import solver as S


def _cubic(u):
    return u ** 3 - 2.0


def _dcubic(u):
    return 3.0 * u ** 2


def test_newton_wrapper_root_counts_and_method():
    lo, hi = np.array([0.0, 2.0, 5.0]), np.array([2.0, 0.0, 6.0])  # either order; the third brackets nothing
    res = S.newton(_cubic, _dcubic, lo, hi)
    assert res.method == "newton" and len(res) == 3
    np.testing.assert_allclose(res.root[:2], 2.0 ** (1 / 3), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(res.status, [S.CONVERGED, S.CONVERGED, S.BRACKET_INVALID])
    np.testing.assert_array_equal(res.bracket_valid, [True, True, False])
    assert res.iterations[2] == 0 and 2 <= res.iterations[0] <= 12
    # V' and V'' are counted separately: 2 for the bracket check plus 2 per iteration
    np.testing.assert_array_equal(res.function_calls, 2 + 2 * res.iterations)
    assert np.isnan(res.root[2])  # an invalid bracket is never "solved"


def test_newton_wrapper_takes_the_given_end_values():
    # f_lo/f_hi given: they decide the bracket (here: no sign change claimed -> invalid, f never consulted there)
    res = S.newton(_cubic, _dcubic, np.array([0.0]), np.array([2.0]), f_lo=np.array([1.0]), f_hi=np.array([3.0]))
    assert res.status[0] == S.BRACKET_INVALID and not res.bracket_valid[0]


def _step(u):
    """A sign change at 0.3 that is never exactly zero: no solver can stop early on it."""
    return np.where(u < 0.3, -1.0, 1.0)


@pytest.mark.parametrize("method, maxiter", [("bisect", 200), ("chandrupatla", 100)])
def test_wrappers_default_maxiter_method_and_call_count(method, maxiter):
    res = getattr(S, method)(_step, np.array([0.0]), np.array([1.0]), xtol=0.0, rtol=0.0)
    assert res.method == method
    assert res.status[0] == S.MAX_ITERATIONS and res.iterations[0] == maxiter
    assert res.function_calls[0] == 2 + maxiter  # one call of V' per iteration, two for the bracket
    assert abs(res.root[0] - 0.3) < 1e-12


@pytest.mark.parametrize("method", ["bisect", "chandrupatla", "newton"])
def test_wrappers_take_the_given_end_values(method):
    args = (_cubic, _dcubic) if method == "newton" else (_cubic,)
    lo, hi = np.array([0.0]), np.array([2.0])  # V'(lo) = -2, V'(hi) = 6: a bracket
    fun = getattr(S, method)
    assert fun(*args, lo, hi).status[0] == S.CONVERGED
    # the end values given are used instead of evaluating V' there: claimed without a sign change -> invalid
    assert fun(*args, lo, hi, f_lo=np.array([1.0])).status[0] == S.BRACKET_INVALID
    assert fun(*args, lo, hi, f_hi=np.array([-1.0])).status[0] == S.BRACKET_INVALID


def test_wrappers_evaluate_under_errstate_ignore():
    # V'(0) = 1/0: numpy's divide warning is silenced inside the solver; the bracket is invalid (V' not finite)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = S.bisect(lambda u: 1.0 / u - 1.0, np.array([0.0]), np.array([2.0]))
    assert res.status[0] == S.BRACKET_INVALID and np.isnan(res.root[0])


# V(u) = (u - 0.3)^2 with, on purpose, the "quintic" of another function (root 1): what global_minimise
# compares is then visible -- the roots of the polynomial, the box ends, the extra candidate.
_CO = np.array([[0.0, 0.0, 0.0, 0.0, 1.0, -1.0]])  # p(u) = u - 1


def _V(U):
    return (U - 0.3) ** 2


def test_global_minimise_roots_only():
    g = S.global_minimise(_V, _CO)
    assert g.u[0] == 1.0 and g.V[0] == pytest.approx(0.49) and g.n_real[0] == 1 and not g.at_bound[0]
    np.testing.assert_array_equal(g.candidates, [[1.0, np.nan, np.nan, np.nan, np.nan]])


def test_global_minimise_extra_candidate_wins():
    g = S.global_minimise(_V, np.repeat(_CO, 2, axis=0), extra=np.array([[0.3], [np.nan]]))  # (R, 1) extra
    np.testing.assert_array_equal(g.u, [0.3, 1.0])
    np.testing.assert_allclose(g.V, [0.0, 0.49], atol=1e-15)
    np.testing.assert_array_equal(g.candidates[:, -1], [0.3, np.nan])
    assert g.candidates.shape == (2, 6) and not g.at_bound.any()
    np.testing.assert_array_equal(g.n_real, [1, 1])  # per row


def test_global_minimise_box_ends_and_a_root_on_the_bound():
    g = S.global_minimise(_V, _CO, u_max=0.5)  # the root 1 is outside: the box end 0.5 wins
    assert g.u[0] == 0.5 and g.V[0] == pytest.approx(0.04) and g.at_bound[0]
    np.testing.assert_array_equal(g.candidates, [[np.nan] * 5 + [-0.5, 0.5]])
    g = S.global_minimise(_V, _CO, u_max=1.0)  # the root exactly at the bound stays a candidate
    np.testing.assert_array_equal(g.candidates, [[1.0] + [np.nan] * 4 + [-1.0, 1.0]])
    # the extra is clipped into the box, from above and from below
    g = S.global_minimise(_V, np.repeat(_CO, 2, axis=0), u_max=0.2, extra=np.array([0.3, -0.3]))
    np.testing.assert_array_equal(g.candidates[:, -3:], [[-0.2, 0.2, 0.2], [-0.2, 0.2, -0.2]])
    np.testing.assert_array_equal(g.u, [0.2, 0.2])
    assert g.at_bound.dtype == bool and g.at_bound.all()


def test_global_minimise_no_finite_cost_gives_nan_silently():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # exp overflows to inf inside the cost: silenced there
        g = S.global_minimise(lambda U: np.exp(1000.0 * U), _CO)
    assert np.isnan(g.u[0]) and g.V[0] == np.inf


def test_real_roots_sorted_per_row_and_overflow_silenced():
    co = np.array([[0.0, 0.0, 0.0, 1.0, 0.0, -4.0],   # u^2 - 4: -2, 2
                   [0.0, 0.0, 1.0, -6.0, 11.0, -6.0]])  # (u - 1)(u - 2)(u - 3)
    rr = S.real_roots(co)
    np.testing.assert_allclose(rr[:, :3], [[-2.0, 2.0, np.nan], [1.0, 2.0, 3.0]], rtol=0, atol=1e-12)
    assert np.isnan(rr[:, 3:]).all()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no numpy warning escapes, even for coefficients near the float limit
        big = S.real_roots(np.array([[1e300, 0.0, 0.0, 0.0, 0.0, -1e300]]))
    np.testing.assert_allclose(big[0, 0], 1.0, rtol=1e-12)


def _bisect_reference(f, a, b, xtol, rtol, maxiter=200):
    """Fig. 3.6 as a scalar loop: ``(root, iterations)``; the independent oracle of the batch bisection."""
    fa = f(a)
    for k in range(1, maxiter + 1):
        mid = 0.5 * (a + b)
        fm = f(mid)
        if fm == 0:
            return mid, k
        if np.sign(fm) == np.sign(fa):
            a, fa = mid, fm
        else:
            b = mid
        if abs(b - a) <= xtol + rtol * abs(0.5 * (a + b)):
            return 0.5 * (a + b), k
    return 0.5 * (a + b), maxiter


@pytest.mark.parametrize("xtol, rtol", [(2.0 ** -10, 0.0),  # |b - a| = xtol exactly after 10 halvings: stops
                                        (0.0, 2.0 ** -10),  # relative: the midpoint's size sets the count
                                        (1e-12, 4 * np.finfo(float).eps)])
def test_bisection_matches_the_scalar_loop_of_fig_3_6(xtol, rtol):
    f = lambda u: u - 0.7  # noqa: E731
    res = S.bisect(f, np.array([0.0]), np.array([1.0]), xtol=xtol, rtol=rtol)
    root, k = _bisect_reference(f, 0.0, 1.0, xtol, rtol)
    assert res.iterations[0] == k and res.root[0] == root and res.status[0] == S.CONVERGED


def test_bisection_stops_on_an_exact_zero_of_the_midpoint():
    res = S.bisect(lambda u: u - 0.5, np.array([0.0, 5.0]), np.array([1.0, 6.0]))
    assert res.root[0] == 0.5 and res.iterations[0] == 1 and res.status[0] == S.CONVERGED
    assert res.iterations[1] == 0 and res.status[1] == S.BRACKET_INVALID  # an invalid bracket is not iterated


def test_newton_iteration_counts():
    # measured with the method as defined: start at the midpoint, a Newton step when it lands strictly inside
    # the bracket and is at most half the step before, else bisection; stop on the bracket width or a
    # correction below half the tolerance
    res = S.newton(_cubic, _dcubic, np.array([0.5, 0.0]), np.array([2.0, 2.0]))
    np.testing.assert_array_equal(res.iterations, [4, 6])
    np.testing.assert_allclose(res.root, 2.0 ** (1 / 3), rtol=0, atol=1e-15)
    res = S.newton(_cubic, _dcubic, np.array([0.5]), np.array([2.0]), xtol=0.0, rtol=1e-3)
    assert res.iterations[0] == 2 and abs(res.root[0] - 2.0 ** (1 / 3)) < 1e-8


def test_newton_default_maxiter_keeps_its_best_estimate():
    # V'' = 0: every Newton step is refused, so Newton bisects; never exactly zero -> max iterations
    res = S.newton(_step, lambda u: np.zeros_like(u), np.array([0.0]), np.array([1.0]), xtol=0.0, rtol=0.0)
    assert res.status[0] == S.MAX_ITERATIONS and res.iterations[0] == 100
    assert abs(res.root[0] - 0.3) < 1e-12  # the last iterate, flagged, not NaN


def test_chandrupatla_default_tolerance():
    res = S.chandrupatla(_cubic, np.array([0.5]), np.array([2.0]))
    assert abs(res.root[0] - 2.0 ** (1 / 3)) < 1e-13 and res.iterations[0] == 6


def test_global_minimum_ties_go_to_the_first_candidate_and_inner_roots_count():
    # V = u^2 with the root 1 outside the box: the box ends tie exactly, V(-0.5) = V(0.5); -u_max comes first
    g = S.global_minimise(lambda U: U ** 2, _CO, u_max=0.5)
    assert g.u[0] == -0.5 and g.V[0] == 0.25 and g.at_bound[0]
    g = S.global_minimise(_V, _CO, u_max=2.0)  # the root 1 is inside the box and beats both box ends
    assert g.u[0] == 1.0 and not g.at_bound[0]


@pytest.mark.parametrize("method", ["bisect", "newton", "chandrupatla"])
def test_cores_with_a_law_code_agree_with_the_step_problem(method):
    # the numpy engine's laws call the cores with their law code (dualopt.laws -> decide_core -> solve_core),
    # the StepProblem path with external callables of the same generated functions: the same u, bit for bit
    from dualopt.controllers.dual import GEN, PROJ_ARGS, gen
    from dualopt.objectives import DUAL_PROJECTION, pack7
    from dualopt.problem import StepProblem

    p = {"b1": np.array([1.0, 1.0, 0.5]), "free_err": np.array([-5.0, -0.1, 1.0]),
         "alpha": np.array([0.1, 0.1, 0.01]), "lam": np.array([1.0, 1.0, 5.0]), "M": np.array([1.0, 1.0, 2.0])}
    m = gen("dual_projection")
    a = [p[k] for k in PROJ_ARGS]
    prob = StepProblem(law="dual-projection", cost_ref=GEN + "dual_projection:cost",
                       dcost_ref=GEN + "dual_projection:dcost", d2cost_ref=GEN + "dual_projection:d2cost",
                       param_names=PROJ_ARGS, params=p, quintic=m.quintic(*a), bounds=m.bounds(*a))
    lo, hi = (np.asarray(x, float) for x in prob.bounds)
    for u_max in (None, 1.0):  # 1.0: the box ends compete (row 0's free minimiser lies outside)
        want = prob.solve(method, u_max=u_max)
        with np.errstate(all="ignore"):
            root, status, iters, *_ = S.solve_core(
                S.METHOD_CODES[method], DUAL_PROJECTION, pack7(*a, 0.0, 0.0), np.asarray(prob.quintic, float),
                lo, hi, 1e-12, 4 * np.finfo(float).eps, 200, u_max is not None, 0.0 if u_max is None else u_max,
                True, 1e-9)
        np.testing.assert_array_equal(root, want.root)
        np.testing.assert_array_equal(status, want.status)
        np.testing.assert_array_equal(iters, want.iterations)
    assert want.extra["at_bound"][0] and want.root[0] == 1.0


@pytest.mark.parametrize("f, df, lo, hi, kw, iterations, root", [
    # a root near 0 reached through bisection steps first (Newton from the midpoint overshoots), relative stop
    (lambda u: u ** 3 - 1e-6, lambda u: 3 * u ** 2, 0.0, 1.0, {"xtol": 0.0, "rtol": 1e-3}, 11, 0.01),
    # a steep sigmoid: the first Newton steps leave the bracket and are refused
    (lambda u: np.tanh(5 * (u - 1.7)), lambda u: 5 / np.cosh(5 * (u - 1.7)) ** 2, 0.0, 3.0, {}, 6, 1.7),
    # a coarse relative tolerance: the stop on a Newton correction below half the tolerance decides
    (_cubic, _dcubic, 0.5, 2.0, {"xtol": 0.0, "rtol": 1e-2}, 2, 2.0 ** (1 / 3)),
])
def test_newton_safeguard_counts(f, df, lo, hi, kw, iterations, root):
    # measured with the method as defined (newton_core's docstring); each count moves when a safeguard does
    res = S.newton(f, df, np.array([lo]), np.array([hi]), **kw)
    assert res.iterations[0] == iterations and res.status[0] == S.CONVERGED
    assert abs(res.root[0] - root) <= 1e-2 * abs(root)


def test_global_minimise_clips_the_extra_from_below_and_above():
    # V has its minimum at the extra; the box [-0.2, 0.2] must hold u: the clipped extra, never the extra itself
    g = S.global_minimise(lambda U: (U + 0.3) ** 2, _CO, u_max=0.2, extra=np.array([-0.3]))
    assert g.u[0] == -0.2 and g.at_bound[0]
    g = S.global_minimise(lambda U: (U - 0.1) ** 2, _CO, u_max=0.2, extra=np.array([0.1]))  # inside: kept
    assert g.u[0] == 0.1 and not g.at_bound[0]


def _newton_reference(f, df, a, b, xtol=1e-12, rtol=4 * np.finfo(float).eps, maxiter=100):
    """newton_core's docstring as a scalar loop: ``(root, iterations)``; the oracle of the batch Newton."""
    fa = f(a)
    x, dx_old = 0.5 * (a + b), abs(b - a)
    for k in range(1, maxiter + 1):
        fx = f(x)
        if fx == 0:
            return x, k
        if np.sign(fx) == np.sign(fa):
            a, fa = x, fx
        else:
            b = x
        with np.errstate(all="ignore"):
            step = np.float64(fx) / np.float64(df(x))
        xn = x - step
        # a Newton step strictly inside the bracket and at most half the step before, else a bisection step
        newton = bool(np.isfinite(xn) and min(a, b) < xn < max(a, b) and abs(step) <= 0.5 * dx_old)
        x_new, dx_old = (xn, abs(step)) if newton else (0.5 * (a + b), 0.5 * abs(b - a))
        tol = xtol + rtol * abs(x_new)
        if abs(b - a) <= tol or (newton and abs(step) <= 0.5 * tol):
            return x_new, k
        x = x_new
    return x, maxiter


def _slope(c):
    """A V'' that is the constant ``c`` (not V's own slope: it makes Newton's steps exact binary fractions)."""
    return lambda u: np.full(np.shape(u), float(c))


# Linear V' = u - r with a V'' chosen apart from it, on [0, 1], all numbers binary fractions, so that each
# safeguard of newton_core meets its bound with equality; iterations and root (exact) from the scalar loop.
_NEWTON_EDGES = {
    # the first Newton step lands exactly on the lower end of the bracket: not strictly inside, bisection
    "lands-on-lo": (lambda u: u - 0.25, _slope(0.5), {}, 0.25, 2),
    # ... exactly on the upper end
    "lands-on-hi": (lambda u: u - 0.75, _slope(0.5), {}, 0.75, 2),
    # V'' = 2 V''(true): every step is exactly half the one before, which is still accepted
    "half-the-step-before": (lambda u: u - 0.25, _slope(2.0), {}, 0.25 + 2.0 ** -41, 39),
    # V'' = 0: bisection only; after 10 halvings |b - a| = xtol exactly, which stops
    "width-equals-tol": (lambda u: u - 0.7, _slope(0.0), {"xtol": 2.0 ** -10, "rtol": 0.0}, 0.69970703125, 10),
    # the fifth Newton correction is 2^-7 = half of xtol exactly: it stops
    "step-equals-half-tol": (lambda u: u - 0.25, _slope(2.0), {"xtol": 2.0 ** -6, "rtol": 0.0}, 0.2578125, 5),
    # V''(0.5) = 0 makes the first step a bisection (to [0.5, 1], midpoint 0.75); the Newton step from 0.75 to
    # the root 0.6 is 0.15: inside [0.5, 0.75] but more than half the bisection step before (0.125): refused
    "after-a-bisection": (lambda u: u - 0.6, lambda u: np.where(u == 0.5, 0.0, 1.0), {}, 0.6, 4),
}


@pytest.mark.parametrize("case", sorted(_NEWTON_EDGES))
def test_newton_safeguards_on_their_bounds(case):
    f, df, kw, root, iterations = _NEWTON_EDGES[case]
    assert _newton_reference(f, df, 0.0, 1.0, **kw) == (root, iterations)
    res = S.newton(f, df, np.array([0.0]), np.array([1.0]), **kw)
    assert res.status[0] == S.CONVERGED
    assert (res.root[0], res.iterations[0]) == (root, iterations)


def test_chandrupatla_invalid_bracket_and_no_iterations():
    # an invalid bracket is not iterated (0 iterations, the two calls of the bracket check); with maxiter = 0 a
    # valid one returns the end of smaller |V'| (Chandrupatla's u_m), the lower end on a tie
    res = S.chandrupatla(_cubic, np.array([5.0, 0.0]), np.array([6.0, 2.0]))
    np.testing.assert_array_equal(res.iterations, [0, 7])
    np.testing.assert_array_equal(res.function_calls, [2, 9])
    assert res.status[0] == S.BRACKET_INVALID and np.isnan(res.root[0])
    f = lambda u: u - 0.75  # noqa: E731
    res = S.chandrupatla(f, np.array([0.0, 0.0, 0.5]), np.array([1.0, 1.5, 1.5]), maxiter=0)
    np.testing.assert_array_equal(res.root, [1.0, 0.0, 0.5])  # |V'| at (lo, hi): (0.75, 0.25), a tie, (0.25, 0.75)
    np.testing.assert_array_equal(res.status, [S.MAX_ITERATIONS] * 3)
    np.testing.assert_array_equal(res.iterations, [0, 0, 0])


def _chandrupatla_reference(f, lo, hi, xtol=1e-12, rtol=4 * np.finfo(float).eps, maxiter=100):
    """chandrupatla_core's docstring (Chandrupatla 1997) as a scalar loop: ``(root, iterations)``."""
    b, fb, a, fa = lo, f(lo), hi, f(hi)
    c, fc, t = a, fa, 0.5
    xm = a if abs(fa) < abs(fb) else b
    for k in range(1, maxiter + 1):
        xt = a + t * (b - a)
        ft = f(xt)
        if np.sign(ft) == np.sign(fa):
            c, fc = a, fa
        else:
            c, fc, b, fb = b, fb, a, fa
        a, fa = xt, ft
        xm, fm = (a, fa) if abs(fa) < abs(fb) else (b, fb)  # the end of smaller |V'|; a tie: b
        tol = 0.5 * (xtol + rtol * abs(xm))
        width = abs(b - a)
        if fm == 0 or width <= 2 * tol:
            return xm, k
        tlim = tol / width if width > 0 else 0.5
        xi, phi = (a - b) / (c - b), (fa - fb) / (fc - fb)
        t = 0.5
        if phi ** 2 < xi and (1 - phi) ** 2 < 1 - xi:  # inverse quadratic interpolation is safe
            t = fa / (fb - fa) * fc / (fb - fc) + (c - a) / (b - a) * fa / (fc - fa) * fb / (fc - fb)
        t = min(max(t, tlim), 1 - tlim)
    return xm, maxiter


_CHANDRUPATLA_CASES = {
    "cubic": (_cubic, 0.0, 2.0, {}),
    "cubic-reversed": (_cubic, 2.0, 0.0, {}),
    "exp": (lambda u: np.exp(u) - 3.0, -4.0, 4.0, {}),
    "steep-tanh": (lambda u: np.tanh(20.0 * (u - 0.3)), -1.0, 2.0, {}),
    "flat-near-the-root": (lambda u: (u - 0.4) ** 3, 0.0, 1.0, {"xtol": 1e-9}),
    "coarse-relative": (lambda u: np.log(u) - 1.0, 0.5, 10.0, {"xtol": 0.0, "rtol": 1e-4}),
    # coarse tolerances: the stop |b - a| <= 2 tol and the acceptance of the interpolation step decide the count
    "cube-coarse": (lambda u: (u - 0.2) ** 3 + 0.5 * (u - 0.2), -2.5, 3.5, {"xtol": 0.1, "rtol": 0.0}),
    "exp-relative": (lambda u: np.exp(-0.9 * u) - np.exp(-0.63), -3.0, 2.0, {"rtol": 1e-4}),
    "poly-coarse": (lambda u: (u + 0.8) * (1 + 0.3 * (u + 0.8) ** 2), 2.25, -3.0, {"xtol": 0.1}),
    "linear-coarse": (lambda u: u - 0.3, 0.0, 1.0, {"xtol": 0.4, "rtol": 0.0}),
    # an interpolated t above 1 - tlim, clipped there
    "clip-from-above": (lambda u: (u + 0.8) * (1 + (u + 0.8) ** 2), 2.5, -2.0, {"xtol": 0.1}),
}


@pytest.mark.parametrize("case", sorted(_CHANDRUPATLA_CASES))
def test_chandrupatla_matches_the_scalar_loop(case):
    f, lo, hi, kw = _CHANDRUPATLA_CASES[case]
    root, k = _chandrupatla_reference(f, lo, hi, **kw)
    res = S.chandrupatla(f, np.array([lo]), np.array([hi]), **kw)
    assert res.status[0] == S.CONVERGED and (res.root[0], res.iterations[0]) == (root, k)


def test_chandrupatla_a_tie_of_the_ends_goes_to_the_end_kept():
    # V' = u on [-1, 3]: the first iterate 1 has |V'(1)| = |V'(-1)| = 1; with the bracket's width 2 within
    # the tolerance 2 the search stops there and returns the end kept from the bracket before (-1)
    res = S.chandrupatla(lambda u: u, np.array([-1.0]), np.array([3.0]), xtol=2.0, rtol=0.0)
    assert (res.root[0], res.iterations[0]) == (-1.0, 1) == _chandrupatla_reference(lambda u: u, -1.0, 3.0, 2.0, 0.0)


def _holes(u):
    """u - 0.45 below 1.5, u - 2.45 up to 3.5, u - 5.2 beyond, with NaN on (0.4, 0.6) and +inf on (2.4, 2.6)."""
    with np.errstate(invalid="ignore"):
        v = np.where(u < 1.5, u - 0.45, np.where(u <= 3.5, u - 2.45, u - 5.2))
        return np.where((u > 0.4) & (u < 0.6), np.nan, np.where((u > 2.4) & (u < 2.6), np.inf, v))


def test_chandrupatla_a_non_finite_derivative_ends_its_element():
    # the first iterate (the midpoint) of rows 1 and 2 lands where V' is NaN or +inf: each ends there, non-finite,
    # after that one counted evaluation, with no root; row 3 converges beside them, and a non-finite V' at a
    # later iterate (row 4: the midpoint 0.7, then an iterate inside (0.4, 0.6)) ends its row on that iteration
    lo, hi = np.array([0.0, 2.0, 4.0, 0.0]), np.array([1.0, 3.0, 6.0, 1.4])
    res = S.chandrupatla(_holes, lo, hi)
    np.testing.assert_array_equal(res.status, [S.NON_FINITE, S.NON_FINITE, S.CONVERGED, S.NON_FINITE])
    assert np.isnan(res.root[[0, 1, 3]]).all() and abs(res.root[2] - 5.2) <= 1e-12
    np.testing.assert_array_equal(res.iterations[[0, 1, 3]], [1, 1, 2])
    assert list(res.flag[[0, 1, 3]]) == ["non-finite"] * 3


def test_roundoff_status_within_the_tolerance_of_the_bounds():
    # tol = roundoff_tol (1 + max(|lo|, |hi|)) = 0.25 * 2 = 0.5 on the bracket [0, 1] (given in either order):
    # an invalid bracket whose chosen root lies in [-0.5, 1.5] becomes bracket-roundoff, the ends included
    INV, RND = S.BRACKET_INVALID, S.BRACKET_ROUNDOFF
    root = np.array([0.5, -0.5, 1.5, -0.5000001, 1.5000001, np.nan, np.inf, 0.5, 0.5, 0.5, 0.5])
    lo = np.array([0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, np.nan, 0.0])
    hi = np.array([1.0, 1.0, 0.0, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0, -np.inf])
    status = np.array([INV] * 8 + [S.NON_FINITE, INV, INV])
    at_bound = np.array([False] * 7 + [True] + [False] * 3)  # a box end that won is no round-off
    got = S.roundoff_status(status, root, lo, hi, at_bound, 0.25)
    np.testing.assert_array_equal(got, [RND, RND, RND, INV, INV, INV, INV, INV, S.NON_FINITE, INV, INV])
    # the tolerance grows with the larger bound: [-4, 2] gives 0.25 * 5 = 1.25
    got = S.roundoff_status(np.array([INV, INV]), np.array([-5.25, 3.2]), np.array([2.0, 2.0]),
                            np.array([-4.0, -4.0]), np.array([False, False]), 0.25)
    np.testing.assert_array_equal(got, [RND, RND])
    got = S.roundoff_status(np.array([INV, INV]), np.array([-5.3, 3.3]), np.array([2.0, 2.0]),
                            np.array([-4.0, -4.0]), np.array([False, False]), 0.25)
    np.testing.assert_array_equal(got, [INV, INV])


def _quadratic_with_root_1():
    """V = (u - 1)^2 with its stationarity polynomial 2u - 2 in the quintic layout."""
    return (lambda u: 2.0 * (u - 1.0), lambda U: (U - 1.0) ** 2, np.array([[0.0, 0.0, 0.0, 0.0, 2.0, -2.0]]))


def test_a_half_line_bracket_is_the_laws_own_u():
    # alpha = 0 < lam: the far printed bound is infinite; the half-line from the near bound toward sign(hi)
    # infinity brackets when V' points into it at the near bound: its minimiser (the global one) is converged
    dV, V, co = _quadratic_with_root_1()
    lo, hi = np.array([0.0, 2.0, 0.0, 1.0, 1.25]), np.array([np.inf, -np.inf, -np.inf, np.inf, np.inf])
    res = S.solve_bracketed(dV, lo, hi, cost=V, coeffs=np.repeat(co, 5, axis=0))
    np.testing.assert_array_equal(res.root, [1.0] * 5)
    # V'(0) = -2 points toward +inf, V'(2) = 2 toward -inf: brackets; V'(0) = -2 does not point toward -inf;
    # V'(1) = 0: the near bound is the root; V'(1.25) = 0.5 points away from +inf
    np.testing.assert_array_equal(res.status, [S.CONVERGED, S.CONVERGED, S.BRACKET_INVALID, S.CONVERGED,
                                               S.BRACKET_INVALID])
    np.testing.assert_array_equal(res.bracket_valid, [True, True, False, True, False])
    np.testing.assert_array_equal(res.extra["fallback"], [True] * 5)
    # without the global minimiser there is no such u: NaN and bracket-invalid
    res = S.solve_bracketed(dV, lo, hi)
    assert np.isnan(res.root).all() and (res.status == S.BRACKET_INVALID).all()


def test_the_fallbacks_of_solve_bracketed():
    # V = (u - 0.3)^2 with the "quintic" of another function (root 1, _CO): what competes is visible
    dV = lambda u: 2.0 * (u - 0.3)  # noqa: E731
    co = np.repeat(_CO, 2, axis=0)
    # with u_max the bracketed root competes with the quintic's roots in the box and the box ends
    res = S.solve_bracketed(dV, np.array([0.0, 0.0]), np.array([1.0, 0.2]), cost=_V, coeffs=co, u_max=2.0)
    np.testing.assert_array_equal(res.root, [0.3, 1.0])  # row 1: no bracket, the quintic's root beats +-2
    np.testing.assert_array_equal(res.status, [S.CONVERGED, S.BRACKET_INVALID])
    np.testing.assert_array_equal(res.extra["at_bound"], [False, False])
    # an invalid bracket whose box end wins is no round-off, though the end lies on the bracket: (u - 3)^2,
    # u_max = 1 and the bracket [0.5, 1] (V' < 0 at both ends)
    res = S.solve_bracketed(lambda u: 2.0 * (u - 3.0), np.array([0.5]), np.array([1.0]), cost=lambda U: (U - 3.0) ** 2,
                            coeffs=np.array([[0.0, 0.0, 0.0, 0.0, 1.0, -3.0]]), u_max=1.0)
    assert res.root[0] == 1.0 and res.extra["at_bound"][0] and res.status[0] == S.BRACKET_INVALID
    # no candidate of finite cost: non-finite, NaN
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = S.solve_bracketed(lambda u: u ** 2 + 1.0, np.array([0.0]), np.array([1.0]),
                                cost=lambda U: np.exp(1000.0 * (U + 2.0)), coeffs=_CO)
    assert np.isnan(res.root[0]) and res.status[0] == S.NON_FINITE and res.extra["fallback"][0]
    # without cost and quintic: NaN, and no box end is claimed
    res = S.solve_bracketed(lambda u: u ** 2 + 1.0, np.array([0.0]), np.array([1.0]))
    assert np.isnan(res.root[0]) and res.status[0] == S.BRACKET_INVALID and not res.extra["at_bound"][0]


def test_split_points_of_the_root_isolation():
    # 0 where the bracket holds 0 inside; on one side of 0 the geometric mean where the ends differ by more than
    # a factor 2 (a zero end taken as the smallest normal float), else the midpoint
    lo = np.array([-1.0, 1.0, 1.0, -16.0, 0.0, -0.5, 2.0])
    hi = np.array([0.5, 2.0, 2.5, -4.0, 4.0, 0.0, 3.0])
    tiny = np.finfo(float).tiny
    want = [0.0, 1.5, np.sqrt(2.5), -8.0, np.sqrt(tiny) * 2.0, -np.sqrt(tiny) * np.sqrt(0.5), 2.5]
    np.testing.assert_array_equal(S._split(lo, hi), want)


# ------------------------------------------------------------------ the batched wrappers (stop 31)
def test_solve_bracketed_refuses_an_unknown_method_and_newton_without_d2cost():
    dV = lambda u: u - 0.5  # noqa: E731
    with pytest.raises(ValueError) as e:
        S.solve_bracketed(dV, 0.0, 1.0, method="secant")
    assert str(e.value) == "unknown method 'secant'; known: chandrupatla, bisect, newton"
    with pytest.raises(ValueError) as e:
        S.solve_bracketed(dV, 0.0, 1.0, method="newton")
    assert str(e.value) == "method 'newton' needs d2cost"
    res = S.solve_bracketed(dV, 0.0, 1.0, method="newton", d2cost=lambda u: np.ones_like(u))
    assert res.root[0] == 0.5 and res.method == "newton"


def test_solve_bracketed_counts_calls_per_method_and_defaults_to_200_iterations():
    lo, hi = np.array([0.0, 0.0]), np.array([1.0, 3.0])
    # each iteration of Newton evaluates V' and V'', of the others V' only; the bracket check counts two calls
    for method, per in (("newton", 2), ("chandrupatla", 1), ("bisect", 1)):
        res = S.solve_bracketed(lambda u: u * u - 0.5, lo, hi, method=method, d2cost=lambda u: 2.0 * u)
        assert (res.iterations > 1).all()
        np.testing.assert_array_equal(res.function_calls, 2 + per * res.iterations)
    # a bracket that cannot close (xtol = rtol = 0, a V' that is never zero): the default maxiter, 200
    res = S.solve_bracketed(_step, 0.0, 1.0, method="bisect", xtol=0.0, rtol=0.0)
    assert res.iterations[0] == 200 and res.status[0] == S.MAX_ITERATIONS


def test_solve_bracketed_extra_flags_and_result_dtypes():
    # rows: a plain root; an invalid bracket whose global minimiser lies between the bounds (round-off);
    # an invalid bracket with the minimiser outside
    dV = lambda u: 2.0 * (u - 0.3)  # noqa: E731
    lo, hi = np.array([0.0, 0.3 + 1e-12, 0.5]), np.array([1.0, 0.6, 0.9])
    co = np.tile([0.0, 0.0, 0.0, 0.0, 2.0, -0.6], (3, 1))
    res = S.solve_bracketed(dV, lo, hi, cost=lambda U: (U - 0.3) ** 2, coeffs=co)
    np.testing.assert_array_equal(res.status, [S.CONVERGED, S.BRACKET_ROUNDOFF, S.BRACKET_INVALID])
    np.testing.assert_array_equal(res.extra["roundoff"], [False, True, False])
    assert res.extra["at_bound"].dtype == bool and not res.extra["at_bound"].any()
    # SolveResult's documented dtypes: status int8, iterations and calls integer, bracket_valid bool
    assert res.status.dtype == np.int8 and res.iterations.dtype == np.int64
    assert res.function_calls.dtype == np.int64 and res.bracket_valid.dtype == bool
    # a cost without the quintic is no global minimiser: NaN, not a minimiser over an all-zero polynomial
    res = S.solve_bracketed(dV, 0.5, 0.9, cost=lambda U: (U - 0.3) ** 2)
    assert np.isnan(res.root[0]) and res.status[0] == S.BRACKET_INVALID and res.extra["fallback"][0]


def test_integer_bounds_reach_the_function_as_floats():
    # V' sees float points only, whatever the bounds' dtype (objectives.external_dV converts them; the reason
    # given for _bounds' dtype mutants in scripts/mutation_exclusions.toml)
    seen = []

    def dV(u):
        seen.append(u.dtype)
        return 1.0 / u - 0.5

    res = S.solve_bracketed(dV, np.array([1, 1]), np.array([3, 3]))
    np.testing.assert_allclose(res.root, 2.0, rtol=1e-12)
    assert seen and all(dt == np.float64 for dt in seen)


def test_status_names_keep_the_shape_as_objects():
    names = S.status_names(np.array([[0, 1], [4, 5]], dtype=np.int8))
    assert names.shape == (2, 2) and names.dtype == object
    assert names.tolist() == [["converged", "bracket-invalid"], ["bracket-roundoff", "overridden"]]


#: V' through knots found by a search so that, at the iterate given by the last-but-one knot, the
#: interpolation test meets a tie exactly: phi^2 == xi ("phi-squared") or (1 - phi)^2 == 1 - xi
#: ("one-minus-phi"), and the bracket has not closed yet; a tie is not safe for interpolation (strict <).
#: V' is the piecewise linear interpolant plus the product of (u - knot), which is 0 at every knot (so the
#: iterates up to the tie are the knots) and bends V' beyond them (so the step taken at the tie shows)
_CHANDRUPATLA_TIES = {
    "phi-squared": (-0.0759215613531321, 1.9132583048038097, 2.5040914757641336e-09, [
        (-0.0759215613531321, -6.939292118682123), (0.9186683717253388, -0.6266614736854277),
        (0.9702805667485642, -1.7927807956520132), (0.9960866642601769, 1.3456319870508113),
        (1.0218927617717897, 2.645605125971411), (1.9132583048038097, 5.220035970102851)]),
    "one-minus-phi": (-1.0050472609141177, 1.4221939928268716, 9.799630787175526e-05, [
        (-1.0050472609141177, -5.869318084987059), (0.20857336595637688, -0.8099564189486461),
        (0.3668509227002148, -0.3096221439330944), (0.8945224577635432, -0.7938025818599606),
        (1.1583582252952074, 1.8985456277593857), (1.4221939928268716, 8.398449190053334)]),
}


@pytest.mark.parametrize("case", sorted(_CHANDRUPATLA_TIES))
def test_chandrupatla_an_exact_tie_of_the_interpolation_test_bisects(case):
    lo, hi, xtol, knots = _CHANDRUPATLA_TIES[case]
    xs, fs = np.array(knots).T
    f = lambda u: np.interp(u, xs, fs) + np.prod(np.subtract.outer(u, xs), axis=-1)  # noqa: E731
    assert [f(x) for x in xs] == list(fs)
    root, k = _chandrupatla_reference(f, lo, hi, xtol=xtol)
    res = S.chandrupatla(f, np.array([lo]), np.array([hi]), xtol=xtol)
    assert res.status[0] == S.CONVERGED and (res.root[0], res.iterations[0]) == (root, k)


# ------------------------------------------------------------------ the root isolation's parts (stop 31)
def test_horner_values_slope_and_rounding_scale():
    # q = x^2 - 3x + 2 at 3 and -2: q, q' = 2x - 3 and sum |c_i| |x|^(L-i), by hand
    q, dq, qa = S._horner(np.array([[1.0, -3.0, 2.0], [1.0, -3.0, 2.0]]), 2, np.array([3.0, -2.0]))
    np.testing.assert_array_equal(q, [2.0, 12.0])
    np.testing.assert_array_equal(dq, [3.0, -7.0])
    np.testing.assert_array_equal(qa, [20.0, 12.0])


def test_same_sign_gives_zero_no_sign():
    a = np.array([1.0, -1.0, 1.0, 0.0, 0.0, 1.0, 0.0, -1.0, -2.0])
    b = np.array([2.0, -3.0, -1.0, 0.0, 1.0, 0.0, -1.0, 0.0, -2.0])
    np.testing.assert_array_equal(S._same_sign(a, b), [True, True, False, False, False, False, False, False, True])


def test_interval_root_stop_rules_on_hand_made_linear_levels():
    # q = m x - s on (0.5, 1.5]: the first iterate is the midpoint 1, where q = m - s and sum |c| |x| = m + s = 2
    # row 0: m - s = 2^-49 = 4 eps (m + s), exactly the rounding level: 1 is taken as the root
    # row 1: m - s = 10 * 2^-52, above that level (5 eps (m + s)): Newton goes on, to s / m correctly rounded
    # row 2: q = x on (0.5, 1]: no sign change (q(b) = 1), no root
    lc = np.array([[1 + 2.0 ** -50, -(1 - 2.0 ** -50)], [1 + 5 * 2.0 ** -52, -(1 - 5 * 2.0 ** -52)], [1.0, 0.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = S._interval_root(lc, 1, np.array([0.5, 0.5, 0.5]), np.array([1.5, 1.5, 1.0]))
    assert r[0] == 1.0 and r[1] == (1 - 5 * 2.0 ** -52) / (1 + 5 * 2.0 ** -52) != 1.0 and np.isnan(r[2])


def test_real_roots_core_bound_and_an_all_zero_row():
    # 1e-50 u - 0.7: the root 7e49 is inside the root bound (Cauchy's 1 + 0.7e50, under ROOT_BOUND = 1e50)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an all-zero row has no roots and no floating-point trouble either
        r = S.real_roots_core(np.array([[0.0, 0.0, 0.0, 0.0, 1e-50, -0.7], [0.0] * 6]))
    found = r[0][np.isfinite(r[0])]
    assert found.shape == (1,) and abs(found[0] / 7e49 - 1.0) < 1e-12
    assert np.isnan(r[1]).all()


def test_real_roots_of_a_constant_are_none():
    # degree 0: no level to isolate, an empty row of roots (not an error)
    r = S.real_roots_core(np.array([[3.0], [0.0]]))
    assert r.shape == (2, 0)


def test_real_roots_of_two_quadratics_with_dyadic_roots_are_exact():
    # 0.5 (u - 0.125)(u - 0.75) and 0.5 (u + 0.625)(u - 1) in the quintic layout: Cauchy's bound
    # B = 1 + max |c_j / c_lead| sets the outer cuts -B and B, so where Newton starts in the outer intervals;
    # from there the iterates end on the exact roots
    co = np.array([[0.0, 0.0, 0.0, 0.5, -0.4375, 0.046875], [0.0, 0.0, 0.0, 0.5, -0.1875, -0.3125]])
    r = S.real_roots(co)
    np.testing.assert_array_equal(r[:, :2], [[0.125, 0.75], [-0.625, 1.0]])
    assert np.isnan(r[:, 2:]).all()


def test_interval_root_takes_the_newton_iterate_when_the_step_is_at_round_off():
    # K (x^2 - c) with c = 1 - 2^-49 on (0.5, 1.5]: at the midpoint 1, q = K 2^-49 is above its rounding level
    # 4 eps K (1 + c), and Newton's step 2^-50 = 4 eps |x| is at round-off: the root is the Newton iterate
    # 1 - 2^-50 (sqrt(c) correctly rounded), not the midpoint; with K = 2^49, q(1) = 1 exactly
    c = 1 - 2.0 ** -49
    lc = np.array([[1.0, 0.0, -c], [2.0 ** 49, 0.0, -(2.0 ** 49) * c]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = S._interval_root(lc, 2, np.array([0.5, 0.5]), np.array([1.5, 1.5]))
    np.testing.assert_array_equal(r, [np.sqrt(c), np.sqrt(c)])
    assert np.sqrt(c) == 1 - 2.0 ** -50


def test_interval_root_bisects_before_it_splits_and_splits_after_root_maxiter():
    # x^5 - r^5 on (-r, 2r]: Newton's first step from the midpoint r/2 leaves the bracket, so a bisection step
    # follows (the split point only after ROOT_MAXITER steps), and the run ends on the exact root r;
    # x^3 - 2^-210 on (0, 2^166]: the root 2^-70 is far below the midpoint, Newton's ROOT_MAXITER steps do not
    # reach it, the splitting steps then do, and the run ends on it exactly
    rows = [(5, r ** 5, -r, 2 * r) for r in (1.0, 0.75, 1.25)] + [(3, 2.0 ** -210, 0.0, 2.0 ** 166)]
    got = []
    for L, c, a, b in rows:
        lc = np.zeros((1, L + 1))
        lc[0, 0], lc[0, L] = 1.0, -c
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            got.append(S._interval_root(lc, L, np.array([a]), np.array([b]))[0])
    assert got == [1.0, 0.75, 1.25, 2.0 ** -70]


def test_real_roots_a_critical_point_between_two_subnormals():
    # p = x^2 + c1 x - 1 with c1 an odd multiple of the smallest subnormal m: p' = 2x + c1 has its root halfway
    # between two adjacent subnormals, where 2x + c1 (an odd multiple of m) is never 0 and the rounding-error
    # level 4 eps sum|c_i x^i| underflows to 0, so _interval_root ends on the resolved bracket (two adjacent
    # floats) and takes its midpoint: that cut separates p's roots -1 and 1. An even multiple (the last row)
    # puts the root of p' on a float, where 2x + c1 = 0 exactly.
    m = np.nextafter(0.0, 1.0)
    r = S.real_roots(np.array([[1.0, 2025 * m, -1.0], [1.0, -3 * m, -1.0], [1.0, 2024 * m, -1.0]]))
    np.testing.assert_array_equal(r, [[-1.0, 1.0]] * 3)
