"""The speed limit anchor: a hand-written numba loop of one configuration.

Plant (3.37) ``y(k) = 2 y(k-1) - y(k-2) + u(k-1) + u(k-2)``, the projection
estimator (3.13) and the dual projection law (3.14)-(3.22) solved by
Chandrupatla's method between u_c (4.10) and u_l (4.11), written out by hand
for exactly this case (n = m = 2, constant alpha > 0 and lam, no input bound,
no events, no recording but y and u). It is *not* part of the package and
decides nothing there: it is what the general engine is measured against
(``dualopt bench`` prints the ratio, and checks the two agree).

``run(..., lanes=2)`` runs the same loop on two runs at a time in lock-step
(:func:`_loop2`): the same operations on each run's numbers, so the same y and u
bit for bit. One run's step is a chain of dependent divisions and square roots
(the bracket, V', the interpolation), so a core waits on it; two independent runs
interleaved fill those waits. Its ratio to the one-lane anchor is how far a
loop that takes one run at a time, as the engine does, is from the core's limit.
"""

from __future__ import annotations

import math

import numpy as np


def _dV(u, b1, fe, alpha, lam, M):
    # (4.8): d/du of (b1 u + fe)^2 + alpha u^2 + lam / (M + u^2)
    s = M + u * u
    return 2.0 * b1 * (b1 * u + fe) + 2.0 * alpha * u - 2.0 * lam * u / (s * s)


def _bounds(b1, fe, alpha, lam, M):
    """u_c (4.10) and u_l (4.11)."""
    uc = -fe / b1  # (4.10)
    r = math.sqrt(lam / alpha) - M
    ul = math.copysign(math.sqrt(r), uc) if r > 0 else 0.0  # (4.11)
    if uc == 0.0:
        ul = 0.0
    return uc, ul


def _iterate(a, fa, b, fb, c, fc, xt, ft):
    """One Chandrupatla step after V'(xt) = ft: the new bracket, the next t, the end of smaller |V'| and
    whether the solve is done."""
    if (ft > 0) == (fa > 0):
        c, fc = a, fa
    else:
        c, fc = b, fb
        b, fb = a, fa
    a, fa = xt, ft
    if abs(fa) < abs(fb):
        xm, fm = a, fa
    else:
        xm, fm = b, fb
    tol = 0.5 * (1e-12 + 4 * 2.220446049250313e-16 * abs(xm))
    width = abs(b - a)
    if fm == 0.0 or width <= 2 * tol:
        return a, fa, b, fb, c, fc, 0.5, xm, True
    tlim = tol / width
    xi = (a - b) / (c - b)
    phi = (fa - fb) / (fc - fb)
    if phi * phi < xi and (1 - phi) ** 2 < 1 - xi:
        t = fa / (fb - fa) * fc / (fb - fc) + (c - a) / (b - a) * fa / (fc - fa) * fb / (fc - fb)
    else:
        t = 0.5
    return a, fa, b, fb, c, fc, min(max(t, tlim), 1 - tlim), xm, False


def _solve(b1, fe, alpha, lam, M):
    uc, ul = _bounds(b1, fe, alpha, lam, M)
    b, fb = uc, _dV(uc, b1, fe, alpha, lam, M)
    a, fa = ul, _dV(ul, b1, fe, alpha, lam, M)
    if fb == 0.0:
        return b
    if fa == 0.0:
        return a
    c, fc = a, fa
    t = 0.5
    xm = a if abs(fa) < abs(fb) else b
    for _ in range(200):
        xt = a + t * (b - a)
        a, fa, b, fb, c, fc, t, xm, done = _iterate(a, fa, b, fb, c, fc, xt, _dV(xt, b1, fe, alpha, lam, M))
        if done:
            return xm
    return xm


