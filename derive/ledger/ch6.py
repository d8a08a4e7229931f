"""Ledger checks of Chapter 6 (dual pole placement); registered in :data:`derive.ledger.common.CHECKS`."""

from __future__ import annotations

import numpy as np
import sympy
from sympy import Rational as R

from ..symbols import M, alpha, lam, s0, s1, u
from .common import N_POINTS, Result, check, g, printed_of, rng, schedule_values
from .ch2 import _coprime_pair


@check("pp_affine")
def pp_affine(which):
    """(6.4'), (6.10)/(6.13)/(6.14): P[y_hat - y*] + Q u is affine in u; its root."""
    r = rng(33)
    nP, nQ = 2, 2
    worst_aff, worst_14, worst_imp = 0.0, 0.0, 0.0
    ex = None
    from dualopt.controllers.base import StepContext
    from dualopt.controllers.certainty import pole_placement_affine

    for _ in range(100):
        n, m = 2, 2
        th = r.normal(size=n + m)
        P = r.normal(size=nP)
        Q = r.normal(size=nQ)
        yh = r.normal(size=4)  # y(k-1), y(k-2), ...
        uh = r.normal(size=4)  # u(k-2), u(k-3), ...
        ys = r.normal(size=4)  # y*(k), y*(k-1), ...
        Cz = th[0] * yh[0] + th[1] * yh[1] + th[3] * uh[0]

        def stat(x):  # P[y_hat - y*] + Q u(k-1): only y(k) is predicted; u(k-1) = x
            yhat = th[2] * x + Cz
            err = [yhat - ys[0]] + [yh[i] - ys[i + 1] for i in range(nP - 1)]
            us = [x] + [uh[i] for i in range(nQ - 1)]
            return sum(P[i] * err[i] for i in range(nP)) + sum(Q[j] * us[j] for j in range(nQ))

        s1_, s0_ = stat(1.0) - stat(0.0), stat(0.0)
        worst_aff = max(worst_aff, abs(stat(2.5) - (s1_ * 2.5 + s0_)))
        root = -s0_ / s1_
        # printed (6.14): [P y* - (P - p0) y_hat(k) - p0 C'z]/(p0 b1 + q0), read with the past terms of P
        # acting on the measured outputs and (P - p0) y_hat(k) = sum_{i>=1} p_i y(k-i)
        Py = sum(P[i] * ys[i] for i in range(nP))
        Pm = sum(P[i] * yh[i - 1] for i in range(1, nP))
        printed = (Py - Pm - P[0] * Cz) / (P[0] * th[2] + Q[0])
        worst_14 = max(worst_14, abs(printed - root))
        ex = ex or (printed, root, Q[1] * uh[0])
        ctx = StepContext.from_arrays(th[None], np.r_[yh[:2], uh[:1]][None], np.array([ys[0]]), n, m,
                                      y_hist=yh[None], u_hist=uh[None], y_ref_hist=ys[1:][None])
        s1i, s0i = pole_placement_affine(ctx, P[None], Q[None])
        worst_imp = max(worst_imp, abs(s1i[0] - s1_), abs(s0i[0] - s0_))
    samp = "100 random (theta_hat, P_hat, Q_hat of degree 1, histories) (seed 33)"
    if which == "6.4'":
        ok = worst_aff < 1e-10 and worst_imp < 1e-10
        return Result("verified" if ok else "fails",
                      f"{samp}: P[y_hat(k) - y*] + Q u(k-1) is affine in u(k-1) with slope p0 b1 + q0 (max "
                      f"residual {g(worst_aff)}); dualopt.controllers.certainty.pole_placement_affine computes "
                      f"the same (s1, s0) (max diff {g(worst_imp)}).")
    ok = worst_14 > 1e-6
    return Result("erratum" if ok else "verified",
                  f"{samp}: the root of (6.13) is u_c = [P y* - (P - p0) y - p0 C'z - (Q - q0) u(k-1)]/(p0 b1 "
                  f"+ q0); printed (6.14) omits the past-input terms (Q - q0) u(k-1) = q1 u(k-2) + ... "
                  f"(max difference {g(worst_14)}; they vanish only for deg Q = 0, i.e. m = 1).",
                  input="first random draw (deg P = deg Q = 1)", printed_value=g(ex[0]), derived_value=g(ex[1]))


