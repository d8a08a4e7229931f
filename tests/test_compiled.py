"""The compiled engine (dualopt.compiled) against the numpy engine, the reference.

Skipped without numba (an optional extra). The kernel is compiled once per
session (module-level dispatcher of :func:`dualopt.compiled.kernel`).
"""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from dualopt.errors import ConfigError
from dualopt.simulate import RunConfig, run_config, simulate

from engine_compare import SERIES, assert_same_data, assert_same_runs, run_both  # the one comparison of the engines

pytestmark = pytest.mark.skipif(importlib.util.find_spec("numba") is None,
                                reason="numba not installed (optional extra dualopt[fast])")

BASE = dict(plant="eq3.37", controller="dual-projection", estimator="projection", alpha=0.1, lam=1.0, steps=300)
PM_OPTS = {"online_test": "prediction-error", "eps": 1e-4, "delta": 1e-4, "y_limit": 20.0, "model_init": "plant"}
PM = dict(BASE, plant="eq3.8", estimator="rls", controller="dual-plant-model", alpha=0.1, lam=None, P0=10000.0,
          theta0=[0.0, 0.0, 0.1, 0.0], y_init=[0.5, 0.5], u_init=[0.0], reference="zero", steps=150,
          controller_options=PM_OPTS)
SINE = {"name": "sine", "period": 20, "amplitude": 1.5}
P33 = {"a": [-1.2, 0.5, -0.1], "b": [1.0, 0.4, 0.2]}  # n = m = 3
PP = dict(BASE, plant="eq6.36", controller="dual-pole-placement", theta0=[1.0, -0.5, 0.1, 0.2], alpha=1.0, lam=10.0,
          steps=200)

