"""Ledger checks of Chapter 7 (error-free identification); registered in :data:`derive.ledger.common.CHECKS`."""

from __future__ import annotations

import numpy as np
import sympy

from .. import printed as _P
from ..symbols import b1, y_ref
from .common import N_POINTS, Result, check, g, printed_of, rng
from .transcription import SYMBOLS, parse


def _rand_H(r, p):
    while True:
        H = r.normal(size=(p, p))
        if abs(np.linalg.det(H)) > 1e-2:
            return H


@check("error_free")
def error_free(which):
    r = rng(36)
    samp = f"{N_POINTS} random regressor stacks H (p = n + m in 2..6, |det H| > 0.01) and gains (seed 36)"
    worst = 0.0
    if which in ("7.2", "7.3", "7.5", "7.6", "7.7", "7.16", "7.17"):
        unit_eig = np.inf
        for _ in range(N_POINTS):
            p = int(r.integers(2, 5))
            theta, th0 = r.normal(size=p), r.normal(size=p)
            Hs = r.normal(size=(3, p))
            Ks = r.normal(size=(3, p))
            ths = [th0]
            for i in range(3):
                e = Hs[i] @ theta - Hs[i] @ ths[-1]
                worst = max(worst, abs(e - Hs[i] @ (theta - ths[-1])))  # (7.2)
                ths.append(ths[-1] + Ks[i] * e)
            Bm = [np.eye(p) - np.outer(Ks[i], Hs[i]) for i in range(3)]
            err = [theta - t for t in ths]
            worst = max(worst, np.max(np.abs(err[1] - Bm[0] @ err[0])))  # (7.3)
            worst = max(worst, np.max(np.abs(ths[2] - (th0 + Ks[0] * (Hs[0] @ err[0]) + Ks[1] * (Hs[1] @ err[1])))))
            A2 = Bm[1] @ Bm[0]
            worst = max(worst, np.max(np.abs(err[2] - A2 @ err[0])))  # (7.6)
            A2x = (np.eye(p) - np.outer(Ks[1], Hs[1]) - np.outer(Ks[0], Hs[0])
                   + np.outer(Ks[1], Hs[1]) @ np.outer(Ks[0], Hs[0]))
            worst = max(worst, np.max(np.abs(A2 - A2x)))  # (7.7)
            A3 = Bm[2] @ Bm[1] @ Bm[0]
            kh = [np.outer(Ks[i], Hs[i]) for i in range(3)]
            A3x = (np.eye(p) - kh[2] - kh[1] - kh[0] + kh[2] @ kh[1] + kh[2] @ kh[0] + kh[1] @ kh[0]
                   - kh[2] @ kh[1] @ kh[0])
            worst = max(worst, np.max(np.abs(A3 - A3x)), np.max(np.abs(err[3] - A3 @ err[0])))  # (7.17)
            ev = np.linalg.eigvals(Bm[0])
            unit_eig = min(unit_eig, np.min(np.abs(ev - 1)))
        ok = worst < 1e-9 and unit_eig < 1e-9
        extra = ""
        if which == "7.3":
            extra = (f"; B(k-1) = I - K h' always has eigenvalue 1 (min |lambda - 1| = {g(unit_eig)}; "
                     f"multiplicity p - 1 >= 1 since p = n + m >= 2; for p = 1 it can be 0)")
        return Result("verified" if ok else "fails",
                      f"{N_POINTS} random theta, theta_hat(k-1), three regressors and gains, p in 2..4 (seed "
                      f"36): e = h'theta_err (7.2), theta_err(k) = B theta_err (7.3), the two-step update "
                      f"(7.5), theta_err(k+1) = B(k)B(k-1)theta_err (7.6), the expansions (7.7) and (7.17); "
                      f"max residual {g(worst)}{extra}.")
    if which == "7.8":
        for _ in range(N_POINTS):
            H = r.normal(size=(2, 2))
            K0, K1 = r.normal(size=2), r.normal(size=2)
            h0, h1 = H
            A = (np.eye(2) - np.outer(K1, h1)) @ (np.eye(2) - np.outer(K0, h0))
            tr = (1 - K1 @ h1) + (1 - K0 @ h0) + (K0 @ h1) * (K1 @ h0)
            dt = (1 - K1 @ h1) * (1 - K0 @ h0)
            worst = max(worst, abs(np.trace(A) - tr), abs(np.linalg.det(A) - dt))
        return Result("verified" if worst < 1e-9 else "erratum",
                      f"{N_POINTS} random 2x2 cases (seed 36): trace and determinant of A(k, k-1) equal the "
                      f"printed coefficients of (7.8); max diff {g(worst)}.")
    if which.startswith("7.9"):
        # zero eigenvalues with h(k-1) = e1, h(k) = e2: K'(k-1)h(k-1) = k00, K'(k-1)h(k) = k01, ...
        def A_of(k00, k01, k10, k11):
            K0, K1 = np.array([k00, k01]), np.array([k10, k11])
            h0, h1 = np.eye(2)
            return (np.eye(2) - np.outer(K1, h1)) @ (np.eye(2) - np.outer(K0, h0))

        exA = A_of(1.0, 1.0, 1.0, 2.0)  # (7.9a) violated
        exB = A_of(2.0, 1.0, 1.0, 1.0)  # (7.9b), (7.9c), (7.9d) violated
        # both eigenvalues 0 <=> trace = det = 0 (eigvals of a nilpotent block carry sqrt(eps) errors)
        evA = max(abs(np.trace(exA)), abs(np.linalg.det(exA)))
        evB = max(abs(np.trace(exB)), abs(np.linalg.det(exB)))
        ok = evA < 1e-7 and evB < 1e-7
        # sufficiency: (7.9a-d) => A = 0
        for _ in range(N_POINTS):
            H = _rand_H(r, 2)
            Kin = np.linalg.inv(H)
            A = (np.eye(2) - np.outer(Kin[:, 1], H[1])) @ (np.eye(2) - np.outer(Kin[:, 0], H[0]))
            worst = max(worst, np.max(np.abs(A)))
        return Result("fails" if ok and worst < 1e-9 else "verified",
                      f"(7.9a-d) are called necessary for zero eigenvalues of (7.8); they are sufficient (with "
                      f"them A(k, k-1) = 0: {N_POINTS} random H2, max |A| = {g(worst)}, seed 36) but not "
                      f"necessary: with h(k-1) = [1, 0], h(k) = [0, 1], K(k-1) = [1, 1], K(k) = [1, 2] "
                      f"(7.9a, c, d violated) and K(k-1) = [2, 1], K(k) = [1, 1] (7.9b, c, d violated) both "
                      f"eigenvalues are 0 (max |trace|, |det| = {g(evA)}, {g(evB)}), though A != 0.  Zero "
                      f"eigenvalues only need det = trace = 0 in (7.8).  (7.9d) is not even necessary for "
                      f"A = 0: K(k-1) = [1, t], K(k) = [0, 1] with the same h give A = 0 for every t "
                      f"(t = 3: max |A| = {g(np.max(np.abs(A_of(1.0, 3.0, 0.0, 1.0))))}).",
                      input="h(k-1) = [1, 0], h(k) = [0, 1]; (i) K(k-1) = [1, 1], K(k) = [1, 2]; "
                            "(ii) K(k-1) = [2, 1], K(k) = [1, 1]",
                      printed_value="claimed necessary; (i) violates (7.9a, c, d), (ii) violates (7.9b, c, d)",
                      derived_value="both eigenvalues of A(k, k-1) are 0 in (i) and in (ii)")
    if which in ("7.10", "7.12", "7.14", "7.18", "7.20", "7.21"):
        from dualopt import error_free as _ef

        bad_sing = 0
        for _ in range(N_POINTS):
            p = int(r.integers(2, 7))
            H = _rand_H(r, p)
            Ks = np.linalg.solve(H, np.eye(p))  # column i = K(k-1+i) (7.20)
            worst = max(worst, np.max(np.abs(H @ Ks - np.eye(p))))  # (7.10), (7.18)
            # the implementation: dualopt.error_free's gains and error system
            worst = max(worst, np.max(np.abs(_ef.window_gains(H) - Ks)), np.max(np.abs(_ef.error_system(H))))
            A = np.eye(p)
            for i in range(p):
                A = (np.eye(p) - np.outer(Ks[:, i], H[i])) @ A
            worst = max(worst, np.max(np.abs(A)))  # (7.14), (7.17)/(7.18), (7.20)
            theta, th = r.normal(size=p), r.normal(size=p)
            ths = th.copy()
            for i in range(p):  # sequential (7.21)
                ths = ths + Ks[:, i] * (H[i] @ theta - H[i] @ ths)
            thb = th + sum(Ks[:, i] * (H[i] @ theta - H[i] @ th) for i in range(p))  # batch reading
            worst = max(worst, np.max(np.abs(ths - theta)), np.max(np.abs(thb - theta)))
            # singular H: the two systems H K = e1, H K = e2 cannot both be solved
            Hs_ = H.copy()
            Hs_[1] = 2 * Hs_[0]
            res = [np.linalg.norm(Hs_ @ np.linalg.lstsq(Hs_, np.eye(p)[:, i], rcond=None)[0] - np.eye(p)[:, i])
                   for i in (0, 1)]
            bad_sing += max(res) < 1e-9
        ok = worst < 1e-7 and bad_sing == 0
        return Result("verified" if ok else "fails",
                      f"{samp}: the gains K(k-1+i) = H^-1 e_(i+1) solve (7.10)/(7.18), make A = prod (I - K h') "
                      f"= 0 (7.14), and the (n+m)-step update (7.21) returns theta exactly (sequential "
                      f"a-priori errors or all errors with theta_hat(k-1): both); max residual {g(worst)}.  "
                      f"With a singular H the two systems H K = e1, H K = e2 are never both solvable "
                      f"({bad_sing} exceptions), so det H != 0 (7.12) is required.  (Printed (7.14) misplaces "
                      f"the bracket: '[I - H^-1 e2] h'(k)' must read 'I - H^-1 e2 h'(k) - ...'.)")
    if which == "7.13":
        yk1, uk1, yk, uk = sympy.symbols("y_km1 u_km1 y_k u_k", real=True)
        det_h2 = sympy.Matrix([[yk1, uk1], [yk, uk]]).det()  # H2 = [h'(k-1); h'(k)] of (7.10)
        singular_set = sympy.solve(det_h2, uk)  # the inputs u(k) that make H2 singular
        pr = printed_of("7.13")
        printed_is_singular = len(singular_set) == 1 and sympy.cancel(pr.rhs - singular_set[0]) == 0
        pt = {yk1: 1, uk1: 1, yk: 2, uk: 2}  # satisfies the printed relation
        d_at = det_h2.subs(pt)
        st = "erratum" if printed_is_singular and d_at == 0 else "verified"
        return Result(st,
                      f"det H2 = det [[y(k-1), u(k-1)], [y(k), u(k)]] = {sympy.sstr(det_h2)}; it vanishes "
                      f"exactly for u(k) = {sympy.sstr(singular_set)}, which is printed (7.13) "
                      f"({printed_is_singular}): the printed '=' states the singular case, the condition det "
                      "H2 != 0 (7.12) is u(k) != y(k) u(k-1)/y(k-1) (for y(k-1) != 0; if y(k-1) = 0 it is "
                      "y(k) u(k-1) != 0).",
                      input="y(k-1) = 1, u(k-1) = 1, y(k) = 2, u(k) = 2 (satisfies printed (7.13))",
                      printed_value="(7.13) holds", derived_value=f"det H2 = {d_at} (singular)")
    if which == "7.14lit":
        # (7.14) read literally: [I - H^-1 e2] h'(k) - H^-1 e1 h'(k-1) + H^-1 e2 h'(k) K(k-1) h'(k-1)
        lit_bad, corr, ill = 0.0, 0.0, 0
        for _ in range(N_POINTS):
            H = _rand_H(r, 2)
            Hi = np.linalg.inv(H)
            e1, e2 = np.eye(2)[:, :1], np.eye(2)[:, 1:]
            h0, h1 = H[0][None], H[1][None]  # h'(k-1), h'(k) as rows
            K0 = Hi[:, :1]  # K(k-1) = H^-1 e1 (7.10)
            corrected = np.eye(2) - Hi @ e2 @ h1 - Hi @ e1 @ h0 + Hi @ e2 @ h1 @ K0 @ h0
            A = (np.eye(2) - Hi[:, 1:] @ h1) @ (np.eye(2) - K0 @ h0)  # (7.7) with the gains (7.10)
            corr = max(corr, float(np.max(np.abs(corrected - A))), float(np.max(np.abs(A))))
            try:
                literal = (np.eye(2) - Hi @ e2) @ h1 - Hi @ e1 @ h0 + Hi @ e2 @ h1 @ K0 @ h0
                lit_bad = max(lit_bad, float(np.max(np.abs(literal - A))))
            except ValueError:  # (2x2 - 2x1) times 1x2 is not a matrix product
                ill += 1
        st = "erratum" if corr < 1e-9 and (ill == N_POINTS or lit_bad > 1e-6) else (
            "verified" if corr < 1e-9 else "fails")
        return Result(st,
                      f"{N_POINTS} random nonsingular H2 (seed 36): with the gains (7.10), I - H^-1 e2 h'(k) - "
                      f"H^-1 e1 h'(k-1) + H^-1 e2 h'(k) K(k-1) h'(k-1) equals the product (7.7) and is 0 "
                      f"(max {g(corr)}), so the claim A = 0 holds; the printed bracket '[I - H^-1 e2] h'(k)' "
                      f"read literally is not a matrix expression (I - H^-1 e2 subtracts a 2-vector from a 2x2 "
                      f"matrix and the product with h'(k) does not conform; {ill} of {N_POINTS} draws).",
                      input="H2 = [h'(k-1); h'(k)] nonsingular, K(k-1) = H^-1 e1, K(k) = H^-1 e2",
                      printed_value="[I - H^-1 e2] h'(k) - ...: not a 2x2 matrix (non-conforming product)",
                      derived_value="I - H^-1 e2 h'(k) - H^-1 e1 h'(k-1) + ... = 0")
    if which in ("7.22", "7.23", "7.24", "7.27"):
        ym2, ym1, y0, yp1, um1, u0, up1 = sympy.symbols("ym2 ym1 y0 yp1 um1 u0 up1", real=True)
        H3 = sympy.Matrix([[ym1, ym2, um1], [y0, ym1, u0], [yp1, y0, up1]])
        pr = um1 * (y0**2 - yp1 * ym1) - u0 * (y0 * ym1 - yp1 * ym2) + up1 * (ym1**2 - y0 * ym2)
        ok24 = sympy.expand(H3.det() - pr) == 0
        rr = sympy.Symbol("rr", positive=True)
        case2 = {ym2: ym1 / rr, y0: rr * ym1}  # y(k-1)/y(k) = y(k-2)/y(k-1)
        d2 = sympy.factor(sympy.expand(H3.det().subs(case2)))
        d2y = sympy.simplify(d2.subs(yp1, y0.subs(case2) ** 2 / ym1))
        two = sympy.Matrix([[ym1, ym2, um1], [y0, ym1, u0]]).subs(case2)
        rank1 = sympy.simplify(two.subs(u0, y0.subs(case2) * um1 / ym1).rank()) == 1
        ok = ok24 and d2y == 0 and rank1
        return Result("verified" if ok else "erratum",
                      f"symbolic: cofactor expansion of det H3 along the u column is printed (7.24) ({ok24}); in "
                      f"case (2), y(k) = r y(k-1), y(k-1) = r y(k-2): det H3 = {sympy.sstr(d2)}, which vanishes "
                      f"for y(k+1) = y(k)^2/y(k-1) whatever the inputs ((7.23), (7.27)), and the first two rows "
                      f"are dependent iff u(k) = y(k)u(k-1)/y(k-1) = y(k-1)u(k-1)/y(k-2) ((7.22); the two "
                      f"printed values coincide in case (2)): {rank1}.")
    raise KeyError(which)


