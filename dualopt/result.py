"""Simulation results: named series, events, metrics; JSON round trip; plots.

A closed-loop run (``dualopt.simulate``) produces a :class:`BatchResult`
holding arrays with a leading batch axis ``R``; ``BatchResult.run(i)`` gives
the :class:`SimulationResult` of run ``i``, truncated where that run stopped.
"""

from __future__ import annotations

import json
import math
from collections import UserList
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

# Series whose per-step value is a vector (stored as rows in JSON).
VECTOR_SERIES = ("theta_hat", "theta_true")


@dataclass
class Event:
    """Something that happened inside a run and was handled.

    Parameters
    ----------
    k : int
        Time index at which it happened (the step computing y(k)).
    run : int
        Index of the run in the batch.
    kind : str
        Short slug, e.g. ``"bracket-invalid"``, ``"diverged"``.
    message : str
        Human-readable description, including what was done about it.
    data : dict
        Inputs needed to reproduce the situation (JSON-serialisable).
    """

    k: int
    run: int
    kind: str
    message: str
    data: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The event as JSON-ready values (k, run, kind, message, data)."""
        return _jsonable(asdict(self))


class EventList(UserList):
    """A list of :class:`Event` that may be built when first read.

    ``EventList(build=f)`` holds no events until something reads it (``len``, iteration, indexing,
    comparison, JSON): then ``f()`` makes them, once, and the list behaves as the plain list of those
    events from then on (appending included). The compiled engine returns its events this way: turning
    its recorded rows into :class:`Event` objects (their texts are the controllers' own, one definition
    for both engines) costs more than the closed loop of a law that records an event at most steps, and a
    run whose events are never read need not pay for them. ``EventList(events)`` is an ordinary list.

    Parameters
    ----------
    initlist : iterable of Event, optional
        The events (an ordinary list).
    build : callable, optional
        ``build() -> iterable of Event``, called on the first read instead.
    """

    def __init__(self, initlist: Iterable[Event] | None = None, *, build: Callable[[], Iterable[Event]] | None = None):
        self._build = build
        self._data: list[Event] | None = None if build is not None else list(initlist or ())

    @property
    def data(self) -> list[Event]:
        """The events, built now if they were not yet."""
        if self._data is None:
            build, self._build = self._build, None
            self._data = list(build()) if build is not None else []
        return self._data

    @data.setter
    def data(self, value: list[Event]) -> None:
        self._build, self._data = None, value

    @property
    def built(self) -> bool:
        """Whether the events exist already (False: the next read builds them)."""
        return self._data is not None

    def __getstate__(self) -> dict:
        return {"_build": None, "_data": self.data}  # pickled as the events themselves (a builder may not pickle)

    def __repr__(self) -> str:
        return repr(self.data)


def _nonfinite(x: float) -> str | None:
    """The JSON value of a non-finite float, the one definition of the mapping: NaN -> null (``None``),
    +inf -> ``"inf"``, -inf -> ``"-inf"`` (:func:`_from_jsonable` reads them back)."""
    return None if x != x else ("inf" if x > 0 else "-inf")


def _jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays (recursively) to JSON-friendly objects; non-finite floats by :func:`_nonfinite`."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        if all(type(v) is float or type(v) is int for v in obj) and all(v - v == 0 for v in obj):
            return list(obj)  # finite Python numbers are final (x - x is NaN for inf and NaN)
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        if obj.ndim and obj.dtype.kind in "biuf":
            # numbers: tolist() makes Python numbers, final where finite; the non-finite floats (few, or none)
            # mapped one by one by the scalar rule (one pass over the array, not a call per element)
            bad = ~np.isfinite(obj) if obj.dtype.kind == "f" else None
            if bad is not None and bad.any():
                out = obj.astype(object)
                out[bad] = np.array([_nonfinite(v) for v in obj[bad].tolist()], dtype=object)
                return out.tolist()
            return obj.tolist()
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return _jsonable(obj.item())  # a numpy NaN is a NaN too
    if isinstance(obj, float) and not math.isfinite(obj):
        return _nonfinite(obj)
    if obj is None or isinstance(obj, (str, int, float, bool)):
        return obj
    if callable(getattr(obj, "config", None)):  # a plant or law given as an object: its own data
        return _jsonable(obj.config())
    # a callable reference/schedule, a python-control system: its description (the config stays JSON)
    return getattr(obj, "description", None) or getattr(obj, "__name__", None) or repr(obj)


def _integer_k(series: dict[str, np.ndarray]) -> None:
    """Store the time index ``k`` as integers (the engines build it as floats; its values are exact)."""
    k = series.get("k")
    if k is not None and not np.issubdtype(k.dtype, np.integer):
        series["k"] = np.broadcast_to(k.astype(np.int64), k.shape) if not k.flags.writeable else k.astype(np.int64)


def _from_jsonable(obj: Any) -> Any:
    if isinstance(obj, list):
        return [_from_jsonable(v) for v in obj]
    if obj is None:
        return np.nan
    if obj == "inf":
        return np.inf
    if obj == "-inf":
        return -np.inf
    return obj


def compute_metrics(series: dict[str, np.ndarray]) -> dict[str, float]:
    """Metrics of one run: ``steps``, ``sum_sq_tracking_error``, ``sum_sq_output``, ``max_abs_u``, ``max_abs_y``,
    ``final_param_error`` over its recorded steps (missing, NaN, when it has none).

    They are :func:`dualopt.metrics.batch_metrics` for a batch of one run, where each is defined.
    """
    from dualopt.metrics import batch_metrics

    y = np.asarray(series["y"], dtype=float)
    one = {k: np.asarray(series[k], dtype=float)[None] for k in ("y", "y_ref", "u", "theta_hat", "theta_true")}
    m = batch_metrics(one, [y.shape[0]])
    return {"steps": int(m["steps"][0]), **{name: float(m[name][0]) for name in (
        "sum_sq_tracking_error", "sum_sq_output", "max_abs_u", "max_abs_y", "final_param_error")}}


@dataclass
class SimulationResult:
    """One closed-loop run.

    Attributes
    ----------
    config : dict
        The full configuration that produced the run.
    series : dict of str -> ndarray
        ``k, y, y_ref, u, e, eta`` and any controller info (``alpha``,
        ``lam``, ``u_c``, ...) of shape ``(N,)``; ``theta_hat`` and
        ``theta_true`` of shape ``(N, p)``. Entry ``j`` belongs to time
        ``k[j]``: ``y(k)``, ``y*(k)``, ``u(k-1)``, ``theta_hat(k)``.
    events : list of Event or EventList
    stopped : bool
        True when the run was stopped early (divergence, non-finite state).
    """

    config: dict
    series: dict[str, np.ndarray]
    events: list[Event] | EventList = field(default_factory=list)
    stopped: bool = False

    def __post_init__(self) -> None:
        _integer_k(self.series)

    @property
    def metrics(self) -> dict[str, Any]:
        """``compute_metrics`` of the series, with the number of events and whether the run stopped."""
        m = compute_metrics(self.series)
        m["events"] = len(self.events)
        m["stopped"] = bool(self.stopped)
        return m

    def __getitem__(self, name: str) -> np.ndarray:
        return self.series[name]

    # ------------------------------------------------------------------ tables
    def to_pandas(self, layout: str = "wide") -> Any:
        """The series as a pandas DataFrame (needs pandas: ``pip install 'dualopt[data]'``).

        Parameters
        ----------
        layout : {"wide", "long"}
            ``"wide"``: one row per step, indexed by ``k``; vector series
            become columns ``theta_hat[a1]``, ``theta_hat[a2]``, ... ``"long"``:
            columns ``k, series, value`` (tidy data, vector entries named the
            same way), convenient for seaborn / groupby.

        Returns
        -------
        pandas.DataFrame
            ``attrs["config"]`` holds the run's configuration.
        """
        from dualopt.extras import require

        pd = require("pandas", "data", "SimulationResult.to_pandas")
        if layout not in ("wide", "long"):
            raise ValueError(f"layout must be 'wide' or 'long', got {layout!r}")
        p = self.series["theta_hat"].shape[-1] if "theta_hat" in self.series else 0
        columns = _flat_columns(self.series, _param_names(self.config, p))
        k = columns.pop("k", np.arange(1, len(next(iter(columns.values()), [])) + 1))
        wide = pd.DataFrame(columns, index=pd.Index(np.asarray(k, dtype=np.int64), name="k"))
        if layout == "long":
            wide = wide.reset_index().melt(id_vars="k", var_name="series", value_name="value")
        wide.attrs["config"] = _jsonable(self.config)
        return wide

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict:
        """Config, series, metrics, events and the stop flag as JSON-ready values."""
        return {
            "config": _jsonable(self.config),
            "series": {k: _jsonable(v) for k, v in self.series.items()},
            "metrics": _jsonable(self.metrics),
            "events": [e.to_dict() for e in self.events],
            "stopped": bool(self.stopped),
        }

    def to_json(self, path: str | Path | None = None) -> str:
        """The result as JSON text, also written (atomically) to ``path`` when given."""
        from dualopt.atomic import json_text, write_text

        text = json_text(self.to_dict(), indent=1, ready=True)  # to_dict's values are JSON-ready
        if path is not None:
            write_text(path, text)
        return text

    @classmethod
    def from_dict(cls, d: dict) -> "SimulationResult":
        """Inverse of :meth:`to_dict` (JSON null -> NaN, "inf"/"-inf" -> infinities).

        Raises
        ------
        ConfigError
            Naming the part (``result.series.y``, ``result.events[3]``, ...)
            that is missing or of the wrong kind.
        """
        from dualopt.errors import ConfigError

        if not isinstance(d, dict):
            raise ConfigError("result", f"must be a JSON object with config and series, got {type(d).__name__}")
        for key, kind in (("config", dict), ("series", dict), ("events", list)):
            if key in d and not isinstance(d[key], kind):
                raise ConfigError(f"result.{key}", f"must be a JSON {'object' if kind is dict else 'array'}")
        if "config" not in d or "series" not in d:
            raise ConfigError("result.config" if "config" not in d else "result.series", "missing")
        series = {}
        for k, v in d["series"].items():
            try:
                series[k] = np.array(_from_jsonable(v), dtype=np.int64 if k == "k" else float)
            except (TypeError, ValueError):
                raise ConfigError(f"result.series.{k}", "must be an array of numbers (rows of equal length)") from None
        events = []
        for i, e in enumerate(d.get("events", [])):
            try:
                events.append(Event(**e))
            except TypeError:
                raise ConfigError(f"result.events[{i}]", "must be an object with k, run, kind, message (and data)") \
                    from None
        return cls(config=d["config"], series=series, events=events, stopped=bool(d.get("stopped", False)))

    @classmethod
    def from_json(cls, path: str | Path) -> "SimulationResult":
        """Load a result written by :meth:`to_json`.

        Raises
        ------
        ConfigError
            Naming the file: missing, unreadable, not JSON (truncated or
            damaged), or not a result (:meth:`from_dict` names the part).
        """
        from dualopt.errors import ConfigError

        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(str(path), f"cannot read the result file: {exc}") from None
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ConfigError(str(path), f"not valid JSON (truncated or damaged?): {exc}") from None
        try:
            return cls.from_dict(doc)
        except ConfigError as exc:
            raise ConfigError(str(path), str(exc)) from None

    # ------------------------------------------------------------------ plot
    def plot(self, path: str | Path | None = None, title: str | None = None, label: str | None = None) -> Any:
        """Plot output vs reference, input, and parameter estimates.

        Returns the matplotlib Figure; saves it when ``path`` is given.
        """
        from dualopt.plotting import plot_runs

        return plot_runs({label or self.config.get("controller", "run"): self}, path=path, title=title)


@dataclass
class BatchResult:
    """R closed-loop runs simulated together (arrays with a leading batch axis).

    ``series[name]`` has shape ``(R, N)`` or ``(R, N, p)``; ``stop_index[i]``
    is the number of valid steps of run ``i`` (``N`` when it ran to the end).
    """

    config: dict
    series: dict[str, np.ndarray]
    #: a list, or an :class:`EventList` built when first read (the compiled engine)
    events: list[Event] | EventList
    stop_index: np.ndarray
    #: how it was computed (engine, threads, numba cache, compile time); not part of the
    #: result's JSON, so results stay byte-identical from run to run
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        _integer_k(self.series)

    @property
    def n_runs(self) -> int:
        """Number of runs R."""
        return int(self.stop_index.shape[0])

    def run(self, i: int) -> SimulationResult:
        """The result of run ``i``, truncated where it stopped."""
        n = int(self.stop_index[i])
        series = {k: np.array(v[i, :n]) for k, v in self.series.items()}
        events = [e for e in self.events if e.run == i]
        steps = self.series["y"].shape[1]
        return SimulationResult(config=self.config, series=series, events=events, stopped=n < steps)

    def metrics_table(self) -> list[dict]:
        """One dict of metrics per run."""
        return [self.run(i).metrics for i in range(self.n_runs)]

    def to_xarray(self) -> Any:
        """The batch as an xarray Dataset (needs xarray: ``pip install 'dualopt[data]'``).

        Dimensions ``run`` (0..R-1), ``k`` (1..N) and, for the vector series
        ``theta_hat`` / ``theta_true``, ``param`` (``a1..an, b1..bm``).
        Steps after a run stopped are NaN (the engines record zeros or NaN
        there); ``stop_index`` is a variable over ``run``. ``attrs`` are the
        configuration: its numbers and strings as they are, tables, lists and
        booleans as JSON text (netCDF attributes must be flat), plus
        ``n_events``.

        Returns
        -------
        xarray.Dataset
        """
        from dualopt.extras import require

        xr = require("xarray", "data", "BatchResult.to_xarray")
        R, N = self.series["y"].shape[:2]
        k = np.asarray(self.series["k"][0]) if "k" in self.series else np.arange(1, N + 1)
        valid = np.arange(N)[None, :] < self.stop_index[:, None]  # (R, N)
        data_vars: dict[str, Any] = {}
        param = None
        for name, values in self.series.items():
            if name == "k":
                continue
            arr = np.array(values, dtype=float)
            if arr.ndim == 3:
                arr[~valid] = np.nan
                data_vars[name] = (("run", "k", "param"), arr)
                param = arr.shape[2]
            else:
                arr[~valid] = np.nan
                data_vars[name] = (("run", "k"), arr)
        data_vars["stop_index"] = (("run",), np.asarray(self.stop_index, dtype=np.int64))
        coords: dict[str, Any] = {"run": np.arange(R), "k": np.asarray(k, dtype=np.int64)}
        if param is not None:
            coords["param"] = _param_names(self.config, param)
        ds = xr.Dataset(data_vars, coords=coords)
        ds.attrs.update(_flat_attrs(self.config))
        ds.attrs["n_events"] = len(self.events)
        return ds


def _flat_attrs(config: dict) -> dict[str, Any]:
    """The config as netCDF-safe attributes: numbers and strings kept, the rest as JSON text."""
    out: dict[str, Any] = {}
    for key, value in _jsonable(config).items():
        keep = isinstance(value, (str, int, float)) and not isinstance(value, bool)
        out[key] = value if keep else json.dumps(value)
    return out


def _flat_columns(series: dict[str, np.ndarray], names: list[str] | None = None) -> dict[str, np.ndarray]:
    """Series as 1-D columns; an ``(N, p)`` series becomes ``name[a1]`` .. (``names``) or ``name[0]`` .."""
    out: dict[str, np.ndarray] = {}
    for name, values in series.items():
        arr = np.asarray(values)
        if arr.ndim == 2:
            labels = names if names is not None and len(names) == arr.shape[1] else range(arr.shape[1])
            for i, label in enumerate(labels):
                out[f"{name}[{label}]"] = arr[:, i]
        else:
            out[name] = arr
    return out


def _param_names(config: dict, p: int) -> list[str]:
    """``a1..an, b1..bm`` from the resolved plant of the config, else ``theta0..``."""
    plant = (config.get("resolved") or {}).get("plant") or config.get("plant")
    if isinstance(plant, dict) and "a" in plant and "b" in plant and len(plant["a"]) + len(plant["b"]) == p:
        return [f"a{i + 1}" for i in range(len(plant["a"]))] + [f"b{j + 1}" for j in range(len(plant["b"]))]
    return [f"theta{i}" for i in range(p)]
