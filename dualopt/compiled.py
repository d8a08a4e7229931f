"""The compiled closed-loop engine: numba over the numpy engine's own definitions.

``simulate(..., engine="compiled")`` (or ``"auto"``) runs the loop of
:func:`dualopt.simulate.simulate` as one ``numba.njit`` function for a
supported subset of configurations. It holds no decision logic of its own:
the laws' steps (:mod:`dualopt.laws`), the decision rules
(:mod:`dualopt.decision`: bracketed solve, lambda = 0 closed form, degenerate
bracket, global policy, fallback, u_max, the A3 guard, the box rule of the
quadratic laws), the solvers (:mod:`dualopt.solver`: Chandrupatla, bisection,
Newton, the bracket check, the global minimiser's candidate rule, the
round-off rule), the weight schedules (:func:`dualopt.weights.schedule_core`)
and the costs (:mod:`dualopt.objectives`) are the elementwise functions the
numpy engine runs on ``(R,)`` arrays, compiled here for scalars
(:func:`dualopt.elementwise.compile_scalar`) over the generated scalar
kernels of ``dualopt/_generated/kernels.py`` (emitted by ``derive`` from the
same sympy expressions as the numpy modules). What is written here is the
loop's plumbing: the plant (3.2), the regressor, the update (3.33) with the
estimators' gains (:func:`dualopt.estimators.projection_gain`,
:func:`~dualopt.estimators.rls_gain`, compiled the same way), the stop rules
and the event rows.

numba is an optional dependency (``pip install dualopt[fast]``); it is
imported on first use. The loop is compiled once per *specialisation*
(law, estimator, n, m), which are compile-time constants of it (:func:`kernel`):
only the laws a user runs are compiled, and each runs without the others'
branches. The compiled loops are kept on disk in a per-user cache folder
(:func:`cache_dir`), so a fresh process loads them instead of compiling;
:attr:`dualopt.result.BatchResult.meta` names the specialisation and says which
happened and how long it took.

Supported
---------
* plants: :class:`dualopt.plants.DARMAPlant` with constant or scheduled
  parameters, any disturbance (evaluated for k = 1..N beforehand) and seeded
  noise; the prior-gain integrator of :mod:`dualopt.optimal` (one true gain per
  run, the first draw of its stream, then its noise: the same draws). The
  noise is drawn beforehand with the generator scheme of the numpy engine
  (:func:`dualopt.simulate.make_rng`): one shared generator gives step j the
  draws ``j R .. j R + R - 1``, per-run seeds/generators give run r the first
  N values of its own stream -- the same numbers.
* references: any (precomputed for k = 1..N).
* estimators: ``projection``, ``modified-projection``, ``general-projection``
  (2.5)/(3.13)/(3.30) and ``rls`` (2.6') with forgetting, each with or without
  a known-parameter mask (:func:`dualopt.estimators.free_regressor`); the
  ``error-free`` estimator of ch. 7 (:mod:`dualopt.error_free`: its input
  shaping, the window update (7.20)-(7.21) and its events, the same elementwise
  cores) with every law that does not need the least-squares P.
* controllers: ``str`` (3.41) and ``one-step-ahead`` (3.12) with constant or
  per-run alpha, ``b1_min``, ``b1_sign``, ``u_max``; ``model-reference``
  (2.16)-(2.20); ``dual-projection``
  (3.14)-(3.22) and ``dual-ls`` (5.11)-(5.18) with every schedule, constant or
  per-run weights, every method and policy, ``verify_global``, ``xtol``,
  ``rtol``, ``maxiter``, ``u_max``, ``b1_min``, ``b1_sign``; the closed-form laws
  ``cautious`` (5.3), ``padilla`` (5.10), ``goodwin`` (5.7) and ``dual-taylor``
  (3.25), ``wittenmark`` (5.8), ``dual-gain`` (3.35) and ``dual-minmax``
  (3.26)-(3.29) with every schedule,
  ``u_max`` and their events; ``pole-placement`` (6.9)-(6.10) and
  ``dual-pole-placement`` (6.3)-(6.19) with the Sylvester design and Remark 1
  (:mod:`dualopt.sylvester`: the design kept, theta_hat held where singular);
  ``dual-plant-model`` (3.1)-(3.6) with its model, every on-line test and the
  stop rule (reported or ending the run); ``optimal-dual`` (the tabulated
  Bellman policy, :func:`dualopt.optimal.optimal_dual_law`, looked up in the
  controller's solved tables, passed to the loop), with or without the input
  penalty.

Anything else (user callables as weights, ``dual-horizon`` (its own compiled
Newton solver, :mod:`dualopt.horizon_kernel`), other plant types, ...) is
reported by :func:`unsupported`;
``engine="auto"`` then uses the numpy engine.

Differences from the numpy engine (by design, documented)
---------------------------------------------------------
* ``y``, ``u``, ``e``, ``eta``, ``theta_hat``, events (kind, k, run) and
  ``stop_index`` are the numpy engine's to round-off (1e-12 in the tests).
  The polynomial roots behind the global minimiser, dual-gain and dual-minmax
  are :func:`dualopt.solver.real_roots_core` on both engines (the same
  operations, so the same bits; no LAPACK call per step).
* Controller info series (``u_c``, ``u_l``, ``solver_status``,
  ``iterations``, ``bracket_valid``, ``alpha``, ``lam``) are NaN after a run's
  stop index (the numpy engine evaluates the law on the frozen state there);
  ``y_ref`` is a read-only broadcast array.
* The decision events are made by the numpy engine's own
  :func:`dualopt.decision.decision_events` from the problem rebuilt with the
  parameters recorded in the kernel (same kinds, texts and ``data`` keys).
* A user-supplied Generator is advanced by N R draws (all steps), the numpy
  engine's by R per step until every run has stopped.
"""

from __future__ import annotations

import os
import time
from typing import Any


import numpy as np

from dualopt.decision import ROUNDOFF_TOL
from dualopt.solver import OVERRIDDEN
from dualopt.elementwise import rowdot  # rebound to its scalar form when the loop is compiled
from dualopt.errors import ConfigError
from dualopt.result import Event, EventList

__all__ = ["available", "unsupported", "simulate_compiled", "kernel"]

# Controller and estimator codes of the kernel.
LAW_STR, LAW_OSA, LAW_PROJ, LAW_LS, LAW_CAUTIOUS, LAW_PADILLA, LAW_GOODWIN, LAW_TAYLOR = 0, 1, 2, 3, 4, 5, 6, 7
LAW_WITTENMARK, LAW_GAIN, LAW_MINMAX, LAW_MODEL_REF, LAW_PP, LAW_DPP, LAW_DPM, LAW_OPT = 8, 9, 10, 11, 12, 13, 14, 15
LAW_CODES = {"str": LAW_STR, "one-step-ahead": LAW_OSA, "dual-projection": LAW_PROJ, "dual-ls": LAW_LS,
             "cautious": LAW_CAUTIOUS, "padilla": LAW_PADILLA,
             "goodwin": LAW_GOODWIN, "dual-taylor": LAW_TAYLOR, "wittenmark": LAW_WITTENMARK,
             "dual-gain": LAW_GAIN, "dual-minmax": LAW_MINMAX, "model-reference": LAW_MODEL_REF,
             "pole-placement": LAW_PP, "dual-pole-placement": LAW_DPP, "dual-plant-model": LAW_DPM,
             "optimal-dual": LAW_OPT}
EST_PROJ, EST_RLS, EST_EF = 0, 1, 2

# Event codes recorded by the kernel (1..5 are dualopt.solver.Status codes).
EV_B1 = 10  # b1-near-zero
EV_DEGEN = 11  # bracket-degenerate
EV_NOTGLOBAL = 12  # bracket-not-global
EV_WNUM = 13  # wittenmark-numerator
EV_SYLV = 14  # sylvester-singular (Remark 1, ch. 6)
EV_PPDEG = 15  # pole-placement-degenerate
EV_STOPRULE = 16  # stop-rule (step viii of Fig. 3.2)
EV_PMNF = 17  # dual-plant-model: (3.6) not finite
EV_CAUNF = 18  # cautious: (5.3) not finite
EV_LAW = 30  # a closed-form law's own events (its outputs recorded; the controller's step_events)
EV_U = 20  # u non-finite / diverged
EV_Y = 21  # y non-finite / diverged
EV_TH = 22  # theta_hat non-finite
EV_EF_SHAPE = 23  # error-free: independence-failed / input-modified (section 7.3)
EV_EF_CHANGE = 24  # error-free: change-detected (Fig. 7.1)
EV_EF_DEP = 25  # error-free: row-dependent
EV_EF_SING = 26  # error-free: window-singular
#: order of the event groups inside one step (as the numpy engine appends them)
_GROUP = {EV_STOPRULE: -1, EV_B1: 0, EV_SYLV: 0, EV_PPDEG: 2, EV_PMNF: 2, EV_CAUNF: 2, EV_WNUM: 1, EV_LAW: 2, 1: 2, 2: 2, 3: 2, 4: 2, 5: 2, EV_DEGEN: 3, EV_NOTGLOBAL: 4, EV_EF_SHAPE: 5,
          EV_U: 6, EV_Y: 7, EV_EF_CHANGE: 8, EV_EF_DEP: 9, EV_EF_SING: 10, EV_TH: 11}

#: event code -> its group (99: unused code), for sorting the rows of many events at once
_GROUP_OF = np.full(max(_GROUP) + 1, 99, np.int64)
for _c, _g in _GROUP.items():
    _GROUP_OF[_c] = _g

#: info series of the dual laws recorded by the kernel, in its order.
DUAL_INFO = ("u_c", "u_l", "solver_status", "iterations", "bracket_valid", "alpha", "lam")

_NUMBA = None
_KERNEL: Any = None  # the compiled loop (a numba dispatcher), set by kernel()
#: name -> compiled dispatcher (generated kernels and loop functions), filled by :func:`kernel`
_JITTED: dict = {}


