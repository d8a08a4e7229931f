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
    Check,
    Experiment,
    compare,
    max_abs_error,
    param_error,
    param_error_at,
    plot_closed_loop,
    register,
    tracking_sse,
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
    "param_tol": 1e-6,
}
COMMON_NOTES = {
    "reference": "assumed: y* is not stated in chapter 7; the square wave (3.40)",
    "steps": "assumed: horizon 400",
    "change_k": "stated: the parameters change at k = 230 ('k <= 230' / 'k > 230')",
    "noise_std": "stated: noise-free data (chapter 7 assumes it)",
    "tracking_tol": "assumed: 'almost perfect tracking' read as |y(k) - y*(k)| <= 0.1 (10% of the amplitude; the "
                    "input perturbation (7.28) alone allows 5%)",
    "param_tol": "assumed: 'the parameter error approaches zero' read as |theta_hat - theta| <= 1e-6",
}

P730 = dict(COMMON, plant="eq7.30", theta0=[1.0, 0.2], y_init=[0.5], u_init=[0.0], delay=2)
N730 = dict(COMMON_NOTES, plant="stated: (7.30), a = 0.7, b = 0.5 for k <= 230, a = 1.1, b = 0.8 after",
            theta0="stated: theta_hat(0) = [1.0, 0.2] (Fig. 7.1)",
            y_init="stated: h(0) = [0.5, 0.5] gives y(0) = 0.5; assumed: the second entry (u(0) = 0.5) is not "
                   "imposed, u(0) is the controller's first input",
            u_init="assumed: u(-1) = 0 (not used by a first-order plant)",
            delay="stated: 'after two steps' (n + m = 2)")
P731 = dict(COMMON, plant="eq7.31", theta0=[0.1, 0.1, 0.1, 0.1], y_init=[0.0, 0.0], u_init=[0.0], delay=4)
N731 = dict(COMMON_NOTES, plant="stated: (7.31), a1 = 1.9662, a2 = -1.0348, b1 = -b2 = 0.27, 0.8 after k = 230",
            theta0="assumed: theta_hat(0) not stated for (7.31); (0.1, 0.1, 0.1, 0.1) of chapters 3 and 5",
            y_init="assumed: y(0) = y(-1) = 0", u_init="assumed: u(-1) = 0",
            delay="assumed: n + m = 4 steps, by the (n+m)-step result of section 7.2")


def _build(p):
    base = {"plant": p["plant"], "controller": "one-step-ahead", "theta0": p["theta0"], "y_init": p["y_init"],
            "u_init": p["u_init"], "reference": p["reference"], "steps": p["steps"], "noise_std": p["noise_std"]}
    return {EF: dict(base, estimator="error-free"), PR: dict(base, estimator="projection")}


def _windows(p):
    d, kc = int(p["delay"]), int(p["change_k"])
    return (d + 1, kc), (kc + d + 1, int(p["steps"]))


def _judge_outputs(p, runs, data):
    (a0, a1), (b0, b1) = _windows(p)
    ef, pr = runs[EF], runs[PR]
    e1, e2 = max_abs_error(ef, a0, a1), max_abs_error(ef, b0, b1)
    return [
        compare(f"'error-free': almost perfect tracking after {p['delay']} steps, max|y - y*| for "
                f"{a0} <= k <= {a1}", e1, "<=", p["tracking_tol"]),
        compare(f"'error-free': again after the change, {p['delay']}-step delay: max|y - y*| for k >= {b0}",
                e2, "<=", p["tracking_tol"]),
        compare("tracking SSE: 'error-free' < projection", tracking_sse(ef), "<", tracking_sse(pr)),
    ]


def _judge_params(p, runs, data):
    ef, pr = runs[EF], runs[PR]
    kc = int(p["change_k"])
    err = param_error(ef)
    k = ef.series["k"]
    first = k[np.flatnonzero(err <= p["param_tol"])]
    first_before = float(first[first <= kc][0]) if np.any(first <= kc) else float("nan")
    first_after = float(first[first > kc][0]) if np.any(first > kc) else float("nan")
    return [
        compare(f"'error-free' |theta_hat - theta| at k = {kc} <= {p['param_tol']:g}", param_error_at(ef, kc), "<=",
                p["param_tol"], first_k_exact=first_before),
        compare(f"'error-free' final |theta_hat - theta| (after the change) <= {p['param_tol']:g}",
                ef.metrics["final_param_error"], "<=", p["param_tol"], first_k_exact_after_change=first_after),
        compare(f"'error-free' superior to projection: |theta_hat - theta| at k = {kc}", param_error_at(ef, kc), "<",
                param_error_at(pr, kc)),
        compare("'error-free' superior to projection: final |theta_hat - theta|", ef.metrics["final_param_error"],
                "<", pr.metrics["final_param_error"]),
    ]