@check("pp_roots")
def pp_roots(which):
    """(6.15)-(6.19): poles and zeros of the second term of (6.12); the sign choice of u_l."""
    rho = sympy.Symbol("rho", positive=True)
    Mp = sympy.Symbol("Mp", positive=True)
    uu = sympy.Symbol("uu")
    if which == "6.15":
        rts = sympy.roots(sympy.Poly((Mp + uu**2) ** 2, uu))
        ok = rts == {sympy.I * sympy.sqrt(Mp): 2, -sympy.I * sympy.sqrt(Mp): 2}
        return Result("verified" if ok else "erratum",
                      f"symbolic: (M + u^2)^2 has the double roots +-j sqrt(M), M = 1 + z'z: {ok}.")
    zeros = sympy.solve(uu * ((Mp + uu**2) ** 2 - rho), uu)  # alpha u D^2 - lam u, / alpha
    r = rng(34)
    bad = 0
    for _ in range(N_POINTS):
        MMv, rv = r.uniform(1, 5), r.uniform(0.01, 60)
        vals = sorted(complex(sympy.N(zz.subs({Mp: MMv, rho: rv}))).__repr__() for zz in zeros)
        s = np.sqrt(rv)
        if MMv > s:  # case one
            want = [0j] + [sgn * 1j * np.sqrt(MMv + pm * s) for sgn in (1, -1) for pm in (1, -1)]
        else:
            want = [0j, np.sqrt(s - MMv), -np.sqrt(s - MMv), 1j * np.sqrt(s + MMv), -1j * np.sqrt(s + MMv)]
        got = np.array([complex(sympy.N(zz.subs({Mp: MMv, rho: rv}))) for zz in zeros])
        for w in want:
            if np.min(np.abs(got - w)) > 1e-8:
                bad += 1
        del vals
    if which in ("6.16", "6.17", "6.18"):
        return Result("verified" if bad == 0 else "erratum",
                      f"symbolic zeros of alpha u (M + u^2)^2 - lam u compared with the printed ones at "
                      f"{N_POINTS} random (M in [1, 5], lam/alpha in [0.01, 60]) (seed 34): case one (M > "
                      f"sqrt(lam/alpha)): 0 and +-j sqrt(M +- sqrt(lam/alpha)); case two: 0, +-sqrt(sqrt(lam/"
                      f"alpha) - M), +-j sqrt(sqrt(lam/alpha) + M); {bad} mismatches.")
    # 6.19: sign choice and Lemma 1 of ch. 6 with s1 from the Bezout equation
    from dualopt._generated import dual_pole_placement as dpp
    from dualopt.sylvester import solve_pole_placement

    s1s = []
    for _ in range(100):
        n, m = int(r.integers(1, 3)), int(r.integers(1, 3))
        th = _coprime_pair(r, n, m)
        sol = solve_pole_placement(th, n, m, np.r_[1.0, r.uniform(-0.5, 0.5, n + m - 1)])
        if not sol.singular[0]:
            s1s.append(sol.P[0, 0] * th[n] + sol.Q[0, 0])
    s1s = np.array(s1s)
    bad_sign = 0
    N = 2000
    for _ in range(N):
        s0v, al, la, MMv = r.uniform(-3, 3), 10 ** r.uniform(-3, 1), 10 ** r.uniform(-2, 3), 1 + r.exponential(2)
        uc, ul = dpp.bounds(1.0, s0v, al, la, MMv)
        if ul != 0 and dpp.cost(ul, 1.0, s0v, al, la, MMv) > dpp.cost(-ul, 1.0, s0v, al, la, MMv) + 1e-12:
            bad_sign += 1
    # with s1 < 0 (not reachable with monic A*) the sign choice would be wrong:
    ucn, uln = dpp.bounds(-1.0, 1.0, 0.1, 100.0, 1.0)
    worse = dpp.cost(uln, -1.0, 1.0, 0.1, 100.0, 1.0) > dpp.cost(-uln, -1.0, 1.0, 0.1, 100.0, 1.0)
    ok = np.allclose(s1s, 1.0) and bad_sign == 0
    return Result("verified" if ok else "fails",
                  f"Slope s1 = p0 b1 + q0 of (6.4') equals the constant term of P B' + Q A = A*, i.e. 1 for "
                  f"monic A* ({len(s1s)} random Bezout solutions, seed 34: all s1 = 1: "
                  f"{bool(np.allclose(s1s, 1.0))}).  With s1 = 1, over {N} random (s0, alpha in 10^[-3, 1], "
                  f"lam in 10^[-2, 3], M): u_l with the sign of u_c gives V(u_l) <= V(-u_l) ({bad_sign} "
                  f"failures).  The sign argument needs s1 > 0 (e.g. s1 = -1, s0 = 1, alpha = 0.1, lam = 100, "
                  f"M = 1 would make V(u_l) > V(-u_l): {bool(worse)}), which the corrected Bezout equation "
                  f"guarantees.")


