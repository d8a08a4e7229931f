"""Chapter 5 experiments: Figs. 5.1 and 5.2 (section 5.5).

Reproduces Fig. 5.1 (outputs) and Fig. 5.2 (parameter estimates): the
designed dual control (5.13) (``dual-ls``) against Goodwin's law (5.7)
(``goodwin``) and Padilla's law (5.10) with lambda = 0.8 (``padilla``), all
with least squares, P(0) = 100 I, on (5.19).
"""

from __future__ import annotations

import numpy as np

from dualopt.experiments.base import (
    RESOLUTION_NOTE,
    RESOLUTION_RANGE,
    Experiment,
    compare,
    first_k_below,
    mean_param_error,
    param_error,
    plot_closed_loop,
    register,
    settle_compare,
    tracking_sse,
    visible_compare,
)

DUAL = "designed dual (5.13)"
GOODWIN = "Goodwin (5.7)"
PADILLA = "Padilla (5.10), lambda=0.8"

PARAMS = {
    "plant": "eq5.19",
    "estimator": "rls",
    "P0": 100.0,
    "theta0": [0.1, 0.1, 0.1, 0.1],
    "padilla_lam": 0.8,
    "dual_alpha": 0.1,
    "dual_lam": 1.0,
    "dual_schedule": "constant",
    "reference": "square-wave",
    "y_rest": 0.0,
    "u_minus1": 0.0,
    "steps": 400,
    "noise_std": 0.0,
    "window_from": 1,
    "estimate_reading": "final error",
    "resolution": 0.01,
}
NOTES = {
    "plant": "stated: (5.19) y(k) = 2.0y(k-1) - y(k-2) + u(k-1) + u(k-2)",
    "estimator": "stated: 'the typical least square estimation algorithm'",
    "P0": "stated: 'P(0) = 100.0 * I'",
    "theta0": "stated: 'The initial conditions of the system parameters are (0.1,0.1,0.1,0.1)'",
    "padilla_lam": "stated: 'Padilla's control law (5.10) for lambda = 0.8'",
    "dual_alpha": "assumed: the weights of (5.13) are not given in chapter 5",
    "dual_lam": "assumed: the weights of (5.13) are not given in chapter 5",
    "dual_schedule": "assumed: whether alpha, lambda of (5.11) are constant or vary with time is not stated in 5.5 "
                     "((5.11) writes them without k; 5.6 (3) credits 'the time varying parameters alpha and lambda')",
    "reference": "assumed: y* is not stated in 5.5",
    "y_rest": "assumed: y(0) = y(-1) are not stated ('the same initial conditions' for every law)",
    "u_minus1": "assumed: u(-1) is not stated",
    "steps": "assumed: the horizon is not stated",
    "noise_std": "stated: (5.19) has no noise term (deterministic)",
    "window_from": "assumed: 'improved performance' in output tracking measured as the SSE from this k on (1 = the "
                   "whole run, 51 = after the first half period)",
    "estimate_reading": "assumed: 'improved performance' of the estimates read as the final |theta_hat - theta|, its "
                        "mean over the horizon, or the convergence speed: the first k after which it stays below a "
                        "fraction of its initial value (as Fig. 3.13 measures 'convergence speed')",
    "resolution": RESOLUTION_NOTE,
}
#: the convergence-speed readings of 'improved performance' of the estimates: reading -> fraction of the initial error
CONVERGENCE_READINGS = {"convergence to 10%": 0.1, "convergence to 5%": 0.05, "convergence to 20%": 0.2}
RANGES = {
    "dual_alpha": ([0.01, 0.1, 1.0], "the alphas of section 3.5 (0.01, 0.1) and a decade above; 5.6 (2) asks for "
                                     "'proper selection'"),
    "dual_lam": ([0.1, 1.0, 10.0], "a decade either side of lambda = 1 of section 3.5"),
    "dual_schedule": (["constant", "4.6"], "constant as in section 3.5, or the thesis's one time-varying choice for "
                                           "a minimum-phase plant, (4.6): alpha = dual_alpha |e(k-1)|, lambda = "
                                           "dual_lam |e(k-1)| (chapter 4's design step 3)"),
    "reference": (["square-wave", "pulse"], "the thesis's two references: (3.40) for the same plant (3.37) = (5.19), "
                                            "and the pulse train of 6.4"),
    "y_rest": ([-1.0, 0.0, 1.0], "at rest at zero, or at the reference amplitude of either sign"),
    "u_minus1": ([-1.0, 0.0, 1.0], "at rest, or an input of the reference amplitude (b1 = 1)"),
    "steps": ([200, 400, 600], "2 to 6 periods of (3.40)"),
    "window_from": ([1, 51], "the whole run or after the first half period"),
    "estimate_reading": (["final error", "mean error", *CONVERGENCE_READINGS],
                         "the end of the graphs, the whole graphs, or how fast they converge (5.1 a) names 'the "
                         "convergence speed of parameter estimation' as what caution slows down), to 5%-20% of the "
                         "initial error as for Fig. 3.13"),
    "resolution": RESOLUTION_RANGE,
}
STYLES = {DUAL: "-", GOODWIN: ":", PADILLA: "-."}


