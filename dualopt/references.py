"""Reference trajectories y*(k).

Every reference is a callable ``k -> y*(k)`` accepting an integer array of
time indices and returning a float array of the same shape.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from dualopt.errors import ConfigError

Reference = Callable[[np.ndarray], np.ndarray]


def square_wave(period: int = 50, amplitude: float = 1.0) -> Reference:
    """(3.40): :math:`y^*(k) = (-1)^{\\mathrm{Int}(k/50)}` (amplitude times)."""
    period = _positive_int(period, "reference.period")

    def ref(k):
        k = np.asarray(k)
        return amplitude * np.where((k // period) % 2 == 0, 1.0, -1.0)  # (3.40)

    ref.description = f"square wave (3.40), period {period}, amplitude {amplitude}"
    return ref


def unit_pulse(period: int = 50) -> Reference:
    """Chapter 6 reference, "a unit squared pulse for each 50 steps".

    Read here (an assumption the text leaves open) as y*(k) = 1 while
    Int(k/50) is even and 0 while it is odd: pulses of height 1 lasting 50
    steps, one every 100 steps.
    """
    period = _positive_int(period, "reference.period")

    def ref(k):
        k = np.asarray(k)
        return np.where((k // period) % 2 == 0, 1.0, 0.0)

    ref.description = f"unit pulse train, {period} on / {period} off (section 6.4, assumed reading)"
    return ref


def constant(value: float = 1.0) -> Reference:
    """y*(k) = value."""
    value = float(value)
    if not np.isfinite(value):
        raise ConfigError("reference.value", "must be finite")

    def ref(k):
        return np.full(np.shape(k), value)

    ref.description = f"constant {value}"
    return ref


def zero() -> Reference:
    """y*(k) = 0 (regulation, as in (3.4) and (3.7))."""
    r = constant(0.0)
    r.description = "zero (regulation)"
    return r


def from_array(values) -> Reference:
    """y*(k) = values[k-1] for k = 1..len(values) (k = 0 and beyond the end: edge value)."""
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1 or arr.size == 0:
        raise ConfigError("reference", "an array reference must be a non-empty 1-D list")
    if not np.all(np.isfinite(arr)):
        raise ConfigError("reference", "array reference must be finite")

    def ref(k):
        idx = np.clip(np.asarray(k) - 1, 0, arr.size - 1)
        return arr[idx]

    ref.description = f"user array of length {arr.size}"
    return ref


def from_callable(fn: Callable) -> Reference:
    """Wrap a user callable ``k -> y*(k)`` (scalar or vectorised)."""

    def ref(k):
        k = np.asarray(k)
        try:
            out = np.asarray(fn(k), dtype=float)
            if out.shape != k.shape:
                out = np.broadcast_to(out, k.shape)
        except Exception:
            out = np.array([float(fn(int(kk))) for kk in k.ravel()]).reshape(k.shape)
        return out

    ref.description = getattr(fn, "__name__", "user callable")
    return ref


REFERENCES = {
    "square-wave": square_wave,
    "pulse": unit_pulse,
    "constant": constant,
    "zero": zero,
}


def make_reference(spec) -> Reference:
    """Build a reference from a name (``"square-wave"``, ``"pulse"``,
    ``"zero"``, ``"constant:2.5"``), a dict ``{"name": ..., **options}``, a
    list of numbers, or a callable."""
    if callable(spec):
        return from_callable(spec)
    if isinstance(spec, (list, tuple, np.ndarray)):
        return from_array(spec)
    if isinstance(spec, dict):
        opts = dict(spec)
        name = opts.pop("name", None)
        if name not in REFERENCES:
            raise ConfigError("reference.name", f"unknown reference {name!r}; known: {', '.join(REFERENCES)}")
        try:
            return REFERENCES[name](**opts)
        except TypeError as exc:
            raise ConfigError("reference", str(exc)) from None
    if isinstance(spec, str):
        name, _, arg = spec.partition(":")
        if name not in REFERENCES:
            raise ConfigError("reference", f"unknown reference {spec!r}; known: {', '.join(REFERENCES)}")
        if arg:
            try:
                return REFERENCES[name](float(arg)) if name == "constant" else REFERENCES[name](int(arg))
            except ValueError:
                raise ConfigError("reference", f"bad argument {arg!r} in {spec!r}") from None
        return REFERENCES[name]()
    raise ConfigError("reference", f"cannot make a reference from {spec!r}")


def _positive_int(v, field_name):
    try:
        iv = int(v)
    except (TypeError, ValueError):
        raise ConfigError(field_name, f"must be a positive integer, got {v!r}") from None
    if iv < 1 or iv != v:
        raise ConfigError(field_name, f"must be a positive integer, got {v!r}")
    return iv
