"""Memory estimates checked before work starts, and the limit they are checked against.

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
"""

from __future__ import annotations

import contextlib
import contextvars
import math
import os
import re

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
#: Bytes per grid point of a sweep (plan, task rows, table row and CSV text: about 0.6 KiB per run at the
#: margin, 0.8 to 1.5 KiB in all, measured with tracemalloc on 4e3 and 1.6e4-run sweeps; headroom on top).
SWEEP_BYTES_PER_RUN = 2048

class ResourceError(ConfigError):
    """Work refused before it starts because its memory estimate is over the limit (names ``--max-memory``)."""


_LIMIT: contextvars.ContextVar = contextvars.ContextVar("dualopt_max_memory", default=None)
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
    "ResourceError",
    "check_loop_memory",
    "check_memory",
    "format_bytes",
    "loop_values",
    "max_memory",
    "memory_limit",
    "parse_size",
    "physical_memory",
]
