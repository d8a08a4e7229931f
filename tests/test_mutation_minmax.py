"""The min-max law's cost and its subgradient (3.27)-(3.28), which the law's StepProblem exposes as dV.

The law itself picks its input among crossings and stationary points without
calling the derivative, so nothing else runs it: here it is compared with a
central finite difference of the cost, piece by piece, away from crossings.
"""

from __future__ import annotations

import numpy as np

from dualopt.controllers.dual import minmax_cost, minmax_dcost
from dualopt.simulate import run_config


def test_subgradient_is_the_derivative_of_the_active_piece():
    rng = np.random.default_rng(11)
    n = 400
    u = rng.uniform(-3, 3, n)
    b1, fe = rng.uniform(0.3, 2, n) * rng.choice([-1, 1], n), rng.uniform(-2, 2, n)
    al, la, M = rng.uniform(0.01, 2, n), rng.uniform(0.1, 5, n), 1 + rng.uniform(0, 3, n)
    vc = (b1 * u + fe) ** 2  # V_c, by hand
    v1 = al * u**2 + la / (M + u**2)  # V_1, by hand
    np.testing.assert_allclose(minmax_cost(u, b1, fe, al, la, M), np.maximum(vc, v1), rtol=1e-13)
    h = 1e-6
    fd = (minmax_cost(u + h, b1, fe, al, la, M) - minmax_cost(u - h, b1, fe, al, la, M)) / (2 * h)
    away = np.abs(vc - v1) > 1e-3 * (1 + np.abs(vc))
    assert away.sum() > 300
    np.testing.assert_allclose(minmax_dcost(u, b1, fe, al, la, M)[away], fd[away], rtol=1e-5, atol=1e-6)
    # by hand: the V_c piece where V_c >= V_1, the V_1 piece elsewhere
    want = np.where(vc >= v1, 2 * b1 * (b1 * u + fe), 2 * al * u - 2 * la * u / (M + u**2) ** 2)
    np.testing.assert_allclose(minmax_dcost(u, b1, fe, al, la, M), want, rtol=1e-12, atol=1e-12)


def test_minmax_closed_loop_pinned():
    cfg = dict(plant="eq3.37", controller="dual-minmax", estimator="projection", alpha=0.1, lam=1.0, steps=200,
               reference="square-wave")
    m = run_config(cfg).run(0).metrics
    got = (m["sum_sq_tracking_error"], m["max_abs_u"], m["max_abs_y"], m["final_param_error"])
    # measured with the shared root finder (solver.real_roots_core): a regression pin, not the thesis's numbers.
    # The companion-eigenvalue roots it replaced gave 186.81843..., 0.00058208534...: the two loops agree to
    # 2e-12 over the first 25 steps and 5.5e-10 over 40, then the min-max loop's round-off growth (about x1.7
    # a step) reaches 1e-3 in y by step 75
    np.testing.assert_allclose(got, (186.81805590479726, 17.566458560244282, 6.586660945668102, 0.000582089815761987),
                               rtol=1e-6)
    assert m["events"] == 124 and m["stopped"] is False
