"""The dual control laws of chapters 3, 5 and 6 on the generated code.

Every law here takes its cost, stationarity polynomial, bounds or closed form
from ``dualopt._generated`` (derived by sympy in ``derive/``); this module only
assembles the per-step inputs, builds the :class:`dualopt.problem.StepProblem`
and hands it to the bracketing solver of :mod:`dualopt.solver`.

Registered names: ``dual-projection`` (3.14)-(3.22), ``dual-ls``
(3.32)/(5.11)-(5.18), ``dual-gain`` (3.35), ``dual-taylor`` (3.23)-(3.25),
``dual-minmax`` (3.26)-(3.29), ``goodwin`` (5.7), ``wittenmark`` (5.8),
``padilla`` (5.10); ``dual-pole-placement`` (ch. 6) and ``dual-plant-model``
(section 3.2) live in :mod:`dualopt.controllers.dual_pp`.

Common keyword configuration of the numerically solved laws:

alpha, lam : float or callable
    Weights (gains of the schedule for non-constant schedules).
schedule : {"constant", "4.6", "4.28", "6.21", "6.37"}
    See :mod:`dualopt.weights`.
method : {"chandrupatla", "bisect", "newton"}
    Bracketing solver (bisection is Fig. 3.6).
xtol, rtol, maxiter :
    Stopping rule |hi - lo| <= xtol + rtol |u| (see :mod:`dualopt.solver`).
u_max : float, optional
    Input bound |u(k-1)| <= u_max (constrained minimiser).
policy : {"bracket", "global"}
    ``"bracket"`` (the thesis): the root between the Lemma-1 bounds;
    ``"global"``: always the global minimiser over the quintic's real roots.
verify_global : bool
    Also compute the global minimiser each step and record a
    ``bracket-not-global`` event where the bracketed root has a higher cost
    (a counterexample to "one and only one solution" of Lemma 1).
b1_min, b1_sign :
    Assumption A3: |b1_hat| is kept >= b1_min with the known sign
    (:func:`dualopt.controllers.base.b1_guard`), with a ``b1-near-zero`` event.
"""

from __future__ import annotations

import dataclasses
import importlib

from typing import Any, cast

import numpy as np

from dualopt import solver as _solver
from dualopt.controllers.base import (
    ControlOutput,
    Controller,
    StepContext,
    b1_events,
    b1_guard,
    ls_terms,
    prediction_terms,
    projection_M,
)
from dualopt import laws
from dualopt.decision import DecideOptions, StepDecision, decision_events, decision_of
from dualopt.errors import ConfigError
from dualopt.problem import StepProblem, quadratic_cost, quadratic_problem
from dualopt.registry import register_controller
from dualopt.result import Event
from dualopt.validate import b1_sign_value, positive_number
from dualopt.weights import Weights

GEN = "dualopt._generated."
PROJ_ARGS = ("b1", "free_err", "alpha", "lam", "M")
LS_ARGS = ("b1", "free_err", "alpha", "lam", "P_bb", "Pbc_z", "zPccz")
POLICIES = ("bracket", "global")


def gen(module: str):
    """The generated module ``dualopt._generated.<module>`` (imported lazily)."""
    return importlib.import_module(GEN + module)


