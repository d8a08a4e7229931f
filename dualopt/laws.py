"""The per-step laws, elementwise: one definition for the numpy and the compiled engine.

Each function here is one law's step after its inputs are assembled (the
prediction terms b1_hat, free_err of (3.15), M = 1 + z'z of (3.22) or the
least-squares terms of (5.6b), the weights): the A3 guard, the generated
cost / quintic / bounds / closed forms, and the decision
(:func:`dualopt.decision.decide_core` or :func:`dualopt.decision.box_minimiser`).
The controllers of :mod:`dualopt.controllers` call them on ``(R,)`` arrays;
:mod:`dualopt.compiled` compiles the same functions for scalars (see
:mod:`dualopt.elementwise`).

The generated functions are called by their flat kernel names
(``dual_projection_quintic`` is ``dualopt._generated.dual_projection.quintic``),
bound below to the numpy targets and, in the compiled engine, to the scalar
kernels of :mod:`dualopt._generated.kernels` -- both emitted by ``derive``
from the same sympy expressions. No formula is typed here.
"""

from __future__ import annotations

import numpy as np

from dualopt.decision import b1_guard_core, box_minimiser, decide_core
from dualopt.elementwise import clip, land, lnot, lor, where
from dualopt.elementwise import column, entry, finite_or_zero, rowdot, set_column
from dualopt.objectives import (DUAL_GAIN, DUAL_LS, DUAL_POLE_PLACEMENT, DUAL_PROJECTION, GENERATED, WITTENMARK,
                                pack7)
from dualopt.solver import global_min_core, real_roots_core
from dualopt.estimators import free_regressor

globals().update(GENERATED)  # the generated functions by their flat kernel names (see dualopt.objectives)


def as_coeffs(c):
    """The quintic's coefficients as the root finder takes them (``(R, 6)`` here; a 6-array compiled)."""
    return np.asarray(c, dtype=float)


# ------------------------------------------------------------------ least-squares terms
def ls_terms_core(P, z, n, others, prow):
    """``(P_bb, P_bc'z, z'P_cc z)`` of (5.3)/(5.6b): h'Ph = P_bb u^2 + 2 (P_bc'z) u + z'P_cc z.

    ``others`` are the indices of theta other than b1 (position ``n``); ``prow`` a work array
    shaped like ``z`` (receives P_bc). Summed in a fixed order per run, so a run's bits do
    not depend on the batch it is in.
    """
    P_bb = entry(P, n, n)
    m1 = others.shape[0]
    for i in range(m1):
        set_column(prow, i, entry(P, n, others[i]))
    zPccz = 0.0 * P_bb
    for i in range(m1):
        for j in range(m1):
            zPccz = zPccz + column(z, i) * entry(P, others[i], others[j]) * column(z, j)
    return P_bb, rowdot(prow, z), zPccz


def projection_M_core(z, zfree, zf):
    """M of (3.22): the projection estimator's denominator is :math:`1 + h^Th = M + u^2`, :math:`M = 1 + z^Tz`.

    With known parameters (:func:`dualopt.estimators.free_regressor`) the estimator's gain is computed
    from the reduced regressor, so its denominator is :math:`1 + h_f^Th_f`: only the entries of ``z``
    whose parameter is estimated count (``zfree`` (p-1,), 1.0 or 0.0 in the order of z; ``zf`` a work
    array shaped like ``z``). Without a mask this is :math:`1 + z^Tz` bit for bit.
    """
    free_regressor(z, zfree, zf)
    return 1.0 + rowdot(zf, zf)  # (3.22)


# ------------------------------------------------------------------ certainty equivalence
def str_law(b1_hat, free_err, alpha, b1_sign, b1_min, has_umax, u_max):
    """Weighted one-step-ahead (3.41): ``(u, b1_used, b1_changed, q2, q1, q0)``.

    The A3 guard applies where alpha = 0 (the law then divides by b1_hat, (3.10));
    u is the minimiser of the quadratic (3.7) on the box.
    """
    used, changed = b1_guard_core(b1_hat, b1_sign, b1_min)
    changed = land(changed, alpha == 0)
    b1 = where(changed, used, b1_hat)
    u = closed_forms_weighted_one_step(b1, free_err, alpha)  # noqa: F821  (3.41)
    q2, q1, q0 = closed_forms_weighted_one_step_quadratic(b1, free_err, alpha)  # noqa: F821  (3.7)
    u, _ = box_minimiser(q2, q1, u, has_umax, u_max)
    return u, b1, changed, q2, q1, q0


