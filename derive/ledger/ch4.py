"""Ledger checks of Chapter 4 (Lemma 1, weights, stability); registered in :data:`derive.ledger.common.CHECKS`."""

from __future__ import annotations

import numpy as np
import sympy

from .. import printed as _P
from ..symbols import M, b1, free_err, u, y_ref
from .common import N_POINTS, Result, check, g, printed_of, rng, schedule_values
from .transcription import SYMBOLS, parse


@check("stationarity_48")
def stationarity_48(which):
    from ..topics import derive_dual_ls, derive_dual_projection

    Cz = _P.Cz
    if which == "4.8":
        dV = sympy.diff(derive_dual_projection().inputs[0], u)
        pr = parse("b1*(b1*u + Cz - y_ref) + alpha*u - lam*u/(M + u**2)**2")
    else:  # 5.12
        dV = sympy.diff(derive_dual_ls().inputs[0], u)
        pr = parse("b1*(b1*u + Cz - y_ref) + alpha*u - lam*(P_bb*u + Pbc_z)/"
                   "(1 + P_bb*u**2 + 2*Pbc_z*u + zPccz)**2")
    ok = sympy.cancel(pr - (dV / 2).subs(free_err, Cz - y_ref)) == 0
    return Result("verified" if ok else "erratum",
                  f"symbolic: printed ({which}) equals (1/2) dV/du of the cost stated in derive.topics "
                  f"(y_hat(k) = b1 u + C'z): {ok}.")


@check("lemma1_projection")
def lemma1_projection():
    """Lemma 1 (ch. 4): exactly one root of (4.9) between u_c and u_l; the minimiser lies there."""
    from dualopt._generated import dual_projection as dp

    r = rng(25)
    N = 3000
    b = r.uniform(0.1, 2, N) * r.choice([-1, 1], N)
    fe = r.uniform(-3, 3, N)
    al = 10 ** r.uniform(-3, 1, N)
    la = 10 ** r.uniform(-2, 3, N)
    MM = 1 + r.exponential(2, N)
    q = np.asarray(dp.quintic(b, fe, al, la, MM), float).reshape(N, 6)
    uc, ul = dp.bounds(b, fe, al, la, MM)
    bad_count, bad_min, bad_bracket, case2 = 0, 0, 0, 0
    ex = None
    for i in range(N):
        rts = np.roots(q[i])
        rts = rts[np.abs(rts.imag) < 1e-7].real
        lo, hi = sorted((uc[i], ul[i]))
        tol = 1e-9 * (1 + abs(lo) + abs(hi))
        inb = rts[(rts >= lo - tol) & (rts <= hi + tol)]
        case2 += ul[i] != 0
        V = dp.cost(rts, b[i], fe[i], al[i], la[i], MM[i])
        umin = rts[np.argmin(V)]
        f_lo = dp.dcost(lo, b[i], fe[i], al[i], la[i], MM[i])
        f_hi = dp.dcost(hi, b[i], fe[i], al[i], la[i], MM[i])
        if f_lo * f_hi > 0:
            bad_bracket += 1
        if len(inb) != 1:
            bad_count += 1
            ex = ex or (b[i], fe[i], al[i], la[i], MM[i])
        if not (lo - tol <= umin <= hi + tol):
            bad_min += 1
            ex = ex or (b[i], fe[i], al[i], la[i], MM[i])
    ok = bad_count == 0 and bad_min == 0 and bad_bracket == 0
    return Result("verified" if ok else "fails",
                  f"{N} random (b1 in +-[0.1, 2], free_err in [-3, 3], alpha in 10^[-3, 1], lam in "
                  f"10^[-2, 3], M = 1 + Exp(2)) (seed 25; {case2} in case 2, u_l != 0): dV/du changes sign "
                  f"on [u_c, u_l] ({bad_bracket} failures), exactly one real root of the quintic lies in "
                  f"the bracket ({bad_count} failures), the global minimiser lies in it ({bad_min} "
                  f"failures)" + (f"; counterexample {g(ex)}" if ex else "") + ".  Needs alpha > 0.")


