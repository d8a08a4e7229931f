"""``optimal-dual``: the Bellman-optimal dual control of the integrator with unknown gain.

Applies the tabulated policy of :func:`dualopt.optimal.solve` in the closed loop. The plant must be
the integrator y(k) = y(k-1) + b u(k-1) + e(k) (n = m = 1 with a1 = 1 held known by the estimator),
y* constant, and the estimator least squares with ``P(0) = P_b(0) / sigma^2`` (then it is the exact Kalman
filter for b, :func:`dualopt.optimal.kalman_estimator`): the law reads b_hat = theta_hat[b1] and
P = sigma^2 P[b1, b1], forms eta = (y(k-1) - y*)/sigma, beta = b_hat/sqrt(P) and applies
u(k-1) = sigma w_n(eta, beta) / sqrt(b_hat^2 + P) with n = T - k + 1 steps to go.

A constant y* is the y* = 0 problem exactly: with e(k) = y(k) - y*, e(k) = e(k-1) + b u(k-1) + e(k)
and the Kalman innovation y(k) - y(k-1) - b_hat u = e(k) - e(k-1) - b_hat u are unchanged, so the
tables of y* = 0 apply to y - y* (the DP value from y(0) is that from eta0 = (y(0) - y*)/sigma).
A y* that changes during the run is refused (it would need tables solved for that schedule), as are a
run longer than T, a1 not held known at 1 and an estimator without P: before the first step
(:meth:`OptimalDual.check_run`), on either engine.

The step itself is :func:`dualopt.optimal.optimal_dual_law`, written elementwise once: this
controller runs it on the batch's arrays, the compiled engine (:mod:`dualopt.compiled`) for one run
with these tables passed to its loop.

With ``rho > 0`` the loss is E sum_{k=1}^T [y(k)^2 + rho u(k-1)^2] and the law reads the third state
gamma = sqrt(rho / (b_hat^2 + P)) off the three-dimensional tables of ``solve(..., penalty=True)``
(:data:`dualopt.optimal.PENALTY_GRID` by default; about 10 times the cost of the tables without it).
"""

from __future__ import annotations

import numpy as np

from dualopt.controllers.base import ControlOutput, Controller, StepContext
from dualopt.errors import ConfigError
from dualopt.optimal import PENALTY_GRID, Grid, Solution, optimal_dual_law, solve
from dualopt.registry import register_controller
from dualopt.validate import count, finite_number, positive_number

#: solved tables by (horizon, grid), shared by every controller of the process (a T = 100 solve takes seconds)
_SOLVED: dict = {}


def solution_for(horizon: int, grid: Grid, penalty: bool = False) -> Solution:
    """The solved tables for (horizon, grid[, input penalty]), solved once per process."""
    key = (int(horizon), grid, bool(penalty))
    if key not in _SOLVED:
        _SOLVED[key] = solve(horizon, grid, penalty=bool(penalty))
    return _SOLVED[key]


def _grid(value, penalty: bool = False) -> Grid:
    if value is None:
        return PENALTY_GRID if penalty else Grid()
    if isinstance(value, Grid):
        return value
    if isinstance(value, dict):
        known = set(Grid.__dataclass_fields__)
        for key in value:
            if key not in known:
                raise ConfigError(f"grid.{key}", f"unknown grid setting; known: {', '.join(sorted(known))}")
        return Grid(**value)
    raise ConfigError("grid", f"must be a table of grid settings, got {type(value).__name__}")


def _needs_rls() -> ConfigError:
    return ConfigError("estimator", "optimal-dual needs the least-squares estimator (rls) with a1 known")


def _needs_a1_known() -> ConfigError:
    return ConfigError("known", "optimal-dual needs a1 = 1 held known by the estimator (known = ['a1'], "
                                "theta0 = [1, b_hat(0)])")


def _changing_reference() -> ConfigError:
    return ConfigError("reference", "optimal-dual is solved for a constant y* (e.g. reference 'constant:0'); "
                                    "this one changes during the run")