def _cost_63b(x, c):
    """(6.3b) for deg P = deg Q' = 1, in plain numpy: V and dV/du(k-1) at u(k-1) = ``x``.

    ``c`` holds p0, p1, q0', q1', b1, C'z, y*(k), y(k-1) - y*(k-1), u(k-2), alpha',
    lam', z'z; y_hat(k) = b1 u(k-1) + C'z.
    """
    Pe = c["p0"] * (c["b1"] * x + c["cz"] - c["ys"]) + c["p1"] * c["e1"]
    Qu = c["q0p"] * x + c["q1p"] * c["u2"]
    D = 1 + c["zz"] + x**2
    V = Pe**2 + Qu**2 + c["ap"] * x**2 + c["lp"] / D
    dV = 2 * Pe * c["p0"] * c["b1"] + 2 * Qu * c["q0p"] + 2 * c["ap"] * x - 2 * c["lp"] * x / D**2
    return V, dV


@check("pp_quintic")
def pp_quintic():
    """(6.8), (6.12): the generated quintic's real roots are the stationary points of (6.3b)."""
    from scipy.optimize import brentq

    from dualopt._generated import dual_pole_placement as dpp

    r = rng(38)
    worst_root, missing, worst_pr, worst_12 = 0.0, 0, 0.0, 0.0
    f8 = sympy.lambdify((u, s1, s0, alpha, lam, M), printed_of("6.8"), "numpy")
    f12 = sympy.lambdify((u, s1, s0, alpha, lam, M), printed_of("6.12"), "numpy")
    for _ in range(N_POINTS):
        c = {k: r.normal() for k in ("p1", "q1p", "cz", "ys", "e1", "u2")}
        c.update(p0=r.uniform(0.3, 2), b1=r.uniform(0.3, 2) * r.choice([-1, 1]), q0p=r.uniform(0.3, 2),
                 ap=r.uniform(0.01, 1), lp=10 ** r.uniform(-1, 2), zz=r.uniform(0, 3))
        pb = c["p0"] * c["b1"]
        # the scaling of (6.4a)/(6.4b) (corrected): Q = (q0'/(p0 b1)) Q', alpha = alpha'/(p0 b1), lam = lam'/(p0 b1)
        s1v = pb + c["q0p"] ** 2 / pb
        s0v = c["p0"] * (c["cz"] - c["ys"]) + c["p1"] * c["e1"] + c["q0p"] * c["q1p"] * c["u2"] / pb
        args = (s1v, s0v, c["ap"] / pb, c["lp"] / pb, 1 + c["zz"])
        q = np.asarray(dpp.quintic(*args), float)
        rts = np.roots(q)
        rts = np.sort(rts[np.abs(rts.imag) < 1e-7].real)
        grid = np.linspace(-30, 30, 60001)
        dv = _cost_63b(grid, c)[1]
        idx = np.flatnonzero(np.sign(dv[:-1]) != np.sign(dv[1:]))
        zeros = np.array([brentq(lambda x: _cost_63b(x, c)[1], grid[i], grid[i + 1], xtol=1e-13) for i in idx])
        if zeros.size != rts.size:
            missing += 1
        else:
            worst_root = max(worst_root, float(np.max(np.abs(zeros - rts), initial=0.0)))
        # the printed (6.8) and (6.12) (ledger transcriptions) at random u, against the quintic
        for uu in r.uniform(-3, 3, 3):
            worst_pr = max(worst_pr, abs(f8(uu, *args) - np.polyval(q, uu)) / max(1, abs(np.polyval(q, uu))))
            S = s1v * uu + s0v
            val12 = f12(uu, *args) * S * (args[4] + uu**2) ** 2
            worst_12 = max(worst_12, abs(val12 - np.polyval(q, uu)) / max(1, abs(np.polyval(q, uu))))
    ok = missing == 0 and worst_root < 1e-7 and worst_pr < 1e-10 and worst_12 < 1e-10
    return Result("verified" if ok else "erratum",
                  f"{N_POINTS} random (6.3b) costs with deg P = deg Q' = 1 in plain numpy (seed 38): the "
                  f"stationary points of (6.3b) (grid of [-30, 30] + brentq on its derivative) are the real "
                  f"roots of generated dual_pole_placement.quintic under the corrected scaling (6.4a)/(6.4b) "
                  f"({missing} draws with a different number of roots; max difference {g(worst_root)}); "
                  f"printed (6.8) equals the quintic (max rel. diff {g(worst_pr)}) and (6.12) x S(u)(1 + "
                  f"h'h)^2 is (6.8) (max rel. diff {g(worst_12)}).")


