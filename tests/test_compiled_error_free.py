"""The error-free estimator of ch. 7 on the compiled engine: the same elementwise cores as the numpy engine.

Both engines run :mod:`dualopt.error_free`'s cores (:func:`~dualopt.error_free.shape_core`,
:func:`~dualopt.error_free.update_core`, :func:`~dualopt.error_free.margin_core`); the two linear-algebra
primitives are LAPACK's full SVD and LU solve on both (numpy's and numba's calls of the same routines), so the
runs agree to the last bit here; the comparison allows 1e-12 (the tolerance of tests/test_compiled.py), not 0,
because the two LAPACK builds are not guaranteed to be the same.
"""

import numpy as np
import pytest


from engine_compare import assert_same_runs, run_both  # the one comparison of the two engines

pytest.importorskip("numba")

F730 = dict(plant="eq7.30", controller="one-step-ahead", estimator="error-free", theta0=[1.0, 0.2], y_init=[0.5],
            u_init=[0.0], u_first=[0.5], reference="square-wave", steps=300)
F731 = dict(plant="eq7.31", controller="one-step-ahead", estimator="error-free", theta0=[0.1, 0.1, 0.1, 0.1],
            reference="square-wave", steps=300)
CONFIGS = {
    # the settings of Figs. 7.2-7.5 (dualopt.experiments.ch7): identification, the change at k = 230
    "ef-7.30": F730,
    "ef-7.31": F731,
    # windows for ever: input shaping in most windows (input-modified events)
    "ef-continuous": dict(F731, estimator_options={"restart": "continuous"}, steps=150),
    # p = 2: the input-modified rows (12 columns) are wider than 2 p + 1 and p * p
    "ef-7.30-continuous": dict(F730, estimator_options={"restart": "continuous"}, steps=150),
    # one try, no escalation: dependent rows are skipped (independence-failed, row-dependent)
    "ef-one-try": dict(F731, estimator_options={"restart": "continuous", "max_tries": 1, "escalate": False},
                       steps=150),
    # noise: every a priori error looks like a change (change-detected at most steps), several runs, a dual law
    "ef-noise-dual-projection": dict(F731, controller="dual-projection", alpha=0.1, lam=1.0, runs=3,
                                     noise_std=0.01, seed=[1, 2, 3], steps=120),
    "ef-str-u_max": dict(F730, controller="str", alpha=0.05, controller_options={"u_max": 1.5}, steps=120),
    # a coarse rank test (rtol = 0.01, not the change tolerance): most windows fail their first tries, and
    # escalating the fraction or not gives different inputs
    "ef-rtol-escalate": dict(F731, estimator_options={"restart": "continuous", "rtol": 0.01, "max_tries": 4},
                             steps=150),
    # the same rank test with restart on change (the default): the first window shapes its input (k = 4), and
    # once identified the input is the law's
    "ef-on-change-rtol": dict(F731, estimator_options={"rtol": 0.01, "max_tries": 4}, steps=150),
    "ef-rtol-no-escalate": dict(F731, estimator_options={"restart": "continuous", "rtol": 0.01, "max_tries": 4,
                                                         "escalate": False}, steps=150),
    # fraction = b1_min = 1: delta_max (7.28) is exactly 1 while |b1_hat| <= 1 and |y*| is 0 or 1, so a window's
    # second try is delta = +-1.0 exactly and passes (k = 11, 19, ...): its input-modified row is written
    "ef-delta-one": dict(F731, estimator_options={"restart": "continuous", "fraction": 1.0, "b1_min": 1.0}, steps=60),
    # the window's solve fails although its rows are independent: a1_hat y(0) = 1e309 makes the first row's a priori
    # error E_1 infinite (7.20), while u(0) = -1.4 y(0) puts y(1) at 0, so the law's u(1) is finite and the second
    # row completes the window at k = 2 (window-singular, with the window's rows); the run stops at k = 3
    "ef-window-singular": dict(F730, theta0=[1e300, 0.2], y_init=[1e9], u_first=[-1.4e9], diverge_limit=1e300,
                               steps=4),
    # a1_hat y(0) = 1e310 overflows: free_err and the law's u are infinite at k = 1, in the first window; a
    # non-finite u is not shaped (the run stops on it before the plant, with no input-modified row)
    "ef-nonfinite-u": dict(F730, theta0=[1e300, 0.2], y_init=[1e10], u_first=None, steps=5, diverge_limit=1e300),
}


