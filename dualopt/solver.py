"""Batch bracketing solver for the stationarity equations of the dual laws.

The dual laws of chapters 3-6 choose u(k-1) as the root of dV/du = 0 that
lies between the bounds of the thesis's Lemma 1 ((4.10)-(4.11), (5.15)-(5.18),
(6.14)-(6.19)). This module solves a whole batch of such problems at once
(leading axis ``R``, no Python loop over runs):

* :func:`bisect` -- the interval halving of Fig. 3.6;
* :func:`chandrupatla` -- Chandrupatla's safeguarded inverse-quadratic method
  (the default: same guarantee as bisection, superlinear near the root);
* :func:`newton` -- Newton's method on dV/du using d2V/du2, safeguarded by
  bisection so that every iterate stays inside the bracket;
* :func:`real_roots` / :func:`global_minimise` -- every real root of the
  stationarity quintic (isolated by the roots of its derivatives, elementwise:
  one definition for both engines) and the one of
  lowest cost, optionally inside a box ``|u| <= u_max``; this is the fallback
  when the printed bounds do not bracket, and the reference of the tests.

Every solver stops on the rule

.. math:: |u_{hi} - u_{lo}| \\le \\mathrm{xtol} + \\mathrm{rtol}\\,|u|,

(or an exact zero of dV/du) and returns a :class:`SolveResult`, shaped like
:class:`scipy.optimize.RootResults` but with one entry per batch element.
A bracket counts as valid when dV/du is finite at both ends and
``dV(lo) * dV(hi) <= 0`` (a root exactly at a bound counts). Invalid brackets
are never "solved" (no midpoint is returned): :func:`solve_bracketed` gives
those elements the global minimiser instead and marks them
``bracket-invalid`` -- or ``bracket-roundoff`` where that minimiser lies
between the bounds (no sign change detected only through round-off at a
bound; decided here, so every caller and every re-solve agree).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import Callable

import numpy as np

from dualopt.elementwise import (anyof, clip, column, finite_or_zero, land, lnot, lor, nan_columns, ncols, put_at,
                                 put_rows, rows_of, set_column, stacked_count, stacked_left, stacked_right,
                                 stacked_rows, take, take_rows, unstack, where)
from dualopt.objectives import EXTERNAL, external, law_d2V, law_dV, law_V

Array = np.ndarray
Fun = Callable[[Array], Array]

_EPS = np.finfo(float).eps


class Status(IntEnum):
    """Per-element outcome of a solve (stored as ``int8`` arrays)."""

    CONVERGED = 0
    #: dV/du has no sign change over the given bracket (or the bounds are not
    #: finite); the element was given the global minimiser instead.
    BRACKET_INVALID = 1
    MAX_ITERATIONS = 2
    NON_FINITE = 3
    #: dV/du has no sign change detected at the bounds, but the global
    #: minimiser (given instead) lies between them: round-off at a bound
    #: (dV/du ~ 0 there), not a counterexample to Lemma 1. Decided by
    #: :func:`solve_bracketed` (one place for every caller).
    BRACKET_ROUNDOFF = 4
    #: The controller applied an input other than the solver's (set by the
    #: controller, never by a solver): e.g. u = 0 of dual pole placement
    #: before any Sylvester design exists (Remark 1, ch. 6).
    OVERRIDDEN = 5


STATUS_NAMES = {int(s): s.name.lower().replace("_", "-") for s in Status}


def status_names(status: Array) -> Array:
    """Names (``"converged"``, ``"bracket-invalid"``, ...) for status codes."""
    return np.array([STATUS_NAMES[int(s)] for s in np.ravel(status)], dtype=object).reshape(np.shape(status))


@dataclass
class SolveResult:
    """Outcome of a batched solve, one entry per batch element.

    Attributes
    ----------
    root : (R,) float
        The chosen u. For ``bracket-invalid`` elements (after
        :func:`solve_bracketed`) it is the global minimiser; for
        ``non-finite`` elements it is NaN only inside this object -- the
        controllers never pass it on (they record an event and fall back).
    converged : (R,) bool
        ``status == converged``.
    status : (R,) int8
        :class:`Status` codes; :attr:`flag` gives the names.
    iterations, function_calls : (R,) int
        Iterations of the method and evaluations of the function(s) for each
        element (the bracket check counts two calls).
    bracket_valid : (R,) bool
        Whether the given bracket brackets a root of dV/du.
    method : str
    """

    root: Array
    converged: Array
    status: Array
    iterations: Array
    function_calls: Array
    bracket_valid: Array
    method: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def flag(self) -> Array:
        """The status codes as names (``status_names``)."""
        return status_names(self.status)

    def __len__(self) -> int:
        return int(self.root.shape[0])


# ------------------------------------------------------------------ elementwise cores
# The functions below down to ``solve_core`` are the one definition of the solvers. They are
# written elementwise (see dualopt.elementwise): run as Python they take (R,) arrays and
# decide a batch; dualopt.compiled compiles the same code for scalars with numba. ``fun(u, pr)``
# is dV/du with its parameters ``pr`` (unused by the batched wrappers, which close over them).
# Status codes as plain ints (compile-time constants for numba); Status names them.
CONVERGED, BRACKET_INVALID, MAX_ITERATIONS, NON_FINITE, BRACKET_ROUNDOFF, OVERRIDDEN = 0, 1, 2, 3, 4, 5
#: method codes of :func:`solve_core`
CHANDRUPATLA, BISECT, NEWTON = 0, 1, 2


def bracket_ok(lo, hi, f_lo, f_hi):
    """Whether ``[lo, hi]`` brackets a root: finite ends, finite values of opposite sign.

    .. math:: \\operatorname{sign} V'(lo)\\,\\operatorname{sign} V'(hi) \\le 0

    A value exactly zero at a bound counts (the bound is a root).
    """
    return land(land(np.isfinite(f_lo), np.isfinite(f_hi)),
                land(np.sign(f_lo) * np.sign(f_hi) <= 0, land(np.isfinite(lo), np.isfinite(hi))))


def _start(lo, hi, f_lo, f_hi):
    """``(valid, root, status, active)`` before iterating: a root exactly at a bound is done."""
    valid = bracket_ok(lo, hi, f_lo, f_hi)
    at_lo = land(valid, f_lo == 0)
    at_hi = land(land(valid, f_hi == 0), lnot(at_lo))
    root = where(at_lo, lo, where(at_hi, hi, np.nan))
    status = where(lnot(valid), BRACKET_INVALID, where(lor(at_lo, at_hi), CONVERGED, MAX_ITERATIONS))
    return valid, root, status, land(valid, status != CONVERGED)


def _counted(f, active, status, iters):
    """Count an evaluation for every active element; a non-finite value ends it as ``non-finite``."""
    bad = land(active, lnot(np.isfinite(f)))
    return iters + where(active, 1, 0), where(bad, NON_FINITE, status), land(active, lnot(bad))


def bisect_core(which, pr, lo, hi, f_lo, f_hi, xtol, rtol, maxiter):
    """Interval halving (Fig. 3.6): ``(root, status, iterations, bracket_valid)``.

    Each iteration evaluates F(Mid) and moves the end whose F has the sign of
    F(Mid) to Mid; stops when :math:`|u_{hi} - u_{lo}| \\le xtol + rtol|u_{mid}|`
    or F(Mid) = 0 and returns the midpoint of the final interval.
    """
    valid, root, status, active = _start(lo, hi, f_lo, f_hi)
    iters = where(valid, 0, 0)
    a, b, fa = lo, hi, f_lo
    for _ in range(maxiter):
        if not anyof(active):
            break
        mid = 0.5 * (a + b)
        fm = law_dV(which, mid, pr)
        iters, status, active = _counted(fm, active, status, iters)
        zero = land(active, fm == 0)
        same = np.sign(fm) == np.sign(fa)
        move_a = land(land(active, same), lnot(zero))
        move_b = land(land(active, lnot(same)), lnot(zero))
        a = where(move_a, mid, a)
        fa = where(move_a, fm, fa)
        b = where(move_b, mid, b)
        done = land(active, lor(zero, np.abs(b - a) <= xtol + rtol * np.abs(0.5 * (a + b))))
        root = where(done, where(zero, mid, 0.5 * (a + b)), root)
        status = where(done, CONVERGED, status)
        active = land(active, lnot(done))
    root = where(active, 0.5 * (a + b), root)  # max-iterations: best estimate, flagged
    return root, status, iters, valid


def chandrupatla_core(which, pr, lo, hi, f_lo, f_hi, xtol, rtol, maxiter):
    """Chandrupatla's method (1997): ``(root, status, iterations, bracket_valid)``.

    Inverse quadratic interpolation safeguarded by bisection; each iterate
    stays inside the current bracket ``[a, b]`` at least
    ``tol = (xtol + rtol |u|) / 2`` from its ends. Stops when
    :math:`|b - a| \\le xtol + rtol|u_m|` (``u_m`` the end of smaller
    :math:`|V'|`, returned; on a tie :math:`|V'(a)| = |V'(b)|` the end ``b``
    kept from the previous bracket, not the newest iterate ``a``) or V' is
    exactly zero there.
    """
    valid, root, status, active = _start(lo, hi, f_lo, f_hi)
    iters = where(valid, 0, 0)
    # Chandrupatla's notation: b, a = the two bracket ends, c the previous a.
    b, fb = lo, f_lo
    a, fa = hi, f_hi
    c, fc = a, fa
    t = where(valid, 0.5, 0.5)
    xm = where(np.abs(fa) < np.abs(fb), a, b)
    for _ in range(maxiter if anyof(active) else 0):
        xt = a + t * (b - a)
        ft = law_dV(which, xt, pr)
        iters = iters + where(active, 1, 0)
        # A non-finite V' ends the element as non-finite below; the updates are gated by the active flag from
        # before this evaluation (not by its finiteness), so the finite check is off the loop's dependency chain
        # (compiled, 1.25x faster per solve); an ended element's a, b, c are never read again.
        ok = np.isfinite(ft)
        # same sign as a: c <- a ; otherwise c <- b, b <- a. (ft > 0) == (fa > 0) is np.sign(ft) == np.sign(fa)
        # wherever it matters: fa != 0 on an active element, and ft = 0 ends the solve at xt either way.
        same = land((ft > 0) == (fa > 0), active)
        other = land(active, lnot(same))
        c = where(same, a, where(other, b, c))
        fc = where(same, fa, where(other, fb, fc))
        b = where(other, a, b)
        fb = where(other, fa, fb)
        a = where(active, xt, a)
        fa = where(active, ft, fa)
        use_a = np.abs(fa) < np.abs(fb)
        xm = where(use_a, a, b)
        fm = where(use_a, fa, fb)
        tol = 0.5 * (xtol + rtol * np.abs(xm))
        width = np.abs(b - a)
        done = land(land(active, ok), lor(fm == 0, width <= 2 * tol))
        tlim = where(width > 0, tol / width, 0.5)
        xi = (a - b) / (c - b)
        phi = (fa - fb) / (fc - fb)
        iqi = land(phi**2 < xi, (1 - phi) ** 2 < 1 - xi)
        t_iqi = fa / (fb - fa) * fc / (fb - fc) + (c - a) / (b - a) * fa / (fc - fa) * fb / (fc - fb)
        t = clip(where(land(iqi, np.isfinite(t_iqi)), t_iqi, 0.5), tlim, 1 - tlim)
        root = where(done, xm, root)
        status = where(done, CONVERGED, where(land(active, lnot(ok)), NON_FINITE, status))
        active = land(land(active, ok), lnot(done))
        if not anyof(active):
            break
    root = where(active, xm, root)
    return root, status, iters, valid


def newton_core(which, pr, lo, hi, f_lo, f_hi, xtol, rtol, maxiter):
    """Newton on V' safeguarded by bisection: ``(root, status, iterations, bracket_valid)``.

    Starts at the bracket midpoint; a step :math:`u - V'/V''` is taken when it
    lands strictly inside the current bracket and is at most half the step
    before, otherwise the step is a bisection. Stops when
    :math:`|u_{hi} - u_{lo}| \\le xtol + rtol|u|`, when the Newton correction
    is below half of that, or when V'(u) = 0.
    """
    valid, root, status, active = _start(lo, hi, f_lo, f_hi)
    iters = where(valid, 0, 0)
    a, b, fa = lo, hi, f_lo
    x = 0.5 * (a + b)
    dx_old = np.abs(b - a)
    for _ in range(maxiter):
        if not anyof(active):
            break
        fx = law_dV(which, x, pr)
        dfx = law_d2V(which, x, pr)
        iters, status, active = _counted(fx, active, status, iters)
        zero = land(active, fx == 0)
        root = where(zero, x, root)
        status = where(zero, CONVERGED, status)
        active = land(active, lnot(zero))
        same = np.sign(fx) == np.sign(fa)
        a = where(land(active, same), x, a)
        fa = where(land(active, same), fx, fa)
        b = where(land(active, lnot(same)), x, b)
        step = fx / dfx
        xn = x - step
        ok = land(land(np.isfinite(xn), xn > np.minimum(a, b)),
                  land(xn < np.maximum(a, b), np.abs(step) <= 0.5 * dx_old))
        x_new = where(ok, xn, 0.5 * (a + b))
        dx_old = where(ok, np.abs(step), 0.5 * np.abs(b - a))
        tol = xtol + rtol * np.abs(x_new)
        done = land(active, lor(np.abs(b - a) <= tol, land(ok, np.abs(step) <= 0.5 * tol)))
        root = where(done, x_new, root)
        status = where(done, CONVERGED, status)
        active = land(active, lnot(done))
        x = where(active, x_new, x)
    root = where(active, x, root)
    return root, status, iters, valid


def _cheaper(which, pr, x, u, best):
    """Keep candidate ``x`` where its finite cost is lower than ``best`` (first wins ties)."""
    V = law_V(which, finite_or_zero(x), pr)
    V = where(land(np.isfinite(x), np.isfinite(V)), V, np.inf)
    better = V < best
    return where(better, x, u), where(better, V, best)


def global_min_core(which, pr, roots, has_umax, u_max, extra, has_extra):
    """The candidate of least cost: ``(u, V, at_bound)``.

    .. math:: u^\\star = \\arg\\min \\{ V(r) : p(r) = 0,\\ |r| \\le u_{max} \\}
              \\cup \\{\\pm u_{max}\\} \\cup \\{\\mathrm{extra}\\}

    ``roots`` are the real roots of the stationarity polynomial (NaN-padded,
    last axis); with ``has_umax`` roots outside the box are dropped, the box
    ends are candidates and ``extra`` is clipped to the box. u is NaN where
    no candidate has a finite cost.
    """
    u = np.nan
    best = np.inf
    for j in range(roots.shape[-1]):
        r = column(roots, j)
        u, best = _cheaper(which, pr, where(land(has_umax, lnot(np.abs(r) <= u_max)), np.nan, r), u, best)
    if has_umax:
        u, best = _cheaper(which, pr, -u_max, u, best)
        u, best = _cheaper(which, pr, u_max, u, best)
    if has_extra:
        u, best = _cheaper(which, pr, where(has_umax, clip(extra, -u_max, u_max), extra), u, best)
    u = where(np.isfinite(best), u, np.nan)
    return u, best, land(has_umax, np.abs(u) == u_max)


def roundoff_status(status, root, lo, hi, at_bound, roundoff_tol):
    """``bracket-invalid`` -> ``bracket-roundoff`` where the chosen root lies between the bounds.

    Within :math:`\\mathrm{roundoff\\_tol}\\,(1 + \\max(|lo|, |hi|))` and not a
    box end: no sign change was detected only because dV/du ~ 0 at a bound.
    """
    a = np.minimum(lo, hi)
    b = np.maximum(lo, hi)
    tol = roundoff_tol * (1 + np.maximum(np.abs(a), np.abs(b)))
    inside = land(land(np.isfinite(root), land(np.isfinite(a), np.isfinite(b))),
                  land(root >= a - tol, root <= b + tol))
    return where(land(land(status == BRACKET_INVALID, inside), lnot(at_bound)), BRACKET_ROUNDOFF, status)


def solve_core(method, which, pr, coeffs, lo, hi, xtol, rtol, maxiter, has_umax, u_max, have_global,
               roundoff_tol):
    """:func:`solve_bracketed` for one problem (scalars) or a batch (arrays).

    Returns ``(root, status, iterations, bracket_valid, fallback, at_bound)``.
    ``method`` is :data:`CHANDRUPATLA`, :data:`BISECT` or :data:`NEWTON`;
    ``which`` and ``pr`` name the law (:mod:`dualopt.objectives`); ``have_global`` whether V
    and the quintic ``coeffs`` may be used for the global minimiser.
    """
    f_lo = law_dV(which, lo, pr)
    f_hi = law_dV(which, hi, pr)
    if method == BISECT:
        root, status, iters, valid = bisect_core(which, pr, lo, hi, f_lo, f_hi, xtol, rtol, maxiter)
    elif method == NEWTON:
        root, status, iters, valid = newton_core(which, pr, lo, hi, f_lo, f_hi, xtol, rtol, maxiter)
    else:
        root, status, iters, valid = chandrupatla_core(which, pr, lo, hi, f_lo, f_hi, xtol, rtol, maxiter)
    need = lor(lnot(valid), status == NON_FINITE)
    at_bound = land(need, False)
    if have_global and (has_umax or anyof(need)):
        # step 3: never a midpoint -- the global minimiser; step 4: the constrained minimiser
        extra = where(lor(need, np.abs(root) > u_max), np.nan, root)
        take = lor(need, has_umax)
        g, _, g_at = global_min_core(which, pr, real_roots_where(take, coeffs), has_umax, u_max, extra, has_umax)
        root = where(take, g, root)
        at_bound = where(take, g_at, at_bound)
        status = where(land(take, lnot(np.isfinite(g))), NON_FINITE, status)
        # alpha = 0 < lam: the far printed bound is infinite (the alpha -> 0 limit of (4.11), (5.18),
        # (6.16)-(6.19): sqrt(lam / alpha) -> inf), so Lemma 1's bracket is the half-line from the near bound
        # u_c toward sign(hi) infinity. dV/du points into it at u_c and V grows like b1^2 u^2 along it, so it
        # brackets; its minimiser is the global one (the learning term decreases away from its centre, which
        # lies on the other side of u_c, and the tracking term is larger at the mirror point), which is what
        # the global fallback just computed: the law's own u, not an invalid bracket.
        half = land(land(np.isfinite(lo), np.isinf(hi)), land(np.sign(hi) * f_lo <= 0, np.isfinite(g)))
        status = where(land(half, status == BRACKET_INVALID), CONVERGED, status)
        valid = lor(valid, half)
    elif anyof(need):
        root = where(need, np.nan, root)
    return root, roundoff_status(status, root, lo, hi, at_bound, roundoff_tol), iters, valid, need, at_bound


# ------------------------------------------------------------------ polynomial roots (elementwise)
#: real roots of magnitude above this are not looked for (the bound keeps every power of x finite)
ROOT_BOUND = 1e50
#: most safeguarded Newton steps per isolating interval (bisection alone needs < 2200 on [-1e50, 1e50])
ROOT_MAXITER = 300
#: most splitting steps after them (:func:`_split`): the exponent range of a double halves each step until the
#: bracket spans at most a factor 2 (< 12 steps), a bracket holding 0 splits once at 0, then bisection reaches two
#: adjacent floats in < 54 steps -- so every isolating interval ends resolved, none with an unconverged iterate
ROOT_SPLITS = 100
#: the smallest normal float: a zero end of a bracket, for :func:`_split`'s geometric mean
_TINY = np.finfo(float).tiny


def _level_coefficients(c, d, L, inv, out):
    """``out[0..L]``: the coefficients of :math:`q_L = p^{(d-L)}` (degree <= L, highest power first) of
    :math:`p(x) = \\sum_i c_i x^{d-i}`, scaled by ``inv``."""
    for i in range(L + 1):
        f = inv * column(c, i)
        for j in range(d - L):
            f = f * (d - i - j)
        set_column(out, i, f)


def _horner(lc, L, x):
    """:math:`q(x)`, :math:`q'(x)` and :math:`\\sum_i |lc_i| |x|^{L-i}` (the scale of the rounding
    error of q) of the degree-L coefficients ``lc`` (Horner)."""
    q = 0.0 * x
    dq = 0.0 * x
    qa = 0.0 * x
    ax = np.abs(x)
    for i in range(L + 1):
        dq = dq * x + q
        q = q * x + column(lc, i)
        qa = qa * ax + np.abs(column(lc, i))
    return q, dq, qa


def _same_sign(a, b):
    return lor(land(a > 0, b > 0), land(a < 0, b < 0))


def _split(lo, hi):
    """A point strictly inside ``lo < hi`` that needs no scale: 0 where the bracket holds 0 inside; on one side
    of 0, where the ends differ by more than a factor 2, their geometric mean (sign * sqrt(|lo|) sqrt(|hi|), a
    zero end taken as :data:`_TINY`), which halves the bracket's exponent range; otherwise the midpoint."""
    inside = land(lo < 0, hi > 0)
    alo, ahi = np.abs(lo), np.abs(hi)
    small = np.maximum(np.minimum(alo, ahi), _TINY)
    big = np.maximum(alo, ahi)
    geo = where(hi > 0, 1.0, -1.0) * (np.sqrt(small) * np.sqrt(big))
    return where(inside, 0.0, where(big > 2.0 * small, geo, 0.5 * lo + 0.5 * hi))


