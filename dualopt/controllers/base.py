"""Controller interface shared by every control law.

A controller computes u(k-1) for a whole batch of runs from what is known at
time k-1 (see ``docs/conventions.md`` for the layout of every array).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from dualopt.errors import ConfigError
from dualopt.result import Event
from dualopt.weights import check_weight, weight_value  # noqa: F401  (re-exported: the controllers use them)


@dataclass
class StepContext:
    """What a controller may use at time k-1 to choose u(k-1).

    Attributes
    ----------
    k : int
        The output index being targeted: u(k-1) produces y(k).
    n, m : int
        Orders of the DARMA model (3.2).
    theta_hat : ndarray (R, p)
        theta_hat(k-1), layout ``[a1..an, b1..bm]``.
    P : ndarray (R, p, p) or None
        Least-squares covariance P(k-1), None for projection-type estimators.
    z : ndarray (R, p-1)
        z(k-1) = [y(k-1)..y(k-n), u(k-2)..u(k-m)].
    y_ref : ndarray (R,)
        y*(k).
    y_hist, u_hist : ndarray (R, H)
        Past outputs y(k-1), y(k-2), ... and past inputs u(k-2), u(k-3), ...
        (most recent first, H >= max(n, m) + a few; zeros before k = 0).
    y_ref_hist : ndarray (R, H)
        y*(k-1), y*(k-2), ...
    e_prev : ndarray (R,)
        The a priori error e(k-1) (zero at the first step).
    estimator : str
        Name of the estimator in the loop (some laws depend on it).
    active : ndarray (R,) of bool
        Runs still going (stopped runs may be ignored).
    free : ndarray (p,) or None
        1.0 where the estimator estimates theta_i, 0.0 where it holds it at a known
        value (:meth:`dualopt.estimators.Estimator.free`); None: all estimated.
    """

    k: int
    n: int
    m: int
    theta_hat: np.ndarray
    P: np.ndarray | None
    z: np.ndarray
    y_ref: np.ndarray
    y_hist: np.ndarray
    u_hist: np.ndarray
    y_ref_hist: np.ndarray
    e_prev: np.ndarray
    estimator: str
    active: np.ndarray
    free: np.ndarray | None = None

    @property
    def R(self) -> int:
        """Number of runs simulated together."""
        return self.theta_hat.shape[0]

    @classmethod
    def from_arrays(cls, theta_hat, z, y_ref, n: int, m: int, *, P=None, k: int = 1, y_hist=None,
                    u_hist=None, y_ref_hist=None, e_prev=None, estimator: str = "projection") -> "StepContext":
        """A context for one step built from plain arrays (tests, cross-checks).

        ``theta_hat (R, p)``, ``z (R, p-1)``, ``y_ref (R,)``; missing histories
        are taken from z (y_hist[:, :n] = z[:, :n], u_hist[:, :m-1] = z[:, n:])
        and padded with zeros.
        """
        theta_hat = np.atleast_2d(np.asarray(theta_hat, float))
        z = np.atleast_2d(np.asarray(z, float))
        R = theta_hat.shape[0]
        H = max(n, m) + 2

        def hist(values, fill):
            out = np.zeros((R, H))
            src = fill if values is None else np.atleast_2d(np.asarray(values, float))
            out[:, : src.shape[1]] = src
            return out

        return cls(k=k, n=n, m=m, theta_hat=theta_hat, P=None if P is None else np.asarray(P, float), z=z,
                   y_ref=np.broadcast_to(np.asarray(y_ref, float), (R,)).copy(),
                   y_hist=hist(y_hist, z[:, :n]), u_hist=hist(u_hist, z[:, n:]),
                   y_ref_hist=hist(y_ref_hist, np.zeros((R, 0))),
                   e_prev=np.zeros(R) if e_prev is None else np.broadcast_to(np.asarray(e_prev, float), (R,)).copy(),
                   estimator=estimator, active=np.ones(R, bool))


@dataclass
class ControlOutput:
    """u(k-1) for every run, with per-step diagnostics and events.

    ``info`` maps names to ``(R,)`` arrays that the closed loop records as
    series (``alpha``, ``lam``, ``u_c``, ``u_l``, ``solver_status``, ...).
    """

    u: np.ndarray
    info: dict[str, np.ndarray] = field(default_factory=dict)
    events: list[Event] = field(default_factory=list)
    #: (R,) bool or None: runs whose estimate must be held this step,
    #: theta_hat(k) = theta_hat(k-1) (Remark 1 of ch. 6).
    hold_estimate: np.ndarray | None = None
    #: (R,) bool or None: runs the law ends before this step is applied (a
    #: stop rule such as step viii of Fig. 3.2); their series end at k - 1.
    stop: np.ndarray | None = None


class Controller:
    """Base class: subclasses implement :meth:`control`.

    ``reset(R, n, m)`` is called once before a run; controllers with internal
    state (a model, a switching weight) initialise it there.
    """

    name = "controller"
    #: estimator names this law is designed for (None = any).
    requires_P = False
    #: whether the law's learning term is the projection estimator's, with M = 1 + z'z of (3.22)
    #: (:func:`projection_M`; b1 known makes it constant in u)
    uses_M = False

    def reset(self, R: int, n: int, m: int) -> None:
        """Prepare for a run of R closed loops of a plant with n a- and m b-coefficients."""
        self.R, self.n, self.m = R, n, m

    def check_run(self, *, steps: int, y_ref: np.ndarray, theta0: np.ndarray, free: np.ndarray | None,
                  uses_P: bool) -> None:
        """Refuse, before the first step, a run this law cannot serve (a ConfigError naming the field).

        Called by :func:`dualopt.simulate.simulate` after :meth:`reset`, on both engines, with the
        run's length, y*(1)..y*(N), theta_hat(0) ``(R, p)``, the estimator's free-parameter mask
        (None: all estimated) and whether it has a least-squares P. The default accepts every run.
        """

    def control(self, ctx: StepContext) -> ControlOutput:  # pragma: no cover - interface
        """The input u(k-1) of every run (with info series and events) from the step's context."""
        raise NotImplementedError

    def config(self) -> dict:
        """The controller's settings, for the result's config."""
        return {"name": self.name}


