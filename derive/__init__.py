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
``build``     assembles all artifacts; ``write``, ``check`` (unified diff) and
              ``semantic_check`` (text and values, three outcomes).
``golden``    golden vectors: high-precision values of every generated function
              (``golden_check``: every target against them, the C harness;
              ``golden_accuracy``: derive/ACCURACY.md; ``golden_conditioning``:
              better-conditioned forms; ``golden_export``: ``derive golden``;
              ``golden_versions``: the check under other sympy versions).
              See docs/golden.md.

``python -m derive --check`` / ``--write`` (see ``derive/__main__.py``).
"""