@check("lemma1_pole_placement")
def lemma1_pole_placement():
    """Lemma 1 of chapter 6: one real root of (6.8) between u_c and u_l; the law's minimiser lies there."""
    from dualopt._generated import dual_pole_placement as dpp

    r = rng(39)
    N = 2000
    bad_count, bad_min, ex = 0, 0, None
    for _ in range(N):
        s0v, al, la, MMv = r.uniform(-3, 3), 10 ** r.uniform(-3, 1), 10 ** r.uniform(-2, 3), 1 + r.exponential(2)
        args = (1.0, s0v, al, la, MMv)  # s1 = A*(0) = 1 by the corrected (6.9)
        uc, ul = dpp.bounds(*args)
        rts = np.roots(np.asarray(dpp.quintic(*args), float))
        rts = rts[np.abs(rts.imag) < 1e-7].real
        lo, hi = sorted((float(uc), float(ul)))
        tol = 1e-9 * (1 + abs(lo) + abs(hi))
        inside = (rts >= lo - tol) & (rts <= hi + tol)
        umin = rts[np.argmin(dpp.cost(rts, *args))]
        if int(inside.sum()) != 1:
            bad_count += 1
            ex = ex or args
        if not (lo - tol <= umin <= hi + tol):
            bad_min += 1
            ex = ex or args
    # the condition s1 > 0 matters: with s1 = -1 the sign rule of (6.19) points away from the minimiser
    neg = (-1.0, 1.0, 0.1, 100.0, 1.0)
    rts = np.roots(np.asarray(dpp.quintic(*neg), float))
    rts = rts[np.abs(rts.imag) < 1e-7].real
    lo, hi = sorted(float(v) for v in dpp.bounds(*neg))
    umin = rts[np.argmin(dpp.cost(rts, *neg))]
    outside_neg = not (lo - 1e-9 <= umin <= hi + 1e-9)
    ok = bad_count == 0 and bad_min == 0
    return Result("verified" if ok else "fails",
                  f"{N} random (s0 in [-3, 3], alpha in 10^[-3, 1], lam in 10^[-2, 3], M = 1 + Exp(2)) with "
                  f"s1 = 1 (seed 39): exactly one real root of generated dual_pole_placement.quintic (6.8) "
                  f"lies between u_c and u_l of dual_pole_placement.bounds ({bad_count} failures) and the "
                  f"least-cost real root lies there ({bad_min} failures)" + (f"; counterexample {g(ex)}" if ex
                                                                              else "") +
                  f".  Conditions: alpha > 0 and s1 = p0 b1 + q0 > 0 (A.1-A.3 with the corrected (6.9) give "
                  f"s1 = A*(0) = 1); with s1 = -1, s0 = 1, alpha = 0.1, lam = 100, M = 1 the minimiser is "
                  f"outside the bracket: {outside_neg}.")