CONFIGS = {
    "dual-projection": dict(BASE),
    "noise-per-run-seeds": dict(BASE, runs=4, noise_std=0.05, seed=[1, 2, 3, 4]),
    "noise-shared-seed": dict(BASE, runs=3, noise_std=0.05, seed=11),
    # alpha = 0 < lam: u_l infinite, the half-line bracket (dualopt.solver.solve_core): no event
    "alpha0-half-line": dict(BASE, alpha=0.0, runs=3, noise_std=0.05, seed=[1, 2, 3], steps=60),
    "u_max-active": dict(BASE, controller_options={"u_max": 2.0}, steps=200),
    "schedule-7.31": dict(BASE, plant="eq7.31", steps=400, runs=2, noise_std=0.02, seed=[5, 6]),
    "dual-ls-rls": dict(BASE, controller="dual-ls", estimator="rls", runs=3, noise_std=0.05, seed=[1, 2, 3]),
    "dual-ls-forgetting": dict(BASE, controller="dual-ls", estimator="rls", estimator_options={"forgetting": 0.98},
                               runs=2, noise_std=0.02, seed=[7, 8]),
    "str": dict(BASE, controller="str", lam=None, runs=2, noise_std=0.05, seed=[3, 4]),
    "one-step-ahead-u_max": dict(BASE, controller="one-step-ahead", alpha=None, lam=None,
                                 controller_options={"u_max": 3.0}, runs=2, noise_std=0.05, seed=[3, 4]),
    "modified-projection": dict(BASE, estimator="modified-projection", estimator_options={"a": 0.5, "c": 0.5}),
    "modified-projection-a-c": dict(BASE, estimator="modified-projection", estimator_options={"a": 0.5, "c": 2.0}),
    "divergence": dict(BASE, plant="eq3.8", controller="one-step-ahead", alpha=None, lam=None, runs=3,
                       diverge_limit=1e3, steps=200),
    "lam0-closed-form": dict(BASE, lam=0.0, runs=2, noise_std=0.05, seed=[1, 2]),
    # every branch of dualopt.decision.decide_core, on both engines
    "lam0-u_max": dict(BASE, lam=0.0, controller_options={"u_max": 2.0}, steps=100),
    # solver tolerances and iteration cap other than the defaults: the engine passes the law's own
    "solver-options": dict(BASE, controller_options={"xtol": 1e-5, "rtol": 1e-6, "maxiter": 3}, steps=100),
    "bisect": dict(BASE, controller_options={"method": "bisect"}, runs=2, noise_std=0.05, seed=[1, 2]),
    "newton-dual-ls": dict(BASE, controller="dual-ls", estimator="rls", controller_options={"method": "newton"},
                           runs=2, noise_std=0.05, seed=[1, 2]),
    "policy-global": dict(BASE, controller_options={"policy": "global"}, runs=2, noise_std=0.05, seed=[1, 2]),
    "verify-global-alpha0": dict(BASE, alpha=0.0, controller_options={"verify_global": True}, runs=2,
                                 noise_std=0.05, seed=[1, 2], steps=60),
    "degenerate-zero-reference": dict(BASE, reference="zero", steps=30),
    "b1-guard-sign": dict(BASE, controller_options={"b1_sign": -1.0, "b1_min": 0.5}, steps=50),
    "schedule-4.6": dict(BASE, controller_options={"schedule": "4.6"}, alpha=0.5, lam=2.0, runs=2,
                         noise_std=0.05, seed=[1, 2]),
    "schedule-6.37-dual-ls": dict(BASE, controller="dual-ls", estimator="rls", alpha=1.0, lam=0.5,
                                  controller_options={"schedule": "6.37"}, runs=2, noise_std=0.05, seed=[1, 2]),
    "schedule-6.21": dict(BASE, controller_options={"schedule": "6.21"}, alpha=1.0, lam=0.5, steps=100),
    "cautious": dict(BASE, controller="cautious", estimator="rls", alpha=None, lam=None, runs=2, noise_std=0.05,
                     seed=[1, 2]),
    # b1 known and 0: (5.3) is 0/0 (b1_hat^2 + P_bb = 0) -> u = 0 with a non-finite event, the run goes on
    "cautious-known-b1-zero": dict(BASE, controller="cautious", estimator="rls", alpha=None, lam=None, known=["b1"],
                                   theta0=[0.5, 0.1, 0.0, 0.3], steps=20),
    "padilla": dict(BASE, controller="padilla", estimator="rls", alpha=None, lam=0.8, runs=2, noise_std=0.05,
                    seed=[1, 2], controller_options={"u_max": 5.0}),
    # lam = 0.8 |e(k-1)| of (4.6) above 1 at some steps: the recorded lam is the law's own, clipped to [0, 1]
    "padilla-schedule-4.6-clipped": dict(BASE, controller="padilla", estimator="rls", alpha=None, lam=0.8, runs=2,
                                         noise_std=0.05, seed=[1, 2], steps=100,
                                         controller_options={"schedule": "4.6", "u_max": 5.0}),
    "goodwin-nonconvex": dict(BASE, plant="eq5.19", controller="goodwin", estimator="rls", P0=100.0, alpha=0.1,
                              lam=1.0, runs=2, noise_std=0.05, seed=[1, 2], steps=150),
    "goodwin-u_max": dict(BASE, plant="eq5.19", controller="goodwin", estimator="rls", P0=100.0, alpha=0.1, lam=1.0,
                          controller_options={"u_max": 3.0}, steps=150),
    "dual-taylor": dict(BASE, controller="dual-taylor", runs=2, noise_std=0.05, seed=[1, 2]),
    "dual-taylor-schedule": dict(BASE, controller="dual-taylor", controller_options={"schedule": "4.6"}, lam=5.0,
                                 steps=150),
    "wittenmark": dict(BASE, plant="eq5.19", controller="wittenmark", estimator="rls", P0=100.0, alpha=0.1, lam=0.5,
                       runs=2, noise_std=0.05, seed=[1, 2], steps=200),
    "wittenmark-bad-P": dict(BASE, plant="eq5.19", controller="wittenmark", estimator="rls",
                             estimator_options={"forgetting": 0.5}, P0=100.0, alpha=0.1, lam=0.5, steps=200),
    "dual-gain": dict(BASE, controller="dual-gain", runs=2, noise_std=0.05, seed=[1, 2]),
    "dual-gain-u_max-lam0": dict(BASE, controller="dual-gain", lam=0.0, controller_options={"u_max": 2.0}, steps=100),
    # from a non-zero regressor: (6.14)-(6.19) never meet u^2 + z'z = 0, so these also run as Python (AS_PYTHON)
    "dual-gain-nonzero-start": dict(BASE, controller="dual-gain", runs=2, noise_std=0.05, seed=[1, 2],
                                    y_init=[0.5, 0.5], u_init=[0.3]),
    "dual-gain-u_max-lam0-nonzero-start": dict(BASE, controller="dual-gain", lam=0.0, controller_options={"u_max": 2.0},
                                               y_init=[0.5, 0.5], u_init=[0.3], steps=100),
    # the minmax closed loop amplifies round-off about tenfold every ten steps: the full 300 steps agree because
    # both engines find the crossing roots with the same operations (dualopt.solver.real_roots_core)
    "dual-minmax": dict(BASE, controller="dual-minmax", runs=2, noise_std=0.05, seed=[1, 2]),
    "dual-minmax-u_max": dict(BASE, controller="dual-minmax", controller_options={"u_max": 2.0}),
    "model-reference": dict(BASE, controller="model-reference", alpha=None, lam=None, runs=2, noise_std=0.05,
                            seed=[1, 2]),
    # b1_hat(0) = 0: the law's b1 guard at the first step (b1-near-zero)
    "model-reference-b1-zero": dict(BASE, controller="model-reference", alpha=None, lam=None,
                                    theta0=[0.0, 0.0, 0.0, 0.0], y_init=[0.5, 0.5], u_init=[0.3], steps=60),
    "model-reference-long-H": dict(BASE, controller="model-reference", alpha=None, lam=None,
                                   controller_options={"E": [1.0, -0.5, 0.06], "H": [0.3, 0.2, 0.06]}, steps=100),
    "u_first": dict(BASE, plant="eq7.30", controller="one-step-ahead", alpha=None, lam=None, theta0=[1.0, 0.2],
                    y_init=[0.5], u_first=[0.5, -0.25], steps=50),
    "str-alpha0-guard": dict(BASE, controller="str", alpha=0.0, lam=None, controller_options={"b1_min": 2.0},
                             steps=50),
    # pole placement (ch. 6) on the ch. 6 plant, with the (6.37) weights of section 6.4; theta0 = 0 makes the
    # Sylvester matrix singular (Remark 1: no design, u = 0, theta_hat held)
    "pole-placement": dict(PP, controller="pole-placement", alpha=None, lam=None, runs=2, noise_std=0.05,
                           seed=[1, 2]),
    "pole-placement-singular": dict(PP, controller="pole-placement", alpha=None, lam=None,
                                    theta0=[0.0, 0.0, 0.0, 0.0], y_init=[0.5, 0.2], steps=30),
    "dual-pole-placement": dict(PP, controller_options={"schedule": "6.37"}, runs=2, noise_std=0.05, seed=[1, 2]),
    "dual-pole-placement-singular-u_max": dict(PP, theta0=[0.0, 0.0, 0.0, 0.0], y_init=[0.5, 0.2], steps=30,
                                               controller_options={"u_max": 0.5}),
    "dual-pole-placement-ce": dict(PP, alpha=0.0, lam=0.0, steps=100),
    # plant and model (section 3.2) on the plant of section 3.5: every on-line test, the stop rule (reported, and
    # ending the run), a model started from zeros, a schedule, A3 on a wrong sign
    "dual-plant-model": dict(PM, runs=2, noise_std=0.02, seed=[1, 2]),
    "dual-plant-model-parameter-change": dict(PM, controller_options=dict(PM_OPTS, online_test="parameter-change")),
    "dual-plant-model-a-priori-stop": dict(PM, controller_options=dict(PM_OPTS, online_test="a-priori-error",
                                                                         stop_at_rule=True),
                                           runs=2, y_init=[[0.5, 0.5], [1.0, 1.0]]),
    "dual-plant-model-zero-4.6-b1": dict(PM, alpha=0.5, controller_options=dict(PM_OPTS, model_init="zero",
                                                                                schedule="4.6", b1_sign=-1.0)),
    # the plant-and-model law from rest at a zero reference: y = 0 throughout, so the stop rule is never armed
    # (y_p^2 >= delta never seen) and never hit
    "plant-model-never-armed": dict(PM, y_init=[0.0, 0.0], u_init=[0.0], steps=30),
    # non-convex steps ending at the box (|u| <= u_max): the texts print V at both ends from q2, q1, q0
    "goodwin-nonconvex-box-end": dict(BASE, plant="eq5.19", controller="goodwin", estimator="rls", P0=100.0,
                                      alpha=0.1, lam=1.0, runs=2, noise_std=0.05, seed=[1, 2], steps=150,
                                      controller_options={"u_max": 0.5}),
    "dual-taylor-nonconvex-box-end": dict(BASE, controller="dual-taylor", lam=5.0, steps=100,
                                          controller_options={"u_max": 0.5}),
    # a1_hat = 1e300: free_err overflows, so (3.26)-(3.29) are not finite at k = 1 (u = 0, the law's non-finite
    # event, solver_status 3), and the run stops there (theta_hat overflows)
    "dual-minmax-nonfinite": dict(BASE, controller="dual-minmax", theta0=[1e300, 0.0, 1.0, 0.0], y_init=[10.0, 0.0],
                                  steps=5, diverge_limit=1e300),
    # a1_hat = 1e155: (5.10), (5.7) and (3.25) are not finite at k = 2 (u = the fallback), then theta_hat is not
    "padilla-nonfinite": dict(BASE, controller="padilla", estimator="rls", alpha=None, theta0=[1e155, 0.0, 1.0, 0.0],
                              y_init=[10.0, 0.0], steps=5, diverge_limit=1e300),
    "goodwin-nonfinite": dict(BASE, controller="goodwin", estimator="rls", theta0=[1e155, 0.0, 1.0, 0.0],
                              y_init=[10.0, 0.0], steps=5, diverge_limit=1e300),
    "dual-taylor-nonfinite": dict(BASE, controller="dual-taylor", estimator="rls", theta0=[1e155, 0.0, 1.0, 0.0],
                                  y_init=[10.0, 0.0], steps=5, diverge_limit=1e300),
    # a1_hat y(0) = 1e310 overflows to inf itself, so free_err is infinite at k = 1 and (3.35)'s quintic has no
    # finite root (u = the fallback, the law's non-finite event); a merely huge free_err (a1_hat = 1e155 .. 1e300 at
    # y(0) = 10) gives finite roots whose squares overflow, which Python's float power refuses (OverflowError), so
    # the loop run as Python (the mutation harness) could not run it
    "dual-gain-nonfinite": dict(BASE, controller="dual-gain", theta0=[1e300, 0.0, 1.0, 0.0],
                                y_init=[1e10, 0.0], steps=5, diverge_limit=1e300),
    # the plant-and-model law at a non-zero reference (its y_hat = free_err + y*), and at m = 4 (the model's
    # u_m(k-1), u_m(k-2), u_m(k-3) shifted one by one)
    "plant-model-sine": dict(PM, reference=SINE, steps=100),
    "dual-plant-model-n2-m4": dict(PM, plant={"a": [-1.2, 0.5], "b": [1.0, 0.4, 0.2, 0.1]},
                                   theta0=[0.1, -0.05, 0.1, 0.05, 0.02, 0.01], u_init=[0.3, -0.2, 0.1], steps=100),
    # |u| = diverge_limit (u_max) and |y(1)| = diverge_limit are not divergence: the limit is |x| > limit
    "u-at-diverge-limit": dict(BASE, plant={"a": [-0.5, 0.0], "b": [0.1, 0.05]}, controller="one-step-ahead",
                               alpha=None, lam=None, controller_options={"u_max": 2.0}, diverge_limit=2.0, steps=100),
    "y-at-diverge-limit": dict(BASE, plant={"a": [-1.0, 0.0], "b": [1.0, 0.5]}, y_init=[3.0, 0.0], u_init=[0.0],
                               u_first=[0.0], diverge_limit=3.0, steps=30),
    # a1_hat = 1e100: u grows to -6.7e299 by k = 3, where theta_hat overflows: the run stops with that u recorded
    "str-estimate-overflow": dict(BASE, controller="str", lam=None, estimator="rls", theta0=[1e100, 0.0, 1.0, 0.0],
                                   y_init=[10.0, 0.0], steps=5, diverge_limit=1e300),
    # |y(2)| = 3.22 > diverge_limit: the run stops at the plant, with the u it applied recorded
    "y-past-diverge-limit": dict(BASE, plant={"a": [-1.0, 0.0], "b": [1.0, 0.5]}, y_init=[3.0, 0.0], u_init=[0.0],
                                 u_first=[0.5], diverge_limit=3.0, steps=30),
    "disturbance": dict(BASE, plant_options={"disturbance": 0.25}, runs=2, noise_std=0.05, seed=[1, 2], steps=100),
    # u_max of the laws whose u_max no other configuration makes active
    "cautious-u_max": dict(BASE, controller="cautious", estimator="rls", alpha=None, lam=None, runs=2,
                           noise_std=0.05, seed=[1, 2], controller_options={"u_max": 0.5}),
    "dual-ls-u_max": dict(BASE, controller="dual-ls", estimator="rls", runs=3, noise_std=0.05, seed=[1, 2, 3],
                          controller_options={"u_max": 0.5}),
    "wittenmark-u_max": dict(BASE, plant="eq5.19", controller="wittenmark", estimator="rls", P0=100.0, alpha=0.1,
                             lam=0.5, runs=2, noise_std=0.05, seed=[1, 2], steps=200, controller_options={"u_max": 0.5}),
    "dual-taylor-u_max": dict(BASE, controller="dual-taylor", runs=2, noise_std=0.05, seed=[1, 2],
                              controller_options={"u_max": 0.5}),
    # the decision rows of dual-ls and Wittenmark (their own parameter layouts): an even cost at a zero
    # reference from rest, and an iteration cap of 3
    "dual-ls-degenerate": dict(BASE, controller="dual-ls", estimator="rls", reference="zero", steps=30),
    "wittenmark-degenerate": dict(BASE, plant="eq5.19", controller="wittenmark", estimator="rls", P0=100.0,
                                  alpha=0.1, lam=0.5, reference="zero", steps=30),
    "dual-ls-maxiter": dict(BASE, controller="dual-ls", estimator="rls", runs=3, noise_std=0.05, seed=[1, 2, 3],
                            controller_options={"xtol": 1e-5, "rtol": 1e-6, "maxiter": 3}, steps=100),
    "wittenmark-maxiter": dict(BASE, plant="eq5.19", controller="wittenmark", estimator="rls", P0=100.0, alpha=0.1,
                               lam=0.5, runs=2, noise_std=0.05, seed=[1, 2], steps=100,
                               controller_options={"xtol": 1e-5, "rtol": 1e-6, "maxiter": 3}),
    # dual pole placement's decision rows (its parameter layout, s0 != 0) and its global policy, which takes the
    # global minimiser where the capped iteration stops short (u differs from the bracket policy's by 1e-3)
    "dual-pole-placement-maxiter": dict(PP, controller_options={"xtol": 1e-5, "rtol": 1e-6, "maxiter": 3}, steps=60),
    "dual-pole-placement-maxiter-global": dict(PP, controller_options={"xtol": 1e-5, "rtol": 1e-6, "maxiter": 3,
                                                                       "policy": "global"}, steps=60),
    # verify_global at a coarse xtol, bracket policy: the three laws whose steps can have no bracketed root other than
    # the global minimiser (dual projection and dual pole placement: the learning term is even about 0, so the
    # tracking side holds the global minimiser, its only stationary point; Wittenmark: the same about -Pbc_z/P_bb
    # where N > 0) flag no step although the root is only within xtol of it (the check's distance margin is twice
    # the stopping width); the loop's mutants that drop verify_global / not_global there are listed equivalent
    "dual-projection-coarse-verify": dict(BASE, controller_options={"xtol": 1e-2, "verify_global": True}, steps=30),
    "dual-pole-placement-coarse-verify": dict(PP, controller_options={"xtol": 1e-2, "verify_global": True},
                                              steps=30),
    "wittenmark-coarse-verify": dict(BASE, plant="eq5.19", controller="wittenmark", estimator="rls", P0=100.0,
                                     alpha=0.1, lam=0.5, steps=30,
                                     controller_options={"xtol": 1e-2, "verify_global": True}),
    # (6.37) reads z'z: the plant-and-model law's schedule other than (4.6)
    "dual-plant-model-6.37": dict(PM, alpha=0.5, controller_options=dict(PM_OPTS, schedule="6.37")),
    # E of degree 4 reads y(k-4), the oldest entry of the history (H = max(n, m) + 2 = 4)
    "model-reference-E5": dict(BASE, controller="model-reference", alpha=None, lam=None,
                               controller_options={"E": [1.0, -0.5, 0.06, 0.01, 0.005], "H": [0.3, 0.2, 0.06]},
                               steps=100),
    # the plant-and-model law's model started from a plant regressor with u(-1) != 0 (model_init = plant)
    "dual-plant-model-u_init": dict(PM, u_init=[0.3], theta0=[0.1, -0.05, 0.1, 0.05]),
    # a sine reference (y* other than +-1: a product and a quotient of it differ) and E0 != 1 in (2.16)
    "model-reference-sine-E0": dict(BASE, controller="model-reference", alpha=None, lam=None, reference=SINE,
                                    controller_options={"E": [2.0, -1.0, 0.12], "H": [0.6, 0.4, 0.12]}, steps=100),
    # pole placement's y*(k-1-i) before k = 1 (the references before the run) on a sine: y*(0) = 0, y*(N) = -1.5
    "pole-placement-sine": dict(PP, controller="pole-placement", alpha=None, lam=None, reference=SINE, steps=95),
    # dual pole placement: (6.21) reads u_c of (6.14); an even cost at a zero reference from rest
    "dual-pole-placement-6.21": dict(PP, controller_options={"schedule": "6.21"}, steps=100),
    "dual-pole-placement-degenerate": dict(PP, reference="zero", steps=30),
    "dual-ls-policy-global": dict(BASE, controller="dual-ls", estimator="rls", runs=3, noise_std=0.05,
                                  seed=[1, 2, 3], controller_options={"policy": "global"}),
    "wittenmark-policy-global": dict(BASE, plant="eq5.19", controller="wittenmark", estimator="rls", P0=100.0,
                                     alpha=0.1, lam=0.5, runs=2, noise_std=0.05, seed=[1, 2], steps=200,
                                     controller_options={"policy": "global"}),
    # orders above 2 (regressor entries, histories and the model's regressor beyond the first lags) and the
    # plant-and-model law at n = m = 1: specialisations of their own
    "dual-projection-n3-m3": dict(BASE, plant=P33, theta0=[0.1] * 6, runs=2, noise_std=0.05, seed=[1, 2], steps=100),
    "pole-placement-n3-m3": dict(PP, plant=P33, controller="pole-placement", alpha=None, lam=None,
                                 theta0=[-1.0, 0.4, -0.1, 0.8, 0.3, 0.1], reference=SINE, steps=95),
    "dual-plant-model-n3-m3": dict(PM, plant=P33, theta0=[0.1, -0.05, 0.02, 0.1, 0.05, 0.02], u_init=[0.3, -0.2],
                                   y_init=[0.5, 0.5, 0.2]),
    "dual-plant-model-n1-m1": dict(PM, plant="eq7.30", theta0=[0.5, 0.1], y_init=[0.5], u_init=[0.3]),
    # known-parameter masks (issue 19 item 1): the integrator with a1 = 1 known, and b2 of (3.37) known
    "known-a1-integrator-rls": dict(BASE, plant={"a": [1.0], "b": [0.5]}, controller="cautious", estimator="rls",
                                    alpha=None, lam=None, theta0=[1.0, 0.2], P0=4.0, known=["a1"], runs=2,
                                    noise_std=0.1, seed=[1, 2], steps=100),
    "known-b2-projection": dict(BASE, known=["b2"], theta0=[0.1, 0.1, 0.1, 1.0], runs=2, noise_std=0.05,
                                seed=[1, 2]),
    # M = 1 + z'z of (3.22) counts only the estimated parameters' entries (dualopt.laws.projection_M_core)
    "known-a1-dual-gain": dict(BASE, controller="dual-gain", known=["a1"], theta0=[2.0, 0.1, 0.1, 0.1], runs=2,
                               noise_std=0.05, seed=[1, 2], steps=100),
    "known-a2-dual-ls": dict(BASE, controller="dual-ls", estimator="rls", known=[False, True, False, False],
                             theta0=[0.1, -1.0, 0.1, 0.1], runs=2, noise_std=0.05, seed=[1, 2]),
}


