"""Estimators against padasip peers and batch least squares."""

import numpy as np
import pytest
from padasip.filters import FilterNLMS, FilterRLS

from dualopt.errors import ConfigError
from dualopt.estimators import GeneralProjection, Projection, ProjectionEstimator, RecursiveLeastSquares


def _data(seed, N=60, p=4):
    rng = np.random.default_rng(seed)
    H = rng.standard_normal((N, p))
    theta = rng.standard_normal(p)
    y = H @ theta + 0.1 * rng.standard_normal(N)
    return H, y, rng.standard_normal(p)


def _run(est, H, y, w0):
    st = est.init(w0[None, :])
    out = []
    for h, yk in zip(H, y):
        upd = est.update(st, h[None, :], np.array([yk]))
        st = upd.state
        out.append(st.theta_hat[0].copy())
    return np.array(out), st


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("a,c", [(1.0, 1.0), (0.5, 0.1), (1.5, 2.0)])
def test_modified_projection_equals_padasip_nlms(seed, a, c):
    H, y, w0 = _data(seed)
    ours, _ = _run(ProjectionEstimator(a, c), H, y, w0)
    f = FilterNLMS(n=H.shape[1], mu=a, eps=c, w=w0.copy())
    ref = []
    for h, yk in zip(H, y):
        f.adapt(yk, h)
        ref.append(f.w.copy())
    np.testing.assert_allclose(ours, np.array(ref), rtol=1e-12, atol=1e-12)


def test_projection_3_13_is_a1_c1_and_general_projection_maps_letters():
    H, y, w0 = _data(7)
    a, _ = _run(Projection(), H, y, w0)
    b, _ = _run(ProjectionEstimator(1.0, 1.0), H, y, w0)
    c, _ = _run(GeneralProjection(a=1.0, c=1.0), H, y, w0)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)
    d, _ = _run(GeneralProjection(a=0.3, c=0.7), H, y, w0)
    e, _ = _run(ProjectionEstimator(0.7, 0.3), H, y, w0)
    np.testing.assert_array_equal(d, e)


@pytest.mark.parametrize("mu", [1.0, 0.97])
def test_rls_equals_padasip_rls(mu):
    H, y, w0 = _data(3)
    eps = 0.01
    ours, _ = _run(RecursiveLeastSquares(P0=1 / eps, forgetting=mu), H, y, w0)
    f = FilterRLS(n=H.shape[1], mu=mu, eps=eps, w=w0.copy())
    ref = []
    for h, yk in zip(H, y):
        f.adapt(yk, h)
        ref.append(f.w.copy())
    np.testing.assert_allclose(ours, np.array(ref), rtol=1e-9, atol=1e-10)


def test_rls_equals_batch_least_squares():
    """With P(0) = p0 I, RLS minimises sum e^2 + |theta - theta0|^2 / p0 exactly (2.6), (2.8)."""
    H, y, w0 = _data(11, N=40)
    p0 = 1e3
    ours, st = _run(RecursiveLeastSquares(P0=p0), H, y, w0)
    p = H.shape[1]
    A = np.vstack([H, np.eye(p) / np.sqrt(p0)])
    b = np.concatenate([y, w0 / np.sqrt(p0)])
    ref = np.linalg.lstsq(A, b, rcond=None)[0]
    np.testing.assert_allclose(ours[-1], ref, rtol=1e-8, atol=1e-9)
    # (2.8): P^-1(k) = P^-1(0) + sum h h'
    np.testing.assert_allclose(np.linalg.inv(st.P[0]), np.eye(p) / p0 + H.T @ H, rtol=1e-8)


def test_errors_eta_and_gain():
    H, y, w0 = _data(5, N=1)
    est = Projection()
    st = est.init(w0[None, :])
    upd = est.update(st, H, y)
    h = H[0]
    e = y[0] - h @ w0
    np.testing.assert_allclose(upd.e, [e])
    np.testing.assert_allclose(upd.K[0], h / (1 + h @ h))
    # (3.19)/(3.20): eta / e = 1 / (1 + h'h)
    np.testing.assert_allclose(upd.eta / upd.e, [1 / (1 + h @ h)])


def test_batch_axis_matches_single_runs():
    rng = np.random.default_rng(0)
    R, p = 5, 3
    H = rng.standard_normal((R, p))
    y = rng.standard_normal(R)
    th = rng.standard_normal((R, p))
    est = RecursiveLeastSquares(P0=10.0)
    batch = est.update(est.init(th), H, y)
    for r in range(R):
        single = est.update(est.init(th[r : r + 1]), H[r : r + 1], y[r : r + 1])
        np.testing.assert_allclose(batch.theta_hat[r], single.theta_hat[0], rtol=1e-14)


def test_inactive_runs_keep_state():
    est = Projection()
    st = est.init(np.ones((2, 2)))
    upd = est.update(st, np.ones((2, 2)), np.array([5.0, 5.0]), active=np.array([True, False]))
    assert not np.allclose(upd.theta_hat[0], 1.0)
    np.testing.assert_array_equal(upd.theta_hat[1], [1.0, 1.0])


@pytest.mark.parametrize("kwargs,field", [
    ({"a": 0.0}, "a"), ({"a": 2.0}, "a"), ({"c": -1.0}, "c"), ({"a": float("nan")}, "a"),
])
def test_projection_bad_input(kwargs, field):
    with pytest.raises(ConfigError) as exc:
        ProjectionEstimator(**kwargs)
    assert exc.value.field == field


@pytest.mark.parametrize("P0", [0.0, -1.0, [[1.0, 2.0], [2.0, 1.0]], [[1.0, 0.0], [1.0, 1.0]], float("inf")])
def test_rls_rejects_bad_P0(P0):
    with pytest.raises(ConfigError) as exc:
        RecursiveLeastSquares(P0=P0)
    assert exc.value.field == "P0"


def test_rls_P0_shape_must_match_p():
    est = RecursiveLeastSquares(P0=np.eye(3))
    with pytest.raises(ConfigError, match="P0"):
        est.init(np.zeros((1, 4)))


def test_regressor_shape_mismatch_is_named():
    est = Projection()
    st = est.init(np.zeros((1, 4)))
    with pytest.raises(ConfigError) as exc:
        est.update(st, np.zeros((1, 3)), np.zeros(1))
    assert exc.value.field == "h"


def test_an_overflowing_estimate_ends_its_run_with_the_event_not_a_warning():
    """theta_hat(0) = 1e155 overflows the projection update (3.33) (inf * 0 in K e): the numpy engine stops the
    run with its non-finite event, and floating-point warnings stay inside (the suite makes dualopt's
    RuntimeWarnings errors, so a warning fails this test)."""
    import warnings

    from dualopt.simulate import run_config

    cfg = dict(plant="eq3.37", controller="dual-taylor", estimator="projection", theta0=[1e155, 0.0, 1.0, 0.0],
               y_init=[10.0, 0.0], steps=5, diverge_limit=1e300, engine="numpy")
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        run = run_config(cfg).run(0)
    stop = [e for e in run.events if e.message == "theta_hat became non-finite: run stopped"]
    assert [(e.k, e.kind) for e in stop] == [(2, "non-finite")]
