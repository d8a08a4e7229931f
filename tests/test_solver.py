"""Unit tests of the batched bracketing solver (dualopt.solver) and StepProblem."""

import json

import numpy as np
import pytest

from dualopt import solver as S
from dualopt.controllers.dual import GEN, PROJ_ARGS, gen
from dualopt.problem import StepProblem

METHODS = ["bisect", "chandrupatla", "newton"]


def cubic(c):
    return (lambda u: u**3 + u - c), (lambda u: 3 * u**2 + 1)


@pytest.mark.parametrize("method", METHODS)
def test_batch_roots_and_stopping_rule(method):
    rng = np.random.default_rng(0)
    c = rng.normal(size=2000) * 5
    f, df = cubic(c)
    xtol, rtol = 1e-12, 1e-12
    res = S.solve_bracketed(f, np.full(c.size, -10.0), np.full(c.size, 10.0), method=method, d2cost=df,
                            xtol=xtol, rtol=rtol)
    assert res.converged.all() and (res.flag == "converged").all()
    exact = np.array([np.real(r[np.abs(r.imag) < 1e-9][0]) for r in (np.roots([1, 0, 1, -ci]) for ci in c)])
    # stopping rule |hi - lo| <= xtol + rtol |u|: the root is within that of the true one
    assert np.all(np.abs(res.root - exact) <= 2 * (xtol + rtol * np.abs(exact)) + 1e-12)
    assert np.all(res.function_calls >= res.iterations)


def test_chandrupatla_faster_than_bisection():
    c = np.linspace(-5, 5, 500)
    f, _ = cubic(c)
    b = S.bisect(f, -10 * np.ones_like(c), 10 * np.ones_like(c))
    ch = S.chandrupatla(f, -10 * np.ones_like(c), 10 * np.ones_like(c))
    assert ch.iterations.mean() < 0.5 * b.iterations.mean()


@pytest.mark.parametrize("method", METHODS)
def test_invalid_bracket_never_returns_midpoint(method):
    f = lambda u: u**2 + 1.0  # noqa: E731  no real root
    res = S.solve_bracketed(f, np.array([-1.0, 0.0]), np.array([1.0, 2.0]), method=method,
                            d2cost=lambda u: 2 * u)
    assert (res.flag == "bracket-invalid").all()
    assert np.isnan(res.root).all()  # no cost/quintic given: NaN, never 0 or 0.5


def test_root_at_bound_counts():
    f = lambda u: u - 1.0  # noqa: E731
    res = S.chandrupatla(f, np.array([1.0, 0.0]), np.array([3.0, 1.0]))
    assert res.converged.all() and np.allclose(res.root, 1.0) and (res.iterations == 0).all()


def test_non_finite_status():
    f = lambda u: np.where((u > 0.4) & (u < 0.6), np.nan, u - 0.45)  # noqa: E731
    res = S.bisect(f, np.array([0.0]), np.array([1.0]))
    assert res.flag[0] == "non-finite"


def test_max_iterations_status():
    res = S.bisect(lambda u: u - np.pi, np.array([0.0]), np.array([4.0]), maxiter=3)
    assert res.flag[0] == "max-iterations" and np.isfinite(res.root[0])


def test_real_roots_match_numpy():
    rng = np.random.default_rng(1)
    co = rng.normal(size=(300, 6))
    co[:10, 0] = 0.0  # lower degree rows
    rr = S.real_roots(co)
    for i in range(co.shape[0]):
        ref = np.roots(co[i])
        ref = np.sort(ref[np.abs(ref.imag) < 1e-7].real)
        got = rr[i][np.isfinite(rr[i])]
        assert got.size == ref.size
        assert np.allclose(got, ref, rtol=1e-7, atol=1e-9)


