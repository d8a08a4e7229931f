"""Parameter sweeps: a grid of closed-loop runs, chunked, on any executor.

A sweep file (TOML) fixes a base experiment and a grid over any
:class:`dualopt.simulate.RunConfig` fields::

    [base]                      # a RunConfig (dualopt simulate's fields)
    plant = "eq3.37"
    controller = "dual-projection"
    steps = 400
    noise_std = 0.05

    [grid]                      # field -> values; the runs are the product
    alpha = [0.01, 0.1, 1.0]
    lam = {logspace = [-2, 1, 4]}           # also linspace = [a, b, n]
    seed = {range = [0, 20]}                # range = [start, stop(, step)]
    "controller_options.method" = ["chandrupatla", "bisect"]

    [[grid.variant]]            # optional joint axis: fields set together
    label = "dual-ls"           # its column in results.csv
    controller = "dual-ls"
    estimator = "rls"
    [[grid.variant]]
    label = "horizon N=5"
    controller = "dual-horizon"
    controller_options = {horizon = 5}

    [sweep]
    chunk_size = 1024           # runs per engine call / per task
    partial_sums = [10, 30]     # optional: sums over the first k steps too
    step_values = ["u"]         # optional: a series' value at every step (u#1, u#2, ...)

    [heatmap]                   # optional; default: first two non-seed axes
    metric = "sum_sq_tracking_error"
    x = "alpha"
    y = "lam"
    agg = "mean"                # or "median"; diverged runs are left out

``grid.variant`` is the one axis that is not a RunConfig field: a list of
tables, each setting several fields at once (a controller together with its
estimator and options, say), so that the grid is the product of the other
axes with the variants rather than with every field separately. Each table
needs a unique ``label`` (the ``variant`` column of the table); its other
keys are RunConfig fields (option tables as tables, replacing the base's)
except ``seed`` and ``runs``, and no field may be both a variant key and
another grid axis.

``dualopt sweep FILE --out DIR`` writes ``DIR/results.csv`` (one row per run:
its grid values and metrics ``sum_sq_tracking_error``,
``final_param_error``, ``max_abs_u``, ``rms_u``, ``events``, ``diverged``, ...),
``DIR/results.parquet`` (the same table, when pyarrow is installed),
``DIR/heatmap.png``, and ``DIR/sweep.json`` (the sweep as run, with its
fingerprint and the package versions). The metrics are those of
:mod:`dualopt.metrics`, computed for a whole chunk at once (one numpy pass per
metric), equal bit for bit to :func:`dualopt.result.compute_metrics` of each
run alone. ``sweep.partial_sums = [k, ...]`` adds the columns
``sum_sq_output@k`` and ``sum_sq_tracking_error@k``: the same sums over the
first k steps of the same run. A run's random numbers are one stream read in
step order, so these are the sums of the k-step run with the same seed
whenever the law does not depend on the number of steps (it is not so for a
law that knows the steps to go, such as ``optimal-dual``): one run serves
several horizons. ``sweep.step_values = ["u", "theta_hat[1]", ...]`` adds,
for each recorded series named (a vector series by its component), one
column per step, ``u#k`` (:func:`dualopt.metrics.step_values`: the value
at step k, NaN after the run stopped), for statistics over k (a
proportion of runs at each step, say) without simulating the runs again.

How the work is cut
-------------------
Rows are the grid's product in file order (``run`` = position). Rows that
share every field except the *batchable* ones (``seed``, ``theta0``,
``y_init``, ``u_init`` and, for constant weight schedules, ``alpha`` and
``lam``) form a group and go through the batched engine together, in
chunks of ``chunk_size`` consecutive rows; one chunk is one task. The plan
depends only on the sweep file, never on the executor or the number of
workers, and every run has its own random stream ``default_rng(seed)``
(:func:`dualopt.simulate.make_rng`): a row is the same single run that
``dualopt simulate --seed SEED`` (with the row's values) gives, and the
table is identical, bit for bit, across executors.

Executors
---------
``inprocess`` (default) runs the chunks one after the other; ``processes``
uses a ``concurrent.futures.ProcessPoolExecutor`` (``--workers``, default
the number of cores); ``dask`` submits one task per chunk to the
dask.distributed scheduler at ``--scheduler tcp://HOST:PORT`` (its workers
need ``dualopt`` installed, same version), or to a local cluster of
``--workers`` processes when no scheduler is given. Results come back to
this process, which writes the chunk files.

``dualopt sweep A.toml B.toml ... --out DIR`` (several files, :func:`run_sweeps`)
runs each into ``DIR/<file stem>``, on one executor: its workers are started
once, and they go on with the next sweep's chunks while the last ones of a
sweep still run, so a study of several sweep files loses no worker time
between them. Each folder is the one ``dualopt sweep FILE --out
DIR/<file stem>`` would write, and resumes the same way.

Resuming, exclusivity, failures
-------------------------------
A running sweep owns ``DIR`` through an OS lock on ``DIR/.lock``: a second
sweep started on the same folder is refused with one line (exit 2), and a
folder holding another sweep's results (``sweep.json``'s fingerprint) is
refused too. The kernel drops the lock when its holder ends, however it
ends, so a rerun after a kill is never blocked; once it holds the lock, a
sweep removes the hidden temporary files a killed predecessor left
(:func:`dualopt.atomic.stale_temporaries`).

Each finished chunk is written to ``DIR/chunks/chunk-NNNNNN.csv`` and then
its manifest ``chunk-NNNNNN.json`` (the sweep's fingerprint, the runs it
holds, the SHA-256 of the table), both atomically. A rerun with the same
sweep verifies every chunk against its manifest and skips the good ones; a
chunk whose table or manifest was changed or removed is recomputed and
reported (``damaged_chunks`` in the summary, one line each on stderr).

A chunk whose closed loop raised records the error in its rows (column
``error``; it belongs to the configuration and would recur) and the sweep
goes on. A chunk lost to the machine (a dead worker, MemoryError, OSError,
a memory refusal) is not recorded: it is reported (``lost_chunks``, exit
1) and a rerun retries it. Workers end with the sweep process that started
them (on Linux through ``PR_SET_PDEATHSIG``, elsewhere through a thread
watching the parent), so killing the sweep leaves no orphan.

Sizes are checked before anything is planned: the grid's runs are counted
without expanding it, and a grid or a chunk whose memory estimate is over
``--max-memory`` is refused (:mod:`dualopt.resources`). The plan is built
from the axes, never by walking the rows (:func:`plan`: its cost is the
number of groups), and the tasks are built from it as workers free up (at
most ``2 x workers`` in flight). The final table is streamed from the
chunk files to ``results.csv`` (and ``results.parquet``) without ever
holding its rows: an index of 16 bytes per run puts them in run order
(:func:`write_table`). ``dualopt sweep`` never loads the table;
:func:`run_sweep` reads it back only when asked (``load_table``, checked
against ``--max-memory`` first). A long sweep (:data:`dualopt.resources.PILOT_MIN_WORK` step-runs
or more) is timed on a pilot of its first groups before anything is
written; the estimate is printed, and refused past ``--max-time``
(:func:`check_sweep_time`).
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import importlib.util
import io
import itertools
import json
import math
import os
import shutil
import sys
import tempfile
import threading
import time
import tomllib
from array import array
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, cast, overload

import numpy as np

from dualopt.atomic import (
    atomic_open,
    check_output,
    json_text,
    save_figure,
    stale_temporaries,
    temp_path,
    write_json,
    write_text,
)
from dualopt.errors import ConfigError
from dualopt.resources import ResourceError

#: Fields that may differ between the runs of one engine call.
BATCHABLE = ("seed", "theta0", "y_init", "u_init")
#: Weights batched as per-run arrays when the controller's schedule is constant.
WEIGHTS = ("alpha", "lam")
#: Nested option tables addressable as "controller_options.KEY" in the grid.
OPTION_TABLES = ("controller_options", "estimator_options", "plant_options")
#: Series the metrics need (the rest are not recorded in sweeps).
RECORD = ("y", "y_ref", "u", "theta_hat", "theta_true")
METRICS = ("steps", "sum_sq_tracking_error", "final_param_error", "max_abs_u", "rms_u", "max_abs_y",
           "sum_sq_output", "events", "event_kinds", "diverged", "error")
AGGREGATES = ("mean", "median", "max", "min")
EXECUTORS = ("inprocess", "processes", "dask")
TOP_LEVEL = ("base", "grid", "sweep", "heatmap")
DEFAULT_CHUNK = 1024
DEFAULT_SEED = 0  # RunConfig's default seed
#: The joint axis: grid.variant = [{label = "...", field = value, ...}, ...].
VARIANT = "variant"
#: Failures of the machine, not of a run's configuration: such a chunk is not recorded (a rerun retries it).
NOT_THE_RUNS_FAULT = (MemoryError, OSError, ResourceError)
#: The lock file that makes one sweep the owner of its folder while it runs.
LOCK_NAME = ".lock"
#: Chunks in flight per worker (the plan is streamed: tasks are built as workers free up).
IN_FLIGHT_PER_WORKER = 2


# ------------------------------------------------------------------ per-run weights
class PerRunWeight:
    """A weight schedule that is a fixed value per run: ``ctx -> values``.

    This is how runs with different constant ``alpha``/``lam`` share one
    engine call: the controllers accept a callable weight (a user schedule)
    returning ``(R,)`` values, which equals ``R`` runs with the constants.

    Parameters
    ----------
    values : sequence of float
        One weight per run of the batch.
    """

    __name__ = "per-run"

    def __init__(self, values):
        self.values = np.asarray(values, dtype=float)

    def __call__(self, ctx) -> np.ndarray:
        return self.values

    def __repr__(self) -> str:
        return f"PerRunWeight({self.values.tolist()!r})"


# ------------------------------------------------------------------ the sweep spec
@dataclass
class Sweep:
    """A validated sweep: base config, ordered grid, chunking and heatmap.

    Use :func:`load_sweep` (file) or :func:`parse_sweep` (dict) to build one.
    """

    base: dict
    grid: dict
    chunk_size: int = DEFAULT_CHUNK
    batch_weights: bool = True
    partial_sums: tuple = ()
    step_values: tuple = ()
    heatmap: dict | None = None
    source: str = ""
    plan_groups: list = field(default_factory=list, repr=False)

    @property
    def n_runs(self) -> int:
        """Runs in the grid: the product of its axes' lengths."""
        return math.prod(len(v) for v in self.grid.values())

    def rows(self):
        """The runs: ``(run index, {field: value})`` in product order."""
        names = list(self.grid)
        for i, combo in enumerate(itertools.product(*(self.grid[n] for n in names))):
            yield i, dict(zip(names, combo))

    def row(self, i: int) -> dict:
        """The grid values of run ``i`` (the ``i``-th of :meth:`rows`, without walking the grid)."""
        values = {}
        for name in reversed(list(self.grid)):  # the product's last axis varies fastest
            i, j = divmod(i, len(self.grid[name]))
            values[name] = self.grid[name][j]
        return {name: values[name] for name in self.grid}

    def row_index(self, digits) -> int:
        """The run index of the grid point with these positions on the axes (the inverse of :meth:`row`)."""
        i = 0
        for name, d in zip(self.grid, digits):
            i = i * len(self.grid[name]) + d
        return i

    def to_dict(self) -> dict:
        """Base, grid and sweep settings: what defines the sweep's results."""
        opts: dict[str, Any] = {"chunk_size": self.chunk_size, "batch_weights": self.batch_weights}
        if self.partial_sums:  # only when set: the fingerprints of the sweeps without them stay as they were
            opts["partial_sums"] = list(self.partial_sums)
        if self.step_values:  # the same
            opts["step_values"] = list(self.step_values)
        return {"base": self.base, "grid": self.grid, "sweep": opts, "heatmap": self.heatmap}

    def fingerprint(self) -> str:
        """First 16 hex digits of the SHA-256 of :meth:`to_dict` (a folder's results belong to one sweep)."""
        text = json.dumps(self.to_dict(), sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def _expand(field_name: str, spec) -> list:
    """Grid values: a list, or ``{range|linspace|logspace = [...]}``."""
    where = f"grid.{field_name}"
    if isinstance(spec, list):
        return spec
    if isinstance(spec, dict):
        if len(spec) != 1:
            raise ConfigError(where, "a generated axis is one of {range = [...]}, {linspace = [a, b, n]}, "
                                     "{logspace = [a, b, n]}")
        (kind, args), = spec.items()
        if not isinstance(args, list) or not all(isinstance(a, (int, float)) and not isinstance(a, bool)
                                                 for a in args):
            raise ConfigError(where, f"{kind} needs a list of numbers, got {args!r}")
        if kind == "range":
            if not 1 <= len(args) <= 3 or not all(isinstance(a, int) for a in args):
                raise ConfigError(where, f"range needs 1 to 3 integers, got {args!r}")
            return list(range(*args))
        if kind in ("linspace", "logspace"):
            if len(args) != 3 or not isinstance(args[2], int) or args[2] < 1:
                raise ConfigError(where, f"{kind} needs [start, stop, count >= 1], got {args!r}")
            fn = np.linspace if kind == "linspace" else np.logspace
            return [float(v) for v in fn(args[0], args[1], args[2])]
        raise ConfigError(where, f"unknown generator {kind!r}; use range, linspace or logspace")
    raise ConfigError(where, f"must be a list of values (or a range/linspace/logspace table), got {spec!r}")


def _axis_size(spec) -> int:
    """Values an axis will have, counted without expanding it (0 when :func:`_expand` will refuse it)."""
    if isinstance(spec, list):
        return len(spec)
    if isinstance(spec, dict) and len(spec) == 1:
        (kind, args), = spec.items()
        if kind == "range" and isinstance(args, list) and 1 <= len(args) <= 3 and all(_is_int(a) for a in args):
            return len(range(*args))
        if kind in ("linspace", "logspace") and isinstance(args, list) and len(args) == 3 and _is_int(args[2]):
            return max(args[2], 0)
    return 0


def _check_grid_size(grid_doc: dict) -> None:
    """Count the grid's runs before expanding or planning anything; refuse one that would not fit."""
    from dualopt.resources import SWEEP_BYTES_PER_RUN, check_memory

    n_runs = math.prod(_axis_size(spec) for spec in grid_doc.values())
    check_memory(n_runs * SWEEP_BYTES_PER_RUN,
                 f"the sweep grid ({n_runs:,} runs x {SWEEP_BYTES_PER_RUN} B for its plan, rows and table)",
                 "the grid")


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _check_type(where: str, name: str, v) -> None:
    """Type checks of one value of a RunConfig field (bad types name the field)."""
    def bad(expected):
        raise ConfigError(where, f"must be {expected}, got {v!r}")

    if name in ("estimator", "controller") and not isinstance(v, str):
        bad("a name (string)")
    if name == "plant" and not isinstance(v, (str, dict)):
        bad("a plant name or an inline plant table {a = [...], b = [...]}")
    if name == "steps" and not (_is_int(v) and v >= 1):
        bad("an integer >= 1")
    if name == "seed" and not (_is_int(v) and v >= 0):
        bad("an integer >= 0 (sweeps need explicit seeds)")
    if name in ("noise_std", "diverge_limit") and not (_is_number(v) and math.isfinite(v)):
        bad("a finite number")
    if name in WEIGHTS and v is not None and not _is_number(v):
        bad("a number")
    if name in ("theta0", "y_init", "u_init") and v is not None and not (
            isinstance(v, list) and v and all(_is_number(x) for x in v)):
        bad("a list of numbers")
    if name in OPTION_TABLES and not isinstance(v, dict):
        bad("a table of options")


def parse_sweep(doc: dict, source: str = "") -> Sweep:
    """Validate a sweep document (the parsed TOML) and plan its chunks.

    Raises
    ------
    ConfigError
        Naming the field: unknown fields, an empty grid or axis, bad types,
        values the plant/estimator/controller reject.
    """
    from dualopt.simulate import RunConfig

    if not isinstance(doc, dict):
        raise ConfigError("sweep", f"must be a table ([base], [grid], ...), got {type(doc).__name__}")
    for key in doc:
        if key not in TOP_LEVEL:
            raise ConfigError(key, f"unknown sweep section; known: {', '.join(TOP_LEVEL)}")
    known = set(RunConfig.__dataclass_fields__)
    base = doc.get("base", {})
    if not isinstance(base, dict):
        raise ConfigError("base", "must be a table of RunConfig fields")
    for key, v in base.items():
        if key not in known:
            raise ConfigError(f"base.{key}", f"unknown configuration field; known: {', '.join(sorted(known))}")
        if key == "runs":
            raise ConfigError("base.runs", "a sweep runs one closed loop per grid point; grid over seed "
                                           "(e.g. seed = {range = [0, 100]}) for Monte Carlo runs")
        _check_type(f"base.{key}", key, v)
    grid_doc = doc.get("grid")
    if not isinstance(grid_doc, dict) or not grid_doc:
        raise ConfigError("grid", "empty grid: give at least one field with a list of values")
    _check_grid_size(grid_doc)
    grid: dict[str, list] = {}
    for key, spec in grid_doc.items():
        if key == VARIANT:
            grid[key] = _parse_variants(spec, known, set(grid_doc) - {VARIANT})
            continue
        name, _, sub = key.partition(".")
        if name not in known:
            raise ConfigError(f"grid.{key}", f"unknown configuration field; known: {', '.join(sorted(known))}")
        if name == "runs":
            raise ConfigError("grid.runs", "grid over seed for Monte Carlo runs")
        if sub and name == "plant" and not isinstance(base.get("plant"), dict):
            raise ConfigError(f"grid.{key}", "a grid over plant coefficients needs an inline [base.plant] table")
        if sub and name not in OPTION_TABLES + ("plant",):
            raise ConfigError(f"grid.{key}", f"only {', '.join(OPTION_TABLES)} and an inline plant have sub-fields")
        if name in OPTION_TABLES and not sub and isinstance(spec, dict):
            raise ConfigError(f"grid.{key}", "give a list of option tables, or grid over "
                                             f"\"{name}.KEY\"")
        values = _expand(key, spec)
        if not values:
            raise ConfigError(f"grid.{key}", "empty list: give at least one value")
        if not sub:
            for v in values:
                _check_type(f"grid.{key}", name, v)
        grid[key] = values
    opts = doc.get("sweep", {})
    if not isinstance(opts, dict):
        raise ConfigError("sweep", "must be a table")
    for key in opts:
        if key not in ("chunk_size", "batch_weights", "partial_sums", "step_values"):
            raise ConfigError(f"sweep.{key}",
                              "unknown option; known: chunk_size, batch_weights, partial_sums, step_values")
    chunk = opts.get("chunk_size", DEFAULT_CHUNK)
    if not (_is_int(chunk) and chunk >= 1):
        raise ConfigError("sweep.chunk_size", f"must be an integer >= 1, got {chunk!r}")
    batch_weights = opts.get("batch_weights", True)
    if not isinstance(batch_weights, bool):
        raise ConfigError("sweep.batch_weights", f"must be true or false, got {batch_weights!r}")
    partial = opts.get("partial_sums", [])
    if not (isinstance(partial, list) and all(_is_int(k) and k >= 1 for k in partial)
            and len(set(partial)) == len(partial)):
        raise ConfigError("sweep.partial_sums", f"must be a list of distinct integers >= 1 (steps), got {partial!r}")
    from dualopt.metrics import step_series

    step = opts.get("step_values", [])
    if not (isinstance(step, list) and all(isinstance(v, str) for v in step) and len(set(step)) == len(step)):
        raise ConfigError("sweep.step_values", f"must be a list of distinct series names, got {step!r}")
    for name in step:
        try:
            step_series(name)
        except ValueError as exc:
            raise ConfigError("sweep.step_values", str(exc)) from None
    sw = Sweep(base=dict(base), grid=grid, chunk_size=chunk, batch_weights=batch_weights,
               partial_sums=tuple(partial), step_values=tuple(step), source=source)
    sw.heatmap = _parse_heatmap(doc.get("heatmap"), sw)
    _validate_values(sw)
    sw.plan_groups = plan(sw)
    _check_groups(sw)
    return sw


def _parse_variants(spec, known: set, other_axes: set) -> list[dict]:
    """Validate ``grid.variant``: a list of tables, each a unique ``label`` and RunConfig fields."""
    if not isinstance(spec, list) or not spec or not all(isinstance(v, dict) for v in spec):
        raise ConfigError("grid.variant", "must be a non-empty list of tables ([[grid.variant]] with a label "
                                          "and RunConfig fields)")
    axes = {k.partition(".")[0] for k in other_axes}
    labels = set()
    for i, v in enumerate(spec):
        where = f"grid.variant[{i}]"
        label = v.get("label")
        if not isinstance(label, str) or not label:
            raise ConfigError(f"{where}.label", "every variant needs a label (string)")
        if label in labels:
            raise ConfigError(f"{where}.label", f"duplicate label {label!r}")
        labels.add(label)
        for key, val in v.items():
            if key == "label":
                continue
            if key not in known:
                raise ConfigError(f"{where}.{key}",
                                  f"unknown configuration field; known: {', '.join(sorted(known))}")
            if key in ("seed", "runs"):
                raise ConfigError(f"{where}.{key}", "not a variant field: grid over seed for Monte Carlo runs")
            if key in axes:
                raise ConfigError(f"{where}.{key}", "is also a grid axis: set it in one place only")
            _check_type(f"{where}.{key}", key, val)
    return spec


def _cell_of(key: str, v):
    """The table cell of grid value ``v`` of axis ``key`` (a variant's label, else :func:`_cell`)."""
    return v["label"] if key == VARIANT else _cell(v)


def _parse_heatmap(spec, sw: Sweep) -> dict | None:
    axes = [k for k in sw.grid if k != "seed" and len(sw.grid[k]) > 1]
    if spec is None:
        if len(axes) < 2:
            return None
        spec = {}
    if not isinstance(spec, dict):
        raise ConfigError("heatmap", "must be a table (metric, x, y, agg, log)")
    for key in spec:
        if key not in ("metric", "x", "y", "agg", "log"):
            raise ConfigError(f"heatmap.{key}", "unknown option; known: metric, x, y, agg, log")
    out = {"metric": spec.get("metric", "sum_sq_tracking_error"),
           "x": spec.get("x", axes[0] if axes else None), "y": spec.get("y", axes[1] if len(axes) > 1 else None),
           "agg": spec.get("agg", "mean"), "log": spec.get("log", "auto")}
    numeric = ("steps", "sum_sq_tracking_error", "final_param_error", "max_abs_u", "rms_u", "max_abs_y",
               "sum_sq_output", "events", "diverged")
    if out["metric"] not in numeric:
        raise ConfigError("heatmap.metric", f"unknown metric {out['metric']!r}; known: {', '.join(numeric)}")
    for ax in ("x", "y"):
        if out[ax] not in sw.grid:
            raise ConfigError(f"heatmap.{ax}", f"must be a grid field ({', '.join(sw.grid)}), got {out[ax]!r}")
    if out["x"] == out["y"]:
        raise ConfigError("heatmap.y", "must differ from heatmap.x")
    if out["agg"] not in AGGREGATES:
        raise ConfigError("heatmap.agg", f"must be one of {', '.join(AGGREGATES)}, got {out['agg']!r}")
    if out["log"] not in ("auto", True, False):
        raise ConfigError("heatmap.log", f"must be true, false or \"auto\", got {out['log']!r}")
    return out


def _row_config(base: dict, values: dict) -> dict:
    """The RunConfig dict of one row (grid values over the base; dotted keys into option tables)."""
    cfg = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.items()}
    variant = values.get(VARIANT)
    if variant is not None:  # its fields are disjoint from the other axes (checked in _parse_variants)
        cfg.update({k: (dict(v) if isinstance(v, dict) else v) for k, v in variant.items() if k != "label"})
    for key, v in values.items():
        if key == VARIANT:
            continue
        name, _, sub = key.partition(".")
        if sub:
            cfg[name] = dict(cfg.get(name, {}))
            cfg[name][sub] = v
        else:
            cfg[name] = dict(v) if isinstance(v, dict) else v
    return cfg


