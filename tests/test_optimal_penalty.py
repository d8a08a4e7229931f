"""The Bellman-optimal dual control with an input penalty: loss E sum [y(k)^2 + rho u(k-1)^2] (issue 19).

The penalty adds the state gamma = sqrt(rho / (b_hat^2 + P)) (``dualopt.optimal.solve(..., penalty=True)``).
Grid stated: ``SMALL`` below (21 eta x 16 beta x 12 gamma nodes, 21 coarse inputs, 16 golden-section steps,
20 Gauss-Hermite nodes), a coarse grid that keeps these tests fast; the default
:data:`dualopt.optimal.PENALTY_GRID` and its refinement error are in docs/extensions.md.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from dualopt import optimal
from dualopt._generated.closed_forms import cautious_quadratic
from dualopt.controllers.certainty import Cautious, OneStepAhead
from dualopt.controllers.optimal import OptimalDual, solution_for
from dualopt.errors import ConfigError

SMALL = optimal.Grid(n_eta=21, n_beta=16, n_v=21, golden_iters=16, n_gamma=12)


@pytest.fixture(scope="module")
def pen6():
    return solution_for(6, SMALL, True)


def test_gamma_zero_table_is_the_dp_without_penalty(pen6):
    """rho -> 0: the gamma = 0 table of the penalised solve is the solve without a penalty, bit for bit
    (gamma' = 0 from gamma = 0), and a tiny rho gives the inputs of rho = 0."""
    plain = solution_for(6, SMALL)
    n_eta = SMALL.n_eta
    assert np.array_equal(pen6.value[:, :n_eta], plain.value)
    assert np.array_equal(pen6.policy[:, :n_eta], plain.policy)
    for beta0 in (0.5, 2.0):
        assert pen6.optimal_loss(beta0, gamma0=0.0) == plain.optimal_loss(beta0)
    rng = np.random.default_rng(1)
    y, b_hat, P = rng.normal(size=30) * 2, rng.normal(size=30), rng.uniform(0.05, 3, 30)
    def gap(rho):
        return max(np.abs(pen6.u_at(n, y, b_hat, P, 1.0, rho=rho) - plain.u_at(n, y, b_hat, P, 1.0)).max()
                   for n in (1, 3, 6))

    # continuous at rho = 0, the gap linear in gamma = sqrt(rho / (b_hat^2 + P)) (measured 1.5e-6 at 1e-12)
    assert gap(1e-12) < 1e-5
    assert 30 < gap(1e-8) / gap(1e-12) < 300
    # and the penalty matters: rho = 1 is far from rho = 0, and costs more
    assert not np.allclose(pen6.u_at(3, y, b_hat, P, 1.0, rho=1.0), plain.u_at(3, y, b_hat, P, 1.0), atol=0.05)
    g1 = float(optimal.gamma_of(1.0, 0.5, 1.0))
    assert pen6.optimal_loss(0.5, gamma0=g1) > plain.optimal_loss(0.5) + 1.0


def test_one_step_to_go_is_the_cautious_law_with_input_penalty(pen6):
    """n = 1: u minimises the generated cautious cost (5.3) plus rho u^2 (its q2 + rho), and V_1 is that cost."""
    rng = np.random.default_rng(2)
    sigma = 0.7
    y, b_hat = rng.normal(size=60) * 3, rng.normal(size=60)
    P, rho = rng.uniform(0.01, 5, 60), rng.uniform(0.0, 4.0, 60)
    q2, q1, q0 = cautious_quadratic(b_hat, y, P, 0.0, 0.0)  # E[(y + b u)^2] with b ~ N(b_hat, P), (5.3)
    q2 = q2 + rho  # the input penalty
    u_law = -q1 / (2 * q2)
    eta, beta, gamma = y / sigma, b_hat / np.sqrt(P), optimal.gamma_of(rho, b_hat, P)
    v, V = pen6.bellman(1, eta, beta, gamma)
    assert np.allclose(sigma * v / np.sqrt(P), u_law, rtol=1e-6, atol=1e-8)
    cost = (q2 * u_law ** 2 + q1 * u_law + q0 + sigma ** 2) / sigma ** 2  # plus the noise, sigma^2 units
    assert np.allclose(V, cost, rtol=1e-9)
    # the tables at their nodes hold the same law (w = v sqrt(1 + beta^2))
    g = SMALL
    gam, et, be = np.meshgrid(g.gamma_nodes, g.eta_nodes, g.beta_nodes[:-1], indexing="ij")
    bh, Pn = be, np.ones_like(be)  # P = 1: b_hat = beta
    q2n, q1n, _ = cautious_quadratic(bh, et, Pn, 0.0, 0.0)
    u_nodes = -q1n / (2 * (q2n + gam ** 2 * (bh ** 2 + Pn)))  # rho = gamma^2 (b_hat^2 + P)
    W = pen6.policy[1].reshape(g.n_gamma, g.n_eta, g.n_beta + 1)[:, :, :-1]
    assert np.allclose(W, u_nodes * np.sqrt(1 + be ** 2), atol=1e-6)


def test_known_gain_with_input_penalty_is_the_lq_regulator(pen6):
    """beta = infinity: V_n = s_n eta^2 + c_n of the scalar LQ problem, here by numerical minimisation."""
    g = SMALL
    mus = g.gamma_nodes ** 2  # rho / b^2
    V = pen6.value.reshape(pen6.horizon + 1, g.n_gamma, g.n_eta, g.n_beta + 1)
    W = pen6.policy.reshape(V.shape)
    for k, mu in enumerate(mus):
        s, c = 0.0, 0.0
        for n in range(1, pen6.horizon + 1):
            # E over xi of the stage cost and V_{n-1}: (1 + s)((x + z)^2 + 1) + mu z^2 + c at x = 1
            res = minimize_scalar(lambda z, s=s, mu=mu: (1 + s) * (1 + z) ** 2 + mu * z * z,
                                  bounds=(-2, 1), method="bounded", options={"xatol": 1e-12})
            s, c = res.fun, c + 1 + s
            assert np.allclose(V[n, k, :, -1], s * g.eta_nodes ** 2 + c, rtol=1e-8), (mu, n)
            assert np.allclose(W[n + 0, k, :, -1], res.x * g.eta_nodes, rtol=1e-6, atol=1e-9), (mu, n)
    # the plant-unit law at P -> 0 is that regulator: u = z sigma / b
    y = np.array([-2.0, 0.5, 3.0])
    b, rho = 1.5, 0.9
    u = pen6.u_at(2, y, np.full(3, b), np.full(3, 1e-14), 1.0, rho=rho)
    mu = rho / b ** 2
    z1 = -(1 + mu / (1 + mu)) / (1 + mu / (1 + mu) + mu)  # n = 2: s_1 = mu / (1 + mu)
    # gamma = sqrt(mu) lies between two nodes: the policy is interpolated linearly in s there
    assert np.allclose(u, z1 * y / b, rtol=0.05)


def test_largest_penalty_table_is_almost_no_control(pen6):
    """gamma = gamma_max (rho = 4 10^4 b^2): u ~ 0 and V_n ~ n eta^2 + n (n + 1) / 2, the loss without control."""
    g = SMALL
    V = pen6.value.reshape(pen6.horizon + 1, g.n_gamma, g.n_eta, g.n_beta + 1)
    W = pen6.policy.reshape(V.shape)
    for n in (1, 4, 6):
        assert np.allclose(V[n, -1], (n * g.eta_nodes ** 2 + n * (n + 1) / 2)[:, None], rtol=1e-3)
        assert np.all(np.abs(W[n, -1]) <= 1e-3 * (1 + g.eta_nodes[:, None]))
    assert pen6.edge_hits.sum() == 0


def test_numpy_and_compiled_expectations_agree_with_the_penalty():
    pytest.importorskip("numba")
    g = optimal.Grid(n_eta=11, n_beta=6, n_gamma=5, n_v=11, golden_iters=8, n_quad=8)
    a = optimal.solve(3, g, engine="numpy", penalty=True)
    b = optimal.solve(3, g, engine="compiled", penalty=True)
    assert np.allclose(a.value, b.value, rtol=1e-12, atol=1e-12)


RUNS = 10_000


@pytest.mark.parametrize("beta0,rho", [(0.5, 0.5), (2.0, 2.0)])
def test_monte_carlo_with_input_penalty_matches_the_dp_value(pen6, beta0, rho):
    ctrl = OptimalDual(horizon=6, grid=SMALL, rho=rho)
    mc = optimal.monte_carlo(ctrl, beta0, 6, RUNS, seed=21, rho=rho)
    mean, se = mc.loss(6)
    dp = pen6.optimal_loss(beta0, gamma0=float(optimal.gamma_of(rho, beta0, 1.0)))
    assert mc.stopped == 0
    assert abs(mean - dp) < 3 * se, (mean, se, dp)
    # the laws that ignore the penalty are above the optimum of the penalised loss
    for law in (Cautious(), OneStepAhead()):
        m, s = optimal.monte_carlo(law, beta0, 6, RUNS, seed=21, rho=rho).loss(6)
        assert m > dp - 3 * s, (law.name, m, s, dp)


def test_monte_carlo_counts_the_input_penalty():
    a = optimal.monte_carlo(Cautious(), 1.0, 5, 20, seed=3, sigma=0.5)
    b = optimal.monte_carlo(Cautious(), 1.0, 5, 20, seed=3, sigma=0.5, rho=2.0)
    u = a.result.series["u"] / 0.5
    assert np.allclose(b.cumulative - a.cumulative, np.cumsum(2.0 * u * u, axis=1), rtol=1e-12)


def test_rho_is_checked():
    for bad in (-0.1, float("nan"), "x"):
        with pytest.raises(ConfigError, match="rho"):
            OptimalDual(horizon=3, rho=bad)
    plain = optimal.solve(1, SMALL)
    with pytest.raises(ConfigError, match="rho"):
        plain.u_at(1, 1.0, 1.0, 1.0, 1.0, rho=0.5)
    with pytest.raises(ConfigError, match="grid.n_gamma"):
        optimal.Grid(n_gamma=1)
    assert OptimalDual(horizon=3, rho=0.5).grid == optimal.PENALTY_GRID
    assert OptimalDual(horizon=3).grid == optimal.Grid()
    assert OptimalDual(horizon=3, rho=0.5).config()["rho"] == 0.5
