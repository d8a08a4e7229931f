"""The 'error-free' multistep parameter estimator of chapter 7 (batch-native).

For the DARMA model (7.19) with constant parameters and **noise-free** data,
collect ``p = n + m`` regressors h(k-1), ..., h(k+p-2) whose stacked matrix

.. math::  H_{n+m} = \\begin{pmatrix} h^T(k-1) \\\\ \\vdots \\\\ h^T(k+n+m-2) \\end{pmatrix}

is nonsingular (section 7.3), then take the gains K(i) of (7.20),
:math:`H_{n+m} K(k-2+i) = \\epsilon_i` (the i-th unit vector), and the
(n+m)-step update (7.21)

.. math::  \\hat\\theta(k+n+m-2) = \\hat\\theta(k-2) + \\sum_{i=1}^{n+m} K(k-2+i)\\,e(k-1+i)
           = \\hat\\theta(k-2) + H_{n+m}^{-1} E,

where :math:`E_i = y(k-1+i) - h^T(k-2+i)\\hat\\theta(k-2)`. The parameter
error system (7.6)/(7.17), :math:`\\tilde\\theta \\leftarrow \\prod_i [I -
K(i)h^T(i)]\\tilde\\theta`, is then the zero matrix (7.14), so
:math:`\\hat\\theta = \\theta` after one window whatever :math:`\\hat\\theta(0)`.
Only the linear system :math:`H_{n+m} d = E` is solved (``numpy.linalg.solve``);
no inverse is formed.

**Chapter 7 assumes noise-free data** (and the exact orders n, m; section
8.1). With noise the estimator still returns finite estimates (each window is
the exact fit of p noisy equations), but nothing in the thesis bounds their
error; windows then restart all the time (every a priori error looks like a
parameter change).

Timing and reported quantities
------------------------------
The intermediate estimates of (7.5)/(7.16) need gains that depend on future
regressors, so they cannot be computed causally; here theta_hat(k) is **held**
inside a window and jumps at its last step. Each step reports

* ``e(k) = y(k) - h^T(k-1)\\hat\\theta(k-1)`` (7.1). Inside a window this is
  also the error e(k) of (7.21): with :math:`h^T(j)K(i) = 0` for i != j
  (7.9c, 7.9d) the recursive errors of (7.5) equal the errors against the
  held estimate.
* ``K(k)``: zero between window ends; at a window end, the gain of the last
  row, :math:`K(k+n+m-2) = H_{n+m}^{-1}\\epsilon_{n+m}` (7.20). The full jump is
  :math:`\\sum_i K(i)e(i)`, not ``K(k) e(k)``.
* ``eta(k) = y(k) - h^T(k-1)\\hat\\theta(k)`` (3.18): equal to e(k) between
  window ends, zero (to round-off) at a window end of noise-free data.

Input shaping, the on-line test of section 7.3 (``shape_input``)
----------------------------------------------------------------
The closed loop calls :meth:`ErrorFreeEstimator.shape_input` with the
controller's input u_c (for ``one-step-ahead`` this is the self-tuning law of
(7.25)). While a window is open the estimator tries
:math:`u = u_c + \\delta` (7.25) for a bounded list of ``max_tries`` values of
delta and takes the first that passes:

1. **independence** (Theorem 7.1, Notes 3, 4): the rows of the window so far
   plus the candidate h(k-1) are linearly independent;
2. **look-ahead** (the "future output" constraint, (7.23)/(7.27)), when the
   window is not complete with this row: the next row
   h(k) = [y_hat(k), y(k-1), ..., u(k), u(k-1), ...], with
   :math:`\\hat y(k) = h^T(k-1)\\hat\\theta(k-1) = y^* + \\hat b_1\\delta` (7.26)
   and u(k) still free, can be made independent of them: either the row with
   u(k) = 0 or the direction of u(k) is independent of the set.

For n = 2, m = 1 tests 1 and 2 are exactly (7.22), (7.23) (worst case (2) of
Example 1), and for n = m = 1 test 1 is (7.13); the tests check this.

Numerical rank test (the scale-aware tolerance): a set S of rows is accepted
as independent iff

.. math::  \\sigma_{\\min}\\big(D^{-1} S\\big) > \\mathrm{rtol}, \\qquad D = \\mathrm{diag}(\\|s_i\\|_2),

the smallest singular value of the row-normalised stack (rows of y and u may
have any units or size). For unit rows :math:`0 \\le \\sigma_{\\min} \\le 1`; it
is zero exactly when every maximal minor vanishes (Theorem 7.1) and it is
the 2-norm distance of :math:`D^{-1}S` to the nearest rank-deficient
matrix, so a singular H is never accepted (all minors are tested at once,
which contains the single-minor test of Note 3).

The candidates (7.28), (7.29): with the bound
:math:`|\\hat b_1\\delta| \\le 0.05|y^*|` (or 0.05 when y* = 0) (7.28),
i.e. :math:`|\\delta| \\le \\delta_{\\max}`, the first try is the zero-mean
compensation :math:`\\delta_0 = -\\frac{1}{r}\\sum_{\\text{window}}\\delta`
(r = rows still to collect, so the window mean of delta returns to zero
(7.29); 0 when nothing was modified), then
:math:`\\pm\\delta_{\\max}, \\pm\\delta_{\\max}/2, \\pm 3\\delta_{\\max}/4,
\\pm\\delta_{\\max}/4, \\dots`, the sign that brings the window sum back to
zero first. By Note 4 only finitely many u make a minor vanish, so a few
tries suffice, unless the bound (7.28) is too small next to the regressor
(|y*| is the wrong scale when the loop is far from the reference: a bad
theta_hat(0) can make y grow geometrically, and consecutive rows become
nearly proportional). Then, with ``escalate=True`` (default), the same
fractions of :math:`\\mathrm{fraction}\\cdot\\|h(k-1)\\|` are tried, beyond
(7.28), and the event says so. If the free element u(k-1) cannot change the
rank at all, the best candidate is used, an ``independence-failed`` event is
recorded and, if the row is dependent, it is skipped (the window takes one
more step). Every delta != 0 is an ``input-modified`` event.

Restarting windows (Fig. 7.1)
-----------------------------
``restart="on-change"`` (default): after a window identifies theta, the
estimator monitors e(k); inputs are no longer modified (the estimate explains
the data). When :math:`|e(k)| > \\mathrm{change\\_tol}\\,(|y(k)| +
\\|h(k-1)\\|\\,\\|\\hat\\theta(k-1)\\|)` (a parameter change; event
``change-detected``) a new window starts **with that row**, so a jump such
as k = 230 of (7.30)/(7.31) is identified again n + m steps later.
``restart="continuous"``: windows follow each other for ever (the literal
repeated multistep algorithm), each with its own input shaping; a detected
change discards the rows of the current window collected before it.

The flow chart of Fig. 7.1 survives only as its caption, so the restart
rule is an assumption (named here and in ``config()``). ``on-change`` is the
default because it is the reading under which the text's claims hold as
stated; measured with the one-step-ahead law and the (3.40) square wave as
reference (also an assumption: the thesis does not give the reference of
Figs. 7.2-7.5), noise-free:

* (7.30): theta_hat exact (error 0) at k = 2 and again at k = 232; |y - y*|
  < 1e-6 for 3 <= k <= 230 and for k >= 233 (3e-16), no input modification;
* (7.31): exact (5e-15) at k = 4 and again (2e-13) at k = 234; |y - y*| <
  1e-6 for 5 <= k <= 230 and k >= 235 (7e-13), no input modification;
* ``continuous``: the same identification times, but in the steady state of
  the square wave consecutive rows are dependent, so inputs are modified in
  most windows (95 and 91 events in 400 steps) and |y - y*| reaches 5 % of
  |y*| at those steps (median 0).

Events raised inside :meth:`update` (``change-detected``, ``row-dependent``,
``window-singular``) are returned with the update (``EstimatorUpdate.events``)
and recorded by the closed loop at their step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dualopt.elementwise import (anyof, clip, column, columns_from, entry, land, lnot, lor, ncols, row, rowdot,
                                 set_column, set_entry, stacked_any, stacked_block, stacked_count, stacked_entry,
                                 stacked_index, stacked_left, stacked_rows, stacked_set_entry, stacked_work,
                                 unstack, where)
from dualopt.errors import ConfigError
from dualopt.estimators import Estimator, EstimatorState, EstimatorUpdate
from dualopt.registry import register_estimator
from dualopt.result import Event
from dualopt.validate import finite_number

RESTART_MODES = ("on-change", "continuous")


# --------------------------------------------------------------- elementwise cores (both engines)
# Written with the primitives of :mod:`dualopt.elementwise`: the numpy engine runs them on ``(R, ...)`` arrays, the
# compiled engine (:mod:`dualopt.compiled`) on one run's. Two primitives are linear algebra of their own, with a
# scalar form there: :func:`svd_values` and :func:`solve_flagged`.
def svd_values(W):
    """Singular values of every run's matrix, largest first (``(R, L, q)`` -> ``(R, L)``).

    The full SVD (with U and V): numba's ``svd`` computes them too, and the same LAPACK path gives both
    engines the same bits (``compute_uv=False`` takes another path, which differs at round-off).
    """
    return np.linalg.svd(W)[1]


def solve_flagged(H, B):
    """``(X, ok)`` with :math:`H X = B` for every run (``(R, p, p)``, ``(R, p, q)``); where H is exactly
    singular ``ok`` is False and X is 0 (compiled: numba's ``solve`` of one system)."""
    return _solve_batch(H, B)


def margin_core(S, valid, L, p, W):
    """The rank margin of Theorem 7.1 of the rows ``S[:L]`` marked ``valid`` (see :func:`independence_margin`).

    ``S`` is ``(R, L, p)``, ``valid`` ``(R, L)`` (1.0 in the set, 0.0 not); ``W`` a work array
    ``(R, L, p + L)`` (every entry written): the row-normalised valid rows, and unit rows in extra columns
    for the others (their singular values are 1, not below the set's). Returns ``(R,)`` in [0, 1].

    The rows are normalised row-wise (:func:`dualopt.elementwise.stacked_block`): a batch normalises the L rows
    of its R runs as one stack of R L rows, the compiled engine one row after the other.
    """
    bad_row = column(valid, 0) > 2.0  # False
    for t in range(stacked_count(L)):
        x = stacked_block(S, L, t)
        v = stacked_left(valid, L, t) > 0.0
        ss = rowdot(x, x)  # ||s_t||^2: not finite where an entry is not (or where it overflows)
        norm = np.sqrt(ss)
        good = land(land(v, np.isfinite(ss)), norm > 0.0)
        bad_row = lor(bad_row, stacked_any(land(v, lnot(good)), L))  # a zero or non-finite row of the set
        d = where(good, norm, 1.0)
        for i in range(p):  # D^{-1} S
            stacked_set_entry(W, L, t, i, where(good, stacked_entry(S, L, t, i) / d, 0.0))
        for i in range(L):
            stacked_set_entry(W, L, t, p + i, 0.0 * d)
    for q in range(L):  # the rows outside the set: a unit row each, in its own extra column
        set_entry(W, q, p + q, where(column(valid, q) > 0.0, 0.0, 1.0))
    sv = svd_values(W)
    return where(bad_row, 0.0, column(sv, L - 1))


def independence_margin(rows, valid=None) -> np.ndarray:
    """Smallest singular value of the row-normalised stack of the valid rows.

    .. math::  \\mu(S) = \\sigma_{\\min}(D^{-1}S), \\quad D = \\mathrm{diag}(\\|s_i\\|_2)

    Theorem 7.1: the rows are linearly independent iff some maximal minor is
    nonzero iff :math:`\\mu(S) > 0`; :func:`independent` accepts
    :math:`\\mu > \\mathrm{rtol}`. Computed by :func:`margin_core`.

    Parameters
    ----------
    rows : array (..., L, p)
        Stacked rows (leading batch axes allowed).
    valid : array (..., L) of bool, optional
        Which rows belong to the set (the others are ignored); all by default.

    Returns
    -------
    ndarray (...)
        In [0, 1]: 1 for an empty set or one nonzero row, 0 when a valid row
        is zero or non-finite or when there are more valid rows than columns.
    """
    rows = np.asarray(rows, dtype=float)
    L, p = rows.shape[-2:]
    lead = rows.shape[:-2]
    valid = np.ones(rows.shape[:-1], bool) if valid is None else np.broadcast_to(np.asarray(valid, bool),
                                                                                  rows.shape[:-1])
    S = rows.reshape((-1, L, p))
    with np.errstate(all="ignore"):
        out = margin_core(S, valid.reshape((-1, L)).astype(float), L, p, np.empty((S.shape[0], L, p + L)))
    return np.asarray(out).reshape(lead)


def independent(rows, valid=None, rtol: float = 1e-6) -> np.ndarray:
    """The on-line independence test of section 7.3: ``independence_margin > rtol``."""
    return independence_margin(rows, valid) > rtol


def window_gains(H) -> np.ndarray:
    """The gains K(i) of (7.20) as columns: solves :math:`H K = I`.

    For inspection (tests of (7.9), (7.14)); the estimator itself only solves
    :math:`H d = E`. ``H`` is ``(..., p, p)``; returns ``(..., p, p)`` with
    ``K[..., :, i]`` the gain of row i.
    """
    H = np.asarray(H, dtype=float)
    eye = np.broadcast_to(np.eye(H.shape[-1]), H.shape)
    return np.linalg.solve(H, eye)  # (7.20): H K(i) = unit vector i


def error_system(H, K=None) -> np.ndarray:
    """The multistep parameter-error matrix :math:`A = \\prod_i [I - K(i)h^T(i)]` (7.6), (7.17).

    Zero for the gains (7.20) (the argument of (7.14)).
    """
    H = np.asarray(H, dtype=float)
    K = window_gains(H) if K is None else np.asarray(K, float)
    p = H.shape[-1]
    A = np.broadcast_to(np.eye(p), H.shape).copy()
    for i in range(p):  # B(k-1) first, A = B(last) ... B(first)
        B = np.eye(p) - np.einsum("...i,...j->...ij", K[..., :, i], H[..., i, :])  # (7.3)
        A = B @ A
    return A


# --------------------------------------------------------------- estimator
@dataclass
class ErrorFreeState(EstimatorState):
    """theta_hat (R, p) plus the open window of every run.

    Attributes
    ----------
    rows : (R, p, p)
        Regressors h collected in the current window (first ``count`` rows).
    ys : (R, p)
        The outputs they produced.
    count : (R,) int
        Rows collected so far.
    identified : (R,) bool
        theta_hat came from a complete window and has explained every output
        since (|e| below the change tolerance).
    delta_sum : (R,)
        Sum of the input modifications of the window's rows (7.29).
    windows : (R,) int
        Windows completed.
    """

    # None only as dataclass defaults (they follow P's default); init() sets every one
    rows: np.ndarray = None  # type: ignore[assignment]
    ys: np.ndarray = None  # type: ignore[assignment]
    count: np.ndarray = None  # type: ignore[assignment]
    identified: np.ndarray = None  # type: ignore[assignment]
    delta_sum: np.ndarray = None  # type: ignore[assignment]
    windows: np.ndarray = None  # type: ignore[assignment]


def _fractions(T: int) -> np.ndarray:
    """Signed fractions of delta_max for tries 2..T: +1, -1, +1/2, -1/2, +3/4, -3/4, +1/4, ..."""
    mags = [1.0, 0.5, 0.75, 0.25]
    level = 8
    while len(mags) * 2 < T:
        mags += [j / level for j in range(level - 1, 0, -2)]
        level *= 2
    out = []
    for mg in mags:
        out += [mg, -mg]
    return np.array(out[: max(T - 1, 0)])


def _load_rows(rows, count, p, S, V):
    """The window's p rows into the first p rows of ``S`` and which of them are collected (the first ``count``)
    into ``V``: a batch copies the p rows of its R runs as one stack (:func:`dualopt.elementwise.stacked_block`)."""
    for t in range(stacked_count(p)):
        for i in range(p):
            stacked_set_entry(S, p, t, i, stacked_entry(rows, p, t, i))
        unstack(V, p, t, where(stacked_rows(count, p) > stacked_index(count, p, t), 1.0, 0.0))


def _load_window(rows, count, p, S1, V1, S2, V2):
    """The window's rows into the first p rows of the stacks ``S1`` ((R, p+1, p)) and ``S2`` ((R, p+2, p)), and
    which of them are collected (``count`` of them) into ``V1``, ``V2``; the rows after them are always in the set."""
    _load_rows(rows, count, p, S1, V1)
    _load_rows(rows, count, p, S2, V2)
    set_column(V1, p, 1.0 + 0.0 * column(V1, 0))
    set_column(V2, p, 1.0 + 0.0 * column(V1, 0))
    set_column(V2, p + 1, 1.0 + 0.0 * column(V1, 0))


def try_margins(ut, th, z, n, m, count, S1, V1, W1, S2, V2, W2):
    """``(margin_now, margin_next)`` of the try ``u(k-1) = ut`` (the window loaded by :func:`_load_window`).

    ``margin_now``: the window's rows plus h(k-1) (Theorem 7.1, (7.22)); ``margin_next``: the better of
    the look-ahead margins (7.23)/(7.27) -- the next row h(k) = [y_hat(k), y(k-1).., 0, u(k-1)..] with
    :math:`\\hat y(k) = h^T(k-1)\\hat\\theta(k-1)` (7.26), or the direction of the free u(k) -- and
    ``inf`` where this row completes the window.
    """
    p = n + m
    for i in range(n):  # h(k-1) = [y(k-1)..y(k-n), u(k-1), u(k-2)..]
        set_entry(S1, p, i, column(z, i))
    set_entry(S1, p, n, ut)
    for i in range(m - 1):
        set_entry(S1, p, n + 1 + i, column(z, n + i))
    m_now = margin_core(S1, V1, p + 1, p, W1)
    for i in range(p):
        set_entry(S2, p, i, entry(S1, p, i))
    y_hat = rowdot(row(S1, p), th)  # (7.26)
    set_entry(S2, p + 1, 0, y_hat)  # h(k) with u(k) = 0 (7.23)
    for i in range(1, n):
        set_entry(S2, p + 1, i, column(z, i - 1))
    set_entry(S2, p + 1, n, 0.0 * ut)
    for i in range(1, m):
        set_entry(S2, p + 1, n + i, ut if i == 1 else column(z, n + i - 2))
    m_a = margin_core(S2, V2, p + 2, p, W2)
    for i in range(p):  # the direction of the free element u(k)
        set_entry(S2, p + 1, i, 1.0 + 0.0 * ut if i == n else 0.0 * ut)
    m_b = margin_core(S2, V2, p + 2, p, W2)
    return m_now, where(count + 1 >= p, np.inf, np.maximum(m_a, m_b))


def tries_margins(u, cand, t0, T, th, z, n, m, rows, count, mnow, mnext, S1, V1, W1, S2, V2, W2):
    """The margins (:func:`try_margins`) of the T tries ``u + cand[:, t0 + t]`` (t < T) into the columns
    ``t0 .. t0 + T - 1`` of ``mnow``, ``mnext``.

    A batch computes the R T tries as one stacked batch of R T runs (:func:`dualopt.elementwise.stacked_rows`:
    it uses R T rows of the work arrays, made for at least that), the compiled engine one try after the other.
    """
    p = n + m
    S1, V1, W1 = stacked_work(S1, count, T), stacked_work(V1, count, T), stacked_work(W1, count, T)
    S2, V2, W2 = stacked_work(S2, count, T), stacked_work(V2, count, T), stacked_work(W2, count, T)
    th_s, z_s, count_s = stacked_rows(th, T), stacked_rows(z, T), stacked_rows(count, T)
    _load_window(stacked_rows(rows, T), count_s, p, S1, V1, S2, V2)
    c_t, mnow_t, mnext_t = columns_from(cand, t0), columns_from(mnow, t0), columns_from(mnext, t0)
    for t in range(stacked_count(T)):
        a, b = try_margins(stacked_rows(u, T) + stacked_left(c_t, T, t), th_s, z_s, n, m, count_s, S1, V1, W1, S2,
                           V2, W2)
        unstack(mnow_t, T, t, a)
        unstack(mnext_t, T, t, b)


def shape_core(u, excite, th, z, y_ref, n, m, rows, count, delta_sum, rtol, fr, fraction, b1_min, escalate,
               cand, beyond_t, mnow, mnext, S1, V1, W1, S2, V2, W2):
    """The input shaping of section 7.3: u(k-1) = u_c + delta (7.25), the first try that passes.

    The tries (7.28), (7.29): the zero-mean compensation, then ``fr`` (:func:`_fractions`) times
    delta_max, then (``escalate``) the same fractions of ``fraction * |h(k-1)|``. The first try whose
    row is independent with a passing look-ahead is taken, else the first independent one, else the
    one of largest margin (first of ties). The tries after the first are computed only where the first
    does not pass (a batch: for all its runs when any of its shaped runs needs them), which gives the same
    choice. ``excite`` marks the runs shaped (delta = 0 elsewhere). ``cand``, ``beyond_t``, ``mnow``,
    ``mnext`` are work arrays of T columns, the others those of :func:`tries_margins`.

    Returns ``(u, delta, choice, found_ok, found_now, margin, lookahead, beyond, delta_max, T)``: the
    input, its delta, the chosen try (0-based) and its margins, whether it lies beyond (7.28), the
    largest |delta| of the tries within (7.28) and the number of tries.
    """
    p = n + m
    b1 = column(th, n)
    bound = where(y_ref != 0, fraction * np.abs(y_ref), fraction)  # (7.28)
    d_max = bound / np.maximum(np.abs(b1), b1_min)  # |b1_hat delta| <= bound
    remaining = np.maximum(p - count, 1)
    comp = clip(-delta_sum / remaining, -d_max, d_max)  # (7.29): window mean of delta -> 0
    sign = where(delta_sum > 0, -1.0, 1.0)
    d_esc = np.maximum(fraction * np.sqrt(rowdot(z, z) + u * u), d_max)  # beyond (7.28): fraction |h(k-1)|
    n_fr = fr.shape[0]
    T = 1 + n_fr + (n_fr if escalate else 0)
    d_728 = np.abs(comp)
    set_column(cand, 0, comp)
    set_column(beyond_t, 0, 0.0 * comp)
    for t in range(1, T):
        if t <= n_fr:
            d = sign * fr[t - 1] * d_max
            d_728 = np.maximum(d_728, np.abs(d))
            set_column(beyond_t, t, 0.0 * d)
        else:
            d = sign * fr[t - 1 - n_fr] * d_esc
            set_column(beyond_t, t, where(d_esc > d_max, 1.0, 0.0))
        set_column(cand, t, d)
    # the first try, then the others only where it does not pass (none of them could be chosen then): the choice
    # is the one the T tries give, at the cost of one try in the common case
    tries_margins(u, cand, 0, 1, th, z, n, m, rows, count, mnow, mnext, S1, V1, W1, S2, V2, W2)
    tried = 1
    if T > 1 and anyof(land(excite, lnot(land(column(mnow, 0) > rtol, column(mnext, 0) > rtol)))):
        tries_margins(u, cand, 1, T - 1, th, z, n, m, rows, count, mnow, mnext, S1, V1, W1, S2, V2, W2)
        tried = T
    found_ok = land(excite, False)
    found_now = land(excite, False)
    c_ok, c_now, c_b = 0 * count, 0 * count, 0 * count
    best = 0.0 * u - np.inf
    for t in range(tried):
        m_now = column(mnow, t)
        ok_now = m_now > rtol
        ok = land(ok_now, column(mnext, t) > rtol)
        c_ok = where(land(ok, lnot(found_ok)), t, c_ok)  # the first try that passes both tests
        found_ok = lor(found_ok, ok)
        c_now = where(land(ok_now, lnot(found_now)), t, c_now)  # the first independent one
        found_now = lor(found_now, ok_now)
        take = m_now > best  # the largest margin, first of ties
        c_b = where(take, t, c_b)
        best = where(take, m_now, best)
    choice = where(found_ok, c_ok, where(found_now, c_now, c_b))
    delta = 0.0 * u
    margin = 0.0 * u
    lookahead = 0.0 * u
    beyond = land(excite, False)
    for t in range(tried):
        at = choice == t
        delta = where(land(excite, at), column(cand, t), delta)
        margin = where(at, column(mnow, t), margin)
        lookahead = where(at, column(mnext, t), lookahead)
        beyond = lor(beyond, land(at, column(beyond_t, t) > 0.0))
    return u + delta, delta, choice, found_ok, found_now, margin, lookahead, beyond, d_728, T


def update_core(h, y, th, act, delta, rows, ys, count, identified, delta_sum, windows, on_change, change_tol, rtol,
                S1, V1, W1, Hw, B, th_new, K):
    """One step of the multistep estimator: collect the row h(k-1), y(k); at a window end (7.20)-(7.21).

    Updates ``rows``, ``ys`` (the window) and writes ``th_new``, ``K`` in place. ``act`` marks the runs
    updated (the others keep their state). Returns ``(e, eta, count, identified, delta_sum, windows,
    change, dependent, singular, scale, margin, dropped)``: the new counters and the flags of the events
    ``change-detected`` (with the scale and the rows dropped), ``row-dependent`` (with the row's margin)
    and ``window-singular``.
    """
    p = ncols(h)
    e = y - rowdot(h, th)  # (7.1), (7.2)
    scale = np.abs(y) + np.sqrt(rowdot(h, h)) * np.sqrt(rowdot(th, th))
    big = lnot(np.abs(e) <= change_tol * scale)  # NaN counts as a change
    change = land(land(act, identified), big)
    dropped = count
    identified = land(identified, lnot(change))
    count = where(change, 0, count)
    delta_sum = where(change, 0.0, delta_sum)
    collect = land(act, lnot(identified)) if on_change else act
    _load_rows(rows, count, p, S1, V1)
    for i in range(p):
        set_entry(S1, p, i, column(h, i))
    set_column(V1, p, 1.0 + 0.0 * y)
    margin = margin_core(S1, V1, p + 1, p, W1)
    accept = land(land(collect, margin > rtol), np.isfinite(y))
    dependent = land(collect, lnot(accept))
    slot = stacked_rows(where(accept, count, -1), p)  # the window row h(k-1), y(k) go to (-1: none)
    for t in range(stacked_count(p)):  # a batch: the p rows of its R runs as one stack
        at = slot == stacked_index(count, p, t)
        for i in range(p):
            stacked_set_entry(rows, p, t, i, where(at, stacked_rows(column(h, i), p), stacked_entry(rows, p, t, i)))
        unstack(ys, p, t, where(at, stacked_rows(y, p), stacked_left(ys, p, t)))
    count = where(accept, count + 1, count)
    delta_sum = where(accept, delta_sum + delta, delta_sum)
    done = land(accept, count == p)
    # (7.20), (7.21): H d = E (E_i the error of row i against theta_hat(k-2)) and H K = eps_p, one solve
    done_s, th_s = stacked_rows(done, p), stacked_rows(th, p)
    for t in range(stacked_count(p)):
        j = stacked_index(count, p, t)  # the row of each stacked entry
        E = stacked_left(ys, p, t) - rowdot(stacked_block(rows, p, t), th_s)
        stacked_set_entry(B, p, t, 0, where(done_s, E, 0.0))
        stacked_set_entry(B, p, t, 1, where(j == p - 1, 1.0, 0.0))
        for i in range(p):
            stacked_set_entry(Hw, p, t, i, where(done_s, stacked_entry(rows, p, t, i), where(j == i, 1.0, 0.0)))
    sol, ok = solve_flagged(Hw, B)
    fin = ok
    for i in range(p):
        fin = land(fin, land(np.isfinite(entry(sol, i, 0)), np.isfinite(entry(sol, i, 1))))
    good = land(done, fin)
    for i in range(p):
        set_column(th_new, i, where(good, column(th, i) + entry(sol, i, 0), column(th, i)))  # (7.21)
        set_column(K, i, where(good, entry(sol, i, 1), 0.0))  # (7.20): K of the last row
    identified = lor(identified, good)
    windows = where(good, windows + 1, windows)
    count = where(done, 0, count)
    delta_sum = where(done, 0.0, delta_sum)
    eta = y - rowdot(h, th_new)  # (3.18)
    return e, eta, count, identified, delta_sum, windows, change, dependent, land(done, lnot(fin)), scale, margin, \
        dropped


#: the elementwise definitions above, compiled for scalars by :mod:`dualopt.compiled` (``svd_values`` and
#: ``solve_flagged`` get scalar forms there)
ELEMENTWISE = ("margin_core", "_load_rows", "_load_window", "try_margins", "tries_margins", "shape_core", "update_core")


# --------------------------------------------------------------- the events (texts written once, both engines)
def shape_events(k: int, r: int, u_c, delta, choice, found_ok, found_now, margin, lookahead, window_row, delta_max,
                 window_delta_sum, beyond, T: int, rtol: float) -> list[Event]:
    """The events of one run's input shaping: ``independence-failed`` (no try passed) and ``input-modified``."""
    c = int(choice)
    delta = float(delta)
    data = {"u_c": float(u_c), "delta": delta, "u": float(u_c) + delta, "tries": (c + 1) if found_ok else T,
            "margin": float(margin), "lookahead_margin": float(lookahead) if np.isfinite(lookahead) else None,
            "window_row": int(window_row), "delta_max_7_28": float(delta_max),
            "window_delta_sum": float(window_delta_sum), "rtol": rtol, "beyond_7_28": bool(beyond)}
    events = []
    if not found_ok:
        what = ("look-ahead (7.23) failed, row independent" if found_now
                else "row dependent for every try: it will be skipped")
        events.append(Event(k, r, "independence-failed", f"no input in {T} tries passed the test of section 7.3 "
                                                         f"({what}); used delta = {delta:.3g}", data))
    if delta != 0:
        why = "zero-mean compensation (7.29)" if c == 0 else f"rank test (Theorem 7.1, (7.22)-(7.23)), try {c + 1}"
        if beyond:
            why += "; no input within the 5 % rule (7.28) passed, so |delta| <= fraction * |h| was used (escalate=True)"
        events.append(Event(k, r, "input-modified", f"u({k - 1}) = u_c + delta (7.25), delta = {delta:.4g}: {why}",
                            data))
    return events


def change_event(k: int, r: int, e, scale, dropped, change_tol: float) -> Event:
    """``change-detected``: the a priori error of an identified run exceeds the change tolerance (Fig. 7.1)."""
    e, scale, dropped = float(e), float(scale), int(dropped)
    return Event(k, r, "change-detected", f"|e({k})| = {abs(e):.3g} > change_tol * scale ({change_tol:g} * "
                                          f"{scale:.3g}): new window from this row (Fig. 7.1)"
                 + (f", {dropped} earlier rows dropped" if dropped else ""),
                 {"e": e, "scale": scale, "dropped_rows": dropped})


def dependent_event(k: int, r: int, h, margin, window_rows, rtol: float) -> Event:
    """``row-dependent``: h(k-1) is dependent on the window's rows and is skipped."""
    return Event(k, r, "row-dependent", f"h({k - 1}) is dependent on the window's rows (margin {float(margin):.2e} <= "
                                        f"rtol {rtol:g}): row skipped, window continues",
                 {"h": [float(x) for x in h], "margin": float(margin), "window_rows": int(window_rows)})


def singular_event(k: int, r: int, H) -> Event:
    """``window-singular``: H_{n+m} could not be solved; theta_hat is held and a new window starts."""
    return Event(k, r, "window-singular", "H_{n+m} could not be solved (singular to working precision): "
                                          "theta_hat held, new window", {"H": np.asarray(H, float).tolist()})


@register_estimator("error-free")
class ErrorFreeEstimator(Estimator):
    """The (n+m)-step 'error-free' estimator of chapter 7, (7.19)-(7.29).

    .. math::  \\hat\\theta(k+n+m-2) = \\hat\\theta(k-2)
               + \\sum_{i=1}^{n+m} K(k-2+i)\\,e(k-1+i),\\quad
               H_{n+m}K(k-2+i) = \\epsilon_i   \\quad (7.20), (7.21)

    See the module docstring for the timing, the reported e/eta/K, the
    on-line test and the restart rule. Assumes noise-free data (chapter 7).

    Parameters
    ----------
    rtol : float
        Tolerance of the rank test: a set of rows is independent iff the
        smallest singular value of the row-normalised stack exceeds rtol,
        0 < rtol < 1.
    change_tol : float
        Relative threshold on |e(k)| that signals a parameter change and
        restarts a window (>= 0).
    restart : {"on-change", "continuous"}
        Window restart rule (Fig. 7.1), see the module docstring.
    max_tries : int
        Candidate inputs tried per step (>= 1; the first is u_c plus the
        zero-mean compensation).
    fraction : float
        The 5 % rule (7.28): :math:`|\\hat b_1\\delta| \\le` fraction |y*|
        (fraction itself when y* = 0); 0 < fraction <= 1.
    b1_min : float
        Floor on |b1_hat| when converting (7.28) into a bound on delta (> 0).
    escalate : bool
        When no input within (7.28) passes the test (the loop is far from
        y*, e.g. growing geometrically from a bad theta_hat(0), so that 5 %
        of |y*| is nothing next to |h|), also try
        :math:`|\\delta| \\le` fraction :math:`\\|h(k-1)\\|` (an extension, marked
        in the event). False keeps the thesis's bound strictly; dependent rows
        are then skipped.
    """

    name = "error-free"
    #: the window (7.20)-(7.21) solves for all p parameters from p independent rows; holding some at known
    #: values would need a reduced window (p_f rows of the free columns) and a reduced on-line test
    supports_known = False

    def __init__(self, rtol: float = 1e-6, change_tol: float = 1e-8, restart: str = "on-change",
                 max_tries: int = 9, fraction: float = 0.05, b1_min: float = 1e-6, escalate: bool = True):
        self.rtol = finite_number(rtol, "rtol")
        if not 0 < self.rtol < 1:
            raise ConfigError("rtol", f"must satisfy 0 < rtol < 1 (row-normalised singular values are <= 1), "
                                      f"got {self.rtol}")
        self.change_tol = finite_number(change_tol, "change_tol")
        if self.change_tol < 0:
            raise ConfigError("change_tol", f"must be >= 0, got {self.change_tol}")
        if restart not in RESTART_MODES:
            raise ConfigError("restart", f"must be one of {', '.join(RESTART_MODES)}, got {restart!r}")
        self.restart = restart
        if isinstance(max_tries, bool) or not isinstance(max_tries, (int, np.integer)) or max_tries < 1:
            raise ConfigError("max_tries", f"must be an integer >= 1, got {max_tries!r}")
        self.max_tries = int(max_tries)
        self.fraction = finite_number(fraction, "fraction")
        if not 0 < self.fraction <= 1:
            raise ConfigError("fraction", f"must satisfy 0 < fraction <= 1 (7.28), got {self.fraction}")
        self.b1_min = finite_number(b1_min, "b1_min")
        if self.b1_min <= 0:
            raise ConfigError("b1_min", f"must be > 0, got {self.b1_min}")
        if not isinstance(escalate, (bool, np.bool_)):
            raise ConfigError("escalate", f"must be true or false, got {escalate!r}")
        self.escalate = bool(escalate)
        self._live: ErrorFreeState | None = None
        self._pending_delta: tuple[int, np.ndarray] | None = None

    # ------------------------------------------------------------- state
    def init(self, theta0) -> ErrorFreeState:
        base = super().init(theta0)
        R, p = base.theta_hat.shape
        st = ErrorFreeState(theta_hat=base.theta_hat, rows=np.zeros((R, p, p)), ys=np.zeros((R, p)),
                            count=np.zeros(R, int), identified=np.zeros(R, bool), delta_sum=np.zeros(R),
                            windows=np.zeros(R, int))
        self._live = st
        self._pending_delta = None
        return st

    def _excites(self, st: ErrorFreeState) -> np.ndarray:
        """Runs whose window is open and whose input is shaped."""
        if self.restart == "on-change":
            return ~st.identified
        return np.ones(st.count.shape, bool)

    # ------------------------------------------------------ input shaping
    def _work(self, R: int, p: int) -> tuple:
        """The work arrays of :func:`try_margins` for R runs: S1, V1, W1, S2, V2, W2."""
        return (np.zeros((R, p + 1, p)), np.zeros((R, p + 1)), np.zeros((R, p + 1, 2 * p + 1)),
                np.zeros((R, p + 2, p)), np.zeros((R, p + 2)), np.zeros((R, p + 2, 2 * p + 2)))

    def margins(self, ctx, u_try: np.ndarray, st: ErrorFreeState):
        """Rank and look-ahead margins for candidate inputs ``u_try (R, T)`` (:func:`tries_margins`).

        Returns ``(margin_now, margin_next)`` of shape (R, T): the independence
        margin of the window rows plus h(k-1) (Theorem 7.1), and the best of
        the two look-ahead margins (next row with u(k) = 0, or the u(k)
        direction; (7.23)/(7.27)); ``inf`` where this row completes the window.
        """
        R, p = st.theta_hat.shape
        u_try = np.asarray(u_try, float)
        T = u_try.shape[1]
        out = np.empty((2, R, T))
        with np.errstate(all="ignore"):
            tries_margins(np.zeros(R), u_try, 0, T, ctx.theta_hat, ctx.z, ctx.n, ctx.m, st.rows, st.count, out[0],
                          out[1], *self._work(R * T, p))
        return out[0], out[1]

    def shape_input(self, ctx, u):
        """Choose u(k-1) = u_c(k-1) + delta(k-1) (7.25) so that the window stays independent (:func:`shape_core`).

        Returns ``(u, events)``.
        """
        events: list[Event] = []
        st = self._live
        u = np.broadcast_to(np.asarray(u, dtype=float), (ctx.R,)).copy()
        if st is None or st.theta_hat.shape != np.shape(ctx.theta_hat):
            self._pending_delta = None
            return u, events
        R, p = st.theta_hat.shape
        excite = np.asarray(ctx.active, bool) & self._excites(st) & np.isfinite(u)
        delta = np.zeros(R)
        if np.any(excite):
            fr = _fractions(self.max_tries)
            T = 1 + fr.size * (2 if self.escalate else 1)
            with np.errstate(all="ignore"):
                (u_new, delta, choice, found_ok, found_now, margin, lookahead, beyond, d_728, T) = shape_core(
                    u, excite, ctx.theta_hat, ctx.z, np.asarray(ctx.y_ref, float), ctx.n, ctx.m, st.rows, st.count,
                    st.delta_sum, self.rtol, fr, self.fraction, self.b1_min, self.escalate, *np.zeros((4, R, T)),
                    *self._work(R * T, p))
            for r in np.flatnonzero(excite & (~found_ok | (delta != 0))):
                events += shape_events(ctx.k, int(r), u[r], delta[r], choice[r], bool(found_ok[r]),
                                       bool(found_now[r]), margin[r], lookahead[r], st.count[r] + 1, d_728[r],
                                       st.delta_sum[r] + delta[r], bool(beyond[r]), T, self.rtol)
        self._pending_delta = (ctx.k, delta)
        return u + delta, events

    # ------------------------------------------------------------ update
    def gain(self, state, h):  # pragma: no cover - the multistep update does not use a one-step gain
        raise NotImplementedError("the error-free estimator updates once per window; see update()")

    def update(self, state: ErrorFreeState, h, y, active=None, k: int | None = None) -> EstimatorUpdate:  # type: ignore[override]
        """Collect the row h(k-1), y(k); at a window end apply (7.20)-(7.21) (:func:`update_core`).

        Runs with ``active=False`` keep their state. See the module docstring
        for what e, eta and K mean between window ends.
        """
        h = np.asarray(h, dtype=float)
        y = np.asarray(y, dtype=float)
        th = state.theta_hat
        if h.shape != th.shape:
            raise ConfigError("h", f"regressor shape {h.shape} does not match theta_hat {th.shape}")
        R, p = th.shape
        act = np.ones(R, bool) if active is None else np.asarray(active, bool)
        kk = -1 if k is None else int(k)
        delta = np.zeros(R)
        if self._pending_delta is not None and self._pending_delta[0] == k:
            delta = self._pending_delta[1]
        self._pending_delta = None
        rows, ys = state.rows.copy(), state.ys.copy()
        th_new, K = np.empty((R, p)), np.empty((R, p))
        work = self._work(R, p)
        with np.errstate(all="ignore"):
            (e, eta, count, identified, delta_sum, windows, change, dependent, singular, scale, margin,
             dropped) = update_core(h, y, th, act, delta, rows, ys, state.count, state.identified, state.delta_sum,
                                    state.windows, self.restart == "on-change", self.change_tol, self.rtol,
                                    work[0], work[1], work[2], np.zeros((R, p, p)), np.zeros((R, p, 2)), th_new, K)
        events: list[Event] = [change_event(kk, int(r), e[r], scale[r], dropped[r], self.change_tol)
                               for r in np.flatnonzero(change)]
        events += [dependent_event(kk, int(r), h[r], margin[r], count[r], self.rtol) for r in np.flatnonzero(dependent)]
        events += [singular_event(kk, int(r), rows[r]) for r in np.flatnonzero(singular)]
        new = ErrorFreeState(theta_hat=th_new, rows=rows, ys=ys, count=np.asarray(count, int),
                             identified=np.asarray(identified, bool), delta_sum=np.asarray(delta_sum, float),
                             windows=np.asarray(windows, int))
        self._live = new
        return EstimatorUpdate(new, e, eta, K, events)

    def config(self) -> dict:
        return {"name": self.name, "rtol": self.rtol, "change_tol": self.change_tol, "restart": self.restart,
                "max_tries": self.max_tries, "fraction": self.fraction, "b1_min": self.b1_min,
                "escalate": self.escalate}


def _solve_batch(H: np.ndarray, rhs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.linalg.solve`` over a batch; runs whose matrix is exactly singular get ``ok = False``."""
    try:
        return np.linalg.solve(H, rhs), np.ones(H.shape[0], bool)
    except np.linalg.LinAlgError:
        sol = np.zeros_like(rhs)
        ok = np.ones(H.shape[0], bool)
        for i in range(H.shape[0]):  # rare fallback: find the singular ones
            try:
                sol[i] = np.linalg.solve(H[i], rhs[i])
            except np.linalg.LinAlgError:
                ok[i] = False
        return sol, ok
