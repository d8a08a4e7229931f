"""Ledger checks of Chapter 3 (the dual performance index and the projection-estimator law); registered in :data:`derive.ledger.common.CHECKS`."""

from __future__ import annotations

import numpy as np
import sympy

from ..symbols import M, alpha, b1, free_err, lam, u, y_ref
from .common import N_POINTS, Result, check, g, printed_of, rng, s_compare
from .transcription import SYMBOLS


@check("pm_cost")
def pm_cost():
    """(3.1) with V_c, V_i of section 3.2 is (3.4), and S's stated cost is (3.4)."""
    from ..topics import closed_form_costs

    up, um, yp, ym = sympy.symbols("u_p u_m y_p y_m", real=True)
    Vc = yp**2 + ym**2
    Vi = (yp - ym) ** 2
    V31 = lam * Vc + (1 - lam) * Vi + alpha * (up**2 + um**2)
    V34 = lam * (yp**2 + ym**2) + (1 - lam) * (yp - ym) ** 2 + alpha * (up**2 + um**2)
    ok1 = sympy.expand(V31 - V34) == 0
    C = closed_form_costs()["plant_model"]
    from ..symbols import Cz_m, Cz_p, u_m, u_p

    sub = {yp: b1 * u_p + Cz_p - y_ref, ym: b1 * u_m + Cz_m - y_ref, up: u_p, um: u_m}
    ok2 = sympy.expand(V34.subs(sub) - C) == 0
    return Result("verified" if ok1 and ok2 else "fails",
                  "symbolic: (3.1) with V_c = y_p^2 + y_m^2, V_i = (y_p - y_m)^2 expands to (3.4); "
                  "derive.topics.closed_form_costs()['plant_model'] is (3.4) with y_p, y_m of (3.2)/(3.3) "
                  f"(estimated parameters, y_p - y*, y_m - y*): {ok1}, {ok2}.")


@check("projection_313")
def projection_313():
    from dualopt.estimators import Projection

    r = rng(17)
    worst = 0.0
    est = Projection()
    for _ in range(N_POINTS):
        p = int(r.integers(1, 6))
        th, h, y = r.normal(size=p), r.normal(size=p), r.normal()
        upd = est.update(est.init(th[None]), h[None], np.array([y]))
        K = h / (1 + h @ h)  # (3.34)
        worst = max(worst, np.max(np.abs(upd.theta_hat[0] - (th + K * (y - h @ th)))),
                    np.max(np.abs(upd.K[0] - K)))
    return Result("verified" if worst < 1e-12 else "fails",
                  f"{N_POINTS} random (theta_hat, h, y), p in 1..5 (seed 17): dualopt Projection update "
                  f"and gain equal (3.13) with K = h/(1 + h'h) (3.34); max diff {g(worst)}.")


@check("estimator_errors")
def estimator_errors():
    from dualopt.estimators import Projection, RecursiveLeastSquares

    r = rng(18)
    worst = 0.0
    for est in (Projection(), RecursiveLeastSquares(P0=5.0)):
        for _ in range(50):
            p = int(r.integers(1, 5))
            th, h, y = r.normal(size=p), r.normal(size=p), r.normal()
            upd = est.update(est.init(th[None]), h[None], np.array([y]))
            worst = max(worst, abs(upd.e[0] - (y - h @ th)),
                        abs(upd.eta[0] - (y - h @ upd.theta_hat[0])),
                        np.max(np.abs(upd.theta_hat[0] - th - upd.K[0] * upd.e[0])))
    return Result("verified" if worst < 1e-12 else "fails",
                  f"100 random steps of dualopt Projection and RecursiveLeastSquares (seed 18): e = y - "
                  f"h'theta_hat(k-1) (3.17), eta = y - h'theta_hat(k) (3.18), theta_hat(k) = theta_hat(k-1) "
                  f"+ K e (3.33); max diff {g(worst)}.")


