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
* :class:`AdjointOps`: V_N, its gradient ``(R, N)`` and Hessian ``(R, N, N)``
  in the plan U: first-order forward jets, then one second-order adjoint
  sweep (forward-over-reverse) over the recorded pair updates; every
  generated stage function enters through its generated gradient and
  Hessian;
* :class:`CasadiOps`: casadi SX for the IPOPT model, the stage functions
  lambdified from the same sympy expressions.

Cost: the regressors are affine in U, so y_hat_j and u_j contribute their
(generated) stage Hessians directly; the identification term needs the
Hessian of sum_j w_j s_j, one reverse sweep with arrays (R, pairs, N) over
the N(N-1)(N+1)/6 pair updates of least squares.
"""

from __future__ import annotations

from dataclasses import dataclass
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
        """Number of runs."""
        return self.theta.shape[0]

    @property
    def N(self) -> int:
        """Horizon length (steps planned)."""
        return self.y_ref.shape[1]

    @property
    def kind(self) -> str:
        """``"projection"`` (no P) or ``"ls"`` (least squares, with P)."""
        return "projection" if self.P is None else "ls"

    def rows(self, idx) -> HorizonData:
        """The problems of the rows ``idx`` (an index array; repeats allowed)."""
        return HorizonData(self.theta[idx], self.z[idx], self.y_ref[idx], self.alpha[idx], self.lam[idx],
                           None if self.P is None else self.P[idx], self.n, self.m, self.cost)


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
    """First-order jet in the plan U: value ``v`` (B) and gradient ``g`` (B + (N,)).

    Only sums and products with constants: everything nonlinear goes through a generated
    function and its generated gradient (:class:`AdjointOps`).
    """

    __slots__ = ("g", "v")
    __array_ufunc__ = None  # ndarray + Jet defers to Jet.__radd__ (no object arrays)

    def __init__(self, v, g):
        self.v, self.g = v, g

    def __add__(self, o):
        if isinstance(o, Jet):
            return Jet(self.v + o.v, self.g + o.g)
        return Jet(self.v + o, self.g)

    __radd__ = __add__

    def __mul__(self, c):  # by a constant (array broadcasting over B)
        assert not isinstance(c, Jet), "jet x jet products go through a generated function"
        c = np.asarray(c)
        return Jet(self.v * c, self.g * c[..., None])

    __rmul__ = __mul__


class _Slot(Jet):
    """A first-order jet read from the Gram slot (j, j): s_j of stage j."""

    __slots__ = ("slot",)

    def __init__(self, v, g, slot):
        super().__init__(v, g)
        self.slot = slot


def _upper_pairs(k: int):
    return [(a, b) for a in range(k) for b in range(a, k)]


class AdjointOps:
    """Forward first-order jets plus a second-order adjoint sweep: V_N, gradient and Hessian.

    The forward pass (:func:`recursion` on first-order jets, ``H`` never formed per entry)
    gives V_N and its gradient and records every generated function applied. Because y_hat_j
    and u_j are affine in U, the Hessian is

    .. math::

        \nabla^2 V_N = \\sum_j J_j^T \\ell''_j J_j + \nabla^2 \\Big(\\sum_j w_j s_j\\Big)\\Big|_{w_j = \\ell_{s,j}}

    with J_j the gradients of (y_hat_j, u_j, s_j) and l'' the generated stage Hessian; the
    last term is one reverse sweep over the recorded pair updates (2.6') carrying the
    adjoints and their tangents in all N directions (forward-over-reverse), each pair update
    entering through its generated gradient and Hessian. Arrays are (R, pairs, N), never
    (R, pairs, N, N).
    """

    def __init__(self, data: HorizonData):
        self.data = data
        self.N = data.N
        self.tape: list = []
        self.H = np.zeros((data.R, data.N, data.N))
        self.w = np.zeros((data.R, data.N))  # w_j = d ell_j / d s_j

    @staticmethod
    def dot(h, theta):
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
        self.Hv, self.Hg, self.P = Hv, Hg, P
        if P is None:
            return {"diag": (np.einsum("rjp,rjp->rj", Hv, Hv), 2 * np.einsum("rjpa,rjp->rja", Hg, Hv))}
        PH = np.einsum("rpq,riq->rip", P, Hv)  # P h_i
        A = np.einsum("rjpa,rip->rjia", Hg, PH, optimize=True)  # dh_j' P h_i
        self.g0 = A + np.swapaxes(A, 1, 2)
        return {"S": [np.einsum("rjp,rip->rji", Hv, PH, optimize=True), self.g0.copy()]}

    def update(self, S, l, jj, ii):
        v, g = S["S"]
        vals = [v[:, jj, ii], v[:, jj, l], v[:, ii, l], np.broadcast_to(v[:, l, l][:, None], (v.shape[0], jj.size))]
        grads = [g[:, jj, ii], g[:, jj, l], g[:, ii, l], np.broadcast_to(g[:, l, l][:, None], g[:, jj, l].shape)]
        fg = [np.broadcast_to(x, vals[0].shape) for x in _gen.pair_update_grad(*vals)]
        self.tape.append((l, jj, ii, vals, grads, fg))
        out_g = sum(c[..., None] * x for c, x in zip(fg, grads))
        v[:, jj, ii] = _gen.pair_update(*vals)  # (2.6')
        g[:, jj, ii] = out_g

    def diag(self, S, j):
        if "diag" in S:
            v, g = S["diag"]
            return _Slot(v[:, j], g[:, j], j)
        v, g = S["S"]
        return _Slot(v[:, j, j], g[:, j, j], j)

    def stage(self, yh, u, s, y_ref, alpha, lam, cost):
        f, fg, fh = _stage_funcs(cost)
        vals = [yh.v, u.v, s.v, y_ref, alpha, lam]
        R = self.data.R
        c = [np.broadcast_to(x, (R,)) for x in fg(*vals)]
        e = fh(*vals)
        J = [yh.g, u.g, s.g]
        for t, (a, b) in enumerate(_upper_pairs(3)):  # J' l'' J
            if np.any(e[t]):
                term = np.asarray(e[t])[..., None, None] * (J[a][:, :, None] * J[b][:, None, :])
                self.H += term if a == b else term + np.swapaxes(term, 1, 2)
        self.w[:, s.slot] = c[2]
        return Jet(np.asarray(f(*vals), float), sum(ci[:, None] * Ji for ci, Ji in zip(c, J)))

    def hessian(self) -> np.ndarray:
        """The sum of the stage part and the second-order adjoint sweep (see the class docstring)."""
        R, N = self.data.R, self.N
        Hg, P = self.Hg, self.P
        H = self.H
        if P is None:  # s_j = h_j'h_j: Hessian 2 G_j'G_j
            G = Hg.reshape(R, -1, N)
            return H + 2 * np.swapaxes(G, 1, 2) @ (np.repeat(self.w, Hg.shape[2], axis=1)[:, :, None] * G)
        bar = np.zeros((R, N, N))  # adjoints of the Gram slots
        dbar = np.zeros((R, N, N, N))  # their tangents (all N directions)
        bar[:, np.arange(N), np.arange(N)] = self.w
        for l, jj, ii, vals, grads, fg in reversed(self.tape):
            fh = _gen.pair_update_hess(*vals)
            ybar, dybar = bar[:, jj, ii].copy(), dbar[:, jj, ii].copy()
            pos = {ab: t for t, ab in enumerate(_upper_pairs(4))}
            contrib_bar, contrib_dbar = [], []
            for k in range(4):
                cb = ybar * fg[k]
                cd = dybar * fg[k][..., None]
                for mth in range(4):
                    hk = fh[pos[min(k, mth), max(k, mth)]]
                    if np.any(hk):
                        cd = cd + (ybar * hk)[..., None] * grads[mth]
                contrib_bar.append(cb)
                contrib_dbar.append(cd)
            # x slot: overwritten (its old value's only use is as x); the others accumulate
            bar[:, jj, ii], dbar[:, jj, ii] = contrib_bar[0], contrib_dbar[0]
            K = jj.size
            onehot_j = np.zeros((K, N))
            onehot_j[np.arange(K), jj] = 1.0
            onehot_i = np.zeros((K, N))
            onehot_i[np.arange(K), ii] = 1.0
            bar[:, :, l] += contrib_bar[1] @ onehot_j + contrib_bar[2] @ onehot_i
            dbar[:, :, l] += (np.swapaxes(np.swapaxes(contrib_dbar[1], 1, 2) @ onehot_j, 1, 2)
                              + np.swapaxes(np.swapaxes(contrib_dbar[2], 1, 2) @ onehot_i, 1, 2))
            bar[:, l, l] += contrib_bar[3].sum(axis=1)
            dbar[:, l, l] += contrib_dbar[3].sum(axis=1)
        low = np.tril(np.ones((N, N)))
        bar = bar * low
        dbar = dbar * low[:, :, None]
        # sum_e [grad K0_e (x) dbar_e + bar_e Hess K0_e], Hess K0_ji = G_j'P G_i + G_i'P G_j
        T = np.einsum("rjia,rjib->rab", self.g0, dbar, optimize=True)
        PG = np.einsum("rpq,riqb->ripb", P, Hg, optimize=True)
        W = np.einsum("rji,ripb->rjpb", bar, PG, optimize=True)
        B = np.swapaxes(Hg.reshape(R, -1, N), 1, 2) @ W.reshape(R, -1, N)
        return H + T + B + np.swapaxes(B, 1, 2)  # T is symmetric up to round-off (symmetrised by the caller)


def derivatives(data: HorizonData, U: np.ndarray):
    """``(V, grad, Hess)`` of V_N at plans ``U (R, N)``: ``(R,)``, ``(R, N)``, ``(R, N, N)``."""
    U = np.asarray(U, float)
    R, N = U.shape
    eye = np.eye(N)
    Uj = [Jet(U[:, j], np.broadcast_to(eye[j], (R, N))) for j in range(N)]
    ops = AdjointOps(data)
    J = recursion(ops, _columns(data.theta), _columns(data.z), Uj, _columns(data.y_ref),
                  data.alpha, data.lam, data.P, data.n, data.m, data.cost)
    H = ops.hessian()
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
