"""Event rows of the compiled engine that the comparisons of tests/test_compiled.py do not reach.

Each configuration triggers one kind of event on both engines; the runs, the event texts and the event data
must agree (tests/engine_compare.py). They run as Python too (scripts/mutation_engine.py: no float division by
zero of Python floats on their way). Skipped without numba. They reuse the specialisations tests/test_compiled.py
compiles (n = m = 2).
"""

from __future__ import annotations

import numpy as np
import pytest

from dualopt.simulate import run_config

from engine_compare import assert_same_runs, run_both  # the one comparison of the two engines

pytest.importorskip("numba")

#: an unstable plant under u = 0 (cautious with b1 known to be 0: (5.3) is 0/0, u = 0 with an event each step):
#: y grows as 3^k until the least-squares update overflows, theta_hat(k) is not finite and the run stops (run 1,
#: started 1e-50 lower, about a hundred steps later)
ESTIMATE_NONFINITE = dict(plant={"a": [-3.0, 0.1], "b": [1.0, 0.5]}, controller="cautious", estimator="rls",
                          known=["b1"], theta0=[0.5, 0.1, 0.0, 0.3], y_init=[[1.0, 0.0], [1e-50, 0.0]],
                          diverge_limit=1e300, runs=2, steps=500)
#: Wittenmark with b1 known: P_bb = 0, so N of (5.8) is 0 at every step (the learning term dropped)
WITTENMARK_NUMERATOR = dict(plant="eq5.19", controller="wittenmark", estimator="rls", P0=100.0, alpha=0.1, lam=0.5,
                            known=["b1"], theta0=[0.1, 0.1, 1.0, 0.1], steps=20)
#: pole placement with a*_0 = 1e-13: every design has p0 b1_hat + q0 = a*_0 (the constant term of (6.9)), below
#: the threshold of (6.10), so u = 0 with an event at every step
POLE_PLACEMENT_DEGENERATE = dict(plant="eq6.36", controller="pole-placement", estimator="projection",
                                 theta0=[1.0, -0.5, 0.1, 0.2], controller_options={"a_star": [1e-13, 0.2]},
                                 steps=30)

#: the update of k = 1 (h = [0, 0, u(0) = 1, u(-1) = 0], e = -2) takes theta_hat from [-1, 0.5, 1, 0] to
#: b1_hat = b2_hat = 0 exactly: B' = 0, the Sylvester matrix singular from k = 2 on, after the design of k = 1
SYLVESTER_AFTER_A_DESIGN = dict(plant={"a": [-1.0, 0.5], "b": [-1.0, 0.3]}, controller="pole-placement",
                                estimator="projection", theta0=[-1.0, 0.5, 1.0, 0.0], y_init=[0.0, 0.0],
                                u_init=[0.0], u_first=[1.0], steps=6)

#: cautious with b1 known at 1e-200: b1_hat^2 underflows to 0 and P_bb = 0 (known), so (5.3) divides a nonzero
#: numerator by 0 at every step (the event names b1_hat = 1e-200 and P_bb = 0)
CAUTIOUS_UNDERFLOW = dict(plant="eq3.37", controller="cautious", estimator="rls", known=["b1"],
                          theta0=[0.5, 0.1, 1e-200, 0.3], steps=20)


def test_estimate_nonfinite_stops_the_run():
    a, b = run_both(ESTIMATE_NONFINITE)
    assert_same_runs(a, b)
    for r in (0, 1):  # run 1 starts 1e-50 lower and ends later: the first run's stop does not end the second
        rows = [e for e in b.events if e.run == r]
        last = rows[-1]
        assert (last.kind, last.message) == ("non-finite", "theta_hat became non-finite: run stopped")
        assert last.k == b.stop_index[r] + 1 < ESTIMATE_NONFINITE["steps"]
        assert np.all(np.isfinite(last.data["h"])) and np.isfinite(last.data["y"]) and abs(last.data["y"]) > 1e100
        assert len(rows) == last.k + 1  # (5.3)'s event at every step 1..k, then the estimate's
    assert b.stop_index[0] < b.stop_index[1]


@pytest.mark.parametrize("name", ["y", "u", "theta_hat"])
def test_estimate_nonfinite_series_recorded_alone(name):
    """The stop step's outputs are written only for the series recorded (the others have no buffer)."""
    from dualopt.simulate import RunConfig, simulate

    full = run_config(ESTIMATE_NONFINITE, engine="numpy")
    plant, est, ctrl, kw = RunConfig.from_dict(ESTIMATE_NONFINITE).build()
    alone = simulate(plant, est, ctrl, **dict(kw, engine="compiled"), record=(name,))
    assert set(alone.series) == {name}
    np.testing.assert_array_equal(alone.stop_index, full.stop_index)
    np.testing.assert_allclose(alone.series[name], full.series[name], rtol=1e-12, atol=0)


