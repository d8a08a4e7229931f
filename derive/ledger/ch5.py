"""Ledger checks of Chapter 5 (the least-squares dual law); registered in :data:`derive.ledger.common.CHECKS`."""

from __future__ import annotations

import numpy as np
import sympy
from sympy import Rational as R

from .. import printed as _P
from ..symbols import P_bb, Pbc_z, alpha, b1, free_err, lam, u, y_ref, zPccz
from .common import N_POINTS, Result, check, g, rng, s_compare
from .transcription import SYMBOLS, parse


@check("rls_inverse")
def rls_inverse():
    r = rng(30)
    worst = 0.0
    for _ in range(N_POINTS):
        p = int(r.integers(1, 5))
        A = r.normal(size=(p, p))
        P = A @ A.T + 0.1 * np.eye(p)
        h = r.normal(size=p)
        Pk = P - np.outer(P @ h, P @ h) / (1 + h @ P @ h)  # ch. 5 update
        worst = max(worst, np.max(np.abs(np.linalg.inv(Pk) - np.linalg.inv(P) - np.outer(h, h))))
    return Result("verified" if worst < 1e-7 else "fails",
                  f"{N_POINTS} random SPD P, h (seed 30): the section 5.1 update (minus sign) satisfies "
                  f"P(k)^-1 = P(k-1)^-1 + h h' (5.2); max diff {g(worst)}.")


@check("wittenmark")
def wittenmark():
    res = s_compare("(5.8) P_bb(k) first form")
    res2 = s_compare("(5.8) P_bb(k) second form")
    r = rng(31)
    worst = np.inf
    for _ in range(2000):
        p = int(r.integers(2, 6))
        A = r.normal(size=(p, p)) * r.uniform(0.1, 10)
        P = A @ A.T + 1e-9 * np.eye(p)
        z = r.normal(size=p - 1) * r.uniform(0.1, 10)
        num = P[0, 0] * (1 + z @ P[1:, 1:] @ z) - (P[1:, 0] @ z) ** 2
        worst = min(worst, num / P[0, 0])
    ok = res.status == res2.status == "verified" and worst > 0
    return Result("verified" if ok else "fails",
                  f"both printed forms equal P_bb(k) of the least-squares update (S's comparison, "
                  f"symbolic); 'the numerator is always positive': over 2000 random SPD P (p in 2..5, "
                  f"scales 0.1..10) and z (seed 31), min numerator/P_bb = {g(worst)} > 0 (it is >= 1: "
                  f"P_bb z'P_cc z >= (P_bc'z)^2 by the Schur complement).")


@check("ls_bracket")
def ls_bracket():
    """(5.18) printed vs derived bracket and the uniqueness claim after (5.13)."""
    from dualopt._generated import dual_ls as dl

    res = s_compare("(5.18) u_zero")
    r = rng(32)
    N = 2000
    bad_d, bad_p, multi, tested = 0, 0, 0, 0
    for _ in range(N):
        p = 3
        A = r.normal(size=(p, p))
        P = A @ A.T + 0.05 * np.eye(p)
        z = r.normal(size=p - 1)
        Pbb, pbz, zpz = P[0, 0], P[1:, 0] @ z, z @ P[1:, 1:] @ z
        bb, fe = r.uniform(0.2, 2) * r.choice([-1, 1]), r.uniform(-3, 3)
        al, la = 10 ** r.uniform(-2, 0.5), 10 ** r.uniform(-1, 2.5)
        upol, uzero = dl.bounds(bb, fe, al, la, Pbb, pbz, zpz)
        tested += 1
        f = lambda x: dl.dcost(x, bb, fe, al, la, Pbb, pbz, zpz)  # noqa: E731
        if f(upol) * f(uzero) > 0:
            bad_d += 1
        w = 1 + zpz
        gsq = Pbb * (np.sqrt(la * Pbb / al) - w) + pbz**2
        if gsq > 0:
            up = np.sign(upol) * np.sqrt(gsq)
            if f(upol) * f(up) > 0:
                bad_p += 1
        rts = np.roots(np.array(dl.quintic(bb, fe, al, la, Pbb, pbz, zpz), float))
        nreal = int(np.sum(np.abs(rts.imag) < 1e-9))
        multi += nreal > 1
    st = "erratum" if res.status == "erratum" and bad_d == 0 else "fails"
    return Result(st,
                  f"{res.detail}  Sampling {N} random SPD P (3x3), z, b1, free_err, alpha in 10^[-2, 0.5], "
                  f"lam in 10^[-1, 2.5] (seed 32): the derived pair (u_pol, u_zero) of "
                  f"dualopt._generated.dual_ls.bounds brackets a root of (5.12) in all draws ({bad_d} "
                  f"failures); the printed u_zero fails to bracket in {bad_p} draws.  The claim after (5.13) "
                  f"'one and only one real solution of (5.13)' is not true of the quintic itself: {multi} "
                  f"draws had more than one real root (uniqueness is only within the bracket).",
                  input=res.input, printed_value=res.printed_value, derived_value=res.derived_value)


