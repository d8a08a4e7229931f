"""Value tests of dualopt.estimators: one update of every estimator against hand-computed numbers.

The common step: theta_hat(k-1) = [0, 0], h(k-1) = [1, 2], y(k) = 3, so
e(k) = 3 (3.17), h'h = 5.  Each test states the gain of its formula, computed
by hand, and checks theta_hat(k) = theta_hat(k-1) + K e (3.33) and
eta(k) = y(k) - h'theta_hat(k) (3.18).
"""

from __future__ import annotations

import numpy as np
import pytest

from dualopt.errors import ConfigError
from dualopt.estimators import (
    Estimator,
    EstimatorState,
    GeneralProjection,
    Projection,
    ProjectionEstimator,
    RecursiveLeastSquares,
    modified_projection,
)
from dualopt.registry import ESTIMATORS

TH0 = np.array([[0.0, 0.0]])
H = np.array([[1.0, 2.0]])
Y = np.array([3.0])


def step(est, th0=TH0, h=H, y=Y, **kw):
    return est.update(est.init(th0), h, y, **kw)


def test_projection_3_13():
    u = step(Projection())
    np.testing.assert_allclose(u.K, [[1 / 6, 2 / 6]], rtol=1e-15)  # h/(1 + h'h)
    np.testing.assert_allclose(u.theta_hat, [[0.5, 1.0]], rtol=1e-15)
    np.testing.assert_allclose(u.e, [3.0])
    np.testing.assert_allclose(u.eta, [0.5], rtol=1e-14)  # e/(1 + h'h)
    assert u.state.P is None and u.events == []
    assert u.theta_hat is u.state.theta_hat


def test_modified_projection_2_5():
    u = step(ProjectionEstimator(a=0.5, c=0.0))
    np.testing.assert_allclose(u.K, [[0.1, 0.2]], rtol=1e-15)  # a h/(c + h'h) = 0.5 [1, 2]/5
    np.testing.assert_allclose(u.theta_hat, [[0.3, 0.6]], rtol=1e-15)
    np.testing.assert_allclose(u.eta, [1.5], rtol=1e-14)
    u = step(modified_projection(1.5, 2.0))
    np.testing.assert_allclose(u.K, [[1.5 / 7, 3.0 / 7]], rtol=1e-15)  # 1.5 [1, 2]/(2 + 5)
    u = step(modified_projection())
    np.testing.assert_allclose(u.K, [[1 / 6, 2 / 6]], rtol=1e-15)  # defaults a = c = 1: (3.13)


def test_zero_regressor_with_c_zero_does_not_move():
    u = step(ProjectionEstimator(a=1.0, c=0.0), h=np.array([[0.0, 0.0]]), y=np.array([1.0]))
    np.testing.assert_array_equal(u.K, [[0.0, 0.0]])
    np.testing.assert_array_equal(u.theta_hat, TH0)
    np.testing.assert_array_equal(u.eta, [1.0])


def test_general_projection_3_30():
    u = step(GeneralProjection(a=1.0, c=0.5))
    np.testing.assert_allclose(u.K, [[1 / 12, 1 / 6]], rtol=1e-15)  # c h/(a + h'h) = 0.5 [1, 2]/6
    np.testing.assert_allclose(u.theta_hat, [[0.25, 0.5]], rtol=1e-15)
    u = step(GeneralProjection())  # defaults a = 0, c = 1: K = h/h'h, eta = 0 (3.31)
    np.testing.assert_allclose(u.K, [[0.2, 0.4]], rtol=1e-15)
    np.testing.assert_allclose(u.eta, [0.0], atol=1e-15)


