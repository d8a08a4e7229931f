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

import importlib
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from dualopt import solver as _solver
from dualopt.result import Event, _jsonable


def resolve(ref: str) -> Callable:
    """``"package.module:function"`` -> the function."""
    mod, _, name = ref.partition(":")
    return getattr(importlib.import_module(mod), name)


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
        return int(self.quintic.shape[0])

    @property
    def lo(self) -> np.ndarray:
        return np.minimum(*self.bounds)

    @property
    def hi(self) -> np.ndarray:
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
        if self.d2cost_ref is None:
            raise ValueError(f"{self.law}: no generated d2cost")
        return self._call(self.d2cost_ref, u)

    # ---------------------------------------------------------------- solving
    def bracket_valid(self) -> np.ndarray:
        """Sign change of dV/du over the printed bounds (a root at a bound counts)."""
        return _solver.check_bracket(self.dV(self.bounds[0]), self.dV(self.bounds[1]))

    def solve(self, method: str = "chandrupatla", *, xtol: float = 1e-12, rtol: float = 4 * np.finfo(float).eps,
              maxiter: int = 200, u_max: float | None = None) -> _solver.SolveResult:
        """Solve with :func:`dualopt.solver.solve_bracketed`; sets ``u``, ``status``, ``result``."""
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
        p = cls(law=d["law"], cost_ref=d["cost"], dcost_ref=d["dcost"], d2cost_ref=d.get("d2cost"),
                param_names=tuple(d["param_names"]), params={k: np.asarray(v, float) for k, v in d["params"].items()},
                quintic=np.asarray(d["quintic"], float), bounds=tuple(np.asarray(b, float) for b in d["bounds"]),
                bound_names=tuple(d.get("bound_names", ("lo", "hi"))), k=int(d.get("k", -1)),
                u_max=d.get("u_max"), meta=dict(d.get("meta", {})))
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

        ``bracket-invalid``: the printed bounds do not bracket a root of
        dV/du (a counterexample to Lemma 1); u is the global minimiser over
        the quintic's real roots. ``max-iterations`` / ``non-finite`` as named.
        ``data`` is :meth:`to_dict` of that run, enough to rebuild the problem.
        """
        if self.status is None:
            return []
        out = []
        mask = self.status != _solver.Status.CONVERGED
        if active is not None:
            mask &= np.asarray(active, bool)
        lo, hi = self.lo, self.hi
        u = self.u if self.u is not None else np.full(self.R, np.nan)
        tol = 1e-9 * (1 + np.maximum(np.abs(lo), np.abs(hi)))
        with np.errstate(invalid="ignore"):
            inside = (u >= lo - tol) & (u <= hi + tol)
        for r in np.flatnonzero(mask):
            name = _solver.STATUS_NAMES[int(self.status[r])]
            if name == "bracket-invalid" and inside[r]:
                # No sign change detected, but the global minimiser lies between the printed
                # bounds: round-off at a bound (dV/du ~ 0 there), not a counterexample.
                out.append(Event(self.k, int(r), "bracket-roundoff",
                                 f"{self.law}: no sign change of dV/du detected at the bounds, but the global "
                                 "minimiser lies between them (round-off near a bound); used it",
                                 self.to_dict(int(r))))
                continue
            what = {
                "bracket-invalid": "printed bounds do not bracket a root of dV/du; used the global minimiser "
                                   "over the real roots of the quintic",
                "max-iterations": "bracketing solver hit maxiter; used its best estimate",
                "non-finite": "non-finite dV/du or no finite minimiser; the controller falls back",
            }[name]
            out.append(Event(self.k, int(r), name, f"{self.law}: {what}", self.to_dict(int(r))))
        return out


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
