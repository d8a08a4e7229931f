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

import json
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from dualopt.conventions import theta_from_ab
from dualopt.errors import ConfigError
from dualopt.registry import PLANTS, lookup, register_plant
from dualopt.validate import read_text_file


def _finite_vector(value: Any, field_name: str, min_len: int = 1) -> np.ndarray:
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
        """From its table ``{step = <number>, from_k = <int>}``; ConfigError naming ``disturbance`` otherwise."""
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
        """Its table, as :meth:`from_dict` reads it."""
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
    defaults : dict
        Run settings that go with the plant (``theta0``, ``P0``, ``y_init``),
        used by :class:`dualopt.simulate.RunConfig` where the run leaves them unset.
    """

    a: Any
    b: Any
    schedule: Sequence[Any] = ()
    noise_std: float = 0.0
    disturbance: Any = 0.0
    name: str = "custom"
    defaults: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.a = _finite_vector(self.a, "plant.a")
        self.b = _finite_vector(self.b, "plant.b")
        if not np.any(self.b):  # as from_system refuses a zero numerator: no law can act on such a plant
            raise ConfigError("plant.b", f"all zero, got {self.b.tolist()}: the input never reaches the output")
        self.n, self.m = self.a.size, self.b.size
        changes = []
        for i, entry in enumerate(self.schedule):
            if isinstance(entry, Mapping):  # the TOML/JSON form {from_k = 231, a = [...], b = [...]}
                if set(entry) != {"from_k", "a", "b"}:
                    raise ConfigError(f"plant.schedule[{i}]", f"a change is {{from_k, a, b}}, got keys {sorted(entry)}")
                entry = (entry["from_k"], entry["a"], entry["b"])
            try:
                k_first, a_new, b_new = entry
                k_first = int(k_first)
            except (TypeError, ValueError):
                raise ConfigError(f"plant.schedule[{i}]", "must be (k_first, a, b) or {from_k, a, b}") from None
            a_new = _finite_vector(a_new, f"plant.schedule[{i}].a")
            b_new = _finite_vector(b_new, f"plant.schedule[{i}].b")
            if a_new.size != self.n or b_new.size != self.m:
                raise ConfigError(f"plant.schedule[{i}]", f"orders must stay (n, m) = ({self.n}, {self.m})")
            changes.append((k_first, theta_from_ab(a_new, b_new)))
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
        """Number of parameters n + m."""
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
        """d(k), the load disturbance added to y(k)."""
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

    def open_loop(self, u: np.ndarray, y_init: Any = None, u_init: Any = None,
                  rng: np.random.Generator | None = None) -> np.ndarray:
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
        """The plant as plain data (its catalogue name, coefficients, schedule, noise, disturbance)."""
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
def _catalogue(name: str, a: list[float], b: list[float], schedule: Sequence[Any] = (),
               **defaults: Any) -> Callable[..., DARMAPlant]:
    """Register a thesis plant; ``defaults`` are the thesis's run settings."""

    @register_plant(name)
    def make(noise_std: float = 0.0, disturbance: Any = 0.0, schedule_override: Any = None) -> DARMAPlant:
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


# --------------------------------------------------------------------- any linear plant
#: Keys of an inline plant specification (dict, TOML table, JSON object).
PLANT_SPEC_FIELDS = ("name", "a", "b", "schedule", "noise_std", "disturbance", "theta0", "P0", "y_init")
#: Keys of the spec that are run settings (the plant's ``defaults``), not part of the plant.
RUN_DEFAULT_FIELDS = ("theta0", "P0", "y_init")
#: ``plant_options`` an inline or given plant accepts (a catalogue plant: its factory's arguments).
PLANT_OPTIONS = ("noise_std", "disturbance", "schedule")


