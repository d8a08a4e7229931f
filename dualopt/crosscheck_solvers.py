"""External solvers for the per-step problem (DESIGN.md principle 1).

Every solver here takes the same :class:`dualopt.problem.StepProblem` that the
controller solved and returns an :class:`Outcome` (one entry per run), so that
a cross-check is a comparison, not a second implementation:

``bracket``
    :meth:`StepProblem.solve` again on a copy (the project's own bracketing
    solver, :mod:`dualopt.solver`; a reproducibility check and its timing).
``global-roots``
    :meth:`StepProblem.global_minimiser`: all real roots of the stationarity
    polynomial ((3.22), (5.13), (6.8)) by companion eigenvalues, V evaluated at
    each (and at the box ends when |u| <= u_max), the best one. This is the
    exact global minimiser and the reference of the tests.
``ipopt``
    casadi ``nlpsol('ipopt')`` on the cost V(u) itself (not on the
    polynomial). The casadi expression is obtained by evaluating the
    *generated* cost function (``StepProblem.cost_ref``) on casadi symbols,
    so IPOPT minimises the very function the project evaluates, with exact
    first and second derivatives by automatic differentiation. One
    ``nlpsol`` per cost (built once, cached, reused across steps and runs);
    the per-step parameters are the casadi parameter vector ``p``. Several
    starts (the two printed bounds, 0, their midpoint and a spread); the raw
    IPOPT ``return_status`` of the chosen start is kept.
``osqp``, ``cvxpy``
    Only for the variants that are quadratic programs
    :math:`\\min_u q_2 u^2 + q_1 u + q_0` (optionally :math:`|u| \\le u_{max}`):
    the Taylor model (3.24), the weighted one-step-ahead cost (3.7), cautious
    (5.3), Padilla (5.9)/(5.10) and Goodwin (5.5)-(5.7) where its curvature
    :math:`q_2 = \\hat b_1^2 + \\alpha - \\lambda P_{bb} > 0`. A non-convex
    quadratic (:math:`q_2 \\le 0`) is reported as ``nonconvex``, never solved.
    The OSQP workspace is set up once per law and updated each step
    (``update(Px=, q=, u=)``); the cvxpy problem is built once per law with
    :class:`cvxpy.Parameter` s (DPP, ``problem.is_dpp()``) and re-solved.

The full dual cost with the learning term :math:`\\lambda/(1 + h^Th)` ((3.14),
(5.11), (6.3b)) is not convex in u (it is the sum of a convex quadratic and a
bump :math:`\\lambda/(M + u^2)` that is concave near u = 0): cvxpy's DCP
analysis rejects it (``cvxpy.error.DCPError``). :func:`cvxpy_full_dual`
builds it, checks ``is_dcp()`` and reports the rejection as data; it is what
the cross-check reports for the dual laws in the ``cvxpy`` row.

No solver raises out of :meth:`solve`: any exception becomes the per-run
status ``error:<ExceptionName>``.
"""

from __future__ import annotations

import __future__ as _future
import inspect
import re
import time
from dataclasses import dataclass, field

import numpy as np

from dualopt.extras import require
from dualopt.problem import StepProblem, resolve

QUADRATIC_COST = "dualopt.problem:quadratic_cost"

#: IPOPT statuses counted as success.
IPOPT_SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