@pytest.mark.parametrize("name", list(CONFIGS))
def test_error_free_compiled_equals_numpy(name):
    cfg = CONFIGS[name]
    a, b = run_both(cfg)
    assert b.meta["engine"] == "compiled"
    assert_same_runs(a, b)
    kinds = {e.kind for e in a.events}
    if name in ("ef-7.30", "ef-7.31"):  # identified at once and again after the change of k = 230
        assert "change-detected" in kinds and not kinds - {"change-detected", "input-modified"}
        th = a.series["theta_hat"][0]
        assert np.abs(th[250] - a.series["theta_true"][0][250]).max() < 1e-9
    if name in ("ef-continuous", "ef-7.30-continuous"):
        assert "input-modified" in kinds
    if name == "ef-one-try":
        assert {"independence-failed", "row-dependent"} <= kinds
    if name == "ef-on-change-rtol":
        assert [(e.k, e.kind) for e in a.events] == [(4, "independence-failed"), (4, "input-modified"),
                                                     (4, "row-dependent")]
    if name == "ef-noise-dual-projection":
        assert "change-detected" in kinds
    if name == "ef-delta-one":
        assert (11, "input-modified", 1.0) in [(e.k, e.kind, e.data["delta"]) for e in a.events]
    if name == "ef-window-singular":
        (ev,) = [e for e in b.events if e.kind == "window-singular"]
        assert ev.k == 2 and a.stop_index[0] == 2
        np.testing.assert_array_equal(ev.data["H"], [[1e9, -1.4e9], [0.0, 5.0]])  # the rows h(0), h(1)
    if name == "ef-nonfinite-u":
        assert [(e.k, e.kind) for e in a.events] == [(1, "non-finite")] and a.stop_index[0] == 0


def test_error_free_refusals_are_stated():
    from dualopt.compiled import unsupported
    from dualopt.error_free import ErrorFreeEstimator
    from dualopt.plants import make_plant
    from dualopt.registry import CONTROLLERS, load_all

    load_all()  # (RunConfig.build refuses dual-ls without rls before any engine is chosen)
    assert "least-squares P" in unsupported(make_plant("eq7.31"), ErrorFreeEstimator(), CONTROLLERS["dual-ls"]())
    assert unsupported(make_plant("eq7.31"), ErrorFreeEstimator(), CONTROLLERS["dual-projection"]()) is None


def test_solve_flagged_scalar_form_flags_a_singular_window():
    """The compiled form of :func:`dualopt.error_free.solve_flagged` says ok = False where numpy's does."""
    from dualopt import compiled
    from dualopt.error_free import solve_flagged

    f = compiled.scalar_functions()["solve_flagged"]
    H = np.array([[1.0, 2.0], [2.0, 4.0]])
    B = np.ones((2, 2))
    assert not f(H, B)[1] and not solve_flagged(H[None], B[None])[1][0]
    H[1, 1] = 5.0
    x, ok = f(H, B)
    assert ok and np.array_equal(x, solve_flagged(H[None], B[None])[0][0])


def test_optimal_dual_with_the_error_free_estimator_is_refused():
    """optimal-dual reads the least-squares P, which the error-free estimator has not."""
    from dualopt.compiled import unsupported
    from dualopt.error_free import ErrorFreeEstimator
    from dualopt.estimators import RecursiveLeastSquares
    from dualopt.plants import make_plant
    from dualopt.registry import CONTROLLERS, load_all

    load_all()
    plant = make_plant("eq7.30")
    assert unsupported(plant, RecursiveLeastSquares(), CONTROLLERS["optimal-dual"]()) is None
    assert unsupported(plant, ErrorFreeEstimator(), CONTROLLERS["optimal-dual"]()) == (
        "estimator 'error-free' with 'optimal-dual' (it needs the least-squares P)")