def plant_from_spec(spec: Mapping[str, Any], where: str = "plant") -> DARMAPlant:
    """A :class:`DARMAPlant` from an inline specification.

    Parameters
    ----------
    spec : mapping
        ``{"a": [a1..an], "b": [b1..bm]}`` (required) and optionally
        ``schedule`` (a list of ``{from_k, a, b}`` tables or ``(k_first, a, b)``
        triples), ``noise_std``, ``disturbance`` (number or
        ``{step, from_k}``), ``name``, and the run settings ``theta0``
        (n + m numbers), ``P0`` (number > 0) and ``y_init`` (past outputs
        ``[y(0), y(-1), ...]``), used where the run leaves them unset.
    where : str
        Field name used in error messages.

    Raises
    ------
    ConfigError
        Naming the field (``plant.a``, ``plant.theta0``, ...): unknown keys,
        missing ``a``/``b``, non-finite or wrongly sized values.
    """
    if not isinstance(spec, Mapping):
        raise ConfigError(where, f"an inline plant is a table {{a = [...], b = [...], ...}}, got {spec!r}")
    for key in spec:
        if key not in PLANT_SPEC_FIELDS:
            raise ConfigError(f"{where}.{key}", f"unknown plant field; known: {', '.join(PLANT_SPEC_FIELDS)}")
    for key in ("a", "b"):
        if key not in spec:
            raise ConfigError(f"{where}.{key}", "required: an inline plant needs both a = [a1..an] and b = [b1..bm]")
    name = spec.get("name", "custom")
    if not isinstance(name, str):
        raise ConfigError(f"{where}.name", f"must be a string, got {name!r}")
    try:
        plant = DARMAPlant(spec["a"], spec["b"], schedule=spec.get("schedule", ()) or (),
                           noise_std=spec.get("noise_std", 0.0), disturbance=spec.get("disturbance", 0.0),
                           name=name)
    except ConfigError as exc:  # DARMAPlant names "plant.a", "noise_std", ...: name them inside ``where``
        field_name = exc.field if exc.field.startswith("plant.") else f"plant.{exc.field}"
        raise ConfigError(where + field_name[len("plant"):], exc.message) from None
    defaults: dict[str, Any] = {}
    if spec.get("theta0") is not None:
        defaults["theta0"] = _finite_vector(spec["theta0"], f"{where}.theta0").tolist()
        if len(defaults["theta0"]) != plant.p:
            raise ConfigError(f"{where}.theta0", f"needs n + m = {plant.p} entries, got {len(defaults['theta0'])}")
    if spec.get("P0") is not None:
        P0 = spec["P0"]
        if isinstance(P0, bool) or not isinstance(P0, (int, float)) or not np.isfinite(P0) or P0 <= 0:
            raise ConfigError(f"{where}.P0", f"must be a number > 0 (P(0) = P0 * I), got {P0!r}")
        defaults["P0"] = float(P0)
    if spec.get("y_init") is not None:
        defaults["y_init"] = _finite_vector(spec["y_init"], f"{where}.y_init").tolist()
        if len(defaults["y_init"]) > max(plant.n, plant.m) + 2:
            raise ConfigError(f"{where}.y_init", f"at most {max(plant.n, plant.m) + 2} past outputs")
    plant.defaults = defaults
    return plant


def load_plant_file(path: str | Path) -> dict:
    """Read an inline plant specification from a TOML or JSON file.

    The file holds the spec's keys at its top level or in a ``[plant]`` table
    (see :func:`plant_from_spec`). The spec is validated here.
    """
    path = Path(path)
    text = read_text_file(path, "plant")
    try:
        doc = json.loads(text) if path.suffix.lower() == ".json" else tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError("plant", f"{path}: cannot parse: {exc}") from None
    if isinstance(doc, dict) and set(doc) == {"plant"} and isinstance(doc["plant"], dict):
        doc = doc["plant"]
    plant_from_spec(doc)
    return doc


def is_plant_file(text: str) -> bool:
    """Whether a ``--plant`` value names a spec file (``*.toml`` / ``*.json``) rather than a catalogue plant."""
    return isinstance(text, str) and Path(text).suffix.lower() in (".toml", ".json")


def make_plant(spec: Any, options: Mapping[str, Any] | None = None) -> DARMAPlant:
    """The plant of a run, from any of the accepted forms.

    Parameters
    ----------
    spec : str, mapping, DARMAPlant or LTI system
        A catalogue name (``dualopt list plants``), the path of a TOML/JSON
        spec file, an inline spec (:func:`plant_from_spec`), a
        :class:`DARMAPlant`, or a discrete-time python-control / scipy system
        (:func:`from_system`).
    options : mapping, optional
        ``plant_options``: for a catalogue plant, its factory's keyword
        arguments; otherwise ``noise_std``, ``disturbance``, ``schedule``,
        which replace the spec's.

    Returns
    -------
    DARMAPlant
        Its ``defaults`` hold the run settings that go with it (theta0, P0, y_init).
    """
    options = dict(options or {})
    if isinstance(spec, str) and not is_plant_file(spec):
        from dualopt.simulate import construct  # the one way registered factories get their options

        return construct(lookup(PLANTS, spec, "plant"), options, "plant_options")
    if isinstance(spec, str):
        spec = load_plant_file(spec)
    for key in options:
        if key not in PLANT_OPTIONS:
            raise ConfigError(f"plant_options.{key}", f"unknown option; accepted: {', '.join(PLANT_OPTIONS)}")
    if isinstance(spec, Mapping):
        return plant_from_spec({**spec, **options})
    if isinstance(spec, DARMAPlant):
        return replace(spec, **options) if options else spec
    if _is_lti(spec):
        return from_system(spec, **options)
    raise ConfigError("plant", "must be a catalogue name, a spec file, an inline table {a, b, ...}, a DARMAPlant "
                               f"or a discrete-time python-control/scipy system, got {type(spec).__name__}")


def _is_lti(obj: Any) -> bool:
    module = type(obj).__module__ or ""
    return module.split(".")[0] in ("control", "scipy") and hasattr(obj, "dt")


