"""The 'error-free' multistep estimator of chapter 7, (7.19)-(7.31), Fig. 7.1.

Reference assumption: the thesis does not give the reference of Figs.
7.2-7.5; these tests use the square wave (3.40), y*(k) = (-1)^Int(k/50)
(``"square-wave"``, the run_config default).
"""

import json

import numpy as np
import pytest
from hypothesis import given, strategies as st
from padasip.filters import FilterAP

from dualopt.cli import main
from dualopt.controllers.base import StepContext
from dualopt.controllers.certainty import OneStepAhead
from dualopt.error_free import (
    ErrorFreeEstimator,
    error_system,
    independence_margin,
    independent,
    window_gains,
)
from dualopt.errors import ConfigError
from dualopt.plants import DARMAPlant
from dualopt.registry import ESTIMATORS, load_all
from dualopt.simulate import run_config, simulate


def _random_plant(rng, n, m, unstable):
    poles = rng.uniform(-0.9, 0.9, n)
    if unstable:
        poles[0] = rng.choice([-1.0, 1.0]) * rng.uniform(1.1, 1.5)
    a = -np.poly(poles)[1:]  # A(z) = z^n - a1 z^(n-1) - ... - an
    b = np.concatenate([[rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 2.0)], rng.uniform(-1, 1, m - 1)])
    return DARMAPlant(a, b)


# ------------------------------------------------------------- identification
@pytest.mark.parametrize("unstable", [False, True], ids=["stable", "unstable"])
@pytest.mark.parametrize("n,m", [(1, 1), (2, 2), (3, 2)])
def test_exact_after_one_window_from_random_start(n, m, unstable):
    """Noise-free: theta_hat(n+m) = theta to 1e-9 relative, theta_hat held before (7.21)."""
    rng = np.random.default_rng(100 * n + 10 * m + unstable)
    p, R = n + m, 8
    worst = [0.0]
    for _ in range(3):  # three plants, each with a batch of R random starts
        plant = _random_plant(rng, n, m, unstable)
        th0 = rng.normal(0, 1, (R, p))
        th0[:, n] = rng.choice([-1.0, 1.0], R) * rng.uniform(0.2, 2.0, R)
        y_init = rng.normal(0, 1, (R, n))
        u_init = rng.normal(0, 1, (R, m))
        est = ErrorFreeEstimator()
        res = simulate(plant, est, OneStepAhead(), "square-wave", p + 3, th0, runs=R, y_init=y_init,
                       u_init=u_init)
        th_hat = res.series["theta_hat"]
        theta = plant.theta
        for j in range(p - 1):  # held inside the window
            np.testing.assert_array_equal(th_hat[:, j], th0)
        rel = np.linalg.norm(th_hat[:, p - 1] - theta, axis=1) / np.linalg.norm(theta)
        assert np.all(rel <= 1e-9), rel
        assert not [e for e in res.events if e.kind in ("row-dependent", "window-singular")]
        # monitoring afterwards: the estimate explains every later output (no change detected)
        assert not [e for e in res.events if e.kind == "change-detected"]
        worst[0] = max(worst[0], rel.max())
    print(f"worst relative parameter error after one window: {worst[0]:.2e}")


def test_batch_equals_single_runs():
    rng = np.random.default_rng(4)
    plant = _random_plant(rng, 2, 2, unstable=True)
    th0 = rng.normal(0, 1, (4, 4)) + np.array([0, 0, 1.5, 0])
    batch = simulate(plant, ErrorFreeEstimator(restart="continuous"), OneStepAhead(), "square-wave", 40, th0,
                     runs=4)
    for r in range(4):
        single = simulate(plant, ErrorFreeEstimator(restart="continuous"), OneStepAhead(), "square-wave", 40,
                          th0[r]).run(0)
        for key in ("y", "u", "theta_hat", "e", "eta"):  # batched LAPACK rounds differently
            np.testing.assert_allclose(batch.run(r)[key], single[key], rtol=1e-8, atol=1e-9)
        assert [(e.k, e.kind) for e in batch.run(r).events] == [(e.k, e.kind) for e in single.events]


