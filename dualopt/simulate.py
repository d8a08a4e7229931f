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

import contextlib
import inspect
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dualopt import validate
from dualopt.controllers.base import Controller, StepContext
from dualopt.conventions import h_from_z
from dualopt.errors import ConfigError
from dualopt.estimators import Estimator, known_mask
from dualopt.plants import DARMAPlant, make_plant
from dualopt.references import make_reference
from dualopt.registry import CONTROLLERS, ESTIMATORS, lookup
from dualopt.resources import check_loop_memory
from dualopt.result import BatchResult, Event


def _initial_history(values, R: int, H: int, field_name: str) -> np.ndarray:
    out = np.zeros((R, H))
    if values is None:
        return out
    arr = validate.float_array(values, field_name)
    if arr.ndim == 1:
        arr = np.broadcast_to(arr, (R, arr.size))
    if arr.ndim != 2 or arr.shape[0] != R or arr.shape[1] > H:
        raise ConfigError(field_name, f"must be a list of at most {H} past values (or one row per run)")
    out[:, : arr.shape[1]] = arr
    return out


class PerRunNormal:
    """Per-run random streams behind the ``standard_normal`` call of a plant.

    Run ``r`` draws only from its own generator, so a run's noise does not
    depend on which other runs share its batch (chunking a sweep does not
    change results). Draws are made in blocks of ``block`` values per run
    (numpy gives the same numbers in bulk as one at a time), so the cost per
    step is one column read, not ``R`` generator calls. Generators given as
    seeds are created at the first draw (a deterministic plant never pays
    for them).

    Parameters
    ----------
    rngs : sequence of numpy.random.Generator, optional
        One generator per run.
    seeds : sequence of int, optional
        Instead of ``rngs``: run ``r`` uses ``numpy.random.default_rng(seeds[r])``.
    block : int
        Values drawn per run at a time.
    """

    def __init__(self, rngs=None, seeds=None, block: int = 1024):
        if (rngs is None) == (seeds is None):
            raise ValueError("give rngs or seeds")
        if rngs is not None:
            self.rngs: list[np.random.Generator] | None = list(rngs)  # None: made from the seeds on first use
            for g in self.rngs:
                if not isinstance(g, np.random.Generator):
                    raise ConfigError("rng", f"per-run rngs must be numpy Generators, got {type(g).__name__}")
            self.R = len(self.rngs)
        else:
            self.rngs = None
            self.seeds = list(seeds)
            self.R = len(self.seeds)
        self.block = int(block)
        self._buf = np.empty((self.R, 0))
        self._pos = 0

    def standard_normal(self, size=None):
        """The next value of every run's stream: ``size`` must be the number of runs."""
        R = self.R
        if size not in (R, (R,)):
            raise ValueError(f"per-run rngs draw one value per run (size={R}), got size={size!r}")
        if self._pos >= self._buf.shape[1]:
            if self.rngs is None:
                self.rngs = [np.random.default_rng(s) for s in self.seeds]
            self._buf = np.empty((R, self.block))
            for r, g in enumerate(self.rngs):
                g.standard_normal(out=self._buf[r])
            self._pos = 0
        out = self._buf[:, self._pos].copy()
        self._pos += 1
        return out

    def normal(self, loc=0.0, scale=1.0, size=None):
        """``loc + scale * standard_normal(size)``."""
        return loc + scale * self.standard_normal(size)


def input_stop_event(k: int, r: int, u: float, theta_hat: list, z: list) -> Event:
    """The event of a run stopped before u(k-1) reaches the plant: u is not finite or past the divergence limit.

    One text for both engines (the compiled engine's rows become these events too).
    """
    u = float(u)
    return Event(k, r, "diverged" if np.isfinite(u) else "non-finite", f"u({k - 1}) = {u!r}: run stopped",
                 {"theta_hat": theta_hat, "z": z})


def output_stop_event(k: int, r: int, y: float, diverge_limit: float) -> Event:
    """The event of a run stopped because y(k) is not finite or past ``diverge_limit`` (both engines)."""
    y = float(y)
    finite = bool(np.isfinite(y))
    return Event(k, r, "diverged" if finite else "non-finite",
                 f"|y({k})| = {abs(y):.3g} > {diverge_limit:g}: run stopped", {"y": y if finite else str(y)})


def estimate_stop_event(k: int, r: int, h: list, y: float) -> Event:
    """The event of a run stopped because the estimate theta_hat(k) became non-finite (both engines)."""
    return Event(k, r, "non-finite", "theta_hat became non-finite: run stopped", {"h": h, "y": float(y)})