# ---------------------------------------------------------------- weights
Schedule = Callable[[StepContext], np.ndarray]


def b1_guard(b1: np.ndarray, b1_sign: float | None, b1_min: float) -> tuple[np.ndarray, np.ndarray]:
    """Keep |b1_hat| >= b1_min with the sign known by assumption A3.

    Returns ``(b1_used, changed)``: where ``|b1_hat| < b1_min`` (or its sign
    contradicts ``b1_sign``), ``b1_used = b1_sign * b1_min`` (projection of
    the estimate onto the set allowed by A3). ``changed`` flags those runs so
    the caller records a ``b1-near-zero`` event. With ``b1_sign=None`` the sign
    of the current estimate (or +1 at exactly zero) is kept.
    """
    from dualopt.decision import b1_guard_core

    b1 = np.asarray(b1, dtype=float)
    used, bad = b1_guard_core(b1, 0.0 if b1_sign is None else float(b1_sign), b1_min)
    return np.broadcast_to(used, b1.shape).astype(float), np.broadcast_to(bad, b1.shape).astype(bool)


# ------------------------------------------------------- shared per-step terms
def prediction_terms(ctx: StepContext) -> tuple[np.ndarray, np.ndarray]:
    """``(b1_hat, free_err)`` of (3.15): y_hat(k) - y*(k) = b1_hat u(k-1) + free_err,
    with ``free_err = C_hat' z(k-1) - y*(k)``."""
    b1 = ctx.theta_hat[:, ctx.n]
    C = np.delete(ctx.theta_hat, ctx.n, axis=1)
    free_err = np.einsum("rp,rp->r", C, ctx.z) - ctx.y_ref  # (3.15)
    return b1, free_err


def projection_M(ctx: StepContext) -> np.ndarray:
    """M of (3.22), the projection estimator's :math:`1 + h^Th = M + u^2` as the law models it
    (:func:`dualopt.laws.projection_M_core`: only the estimated parameters' entries of z count)."""
    from dualopt.laws import projection_M_core

    p = ctx.theta_hat.shape[1]
    others = [i for i in range(p) if i != ctx.n]
    zfree = np.ones(p - 1) if ctx.free is None else np.asarray(ctx.free, float)[others]
    return projection_M_core(ctx.z, zfree, np.empty_like(ctx.z))


def ls_terms(ctx: StepContext) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(P_bb, P_bc'z, z'P_cc z)`` of (5.3)/(5.6b) from P(k-1) in the internal layout.

    h'Ph = P_bb u^2 + 2 (P_bc'z) u + z'P_cc z (5.6b).
    """
    if ctx.P is None:
        raise ConfigError("estimator", "this control law needs a least-squares estimator (P); use --estimator rls")
    from dualopt.laws import ls_terms_core

    n = ctx.n
    others = np.array([i for i in range(ctx.theta_hat.shape[1]) if i != n], dtype=np.int64)
    P_bb, Pbc_z, zPccz = ls_terms_core(ctx.P, ctx.z, n, others, np.empty_like(ctx.z))
    return P_bb.copy(), Pbc_z, np.broadcast_to(zPccz, P_bb.shape).copy()


def b1_event(k: int, run: int | np.integer, law: str, b1_hat: float, b1_used: float) -> Event:
    """The ``b1-near-zero`` event of one run (assumption A3; both engines)."""
    return Event(k, int(run), "b1-near-zero",
                 f"{law}: |b1_hat| = {abs(b1_hat):.3g} too small or of the wrong sign (A3); used b1 = {b1_used:.3g}",
                 {"b1_hat": float(b1_hat), "b1_used": float(b1_used)})


def b1_events(changed: np.ndarray, ctx: StepContext, b1: np.ndarray, used: np.ndarray, law: str) -> list[Event]:
    """Events for runs where :func:`b1_guard` replaced b1_hat (assumption A3)."""
    return [b1_event(ctx.k, r, law, b1[r], used[r]) for r in np.flatnonzero(changed & ctx.active)]