def test_gains_satisfy_7_9_and_error_system_is_zero():
    """(7.9)/(7.10)/(7.18): h^T(j) K(i) = delta_ij; (7.14): prod [I - K h^T] = 0."""
    rng = np.random.default_rng(0)
    for p in (2, 3, 5):
        H = rng.normal(size=(6, p, p))
        K = window_gains(H)
        np.testing.assert_allclose(np.einsum("rjp,rpi->rji", H, K), np.broadcast_to(np.eye(p), H.shape),
                                   atol=1e-10)
        np.testing.assert_allclose(error_system(H), 0.0, atol=1e-9)


def test_update_reports_e_eta_K():
    """e(k) against the held estimate; K = 0 inside the window, the last gain of (7.20) at its end."""
    rng = np.random.default_rng(1)
    p = 3
    theta = rng.normal(size=p)
    H = rng.normal(size=(p, p))
    y = H @ theta
    est = ErrorFreeEstimator(restart="continuous")
    th0 = rng.normal(size=(1, p))
    st_ = est.init(th0)
    for i in range(p):
        upd = est.update(st_, H[i: i + 1], y[i: i + 1], k=i + 1)
        np.testing.assert_allclose(upd.e, y[i] - H[i] @ th0[0])
        if i < p - 1:
            np.testing.assert_array_equal(upd.theta_hat, th0)
            np.testing.assert_array_equal(upd.K, 0.0)
            np.testing.assert_array_equal(upd.eta, upd.e)
        st_ = upd.state
    np.testing.assert_allclose(upd.theta_hat[0], theta, rtol=1e-10)
    np.testing.assert_allclose(upd.K[0], window_gains(H)[:, -1], rtol=1e-10)
    assert abs(upd.eta[0]) < 1e-12
    # (7.21): the jump is sum_i K(i) e(i) with the e(i) reported step by step
    E = y - H @ th0[0]
    np.testing.assert_allclose(upd.theta_hat[0] - th0[0], window_gains(H) @ E, rtol=1e-10)


def test_inactive_runs_keep_state():
    est = ErrorFreeEstimator()
    st_ = est.init(np.ones((2, 2)))
    upd = est.update(st_, np.array([[1.0, 2.0], [1.0, 2.0]]), np.array([3.0, 3.0]),
                     active=np.array([True, False]), k=1)
    assert list(upd.state.count) == [1, 0]


# ------------------------------------------------------------- padasip cross-check
def _ap_weights(X, d, w0, p, ifc):
    f = FilterAP(n=p, order=p, mu=1.0, ifc=ifc, w=w0.copy())
    out = []
    for x, dk in zip(X, d):
        f.adapt(dk, x)
        out.append(f.w.copy())
    return np.array(out)


@pytest.mark.parametrize("noise", [0.0, 0.1])
def test_window_end_equals_padasip_affine_projection(noise):
    """FilterAP (mu = 1, order n+m) solves the same finite-memory problem: at each window end
    both give the exact fit of the last n+m equations. padasip adds ifc*I to X'X (its 'eps'
    regularisation, default 1e-3); with ifc = 1e-13 the difference is O(ifc * cond^2)."""
    rng = np.random.default_rng(7 if noise else 8)
    p, N = 4, 40
    theta = rng.normal(size=p)
    X = rng.normal(size=(N, p))
    d = X @ theta + noise * rng.normal(size=N)
    w0 = rng.normal(size=p)
    # change_tol = inf: no restarts, windows are back to back like AP's memory
    est = ErrorFreeEstimator(restart="continuous", change_tol=1e300)
    st_ = est.init(w0[None, :])
    ours = []
    for k in range(N):
        upd = est.update(st_, X[k: k + 1], d[k: k + 1], k=k + 1)
        st_ = upd.state
        ours.append(upd.theta_hat[0].copy())
    ours = np.array(ours)
    ap = _ap_weights(X, d, w0, p, ifc=1e-13)
    ends = np.arange(p - 1, N, p)
    np.testing.assert_allclose(ours[ends], ap[ends], rtol=1e-8, atol=1e-9)
    if noise == 0:
        np.testing.assert_allclose(ours[ends], np.broadcast_to(theta, (ends.size, p)), rtol=1e-10)


