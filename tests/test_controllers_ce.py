"""Certainty-equivalence controllers: exact tracking, pole placement, Remark 1."""

import numpy as np
import pytest
from scipy.signal import lfilter

from dualopt.controllers.base import StepContext
from dualopt.controllers.certainty import OneStepAhead, PolePlacement, WeightedOneStepAhead
from dualopt.errors import ConfigError
from dualopt.estimators import Projection
from dualopt.plants import DARMAPlant
from dualopt.simulate import simulate
from dualopt.sylvester import closed_loop_polynomial, solve_pole_placement


def _ref(k):
    k = np.asarray(k)
    return np.where(k >= 1, np.sin(0.15 * k) + 0.5 * np.sign(np.sin(0.05 * k)), 0.0)


@pytest.mark.parametrize("a,b", [([1.5, -0.7], [1.0, 0.5]), ([0.9], [2.0]), ([1.2, -0.5, 0.1], [1.0, -0.3])])
def test_one_step_ahead_with_true_parameters_tracks_exactly(a, b):
    plant = DARMAPlant(a, b)
    res = simulate(plant, Projection(), OneStepAhead(), _ref, 60, plant.theta).run(0)
    n = plant.n
    np.testing.assert_allclose(res["y"][n:], res["y_ref"][n:], atol=1e-12)
    np.testing.assert_allclose(res["theta_hat"][-1], plant.theta, atol=1e-14)