def _validate_values(sw: Sweep) -> None:
    """Build every distinct grid value on the base so that bad values fail before running.

    ``seed`` values are only type-checked; ``theta0``/``y_init``/``u_init``
    values are length-checked against every plant of the sweep.
    """
    from dualopt.simulate import RunConfig

    try:
        RunConfig.from_dict(dict(sw.base)).build()
    except ConfigError as exc:
        raise ConfigError(f"base.{exc.field}", exc.message) from None
    first = {k: v[0] for k, v in sw.grid.items()}
    plants = list(sw.grid.get("plant", [sw.base.get("plant", "eq3.37")]))
    plants += [v["plant"] for v in sw.grid.get(VARIANT, []) if "plant" in v]
    for key in sorted(sw.grid, key=lambda k: k != VARIANT):  # variants first: they set several fields
        values = sw.grid[key]
        if key == "seed":
            continue
        seen = set()
        for i, v in enumerate(values):
            tag = json.dumps(v, sort_keys=True, default=str)
            if tag in seen:
                continue
            seen.add(tag)
            if key in ("theta0", "y_init", "u_init") and len(seen) > 1:
                _check_length(key, v, plants)
                continue
            cfg = _row_config(sw.base, {**first, key: v})
            try:
                _check_run(cfg)
            except ConfigError as exc:
                if key == VARIANT:
                    raise ConfigError(f"grid.variant[{i}]", f"variant {v['label']!r}: {exc}") from None
                raise ConfigError(f"grid.{key}", f"value {v!r}: {exc}") from None