def test_rls_2_6_prime():
    u = step(RecursiveLeastSquares(P0=2.0))
    # P = 2I, Ph = [2, 4], 1 + h'Ph = 11: K = [2, 4]/11, P(k) = 2I - [[4, 8], [8, 16]]/11
    np.testing.assert_allclose(u.K, [[2 / 11, 4 / 11]], rtol=1e-15)
    np.testing.assert_allclose(u.theta_hat, [[6 / 11, 12 / 11]], rtol=1e-15)
    np.testing.assert_allclose(u.state.P, [[[18 / 11, -8 / 11], [-8 / 11, 6 / 11]]], rtol=1e-14)
    np.testing.assert_allclose(u.eta, [3 - 30 / 11], rtol=1e-14)


def test_rls_forgetting():
    u = step(RecursiveLeastSquares(P0=2.0, forgetting=0.5))
    # mu + h'Ph = 10.5: K = [2, 4]/10.5, P(k) = (2I - [[4, 8], [8, 16]]/10.5)/0.5
    np.testing.assert_allclose(u.K, [[2 / 10.5, 4 / 10.5]], rtol=1e-15)
    P = (2 * np.eye(2) - np.array([[4.0, 8.0], [8.0, 16.0]]) / 10.5) / 0.5
    np.testing.assert_allclose(u.state.P[0], P, rtol=1e-14)


def test_rls_matrix_P0_and_default():
    P0 = np.array([[2.0, 0.5], [0.5, 1.0]])
    u = step(RecursiveLeastSquares(P0=P0))
    Ph = P0 @ H[0]  # [3, 2.5]; 1 + h'Ph = 1 + 3 + 5 = 9
    np.testing.assert_allclose(u.K[0], Ph / 9, rtol=1e-15)
    np.testing.assert_allclose(u.state.P[0], P0 - np.outer(Ph, Ph) / 9, rtol=1e-14)
    st = RecursiveLeastSquares().init(np.zeros((2, 3)))
    np.testing.assert_array_equal(st.P, np.broadcast_to(100.0 * np.eye(3), (2, 3, 3)))
    st.P[0, 0, 0] = -1.0  # each run has its own copy
    assert st.P[1, 0, 0] == 100.0


def test_rls_P_stays_symmetric():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(4, 4))
    est = RecursiveLeastSquares(P0=A @ A.T + np.eye(4))
    st = est.init(np.zeros((1, 4)))
    for _ in range(30):
        st = est.update(st, rng.normal(size=(1, 4)) * 10, rng.normal(size=1)).state
    assert np.array_equal(st.P[0], st.P[0].T)


def test_inactive_runs_keep_their_state():
    th0 = np.array([[0.0, 0.0], [1.0, 1.0]])
    h = np.array([[1.0, 2.0], [1.0, 2.0]])
    y = np.array([3.0, 5.0])  # e = 3 and 2: both runs would move
    for est in (Projection(), RecursiveLeastSquares(P0=2.0)):
        st0 = est.init(th0)
        u = est.update(st0, h, y, active=np.array([True, False]))
        np.testing.assert_array_equal(u.theta_hat[1], [1.0, 1.0])
        np.testing.assert_array_equal(u.K[1], [0.0, 0.0])
        np.testing.assert_allclose(u.e, [3.0, 2.0])
        np.testing.assert_allclose(u.eta[1], 2.0)  # the kept estimate's a posteriori error
        assert u.theta_hat[0, 0] > 0
        full = est.update(est.init(th0), h, y)
        np.testing.assert_array_equal(u.theta_hat[0], full.theta_hat[0])
        if est.uses_P:
            np.testing.assert_array_equal(u.state.P[1], st0.P[1])
            np.testing.assert_array_equal(u.state.P[0], full.state.P[0])
            assert u.state.P.dtype == float
        both = est.update(est.init(th0), h, y, active=np.array([True, True]))
        np.testing.assert_array_equal(both.theta_hat, full.theta_hat)
        ints = est.update(est.init(th0), h, y, active=np.array([1, 0]))  # a 0/1 mask means the same
        np.testing.assert_array_equal(ints.theta_hat, u.theta_hat)