class _Recording(ErrorFreeEstimator):
    def init(self, theta0):
        self.seen = []
        return super().init(theta0)

    def update(self, state, h, y, active=None, k=None):
        self.seen.append((h[0].copy(), float(y[0])))
        return super().update(state, h, y, active, k)


def test_closed_loop_regressors_match_padasip():
    """Same check on the regressors of a noisy closed loop on (7.31) (continuous windows).

    These windows are ill-conditioned (cond(H) up to ~1e5: the loop's u drifts, B has a zero at 1),
    and FilterAP solves the normal equations X'X + ifc I, so its error is ~ (eps + ifc) cond(H)^2;
    ours solves H d = E and matches the exact window fit to ~ eps cond(H)."""
    est = _Recording(restart="continuous", change_tol=1e300)
    plant = DARMAPlant([1.9662, -1.0348], [0.27, -0.27], noise_std=0.01)
    res = simulate(plant, est, OneStepAhead(), "square-wave", 60, [0.1, 0.1, 0.1, 0.1], seed=3).run(0)
    X = np.array([h for h, _ in est.seen])
    d = np.array([y for _, y in est.seen])
    assert not [e for e in res.events if e.kind == "row-dependent"]
    ap = _ap_weights(X, d, np.full(4, 0.1), 4, ifc=1e-13)
    for end in range(3, len(d), 4):
        W, dw = X[end - 3: end + 1], d[end - 3: end + 1]
        exact = np.linalg.lstsq(W, dw, rcond=None)[0]
        cond = np.linalg.cond(W)
        scale = 1 + np.abs(exact).max()
        assert np.abs(res["theta_hat"][end] - exact).max() <= 1e-14 * cond * scale
        assert np.abs(ap[end] - exact).max() <= 1e-13 * cond ** 2 * scale
        assert np.abs(ap[end] - res["theta_hat"][end]).max() <= 1e-13 * cond ** 2 * scale


# ------------------------------------------------------------- (7.30), (7.31)
@pytest.mark.parametrize("plant,p", [("eq7.30", 2), ("eq7.31", 4)])
def test_jump_at_230_identified_again(plant, p):
    """Figs. 7.2-7.5 (reference: the (3.40) square wave, an assumption). After the jump at k = 230
    the tracking error is < 1e-6 from k = 230 + n + m + 1 on (claim: within n+m+2 steps) and stays
    there to k = 400; the projection estimator never gets there."""
    cfg = {"plant": plant, "controller": "one-step-ahead", "steps": 400, "reference": "square-wave"}
    ef = run_config({**cfg, "estimator": "error-free"}).run(0)
    pr = run_config({**cfg, "estimator": "projection"}).run(0)
    k = ef["k"].astype(int)
    err = np.abs(ef["y"] - ef["y_ref"])
    th_err = np.linalg.norm(ef["theta_hat"] - ef["theta_true"], axis=1) / np.linalg.norm(ef["theta_true"], axis=1)
    # first identification after one window from the catalogue's theta_hat(0)
    assert th_err[p - 1] < 1e-12 and np.all(err[(k > p) & (k <= 230)] < 1e-6)
    # the jump: detected at k = 231 and identified again at k = 230 + p
    assert [(e.k, e.kind) for e in ef.events] == [(231, "change-detected")]
    assert th_err[229 + p - 1] > 0.1 and np.all(th_err[(k >= 230 + p)] < 1e-12)
    assert err[k == 230 + p][0] > 1e-3  # still the old estimate's control
    settled = k >= 230 + p + 1
    assert np.all(err[settled] < 1e-6)
    assert np.all(err[k >= 230 + p + 2] < 1e-6)  # the n+m+2
    pr_err = np.abs(pr["y"] - pr["y_ref"])
    assert np.any(pr_err[k >= 230 + p + 2] > 1e-6) and pr_err[k == 230 + p + 2][0] > 1e-3


