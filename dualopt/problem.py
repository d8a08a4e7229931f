"""The per-step problem object (DESIGN.md principle 1).

What a dual controller minimises at time k-1 is a value: a :class:`StepProblem`
holds the law's name, references to its generated cost V(u), dV/du, d2V/du2,
the per-run parameters (a dict of ``(R,)`` arrays), the stationarity quintic's
coefficients (``(R, 6)``, highest power first), the printed bracket of the
thesis's Lemma 1 and, once solved, the chosen u and the solver status.

Every solver takes the same object: :meth:`StepProblem.solve` (the bracketing
solvers of :mod:`dualopt.solver`), :meth:`StepProblem.global_minimiser`
(all real roots of the quintic), and the cross-check layer (IPOPT, OSQP,
cvxpy) through :meth:`StepProblem.V` / :meth:`StepProblem.dV` and
:meth:`StepProblem.scalar_problem`. :meth:`to_dict` / :meth:`from_dict` make a
single run's problem a JSON document (events, pinned counterexamples).
"""

from __future__ import annotations

import functools
import importlib
import inspect
import re
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from dualopt import solver as _solver
from dualopt.result import Event, _jsonable

#: Where cost functions may come from: the generated code, and the two hand-written families the
#: laws build problems from (the quadratic CE costs, the min-max law of ch. 6).
GENERATED_PACKAGE = "dualopt._generated"
IN_PACKAGE_COSTS = frozenset({
    "dualopt.problem:quadratic_cost", "dualopt.problem:quadratic_dcost", "dualopt.problem:quadratic_d2cost",
    "dualopt.controllers.dual:minmax_cost", "dualopt.controllers.dual:minmax_dcost",
})
_GENERATED_REF = re.compile(r"dualopt\._generated\.[a-z][a-z0-9_]*:[A-Za-z][A-Za-z0-9_]*")


def check_ref(ref, field: str = "problem.cost") -> str:
    """``ref`` if it names a generated function (``dualopt._generated.MODULE:NAME``) or a known in-package cost.

    A problem read from a file names its cost functions as text; anything else
    (``builtins:print``, a module of the user's) is refused, never imported.
    """
    from dualopt.errors import ConfigError

    if not isinstance(ref, str) or not (ref in IN_PACKAGE_COSTS or _GENERATED_REF.fullmatch(ref)):
        raise ConfigError(field, f"must name a function of {GENERATED_PACKAGE} (\"{GENERATED_PACKAGE}.MODULE:NAME\"), "
                                 f"got {ref!r}")
    return ref


@functools.lru_cache(maxsize=256)  # called at every cost evaluation: check and import once per reference
def resolve(ref: str, field: str = "problem.cost") -> Callable:
    """``"dualopt._generated.module:function"`` -> the function (only references :func:`check_ref` allows)."""
    from dualopt.errors import ConfigError

    mod, _, name = check_ref(ref, field).partition(":")
    try:
        func = getattr(importlib.import_module(mod), name, None)
    except ImportError:
        raise ConfigError(field, f"no generated module {mod!r}") from None
    if not inspect.isfunction(func):
        raise ConfigError(field, f"{ref!r} is not a function")
    return func