@pytest.mark.parametrize("theta0, text", [([0.0, 0.0], "must have shape (runs, p), got (2,)"),
                                          ([[0.0, np.nan]], "must be finite")])
def test_init_errors(theta0, text):
    with pytest.raises(ConfigError) as ei:
        Projection().init(theta0)
    assert (ei.value.field, ei.value.message) == ("theta0", text)


def test_init_copies_and_converts():
    th = [[1, 2]]
    st = Projection().init(th)
    assert st.theta_hat.dtype == float and st.P is None
    arr = np.array([[1.0, 2.0]])
    st = Projection().init(arr)
    st.theta_hat[0, 0] = 9.0
    assert arr[0, 0] == 1.0


def test_shape_mismatch():
    est = Projection()
    with pytest.raises(ConfigError) as ei:
        est.update(est.init(TH0), np.array([[1.0, 2.0, 3.0]]), Y)
    assert ei.value.field == "h" and ei.value.message == "regressor shape (1, 3) does not match theta_hat (1, 2)"


@pytest.mark.parametrize("make, field, text", [
    (lambda: ProjectionEstimator(a=0.0), "a", "must satisfy 0 < a < 2 (2.5), got 0.0"),
    (lambda: ProjectionEstimator(a=2.0), "a", "must satisfy 0 < a < 2 (2.5), got 2.0"),
    (lambda: ProjectionEstimator(c=-0.1), "c", "must be >= 0 (2.5), got -0.1"),
    (lambda: GeneralProjection(c=2.0), "c", "must satisfy 0 < a < 2 (2.5), got 2.0"),
    (lambda: GeneralProjection(a=-1.0), "a", "must be >= 0 (2.5), got -1.0"),
    (lambda: RecursiveLeastSquares(forgetting=0.0), "forgetting", "must be in (0, 1], got 0.0"),
    (lambda: RecursiveLeastSquares(forgetting=1.5), "forgetting", "must be in (0, 1], got 1.5"),
    (lambda: RecursiveLeastSquares(P0=0.0), "P0", "must be positive definite, got 0.0 * I"),
    (lambda: RecursiveLeastSquares(P0=np.nan), "P0", "must be finite"),
    (lambda: RecursiveLeastSquares(P0=[[1.0, 0.5], [0.0, 1.0]]), "P0", "must be symmetric"),
    (lambda: RecursiveLeastSquares(P0=[[1.0, 2.0], [2.0, 1.0]]), "P0", "must be positive definite"),
    (lambda: RecursiveLeastSquares(P0=[1.0, 2.0]), "P0", "must be a scalar or a square matrix, got shape (2,)"),
    (lambda: RecursiveLeastSquares(P0=np.ones((2, 3))), "P0", "must be a scalar or a square matrix, got shape (2, 3)"),
])
def test_constructor_errors(make, field, text):
    with pytest.raises(ConfigError) as ei:
        make()
    assert (ei.value.field, ei.value.message) == (field, text)


def test_edge_values_are_accepted():
    assert RecursiveLeastSquares(forgetting=1.0).forgetting == 1.0
    assert ProjectionEstimator(a=1.0, c=0.0).c == 0.0
    assert RecursiveLeastSquares(P0=1e-300).P0 == 1e-300


def test_rls_init_P0_shape_error():
    with pytest.raises(ConfigError) as ei:
        RecursiveLeastSquares(P0=np.eye(3)).init(np.zeros((1, 2)))
    assert (ei.value.field, ei.value.message) == ("P0", "must be 2x2 for p = n + m = 2, got (3, 3)")


