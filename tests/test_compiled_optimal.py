"""optimal-dual and the prior-gain integrator on the compiled engine (issue 13, item 3).

The law's step is one elementwise definition, :func:`dualopt.optimal.optimal_dual_law` over
:func:`dualopt.optimal.policy_u`, run on ``(R,)`` arrays by the controller and compiled for one run by
:mod:`dualopt.compiled`; the tables are the controller's own (:func:`dualopt.controllers.optimal.solution_for`).
Grids stated: the default :class:`dualopt.optimal.Grid` for rho = 0, and a coarse penalty grid for rho > 0
(``PENALTY``), where only the agreement of the engines is asked.
"""

from __future__ import annotations

import numpy as np
import pytest

from dualopt import optimal
from dualopt.errors import ConfigError
from dualopt.simulate import RunConfig, simulate
from engine_compare import assert_same_runs  # the one comparison of the two engines

pytest.importorskip("numba")

PENALTY = {"n_eta": 9, "n_beta": 7, "n_gamma": 6, "n_v": 9, "golden_iters": 8, "n_quad": 8}


def _config(*, horizon=12, steps=12, rho=0.0, grid=None, sigma=0.7, seed=None, runs=40, **extra):
    cfg = dict(optimal.loop_config(0.5, steps, sigma=sigma, P0=2.0), controller="optimal-dual",
               controller_options={"horizon": horizon, "sigma": sigma, "rho": rho, "grid": grid}, runs=runs,
               seed=list(range(runs)) if seed is None else seed)
    cfg.update(extra)
    return cfg


def _both(cfg):
    """Both engines on one configuration: ``{engine: (result, the plant's drawn gains)}``."""
    out = {}
    for engine in ("numpy", "compiled"):
        plant, est, ctrl, kw = RunConfig.from_dict(dict(cfg, engine=engine)).build()
        res = simulate(plant, est, ctrl, **kw)
        out[engine] = (res, None if getattr(plant, "gains", None) is None else plant.gains.copy())
    return out


def _assert_same(out):
    """The one comparison of the engines (tests/engine_compare.py), the law's info and the drawn gains."""
    (a, ga), (b, gb) = out["numpy"], out["compiled"]
    assert b.meta["engine"] == "compiled" and b.meta["specialisation"] == "_loop_law15_est1_n1_m1"
    assert_same_runs(a, b)  # 1e-12: numpy's SIMD arcsinh (the gamma axis) and libm's may differ in the last bit
    for name in ("steps_to_go", "beta"):
        np.testing.assert_allclose(b.series[name], a.series[name], rtol=1e-12, atol=0, err_msg=name)
    if ga is not None:
        assert np.array_equal(ga, gb)  # the same draws: each run's gain, then its noise


@pytest.mark.parametrize("seed", [None, 5], ids=["per-run seeds", "one shared seed"])
def test_engines_agree_on_the_prior_gain_integrator(seed):
    """The yardstick's loop (ext-optimal-integrator): y, u, theta_hat, steps_to_go and beta, the gains drawn."""
    out = _both(_config(seed=seed))
    _assert_same(out)
    res = out["compiled"][0]
    assert np.array_equal(res.series["steps_to_go"][0], np.arange(12, 0, -1.0))  # T - k + 1
    assert np.all(np.abs(res.series["u"]) > 0)  # the policy acts (not a zero input that would agree trivially)


def test_engines_agree_with_an_input_penalty_and_a_constant_reference():
    """rho > 0 reads the gamma axis of the tables; y* = 1.5 is the y* = 0 problem of y - y*."""
    out = _both(_config(horizon=8, steps=8, rho=0.3, grid=PENALTY, reference="constant:1.5", y_init=[2.0]))
    _assert_same(out)
    assert np.max(np.abs(out["compiled"][0].series["y"] - 1.5)) > 0.1


def test_a_fixed_gain_darma_plant_and_a_run_shorter_than_the_horizon():
    """The plain DARMA integrator (one gain for every run) through the same law, 6 of T = 12 steps."""
    cfg = _config(steps=6)
    del cfg["plant_options"]
    cfg.update(plant={"a": [1.0], "b": [0.8]}, theta0=[1.0, 0.5], P0=2.0 / 0.49)
    out = _both(cfg)
    _assert_same(out)
    assert np.array_equal(out["compiled"][0].series["steps_to_go"][0], np.arange(12, 6, -1.0))


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
@pytest.mark.parametrize("change, field", [
    ({"steps": 13}, "steps"),
    ({"reference": [0.0] * 8 + [1.0] * 30}, "reference"),
    ({"known": None}, "known"),
    ({"theta0": [0.9, 0.5]}, "known"),
])
def test_runs_the_tables_cannot_serve_are_refused_before_the_first_step(engine, change, field, monkeypatch):
    """Longer than T, a changing y*, a1 estimated or not 1: a ConfigError naming the field, no step taken."""
    from dualopt.controllers.optimal import OptimalDual

    def never(self, ctx):
        raise AssertionError("a step was taken")

    monkeypatch.setattr(OptimalDual, "control", never)
    cfg = dict(_config(), engine=engine)
    cfg.update(change)
    plant, est, ctrl, kw = RunConfig.from_dict(cfg).build()
    with pytest.raises(ConfigError, match=field):
        simulate(plant, est, ctrl, **kw)


def test_a_least_squares_estimator_is_required_before_the_first_step():
    from dualopt.controllers.optimal import OptimalDual
    from dualopt.estimators import Projection

    plant = optimal.prior_gain_integrator(noise_std=0.7)
    with pytest.raises(ConfigError, match="estimator"):
        simulate(plant, Projection(), OptimalDual(horizon=4, sigma=0.7), "constant:0", 4, [1.0, 0.5], runs=2, seed=0,
                 engine="compiled")


def test_auto_takes_the_compiled_engine_and_monte_carlo_agrees():
    """engine = 'auto' now runs optimal-dual compiled; monte_carlo on either engine gives the same losses."""
    from dualopt.controllers.optimal import OptimalDual

    a = optimal.monte_carlo(OptimalDual(horizon=10, sigma=0.5), 0.5, 10, 30, seed=3, sigma=0.5, P0=2.0,
                            engine="numpy")
    b = optimal.monte_carlo(OptimalDual(horizon=10, sigma=0.5), 0.5, 10, 30, seed=3, sigma=0.5, P0=2.0,
                            engine="auto")
    assert b.result.meta["engine"] == "compiled"
    assert np.array_equal(a.gains, b.gains)
    assert np.allclose(a.cumulative, b.cumulative, rtol=1e-12, atol=0)


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_an_input_penalty_on_tables_solved_without_it_is_refused(engine):
    from dualopt.controllers.optimal import OptimalDual, solution_for

    ctrl = OptimalDual(horizon=4, sigma=0.7, rho=0.5)
    ctrl.solution = solution_for(4, optimal.Grid(**{k: v for k, v in PENALTY.items() if k != "n_gamma"}))
    plant = optimal.prior_gain_integrator(noise_std=0.7)
    with pytest.raises(ConfigError, match="rho"):
        simulate(plant, optimal.kalman_estimator(1.0, 0.7), ctrl, "constant:0", 4, [1.0, 1.0], runs=2, seed=0,
                 engine=engine)