def one_step_ahead_law(b1_hat, free_err, b1_sign, b1_min, has_umax, u_max):
    """One-step-ahead (3.12) with the A3 guard: ``(u, b1_used, b1_changed, q2, q1, q0)``."""
    b1, changed = b1_guard_core(b1_hat, b1_sign, b1_min)
    u = closed_forms_one_step_ahead(b1, free_err)  # noqa: F821  (3.12)
    q2, q1, q0 = closed_forms_weighted_one_step_quadratic(b1, free_err, 0.0 * b1)  # noqa: F821  (3.7), alpha = 0
    u, _ = box_minimiser(q2, q1, u, has_umax, u_max)
    return u, b1, changed, q2, q1, q0


def model_reference_law(b1_hat, free_err, y_ref, y_model, b1_sign, b1_min):
    """Model reference (2.16)-(2.20): the one-step-ahead law (3.12) toward the model output y_m(k).

    Returns ``(u, b1_used, b1_changed)``.
    """
    u, b1, changed, _, _, _ = one_step_ahead_law(b1_hat, free_err + y_ref - y_model, b1_sign, b1_min, False, 0.0)
    return u, b1, changed


def cautious_law(b1, free_err, P_bb, Pbc_z, zPccz, has_umax, u_max):
    """Cautious control (5.3) on the box: ``(u, nonfinite, q2, q1, q0)``.

    Where (5.3) is not finite (:math:`\\hat b_1^2 + P_{bb} = 0`: 0/0, the expected cost is
    flat in u; or non-finite inputs) u falls back to 0 (:func:`finite_or`), flagged ``nonfinite``.
    """
    u = closed_forms_cautious(b1, free_err, P_bb, Pbc_z)  # noqa: F821  (5.3)
    q2, q1, q0 = closed_forms_cautious_quadratic(b1, free_err, P_bb, Pbc_z, zPccz)  # noqa: F821
    u, bad = finite_or(u, 0.0 * b1)
    u, _ = box_minimiser(q2, q1, u, has_umax, u_max)
    return u, bad, q2, q1, q0


# ------------------------------------------------------------------ closed-form dual laws
def finite_or(u, fallback):
    """``(u, replaced)``: non-finite u -> ``fallback`` (then 0), the closed-form laws' fallback rule."""
    bad = lnot(np.isfinite(u))
    u = where(bad, fallback, u)
    return where(np.isfinite(u), u, 0.0), bad


def padilla_law(b1, free_err, lam, P_bb, Pbc_z, zPccz, has_umax, u_max):
    """Padilla (5.9)-(5.10), lam clipped to [0, 1], on the box.

    Returns ``(u, nonfinite, at_end, lam, u_ce, q2, q1, q0)``; a non-finite
    (5.10) falls back to (3.12).
    """
    lam = clip(lam, 0.0, 1.0)
    u_p = closed_forms_padilla(b1, free_err, lam, P_bb, Pbc_z)  # noqa: F821  (5.10)
    q2, q1, q0 = closed_forms_padilla_quadratic(b1, free_err, lam, P_bb, Pbc_z, zPccz)  # noqa: F821  (5.9)
    u_ce = closed_forms_one_step_ahead(b1, free_err)  # noqa: F821  (3.12)
    u, bad = finite_or(u_p, u_ce)
    u, at_end = box_minimiser(q2, q1, u, has_umax, u_max)
    return u, bad, at_end, lam, u_ce, q2, q1, q0