def available() -> bool:
    """Whether numba can be imported (the compiled engine can run)."""
    global _NUMBA
    if _NUMBA is None:
        try:
            import numba  # noqa: F401

            _NUMBA = True
        except ImportError:
            _NUMBA = False
    return _NUMBA


# ============================================================== scalar loop (numba source)
# Plain Python below; :func:`kernel` compiles it with numba after binding the names of
# the generated kernels (dual_projection_dcost, ...) to their compiled dispatchers.


def _pack7_scalar(a, b, c, d, e, f, g):
    """A law's parameters as a tuple of floats (compiled as ``pack7``; no allocation per step)."""
    return (float(a), float(b), float(c), float(d), float(e), float(f), float(g))


def _external_scalar(u, pr):
    """External costs are numpy-engine only (compiled as ``external_V`` ...): never reached compiled."""
    return np.nan


def _as_coeffs_scalar(c):
    """The kernels' coefficient tuple, kept as a tuple (compiled as ``as_coeffs``; no allocation per step):
    :func:`dualopt.solver.real_roots_core` reads it entry by entry."""
    return c


def _event(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, code):
    """Append an event row (written only while there is room; the count goes on)."""
    if n_ev < ev_k.shape[0]:
        ev_k[n_ev] = k
        ev_run[n_ev] = r
        ev_code[n_ev] = code
        for i in range(ev_data.shape[1]):
            ev_data[n_ev, i] = np.nan
    return n_ev + 1


def _law_event(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, code, pr, npar, u_bracket, u):
    """A decision event row: the law's parameters, then u of rules 1-2 (column 7) and the applied u (8)."""
    n_ev = _event(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, code)
    for i in range(npar):
        _put(ev_data, n_ev, i, pr[i])
    _put(ev_data, n_ev, 7, u_bracket)
    _put(ev_data, n_ev, 8, u)
    return n_ev


def _decision_rows(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, st, degen, verify_global, not_global, pr, npar,
                   u_bracket, u):
    """A decision's flagged rows with the step's parameters (turned into the numpy engine's events by
    :func:`dualopt.decision.decision_events`, see :func:`_events`).

    The loop calls it only for a flagged decision (:func:`_flagged`): a call taking the event arrays at every step
    kept the common path 1.3x slower (batched dual projection on (3.37), 1 thread: 0.444 -> 0.346 us/run-step with
    the guard).
    """
    if st != 0:
        n_ev = _law_event(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, st, pr, npar, u_bracket, u)
    if degen:
        n_ev = _law_event(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, EV_DEGEN, pr, npar, u_bracket, u)
    if verify_global and not_global:
        n_ev = _law_event(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, EV_NOTGLOBAL, pr, npar, u_bracket, u)
    return n_ev


def _flagged(st, degen, verify_global, not_global):
    """Whether a decision gives an event row (:func:`_decision_rows`): status not converged, degenerate, or
    not global under ``verify_global``. The loop's guard of its :func:`_decision_rows` calls."""
    return st != 0 or degen or (verify_global and not_global)


def _put(ev_data, n_ev, i, x):
    if n_ev - 1 < ev_data.shape[0]:
        ev_data[n_ev - 1, i] = x


#: The loop's specialisation constants -- the law code, the estimator code, n and m. They are not arguments but
#: globals of each compiled loop's own namespace (:func:`kernel` binds them per specialisation): numba freezes a
#: global at compile time, so its dead-branch pruning drops the other laws' and estimator's branches before typing
#: (only the used law is compiled) and LLVM sees constant loop bounds. The module values are placeholders.
law = est = n = m = None