def _interval_root(lc, L, a, b):
    """The root of :math:`q_L` in :math:`(a, b]`, NaN where it has none (no sign change, or a >= b).

    :math:`q_L` is monotone there (a and b are consecutive roots of :math:`q_L' = q_{L-1}`, or the
    root bound), so there is at most one. Newton's steps from the midpoint, each kept only inside the
    bracket (a bisection step otherwise), until q(x) is at the level of its rounding error, or the step
    or the bracket is at round-off. A root many orders of magnitude from the midpoint (``u^5 + 1e300 u^4 - 1``:
    roots +-1e-75 in a bracket of width 1e50, where each Newton step shrinks x by a constant factor) is not
    reached in :data:`ROOT_MAXITER` steps; then splitting steps (:func:`_split`, no Newton) take the bracket to
    it, at most :data:`ROOT_SPLITS` of them. A batch iterates on its unfinished runs only (:func:`take`,
    :func:`put_at`; on average about a sixth of the batch is still iterating), the compiled engine on
    its one run: the same operations on each run's numbers either way.
    """
    fa, _, _ = _horner(lc, L, a)
    fb, _, _ = _horner(lc, L, b)
    has = land(a < b, lor(land(lnot(_same_sign(fa, fb)), fa != 0), fb == 0))
    root = where(land(has, fb == 0), b, np.nan)
    active = land(has, fb != 0)
    # the unfinished runs: their numbers in the batch (at) and their values
    at = rows_of(active)
    c = take_rows(active, lc)
    lo, hi, flo = take(active, a), take(active, b), take(active, fa)
    x = 0.5 * lo + 0.5 * hi
    go = take(active, active)
    for it in range(ROOT_MAXITER + ROOT_SPLITS):
        if not anyof(go):
            break
        splits = it >= ROOT_MAXITER  # Newton has not converged: split the bracket (a Python bool, both engines)
        q, dq, qa = _horner(c, L, x)
        up = _same_sign(q, flo)  # q(x) has the sign of q(lo): the root is above x
        lo = where(up, x, lo)
        flo = where(up, q, flo)
        hi = where(lnot(up), x, hi)
        step = q / where(dq == 0, 1.0, dq)
        xn = x - step
        newton = land(land(dq != 0, land(xn > lo, xn < hi)), not splits)
        mid = _split(lo, hi) if splits else 0.5 * lo + 0.5 * hi
        resolved = lnot(land(mid > lo, mid < hi))  # the bracket is two adjacent floats
        noise = np.abs(q) <= 4.0 * _EPS * qa  # q(x) is at the level of its own rounding error: x is the root
        small = land(newton, np.abs(step) <= 4.0 * _EPS * np.abs(x))
        conv = lor(lor(q == 0, noise), lor(resolved, small))
        root = put_at(root, at, conv, where(lor(q == 0, noise), x, where(newton, xn, mid)))
        go = lnot(conv)
        x = where(newton, xn, mid)
        at, c, lo, hi, flo, x = take(go, at), take_rows(go, c), take(go, lo), take(go, hi), take(go, flo), take(go, x)
        go = take(go, go)
    return put_at(root, at, go, x)  # not reached with go set (see ROOT_SPLITS); it would be the last iterate