def _check_length(key: str, v, plants) -> None:
    from dualopt.plants import make_plant

    for name in plants:
        plant = make_plant(name)
        limit = plant.p if key == "theta0" else max(plant.n, plant.m) + 2
        if v is not None and (len(v) > limit or (key == "theta0" and len(v) != limit)):
            raise ConfigError(f"grid.{key}", f"value {v!r}: needs {'' if key == 'theta0' else 'at most '}"
                                             f"{limit} entries for plant {name!r}")


def _check_groups(sw: Sweep) -> None:
    """Simulate one step of the first run of every group (joint values, e.g. controller x estimator).

    Also checks the memory of the group's largest chunk (its steps x runs
    x recorded series), so that no chunk is refused once the sweep runs.
    """
    from dualopt.resources import check_loop_memory
    from dualopt.simulate import RunConfig

    for g in sw.plan_groups:
        values = sw.row(sw.row_index([d[0] for d in g["digits"]]))
        try:
            plant = _check_run(_row_config(sw.base, values))
        except ConfigError as exc:
            raise ConfigError(exc.field, f"{exc.message} (grid point {values})") from None
        steps = g["config"].get("steps", RunConfig.steps)
        check_loop_memory(steps, min(sw.chunk_size, g["n_runs"]), plant.p, RECORD)


def _check_run(cfg: dict):
    """Build the row's loop and simulate one step (catches shape and name errors); returns the plant."""
    from dualopt.simulate import RunConfig, simulate

    rc = RunConfig.from_dict(dict(cfg, steps=1, runs=1))
    plant, est, ctrl, kw = rc.build()
    simulate(plant, est, ctrl, **kw, record=())
    return plant


# ------------------------------------------------------------------ planning
def _weights_batchable(cfg: dict) -> bool:
    """Whether alpha/lam can be per-run arrays for this controller (constant schedule, accepts callables)."""
    from dualopt.simulate import RunConfig

    schedule = (cfg.get("controller_options") or {}).get("schedule", "constant")
    if schedule != "constant":
        return False
    probe = {w: PerRunWeight([1.0]) for w in WEIGHTS if cfg.get(w) is not None}
    if not probe:
        return True
    try:
        RunConfig.from_dict({**cfg, **probe, "steps": 1, "runs": 1}).build()
    except (ConfigError, TypeError, ValueError):
        return False
    return True