def make_rng(rng=None, seed=None, runs: int = 1, block: int = 1024):
    """The randomness of a batch: one shared Generator, or one per run.

    Parameters
    ----------
    rng : Generator, sequence of Generators, or None
        A sequence (length ``runs``) gives every run its own stream
        (:class:`PerRunNormal`).
    seed : int, sequence of int, or None
        Used when ``rng`` is None: an int seeds one shared generator
        (``numpy.random.default_rng(seed)``); a sequence of ``runs`` ints gives
        run ``r`` the generator ``default_rng(seed[r])``, so that run equals
        the single run simulated with ``seed=seed[r]``.
    runs : int
    block : int
        Values drawn per run at a time by :class:`PerRunNormal`.
    """
    if rng is None:
        if seed is not None and not isinstance(seed, (int, np.integer)) and np.ndim(seed) == 1:
            seeds = list(seed)
            if len(seeds) != runs:
                raise ConfigError("seed", f"a list of seeds needs one per run ({runs}), got {len(seeds)}")
            for s in seeds:
                if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0:
                    raise ConfigError("seed", f"seeds must be non-negative integers, got {s!r}")
            return PerRunNormal(seeds=seeds, block=block)
        try:
            return np.random.default_rng(seed)
        except (TypeError, ValueError):
            raise ConfigError("seed", f"must be an integer or a list of integers, got {seed!r}") from None
    if isinstance(rng, (list, tuple)):
        if len(rng) != runs:
            raise ConfigError("rng", f"a list of generators needs one per run ({runs}), got {len(rng)}")
        return PerRunNormal(rngs=rng, block=block)
    return rng


ENGINES = ("numpy", "compiled", "auto")
#: environment variable naming the engine used when none is given (set by the CLI's ``--engine``,
#: inherited by worker processes of reproduce and sweep)
ENGINE_ENV = "DUALOPT_ENGINE"


def default_engine() -> str:
    """The engine used when a call names none: ``$DUALOPT_ENGINE``, else ``"numpy"`` (the reference)."""
    name = os.environ.get(ENGINE_ENV) or "numpy"
    if name not in ENGINES:
        raise ConfigError("engine", f"{ENGINE_ENV}={name!r} is not an engine; known: {', '.join(ENGINES)}")
    return name


@contextlib.contextmanager
def engine_default(name: str | None):
    """Within the block, runs that name no engine use ``name`` (also in worker processes started inside)."""
    if name is None:
        yield
        return
    if name not in ENGINES:
        raise ConfigError("engine", f"unknown engine {name!r}; known: {', '.join(ENGINES)}")
    old = os.environ.get(ENGINE_ENV)
    os.environ[ENGINE_ENV] = name
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(ENGINE_ENV, None)
        else:
            os.environ[ENGINE_ENV] = old