@check("learning_min")
def learning_min():
    """(4.13): u_l of (4.11) minimises V_1 = alpha u^2 + lam/(M + u^2)."""
    from dualopt._generated import dual_projection as dp

    r = rng(26)
    worst = -np.inf
    grid = np.linspace(-12, 12, 24001)
    for _ in range(N_POINTS):
        al, la, MM = r.uniform(0.01, 2), 10 ** r.uniform(-2, 3), r.uniform(1, 5)
        _, ul = dp.bounds(1.0, -1.0, al, la, MM)  # u_c > 0
        V1 = lambda x: al * x**2 + la / (MM + x**2)  # noqa: E731
        worst = max(worst, V1(float(ul)) - V1(grid).min())
    return Result("verified" if worst < 1e-6 else "fails",
                  f"{N_POINTS} random (alpha, lam, M) (seed 26): V_1(u_l) - min over a grid of [-12, 12] "
                  f"(step 1e-3) <= {g(worst)} (u_l of (4.11) minimises (4.13); V_1 is even, the sign "
                  f"is chosen as that of u_c).")


@check("sym")
def sym(name):
    """Small symbolic identities of the proofs."""
    D = M + u**2
    Cz = _P.Cz
    delta = SYMBOLS["Delta"]
    e = SYMBOLS["e"]
    if name == "4.14":
        from ..topics import derive_dual_projection

        V, Vc, V1 = derive_dual_projection().inputs
        ok = sympy.expand(V - Vc - V1) == 0
        return Result("verified" if ok else "fails", f"symbolic: V = V_c + V_1 in derive.topics: {ok}.")
    if name == "4.12":
        from ..topics import derive_dual_projection, unique_linear_root

        Vc = derive_dual_projection().inputs[1]
        ucd = unique_linear_root(sympy.diff(Vc, u))
        ok = sympy.cancel(ucd.subs(free_err, Cz - y_ref) - parse("-(Cz - y_ref)/b1")) == 0
        return Result("verified" if ok else "fails",
                      f"symbolic: argmin of V_c (4.12) is u_c of (4.10): {ok}.")
    if name == "4.15":
        lhs = parse("1 + (alpha*u*(M + u**2)**2 - lam*u)/((M + u**2)**2*(b1**2*u + b1*(Cz - y_ref)))")
        st = parse("b1*(b1*u + Cz - y_ref) + alpha*u - lam*u/(M + u**2)**2")  # (4.8)
        ok = sympy.cancel(lhs * (b1**2 * u + b1 * (Cz - y_ref)) - st) == 0
        poles = sympy.roots(sympy.Poly(D**2 * (b1**2 * u + b1 * (Cz - y_ref)), u))
        ok2 = any(sympy.simplify(p_ - parse("-(Cz - y_ref)/b1")) == 0 for p_ in poles)
        return Result("verified" if ok and ok2 else "erratum",
                      f"symbolic: (4.15) x [b1^2 u + b1(C'z - y*)] = (4.8) ({ok}); its only real pole is "
                      f"u_c, the others are +-j sqrt(M) (double) ({ok2}).")
    if name in ("4.22", "4.23"):
        ucs = -(Cz - y_ref) / b1
        yhat = b1 * (ucs + delta) + Cz
        ok = sympy.cancel(yhat - (y_ref + b1 * delta)) == 0
        if name == "4.23":
            ok = ok and sympy.cancel(yhat + e - (y_ref + b1 * delta + e)) == 0
        return Result("verified" if ok else "fails",
                      f"symbolic: u = u_c + Delta with u_c = -(C'z - y*)/b1 gives y_hat = b1 u + C'z = y* + "
                      f"b1 Delta, and y = y_hat + e: {ok}.")
    if name == "4.25":
        # the printed index against (4.16) Delta(k-1) = u(k-1) - u_c(k-1), on a sequence
        useq, ucseq = {0: 1.0, 1: 2.0}, {0: 0.0, 1: 0.5}  # u(k-1), u(k) and u_c(k-1), u_c(k)
        pr = printed_of("4.25").rhs.subs({SYMBOLS["u_k"]: useq[1], SYMBOLS["uc"]: ucseq[1]})
        derived = useq[0] - ucseq[0]  # (4.16)
        st = "verified" if abs(float(pr) - derived) < 1e-12 else "erratum"
        return Result(st,
                      "(4.16) defines Delta(k-1) = u(k-1) - u_c(k-1); (4.25) prints Delta(k-1) = u(k) - "
                      "u_c(k), a one-step index slip (the proof uses (4.16)).",
                      input="u(k-1) = 1, u(k) = 2, u_c(k-1) = 0, u_c(k) = 0.5",
                      printed_value=f"Delta(k-1) = {g(float(pr))}", derived_value=f"Delta(k-1) = {g(derived)}")
    if name == "4.21":
        r = rng(27)
        bad = 0
        for _ in range(N_POINTS):
            K3, K4 = r.uniform(0.1, 10), r.uniform(0.1, 10)
            x = np.sort(r.uniform(0, 1e3, 50))
            gx = x / np.sqrt(1 + (K3 * x + K4) ** 2)
            bad += np.any(np.diff(gx) < -1e-15)
        return Result("verified" if bad == 0 else "fails",
                      f"{N_POINTS} random K3, K4 in [0.1, 10], |e| in [0, 1e3] (seed 27): x/sqrt(1 + (K3 x + "
                      f"K4)^2) is increasing in x >= 0 and tends to 1/K3 > 0 ({bad} violations), so (4.21) "
                      f"forces e(k) -> 0.")
    raise KeyError(name)