@pytest.mark.parametrize("plant,p", [("eq7.30", 2), ("eq7.31", 4)])
def test_continuous_windows_perturb_tracking(plant, p):
    """Measured: with windows repeated for ever (restart='continuous') the jump is identified as fast,
    but the steady state needs input modifications (dependent rows), which move y by up to
    5 % of |y*| (7.26), (7.28): the tracking claim of Figs. 7.2/7.4 then holds only between them."""
    ef = run_config({"plant": plant, "controller": "one-step-ahead", "steps": 400, "estimator": "error-free",
                     "estimator_options": {"restart": "continuous"}}).run(0)
    k = ef["k"].astype(int)
    err = np.abs(ef["y"] - ef["y_ref"])
    th_err = np.linalg.norm(ef["theta_hat"] - ef["theta_true"], axis=1)
    assert np.all(th_err[k >= 230 + p] < 1e-10)
    mods = [e for e in ef.events if e.kind == "input-modified"]
    assert len(mods) > 50
    for e in mods:  # (7.28): |b1_hat delta| <= 5 % |y*|
        th = ef["theta_hat"][e.k - 2] if e.k >= 2 else None
        b1 = th[1 if plant == "eq7.30" else 2]
        assert abs(b1 * e.data["delta"]) <= 0.05 * abs(ef["y_ref"][e.k - 1]) * (1 + 1e-9)
    assert 0.01 < err[k > 230 + p].max() <= 0.05 + 1e-9
    assert np.median(err[k > 230 + p]) < 1e-9
    # (7.29): where a later row of the window is left, the compensation brings the window sum to 0;
    # a modification of the window's last row (always the case for p = 2) cannot be compensated
    comp = [e for e in mods if "(7.29)" in e.message]
    last = [e for e in mods if e.data["window_row"] == p]
    if plant == "eq7.31":
        assert comp and all(abs(e.data["window_delta_sum"]) < 1e-9 for e in comp)
    else:
        assert not comp and all(e.data["window_delta_sum"] != 0 for e in last)


# ------------------------------------------------------------- the on-line test
def _ctx(n, m, theta_hat, y_hist, u_hist, y_ref=1.0):
    """StepContext at time k-1: y_hist = [y(k-1), y(k-2), ...], u_hist = [u(k-2), ...]."""
    z = np.concatenate([y_hist[:n], u_hist[: m - 1]])[None, :]
    return StepContext.from_arrays(np.atleast_2d(theta_hat), z, [y_ref], n, m, y_hist=[y_hist],
                                   u_hist=[u_hist])


def test_first_order_test_is_7_13():
    """n = m = 1: h(k-1) = [y(k-1), u(k-1)] is dependent on h(k-2) iff u(k-1) = y(k-1)u(k-2)/y(k-2) (7.13)."""
    est = ErrorFreeEstimator()
    st_ = est.init(np.array([[0.7, 0.5]]))
    st_ = est.update(st_, np.array([[0.8, 0.3]]), np.array([0.71]), k=1).state  # row h(k-2)
    ctx = _ctx(1, 1, [0.7, 0.5], np.array([0.71, 0.8]), np.array([0.3, 0.0]))
    u_bad = 0.71 * 0.3 / 0.8
    m_now, m_next = est.margins(ctx, np.array([[u_bad, u_bad + 0.01, u_bad - 0.2]]), st_)
    assert m_now[0, 0] < 1e-12 and np.all(m_now[0, 1:] > 1e-3)
    assert np.all(np.isinf(m_next))  # the window is complete with this row
    u, events = est.shape_input(ctx, np.array([u_bad]))
    assert u[0] != u_bad and [e.kind for e in events] == ["input-modified"]
    assert abs(0.5 * (u[0] - u_bad)) <= 0.05 * 1.0 + 1e-12  # (7.28)


