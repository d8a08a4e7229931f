"""Chapter 7 experiments: self-tuning control with 'error-free' vs projection estimation (Figs. 7.2a-7.5).

Reproduces Fig. 7.2a (outputs), Fig. 7.2b (inputs) and Fig. 7.3 (parameter
estimates) for the first-order plant (7.30), and Fig. 7.4 (outputs) and Fig.
7.5 (parameter estimates) for the second-order plant (7.31). The controller
is the self-tuning law u_c of (7.25) (``one-step-ahead``); the estimators
are ``error-free`` (7.19)-(7.29), which shapes the input by (7.25)-(7.29), and
``projection`` (3.13). Line styles as the captions name them: solid =
'error-free', dash = projection.
"""

from __future__ import annotations

import numpy as np

from dualopt.experiments.base import (
    RESOLUTION_NOTE,
    RESOLUTION_RANGE,
    Check,
    Experiment,
    compare,
    max_abs_error,
    mean_param_error,
    param_error,
    param_error_at,
    plot_closed_loop,
    register,
    tracking_sse,
    visible_compare,
    YES_NO,
)

EF = "self-tuning + 'error-free' (7.21)"
PR = "self-tuning + projection (3.13)"
STYLES = {EF: "-", PR: "--"}
REQ = {"controllers": ["one-step-ahead"], "estimators": ["error-free", "projection"]}

COMMON = {
    "reference": "square-wave",
    "steps": 400,
    "change_k": 230,
    "noise_std": 0.0,
    "tracking_tol": 0.1,
    "resolution": 0.01,
    "param_tol": 1e-6,
}
COMMON_NOTES = {
    "reference": "assumed: y* is not stated in chapter 7",
    "steps": "assumed: the horizon is not stated",
    "change_k": "stated: 'At k=230 parameters a and b change' ('k <= 230' / 'k > 230' in (7.30), (7.31))",
    "noise_std": "stated: (7.30), (7.31) have no noise term",
    "tracking_tol": "assumed: 'almost perfect tracking' read as |y(k) - y*(k)| <= this",
    "resolution": RESOLUTION_NOTE,
    "param_tol": "display: tolerance of the extension checks 'the parameter error is exactly zero'",
}
COMMON_RANGES = {
    "reference": (["square-wave", "pulse"], "the thesis's two references: (3.40) and the pulse train of 6.4"),
    "steps": ([300, 400, 600], "the change at k = 230 inside, 70 to 370 steps after it"),
    "tracking_tol": ([0.05, 0.1, 0.2], "'almost perfect' on a plot of a unit reference: 5%-20% of the amplitude "
                                       "(the perturbation (7.28) alone may move the output by 5%)"),
    "resolution": RESOLUTION_RANGE,
}

H0 = "Fig. 7.1: 'theta_hat(0) = [1.0, 0.2], h(0) = [0.5, 0.5]'"
P730 = dict(COMMON, plant="eq7.30", theta0=[1.0, 0.2], y0=0.5, u0=0.5, delay=2)
N730 = dict(COMMON_NOTES, plant="stated: (7.30), a = 0.7, b = 0.5 for k <= 230, a = 1.1, b = 0.8 after",
            theta0=f"stated: {H0}",
            y0=f"stated: {H0}, h(0) = [y(0), u(0)] for the first-order plant",
            u0=f"stated: {H0}: the first input u(0) = 0.5 is imposed (the law computes u(1) on)",
            delay="stated: 'After two steps' (n + m = 2)")
R730 = dict(COMMON_RANGES)
P731 = dict(COMMON, plant="eq7.31", theta0=[0.1, 0.1, 0.1, 0.1], y_rest=0.0, u_minus1=0.0, delay=4)
N731 = dict(COMMON_NOTES, plant="stated: (7.31), a1 = 1.9662, a2 = -1.0348, b1 = -b2 = 0.27, 0.8 after k = 230",
            theta0="assumed: theta_hat(0) is not stated for (7.31)",
            y_rest="assumed: y(0) = y(-1) are not stated", u_minus1="assumed: u(-1) is not stated",
            delay="assumed: 'the same result as the first set' read as after n + m = 4 steps ('this algorithm "
                  "needs n+m steps') or literally after two steps")
R731 = dict(COMMON_RANGES,
            theta0=([[0.1, 0.1, 0.1, 0.1], [0.0, 0.0, 0.1, 0.0]], "the initial estimates of sections 3.5/5.5 and "
                                                                  "of section 3.2 (the same plant family)"),
            y_rest=([-0.5, 0.0, 0.5], "at rest, or at half the reference amplitude of either sign"),
            u_minus1=([-0.5, 0.0, 0.5], "at rest, or half an input of the reference amplitude"),
            delay=([4, 2], "n + m = 4 steps, or the first set's two steps"))