def real_roots_core(coeffs):
    """Every real root of the polynomial ``coeffs`` (highest power first), in ascending order, NaN where an
    isolating interval holds none (one definition for both engines; :func:`real_roots` sorts NaN last).

    The roots of :math:`p` are separated by those of :math:`p'` (Rolle), so the roots of the derivatives
    :math:`q_L = p^{(d-L)}` are found from L = 1 (linear) up to L = d: the roots of :math:`q_{L-1}`, with
    :math:`\\pm B`, cut the line into intervals on which :math:`q_L` is monotone, and each interval with a
    sign change holds exactly one root (:func:`_interval_root`). :math:`B = 1 + \\max_j |c_j / c_{lead}|`
    (Cauchy's bound; by Gauss-Lucas it bounds the derivatives' roots too), at most :data:`ROOT_BOUND`.
    Where an interval holds no root its left end stands in for the root in the next level's cuts
    (an extra cut only splits an interval of monotony). Exactly zero leading coefficients lower the
    degree; a non-finite or all-zero row has no roots. A double root of p is found to about
    sqrt(eps), once or as a close pair where round-off makes p change sign near it, and missed where
    p keeps its sign (the eigenvalue method this replaces reported a near-real complex pair there:
    for the minimisers such a point is an inflection, not a minimum). Real arithmetic only, and the
    same operations on a batch and on one polynomial, so both engines get the same bits.
    """
    d = ncols(coeffs) - 1
    c0 = column(coeffs, 0)
    ok = np.isfinite(c0)
    cmax = 0.0 * c0
    lead = 0.0 * c0
    for i in range(d + 1):
        ci = column(coeffs, i)
        ok = land(ok, np.isfinite(ci))
        cmax = np.maximum(cmax, np.abs(ci))
        lead = where(lead == 0, ci, lead)
    good = land(ok, cmax > 0)
    inv = 1.0 / where(good, cmax, 1.0)
    lead_s = np.maximum(where(good, np.abs(lead) * inv, 1.0), 1.0 / ROOT_BOUND)
    B = where(good, np.minimum(1.0 + 1.0 / lead_s, ROOT_BOUND), 0.0)  # Cauchy's bound
    roots = nan_columns(c0, d)
    lc = nan_columns(c0, d + 1)
    cuts = nan_columns(c0, d + 1)
    for L in range(1, d + 1):
        _level_coefficients(coeffs, d, L, inv, lc)
        # the cuts -B, the roots of q_(L-1), B: the L intervals (cut t, cut t + 1] of q_L
        set_column(cuts, 0, -B)
        for t in range(L - 1):
            set_column(cuts, t + 1, column(roots, t))
        set_column(cuts, L, B)
        # every interval of every run as one batch (compiled: one interval after the other)
        rows = stacked_rows(lc, L)
        for t in range(stacked_count(L)):
            a = stacked_left(cuts, L, t)
            r = _interval_root(rows, L, a, stacked_right(cuts, L, t))
            unstack(roots, L, t, where(np.isfinite(r), r, a) if L < d else r)
    return roots