@pytest.mark.parametrize("name", list(CONFIGS))
def test_compiled_equals_numpy(name):
    a, b = run_both(CONFIGS[name])
    # Newton follows d2V/du2, whose numpy and scalar generated targets differ by round-off (a few
    # 1e-12 absolute on random inputs): the roots agree to the stopping rule, not to the last bit.
    assert_same_runs(a, b, tol=1e-9 if "newton" in name else 1e-12)
    if name == "alpha0-half-line":
        assert not b.events and (b.series["solver_status"] == 0).all() and (b.series["bracket_valid"] == 1).all()
    if name == "divergence":
        assert (b.stop_index < 200).any() and any(e.kind in ("diverged", "non-finite") for e in b.events)
    if name in ("u_max-active", "lam0-u_max"):
        assert np.any(np.abs(b.series["u"]) == 2.0) and np.all(np.abs(b.series["u"]) <= 2.0)
    if name == "degenerate-zero-reference":
        assert any(e.kind == "bracket-degenerate" for e in a.events)
    if name == "u_first":
        assert b.series["u"][0, 0] == 0.5 and b.series["u"][0, 1] == -0.25
    if name == "cautious-known-b1-zero":
        assert np.all(b.series["u"] == 0.0) and np.all(b.stop_index == 20)
        assert [(e.k, e.kind) for e in b.events] == [(k, "non-finite") for k in range(1, 21)]
    if name == "u-at-diverge-limit":
        assert np.all(np.abs(b.series["u"]) == 2.0) and np.all(b.stop_index == 100) and not b.events
    if name == "str-estimate-overflow":
        assert b.stop_index[0] == 2 and abs(b.series["u"][0, 2]) > 1e299 and b.events[-1].kind == "non-finite"
    if name == "y-past-diverge-limit":
        assert b.stop_index[0] == 1 and b.series["u"][0, 1] != 0.0 and [e.kind for e in b.events] == ["diverged"]
    if name == "y-at-diverge-limit":
        assert abs(b.series["y"][0, 0]) == 3.0 and b.stop_index[0] == 30
    if name.endswith("-u_max") and name.split("-u_max")[0] in ("cautious", "dual-ls", "wittenmark", "dual-taylor"):
        assert np.abs(b.series["u"]).max() == 0.5
    if name in ("dual-ls-degenerate", "wittenmark-degenerate", "dual-pole-placement-degenerate"):
        assert [e.kind for e in b.events] == ["bracket-degenerate"]
    if name in ("dual-ls-maxiter", "wittenmark-maxiter") or name.startswith("dual-pole-placement-maxiter"):
        assert {e.kind for e in b.events} == {"max-iterations"}
    if name == "padilla-schedule-4.6-clipped":
        assert np.nanmax(b.series["lam"]) == 1.0 and np.nanmin(b.series["lam"]) < 1.0
    if name.startswith("goodwin"):
        assert any(e.kind == "goodwin-nonconvex" for e in b.events)
    if name == "dual-taylor":
        assert any(e.kind == "taylor-negative-F" for e in b.events)
    if name.endswith("-singular") or "singular-" in name:
        assert any(e.kind == "sylvester-singular" for e in b.events)
        assert np.all(b.series["u"] == 0.0) and np.all(b.series["theta_hat"] == 0.0)
    if name.startswith("dual-plant-model"):
        assert any(e.kind == ("b1-near-zero" if name.endswith("-b1") else "stop-rule") for e in b.events)
    if name.endswith("-box-end"):
        assert any("the box end" in e.message and e.kind.endswith("nonconvex") for e in b.events)
    if name.endswith("-nonfinite"):
        assert any(e.kind == "non-finite" and e.message.startswith(b.config["controller"] + ":") for e in b.events)
        assert np.any(b.series["solver_status"] == 3)
    if name.endswith("-coarse-verify"):  # checked, on both engines, and nothing flagged
        assert b.config["controller_options"]["verify_global"] and not any(e.kind == "bracket-not-global"
                                                                          for e in a.events + b.events)
    if name == "plant-model-never-armed":
        assert not b.events and np.all(b.series["y"] == 0.0) and np.all(b.series["stop_rule"] == 0.0)
    if name == "dual-plant-model-a-priori-stop":
        assert np.all(b.stop_index < 150)
    if name == "dual-pole-placement-ce":
        assert np.all(b.series["solver_status"] == 0)
    if name in ("b1-guard-sign", "str-alpha0-guard", "model-reference-b1-zero"):
        assert any(e.kind == "b1-near-zero" for e in a.events)