def test_weighted_one_step_alpha_zero_is_one_step_ahead():
    plant = DARMAPlant([1.5, -0.7], [1.0, 0.5])
    th0 = [1.0, -0.2, 0.5, 0.1]
    r1 = simulate(plant, Projection(), WeightedOneStepAhead(alpha=0.0), _ref, 80, th0).run(0)
    r2 = simulate(plant, Projection(), OneStepAhead(), _ref, 80, th0).run(0)
    np.testing.assert_allclose(r1["u"], r2["u"], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("a_star", [[1.0], [1.0, -0.5, 0.06], [1.0, 0.3]])
def test_pole_placement_true_parameters_gives_a_star(a_star):
    # (6.36): nonminimum phase, unstable
    plant = DARMAPlant([2.0, -0.99], [0.5, 1.0])
    sol = solve_pole_placement(plant.theta[None, :], 2, 2, a_star)
    assert not sol.singular[0]
    assert sol.residual[0] < 1e-12
    cl = closed_loop_polynomial(plant.theta[None, :], 2, sol.P, sol.Q)[0]
    np.testing.assert_allclose(cl[: len(a_star)], a_star, atol=1e-12)
    np.testing.assert_allclose(cl[len(a_star):], 0, atol=1e-12)
    # closed-loop poles (roots of P B' + Q A in z) are those of A* (plus poles at z = 0)
    poles = np.roots(np.where(np.abs(cl) < 1e-12, 0.0, cl))
    nonzero = np.sort_complex(poles[np.abs(poles) > 1e-6])
    np.testing.assert_allclose(nonzero, np.sort_complex(np.roots(a_star)) if len(a_star) > 1 else [], atol=1e-8)
    # simulated closed loop: A* y = P B' y*
    res = simulate(plant, Projection(), PolePlacement(a_star=a_star), _ref, 80, plant.theta).run(0)
    PB = np.convolve(sol.P[0], plant.b)
    expected = lfilter(PB, a_star, res["y_ref"])
    np.testing.assert_allclose(res["y"], expected, atol=1e-9)


def test_common_factor_is_remark_1():
    # A = (1 - 0.5 q^-1)(1 - 0.3 q^-1), B' = 1 - 0.5 q^-1: common factor
    theta = np.array([[0.8, -0.15, 1.0, -0.5], [2.0, -0.99, 0.5, 1.0]])
    sol = solve_pole_placement(theta, 2, 2)
    assert sol.singular.tolist() == [True, False]
    ctl = PolePlacement()
    ctl.reset(2, 2, 2)
    ctx = StepContext.from_arrays(theta, np.ones((2, 3)), [1.0, 1.0], 2, 2)
    out = ctl.control(ctx)
    assert out.hold_estimate.tolist() == [True, False]
    assert [e.kind for e in out.events] == ["sylvester-singular"]
    assert out.u[0] == 0.0 and np.isfinite(out.u[1])
    # once a design exists it is reused when the estimate becomes singular
    ctl.reset(1, 2, 2)
    good = StepContext.from_arrays(theta[1:], np.ones((1, 3)), [1.0], 2, 2)
    u_good = ctl.control(good).u
    bad = StepContext.from_arrays(theta[:1], np.ones((1, 3)), [1.0], 2, 2)
    out = ctl.control(bad)
    assert out.hold_estimate.tolist() == [True]
    P = solve_pole_placement(theta[1:], 2, 2).P
    np.testing.assert_allclose(ctl.design.P, P)
    assert np.isfinite(out.u[0]) and u_good.shape == (1,)


def test_singular_is_decided_by_the_singular_values_near_a_common_factor():
    """Remark 1's test is sigma_min / sigma_max < rcond_tol: the Frobenius lower bound that spares the SVD at most
    steps must decide exactly as the singular values of every matrix do, also within a factor 2 of the tolerance."""
    from dualopt.sylvester import a_poly, bprime_poly, sylvester_matrix

    rng = np.random.default_rng(2)
    R = 4000
    r, s, b = rng.uniform(-0.9, 0.9, R), rng.uniform(-0.9, 0.9, R), rng.uniform(0.5, 2.0, R)
    d = 10 ** rng.uniform(-13, -6, R) * rng.choice([-1, 1], R)  # B' = b (1 - (r + d) q^-1): near A's root r
    theta = np.stack([r + s, -r * s, b, -b * (r + d)], axis=1)
    sol = solve_pole_placement(theta, 2, 2)
    sv = np.linalg.svd(sylvester_matrix(a_poly(theta, 2), bprime_poly(theta, 2)), compute_uv=False)
    ratio = sv[:, -1] / sv[:, 0]
    assert 0.2 * R < sol.singular.sum() < 0.8 * R and ((ratio > 1e-10) & (ratio < 2e-10)).sum() > 50
    np.testing.assert_array_equal(sol.singular, ~(ratio >= 1e-10))
    np.testing.assert_allclose(sol.rcond[sol.singular], ratio[sol.singular], rtol=1e-6)  # the events' rcond
    assert np.all(sol.rcond[~sol.singular] <= ratio[~sol.singular] * (1 + 1e-9))  # elsewhere a lower bound
    assert np.all(sol.P[sol.singular] == 0) and np.all(sol.residual[~sol.singular] < 1e-6)


def test_remark_1_holds_theta_in_closed_loop():
    plant = DARMAPlant([2.0, -0.99], [0.5, 1.0])
    res = simulate(plant, Projection(), PolePlacement(), _ref, 5, [0.8, -0.15, 1.0, -0.5]).run(0)
    assert res.events and all(e.kind == "sylvester-singular" for e in res.events)
    np.testing.assert_array_equal(res["theta_hat"][-1], [0.8, -0.15, 1.0, -0.5])


def test_bad_controller_input():
    with pytest.raises(ConfigError) as exc:
        WeightedOneStepAhead(alpha=-1)
    assert exc.value.field == "alpha"
    with pytest.raises(ConfigError) as exc:
        PolePlacement(a_star=[1, 2, 3, 4, 5, 6]).reset(1, 2, 2)
    assert exc.value.field == "a_star"


def test_one_step_ahead_b1_zero_is_an_event_not_a_division():
    ctx = StepContext.from_arrays([[0.5, 0.0]], [[1.0]], [1.0], 1, 1)
    out = OneStepAhead(b1_sign=1.0).control(ctx)
    assert np.isfinite(out.u).all()
    assert [e.kind for e in out.events] == ["b1-near-zero"]


def test_str_user_schedule_invalid_weight_is_zero_with_event():
    """A callable alpha returning NaN or a negative value: 0 is used and reported (no silent NaN)."""
    ctl = WeightedOneStepAhead(alpha=lambda ctx: np.array([np.nan, -1.0, 0.2]))
    ctx = StepContext.from_arrays(np.tile([0.5, 0.1, 1.0, 0.2], (3, 1)), np.tile([1.0, 0.5, 0.3], (3, 1)),
                                  [1.0, 1.0, 1.0], 2, 2)
    out = ctl.control(ctx)
    assert out.info["alpha"].tolist() == [0.0, 0.0, 0.2]
    assert np.all(np.isfinite(out.u))
    np.testing.assert_array_equal(out.u[:2], OneStepAhead().control(ctx).u[:2])
    assert [(e.kind, e.run) for e in out.events] == [("weight-invalid", 0), ("weight-invalid", 1)]