def test_configs_and_registry():
    assert Projection().config() == {"name": "projection"}
    assert modified_projection(0.5, 2.0).config() == {"name": "modified-projection", "a": 0.5, "c": 2.0}
    assert GeneralProjection(a=0.25, c=0.75).config() == {"name": "general-projection", "a": 0.25, "c": 0.75}
    assert RecursiveLeastSquares(P0=2.0, forgetting=0.9).config() == {"name": "rls", "P0": 2.0, "forgetting": 0.9}
    assert RecursiveLeastSquares(P0=np.eye(2)).config()["P0"] == [[1.0, 0.0], [0.0, 1.0]]
    assert Estimator().config() == {"name": "estimator"}
    for name in ("projection", "modified-projection", "general-projection", "rls"):
        assert name in ESTIMATORS
    assert not Projection.uses_P and RecursiveLeastSquares.uses_P


def test_base_class_hooks():
    with pytest.raises(NotImplementedError):
        Estimator().gain(EstimatorState(TH0), H)
    u = np.array([1.0])
    out, ev = Estimator().shape_input(None, u)
    assert out is u and ev == []


def test_small_denominator_still_updates():
    """c + h'h in (0, 1) is a valid denominator: 0.5 + 0.25 = 0.75."""
    u = step(ProjectionEstimator(a=1.0, c=0.5), h=np.array([[0.5, 0.0]]), y=np.array([1.5]))
    np.testing.assert_allclose(u.K, [[0.5 / 0.75, 0.0]], rtol=1e-15)


def test_default_c_is_one():
    assert ProjectionEstimator().config() == {"name": "modified-projection", "a": 1.0, "c": 1.0}


@pytest.mark.parametrize("make, field", [(lambda: ProjectionEstimator(a="x"), "a"),
                                         (lambda: ProjectionEstimator(c="x"), "c"),
                                         (lambda: GeneralProjection(a="x"), "a"),
                                         (lambda: RecursiveLeastSquares(forgetting="x"), "forgetting")])
def test_non_numbers_name_the_field(make, field):
    with pytest.raises(ConfigError) as ei:
        make()
    assert ei.value.field == field


def test_integer_P0_becomes_float():
    est = RecursiveLeastSquares(P0=[[2, 0], [0, 1]])
    assert est.P0.dtype == float and est.init(np.zeros((1, 2))).P.dtype == float


def test_nearly_symmetric_P0_is_symmetrised():
    """P0 passes the allclose symmetry check with a 1e-12 asymmetry; P(k) comes out exactly symmetric."""
    P0 = np.array([[2.0, 0.5], [0.5 + 1e-12, 1.0]])
    P = step(RecursiveLeastSquares(P0=P0)).state.P[0]
    assert P[0, 1] == P[1, 0]


def test_a_covariance_near_the_largest_float_stays_finite_through_the_symmetrisation():
    """(2.6') with h = 0 leaves P as it is (mu = 1); the round-off symmetrisation averages only the pairs off the
    diagonal, so a P(0) of 1e308 I (finite, positive definite) is not doubled into inf on its diagonal."""
    est = RecursiveLeastSquares(P0=1e308)
    u = est.update(est.init(np.zeros((1, 3))), np.zeros((1, 3)), np.array([0.0]))
    np.testing.assert_array_equal(u.state.P[0], 1e308 * np.eye(3))


@pytest.mark.parametrize("h0", [1e200, np.inf], ids=["overflowing", "infinite"])
@pytest.mark.parametrize("est", [Projection(), RecursiveLeastSquares(P0=1.0)], ids=["projection", "rls"])
def test_overflowing_updates_and_gains_raise_no_floating_point_warning(est, h0):
    """A non-finite estimate ends its run with the loop's event, not with a warning: neither update nor gain
    (called by itself) lets numpy warn when h'h overflows or h holds an infinity (inf / inf in the gain)."""
    import warnings

    h = np.array([[h0, 1e200]])
    st = est.init(np.array([[1e200, 1e200]]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        u = est.update(st, h, np.array([0.0]))
        K, _ = est.gain(st, h)
    assert not np.all(np.isfinite(u.theta_hat)) or not np.all(np.isfinite(u.e))
    assert K.shape == (1, 2)