def _loop(theta0, P0, y_hist0, u_hist0, yref, theta_true, theta_run, dist, noise, noise_std, fpar, ipar, gains,
          law_idx, ref_pre, law_par, tables, forced, y_out, u_out, e_out, eta_out, th_out, info_out, stop, ev_k, ev_run,
          ev_code, ev_data):
    """The closed loop of :func:`dualopt.simulate.simulate` for every run (run-major), for one specialisation
    (``law``, ``est``, ``n``, ``m``: compile-time constants, see above).

    ``theta_run``: one true theta per run (``(R, p)``, the prior-gain plant) or none (``(0, p)``: ``theta_true``,
    one theta(k) for every run). ``tables``: optimal-dual's policy tables (``(T + 1, rows, cols)``), else unused.

    Returns the number of events (rows beyond ``ev_k.size`` were counted, not written).
    """
    R = theta0.shape[0]
    N = yref.shape[0]
    p = n + m
    H = y_hist0.shape[1]
    b1_min, b1_sign = fpar[0], fpar[1]
    u_max, xtol, rtol = fpar[2], fpar[3], fpar[4]
    est_a, est_c, mu, diverge_limit = fpar[5], fpar[6], fpar[7], fpar[8]
    free = fpar[9:9 + p]  # 1.0: estimated, 0.0: known (held at theta0), dualopt.estimators.free_regressor
    has_umax = ipar[0] == 1
    maxiter = ipar[1]
    rec_y, rec_u, rec_e, rec_eta, rec_th, rec_info = ipar[2], ipar[3], ipar[4], ipar[5], ipar[6], ipar[7]
    method, policy_global, verify_global, schedule = ipar[8], ipar[9] == 1, ipar[10] == 1, ipar[11]
    needs_p, n_out, lam_src = ipar[12] == 1, ipar[13], ipar[14]
    # law_idx: the closed-form law's event-flag outputs, then its info outputs (-1: NaN), -2 separated
    n_flags = 0
    while n_flags < law_idx.shape[0] and law_idx[n_flags] != -2:
        n_flags += 1
    flag_idx = law_idx[:n_flags]
    info_src = law_idx[n_flags + 1:]
    lv = np.zeros(16)
    iv = np.zeros(16)
    has_noise = noise_std > 0.0
    n_ev = 0
    th = np.empty(p)
    thn = np.empty(p)
    P = np.empty((p, p))
    Pn = np.empty((p, p))
    Ph = np.empty(p)
    K = np.empty(p)
    yh = np.empty(H)
    uh = np.empty(H)
    z = np.empty(p - 1)
    h = np.empty(p)
    hf = np.empty(p)
    pr = np.zeros(7)
    cvec = np.empty(p - 1)
    prow = np.empty(p - 1)
    others = np.empty(p - 1, np.int64)
    # pole placement (ch. 6): law_par = [rcond_tol, A* padded to p]; the design (P, Q) of each run
    Pp = np.zeros(n)
    Qp = np.zeros(m)
    S = np.empty((p, p))
    SB = np.empty((p, p + 1))
    xs = np.empty(p)
    pe = np.empty(max(n - 1, 0))
    up = np.empty(max(m - 1, 0))
    # plant and model (section 3.2): law_par = [test, eps, y_limit, delta, stop_at_rule, model_init_plant];
    # the model's own regressor z_m = [y_m(k-1).., u_m(k-2)..] and the switch state of each run
    zm = np.empty(p - 1)
    th_prev = np.empty(p)
    for i in range(p - 1):
        others[i] = i if i < n else i + 1
    # the error-free estimator of ch. 7 (dualopt.error_free): fpar[9 + p:] = [rtol, change_tol, on_change,
    # fraction, b1_min, escalate, the fractions of its tries...]; each run's window and the work arrays
    ef_rtol, ef_change_tol, ef_on_change = fpar[9 + p], fpar[10 + p], fpar[11 + p] == 1.0
    ef_fraction, ef_b1_min, ef_escalate = fpar[12 + p], fpar[13 + p], fpar[14 + p] == 1.0
    ef_fr = fpar[15 + p:] if est == 2 else fpar[:0]
    ef_rows = np.zeros((p, p))
    ef_ys = np.zeros(p)
    S1, V1, W1 = np.zeros((p + 1, p)), np.zeros(p + 1), np.zeros((p + 1, 2 * p + 1))
    S2, V2, W2 = np.zeros((p + 2, p)), np.zeros(p + 2), np.zeros((p + 2, 2 * p + 2))
    Hw, Bw = np.zeros((p, p)), np.zeros((p, 2))
    ef_cand, ef_bt = np.zeros(2 * ef_fr.shape[0] + 1), np.zeros(2 * ef_fr.shape[0] + 1)  # per try
    ef_mnow, ef_mnext = np.zeros(2 * ef_fr.shape[0] + 1), np.zeros(2 * ef_fr.shape[0] + 1)
    zfree = np.empty(p - 1)  # which entries of z belong to estimated parameters (M of (3.22))
    zf = np.empty(p - 1)
    for i in range(p - 1):
        zfree[i] = free[others[i]]
    for r in range(R):
        for i in range(p):
            th[i] = theta0[r, i]
        if est == 1:
            for i in range(p):
                for jj in range(p):
                    P[i, jj] = P0[i, jj]
        for i in range(H):
            yh[i] = y_hist0[r, i]
            uh[i] = u_hist0[r, i]
        stop[r] = N
        e_prev = 0.0
        for i in range(n):
            Pp[i] = 0.0
        for i in range(m):
            Qp[i] = 0.0
        has_design = False
        for i in range(p - 1):  # model_init: the plant's initial regressor, or zeros
            zm[i] = (yh[i] if i < n else uh[i - n]) if law == LAW_DPM and law_par[5] == 1.0 else 0.0
        has_last, y_m_last, pm_lam, armed, stopped = False, 0.0, 0.0, False, False
        ef_count, ef_ident, ef_dsum, ef_win, ef_delta = 0, False, 0.0, 0, 0.0
        for i in range(p):
            ef_ys[i] = 0.0
            for jj in range(p):
                ef_rows[i, jj] = 0.0
        alpha, lam = gains[r, 0], gains[r, 1]  # per-run weights (constant) or schedule gains
        for j in range(N):
            k = j + 1
            for i in range(n):
                z[i] = yh[i]
            for i in range(m - 1):
                z[n + i] = uh[i]
            # ---- prediction terms (3.15)
            b1_hat = th[n]
            for i in range(p - 1):
                cvec[i] = th[others[i]]
            fe = rowdot(cvec, z) - yref[j]
            # ---- the law (dualopt.laws, the numpy controllers' own step functions)
            if needs_p:  # (5.6b), dualopt.laws
                pbb, pbcz, zpz = ls_terms_core(P, z, n, others, prow)  # noqa: F821
            else:
                pbb = pbcz = zpz = 0.0
            st = 0
            hold = False  # the law asks the estimator to keep theta_hat (Remark 1, ch. 6)
            if law == LAW_STR or law == LAW_OSA:
                if law == LAW_STR:
                    u, b1, bad, _, _, _ = str_law(b1_hat, fe, alpha, b1_sign, b1_min, has_umax, u_max)  # noqa: F821
                else:
                    u, b1, bad, _, _, _ = one_step_ahead_law(b1_hat, fe, b1_sign, b1_min, has_umax,  # noqa: F821
                                                             u_max)
                if bad:
                    n_ev = _event(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, EV_B1)
                    _put(ev_data, n_ev, 0, b1_hat)
                    _put(ev_data, n_ev, 1, b1)
            elif law == LAW_MODEL_REF:
                # y_m(k) of (2.16) with the measured past outputs (2.20): law_par = [e0, e1.., h0, h1..] with
                # the lengths in ipar; references before k = 1 from ref_pre (times -H..0)
                n_e, n_h = ipar[15], ipar[16]
                num = 0.0
                for i in range(min(n_h, H)):
                    t = k - 1 - i
                    num += law_par[n_e + i] * (yref[t - 1] if t >= 1 else ref_pre[t + H])
                for i in range(min(n_e - 1, H)):
                    num -= law_par[1 + i] * yh[i]
                y_m = num / law_par[0]
                u, b1, bad = model_reference_law(b1_hat, fe, yref[j], y_m, b1_sign, b1_min)  # noqa: F821
                if bad:
                    n_ev = _event(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, EV_B1)
                    _put(ev_data, n_ev, 0, b1_hat)
                    _put(ev_data, n_ev, 1, b1)
                iv[0] = y_m
            elif law == LAW_PP or law == LAW_DPP:
                # (6.9) with Remark 1 (dualopt.sylvester), the affine part (6.4') and the law (dualopt.laws)
                singular, rc = pole_placement_core(th, n, m, law_par[1:1 + p], law_par[0], S, SB, xs)  # noqa: F821
                has_design = keep_design(singular, xs, Pp, Qp, has_design)  # noqa: F821
                hold = singular
                if singular:
                    n_ev = _event(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, EV_SYLV)
                    for i in range(p):
                        _put(ev_data, n_ev, i, th[i])
                    _put(ev_data, n_ev, p, rc)
                    _put(ev_data, n_ev, p + 1, 1.0 if has_design else 0.0)
                for i in range(n - 1):  # y(k-1-i) - y*(k-1-i)
                    t = k - 1 - i
                    pe[i] = yh[i] - (yref[t - 1] if t >= 1 else ref_pre[t + H])
                for i in range(m - 1):
                    up[i] = uh[i]
                s1, s0 = pole_placement_affine_core(Pp, Qp, b1_hat, fe, pe, up)  # noqa: F821  (6.4')
                if law == LAW_PP:
                    u, pp_bad = pole_placement_law(s1, s0, has_design)  # noqa: F821  (6.10)
                    if pp_bad:
                        n_ev = _event(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, EV_PPDEG)
                        _put(ev_data, n_ev, 0, s1)
                    iv[0], iv[1] = Pp[0], Qp[0]
                else:
                    zz = rowdot(z, z)
                    Mz = projection_M_core(z, zfree, zf)  # noqa: F821  (3.22), the estimated entries of z
                    u_ce, _ = dual_pole_placement_bounds(s1, s0, 1.0, 0.0, Mz)  # noqa: F821  (6.14)
                    alpha, lam = schedule_core(schedule, gains[r, 0], gains[r, 1], abs(e_prev), zz, u_ce)  # noqa: F821
                    pr[0], pr[1], pr[2], pr[3], pr[4] = s1, s0, alpha, lam, Mz
                    (u, st, its, valid, degen, u_br, not_global, _, uc, ul, _) = dual_pole_placement_law(  # noqa: F821
                        s1, s0, alpha, lam, pr[4], method, xtol, rtol, maxiter, has_umax, u_max, policy_global,
                        verify_global, ROUNDOFF_TOL)
                    if _flagged(st, degen, verify_global, not_global):
                        n_ev = _decision_rows(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, st, degen, verify_global,
                                              not_global, pr, 5, u_br, u)
                    st_info = st
                    if not has_design:  # Remark 1: no (P, Q) yet -> u = 0, status overridden
                        u, uc, ul, st_info = 0.0, 0.0, 0.0, OVERRIDDEN
                    iv[0], iv[1], iv[2], iv[3], iv[4], iv[5], iv[6] = uc, ul, st_info, its, 1.0 if valid else 0.0, \
                        alpha, lam
                    iv[7], iv[8], iv[9] = Pp[0], Qp[0], s1
            elif law == LAW_DPM:
                y_p = yh[0]
                hit = False
                if has_last:  # steps iv) and viii) of Fig. 3.2 (dualopt.laws)
                    pm_lam, armed, hit, stopped = plant_model_switch(  # noqa: F821
                        law_par[0], y_p, y_m_last, e_prev, th, th_prev, law_par[1], law_par[2], law_par[3], armed,
                        stopped)
                    if hit:
                        n_ev = _event(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, EV_STOPRULE)
                        _put(ev_data, n_ev, 0, y_p)
                lam = pm_lam
                zz = rowdot(z, z)
                alpha, _ = schedule_core(schedule, gains[r, 0], gains[r, 1], abs(e_prev), zz, 0.0)  # noqa: F821
                b1, bad = b1_guard_core(b1_hat, b1_sign, b1_min)  # noqa: F821  A3
                if bad:
                    n_ev = _event(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, EV_B1)
                    _put(ev_data, n_ev, 0, b1_hat)
                    _put(ev_data, n_ev, 1, b1)
                u, u_m, pm_bad, u_w, y_m_last, _, _, _ = plant_model_law(  # noqa: F821  (3.4)-(3.6)
                    b1, b1_hat, fe, fe + yref[j], rowdot(cvec, zm), yref[j], alpha, lam)
                if pm_bad:
                    n_ev = _event(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, EV_PMNF)
                for i in range(n - 1, 0, -1):  # the model's regressor (3.3): y_m(k), then u_m(k-1)
                    zm[i] = zm[i - 1]
                if n > 0:
                    zm[0] = y_m_last
                for i in range(m - 2, 0, -1):
                    zm[n + i] = zm[n + i - 1]
                if m > 1:
                    zm[n] = u_m
                for i in range(p):
                    th_prev[i] = th[i]
                has_last = True
                iv[0], iv[1], iv[2], iv[3], iv[4], iv[5] = alpha, lam, u_m, y_m_last, u_w, np.nan
                iv[6], iv[7], iv[8] = 3.0 if pm_bad else 0.0, 0.0, 1.0 if stopped else 0.0
                if hit and law_par[4] == 1.0:  # stop_at_rule: the run ends before u(k-1) is applied
                    if rec_info == 1:
                        for i in range(info_out.shape[0]):
                            info_out[i, r, j] = iv[i]
                    stop[r] = j
                    break
            elif law == LAW_OPT:
                # the tabulated Bellman policy of T - k + 1 steps to go (check_run refused runs longer than T);
                # law_par = [T, sigma, rho, d_eta, d_asinh, gamma_scale, d_asinh_g, n_eta, n_beta, n_gamma,
                # the eta nodes, the t nodes] (dualopt.optimal.Solution.policy_params)
                n_eta_o, n_beta_o = int(law_par[7]), int(law_par[8])
                togo = int(law_par[0]) - k + 1
                u, beta_o = optimal_dual_law(  # noqa: F821  dualopt.optimal
                    tables[togo], yh[0], yref[j], b1_hat, P[n, n], law_par[1], law_par[2], law_par[3],
                    law_par[10:10 + n_eta_o], n_eta_o, law_par[4], law_par[10 + n_eta_o:11 + n_eta_o + n_beta_o],
                    n_beta_o, law_par[5], law_par[6], int(law_par[9]))
                iv[0], iv[1] = float(togo), beta_o
            elif law == LAW_CAUTIOUS:
                u, cau_bad, _, _, _ = cautious_law(b1_hat, fe, pbb, pbcz, zpz, has_umax, u_max)  # noqa: F821  (5.3)
                if cau_bad:
                    n_ev = _event(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, EV_CAUNF)
                    _put(ev_data, n_ev, 0, b1_hat)
                    _put(ev_data, n_ev, 1, pbb)
            else:
                b1, bad = b1_guard_core(b1_hat, b1_sign, b1_min)  # noqa: F821  A3, always for the dual laws
                if bad:
                    n_ev = _event(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, EV_B1)
                    _put(ev_data, n_ev, 0, b1_hat)
                    _put(ev_data, n_ev, 1, b1)
                zz = rowdot(z, z)
                Mz = projection_M_core(z, zfree, zf)  # noqa: F821  (3.22), the estimated entries of z
                u_ce = closed_forms_one_step_ahead(b1, fe) if schedule == 2 else np.nan  # noqa: F821  (6.21)
                alpha, lam = schedule_core(schedule, gains[r, 0], gains[r, 1], abs(e_prev), zz, u_ce)  # noqa: F821
                if law == LAW_PROJ or law == LAW_LS or law == LAW_WITTENMARK:
                    pr[0] = b1
                    pr[1] = fe
                    pr[2] = alpha
                    pr[3] = lam
                    if law == LAW_PROJ:
                        pr[4] = Mz  # M (3.22)
                        npar = 5
                        (u, st, its, valid, degen, u_br, not_global, _, uc, ul, _) = dual_projection_law(  # noqa: F821
                            b1, fe, alpha, lam, pr[4], method, xtol, rtol, maxiter, has_umax, u_max, policy_global,
                            verify_global, ROUNDOFF_TOL)
                    elif law == LAW_LS:
                        pr[4] = pbb
                        pr[5] = pbcz
                        pr[6] = zpz
                        npar = 7
                        (u, st, its, valid, degen, u_br, not_global, _, uc, ul, _) = dual_ls_law(  # noqa: F821
                            b1, fe, alpha, lam, pbb, pbcz, zpz, method, xtol, rtol, maxiter, has_umax, u_max,
                            policy_global, verify_global, ROUNDOFF_TOL)
                    else:
                        npar = 7
                        (u, st, its, valid, degen, u_br, not_global, _, uc, ul, _, wN) = wittenmark_law(  # noqa: F821
                            b1, fe, alpha, lam, pbb, pbcz, zpz, method, xtol, rtol, maxiter, has_umax, u_max,
                            policy_global, verify_global, ROUNDOFF_TOL)
                        w_bad = not (np.isfinite(wN) and wN > 0)
                        if w_bad and lam > 0:
                            n_ev = _event(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, EV_WNUM)
                            _put(ev_data, n_ev, 0, wN)
                        pr[3] = 0.0 if w_bad else lam  # the problem's lam (5.8)
                        pr[4] = pbb
                        pr[5] = pbcz
                        pr[6] = zpz
                        iv[7] = wN
                    if _flagged(st, degen, verify_global, not_global):
                        n_ev = _decision_rows(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, st, degen, verify_global,
                                              not_global, pr, npar, u_br, u)
                    iv[0], iv[1], iv[2], iv[3], iv[4], iv[5], iv[6] = uc, ul, st, its, 1.0 if valid else 0.0, alpha, lam
                else:
                    # the closed-form dual laws: their outputs in the controller's OUTPUTS order
                    if law == LAW_PADILLA:
                        (lv[0], lv[1], lv[2], lv[3], lv[4], lv[5], lv[6], lv[7]) = padilla_law(  # noqa: F821
                            b1, fe, lam, pbb, pbcz, zpz, has_umax, u_max)
                    elif law == LAW_MINMAX:
                        (lv[0], lv[1], lv[2], lv[3], lv[4], lv[5], lv[6], _) = dual_minmax_law(  # noqa: F821
                            b1, fe, alpha, lam, Mz, has_umax, u_max)  # (3.26)-(3.29)
                        lv[7], lv[8], lv[9], lv[10], lv[11] = b1, fe, alpha, lam, Mz
                    elif law == LAW_GAIN:
                        (lv[0], lv[1], lv[2], lv[3], _) = dual_gain_law(  # noqa: F821  (3.35)
                            b1, fe, alpha, lam, Mz, has_umax, u_max)
                    elif law == LAW_GOODWIN:
                        (lv[0], lv[1], lv[2], lv[3], lv[4], lv[5], lv[6], lv[7], lv[8], lv[9]) = goodwin_law(  # noqa: F821
                            b1, fe, alpha, lam, pbb, pbcz, zpz, has_umax, u_max)
                    else:
                        (lv[0], lv[1], lv[2], lv[3], lv[4], lv[5], lv[6], lv[7], lv[8], lv[9], lv[10],
                         lv[11]) = taylor_law(b1, fe, alpha, lam, Mz, has_umax, u_max)  # noqa: F821
                    u = lv[0]
                    st = 3 if lv[1] != 0 else 0
                    flagged = False
                    for i in range(flag_idx.shape[0]):
                        if lv[flag_idx[i]] != 0:
                            flagged = True
                    if flagged:
                        n_ev = _event(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, EV_LAW)
                        for i in range(n_out):
                            _put(ev_data, n_ev, i, lv[i])
                    iv[0], iv[1], iv[2], iv[3] = alpha, lv[lam_src] if lam_src >= 0 else lam, st, 0.0
                    for i in range(info_src.shape[0]):
                        iv[4 + i] = lv[info_src[i]] if info_src[i] >= 0 else np.nan
            if rec_info == 1:
                for i in range(info_out.shape[0]):
                    info_out[i, r, j] = iv[i]
            if est == 2:  # the error-free estimator shapes the input: u = u_c + delta (7.25), section 7.3
                ef_delta = 0.0
                if (not ef_on_change or not ef_ident) and np.isfinite(u):
                    (u_s, ef_delta, ef_c, ef_ok, ef_now, ef_m, ef_mx, ef_bey, ef_d728, ef_T) = shape_core(  # noqa: F821
                        u, True, th, z, yref[j], n, m, ef_rows, ef_count, ef_dsum, ef_rtol, ef_fr, ef_fraction,
                        ef_b1_min, ef_escalate, ef_cand, ef_bt, ef_mnow, ef_mnext, S1, V1, W1, S2, V2, W2)
                    if not ef_ok or ef_delta != 0:
                        n_ev = _event(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, EV_EF_SHAPE)
                        _put(ev_data, n_ev, 0, u)
                        _put(ev_data, n_ev, 1, ef_delta)
                        _put(ev_data, n_ev, 2, float(ef_c))
                        _put(ev_data, n_ev, 3, 1.0 if ef_ok else 0.0)
                        _put(ev_data, n_ev, 4, 1.0 if ef_now else 0.0)
                        _put(ev_data, n_ev, 5, ef_m)
                        _put(ev_data, n_ev, 6, ef_mx)
                        _put(ev_data, n_ev, 7, float(ef_count + 1))
                        _put(ev_data, n_ev, 8, ef_d728)
                        _put(ev_data, n_ev, 9, ef_dsum + ef_delta)
                        _put(ev_data, n_ev, 10, 1.0 if ef_bey else 0.0)
                        _put(ev_data, n_ev, 11, float(ef_T))
                    u = u_s
            if j < forced.shape[1]:
                u = forced[r, j]  # a stated first input (u_first), not the law's
            # ---- non-finite or diverging input: stop before the plant
            if not (abs(u) <= diverge_limit):
                n_ev = _event(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, 20)
                _put(ev_data, n_ev, 0, u)
                for i in range(p):
                    _put(ev_data, n_ev, 1 + i, th[i])
                for i in range(p - 1):
                    _put(ev_data, n_ev, 1 + p + i, z[i])
                stop[r] = j
                break
            # ---- plant (3.2)
            for i in range(n):
                h[i] = z[i]
            h[n] = u
            for i in range(m - 1):
                h[n + 1 + i] = z[n + i]
            y = (rowdot(h, theta_run[r]) if theta_run.shape[0] > 0 else rowdot(h, theta_true[j])) + dist[j]
            if has_noise:
                y = y + noise_std * noise[r, j]
            if not (abs(y) <= diverge_limit):
                n_ev = _event(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, 21)
                _put(ev_data, n_ev, 0, y)
                if rec_u == 1:
                    u_out[r, j] = u
                stop[r] = j
                break
            # ---- estimator (3.17), (3.33), (3.18)
            if est == 2:  # the multistep update (7.20)-(7.21), dualopt.error_free; held (Remark 1): inactive
                (e, _, ef_count, ef_ident, ef_dsum, ef_win, ef_chg, ef_dep, ef_sing, ef_scale, ef_marg,
                 ef_drop) = update_core(h, y, th, not hold, ef_delta, ef_rows, ef_ys, ef_count, ef_ident,  # noqa: F821
                                        ef_dsum, ef_win, ef_on_change, ef_change_tol, ef_rtol, S1, V1, W1, Hw, Bw,
                                        thn, K)
                if ef_chg:
                    n_ev = _event(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, EV_EF_CHANGE)
                    _put(ev_data, n_ev, 0, e)
                    _put(ev_data, n_ev, 1, ef_scale)
                    _put(ev_data, n_ev, 2, float(ef_drop))
                if ef_dep:
                    n_ev = _event(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, EV_EF_DEP)
                    for i in range(p):
                        _put(ev_data, n_ev, i, h[i])
                    _put(ev_data, n_ev, p, ef_marg)
                    _put(ev_data, n_ev, p + 1, float(ef_count))
                if ef_sing:
                    n_ev = _event(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, EV_EF_SING)
                    for i in range(p):
                        for jj in range(p):
                            _put(ev_data, n_ev, i * p + jj, ef_rows[i, jj])
            else:
                e = y - rowdot(h, th)
                if hold:  # the numpy engine's inactive update: theta_hat and P kept, K = 0
                    for i in range(p):
                        K[i] = 0.0
                else:
                    free_regressor(h, free, hf)  # noqa: F821  the estimated parameters' regressor (known: zero gain)
                    if est == 0:
                        projection_gain(hf, est_a, est_c, K)  # noqa: F821  (2.5), dualopt.estimators
                    else:
                        rls_gain(P, hf, mu, K, Ph, Pn)  # noqa: F821  (2.6'), dualopt.estimators
                for i in range(p):
                    thn[i] = th[i] + K[i] * e
            fin = True
            for i in range(p):
                if not np.isfinite(thn[i]):
                    fin = False
            if not fin:
                n_ev = _event(ev_k, ev_run, ev_code, ev_data, n_ev, k, r, 22)
                for i in range(p):
                    _put(ev_data, n_ev, i, h[i])
                _put(ev_data, n_ev, p, y)
                if rec_y == 1:
                    y_out[r, j] = y
                if rec_u == 1:
                    u_out[r, j] = u
                if rec_th == 1:
                    for i in range(p):
                        th_out[r, j, i] = th[i]
                stop[r] = j
                break
            eta = y - rowdot(h, thn)
            for i in range(p):
                th[i] = thn[i]
            if est == 1 and not hold:
                for i in range(p):
                    for jj in range(p):
                        P[i, jj] = Pn[i, jj]
            if rec_y == 1:
                y_out[r, j] = y
            if rec_u == 1:
                u_out[r, j] = u
            if rec_e == 1:
                e_out[r, j] = e
            e_prev = e
            if rec_eta == 1:
                eta_out[r, j] = eta
            if rec_th == 1:
                for i in range(p):
                    th_out[r, j, i] = th[i]
            for i in range(H - 1, 0, -1):
                yh[i] = yh[i - 1]
                uh[i] = uh[i - 1]
            yh[0] = y
            uh[0] = u
        # a stopped run keeps theta_hat(stop) from its stop step on (the numpy engine's frozen state)
        if stop[r] < N and rec_th == 1:
            for j2 in range(stop[r], N):
                for i in range(p):
                    th_out[r, j2, i] = th[i]
        if stop[r] < N and rec_info == 1:
            for j2 in range(stop[r] + 1, N):
                for i in range(info_out.shape[0]):
                    info_out[i, r, j2] = np.nan
    return n_ev


