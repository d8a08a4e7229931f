"""The closed-loop engine: batch = single runs, divergence events, no silent NaN."""

import numpy as np
from hypothesis import given, strategies as st

from dualopt.controllers.certainty import PolePlacement, WeightedOneStepAhead
from dualopt.estimators import Projection, RecursiveLeastSquares
from dualopt.plants import DARMAPlant
from dualopt.simulate import run_config, simulate


def test_batch_equals_single_runs():
    plant = DARMAPlant([2.0, -1.0], [1.0, 1.0], noise_std=0.0)
    rng = np.random.default_rng(0)
    th0 = rng.uniform(-1, 1, (4, 4)) + np.array([0, 0, 1.5, 0])
    batch = simulate(plant, RecursiveLeastSquares(10.0), WeightedOneStepAhead(0.1), "square-wave", 150, th0, runs=4)
    for r in range(4):
        single = simulate(plant, RecursiveLeastSquares(10.0), WeightedOneStepAhead(0.1), "square-wave", 150,
                          th0[r]).run(0)
        for key in ("y", "u", "theta_hat"):
            np.testing.assert_allclose(batch.run(r)[key], single[key], rtol=1e-12, atol=1e-12)


def test_divergence_stops_run_with_event_and_partial_result():
    # alpha = 0 one-step-ahead on the nonminimum-phase (6.36) blows up
    res = run_config({"plant": "eq6.36", "controller": "one-step-ahead", "steps": 400}).run(0)
    assert res.stopped
    assert res.events[-1].kind in ("diverged", "non-finite")
    assert len(res["y"]) < 400
    assert np.all(np.isfinite(res["y"])) and np.all(np.isfinite(res["u"]))


def test_noise_seed_reproducible():
    cfg = {"plant": "eq3.37", "controller": "str", "alpha": 0.1, "steps": 80, "noise_std": 0.05, "seed": 5}
    a = run_config(cfg).run(0)
    b = run_config(cfg).run(0)
    c = run_config({**cfg, "seed": 6}).run(0)
    np.testing.assert_array_equal(a["y"], b["y"])
    assert not np.array_equal(a["y"], c["y"])


@given(
    n=st.integers(1, 3), m=st.integers(1, 3), seed=st.integers(0, 10_000),
    controller=st.sampled_from(["str", "one-step-ahead", "pole-placement"]),
    estimator=st.sampled_from(["projection", "rls"]),
    alpha=st.floats(0.0, 1.0),
)
def test_random_configs_never_give_nan_without_event(n, m, seed, controller, estimator, alpha):
    rng = np.random.default_rng(seed)
    a = rng.uniform(-1.5, 1.5, n)
    b = rng.uniform(-2, 2, m)
    b[0] = np.sign(b[0] or 1.0) * max(abs(b[0]), 0.1)
    plant = DARMAPlant(a, b, noise_std=float(rng.uniform(0, 0.1)))
    est = Projection() if estimator == "projection" else RecursiveLeastSquares(P0=float(rng.uniform(1, 1000)))
    ctrl = {"str": lambda: WeightedOneStepAhead(alpha), "pole-placement": PolePlacement}.get(
        controller, lambda: __import__("dualopt.controllers.certainty", fromlist=["x"]).OneStepAhead())()
    th0 = rng.uniform(-1, 1, n + m)
    res = simulate(plant, est, ctrl, "square-wave", 120, th0, rng=rng).run(0)
    for key in ("y", "u", "e", "eta", "theta_hat"):
        assert np.all(np.isfinite(res[key])), key
    if res.stopped:
        assert any(e.kind in ("diverged", "non-finite") for e in res.events)


def test_stop_rule_ends_the_run_when_asked():
    """Step viii) of Fig. 3.2: with stop_at_rule the run ends at the first y_p^2 < delta."""
    cfg = {"plant": "eq3.8", "estimator": "rls", "controller": "dual-plant-model", "alpha": 0.1, "steps": 300,
           "reference": "zero", "y_init": [1.0], "controller_options": {"delta": 1e-4}}
    full = run_config(cfg).run(0)
    hits = [e for e in full.events if e.kind == "stop-rule"]
    stopped = run_config({**cfg, "controller_options": {"delta": 1e-4, "stop_at_rule": True}}).run(0)
    assert hits, "the setting should reach the stop rule"
    assert stopped.stopped and len(stopped["y"]) == hits[0].k - 1
    np.testing.assert_array_equal(stopped["y"], full["y"][: hits[0].k - 1])


def test_estimator_events_are_recorded_at_their_step():
    res = run_config({"plant": "eq7.30", "estimator": "error-free", "controller": "one-step-ahead",
                      "steps": 240}).run(0)
    changes = [e for e in res.events if e.kind == "change-detected"]
    assert changes and changes[0].k == 231