def goodwin_law(b1, free_err, alpha, lam, P_bb, Pbc_z, zPccz, has_umax, u_max):
    """Goodwin (5.5)-(5.7) on the box.

    Where the curvature :math:`\\hat b_1^2 + \\alpha - \\lambda P_{bb}` is not
    positive, (5.7) is no minimum: u falls back to (3.7) (on the box: the end of
    lower V). Returns ``(u, nonfinite, at_end, nonconvex, curvature, u_g, u_w, q2, q1, q0)``.
    """
    curv = closed_forms_goodwin_curvature(b1, alpha, lam, P_bb)  # noqa: F821
    u_g = closed_forms_goodwin(b1, free_err, alpha, lam, P_bb, Pbc_z)  # noqa: F821  (5.7)
    q2, q1, q0 = closed_forms_goodwin_quadratic(b1, free_err, alpha, lam, P_bb, Pbc_z, zPccz)  # noqa: F821
    u_w = closed_forms_weighted_one_step(b1, free_err, alpha)  # noqa: F821  (3.7)
    nonconvex = lnot(curv > 0)
    u, bad = finite_or(where(nonconvex, u_w, u_g), u_w)
    u, at_end = box_minimiser(q2, q1, u, has_umax, u_max)
    return u, bad, at_end, nonconvex, curv, u_g, u_w, q2, q1, q0


def taylor_law(b1, free_err, alpha, lam, M, has_umax, u_max):
    """Taylor-expanded dual control (3.23)-(3.25) on the box.

    Where the curvature of (3.24) is not positive, u falls back to the
    expansion point u_c (3.7). Returns
    ``(u, nonfinite, at_end, negative_F, nonconvex, D, E, F, u_c, q2, q1, q0)``.
    """
    D, E, F = dual_taylor_coefficients(b1, free_err, alpha, lam, M)  # noqa: F821  (3.23)
    q2, q1, q0 = dual_taylor_quadratic(b1, free_err, alpha, lam, M)  # noqa: F821  (3.24)
    u_law = dual_taylor_law(b1, free_err, alpha, lam, M)  # noqa: F821  (3.25)
    u_c = closed_forms_weighted_one_step(b1, free_err, alpha)  # noqa: F821  (3.7)
    negative_F = lam * F < 0  # F as it enters V (F of (3.23) is lam-free)
    nonconvex = lnot(q2 > 0)
    u, bad = finite_or(where(nonconvex, u_c, u_law), u_c)
    u, at_end = box_minimiser(q2, q1, u, has_umax, u_max)
    return u, bad, at_end, negative_F, nonconvex, D, E, F, u_c, q2, q1, q0


# ------------------------------------------------------------------ quintic dual laws
def dual_projection_law(b1, free_err, alpha, lam, M, method, xtol, rtol, maxiter, has_umax, u_max,
                        policy_global, verify_global, roundoff_tol):
    """Dual projection (3.14)-(3.22): the quintic (3.22) between u_c (4.10) and u_l (4.11).

    ``b1`` is already guarded (A3). ``lam = 0``: (3.7). Returns
    the eight outputs of :func:`~dualopt.decision.decide_core`, then ``(u_c, u_l, coeffs)``.
    """
    pr = pack7(b1, free_err, alpha, lam, M, 0.0, 0.0)
    coeffs = as_coeffs(dual_projection_quintic(b1, free_err, alpha, lam, M))  # noqa: F821  (3.22)
    u_c, u_l = dual_projection_bounds(b1, free_err, alpha, lam, M)  # noqa: F821  (4.10), (4.11)
    u_w = closed_forms_weighted_one_step(b1, free_err, alpha)  # noqa: F821  (3.7)
    u, status, iters, valid, degenerate, u_bracket, not_global, fell_back = decide_core(
        method, DUAL_PROJECTION, pr, coeffs, u_c, u_l, lam == 0,
        u_w, u_w, xtol, rtol, maxiter, has_umax, u_max, policy_global, verify_global, roundoff_tol)
    return u, status, iters, valid, degenerate, u_bracket, not_global, fell_back, u_c, u_l, coeffs


