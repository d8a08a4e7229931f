"""The cross-check layer: external solvers on the controller's own per-step problems.

DESIGN.md principle 1: what a controller minimises at a step is a value, a
:class:`dualopt.problem.StepProblem`. This module runs a closed loop with the
project's own solver and, at every step, hands that same object to every
applicable solver of :mod:`dualopt.crosscheck_solvers` (the project's
bracketing solver again, all real roots of the stationarity polynomial,
casadi/IPOPT on V(u), OSQP and cvxpy on the quadratic-program variants), then
tabulates the comparison. ``dualopt crosscheck --lemmas`` runs the lemma
cross-check of :mod:`dualopt.crosscheck_lemmas` instead.

How a step's problem is obtained: the dual and closed-form laws of
:mod:`dualopt.controllers.dual` keep it in ``controller.last_problem`` (read
after each ``control`` call by :class:`CrossCheckController`, which wraps the
controller without changing it). The certainty-equivalence laws of
:mod:`dualopt.controllers.certainty` (``str``, ``one-step-ahead``,
``cautious``) expose none; their quadratic costs are rebuilt from the
StepContext with the generated QP forms ``weighted_one_step_quadratic``
(3.7)/(3.41) and ``cautious_quadratic`` (5.3) (:func:`ce_problem`).

Agreement (stated in every table): a solver agrees with the project at a step
when it reports success and

.. math:: |u_s - u| \\le \\mathrm{tol}_u \\max(1, |u|), \\qquad
          V(u) - V(u_s) \\le \\mathrm{tol}_V (1 + |V(u)|)

where u is the input the controller applied and V the problem's (generated)
cost. Defaults: tol_u = 1e-9 for ``bracket`` and ``global-roots``, 1e-6 for
``ipopt``, 1e-5 for ``osqp`` and ``cvxpy``; tol_V = 1e-9. ``max dV`` is
the largest :math:`V(u) - V(u_s)` (positive: the solver found a lower cost
than the controller).

Solver failures are data: every status a solver returns is counted per
solver, and nothing a solver raises leaves the simulation.
"""

from __future__ import annotations

import json
from collections import Counter

import numpy as np

from dualopt.controllers.base import ControlOutput, Controller, StepContext, b1_guard, ls_terms, prediction_terms
from dualopt.crosscheck_solvers import (
    Outcome,
    cvxpy_full_dual,
    default_solvers,
    quadratic_form,
)
from dualopt.errors import ConfigError
from dualopt.problem import StepProblem
from dualopt.result import _jsonable

TOL_U = {"bracket": 1e-9, "global-roots": 1e-9, "ipopt": 1e-6, "osqp": 1e-5, "cvxpy": 1e-5}
TOL_V = 1e-9


# ------------------------------------------------------------------ problems of the CE laws
def quadratic_problem(law: str, k: int, q2, q1, q0, u, meta=None, u_max=None) -> StepProblem:
    """A StepProblem for :math:`V = q_2u^2 + q_1u + q_0` (``dualopt.problem:quadratic_cost``).

    The "quintic" is dV/du = 2 q2 u + q1 padded with leading zeros, the
    "bounds" are the applied u (a closed-form law has no bracket).
    """
    q2, q1, q0, u = (np.broadcast_to(np.asarray(x, float), np.shape(u)).copy() for x in (q2, q1, q0, u))
    R = q2.shape[0]
    zeros = np.zeros(R)
    p = StepProblem(law=law, cost_ref="dualopt.problem:quadratic_cost", dcost_ref="dualopt.problem:quadratic_dcost",
                    d2cost_ref="dualopt.problem:quadratic_d2cost", param_names=("q2", "q1", "q0"),
                    params={"q2": q2, "q1": q1, "q0": q0},
                    quintic=np.stack([zeros, zeros, zeros, zeros, 2 * q2, q1], axis=1), bounds=(u, u),
                    bound_names=("closed_form", "closed_form"), k=k, u_max=u_max, meta=dict(meta or {}))
    p.u = u.copy()
    p.status = np.zeros(R, np.int8)
    return p


