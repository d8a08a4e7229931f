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
  stationarity quintic (batched companion-matrix eigenvalues) and the one of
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
        return status_names(self.status)

    def __len__(self) -> int:
        return int(self.root.shape[0])


# ------------------------------------------------------------------ helpers
def check_bracket(f_lo: Array, f_hi: Array) -> Array:
    """True where ``[lo, hi]`` brackets a root: finite values of opposite sign.

    A value exactly zero at a bound counts as bracketing (the bound is a root).
    """
    f_lo = np.asarray(f_lo, dtype=float)
    f_hi = np.asarray(f_hi, dtype=float)
    finite = np.isfinite(f_lo) & np.isfinite(f_hi)
    with np.errstate(invalid="ignore", over="ignore"):
        return finite & ((np.sign(f_lo) * np.sign(f_hi)) <= 0)


def _prepare(fun: Fun, lo, hi, f_lo=None, f_hi=None):
    lo = np.array(lo, dtype=float, copy=True).ravel()
    hi = np.array(hi, dtype=float, copy=True).ravel()
    lo, hi = np.broadcast_arrays(lo, hi)
    lo, hi = lo.copy(), hi.copy()
    with np.errstate(all="ignore"):
        f_lo = np.asarray(fun(lo) if f_lo is None else f_lo, dtype=float).copy()
        f_hi = np.asarray(fun(hi) if f_hi is None else f_hi, dtype=float).copy()
    valid = check_bracket(f_lo, f_hi) & np.isfinite(lo) & np.isfinite(hi)
    return lo, hi, f_lo, f_hi, valid


def _init_result(lo, f_lo, hi, f_hi, valid):
    R = lo.shape[0]
    root = np.full(R, np.nan)
    status = np.full(R, int(Status.MAX_ITERATIONS), dtype=np.int8)
    status[~valid] = Status.BRACKET_INVALID
    # A root exactly at a bound: done before iterating.
    at_lo = valid & (f_lo == 0)
    at_hi = valid & (f_hi == 0) & ~at_lo
    root[at_lo] = lo[at_lo]
    root[at_hi] = hi[at_hi]
    status[at_lo | at_hi] = Status.CONVERGED
    return root, status


def _tol(x, xtol, rtol):
    return xtol + rtol * np.abs(x)


