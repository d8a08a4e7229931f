"""SISO DARMA plants (3.2) and the catalogue of the thesis's plants.

.. math::

    y(k) = a_1 y(k-1) + \\dots + a_n y(k-n) + b_1 u(k-1) + \\dots + b_m u(k-m)
           + d(k) + w(k)                                             \\quad (3.2)

with parameters that may change on a schedule, an optional load disturbance
``d(k)`` and optional seeded equation noise ``w(k) ~ N(0, noise_std^2)``
(added to the output equation, ARX form: the noisy output is what the
controller and estimator see and what drives the next step).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from dualopt.conventions import theta_from_ab
from dualopt.errors import ConfigError
from dualopt.registry import register_plant


def _finite_vector(value, field_name: str, min_len: int = 1) -> np.ndarray:
    try:
        arr = np.atleast_1d(np.asarray(value, dtype=float))
    except (TypeError, ValueError):
        raise ConfigError(field_name, f"must be a list of numbers, got {value!r}") from None
    if arr.ndim != 1:
        raise ConfigError(field_name, f"must be one-dimensional, got shape {arr.shape}")
    if arr.size < min_len:
        raise ConfigError(field_name, f"needs at least {min_len} entries (order >= 1), got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(field_name, f"must be finite, got {arr.tolist()}")
    return arr


@dataclass(frozen=True)
class StepDisturbance:
    """Step load disturbance d(k) = ``step`` for k >= ``from_k`` (0 before).

    Configuration form (plant_options, TOML/JSON): ``{"step": 0.5, "from_k": 200}``.
    """

    step: float
    from_k: int

    @classmethod
    def from_dict(cls, d: dict) -> "StepDisturbance":
        if set(d) != {"step", "from_k"}:
            raise ConfigError("disturbance", f"a step disturbance is {{step = <number>, from_k = <int>}}, got {d!r}")
        try:
            step, from_k = float(d["step"]), int(d["from_k"])
        except (TypeError, ValueError):
            raise ConfigError("disturbance", f"step must be a number and from_k an integer, got {d!r}") from None
        if not np.isfinite(step):
            raise ConfigError("disturbance.step", "must be finite")
        return cls(step, from_k)

    def __call__(self, k: int) -> float:
        return self.step if k >= self.from_k else 0.0

    def to_dict(self) -> dict:
        return {"step": self.step, "from_k": self.from_k}


@dataclass
class DARMAPlant:
    """The DARMA plant (3.2) with optional parameter schedule, disturbance, noise.

    Parameters
    ----------
    a : sequence of float
        ``[a1..an]``, n >= 1.
    b : sequence of float
        ``[b1..bm]``, m >= 1 (b1 != 0 is assumption A3, not enforced here).
    schedule : sequence of (k_first, a, b)
        Parameter changes: from output index ``k_first`` on (``y(k)`` with
        ``k >= k_first``) the plant uses ``a, b``. E.g. (7.30) is
        ``[(231, [1.1], [0.8])]`` ("k > 230").
    noise_std : float
        Standard deviation of the equation noise w(k) (0 = deterministic).
    disturbance : float, callable or dict
        Load disturbance d(k): a constant, a function of the integer k
        (vectorised over arrays of k is not required), or a step
        ``{"step": d, "from_k": k0}`` (:class:`StepDisturbance`).
    name : str
        Catalogue name, for the result's config.
    """

    a: Sequence[float]
    b: Sequence[float]
    schedule: Sequence[tuple] = ()
    noise_std: float = 0.0
    disturbance: float | Callable[[int], float] = 0.0
    name: str = "custom"
    defaults: dict = field(default_factory=dict)

    def __post_init__(self):
        self.a = _finite_vector(self.a, "plant.a")
        self.b = _finite_vector(self.b, "plant.b")
        self.n, self.m = self.a.size, self.b.size
        changes = []
        for i, entry in enumerate(self.schedule):
            try:
                k_first, a_new, b_new = entry
            except (TypeError, ValueError):
                raise ConfigError(f"plant.schedule[{i}]", "must be (k_first, a, b)") from None
            a_new = _finite_vector(a_new, f"plant.schedule[{i}].a")
            b_new = _finite_vector(b_new, f"plant.schedule[{i}].b")
            if a_new.size != self.n or b_new.size != self.m:
                raise ConfigError(f"plant.schedule[{i}]", f"orders must stay (n, m) = ({self.n}, {self.m})")
            changes.append((int(k_first), theta_from_ab(a_new, b_new)))
        self._changes = sorted(changes, key=lambda c: c[0])
        self.schedule = [(k, th[: self.n].tolist(), th[self.n :].tolist()) for k, th in self._changes]
        try:
            self.noise_std = float(self.noise_std)
        except (TypeError, ValueError):
            raise ConfigError("noise_std", f"must be a number, got {self.noise_std!r}") from None
        if not np.isfinite(self.noise_std) or self.noise_std < 0:
            raise ConfigError("noise_std", f"must be finite and >= 0, got {self.noise_std}")
        if isinstance(self.disturbance, dict):
            self.disturbance = StepDisturbance.from_dict(self.disturbance)
        if not callable(self.disturbance):
            try:
                d = float(self.disturbance)
            except (TypeError, ValueError):
                raise ConfigError("disturbance", f"must be a number or callable, got {self.disturbance!r}") from None
            if not np.isfinite(d):
                raise ConfigError("disturbance", "must be finite")
            self.disturbance = d

    @property
    def p(self) -> int:
        return self.n + self.m

    @property
    def theta(self) -> np.ndarray:
        """Parameters at k = 1 (before any scheduled change)."""
        return theta_from_ab(self.a, self.b)

    def theta_at(self, k: int) -> np.ndarray:
        """theta used to produce y(k), layout ``[a1..an, b1..bm]``."""
        th = self.theta
        for k_first, th_new in self._changes:
            if k >= k_first:
                th = th_new
        return th

    def disturbance_at(self, k: int) -> float:
        return float(self.disturbance(k)) if callable(self.disturbance) else self.disturbance

    def output(self, k: int, h: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """y(k) = h(k-1)' theta(k) + d(k) + w(k) for a batch of regressors ``h (R, p)``."""
        # einsum, not ``h @ theta``: BLAS picks its summation order by batch size, einsum does not,
        # so run r gives the same bits in any batch (and in the compiled engine, dualopt.compiled)
        y = np.einsum("rp,p->r", h, self.theta_at(k)) + self.disturbance_at(k)
        if self.noise_std > 0:
            if rng is None:
                raise ConfigError("seed", "a noisy plant needs an rng or seed")
            y = y + self.noise_std * rng.standard_normal(h.shape[0])
        return y

    def open_loop(self, u: np.ndarray, y_init=None, u_init=None, rng=None) -> np.ndarray:
        """Simulate y(1..N) for a given input sequence u(0..N-1) (one run).

        ``y_init = [y(0), y(-1), ...]`` and ``u_init = [u(-1), u(-2), ...]``
        (zeros by default).
        """
        u = np.asarray(u, dtype=float)
        H = max(self.n, self.m) + 1
        yh = np.zeros(H)
        uh = np.zeros(H)
        if y_init is not None:
            yi = np.atleast_1d(np.asarray(y_init, float))
            yh[: yi.size] = yi
        if u_init is not None:
            ui = np.atleast_1d(np.asarray(u_init, float))
            uh[: ui.size] = ui
        out = np.empty(u.size)
        for j, uk in enumerate(u):
            k = j + 1
            h = np.concatenate([yh[: self.n], [uk], uh[: self.m - 1]])
            out[j] = self.output(k, h[None, :], rng)[0]
            yh = np.roll(yh, 1)
            yh[0] = out[j]
            uh = np.roll(uh, 1)
            uh[0] = uk
        return out

    def config(self) -> dict:
        return {
            "name": self.name,
            "a": self.a.tolist(),
            "b": self.b.tolist(),
            "schedule": self.schedule,
            "noise_std": self.noise_std,
            "disturbance": (self.disturbance.to_dict() if isinstance(self.disturbance, StepDisturbance)
                            else "callable" if callable(self.disturbance) else self.disturbance),
        }