def real_roots_where(want, coeffs):
    """:func:`real_roots_core` for the runs ``want`` marks, NaN rows for the others (a batch finds the roots
    of those runs only: :func:`dualopt.elementwise.take_rows`)."""
    return put_rows(want, real_roots_core(take_rows(want, coeffs)), column(coeffs, 0))


#: the elementwise definitions above, compiled for scalars by :mod:`dualopt.compiled`
ELEMENTWISE = ("bracket_ok", "_start", "_counted", "bisect_core", "chandrupatla_core", "newton_core", "_cheaper",
               "global_min_core", "roundoff_status", "solve_core", "_level_coefficients", "_horner",
               "_same_sign", "_split", "_interval_root", "real_roots_core", "real_roots_where")


# ------------------------------------------------------------------ batched wrappers
def check_bracket(f_lo: Array, f_hi: Array) -> Array:
    """True where ``[lo, hi]`` brackets a root: finite values of opposite sign (:func:`bracket_ok`)."""
    f_lo = np.asarray(f_lo, dtype=float)
    with np.errstate(all="ignore"):
        return bracket_ok(0.0, 0.0, f_lo, np.asarray(f_hi, dtype=float))


def _batch(fun: Fun | None):
    """``fun(u)`` on (R,) arrays as float values, or None."""
    if fun is None:
        return None

    def f(u):
        return np.asarray(fun(u), dtype=float)
    return f