def dual_ls_law(b1, free_err, alpha, lam, P_bb, Pbc_z, zPccz, method, xtol, rtol, maxiter, has_umax, u_max,
                policy_global, verify_global, roundoff_tol):
    """Dual least squares (5.11)-(5.18): the quintic (5.13) between u_pol (5.15) and u_zero (5.18).

    ``b1`` is already guarded (A3). ``lam = 0``: (3.7). Returns as :func:`dual_projection_law`.
    """
    pr = pack7(b1, free_err, alpha, lam, P_bb, Pbc_z, zPccz)
    coeffs = as_coeffs(dual_ls_quintic(b1, free_err, alpha, lam, P_bb, Pbc_z, zPccz))  # noqa: F821  (5.13)
    u_pol, u_zero = dual_ls_bounds(b1, free_err, alpha, lam, P_bb, Pbc_z, zPccz)  # noqa: F821  (5.15), (5.18)
    u_w = closed_forms_weighted_one_step(b1, free_err, alpha)  # noqa: F821  (3.7)
    u, status, iters, valid, degenerate, u_bracket, not_global, fell_back = decide_core(
        method, DUAL_LS, pr, coeffs, u_pol, u_zero, lam == 0, u_w, u_w, xtol, rtol,
        maxiter, has_umax, u_max, policy_global, verify_global, roundoff_tol)
    return u, status, iters, valid, degenerate, u_bracket, not_global, fell_back, u_pol, u_zero, coeffs


def wittenmark_numerator(P_bb, Pbc_z, zPccz):
    """N of (5.8) from the generated costs: :math:`N = V_W(0)/V_{LS}(0)` at b1 = e = alpha = 0, lam = 1."""
    z = 0.0 * P_bb
    one = z + 1.0
    return (closed_forms_wittenmark_cost(z, z, z, z, one, P_bb, Pbc_z, zPccz)  # noqa: F821  (5.8)
            / dual_ls_cost(z, z, z, z, one, P_bb, Pbc_z, zPccz))  # noqa: F821  (5.11)


def wittenmark_law(b1, free_err, alpha, lam, P_bb, Pbc_z, zPccz, method, xtol, rtol, maxiter, has_umax, u_max,
                   policy_global, verify_global, roundoff_tol):
    """Wittenmark (5.8): V of (5.8), its stationary points the dual-ls quintic (5.13) at lam N.

    "In the sense of minimization (3.32) and (5.8) are equivalent" (section 5.3):
    V of (5.8) is (5.11) with lam N for lam, so the quintic and the bounds
    (5.15)/(5.18) are dual-ls's at lam N. Where N is not positive (P not
    positive definite) the learning term is dropped. Returns the outputs of
    :func:`dual_ls_law`, then N.
    """
    N = wittenmark_numerator(P_bb, Pbc_z, zPccz)
    bad = lnot(land(np.isfinite(N), N > 0))
    lam_eff = where(bad, 0.0, lam * N)
    pr = pack7(b1, free_err, alpha, where(bad, 0.0, lam), P_bb, Pbc_z, zPccz)
    coeffs = as_coeffs(dual_ls_quintic(b1, free_err, alpha, lam_eff, P_bb, Pbc_z, zPccz))  # noqa: F821  (5.13)
    u_pol, u_zero = dual_ls_bounds(b1, free_err, alpha, lam_eff, P_bb, Pbc_z, zPccz)  # noqa: F821
    u_w = closed_forms_weighted_one_step(b1, free_err, alpha)  # noqa: F821  (3.7)
    u, status, iters, valid, degenerate, u_bracket, not_global, fell_back = decide_core(
        method, WITTENMARK, pr, coeffs, u_pol, u_zero, lam_eff == 0, u_w, u_w, xtol, rtol, maxiter, has_umax,
        u_max, policy_global, verify_global, roundoff_tol)
    return u, status, iters, valid, degenerate, u_bracket, not_global, fell_back, u_pol, u_zero, coeffs, N


def dual_gain_law(b1, free_err, alpha, lam, M, has_umax, u_max):
    """Correction-gain dual control (3.34)-(3.35): the global minimiser over the quintic's real roots.

    The thesis gives no bounds for (3.35); ``lam = 0`` is (3.7); a non-finite u
    falls back to (3.7). Returns ``(u, nonfinite, n_real_roots, u_ce, coeffs)``.
    """
    pr = pack7(b1, free_err, alpha, lam, M, 0.0, 0.0)
    coeffs = as_coeffs(dual_gain_quintic(b1, free_err, alpha, lam, M))  # noqa: F821
    roots = real_roots_core(coeffs)
    g, _, _ = global_min_core(DUAL_GAIN, pr, roots, has_umax, u_max, np.nan, False)
    n_real = 0.0 * b1
    for j in range(roots.shape[-1]):
        n_real = n_real + where(np.isfinite(column(roots, j)), 1.0, 0.0)
    u_w = closed_forms_weighted_one_step(b1, free_err, alpha)  # noqa: F821  (3.7)
    u = where(lam == 0, where(has_umax, clip(u_w, -u_max, u_max), u_w), g)
    nonfinite = lnot(np.isfinite(u))
    u, _ = finite_or(u, u_w)
    return u, nonfinite, n_real, closed_forms_one_step_ahead(b1, free_err), coeffs  # noqa: F821


