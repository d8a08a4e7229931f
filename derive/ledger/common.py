"""Executable checks of the equation ledger (``derive/ledger/chN.toml``, checks of chapter N in ``chN.py``); the shared machinery.

Each check is a function ``f(arg) -> Result`` registered under a name; a ledger
entry names it as ``check = "name"`` or ``check = "name:arg"``.  A check
*computes* its status (``verified``, ``erratum``, ``fails``, ``not-checkable``);
the test suite compares it with the status recorded in the ledger, so a code
change that breaks a verified entry fails the tests.

Kinds of check:

* symbolic identity: ``sympy.cancel`` of printed - derived is 0;
* numeric identity at random points (seeded ``numpy.random.default_rng``)
  where sympy cannot decide (piecewise, sign, vectors, matrices);
* property tests of claims over random inputs, with the sampling stated in the
  detail; a found counterexample is reported with its input;
* small experiments (estimator runs) where the claim is about sequences.

Derivations are imported from :mod:`derive.topics` / :mod:`derive.errata`
(S's), never re-derived here, except for the equations S's modules do not
cover (estimator algebra, chapter 2, chapters 6 and 7), derived below.
All numbers in details are formatted with 6 significant digits, so the
rendered ``derive/ERRATA.md`` is deterministic.
"""

from __future__ import annotations


from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import sympy

from .. import errata as _E
from ..symbols import plain, u, y_ref
from .transcription import parse

__all__ = ["Result", "CHECKS", "run_check"]

N_POINTS = 200  # random points per numeric identity / property test


@dataclass(frozen=True)
class Result:
    status: str
    detail: str
    input: str = ""
    printed_value: str = ""
    derived_value: str = ""


CHECKS: dict = {}


def check(name):
    def deco(f):
        CHECKS[name] = f
        return f
    return deco


#: the ``printed`` field of every ledger entry (set by :func:`derive.ledger.load`)
_PRINTED_FIELDS: dict[str, str] = {}
#: ids whose ``printed`` field a check has read
_PRINTED_READ: set[str] = set()


def register_printed(fields: dict[str, str]) -> None:
    _PRINTED_FIELDS.update(fields)


def printed_of(eid: str):
    """The ``printed`` field of entry ``eid``, parsed: the transcription a check compares."""
    _PRINTED_READ.add(eid)
    return parse(_PRINTED_FIELDS[eid])


def printed_use(eid: str, check_spec: str) -> str:
    """How entry ``eid``'s ``printed`` field is compared (``compared ...``), or what is wrong."""
    if eid in _PRINTED_READ:
        return "compared by its check"
    from .. import printed as _S_printed

    name, _, arg = check_spec.partition(":")
    keys = [arg] if name == "s_compare" else [k for k in _S_printed.PRINTED if k.startswith(f"({eid}) ")]
    if not keys:
        return "not read by its check and no transcription in derive/printed.py to compare with"
    field = parse(_PRINTED_FIELDS[eid])
    r = rng()
    for k in keys:
        s_form = _S_printed.PRINTED[k]
        if not isinstance(s_form, tuple):
            if _same(field, s_form, r)[0]:
                return f"compared: equals derive/printed.py {k!r}"
            continue
        # a tuple is either the coefficients of a polynomial in u (highest first) or the
        # components of a vector result, of which the field transcribes one
        coeffs = sympy.Poly(sympy.expand(field), u).all_coeffs() if field.has(u) else None
        if coeffs is not None and len(coeffs) == len(s_form) and all(
                _same(a, b, r)[0] for a, b in zip(coeffs, s_form)):
            return f"compared: its coefficients in u are derive/printed.py {k!r}"
        for i, comp in enumerate(s_form):
            if _same(field, comp, r)[0]:
                return f"compared: equals component {i} of derive/printed.py {k!r}"
    return f"differs from derive/printed.py {', '.join(map(repr, keys))}"


def run_check(spec: str) -> Result:
    name, _, arg = spec.partition(":")
    if name not in CHECKS:
        raise KeyError(f"unknown check {name!r}")
    return _cached(name, arg)


@lru_cache(maxsize=None)
def _cached(name, arg):
    return CHECKS[name](arg) if arg else CHECKS[name]()


def g(x) -> str:
    """6 significant digits, deterministic."""
    if isinstance(x, (list, tuple, np.ndarray)):
        return "[" + ", ".join(g(v) for v in np.ravel(np.asarray(x, dtype=float))) + "]"
    x = float(x)
    if x == 0:
        return "0"
    if abs(x) < 1e-8:  # round-off level: platform dependent digits are not printed
        return "<1e-8" if x > 0 else "-<1e-8"
    if abs(x) < 1e-3:
        return f"{x:.2g}"
    return f"{x:.6g}"


def rng(seed=9):
    return np.random.default_rng(seed)


# =========================================================================== S's comparisons


@lru_cache(maxsize=None)
def _comparisons():
    return {c.key: c for c in _E.comparisons()}


def _tuple(e):
    return e if isinstance(e, tuple) else (e,)


def _sym_zero(d) -> bool | None:
    d = plain(sympy.sympify(d))
    if d.has(sympy.Piecewise, sympy.sign, sympy.Max, sympy.Abs):
        return None
    return sympy.cancel(sympy.together(d)) == 0


_RANGES = {
    "b1": (0.2, 2.0, True), "Cz": (-2, 2, False), "y_ref": (-1.5, 1.5, False),
    "alpha": (0.01, 2.0, False), "lam": (0.0, 60.0, False), "M": (1.0, 4.0, False),
    "P_bb": (0.1, 3.0, False), "Pbc_z": (-1.0, 1.0, False), "zPccz": (0.0, 2.0, False),
    "u": (-3, 3, False), "Cz_p": (-2, 2, False), "Cz_m": (-2, 2, False),
    "b1_p": (0.2, 2.0, True), "b1_m": (0.2, 2.0, True), "h": (-2, 2, False),
    "p": (0.1, 3, False), "D": (0, 1, False), "E": (-1, 1, False), "F": (-1, 1, False),
    "u_c": (-2, 2, False), "b5": (0.2, 2.0, True),
}


