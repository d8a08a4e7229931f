"""Dual pole placement (chapter 6) and the plant/model dual law (section 3.2).

Registered names: ``dual-pole-placement`` and ``dual-plant-model``. Both take
their formulas from ``dualopt._generated`` (``dual_pole_placement``,
``closed_forms.plant_model``).
"""

from __future__ import annotations

import dataclasses
from typing import Any, cast

import numpy as np

from dualopt import solver as _solver
from dualopt.controllers.base import (ControlOutput, StepContext, b1_events, b1_guard, prediction_terms,
                                      projection_M)
from dualopt.controllers.certainty import PolePlacementDesign, pole_placement_affine
from dualopt import laws
from dualopt.controllers.dual import GEN, DualBase, _QuinticLaw, gen
from dualopt.errors import ConfigError
from dualopt.problem import StepProblem, quadratic_problem
from dualopt.registry import register_controller
from dualopt.result import Event
from dualopt.validate import positive_number

PP_ARGS = ("s1", "s0", "alpha", "lam", "M")


@register_controller("dual-pole-placement")
class DualPolePlacement(_QuinticLaw):
    """Dual adaptive pole placement for nonminimum-phase plants, (6.3)-(6.19).

    Each step: :math:`\\hat P, \\hat Q` from :math:`\\hat P\\hat B' + \\hat Q\\hat A = A^*`
    (6.9) by the Sylvester matrix (:mod:`dualopt.sylvester`); the affine part
    of (6.4'), :math:`\\hat P[\\hat y(k) - y^*] + \\hat Q u(k-1) = s_1 u + s_0`
    with :math:`s_1 = \\hat p_0\\hat b_1 + \\hat q_0`; then u(k-1) solves the
    stationarity quintic (6.8)

    .. math:: (M + u^2)^2 [s_1 u + s_0 + \\alpha u] - \\lambda u = 0

    between u_c (6.14) and u_l (6.16)-(6.19) (generated;
    :func:`dualopt.laws.dual_pole_placement_law`, shared with the compiled engine). Remark 1: where
    the Sylvester matrix is singular the previous (P, Q) is reused, the
    estimator is told to hold theta_hat (``hold_estimate``) and a
    ``sylvester-singular`` event is recorded; with no design yet u = 0, and
    the StepProblem records that u with status ``overridden``.
    ``s1 <= 0`` makes the printed bracket invalid (the generated bounds are
    valid for s1 > 0): the solver's global fallback and its event apply.
    ``alpha = lam = 0`` gives the CE law (6.10), u = u_c.

    Parameters
    ----------
    a_star : sequence
        A*(q^-1), ascending powers; default (1,) as in section 6.4.
    rcond_tol : float
        Singularity threshold of the Sylvester matrix (reciprocal condition).
    schedule, alpha, lam, ... :
        As for every dual law; section 6.4 uses ``schedule="6.37"``.
    """

    name = "dual-pole-placement"
    uses_M = True  # its learning term is the projection estimator's, M = 1 + z'z (3.22)
    module = "dual_pole_placement"
    args = PP_ARGS
    law = staticmethod(laws.dual_pole_placement_law)

    def __init__(self, a_star=(1.0,), rcond_tol: float = 1e-10, **kw):
        super().__init__(**kw)
        try:
            self.design = PolePlacementDesign(a_star, positive_number(rcond_tol, "rcond_tol"))
        except (TypeError, ValueError) as exc:
            if isinstance(exc, ConfigError):
                raise
            raise ConfigError("a_star", f"must be a sequence of numbers, got {a_star!r}") from None
        if self.design.a_star.size == 0 or not np.all(np.isfinite(self.design.a_star)):
            raise ConfigError("a_star", "needs at least one finite coefficient")

    def reset(self, R, n, m):
        super().reset(R, n, m)
        self.design.reset(R, n, m)

    def config(self):
        return {**super().config(), "a_star": self.design.a_star.tolist()}

    def _problem(self, params: dict, law: str | None = None, cost_mod: str | None = None, *, quintic=None,
                 bounds=None, k: int = -1) -> StepProblem:
        prob = super()._problem(params, law, cost_mod, quintic=quintic, bounds=bounds, k=k)
        return dataclasses.replace(prob, meta={"a_star": self.design.a_star.tolist()})

    def control(self, ctx: StepContext) -> ControlOutput:
        if self.design.P is None or self.design.P.shape[0] != ctx.R:
            self.design.reset(ctx.R, ctx.n, ctx.m)
        P, Q, singular, events = self.design.design(ctx, self.name)  # (6.9), Remark 1
        s1, s0 = pole_placement_affine(ctx, P, Q)  # (6.4'): S(u) = s1 u + s0
        M = projection_M(ctx)
        with np.errstate(all="ignore"):  # (6.14): the CE input u_c = -s0/s1, what schedule (6.21) weighs
            u_ce = np.asarray(gen(self.module).bounds(s1, s0, np.ones(ctx.R), np.zeros(ctx.R), M)[0], float)
        alpha, lam, wev = self.weights.evaluate(ctx, u_c=u_ce, law=self.name)
        events += wev
        params = {"s1": s1, "s0": s0, "alpha": alpha, "lam": lam, "M": M}
        _, prob, d = self._run_law(ctx, params)
        u, info, ev = self._record(ctx, prob, d)
        events += ev
        no_design = ~self.design.valid
        u = np.where(no_design, 0.0, u)  # Remark 1: no (P, Q) yet -> u = 0
        for key in ("u_c", "u_l"):
            info[key] = np.where(no_design, 0.0, info[key])
        # The problem records the u actually applied; its status says it is not the solver's.
        solved = cast(StepProblem, self.last_problem)  # set by _record just above
        status = np.where(no_design, np.int8(_solver.Status.OVERRIDDEN), cast(np.ndarray, solved.status)).astype(np.int8)
        self.last_problem = dataclasses.replace(solved, u=u, status=status)
        info["solver_status"] = status.astype(float)
        info.update({"alpha": alpha, "lam": lam, "p0": P[:, 0].copy(), "q0": Q[:, 0].copy(), "s1": s1})
        return ControlOutput(u=u, info=info, events=events, hold_estimate=singular)


