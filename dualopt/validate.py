"""Small validators for configuration values (each raises a ConfigError naming the field)."""

from __future__ import annotations

import numpy as np

from dualopt.errors import ConfigError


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