def _singular_values_scalar(S):
    """:func:`dualopt.sylvester.singular_values` for one matrix (compiled as ``singular_values``)."""
    return np.linalg.svd(S)[1]


def _svd_values_scalar(W):
    """:func:`dualopt.error_free.svd_values` for one matrix (compiled as ``svd_values``)."""
    return np.linalg.svd(W)[1]


def _solve_flagged_scalar(H, B):
    """:func:`dualopt.error_free.solve_flagged` for one system (compiled as ``solve_flagged``): numba's ``solve``
    raises on a singular (or non-finite) matrix, which is the numpy form's ``ok = False``."""
    try:
        return np.linalg.solve(H, B), True
    except Exception:  # noqa: BLE001 - numba catches no narrower class
        return np.zeros_like(B), False


#: the loop's own scalar functions (plumbing: dot products, roots, linear algebra, event rows, the loop)
_LOOP_FUNCS = {"as_coeffs": _as_coeffs_scalar,
               "singular_values": _singular_values_scalar,
               "svd_values": _svd_values_scalar, "solve_flagged": _solve_flagged_scalar,
               "_decision_rows": _decision_rows,
               "pack7": _pack7_scalar, "external_V": _external_scalar, "external_dV": _external_scalar,
               "external_d2V": _external_scalar,
               "_event": _event, "_put": _put, "_law_event": _law_event, "_flagged": _flagged}


