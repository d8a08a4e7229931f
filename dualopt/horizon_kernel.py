r"""V_N of ``dual-horizon`` and its Newton solve, written once per run, run batched or compiled.

This module is the one definition of

* :func:`plan_terms`: the assembly of V_N over the horizon (section 8.2) from the
  generated stage functions (``dualopt/_generated/dual_horizon.py``, stated in
  :mod:`derive.horizon`): predicted regressors (3.11), their Gram matrix with the
  least-squares update (2.6') of every later pair at every stage, the stage
  costs (3.14); with ``order`` 1 or 2 also the exact gradient and Hessian in
  the plan U (first-order forward tangents, then one second-order adjoint sweep
  (forward-over-reverse) over the recorded pair updates);
* :func:`newton_run`: the damped projected Newton method of
  :mod:`dualopt.horizon_newton` from one start;
* :func:`solve_run`: every start and Hessian modification plus the tail-flip and
  delay runs, the lowest V_N kept.

The functions are written for *one run* in the style of
:mod:`dualopt.elementwise`: per-run scalars (V, alpha, a status) go through the
primitives ``where``/``land``/``lor``/``lnot``/``anyof``, per-run arrays (the plan
``(N,)``, the Hessian ``(N, N)``) are indexed from the front only, and the batch
axis, when there is one, is the *last* axis. So the same code runs two ways:

* batched in numpy (the reference, :func:`solve_batched`): every array has a
  trailing run axis ``R`` (``U (N, R)``, ``H (N, N, R)``, scalars ``(R,)``), and
  ``A[j, i]`` is then a ``(R,)`` row of all runs;
* compiled (:func:`solve_compiled`): :func:`kernels` re-binds the functions'
  global names to scalar forms with
  :func:`dualopt.elementwise.compile_scalar` (the generated scalar kernels of
  ``dualopt/_generated/dual_horizon_kernels.py`` for the stage functions) and
  compiles them with numba; a compiled loop solves one run after another.

The casadi model of the IPOPT cross-check runs :func:`plan_terms` a third way,
on casadi SX entries (:func:`dualopt.horizon_model.casadi_cost`), so V_N is
assembled in one place.
"""

from __future__ import annotations

import math
import types

import numpy as np

from dualopt._generated.dual_horizon import pair_update, pair_update_grad, pair_update_hess
from dualopt._generated.dual_horizon import stage as stage_dual
from dualopt._generated.dual_horizon import stage_expected, stage_expected_grad, stage_expected_hess
from dualopt._generated.dual_horizon import stage_grad as stage_dual_grad
from dualopt._generated.dual_horizon import stage_hess as stage_dual_hess
from dualopt.elementwise import anyof, column, entry, land, lnot, lor, ncols, row, rowdot, set_column, set_entry, where
from dualopt.laws import as_coeffs, ls_terms_core
from dualopt.objectives import DUAL_LS, DUAL_PROJECTION, GENERATED, pack7
from dualopt.solver import global_min_core, real_roots_core

#: the one-step law's generated functions :func:`one_step_plan_core` calls (bound to the engine's compiled forms)
_ONE_STEP_GENERATED = ("closed_forms_weighted_one_step", "dual_ls_quintic", "dual_projection_quintic")

globals().update({name: GENERATED[name] for name in _ONE_STEP_GENERATED})  # by their flat kernel names

__all__ = ["STATUS", "SCALAR_FORMS", "plan_terms", "newton_run", "solve_run", "solve_batched", "solve_compiled",
           "one_step_plan_core", "one_step_batched", "one_step_compiled", "kernels"]

#: Outcome codes of :func:`newton_run` (index = code).
STATUS = ("converged", "max-iterations", "line-search-failed", "non-finite")
_CONVERGED, _MAX_ITER, _LINE_SEARCH_FAILED, _NON_FINITE = 0.0, 1.0, 2.0, 3.0
_ARMIJO = 1e-4
_EPS = float(np.finfo(float).eps)
#: Armijo halvings per Newton iteration.
_BACKTRACKS = 40
#: A full Newton step at most this long (relative to 1 + max |U|) lets the next iterate reuse the Hessian ...
_REUSE_STEP = 1e-2
#: ... as long as each step cuts the projected gradient by this factor at least.
_REUSE_RATE = 0.1
#: A later run within this distance (relative) of an earlier run's minimum stops (it converges to it).
_SAME_MINIMUM = 1e-3
#: The chord probe of a later run (:func:`_chord_probe`): at most this many steps, ...
_PROBES = 10
#: ... each at least this much closer (relative) to the best minimum so far.
_PROBE_RATE = 0.5
#: The tail-flip and delay runs of :func:`solve_run` are made from this horizon on: the agreement study
#: (benchmarks/horizon.py, seed 0) found problems that need them at N = 10 only; without them it found no
#: problem where IPOPT was lower among the 6672 with N = 2 and 5, where they were more than half the work.
_FLIPS_FROM_N = 6
#: Hessian modifications: 0 -> |eigenvalues|, 1 -> H + delta I (IPOPT's inertia correction).
_ABS, _SHIFT = 0, 1


# --------------------------------------------------------------- batched forms of the array primitives
def zeros(shape, like):
    """Zeros of ``shape`` per run (batched: ``shape + (R,)``, the run axis last)."""
    return np.zeros(shape + np.shape(like))


def fill(like, value):
    """``value`` for every run (a per-run scalar)."""
    return np.full(np.shape(like), value)


def allfinite(x):
    """Whether every entry of a per-run array is finite, per run."""
    return np.all(np.isfinite(x.reshape((-1,) + x.shape[-1:])), axis=0)


def eigh(H):
    """Eigenvalues (ascending, ``(N,)`` per run) and eigenvectors (columns) of a symmetric ``(N, N)`` per run."""
    w, Q = np.linalg.eigh(np.moveaxis(H, -1, 0))
    return np.moveaxis(w, 0, -1), np.moveaxis(Q, 0, -1)


def axpy(y, c, x):
    """``y += c x`` in place (per-run vectors or matrices; ``c`` a per-run scalar)."""
    y += c * x


def outer_acc(H, c, a, b):
    """``H += c a b'`` in place (per-run ``(N, N)``; ``a``, ``b`` per-run ``(N,)``)."""
    H += c * (a[:, None] * b[None, :])


def sym_outer_acc(H, c, a, b):
    """``H += c (a b' + b a')`` in place."""
    ab = a[:, None] * b[None, :]
    H += c * (ab + np.swapaxes(ab, 0, 1))


def axpy_at(y, a, b, c, x, d, e, n):
    """``y[a, b, :n] += c x[d, e, :n]`` in place (per-run 3-d arrays; compiled, no views are made)."""
    y[a, b, :n] += c * x[d, e, :n]


def tangent_acc(y, a, b, c, d, e, n, x, c1, c2, c3, s1, s2, s3, k):
    """``y[a, b, :n] += c y[d, e, :n]``, then ``y[a, b, :k] += cq x[rq, b, :k]`` for q = 1, 2, 3 where ``sq``,
    with rows (r1, r2, r3) = (d, e, b): one slot's adjoint tangent in the sweep of :func:`_identification_hessian`
    (compiled: one loop, each entry's additions in the same order)."""
    y[a, b, :n] += c * y[d, e, :n]
    if s1:
        y[a, b, :k] += c1 * x[d, b, :k]
    if s2:
        y[a, b, :k] += c2 * x[e, b, :k]
    if s3:
        y[a, b, :k] += c3 * x[b, b, :k]


def axpy3_at(y, a, b, c1, c2, c3, e, n):
    """``y[a, b, :n] += c1 y[a, e, :n] + c2 y[b, e, :n] + c3 y[e, e, :n]`` in place, term by term (per-run 3-d
    arrays; compiled: one loop, each entry's additions in the same order): the (2.6') update of a Gram entry's
    gradient in :func:`plan_terms`."""
    y[a, b, :n] += c1 * y[a, e, :n]
    y[a, b, :n] += c2 * y[b, e, :n]
    y[a, b, :n] += c3 * y[e, e, :n]


def outer_sum_at(H, j, a, b):
    """``H[:j + 1] += sum_{i <= j} a[j, i, :j + 1] b[j, i]'`` in place, term by term in the order of i (per-run
    ``H (N, N)``, ``a``, ``b (N, N, N)``; compiled: one loop, each entry's additions in the same order)."""
    for i in range(j + 1):
        outer_acc(H[:j + 1], 1.0, a[j, i, :j + 1], b[j, i])


