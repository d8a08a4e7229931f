"""dualopt: reference implementation of He (1989), *A Dual Adaptive Control
for Linear Systems*.

The public API is importable from the package itself, lazily (``import
dualopt`` loads nothing heavy; each name imports its module on first use)::

    import dualopt as do

    res = do.run_config({"plant": "eq3.37", "controller": "dual-projection",
                         "alpha": 0.1, "lam": 1.0, "steps": 400}).run(0)
    plant = do.plants.from_system(G)          # a python-control / scipy system
    do.list_names("controllers")

Functions and classes: :func:`simulate`, :func:`run_config`,
:class:`RunConfig`, :class:`StepProblem`, :class:`ConfigError`,
:class:`MissingDependency`, :class:`DARMAPlant`, :func:`make_plant`,
:func:`from_system`, :func:`make_reference`, :class:`SimulationResult`,
:class:`BatchResult`, :class:`Event`, :func:`run_sweep`, :func:`load_sweep`,
:func:`list_names`. Modules: ``plants``, ``estimators``, ``controllers``,
``references``, ``result``, ``registry``, ``weights``, ``crosscheck``,
``experiments``.

``dualopt.simulate`` (the attribute) is the function :func:`simulate`; the
module of that name is reached with ``from dualopt.simulate import ...``.

Conventions (parameter layout, batch axis, interfaces) are fixed in
``docs/conventions.md``.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: Public name -> ``"module:attribute"`` (or ``"module"`` for a submodule), imported on first use.
_LAZY: dict[str, str] = {
    "simulate": "dualopt.simulate:simulate",
    "run_config": "dualopt.simulate:run_config",
    "RunConfig": "dualopt.simulate:RunConfig",
    "StepProblem": "dualopt.problem:StepProblem",
    "ConfigError": "dualopt.errors:ConfigError",
    "MissingDependency": "dualopt.extras:MissingDependency",
    "DARMAPlant": "dualopt.plants:DARMAPlant",
    "make_plant": "dualopt.plants:make_plant",
    "from_system": "dualopt.plants:from_system",
    "make_reference": "dualopt.references:make_reference",
    "SimulationResult": "dualopt.result:SimulationResult",
    "BatchResult": "dualopt.result:BatchResult",
    "Event": "dualopt.result:Event",
    "run_sweep": "dualopt.sweep:run_sweep",
    "load_sweep": "dualopt.sweep:load_sweep",
    "plants": "dualopt.plants",
    "estimators": "dualopt.estimators",
    "controllers": "dualopt.controllers",
    "references": "dualopt.references",
    "result": "dualopt.result",
    "registry": "dualopt.registry",
    "weights": "dualopt.weights",
    "crosscheck": "dualopt.crosscheck",
    "experiments": "dualopt.experiments",
}

#: Public names that are also submodule names: the attribute stays the function.
_SHADOWED = frozenset(name for name, target in _LAZY.items() if target == f"dualopt.{name}:{name}")

__all__ = sorted([*_LAZY, "list_names", "__version__"])

if TYPE_CHECKING:  # what the lazy names are, for type checkers and IDEs  # noqa: F401 below: re-exports
    from dualopt import (controllers, crosscheck, estimators, experiments, plants, references,  # noqa: F401
                         registry, result, weights)
    from dualopt.errors import ConfigError  # noqa: F401
    from dualopt.extras import MissingDependency  # noqa: F401
    from dualopt.plants import DARMAPlant, from_system, make_plant  # noqa: F401
    from dualopt.problem import StepProblem  # noqa: F401
    from dualopt.references import make_reference  # noqa: F401
    from dualopt.result import BatchResult, Event, SimulationResult  # noqa: F401
    from dualopt.simulate import RunConfig, run_config, simulate  # noqa: F401
    from dualopt.sweep import load_sweep, run_sweep  # noqa: F401


def __getattr__(name: str) -> Any:
    target = _LAZY.get(name)
    if target is None:
        raise AttributeError(f"module 'dualopt' has no attribute {name!r}")
    module_name, _, attribute = target.partition(":")
    module = importlib.import_module(module_name)
    value = getattr(module, attribute) if attribute else module
    if name not in _SHADOWED:
        globals()[name] = value  # later look-ups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


def list_names(kind: str | None = None) -> dict[str, list[str]] | list[str]:
    """The registered names: plants, estimators, controllers, experiments, references, schedules.

    Parameters
    ----------
    kind : str, optional
        One of the keys above; without it, all of them as a dict.

    Returns
    -------
    list of str or dict of str -> list of str
        Sorted names (``dualopt list`` prints the same with captions).

    Raises
    ------
    ConfigError
        For an unknown ``kind``.
    """
    from dualopt import registry as _registry
    from dualopt.errors import ConfigError as _ConfigError
    from dualopt.references import REFERENCES

    _registry.load_all()
    from dualopt.weights import SCHEDULES

    tables: dict[str, list[str]] = {
        "plants": sorted(_registry.PLANTS), "estimators": sorted(_registry.ESTIMATORS),
        "controllers": sorted(_registry.CONTROLLERS), "experiments": sorted(_registry.EXPERIMENTS),
        "references": list(REFERENCES), "schedules": list(SCHEDULES),
    }
    if kind is None:
        return tables
    if kind not in tables:
        raise _ConfigError("kind", f"unknown kind {kind!r}; known: {', '.join(tables)}")
    return tables[kind]


class _Package(types.ModuleType):
    """The package's module type: importing a submodule named like a public function keeps the function."""

    def __setattr__(self, name: str, value: Any) -> None:
        # ``import dualopt.simulate`` ends with setattr(dualopt, "simulate", <module>); ``dualopt.simulate``
        # is documented as the function, so the binding is skipped (the module stays in sys.modules).
        if name in _SHADOWED and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
