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
    Check,
    Experiment,
    compare,
    first_k_below,
    max_abs_error,
    mean_param_error,
    param_error,
    plot_closed_loop,
    pyplot,
    register,
    tracking_sse,
)

# ------------------------------------------------------------------ section 3.5 common settings
S35_PARAMS = {
    "plant": "eq3.37",
    "estimator": "projection",
    "theta0": [0.1, 0.1, 0.1, 0.1],
    "y_init": [0.0, 0.0],
    "u_init": [0.0],
    "reference": "square-wave",
    "steps": 400,
    "lam": 1.0,
    "noise_std": 0.0,
    "transient_end": 50,
}
S35_NOTES = {
    "plant": "stated: (3.37), a1 = 2, a2 = -1, b1 = b2 = 1",
    "estimator": "stated: projection (3.13) for the laws based on (3.16)/(3.35)",
    "theta0": "stated: theta_hat(0) = (0.1, 0.1, 0.1, 0.1)",
    "y_init": "assumed: y(0) = 0 is stated; y(-1) = 0 assumed",
    "u_init": "assumed: u(-1) = 0 (not stated)",
    "reference": "stated: (3.40) y*(k) = (-1)^Int(k/50); assumed: y*(0) by the same formula (= +1), it only "
                 "enters y*(k-1) histories",
    "steps": "assumed: horizon 400 (the figures' time axis is not in the text)",
    "lam": "stated: lambda = 1 for all simulations of section 3.5",
    "noise_std": "assumed: deterministic plant (no noise mentioned)",
    "transient_end": "assumed: 'after the initial transient' read as k > 50 (first half period of (3.40))",
}


def _s35(p: dict, controller: str, alpha: float, **extra) -> dict:
    cfg = {"plant": p["plant"], "estimator": p["estimator"], "controller": controller, "steps": p["steps"],
           "alpha": alpha, "theta0": p["theta0"], "y_init": p["y_init"], "u_init": p["u_init"],
           "reference": p["reference"], "noise_std": p["noise_std"]}
    if controller != "str":
        cfg["lam"] = p["lam"]
    cfg.update(extra)
    return cfg


def _bounded(res, label: str) -> Check:
    m = res.metrics
    ok = (not m["stopped"]) and np.isfinite(m["max_abs_u"])
    return Check(f"{label} input bounded over the horizon (no divergence)", bool(ok),
                 {"max_abs_u": m["max_abs_u"], "stopped": m["stopped"]})


def _judge_tracking(dual: str, ce: str):
    def judge(p, runs, data):
        d, s = runs[dual], runs[ce]
        k0 = int(p["transient_end"]) + 1
        return [
            _bounded(d, "dual"),
            compare(f"dual tracking SSE for k >= {k0} < STR's", tracking_sse(d, k0), "<", tracking_sse(s, k0),
                    dual_total=tracking_sse(d), str_total=tracking_sse(s)),
        ]

    return judge


def _plot(panels, params_of=None):
    def plot(outcome, path):
        plot_closed_loop(outcome, path, panels=panels, params_of=params_of)

    return plot


def _tracking_experiment(fig: str, caption: str, alpha: float, dual_ctrl: str, dual_name: str, section: str,
                         claim: str, style_note: str, estimator: str = "projection", extra=None):
    params = dict(S35_PARAMS, alpha=alpha, estimator=estimator)
    notes = dict(S35_NOTES, alpha=f"stated: alpha = {alpha}", line_styles=style_note)
    params["line_styles"] = "solid = dual, dotted = STR"
    dual_label = f"dual {dual_name}, alpha={alpha}"
    ce_label = f"STR (3.41), alpha={alpha}"

    def build(p):
        return {dual_label: _s35(p, dual_ctrl, p["alpha"], estimator=p["estimator"], **(extra or {})),
                ce_label: _s35(p, "str", p["alpha"], estimator=p["estimator"])}

    return Experiment(
        id=fig, caption=caption, section=section, claim=claim, params=params, notes=notes, build=build,
        judge=_judge_tracking(dual_label, ce_label), plot=_plot(("output", "input")),
        requires={"controllers": [dual_ctrl, "str"], "estimators": [estimator]},
        styles={dual_label: "-", ce_label: ":"}, chapter=3)


