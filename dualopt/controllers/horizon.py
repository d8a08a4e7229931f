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

The cost is stated once in :mod:`derive.horizon` (stage functions with
their generated gradients and Hessians) and assembled over the horizon by
:func:`dualopt.horizon_kernel.plan_terms`, the one place that builds V_N, its
exact gradient and Hessian in U (numpy batches and compiled), and the casadi
model IPOPT solves. ``cost="expected"`` (least squares only) replaces the
tracking term of every stage by its expectation under
theta ~ N(theta_hat, P), i.e. adds the cautious term h'Ph (5.3).

Solver
------
``solver="newton"`` (default) solves all runs of the batch at once with the
damped Newton method of :mod:`dualopt.horizon_newton` (line search, |u| <=
u_max as an active set); ``solver="ipopt"`` solves each run with casadi/IPOPT
(``nlpsol``, exact Hessian, silent) in a Python loop over the batch. V_N is
not convex, so both solve from several starts and the plan with the lowest
V_N wins:

``"warm"``
    the previous plan shifted by one step (last entry repeated);
``"one-step"``
    the one-step dual law applied recursively along the prediction: u(k-2+j)
    is the *global* minimiser of the one-step cost at the predicted state
    (real roots of the generated quintic (3.22) / (5.13), see
    :func:`dualopt.solver.global_minimise`);
``"zero"``
    the zero plan.

The recursive one-step plan (computed every step, even when it is not a
start) is always a candidate, so the chosen plan is never worse than it (by
construction, not by luck); the recorded ``improvement`` says by how much
the solver improved on it. For N = 1 the ``"one-step"`` start *is* the global
minimiser of (3.14), where both solvers stop at once: this is what makes the
N = 1 identity hold globally.

Per step and run ``info`` records the solver status, iterations, wall time
and the costs. A step where the solver did not converge is a
``newton-not-converged`` / ``ipopt-not-converged`` event and applies the best
plan found (never worse than the recursive one-step plan). With
``verify_every=K`` every K-th step is also solved by IPOPT; an IPOPT plan
cheaper than Newton's by more than 1e-9 (relative) is a
``newton-ipopt-disagree`` event with the problem attached. A run never
crashes on a solver failure.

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

