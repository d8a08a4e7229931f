"""derive: symbolic derivations of He (1989) and the code generated from them.

Layout
------
``symbols``   sympy symbols (real), their meaning, helper functions ``ratio_inf``
              (``lam/alpha`` with ``alpha = 0`` as a limit) and ``signed``.
``topics``    one ``derive_<topic>()`` per generated module: states the per-step
              cost, derives derivatives, stationarity polynomials, bounds and
              closed-form laws (never copies a printed result).
``codegen``   renders plain-numpy Python modules and a C99 header/source pair.
``printed``   the thesis's printed formulas as sympy expressions (for comparison
              only; reused by the equation ledger).
``errata``    printed-vs-derived comparisons -> ``PRINTED_VS_DERIVED.md``.
``build``     assembles all artifacts; ``check`` (unified diff) and ``write``.

``python -m derive --check`` / ``--write`` (see ``derive/__main__.py``).
"""
