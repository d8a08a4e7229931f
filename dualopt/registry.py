"""Name -> factory registries for plants, estimators, controllers and experiments.

Modules register themselves with the decorators below, so adding a controller
or an experiment never edits the CLI. ``dualopt.registry.load_all()`` imports
every module that registers something.
"""

from __future__ import annotations

import importlib
from typing import Any, Callable

from dualopt.errors import ConfigError

PLANTS: dict[str, Callable] = {}
ESTIMATORS: dict[str, Callable] = {}
CONTROLLERS: dict[str, Callable] = {}
EXPERIMENTS: dict[str, Any] = {}

# Modules whose import fills the registries. New modules add their name here.
REGISTERING_MODULES = [
    "dualopt.plants",
    "dualopt.estimators",
    "dualopt.controllers",
    "dualopt.controllers.horizon",  # dual-horizon: not imported by dualopt.controllers (heavy, multistep)
    "dualopt.controllers.optimal",  # optimal-dual: likewise
    "dualopt.error_free",
    "dualopt.experiments",
]

# The module that registers the common names of a table: :func:`lookup` imports it first and
# everything (:func:`load_all`) only for a name it does not register, so `dualopt simulate` of a
# one-step law imports neither the multistep controllers nor the experiments.
_FIRST_MODULE = {id(PLANTS): "dualopt.plants", id(ESTIMATORS): "dualopt.estimators",
                 id(CONTROLLERS): "dualopt.controllers"}


def _register(table: dict, kind: str) -> Callable[[str], Callable[[Any], Any]]:
    def deco_factory(name: str) -> Callable[[Any], Any]:
        def deco(obj: Any) -> Any:
            if name in table and table[name] is not obj:
                raise RuntimeError(f"{kind} {name!r} registered twice")
            table[name] = obj
            return obj

        return deco

    deco_factory.__doc__ = (f"Decorator registering a {kind} under ``name`` (``dualopt list`` shows it); "
                            f"a second, different {kind} of that name is a RuntimeError.")
    return deco_factory


register_plant = _register(PLANTS, "plant")
register_estimator = _register(ESTIMATORS, "estimator")
register_controller = _register(CONTROLLERS, "controller")
register_experiment = _register(EXPERIMENTS, "experiment")


def load_all() -> None:
    """Import every registering module (idempotent)."""
    for mod in REGISTERING_MODULES:
        importlib.import_module(mod)


def lookup(table: dict, name: str, field: str) -> Any:
    """``table[name]`` or a ConfigError naming ``field`` and the known names (every registered one)."""
    first = _FIRST_MODULE.get(id(table))
    if first is not None:
        importlib.import_module(first)
    if name not in table:
        load_all()
    try:
        return table[name]
    except KeyError:
        known = ", ".join(sorted(table)) or "(none)"
        raise ConfigError(field, f"unknown name {name!r}; known: {known}") from None
