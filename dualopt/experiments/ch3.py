"""Chapter 3 experiments: Figs. 3.3-3.5 (section 3.2), 3.7 (section 3.4b), 3.8-3.13 (section 3.5).

Reproduces Fig. 3.3, Fig. 3.4, Fig. 3.5 (with its accumulated-index table),
Fig. 3.7, Fig. 3.8, Fig. 3.9, Fig. 3.10, Fig. 3.11, Fig. 3.12 and Fig. 3.13
of He (1989). The laws are the registered controllers (``dual-plant-model``,
``str``, ``dual-projection``, ``dual-gain``, ``dual-ls``); Fig. 3.7 uses the
generated minmax functions ``dualopt._generated.dual_minmax``.
"""

from __future__ import annotations

import itertools

import numpy as np

from dualopt.experiments.base import (
    RESOLUTION_NOTE,
    RESOLUTION_RANGE,
    Check,
    Experiment,
    compare,
    first_k_below,
    fraction_check,
    max_abs_error,
    mean_param_error,
    param_error,
    plot_closed_loop,
    pyplot,
    register,
    relative_margin,
    settle_compare,
    tracking_sse,
    visible_compare,
    YES_NO,
)

# ------------------------------------------------------------------ section 3.5 common settings
S35_SENTENCE = ("section 3.5: 'All initial conditions are the same for each run, ie. y(0)=0. "
                "theta_hat(0)^T = (0.1, 0.1, 0.1, 0.1)'")
S35_PARAMS = {
    "plant": "eq3.37",
    "estimator": "projection",
    "theta0": [0.1, 0.1, 0.1, 0.1],
    "y0": 0.0,
    "y_minus1": 0.0,
    "u_minus1": 0.0,
    "reference": "square-wave",
    "steps": 400,
    "lam": 1.0,
    "noise_std": 0.0,
    "bounded_reading": "no divergence",
}
S35_NOTES = {
    "plant": "stated: (3.37), 'a1 = 2.0, a2 = -1.0, b1 = 1.0 and b2 = 1.0'",
    "estimator": "stated: projection (3.13), 'The projection estimator [5] is used throughout this section' (3.3); "
                 "V_1 of (3.16)/(3.35) belongs to it",
    "theta0": f"stated: {S35_SENTENCE}",
    "y0": f"stated: {S35_SENTENCE}",
    "y_minus1": "assumed: y(-1) is not stated ('ie. y(0)=0' names y(0) only)",
    "u_minus1": "assumed: u(-1) is not stated",
    "reference": "stated: (3.40) y*(k) = (-1)^n, n = Int(k/50) (y*(0) = +1 by the same formula)",
    "steps": "assumed: the horizon is not in the text (the figures' time axis is not given)",
    "lam": "stated: 'All simulations are made for lambda=1'",
    "noise_std": "stated: (3.37) has no noise term (deterministic)",
    "bounded_reading": "assumed: 'always bounded' of conclusion d) in a finite run: 'no divergence' = the run ends "
                       "without the engine's divergence stop (|u|, |y| <= 1e8); 'not growing' = max|u| over the "
                       "second half of the horizon <= max|u| over the first half",
}
S35_RANGES = {
    "y_minus1": ([-1.0, 0.0, 1.0], "0 = the system at rest as y(0) = 0 suggests; +-1 = a past output of the size "
                                   "of the reference amplitude of (3.40)"),
    "u_minus1": ([-1.0, 0.0, 1.0], "0 = at rest; +-1 = an input that moves (3.37) (b1 = 1) by the reference "
                                   "amplitude"),
    "steps": ([200, 400, 600], "2 to 6 periods of (3.40) (period 100): the figures show several periods"),
    "bounded_reading": (["no divergence", "not growing"], "the two readings of 'always bounded' a finite run "
                                                          "can measure"),
}
BOUNDED = ("Input signals of dual control are always bounded, that is a need of parameter convergence and system "
           "stability.")
D_LOCATION = "conclusion d) after Figs. 3.8-3.13"
LONG_TERM = "From a long term consideration, the dual control system is a better regulator than is the self-tuning control system."


def _s35(p: dict, controller: str, alpha: float, **extra) -> dict:
    cfg = {"plant": p["plant"], "estimator": p["estimator"], "controller": controller, "steps": int(p["steps"]),
           "alpha": alpha, "theta0": p["theta0"], "y_init": [p["y0"], p["y_minus1"]], "u_init": [p["u_minus1"]],
           "reference": p["reference"], "noise_std": p["noise_std"]}
    if controller != "str":
        cfg["lam"] = p["lam"]
    cfg.update(extra)
    return cfg


def bounded_check(res, label: str, reading: str, phrase: str = "Input signals of dual control are always bounded") -> Check:
    """Conclusion d) on one run, under one of the two readings of 'always bounded'."""
    m = res.metrics
    if reading == "no divergence":  # yes/no: the stop is the engine's, not a scale of the claim
        from dualopt.simulate import RunConfig

        limit = float(res.config.get("diverge_limit", RunConfig.diverge_limit))
        return Check(f"{label}: the run ends without a divergence stop (|u|, |y| <= {limit:g})", not m["stopped"],
                     {"max_abs_u": m["max_abs_u"], "stopped": m["stopped"], "divergence_stop": limit}, phrase=phrase,
                     no_margin=YES_NO + " (the distance to the engine's divergence stop is not a scale of the claim; "
                                        "the 'not growing' reading, swept, has a margin)")
    u = np.abs(res.series["u"])
    half = u.size // 2
    return compare(f"{label}: max|u| over the second half of the horizon <= over the first half",
                   float(np.max(u[half:])) if u.size else np.nan, "<=", float(np.max(u[:half])) if half else np.nan,
                   phrase=phrase)


def _tracking_extension(p, d, s, k0_default: int = 51) -> Check:
    """The borrowed comparison of section 3.2, point 3 (about (3.8) and (3.6)): an extension here."""
    return compare(f"extension (section 3.2, point 3, borrowed): dual tracking SSE for k >= {k0_default} < STR's",
                   tracking_sse(d, k0_default), "<", tracking_sse(s, k0_default), extension=True,
                   dual_total=tracking_sse(d), str_total=tracking_sse(s))


def _plot(panels, params_of=None):
    def plot(outcome, path):
        plot_closed_loop(outcome, path, panels=panels, params_of=params_of)

    return plot


