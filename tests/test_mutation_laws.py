"""Value tests of :mod:`dualopt.laws`: every per-step law against hand-written formulas or an independent minimiser.

The closed forms are typed here from the thesis ((3.7)/(3.41), (3.12), (5.3),
(5.7), (5.10)), in the notation e = free_err, g = P_bc'z, c = z'P_cc z; the
quintic laws are compared with a dense grid plus a bounded scalar minimiser
on the generated cost V itself, never with the quintic they solve.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from dualopt import laws
from dualopt import solver
from dualopt._generated import closed_forms as cf
from dualopt._generated import dual_gain as dg
from dualopt._generated import dual_ls as dl
from dualopt._generated import dual_minmax as dm
from dualopt._generated import dual_pole_placement as dpp
from dualopt._generated import dual_projection as dp
from dualopt._generated import dual_taylor as dt

R = 5
rng = np.random.default_rng(1616)
B1 = rng.uniform(0.5, 1.5, R) * np.array([1, -1, 1, -1, 1])
E = rng.uniform(-1.5, 1.5, R)
ALPHA = rng.uniform(0.05, 0.4, R)
LAM = rng.uniform(0.1, 0.9, R)
M = 1.0 + rng.uniform(0.2, 2.0, R)
PBB = rng.uniform(0.05, 0.5, R)
G = rng.uniform(-0.2, 0.2, R)
C = rng.uniform(0.1, 1.0, R)
SOLVE = (solver.CHANDRUPATLA, 1e-12, 4 * np.finfo(float).eps, 200)


def argmin(f, lo, hi, n=20001):
    """Minimiser of the scalar-in, vector-out f (one run) on [lo, hi]: a dense grid, then a bounded minimiser."""
    grid = np.linspace(lo, hi, n)
    vals = f(grid)
    i = int(np.nanargmin(vals))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, n - 1)]
    return minimize_scalar(lambda x: float(f(np.array([x]))[0]), bounds=(a, b), method="bounded",
                           options={"xatol": 1e-13}).x


def test_ls_terms_core():
    P = rng.normal(size=(R, 4, 4))
    z = rng.normal(size=(R, 3))
    others = np.array([0, 2, 3])
    n = 1
    P_bb, Pbc_z, zPccz = laws.ls_terms_core(P, z, n, others, np.zeros((R, 3)))
    np.testing.assert_array_equal(P_bb, P[:, 1, 1])
    np.testing.assert_allclose(Pbc_z, np.einsum("ri,ri->r", P[:, 1, others], z), rtol=1e-13)
    Pcc = P[:, others][:, :, others]
    np.testing.assert_allclose(zPccz, np.einsum("ri,rij,rj->r", z, Pcc, z), rtol=1e-12)


def test_as_coeffs():
    c = laws.as_coeffs([[1, 2, 3, 4, 5, 6]])
    assert c.dtype == float and c.shape == (1, 6)


def test_str_law_is_3_41_with_the_guard_only_at_alpha_0():
    u, b1, changed, q2, q1, q0 = laws.str_law(B1, E, ALPHA, 0.0, 10.0, False, 0.0)  # b1_min above every |b1|
    np.testing.assert_allclose(u, -B1 * E / (B1**2 + ALPHA), rtol=1e-13)
    np.testing.assert_array_equal(b1, B1)
    assert not changed.any()
    np.testing.assert_allclose((q2, q1, q0), (B1**2 + ALPHA, 2 * B1 * E, E**2), rtol=1e-13)
    a0 = np.array([0.0, 0.0, 0.3])
    u, b1, changed, *_ = laws.str_law(np.array([0.01, 0.5, 0.01]), np.array([0.2, 0.2, 0.2]), a0, 1.0, 0.1, False,
                                      0.0)
    assert changed.tolist() == [True, False, False]
    np.testing.assert_allclose(b1, [0.1, 0.5, 0.01])
    np.testing.assert_allclose(u, [-2.0, -0.4, -0.01 * 0.2 / (0.01**2 + 0.3)], rtol=1e-13)
    u, *_ = laws.str_law(B1, E, ALPHA, 0.0, 0.0, True, 0.1)
    np.testing.assert_allclose(u, np.clip(-B1 * E / (B1**2 + ALPHA), -0.1, 0.1), rtol=1e-13)


def test_one_step_ahead_and_model_reference():
    u, b1, changed, q2, q1, q0 = laws.one_step_ahead_law(B1, E, 0.0, 0.0, False, 0.0)
    np.testing.assert_allclose(u, -E / B1, rtol=1e-13)
    np.testing.assert_allclose((q2, q1, q0), (B1**2, 2 * B1 * E, E**2), rtol=1e-13)
    assert not changed.any()
    u, b1, changed, *_ = laws.one_step_ahead_law(np.array([0.01, -2.0]), np.array([0.3, 0.3]), -1.0, 0.1, True, 1.0)
    np.testing.assert_allclose(b1, [-0.1, -2.0])
    assert changed.tolist() == [True, False]
    np.testing.assert_allclose(u, [1.0, 0.15])  # 3.0 clipped to u_max
    y_ref, y_model = rng.normal(size=R), rng.normal(size=R)
    u, b1, changed = laws.model_reference_law(B1, E, y_ref, y_model, 0.0, 0.0)
    np.testing.assert_allclose(u, -(E + y_ref - y_model) / B1, rtol=1e-12)
    u, b1, changed = laws.model_reference_law(np.array([0.01]), np.array([0.0]), np.array([1.0]), np.array([0.5]),
                                              1.0, 0.1)
    assert b1[0] == 0.1 and changed[0] and u[0] == pytest.approx(-5.0)


def test_cautious_is_5_3():
    u, _, q2, q1, q0 = laws.cautious_law(B1, E, PBB, G, C, False, 0.0)
    np.testing.assert_allclose(u, -(G + B1 * E) / (PBB + B1**2), rtol=1e-13)
    np.testing.assert_allclose((q2, q1, q0), (PBB + B1**2, 2 * (G + B1 * E), C + E**2), rtol=1e-13)
    u2, *_ = laws.cautious_law(B1, E, PBB, G, C, True, 0.05)
    np.testing.assert_allclose(u2, np.clip(u, -0.05, 0.05))


def test_finite_or():
    u, bad = laws.finite_or(np.array([1.0, np.nan, np.inf, np.nan]), np.array([5.0, 6.0, 7.0, np.nan]))
    assert u.tolist() == [1.0, 6.0, 7.0, 0.0] and bad.tolist() == [False, True, True, True]


def test_padilla_is_5_10_with_lam_clipped():
    lam = np.array([0.3, 1.5, -0.5, 0.7, 0.0])
    u, bad, at_end, lam_used, u_ce, q2, q1, q0 = laws.padilla_law(B1, E, lam, PBB, G, C, False, 0.0)
    lc = np.clip(lam, 0, 1)
    np.testing.assert_array_equal(lam_used, lc)
    np.testing.assert_allclose(u, -((1 - lc) * G + B1 * E) / ((1 - lc) * PBB + B1**2), rtol=1e-12)
    np.testing.assert_allclose(u_ce, -E / B1, rtol=1e-13)
    np.testing.assert_allclose((q2, q1, q0), ((1 - lc) * PBB + B1**2, 2 * ((1 - lc) * G + B1 * E),
                                              (1 - lc) * C + E**2), rtol=1e-12)
    assert not bad.any() and not at_end.any()
    # b1 = 0 and lam = 1: (5.10) is 0/0, the fallback (3.12) is -e/0: both non-finite -> 0
    with np.errstate(all="ignore"):
        u, bad, *_ = laws.padilla_law(np.array([0.0]), np.array([0.5]), np.array([1.0]), np.array([0.2]),
                                      np.array([0.0]), np.array([0.3]), False, 0.0)
    assert bad[0] and u[0] == 0.0
    # q2 = 0 (b1 = 0, lam = 1) with a bound: the end of lower V (q1 = 2 b1 e = 0 ties: the sign of u_free)
    with np.errstate(all="ignore"):
        u, bad, at_end, *_ = laws.padilla_law(np.array([0.0]), np.array([0.5]), np.array([1.0]), np.array([0.2]),
                                              np.array([0.0]), np.array([0.3]), True, 2.0)
    assert at_end[0] and u[0] == 2.0


def test_goodwin_is_5_7_and_falls_back_where_not_convex():
    lam = np.array([0.2, 0.3, 50.0, 0.1, 0.4])
    u, bad, at_end, nonconvex, curv, u_g, u_w, q2, q1, q0 = laws.goodwin_law(B1, E, ALPHA, lam, PBB, G, C, False, 0.0)
    want_curv = B1**2 + ALPHA - lam * PBB
    np.testing.assert_allclose(curv, want_curv, rtol=1e-12)
    np.testing.assert_allclose(u_g, -(B1 * E - lam * G) / want_curv, rtol=1e-12)
    np.testing.assert_allclose(u_w, -B1 * E / (B1**2 + ALPHA), rtol=1e-13)
    assert nonconvex.tolist() == [False, False, True, False, False]
    np.testing.assert_allclose(u, np.where(nonconvex, u_w, u_g), rtol=1e-13)
    np.testing.assert_allclose((q2, q1, q0), (want_curv, 2 * (B1 * E - lam * G), E**2 - lam * (C + 1)), rtol=1e-12)
    u, bad, at_end, *_ = laws.goodwin_law(B1, E, ALPHA, lam, PBB, G, C, True, 0.5)
    q1b = 2 * (B1 * E - lam * G)
    assert at_end.tolist() == [False, False, True, False, False]
    assert u[2] == (-0.5 if q1b[2] > 0 else 0.5)


def test_taylor_law_and_its_fallbacks():
    u, bad, at_end, negF, nonconvex, D, E_, F, u_c, q2, q1, q0 = laws.taylor_law(B1, E, ALPHA, LAM, M, False, 0.0)
    np.testing.assert_allclose(np.stack([D, E_, F]), np.stack(dt.coefficients(B1, E, ALPHA, LAM, M)), rtol=1e-13)
    np.testing.assert_allclose(np.stack([q2, q1, q0]), np.stack(dt.quadratic(B1, E, ALPHA, LAM, M)), rtol=1e-13)
    np.testing.assert_allclose(u_c, -B1 * E / (B1**2 + ALPHA), rtol=1e-13)
    law = dt.law(B1, E, ALPHA, LAM, M)
    np.testing.assert_allclose(u, np.where(q2 > 0, law, u_c), rtol=1e-13)
    np.testing.assert_array_equal(nonconvex, ~(q2 > 0))
    np.testing.assert_array_equal(negF, LAM * F < 0)
    # the minimiser of the quadratic (3.24) where it is convex
    conv = q2 > 0
    np.testing.assert_allclose(u[conv], (-q1 / (2 * q2))[conv], rtol=1e-10)
    # a large lam makes (3.24) non-convex somewhere: u falls back to u_c there
    big = np.full(R, 40.0)
    u, bad, at_end, negF, nonconvex, D, E_, F, u_c, q2, q1, q0 = laws.taylor_law(B1, E, ALPHA, big, M, False, 0.0)
    assert nonconvex.any()
    np.testing.assert_allclose(u[nonconvex], u_c[nonconvex], rtol=1e-13)
    u2, *_, q2b, q1b, q0b = laws.taylor_law(B1, E, ALPHA, big, M, True, 0.01)
    np.testing.assert_array_equal(np.abs(u2[nonconvex]), 0.01)


def test_dual_projection_law_is_the_minimiser_of_3_14():
    out = laws.dual_projection_law(B1, E, ALPHA, LAM, M, *SOLVE, False, 0.0, False, False, 1e-9)
    u, status, iters, valid, degenerate, u_bracket, not_global, fell_back, u_c, u_l, coeffs = out
    np.testing.assert_allclose(np.stack([u_c, u_l]), np.stack(dp.bounds(B1, E, ALPHA, LAM, M)), rtol=1e-14)
    np.testing.assert_allclose(coeffs, dp.quintic(B1, E, ALPHA, LAM, M), rtol=1e-14)
    assert (status == 0).all() and valid.all() and (iters > 0).all()
    for r in range(R):
        want = argmin(lambda x: dp.cost(x, B1[r], E[r], ALPHA[r], LAM[r], M[r]), -4, 4)
        assert abs(u[r] - want) < 1e-7
    lam0 = np.where(np.arange(R) == 2, 0.0, LAM)
    u0, status0, iters0, *_ = laws.dual_projection_law(B1, E, ALPHA, lam0, M, *SOLVE, True, 0.05, False, False, 1e-9)
    assert u0[2] == np.clip(-B1[2] * E[2] / (B1[2]**2 + ALPHA[2]), -0.05, 0.05) and iters0[2] == 0
    np.testing.assert_allclose(np.abs(u0), np.minimum(np.abs(u), 0.05), rtol=1e-9)


def test_dual_ls_law_is_the_minimiser_of_5_11():
    out = laws.dual_ls_law(B1, E, ALPHA, LAM, PBB, G, C, *SOLVE, False, 0.0, False, False, 1e-9)
    u, status, iters, valid, degenerate, u_bracket, not_global, fell_back, u_pol, u_zero, coeffs = out
    np.testing.assert_allclose(np.stack([u_pol, u_zero]), np.stack(dl.bounds(B1, E, ALPHA, LAM, PBB, G, C)),
                               rtol=1e-14)
    np.testing.assert_allclose(coeffs, dl.quintic(B1, E, ALPHA, LAM, PBB, G, C), rtol=1e-14)
    for r in range(R):
        want = argmin(lambda x: dl.cost(x, B1[r], E[r], ALPHA[r], LAM[r], PBB[r], G[r], C[r]), -4, 4)
        assert abs(u[r] - want) < 1e-7
    lam0 = np.where(np.arange(R) == 1, 0.0, LAM)
    u0, _, iters0, *_ = laws.dual_ls_law(B1, E, ALPHA, lam0, PBB, G, C, *SOLVE, False, 0.0, False, False, 1e-9)
    assert u0[1] == pytest.approx(-B1[1] * E[1] / (B1[1]**2 + ALPHA[1]), rel=1e-13) and iters0[1] == 0
    assert (iters0[[0, 2, 3, 4]] > 0).all()


def test_wittenmark_numerator_and_law():
    N = laws.wittenmark_numerator(PBB, G, C)
    np.testing.assert_allclose(N, PBB * (C + 1) - G**2, rtol=1e-12)
    out = laws.wittenmark_law(B1, E, ALPHA, LAM, PBB, G, C, *SOLVE, False, 0.0, False, False, 1e-9)
    u, N2 = out[0], out[-1]
    np.testing.assert_array_equal(N2, N)
    for r in range(R):
        want = argmin(lambda x: cf.wittenmark_cost(x, B1[r], E[r], ALPHA[r], LAM[r], PBB[r], G[r], C[r]), -4, 4)
        assert abs(u[r] - want) < 1e-7
    lam_eff = LAM * N
    np.testing.assert_allclose(np.stack(out[8:10]), np.stack(dl.bounds(B1, E, ALPHA, lam_eff, PBB, G, C)),
                               rtol=1e-13)
    # P not positive definite (g^2 > P_bb (c + 1)): N <= 0, the learning term is dropped -> (3.7)
    g_bad = np.sqrt(PBB * (C + 1)) * 1.5
    out = laws.wittenmark_law(B1, E, ALPHA, LAM, PBB, g_bad, C, *SOLVE, False, 0.0, False, False, 1e-9)
    assert (out[-1] < 0).all()
    np.testing.assert_allclose(out[0], -B1 * E / (B1**2 + ALPHA), rtol=1e-13)
    assert (out[2] == 0).all()


def test_dual_gain_law_is_the_global_minimiser_of_3_35():
    u, nonfinite, n_real, u_ce, coeffs = laws.dual_gain_law(B1, E, ALPHA, LAM, M, False, 0.0)
    np.testing.assert_allclose(u_ce, -E / B1, rtol=1e-13)
    np.testing.assert_allclose(coeffs, dg.quintic(B1, E, ALPHA, LAM, M), rtol=1e-14)
    assert not nonfinite.any()
    for r in range(R):
        # the gain cost has poles where M + u^2 = 1: M > 1 here, so it is smooth; search wide
        want = argmin(lambda x: dg.cost(x, B1[r], E[r], ALPHA[r], LAM[r], M[r]), -6, 6, n=60001)
        assert abs(u[r] - want) < 1e-6
        roots = np.roots(coeffs[r])
        assert n_real[r] == np.sum(np.abs(roots.imag) < 1e-6)
    lam0 = np.where(np.arange(R) == 0, 0.0, LAM)
    u0, *_ = laws.dual_gain_law(B1, E, ALPHA, lam0, M, True, 0.1)
    assert u0[0] == np.clip(-B1[0] * E[0] / (B1[0]**2 + ALPHA[0]), -0.1, 0.1)
    assert (np.abs(u0) <= 0.1 + 1e-15).all()
    ub, *_ = laws.dual_gain_law(B1, E, ALPHA, LAM, M, True, 0.1)
    for r in range(R):
        want = argmin(lambda x: dg.cost(x, B1[r], E[r], ALPHA[r], LAM[r], M[r]), -0.1, 0.1)
        assert abs(ub[r] - want) < 1e-7
    with np.errstate(all="ignore"):
        u, nonfinite, *_ = laws.dual_gain_law(np.array([np.nan]), E[:1], ALPHA[:1], LAM[:1], M[:1], False, 0.0)
    assert nonfinite[0] and u[0] == 0.0


def _minmax(x, r):
    args = (B1[r], E[r], ALPHA[r], LAM[r], M[r])
    return np.maximum(dm.vc(x, *args), dm.v1(x, *args))


@pytest.mark.parametrize("umax", [None, 0.2])
def test_dual_minmax_law_minimises_the_max(umax):
    has, um = umax is not None, 0.0 if umax is None else umax
    u, nonfinite, branch, differs, u_far, u_c, u_l, quart = laws.dual_minmax_law(B1, E, ALPHA, LAM, M, has, um)
    np.testing.assert_allclose(np.stack([u_c, u_l]), np.stack(dp.bounds(B1, E, ALPHA, LAM, M)), rtol=1e-14)
    np.testing.assert_allclose(quart, dm.crossing_poly(B1, E, ALPHA, LAM, M), rtol=1e-14)
    lim = 4.0 if umax is None else umax
    for r in range(R):
        grid = np.linspace(-lim, lim, 40001)
        vals = _minmax(grid, r)
        assert _minmax(np.array([u[r]]), r)[0] <= vals.min() + 1e-12
        args = (B1[r], E[r], ALPHA[r], LAM[r], M[r])
        vc, v1 = float(dm.vc(u[r], *args)), float(dm.v1(u[r], *args))
        if abs(vc - v1) < 1e-9 * (1 + abs(vc)):
            assert branch[r] == 2.0
        else:
            assert branch[r] == (1.0 if vc > v1 else 0.0)
    if umax is not None:
        assert (np.abs(u) <= umax).all()


def test_dual_minmax_branches_and_far_crossing():
    # (b1, e, alpha, lam, M): V_1 dominant at the optimum; a crossing that is not the farther one; one that is
    runs = np.array([[0.758, -0.057, 0.889, 46.8, 2.073], [1.347, -0.921, 0.041, 0.001, 3.44],
                     [1.439, -0.444, 0.135, 4.05, 2.576]]).T
    u, nonfinite, branch, differs, u_far, u_c, u_l, quart = laws.dual_minmax_law(*runs, False, 0.0)
    assert branch.tolist() == [0.0, 2.0, 2.0] and differs.tolist() == [False, True, False]
    roots = solver.real_roots(quart)
    for r in (1, 2):
        fin = roots[r][np.isfinite(roots[r])]
        assert np.min(np.abs(fin - u[r])) < 1e-9  # u is a crossing
        assert u_far[r] == fin[np.argmax(np.abs(fin))]
    assert abs(u_far[2] - u[2]) <= 1e-9 * (1 + abs(u[2])) < abs(u_far[1] - u[1])
    assert not nonfinite.any()
    # V_c dominant: a small box keeps u far from u_c = -e/b1, where (b1 u + e)^2 exceeds V_1
    u, nonfinite, branch, *_ = laws.dual_minmax_law(*(np.array([x]) for x in (1.0, 2.0, 0.1, 0.1, 1.5)), True, 0.1)
    assert branch[0] == 1.0 and u[0] == -0.1
    with np.errstate(all="ignore"):
        u, nonfinite, *_ = laws.dual_minmax_law(*(np.array([x]) for x in (np.nan, 0.8, 0.1, 0.8, 1.5)), False, 0.0)
    assert nonfinite[0] and u[0] == 0.0


def test_minmax_candidate_rejects_outside_the_box_and_keeps_ties_first():
    r = 0
    args = (B1[r:r + 1], E[r:r + 1], ALPHA[r:r + 1], LAM[r:r + 1], M[r:r + 1])
    inf = np.array([np.inf])
    best, u, vc, v1, j = laws._minmax_candidate(np.array([0.5]), *args, True, 0.4, 3, inf, np.array([np.nan]),
                                                np.array([np.nan]), np.array([np.nan]), np.array([-1]))
    assert best[0] == np.inf and np.isnan(u[0]) and j[0] == -1  # |0.5| > u_max: rejected
    best, u, vc, v1, j = laws._minmax_candidate(np.array([0.3]), *args, True, 0.4, 3, inf, np.array([np.nan]),
                                                np.array([np.nan]), np.array([np.nan]), np.array([-1]))
    assert u[0] == 0.3 and j[0] == 3 and best[0] == max(vc[0], v1[0])
    assert vc[0] == dm.vc(0.3, *[x[0] for x in args]) and v1[0] == dm.v1(0.3, *[x[0] for x in args])
    b2, u2, *_, j2 = laws._minmax_candidate(np.array([0.3]), *args, False, 0.0, 4, best, u, vc, v1, j)
    assert j2[0] == 3 and u2[0] == 0.3  # a tie keeps the first
    b3, u3, *_ = laws._minmax_candidate(np.array([np.nan]), *args, False, 0.0, 5, inf, u, vc, v1, j)
    assert b3[0] == np.inf


def test_elementwise_names_are_functions():
    assert all(callable(getattr(laws, n)) for n in laws.ELEMENTWISE)
    # one entry per elementwise law function (pole-placement, dual-pole-placement and dual-plant-model added 5,
    # projection_M_core 1)
    assert len(set(laws.ELEMENTWISE)) == len(laws.ELEMENTWISE) == 23


# ---- edges of the branches, and the solver options passed through
def test_ls_terms_with_a_zero_P_bb():
    P = np.zeros((1, 2, 2))
    P[0, 0, 0], P[0, 0, 1], P[0, 1, 0], P[0, 1, 1] = 0.0, 0.5, 0.5, 2.0
    P_bb, Pbc_z, zPccz = laws.ls_terms_core(P, np.array([[3.0]]), 0, np.array([1]), np.zeros((1, 1)))
    assert (P_bb[0], Pbc_z[0], zPccz[0]) == (0.0, 1.5, 18.0)


def test_one_step_ahead_quadratic_at_b1_0():
    with np.errstate(all="ignore"):
        u, b1, changed, q2, q1, q0 = laws.one_step_ahead_law(np.array([0.0]), np.array([0.5]), 0.0, 0.0, False, 0.0)
    assert (q2[0], q1[0], q0[0]) == (0.0, 0.0, 0.25) and np.isinf(u[0]) and not changed[0]


def test_goodwin_curvature_exactly_zero_is_not_convex():
    # b1^2 + alpha = lam P_bb: (5.7) divides by zero, u is (3.7)
    with np.errstate(all="ignore"):
        out = laws.goodwin_law(np.array([1.0]), np.array([0.5]), np.array([0.0]), np.array([2.0]), np.array([0.5]),
                               np.array([0.1]), np.array([0.2]), False, 0.0)
    u, bad, at_end, nonconvex, curv = out[:5]
    assert curv[0] == 0.0 and nonconvex[0] and u[0] == -0.5


def test_taylor_negative_F_needs_lam_and_q2_0_is_not_convex():
    u, bad, at_end, negF, nonconvex, D, E_, F, u_c, q2, q1, q0 = laws.taylor_law(
        B1, E, ALPHA, np.zeros(R), M, False, 0.0)
    assert not negF.any()  # lam = 0: no learning term, whatever the sign of F
    np.testing.assert_allclose(u, u_c, rtol=1e-13)
    # e = 0, b1 = 1, alpha = 0, M = 2: F = -1/4 at v = u_c = 0, so lam = 4 makes q2 = F lam + alpha + b1^2 = 0
    with np.errstate(all="ignore"):
        out = laws.taylor_law(*(np.array([x]) for x in (1.0, 0.0, 0.0, 4.0, 2.0)), False, 0.0)
    assert out[9][0] == 0.0 and out[4][0] and out[0][0] == 0.0  # q2 = 0: not convex, u = u_c


def _ls_args(b1=B1, e=E, alpha=ALPHA, lam=LAM, P_bb=PBB, g=G, c=C):
    return b1, e, alpha, lam, P_bb, g, c


@pytest.mark.parametrize("law", [laws.dual_ls_law, laws.wittenmark_law])
def test_ls_laws_pass_method_box_and_policy_through(law):
    base = law(*_ls_args(), *SOLVE, False, 0.0, False, False, 1e-9)
    bis = law(*_ls_args(), solver.BISECT, 1e-12, 4 * np.finfo(float).eps, 200, False, 0.0, False, False, 1e-9)
    np.testing.assert_allclose(bis[0], base[0], atol=1e-10)
    assert (bis[2] > base[2]).all()  # bisection: more iterations than Chandrupatla
    # the box: u is the minimiser of V on [-u_max, u_max] (the cost of the law: (5.11), or (5.8))
    V = dl.cost if law is laws.dual_ls_law else cf.wittenmark_cost
    umax = 0.5 * float(np.abs(base[0]).max())
    boxed = law(*_ls_args(), *SOLVE, True, umax, False, False, 1e-9)
    for r in range(R):
        want = argmin(lambda x: V(x, B1[r], E[r], ALPHA[r], LAM[r], PBB[r], G[r], C[r]), -umax, umax)
        assert abs(boxed[0][r] - want) < 1e-7
    # policy global: u is the global minimiser over the real roots of the law's quintic, to the bit
    pol = law(*_ls_args(), *SOLVE, False, 0.0, True, False, 1e-9)
    lam_eff = LAM if law is laws.dual_ls_law else LAM * laws.wittenmark_numerator(PBB, G, C)
    coeffs = dl.quintic(B1, E, ALPHA, lam_eff, PBB, G, C)
    g = solver.global_minimise(lambda u: V(u, B1, E, ALPHA, LAM, PBB, G, C), coeffs)
    np.testing.assert_array_equal(pol[0], g.u)
    assert (pol[0] != base[0]).any()  # the bracketed roots differ from it in the last bits somewhere


def test_dual_ls_verify_global_is_passed_through():
    # P not positive definite (g^2 > P_bb (c + 1)): (5.15)-(5.18) give no guarantee, and here the bracketed
    # root is not the global minimiser
    run = [np.array([x]) for x in (1.6378, 1.3883, 0.0543, 1.0523, 1.6256, 1.6244, 0.1482)]
    with np.errstate(all="ignore"):
        on = laws.dual_ls_law(*run, *SOLVE, False, 0.0, False, True, 1e-9)
        off = laws.dual_ls_law(*run, *SOLVE, False, 0.0, False, False, 1e-9)
    assert bool(on[6][0]) and not bool(off[6][0])


def test_wittenmark_numerator_at_P_bb_0_and_its_closed_rows():
    with np.errstate(all="ignore"):
        N = laws.wittenmark_numerator(np.array([0.0]), np.array([0.5]), np.array([0.3]))
    assert N[0] == pytest.approx(-0.25, rel=1e-14)
    g_bad = np.sqrt(PBB * (C + 1)) * 1.5
    with np.errstate(all="ignore"):  # V of (5.8) has poles at the real roots of h'Ph + 1 when P is not definite
        out = laws.wittenmark_law(B1, E, ALPHA, LAM, PBB, g_bad, C, *SOLVE, False, 0.0, True, True, 1e-9)
    u, status, iters, valid, degenerate, u_bracket, not_global, fell_back = out[:8]
    np.testing.assert_allclose(u, -B1 * E / (B1**2 + ALPHA), rtol=1e-12)  # (3.7), also under policy global
    assert (status == solver.CONVERGED).all() and not fell_back.any() and (iters == 0).all()


def _draws(n, seed):
    r = np.random.default_rng(seed)
    b1 = r.uniform(0.2, 2.0, n) * r.choice([-1.0, 1.0], n)
    return (b1, r.uniform(-2.0, 2.0, n), r.uniform(0.0, 1.0, n) * (r.random(n) < 0.8), 10 ** r.uniform(-3, 2, n),
            1.0 + r.uniform(0.0, 3.0, n))


@pytest.mark.parametrize("umax", [None, 0.3])
def test_dual_minmax_law_on_many_draws(umax):
    """u minimises max(V_c, V_1) (a grid) on 301 draws; branch, u_far and differs as (3.26)-(3.29) say."""
    b1, e, a, lam, M_ = (np.r_[x, y] for x, y in zip(_draws(300, 7), (1.0, 0.0, 0.1, 0.8, 1.5)))  # + an even V
    has, um = umax is not None, 0.0 if umax is None else umax
    with np.errstate(all="ignore"):  # large candidates of (3.29) overflow V_c, V_1 to inf, which are not taken
        u, nonfinite, branch, differs, u_far, u_c, u_l, quart = laws.dual_minmax_law(b1, e, a, lam, M_, has, um)
    reach = np.maximum(np.abs(u_c), np.where(np.isfinite(u_l), np.abs(u_l), 0.0))  # u_l = inf where alpha = 0
    L = np.maximum(reach, np.abs(u)) * 1.5 + 1.0 if umax is None else np.full(b1.shape, umax)
    grid = np.linspace(-1.0, 1.0, 4001)[None, :] * L[:, None]
    args = [x[:, None] for x in (b1, e, a, lam, M_)]
    best = np.maximum(dm.vc(grid, *args), dm.v1(grid, *args)).min(axis=1)
    at_u = np.maximum(dm.vc(u, b1, e, a, lam, M_), dm.v1(u, b1, e, a, lam, M_))
    assert (at_u <= best + 1e-12 * (1 + np.abs(best))).all()
    assert not nonfinite.any()
    if umax is not None:
        assert (np.abs(u) <= umax).all()
    # the branch from u: a crossing (V_c = V_1 at u, u a root of (3.29)), else which of the two dominates
    vc, v1 = dm.vc(u, b1, e, a, lam, M_), dm.v1(u, b1, e, a, lam, M_)
    roots = solver.real_roots(quart)
    is_root = np.nanmin(np.abs(roots - u[:, None]), axis=1, initial=np.inf) == 0.0
    np.testing.assert_array_equal(branch == 2.0, is_root)
    np.testing.assert_array_equal(branch[~is_root], np.where(vc > v1, 1.0, 0.0)[~is_root])
    far = np.array([row[np.isfinite(row)][np.argmax(np.abs(row[np.isfinite(row)]))] if np.isfinite(row).any()
                    else np.nan for row in roots])
    np.testing.assert_array_equal(np.isnan(u_far), np.isnan(far))
    np.testing.assert_array_equal(u_far[np.isfinite(far)], far[np.isfinite(far)])
    np.testing.assert_array_equal(differs, is_root & np.isfinite(far) & (np.abs(far - u) > 1e-9 * (1 + np.abs(u))))
    # which candidate won: the crossings and u_l (and with a box, its ends) each somewhere. u_c, -u_l and 0 never
    # win alone: max(V_c, V_1) = V_1 at u_c decreases toward a crossing or a stationary point of V_1;
    # V_c(-u_l) >= V_c(u_l) (u_l has the sign of u_c) while V_1 is even; 0 is a local maximum of V_1 unless u_l = 0
    kinds = {"crossing": is_root, "u_l": (u == u_l) & ~is_root}
    if umax is not None:
        kinds["box end"] = np.abs(u) == umax
    assert all(m.any() for m in kinds.values()), str({k: int(m.sum()) for k, m in kinds.items()})


def test_dual_gain_law_on_many_draws():
    b1, e, a, lam, M_ = _draws(7, 11)  # R = 7: not the five roots of the quintic
    lam[0], lam[1] = 0.0, 1.0
    u, nonfinite, n_real, u_ce, coeffs = laws.dual_gain_law(b1, e, a, lam, M_, False, 0.0)
    assert u[0] == -b1[0] * e[0] / (b1[0] ** 2 + a[0])  # lam = 0: (3.7) itself
    for r in range(7):
        want = argmin(lambda x: dg.cost(x, b1[r], e[r], a[r], lam[r], M_[r]), -8, 8, n=80001)
        assert abs(u[r] - want) < 1e-6
        assert n_real[r] == np.sum(np.abs(np.roots(coeffs[r]).imag) < 1e-6)
    ub, *_ = laws.dual_gain_law(np.array([1.0, 1.0]), np.array([-0.05, 3.0]), np.array([0.0, 0.0]), np.zeros(2),
                                np.array([2.0, 2.0]), True, 0.5)
    assert ub.tolist() == [0.05, -0.5]  # lam = 0: (3.7) inside the box, and clipped from below
    with np.errstate(all="ignore"):
        out = laws.dual_gain_law(np.array([0.0]), np.array([0.5]), np.array([0.2]), np.array([0.5]), np.array([2.0]),
                                 False, 0.0)
    assert np.isfinite(out[2][0])


def test_dual_minmax_all_non_finite_is_branch_0():
    with np.errstate(all="ignore"):
        u, nonfinite, branch, *_ = laws.dual_minmax_law(*(np.array([x]) for x in (np.nan, 0.8, 0.1, 0.8, 1.5)),
                                                        False, 0.0)
    assert nonfinite[0] and branch[0] == 0.0


def test_dual_minmax_box_ends_and_the_fallback():
    # e = 0 (V_c, V_1 even) and a box inside the crossings: both ends tie, the first (-u_max) is kept
    u, nonfinite, branch, *_ = laws.dual_minmax_law(*(np.array([x]) for x in (1.0, 0.0, 0.1, 0.8, 1.5)), True, 0.05)
    assert u[0] == -0.05 and branch[0] == 0.0
    # e < 0: u_c = 2 lies beyond the box, V_c dominates at the nearer end +u_max
    u, nonfinite, branch, *_ = laws.dual_minmax_law(*(np.array([x]) for x in (1.0, -2.0, 0.1, 0.1, 1.5)), True, 0.1)
    assert u[0] == 0.1 and branch[0] == 1.0
    # M = nan: every candidate's V_1 is nan, u falls back to (3.7) of the finite b1, e, alpha
    with np.errstate(all="ignore"):
        u, nonfinite, *_ = laws.dual_minmax_law(*(np.array([x]) for x in (1.0, 0.5, 0.25, 0.8, np.nan)), False, 0.0)
    assert nonfinite[0] and u[0] == -0.5 / 1.25


def test_dual_projection_law_passes_method_box_and_policy_through():
    args = (B1, E, ALPHA, LAM, M)
    base = laws.dual_projection_law(*args, *SOLVE, False, 0.0, False, False, 1e-9)
    bis = laws.dual_projection_law(*args, solver.BISECT, 1e-12, 4 * np.finfo(float).eps, 200, False, 0.0, False,
                                   False, 1e-9)
    np.testing.assert_allclose(bis[0], base[0], atol=1e-10)
    assert (bis[2] > base[2]).all()
    umax = 0.5 * float(np.abs(base[0]).max())
    boxed = laws.dual_projection_law(*args, *SOLVE, True, umax, False, False, 1e-9)
    for r in range(R):
        want = argmin(lambda x: dp.cost(x, B1[r], E[r], ALPHA[r], LAM[r], M[r]), -umax, umax)
        assert abs(boxed[0][r] - want) < 1e-7
    pol = laws.dual_projection_law(*args, *SOLVE, False, 0.0, True, False, 1e-9)
    g = solver.global_minimise(lambda u: dp.cost(u, *args), dp.quintic(*args))
    np.testing.assert_array_equal(pol[0], g.u)
    assert (pol[0] != base[0]).any()


def test_dual_gain_at_lam_0_is_3_7_to_the_bit():
    # (3.7) itself, not the quintic's root near it (which differs from it in the last bits in about 1 draw of 3)
    b1, e, a, lam, M_ = _draws(60, 13)
    u, *_ = laws.dual_gain_law(b1, e, a, np.zeros(60), M_, False, 0.0)
    np.testing.assert_array_equal(u, -b1 * e / (b1**2 + a))


# ---- the laws' newer functions on hand-made inputs (session 35: the survivors of the fresh laws run)
def test_cautious_falls_back_to_0_on_non_finite_inputs_without_a_warning():
    # e = nan with b1 = 0.7: (5.3) is nan, u is 0 (not b1); with b1 = 0 too: no 0/0 is formed (floating-point
    # errors raise here), and the expected cost's curvature P_bb > 0 is still finite
    b1, e = np.array([0.7, 0.0, -0.7]), np.array([np.nan, np.nan, np.inf])
    with np.errstate(all="raise"):
        u, bad, q2, q1, q0 = laws.cautious_law(b1, e, np.array([0.5, 0.5, 0.5]), np.zeros(3), np.zeros(3), False, 0.0)
    assert u.tolist() == [0.0, 0.0, 0.0] and bad.tolist() == [True, True, True]
    np.testing.assert_array_equal(q2, [0.99, 0.5, 0.99])


def test_plant_model_law_falls_back_to_3_7_where_3_6_is_not_finite():
    # alpha = lam = 0: the Hessian of (3.4) is singular, (3.6) is 0/0 for both inputs: u_p = u_m = u_w of (3.7)
    # (alpha = 0: -e/b1), and the model output (3.3) is C'z_m + b1_hat u_w
    b1, b1_hat, e = np.array([0.8, 1.2]), np.array([0.5, 1.0]), np.array([0.4, -0.6])
    Cz_p, Cz_m, y_ref = np.array([0.3, 0.1]), np.array([0.2, -0.4]), np.array([-0.1, 0.7])
    with np.errstate(all="ignore"):
        u_p, u_m, bad, u_w, y_m, q2, q1, q0 = laws.plant_model_law(b1, b1_hat, e, Cz_p, Cz_m, y_ref,
                                                                   np.array([0.0, 0.3]), np.array([0.0, 0.5]))
    assert bad.tolist() == [True, False]
    assert u_p[0] == u_m[0] == u_w[0] == -0.5
    assert y_m[0] == 0.2 + 0.5 * -0.5
    assert np.isfinite(u_p[1]) and np.isfinite(u_m[1]) and u_p[1] != u_w[1]


def _switch(test, y_p, y_m_last=0.0, e_prev=0.0, dtheta=(0.0, 0.0, 0.0), eps=0.1, y_limit=100.0, delta=0.01,
            armed=False, stopped=False):
    """plant_model_switch on one run; theta - theta_prev = dtheta (p = 3, R = 1)."""
    theta_prev = np.array([[0.3, -0.2, 1.1]])
    out = laws.plant_model_switch(test, np.array([y_p]), np.array([y_m_last]), np.array([e_prev]),
                                  theta_prev + np.array([dtheta]), theta_prev, eps, y_limit, delta, np.array([armed]),
                                  np.array([stopped]))
    return tuple(float(x[0]) for x in out)


def test_plant_model_switch_quantities_by_hand():
    PE, PC, AE = laws.PM_PREDICTION_ERROR, laws.PM_PARAMETER_CHANGE, laws.PM_A_PRIORI_ERROR
    # ||theta(k) - theta(k-1)||^2 over all p = 3 parameters (R = 1 run: not the shape's other axis), signs squared
    assert _switch(PC, 0.5, dtheta=(0.0, 0.0, -0.3))[0] == 1.0  # 0.09 < 0.1
    assert _switch(PC, 0.5, dtheta=(0.0, -0.2, -0.3))[0] == 0.0  # 0.04 + 0.09 = 0.13
    assert _switch(PC, 0.5, dtheta=(-0.5, 0.0, 0.0), eps=0.2)[0] == 0.0  # 0.25, not -0.125
    assert _switch(PC, 0.5, dtheta=(0.0, 0.0, 0.1), eps=0.05)[0] == 1.0  # 0.01, not 2 * 0.1
    # e(k)^2, signs squared; "below eps" is strict
    assert _switch(AE, 0.5, e_prev=-0.5, eps=0.2)[0] == 0.0  # 0.25, not -0.125
    assert _switch(AE, 0.5, e_prev=0.5, eps=0.25)[0] == 0.0  # 0.25 is not below 0.25
    assert _switch(AE, 0.5, e_prev=0.5, eps=0.5)[0] == 1.0
    assert _switch(PE, 0.5, y_m_last=1.0, eps=0.25)[0] == 0.0  # (0.5 - 1)^2 = 0.25
    # y_p^2 > y_limit: lambda = 1 whatever the test's quantity; at y_p^2 = y_limit not
    assert _switch(AE, -3.0, e_prev=2.0, y_limit=8.0)[0] == 1.0
    assert _switch(AE, -3.0, e_prev=2.0, y_limit=9.0)[0] == 0.0
    # R = 3 runs of p = 2 parameters: each run's own two differences
    dth = np.array([[0.2, 0.2], [0.3, 0.0], [0.0, 0.1]])  # ||.||^2 = 0.08, 0.09, 0.01
    lam, *_ = laws.plant_model_switch(PC, np.zeros(3), np.zeros(3), np.zeros(3), dth, np.zeros((3, 2)), 0.085, 1.0,
                                      0.01, np.zeros(3, bool), np.zeros(3, bool))
    assert lam.tolist() == [1.0, 0.0, 1.0]


def test_plant_model_switch_stop_rule_by_hand():
    AE = laws.PM_A_PRIORI_ERROR
    # armed once y_p^2 >= delta (at equality too; the sign of y_p squared)
    assert _switch(AE, -0.5, delta=0.25)[1:] == (1.0, 0.0, 0.0)
    assert _switch(AE, 0.5, delta=0.25)[1:] == (1.0, 0.0, 0.0)
    assert _switch(AE, 0.4, delta=0.25)[1:] == (0.0, 0.0, 0.0)
    # armed: hit where y_p^2 < delta (strict; the sign of y_p squared), once: a stopped run stays stopped
    assert _switch(AE, 0.4, delta=0.25, armed=True)[1:] == (1.0, 1.0, 1.0)
    assert _switch(AE, -0.6, delta=0.25, armed=True)[1:] == (1.0, 0.0, 0.0)
    assert _switch(AE, 0.5, delta=0.25, armed=True)[1:] == (1.0, 0.0, 0.0)
    assert _switch(AE, 0.4, delta=0.25, armed=True, stopped=True)[1:] == (1.0, 0.0, 1.0)
    assert _switch(AE, 0.6, delta=0.25, armed=True, stopped=True)[1:] == (1.0, 0.0, 1.0)


def test_pole_placement_affine_core_by_hand():
    # s1 = p0 b1 + q0; s0 = p0 fe + p1 (y(k-1) - y*(k-1)) + p2 (y(k-2) - y*(k-2)) + q1 u(k-2) + q2 u(k-3) (6.4')
    P = np.array([[2.0, 3.0, 5.0]])
    Q = np.array([[7.0, 11.0, 13.0]])
    s1, s0 = laws.pole_placement_affine_core(P, Q, np.array([0.5]), np.array([0.25]), np.array([[1.0, -2.0]]),
                                             np.array([[0.5, 4.0]]))
    assert s1[0] == 2.0 * 0.5 + 7.0
    assert s0[0] == 2.0 * 0.25 + 3.0 * 1.0 + 5.0 * -2.0 + 11.0 * 0.5 + 13.0 * 4.0  # 51.0


def test_pole_placement_law_by_hand():
    s1 = np.array([2.0, laws.PP_S1_MIN, 0.5 * laws.PP_S1_MIN, 0.0, 2.0])
    s0 = np.array([1.0, 1e-12, 3.0, 3.0, 1.0])
    has = np.array([True, True, True, True, False])
    with np.errstate(all="raise"):  # the degenerate rows form no 1/0
        u, degenerate = laws.pole_placement_law(s1, s0, has)
    assert u.tolist() == [-0.5, -1.0, 0.0, 0.0, 0.0]  # |s1| = PP_S1_MIN is not below it
    assert degenerate.tolist() == [False, False, True, True, False]  # no design: u = 0, not degenerate


# dual pole placement (6.3b): V = (alpha + s1) u^2 / 2 + s0 u + lam / (2 (M + u^2)), typed here
def _pp_V(u, s1, s0, alpha, lam, M_):
    return (alpha + s1) * u ** 2 / 2 + s0 * u + lam / (2 * (M_ + u ** 2))


PP_S1 = np.array([1.15, 0.8, 1.5, 0.9, 1.1])
PP_S0 = np.array([-0.81, -0.4, 0.3, 0.5, -0.2])
PP_ALPHA = np.array([0.0, 0.0, 0.3, 1.0, 0.2])
PP_LAM = np.array([0.0, 0.5, 0.0, 0.0, 0.4])
PP_M = np.array([1.5, 2.0, 1.2, 1.3, 1.4])


def test_dual_pole_placement_law_closed_where_alpha_and_lam_are_0():
    with np.errstate(invalid="ignore"):  # alpha = 0 < lam: the far bound is infinite, dV/du there inf/inf
        out = laws.dual_pole_placement_law(PP_S1, PP_S0, PP_ALPHA, PP_LAM, PP_M, *SOLVE, False, 0.0, False, False,
                                           1e-9)
    u, status, iters = out[:3]
    # alpha = lam = 0: the CE law (6.10) -s0/s1 itself, not solved (dV/du there is 1.1e-16, not 0: a solve would
    # iterate from it)
    assert u[0] == 0.81 / 1.15 and iters[0] == 0
    assert (iters[2:] > 0).all()  # lam = 0 < alpha is solved too (alpha = 0 < lam: the half-line, no iterations)
    # lam = 0 < alpha: V is the quadratic (alpha + s1) u^2 / 2 + s0 u, minimised at -s0 / (s1 + alpha), not -s0/s1
    np.testing.assert_allclose(u[2:4], -PP_S0[2:4] / (PP_S1[2:4] + PP_ALPHA[2:4]), rtol=1e-12)
    # every row: u is the minimiser of (6.3b) (a grid and a bounded minimiser on V typed above)
    for r in range(5):
        want = argmin(lambda x: _pp_V(x, PP_S1[r], PP_S0[r], PP_ALPHA[r], PP_LAM[r], PP_M[r]), -4, 4)
        assert abs(u[r] - want) < 1e-7, r
    assert (status == solver.CONVERGED).all()


def test_dual_pole_placement_law_fallbacks():
    # lam = nan: no decision is finite, u falls back to the CE law -s0/s1 (6.10); with s1 = 0 as well that is
    # not finite either, and u = 0
    s1, s0 = np.array([0.7, 0.0]), np.array([0.3, 0.5])
    with np.errstate(all="ignore"):
        out = laws.dual_pole_placement_law(s1, s0, np.array([0.2, 0.2]), np.array([np.nan, np.nan]), np.array([1.5, 1.5]),
                                           *SOLVE, False, 0.0, False, False, 1e-9)
    u, fell_back = out[0], out[7]
    assert fell_back.tolist() == [True, True]
    assert u.tolist() == [-0.3 / 0.7, 0.0]


def test_dual_pole_placement_law_passes_method_and_policy_through():
    args = (PP_S1, PP_S0, PP_ALPHA + 0.1, PP_LAM + 0.3, PP_M)  # no closed row
    base = laws.dual_pole_placement_law(*args, *SOLVE, False, 0.0, False, False, 1e-9)
    bis = laws.dual_pole_placement_law(*args, solver.BISECT, 1e-12, 4 * np.finfo(float).eps, 200, False, 0.0, False,
                                       False, 1e-9)
    np.testing.assert_allclose(bis[0], base[0], atol=1e-10)
    assert (bis[2] > base[2]).all()  # bisection: more iterations than Chandrupatla
    pol = laws.dual_pole_placement_law(*args, *SOLVE, False, 0.0, True, False, 1e-9)
    g = solver.global_minimise(lambda u: _pp_V(u, *args), dpp.quintic(*args))
    np.testing.assert_array_equal(pol[0], g.u)
    assert (pol[0] != base[0]).any()  # the bracketed roots differ from it in the last bits somewhere


def test_dual_minmax_differs_at_its_threshold():
    """``differs`` is |u_far - u| > 1e-9 (1 + |u|), strictly, at two crossings about 1e-9 apart.

    b1 = 1, alpha = 2, M = 1 and e, lam of order 1e-10, 1e-19: the crossings of V_c = (u + e)^2 and
    V_1 = 2 u^2 + lam / (1 + u^2) near 0 are e -+ sqrt(2 e^2 - lam) (to 1e-22; the quartic's other two roots
    are complex), both well conditioned (every term of (3.29) there is of order 1e-18). max(V_c, V_1) is V_c
    between them, V_1 (increasing in |u|) outside: u is the one on the side of u_c = -e/3, the nearer to 0,
    u_far the other. Their distance d is set around the threshold in steps of one ulp: below, at (an exact tie,
    searched for) and above it.
    """
    n, K = 200, 12
    e = np.repeat(4e-10 * (1 + np.arange(n) * 1e-7), K)
    d0 = 1e-9 * (1 + np.abs(e - 0.5e-9))  # the threshold at u = e - d/2
    d = d0 - np.tile(np.arange(K), n) * np.spacing(d0)
    lam = 2 * e * e - (d / 2) ** 2
    one = np.ones(n * K)
    u, nonfinite, branch, differs, u_far, u_c, u_l, quart = laws.dual_minmax_law(one, e, 2 * one, lam, one, False, 0.0)
    assert (branch == 2.0).all() and not nonfinite.any()
    np.testing.assert_allclose(u, e - d / 2, rtol=0, atol=1e-22)
    np.testing.assert_allclose(u_far, e + d / 2, rtol=0, atol=1e-22)
    dist, thr = np.abs(u_far - u), 1e-9 * (1 + np.abs(u))
    below, tie, above = dist < thr, dist == thr, dist > thr
    assert below.sum() > 100 and tie.sum() > 50 and above.sum() > 100
    assert not differs[below | tie].any() and differs[above].all()
    # the window is narrow: above, d < 1e-9 (2 + |u|); below, d > 1e-9 / (1 + |u|)
    assert (dist[above] < 1e-9 * (2 + np.abs(u[above]))).all() and (dist[below] > 1e-9 / (1 + np.abs(u[below]))).all()


def test_dual_minmax_branch_where_V_c_equals_V_1_everywhere():
    # b1 = alpha = 1, e = lam = 0: V_c = V_1 = u^2, the quartic (3.29) is 0 (no crossing found), u = 0 with
    # V_c = V_1 there: V_c does not dominate, branch 0
    u, nonfinite, branch, differs, u_far, u_c, u_l, quart = laws.dual_minmax_law(
        *(np.array([x]) for x in (1.0, 0.0, 1.0, 0.0, 1.5)), False, 0.0)
    assert (quart == 0).all() and np.isnan(u_far[0])
    assert u[0] == 0.0 and branch[0] == 0.0 and not differs[0]
