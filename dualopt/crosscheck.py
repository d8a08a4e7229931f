"""The cross-check layer: external solvers on the controller's own per-step problems.

DESIGN.md principle 1: what a controller minimises at a step is a value, a
:class:`dualopt.problem.StepProblem`. This module runs a closed loop with the
project's own solver and, at every step, hands that same object to every
applicable solver of :mod:`dualopt.crosscheck_solvers` (the project's
bracketing solver again, all real roots of the stationarity polynomial,
casadi/IPOPT on V(u), OSQP and cvxpy on the quadratic-program variants), then
tabulates the comparison. ``dualopt crosscheck --lemmas`` runs the lemma
cross-check of :mod:`dualopt.crosscheck_lemmas` instead.

How a step's problem is obtained: every law keeps it in
``controller.last_problem`` (read after each ``control`` call by
:class:`CrossCheckController`, which wraps the controller without changing
it): the dual and closed-form laws of :mod:`dualopt.controllers.dual` and the
certainty-equivalence laws of :mod:`dualopt.controllers.certainty` (``str``,
``one-step-ahead``, ``cautious``: their quadratics (3.7)/(3.41), (3.12), (5.3)
built with :func:`dualopt.problem.quadratic_problem`, as for the closed-form
dual laws). The problem carries the law's input bound ``u_max``.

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

from collections import Counter
from typing import Any

import numpy as np

from dualopt.atomic import write_json
from dualopt.controllers.base import ControlOutput, Controller, StepContext
from dualopt.crosscheck_solvers import (
    Outcome,
    cvxpy_full_dual,
    default_solvers,
    quadratic_form,
)
from dualopt.problem import StepProblem, quadratic_problem  # noqa: F401  (re-exported for the cross-check API)

TOL_U = {"bracket": 1e-9, "global-roots": 1e-9, "ipopt": 1e-6, "osqp": 1e-5, "cvxpy": 1e-5}
TOL_V = 1e-9


# ------------------------------------------------------------------ problems of the CE laws
def ce_problem(controller: Controller, ctx: StepContext, out: ControlOutput) -> StepProblem | None:
    """The step's problem of a law (its ``last_problem``), or None if it exposes none.

    The certainty-equivalence laws (``str``, ``one-step-ahead`` /
    ``certainty-equivalence``, ``cautious``) keep their quadratic
    ((3.7)/(3.41), (3.12), (5.3)) in ``last_problem`` like the dual laws, built
    by the same :func:`dualopt.problem.quadratic_problem`; nothing is rebuilt
    here. ``ctx`` and ``out`` are unused (kept for the signature).
    """
    return getattr(controller, "last_problem", None)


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

    def check_run(self, **run):
        check = getattr(self.inner, "check_run", None)
        if check is not None:
            check(**run)

    def config(self):
        return self.inner.config()

    def __getattr__(self, name):  # e.g. hold_estimate helpers of the wrapped law
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    def _problem(self, out) -> StepProblem | None:
        prob = getattr(self.inner, "last_problem", None)
        if prob is not None and prob is not self._last:
            self._last = prob
            if prob.u is None:
                prob.u = np.asarray(out.u, float)
            return prob
        return None  # none, or stale (the law did not build one this step)

    def control(self, ctx: StepContext) -> ControlOutput:
        out = self.inner.control(ctx)
        try:
            prob = self._problem(out)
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
        sub = prob if rows.size == prob.R else prob.subset(rows)  # subset keeps u, which _problem has set
        um = self.u_max  # None: the problem's own u_max (every law's StepProblem carries its bound)
        u = np.asarray(sub.u, float).copy()
        rec: dict = {"k": ctx.k, "rows": rows, "problem": sub, "u": u, "V": sub.V(u), "outcomes": {}}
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
        du: Any  # lists of per-record arrays, then (below) their concatenation
        dV: Any
        succ: Any
        secs: Any
        status: Any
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
    write_json(path, d, indent=1)


# ------------------------------------------------------------------ CLI
def cmd_crosscheck(args) -> int:
    """``dualopt crosscheck``: a run's per-step problems solved again by independent solvers, or (``--lemmas``) the printed bounds on random problems; prints the table, returns the exit status."""
    from dualopt.atomic import check_output
    from dualopt.cli import run_config_from_args

    if args.out is not None:
        check_output(args.out, "--out")
    if args.lemmas:
        from dualopt.crosscheck_lemmas import format_lemmas, lemma_crosscheck

        laws = None if not args.laws else [x.strip() for x in args.laws.split(",")]
        rep = lemma_crosscheck(args.samples, args.seed, laws=laws, keep=args.keep)
        print(format_lemmas(rep))
        if args.out:
            write_json(args.out, rep, indent=1)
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