# ------------------------------------------------------------------ outcome
@dataclass
class Outcome:
    """One solver on one StepProblem (``R`` runs).

    Attributes
    ----------
    solver : str
    u, V : (R,) float
        The solver's minimiser and the problem's cost there (``StepProblem.V``,
        i.e. the project's generated cost, for every solver); NaN when none.
    status : (R,) object
        The solver's own status string (IPOPT's raw ``return_status``, OSQP's
        ``info.status``, cvxpy's ``problem.status``), or ``nonconvex``,
        ``not-applicable``, ``error:<Exception>``.
    success : (R,) bool
        The solver reports a solution.
    seconds : (R,) float
        Wall time per run (batched solvers: the batch time divided by R).
    extra : dict
        Solver specifics (e.g. IPOPT's statuses of every start).
    """

    solver: str
    u: np.ndarray
    V: np.ndarray
    status: np.ndarray
    success: np.ndarray
    seconds: np.ndarray
    extra: dict = field(default_factory=dict)

    @classmethod
    def empty(cls, solver: str, R: int, status: str) -> "Outcome":
        """An outcome of R runs none of which was solved, all with ``status``."""
        return cls(solver, np.full(R, np.nan), np.full(R, np.nan), np.full(R, status, dtype=object),
                   np.zeros(R, bool), np.zeros(R))


def _effective_u_max(prob: StepProblem, u_max):
    return prob.u_max if u_max is None else float(u_max)


def quadratic_form(prob: StepProblem):
    """``(q2, q1, q0)`` (each ``(R,)``) when V is a quadratic in u, else None.

    The closed-form laws expose their cost as ``dualopt.problem:quadratic_cost``
    with parameters ``q2, q1, q0`` (the generated ``*_quadratic`` forms of
    (3.7), (3.24), (5.3), (5.5)-(5.7), (5.9)).
    """
    if prob.cost_ref != QUADRATIC_COST:
        return None
    return prob.params["q2"], prob.params["q1"], prob.params["q0"]


def no_minimum(prob: StepProblem, u_max) -> np.ndarray:
    """(R,) bool: a quadratic problem with :math:`q_2 \\le 0` and no input bound (no minimiser)."""
    q = quadratic_form(prob)
    if q is None or u_max is not None:
        return np.zeros(prob.R, bool)
    return ~(q[0] > 0)


# ------------------------------------------------------------------ bracketing (the project's)
class BracketCheck:
    """The project's bracketing solver run again on a copy of the problem."""

    name = "bracket"

    def __init__(self, method: str = "chandrupatla", **solve_kw):
        self.method = method
        self.solve_kw = solve_kw

    def applicable(self, prob: StepProblem):
        """``(True, "")`` when this solver can check ``prob``, else ``(False, why)``."""
        if quadratic_form(prob) is not None:
            return False, "closed-form law (no bracket to solve)"
        if not np.any(np.isfinite(prob.bounds[0]) | np.isfinite(prob.bounds[1])):
            return False, "no printed bounds for this law"
        return True, ""

    def solve(self, prob: StepProblem, u_max=None) -> Outcome:
        """Minimise ``prob``'s V per run (within ``u_max``, default the problem's own bound)."""
        R = prob.R
        um = _effective_u_max(prob, u_max)
        if um is not None and not um > 0:
            return Outcome.empty(self.name, R, "infeasible-bound")
        try:
            cp = prob.subset(np.arange(R))
            t = time.perf_counter()
            res = cp.solve(self.method, u_max=um, **self.solve_kw)
            dt = (time.perf_counter() - t) / R
            u = res.root.copy()
            return Outcome(self.name, u, prob.V(u), res.flag.astype(object), res.converged.copy(), np.full(R, dt),
                           {"bracket_valid": res.bracket_valid.copy()})
        except Exception as exc:  # reported, never raised
            return Outcome.empty(self.name, R, f"error:{type(exc).__name__}")


# ------------------------------------------------------------------ global roots
class GlobalRootsCheck:
    """Global minimiser over all real roots of the stationarity polynomial (and the box ends)."""

    name = "global-roots"

    def applicable(self, prob: StepProblem):
        """``(True, "")`` when this solver can check ``prob``, else ``(False, why)``."""
        return True, ""

    def solve(self, prob: StepProblem, u_max=None) -> Outcome:
        """Minimise ``prob``'s V per run (within ``u_max``, default the problem's own bound)."""
        R = prob.R
        um = _effective_u_max(prob, u_max)
        if um is not None and not um > 0:
            return Outcome.empty(self.name, R, "infeasible-bound")
        try:
            t = time.perf_counter()
            g = prob.global_minimiser(u_max=um)
            dt = (time.perf_counter() - t) / R
        except Exception as exc:
            return Outcome.empty(self.name, R, f"error:{type(exc).__name__}")
        ok = np.isfinite(g.u)
        status = np.where(ok, "solved", "no-finite-minimiser").astype(object)
        nm = no_minimum(prob, um)
        status[nm] = "nonconvex"
        ok &= ~nm
        u = np.where(ok, g.u, np.nan)
        return Outcome(self.name, u, np.where(ok, g.V, np.nan), status, ok, np.full(R, dt),
                       {"n_real": g.n_real, "at_bound": g.at_bound})


