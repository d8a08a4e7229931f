"""The closed loop: plant <-> controller <-> estimator, one step at a time.

One engine, batch-native: ``simulate`` runs R runs together (arrays with a
leading batch axis); a single run is R = 1. At each step k = 1..N:

1. the controller computes u(k-1) from theta_hat(k-1), z(k-1), y*(k);
2. the estimator may shape the input (ch. 7);
3. the plant produces y(k) = h(k-1)' theta(k) (+ disturbance, noise) (3.2);
4. the estimator updates theta_hat(k) (3.33), unless the controller asked
   to hold it (Remark 1 of ch. 6);
5. a run whose state is non-finite or beyond ``diverge_limit`` stops with a
   ``diverged``/``non-finite`` event; its recorded series end there.

``run_config`` builds everything from a plain configuration dict (the
format of ``dualopt simulate``, experiments and sweeps).
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dualopt.controllers.base import Controller, StepContext
from dualopt.conventions import h_from_z
from dualopt.errors import ConfigError
from dualopt.estimators import Estimator
from dualopt.plants import DARMAPlant
from dualopt.references import make_reference
from dualopt.registry import CONTROLLERS, ESTIMATORS, PLANTS, lookup
from dualopt.result import BatchResult, Event


def _initial_history(values, R: int, H: int, field_name: str) -> np.ndarray:
    out = np.zeros((R, H))
    if values is None:
        return out
    arr = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ConfigError(field_name, "must be finite")
    if arr.ndim == 1:
        arr = np.broadcast_to(arr, (R, arr.size))
    if arr.ndim != 2 or arr.shape[0] != R or arr.shape[1] > H:
        raise ConfigError(field_name, f"must be a list of at most {H} past values (or one row per run)")
    out[:, : arr.shape[1]] = arr
    return out


def simulate(
    plant: DARMAPlant,
    estimator: Estimator,
    controller: Controller,
    reference,
    steps: int,
    theta0,
    *,
    runs: int = 1,
    y_init=None,
    u_init=None,
    rng: np.random.Generator | None = None,
    seed: int | None = None,
    diverge_limit: float = 1e8,
    config: dict | None = None,
) -> BatchResult:
    """Simulate ``runs`` closed loops for ``steps`` steps.

    Parameters
    ----------
    plant, estimator, controller
        The three parts of the loop.
    reference : callable or spec
        y*(k), see :func:`dualopt.references.make_reference`.
    steps : int
        Number of steps N (outputs y(1)..y(N)).
    theta0 : array (p,) or (runs, p)
        Initial estimate theta_hat(0), layout [a1..an, b1..bm].
    y_init, u_init : array, optional
        Past values [y(0), y(-1), ...] and [u(-1), u(-2), ...] (zeros by default),
        one row per run or shared.
    rng, seed
        Randomness for noisy plants: a ``numpy.random.Generator`` or a seed.
    diverge_limit : float
        A run stops (event ``diverged``) when |y(k)| or |u(k-1)| exceeds it.
    config : dict, optional
        Configuration to store in the result.

    Returns
    -------
    BatchResult
    """
    try:
        steps = int(steps)
    except (TypeError, ValueError):
        raise ConfigError("steps", f"must be an integer, got {steps!r}") from None
    if steps < 1:
        raise ConfigError("steps", f"must be >= 1, got {steps}")
    R = int(runs)
    if R < 1:
        raise ConfigError("runs", f"must be >= 1, got {runs}")
    if rng is None:
        rng = np.random.default_rng(seed)
    n, m, p = plant.n, plant.m, plant.p
    theta0 = np.asarray(theta0, dtype=float)
    if theta0.ndim == 1:
        theta0 = np.broadcast_to(theta0, (R, theta0.size))
    if theta0.shape != (R, p):
        raise ConfigError("theta0", f"needs n + m = {p} entries (or shape (runs, {p})), got shape {theta0.shape}")
    ref = make_reference(reference)
    H = max(n, m) + 2
    y_hist = _initial_history(y_init, R, H, "y_init")  # y(k-1), y(k-2), ...
    u_hist = _initial_history(u_init, R, H, "u_init")  # u(k-2), u(k-3), ...
    k_all = np.arange(-H, steps + 1)
    ref_all = np.asarray(ref(k_all), dtype=float)
    if ref_all.shape != k_all.shape or not np.all(np.isfinite(ref_all)):
        raise ConfigError("reference", "must give one finite value per time index")
    # index of time k in ref_all is k + H
    state = estimator.init(theta0)
    controller.reset(R, n, m)

    ser = {name: np.zeros((R, steps)) for name in ("y", "y_ref", "u", "e", "eta")}
    theta_hat_s = np.zeros((R, steps, p))
    theta_true_s = np.zeros((R, steps, p))
    info_s: dict[str, np.ndarray] = {}
    events: list[Event] = []
    active = np.ones(R, bool)
    stop_index = np.full(R, steps)
    e_prev = np.zeros(R)

    for j in range(steps):
        k = j + 1
        z = np.concatenate([y_hist[:, :n], u_hist[:, : m - 1]], axis=1)  # z(k-1)
        ctx = StepContext(
            k=k, n=n, m=m, theta_hat=state.theta_hat, P=state.P, z=z,
            y_ref=np.full(R, ref_all[k + H]),
            y_hist=y_hist, u_hist=u_hist,
            y_ref_hist=np.broadcast_to(ref_all[k : k + H][::-1], (R, H)),  # y*(k-1), ..., y*(k-H)
            e_prev=e_prev, estimator=estimator.name, active=active,
        )
        out = controller.control(ctx)
        u, shape_events = estimator.shape_input(ctx, np.asarray(out.u, dtype=float))
        u = np.broadcast_to(np.asarray(u, dtype=float), (R,)).copy()
        step_events = list(out.events) + list(shape_events)

        # Non-finite or diverging input: stop those runs before touching the plant.
        bad_u = active & ~(np.abs(u) <= diverge_limit)
        for r in np.flatnonzero(bad_u):
            kind = "non-finite" if not np.isfinite(u[r]) else "diverged"
            step_events.append(Event(k, int(r), kind, f"u({k - 1}) = {u[r]!r}: run stopped",
                                     {"theta_hat": state.theta_hat[r].tolist(), "z": z[r].tolist()}))
        stopping = bad_u.copy()
        u = np.where(active & ~bad_u, u, 0.0)

        h = h_from_z(z, u, n)  # h(k-1)
        y = plant.output(k, h, rng)  # (3.2)
        bad_y = active & ~bad_u & ~(np.abs(y) <= diverge_limit)
        for r in np.flatnonzero(bad_y):
            kind = "non-finite" if not np.isfinite(y[r]) else "diverged"
            step_events.append(Event(k, int(r), kind, f"|y({k})| = {abs(y[r]):.3g} > {diverge_limit:g}: run stopped",
                                     {"y": float(y[r]) if np.isfinite(y[r]) else str(y[r])}))
        stopping |= bad_y
        for r in np.flatnonzero(stopping):
            stop_index[r] = j
        active = active & ~stopping
        y = np.where(active, y, 0.0)

        upd_mask = active if out.hold_estimate is None else active & ~np.asarray(out.hold_estimate, bool)
        upd = estimator.update(state, h, y, active=upd_mask, k=k)
        bad_th = active & ~np.all(np.isfinite(upd.state.theta_hat), axis=1)
        for r in np.flatnonzero(bad_th):
            step_events.append(Event(k, int(r), "non-finite", "theta_hat became non-finite: run stopped",
                                     {"h": h[r].tolist(), "y": float(y[r])}))
            stop_index[r] = j
        if np.any(bad_th):
            active = active & ~bad_th
            th = np.where(active[:, None], upd.state.theta_hat, state.theta_hat)
            upd.state.theta_hat = th
        state = upd.state

        events.extend(ev for ev in step_events if ev.run < R and (active[ev.run] or stop_index[ev.run] == j))
        ser["y"][:, j] = y
        ser["y_ref"][:, j] = ctx.y_ref
        ser["u"][:, j] = u
        ser["e"][:, j] = np.where(active, upd.e, 0.0)
        ser["eta"][:, j] = np.where(active, upd.eta, 0.0)
        theta_hat_s[:, j] = state.theta_hat
        theta_true_s[:, j] = plant.theta_at(k)
        for name, val in out.info.items():
            if name not in info_s:
                info_s[name] = np.full((R, steps), np.nan)
            info_s[name][:, j] = np.broadcast_to(np.asarray(val, dtype=float), (R,))
        e_prev = np.where(active, upd.e, 0.0)

        # shift histories (stopped runs carry zeros so the laws stay finite on them)
        y_hist = np.concatenate([y[:, None], y_hist[:, :-1]], axis=1)
        u_hist = np.concatenate([u[:, None], u_hist[:, :-1]], axis=1)
        if not np.any(active):
            break

    series = {"k": np.broadcast_to(np.arange(1, steps + 1, dtype=float), (R, steps)).copy(), **ser,
              "theta_hat": theta_hat_s, "theta_true": theta_true_s, **info_s}
    cfg = dict(config or {})
    cfg.setdefault("plant", plant.config())
    cfg.setdefault("estimator", estimator.config())
    cfg.setdefault("controller", controller.config())
    cfg.setdefault("steps", steps)
    cfg.setdefault("runs", R)
    cfg.setdefault("reference", getattr(ref, "description", "custom"))
    return BatchResult(config=cfg, series=series, events=events, stop_index=stop_index)


# ------------------------------------------------------------------ from config
def construct(factory, options: dict, field_name: str):
    """Call a registered factory with keyword options, naming unknown/invalid ones."""
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):
        sig = None
    if sig is not None and not any(p.kind == p.VAR_KEYWORD for p in sig.parameters.values()):
        allowed = [name for name in sig.parameters if name != "self"]
        for key in options:
            if key not in allowed:
                raise ConfigError(f"{field_name}.{key}",
                                  f"unknown option; accepted: {', '.join(allowed) or '(none)'}")
    try:
        return factory(**options)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(field_name, str(exc)) from None


@dataclass
class RunConfig:
    """A closed-loop run as plain data (what ``dualopt simulate`` takes).

    Unset fields take the thesis's defaults for the chosen plant (the
    catalogue's theta0, P0, y_init).
    """

    plant: str = "eq3.37"
    estimator: str = "projection"
    controller: str = "str"
    steps: int = 400
    alpha: Any = None
    lam: Any = None
    controller_options: dict = field(default_factory=dict)
    estimator_options: dict = field(default_factory=dict)
    plant_options: dict = field(default_factory=dict)
    theta0: list | None = None
    P0: Any = None
    reference: Any = "square-wave"
    y_init: list | None = None
    u_init: list | None = None
    noise_std: float = 0.0
    seed: int | None = 0
    runs: int = 1
    diverge_limit: float = 1e8

    @classmethod
    def from_dict(cls, d: dict) -> "RunConfig":
        known = set(cls.__dataclass_fields__)
        for key in d:
            if key not in known:
                raise ConfigError(key, f"unknown configuration field; known: {', '.join(sorted(known))}")
        return cls(**d)

    def to_dict(self) -> dict:
        return {name: getattr(self, name) for name in self.__dataclass_fields__}

    def build(self):
        """Return ``(plant, estimator, controller, kwargs for simulate)``."""
        plant_factory = lookup(PLANTS, self.plant, "plant")
        popts = dict(self.plant_options)
        if self.noise_std:
            popts["noise_std"] = self.noise_std
        plant = construct(plant_factory, popts, "plant_options")
        defaults = getattr(plant_factory, "defaults", {})
        est_factory = lookup(ESTIMATORS, self.estimator, "estimator")
        eopts = dict(self.estimator_options)
        if getattr(est_factory, "uses_P", False) or "P0" in inspect.signature(est_factory).parameters:
            if self.P0 is not None:
                eopts["P0"] = self.P0
            elif "P0" in defaults:
                eopts.setdefault("P0", defaults["P0"])
        elif self.P0 is not None:
            raise ConfigError("P0", f"estimator {self.estimator!r} has no P")
        estimator = construct(est_factory, eopts, "estimator_options")
        ctrl_factory = lookup(CONTROLLERS, self.controller, "controller")
        copts = dict(self.controller_options)
        for wname in ("alpha", "lam"):
            val = getattr(self, wname)
            if val is not None:
                copts[wname] = val
        controller = construct(ctrl_factory, copts, "controller_options")
        if getattr(controller, "requires_P", False) and not estimator.uses_P:
            raise ConfigError("estimator", f"controller {self.controller!r} needs a least-squares estimator (rls)")
        theta0 = self.theta0 if self.theta0 is not None else defaults.get("theta0")
        if theta0 is None:
            theta0 = [0.1] * plant.p
        y_init = self.y_init if self.y_init is not None else defaults.get("y_init")
        kwargs = dict(reference=self.reference, steps=self.steps, theta0=theta0, runs=self.runs,
                      y_init=y_init, u_init=self.u_init, seed=self.seed, diverge_limit=self.diverge_limit)
        return plant, estimator, controller, kwargs


def run_config(cfg: dict | RunConfig) -> BatchResult:
    """Build and simulate a run from a configuration (dict or RunConfig)."""
    rc = cfg if isinstance(cfg, RunConfig) else RunConfig.from_dict(cfg)
    plant, estimator, controller, kwargs = rc.build()
    config = rc.to_dict()
    config["resolved"] = {"plant": plant.config(), "estimator": estimator.config(),
                          "controller": controller.config(), "theta0": np.asarray(kwargs["theta0"]).tolist()}
    return simulate(plant, estimator, controller, config=config, **kwargs)