def _solve2(b1, fe, M, b1_, fe_, M_, alpha, lam):
    """:func:`_solve` for two problems in lock-step (the second's names end in ``_``): each iterates until it is
    done, the other's iterations interleaved with its own, so that their dependency chains overlap."""
    uc, ul = _bounds(b1, fe, alpha, lam, M)
    uc_, ul_ = _bounds(b1_, fe_, alpha, lam, M_)
    b, fb = uc, _dV(uc, b1, fe, alpha, lam, M)
    a, fa = ul, _dV(ul, b1, fe, alpha, lam, M)
    b_, fb_ = uc_, _dV(uc_, b1_, fe_, alpha, lam, M_)
    a_, fa_ = ul_, _dV(ul_, b1_, fe_, alpha, lam, M_)
    done, done_ = fb == 0.0 or fa == 0.0, fb_ == 0.0 or fa_ == 0.0
    xm = b if fb == 0.0 else (a if fa == 0.0 else (a if abs(fa) < abs(fb) else b))
    xm_ = b_ if fb_ == 0.0 else (a_ if fa_ == 0.0 else (a_ if abs(fa_) < abs(fb_) else b_))
    c, fc, t, c_, fc_, t_ = a, fa, 0.5, a_, fa_, 0.5
    for _ in range(200):
        if done and done_:
            break
        if not done:
            xt = a + t * (b - a)
            a, fa, b, fb, c, fc, t, xm, done = _iterate(a, fa, b, fb, c, fc, xt, _dV(xt, b1, fe, alpha, lam, M))
        if not done_:
            xt_ = a_ + t_ * (b_ - a_)
            a_, fa_, b_, fb_, c_, fc_, t_, xm_, done_ = _iterate(a_, fa_, b_, fb_, c_, fc_, xt_,
                                                               _dV(xt_, b1_, fe_, alpha, lam, M_))
    return xm, xm_


def _terms(a1, a2, b1, b2, y1, y2, u1, yref_j):
    """(3.15) with the A3 guard, and M (3.22): ``(b1 guarded, C_hat'z - y*, M)``."""
    fe = a1 * y1 + a2 * y2 + b2 * u1 - yref_j  # (3.15)
    bb = b1 if abs(b1) >= 1e-6 else (1e-6 if b1 >= 0 else -1e-6)  # A3
    return bb, fe, 1.0 + y1 * y1 + y2 * y2 + u1 * u1


def _advance(a1, a2, b1, b2, y1, y2, u1, u):
    """The plant (3.37) and the projection update (3.13) after u: ``(y, a1, a2, b1, b2)``."""
    y = 2.0 * y1 - y2 + u + u1  # (3.37)
    e = y - (a1 * y1 + a2 * y2 + b1 * u + b2 * u1)  # (3.17)
    g = e / (1.0 + y1 * y1 + y2 * y2 + u * u + u1 * u1)  # (3.13)
    return y, a1 + g * y1, a2 + g * y2, b1 + g * u, b2 + g * u1


def _loop(theta0, yref, alpha, lam, y_out, u_out):
    R, N = y_out.shape
    for r in range(R):
        a1, a2, b1, b2 = theta0[r, 0], theta0[r, 1], theta0[r, 2], theta0[r, 3]
        y1 = y2 = u1 = 0.0  # y(k-1), y(k-2), u(k-2): the regressor z(k-1) of (3.15)
        for j in range(N):
            bb, fe, M = _terms(a1, a2, b1, b2, y1, y2, u1, yref[j])
            u = _solve(bb, fe, alpha, lam, M)
            y, a1, a2, b1, b2 = _advance(a1, a2, b1, b2, y1, y2, u1, u)
            y_out[r, j] = y
            u_out[r, j] = u
            y2, y1, u1 = y1, y, u


