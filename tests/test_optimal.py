"""The Bellman-optimal dual control of the integrator with unknown gain (dualopt.optimal, issue 19).

Grids stated: the default :class:`dualopt.optimal.Grid` (eta in [0, 8], 41 nodes; 31 beta nodes
equally spaced in asinh(beta) on [0, 30] plus beta = inf; 20 Gauss-Hermite nodes; 41 coarse inputs
and 30 golden-section steps) and its refinement ``Grid().refined(2)`` (81 x 61 state nodes).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dualopt import optimal
from dualopt.controllers.certainty import Cautious
from dualopt.controllers.optimal import OptimalDual, solution_for
from dualopt.errors import ConfigError
from dualopt.estimators import RecursiveLeastSquares
from dualopt.registry import CONTROLLERS, load_all


@pytest.fixture(scope="module")
def sol10():
    return solution_for(10, optimal.Grid())


def test_transition_is_the_kalman_filter_in_normalised_variables():
    rng = np.random.default_rng(3)
    y, b_hat, P, u = rng.normal(size=50), rng.normal(size=50), rng.uniform(0.05, 4, 50), rng.normal(size=50) * 3
    sigma = 0.7
    b = b_hat + np.sqrt(P) * rng.normal(size=50)
    y_next = y + b * u + sigma * rng.normal(size=50)  # the plant
    b_new, P_new = optimal.kalman_step(y, b_hat, P, u, y_next, sigma)
    # the filter written out again: posterior of b ~ N(b_hat, P) after y_next = y + b u + e
    info = 1 / P + u * u / sigma ** 2
    assert np.allclose(P_new, 1 / info)
    assert np.allclose(b_new, (b_hat / P + u * (y_next - y) / sigma ** 2) / info)
    eta, beta, v = y / sigma, b_hat / np.sqrt(P), np.sqrt(P) * u / sigma
    xi = (y_next - y - b_hat * u) / (sigma * np.sqrt(1 + v * v))  # standardised innovation
    eta_n, beta_n = optimal.transition(eta, beta, v, xi)
    assert np.allclose(eta_n, y_next / sigma)
    assert np.allclose(beta_n, b_new / np.sqrt(P_new))


def test_standardised_innovation_is_standard_normal_under_the_prior():
    rng = np.random.default_rng(4)
    R, sigma, b_hat, P, u, y = 200_000, 1.3, 0.4, 2.0, 0.9, 0.5
    b = b_hat + math.sqrt(P) * rng.normal(size=R)
    y_next = y + b * u + sigma * rng.normal(size=R)
    v = math.sqrt(P) * u / sigma
    xi = (y_next - y - b_hat * u) / (sigma * math.sqrt(1 + v * v))
    assert abs(xi.mean()) < 0.01 and abs(xi.var() - 1) < 0.01


def test_least_squares_with_a1_known_is_the_exact_kalman_filter():
    """RLS, mu = 1, P_rls(0) = P(0)/sigma^2 and a1 held: b_hat and sigma^2 P_rls equal the Kalman recursion."""
    rng = np.random.default_rng(5)
    sigma, P0, b_hat0, R = 0.5, 2.0, 0.3, 4
    est = optimal.kalman_estimator(P0, sigma)
    state = est.init(np.tile([1.0, b_hat0], (R, 1)))
    b_hat, P = np.full(R, b_hat0), np.full(R, P0)
    y = rng.normal(size=R)
    for _ in range(30):
        u = rng.normal(size=R) * 2
        y_next = y + 0.8 * u + sigma * rng.normal(size=R)
        state = est.update(state, np.stack([y, u], 1), y_next).state
        b_hat, P = optimal.kalman_step(y, b_hat, P, u, y_next, sigma)
        y = y_next
    assert np.allclose(state.theta_hat[:, 0], 1.0, rtol=0, atol=0)
    assert np.allclose(state.theta_hat[:, 1], b_hat, rtol=1e-10)
    assert np.allclose(sigma ** 2 * state.P[:, 1, 1], P, rtol=1e-10)


def test_one_step_to_go_is_the_cautious_law():
    sol = optimal.solve(1)
    g = sol.grid
    eta, beta = np.meshgrid(g.eta_nodes, g.beta_nodes[:-1], indexing="ij")
    v_cautious = -beta * eta / (1 + beta * beta)  # u = -b_hat y / (b_hat^2 + P), normalised
    assert np.allclose(sol.policy[1, :, :-1], v_cautious * np.sqrt(1 + beta * beta), atol=1e-7)
    assert np.allclose(sol.value[1, :, :-1], 1 + eta * eta / (1 + beta * beta), rtol=1e-12)
    rng = np.random.default_rng(6)
    y, b_hat, P = rng.normal(size=40) * 3, rng.normal(size=40), rng.uniform(0.01, 5, 40)
    v, _ = sol.bellman(1, y, b_hat / np.sqrt(P))
    assert np.allclose(v * 1 / np.sqrt(P), -b_hat * y / (b_hat ** 2 + P), atol=1e-6)  # sigma = 1
    # the tabulated policy interpolated off the nodes: close to cautious (the interpolation error)
    u = sol.u_at(1, y, b_hat, P, 1.0)
    assert np.allclose(u, -b_hat * y / (b_hat ** 2 + P), atol=0.05 * (1 + np.abs(y)))


@pytest.mark.parametrize("n", [1, 4, 10])
def test_known_gain_limit_is_minimum_variance(sol10, n):
    y = np.array([-3.0, -0.5, 0.2, 1.0, 6.0, 12.0])
    for b in (0.4, -1.7):
        u = sol10.u_at(n, y, np.full(y.size, b), np.full(y.size, 1e-12), 0.8)
        assert np.allclose(u, -y / b, rtol=1e-6)
    # and from the Bellman minimisation itself at a large beta: beta v -> -eta
    v, V = sol10.bellman(n, y, 1e4)
    assert np.allclose(1e4 * v, -y, rtol=1e-4, atol=1e-4)
    assert np.allclose(V, n, rtol=1e-3)


def test_uncertain_gain_is_not_minimum_variance(sol10):
    """The limit above is a property of P -> 0: with P = b_hat^2 the law is far from -y/b_hat."""
    y = np.array([3.0, 5.0])
    u = sol10.u_at(10, y, np.array([1.0, 1.0]), np.array([1.0, 1.0]), 1.0)
    assert np.all(np.abs(u + y) > 0.1 * y)


def test_value_is_above_the_known_gain_loss_and_grows_with_uncertainty(sol10):
    V = [sol10.optimal_loss(b) for b in (0.25, 0.5, 1, 2, 4)]
    assert all(v > 10 for v in V)
    assert all(a >= b for a, b in zip(V, V[1:]))


def test_no_input_at_the_edge_of_the_search(sol10):
    assert sol10.edge_hits.sum() == 0


def test_grid_refinement_changes_the_optimal_loss_by_less_than_half_a_percent(sol10):
    fine = optimal.solve(10, optimal.Grid().refined(2))
    for beta0 in (0.25, 1.0, 4.0):
        coarse, ref = sol10.optimal_loss(beta0), fine.optimal_loss(beta0)
        assert abs(coarse / ref - 1) < 0.005, (beta0, coarse, ref)


def test_numpy_and_compiled_expectations_agree():
    pytest.importorskip("numba")
    a = optimal.solve(3, engine="numpy")
    b = optimal.solve(3, engine="compiled")
    assert np.allclose(a.value, b.value, rtol=1e-12, atol=1e-12)


def test_grid_and_controller_settings_are_checked():
    with pytest.raises(ConfigError, match="grid.n_eta"):
        optimal.Grid(n_eta=2)
    with pytest.raises(ConfigError, match="grid.eta_max"):
        optimal.Grid(eta_max=-1.0)
    with pytest.raises(ConfigError, match="horizon"):
        optimal.solve(0)
    with pytest.raises(ConfigError, match="grid.bogus"):
        OptimalDual(horizon=3, grid={"bogus": 1})
    with pytest.raises(ConfigError, match="sigma"):
        OptimalDual(horizon=3, sigma=0)
    load_all()
    assert CONTROLLERS["optimal-dual"] is OptimalDual


def test_controller_refuses_a1_estimated_and_runs_longer_than_the_horizon():
    ctrl = OptimalDual(horizon=3)
    plant = optimal.prior_gain_integrator(b_hat0=1.0, P0=1e-12)
    from dualopt.simulate import simulate

    with pytest.raises(ConfigError, match="known"):
        simulate(plant, RecursiveLeastSquares(P0=1.0), ctrl, "constant:0", 3, [1.0, 1.0], runs=2, seed=0)
    with pytest.raises(ConfigError, match="steps"):
        simulate(plant, optimal.kalman_estimator(1.0, 1.0), ctrl, "constant:0", 4, [1.0, 1.0], runs=2, seed=0)


# ----------------------------------------------------------------- the prior-gain plant
def test_each_run_draws_its_gain_from_its_own_stream_before_its_noise():
    """Run r's gain is b_hat(0) + sqrt(P(0)) z, z the first draw of default_rng(seed + r), then its noise."""
    mc = optimal.monte_carlo(Cautious(), 0.5, 6, 5, seed=40, P0=2.0, sigma=0.5)
    for r in range(5):
        z = np.random.default_rng(40 + r).standard_normal(7)
        assert mc.gains[r] == 0.5 * math.sqrt(2.0) + math.sqrt(2.0) * z[0]
    # the same run alone, and inside a larger batch, has the same gain and losses (no dependence on the batch)
    alone = optimal.monte_carlo(Cautious(), 0.5, 6, 1, seed=42, P0=2.0, sigma=0.5)
    assert alone.gains[0] == mc.gains[2]
    assert np.array_equal(alone.cumulative[0], mc.cumulative[2])


