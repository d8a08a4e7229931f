"""Optional dependencies: one import helper, one error naming the extra that installs them.

The core (``pip install dualopt``) needs numpy, scipy, matplotlib and tqdm.
Everything else is an extra (see ``pyproject.toml``); a feature that needs
one calls :func:`require` where it is used, so a missing package gives
one line naming the ``pip install`` that fixes it.
"""

from __future__ import annotations

import importlib
from types import ModuleType

#: extra -> what it brings (the ``[project.optional-dependencies]`` of pyproject.toml)
EXTRAS = {
    "crosscheck": "casadi, cvxpy, osqp (dualopt crosscheck: IPOPT, OSQP and cvxpy on the per-step problems)",
    "derive": "sympy (python -m derive, the equation ledger, printed-formula checks)",
    "horizon": "casadi (the multistep dual-horizon law)",
    "fast": "numba (the compiled engine)",
    "sweep": "dask[distributed], pandas (dualopt sweep, its executors)",
    "data": "pandas, xarray, pyarrow (to_pandas, to_xarray, Parquet tables)",
    "control": "python-control (plants from control.TransferFunction / StateSpace)",
    "notebooks": "jupytext, nbclient, nbconvert, ipykernel (the chapter notebooks)",
    "docs": "sphinx, numpydoc, myst-parser (the documentation site)",
}


class MissingDependency(ImportError):
    """An optional package is not installed; the message names the extra that installs it.

    Parameters
    ----------
    package : str
        The module that could not be imported.
    extra : str
        The extra of ``dualopt`` that installs it.
    purpose : str
        What needed it (for the message).
    """

    def __init__(self, package: str, extra: str, purpose: str = ""):
        self.package, self.extra = package, extra
        what = f"{purpose} needs {package}" if purpose else f"{package} is not installed"
        super().__init__(f"{what}: pip install 'dualopt[{extra}]'", name=package)


def require(package: str, extra: str, purpose: str = "") -> ModuleType:
    """Import ``package`` or raise :class:`MissingDependency` naming ``extra``.

    Parameters
    ----------
    package : str
        Module to import (``"casadi"``, ``"pandas"``, ...).
    extra : str
        Key of :data:`EXTRAS` that installs it.
    purpose : str
        What needs it, for the message.
    """
    if extra not in EXTRAS:
        raise ValueError(f"unknown extra {extra!r}")
    try:
        return importlib.import_module(package)
    except ImportError as exc:
        if exc.name is not None and exc.name.split(".")[0] != package.split(".")[0]:
            raise  # the package is there but something it imports is broken: show that
        raise MissingDependency(package, extra, purpose) from exc
