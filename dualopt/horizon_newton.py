r"""Batched Newton solver for the plan of ``dual-horizon`` (all runs and all starts).

V_N is not convex (the identification term is not), so the solver is a
damped Newton method (:func:`dualopt.horizon_kernel.newton_run`):

* the Hessian of V_N (exact, from the generated stage derivatives) is used
  as it is where it is positive definite (Cholesky), otherwise it is made
  positive definite by taking absolute values of its eigenvalues (or, for
  starts with an indefinite Hessian, also by the shift H + delta I),
  floored at a relative ``1e-10``, so every step is a descent direction,
  also at saddles;
* an Armijo backtracking line search along the projected path
  ``clip(U + t d, -u_max, u_max)`` accepts only decreasing steps, so V_N never
  increases from the start;
* the bound |u| <= u_max is an active set: a component at its bound whose
  gradient points outwards is held there.

Work is saved where it cannot change the result: the exact Hessian is reused
after a small full step while the gradient falls tenfold per step (a chord
step), and every run after the first stops as soon as it reaches the best
minimum found so far (also where the chord iteration from its iterate with that
minimum's Hessian reaches it, gradients only) or a basin whose minimum lies
above it. These stops are heuristics: benchmarks/horizon.py's agreement study
checks the result against IPOPT's best of the same starts.

Every start is solved and the lowest V_N wins, so the result is never worse
than any start, in particular the recursive one-step plan. Per run the
solver reports a status (:data:`STATUS`), the Newton iterations of all starts
and the winning start.

Two engines run the same definition (:mod:`dualopt.horizon_kernel`):
``"numpy"`` solves all runs at once on arrays with a trailing run axis,
``"compiled"`` compiles it with numba and solves one run after another;
``"auto"`` is ``"compiled"`` where numba is installed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dualopt import horizon_kernel as _kernel
from dualopt.errors import ConfigError
from dualopt.horizon_model import HorizonData

__all__ = ["ENGINES", "MODIFICATIONS", "STATUS", "NewtonResult", "resolve_engine", "solve_plan"]

#: Per-run outcome codes (index = code).
STATUS = _kernel.STATUS
#: Hessian modifications every start is solved with where its Hessian is not positive definite
#: (two descent paths per start: the landscape has several local minima, and the two paths
#: reach different ones).
MODIFICATIONS = ("abs", "shift")
ENGINES = ("auto", "numpy", "compiled")


@dataclass
class NewtonResult:
    """Outcome of :func:`solve_plan` for R runs.

    Attributes
    ----------
    U : (R, N) array
        Best plan found.
    V : (R,) array
        V_N(U).
    status : (R,) int array
        Code into :data:`STATUS` of the winning start's Newton run.
    iterations : (R,) int array
        Newton iterations, summed over the starts.
    start : (R,) int array
        Index of the winning start (``len(starts)``: a tail-flip run of :func:`solve_plan`).
    grad_norm : (R,) array
        Largest projected-gradient entry at U.
    V_starts : (R, S) array
        V_N where each start's run ended (a run that reached the best minimum found before it
        ends at that minimum; one that stopped in a basin above it ends above that basin's
        minimum).
    """

    U: np.ndarray
    V: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    start: np.ndarray
    grad_norm: np.ndarray
    V_starts: np.ndarray


def resolve_engine(engine: str) -> str:
    """``"numpy"`` or ``"compiled"`` for an engine option (``"auto"``: compiled where numba is installed)."""
    if engine not in ENGINES:
        raise ConfigError("newton_engine", f"must be one of {', '.join(ENGINES)}, got {engine!r}")
    if engine == "auto":
        from dualopt.compiled import available

        return "compiled" if available() else "numpy"
    return engine


def solve_plan(data: HorizonData, starts: list[np.ndarray], u_max: float | None = None, gtol: float = 1e-12,
               max_iter: int = 50, flips: bool = True, engine: str = "numpy") -> NewtonResult:
    """Newton from every start (and modification); the lowest V_N wins.

    With ``flips`` and N >= 6, three last Newton runs start from the best plan with the sign
    of its tail u_t, ..., u_{N-1} reversed (t = 1 and t = N // 2) and from the best plan
    delayed by one step: local minima of V_N differ by such sign patterns and phases (the
    identification term rewards |u| of either sign), and this finds a lower one where
    all starts led to the same basin (found necessary on (6.36), N = 10, in 3 of 20016
    sampled problems; none with N = 2 or 5: see benchmarks/horizon.py and tests/test_horizon.py).
    Every run after the first stops early when it reaches the best minimum found so far or
    a basin whose minimum is above it (:func:`dualopt.horizon_kernel.newton_run`); Newton
    evaluates the exact Hessian only where the previous one does not serve.

    Since the line search never increases V_N, the result is never worse than
    the best start. ``start`` in the result is the index into ``starts`` (``len(starts)``:
    a tail-flip run). ``engine``: see :data:`ENGINES`.
    """
    S = np.stack([np.asarray(s, float) for s in starts])  # (S, R, N)
    run = _kernel.solve_compiled if resolve_engine(engine) == "compiled" else _kernel.solve_batched
    U, V, st, its, start, gn, Vs = run(data, S, u_max, gtol, max_iter, flips)
    return NewtonResult(U=U, V=V, status=st.astype(int), iterations=its.astype(int), start=start.astype(int),
                        grad_norm=gn, V_starts=Vs)