# ------------------------------------------------------------------ casadi / IPOPT
class _NumpyOnCasadi:
    """The few ``numpy`` names a generated cost body uses, mapped to casadi.

    The generated costs are elementwise arithmetic wrapped in
    ``numpy.asarray`` / ``numpy.broadcast_shapes`` / ``_full`` (shape
    bookkeeping only); on a scalar casadi symbol those are the identity.
    """

    float64 = float

    @staticmethod
    def asarray(x, dtype=None):
        return x

    @staticmethod
    def broadcast_shapes(*shapes):
        return ()

    def __getattr__(self, name):
        import casadi as ca

        table = {"sqrt": ca.sqrt, "abs": ca.fabs, "fabs": ca.fabs, "sign": ca.sign, "maximum": ca.fmax,
                 "minimum": ca.fmin, "exp": ca.exp, "log": ca.log, "where": ca.if_else}
        if name in table:
            return table[name]
        raise AttributeError(f"numpy.{name} has no casadi counterpart in the cost tracer")


def casadi_cost(cost_ref: str, n_params: int):
    """The generated cost ``cost_ref`` as a casadi SX expression.

    Returns ``(u, p, f)``: ``u`` scalar SX symbol, ``p`` SX parameter vector
    (in ``StepProblem.param_names`` order), ``f`` = V(u, p). The function is
    first called on the symbols directly (pure arithmetic, e.g.
    :func:`dualopt.problem.quadratic_cost`); otherwise its source is
    re-executed with ``numpy`` mapped by :class:`_NumpyOnCasadi`. Raises
    ``TypeError`` when neither works (the law is then reported as not
    applicable for IPOPT).
    """
    ca = require("casadi", "crosscheck", "the IPOPT cross-check")

    func = resolve(cost_ref)
    u = ca.SX.sym("u")
    p = ca.SX.sym("p", n_params)
    args = [u] + [p[i] for i in range(n_params)]
    try:
        f = func(*args)
        if isinstance(f, (ca.SX, ca.MX, ca.DM)):
            return u, p, ca.SX(f)
    except Exception:
        pass
    try:
        src = inspect.getsource(func)
        ns = dict(func.__globals__)
        ns["numpy"] = ns["np"] = _NumpyOnCasadi()
        ns["_full"] = lambda x, shape: x
        code = compile(src, inspect.getsourcefile(func) or "<cost>", "exec",
                       flags=_future.annotations.compiler_flag, dont_inherit=True)
        exec(code, ns)
        f = ns[func.__name__](*args)
    except Exception as exc:
        raise TypeError(f"cannot trace {cost_ref} on casadi symbols: {exc}") from None
    if not isinstance(f, (ca.SX, ca.DM)):
        raise TypeError(f"cannot trace {cost_ref} on casadi symbols (got {type(f).__name__})")
    return u, p, ca.SX(f)


_IPOPT_CACHE: dict = {}


