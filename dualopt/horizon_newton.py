r"""Batched Newton solver for the plan of ``dual-horizon`` (all runs and all starts at once).

V_N is not convex (the identification term is not), so the solver is a
damped Newton method on ``(R, N)`` arrays:

* the Hessian of :func:`dualopt.horizon_model.derivatives` is made positive
  definite by taking absolute values of its eigenvalues (floored at a
  relative ``1e-10``), so every step is a descent direction, also at saddles;
* an Armijo backtracking line search along the projected path
  ``clip(U + t d, -u_max, u_max)`` accepts only decreasing steps, so V_N never
  increases from the start;
* the bound |u| <= u_max is an active set: a component at its bound whose
  gradient points outwards is held there.

Every start is solved (stacked as extra rows) and the lowest V_N wins, so
the result is never worse than any start, in particular the recursive
one-step plan. Per run the solver reports a status (:data:`STATUS`), the
Newton iterations of all starts and the winning start.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dualopt.horizon_model import HorizonData, derivatives, value

__all__ = ["STATUS", "NewtonResult", "newton", "solve_plan"]

#: Per-row outcome codes of :func:`newton` (index = code).
STATUS = ("converged", "max-iterations", "line-search-failed", "non-finite")
_ARMIJO = 1e-4


@dataclass
class NewtonResult:
    """Outcome of :func:`solve_plan` for R runs.

    Attributes
    ----------
    U : (R, N) array
        Best plan found.
    V : (R,) array
        V_N(U).
    status : (R,) int array
        Code into :data:`STATUS` of the winning start's Newton run.
    iterations : (R,) int array
        Newton iterations, summed over the starts.
    start : (R,) int array
        Index of the winning start (``len(starts)``: the tail-flip run of :func:`solve_plan`).
    grad_norm : (R,) array
        Largest projected-gradient entry at U.
    V_starts : (R, S) array
        V_N of each start's final plan.
    """

    U: np.ndarray
    V: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    start: np.ndarray
    grad_norm: np.ndarray
    V_starts: np.ndarray


def _projected_gradient(U, g, u_max):
    if u_max is None:
        return g, np.ones(U.shape, bool)
    held = ((U <= -u_max) & (g > 0)) | ((U >= u_max) & (g < 0))
    return np.where(held, 0.0, g), ~held


def _direction(H, pg, free, modification):
    """Newton direction for a modified Hessian (a descent direction for any symmetric H).

    ``modification`` (per row, ``(R, 1)`` strings): ``"abs"``: eigenvalues replaced by their
    absolute values; ``"shift"``: H + delta I with the smallest delta making it positive
    definite (the inertia correction of IPOPT).
    """
    N = H.shape[-1]
    eye = np.eye(N)
    fm = free[:, :, None] & free[:, None, :]
    Hf = np.where(fm, H, eye)  # held components: identity rows (their gradient is 0)
    w, Q = np.linalg.eigh(Hf)
    floor = 1e-10 * (1.0 + np.max(np.abs(w), axis=1, keepdims=True))
    w = np.where(np.asarray(modification) == "abs", np.maximum(np.abs(w), floor),
                 w + np.maximum(floor - w[:, :1], 0.0))
    d = -np.einsum("rij,rj->ri", Q, np.einsum("rji,rj->ri", Q, pg) / w)
    return np.where(free, d, 0.0)


def newton(data: HorizonData, U0: np.ndarray, u_max: float | None = None, gtol: float = 1e-12,
           max_iter: int = 50, modification="abs") -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Damped projected Newton from ``U0 (R, N)`` for the R problems of ``data``.

    Converged when the projected gradient is <= ``gtol * (1 + |V|)`` in every
    entry, or when a full line search moves U by less than 1e-14 relative
    without increasing V (no further progress at double precision).

    Returns ``(U, V, status, iterations, grad_norm)``.
    """
    with np.errstate(all="ignore"):  # overflowing trial plans give inf/NaN costs: rejected, never applied
        return _newton(data, U0, u_max, gtol, max_iter, modification)


