"""Memory and time estimates checked before work starts, and the limits they are checked against.

Every command that allocates in proportion to what the user asked for (the
closed loop: steps x runs x recorded series; the lemma cross-check: random
problems per law; a sweep: its grid's runs) estimates its memory first and
refuses, with one line stating the estimate and how to lift the limit,
when the estimate is over the limit. Nothing is allocated or written
before the check.

The limit is, in order: the value set by :func:`max_memory` (the CLI's
``--max-memory SIZE``), the environment variable ``DUALOPT_MAX_MEMORY``, or
:data:`DEFAULT_FRACTION` of the machine's physical memory. Sizes are bytes
or a number with a unit (``512M``, ``4G``, ``1.5GiB``) or a percentage of
physical memory (``80%``).

The estimates are upper-bound-minded counts of the arrays and JSON text the
code builds (their constants are measured with tracemalloc, see
``tests/test_reliability.py``), not exact: they are meant to turn "killed by
the OS after minutes" into "refused at once", not to police a few percent.

Time
----
How long a closed loop takes depends on the law, the engine, the machine
and its load (0.4 ms per step for ``str`` and 1.2 ms for ``dual-projection``
were measured on one loaded machine), so no table of constants could be
trusted: time is *measured* on a short pilot of the same configuration
(:func:`measure_loop_rate`, a warm-up call that also compiles the compiled
engine, then the median of :data:`PILOT_REPEATS` calls of :data:`PILOT_STEPS`
steps at 1 run and at up to :data:`PILOT_RUNS` runs, so the estimate follows
the batched engine's cost ``steps x (a + b x runs)``), and only for work of at least
:data:`PILOT_MIN_WORK` step-runs, so small runs pay nothing. An estimate of
:data:`NOTICE_SECONDS` or more is printed on stderr before the work starts
(``dualopt simulate``, ``dualopt sweep``); past ``--max-time DURATION`` (or
``DUALOPT_MAX_TIME``; no limit by default: a long run someone asked for is
not refused unasked) the work is refused with one line giving the estimate,
how it was measured and the value that lifts the limit. An estimate is a
guide, not a promise: runs that stop early (diverged) take less, a machine
that gets busier takes more.
"""

from __future__ import annotations

import contextlib
import contextvars
import math
import os
import re
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

from dualopt.errors import ConfigError

#: Fraction of physical memory allowed by default.
DEFAULT_FRACTION = 0.5
ENV = "DUALOPT_MAX_MEMORY"
OPTION = "--max-memory"
#: Controller info series a run records besides y, y_ref, u, e, eta, theta_hat (alpha, lam, u_c, ...);
#: an upper bound over the registered laws.
INFO_SERIES = 6
#: Bytes per recorded value when a run is also written as JSON (Python lists of floats + the text).
JSON_BYTES_PER_VALUE = 80
#: Bytes per random problem of the lemma cross-check (arrays of one law's problems and their solve:
#: about 1 KiB measured with tracemalloc at 2e4 and 8e4 samples; doubled for headroom).
LEMMA_BYTES_PER_SAMPLE = 2048
#: Bytes per grid point of a sweep (the streamed plan, the chunks' rows, the streamed table): 184 B per run at
#: the margin, 0.3 to 0.6 KiB in all, measured with tracemalloc on 4e3 and 1.6e4-run sweeps after a warm-up
#: sweep (``run_sweep(load_table=False)``, chunk_size 1024; the fixed ~2 MB is one chunk's simulation);
#: about 2.8x headroom on top. (Before the table was streamed it was 0.6 KiB at the margin and this 2 KiB.)
SWEEP_BYTES_PER_RUN = 512
#: Bytes per run of a sweep's table when it is also loaded into memory (``run_sweep(load_table=True)``; on top
#: of SWEEP_BYTES_PER_RUN): about 0.15 KiB per row of 16 columns by ``memory_usage(deep=True)``, with room
#: for the CSV reader's transients and wide grid cells. ``dualopt sweep`` streams the table and never loads it.
TABLE_BYTES_PER_RUN = 1024