def ipopt_solver(cost_ref: str, param_names: tuple, options: dict | None = None):
    """``(nlpsol, V Function)`` for a cost, built once and cached (keyed by cost, params, options).

    ``options`` are IPOPT options without the ``ipopt.`` prefix (merged over
    ``print_level=0``, ``sb='yes'``, ``tol=1e-12``, ``bound_relax_factor=0`` so that
    an active bound |u| <= u_max is met exactly, not to IPOPT's default
    relaxation of 1e-8); ``print_time`` is off.
    """
    ca = require("casadi", "crosscheck", "the IPOPT cross-check")

    opts = {"print_level": 0, "sb": "yes", "tol": 1e-12, "acceptable_tol": 1e-9, "max_iter": 200,
            "bound_relax_factor": 0.0}
    opts.update(options or {})
    key = (cost_ref, tuple(param_names), tuple(sorted(opts.items())))
    if key not in _IPOPT_CACHE:
        u, p, f = casadi_cost(cost_ref, len(param_names))
        nlp_opts: dict[str, object] = {"print_time": False, "error_on_fail": False, "verbose": False}
        nlp_opts.update({f"ipopt.{k}": v for k, v in opts.items()})
        tag = re.sub("_+", "_", re.sub("[^A-Za-z0-9]", "_", cost_ref)).strip("_")
        S = ca.nlpsol(f"cc_{tag}", "ipopt", {"x": u, "p": p, "f": f}, nlp_opts)
        F = ca.Function(f"V_{tag}", [u, p], [f])
        _IPOPT_CACHE[key] = (S, F)
    return _IPOPT_CACHE[key]


class IpoptCheck:
    """casadi + IPOPT on V(u) from several starts; see the module docstring.

    Parameters
    ----------
    options : dict, optional
        IPOPT options (e.g. ``{"max_iter": 1}`` to provoke non-convergence).
    spread : sequence of float
        Extra starts :math:`\\pm s \\cdot \\max(1, |u_c|, |u_l|)` for each s.
    """

    name = "ipopt"

    def __init__(self, options: dict | None = None, spread=(1.0, 10.0)):
        self.options = dict(options or {})
        self.spread = tuple(float(s) for s in spread)
        self._untraceable: dict = {}

    def applicable(self, prob: StepProblem):
        """``(True, "")`` when this solver can check ``prob``, else ``(False, why)``."""
        if prob.cost_ref in self._untraceable:
            return False, self._untraceable[prob.cost_ref]
        try:
            ipopt_solver(prob.cost_ref, prob.param_names, self.options)
        except TypeError as exc:
            self._untraceable[prob.cost_ref] = str(exc)
            return False, str(exc)
        return True, ""

    def starts(self, prob: StepProblem, r: int, u_max) -> list[float]:
        """u_c, u_l (the printed bounds), 0, their midpoint and the spread (clipped to the box)."""
        b = [float(prob.bounds[0][r]), float(prob.bounds[1][r])]
        fin = [x for x in b if np.isfinite(x)]
        scale = max([1.0] + [abs(x) for x in fin])
        xs = fin + [0.0] + ([0.5 * (fin[0] + fin[1])] if len(fin) == 2 else [])
        for s in self.spread:
            xs += [s * scale, -s * scale]
        if u_max is not None and u_max > 0:
            xs = [float(np.clip(x, -u_max, u_max)) for x in xs]
        out: list[float] = []
        for x in xs:
            if not any(abs(x - y) <= 1e-12 * (1 + abs(y)) for y in out):
                out.append(x)
        return out

    def solve(self, prob: StepProblem, u_max=None) -> Outcome:
        """Minimise ``prob``'s V per run (within ``u_max``, default the problem's own bound)."""
        R = prob.R
        um = _effective_u_max(prob, u_max)
        try:
            S, F = ipopt_solver(prob.cost_ref, prob.param_names, self.options)
        except Exception as exc:
            return Outcome.empty(self.name, R, f"error:{type(exc).__name__}")
        out = Outcome.empty(self.name, R, "not-solved")
        out.extra["starts"] = [None] * R
        nm = no_minimum(prob, um)
        lbx, ubx = (-np.inf, np.inf) if um is None else (-um, um)
        P = np.stack([prob.params[n] for n in prob.param_names], axis=1)
        for r in range(R):
            if nm[r]:
                out.status[r] = "nonconvex"
                continue
            t = time.perf_counter()
            best = None
            statuses = []
            try:
                for x0 in self.starts(prob, r, um):
                    sol = S(x0=x0, p=P[r], lbx=lbx, ubx=ubx)
                    st = S.stats().get("return_status", "unknown")
                    x = float(sol["x"])
                    Vx = float(prob.V(np.full(R, x))[r]) if np.isfinite(x) else np.inf
                    ok = st in IPOPT_SUCCESS and np.isfinite(Vx)
                    statuses.append((x0, st))
                    cand = (not ok, Vx if np.isfinite(Vx) else np.inf, x, st)
                    if best is None or cand[:2] < best[:2]:
                        best = cand
                if best is None:
                    out.status[r] = "no-start"
                else:
                    failed, Vx, x, st = best
                    out.u[r], out.V[r], out.status[r], out.success[r] = x, Vx, st, not failed
            except Exception as exc:
                out.status[r] = f"error:{type(exc).__name__}"
            out.seconds[r] = time.perf_counter() - t
            out.extra["starts"][r] = statuses
        return out