def _build(p):
    base = {"plant": p["plant"], "controller": "one-step-ahead", "theta0": p["theta0"],
            "reference": p["reference"], "steps": int(p["steps"]), "noise_std": p["noise_std"]}
    if "u0" in p:  # first order: h(0) = [y(0), u(0)] stated
        base.update(y_init=[p["y0"]], u_init=[0.0], u_first=[p["u0"]])
    else:
        base.update(y_init=[p["y_rest"], p["y_rest"]], u_init=[p["u_minus1"]])
    return {EF: dict(base, estimator="error-free"), PR: dict(base, estimator="projection")}


def _windows(p):
    d, kc = int(p["delay"]), int(p["change_k"])
    return (d + 1, kc), (kc + d + 1, int(p["steps"]))


def _judge_outputs(p, runs, data):
    (a0, a1), (b0, b1) = _windows(p)
    ef, pr = runs[EF], runs[PR]
    e1, e2 = max_abs_error(ef, a0, a1), max_abs_error(ef, b0, b1)
    scale = max(tracking_sse(pr), tracking_sse(ef), 1e-300)
    first = [
        compare(f"'error-free': max|y - y*| for {a0} <= k <= {a1}", e1, "<=", p["tracking_tol"],
                phrase=f"After {'two' if p['delay'] == 2 else p['delay']} steps, the system output with the 'error-free' "
                       "estimation algorithm achieves an almost perfect tracking"),
        compare(f"'error-free': max|y - y*| for k >= {b0} (after the change and a {p['delay']}-step delay)", e2, "<=",
                p["tracking_tol"], phrase="still obtains a perfect tracking after two-step delay"),
    ]
    sse = visible_compare("tracking SSE: 'error-free' < projection", tracking_sse(ef), "<", tracking_sse(pr),
                          p["resolution"] * scale, phrase="The result with 'error-free' is very superior to that with "
                                                          "the projection algorithm")
    if p["plant"] == "eq7.30":  # Fig. 7.2a: the quote compares nothing with projection; SSE counts the excluded steps
        sse.extension, sse.phrase = True, ""
        sse.name = "extension: " + sse.name + " (whole run, the excluded first steps included)"
        return first + [sse]
    for c in first:  # Fig. 7.4: 'the same result as the first set' = the tracking of Fig. 7.2a
        c.phrase = "The second set shows the same result as the first set does"
    return [sse] + first


def _judge_params(p, runs, data):
    ef, pr = runs[EF], runs[PR]
    kc = int(p["change_k"])
    e0 = float(np.linalg.norm(np.asarray(p["theta0"]) - ef.series["theta_true"][0]))
    floor = p["resolution"] * e0
    phrase = ("The 'error-free' algorithm is quite superior to the conventional projection algorithm"
              if p["plant"] == "eq7.30" else "So is the parameter estimation, see Fig. 7.5")
    err = param_error(ef)
    k = ef.series["k"]
    exact = k[np.flatnonzero(err <= p["param_tol"])]
    return [
        visible_compare("mean |theta_hat - theta| over the horizon: 'error-free' < projection", mean_param_error(ef),
                        "<", mean_param_error(pr), floor, phrase=phrase),
        visible_compare(f"extension: |theta_hat - theta| at k = {kc}: 'error-free' < projection",
                        param_error_at(ef, kc), "<", param_error_at(pr, kc), floor, extension=True),
        visible_compare("extension: final |theta_hat - theta|: 'error-free' < projection",
                        ef.metrics["final_param_error"], "<", pr.metrics["final_param_error"], floor, extension=True),
        compare(f"extension: 'error-free' |theta_hat - theta| at k = {kc} <= {p['param_tol']:g} (exact)",
                param_error_at(ef, kc), "<=", p["param_tol"], extension=True,
                first_k_exact=float(exact[0]) if exact.size else float("nan")),
    ]


