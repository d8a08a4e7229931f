r"""The N-step dual cost V_N of ``dual-horizon`` (section 8.2): the problem data and its three uses.

The cost is stated in :mod:`derive.horizon` as stage functions (the stage
index (3.14) in terms of (y_hat, u, h'Ph), and the least-squares update
(2.6') on Gram entries); ``derive`` emits them with their exact gradients
and Hessians (``dualopt/_generated/dual_horizon.py``).
:func:`dualopt.horizon_kernel.plan_terms` is the only place that assembles
them over the horizon:

1. the predicted regressors h_j = h(k-1+j) (the planned input u_j inserted,
   predicted outputs y_hat_j = h_j' theta_hat (3.11) shifted in);
2. the Gram matrix g_ji = h_j' P(k-1) h_i of the predicted regressors, and
   for least squares the update (2.6') of every later pair at every stage
   (``pair_update``), so that s_j = h_j' P_j h_j after j updates; for the
   projection term s_j = h_j' h_j (3.16);
3. V_N = sum_j stage(y_hat_j, u_j, s_j; y*_j, alpha, lam).

This module runs it on numpy batches (:func:`value`, :func:`derivatives`:
V_N, its gradient ``(R, N)`` and Hessian ``(R, N, N)`` in the plan U) and on
casadi SX for the IPOPT model (:func:`casadi_cost`); the compiled Newton
solver runs it compiled (:mod:`dualopt.horizon_kernel`).
"""

from __future__ import annotations

import types
from dataclasses import dataclass
from functools import cache

import numpy as np

from dualopt import horizon_kernel as _kernel
from dualopt._generated import dual_horizon as _gen

__all__ = ["COSTS", "KINDS", "HorizonData", "casadi_cost", "derivatives", "propagate_P", "value"]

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
        """Convert the fields to float arrays; broadcast ``y_ref`` to ``(R, N)`` and ``alpha``, ``lam`` to ``(R,)``."""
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
        """The problems of some runs.

        Parameters
        ----------
        idx : int array
            Run indices (repeats allowed).

        Returns
        -------
        HorizonData
            The same problems restricted to ``idx``, in that order.
        """
        return HorizonData(self.theta[idx], self.z[idx], self.y_ref[idx], self.alpha[idx], self.lam[idx],
                           None if self.P is None else self.P[idx], self.n, self.m, self.cost)


# ----------------------------------------------------------------------------- numpy values and derivatives
def _batched(data: HorizonData, U, order: int) -> tuple:
    """The arguments of :func:`dualopt.horizon_kernel.plan_terms` with the run axis last."""
    R, p = data.theta.shape
    P = np.zeros((p, p, R)) if data.P is None else np.moveaxis(data.P, 0, -1)
    return (data.theta.T, data.z.T, np.asarray(U, float).T, data.y_ref.T, np.asarray(data.alpha, float),
            np.asarray(data.lam, float), P, data.P is not None, data.cost == "expected", data.n, data.m, order)


def value(data: HorizonData, U: np.ndarray) -> np.ndarray:
    """V_N(U) of section 8.2 on a numpy batch.

    Parameters
    ----------
    data : HorizonData
        The R problems.
    U : (R, N) array
        One plan per run.

    Returns
    -------
    (R,) array
        V_N of each run's plan (:func:`dualopt.horizon_kernel.plan_terms`, order 0).
    """
    return _kernel.plan_terms(*_batched(data, U, 0))[0]


def derivatives(data: HorizonData, U: np.ndarray):
    """V_N with its exact gradient and Hessian in the plan, on a numpy batch.

    Parameters
    ----------
    data : HorizonData
        The R problems.
    U : (R, N) array
        One plan per run.

    Returns
    -------
    V : (R,) array
        V_N(U).
    grad : (R, N) array
        dV_N/dU.
    hess : (R, N, N) array
        d2V_N/dU2 (symmetric).
    """
    V, g, H = _kernel.plan_terms(*_batched(data, U, 2))
    return V, g.T, np.moveaxis(H, -1, 0)


# ----------------------------------------------------------------------------- P propagation
def propagate_P(P: np.ndarray, h: np.ndarray) -> np.ndarray:
    """The least-squares update (2.6') of P along a regressor, for a batch.

    Parameters
    ----------
    P : (R, p, p) array
        P before the update.
    h : (R, p) array
        The regressor of the stage.

    Returns
    -------
    (R, p, p) array
        P - P h h'P / (1 + h'P h), entry by entry through the generated ``pair_update``.
    """
    q = np.einsum("rij,rj->ri", P, h)
    s = np.einsum("ri,ri->r", h, q)
    return _gen.pair_update(P, q[:, :, None], q[:, None, :], s[:, None, None])  # (2.6')


# ----------------------------------------------------------------------------- casadi
@cache
def _casadi_plan_terms(cost: str):
    """:func:`dualopt.horizon_kernel.plan_terms` for casadi SX entries (object arrays).

    The stage and pair functions are lambdified from the sympy statement of
    :mod:`derive.horizon` (the generated numpy functions take floats only).
    """
    from dualopt.extras import require

    sympy = require("sympy", "horizon", "the IPOPT model of dual-horizon (built from derive.horizon)")

    from derive import horizon as dh

    def lam(args, expr):
        """``expr`` as a plain Python function of ``args`` (math module: works on casadi SX)."""
        return sympy.lambdify(args, expr, modules="math")

    forms = {"zeros": lambda shape, like: np.zeros(shape, dtype=object), "fill": lambda like, v: v,
             "stage_dual": lam(dh.STAGE_ARGS, dh.stage_cost()),
             "stage_expected": lam(dh.STAGE_ARGS, dh.stage_cost_expected()),
             "pair_update": lam(dh.PAIR_ARGS, dh.pair_update())}
    fn = _kernel.plan_terms
    return types.FunctionType(fn.__code__, {**fn.__globals__, **forms}, fn.__name__)


def casadi_cost(N: int, kind: str, n: int, m: int, cost: str = "dual"):
    """V_N as a casadi SX expression for the IPOPT model.

    Parameters
    ----------
    N : int
        Horizon.
    kind : {"projection", "ls"}
        Identification term (:data:`KINDS`).
    n, m : int
        Plant orders.
    cost : {"dual", "expected"}
        Stage index (:data:`COSTS`).

    Returns
    -------
    V : casadi.SX
        V_N: :func:`dualopt.horizon_kernel.plan_terms` run on SX entries.
    U : casadi.SX
        The plan (N symbols).
    par : casadi.SX
        The parameter vector ``theta (p), z (p-1), y_ref (N), alpha, lam`` and, for
        ``kind="ls"``, ``vec(P) (p*p, column-major)``.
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
    P = np.zeros((p, p), dtype=object)
    if kind == "ls":
        Pv = ca.SX.sym("P", p * p)
        pars.append(Pv)
        for a in range(p):
            for b in range(p):
                P[a, b] = Pv[a + p * b]  # column-major
    def entries(x, k):
        """The first ``k`` entries of the SX vector ``x`` as an object array (the kernel indexes entries)."""
        out = np.empty(k, dtype=object)
        for i in range(k):
            out[i] = x[i]
        return out

    V = _casadi_plan_terms(cost)(entries(theta, p), entries(z, p - 1), entries(U, N), entries(yref, N), alpha, lam,
                                 P, kind == "ls", cost == "expected", n, m, 0)[0]
    return V, U, ca.vertcat(*pars)
