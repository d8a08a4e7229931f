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

Either weight may instead be a callable ``f(ctx) -> (R,)`` (a user schedule);
it overrides the named schedule for that weight. Values a callable returns
that are negative or non-finite are replaced by 0 and reported as a
``weight-invalid`` event.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dualopt.controllers.base import StepContext, check_weight, weight_value
from dualopt.errors import ConfigError
from dualopt.result import Event

SCHEDULES = ("constant", "4.6", "4.28", "6.21", "6.37")


@dataclass
class Weights:
    """A validated (schedule, alpha, lam) triple; :meth:`evaluate` gives (R,) arrays."""

    schedule: str
    alpha: object
    lam: object

    def __post_init__(self):
        if not isinstance(self.schedule, str) or self.schedule not in SCHEDULES:
            raise ConfigError("schedule", f"unknown schedule {self.schedule!r}; known: {', '.join(SCHEDULES)}")
        self.alpha = check_weight(self.alpha, "alpha")
        self.lam = check_weight(self.lam, "lam")

    def is_zero(self) -> bool:
        return (not callable(self.alpha) and self.alpha == 0) and (not callable(self.lam) and self.lam == 0)

    def config(self) -> dict:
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

        def named(gain, which):
            if self.schedule == "constant":
                return np.full(R, float(gain))
            if which == "lam":  # (4.6), (6.21), (6.37): lam = gain * |e(k-1)|
                return float(gain) * abs_e
            if self.schedule in ("4.6", "4.28"):
                return float(gain) * abs_e  # (4.6)/(4.28)
            if self.schedule == "6.21":
                if u_c is None:
                    raise ValueError("schedule 6.21 needs u_c")
                with np.errstate(all="ignore"):
                    uc2 = np.where(np.isfinite(u_c), np.asarray(u_c, float) ** 2, 0.0)
                return float(gain) * abs_e * (uc2 + zz + 1.0) ** -2  # (6.21)
            return float(gain) * abs_e * (1.0 + zz) ** -2  # (6.37) read with (6.21)

        def value(w, which):
            if callable(w):
                v, bad_events = weight_value(w, ctx, which, law)
                events.extend(bad_events)
                return v
            v = named(w, which)
            # |e(k-1)| may be inf/nan only if the loop already diverged; keep the law well-posed.
            v = np.where(np.isfinite(v), v, 0.0)
            return v

        return value(self.alpha, "alpha"), value(self.lam, "lam"), events