TRACK_CLAIM = ("The dual control's input stays bounded (conclusion d) and, after the initial transient, dual "
               "control tracks the square wave (3.40) better than the self-tuning regulator (3.41) with the same "
               "input weight ('from a long term consideration the dual control system is a better regulator', "
               "section 3.2, point 3; section 3.5).")

register(_tracking_experiment(
    "fig3.8", "Fig. 3.8 A comparison of the system output between dual control and the weighted one-step-ahead "
              "control with the same energy constraint (eqn. 3.22).",
    0.1, "dual-projection", "(3.22)", "3.5", TRACK_CLAIM,
    "assumed: the text names no styles for Fig. 3.8; solid = dual, dotted = STR as in Fig. 3.12"),
    "Reproduces Fig. 3.8: dual control (3.22) vs STR (3.41), alpha = 0.1, on (3.37).")

register(_tracking_experiment(
    "fig3.9", "Fig. 3.9 Comparison of system responses for different control laws with the projection parameter "
              "estimation algorithm.",
    0.01, "dual-projection", "(3.22)", "3.5", TRACK_CLAIM,
    "assumed: the text names no styles for Fig. 3.9; solid = dual, dotted = STR as in Fig. 3.12"),
    "Reproduces Fig. 3.9: dual control (3.22) vs STR (3.41), alpha = 0.01, on (3.37).")

register(_tracking_experiment(
    "fig3.12", "Fig. 3.12 The comparison of the modified dual control and weighted one-step-ahead control with "
               "same input energy constraint (eqn. 3.35).",
    0.1, "dual-gain", "(3.35)", "3.5", TRACK_CLAIM.replace("dual control tracks", "the modified dual control "
                                                           "(3.35) tracks"),
    "stated: dotted = STR (3.41), solid = dual control based on (3.35)"),
    "Reproduces Fig. 3.12: modified (correction-gain) dual control (3.35) vs STR (3.41), alpha = 0.1.")


# ------------------------------------------------------------------ Fig. 3.10
def _build_310(p):
    return {"dual (3.16), alpha=0.1": _s35(p, "dual-projection", p["alpha"]),
            "STR (3.41), alpha=0.1": _s35(p, "str", p["alpha"])}


def _judge_310(p, runs, data):
    d, s = runs["dual (3.16), alpha=0.1"], runs["STR (3.41), alpha=0.1"]
    return [
        compare("dual final |theta_hat - theta| < STR's", d.metrics["final_param_error"], "<",
                s.metrics["final_param_error"]),
        compare("dual mean |theta_hat - theta| over the horizon < STR's", mean_param_error(d), "<",
                mean_param_error(s)),
    ]


register(Experiment(
    id="fig3.10", caption="Fig. 3.10 Comparison of the estimated parameter for different adaptive control laws.",
    section="3.5, conclusion a",
    claim="From the graphs of the estimated parameters, dual control (3.16) with alpha = 0.1, lambda = 1 obtains "
          "better parameter estimates than the certainty-equivalence self-tuning control (3.41).",
    params=dict(S35_PARAMS, alpha=0.1), notes=dict(S35_NOTES, alpha="stated: alpha = 0.1"),
    build=_build_310, judge=_judge_310, plot=_plot(("params", "error")),
    requires={"controllers": ["dual-projection", "str"], "estimators": ["projection"]},
    styles={"dual (3.16), alpha=0.1": "-", "STR (3.41), alpha=0.1": ":"}, chapter=3),
    "Reproduces Fig. 3.10: parameter estimates of dual control (3.16) vs STR (3.41).")