#: one configuration of each law code, and the error-free estimator, for the loop run as Python
AS_PYTHON = ["str", "one-step-ahead-u_max", "dual-projection", "dual-ls-rls", "cautious", "padilla", "goodwin-u_max",
             "dual-taylor", "wittenmark", "dual-gain-nonzero-start", "dual-minmax", "model-reference", "pole-placement", "dual-pole-placement",
             "dual-plant-model"]


def test_loop_runs_as_python_and_equals_numpy():
    """With ``NUMBA_DISABLE_JIT=1`` numba hands back the Python functions, so the engine's one loop source runs
    as Python, which checks every index that compiled code does not (every law but the plant-and-model one read
    ``law_par[5]`` past its end unseen), and it still equals the numpy engine (the tests above, in a fresh
    process). Python raises on a float division by zero where numba's numpy error model gives inf, so the
    configurations that reach one (dual-gain's from a zero regressor) are not among these; floating-point warnings are ignored, as
    compiled code raises none. The same mode runs the engine's mutants (scripts/mutation_engine.py)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    ids = [f"tests/test_compiled.py::test_compiled_equals_numpy[{n}]" for n in AS_PYTHON]
    ids.append("tests/test_compiled_error_free.py::test_error_free_compiled_equals_numpy[ef-7.30]")
    env = dict(os.environ, NUMBA_DISABLE_JIT="1", DUALOPT_NUMBA_CACHE="0")
    env.pop("PYTEST_XDIST_WORKER", None)
    out = subprocess.run([sys.executable, "-m", "pytest", "-q", "-n", "0", "-p", "no:cacheprovider",
                          "-W", "ignore::RuntimeWarning", *ids], cwd=root, env=env, capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
    assert f"{len(ids)} passed" in out.stdout


def test_per_run_weights_run_compiled():
    """Per-run constant weights (how sweeps batch an alpha/lam grid) on both engines, and equal to single runs."""
    from dualopt.sweep import PerRunWeight

    cfg = dict(BASE, runs=3, noise_std=0.05, seed=[1, 2, 3], steps=100)
    alphas, lams = [0.05, 0.1, 0.2], [0.5, 1.0, 2.0]
    a, b = run_both(dict(cfg, alpha=PerRunWeight(alphas), lam=PerRunWeight(lams)))
    assert b.meta["engine"] == "compiled"
    assert_same_runs(a, b)
    for r in range(3):
        one = run_config(dict(cfg, runs=1, seed=cfg["seed"][r], alpha=alphas[r], lam=lams[r]), engine="compiled")
        np.testing.assert_allclose(b.run(r)["u"], one.run(0)["u"], rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(b.run(r)["alpha"], alphas[r])


@pytest.mark.parametrize("law", ["dual_projection_law", "dual_minmax_law", "goodwin_law", "taylor_law",
                                 "dual_gain_law"])
def test_laws_agree_on_identical_inputs(law):
    """Each law's one definition, run by numpy on a batch and compiled for scalars, on the same random inputs."""
    from dualopt import compiled as C
    from dualopt import laws

    C.scalar_functions()
    rng = np.random.default_rng(3)
    R = 300
    b1, fe = rng.uniform(0.2, 2.0, R) * rng.choice([-1, 1], R), rng.normal(size=R)
    alpha, lam, M = rng.uniform(0.01, 1.0, R), rng.uniform(0.0, 5.0, R), 1.0 + rng.uniform(0, 5, R)
    P = rng.uniform(0.01, 1.0, R), rng.normal(scale=0.1, size=R), rng.uniform(0.0, 1.0, R)
    tail = {"dual_projection_law": (0, 1e-12, 4 * np.finfo(float).eps, 200, False, 0.0, False, False, 1e-9)}
    args = {"dual_projection_law": (b1, fe, alpha, lam, M), "dual_minmax_law": (b1, fe, alpha, lam, M),
            "goodwin_law": (b1, fe, alpha, lam) + P, "taylor_law": (b1, fe, alpha, lam, M),
            "dual_gain_law": (b1, fe, alpha, lam, M)}[law]
    extra = tail.get(law, (True, 1.5))
    with np.errstate(all="ignore"):
        batch = getattr(laws, law)(*args, *extra)
    scalar = C._JITTED[law]
    for r in range(R):
        one = scalar(*[float(a[r]) for a in args], *extra)
        for q, (x, y) in enumerate(zip(batch, one)):
            if np.ndim(y) == 0:
                xr, y = float(np.broadcast_to(x, (R,))[r]), float(y)
                assert (np.isnan(xr) and np.isnan(y)) or abs(xr - y) <= 1e-12 * (1 + abs(xr)), (law, q, r, xr, y)


