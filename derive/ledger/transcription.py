"""Symbols for the printed forms of the equation ledger (``derive/ledger/chN.toml``).

Every ``printed`` string in the ledger is parsed with :func:`parse`, i.e.
``sympy.sympify(text, locals=SYMBOLS)``.  :data:`SYMBOLS` holds S's symbols
(:mod:`derive.symbols`, :mod:`derive.printed`) plus the scalar stand-ins the
ledger needs for vector and polynomial equations.  Vector equations are
transcribed componentwise (``h_i``, ``th_i``) or with scalar stand-ins for
inner products (``hh`` = h'h, ``hPh`` = h'Ph); the check that goes with the
entry binds those names to numbers built from random vectors.
"""

from __future__ import annotations

import sympy

from .. import printed as _P
from .. import symbols as _S

__all__ = ["SYMBOLS", "parse"]

_EXTRA = (
    # scalars standing for inner products / vector components
    "hh", "hPh", "zz", "e", "eta", "y", "y_k", "y_km1", "y_km2", "y_kp1",
    "u_k", "u_km1", "u_kp1", "h_i", "th_i", "thp_i", "a", "c", "theta",
    "V_c", "V_1", "V_i", "gamma", "D2", "uc", "ul", "delta", "y_hat", "Delta",
    "p0", "q0", "q0p", "s_u", "K3", "K4", "x",
)

SYMBOLS: dict[str, sympy.Symbol] = {}
for _name in dir(_S):
    _v = getattr(_S, _name)
    if isinstance(_v, sympy.Symbol):
        SYMBOLS[_v.name] = _v
for _v in (_P.Cz, _P.p_s, _P.h_s, _P.b5, _P.D_s, _P.E_s, _P.F_s, _P.uc_s):
    SYMBOLS[_v.name] = _v
for _name in _EXTRA:
    SYMBOLS.setdefault(_name, sympy.Symbol(_name, real=True))
# sympify would read these as functions / constants otherwise
SYMBOLS["lam"] = _S.lam
SYMBOLS["E"] = _P.E_s
SYMBOLS["D"] = _P.D_s
SYMBOLS["F"] = _P.F_s


def parse(text: str):
    """Parse a printed form of the ledger against :data:`SYMBOLS`."""
    return sympy.sympify(text, locals=dict(SYMBOLS))
