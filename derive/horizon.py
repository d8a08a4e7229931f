r"""Two-step horizon of the projection dual cost (section 8.2), for ``dual-horizon``.

The N-step cost of :mod:`dualopt.controllers.horizon` is built numerically by
casadi for any N; here its N = 2 projection case is stated in sympy and its
gradient and Hessian derived, so the casadi derivatives can be tested against
an independent symbolic derivation (tests/test_horizon.py compares them with
the generated functions). :func:`derive_dual_horizon` is the numpy-only topic
``derive.topics.PYTHON_ONLY["dual_horizon"]``, emitted as
``dualopt/_generated/dual_horizon.py`` (not in the C library or the scalar
kernels); tests/test_generated.py samples its symbols and checks it by finite
differences.

With u1 = u(k-1), u2 = u(k), the prediction (3.11) with theta_hat(k-1) gives

.. math::

    \hat y(k) = \hat b_1 u_1 + \hat C^T z(k-1), \qquad
    \hat y(k+1) = \hat a_1 \hat y(k) + \hat b_1 u_2 + \hat b_2 u_1 + w_2

where :math:`w_2 = \sum_{i \ge 2} \hat a_i y(k+1-i) + \sum_{j \ge 3} \hat b_j u(k+1-j)`
collects the known terms, and the predicted regressor h(k) =
[y_hat(k), y(k-1), .., y(k-n+1), u2, u1, u(k-2), .., u(k-m+1)] has
:math:`1 + h^T(k)h(k) = 1 + \hat y(k)^2 + u_1^2 + u_2^2 + S_2` with
:math:`S_2` the sum of squares of its known entries. Valid for m >= 2 (for
m = 1, u1 is not in h(k)).
"""

from __future__ import annotations

from functools import lru_cache

import sympy
from sympy import diff

from .codegen import Func, Module
from .symbols import DESCRIPTIONS, M, alpha, b1, lam


def _s(name: str) -> sympy.Symbol:
    return sympy.Symbol(name, real=True)


u1, u2 = _s("u1"), _s("u2")
b2, a1 = _s("b2"), _s("a1")
Cz, y_ref1, y_ref2 = _s("Cz"), _s("y_ref1"), _s("y_ref2")
w2, S2 = _s("w2"), _s("S2")

for _name, _desc in {
    "u1": "Planned input u(k-1) (applied).",
    "u2": "Planned input u(k).",
    "b2": "Estimated coefficient b2_hat(k-1).",
    "a1": "Estimated coefficient a1_hat(k-1).",
    "Cz": "C_hat' z(k-1): predicted y(k) with u(k-1) = 0.",
    "y_ref1": "Reference y*(k).",
    "y_ref2": "Reference y*(k+1).",
    "w2": "Known part of y_hat(k+1): sum_{i>=2} a_i y(k+1-i) + sum_{j>=3} b_j u(k+1-j).",
    "S2": "Sum of squares of the known entries of h(k): y(k-1)..y(k-n+1), u(k-2)..u(k-m+1).",
}.items():
    DESCRIPTIONS.setdefault(_name, _desc)

ARGS = (u1, u2, b1, b2, a1, Cz, y_ref1, y_ref2, w2, S2, alpha, lam, M)


def horizon2_cost() -> sympy.Expr:
    """The stated two-step projection cost V_2(u1, u2) (section 8.2 with (3.14)-(3.16))."""
    yh1 = b1 * u1 + Cz  # (3.11), (3.15)
    yh2 = a1 * yh1 + b1 * u2 + b2 * u1 + w2  # (3.11) along the prediction
    V1 = (yh1 - y_ref1) ** 2 + alpha * u1**2 + lam / (M + u1**2)  # (3.14), M = 1 + z'z
    V2 = (yh2 - y_ref2) ** 2 + alpha * u2**2 + lam / (1 + yh1**2 + u1**2 + u2**2 + S2)  # (3.16) at h(k)
    return V1 + V2


@lru_cache(maxsize=None)
def derive_dual_horizon() -> Module:
    V = horizon2_cost()
    g = (diff(V, u1), diff(V, u2))
    H = (diff(V, u1, 2), diff(V, u1, u2), diff(V, u2, 2))
    funcs = (
        Func("cost2", ARGS, "scalar", (V,), "Two-step projection dual cost V_2(u1, u2).",
             "(3.14)-(3.16), section 8.2", ("V_2 = " + sympy.latex(V),),
             notes="Equals the N = 2 cost of dualopt.controllers.horizon for m >= 2.",
             returns=(("V", "Cost value."),)),
        Func("grad2", ARGS, "tuple", g, "Gradient (dV_2/du1, dV_2/du2) of the two-step cost.",
             "section 8.2", (), returns=(("dV_du1", "dV_2/du1."), ("dV_du2", "dV_2/du2."))),
        Func("hess2", ARGS, "tuple", H, "Hessian entries (d2V/du1^2, d2V/du1du2, d2V/du2^2) of the two-step cost.",
             "section 8.2", (), returns=(("H11", "d2V_2/du1^2."), ("H12", "d2V_2/du1 du2."),
                                         ("H22", "d2V_2/du2^2."))),
    )
    return Module("dual_horizon", "derive.horizon.derive_dual_horizon",
                  "Two-step horizon of the projection dual cost (section 8.2).",
                  "V_2(u1, u2) of dual-horizon with N = 2 and the projection term, m >= 2;\n"
                  "Cz = C_hat'z(k-1), w2 and S2 the known parts of y_hat(k+1) and of h(k)'h(k).",
                  (V,), funcs)