def plan(sw: Sweep) -> list[dict]:
    """Groups of rows sharing a loop, each cut into chunks (deterministic, executor-free), without walking the rows.

    Rows whose non-batchable axes (and, where the weights cannot be batched, ``alpha``/``lam``)
    hold equal values form a group. A group is a product: on each of those *key* axes the
    digits (positions) of one value, on every other axis all of its digits; so groups are
    built from the axes (their number, not the grid's runs, sets the cost), and a group's
    runs, in ascending order, are decoded from a position in that product when a chunk is
    built (:func:`chunk_runs`). Groups are ordered by their first run, chunks are
    ``chunk_size`` consecutive runs of a group: the same plan as grouping the rows one by one.

    Returns a list of ``{"config": group RunConfig dict, "weights": bool, "digits": [per
    axis: the digits of the group], "n_runs": int, "n_chunks": int, "first_chunk": int}``.
    """
    names = list(sw.grid)
    sizes = [len(sw.grid[n]) for n in names]

    def classes(i: int) -> list[list[int]]:  # the digits of each distinct value of axis i, by first digit
        out: dict[str, list[int]] = {}
        for d, v in enumerate(sw.grid[names[i]]):
            out.setdefault(json.dumps(v, sort_keys=True, default=str), []).append(d)
        return list(out.values())

    fixed = [i for i, n in enumerate(names) if n.partition(".")[0] not in BATCHABLE + WEIGHTS]
    weights = [i for i, n in enumerate(names) if n in WEIGHTS]
    groups: list[dict[str, Any]] = []
    for combo in itertools.product(*(classes(i) for i in fixed)):
        key = dict(zip(fixed, combo))
        values = {n: sw.grid[n][key[i][0] if i in key else 0] for i, n in enumerate(names)}
        ok = sw.batch_weights and _weights_batchable(_row_config(sw.base, values))
        for wcombo in itertools.product(*([] if ok else (classes(i) for i in weights))):
            digits = [{**key, **dict(zip(weights, wcombo))}.get(i, range(sizes[i])) for i in range(len(names))]
            first = sw.row_index([d[0] for d in digits])
            cfg = _row_config(sw.base, sw.row(first))
            batch = BATCHABLE + WEIGHTS if ok else BATCHABLE
            n = math.prod(len(d) for d in digits)
            groups.append({"config": {k: v for k, v in cfg.items() if k not in batch}, "weights": ok,
                           "digits": digits, "n_runs": n, "n_chunks": -(-n // sw.chunk_size), "first": first})
    groups.sort(key=lambda g: g["first"])
    cid = 0
    for g in groups:
        del g["first"]
        g["first_chunk"] = cid
        cid += g["n_chunks"]
    return groups


def _chunk_digits(sw: Sweep, g: dict, j: int) -> tuple[np.ndarray, list[np.ndarray]]:
    """The runs of chunk ``j`` of group ``g`` (ascending) and, per axis, each run's digit (position on the axis).

    Positions ``j*chunk_size ...`` of the group's product, decoded for the whole chunk at once.
    """
    k = np.arange(j * sw.chunk_size, min((j + 1) * sw.chunk_size, g["n_runs"]), dtype=np.int64)
    digits: list[np.ndarray] = []
    for d in reversed(g["digits"]):  # the last axis varies fastest
        k, r = np.divmod(k, len(d))
        digits.append(np.asarray(d, dtype=np.int64)[r])
    digits.reverse()
    runs = np.zeros(len(digits[0]) if digits else 0, dtype=np.int64)
    for name, d in zip(sw.grid, digits):  # the inverse of Sweep.row (Sweep.row_index), vectorised
        runs = runs * len(sw.grid[name]) + d
    return runs, digits


def chunk_runs(sw: Sweep, g: dict, j: int) -> list[int]:
    """The runs of chunk ``j`` of group ``g`` (ascending): positions ``j*chunk_size ...`` of the group's product."""
    return _chunk_digits(sw, g, j)[0].tolist()


def _task(sw: Sweep, g: dict, j: int, cid: int) -> dict:
    """The task of chunk ``j`` of group ``g`` (see :func:`tasks`), built per axis, not per row.

    A batchable field is the same for the whole group unless it is an axis (a variant sets it for the
    whole group): its value per run is the axis value at the run's digit, else the group's value.
    """
    runs, digits = _chunk_digits(sw, g, j)
    batch = BATCHABLE + (WEIGHTS if g["weights"] else ())
    names = list(sw.grid)
    first = _row_config(sw.base, sw.row(int(runs[0])))
    columns: dict[str, list] = {}
    for f in batch:
        if f in sw.grid:
            values = sw.grid[f]
            columns[f] = [values[d] for d in digits[names.index(f)].tolist()]
        else:
            columns[f] = [first.get(f)] * len(runs)
    run_list = runs.tolist()
    task_rows = [{"run": i, **{f: columns[f][r] for f in batch}} for r, i in enumerate(run_list)]
    grid = {}
    for name, d in zip(names, digits):  # the table cells of each axis, one per distinct digit of the chunk
        uniq, inverse = np.unique(d, return_inverse=True)
        cells = [_cell_of(name, sw.grid[name][u]) for u in uniq.tolist()]
        grid[name] = [cells[i] for i in inverse.tolist()]
    return {"chunk": cid, "config": g["config"], "weights": g["weights"], "rows": task_rows, "grid": grid,
            "partial_sums": list(sw.partial_sums), **({"step_values": list(sw.step_values)} if sw.step_values else {})}


def iter_tasks(sw: Sweep):
    """The tasks of :func:`tasks`, built one at a time (a large grid is never held as tasks)."""
    for g in sw.plan_groups:
        for j in range(g["n_chunks"]):
            yield _task(sw, g, j, g["first_chunk"] + j)


#: At most this many cost classes (:func:`cost_class`) are timed on a pilot before long sweeps; the groups of
#: the others get the mean per-step cost of those timed.
PILOT_CLASSES = 32


def _real_valued(v) -> bool:
    """A real number, or a list of numbers (a noise level, a weight, theta0): what sets values, not cost."""

    def number(x):
        return isinstance(x, (int, float)) and not isinstance(x, bool)
    return isinstance(v, float) or (isinstance(v, (list, tuple)) and len(v) > 0 and all(number(x) for x in v))


def cost_class(config: dict) -> str:
    """The part of a group's configuration taken to set its cost per step and run: every entry but ``steps``
    (the estimate scales by it) and the real-valued ones (:func:`_real_valued`: noise levels, weights,
    initial values), as a canonical text.

    Groups of one class differ only in such values and are timed once; a difference in the law, its options
    (a horizon N, a solver), the estimator, the plant or the reference gives a class of its own. So a sweep of
    8 laws x 3 noise levels is timed on 8 pilots, one per law, whatever the order of its groups.
    """
    return json.dumps({k: v for k, v in config.items() if k != "steps" and not _real_valued(v)}, sort_keys=True,
                      default=str)


def check_sweep_time(jobs: Sequence[tuple[Sweep, str | Path]], executor: str = "inprocess", workers: int | None = None,
                     file=None) -> float | None:
    """Estimate the time of the chunks still to run of the sweeps ``jobs`` (``(sweep, out)`` pairs), print it,
    refuse it past ``--max-time``: one estimate and one check for all of them (:func:`run_sweeps`).

    Measured (:func:`dualopt.resources.measure_loop_rate`) on the first chunk of the first group with work
    left of each cost class (:func:`cost_class`; at most :data:`PILOT_CLASSES` classes, in the order of the groups),
    through :func:`run_chunk` with fewer steps and runs; every group of a class gets its rate. A finished
    chunk (its manifest is in ``out``) costs nothing; ``processes`` and ``dask`` divide by the workers. Small
    work is not measured (:func:`dualopt.resources.pilot_wanted`). Returns the estimate in seconds, or None.
    """
    from dualopt.resources import LoopRate, check_time, measure_loop_rate, pilot_wanted
    from dualopt.simulate import RunConfig

    todo = []  # (sweep index, group index, steps, runs) of the chunks still to run
    for si, (sw, out) in enumerate(jobs):
        chunk_dir = Path(out) / "chunks"
        for gi, g in enumerate(sw.plan_groups):
            steps = int(g["config"].get("steps", RunConfig.steps))
            for j in range(g["n_chunks"]):
                if not _chunk_paths(chunk_dir, g["first_chunk"] + j)[1].exists():
                    todo.append((si, gi, steps, min(sw.chunk_size, g["n_runs"] - j * sw.chunk_size)))
    if not todo or not pilot_wanted(sum(s * r for _, _, s, r in todo)):
        return None
    group_class = {(si, gi): cost_class(jobs[si][0].plan_groups[gi]["config"])  # once per group, not per chunk
                   for si, gi in dict.fromkeys(t[:2] for t in todo)}
    first_of: dict[str, tuple[int, int]] = {}  # cost class -> its first group with a chunk to run
    for key, cls in group_class.items():
        first_of.setdefault(cls, key)
    rates: dict[str, LoopRate] = {}
    for cls, (si, gi) in list(first_of.items())[:PILOT_CLASSES]:
        sw, g = jobs[si][0], jobs[si][0].plan_groups[gi]
        task = _task(sw, g, 0, g["first_chunk"])

        def run(s, r, task=task):
            run_chunk(dict(task, config=dict(task["config"], steps=s), rows=task["rows"][:r]))

        rates[cls] = measure_loop_rate(run, len(task["rows"]))

    def chunk_seconds(cls: str, steps: int, runs: int) -> float:  # a class past PILOT_CLASSES: the mean
        if cls in rates:
            return rates[cls].seconds(steps, runs)
        return sum(rate.seconds(steps, runs) for rate in rates.values()) / len(rates)

    seconds = sum(chunk_seconds(group_class[si, gi], s, r) for si, gi, s, r in todo)
    n = 1 if executor == "inprocess" else max(1, min(workers or os.cpu_count() or 1, len(todo)))
    seconds /= n
    first = next(iter(rates.values()))
    how = (f"{len(rates)} of {len(first_of)} cost class(es) timed, e.g. {first.how}" + (f"; {n} workers" if n > 1 else ""))
    what = "the sweep" if len(jobs) == 1 else f"the {len(jobs)} sweeps"
    check_time(seconds, f"{what} ({len(todo):,} chunk(s) to run)", how, "the grid or the steps", file)
    return seconds


def tasks(sw: Sweep) -> list[dict]:
    """One picklable task per chunk: ``{"chunk", "config", "weights", "rows", "grid", "partial_sums"}`` (and ``step_values``).

    ``rows`` holds, for every run of the chunk, its index and its values of
    the batchable fields (resolved against the base); ``grid`` the table
    cells of each axis, one per row (the same order).
    """
    return list(iter_tasks(sw))


# ------------------------------------------------------------------ one chunk
def _stack_rows(values: list, default, field_name: str) -> np.ndarray | None:
    """Per-run rows of theta0 / y_init / u_init (None -> the default; zero padded)."""
    vals = [default if v is None else v for v in values]
    if all(v is None for v in vals):
        return None
    vals = [[] if v is None else list(np.atleast_1d(np.asarray(v, float))) for v in vals]
    width = max(len(v) for v in vals)
    out = np.zeros((len(vals), width))
    for r, v in enumerate(vals):
        out[r, : len(v)] = v
    return out


def run_chunk(task: dict) -> dict:
    """Simulate one chunk through the batched engine; its metrics, one column per metric (a value per run).

    Returns ``{"run": [...], "chunk": id, metric: (R,) values, ...}`` with the metrics of
    :data:`METRICS` (:func:`dualopt.metrics.batch_metrics`, computed for the whole chunk at
    once) and the partial sums the task asks for (``partial_sums``). A closed loop that raises
    marks every row of the chunk (``error``) rather
    than stopping the sweep: that error belongs to the configuration and
    would come back on every rerun. Failures of the machine instead
    (:data:`NOT_THE_RUNS_FAULT`: MemoryError, OSError, a memory refusal)
    propagate, so the chunk is not recorded as finished and a rerun retries
    it. Pure function of ``task`` (runs anywhere).
    """
    from dualopt.resources import max_memory

    with max_memory(task.get("max_memory")):
        return _run_chunk(task)


def metric_columns(partial_sums=(), step_values=(), steps: int = 0) -> tuple[str, ...]:
    """The metric columns of a sweep's table: :data:`METRICS`, the partial sums at each step asked for, then
    the per-step values of each series of ``step_values`` at steps 1..``steps``."""
    from dualopt.metrics import PARTIAL_SUMS, partial_name, step_name

    return (METRICS + tuple(partial_name(m, k) for k in partial_sums for m in PARTIAL_SUMS)
            + tuple(step_name(v, k) for v in step_values for k in range(1, int(steps) + 1)))


def _task_columns(task: dict) -> tuple[str, ...]:
    """:func:`metric_columns` of a task (its steps are its group's)."""
    from dualopt.simulate import RunConfig

    step = task.get("step_values", [])
    steps = int(task["config"].get("steps", RunConfig.steps)) if step else 0
    return metric_columns(task.get("partial_sums", []), step, steps)


def _run_chunk(task: dict) -> dict:
    from dualopt.metrics import batch_metrics, step_values
    from dualopt.simulate import RunConfig, simulate

    rows = task["rows"]
    R = len(rows)
    partial = task.get("partial_sums", [])
    out: dict[str, Any] = {"run": [r["run"] for r in rows], "chunk": task["chunk"]}
    try:
        cfg = dict(task["config"], runs=R)
        if task["weights"]:
            for w in WEIGHTS:
                vals = [r.get(w) for r in rows]
                if all(v is None for v in vals):
                    continue
                if any(v is None for v in vals):  # mixing default and explicit: the default is not known here
                    raise ValueError(f"{w}: set it in the base when the grid gives it for some runs only")
                cfg[w] = vals[0] if len(set(vals)) == 1 else PerRunWeight(vals)
        for f in ("theta0", "y_init", "u_init", "seed"):
            cfg.pop(f, None)
        rc = RunConfig.from_dict(cfg)
        plant, est, ctrl, kw = rc.build()
        kw["theta0"] = _stack_rows([r["theta0"] for r in rows], kw["theta0"], "theta0")
        kw["y_init"] = _stack_rows([r["y_init"] for r in rows], kw["y_init"], "y_init")
        kw["u_init"] = _stack_rows([r["u_init"] for r in rows], kw["u_init"], "u_init")
        kw["seed"] = [int(DEFAULT_SEED if r["seed"] is None else r["seed"]) for r in rows]
        res = simulate(plant, est, ctrl, **kw, record=RECORD)
    except NOT_THE_RUNS_FAULT:
        raise
    except Exception as exc:  # noqa: BLE001 - recorded in the rows, the sweep goes on
        out.update({m: np.full(R, np.nan) for m in _task_columns(task)})
        out.update({"events": np.zeros(R, dtype=np.int64), "event_kinds": [""] * R, "diverged": np.zeros(R, bool),
                    "error": [f"{type(exc).__name__}: {exc}"] * R})
        return out
    stop = np.asarray(res.stop_index, dtype=np.int64)
    out.update(batch_metrics(res.series, stop, partial))
    if task.get("step_values"):
        out.update(step_values(res.series, stop, task["step_values"], rc.steps))
    counts, kinds = np.zeros(R, dtype=np.int64), [""] * R
    by_run: dict[int, Counter] = {}
    for ev in res.events:  # a few events, not one per row
        by_run.setdefault(ev.run, Counter())[ev.kind] += 1
    for r, c in by_run.items():
        counts[r] = sum(c.values())
        kinds[r] = ";".join(f"{k}:{n}" for k, n in sorted(c.items()))
    out.update({"events": counts, "event_kinds": kinds, "diverged": stop < res.series["y"].shape[1],
                "error": [""] * R})
    return out


# ------------------------------------------------------------------ tables
def _cell(v):
    """Grid values as table cells: scalars as they are, lists/tables as JSON."""
    if isinstance(v, (list, dict)):
        return json.dumps(v)
    return v


def _chunk_frame(task: dict, cols: dict):
    """The chunk's table: ``run``, ``chunk``, the grid's axes (the task's cells), then the metric columns."""
    import pandas as pd

    R = len(cols["run"])
    frame: dict[str, Any] = {"run": np.asarray(cols["run"], dtype=np.int64), "chunk": np.full(R, cols["chunk"])}
    for name, cells in task["grid"].items():
        frame[name] = cells  # a list of cells: pandas infers the column's type from the values
    for m in _task_columns(task):
        frame[m] = cols[m]
    return pd.DataFrame(frame)


def _csv_text(df) -> str:
    """A table as the CSV text the sweep writes (NaN as ``nan``; floats round-trip exactly)."""
    return df.to_csv(index=False, na_rep="nan")


# ------------------------------------------------------------------ the final table, streamed
#: Rows per block when the final table is put in run order, read back for the heatmap, or written as a
#: Parquet row group: what bounds the memory of the final table, whatever the sweep's size.
TABLE_BLOCK = 65_536


class _Spool:
    """A file-like sink for :class:`csv.writer` that appends each row to ``file`` and records where it starts."""

    def __init__(self, file):
        self.file = file
        self.at = 0
        self.offsets = array("q")

    def write(self, line: str) -> None:
        data = line.encode("utf-8")
        self.file.write(data)
        self.offsets.append(self.at)
        self.at += len(data)


def _header(path: Path) -> list[str]:
    with open(path, encoding="utf-8", newline="") as fh:
        return next(csv.reader(fh), [])


def write_table(chunk_dir: str | Path, chunks, out: str | Path) -> dict:
    """Write the sweep's final table from its chunk files, in run order, without holding its rows in memory.

    The table is the chunks' rows (cells copied as the chunk files have them), their columns united in the
    order of first appearance (a cell a chunk does not have reads ``nan``), sorted by ``run``. It is built
    in two streamed passes: each chunk's rows go, in chunk order, to an unnamed spool file, with a small
    index (run and offset: 16 bytes per run, and 8 more to sort them) kept in memory; then the rows are copied from the spool
    to ``out/results.csv`` in run order, :data:`TABLE_BLOCK` rows at a time (one contiguous copy when the
    chunks already are in run order). Both the CSV and, when pyarrow is installed, ``out/results.parquet``
    (:func:`_write_parquet`) are atomic writes. Besides the index, at most one row or one block is in memory.

    Parameters
    ----------
    chunk_dir : path
        The sweep's ``chunks/`` folder.
    chunks : iterable of int
        The ids of the finished chunks to put in the table.
    out : path
        The sweep's folder.

    Returns
    -------
    dict
        ``runs`` (rows written), ``diverged`` and ``errors`` (rows marked so) and ``results`` (the CSV's path).
    """
    chunk_dir, out = Path(chunk_dir), Path(out)
    paths = [_chunk_paths(chunk_dir, c)[0] for c in chunks]
    columns: dict[str, None] = {"run": None}
    for p in paths:
        columns.update(dict.fromkeys(_header(p)))
    names = list(columns)
    runs = array("q")
    n_div = n_err = 0
    in_order = True  # the chunks' rows already in run order (one group, or groups one after the other)
    with tempfile.TemporaryFile(dir=out) as spool:  # unnamed: nothing is left behind if the process is killed
        sink = _Spool(spool)
        writer = csv.writer(sink, lineterminator="\n")
        for p in paths:
            with open(p, encoding="utf-8", newline="") as fh:
                reader = csv.reader(fh)
                head = next(reader, [])
                where = [head.index(n) if n in head else -1 for n in names]
                i_run, i_div, i_err = (head.index(n) if n in head else -1 for n in ("run", "diverged", "error"))
                for row in reader:
                    writer.writerow([row[i] if i >= 0 else "nan" for i in where])
                    run = int(row[i_run])
                    in_order = in_order and (not runs or run > runs[-1])
                    runs.append(run)
                    n_div += i_div >= 0 and row[i_div].lower() == "true"
                    n_err += i_err >= 0 and row[i_err] not in ("", "nan", "NaN")
        sink.offsets.append(sink.at)  # row i is spool[offsets[i]:offsets[i + 1]]
        spool.flush()
        head_line = io.StringIO()
        csv.writer(head_line, lineterminator="\n").writerow(names)
        with atomic_open(out / "results.csv", "wb") as dst:
            dst.write(head_line.getvalue().encode("utf-8"))
            spool.seek(0)
            if in_order:
                shutil.copyfileobj(spool, dst)
            else:
                off = np.frombuffer(sink.offsets, dtype=np.int64)
                order = np.argsort(np.frombuffer(runs, dtype=np.int64), kind="stable")
                for lo in range(0, len(order), TABLE_BLOCK):
                    idx = order[lo:lo + TABLE_BLOCK]
                    start, stop = off[idx], off[idx + 1]
                    cut = np.flatnonzero(start[1:] != stop[:-1]) + 1  # coalesce rows that follow each other
                    for i, j in zip(np.r_[0, cut], np.r_[cut, len(idx)] - 1):
                        spool.seek(int(start[i]))
                        dst.write(spool.read(int(stop[j] - start[i])))
    if importlib.util.find_spec("pyarrow") is not None:  # the same table, typed, for pandas/polars/duckdb users
        _write_parquet(out / "results.csv", out / "results.parquet")
    return {"runs": len(runs), "diverged": int(n_div), "errors": int(n_err), "results": out / "results.csv"}


def read_table(path: str | Path, columns=None, block: int | None = None, dtype=None):
    """Read a sweep's ``results.csv`` (floats exactly as written, ``nan`` as missing, empty text as text).

    Parameters
    ----------
    path : path
        The CSV file.
    columns : list of str, optional
        Only these columns.
    block : int, optional
        Read it in blocks of this many rows: an iterator of DataFrames (for tables too large to hold).
    dtype : dict, optional
        Column types, as :func:`pandas.read_csv` takes them.

    Returns
    -------
    pandas.DataFrame or iterator of DataFrame
    """
    import pandas as pd

    # Floats are written with repr (shortest round trip) and must be read back exactly:
    # pandas >= 3 parses precisely by default, older versions need "round_trip".
    extra: dict[str, Any] = {} if int(pd.__version__.split(".")[0]) >= 3 else {"float_precision": "round_trip"}
    if columns is not None:
        extra["usecols"] = list(columns)
    if block is not None:
        extra["chunksize"] = block
    if dtype is not None:
        extra["dtype"] = dtype
    return pd.read_csv(path, keep_default_na=False, na_values=["nan", "NaN"], **extra)


_read_csv = read_table  # the name the tests and chunk checks use


def _kind(dtype) -> str:
    """A column's type class for the Parquet schema: bool, int, float, or text (anything else)."""
    if not isinstance(dtype, np.dtype):  # pandas' own string and extension types
        return "O"
    return {"b": "b", "i": "i", "u": "i", "f": "f"}.get(dtype.kind, "O")


def _write_parquet(csv_path: Path, path: Path) -> None:
    """``results.csv`` as Parquet, streamed: one pass over the CSV finds each column's type (the types
    pandas gives each block, united: int with float is float, any other mix is text), the next writes
    it, one row group per :data:`TABLE_BLOCK` rows, through ``pyarrow.parquet.ParquetWriter``."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    kinds: dict[str, str] = {}
    for frame in read_table(csv_path, block=TABLE_BLOCK):
        for name in frame.columns:
            k, old = _kind(frame[name].dtype), kinds.get(name)
            kinds[name] = k if old in (None, k) else "f" if {k, old} == {"i", "f"} else "O"
    types = {"b": (bool, pa.bool_()), "i": ("int64", pa.int64()), "f": ("float64", pa.float64()),
             "O": (object, pa.string())}
    schema = pa.schema([(name, types[k][1]) for name, k in kinds.items()])
    dtypes = {name: types[k][0] for name, k in kinds.items()}
    with temp_path(path) as tmp, pq.ParquetWriter(tmp, schema) as writer:
        for frame in read_table(csv_path, block=TABLE_BLOCK, dtype=dtypes):
            writer.write_table(pa.Table.from_pandas(frame, schema=schema, preserve_index=False))


# ------------------------------------------------------------------ executors
def _watch_parent() -> None:
    """Worker start-up: the worker ends when the sweep process that started it ends (no orphans).

    On Linux the kernel kills the worker when its parent dies
    (``prctl(PR_SET_PDEATHSIG, SIGKILL)``); everywhere a daemon thread also
    watches the parent id and exits when the worker is re-parented.
    """
    parent = os.getppid()
    if sys.platform.startswith("linux"):
        try:
            import ctypes
            import signal

            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # 1 = PR_SET_PDEATHSIG
        except (OSError, AttributeError):  # pragma: no cover - no prctl: the thread below still watches
            pass
    if os.getppid() != parent:  # pragma: no cover - the parent died before prctl took effect
        os._exit(1)

    def watch():
        while True:
            time.sleep(0.5)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="dualopt-parent-watch", daemon=True).start()


def _run_inprocess(todo):
    for t in todo:
        try:
            yield t, run_chunk(t)
        except Exception as exc:  # noqa: BLE001 - a lost chunk (not recorded), retried on rerun
            yield t, exc


def _run_windowed(todo, submit, wait_any, window: int):
    """Keep at most ``window`` chunks in flight; yield ``(task, rows or exception)`` as they complete.

    ``submit(task)`` returns a future; ``wait_any(futures)`` returns the done
    ones. A submit that fails (a broken pool) loses that chunk and every
    later one: they are yielded as failed, and a rerun retries them.
    """
    pending: dict = {}
    todo = iter(todo)
    broken = None
    while True:
        while broken is None and len(pending) < window:
            t = next(todo, None)
            if t is None:
                break
            try:
                pending[submit(t)] = t
            except Exception as exc:  # noqa: BLE001 - the executor is gone
                broken = exc
                yield t, exc
        if not pending:
            break
        for f in wait_any(list(pending)):
            t = pending.pop(f)
            try:
                yield t, f.result()
            except Exception as exc:  # noqa: BLE001 - a lost chunk, retried on rerun
                yield t, exc
    if broken is not None:
        for t in todo:
            yield t, broken


@contextlib.contextmanager
def _executor(executor: str, scheduler: str | None, workers: int | None):
    """The chunk runner of ``executor``, started before any work (a dask scheduler is connected here, so a
    refusal comes before a pilot, a folder or a progress bar): yields ``run(todo)``, which yields
    ``(task, rows or exception)`` as chunks complete (``todo``: an iterable of tasks, consumed lazily)."""
    if executor == "inprocess":
        yield _run_inprocess
        return
    n = workers or os.cpu_count() or 1
    window = IN_FLIGHT_PER_WORKER * n
    if executor == "processes":
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

        with ProcessPoolExecutor(max_workers=n, initializer=_watch_parent) as ex:
            yield lambda todo: _run_windowed(todo, lambda t: ex.submit(run_chunk, t),
                                             lambda fs: wait(fs, return_when=FIRST_COMPLETED).done, window)
        return
    if executor == "dask":
        try:
            from dask.distributed import Client, LocalCluster
            from dask.distributed import wait as dask_wait
        except ImportError:  # pragma: no cover - extra not installed
            raise ConfigError("--executor", "dask needs dask[distributed] (pip install dualopt[sweep])") from None
        cluster = None
        if scheduler:
            try:
                client = Client(scheduler, timeout=10)
            except (OSError, TimeoutError, ValueError) as exc:
                raise ConfigError("--scheduler", f"cannot connect to {scheduler!r}: {exc}") from None
        else:
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, dashboard_address=None)
            client = Client(cluster)
        try:
            yield lambda todo: _run_windowed(todo, lambda t: client.submit(run_chunk, t, pure=False),
                                             lambda fs: dask_wait(fs, return_when="FIRST_COMPLETED").done, window)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
        return
    raise ConfigError("--executor", f"unknown executor {executor!r}; known: {', '.join(EXECUTORS)}")


# ------------------------------------------------------------------ the folder: lock and chunk manifests
@contextlib.contextmanager
def exclusive_folder(out: Path):
    """Own ``out`` while the block runs, through an OS lock on ``out/.lock``.

    The lock (``flock``) is the kernel's: it is released when this process
    ends however it ends (SIGKILL included), so a stale lock never blocks a
    rerun. The file keeps the owner's pid for the refusal message. Where
    ``fcntl`` does not exist (Windows) the folder is not locked.

    Raises
    ------
    ConfigError
        Naming ``--out``, when another sweep holds the folder.
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    fd = os.open(out / LOCK_NAME, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            owner = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            raise ConfigError("--out", f"{out} is in use by another sweep (pid {owner}); wait for it to end "
                                       "or give another folder") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        yield
    finally:
        os.close(fd)


def _chunk_paths(chunk_dir: Path, cid: int) -> tuple[Path, Path]:
    """The chunk's table and its manifest (written second: a chunk is finished when its manifest is there)."""
    return chunk_dir / f"chunk-{cid:06d}.csv", chunk_dir / f"chunk-{cid:06d}.json"


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _write_chunk(chunk_dir: Path, task: dict, cols: dict, fingerprint: str) -> None:
    """Write a finished chunk (its columns, :func:`run_chunk`): its table, then the manifest that vouches for it."""
    csv_path, manifest = _chunk_paths(chunk_dir, task["chunk"])
    text = _csv_text(_chunk_frame(task, cols))
    write_text(csv_path, text, tidy=False)  # no folder scan per chunk: the sweep tidies chunks/ under its lock
    write_json(manifest, {"chunk": task["chunk"], "sweep": fingerprint, "runs": [r["run"] for r in task["rows"]],
                          "sha256": _sha256(text.encode("utf-8"))}, tidy=False)


def _chunk_state(chunk_dir: Path, task: dict, fingerprint: str) -> str | None:
    """``"done"``, ``None`` (never finished) or why the chunk on disk cannot be trusted."""
    csv_path, manifest = _chunk_paths(chunk_dir, task["chunk"])
    if not manifest.exists():
        return None
    try:
        doc = json.loads(manifest.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return "its manifest is not readable JSON"
    if not isinstance(doc, dict) or doc.get("sweep") != fingerprint or doc.get("chunk") != task["chunk"]:
        return "its manifest belongs to another sweep or chunk"
    if doc.get("runs") != [r["run"] for r in task["rows"]]:
        return "its manifest lists other runs"
    try:
        data = csv_path.read_bytes()
    except OSError:
        return "its table is missing"
    if _sha256(data) != doc.get("sha256"):
        return "its table does not match the manifest's checksum"
    return "done"


def _versions() -> dict:
    import importlib.metadata as md

    out = {"python": sys.version.split()[0]}
    for pkg in ("dualopt", "numpy", "scipy", "pandas", "dask"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            pass
    return out


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep TOML file (:func:`parse_sweep`)."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError("sweep", f"no such file: {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError("sweep", f"{path}: cannot read it: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError("sweep", f"{path}: not valid TOML: {exc}") from None
    return parse_sweep(doc, source=str(path))


@dataclass(frozen=True)
class SweepSummary:
    """What a sweep did, without its table (:func:`run_sweep` with ``load_table=False``).

    Attributes
    ----------
    runs, diverged, errors : int
        Rows in ``results.csv``, and those marked diverged / with an error.
    failed : list of (int, str)
        ``(chunk, error)`` of chunks lost to the executor or the machine (rerun to retry them).
    damaged : list of (int, str)
        ``(chunk, why)`` of finished chunks that failed verification and were recomputed.
    seconds : float
        Wall time of the sweep.
    results : Path
        The table, ``results.csv`` (:func:`read_table` reads it, whole or in blocks).
    """

    runs: int
    diverged: int
    errors: int
    failed: list
    damaged: list
    seconds: float
    results: Path

    def table(self):
        """The table as a pandas DataFrame (all of it in memory)."""
        return read_table(self.results)


@overload
def run_sweep(sweep: Sweep | str | Path | dict, out: str | Path, *, executor: str = ...,
              scheduler: str | None = ..., workers: int | None = ..., progress: bool = ...,
              heatmap: bool = ..., load_table: Literal[True] = ..., estimate_time: bool = ...) -> Any: ...
@overload
def run_sweep(sweep: Sweep | str | Path | dict, out: str | Path, *, executor: str = ...,
              scheduler: str | None = ..., workers: int | None = ..., progress: bool = ...,
              heatmap: bool = ..., load_table: Literal[False], estimate_time: bool = ...) -> SweepSummary: ...
def run_sweep(sweep: Sweep | str | Path | dict, out: str | Path, *, executor: str = "inprocess",
              scheduler: str | None = None, workers: int | None = None, progress: bool = True,
              heatmap: bool = True, load_table: bool = True, estimate_time: bool = True):
    """Run a sweep into ``out`` (resumable) and return its table (or, with ``load_table=False``, a summary).

    Parameters
    ----------
    sweep : Sweep, path to a TOML file, or the parsed document (dict)
    out : directory
        Gets ``chunks/``, ``results.csv``, ``sweep.json`` and ``heatmap.png``.
    executor : {"inprocess", "processes", "dask"}
    scheduler : str, optional
        ``tcp://HOST:PORT`` of a running dask scheduler (executor ``dask``);
        without it a local cluster of ``workers`` processes is started.
    workers : int, optional
        Processes for ``processes`` / the local dask cluster (default: cores).
    progress : bool
        Show a tqdm progress bar (runs done) on stderr.
    heatmap : bool
        Draw ``heatmap.png`` when the sweep has two axes for it.
    load_table : bool
        Return the table, read back from ``results.csv`` into memory (its
        size is checked against ``--max-memory`` before the sweep starts).
        With False the table is only written (streamed, never whole in
        memory: :func:`write_table`) and a :class:`SweepSummary` is returned;
        ``dualopt sweep`` works so.
    estimate_time : bool
        Measure the chunks' time on a pilot before they run (:func:`check_sweep_time`: printed when
        long, refused over ``--max-time``). False skips that pilot unless a time limit is set (then
        it runs as with True): for a caller that knows its work and runs many sweeps, to which the
        pilot adds serial simulation time before each.

    Returns
    -------
    pandas.DataFrame or SweepSummary
        One row per run, sorted by ``run``. Its attribute ``attrs["failed"]``
        lists ``(chunk, error)`` of chunks lost to the executor or the machine
        (not recorded: rerun to retry them), ``attrs["damaged"]`` the
        ``(chunk, why)`` of finished chunks that failed verification against
        their manifest and were recomputed, ``attrs["seconds"]`` the wall time.

    Raises
    ------
    ConfigError
        Bad options or sweep file; ``--out`` held by another running sweep
        or holding a different sweep's results; ``--max-memory`` when the
        grid or a chunk would not fit; ``--max-time`` when the measured
        estimate of the chunks still to run is over it
        (:func:`check_sweep_time`).
    """
    return run_sweeps([(sweep, out)], executor=executor, scheduler=scheduler, workers=workers, progress=progress,
                      heatmap=heatmap, load_table=load_table, estimate_time=estimate_time)[0]


def run_sweeps(jobs: Sequence[tuple[Sweep | str | Path | dict, str | Path]], *, executor: str = "inprocess",
               scheduler: str | None = None, workers: int | None = None, progress: bool = True,
               heatmap: bool = True, load_table: bool = True, estimate_time: bool = True) -> list:
    """Run several sweeps, each into its own folder, on one executor: :func:`run_sweep` for each ``(sweep, out)``.

    The options are :func:`run_sweep`'s, for every sweep. The executor (its worker processes, a dask
    cluster) is started once for all of them, and the chunks of every sweep go through it as one stream, in
    the order of ``jobs``: the workers go on with the next sweep's chunks while a sweep's last ones still
    run. (With one executor per sweep, a worker waits idle at the end of each sweep, and each start costs the
    workers' imports and compiled-code loading again.) A sweep's table and heatmap are written as soon as its
    last chunk is in, while the workers run the later sweeps' chunks. Every check comes before any work:
    each sweep's file and folder (two sweeps cannot share one), the memory of every table held at once
    (``load_table``), and one time estimate of all the chunks to run, printed and checked against
    ``--max-time`` as one. Every folder is locked (:func:`exclusive_folder`) until the last sweep is done.

    Returns
    -------
    list
        One result per job, in order: its table, or with ``load_table=False`` its :class:`SweepSummary`
        (as :func:`run_sweep` returns them).
    """
    from tqdm import tqdm

    from dualopt.extras import require

    require("pandas", "sweep", "dualopt sweep")
    if executor not in EXECUTORS:
        raise ConfigError("--executor", f"unknown executor {executor!r}; known: {', '.join(EXECUTORS)}")
    if scheduler and executor != "dask":
        raise ConfigError("--scheduler", "only with --executor dask")
    if workers is not None and (not _is_int(workers) or workers < 1):
        raise ConfigError("--workers", f"must be an integer >= 1, got {workers!r}")
    runs = []
    for sweep, out in jobs:
        check_output(out, "--out", folder=True)
        if isinstance(sweep, dict):
            sweep = parse_sweep(sweep)
        elif isinstance(sweep, (str, os.PathLike)):
            sweep = load_sweep(sweep)
        elif not isinstance(sweep, Sweep):
            raise ConfigError("sweep", f"give a Sweep, a TOML file or its parsed table, got {type(sweep).__name__}")
        runs.append(_SweepRun(sweep, Path(out)))
    if len({r.out.resolve() for r in runs}) < len(runs):
        raise ConfigError("--out", "two of the sweeps were given the same folder; give each its own")
    if load_table:
        from dualopt.resources import SWEEP_BYTES_PER_RUN, TABLE_BYTES_PER_RUN, check_memory

        per_run = SWEEP_BYTES_PER_RUN + TABLE_BYTES_PER_RUN
        n_runs = sum(r.sweep.n_runs for r in runs)
        what = "the sweep with its table" if len(runs) == 1 else f"the {len(runs)} sweeps with their tables"
        check_memory(n_runs * per_run, f"{what} in memory ({n_runs:,} runs x {per_run} B)",
                     "the grid, or call run_sweep with load_table=False (the table is then only written, "
                     "streamed; dualopt sweep works so)")
    with _executor(executor, scheduler, workers) as run_chunks:  # a bad --scheduler is refused before any work
        from dualopt.resources import time_limit

        if estimate_time or time_limit()[0] is not None:  # a --max-time limit is always checked
            check_sweep_time([(r.sweep, r.out) for r in runs], executor, workers)  # before anything is written
        with contextlib.ExitStack() as held:
            for r in runs:
                r.out.mkdir(parents=True, exist_ok=True)
                held.enter_context(exclusive_folder(r.out))
            for r in runs:
                r.prepare()
            with tqdm(total=sum(r.sweep.n_runs for r in runs), unit="run", desc="sweep", disable=not progress,
                      file=sys.stderr, smoothing=0.1) as bar:

                def todo():  # every sweep's plan in turn, counted in flight as its chunks leave
                    for i, r in enumerate(runs):
                        for task in r.todo(bar):
                            r.in_flight += 1
                            yield dict(task, sweep_index=i)
                        r.planned = True
                        r.finish_if_done(heatmap)  # (nothing of it may have been left to run)

                for task, rows in run_chunks(todo()):
                    r = runs[task.pop("sweep_index")]
                    r.record(task, rows)
                    bar.update(len(task["rows"]))
                    r.finish_if_done(heatmap)
            results = []
            for r in runs:
                if not load_table:
                    results.append(SweepSummary(**r.summary))
                    continue
                table = read_table(r.summary["results"])
                table.attrs.update(failed=r.failed, damaged=r.damaged, seconds=r.summary["seconds"])
                results.append(table)
    return results


class _SweepRun:
    """One sweep of :func:`run_sweeps` in its folder ``out`` (which the caller has locked): the folder's
    manifest, the chunks still to run, their results, the final table."""

    def __init__(self, sweep: Sweep, out: Path):
        self.sweep, self.out = sweep, out
        self.chunk_dir = out / "chunks"
        self.failed: list = []
        self.damaged: list = []
        self.finished: list = []
        self.in_flight = 0  # chunks handed to the executor and not yet back
        self.planned = False  # every chunk of the plan has been handed out or found finished
        self.summary: dict = {}

    def prepare(self) -> None:
        """Check the folder's sweep, remove what a killed predecessor left, write the manifest."""
        from dualopt.resources import memory_limit

        manifest = self.out / "sweep.json"
        self.fp = self.sweep.fingerprint()
        if manifest.exists():
            try:
                old = json.loads(manifest.read_text(encoding="utf-8")).get("fingerprint")
            except (OSError, UnicodeDecodeError, json.JSONDecodeError, AttributeError):
                old = None
            if old != self.fp:
                raise ConfigError("--out", f"{self.out} holds the results of a different sweep; use another folder")
        self.chunk_dir.mkdir(exist_ok=True)
        for tmp in stale_temporaries(self.out) + stale_temporaries(self.chunk_dir):  # left by a killed predecessor
            tmp.unlink()
        write_json(manifest, {"fingerprint": self.fp, "source": self.sweep.source, **self.sweep.to_dict(),
                              "n_runs": self.sweep.n_runs, "versions": _versions()}, indent=1, default=str)
        self.limit = memory_limit()[0]
        self.t0 = time.perf_counter()

    def todo(self, bar):
        """The plan, streamed: finished chunks are verified and skipped (counted on ``bar``), the rest yielded."""
        for task in iter_tasks(self.sweep):
            state = _chunk_state(self.chunk_dir, task, self.fp)
            if state == "done":
                self.finished.append(task["chunk"])
                bar.update(len(task["rows"]))
                continue
            if state is not None:
                self.damaged.append((task["chunk"], state))
            yield dict(task, max_memory=self.limit)

    def record(self, task: dict, rows) -> None:
        """A chunk back from the executor: its rows written, or the exception that lost it recorded."""
        self.in_flight -= 1
        if isinstance(rows, BaseException):
            self.failed.append((task["chunk"], f"{type(rows).__name__}: {rows}"))
        else:
            _write_chunk(self.chunk_dir, task, rows, self.fp)
            self.finished.append(task["chunk"])

    def finish_if_done(self, heatmap: bool) -> None:
        """:meth:`finish` once every chunk of the plan has been handed out and is back."""
        if self.planned and self.in_flight == 0:
            self.finish(heatmap)

    def finish(self, heatmap: bool) -> None:
        """Every chunk is in: write the table (and the heatmap); :attr:`summary` gets the SweepSummary fields."""
        summary = write_table(self.chunk_dir, sorted(self.finished), self.out)
        summary.update(failed=self.failed, damaged=self.damaged, seconds=time.perf_counter() - self.t0)
        if heatmap and self.sweep.heatmap is not None and summary["runs"]:
            plot_heatmap(read_table(self.out / "results.csv", columns=_heatmap_columns(self.sweep)), self.sweep,
                         self.out / "heatmap.png")
        self.summary = summary


# ------------------------------------------------------------------ heatmap
def _axis_values(sweep: Sweep, name: str) -> list:
    seen, out = set(), []
    for v in sweep.grid[name]:
        c = _cell_of(name, v)
        if c not in seen:
            seen.add(c)
            out.append(c)
    return out


def _heatmap_columns(sweep: Sweep) -> list[str]:
    """The table columns the heatmap reads."""
    hm = cast(dict, sweep.heatmap)
    return list(dict.fromkeys([hm["x"], hm["y"], hm["metric"], "diverged", "error"]))


def heatmap_matrix(table, sweep: Sweep):
    """The heatmap's values: ``(matrix (ny, nx), x values, y values, diverged fraction (ny, nx))``.

    Each cell aggregates (``heatmap.agg``) the metric over the runs at that
    (x, y), every other axis and seed pooled; diverged runs are left out of
    the aggregate and counted in the diverged fraction. ``table`` is the
    results table, or an iterable of its blocks (:func:`read_table` with
    ``block``): only the metric's good values are kept, 8 bytes per run.
    """
    return _heatmap(table, sweep)[:4]


def _heatmap(table, sweep: Sweep):
    """:func:`heatmap_matrix`, and the number of rows it read."""
    hm = cast(dict, sweep.heatmap)  # called only for a sweep that has one
    xs, ys = _axis_values(sweep, hm["x"]), _axis_values(sweep, hm["y"])
    nx = len(xs)
    xi = {v: i for i, v in enumerate(xs)}
    yi = {v: i for i, v in enumerate(ys)}
    count, bad = np.zeros(len(ys) * nx), np.zeros(len(ys) * nx)
    good: dict[int, list] = {}
    n = 0
    for frame in [table] if hasattr(table, "columns") else table:
        n += len(frame)
        xcell = np.array([xi.get(_cast_like(x, xs), -1) for x in frame[hm["x"]].tolist()], dtype=np.int64)
        ycell = np.array([yi.get(_cast_like(y, ys), -1) for y in frame[hm["y"]].tolist()], dtype=np.int64)
        metric = frame[hm["metric"]].to_numpy(dtype=float)
        div = frame["diverged"].astype(str).str.lower().eq("true").to_numpy()
        err = frame["error"].fillna("").astype(str).ne("").to_numpy()
        known = (xcell >= 0) & (ycell >= 0)
        key = (ycell * nx + xcell)[known]
        worse = (div | err)[known]
        np.add.at(count, key, 1)
        np.add.at(bad, key, worse)
        ok = ~worse & np.isfinite(metric[known])
        k_ok, v_ok = key[ok], metric[known][ok]
        for cell in np.unique(k_ok):
            good.setdefault(int(cell), []).append(v_ok[k_ok == cell])
    agg: Any = {"mean": np.mean, "median": np.median, "max": np.max, "min": np.min}[hm["agg"]]
    M = np.full(len(ys) * nx, np.nan)
    for cell, parts in good.items():
        M[cell] = agg(np.concatenate(parts))
    D = np.divide(bad, count, out=np.zeros_like(bad), where=count > 0)
    return M.reshape(len(ys), nx), xs, ys, D.reshape(len(ys), nx), n


def _cast_like(v, values):
    """A table cell read back from CSV, matched to the grid's value (numbers vs strings)."""
    if v in values:
        return v
    for w in values:
        try:
            if isinstance(w, (int, float)) and not isinstance(w, bool) and float(v) == float(w):
                return w
        except (TypeError, ValueError):
            pass
        if str(w) == str(v):
            return w
    return v


def plot_heatmap(table, sweep: Sweep, path: str | Path):
    """Draw the heatmap PNG of ``sweep.heatmap`` from the results table."""
    from matplotlib.colors import LogNorm

    from dualopt.plotting import _pyplot

    plt = _pyplot()
    hm = cast(dict, sweep.heatmap)  # called only for a sweep that has one
    M, xs, ys, D, n = _heatmap(table, sweep)
    finite = M[np.isfinite(M)]
    log = hm["log"]
    if log == "auto":
        log = bool(finite.size and finite.min() > 0 and finite.max() / finite.min() > 100)
    fig, ax = plt.subplots(figsize=(1.2 + 0.9 * max(len(xs), 3), 1.2 + 0.7 * max(len(ys), 3)))
    norm = LogNorm(vmin=finite.min(), vmax=finite.max()) if log and finite.size else None
    im = ax.imshow(np.ma.masked_invalid(M), origin="lower", aspect="auto", cmap="viridis", norm=norm)
    fig.colorbar(im, ax=ax, label=f"{hm['agg']} {hm['metric']}")
    ax.set_xticks(range(len(xs)), [_fmt(v) for v in xs], rotation=45, ha="right")
    ax.set_yticks(range(len(ys)), [_fmt(v) for v in ys])
    ax.set_xlabel(hm["x"])
    ax.set_ylabel(hm["y"])
    for r in range(len(ys)):
        for c in range(len(xs)):
            if D[r, c] > 0:
                ax.text(c, r, f"div {100 * D[r, c]:.0f}%", ha="center", va="center", color="red", fontsize=7)
    base = sweep.base
    ax.set_title(f"{base.get('controller', 'str')} on {base.get('plant', 'eq3.37')} "
                 f"({n} runs)", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


# ------------------------------------------------------------------ CLI
def cmd_sweep(args) -> int:
    """``dualopt sweep FILE [FILE ...] --out DIR``: run (or resume) sweeps, print a summary line of each.

    One file goes to ``DIR`` itself; several go to ``DIR/<file stem>`` each, on one executor
    (:func:`run_sweeps`)."""
    files = list(args.file)
    outs = [Path(args.out)] if len(files) == 1 else [Path(args.out) / Path(f).stem for f in files]
    done = run_sweeps(list(zip(files, outs)), executor=args.executor, scheduler=args.scheduler,
                      workers=args.workers, progress=not args.no_progress, load_table=False)
    summaries = [{**({"file": f} if len(files) > 1 else {}), "runs": d.runs, "diverged": d.diverged,
                  "errors": d.errors, "lost_chunks": len(d.failed), "damaged_chunks": len(d.damaged),
                  "seconds": round(d.seconds, 3), "results": str(out / "results.csv")}
                 for f, out, d in zip(files, outs, done)]
    print(json_text(summaries[0] if len(files) == 1 else summaries))
    for f, d in zip(files, done):
        where = f" of {f}" if len(files) > 1 else ""
        for cid, why in d.damaged:
            print(f"dualopt: chunk {cid}{where} on disk was damaged ({why}); it was recomputed", file=sys.stderr)
        for cid, msg in d.failed:
            print(f"dualopt: chunk {cid}{where} lost ({msg}); rerun the same command to retry it", file=sys.stderr)
    return 1 if any(d.failed for d in done) else 0


def register_cli(subparsers) -> None:
    """Add ``dualopt sweep`` to the CLI."""
    p = subparsers.add_parser("sweep", help="run a parameter grid (TOML) through the batched engine",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("file", nargs="+", help="sweep file (TOML: [base], [grid], [sweep], [heatmap]); several run on "
                                           "one executor, each into OUT/<file stem>")
    p.add_argument("--out", required=True, help="output directory (resumable)")
    p.add_argument("--executor", choices=EXECUTORS, default="inprocess")
    p.add_argument("--scheduler", default=None, help="dask scheduler address tcp://HOST:PORT (executor dask)")
    p.add_argument("--workers", type=int, default=None, help="worker processes (processes / local dask cluster)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    from dualopt.cli import add_engine_option

    add_engine_option(p)
    p.set_defaults(func=cmd_sweep)


__all__ = [
    "PerRunWeight",
    "Sweep",
    "SweepSummary",
    "exclusive_folder",
    "heatmap_matrix",
    "iter_tasks",
    "load_sweep",
    "parse_sweep",
    "plan",
    "plot_heatmap",
    "read_table",
    "register_cli",
    "run_chunk",
    "run_sweep",
    "run_sweeps",
    "tasks",
    "write_table",
]
