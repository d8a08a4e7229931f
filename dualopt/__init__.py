"""dualopt: reference implementation of He (1989), *A Dual Adaptive Control
for Linear Systems*.

Conventions (parameter layout, batch axis, interfaces) are fixed in
``docs/conventions.md``.
"""

__version__ = "0.1.0"