#: Time: options, environment variable, and when a pilot is run / an estimate printed.
TIME_OPTION = "--max-time"
TIME_ENV = "DUALOPT_MAX_TIME"
#: Step-runs (steps x runs) from which the work's time is measured on a pilot before it starts.
PILOT_MIN_WORK = 200_000
#: Steps and (at most) runs of the pilot's measured calls.
PILOT_STEPS = 50
PILOT_RUNS = 32
#: Calls per pilot size (their median is used).
PILOT_REPEATS = 3
#: A pilot call of this many seconds or more is not repeated (preemption of a few ms hardly moves it; the
#: repeats were most of the pilot of a sweep with long steps, a horizon N = 10 chunk: 3 x 1.5 s), and only
#: such a call's size is timed again for the rate of the later steps (:func:`measure_loop_rate`).
PILOT_LONG_CALL = 0.25
#: Estimates from this many seconds on are printed before the work starts.
NOTICE_SECONDS = 10.0


class ResourceError(ConfigError):
    """Work refused before it starts: its memory (``--max-memory``) or time (``--max-time``) estimate is over the
    limit."""


_LIMIT: contextvars.ContextVar = contextvars.ContextVar("dualopt_max_memory", default=None)
_TIME_LIMIT: contextvars.ContextVar = contextvars.ContextVar("dualopt_max_time", default=None)
_UNITS = {"": 1, "b": 1, "k": 1e3, "kb": 1e3, "m": 1e6, "mb": 1e6, "g": 1e9, "gb": 1e9, "t": 1e12, "tb": 1e12,
          "kib": 2 ** 10, "mib": 2 ** 20, "gib": 2 ** 30, "tib": 2 ** 40}