def _tracking_experiment(fig: str, caption: str, alpha: float, dual_ctrl: str, dual_name: str, describe: str):
    params = dict(S35_PARAMS, alpha=alpha)
    notes = dict(S35_NOTES, alpha=f"stated: {describe}")
    dual_label = f"dual {dual_name}, alpha={alpha}"
    ce_label = f"STR (3.41), alpha={alpha}"

    def build(p):
        return {dual_label: _s35(p, dual_ctrl, p["alpha"]), ce_label: _s35(p, "str", p["alpha"])}

    def judge(p, runs, data):
        d, s = runs[dual_label], runs[ce_label]
        return [bounded_check(d, "dual", p["bounded_reading"]), _tracking_extension(p, d, s)]

    return Experiment(
        id=fig, caption=caption, section="3.5", claim=BOUNDED, location=D_LOCATION, params=params, notes=notes,
        ranges=dict(S35_RANGES), build=build, judge=judge, plot=_plot(("output", "input")),
        requires={"controllers": [dual_ctrl, "str"], "estimators": ["projection"]},
        styles={dual_label: "-", ce_label: ":"}, chapter=3)


register(_tracking_experiment(
    "fig3.8", "Fig. 3.8 A comparison of the system output between dual control and the weighted one-step-ahead "
              "control with the same energy constraint (eqn. 3.22).",
    0.1, "dual-projection", "(3.22)", "'Fig. 3.8 is for alpha=0.1'"),
    "Reproduces Fig. 3.8: dual control (3.22) vs STR (3.41), alpha = 0.1, on (3.37).")

register(_tracking_experiment(
    "fig3.9", "Fig. 3.9 Comparison of system responses for different control laws with the projection parameter "
              "estimation algorithm.",
    0.01, "dual-projection", "(3.22)", "'Fig. 3.9 is for alpha=0.01'"),
    "Reproduces Fig. 3.9: dual control (3.22) vs STR (3.41), alpha = 0.01, on (3.37).")

register(_tracking_experiment(
    "fig3.12", "Fig. 3.12 The comparison of the modified dual control and weighted one-step-ahead control with "
               "same input energy constraint (eqn. 3.35).",
    0.1, "dual-gain", "(3.35)", "'the solid line is for dual control based on equation (3.35) with alpha=0.1 and "
                                "lambda=1'"),
    "Reproduces Fig. 3.12: modified (correction-gain) dual control (3.35) vs STR (3.41), alpha = 0.1.")


# ------------------------------------------------------------------ Fig. 3.10
F310_DUAL, F310_STR = "dual (3.16), alpha=0.1", "STR (3.41), alpha=0.1"


def _build_310(p):
    return {F310_DUAL: _s35(p, "dual-projection", p["alpha"]), F310_STR: _s35(p, "str", p["alpha"])}


def _estimate_measure(res, reading: str) -> float:
    return res.metrics["final_param_error"] if reading == "final error" else mean_param_error(res)


def _initial_error(p, res) -> float:
    return float(np.linalg.norm(np.asarray(p["theta0"]) - res.series["theta_true"][0]))


def _judge_310(p, runs, data):
    d, s = runs[F310_DUAL], runs[F310_STR]
    other = "mean error" if p["better_reading"] == "final error" else "final error"
    floor = p["resolution"] * _initial_error(p, d)
    return [
        visible_compare(f"|theta_hat - theta| ({p['better_reading']}): dual < STR",
                        _estimate_measure(d, p["better_reading"]), "<", _estimate_measure(s, p["better_reading"]),
                        floor, phrase="dual control can obtain better results than certainty equivalence control"),
        visible_compare(f"extension: |theta_hat - theta| ({other}): dual < STR", _estimate_measure(d, other), "<",
                        _estimate_measure(s, other), floor, extension=True),
    ]


READ_BETTER = ("'better results' of parameter estimates read as the final |theta_hat - theta| (the end of the "
               "graphs) or its mean over the horizon (the whole graphs)")
register(Experiment(
    id="fig3.10", caption="Fig. 3.10 Comparison of the estimated parameter for different adaptive control laws.",
    section="3.5", location="conclusion a) after Figs. 3.8-3.13",
    claim="From the graphs of the estimated parameters, Fig. 3.10, dual control can obtain better results than "
          "certainty equivalence control by selecting suitable values of α and λ.",
    params=dict(S35_PARAMS, alpha=0.1, better_reading="final error", resolution=0.01),
    notes=dict(S35_NOTES, alpha="stated: 'the dual control based on (3.16) with alpha=0.1 and lambda=1'",
               better_reading=f"assumed: {READ_BETTER}", resolution=RESOLUTION_NOTE),
    ranges=dict(S35_RANGES, better_reading=(["final error", "mean error"], READ_BETTER),
                resolution=RESOLUTION_RANGE),
    build=_build_310, judge=_judge_310, plot=_plot(("params", "error")),
    requires={"controllers": ["dual-projection", "str"], "estimators": ["projection"]},
    styles={F310_DUAL: "-", F310_STR: ":"}, chapter=3),
    "Reproduces Fig. 3.10: parameter estimates of dual control (3.16) vs STR (3.41).")


# ------------------------------------------------------------------ Fig. 3.11
def _build_311(p):
    return {f"dual (3.16), alpha={a:g}": _s35(p, "dual-projection", a) for a in p["alphas"]}


def _spread(values: dict) -> float:
    v = np.array(list(values.values()), float)
    return float(v.max() / v.min() - 1.0) if v.size and v.min() > 0 else float("inf")


def _tradeoff_margin(errs: dict, trans: dict) -> float:
    """Signed margin of "the alpha best for the estimates is not the one best for the transient".

    Holds: the smaller of the two relative gaps between the two winners (the
    transient winner's lead on the estimates' winner, and the estimates'
    winner's lead on the transient winner), i.e. how far one number must move
    for one alpha to win both. Fails (one alpha wins both): minus the smaller
    of its two relative leads over the runner-up.
    """
    best_est, best_tr = min(errs, key=lambda lab: errs[lab]), min(trans, key=lambda lab: trans[lab])

    def gap(values, winner, other):
        return relative_margin(values[winner], "<", values[other])

    if best_est != best_tr:
        return min(gap(errs, best_est, best_tr), gap(trans, best_tr, best_est))
    if len(errs) < 2:
        return float("nan")
    rest = [k for k in errs if k != best_est]
    return -min(gap(errs, best_est, min(rest, key=lambda lab: errs[lab])),
                gap(trans, best_tr, min(rest, key=lambda lab: trans[lab])))