@check("pp_cost_scaling")
def pp_cost_scaling(which):
    """(6.3b) -> (6.4a)/(6.4b) for deg P = deg Q' = 1 (symbolic)."""
    p0, p1, q0p, q1p, bb1, c0, ap, lp, zz = sympy.symbols("p0 p1 q0p q1p bb1 c0 ap lp zz", real=True)
    ys0, y1, ys1, u2 = sympy.symbols("ys0 y1 ys1 u2", real=True)
    x = sympy.Symbol("x", real=True)  # u(k-1)
    yk = bb1 * x + c0  # y(k) = b1 u(k-1) + C'z
    Pe = p0 * (yk - ys0) + p1 * (y1 - ys1)
    Qu = q0p * x + q1p * u2
    V = Pe**2 + Qu**2 + ap * x**2 + lp / (1 + zz + x**2)
    dV = sympy.diff(V, x) / (2 * p0 * bb1)
    Q_ok = (q0p / (p0 * bb1)) * Qu  # Q = (q0'/(p0 b1)) Q'
    al, la = ap / (p0 * bb1), lp / (p0 * bb1)
    lhs = Pe + Q_ok + al * x - la * x / (1 + zz + x**2) ** 2
    ok = sympy.cancel(dV - lhs) == 0
    if which == "6.4a":
        return Result("verified" if ok else "erratum",
                      "symbolic (deg P = deg Q' = 1): d(6.3b)/du(k-1) / (2 p0 b1) = P[y - y*] + Q u + alpha u - "
                      f"lam u/(1 + h'h)^2 with Q = (q0'/(p0 b1)) Q', alpha = alpha'/(p0 b1), lam = lam'/(p0 b1): "
                      f"{ok}.")
    # 6.4b: printed Q = (q0/(p0 b1)) Q' with q0 the leading coefficient of Q itself
    return Result("erratum" if ok else "fails",
                  f"symbolic: the scaling that makes (6.4a) the derivative of (6.3b) is Q = (q0'/(p0 b1)) Q' "
                  f"({ok}), q0' the leading coefficient of Q'.  Printed 'Q = (q0/(p0 b1)) Q'' with q0 the "
                  f"leading coefficient of Q is circular: it forces q0 = q0 q0'/(p0 b1), i.e. q0' = p0 b1.  "
                  f"alpha, lam scalings agree.",
                  input="p0 = b1 = 1, Q' = 2 (constant)", printed_value="Q = q0 * 2 with q0 = 4: 8",
                  derived_value="Q = (2/1) * 2 = 4")


@check("pp_6_28")
def pp_6_28(which):
    """(6.28), (6.29) as z-transform identities (zero initial conditions), n = m = 2, deg P = deg Q = 1."""
    x = sympy.Symbol("x")  # q^-1
    a1, a2, bb1, bb2, p0, p1, q0, q1 = sympy.symbols("a1 a2 bb1 bb2 p0 p1 q0 q1", real=True)
    Yh, Ys, Ee, Uc, Dl = sympy.symbols("Yh Ys Ee Uc Dl")
    A = 1 - a1 * x - a2 * x**2
    Bp = bb1 + bb2 * x
    B = x * Bp
    P = p0 + p1 * x
    Q = q0 + q1 * x
    # y_hat = (1 - A) y + B u, y = y_hat + e  ->  A y_hat = (1 - A) e + B u
    if which == "6.28":
        Y = Yh + Ee
        lhs = Yh - ((1 - A) * Y + B * (Uc + Dl))
        ok = sympy.expand(lhs - (A * Yh - (1 - A) * Ee - B * (Uc + Dl))) == 0
        return Result("verified" if ok else "erratum",
                      f"operator identity (z-transform, n = m = 2): y_hat = (1 - A) y + B u with y = y_hat + e "
                      f"is A y_hat = (1 - A) e + B (u_c + Delta): {ok}.")
    # (6.13): P (y_hat - y*) + Q q^-1 u_c(k) = 0 ; (6.28): A y_hat = (1 - A) e + B (u_c + Delta)
    sol = sympy.solve([P * (Yh - Ys) + Q * x * Uc, A * Yh - (1 - A) * Ee - B * (Uc + Dl)], [Yh, Uc], dict=True)[0]
    pr1 = (P * B + Q * A) * sol[Uc] - (P * A * Ys - P * (1 - A) * Ee - P * B * Dl)
    pr2 = (P * B + Q * A) * sol[Yh] - (P * B * Ys + Q * (1 - A) * Ee + Q * B * Dl)
    c1 = (P * Bp + Q * A) * x * sol[Uc] - (P * A * Ys - P * (1 - A) * Ee - P * B * Dl)
    c2 = (P * Bp + Q * A) * sol[Yh] - (P * Bp * Ys + Q * (1 - A) * Ee + Q * B * Dl)
    okc = sympy.simplify(c1) == 0 and sympy.simplify(c2) == 0
    pt = {a1: 1, a2: R(-1, 2), bb1: 1, bb2: R(1, 2), p0: 1, p1: R(1, 3), q0: R(1, 2), q1: R(1, 4), x: R(1, 2),
          Ys: 1, Ee: R(1, 2), Dl: R(1, 3)}
    v1 = float(sympy.N(pr1.subs(pt)))
    v2 = float(sympy.N(pr2.subs(pt)))
    bad = abs(v1) > 1e-9 or abs(v2) > 1e-9
    return Result("erratum" if okc and bad else "verified" if not bad else "fails",
                  "z-transform solution (zero initial conditions, n = m = 2, deg P = deg Q = 1) of (6.13) "
                  "P(y_hat - y*) + Q u_c(k-1) = 0 and (6.28): the identities hold with P B' + Q A (= A* by "
                  "the corrected (6.9)): A* u_c(k-1) = P A y* - P(1 - A) e - P B Delta and A* y_hat = "
                  f"P B' y* + Q (1 - A) e + Q B Delta ({okc}); printed (P B + Q A) u_c(k) = ... and (P B + "
                  "Q A) y_hat = P B y* + Q(1 - A) e + Q B Delta leave residuals (values: residual of line 1, "
                  "line 2 at the input).",
                  input="a = (1, -0.5), b = (1, 0.5), P = 1 + q^-1/3, Q = 0.5 + 0.25 q^-1, q^-1 = 0.5, "
                        "Y* = 1, E = 0.5, Delta = 1/3",
                  printed_value=f"residuals {g(v1)}, {g(v2)}", derived_value="residuals 0, 0")


