"""Value tests of dualopt/error_free.py (issue 16: mutants of the chapter 7 estimator), no closed loop.

The estimator is driven step by step on hand-made rows (as tests/test_error_free.py does for (7.13) and
(7.22)-(7.23)); its events, options, candidate fractions (7.28)-(7.29) and batch solve are compared with
values written out here.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from dualopt.controllers.base import StepContext
from dualopt.error_free import (
    ErrorFreeEstimator,
    _fractions,
    _solve_batch,
    change_event,
    dependent_event,
    error_system,
    independence_margin,
    independent,
    shape_core,
    shape_events,
    singular_event,
    window_gains,
)
from dualopt.errors import ConfigError


def ctx1(theta, y_hist, u_hist, y_ref=1.0, R=1, active=None):
    """A first-order (n = m = 1) context: z = [y(k-1)]."""
    z = np.full((R, 1), y_hist[0])
    ctx = StepContext.from_arrays(np.tile(theta, (R, 1)), z, np.full(R, y_ref), 1, 1,
                                  y_hist=np.tile(y_hist, (R, 1)), u_hist=np.tile(u_hist, (R, 1)))
    if active is not None:
        ctx.active[:] = active
    return ctx


def test_fractions_of_delta_max():
    assert _fractions(1).tolist() == [] and _fractions(0).tolist() == []
    assert _fractions(2).tolist() == [1.0]
    assert _fractions(9).tolist() == [1.0, -1.0, 0.5, -0.5, 0.75, -0.75, 0.25, -0.25]
    assert _fractions(13).tolist() == [1.0, -1.0, 0.5, -0.5, 0.75, -0.75, 0.25, -0.25, 0.875, -0.875, 0.625,
                                       -0.625]
    f = _fractions(20)
    assert f.size == 19 and f[12:16].tolist() == [0.375, -0.375, 0.125, -0.125] and f[16:].tolist() == [
        0.9375, -0.9375, 0.8125]


def test_options_config_and_refusal_texts():
    est = ErrorFreeEstimator(rtol=1e-5, change_tol=0.0, restart="continuous", max_tries=np.int64(3), fraction=1.0,
                             b1_min=0.5, escalate=np.bool_(False))
    assert est.config() == {"name": "error-free", "rtol": 1e-5, "change_tol": 0.0, "restart": "continuous",
                            "max_tries": 3, "fraction": 1.0, "b1_min": 0.5, "escalate": False}
    assert type(est.max_tries) is int and type(est.escalate) is bool
    assert ErrorFreeEstimator().config() == {"name": "error-free", "rtol": 1e-6, "change_tol": 1e-8,
                                             "restart": "on-change", "max_tries": 9, "fraction": 0.05,
                                             "b1_min": 1e-6, "escalate": True}
    assert ErrorFreeEstimator(max_tries=1).max_tries == 1
    cases = [({"rtol": 1.0}, "rtol: must satisfy 0 < rtol < 1 (row-normalised singular values are <= 1), got 1.0"),
             ({"rtol": 0.0}, "rtol: must satisfy 0 < rtol < 1 (row-normalised singular values are <= 1), got 0.0"),
             ({"change_tol": -1e-9}, "change_tol: must be >= 0, got -1e-09"),
             ({"restart": "never"}, "restart: must be one of on-change, continuous, got 'never'"),
             ({"max_tries": 0}, "max_tries: must be an integer >= 1, got 0"),
             ({"max_tries": True}, "max_tries: must be an integer >= 1, got True"),
             ({"max_tries": 2.0}, "max_tries: must be an integer >= 1, got 2.0"),
             ({"fraction": 0.0}, "fraction: must satisfy 0 < fraction <= 1 (7.28), got 0.0"),
             ({"fraction": 1.5}, "fraction: must satisfy 0 < fraction <= 1 (7.28), got 1.5"),
             ({"b1_min": 0.0}, "b1_min: must be > 0, got 0.0"),
             ({"escalate": 1}, "escalate: must be true or false, got 1"),
             ({"rtol": "x"}, "rtol: must be a number, got 'x'"),
             ({"change_tol": None}, "change_tol: must be a number, got None"),
             ({"fraction": float("nan")}, "fraction: must be finite, got nan"),
             ({"b1_min": "1e-6x"}, "b1_min: must be a number, got '1e-6x'")]
    for kw, text in cases:
        with pytest.raises(ConfigError) as err:
            ErrorFreeEstimator(**kw)
        assert str(err.value) == text


def test_init_state():
    est = ErrorFreeEstimator()
    est._pending_delta = (3, np.ones(2))
    st = est.init(np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]))
    assert est._live is st and est._pending_delta is None
    assert st.rows.shape == (2, 3, 3) and not st.rows.any() and st.ys.shape == (2, 3) and not st.ys.any()
    assert st.count.tolist() == [0, 0] and st.count.dtype.kind == "i" and st.windows.tolist() == [0, 0]
    assert st.windows.dtype.kind == "i" and st.identified.tolist() == [False, False] and st.identified.dtype == bool
    assert st.delta_sum.tolist() == [0.0, 0.0] and st.P is None
    np.testing.assert_array_equal(st.theta_hat, [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])


def test_event_texts():
    data = {"u_c": 0.5, "delta": 0.25, "u": 0.75, "tries": 3, "margin": 0.1, "lookahead_margin": 0.2,
            "window_row": 2, "delta_max_7_28": 0.3, "window_delta_sum": 0.4, "rtol": 1e-6, "beyond_7_28": False}
    ev = shape_events(5, 1, 0.5, 0.25, 2, True, True, 0.1, 0.2, 2, 0.3, 0.4, False, 9, 1e-6)
    assert [(e.k, e.run, e.kind) for e in ev] == [(5, 1, "input-modified")]
    assert ev[0].message == ("u(4) = u_c + delta (7.25), delta = 0.25: rank test (Theorem 7.1, (7.22)-(7.23)), "
                             "try 3")
    assert ev[0].data == data
    ev = shape_events(5, 1, 0.5, 0.25, 0, True, True, 0.1, np.inf, 2, 0.3, 0.4, True, 9, 1e-6)
    assert ev[0].message == ("u(4) = u_c + delta (7.25), delta = 0.25: zero-mean compensation (7.29); no input "
                             "within the 5 % rule (7.28) passed, so |delta| <= fraction * |h| was used "
                             "(escalate=True)")
    assert ev[0].data == data | {"tries": 1, "lookahead_margin": None, "beyond_7_28": True}
    ev = shape_events(7, 2, 1.0, 0.0, 4, False, True, 0.1, 1e-9, 1, 0.3, 0.0, False, 9, 1e-6)
    assert [(e.k, e.run, e.kind) for e in ev] == [(7, 2, "independence-failed")]
    assert ev[0].message == ("no input in 9 tries passed the test of section 7.3 (look-ahead (7.23) failed, row "
                             "independent); used delta = 0")
    assert ev[0].data["tries"] == 9 and ev[0].data["u"] == 1.0
    ev = shape_events(7, 0, 1.0, -0.125, 4, False, False, 0.0, 0.0, 1, 0.3, 0.0, False, 5, 1e-6)
    assert [e.kind for e in ev] == ["independence-failed", "input-modified"]
    assert ev[0].message == ("no input in 5 tries passed the test of section 7.3 (row dependent for every try: it "
                             "will be skipped); used delta = -0.125")
    assert ev[1].message.endswith("try 5") and ev[0].data is ev[1].data
    assert shape_events(7, 0, 1.0, 0.0, 0, True, True, 0.5, 0.5, 1, 0.3, 0.0, False, 9, 1e-6) == []

    ev = change_event(9, 2, -0.5, 4.0, 0, 1e-8)
    assert (ev.k, ev.run, ev.kind) == (9, 2, "change-detected")
    assert ev.message == "|e(9)| = 0.5 > change_tol * scale (1e-08 * 4): new window from this row (Fig. 7.1)"
    assert ev.data == {"e": -0.5, "scale": 4.0, "dropped_rows": 0}
    ev = change_event(9, 2, 0.5, 4.0, np.int64(2), 1e-8)
    assert ev.message.endswith("(Fig. 7.1), 2 earlier rows dropped") and ev.data["dropped_rows"] == 2
    assert type(ev.data["dropped_rows"]) is int

    ev = dependent_event(4, 0, np.array([1.0, 2.0]), 1e-13, np.int64(1), 1e-6)
    assert (ev.k, ev.run, ev.kind) == (4, 0, "row-dependent")
    assert ev.message == ("h(3) is dependent on the window's rows (margin 1.00e-13 <= rtol 1e-06): row skipped, "
                          "window continues")
    assert ev.data == {"h": [1.0, 2.0], "margin": 1e-13, "window_rows": 1}
    ev = singular_event(6, 1, np.eye(2))
    assert (ev.k, ev.run, ev.kind) == (6, 1, "window-singular")
    assert ev.message == "H_{n+m} could not be solved (singular to working precision): theta_hat held, new window"
    assert ev.data == {"H": [[1.0, 0.0], [0.0, 1.0]]}


def test_solve_batch_flags_exactly_singular_runs():
    H = np.array([np.eye(2) * 2.0, [[1.0, 2.0], [2.0, 4.0]], [[0.0, 1.0], [1.0, 0.0]]])
    B = np.array([[[2.0], [4.0]], [[1.0], [1.0]], [[3.0], [5.0]]])
    sol, ok = _solve_batch(H, B)
    assert ok.tolist() == [True, False, True] and ok.dtype == bool
    np.testing.assert_array_equal(sol[:, :, 0], [[1.0, 2.0], [0.0, 0.0], [5.0, 3.0]])
    sol, ok = _solve_batch(H[[0, 2]], B[[0, 2]])
    assert ok.tolist() == [True, True] and ok.dtype == bool
    np.testing.assert_array_equal(sol[:, :, 0], [[1.0, 2.0], [5.0, 3.0]])


def test_window_gains_and_error_system_with_given_gains():
    H = np.array([[2.0, 1.0], [1.0, 3.0]])
    K = window_gains(H)
    np.testing.assert_allclose(K, np.linalg.inv(H), rtol=1e-14)
    np.testing.assert_allclose(error_system(H, K), 0.0, atol=1e-15)
    # other gains: A = [I - K2 h2'][I - K1 h1'] (7.6), B(first) applied first
    K2 = np.array([[0.1, 0.0], [0.0, 0.2]])
    B1 = np.eye(2) - np.outer(K2[:, 0], H[0])
    B2 = np.eye(2) - np.outer(K2[:, 1], H[1])
    np.testing.assert_allclose(error_system(H, K2), B2 @ B1, rtol=1e-14)
    np.testing.assert_allclose(error_system(H[None], K2[None])[0], B2 @ B1, rtol=1e-14)


def test_independence_margin_shapes():
    rows = np.array([[[1.0, 0.0], [0.0, 2.0]], [[1.0, 1.0], [2.0, 2.0]]])
    m = independence_margin(rows)
    assert m.shape == (2,)
    np.testing.assert_allclose(m, [1.0, 0.0], atol=1e-15)
    assert independence_margin(rows[0]).shape == () and float(independence_margin(rows[0])) == pytest.approx(1.0)
    assert independence_margin(np.array([[3.0, 4.0]])) == pytest.approx(1.0)
    assert independence_margin(np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])) == 0.0  # more rows than columns
    assert independence_margin(np.array([[1.0, np.inf], [0.0, 1.0]])) == 0.0
    # a zero row: exactly 0 (the smallest singular value of the normalised stack would be round-off, 2e-17 here)
    assert independence_margin(np.array([[0.0, 0.0, 0.0], [-1.0, 9.0, -4.0]])) == 0.0


def test_update_refuses_a_wrong_regressor_and_keeps_inactive_runs():
    est = ErrorFreeEstimator()
    st = est.init(np.zeros((2, 2)))
    with pytest.raises(ConfigError) as err:
        est.update(st, np.zeros((2, 3)), np.zeros(2), k=1)
    assert str(err.value) == "h: regressor shape (2, 3) does not match theta_hat (2, 2)"
    upd = est.update(st, np.array([[1.0, 2.0], [3.0, 1.0]]), np.array([1.0, 2.0]), active=np.array([False, True]))
    assert upd.state.count.tolist() == [0, 1] and est._live is upd.state
    np.testing.assert_array_equal(upd.state.rows[1, 0], [3.0, 1.0])
    assert upd.state.ys[1, 0] == 2.0 and not upd.state.rows[0].any()
    np.testing.assert_array_equal(upd.e, [1.0, 2.0])
    np.testing.assert_array_equal(upd.K, 0.0)
    assert upd.events == []


def test_window_end_change_and_dependent_row():
    theta = np.array([0.5, 2.0])  # y(k) = 0.5 y(k-1) + 2 u(k-1)
    est = ErrorFreeEstimator()
    st = est.init(np.array([[0.0, 1.0]]))
    h1, h2 = np.array([[1.0, 0.5]]), np.array([[2.0, -1.0]])
    upd = est.update(st, h1, h1 @ theta, k=1)
    assert upd.state.count.tolist() == [1] and not upd.state.identified[0] and upd.events == []
    # a row proportional to h1 is dependent: skipped with an event, the window keeps one row
    dep = est.update(upd.state, 3.0 * h1, 3.0 * h1 @ theta, k=2)
    assert [(e.k, e.run, e.kind) for e in dep.events] == [(2, 0, "row-dependent")]
    assert dep.events[0].data["window_rows"] == 1 and dep.events[0].data["h"] == [3.0, 1.5]
    assert dep.events[0].data["margin"] < 1e-12 and dep.state.count.tolist() == [1]
    # a row whose output is not finite is not collected either
    nan = est.update(upd.state, h2, np.array([np.nan]), k=2)
    assert nan.state.count.tolist() == [1] and [e.kind for e in nan.events] == ["row-dependent"]
    end = est.update(dep.state, h2, h2 @ theta, k=3)
    np.testing.assert_allclose(end.theta_hat[0], theta, rtol=1e-14)  # (7.21)
    H = np.vstack([h1, h2])
    np.testing.assert_allclose(end.K[0], np.linalg.solve(H, [0.0, 1.0]), rtol=1e-14)  # (7.20), last row
    assert end.state.identified.tolist() == [True] and end.state.windows.tolist() == [1]
    assert end.state.count.tolist() == [0] and end.state.delta_sum.tolist() == [0.0] and end.events == []
    assert abs(end.eta[0]) < 1e-14 and end.e[0] == pytest.approx((h2 @ theta - h2 @ [0.0, 1.0])[0])
    # identified: an output the estimate explains is not collected (on-change) ...
    quiet = est.update(end.state, h1, h1 @ theta, k=4)
    assert quiet.state.count.tolist() == [0] and quiet.events == [] and quiet.state.identified[0]
    # ... a changed parameter is detected and opens a new window with this row
    y_new = h1 @ np.array([0.5, 3.0])
    ch = est.update(end.state, h1, y_new, k=4)
    e = float(y_new[0] - h1[0] @ theta)
    scale = abs(y_new[0]) + np.linalg.norm(h1) * np.linalg.norm(theta)
    assert [(ev.k, ev.kind) for ev in ch.events] == [(4, "change-detected")]
    assert ch.events[0].data == {"e": pytest.approx(e, rel=1e-14), "scale": pytest.approx(scale, rel=1e-14),
                                 "dropped_rows": 0}
    assert ch.state.count.tolist() == [1] and not ch.state.identified[0] and ch.state.windows.tolist() == [1]
    # below change_tol * scale: no change
    tol = abs(e) / scale
    assert est.update(end.state, h1, y_new, k=4).events  # default 1e-8
    assert ErrorFreeEstimator(change_tol=tol * 1.01).update(end.state, h1, y_new, k=4).events == []
    assert ErrorFreeEstimator(change_tol=tol * 0.99).update(end.state, h1, y_new, k=4).events != []


def test_continuous_restart_collects_after_identification():
    """(Not named *continuous_windows*: the mutation selection leaves out test_error_free.py's loops by that name.)"""
    theta = np.array([0.5, 2.0])
    est = ErrorFreeEstimator(restart="continuous")
    st = est.init(np.array([[0.0, 1.0]]))
    h1, h2 = np.array([[1.0, 0.5]]), np.array([[2.0, -1.0]])
    st = est.update(st, h1, h1 @ theta, k=1).state
    st = est.update(st, h2, h2 @ theta, k=2).state
    assert st.identified[0] and st.windows.tolist() == [1]
    st = est.update(st, h1, h1 @ theta, k=3).state
    assert st.count.tolist() == [1]  # collected: windows follow each other
    # a change in the middle of a window drops the rows collected before it
    upd = est.update(st, h2, h2 @ np.array([0.5, 3.0]), k=4)
    assert [e.kind for e in upd.events] == ["change-detected"] and upd.events[0].data["dropped_rows"] == 1
    assert upd.events[0].message.endswith("1 earlier rows dropped")
    assert upd.state.count.tolist() == [1]
    np.testing.assert_array_equal(upd.state.rows[0, 0], h2[0])


def test_shape_input_passes_through_without_a_window_or_for_idle_runs():
    est = ErrorFreeEstimator()
    u, ev = est.shape_input(ctx1([0.7, 0.5], [0.8, 0.0], [0.3, 0.0]), np.array([0.2]))
    assert u.tolist() == [0.2] and ev == [] and est._pending_delta is None  # no init yet
    est.init(np.array([[0.7, 0.5], [0.7, 0.5]]))
    u, ev = est.shape_input(ctx1([0.7, 0.5], [0.8, 0.0], [0.3, 0.0]), 0.2)  # another batch size
    assert u.tolist() == [0.2] and est._pending_delta is None
    st = est.init(np.array([[0.7, 0.5], [0.7, 0.5]]))
    st = est.update(st, np.array([[0.8, 0.3], [0.8, 0.3]]), np.array([0.71, 0.71]), k=1).state
    ctx = ctx1([0.7, 0.5], [0.71, 0.8], [0.3, 0.0], R=2, active=[True, False])
    u_bad = 0.71 * 0.3 / 0.8  # (7.13): this u makes the row dependent on the first
    u, ev = est.shape_input(ctx, np.array([u_bad, u_bad]))
    assert u[1] == u_bad and u[0] != u_bad and [(e.run, e.kind) for e in ev] == [(0, "input-modified")]
    k, delta = est._pending_delta
    assert k == ctx.k and delta[1] == 0.0 and delta[0] == pytest.approx(u[0] - u_bad)
    assert ev[0].data["window_row"] == 2 and ev[0].data["window_delta_sum"] == delta[0]
    # the delta reaches the window's sum at the update of the same step only
    upd = est.update(st, np.array([[0.71, u[0]], [0.71, u[1]]]), np.array([1.0, 1.0]), k=ctx.k)
    assert est._pending_delta is None
    np.testing.assert_array_equal(upd.state.windows, [1, 0])  # run 0 completes its window, run 1 (dependent) not
    u, ev = est.shape_input(ctx, np.array([np.nan, u_bad]))
    assert np.isnan(u[0]) and ev == []
    est2 = ErrorFreeEstimator()
    st2 = est2.init(np.array([[0.7, 0.5]]))
    st2 = est2.update(st2, np.array([[0.8, 0.3]]), np.array([0.71]), k=1).state
    est2.shape_input(ctx1([0.7, 0.5], [0.71, 0.8], [0.3, 0.0]), np.array([u_bad]))
    upd = est2.update(st2, np.array([[0.71, 0.0]]), np.array([1.0]), k=ctx.k + 1)  # another step: no delta
    assert upd.state.delta_sum.tolist() == [0.0]


def test_shaping_bound_7_28_and_compensation_7_29():
    # n = m = 1, theta_hat = [0.7, b1]: |b1 delta| <= 0.05 |y*| (7.28); y* = 0: <= 0.05
    u_bad = 0.71 * 0.3 / 0.8
    for b1, y_ref, bound in ((0.5, 2.0, 0.1), (-0.25, -1.0, 0.05), (0.5, 0.0, 0.05), (1e-9, 1.0, 0.05), (0.1, 2.0, 0.1)):
        est = ErrorFreeEstimator(escalate=False)
        st = est.init(np.array([[0.7, b1]]))
        est.update(st, np.array([[0.8, 0.3]]), np.array([0.71]), k=1)
        u, ev = est.shape_input(ctx1([0.7, b1], [0.71, 0.8], [0.3, 0.0], y_ref=y_ref), np.array([u_bad]))
        d_max = bound / max(abs(b1), 1e-6)
        assert ev[0].data["delta_max_7_28"] == pytest.approx(d_max, rel=1e-14)
        # the first try (no delta so far) is 0, the second + delta_max
        assert ev[0].data["tries"] == 2 and ev[0].data["delta"] == pytest.approx(d_max, rel=1e-14)
        assert not ev[0].data["beyond_7_28"]  # a try within (7.28)
    # two tries only (max_tries = 2: the compensation and delta_max), the first dependent: the second is tried
    est = ErrorFreeEstimator(max_tries=2, escalate=False)
    st = est.init(np.array([[0.7, 0.5]]))
    est.update(st, np.array([[0.8, 0.3]]), np.array([0.71]), k=1)
    u, ev = est.shape_input(ctx1([0.7, 0.5], [0.71, 0.8], [0.3, 0.0], y_ref=2.0), np.array([u_bad]))
    assert [e.kind for e in ev] == ["input-modified"] and ev[0].data["tries"] == 2 and ev[0].data["delta"] == 0.2
    # every try dependent (|b1_hat| = 1e6: delta_max = 1e-7, no escalation): the try of largest margin is used,
    # here -delta_max (try 3; the margin of the row with u_c - 1e-7 is the larger of the two +-1e-7 rows)
    est = ErrorFreeEstimator(escalate=False)
    st = est.init(np.array([[0.7, 1e6]]))
    est.update(st, np.array([[0.8, 0.3]]), np.array([0.71]), k=1)
    u, ev = est.shape_input(ctx1([0.7, 1e6], [0.71, 0.8], [0.3, 0.0], y_ref=2.0), np.array([u_bad]))
    assert [e.kind for e in ev] == ["independence-failed", "input-modified"] and ev[1].message.endswith("try 3")
    assert ev[0].data["delta"] == pytest.approx(-1e-7, rel=1e-12) and 0.0 < ev[0].data["margin"] < 1e-6
    assert ev[0].data["tries"] == 9 and ev[0].data["rtol"] == 1e-6 and ev[0].message.startswith("no input in 9 tries")
    # a positive delta sum so far: the compensation (here dependent) first, then the fractions downwards
    est = ErrorFreeEstimator(escalate=False)
    st = est.init(np.array([[0.7, 0.5]]))
    st = est.update(st, np.array([[0.8, 0.3]]), np.array([0.71]), k=1).state
    st.delta_sum[:] = 0.04
    u, ev = est.shape_input(ctx1([0.7, 0.5], [0.71, 0.8], [0.3, 0.0], y_ref=2.0), np.array([u_bad + 0.04]))
    assert ev[0].data["tries"] == 2 and ev[0].data["delta"] == pytest.approx(-0.2, rel=1e-14)  # -delta_max
    # no try within (7.28) passes (|b1_hat| = 1e6: delta_max = 1e-7): escalate to fraction * |h(k-1)|
    est = ErrorFreeEstimator()
    st = est.init(np.array([[0.7, 1e6]]))
    est.update(st, np.array([[0.8, 0.3]]), np.array([0.71]), k=1)
    u, ev = est.shape_input(ctx1([0.7, 1e6], [0.71, 0.8], [0.3, 0.0], y_ref=2.0), np.array([u_bad]))
    assert ev[0].data["tries"] == 10 and ev[0].data["beyond_7_28"]
    assert ev[0].data["delta"] == pytest.approx(0.05 * np.hypot(0.71, u_bad), rel=1e-14)  # |h| = |(y(k-1), u_c)|
    # a window whose delta sum is positive: the compensation -sum / (rows left) comes first, and passes
    est = ErrorFreeEstimator()
    st = est.init(np.array([[0.7, 0.5, 0.1]]))  # n = 2, m = 1: three rows
    st = est.update(st, np.array([[0.8, 0.1, 0.3]]), np.array([0.71]), k=1).state
    st.delta_sum[:] = 0.04
    ctx = StepContext.from_arrays(np.array([[0.7, 0.5, 0.1]]), np.array([[0.71, 0.8]]), np.array([1.0]), 2, 1,
                                  y_hist=np.array([[0.71, 0.8]]), u_hist=np.array([[0.3]]))
    u, ev = est.shape_input(ctx, np.array([0.9]))
    assert [e.kind for e in ev] == ["input-modified"] and ev[0].data["tries"] == 1
    assert ev[0].data["delta"] == pytest.approx(-0.04 / 2, rel=1e-14) and ev[0].message.endswith("(7.29)")
    st.delta_sum[:] = 10.0  # clipped to delta_max = 0.05 |y*| / |b1_hat| = 0.05 / 0.1
    u, ev = est.shape_input(ctx, np.array([0.9]))
    assert ev[0].data["delta"] == pytest.approx(-0.5, rel=1e-14) and ev[0].data["delta_max_7_28"] == 0.5
    # the window's last row: the whole sum is compensated at once (rows left = 1), clipped from above too
    st = est.update(st, np.array([[0.71, 0.8, 0.9]]), np.array([1.3]), k=2).state
    ctx = StepContext.from_arrays(np.array([[0.7, 0.5, 0.1]]), np.array([[1.3, 0.71]]), np.array([1.0]), 2, 1,
                                  y_hist=np.array([[1.3, 0.71]]), u_hist=np.array([[0.9]]))
    assert st.count.tolist() == [2]
    for total, delta in ((0.04, -0.04), (-10.0, 0.5)):
        st.delta_sum[:] = total
        u, ev = est.shape_input(ctx, np.array([0.2]))
        assert ev[0].data["tries"] == 1 and ev[0].data["delta"] == pytest.approx(delta, rel=1e-14)
        assert not ev[0].data["beyond_7_28"]  # the compensation is within (7.28), also when positive


def test_helpers_with_two_batch_axes_and_a_valid_mask():
    H = np.array([[2.0, 1.0], [1.0, 3.0]])
    H4 = np.broadcast_to(H, (2, 3, 2, 2)) * np.arange(1.0, 7.0).reshape(2, 3, 1, 1)  # (..., p, p): two lead axes
    np.testing.assert_allclose(window_gains(H4), np.linalg.inv(H4), rtol=1e-14)
    np.testing.assert_allclose(error_system(H4), 0.0, atol=1e-14)
    rows = np.array([[[1.0, 0.0], [2.0, 0.0]], [[1.0, 0.0], [0.0, 1.0]]])  # (R, L, p) = (2, 2, 2)
    valid = np.array([[True, False], [True, True]])
    np.testing.assert_allclose(independence_margin(rows, valid), [1.0, 1.0], atol=1e-15)  # run 0: one row only
    np.testing.assert_allclose(independence_margin(rows), [0.0, 1.0], atol=1e-15)  # run 0: dependent rows
    assert independent(rows, valid).tolist() == [True, True] and independent(rows).tolist() == [False, True]
    # the test is margin > rtol: a margin of exactly rtol fails it
    assert independence_margin(rows[1], [False, False]) == 1.0 and not independent(rows[1], [False, False], rtol=1.0)
    # a row whose squared norm overflows is not finite: margin 0, without a floating-point warning
    assert independence_margin(np.array([[1e200, 1.0], [0.0, 1.0]])) == 0.0
    est = ErrorFreeEstimator()
    now, nxt = est.margins(ctx1([0.7, 0.5], [0.8, 0.0], [0.3, 0.0]), np.array([[1e200, 0.2]]), est.init([[0.7, 0.5]]))
    assert now[0, 0] == 0.0 and now[0, 1] == pytest.approx(1.0, abs=1e-15) and nxt[0, 0] == 0.0 and 0.0 < nxt[0, 1] < 1
    # the margins do not depend on the caller's floating-point error state (a normalised entry that underflows, an
    # infinite candidate: 0 * inf in the look-ahead row)
    with np.errstate(all="raise"):
        assert independence_margin(np.array([[1e-300, 1e10], [1.0, 0.0]])) == pytest.approx(1.0, abs=1e-15)
        now, nxt = est.margins(ctx1([0.7, 0.5], [0.8, 0.0], [0.3, 0.0]), np.array([[np.inf, 0.2]]),
                               est.init([[0.7, 0.5]]))
    assert now[0, 0] == 0.0 and now[0, 1] == pytest.approx(1.0, abs=1e-15) and nxt[0, 0] == 0.0 and 0.0 < nxt[0, 1] < 1


def test_the_one_step_gain_is_refused():
    with pytest.raises(NotImplementedError) as err:
        ErrorFreeEstimator().gain(None, None)
    assert str(err.value) == "the error-free estimator updates once per window; see update()"


def _shape(window, th, z, u, n, m, *, rtol=1e-6, max_tries=9, escalate=False, y_ref=1.0, delta_sum=0.0,
           b1_min=1e-6, stale_now=None, stale_next=None):
    """shape_core for one run (fraction 0.05) on a window of the rows ``window``; returns its 10 results as a
    dict and its work arrays cand, beyond_t, mnow, mnext (``stale_*``: what these held before the call)."""
    p = n + m
    fr = _fractions(max_tries)
    T = 1 + fr.size * (2 if escalate else 1)
    cand, beyond_t = np.zeros((1, T)), np.zeros((1, T))
    mnow = np.zeros((1, T)) if stale_now is None else np.array([stale_now], float)
    mnext = np.zeros((1, T)) if stale_next is None else np.array([stale_next], float)
    rows = np.zeros((1, p, p))
    rows[0, :len(window)] = window
    out = shape_core(np.array([u], float), np.array([True]), np.array([th], float), np.array([z], float),
                     np.array([y_ref]), n, m, rows, np.array([len(window)]), np.array([delta_sum]), rtol, fr, 0.05,
                     b1_min, escalate, cand, beyond_t, mnow, mnext, *ErrorFreeEstimator()._work(T, p))
    names = ("u", "delta", "choice", "found_ok", "found_now", "margin", "lookahead", "beyond", "d_728", "T")
    res = dict(zip(names, out))
    assert res["choice"].dtype.kind == "i"  # an index of a try
    assert res["found_ok"].dtype == bool and res["found_now"].dtype == bool and res["beyond"].dtype == bool
    assert res["margin"].dtype == float and res["lookahead"].dtype == float
    return res, cand[0], beyond_t[0], mnow[0], mnext[0]


# n = 2, m = 1 on geometric outputs y(k-2), y(k-1), y(k) = y2, y1, y0 (case (2) of Example 1): every h(k-1) leaves the
# direction of u(k) in the span, so the look-ahead (7.23) holds iff y_hat(k) != y0^2 / y1; h(k-1) is dependent on
# the window's row [y1, y2, u1] iff u(k-1) = u722 = y0 u1 / y1 (7.22)
Y0, Y1, Y2, U1 = 1.2, 0.6, 0.3, 0.4
U722 = Y0 * U1 / Y1
A2 = -0.2


def _a1(b1, u):
    """a1 that makes y_hat(k) = a1 y0 + a2 y1 + b1 u equal y0^2 / y1: the look-ahead fails at u(k-1) = u."""
    return (Y0 ** 2 / Y1 - A2 * Y1 - b1 * u) / Y0


def test_shape_core_fallbacks_when_no_try_passes_both_tests():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # b1_hat = 0 (b1_min = 1: delta_max = 0.05): y_hat does not depend on u, the look-ahead fails for every try;
        # the first try (u722) is dependent: the first independent try is used (try 1), not the largest margin (2)
        res, cand, _, mnow, mnext = _shape([[Y1, Y2, U1]], [_a1(0.0, 0.0), A2, 0.0], [Y0, Y1], U722, 2, 1,
                                           b1_min=1.0)
        assert cand.tolist() == pytest.approx([0.0, 0.05, -0.05, 0.025, -0.025, 0.0375, -0.0375, 0.0125, -0.0125],
                                              rel=1e-14)
        assert mnow[0] < 1e-12 and np.all(mnow[1:] > 1e-3) and np.all(mnext < 1e-12)
        assert int(np.argmax(mnow)) == 2 and mnow[2] > mnow[1]
        assert res["choice"].tolist() == [1] and res["delta"].tolist() == [0.05] and res["u"] == U722 + 0.05
        assert res["found_ok"].tolist() == [False] and res["found_now"].tolist() == [True]
        assert res["margin"].tolist() == [mnow[1]] and res["lookahead"].tolist() == [mnext[1]]
        assert res["beyond"].tolist() == [False] and res["d_728"].tolist() == [0.05] and res["T"] == 9
        # every try dependent (n = m = 1, u_c = 0 on the row [0.8, 0]; |b1_hat| = 1e6: |delta| <= 1e-7): the try of
        # largest margin (+-delta_max, tries 1, 2: the first of them if they tie), not the first try
        res, cand, _, mnow, mnext = _shape([[0.8, 0.0]], [0.7, 1e6], [0.71], 0.0, 1, 1, y_ref=2.0)
        best = int(np.argmax(mnow))  # the first of ties
        assert np.all(mnow < 1e-6) and best in (1, 2) and mnow[0] == 0.0 and np.all(np.isinf(mnext))
        assert res["choice"].tolist() == [best] and res["delta"].tolist() == [cand[best]] and abs(cand[best]) == pytest.approx(1e-7)
        assert res["found_ok"].tolist() == [False] and res["found_now"].tolist() == [False]
        assert res["margin"].tolist() == [mnow[best]]
        # y(k-1) = 1e200: ||h(k-1)||^2 overflows, so every try has margin 0: the first of the ties (delta 0)
        res, _, _, mnow, _ = _shape([[0.8, 0.3]], [0.7, 0.5], [1e200], 0.3, 1, 1, y_ref=2.0)
        assert mnow.tolist() == [0.0] * 9 and res["choice"].tolist() == [0] and res["delta"].tolist() == [0.0]
        assert res["found_ok"].tolist() == [False] and res["found_now"].tolist() == [False]


def test_shape_core_first_passing_try_and_its_tests():
    b1 = 0.5  # delta_max = 0.05 / 0.5 = 0.1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # u_c = u722 (dependent): try 1 passes both tests and is used, although the last try (u722 - 0.025)
        # fails the look-ahead
        res, _, _, mnow, mnext = _shape([[Y1, Y2, U1]], [_a1(b1, U722 - 0.025), A2, b1], [Y0, Y1], U722, 2, 1)
        assert mnow[0] < 1e-12 and np.all(mnow[1:] > 1e-3) and np.all(mnext[1:8] > 1e-5) and mnext[8] < 1e-12
        assert res["choice"].tolist() == [1] and res["delta"].tolist() == [0.1]
        assert res["found_ok"].tolist() == [True] and res["found_now"].tolist() == [True]
        assert res["margin"].tolist() == [mnow[1]] and res["lookahead"].tolist() == [mnext[1]]
        h = np.array([Y0, Y1, U722 + 0.1])  # try 1's row; its look-ahead row with u(k) = 0 (7.23)
        y_hat = h @ [_a1(b1, U722 - 0.025), A2, b1]
        assert mnext[1] == pytest.approx(float(independence_margin(np.array([[Y1, Y2, U1], h, [y_hat, Y0, 0.0]]))),
                                         rel=1e-9)
        # the work arrays may hold a former step's margins (the compiled engine reuses them between steps): the
        # decision to compute the other tries reads the first try's own margins only
        u_bad = 0.71 * 0.3 / 0.8  # (7.13): dependent on the row [0.8, 0.3]
        res = _shape([[0.8, 0.3]], [0.7, 0.5], [0.71], u_bad, 1, 1, y_ref=2.0, stale_now=[0.0, 1.0] + [0.0] * 7)[0]
        assert res["choice"].tolist() == [1] and res["delta"].tolist() == [0.2] and res["found_ok"].tolist() == [True]
        u_la = U722 + 0.3  # independent, but the look-ahead fails there
        res, _, _, mnow, mnext = _shape([[Y1, Y2, U1]], [_a1(b1, u_la), A2, b1], [Y0, Y1], u_la, 2, 1,
                                        stale_next=[0.0, 1.0] + [0.0] * 7)
        assert mnow[0] > 0.1 and mnext[0] < 1e-12
        assert res["choice"].tolist() == [1] and res["delta"].tolist() == [0.1] and res["found_ok"].tolist() == [True]
        # a margin exactly rtol fails: the independence margin of the first try ...
        first = _shape([[0.8, 0.3]], [0.7, 0.5], [0.71], u_bad + 0.01, 1, 1, y_ref=2.0)
        assert first[0]["choice"].tolist() == [0] and first[3][0] > 1e-3
        res = _shape([[0.8, 0.3]], [0.7, 0.5], [0.71], u_bad + 0.01, 1, 1, y_ref=2.0, rtol=first[3][0])[0]
        assert res["choice"].tolist() == [1] and res["delta"].tolist() == [0.2]
        # ... and its look-ahead margin
        first = _shape([[Y1, Y2, U1]], [_a1(b1, u_la), A2, b1], [Y0, Y1], u_la + 0.001, 2, 1)
        assert first[0]["choice"].tolist() == [0] and first[3][0] > first[4][0] > 1e-6
        res = _shape([[Y1, Y2, U1]], [_a1(b1, u_la), A2, b1], [Y0, Y1], u_la + 0.001, 2, 1, rtol=first[4][0])[0]
        assert res["choice"].tolist() == [1] and res["delta"].tolist() == [0.1] and res["found_ok"].tolist() == [True]


def test_shape_core_escalated_tries():
    # |b1_hat| = 1e6: delta_max = 1e-7; beyond (7.28) the same signed fractions of 0.05 |h(k-1)|
    u_c = 0.3
    res, cand, beyond_t, _, _ = _shape([[0.8, 0.3]], [0.7, 1e6], [0.71], u_c, 1, 1, y_ref=2.0, escalate=True,
                                       delta_sum=-1.0)
    fr = _fractions(9)
    d_esc = 0.05 * np.sqrt(0.71 ** 2 + u_c ** 2)
    assert res["T"] == 17 and cand[0] == pytest.approx(1e-7, rel=1e-12)  # the compensation, clipped to delta_max
    np.testing.assert_allclose(cand[1:9], fr * 1e-7, rtol=1e-12)
    np.testing.assert_allclose(cand[9:], fr * d_esc, rtol=1e-14)
    assert beyond_t.tolist() == [0.0] * 9 + [1.0] * 8


def test_update_core_edges_of_its_tests_and_the_window_sum():
    theta = np.array([0.5, 2.0])
    h1 = np.array([[1.0, 0.5]])  # h1 @ theta = 1.5 exactly
    # change_tol = 0: an identified run whose output is explained exactly (e = 0) is no change
    est = ErrorFreeEstimator(change_tol=0.0)
    st = est.init(theta[None])
    st.identified[:] = True
    upd = est.update(st, h1, np.array([1.5]), k=3)
    assert upd.events == [] and upd.e.tolist() == [0.0] and upd.state.count.tolist() == [0]
    assert upd.state.identified.tolist() == [True]
    # continuous windows: a change drops the window's rows and its delta sum; the row starts a new window
    est = ErrorFreeEstimator(restart="continuous")
    st = est.init(theta[None])
    st = est.update(st, np.array([[2.0, -1.0]]), np.array([0.0]), k=1).state  # collected, e = 0: no change
    assert st.count.tolist() == [1] and st.identified.tolist() == [False]
    st.identified[:] = True
    st.delta_sum[:] = 0.25
    upd = est.update(st, h1, np.array([2.0]), k=2)
    assert [e.kind for e in upd.events] == ["change-detected"] and upd.events[0].data["dropped_rows"] == 1
    assert upd.state.count.tolist() == [1] and upd.state.delta_sum.tolist() == [0.0]
    np.testing.assert_array_equal(upd.state.rows[0, 0], h1[0])
    # a row dependent on the window is not collected whatever its output (0, or negative)
    est = ErrorFreeEstimator()
    st = est.update(est.init(np.zeros((1, 2))), h1, np.array([1.0]), k=1).state
    for y in (0.0, -2.0):
        dep = est.update(st, 3.0 * h1, np.array([y]), k=2)
        assert [e.kind for e in dep.events] == ["row-dependent"] and dep.state.count.tolist() == [1]
    # the rank test is margin > rtol: a row whose margin is exactly rtol is dependent
    h2 = np.array([[2.0, -1.0]])
    margin = ErrorFreeEstimator(rtol=0.999999).update(st, h2, np.array([1.0]), k=2).events[0].data["margin"]
    assert 0.1 < margin < 0.999999
    dep = ErrorFreeEstimator(rtol=margin).update(st, h2, np.array([1.0]), k=2)
    assert [e.kind for e in dep.events] == ["row-dependent"] and dep.state.count.tolist() == [1]
    ok = ErrorFreeEstimator(rtol=margin * (1 - 1e-9)).update(st, h2, np.array([1.0]), k=2)
    assert ok.events == [] and ok.state.windows.tolist() == [1]
    # a window end starts the next window's delta sum at 0
    st.delta_sum[:] = 0.25
    end = est.update(st, h2, np.array([1.0]), k=2)
    assert end.state.windows.tolist() == [1] and end.state.delta_sum.tolist() == [0.0] and end.state.count.tolist() == [0]
    # the step's delta (from shape_input at the same k) enters the window's sum of the runs whose row is collected
    est = ErrorFreeEstimator()
    st = est.init(np.zeros((2, 3)))
    st = est.update(st, np.array([[1.0, 0.5, 0.2]] * 2), np.array([1.0, 1.0]), k=1).state
    st.delta_sum[:] = 0.25
    est._pending_delta = (2, np.array([0.125, 0.5]))
    upd = est.update(st, np.array([[0.3, 1.0, -0.4], [2.0, 1.0, 0.4]]), np.array([1.0, 1.0]), k=2)  # run 1: 2 h1
    assert upd.state.count.tolist() == [2, 1] and [(e.run, e.kind) for e in upd.events] == [(1, "row-dependent")]
    assert upd.state.delta_sum.tolist() == [0.375, 0.25]


def test_margins_of_a_model_with_three_inputs():
    """n = 1, m = 3: h(k-1) = [y(k-1), u(k-1), u(k-2), u(k-3)] with u(k-1) the try; the look-ahead rows
    [y_hat(k), 0, u(k-1), u(k-2)] (7.26) and the direction of u(k): margins of the rows written out here."""
    est = ErrorFreeEstimator()
    th = np.array([[0.6, 0.5, -0.3, 0.2]])
    r1 = np.array([[0.9, 0.4, -0.7, 0.3]])
    st = est.update(est.init(th), r1, np.array([0.5]), k=1).state
    ctx = StepContext.from_arrays(th, np.array([[1.1, 0.8, -0.2]]), np.array([1.0]), 1, 3, y_hist=np.array([[1.1]]),
                                  u_hist=np.array([[0.8, -0.2]]))
    tries = [0.35, -1.5, -1.0]  # -1: the direction row of u(k) is still [0, 1, 0, 0] (its margin is the larger)
    now, nxt = est.margins(ctx, np.array([tries]), st)
    for j, u in enumerate(tries):
        h = np.array([1.1, u, 0.8, -0.2])
        rows_a = np.vstack([r1, h, [h @ th[0], 0.0, u, 0.8]])
        rows_b = np.vstack([r1, h, [0.0, 1.0, 0.0, 0.0]])
        assert now[0, j] == pytest.approx(float(independence_margin(np.vstack([r1, h]))), rel=1e-12)
        assert nxt[0, j] == pytest.approx(max(float(independence_margin(rows_a)), float(independence_margin(rows_b))),
                                          rel=1e-12)


def test_look_ahead_of_a_window_s_first_row():
    """count = 0, y(k-1) = 0 and b1_hat = 0: h(k-1) = [0, u] and the next row [y_hat, 0] = 0 (7.26), so neither
    the row with u(k) = 0 nor the direction of u(k) is independent of h(k-1): look-ahead margin 0."""
    est = ErrorFreeEstimator()
    now, nxt = est.margins(ctx1([0.7, 0.0], [0.0, 0.0], [0.3, 0.0]), np.array([[0.5, -2.0]]), est.init([[0.7, 0.0]]))
    assert now.tolist() == [[1.0, 1.0]] and nxt.tolist() == [[0.0, 0.0]]


def test_shape_input_runs_events_and_restart_rules():
    u_bad = 0.71 * 0.3 / 0.8  # (7.13): dependent on the window row [0.8, 0.3]
    # before init: the input as float, unchanged
    est = ErrorFreeEstimator()
    u, ev = est.shape_input(ctx1([0.7, 0.5], [0.8, 0.0], [0.3, 0.0]), 2)
    assert u.tolist() == [2.0] and u.dtype == float and ev == []
    # two shaped runs both modified: an event each; a run not shaped (u not finite) none, although all its tries fail
    est = ErrorFreeEstimator()
    st = est.init(np.array([[0.7, 0.5]] * 3))
    est.update(st, np.array([[0.8, 0.3]] * 3), np.array([0.71] * 3), k=1)
    u, ev = est.shape_input(ctx1([0.7, 0.5], [0.71, 0.8], [0.3, 0.0], y_ref=2.0, R=3), np.array([u_bad, u_bad, np.nan]))
    assert [(e.run, e.kind) for e in ev] == [(0, "input-modified"), (1, "input-modified")] and np.isnan(u[2])
    # on-change: an identified run is not shaped; continuous: it is
    for restart, kinds in (("on-change", []), ("continuous", ["input-modified"])):
        est = ErrorFreeEstimator(restart=restart)
        st = est.update(est.init(np.array([[0.7, 0.5]])), np.array([[0.8, 0.3]]), np.array([0.71]), k=1).state
        st.identified[:] = True
        u, ev = est.shape_input(ctx1([0.7, 0.5], [0.71, 0.8], [0.3, 0.0], y_ref=2.0), np.array([u_bad]))
        assert [e.kind for e in ev] == kinds and (u[0] == u_bad) == (kinds == [])
    # every try has margin 0 (y(k-1) = 1e200 overflows ||h||^2): the first try, delta 0, still an event
    est = ErrorFreeEstimator(escalate=False)
    est.update(est.init(np.array([[0.7, 0.5]])), np.array([[0.8, 0.3]]), np.array([0.71]), k=1)
    u, ev = est.shape_input(ctx1([0.7, 0.5], [1e200, 0.8], [0.3, 0.0], y_ref=2.0), np.array([0.3]))
    assert [e.kind for e in ev] == ["independence-failed"] and u.tolist() == [0.3] and ev[0].data["delta"] == 0.0
    assert "row dependent for every try" in ev[0].message
    # no try passes the look-ahead (n = 2, m = 1, geometric outputs, b1_hat = 0): the event says the row is independent
    est = ErrorFreeEstimator(escalate=False, b1_min=1.0)
    th = np.array([[_a1(0.0, 0.0), A2, 0.0]])
    est.update(est.init(th), np.array([[Y1, Y2, U1]]), np.array([Y0]), k=1)
    ctx = StepContext.from_arrays(th, np.array([[Y0, Y1]]), np.array([1.0]), 2, 1, y_hist=np.array([[Y0, Y1]]),
                                  u_hist=np.array([[U1]]))
    u, ev = est.shape_input(ctx, np.array([U722]))
    assert [e.kind for e in ev] == ["independence-failed", "input-modified"] and ev[1].message.endswith("try 2")
    assert "(look-ahead (7.23) failed, row independent)" in ev[0].message and u.tolist() == [U722 + 0.05]
    # the shaping does not depend on the caller's floating-point error state (an entry of h(k-1) that underflows
    # when normalised)
    est = ErrorFreeEstimator()
    est.update(est.init(np.array([[0.7, 0.5]])), np.array([[0.8, 0.3]]), np.array([0.71]), k=1)
    with np.errstate(all="raise"):
        u, ev = est.shape_input(ctx1([0.7, 0.5], [1e10, 0.8], [0.3, 0.0]), np.array([1e-300]))
    assert u.tolist() == [1e-300] and ev == []


def test_update_events_k_run_and_a_window_that_cannot_be_solved():
    est = ErrorFreeEstimator()
    st = est.update(est.init(np.zeros((1, 2))), np.array([[1.0, 0.5]]), np.array([1.0])).state
    dep = est.update(st, np.array([[3.0, 1.5]]), np.array([1.0]))  # no k: the events' k is -1
    assert [(e.k, e.run, e.kind) for e in dep.events] == [(-1, 0, "row-dependent")]
    # the update does not depend on the caller's floating-point error state
    with np.errstate(all="raise"):
        upd = est.update(st, np.array([[1e10, 1e-300]]), np.array([1.0]), k=2)
    assert upd.events == [] and upd.state.windows.tolist() == [1]
    # theta_hat(k-2) = 1e308: the window's errors overflow, so H d = E has no finite solution: window-singular,
    # theta_hat held, a new window
    est = ErrorFreeEstimator()
    st = est.init(np.array([[0.0, 0.5], [1e308, 1e308]]))
    st = est.update(st, np.array([[2.0, 3.0]] * 2), np.array([1.0, 1.0]), k=1).state
    upd = est.update(st, np.array([[3.0, -1.0]] * 2), np.array([2.0, 2.0]), k=2)
    assert [(e.k, e.run, e.kind) for e in upd.events] == [(2, 1, "window-singular")]
    assert upd.events[0].data == {"H": [[2.0, 3.0], [3.0, -1.0]]}
    assert upd.state.windows.tolist() == [1, 0] and upd.state.count.tolist() == [0, 0]
    np.testing.assert_array_equal(upd.theta_hat[1], [1e308, 1e308])
    # a change event names its run
    est = ErrorFreeEstimator()
    st = est.init(np.array([[0.5, 2.0], [0.5, 2.0]]))
    st.identified[:] = True
    upd = est.update(st, np.array([[1.0, 0.5]] * 2), np.array([1.5, 2.0]), k=5)
    assert [(e.k, e.run, e.kind) for e in upd.events] == [(5, 1, "change-detected")]