@check("projection_props")
def projection_props(which):
    """(4.17)-(4.19), (6.25): properties of the projection estimator (3.13)."""
    from dualopt.estimators import Projection

    est = Projection()
    r = rng(29)
    sums_ok, steps_ok, mono_strict_fail, mono_weak, cs = True, True, 0, 0.0, 0.0
    for run in range(40):
        p = int(r.integers(2, 5))
        theta = r.normal(size=p) * 3
        th = np.zeros(p)
        e0 = np.sum((theta - th) ** 2)
        S1, S2 = 0.0, 0.0
        for k in range(80):
            h = r.normal(size=p) * (1 + (k if run % 2 else 0))  # some runs with growing regressors
            d = theta - th
            if k % 17 == 5 and d @ d > 1e-20:  # a regressor orthogonal to the current error: e(k) = 0
                h = h - (h @ d) / (d @ d) * d
            e = h @ (theta - th)
            cs = max(cs, abs(e) - np.linalg.norm(h) * np.linalg.norm(theta - th) - 1e-12)
            new = est.update(est.init(th[None]), h[None], np.array([h @ theta])).theta_hat[0]  # (3.13)
            S1 += e**2 / (1 + h @ h)
            S2 += np.sum((new - th) ** 2)
            before = np.linalg.norm(theta - th)
            dn = np.linalg.norm(theta - new) - before
            mono_weak = max(mono_weak, dn)
            # Count a strict failure only above the round-off floor of theta_err and with a
            # relative margin: below it the sign of dn is round-off, and the count would then
            # depend on the BLAS and numpy build (ERRATA.md is compared byte for byte).
            if before > 1e-9 * np.linalg.norm(theta) and dn >= -1e-12 * before:
                mono_strict_fail += 1
            th = new
        sums_ok &= S1 <= e0 + 1e-9
        steps_ok &= S2 <= e0 + 1e-9
    samp = ("40 runs of dualopt's Projection estimator (3.13), p in 2..4, 80 steps, half with regressors growing like k, every 17th "
            "regressor orthogonal to theta_err (seed 29)")
    if which == "4.17":
        return Result("verified" if sums_ok else "fails",
                      f"{samp}: sum e^2/(1 + h'h) <= ||theta_err(0)||^2 in every run ({sums_ok}), hence "
                      f"e(k)/(1 + h'h)^(1/2) -> 0.")
    if which == "4.18":
        return Result("verified" if steps_ok else "fails",
                      f"{samp}: sum ||theta_hat(k) - theta_hat(k-1)||^2 <= ||theta_err(0)||^2 ({steps_ok}), "
                      f"hence the steps -> 0.")
    if which == "6.25":
        ok = cs <= 0 and mono_weak <= 1e-12
        return Result("verified" if ok else "fails",
                      f"{samp}: |e(k)| <= ||h(k-1)|| ||theta_err(k-1)|| (Cauchy-Schwarz; max excess {g(cs)}) "
                      f"and ||theta_err(k)|| <= ||theta_err(0)|| (max increase {g(mono_weak)}).")
    # 4.19
    st = "fails" if mono_strict_fail > 0 and mono_weak <= 1e-12 else "verified" if mono_strict_fail == 0 else "fails"
    return Result(st,
                  f"{samp}: ||theta_err(k)|| never increases (max change {g(mono_weak)}), but the strict "
                  f"'<' fails in {mono_strict_fail} steps (counted where ||theta_err|| > 1e-9 ||theta||, change >= -1e-12 relative): whenever e(k) = h'(k-1) theta_err(k-1) = 0 the "
                  f"estimate does not move.  Holds as '<=' always, and strictly iff e(k) != 0 "
                  f"(||theta_err(k)||^2 = ||theta_err(k-1)||^2 - e^2 (2 + h'h)/(1 + h'h)^2).",
                  input="theta_err(k-1) = [1, 0], h(k-1) = [0, 1] (e(k) = 0)",
                  printed_value="claimed ||theta_err(k)|| < 1", derived_value="||theta_err(k)|| = 1")