def _judge_inputs(p, runs, data):
    """u(k-1) against the known-parameter one-step-ahead input u0 = (y*(k) - a y(k-1)) / b (first order)."""
    ef = runs[EF]
    s = ef.series
    y_prev = np.concatenate([[p["y_init"][0]], s["y"][:-1]])
    a, b = s["theta_true"][:, 0], s["theta_true"][:, 1]
    u0 = (s["y_ref"] - a * y_prev) / b
    dev = np.abs(b * (s["u"] - u0)) / np.maximum(np.abs(s["y_ref"]), 1.0)
    (a0, a1), (b0, b1) = _windows(p)
    k = s["k"]
    w = ((k >= a0) & (k <= a1)) | (k >= b0)
    worst = float(np.max(dev[w])) if np.any(w) else float("nan")
    return [
        compare("'error-free' input = the exact one-step-ahead input up to the (7.28) perturbation: "
                "max |b (u - u0)| / max(|y*|, 1) outside the identification windows <= 0.05 (+1e-9)",
                worst, "<=", 0.05 + 1e-9),
        Check("inputs bounded (both estimators)", bool(all(np.isfinite(r.metrics["max_abs_u"]) and
                                                           not r.metrics["stopped"] for r in runs.values())),
              {label: r.metrics["max_abs_u"] for label, r in runs.items()}),
    ]


CLAIM_72 = ("After two steps, the system output with the 'error-free' estimation algorithm achieves an almost "
            "perfect tracking; at k = 230 parameters a and b change, and y(k) still obtains a perfect tracking after "
            "a two-step delay.")
CLAIM_73 = "The 'error-free' algorithm is quite superior to the conventional projection algorithm (parameter estimates)."
CLAIM_74 = ("The result with 'error-free' is very superior to that with the projection algorithm (outputs; the same "
            "result as for the first-order system).")
CLAIM_75 = "So is the parameter estimation: 'error-free' estimates converge, projection's do not (second-order system)."

for _id, _cap, _claim, _p, _n, _judge, _panels, _doc in (
        ("fig7.2a", "Fig. 7.2a The outputs of the self-tuning adaptive control with different parameter estimation "
                    "techniques for a first order system (7.30) (the solid line is for 'error free' technique and "
                    "dash line is for projection algorithm).", CLAIM_72, P730, N730, _judge_outputs, ("output",),
         "Reproduces Fig. 7.2a: outputs of self-tuning control with 'error-free' vs projection estimation, (7.30)."),
        ("fig7.2b", "Fig. 7.2b The inputs of the self-tuning adaptive control with different parameter estimations "
                    "for a first order system (7.30) (the solid line is for 'error free' technique and the dash "
                    "line is for projection algorithm).",
         "The inputs that give the tracking of Fig. 7.2a: after two steps (and two steps after the change at "
         "k = 230) the 'error-free' input is the known-parameter one-step-ahead input up to the perturbation "
         "(7.28), |b1 delta| <= 5% |y*|.", P730, N730, _judge_inputs, ("input",),
         "Reproduces Fig. 7.2b: inputs of self-tuning control with 'error-free' vs projection estimation, (7.30)."),
        ("fig7.3", "Fig. 7.3 The parameter estimation comparison of self-tuning adaptive control with different "
                   "parameter estimation techniques for a first order system (7.30) (solid line represents 'error "
                   "free' technique and dash line represents projection algorithm).", CLAIM_73, P730, N730,
         _judge_params, ("params", "error"),
         "Reproduces Fig. 7.3: parameter estimates, 'error-free' vs projection, (7.30)."),
        ("fig7.4", "Fig. 7.4 The output comparison of self-tuning adaptive control with different parameter "
                   "estimation techniques for 2nd order system (7.31) (solid line is for 'error free' technique and "
                   "dash line represents projection algorithm).", CLAIM_74, P731, N731, _judge_outputs,
         ("output", "input"), "Reproduces Fig. 7.4: outputs, 'error-free' vs projection, (7.31)."),
        ("fig7.5", "Fig. 7.5 The parameter estimation comparison of self-tuning adaptive control with different "
                   "parameter estimation techniques for 2nd order system (7.31) (solid line represents 'error free' "
                   "technique and dash line is for projection algorithm).", CLAIM_75, P731, N731, _judge_params,
         ("params", "error"), "Reproduces Fig. 7.5: parameter estimates, 'error-free' vs projection, (7.31).")):
    register(Experiment(
        id=_id, caption=_cap, section="7.4", claim=_claim, params=dict(_p), notes=dict(_n), build=_build,
        judge=_judge, plot=(lambda o, path, _pn=_panels: plot_closed_loop(o, path, panels=_pn)), requires=REQ,
        styles=STYLES, chapter=7), _doc)
