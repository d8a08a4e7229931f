"""The derivations: each per-step cost of the thesis stated in sympy, everything
else derived from it.

Every ``derive_<topic>()`` returns a :class:`derive.codegen.Module` whose
functions become ``dualopt/_generated/<topic>.py`` (and C functions in
``dualopt_generated.c``).  ``Module.inputs`` holds the cost expressions that
were *stated*; their srepr is hashed into the header of the emitted files.
Nothing here copies a printed result: printed formulas live in
:mod:`derive.printed` and are only ever compared against what is derived here.

Derivations stay cheap (``diff``, ``cancel``, ``Poly``, linear ``solve``); no
``simplify`` on large expressions, so ``python -m derive --check`` takes a few
seconds.
"""

from __future__ import annotations

from functools import lru_cache

import sympy
from sympy import Max, Poly, Rational, cancel, diff, expand, solve, sqrt

from . import symbols as S
from .codegen import Func, Module
from .golden_conditioning import compensated_learning_bound, one_fraction, powers_of_shift, record, shifted
from .symbols import (
    Cz_m,
    Cz_p,
    M,
    P_bb,
    Pbc_z,
    alpha,
    b1,
    b1_m,
    b1_p,
    free_err,
    lam,
    ratio_inf,
    rho,
    signed,
    s0,
    s1,
    u,
    u_m,
    u_p,
    y_ref,
    zPccz,
)

__all__ = ["TOPICS", "PYTHON_ONLY", "derive_all", "derive_python_only", "poly_coeffs", "learning_bound"]

_LATEX_NAMES = {
    lam: r"\lambda",
    alpha: r"\alpha",
    free_err: r"\epsilon",
    P_bb: r"P_{bb}",
    Pbc_z: r"g",
    zPccz: r"c",
    Cz_p: r"\hat{C}^T z_p",
    Cz_m: r"\hat{C}^T z_m",
    y_ref: r"y^*",
    b1_p: r"b_1",
    b1_m: r"\hat{b}_1",
    u_p: r"u_p",
    u_m: r"u_m",
}


def L(e) -> str:
    """LaTeX with the docstring notation: epsilon = free_err, g = Pbc_z, c = zPccz."""
    return sympy.latex(e, symbol_names=_LATEX_NAMES)


# --------------------------------------------------------------------------- helpers


def poly_coeffs(expr: sympy.Expr, degree: int, var: sympy.Symbol = u) -> tuple:
    """Coefficients of the polynomial ``cancel(expr)`` in ``var``, highest first.

    Raises if ``expr`` is not a polynomial of exactly ``degree`` in ``var``.
    """
    q = cancel(expr)
    num, den = sympy.fraction(q)
    assert not den.has(var), f"not a polynomial in {var}: denominator {den}"
    p = Poly(expand(num), var)
    assert p.degree() == degree, f"expected degree {degree}, got {p.degree()}"
    return tuple(sympy.expand(c / den) for c in p.all_coeffs())


def unique_linear_root(expr: sympy.Expr, var: sympy.Symbol = u) -> sympy.Expr:
    """The single root of an expression that is affine in ``var``."""
    sols = solve(expr, var, dict=False)
    assert len(sols) == 1, sols
    return sympy.factor(sols[0])


def quadratic_coeffs(V: sympy.Expr, var: sympy.Symbol = u) -> tuple:
    """``(q2, q1, q0)`` with ``V = q2 var**2 + q1 var + q0``."""
    p = Poly(expand(V), var)
    assert p.degree() == 2, p.degree()
    return tuple(sympy.factor_terms(c) for c in p.all_coeffs())


def _pick_positive(sols, probe: dict) -> sympy.Expr:
    """Of candidate roots, the one that is positive at ``probe``."""
    good = [r for r in sols if r.subs(probe) > 0]
    assert len(good) == 1, (sols, probe)
    return good[0]


@lru_cache(maxsize=None)
def learning_bound_square() -> sympy.Expr:
    r"""The nonzero real stationary point of the learning term, squared.

    The learning part of the projection-type costs,
    :math:`V_1 = \alpha u^2 + \lambda/(M + u^2)` (4.13), depends on u only through
    :math:`s = u^2`, and :math:`dV_1/du = 2u\, dV_1/ds`.  Dividing
    :math:`dV_1/ds = \alpha - \lambda/(M+s)^2` by :math:`\alpha` and writing
    :math:`\rho = \lambda/\alpha`:  :math:`1 - \rho/(M+s)^2 = 0`.  Of the two
    roots :math:`s = -M \pm \sqrt\rho` only the ``+`` one can be >= 0.
    Returns that root as a function of ``rho`` and ``M``.
    """
    ss = S.s
    V1s = ss + rho / (M + ss)  # V_1/alpha as a function of s = u**2, (4.13)
    sols = solve(diff(V1s, ss), ss)
    return _pick_positive(sols, {M: 1, rho: 4})


#: Why the learning bounds are emitted in the form of :func:`derive.golden_conditioning.compensated_learning_bound`.
_LEARNING_THRESHOLD_WHY = ("sqrt(lam/alpha) - M as (lam - alpha M**2)/(sqrt(lam alpha) + alpha M), the numerator "
                           "from exact products (near the learning threshold)")


def learning_bound(u_c: sympy.Expr) -> sympy.Expr:
    """u_l of (4.11) / (6.16)-(6.19): sign(u_c) sqrt(max(sqrt(lam/alpha) - M, 0))."""
    r = learning_bound_square().subs(rho, ratio_inf(lam, alpha))
    return signed(u_c, sqrt(Max(r, 0)))


# --------------------------------------------------------------------------- notes