# --------------------------------------------------------------------- catalogue
def _catalogue(name: str, a, b, schedule=(), **defaults):
    """Register a thesis plant; ``defaults`` are the thesis's run settings."""

    @register_plant(name)
    def make(noise_std: float = 0.0, disturbance=0.0, schedule_override=None) -> DARMAPlant:
        sched = schedule if schedule_override is None else schedule_override
        return DARMAPlant(a, b, schedule=sched, noise_std=noise_std, disturbance=disturbance,
                          name=name, defaults=dict(defaults))

    make.__doc__ = f"Plant {name} of the thesis: a={a}, b={b}, schedule={list(schedule)}."
    make.defaults = dict(defaults)
    return make


# (3.8): aircraft wing/store flutter plant of Johnson et al.; theta_hat(0), P(0) of section 3.2.
_catalogue("eq3.8", [1.9662, -1.0348], [0.271, -0.271], theta0=[0.0, 0.0, 0.1, 0.0], P0=10000.0)
# (3.37): discrete double integrator; theta_hat(0) = (0.1, 0.1, 0.1, 0.1) of section 3.5.
_catalogue("eq3.37", [2.0, -1.0], [1.0, 1.0], theta0=[0.1, 0.1, 0.1, 0.1], P0=10.0)
# (5.19): the same plant in chapter 5, P(0) = 100 I.
_catalogue("eq5.19", [2.0, -1.0], [1.0, 1.0], theta0=[0.1, 0.1, 0.1, 0.1], P0=100.0)
# (6.36): nonminimum phase; Table 1 initial values (ch. 6 writes theta = [-a, b] but
# tabulates a1 = 2.0 for y(k) = 2.0 y(k-1) ...: in our layout a = [2.0, -0.99]).
_catalogue("eq6.36", [2.0, -0.99], [0.5, 1.0], theta0=[1.0, -0.5, 0.1, 0.2])
# (7.30): first order, parameter jump for k > 230; Fig. 7.1: theta_hat(0) = [1.0, 0.2], h(0) = [0.5, 0.5].
_catalogue("eq7.30", [0.7], [0.5], schedule=[(231, [1.1], [0.8])], theta0=[1.0, 0.2], y_init=[0.5])
# (7.31): second order, b jumps for k > 230.
_catalogue("eq7.31", [1.9662, -1.0348], [0.27, -0.27], schedule=[(231, [1.9662, -1.0348], [0.8, -0.8])],
           theta0=[0.1, 0.1, 0.1, 0.1])
