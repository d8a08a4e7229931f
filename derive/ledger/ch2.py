"""Ledger checks of Chapter 2 (identification: projection, least squares, model reference, pole placement); registered in :data:`derive.ledger.common.CHECKS`."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .. import errata as _E
from .common import N_POINTS, Result, _comparisons, check, g, rng, s_compare


@check("plant_regression")
def plant_regression():
    """DARMAPlant output equals h'theta and satisfies A(q^-1) y = B'(q^-1) u(k-1)."""
    from dualopt.plants import DARMAPlant

    r = rng(1)
    worst = 0.0
    for n, m in ((1, 1), (2, 2), (2, 1), (3, 2)):
        a = r.uniform(-0.5, 0.5, n)
        b = r.uniform(0.5, 1.5, m)
        pl = DARMAPlant(a, b)
        h = r.normal(size=(20, n + m))
        worst = max(worst, float(np.max(np.abs(pl.output(1, h) - h @ np.r_[a, b]))))
        uu = r.normal(size=30)
        y = pl.open_loop(uu)  # y(1..30) from u(0..29), zero initial state
        Y = lambda k: y[k - 1] if k >= 1 else 0.0  # noqa: E731
        U = lambda k: uu[k] if k >= 0 else 0.0  # noqa: E731
        for k in range(1, 31):  # A(q^-1) y(k) = B'(q^-1) u(k-1)
            lhs = Y(k) - sum(a[i] * Y(k - 1 - i) for i in range(n))
            rhs = sum(b[j] * U(k - 1 - j) for j in range(m))
            worst = max(worst, abs(lhs - rhs))
    st = "verified" if worst < 1e-10 else "fails"
    return Result(st, f"dualopt.plants.DARMAPlant: y(k) = h'(k-1) theta and A(q^-1) y(k) = "
                      f"B'(q^-1) u(k-1) on random plants (n, m) in {{(1,1),(2,2),(2,1),(3,2)}}, "
                      f"20 regressors + 25 open-loop steps each (seed 1); max residual {g(worst)}.")


@check("plant_catalogue")
def plant_catalogue(name):
    from dualopt import registry

    registry.load_all()
    spec = {
        "eq3.8": ([1.9662, -1.0348], [0.271, -0.271], None),
        "eq3.37": ([2.0, -1.0], [1.0, 1.0], ([1.0, 1.0], [-1.0])),
        "eq5.19": ([2.0, -1.0], [1.0, 1.0], ([1.0, 1.0], [-1.0])),
        "eq6.36": ([2.0, -0.99], [0.5, 1.0], ([0.9, 1.1], [-2.0])),
        "eq7.30": ([0.7], [0.5], None),
        "eq7.31": ([1.9662, -1.0348], [0.27, -0.27], None),
    }[name]
    pl = registry.PLANTS[name]()
    a, b, pz = spec
    ok = np.allclose(pl.a, a) and np.allclose(pl.b, b)
    msg = f"registry plant {name}: a = {list(pl.a)}, b = {list(pl.b)} (thesis {a}, {b})"
    if name in ("eq7.30", "eq7.31"):
        sched = list(pl.schedule)
        want = {"eq7.30": (231, [1.1], [0.8]), "eq7.31": (231, [1.9662, -1.0348], [0.8, -0.8])}[name]
        ok = ok and len(sched) == 1 and sched[0][0] == want[0] and np.allclose(sched[0][1], want[1]) \
            and np.allclose(sched[0][2], want[2])
        msg += f"; schedule {sched} (thesis: change for k > 230)"
    if pz is not None:
        poles = np.sort(np.roots(np.r_[1.0, -np.asarray(a)]).real)
        zeros = np.sort(np.roots(b).real)
        ok = ok and np.allclose(poles, pz[0], atol=1e-6) and np.allclose(zeros, pz[1])
        msg += f"; poles {g(poles)}, zeros of B'(z) {g(zeros)} (text: {pz[0]}, {pz[1]})"
    if name == "eq6.36":
        msg += ("; the text's extra 'zero 0.0' is the pole at z = 0 of B(q^-1) = q^-1 B', not a "
                "zero; Table 1 initial values " + str(list(pl.defaults.get("theta0", []))))
    return Result("verified" if ok else "fails", msg)


def _kkt_projection(th, h, y):
    p = th.size
    K = np.zeros((p + 1, p + 1))
    K[:p, :p] = np.eye(p)
    K[:p, p] = h
    K[p, :p] = h
    rhs = np.r_[np.zeros(p), y - h @ th]
    return th + np.linalg.solve(K, rhs)[:p]


@check("projection_kkt")
def projection_kkt():
    """(2.2)/(3.31): minimiser of (2.3) subject to (2.4) (KKT solve) equals printed (2.2)."""
    from dualopt.estimators import ProjectionEstimator

    r = rng(2)
    worst = 0.0
    est = ProjectionEstimator(a=1.0, c=0.0)
    for _ in range(N_POINTS):
        p = int(r.integers(2, 6))
        th, h, y = r.normal(size=p), r.normal(size=p), r.normal()
        kkt = _kkt_projection(th, h, y)
        printed = th + h / (h @ h) * (y - h @ th)  # (2.2)
        st = est.init(th[None])
        dual = est.update(st, h[None], np.array([y])).theta_hat[0]
        worst = max(worst, np.max(np.abs(kkt - printed)), np.max(np.abs(dual - printed)))
    st = "verified" if worst < 1e-9 else "erratum"
    return Result(st, f"{N_POINTS} random (theta_hat(k-1), h, y), p in 2..5 (seed 2): the KKT solution "
                      f"of min (2.3) s.t. (2.4), printed (2.2) and dualopt ProjectionEstimator(a=1, c=0) "
                      f"agree; max difference {g(worst)}.")


@check("modified_projection")
def modified_projection():
    """(2.5): estimator = formula; and with 0 < a < 2, c >= 0, ||theta_err|| never increases."""
    from dualopt.estimators import ProjectionEstimator

    r = rng(3)
    worst, incr = 0.0, 0.0
    for _ in range(N_POINTS):
        p = int(r.integers(2, 6))
        a, c = r.uniform(0.05, 1.95), r.uniform(0, 2)
        theta, th, h = r.normal(size=p), r.normal(size=p), r.normal(size=p)
        y = h @ theta
        est = ProjectionEstimator(a=a, c=c)
        new = est.update(est.init(th[None]), h[None], np.array([y])).theta_hat[0]
        ref = th + a * h / (c + h @ h) * (y - h @ th)
        worst = max(worst, np.max(np.abs(new - ref)))
        incr = max(incr, np.linalg.norm(theta - new) - np.linalg.norm(theta - th))
    # outside the range the error can grow: a = 2.5, c = 0, h = theta_err direction
    th_err = np.array([1.0, 0.0])
    h = np.array([1.0, 0.0])
    grow = np.linalg.norm(th_err - 2.5 * h * (h @ th_err) / (h @ h))
    ok = worst < 1e-9 and incr < 1e-12
    return Result("verified" if ok else "fails",
                  f"{N_POINTS} random (a in (0.05, 1.95), c in [0, 2], p in 2..5; seed 3): dualopt "
                  f"ProjectionEstimator(a, c) equals (2.5) (max diff {g(worst)}); ||theta_err|| change "
                  f"<= {g(incr)} (never increases).  Outside the stated range it can: a = 2.5, c = 0, "
                  f"h = theta_err = [1, 0] gives ||theta_err|| 1 -> {g(grow)}.")


@check("ls_batch")
def ls_batch():
    """(2.6): RLS (minus sign) with P(0) = 1e8 I matches the batch minimiser of (2.6)."""
    from dualopt.estimators import RecursiveLeastSquares

    r = rng(4)
    worst = 0.0
    for _ in range(20):
        p = int(r.integers(2, 5))
        N = 3 * p
        theta = r.normal(size=p)
        H = r.normal(size=(N, p))
        y = H @ theta + 0.1 * r.normal(size=N)
        est = RecursiveLeastSquares(P0=1e8)
        st = est.init(np.zeros((1, p)))
        for i in range(N):
            st = est.update(st, H[i][None], y[i:i + 1]).state
        batch = np.linalg.lstsq(H, y, rcond=None)[0]
        worst = max(worst, np.max(np.abs(st.theta_hat[0] - batch)) / max(1, np.max(np.abs(batch))))
    return Result("verified" if worst < 1e-4 else "fails",
                  f"20 random least-squares problems (p in 2..4, N = 3p, noisy; seed 4): the recursion "
                  f"(2.6') with the minus sign and P(0) = 1e8 I reproduces argmin (2.6) (max rel. diff "
                  f"{g(worst)}).  Exactly, the recursion minimises (2.6) + (theta - theta_hat(0))' P(0)^-1 "
                  f"(theta - theta_hat(0))/2; it equals (2.6)'s minimiser only as P(0)^-1 -> 0.")


@check("rls_sign")
def rls_sign():
    """(2.6'): printed P update (+) vs the matrix-inversion-lemma update from (5.2)."""
    from dualopt.estimators import RecursiveLeastSquares

    r = rng(5)
    bad_printed, worst_impl = 0.0, 0.0
    for _ in range(N_POINTS):
        p = int(r.integers(1, 5))
        A = r.normal(size=(p, p))
        P = A @ A.T + 0.1 * np.eye(p)
        h = r.normal(size=p)
        den = 1 + h @ P @ h
        exact = np.linalg.inv(np.linalg.inv(P) + np.outer(h, h))  # (5.2)
        printed = P + np.outer(P @ h, P @ h) / den
        bad_printed = max(bad_printed, np.max(np.abs(printed - exact)))
        est = RecursiveLeastSquares(P0=P)
        st = est.update(est.init(np.zeros((1, p))), h[None], np.zeros(1)).state
        worst_impl = max(worst_impl, np.max(np.abs(st.P[0] - exact)))
    c = _comparisons()["(2.6') P update"]
    p_val, d_val = _E._values(c)
    st = "erratum" if bad_printed > 1e-6 and worst_impl < 1e-8 else "verified" if bad_printed < 1e-9 else "fails"
    return Result(st, f"{N_POINTS} random SPD P, h (p in 1..4; seed 5): printed '+' update differs from "
                      f"(P^-1 + h h')^-1 (max diff {g(bad_printed)}); dualopt RecursiveLeastSquares "
                      f"implements the minus sign (max diff {g(worst_impl)}).  The theta update line agrees.",
                  input="scalar P(k-1) = 1, h = 1", printed_value=p_val, derived_value=d_val)


@check("rls_information_sum")
def rls_information_sum():
    """(2.8): P^-1(k) = P^-1(0) + sum_{i=1}^k h(i-1) h'(i-1) (printed: h(i) h'(i))."""
    r = rng(6)
    worst_d, worst_p = 0.0, 0.0
    for _ in range(50):
        p = int(r.integers(2, 5))
        P = np.eye(p) * r.uniform(0.5, 5)
        P0i = np.linalg.inv(P)
        hs = r.normal(size=(8, p))  # h(0) .. h(7)
        for k in range(1, 7):
            h = hs[k - 1]
            P = P - np.outer(P @ h, P @ h) / (1 + h @ P @ h)  # (2.6') corrected, uses h(k-1)
            derived = P0i + sum(np.outer(hs[i - 1], hs[i - 1]) for i in range(1, k + 1))
            printed = P0i + sum(np.outer(hs[i], hs[i]) for i in range(1, k + 1))
            worst_d = max(worst_d, np.max(np.abs(np.linalg.inv(P) - derived)))
            worst_p = max(worst_p, np.max(np.abs(np.linalg.inv(P) - printed)))
    st = "erratum" if worst_d < 1e-6 and worst_p > 1e-3 else "verified" if worst_p < 1e-6 else "fails"
    return Result(st, f"50 random RLS runs, 6 steps (seed 6): P^-1(k) = P^-1(0) + sum_(i=1..k) h(i-1)h'(i-1) "
                      f"(max diff {g(worst_d)}); the printed index h(i) is off by one (max diff "
                      f"{g(worst_p)}); (2.11) uses h(i-1).",
                  input="P(0) = I, h(0) = [1, 0], k = 1 (h(1) = [0, 1])",
                  printed_value="P^-1(1) = I + h(1)h'(1) = diag(1, 2)",
                  derived_value="P^-1(1) = I + h(0)h'(0) = diag(2, 1)")


@check("projection_pe_convergence")
def projection_pe_convergence():
    """(2.7): with the excitation condition, projection (2.2) converges exponentially."""
    r = rng(7)
    rates, amin = [], np.inf
    for _ in range(30):
        p = int(r.integers(2, 5))
        j = 2 * p
        theta = r.normal(size=p)
        th = np.zeros(p)
        hs = r.normal(size=(40 * j, p))
        for k0 in range(0, len(hs) - j, j):
            S = sum(np.outer(h, h) / (h @ h) for h in hs[k0:k0 + j])
            amin = min(amin, np.linalg.eigvalsh(S)[0])
        e0 = np.linalg.norm(theta - th)
        errs = []
        for h in hs:
            th = th + h / (h @ h) * (h @ theta - h @ th)
            errs.append(np.linalg.norm(theta - th))
        rates.append((errs[-1] / e0) ** (1 / len(hs)))
    worst = max(rates)
    ok = amin > 0 and worst < 1
    return Result("verified" if ok else "fails",
                  f"30 runs, p in 2..4, Gaussian regressors, window j = 2p (seed 7): (2.7) holds with "
                  f"a = {g(amin)} over every window, and ||theta_err(k)|| decays geometrically with "
                  f"per-step rate <= {g(worst)} < 1.")


@check("rayleigh")
def rayleigh():
    r = rng(8)
    worst = np.inf
    for _ in range(N_POINTS):
        p = int(r.integers(1, 6))
        A = r.normal(size=(p, p))
        Pi = A @ A.T + 1e-3 * np.eye(p)
        t = r.normal(size=p)
        worst = min(worst, t @ Pi @ t - np.linalg.eigvalsh(Pi)[0] * (t @ t))
    return Result("verified" if worst >= -1e-10 else "fails",
                  f"{N_POINTS} random SPD P^-1 and theta_err (p in 1..5; seed 8): "
                  f"min of V - lambda_min(P^-1) ||theta_err||^2 = {g(worst)} >= 0.")


@check("ls_error_bound")
def ls_error_bound():
    """(2.10): V(k) nonincreasing and ||theta_err||^2 <= V(0)/lambda_min(P^-1(k)) -> 0."""
    from dualopt.estimators import RecursiveLeastSquares

    r = rng(10)
    worst_v, worst_b, final = -np.inf, -np.inf, 0.0
    for _ in range(20):
        p = int(r.integers(2, 5))
        theta = r.normal(size=p)
        est = RecursiveLeastSquares(P0=float(r.uniform(1, 100)))
        st = est.init(np.zeros((1, p)))
        V0 = theta @ np.linalg.inv(st.P[0]) @ theta
        Vprev = V0
        for k in range(60):
            h = r.normal(size=p)
            st = est.update(st, h[None], np.array([h @ theta])).state
            err = theta - st.theta_hat[0]
            Pi = np.linalg.inv(st.P[0])
            V = err @ Pi @ err
            worst_v = max(worst_v, V - Vprev)
            worst_b = max(worst_b, err @ err - V0 / np.linalg.eigvalsh(Pi)[0])
            Vprev = V
        final = max(final, np.linalg.norm(err))
    ok = worst_v < 1e-8 * 100 and worst_b < 1e-9
    return Result("verified" if ok else "fails",
                  f"20 noise-free RLS runs, 60 steps, Gaussian regressors (seed 10): V(k) = theta_err' P^-1 "
                  f"theta_err never increases (max increase {g(worst_v)}), ||theta_err||^2 <= "
                  f"V(0)/lambda_min(P^-1(k)) (max excess {g(worst_b)}); final ||theta_err|| <= {g(final)}.")


@check("weyl_sum")
def weyl_sum():
    r = rng(11)
    worst = np.inf
    for _ in range(N_POINTS):
        p = int(r.integers(1, 5))
        A = r.normal(size=(p, p))
        P0i = A @ A.T + 1e-3 * np.eye(p)
        Hs = r.normal(size=(int(r.integers(1, 8)), p))
        S = Hs.T @ Hs
        worst = min(worst, np.linalg.eigvalsh(P0i + S)[0] - np.linalg.eigvalsh(S)[0])
    return Result("verified" if worst >= -1e-9 else "fails",
                  f"{N_POINTS} random P^-1(0) > 0 and regressor sums (seed 11): lambda_min(P^-1(0) + S) - "
                  f"lambda_min(S) >= {g(worst)} >= 0, so (2.11) implies (2.10) via (2.8).")


def _polymul(a, b):
    return np.polynomial.polynomial.polymul(a, b)


def _filt(poly, seq, k):
    """(poly(q^-1) seq)(k) for ascending coefficients."""
    return sum(c * seq[k - i] for i, c in enumerate(poly))


@lru_cache(maxsize=None)
def _mrac():
    """Model reference chain (2.16)-(2.20), d = 1, known parameters."""
    r = rng(12)
    out = {}
    worst18, worst20, worst19, final20 = 0.0, 0.0, np.inf, 0.0
    for _ in range(20):
        n, m = 2, 2
        a = r.uniform(-0.4, 0.4, n)  # A' coefficients a1..an
        bp = np.r_[1.0, r.uniform(-0.5, 0.5, m - 1)]  # B' minimum phase
        A = np.r_[1.0, -a]  # A = 1 - q^-1 A'
        E = _polymul([1.0, -r.uniform(-0.6, 0.6)], [1.0, -r.uniform(-0.6, 0.6)])  # stable, roots |.| <= 0.6
        Hm = np.r_[r.uniform(0.5, 1.5), r.uniform(-0.5, 0.5)]
        F = np.array([E[0]])  # d = 1: F = e0
        rem = np.polynomial.polynomial.polysub(E, _polymul(F, A))
        G = rem[1:]  # E = F A + q^-1 G
        Ar = np.polynomial.polynomial.polysub(np.r_[1.0], A)  # 1 - A = q^-1 A'
        rem_p = np.polynomial.polynomial.polysub(E, _polymul(F, Ar))
        worst19 = min(worst19, abs(rem_p[0]))  # printed (2.19): constant term must vanish
        beta = _polymul(F, bp)
        N = 80
        rr = r.normal(size=N)
        y, uu, ys = np.zeros(N), np.zeros(N), np.zeros(N)
        for k in range(3, N - 1):
            # plant y(k) = A' y(k-1) + B' u(k-1)
            y[k] = sum(a[i] * y[k - 1 - i] for i in range(n)) + sum(bp[j] * uu[k - 1 - j] for j in range(m))
            # reference model E y*(k) = q^-1 H r(k)
            ys[k] = (sum(Hm[i] * rr[k - 1 - i] for i in range(len(Hm))) -
                     sum(E[i] * ys[k - i] for i in range(1, len(E)))) / E[0]
            # law (2.20): alpha y(k) + beta u(k) = H r(k), alpha = G
            uu[k] = (sum(Hm[i] * rr[k - i] for i in range(len(Hm))) - sum(G[i] * y[k - i] for i in range(len(G)))
                     - sum(beta[j] * uu[k - j] for j in range(1, len(beta)))) / beta[0]
        for k in range(6, N - 2):
            lhs = _filt(E, y, k + 1) if k + 1 < N - 1 else None
            if lhs is None:
                continue
            rhs = _filt(G, y, k) + _filt(beta, uu, k)
            worst18 = max(worst18, abs(lhs - rhs))
        eps = y - ys
        for k in range(8, N - 1):  # tracking error obeys E(q^-1) eps(k) = 0 exactly
            worst20 = max(worst20, abs(_filt(E, eps, k)))
        final20 = max(final20, abs(eps[N - 2]))
    out["2.18"] = worst18
    out["2.19"] = worst19
    out["2.20"] = worst20
    out["final"] = final20
    return out


@check("mrac")
def mrac(which):
    w = _mrac()
    samp = ("20 random second-order plants with minimum-phase B' (b1 = 1), E of degree 2 with roots in "
            "[-0.6, 0.6], H of degree 1, "
            "d = 1, 80 steps (seed 12)")
    if which == "2.18":
        ok = w["2.18"] < 1e-9
        return Result("erratum" if ok else "fails",
                      f"{samp}: E y(k+1) = G y(k) + F B' u(k) holds (max residual {g(w['2.18'])}) with "
                      f"F = e0, G from E = F A + q^-1 G.  The 'where' clause is misprinted: alpha = G (not "
                      f"'= q^-1 H/E') and beta = F B' (printed F B, B = q^-1 B' would delay u by one step).",
                      input="A' = 0, B' = 1, E = 1, u(k) = 1, u(k-1) = 0",
                      printed_value="beta u(k) with beta = F B = q^-1: 0",
                      derived_value="E y(k+1) = y(k+1) = u(k) = 1")
    if which == "2.19":
        ok = w["2.19"] > 0.5
        return Result("erratum" if ok else "verified",
                      f"{samp}: with A = 1 - q^-1 A' (2.21), F[1 - A] + q^-1 G has zero constant term, "
                      f"but E has e0 != 0 (min |e0| over samples {g(w['2.19'])}), so printed (2.19) has no "
                      f"solution; E = F A + q^-1 G (F = e0 for d = 1) is solvable and gives (2.18).  "
                      f"(Printed holds if '[1 - A]' is read as the plant denominator.)",
                      input="E = 1, A' = 0.5 (A = 1 - 0.5 q^-1)",
                      printed_value="constant term of F[1 - A] + q^-1 G = 0",
                      derived_value="constant term of E = 1")
    ok = w["2.20"] < 1e-9 and w["final"] < 1e-8
    return Result("verified" if ok else "fails",
                  f"{samp}: with the law (2.20) (alpha = G, beta = F B') the tracking error eps = y - y* obeys "
                  f"E(q^-1) eps(k) = 0 (max residual {g(w['2.20'])}), so it decays with the stable E; "
                  f"|eps| at k = 78 <= {g(w['final'])}.")


def _coprime_pair(r, n, m):
    a = r.uniform(-1, 1, n)
    bp = r.uniform(-1, 1, m)
    bp[0] = r.choice([-1, 1]) * r.uniform(0.5, 1.5)
    return np.r_[a, bp]


@check("bezout")
def bezout():
    from dualopt.sylvester import closed_loop_polynomial, solve_pole_placement

    r = rng(13)
    worst, nsing = 0.0, 0
    for _ in range(N_POINTS):
        n, m = int(r.integers(1, 4)), int(r.integers(1, 4))
        th = _coprime_pair(r, n, m)
        astar = np.r_[1.0, r.uniform(-0.5, 0.5, n + m - 1)]
        sol = solve_pole_placement(th, n, m, astar)
        if sol.singular[0]:
            nsing += 1
            continue
        cl = closed_loop_polynomial(th, n, sol.P, sol.Q)[0]
        worst = max(worst, np.max(np.abs(np.pad(cl, (0, max(0, n + m - cl.size)))[: n + m] - astar)))
    # common factor -> singular
    th = np.r_[0.5, 0.0, 1.0, -0.5]  # A = 1 - 0.5 q^-1, B' = 1 - 0.5 q^-1
    common = bool(solve_pole_placement(th, 2, 2).singular[0])
    ok = worst < 1e-8 and common
    return Result("verified" if ok else "fails",
                  f"{N_POINTS} random (A, B') with n, m in 1..3 and random monic A* of degree n+m-1 "
                  f"(seed 13; {nsing} numerically singular draws skipped): dualopt.sylvester solves "
                  f"P B' + Q A = A* with deg P = n-1, deg Q = m-1 (max residual {g(worst)}); a common "
                  f"factor (A = B' = 1 - 0.5 q^-1) is reported singular: {common}.  'A* of order 2n-1' "
                  f"is n+m-1, i.e. needs m = n.")


def _closed_loop_poly(th, n, m, P, Q, sign):
    """Closed-loop poly of A y = B' u(k-1) under Q u(k-1) = sign * P (y - y*)."""
    A = np.r_[1.0, -th[:n]]
    Bp = th[n:]
    return np.polynomial.polynomial.polysub(_polymul(Q, A), sign * _polymul(P, Bp))


@check("pp_sign")
def pp_sign():
    from dualopt.sylvester import solve_pole_placement

    r = rng(14)
    worst_c, worst_p = 0.0, np.inf
    for _ in range(100):
        n, m = int(r.integers(1, 3)), int(r.integers(1, 3))
        th = _coprime_pair(r, n, m)
        astar = np.r_[1.0, r.uniform(-0.5, 0.5, n + m - 1)]
        sol = solve_pole_placement(th, n, m, astar)
        if sol.singular[0]:
            continue
        P, Q = sol.P[0], sol.Q[0]
        corr = _closed_loop_poly(th, n, m, P, Q, -1.0)  # Q u = -P (y - y*)
        prin = _closed_loop_poly(th, n, m, P, Q, +1.0)  # printed Q u = P (y - y*)
        worst_c = max(worst_c, np.max(np.abs(np.pad(corr, (0, 4))[: n + m] - astar)))
        worst_p = min(worst_p, np.max(np.abs(np.pad(prin, (0, 4))[: n + m] - astar)))
    th = np.array([0.5, 1.0])  # A = 1 - 0.5 q^-1, B' = 1, A* = 1
    sol = solve_pole_placement(th, 1, 1, (1.0,))
    prin = _closed_loop_poly(th, 1, 1, sol.P[0], sol.Q[0], 1.0)
    st = "erratum" if worst_c < 1e-8 and worst_p > 1e-3 else "fails"
    return Result(st, f"100 random coprime (A, B'), n, m in 1..2 (seed 14): with P, Q from (2.22), the law "
                      f"Q u(k-1) = P[y*(k) - y(k)] gives closed-loop polynomial P B' + Q A = A* (max diff "
                      f"{g(worst_c)}); the printed sign gives Q A - P B' (min distance to A* "
                      f"{g(worst_p)}).  Chapter 6 (6.10) and dualopt use the corrected sign.",
                  input="a1 = 0.5, b1 = 1 (n = m = 1), A* = 1: P = 1, Q = 0",
                  printed_value=f"closed-loop polynomial {g(prin)} (ascending q^-1)",
                  derived_value="closed-loop polynomial [1] = A*")


@check("pp_B_vs_Bprime")
def pp_B_vs_Bprime():
    """(2.25)/(6.5)/(6.9): Bezout with B = q^-1 B' does not place the poles of the law (6.10)."""
    r = rng(15)
    worst = np.inf
    ex = None
    for _ in range(100):
        n, m = 2, 2
        th = _coprime_pair(r, n, m)
        A = np.r_[1.0, -th[:n]]
        B = np.r_[0.0, th[n:]]  # B = q^-1 B'
        N = n + m
        astar = np.r_[1.0, r.uniform(-0.5, 0.5, N - 1)]
        # unknowns q0..q_{m-1}, p0..p_{n-1}: P B + Q A = A*, coefficients 0..N-1 (deg <= N)
        S = np.zeros((N + 1, N))
        for j in range(m):
            S[j:j + n + 1, j] = A
        for i in range(n):
            S[i:i + m + 1, m + i] = B
        x = np.linalg.lstsq(S, np.r_[astar, 0.0], rcond=None)[0]
        Q, P = x[:m], x[m:]
        cl = _closed_loop_poly(th, n, m, P, Q, -1.0)
        d = np.max(np.abs(np.pad(cl, (0, 4))[:N] - astar))
        if d < worst:
            worst = d
        if ex is None:
            ex = (th, g(cl[:N]), g(astar))
    return Result("erratum" if worst > 1e-3 else "verified",
                  f"100 random coprime second-order (A, B') (seed 15): solving P B + Q A = A* with "
                  f"B = q^-1 B' as printed and applying the law (6.10) gives a closed-loop polynomial "
                  f"P B' + Q A != A* (min distance {g(worst)}); the equation that places the poles is "
                  f"P B' + Q A = A* (as (2.22) prints it; implemented in dualopt.sylvester).",
                  input=f"theta = {g(ex[0])}, A* = {ex[2]}",
                  printed_value=f"closed loop {ex[1]}", derived_value=f"closed loop {ex[2]}")


@check("theta_layout")
def theta_layout():
    from dualopt.sylvester import a_poly, bprime_poly

    th = np.array([[0.3, -0.2, 1.5, 0.7]])
    ok = np.allclose(a_poly(th, 2), [[1, -0.3, 0.2]]) and np.allclose(bprime_poly(th, 2), [[1.5, 0.7]])
    return Result("verified" if ok else "fails",
                  "theta_hat = [a1..an, b1..bm] is the layout of dualopt (a_poly/bprime_poly split it as "
                  "A = 1 - a1 q^-1 - ..., B' = b1 + b2 q^-1 + ...).  Chapter 5 orders it [b, a]; the "
                  "conversion is at the edges (docs/conventions.md).")


@check("ch6_theta_sign")
def ch6_theta_sign():
    """(6.2): theta = [-a1, ..., -an, b1, ...] against (6.36) with Table 1's values, in both sign conventions."""
    from dualopt.plants import DARMAPlant

    a_tab, b_tab = np.array([2.0, -0.99]), np.array([0.5, 1.0])  # Table 1 (true values)
    r = rng(42)
    h = r.normal(size=(20, 4))  # [y(k-1), y(k-2), u(k-1), u(k-2)]
    y636 = DARMAPlant(a_tab, b_tab).output(1, h)  # (6.36): y(k) = 2.0 y(k-1) - 0.99 y(k-2) + ...
    printed_project = h @ np.r_[-a_tab, b_tab]  # printed layout, A = 1 - a1 q^-1 - ... (project)
    printed_plus = h @ np.r_[-(-a_tab), b_tab]  # printed layout with A = 1 + a1 q^-1 + ..., a -> -a
    differs = float(np.max(np.abs(printed_project - y636)))
    agrees_other = float(np.max(np.abs(printed_plus - y636)))
    st = "notation" if differs > 1e-6 and agrees_other < 1e-12 else "verified" if differs < 1e-12 else "erratum"
    return Result(st,
                  "With Table 1 (a1 = 2.0, a2 = -0.99) and (6.36) y(k) = 2.0 y(k-1) - 0.99 y(k-2) + ... (dualopt "
                  "DARMAPlant on 20 random regressors, seed 42), the printed layout theta = [-a1, ..., -an, b1, "
                  f"...] gives other outputs (max diff {g(differs)}) in the project's convention A = 1 - a1 "
                  "q^-1 - ... (chapters 3, 4; dualopt), and the same outputs (max diff "
                  f"{g(agrees_other)}) in the convention A = 1 + a1 q^-1 + ..., with which Table 1's signs "
                  "conflict.",
                  input="h(k-1) = [y(k-1), y(k-2), u(k-1), u(k-2)], Table 1 true values",
                  printed_value=f"y(k) = {g(printed_project[0])} (first regressor)",
                  derived_value=f"y(k) = {g(y636[0])}")


@check("one_step_ahead")
def one_step_ahead():
    from dualopt._generated import closed_forms as cf

    res = s_compare("(3.12) one-step-ahead")
    r = rng(16)
    b, fe = r.uniform(0.2, 2, N_POINTS) * r.choice([-1, 1], N_POINTS), r.normal(size=N_POINTS)
    worst = float(np.max(np.abs(cf.one_step_ahead(b, fe) + fe / b)))
    ok = res.status == "verified" and worst < 1e-9
    return Result("verified" if ok else "fails",
                  f"minimiser of (b1 u + C'z - y*)^2 derived in derive.topics (closed_forms.one_step_ahead) "
                  f"equals the printed -(C'z - y*)/b1 (symbolic); generated code agrees at {N_POINTS} points "
                  f"(max diff {g(worst)}).")