def _newton(data, U0, u_max, gtol, max_iter, modification):
    U = np.array(U0, float)
    mods = np.broadcast_to(np.asarray(modification), (U.shape[0],)).reshape(-1, 1)
    if u_max is not None:
        U = np.clip(U, -u_max, u_max)
    R = U.shape[0]
    V = value(data, U)
    status = np.full(R, STATUS.index("max-iterations"))
    iters = np.zeros(R, int)
    gnorm = np.full(R, np.inf)
    status[~np.isfinite(V)] = STATUS.index("non-finite")
    active = np.isfinite(V)
    for _ in range(max_iter):
        rows = np.flatnonzero(active)
        if rows.size == 0:
            break
        sub = data if rows.size == R else data.rows(rows)
        Vr, g, H = derivatives(sub, U[rows])
        pg, free = _projected_gradient(U[rows], g, u_max)
        gnorm[rows] = np.max(np.abs(pg), axis=1)
        bad = ~(np.all(np.isfinite(g), axis=1) & np.all(np.isfinite(H), axis=(1, 2)))
        done = gnorm[rows] <= gtol * (1.0 + np.abs(Vr))
        status[rows[done]] = STATUS.index("converged")
        status[rows[bad]] = STATUS.index("non-finite")
        keep = ~(done | bad)
        active[rows[~keep]] = False
        rows, Vr, g, H, pg, free = rows[keep], Vr[keep], g[keep], H[keep], pg[keep], free[keep]
        if rows.size == 0:
            break
        iters[rows] += 1
        d = _direction(H, pg, free, mods[rows])
        # a step far beyond the current plan is a near-flat direction: cap it (|d| <= 10 (1 + |U|))
        cap = 10.0 * (1.0 + np.max(np.abs(U[rows]), axis=1))
        dn = np.max(np.abs(d), axis=1)
        d = d * np.minimum(1.0, cap / np.maximum(dn, 1e-300))[:, None]
        # no representable decrease left along a descent direction: take the (tiny) Newton step
        # if V_N does not rise beyond round-off (it sharpens U, which V_N cannot resolve), stop
        flat = -np.einsum("ri,ri->r", g, d) <= 1e-13 * (1.0 + np.abs(Vr))
        if np.any(flat):
            fr = rows[flat]
            Ut = U[fr] + d[flat]
            if u_max is not None:
                Ut = np.clip(Ut, -u_max, u_max)
            Vt = value(data.rows(fr), Ut)
            ok = np.isfinite(Vt) & (Vt <= Vr[flat] + 4 * np.finfo(float).eps * (1.0 + np.abs(Vr[flat])))
            U[fr[ok]], V[fr[ok]] = Ut[ok], Vt[ok]
            status[fr] = STATUS.index("converged")
            active[fr] = False
        rows, Vr, g, d = rows[~flat], Vr[~flat], g[~flat], d[~flat]
        if rows.size == 0:
            break
        sub = data.rows(rows)
        t = np.ones(rows.size)
        Ur = U[rows]
        accepted = np.zeros(rows.size, bool)
        U_new = Ur.copy()
        V_new = Vr.copy()
        for _ls in range(40):  # Armijo backtracking on the projected path
            todo = np.flatnonzero(~accepted)
            if todo.size == 0:
                break
            Ut = Ur[todo] + t[todo, None] * d[todo]
            if u_max is not None:
                Ut = np.clip(Ut, -u_max, u_max)
            Vt = value(sub.rows(todo), Ut)
            ok = np.isfinite(Vt) & (Vt <= Vr[todo] + _ARMIJO * np.einsum("ri,ri->r", g[todo], Ut - Ur[todo]))
            acc = todo[ok]
            accepted[acc] = True
            U_new[acc], V_new[acc] = Ut[ok], Vt[ok]
            t[todo[~ok]] *= 0.5
        step = np.max(np.abs(U_new - Ur), axis=1)
        stalled = accepted & (step <= 1e-14 * (1.0 + np.max(np.abs(Ur), axis=1)))
        failed = ~accepted
        U[rows], V[rows] = U_new, V_new
        status[rows[stalled]] = STATUS.index("converged")
        status[rows[failed]] = STATUS.index("line-search-failed")
        active[rows[stalled | failed]] = False
    if np.any(active):  # max_iter reached: report the gradient at the final plan
        rows = np.flatnonzero(active)
        _, g, _ = derivatives(data.rows(rows), U[rows])
        gnorm[rows] = np.max(np.abs(_projected_gradient(U[rows], g, u_max)[0]), axis=1)
    return U, V, status, iters, gnorm


#: Hessian modifications every start is solved with (two descent paths per start: the
#: landscape has several local minima, and the two paths reach different ones).
MODIFICATIONS = ("abs", "shift")