_ALPHA0_NOTE = r"""``alpha = 0`` is handled explicitly: ``lam/alpha`` is read as its limit
``alpha -> 0+``, i.e. ``+inf`` when ``lam > 0`` (the learning term
:math:`\lambda/(M+u^2)` keeps decreasing, so the bound is at infinity:
``u_l = sign(u_c) * inf``) and ``0`` when ``lam = alpha = 0`` (no learning term:
``u_l = 0``).  When ``u_c = 0`` (``free_err = 0``), ``u_l = 0`` exactly (also for
``alpha = 0``: the sign factor never forms ``0 * inf``); the cost is then even in
u and, if ``sqrt(lam/alpha) > M``, the caller must pick the sign of the root.
``b1 = 0`` (excluded by assumption A3) gives a non-finite ``u_c``; callers
check it first."""


_ALPHA0_NOTE_LS = r"""``alpha = 0`` is handled explicitly: ``lam/alpha`` is read as its limit
``alpha -> 0+`` (``+inf`` when ``lam > 0``, giving ``u_zero = sign(gamma_pol) * inf``;
``0`` when ``lam = alpha = 0``, giving ``gamma*^2 < 0`` and ``u_zero = -Pbc_z/P_bb``).
When ``gamma_pol = 0`` the sign factor is exactly 0 (never ``0 * inf``) and
``u_zero = -Pbc_z/P_bb = u_pol``.  ``b1 = 0`` (A3) or ``P_bb <= 0`` (P not
positive definite) give non-finite values; callers check them first."""


# --------------------------------------------------------------------------- (3.14), (4.4)


@lru_cache(maxsize=None)
def derive_dual_projection() -> Module:
    D = M + u**2  # 1 + h'h = 1 + z'z + u**2, (3.16)
    Vc = (b1 * u + free_err) ** 2  # (3.15), (4.12)
    V1 = alpha * u**2 + lam / D  # (4.13)
    V = Vc + V1  # (3.14) = (4.4) = (4.14)
    dV = diff(V, u)  # 2 x (4.8)
    d2V = diff(V, u, 2)
    quint = poly_coeffs(dV * D**2 / 2, 5)  # (3.22) = (4.9)
    u_c = unique_linear_root(diff(Vc, u))  # (4.10)
    u_l = learning_bound(u_c)  # (4.11)
    args = (b1, free_err, alpha, lam, M)
    uargs = (u,) + args
    poly_txt = " + ".join(f"c_{5 - i} u^{5 - i}" for i in range(6))
    funcs = (
        Func(
            "cost", uargs, "scalar", (V,),
            "Projection dual cost V(u).", "(3.14)-(3.16), (4.4)",
            (f"V(u) = {L(V)}",),
            returns=(("V", "Cost value."),),
        ),
        Func(
            "dcost", uargs, "scalar", (dV,),
            "Exact derivative dV/du of the projection dual cost.", "(4.8), (3.21)",
            (f"\\frac{{dV}}{{du}} = {L(dV)}",),
            notes="Equals 2 x the left side of (4.8).",
            returns=(("dV", "dV/du."),),
        ),
        Func(
            "d2cost", uargs, "scalar", (d2V,),
            "Second derivative d2V/du2 of the projection dual cost.", "(4.4)",
            (f"\\frac{{d^2V}}{{du^2}} = {L(d2V)}",),
            returns=(("d2V", "d2V/du2."),),
        ),
        Func(
            "quintic", args, "poly", quint,
            "Stationarity quintic of the projection dual cost.", "(3.22) = (4.9)",
            (f"{poly_txt} = \\frac{{1}}{{2}}\\frac{{dV}}{{du}}\\,(M + u^2)^2",)
            + tuple(f"c_{5 - i} = {L(c)}" for i, c in enumerate(quint)),
            notes=(
                "Normalisation: the polynomial is exactly dV/du * (M + u**2)**2 / 2,\n"
                "so its real roots are the stationary points of V (M + u**2 >= 1).\n"
                "The u**1 coefficient is M**2 (b1**2 + alpha) - lam; printed (4.9)\n"
                "multiplies lam by M**2 as well (erratum, see derive/PRINTED_VS_DERIVED.md)."
            ),
            returns=(("coeffs", "Coefficients [c5, c4, c3, c2, c1, c0]."),),
        ),
        Func(
            "bounds", args, "tuple",
            compensated_learning_bound("dual_projection", "bounds", (u_c, u_l), _LEARNING_THRESHOLD_WHY),
            "Bracket (u_c, u_l) of Lemma 1 for the projection dual law.",
            "(4.10), (4.11)",
            (f"u_c = {L(u_c)}", f"u_l = {L(u_l)}"),
            notes=(
                "u_c minimises V_c (4.12); u_l is the real nonzero stationary point of\n"
                "V_1 (4.13) with the sign of u_c (0 when sqrt(lam/alpha) <= M).  V' has\n"
                "opposite signs (or a zero) at u_c and u_l, and for alpha > 0 every\n"
                "stationary point with the sign of u_c, hence the minimiser, lies\n"
                "between them.\n\n" + _ALPHA0_NOTE
            ),
            returns=(("u_c", "Pole of (4.15): one-step-ahead input (4.10)."),
                     ("u_l", "Learning bound (4.11).")),
        ),
    )
    return Module(
        "dual_projection",
        "derive.topics.derive_dual_projection",
        "Projection-estimator dual cost (3.14)-(3.22), (4.4)-(4.15).",
        "V(u) = (b1 u + free_err)**2 + alpha u**2 + lam / (M + u**2), with\n"
        "free_err = C_hat'z - y*(k) and M = 1 + z'z.",
        (V, Vc, V1),
        funcs,
    )


# --------------------------------------------------------------------------- (5.11)