#: the on-line tests, in the order of their codes in :func:`dualopt.laws.plant_model_switch`
ONLINE_TESTS = ("prediction-error", "parameter-change", "a-priori-error")


def stop_rule_event(k: int, r: int, law: str, y_p: float, delta: float) -> Event:
    """The ``stop-rule`` event of step viii), Fig. 3.2 (both engines)."""
    return Event(k, r, "stop-rule", f"{law}: y_p^2 = {y_p ** 2:.3g} < delta = {delta:g} "
                                    "(step viii of Fig. 3.2: the thesis ends the process here)",
                 {"y_p": y_p, "delta": delta})


def plant_model_nonfinite_event(k: int, r: int, law: str) -> Event:
    """(3.6) not finite: the law used (3.7) (both engines)."""
    return Event(k, r, "non-finite", f"{law}: (3.6) not finite; used (3.7)", {})
#: how the plant/model problem's second input is obtained from the first (for readers of ``last_problem``)
SECOND_STAGE = {"model": "(3.4) over u = u_p with u_m = u_m*(u_p) (dV/du_m = 0); its minimiser is u_p of (3.6)",
                "second_stage_ref": GEN + "closed_forms:plant_model_second_stage"}


@register_controller("dual-plant-model")
class DualPlantModel(DualBase):
    """Plant/model dual control of section 3.2, (3.1)-(3.6), Fig. 3.2.

    The controller runs its own model (3.3) with the current estimates,
    :math:`y_m(k) = \\hat C^T z_m(k-1) + \\hat b_1 u_m(k-1)`, and chooses the
    plant and model inputs (3.6) (generated ``closed_forms.plant_model``,
    which keeps y*; y* = 0 is the regulator of (3.4)). The weight lambda is
    switched by the on-line test of step iv) (Fig. 3.2), evaluated on the
    outputs just measured:

    * ``online_test="prediction-error"``: lambda = 1 if
      :math:`[y_p(k) - y_m(k)]^2 < \\epsilon` or :math:`y_p(k)^2 > 20`, else 0
      (step iv); Fig. 3.3's caption writes :math:`\\hat y_p` for y_m, which
      is ``"a-priori-error"`` (:math:`e(k)^2 < \\epsilon`);
    * ``online_test="parameter-change"``:
      :math:`\\|\\hat\\theta(k) - \\hat\\theta(k-1)\\|^2 < \\epsilon` or
      :math:`y_p(k)^2 > 20` (Fig. 3.4).

    lambda starts at 0 (step i). Step viii) (stop when
    :math:`y_p(k)^2 < \\delta`) is reported as one ``stop-rule`` event per run
    and the ``stop_rule`` info series; with ``stop_at_rule=True`` the run
    ends there (``ControlOutput.stop``), otherwise it goes on. Named assumption: the rule is armed only after
    :math:`y_p^2 \\ge \\delta` has been seen once (otherwise a zero initial
    state would stop at k = 1). ``model_init="plant"`` starts the model from
    the plant's initial regressor, ``"zero"`` from zeros.

    ``alpha`` must be > 0: with lambda = 0 and alpha = 0 the cost (3.4) has a
    continuum of minimisers (denominator of (3.6) vanishes).
    """

    name = "dual-plant-model"
    default_alpha = 0.1
    default_lam = 0.0

    def __init__(self, alpha=0.1, online_test: str = "prediction-error", eps: float = 1e-7,
                 y_limit: float = 20.0, delta: float = 1e-7, model_init: str = "plant",
                 b1_min: float = 1e-6, b1_sign: float | None = None, schedule: str = "constant",
                 stop_at_rule: bool = False):
        super().__init__(alpha=alpha, lam=0.0, schedule=schedule, b1_min=b1_min, b1_sign=b1_sign)
        if not isinstance(stop_at_rule, bool):
            raise ConfigError("stop_at_rule", f"must be true or false, got {stop_at_rule!r}")
        self.stop_at_rule = stop_at_rule
        if not callable(self.weights.alpha) and self.weights.alpha <= 0:
            raise ConfigError("alpha", "must be > 0 for dual-plant-model (lambda = 0 makes (3.4) singular "
                                       "at alpha = 0)")
        if online_test not in ONLINE_TESTS:
            raise ConfigError("online_test", f"unknown test {online_test!r}; known: {', '.join(ONLINE_TESTS)}")
        self.online_test = online_test
        self.eps = positive_number(eps, "eps")
        self.y_limit = positive_number(y_limit, "y_limit")
        self.delta = positive_number(delta, "delta")
        if model_init not in ("plant", "zero"):
            raise ConfigError("model_init", f"must be 'plant' or 'zero', got {model_init!r}")
        self.model_init = model_init
        self._state: Any = None  # the model's state, a dict made by _init_state at the first step

    def config(self):
        return {"name": self.name, **self.weights.config(), "online_test": self.online_test, "eps": self.eps,
                "y_limit": self.y_limit, "delta": self.delta, "model_init": self.model_init,
                "b1_min": self.b1_min, "b1_sign": self.b1_sign, "stop_at_rule": self.stop_at_rule}

    def reset(self, R, n, m):
        super().reset(R, n, m)
        self._state = None

    def _init_state(self, ctx):
        R, n, m = ctx.R, ctx.n, ctx.m
        if self.model_init == "plant":
            y_m = ctx.y_hist[:, :n].copy()
            u_m = ctx.u_hist[:, : max(m - 1, 0)].copy()
        else:
            y_m = np.zeros((R, n))
            u_m = np.zeros((R, max(m - 1, 0)))
        self._state = {"y_m_hist": y_m, "u_m_hist": u_m, "y_m_last": None, "theta_prev": None,
                       "lam": np.zeros(R), "armed": np.zeros(R, bool), "stopped": np.zeros(R, bool)}

    def control(self, ctx: StepContext) -> ControlOutput:
        if self._state is None or self._state["lam"].shape[0] != ctx.R:
            self._init_state(ctx)
        st = self._state
        events: list[Event] = []
        hit_now = np.zeros(ctx.R, bool)
        y_p = ctx.y_hist[:, 0]  # y_p(k-1), just measured
        # Steps iv) and viii): on-line test and stop rule on the outputs just measured (lambda for this step).
        if st["y_m_last"] is not None:
            st["lam"], st["armed"], hit, st["stopped"] = laws.plant_model_switch(
                ONLINE_TESTS.index(self.online_test), y_p, st["y_m_last"], np.asarray(ctx.e_prev, float),
                ctx.theta_hat, st["theta_prev"], self.eps, self.y_limit, self.delta, st["armed"], st["stopped"])
            for r in np.flatnonzero(hit & ctx.active):
                events.append(stop_rule_event(ctx.k, int(r), self.name, float(y_p[r]), self.delta))
            hit_now = hit
        lam = st["lam"].copy()
        alpha, _, wev = self.weights.evaluate(ctx, law=self.name)
        events += wev
        b1_hat, free_err = prediction_terms(ctx)
        b1, changed = b1_guard(b1_hat, self.b1_sign, self.b1_min)
        events += b1_events(changed, ctx, b1_hat, b1, self.name)
        C = np.delete(ctx.theta_hat, ctx.n, axis=1)
        z_m = np.concatenate([st["y_m_hist"], st["u_m_hist"]], axis=1)
        Cz_p = free_err + ctx.y_ref  # C_hat' z_p(k-1)
        Cz_m = np.einsum("rp,rp->r", C, z_m)  # C_hat' z_m(k-1)
        with np.errstate(all="ignore"):
            u_p, u_m, bad, u_w, y_m_new, q2, q1, q0 = laws.plant_model_law(  # (3.4)-(3.6)
                b1, b1_hat, free_err, Cz_p, Cz_m, ctx.y_ref, alpha, lam)
        for r in np.flatnonzero(bad & ctx.active):
            events.append(plant_model_nonfinite_event(ctx.k, int(r), self.name))
        # Model step (3.3) with theta_hat(k-1): y_m(k).
        st["y_m_last"] = y_m_new
        if ctx.n:
            st["y_m_hist"] = np.concatenate([y_m_new[:, None], st["y_m_hist"][:, :-1]], axis=1)
        if st["u_m_hist"].shape[1]:
            st["u_m_hist"] = np.concatenate([u_m[:, None], st["u_m_hist"][:, :-1]], axis=1)
        st["theta_prev"] = ctx.theta_hat.copy()
        R = ctx.R
        status = np.where(bad, _solver.Status.NON_FINITE, _solver.Status.CONVERGED).astype(float)
        info = {"alpha": alpha, "lam": lam, "u_m": u_m, "y_m": y_m_new, "u_c": u_w, "u_l": np.full(R, np.nan),
                "solver_status": status, "iterations": np.zeros(R), "stop_rule": st["stopped"].astype(float)}
        # (3.6) chooses two inputs; the problem is (3.4) over the applied u_p, u_m at its second stage
        self.last_problem = quadratic_problem(self.name, ctx.k, q2, q1, q0, u_p, meta=dict(SECOND_STAGE),
                                              status=status.astype(np.int8))
        return ControlOutput(u=u_p, info=info, events=events, stop=hit_now if self.stop_at_rule else None)