def physical_memory() -> int | None:
    """Bytes of physical memory (None where the OS does not say)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, OSError, ValueError):  # pragma: no cover - non-POSIX
        return None


def parse_size(text, field: str = OPTION) -> int:
    """Bytes from ``4G``, ``512MiB``, ``1e9`` or ``80%`` (of physical memory)."""
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        value, unit = float(text), ""
    else:
        m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([A-Za-z]*|%)\s*", str(text))
        if not m:
            raise ConfigError(field, f"expected a size such as 4G, 512M, 2GiB or 80%, got {text!r}")
        value, unit = float(m.group(1)), m.group(2).lower()
    if unit == "%":
        total = physical_memory()
        if total is None:  # pragma: no cover
            raise ConfigError(field, "a percentage needs the physical memory size, which this OS does not give")
        nbytes = value / 100 * total
    elif unit in _UNITS:
        nbytes = value * _UNITS[unit]
    else:
        raise ConfigError(field, f"unknown unit {unit!r} in {text!r}; use K, M, G, T (or KiB, MiB, GiB) or %")
    if not math.isfinite(nbytes) or nbytes <= 0:
        raise ConfigError(field, f"must be a positive size, got {text!r}")
    return int(nbytes)


def memory_limit() -> tuple[int, str]:
    """The limit in bytes, and where it comes from (for the message)."""
    set_value = _LIMIT.get()
    if set_value is not None:
        return set_value, OPTION
    env = os.environ.get(ENV)
    if env:
        return parse_size(env, ENV), ENV
    total = physical_memory()
    if total is None:  # pragma: no cover
        return 2 ** 62, "no limit known"
    return int(DEFAULT_FRACTION * total), f"the default, {DEFAULT_FRACTION:.0%} of physical memory"


@contextlib.contextmanager
def max_memory(size):
    """Set the limit (bytes or a size text, None = the default) for the code inside the ``with`` block."""
    token = _LIMIT.set(None if size is None else parse_size(size))
    try:
        yield
    finally:
        _LIMIT.reset(token)


def format_bytes(n: float) -> str:
    """``1.5 GiB`` style."""
    for unit, scale in (("TiB", 2 ** 40), ("GiB", 2 ** 30), ("MiB", 2 ** 20), ("KiB", 2 ** 10)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{int(n)} B"


def check_memory(estimate: float, what: str, reduce: str) -> None:
    """Refuse ``what`` when ``estimate`` (bytes) is over the limit.

    Parameters
    ----------
    estimate : float
        Bytes the work would need.
    what : str
        The work and how the estimate was counted, e.g. ``"the closed loop
        (1e9 steps x 1 run x 15 series x 8 B)"``.
    reduce : str
        What to make smaller instead, e.g. ``"steps or runs"``.

    Raises
    ------
    ConfigError
        Naming ``--max-memory``, with the estimate, the limit and its source.
    """
    limit, source = memory_limit()
    if estimate > limit:
        need = 2 ** math.ceil(math.log2(max(estimate, 1)))
        raise ResourceError(OPTION, f"{what} needs about {format_bytes(estimate)}, over the limit of "
                                  f"{format_bytes(limit)} ({source}); lift it with {OPTION} "
                                  f"{format_bytes(need).replace(' ', '')} ({ENV} for the API) or reduce {reduce}")


_DURATION_UNITS = {"": 1, "s": 1, "sec": 1, "m": 60, "min": 60, "h": 3600, "d": 86400}


def parse_duration(text, field: str = TIME_OPTION) -> float:
    """Seconds from ``90``, ``90s``, ``15m``, ``1.5h`` or ``2d``."""
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        value, unit = float(text), ""
    else:
        m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([A-Za-z]*)\s*", str(text))
        if not m:
            raise ConfigError(field, f"expected a duration such as 90s, 15m or 2h, got {text!r}")
        value, unit = float(m.group(1)), m.group(2).lower()
    if unit not in _DURATION_UNITS:
        raise ConfigError(field, f"unknown unit {unit!r} in {text!r}; use s, m, h or d")
    seconds = value * _DURATION_UNITS[unit]
    if not math.isfinite(seconds) or seconds <= 0:
        raise ConfigError(field, f"must be a positive duration, got {text!r}")
    return seconds


def time_limit() -> tuple[float | None, str]:
    """The time limit in seconds (None: none), and where it comes from."""
    set_value = _TIME_LIMIT.get()
    if set_value is not None:
        return set_value, TIME_OPTION
    env = os.environ.get(TIME_ENV)
    if env:
        return parse_duration(env, TIME_ENV), TIME_ENV
    return None, "no limit"


@contextlib.contextmanager
def max_time(duration):
    """Set the time limit (seconds or a duration text, None = the default) inside the ``with`` block."""
    token = _TIME_LIMIT.set(None if duration is None else parse_duration(duration))
    try:
        yield
    finally:
        _TIME_LIMIT.reset(token)


def format_seconds(s: float) -> str:
    """``42 s``, ``3.5 min``, ``2.1 h``, ``3.2 days``."""
    if s < 90:
        return f"{s:.2g} s" if s < 10 else f"{s:.0f} s"
    if s < 5400:
        return f"{s / 60:.2g} min"
    if s < 2 * 86400:
        return f"{s / 3600:.2g} h"
    return f"{s / 86400:.3g} days"


@dataclass(frozen=True)
class LoopRate:
    """Measured cost of the batched closed loop.

    ``seconds = front + front_run x runs`` for the first ``front_steps`` steps, then ``per_step + per_step_run x
    runs`` for every later one (``front_steps = 0``: ``steps x (per_step + per_step_run x runs)``). The first
    steps of a loop can cost far more than the later ones (least squares from a large P(0): the horizon Newton
    solver needs more iterations; 34 ms against 3.9 ms per step for the 32 runs of a dual-horizon N = 10 pilot),
    so a pilot's mean per-step cost is not the rate of a long run.
    """

    per_step: float
    per_step_run: float
    how: str  # how it was measured, for the messages
    front_steps: int = 0
    front: float = 0.0
    front_run: float = 0.0

    def seconds(self, steps: int, runs: int) -> float:
        """Estimated seconds of ``steps`` steps of ``runs`` runs batched together."""
        front = self.front + self.front_run * runs
        if steps < self.front_steps:  # inside the front (so front_steps > 0: no division by zero)
            return front * steps / self.front_steps
        return front + (steps - self.front_steps) * (self.per_step + self.per_step_run * runs)


def measure_loop_rate(run: Callable[[int, int], object], runs: int) -> LoopRate:
    """Time ``run(steps, runs)`` (the work itself, shortened) on a pilot: a warm-up call (it also compiles
    the compiled engine), then :data:`PILOT_STEPS` steps at 1 run and at ``min(runs, PILOT_RUNS)`` runs (each
    the median of :data:`PILOT_REPEATS` calls, or one call of :data:`PILOT_LONG_CALL` seconds or more).

    Those steps are the :class:`LoopRate`'s front. Where a call of them took :data:`PILOT_LONG_CALL` or more,
    the same size runs again for twice the steps, and the difference is the rate of every later step (a dear
    start, e.g. least squares from a large P(0), is not taken for the rate of a long run). A shorter call's
    difference would be mostly the machine's noise (a 20 ms call preempted once), so there the later steps
    cost the front's mean, as much as a dear start can matter where the whole front is that cheap.
    """
    run(2, 1)
    r2 = max(1, min(int(runs), PILOT_RUNS))
    s1, s2 = PILOT_STEPS, 2 * PILOT_STEPS

    def timed(s: int, r: int) -> float:  # the median of PILOT_REPEATS calls: one call is easily preempted
        times = []
        for _ in range(PILOT_REPEATS):
            t0 = time.perf_counter()
            run(s, r)
            times.append(time.perf_counter() - t0)
            if times[-1] >= PILOT_LONG_CALL:
                break
        return sorted(times)[len(times) // 2]

    def later(front: float, r: int) -> float:  # seconds of steps s1 + 1 .. s2 at r runs
        if front < PILOT_LONG_CALL:
            return front * (s2 - s1) / s1
        return max(timed(s2, r) - front, 0.0)

    def fit(t1: float, t2: float) -> tuple[float, float]:  # (per call, per call and run) from 1 and r2 runs
        b = max(t2 - t1, 0.0) / (r2 - 1) if r2 > 1 else 0.0
        return max(t1 - b, 0.0), b

    t1 = timed(s1, 1)
    t2 = timed(s1, r2) if r2 > 1 else t1
    u1 = later(t1, 1)
    u2 = later(t2, r2) if r2 > 1 else u1
    fa, fb = fit(t1, t2)
    a, b = fit(u1, u2)
    how = (f"pilot of {s1} steps at 1 and {r2} run(s): {t1:.3g} s and {t2:.3g} s; the next {s2 - s1}: "
           f"{u1:.3g} s and {u2:.3g} s")
    return LoopRate(a / (s2 - s1), b / (s2 - s1), how, s1, fa, fb)


def check_time(estimate: float, what: str, how: str, reduce: str, file=None) -> None:
    """Print an estimate of :data:`NOTICE_SECONDS` or more on ``file`` (stderr), and refuse one over the limit.

    Raises
    ------
    ResourceError
        Naming ``--max-time``, with the estimate, how it was measured, the limit and the value that lifts it.
    """
    limit, source = time_limit()
    if limit is not None and estimate > limit:
        need = 2 ** math.ceil(math.log2(max(1.5 * estimate, 1)))  # headroom: an estimate is not a promise
        need = f"{need}s" if need < 120 else f"{math.ceil(need / 60)}m" if need < 7200 else f"{math.ceil(need / 3600)}h"
        raise ResourceError(TIME_OPTION, f"{what} is estimated to take about {format_seconds(estimate)} ({how}), "
                                         f"over the limit of {format_seconds(limit)} ({source}); lift it with "
                                         f"{TIME_OPTION} {need} ({TIME_ENV} for the API) or reduce {reduce}")
    if estimate >= NOTICE_SECONDS:
        print(f"dualopt: {what} is estimated to take about {format_seconds(estimate)} ({how}; "
              f"{TIME_OPTION} refuses longer work)", file=file or sys.stderr, flush=True)


def pilot_wanted(work: float) -> bool:
    """Whether work of ``work`` step-runs is measured before it starts (large, or a time limit is set)."""
    return work >= PILOT_MIN_WORK or time_limit()[0] is not None


def check_loop_time(rc, file=None) -> LoopRate | None:
    """Measure, print and check the time of the closed loop of ``rc`` (a RunConfig) before it runs.

    Nothing is measured for small work (:func:`pilot_wanted`), nor for work its memory estimate refuses (that
    refusal comes first, at once). A pilot that raises gives no estimate (the run itself then reports the
    error). Returns the measured rate, or None.
    """
    from dualopt.simulate import RunConfig, run_config

    steps, runs = int(rc.steps), int(rc.runs)
    if not pilot_wanted(steps * runs):
        return None
    check_loop_memory(steps, runs, rc.build()[0].p)
    base = rc.to_dict()

    def per_run(key, value, r):  # per-run values (a list of seeds, rows of theta0) cut to the pilot's runs
        if not isinstance(value, (list, tuple)) or len(value) != runs or runs < 2:
            return value
        if key == "seed" or all(isinstance(v, (list, tuple)) for v in value):
            return list(value[:r])
        return value

    def run(s, r):
        cfg = {k: per_run(k, v, r) for k, v in base.items()}
        run_config(RunConfig.from_dict({**cfg, "steps": s, "runs": r}))

    try:
        rate = measure_loop_rate(run, runs)
    except ConfigError:
        raise
    except Exception:  # noqa: BLE001 - the run itself will report what is wrong
        return None
    check_time(rate.seconds(steps, runs), f"the closed loop ({steps:,} steps x {runs:,} run(s))", rate.how,
               "--steps or runs", file)
    return rate


def loop_values(steps: int, runs: int, p: int, record=None) -> int:
    """Values the closed loop records: steps x runs x (series), series counted from ``record``."""
    scalar = ("y", "y_ref", "u", "e", "eta")
    if record is None:
        series = len(scalar) + INFO_SERIES + p
    else:
        names = set(record)
        series = (sum(s in names for s in scalar) + len(names - set(scalar) - {"k", "theta_hat", "theta_true"})
                  + (p if "theta_hat" in names else 0))
    return int(steps) * (int(runs) * series + p)  # + theta_true, shared by the runs


def check_loop_memory(steps: int, runs: int, p: int, record=None, json_out: bool = False) -> None:
    """Refuse a closed loop whose recorded series (and JSON, with ``json_out``) would not fit."""
    values = loop_values(steps, runs, p, record)
    per_value = 8 + (JSON_BYTES_PER_VALUE if json_out else 0)
    check_memory(values * per_value, f"the closed loop ({steps:,} steps x {runs:,} run(s), {values:.3g} recorded "
                                     f"values x {per_value} B{' with the JSON result' if json_out else ''})",
                 "--steps or runs")


__all__ = [
    "DEFAULT_FRACTION",
    "ENV",
    "LoopRate",
    "ResourceError",
    "TIME_ENV",
    "TIME_OPTION",
    "check_loop_memory",
    "check_loop_time",
    "check_memory",
    "check_time",
    "format_bytes",
    "format_seconds",
    "loop_values",
    "max_memory",
    "max_time",
    "measure_loop_rate",
    "memory_limit",
    "parse_duration",
    "parse_size",
    "physical_memory",
    "pilot_wanted",
    "time_limit",
]