def ce_problem(controller: Controller, ctx: StepContext, out: ControlOutput) -> StepProblem | None:
    """The QP of a certainty-equivalence law at this step, or None if it has none.

    ``str``: (3.7)/(3.41) with the recorded alpha (A3 guard on b1 where
    alpha = 0, as the law does); ``one-step-ahead`` / ``certainty-equivalence``:
    (3.12) = (3.7) at alpha = 0 with the A3 guard; ``cautious``: (5.3).
    """
    from dualopt._generated import closed_forms as cf

    name = getattr(controller, "name", "")
    b1, free_err = prediction_terms(ctx)
    with np.errstate(all="ignore"):
        if name == "str":
            alpha = np.asarray(out.info.get("alpha"), float) if "alpha" in out.info else None
            if alpha is None:
                return None
            used, changed = b1_guard(b1, getattr(controller, "b1_sign", None), getattr(controller, "b1_min", 1e-6))
            b1 = np.where((alpha == 0) & changed, used, b1)
            q = cf.weighted_one_step_quadratic(b1, free_err, alpha)
            eq = "(3.7)/(3.41)"
        elif name in ("one-step-ahead", "certainty-equivalence"):
            used, _ = b1_guard(b1, getattr(controller, "b1_sign", None), getattr(controller, "b1_min", 1e-6))
            q = cf.weighted_one_step_quadratic(used, free_err, np.zeros_like(b1))
            eq = "(3.12) = (3.7) at alpha = 0"
        elif name == "cautious":
            if ctx.P is None:
                return None
            P_bb, Pbc_z, zPccz = ls_terms(ctx)
            q = cf.cautious_quadratic(b1, free_err, P_bb, Pbc_z, zPccz)
            eq = "(5.3)"
        else:
            return None
    return quadratic_problem(name, ctx.k, *q, np.asarray(out.u, float), {"model": f"{eq} QP form (cross-check)"})


# ------------------------------------------------------------------ the wrapper
class CrossCheckController(Controller):
    """Wraps a controller; after each step solves its StepProblem with every cross-check solver.

    The wrapped controller's output is passed on unchanged (the closed loop
    is the project's). Records, per step, the problem and one
    :class:`~dualopt.crosscheck_solvers.Outcome` per applicable solver.

    Parameters
    ----------
    inner : Controller
    solvers : list, optional
        Solver objects (default :func:`~dualopt.crosscheck_solvers.default_solvers`).
    u_max : float, optional
        Override of the input bound handed to the solvers (programmatic; a
        mistaken u_max <= 0 is reported by each solver as infeasible, per step).
    """

    def __init__(self, inner: Controller, solvers=None, u_max: float | None = None):
        self.inner = inner
        self.solvers = default_solvers() if solvers is None else list(solvers)
        self.u_max = u_max
        self.name = getattr(inner, "name", "controller")
        self.requires_P = getattr(inner, "requires_P", False)
        self.records: list[dict] = []
        self.not_applicable: dict[str, Counter] = {s.name: Counter() for s in self.solvers}
        self.reports: dict = {}
        self._last = None

    def reset(self, R, n, m):
        self.inner.reset(R, n, m)
        super().reset(R, n, m)

    def config(self):
        return self.inner.config()

    def __getattr__(self, name):  # e.g. hold_estimate helpers of the wrapped law
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    def _problem(self, ctx, out) -> StepProblem | None:
        prob = getattr(self.inner, "last_problem", None)
        if prob is not None and prob is not self._last:
            self._last = prob
            if prob.u is None:
                prob.u = np.asarray(out.u, float)
            return prob
        if prob is None:
            return ce_problem(self.inner, ctx, out)
        return None  # stale problem (the law did not build one this step)

    def control(self, ctx: StepContext) -> ControlOutput:
        out = self.inner.control(ctx)
        try:
            prob = self._problem(ctx, out)
        except Exception as exc:  # never out of the loop
            self.reports.setdefault("problem-errors", []).append({"k": ctx.k, "error": repr(exc)})
            prob = None
        if prob is None:
            for s in self.solvers:
                self.not_applicable[s.name]["no per-step problem exposed by the controller"] += 1
            return out
        rows = np.flatnonzero(np.asarray(ctx.active, bool))
        if rows.size == 0:
            return out
        sub = prob if rows.size == prob.R else prob.subset(rows)
        if sub.u is None:
            sub.u = np.asarray(out.u, float)[rows]
        um = self.u_max
        if um is None and sub.u_max is None and getattr(self.inner, "u_max", None) is not None:
            # The closed-form laws' StepProblem does not carry the controller's bound (yet); the law
            # clips, so the problem it solved is the bounded one.
            um = float(self.inner.u_max)
            self.reports["u_max-from-controller"] = um
        rec = {"k": ctx.k, "rows": rows, "problem": sub, "u": np.asarray(sub.u, float).copy(),
               "V": sub.V(np.asarray(sub.u, float)), "outcomes": {}}
        for s in self.solvers:
            try:
                ok, why = s.applicable(sub)
            except Exception as exc:
                ok, why = False, f"applicability check failed: {type(exc).__name__}"
            if not ok:
                self.not_applicable[s.name][why] += 1
                continue
            try:
                rec["outcomes"][s.name] = s.solve(sub, u_max=um)
            except Exception as exc:  # solvers do not raise; belt and braces
                rec["outcomes"][s.name] = Outcome.empty(s.name, sub.R, f"error:{type(exc).__name__}")
        if "cvxpy-full-dual" not in self.reports and quadratic_form(sub) is None:
            try:
                self.reports["cvxpy-full-dual"] = cvxpy_full_dual(sub.subset([0]))
            except Exception as exc:
                self.reports["cvxpy-full-dual"] = {"status": "error", "error": type(exc).__name__}
        self.records.append(rec)
        return out