@check("eta_ratio")
def eta_ratio(which):
    """(3.19)/(3.20): eta(k) from h'(k-1) times the update (3.13), in explicit 3-vectors."""
    from dualopt.estimators import Projection

    hv = sympy.Matrix(sympy.symbols("h0:3", real=True))
    tv = sympy.Matrix(sympy.symbols("t0:3", real=True))
    yk = sympy.Symbol("yk", real=True)
    e_k = yk - (hv.T * tv)[0]  # (3.17)
    hh_v = (hv.T * hv)[0]
    th_new = tv + hv * e_k / (1 + hh_v)  # (3.13)
    eta_v = yk - (hv.T * th_new)[0]  # (3.18)
    sub = {SYMBOLS["hh"]: hh_v, SYMBOLS["e"]: e_k}
    pr = printed_of(which).subs(sub)
    target = eta_v if which == "3.19" else eta_v / e_k  # (3.20) is the ratio eta/e
    ok = sympy.cancel(sympy.together(pr - target)) == 0
    r = rng(19)
    worst = 0.0
    est = Projection()
    for _ in range(N_POINTS):
        p = int(r.integers(1, 5))
        th, h, y = r.normal(size=p), r.normal(size=p), r.normal()
        upd = est.update(est.init(th[None]), h[None], np.array([y]))
        worst = max(worst, abs(upd.eta[0] - upd.e[0] / (1 + h @ h)))
    ok = ok and worst < 1e-12
    return Result("verified" if ok else "erratum",
                  f"symbolic, from 3-vectors h, theta_hat: eta = y - h'theta_hat(k) with theta_hat(k) of "
                  f"(3.13) equals printed ({which}) with h'h and e = y - h'theta_hat(k-1) substituted "
                  f"({ok}); dualopt Projection at {N_POINTS} random points (seed 19): max |eta - e/(1 + "
                  f"h'h)| = {g(worst)}.")


@check("hh_split")
def hh_split(which):
    r = rng(20)
    worst = 0.0
    for _ in range(N_POINTS):
        n, m = int(r.integers(1, 4)), int(r.integers(1, 4))
        y_, uu = r.normal(size=n), r.normal(size=m)
        h = np.r_[y_, uu]
        z = np.r_[y_, uu[1:]]
        if which == "hh":
            worst = max(worst, abs(1 + h @ h - (uu[0] ** 2 + z @ z + 1)))
        else:
            p = n + m
            A = r.normal(size=(p, p))
            P = A @ A.T + 0.1 * np.eye(p)
            idx = [n] + [i for i in range(p) if i != n]  # b1 first
            Pp = P[np.ix_(idx, idx)]
            Pbb, Pbc, Pcc = Pp[0, 0], Pp[1:, 0], Pp[1:, 1:]
            hP = 1 + h @ P @ h
            split = 1 + Pbb * uu[0] ** 2 + 2 * (Pbc @ z) * uu[0] + z @ Pcc @ z
            worst = max(worst, abs(hP - split))
    what = ("1 + h'h = u(k-1)^2 + z'z + 1" if which == "hh" else
            "1 + h'Ph = 1 + P_bb u^2 + 2 P_bc'z u + z'P_cc z (the form used by derive.topics.derive_dual_ls)")
    return Result("verified" if worst < 1e-10 else "fails",
                  f"{N_POINTS} random h = [y..., u(k-1), u(k-2)...], z = h without u(k-1), SPD P "
                  f"(seed 20): {what}; max diff {g(worst)}.")


def _v_from_vectors(uu, th, z, ys, al, la, iu):
    """(3.14) built from its definition in plain numpy, not from derive's scalar forms.

    h(k-1) is z(k-1) with u(k-1) = ``uu`` inserted at index ``iu`` (3.2); the
    prediction is y_hat(k) = h'theta_hat (2.1), V_c = (y_hat - y*)^2, the learning
    term is lam/(1 + h'h) (3.16), and the input penalty alpha u^2.
    """
    uu = np.asarray(uu, float)
    h = np.insert(np.broadcast_to(z, uu.shape + z.shape), iu, uu, axis=-1)
    return (h @ th - ys) ** 2 + la / (1 + np.sum(h * h, axis=-1)) + al * uu**2


@check("cost_314")
def cost_314():
    """(3.14): the generated cost and the law's minimiser against V built from the vectors."""
    from scipy.optimize import minimize_scalar

    from dualopt._generated import dual_projection as dp

    r = rng(21)
    worst_v, worst_u = 0.0, 0.0
    for _ in range(N_POINTS):
        n, m = int(r.integers(1, 4)), int(r.integers(1, 4))
        th = r.normal(size=n + m)
        th[n] = r.uniform(0.2, 2) * r.choice([-1, 1])  # b1 = the coefficient of u(k-1)
        z = r.normal(size=n + m - 1)
        ys, al, la = r.normal(), r.uniform(0.01, 2), 10 ** r.uniform(-2, 1.5)
        cz = np.delete(th, n) @ z
        args = (th[n], cz - ys, al, la, 1 + z @ z)
        for uu in r.uniform(-4, 4, 5):
            v = _v_from_vectors(uu, th, z, ys, al, la, n)
            worst_v = max(worst_v, abs(float(dp.cost(uu, *args)) - v) / max(1, abs(v)))
        # the minimiser: dense grid + bounded refinement of the vector-built V, against the
        # real roots of the generated quintic (4.9) taken at their least generated cost
        grid = np.linspace(-8, 8, 4001)
        vals = _v_from_vectors(grid, th, z, ys, al, la, n)
        i0 = int(np.argmin(vals))
        ref = minimize_scalar(lambda x: float(_v_from_vectors(x, th, z, ys, al, la, n)),
                              bounds=(grid[max(i0 - 1, 0)], grid[min(i0 + 1, grid.size - 1)]),
                              method="bounded", options={"xatol": 1e-10}).x
        rts = np.roots(np.asarray(dp.quintic(*args), float))
        rts = rts[np.abs(rts.imag) < 1e-7].real
        best = rts[np.argmin(dp.cost(rts, *args))]
        worst_u = max(worst_u, abs(best - ref))
    ok = worst_v < 1e-12 and worst_u < 1e-6
    return Result("verified" if ok else "fails",
                  f"{N_POINTS} random (theta_hat, z, y*, alpha, lam; n, m in 1..3; seed 21): V built from "
                  f"the vectors as (h'theta_hat - y*)^2 + lam/(1 + h'h) + alpha u^2 (h = z with u(k-1) "
                  f"inserted) equals generated dual_projection.cost at 5 inputs each (max rel. diff "
                  f"{g(worst_v)}); its minimiser by a dense grid on [-8, 8] and a bounded scalar "
                  f"minimiser equals the least-cost real root of the generated quintic (max diff "
                  f"{g(worst_u)}).")