#: functions numba inlines into the loop (besides the array primitives, :data:`dualopt.elementwise.INLINE`): the
#: estimators' gains and the (5.6b) terms take arrays (see there why that matters); the bracketed laws and their
#: decision chain (decide_core -> solve_core -> chandrupatla_core) are too large for LLVM to inline, and as calls
#: they pass their tuples and a dozen scalars through memory at every step (batched dual projection on (3.37),
#: 1 thread: 260 -> 220 ns per run-step inlined, same output, same compile time)
_INLINE = ("projection_gain", "rls_gain", "ls_terms_core", "free_regressor", "projection_M_core",
           "dual_projection_law", "dual_ls_law", "wittenmark_law", "dual_pole_placement_law", "decide_core",
           "solve_core", "chandrupatla_core")

#: the sources the compiled loop is built from (their hash names the disk cache)
_SOURCES = ("dualopt/elementwise.py", "dualopt/objectives.py", "dualopt/solver.py", "dualopt/decision.py",
            "dualopt/laws.py", "dualopt/weights.py", "dualopt/estimators.py", "dualopt/sylvester.py",
            "dualopt/error_free.py", "dualopt/optimal.py",
            "dualopt/compiled.py", "dualopt/_generated/kernels.py")
#: how this process got each compiled loop: ``(law, est, n, m) -> {cache state, folder, seconds of its first call}``
ENGINE_INFO: dict = {}


def cache_dir() -> str | None:
    """The per-user numba disk cache of this build of the engine, or None (caching off).

    ``<user cache dir>/numba/<hash>``, where the user cache dir is
    ``platformdirs.user_cache_dir("dualopt")`` (or ``$DUALOPT_CACHE_DIR``) and the hash
    covers the engine's sources, the generated kernels and the numba, numpy and Python
    versions: numba itself only checks a cached function's own file, so a change of a
    callee in another file (a regenerated kernel, a decision rule) must change the
    folder. Never inside the installed package. ``DUALOPT_NUMBA_CACHE=0`` turns caching
    off; an unwritable folder does too.
    """
    if os.environ.get("DUALOPT_NUMBA_CACHE", "1") == "0":
        return None
    import hashlib
    import platform

    import numba

    from dualopt.engine_cache import cache_root  # the folder of every build's folder (dualopt cache lists them)

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    h = hashlib.sha256(f"{numba.__version__} {np.__version__} {platform.python_version()}".encode())
    for rel in _SOURCES:
        with open(os.path.join(root, rel), "rb") as fh:
            h.update(fh.read())
    path = os.path.join(cache_root(), h.hexdigest()[:16])
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:
        return None
    return path if os.access(path, os.W_OK) else None


def _jit(**options):
    """``numba.njit`` as the engine compiles (disk cache in :func:`cache_dir`, numpy error model, no GIL),
    with further ``options`` (e.g. ``inline="always"``).

    Returns ``(jit, folder)``; call ``jit`` inside :func:`_cache_folder_set`, which numba reads when a
    dispatcher is made.
    """
    import numba

    folder = cache_dir()
    return numba.njit(cache=folder is not None, error_model="numpy", nogil=True, **options), folder


def _locator_class():
    """numba's cache locator for the engine's folders, made once (None where numba's API differs).

    numba's own locator for ``numba.config.CACHE_DIR`` names each source file's
    subfolder by a hash of the file's absolute path (and, before numba 0.68,
    stamps a cached function with the file's mtime), so the same sources in a
    fresh clone, a second worktree or a rebased checkout compile again. This
    subclass names the subfolder by the source's folder name only and stamps by
    the file's content. That is safe here because it is used only inside
    :class:`_cache_folder_set`, i.e. in a build folder of :func:`cache_dir`,
    whose name already hashes every source the engine is built from; the
    content stamp still refuses a cached function whose own file differs.
    """
    global _LOCATOR
    if _LOCATOR is not None:
        return _LOCATOR or None
    import hashlib

    from numba.core import caching

    base = getattr(caching, "UserProvidedCacheLocator", None) or getattr(caching, "_UserProvidedCacheLocator", None)
    if base is None or _cache_impl() is None:  # pragma: no cover - a numba without these internals
        _LOCATOR = False
        return None

    class EngineCacheLocator(base):
        """A numba cache locator keyed by a source's content and folder name, not its path or mtime."""

        def __init__(self, py_func, py_file):
            super().__init__(py_func, py_file)
            import numba

            self._cache_path = os.path.join(numba.config.CACHE_DIR,
                                            os.path.basename(os.path.dirname(os.path.abspath(py_file))))

        def get_source_stamp(self):
            with open(self._py_file, "rb") as fh:
                return hashlib.sha256(fh.read()).hexdigest()

    _LOCATOR = EngineCacheLocator
    return _LOCATOR


#: :func:`_locator_class`'s class once made (False: numba lacks the internals it needs)
_LOCATOR: Any = None


def _cache_impl():
    """numba's class whose ``_locator_classes`` lists the cache locators it tries (renamed in numba 0.68), or None."""
    from numba.core import caching

    return getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)


class _cache_folder_set:
    """``with _cache_folder_set(folder):`` numba's cache folder is ``folder`` and its locator
    :func:`_locator_class`'s (both restored after); numba reads them when a dispatcher is made.

    A folder of None leaves numba's settings as they are (caching off or the user's own).
    """

    def __init__(self, folder):
        self.folder = folder

    def __enter__(self):
        import numba

        self.previous = numba.config.CACHE_DIR
        self.impl = _cache_impl()
        self.locators = getattr(self.impl, "_locator_classes", None)
        if self.folder is None:
            return
        numba.config.CACHE_DIR = self.folder
        locator = _locator_class()
        if locator is not None and self.locators is not None:
            self.impl._locator_classes = [locator, *self.locators]

    def __exit__(self, *exc):
        import numba

        numba.config.CACHE_DIR = self.previous
        if self.locators is not None:
            self.impl._locator_classes = self.locators


def scalar_functions() -> dict:
    """The compiled scalar forms of every elementwise definition the loop calls (numba dispatchers, made once
    per process; each compiles on its first call, or loads from :func:`cache_dir`).

    Compiles, for scalars (:func:`dualopt.elementwise.compile_scalar`), the
    elementwise definitions the numpy engine runs on batches -- the solver
    cores (:data:`dualopt.solver.ELEMENTWISE`), the decision rules
    (:data:`dualopt.decision.ELEMENTWISE`) and the laws
    (:data:`dualopt.laws.ELEMENTWISE`) -- over the generated scalar kernels,
    and the loop's helpers. Returns ``name -> dispatcher``.
    """
    if _JITTED:
        return _JITTED
    if not available():
        raise ConfigError("engine", "the compiled engine needs numba (pip install 'dualopt[fast]')")
    from dualopt import decision, error_free, estimators, laws, objectives, optimal, solver, sylvester, weights
    from dualopt._generated import kernels as gk
    from dualopt.elementwise import compile_scalar

    jit, folder = _jit()
    with _cache_folder_set(folder):
        functions = {name: getattr(mod, name)
                     for mod in (objectives, solver, decision, laws, weights, estimators, sylvester, error_free,
                                 optimal)
                     for name in mod.ELEMENTWISE}
        functions.update(_LOOP_FUNCS)
        generated = {name: getattr(gk, name) for name in tuple(gk.__all__) + tuple(gk.HELPERS)}
        generated.update(optimal.SCALAR_EXTRA)
        _JITTED.update(compile_scalar(functions, jit, extra=generated, jit_inline=_jit(inline="always")[0],
                                      inline=_INLINE))
    return _JITTED