# ------------------------------------------------------------------ validation
def _int_positive(value, field: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
        raise ConfigError(field, f"must be a positive integer, got {value!r}")
    return int(value)


def _choice(value, field: str, choices) -> str:
    if value not in choices:
        raise ConfigError(field, f"unknown value {value!r}; known: {', '.join(choices)}")
    return value


def _outputs_and_events(law, ctx: StepContext, values) -> tuple[dict, list[Event]]:
    """A law's outputs by name (``law.OUTPUTS``, (R,) each) and the events of the runs its
    ``EVENT_FLAGS`` mark, from ``law.step_events`` (the same function the compiled engine's rows use)."""
    v = {name: np.broadcast_to(np.asarray(x, float), (ctx.R,)) for name, x in zip(law.OUTPUTS, values)}
    flagged = np.zeros(ctx.R, bool)
    for name in law.EVENT_FLAGS:
        flagged |= v[name] != 0
    events = []
    for r in np.flatnonzero(flagged & ctx.active):
        events += law.step_events(ctx.k, int(r), {name: float(x[r]) for name, x in v.items()})
    return v, events


# ------------------------------------------------------------------ base
class DualBase(Controller):
    """Shared configuration and helpers of the dual laws (see the module docstring)."""

    name = "dual"
    default_alpha = 0.1
    default_lam = 1.0

    def __init__(self, alpha=None, lam=None, schedule: str = "constant", method: str = "chandrupatla",
                 xtol: float = 1e-12, rtol: float = 4 * np.finfo(float).eps, maxiter: int = 200,
                 u_max: float | None = None, policy: str = "bracket", verify_global: bool = False,
                 b1_min: float = 1e-6, b1_sign: float | None = None):
        self.weights = Weights(schedule, self.default_alpha if alpha is None else alpha,
                               self.default_lam if lam is None else lam)
        self.method = _choice(method, "method", _solver.METHODS)
        self.xtol = positive_number(xtol, "xtol")
        self.rtol = positive_number(rtol, "rtol", allow_zero=True)
        self.maxiter = _int_positive(maxiter, "maxiter")
        self.u_max = positive_number(u_max, "u_max", allow_none=True)
        self.policy = _choice(policy, "policy", POLICIES)
        if not isinstance(verify_global, (bool, np.bool_)):
            raise ConfigError("verify_global", f"must be true or false, got {verify_global!r}")
        self.verify_global = bool(verify_global)
        self.b1_min = positive_number(b1_min, "b1_min")
        self.b1_sign = b1_sign_value(b1_sign)
        self.last_problem: StepProblem | None = None

    # -- helpers ------------------------------------------------------------
    def config(self) -> dict:
        return {"name": self.name, **self.weights.config(), "method": self.method, "xtol": self.xtol,
                "rtol": self.rtol, "maxiter": self.maxiter, "u_max": self.u_max, "policy": self.policy,
                "verify_global": self.verify_global, "b1_min": self.b1_min, "b1_sign": self.b1_sign}

    def get_last_problem(self) -> StepProblem | None:
        """The StepProblem solved at the last call of :meth:`control`."""
        return self.last_problem

    def _b1(self, ctx: StepContext):
        """``(b1_used, free_err, events)``: A3 guard applied to b1_hat (3.15)."""
        b1_hat, free_err = prediction_terms(ctx)
        used, changed = b1_guard(b1_hat, self.b1_sign, self.b1_min)
        return used, free_err, b1_events(changed, ctx, b1_hat, used, self.name)

    def _weights(self, ctx, b1, free_err):
        u_ce = gen("closed_forms").one_step_ahead(b1, free_err) if self.weights.schedule == "6.21" else None
        return self.weights.evaluate(ctx, u_c=u_ce, law=self.name)

    def options(self) -> DecideOptions:
        """How this law's u is chosen (:func:`dualopt.decision.decide`)."""
        return DecideOptions(method=self.method, xtol=self.xtol, rtol=self.rtol, maxiter=self.maxiter,
                             u_max=self.u_max, policy=self.policy, verify_global=self.verify_global)

    def _record(self, ctx: StepContext, prob: StepProblem, d: StepDecision) -> tuple[np.ndarray, dict, list[Event]]:
        """Events and info of a decision; keeps :attr:`last_problem` (solved copy) and :attr:`last_decision`."""
        events = decision_events(prob, d, ctx.active, self.verify_global)
        self.last_problem = dataclasses.replace(prob, u=d.u, status=d.status)
        self.last_decision = d
        info = {
            "u_c": prob.bounds[0], "u_l": prob.bounds[1], "solver_status": d.status.astype(float),
            "iterations": d.iterations.astype(float), "bracket_valid": d.bracket_valid.astype(float),
        }
        return d.u, info, events


class _QuinticLaw(DualBase):
    """A law whose stationarity is a quintic with generated bounds (projection, LS)."""

    module = ""
    args: tuple = ()
    bound_names = ("u_c", "u_l")
    requires_P = False
    #: the elementwise step of the law (:mod:`dualopt.laws`), shared with the compiled engine
    law: Any = None  # staticmethod(the law's step), set by each subclass
    has_d2cost = True

    def _params(self, ctx, b1, free_err, alpha, lam) -> dict:
        raise NotImplementedError

    def _problem(self, params: dict, law: str | None = None, cost_mod: str | None = None, *, quintic=None,
                 bounds=None, k: int = -1) -> StepProblem:
        """The law's StepProblem; ``quintic`` / ``bounds`` when already evaluated (else from the generated module)."""
        a = [params[k] for k in self.args]
        if quintic is None or bounds is None:
            mod = gen(self.module)
            with np.errstate(all="ignore"):
                quintic = np.asarray(mod.quintic(*a), dtype=float)
                bounds = mod.bounds(*a)
        R = a[0].shape[0]
        cm = GEN + (cost_mod or self.module)
        return StepProblem(
            law=law or self.name, cost_ref=cm + ":cost", dcost_ref=cm + ":dcost",
            d2cost_ref=cm + ":d2cost" if hasattr(importlib.import_module(cm), "d2cost") else None,
            param_names=self.args, params=params, quintic=np.broadcast_to(quintic, (R, 6)),
            bounds=tuple(np.broadcast_to(np.asarray(x, float), (R,)) for x in bounds),
            bound_names=self.bound_names, k=k, u_max=self.u_max)

    def _run_law(self, ctx: StepContext, params: dict):
        """The law's elementwise step on the batch: ``(outputs, StepProblem, StepDecision)``."""
        o = self.options()
        method = "chandrupatla" if (o.method == "newton" and not self.has_d2cost) else o.method
        with np.errstate(all="ignore"):
            out = self.law(*[params[k] for k in self.args], _solver.METHOD_CODES[method], o.xtol, o.rtol,
                           o.maxiter, o.u_max is not None, 0.0 if o.u_max is None else float(o.u_max),
                           o.policy == "global", o.verify_global, o.roundoff_tol)
        lo, hi, coeffs = (np.broadcast_to(x, (ctx.R,) + np.shape(x)[1:]) for x in out[8:11])
        prob = self._problem(params, quintic=coeffs, bounds=(lo, hi), k=ctx.k)
        return out, prob, decision_of(out, ctx.R, o.policy, method)

    def control(self, ctx: StepContext) -> ControlOutput:
        b1, free_err, events = self._b1(ctx)
        alpha, lam, wev = self._weights(ctx, b1, free_err)
        events += wev
        params = self._params(ctx, b1, free_err, alpha, lam)
        _, prob, d = self._run_law(ctx, params)
        u, info, ev = self._record(ctx, prob, d)
        events += ev
        info.update({"alpha": alpha, "lam": lam})
        return ControlOutput(u=u, info=info, events=events)


@register_controller("dual-projection")
class DualProjection(_QuinticLaw):
    """Dual control with the projection estimator, (3.14)-(3.22) / (4.4)-(4.11).

    Minimises

    .. math:: V(k) = [\\hat y(k) - y^*(k)]^2 + \\lambda [1 + h^T h]^{-1}
              + \\alpha u(k-1)^2 \\quad (3.14)-(3.16)

    by solving the stationarity quintic (3.22)/(4.9) between the bounds
    u_c (4.10) and u_l (4.11) of Lemma 1 (Fig. 3.6 / a safeguarded method).
    With ``lam = 0`` V is quadratic and u is the weighted one-step-ahead
    law (3.7) (for ``alpha = 0`` the one-step-ahead law (3.12)). With
    ``alpha = 0 < lam`` the printed bound u_l is infinite (the limit of
    (4.11)): the bracket is the half-line beyond u_c, whose minimiser is the
    global one (:func:`dualopt.solver.solve_core`; status converged, no event).
    """

    name = "dual-projection"
    uses_M = True  # its learning term is the projection estimator's, M = 1 + z'z (3.22)
    module = "dual_projection"
    args = PROJ_ARGS
    law = staticmethod(laws.dual_projection_law)

    def _params(self, ctx, b1, free_err, alpha, lam):
        M = projection_M(ctx)  # M = 1 + z'z (3.22)
        return {"b1": b1, "free_err": free_err, "alpha": alpha, "lam": lam, "M": M}


@register_controller("dual-ls")
class DualLS(_QuinticLaw):
    """Dual control with least squares, (3.32), (5.11)-(5.18).

    .. math:: V(k) = [\\hat y(k) - y^*(k)]^2 + \\alpha u(k-1)^2
              + \\frac{\\lambda}{1 + h^T(k-1)P(k-1)h(k-1)} \\quad (5.11)

    Stationarity quintic (5.13) solved between u_pol (5.15) and u_zero
    (5.18). Needs a least-squares estimator (``ctx.P``). ``lam = 0``: (3.7).
    """

    name = "dual-ls"
    module = "dual_ls"
    args = LS_ARGS
    law = staticmethod(laws.dual_ls_law)
    bound_names = ("u_pol", "u_zero")
    requires_P = True

    def _params(self, ctx, b1, free_err, alpha, lam):
        P_bb, Pbc_z, zPccz = ls_terms(ctx)  # (5.6b)
        return {"b1": b1, "free_err": free_err, "alpha": alpha, "lam": lam, "P_bb": P_bb, "Pbc_z": Pbc_z,
                "zPccz": zPccz}


@register_controller("dual-gain")
class DualGain(DualBase):
    """Correction-gain dual control (3.34)-(3.35).

    .. math:: V(k) = [\\hat y(k) - y^*(k)]^2 + \\alpha u^2 + \\lambda \\|K(k)\\|^{-2},
              \\quad \\|K\\|^{-2} = \\frac{(1 + h^Th)^2}{h^Th}
              = \\frac{1}{h^Th} + (M + 1) + u^2 \\quad (3.35)

    with :math:`K = h / (1 + h^Th)` (3.34) and :math:`h^Th = z^Tz + u^2 = M - 1 + u^2`: the
    cost of ``derive.topics.derive_dual_gain``. The thesis' first printed form
    :math:`(1 + h^Th)/h^Th` lacks the square; its printed expansion has it (derive/errata.py).

    The thesis gives no bounds for (3.35); u is the global minimiser over
    the real roots of its generated stationarity quintic (status
    ``converged`` when a finite minimiser exists). ``lam = 0``: (3.7).
    At z = 0, :math:`h^Th = u^2` and V has a pole at u = 0, which the
    minimiser avoids by construction.
    """

    name = "dual-gain"
    uses_M = True  # its learning term is the projection estimator's, M = 1 + z'z (3.22)
    module = "dual_gain"
    law = staticmethod(laws.dual_gain_law)
    OUTPUTS = ("u", "nonfinite", "n_real_roots", "u_ce")
    EVENT_FLAGS = ("nonfinite",)
    INFO = {"u_c": "u_ce", "u_l": None, "n_real_roots": "n_real_roots"}

    def control(self, ctx):
        b1, free_err, events = self._b1(ctx)
        alpha, lam, wev = self._weights(ctx, b1, free_err)
        events += wev
        M = projection_M(ctx)
        params = {"b1": b1, "free_err": free_err, "alpha": alpha, "lam": lam, "M": M}
        with np.errstate(all="ignore"):
            *out, q = self.law(b1, free_err, alpha, lam, M, self.u_max is not None,
                               0.0 if self.u_max is None else float(self.u_max))
        v, law_events = _outputs_and_events(self, ctx, out)
        events += law_events
        u, bad = v["u"].copy(), v["nonfinite"] != 0
        status = np.where(bad, _solver.Status.NON_FINITE, _solver.Status.CONVERGED).astype(np.int8)
        nan = np.full(ctx.R, np.nan)
        self.last_problem = StepProblem(
            law=self.name, cost_ref=GEN + "dual_gain:cost", dcost_ref=GEN + "dual_gain:dcost",
            d2cost_ref=GEN + "dual_gain:d2cost", param_names=PROJ_ARGS, params=params,
            quintic=np.broadcast_to(q, (ctx.R, 6)), bounds=(nan, nan), bound_names=("none", "none"), k=ctx.k,
            u_max=self.u_max, u=u, status=status,
            meta={"solver": "global minimiser over the real roots of the quintic (no printed bounds)"})
        info = {"alpha": alpha, "lam": lam, "u_c": v["u_ce"].copy(), "u_l": nan,
                "solver_status": status.astype(float), "iterations": np.zeros(ctx.R),
                "n_real_roots": v["n_real_roots"].copy()}
        return ControlOutput(u=u, info=info, events=events)

    def step_events(self, k: int, r: int, v: dict) -> list[Event]:
        """The ``non-finite`` event of run r (both engines)."""
        if v["nonfinite"]:
            return [Event(k, r, "non-finite", f"{self.name}: no finite minimiser; used (3.7)", {})]
        return []


@register_controller("wittenmark")
class Wittenmark(_QuinticLaw):
    """Wittenmark's active suboptimal dual control, (5.8), minimised numerically.

    .. math:: V(k) = [\\hat y(k) - y^*(k)]^2 + \\alpha u^2 + \\lambda P_{bb}(k),
              \\quad P_{bb}(k) = \\frac{N}{1 + h^TPh} \\quad (5.8)

    with N the u-independent numerator of (5.8). Hence V is the dual-ls
    cost (5.11) with :math:`\\lambda N` in place of :math:`\\lambda`
    ("in the sense of minimization (3.32) and (5.8) are equivalent",
    section 5.3): its stationary points are the real roots of the
    dual-ls quintic (5.13) at :math:`\\lambda N`, bracketed by (5.15)/(5.18)
    at :math:`\\lambda N`. N is obtained from the generated costs themselves,
    :math:`N = V_W(0)/V_{LS}(0)` at b1 = free_err = alpha = 0, lam = 1, so no
    formula is typed here; the cost and dV/du of the StepProblem are the
    generated ``wittenmark_cost`` / ``wittenmark_dcost``, and the bracket is
    checked against them. Needs least squares.
    """

    name = "wittenmark"
    module = "dual_ls"
    args = LS_ARGS
    law = staticmethod(laws.wittenmark_law)
    has_d2cost = False
    bound_names = ("u_pol", "u_zero")
    requires_P = True
    default_lam = 1.0

    def _params(self, ctx, b1, free_err, alpha, lam):
        P_bb, Pbc_z, zPccz = ls_terms(ctx)
        return {"b1": b1, "free_err": free_err, "alpha": alpha, "lam": lam, "P_bb": P_bb, "Pbc_z": Pbc_z,
                "zPccz": zPccz}

    @staticmethod
    def numerator(P_bb, Pbc_z, zPccz) -> np.ndarray:
        """N of (5.8) (:func:`dualopt.laws.wittenmark_numerator`)."""
        with np.errstate(all="ignore"):
            return np.broadcast_to(laws.wittenmark_numerator(P_bb, Pbc_z, zPccz), np.shape(P_bb)).astype(float)

    def _problem(self, params: dict, law: str | None = None, cost_mod: str | None = None, *, quintic=None,
                 bounds=None, k: int = -1) -> StepProblem:
        """Wittenmark's own cost (5.8), with the quintic and bounds of dual-ls at lam N (lam 0 where N <= 0)."""
        N = self.numerator(params["P_bb"], params["Pbc_z"], params["zPccz"])
        bad = ~(np.isfinite(N) & (N > 0))
        lam = np.where(bad, 0.0, params["lam"])
        eff = dict(params, lam=np.where(bad, 0.0, lam * np.where(bad, 0.0, N)))
        prob = super()._problem(eff, law, cost_mod, quintic=quintic, bounds=bounds, k=k)
        return dataclasses.replace(prob, cost_ref=GEN + "closed_forms:wittenmark_cost",
                                   dcost_ref=GEN + "closed_forms:wittenmark_dcost", d2cost_ref=None,
                                   params=dict(params, lam=lam),
                                   meta={"quintic": "dual_ls.quintic at lam*N", "N": "numerator of (5.8)"})

    def numerator_event(self, k: int, r: int, N: float) -> Event:
        """The ``wittenmark-numerator`` event of run r (both engines)."""
        return Event(k, int(r), "wittenmark-numerator",
                     f"{self.name}: numerator of (5.8) N = {float(N)!r} not positive (P not positive definite); "
                     "learning term dropped this step", {"N": float(N)})

    def control(self, ctx):
        b1, free_err, events = self._b1(ctx)
        alpha, lam, wev = self._weights(ctx, b1, free_err)
        events += wev
        params = self._params(ctx, b1, free_err, alpha, lam)
        out, prob, d = self._run_law(ctx, params)
        N = np.broadcast_to(np.asarray(out[11], float), (ctx.R,))
        bad = ~(np.isfinite(N) & (N > 0))
        events += [self.numerator_event(ctx.k, r, N[r]) for r in np.flatnonzero(bad & ctx.active & (lam > 0))]
        u, info, ev = self._record(ctx, prob, d)
        events += ev
        info.update({"alpha": alpha, "lam": lam, "N": N.copy()})
        return ControlOutput(u=u, info=info, events=events)


# ------------------------------------------------------------------ closed-form laws
class _ClosedFormBase(DualBase):
    """Closed-form (quadratic) laws: the bracketing options are accepted but unused.

    Every such law has a quadratic cost :math:`V = q_2u^2 + q_1u + q_0` and
    applies its constrained minimiser (:func:`dualopt.decision.box_minimiser`):
    without ``u_max`` the closed form (or the law's documented fallback where
    :math:`q_2 \\le 0`); with ``u_max`` the closed form clipped where
    :math:`q_2 > 0` and the box end of lower V where :math:`q_2 \\le 0`. Its
    :attr:`last_problem` (:func:`dualopt.problem.quadratic_problem`) carries
    the same ``u_max``, so every cross-check solver minimises the problem the
    law solved.

    A subclass names its elementwise step (:attr:`law`, in :mod:`dualopt.laws`,
    shared with the compiled engine), the step's outputs (:attr:`OUTPUTS`), which
    of them raise events (:attr:`EVENT_FLAGS`, see :meth:`step_events`) and which
    are reported as info series (:attr:`INFO`).
    """

    law: Any = None  # staticmethod(the law's step), set by each subclass
    OUTPUTS: tuple = ()
    EVENT_FLAGS: tuple = ("nonfinite",)
    #: info series name -> output name (None: NaN)
    INFO: dict = {}
    model = ""

    def _inputs(self, ctx, b1, free_err, alpha, lam) -> tuple:
        raise NotImplementedError

    def control(self, ctx):
        b1, free_err, events = self._b1(ctx)
        alpha, lam, wev = self._weights(ctx, b1, free_err)
        events += wev
        with np.errstate(all="ignore"):
            out = self.law(*self._inputs(ctx, b1, free_err, alpha, lam), self.u_max is not None,
                           0.0 if self.u_max is None else float(self.u_max))
        v, law_events = _outputs_and_events(self, ctx, out)
        events += law_events
        u, bad = v["u"].copy(), v["nonfinite"] != 0
        status = np.where(bad, _solver.Status.NON_FINITE, _solver.Status.CONVERGED).astype(np.int8)
        info = {"alpha": alpha, "lam": v.get("lam", lam), "solver_status": status.astype(float),
                "iterations": np.zeros(ctx.R)}
        info.update({key: (v[src].copy() if src else np.full(ctx.R, np.nan)) for key, src in self.INFO.items()})
        q = (v["q2"], v["q1"], v["q0"])
        self.last_problem = quadratic_problem(self.name, ctx.k, *q, u, {"model": self.model}, u_max=self.u_max,
                                              status=status)
        return ControlOutput(u=u, info=info, events=events)

    def step_events(self, k: int, r: int, v: dict) -> list[Event]:
        """The events of run ``r`` at step k from the law's outputs ``v`` (floats; both engines)."""
        if v["nonfinite"]:
            return [Event(k, r, "non-finite", f"{self.name}: non-finite u; used the fallback", {})]
        return []

    def _nonconvex_text(self, v: dict, fallback: str) -> str:
        """What a non-convex step used: the fallback, or (bounded) the box end of lower V."""
        if not v["at_end"]:
            return f"used {fallback}"
        u_max = cast(float, self.u_max)  # a step ends at the box only when it is bounded
        V = quadratic_cost(np.array([-u_max, u_max]), v["q2"], v["q1"], v["q0"])
        return (f"|u| <= u_max = {self.u_max:g}: used the constrained minimiser, the box end u = {v['u']:.6g} "
                f"(V(-u_max) = {V[0]:.6g}, V(+u_max) = {V[1]:.6g})")


@register_controller("dual-taylor")
class DualTaylor(_ClosedFormBase):
    """Taylor-expanded dual control (3.23)-(3.25) (:func:`dualopt.laws.taylor_law`).

    (3.20) is expanded to second order about the weighted one-step-ahead
    input u_c (3.7), giving the quadratic model (3.24) and the explicit law

    .. math:: u(k-1) = -\\frac{\\hat b_1[\\hat C^Tz - y^*] + E - F u_c}{\\hat b_1^2 + \\alpha + F} \\quad (3.25)

    (D, E, F of (3.23), with lambda, as generated). The thesis warns that a
    negative F "may cause u(k-1) to become very large": F < 0 is recorded as
    a ``taylor-negative-F`` event; where the curvature of (3.24) is not
    positive the model has no minimum and u falls back to u_c (3.7), the
    expansion point (``taylor-nonconvex`` event). With ``u_max`` u is the
    constrained minimiser of (3.24): (3.25) clipped, and on non-convex steps
    the box end of lower model cost (see :class:`_ClosedFormBase`).
    """

    name = "dual-taylor"
    uses_M = True  # its learning term is the projection estimator's, M = 1 + z'z (3.22)
    law = staticmethod(laws.taylor_law)
    OUTPUTS = ("u", "nonfinite", "at_end", "negative_F", "nonconvex", "D", "E", "F", "u_c", "q2", "q1", "q0")
    EVENT_FLAGS = ("nonfinite", "negative_F", "nonconvex")
    INFO = {"u_c": "u_c", "u_l": None, "taylor_F": "F", "taylor_curvature": "q2"}
    model = "(3.24) quadratic Taylor model"

    def _inputs(self, ctx, b1, free_err, alpha, lam):
        return b1, free_err, alpha, lam, projection_M(ctx)  # M (3.22)

    def step_events(self, k, r, v):
        out = super().step_events(k, r, v)
        terms = {"D": v["D"], "E": v["E"], "F": v["F"], "curvature": v["q2"]}
        if v["negative_F"] and not v["nonconvex"]:
            out.append(Event(k, r, "taylor-negative-F",
                             f"{self.name}: F = {v['F']:.3g} < 0 in (3.23); (3.25) may be large (thesis 3.4a iii)",
                             terms))
        if v["nonconvex"]:
            out.append(Event(k, r, "taylor-nonconvex",
                             f"{self.name}: curvature of (3.24) = {v['q2']:.3g} <= 0 (F = {v['F']:.3g}); "
                             + self._nonconvex_text(v, "u_c (3.7)"), dict(terms, u=v["u"])))
        return out


@register_controller("goodwin")
class Goodwin(_ClosedFormBase):
    """Goodwin's active adaptive control (5.5)-(5.7) (:func:`dualopt.laws.goodwin_law`).

    With :math:`V_1 = -[1 + h^TPh]` (5.6a,b) the cost is quadratic and

    .. math:: u(k-1) = -\\frac{\\hat b_1[\\hat C^Tz - y^*] - \\lambda P_{bc}^Tz}
              {\\hat b_1^2 + \\alpha - \\lambda P_{bb}} \\quad (5.7)

    (as generated, with alpha, lambda and y*). When the curvature
    :math:`\\hat b_1^2 + \\alpha - \\lambda P_{bb}` is not positive (the
    cases the thesis discusses after (5.7): u -> infinity or the wrong sign)
    the cost has no minimum: a ``goodwin-nonconvex`` event is recorded and u
    falls back to the weighted one-step-ahead law (3.7). With an input bound
    ``u_max`` the bounded problem does have a minimiser, at a box end
    (a concave or linear V on an interval): u is the end :math:`\\pm u_{max}`
    of lower V (5.5)-(5.6b), with the same event; on convex steps u is (5.7)
    clipped. Needs least squares.
    """

    name = "goodwin"
    requires_P = True
    law = staticmethod(laws.goodwin_law)
    OUTPUTS = ("u", "nonfinite", "at_end", "nonconvex", "curvature", "u_g", "u_w", "q2", "q1", "q0")
    EVENT_FLAGS = ("nonfinite", "nonconvex")
    INFO = {"u_c": "u_w", "u_l": "u_g", "goodwin_curvature": "curvature"}
    model = "(5.5)-(5.7) QP form"

    def _inputs(self, ctx, b1, free_err, alpha, lam):
        return (b1, free_err, alpha, lam) + tuple(ls_terms(ctx))  # (5.6b)

    def step_events(self, k, r, v):
        out = super().step_events(k, r, v)
        if v["nonconvex"]:
            out.append(Event(k, r, "goodwin-nonconvex",
                             f"{self.name}: b1^2 + alpha - lam P_bb = {v['curvature']:.3g} <= 0, (5.7) is not a "
                             "minimum; " + self._nonconvex_text(v, "(3.7)"),
                             {"curvature": v["curvature"], "u": v["u"], "at_box_end": bool(v["at_end"])}))
        return out


@register_controller("padilla")
class Padilla(_ClosedFormBase):
    """Padilla's innovation dual control (5.9)-(5.10) (:func:`dualopt.laws.padilla_law`).

    .. math:: u_p(k-1) = -\\frac{(1-\\lambda)P_{bc}^Tz + \\hat b_1[\\hat C^Tz - y^*]}
              {(1-\\lambda)P_{bb} + \\hat b_1^2} \\quad (5.10)

    ``lam`` in [0, 1] (Padilla's claim; 0.8 in section 5.5): lam = 1 is
    certainty equivalence (5.4), lam = 0 cautious control (5.3). ``alpha`` is
    not part of (5.10) and must be 0. With ``u_max``: (5.10) clipped (the
    constrained minimiser of the convex (5.9)). Needs least squares.
    """

    name = "padilla"
    requires_P = True
    default_alpha = 0.0
    default_lam = 0.8
    law = staticmethod(laws.padilla_law)
    OUTPUTS = ("u", "nonfinite", "at_end", "lam", "u_ce", "q2", "q1", "q0")
    INFO = {"u_c": "u_ce", "u_l": None}
    model = "(5.9) QP form"

    def __init__(self, **kw):
        super().__init__(**kw)
        a, lam = self.weights.alpha, self.weights.lam
        if not callable(a) and a != 0:
            raise ConfigError("alpha", "padilla (5.10) has no input weight; leave alpha at 0")
        if not callable(lam) and lam > 1:
            raise ConfigError("lam", f"padilla needs 0 <= lam <= 1 (section 5.4), got {lam}")

    def _inputs(self, ctx, b1, free_err, alpha, lam):
        return (b1, free_err, lam) + tuple(ls_terms(ctx))  # (5.6b)


# ------------------------------------------------------------------ minmax
def minmax_cost(u, b1, free_err, alpha, lam, M):
    """max(V_c, V_1) of (3.27)-(3.28): the cost after maximising over lambda."""
    mm = gen("dual_minmax")
    return np.maximum(mm.vc(u, b1, free_err, alpha, lam, M), mm.v1(u, b1, free_err, alpha, lam, M))


def minmax_dcost(u, b1, free_err, alpha, lam, M):
    """Derivative of the active piece of :func:`minmax_cost` (a subgradient at crossings).

    dV_c/du and dV_1/du are the generated projection dV/du with the other part
    switched off (alpha = lam = 0, resp. b1 = free_err = 0).
    """
    mm, dp = gen("dual_minmax"), gen("dual_projection")
    z = np.zeros_like(np.asarray(u, float))
    dvc = dp.dcost(u, b1, free_err, z, z, M)
    dv1 = dp.dcost(u, z, z, alpha, lam, M)
    return np.where(mm.vc(u, b1, free_err, alpha, lam, M) >= mm.v1(u, b1, free_err, alpha, lam, M), dvc, dv1)


@register_controller("dual-minmax")
class DualMinmax(DualBase):
    r"""Minmax dual control (3.26)-(3.29).

    Maximising (3.27) over lambda in [0, 1] (3.28) leaves
    :math:`\min_u \max(V_c(u), V_1(u))` with :math:`V_c = [\hat y - y^*]^2`
    and :math:`V_1 = \alpha u^2 + \lambda/(1 + h^Th)` (the ``lam`` here scales
    the learning term; the thesis's minmax lambda is the switch (3.28)).
    The minimum of a maximum of two smooth functions is at a crossing
    :math:`V_c = V_1` (3.29, Fig. 3.7b) or at a minimiser of the dominant one
    (Fig. 3.7a). Candidates: the real roots of the generated crossing quartic,
    the stationary points 0, +-u_l of V_1 (bounds (4.11)) and u_c (4.10);
    u is the candidate of least max(V_c, V_1). ``info["minmax_branch"]``:
    0 = V_1 dominant (lambda = 0 in (3.28)), 1 = V_c dominant (lambda = 1,
    Fig. 3.7a), 2 = crossing (lambda = *, Fig. 3.7b). Where the thesis's rule
    for Fig. 3.7b -- "the intersection further from the origin" -- picks a
    different crossing than the exact minmax, a ``minmax-rule-differs`` event
    is recorded (the exact one is used).
    """

    name = "dual-minmax"
    uses_M = True  # its learning term is the projection estimator's, M = 1 + z'z (3.22)
    law = staticmethod(laws.dual_minmax_law)
    #: the law's outputs, then its inputs (what the events report; the compiled engine records both)
    OUTPUTS = ("u", "nonfinite", "branch", "differs", "u_far", "u_c", "u_l") + PROJ_ARGS
    EVENT_FLAGS = ("differs", "nonfinite")
    INFO = {"u_c": "u_c", "u_l": "u_l", "minmax_branch": "branch"}

    def control(self, ctx):
        b1, free_err, events = self._b1(ctx)
        alpha, lam, wev = self._weights(ctx, b1, free_err)
        events += wev
        R = ctx.R
        M = projection_M(ctx)
        args = (b1, free_err, alpha, lam, M)
        with np.errstate(all="ignore"):
            *out, quart = self.law(*args, self.u_max is not None, 0.0 if self.u_max is None else float(self.u_max))
        v, law_events = _outputs_and_events(self, ctx, list(out) + list(args))
        events += law_events
        u, bad = v["u"].copy(), v["nonfinite"] != 0
        status = np.where(bad, _solver.Status.NON_FINITE, _solver.Status.CONVERGED).astype(np.int8)
        params = {"b1": b1, "free_err": free_err, "alpha": alpha, "lam": lam, "M": M}
        quart = np.broadcast_to(np.asarray(quart, float), (R, 5))
        self.last_problem = StepProblem(
            law=self.name, cost_ref="dualopt.controllers.dual:minmax_cost",
            dcost_ref="dualopt.controllers.dual:minmax_dcost", d2cost_ref=None, param_names=PROJ_ARGS,
            params=params, quintic=np.concatenate([np.zeros((R, 1)), quart], axis=1), bounds=(v["u_c"], v["u_l"]),
            k=ctx.k, u_max=self.u_max, u=u, status=status,
            meta={"quintic": "crossing quartic (3.29), V_c - V_1 times (M + u^2)",
                  "solver": "min over crossings and stationary points of V_1"})
        info = {"alpha": alpha, "lam": lam, "u_c": v["u_c"].copy(), "u_l": v["u_l"].copy(),
                "solver_status": status.astype(float), "iterations": np.zeros(R), "minmax_branch": v["branch"].copy()}
        return ControlOutput(u=u, info=info, events=events)

    def step_events(self, k: int, r: int, v: dict) -> list[Event]:
        """The events of run r (both engines): the Fig. 3.7b rule differing, a non-finite u."""
        out = []
        if v["differs"]:
            out.append(Event(k, r, "minmax-rule-differs",
                             f"{self.name}: Fig. 3.7b rule (farther crossing) gives {v['u_far']:.6g}, the minmax "
                             f"optimum is the crossing {v['u']:.6g}; used the latter",
                             {name: v[name] for name in PROJ_ARGS}))
        if v["nonfinite"]:
            out.append(Event(k, r, "non-finite", f"{self.name}: no finite candidate; used (3.7)", {}))
        return out


from dualopt.controllers import dual_pp  # noqa: E402,F401  (registers dual-pole-placement, dual-plant-model)