# ------------------------------------------------------------------ Fig. 3.11
def _build_311(p):
    return {f"dual (3.16), alpha={a:g}": _s35(p, "dual-projection", a) for a in p["alphas"]}


def _judge_311(p, runs, data):
    errs = {label: mean_param_error(r) for label, r in runs.items()}
    finals = {label: r.metrics["final_param_error"] for label, r in runs.items()}
    trans = {label: max_abs_error(r, 1, int(p["transient_end"])) for label, r in runs.items()}
    lo, hi = min(errs.values()), max(errs.values())
    tlo, thi = min(trans.values()), max(trans.values())
    return [
        Check("parameter estimation changes with alpha: max/min of the mean |theta_hat - theta| > 1.1",
              bool(hi > 1.1 * lo), {"mean_param_error": errs, "final_param_error": finals}),
        Check(f"transient response changes with alpha: max/min of max|y - y*| over k <= {p['transient_end']} > 1.1",
              bool(thi > 1.1 * tlo), {"max_abs_error_transient": trans}),
    ]


register(Experiment(
    id="fig3.11", caption="Fig. 3.11 A comparison of the estimated parameters for the system (3.37) and the dual "
                          "control law based on (3.16) with different alpha's.",
    section="3.5, conclusion b",
    claim="Transient response and parameter estimation change as alpha does (alpha = 0.1, 0.01, 0.001): a "
          "suitable value of alpha and lambda may improve either parameter estimation or transient response.",
    params=dict(S35_PARAMS, alphas=[0.1, 0.01, 0.001]),
    notes=dict(S35_NOTES, alphas="stated: alpha = 0.1, 0.01, 0.001"),
    build=_build_311, judge=_judge_311, plot=_plot(("params", "error", "output")),
    requires={"controllers": ["dual-projection"], "estimators": ["projection"]},
    styles={"dual (3.16), alpha=0.1": "-", "dual (3.16), alpha=0.01": "--", "dual (3.16), alpha=0.001": ":"},
    chapter=3),
    "Reproduces Fig. 3.11: parameter estimates of dual control (3.16) for alpha = 0.1, 0.01, 0.001.")


# ------------------------------------------------------------------ Fig. 3.13
LS_LABEL = "dual LS (3.32), alpha=0.1, P(0)=10 I"
PROJ_LABEL = "dual projection (3.16), alpha=0.1 (comparison, not in the figure)"


def _build_313(p):
    return {LS_LABEL: _s35(p, "dual-ls", p["alpha"], estimator="rls", P0=p["P0"]),
            PROJ_LABEL: _s35(p, "dual-projection", p["alpha"], estimator="projection")}


def _judge_313(p, runs, data):
    ls, pr = runs[LS_LABEL], runs[PROJ_LABEL]
    e0 = float(np.linalg.norm(np.asarray(p["theta0"]) - ls.series["theta_true"][0]))
    level = p["convergence_fraction"] * e0
    k_ls = first_k_below(param_error(ls), ls.series["k"], level)
    k_pr = first_k_below(param_error(pr), pr.series["k"], level)
    return [
        _bounded(ls, "dual LS"),
        compare("LS final |theta_hat - theta| < projection's", ls.metrics["final_param_error"], "<",
                pr.metrics["final_param_error"]),
        compare(f"LS reaches {p['convergence_fraction']:g} x initial parameter error no later than projection "
                "(k; nan = never)", k_ls if np.isfinite(k_ls) else np.inf, "<=",
                k_pr if np.isfinite(k_pr) else np.inf, k_ls=k_ls, k_projection=k_pr),
    ]