def test_prior_gain_plant_is_registered_with_the_kalman_settings():
    from dualopt.plants import make_plant

    plant = make_plant(optimal.PLANT, {"b_hat0": 0.7, "P0": 2.0, "noise_std": 0.5})
    assert isinstance(plant, optimal.PriorGainIntegrator)
    assert plant.defaults["theta0"] == [1.0, 0.7]
    assert plant.defaults["P0"] == pytest.approx(2.0 / 0.25)  # least-squares P(0) = P(0) / sigma^2
    for bad, field in (({"P0": 0.0}, "P0"), ({"noise_std": 0.0}, "noise_std")):
        with pytest.raises(ConfigError, match=field):
            make_plant(optimal.PLANT, bad)


def test_a_sweep_row_is_the_monte_carlo_run_of_its_seed(tmp_path):
    """The study's sweeps and monte_carlo run one loop: row (law, seed s) equals run s - seed bit for bit."""
    from dualopt.sweep import run_sweep

    doc = {"base": optimal.loop_config(0.5, 8, sigma=0.5, P0=2.0),
           "grid": {"variant": [{"label": "c", "controller": "cautious"},
                                {"label": "o", "controller": "optimal-dual", "controller_options": {"horizon": 8,
                                                                                                     "sigma": 0.5}}],
                    "seed": {"range": [20, 26]}}}
    table = run_sweep(doc, tmp_path / "s", progress=False, heatmap=False).sort_values("seed")
    for label, ctrl in (("c", Cautious()), ("o", OptimalDual(horizon=8, sigma=0.5))):
        mc = optimal.monte_carlo(ctrl, 0.5, 8, 6, seed=20, sigma=0.5, P0=2.0)
        rows = table[table["variant"] == label]
        assert list(rows["seed"]) == list(range(20, 26))
        # the same y(k); only the order of the sums differs (sum y^2 / sigma^2 against sum (y / sigma)^2)
        assert np.allclose(rows["sum_sq_output"].to_numpy() / 0.25, mc.cumulative[:, -1], rtol=1e-13, atol=0)


