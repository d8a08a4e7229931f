"""Recursive parameter estimators of chapter 2 and 3 (batch-native).

All estimators share the structure (3.33)

.. math::  \\hat\\theta(k) = \\hat\\theta(k-1) + K(k)\\,e(k), \\qquad
           e(k) = y(k) - h^T(k-1)\\hat\\theta(k-1)  \\quad (3.17)

and report the a posteriori error :math:`\\eta(k) = y(k) - h^T(k-1)\\hat\\theta(k)` (3.18).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dualopt.elementwise import column, entry, row, rowdot, set_column, set_entry, where
from dualopt.errors import ConfigError
from dualopt.registry import register_estimator
from dualopt.validate import finite_number


# ------------------------------------------------------------------ elementwise gains (both engines)
def projection_gain(h, a, c, K):
    """(2.5): writes :math:`K = a\\,h / (c + h^Th)` into ``K`` (0 where :math:`c + h^Th = 0`).

    ``h`` and ``K`` are ``(R, p)`` here (one row per run); compiled, one run's ``(p,)``.
    """
    den = c + rowdot(h, h)
    safe = den > 0
    for i in range(h.shape[-1]):
        set_column(K, i, where(safe, a * column(h, i) / where(safe, den, 1.0), 0.0))


def rls_gain(P, h, mu, K, Ph, P_new):
    """(2.6'), with the minus sign: writes K, P h and the new P.

    .. math:: K = \\frac{Ph}{\\mu + h^TPh}, \\qquad
              P(k) = \\frac{1}{\\mu}\\Big[P - \\frac{Ph\\,h^TP}{\\mu + h^TPh}\\Big]

    symmetrised against round-off; ``P`` and ``P_new`` are ``(R, p, p)`` here, ``(p, p)`` compiled.
    """
    p = h.shape[-1]
    for i in range(p):
        set_column(Ph, i, rowdot(row(P, i), h))
    den = mu + rowdot(h, Ph)  # mu + h'Ph > 0 for P > 0
    for i in range(p):
        set_column(K, i, column(Ph, i) / den)
    for i in range(p):
        for j in range(p):
            set_entry(P_new, i, j, (entry(P, i, j) - column(Ph, i) * column(Ph, j) / den) / mu)
    for i in range(p):
        for j in range(i + 1, p):
            sym = 0.5 * (entry(P_new, i, j) + entry(P_new, j, i))  # keep symmetric against round-off
            set_entry(P_new, i, j, sym)
            set_entry(P_new, j, i, sym)


def free_regressor(h, free, hf):
    """Writes into ``hf`` the regressor of the parameters still to estimate: ``h`` with the known entries set to 0.

    ``free`` is ``(p,)``, 1.0 where theta_i is estimated and 0.0 where it is held at its known value.
    With known entries the model (3.2) reads :math:`y - h_k^T\\theta_k = h_f^T\\theta_f + w`; every
    gain computed from ``hf`` (the reduced model's regressor) is zero on the known entries, and the
    projection denominator :math:`c + h_f^Th_f` of (2.5) is the reduced model's.
    """
    for i in range(h.shape[-1]):
        set_column(hf, i, where(free[i] > 0.0, column(h, i), 0.0))


#: the elementwise definitions above, compiled for scalars by :mod:`dualopt.compiled`
ELEMENTWISE = ("projection_gain", "rls_gain", "free_regressor")


def parameter_names(n: int, m: int) -> list[str]:
    """Names of the (3.2) layout ``[a1..an, b1..bm]``."""
    return [f"a{i + 1}" for i in range(n)] + [f"b{j + 1}" for j in range(m)]


def known_mask(known, n: int, m: int, field_name: str = "known") -> np.ndarray | None:
    """The known-parameter mask as a ``(p,)`` bool array (True: held at its theta0 value), or None.

    Parameters
    ----------
    known : None, sequence of str, sequence of bool, or str
        Names of the (3.2) layout (``["a1"]``, or ``"a1,b2"``), or one bool per
        entry of ``[a1..an, b1..bm]``. None or an empty list: every parameter is estimated.
    n, m : int
        Orders of the plant.
    field_name : str
        Named in the ConfigError.

    Raises
    ------
    ConfigError
        Unknown names, repeated names, a bool list of the wrong length, or every parameter known.
    """
    if known is None:
        return None
    names = parameter_names(n, m)
    if isinstance(known, str):
        known = [s.strip() for s in known.split(",") if s.strip()]
    try:
        items = list(known)
    except TypeError:
        raise ConfigError(field_name, f"must be a list of parameter names ({', '.join(names)}) or of "
                                      f"{len(names)} booleans, got {known!r}") from None
    if not items:
        return None
    if all(isinstance(x, (bool, np.bool_)) for x in items):
        if len(items) != len(names):
            raise ConfigError(field_name, f"needs one boolean per parameter [{', '.join(names)}] "
                                          f"({len(names)}), got {len(items)}")
        mask = np.array(items, bool)
    elif all(isinstance(x, str) for x in items):
        unknown = [x for x in items if x not in names]
        if unknown:
            raise ConfigError(field_name, f"unknown parameter {unknown[0]!r}; the layout (3.2) has "
                                          f"{', '.join(names)}")
        if len(set(items)) != len(items):
            raise ConfigError(field_name, f"names a parameter twice: {items!r}")
        mask = np.array([nm in items for nm in names], bool)
    else:
        raise ConfigError(field_name, f"must be a list of parameter names ({', '.join(names)}) or of "
                                      f"{len(names)} booleans, got {known!r}")
    if mask.all():
        raise ConfigError(field_name, "every parameter is known: nothing is left to estimate")
    return mask


@dataclass
class EstimatorState:
    """theta_hat (R, p) and, for least squares, P (R, p, p)."""

    theta_hat: np.ndarray
    P: np.ndarray | None = None


@dataclass
class EstimatorUpdate:
    """Result of one update: the new state plus e(k), eta(k) and the gain K(k)."""

    state: EstimatorState
    e: np.ndarray
    eta: np.ndarray
    K: np.ndarray
    #: events raised inside the update (recorded by the closed loop)
    events: list = field(default_factory=list)

    @property
    def theta_hat(self) -> np.ndarray:
        """The new estimate theta_hat(k), (R, p)."""
        return self.state.theta_hat


class Estimator:
    """Base class. Subclasses implement :meth:`gain`.

    ``shape_input(ctx, u)`` is a hook for estimators that choose the input
    themselves (the error-free estimator of ch. 7); the default returns
    ``(u, [])`` unchanged.
    """

    name = "estimator"
    uses_P = False
    #: (p,) bool, True where the parameter is known (held at its theta0 value); None: all estimated
    known: np.ndarray | None = None
    #: whether :meth:`hold_known` is supported (the error-free estimator of ch. 7 is not)
    supports_known = True

    def hold_known(self, mask, field_name: str = "known") -> "Estimator":
        """Hold the parameters where ``mask`` is True at their initial values (theta0); returns self.

        The gain is computed from :func:`free_regressor` (zero on known entries) and, for
        least squares, P(0) has zero rows and columns on them, so they stay fixed while the
        (3.2) layout of theta_hat, h and P is unchanged downstream.
        """
        if mask is None:
            self.known = None
            return self
        mask = np.asarray(mask)
        if mask.ndim != 1 or mask.dtype != bool:
            raise ConfigError(field_name, f"must be a (p,) boolean mask, got {mask!r}")
        if not self.supports_known:
            raise ConfigError(field_name, f"the {self.name!r} estimator does not support known parameters")
        if mask.all():
            raise ConfigError(field_name, "every parameter is known: nothing is left to estimate")
        self.known = mask.copy() if mask.any() else None
        return self

    def free(self, p: int) -> np.ndarray:
        """``(p,)`` floats: 1.0 where the parameter is estimated, 0.0 where it is known."""
        return np.ones(p) if self.known is None else (~self.known).astype(float)

    def init(self, theta0: np.ndarray) -> EstimatorState:
        """The state at k = 0 from the initial estimates theta0 (R, p)."""
        theta0 = np.array(theta0, dtype=float)
        if theta0.ndim != 2:
            raise ConfigError("theta0", f"must have shape (runs, p), got {theta0.shape}")
        if not np.all(np.isfinite(theta0)):
            raise ConfigError("theta0", "must be finite")
        if self.known is not None and self.known.size != theta0.shape[1]:
            raise ConfigError("known", f"needs one entry per parameter (p = {theta0.shape[1]}), "
                                       f"got {self.known.size}")
        return EstimatorState(theta_hat=theta0)

    def settings(self) -> dict:
        """:meth:`config` plus the known-parameter mask (one bool per entry of the (3.2) layout), when set."""
        cfg = self.config()
        if self.known is not None:
            cfg["known"] = self.known.tolist()
        return cfg

    def shape_input(self, ctx, u):
        """``(u, events)``: the input the estimator applies instead of the law's u (here u itself)."""
        return u, []

    def gain(self, state: EstimatorState, h: np.ndarray):
        """Return ``(K (R,p), new P or None)``."""
        raise NotImplementedError

    def update(self, state: EstimatorState, h: np.ndarray, y: np.ndarray,
               active: np.ndarray | None = None, k: int | None = None) -> EstimatorUpdate:
        """One step of (3.33) for every run; runs with ``active=False`` keep their state."""
        h = np.asarray(h, dtype=float)
        y = np.asarray(y, dtype=float)
        th = state.theta_hat
        if h.shape != th.shape:
            raise ConfigError("h", f"regressor shape {h.shape} does not match theta_hat {th.shape}")
        # a non-finite estimate (an overflowing regressor or theta_hat) ends its run with the loop's event
        # (dualopt.simulate.estimate_stop_event), not with a floating-point warning: as in the gains
        with np.errstate(all="ignore"):
            e = y - np.einsum("rp,rp->r", h, th)  # (3.17)
            if self.known is not None:  # the reduced model's regressor: zero gain on the known entries
                hf = np.empty_like(h)
                free_regressor(h, self.free(h.shape[1]), hf)
            else:
                hf = h
            K, P_new = self.gain(state, hf)
            th_new = th + K * e[:, None]  # (3.33)
            if active is not None and not np.all(active):
                keep = ~np.asarray(active, bool)
                th_new = np.where(keep[:, None], th, th_new)
                K = np.where(keep[:, None], 0.0, K)
                if P_new is not None:
                    P_new = np.where(keep[:, None, None], state.P, P_new)
            eta = y - np.einsum("rp,rp->r", h, th_new)  # (3.18)
        return EstimatorUpdate(EstimatorState(th_new, P_new), e, eta, K)

    def config(self) -> dict:
        """The estimator's settings, for the result's config."""
        return {"name": self.name}


class ProjectionEstimator(Estimator):
    """Modified projection algorithm (2.5), which contains (2.2), (3.13), (3.30).

    .. math::  \\hat\\theta(k) = \\hat\\theta(k-1)
               + \\frac{a\\,h(k-1)}{c + h^T(k-1)h(k-1)} e(k)   \\quad (2.5)

    ``a = 1, c = 1`` is (3.13), ``a = 1, c = 0`` is (2.2). With ``c = 0`` a
    zero regressor would divide by zero: the gain is then set to zero (no
    update), which is the limit the thesis introduces c > 0 to avoid.

    Parameters
    ----------
    a : float
        Step size, 0 < a < 2 (convergence condition of (2.5)).
    c : float
        Regularisation, c >= 0.
    """

    name = "modified-projection"

    def __init__(self, a: float = 1.0, c: float = 1.0, *, a_field: str = "a", c_field: str = "c"):
        self.a = finite_number(a, a_field)
        self.c = finite_number(c, c_field)
        if not 0 < self.a < 2:
            raise ConfigError(a_field, f"must satisfy 0 < a < 2 (2.5), got {self.a}")
        if self.c < 0:
            raise ConfigError(c_field, f"must be >= 0 (2.5), got {self.c}")

    def gain(self, state, h):
        K = np.empty_like(h)
        with np.errstate(all="ignore"):
            projection_gain(h, self.a, self.c, K)  # (2.5)
        return K, None

    def config(self):
        return {"name": self.name, "a": self.a, "c": self.c}


@register_estimator("projection")
class Projection(ProjectionEstimator):
    """Projection estimator (3.13): (2.5) with a = 1, c = 1."""

    name = "projection"

    def __init__(self):
        super().__init__(1.0, 1.0)

    def config(self):
        return {"name": self.name}


@register_estimator("modified-projection")
def modified_projection(a: float = 1.0, c: float = 1.0) -> ProjectionEstimator:
    """Modified projection (2.5) with step ``a`` in (0, 2) and ``c >= 0``."""
    return ProjectionEstimator(a, c)


@register_estimator("general-projection")
class GeneralProjection(ProjectionEstimator):
    """General projection (3.30): gain ``c h / (a + h'h)``, with the letters of (3.30).

    (3.30) swaps the roles of a and c relative to (2.5); the thesis suggests
    ``a >= 0`` and ``0 < c <= 1`` for convergence (section 3.4 c).
    """

    name = "general-projection"

    def __init__(self, a: float = 0.0, c: float = 1.0):
        super().__init__(a=c, c=a, a_field="c", c_field="a")  # (3.30) -> (2.5)

    def config(self):
        return {"name": self.name, "a": self.c, "c": self.a}


@register_estimator("rls")
class RecursiveLeastSquares(Estimator):
    """Recursive least squares (2.6') with optional forgetting factor.

    .. math::
        K(k) = \\frac{P(k-1)h(k-1)}{\\mu + h^T(k-1)P(k-1)h(k-1)}, \\qquad
        P(k) = \\frac{1}{\\mu}\\Big[P(k-1) - \\frac{P(k-1)h(k-1)h^T(k-1)P(k-1)}
                                 {\\mu + h^T(k-1)P(k-1)h(k-1)}\\Big]

    Erratum (2.6'): the thesis prints a **+** sign in the P update; the
    least-squares update (matrix inversion lemma applied to (2.8), and the
    form printed in section 5.1) has a **minus** sign, implemented here.

    Parameters
    ----------
    P0 : float or array (p, p)
        P(0): a scalar means ``P0 * I``; must be symmetric positive definite.
    forgetting : float
        mu in (0, 1]; 1 is the plain least squares of (2.6).
    """

    name = "rls"
    uses_P = True

    def __init__(self, P0=100.0, forgetting: float = 1.0):
        self.forgetting = finite_number(forgetting, "forgetting")
        if not 0 < self.forgetting <= 1:
            raise ConfigError("forgetting", f"must be in (0, 1], got {self.forgetting}")
        P0 = np.asarray(P0, dtype=float)
        if not np.all(np.isfinite(P0)):
            raise ConfigError("P0", "must be finite")
        if P0.ndim == 0:
            if P0 <= 0:
                raise ConfigError("P0", f"must be positive definite, got {float(P0)} * I")
        elif P0.ndim == 2 and P0.shape[0] == P0.shape[1]:
            if not np.allclose(P0, P0.T):
                raise ConfigError("P0", "must be symmetric")
            try:
                np.linalg.cholesky(P0)
            except np.linalg.LinAlgError:
                raise ConfigError("P0", "must be positive definite") from None
        else:
            raise ConfigError("P0", f"must be a scalar or a square matrix, got shape {P0.shape}")
        self.P0 = P0

    def init(self, theta0):
        st = super().init(theta0)
        R, p = st.theta_hat.shape
        if self.P0.ndim == 2 and self.P0.shape != (p, p):
            raise ConfigError("P0", f"must be {p}x{p} for p = n + m = {p}, got {self.P0.shape}")
        P0 = self.P0 * np.eye(p) if self.P0.ndim == 0 else self.P0
        if self.known is not None:  # known entries: no uncertainty, zero rows and columns of P
            free = self.free(p)
            P0 = P0 * np.outer(free, free)
        st.P = np.broadcast_to(P0, (R, p, p)).copy()
        return st

    def gain(self, state, h):
        K, Ph, P_new = np.empty_like(h), np.empty_like(h), np.empty_like(state.P)
        with np.errstate(all="ignore"):
            rls_gain(state.P, h, self.forgetting, K, Ph, P_new)  # (2.6'), minus sign
        return K, P_new

    def config(self):
        P0 = self.P0.tolist()
        return {"name": self.name, "P0": P0, "forgetting": self.forgetting}
