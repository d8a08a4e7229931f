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

from dualopt.errors import ConfigError
from dualopt.estimators import Estimator, EstimatorState, EstimatorUpdate
from dualopt.registry import register_estimator
from dualopt.result import Event
from dualopt.validate import finite_number

RESTART_MODES = ("on-change", "continuous")


# --------------------------------------------------------------- rank test
def independence_margin(rows, valid=None) -> np.ndarray:
    """Smallest singular value of the row-normalised stack of the valid rows.

    .. math::  \\mu(S) = \\sigma_{\\min}(D^{-1}S), \\quad D = \\mathrm{diag}(\\|s_i\\|_2)

    Theorem 7.1: the rows are linearly independent iff some maximal minor is
    nonzero iff :math:`\\mu(S) > 0`; :func:`independent` accepts
    :math:`\\mu > \\mathrm{rtol}`.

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
    valid = np.ones(rows.shape[:-1], bool) if valid is None else np.broadcast_to(np.asarray(valid, bool),
                                                                                  rows.shape[:-1])
    finite = np.all(np.isfinite(rows), axis=-1)
    norms = np.linalg.norm(np.where(finite[..., None], rows, 0.0), axis=-1)
    good = valid & finite & (norms > 0)
    bad_row = np.any(valid & ~good, axis=-1)
    scaled = np.where(good[..., None], np.where(finite[..., None], rows, 0.0)
                      / np.where(good, norms, 1.0)[..., None], 0.0)
    # Rows outside the set become orthogonal unit vectors in extra columns:
    # their singular values are 1 >= sigma_min of the unit rows of the set.
    pad = np.zeros(rows.shape[:-2] + (L, L))
    idx = np.arange(L)
    pad[..., idx, idx] = (~valid).astype(float)
    s = np.linalg.svd(np.concatenate([scaled, pad], axis=-1), compute_uv=False)
    return np.where(bad_row, 0.0, s[..., -1])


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
    def candidates(self, ctx, u_c: np.ndarray, st: ErrorFreeState) -> tuple[np.ndarray, np.ndarray]:
        """Candidate modifications delta (R, T) of (7.25) and which of them exceed (7.28).

        The first ``max_tries`` respect (7.28), the first of them being the
        zero-mean compensation (7.29); with ``escalate`` ``max_tries - 1``
        more follow, bounded by ``fraction`` times the norm of the regressor
        h(k-1) built with u_c (used only when none of the first passes).
        """
        n, p = ctx.n, st.theta_hat.shape[1]
        b1 = ctx.theta_hat[:, n]
        y_ref = np.asarray(ctx.y_ref, float)
        bound = np.where(y_ref != 0, self.fraction * np.abs(y_ref), self.fraction)  # (7.28)
        d_max = bound / np.maximum(np.abs(b1), self.b1_min)  # |b1_hat delta| <= bound
        remaining = np.maximum(p - st.count, 1)
        comp = np.clip(-st.delta_sum / remaining, -d_max, d_max)  # (7.29): window mean of delta -> 0
        sign = np.where(st.delta_sum > 0, -1.0, 1.0)
        fr = _fractions(self.max_tries)
        parts = [comp[:, None], sign[:, None] * fr[None, :] * d_max[:, None]]
        beyond = [np.zeros((ctx.R, 1 + fr.size), bool)]
        if self.escalate and fr.size:
            h_norm = np.sqrt(np.einsum("rp,rp->r", ctx.z, ctx.z) + u_c ** 2)
            d_esc = np.maximum(self.fraction * h_norm, d_max)
            parts.append(sign[:, None] * fr[None, :] * d_esc[:, None])
            beyond.append(np.broadcast_to((d_esc > d_max)[:, None], (ctx.R, fr.size)))
        return np.concatenate(parts, axis=1), np.concatenate(beyond, axis=1)

    def margins(self, ctx, u_try: np.ndarray, st: ErrorFreeState):
        """Rank and look-ahead margins for candidate inputs ``u_try (R, T)``.

        Returns ``(margin_now, margin_next)`` of shape (R, T): the independence
        margin of the window rows plus h(k-1) (Theorem 7.1), and the best of
        the two look-ahead margins (next row with u(k) = 0, or the u(k)
        direction; (7.23)/(7.27)); ``inf`` where this row completes the window.
        """
        n, m = ctx.n, ctx.m
        R, p = st.theta_hat.shape
        T = u_try.shape[1]
        z = np.broadcast_to(ctx.z[:, None, :], (R, T, p - 1))
        h = np.concatenate([z[..., :n], u_try[..., None], z[..., n:]], axis=-1)  # h(k-1) for each try
        win = np.broadcast_to(st.rows[:, None], (R, T, p, p))
        used = np.broadcast_to((np.arange(p)[None, :] < st.count[:, None])[:, None, :], (R, T, p))
        ones = np.ones((R, T, 1), bool)
        m_now = independence_margin(np.concatenate([win, h[..., None, :]], axis=-2),
                                    np.concatenate([used, ones], axis=-1))  # Theorem 7.1
        y_hat = np.einsum("rtp,rp->rt", h, ctx.theta_hat)  # (7.26): y*(k) + b1_hat delta
        y_next = np.concatenate([y_hat[..., None], z[..., : n - 1]], axis=-1)
        u_next = np.concatenate([np.zeros((R, T, 1)), u_try[..., None], z[..., n: n + m - 2]], axis=-1)[..., :m]
        h_next0 = np.concatenate([y_next, u_next], axis=-1)  # h(k) with u(k) = 0
        e_u = np.zeros((R, T, p))
        e_u[..., n] = 1.0  # direction of the free element u(k)
        valid2 = np.concatenate([used, ones, ones], axis=-1)
        base = np.concatenate([win, h[..., None, :]], axis=-2)
        m_a = independence_margin(np.concatenate([base, h_next0[..., None, :]], axis=-2), valid2)  # (7.23)
        m_b = independence_margin(np.concatenate([base, e_u[..., None, :]], axis=-2), valid2)
        last = (st.count + 1 >= p)[:, None]
        m_next = np.where(last, np.inf, np.maximum(m_a, m_b))
        return m_now, m_next

    def shape_input(self, ctx, u):
        """Choose u(k-1) = u_c(k-1) + delta(k-1) (7.25) so that the window stays independent.

        Returns ``(u, events)``.
        """
        events: list[Event] = []
        st = self._live
        u = np.broadcast_to(np.asarray(u, dtype=float), (ctx.R,)).copy()
        if st is None or st.theta_hat.shape != np.shape(ctx.theta_hat):
            self._pending_delta = None
            return u, events
        R = ctx.R
        excite = np.asarray(ctx.active, bool) & self._excites(st) & np.isfinite(u)
        delta = np.zeros(R)
        if np.any(excite):
            cand, beyond = self.candidates(ctx, u, st)
            u_try = u[:, None] + cand  # (7.25)
            m_now, m_next = self.margins(ctx, u_try, st)
            ok_now = m_now > self.rtol
            ok = ok_now & (m_next > self.rtol)
            T = cand.shape[1]
            first_ok = np.where(ok.any(axis=1), np.argmax(ok, axis=1), -1)
            first_now = np.where(ok_now.any(axis=1), np.argmax(ok_now, axis=1), -1)
            best_now = np.argmax(m_now, axis=1)
            choice = np.where(first_ok >= 0, first_ok, np.where(first_now >= 0, first_now, best_now))
            rr = np.arange(R)
            delta = np.where(excite, cand[rr, choice], 0.0)
            for r in np.flatnonzero(excite):
                c = int(choice[r])
                data = {"u_c": float(u[r]), "delta": float(delta[r]), "u": float(u[r] + delta[r]),
                        "tries": (c + 1) if first_ok[r] >= 0 else T, "margin": float(m_now[r, c]),
                        "lookahead_margin": float(m_next[r, c]) if np.isfinite(m_next[r, c]) else None,
                        "window_row": int(st.count[r]) + 1,
                        "delta_max_7_28": float(np.max(np.abs(cand[r, : self.max_tries]))),
                        "window_delta_sum": float(st.delta_sum[r] + delta[r]), "rtol": self.rtol,
                        "beyond_7_28": bool(beyond[r, c])}
                if first_ok[r] < 0:
                    what = ("look-ahead (7.23) failed, row independent" if first_now[r] >= 0
                            else "row dependent for every try: it will be skipped")
                    events.append(Event(ctx.k, int(r), "independence-failed",
                                        f"no input in {T} tries passed the test of section 7.3 ({what}); "
                                        f"used delta = {delta[r]:.3g}", data))
                if delta[r] != 0:
                    why = ("zero-mean compensation (7.29)" if c == 0 else
                           f"rank test (Theorem 7.1, (7.22)-(7.23)), try {c + 1}")
                    if beyond[r, c]:
                        why += ("; no input within the 5 % rule (7.28) passed, so |delta| <= fraction * |h| "
                                "was used (escalate=True)")
                    events.append(Event(ctx.k, int(r), "input-modified",
                                        f"u({ctx.k - 1}) = u_c + delta (7.25), delta = {delta[r]:.4g}: {why}", data))
        self._pending_delta = (ctx.k, delta)
        return u + delta, events

    # ------------------------------------------------------------ update
    def gain(self, state, h):  # pragma: no cover - the multistep update does not use a one-step gain
        raise NotImplementedError("the error-free estimator updates once per window; see update()")

    def update(self, state: ErrorFreeState, h, y, active=None, k: int | None = None) -> EstimatorUpdate:  # type: ignore[override]
        """Collect the row h(k-1), y(k); at a window end apply (7.20)-(7.21).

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

        e = y - np.einsum("rp,rp->r", h, th)  # (7.1), (7.2)
        rows, ys = state.rows.copy(), state.ys.copy()
        count, identified = state.count.copy(), state.identified.copy()
        delta_sum, windows = state.delta_sum.copy(), state.windows.copy()
        events: list[Event] = []

        scale = np.abs(y) + np.linalg.norm(h, axis=1) * np.linalg.norm(th, axis=1)
        big = ~(np.abs(e) <= self.change_tol * scale)  # NaN counts as a change
        change = act & identified & big
        for r in np.flatnonzero(change):
            events.append(Event(kk, int(r), "change-detected",
                                f"|e({kk})| = {abs(e[r]):.3g} > change_tol * scale ({self.change_tol:g} * "
                                f"{scale[r]:.3g}): new window from this row (Fig. 7.1)"
                                + (f", {int(count[r])} earlier rows dropped" if count[r] else ""),
                                {"e": float(e[r]), "scale": float(scale[r]), "dropped_rows": int(count[r])}))
        identified &= ~change
        count = np.where(change, 0, count)
        delta_sum = np.where(change, 0.0, delta_sum)

        collect = act & (~identified if self.restart == "on-change" else True)
        used = np.arange(p)[None, :] < count[:, None]
        stacked = np.concatenate([rows, h[:, None, :]], axis=1)
        margin = independence_margin(stacked, np.concatenate([used, np.ones((R, 1), bool)], axis=1))
        accept = collect & (margin > self.rtol) & np.isfinite(y)
        for r in np.flatnonzero(collect & ~accept):
            events.append(Event(kk, int(r), "row-dependent",
                                f"h({kk - 1}) is dependent on the window's rows (margin {margin[r]:.2e} <= rtol "
                                f"{self.rtol:g}): row skipped, window continues",
                                {"h": h[r].tolist(), "margin": float(margin[r]), "window_rows": int(count[r])}))
        ia = np.flatnonzero(accept)
        rows[ia, count[ia]] = h[ia]
        ys[ia, count[ia]] = y[ia]
        count[ia] += 1
        delta_sum[ia] += delta[ia]

        th_new = th.copy()
        K = np.zeros((R, p))
        done = np.flatnonzero(accept & (count == p))
        if done.size:
            H = rows[done]
            E = ys[done] - np.einsum("rij,rj->ri", H, th[done])  # (7.2): e of each row against theta_hat(k-2)
            rhs = np.stack([E, np.broadcast_to(np.eye(p)[-1], E.shape)], axis=-1)
            sol, ok = _solve_batch(H, rhs)
            fin = ok & np.all(np.isfinite(sol), axis=(1, 2))
            good = done[fin]
            th_new[good] = th[good] + sol[fin, :, 0]  # (7.21) = theta_hat + sum_i K(i) e(i)
            K[good] = sol[fin, :, 1]  # (7.20): K of the last row
            for r in done[~fin]:
                events.append(Event(kk, int(r), "window-singular",
                                    "H_{n+m} could not be solved (singular to working precision): "
                                    "theta_hat held, new window", {"H": rows[r].tolist()}))
            identified[good] = True
            windows[good] += 1
            count[done] = 0
            delta_sum[done] = 0.0

        eta = y - np.einsum("rp,rp->r", h, th_new)  # (3.18)
        new = ErrorFreeState(theta_hat=th_new, rows=rows, ys=ys, count=count, identified=identified,
                             delta_sum=delta_sum, windows=windows)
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