def test_pole_placement_laws_agree_on_identical_inputs():
    """(6.10) and (6.8) run batched and compiled on the same inputs: no design, s1 = 0 (degenerate), u_max."""
    from dualopt import compiled as C
    from dualopt import laws

    C.scalar_functions()
    rng = np.random.default_rng(5)
    R = 200
    s1, s0 = rng.normal(size=R), rng.normal(size=R)
    s1[:20] = 0.0  # (6.10) has no solution
    has_design = rng.uniform(size=R) > 0.2
    alpha, lam, M = rng.uniform(0.0, 1.0, R), rng.uniform(0.0, 5.0, R), 1.0 + rng.uniform(0, 5, R)
    lam[:30] = 0.0
    alpha[:10] = 0.0
    with np.errstate(all="ignore"):
        u, bad = laws.pole_placement_law(s1, s0, has_design)
        dual = laws.dual_pole_placement_law(s1, s0, alpha, lam, M, 0, 1e-12, 0.0, 200, True, 1.5, False, False, 1e-9)
    assert bad[:20][has_design[:20]].all() and np.all(u[~has_design] == 0)
    for r in range(R):
        ur, br = C._JITTED["pole_placement_law"](float(s1[r]), float(s0[r]), bool(has_design[r]))
        assert ur == u[r] and br == bad[r]
        one = C._JITTED["dual_pole_placement_law"](float(s1[r]), float(s0[r]), float(alpha[r]), float(lam[r]),
                                                   float(M[r]), 0, 1e-12, 0.0, 200, True, 1.5, False, False, 1e-9)
        for q in range(10):
            x, y = float(np.broadcast_to(dual[q], (R,))[r]), float(one[q])
            assert (np.isnan(x) and np.isnan(y)) or x == y or abs(x - y) <= 1e-12 * (1 + abs(x)), (q, r, x, y)


