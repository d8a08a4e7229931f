"""Chapter 5 experiments: Figs. 5.1 and 5.2 (section 5.5).

Reproduces Fig. 5.1 (outputs) and Fig. 5.2 (parameter estimates): the
designed dual control (5.13) (``dual-ls``) against Goodwin's law (5.7)
(``goodwin``) and Padilla's law (5.10) with lambda = 0.8 (``padilla``), all
with least squares, P(0) = 100 I, on (5.19).
"""

from __future__ import annotations

from dualopt.experiments.base import (
    Experiment,
    compare,
    mean_param_error,
    plot_closed_loop,
    register,
    tracking_sse,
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
    "reference": "square-wave",
    "y_init": [0.0, 0.0],
    "u_init": [0.0],
    "steps": 400,
    "noise_std": 0.0,
}
NOTES = {
    "plant": "stated: (5.19) y(k) = 2y(k-1) - y(k-2) + u(k-1) + u(k-2)",
    "estimator": "stated: the typical least-squares algorithm",
    "P0": "stated: P(0) = 100 I",
    "theta0": "stated: initial parameters (0.1, 0.1, 0.1, 0.1)",
    "padilla_lam": "stated: lambda = 0.8 for Padilla's law",
    "dual_alpha": "assumed: the weights of (5.13) are not given in chapter 5; alpha = 0.1 of section 3.5",
    "dual_lam": "assumed: lambda = 1 of section 3.5",
    "reference": "assumed: y* not stated in 5.5; the square wave (3.40) of chapter 3 (same plant as (3.37))",
    "y_init": "assumed: y(0) = y(-1) = 0 as in section 3.5",
    "u_init": "assumed: u(-1) = 0",
    "steps": "assumed: horizon 400",
    "noise_std": "assumed: deterministic (no noise mentioned)",
}
STYLES = {DUAL: "-", GOODWIN: ":", PADILLA: "-."}


def _build(p):
    base = {"plant": p["plant"], "estimator": p["estimator"], "P0": p["P0"], "theta0": p["theta0"],
            "reference": p["reference"], "y_init": p["y_init"], "u_init": p["u_init"], "steps": p["steps"],
            "noise_std": p["noise_std"]}
    return {DUAL: dict(base, controller="dual-ls", alpha=p["dual_alpha"], lam=p["dual_lam"]),
            GOODWIN: dict(base, controller="goodwin"),
            PADILLA: dict(base, controller="padilla", lam=p["padilla_lam"])}


def _judge_51(p, runs, data):
    d = tracking_sse(runs[DUAL])
    return [compare("tracking SSE: designed dual < Goodwin", d, "<", tracking_sse(runs[GOODWIN])),
            compare("tracking SSE: designed dual < Padilla", d, "<", tracking_sse(runs[PADILLA]))]


def _judge_52(p, runs, data):
    d = mean_param_error(runs[DUAL])
    out = [compare("mean |theta_hat - theta|: designed dual < Goodwin", d, "<", mean_param_error(runs[GOODWIN])),
           compare("mean |theta_hat - theta|: designed dual < Padilla", d, "<", mean_param_error(runs[PADILLA]))]
    df = runs[DUAL].metrics["final_param_error"]
    out += [compare("final |theta_hat - theta|: designed dual < Goodwin", df, "<",
                    runs[GOODWIN].metrics["final_param_error"]),
            compare("final |theta_hat - theta|: designed dual < Padilla", df, "<",
                    runs[PADILLA].metrics["final_param_error"])]
    return out


CLAIM = ("The solid line (designed dual control (5.13)) against the dotted line (Goodwin (5.7)) and the point-dash "
         "line (Padilla (5.10), lambda = 0.8): 'we can see that the dual control law provides improved "
         "performance' {what}.")
REQ = {"controllers": ["dual-ls", "goodwin", "padilla"], "estimators": ["rls"]}

register(Experiment(
    id="fig5.1", caption="Fig. 5.1 The comparison of the system outputs with different dual adaptive control "
                         "techniques.",
    section="5.5", claim=CLAIM.format(what="in output tracking"), params=dict(PARAMS), notes=dict(NOTES),
    build=_build, judge=_judge_51, plot=lambda o, path: plot_closed_loop(o, path, panels=("output", "input")),
    requires=REQ, styles=STYLES, chapter=5),
    "Reproduces Fig. 5.1: outputs of the designed dual control vs Goodwin's and Padilla's dual laws on (5.19).")

register(Experiment(
    id="fig5.2", caption="Fig. 5.2 Comparison of the system parameter estimations between different dual adaptive "
                         "control techniques. The solid line is for the designed dual control, the dotted line "
                         "represents Goodwin's dual control and the dash line is for Padilla's dual control.",
    section="5.5, 5.6 (1)", claim=CLAIM.format(what="in parameter estimation"), params=dict(PARAMS),
    notes=dict(NOTES), build=_build, judge=_judge_52,
    plot=lambda o, path: plot_closed_loop(o, path, panels=("params", "error")),
    requires=REQ, styles=STYLES, chapter=5),
    "Reproduces Fig. 5.2: parameter estimates of the designed dual control vs Goodwin's and Padilla's laws.")