# ------------------------------------------------------------------ summary
def summarise(cc: CrossCheckController, tol_u: dict | None = None, tol_V: float = TOL_V, worst: int = 5) -> dict:
    """Per-solver table (and the worst steps with their inputs) from a wrapped run."""
    tol_u = {**TOL_U, **(tol_u or {})}
    out = {}
    for s in cc.solvers:
        name = s.name
        du, dV, succ, secs, status, where = [], [], [], [], [], []
        for i, rec in enumerate(cc.records):
            o = rec["outcomes"].get(name)
            if o is None:
                continue
            with np.errstate(invalid="ignore"):
                du.append(np.abs(o.u - rec["u"]) / np.maximum(1.0, np.abs(rec["u"])))
                dV.append(rec["V"] - o.V)
            succ.append(o.success)
            secs.append(o.seconds)
            status.append(o.status)
            where += [(i, j) for j in range(o.u.shape[0])]
        tu = tol_u.get(name, 1e-6)
        entry = {"tol_u": tu, "tol_V": tol_V, "attempted": len(where),
                 "not_applicable": dict(cc.not_applicable.get(name, {}))}
        if not where:
            entry.update({"solved": 0, "agreeing": 0, "max_du": None, "max_dV": None, "failures": {},
                          "median_time_s": None, "worst": []})
            out[name] = entry
            continue
        du, dV, succ = np.concatenate(du), np.concatenate(dV), np.concatenate(succ)
        secs, status = np.concatenate(secs), np.concatenate(status)
        Vp = np.concatenate([rec["V"] for rec in cc.records if name in rec["outcomes"]])
        with np.errstate(invalid="ignore"):
            agree = succ & (du <= tu) & (dV <= tol_V * (1 + np.abs(Vp)))
        fail = Counter(str(x) for x in status[~succ])
        entry.update({
            "solved": int(succ.sum()), "agreeing": int(agree.sum()),
            "max_du": float(np.max(du[succ])) if succ.any() else None,
            "max_dV": float(np.max(dV[succ])) if succ.any() else None,
            "failures": dict(fail), "statuses": dict(Counter(str(x) for x in status)),
            "median_time_s": float(np.median(secs[secs > 0])) if np.any(secs > 0) else 0.0,
        })
        order = np.argsort(-np.where(succ, np.nan_to_num(du, nan=np.inf), -1.0))
        picks = [int(j) for j in order[:worst] if succ[j]]
        picks += [int(j) for j in np.flatnonzero(~succ)[:worst]]
        wl = []
        for j in picks:
            i, r = where[j]
            rec = cc.records[i]
            o = rec["outcomes"][name]
            wl.append({"k": rec["k"], "run": int(rec["rows"][r]), "u_project": float(rec["u"][r]),
                       "V_project": float(rec["V"][r]), "u_solver": float(o.u[r]), "V_solver": float(o.V[r]),
                       "du": float(du[j]), "dV": float(dV[j]), "status": str(o.status[r]),
                       "success": bool(o.success[r]), "problem": rec["problem"].to_dict(r)})
        entry["worst"] = wl
        entry["agree_mask"] = agree
        out[name] = entry
    return out


def format_table(summary: dict, title: str = "") -> str:
    """The per-solver table printed by ``dualopt crosscheck``."""
    lines = [title] if title else []
    lines.append(f"{'solver':13s} {'attempted':>9s} {'solved':>7s} {'agree':>7s} {'tol_u':>7s} {'max|du|':>10s} "
                 f"{'max dV':>10s} {'median s':>9s}  failures by status")
    for name, e in summary.items():
        if not e["attempted"]:
            why = "; ".join(f"{k} ({v})" for k, v in e["not_applicable"].items()) or "not run"
            lines.append(f"{name:13s} {'-':>9s}  not applicable: {why}")
            continue
        f = ", ".join(f"{k}: {v}" for k, v in sorted(e["failures"].items())) or "-"
        mdu = "-" if e["max_du"] is None else f"{e['max_du']:.2e}"
        mdv = "-" if e["max_dV"] is None else f"{e['max_dV']:.2e}"
        lines.append(f"{name:13s} {e['attempted']:9d} {e['solved']:7d} {e['agreeing']:7d} {e['tol_u']:7.0e} "
                     f"{mdu:>10s} {mdv:>10s} {e['median_time_s']:9.2e}  {f}")
    lines.append(f"agree: success, |du| <= tol_u max(1,|u|) and V(u) - V(u_s) <= {TOL_V:g} (1+|V|); "
                 "u = the input the controller applied")
    return "\n".join(lines)