def _build(p):
    base = {"plant": p["plant"], "estimator": p["estimator"], "P0": p["P0"], "theta0": p["theta0"],
            "reference": p["reference"], "y_init": [p["y_rest"], p["y_rest"]], "u_init": [p["u_minus1"]],
            "steps": int(p["steps"]), "noise_std": p["noise_std"]}
    dual = dict(base, controller="dual-ls", alpha=p["dual_alpha"], lam=p["dual_lam"])
    if p["dual_schedule"] != "constant":  # (4.6); the constant weights keep the configuration they always had
        dual["controller_options"] = {"schedule": p["dual_schedule"]}
    return {DUAL: dual,
            GOODWIN: dict(base, controller="goodwin"),
            PADILLA: dict(base, controller="padilla", lam=p["padilla_lam"])}


PHRASE = "We can see that the dual control law provides improved performance"


def _judge_51(p, runs, data):
    k0 = int(p["window_from"])
    d = tracking_sse(runs[DUAL], k0)
    return [compare(f"tracking SSE for k >= {k0}: designed dual < Goodwin", d, "<", tracking_sse(runs[GOODWIN], k0),
                    phrase=PHRASE),
            compare(f"tracking SSE for k >= {k0}: designed dual < Padilla", d, "<", tracking_sse(runs[PADILLA], k0),
                    phrase=PHRASE)]


def _estimate(res, reading):
    return res.metrics["final_param_error"] if reading == "final error" else mean_param_error(res)


def _judge_52(p, runs, data):
    r = p["estimate_reading"]
    e0 = float(np.linalg.norm(np.asarray(p["theta0"]) - runs[DUAL].series["theta_true"][0]))
    if r in CONVERGENCE_READINGS:  # convergence speed: the designed dual settles first (the one settle rule)
        f = CONVERGENCE_READINGS[r]

        def k_conv(res):
            return first_k_below(param_error(res), res.series["k"], f * e0)

        k_d = k_conv(runs[DUAL])
        return [settle_compare(f"first k after which |theta_hat - theta| stays below {f:g} x its initial value: "
                               f"designed dual < {name}", k_d, "<", k_conv(runs[other]),
                               window=f"by k = {int(p['steps'])}", phrase=PHRASE,
                               k_apart=p["resolution"] * int(p["steps"]))
                for name, other in (("Goodwin", GOODWIN), ("Padilla", PADILLA))]
    d = _estimate(runs[DUAL], r)
    floor = p["resolution"] * e0
    return [visible_compare(f"|theta_hat - theta| ({r}): designed dual < Goodwin", d, "<",
                            _estimate(runs[GOODWIN], r), floor, phrase=PHRASE),
            visible_compare(f"|theta_hat - theta| ({r}): designed dual < Padilla", d, "<",
                            _estimate(runs[PADILLA], r), floor, phrase=PHRASE)]


CLAIM = ("The solid line in these two figures represents the dual control by using (5.13), the dotted line is Goodwin's "
         "control law (5.7), the point-dash line is for Padilla's control law (5.10) for λ = 0.8. We can see that "
         "the dual control law provides improved performance.")
REQ = {"controllers": ["dual-ls", "goodwin", "padilla"], "estimators": ["rls"]}
LOC = "the paragraph before Figs. 5.1, 5.2"

register(Experiment(
    id="fig5.1", caption="Fig. 5.1 The comparison of the system outputs with different dual adaptive control "
                         "techniques.",
    section="5.5", location=LOC, claim=CLAIM, params=dict(PARAMS), notes=dict(NOTES), ranges=dict(RANGES),
    build=_build, judge=_judge_51, plot=lambda o, path: plot_closed_loop(o, path, panels=("output", "input")),
    requires=REQ, styles=STYLES, chapter=5),
    "Reproduces Fig. 5.1: outputs of the designed dual control vs Goodwin's and Padilla's dual laws on (5.19).")

register(Experiment(
    id="fig5.2", caption="Fig. 5.2 Comparison of the system parameter estimations between different dual adaptive "
                         "control techniques. The solid line is for the designed dual control, the dotted line "
                         "represents Goodwin's dual control and the dash line is for Padilla's dual control.",
    section="5.5", location=LOC, claim=CLAIM, params=dict(PARAMS), notes=dict(NOTES), ranges=dict(RANGES),
    build=_build, judge=_judge_52, plot=lambda o, path: plot_closed_loop(o, path, panels=("params", "error")),
    requires=REQ, styles=STYLES, chapter=5),
    "Reproduces Fig. 5.2: parameter estimates of the designed dual control vs Goodwin's and Padilla's laws.")