# ----------------------------------------------------------------- Monte Carlo against the DP value
RUNS = 10_000


@pytest.mark.parametrize("beta0", [0.5, 2.0])
def test_monte_carlo_of_optimal_dual_matches_the_dp_value(sol10, beta0):
    mc = optimal.monte_carlo(OptimalDual(horizon=10), beta0, 10, RUNS, seed=11)
    mean, se = mc.loss(10)
    dp = sol10.optimal_loss(beta0)
    assert mc.stopped == 0
    assert abs(mean - dp) < 3 * se, (mean, se, dp)


@pytest.mark.parametrize("beta0", [0.5, 2.0])
@pytest.mark.parametrize("name", ["one-step-ahead", "cautious", "dual-ls", "dual-projection", "goodwin",
                                  "wittenmark", "padilla"])
def test_no_law_beats_the_dp_value(sol10, name, beta0):
    load_all()
    mc = optimal.monte_carlo(CONTROLLERS[name](), beta0, 10, RUNS, seed=12)
    mean, se = mc.loss(10)
    assert mean > sol10.optimal_loss(beta0) - 3 * se, (name, mean, se)


def test_cautious_law_is_strictly_worse_where_the_prior_is_vague(sol10):
    """A check that the comparison above can fail in the other direction: at beta0 = 0.5 the
    cautious law is measurably above the optimum (its turn-off)."""
    mean, se = optimal.monte_carlo(Cautious(), 0.5, 10, RUNS, seed=13).loss(10)
    assert mean - sol10.optimal_loss(0.5) > 3 * se


def test_constant_reference_is_the_regulation_problem_of_y_minus_y_star():
    """y* = 2 with y(0) = 2.5 gives the inputs of y* = 0 with y(0) = 0.5 (same gains and noise)."""
    from dualopt.simulate import RunConfig, simulate

    def run(y_star, y0, reference):
        cfg = dict(optimal.loop_config(0.5, 6), controller="optimal-dual", controller_options={"horizon": 6},
                   reference=reference, y_init=[y0], runs=40, seed=list(range(40)))
        plant, est, ctrl, kw = RunConfig.from_dict(cfg).build()
        return simulate(plant, est, ctrl, **kw, record=("y", "u"))

    shifted, base = run(2.0, 2.5, "constant:2"), run(0.0, 0.5, "constant:0")
    assert np.allclose(shifted.series["u"], base.series["u"], rtol=1e-9, atol=1e-12)
    assert np.allclose(shifted.series["y"] - 2.0, base.series["y"], rtol=1e-9, atol=1e-12)
    with pytest.raises(ConfigError, match="reference"):
        run(0.0, 0.0, [0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0])