def _minmax_candidate(x, b1, free_err, alpha, lam, M, has_umax, u_max, j, best, u, vc_u, v1_u, j_u):
    """Keep candidate ``x`` (index j) where its max(V_c, V_1) is lower (3.27)-(3.28); first wins ties."""
    x = where(land(has_umax, lnot(np.abs(x) <= u_max)), np.nan, x)
    c = finite_or_zero(x)
    vc = dual_minmax_vc(c, b1, free_err, alpha, lam, M)  # noqa: F821
    v1 = dual_minmax_v1(c, b1, free_err, alpha, lam, M)  # noqa: F821
    V = where(land(np.isfinite(x), land(np.isfinite(vc), np.isfinite(v1))), np.maximum(vc, v1), np.inf)
    better = V < best
    return (where(better, V, best), where(better, x, u), where(better, vc, vc_u), where(better, v1, v1_u),
            where(better, j, j_u))


def dual_minmax_law(b1, free_err, alpha, lam, M, has_umax, u_max):
    """Minmax dual control (3.26)-(3.29): min over u of max(V_c, V_1).

    Candidates: the real roots of the crossing quartic (3.29), u_c, +-u_l (4.10)-(4.11)
    and 0 (the stationary points of V_1), and with ``u_max`` the box ends; u is the one
    of least max(V_c, V_1). ``branch``: 0 = V_1 dominant, 1 = V_c dominant (Fig. 3.7a),
    2 = a crossing (Fig. 3.7b). ``differs`` where the thesis's rule for Fig. 3.7b -- the
    crossing farther from the origin, ``u_far`` -- is another point. A non-finite u falls
    back to (3.7). Returns ``(u, nonfinite, branch, differs, u_far, u_c, u_l, quartic)``.
    """
    quart = as_coeffs(dual_minmax_crossing_poly(b1, free_err, alpha, lam, M))  # noqa: F821  (3.29)
    u_c, u_l = dual_projection_bounds(b1, free_err, alpha, lam, M)  # noqa: F821  (4.10), (4.11)
    crossings = real_roots_core(quart)
    K = crossings.shape[-1]
    best, u, vc_u, v1_u, j_u = np.inf, np.nan, np.nan, np.nan, -1
    far_a, u_far = -np.inf, np.nan
    for j in range(K):
        x = column(crossings, j)
        best, u, vc_u, v1_u, j_u = _minmax_candidate(x, b1, free_err, alpha, lam, M, has_umax, u_max, j, best, u,
                                                     vc_u, v1_u, j_u)
        a = where(np.isfinite(x), np.abs(x), -1.0)  # the Fig. 3.7b rule: the farther crossing
        u_far = where(a > far_a, x, u_far)
        far_a = where(a > far_a, a, far_a)
    best, u, vc_u, v1_u, j_u = _minmax_candidate(u_c, b1, free_err, alpha, lam, M, has_umax, u_max, K, best, u,
                                                 vc_u, v1_u, j_u)
    best, u, vc_u, v1_u, j_u = _minmax_candidate(u_l, b1, free_err, alpha, lam, M, has_umax, u_max, K + 1, best, u,
                                                 vc_u, v1_u, j_u)
    best, u, vc_u, v1_u, j_u = _minmax_candidate(-u_l, b1, free_err, alpha, lam, M, has_umax, u_max, K + 2, best,
                                                 u, vc_u, v1_u, j_u)
    best, u, vc_u, v1_u, j_u = _minmax_candidate(0.0 * u_c, b1, free_err, alpha, lam, M, has_umax, u_max, K + 3,
                                                 best, u, vc_u, v1_u, j_u)
    if has_umax:
        best, u, vc_u, v1_u, j_u = _minmax_candidate(0.0 * u_c - u_max, b1, free_err, alpha, lam, M, has_umax,
                                                     u_max, K + 4, best, u, vc_u, v1_u, j_u)
        best, u, vc_u, v1_u, j_u = _minmax_candidate(0.0 * u_c + u_max, b1, free_err, alpha, lam, M, has_umax,
                                                     u_max, K + 5, best, u, vc_u, v1_u, j_u)
    at_cross = land(j_u >= 0, j_u < K)
    branch = where(at_cross, 2.0, where(vc_u > v1_u, 1.0, 0.0))
    differs = land(land(at_cross, np.isfinite(u_far)), np.abs(u_far - u) > 1e-9 * (1 + np.abs(u)))
    nonfinite = lnot(np.isfinite(u))
    u, _ = finite_or(u, closed_forms_weighted_one_step(b1, free_err, alpha))  # noqa: F821  (3.7)
    return u, nonfinite, branch, differs, u_far, u_c, u_l, quart