@check("condition_number")
def condition_number(which):
    def N_of(S):
        m, n = S.shape
        return sum(abs(np.linalg.det(S[:, j:j + m])) > 1e-12 for j in range(n - m + 1))

    r = rng(37)
    if which == "note1":
        worst = 0
        for _ in range(N_POINTS):
            n = int(r.integers(2, 7))
            m = int(r.integers(1, n + 1))
            S = r.normal(size=(m, n))
            worst = max(worst, N_of(S) - (n - m + 1))
        return Result("verified" if worst == 0 else "fails",
                      f"{N_POINTS} random Gaussian m x n matrices (n in 2..6, m <= n; seed 37): N never exceeds "
                      f"n - m + 1 (the number of adjacent-column m x m blocks) and equals it generically "
                      f"(max N - (n - m + 1) = {worst}).")
    if which == "ex5":
        a, b, x, y = sympy.symbols("a b x y", real=True)
        S2 = sympy.Matrix([[a, b, b], [a, x, b], [a, y, x]])
        S1 = sympy.Matrix([[a, a, b], [a, a, x], [a, a, y]])
        ok = sympy.factor(S2.det()) == sympy.factor(a * (x - b) ** 2) and S1.det() == 0
        return Result("verified" if ok else "erratum",
                      f"symbolic: Det(S1) = 0 and Det(S2) = a (x - b)^2 in Example 5: {ok}.")
    # Theorem 7.1
    S = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    found = N_of(S) == 0 and np.linalg.matrix_rank(S) == 2
    fwd_bad = 0
    for _ in range(N_POINTS):
        n = int(r.integers(2, 6))
        m = int(r.integers(1, n + 1))
        Sx = r.normal(size=(m, n))
        Sx[r.random(size=Sx.shape) < 0.4] = 0
        if N_of(Sx) > 0 and np.linalg.matrix_rank(Sx) < m:
            fwd_bad += 1
    return Result("fails" if found and fwd_bad == 0 else "verified",
                  f"'N != 0 => independent' holds ({N_POINTS} random sparse matrices, seed 37: {fwd_bad} "
                  f"exceptions), but 'otherwise (N = 0) dependent' fails because N counts only adjacent-column "
                  f"blocks.  Holds if N counts all m x m minors (any m columns), as the proof does.",
                  input="S = [[1, 0, 0], [0, 0, 1]] (m = 2, n = 3)",
                  printed_value="N = 0, so 'linearly dependent'", derived_value="rank S = 2: independent")


@check("uc_7_25")
def uc_7_25(which=""):
    Cz = _P.Cz
    delta = SYMBOLS["delta"]
    uc = parse("(y_ref - Cz)/b1")
    ok = sympy.cancel(uc - parse("-(Cz - y_ref)/b1")) == 0
    yh = b1 * (uc + delta) + Cz
    ok2 = sympy.cancel(yh - (y_ref + b1 * delta)) == 0
    return Result("verified" if ok and ok2 else "erratum",
                  f"symbolic: u_c of (7.25) is the one-step-ahead law (4.10)/(3.12) ({ok}); y_hat(k+1) = "
                  f"b1 (u_c + delta) + C'z = y* + b1 delta (7.26) ({ok2}).")


@check("not_checkable")
def not_checkable(reason):
    return Result("not-checkable", reason.replace("_", " ") if " " not in reason else reason)