@dataclass
class StepProblem:
    """One step of a dual law for a batch of runs: minimise V(u) over u(k-1).

    Attributes
    ----------
    law : str
        Registered controller name (``"dual-projection"``, ...).
    cost_ref, dcost_ref, d2cost_ref : str
        ``"module:function"`` of the generated V(u, *params), dV/du and
        d2V/du2 (``d2cost_ref`` may be None).
    param_names : tuple of str
        Positional parameter order of the generated functions after ``u``.
    params : dict of str -> (R,) array
    quintic : (R, 6) array
        Coefficients of the stationarity polynomial, highest power first
        ((3.22), (5.13), (6.8)); its real roots are the stationary points of V.
    bounds : tuple of two (R,) arrays
        The printed bounds (Lemma 1), in the order of ``bound_names``
        (e.g. ``("u_c", "u_l")``).
    bound_names : tuple of str
    k : int
        Time index (the step computing y(k)); -1 when unknown.
    u_max : float or None
        Optional input bound |u| <= u_max.
    u, status : (R,) arrays or None
        Chosen u(k-1) and :class:`dualopt.solver.Status` codes after a solve.
    result : SolveResult or None
    meta : dict
        Anything else a law wants to keep with the problem (JSON-friendly).
    """

    law: str
    cost_ref: str
    dcost_ref: str
    d2cost_ref: str | None
    param_names: tuple
    params: dict
    quintic: np.ndarray
    bounds: tuple
    bound_names: tuple = ("u_c", "u_l")
    k: int = -1
    u_max: float | None = None
    u: np.ndarray | None = None
    status: np.ndarray | None = None
    result: _solver.SolveResult | None = None
    meta: dict = field(default_factory=dict)

    # ---------------------------------------------------------------- basics
    def __post_init__(self):
        self.params = {k: np.atleast_1d(np.asarray(v, dtype=float)) for k, v in self.params.items()}
        self.quintic = np.atleast_2d(np.asarray(self.quintic, dtype=float))
        self.bounds = tuple(np.atleast_1d(np.asarray(b, dtype=float)) for b in self.bounds)
        self.param_names = tuple(self.param_names)
        self.bound_names = tuple(self.bound_names)

    @property
    def R(self) -> int:
        """Number of runs."""
        return int(self.quintic.shape[0])

    @property
    def lo(self) -> np.ndarray:
        """Lower end of each run's bracket (R,)."""
        return np.minimum(*self.bounds)

    @property
    def hi(self) -> np.ndarray:
        """Upper end of each run's bracket (R,)."""
        return np.maximum(*self.bounds)

    def _args(self, u):
        u = np.asarray(u, dtype=float)
        shape = (-1,) + (1,) * (u.ndim - 1)
        return [u] + [self.params[n].reshape(shape) for n in self.param_names]

    def _call(self, ref, u):
        with np.errstate(all="ignore"):
            out = resolve(ref)(*self._args(u))
        return np.broadcast_to(np.asarray(out, dtype=float), np.shape(u)).copy()

    def V(self, u) -> np.ndarray:
        """The cost V(u) elementwise; ``u`` is ``(R,)`` or ``(R, K)``."""
        return self._call(self.cost_ref, u)

    def dV(self, u) -> np.ndarray:
        """dV/du elementwise (the stationarity function whose root is sought)."""
        return self._call(self.dcost_ref, u)

    def d2V(self, u) -> np.ndarray:
        """d2V/du2 at ``u`` (R,) from the generated second derivative; ValueError if the law has none."""
        if self.d2cost_ref is None:
            raise ValueError(f"{self.law}: no generated d2cost")
        return self._call(self.d2cost_ref, u)

    # ---------------------------------------------------------------- solving
    def bracket_valid(self) -> np.ndarray:
        """Sign change of dV/du over the printed bounds (a root at a bound counts)."""
        return _solver.check_bracket(self.dV(self.bounds[0]), self.dV(self.bounds[1]))

    def solve(self, method: str = "chandrupatla", *, xtol: float = 1e-12, rtol: float = 4 * np.finfo(float).eps,
              maxiter: int = 200, u_max: float | None = None) -> _solver.SolveResult:
        """Solve with :func:`dualopt.solver.solve_bracketed`; sets ``u``, ``status``, ``result``.

        The status is final: the solver decides ``bracket-invalid`` versus
        ``bracket-roundoff`` (global minimiser between the printed bounds), so
        solving the same problem (or a :meth:`subset` copy) again gives the
        same ``status`` and ``u`` the controller got. ``method="newton"``
        needs ``d2cost_ref``; without it Chandrupatla's method is used.
        """
        if u_max is None:
            u_max = self.u_max
        self.u_max = u_max
        method_ = method
        if method == "newton" and self.d2cost_ref is None:
            method_ = "chandrupatla"
        res = _solver.solve_bracketed(
            self.dV, self.bounds[0], self.bounds[1], method=method_,
            d2cost=self.d2V if self.d2cost_ref is not None else None,
            cost=self.V, coeffs=self.quintic, u_max=u_max, xtol=xtol, rtol=rtol, maxiter=maxiter)
        self.result = res
        self.u = res.root
        self.status = res.status
        return res

    def global_minimiser(self, u_max: float | None = None) -> _solver.GlobalMin:
        """The minimiser of V over all real roots of the quintic (and box ends)."""
        return _solver.global_minimise(self.V, self.quintic, u_max=u_max if u_max is not None else self.u_max)

    # ---------------------------------------------------------------- subsets, JSON
    def subset(self, rows) -> "StepProblem":
        """The problem restricted to some runs (an index array or bool mask)."""
        rows = np.arange(self.R)[rows]
        sub = StepProblem(
            law=self.law, cost_ref=self.cost_ref, dcost_ref=self.dcost_ref, d2cost_ref=self.d2cost_ref,
            param_names=self.param_names, params={k: v[rows] for k, v in self.params.items()},
            quintic=self.quintic[rows], bounds=tuple(b[rows] for b in self.bounds), bound_names=self.bound_names,
            k=self.k, u_max=self.u_max, meta=dict(self.meta))
        if self.u is not None:
            sub.u = self.u[rows]
        if self.status is not None:
            sub.status = self.status[rows]
        return sub

    def to_dict(self, run: int | None = None) -> dict:
        """JSON-friendly dict; with ``run`` the scalars of that one run."""
        p = self if run is None else self.subset([run])
        d = {
            "law": p.law, "k": p.k, "cost": p.cost_ref, "dcost": p.dcost_ref, "d2cost": p.d2cost_ref,
            "param_names": list(p.param_names), "params": {k: v.tolist() for k, v in p.params.items()},
            "quintic": p.quintic.tolist(), "bound_names": list(p.bound_names),
            "bounds": [b.tolist() for b in p.bounds], "u_max": p.u_max,
            "u": None if p.u is None else p.u.tolist(),
            "status": None if p.status is None else _solver.status_names(p.status).tolist(),
            "meta": p.meta,
        }
        return _jsonable(d)

    @classmethod
    def from_dict(cls, d: dict) -> "StepProblem":
        """Rebuild a problem written by :meth:`to_dict` (events, pinned counterexamples, user files).

        The parameters are checked first: every name of ``param_names`` present,
        numeric, finite, and all shapes broadcasting; otherwise a
        :class:`dualopt.errors.ConfigError` names ``problem.params.<name>``.
        """
        from dualopt.errors import ConfigError
        from dualopt.generated import check_values

        if not isinstance(d, dict):
            raise ConfigError("problem", f"must be a JSON object, got {type(d).__name__}")
        for key in ("law", "cost", "dcost", "param_names", "params", "quintic", "bounds"):
            if key not in d:
                raise ConfigError(f"problem.{key}", "missing")
        for key in ("cost", "dcost") + (("d2cost",) if d.get("d2cost") is not None else ()):
            resolve(check_ref(d[key], f"problem.{key}"), f"problem.{key}")
        if not isinstance(d["params"], dict):
            raise ConfigError("problem.params", "must be an object of name -> values")
        missing = [n for n in d.get("param_names", ()) if n not in d.get("params", {})]
        if missing:
            raise ConfigError("problem.params", f"missing parameters {missing}")
        check_values(dict(d["params"]), "problem.params")
        try:
            p = cls(law=d["law"], cost_ref=d["cost"], dcost_ref=d["dcost"], d2cost_ref=d.get("d2cost"),
                    param_names=tuple(d["param_names"]),
                    params={k: np.asarray(v, float) for k, v in d["params"].items()},
                    quintic=np.asarray(d["quintic"], float), bounds=tuple(np.asarray(b, float) for b in d["bounds"]),
                    bound_names=tuple(d.get("bound_names", ("lo", "hi"))), k=int(d.get("k", -1)),
                    u_max=d.get("u_max"), meta=dict(d.get("meta", {})))
        except (TypeError, ValueError, OverflowError) as exc:
            raise ConfigError("problem", f"malformed problem: {exc}") from None
        return p

    def scalar_problem(self, run: int) -> dict:
        """Plain-float view of one run for external solvers (IPOPT, OSQP, cvxpy).

        Returns ``{"V": f(u)->float, "dV": ..., "bounds": (a, b), "params": {...}}``.
        """
        sub = self.subset([run])
        return {
            "V": lambda u: float(sub.V(np.array([float(u)]))[0]),
            "dV": lambda u: float(sub.dV(np.array([float(u)]))[0]),
            "bounds": tuple(float(b[0]) for b in sub.bounds),
            "params": {k: float(v[0]) for k, v in sub.params.items()},
            "u_max": self.u_max,
        }

    # ---------------------------------------------------------------- events
    def events(self, active: np.ndarray | None = None) -> list[Event]:
        """Events for the runs whose solve did not converge inside the bracket.

        The kind is the solver status (:class:`dualopt.solver.Status`), decided
        once by :meth:`solve`: ``bracket-invalid``: the printed bounds do not
        bracket a root of dV/du (a counterexample to Lemma 1); u is the global
        minimiser over the quintic's real roots. ``bracket-roundoff``: no sign
        change detected, but that minimiser lies between the bounds (round-off
        at a bound, not a counterexample). ``max-iterations`` / ``non-finite``
        as named.
        ``data`` equals :meth:`to_dict` of that run, enough to rebuild the
        problem (:meth:`from_dict`). It is built for all flagged runs at once
        from one ``tolist()`` per array (not one :meth:`subset` per event), and
        the run-independent entries (``param_names``, ``bound_names``,
        ``meta``) are one shared object per call: an event-heavy step (every
        run of a large batch flagged, e.g. ``bracket-invalid`` in each) costs a
        few microseconds and a few hundred bytes per event.
        """
        if self.status is None:
            return []
        mask = self.status != _solver.Status.CONVERGED
        if active is not None:
            mask &= np.asarray(active, bool)
        rows = np.flatnonzero(mask)
        return [Event(self.k, r, d["status"][0], f"{self.law}: {_EVENT_TEXT[d['status'][0]]}", d)
                for r, d in zip(rows.tolist(), self.row_dicts(rows))]

    def row_dicts(self, rows) -> list[dict]:
        """``[to_dict(r) for r in rows]``, built for all the rows at once (the data of their events).

        One ``tolist()`` per array (not one :meth:`subset` per row), and the run-independent entries
        (``param_names``, ``bound_names``, ``meta``) one shared object per call: an event-heavy step
        (every run of a large batch flagged) costs a few microseconds and a few hundred bytes per row.
        """
        rows = np.asarray(rows, dtype=np.intp)  # a sequence of run indices (flatnonzero's, a list)
        if rows.size == 0:
            return []

        def col(a):  # (R,) -> per-row [value] lists, JSON-friendly (non-finite as _jsonable writes them)
            v = np.asarray(a, dtype=float)[rows]
            vals = v.tolist() if np.all(np.isfinite(v)) else [_jsonable(x) for x in v.tolist()]
            return [[x] for x in vals]

        params = {k: col(v) for k, v in self.params.items()}
        q = self.quintic[rows]
        quint = q.tolist() if np.all(np.isfinite(q)) else _jsonable(q.tolist())
        bounds = [col(b) for b in self.bounds]
        us = col(self.u) if self.u is not None else None
        u_max = _jsonable(self.u_max)
        shared = {"param_names": list(self.param_names), "bound_names": list(self.bound_names),
                  "meta": _jsonable(self.meta), "k": _jsonable(self.k)}
        status = None if self.status is None else self.status[rows]
        names = {} if status is None else {int(c): [_solver.STATUS_NAMES[int(c)]] for c in np.unique(status)}
        return [{"law": self.law, "k": shared["k"], "cost": self.cost_ref, "dcost": self.dcost_ref,
                 "d2cost": self.d2cost_ref, "param_names": shared["param_names"],
                 "params": {k: v[i] for k, v in params.items()}, "quintic": [quint[i]],
                 "bound_names": shared["bound_names"], "bounds": [b[i] for b in bounds], "u_max": u_max,
                 "u": None if us is None else us[i], "status": None if status is None else names[int(status[i])],
                 "meta": shared["meta"]}
                for i in range(rows.size)]


