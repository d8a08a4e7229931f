"""How u is chosen: one decision path for every bracketed law, on both engines.

A law states *what* it minimises (a :class:`dualopt.problem.StepProblem`:
the generated cost, its derivative, the stationarity quintic, the printed
bracket of Lemma 1). :func:`decide` chooses u for it:

1. the bracketed solve (:func:`dualopt.solver.solve_core`: the bracket check,
   Chandrupatla / bisection / Newton, the global fallback where the bracket
   does not bracket, the round-off rule, the box ``|u| <= u_max``, the
   half-line bracket where the far printed bound is infinite, ``alpha = 0 < lam``);
2. the closed form where the law says V is quadratic (``lam = 0``: (3.7));
3. a degenerate bracket (both printed bounds equal, u_c = 0: V is even and the
   bracketed "root" may be a maximum): the global minimiser where it is lower;
4. ``policy="global"``: the global minimiser always; ``verify_global``: flag
   steps where the bracketed root is not the global minimiser;
5. a non-finite u: the law's fallback (then 0).

The rules live in :func:`decide_core`, written elementwise
(:mod:`dualopt.elementwise`): the numpy engine runs it on the ``(R,)`` arrays
of a batch, and :mod:`dualopt.compiled` compiles the same function for
scalars inside its loop. :func:`b1_guard_core` (assumption A3) and
:func:`box_minimiser` (the box rule of the quadratic laws) are shared the
same way.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from dualopt import solver as _solver
from dualopt.elementwise import anyof, clip, land, lnot, lor, where
from dualopt.result import Event
from dualopt.objectives import EXTERNAL, external, law_dV, law_V
from dualopt.solver import CONVERGED, bracket_ok, global_min_core, real_roots_core, real_roots_where, solve_core

__all__ = ["DecideOptions", "StepDecision", "decide", "decide_core", "decision_of", "b1_guard_core", "box_minimiser",
           "decision_events"]

#: relative margin by which the global minimiser must beat the bracketed root (degenerate bracket)
DEGENERATE_MARGIN = 1e-14
#: relative margins of the ``bracket-not-global`` check (cost, then distance)
NOT_GLOBAL_COST, NOT_GLOBAL_DIST = 1e-12, 1e-9
ROUNDOFF_TOL = 1e-9


# ------------------------------------------------------------------ elementwise rules
def decide_core(method, which, pr, coeffs, lo, hi, closed, u_closed, fallback, xtol, rtol, maxiter, has_umax,
                u_max, policy_global, verify_global, roundoff_tol):
    """The decision rules 1-5 of the module docstring, for one problem or a batch.

    Parameters
    ----------
    method : int
        :data:`dualopt.solver.CHANDRUPATLA`, ``BISECT`` or ``NEWTON``.
    which, pr
        The law and its parameters (:mod:`dualopt.objectives`: V, dV/du, d2V/du2).
    coeffs
        The stationarity quintic (highest power first).
    lo, hi
        The printed bounds of Lemma 1, in the law's order.
    closed, u_closed
        Where V is quadratic and its closed-form minimiser there.
    fallback
        u where the decision is not finite (the law's documented fallback).
    xtol, rtol, maxiter, roundoff_tol
        Stopping and round-off rules of :func:`dualopt.solver.solve_bracketed`.
    has_umax, u_max
        The input bound |u| <= u_max.
    policy_global, verify_global : bool

    Returns
    -------
    tuple
        ``(u, status, iterations, bracket_valid, degenerate, u_bracket, not_global, fell_back)``:
        the applied u, the solver status, its iterations, whether the printed
        bounds bracket, where rule 3 replaced the bracketed root, the u of
        rules 1-2 (before 3-5), where the bracketed root is not the global
        minimiser (rule 4, only with ``verify_global`` or ``policy_global``),
        and where rule 5 applied.
    """
    if anyof(lnot(closed)):
        root, status, iters, valid, _, _ = solve_core(method, which, pr, coeffs, lo, hi, xtol, rtol, maxiter,
                                                      has_umax, u_max, True, roundoff_tol)
    else:  # every V quadratic: only the bracket is checked (reported)
        root, status, iters = lo * np.nan, CONVERGED, 0
        valid = bracket_ok(lo, hi, law_dV(which, lo, pr), law_dV(which, hi, pr))
    # rule 2 -- lam = 0: V is the quadratic V_c + alpha u^2, its minimiser the closed form (3.7)
    u = where(closed, where(has_umax, clip(u_closed, -u_max, u_max), u_closed), root)
    status = where(closed, CONVERGED, status)
    iters = where(closed, 0, iters)
    u_bracket = u
    # rule 3 -- u_c = 0 (free_err = 0): both printed bounds are 0 and V is even in u ("the caller
    # must choose the sign"); u = 0 may be a local maximum: compare with the global minimiser.
    degen = land(land(lnot(closed), lo == hi), status == CONVERGED)
    degenerate = land(degen, False)
    if anyof(degen):
        g, gV, _ = global_min_core(which, pr, real_roots_where(degen, coeffs), has_umax, u_max, np.nan, False)
        degenerate = land(degen, land(np.isfinite(g), gV < law_V(which, u, pr) - DEGENERATE_MARGIN * (1 + np.abs(gV))))
        u = where(degenerate, g, u)
    # rule 4
    not_global = land(degen, False)
    if policy_global or verify_global:
        g, gV, _ = global_min_core(which, pr, real_roots_core(coeffs), has_umax, u_max, np.nan, False)
        Vu = law_V(which, u, pr)
        # not farther from g than twice the solve's own stopping width xtol + rtol |g| (a bracketed root lies
        # within one width of the root it converged to; the factor 2 leaves room for g's own round-off): within
        # it the bracketed root is the global minimiser to the accuracy asked (at xtol = 1e-3, 26 of 30 steps of
        # dual projection on (3.37) were flagged by the 1e-9 margin alone)
        far = np.abs(u - g) > np.maximum(NOT_GLOBAL_DIST * (1 + np.abs(g)), 2 * (xtol + rtol * np.abs(g)))
        not_global = land(land(status == CONVERGED, np.isfinite(gV)),
                          land(Vu > gV + NOT_GLOBAL_COST * (1 + np.abs(gV)), far))
        if policy_global:
            u = where(np.isfinite(g), g, u)
    # rule 5
    fell_back = lnot(np.isfinite(u))
    u = where(fell_back, fallback, u)
    u = where(np.isfinite(u), u, 0.0)
    return u, status, iters, valid, degenerate, u_bracket, not_global, fell_back


def b1_guard_core(b1_hat, b1_sign, b1_min):
    """Assumption A3: ``(b1_used, changed)``; ``b1_sign`` 0 means "keep the estimate's sign".

    .. math:: b_1 = \\begin{cases} s\\,b_{1,min} & |\\hat b_1| < b_{1,min}
              \\text{ or } \\operatorname{sign}\\hat b_1 \\ne s \\\\ \\hat b_1 & \\text{otherwise}\\end{cases}

    with s the known sign (or the sign of the estimate, + at 0).
    """
    free_sign = b1_sign == 0
    sgn = where(free_sign, where(b1_hat >= 0, 1.0, -1.0), np.sign(b1_sign))
    bad = lor(np.abs(b1_hat) < b1_min, land(lnot(free_sign), np.sign(b1_hat) != sgn))
    return where(bad, sgn * b1_min, b1_hat), bad


def box_minimiser(q2, q1, u_free, has_umax, u_max):
    """The minimiser of :math:`V = q_2u^2 + q_1u + q_0` over :math:`|u| \\le u_{max}`: ``(u, at_end)``.

    .. math:: u^\\star = \\begin{cases} \\mathrm{clip}(u_{free}, -u_{max}, u_{max}) & q_2 > 0 \\\\
              \\arg\\min_{u \\in \\{-u_{max}, u_{max}\\}} V(u) & q_2 \\le 0 \\end{cases}

    For :math:`q_2 \\le 0` the end of lower V (:math:`V(u_{max}) - V(-u_{max}) = 2q_1u_{max}`;
    a tie goes to the sign of ``u_free``, + for 0). Without ``has_umax``, ``u_free``.
    """
    ends = where(q1 > 0, -u_max, where(q1 < 0, u_max, where(u_free < 0, -u_max, u_max)))
    at_end = land(land(has_umax, lnot(q2 > 0)), land(np.isfinite(q2), np.isfinite(q1)))
    return where(at_end, ends, where(has_umax, clip(u_free, -u_max, u_max), u_free)), at_end


#: the elementwise definitions above, compiled for scalars by :mod:`dualopt.compiled`
ELEMENTWISE = ("decide_core", "b1_guard_core", "box_minimiser")


# ------------------------------------------------------------------ batched front end
@dataclass(frozen=True)
class DecideOptions:
    """How a law's u is chosen (the solver options of the dual laws)."""

    method: str = "chandrupatla"
    xtol: float = 1e-12
    rtol: float = 4 * np.finfo(float).eps
    maxiter: int = 200
    u_max: float | None = None
    policy: str = "bracket"
    verify_global: bool = False
    roundoff_tol: float = ROUNDOFF_TOL


@dataclass(frozen=True)
class StepDecision:
    """What :func:`decide` chose, one entry per run (read-only).

    ``u`` the applied input; ``status`` :class:`dualopt.solver.Status` codes;
    ``iterations``; ``bracket_valid``; ``degenerate`` (rule 3 applied);
    ``u_bracket`` (u of rules 1-2); ``not_global`` (rule 4's check);
    ``fell_back`` (rule 5 applied).
    """

    u: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    bracket_valid: np.ndarray
    degenerate: np.ndarray
    u_bracket: np.ndarray
    not_global: np.ndarray
    fell_back: np.ndarray
    policy: str = "bracket"
    #: the bracketing method used (Newton falls back to Chandrupatla without a generated d2cost)
    method: str = "chandrupatla"

    @property
    def reason(self) -> np.ndarray:
        """Per run, which rule gave u (a short text)."""
        out = np.array(["bracketed root"] * self.u.shape[0], dtype=object)
        out[self.status != CONVERGED] = [f"global minimiser ({_solver.STATUS_NAMES[int(s)]})"
                                         for s in self.status[self.status != CONVERGED]]
        out[self.degenerate] = "global minimiser (degenerate bracket)"
        if self.policy == "global":
            out[:] = "global minimiser (policy)"
        out[self.fell_back] = "fallback (non-finite)"
        return out


def decide(problem, options: DecideOptions, closed=None, u_closed=None, fallback=None) -> StepDecision:
    """Choose u for every run of ``problem`` (rules 1-5, :func:`decide_core`).

    Parameters
    ----------
    problem : StepProblem
        What the law minimises (not modified).
    options : DecideOptions
    closed : (R,) bool, optional
        Rows where V is quadratic (``lam = 0``); ``u_closed`` their closed form.
    fallback : (R,) array, optional
        u where the decision is not finite (default 0).
    """
    R = problem.R
    closed = np.zeros(R, bool) if closed is None else np.broadcast_to(np.asarray(closed, bool), (R,))
    nan = np.full(R, np.nan)
    u_closed = nan if u_closed is None else np.broadcast_to(np.asarray(u_closed, float), (R,))
    fallback = np.zeros(R) if fallback is None else np.broadcast_to(np.asarray(fallback, float), (R,))
    method = options.method
    if method == "newton" and problem.d2cost_ref is None:
        method = "chandrupatla"
    pr = external(problem.V, problem.dV, problem.d2V if problem.d2cost_ref is not None else None, R)
    u_max = options.u_max
    with np.errstate(all="ignore"):
        out = decide_core(_solver.METHOD_CODES[method], EXTERNAL, pr, problem.quintic,
                          problem.bounds[0], problem.bounds[1], closed, u_closed, fallback, options.xtol,
                          options.rtol, options.maxiter, u_max is not None, 0.0 if u_max is None else float(u_max),
                          options.policy == "global", options.verify_global, options.roundoff_tol)
    return decision_of(out, R, options.policy, method)


def decision_of(core_out, R: int, policy: str, method: str) -> StepDecision:
    """The :class:`StepDecision` of :func:`decide_core`'s first eight outputs (broadcast to ``(R,)``)."""
    u, status, iters, valid, degenerate, u_bracket, not_global, fell_back = (
        np.broadcast_to(x, (R,)).copy() for x in core_out[:8])
    return StepDecision(u=u.astype(float), status=status.astype(np.int8), iterations=iters.astype(np.int64),
                        bracket_valid=valid.astype(bool), degenerate=degenerate.astype(bool),
                        u_bracket=u_bracket.astype(float), not_global=not_global.astype(bool),
                        fell_back=fell_back.astype(bool), policy=policy, method=method)


def decision_events(problem, decision: StepDecision, active, verify_global: bool = False) -> list[Event]:
    """The events of a decision: solver status (``bracket-invalid``, ...), degenerate bracket, not global.

    ``data`` of each is the run's problem (:meth:`StepProblem.to_dict`) with the u of rules 1-2.
    """
    active = np.broadcast_to(np.asarray(active, bool), (problem.R,))
    at = dataclasses.replace(problem, u=decision.u_bracket, status=decision.status)
    events = at.events(active)
    name = problem.law
    rows = np.flatnonzero(decision.degenerate & active)
    for r, d in zip(rows.tolist(), at.row_dicts(rows)):
        events.append(Event(problem.k, r, "bracket-degenerate",
                            f"{name}: printed bounds coincide at {decision.u_bracket[r]:.6g} (even cost, u_c = 0); "
                            f"used the global minimiser u = {decision.u[r]:.6g}", d))
    if verify_global:
        rows = np.flatnonzero(decision.not_global & active)
        if rows.size:
            sub = at.subset(rows)
            g = sub.global_minimiser()
            # rule 4 compares the u of rules 1-3 with the global minimiser; a degenerate run's u is the global
            # minimiser, so a flagged run is never degenerate and its checked u is the bracketed one
            u_chk = decision.u_bracket[rows]
            V_u = sub.V(u_chk)
            kept = "global" if decision.policy == "global" else "bracketed"
            for i, (r, d) in enumerate(zip(rows.tolist(), at.row_dicts(rows))):
                events.append(Event(problem.k, r, "bracket-not-global",
                                    f"{name}: bracketed root u = {u_chk[i]:.6g} (V = {V_u[i]:.6g}) is not the "
                                    f"global minimiser u = {g.u[i]:.6g} (V = {g.V[i]:.6g}); kept the {kept} one",
                                    d))
    return events