# ------------------------------------------------------------------ OSQP
class OsqpCheck:
    """OSQP on :math:`\\min q_2 u^2 + q_1 u` s.t. :math:`u \\le u_{max},\\ -u \\le u_{max}`.

    The bound is written as two one-sided rows so that a mistaken
    ``u_max < 0`` is an empty feasible set that OSQP itself reports
    (``primal infeasible``) -- an ``l > u`` box would be rejected by
    ``update`` with only a message on stderr. One workspace per law, set up
    once and updated each step. Tolerances ``eps_abs = eps_rel = 1e-10``
    (OSQP's defaults, 1e-3, give errors of order 1e-4 in u).
    """

    name = "osqp"

    def __init__(self, eps: float = 1e-10, max_iter: int = 20000, settings: dict | None = None):
        osqp = require("osqp", "crosscheck", "the OSQP cross-check")

        polish = "polishing" if int(osqp.__version__.split(".")[0]) >= 1 else "polish"
        self.settings = {"verbose": False, "eps_abs": eps, "eps_rel": eps, "max_iter": max_iter, polish: False}
        self.settings.update(settings or {})
        self._ws: dict = {}

    def applicable(self, prob: StepProblem):
        """``(True, "")`` when this solver can check ``prob``, else ``(False, why)``."""
        if quadratic_form(prob) is None:
            return False, "not a quadratic program (the dual cost lam/(1+h'h) is not convex)"
        return True, ""

    def _workspace(self, law: str):
        if law not in self._ws:
            import osqp
            import scipy.sparse as sp

            m = osqp.OSQP()
            m.setup(P=sp.csc_matrix(np.array([[1.0]])), q=np.zeros(1), A=sp.csc_matrix(np.array([[1.0], [-1.0]])),
                    l=np.full(2, -np.inf), u=np.full(2, np.inf), **self.settings)
            self._ws[law] = m
        return self._ws[law]

    def solve(self, prob: StepProblem, u_max=None) -> Outcome:
        """Minimise ``prob``'s V per run (within ``u_max``, default the problem's own bound)."""
        R = prob.R
        q = quadratic_form(prob)
        if q is None:
            return Outcome.empty(self.name, R, "not-applicable")
        um = _effective_u_max(prob, u_max)
        out = Outcome.empty(self.name, R, "not-solved")
        try:
            m = self._workspace(prob.law)
        except Exception as exc:
            return Outcome.empty(self.name, R, f"error:{type(exc).__name__}")
        ub = np.full(2, np.inf if um is None else float(um))
        q2, q1, q0 = q
        for r in range(R):
            if not (np.isfinite(q2[r]) and np.isfinite(q1[r])):
                out.status[r] = "non-finite-data"
                continue
            if not q2[r] > 0:
                out.status[r] = "nonconvex"
                continue
            t = time.perf_counter()
            try:
                m.update(Px=np.array([2.0 * q2[r]]), q=np.array([q1[r]]), u=ub)
                try:
                    res = m.solve(raise_error=False)
                except TypeError:  # osqp < 1.0
                    res = m.solve()
                st = str(res.info.status)
                x = float(res.x[0]) if res.x is not None else np.nan
                ok = st == "solved" and np.isfinite(x)
                out.status[r], out.success[r] = st, ok
                if ok:
                    out.u[r] = x
                    out.V[r] = (q2[r] * x + q1[r]) * x + q0[r]
            except Exception as exc:
                out.status[r] = f"error:{type(exc).__name__}"
            out.seconds[r] = time.perf_counter() - t
        return out


