"""The thesis's printed formulas, transcribed as sympy expressions.

These are *never* used to generate code.  They exist so that the derived
expressions (:mod:`derive.topics`) can be compared with what He (1989) printed,
in :mod:`derive.errata` (the table ``derive/PRINTED_VS_DERIVED.md``) and in the
equation ledger.  Each entry is transcribed as printed, slips included, in the
project's symbols (``docs/conventions.md``); where the thesis writes
``C_hat'z - y*`` the symbols ``Cz`` and ``y_ref`` are used so that a missing
``y*`` stays visible.

:data:`PRINTED` maps a key (equation number plus a short tag) to the
expression; tuples are used for vector results.
"""

from __future__ import annotations

import sympy
from sympy import Piecewise, sign, sqrt

from .symbols import (
    Cz_m,
    Cz_p,
    M,
    P_bb,
    Pbc_z,
    alpha,
    b1,
    b1_m,
    b1_p,
    lam,
    u,
    y_ref,
    zPccz,
)

__all__ = ["PRINTED", "Cz", "p_s", "h_s", "b5", "D_s", "E_s", "F_s", "uc_s"]

#: C_hat'(k-1) z(k-1), so that free_err = Cz - y_ref.
Cz = sympy.Symbol("Cz", real=True)
#: scalar stand-ins for the matrix P(k-1) and the regressor h(k-1) in (2.6').
p_s = sympy.Symbol("p", real=True)
h_s = sympy.Symbol("h", real=True)
#: the undefined "b_5" printed in F5 of (5.13).
b5 = sympy.Symbol("b5", real=True)
#: Taylor coefficients and expansion point of (3.23)-(3.25).
D_s, E_s, F_s, uc_s = sympy.symbols("D E F u_c", real=True)

_fe = Cz - y_ref
_mu = 1 - lam
_beta = b1 * _fe  # (5.13)
_w = 1 + zPccz  # "1 + Z'P_cc Z" of (5.13), the "M" of (5.18)