register(Experiment(
    id="fig3.13", caption="Fig. 3.13 System output of dual control with least-squares estimation algorithm based "
                          "on equation (3.32).",
    section="3.5, conclusion c",
    claim="Dual control based on (3.32) with alpha = 0.1, lambda = 1, P(0) = 10 I keeps the input bounded, and "
          "'from parameter accuracy and convergence speed point of view the least-square algorithm works better "
          "than the projection algorithm'.",
    params=dict(S35_PARAMS, alpha=0.1, P0=10.0, estimator="rls", convergence_fraction=0.1),
    notes=dict(S35_NOTES, alpha="stated: alpha = 0.1", P0="stated: P(0) = diag(10)",
               estimator="stated: least squares (2.6) with V_1 = (3.32); the comparison run uses projection (3.13)",
               convergence_fraction="assumed: 'convergence speed' measured as the first k after which "
                                    "|theta_hat - theta| stays below 0.1 x its initial value"),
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
    "y_init": [1.0, 0.0],
    "u_init": [0.0],
    "model_init": "plant",
    "steps": 300,
    "stop_rule": "delta",
}
S32_NOTES = {
    "plant": "stated: (3.8), Johnson's wing/store flutter model",
    "estimator": "stated: least squares for both controllers",
    "theta0": "stated: theta_hat(0) = [0.0, 0.0, 0.1, 0.0]",
    "P0": "stated: P(0) = diag(10,000)",
    "alpha": "stated: alpha = 0.1",
    "eps": "stated: epsilon = 1e-7 (on-line test)",
    "delta": "stated: delta = 1e-7 (stop rule, step viii)",
    "y_limit": "stated: y_p(k)^2 > 20 also switches lambda to 1 (step iv)",
    "reference": "stated: regulation, V_c = y_p^2 + y_m^2 (3.4), i.e. y* = 0",
    "y_init": "assumed: [y(0), y(-1)] = [1, 0]; the thesis does not state the initial state (with zero initial "
              "state and y* = 0 nothing moves); see the Fig. 3.5 search",
    "u_init": "assumed: u(-1) = 0",
    "model_init": "assumed: the model (3.3) starts from the plant's initial regressor",
    "steps": "assumed: at most 300 steps (the stop rule normally ends the run earlier)",
    "stop_rule": "assumed: 'delta' = the accumulated index runs up to the first k with y_p(k)^2 < delta "
                 "(step viii, armed after y_p^2 >= delta has been seen), the same rule for the STR; 'horizon' = "
                 "all steps",
}


def _s32(p, controller, **extra):
    cfg = {"plant": p["plant"], "estimator": p["estimator"], "controller": controller, "steps": p["steps"],
           "alpha": p["alpha"], "theta0": p["theta0"], "P0": p["P0"], "y_init": p["y_init"],
           "u_init": p["u_init"], "reference": p["reference"]}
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
        first_on = float(s["k"][lam_on[0]]) if lam_on.size else float("nan")
        idx, n = accumulated_index(r, p["delta"], "delta")
        reached = n < s["y"].size or s["y"][-1] ** 2 < p["delta"]
        gap = float(np.max(np.abs(s["y"][max(n - 10, 0):n] - s["y_m"][max(n - 10, 0):n])))
        scale = float(np.max(np.abs(s["y"][:n])))
        return [
            Check("identification first: lambda = 0 at k = 1, switched to 1 by the on-line test later",
                  bool(s["lam"][0] == 0 and lam_on.size > 0), {"first_k_lambda_1": first_on,
                                                               "steps_with_lambda_1": int(lam_on.size)}),
            Check("the model output matches the plant output at the end: max|y_p - y_m| over the last 10 "
                  "counted steps < 1% of max|y_p| (relative: the initial amplitude is unstated)",
                  bool(gap < 0.01 * scale), {"max_gap": gap, "max_abs_y_p": scale}),
            Check("regulated: the stop rule y_p(k)^2 < delta is reached within the horizon", bool(reached),
                  {"k_stop": float(n), "accumulated_index": idx}),
        ]

    return judge


_ONLINE_CLAIM = ("Section 3.2: starting with lambda = 0 the dual control (3.6) first identifies; the on-line test "
                 "{test} switches lambda to 1 (control); the model output converges to the plant output and the "
                 "plant output is regulated to zero (the process ends when y_p(k)^2 < delta).")

for _fig, _test, _cap, _txt in (
        ("fig3.3", "prediction-error",
         "Fig. 3.3 Comparison of the plant output and the model output of the dual adaptive control, by using "
         "|y_p(k) - y_hat_p(k)|^2 < 1e-7 to turn on control.", "[y_p(k) - y_m(k)]^2 < 1e-7"),
        ("fig3.4", "parameter-change",
         "Fig. 3.4 Comparison of the plant output and the model output of the dual adaptive control, by using "
         "||theta_hat(k+1) - theta_hat(k)||^2 < 1e-7 to turn on control.",
         "||theta_hat(k) - theta_hat(k-1)||^2 < 1e-7")):
    _label = f"dual (3.6), on-line test {_test}"
    register(Experiment(
        id=_fig, caption=_cap, section="3.2", claim=_ONLINE_CLAIM.format(test=_txt),
        params=dict(S32_PARAMS, online_test=_test),
        notes=dict(S32_NOTES, online_test=f"stated: the test of the caption ({_txt}); 'prediction-error' compares "
                                          "y_p with the model output y_m (step iv)"),
        build=(lambda p, _l=_label: {_l: _dual_pm(p, p["online_test"])}),
        judge=_judge_online(_label), plot=_plot(("model", "input", "lam")),
        requires={"controllers": ["dual-plant-model"], "estimators": ["rls"]},
        styles={_label: "-"}, chapter=3),
        f"Reproduces Fig. {_fig[3:]}: plant vs model output of the section 3.2 dual control, on-line test {_test}.")


# Fig. 3.5 and its table
THESIS_DUAL, THESIS_STR = 471.5, 758.1
F35_DUAL = "dual control (3.6)"
F35_STR = "STR (3.7), deterministic"

F35_GRID = {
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
    base = dict(p, y_init=y_init, u_init=u_init)
    str_batch = run_config(dict(_s32(base, "str"), runs=R))
    str_runs = [str_batch.run(i) for i in range(R)]
    rows = []
    for test, minit in itertools.product(grid["online_test"], grid["model_init"]):
        cfg = dict(_dual_pm(dict(base, model_init=minit), test), runs=R)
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


def _judge_35(p, runs, data):
    d, s = runs[F35_DUAL], runs[F35_STR]
    D, nd = accumulated_index(d, p["delta"], p["stop_rule"])
    S, ns = accumulated_index(s, p["delta"], p["stop_rule"])
    search = data["search"]
    c = search["closest"]
    first = int(p["first_steps"])
    return [
        compare("accumulated index: dual < STR (thesis 471.5 < 758.1)", D, "<", S, dual=D, str=S,
                dual_steps=nd, str_steps=ns, thesis_dual=THESIS_DUAL, thesis_str=THESIS_STR),
        compare(f"larger transient of dual in the first {first} steps: max|y_p| dual > STR",
                float(np.max(np.abs(d.series["y"][:first]))), ">", float(np.max(np.abs(s.series["y"][:first])))),
        compare(f"closest grid configuration within {p['close_tolerance']:.0%} of both thesis numbers",
                c["distance"], "<=", p["close_tolerance"], closest_dual=c["dual_index"],
                closest_str=c["str_index"], closest_config={k: c[k] for k in ("y0", "y_minus1", "u_minus1",
                                                                              "online_test", "model_init",
                                                                              "stop_rule")}),
    ]


def _plot_35(outcome, path):
    plt = pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(8, 6.2))
    p = outcome.params
    for label, ls in ((F35_DUAL, "-"), (F35_STR, ":")):
        r = outcome.runs[label]
        n = stop_index(r.series["y"], p["delta"], p["stop_rule"])
        idx = float(np.sum(r.series["y"][:n] ** 2))
        axes[0].plot(r.series["k"][:n], r.series["y"][:n], ls, lw=1.2, label=f"{label}: sum y_p^2 = {idx:.1f}")
    axes[0].set_xlabel("k")
    axes[0].set_ylabel("plant output y_p(k)")
    axes[0].legend(fontsize=7)
    axes[0].grid(alpha=0.3)
    rows = outcome.data["search"]["rows"]
    for rule, mk in (("delta", "o"), ("horizon", "x")):
        sel = [r for r in rows if r["stop_rule"] == rule]
        axes[1].loglog([r["str_index"] for r in sel], [r["dual_index"] for r in sel], mk, ms=3, alpha=0.6,
                       label=f"grid, stop rule {rule}")
    axes[1].loglog([THESIS_STR], [THESIS_DUAL], "r*", ms=12, label="thesis (758.1, 471.5)")
    lim = [min(r["str_index"] for r in rows) * 0.5, max(max(r["dual_index"], r["str_index"]) for r in rows) * 2]
    axes[1].loglog(lim, lim, color="0.5", lw=0.7, label="dual = STR")
    axes[1].set_xlabel("STR accumulated index")
    axes[1].set_ylabel("dual accumulated index")
    axes[1].legend(fontsize=7)
    axes[1].grid(alpha=0.3)
    fig.suptitle("fig3.5: dual control (solid) vs STR (dotted), and the search of unstated initial states",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=72)
    plt.close(fig)


register(Experiment(
    id="fig3.5", caption="Fig. 3.5 The comparison between the dual control and self-tuning regulator used by "
                         "Johnson and his co-workers, the solid line represents the dual control and dot line "
                         "stands for the STR (deterministic); accumulated performance index (sum y_p(k)^2): dual "
                         "471.5, STR 758.1.",
    section="3.2",
    claim="In the first 10 steps the transient response of dual control is larger than that of the self-tuning "
          "regulator, but the total cost is less: sum y_p(k)^2 = 471.5 (dual) vs 758.1 (STR).",
    params=dict(S32_PARAMS, online_test="prediction-error", first_steps=10, close_tolerance=0.10),
    notes=dict(S32_NOTES,
               online_test="assumed: Fig. 3.5 does not say which on-line test; step iv)'s [y_p - y_m]^2 < eps "
                           "(the search tries all three)",
               first_steps="stated: 'in the first 10 steps'",
               close_tolerance="assumed: a grid configuration 'reproduces' the table when both indices are "
                               "within 10%"),
    build=_build_35, compute=_compute_35, judge=_judge_35, plot=_plot_35,
    requires={"controllers": ["dual-plant-model", "str"], "estimators": ["rls"]},
    styles={F35_DUAL: "-", F35_STR: ":"}, chapter=3),
    "Reproduces Fig. 3.5 and its accumulated-index table (dual 471.5 vs STR 758.1), with a search of the "
    "unstated initial state, on-line test and stop rule.")


# ------------------------------------------------------------------ Fig. 3.7 (minmax graphic)
def _minmax_grid(p):
    from dualopt._generated import dual_minmax as mm

    vals = np.array(list(itertools.product(p["sample_b1"], p["sample_free_err"], p["sample_alpha"],
                                           p["sample_lam"], p["sample_M"])), dtype=float)
    b1, fe, al, la, M = (vals[:, i:i + 1] for i in range(5))
    uc = -fe / b1
    span = 4.0 * np.maximum(np.abs(uc), np.sqrt(la / al) ** 0.5 + 1.0)
    t = np.linspace(-1.0, 1.0, int(p["u_points"]))[None, :]
    u = span * t
    vc = mm.vc(u, b1, fe, al, la, M)
    v1 = mm.v1(u, b1, fe, al, la, M)
    return vals, u, vc, v1, uc


def _compute_37(p, runs):
    from dualopt._generated import dual_minmax as mm

    vals, u, vc, v1, uc = _minmax_grid(p)
    worst = np.maximum(vc, v1)
    j = np.argmin(worst, axis=1)
    u_mm = u[np.arange(u.shape[0]), j]
    du = u[:, 1] - u[:, 0]
    never_below = np.any(vc - v1 > 0, axis=1)  # Vc - V1 > 0 somewhere
    # case a: the minmax input is u_c; case b: at a crossing (3.29)
    at_uc = np.abs(u_mm - uc[:, 0]) <= 2 * du
    coeffs = mm.crossing_poly(vals[:, 0], vals[:, 1], vals[:, 2], vals[:, 3], vals[:, 4])
    far_match, n_cross, at_cross = [], [], np.zeros(vals.shape[0], bool)
    for i in range(vals.shape[0]):
        r = np.roots(coeffs[i])
        real = np.sort(r[np.abs(r.imag) < 1e-9 * (1 + np.abs(r.real))].real)
        n_cross.append(real.size)
        if real.size and not at_uc[i]:
            near = real[np.argmin(np.abs(real - u_mm[i]))]
            if abs(near - u_mm[i]) <= 2 * du[i]:  # the minmax input is a crossing (3.29): case b
                at_cross[i] = True
                far = real[np.argmax(np.abs(real))]
                far_match.append(bool(abs(far - u_mm[i]) <= 2 * du[i]))
    far_match = np.array(far_match, bool)
    # the two illustrative panels
    panels = []
    for case in ("a", "b"):
        b1, fe, al, la, M = p[f"panel_{case}"]
        uu = np.linspace(-p["panel_span"], p["panel_span"], 801)
        vcu, v1u = mm.vc(uu, b1, fe, al, la, M), mm.v1(uu, b1, fe, al, la, M)
        r = np.roots(mm.crossing_poly(b1, fe, al, la, M))
        cross = np.sort(r[np.abs(r.imag) < 1e-9].real)
        panels.append({"case": case, "params": [b1, fe, al, la, M], "u": uu, "vc": vcu, "v1": v1u,
                       "crossings": cross, "u_c": -fe / b1, "u_minmax": float(uu[np.argmin(np.maximum(vcu, v1u))])})
    return {"n_samples": int(vals.shape[0]), "n_somewhere_vc_above": int(np.sum(never_below)),
            "n_unconditional_vc_below": int(np.sum(~never_below)),
            "unconditional_below_params": vals[~never_below][:5],
            "n_case_a": int(np.sum(at_uc)), "n_case_b": int(far_match.size),
            "n_case_b_far_crossing": int(np.sum(far_match)),
            "n_minimum_of_v1": int(np.sum(~at_uc & ~at_cross)), "max_abs_u_minmax": float(np.max(np.abs(u_mm))),
            "n_with_crossings": int(np.sum(np.array(n_cross) > 0)), "panels": panels}


def _judge_37(p, runs, data):
    return [
        Check("'the case of unconditional V_c - V_1 < 0 never occurs' (sampled parameter grid)",
              data["n_unconditional_vc_below"] == 0,
              {"samples": data["n_samples"], "unconditional_below": data["n_unconditional_vc_below"],
               "examples_b1_eps_alpha_lam_M": data["unconditional_below_params"]},
              "V_c - V_1 -> (b1^2 - alpha) u^2, so alpha > b1^2 gives V_c < V_1 for all u when the crossing "
              "quartic has no real root"),
        Check("'using the minmax principle, the control law is finite'", bool(np.isfinite(
            data["max_abs_u_minmax"])), {"max_abs_u_minmax": data["max_abs_u_minmax"]}),
        Check("case b: the minmax input is the crossing further from the origin",
              data["n_case_b"] > 0 and data["n_case_b_far_crossing"] == data["n_case_b"],
              {"case_b_samples": data["n_case_b"], "far_crossing": data["n_case_b_far_crossing"],
               "minimiser_is_min_of_V1": data["n_minimum_of_v1"]}),
        Check("case a (u_c is the best choice) occurs", data["n_case_a"] > 0, {"case_a_samples": data["n_case_a"]},
              "V_c(u_c) = 0 < V_1(u_c) whenever lambda > 0, so max(V_c, V_1) is not minimised at u_c"),
    ]


def _plot_37(outcome, path):
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.8))
    for ax, pan in zip(axes, outcome.data["panels"]):
        ax.plot(pan["u"], pan["vc"], "-", label="V_c(u) (3.15)")
        ax.plot(pan["u"], pan["v1"], "--", label="V_1(u) = alpha u^2 + lam/(M+u^2)")
        ax.axvline(pan["u_c"], color="0.5", lw=0.7, ls=":", label=f"u_c = {pan['u_c']:.3g}")
        for c in pan["crossings"]:
            ax.plot([c], [np.interp(c, pan["u"], pan["vc"])], "ko", ms=4)
        ax.axvline(pan["u_minmax"], color="C3", lw=0.9, label=f"minmax u = {pan['u_minmax']:.3g}")
        top = max(np.interp(pan["u_minmax"], pan["u"], pan["vc"]) * 4, 1.0)
        ax.set_ylim(0, top)
        b1, fe, al, la, M = pan["params"]
        ax.set_title(f"Fig. 3.7{pan['case']}: b1={b1:g}, eps={fe:g}, alpha={al:g}, lam={la:g}, M={M:g}", fontsize=8)
        ax.set_xlabel("u(k-1)")
        ax.set_ylabel("cost")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=72)
    plt.close(fig)


