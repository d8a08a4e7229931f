"""The declared options of registered factories, and command-line values typed by them.

A controller, estimator or plant factory declares its options as keyword
parameters (``schedule: str = "constant"``, ``maxiter: int = 200``, ...).
:func:`declared_options` reads them (following ``**kw`` up the class
hierarchy), :func:`parse_option` turns the text of ``--opt KEY=VALUE`` into
a value of the declared type, so a schedule named ``4.6`` stays the string
``"4.6"`` and ``maxiter=50`` becomes the integer 50.
"""

from __future__ import annotations

import inspect
import json
from typing import Any, Callable

from dualopt.errors import ConfigError

_NONE_WORDS = ("none", "null")


def declared_options(factory: Callable[..., Any]) -> dict[str, inspect.Parameter]:
    """Keyword options of ``factory`` by name, in declaration order.

    For a class whose ``__init__`` forwards ``**kw`` to its base, the
    base's options are included (the first declaration of a name wins).
    """
    targets: list[Callable[..., Any]]
    if inspect.isclass(factory):
        targets = [vars(c)["__init__"] for c in factory.__mro__ if c is not object and "__init__" in vars(c)]
    else:
        targets = [factory]
    out: dict[str, inspect.Parameter] = {}
    for target in targets:
        try:
            params = list(inspect.signature(target).parameters.values())
        except (TypeError, ValueError):
            break
        for p in params:
            if p.name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
                out.setdefault(p.name, p)
        if not any(p.kind == p.VAR_KEYWORD for p in params):
            break
    return out


def declared_type(param: inspect.Parameter) -> str:
    """The option's type as text: its annotation, else the type of its default ("" when unknown)."""
    ann = param.annotation
    if ann is not inspect.Parameter.empty:
        return ann if isinstance(ann, str) else getattr(ann, "__name__", str(ann))
    default = param.default
    if default is inspect.Parameter.empty or default is None:
        return ""
    return type(default).__name__


def parse_option(text: str, param: inspect.Parameter | None, field: str) -> Any:
    """The value of ``KEY=text`` for an option declared as ``param``.

    ``str`` options keep the text; ``int``, ``float`` and ``bool`` options
    are converted (a bad value is a ConfigError naming ``field``); options
    that may be None accept ``none``/``null``; anything else (tuples,
    untyped options) is read as JSON, falling back to the bare string.
    """
    kinds = {t.strip() for t in declared_type(param).split("|")} if param is not None else set()
    if "None" in kinds and text.strip().lower() in _NONE_WORDS:
        return None
    kinds.discard("None")
    if kinds == {"str"}:
        return text
    if kinds == {"bool"}:
        low = text.strip().lower()
        if low not in ("true", "false", "1", "0"):
            raise ConfigError(field, f"must be true or false, got {text!r}")
        return low in ("true", "1")
    if kinds == {"int"}:
        try:
            return int(text)
        except ValueError:
            raise ConfigError(field, f"must be an integer, got {text!r}") from None
    if kinds == {"float"} or kinds == {"int", "float"}:
        try:
            return float(text)
        except ValueError:
            raise ConfigError(field, f"must be a number, got {text!r}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def describe_options(factory: Callable[..., Any]) -> list[tuple[str, str, str]]:
    """``(name, type, default)`` rows of the declared options (``dualopt list options NAME``)."""
    rows = []
    for name, p in declared_options(factory).items():
        value = p.default.item() if hasattr(p.default, "item") else p.default  # numpy scalars as numbers
        default = "(required)" if p.default is inspect.Parameter.empty else repr(value)
        rows.append((name, declared_type(p) or "any", default))
    return rows