@lru_cache(maxsize=None)
def derive_dual_ls() -> Module:
    w = 1 + zPccz  # the "M" of (5.18)
    D = P_bb * u**2 + 2 * Pbc_z * u + w  # 1 + h'Ph with h = insert(z, n, u)
    Vc = (b1 * u + free_err) ** 2
    V = Vc + alpha * u**2 + lam / D  # (5.11)
    dV = diff(V, u)  # 2 x (5.12)
    d2V = diff(V, u, 2)
    quint = poly_coeffs(dV * D**2 / 2, 5)  # (5.13)
    # bounds (5.14)-(5.18)
    g = sympy.Symbol("gamma", real=True)
    gamma = P_bb * u + Pbc_z  # (5.14)
    zero_part = gamma * (alpha / P_bb - lam / D**2)  # second part of (5.16)
    pole_part = cancel(dV / 2 - zero_part)  # first bracket of (5.16)
    assert Poly(pole_part, u).degree() == 1
    u_pol = unique_linear_root(pole_part)  # (5.15)
    u_gamma0 = unique_linear_root(gamma)  # gamma = 0: first case of (5.18)
    Dg = expand(D.subs(u, (g - Pbc_z) / P_bb))  # 1 + h'Ph in terms of gamma
    assert not Dg.coeff(g, 1).has(g) and expand(Dg.coeff(g, 1)) == 0
    t = sympy.Symbol("t", real=True)
    # alpha/P_bb - lam/D**2 = 0  <=>  D = sqrt(rho P_bb), rho = lam/alpha (D > 0)
    gsq = solve(Dg.subs(g**2, t) - sqrt(rho * P_bb), t)
    assert len(gsq) == 1
    gsq = gsq[0].subs(rho, ratio_inf(lam, alpha))
    gamma_pol = sympy.factor(gamma.subs(u, u_pol))
    u_zero = (signed(gamma_pol, sqrt(Max(gsq, 0))) - Pbc_z) / P_bb  # (5.18), derived
    assert sympy.simplify(u_zero.subs(Max(gsq, 0), 0).replace(signed, lambda a, x: 0)
                          - u_gamma0) == 0
    args = (b1, free_err, alpha, lam, P_bb, Pbc_z, zPccz)
    uargs = (u,) + args
    funcs = (
        Func(
            "cost", uargs, "scalar", (V,),
            "Least-squares dual cost V(u).", "(5.11)",
            (f"V(u) = {L(V)}",),
            notes="1 + h'P h = P_bb u**2 + 2 Pbc_z u + 1 + zPccz for h = insert(z, n, u).",
            returns=(("V", "Cost value."),),
        ),
        Func(
            "dcost", uargs, "scalar", (dV,),
            "Exact derivative dV/du of the least-squares dual cost.", "(5.12)",
            (f"\\frac{{dV}}{{du}} = {L(dV)}",),
            notes="Equals 2 x the left side of (5.12).",
            returns=(("dV", "dV/du."),),
        ),
        Func(
            "d2cost", uargs, "scalar", (d2V,),
            "Second derivative of the least-squares dual cost.", "(5.11)",
            (f"\\frac{{d^2V}}{{du^2}} = {L(d2V)}",),
            returns=(("d2V", "d2V/du2."),),
        ),
        Func(
            "quintic", args, "poly", quint,
            "Stationarity quintic F5..F0 of the least-squares dual cost.", "(5.13)",
            ("\\sum_i F_i u^i = \\frac{1}{2}\\frac{dV}{du}\\,(1 + h^T P h)^2",)
            + tuple(f"F_{5 - i} = {L(c)}" for i, c in enumerate(quint)),
            notes=(
                "Normalisation: exactly dV/du * (1 + h'Ph)**2 / 2 (1 + h'Ph >= 1 for P > 0).\n"
                "With beta = b1 free_err this is (5.13) except F5 (printed 'b_5' for b1)\n"
                "and F1 (printed 4 beta [Pbc_z zPccz + 1] for 4 beta Pbc_z (zPccz + 1))."
            ),
            returns=(("coeffs", "Coefficients [F5, F4, F3, F2, F1, F0]."),),
        ),
        Func(
            "bounds", args, "tuple", (u_pol, u_zero),
            "Bracket (u_pol, u_zero) for the least-squares dual law.",
            "(5.14)-(5.18), derived",
            (f"u_{{pol}} = {L(u_pol)}", f"u_{{zero}} = {L(u_zero)}"),
            notes=(
                "With gamma = P_bb u + Pbc_z (5.14), dV/du / 2 = b1**2 (u - u_pol)\n"
                "+ gamma (alpha/P_bb - lam/(1+h'Ph)**2) (5.16).  The second part vanishes\n"
                "at gamma = 0 and, when gamma*^2 = P_bb (sqrt(lam P_bb/alpha) - (1 + zPccz))\n"
                "+ Pbc_z**2 > 0, at gamma = +-gamma*.  The derived zero is\n"
                "u_zero = (sign(gamma_pol) gamma* - Pbc_z)/P_bb with gamma_pol = P_bb u_pol\n"
                "+ Pbc_z.  Printed (5.18) gives gamma* itself (not converted back to u) with\n"
                "sign(u_pol); that pair need not bracket the root (erratum).  dV/du has\n"
                "opposite signs (or a zero) at u_pol and the derived u_zero.\n\n"
                + _ALPHA0_NOTE_LS
            ),
            returns=(("u_pol", "Pole of (5.17), (5.15)."),
                     ("u_zero", "Zero of (5.17), derived (5.18).")),
        ),
    )
    return Module(
        "dual_ls",
        "derive.topics.derive_dual_ls",
        "Least-squares dual cost (5.11)-(5.18).",
        "V(u) = (b1 u + free_err)**2 + alpha u**2 + lam / (1 + h'Ph), with\n"
        "h'Ph = P_bb u**2 + 2 Pbc_z u + zPccz.",
        (V,),
        funcs,
    )