def _bounds(lo, hi):
    lo, hi = np.broadcast_arrays(np.array(lo, dtype=float).ravel(), np.array(hi, dtype=float).ravel())
    return lo.copy(), hi.copy()


def _run(core, dV, d2V, method: str, lo, hi, xtol, rtol, maxiter, f_lo, f_hi, calls_per_iter: int) -> SolveResult:
    lo, hi = _bounds(lo, hi)
    pr = external(None, _batch(dV), _batch(d2V), lo.shape[0])
    with np.errstate(all="ignore"):
        f_lo = np.asarray(law_dV(EXTERNAL, lo, pr) if f_lo is None else f_lo, dtype=float)
        f_hi = np.asarray(law_dV(EXTERNAL, hi, pr) if f_hi is None else f_hi, dtype=float)
        root, status, iters, valid = core(EXTERNAL, pr, lo, hi, f_lo, f_hi, xtol, rtol, maxiter)
    return _result(root, status, iters, valid, method, calls_per_iter)


def _result(root, status, iters, valid, method, calls_per_iter) -> SolveResult:
    R = np.shape(valid)[0]
    status = np.broadcast_to(status, (R,)).astype(np.int8)
    iters = np.broadcast_to(iters, (R,)).astype(np.int64)
    return SolveResult(np.broadcast_to(root, (R,)).astype(float), status == Status.CONVERGED, status, iters,
                       2 + calls_per_iter * iters, np.asarray(valid, bool), method)