def choose_engine(engine: str, plant, estimator, controller, rng=None) -> str:
    """``"numpy"`` or ``"compiled"``: the engine that runs for ``engine`` and this configuration.

    Raises
    ------
    ConfigError
        Naming ``engine``: an unknown value, or ``"compiled"`` without numba
        or for a configuration the compiled engine does not support (the
        message names the unsupported part).
    """
    if engine not in ENGINES:
        raise ConfigError("engine", f"unknown engine {engine!r}; known: {', '.join(ENGINES)}")
    if engine == "numpy":
        return "numpy"
    from dualopt import compiled

    if not compiled.available():
        if engine == "compiled":
            raise ConfigError("engine", "'compiled' needs numba (pip install 'dualopt[fast]')")
        return "numpy"
    why = compiled.unsupported(plant, estimator, controller, rng)
    if why is not None:
        if engine == "compiled":
            raise ConfigError("engine", f"'compiled' does not support {why}; use engine 'numpy' or 'auto'")
        return "numpy"
    return "compiled"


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
    rng=None,
    seed=None,
    diverge_limit: float = 1e8,
    config: dict | None = None,
    record=None,
    engine: str | None = None,
    u_first=None,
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
    rng : Generator or sequence of Generators, optional
        Randomness for noisy plants. One Generator is shared by the batch (its
        draws are taken R at a time); a sequence gives each run its own
        stream, so a run's noise does not depend on its batch (see
        :func:`make_rng`).
    seed : int or sequence of int, optional
        Used when ``rng`` is None: one seed for the batch, or one per run
        (run ``r`` then equals the single run with ``seed=seed[r]``).
    diverge_limit : float
        A run stops (event ``diverged``) when |y(k)| or |u(k-1)| exceeds it.
    config : dict, optional
        Configuration to store in the result.
    record : sequence of str, optional
        Names of the series to keep (``y``, ``y_ref``, ``u``, ``e``, ``eta``,
        ``theta_hat``, ``theta_true`` and controller info names); all when
        None. Skipping series saves memory for large batches; the loop itself
        (and so every recorded value) is the same.
    engine : {"numpy", "compiled", "auto"}, optional
        Default :func:`default_engine` (``"numpy"`` unless ``$DUALOPT_ENGINE`` or
        :func:`engine_default` say otherwise). ``"numpy"``: this loop, the reference. ``"compiled"``: the
        numba loop of :mod:`dualopt.compiled` over the generated scalar
        kernels (same trajectories to round-off; needs the optional numba and
        a supported configuration, else ConfigError naming ``engine`` and the
        unsupported part). ``"auto"``: compiled when numba is importable and
        the configuration is supported, numpy otherwise.

    u_first : array, optional
        Inputs [u(0), u(1), ...] imposed instead of the law's for the first
        steps (a stated initial input, e.g. h(0) = [y(0), u(0)] of Fig. 7.1);
        one row per run or shared. The numpy loop only.

    Returns
    -------
    BatchResult
        Series are stored step-major internally and returned as ``(R, N)``
        (``(R, N, p)``) views; ``k`` and ``theta_true`` are the same for every
        run and are read-only broadcast views.
    """
    steps, R = validate.count(steps, "steps"), validate.count(runs, "runs")
    diverge_limit = validate.positive_number(diverge_limit, "diverge_limit")
    check_loop_memory(steps, R, plant.p, record)  # before any buffer is allocated
    rng = make_rng(rng, seed, R, block=min(steps, 1024))
    n, m, p = plant.n, plant.m, plant.p
    theta0 = validate.float_array(theta0, "theta0")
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
    ref_rev = np.ascontiguousarray(ref_all[::-1])  # ref_rev[steps - k + 1 : ...] = y*(k-1), y*(k-2), ...
    state = estimator.init(theta0)
    controller.reset(R, n, m)
    free = None if getattr(estimator, "known", None) is None else estimator.free(p)
    check_run = getattr(controller, "check_run", None)  # a duck-typed user law may not have one
    if check_run is not None:
        check_run(steps=steps, y_ref=ref_all[H + 1:], theta0=theta0, free=free,  # y*(1)..y*(N)
                  uses_P=state.P is not None)
    if free is not None and free[n] == 0 and getattr(controller, "uses_M", False):
        raise ConfigError("known", f"b1 is known: the learning term of {controller.name!r}, lam / (1 + h'h) of the "
                                   "masked projection estimator (3.22), does not depend on u, so the law is the "
                                   "weighted one-step-ahead law (3.7): use controller 'str'")
    keep = None if record is None else set(record)

    def wanted(name):
        return keep is None or name in keep

    if engine is None:
        engine = default_engine()
    forced = None if u_first is None else _initial_history(u_first, R, np.shape(u_first)[-1], "u_first")
    if choose_engine(engine, plant, estimator, controller, rng) == "compiled":
        from dualopt.compiled import simulate_compiled

        return simulate_compiled(plant, estimator, controller, steps=steps, R=R, theta0=theta0, y_hist=y_hist,
                                 u_hist=u_hist, y_ref=ref_all[H + 1: H + 1 + steps], ref_pre=ref_all[:H + 1],
                                 u_first=forced, rng=rng,
                                 diverge_limit=diverge_limit, wanted=wanted, config=config,
                                 ref_description=getattr(ref, "description", "custom"))

    # Step-major buffers: each step writes one contiguous row.
    ser = {name: np.zeros((steps, R)) for name in ("y", "y_ref", "u", "e", "eta") if wanted(name)}
    theta_hat_s = np.zeros((steps, R, p)) if wanted("theta_hat") else None
    theta_true_s = np.zeros((steps, p))
    info_s: dict[str, np.ndarray] = {}
    events: list[Event] = []
    active = np.ones(R, bool)
    all_active = True
    stop_index = np.full(R, steps)
    e_prev = np.zeros(R)

    for j in range(steps):
        k = j + 1
        z = np.concatenate([y_hist[:, :n], u_hist[:, : m - 1]], axis=1)  # z(k-1)
        y_ref = np.full(R, ref_all[k + H])
        # y*(k-1), ..., y*(k-H): ref_all[k + H - 1], ..., ref_all[k]
        ref_hist = ref_rev[steps - k + 1: steps - k + 1 + H]
        ctx = StepContext(
            k=k, n=n, m=m, theta_hat=state.theta_hat, P=state.P, z=z,
            y_ref=y_ref, y_hist=y_hist, u_hist=u_hist,
            y_ref_hist=np.broadcast_to(ref_hist, (R, H)),
            e_prev=e_prev, estimator=estimator.name, active=active, free=free,
        )
        out = controller.control(ctx)
        u, shape_events = estimator.shape_input(ctx, np.asarray(out.u, dtype=float))
        u = np.asarray(u, dtype=float)
        u = np.broadcast_to(u, (R,)).copy() if u.shape != (R,) else u.copy()
        if forced is not None and j < forced.shape[1]:
            u = forced[:, j].copy()  # a stated first input, not the law's
        step_events = list(out.events) + list(shape_events) if (out.events or shape_events) else []
        if out.stop is not None and np.any(active & np.asarray(out.stop, bool)):
            # the law ends these runs before u(k-1) is applied: their series end at k - 1
            ending = active & np.asarray(out.stop, bool)
            stop_index[ending] = j
            active = active & ~ending
            all_active = False

        # Non-finite or diverging input: stop those runs before touching the plant.
        ok_u = np.abs(u) <= diverge_limit
        any_bad_u = not ok_u.all() if all_active else bool(np.any(active & ~ok_u))
        if any_bad_u:
            bad_u = active & ~ok_u
            for r in np.flatnonzero(bad_u):
                step_events.append(input_stop_event(k, int(r), u[r], state.theta_hat[r].tolist(), z[r].tolist()))
            stopping = bad_u.copy()
            u = np.where(active & ~bad_u, u, 0.0)
        else:
            stopping = None
            if not all_active:
                u = np.where(active, u, 0.0)

        h = h_from_z(z, u, n)  # h(k-1)
        y = plant.output(k, h, rng)  # (3.2)
        ok_y = np.abs(y) <= diverge_limit
        if stopping is None and all_active:
            any_bad_y = not ok_y.all()
        else:
            any_bad_y = bool(np.any(active & ~ok_y & (~stopping if stopping is not None else True)))
        if any_bad_y:
            bad_y = active & ~ok_y
            if stopping is not None:
                bad_y &= ~stopping
            for r in np.flatnonzero(bad_y):
                step_events.append(output_stop_event(k, int(r), y[r], diverge_limit))
            stopping = bad_y if stopping is None else stopping | bad_y
        if stopping is not None:
            stop_index[stopping] = j
            active = active & ~stopping
            all_active = False
        if not all_active:
            y = np.where(active, y, 0.0)

        if out.hold_estimate is None:
            upd_mask = active
        else:
            upd_mask = active & ~np.asarray(out.hold_estimate, bool)
        upd = estimator.update(state, h, y, active=upd_mask, k=k)
        if upd.events:
            step_events.extend(upd.events)
        fin = np.isfinite(upd.state.theta_hat).all(axis=1)
        if not fin.all() and np.any(active & ~fin):
            bad_th = active & ~fin
            for r in np.flatnonzero(bad_th):
                step_events.append(estimate_stop_event(k, int(r), h[r].tolist(), y[r]))
                stop_index[r] = j
            active = active & ~bad_th
            all_active = False
            th = np.where(active[:, None], upd.state.theta_hat, state.theta_hat)
            upd.state.theta_hat = th
        state = upd.state

        if step_events:
            events.extend(ev for ev in step_events
                          if ev.run < R and (active[ev.run] or stop_index[ev.run] == j))
        e_now = upd.e if all_active else np.where(active, upd.e, 0.0)
        if "y" in ser:
            ser["y"][j] = y
        if "y_ref" in ser:
            ser["y_ref"][j] = y_ref
        if "u" in ser:
            ser["u"][j] = u
        if "e" in ser:
            ser["e"][j] = e_now
        if "eta" in ser:
            ser["eta"][j] = upd.eta if all_active else np.where(active, upd.eta, 0.0)
        if theta_hat_s is not None:
            theta_hat_s[j] = state.theta_hat
        theta_true_s[j] = plant.theta_at(k)
        # a run that ended at an earlier step has no law info: the law saw its zeroed state (nan, as the
        # compiled loop records it); a run ending at this step keeps the info of the law's last decision
        ended = None if all_active else stop_index < j
        for name, val in out.info.items():
            buf = info_s.get(name)
            if buf is None:
                if not wanted(name):
                    continue
                buf = info_s[name] = np.empty((steps, R))  # rows are written as the loop goes
                buf[:j] = np.nan
            buf[j] = val
            if ended is not None:
                buf[j, ended] = np.nan
        for name, buf in info_s.items():  # by name: with a record filter info_s and out.info hold other names
            if name not in out.info:  # a recorded series the law did not give at this step
                buf[j] = np.nan
        e_prev = e_now if e_now is not upd.e else e_now.copy()

        # shift histories (stopped runs carry zeros so the laws stay finite on them)
        y_hist = np.concatenate([y[:, None], y_hist[:, :-1]], axis=1)
        u_hist = np.concatenate([u[:, None], u_hist[:, :-1]], axis=1)
        if not all_active and not np.any(active):
            break

    for buf in info_s.values():
        buf[j + 1:] = np.nan  # steps after every run stopped
    series = {}
    if wanted("k"):
        series["k"] = np.broadcast_to(np.arange(1, steps + 1, dtype=float), (R, steps))
    series.update({name: buf.T for name, buf in ser.items()})
    if theta_hat_s is not None:
        series["theta_hat"] = theta_hat_s.transpose(1, 0, 2)
    if wanted("theta_true"):
        series["theta_true"] = np.broadcast_to(theta_true_s, (R, steps, p))
    series.update({name: buf.T for name, buf in info_s.items()})
    cfg = result_config(config, plant, estimator, controller, steps, R, getattr(ref, "description", "custom"))
    return BatchResult(config=cfg, series=series, events=events, stop_index=stop_index, meta={"engine": "numpy"})


def result_config(config: dict | None, plant, estimator, controller, steps: int, R: int,
                  ref_description: str) -> dict:
    """The result's configuration: ``config`` completed with the parts' own settings (both engines)."""
    cfg = dict(config or {})
    cfg.setdefault("plant", plant.config())
    cfg.setdefault("estimator", estimator.settings())
    cfg.setdefault("controller", controller.config())
    cfg.setdefault("steps", steps)
    cfg.setdefault("runs", R)
    cfg.setdefault("reference", ref_description)
    return cfg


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
    """A closed-loop run as plain data (what ``dualopt simulate``, TOML/JSON configs and sweeps take).

    Unset fields take the defaults that go with the chosen plant (the
    catalogue's, or an inline spec's, theta0, P0, y_init). Build one with
    keywords or :meth:`from_dict` (unknown keys are a ConfigError naming
    the key); :func:`run_config` builds and simulates it.

    Parameters
    ----------
    plant : str, dict, DARMAPlant or LTI system
        A catalogue name (``dualopt list plants``), a TOML/JSON spec file, an
        inline spec ``{a, b, schedule, noise_std, disturbance, theta0, P0,
        y_init}`` (:func:`dualopt.plants.plant_from_spec`), a
        :class:`~dualopt.plants.DARMAPlant`, or a discrete-time
        python-control / scipy system (:func:`dualopt.plants.from_system`).
    estimator : str
        Estimator name (``dualopt list estimators``), e.g. ``"projection"``, ``"rls"``.
    controller : str
        Control law name (``dualopt list controllers``), e.g. ``"dual-projection"``.
    steps : int
        Number of steps N (outputs y(1)..y(N)).
    alpha, lam : float or callable, optional
        Input and identification weights (gains of the law's schedule);
        the law's defaults when None.
    controller_options : dict
        Further keyword options of the law (``dualopt list options NAME``),
        e.g. ``{"schedule": "4.6", "u_max": 5.0}``.
    estimator_options : dict
        Keyword options of the estimator (e.g. ``{"forgetting": 0.98}``).
    plant_options : dict
        For a catalogue plant, its factory's options (``noise_std``,
        ``disturbance``, ``schedule_override``); for any other plant
        ``noise_std``, ``disturbance``, ``schedule``.
    theta0 : list of float, optional
        Initial estimate theta_hat(0), layout ``[a1..an, b1..bm]`` (or one
        row per run); the plant's default, else 0.1 each.
    P0 : float, optional
        Least-squares P(0) = P0 * I (estimators with a P only).
    known : list of str or list of bool, optional
        Parameters known a priori, held at their ``theta0`` values: names of the
        (3.2) layout (e.g. ``["a1"]`` for the integrator y(k) = y(k-1) + b u(k-1) + e(k)
        with theta0 = [1, b_hat(0)]) or one bool per entry of ``[a1..an, b1..bm]``.
        The estimator's gain is zero on them and P(0) has zero rows and columns
        there (:meth:`dualopt.estimators.Estimator.hold_known`). Not for ``error-free``.
    reference : str, list, dict or callable
        y*(k): ``"square-wave"``, ``"constant:2.5"``, ``"sine:period=40"``,
        a list of values, ``{name = ..., ...}``, a file, or ``k -> y*(k)``
        (:func:`dualopt.references.make_reference`).
    y_init : list of float, optional
        Past outputs ``[y(0), y(-1), ...]``; the plant's default, else zeros.
    u_init : list of float, optional
        Past inputs ``[u(-1), u(-2), ...]`` (zeros by default).
    u_first : list of float, optional
        Inputs ``[u(0), u(1), ...]`` imposed instead of the law's (a stated
        first input, e.g. h(0) = [y(0), u(0)] of Fig. 7.1); numpy engine.
    noise_std : float
        Standard deviation of the plant's equation noise w(k) (0: none).
    seed : int, list of int or None
        Seed of the noise: one for the batch, or one per run.
    runs : int
        Number R of closed loops simulated together.
    diverge_limit : float
        A run stops (event ``diverged``) when |y| or |u| exceeds it.
    engine : {"numpy", "compiled", "auto"}
        Closed-loop engine (see :func:`simulate`).
    """

    plant: Any = "eq3.37"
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
    known: Any = None
    reference: Any = "square-wave"
    y_init: list | None = None
    u_init: list | None = None
    u_first: list | None = None
    noise_std: float = 0.0
    seed: int | None = 0
    runs: int = 1
    diverge_limit: float = 1e8
    #: closed-loop engine: "numpy" (the reference), "compiled" or "auto" (see :func:`simulate`);
    #: None: :func:`default_engine`
    engine: str | None = None

    @classmethod
    def from_dict(cls, d: dict) -> "RunConfig":
        """From a table of the fields above; an unknown key is a ConfigError naming it."""
        if not isinstance(d, dict):
            raise ConfigError("config", f"must be a table of RunConfig fields, got {type(d).__name__}")
        known = set(cls.__dataclass_fields__)
        for key in d:
            if key not in known:
                raise ConfigError(key, f"unknown configuration field; known: {', '.join(sorted(known))}")
        return cls(**d)

    def to_dict(self) -> dict:
        """Every field by name (the inverse of :meth:`from_dict`)."""
        return {name: getattr(self, name) for name in self.__dataclass_fields__}

    def build(self):
        """Return ``(plant, estimator, controller, kwargs for simulate)``."""
        validate.check_run_config(self)
        popts = dict(self.plant_options)
        if self.noise_std:
            popts["noise_std"] = self.noise_std
        plant = make_plant(self.plant, popts)  # a catalogue name, spec file, inline spec, DARMAPlant or system
        defaults = plant.defaults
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
        estimator.hold_known(known_mask(self.known, plant.n, plant.m, "known"))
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
                      y_init=y_init, u_init=self.u_init, seed=self.seed, diverge_limit=self.diverge_limit,
                      u_first=self.u_first, engine=self.engine)
        return plant, estimator, controller, kwargs


def run_config(cfg: dict | RunConfig, engine: str | None = None) -> BatchResult:
    """Build and simulate a run from a configuration (dict or RunConfig).

    Parameters
    ----------
    cfg : dict or RunConfig
    engine : {"numpy", "compiled", "auto"}, optional
        Overrides the configuration's ``engine`` field (see :func:`simulate`).
    """
    rc = cfg if isinstance(cfg, RunConfig) else RunConfig.from_dict(cfg)
    engine = engine or rc.engine or default_engine()
    rc = RunConfig(**{**rc.to_dict(), "engine": engine})
    plant, estimator, controller, kwargs = rc.build()
    config = rc.to_dict()
    config["resolved"] = {"plant": plant.config(), "estimator": estimator.settings(),
                          "controller": controller.config(), "theta0": np.asarray(kwargs["theta0"]).tolist()}
    return simulate(plant, estimator, controller, config=config, **kwargs)
