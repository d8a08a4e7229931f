"""What the solvers evaluate: V, dV/du, d2V/du2 of a law, chosen by a code.

The elementwise solver cores (:mod:`dualopt.solver`) and the decision rules
(:mod:`dualopt.decision`) evaluate the cost of the law they decide for through
:func:`law_V`, :func:`law_dV` and :func:`law_d2V` with a law code ``which`` and
the law's parameters ``pr`` -- not through function values, so the compiled
engine (which compiles this module too) keeps plain calls it can cache on disk.

``pr`` holds the law's parameters in its generated argument order, padded to
seven entries (a tuple of ``(R,)`` arrays on the numpy engine, a float array
compiled). :data:`EXTERNAL` is anything else: ``pr = (V, dV, d2V)`` of
callables ``f(u)`` on ``(R,)`` arrays (a :class:`~dualopt.problem.StepProblem`'s
referenced functions, a user function given to :func:`dualopt.solver.bisect`);
it runs on the numpy engine only.
"""

from __future__ import annotations

import importlib

import numpy as np

from dualopt._generated.kernels import KERNELS

#: law codes of :func:`law_V` / :func:`law_dV` / :func:`law_d2V`
EXTERNAL, DUAL_PROJECTION, DUAL_LS, WITTENMARK, DUAL_GAIN, DUAL_POLE_PLACEMENT = 0, 1, 2, 3, 4, 5

#: flat kernel name -> the generated numpy function (``dual_projection_quintic`` is
#: ``dualopt._generated.dual_projection.quintic``); the compiled engine binds the scalar kernels instead
GENERATED = {flat: getattr(importlib.import_module(f"dualopt._generated.{module}"), function)
             for (module, function), flat in KERNELS.items()}
globals().update(GENERATED)


def pack7(a, b, c, d, e, f, g):
    """A law's parameters as :func:`law_V` takes them (a tuple here; a float array compiled)."""
    return (a, b, c, d, e, f, g)


def external_V(u, pr):
    """V(u) of an external cost: ``pr[0]`` on u broadcast to the runs (``pr`` from :func:`external`)."""
    return np.asarray(pr[0](np.broadcast_to(np.asarray(u, float), np.shape(pr[3]))), dtype=float)


def external_dV(u, pr):
    """dV/du of an external cost: ``pr[1]`` on u broadcast to the runs."""
    return np.asarray(pr[1](np.broadcast_to(np.asarray(u, float), np.shape(pr[3]))), dtype=float)


def external_d2V(u, pr):
    """d2V/du2 of an external cost: ``pr[2]`` on u broadcast to the runs."""
    return np.asarray(pr[2](np.broadcast_to(np.asarray(u, float), np.shape(pr[3]))), dtype=float)


def external(V, dV, d2V, R: int) -> tuple:
    """``pr`` of :data:`EXTERNAL` for callables on ``(R,)`` arrays (``d2V`` may be None)."""
    return (V, dV, d2V, np.zeros(R), None, None, None)


def law_V(which, u, pr):
    """V(u) of law ``which``: (3.14) dual projection, (5.11) dual least squares, (5.8) Wittenmark, (3.35)
    dual gain, (6.3) dual pole placement, or external."""
    if which == DUAL_PROJECTION:
        return dual_projection_cost(u, pr[0], pr[1], pr[2], pr[3], pr[4])  # noqa: F821  (3.14)
    if which == DUAL_LS:
        return dual_ls_cost(u, pr[0], pr[1], pr[2], pr[3], pr[4], pr[5], pr[6])  # noqa: F821  (5.11)
    if which == WITTENMARK:
        return closed_forms_wittenmark_cost(u, pr[0], pr[1], pr[2], pr[3], pr[4], pr[5], pr[6])  # noqa: F821  (5.8)
    if which == DUAL_GAIN:
        return dual_gain_cost(u, pr[0], pr[1], pr[2], pr[3], pr[4])  # noqa: F821  (3.35)
    if which == DUAL_POLE_PLACEMENT:
        return dual_pole_placement_cost(u, pr[0], pr[1], pr[2], pr[3], pr[4])  # noqa: F821  (6.3)
    return external_V(u, pr)


def law_dV(which, u, pr):
    """dV/du of law ``which``: (4.8), (5.12), or external."""
    if which == DUAL_PROJECTION:
        return dual_projection_dcost(u, pr[0], pr[1], pr[2], pr[3], pr[4])  # noqa: F821  (4.8)
    if which == DUAL_LS:
        return dual_ls_dcost(u, pr[0], pr[1], pr[2], pr[3], pr[4], pr[5], pr[6])  # noqa: F821  (5.12)
    if which == WITTENMARK:
        return closed_forms_wittenmark_dcost(u, pr[0], pr[1], pr[2], pr[3], pr[4], pr[5], pr[6])  # noqa: F821
    if which == DUAL_GAIN:
        return dual_gain_dcost(u, pr[0], pr[1], pr[2], pr[3], pr[4])  # noqa: F821
    if which == DUAL_POLE_PLACEMENT:
        return dual_pole_placement_dcost(u, pr[0], pr[1], pr[2], pr[3], pr[4])  # noqa: F821  (6.4')
    return external_dV(u, pr)


def law_d2V(which, u, pr):
    """d2V/du2 of law ``which`` (generated), or external."""
    if which == DUAL_PROJECTION:
        return dual_projection_d2cost(u, pr[0], pr[1], pr[2], pr[3], pr[4])  # noqa: F821
    if which == DUAL_LS:
        return dual_ls_d2cost(u, pr[0], pr[1], pr[2], pr[3], pr[4], pr[5], pr[6])  # noqa: F821
    if which == WITTENMARK:  # no generated d2V: Newton is never used for (5.8)
        return np.nan * u
    if which == DUAL_GAIN:
        return dual_gain_d2cost(u, pr[0], pr[1], pr[2], pr[3], pr[4])  # noqa: F821
    if which == DUAL_POLE_PLACEMENT:
        return dual_pole_placement_d2cost(u, pr[0], pr[1], pr[2], pr[3], pr[4])  # noqa: F821
    return external_d2V(u, pr)


#: the elementwise definitions above, compiled for scalars by :mod:`dualopt.compiled`
ELEMENTWISE = ("law_V", "law_dV", "law_d2V")