def weighted_sum_at(W, j, c, x):
    """``W[q, :i + 1] += c[j, i] x[i, q, :i + 1]`` for i = 0..j, q = 0..p-1 in place, in that order (per-run
    ``W (p, N)``, ``c (N, N)``, ``x (N, p, N)``; compiled: one loop, each entry's additions in the same order)."""
    for i in range(j + 1):
        for q in range(W.shape[0]):
            axpy(W[q, :i + 1], c[j, i], x[i, q, :i + 1])


def scale(y, c):
    """``y *= c`` in place."""
    y *= c


def symmetrize(H):
    """``(H + H') / 2`` of a per-run matrix (a new array)."""
    return 0.5 * (H + np.swapaxes(H, 0, 1))


def assign(dst, src):
    """``dst[...] = src`` (per-run vectors)."""
    dst[...] = src


def absmax(x):
    """max_i |x_i| of a per-run vector (NaN if any entry is NaN)."""
    return np.max(np.abs(x), axis=0)


def absmax_diff(x, y):
    """max_i |x_i - y_i| of two per-run vectors."""
    return np.max(np.abs(x - y), axis=0)


def dot(x, y):
    """sum_i x_i y_i of two per-run vectors."""
    return np.sum(x * y, axis=0)


def dot_diff(g, x, y):
    """sum_i g_i (x_i - y_i)."""
    return np.sum(g * (x - y), axis=0)


def add_scaled(x, t, d):
    """``x + t d`` (a new per-run vector)."""
    return x + t * d


def clip_plan(U, u_max):
    """``U`` clipped to [-u_max, u_max] entry by entry (NaN stays NaN)."""
    return np.minimum(np.maximum(U, -u_max), u_max)


def trial_plan(U, t, d, u_max):
    """``clip_plan(add_scaled(U, t, d), u_max)``: the point ``t`` along ``d`` on the projected path (compiled:
    one new vector, not two)."""
    return clip_plan(add_scaled(U, t, d), u_max)


def projected_gradient(U, g, u_max):
    """The gradient with the components held at an active bound zeroed (non-finite entries too), and the
    free mask: a component is held where it sits at -u_max with g > 0 or at u_max with g < 0."""
    held = np.logical_or(np.logical_and(U <= -u_max, g > 0), np.logical_and(U >= u_max, g < 0))
    return np.where(np.logical_or(held, ~np.isfinite(g)), 0.0, g), ~held


def free_block(H, free):
    """H with the rows and columns of held components replaced by those of the identity."""
    N = H.shape[0]
    eye = np.eye(N).reshape((N, N) + (1,) * (H.ndim - 2))
    return np.where(np.logical_and(free[:, None], free[None, :]), H, eye)


def mask_held(d, free):
    """Zero the held components of ``d`` in place (``d`` a vector its caller owns)."""
    d[...] = np.where(free, d, 0.0)


def plain(x):
    """The integer ``x`` itself (compiled: typed as a plain int64, not as its literal, so numba
    builds one version of the callee for every value instead of one per value)."""
    return x


def plain_bool(x):
    """The flag ``x`` itself (compiled: typed as a plain bool, see :func:`plain`)."""
    return x


def copy(x):
    """A per-run scalar that no later write into its source changes (batched: a copy of the row)."""
    return np.array(x)


# --------------------------------------------------------------- scalar forms (numba source)
def _zeros_s(shape, like):
    return np.zeros(shape)


def _fill_s(like, value):
    return value


def _eigh_s(H):
    return np.linalg.eigh(H)


def _axpy_s(y, c, x):
    for i in range(y.shape[0]):
        y[i] += c * x[i]


def _outer_acc_s(H, c, a, b):
    for i in range(a.shape[0]):
        ca = c * a[i]
        for j in range(b.shape[0]):
            H[i, j] += ca * b[j]


def _sym_outer_acc_s(H, c, a, b):
    for i in range(a.shape[0]):
        for j in range(b.shape[0]):
            H[i, j] += c * (a[i] * b[j] + b[i] * a[j])


def _axpy_at_s(y, a, b, c, x, d, e, n):
    for i in range(n):
        y[a, b, i] += c * x[d, e, i]


def _tangent_acc_s(y, a, b, c, d, e, n, x, c1, c2, c3, s1, s2, s3, k):
    for t in range(n):
        v = y[a, b, t] + c * y[d, e, t]
        if t < k:
            if s1:
                v += c1 * x[d, b, t]
            if s2:
                v += c2 * x[e, b, t]
            if s3:
                v += c3 * x[b, b, t]
        y[a, b, t] = v


def _axpy3_at_s(y, a, b, c1, c2, c3, e, n):
    for t in range(n):
        y[a, b, t] = ((y[a, b, t] + c1 * y[a, e, t]) + c2 * y[b, e, t]) + c3 * y[e, e, t]


def _outer_sum_at_s(H, j, a, b):
    for r in range(j + 1):
        for t in range(H.shape[1]):
            v = H[r, t]
            for i in range(j + 1):
                v += (1.0 * a[j, i, r]) * b[j, i, t]
            H[r, t] = v


def _weighted_sum_at_s(W, j, c, x):
    for q in range(W.shape[0]):
        for t in range(j + 1):
            v = W[q, t]
            for i in range(t, j + 1):
                v += c[j, i] * x[i, q, t]
            W[q, t] = v


def _scale_s(y, c):
    for i in range(y.shape[0]):
        y[i] *= c


def _symmetrize_s(H):
    N = H.shape[0]
    out = np.empty((N, N))
    for i in range(N):
        for j in range(N):
            out[i, j] = 0.5 * (H[i, j] + H[j, i])
    return out


def _assign_s(dst, src):
    for i in range(dst.shape[0]):
        dst[i] = src[i]


def _absmax_s(x):
    out = 0.0
    for i in range(x.shape[0]):
        a = abs(x[i])
        if a != a:
            return a
        if a > out:
            out = a
    return out


def _absmax_diff_s(x, y):
    out = 0.0
    for i in range(x.shape[0]):
        a = abs(x[i] - y[i])
        if a != a:
            return a
        if a > out:
            out = a
    return out


def _dot_s(x, y):
    out = 0.0
    for i in range(x.shape[0]):
        out += x[i] * y[i]
    return out


def _dot_diff_s(g, x, y):
    out = 0.0
    for i in range(x.shape[0]):
        out += g[i] * (x[i] - y[i])
    return out


def _add_scaled_s(x, t, d):
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        out[i] = x[i] + t * d[i]
    return out


def _clip_plan_s(U, u_max):
    out = np.empty(U.shape[0])
    for i in range(U.shape[0]):
        out[i] = min(max(U[i], -u_max), u_max) if U[i] == U[i] else U[i]
    return out


def _trial_plan_s(U, t, d, u_max):
    out = np.empty(U.shape[0])
    for i in range(U.shape[0]):
        x = U[i] + t * d[i]
        out[i] = min(max(x, -u_max), u_max) if x == x else x
    return out


def _projected_gradient_s(U, g, u_max):
    N = U.shape[0]
    pg = np.empty(N)
    free = np.empty(N, np.bool_)
    for i in range(N):
        held = (U[i] <= -u_max and g[i] > 0) or (U[i] >= u_max and g[i] < 0)
        free[i] = not held
        pg[i] = 0.0 if held or not math.isfinite(g[i]) else g[i]
    return pg, free


def _free_block_s(H, free):
    N = H.shape[0]
    held = False
    for i in range(N):
        held = held or not free[i]
    if not held:  # nothing held: H itself (its callers only read it)
        return H
    out = np.empty((N, N))
    for i in range(N):
        for j in range(N):
            out[i, j] = H[i, j] if free[i] and free[j] else (1.0 if i == j else 0.0)
    return out


def _mask_held_s(d, free):
    for i in range(d.shape[0]):
        if not free[i]:
            d[i] = 0.0


def _allfinite_s(x):
    for v in x.ravel():
        if not math.isfinite(v):
            return False
    return True


def _plain_s(x):
    return x + 0


def _plain_bool_s(x):
    return x != 0


def _copy_s(x):
    return x