#: Event messages by solver status (the status itself is decided by :func:`dualopt.solver.solve_bracketed`).
_EVENT_TEXT = {
    "bracket-invalid": "printed bounds do not bracket a root of dV/du; used the global minimiser over the real "
                       "roots of the quintic",
    "bracket-roundoff": "no sign change of dV/du detected at the bounds, but the global minimiser lies between "
                        "them (round-off near a bound); used it",
    "max-iterations": "bracketing solver hit maxiter; used its best estimate",
    "non-finite": "non-finite dV/du or no finite minimiser; the controller falls back",
    "overridden": "the controller applied an input other than the solver's (u recorded is the applied one)",
}


# ------------------------------------------------------------------ quadratic model
def quadratic_cost(u, q2, q1, q0):
    """V(u) = q2 u^2 + q1 u + q0: the StepProblem of a closed-form (quadratic) law."""
    return (q2 * u + q1) * u + q0


def quadratic_dcost(u, q2, q1, q0):
    """dV/du = 2 q2 u + q1."""
    return 2 * q2 * u + q1 + 0 * q0


def quadratic_d2cost(u, q2, q1, q0):
    """d2V/du2 = 2 q2."""
    return 2 * q2 + 0 * (u + q1 + q0)


def quadratic_problem(law: str, k: int, q2, q1, q0, u, meta: dict | None = None, u_max: float | None = None,
                      status=None) -> StepProblem:
    """The StepProblem of a closed-form law with quadratic cost :math:`V = q_2u^2 + q_1u + q_0`.

    One implementation for every quadratic law: the closed-form dual laws
    (Taylor (3.24)-(3.25), Goodwin (5.5)-(5.7), Padilla (5.9)-(5.10)) and the
    certainty-equivalence laws ((3.7)/(3.41), (3.12), (5.3)). The cost is
    :func:`quadratic_cost`; the "quintic" is dV/du = 2 q2 u + q1 padded with
    leading zeros; the "bounds" are the applied u (a closed-form law has no
    bracket).

    Parameters
    ----------
    law : str
        Registered controller name.
    k : int
        Time index.
    q2, q1, q0 : array_like
        Coefficients of V (broadcast to the shape of ``u``).
    u : (R,) array
        The input the law applies (its constrained minimiser, see
        :func:`quadratic_minimiser`).
    meta : dict, optional
    u_max : float, optional
        The law's input bound |u| <= u_max (the problem is the bounded one).
    status : (R,) array, optional
        :class:`dualopt.solver.Status` codes; default all ``converged``.

    Returns
    -------
    StepProblem
        With ``u`` and ``status`` set.
    """
    u = np.atleast_1d(np.asarray(u, dtype=float))
    q2, q1, q0 = (np.broadcast_to(np.asarray(x, float), u.shape).copy() for x in (q2, q1, q0))
    R = u.shape[0]
    zeros = np.zeros(R)
    with np.errstate(over="ignore"):  # q2 near the float limit (e.g. a least-squares P that overflows): inf
        dq = 2 * q2
    p = StepProblem(law=law, cost_ref="dualopt.problem:quadratic_cost", dcost_ref="dualopt.problem:quadratic_dcost",
                    d2cost_ref="dualopt.problem:quadratic_d2cost", param_names=("q2", "q1", "q0"),
                    params={"q2": q2, "q1": q1, "q0": q0},
                    quintic=np.stack([zeros, zeros, zeros, zeros, dq, q1], axis=1),  # dV/du = 2 q2 u + q1
                    bounds=(u.copy(), u.copy()), bound_names=("closed_form", "closed_form"), k=k,
                    u_max=None if u_max is None else float(u_max), meta=dict(meta or {}))
    p.u = u.copy()
    p.status = (np.zeros(R, np.int8) if status is None
                else np.broadcast_to(np.asarray(status), (R,)).astype(np.int8).copy())
    return p