def bisect(fun: Fun, lo, hi, *, xtol: float = 1e-12, rtol: float = 4 * _EPS, maxiter: int = 200,
           f_lo=None, f_hi=None) -> SolveResult:
    """Interval halving of Fig. 3.6 for a batch of brackets (:func:`bisect_core`).

    Parameters
    ----------
    fun : callable
        ``fun(u)`` with ``u`` of shape ``(R,)`` returns ``(R,)`` values of
        dV/du (elementwise; all elements are evaluated every call, only the
        active ones are counted).
    lo, hi : (R,) arrays
        The bounds (in either order).
    f_lo, f_hi : optional (R,) arrays
        ``fun(lo)``, ``fun(hi)`` if already known.
    """
    return _run(bisect_core, fun, None, "bisect", lo, hi, xtol, rtol, maxiter, f_lo, f_hi, 1)


def chandrupatla(fun: Fun, lo, hi, *, xtol: float = 1e-12, rtol: float = 4 * _EPS, maxiter: int = 100,
                 f_lo=None, f_hi=None) -> SolveResult:
    """Chandrupatla's method, vectorised over the batch (:func:`chandrupatla_core`); parameters as :func:`bisect`."""
    return _run(chandrupatla_core, fun, None, "chandrupatla", lo, hi, xtol, rtol, maxiter, f_lo, f_hi, 1)