def test_event_data_rebuilds_the_problem():
    from dualopt.problem import StepProblem

    _, b = run_both(CONFIGS["dual-pole-placement-singular-u_max"])
    ev = next(e for e in b.events if e.kind == "bracket-invalid")
    prob = StepProblem.from_dict(ev.data)
    res = prob.solve()
    assert res.status[0] in (1, 4)
    assert abs(res.root[0] - ev.data["u"][0]) <= 1e-9 * (1 + abs(res.root[0]))


def test_batch_equals_single():
    cfg = CONFIGS["noise-per-run-seeds"]
    batch = run_config(cfg, engine="compiled")
    for r, s in enumerate(cfg["seed"]):
        single = run_config(dict(cfg, runs=1, seed=s), engine="compiled").run(0)
        for key in SERIES:
            np.testing.assert_array_equal(batch.run(r)[key], single[key])


def test_stopped_runs_info_tail():
    """The law's info of a run stopped before the others: the same batch arrays on both engines after its stop."""
    a, b = run_both(CONFIGS["dual-plant-model-a-priori-stop"])
    assert list(a.stop_index) == list(b.stop_index) == [33, 6]
    for key in ("alpha", "u_c", "y_m"):
        np.testing.assert_allclose(b.series[key], a.series[key], rtol=1e-9, atol=1e-9, equal_nan=True, err_msg=key)