# --------------------------------------------------------------------------- (3.35)


@lru_cache(maxsize=None)
def derive_dual_gain() -> Module:
    hh = M - 1 + u**2  # h'h = z'z + u**2
    K_sq = hh / (1 + hh) ** 2  # ||K||^2 for K = h/(1 + h'h), (3.34)
    Kinv = 1 / K_sq  # ||K||^-2
    Vc = (b1 * u + free_err) ** 2
    V = Vc + alpha * u**2 + lam * Kinv  # (3.14) with V_1 of (3.35)
    dV = diff(V, u)
    d2V = diff(V, u, 2)
    quint = poly_coeffs(dV * hh**2 / 2, 5)
    quint = powers_of_shift("dual_gain", "quintic", quint, M, 1,  # derive/ACCURACY.md
                            "powers of M lose digits for z'z = M - 1 -> 0")
    V_, dV_, d2V_ = (shifted("dual_gain", n, (e,), M, 1, "h'h formed as (M + u**2) - 1 loses "
                             "digits for h'h -> 0")[0]
                     for n, e in (("cost", V), ("dcost", dV), ("d2cost", d2V)))
    args = (b1, free_err, alpha, lam, M)
    uargs = (u,) + args
    return Module(
        "dual_gain",
        "derive.topics.derive_dual_gain",
        "Correction-gain dual cost (3.33)-(3.35).",
        "V(u) = (b1 u + free_err)**2 + alpha u**2 + lam ||K||**-2, K = h/(1 + h'h),\n"
        "h'h = M - 1 + u**2, so ||K||**-2 = (1 + h'h)**2 / h'h.",
        (V, Kinv),
        (
            Func(
                "cost", uargs, "scalar", (V_,),
                "Correction-gain dual cost V(u).", "(3.34), (3.35)",
                (f"V(u) = {L(V)}",),
                notes=(
                    "||K||^-2 = (1 + h'h)**2 / h'h = 1/h'h + (M + 1) + u**2, as in the\n"
                    "expansion printed in (3.35); the first printed form (1 + h'h)/h'h\n"
                    "lacks the square (erratum).  Singular at h'h = 0 (z = 0 and u = 0)."
                ),
                returns=(("V", "Cost value."),),
            ),
            Func(
                "dcost", uargs, "scalar", (dV_,),
                "Exact derivative dV/du of the correction-gain cost.", "(3.35)",
                (f"\\frac{{dV}}{{du}} = {L(dV)}",),
                returns=(("dV", "dV/du."),),
            ),
            Func(
                "d2cost", uargs, "scalar", (d2V_,),
                "Second derivative d2V/du2 of the correction-gain cost.", "(3.35)",
                (f"\\frac{{d^2V}}{{du^2}} = {L(d2V)}",),
                notes="Singular at h'h = 0 like the cost (z = 0 and u = 0).",
                returns=(("d2V", "d2V/du2."),),
            ),
            Func(
                "quintic", args, "poly", quint,
                "Stationarity quintic of the correction-gain cost.", "(3.35)",
                ("\\sum_i c_i u^i = \\frac{1}{2}\\frac{dV}{du}\\,(h^T h)^2",)
                + tuple(f"c_{5 - i} = {L(c)}" for i, c in enumerate(quint)),
                notes="Normalisation: exactly dV/du * (M - 1 + u**2)**2 / 2.",
                returns=(("coeffs", "Coefficients [c5, ..., c0]."),),
            ),
        ),
    )


# --------------------------------------------------------------------------- (3.23)-(3.25)


@lru_cache(maxsize=None)
def _taylor():
    v = sympy.Symbol("v", real=True)  # expansion point
    Vw = (b1 * u + free_err) ** 2 + alpha * u**2  # weighted one-step cost of (3.7)
    u_c = unique_linear_root(diff(Vw, u))  # (3.7)/(3.41) with y*
    f = 1 / (M + u**2)  # (3.20) = 1/(1 + h'h)
    Dv = f.subs(u, v)  # (3.23)
    Ev = diff(f, u).subs(u, v) / 2
    Fv = diff(f, u, 2).subs(u, v) / 2
    Ds, Es, Fs = sympy.symbols("D E F", real=True)
    approx = Ds + 2 * Es * (u - v) + Fs * (u - v) ** 2  # (3.23)
    Vt = (b1 * u + free_err) ** 2 + alpha * u**2 + lam * approx  # (3.24)
    q = Poly(expand(Vt), u).all_coeffs()
    law = unique_linear_root(diff(Vt, u))  # (3.25)
    sub = {Ds: Dv, Es: Ev, Fs: Fv}
    D_, E_, F_ = (sympy.factor(e.subs(v, u_c)) for e in (Dv, Ev, Fv))
    qsub = tuple(sympy.collect(expand(c), [lam]).subs(sub).subs(v, u_c) for c in q)
    law_full = law.subs(sub).subs(v, u_c)
    return dict(
        u_c=u_c, D=D_, E=E_, F=F_, q=qsub, law=law_full, Vt=Vt, law_sym=law,
        q_sym=tuple(q), syms=(Ds, Es, Fs, v), f=f,
    )


