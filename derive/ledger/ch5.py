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
    from dualopt.estimators import RecursiveLeastSquares

    r = rng(30)
    worst = 0.0
    for _ in range(N_POINTS):
        p = int(r.integers(1, 5))
        A = r.normal(size=(p, p))
        P = A @ A.T + 0.1 * np.eye(p)
        h = r.normal(size=p)
        est = RecursiveLeastSquares(P0=P)
        Pk = est.update(est.init(np.zeros((1, p))), h[None], np.zeros(1)).state.P[0]  # section 5.1 update
        worst = max(worst, np.max(np.abs(np.linalg.inv(Pk) - np.linalg.inv(P) - np.outer(h, h))))
    return Result("verified" if worst < 1e-7 else "fails",
                  f"{N_POINTS} random SPD P, h (seed 30): the update of dualopt's RecursiveLeastSquares "
                  f"(section 5.1, minus sign) satisfies P(k)^-1 = P(k-1)^-1 + h h' (5.2); max diff {g(worst)}.")


@check("wittenmark")
def wittenmark():
    """(5.8): both printed forms and the generated P_bb(k) against the matrix update of P."""
    from dualopt._generated import closed_forms as cf

    from .. import printed as _P

    forms = [sympy.lambdify((u, P_bb, Pbc_z, zPccz), _P.PRINTED[f"(5.8) P_bb(k) {w} form"], "numpy")
             for w in ("first", "second")]
    r = rng(31)
    worst_forms, worst_impl, worst_num = 0.0, 0.0, np.inf
    for _ in range(2000):
        p = int(r.integers(2, 6))
        A = r.normal(size=(p, p)) * r.uniform(0.1, 10)
        P = A @ A.T + 1e-9 * np.eye(p)
        z = r.normal(size=p - 1) * r.uniform(0.1, 10)
        uu = r.normal() * 3
        h = np.r_[uu, z]  # b1 first: P = [[P_bb, P_bc'], [P_bc, P_cc]]
        Pk = P - np.outer(P @ h, P @ h) / (1 + h @ P @ h)  # the least-squares update (2.6'), (5.2)
        args = (uu, P[0, 0], P[1:, 0] @ z, z @ P[1:, 1:] @ z)
        scale = max(1.0, abs(Pk[0, 0]), P[0, 0])
        worst_forms = max(worst_forms, *(abs(f(*args) - Pk[0, 0]) / scale for f in forms))
        worst_impl = max(worst_impl, abs(float(cf.wittenmark_P_next(*args)) - Pk[0, 0]) / scale)
        num = P[0, 0] * (1 + args[3]) - args[2] ** 2
        worst_num = min(worst_num, num / P[0, 0])
    ok = worst_forms < 1e-8 and worst_impl < 1e-8 and worst_num > 0
    return Result("verified" if ok else "erratum",
                  f"2000 random SPD P (p in 2..5, scales 0.1..10), z and u (seed 31): P_bb(k) = [P(k)]_bb of "
                  f"the matrix update P(k) = P - P h h'P/(1 + h'P h) with h = [u(k-1), z] equals both printed "
                  f"forms (max rel. diff {g(worst_forms)}) and generated closed_forms.wittenmark_P_next "
                  f"(max rel. diff {g(worst_impl)}); 'the numerator is always positive': min "
                  f"numerator/P_bb = {g(worst_num)} > 0 (it is >= 1: P_bb z'P_cc z >= (P_bc'z)^2 by the "
                  f"Schur complement).")


def _ls_draws(seed, N):
    """Random (b1, free_err, alpha, lam, P_bb, P_bc'z, z'P_cc z) of the least-squares dual law."""
    r = rng(seed)
    for _ in range(N):
        A = r.normal(size=(3, 3))
        P = A @ A.T + 0.05 * np.eye(3)
        z = r.normal(size=2)
        bb, fe = r.uniform(0.2, 2) * r.choice([-1, 1]), r.uniform(-3, 3)
        al, la = 10 ** r.uniform(-2, 0.5), 10 ** r.uniform(-1, 2.5)
        yield bb, fe, al, la, P[0, 0], P[1:, 0] @ z, z @ P[1:, 1:] @ z