def _judge_311(p, runs, data):
    t = int(p["transient_end"])
    trans = {label: max_abs_error(r, 1, t) for label, r in runs.items()}
    errs = {label: mean_param_error(r) for label, r in runs.items()}
    best_est, best_tr = min(errs, key=errs.get), min(trans, key=trans.get)
    checks = [compare(f"max|y - y*| for k <= {t} changes with alpha: relative spread max/min - 1 > "
                      f"{p['change_threshold']:g}", _spread(trans), ">", p["change_threshold"],
                      phrase="Transient response changes as α does", max_abs_error_transient=trans)]
    if p["either_reading"] == "trade-off":
        checks.append(Check("the alpha with the best parameter estimates is not the one with the best transient "
                            "(either one or the other is improved)", best_est != best_tr,
                            {"best_for_estimates": best_est, "best_for_transient": best_tr, "mean_param_error": errs},
                            phrase="may improve either parameter estimation or transient response",
                            margin=_tradeoff_margin(errs, trans)))
    else:
        checks.append(compare(f"mean |theta_hat - theta| changes with alpha: relative spread > "
                              f"{p['change_threshold']:g}", _spread(errs), ">", p["change_threshold"],
                              phrase="may improve either parameter estimation or transient response",
                              mean_param_error=errs))
    return checks


READ_EITHER = ("'may improve either parameter estimation or transient response' read as a trade-off (the alpha "
               "best for the estimates is not the one best for the transient) or as 'parameter estimation changes "
               "with alpha as well'")
register(Experiment(
    id="fig3.11", caption="Fig. 3.11 A comparison of the estimated parameters for the system (3.37) and the dual "
                          "control law based on (3.16) with different alpha's.",
    section="3.5", location="conclusion b) after Figs. 3.8-3.13",
    claim="Transient response changes as α does. The suitable value of the weighting scalars α and "
          "λ may improve either parameter estimation or transient response.",
    params=dict(S35_PARAMS, alphas=[0.1, 0.01, 0.001], transient_end=50, change_threshold=0.1,
                either_reading="trade-off"),
    notes=dict(S35_NOTES, alphas="stated: 'dual control based on (3.16) with alpha=0.1, 0.01 and 0.001'",
               transient_end="assumed: the transient is k <= 50 (the first half period of (3.40))",
               change_threshold="assumed: 'changes' read as a relative spread of more than this between the alphas",
               either_reading=f"assumed: {READ_EITHER}"),
    ranges=dict(S35_RANGES, transient_end=([25, 50, 100], "half to two half periods of (3.40): where the first "
                                                         "step response settles"),
                change_threshold=([0.05, 0.1, 0.25], "a change a reader sees on a plot: 5% to 25%"),
                either_reading=(["trade-off", "changes"], READ_EITHER)),
    build=_build_311, judge=_judge_311, plot=_plot(("params", "error", "output")),
    requires={"controllers": ["dual-projection"], "estimators": ["projection"]},
    styles={"dual (3.16), alpha=0.1": "-", "dual (3.16), alpha=0.01": "--", "dual (3.16), alpha=0.001": ":"},
    chapter=3),
    "Reproduces Fig. 3.11: parameter estimates of dual control (3.16) for alpha = 0.1, 0.01, 0.001.")


# ------------------------------------------------------------------ Fig. 3.13
LS_LABEL = "dual LS (3.32), alpha=0.1, P(0)=10 I"
PROJ_LABEL = F310_DUAL  # the projection run of Fig. 3.10, for conclusion c)'s comparison


def _build_313(p):
    return {LS_LABEL: _s35(p, "dual-ls", p["alpha"], estimator="rls", P0=p["P0"]),
            PROJ_LABEL: _s35(p, "dual-projection", p["alpha"])}


def _judge_313(p, runs, data):
    ls, pr = runs[LS_LABEL], runs[PROJ_LABEL]
    e0 = float(np.linalg.norm(np.asarray(p["theta0"]) - ls.series["theta_true"][0]))
    level = p["convergence_fraction"] * e0
    k_ls = first_k_below(param_error(ls), ls.series["k"], level)
    k_pr = first_k_below(param_error(pr), pr.series["k"], level)
    return [
        visible_compare("final |theta_hat - theta|: least squares < projection", ls.metrics["final_param_error"], "<",
                        pr.metrics["final_param_error"], p["resolution"] * e0, phrase="From parameter accuracy ... point of view the least-square "
                                                       "algorithm works better than the projection algorithm"),
        settle_compare(f"first k after which |theta_hat - theta| stays below {p['convergence_fraction']:g} x its "
                       "initial value: least squares <= projection", k_ls, "<=", k_pr,
                       window=f"by the end of the run (k = {int(p['steps'])})",
                       k_apart=p["resolution"] * int(p["steps"]),
                       phrase="From ... convergence speed point of view the least-square algorithm works better than the "
                       "projection algorithm"),
        bounded_check(ls, "dual LS", p["bounded_reading"]),
    ]


register(Experiment(
    id="fig3.13", caption="Fig. 3.13 System output of dual control with least-squares estimation algorithm based "
                          "on equation (3.32).",
    section="3.5", location="conclusions c) and d) after Figs. 3.8-3.13; c) points to Fig. 3.11, but Fig. 3.13 is "
                            "the only figure with least squares",
    claim="From parameter accuracy and convergence speed point of view the least-square algorithm works better than "
          "the projection algorithm (see Fig.3.11). ... Input signals of dual control are always bounded",
    params=dict(S35_PARAMS, alpha=0.1, P0=10.0, convergence_fraction=0.1, resolution=0.01),
    notes=dict(S35_NOTES, alpha="stated: 'based on equation (3.32) with alpha=0.1, lambda=1'",
               P0="stated: 'P(0) is a diagonal matrix with all entries 10'",
               convergence_fraction="assumed: 'convergence speed' measured as the first k after which "
                                    "|theta_hat - theta| stays below this fraction of its initial value",
               resolution=RESOLUTION_NOTE),
    ranges=dict(S35_RANGES, convergence_fraction=([0.05, 0.1, 0.2], "an error reduction a plot shows as "
                                                                    "'converged': to 5%-20% of the initial error"),
                resolution=RESOLUTION_RANGE),
    build=_build_313, judge=_judge_313, plot=_plot(("output", "input", "error")),
    requires={"controllers": ["dual-ls", "dual-projection"], "estimators": ["rls", "projection"]},
    styles={LS_LABEL: "-", PROJ_LABEL: "--"}, chapter=3),
    "Reproduces Fig. 3.13: dual control with least squares (3.32), P(0) = 10 I, on (3.37).")