def test_wittenmark_numerator_rows():
    a, b = run_both(WITTENMARK_NUMERATOR)
    assert_same_runs(a, b)
    assert [e.kind for e in b.events] == ["wittenmark-numerator"] * WITTENMARK_NUMERATOR["steps"]
    assert all(e.data == {"N": 0.0} for e in b.events)


def test_wittenmark_numerator_without_learning_term():
    """lam = 0: N = 0 as above, but there is no learning term to drop, so no event."""
    a, b = run_both(dict(WITTENMARK_NUMERATOR, lam=0.0))
    assert_same_runs(a, b)
    assert not b.events and np.all(b.series["N"] == 0.0)


def test_wittenmark_numerator_text():
    a, b = run_both(dict(WITTENMARK_NUMERATOR, steps=2))
    assert [e.message for e in a.events] == [e.message for e in b.events]


def test_pole_placement_degenerate_rows():
    a, b = run_both(POLE_PLACEMENT_DEGENERATE)
    assert_same_runs(a, b)
    assert [e.kind for e in b.events] == ["pole-placement-degenerate"] * POLE_PLACEMENT_DEGENERATE["steps"]
    assert b.events[0].message == "p0 b1_hat + q0 = 1e-13: (6.10) has no solution, u = 0"
    assert np.all(b.series["u"] == 0.0)


def test_sylvester_singular_after_a_design():
    """Remark 1 of ch. 6 with a design kept from an earlier step: the event says the previous P, Q are reused."""
    a, b = run_both(SYLVESTER_AFTER_A_DESIGN)
    assert_same_runs(a, b)
    sylv = [e for e in b.events if e.kind == "sylvester-singular"]
    assert [e.k for e in sylv] == [2, 3, 4, 5, 6]
    assert all("previous P, Q reused" in e.message for e in sylv)
    np.testing.assert_array_equal(b.series["theta_hat"][0, 1:], [[-1.0, 0.5, 0.0, 0.0]] * 5)


def test_cautious_nonfinite_names_b1_hat_and_P_bb():
    a, b = run_both(CAUTIOUS_UNDERFLOW)
    assert_same_runs(a, b)
    assert [e.kind for e in b.events] == ["non-finite"] * 20
    assert b.events[0].data == {"b1_hat": 1e-200, "P_bb": 0.0} and "b1_hat = 1e-200, P_bb = 0" in b.events[0].message


def test_window_singular_row_reads_back_as_the_estimators_event():
    """No closed loop reaches a singular H_{n+m}: the rank test accepts a window only when the smallest singular
    value of its row-normalised rows exceeds rtol. So the row is made here, as the loop writes it (H row by row
    in the first p * p columns), and read back by the driver."""
    from dualopt import compiled as C
    from dualopt import error_free as ef

    p = 4
    H = np.arange(1.0, p * p + 1).reshape(p, p)
    H[3] = H[2]  # singular
    data = np.zeros((1, max(16, p * p)))
    data[0, :p * p] = H.ravel()
    est = ef.ErrorFreeEstimator()
    from dualopt.controllers.certainty import OneStepAhead

    got = C._events(OneStepAhead(), C.LAW_OSA, p, np.array([7]), np.array([2]), np.array([C.EV_EF_SING]), data, 1e8,
                    est)
    want = ef.singular_event(7, 2, H)
    assert [(e.k, e.run, e.kind, e.message, e.data) for e in got] == [(want.k, want.run, want.kind, want.message,
                                                                      want.data)]
    assert got[0].data["H"][3] == got[0].data["H"][2] != got[0].data["H"][1]


@pytest.mark.parametrize("policy", ["bracket", "global"])
def test_not_global_row_of_a_closed_loop(policy):
    """``verify_global`` in a closed loop: dual-ls from an indefinite P(0) (set on the estimator after its checks,
    which refuse one: a positive definite P kept every bracketed root global in every run tried) reaches a step
    (k = 4) whose bracketed root is not the global minimiser, and both engines report it (bracket-not-global),
    under either policy. The run ends there: at k = 5 the generated kernel takes the square root of a negative
    number, which Python refuses (so the mutation harness could not run it) and numba makes NaN."""
    from dualopt.simulate import RunConfig, simulate

    cfg = dict(plant="eq3.37", controller="dual-ls", estimator="rls", alpha=0.1, lam=1.0, steps=4,
               theta0=[-0.75, 1.69, -0.29, 1.57], controller_options={"verify_global": True, "policy": policy})
    runs = []
    for engine in ("numpy", "compiled"):
        plant, est, ctrl, kw = RunConfig.from_dict(cfg).build()
        est.P0 = np.diag([1.45, 1.53, 0.04, -0.62])
        runs.append(simulate(plant, est, ctrl, **dict(kw, engine=engine)))
    a, b = runs
    assert_same_runs(a, b)
    assert ("bracket-not-global", 4) in [(e.kind, e.k) for e in b.events]