def _tf_coefficients(system: Any) -> tuple[np.ndarray, np.ndarray, Any]:
    """``(num, den, dt)`` in descending powers of z of a SISO python-control or scipy system."""
    module = type(system).__module__.split(".")[0]
    if module == "control":
        if system.ninputs != 1 or system.noutputs != 1:
            raise ConfigError("plant", f"must be SISO, got {system.noutputs} outputs x {system.ninputs} inputs")
        import control

        tf = control.tf(system) if not isinstance(system, control.TransferFunction) else system
        return np.asarray(tf.num[0][0], float), np.asarray(tf.den[0][0], float), tf.dt
    from scipy import signal

    if not isinstance(system, signal.dlti):
        raise ConfigError("plant", "a scipy system must be discrete-time (scipy.signal.dlti); "
                                   "discretise it first (cont2discrete or lti.to_discrete(dt))")
    if isinstance(system, signal.StateSpace) and system.B.shape[1] != 1:
        # to_tf() would silently keep the first input only
        raise ConfigError("plant", f"must be SISO, got {system.B.shape[1]} inputs")
    tf = system.to_tf()
    num = np.asarray(tf.num, float)
    if num.ndim > 1:  # scipy keeps one numerator row per output, and squeezes a single one to 1-D
        raise ConfigError("plant", f"must be SISO, got {num.shape[0]} outputs")
    return num, np.asarray(tf.den, float), tf.dt


def _trim_leading(coefficients: Any) -> np.ndarray:
    """Drop leading coefficients that are zero to round-off (a state-space -> tf conversion leaves ~1e-17)."""
    c = np.atleast_1d(np.asarray(coefficients, float))
    scale = np.max(np.abs(c)) if c.size else 0.0
    keep = np.flatnonzero(np.abs(c) > 1e-12 * scale)
    return c[keep[0]:] if keep.size else c[:0]


def from_system(system: Any, *, allow_delay: bool = False, name: str = "from-system",
                **spec: Any) -> DARMAPlant:
    """A :class:`DARMAPlant` from a discrete-time SISO linear system.

    ``G(z) = (c_0 z^r + ... + c_r) / (d_0 z^n + d_1 z^{n-1} + ... + d_n)``
    is, in the shift operator, the DARMA model (3.2) with
    ``a_i = -d_i / d_0`` and ``b_j = c'_j / d_0``, where ``c'`` is the
    numerator aligned to ``z^{n-1} ... z^0`` (``b_1`` multiplies ``u(k-1)``).

    Parameters
    ----------
    system : control.TransferFunction, control.StateSpace or scipy.signal.dlti
        Discrete-time (``dt`` not 0/None), one input, one output. State-space
        models are converted to their transfer function first (python-control
        ``tf``, scipy ``to_tf``); cancelling pole/zero pairs are kept.
    allow_delay : bool
        The thesis's laws assume a delay of exactly one step (A3,
        ``b_1 != 0``). With ``allow_delay=True`` a longer delay ``d`` is
        accepted and written as ``d - 1`` leading zeros of ``b``
        (the laws then see ``b_1 = 0``).
    name : str
        Name stored in the result's config.
    **spec
        Further fields of :func:`plant_from_spec` (``schedule``,
        ``noise_std``, ``disturbance``, ``theta0``, ``P0``, ``y_init``).

    Raises
    ------
    ConfigError
        For a continuous-time, MIMO or improper system, direct feedthrough
        (delay 0), a delay above one step without ``allow_delay``, or a zero
        numerator. (A zero denominator is refused by python-control and scipy
        when the system is built.)
    """
    for key in ("a", "b"):
        if key in spec:
            raise ConfigError(f"plant.{key}", "comes from the system; give only the other spec fields")
    num, den, dt = _tf_coefficients(system)
    if dt is None or dt is False or (not isinstance(dt, bool) and dt == 0):
        raise ConfigError("plant", "must be a discrete-time system (dt > 0 or True); discretise it first "
                                   "(control.c2d / scipy cont2discrete)")
    num, den = _trim_leading(num), _trim_leading(den)
    if num.size == 0:
        raise ConfigError("plant", "the numerator is zero: the input does not reach the output")
    n = den.size - 1
    delay = n - (num.size - 1)
    if n < 1 or delay < 1:
        raise ConfigError("plant", f"needs a delay of at least one step (deg den - deg num >= 1), got {delay}: "
                                   "direct feedthrough or an improper system has no DARMA form (3.2)")
    if delay > 1 and not allow_delay:
        raise ConfigError("plant", f"has a delay of {delay} steps; the laws assume one (A3: b1 != 0). "
                                   "Pass allow_delay=True to pad b with leading zeros")
    lead = den[0]
    a = -den[1:] / lead
    b = np.concatenate([np.zeros(delay - 1), num / lead])
    return plant_from_spec({"a": a.tolist(), "b": b.tolist(), "name": name, **spec})
