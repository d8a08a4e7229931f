"""Printed (He 1989) versus derived formulas: the comparisons and their table.

Every :class:`Comparison` pairs a printed expression from :mod:`derive.printed`
with the expression derived in :mod:`derive.topics`, and an exact rational
input.  :func:`render_table` evaluates both (exactly, then to 12 significant
digits) and writes ``derive/PRINTED_VS_DERIVED.md``; ``python -m derive
--check`` keeps that file in sync.  The equation ledger (issue 9) can import
:data:`COMPARISONS` directly.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import sympy
from sympy import Rational as R

from . import printed as P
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
    plain,
    u,
    y_ref,
    zPccz,
)
from .topics import (
    _taylor,
    closed_form_costs,
    derive_closed_forms,
    derive_dual_gain,
    derive_dual_ls,
    derive_dual_projection,
)

__all__ = ["Comparison", "COMPARISONS", "comparisons", "evaluate", "render_table"]


@dataclass(frozen=True)
class Comparison:
    key: str  #: key into printed.PRINTED
    what: str
    printed: object  #: sympy expression or tuple
    derived: object  #: sympy expression or tuple (from derive.topics)
    point: dict  #: exact input
    differs: bool  #: expected outcome (checked by the tests)
    note: str = ""
    components: tuple[str, ...] = field(default_factory=tuple)
    #: optional shorter display forms (e.g. in terms of D, E, F of (3.23))
    printed_form: object = None
    derived_form: object = None

    @property
    def equation(self) -> str:
        return self.key.split(" ")[0]


def _fn(mod, name):
    for f in mod.funcs:
        if f.name == name:
            return f.exprs if f.kind != "scalar" else f.exprs[0]
    raise KeyError(name)


def _ce(e):
    """Derived expression in the printed variables: free_err = Cz - y_ref."""
    if isinstance(e, tuple):
        return tuple(_ce(x) for x in e)
    return plain(sympy.sympify(e)).subs(free_err, P.Cz - y_ref)


def _as_tuple(e):
    return e if isinstance(e, tuple) else (e,)


def evaluate(expr, point: dict) -> tuple:
    """Exact substitution, then 15 significant digits (deterministic)."""
    out = []
    for e in _as_tuple(expr):
        v = sympy.sympify(e).subs(point)
        v = sympy.nsimplify(v) if v.is_Rational else v
        out.append(sympy.N(v, 15))
    return tuple(out)


@lru_cache(maxsize=None)
def comparisons() -> tuple[Comparison, ...]:
    proj = derive_dual_projection()
    ls = derive_dual_ls()
    cf = derive_closed_forms()
    T = _taylor()
    C = closed_form_costs()
    Ds, Es, Fs, v = T["syms"]
    ptaylor_sub = {P.D_s: T["D"], P.E_s: T["E"], P.F_s: T["F"], P.uc_s: T["u_c"]}
    Vc = proj.inputs[1]
    dV_proj = sympy.diff(proj.inputs[0], u)
    p, h = P.p_s, P.h_s
    Pk = sympy.Symbol("Pk", real=True)
    K_derived = derive_dual_gain().inputs[1]

    pt_proj = {b1: R(1), P.Cz: R(3, 2), y_ref: R(1, 2), alpha: R(1, 10), lam: R(1), M: R(2),
               u: R(1, 2)}
    pt_ls = {b1: R(4, 5), P.Cz: R(9, 5), y_ref: R(1, 2), alpha: R(1, 10), lam: R(1, 2),
             P_bb: R(2), Pbc_z: R(3, 10), zPccz: R(1, 2), P.b5: R(0)}
    pt_pm = {b1: R(1, 2), Cz_p: R(1), Cz_m: R(2), y_ref: R(0), alpha: R(1, 10), lam: R(1, 2)}
    pt_pmg = {b1_p: R(1), b1_m: R(1, 2), Cz_p: R(1), Cz_m: R(2), y_ref: R(0),
              alpha: R(1, 10), lam: R(1, 2)}
    pt_cl = {b1: R(1), P.Cz: R(1), y_ref: R(1, 2), alpha: R(1, 10), lam: R(1, 2),
             P_bb: R(1, 2), Pbc_z: R(1, 5), zPccz: R(1, 4)}
    pt_t = {b1: R(2), P.Cz: R(3, 2), y_ref: R(1, 2), alpha: R(1, 10), lam: R(1), M: R(3, 2)}

    # (2.6'): P(k)^-1 = P^-1 + h h' (5.2), scalar case, solved for P(k)
    Pk = sympy.Symbol("Pk", real=True)
    P_next = sympy.solve(sympy.Eq(1 / Pk, 1 / p + h * h), Pk)[0]

    gm = C["goodwin"].subs({alpha: 0, lam: 1})
    goodwin_a0 = sympy.solve(sympy.diff(gm, u), u)[0]

    return (
        Comparison(
            "(2.6') P update", "least-squares covariance update (scalar case)",
            P.PRINTED["(2.6') P update"], sympy.factor(P_next), {p: R(1), h: R(1)}, True,
            "Sign of the correction: derived from P(k)^-1 = P(k-1)^-1 + h h' (5.2) by the "
            "matrix inversion lemma, P(k) = P - P h h'P/(1 + h'Ph), as printed in ch. 5.",
        ),
        Comparison(
            "(3.15) V_c expanded", "expansion of [y_hat(k) - y*(k)]^2",
            P.PRINTED["(3.15) V_c expanded"], _ce(sympy.expand(Vc)),
            {b1: R(2), u: R(1), P.Cz: R(1), y_ref: R(1, 2)}, True,
            "u^2 coefficient is b1^2, printed b1.",
        ),
        Comparison(
            "(3.21) stationarity", "derivative of (3.14) set to zero (left side / 2)",
            P.PRINTED["(3.21) stationarity"], _ce(dV_proj / 2), pt_proj, True,
            "Printed divides the whole numerator (including b1^2 u + b1 e and alpha u) by "
            "(1+h'h)^2; only the lam u term carries it, cf. (4.8).  Also y*(k-1) for y*(k).",
        ),
        Comparison(
            "(3.22) quintic", "stationarity quintic", P.PRINTED["(3.22) quintic"],
            _ce(_fn(proj, "quintic")), pt_proj, False, "Agrees.",
        ),
        Comparison(
            "(4.9) quintic", "stationarity quintic", P.PRINTED["(4.9) quintic"],
            _ce(_fn(proj, "quintic")), pt_proj, True,
            "u^1 coefficient: printed M^2[(b1^2+alpha) - lam], derived M^2(b1^2+alpha) - lam "
            "(as in (3.22)).",
            ("c5", "c4", "c3", "c2", "c1", "c0"),
        ),
        Comparison(
            "(4.10) u_c", "pole bound", P.PRINTED["(4.10) u_c"],
            _ce(_fn(proj, "bounds")[0]), pt_proj, False, "Agrees.",
        ),
        Comparison(
            "(4.11) u_l", "learning bound", P.PRINTED["(4.11) u_l"],
            _ce(_fn(proj, "bounds")[1]), {**pt_proj, lam: R(10)}, False,
            "Agrees for alpha > 0 (derived also defines alpha = 0).",
        ),
        Comparison(
            "(3.24) quadratic", "Taylor approximate cost (lam = 1)",
            _ce(tuple(sympy.sympify(e).subs(ptaylor_sub) for e in P.PRINTED["(3.24) quadratic"])),
            _ce(tuple(sympy.sympify(e).subs(lam, 1) for e in T["q"])), pt_t, True,
            "Linear term: printed 2[b1^2 e + E - F u_c], derived 2[b1 e + lam E - lam F u_c] "
            "(consistent with (3.25)); constant: printed e^2 + D, derived "
            "e^2 + lam(D - 2E u_c + F u_c^2).",
            ("q2", "q1", "q0"),
            P.PRINTED["(3.24) quadratic"],
            _ce(tuple(sympy.sympify(e).subs({lam: 1, v: P.uc_s}) for e in T["q_sym"])),
        ),
        Comparison(
            "(3.25) law", "Taylor dual law (lam = 1)",
            _ce(sympy.sympify(P.PRINTED["(3.25) law"]).subs(ptaylor_sub)),
            _ce(sympy.sympify(T["law"]).subs(lam, 1)), pt_t, False,
            "Agrees (with u_c of (3.7)); contradicts the printed (3.24) it is said to come from.",
            (), P.PRINTED["(3.25) law"],
            _ce(sympy.sympify(T["law_sym"]).subs({lam: 1, v: P.uc_s})),
        ),
        Comparison(
            "(3.35) ||K||^-2 first form", "inverse squared norm of the gain K = h/(1+h'h)",
            P.PRINTED["(3.35) ||K||^-2 first form"], K_derived, {M: R(2), u: R(1)}, True,
            "||K||^2 = h'h/(1+h'h)^2, so ||K||^-2 = (1+h'h)^2/h'h; the printed first form "
            "lacks the square (the printed expansion has it).",
        ),
        Comparison(
            "(3.35) ||K||^-2 expansion", "expansion 1/h'h + (M+1) + u^2",
            P.PRINTED["(3.35) ||K||^-2 expansion"], K_derived, {M: R(2), u: R(1)}, False,
            "Agrees.",
        ),
        Comparison(
            "(3.5) plant-and-model", "minimiser of (3.4), true plant (y* = 0)",
            P.PRINTED["(3.5) plant-and-model"],
            tuple(e.subs(y_ref, 0) for e in _fn(cf, "plant_model_general")), pt_pmg, True,
            "Derived denominator alpha^2 + alpha(b1^2 + b1_hat^2) + lam(2-lam) b1^2 b1_hat^2; "
            "numerators differ too.  Agrees only at lam = 1.",
            ("u_p", "u_m"),
        ),
        Comparison(
            "(3.6) plant-and-model", "minimiser of (3.4), estimated parameters (y* = 0)",
            P.PRINTED["(3.6) plant-and-model"],
            tuple(e.subs(y_ref, 0) for e in _fn(cf, "plant_model")), pt_pm, True,
            "Derived: u_p = -b1[Cz_p(alpha + (1-mu^2) b1^2) - Cz_m mu alpha] / "
            "(alpha^2 + 2 alpha b1^2 + lam(2-lam) b1^4), mu = 1 - lam.  Agrees only at lam = 1 "
            "(at lam = 0 printed gives -b1(Cz_p - Cz_m)/alpha, derived "
            "-b1(Cz_p - Cz_m)/(alpha + 2 b1^2)).",
            ("u_p", "u_m"),
        ),
        Comparison(
            "(3.7) weighted one-step", "weighted one-step-ahead law (regulator)",
            P.PRINTED["(3.7) weighted one-step"],
            _ce(_fn(cf, "weighted_one_step")), pt_cl, True,
            "Printed omits y*; agrees for y* = 0 (section 3.2 is a regulator); with y* it is (3.41).",
        ),
        Comparison(
            "(3.41) weighted one-step", "weighted one-step-ahead law",
            P.PRINTED["(3.41) weighted one-step"], _ce(_fn(cf, "weighted_one_step")), pt_cl,
            False, "Agrees.",
        ),
        Comparison(
            "(3.12) one-step-ahead", "one-step-ahead law", P.PRINTED["(3.12) one-step-ahead"],
            _ce(_fn(cf, "one_step_ahead")), pt_cl, False, "Agrees.",
        ),
        Comparison(
            "(5.3) cautious", "cautious law, minimiser of E[(y - y*)^2]",
            P.PRINTED["(5.3) cautious"], _ce(_fn(cf, "cautious")), pt_cl, True,
            "Printed omits y*: -(b1 C'z + P_bc'z)/(b1^2 + P_bb); derived "
            "-(b1(C'z - y*) + P_bc'z)/(b1^2 + P_bb).  Agrees for y* = 0.",
        ),
        Comparison(
            "(5.4) certainty equivalence", "certainty-equivalence law",
            P.PRINTED["(5.4) certainty equivalence"], _ce(_fn(cf, "one_step_ahead")), pt_cl,
            True, "Printed omits y* (cf. (3.12)).  Agrees for y* = 0.",
        ),
        Comparison(
            "(5.7) Goodwin", "Goodwin law (alpha = 0, lam = 1)",
            P.PRINTED["(5.7) Goodwin"], _ce(sympy.factor(goodwin_a0)), pt_cl, True,
            "Printed omits y*; derived (general alpha, lam): "
            "-(b1(C'z - y*) - lam P_bc'z)/(b1^2 + alpha - lam P_bb).  Agrees for y* = 0.",
        ),
        Comparison(
            "(5.8) P_bb(k) first form", "b1 entry of the least-squares update",
            P.PRINTED["(5.8) P_bb(k) first form"], C["wittenmark_P_next"],
            {**pt_cl, u: R(1, 3)}, False, "Agrees.",
        ),
        Comparison(
            "(5.8) P_bb(k) second form", "same, combined",
            P.PRINTED["(5.8) P_bb(k) second form"], C["wittenmark_P_next"],
            {**pt_cl, u: R(1, 3)}, False, "Agrees.",
        ),
        Comparison(
            "(5.10) Padilla", "innovation dual law", P.PRINTED["(5.10) Padilla"],
            _ce(_fn(cf, "padilla")), pt_cl, False, "Agrees.",
        ),
        Comparison(
            "(5.13) quintic", "least-squares stationarity quintic F5..F0",
            P.PRINTED["(5.13) quintic"], _ce(_fn(ls, "quintic")), pt_ls, True,
            "F5: printed (b_5^2 + alpha) P_bb^2, undefined b_5 (read as b1 it agrees; the "
            "value shown takes b_5 = 0).  F1: printed 4 beta [P_bc'z z'P_cc z + 1], derived "
            "4 beta P_bc'z (1 + z'P_cc z).  F4, F3, F2, F0 agree.",
            ("F5", "F4", "F3", "F2", "F1", "F0"),
        ),
        Comparison(
            "(5.15) u_pol", "pole bound", P.PRINTED["(5.15) u_pol"],
            _ce(_fn(ls, "bounds")[0]), pt_ls, False, "Agrees.",
        ),
        Comparison(
            "(5.18) u_zero", "zero bound", P.PRINTED["(5.18) u_zero"],
            _ce(_fn(ls, "bounds")[1]), pt_ls, True,
            "Printed second case is gamma* = sqrt(P_bb(sqrt(lam P_bb/alpha) - M) + "
            "(P_bc'z)^2), a value of gamma = P_bb u + P_bc'z, not of u; derived u_zero = "
            "(sign(gamma_pol) gamma* - P_bc'z)/P_bb with gamma_pol = P_bb u_pol + P_bc'z.  "
            "The first case (-P_bc'z/P_bb) and the case condition agree.",
        ),
    )


def _fmt(x) -> str:
    x = sympy.sympify(x)
    if x.is_real is False or x.has(sympy.I):
        return sympy.sstr(x)
    return f"{float(x):.12g}"


def _cell(e) -> str:
    if isinstance(e, tuple):
        return "(" + ", ".join(sympy.sstr(x) for x in e) + ")"
    return sympy.sstr(e)


def _pt(point: dict) -> str:
    items = sorted(((str(k), v) for k, v in point.items()), key=lambda kv: kv[0])
    return ", ".join(f"{k}={v}" for k, v in items)


def _values(c: Comparison) -> tuple[str, str]:
    pv = evaluate(c.printed, c.point)
    dv = evaluate(c.derived, c.point)
    if len(pv) == 1:
        return _fmt(pv[0]), _fmt(dv[0])
    names = c.components or tuple(str(i) for i in range(len(pv)))
    pd, dd = [], []
    for n, a, b in zip(names, pv, dv):
        if abs(complex(a) - complex(b)) > 1e-12 * max(1.0, abs(complex(b))):
            pd.append(f"{n}={_fmt(a)}")
            dd.append(f"{n}={_fmt(b)}")
    if not pd:
        return "all equal", "all equal"
    return "; ".join(pd), "; ".join(dd)


def _bracket_note(c: Comparison) -> str:
    if not c.key.startswith("(5.18)"):
        return ""
    pt = c.point
    dV = _ce(sympy.diff(derive_dual_ls().inputs[0], u))
    upol = evaluate(_ce(_fn(derive_dual_ls(), "bounds")[0]), pt)[0]
    up = evaluate(c.printed, pt)[0]
    ud = evaluate(c.derived, pt)[0]
    f = lambda x: sympy.N(dV.subs(pt).subs(u, x), 15)  # noqa: E731
    return (
        f" At this input dV/du is {_fmt(f(upol))} at u_pol, {_fmt(f(up))} at the printed "
        f"u_zero ({'brackets' if f(upol) * f(up) <= 0 else 'does NOT bracket'}) and "
        f"{_fmt(f(ud))} at the derived u_zero "
        f"({'brackets' if f(upol) * f(ud) <= 0 else 'does NOT bracket'})."
    )


@lru_cache(maxsize=None)  # a pure function of the derivation; --check and the tests render it many times
def render_table() -> str:
    comps = comparisons()
    lines = [
        "<!-- Generated by derive.errata.render_table -- DO NOT EDIT. "
        "Regenerate with `python -m derive --write`. -->",
        "# Printed (He 1989) vs derived formulas",
        "",
        "Each row compares a formula as printed in the thesis (transcribed in",
        "`derive/printed.py`) with the one derived by sympy in `derive/topics.py` from",
        "the stated cost; the generated code implements the derived one.  Values are",
        "exact evaluations at the rational input shown (12 significant digits).",
        "Notation: `Cz` = C_hat'z, `free_err` = Cz - y_ref, `b5` = the undefined",
        "b_5 of (5.13).",
        "",
        "## Differences (errata)",
        "",
        "| Eq. | What | Printed | Derived | Input | Printed value | Derived value | Note |",
        "|---|---|---|---|---|---|---|---|",
    ]
    agree = [
        "",
        "## Checked and in agreement",
        "",
        "| Eq. | What | Printed | Input | Value | Note |",
        "|---|---|---|---|---|---|",
    ]
    for c in comps:
        pv, dv = _values(c)
        note = c.note + _bracket_note(c)
        pf = c.printed if c.printed_form is None else c.printed_form
        df = c.derived if c.derived_form is None else c.derived_form
        if c.differs:
            lines.append(
                f"| {c.equation} | {c.what} | `{_cell(pf)}` | `{_cell(df)}` | "
                f"{_pt(c.point)} | {pv} | {dv} | {note} |"
            )
        else:
            agree.append(
                f"| {c.equation} | {c.what} | `{_cell(pf)}` | {_pt(c.point)} | "
                f"{dv} | {note} |"
            )
    return "\n".join(lines + agree) + "\n"


COMPARISONS = comparisons
