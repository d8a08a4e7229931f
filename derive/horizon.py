r"""The N-step dual cost of section 8.2, stated once, for ``dual-horizon``.

At time k-1 ``dual-horizon`` minimises over the plan U = (u(k-1), ..., u(k+N-2))

.. math::

    V_N(U) = \sum_{j=0}^{N-1} \ell\big(\hat y_j, u_j, s_j;\ y^*_j, \alpha, \lambda\big),
    \qquad \ell = (\hat y - y^*)^2 + \alpha u^2 + \frac{\lambda}{1 + s}

(the one-step index (3.14) applied at every stage), with h_j = h(k-1+j) the
predicted regressor holding the planned input u_j, :math:`\hat y_j = h_j^T
\hat\theta(k-1)` (3.11) and the identification term s_j:

* projection (3.16): :math:`s_j = h_j^T h_j`;
* least squares (5.11)/(3.32): :math:`s_j = h_j^T P_j h_j`, with P propagated
  along the prediction by (2.6') (minus sign, forgetting 1; the update does
  not depend on y, so the term is defined over the horizon).

The second horizon cost ("expected", dual-MPC literature) replaces the
tracking term by its expectation under :math:`\theta \sim N(\hat\theta, P)`:
:math:`E[(y - y^*)^2] = (\hat y - y^*)^2 + h^T P h`, i.e. the cautious term
(5.3) added to each stage, P propagated the same way.

What is stated here (and hashed into the generated header):

``stage_cost`` / ``stage_cost_expected``
    the stage index as a function of the three scalars it depends on;
``pair_update``
    (2.6') between two future regressors: for the Gram entries
    :math:`g_{ab} = a^T P b` the update P -> P - P h h^T P / (1 + h^T P h)
    gives :math:`g_{ab}^+ = g_{ab} - g_{ah} g_{bh} / (1 + g_{hh})`.  It is
    *derived* from the matrix statement (2.6') (checked symbolically for an
    explicit 3 x 3 P in :func:`pair_update`), so the whole P propagation over
    the horizon is this one scalar map applied to the Gram matrix of the
    predicted regressors (``s_j`` is its diagonal after j updates).

Design: per-stage functions, assembled by a recursion
------------------------------------------------------
derive emits the stage functions with their exact gradient and Hessian
(``dualopt/_generated/dual_horizon.py``); :mod:`dualopt.horizon_model` holds
the recursion over the stages, written once over three back ends (numpy
values; first-order jets with a second-order adjoint sweep for the exact
gradient and Hessian in U; casadi SX for IPOPT). The recursion itself is the
chain rule over these stage functions and contains no formula of the thesis.
Unrolled code was rejected: V_N of least squares, with P propagated
through N regressors, has expressions (and a Hessian with N(N+1)/2 entries)
whose size grows combinatorially in N; already N = 5 would make
``python -m derive --check`` slow and the emitted file huge, N_max >= 20 would
be out of reach. The stage functions are independent of N and of the plant
orders (n, m).

The N = 2 projection cost ``cost2`` (with ``grad2``, ``hess2``) is composed
symbolically from the same stage function, as an unrolled check of the
recursion (tests/test_horizon.py compares them); :func:`one_step_identities`
asserts that N = 1 is exactly (3.14) resp. (5.11).
"""

from __future__ import annotations

from functools import cache

import sympy
from sympy import diff

from .codegen import Func, Module
from .symbols import (
    DESCRIPTIONS,
    M,
    P_bb,
    Pbc_z,
    alpha,
    b1,
    free_err,
    lam,
    u,
    y_ref,
    zPccz,
)


def _s(name: str) -> sympy.Symbol:
    return sympy.Symbol(name, real=True)


y_hat, hPh = _s("y_hat"), _s("hPh")
g_ab, g_ah, g_bh = _s("g_ab"), _s("g_ah"), _s("g_bh")
u1, u2 = _s("u1"), _s("u2")
b2, a1 = _s("b2"), _s("a1")
Cz, y_ref1, y_ref2 = _s("Cz"), _s("y_ref1"), _s("y_ref2")
w2, S2 = _s("w2"), _s("S2")