@lru_cache(maxsize=None)
def derive_dual_taylor() -> Module:
    T = _taylor()
    args = (b1, free_err, alpha, lam, M)
    Ds, Es, Fs, v = T["syms"]
    notes_uc = (
        "The expansion point is the weighted one-step-ahead input u_c of (3.7)\n"
        "(with the reference, i.e. (3.41)): u_c = -b1 free_err/(b1**2 + alpha).  The\n"
        "thesis says 'at u(k-1) = u_c, see (3.7)' and 'only true as u approaches u_c\n"
        "(3.7)'; this is not the u_c = -free_err/b1 of (4.10)."
    )
    return Module(
        "dual_taylor",
        "derive.topics.derive_dual_taylor",
        "Taylor-expansion dual law (3.23)-(3.25).",
        "1/(1 + h'h) = 1/(M + u**2) expanded to second order about u_c of (3.7):\n"
        "1/(M + u**2) ~ D + 2E (u - u_c) + F (u - u_c)**2.",
        (T["f"], T["Vt"]),
        (
            Func(
                "coefficients", args, "tuple", (T["D"], T["E"], T["F"]),
                "Taylor coefficients D, E, F of 1/(1 + h'h) about u_c.", "(3.23)",
                (f"u_c = {L(T['u_c'])}", f"D = {L(T['D'])}", f"E = {L(T['E'])}",
                 f"F = {L(T['F'])}"),
                notes=(
                    "Thesis scaling: D = f(u_c), E = f'(u_c)/2, F = f''(u_c)/2 with\n"
                    "f(u) = 1/(M + u**2), so that f ~ D + 2E (u-u_c) + F (u-u_c)**2.\n"
                    "lam and free_err enter only through u_c (lam is unused).\n" + notes_uc
                ),
                returns=(("D", "f(u_c)."), ("E", "f'(u_c)/2."), ("F", "f''(u_c)/2.")),
            ),
            Func(
                "quadratic", args, "tuple", T["q"],
                "Approximate quadratic cost q2 u**2 + q1 u + q0.", "(3.24)",
                (f"V \\approx {L(T['Vt'])}",)
                + tuple(f"q_{2 - i} = {L(c)}" for i, c in enumerate(T["q_sym"])),
                notes=(
                    "lam is kept (printed (3.24) has lam = 1).  Printed (3.24) has\n"
                    "b1**2 free_err in the linear term (should be b1 free_err) and drops\n"
                    "-2E u_c + F u_c**2 from the constant (errata).\n" + notes_uc
                ),
                returns=(("q2", "Curvature (must be > 0 for a minimum)."),
                         ("q1", "Linear coefficient."), ("q0", "Constant.")),
            ),
            Func(
                "law", args, "scalar", (T["law"],),
                "Closed-form Taylor dual law.", "(3.25)",
                (f"u = {L(T['law_sym'])}",),
                notes=(
                    "Stationary point of (3.24); a minimum only where\n"
                    "q2 = b1**2 + alpha + lam F > 0 (F < 0 when 3 u_c**2 < M).\n" + notes_uc
                ),
                returns=(("u", "Approximate dual input."),),
            ),
        ),
    )


# --------------------------------------------------------------------------- (3.26)-(3.29)


@lru_cache(maxsize=None)
def derive_dual_minmax() -> Module:
    D = M + u**2
    Vc = (b1 * u + free_err) ** 2  # (3.15)
    V1 = alpha * u**2 + lam / D  # (3.26): V_1 of (3.14) with alpha u**2 included
    cross = poly_coeffs((Vc - V1) * D, 4)  # (3.29) times (M + u**2) > 0
    args = (b1, free_err, alpha, lam, M)
    uargs = (u,) + args
    return Module(
        "dual_minmax",
        "derive.topics.derive_dual_minmax",
        "Minmax dual law (3.26)-(3.29).",
        "V_c = (b1 u + free_err)**2 and V_1 = alpha u**2 + lam/(M + u**2); the minmax\n"
        "weight (3.28) switches on the sign of V_c - V_1, and the crossings solve (3.29).",
        (Vc, V1),
        (
            Func(
                "vc", uargs, "scalar", (Vc,),
                "Control part V_c of the minmax cost.", "(3.26), (3.15)",
                (f"V_c = {L(Vc)}",),
                notes="alpha, lam, M are accepted for a uniform signature and unused.",
                returns=(("Vc", "V_c(u)."),),
            ),
            Func(
                "v1", uargs, "scalar", (V1,),
                "Identification part V_1 (alpha u**2 included) of the minmax cost.",
                "(3.26)",
                (f"V_1 = {L(V1)}",),
                notes="b1, free_err are accepted for a uniform signature and unused.",
                returns=(("V1", "V_1(u)."),),
            ),
            Func(
                "crossing_poly", args, "poly", cross,
                "Quartic whose real roots solve V_c = V_1.", "(3.29)",
                ("\\sum_i c_i u^i = (V_c - V_1)\\,(M + u^2)",)
                + tuple(f"c_{4 - i} = {L(c)}" for i, c in enumerate(cross)),
                notes=(
                    "Normalisation: exactly (V_c - V_1)(M + u**2); M + u**2 >= 1 so the\n"
                    "real roots are exactly the crossings.  Its sign is the sign of\n"
                    "V_c - V_1 that decides lambda in (3.28)."
                ),
                returns=(("coeffs", "Coefficients [c4, ..., c0]."),),
            ),
        ),
    )


# --------------------------------------------------------------------------- (6.3)-(6.19)