@check("sym5")
def sym5(name):
    """Small symbolic / numeric identities of chapter 5."""
    Cz = _P.Cz
    if name == "5.6a":
        r = rng(28)
        worst = 0.0
        for _ in range(N_POINTS):
            p = int(r.integers(1, 5))
            A = r.normal(size=(p, p))
            P = A @ A.T + 0.1 * np.eye(p)
            h = r.normal(size=p)
            Pk = P - np.outer(P @ h, P @ h) / (1 + h @ P @ h)
            v55 = -np.linalg.det(P) / np.linalg.det(Pk)
            worst = max(worst, abs(v55 + (1 + h @ P @ h)) / (1 + h @ P @ h))
        return Result("verified" if worst < 1e-8 else "fails",
                      f"{N_POINTS} random SPD P, h (seed 28): -det P(k-1)/det P(k) = -(1 + h'P h) (matrix "
                      f"determinant lemma); max rel. diff {g(worst)}.")
    if name == "5.6b":
        pr = parse("-P_bb*u**2 - 2*Pbc_z*u - zPccz")
        de = -(1 + P_bb * u**2 + 2 * Pbc_z * u + zPccz)
        diff = sympy.expand(pr - de)
        return Result("erratum" if diff != 0 else "verified",
                      f"symbolic: printed (5.6b) - (-(1 + h'Ph)) = {diff}: the constant -1 of (5.6a) is "
                      "dropped (harmless for the minimiser, but not an equality).",
                      input="u = 0, z = 0", printed_value="0", derived_value="-1")
    if name == "5.14":
        gm = SYMBOLS["gamma"]
        hPh1 = 1 + P_bb * u**2 + 2 * Pbc_z * u + zPccz
        pr = parse("1 + zPccz + (gamma**2 - Pbc_z**2)/P_bb").subs(gm, P_bb * u + Pbc_z)
        ok = sympy.cancel(pr - hPh1) == 0
        return Result("verified" if ok else "erratum",
                      f"symbolic: with gamma = P_bb u + P_bc'z (5.14), 1 + h'Ph = 1 + z'P_cc z + (gamma^2 - "
                      f"(P_bc'z)^2)/P_bb (the 'Notice that' identity after (5.16)): {ok}.")
    if name == "5.16":
        from ..topics import derive_dual_ls

        dV = sympy.diff(derive_dual_ls().inputs[0], u) / 2
        gm = P_bb * u + Pbc_z
        hP = 1 + P_bb * u**2 + 2 * Pbc_z * u + zPccz
        pr = (b1**2 * u + b1 * Cz - b1 * y_ref - alpha * Pbc_z / P_bb) + alpha * gm / P_bb - lam * gm / hP**2
        ok = sympy.cancel(pr - dV.subs(free_err, Cz - y_ref)) == 0
        return Result("verified" if ok else "erratum", f"symbolic: printed (5.16) = (1/2) dV/du of (5.11): {ok}.")
    if name == "5.17":
        from ..topics import derive_dual_ls

        ls = derive_dual_ls()
        dV = (sympy.diff(ls.inputs[0], u) / 2).subs(free_err, Cz - y_ref)
        upol = -(b1 * Cz - b1 * y_ref - alpha * Pbc_z / P_bb) / b1**2
        gm = P_bb * u + Pbc_z
        hP = 1 + P_bb * u**2 + 2 * Pbc_z * u + zPccz
        printed = 1 + (alpha * gm * hP**2 - lam * P_bb * gm) / (hP**2 * (u - upol) * P_bb)
        derived = 1 + (alpha * gm * hP**2 - lam * P_bb * gm) / (hP**2 * b1**2 * (u - upol) * P_bb)
        ok_d = sympy.cancel(derived * b1**2 * (u - upol) - dV) == 0
        pt = {b1: R(2), Cz: R(1), y_ref: R(0), alpha: R(1, 10), lam: R(1), P_bb: R(1), Pbc_z: R(1, 2),
              zPccz: R(1)}
        # a root of (5.12) at this point
        f = sympy.lambdify(u, dV.subs(pt))
        from scipy.optimize import brentq

        grid = np.linspace(-5, 5, 2001)
        vals = np.array([f(x) for x in grid])
        i = int(np.nonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[0][0])
        root = brentq(f, grid[i], grid[i + 1], xtol=1e-14)
        pv = float(printed.subs(pt).subs(u, root))
        dv = float(derived.subs(pt).subs(u, root))
        return Result("erratum" if ok_d and abs(pv) > 1e-6 else "verified",
                      f"symbolic: dividing (5.16) by b1^2 (u - u_pol) gives 1 + [alpha gamma (1+h'Ph)^2 - lam "
                      f"P_bb gamma]/[(1+h'Ph)^2 b1^2 (u - u_pol) P_bb] ({ok_d}); printed omits b1^2 (cf. "
                      f"(4.15), which has it), so its zeros are not the roots of (5.12) unless b1^2 = 1.",
                      input="b1 = 2, C'z = 1, y* = 0, alpha = 0.1, lam = 1, P_bb = 1, P_bc'z = 0.5, "
                            f"z'P_cc z = 1, u = {g(root)} (a root of (5.12))",
                      printed_value=g(pv), derived_value=g(dv))
    raise KeyError(name)
