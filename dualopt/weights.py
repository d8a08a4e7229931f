"""Weighting scalars alpha(k-1), lambda(k-1) of the dual performance indices.

Schedules (``schedule=`` of every dual controller):

``"constant"``
    alpha, lam as given (sections 3.5, 5.5).
``"4.6"`` (alias ``"4.28"``)
    .. math:: \\alpha(k-1) = k_1 |e(k-1)|, \\quad \\lambda(k-1) = k_2 |e(k-1)|
    (4.6)/(4.28), with ``k1 = alpha``, ``k2 = lam``.
``"6.21"``
    .. math:: \\alpha(k-1) = \\rho |e(k-1)| (u_c^2 + z^Tz + 1)^{-2}, \\quad
              \\lambda(k-1) = \\beta |e(k-1)|
    the upper bounds of (6.21) taken with equality, ``rho = alpha``,
    ``beta = lam``; u_c is the law's certainty-equivalence bound (6.14).
``"6.37"``
    .. math:: \\alpha(k-1) = \\rho |e(k-1)| (1 + z^Tz)^{-2}, \\quad
              \\lambda(k-1) = K |e(k-1)|
    (6.37) read with (6.21): the thesis prints ``|e| / [1 + z'z]^{-2}``,
    i.e. a *growing* alpha, which contradicts Lemma 3's requirement (6.21);
    we take the exponent as in (6.21). ``rho = alpha`` (1 in section 6.4),
    ``K = lam``.
``"6.37-printed"``
    .. math:: \\alpha(k-1) = \\rho |e(k-1)| (1 + z^Tz)^{2}
    (6.37) exactly as printed (the growing alpha). Not a schedule to use: it
    is kept (in :data:`PRINTED_READINGS`, not :data:`SCHEDULES`) so that the
    section 6.4 figures can be judged under the printed reading too.

Either weight may instead be a callable ``f(ctx) -> (R,)`` (a user schedule);
it overrides the named schedule for that weight. Values a callable returns
that are negative or non-finite are replaced by 0 and reported as a
``weight-invalid`` event.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from dualopt.elementwise import where
from dualopt.errors import ConfigError
from dualopt.result import Event

if TYPE_CHECKING:  # the controllers import this module (no import circle at run time)
    from dualopt.controllers.base import StepContext

SCHEDULES = ("constant", "4.6", "4.28", "6.21", "6.37")
#: schedule -> code of :func:`schedule_core`
SCHEDULE_CODES = {"constant": 0, "4.6": 1, "4.28": 1, "6.21": 2, "6.37": 3, "6.37-printed": 4}
#: schedules that follow a printed formula the text contradicts (an erratum), for sweeping that reading only
PRINTED_READINGS = ("6.37-printed",)


def schedule_core(code, alpha_gain, lam_gain, abs_e, zz, u_c):
    """``(alpha, lam)`` of a named schedule, elementwise (both engines, see :mod:`dualopt.elementwise`).

    ``abs_e`` is |e(k-1)|, ``zz`` is z'z, ``u_c`` the certainty-equivalence input
    (schedule 6.21 only). Non-finite values (only once the loop has diverged) give 0,
    which keeps the law well-posed.
    """
    if code == 0:
        alpha, lam = alpha_gain + 0.0 * abs_e, lam_gain + 0.0 * abs_e  # constant
    else:
        lam = lam_gain * abs_e  # (4.6), (6.21), (6.37): lam = gain |e(k-1)|
        if code == 1:
            alpha = alpha_gain * abs_e  # (4.6)/(4.28)
        elif code == 2:
            uc2 = where(np.isfinite(u_c), u_c * u_c, 0.0)
            alpha = alpha_gain * abs_e / ((uc2 + zz + 1.0) * (uc2 + zz + 1.0))  # (6.21)
        elif code == 3:
            alpha = alpha_gain * abs_e / ((1.0 + zz) * (1.0 + zz))  # (6.37) read with (6.21)
        else:
            alpha = alpha_gain * abs_e * (1.0 + zz) * (1.0 + zz)  # (6.37) as printed: |e| / [1 + z'z]^-2
    return where(np.isfinite(alpha), alpha, 0.0), where(np.isfinite(lam), lam, 0.0)


#: the elementwise definitions above, compiled for scalars by :mod:`dualopt.compiled`
ELEMENTWISE = ("schedule_core",)


def check_weight(value, field_name: str):
    """Validate a constant weight (finite, >= 0) or accept a callable schedule."""
    if callable(value):
        return value
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(field_name, f"must be a number or a callable, got {value!r}") from None
    if not np.isfinite(v):
        raise ConfigError(field_name, f"must be finite, got {v}")
    if v < 0:
        raise ConfigError(field_name, f"must be >= 0, got {v}")
    return v


def weight_value(w, ctx: StepContext, which: str = "alpha", law: str = "") -> tuple[np.ndarray, list[Event]]:
    """Evaluate a weight (constant or user schedule) as ``((R,) array, events)``.

    Values a callable returns that are negative or non-finite are replaced by 0
    (the law stays well-posed) and reported as ``weight-invalid`` events.
    """
    if callable(w):
        with np.errstate(all="ignore"):
            v = np.broadcast_to(np.asarray(w(ctx), dtype=float), (ctx.R,)).copy()
        bad = ~np.isfinite(v) | (v < 0)
        events = [Event(ctx.k, int(r), "weight-invalid", f"{law}: user schedule for {which} returned {v[r]!r}; used 0",
                        {"weight": which, "value": float(v[r]) if np.isfinite(v[r]) else str(v[r])})
                  for r in np.flatnonzero(bad & ctx.active)]
        v[bad] = 0.0
        return v, events
    return np.full(ctx.R, float(w)), []



@dataclass
class Weights:
    """A validated (schedule, alpha, lam) triple; :meth:`evaluate` gives (R,) arrays."""

    schedule: str
    alpha: float | Callable[..., Any]  # a number >= 0, or a callable schedule (validated in __post_init__)
    lam: float | Callable[..., Any]

    def __post_init__(self):
        if not isinstance(self.schedule, str) or self.schedule not in SCHEDULES + PRINTED_READINGS:
            raise ConfigError("schedule", f"unknown schedule {self.schedule!r}; known: {', '.join(SCHEDULES)}")
        self.alpha = check_weight(self.alpha, "alpha")
        self.lam = check_weight(self.lam, "lam")

    def is_zero(self) -> bool:
        """Both weights are the constant 0."""
        return (not callable(self.alpha) and self.alpha == 0) and (not callable(self.lam) and self.lam == 0)

    def config(self) -> dict:
        """Schedule, alpha and lam for the result's config (a callable by its name)."""
        def show(w):
            return getattr(w, "__name__", "callable") if callable(w) else w

        return {"schedule": self.schedule, "alpha": show(self.alpha), "lam": show(self.lam)}

    def evaluate(self, ctx: StepContext, u_c: np.ndarray | None = None, law: str = ""
                 ) -> tuple[np.ndarray, np.ndarray, list[Event]]:
        """``(alpha, lam, events)`` at time k-1 for every run.

        ``u_c`` (R,) is needed by the ``"6.21"`` schedule only.
        """
        R = ctx.R
        abs_e = np.abs(np.asarray(ctx.e_prev, dtype=float))
        zz = np.einsum("rp,rp->r", ctx.z, ctx.z)
        events: list[Event] = []

        code = SCHEDULE_CODES[self.schedule]
        if code == 2 and u_c is None:
            raise ValueError("schedule 6.21 needs u_c")
        uc = np.zeros(R) if u_c is None else np.asarray(u_c, float)

        def named(gain, which):
            g_a, g_l = (float(gain), 0.0) if which == "alpha" else (0.0, float(gain))
            with np.errstate(all="ignore"):
                a, lam = schedule_core(code, g_a, g_l, abs_e, zz, uc)
            return np.broadcast_to(a if which == "alpha" else lam, (R,)).copy()

        def value(w, which):
            if callable(w):
                v, bad_events = weight_value(w, ctx, which, law)
                events.extend(bad_events)
                return v
            return named(w, which)

        return value(self.alpha, "alpha"), value(self.lam, "lam"), events
