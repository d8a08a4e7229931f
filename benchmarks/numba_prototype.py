"""Measurement only: what a compiled loop would gain (numba is NOT a dependency).

A numba transcription of one configuration of the closed loop --
``dual-projection`` (constant alpha > 0, lam > 0, A3 guard, Chandrupatla
between the Lemma-1 bounds exactly as :func:`dualopt.solver.chandrupatla`),
the projection estimator (3.13) and a constant-parameter DARMA plant with
pre-drawn per-run noise -- used by ``benchmarks/cases.py`` (case
``numba-prototype``, only when numba is importable) to put a number on the
gain and to check that the transcription follows the numpy engine to 1e-12.
It is a second implementation of a law, so it is not used by ``dualopt``;
the report of issue 8 asks whether to go this way (generated from the sympy
expressions like the C99 code in ``dualopt/_generated``, with the numpy
engine as the reference in the tests).
"""

from __future__ import annotations

import numpy as np

try:
    import numba
except ImportError:  # pragma: no cover - numba is optional
    numba = None

XTOL = 1e-12
RTOL = 4 * np.finfo(float).eps
MAXITER = 200
B1_MIN = 1e-6


def _kernel_py(theta, th0, y_init, ref, noise, noise_std, alpha, lam, n, m, diverge_limit,
               y_out, u_out, th_out, stop, fallbacks):
    R, N = noise.shape
    p = n + m
    H = max(n, m) + 2
    for r in range(R):
        th = th0[r].copy()
        yh = np.zeros(H)
        uh = np.zeros(H)
        for i in range(min(H, y_init.shape[1])):
            yh[i] = y_init[r, i]
        z = np.empty(p - 1)
        h = np.empty(p)
        stop[r] = N
        for j in range(N):
            k = j + 1
            for i in range(n):
                z[i] = yh[i]
            for i in range(m - 1):
                z[n + i] = uh[i]
            yref = ref[j]
            # prediction terms (3.15), A3 guard
            b1 = th[n]
            fe = 0.0
            zz = 0.0
            for i in range(p - 1):
                ci = th[i] if i < n else th[i + 1]
                fe += ci * z[i]
                zz += z[i] * z[i]
            fe = fe - yref
            if abs(b1) < B1_MIN:
                b1 = B1_MIN if b1 >= 0 else -B1_MIN
            M = 1.0 + zz
            # bounds (4.10), (4.11)
            uc = -fe / b1
            if uc == 0:
                ul = 0.0
            else:
                ul = np.copysign(np.sqrt(max(0.0, -M + np.sqrt(lam / alpha))), uc)
            # Chandrupatla on dV/du between (u_c, u_l), as dualopt.solver.chandrupatla
            t0 = 2 * uc
            flo = t0 * alpha - t0 * lam / (M + uc * uc) ** 2 + 2 * b1 * (b1 * uc + fe)
            t0 = 2 * ul
            fhi = t0 * alpha - t0 * lam / (M + ul * ul) ** 2 + 2 * b1 * (b1 * ul + fe)
            valid = np.isfinite(flo) and np.isfinite(fhi) and np.sign(flo) * np.sign(fhi) <= 0 \
                and np.isfinite(uc) and np.isfinite(ul)
            u = np.nan
            if valid:
                if flo == 0:
                    u = uc
                elif fhi == 0:
                    u = ul
                else:
                    b, fb = uc, flo
                    a, fa = ul, fhi
                    c, fc = a, fa
                    t = 0.5
                    xm = a if abs(fa) < abs(fb) else b
                    for _ in range(MAXITER):
                        xt = a + t * (b - a)
                        t0 = 2 * xt
                        ft = t0 * alpha - t0 * lam / (M + xt * xt) ** 2 + 2 * b1 * (b1 * xt + fe)
                        if not np.isfinite(ft):
                            xm = np.nan
                            break
                        if np.sign(ft) == np.sign(fa):
                            c, fc = a, fa
                        else:
                            c, fc = b, fb
                            b, fb = a, fa
                        a, fa = xt, ft
                        if abs(fa) < abs(fb):
                            xm, fm = a, fa
                        else:
                            xm, fm = b, fb
                        tol = 0.5 * (XTOL + RTOL * abs(xm))
                        width = abs(b - a)
                        if fm == 0 or width <= 2 * tol:
                            break
                        tlim = tol / width if width > 0 else 0.5
                        xi = (a - b) / (c - b)
                        phi = (fa - fb) / (fc - fb)
                        t_iqi = fa / (fb - fa) * fc / (fb - fc) + (c - a) / (b - a) * fa / (fc - fa) * fb / (fc - fb)
                        if phi * phi < xi and (1 - phi) ** 2 < 1 - xi and np.isfinite(t_iqi):
                            t = t_iqi
                        else:
                            t = 0.5
                        t = min(max(t, tlim), 1 - tlim)
                    u = xm
            if not np.isfinite(u):
                fallbacks[r] += 1  # the engine uses the global minimiser here; the prototype (3.7)
                u = -b1 * fe / (alpha + b1 * b1)
            if not abs(u) <= diverge_limit:
                stop[r] = j
                break
            # plant (3.2) and projection estimator (3.13)
            for i in range(n):
                h[i] = z[i]
            h[n] = u
            for i in range(m - 1):
                h[n + 1 + i] = z[n + i]
            y = 0.0
            for i in range(p):
                y += h[i] * theta[i]
            y = y + 0.0 + noise_std * noise[r, j]
            if not abs(y) <= diverge_limit:
                stop[r] = j
                break
            e = y
            hh = 0.0
            for i in range(p):
                e -= h[i] * th[i]
                hh += h[i] * h[i]
            den = 1.0 + hh
            for i in range(p):
                th[i] = th[i] + 1.0 * h[i] / den * e
            y_out[r, j] = y
            u_out[r, j] = u
            th_out[r, j] = th
            for i in range(H - 1, 0, -1):
                yh[i] = yh[i - 1]
                uh[i] = uh[i - 1]
            yh[0] = y
            uh[0] = u
    return stop


_kernel = None


def kernel():
    """The compiled kernel (compiled on first use; None without numba)."""
    global _kernel
    if numba is None:
        return None
    if _kernel is None:
        _kernel = numba.njit(cache=False, error_model="numpy")(_kernel_py)
    return _kernel


def simulate_numba(theta, th0, y_init, ref, noise, noise_std, alpha, lam, n, m, diverge_limit=1e8):
    """Run the compiled loop; returns ``(y, u, theta_hat, stop, fallbacks)``."""
    R, N = noise.shape
    p = n + m
    y = np.zeros((R, N))
    u = np.zeros((R, N))
    th = np.zeros((R, N, p))
    stop = np.zeros(R, np.int64)
    fb = np.zeros(R, np.int64)
    kernel()(np.asarray(theta, float), np.ascontiguousarray(th0, float), np.atleast_2d(np.asarray(y_init, float)),
             np.asarray(ref, float), np.ascontiguousarray(noise), float(noise_std), float(alpha), float(lam),
             int(n), int(m), float(diverge_limit), y, u, th, stop, fb)
    return y, u, th, stop, fb
