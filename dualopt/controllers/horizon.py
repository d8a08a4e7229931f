r"""Receding-horizon (multistep) dual control, ``dual-horizon`` (thesis section 8.2).

Section 8.2 proposes extending the combined performance index (3.14) "from one
step to multistep". At time k-1 the controller minimises, over the input plan
:math:`U = (u(k-1), \dots, u(k+N-2))`,

.. math::

    V_N(U) = \sum_{j=1}^{N} \Big\{ [\hat y(k-1+j) - y^*(k-1+j)]^2
             + \alpha\, u(k-2+j)^2 + \lambda\, V_1(k-1+j) \Big\}

with the identification term of the estimator in the loop,

.. math::

    V_1(k-1+j) = \frac{1}{1 + h^T(k-2+j) h(k-2+j)}  \quad \text{(projection, (3.16))}

    V_1(k-1+j) = \frac{1}{1 + h^T(k-2+j) P(k-2+j) h(k-2+j)}  \quad \text{(least squares, (3.32), (5.11))}

where the outputs are predicted with the current estimate,
:math:`\hat y(k-1+j) = h^T(k-2+j)\hat\theta(k-1)` (3.11), the predicted
regressors :math:`h(k-2+j)` contain the predicted outputs and the planned
inputs, and for least squares P is propagated through the predicted
regressors with the update of (2.6') (minus sign, forgetting 1):

.. math::

    P(k-1+j) = P(k-2+j) - \frac{P h h^T P}{1 + h^T P h}\Big|_{h = h(k-2+j)}

(the P update does not depend on y, so the identification term is well
defined over the horizon). Only the first input u(k-1) is applied; the plan
is re-optimised at the next step (receding horizon). With N = 1 this is
exactly the one-step cost (3.14)/(4.4) resp. (5.11), so ``dual-horizon`` with
``horizon=1`` reproduces ``dual-projection`` / ``dual-ls``.

Solver
------
The NLP is built once per (N, estimator kind, n, m, tolerances) with casadi
(SX expressions, the estimate, regressor, references, weights and P as
*parameters*) and solved by IPOPT (``nlpsol``, exact Hessian, silent).
IPOPT is a local method and V_N is not convex (the identification term is
not), so each step is solved from several starts and the plan with the
lowest V_N wins:

``"warm"``
    the previous plan shifted by one step (last entry repeated);
``"one-step"``
    the one-step dual law applied recursively along the prediction: u(k-2+j)
    is the *global* minimiser of the one-step cost at the predicted state
    (real roots of the generated quintic (3.22) / (5.13), see
    :func:`dualopt.solver.global_minimise`);
``"zero"``
    the zero plan.

The start points and the recursive one-step plan (computed every step, even
when it is not an IPOPT start) are candidates too, so the chosen plan is never
worse than the recursive one-step plan (by construction, not by luck); the
recorded ``improvement`` says by how much IPOPT improved on it. For
N = 1 the ``"one-step"`` start *is* the global minimiser of (3.14), and IPOPT
stops there at once: this is what makes the N = 1 identity hold globally.

IPOPT is scalar: the controller loops over the runs of a batch in Python
(the documented exception to the batch-native hot path; everything else is
batched). Per step and run it records the IPOPT return status, iterations,
wall time and the costs in ``info``; a step where no start converged is an
``ipopt-not-converged`` event and applies the best start point (the
*fallback*, normally the recursive one-step plan, whose first input is the
one-step dual law's u). A run never crashes on a solver failure.

Reference preview
-----------------
:class:`~dualopt.controllers.base.StepContext` carries y*(k) only. By default
the reference is held over the horizon, :math:`y^*(k-1+j) = y^*(k)`
(``preview=None``: the controller knows no more than the one-step law). With
``preview=<reference spec>`` (e.g. ``"square-wave"``, the same spec as the
run's ``reference``) the controller reads y*(k+1), ..., y*(k+N-1) from it;
y*(k) is always taken from the context.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from dualopt import solver as _solver
from dualopt._generated import closed_forms as _cf
from dualopt._generated import dual_ls as _gen_ls
from dualopt._generated import dual_projection as _gen_proj
from dualopt.controllers.base import (
    ControlOutput,
    Controller,
    StepContext,
    b1_events,
    b1_guard,
)
from dualopt.errors import ConfigError
from dualopt.references import make_reference
from dualopt.registry import register_controller
from dualopt.result import Event
from dualopt.validate import b1_sign_value, positive_number
from dualopt.weights import Weights

__all__ = ["DualHorizon", "HorizonNLP", "get_nlp", "rollout", "horizon_cost", "IPOPT_STATUS", "STARTS"]

#: IPOPT return statuses, in the order of the ``ipopt_status`` codes recorded in ``info``
#: (``-1``: no solve, e.g. a stopped run; the last code collects anything else).
IPOPT_STATUS = (
    "Solve_Succeeded",
    "Solved_To_Acceptable_Level",
    "Maximum_Iterations_Exceeded",
    "Restoration_Failed",
    "Infeasible_Problem_Detected",
    "Search_Direction_Becomes_Too_Small",
    "Error_In_Step_Computation",
    "Invalid_Number_Detected",
    "Maximum_CpuTime_Exceeded",
    "Exception",
    "Other",
)
_OK = {"Solve_Succeeded", "Solved_To_Acceptable_Level"}
STARTS = ("warm", "one-step", "zero")
KINDS = ("projection", "ls")


def _status_code(name: str) -> int:
    return IPOPT_STATUS.index(name) if name in IPOPT_STATUS else len(IPOPT_STATUS) - 1


# ----------------------------------------------------------------------------- prediction
def rollout(theta: np.ndarray, z: np.ndarray, U: np.ndarray, y_ref: np.ndarray, n: int, m: int,
            alpha, lam, P: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    r"""N-step prediction and cost V_N of a plan, batched (numpy reference of the NLP).

    Parameters
    ----------
    theta : (R, p) array
        theta_hat(k-1) (b1 possibly replaced by the A3 guard), layout [a, b].
    z : (R, p-1) array
        z(k-1) = [y(k-1)..y(k-n), u(k-2)..u(k-m)].
    U : (R, N) array
        Plan u(k-1), ..., u(k+N-2).
    y_ref : (R, N) array
        y*(k), ..., y*(k+N-1).
    alpha, lam : (R,) arrays or floats
    P : (R, p, p) array or None
        P(k-1) for the least-squares term (3.32); None: projection term (3.16).

    Returns
    -------
    V : (R,) array
        V_N(U) of the module docstring.
    y_hat : (R, N) array
        Predicted outputs y_hat(k), ..., y_hat(k+N-1) (3.11).
    """
    theta = np.asarray(theta, float)
    U = np.atleast_2d(np.asarray(U, float))
    R, N = U.shape
    y_ref = np.broadcast_to(np.asarray(y_ref, float), (R, N))
    alpha = np.broadcast_to(np.asarray(alpha, float), (R,))
    lam = np.broadcast_to(np.asarray(lam, float), (R,))
    ys = np.array(z[:, :n], float)  # y(k-2+j), ..., newest first
    us = np.array(z[:, n:], float)  # u(k-3+j), ...
    Pj = None if P is None else np.array(P, float)
    V = np.zeros(R)
    y_hat = np.zeros((R, N))
    for j in range(N):
        uj = U[:, j]
        h = np.concatenate([ys, uj[:, None], us], axis=1)  # h(k-2+j)
        yh = np.einsum("rp,rp->r", h, theta)  # (3.11)
        if Pj is None:
            V1 = 1.0 / (1.0 + np.einsum("rp,rp->r", h, h))  # (3.16)
        else:
            Ph = np.einsum("rij,rj->ri", Pj, h)
            hPh = np.einsum("ri,ri->r", h, Ph)
            V1 = 1.0 / (1.0 + hPh)  # (3.32)
            Pj = Pj - np.einsum("ri,rj->rij", Ph, Ph) / (1.0 + hPh)[:, None, None]  # (2.6')
        V = V + (yh - y_ref[:, j]) ** 2 + alpha * uj**2 + lam * V1
        y_hat[:, j] = yh
        ys = np.concatenate([yh[:, None], ys[:, :-1]], axis=1)
        if m > 1:
            us = np.concatenate([uj[:, None], us[:, :-1]], axis=1)
    return V, y_hat


def horizon_cost(theta, z, U, y_ref, n, m, alpha, lam, P=None) -> np.ndarray:
    """V_N(U) only (see :func:`rollout`)."""
    return rollout(theta, z, U, y_ref, n, m, alpha, lam, P)[0]


def _one_step_global(b1, free_err, alpha, lam, z, P, n, u_max):
    """Global minimiser of the one-step dual cost (3.14) / (5.11) for a batch.

    Uses the generated quintic (3.22) resp. (5.13) and cost, compared over all
    real roots (:func:`dualopt.solver.global_minimise`).
    """
    if P is None:
        M = 1.0 + np.einsum("rp,rp->r", z, z)  # (3.22)
        args = (b1, free_err, alpha, lam, M)
        mod = _gen_proj
    else:
        others = [i for i in range(P.shape[1]) if i != n]
        P_bb = P[:, n, n]
        Pbc_z = np.einsum("rp,rp->r", P[:, n, others], z)
        zPccz = np.einsum("ri,rij,rj->r", z, P[:, others][:, :, others], z)  # (5.6b)
        args = (b1, free_err, alpha, lam, P_bb, Pbc_z, zPccz)
        mod = _gen_ls
    with np.errstate(all="ignore"):
        q = np.asarray(mod.quintic(*args), float)
    q = np.where(np.isfinite(q), q, 0.0)
    cols = [np.asarray(a, float)[:, None] for a in args]
    u_w = _cf.weighted_one_step(b1, free_err, alpha)  # (3.7): an extra candidate (lam = 0 rows)

    def cost(Uc):
        return mod.cost(Uc, *cols)

    g = _solver.global_minimise(cost, q, u_max=u_max, extra=u_w[:, None])
    u = np.where(np.isfinite(g.u), g.u, np.where(np.isfinite(u_w), u_w, 0.0))
    return u


def one_step_plan(theta, z, y_ref, n, m, alpha, lam, P=None, u_max=None) -> np.ndarray:
    """The one-step dual law applied recursively along the prediction, ``(R, N)``.

    u(k-2+j) is the global minimiser of the one-step cost (3.14) / (5.11) at
    the predicted state z(k-2+j) (and P(k-2+j) for least squares), with
    reference y*(k-1+j); the predicted output is then y_hat = h' theta_hat.
    """
    theta = np.asarray(theta, float)
    R, N = np.shape(y_ref)
    b1 = theta[:, n]
    C = np.delete(theta, n, axis=1)
    zj = np.array(z, float)
    Pj = None if P is None else np.array(P, float)
    alpha = np.broadcast_to(np.asarray(alpha, float), (R,))
    lam = np.broadcast_to(np.asarray(lam, float), (R,))
    U = np.zeros((R, N))
    for j in range(N):
        free_err = np.einsum("rp,rp->r", C, zj) - y_ref[:, j]  # (3.15)
        uj = _one_step_global(b1, free_err, alpha, lam, zj, Pj, n, u_max)
        U[:, j] = uj
        h = np.concatenate([zj[:, :n], uj[:, None], zj[:, n:]], axis=1)
        yh = np.einsum("rp,rp->r", h, theta)
        if Pj is not None:
            Ph = np.einsum("rij,rj->ri", Pj, h)
            Pj = Pj - np.einsum("ri,rj->rij", Ph, Ph) / (1.0 + np.einsum("ri,ri->r", h, Ph))[:, None, None]
        zj = np.concatenate([yh[:, None], zj[:, : n - 1], uj[:, None] if m > 1 else zj[:, :0],
                             zj[:, n: n + m - 2]], axis=1)
    return U


# ----------------------------------------------------------------------------- casadi NLP
class HorizonNLP:
    """The casadi/IPOPT problem for one (N, kind, n, m): built once, reused every step.

    Parameter vector (one column per run), in this order:
    ``theta (p), z (p-1), y_ref (N), alpha, lam`` and, for ``kind="ls"``,
    ``vec(P) (p*p, column-major)``.

    Attributes
    ----------
    solver : casadi.Function
        ``nlpsol`` (IPOPT) with ``x = U`` and ``p`` = the parameter vector.
    cost : casadi.Function
        ``V(U, p)``; ``cost_map(R)`` evaluates it for R columns at once.
    grad, hess : casadi.Function
        dV/dU and d2V/dU2 (casadi's algorithmic derivatives; tested against sympy).
    """

    def __init__(self, N: int, kind: str, n: int, m: int, tol: float = 1e-10, max_iter: int = 100):
        from dualopt.extras import require

        ca = require("casadi", "horizon", "the dual-horizon law")

        self.N, self.kind, self.n, self.m = N, kind, n, m
        p = n + m
        self.p = p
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
        par = ca.vertcat(*pars)
        self.n_par = par.shape[0]
        ys = [z[i] for i in range(n)]
        us = [z[n + i] for i in range(m - 1)]
        V = 0
        for j in range(N):
            h = ca.vertcat(*ys, U[j], *us)  # h(k-2+j)
            yh = ca.dot(h, theta)  # (3.11)
            if P is None:
                V1 = 1 / (1 + ca.dot(h, h))  # (3.16)
            else:
                Ph = ca.mtimes(P, h)
                hPh = ca.dot(h, Ph)
                V1 = 1 / (1 + hPh)  # (3.32)
                P = P - ca.mtimes(Ph, Ph.T) / (1 + hPh)  # (2.6'), P propagated along the prediction
            V = V + (yh - yref[j]) ** 2 + alpha * U[j] ** 2 + lam * V1
            ys = [yh] + ys[:-1]
            if m > 1:
                us = [U[j]] + us[:-1]
        self.cost = ca.Function("dual_horizon_cost", [U, par], [V], ["U", "p"], ["V"])
        g, _ = ca.gradient(V, U), None
        self.grad = ca.Function("dual_horizon_grad", [U, par], [g], ["U", "p"], ["dV"])
        self.hess = ca.Function("dual_horizon_hess", [U, par], [ca.hessian(V, U)[0]], ["U", "p"], ["d2V"])
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": tol,
                "ipopt.max_iter": max_iter, "error_on_fail": False,
                "ipopt.bound_relax_factor": 0.0}  # |u| <= u_max exactly, not relaxed by 1e-8
        self.solver = ca.nlpsol("dual_horizon", "ipopt", {"x": U, "p": par, "f": V}, opts)
        self._maps: dict[int, object] = {}

    def cost_map(self, R: int):
        """``self.cost`` mapped over R columns (cached)."""
        if R not in self._maps:
            self._maps[R] = self.cost.map(R)
        return self._maps[R]

    def params(self, theta, z, y_ref, alpha, lam, P=None) -> np.ndarray:
        """Parameter matrix ``(n_par, R)`` from batched arrays."""
        R = theta.shape[0]
        cols = [theta, z, y_ref, np.reshape(alpha, (R, 1)), np.reshape(lam, (R, 1))]
        if self.kind == "ls":
            cols.append(np.transpose(P, (0, 2, 1)).reshape(R, -1))  # column-major vec(P)
        return np.concatenate(cols, axis=1).T

    def evaluate(self, U: np.ndarray, par: np.ndarray) -> np.ndarray:
        """V_N for R plans ``U (R, N)`` with parameters ``par (n_par, R)``."""
        R = U.shape[0]
        return np.asarray(self.cost_map(R)(U.T, par)).reshape(R)


_NLP_CACHE: dict[tuple, HorizonNLP] = {}


def get_nlp(N: int, kind: str, n: int, m: int, tol: float = 1e-10, max_iter: int = 100) -> HorizonNLP:
    """The cached :class:`HorizonNLP` for (N, kind, n, m, tol, max_iter)."""
    key = (int(N), kind, int(n), int(m), float(tol), int(max_iter))
    if key not in _NLP_CACHE:
        _NLP_CACHE[key] = HorizonNLP(*key)
    return _NLP_CACHE[key]


@dataclass
class HorizonProblem:
    """What ``dual-horizon`` minimised at one step (for cross-checks and debugging).

    ``params`` is the casadi parameter matrix ``(n_par, R)`` of
    :class:`HorizonNLP`; ``U`` the chosen plans ``(R, N)``; ``V`` their cost;
    ``U_onestep``/``V_onestep`` the recursive one-step plan and its cost.
    """

    k: int
    N: int
    kind: str
    n: int
    m: int
    params: np.ndarray
    U: np.ndarray
    V: np.ndarray
    U_onestep: np.ndarray
    V_onestep: np.ndarray
    u_max: float | None


# ----------------------------------------------------------------------------- controller
def _int_horizon(value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        try:
            if isinstance(value, float) and float(value).is_integer():
                value = int(value)
            else:
                raise TypeError
        except (TypeError, ValueError):
            raise ConfigError("horizon", f"must be an integer >= 1, got {value!r}") from None
    if value < 1:
        raise ConfigError("horizon", f"must be an integer >= 1 (N = 1 is the one-step law), got {value!r}")
    return int(value)


@register_controller("dual-horizon")
class DualHorizon(Controller):
    r"""Receding-horizon dual control (section 8.2), solved by casadi/IPOPT.

    Minimises V_N of the module docstring over u(k-1..k+N-2) and applies
    u(k-1). The identification term follows the estimator in the loop:
    least squares (the context carries P) gives (3.32) with P propagated
    through the predicted regressors, any other estimator the projection
    term (3.16); ``estimator_kind`` forces one.

    Parameters
    ----------
    horizon : int
        N >= 1. ``horizon=1`` is the one-step law (3.14) / (5.11).
    alpha, lam : float or callable
        Weights of (3.14), held constant over the horizon at their value at
        k-1 (``schedule`` as in :mod:`dualopt.weights`).
    schedule : str
        Weight schedule (``"constant"``, ``"4.6"``, ``"6.21"``, ``"6.37"``).
    u_max : float, optional
        Input bound |u(k-2+j)| <= u_max on the whole plan.
    preview : reference spec, optional
        Known future reference (see the module docstring); None holds y*(k).
    estimator_kind : {None, "projection", "ls"}
        Identification term; None picks "ls" when the context has P.
    starts : sequence of {"warm", "one-step", "zero"}
        IPOPT starting plans (all are also candidates). At least one.
    tol, max_iter : float, int
        IPOPT ``tol`` and ``max_iter``.
    b1_min, b1_sign : float
        Assumption A3 guard on b1_hat (as the one-step laws).
    """

    name = "dual-horizon"
    requires_P = False

    def __init__(self, horizon: int = 1, alpha=0.1, lam=1.0, schedule: str = "constant", u_max: float | None = None,
                 preview=None, estimator_kind: str | None = None, starts=STARTS, tol: float = 1e-10,
                 max_iter: int = 100, b1_min: float = 1e-6, b1_sign: float | None = None):
        self.horizon = _int_horizon(horizon)
        self.weights = Weights(schedule, 0.1 if alpha is None else alpha, 1.0 if lam is None else lam)
        self.u_max = positive_number(u_max, "u_max", allow_none=True)
        self.preview_spec = preview
        self.preview = None if preview is None else make_reference(preview)
        if estimator_kind not in (None,) + KINDS:
            raise ConfigError("estimator_kind", f"must be one of {', '.join(KINDS)} or None, got {estimator_kind!r}")
        self.estimator_kind = estimator_kind
        if isinstance(starts, str):
            starts = (starts,)
        starts = tuple(starts)
        if not starts or any(s not in STARTS for s in starts):
            raise ConfigError("starts", f"must be a non-empty list of {', '.join(STARTS)}, got {list(starts)!r}")
        self.starts = starts
        self.tol = positive_number(tol, "tol")
        if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
            raise ConfigError("max_iter", f"must be a positive integer, got {max_iter!r}")
        self.max_iter = int(max_iter)
        self.b1_min = positive_number(b1_min, "b1_min")
        self.b1_sign = b1_sign_value(b1_sign)
        self.last_problem: HorizonProblem | None = None
        self._prev: np.ndarray | None = None

    def reset(self, R: int, n: int, m: int) -> None:
        super().reset(R, n, m)
        self._prev = None

    def config(self) -> dict:
        return {"name": self.name, "horizon": self.horizon, **self.weights.config(), "u_max": self.u_max,
                "preview": self.preview_spec if not callable(self.preview_spec) else "callable",
                "estimator_kind": self.estimator_kind, "starts": list(self.starts), "tol": self.tol,
                "max_iter": self.max_iter, "b1_min": self.b1_min, "b1_sign": self.b1_sign}

    def get_last_problem(self) -> HorizonProblem | None:
        return self.last_problem

    # ------------------------------------------------------------------
    def _kind(self, ctx: StepContext) -> str:
        if self.estimator_kind is not None:
            if self.estimator_kind == "ls" and ctx.P is None:
                raise ConfigError("estimator", "dual-horizon with estimator_kind='ls' needs a least-squares "
                                               "estimator (P); use --estimator rls")
            return self.estimator_kind
        return "ls" if ctx.P is not None else "projection"

    def _references(self, ctx: StepContext) -> np.ndarray:
        N = self.horizon
        out = np.repeat(np.asarray(ctx.y_ref, float)[:, None], N, axis=1)  # hold y*(k)
        if self.preview is not None and N > 1:
            ks = np.arange(ctx.k + 1, ctx.k + N)
            fut = np.asarray(self.preview(ks), float)
            if fut.shape != ks.shape or not np.all(np.isfinite(fut)):
                raise ConfigError("preview", "must give one finite value per time index")
            out[:, 1:] = fut[None, :]
        return out

    def control(self, ctx: StepContext) -> ControlOutput:
        R, n, m, N = ctx.R, ctx.n, ctx.m, self.horizon
        kind = self._kind(ctx)
        b1_hat = ctx.theta_hat[:, n]
        b1, changed = b1_guard(b1_hat, self.b1_sign, self.b1_min)  # assumption A3
        events: list[Event] = b1_events(changed, ctx, b1_hat, b1, self.name)
        theta = np.array(ctx.theta_hat, float)
        theta[:, n] = b1
        C = np.delete(theta, n, axis=1)
        free_err = np.einsum("rp,rp->r", C, ctx.z) - ctx.y_ref  # (3.15)
        u_ce = _cf.one_step_ahead(b1, free_err) if self.weights.schedule == "6.21" else None
        alpha, lam, wev = self.weights.evaluate(ctx, u_c=u_ce, law=self.name)
        events += wev
        P = ctx.P if kind == "ls" else None
        y_ref = self._references(ctx)
        z = np.asarray(ctx.z, float)
        ok_rows = ctx.active & np.all(np.isfinite(theta), axis=1) & np.all(np.isfinite(z), axis=1)
        if P is not None:
            ok_rows &= np.all(np.isfinite(P.reshape(R, -1)), axis=1)

        # starting plans (batched); the recursive one-step plan is also the fallback
        with np.errstate(all="ignore"):
            U_os = one_step_plan(np.where(ok_rows[:, None], theta, 0.0), np.where(ok_rows[:, None], z, 0.0), y_ref,
                                 n, m, alpha, lam, None if P is None else np.where(ok_rows[:, None, None], P, 0.0),
                                 self.u_max)
        U_os = np.where(np.isfinite(U_os), U_os, 0.0)
        starts: dict[str, np.ndarray] = {}
        for s in self.starts:
            if s == "one-step":
                starts[s] = U_os
            elif s == "zero":
                starts[s] = np.zeros((R, N))
            elif s == "warm" and self._prev is not None and self._prev.shape == (R, N):
                starts[s] = np.concatenate([self._prev[:, 1:], self._prev[:, -1:]], axis=1)
        if self.u_max is not None:
            starts = {s: np.clip(U0, -self.u_max, self.u_max) for s, U0 in starts.items()}

        nlp = get_nlp(N, kind, n, m, self.tol, self.max_iter)
        par = nlp.params(np.where(ok_rows[:, None], theta, 0.0), np.where(ok_rows[:, None], z, 0.0), y_ref,
                         alpha, lam, None if P is None else np.where(ok_rows[:, None, None], P, 0.0))
        V_os = nlp.evaluate(U_os, par)
        lb = -np.inf if self.u_max is None else -self.u_max
        ub = np.inf if self.u_max is None else self.u_max

        U_best = U_os.copy()
        V_best = V_os.copy()
        status = np.full(R, -1.0)
        iters = np.zeros(R)
        n_ok = np.zeros(R)
        solve_time = np.zeros(R)
        improved = np.zeros(R)  # V_onestep - V_opt (>= 0)
        fallback = np.zeros(R)
        for r in np.flatnonzero(ok_rows):  # IPOPT is scalar: loop over the runs (documented)
            t0 = time.perf_counter()
            # candidates: the recursive one-step plan (always), every start point, every converged solve
            cands = [(U_os[r], None, 0)] + [(U0[r], None, 0) for U0 in starts.values()]
            best_u, best_v, best_st = U_os[r], V_os[r], None
            statuses = []
            for name, U0 in starts.items():
                try:
                    sol = nlp.solver(x0=U0[r], p=par[:, r], lbx=lb, ubx=ub)
                    st = nlp.solver.stats()
                    rs = st.get("return_status", "Other")
                    it = int(st.get("iter_count", 0))
                    x = np.clip(np.asarray(sol["x"]).reshape(N), lb, ub)
                    fv = float(sol["f"])
                except RuntimeError:
                    rs, it, x, fv = "Exception", 0, None, np.inf
                statuses.append((name, rs))
                iters[r] += it
                if rs in _OK and x is not None and np.all(np.isfinite(x)) and np.isfinite(fv):
                    n_ok[r] += 1
                    cands.append((x, rs, it))
            # lowest V_N wins
            # (a converged solve is preferred over a start point it ties with)
            scored = []
            for x, rs, it in cands:
                v = float(nlp.cost(x, par[:, r]))
                if np.isfinite(v):
                    scored.append((v, rs, it, np.asarray(x, float)))
            if scored:
                v_min = min(c[0] for c in scored)
                tie = 1e-12 * (1.0 + abs(v_min))
                solved = [c for c in scored if c[1] is not None and c[0] <= v_min + tie]
                best_v, best_st, best_it, best_u = min(solved or scored, key=lambda c: c[0])
            U_best[r], V_best[r] = best_u, best_v
            if best_st is not None:
                status[r] = _status_code(best_st)
            else:
                # no converged solve won: either none converged (fallback) or a start point was lowest
                status[r] = _status_code(statuses[0][1]) if statuses else -1.0
                if n_ok[r] == 0:
                    fallback[r] = 1.0
                    events.append(Event(ctx.k, int(r), "ipopt-not-converged",
                                        f"{self.name}: IPOPT did not converge from any start "
                                        f"({', '.join(f'{s}: {rs}' for s, rs in statuses)}); applied the best start "
                                        f"plan (u = {best_u[0]:.6g}, V_N = {best_v:.6g})",
                                        {"statuses": dict(statuses), "params": par[:, r].tolist(),
                                         "U": np.asarray(best_u).tolist()}))
            improved[r] = V_os[r] - V_best[r]
            solve_time[r] = time.perf_counter() - t0

        U_best = np.where(ok_rows[:, None], U_best, 0.0)
        self._prev = U_best.copy()
        self.last_problem = HorizonProblem(k=ctx.k, N=N, kind=kind, n=n, m=m, params=par, U=U_best, V=V_best,
                                           U_onestep=U_os, V_onestep=V_os, u_max=self.u_max)
        info = {"alpha": alpha, "lam": lam, "ipopt_status": status, "ipopt_iterations": iters,
                "ipopt_converged_starts": n_ok, "solve_time": solve_time, "V_opt": V_best, "V_onestep": V_os,
                "u_onestep": U_os[:, 0], "improvement": improved, "fallback": fallback}
        return ControlOutput(u=U_best[:, 0].copy(), info=info, events=events)
