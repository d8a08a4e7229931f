"""Checked access to the generated functions of ``dualopt/_generated/``.

The generated modules are plain elementwise numpy and trust their inputs
(they are called in the closed loop's hot path with arrays the engine built).
Code that takes inputs from outside — a user, a JSON file, a cross-check —
calls them through :func:`evaluate`, which turns bad input into a
:class:`dualopt.errors.ConfigError` naming the argument instead of an error
(or a silent NaN) deep inside numpy:

>>> from dualopt.generated import evaluate
>>> evaluate("dual_projection", "bounds", b1=1.0, free_err=-1.0, alpha=0.1, lam=1.0, M=2.0)  # doctest: +SKIP
"""

from __future__ import annotations

import importlib
import inspect
from typing import Any

import numpy as np

from dualopt.errors import ConfigError

#: The generated topic modules (``dualopt._generated.<name>``).
TOPICS = ("dual_projection", "dual_ls", "dual_gain", "dual_taylor", "dual_minmax", "dual_pole_placement",
          "closed_forms", "dual_horizon")


def function(topic: str, name: str):
    """The generated function ``dualopt._generated.<topic>.<name>`` (ConfigError if unknown)."""
    if topic not in TOPICS:
        raise ConfigError("topic", f"unknown generated module {topic!r}; known: {', '.join(TOPICS)}")
    mod = importlib.import_module(f"dualopt._generated.{topic}")
    names = getattr(mod, "__all__", [n for n in vars(mod) if not n.startswith("_")])
    if name not in names:
        raise ConfigError("function", f"{topic} has no generated function {name!r}; known: {', '.join(names)}")
    return getattr(mod, name)


def check_values(values: dict, where: str) -> dict[str, np.ndarray]:
    """Check named inputs: numeric, finite, shapes broadcasting together.

    Returns them as float arrays. Raises :class:`dualopt.errors.ConfigError`
    naming ``where.<name>`` (non-numeric, non-finite) or ``where`` with every
    shape (shapes that do not broadcast).
    """
    arrays: dict[str, np.ndarray] = {}
    for name, value in values.items():
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ConfigError(f"{where}.{name}", f"must be numeric, got {type(value).__name__}") from None
        bad = ~np.isfinite(arr)
        if bad.any():
            idx = tuple(int(i) for i in np.argwhere(bad)[0]) if arr.ndim else ()
            raise ConfigError(f"{where}.{name}", f"must be finite, got {arr[idx]!r}" + (f" at index {idx}" if idx else ""))
        arrays[name] = arr
    try:
        np.broadcast_shapes(*(a.shape for a in arrays.values()))
    except ValueError:
        shapes = ", ".join(f"{n}{a.shape}" for n, a in arrays.items())
        raise ConfigError(where, f"argument shapes do not broadcast: {shapes}") from None
    return arrays


def check_arguments(fn, args: tuple, kwargs: dict, where: str) -> dict[str, np.ndarray]:
    """Bind ``args``/``kwargs`` to ``fn``'s parameters, then :func:`check_values`.

    A missing or unknown argument is a ConfigError naming ``where``.
    """
    sig = inspect.signature(fn)
    try:
        bound = sig.bind(*args, **kwargs)
    except TypeError as exc:
        raise ConfigError(where, f"{exc}; parameters: {', '.join(sig.parameters)}") from None
    return check_values(dict(bound.arguments), where)


def evaluate(topic: str, name: str, *args: Any, **kwargs: Any):
    """Call ``dualopt._generated.<topic>.<name>`` with checked arguments.

    Parameters
    ----------
    topic, name : str
        Generated module and function, e.g. ``("dual_projection", "quintic")``.
    *args, **kwargs
        The function's arguments (array_like, broadcasting, finite).

    Returns
    -------
    Whatever the generated function returns (array or tuple of arrays).
    """
    fn = function(topic, name)
    arrays = check_arguments(fn, args, kwargs, f"{topic}.{name}")
    return fn(**arrays)