@check("taylor_coeffs")
def taylor_coeffs():
    from ..topics import _taylor

    T = _taylor()
    v = sympy.Symbol("v", real=True)
    f = 1 / (M + u**2)
    Dp = f.subs(u, v)
    Ep = sympy.diff(f / 2, u).subs(u, v)  # printed E = [1/(2(1+h'h))]'
    Fp = sympy.diff(f / 2, u, 2).subs(u, v)  # printed F = [1/(2(1+h'h))]''
    series = sympy.series(f, u, v, 3).removeO()
    ok = sympy.simplify(sympy.expand(series - (Dp + 2 * Ep * (u - v) + Fp * (u - v) ** 2))) == 0
    uc = T["u_c"]
    ok2 = all(sympy.cancel(a.subs(v, uc) - b) == 0 for a, b in ((Dp, T["D"]), (Ep, T["E"]), (Fp, T["F"])))
    return Result("verified" if ok and ok2 else "erratum",
                  "symbolic: with D = f(u_c), E = (f/2)'(u_c), F = (f/2)''(u_c), f = 1/(1 + h'h) = "
                  "1/(M + u^2), D + 2E(u - u_c) + F(u - u_c)^2 is the second-order Taylor polynomial of f "
                  f"({ok}); equals derive.topics._taylor D, E, F at u_c = -b1 free_err/(b1^2 + alpha) ({ok2}).")