# ------------------------------------------------------------------ section 3.2: Figs. 3.3, 3.4, 3.5
S32_PARAMS = {
    "plant": "eq3.8",
    "estimator": "rls",
    "theta0": [0.0, 0.0, 0.1, 0.0],
    "P0": 10000.0,
    "alpha": 0.1,
    "eps": 1e-7,
    "delta": 1e-7,
    "y_limit": 20.0,
    "reference": "zero",
    "y0": 1.0,
    "y_minus1": "0",
    "u_minus1": 0.0,
    "model_init": "plant",
    "steps": 300,
    "stop_rule": "delta",
}
S32_NOTES = {
    "plant": "stated: (3.8), 'used by Johnson and his co-workers [24] for aircraft wing/store flutter control'",
    "estimator": "stated: 'The least-squares parameter estimation is used for both controllers'",
    "theta0": "stated: 'with the same initial conditions: theta_hat^T(0)=[0.0, 0.0, 0.1, 0.0]'",
    "P0": "stated: 'P(0)=diag(10,000)'",
    "alpha": "stated: 'alpha=0.1 for this computer simulation'",
    "eps": "stated: 'epsilon was 10^-7 and delta was 10^-7 in these computer runs'",
    "delta": "stated: 'epsilon was 10^-7 and delta was 10^-7 in these computer runs'",
    "y_limit": "stated: step iv) 'or y_p(k)^2 > 20, then set lambda=1'",
    "reference": "stated: regulation, V_c = y_p^2 + y_m^2 of (3.4), i.e. y* = 0",
    "y0": "assumed: y(0) is not stated (with a zero initial state and y* = 0 nothing moves)",
    "y_minus1": "assumed: y(-1) is not stated: '0' or 'y0' (at rest at y(0))",
    "u_minus1": "assumed: u(-1) is not stated",
    "model_init": "assumed: the model (3.3)'s initial state is not stated: 'plant' = the plant's initial regressor, "
                  "'zero' = zeros",
    "steps": "assumed: at most this many steps (the stop rule of step viii normally ends the run earlier)",
    "stop_rule": "assumed: 'delta' = up to the first k with y_p(k)^2 < delta (step viii, armed after y_p^2 >= delta "
                 "was seen), the same rule for the STR; 'horizon' = every step",
}
S32_RANGES = {
    "y0": ([0.5, 1.0, 2.0, 5.0], "a flutter output of the size the text's limit y_p^2 > 20 (|y| > 4.5, step iv) "
                                 "is built for, from well inside it to beyond it"),
    "y_minus1": (["0", "y0"], "the two natural pasts: zero, or at rest at y(0)"),
    "u_minus1": ([-1.0, 0.0, 1.0], "0 = at rest; +-1 = an input of the size of y(0)"),
    "model_init": (["plant", "zero"], "the model starts from the plant's known past, or from zero"),
    "steps": ([150, 300, 600], "only caps runs the stop rule does not end; half to twice the default"),
    "stop_rule": (["delta", "horizon"], "step viii ends the process; a reader may also sum the whole plotted run"),
}


def _y_init(p):
    return [float(p["y0"]), float(p["y0"]) if p["y_minus1"] == "y0" else 0.0]


def _s32(p, controller, **extra):
    cfg = {"plant": p["plant"], "estimator": p["estimator"], "controller": controller, "steps": int(p["steps"]),
           "alpha": p["alpha"], "theta0": p["theta0"], "P0": p["P0"], "y_init": _y_init(p),
           "u_init": [float(p["u_minus1"])], "reference": p["reference"]}
    cfg.update(extra)
    return cfg


def _dual_pm(p, test):
    return _s32(p, "dual-plant-model", controller_options={
        "online_test": test, "eps": p["eps"], "delta": p["delta"], "y_limit": p["y_limit"],
        "model_init": p["model_init"]})


def stop_index(y: np.ndarray, delta: float, rule: str) -> int:
    """Number of steps counted in the accumulated index under a stop rule.

    ``"delta"``: up to and including the first k with y(k)^2 < delta, armed
    once y^2 >= delta has been seen (step viii of Fig. 3.2); ``"horizon"``:
    every step.
    """
    if rule == "horizon":
        return int(y.size)
    y2 = np.asarray(y) ** 2
    armed = np.cumsum(y2 >= delta) > 0
    hit = np.flatnonzero(armed & (y2 < delta))
    return int(hit[0] + 1) if hit.size else int(y.size)


def accumulated_index(res, delta: float, rule: str) -> tuple[float, int]:
    """(sum y_p(k)^2 up to the stop, number of steps) of one run (the index of Fig. 3.5)."""
    y = res.series["y"]
    n = stop_index(y, delta, rule)
    return float(np.sum(y[:n] ** 2)), n


def _judge_online(label):
    def judge(p, runs, data):
        r = runs[label]
        s = r.series
        lam_on = np.flatnonzero(s["lam"] > 0.5)
        first_on = int(lam_on[0]) if lam_on.size else None
        e0 = float(np.linalg.norm(np.asarray(p["theta0"]) - s["theta_true"][0]))
        e_switch = float(param_error(r)[first_on]) if first_on is not None else float("nan")
        idx, n = accumulated_index(r, p["delta"], "delta")
        reached = n < s["y"].size or s["y"][-1] ** 2 < p["delta"]
        gap = float(np.max(np.abs(s["y"][max(n - 10, 0):n] - s["y_m"][max(n - 10, 0):n])))
        scale = float(np.max(np.abs(s["y"][:n])))
        return [
            Check("identification first: lambda = 0 at k = 1, switched to 1 by the on-line test later",
                  bool(s["lam"][0] == 0 and lam_on.size > 0),
                  {"first_k_lambda_1": float(s["k"][first_on]) if first_on is not None else float("nan"),
                   "steps_with_lambda_1": int(lam_on.size)},
                  phrase="the dual control law emphasizes the goal of parameter identification",
                  no_margin=YES_NO + " (lambda is a switch, 0 or 1)"),
            compare("|theta_hat - theta| when control is switched on < at k = 0", e_switch, "<", e0,
                    phrase="so as to improve the parameter estimation first"),
            compare("extension (the caption's comparison): max|y_p - y_m| over the last 10 counted steps < 1% of "
                    "max|y_p|", gap, "<", 0.01 * scale, extension=True),
            Check("extension (step viii): the stop rule y_p(k)^2 < delta is reached within the horizon", bool(reached),
                  {"k_stop": float(n), "accumulated_index": idx}, extension=True, no_margin=YES_NO),
        ]

    return judge


