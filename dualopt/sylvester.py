"""Pole-placement polynomial equation via the Sylvester matrix, (2.22)/(2.25)/(6.9).

With the model written as :math:`A(q^{-1})y(k) = B'(q^{-1})u(k-1)` where

.. math::  A = 1 - a_1 q^{-1} - \\dots - a_n q^{-n}, \\qquad
           B' = b_1 + b_2 q^{-1} + \\dots + b_m q^{-m+1},

the controller :math:`Q u(k-1) + P[y(k) - y^*(k)] = 0` ((6.10); (2.23) prints
the opposite sign of P, which would place the poles of :math:`QA - PB'`
instead) gives the closed loop :math:`(PB' + QA)\\,y = PB'\\,y^*`, so P and Q
solve

.. math::  P B' + Q A = A^*   \\quad (2.22), (6.9)

with deg P = n - 1, deg Q = m - 1 and deg A* <= n + m - 1: n + m linear
equations in n + m unknowns, whose matrix is the Sylvester matrix of A and
B'. It is nonsingular exactly when A and B' are coprime (assumption 2 of
section 2.3, (A.2) of ch. 6); Remark 1 of ch. 6 covers the singular case.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dualopt.elementwise import anyof, column, entry, lnot, lor, set_column, set_entry, where
from dualopt.error_free import solve_flagged
from dualopt.errors import ConfigError


def a_poly(theta: np.ndarray, n: int) -> np.ndarray:
    """Coefficients of A(q^-1) = [1, -a1, ..., -an] (batch: (R, n+1))."""
    theta = np.atleast_2d(theta)
    return np.concatenate([np.ones((theta.shape[0], 1)), -theta[:, :n]], axis=1)


def bprime_poly(theta: np.ndarray, n: int) -> np.ndarray:
    """Coefficients of B'(q^-1) = [b1, ..., bm] (batch: (R, m))."""
    return np.atleast_2d(theta)[:, n:]


def sylvester_matrix(A: np.ndarray, Bp: np.ndarray) -> np.ndarray:
    """Matrix S with S @ [q_0..q_{m-1}, p_0..p_{n-1}] = coefficients of Q A + P B'.

    ``A`` is (R, n+1) and monic (:func:`a_poly`), ``Bp`` is (R, m); S is (R, n+m, n+m)
    (:func:`fill_sylvester`).
    """
    n, m = A.shape[1] - 1, Bp.shape[1]
    S = np.empty((A.shape[0], n + m, n + m))
    fill_sylvester(np.concatenate([-A[:, 1:], Bp], axis=1), n, m, S)
    return S


def singular_values(S):
    """Singular values of every run's matrix, largest first (compiled: numba's ``svd`` of one matrix)."""
    return np.linalg.svd(S, compute_uv=False)


def rcond_of(S, N):
    """sigma_min / sigma_max of every run's N x N matrix ``S`` (0 for a zero matrix): the singularity measure
    of Remark 1, ch. 6 (elementwise, both engines)."""
    sv = singular_values(S)
    top = column(sv, 0)
    return where(top > 0, column(sv, N - 1) / where(top > 0, top, 1.0), 0.0)


def fill_sylvester(theta, n, m, S):
    """Writes the Sylvester matrix of A and B' of ``theta`` into ``S`` (elementwise, both engines).

    Columns q_j: A = [1, -a1, ..., -an] shifted by j; columns p_i: B' = [b1, ..., bm] shifted by i, so that
    S [q_0..q_{m-1}, p_0..p_{n-1}] are the coefficients of Q A + P B' (6.9).
    """
    N = n + m
    for i in range(N):
        for j in range(N):
            set_entry(S, i, j, 0.0 * column(theta, 0))
    for j in range(m):
        set_entry(S, j, j, 1.0 + 0.0 * column(theta, 0))
        for i in range(n):
            set_entry(S, j + 1 + i, j, -column(theta, i))
    for i in range(n):
        for q in range(m):
            set_entry(S, i + q, m + i, column(theta, n + q))


#: the lower bound of rcond (below) decides alone where it clears rcond_tol by this factor (a margin far above
#: the bound's round-off); closer to the tolerance, or below it, the singular values decide
BOUND_MARGIN = 2.0