#: ``(law, est, n, m) -> compiled loop`` of this process
_LOOPS: dict = {}


def specialisation_name(law: int, est: int, n: int, m: int) -> str:
    """The compiled loop's name for one specialisation (it names its disk-cache files)."""
    return f"_loop_law{law}_est{est}_n{n}_m{m}"


def kernel(law: int, est: int, n: int, m: int):
    """The compiled loop of one specialisation (a numba dispatcher, made once per process).

    Parameters
    ----------
    law, est : int
        The law code (:data:`LAW_CODES`) and the estimator code (``EST_PROJ``, ``EST_RLS``).
    n, m : int
        The plant's orders.

    Notes
    -----
    One source, :func:`_loop`, gives every specialisation: its code object is
    bound to a namespace holding the compiled callees and the four constants
    (``law``, ``est``, ``n``, ``m`` as globals, which numba freezes), so only the
    branches of this law and estimator are typed and compiled, and the loop
    bounds are constants. Its own name (:func:`specialisation_name`) gives each
    specialisation its own disk-cache file: numba's cache index is keyed by a
    function's name, code and signature, not by its globals' values. The callees
    (laws, decision rules, solvers, kernels) are shared by the specialisations
    and cached once.
    """
    key = (int(law), int(est), int(n), int(m))
    loop = _LOOPS.get(key)
    if loop is not None:
        return loop
    import types

    callees = scalar_functions()
    jit, folder = _jit()
    ns = dict(_loop.__globals__)
    ns.update(callees)
    ns.update(law=key[0], est=key[1], n=key[2], m=key[3])
    name = specialisation_name(*key)
    fn = types.FunctionType(_loop.__code__, ns, name, _loop.__defaults__, _loop.__closure__)
    fn.__qualname__ = name
    with _cache_folder_set(folder):
        loop = jit(fn)
    ENGINE_INFO[key] = {"cache": "off" if folder is None else "pending", "cache_dir": folder,
                        "first_call_s": None, "specialisation": name}
    _LOOPS[key] = loop
    return loop


def _note_first_call(key, seconds: float) -> None:
    """Record how the first call of one specialisation went (cache hit or compile) in :data:`ENGINE_INFO`."""
    info = ENGINE_INFO[key]
    if info["first_call_s"] is not None:
        return
    state = info["cache"]
    stats = getattr(_LOOPS[key], "stats", None)  # None under NUMBA_DISABLE_JIT=1: njit hands back the function
    if stats is None:
        state = "off (NUMBA_DISABLE_JIT: runs as Python)"
    elif state != "off":
        state = "hit" if sum(stats.cache_hits.values()) else "miss (compiled and saved)"
    info.update(cache=state, first_call_s=round(seconds, 4))


# ============================================================== support check and driver
def _per_run(w) -> bool:
    """Whether a weight is per-run constants (a sweep's :class:`dualopt.sweep.PerRunWeight`)."""
    return type(w).__name__ == "PerRunWeight" and isinstance(getattr(w, "values", None), np.ndarray)


def _gains(w, R: int) -> np.ndarray:
    """A weight (constant, or per-run constants) as an (R,) array of the loop."""
    if _per_run(w):
        v = np.broadcast_to(np.asarray(w.values, float), (R,))
        return v
    return np.full(R, float(w))


def _info_layout(controller) -> tuple[tuple, np.ndarray]:
    """The law's info series (in the loop's order) and ``law_idx`` (closed-form laws' output indices)."""
    outputs = getattr(controller, "OUTPUTS", ())
    if controller.name in ("str", "one-step-ahead", "cautious"):
        return (), np.array([-2], np.int64)
    if controller.name == "model-reference":
        return ("y_model",), np.array([-2], np.int64)
    if controller.name == "wittenmark":
        return DUAL_INFO + ("N",), np.array([-2], np.int64)
    if controller.name == "pole-placement":
        return ("p0", "q0"), np.array([-2], np.int64)
    if controller.name == "optimal-dual":
        return ("steps_to_go", "beta"), np.array([-2], np.int64)
    if controller.name == "dual-plant-model":
        return (("alpha", "lam", "u_m", "y_m", "u_c", "u_l", "solver_status", "iterations", "stop_rule"),
                np.array([-2], np.int64))
    if controller.name == "dual-pole-placement":
        return DUAL_INFO + ("p0", "q0", "s1"), np.array([-2], np.int64)
    if not outputs:  # the quintic laws
        return DUAL_INFO, np.array([-2], np.int64)
    flags = [outputs.index(f) for f in controller.EVENT_FLAGS]
    info = [outputs.index(src) if src else -1 for src in controller.INFO.values()]
    return (("alpha", "lam", "solver_status", "iterations") + tuple(controller.INFO),
            np.array(flags + [-2] + info, np.int64))


def _optimal_types() -> tuple:
    """``(PriorGainIntegrator, OptimalDual)`` of :mod:`dualopt.optimal`, or Nones where it was never imported
    (then no run has them, and a run of another law does not pay its import)."""
    import sys

    if "dualopt.optimal" not in sys.modules:
        return None, None
    from dualopt.controllers.optimal import OptimalDual
    from dualopt.optimal import PriorGainIntegrator

    return PriorGainIntegrator, OptimalDual


def unsupported(plant, estimator, controller, rng=None) -> str | None:
    """Why the compiled engine cannot run this configuration (None: it can).

    Returns a short text naming the unsupported part, e.g.
    ``"controller 'dual-gain'"`` or ``"controller_options.method = 'bisect'"``.
    """
    from dualopt.controllers.certainty import (Cautious, ModelReference, OneStepAhead, PolePlacement,
                                               WeightedOneStepAhead)
    from dualopt.controllers.dual import (DualGain, DualLS, DualMinmax, DualProjection, DualTaylor, Goodwin, Padilla,
                                          Wittenmark)
    from dualopt.controllers.dual_pp import DualPlantModel, DualPolePlacement
    from dualopt.estimators import Projection, ProjectionEstimator, GeneralProjection, RecursiveLeastSquares
    from dualopt.plants import DARMAPlant

    PriorGainIntegrator, OptimalDual = _optimal_types()
    if type(plant) is PriorGainIntegrator:
        if plant.schedule:
            return "plant type PriorGainIntegrator with a parameter schedule (its gain is one per run)"
    elif type(plant) is not DARMAPlant:
        return f"plant type {type(plant).__name__}"
    from dualopt.error_free import ErrorFreeEstimator

    if type(estimator) not in (Projection, ProjectionEstimator, GeneralProjection, RecursiveLeastSquares,
                               ErrorFreeEstimator):
        return f"estimator {getattr(estimator, 'name', type(estimator).__name__)!r}"
    if type(estimator) is ErrorFreeEstimator:
        if getattr(controller, "requires_P", False):
            return f"estimator 'error-free' with {controller.name!r} (it needs the least-squares P)"
        if getattr(controller, "stop_at_rule", False):
            return ("estimator 'error-free' with the stop rule ending the run (the numpy engine shapes the input of "
                    "the step the rule ends)")
    t = type(controller)
    if t not in (WeightedOneStepAhead, OneStepAhead, DualProjection, DualLS, Cautious, Padilla, Goodwin, DualTaylor,
                 Wittenmark, DualGain, DualMinmax, ModelReference, PolePlacement, DualPolePlacement, DualPlantModel,
                 OptimalDual):
        return f"controller {getattr(controller, 'name', t.__name__)!r}"
    if t is WeightedOneStepAhead and callable(controller.alpha) and not _per_run(controller.alpha):
        return "alpha as a callable schedule"
    if t in (WeightedOneStepAhead, OneStepAhead, ModelReference) and controller.b1_sign not in (None, 1.0, -1.0):
        return f"b1_sign = {controller.b1_sign!r}"
    if t is DualPlantModel and controller.weights.schedule == "6.21":
        return "schedule '6.21' for dual-plant-model (it has no certainty-equivalence input u_c)"
    if t in (DualProjection, DualLS, Padilla, Goodwin, DualTaylor, Wittenmark, DualGain, DualMinmax,
             DualPolePlacement, DualPlantModel):
        w = controller.weights
        for name, v in (("alpha", w.alpha), ("lam", w.lam)):
            if callable(v) and not _per_run(v):
                return f"{name} as a callable schedule (a user function runs on the numpy engine only)"
            if _per_run(v) and w.schedule != "constant":
                return f"per-run {name} values with schedule {w.schedule!r}"
    from dualopt.simulate import PerRunNormal

    if plant.noise_std > 0 and not isinstance(rng, (np.random.Generator, PerRunNormal)):
        return f"rng of type {type(rng).__name__} (only numpy Generators)"
    return None


def _noise(rng, R: int, N: int) -> np.ndarray:
    """(R, N) standard normal draws, as :func:`dualopt.simulate.simulate` would take them."""
    from dualopt.simulate import PerRunNormal

    if isinstance(rng, PerRunNormal):
        gens = rng.rngs if rng.rngs is not None else [np.random.default_rng(s) for s in rng.seeds]
        out = np.empty((R, N))
        for r, g in enumerate(gens):
            g.standard_normal(out=out[r])
        return out
    return np.ascontiguousarray(rng.standard_normal((N, R)).T)  # step j takes draws j R .. j R + R - 1


#: A batch is split over threads only when every thread gets at least this many runs.
_MIN_RUNS_PER_THREAD = 1024


def default_threads() -> int:
    """Threads for the compiled batch: ``$DUALOPT_THREADS``, else the cores this process may use."""
    env = os.environ.get("DUALOPT_THREADS")
    if env:
        try:
            n = int(env)
        except ValueError:
            raise ConfigError("DUALOPT_THREADS", f"must be a positive integer, got {env!r}") from None
        if n < 1:
            raise ConfigError("DUALOPT_THREADS", f"must be a positive integer, got {env!r}")
        return n
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