def test_three_parameter_test_contains_7_22_and_7_23():
    """n = 2, m = 1, case (2) of Example 1 (y(k-1)/y(k) = y(k-2)/y(k-1)): rows 1, 2 of H_3 are
    independent iff u(k) != y(k)u(k-1)/y(k-1) (7.22), and the third can be made independent iff
    moreover y_hat(k+1) != y(k)^2/y(k-1) (7.23)."""
    r = 0.5
    y0 = 1.2  # y(k)
    y1, y2 = r * y0, r * r * y0  # y(k-1), y(k-2)
    u1 = 0.4  # u(k-1)
    est = ErrorFreeEstimator()
    st_ = est.init(np.zeros((1, 3)))
    st_ = est.update(st_, np.array([[y1, y2, u1]]), np.array([y0]), k=1).state  # h1 = h(k-1)
    u_722 = y0 * u1 / y1
    a1, a2 = 0.3, -0.2
    for u0 in (u_722, u_722 + 0.3):
        for y_next in (y0 ** 2 / y1, y0 ** 2 / y1 + 0.5):  # (7.23)
            b1 = (y_next - a1 * y0 - a2 * y1) / u0  # theta_hat with y_hat(k+1) = y_next
            ctx = _ctx(2, 1, [a1, a2, b1], np.array([y0, y1, y2]), np.array([u1, 0.0]))
            m_now, m_next = est.margins(ctx, np.array([[u0]]), st_)
            assert (m_now[0, 0] > 1e-6) == (u0 != u_722)
            if u0 != u_722:
                assert (m_next[0, 0] > 1e-6) == (y_next != y0 ** 2 / y1)


@pytest.mark.parametrize("escalate", [True, False])
def test_escalation_beyond_the_5_percent_rule(escalate):
    """Far from y* (here |h| ~ 1e6, y* = 1) no delta within (7.28) separates nearly proportional rows;
    escalate=True then tries |delta| <= fraction |h| (marked in the event), False keeps (7.28)."""
    est = ErrorFreeEstimator(escalate=escalate)
    st_ = est.init(np.array([[0.7, 0.5]]))
    st_ = est.update(st_, np.array([[1e6, 2e6]]), np.array([3e6]), k=1).state
    ctx = _ctx(1, 1, [0.7, 0.5], np.array([3e6, 1e6]), np.array([2e6, 0.0]))
    u, events = est.shape_input(ctx, np.array([6e6]))  # u_c: row [3e6, 6e6], proportional
    kinds = [e.kind for e in events]
    mod = [e for e in events if e.kind == "input-modified"]
    if escalate:
        assert kinds == ["input-modified"] and mod[0].data["beyond_7_28"]
        assert independent(np.array([[1e6, 2e6], [3e6, u[0]]]))
    else:
        assert kinds[0] == "independence-failed"
        assert all(abs(0.5 * e.data["delta"]) <= 0.05 + 1e-12 for e in mod)
        assert not independent(np.array([[1e6, 2e6], [3e6, u[0]]]))


@st.composite
def _dependent_sets(draw):
    """Integer matrices of rank < number of rows, exactly (entries exact in float64), rows scaled."""
    p = draw(st.integers(2, 6))
    L = draw(st.integers(1, p))
    r = draw(st.integers(0, L - 1))
    ints = st.integers(-20, 20)
    A = np.array(draw(st.lists(st.lists(ints, min_size=r, max_size=r), min_size=L, max_size=L)),
                 dtype=float).reshape(L, r)
    B = np.array(draw(st.lists(st.lists(ints, min_size=p, max_size=p), min_size=r, max_size=r)),
                 dtype=float).reshape(r, p)
    S = A @ B  # rank <= r < L
    exps = draw(st.lists(st.integers(-40, 40), min_size=L, max_size=L))
    S = S * np.ldexp(1.0, np.array(exps))[:, None]  # exact row scaling by powers of two
    scale = draw(st.floats(1e-8, 1e8))
    return S * scale


@given(_dependent_sets())
def test_independence_test_never_accepts_dependent_sets(S):
    """Theorem 7.1: a rank-deficient set of rows (in particular a singular H) is never accepted."""
    assert not independent(S, rtol=1e-6)
    assert not independence_margin(S) > ErrorFreeEstimator().rtol  # the default tolerance
    if S.shape[0] == S.shape[1]:
        assert not independent(S[None], rtol=1e-6)[0]


@given(st.integers(2, 6), st.integers(0, 10_000))
def test_independence_test_is_scale_invariant(p, seed):
    rng = np.random.default_rng(seed)
    S = rng.normal(size=(p, p))
    scales = 10.0 ** rng.uniform(-8, 8, p)
    np.testing.assert_allclose(independence_margin(S * scales[:, None]), independence_margin(S), rtol=1e-8)
    assert independence_margin(np.vstack([S[:-1], 0 * S[-1]])) == 0.0