# ------------------------------------------------------------------ cvxpy
class CvxpyCheck:
    """cvxpy (DPP, re-solved) on the same QP; the full dual cost is reported as rejected.

    Two problems per law, built once: without a bound and with
    :math:`u \\le u_{max}, -u \\le u_{max}`; ``q2`` is a nonnegative
    Parameter so that ``q2 * square(u)`` is DCP and the problems are DPP.
    ``solver`` defaults to CLARABEL (an interior-point method, independent of
    the OSQP row).
    """

    name = "cvxpy"

    def __init__(self, solver: str = "CLARABEL"):
        self.solver = solver
        self._problems: dict = {}
        self._rejected: dict = {}

    def applicable(self, prob: StepProblem):
        """``(True, "")`` when this solver can check ``prob``, else ``(False, why)``."""
        if quadratic_form(prob) is None:
            if prob.law not in self._rejected:
                self._rejected[prob.law] = cvxpy_full_dual(prob)
            rep = self._rejected[prob.law]
            return False, rep["message"]
        return True, ""

    def problem(self, law: str, bounded: bool):
        """The cached DPP problem ``(problem, u, q2, q1, u_max)`` for a law."""
        key = (law, bounded)
        if key not in self._problems:
            cp = require("cvxpy", "crosscheck", "the cvxpy cross-check")

            u = cp.Variable(name="u")
            q2 = cp.Parameter(nonneg=True, name="q2")
            q1 = cp.Parameter(name="q1")
            um = cp.Parameter(name="u_max")
            cons = [u <= um, -u <= um] if bounded else []
            pr = cp.Problem(cp.Minimize(q2 * cp.square(u) + q1 * u), cons)
            assert pr.is_dpp()
            self._problems[key] = (pr, u, q2, q1, um)
        return self._problems[key]

    def solve(self, prob: StepProblem, u_max=None) -> Outcome:
        """Minimise ``prob``'s V per run (within ``u_max``, default the problem's own bound)."""
        R = prob.R
        q = quadratic_form(prob)
        if q is None:
            return Outcome.empty(self.name, R, "not-applicable")
        um = _effective_u_max(prob, u_max)
        out = Outcome.empty(self.name, R, "not-solved")
        try:
            pr, u, p2, p1, pum = self.problem(prob.law, um is not None)
        except Exception as exc:
            return Outcome.empty(self.name, R, f"error:{type(exc).__name__}")
        q2, q1, q0 = q
        for r in range(R):
            if not (np.isfinite(q2[r]) and np.isfinite(q1[r])):
                out.status[r] = "non-finite-data"
                continue
            if not q2[r] > 0:
                out.status[r] = "nonconvex"
                continue
            t = time.perf_counter()
            try:
                p2.value, p1.value = float(q2[r]), float(q1[r])
                if um is not None:
                    pum.value = float(um)
                pr.solve(solver=self.solver)
                st = str(pr.status)
                x = np.nan if u.value is None else float(u.value)
                ok = st == "optimal" and np.isfinite(x)
                out.status[r], out.success[r] = st, ok
                if ok:
                    out.u[r] = x
                    out.V[r] = (q2[r] * x + q1[r]) * x + q0[r]
            except Exception as exc:
                out.status[r] = f"error:{type(exc).__name__}"
            out.seconds[r] = time.perf_counter() - t
        return out