for _name, _desc in {
    "y_hat": "Predicted output y_hat(k-1+j) = h'(k-2+j) theta_hat(k-1) of the stage (3.11).",
    "hPh": "Identification quantity of the stage: h'h (projection, (3.16)) or h'P h (least squares, (5.11)).",
    "g_ab": "Gram entry a'P b of two future regressors before the update.",
    "g_ah": "Gram entry a'P h with the regressor h of the stage.",
    "g_bh": "Gram entry b'P h with the regressor h of the stage.",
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

#: Arguments of the stage functions (the derivative variables first).
STAGE_VARS = (y_hat, u, hPh)
STAGE_ARGS = STAGE_VARS + (y_ref, alpha, lam)
PAIR_ARGS = (g_ab, g_ah, g_bh, hPh)
ARGS2 = (u1, u2, b1, b2, a1, Cz, y_ref1, y_ref2, w2, S2, alpha, lam, M)


def stage_cost() -> sympy.Expr:
    """Stage index of V_N: (3.14) at one stage, V_1 = 1/(1 + s)."""
    return (y_hat - y_ref) ** 2 + alpha * u**2 + lam / (1 + hPh)  # (3.14), (3.15), (3.16)/(5.11)


def stage_cost_expected() -> sympy.Expr:
    """Stage index with E[(y - y*)^2] under theta ~ N(theta_hat, P): cautious term h'Ph added (5.3)."""
    return stage_cost() + hPh  # E[(h'theta - y*)^2] = (h'theta_hat - y*)^2 + h'Ph, (5.3)


@cache
def pair_update() -> sympy.Expr:
    """(2.6') seen from two future regressors a, b: the new Gram entry a'P(+)b.

    Derived from the matrix update P(+) = P - P h h'P/(1 + h'P h) (the sign of
    chapter 5, forgetting factor 1) and checked for an explicit symmetric 3 x 3 P.
    """
    p = 3
    P = sympy.Matrix(p, p, lambda i, j: _s(f"P{min(i, j)}{max(i, j)}"))
    a, b, h = (sympy.Matrix(p, 1, lambda i, _j, c=c: _s(f"{c}{i}")) for c in "abh")
    hPh_m = (h.T * P * h)[0]
    P_next = P - P * h * h.T * P / (1 + hPh_m)  # (2.6'), minus sign
    lhs = (a.T * P_next * b)[0]
    rhs = (a.T * P * b)[0] - (a.T * P * h)[0] * (b.T * P * h)[0] / (1 + hPh_m)
    assert sympy.expand(sympy.together(lhs - rhs)) == 0
    return g_ab - g_ah * g_bh / (1 + hPh)


def one_step_identities() -> None:
    """N = 1 is the one-step index: (3.14) with (3.16), and (5.11).

    With h = insert(z, n, u): y_hat = b1 u + C_hat'z, so y_hat - y* = b1 u + free_err;
    h'h = u**2 + z'z = u**2 + M - 1; h'Ph = P_bb u**2 + 2 Pbc_z u + zPccz.
    """
    from .topics import derive_dual_ls, derive_dual_projection

    base = {y_hat: b1 * u + free_err + y_ref}
    v_proj = stage_cost().subs(base).subs(hPh, u**2 + M - 1)
    v_ls = stage_cost().subs(base).subs(hPh, P_bb * u**2 + 2 * Pbc_z * u + zPccz)
    assert sympy.cancel(v_proj - derive_dual_projection().inputs[0]) == 0, "N = 1 is not (3.14)"
    ls_cost = next(f for f in derive_dual_ls().funcs if f.name == "cost").exprs[0]
    assert sympy.cancel(v_ls - ls_cost) == 0, "N = 1 is not (5.11)"


def two_step_projection() -> sympy.Expr:
    """V_2 of the projection term composed from :func:`stage_cost` (unrolled check, m >= 2).

    With u1 = u(k-1), u2 = u(k): y_hat(k) = b1 u1 + Cz, y_hat(k+1) = a1 y_hat(k) + b1 u2
    + b2 u1 + w2 (3.11) along the prediction; h(k-1)'h(k-1) = u1**2 + M - 1 and
    h(k)'h(k) = y_hat(k)**2 + u1**2 + u2**2 + S2 (valid for m >= 2).
    """
    ell = stage_cost()
    yh1 = b1 * u1 + Cz  # (3.11)
    yh2 = a1 * yh1 + b1 * u2 + b2 * u1 + w2  # (3.11) along the prediction
    V1 = ell.subs({y_hat: yh1, u: u1, hPh: u1**2 + M - 1, y_ref: y_ref1}, simultaneous=True)
    V2 = ell.subs({y_hat: yh2, u: u2, hPh: yh1**2 + u1**2 + u2**2 + S2, y_ref: y_ref2}, simultaneous=True)
    return V1 + V2


def _hess(expr, xs):
    return tuple(diff(expr, xs[i], xs[j]) for i in range(len(xs)) for j in range(i, len(xs)))


def _names(prefix, xs):
    return tuple(f"{prefix}_{xs[i].name}_{xs[j].name}" for i in range(len(xs)) for j in range(i, len(xs)))


def _stage_funcs(tag: str, ell: sympy.Expr, eqs: str, what: str) -> tuple[Func, ...]:
    xs = STAGE_VARS
    return (
        Func(f"stage{tag}", STAGE_ARGS, "scalar", (ell,), f"{what} of one stage of V_N.", eqs,
             ("\\ell = " + sympy.latex(ell),), returns=(("ell", "Stage cost."),)),
        Func(f"stage{tag}_grad", STAGE_ARGS, "tuple", tuple(diff(ell, x) for x in xs),
             f"Gradient of the stage cost{tag and ' (expected)'} in (y_hat, u, hPh).", eqs, (),
             returns=tuple((f"d_{x.name}", f"d ell/d {x.name}.") for x in xs)),
        Func(f"stage{tag}_hess", STAGE_ARGS, "tuple", _hess(ell, xs),
             f"Hessian entries of the stage cost{tag and ' (expected)'} in (y_hat, u, hPh), upper triangle by rows.",
             eqs, (), returns=tuple((nm, "Second derivative.") for nm in _names("d2", xs))),
    )


@cache
def derive_dual_horizon() -> Module:
    one_step_identities()
    ell, ell_e, upd = stage_cost(), stage_cost_expected(), pair_update()
    V = two_step_projection()
    g2 = (diff(V, u1), diff(V, u2))
    H2 = (diff(V, u1, 2), diff(V, u1, u2), diff(V, u2, 2))
    pv = PAIR_ARGS
    funcs = (
        Func("cost2", ARGS2, "scalar", (V,), "Two-step projection dual cost V_2(u1, u2), unrolled.",
             "(3.14)-(3.16), section 8.2", ("V_2 = " + sympy.latex(V),),
             notes="Composed from stage(); equals the N = 2 projection cost of dual-horizon for m >= 2.",
             returns=(("V", "Cost value."),)),
        Func("grad2", ARGS2, "tuple", g2, "Gradient (dV_2/du1, dV_2/du2) of the two-step cost.",
             "section 8.2", (), returns=(("dV_du1", "dV_2/du1."), ("dV_du2", "dV_2/du2."))),
        Func("hess2", ARGS2, "tuple", H2,
             "Hessian entries (d2V/du1^2, d2V/du1du2, d2V/du2^2) of the two-step cost.",
             "section 8.2", (), returns=(("H11", "d2V_2/du1^2."), ("H12", "d2V_2/du1 du2."),
                                         ("H22", "d2V_2/du2^2."))),
    ) + _stage_funcs("", ell, "(3.14)-(3.16), (5.11), section 8.2", "Dual index (3.14)") + _stage_funcs(
        "_expected", ell_e, "(3.14), (5.3), section 8.2", "Dual index with the expected tracking error E[(y - y*)^2]"
    ) + (
        Func("pair_update", PAIR_ARGS, "scalar", (upd,),
             "Gram entry a'P b after the least-squares update with h.", "(2.6')",
             ("g_{ab}^+ = " + sympy.latex(upd),),
             notes="a'(P - P h h'P/(1 + h'P h)) b; minus sign as in chapter 5 (printed (2.6') has '+').",
             returns=(("g_ab_next", "a'P(+)b."),)),
        Func("pair_update_grad", PAIR_ARGS, "tuple", tuple(diff(upd, x) for x in pv),
             "Gradient of pair_update in (g_ab, g_ah, g_bh, hPh).", "(2.6')", (),
             returns=tuple((f"d_{x.name}", f"d g_ab_next/d {x.name}.") for x in pv)),
        Func("pair_update_hess", PAIR_ARGS, "tuple", _hess(upd, pv),
             "Hessian entries of pair_update, upper triangle by rows.", "(2.6')", (),
             returns=tuple((nm, "Second derivative.") for nm in _names("d2", pv))),
    )
    return Module("dual_horizon", "derive.horizon.derive_dual_horizon",
                  "N-step horizon of the dual cost (section 8.2): stage functions.",
                  "Stage index l(y_hat, u, hPh) of (3.14) (and its expected-error variant), the\n"
                  "least-squares update (2.6') on Gram entries, each with gradient and Hessian;\n"
                  "assembled over any horizon N by dualopt.horizon_model. cost2/grad2/hess2: the\n"
                  "N = 2 projection case unrolled (Cz = C_hat'z(k-1), w2, S2 the known parts).",
                  (ell, ell_e, upd, V), funcs)
