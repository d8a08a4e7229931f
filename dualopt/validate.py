"""Small validators for configuration values (each raises a ConfigError naming the field)."""

from __future__ import annotations

from pathlib import Path
from typing import Literal, overload

import numpy as np

from dualopt.errors import ConfigError


@overload
def positive_number(value, field: str, allow_none: Literal[False] = False, allow_zero: bool = False) -> float: ...
@overload
def positive_number(value, field: str, allow_none: bool, allow_zero: bool = False) -> float | None: ...
def positive_number(value, field: str, allow_none: bool = False, allow_zero: bool = False) -> float | None:
    """``value`` as a finite float > 0 (>= 0 with ``allow_zero``; None passes with ``allow_none``)."""
    if value is None and allow_none:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(field, f"must be a number, got {value!r}") from None
    if not np.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise ConfigError(field, f"must be a finite {'non-negative' if allow_zero else 'positive'} number, got {value!r}")
    return v


def read_text_file(path, field: str) -> str:
    """The text of a configuration file, read as UTF-8 (TOML's and JSON's encoding, whatever the locale).

    Raises
    ------
    ConfigError
        Naming ``field``: no such file, or one that cannot be read (a folder, no permission, not UTF-8).
    """
    try:
        return Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(field, f"no such file: {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(field, f"{path}: cannot read it: {exc}") from None


def finite_number(value, field: str) -> float:
    """``value`` as a finite float."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ConfigError(field, f"must be a number, got {value!r}") from None
    if not np.isfinite(x):
        raise ConfigError(field, f"must be finite, got {x}")
    return x


def b1_sign_value(value) -> float | None:
    """``b1_sign`` (the sign of b1 known by assumption A3): +1.0, -1.0 or None."""
    if value is None:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError("b1_sign", f"must be +1, -1 or None, got {value!r}") from None
    if v not in (1.0, -1.0):
        raise ConfigError("b1_sign", f"must be +1, -1 or None, got {value!r}")
    return v


def count(value, field: str, minimum: int = 1) -> int:
    """``value`` as an integer >= ``minimum``: ints, or floats that are whole numbers (``2.7`` is refused)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(field, f"must be an integer >= {minimum}, got {value!r}")
    if isinstance(value, (float, np.floating)) and not (np.isfinite(value) and float(value).is_integer()):
        raise ConfigError(field, f"must be a whole number >= {minimum}, got {value!r}")
    if value < minimum:
        raise ConfigError(field, f"must be >= {minimum}, got {value!r}")
    return int(value)


def float_array(value, field: str) -> np.ndarray:
    """``value`` as a float array of finite numbers (text, tables or ragged rows are refused)."""
    if isinstance(value, (str, bytes, dict)):
        raise ConfigError(field, f"must be numbers, got {value!r}")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(field, f"must be numbers (rows of equal length), got {value!r}") from None
    if not np.all(np.isfinite(arr)):
        raise ConfigError(field, f"must be finite, got {value!r}")
    return arr


def _option_table(value, field: str) -> None:
    if not isinstance(value, dict):
        raise ConfigError(field, f"must be a table of KEY = VALUE options, got {value!r}")
    for key in value:
        if not isinstance(key, str):
            raise ConfigError(field, f"option names are strings, got {key!r}")


def _weight(value, field: str) -> None:
    """alpha / lam: a number, a schedule name, or a callable (the controllers check the value itself)."""
    if value is None or isinstance(value, str) or callable(value):
        return
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(field, f"must be a number, a schedule name or a callable, got {value!r}")
    if not np.isfinite(value):
        raise ConfigError(field, f"must be finite, got {value!r}")


def check_run_config(rc) -> None:
    """Type and range checks of every field of a :class:`dualopt.simulate.RunConfig` (in place: counts become int).

    The parts (plant, estimator, controller, reference) check their own
    options when built; this catches what would otherwise surface as a
    TypeError/ValueError/OverflowError deep inside, or be silently coerced.
    """
    for name in ("estimator", "controller", "engine"):  # the plant may also be a spec, a file or a system
        if name == "engine" and rc.engine is None:  # the default engine (dualopt.simulate.default_engine)
            continue
        if not isinstance(getattr(rc, name), str):
            raise ConfigError(name, f"must be a name (string), got {getattr(rc, name)!r}")
    rc.steps = count(rc.steps, "steps")
    rc.runs = count(rc.runs, "runs")
    for name in ("controller_options", "estimator_options", "plant_options"):
        _option_table(getattr(rc, name), name)
    for name in ("alpha", "lam"):
        _weight(getattr(rc, name), name)
        given = rc.controller_options.get(name)
        if getattr(rc, name) is not None and given is not None and given != getattr(rc, name):
            raise ConfigError(name, f"{name} = {getattr(rc, name)!r} and controller_options.{name} = {given!r} "
                                    "disagree; give it once")
    for name in ("theta0", "y_init", "u_init"):
        if getattr(rc, name) is not None:
            float_array(getattr(rc, name), name)
    if rc.P0 is not None:
        float_array(rc.P0, "P0")
    positive_number(rc.noise_std, "noise_std", allow_zero=True)
    positive_number(rc.diverge_limit, "diverge_limit")
    seed = rc.seed
    if seed is not None:
        seeds = seed if isinstance(seed, (list, tuple, np.ndarray)) else [seed]
        for s in seeds:
            if isinstance(s, (bool, np.bool_)) or not isinstance(s, (int, np.integer)) or s < 0:
                raise ConfigError("seed", f"must be a non-negative integer (or a list of them), got {seed!r}")