def solve_plan(data: HorizonData, starts: list[np.ndarray], u_max: float | None = None, gtol: float = 1e-12,
               max_iter: int = 50, modifications=MODIFICATIONS, flips: bool = True) -> NewtonResult:
    """Newton from every start and modification (stacked rows); the lowest V_N wins.

    With ``flips``, three last Newton runs start from the best plan with the sign of its
    tail u_t, ..., u_{N-1} reversed (t = 1 and t = N // 2) and from the best plan delayed
    by one step: local minima of V_N differ by such sign patterns and phases (the
    identification term rewards |u| of either sign), and this finds a lower one where
    all starts led to the same basin (found necessary on (6.36), N = 10, in 3 of 20016
    sampled problems: see benchmarks/horizon.py and tests/test_horizon.py).

    Since the line search never increases V_N, the result is never worse than
    the best start. ``start`` in the result is the index into ``starts`` (``len(starts)``:
    the tail-flip run).
    """
    R = data.R
    S = len(starts)
    M = len(modifications)
    K = S * M
    U0 = np.concatenate([np.asarray(s, float) for s in starts], axis=0)
    if u_max is not None:
        U0 = np.clip(U0, -u_max, u_max)
    base = data.rows(np.tile(np.arange(R), S))
    # where the Hessian at a start is positive definite every modification takes the same first
    # step: solve those starts once (the first modification), the others with each modification
    with np.errstate(all="ignore"):
        H0 = derivatives(base, U0)[2]
        pd = np.zeros(S * R, bool)
        fin = np.all(np.isfinite(H0), axis=(1, 2))
        pd[fin] = np.linalg.eigvalsh(H0[fin])[:, 0] > 0
    todo = [np.arange(S * R)] + [np.flatnonzero(~pd)] * (M - 1)
    idx = np.concatenate([t for t in todo])
    mods = np.concatenate([np.full(t.size, mod) for t, mod in zip(todo, modifications)])
    Ur, Vr_, st_r, it_r, gn_r = newton(base.rows(idx), U0[idx], u_max, gtol, max_iter, mods)
    U = np.zeros((K * R, U0.shape[1]))
    V = np.full(K * R, np.inf)
    st = np.full(K * R, STATUS.index("converged"))
    it = np.zeros(K * R, int)
    gn = np.full(K * R, np.inf)
    dest = np.concatenate([t + i * S * R for i, t in enumerate(todo)])
    U[dest], V[dest], st[dest], it[dest], gn[dest] = Ur, Vr_, st_r, it_r, gn_r
    Vs = np.where(np.isfinite(V), V, np.inf).reshape(K, R).T  # (R, K): start-major within a modification
    best = np.argmin(Vs, axis=1)
    pick = best * R + np.arange(R)
    V_starts = Vs.reshape(R, len(modifications), S).min(axis=1)
    U_b, V_b, st_b, gn_b = U[pick], V[pick], st[pick], gn[pick]
    its = it.reshape(K, R).sum(axis=0)
    start = best % S
    N = U_b.shape[1]
    if flips and N > 1:
        # the local minima differ by the sign pattern of the plan's tail and by its phase: from the
        # best plan with its tail u_t.. negated (t = 1 and t = N // 2) and from it delayed by one
        # step ((0, u_0, .., u_{N-2})), one more Newton run each
        flip1 = np.concatenate([U_b[:, :1], -U_b[:, 1:]], axis=1)
        h = N // 2
        flip2 = np.concatenate([U_b[:, :h], -U_b[:, h:]], axis=1)
        delay = np.concatenate([np.zeros((R, 1)), U_b[:, :-1]], axis=1)
        U_f = np.concatenate([flip1, flip2, delay])
        F = 3
        Uf, Vf, stf, itf, gnf = newton(data.rows(np.tile(np.arange(R), F)), U_f, u_max, gtol, max_iter, "abs")
        Vf = np.where(np.isfinite(Vf), Vf, np.inf).reshape(F, R)
        bf = np.argmin(Vf, axis=0)
        pf = bf * R + np.arange(R)
        better = Vf[bf, np.arange(R)] < V_b
        U_b = np.where(better[:, None], Uf[pf], U_b)
        V_b = np.where(better, Vf[bf, np.arange(R)], V_b)
        st_b = np.where(better, stf[pf], st_b)
        gn_b = np.where(better, gnf[pf], gn_b)
        its = its + itf.reshape(F, R).sum(axis=0)
        start = np.where(better, S, start)
    return NewtonResult(U=U_b, V=V_b, status=st_b, iterations=its, start=start, grad_norm=gn_b,
                        V_starts=V_starts)