def test_margin_padding_and_structured_dependence():
    rows = np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 1.0, 0.0]])
    assert independence_margin(rows, [True, True, False]) < 1e-12  # proportional rows
    assert independence_margin(rows, [True, False, True]) > 0.1
    assert independence_margin(rows, [False, False, False]) == 1.0
    # steady state of a first-order loop: identical rows [y*, u]
    assert not independent(np.array([[1.0, 0.6], [1.0, 0.6]]))
    assert independence_margin(np.array([[1.0, np.nan], [0.0, 1.0]])) == 0.0


class _WindowRecorder(ErrorFreeEstimator):
    def init(self, theta0):
        self.H = []
        return super().init(theta0)

    def update(self, state, h, y, active=None, k=None):
        upd = super().update(state, h, y, active, k)
        for r in np.flatnonzero(upd.state.windows > state.windows):
            self.H.append(upd.state.rows[r].copy())  # the H_{n+m} just used
        return upd


def test_every_window_of_random_loops_is_well_conditioned():
    """H accepted by the on-line test always has margin > rtol (closed loops, random plants)."""
    rng = np.random.default_rng(11)
    for n, m in [(1, 1), (2, 1), (2, 2), (3, 2)]:
        p = n + m
        plant = _random_plant(rng, n, m, unstable=bool(rng.integers(2)))
        est = _WindowRecorder(restart="continuous")
        res = simulate(plant, est, OneStepAhead(), "square-wave", 8 * p, rng.normal(size=(4, p)) + 0.5,
                       runs=4, seed=0)
        running = int(np.sum(res.stop_index == 8 * p))  # a run may diverge (event) from a bad start
        assert running >= 3 and len(est.H) >= 8 * running
        margins = independence_margin(np.array(est.H))
        assert np.all(margins > est.rtol)
        assert np.all(np.isfinite(res.series["theta_hat"]))


# ------------------------------------------------------------- noise, config, CLI
@pytest.mark.parametrize("restart", ["on-change", "continuous"])
@pytest.mark.parametrize("plant", ["eq7.30", "eq7.31"])
def test_noise_gives_finite_estimates(plant, restart):
    """Chapter 7 assumes noise-free data; with noise the estimator must stay finite and not crash."""
    res = run_config({"plant": plant, "estimator": "error-free", "controller": "one-step-ahead", "steps": 400,
                      "noise_std": 0.05, "seed": 2, "estimator_options": {"restart": restart}}).run(0)
    assert np.all(np.isfinite(res["theta_hat"])) and np.all(np.isfinite(res["e"]))
    assert np.all(np.isfinite(res["y"])) and np.all(np.isfinite(res["u"]))
    if res.stopped:
        assert res.events[-1].kind in ("diverged", "non-finite")
    assert any(e.kind == "change-detected" for e in res.events)  # noise looks like parameter change


@pytest.mark.parametrize("kwargs,field", [
    ({"rtol": 0.0}, "rtol"), ({"rtol": 1.0}, "rtol"), ({"rtol": "x"}, "rtol"),
    ({"change_tol": -1.0}, "change_tol"), ({"restart": "never"}, "restart"),
    ({"max_tries": 0}, "max_tries"), ({"max_tries": 2.5}, "max_tries"),
    ({"fraction": 0.0}, "fraction"), ({"fraction": 1.5}, "fraction"), ({"b1_min": 0.0}, "b1_min"),
])
def test_bad_options_raise_config_error(kwargs, field):
    with pytest.raises(ConfigError) as exc:
        ErrorFreeEstimator(**kwargs)
    assert exc.value.field == field


def test_registered_and_cli(tmp_path, capsys):
    load_all()
    assert ESTIMATORS["error-free"] is ErrorFreeEstimator
    out = tmp_path / "run.json"
    rc = main(["simulate", "--estimator", "error-free", "--controller", "one-step-ahead", "--plant", "eq7.30",
               "--steps", "300", "--out", str(out)])
    assert rc == 0
    d = json.loads(out.read_text())
    assert d["metrics"]["final_param_error"] < 1e-12
    capsys.readouterr()
    assert main(["simulate", "--estimator", "error-free", "--est-opt", "restart=sometimes", "--plant",
                 "eq7.30"]) == 2
    assert "restart" in capsys.readouterr().err