POINT1 = ("When the parameter estimates have large uncertainty the dual control law emphasizes the goal of parameter "
          "identification, so as to improve the parameter estimation first.")

for _fig, _test, _cap, _txt in (
        ("fig3.3", "prediction-error",
         "Fig. 3.3 Comparison of the plant output and model output of the dual adaptive control, by using the "
         "on-line test, |y_p(k) - y_hat_p(k)|^2 < 10^-7 to turn on control.", "[y_p(k) - y_m(k)]^2 < 10^-7"),
        ("fig3.4", "parameter-change",
         "Fig. 3.4 Comparison of the plant output and the model output of the dual adaptive control, by using "
         "||theta_hat(k+1) - theta_hat(k)||^2 < 10^-7 to turn on control.",
         "||theta_hat(k) - theta_hat(k-1)||^2 < 10^-7")):
    _label = f"dual (3.6), on-line test {_test}"
    register(Experiment(
        id=_fig, caption=_cap, section="3.2", location="summary point 1 after Fig. 3.5", claim=POINT1,
        params=dict(S32_PARAMS, online_test=_test),
        notes=dict(S32_NOTES, online_test=f"stated: the test of the caption ({_txt}); 'prediction-error' compares "
                                          "y_p with the model output y_m (step iv)"),
        ranges=dict(S32_RANGES),
        build=(lambda p, _l=_label: {_l: _dual_pm(p, p["online_test"])}),
        judge=_judge_online(_label), plot=_plot(("model", "input", "lam")),
        requires={"controllers": ["dual-plant-model"], "estimators": ["rls"]},
        styles={_label: "-"}, chapter=3),
        f"Reproduces Fig. {_fig[3:]}: plant vs model output of the section 3.2 dual control, on-line test {_test}.")


# Fig. 3.5 and its table
THESIS_DUAL, THESIS_STR = 471.5, 758.1
F35_DUAL = "dual control (3.6)"
F35_STR = "STR (3.7), deterministic"

F35_GRID: dict[str, list] = {
    "y0": [0.5, 1.0, 2.0, 5.0, 10.0],
    "y_minus1": ["0", "y0"],
    "u_minus1": [0.0, 1.0],
    "online_test": ["prediction-error", "a-priori-error", "parameter-change"],
    "model_init": ["plant", "zero"],
    "stop_rule": ["delta", "horizon"],
}


def _build_35(p):
    return {F35_DUAL: _dual_pm(p, p["online_test"]), F35_STR: _s32(p, "str")}


def _grid_states(grid):
    states = []
    for y0, ym1, um1 in itertools.product(grid["y0"], grid["y_minus1"], grid["u_minus1"]):
        states.append((float(y0), float(y0) if ym1 == "y0" else 0.0, float(um1)))
    return states


def search_fig35(p: dict, grid: dict | None = None) -> dict:
    """Search the unstated quantities of Fig. 3.5 for the thesis's accumulated indices.

    The grid (``F35_GRID`` by default) spans the initial output y(0), y(-1)
    (0 or y(0)), u(-1), the on-line test, the model's initial state and the
    stop rule. All initial states of one (test, model_init) pair run as one
    batch. The distance of a configuration is
    ``max(|D/471.5 - 1|, |S/758.1 - 1|)`` (D, S: dual and STR indices under
    the same initial state and stop rule); the scale-free ratio D/S is
    compared with 471.5/758.1 = 0.622 as well.

    Returns
    -------
    dict with ``rows`` (every configuration), ``closest``, ``closest_ratio``.
    """
    from dualopt.simulate import run_config

    grid = grid or F35_GRID
    states = _grid_states(grid)
    y_init = [[s[0], s[1]] for s in states]
    u_init = [[s[2]] for s in states]
    R = len(states)
    str_batch = run_config(dict(_s32(p, "str"), runs=R, y_init=y_init, u_init=u_init))
    str_runs = [str_batch.run(i) for i in range(R)]
    rows = []
    for test, minit in itertools.product(grid["online_test"], grid["model_init"]):
        cfg = dict(_dual_pm(dict(p, model_init=minit), test), runs=R, y_init=y_init, u_init=u_init)
        batch = run_config(cfg)
        for i, st in enumerate(states):
            d = batch.run(i)
            for rule in grid["stop_rule"]:
                D, nd = accumulated_index(d, p["delta"], rule)
                S, ns = accumulated_index(str_runs[i], p["delta"], rule)
                dist = max(abs(D / THESIS_DUAL - 1), abs(S / THESIS_STR - 1))
                rows.append({"y0": st[0], "y_minus1": st[1], "u_minus1": st[2], "online_test": test,
                             "model_init": minit, "stop_rule": rule, "dual_index": D, "str_index": S,
                             "dual_steps": nd, "str_steps": ns, "ratio": D / S if S > 0 else float("inf"),
                             "distance": dist, "dual_below_str": bool(D < S * (1 - 1e-6)),
                             "dual_equals_str": bool(abs(D - S) <= 1e-6 * max(S, 1e-12))})
    closest = min(rows, key=lambda r: r["distance"])
    target = THESIS_DUAL / THESIS_STR
    closest_ratio = min(rows, key=lambda r: abs(np.log(r["ratio"] / target)) if np.isfinite(r["ratio"]) and
                        r["ratio"] > 0 else np.inf)
    n_order = sum(r["dual_below_str"] for r in rows)
    n_equal = sum(r["dual_equals_str"] for r in rows)
    min_ratio = min(rows, key=lambda r: r["ratio"])
    return {"grid": grid, "n_configs": len(rows), "rows": rows, "closest": closest, "closest_ratio": closest_ratio,
            "n_dual_below_str": n_order, "n_dual_equals_str": n_equal, "min_ratio": min_ratio}