@lru_cache(maxsize=None)
def derive_dual_pole_placement() -> Module:
    D = M + u**2  # 1 + h'h
    stat = s1 * u + s0 + alpha * u - lam * u / D**2  # (6.4')
    V = (s1 + alpha) * u**2 / 2 + s0 * u + lam / (2 * D)  # antiderivative of (6.4')
    assert cancel(diff(V, u) - stat) == 0
    dV = diff(V, u)
    d2V = diff(V, u, 2)  # derivative of (6.4')
    quint = poly_coeffs(dV * D**2, 5)  # (6.8)
    u_c = unique_linear_root(s1 * u + s0)  # (6.13), (6.14)
    u_l = learning_bound(u_c)  # (6.16)-(6.19)
    args = (s1, s0, alpha, lam, M)
    uargs = (u,) + args
    rel = (
        "Relation to (6.3b): with P_hat, Q_hat of (6.9), d/du of (6.3b) divided by\n"
        "2 p0 b1 is (6.4a) with alpha = alpha'/(p0 b1), lam = lam'/(p0 b1) (6.4b)\n"
        "and Q = (q0/(p0 b1)) Q'.  This V has exactly (6.4') as derivative, so it is\n"
        "(6.3b)/(2 p0 b1) up to a constant whenever the quadratic part of (6.3b) has\n"
        "slope s1 = p0 b1 + q0 (p0 b1 > 0 keeps minima minima).  It is the cost the\n"
        "bracketing solver compares candidates with."
    )
    return Module(
        "dual_pole_placement",
        "derive.topics.derive_dual_pole_placement",
        "Pole-placement dual law (6.3)-(6.19).",
        "Stationarity (6.4'): S(u) + alpha u - lam u/(M + u**2)**2 = 0 with the affine\n"
        "part S(u) = s1 u + s0, s1 = p0 b1 + q0 (computed by the controller from\n"
        "P_hat, Q_hat of (6.9) and the histories).",
        (stat, V),
        (
            Func(
                "stationarity", uargs, "scalar", (stat,),
                "Left side of the pole-placement stationarity equation.", "(6.4')",
                (f"{L(stat)} = 0",),
                notes="Not divided by anything: exactly the left side of (6.4') = dV/du.",
                returns=(("f", "S(u) + alpha u - lam u/(M+u**2)**2."),),
            ),
            Func(
                "cost", uargs, "scalar", (V,),
                "Cost whose derivative is the stationarity function (6.4').", "(6.3b), (6.4b)",
                (f"V(u) = {L(V)}",), notes=rel,
                returns=(("V", "Cost value."),),
            ),
            Func(
                "dcost", uargs, "scalar", (dV,),
                "Exact derivative dV/du (equals stationarity).", "(6.4')",
                (f"\\frac{{dV}}{{du}} = {L(dV)}",),
                returns=(("dV", "dV/du."),),
            ),
            Func(
                "d2cost", uargs, "scalar", (d2V,),
                "Second derivative d2V/du2 (derivative of the stationarity function).", "(6.4')",
                (f"\\frac{{d^2V}}{{du^2}} = {L(d2V)}",),
                returns=(("d2V", "d2V/du2."),),
            ),
            Func(
                "quintic", args, "poly", quint,
                "Stationarity quintic of the pole-placement dual law.", "(6.8)",
                ("\\sum_i c_i u^i = \\frac{dV}{du}\\,(M + u^2)^2",)
                + tuple(f"c_{5 - i} = {L(c)}" for i, c in enumerate(quint)),
                notes="Normalisation: exactly (6.4') * (M + u**2)**2, i.e. the left side of (6.8).",
                returns=(("coeffs", "Coefficients [c5, ..., c0]."),),
            ),
            Func(
                "bounds", args, "tuple",
                compensated_learning_bound("dual_pole_placement", "bounds", (u_c, u_l), _LEARNING_THRESHOLD_WHY),
                "Bracket (u_c, u_l) of Lemma 1, chapter 6.", "(6.14)-(6.19)",
                (f"u_c = {L(u_c)}", f"u_l = {L(u_l)}"),
                notes=(
                    "u_c is the real pole (6.13)/(6.14), u_l the real zero (6.16)/(6.19)\n"
                    "of (6.12).  The bracket is valid for s1 > 0.\n\n" + _ALPHA0_NOTE
                ),
                returns=(("u_c", "Pole (6.14)."), ("u_l", "Learning bound (6.16)-(6.19).")),
            ),
        ),
    )


# --------------------------------------------------------------------------- closed forms


@lru_cache(maxsize=None)
def closed_form_costs() -> dict:
    """The stated costs of the closed-form laws (used by tests and the hash)."""
    Vc = (b1 * u + free_err) ** 2
    hPh = P_bb * u**2 + 2 * Pbc_z * u + zPccz
    mu = 1 - lam
    yp = b1 * u_p + Cz_p  # (3.2) with estimates, (3.6)
    ym = b1 * u_m + Cz_m  # (3.3)
    yp_g = b1_p * u_p + Cz_p  # (3.5): true plant
    ym_g = b1_m * u_m + Cz_m
    pm = lambda yp_, ym_: (  # noqa: E731  (3.4) with a reference
        lam * ((yp_ - y_ref) ** 2 + (ym_ - y_ref) ** 2)
        + mu * (yp_ - ym_) ** 2
        + alpha * (u_p**2 + u_m**2)
    )
    P_next = P_bb - (P_bb * u + Pbc_z) ** 2 / (1 + hPh)  # (5.8) from the RLS update
    return dict(
        weighted_one_step=Vc + alpha * u**2,  # (3.7), (3.41)
        one_step_ahead=Vc,  # (3.10), (3.12), (5.4)
        cautious=Vc + hPh,  # (5.3): E[(y - y*)^2] with theta ~ (theta_hat, P)
        goodwin=Vc + alpha * u**2 - lam * (1 + hPh),  # (5.5)-(5.6b)
        padilla=Vc + (1 - lam) * hPh,  # (5.9): E[(y-y*)^2 - lam (y - h'theta_hat)^2]
        plant_model=pm(yp, ym),  # (3.4)
        plant_model_general=pm(yp_g, ym_g),  # (3.4) -> (3.5)
        wittenmark=Vc + alpha * u**2 + lam * P_next,  # (5.8)
        wittenmark_P_next=P_next,
    )


