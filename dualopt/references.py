"""Reference trajectories y*(k).

Every reference is a callable ``k -> y*(k)`` accepting an integer array of
time indices and returning a float array of the same shape.
:func:`make_reference` builds one from any of the accepted forms:

- a name with optional arguments: ``"square-wave"``, ``"constant:2.5"``,
  ``"square-wave:period=100,amplitude=2"``, ``"sine:period=40"``;
- a table ``{name = "sine", period = 40}`` (TOML/JSON) or ``{values = [...]}``;
- a list of numbers (y*(1), y*(2), ...);
- a callable ``k -> y*(k)``;
- the path of a ``.toml`` / ``.json`` file holding such a table (or a
  ``[reference]`` table), or of a ``.csv`` / ``.txt`` file of numbers.
"""

from __future__ import annotations

import inspect
import json
import tomllib
from pathlib import Path
from typing import Any, Callable

import numpy as np

from dualopt.errors import ConfigError
from dualopt.validate import finite_number as _finite
from dualopt.validate import read_text_file

Reference = Callable[[np.ndarray], np.ndarray]


def square_wave(period: int = 50, amplitude: float = 1.0) -> Reference:
    """(3.40): :math:`y^*(k) = (-1)^{\\mathrm{Int}(k/50)}` (amplitude times)."""
    period = _positive_int(period, "reference.period")
    amplitude = _finite(amplitude, "reference.amplitude")

    def ref(k: np.ndarray) -> np.ndarray:
        k = np.asarray(k)
        return amplitude * np.where((k // period) % 2 == 0, 1.0, -1.0)  # (3.40)

    return _described(ref, f"square wave (3.40), period {period}, amplitude {amplitude}")


def unit_pulse(period: int = 50) -> Reference:
    """Chapter 6 reference, "a unit squared pulse for each 50 steps".

    Read here (an assumption the text leaves open) as y*(k) = 1 while
    Int(k/50) is even and 0 while it is odd: pulses of height 1 lasting 50
    steps, one every 100 steps.
    """
    period = _positive_int(period, "reference.period")

    def ref(k: np.ndarray) -> np.ndarray:
        k = np.asarray(k)
        return np.where((k // period) % 2 == 0, 1.0, 0.0)

    return _described(ref, f"unit pulse train, {period} on / {period} off (section 6.4, assumed reading)")


def constant(value: float = 1.0) -> Reference:
    """y*(k) = value."""
    value = _finite(value, "reference.value")

    def ref(k: np.ndarray) -> np.ndarray:
        return np.full(np.shape(k), value)

    return _described(ref, f"constant {value}")


def sine(period: int = 50, amplitude: float = 1.0, phase: float = 0.0) -> Reference:
    """y*(k) = amplitude * sin(2 pi k / period + phase)."""
    period = _positive_int(period, "reference.period")
    amplitude = _finite(amplitude, "reference.amplitude")
    phase = _finite(phase, "reference.phase")

    def ref(k: np.ndarray) -> np.ndarray:
        return amplitude * np.sin(2.0 * np.pi * np.asarray(k) / period + phase)

    return _described(ref, f"sine, period {period}, amplitude {amplitude}, phase {phase}")


def step(value: float = 1.0, from_k: int = 1) -> Reference:
    """y*(k) = value for k >= from_k, 0 before."""
    value = _finite(value, "reference.value")
    try:
        from_k = int(from_k)
    except (TypeError, ValueError):
        raise ConfigError("reference.from_k", f"must be an integer, got {from_k!r}") from None

    def ref(k: np.ndarray) -> np.ndarray:
        return np.where(np.asarray(k) >= from_k, value, 0.0)

    return _described(ref, f"step to {value} at k = {from_k}")


def zero() -> Reference:
    """y*(k) = 0 (regulation, as in (3.4) and (3.7))."""
    return _described(constant(0.0), "zero (regulation)")


def from_array(values: Any) -> Reference:
    """y*(k) = values[k-1] for k = 1..len(values) (k = 0 and beyond the end: edge value)."""
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1 or arr.size == 0:
        raise ConfigError("reference", "an array reference must be a non-empty 1-D list")
    if not np.all(np.isfinite(arr)):
        raise ConfigError("reference", "array reference must be finite")

    def ref(k: np.ndarray) -> np.ndarray:
        idx = np.clip(np.asarray(k) - 1, 0, arr.size - 1)
        return arr[idx]

    return _described(ref, f"user array of length {arr.size}")


def from_callable(fn: Callable) -> Reference:
    """Wrap a user callable ``k -> y*(k)`` (scalar or vectorised)."""

    def ref(k: np.ndarray) -> np.ndarray:
        k = np.asarray(k)
        try:
            out = np.asarray(fn(k), dtype=float)
            if out.shape != k.shape:
                out = np.broadcast_to(out, k.shape)
        except Exception:
            out = np.array([float(fn(int(kk))) for kk in k.ravel()]).reshape(k.shape)
        return out

    return _described(ref, getattr(fn, "__name__", "user callable"))


REFERENCES: dict[str, Callable[..., Reference]] = {
    "square-wave": square_wave,
    "pulse": unit_pulse,
    "constant": constant,
    "zero": zero,
    "sine": sine,
    "step": step,
}

#: File suffixes a reference spec string may name.
REFERENCE_FILES = (".toml", ".json", ".csv", ".txt")


def reference_options(name: str) -> dict[str, Any]:
    """The options of the named reference and their defaults (``dualopt list references``)."""
    return {p.name: p.default for p in inspect.signature(REFERENCES[name]).parameters.values()}


def _by_name(name: str, opts: dict) -> Reference:
    """The catalogue reference ``name`` (already checked to exist) with options ``opts``."""
    accepted = reference_options(name)
    for key in opts:
        if key not in accepted:
            raise ConfigError(f"reference.{key}",
                              f"not an option of {name!r}; accepted: {', '.join(accepted) or '(none)'}")
    return REFERENCES[name](**opts)


def _parse_arguments(name: str, arg: str, spec: str) -> dict:
    """``"100"`` (the first option) or ``"period=100,amplitude=2"`` -> keyword options (numbers)."""
    opts: dict[str, Any] = {}
    first = next(iter(reference_options(name)), None)  # name is a checked catalogue name
    for i, part in enumerate(arg.split(",")):
        key, sep, text = part.partition("=")
        if not sep:
            if i or first is None:
                raise ConfigError("reference", f"bad argument {part!r} in {spec!r}; use KEY=VALUE")
            key, text = first, part
        try:
            opts[key.strip()] = json.loads(text)
        except json.JSONDecodeError:
            raise ConfigError("reference", f"bad argument {part!r} in {spec!r}: the value must be a number") from None
    return opts


def load_reference_file(path: str | Path) -> Reference:
    """A reference from a file: TOML/JSON holding a reference table, or CSV/text of numbers."""
    path = Path(path)
    text = read_text_file(path, "reference")
    suffix = path.suffix.lower()
    if suffix in (".csv", ".txt"):
        try:
            values = np.loadtxt(path, delimiter="," if suffix == ".csv" else None, ndmin=1)
        except ValueError as exc:
            raise ConfigError("reference", f"{path}: not a column of numbers: {exc}") from None
        return from_array(values.ravel())
    try:
        doc = json.loads(text) if suffix == ".json" else tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError("reference", f"{path}: cannot parse: {exc}") from None
    if isinstance(doc, dict) and set(doc) == {"reference"}:
        doc = doc["reference"]
    return make_reference(doc)


def make_reference(spec: Any) -> Reference:
    """Build a reference from any accepted form (see the module docstring).

    Raises
    ------
    ConfigError
        Naming ``reference`` or the option (``reference.period``): unknown
        names or options, non-finite values, unreadable files.
    """
    if callable(spec):
        return from_callable(spec)
    if isinstance(spec, (list, tuple, np.ndarray)):
        return from_array(spec)
    if isinstance(spec, dict):
        opts = dict(spec)
        if "values" in opts:
            if set(opts) != {"values"}:
                raise ConfigError("reference", "an array reference is {values = [...]} alone")
            return from_array(opts["values"])
        name = opts.pop("name", None)
        if name not in REFERENCES:
            raise ConfigError("reference.name", f"unknown reference {name!r}; known: {', '.join(REFERENCES)}")
        return _by_name(name, opts)
    if isinstance(spec, str):
        if Path(spec).suffix.lower() in REFERENCE_FILES:
            return load_reference_file(spec)
        name, _, arg = spec.partition(":")
        if name not in REFERENCES:
            raise ConfigError("reference", f"unknown reference {spec!r}; known: {', '.join(REFERENCES)} "
                                           f"(or a {'/'.join(REFERENCE_FILES)} file)")
        return _by_name(name, _parse_arguments(name, arg, spec) if arg else {})
    raise ConfigError("reference", f"cannot make a reference from {spec!r}")


def _described(ref: Callable[[np.ndarray], np.ndarray], text: str) -> Reference:
    """``ref`` with its ``description`` (stored in the result's config)."""
    setattr(ref, "description", text)  # noqa: B010 - functions take attributes; mypy only knows setattr
    return ref


def _positive_int(v: Any, field_name: str) -> int:
    try:
        iv = int(v)
    except (TypeError, ValueError):
        raise ConfigError(field_name, f"must be a positive integer, got {v!r}") from None
    if iv < 1 or iv != v:
        raise ConfigError(field_name, f"must be a positive integer, got {v!r}")
    return iv