def _loop2(theta0, yref, alpha, lam, y_out, u_out):
    """:func:`_loop` on two runs at a time, in lock-step (:func:`_solve2`; an odd last run alone): the same
    operations on each run, so the same y and u bit for bit, and the two runs' dependency chains overlap."""
    R, N = y_out.shape
    for r in range(0, R - 1, 2):
        a1, a2, b1, b2 = theta0[r, 0], theta0[r, 1], theta0[r, 2], theta0[r, 3]
        a1_, a2_, b1_, b2_ = theta0[r + 1, 0], theta0[r + 1, 1], theta0[r + 1, 2], theta0[r + 1, 3]
        y1 = y2 = u1 = y1_ = y2_ = u1_ = 0.0
        for j in range(N):
            bb, fe, M = _terms(a1, a2, b1, b2, y1, y2, u1, yref[j])
            bb_, fe_, M_ = _terms(a1_, a2_, b1_, b2_, y1_, y2_, u1_, yref[j])
            u, u_ = _solve2(bb, fe, M, bb_, fe_, M_, alpha, lam)
            y, a1, a2, b1, b2 = _advance(a1, a2, b1, b2, y1, y2, u1, u)
            y_, a1_, a2_, b1_, b2_ = _advance(a1_, a2_, b1_, b2_, y1_, y2_, u1_, u_)
            y_out[r, j], u_out[r, j], y_out[r + 1, j], u_out[r + 1, j] = y, u, y_, u_
            y2, y1, u1, y2_, y1_, u1_ = y1, y, u, y1_, y_, u_
    if R % 2:
        _loop(theta0[R - 1:], yref, alpha, lam, y_out[R - 1:], u_out[R - 1:])


_COMPILED = None
#: the compiled functions by name (:func:`jitted`)
_NAMESPACE: dict = {}


def compiled_loop():
    """The anchor compiled by numba (``nogil``, like the engine), kept in the engine's disk cache
    (:func:`dualopt.compiled.cache_dir`) and in memory per process."""
    global _COMPILED
    if _COMPILED is None:
        from dualopt.compiled import _cache_folder_set, _jit

        jit, folder = _jit()
        with _cache_folder_set(folder):
            ns = {"math": math, "np": np, "__name__": __name__}  # numba's disk cache re-imports the module by name
            inline = _jit(inline="always")[0]
            for f in (_dV, _bounds, _iterate, _terms, _advance):
                ns[f.__name__] = inline(type(f)(f.__code__, ns))
            for f in (_solve, _solve2, _loop, _loop2):
                ns[f.__name__] = jit(type(f)(f.__code__, ns))
            _COMPILED = {1: ns["_loop"], 2: ns["_loop2"]}
            _NAMESPACE.update(ns)
    return _COMPILED


def jitted(name: str):
    """The compiled form of one of the anchor's functions (``"_solve"``, ``"_solve2"``, ...), after
    :func:`compiled_loop`."""
    return _NAMESPACE[name]


def run(theta0: np.ndarray, yref: np.ndarray, alpha: float, lam: float, threads: int = 1, lanes: int = 1):
    """``(y, u)`` of R runs (rows of ``theta0``) over ``yref`` (y*(1..N)), split over ``threads``; ``lanes`` 2:
    two runs at a time in lock-step (:func:`_loop2`, the same y and u)."""
    if lanes not in (1, 2):
        raise ValueError(f"lanes must be 1 or 2, got {lanes!r}")
    loop = compiled_loop()[lanes]
    R, N = theta0.shape[0], yref.shape[0]
    y, u = np.zeros((R, N)), np.zeros((R, N))
    theta0 = np.ascontiguousarray(theta0, dtype=float)
    yref = np.ascontiguousarray(yref, dtype=float)
    edges = np.linspace(0, R, threads + 1).astype(int)
    if threads == 1:
        loop(theta0, yref, float(alpha), float(lam), y, u)
    else:
        from concurrent.futures import ThreadPoolExecutor

        def chunk(i):
            s = slice(edges[i], edges[i + 1])
            yy, uu = np.zeros((edges[i + 1] - edges[i], N)), np.zeros((edges[i + 1] - edges[i], N))
            loop(np.ascontiguousarray(theta0[s]), yref, float(alpha), float(lam), yy, uu)
            y[s], u[s] = yy, uu

        with ThreadPoolExecutor(threads) as pool:
            list(pool.map(chunk, range(threads)))
    return y, u