def quadratic_minimiser(q2, q1, q0, u_free, u_max: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The constrained minimiser of :math:`V = q_2u^2 + q_1u + q_0` over :math:`|u| \\le u_{max}`.

    .. math:: u^\\star = \\begin{cases} \\mathrm{clip}(u_{free}, -u_{max}, u_{max}) & q_2 > 0 \\\\
              \\arg\\min_{u \\in \\{-u_{max}, u_{max}\\}} V(u) & q_2 \\le 0 \\end{cases}

    For :math:`q_2 > 0` the free minimiser is the law's closed form
    (:math:`-q_1/2q_2`: (3.7), (3.12), (3.25), (5.3), (5.7), (5.10)) and,
    V being convex, clipping it gives the constrained minimiser. For
    :math:`q_2 \\le 0` (non-convex or linear V, e.g. Goodwin (5.7) with
    :math:`\\lambda P_{bb} \\ge \\hat b_1^2 + \\alpha`) V has no free
    minimum, but on the box its minimum is at an end: the end of lower V
    (:math:`V(u_{max}) - V(-u_{max}) = 2q_1u_{max}`; a tie, :math:`q_1 = 0`,
    goes to the end with the sign of ``u_free``, + for 0).

    Parameters
    ----------
    q2, q1, q0 : (R,) arrays
    u_free : (R,) array
        The law's input without the bound (the closed form where
        :math:`q_2 > 0`, the law's documented fallback otherwise).
    u_max : float, optional
        Without it ``u_free`` is returned unchanged.

    Returns
    -------
    u : (R,) array
    at_end : (R,) bool
        Rows where the non-convex branch chose a box end.
    """
    from dualopt.decision import box_minimiser

    u_free = np.asarray(u_free, dtype=float)
    q2, q1 = (np.broadcast_to(np.asarray(x, float), u_free.shape) for x in (q2, q1))
    with np.errstate(all="ignore"):
        u, at_end = box_minimiser(q2, q1, u_free, u_max is not None, 0.0 if u_max is None else float(u_max))
    return np.broadcast_to(u, u_free.shape).astype(float), np.broadcast_to(at_end, u_free.shape).astype(bool)