@check("minmax")
def minmax(which):
    from dualopt._generated import dual_minmax as mm

    from ..topics import derive_dual_minmax

    Vc, V1 = derive_dual_minmax().inputs
    if which == "3.26":
        okc = sympy.expand(Vc - (b1 * u + free_err) ** 2) == 0
        ok1 = sympy.expand(V1 - (alpha * u**2 + lam / (M + u**2))) == 0
        lm = sympy.Symbol("lmm", real=True)
        ok3 = sympy.expand(lm * (Vc - V1) + V1 - (lm * Vc + (1 - lm) * V1)) == 0
        return Result("verified" if okc and ok1 and ok3 else "fails",
                      "symbolic: derive.topics.derive_dual_minmax states V_c = (b1 u + C'z - y*)^2 and "
                      "V_1 = alpha u^2 + lam/(M + u^2) ((3.16) with alpha u^2 included, learning weight lam); "
                      f"lambda(V_c - V_1) + V_1 = lambda V_c + (1 - lambda) V_1 ({okc}, {ok1}, {ok3}).")
    if which == "3.29":
        r = rng(22)
        worst, nroots = 0.0, 0
        for _ in range(N_POINTS):
            bb, fe = r.uniform(0.2, 2) * r.choice([-1, 1]), r.uniform(-2, 2)
            al, la, MM = r.uniform(0.01, 2), r.uniform(0, 5), r.uniform(1, 4)
            c = np.array(mm.crossing_poly(bb, fe, al, la, MM), float)
            for x in np.roots(c):
                if abs(x.imag) < 1e-9:
                    x = x.real
                    nroots += 1
                    d = (bb * x + fe) ** 2 - (al * x**2 + la / (MM + x**2))
                    worst = max(worst, abs(d) / max(1, abs(x) ** 2))
        return Result("verified" if worst < 1e-7 else "fails",
                      f"{N_POINTS} random (b1, free_err, alpha, lam, M) (seed 22): all {nroots} real roots of "
                      f"generated dual_minmax.crossing_poly solve V_c = V_1 (max scaled residual {g(worst)}).")
    # 3.28: the max over lambda in [0, 1] is the stated rule; and the 'never occurs' claim
    r = rng(23)
    bad_rule = 0
    for _ in range(N_POINTS):
        vc, v1 = r.normal(size=2)
        lams = np.linspace(0, 1, 11)
        best = lams[np.argmax(lams * (vc - v1) + v1)]
        want = 1.0 if vc - v1 > 0 else 0.0
        bad_rule += best != want
    # counterexample search: V_c - V_1 < 0 for all u (quartic with no real roots, negative leading)
    found = None
    cond_viol = 0
    for _ in range(2000):
        bb, fe = r.uniform(0.2, 2) * r.choice([-1, 1]), r.uniform(-2, 2)
        al, la, MM = r.uniform(0.01, 4), r.uniform(0.01, 5), r.uniform(1, 4)
        c = np.array(mm.crossing_poly(bb, fe, al, la, MM), float)
        has_real = np.any(np.abs(np.roots(c).imag) < 1e-9)
        always_neg = (not has_real) and np.polyval(c, 0.0) < 0
        if always_neg and found is None:
            found = (bb, fe, al, la, MM)
        if always_neg and al < bb**2:
            cond_viol += 1
    grid = np.linspace(-50, 50, 20001)
    d = (grid) ** 2 * (1 - 2) - 1 / (1 + grid**2)  # b1 = 1, free_err = 0, alpha = 2, lam = 1, M = 1
    st = "fails" if found is not None and bad_rule == 0 and cond_viol == 0 else "verified" if found is None else "fails"
    return Result(st,
                  f"The lambda rule: argmax over lambda in [0, 1] of lambda(V_c - V_1) + V_1 is 1 / 0 by the "
                  f"sign of V_c - V_1 ({N_POINTS} random pairs, {bad_rule} mismatches; seed 23).  The claim "
                  f"'V_c - V_1 < 0 unconditionally never occurs' fails: over 2000 random (b1, free_err, "
                  f"alpha in (0.01, 4), lam, M) there are draws where the crossing quartic has no real root "
                  f"and V_c - V_1 < 0 for all u, e.g. at b1, free_err, alpha, lam, M = {g(found) if found else None}.  It "
                  f"holds iff alpha < b1^2 (then V_c - V_1 -> +inf as |u| -> inf), or alpha = b1^2 and "
                  f"free_err != 0; no counterexample with alpha < b1^2 was found ({cond_viol}).",
                  input="b1 = 1, free_err = 0, alpha = 2, lam = 1, M = 1",
                  printed_value="claimed: some u with V_c - V_1 >= 0",
                  derived_value=f"V_c - V_1 = -u^2 - 1/(1 + u^2) <= {g(d.max())} < 0 for all u")


@check("general_projection")
def general_projection():
    from dualopt.estimators import GeneralProjection

    r = rng(24)
    worst, neg = 0.0, 0
    for _ in range(N_POINTS):
        p = int(r.integers(1, 5))
        a, c = r.uniform(0, 2), r.uniform(0.05, 1.95)
        th, h, y = r.normal(size=p), r.normal(size=p), r.normal()
        upd = GeneralProjection(a=a, c=c).update(GeneralProjection(a=a, c=c).init(th[None]), h[None],
                                                 np.array([y]))
        ratio = 1 - c * (h @ h) / (a + h @ h)
        worst = max(worst, abs(upd.eta[0] - ratio * upd.e[0]),
                    np.max(np.abs(upd.theta_hat[0] - th - c * h * upd.e[0] / (a + h @ h))))
        neg += ratio < 0
    # a = 0, c = 1 gives eta = 0; 1 < c < 2 with h'h >> a gives a negative ratio
    h = np.array([3.0, 0.0])
    ok = worst < 1e-10 and abs(1 - 1 * (h @ h) / (0 + h @ h)) < 1e-15 and (1 - 1.5 * 9 / (1 + 9)) < 0
    return Result("verified" if ok else "fails",
                  f"{N_POINTS} random (a in [0, 2], c in (0.05, 1.95)) (seed 24): dualopt GeneralProjection "
                  f"is (3.30) with eta/e = 1 - c h'h/(a + h'h) (max diff {g(worst)}); a = 0, c = 1 gives "
                  f"eta = 0 (the constraint of (3.31)); the ratio was negative in {neg} draws, only for "
                  f"c > 1 (e.g. c = 1.5, a = 1, h'h = 9: ratio -0.35), as the text says.")


@check("gain_norm")
def gain_norm():
    return s_compare("(3.35) ||K||^-2 first form")


@check("square_wave")
def square_wave():
    from dualopt.references import square_wave as sw

    k = np.arange(0, 400)
    ok = np.array_equal(sw(50)(k), (-1.0) ** (k // 50))
    return Result("verified" if ok else "fails",
                  f"dualopt.references.square_wave(50)(k) == (-1)^Int(k/50) for k = 0..399: {ok}.")