def test_real_roots_edge_cases():
    """Exact double root at a critical point, lower degree, a zero and a non-finite row, roots far apart."""
    co = np.array([[0.0, 0.0, 1.0, 0.0, -3.0, 2.0],  # (x - 1)^2 (x + 2), degree 3
                   [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                   [1.0, np.nan, 0.0, 0.0, 0.0, 0.0],
                   [0.0, 0.0, 0.0, 0.0, 2.0, -1.0],  # linear
                   [1e-6, -1.0, 0.0, 0.0, 0.0, 0.0],  # x^4 (1e-6 x - 1): a root at 1e6 and a fourfold one at 0
                   [1.0, 0.0, -5.0, 0.0, 4.0, 0.0]])  # x (x^2 - 1)(x^2 - 4)
    rr = S.real_roots(co)
    fin = rr[0][np.isfinite(rr[0])]  # the double root to sqrt(eps), once or as a close pair (as eigenvalues)
    assert fin[0] == pytest.approx(-2.0, rel=1e-12) and fin.size in (2, 3)
    np.testing.assert_allclose(fin[1:], 1.0, rtol=1e-7)
    assert np.isnan(rr[1]).all() and np.isnan(rr[2]).all()
    assert rr[3, 0] == 0.5 and np.isnan(rr[3, 1:]).all()
    assert rr[4, 0] == 0.0 and rr[4, 1] == pytest.approx(1e6, rel=1e-12) and np.isnan(rr[4, 2:]).all()
    np.testing.assert_allclose(rr[5], [-2.0, -1.0, 0.0, 1.0, 2.0], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("k", [60, 100, 200, 300])
def test_real_roots_far_from_the_bracket_midpoint(k):
    """Roots many orders of magnitude below the root bound (Newton from the midpoint shrinks x by a constant
    factor per step; these took the last iterate, e.g. +-1.65e12 for u^5 + 1e300 u^4 - 1): found by the
    splitting steps, every reported root a root."""
    # (not here: roots where every term of the polynomial underflows, e.g. u^3 - 1e-300 u -- open)
    co = np.array([[1.0, 10.0 ** k, 0.0, 0.0, 0.0, -1.0],  # u^4 (u + 10^k) = 1: +-10^(-k/4) (-10^k is out of bound)
                   [1.0, -(10.0 ** k), 0.0, 0.0, 0.0, 1.0],  # u^4 (u - 10^k) = -1: the same two
                   [1.0, 0.0, 0.0, 0.0, 0.0, -(10.0 ** -k)],  # u^5 = 10^-k
                   [0.0, 0.0, 1.0, 0.0, -(10.0 ** -min(k, 200)), 0.0]])  # u (u^2 - 10^-k): 0, +-10^(-k/2)
    rr = S.real_roots(co)
    q = 10.0 ** (-k / 4)
    np.testing.assert_allclose(rr[0, :2], [-q, q], rtol=1e-12)
    np.testing.assert_allclose(rr[1, :2], [-q, q], rtol=1e-12)
    np.testing.assert_allclose(rr[2, :1], [10.0 ** (-k / 5)], rtol=1e-12)
    r3 = 10.0 ** (-min(k, 200) / 2)
    np.testing.assert_allclose(rr[3, :3], [-r3, 0.0, r3], rtol=1e-12)
    assert np.isnan(rr[:3, 2:]).all() and np.isnan(rr[2, 1:]).all() and np.isnan(rr[3, 3:]).all()


def test_split_halves_the_exponent_range():
    """:func:`dualopt.solver._split`: 0 inside a bracket around 0, the geometric mean across orders of magnitude
    (a zero end as the smallest normal float), the midpoint within a factor 2; always strictly inside."""
    lo = np.array([-3.0, 1e-300, 0.0, -1e40, 1.0, -2.0, 5e-324])
    hi = np.array([2.0, 1e50, 1e10, -1e-10, 1.5, 0.0, 1e-300])
    x = S._split(lo, hi)
    np.testing.assert_allclose(x[:5], [0.0, 1e-125, np.sqrt(np.finfo(float).tiny * 1e10), -1e15, 1.25], rtol=1e-12)
    assert x[5] == -np.sqrt(np.finfo(float).tiny * 2.0) and np.all((lo < x) & (x < hi))


def test_real_roots_where_computes_only_the_marked_runs():
    rng = np.random.default_rng(4)
    co = rng.normal(size=(40, 6))
    want = rng.uniform(size=40) < 0.5
    part = S.real_roots_where(want, co)
    assert np.isnan(part[~want]).all()
    np.testing.assert_array_equal(part[want], S.real_roots_core(co)[want])


def _proj_problem(**kw):
    p = {k: np.atleast_1d(np.asarray(v, float)) for k, v in kw.items()}
    m = gen("dual_projection")
    a = [p[k] for k in PROJ_ARGS]
    return StepProblem(law="dual-projection", cost_ref=GEN + "dual_projection:cost",
                       dcost_ref=GEN + "dual_projection:dcost", d2cost_ref=GEN + "dual_projection:d2cost",
                       param_names=PROJ_ARGS, params=p, quintic=m.quintic(*a), bounds=m.bounds(*a))


def test_constrained_minimiser_compares_box_ends():
    prob = _proj_problem(b1=[1.0, 1.0], free_err=[-5.0, -0.1], alpha=[0.1, 0.1], lam=[1.0, 1.0], M=[1.0, 1.0])
    free = prob.solve()
    assert free.converged.all() and free.root[0] > 1.0
    res = prob.solve(u_max=1.0)
    assert res.root[0] == pytest.approx(1.0)  # unconstrained minimiser outside the box: box end
    assert res.extra["at_bound"][0]
    grid = np.linspace(-1, 1, 20001)
    V = prob.subset([1]).V(np.broadcast_to(grid, (1, grid.size)))[0]
    assert prob.V(res.root)[1] <= V.min() + 1e-9


def test_stepproblem_json_round_trip():
    prob = _proj_problem(b1=[0.5, -2.0], free_err=[1.0, 0.3], alpha=[0.1, 0.01], lam=[1.0, 5.0], M=[2.0, 1.1])
    prob.solve()
    d = json.loads(json.dumps(prob.to_dict(1)))
    back = StepProblem.from_dict(d)
    assert back.R == 1 and back.law == "dual-projection"
    res = back.solve()
    assert res.root[0] == pytest.approx(prob.u[1], rel=1e-12)
    sp = prob.scalar_problem(0)
    assert sp["dV"](prob.u[0]) == pytest.approx(0.0, abs=1e-9)


def test_batched_solve_large():
    """R = 10^4 projection problems in one call all converge (its speed is measured by ``dualopt bench``)."""
    rng = np.random.default_rng(2)
    R = 10_000
    prob = _proj_problem(b1=rng.uniform(0.1, 3, R), free_err=rng.normal(size=R), alpha=rng.uniform(1e-3, 1, R),
                         lam=rng.uniform(0, 10, R), M=1 + rng.uniform(0, 10, R))
    res = prob.solve("chandrupatla")
    assert res.converged.all()
