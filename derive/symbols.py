"""Shared sympy symbols of the derivations, with their meaning.

All symbols are declared ``real=True`` and nothing else: positivity is never
assumed, so sympy cannot silently rewrite ``sqrt(lam/alpha)`` into a form that
behaves differently at ``alpha = 0``.  Names follow ``docs/conventions.md``.
"""

from __future__ import annotations

import sympy

__all__ = ["DESCRIPTIONS", "ratio_inf", "signed", "sub_sq", "plain"]


def _s(name: str) -> sympy.Symbol:
    return sympy.Symbol(name, real=True)


u = _s("u")
b1 = _s("b1")
free_err = _s("free_err")
alpha = _s("alpha")
lam = _s("lam")
M = _s("M")
P_bb = _s("P_bb")
Pbc_z = _s("Pbc_z")
zPccz = _s("zPccz")
s1 = _s("s1")
s0 = _s("s0")
Cz_p = _s("Cz_p")
Cz_m = _s("Cz_m")
y_ref = _s("y_ref")
b1_p = _s("b1_p")
b1_m = _s("b1_m")
u_p = _s("u_p")
u_m = _s("u_m")
#: u**2, used where a cost depends on u only through u**2.
s = _s("s")
#: lam/alpha, the ratio that fixes the learning bound (4.11), (5.18), (6.16)-(6.19).
rho = _s("rho")


class ratio_inf(sympy.Function):  # noqa: N801  (sympy function naming)
    """``num/den`` with ``den = 0`` read as the limit ``den -> 0+``.

    Returns ``+inf`` when ``den == 0 < num`` and ``0`` when ``den == num == 0``.
    Used for ``lam/alpha`` in the learning bounds: ``alpha = 0`` means no
    input penalty, so the learning term ``lam/(M + u**2)`` drives the bound to
    infinity (when ``lam > 0``) or vanishes (when ``lam = 0``).
    """

    nargs = 2

    def _eval_rewrite_as_Mul(self, num, den, **kwargs):  # pragma: no cover
        return num / den


class signed(sympy.Function):  # noqa: N801
    """``sign(a) * x`` for ``x >= 0``, and exactly ``0`` where ``a == 0``.

    Unlike ``sign(a) * x`` it never forms ``0 * inf`` (no NaN, no warning) when
    ``a = 0`` and ``x = inf``; emitted as ``copysign`` guarded by ``a == 0``.
    """

    nargs = 2


class sub_sq(sympy.Function):  # noqa: N801  (sympy function naming)
    """``c - a*x**2``, emitted as an evaluation with error-free products.

    ``x*x`` and ``a*(x*x)`` are split into their rounded value and its exact error
    (Dekker's TwoProduct with Veltkamp's splitting: plain double operations, no FMA
    needed), so that for ``a*x**2`` close to ``c`` the difference is formed from exact
    parts: the result is within a few units of roundoff *of the result*, however much
    ``c`` and ``a*x**2`` cancel (errors of order ``eps**2 * a*x**2`` remain).  Printed
    as the helper ``_sub_sq`` (numpy, kernels) / ``dualopt_sub_sq`` (C); its value, for
    the golden vectors and for sympy, is the plain expression (:meth:`doit`, :func:`plain`).
    Used by :func:`derive.golden_conditioning.compensated_learning_bound`.
    """

    nargs = 3

    @classmethod
    def eval(cls, c, a, x):
        if all(v.is_Number for v in (c, a, x)):  # numbers (a substituted point): the value itself
            return c - a * x**2
        return None

    def doit(self, deep=True, **hints):
        c, a, x = (arg.doit(deep=deep, **hints) if deep else arg for arg in self.args)
        return c - a * x**2


def plain(expr: sympy.Expr) -> sympy.Expr:
    """Replace :class:`ratio_inf`, :class:`signed` and :class:`sub_sq` by plain sympy (finite inputs)."""
    expr = sympy.sympify(expr)
    expr = expr.replace(sub_sq, lambda c, a, x: c - a * x**2)
    expr = expr.replace(ratio_inf, lambda a, b: a / b)
    return expr.replace(signed, lambda a, x: sympy.sign(a) * x)


DESCRIPTIONS: dict[str, str] = {
    "u": "Candidate control u(k-1).",
    "b1": "Estimated leading input coefficient b1_hat(k-1).",
    "free_err": "Prediction error with u(k-1) = 0: C_hat' z(k-1) - y*(k).",
    "alpha": "Input weight alpha(k-1) >= 0.",
    "lam": "Learning weight lambda(k-1) >= 0.",
    "M": "1 + z'(k-1) z(k-1) >= 1.",
    "P_bb": "P_bb(k-1) > 0, the b1 diagonal entry of the least-squares P.",
    "Pbc_z": "P_bc(k-1)' z(k-1).",
    "zPccz": "z'(k-1) P_cc(k-1) z(k-1) >= 0.",
    "s1": "Slope of the affine part S(u) = s1 u + s0 of (6.4'): p0_hat b1_hat + q0_hat.",
    "s0": "Offset of S(u): every term of (6.4') not multiplying u(k-1).",
    "Cz_p": "C_hat' z_p(k-1), plant-side regressor term of (3.6).",
    "Cz_m": "C_hat' z_m(k-1), model-side regressor term of (3.6).",
    "y_ref": "Reference y*(k); 0 reproduces the regulator (3.4).",
    "b1_p": "Plant leading coefficient b1 in (3.5).",
    "b1_m": "Model leading coefficient b1_hat in (3.5).",
}