def newton(fun: Fun, dfun: Fun, lo, hi, *, xtol: float = 1e-12, rtol: float = 4 * _EPS, maxiter: int = 100,
           f_lo=None, f_hi=None) -> SolveResult:
    """Safeguarded Newton on dV/du (:func:`newton_core`); ``dfun`` is d2V/du2.

    ``function_calls`` counts evaluations of V' and V'' separately.
    """
    return _run(newton_core, fun, dfun, "newton", lo, hi, xtol, rtol, maxiter, f_lo, f_hi, 2)


METHODS = ("chandrupatla", "bisect", "newton")


# ------------------------------------------------------------------ polynomial roots
def real_roots(coeffs: Array) -> Array:
    """All real roots of a batch of polynomials (NaN-padded, ascending): :func:`real_roots_core`.

    Parameters
    ----------
    coeffs : (R, d+1) array
        Coefficients, highest power first (the generated ``quintic`` layout).
        Leading coefficients that are exactly zero lower the degree of that row.

    Returns
    -------
    (R, d) array of real roots, ascending, NaN where fewer than d.
    """
    coeffs = np.atleast_2d(np.asarray(coeffs, dtype=float))
    with np.errstate(all="ignore"):
        roots = real_roots_core(coeffs)
    return np.sort(roots, axis=1)  # the core leaves NaN where an isolating interval holds no root


@dataclass
class GlobalMin:
    """Result of :func:`global_minimise`.

    ``u`` (R,) the minimiser, ``V`` its cost, ``n_real`` the number of real
    stationary points found, ``candidates`` (R, K) the points compared
    (NaN-padded), ``at_bound`` where the box end won.
    """

    u: Array
    V: Array
    n_real: Array
    candidates: Array
    at_bound: Array


def _cost_columns(cost: Callable[[Array], Array] | None, R: int):
    """A ``cost(U (R, K))`` as a callable on ``(R,)`` arrays (one candidate per run)."""
    if cost is None:
        return None

    def f(u):
        return np.asarray(cost(np.broadcast_to(np.asarray(u, float), (R,))[:, None]), dtype=float)[:, 0]
    return f