@check("min_phase_bound")
def min_phase_bound(which):
    """(4.24a)/(4.24b): search for inputs that grow while the outputs in the window stay 0."""
    if which == "4.24a":
        from dualopt.plants import DARMAPlant

        # y(k) = 0.5 y(k-1) + u(k-1) + 0.5 u(k-2): zero at -0.5, minimum phase
        pl = DARMAPlant([0.5], [1.0, 0.5])
        rows = []
        for U in (1.0, 1e3, 1e6):
            uk1 = -0.5 * U  # the input that keeps y(k) = 0 after y(k-1) = 0
            yk = float(pl.output(1, np.array([[0.0, uk1, U]]))[0])
            rows.append((U, abs(uk1), abs(yk)))
        window_max = max(r_[2] for r_ in rows)  # max |y| over the window {y(k-1), y(k)}
        grows = all(b[1] > 100 * a[1] for a, b in zip(rows, rows[1:]))
        st = "fails" if window_max < 1e-9 and grows else "verified"
        return Result(st,
                      "A bound by outputs in a window 'max |y(k-d)|, d < n' with fixed n1, n2 cannot hold: "
                      "for y(k) = 0.5 y(k-1) + u(k-1) + 0.5 u(k-2) (dualopt DARMAPlant, zero -0.5, minimum "
                      "phase), y(k-1) = 0 and u(k-1) = -0.5 u(k-2) give y(k) = "
                      f"{', '.join(g(r_[2]) for r_ in rows)}, while |u(k-1)| = "
                      f"{', '.join(g(r_[1]) for r_ in rows)} for u(k-2) = 1, 1e3, 1e6.  Holds with the "
                      "maximum over all past outputs, max_(tau <= k) |y(tau)| (and constants depending on "
                      "the initial state), which is the form of [5].",
                      input="n = 1, y(k-1) = 0, u(k-2) = 1e6, u(k-1) = -5e5",
                      printed_value="|u(k-1)| < n1 (fixed), since max |y| in the window is "
                                    f"{g(window_max)}",
                      derived_value=f"|u(k-1)| = {g(rows[-1][1])}")
    from dualopt._generated import dual_projection as dp

    us = [abs(float(dp.bounds(b, 1.0, 0.1, 1.0, 1.0)[0])) for b in (1e-2, 1e-4, 1e-6)]
    grows = all(b_ > 50 * a_ for a_, b_ in zip(us, us[1:]))
    return Result("fails" if grows else "verified",
                  "u_c = -(C_hat'z - y*)/b1_hat (4.10) also depends on past inputs through z and on "
                  "1/b1_hat; A3 fixes only the sign of b1_hat, not a lower bound on |b1_hat|.  With "
                  "C_hat'z - y* = 1 and any outputs, generated dual_projection.bounds gives |u_c| = "
                  f"{', '.join(g(v) for v in us)} for b1_hat = 1e-2, 1e-4, 1e-6.  Holds if |b1_hat(k)| >= "
                  "b_min > 0 (e.g. a projection onto a known-sign interval) and the past inputs are "
                  "bounded via (4.24a) with the all-past maximum.",
                  input="b1_hat = 1e-6, C_hat'z - y* = 1, y = 0", printed_value="|u_c| < n3 (fixed)",
                  derived_value=f"|u_c| = {g(us[-1])}")


@check("weights")
def weights(which):
    """(4.6)/(4.28): dualopt's schedule values against the printed k1 |e(k-1)|, k2 |e(k-1)|."""
    k1, k2 = 0.7, 2.5
    worst = 0.0
    for sched in ("4.6", "4.28"):
        a, la, ae, _, _ = schedule_values(sched, k1, k2, seed=40)
        worst = max(worst, float(np.max(np.abs(a - k1 * ae))), float(np.max(np.abs(la - k2 * ae))))
    return Result("verified" if worst < 1e-12 else "fails",
                  f"dualopt.weights schedules '4.6' and '4.28' (k1 = {k1}, k2 = {k2}) at 50 random "
                  f"(e(k-1), z, u_c) (seed 40): alpha = k1 |e(k-1)|, lambda = k2 |e(k-1)| by value; max "
                  f"difference {g(worst)}.")