def _compute_35(p, runs):
    s = search_fig35(p)
    c, cr = s["closest"], s["closest_ratio"]
    close = c["distance"] <= p["close_tolerance"]
    lines = [
        "#### Fig. 3.5: search of the unstated quantities",
        "",
        "The thesis reports sum y_p(k)^2 = 471.5 (dual) and 758.1 (STR) but states neither the initial state, nor "
        "which on-line test Fig. 3.5 uses, nor whether the sum stops with the stop rule of step viii. Unstated "
        "and searched: " + ", ".join(f"`{k}` in {v}" for k, v in s["grid"].items()) + f" ({s['n_configs']} "
        "configurations; y(-1) = '0' or 'y0'). Distance = max(|D/471.5 - 1|, |S/758.1 - 1|).",
        "",
        f"- closest configuration: {_row(c)}; distance {c['distance']:.3f}.",
        f"- closest dual/STR ratio to 471.5/758.1 = {THESIS_DUAL / THESIS_STR:.3f}: {_row(cr)}.",
        f"- configurations where the dual index is below the STR's (the thesis's ordering): "
        f"{s['n_dual_below_str']} of {s['n_configs']}; smallest ratio in the grid: {_row(s['min_ratio'])}.",
        f"- configurations where the dual index equals the STR's: {s['n_dual_equals_str']} of {s['n_configs']}: "
        "with y(0)^2 > 20 (y_limit of step iv) or a test that passes at once, lambda = 1 from the first on-line "
        "test on (u(0) = 0 for both laws: theta_hat(0) has C_hat = 0), and (3.6) "
        "decouples into two copies of the STR (3.7), so the dual law *is* the STR there.",
        "",
        ("Result: a configuration within the tolerance reproduces both numbers." if close else
         f"Result: no configuration of the grid comes within {p['close_tolerance']:.0%} of both numbers: the table "
         "is not reproducible from the text (the initial state and the exact test are not given), and the grid "
         "says how far the nearest reading is."),
    ]
    return {"search": {k: v for k, v in s.items()}, "report": "\n".join(lines)}


def _row(r):
    return (f"y(0)={r['y0']:g}, y(-1)={r['y_minus1']:g}, u(-1)={r['u_minus1']:g}, test={r['online_test']}, "
            f"model_init={r['model_init']}, stop={r['stop_rule']}: dual {r['dual_index']:.1f} "
            f"({r['dual_steps']} steps), STR {r['str_index']:.1f} ({r['str_steps']} steps), ratio {r['ratio']:.3f}")


def _transient(y: np.ndarray, first: int, measure: str) -> float:
    w = np.asarray(y[:first])
    return float(np.max(np.abs(w))) if measure == "max |y_p|" else float(np.sum(w ** 2))


def _judge_35(p, runs, data):
    d, s = runs[F35_DUAL], runs[F35_STR]
    D, nd = accumulated_index(d, p["delta"], p["stop_rule"])
    S, ns = accumulated_index(s, p["delta"], p["stop_rule"])
    first = int(p["first_steps"])
    checks = [
        compare(f"transient in the first {first} steps ({p['transient_measure']}): dual > STR",
                _transient(d.series["y"], first, p["transient_measure"]), ">",
                _transient(s.series["y"], first, p["transient_measure"]),
                phrase="In the first 10 steps the transient response of dual control is larger than that of the "
                       "self-tuning regulator"),
        compare("accumulated index sum y_p(k)^2: dual < STR", D, "<", S, dual=D, str=S, dual_steps=nd, str_steps=ns,
                phrase="but the total cost is less than that of the self-tuning regulator"),
        compare("extension (the figure's printed numbers): max(|D/471.5 - 1|, |S/758.1 - 1|) <= "
                f"{p['close_tolerance']:.0%}", max(abs(D / THESIS_DUAL - 1), abs(S / THESIS_STR - 1)), "<=",
                p["close_tolerance"], extension=True, dual=D, str=S),
    ]
    if "search" in data:
        c = data["search"]["closest"]
        checks.append(compare(f"extension: closest configuration of the search grid within {p['close_tolerance']:.0%} "
                              "of both printed numbers", c["distance"], "<=", p["close_tolerance"], extension=True,
                              closest_dual=c["dual_index"], closest_str=c["str_index"]))
    return checks


def _plot_35(outcome, path):
    from dualopt.experiments import figstyle

    plt = pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(9, 6.6), layout="constrained")
    p = outcome.params
    styles = figstyle.run_styles(outcome.run_configs)
    for label in (F35_DUAL, F35_STR):
        r = outcome.runs[label]
        n = stop_index(r.series["y"], p["delta"], p["stop_rule"])
        idx = float(np.sum(r.series["y"][:n] ** 2))
        col, ls = styles[label]
        axes[0].plot(r.series["k"][:n], r.series["y"][:n], ls=ls, color=col, lw=1.2,
                     label=f"{label}: sum y_p^2 = {idx:.1f}")
    axes[0].set_xlabel("k")
    axes[0].set_ylabel("plant output y_p(k)")
    rows = outcome.data.get("search", {}).get("rows", [])
    for rule, mk, ms, colour in (("delta", "o", 6, "C0"), ("horizon", "x", 3.5, "C1")):  # an x inside an o: both
        sel = [r for r in rows if r["stop_rule"] == rule]
        axes[1].loglog([r["str_index"] for r in sel], [r["dual_index"] for r in sel], mk, ms=ms, mfc="none",
                       mec=colour, alpha=0.8, label=f"search grid, stop rule {rule}")
    axes[1].loglog([THESIS_STR], [THESIS_DUAL], "r*", ms=12, label="printed (758.1, 471.5)")
    if rows:
        lim = [min(r["str_index"] for r in rows) * 0.5, max(max(r["dual_index"], r["str_index"]) for r in rows) * 2]
        axes[1].loglog(lim, lim, color="0.5", lw=0.7, label="dual = STR")
    axes[1].set_xlabel("STR accumulated index")
    axes[1].set_ylabel("dual accumulated index")
    for ax in axes:
        ax.grid(alpha=0.3)
        figstyle.legend_outside(ax)
    figstyle.finish(fig, path, f"{outcome.id}: {outcome.experiment.caption} Lower panel: the search of the "
                               "unstated initial state, on-line test and stop rule.")