def global_minimise(cost: Fun, coeffs: Array, u_max: float | None = None, extra: Array | None = None
                    ) -> GlobalMin:
    """Global minimiser of V over all real roots of its stationarity polynomial (:func:`global_min_core`).

    .. math:: u^\\star = \\arg\\min \\{ V(r) : r \\in \\mathbb{R},\\ p(r) = 0,
              |r| \\le u_{max} \\} \\cup \\{\\pm u_{max}\\}

    where p is the quintic (e.g. (3.22), (5.13), (6.8)). Without ``u_max`` only
    the real roots are compared (V grows without bound for the laws with
    b1^2 + alpha > 0, so the global minimum is a stationary point).

    Parameters
    ----------
    cost : callable
        ``cost(U)`` with ``U`` of shape ``(R, K)`` returns V elementwise
        (parameters broadcast as ``(R, 1)``).
    coeffs : (R, 6) array
        Quintic coefficients, highest power first.
    u_max : float, optional
        Input bound |u| <= u_max.
    extra : (R,) or (R, 1) array, optional
        A further candidate (e.g. the bracketed root), NaN allowed.
    """
    roots = real_roots(coeffs)
    R = roots.shape[0]
    has_umax = u_max is not None
    umax = float(u_max) if u_max is not None else 0.0
    ex = np.full(R, np.nan) if extra is None else np.asarray(extra, dtype=float).reshape(R)
    with np.errstate(all="ignore"):
        u, V, at_bound = global_min_core(EXTERNAL, external(_cost_columns(cost, R), None, None, R), roots,
                                         has_umax, umax, ex, extra is not None)
    cands = [np.where(np.abs(roots) <= umax, roots, np.nan) if has_umax else roots]
    if has_umax:
        cands.append(np.tile([-umax, umax], (R, 1)))
    if extra is not None:
        cands.append((np.clip(ex, -umax, umax) if has_umax else ex)[:, None])
    return GlobalMin(u=np.broadcast_to(u, (R,)).astype(float), V=np.broadcast_to(V, (R,)).astype(float),
                     n_real=np.sum(np.isfinite(roots), axis=1), candidates=np.concatenate(cands, axis=1),
                     at_bound=np.broadcast_to(at_bound, (R,)).astype(bool))


METHOD_CODES = {"chandrupatla": CHANDRUPATLA, "bisect": BISECT, "newton": NEWTON}


# ------------------------------------------------------------------ driver
def solve_bracketed(dcost: Fun, lo, hi, *, method: str = "chandrupatla", d2cost: Fun | None = None,
                    cost: Callable[[Array], Array] | None = None, coeffs: Array | None = None,
                    u_max: float | None = None, xtol: float = 1e-12, rtol: float = 4 * _EPS,
                    maxiter: int = 200, roundoff_tol: float = 1e-9) -> SolveResult:
    """Solve dV/du = 0 inside ``[lo, hi]`` for every element, with the global fallback (:func:`solve_core`).

    1. Check the bracket (:func:`bracket_ok`): dV/du finite at both
       bounds with ``dV(lo) dV(hi) <= 0``.
    2. Valid brackets: run ``method`` (``"chandrupatla"``, ``"bisect"`` or
       ``"newton"``, the last needs ``d2cost``), stopping when
       :math:`|u_{hi} - u_{lo}| \\le \\mathrm{xtol} + \\mathrm{rtol}|u|`.
    3. Invalid brackets (and elements that ended ``non-finite``): never a
       midpoint -- when ``cost`` and the quintic ``coeffs`` are given, the
       root is the global minimiser over the real roots of the quintic
       (:func:`global_min_core`); the status stays ``bracket-invalid`` /
       ``non-finite`` so the caller records an event. Without them the root
       is NaN.
    3a. Round-off: an element marked ``bracket-invalid`` whose global
       minimiser lies between the bounds (within
       :math:`\\mathrm{roundoff\\_tol}\\,(1 + \\max(|lo|, |hi|))`) and is not a
       box end ``+-u_max`` becomes ``bracket-roundoff`` (:func:`roundoff_status`):
       no sign change was detected only because dV/du ~ 0 at a bound.
       Re-solving the same problem therefore always gives the same status.
    4. With ``u_max``: the constrained minimiser of V over ``|u| <= u_max``
       for every element: the candidates are the bracketed root (if in the
       box), the real roots of the quintic in the box and the two box ends.
       ``extra["at_bound"]`` marks where a box end won.

    ``cost`` here takes ``(R, K)`` arrays (see :func:`global_minimise`).
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; known: {', '.join(METHODS)}")
    if method == "newton" and d2cost is None:
        raise ValueError("method 'newton' needs d2cost")
    lo, hi = _bounds(lo, hi)
    R = lo.shape[0]
    have_global = cost is not None and coeffs is not None
    coeffs = np.zeros((R, 6)) if coeffs is None else np.asarray(coeffs, dtype=float)
    pr = external(_cost_columns(cost, R), _batch(dcost), _batch(d2cost), R)
    with np.errstate(all="ignore"):
        root, status, iters, valid, need, at_bound = solve_core(
            METHOD_CODES[method], EXTERNAL, pr, coeffs, lo, hi, xtol, rtol, maxiter, u_max is not None,
            0.0 if u_max is None else float(u_max), have_global, roundoff_tol)
    res = _result(root, status, iters, valid, method, 2 if method == "newton" else 1)
    res.extra["fallback"] = np.broadcast_to(need, (R,)).copy()
    res.extra["at_bound"] = np.broadcast_to(at_bound, (R,)).astype(bool)
    res.extra["roundoff"] = res.status == Status.BRACKET_ROUNDOFF
    return res