PRINTED: dict[str, object] = {
    # (2.6'): P(k) = P + P h h' P / (1 + h' P h)   (scalar case)
    "(2.6') P update": p_s + p_s * h_s * h_s * p_s / (1 + h_s * p_s * h_s),
    # (3.15) second line: b1 u^2 + 2 b1 [C'z - y*] u + [C'z - y*]^2
    "(3.15) V_c expanded": b1 * u**2 + 2 * b1 * _fe * u + _fe**2,
    # (3.21): {[b1^2 + alpha] u + b1 [C'z - y*(k-1)] - lam u} / [1 + h'h]^2
    "(3.21) stationarity": ((b1**2 + alpha) * u + b1 * _fe - lam * u) / (M + u**2) ** 2,
    # (3.22): coefficients of u^5 .. u^0
    "(3.22) quintic": (
        b1**2 + alpha,
        b1 * _fe,
        2 * (b1**2 + alpha) * M,
        2 * b1 * _fe * M,
        M**2 * (b1**2 + alpha) - lam,
        M**2 * b1 * _fe,
    ),
    # (4.9): same, but "M^2 [(b1^2 + alpha) - lam] u"
    "(4.9) quintic": (
        b1**2 + alpha,
        b1 * _fe,
        2 * (b1**2 + alpha) * M,
        2 * b1 * _fe * M,
        M**2 * ((b1**2 + alpha) - lam),
        M**2 * b1 * _fe,
    ),
    # (4.10), (4.11)
    "(4.10) u_c": -_fe / b1,
    "(4.11) u_l": Piecewise(
        (0, sqrt(lam / alpha) - M < 0),
        (sign(-_fe / b1) * sqrt(sqrt(lam / alpha) - M), True),
    ),
    # (3.24) with lam = 1: (q2, q1, q0)
    "(3.24) quadratic": (
        b1**2 + alpha + F_s,
        2 * (b1**2 * _fe + E_s - F_s * uc_s),
        _fe**2 + D_s,
    ),
    # (3.25) with lam = 1
    "(3.25) law": -(b1 * _fe + E_s - F_s * uc_s) / (b1**2 + alpha + F_s),
    # (3.35): ||K||^-2 = [1 + h'h] / h'h (first form), then the expansion / lam
    "(3.35) ||K||^-2 first form": (1 + (M - 1 + u**2)) / (M - 1 + u**2),
    "(3.35) ||K||^-2 expansion": 1 / (M - 1 + u**2) + (M + 1) + u**2,
    # (3.5): true b1 (b1_p), C'z_p (Cz_p); model b1_hat (b1_m), C_hat'z_m (Cz_m)
    "(3.5) plant-and-model": (
        (
            -b1_p * Cz_p * (alpha + b1_m**2 * (1 + _mu**2))
            + b1_p * Cz_m * (2 * _mu * b1_m**2 + _mu * alpha)
        )
        / (alpha**2 + lam * b1_p**2 * b1_m**2 + alpha * (b1_p**2 + b1_m**2)),
        (
            -b1_m * Cz_m * (alpha + b1_p**2 * (1 + _mu**2))
            + b1_m * Cz_p * (2 * _mu * b1_m**2 + _mu * alpha)
        )
        / (alpha**2 + lam * b1_p**2 * b1_m**2 + alpha * (b1_p**2 + b1_m**2)),
    ),
    # (3.6): estimated parameters, C_hat'z_p = Cz_p, C_hat'z_m = Cz_m
    "(3.6) plant-and-model": (
        -b1 * (Cz_p * (alpha + b1**2 * (1 + _mu**2)) - Cz_m * (2 * _mu * b1**2 + _mu * alpha))
        / (alpha**2 + 2 * alpha * b1**2 + lam * b1**4),
        -b1 * (Cz_m * (alpha + b1**2 * (1 + _mu**2)) - Cz_p * (2 * _mu * b1**2 + _mu * alpha))
        / (alpha**2 + 2 * alpha * b1**2 + lam * b1**4),
    ),
    # (3.7) regulator: -b1 C'z / (alpha + b1^2)
    "(3.7) weighted one-step": -b1 * Cz / (alpha + b1**2),
    # (3.41) with y*
    "(3.41) weighted one-step": -b1 * _fe / (b1**2 + alpha),
    # (3.12)
    "(3.12) one-step-ahead": -_fe / b1,
    # (5.3): -(b1 C' + P_bc') z / (b1^2 + P_bb)
    "(5.3) cautious": -(b1 * Cz + Pbc_z) / (b1**2 + P_bb),
    # (5.4): -C'z / b1
    "(5.4) certainty equivalence": -Cz / b1,
    # (5.7): -(b1 C' - P_bc') z / (b1^2 - P_bb)
    "(5.7) Goodwin": -(b1 * Cz - Pbc_z) / (b1**2 - P_bb),
    # (5.8) both forms
    "(5.8) P_bb(k) first form": P_bb
    - (P_bb**2 * u**2 + 2 * P_bb * Pbc_z * u + Pbc_z**2)
    / (1 + P_bb * u**2 + 2 * Pbc_z * u + zPccz),
    "(5.8) P_bb(k) second form": (P_bb * (1 + zPccz) - Pbc_z**2)
    / (1 + P_bb * u**2 + 2 * Pbc_z * u + zPccz),
    # (5.10)
    "(5.10) Padilla": -((1 - lam) * Pbc_z + b1 * _fe) / ((1 - lam) * P_bb + b1**2),
    # (5.13): F5 .. F0, beta = b1 (C'z - y*)
    "(5.13) quintic": (
        (b5**2 + alpha) * P_bb**2,
        4 * (b1**2 + alpha) * P_bb * Pbc_z + _beta * P_bb**2,
        (b1**2 + alpha) * (4 * Pbc_z**2 + 2 * P_bb * _w) + 4 * _beta * P_bb * Pbc_z,
        4 * Pbc_z * _w * (b1**2 + alpha) + _beta * (4 * Pbc_z**2 + 2 * P_bb * _w),
        (b1**2 + alpha) * _w**2 + 4 * _beta * (Pbc_z * zPccz + 1) - lam * P_bb,
        _beta * _w**2 - lam * Pbc_z,
    ),
    # (5.15)
    "(5.15) u_pol": (-b1 * Cz + b1 * y_ref + alpha * Pbc_z / P_bb) / b1**2,
    # (5.18) with M = 1 + z'P_cc z
    "(5.18) u_zero": Piecewise(
        (-Pbc_z / P_bb, _w > sqrt(lam * P_bb / alpha) + Pbc_z**2 / P_bb),
        (
            sign((-b1 * Cz + b1 * y_ref + alpha * Pbc_z / P_bb) / b1**2)
            * sqrt(P_bb * (sqrt(lam * P_bb / alpha) - _w) + Pbc_z**2),
            True,
        ),
    ),
}
