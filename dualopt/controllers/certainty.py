"""Certainty-equivalence controllers of chapters 2, 3 and 5.

The closed-form laws come from ``dualopt._generated.closed_forms`` (derived
by sympy from their costs in ``derive/``); this module only assembles their
inputs from the per-step context.

``str``, ``one-step-ahead`` / ``certainty-equivalence`` and ``cautious`` are
minimisers of convex quadratics :math:`V = q_2u^2 + q_1u + q_0` (generated QP
forms ``weighted_one_step_quadratic`` (3.7)/(3.41), (3.12) = (3.7) at
alpha = 0, ``cautious_quadratic`` (5.3)). They accept an input bound
``u_max`` (the constrained minimiser of a convex quadratic is the closed form
clipped, :func:`dualopt.problem.quadratic_minimiser`) and expose the step's
problem as ``last_problem`` (:func:`dualopt.problem.quadratic_problem`, the
helper the closed-form dual laws use), so the cross-check solves what the law
solved.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dualopt import laws
from dualopt.controllers.base import (
    ControlOutput,
    Controller,
    StepContext,
    b1_events,
    check_weight,
    ls_terms,
    prediction_terms,
    weight_value,
)
from dualopt.errors import ConfigError
from dualopt.problem import StepProblem, quadratic_problem
from dualopt.registry import register_controller
from dualopt.result import Event
from dualopt.sylvester import keep_design, solve_pole_placement
from dualopt.validate import b1_sign_value, positive_number


def _sign_code(b1_sign) -> float:
    """b1_sign as the elementwise A3 guard takes it (0 = the estimate's own sign)."""
    return 0.0 if b1_sign is None else float(b1_sign)


def _box(u_max) -> float:
    return 0.0 if u_max is None else float(u_max)


def _u_max(value) -> float | None:
    """``u_max``: None or a finite number > 0 (ConfigError naming ``u_max`` otherwise)."""
    if value is None:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError("u_max", f"must be a positive number or None, got {value!r}") from None
    if isinstance(value, bool) or not np.isfinite(v) or v <= 0:
        raise ConfigError("u_max", f"must be a finite positive number or None, got {value!r}")
    return v


class _QuadraticCE(Controller):
    """A certainty-equivalence law minimising a convex quadratic (optionally on |u| <= u_max)."""

    u_max: float | None = None
    last_problem: StepProblem | None = None

    def get_last_problem(self) -> StepProblem | None:
        """The StepProblem of the last call of :meth:`control`."""
        return self.last_problem

    def _record(self, ctx: StepContext, q, u, model: str) -> np.ndarray:
        """u (already the box minimiser of q, :mod:`dualopt.laws`) as (R,); records ``last_problem``."""
        q2, q1, q0 = (np.broadcast_to(np.asarray(x, float), (ctx.R,)) for x in q)
        u = np.broadcast_to(np.asarray(u, float), (ctx.R,)).copy()
        self.last_problem = quadratic_problem(self.name, ctx.k, q2, q1, q0, u, {"model": model}, u_max=self.u_max)
        return u


@register_controller("str")
class WeightedOneStepAhead(_QuadraticCE):
    """Weighted one-step-ahead self-tuning regulator (3.7)/(3.41).

    Minimises :math:`[\\hat y(k) - y^*(k)]^2 + \\alpha u(k-1)^2`, giving

    .. math::  u(k-1) = -\\frac{\\hat b_1[\\hat C^T z(k-1) - y^*(k)]}{\\hat b_1^2 + \\alpha}  \\quad (3.41)

    With ``alpha = 0`` this is the one-step-ahead law (3.10), which divides
    by b1_hat; then the A3 guard (``b1_min``, ``b1_sign``) applies.

    ``u_max``: input bound |u(k-1)| <= u_max; u is (3.41) clipped, the
    constrained minimiser of the convex quadratic (3.7). ``last_problem``
    is that quadratic (:func:`dualopt.problem.quadratic_problem`).
    """

    name = "str"

    def __init__(self, alpha=0.1, b1_min: float = 1e-6, b1_sign: float | None = None, u_max: float | None = None):
        self.alpha = check_weight(alpha, "alpha")
        self.b1_min = positive_number(b1_min, "b1_min")
        self.b1_sign = b1_sign_value(b1_sign)
        self.u_max = _u_max(u_max)
        self.last_problem = None

    def control(self, ctx: StepContext) -> ControlOutput:
        b1, free_err = prediction_terms(ctx)
        alpha, events = weight_value(self.alpha, ctx, "alpha", self.name)
        with np.errstate(all="ignore"):
            u, used, changed, *q = laws.str_law(b1, free_err, alpha, _sign_code(self.b1_sign), self.b1_min,
                                                self.u_max is not None, _box(self.u_max))  # (3.41), (3.7)
        events += b1_events(np.broadcast_to(changed, (ctx.R,)), ctx, b1, np.broadcast_to(used, (ctx.R,)), self.name)
        u = self._record(ctx, q, u, "(3.7)/(3.41) QP form")
        return ControlOutput(u=u, info={"alpha": alpha}, events=events)

    def config(self):
        return {"name": self.name, "alpha": _cfg_weight(self.alpha), "b1_min": self.b1_min, "u_max": self.u_max}


@register_controller("one-step-ahead")
class OneStepAhead(_QuadraticCE):
    """One-step-ahead control (2.15)/(3.10)/(3.12), certainty equivalence (5.4).

    .. math::  u(k-1) = -\\frac{1}{\\hat b_1}[\\hat C^T z(k-1) - y^*(k)]  \\quad (3.12)

    b1_hat is kept away from zero with the sign known by assumption A3
    (``b1_sign``; default: the sign of the current estimate).

    ``u_max``: input bound |u(k-1)| <= u_max. (3.12) is the minimiser of
    :math:`[\\hat y(k) - y^*(k)]^2` = (3.7) at alpha = 0, a convex quadratic
    (:math:`q_2 = \\hat b_1^2 > 0`), so the bounded law is (3.12) clipped
    (the output then cannot reach y*(k) in one step). ``last_problem`` is
    that quadratic.
    """

    name = "one-step-ahead"

    def __init__(self, b1_min: float = 1e-6, b1_sign: float | None = None, u_max: float | None = None):
        self.b1_min = positive_number(b1_min, "b1_min")
        self.b1_sign = b1_sign_value(b1_sign)
        self.u_max = _u_max(u_max)
        self.last_problem = None

    def control(self, ctx):
        b1, free_err = prediction_terms(ctx)
        with np.errstate(all="ignore"):
            u, used, changed, *q = laws.one_step_ahead_law(b1, free_err, _sign_code(self.b1_sign), self.b1_min,
                                                           self.u_max is not None, _box(self.u_max))  # (3.12)
        u = self._record(ctx, q, u, "(3.12) = (3.7) at alpha = 0, QP form")
        return ControlOutput(u=u, events=b1_events(np.broadcast_to(changed, (ctx.R,)), ctx, b1,
                                                   np.broadcast_to(used, (ctx.R,)), self.name))

    def config(self):
        return {"name": self.name, "b1_min": self.b1_min, "b1_sign": self.b1_sign, "u_max": self.u_max}


register_controller("certainty-equivalence")(OneStepAhead)


def cautious_nonfinite_event(k: int, r: int, b1: float, P_bb: float) -> Event:
    """The cautious law's ``non-finite`` event: (5.3) is not finite, u = 0 (both engines)."""
    return Event(k, r, "non-finite", f"cautious: (5.3) not finite (b1_hat = {b1:.3g}, P_bb = {P_bb:.3g}); used u = 0",
                 {"b1_hat": b1, "P_bb": P_bb})


@register_controller("cautious")
class Cautious(_QuadraticCE):
    """Cautious control (5.3): minimiser of the expected tracking error.

    .. math::  u_{cau}(k-1) = -\\frac{\\hat b_1[\\hat C^T z - y^*] + P_{bc}^T z}{\\hat b_1^2 + P_{bb}}

    (5.3) is printed for regulation (y* = 0); the derived law keeps y*.
    Needs a least-squares estimator (P). ``u_max``: input bound; u is (5.3)
    clipped, the constrained minimiser of its convex quadratic
    (:math:`q_2 = \\hat b_1^2 + P_{bb} > 0`). ``last_problem`` is that quadratic.
    Where :math:`\\hat b_1^2 + P_{bb} = 0` (e.g. a known b1 = 0) (5.3) is 0/0 and
    the cost flat in u: u = 0 (on the box: the box rule's end), with a ``non-finite``
    event (:func:`cautious_nonfinite_event`), on both engines.
    """

    name = "cautious"
    requires_P = True

    def __init__(self, u_max: float | None = None):
        self.u_max = _u_max(u_max)
        self.last_problem = None

    def control(self, ctx):
        b1, free_err = prediction_terms(ctx)
        with np.errstate(all="ignore"):  # an overflowing P (inf) is the closed loop's recorded event, not a warning
            P_bb, Pbc_z, zPccz = ls_terms(ctx)  # (5.6b)
            u, bad, *q = laws.cautious_law(b1, free_err, P_bb, Pbc_z, zPccz, self.u_max is not None,
                                           _box(self.u_max))  # (5.3)
        bad = np.broadcast_to(bad, (ctx.R,))
        events = [cautious_nonfinite_event(ctx.k, int(r), float(np.broadcast_to(b1, (ctx.R,))[r]),
                                           float(np.broadcast_to(P_bb, (ctx.R,))[r]))
                  for r in np.flatnonzero(bad & ctx.active)]
        return ControlOutput(u=self._record(ctx, q, u, "(5.3) QP form"), events=events)

    def config(self):
        return {"name": self.name, "u_max": self.u_max}


@register_controller("model-reference")
class ModelReference(Controller):
    """Model reference adaptive control (2.16)-(2.20) for the one-step delay plant.

    The reference model :math:`E(q^{-1})y_m(k) = q^{-1}H(q^{-1})r(k)` (2.16)
    defines the desired output; the loop's reference signal is ``r``. With
    delay one, (2.18)-(2.20) reduce to choosing u(k-1) so that the
    prediction :math:`\\hat y(k)` equals the model output

    .. math::  y_m(k) = \\frac{1}{e_0}\\Big[\\sum_j h_j r(k-1-j) - \\sum_{i\\ge1} e_i y(k-i)\\Big],

    i.e. :math:`E\\,\\hat y(k) = H r(k-1)` (2.20) with the measured past
    outputs, then the one-step-ahead law (3.12) toward y_m(k).

    Parameters
    ----------
    E, H : sequences
        Coefficients of E(q^-1) (stable, e0 != 0) and H(q^-1), ascending powers.
    """

    name = "model-reference"

    def __init__(self, E=(1.0, -0.5), H=(0.5,), b1_min: float = 1e-6, b1_sign: float | None = None):
        self.E = np.atleast_1d(np.asarray(E, dtype=float))
        self.H = np.atleast_1d(np.asarray(H, dtype=float))
        if self.E.size == 0 or self.E[0] == 0 or not np.all(np.isfinite(self.E)):
            raise ConfigError("E", "needs finite coefficients with e0 != 0")
        # E(q^-1) = e0 + e1 q^-1 + ...: its poles are the roots of e0 z^j + e1 z^(j-1) + ...
        roots_q = np.roots(self.E) if self.E.size > 1 else np.array([])
        if np.any(np.abs(roots_q) >= 1):
            raise ConfigError("E", f"E(q^-1) must be stable (2.17); poles at {roots_q.tolist()}")
        if not np.all(np.isfinite(self.H)):
            raise ConfigError("H", "must be finite")
        self.b1_min = positive_number(b1_min, "b1_min")
        self.b1_sign = b1_sign_value(b1_sign)

    def model_output(self, ctx: StepContext) -> np.ndarray:
        """y_m(k) from (2.16) with the past measured outputs (2.20)."""
        r_past = np.concatenate([ctx.y_ref_hist, np.zeros((ctx.R, max(0, self.H.size - ctx.y_ref_hist.shape[1])))],
                                axis=1)
        y_past = np.concatenate([ctx.y_hist, np.zeros((ctx.R, max(0, self.E.size - 1 - ctx.y_hist.shape[1])))],
                                axis=1)
        num = r_past[:, : self.H.size] @ self.H - y_past[:, : self.E.size - 1] @ self.E[1:]
        return num / self.E[0]

    def control(self, ctx):
        b1, free_err = prediction_terms(ctx)
        y_m = self.model_output(ctx)
        with np.errstate(all="ignore"):
            u, used, changed = laws.model_reference_law(b1, free_err, ctx.y_ref, y_m, _sign_code(self.b1_sign),
                                                        self.b1_min)  # (2.20) via (3.12)
        used, changed = (np.broadcast_to(x, (ctx.R,)) for x in (used, changed))
        return ControlOutput(u=np.broadcast_to(u, (ctx.R,)).astype(float), info={"y_model": y_m},
                             events=b1_events(changed, ctx, b1, used, self.name))

    def config(self):
        return {"name": self.name, "E": self.E.tolist(), "H": self.H.tolist()}


def pole_placement_affine(ctx: StepContext, P: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(s1, s0)`` with :math:`P[\\hat y(k) - y^*(k)] + Q u(k-1) = s_1 u(k-1) + s_0` (6.4'), (6.10).

    :func:`dualopt.laws.pole_placement_affine_core` on the context's histories.
    """
    b1, free_err = prediction_terms(ctx)
    n_p, n_q = P.shape[1], Q.shape[1]
    past_err = ctx.y_hist[:, : n_p - 1] - ctx.y_ref_hist[:, : n_p - 1]
    return laws.pole_placement_affine_core(P, Q, b1, free_err, past_err, ctx.u_hist[:, : n_q - 1])


def sylvester_event(k: int, r: int, law: str, theta_hat, rcond: float, reused: bool) -> Event:
    """The ``sylvester-singular`` event of Remark 1, ch. 6 (both engines)."""
    return Event(k, r, "sylvester-singular",
                 f"{law}: Sylvester matrix of theta_hat singular (rcond {rcond:.2e}); "
                 + ("previous P, Q reused" if reused else "no design yet, u = 0")
                 + ", theta_hat held (Remark 1, ch. 6)",
                 {"theta_hat": [float(x) for x in theta_hat], "rcond": float(rcond)})


def pole_placement_degenerate_event(k: int, r: int, s1: float) -> Event:
    """The ``pole-placement-degenerate`` event: (6.10) has no solution (both engines)."""
    return Event(k, r, "pole-placement-degenerate", f"p0 b1_hat + q0 = {s1:.3g}: (6.10) has no solution, u = 0", {})


class PolePlacementDesign:
    """Per-step solve of (6.9) with Remark 1 of ch. 6 (shared by CE and dual laws).

    Keeps the last nonsingular (P, Q) per run (:func:`dualopt.sylvester.keep_design`). Where the
    Sylvester matrix of the current estimate is singular (common factor of A_hat and B_hat'),
    the previous design is reused and the estimator is told to hold
    theta_hat(k) = theta_hat(k-1) (Remark 1), with an event.
    """

    def __init__(self, a_star, rcond_tol: float = 1e-10):
        self.a_star = np.atleast_1d(np.asarray(a_star, dtype=float))
        self.rcond_tol = float(rcond_tol)
        self.P: Any = None  # (R, n) and (R, m) once reset() has run
        self.Q: Any = None

    def reset(self, R, n, m):
        """No design yet for R runs: (P, Q) zero; A* must have degree <= n + m - 1."""
        if self.a_star.size > n + m:
            raise ConfigError("a_star", f"degree of A* must be <= n + m - 1 = {n + m - 1}")
        self.P = np.zeros((R, n))
        self.Q = np.zeros((R, m))
        self.valid = np.zeros(R, bool)

    def rhs(self, n: int, m: int) -> np.ndarray:
        """A* padded to n + m coefficients (the right side of (6.9))."""
        out = np.zeros(n + m)
        out[: self.a_star.size] = self.a_star
        return out

    def design(self, ctx: StepContext, law: str):
        """``(P, Q, singular, events)`` of (6.9) for every run; a singular run keeps its last (P, Q)."""
        sol = solve_pole_placement(ctx.theta_hat, ctx.n, ctx.m, self.a_star, self.rcond_tol)
        x = np.concatenate([sol.Q, sol.P], axis=1)
        self.valid = keep_design(sol.singular, x, self.P, self.Q, self.valid)
        events = [sylvester_event(ctx.k, int(r), law, ctx.theta_hat[r], sol.rcond[r], bool(self.valid[r]))
                  for r in np.flatnonzero(sol.singular & ctx.active)]
        return self.P, self.Q, sol.singular, events


@register_controller("pole-placement")
class PolePlacement(Controller):
    """Adaptive pole placement (2.22)-(2.26), in the form (6.9)-(6.10).

    Each step solves :math:`\\hat P\\hat B' + \\hat Q\\hat A = A^*` (6.9)
    through the Sylvester matrix and applies
    :math:`\\hat P[\\hat y(k) - y^*(k)] + \\hat Q u(k-1) = 0` (6.10), solved
    for u(k-1) (a linear equation :math:`s_1 u + s_0 = 0`,
    :func:`dualopt.laws.pole_placement_law`). A zero s1
    (p0 b1_hat + q0 = 0) is an event and u = 0.

    Parameters
    ----------
    a_star : sequence
        A*(q^-1), ascending powers; default 1 (deadbeat, section 6.4).
    """

    name = "pole-placement"

    def __init__(self, a_star=(1.0,), rcond_tol: float = 1e-10):
        self.design = PolePlacementDesign(a_star, rcond_tol)

    def reset(self, R, n, m):
        super().reset(R, n, m)
        self.design.reset(R, n, m)

    def control(self, ctx):
        P, Q, singular, events = self.design.design(ctx, self.name)
        s1, s0 = pole_placement_affine(ctx, P, Q)
        with np.errstate(all="ignore"):
            u, degenerate = laws.pole_placement_law(s1, s0, self.design.valid)  # (6.10)
        for r in np.flatnonzero(degenerate & ctx.active):
            events.append(pole_placement_degenerate_event(ctx.k, int(r), s1[r]))
        return ControlOutput(u=u, info={"p0": P[:, 0].copy(), "q0": Q[:, 0].copy()}, events=events,
                             hold_estimate=singular)

    def config(self):
        return {"name": self.name, "a_star": self.design.a_star.tolist()}


def _cfg_weight(w):
    return getattr(w, "description", "callable") if callable(w) else w
