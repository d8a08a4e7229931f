r"""The N-step dual cost V_N of ``dual-horizon`` (section 8.2): one recursion, three back ends.

The cost is stated in :mod:`derive.horizon` as stage functions (the stage
index (3.14) in terms of (y_hat, u, h'Ph), and the least-squares update
(2.6') on Gram entries); ``derive`` emits them with their exact gradients
and Hessians (``dualopt/_generated/dual_horizon.py``). :func:`recursion` is
the only place that assembles them over the horizon:

1. the predicted regressors h_j = h(k-1+j) (the planned input u_j inserted,
   predicted outputs y_hat_j = h_j' theta_hat (3.11) shifted in);
2. the Gram matrix g_ji = h_j' P(k-1) h_i of the predicted regressors, and
   for least squares the update (2.6') of every later pair at every stage
   (``pair_update``), so that s_j = h_j' P_j h_j after j updates; for the
   projection term s_j = h_j' h_j (3.16);
3. V_N = sum_j stage(y_hat_j, u_j, s_j; y*_j, alpha, lam).

The same code runs on

* :class:`ValueOps`: numpy values ``(R,)`` -- V_N only (line searches);
* :class:`JetOps`: second-order forward jets in the plan U (value, gradient
  ``(R, N)``, Hessian ``(R, N, N)``), each generated stage function entering
  through its generated gradient and Hessian (chain rule, :func:`_chain`);
* :class:`CasadiOps`: casadi SX for the IPOPT model, the stage functions
  lambdified from the same sympy expressions.

Cost of the jets: the regressors are affine in U, so the Hessians of the
initial Gram entries are constant and cached per problem; the least-squares
updates are N(N-1)(N+1)/6 pair updates with N x N Hessians each (vectorised
over the pairs of a stage).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache

import numpy as np

from dualopt._generated import dual_horizon as _gen

__all__ = ["COSTS", "KINDS", "HorizonData", "casadi_cost", "derivatives", "propagate_P", "recursion", "value"]

KINDS = ("projection", "ls")
#: Stage index: "dual" (3.14) at every stage, or "expected" (tracking error in expectation, cautious term added).
COSTS = ("dual", "expected")


@dataclass
class HorizonData:
    """One batch of horizon problems (R runs), everything but the plan.

    Attributes
    ----------
    theta : (R, p) array
        theta_hat(k-1) (b1 possibly replaced by the A3 guard), layout [a, b].
    z : (R, p-1) array
        z(k-1) = [y(k-1)..y(k-n), u(k-2)..u(k-m)].
    y_ref : (R, N) array
        y*(k), ..., y*(k+N-1).
    alpha, lam : (R,) arrays
    P : (R, p, p) array or None
        P(k-1) for least squares (5.11); None: projection term (3.16).
    n, m : int
    cost : {"dual", "expected"}
    """

    theta: np.ndarray
    z: np.ndarray
    y_ref: np.ndarray
    alpha: np.ndarray
    lam: np.ndarray
    P: np.ndarray | None
    n: int
    m: int
    cost: str = "dual"
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self):
        self.theta = np.asarray(self.theta, float)
        R = self.theta.shape[0]
        self.z = np.asarray(self.z, float)
        self.y_ref = np.atleast_2d(np.asarray(self.y_ref, float))
        self.y_ref = np.broadcast_to(self.y_ref, (R, self.y_ref.shape[-1]))
        self.alpha = np.broadcast_to(np.asarray(self.alpha, float), (R,))
        self.lam = np.broadcast_to(np.asarray(self.lam, float), (R,))
        if self.P is not None:
            self.P = np.asarray(self.P, float)

    @property
    def R(self) -> int:
        return self.theta.shape[0]

    @property
    def N(self) -> int:
        return self.y_ref.shape[1]

    @property
    def kind(self) -> str:
        return "projection" if self.P is None else "ls"

    def rows(self, idx) -> HorizonData:
        """The problems of the rows ``idx`` (an index array; repeats allowed)."""
        out = HorizonData(self.theta[idx], self.z[idx], self.y_ref[idx], self.alpha[idx], self.lam[idx],
                          None if self.P is None else self.P[idx], self.n, self.m, self.cost)
        out._cache.update({k: v[idx] for k, v in self._cache.items()})  # U-independent jet parts
        return out


# ----------------------------------------------------------------------------- the recursion
def recursion(ops, theta, z, U, y_ref, alpha, lam, P, n: int, m: int, cost: str = "dual"):
    """V_N of section 8.2 on the back end ``ops`` (the one assembly of the stage functions).

    ``theta``, ``z``, ``U``, ``y_ref`` are sequences of the back end's scalars
    (p, p-1, N, N entries); ``P`` is the back end's matrix or None (projection).
    """
    N = len(U)
    ys = list(z[:n])  # y(k-2+j), ..., newest first
    us = list(z[n:])  # u(k-3+j), ...
    hs, yhs = [], []
    for j in range(N):
        h = ys + [U[j]] + us  # h(k-2+j): the planned input inserted at position n
        yh = ops.dot(h, theta)  # (3.11) with theta_hat(k-1)
        hs.append(h)
        yhs.append(yh)
        ys = [yh] + ys[:-1]
        if m > 1:
            us = [U[j]] + us[:-1]
    S = ops.gram(hs, P)  # S[j, i] = h_j' P(k-1) h_i (P = I: projection, diagonal only)
    if P is not None:
        for l in range(N - 1):  # (2.6') at stage l, seen from every later pair (j >= i > l)
            jj, ii = np.tril_indices(N - l - 1)
            ops.update(S, l, jj + l + 1, ii + l + 1)
    V = 0
    for j in range(N):
        V = V + ops.stage(yhs[j], U[j], ops.diag(S, j), y_ref[j], alpha, lam, cost)  # (3.14) at stage j
    return V


def _stage_funcs(cost: str):
    if cost == "dual":
        return _gen.stage, _gen.stage_grad, _gen.stage_hess
    return _gen.stage_expected, _gen.stage_expected_grad, _gen.stage_expected_hess


# ----------------------------------------------------------------------------- numpy values
class ValueOps:
    """numpy back end: scalars are ``(R,)`` arrays; V_N only."""

    @staticmethod
    def dot(h, theta):
        out = h[0] * theta[0]
        for a, b in zip(h[1:], theta[1:]):
            out = out + a * b
        return out

    @staticmethod
    def gram(hs, P):
        H = np.stack([np.stack(h, axis=-1) for h in hs], axis=1)  # (R, N, p)
        if P is None:
            return {"diag": np.einsum("rjp,rjp->rj", H, H)}
        return {"S": np.einsum("rjp,rpq,riq->rji", H, P, H)}

    @staticmethod
    def update(S, l, jj, ii):
        G = S["S"]
        G[:, jj, ii] = _gen.pair_update(G[:, jj, ii], G[:, jj, l], G[:, ii, l], G[:, l, l][:, None])  # (2.6')

    @staticmethod
    def diag(S, j):
        return S["diag"][:, j] if "diag" in S else S["S"][:, j, j]

    @staticmethod
    def stage(yh, u, s, y_ref, alpha, lam, cost):
        return _stage_funcs(cost)[0](yh, u, s, y_ref, alpha, lam)


def _columns(a):
    a = np.asarray(a, float)
    return [a[:, i] for i in range(a.shape[1])]


def value(data: HorizonData, U: np.ndarray) -> np.ndarray:
    """V_N(U) for R plans ``U (R, N)``."""
    U = np.asarray(U, float)
    return recursion(ValueOps, _columns(data.theta), _columns(data.z), _columns(U), _columns(data.y_ref),
                     data.alpha, data.lam, data.P, data.n, data.m, data.cost)


# ----------------------------------------------------------------------------- jets
class Jet:
    """Second-order jet in the plan U: value ``v`` (B), gradient ``g`` (B + (N,)), Hessian ``H`` (B + (N, N)).

    ``H is None`` means a zero Hessian (affine in U: the regressor entries).
    """

    __slots__ = ("H", "g", "v")
    __array_ufunc__ = None  # ndarray + Jet defers to Jet.__radd__ (no object arrays)

    def __init__(self, v, g, H=None):
        self.v, self.g, self.H = v, g, H

    def __add__(self, o):
        if isinstance(o, Jet):
            H = self.H if o.H is None else (o.H if self.H is None else self.H + o.H)
            return Jet(self.v + o.v, self.g + o.g, H)
        return Jet(self.v + o, self.g, self.H)

    __radd__ = __add__

    def __mul__(self, c):  # by a constant (array broadcasting over B)
        assert not isinstance(c, Jet), "jet x jet products go through a generated function"
        c = np.asarray(c)
        return Jet(self.v * c, self.g * c[..., None], None if self.H is None else self.H * c[..., None, None])

    __rmul__ = __mul__


def _chain(f, grads, hess, args: list, N: int):
    """Jet of f(args) from the generated value, gradient and Hessian (upper triangle by rows).

    ``args`` are jets or constant arrays; only the jets' entries enter the chain rule.
    Entries of the generated derivatives that are exactly 0 (or 1) are skipped (not multiplied).
    """
    idx = [a for a, x in enumerate(args) if isinstance(x, Jet)]
    B = np.shape(f)
    g = np.zeros(B + (N,))
    H = None
    for a in idx:
        c = np.broadcast_to(grads[a], B)
        if not np.any(c):
            continue
        one = bool(np.all(c == 1.0))
        g = g + (args[a].g if one else c[..., None] * args[a].g)
        if args[a].H is not None:
            t = args[a].H if one else c[..., None, None] * args[a].H
            H = t if H is None else H + t
    k = len(args)
    pos = {}
    for a in range(k):
        for b in range(a, k):
            pos[a, b] = len(pos)
    C = np.zeros(B + (len(idx), len(idx)))
    nonzero = False
    for ia, a in enumerate(idx):
        for ib, b in enumerate(idx[ia:], start=ia):
            e = hess[pos[a, b]]
            if np.any(e):
                C[..., ia, ib] = e
                C[..., ib, ia] = e
                nonzero = True
    if nonzero:
        Gs = np.stack([np.broadcast_to(args[a].g, B + (N,)) for a in idx], axis=-2)  # B + (k, N)
        t = np.swapaxes(Gs, -1, -2) @ (C @ Gs)  # sum_ab f_ab g_a g_b'
        H = t if H is None else H + t
    if H is None:
        H = np.zeros(B + (N, N))
    return Jet(np.asarray(f, float), g, np.broadcast_to(H, B + (N, N)))


class JetOps:
    """Jet back end for one batch: the plan entries are unit jets, the rest constants.

    Caches the (U-independent) Jacobians of the regressors' Gram entries.
    """

    def __init__(self, data: HorizonData):
        self.data = data
        self.N = data.N

    def dot(self, h, theta):
        out = 0
        for a, b in zip(h, theta):
            out = out + a * b
        return out

    def _stack(self, hs):
        R, N = self.data.R, self.N
        p = len(hs[0])
        Hv = np.empty((R, N, p))
        Hg = np.zeros((R, N, p, N))
        for j, h in enumerate(hs):
            for a, x in enumerate(h):
                if isinstance(x, Jet):
                    Hv[:, j, a] = x.v
                    Hg[:, j, a] = x.g
                else:
                    Hv[:, j, a] = x
        return Hv, Hg

    def gram(self, hs, P):
        Hv, Hg = self._stack(hs)  # h_j = Hv_j, dh_j/dU = Hg_j (affine in U)
        c = self.data._cache
        if P is None:
            v = np.einsum("rjp,rjp->rj", Hv, Hv)
            g = 2 * np.einsum("rjpa,rjp->rja", Hg, Hv)
            if "proj_H" not in c:
                c["proj_H"] = 2 * np.einsum("rjpa,rjpb->rjab", Hg, Hg)
            return {"diag": (v, g, c["proj_H"])}
        PH = np.einsum("rpq,riq->rip", P, Hv)  # P h_i
        v = np.einsum("rjp,rip->rji", Hv, PH)
        A = np.einsum("rjpa,rip->rjia", Hg, PH)  # dh_j' P h_i
        g = A + np.swapaxes(A, 1, 2)
        if "ls_H" not in c:
            B = np.einsum("rjpa,rpq,riqb->rjiab", Hg, P, Hg)
            c["ls_H"] = B + np.swapaxes(np.swapaxes(B, 1, 2), 3, 4)
        return {"S": [v, g, c["ls_H"].copy()]}

    def update(self, S, l, jj, ii):
        v, g, H = S["S"]
        args = [Jet(v[:, jj, ii], g[:, jj, ii], H[:, jj, ii]), Jet(v[:, jj, l], g[:, jj, l], H[:, jj, l]),
                Jet(v[:, ii, l], g[:, ii, l], H[:, ii, l]),
                Jet(v[:, l, l][:, None], g[:, l, l][:, None], H[:, l, l][:, None])]
        vals = [a.v for a in args]
        out = _chain(_gen.pair_update(*vals), _gen.pair_update_grad(*vals), _gen.pair_update_hess(*vals),
                     args, self.N)  # (2.6')
        v[:, jj, ii], g[:, jj, ii], H[:, jj, ii] = out.v, out.g, out.H

    def diag(self, S, j):
        if "diag" in S:
            v, g, H = S["diag"]
            return Jet(v[:, j], g[:, j], H[:, j])
        v, g, H = S["S"]
        return Jet(v[:, j, j], g[:, j, j], H[:, j, j])

    def stage(self, yh, u, s, y_ref, alpha, lam, cost):
        f, fg, fh = _stage_funcs(cost)
        vals = [yh.v, u.v, s.v, y_ref, alpha, lam]
        return _chain(f(*vals), fg(*vals), fh(*vals), [yh, u, s], self.N)


def derivatives(data: HorizonData, U: np.ndarray):
    """``(V, grad, Hess)`` of V_N at plans ``U (R, N)``: ``(R,)``, ``(R, N)``, ``(R, N, N)``."""
    U = np.asarray(U, float)
    R, N = U.shape
    eye = np.eye(N)
    Uj = [Jet(U[:, j], np.broadcast_to(eye[j], (R, N))) for j in range(N)]
    J = recursion(JetOps(data), _columns(data.theta), _columns(data.z), Uj, _columns(data.y_ref),
                  data.alpha, data.lam, data.P, data.n, data.m, data.cost)
    H = J.H
    return J.v, J.g, 0.5 * (H + np.swapaxes(H, 1, 2))


# ----------------------------------------------------------------------------- P propagation
def propagate_P(P: np.ndarray, h: np.ndarray) -> np.ndarray:
    """P(+) = P - P h h'P/(1 + h'P h) (2.6') for a batch, entry by entry through ``pair_update``."""
    q = np.einsum("rij,rj->ri", P, h)
    s = np.einsum("ri,ri->r", h, q)
    return _gen.pair_update(P, q[:, :, None], q[:, None, :], s[:, None, None])  # (2.6')


# ----------------------------------------------------------------------------- casadi
@cache
def _sx_stage(cost: str):
    """The stage and pair functions lambdified from the sympy statement (for casadi SX)."""
    from dualopt.extras import require

    sympy = require("sympy", "derive", "the IPOPT model of dual-horizon (built from derive.horizon)")

    from derive import horizon as dh

    ell = dh.stage_cost() if cost == "dual" else dh.stage_cost_expected()
    return (sympy.lambdify(dh.STAGE_ARGS, ell, modules="math"),
            sympy.lambdify(dh.PAIR_ARGS, dh.pair_update(), modules="math"))


class CasadiOps:
    """casadi SX back end (the IPOPT model): the same recursion on SX scalars."""

    def __init__(self, cost: str):
        self.stage_f, self.pair_f = _sx_stage(cost)

    @staticmethod
    def dot(h, theta):
        out = 0
        for a, b in zip(h, theta):
            out = out + a * b
        return out

    @staticmethod
    def gram(hs, P):
        import casadi as ca  # CasadiOps is only built by casadi_cost, after require("casadi")

        N = len(hs)
        Hm = [ca.vertcat(*h) for h in hs]
        if P is None:
            return {"diag": [ca.dot(Hm[j], Hm[j]) for j in range(N)]}
        PH = [ca.mtimes(P, Hm[i]) for i in range(N)]
        return {"S": {(j, i): ca.dot(Hm[j], PH[i]) for j in range(N) for i in range(j + 1)}}

    def update(self, S, l, jj, ii):
        G = S["S"]
        for j, i in zip(jj.tolist(), ii.tolist()):
            G[j, i] = self.pair_f(G[j, i], G[j, l], G[i, l], G[l, l])  # (2.6')

    @staticmethod
    def diag(S, j):
        return S["diag"][j] if "diag" in S else S["S"][j, j]

    def stage(self, yh, u, s, y_ref, alpha, lam, cost):
        return self.stage_f(yh, u, s, y_ref, alpha, lam)


def casadi_cost(N: int, kind: str, n: int, m: int, cost: str = "dual"):
    """``(V, U, par)``: casadi SX of V_N with the plan ``U`` (N) and parameter vector ``par``.

    ``par`` = ``theta (p), z (p-1), y_ref (N), alpha, lam`` and, for ``kind="ls"``,
    ``vec(P) (p*p, column-major)``.
    """
    from dualopt.extras import require

    ca = require("casadi", "horizon", "the IPOPT model of dual-horizon")
    p = n + m
    U = ca.SX.sym("U", N)
    theta = ca.SX.sym("theta", p)
    z = ca.SX.sym("z", p - 1)
    yref = ca.SX.sym("y_ref", N)
    alpha = ca.SX.sym("alpha")
    lam = ca.SX.sym("lam")
    pars = [theta, z, yref, alpha, lam]
    P = None
    if kind == "ls":
        Pv = ca.SX.sym("P", p * p)
        P = ca.reshape(Pv, p, p)
        pars.append(Pv)
    V = recursion(CasadiOps(cost), [theta[i] for i in range(p)], [z[i] for i in range(p - 1)],
                  [U[j] for j in range(N)], [yref[j] for j in range(N)], alpha, lam, P, n, m, cost)
    return V, U, ca.vertcat(*pars)