def _plant_series(plant, N: int) -> tuple[np.ndarray, np.ndarray]:
    """theta(k) and d(k) for k = 1..N: ``(N, p)`` and ``(N,)``, the values of ``plant.theta_at(k)`` and
    ``plant.disturbance_at(k)``.

    theta is piecewise constant: it changes only where a scheduled change starts, so it is
    asked for once per piece (not once per step: 10^4 calls of ``theta_at`` cost more than the
    compiled run of 10^4 steps). A constant disturbance is one value.
    """
    starts = sorted({1} | {int(k) for k, _, _ in plant.schedule if 1 < int(k) <= N})
    theta = np.empty((N, plant.p))
    for i, k0 in enumerate(starts):
        k1 = starts[i + 1] if i + 1 < len(starts) else N + 1
        theta[k0 - 1:k1 - 1] = plant.theta_at(k0)
    if callable(plant.disturbance):
        dist = np.array([plant.disturbance_at(k) for k in range(1, N + 1)], dtype=float)
    else:
        dist = np.full(N, float(plant.disturbance_at(1)))
    return theta, dist


def simulate_compiled(plant, estimator, controller, *, steps: int, R: int, theta0: np.ndarray,
                      y_hist: np.ndarray, u_hist: np.ndarray, y_ref: np.ndarray, rng, diverge_limit: float,
                      ref_pre: np.ndarray, u_first: np.ndarray | None = None,
                      wanted, config: dict | None, ref_description: str, threads: int | None = None):
    """Run the compiled loop; the arguments are those :func:`dualopt.simulate.simulate` prepared.

    Parameters
    ----------
    plant, estimator, controller
        A supported configuration (see :func:`unsupported`).
    steps, R : int
    theta0 : (R, p) array
    y_hist, u_hist : (R, H) arrays
        Initial histories [y(0), y(-1), ...], [u(-1), u(-2), ...].
    y_ref : (steps,) array
        y*(1), ..., y*(N).
    ref_pre : (H + 1,) array
        The references before k = 1, y*(-H), ..., y*(0) (read by model-reference and pole placement).
    rng
        What :func:`dualopt.simulate.make_rng` returned (used only for a noisy plant).
    diverge_limit : float
    wanted : callable
        ``wanted(name)`` -> whether to record that series.
    config : dict or None
        The result's configuration (completed here as the numpy engine does).
    ref_description : str
    threads : int, optional
        Threads to split the runs over (default :func:`default_threads`);
        batches smaller than ``_MIN_RUNS_PER_THREAD`` runs per thread use
        fewer. Results do not depend on it: every run is computed alone.

    Returns
    -------
    BatchResult
    """
    from dualopt.controllers.certainty import OneStepAhead, WeightedOneStepAhead

    if threads is None:
        threads = default_threads()
    from dualopt.estimators import RecursiveLeastSquares
    from dualopt.result import BatchResult

    N = steps
    n, m, p = plant.n, plant.m, plant.p
    law = LAW_CODES[controller.name]
    from dualopt.controllers.certainty import Cautious

    from dualopt.controllers.certainty import ModelReference, PolePlacement

    # the laws without the dual weights (alpha, lam)
    is_ce = law == LAW_OPT or isinstance(controller, (WeightedOneStepAhead, OneStepAhead, Cautious, ModelReference,
                                                      PolePlacement))
    from dualopt.weights import SCHEDULE_CODES

    schedule = 0
    if is_ce:
        alpha = _gains(controller.alpha, R) if isinstance(controller, WeightedOneStepAhead) else np.zeros(R)
        lam = np.zeros(R)
    else:
        alpha, lam = _gains(controller.weights.alpha, R), _gains(controller.weights.lam, R)
        schedule = SCHEDULE_CODES[controller.weights.schedule]
    sign = getattr(controller, "b1_sign", None)
    gains = np.ascontiguousarray(np.stack([alpha, lam], axis=1))
    u_max = getattr(controller, "u_max", None)
    from dualopt.error_free import ErrorFreeEstimator, _fractions

    is_ef = isinstance(estimator, ErrorFreeEstimator)
    est = EST_RLS if isinstance(estimator, RecursiveLeastSquares) else EST_EF if is_ef else EST_PROJ
    spec = (law, est, n, m)
    loop = kernel(*spec)
    state = estimator.init(theta0)
    P0 = state.P[0].copy() if est == EST_RLS else np.zeros((p, p))  # one P(0) for every run (estimator.init)
    outputs = getattr(controller, "OUTPUTS", ())
    fpar = np.array([getattr(controller, "b1_min", 1e-6), 0.0 if sign is None else float(sign),
                     0.0 if u_max is None else float(u_max),
                     getattr(controller, "xtol", 1e-12), getattr(controller, "rtol", 0.0),
                     getattr(estimator, "a", 1.0), getattr(estimator, "c", 1.0),
                     getattr(estimator, "forgetting", 1.0), float(diverge_limit), *estimator.free(p),
                     *((estimator.rtol, estimator.change_tol, estimator.restart == "on-change", estimator.fraction,
                        estimator.b1_min, estimator.escalate, *_fractions(estimator.max_tries)) if is_ef
                       else (0.0,) * 6)], dtype=float)
    theta_true, dist = _plant_series(plant, N)
    if type(plant) is _optimal_types()[0]:  # each run's gain is the first draw of its stream, then its noise
        draws = _noise(rng, R, N + 1)
        plant.gains = plant.draw_gains(draws[:, 0])
        theta_run = np.repeat(theta_true[:1], R, axis=0)
        theta_run[:, n] = plant.gains
        noise = draws[:, 1:] if plant.noise_std > 0 else np.zeros((1, 1))
    else:
        theta_run = np.zeros((0, p))
        noise = _noise(rng, R, N) if plant.noise_std > 0 else np.zeros((1, 1))
    rec = {name: bool(wanted(name)) for name in ("y", "u", "e", "eta", "theta_hat")}
    info_names, law_idx = _info_layout(controller)
    rec_info = bool(info_names) and any(wanted(nm) for nm in info_names)
    from dualopt.solver import METHOD_CODES

    method = METHOD_CODES[getattr(controller, "method", "chandrupatla")]
    ipar = np.array([u_max is not None, getattr(controller, "maxiter", 1), rec["y"], rec["u"], rec["e"],
                     rec["eta"], rec["theta_hat"], rec_info, method,
                     getattr(controller, "policy", "bracket") == "global",
                     bool(getattr(controller, "verify_global", False)), schedule,
                     bool(getattr(controller, "requires_P", False)), len(outputs),
                     outputs.index("lam") if "lam" in outputs else -1,
                     len(getattr(controller, "E", ())), len(getattr(controller, "H", ()))],
                    dtype=np.int64)

    def buf(on, shape):
        return np.zeros(shape) if on else np.zeros((1,) * len(shape))

    y_out, u_out = buf(rec["y"], (R, N)), buf(rec["u"], (R, N))
    e_out, eta_out = buf(rec["e"], (R, N)), buf(rec["eta"], (R, N))
    th_out = buf(rec["theta_hat"], (R, N, p))
    info_out = np.zeros((len(info_names), R, N)) if rec_info else np.zeros((max(1, len(info_names)), 1, 1))
    stop = np.zeros(R, np.int64)
    W = max(16, 2 * p + 1, p * p)  # event data columns (the error-free window-singular event holds H)
    def c(x):  # C-contiguous, writable float64: one numba signature for every call (no recompiles)
        return np.require(x, dtype=np.float64, requirements=["C", "W"])

    theta0, y_hist, u_hist, noise, theta_run, dist = c(theta0), c(y_hist), c(u_hist), c(noise), c(theta_run), c(dist)
    shared = (c(y_ref), c(theta_true))
    tables = np.zeros((1, 1, 1))

    if law in (LAW_PP, LAW_DPP):  # [rcond_tol, A* padded to n + m] of (6.9)
        law_par = np.concatenate([[controller.design.rcond_tol], controller.design.rhs(n, m)])
    elif law == LAW_DPM:  # the on-line test and the stop rule of Fig. 3.2, the model's initial state
        from dualopt.controllers.dual_pp import ONLINE_TESTS

        law_par = np.array([ONLINE_TESTS.index(controller.online_test), controller.eps, controller.y_limit,
                            controller.delta, controller.stop_at_rule, controller.model_init == "plant"], float)
    elif law == LAW_OPT:  # the solved tables (controller.reset) and the grid of dualopt.optimal.policy_u
        sol = controller.solution
        (d_eta, eta_nodes, n_eta, d_asinh, t_nodes, n_beta, gamma_scale, d_asinh_g,
         n_gamma) = sol.policy_params
        sol.check_penalty(controller.rho)
        law_par = np.concatenate([[controller.horizon, controller.sigma, controller.rho, d_eta, d_asinh, gamma_scale,
                                   d_asinh_g, n_eta, n_beta, n_gamma], eta_nodes, t_nodes])
        tables = c(sol.policy)
    else:  # model reference: [E..., H...] of (2.16)
        law_par = np.concatenate([np.atleast_1d(getattr(controller, "E", [1.0])),
                                  np.atleast_1d(getattr(controller, "H", [0.0]))]).astype(float)
    law_par = np.ascontiguousarray(law_par, dtype=float)
    ref_pre = c(ref_pre)
    forced = c(np.zeros((R, 0)) if u_first is None else u_first)  # u(0), u(1), ... imposed (u_first)

    def run_chunk(r0: int, r1: int):
        """Runs r0..r1-1 (independent of the other runs): their outputs and event rows."""
        rows = slice(r0, r1)
        outs = [a[rows] if on else a for a, on in ((y_out, rec["y"]), (u_out, rec["u"]), (e_out, rec["e"]),
                                                  (eta_out, rec["eta"]), (th_out, rec["theta_hat"]))]
        info = np.zeros((len(info_names), r1 - r0, N)) if rec_info else info_out
        # room for an event row at almost every step of a run (the closed-form laws' flags): a second pass
        # of the loop, when the rows do not fit, costs as much as the first
        cap_c = 4 * (r1 - r0) + 2 * N + 1024
        while True:
            ev_k, ev_run, ev_code = np.zeros(cap_c, np.int64), np.zeros(cap_c, np.int64), np.zeros(cap_c, np.int64)
            ev_data = np.zeros((cap_c, W))
            n_ev = loop(theta0[rows], c(P0), y_hist[rows], u_hist[rows], *shared,
                        theta_run[rows] if theta_run.shape[0] else theta_run, dist,
                        noise[rows] if plant.noise_std > 0 else noise, float(plant.noise_std), fpar, ipar,
                        gains[rows], law_idx, ref_pre, law_par, tables,
                        forced[rows] if u_first is not None else forced,
                        *outs, info, stop[rows], ev_k, ev_run, ev_code, ev_data)
            if n_ev <= cap_c:
                break
            cap_c = int(n_ev)  # deterministic: run again with room for every event
            for a in outs + [info]:
                a[...] = 0.0
        if rec_info:
            info_out[:, rows] = info
        return ev_k[:n_ev], ev_run[:n_ev] + r0, ev_code[:n_ev], ev_data[:n_ev]

    info = ENGINE_INFO[spec]
    if info["first_call_s"] is None:  # compile or load from the disk cache, timed alone (no runs)
        t0 = time.perf_counter()
        run_chunk(0, 0)
        _note_first_call(spec, time.perf_counter() - t0)
    # Runs are independent: split the batch over threads (the kernel releases the GIL).
    n_threads = max(1, min(int(threads), R // _MIN_RUNS_PER_THREAD))
    edges = np.linspace(0, R, n_threads + 1).astype(int)
    if n_threads == 1:
        chunks = [run_chunk(0, R)]
    else:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(n_threads) as pool:
            chunks = list(pool.map(run_chunk, edges[:-1], edges[1:]))
    ev_k, ev_run, ev_code, ev_data = (np.concatenate([ch[i] for ch in chunks]) for i in range(4))
    n_ev = ev_k.size

    # ---- after every run stopped the numpy engine leaves its rows at 0 (theta_hat, theta_true) / NaN (info)
    j_end = N if np.any(stop == N) else int(stop.max()) + 1
    theta_true_s = theta_true.copy()
    theta_true_s[j_end:] = 0.0
    if rec["theta_hat"]:
        th_out[:, j_end:] = 0.0

    series: dict[str, np.ndarray] = {}
    if wanted("k"):
        series["k"] = np.broadcast_to(np.arange(1, N + 1, dtype=float), (R, N))
    y_ref_s = np.array(y_ref, dtype=float)
    y_ref_s[j_end:] = 0.0
    for name, arr in (("y", y_out), ("u", u_out), ("e", e_out), ("eta", eta_out)):
        if rec[name]:
            series[name] = arr
        if name == "y" and wanted("y_ref"):
            series["y_ref"] = np.broadcast_to(y_ref_s, (R, N))
    if rec["theta_hat"]:
        series["theta_hat"] = th_out
    if wanted("theta_true"):
        series["theta_true"] = np.broadcast_to(theta_true_s, (R, N, p))
    consts = {"alpha": alpha} if isinstance(controller, WeightedOneStepAhead) else {}
    order = list(info_names) if info_names else list(consts)
    for name in order:
        if not wanted(name):
            continue
        if name in consts:
            rows_ = np.repeat(np.asarray(consts[name], float)[:, None], N, axis=1)
            rows_[np.arange(N)[None, :] > stop[:, None]] = np.nan  # a run's law info ends with it (as the loop's)
            rows_[:, j_end:] = np.nan
            series[name] = rows_
        else:
            arr = info_out[info_names.index(name)]
            if j_end < N:
                arr[:, j_end:] = np.nan
            series[name] = arr
    # the events are built when first read (EventList): their texts cost more than the loop of a law that
    # records one at most steps; the controller is copied, so that a later change of it cannot change them
    import copy
    import functools

    events = EventList(build=functools.partial(_events, copy.copy(controller), law, p, ev_k[:n_ev],
                                               ev_run[:n_ev], ev_code[:n_ev], ev_data[:n_ev], diverge_limit,
                                               copy.copy(estimator)))
    from dualopt.simulate import result_config

    cfg = result_config(config, plant, estimator, controller, N, R, ref_description)
    meta = {"engine": "compiled", "threads": n_threads, "specialisation": info["specialisation"],
            "numba_cache": info["cache"], "numba_cache_dir": info["cache_dir"],
            "compile_or_load_s": info["first_call_s"]}
    return BatchResult(config=cfg, series=series, events=events, stop_index=stop, meta=meta)


def _decision_events(controller, data, codes, ks, runs, rows) -> dict:
    """``row -> Event`` for the decision rows (status, degenerate, not global) of one law."""
    from dualopt.decision import StepDecision, decision_events

    params = {nm: data[:, q] for q, nm in enumerate(controller.args)}
    prob = controller._problem(params)
    E = rows.size
    status = np.where(codes < 10, codes, 0).astype(np.int8)
    dec = StepDecision(u=data[:, 8].copy(), status=status, iterations=np.zeros(E, np.int64),
                       bracket_valid=np.zeros(E, bool), degenerate=codes == EV_DEGEN, u_bracket=data[:, 7].copy(),
                       not_global=codes == EV_NOTGLOBAL, fell_back=np.zeros(E, bool), policy=controller.policy,
                       method=controller.method)
    out = {}
    ks_l, runs_l, rows_l = ks.tolist(), runs.tolist(), rows.tolist()
    for ev in decision_events(prob, dec, np.ones(E, bool), verify_global=True):
        j = ev.run
        k = ks_l[j]
        d = ev.data  # one dict per event (StepProblem.row_dicts): its step set in place
        if "k" in d:
            d["k"] = k
        out[rows_l[j]] = Event(k, runs_l[j], ev.kind, ev.message, d)
    return out


def _events(controller, law, p, ks, runs, codes, data, diverge_limit, estimator=None) -> list[Event]:
    """Turn the kernel's (k, run, code, data) rows into :class:`Event` objects, in the numpy engine's order.

    The decision events of the dual laws are made by the numpy engine's own
    :func:`dualopt.decision.decision_events`, from the problem rebuilt with the
    recorded parameters (one row per event) and the recorded decision flags.
    """
    from dualopt.controllers.base import b1_event
    from dualopt.controllers.certainty import cautious_nonfinite_event, pole_placement_degenerate_event, sylvester_event
    from dualopt.controllers.dual_pp import plant_model_nonfinite_event, stop_rule_event
    from dualopt import error_free as ef
    from dualopt.simulate import estimate_stop_event, input_stop_event, output_stop_event

    if ks.size == 0:
        return []
    group = _GROUP_OF[codes]
    order = np.lexsort((runs, group, ks))
    name = controller.name
    decided: dict[int, Event] = {}
    rows = np.flatnonzero((codes < 10) | (codes == EV_DEGEN) | (codes == EV_NOTGLOBAL))
    if rows.size and law in (LAW_PROJ, LAW_LS, LAW_WITTENMARK, LAW_DPP):
        decided = _decision_events(controller, data[rows], codes[rows], ks[rows], runs[rows], rows)
    out: list[Event] = []
    # Python ints and floats once for all rows (indexing numpy arrays row by row costs more than the events)
    ks_l, runs_l, codes_l = ks.tolist(), runs.tolist(), codes.tolist()
    names = getattr(controller, "OUTPUTS", ())
    law_rows = data[:, :len(names)].tolist()
    for i in order.tolist():
        k, r, c = ks_l[i], runs_l[i], codes_l[i]
        if c == EV_LAW:  # the closed-form laws' own events, from their outputs (the controller's step_events)
            out.extend(controller.step_events(k, r, dict(zip(names, law_rows[i]))))
            continue
        d = data[i]
        if c == EV_B1:
            out.append(b1_event(k, r, name, d[0], d[1]))
        elif c == EV_SYLV:
            out.append(sylvester_event(k, r, name, d[:p], d[p], bool(d[p + 1] != 0)))
        elif c == EV_PPDEG:
            out.append(pole_placement_degenerate_event(k, r, float(d[0])))
        elif c == EV_STOPRULE:
            out.append(stop_rule_event(k, r, name, float(d[0]), controller.delta))
        elif c == EV_PMNF:
            out.append(plant_model_nonfinite_event(k, r, name))
        elif c == EV_CAUNF:
            out.append(cautious_nonfinite_event(k, r, float(d[0]), float(d[1])))
        elif c == EV_EF_SHAPE:  # the error-free estimator's events (dualopt.error_free, the numpy engine's texts)
            out.extend(ef.shape_events(k, r, d[0], d[1], d[2], bool(d[3]), bool(d[4]), d[5], d[6], d[7], d[8], d[9],
                                       bool(d[10]), int(d[11]), estimator.rtol))
        elif c == EV_EF_CHANGE:
            out.append(ef.change_event(k, r, d[0], d[1], d[2], estimator.change_tol))
        elif c == EV_EF_DEP:
            out.append(ef.dependent_event(k, r, d[:p], d[p], d[p + 1], estimator.rtol))
        elif c == EV_EF_SING:
            out.append(ef.singular_event(k, r, d[:p * p].reshape(p, p)))
        elif int(i) in decided:
            out.append(decided[int(i)])
        elif c == EV_WNUM:
            out.append(controller.numerator_event(k, r, float(d[0])))
        elif c == EV_U:
            out.append(input_stop_event(k, r, d[0], d[1:1 + p].tolist(), d[1 + p:2 * p].tolist()))
        elif c == EV_Y:
            out.append(output_stop_event(k, r, d[0], diverge_limit))
        else:
            out.append(estimate_stop_event(k, r, d[:p].tolist(), d[p]))
    return out