def cvxpy_full_dual(prob: StepProblem) -> dict:
    """Try to pose the full dual cost of a law in cvxpy; report (never raise) the rejection.

    For the projection cost (3.14)/(4.4)
    :math:`(b_1u + \\epsilon)^2 + \\alpha u^2 + \\lambda\\,\\mathrm{inv\\_pos}(M + u^2)`,
    the least-squares cost (5.11) with :math:`1 + h^TPh = P_{bb}u^2 + 2P_{bc}^Tz\\,u + z^TP_{cc}z + 1`
    and the pole-placement cost (6.3b) the learning term is
    ``inv_pos`` of a convex expression, which DCP cannot certify (it is not
    convex): ``is_dcp()`` is False and ``solve`` raises
    ``cvxpy.error.DCPError``. Returns ``{"law", "status": "rejected" |
    "not-attempted" | "accepted", "error", "is_dcp", "message"}``.
    """
    cp = require("cvxpy", "crosscheck", "the cvxpy DCP check")

    P = {k: float(v[0]) for k, v in prob.params.items()}
    u = cp.Variable(name="u")
    ref = prob.cost_ref.rsplit(":", 1)[0].rsplit(".", 1)[-1]
    try:
        if ref == "dual_projection":
            f = cp.square(P["b1"] * u + P["free_err"]) + P["alpha"] * cp.square(u) + max(P["lam"], 0) * cp.inv_pos(
                P["M"] + cp.square(u))
        elif ref == "dual_ls":
            hPh1 = P["P_bb"] * cp.square(u) + 2 * P["Pbc_z"] * u + P["zPccz"] + 1
            f = cp.square(P["b1"] * u + P["free_err"]) + P["alpha"] * cp.square(u) + max(P["lam"], 0) * cp.inv_pos(hPh1)
        elif ref == "dual_pole_placement":
            f = (0.5 * (P["alpha"] + P["s1"]) * cp.square(u) + P["s0"] * u
                 + 0.5 * max(P["lam"], 0) * cp.inv_pos(P["M"] + cp.square(u)))
        else:
            return {"law": prob.law, "status": "not-attempted", "error": None, "is_dcp": None,
                    "message": f"{prob.law}: cost {prob.cost_ref} is not a quadratic program; cvxpy not attempted"}
        pr = cp.Problem(cp.Minimize(f))
        is_dcp = bool(pr.is_dcp())
        pr.solve()
    except cp.error.DCPError as exc:
        return {"law": prob.law, "status": "rejected", "error": "DCPError", "is_dcp": False,
                "message": f"cvxpy rejects the full dual cost of {prob.law} (DCPError: lam/(1+h'h) is not convex)",
                "detail": str(exc).splitlines()[0]}
    except Exception as exc:
        return {"law": prob.law, "status": "rejected", "error": type(exc).__name__, "is_dcp": None,
                "message": f"cvxpy failed on the full dual cost of {prob.law}: {type(exc).__name__}"}
    return {"law": prob.law, "status": "accepted", "error": None, "is_dcp": is_dcp,
            "message": f"cvxpy accepted the dual cost of {prob.law} (lam = 0?)", "value": pr.value}


def default_solvers(names=None, ipopt_options: dict | None = None) -> list:
    """The cross-check solvers by name (default: all five)."""
    table = {"bracket": lambda: BracketCheck(), "global-roots": lambda: GlobalRootsCheck(),
             "ipopt": lambda: IpoptCheck(ipopt_options), "osqp": lambda: OsqpCheck(), "cvxpy": lambda: CvxpyCheck()}
    names = list(table) if names is None else list(names)
    for n in names:
        if n not in table:
            from dualopt.errors import ConfigError

            raise ConfigError("--solvers", f"unknown solver {n!r}; known: {', '.join(table)}")
    return [table[n]() for n in names]