# ------------------------------------------------------------------ bisection
def bisect(fun: Fun, lo, hi, *, xtol: float = 1e-12, rtol: float = 4 * _EPS, maxiter: int = 200,
           f_lo=None, f_hi=None) -> SolveResult:
    """Interval halving of Fig. 3.6, for a batch of brackets.

    Each iteration evaluates F(Mid) and moves the end whose F has the same
    sign as F(Mid) to Mid (Fig. 3.6 with 'Left'/'Right' the two bounds).

    Stops an element when

    .. math:: |u_{hi} - u_{lo}| \\le \\mathrm{xtol} + \\mathrm{rtol}\\,|u_{mid}|

    or F(Mid) = 0, and returns the midpoint of the final interval.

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
    lo, hi, f_lo, f_hi, valid = _prepare(fun, lo, hi, f_lo, f_hi)
    root, status = _init_result(lo, f_lo, hi, f_hi, valid)
    R = lo.shape[0]
    iters = np.zeros(R, dtype=np.int64)
    calls = np.full(R, 2, dtype=np.int64)
    active = valid & (status != Status.CONVERGED)
    a, b, fa = lo.copy(), hi.copy(), f_lo.copy()
    for _ in range(maxiter):
        if not active.any():
            break
        mid = 0.5 * (a + b)
        with np.errstate(all="ignore"):
            fm = np.asarray(fun(mid), dtype=float)
        iters[active] += 1
        calls[active] += 1
        bad = active & ~np.isfinite(fm)
        status[bad] = Status.NON_FINITE
        active &= ~bad
        zero = active & (fm == 0)
        same = np.sign(fm) == np.sign(fa)
        move_a = active & same & ~zero
        move_b = active & ~same & ~zero
        a = np.where(move_a, mid, a)
        fa = np.where(move_a, fm, fa)
        b = np.where(move_b, mid, b)
        done = active & (zero | (np.abs(b - a) <= _tol(0.5 * (a + b), xtol, rtol)))
        root[done] = np.where(zero, mid, 0.5 * (a + b))[done]
        status[done] = Status.CONVERGED
        active &= ~done
    root[active] = 0.5 * (a + b)[active]  # max-iterations: best estimate, flagged
    return SolveResult(root, status == Status.CONVERGED, status, iters, calls, valid, "bisect")


# ------------------------------------------------------------------ Chandrupatla
def chandrupatla(fun: Fun, lo, hi, *, xtol: float = 1e-12, rtol: float = 4 * _EPS, maxiter: int = 100,
                 f_lo=None, f_hi=None) -> SolveResult:
    """Chandrupatla's method (1997), vectorised over the batch.

    Combines inverse quadratic interpolation with bisection; each iterate
    stays strictly inside the current bracket ``[a, b]`` at least
    ``tol = (xtol + rtol |u|) / 2`` away from its ends, so the bracket
    shrinks every step and the method never leaves the bracket. An element
    stops when

    .. math:: |b - a| \\le \\mathrm{xtol} + \\mathrm{rtol}\\,|u_m|

    where :math:`u_m` is the end with the smaller :math:`|dV/du|` (returned),
    or when dV/du is exactly zero there. Parameters as :func:`bisect`.
    """
    lo, hi, f_lo, f_hi, valid = _prepare(fun, lo, hi, f_lo, f_hi)
    root, status = _init_result(lo, f_lo, hi, f_hi, valid)
    R = lo.shape[0]
    iters = np.zeros(R, dtype=np.int64)
    calls = np.full(R, 2, dtype=np.int64)
    active = valid & (status != Status.CONVERGED)
    # Chandrupatla's notation: b, a = the two bracket ends, c the previous a.
    b, fb = lo.copy(), f_lo.copy()
    a, fa = hi.copy(), f_hi.copy()
    c, fc = a.copy(), fa.copy()
    t = np.full(R, 0.5)
    xm = np.where(np.abs(fa) < np.abs(fb), a, b)
    for _ in range(maxiter):
        if not active.any():
            break
        xt = a + t * (b - a)
        with np.errstate(all="ignore"):
            ft = np.asarray(fun(xt), dtype=float)
        iters[active] += 1
        calls[active] += 1
        bad = active & ~np.isfinite(ft)
        status[bad] = Status.NON_FINITE
        active &= ~bad
        same = (np.sign(ft) == np.sign(fa)) & active
        other = active & ~same
        # same sign as a: c <- a ; otherwise c <- b, b <- a
        c = np.where(same, a, np.where(other, b, c))
        fc = np.where(same, fa, np.where(other, fb, fc))
        b = np.where(other, a, b)
        fb = np.where(other, fa, fb)
        a = np.where(active, xt, a)
        fa = np.where(active, ft, fa)
        use_a = np.abs(fa) < np.abs(fb)
        xm = np.where(use_a, a, b)
        fm = np.where(use_a, fa, fb)
        tol = 0.5 * _tol(xm, xtol, rtol)
        with np.errstate(all="ignore"):
            width = np.abs(b - a)
            done = active & ((fm == 0) | (width <= 2 * tol))
            tlim = np.where(width > 0, tol / width, 0.5)
            xi = (a - b) / (c - b)
            phi = (fa - fb) / (fc - fb)
            iqi = (phi**2 < xi) & ((1 - phi) ** 2 < 1 - xi)
            t_iqi = fa / (fb - fa) * fc / (fb - fc) + (c - a) / (b - a) * fa / (fc - fa) * fb / (fc - fb)
        t_new = np.where(iqi & np.isfinite(t_iqi), t_iqi, 0.5)
        t = np.clip(t_new, tlim, 1 - tlim)
        root[done] = xm[done]
        status[done] = Status.CONVERGED
        active &= ~done
    root[active] = xm[active]
    return SolveResult(root, status == Status.CONVERGED, status, iters, calls, valid, "chandrupatla")


# ------------------------------------------------------------------ Newton
def newton(fun: Fun, dfun: Fun, lo, hi, *, xtol: float = 1e-12, rtol: float = 4 * _EPS, maxiter: int = 100,
           f_lo=None, f_hi=None) -> SolveResult:
    """Newton's method on dV/du, safeguarded by bisection inside the bracket.

    Starts at the bracket midpoint. A Newton step :math:`u - V'(u)/V''(u)` is
    taken when it lands strictly inside the current bracket and the bracket
    would shrink at least by half over two steps; otherwise the step is a
    bisection. The bracket is updated with the sign of V' at each iterate,
    so the iterate can never leave it. Stops when

    .. math:: |u_{hi} - u_{lo}| \\le \\mathrm{xtol} + \\mathrm{rtol}\\,|u|

    or when the Newton correction itself satisfies
    :math:`|\\Delta u| \\le (\\mathrm{xtol} + \\mathrm{rtol}|u|)/2` (the error
    then is of the order of :math:`\\Delta u^2`), or V'(u) = 0.
    ``function_calls`` counts evaluations of V' and V'' separately.
    """
    lo, hi, f_lo, f_hi, valid = _prepare(fun, lo, hi, f_lo, f_hi)
    root, status = _init_result(lo, f_lo, hi, f_hi, valid)
    R = lo.shape[0]
    iters = np.zeros(R, dtype=np.int64)
    calls = np.full(R, 2, dtype=np.int64)
    active = valid & (status != Status.CONVERGED)
    a, b, fa = lo.copy(), hi.copy(), f_lo.copy()
    x = 0.5 * (a + b)
    dx_old = np.abs(b - a)
    for _ in range(maxiter):
        if not active.any():
            break
        with np.errstate(all="ignore"):
            fx = np.asarray(fun(x), dtype=float)
            dfx = np.asarray(dfun(x), dtype=float)
        iters[active] += 1
        calls[active] += 2
        bad = active & ~np.isfinite(fx)
        status[bad] = Status.NON_FINITE
        active &= ~bad
        zero = active & (fx == 0)
        root[zero] = x[zero]
        status[zero] = Status.CONVERGED
        active &= ~zero
        same = np.sign(fx) == np.sign(fa)
        a = np.where(active & same, x, a)
        fa = np.where(active & same, fx, fa)
        b = np.where(active & ~same, x, b)
        with np.errstate(all="ignore"):
            step = fx / dfx
            xn = x - step
        lo_, hi_ = np.minimum(a, b), np.maximum(a, b)
        ok = np.isfinite(xn) & (xn > lo_) & (xn < hi_) & (np.abs(step) <= 0.5 * dx_old)
        x_new = np.where(ok, xn, 0.5 * (a + b))
        dx_old = np.where(ok, np.abs(step), 0.5 * np.abs(b - a))
        tol = _tol(x_new, xtol, rtol)
        done = active & ((np.abs(b - a) <= tol) | (ok & (np.abs(step) <= 0.5 * tol)))
        root[done] = x_new[done]
        status[done] = Status.CONVERGED
        active &= ~done
        x = np.where(active, x_new, x)
    root[active] = x[active]
    return SolveResult(root, status == Status.CONVERGED, status, iters, calls, valid, "newton")


METHODS = ("chandrupatla", "bisect", "newton")


# ------------------------------------------------------------------ polynomial roots
def polyval(coeffs: Array, u: Array) -> Array:
    """Batched Horner: ``coeffs`` (R, d+1) highest power first, ``u`` (R, ...)."""
    coeffs = np.asarray(coeffs, dtype=float)
    u = np.asarray(u, dtype=float)
    extra = (1,) * (u.ndim - 1)
    out = np.zeros_like(u)
    for j in range(coeffs.shape[1]):
        out = out * u + coeffs[:, j].reshape((-1,) + extra)
    return out


def real_roots(coeffs: Array, imag_tol: float = 1e-6, polish: int = 3) -> Array:
    """All real roots of a batch of polynomials (NaN-padded), by companion eigenvalues.

    Parameters
    ----------
    coeffs : (R, d+1) array
        Coefficients, highest power first (the generated ``quintic`` layout).
        Leading coefficients that are exactly zero lower the degree of that
        row (rows are grouped by degree; each group is one batched
        ``np.linalg.eigvals`` call on ``(R_d, d, d)`` companion matrices).
    imag_tol : float
        An eigenvalue counts as real when ``|Im r| <= imag_tol (1 + |r|)``.
        Generous on purpose: a near-real complex pair (near a double root)
        adds a harmless candidate, a missed real root would not be.
    polish : int
        Newton steps on the polynomial applied to each real root (kept only
        where they reduce ``|p(r)|``).

    Returns
    -------
    (R, d) array of real roots, ascending, NaN where fewer than d.
    """
    coeffs = np.atleast_2d(np.asarray(coeffs, dtype=float))
    R, d1 = coeffs.shape
    d = d1 - 1
    out = np.full((R, d), np.nan)
    finite = np.all(np.isfinite(coeffs), axis=1)
    nz = coeffs != 0
    first = np.where(nz.any(axis=1), np.argmax(nz, axis=1), d1)  # index of leading nonzero
    deg = d - first
    for dg in range(1, d + 1):
        rows = np.flatnonzero(finite & (deg == dg))
        if rows.size == 0:
            continue
        c = coeffs[rows][:, d1 - dg - 1:]  # (r, dg+1), leading nonzero
        # Scale to reduce over/underflow: divide by the max |coefficient| first.
        c = c / np.max(np.abs(c), axis=1, keepdims=True)
        comp = np.zeros((rows.size, dg, dg))
        comp[:, 0, :] = -c[:, 1:] / c[:, :1]
        if dg > 1:
            idx = np.arange(dg - 1)
            comp[:, idx + 1, idx] = 1.0
        ev = np.linalg.eigvals(comp)
        is_real = np.abs(ev.imag) <= imag_tol * (1 + np.abs(ev.real))
        r = np.where(is_real, ev.real, np.nan)
        if polish:
            dc = c[:, :-1] * np.arange(dg, 0, -1)[None, :]
            for _ in range(polish):
                with np.errstate(all="ignore"):
                    p = polyval(c, np.nan_to_num(r))
                    dp = polyval(dc, np.nan_to_num(r))
                    rn = r - p / dp
                    pn = polyval(c, np.nan_to_num(rn))
                    better = np.isfinite(rn) & (np.abs(pn) < np.abs(p))
                r = np.where(better, rn, r)
        r = np.sort(r, axis=1)  # NaN last
        out[rows, :dg] = r
    return out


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


def global_minimise(cost: Fun, coeffs: Array, u_max: float | None = None, extra: Array | None = None
                    ) -> GlobalMin:
    """Global minimiser of V over all real roots of its stationarity polynomial.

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
    extra : (R, J) array, optional
        Further candidates (e.g. the bracketed root), NaN allowed.
    """
    roots = real_roots(coeffs)
    n_real = np.sum(np.isfinite(roots), axis=1)
    cands = [roots]
    R = roots.shape[0]
    if u_max is not None:
        roots = np.where(np.abs(roots) <= u_max, roots, np.nan)
        cands = [roots, np.tile([-float(u_max), float(u_max)], (R, 1))]
    if extra is not None:
        ex = np.asarray(extra, dtype=float).reshape(R, -1)
        if u_max is not None:
            ex = np.clip(ex, -u_max, u_max)
        cands.append(ex)
    C = np.concatenate(cands, axis=1)
    with np.errstate(all="ignore"):
        V = np.asarray(cost(np.nan_to_num(C)), dtype=float)
    V = np.where(np.isfinite(C) & np.isfinite(V), V, np.inf)
    j = np.argmin(V, axis=1)
    rows = np.arange(R)
    u = C[rows, j]
    Vmin = V[rows, j]
    u = np.where(np.isfinite(Vmin), u, np.nan)
    at_bound = np.zeros(R, dtype=bool) if u_max is None else (np.abs(u) == u_max)
    return GlobalMin(u=u, V=Vmin, n_real=n_real, candidates=C, at_bound=at_bound)


# ------------------------------------------------------------------ driver
def solve_bracketed(dcost: Fun, lo, hi, *, method: str = "chandrupatla", d2cost: Fun | None = None,
                    cost: Callable[[Array], Array] | None = None, coeffs: Array | None = None,
                    u_max: float | None = None, xtol: float = 1e-12, rtol: float = 4 * _EPS,
                    maxiter: int = 200, roundoff_tol: float = 1e-9) -> SolveResult:
    """Solve dV/du = 0 inside ``[lo, hi]`` for every element, with the global fallback.

    1. Check the bracket (:func:`check_bracket`): dV/du finite at both
       bounds with ``dV(lo) dV(hi) <= 0``.
    2. Valid brackets: run ``method`` (``"chandrupatla"``, ``"bisect"`` or
       ``"newton"``, the last needs ``d2cost``), stopping when
       :math:`|u_{hi} - u_{lo}| \\le \\mathrm{xtol} + \\mathrm{rtol}|u|`.
    3. Invalid brackets (and elements that ended ``non-finite``): never a
       midpoint -- when ``cost`` and the quintic ``coeffs`` are given, the
       root is the global minimiser over the real roots of the quintic
       (:func:`global_minimise`); the status stays ``bracket-invalid`` /
       ``non-finite`` so the caller records an event. Without them the root
       is NaN.
    3a. Round-off: an element marked ``bracket-invalid`` whose global
       minimiser lies between the bounds (within
       :math:`\\mathrm{roundoff\\_tol}\\,(1 + \\max(|lo|, |hi|))`) and is not a
       box end ``+-u_max`` becomes ``bracket-roundoff``: no sign change was
       detected only because dV/du ~ 0 at a bound. Re-solving the same
       problem therefore always gives the same status.
    4. With ``u_max``: the constrained minimiser of V over ``|u| <= u_max``
       for every element: the candidates are the bracketed root (if in the
       box), the real roots of the quintic in the box and the two box ends.
       ``extra["at_bound"]`` marks where a box end won.

    ``cost`` here takes ``(R, K)`` arrays (see :func:`global_minimise`).
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; known: {', '.join(METHODS)}")
    if method == "newton":
        if d2cost is None:
            raise ValueError("method 'newton' needs d2cost")
        res = newton(dcost, d2cost, lo, hi, xtol=xtol, rtol=rtol, maxiter=maxiter)
    elif method == "bisect":
        res = bisect(dcost, lo, hi, xtol=xtol, rtol=rtol, maxiter=maxiter)
    else:
        res = chandrupatla(dcost, lo, hi, xtol=xtol, rtol=rtol, maxiter=maxiter)
    R = len(res)
    need = ~res.bracket_valid | (res.status == Status.NON_FINITE)
    res.extra["fallback"] = need.copy()
    res.extra["at_bound"] = np.zeros(R, dtype=bool)
    have_global = cost is not None and coeffs is not None
    if have_global and (need.any() or u_max is not None):
        rows = np.flatnonzero(need) if u_max is None else np.arange(R)
        if rows.size:
            sub_cost = _row_cost(cost, rows, R)
            extra = None
            if u_max is not None:
                extra = np.where(need[rows] | (np.abs(res.root[rows]) > u_max), np.nan, res.root[rows])[:, None]
            g = global_minimise(sub_cost, np.asarray(coeffs)[rows], u_max=u_max, extra=extra)
            res.root[rows] = g.u
            res.extra["at_bound"][rows] = g.at_bound
            bad = rows[~np.isfinite(g.u)]
            res.status[bad] = Status.NON_FINITE
            res.converged = res.status == Status.CONVERGED
    elif need.any():
        res.root[need] = np.nan
    _mark_roundoff(res, lo, hi, roundoff_tol)
    return res