def _too_long(horizon: int) -> ConfigError:
    return ConfigError("steps", f"the run is longer than the policy's horizon T = {horizon}")


@register_controller("optimal-dual")
class OptimalDual(Controller):
    """Optimal dual control of the integrator with unknown gain (Bellman's recursion, tabulated).

    Parameters
    ----------
    horizon : int
        T: the policy minimises E sum_{k=1}^T y(k)^2; a run may have at most T steps.
    sigma : float
        Standard deviation of the plant's noise e(k) (the law's scaling; must equal the plant's).
    grid : dict or Grid, optional
        Settings of :class:`dualopt.optimal.Grid` (when None: its defaults, and with ``rho > 0``
        :data:`dualopt.optimal.PENALTY_GRID`).
    rho : float
        Input penalty rho >= 0 of the loss E sum [y(k)^2 + rho u(k-1)^2] (plant units: rho u^2 is
        compared with y^2). 0, the default, is the loss of the issue and its two-dimensional tables.
    """

    name = "optimal-dual"
    requires_P = True

    def __init__(self, horizon: int = 100, sigma: float = 1.0, grid=None, rho: float = 0.0):
        self.horizon = count(horizon, "horizon")
        self.sigma = float(positive_number(sigma, "sigma") or 0.0)
        self.rho = float(finite_number(rho, "rho"))
        if self.rho < 0:
            raise ConfigError("rho", f"the input penalty must be >= 0, got {rho}")
        self.grid = _grid(grid, self.rho > 0)
        self.solution: Solution | None = None
        self._y_star: np.ndarray | None = None

    def reset(self, R: int, n: int, m: int) -> None:
        super().reset(R, n, m)
        if (n, m) != (1, 1):
            raise ConfigError("plant", f"optimal-dual is solved for the integrator (n = m = 1), got n = {n}, m = {m}")
        if self.solution is None:
            self.solution = solution_for(self.horizon, self.grid, self.rho > 0)
        self._y_star = None

    def check_run(self, *, steps, y_ref, theta0, free, uses_P) -> None:
        """The run the tables serve: least squares, a1 = 1 held known, y* constant, at most T steps."""
        if not uses_P:
            raise _needs_rls()
        if (free is None or free[0] != 0) or np.any(np.asarray(theta0)[:, 0] != 1.0):
            raise _needs_a1_known()
        if np.any(np.asarray(y_ref) != np.asarray(y_ref)[:1]):
            raise _changing_reference()
        if steps > self.horizon:
            raise _too_long(self.horizon)

    def control(self, ctx: StepContext) -> ControlOutput:
        # the checks of check_run, per step, for a caller that steps the law itself
        if ctx.P is None:
            raise _needs_rls()
        solution = (self.solution if self.solution is not None
                    else solution_for(self.horizon, self.grid, self.rho > 0))
        steps_to_go = self.horizon - ctx.k + 1
        if steps_to_go < 1:
            raise _too_long(self.horizon)
        b_hat = ctx.theta_hat[:, 1]
        if np.any(ctx.active & (ctx.theta_hat[:, 0] != 1.0)):
            raise _needs_a1_known()
        y_star = np.broadcast_to(np.asarray(ctx.y_ref, float), (ctx.R,))
        if self._y_star is None:
            self._y_star = y_star.copy()
        elif np.any(ctx.active & (y_star != self._y_star)):
            raise _changing_reference()
        solution.check_penalty(self.rho)
        with np.errstate(divide="ignore", invalid="ignore"):
            u, beta = optimal_dual_law(solution.policy[steps_to_go], ctx.y_hist[:, 0], y_star, b_hat,
                                       ctx.P[:, 1, 1], self.sigma, self.rho, *solution.policy_params)
        return ControlOutput(u=u, info={"steps_to_go": np.full(ctx.R, float(steps_to_go)), "beta": beta})

    def config(self) -> dict:
        return {"name": self.name, "horizon": self.horizon, "sigma": self.sigma, "rho": self.rho,
                "grid": {k: getattr(self.grid, k) for k in Grid.__dataclass_fields__}}