# ------------------------------------------------------------------ driver
def run_crosscheck(cfg, solvers=None, u_max: float | None = None, tol_u: dict | None = None,
                   tol_V: float = TOL_V, worst: int = 5) -> dict:
    """Closed loop of ``cfg`` (a dict or :class:`dualopt.simulate.RunConfig`) with the cross-check.

    Returns ``{"config", "tables" (per solver), "reports" (e.g. cvxpy's
    rejection of the full dual cost), "events", "metrics", "steps"}``;
    ``tables[solver]["agree_mask"]`` is kept out of the JSON (:func:`to_json`).
    """
    from dualopt.simulate import RunConfig, simulate

    rc = cfg if isinstance(cfg, RunConfig) else RunConfig.from_dict(cfg)
    plant, estimator, controller, kwargs = rc.build()
    cc = CrossCheckController(controller, solvers=solvers, u_max=u_max)
    config = rc.to_dict()
    batch = simulate(plant, estimator, cc, config=config, **kwargs)
    summary = summarise(cc, tol_u=tol_u, tol_V=tol_V, worst=worst)
    res = batch.run(0)
    return {"config": config, "tables": summary, "reports": cc.reports, "records": len(cc.records),
            "metrics": res.metrics, "events": Counter(e.kind for e in batch.events), "wrapper": cc}


def to_json(report: dict, path) -> None:
    """Write a :func:`run_crosscheck` report (without the in-memory parts)."""
    tables = {n: {k: v for k, v in e.items() if k != "agree_mask"} for n, e in report["tables"].items()}
    d = {k: v for k, v in report.items() if k not in ("wrapper", "tables")}
    d["tables"] = tables
    d["tolerances"] = {"u": "|u_s - u| <= tol_u max(1, |u|)", "V": f"V(u) - V(u_s) <= {TOL_V:g} (1 + |V(u)|)",
                       "tol_u": TOL_U}
    with open(path, "w") as fh:
        json.dump(_jsonable(d), fh, indent=1)


# ------------------------------------------------------------------ CLI
def cmd_crosscheck(args) -> int:
    from dualopt.cli import run_config_from_args

    if args.lemmas:
        from dualopt.crosscheck_lemmas import LAWS, format_lemmas, lemma_crosscheck

        if args.samples < 1:
            raise ConfigError("--samples", f"must be >= 1, got {args.samples}")
        laws = None if not args.laws else [x.strip() for x in args.laws.split(",")]
        for law in laws or []:
            if law not in LAWS:
                raise ConfigError("--laws", f"unknown law {law!r}; known: {', '.join(LAWS)}")
        rep = lemma_crosscheck(args.samples, args.seed, laws=laws, keep=args.keep)
        print(format_lemmas(rep))
        if args.out:
            with open(args.out, "w") as fh:
                json.dump(_jsonable(rep), fh, indent=1)
        return 0
    names = None if not args.solvers else [x.strip() for x in args.solvers.split(",")]
    solvers = default_solvers(names)
    rc = run_config_from_args(args)
    rep = run_crosscheck(rc, solvers=solvers, worst=args.keep)
    title = (f"crosscheck: {rc.controller} on {rc.plant} ({rc.estimator}), {rc.steps} steps, "
             f"{rep['records']} problems")
    print(format_table(rep["tables"], title))
    fd = rep["reports"].get("cvxpy-full-dual")
    if fd:
        print(f"cvxpy on the full dual cost: {fd.get('status')} ({fd.get('error')}): {fd.get('message', '')}")
    if args.out:
        to_json(rep, args.out)
    return 0


def register_cli(subparsers) -> None:
    """``dualopt crosscheck``: the options of ``simulate`` plus the cross-check's own."""
    from dualopt.cli import add_run_options

    p = subparsers.add_parser("crosscheck", help="solve every step's problem with IPOPT, polynomial roots, OSQP, "
                                                 "cvxpy and compare; or (--lemmas) check the bounds lemmas")
    add_run_options(p)
    p.add_argument("--out", help="JSON report path")
    p.add_argument("--solvers", default=None, help="comma-separated subset of bracket,global-roots,ipopt,osqp,cvxpy")
    p.add_argument("--keep", type=int, default=5, help="worst steps / counterexamples kept per solver / kind")
    p.add_argument("--lemmas", action="store_true", help="lemma cross-check over random problems instead")
    p.add_argument("--samples", type=int, default=10000, help="random problems per law (--lemmas)")
    p.add_argument("--laws", default=None, help="laws for --lemmas (default: all)")
    p.set_defaults(func=cmd_crosscheck)
