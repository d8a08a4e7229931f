"""The speed limit anchor: a hand-written numba loop of one configuration.

Plant (3.37) ``y(k) = 2 y(k-1) - y(k-2) + u(k-1) + u(k-2)``, the projection
estimator (3.13) and the dual projection law (3.14)-(3.22) solved by
Chandrupatla's method between u_c (4.10) and u_l (4.11), written out by hand
for exactly this case (n = m = 2, constant alpha > 0 and lam, no input bound,
no events, no recording but y and u). It is *not* part of the package and
decides nothing there: it is what the general engine is measured against
(``dualopt bench`` prints the ratio, and checks the two agree).
"""

from __future__ import annotations

import math

import numpy as np


def _dV(u, b1, fe, alpha, lam, M):
    # (4.8): d/du of (b1 u + fe)^2 + alpha u^2 + lam / (M + u^2)
    s = M + u * u
    return 2.0 * b1 * (b1 * u + fe) + 2.0 * alpha * u - 2.0 * lam * u / (s * s)


def _solve(b1, fe, alpha, lam, M):
    uc = -fe / b1  # (4.10)
    r = math.sqrt(lam / alpha) - M
    ul = math.copysign(math.sqrt(r), uc) if r > 0 else 0.0  # (4.11)
    if uc == 0.0:
        ul = 0.0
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
        ft = _dV(xt, b1, fe, alpha, lam, M)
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
            return xm
        tlim = tol / width
        xi = (a - b) / (c - b)
        phi = (fa - fb) / (fc - fb)
        if phi * phi < xi and (1 - phi) ** 2 < 1 - xi:
            t = fa / (fb - fa) * fc / (fb - fc) + (c - a) / (b - a) * fa / (fc - fa) * fb / (fc - fb)
        else:
            t = 0.5
        t = min(max(t, tlim), 1 - tlim)
    return xm


def _loop(theta0, yref, alpha, lam, y_out, u_out):
    R, N = y_out.shape
    for r in range(R):
        a1, a2, b1, b2 = theta0[r, 0], theta0[r, 1], theta0[r, 2], theta0[r, 3]
        y1 = y2 = u1 = 0.0  # y(k-1), y(k-2), u(k-2): the regressor z(k-1) of (3.15)
        for j in range(N):
            fe = a1 * y1 + a2 * y2 + b2 * u1 - yref[j]  # (3.15)
            bb = b1 if abs(b1) >= 1e-6 else (1e-6 if b1 >= 0 else -1e-6)  # A3
            u = _solve(bb, fe, alpha, lam, 1.0 + y1 * y1 + y2 * y2 + u1 * u1)
            y = 2.0 * y1 - y2 + u + u1  # (3.37)
            e = y - (a1 * y1 + a2 * y2 + b1 * u + b2 * u1)  # (3.17)
            g = e / (1.0 + y1 * y1 + y2 * y2 + u * u + u1 * u1)  # (3.13)
            a1, a2, b1, b2 = a1 + g * y1, a2 + g * y2, b1 + g * u, b2 + g * u1
            y_out[r, j] = y
            u_out[r, j] = u
            y2, y1, u1 = y1, y, u


_COMPILED = None


def compiled_loop():
    """The anchor compiled by numba (``nogil``, like the engine), kept in the engine's disk cache
    (:func:`dualopt.compiled.cache_dir`) and in memory per process."""
    global _COMPILED
    if _COMPILED is None:
        from dualopt.compiled import _cache_folder_set, _jit

        jit, folder = _jit()
        with _cache_folder_set(folder):
            ns = {"math": math, "np": np, "__name__": __name__}  # numba's disk cache re-imports the module by name
            ns["_dV"] = jit(_dV)
            ns["_solve"] = jit(type(_solve)(_solve.__code__, ns))
            _COMPILED = jit(type(_loop)(_loop.__code__, ns))
    return _COMPILED


def run(theta0: np.ndarray, yref: np.ndarray, alpha: float, lam: float, threads: int = 1):
    """``(y, u)`` of R runs (rows of ``theta0``) over ``yref`` (y*(1..N)), split over ``threads``."""
    loop = compiled_loop()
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