@check("trivial_bound")
def trivial_bound():
    r = rng(35)
    worst = np.inf
    for _ in range(N_POINTS):
        h = r.normal(size=int(r.integers(1, 6))) * r.uniform(0, 10)
        worst = min(worst, 1 + h @ h - np.linalg.norm(h) ** 2)
    return Result("verified" if worst >= 1 - 1e-9 else "fails",
                  f"{N_POINTS} random h (seed 35): 1 + h'h - ||h||^2 = 1 (min {g(worst)}).")


@check("weights6")
def weights6(which):
    """(6.21)/(6.37): dualopt's schedule values against the printed formulas."""
    rho, K = 0.8, 3.0
    a, la, ae, zz, uc = schedule_values(which, rho, K, seed=41)
    lam_err = float(np.max(np.abs(la - K * ae)))
    if which == "6.21":
        want = rho * ae * (uc**2 + zz + 1) ** -2  # (6.21) with equality
        err = max(float(np.max(np.abs(a - want))), lam_err)
        return Result("verified" if err < 1e-12 else "fails",
                      f"dualopt.weights schedule '6.21' (rho = {rho}, beta = {K}) at 50 random (e(k-1), z, u_c) "
                      f"(seed 41): alpha = rho |e(k-1)| (u_c^2 + z'z + 1)^-2 and lambda = beta |e(k-1)|, the "
                      f"bounds of (6.21) with equality, by value; max difference {g(err)}.")
    printed = ae / (1 + zz) ** -2  # (6.37) as printed: |e(k-1)| / [1 + z'z]^-2
    corrected = ae * (1 + zz) ** -2  # read with (6.21)
    bound = ae * (uc**2 + zz + 1) ** -2  # the (6.21) bound with rho = 1 of section 6.4
    impl_is_corrected = float(np.max(np.abs(a - rho * corrected))) < 1e-12 and lam_err < 1e-12
    printed_violates = bool(np.any(printed > bound * (1 + 1e-12)))
    st = "erratum" if impl_is_corrected and printed_violates else (
        "verified" if float(np.max(np.abs(a - rho * printed))) < 1e-12 else "fails")
    i = int(np.argmax(printed / np.maximum(bound, 1e-300)))
    return Result(st,
                  "printed alpha(k-1) = |e(k-1)| / [1 + z'z]^-2 = |e| (1 + z'z)^2 grows with the regressor, "
                  "contradicting the requirement (6.21) alpha < rho |e| (u_c^2 + z'z + 1)^-2 of Lemma 3 (it "
                  f"exceeds the bound in {int(np.sum(printed > bound))} of 50 random draws, seed 41); dualopt "
                  f"schedule '6.37' (rho = {rho}, K = {K}) takes alpha = rho |e| (1 + z'z)^-2 and lambda = K |e| "
                  f"by value: {impl_is_corrected}.",
                  input=f"|e(k-1)| = {g(ae[i])}, z'z = {g(zz[i])}, u_c = {g(uc[i])}, rho = 1",
                  printed_value=f"alpha = {g(printed[i])} (the (6.21) bound is {g(bound[i])})",
                  derived_value=f"alpha = {g(corrected[i])}")