# ------------------------------------------------------------------ plant and model (section 3.2)
def plant_model_law(b1, b1_hat, free_err, Cz_p, Cz_m, y_ref, alpha, lam):
    """The plant/model dual law (3.4)-(3.6): ``(u_p, u_m, nonfinite, u_w, y_m, q2, q1, q0)``.

    ``u_p``, ``u_m`` minimise (3.4) jointly (3.6); where they are not finite both fall back to
    (3.7), ``u_w``. ``y_m`` is the model output (3.3) with theta_hat(k-1) (b1 unguarded).
    ``q2 u^2 + q1 u + q0`` is (3.4) over the applied input u = u_p with the model input at its
    second stage u_m*(u_p) (generated ``plant_model_reduced_quadratic``): what the law
    minimises in u_p, its minimiser u_p of (3.6).
    """
    u_p, u_m = closed_forms_plant_model(b1, Cz_p, Cz_m, y_ref, alpha, lam)  # noqa: F821  (3.6)
    u_w = closed_forms_weighted_one_step(b1, free_err, alpha)  # noqa: F821  (3.7)
    bad = lnot(land(np.isfinite(u_p), np.isfinite(u_m)))
    u_p = where(bad, u_w, u_p)
    u_m = where(bad, u_w, u_m)
    y_m = Cz_m + b1_hat * u_m  # (3.3)
    q2, q1, q0 = closed_forms_plant_model_reduced_quadratic(b1, Cz_p, Cz_m, y_ref, alpha, lam)  # noqa: F821
    return u_p, u_m, bad, u_w, y_m, q2, q1, q0


#: on-line tests of step iv), Fig. 3.2 (codes of :func:`plant_model_switch`)
PM_PREDICTION_ERROR, PM_PARAMETER_CHANGE, PM_A_PRIORI_ERROR = 0, 1, 2


def plant_model_switch(test, y_p, y_m_last, e_prev, theta, theta_prev, eps, y_limit, delta, armed, stopped):
    """Steps iv) and viii) of Fig. 3.2 on the outputs just measured: ``(lam, armed, hit, stopped)``.

    lambda = 1 where the test's quantity is below ``eps`` -- :math:`[y_p(k) - y_m(k)]^2`
    (``PM_PREDICTION_ERROR``), :math:`\\|\\hat\\theta(k) - \\hat\\theta(k-1)\\|^2` (``PM_PARAMETER_CHANGE``,
    Fig. 3.4) or :math:`e(k)^2` (``PM_A_PRIORI_ERROR``, Fig. 3.3's caption) -- or where
    :math:`y_p^2 >` ``y_limit``; else 0. The stop rule (viii) is armed once :math:`y_p^2 \\ge \\delta`
    was seen and ``hit`` where :math:`y_p^2 < \\delta` afterwards (once per run).
    """
    dth = 0.0 * y_p
    for i in range(theta.shape[-1]):
        dth = dth + (column(theta, i) - column(theta_prev, i)) ** 2
    d = where(test == PM_PREDICTION_ERROR, (y_p - y_m_last) ** 2, where(test == PM_PARAMETER_CHANGE, dth,
                                                                          e_prev ** 2))
    lam = where(lor(d < eps, y_p ** 2 > y_limit), 1.0, 0.0)
    armed = lor(armed, y_p ** 2 >= delta)
    hit = land(land(armed, y_p ** 2 < delta), lnot(stopped))
    return lam, armed, hit, lor(stopped, hit)