#: name -> scalar form (bound by :func:`kernels` besides the primitives of :mod:`dualopt.elementwise`).
SCALAR_FORMS = {"zeros": _zeros_s, "fill": _fill_s, "allfinite": _allfinite_s,
                "eigh": _eigh_s, "axpy": _axpy_s, "axpy_at": _axpy_at_s, "outer_acc": _outer_acc_s,
                "sym_outer_acc": _sym_outer_acc_s, "tangent_acc": _tangent_acc_s, "axpy3_at": _axpy3_at_s,
                "outer_sum_at": _outer_sum_at_s, "weighted_sum_at": _weighted_sum_at_s, "scale": _scale_s, "symmetrize": _symmetrize_s, "assign": _assign_s,
                "absmax": _absmax_s, "absmax_diff": _absmax_diff_s, "dot": _dot_s, "dot_diff": _dot_diff_s,
                "add_scaled": _add_scaled_s, "clip_plan": _clip_plan_s, "trial_plan": _trial_plan_s, "projected_gradient": _projected_gradient_s,
                "free_block": _free_block_s, "mask_held": _mask_held_s, "plain": _plain_s, "plain_bool": _plain_bool_s, "copy": _copy_s}


# --------------------------------------------------------------- V_N and its derivatives
def _pair_structure():
    """The generated (2.6') pair update's structure, read off its gradient and Hessian at generic points:
    whether it passes its first input through (d/dx0 = 1, no second derivative in x0: the adjoint sweep
    then leaves that slot alone), and which Hessian entries are zero for every input (the sweep skips them).
    """
    rng = np.random.default_rng(14)
    nonzero = np.zeros((4, 4), bool)
    passes = True
    for _ in range(3):
        x = rng.uniform(0.5, 2.0, size=4)
        f = [float(v) for v in pair_update_grad(*x)]
        fh = [float(v) for v in pair_update_hess(*x)]
        passes = passes and f[0] == 1.0
        for k in range(4):
            for mm in range(4):
                nonzero[k, mm] |= _sym4(fh, k, mm) != 0.0
    return bool(passes and not nonzero[0].any()), nonzero


