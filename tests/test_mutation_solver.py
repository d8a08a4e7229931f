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


def test_polyval_is_horner_row_by_row():
    co = np.array([[1.0, -3.0, 2.0], [2.0, 0.0, -1.0]])
    u = np.array([[0.0, 1.0, 2.5], [-1.0, 0.5, 3.0]])
    want = np.array([np.polyval(co[i], u[i]) for i in range(2)])
    np.testing.assert_array_equal(S.polyval(co, u), want)
    np.testing.assert_array_equal(S.polyval(co, u[:, 0]), want[:, 0])  # (R,) points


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