# ------------------------------------------------------------------ pole placement (ch. 6)
def pole_placement_affine_core(P, Q, b1_hat, free_err, past_err, u_past):
    """``(s1, s0)`` of :math:`\\hat P[\\hat y(k) - y^*(k)] + \\hat Q u(k-1) = s_1 u(k-1) + s_0` (6.4'), (6.10).

    :math:`s_1 = p_0 \\hat b_1 + q_0`; :math:`s_0 = p_0[\\hat C^Tz - y^*(k)] + \\sum_{i\\ge1} p_i [y(k-i) - y^*(k-i)]
    + \\sum_{j\\ge1} q_j u(k-1-j)`, with ``past_err`` = [y(k-1) - y*(k-1), ...] and ``u_past`` = [u(k-2), ...]
    (the past terms of P use measured outputs; only y(k) is predicted). Summed in index order.
    """
    s1 = column(P, 0) * b1_hat + column(Q, 0)
    s0 = column(P, 0) * free_err
    for i in range(1, P.shape[-1]):
        s0 = s0 + column(P, i) * column(past_err, i - 1)
    for j in range(1, Q.shape[-1]):
        s0 = s0 + column(Q, j) * column(u_past, j - 1)
    return s1, s0


#: below this |s1| = |p0 b1_hat + q0|, (6.10) has no solution
PP_S1_MIN = 1e-12


def pole_placement_law(s1, s0, has_design):
    """Certainty-equivalence pole placement (6.10): ``s1 u + s0 = 0``. Returns ``(u, degenerate)``.

    No design yet (Remark 1) or :math:`|s_1| <` :data:`PP_S1_MIN`: u = 0; ``degenerate`` marks the latter.
    """
    bad = lor(np.abs(s1) < PP_S1_MIN, lnot(has_design))
    u = where(bad, 0.0, -s0 / where(bad, 1.0, s1))  # (6.10)
    return u, land(bad, has_design)


def dual_pole_placement_law(s1, s0, alpha, lam, M, method, xtol, rtol, maxiter, has_umax, u_max,
                            policy_global, verify_global, roundoff_tol):
    """Dual pole placement (6.3)-(6.19): the quintic (6.8) between u_c (6.14) and u_l (6.16)-(6.19).

    ``alpha = lam = 0`` is the CE law (6.10), u = u_c, which is also the fallback. Returns as
    :func:`dual_projection_law`.
    """
    pr = pack7(s1, s0, alpha, lam, M, 0.0, 0.0)
    coeffs = as_coeffs(dual_pole_placement_quintic(s1, s0, alpha, lam, M))  # noqa: F821  (6.8)
    u_c, u_l = dual_pole_placement_bounds(s1, s0, alpha, lam, M)  # noqa: F821  (6.14)-(6.19)
    u_ce, _ = dual_pole_placement_bounds(s1, s0, 1.0 + 0.0 * s1, 0.0 * s1, M)  # noqa: F821  (6.14): -s0/s1
    u, status, iters, valid, degenerate, u_bracket, not_global, fell_back = decide_core(
        method, DUAL_POLE_PLACEMENT, pr, coeffs, u_c, u_l, land(lam == 0, alpha == 0), u_ce,
        where(np.isfinite(u_ce), u_ce, 0.0), xtol, rtol, maxiter, has_umax, u_max, policy_global, verify_global,
        roundoff_tol)
    return u, status, iters, valid, degenerate, u_bracket, not_global, fell_back, u_c, u_l, coeffs


#: the elementwise functions of this module the compiled engine compiles, by name
ELEMENTWISE = ("projection_M_core", "ls_terms_core", "as_coeffs", "str_law", "one_step_ahead_law", "model_reference_law", "cautious_law",
               "finite_or", "padilla_law", "goodwin_law", "taylor_law", "dual_projection_law", "dual_ls_law",
               "wittenmark_numerator", "wittenmark_law", "dual_gain_law", "_minmax_candidate", "dual_minmax_law",
               "plant_model_law", "plant_model_switch", "pole_placement_affine_core", "pole_placement_law", "dual_pole_placement_law")