def _mark_roundoff(res: SolveResult, lo, hi, roundoff_tol: float) -> None:
    """``bracket-invalid`` -> ``bracket-roundoff`` where the chosen root lies between the bounds (step 3a)."""
    lo = np.broadcast_to(np.asarray(lo, dtype=float).ravel(), res.root.shape)
    hi = np.broadcast_to(np.asarray(hi, dtype=float).ravel(), res.root.shape)
    a, b = np.minimum(lo, hi), np.maximum(lo, hi)
    tol = roundoff_tol * (1 + np.maximum(np.abs(a), np.abs(b)))
    with np.errstate(invalid="ignore"):
        inside = np.isfinite(res.root) & np.isfinite(a) & np.isfinite(b) & (res.root >= a - tol) & (
            res.root <= b + tol)
    inside &= ~res.extra.get("at_bound", np.zeros(res.root.shape, bool))
    rows = (res.status == Status.BRACKET_INVALID) & inside
    res.status[rows] = Status.BRACKET_ROUNDOFF
    res.extra["roundoff"] = rows
    res.converged = res.status == Status.CONVERGED


def _row_cost(cost, rows: Array, R: int):
    """Restrict a batched ``cost(U (R, K))`` to a subset of rows."""
    if rows.size == R:
        return cost

    def sub(U):
        full = np.zeros((R, U.shape[1]))
        full[rows] = U
        return cost(full)[rows]

    return sub