def _sym4(t, k, mm):
    """Entry (k, mm) of a symmetric 4 x 4 given as its upper triangle by rows (10 entries)."""
    lo = min(k, mm)
    hi = max(k, mm)
    return t[lo * 4 - lo * (lo - 1) // 2 + hi - lo]


_PAIR_PASSES, _PAIR_HESS_NONZERO = _pair_structure()
assert _PAIR_PASSES, "the adjoint sweep of _identification_hessian needs g_ab^+ = g_ab + r(g_ah, g_bh, hPh)"


def plan_terms(theta, z, U, y_ref, alpha, lam, P, ls, expected, n, m, order):
    """V_N(U) of section 8.2 for one run (batched: trailing run axis), with derivatives up to ``order``.

    Parameters
    ----------
    theta : (p,) array
        theta_hat(k-1) (b1 after the A3 guard), layout [a, b].
    z : (p-1,) array
        z(k-1) = [y(k-1)..y(k-n), u(k-2)..u(k-m)].
    U : (N,) array
        The plan u(k-1), ..., u(k+N-2).
    y_ref : (N,) array
        y*(k), ..., y*(k+N-1).
    alpha, lam : float
        Weights of (3.14).
    P : (p, p) array
        P(k-1) (read only when ``ls``).
    ls, expected : bool
        Least-squares term h'P h (5.11) with P propagated by (2.6') (else the projection
        term h'h (3.16)); stage index with the expected tracking error (cautious term, (5.3)).
    n, m : int
        Plant orders (p = n + m).
    order : int
        0: V only; 1: and the gradient; 2: and the Hessian.

    Returns
    -------
    V : float
    g : (N,) array
        dV/dU (zeros below ``order`` 1).
    H : (N, N) array
        d2V/dU2, symmetric (zeros below ``order`` 2).
    """
    N = U.shape[0]
    p = n + m
    D = N if order > 0 else 0  # gradient directions carried
    # (3.11): predicted regressors h_j = h(k-2+j) (affine in U) and their U-gradients Hg[j, a] (D,)
    Hv = zeros((N, p), alpha)
    Hg = zeros((N, p, D), alpha)
    yh = zeros((N,), alpha)
    gy = zeros((N, D), alpha)
    for j in range(N):
        for a in range(p):
            if a == n:
                Hv[j, a] = U[j]  # the planned input at position n
                if order > 0:
                    Hg[j, a, j] = 1.0
            elif j == 0:
                Hv[0, a] = z[a] if a < n else z[a - 1]
            elif a == 0:
                Hv[j, 0] = yh[j - 1]  # the predicted output shifted in
                if order > 0:
                    assign(Hg[j, 0, :j], gy[j - 1, :j])  # h_j depends on U_0..U_j only
            else:
                Hv[j, a] = Hv[j - 1, a - 1]  # older outputs / inputs shift by one
                if order > 0:
                    assign(Hg[j, a, :j], Hg[j - 1, a - 1, :j])
        for a in range(p):
            yh[j] = yh[j] + Hv[j, a] * theta[a]  # (3.11) with theta_hat(k-1)
            if order > 0:
                axpy(gy[j, :j + 1], theta[a], Hg[j, a, :j + 1])
    # Gram matrix S[j, i] = h_j' P(k-1) h_i (lower triangle; projection: the diagonal h_j'h_j)
    S = zeros((N, N), alpha)
    gS = zeros((N, N, D), alpha)
    PH = zeros((N, p), alpha)
    PHg = zeros((N, p, D if ls else 0), alpha)
    if ls:
        for i in range(N):
            for a in range(p):
                for b in range(p):
                    PH[i, a] = PH[i, a] + P[a, b] * Hv[i, b]
                    if order > 0:
                        axpy(PHg[i, a, :i + 1], P[a, b], Hg[i, b, :i + 1])
        for j in range(N):
            for i in range(j + 1):
                for a in range(p):
                    S[j, i] = S[j, i] + Hv[j, a] * PH[i, a]
                    if order > 0:
                        axpy(gS[j, i, :j + 1], PH[i, a], Hg[j, a, :j + 1])
                        axpy(gS[j, i, :i + 1], Hv[j, a], PHg[i, a, :i + 1])
    else:
        for j in range(N):
            for a in range(p):
                S[j, j] = S[j, j] + Hv[j, a] * Hv[j, a]  # (3.16)
                if order > 0:
                    axpy(gS[j, j, :j + 1], 2.0 * Hv[j, a], Hg[j, a, :j + 1])
    # (2.6') at stage l seen from every later pair j >= i > l. The update's other inputs S[j, l], S[i, l],
    # S[l, l] are final from stage l on (later stages update pairs i > l only), and its first input passes
    # through (_PAIR_PASSES: d/dS[j, i] = 1, the derivatives depend on the other three only), so the adjoint
    # sweep reads its inputs and their gradients from the final S and gS: no tape
    g0 = gS.copy() if order > 1 and ls else gS  # (projection: the Hessian reads neither g0 nor PHg)
    for l in range(N - 1 if ls else 0):
        for j in range(l + 1, N):
            for i in range(l + 1, j + 1):
                x0, x1, x2, x3 = S[j, i], S[j, l], S[i, l], S[l, l]
                if order > 0:
                    f0, f1, f2, f3 = pair_update_grad(x0, x1, x2, x3)  # (f0 = 1: gS[j, i] keeps its part)
                    axpy3_at(gS, j, i, f1, f2, f3, l, j + 1)  # += f1 gS[j, l] + f2 gS[i, l] + f3 gS[l, l]
                S[j, i] = pair_update(x0, x1, x2, x3)  # (2.6')
    # V_N = sum_j stage(y_hat_j, u_j, s_j): (3.14) at every stage
    V = fill(alpha, 0.0)
    g = zeros((D,), alpha)
    H = zeros((D, D), alpha)
    w = zeros((D,), alpha)
    for j in range(N):
        if expected:
            V = V + stage_expected(yh[j], U[j], S[j, j], y_ref[j], alpha, lam)
        else:
            V = V + stage_dual(yh[j], U[j], S[j, j], y_ref[j], alpha, lam)
        if order > 0:
            if expected:
                c0, c1, c2 = stage_expected_grad(yh[j], U[j], S[j, j], y_ref[j], alpha, lam)
            else:
                c0, c1, c2 = stage_dual_grad(yh[j], U[j], S[j, j], y_ref[j], alpha, lam)
            axpy(g[:j + 1], c0, gy[j, :j + 1])
            axpy(g[:j + 1], c2, gS[j, j, :j + 1])
            g[j] = g[j] + c1
            w[j] = c2
        if order > 1:  # J' l'' J with J = the gradients of (y_hat_j, u_j = U_j, s_j)
            if expected:
                e00, e01, e02, e11, e12, e22 = stage_expected_hess(yh[j], U[j], S[j, j], y_ref[j], alpha, lam)
            else:
                e00, e01, e02, e11, e12, e22 = stage_dual_hess(yh[j], U[j], S[j, j], y_ref[j], alpha, lam)
            Hj = H[:j + 1, :j + 1]
            yj, sj = gy[j, :j + 1], gS[j, j, :j + 1]
            outer_acc(Hj, e00, yj, yj)
            outer_acc(Hj, e22, sj, sj)
            sym_outer_acc(Hj, e02, yj, sj)
            H[j, j] = H[j, j] + e11
            axpy(H[j, :j + 1], e01, yj)  # the u_j row and column: dU_j/dU is the unit vector e_j
            axpy(H[:j + 1, j], e01, yj)
            axpy(H[j, :j + 1], e12, sj)
            axpy(H[:j + 1, j], e12, sj)
    if order > 1:
        _identification_hessian(H, Hg, PHg, g0, S, gS, w, ls, alpha)
        H = symmetrize(H)
    return V, g, H


def _identification_hessian(H, Hg, PHg, g0, S, gS, w, ls, alpha):
    r"""Add the Hessian of sum_j w_j s_j at fixed w to ``H`` (the second-order adjoint sweep).

    Projection: 2 sum_j w_j Hg_j' Hg_j. Least squares: the adjoints ``bar`` of the Gram
    slots and their tangents ``dbar`` (N directions) swept back over the pair updates
    (each through its generated gradient and Hessian), then
    sum_e [dK0_e (x) dbar_e + bar_e d2K0_e] with K0 the Gram entries before the updates,
    d2K0_ji = Hg_j' P Hg_i + Hg_i' P Hg_j. ``S``, ``gS``: the Gram entries and their gradients
    after the updates (they hold every update's inputs other than the first, see :func:`plan_terms`).
    """
    N = Hg.shape[0]
    p = Hg.shape[1]
    if not ls:
        for j in range(N):
            for a in range(p):
                outer_acc(H[:j + 1, :j + 1], 2.0 * w[j], Hg[j, a, :j + 1], Hg[j, a, :j + 1])
        return
    bar = zeros((N, N), alpha)
    dbar = zeros((N, N, N), alpha)
    for j in range(N):
        bar[j, j] = w[j]
    for l in range(N - 2, -1, -1):
        for j in range(N - 1, l, -1):
            for i in range(j, l, -1):
                x0, x1, x2, x3 = S[j, i], S[j, l], S[i, l], S[l, l]  # (x0: any value, see plan_terms)
                f = pair_update_grad(x0, x1, x2, x3)
                fh = pair_update_hess(x0, x1, x2, x3)
                # the update overwrites its first input's slot (j, i) and passes it through (_PAIR_PASSES):
                # that slot's adjoint and tangents stay as they are; the other inputs' slots (j, l), (i, l), (l, l)
                yb = bar[j, i]
                for k in range(1, 4):
                    r0 = j if k == 1 else (i if k == 2 else l)
                    bar[r0, l] = bar[r0, l] + yb * f[k]
                    # dbar[r0, l] += f_k dbar[j, i] + yb sum_mm fh_k,mm gS[slot mm] (the zero entries of
                    # _PAIR_HESS_NONZERO, zero for every input, left out)
                    tangent_acc(dbar, r0, l, f[k], j, i, N, gS, yb * _sym4(fh, k, 1), yb * _sym4(fh, k, 2),
                                yb * _sym4(fh, k, 3), _PAIR_HESS_NONZERO[k, 1], _PAIR_HESS_NONZERO[k, 2],
                                _PAIR_HESS_NONZERO[k, 3], j + 1)
    Wg = zeros((p, N), alpha)
    for j in range(N):
        for a in range(p):
            scale(Wg[a], 0.0)
        outer_sum_at(H, j, g0, dbar)  # sum_i<=j g0[j, i] (x) dbar[j, i] into H[:j + 1]
        weighted_sum_at(Wg, j, bar, PHg)  # Wg[a] = sum_i<=j bar_ji P Hg_i, row a
        for a in range(p):
            sym_outer_acc(H[:j + 1, :j + 1], 1.0, Hg[j, a, :j + 1], Wg[a, :j + 1])


# --------------------------------------------------------------- Newton from one start
def _eye(N, like):
    E = zeros((N, N), like)
    for i in range(N):
        E[i, i] = 1.0
    return E


def _cholesky_step(A, pg, like):
    """``(d, pd)``: d = -A^{-1} pg by a Cholesky factorisation, pd whether every pivot is above
    1e-10 (1 + max |A_ii|) (positive definite with room; otherwise d is not used)."""
    N = pg.shape[0]
    top = fill(like, 0.0)
    for j in range(N):
        top = np.maximum(top, np.abs(A[j, j]))
    floor = 1e-10 * (1.0 + top)
    L = zeros((N, N), like)
    pd = fill(like, True)
    for j in range(N):
        piv = A[j, j]
        for k in range(j):
            piv = piv - L[j, k] * L[j, k]
        pd = land(pd, piv > floor)
        L[j, j] = np.sqrt(np.maximum(piv, floor))
        for i in range(j + 1, N):
            acc = A[i, j]
            for k in range(j):
                acc = acc - L[i, k] * L[j, k]
            L[i, j] = acc / L[j, j]
    y = zeros((N,), like)
    for i in range(N):  # L y = -pg
        acc = -pg[i]
        for k in range(i):
            acc = acc - L[i, k] * y[k]
        y[i] = acc / L[i, i]
    for i in range(N - 1, -1, -1):  # L' d = y, in place: d[i] replaces y[i], read just before
        acc = y[i]
        for k in range(i + 1, N):
            acc = acc - L[k, i] * y[k]
        y[i] = acc / L[i, i]
    return y, pd


def _direction(H, pg, free, shift, like):
    """Newton direction for the modified Hessian: a descent direction for any symmetric H.

    Held components get identity rows (their gradient is 0). Where the Hessian is positive
    definite with room (:func:`_cholesky_step`) the plain Newton step; otherwise, by the
    eigenvalues, ``shift`` (per run) False: eigenvalues replaced by their absolute values;
    True: H + delta I with the smallest delta making it positive definite (the inertia
    correction of IPOPT); both floored at a relative 1e-10. Returns ``(d, pd)``, pd: whether
    the plain Newton step was taken.
    """
    N = pg.shape[0]
    Hf = free_block(H, free)
    d, pd = _cholesky_step(Hf, pg, like)
    if anyof(lnot(pd)):
        w, Q = eigh(Hf)
        floor = 1e-10 * (1.0 + absmax(w))
        for i in range(N):  # the modified eigenvalues
            w[i] = where(shift, w[i] + np.maximum(floor - w[0], 0.0), np.maximum(np.abs(w[i]), floor))
        c = zeros((N,), like)
        for i in range(N):
            for j in range(N):
                c[i] = c[i] + Q[j, i] * pg[j]
            c[i] = c[i] / w[i]
        de = zeros((N,), like)
        for j in range(N):
            for i in range(N):
                de[j] = de[j] - Q[j, i] * c[i]
        d = where(pd, d, de)
    mask_held(d, free)
    return d, pd


def _chord_probe(theta, z, U, pg, free, y_ref, alpha, lam, P, ls, expected, n, m, u_max, shift, probing, U_ref,
                 H_ref, eye):
    """Whether the chord iteration from ``U`` with the Hessian ``H_ref`` of the best minimum so far ``U_ref``
    reaches that minimum (per run, where ``probing``): U <- clip(U - H_ref^{-1} pg(U)) (Hessian modified as
    in :func:`_direction`; a gradient per step, no Hessian), while every step at least halves the distance
    to U_ref (``_PROBE_RATE``), at most ``_PROBES`` steps, until U is within ``_SAME_MINIMUM`` of it.
    ``pg``, ``free``: the projected gradient and free mask at ``U``; ``eye``: the identity (read only).
    """
    like = alpha
    Hp = where(allfinite(H_ref), H_ref, eye)
    tol = _SAME_MINIMUM * (1.0 + absmax(U_ref))
    dist = absmax_diff(U, U_ref)
    same = fill(like, False)
    Up = U
    for _p in range(_PROBES):
        Up = trial_plan(Up, 1.0, _direction(Hp, pg, free, shift, like)[0], u_max)
        dist_new = absmax_diff(Up, U_ref)
        hit = land(probing, dist_new <= tol)
        same = lor(same, hit)
        probing = land(land(probing, lnot(hit)), dist_new <= _PROBE_RATE * dist)
        if not anyof(probing):
            break
        dist = dist_new
        gp = plan_terms(theta, z, Up, y_ref, alpha, lam, P, ls, expected, n, m, plain(1))[1]
        pg, free = projected_gradient(Up, gp, u_max)
    return same


def newton_run(theta, z, U0, y_ref, alpha, lam, P, ls, expected, n, m, u_max, gtol, max_iter, shift, run, U_ref,
               V_ref, dedupe, H_ref):
    """Damped projected Newton from ``U0`` for one run (``run`` False: not solved, V = inf).

    Converged when the projected gradient is <= ``gtol * (1 + |V|)`` in every entry, or
    when a full line search moves U by less than 1e-14 relative without increasing V (no
    further progress at double precision). Armijo backtracking on the projected path
    ``clip(U + t d, -u_max, u_max)``: V never increases from the start.

    Work per iteration: the first trial point of the line search is evaluated with its
    gradient (it is the next iterate almost always, and its gradient is the convergence
    check), and also with its Hessian where the next iterate will need the exact one (one
    evaluation of order 2 instead of one of order 1 and one of order 2; so is the start of a
    first run (``dedupe`` False) and the iterate after a backtracked step, which need the exact
    Hessian unless they are converged); the exact Hessian
    is evaluated at every iterate except after a full step that
    was small (<= ``_REUSE_STEP`` relative) from a positive definite Hessian, where the
    previous one is used again (the chord step of Shamanskii's method: superlinear there;
    the exact Hessian is evaluated again as soon as the gradient fails to fall by
    ``_REUSE_RATE``). Where ``dedupe`` (per run; ``U_ref``, ``V_ref``: the best minimum found
    before), the run stops as soon as U, or the full step's trial point before it is
    evaluated, is within ``_SAME_MINIMUM`` (relative) of ``U_ref`` (it
    converges to that minimum) and ends at ``(U_ref, V_ref)`` itself, so it never wins against
    that minimum on round-off (short of a minimiser V_N is flat to ~eps: a plan 1e-8 off it can
    have a V_N a few ulps lower, and dual-horizon N = 1 would then leave the one-step law by
    1e-8), or when it is in the quadratic regime of a basin whose minimum
    is above ``V_ref`` (dominated): the Hessian positive definite, the last step a full one that
    cut the gradient by ``_REUSE_RATE``, and V_N minus four times the decrease the quadratic
    model predicts (V + 2 g'd) still above ``V_ref``. Also where ``dedupe``, every iteration
    first runs the chord probe (:func:`_chord_probe`) with ``H_ref``, the Hessian the run that
    found ``U_ref`` ended with: where the chord iteration from U reaches ``U_ref`` (gradients
    only, no Hessian), the run ends at ``(U_ref, V_ref)`` in the same way (a start ended so
    counts as positive definite in ``pd0``, as one already next to ``U_ref`` does).

    Returns ``(U, V, status, iterations, grad_norm, pd0, Hc)`` (status: a code into :data:`STATUS`;
    pd0: whether the Hessian at the (clipped) start is positive definite by :func:`_cholesky_step`;
    Hc: the last Hessian evaluated, the chord matrix of later runs' probes).
    """
    N = U0.shape[0]
    like = alpha
    U = clip_plan(U0, u_max)
    V = fill(like, np.inf)
    g = zeros((N,), like)
    eye = _eye(N, like)  # (read only: the stand-in Hessian of runs that take no step)
    Hc = eye  # (never written in place: every update of Hc binds another matrix)
    # Hc is the exact Hessian at U, evaluated with U's value and gradient (one evaluation, not two)
    carried = fill(like, False)
    if anyof(run):  # a run not asked for costs nothing
        # a first run (no best minimum to reach) needs the Hessian at its start unless it is converged there
        carried = land(run, lnot(dedupe))
        V, g, H = plan_terms(theta, z, U, y_ref, alpha, lam, P, ls, expected, n, m,
                             plain(2) if anyof(carried) else plain(1))
        Hc = where(carried, H, Hc)
    finite = np.isfinite(V)
    status = where(finite, _MAX_ITER, _NON_FINITE)
    active = land(run, finite)
    iters = fill(like, 0.0)
    gnorm = fill(like, np.inf)
    pd0 = lnot(active)
    fresh = fill(like, True)  # g is the gradient at U (False after a backtracked step: trials carry V only)
    reuse = fill(like, False)  # the Hessian Hc of the previous iterate may serve again
    quadratic = fill(like, False)  # the last step was a full one from a positive definite Hessian
    for _it in range(max_iter):
        if not anyof(active):
            break
        stale = land(active, lnot(fresh))
        if anyof(stale):
            # after a backtracked step (never a chord step: reuse is False) the next iterate needs the exact
            # Hessian unless it is converged: evaluated with the gradient
            hess = land(stale, lnot(reuse))
            _V, g_new, H = plan_terms(theta, z, U, y_ref, alpha, lam, P, ls, expected, n, m,
                                      plain(2) if anyof(hess) else plain(1))
            g = where(fresh, g, g_new)
            Hc = where(hess, H, Hc)
            carried = lor(carried, hess)
        pg, free = projected_gradient(U, g, u_max)
        gn = absmax(pg)
        fast = gn <= _REUSE_RATE * gnorm
        reuse = land(reuse, fast)  # the chord step did not pay: a new Hessian
        quadratic = land(quadratic, fast)
        gnorm = where(active, gn, gnorm)
        done = gn <= gtol * (1.0 + np.abs(V))
        bad = lnot(allfinite(g))
        status = where(land(active, done), _CONVERGED, status)
        status = where(land(active, bad), _NON_FINITE, status)
        active = land(active, lnot(lor(done, bad)))
        if anyof(dedupe):  # on the way into a minimum found before
            same = land(active, land(dedupe, absmax_diff(U, U_ref) <= _SAME_MINIMUM * (1.0 + absmax(U_ref))))
            # the run ends *at* that minimum, not where it stands: short of it V_N is flat to round-off,
            # and a V a few ulps below V_ref would let a plan ~1e-8 off the minimiser win
            U = where(same, U_ref, U)
            V = where(same, V_ref, V)
            status = where(same, _CONVERGED, status)
            active = land(active, lnot(same))
            if _it == 0:  # (counts as a positive definite start, as one already converged: no shift run)
                pd0 = lor(pd0, same)
        if anyof(land(active, dedupe)):
            same = _chord_probe(theta, z, U, pg, free, y_ref, alpha, lam, P, ls, expected, n, m, u_max, shift,
                                land(active, dedupe), U_ref, H_ref, eye)
            U = where(same, U_ref, U)
            V = where(same, V_ref, V)
            status = where(same, _CONVERGED, status)
            active = land(active, lnot(same))
            if _it == 0:
                pd0 = lor(pd0, same)  # (as a start next to that minimum: no shift run)
        if not anyof(active):
            break
        exact = land(active, lnot(reuse))  # Hc is (or is now made) the exact Hessian at U
        need = land(exact, lnot(carried))
        if anyof(need):
            H = plan_terms(theta, z, U, y_ref, alpha, lam, P, ls, expected, n, m, plain(2))[2]
            Hc = where(need, H, Hc)
        bad = lnot(allfinite(Hc))
        if _it == 0:  # a start that is already converged counts as positive definite (a shift run stops at once)
            pd0 = lor(lnot(active), land(lnot(bad), _cholesky_step(where(bad, eye, Hc), pg, like)[1]))
        status = where(land(active, bad), _NON_FINITE, status)
        active = land(active, lnot(bad))
        if not anyof(active):
            break
        iters = iters + where(active, 1.0, 0.0)
        d, pd = _direction(where(active, Hc, eye), pg, free, shift, like)
        if anyof(dedupe):  # in the quadratic regime of a basin whose minimum is above the best one: dominated
            dom = land(land(active, dedupe), land(land(pd, quadratic),
                                                  V + 2.0 * dot(g, d) > V_ref + 1e-9 * (1.0 + np.abs(V_ref))))
            status = where(dom, _CONVERGED, status)
            active = land(active, lnot(dom))
        # a step far beyond the current plan is a near-flat direction: cap it (|d| <= 10 (1 + |U|))
        cap = 10.0 * (1.0 + absmax(U))
        scale(d, np.minimum(1.0, cap / np.maximum(absmax(d), 1e-300)))
        # no representable decrease left along a descent direction: take the (tiny) Newton step
        # if V_N does not rise beyond round-off (it sharpens U, which V_N cannot resolve), stop
        flat = land(active, -dot(g, d) <= 1e-13 * (1.0 + np.abs(V)))
        # a run ends only on a step from the exact Hessian (a full Newton step lands on the minimum to
        # round-off; a chord step would leave U ~1e-8 off): with a reused one it takes no step now and
        # evaluates the exact Hessian in the next iteration
        redo = land(flat, lnot(exact))
        flat = land(flat, exact)
        if anyof(flat):
            Ut = trial_plan(U, 1.0, d, u_max)
            Vt = plan_terms(theta, z, Ut, y_ref, alpha, lam, P, ls, expected, n, m, plain(0))[0]
            ok = land(flat, land(np.isfinite(Vt), Vt <= V + 4.0 * _EPS * (1.0 + np.abs(V))))
            U = where(ok, Ut, U)
            V = where(ok, Vt, V)
            status = where(flat, _CONVERGED, status)
            active = land(active, lnot(flat))
        move = land(active, lnot(redo))
        Ut = trial_plan(U, 1.0, d, u_max)
        if anyof(dedupe):  # the full step lands next to the best minimum so far: the run ends at it (as above)
            same = land(move, land(dedupe, absmax_diff(Ut, U_ref) <= _SAME_MINIMUM * (1.0 + absmax(U_ref))))
            U = where(same, U_ref, U)
            V = where(same, V_ref, V)
            status = where(same, _CONVERGED, status)
            active = land(active, lnot(same))
            move = land(move, lnot(same))
        carried = fill(like, False)
        if not anyof(move):  # no run takes a step (it ended, or it evaluates its exact Hessian first)
            reuse = land(reuse, move)
            quadratic = land(quadratic, move)
            fresh = lor(fresh, lnot(move))
            continue
        # Armijo backtracking on the projected path; the full step with its gradient, and with its Hessian
        # where the next iterate needs the exact one (the step is not a small one from a positive definite
        # Hessian, see reuse below): one evaluation instead of two when the full step is taken
        size = absmax_diff(Ut, U)
        want = land(move, lnot(land(pd, land(size > 1e-14 * (1.0 + absmax(U)), size <= _REUSE_STEP * (
            1.0 + absmax(U))))))
        Vt, gt, Ht = plan_terms(theta, z, Ut, y_ref, alpha, lam, P, ls, expected, n, m,
                                plain(2) if anyof(want) else plain(1))
        ok = land(move, land(np.isfinite(Vt), Vt <= V + _ARMIJO * dot_diff(g, Ut, U)))
        U_new = where(ok, Ut, U)
        V_new = where(ok, Vt, V)
        g_new = where(ok, gt, g)
        full = ok
        carried = land(ok, want)
        if anyof(carried):
            Hc = where(carried, Ht, Hc)
        accepted = lor(lnot(move), ok)
        t = where(accepted, 1.0, 0.5)
        for _ls in range(1, _BACKTRACKS):
            if not anyof(lnot(accepted)):
                break
            Ut = trial_plan(U, t, d, u_max)
            Vt = plan_terms(theta, z, Ut, y_ref, alpha, lam, P, ls, expected, n, m, plain(0))[0]
            ok = land(lnot(accepted), land(np.isfinite(Vt), Vt <= V + _ARMIJO * dot_diff(g, Ut, U)))
            U_new = where(ok, Ut, U_new)
            V_new = where(ok, Vt, V_new)
            accepted = lor(accepted, ok)
            t = where(accepted, t, 0.5 * t)
        step = absmax_diff(U_new, U)
        tiny = land(move, land(accepted, step <= 1e-14 * (1.0 + absmax(U))))
        stalled = land(tiny, exact)  # (after a chord step: the exact Hessian first, as above)
        failed = land(move, lnot(accepted))
        quadratic = land(move, land(full, pd))
        reuse = land(land(quadratic, lnot(tiny)), step <= _REUSE_STEP * (1.0 + absmax(U)))
        fresh = lor(lnot(move), full)
        U = where(move, U_new, U)
        V = where(move, V_new, V)
        g = where(full, g_new, g)
        status = where(stalled, _CONVERGED, status)
        status = where(failed, _LINE_SEARCH_FAILED, status)
        active = land(active, lnot(lor(stalled, failed)))
    if anyof(land(active, lnot(fresh))):  # max_iter reached: report the gradient at the final plan
        g_new = plan_terms(theta, z, U, y_ref, alpha, lam, P, ls, expected, n, m, plain(1))[1]
        g = where(fresh, g, g_new)
    if anyof(active):
        gnorm = where(active, absmax(projected_gradient(U, g, u_max)[0]), gnorm)
    V = where(land(run, np.isfinite(V)), V, np.inf)
    return U, V, status, iters, gnorm, land(run, pd0), Hc


def solve_run(theta, z, starts, y_ref, alpha, lam, P, ls, expected, n, m, u_max, gtol, max_iter, flips):
    """Newton from every start (the lowest V_N wins) for one run; see :func:`dualopt.horizon_newton.solve_plan`.

    Every start is solved with the |eigenvalue| modification and, where its Hessian is not
    positive definite, also with the shift (two descent paths reach different minima; at a
    positive definite start both take the same first step). With ``flips`` and N >= ``_FLIPS_FROM_N``,
    three more runs from the best plan: its tail u_t.. negated (t = 1 and t = N // 2) and it
    delayed by one step.
    Every run after the first stops when it reaches the best plan found so far (``dedupe`` of
    :func:`newton_run`): it would converge to that minimum, and it ends at it. Its chord probe
    uses the Hessian of the run that found that plan.

    Returns ``(U, V, status, iterations, start, grad_norm, V_starts)``; ``start`` indexes
    ``starts`` (``len(starts)``: a flip run won).
    """
    S = starts.shape[0]
    N = starts.shape[1]
    like = alpha
    V_starts = zeros((S,), like)
    pd_starts = zeros((S,), like)  # 1.0 where the Hessian at start s is positive definite
    start = fill(like, 0.0)
    U_b, V_b, st_b, its, gn_b, pd, H_b = newton_run(theta, z, starts[0], y_ref, alpha, lam, P, ls, expected, n, m,
                                                    u_max, gtol, max_iter, plain_bool(False),
                                                    plain_bool(fill(like, True)), starts[0], V_starts[0],
                                                    plain_bool(fill(like, False)), _eye(N, like))
    V_starts[0] = V_b
    pd_starts[0] = where(pd, 1.0, 0.0)
    for s in range(1, S):
        U, V, st, it, gn, pd, Hr = newton_run(theta, z, starts[s], y_ref, alpha, lam, P, ls, expected, n, m, u_max,
                                              gtol, max_iter, plain_bool(False), plain_bool(fill(like, True)), U_b,
                                              V_b, plain_bool(np.isfinite(V_b)), H_b)
        V_starts[s] = V
        pd_starts[s] = where(pd, 1.0, 0.0)
        its = its + it
        better = V < V_b  # strict: the first of equal minima wins
        U_b, V_b, st_b, gn_b, H_b = where(better, U, U_b), where(better, V, V_b), where(better, st, st_b), where(
            better, gn, gn_b), where(better, Hr, H_b)
        start = where(better, 1.0 * s, start)
    for s in range(S):  # at a positive definite start both modifications take the same first step
        U, V, st, it, gn, pd, Hr = newton_run(theta, z, starts[s], y_ref, alpha, lam, P, ls, expected, n, m, u_max,
                                              gtol, max_iter, plain_bool(True), pd_starts[s] < 0.5, U_b, V_b,
                                              plain_bool(np.isfinite(V_b)), H_b)
        V_starts[s] = np.minimum(V_starts[s], V)
        its = its + it
        better = V < V_b
        U_b, V_b, st_b, gn_b, H_b = where(better, U, U_b), where(better, V, V_b), where(better, st, st_b), where(
            better, gn, gn_b), where(better, Hr, H_b)
        start = where(better, 1.0 * s, start)
    if flips and N >= _FLIPS_FROM_N:
        # local minima differ by the sign pattern of the plan's tail and by its phase
        h = N // 2
        U_f = zeros((N,), like)
        V_f = fill(like, np.inf)
        st_f = fill(like, 0.0)
        gn_f = fill(like, np.inf)
        for f in range(3):
            U0 = U_b.copy()
            for j in range(N):
                if f == 0 and j >= 1 or f == 1 and j >= h:
                    U0[j] = -U_b[j]
                elif f == 2:
                    U0[j] = U_b[j - 1] if j >= 1 else 0.0 * U_b[0]
            U, V, st, it, gn, pd, Hr = newton_run(theta, z, U0, y_ref, alpha, lam, P, ls, expected, n, m, u_max,
                                                  gtol, max_iter, plain_bool(False), plain_bool(fill(like, True)), U_b,
                                                  V_b, plain_bool(np.isfinite(V_b)), H_b)
            its = its + it
            better = V < V_f
            U_f, V_f, st_f, gn_f = where(better, U, U_f), where(better, V, V_f), where(better, st, st_f), where(
                better, gn, gn_f)
        better = V_f < V_b
        U_b, V_b, st_b, gn_b = where(better, U_f, U_b), where(better, V_f, V_b), where(better, st_f, st_b), where(
            better, gn_f, gn_b)
        start = where(better, 1.0 * S, start)
    return U_b, V_b, st_b, its, start, gn_b, V_starts


# --------------------------------------------------------------- the recursive one-step plan
def one_step_plan_core(theta, z, y_ref, alpha, lam, P, ls, n, m, others, has_umax, u_max, U, zj, h, c, q, Pj, Pn,
                       prow):
    """The one-step dual law applied recursively along the prediction, for one run (batched: run axis *first*).

    u_j = u(k-2+j) is the *global* minimiser of the one-step cost (3.14) (projection) resp. (5.11) (least
    squares) at the predicted state z_j (and P_j), with the reference y*(k-1+j): the real roots of the
    generated quintic (3.22) resp. (5.13) and the weighted one-step input (3.7) compared by their cost
    (:func:`dualopt.solver.global_min_core` on the law code of :mod:`dualopt.objectives`, as the engine's
    ``dual-gain`` law does), within |u| <= u_max where ``has_umax``. Then y_hat_j = h_j' theta_hat (3.11) is
    shifted into z, and for least squares P is updated along h_j by (2.6') (the generated ``pair_update`` of
    :mod:`derive.horizon`, as :func:`plan_terms` does).

    Unlike the rest of this module this is written in the convention of :mod:`dualopt.elementwise` (a batch
    has the run axis first: ``theta (R, p)``, ``P (R, p, p)``, ``U (R, N)``), so that it calls the solver cores
    of the one-step laws as they are; compiled, one run's arrays are the same in both conventions.

    Parameters
    ----------
    theta : (p,) array
        theta_hat(k-1) (b1 after the A3 guard), layout [a, b].
    z : (p-1,) array
        z(k-1) = [y(k-1)..y(k-n), u(k-2)..u(k-m)].
    y_ref : (N,) array
        y*(k), ..., y*(k+N-1).
    alpha, lam : float
        Weights of (3.14).
    P : (p, p) array
        P(k-1) (read only when ``ls``).
    ls : bool
        Least squares (5.11) with P propagated, else the projection term (3.16).
    n, m : int
        Plant orders (p = n + m).
    others : (p-1,) int array
        The indices of theta other than b1 (``n``), in order.
    has_umax : bool
        Whether |u| <= u_max binds.
    u_max : float
        The bound (any float where ``has_umax`` is False).
    U : (N,) array
        Receives the plan.
    zj, h, c, q, Pj, Pn, prow : arrays
        Work arrays shaped like ``z``, ``theta``, ``z``, ``theta``, ``P``, ``P``, ``z``.
    """
    p = n + m
    b1 = column(theta, n)
    for i in range(p - 1):
        set_column(zj, i, column(z, i))
        set_column(c, i, column(theta, others[i]))
    for i in range(p):
        for k in range(p):
            set_entry(Pj, i, k, entry(P, i, k))
    for j in range(ncols(U)):
        free_err = rowdot(c, zj) - column(y_ref, j)  # (3.15)
        u_w = closed_forms_weighted_one_step(b1, free_err, alpha)  # noqa: F821  (3.7): an extra candidate
        if ls:
            P_bb, Pbc_z, zPccz = ls_terms_core(Pj, zj, n, others, prow)  # (5.6b)
            pr = pack7(b1, free_err, alpha, lam, P_bb, Pbc_z, zPccz)
            coeffs = as_coeffs(dual_ls_quintic(b1, free_err, alpha, lam, P_bb, Pbc_z, zPccz))  # noqa: F821  (5.13)
            g, _, _ = global_min_core(DUAL_LS, pr, real_roots_core(coeffs), has_umax, u_max, u_w, True)
        else:
            M = 1.0 + rowdot(zj, zj)  # (3.22)
            pr = pack7(b1, free_err, alpha, lam, M, 0.0, 0.0)
            coeffs = as_coeffs(dual_projection_quintic(b1, free_err, alpha, lam, M))  # noqa: F821  (3.22)
            g, _, _ = global_min_core(DUAL_PROJECTION, pr, real_roots_core(coeffs), has_umax, u_max, u_w, True)
        u = where(np.isfinite(g), g, where(np.isfinite(u_w), u_w, 0.0))
        set_column(U, j, u)
        # h(k-2+j) = [y_hat.., u_j, u..] (3.11)
        for i in range(n):
            set_column(h, i, column(zj, i))
        set_column(h, n, u)
        for i in range(n, p - 1):
            set_column(h, i + 1, column(zj, i))
        if ls:  # (2.6') along the prediction
            for i in range(p):
                set_column(q, i, rowdot(row(Pj, i), h))
            s = rowdot(h, q)
            for i in range(p):
                for k in range(p):
                    set_entry(Pn, i, k, pair_update(entry(Pj, i, k), column(q, i), column(q, k), s))  # (2.6')
            for i in range(p):
                for k in range(p):
                    set_entry(Pj, i, k, entry(Pn, i, k))
        set_column(zj, 0, rowdot(h, theta))  # y_hat (3.11)
        for i in range(1, n):
            set_column(zj, i, column(h, i - 1))
        for i in range(m - 1):
            set_column(zj, n + i, column(h, n + i))


def _others(p, n):
    return np.array([i for i in range(p) if i != n], dtype=np.int64)


def one_step_batched(theta, z, y_ref, alpha, lam, P, n, m, u_max):
    """:func:`one_step_plan_core` in numpy on all runs at once (run axis first): the plan ``(R, N)``."""
    R, p = theta.shape
    U = np.zeros(np.shape(y_ref))
    Pa = np.zeros((R, p, p)) if P is None else np.asarray(P, float)
    with np.errstate(all="ignore"):
        one_step_plan_core(theta, z, y_ref, np.broadcast_to(alpha, (R,)), np.broadcast_to(lam, (R,)), Pa,
                           P is not None, n, m, _others(p, n), u_max is not None,
                           0.0 if u_max is None else float(u_max), U, np.zeros((R, p - 1)), np.zeros((R, p)),
                           np.zeros((R, p - 1)), np.zeros((R, p)), np.zeros((R, p, p)), np.zeros((R, p, p)),
                           np.zeros((R, p - 1)))
    return U


def _one_step_all(theta, z, y_ref, alpha, lam, P, ls, expected, n, m, others, has_umax, u_max, U, V):
    """The compiled loop over runs of :func:`one_step_plan_core`, with V_N of each plan (:func:`plan_terms`)."""
    p = n + m
    zj, h, c, q = np.zeros(p - 1), np.zeros(p), np.zeros(p - 1), np.zeros(p)
    Pj, Pn, prow = np.zeros((p, p)), np.zeros((p, p)), np.zeros(p - 1)
    for r in range(theta.shape[0]):
        one_step_plan_core(theta[r], z[r], y_ref[r], alpha[r], lam[r], P[r], ls, n, m, others, has_umax, u_max, U[r],
                           zj, h, c, q, Pj, Pn, prow)
        V[r] = plan_terms(theta[r], z[r], U[r], y_ref[r], alpha[r], lam[r], P[r], ls, expected, n, m, 0)[0]


def one_step_compiled(data, u_max):
    """:func:`one_step_plan_core` compiled, one run after another: the plan ``(R, N)`` and its V_N ``(R,)``."""
    R, p, P = _inputs(data)
    U, V = np.zeros((R, data.N)), np.zeros(R)
    kernels()["_one_step_all"](np.ascontiguousarray(data.theta, float), np.ascontiguousarray(data.z, float),
                               np.ascontiguousarray(data.y_ref, float), np.ascontiguousarray(data.alpha, float),
                               np.ascontiguousarray(data.lam, float), np.ascontiguousarray(P, float),
                               data.P is not None, data.cost == "expected", data.n, data.m, _others(p, data.n),
                               u_max is not None, 0.0 if u_max is None else float(u_max), U, V)
    return U, V


# --------------------------------------------------------------- drivers
def _inputs(data):
    R, p = data.theta.shape
    P = np.zeros((R, p, p)) if data.P is None else data.P
    return R, p, P


def solve_batched(data, starts, u_max, gtol, max_iter, flips):
    """:func:`solve_run` in numpy on all runs at once (run axis last). ``starts (S, R, N)``."""
    R, p, P = _inputs(data)
    um = np.inf if u_max is None else float(u_max)
    with np.errstate(all="ignore"):  # overflowing trial plans give inf/NaN costs: rejected, never applied
        out = solve_run(data.theta.T, data.z.T, np.moveaxis(starts, 1, -1), data.y_ref.T, np.asarray(data.alpha, float),
                        np.asarray(data.lam, float), np.moveaxis(P, 0, -1), data.P is not None,
                        data.cost == "expected", data.n, data.m, np.full(R, um), gtol, max_iter, flips)
    U, V, st, its, start, gn, Vs = out
    return U.T, V, st, its, start, gn, Vs.T


_KERNELS: dict = {}


def kernels() -> dict:
    """The compiled forms (numba dispatchers, built once per process): ``"_solve_all"`` and the rest."""
    if _KERNELS:
        return _KERNELS
    from dualopt.compiled import available
    from dualopt.errors import ConfigError

    if not available():
        raise ConfigError("engine", "the compiled Newton solver of dual-horizon needs numba (pip install 'dualopt[fast]')")
    import numba

    from dualopt._generated import dual_horizon_kernels as hk
    from dualopt.elementwise import compile_scalar

    from dualopt.compiled import _cache_folder_set, scalar_functions

    engine = scalar_functions()  # made in the engine's own cache folder
    folder = _cache_folder()
    with _cache_folder_set(folder):  # the engine's cache folder and locator, read when each dispatcher is made
        jit = numba.njit(cache=folder is not None, error_model="numpy", nogil=True)
        # the array primitives are inlined into their callers: a slice passed to a compiled function that is not
        # inlined costs a view and its reference counting (~36 ns a call, against ~4 ns for the loop inlined);
        # plan_terms makes hundreds of such calls, so inlining made the solver 1.5-3.3x faster, plans bit-identical
        jit_inline = numba.njit(cache=folder is not None, error_model="numpy", nogil=True, inline="always")
        gen = {"stage_dual": hk.dual_horizon_stage, "stage_dual_grad": hk.dual_horizon_stage_grad,
               "stage_dual_hess": hk.dual_horizon_stage_hess, "stage_expected": hk.dual_horizon_stage_expected,
               "stage_expected_grad": hk.dual_horizon_stage_expected_grad,
               "stage_expected_hess": hk.dual_horizon_stage_expected_hess, "pair_update": hk.dual_horizon_pair_update,
               "pair_update_grad": hk.dual_horizon_pair_update_grad, "pair_update_hess": hk.dual_horizon_pair_update_hess}
        gen.update({name: getattr(hk, name) for name in hk.HELPERS})
        gen.update(SCALAR_FORMS)
        functions = {f.__name__: f for f in (plan_terms, _identification_hessian, _sym4, _eye, _cholesky_step, _direction,
                                            _chord_probe, newton_run, solve_run, _solve_all)}
        # the one-step plan calls the compiled engine's own forms of the one-step laws' solver cores and
        # generated kernels (the same dispatchers its loop calls; this folder lies inside the engine's, whose
        # name hashes their sources)
        borrowed = {name: engine[name] for name in _ENGINE_CALLEES}
        for f in (one_step_plan_core, _one_step_all):
            functions[f.__name__] = types.FunctionType(f.__code__, {**f.__globals__, **borrowed}, f.__name__,
                                                       f.__defaults__, f.__closure__)
        _KERNELS.update(compile_scalar(functions, jit, extra=gen, jit_inline=jit_inline, inline=tuple(SCALAR_FORMS)))
    return _KERNELS


#: what :func:`one_step_plan_core` calls of the compiled engine (:func:`dualopt.compiled.scalar_functions`)
_ENGINE_CALLEES = ("global_min_core", "real_roots_core", "pack7", "as_coeffs", "ls_terms_core") + _ONE_STEP_GENERATED


#: the sources the compiled solver is built from (their hash names its disk cache)
_SOURCES = ("dualopt/horizon_kernel.py", "dualopt/elementwise.py", "dualopt/_generated/dual_horizon_kernels.py")


def _cache_folder() -> str | None:
    """``<compiled engine's cache folder>/horizon-<hash of _SOURCES>``, or None (caching off).

    numba checks a cached function against its own file only; the hash makes a change of a
    callee (a regenerated stage function, a primitive) a new folder. See
    :func:`dualopt.compiled.cache_dir` (``DUALOPT_NUMBA_CACHE=0`` turns caching off).
    """
    import hashlib
    import os

    from dualopt.compiled import cache_dir

    base = cache_dir()
    if base is None:
        return None
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    h = hashlib.sha256()
    for rel in _SOURCES:
        with open(os.path.join(root, rel), "rb") as fh:
            h.update(fh.read())
    path = os.path.join(base, "horizon-" + h.hexdigest()[:16])
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:
        return None
    return path if os.access(path, os.W_OK) else None


def _solve_all(theta, z, starts, y_ref, alpha, lam, P, ls, expected, n, m, u_max, gtol, max_iter, flips,
               U, V, st, its, start, gn, Vs):
    """The compiled loop over runs (outputs written into the arrays passed)."""
    for r in range(theta.shape[0]):
        out = solve_run(theta[r], z[r], starts[r], y_ref[r], alpha[r], lam[r], P[r], ls, expected, n, m, u_max,
                        gtol, max_iter, flips)
        U[r] = out[0]
        V[r], st[r], its[r], start[r], gn[r] = out[1], out[2], out[3], out[4], out[5]
        Vs[r] = out[6]


def solve_compiled(data, starts, u_max, gtol, max_iter, flips):
    """:func:`solve_run` compiled, one run after another. ``starts (S, R, N)``."""
    R, p, P = _inputs(data)
    S, _, N = starts.shape
    U, V, st, its, start, gn = (np.zeros((R, N)), np.zeros(R), np.zeros(R), np.zeros(R), np.zeros(R), np.zeros(R))
    Vs = np.zeros((R, S))
    kernels()["_solve_all"](np.ascontiguousarray(data.theta, float), np.ascontiguousarray(data.z, float),
                            np.ascontiguousarray(np.moveaxis(starts, 1, 0), float),
                            np.ascontiguousarray(data.y_ref, float), np.ascontiguousarray(data.alpha, float),
                            np.ascontiguousarray(data.lam, float), np.ascontiguousarray(P, float), data.P is not None,
                            data.cost == "expected", data.n, data.m, np.inf if u_max is None else float(u_max),
                            float(gtol), int(max_iter), bool(flips), U, V, st, its, start, gn, Vs)
    return U, V, st, its, start, gn, Vs
