"""Parameters known a priori (issue 19 item 1): estimators hold masked entries at their theta0 values."""

import numpy as np
import pytest

from dualopt.cli import main
from dualopt.errors import ConfigError
from dualopt.estimators import (ProjectionEstimator, RecursiveLeastSquares, known_mask, modified_projection)
from dualopt.registry import ESTIMATORS
from dualopt.simulate import run_config

INTEGRATOR = dict(plant={"a": [1.0], "b": [0.5]}, estimator="rls", controller="cautious", theta0=[1.0, 0.2],
                  known=["a1"], steps=80, engine="numpy")


def _data(seed, N=50, p=4):
    rng = np.random.default_rng(seed)
    H = rng.standard_normal((N, p))
    y = H @ rng.standard_normal(p) + 0.1 * rng.standard_normal(N)
    return H, y, rng.standard_normal(p)


def _run(est, H, y, w0):
    st = est.init(w0[None, :])
    out = []
    for h, yk in zip(H, y):
        st = est.update(st, h[None, :], np.array([yk])).state
        out.append(st.theta_hat[0].copy())
    return np.array(out), st


def _kalman(y, u, y0, b0, Pb0, sigma):
    """The Kalman filter for b of y(k) = y(k-1) + b u(k-1) + e(k), e ~ N(0, sigma^2), b ~ N(b0, Pb0)."""
    b, P, yprev, out, var = b0, Pb0, y0, [], []
    for yk, uk in zip(y, u):
        S = uk * P * uk + sigma ** 2  # innovation variance
        K = P * uk / S
        b = b + K * (yk - yprev - b * uk)
        P = P - K * uk * P
        yprev = yk
        out.append(b)
        var.append(P)
    return np.array(out), np.array(var)


@pytest.mark.parametrize("sigma", [1.0, 0.3])
def test_rls_with_a1_known_is_the_kalman_filter_for_b(sigma):
    """RLS (2.6') with a1 known and P(0) = prior variance / sigma^2 is the exact Kalman filter of b.

    With sigma = 1, P(0) is the prior variance itself; in general RLS's P is the Kalman
    covariance divided by sigma^2 (mu = 1).
    """
    Pb0 = 2.5
    res = run_config(dict(INTEGRATOR, controller="one-step-ahead", P0=Pb0 / sigma ** 2, noise_std=sigma, seed=4))
    y, u, th = res.series["y"][0], res.series["u"][0], res.series["theta_hat"][0]
    assert np.ptp(u) > 0.1  # the input varies: the filter has something to learn from
    b_kf, var_kf = _kalman(y, u, 0.0, 0.2, Pb0, sigma)
    np.testing.assert_allclose(th[:, 1], b_kf, rtol=1e-12, atol=1e-12)
    assert np.all(th[:, 0] == 1.0)  # a1 held exactly
    # the posterior variance, from the estimator itself on the same data
    est = RecursiveLeastSquares(P0=Pb0 / sigma ** 2).hold_known(np.array([True, False]))
    st = est.init(np.array([[1.0, 0.2]]))
    yprev = 0.0
    for k in range(y.size):
        st = est.update(st, np.array([[yprev, u[k]]]), np.array([y[k]])).state
        yprev = y[k]
        assert st.P[0, 0, 0] == 0 and st.P[0, 0, 1] == 0 and st.P[0, 1, 0] == 0
        assert abs(sigma ** 2 * st.P[0, 1, 1] - var_kf[k]) <= 1e-12 * var_kf[k]


@pytest.mark.parametrize("make", [lambda: ProjectionEstimator(0.7, 0.5), lambda: RecursiveLeastSquares(3.0, 0.97)])
def test_masked_estimator_is_the_reduced_model_estimator(make):
    """Known entries stay at theta0; the free ones follow the same estimator on y - h_k'theta_k = h_f'theta_f."""
    H, y, w0 = _data(1)
    known = np.array([False, True, False, True])
    full, st = _run(make().hold_known(known), H, y, w0)
    reduced, _ = _run(make(), H[:, ~known], y - H[:, known] @ w0[known], w0[~known])
    assert np.all(full[:, known] == w0[known])
    np.testing.assert_allclose(full[:, ~known], reduced, rtol=1e-12, atol=1e-12)
    if st.P is not None:
        assert np.all(st.P[0][known] == 0) and np.all(st.P[0][:, known] == 0)
    unmasked, _ = _run(make(), H, y, w0)
    assert np.max(np.abs(unmasked[:, known] - w0[known])) > 1e-3  # without the mask they would move


def test_no_mask_and_all_false_mask_are_the_plain_estimator():
    H, y, w0 = _data(2)
    plain, _ = _run(modified_projection(1.0, 1.0), H, y, w0)
    none, _ = _run(modified_projection(1.0, 1.0).hold_known(np.zeros(4, bool)), H, y, w0)
    np.testing.assert_array_equal(plain, none)


def test_known_mask_parsing():
    np.testing.assert_array_equal(known_mask(["a1"], 1, 1), [True, False])
    np.testing.assert_array_equal(known_mask("a2, b1", 2, 2), [False, True, True, False])
    np.testing.assert_array_equal(known_mask([False, True, False, False], 2, 2), [False, True, False, False])
    assert known_mask(None, 2, 2) is None and known_mask([], 2, 2) is None


@pytest.mark.parametrize("known,text", [(["c1"], "unknown parameter 'c1'"), (["a1", "a1"], "twice"),
                                        ([True], "one boolean per parameter"), (["a1", "b1"], "every parameter"),
                                        (3, "must be a list"), ([1, "a1"], "must be a list")])