def _judge_inputs(p, runs, data):
    """u(k-1) against the known-parameter one-step-ahead input u0 = (y*(k) - a y(k-1)) / b (first order)."""
    ef = runs[EF]
    s = ef.series
    y_prev = np.concatenate([[p["y0"]], s["y"][:-1]])
    a, b = s["theta_true"][:, 0], s["theta_true"][:, 1]
    u0 = (s["y_ref"] - a * y_prev) / b
    dev = np.abs(b * (s["u"] - u0)) / np.maximum(np.abs(s["y_ref"]), 1.0)
    (a0, a1), (b0, b1) = _windows(p)
    k = s["k"]
    w = ((k >= a0) & (k <= a1)) | (k >= b0)
    worst = float(np.max(dev[w])) if np.any(w) else float("nan")
    return [
        compare("extension: 'error-free' input = the exact one-step-ahead input up to the (7.28) perturbation: "
                "max |b (u - u0)| / max(|y*|, 1) outside the identification windows <= 0.05 (+1e-9)",
                worst, "<=", 0.05 + 1e-9, extension=True),
        Check("extension: inputs bounded (both estimators)", bool(all(np.isfinite(r.metrics["max_abs_u"]) and
                                                                      not r.metrics["stopped"] for r in runs.values())),
              {"max_abs_u": {label: r.metrics["max_abs_u"] for label, r in runs.items()}}, extension=True,
              no_margin=YES_NO),
    ]


CLAIM_72 = ("Fig. 7.2 plots the inputs and outputs of the system (7.30) with different parameter estimation algorithms. "
            "After two steps, the system output with the 'error-free' estimation algorithm achieves an almost perfect "
            "tracking. At k=230 parameters a and b change, y(k) with the 'error free' parameter estimation algorithm "
            "still obtains a perfect tracking after two-step delay.")
CLAIM_73 = ("Fig.7.3 shows the comparison of parameter estimates between these two parameter estimation algorithms. The "
            "'error-free' algorithm is quite superior to the conventional projection algorithm.")
CLAIM_74 = ("The second set shows the same result as the first set does for the system ... The Fig. 7.4 is the "
            "comparison of the outputs with two different parameter estimation techniques. The result with "
            "'error-free' is very superior to that with the projection algorithm.")
CLAIM_75 = ("The result with 'error-free' is very superior to that with the projection algorithm. So is the parameter "
            "estimation, see Fig. 7.5.")

for _id, _cap, _claim, _loc, _p, _n, _r, _judge, _panels, _doc in (
        ("fig7.2a", "Fig. 7.2a The outputs of the self-tuning adaptive control with different parameter estimation "
                    "techniques for a first order system (7.30) (the solid line is for 'error free' technique and "
                    "dash line is for projection algorithm).", CLAIM_72, "after (7.30)", P730, N730, R730,
         _judge_outputs, ("output",),
         "Reproduces Fig. 7.2a: outputs of self-tuning control with 'error-free' vs projection estimation, (7.30)."),
        ("fig7.2b", "Fig. 7.2b The inputs of the self-tuning adaptive control with different parameter estimations "
                    "for a first order system (7.30) (the solid line is for 'error free' technique and the dash "
                    "line is for projection algorithm).", CLAIM_72,
         "after (7.30); the quoted sentences claim nothing about the inputs",
         P730, N730, R730, _judge_inputs, ("input",),
         "Reproduces Fig. 7.2b: inputs of self-tuning control with 'error-free' vs projection estimation, (7.30)."),
        ("fig7.3", "Fig. 7.3 The parameter estimation comparison of self-tuning adaptive control with different "
                   "parameter estimation techniques for a first order system (7.30) (solid line represents 'error "
                   "free' technique and dash line represents projection algorithm).", CLAIM_73,
         "after (7.30)", P730, N730, R730, _judge_params, ("params", "error"),
         "Reproduces Fig. 7.3: parameter estimates, 'error-free' vs projection, (7.30)."),
        ("fig7.4", "Fig. 7.4 The output comparison of self-tuning adaptive control with different parameter "
                   "estimation techniques for 2nd order system (7.31) (solid line is for 'error free' technique and "
                   "dash line represents projection algorithm).", CLAIM_74, "around (7.31)", P731, N731,
         R731, _judge_outputs, ("output", "input"), "Reproduces Fig. 7.4: outputs, 'error-free' vs projection, (7.31)."),
        ("fig7.5", "Fig. 7.5 The parameter estimation comparison of self-tuning adaptive control with different "
                   "parameter estimation techniques for 2nd order system (7.31) (solid line represents 'error free' "
                   "technique and dash line is for projection algorithm).", CLAIM_75, "after (7.31)", P731,
         N731, R731, _judge_params, ("params", "error"),
         "Reproduces Fig. 7.5: parameter estimates, 'error-free' vs projection, (7.31).")):
    register(Experiment(
        id=_id, caption=_cap, section="7.4", location=_loc, claim=_claim, params=dict(_p), notes=dict(_n),
        ranges=dict(_r), build=_build, judge=_judge,
        plot=(lambda o, path, _pn=_panels: plot_closed_loop(o, path, panels=_pn)), requires=REQ,
        styles=STYLES, chapter=7), _doc)
