"""Better-conditioned forms of derived expressions, and a record of what they replaced.

The golden vectors measure every generated function against high-precision values
(derive/ACCURACY.md).  Where the form sympy's derivation produces loses more than
1e-10 relative in double precision near a degenerate case, and an algebraically equal
form does not, :mod:`derive.topics` emits the latter through one of the rewrites below.
Each rewrite is applied by sympy (never typed by hand), checked to be an identity, and
recorded in :data:`REWRITTEN` with the form it replaced, so the accuracy report can show
the error before and after.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy

__all__ = ["Rewrite", "REWRITTEN", "record", "powers_of_shift", "shifted", "one_fraction",
           "compensated_learning_bound", "positive_identity"]


@dataclass(frozen=True)
class Rewrite:
    """One rewritten function: its expressions before and after, and why."""

    topic: str
    func: str
    before: tuple[sympy.Expr, ...]
    after: tuple[sympy.Expr, ...]
    why: str
    #: For a rewrite of one subexpression (``after = before.xreplace({old: new})``): ``(old, new)``,
    #: an identity for positive symbols (checked with :func:`positive_identity`); None: whole expressions.
    part: tuple[sympy.Expr, sympy.Expr] | None = None


def positive_identity(old: sympy.Expr, new: sympy.Expr) -> bool:
    """Whether ``old == new`` for positive values of their symbols (``ratio_inf`` read as ``/``)."""
    from .symbols import ratio_inf

    def plain(e):
        return sympy.sympify(e).doit().replace(ratio_inf, lambda a, b: a / b)

    pos = {x: sympy.Symbol(x.name + "_pos", positive=True) for x in (old.free_symbols | new.free_symbols)}
    return sympy.simplify((plain(old) - plain(new)).xreplace(pos)) == 0


#: ``(topic, function) -> Rewrite`` for every function emitted in a rewritten form.
REWRITTEN: dict[tuple[str, str], Rewrite] = {}


def record(topic: str, func: str, before, after, why: str) -> tuple[sympy.Expr, ...]:
    """Register ``after`` as the emitted form of ``before`` (checked to be an identity)."""
    before = tuple(sympy.sympify(e) for e in before)
    after = tuple(after)
    for b, a in zip(before, after):
        assert sympy.cancel(b - a.doit()) == 0, (topic, func, b, a)
    REWRITTEN[(topic, func)] = Rewrite(topic, func, before, after, why)
    return after


def powers_of_shift(topic: str, func: str, exprs, var: sympy.Symbol, at: int, why: str):
    """Each polynomial in ``var`` of ``exprs`` as a polynomial in ``(var - at)``.

    ``var - at`` is kept as one unevaluated quantity, so the emitted code forms it first:
    for ``var`` near ``at`` that difference is exact in floating point (Sterbenz), while
    the expanded powers of ``var`` cancel.
    """
    w = sympy.Dummy("w", real=True)
    shift = sympy.UnevaluatedExpr(var - at)
    out = []
    for e in exprs:
        p = sympy.Poly(sympy.expand(sympy.sympify(e).subs(var, w + at)), w)
        out.append(sympy.Add(*[sympy.factor_terms(c) * shift**k for (k,), c in p.terms()]))
    return record(topic, func, exprs, out, why)


def shifted(topic: str, func: str, exprs, var: sympy.Symbol, at: int, why: str):
    """``exprs`` with ``var`` replaced by ``(var - at) + at``, ``var - at`` kept unevaluated.

    No expansion: the structure stays, but every ``var + x - at`` becomes
    ``(var - at) + x``, exact in floating point for ``var`` near ``at``.
    """
    shift = sympy.UnevaluatedExpr(var - at) + at
    out = [sympy.sympify(e).xreplace({var: shift}) for e in exprs]
    return record(topic, func, exprs, out, why)


def one_fraction(topic: str, func: str, exprs, why: str):
    """Each expression of ``exprs`` as one cancelled fraction (``sympy.cancel``).

    For ``a - b/c`` with ``b/c`` close to ``a`` this removes the cancellation when the
    combined numerator simplifies (e.g. the least-squares update ``P_bb - (P_bb u +
    Pbc_z)**2/(1 + h'Ph) = (P_bb (1 + zPccz) - Pbc_z**2)/(1 + h'Ph)``).
    """
    out = [sympy.cancel(sympy.sympify(e)) for e in exprs]
    return record(topic, func, exprs, out, why)


def compensated_learning_bound(topic: str, func: str, exprs, why: str):
    """``sqrt(lam/alpha) - M`` in ``exprs`` replaced by ``(lam - alpha M**2)/(sqrt(lam alpha) + alpha M)``.

    The difference of two nearly equal O(1) numbers at the learning threshold
    ``sqrt(lam/alpha) = M`` loses about ``M/(sqrt(lam/alpha) - M)`` units of roundoff,
    since ``sqrt`` rounds before the subtraction.  The new numerator is :class:`sub_sq`
    (exact parts), the denominator a sum of non-negative terms, so the new form is
    accurate to a few units of roundoff wherever both are defined.  For ``alpha = 0``
    both read ``lam/alpha`` as its limit (:class:`derive.symbols.ratio_inf`): ``+inf``
    for ``lam > 0``; for ``lam = alpha = 0`` the old difference is ``-M`` and the new one
    ``0``, and the callers clip it with ``Max(0, .)``, so the bound is 0 in both.  The
    identity is checked by sympy for ``lam, alpha, M > 0``.
    """
    from .symbols import M, alpha, lam, ratio_inf, sub_sq

    old = sympy.sqrt(ratio_inf(lam, alpha)) - M
    new = ratio_inf(sub_sq(lam, alpha, M), sympy.sqrt(lam * alpha) + alpha * M)
    assert positive_identity(old, new)
    before = tuple(sympy.sympify(e) for e in exprs)
    after = tuple(e.xreplace({old: new}) for e in before)
    assert after != before, (topic, func, "no sqrt(lam/alpha) - M to rewrite")
    REWRITTEN[(topic, func)] = Rewrite(topic, func, before, after, why, part=(old, new))
    return after