READ_TRANSIENT = "'transient response ... larger' read as the peak |y_p| or as the energy sum y_p^2 of the first 10 steps"
register(Experiment(
    id="fig3.5", caption="Fig. 3.5 The comparison between the dual control and self-tuning regulator used by "
                         "Johnson and his co-workers, the solid line represents the dual control and dot line "
                         "stands for the STR (deterministic).",
    section="3.2", location="the paragraph after step viii)",
    claim="In the first 10 steps the transient response of dual control is larger than that of the self-tuning "
          "regulator, but the total cost is less than that of the self-tuning regulator.",
    params=dict(S32_PARAMS, online_test="prediction-error", first_steps=10, transient_measure="max |y_p|",
                close_tolerance=0.10),
    notes=dict(S32_NOTES,
               online_test="assumed: Fig. 3.5 does not say which on-line test",
               first_steps="stated: 'In the first 10 steps'",
               transient_measure=f"assumed: {READ_TRANSIENT}",
               close_tolerance="display: tolerance of the extension check against the figure's printed indices "
                               "(dual 471.5, STR 758.1)"),
    ranges=dict(S32_RANGES, online_test=(["prediction-error", "a-priori-error", "parameter-change"],
                                         "the two tests of the text (step iv and 'Different on-line tests') and the "
                                         "a priori error of step vii"),
                transient_measure=(["max |y_p|", "sum y_p^2"], READ_TRANSIENT)),
    build=_build_35, explore=_compute_35, judge=_judge_35, plot=_plot_35,
    requires={"controllers": ["dual-plant-model", "str"], "estimators": ["rls"]},
    styles={F35_DUAL: "-", F35_STR: ":"}, chapter=3),
    "Reproduces Fig. 3.5 and its accumulated-index table (dual 471.5 vs STR 758.1), with a search of the "
    "unstated initial state, on-line test and stop rule.")


# ------------------------------------------------------------------ Fig. 3.7 (minmax graphic)
V1_TEXT = "alpha u^2 in V_1 (3.26)"
UC_37 = "alpha u^2 in V_c (u_c = (3.7))"
READ_V1 = ("3.4 b) says 'V_1 is the same as in (3.14) but alpha u(k-1)^2 is included in V_1' (then u_c, the minimiser "
           "of V_c, is -eps/b1 and V_c(u_c) = 0 < V_1(u_c): case a cannot occur); 3.4 a) defines u_c as (3.7), the "
           "minimiser of (b1 u + eps)^2 + alpha u^2, which fits only alpha u^2 in V_c. The text is inconsistent: both "
           "readings are swept")


def minmax_costs(u, b1, fe, al, la, M, reading: str):
    """V_c(u), V_1(u) of (3.26) under one of the two readings of where alpha u^2 belongs."""
    from dualopt._generated import dual_minmax as mm

    vc, v1 = mm.vc(u, b1, fe, al, la, M), mm.v1(u, b1, fe, al, la, M)
    if reading == UC_37:
        shift = al * np.asarray(u) ** 2  # move alpha u^2 from V_1 to V_c: u_c becomes (3.7)
        return vc + shift, v1 - shift
    return vc, v1


def _crossings(u: np.ndarray, diff: np.ndarray) -> list[float]:
    """The u where diff changes sign (linear interpolation on the grid)."""
    idx = np.flatnonzero(np.sign(diff[:-1]) * np.sign(diff[1:]) < 0)
    return [float(u[i] - diff[i] * (u[i + 1] - u[i]) / (diff[i + 1] - diff[i])) for i in idx]


def _compute_37(p, runs):
    vals = np.array(list(itertools.product(p["sample_b1"], p["sample_free_err"], p["sample_alpha"],
                                           p["sample_lam"], p["sample_M"])), dtype=float)
    b1, fe, al, la, M = (vals[:, i:i + 1] for i in range(5))
    u_c = -b1 * fe / (b1 ** 2 + al) if p["v1_reading"] == UC_37 else -fe / b1
    span = 4.0 * np.maximum(np.abs(u_c), np.sqrt(la / al) ** 0.5 + 1.0)
    u = span * np.linspace(-1.0, 1.0, int(p["u_points"]))[None, :]
    vc, v1 = minmax_costs(u, b1, fe, al, la, M, p["v1_reading"])
    worst = np.maximum(vc, v1)
    j = np.argmin(worst, axis=1)
    rows = np.arange(u.shape[0])
    u_mm = u[rows, j]
    du = u[:, 1] - u[:, 0]
    vc_uc, v1_uc = minmax_costs(u_c, b1, fe, al, la, M, p["v1_reading"])
    case_a = (vc_uc > v1_uc)[:, 0]
    at_uc = np.abs(u_mm - u_c[:, 0]) <= 2 * du
    interior = (j > 0) & (j < u.shape[1] - 1)
    unconditional = np.all(vc - v1 < 0, axis=1)
    n_b, n_b_far = 0, 0
    for i in np.flatnonzero(~at_uc):
        cross = _crossings(u[i], vc[i] - v1[i])
        if cross and min(abs(c - u_mm[i]) for c in cross) <= 2 * du[i]:  # the minmax input is a crossing: case b
            n_b += 1
            n_b_far += abs(max(cross, key=abs) - u_mm[i]) <= 2 * du[i]
    panels = []
    for case in ("a", "b"):
        pb1, pfe, pal, pla, pM = p[f"panel_{case}"]
        uu = np.linspace(-p["panel_span"], p["panel_span"], 801)
        vcu, v1u = minmax_costs(uu, pb1, pfe, pal, pla, pM, p["v1_reading"])
        uc = -pb1 * pfe / (pb1 ** 2 + pal) if p["v1_reading"] == UC_37 else -pfe / pb1
        panels.append({"case": case, "params": [pb1, pfe, pal, pla, pM], "u": uu, "vc": vcu, "v1": v1u,
                       "crossings": _crossings(uu, vcu - v1u), "u_c": uc,
                       "u_minmax": float(uu[np.argmin(np.maximum(vcu, v1u))])})
    return {"n_samples": int(vals.shape[0]), "n_unconditional_vc_below": int(unconditional.sum()),
            "unconditional_below_params": vals[unconditional][:5], "n_case_a": int(case_a.sum()),
            "n_case_a_at_uc": int((case_a & at_uc).sum()), "n_case_b": n_b, "n_case_b_far_crossing": int(n_b_far),
            "n_interior": int(interior.sum()), "max_abs_u_minmax": float(np.max(np.abs(u_mm))), "panels": panels}