@check("ls_bracket")
def ls_bracket():
    """(5.18): printed vs derived bracket end u_zero; the derived pair brackets a root of (5.12)."""
    from dualopt._generated import dual_ls as dl

    res = s_compare("(5.18) u_zero")
    N = 2000
    bad_d, bad_p = 0, 0
    for args in _ls_draws(32, N):
        bb, fe, al, la, Pbb, pbz, zpz = args
        upol, uzero = dl.bounds(*args)
        f = lambda x: dl.dcost(x, *args)  # noqa: E731
        if f(upol) * f(uzero) > 0:
            bad_d += 1
        gsq = Pbb * (np.sqrt(la * Pbb / al) - (1 + zpz)) + pbz**2
        if gsq > 0 and f(upol) * f(np.sign(upol) * np.sqrt(gsq)) > 0:
            bad_p += 1
    st = "erratum" if res.status == "erratum" and bad_d == 0 and bad_p > 0 else (
        "verified" if res.status == "verified" and bad_d == 0 else "fails")
    return Result(st,
                  f"{res.detail}  Sampling {N} random SPD P (3x3), z, b1, free_err, alpha in 10^[-2, 0.5], "
                  f"lam in 10^[-1, 2.5] (seed 32): the derived pair (u_pol, u_zero) of "
                  f"dualopt._generated.dual_ls.bounds brackets a root of (5.12) in all draws ({bad_d} "
                  f"failures); the printed u_zero fails to bracket in {bad_p} draws.",
                  input=res.input, printed_value=res.printed_value, derived_value=res.derived_value)


@check("ls_quintic_unique")
def ls_quintic_unique():
    """The claim after (5.13): 'one and only one real solution' -- of the quintic, and in the bracket.

    Status ``fails`` when the quintic has several real roots in some draws while
    exactly one lies in the derived bracket [u_pol, u_zero] in every draw (the
    condition under which the claim holds); ``condition-violated`` (not a ledger
    status, so it shows as a mismatch) if the bracket also fails.
    """
    from dualopt._generated import dual_ls as dl

    N = 2000
    multi, bad_in, ex = 0, 0, None
    for args in _ls_draws(32, N):
        rts = np.roots(np.asarray(dl.quintic(*args), float))
        rts = rts[np.abs(rts.imag) < 1e-9].real
        lo, hi = sorted(float(v) for v in dl.bounds(*args))
        tol = 1e-9 * (1 + abs(lo) + abs(hi))
        inside = int(np.sum((rts >= lo - tol) & (rts <= hi + tol)))
        if rts.size > 1:
            multi += 1
            if ex is None and inside == 1:
                ex = (args, np.sort(rts), (lo, hi))
        bad_in += inside != 1
    st = ("verified" if multi == 0 and bad_in == 0 else "fails" if bad_in == 0 else "condition-violated")
    detail = (f"{N} random SPD P (3x3), z, b1, free_err, alpha in 10^[-2, 0.5], lam in 10^[-1, 2.5] (seed "
              f"32), real roots of generated dual_ls.quintic (5.13): {multi} draws ({100 * multi / N:.0f}%) "
              f"have more than one real root, so 'one and only one real solution of (5.13)' is false of the "
              f"quintic; exactly one real root lies in the derived bracket [u_pol, u_zero] of "
              f"dual_ls.bounds in every draw ({bad_in} failures).")
    if ex is None:
        return Result(st, detail)
    args, rts, (lo, hi) = ex
    return Result(st, detail,
                  input="b1, free_err, alpha, lam, P_bb, P_bc'z, z'P_cc z = " + g(args),
                  printed_value=f"claimed one real root; real roots {g(rts)}",
                  derived_value=f"one of them in the bracket [{g(lo)}, {g(hi)}]")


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