register(Experiment(
    id="fig3.7", caption="Fig. 3.7a The case of V_c(k) - V_1(k) > 0, u_c is the best choice; Fig. 3.7b The case of "
                         "V_c(k) - V_1(k) = 0, u(k-1) is selected from the two intersections of V_c(k) and V_1(k), "
                         "the one which is further from origin is the best choice.",
    section="3.4 b",
    claim="With the minmax principle (3.26)-(3.29): when V_c - V_1 > 0 the best input is u_c (3.7a); otherwise it is "
          "the intersection of V_c and V_1 further from the origin (3.7b); the case of unconditional V_c - V_1 < 0 "
          "never occurs, and the control law is finite.",
    params={"sample_b1": [0.2, 0.5, 1.0, 2.0], "sample_free_err": [-2.0, -0.5, 0.5, 2.0],
            "sample_alpha": [0.01, 0.1, 1.0], "sample_lam": [0.1, 1.0, 10.0], "sample_M": [1.0, 2.0, 5.0],
            "u_points": 4001, "panel_a": [1.0, -2.0, 0.1, 0.5, 1.0], "panel_b": [1.0, -0.5, 0.1, 1.0, 1.0],
            "panel_span": 3.0},
    notes={"sample_b1": "assumed: sampled grid of b1_hat (the figure is a sketch, no numbers)",
           "sample_free_err": "assumed: sampled grid of C_hat'z - y*", "sample_alpha": "assumed: sampled alpha",
           "sample_lam": "assumed: sampled scale of the identification term (lam = 1 in (3.26))",
           "sample_M": "assumed: sampled M = 1 + z'z",
           "u_points": "assumed: resolution of the u grid on which max(V_c, V_1) is minimised",
           "panel_a": "assumed: [b1, eps, alpha, lam, M] of the left panel",
           "panel_b": "assumed: [b1, eps, alpha, lam, M] of the right panel",
           "panel_span": "assumed: u range of the panels"},
    compute=_compute_37, judge=_judge_37, plot=_plot_37, chapter=3),
    "Reproduces Fig. 3.7 (a, b): the minmax graphic, V_c and V_1 against u, from the generated minmax functions.")