def test_stopped_runs_constant_alpha_tail():
    """str's alpha series of a run stopped before the others: NaN after its end on both engines."""
    cfg = dict(CONFIGS["str-alpha0-guard"], runs=2, y_init=[[0.0, 0.0], [3.0, 3.0]], diverge_limit=4.0, steps=10)
    a, b = run_both(cfg)
    assert list(a.stop_index) == list(b.stop_index) == [10, 4]
    np.testing.assert_array_equal(b.series["alpha"], a.series["alpha"])


def test_record_subset_and_auto():
    cfg = dict(CONFIGS["noise-per-run-seeds"])
    rc = RunConfig.from_dict(cfg)
    plant, est, ctrl, kw = rc.build()
    kw["engine"] = "auto"
    a = simulate(plant, est, ctrl, **kw, record=("y", "u"))
    b = run_config(cfg, engine="numpy")
    assert set(a.series) == {"y", "u"}
    np.testing.assert_allclose(a.series["y"], b.series["y"], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", ["y", "u", "e", "eta", "theta_hat", "u_c", "lam", "k", "y_ref", "theta_true"])
def test_each_series_recorded_alone(name):
    """Each record flag of the compiled loop records its own series (and only it), equal to the numpy engine:
    the loop's outputs, the law's info (``lam`` the last of the dual laws' info, after those not recorded) and
    the driver's own (k, y_ref, theta_true), with the numpy engine's dtype."""
    cfg = CONFIGS["noise-per-run-seeds"]
    plant, est, ctrl, kw = RunConfig.from_dict(cfg).build()
    alone = simulate(plant, est, ctrl, **dict(kw, engine="compiled"), record=(name,))
    full = run_config(cfg, engine="numpy")
    assert set(alone.series) == {name}
    assert alone.series[name].dtype == full.series[name].dtype
    np.testing.assert_allclose(alone.series[name], full.series[name], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("config, name", [("dual-plant-model", "y_m"), ("dual-plant-model-a-priori-stop", "y")])
def test_plant_model_series_recorded_alone(config, name):
    """The plant-and-model law (its own info branch of the loop, and the step its stop rule ends) records only
    what is asked for."""
    cfg = CONFIGS[config]
    plant, est, ctrl, kw = RunConfig.from_dict(cfg).build()
    alone = simulate(plant, est, ctrl, **dict(kw, engine="compiled"), record=(name,))
    full = run_config(cfg, engine="numpy")
    assert set(alone.series) == {name}
    np.testing.assert_allclose(alone.series[name], full.series[name], rtol=1e-12, atol=1e-12)


def test_unsupported_is_a_config_error_and_auto_falls_back():
    cfg = dict(BASE, controller="dual-horizon", steps=20)  # the multistep law: numpy engine only
    with pytest.raises(ConfigError) as ei:
        run_config(cfg, engine="compiled")
    assert ei.value.field == "engine" and "dual-horizon" in str(ei.value)
    with pytest.raises(ConfigError) as ei:
        run_config(dict(BASE, steps=20, alpha=lambda ctx: 0.1 + 0 * ctx.y_ref), engine="compiled")
    assert "alpha as a callable" in str(ei.value)
    auto = run_config(cfg, engine="auto")
    ref = run_config(cfg)
    np.testing.assert_array_equal(auto.series["y"], ref.series["y"])
    with pytest.raises(ConfigError) as ei:
        run_config(dict(BASE, steps=5), engine="fast")
    assert ei.value.field == "engine"


def test_engine_field_of_runconfig():
    a = run_config(dict(BASE, steps=50, engine="compiled"))
    b = run_config(dict(BASE, steps=50))
    assert a.config["engine"] == "compiled" and b.config["engine"] == "numpy"
    np.testing.assert_allclose(a.series["u"], b.series["u"], rtol=1e-12, atol=1e-12)


def test_jitted_kernels_equal_numpy():
    """The generated kernels compiled by numba give the numpy functions' values (dual laws)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from test_generated import draw_inputs

    import dualopt.compiled as C
    from dualopt._generated import dual_ls, dual_projection

    C.scalar_functions()
    rng = np.random.default_rng(3)
    for mod, name, nargs in ((dual_projection, "dual_projection", 6), (dual_ls, "dual_ls", 8)):
        names = ["u", "b1", "free_err", "alpha", "lam"] + (["M"] if nargs == 6 else ["P_bb", "Pbc_z", "zPccz"])
        x = draw_inputs(rng, names, 50)
        want = mod.dcost(*[x[k] for k in names])
        fn = C._JITTED[f"{name}_dcost"]
        got = np.array([fn(*[float(x[k][i]) for k in names]) for i in range(50)])
        np.testing.assert_allclose(got, want, rtol=1e-14, atol=0)


def test_threads_do_not_change_results(monkeypatch):
    """The batch split over threads gives the same series and events as one thread."""
    import dualopt.compiled as compiled

    cfg = {"plant": "eq3.37", "controller": "dual-taylor", "alpha": 0.1, "lam": 1.0, "steps": 60, "runs": 40,
           "noise_std": 0.05, "seed": list(range(40)), "engine": "compiled"}
    monkeypatch.setattr(compiled, "_MIN_RUNS_PER_THREAD", 8)
    results = []
    for threads in (1, 3):
        monkeypatch.setattr(compiled, "default_threads", lambda t=threads: t)
        results.append(run_config(cfg))
    one, many = results
    assert (one.meta["threads"], many.meta["threads"]) == (1, 3)  # the default thread count, used
    assert one.events, "dual-taylor should give taylor-negative-F events"
    for key in ("y", "u", "theta_hat", "e"):
        np.testing.assert_array_equal(one.series[key], many.series[key])
    assert [(e.k, e.run, e.kind) for e in one.events] == [(e.k, e.run, e.kind) for e in many.events]
    np.testing.assert_array_equal(one.stop_index, many.stop_index)


@pytest.mark.parametrize("policy", ["bracket", "global"])
def test_not_global_row_reads_back_as_the_numpy_engines_event(policy):
    """The loop's not-global row (``verify_global``), written by :func:`dualopt.compiled._decision_rows` and read
    back by ``_decision_events``, is the numpy engine's event for the same step.

    No closed loop reaches such a step: P0 must be positive definite, and then the bracketed root was the global
    minimiser in every run tried. So the row is written here from the step of tests/test_mutation_dual.py whose
    P is indefinite (its bracketed root u = 1.1942 is not the global minimiser -0.122731).
    """
    from dualopt import compiled as C
    from dualopt.controllers import dual as D
    from dualopt.controllers.base import StepContext

    theta = np.array([[-1.0, 0.2, -1.4, 1.0]])
    ctx = StepContext.from_arrays(theta, np.array([[0.3, -1.3, 0.3]]), np.array([-0.7]), 2, 2, k=9,
                                  P=np.diag([0.1, -0.8, 0.7, 0.2])[None])
    c = D.DualLS(alpha=0.1, lam=1.0, verify_global=True, policy=policy)
    want = c.control(ctx).events
    assert [e.kind for e in want] == ["bracket-not-global"]
    prob = c.last_problem
    pr = np.zeros(7)
    for q, name in enumerate(c.args):
        pr[q] = prob.params[name][0]
    ev_k, ev_run, ev_code = np.zeros(4, np.int64), np.zeros(4, np.int64), np.zeros(4, np.int64)
    ev_data = np.zeros((4, 16))
    u = float(c.control(ctx).u[0])
    u_br = float(D.DualLS(alpha=0.1, lam=1.0).control(ctx).u[0])  # the bracketed root (policy "bracket")
    assert (u == u_br) == (policy == "bracket")
    n_ev = C._decision_rows(ev_k, ev_run, ev_code, ev_data, 0, 9, 0, 0, False, True, True, pr, len(c.args), u_br,
                            u)
    assert n_ev == 1 and ev_code[0] == C.EV_NOTGLOBAL and (ev_k[0], ev_run[0]) == (9, 0)
    got = C._decision_events(c, ev_data[:1], ev_code[:1], ev_k[:1], ev_run[:1], np.arange(1))[0]
    assert (got.k, got.run, got.kind, got.message) == (want[0].k, want[0].run, want[0].kind, want[0].message)
    assert got.message.endswith(f"kept the {'global' if policy == 'global' else 'bracketed'} one")
    assert_same_data(want[0].data, got.data, 1e-12)
    assert C._decision_rows(ev_k, ev_run, ev_code, ev_data, 0, 9, 0, 0, False, False, True, pr, len(c.args), u,
                            u) == 0  # verify_global off: no row


def _built(**cfg):
    return RunConfig.from_dict(dict(BASE, steps=5, **cfg)).build()[:3]


class _Custom:
    """A stand-in the compiled engine does not know (a user's own plant, estimator or controller)."""


def test_every_refusal_names_its_part():
    """Each reason of :func:`dualopt.compiled.unsupported`, word for word (they reach the user in a ConfigError)."""
    from types import SimpleNamespace

    from dualopt.compiled import unsupported
    from dualopt.sweep import PerRunWeight

    plant, est, ctrl = _built()
    assert unsupported(plant, est, ctrl, np.random.default_rng(0)) is None
    assert unsupported(_Custom(), est, ctrl) == "plant type _Custom"
    assert unsupported(plant, _Custom(), ctrl) == "estimator '_Custom'"
    assert unsupported(plant, SimpleNamespace(name="my-estimator"), ctrl) == "estimator 'my-estimator'"
    p2, ef, _ = _built(plant="eq7.31", estimator="error-free", controller="one-step-ahead", alpha=None, lam=None)
    _, _, ls = _built(controller="dual-ls", estimator="rls")
    assert unsupported(p2, ef, ls) == "estimator 'error-free' with 'dual-ls' (it needs the least-squares P)"
    _, _, pm = _built(controller="dual-plant-model", lam=None, controller_options={"stop_at_rule": True})
    assert unsupported(p2, ef, pm) == ("estimator 'error-free' with the stop rule ending the run (the numpy engine "
                                       "shapes the input of the step the rule ends)")
    from dualopt.optimal import prior_gain_integrator

    prior = prior_gain_integrator()
    assert unsupported(prior, est, ctrl, np.random.default_rng(0)) is None
    prior.schedule = ((3, [1.0], [2.0]),)
    assert unsupported(prior, est, ctrl, np.random.default_rng(0)) == (
        "plant type PriorGainIntegrator with a parameter schedule (its gain is one per run)")
    assert unsupported(plant, est, SimpleNamespace(name="mine")) == "controller 'mine'"
    assert unsupported(plant, est, _Custom()) == "controller '_Custom'"
    _, _, strc = _built(controller="str", lam=None, alpha=lambda ctx: 0.1 + 0 * ctx.y_ref)
    assert unsupported(plant, est, strc) == "alpha as a callable schedule"
    _, _, strc = _built(controller="str", lam=None)
    strc.b1_sign = 0.5  # validation refuses it already (b1_sign: must be +1, -1 or None); the engine says why too
    assert unsupported(plant, est, strc) == "b1_sign = 0.5"
    for sign in (None, 1, -1, 1.0, -1.0):
        _, _, ok = _built(controller="str", lam=None, controller_options={"b1_sign": sign})
        assert unsupported(plant, est, ok) is None
    _, _, pm = _built(controller="dual-plant-model", lam=None, controller_options={"schedule": "6.21"})
    assert unsupported(plant, est, pm) == "schedule '6.21' for dual-plant-model (it has no certainty-equivalence input u_c)"
    for name in ("alpha", "lam"):
        _, _, dp = _built(**{name: lambda ctx: 0.1 + 0 * ctx.y_ref})
        assert unsupported(plant, est, dp) == f"{name} as a callable schedule (a user function runs on the numpy engine only)"
        _, _, dp = _built(controller_options={"schedule": "4.6"})
        setattr(dp.weights, name, PerRunWeight(np.array([0.1, 0.2])))
        assert unsupported(plant, est, dp) == f"per-run {name} values with schedule '4.6'"
    noisy, est_n, ctrl_n = _built(noise_std=0.1)
    assert unsupported(noisy, est_n, ctrl_n, "seed") == "rng of type str (only numpy Generators)"
    assert unsupported(noisy, est_n, ctrl_n, np.random.default_rng(1)) is None