@lru_cache(maxsize=None)
def derive_closed_forms() -> Module:
    C = closed_form_costs()
    T = _taylor()
    funcs: list[Func] = []

    def law(name, V, args, eqs, summary, notes=""):
        sol = unique_linear_root(diff(V, u))
        curv = sympy.factor(diff(V, u, 2))
        funcs.append(Func(
            name, args, "scalar", (sol,), summary, eqs,
            (f"V(u) = {L(V)}", f"u^* = {L(sol)}", f"\\frac{{d^2V}}{{du^2}} = {L(curv)}"),
            notes=(
                f"Unique stationary point of V; a minimum iff d2V/du2 = {curv} > 0.\n"
                + notes
            ).rstrip("\n"),
            returns=(("u", "Minimising input u(k-1)."),),
        ))
        return sol

    def quad(name, V, args, eqs, summary):
        q = quadratic_coeffs(V)
        funcs.append(Func(
            name, args, "tuple", q, summary, eqs,
            (f"V(u) = {L(V)} = q_2 u^2 + q_1 u + q_0",),
            notes="QP form for OSQP/cvxpy cross-checks (convex iff q2 > 0).",
            returns=(("q2", "u**2 coefficient."), ("q1", "u coefficient."),
                     ("q0", "Constant.")),
        ))

    law("weighted_one_step", C["weighted_one_step"], (b1, free_err, alpha), "(3.7), (3.41)",
        "Weighted one-step-ahead (self-tuning) law.",
        "Printed (3.7) is the regulator case y* = 0 (free_err = C_hat'z).")
    law("one_step_ahead", C["one_step_ahead"], (b1, free_err), "(3.10), (3.12), (5.4)",
        "One-step-ahead (certainty-equivalence) law.",
        "Printed (5.4) omits y* (erratum for tracking).")
    law("cautious", C["cautious"], (b1, free_err, P_bb, Pbc_z), "(5.3)",
        "Cautious law: minimiser of E[(y(k) - y*(k))**2].",
        "E[(y-y*)^2] = (b1 u + free_err)**2 + h'Ph; printed (5.3) omits y*.")
    law("goodwin", C["goodwin"], (b1, free_err, alpha, lam, P_bb, Pbc_z), "(5.5)-(5.7)",
        "Goodwin's active adaptive law with V_1 = -(1 + h'Ph) weighted by lam.",
        "Printed (5.7) is alpha = 0, lam = 1 and omits y*.")
    funcs.append(Func(
        "goodwin_curvature", (b1, alpha, lam, P_bb), "scalar",
        (sympy.factor(diff(C["goodwin"], u, 2) / 2),),
        "u**2 coefficient of the Goodwin cost (sign decides convexity).", "(5.7)",
        (f"q_2 = {L(sympy.factor(diff(C['goodwin'], u, 2) / 2))}",),
        notes="The law (5.7) is a minimum only when this is > 0 (b1**2 + alpha > lam P_bb).",
        returns=(("q2", "Curvature / 2."),),
    ))
    law("padilla", C["padilla"], (b1, free_err, lam, P_bb, Pbc_z), "(5.9), (5.10)",
        "Padilla's innovation dual law.",
        "E[(y-y*)^2 - lam (y - h'theta_hat)^2] = (b1 u + free_err)**2 + (1 - lam) h'Ph\n"
        "(the noise variance cancels).  Agrees with printed (5.10).")
    # plant and model (3.4) -> (3.6)
    for name, V, args, eqs in (
        ("plant_model", C["plant_model"], (b1, Cz_p, Cz_m, y_ref, alpha, lam), "(3.4), (3.6)"),
        ("plant_model_general", C["plant_model_general"],
         (b1_p, b1_m, Cz_p, Cz_m, y_ref, alpha, lam), "(3.4), (3.5)"),
    ):
        sol = solve([diff(V, u_p), diff(V, u_m)], [u_p, u_m], dict=True)
        assert len(sol) == 1
        up = sympy.factor(sol[0][u_p])
        um = sympy.factor(sol[0][u_m])
        H = sympy.hessian(V, (u_p, u_m))
        funcs.append(Func(
            name, args, "tuple", (up, um),
            "Plant-and-model dual law: minimiser of (3.4) in (u_p, u_m).", eqs,
            (f"V = {L(V)}", f"u_p = {L(up)}", f"u_m = {L(um)}",
             f"\\nabla^2 V = {L(H)}"),
            notes=(
                "Minimum iff the Hessian is positive definite (e.g. alpha > 0 for\n"
                "0 <= lam <= 1).  y_ref = 0 is the regulator (3.4); general lam in [0, 1].\n"
                "Printed (3.5)/(3.6) disagree for lam in [0, 1) (see PRINTED_VS_DERIVED.md)."
            ),
            returns=(("u_p", "Plant input u_p(k-1)."), ("u_m", "Model input u_m(k-1).")),
        ))
    # (3.4) as a problem over the applied input u = u_p: the model input is a second stage, u_m*(u_p) from
    # dV/du_m = 0, and V(u_p, u_m*(u_p)) is a quadratic in u_p whose minimiser is u_p of (3.6)
    pm_args = (b1, Cz_p, Cz_m, y_ref, alpha, lam)
    um_star = unique_linear_root(diff(C["plant_model"], u_m), u_m).subs(u_p, u)
    funcs.append(Func(
        "plant_model_second_stage", (u,) + pm_args, "scalar", (um_star,),
        "Model input u_m minimising (3.4) for a given plant input u = u_p.", "(3.4), (3.6)",
        (f"u_m^*(u_p) = {L(um_star)}",),
        notes="dV/du_m = 0 of (3.4) with u_p held; at u_p of (3.6) it is u_m of (3.6).",
        returns=(("u_m", "Model input u_m(k-1)."),),
    ))
    quad("plant_model_reduced_quadratic", C["plant_model"].subs(u_p, u).subs(u_m, um_star), pm_args,
         "(3.4), (3.6)", "QP form of (3.4) over the plant input u = u_p, the model input at its second stage.")
    wargs = (u, b1, free_err, alpha, lam, P_bb, Pbc_z, zPccz)
    # P_bb(k) as one fraction: P_bb - (P_bb u + Pbc_z)**2/(1 + h'Ph) cancels for large |u|
    P_next = one_fraction("closed_forms", "wittenmark_P_next", (C["wittenmark_P_next"],),
                          "P_bb - (P_bb u + Pbc_z)**2/(1 + h'Ph) cancels for large |u|")[0]
    Vw = C["wittenmark"] - lam * C["wittenmark_P_next"] + lam * P_next
    assert not Vw.has(C["wittenmark_P_next"])
    record("closed_forms", "wittenmark_cost", (C["wittenmark"],), (Vw,), "P_bb(k) as one fraction")
    record("closed_forms", "wittenmark_dcost", (diff(C["wittenmark"], u),), (diff(Vw, u),),
           "P_bb(k) as one fraction")
    funcs.append(Func(
        "wittenmark_cost", wargs, "scalar", (Vw,),
        "Wittenmark criterion with V_1 = P_bb(k) as a function of u.", "(5.8)",
        (f"V(u) = {L(Vw)}",),
        notes=(
            "P_bb(k) = P_bb - (P_bb u + Pbc_z)**2/(1 + h'Ph), the b1 entry of the\n"
            "least-squares update P(k) = P - P h h' P/(1 + h'Ph) (sign as in chapter 5;\n"
            "printed (2.6') has '+')."
        ),
        returns=(("V", "Cost value."),),
    ))
    funcs.append(Func(
        "wittenmark_dcost", wargs, "scalar", (diff(Vw, u),),
        "Exact derivative of the Wittenmark criterion.", "(5.8)",
        (f"\\frac{{dV}}{{du}} = {L(diff(Vw, u))}",),
        returns=(("dV", "dV/du."),),
    ))
    funcs.append(Func(
        "wittenmark_P_next", (u, P_bb, Pbc_z, zPccz), "scalar", (P_next,),
        "P_bb(k) after the least-squares update, as a function of u.", "(5.8)",
        (f"P_{{bb}}(k) = {L(C['wittenmark_P_next'])}",),
        returns=(("P_bb_next", "P_bb(k)."),),
    ))
    quad("weighted_one_step_quadratic", C["weighted_one_step"], (b1, free_err, alpha),
         "(3.7)", "QP form of the weighted one-step-ahead cost.")
    quad("cautious_quadratic", C["cautious"], (b1, free_err, P_bb, Pbc_z, zPccz),
         "(5.3)", "QP form of the cautious cost.")
    quad("goodwin_quadratic", C["goodwin"], (b1, free_err, alpha, lam, P_bb, Pbc_z, zPccz),
         "(5.5)-(5.7)", "QP form of the Goodwin cost.")
    quad("padilla_quadratic", C["padilla"], (b1, free_err, lam, P_bb, Pbc_z, zPccz),
         "(5.9)", "QP form of the Padilla cost.")
    funcs.append(Func(
        "taylor_quadratic", (b1, free_err, alpha, lam, M), "tuple", T["q"],
        "QP form of the Taylor approximate cost.", "(3.24)",
        ("V \\approx q_2 u^2 + q_1 u + q_0",),
        notes="Same expressions as dual_taylor.quadratic.",
        returns=(("q2", "u**2 coefficient."), ("q1", "u coefficient."), ("q0", "Constant.")),
    ))
    inputs = tuple(C[k] for k in sorted(C))
    return Module(
        "closed_forms",
        "derive.topics.derive_closed_forms",
        "Closed-form laws, each derived by minimising its stated cost.",
        "Weighted one-step-ahead (3.7), one-step-ahead (3.12), cautious (5.3), Goodwin\n"
        "(5.7), Padilla (5.10), plant-and-model (3.5)/(3.6), the Wittenmark criterion\n"
        "(5.8), and the QP forms (q2, q1, q0) of the quadratic costs.",
        inputs,
        tuple(funcs),
    )


TOPICS = {
    "dual_projection": derive_dual_projection,
    "closed_forms": derive_closed_forms,
    "dual_ls": derive_dual_ls,
    "dual_gain": derive_dual_gain,
    "dual_taylor": derive_dual_taylor,
    "dual_minmax": derive_dual_minmax,
    "dual_pole_placement": derive_dual_pole_placement,
}


def derive_all() -> list[Module]:
    return [TOPICS[k]() for k in TOPICS]


def _python_only() -> dict:
    from .horizon import derive_dual_horizon

    return {"dual_horizon": derive_dual_horizon}


#: Topics generated as numpy modules only (``dualopt/_generated/<topic>.py``; not in the C
#: library, the scalar kernels or ``MODULES``): derivations that serve as test oracles for
#: numerics built elsewhere (the two-step horizon cost checks casadi's derivatives).
PYTHON_ONLY = _python_only()


def derive_python_only() -> list[Module]:
    """The :data:`PYTHON_ONLY` modules (numpy targets only)."""
    return [PYTHON_ONLY[k]() for k in PYTHON_ONLY]


_ = Rational  # re-exported for printed.py convenience
