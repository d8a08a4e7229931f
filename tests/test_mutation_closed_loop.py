"""Closed loops pinned to measured values, exact model following, and engine agreement at the bound.

* Model reference (2.16)-(2.20) with the true parameters as the estimate (the
  estimate then never moves, e = 0): the plant output follows the reference
  model E y(k) = H r(k-1) exactly, y(k) = 0.5 y(k-1) + 0.5 r(k-1) for
  E = 1 - 0.5 q^-1, H = 0.5, at every step.
* Closed-loop metrics of five standard runs, pinned to the values this
  implementation measured when the test was written (rtol 1e-6, 1e-5 for
  the noisy run): these are regression values, not the thesis's numbers;
  a change of any law, estimator, weight or plant moves them.
* The numpy and compiled engines agree with lambda = 0 and a binding u_max
  (the lambda = 0 branch of the compiled engine must clip too).
"""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from dualopt.simulate import run_config


def test_model_reference_follows_the_model_exactly_with_true_parameters():
    cfg = dict(plant="eq3.37", controller="model-reference", estimator="projection", theta0=[2.0, -1.0, 1.0, 1.0],
               steps=60, reference="square-wave:period=10",
               controller_options={"E": [1.0, -0.5], "H": [0.5]})
    res = run_config(cfg).run(0)
    y, r = res.series["y"], res.series["y_ref"]  # y(k), r(k) for k = 1..60
    y_prev = np.r_[0.0, y[:-1]]  # y(0) = 0
    r_prev = np.r_[1.0, r[:-1]]  # r(0) = 1 (square wave)
    np.testing.assert_allclose(y, 0.5 * y_prev + 0.5 * r_prev, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.series["y_model"], y, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(res.series["e"], 0.0)  # true parameters: no prediction error
    assert y[0] == 0.5 and y[1] == 0.75 and y[9] == pytest.approx(1 - 0.5**10)
    assert r[9] == -1.0 and r[8] == 1.0  # r(10) = -1 first acts on y(11)
    assert y[10] == pytest.approx(0.5 * y[9] - 0.5) and y[10] < 0 < y[9]


def test_model_reference_other_model():
    """E = 1 - 0.2 q^-1 - 0.3 q^-2 (stable), H = [0.25, 0.25]: y(k) = 0.2 y(k-1) + 0.3 y(k-2) + 0.25 (r(k-1) + r(k-2))."""
    cfg = dict(plant="eq3.37", controller="model-reference", estimator="projection", theta0=[2.0, -1.0, 1.0, 1.0],
               steps=40, reference="sine:period=12", controller_options={"E": [1.0, -0.2, -0.3], "H": [0.25, 0.25]})
    res = run_config(cfg).run(0)
    y, r = res.series["y"], res.series["y_ref"]
    Y = np.r_[0.0, 0.0, y]  # y(-1), y(0), y(1..)
    Rr = np.r_[np.sin(-2 * np.pi / 12), 0.0, r]  # r(-1) = sin(-pi/6) (the reference before k = 1), r(0) = 0
    want = 0.2 * Y[1:-1] + 0.3 * Y[:-2] + 0.25 * (Rr[1:-1] + Rr[:-2])
    np.testing.assert_allclose(y, want, rtol=0, atol=1e-12)


PINNED = {
    "dual-projection eq3.37": (dict(plant="eq3.37", controller="dual-projection", estimator="projection", alpha=0.1,
                                    lam=1.0, steps=200, reference="square-wave"),
                               (131.71851558690307, 10.084558363309238, 6.14019255459179, 0.0703256484606099), 1e-6),
    "str eq3.37": (dict(plant="eq3.37", controller="str", estimator="projection", alpha=0.1, steps=200,
                        reference="square-wave"),
                   (513.9670811829607, 24.914861297991532, 11.056428933021781, 0.10857434723143776), 1e-6),
    "dual-ls eq5.19": (dict(plant="eq5.19", controller="dual-ls", estimator="rls", alpha=0.1, lam=1.0, steps=200,
                            reference="square-wave"),
                       (28.156177744024546, 8.826411782628815, 3.728650285535362, 0.002568741804584301), 1e-6),
    "dual-pole-placement eq6.36": (dict(plant="eq6.36", controller="dual-pole-placement", estimator="projection",
                                        alpha=0.01, lam=0.1, steps=200, reference="pulse"),
                                   (34.275543411522214, 2.525717098396051, 4.645014418935036, 0.42141496515262317),
                                   1e-6),
    "dual-projection 4.6 noisy": (dict(plant="eq3.37", controller="dual-projection", estimator="projection",
                                       alpha=0.1, lam=1.0, steps=200, reference="square-wave",
                                       controller_options={"schedule": "4.6"}, noise_std=0.05, seed=7),
                                  (18071.478710131334, 36.48366663922827, 72.97058380848776, 0.04988563098247842), 1e-5),
}


@pytest.mark.parametrize("name", sorted(PINNED))
def test_closed_loop_pinned(name):
    cfg, (sse, umax, ymax, perr), rtol = PINNED[name]
    m = run_config(cfg).run(0).metrics
    got = (m["sum_sq_tracking_error"], m["max_abs_u"], m["max_abs_y"], m["final_param_error"])
    np.testing.assert_allclose(got, (sse, umax, ymax, perr), rtol=rtol)
    assert m["stopped"] is False and m["events"] == 0


@pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="numba not installed (optional extra dualopt[fast])")
@pytest.mark.parametrize("lam", [0.0, 1.0])
def test_engines_agree_with_a_binding_u_max(lam):
    cfg = dict(plant="eq3.37", controller="dual-projection", estimator="projection", alpha=0.1, lam=lam, steps=100,
               reference="square-wave", controller_options={"u_max": 2.0})
    a = run_config(cfg, engine="numpy")
    b = run_config(cfg, engine="compiled")
    assert np.max(np.abs(a.series["u"])) == 2.0  # the bound binds
    assert np.max(np.abs(b.series["u"])) <= 2.0
    np.testing.assert_allclose(b.series["u"], a.series["u"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.series["y"], a.series["y"], rtol=0, atol=1e-9)