from dualopt import horizon_kernel as _kernel
from dualopt import horizon_model as _model
from dualopt import horizon_newton as _newton
from dualopt._generated import closed_forms as _cf
from dualopt.controllers.base import (
    Controller,
    ControlOutput,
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

__all__ = ["IPOPT_STATUS", "SOLVERS", "STARTS", "DualHorizon", "HorizonNLP", "get_nlp", "one_step_plan"]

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
KINDS = _model.KINDS
SOLVERS = ("newton", "ipopt")
#: Relative cost difference above which IPOPT "finds a lower cost" than Newton (verify_every).
DISAGREE_RTOL = 1e-9


def _status_code(name: str) -> int:
    return IPOPT_STATUS.index(name) if name in IPOPT_STATUS else len(IPOPT_STATUS) - 1


# ----------------------------------------------------------------------------- one-step plan
def one_step_plan(theta, z, y_ref, n, m, alpha, lam, P=None, u_max=None) -> np.ndarray:
    """The one-step dual law applied recursively along the prediction, ``(R, N)``.

    u(k-2+j) is the global minimiser of the one-step cost (3.14) / (5.11) at
    the predicted state z(k-2+j) (and P(k-2+j) for least squares), with
    reference y*(k-1+j); the predicted output is then y_hat = h' theta_hat.
    One definition, :func:`dualopt.horizon_kernel.one_step_plan_core`, run here on
    the numpy batch (the controller runs it compiled where its Newton solver is).
    """
    theta = np.asarray(theta, float)
    R = theta.shape[0]
    return _kernel.one_step_batched(theta, np.asarray(z, float), np.asarray(y_ref, float),
                                    np.broadcast_to(np.asarray(alpha, float), (R,)),
                                    np.broadcast_to(np.asarray(lam, float), (R,)),
                                    None if P is None else np.asarray(P, float), n, m, u_max)


# ----------------------------------------------------------------------------- casadi NLP
class HorizonNLP:
    """The casadi/IPOPT problem for one (N, kind, n, m, cost): built once, reused every step.

    V_N is :func:`dualopt.horizon_model.casadi_cost`: the recursion of the
    numpy code on casadi SX, the stage functions lambdified from the sympy
    statement of :mod:`derive.horizon` (not a second transcription).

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
        dV/dU and d2V/dU2 (casadi's algorithmic derivatives; tested against the generated ones).
    """

    def __init__(self, N: int, kind: str, n: int, m: int, tol: float = 1e-10, max_iter: int = 100,
                 cost: str = "dual"):
        from dualopt.extras import require

        ca = require("casadi", "horizon", "the IPOPT solver of dual-horizon")

        self.N, self.kind, self.n, self.m, self.cost_kind = N, kind, n, m, cost
        self.p = n + m
        V, U, par = _model.casadi_cost(N, kind, n, m, cost)
        self.n_par = par.shape[0]
        self.cost = ca.Function("dual_horizon_cost", [U, par], [V], ["U", "p"], ["V"])
        self.grad = ca.Function("dual_horizon_grad", [U, par], [ca.gradient(V, U)], ["U", "p"], ["dV"])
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

    def solve(self, U0: np.ndarray, par: np.ndarray, lb: float, ub: float):
        """One IPOPT solve from ``U0 (N,)``: ``(x or None, f, return status, iterations)``."""
        try:
            sol = self.solver(x0=U0, p=par, lbx=lb, ubx=ub)
            st = self.solver.stats()
            x = np.clip(np.asarray(sol["x"]).reshape(self.N), lb, ub)
            return x, float(sol["f"]), st.get("return_status", "Other"), int(st.get("iter_count", 0))
        except RuntimeError:
            return None, np.inf, "Exception", 0


_NLP_CACHE: dict[tuple, HorizonNLP] = {}


def get_nlp(N: int, kind: str, n: int, m: int, tol: float = 1e-10, max_iter: int = 100,
            cost: str = "dual") -> HorizonNLP:
    """The cached :class:`HorizonNLP` for (N, kind, n, m, tol, max_iter, cost)."""
    key = (int(N), kind, int(n), int(m), float(tol), int(max_iter), cost)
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
    params: np.ndarray | None  # None when the step built no casadi NLP (Newton without verification)
    U: np.ndarray
    V: np.ndarray
    U_onestep: np.ndarray
    V_onestep: np.ndarray
    u_max: float | None
    cost: str = "dual"
    data: _model.HorizonData | None = None
    starts: dict | None = None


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
    r"""Receding-horizon dual control (section 8.2), solved by batched Newton or casadi/IPOPT.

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
    cost : {"dual", "expected"}
        Stage index: (3.14) at every stage, or with the tracking error in
        expectation under theta ~ N(theta_hat, P) (least squares only).
    solver : {"newton", "ipopt"}
        Batched Newton (:mod:`dualopt.horizon_newton`) or IPOPT per run.
    verify_every : int
        0 (never) or K: every K-th step (k divisible by K) is also solved by
        IPOPT and a cheaper IPOPT plan is an event (Newton solver only).
    starts : sequence of {"warm", "one-step", "zero"}
        Starting plans (all are also candidates). At least one.
    tol, max_iter : float, int
        IPOPT ``tol`` and ``max_iter``.
    newton_gtol, newton_max_iter : float, int
        Newton's projected-gradient tolerance (relative to 1 + |V|) and iteration limit.
    newton_engine : {"auto", "numpy", "compiled"}
        How Newton runs (:data:`dualopt.horizon_newton.ENGINES`): on numpy batches, or
        compiled with numba (the same definition, :mod:`dualopt.horizon_kernel`);
        ``"auto"``: compiled where numba is installed.
    b1_min, b1_sign : float
        Assumption A3 guard on b1_hat (as the one-step laws).
    """

    name = "dual-horizon"
    requires_P = False

    def __init__(self, horizon: int = 1, alpha=0.1, lam=1.0, schedule: str = "constant", u_max: float | None = None,
                 preview=None, estimator_kind: str | None = None, cost: str = "dual", solver: str = "newton",
                 verify_every: int = 0, starts=STARTS, tol: float = 1e-10, max_iter: int = 100,
                 newton_gtol: float = 1e-12, newton_max_iter: int = 50, newton_engine: str = "auto",
                 b1_min: float = 1e-6,
                 b1_sign: float | None = None):
        self.horizon = _int_horizon(horizon)
        self.weights = Weights(schedule, 0.1 if alpha is None else alpha, 1.0 if lam is None else lam)
        self.u_max = positive_number(u_max, "u_max", allow_none=True)
        self.preview_spec = preview
        self.preview = None if preview is None else make_reference(preview)
        if estimator_kind not in (None,) + KINDS:
            raise ConfigError("estimator_kind", f"must be one of {', '.join(KINDS)} or None, got {estimator_kind!r}")
        self.estimator_kind = estimator_kind
        if cost not in _model.COSTS:
            raise ConfigError("cost", f"must be one of {', '.join(_model.COSTS)}, got {cost!r}")
        if cost == "expected" and estimator_kind == "projection":
            raise ConfigError("cost", "'expected' takes the expectation under theta ~ N(theta_hat, P) and needs "
                                      "the least-squares term (estimator_kind 'ls' or None with rls)")
        self.cost = cost
        if solver not in SOLVERS:
            raise ConfigError("solver", f"must be one of {', '.join(SOLVERS)}, got {solver!r}")
        self.solver = solver
        self.verify_every = _count(verify_every, "verify_every", allow_zero=True)
        if isinstance(starts, str):
            starts = (starts,)
        starts = tuple(starts)
        if not starts or any(s not in STARTS for s in starts):
            raise ConfigError("starts", f"must be a non-empty list of {', '.join(STARTS)}, got {list(starts)!r}")
        self.starts = starts
        self.tol = positive_number(tol, "tol")
        self.max_iter = _count(max_iter, "max_iter")
        self.newton_gtol = positive_number(newton_gtol, "newton_gtol")
        self.newton_max_iter = _count(newton_max_iter, "newton_max_iter")
        _newton.resolve_engine(newton_engine)  # ConfigError naming the field
        self.newton_engine = newton_engine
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
                "estimator_kind": self.estimator_kind, "cost": self.cost, "solver": self.solver,
                "verify_every": self.verify_every, "starts": list(self.starts), "tol": self.tol,
                "max_iter": self.max_iter, "newton_gtol": self.newton_gtol, "newton_max_iter": self.newton_max_iter,
                "newton_engine": self.newton_engine,
                "b1_min": self.b1_min, "b1_sign": self.b1_sign}

    def get_last_problem(self) -> HorizonProblem | None:
        """The HorizonProblem solved at the last call of :meth:`control`."""
        return self.last_problem

    # ------------------------------------------------------------------
    def _kind(self, ctx: StepContext) -> str:
        if self.estimator_kind is not None:
            if self.estimator_kind == "ls" and ctx.P is None:
                raise ConfigError("estimator", "dual-horizon with estimator_kind='ls' needs a least-squares "
                                               "estimator (P); use --estimator rls")
            return self.estimator_kind
        kind = "ls" if ctx.P is not None else "projection"
        if kind == "projection" and self.cost == "expected":
            raise ConfigError("cost", "'expected' needs a least-squares estimator (P); use --estimator rls")
        return kind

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

    def _starts(self, R: int, U_os: np.ndarray) -> dict[str, np.ndarray]:
        N = self.horizon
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
        return starts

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
        theta0 = np.where(ok_rows[:, None], theta, 0.0)
        z0 = np.where(ok_rows[:, None], z, 0.0)
        P0 = None if P is None else np.where(ok_rows[:, None, None], P, 0.0)

        # starting plans (batched); the recursive one-step plan is also a candidate
        data = _model.HorizonData(theta0, z0, y_ref, alpha, lam, P0, n, m, self.cost)
        if self.solver == "newton" and _newton.resolve_engine(self.newton_engine) == "compiled":
            U_os, V_os = _kernel.one_step_compiled(data, self.u_max)  # its V_N computed in the same loop
        else:
            U_os = one_step_plan(theta0, z0, y_ref, n, m, alpha, lam, P0, self.u_max)
            with np.errstate(all="ignore"):
                V_os = _model.value(data, U_os)
        starts = self._starts(R, U_os)
        nlp = get_nlp(N, kind, n, m, self.tol, self.max_iter, self.cost) if (
            self.solver == "ipopt" or self.verify_every) else None
        par = None if nlp is None else nlp.params(theta0, z0, y_ref, alpha, lam, P0)
        info = {"alpha": alpha, "lam": lam}
        if self.solver == "newton":
            U_best, V_best, sinfo = self._newton(ctx, data, starts, U_os, V_os, ok_rows, events)
            if self.verify_every and ctx.k % self.verify_every == 0:
                self._verify(ctx, data, nlp, par, starts, U_os, V_os, U_best, V_best, ok_rows, events)
        else:
            U_best, V_best, sinfo = self._ipopt(ctx, nlp, par, starts, U_os, V_os, ok_rows, events)
        info.update(sinfo)
        improved = np.where(ok_rows, V_os - V_best, 0.0)  # V_onestep - V_opt (>= 0)
        U_best = np.where(ok_rows[:, None], U_best, 0.0)
        self._prev = U_best.copy()
        self.last_problem = HorizonProblem(k=ctx.k, N=N, kind=kind, n=n, m=m, params=par, U=U_best, V=V_best,
                                           U_onestep=U_os, V_onestep=V_os, u_max=self.u_max, cost=self.cost,
                                           data=data, starts=starts)
        info.update({"V_opt": V_best, "V_onestep": V_os, "u_onestep": U_os[:, 0], "improvement": improved})
        return ControlOutput(u=U_best[:, 0].copy(), info=info, events=events)

    # ------------------------------------------------------------------ solvers
    def _newton(self, ctx, data, starts, U_os, V_os, ok_rows, events):
        """Batched Newton from every start plus the one-step plan (all runs at once); ``V_os`` = V_N(U_os)."""
        R = ctx.R
        t0 = time.perf_counter()
        cands = dict(starts)
        cands.setdefault("one-step", U_os)  # always a candidate
        names = list(cands)
        rows = np.flatnonzero(ok_rows)
        U_best = U_os.copy()
        V_best = np.array(V_os, float)
        status = np.full(R, -1.0)
        iters = np.zeros(R)
        won = np.full(R, -1.0)
        if rows.size:
            res = _newton.solve_plan(data.rows(rows), [cands[s][rows] for s in names], self.u_max,
                                     self.newton_gtol, self.newton_max_iter, engine=self.newton_engine)
            V_os_r = V_best[rows]
            # the recursive one-step plan itself if Newton ended above it (cannot happen: monotone line search)
            worse = ~(res.V <= V_os_r)
            U_best[rows] = np.where(worse[:, None], U_os[rows], res.U)
            V_best[rows] = np.where(worse, V_os_r, res.V)
            status[rows] = res.status
            iters[rows] = res.iterations
            won[rows] = res.start
            for i in np.flatnonzero(res.status != _newton.STATUS.index("converged")):
                r = int(rows[i])
                events.append(Event(ctx.k, r, "newton-not-converged",
                                    f"{self.name}: Newton ended with {_newton.STATUS[res.status[i]]} "
                                    f"(projected gradient {res.grad_norm[i]:.3g}); applied the best plan found "
                                    f"(u = {U_best[r, 0]:.6g}, V_N = {V_best[r]:.6g})",
                                    {"problem": self._problem_dict(data, r), "U": U_best[r].tolist()}))
        dt = time.perf_counter() - t0
        sinfo = {"newton_status": status, "newton_iterations": iters, "newton_start": won,
                 "solve_time": np.full(R, dt / max(rows.size, 1)), "fallback": np.zeros(R)}
        return U_best, V_best, sinfo

    @staticmethod
    def _problem_dict(data: _model.HorizonData, r: int) -> dict:
        return {"theta": data.theta[r].tolist(), "z": data.z[r].tolist(), "y_ref": data.y_ref[r].tolist(),
                "alpha": float(data.alpha[r]), "lam": float(data.lam[r]),
                "P": None if data.P is None else data.P[r].tolist(), "n": data.n, "m": data.m, "cost": data.cost}

    def _ipopt_run(self, nlp, par_r, starts_r, U_os_r, V_os_r):
        """IPOPT from every start for one run: best plan, cost, status name, iterations, converged starts."""
        N = self.horizon
        lb = -np.inf if self.u_max is None else -self.u_max
        ub = np.inf if self.u_max is None else self.u_max
        # candidates: the recursive one-step plan (always), every start point, every converged solve
        cands = [(U_os_r, None)] + [(U0, None) for U0 in starts_r.values()]
        statuses, iters, n_ok = [], 0, 0
        for name, U0 in starts_r.items():
            x, fv, rs, it = nlp.solve(U0, par_r, lb, ub)
            statuses.append((name, rs))
            iters += it
            if rs in _OK and x is not None and np.all(np.isfinite(x)) and np.isfinite(fv):
                n_ok += 1
                cands.append((x, rs))
        scored = []
        for x, rs in cands:
            v = float(nlp.cost(x, par_r))
            if np.isfinite(v):
                scored.append((v, rs, np.asarray(x, float).reshape(N)))
        best_u, best_v, best_st = U_os_r, V_os_r, None
        if scored:
            v_min = min(c[0] for c in scored)
            tie = 1e-12 * (1.0 + abs(v_min))
            solved = [c for c in scored if c[1] is not None and c[0] <= v_min + tie]
            best_v, best_st, best_u = min(solved or scored, key=lambda c: c[0])  # a converged solve wins ties
        return best_u, best_v, best_st, statuses, iters, n_ok

    def _ipopt(self, ctx, nlp, par, starts, U_os, V_os, ok_rows, events):
        """IPOPT per run (scalar: a Python loop over the runs)."""
        R = ctx.R
        U_best, V_best = U_os.copy(), V_os.copy()
        status = np.full(R, -1.0)
        iters = np.zeros(R)
        n_ok = np.zeros(R)
        solve_time = np.zeros(R)
        fallback = np.zeros(R)
        for r in np.flatnonzero(ok_rows):
            t0 = time.perf_counter()
            u_r, v_r, st, statuses, it, ok = self._ipopt_run(nlp, par[:, r], {s: U0[r] for s, U0 in starts.items()},
                                                             U_os[r], V_os[r])
            U_best[r], V_best[r], iters[r], n_ok[r] = u_r, v_r, it, ok
            if st is not None:
                status[r] = _status_code(st)
            else:
                # no converged solve won: either none converged (fallback) or a start point was lowest
                status[r] = _status_code(statuses[0][1]) if statuses else -1.0
                if ok == 0:
                    fallback[r] = 1.0
                    events.append(Event(ctx.k, int(r), "ipopt-not-converged",
                                        f"{self.name}: IPOPT did not converge from any start "
                                        f"({', '.join(f'{s}: {rs}' for s, rs in statuses)}); applied the best start "
                                        f"plan (u = {u_r[0]:.6g}, V_N = {v_r:.6g})",
                                        {"statuses": dict(statuses), "params": par[:, r].tolist(),
                                         "U": np.asarray(u_r).tolist()}))
            solve_time[r] = time.perf_counter() - t0
        sinfo = {"ipopt_status": status, "ipopt_iterations": iters, "ipopt_converged_starts": n_ok,
                 "solve_time": solve_time, "fallback": fallback}
        return U_best, V_best, sinfo

    def _verify(self, ctx, data, nlp, par, starts, U_os, V_os, U_best, V_best, ok_rows, events):
        """Re-solve with IPOPT; a cheaper IPOPT plan is a ``newton-ipopt-disagree`` event."""
        for r in np.flatnonzero(ok_rows):
            u_r, v_r, *_ = self._ipopt_run(nlp, par[:, r], {s: U0[r] for s, U0 in starts.items()}, U_os[r], V_os[r])
            if v_r < V_best[r] - DISAGREE_RTOL * (1.0 + abs(V_best[r])):
                events.append(Event(ctx.k, int(r), "newton-ipopt-disagree",
                                    f"{self.name}: IPOPT found V_N = {v_r:.12g} < Newton's {V_best[r]:.12g}",
                                    {"problem": self._problem_dict(data, int(r)), "params": par[:, r].tolist(),
                                     "U_newton": np.asarray(U_best[r]).tolist(), "U_ipopt": np.asarray(u_r).tolist(),
                                     "V_newton": float(V_best[r]), "V_ipopt": float(v_r)}))


def _count(value, field: str, allow_zero: bool = False) -> int:
    """A positive (or, with ``allow_zero``, non-negative) integer option."""
    lo = 0 if allow_zero else 1
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo:
        raise ConfigError(field, f"must be an integer >= {lo}, got {value!r}")
    return int(value)