def _judge_37(p, runs, data):
    n = data["n_samples"]
    a = fraction_check("case a: where V_c(u_c) > V_1(u_c), the minmax input is u_c (and the case occurs)",
                       data["n_case_a_at_uc"], data["n_case_a"],
                       phrase="Fig. 3.7a is the case of V_c(k) - V_i(k) > 0, u_c is the best choice",
                       detail="" if data["n_case_a"] else "the case never occurs in the sample under this reading")
    if not data["n_case_a"]:
        a.holds, a.margin = False, -1.0
    return [
        a,
        fraction_check("case b: where the minmax input is a crossing of V_c and V_1, it is the crossing further "
                       "from the origin", data["n_case_b_far_crossing"], data["n_case_b"],
                       phrase="The one which is further from the origin is the best choice"),
        fraction_check("samples without V_c < V_1 for every u of the grid", n - data["n_unconditional_vc_below"], n,
                       phrase="the case of unconditional V_c(k) - V_i(k) < 0 never occurs",
                       examples_b1_eps_alpha_lam_M=data["unconditional_below_params"]),
        fraction_check("samples whose minmax input is inside the u grid (a finite minimiser)", data["n_interior"], n,
                       phrase="using the minmax principle, the control law is finite",
                       max_abs_u_minmax=data["max_abs_u_minmax"]),
    ]


def _plot_37(outcome, path):
    from dualopt.experiments import figstyle

    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), layout="constrained")
    for ax, pan in zip(axes, outcome.data["panels"]):
        ax.plot(pan["u"], pan["vc"], "-", color="#1f77b4", label="V_c(u)")
        ax.plot(pan["u"], pan["v1"], "--", color="#d62728", label="V_1(u)")
        ax.axvline(pan["u_c"], color="0.5", lw=0.7, ls=":", label=f"u_c = {pan['u_c']:.3g}")
        for c in pan["crossings"]:
            ax.plot([c], [np.interp(c, pan["u"], pan["vc"])], "ko", ms=4)
        ax.axvline(pan["u_minmax"], color="#2ca02c", lw=0.9, label=f"minmax u = {pan['u_minmax']:.3g}")
        top = max(np.interp(pan["u_minmax"], pan["u"], np.maximum(pan["vc"], pan["v1"])) * 4, 1.0)
        ax.set_ylim(0, top)
        b1, fe, al, la, M = pan["params"]
        ax.set_title(f"3.7{pan['case']}: b1={b1:g}, eps={fe:g},\nalpha={al:g}, lam={la:g}, M={M:g}", fontsize=8)
        ax.set_xlabel("u(k-1)")
        ax.set_ylabel("cost")
        ax.grid(alpha=0.3)
    figstyle.legend_outside(axes[0])
    figstyle.legend_outside(axes[1])
    figstyle.finish(fig, path, f"{outcome.id}: {outcome.experiment.caption} Reading: {outcome.params['v1_reading']}.")


register(Experiment(
    id="fig3.7", caption="Fig. 3.7a The case of V_c(k) - V_1(k) > 0, u_c is the best choice; Fig. 3.7b The case of "
                         "V_c(k) - V_1(k) = 0, u(k-1) is selected from the two intersections of V_c(k) and V_1(k), "
                         "the one which is further from origin is the best choice.",
    section="3.4 b)", location="the paragraphs after Fig. 3.7",
    claim="Fig. 3.7a is the case of V_c(k) - V_i(k) > 0, u_c is the best choice; Fig. 3.7b is the case of "
          "V_c(k) - V_i(k) = 0, u(k-1) is selected from the two intersections of V_c(k) and V_i(k). The one which is "
          "further from the origin is the best choice. ... And also we can conclude that the case of unconditional "
          "V_c(k) - V_i(k) < 0 never occurs. From the above graph we can see that a) using the minmax principle, the "
          "control law is finite",
    params={"v1_reading": V1_TEXT, "sample_b1": [0.2, 0.5, 1.0, 2.0], "sample_free_err": [-2.0, -0.5, 0.5, 2.0],
            "sample_alpha": [0.01, 0.1, 1.0], "sample_lam": [0.1, 1.0, 10.0], "sample_M": [1.0, 2.0, 5.0],
            "u_points": 4001, "panel_a": [1.0, -2.0, 0.1, 0.5, 1.0], "panel_b": [1.0, -0.5, 0.1, 1.0, 1.0],
            "panel_span": 3.0},
    notes={"v1_reading": f"assumed: {READ_V1}",
           "sample_b1": "assumed: the claims are universal ('never'); checked on every sample of a grid of b1_hat",
           "sample_free_err": "assumed: grid of eps = C_hat'z - y*", "sample_alpha": "assumed: grid of alpha",
           "sample_lam": "assumed: grid of the identification weight lambda", "sample_M": "assumed: grid of M = 1 + z'z",
           "u_points": "assumed: resolution of the u grid on which max(V_c, V_1) is minimised",
           "panel_a": "display: [b1, eps, alpha, lam, M] of the left panel",
           "panel_b": "display: [b1, eps, alpha, lam, M] of the right panel",
           "panel_span": "display: u range of the panels"},
    ranges={"v1_reading": ([V1_TEXT, UC_37], READ_V1),
            "sample_b1": ([[0.2, 0.5, 1.0, 2.0]], "one grid: b1_hat from 0.2 to 2 around the plants' b1 = 1, 0.27"),
            "sample_free_err": ([[-2.0, -0.5, 0.5, 2.0]], "one grid: errors of either sign, up to twice the "
                                                          "reference amplitude of (3.40)"),
            "sample_alpha": ([[0.01, 0.1, 1.0]], "one grid: the weights of section 3.5 (0.01, 0.1) and a large one"),
            "sample_lam": ([[0.1, 1.0, 10.0]], "one grid: a decade either side of lambda = 1 of section 3.5"),
            "sample_M": ([[1.0, 2.0, 5.0]], "one grid: M = 1 + z'z from a zero regressor up"),
            "u_points": ([2001, 4001, 8001], "halving and doubling the grid must not change a count")},
    compute=_compute_37, judge=_judge_37, plot=_plot_37, chapter=3),
    "Reproduces Fig. 3.7 (a, b): the minmax graphic, V_c and V_1 against u, under both readings of V_1.")