def _sample(symbols, r, n=N_POINTS):
    pts = {}
    for s_ in symbols:
        lo, hi, signed = _RANGES.get(s_.name, (-2, 2, False))
        v = r.uniform(lo, hi, n)
        if signed:
            v = v * r.choice([-1.0, 1.0], n)
        pts[s_] = v
    return pts


#: A numeric identity needs both sides finite at this fraction of the sampled points at
#: least; below it the comparison scores as infinitely wrong (a formula that is mostly
#: nan/inf where the other is finite, or both mostly non-finite, proves nothing).
MIN_FINITE_FRACTION = 0.9


def _num_compare(pe, de, r, n=N_POINTS):
    """Max relative difference of two expressions at ``n`` seeded random points.

    A point where exactly one side is finite counts as an infinite difference; a
    point where both are non-finite is left out, but if fewer than
    :data:`MIN_FINITE_FRACTION` of the points are finite on both sides the result
    is ``inf``.  Returns ``(error, worst point)``.
    """
    pe, de = plain(sympy.sympify(pe)), plain(sympy.sympify(de))
    syms = sorted(pe.free_symbols | de.free_symbols, key=lambda s_: s_.name)
    pts = _sample(syms, r, n)
    fp = sympy.lambdify(syms, pe, "numpy")
    fd = sympy.lambdify(syms, de, "numpy")
    with np.errstate(all="ignore"):
        a = np.broadcast_to(np.asarray(fp(*[pts[s_] for s_ in syms]), float), (n,))
        b = np.broadcast_to(np.asarray(fd(*[pts[s_] for s_ in syms]), float), (n,))
    fa, fb = np.isfinite(a), np.isfinite(b)
    both = fa & fb
    if both.mean() < MIN_FINITE_FRACTION:
        return np.inf, None
    with np.errstate(all="ignore"):
        err = np.where(both, np.abs(a - b) / np.maximum(1.0, np.abs(b)), 0.0)
    err[fa != fb] = np.inf
    i = int(np.argmax(err))
    return float(err.max()), {s_.name: float(pts[s_][i]) for s_ in syms}


def _same(a, b, r) -> tuple[bool, str]:
    """Is ``a == b`` (symbolic cancel where sympy can decide, else numeric at random points)?"""
    z = _sym_zero(sympy.sympify(a) - sympy.sympify(b))
    if z is None:
        err, _ = _num_compare(a, b, r)
        return err < 1e-9, "numeric"
    return z, "symbolic"


@check("s_compare")
def s_compare(key):
    """Printed vs derived from S's :func:`derive.errata.comparisons` (exact input).

    ``verified`` if they agree; ``notation`` if they differ in general but agree in
    the regulator form y* = 0 (a convention of the section, not a slip); else
    ``erratum``.
    """
    c = _comparisons()[key]
    pv, dv = _tuple(c.printed), _tuple(c.derived)
    r = rng()
    same, how = zip(*(_same(a, b, r) for a, b in zip(pv, dv)))
    method = "symbolic identity (cancel)" if set(how) == {"symbolic"} else (
        f"numeric identity at {N_POINTS} random points (seeded) where sympy cannot decide")
    names = c.components or tuple(str(i) for i in range(len(pv)))
    if all(same):
        return Result("verified", f"printed == derived ({method}); {c.note}")
    bad = [n_ for n_, s_ in zip(names, same) if not s_]
    p_val, d_val = _E._values(c)
    # the regulator reading, numerically (a symbolic cancel of the larger forms is slow)
    regulator = any(sympy.sympify(b).has(y_ref) for b in dv) and all(
        _num_compare(sympy.sympify(a).subs(y_ref, 0), sympy.sympify(b).subs(y_ref, 0), r)[0] < 1e-9
        for a, b in zip(pv, dv))
    if regulator:
        return Result(
            "notation",
            f"printed != derived in general ({method}; differing: {', '.join(bad)}), but printed == "
            f"derived with y* = 0: the printed form is the regulator case. {c.note}",
            input=_E._pt(c.point), printed_value=p_val, derived_value=d_val,
        )
    return Result(
        "erratum",
        f"printed != derived ({method}; differing: {', '.join(bad)}). {c.note}",
        input=_E._pt(c.point), printed_value=p_val, derived_value=d_val,
    )


def schedule_values(schedule, k1, k2, seed, R=50):
    """dualopt's weights of ``schedule`` at ``R`` random (e(k-1), z, u_c), with those inputs.

    The step context is a plain namespace with the three fields the schedules read
    (``R``, ``e_prev``, ``z``), so the check depends on the weights' public
    behaviour only.  Returns ``(alpha, lam, abs_e, zz, u_c)``.
    """
    from types import SimpleNamespace

    import dualopt.controllers.dual  # noqa: F401  (import order: weights <-> controllers)
    from dualopt.weights import Weights

    r = rng(seed)
    e = r.normal(size=R) * 3
    z = r.normal(size=(R, 3))
    uc = r.normal(size=R) * 2
    ctx = SimpleNamespace(R=R, e_prev=e, z=z, k=1, active=np.ones(R, bool))
    a, la, _ = Weights(schedule, k1, k2).evaluate(ctx, u_c=uc)
    return np.asarray(a), np.asarray(la), np.abs(e), np.einsum("rp,rp->r", z, z), uc