def test_bad_masks_name_the_field(known, text):
    with pytest.raises(ConfigError) as ei:
        run_config(dict(INTEGRATOR, known=known, steps=2))
    assert ei.value.field == "known" and text in str(ei.value)


def test_error_free_refuses_a_mask():
    with pytest.raises(ConfigError) as ei:
        run_config(dict(INTEGRATOR, estimator="error-free", controller="one-step-ahead", steps=2))
    assert ei.value.field == "known" and "error-free" in str(ei.value)


def test_every_one_step_estimator_supports_the_mask():
    """Each registered estimator but the error-free one holds a known entry fixed."""
    H, y, w0 = _data(5)
    known = np.array([True, False, False, False])
    for name, factory in ESTIMATORS.items():
        est = factory()
        if name == "error-free":
            assert not est.supports_known
            continue
        out, _ = _run(est.hold_known(known), H, y, w0)
        assert np.all(out[:, 0] == w0[0]) and np.ptp(out[:, 1]) > 0, name


def test_cli_known_option(tmp_path, capsys):
    out = tmp_path / "run.json"
    rc = main(["simulate", "--plant-a", "1", "--plant-b", "0.5", "--estimator", "rls", "--controller", "cautious",
               "--theta0", "1,0.2", "--known", "a1", "--steps", "20", "--engine", "numpy", "--out", str(out)])
    assert rc in (0, None)
    import json

    res = json.loads(out.read_text())
    assert res["config"]["known"] == "a1"
    assert main(["simulate", "--known", "z9", "--steps", "5"]) == 2
    assert "known" in capsys.readouterr().err


@pytest.mark.parametrize("known, text", [
    (3, "must be a list of parameter names (a1, a2, b1, b2) or of 4 booleans, got 3"),
    ([1, "a1"], "must be a list of parameter names (a1, a2, b1, b2) or of 4 booleans, got [1, 'a1']"),
    ([True], "needs one boolean per parameter [a1, a2, b1, b2] (4), got 1"),
    (["c1"], "unknown parameter 'c1'; the layout (3.2) has a1, a2, b1, b2"),
    (["a1", "a2", "b1", "b2"], "every parameter is known: nothing is left to estimate"),
    ([True] * 4, "every parameter is known: nothing is left to estimate"),
])
def test_known_mask_refusals_word_for_word(known, text):
    """Each refusal names the field it was given and says, in full, what it got and what the layout is."""
    with pytest.raises(ConfigError) as ei:
        known_mask(known, 2, 2, field_name="mask_field")
    assert ei.value.field == "mask_field" and str(ei.value) == f"mask_field: {text}"


@pytest.mark.parametrize("mask, text", [
    (np.array([1, 0, 0, 0]), "must be a (p,) boolean mask, got array([1, 0, 0, 0])"),
    (np.zeros((2, 2), bool), "must be a (p,) boolean mask, got array([[False, False],\n       [False, False]])"),
    (np.ones(4, bool), "every parameter is known: nothing is left to estimate"),
])
def test_hold_known_refusals_word_for_word(mask, text):
    with pytest.raises(ConfigError) as ei:
        modified_projection(1.0, 1.0).hold_known(mask, field_name="hold_field")
    assert ei.value.field == "hold_field" and str(ei.value) == f"hold_field: {text}"


def test_masks_are_boolean_and_free_is_its_float_complement():
    for known in (["a2", "b1"], [False, True, True, False], [np.False_, np.True_, np.True_, np.False_]):
        mask = known_mask(known, 2, 2)
        assert mask.dtype == bool and mask.tolist() == [False, True, True, False]
    est = modified_projection(1.0, 1.0)
    free = est.free(4)
    assert free.dtype == float and free.tolist() == [1.0, 1.0, 1.0, 1.0]
    free = est.hold_known(known_mask(["a2", "b1"], 2, 2)).free(4)
    assert free.dtype == float and free.tolist() == [1.0, 0.0, 0.0, 1.0]


def test_known_mask_names_the_known_field_by_default():
    with pytest.raises(ConfigError) as ei:
        known_mask(["c1"], 1, 1)
    assert ei.value.field == "known" and str(ei.value).startswith("known: unknown parameter 'c1'")


def test_hold_known_none_or_all_false_clears_the_mask():
    """No mask and an all-False mask are both "nothing known": ``known`` is None again and the settings carry no mask."""
    est = modified_projection(1.0, 1.0).hold_known(np.array([True, False]))
    assert est.settings()["known"] == [True, False]
    assert est.hold_known(None).known is None and "known" not in est.settings()
    est.hold_known(np.array([True, False])).hold_known(np.zeros(2, bool))
    assert est.known is None and est.settings() == {"name": "modified-projection", "a": 1.0, "c": 1.0}


def test_settings_carry_the_mask_as_bools():
    est = RecursiveLeastSquares(P0=10.0).hold_known(known_mask(["b1"], 1, 2))
    assert est.settings() == {"name": "rls", "P0": 10.0, "forgetting": 1.0, "known": [False, True, False]}


def test_a_mask_of_another_length_than_theta0_is_refused_at_init():
    est = modified_projection(1.0, 1.0).hold_known(np.array([True, False, False]))
    with pytest.raises(ConfigError) as ei:
        est.init(np.zeros((2, 4)))
    assert ei.value.field == "known"
    assert str(ei.value) == "known: needs one entry per parameter (p = 4), got 3"