def pole_placement_core(theta, n, m, rhs, rcond_tol, S, B, x):
    """Solves P B' + Q A = A* (6.9) into ``x = [q_0..q_{m-1}, p_0..p_{n-1}]``; returns ``(singular, rcond)``.

    Elementwise (:mod:`dualopt.elementwise`): the numpy engine runs it on ``(R, ...)`` arrays,
    the compiled engine on one run's. ``rhs`` is A* padded to n + m entries; ``S`` (N x N, N = n + m)
    receives the Sylvester matrix, ``B`` (N x (N + 1)) is work. Singular (Remark 1): rcond, the ratio of
    the smallest to the largest singular value of S (:func:`rcond_of`), below ``rcond_tol``, or S exactly
    singular; then x = 0.

    One solve gives x and S^-1 (right sides [A*, I]). Since sigma_max <= ||S||_F and
    1 / sigma_min <= ||S^-1||_F, :math:`1 / (\\|S\\|_F \\|S^{-1}\\|_F)` is a lower bound of rcond: where it is at
    least :data:`BOUND_MARGIN` times ``rcond_tol`` the matrix is nonsingular and that bound is the returned
    rcond; only the other runs (none, at almost every step) compute the singular values, which decide
    there and are their returned rcond -- the same decision as the singular values of every run, without
    an SVD per step.
    """
    N = n + m
    fill_sylvester(theta, n, m, S)
    zero = 0.0 * column(theta, 0)
    for i in range(N):  # the right sides [A*, I]
        set_entry(B, i, 0, rhs[i] + zero)
        for j in range(N):
            set_entry(B, i, j + 1, (1.0 if i == j else 0.0) + zero)
    X, ok = solve_flagged(S, B)
    fs = zero
    fi = zero
    for i in range(N):
        for j in range(N):
            fs = fs + entry(S, i, j) * entry(S, i, j)
            fi = fi + entry(X, i, j + 1) * entry(X, i, j + 1)
    bound = 1.0 / np.sqrt(where(ok, fs * fi, np.inf))  # rcond >= bound (NaN or 0 where not finite or not ok)
    sure = bound >= BOUND_MARGIN * rcond_tol
    rc = bound
    if anyof(lnot(sure)):
        rc = where(sure, bound, rcond_of(S, N))
    singular = lor(lnot(ok), lnot(rc >= rcond_tol))
    for i in range(N):
        set_column(x, i, where(singular, 0.0, entry(X, i, 0)))
    return singular, rc


def keep_design(singular, x, P, Q, valid):
    """Remark 1 of ch. 6: the new (P, Q) from ``x`` where (6.9) was solvable, the previous one where not.

    Updates ``P`` (``(R, n)``) and ``Q`` (``(R, m)``) in place; returns ``valid`` (a design exists) updated.
    """
    m = Q.shape[-1]
    for j in range(m):
        set_column(Q, j, where(singular, column(Q, j), column(x, j)))
    for i in range(P.shape[-1]):
        set_column(P, i, where(singular, column(P, i), column(x, m + i)))
    return lor(valid, lnot(singular))


#: the elementwise definitions above, compiled for scalars by :mod:`dualopt.compiled`
#: (``singular_values`` and ``solve_flagged`` get scalar forms there)
ELEMENTWISE = ("fill_sylvester", "rcond_of", "pole_placement_core", "keep_design")


@dataclass
class PolePlacementSolution:
    """P (R, n), Q (R, m) coefficient arrays (ascending powers of q^-1), and flags.

    ``rcond`` is :func:`pole_placement_core`'s: the singular-value ratio where it decided (near or below
    ``rcond_tol``), the lower bound :math:`1 / (\\|S\\|_F \\|S^{-1}\\|_F)` where that showed the matrix nonsingular.
    """

    P: np.ndarray
    Q: np.ndarray
    singular: np.ndarray
    residual: np.ndarray
    rcond: np.ndarray


def solve_pole_placement(theta: np.ndarray, n: int, m: int, a_star=(1.0,), rcond_tol: float = 1e-10
                         ) -> PolePlacementSolution:
    """Solve P B' + Q A = A* (6.9) for a batch of parameter vectors.

    Parameters
    ----------
    theta : (R, n+m) array
        theta_hat in the layout [a1..an, b1..bm].
    a_star : sequence
        Coefficients of A*(q^-1), ascending powers, length <= n + m.
    rcond_tol : float
        The system counts as singular (a common factor of A and B', Remark 1)
        when the ratio of the smallest to the largest singular value of the
        Sylvester matrix is below this tolerance (scale-aware test).

    Returns
    -------
    PolePlacementSolution
        For singular rows P and Q are zero and ``singular`` is True.
    """
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    N = n + m
    a_star = np.asarray(a_star, dtype=float)
    if a_star.ndim != 1 or a_star.size > N or a_star.size == 0:
        raise ConfigError("a_star", f"needs 1 to n+m = {N} coefficients, got {a_star.size}")
    if not np.all(np.isfinite(a_star)):
        raise ConfigError("a_star", "must be finite")
    rhs = np.zeros(N)
    rhs[: a_star.size] = a_star
    R = theta.shape[0]
    S, B, x = np.empty((R, N, N)), np.empty((R, N, N + 1)), np.empty((R, N))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        singular, rc = pole_placement_core(theta, n, m, rhs, rcond_tol, S, B, x)
    residual = np.linalg.norm(np.einsum("rij,rj->ri", S, x) - rhs, axis=1)
    residual = np.where(singular, np.inf, residual)
    return PolePlacementSolution(P=x[:, m:], Q=x[:, :m], singular=singular, residual=residual, rcond=rc)


def closed_loop_polynomial(theta: np.ndarray, n: int, P: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Coefficients of P B' + Q A (ascending powers), to compare with A*."""
    theta = np.atleast_2d(theta)
    A, Bp = a_poly(theta, n), bprime_poly(theta, n)
    out: list[np.ndarray] = []
    for r in range(theta.shape[0]):
        c: np.ndarray = np.polynomial.polynomial.polyadd(np.polynomial.polynomial.polymul(P[r], Bp[r]),
                                             np.polynomial.polynomial.polymul(Q[r], A[r]))
        out.append(c)
    width = max(len(c) for c in out)
    return np.array([np.pad(c, (0, width - len(c))) for c in out])
