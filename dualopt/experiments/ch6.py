"""Chapter 6 experiments: root loci of (6.12) (Figs. 6.1, 6.2) and section 6.4 (Figs. 6.3-6.6).

Reproduces Fig. 6.1 and Fig. 6.2 (root loci of (6.12) for the cases (6.16)
and (6.19), from ``dualopt._generated.dual_pole_placement``), and Figs.
6.3-6.6: dual adaptive pole placement (``dual-pole-placement``, weights
(6.37)) against conventional adaptive pole placement (``pole-placement``) on
the nonminimum-phase plant (6.36), projection estimator, Table 1 initial
values, A* = 1; Figs. 6.5/6.6 with a gain change at k = 230.
"""

from __future__ import annotations

import numpy as np

from dualopt.experiments.base import (
    RESOLUTION_NOTE,
    RESOLUTION_RANGE,
    Experiment,
    compare,
    first_k_below,
    fraction_check,
    max_abs_error,
    mean_param_error,
    param_error_at,
    plot_closed_loop,
    register,
    settle_compare,
    tracking_sse,
    visible_compare,
)
from dualopt.experiments.ch4 import judge_locus, locus_ranges, plot_locus, root_locus


# ------------------------------------------------------------------ Figs. 6.1, 6.2
def _locus_experiment(fig, case, caption, ratio):
    def compute(p, runs):
        from dualopt._generated import dual_pole_placement as dpp

        lo, hi, n = p["gains"]
        gains = np.logspace(np.log10(lo), np.log10(hi), int(n))
        data = root_locus(dpp.quintic, dpp.bounds, dpp.cost, {"s1": p["s1"], "s0": p["s0"], "M": p["M"]},
                          p["lam_over_alpha"], gains)
        roots = np.asarray(data["roots_real"]) + 1j * np.asarray(data["roots_imag"])
        args = {"s1": p["s1"], "s0": p["s0"], "M": p["M"]}
        closest = []
        for i, r in enumerate(roots):
            real = r[np.abs(r.imag) < 1e-7 * (1 + np.abs(r.real))].real
            K = gains[i]
            h = 1e-6 * (1 + np.abs(real))
            v = [dpp.cost(real + d, **args, alpha=K, lam=K * p["lam_over_alpha"]) for d in (-h, 0.0, h)]
            minima = real[(v[0] > v[1]) & (v[2] > v[1])]  # the candidates for u(k-1): local minima of V
            nearest = minima[np.argmin(np.abs(minima - data["u_c"]))] if minima.size else np.nan
            closest.append(bool(abs(nearest - data["minimiser"][i]) <= 1e-9 * (1 + abs(data["minimiser"][i]))))
        data["minimiser_closest_to_u_c"] = np.array(closest)
        return data

    def judge(p, runs, data):
        checks = judge_locus(("the optimal control law which is calculated from (6.8), is always bounded by u_c and "
                              "u_1", "there is only one real solution which is bounded by u_c and u_1"))(p, runs, data)
        close = np.asarray(data["minimiser_closest_to_u_c"])
        checks.insert(2, fraction_check("gains where the local minimum of V closest to u_c is its global minimiser",
                                        int(close.sum()), int(close.size),
                                        phrase="values of u(k-1) closer to u_c will give smaller values of the total "
                                               "performance index V(k)"))
        return checks

    params = {"case": case, "s1": 0.5, "s0": -1.0, "M": 2.0, "lam_over_alpha": ratio, "gains": [1e-3, 1e3, 121]}
    notes = {"case": f"stated: case {'one (6.16), (1 + Z^T Z) > sqrt(lambda/alpha)' if case == 1 else 'two (6.19), (1 + Z^T Z) < sqrt(lambda/alpha)'}",
             "s1": "assumed: s1 = p0_hat b1_hat + q0_hat > 0 (the figure is a sketch)",
             "s0": "assumed: offset of the affine part of (6.4') (u_c = -s0/s1)", "M": "assumed: M = 1 + z'z",
             "lam_over_alpha": f"assumed: lambda/alpha, sqrt {'<' if case == 1 else '>'} M",
             "gains": "assumed: [smallest, largest, number] of the locus gains alpha (log grid)"}
    ranges = locus_ranges(case, 2.0)
    ranges.pop("b1")
    ranges.pop("free_err")
    ranges["s1"] = ([0.25, 0.5, 1.0], "s1 > 0 (A.3) a factor 2 either side of the default")
    ranges["s0"] = ([-2.0, -1.0, 1.0], "offsets of either sign (u_c of either sign)")
    return Experiment(
        id=fig, caption=caption, section="6.3", location="Lemma 1 and the conclusion after Figs. 6.1, 6.2",
        claim="Lemma 1: With the assumptions A.1 - A.3, the optimal control law which is calculated from (6.8), is "
              "always bounded by u_c and u_1, and there is only one real solution which is bounded by u_c and u_1. "
              "... values of u(k-1) closer to u_c will give smaller values of the total performance index V(k).",
        params=params, notes=notes, ranges=ranges, compute=compute, judge=judge,
        plot=lambda o, path: plot_locus(o, path, f"{fig}: {caption} Root locus of (6.12); colour = log10 alpha."),
        chapter=6)


register(_locus_experiment("fig6.1", 1, "Fig. 6.1 The root locus for case one in (6.16).", 1.0),
         "Reproduces Fig. 6.1: root locus of (6.12), case one (6.16), u_c and u_l marked.")
register(_locus_experiment("fig6.2", 2, "Fig. 6.2 The root locus for case two in (6.19).", 100.0),
         "Reproduces Fig. 6.2: root locus of (6.12), case two (6.19), u_c and u_l marked.")


# ------------------------------------------------------------------ section 6.4
#: reading of the exponent in (6.37) -> the weights schedule (dualopt.weights) that implements it
ALPHA_READINGS = {"decaying, as (6.21)": "6.37", "growing, as printed": "6.37-printed"}
PP = "conventional pole placement"
IDEAL = "pole placement with true theta (reference)"

PARAMS = {
    "plant": "eq6.36",
    "estimator": "projection",
    "theta0": [1.0, -0.5, 0.1, 0.2],
    "a_star": [1.0],
    "reference": "pulse",
    "rho": 1.0,
    "K": 1.0,
    "alpha_reading": "decaying, as (6.21)",
    "y_rest": 0.0,
    "u_minus1": 0.0,
    "steps": 400,
    "noise_std": 0.0,
    "transient_end": 50,
    "resolution": 0.01,
}
NOTES = {
    "plant": "stated: (6.36), 'The system poles are 1.1 and 0.9, and the system zeros are 0.0 and -2.0'",
    "estimator": "stated: 'with the projection parameter estimation algorithm'",
    "theta0": "stated: Table 1 initial values a1 = 1.0, a2 = -0.5, b1 = 0.1, b2 = 0.2",
    "a_star": "stated: 'A*=1'",
    "reference": "assumed: 'y* is a unit squared pulse for each 50 steps': a 0/1 pulse train (50 on, 50 off) or "
                 "the +-1 square wave (3.40) with the same 50-step halves",
    "rho": "stated: alpha(k-1) = |e(k-1)| / [1 + z'z]^-2 (6.37), gain 1 (the exponent: alpha_reading)",
    "K": "assumed: K of lambda(k-1) = K |e(k-1)| for Figs. 6.3/6.4 ('a proper selection') is not stated",
    "alpha_reading": "assumed: the weights are (6.37) (stated), which prints alpha(k-1) = |e(k-1)| / "
                     "[1 + z'z]^-2, a growing alpha that breaks Lemma 3's bound (6.21); read with the exponent of "
                     "(6.21) (decaying) or as printed (growing)",
    "y_rest": "assumed: y(0) = y(-1) are not stated",
    "u_minus1": "assumed: u(-1) is not stated",
    "steps": "assumed: the horizon is not stated",
    "noise_std": "stated: (6.36) has no noise term (deterministic)",
    "transient_end": "assumed: 'at the beginning of the simulation' / 'the initial transient' = k <= this",
    "resolution": RESOLUTION_NOTE,
}
RANGES = {
    "reference": (["pulse", "square-wave"], "the two readings of 'a unit squared pulse for each 50 steps'"),
    "K": ([0.1, 1.0, 10.0], "lambda = K |e|: a decade either side of 1 ('a very large value of K' is Fig. 6.5's)"),
    "y_rest": ([-0.5, 0.0, 0.5], "at rest at zero, or at half the pulse amplitude of either sign"),
    "u_minus1": ([-0.5, 0.0, 0.5], "at rest, or an input of half the pulse amplitude"),
    "steps": ([300, 400, 600], "3 to 6 pulse periods, the gain change at k = 230 inside"),
    "transient_end": ([25, 50, 100], "half the first pulse, the first pulse, the first period"),
    "resolution": RESOLUTION_RANGE,
    "alpha_reading": (list(ALPHA_READINGS), "the two readings of the exponent of (6.37): the corrected one that "
                                           "(6.21) requires, and the printed one"),
}


def _dual_label(K):
    return f"dual pole placement (6.8), K={K:g}"


def _base(p):
    return {"plant": p["plant"], "estimator": p["estimator"], "theta0": p["theta0"], "reference": p["reference"],
            "y_init": [p["y_rest"], p["y_rest"]], "u_init": [p["u_minus1"]], "steps": int(p["steps"]),
            "noise_std": p["noise_std"], "plant_options": _plant_options(p)}


def _plant_options(p):
    if p.get("gain_change_k") is None:
        return {}
    from dualopt.registry import PLANTS

    plant = PLANTS[p["plant"]]()
    g = float(p["gain_factor"])
    return {"schedule_override": [(_last_before_change(p) + 1, plant.a.tolist(), (g * plant.b).tolist())]}


def _last_before_change(p) -> int:
    """The last k whose output y(k) the old gain produces (230 or 229, by ``change_reading``)."""
    return int(p["gain_change_k"]) + CHANGE_READINGS[p["change_reading"]] - 1


def _dual_cfg(p, K):
    return dict(_base(p), controller="dual-pole-placement", alpha=p["rho"], lam=K,
                controller_options={"schedule": ALPHA_READINGS[p["alpha_reading"]], "a_star": p["a_star"]})


def _pp_cfg(p):
    return dict(_base(p), controller="pole-placement", controller_options={"a_star": p["a_star"]})


def _ideal_cfg(p):
    from dualopt.registry import PLANTS

    theta = PLANTS[p["plant"]]().theta.tolist()
    return dict(_pp_cfg(p), theta0=theta)


def settle_k(res, ideal, tol: float, k_to: int) -> float:
    """First k after which |y(k) - y_ideal(k)| < tol up to k_to (nan if it never settles)."""
    n = min(res.series["y"].size, ideal.series["y"].size)
    return first_k_below(np.abs(res.series["y"][:n] - ideal.series["y"][:n]), res.series["k"][:n], tol, k_to=k_to)


def _build_63(p):
    return {_dual_label(p["K"]): _dual_cfg(p, p["K"]), PP: _pp_cfg(p)}


P_BIGGER = "at the beginning of the simulation, the dual control algorithm yields a bigger transient response than does the conventional algorithm"
P_BETTER = "but it attains a better parameter estimate"
P_TRACK = "After the initial transient both the tracking response ... are improved"
P_EST = "After the initial transient both ... parameter estimation are improved"


def _floor(p, res) -> float:
    return p["resolution"] * float(np.linalg.norm(np.asarray(p["theta0"]) - res.series["theta_true"][0]))


def _judge_63(p, runs, data):
    d, c = runs[_dual_label(p["K"])], runs[PP]
    t = int(p["transient_end"])
    f = _floor(p, d)
    return [
        compare(f"max|y - y*| for k <= {t}: dual > conventional", max_abs_error(d, 1, t), ">", max_abs_error(c, 1, t),
                phrase=P_BIGGER),
        visible_compare(f"|theta_hat - theta| at k = {t}: dual < conventional", param_error_at(d, t), "<",
                        param_error_at(c, t), f, phrase=P_BETTER),
        compare(f"tracking SSE for k > {t}: dual < conventional", tracking_sse(d, t + 1), "<", tracking_sse(c, t + 1),
                phrase=P_TRACK),
        visible_compare("final |theta_hat - theta|: dual < conventional", d.metrics["final_param_error"], "<",
                        c.metrics["final_param_error"], f, phrase=P_EST),
    ]


def _judge_64(p, runs, data):
    d, c = runs[_dual_label(p["K"])], runs[PP]
    t = int(p["transient_end"])
    f = _floor(p, d)
    return [
        visible_compare(f"|theta_hat - theta| at k = {t}: dual < conventional", param_error_at(d, t), "<",
                        param_error_at(c, t), f, phrase=P_BETTER),
        visible_compare("final |theta_hat - theta|: dual < conventional", d.metrics["final_param_error"], "<",
                        c.metrics["final_param_error"], f, phrase=P_EST),
        compare("extension: mean |theta_hat - theta| over the horizon: dual < conventional", mean_param_error(d), "<",
                mean_param_error(c), extension=True),
    ]


REQ = {"controllers": ["dual-pole-placement", "pole-placement"], "estimators": ["projection"]}
CLAIM_63 = ("i) For a proper selection of α and λ (Fig. 6.3 and 6.4), at the beginning of the simulation, "
            "the dual control algorithm yields a bigger transient response than does the conventional algorithm, but "
            "it attains a better parameter estimate. After the initial transient both the tracking response and "
            "parameter estimation are improved.")
LOC_64 = "observation i) after (6.37)"


def _exp63(fig, caption, judge, panels, doc):
    register(Experiment(
        id=fig, caption=caption, section="6.4", location=LOC_64, claim=CLAIM_63, params=dict(PARAMS),
        notes=dict(NOTES), ranges=dict(RANGES), build=_build_63, judge=judge,
        plot=lambda o, path: plot_closed_loop(o, path, panels=panels), requires=REQ, chapter=6), doc)


_exp63("fig6.3", "Fig. 6.3 The comparison of the system outputs between the dual adaptive control and the "
                 "conventional pole-placement control for a nonminimum system.", _judge_63, ("output", "input"),
       "Reproduces Fig. 6.3: outputs of dual vs conventional adaptive pole placement on (6.36).")
_exp63("fig6.4", "Fig. 6.4 The comparison of the parameter estimation between the dual adaptive control and the "
                 "conventional pole-placement control for a nonminimum system.", _judge_64, ("params", "error"),
       "Reproduces Fig. 6.4: parameter estimates of dual vs conventional adaptive pole placement on (6.36).")


# Figs. 6.5 / 6.6: gain change at k = 230 and different K
#: reading of "the system gain change at k=230" -> offset of the first output y(k) the new gain produces
CHANGE_READINGS = {"from y(231) on": 1, "from y(230) on": 0}
P65 = dict(PARAMS, K_large=100.0, K_small=1.0, gain_change_k=230, change_reading="from y(231) on", gain_factor=2.0,
           compared_with="conventional",
           settle_tol=0.05, good_fraction=0.1, good_reading="absolute")
P65.pop("K")
N65 = dict(NOTES, K_large="assumed: 'a very large value of K' is not given",
           K_small="display: the moderate K of Fig. 6.3 drawn beside it ('different selection of K')",
           gain_change_k="stated: 'with the system gain change at k=230' (which output first: change_reading)",
           change_reading="assumed: 'the system gain change at k=230' does not say whether y(230) or y(231) is the "
                          "first output of the new gain",
           gain_factor="assumed: the size of the gain change is not given; b1, b2 multiplied by it",
           compared_with="assumed: 'a larger transient response ... a longer time to settle' does not say than what: "
                         "the conventional algorithm (as in i)) or the dual control with the moderate K",
           settle_tol="assumed: settled once |y(k) - y_ideal(k)| < this for good up to the gain change (y_ideal = "
                      "pole placement with the true parameters)",
           good_fraction="assumed: 'good parameter estimates' = |theta_hat - theta| below this fraction of its "
                         "initial value (reading 'absolute')",
           good_reading="assumed: 'good parameter estimates' read as absolute (below a fraction of the initial "
                        "error) or, as i) says of Fig. 6.4, better than the conventional algorithm's")
N65.pop("K")
R65 = dict(RANGES, K_large=([30.0, 100.0, 1000.0], "'very large' against K = 1: 1.5 to 3 decades above it"),
           gain_factor=([1.5, 2.0, 3.0], "a gain change a figure shows: +50% to x3"),
           change_reading=(list(CHANGE_READINGS), "both readings of 'at k=230': the convention of (7.30) (a change "
                                                  "at k acts from y(k+1)) and the literal one (from y(k))"),
           compared_with=(["conventional", "small K"], "the two comparisons the sentence can mean"),
           settle_tol=([0.02, 0.05, 0.1], "2% to 10% of the unit pulse"),
           good_fraction=([0.05, 0.1, 0.2], "an error reduction a plot shows as 'good': to 5%-20% of the initial"),
           good_reading=(["absolute", "better than conventional"], "the two readings of 'good' in ii)"))
R65.pop("K")
R65["steps"] = ([300, 400, 600], "the gain change at k = 230 inside, 70 to 370 steps after it")


def _build_65(p):
    return {_dual_label(p["K_large"]): _dual_cfg(p, p["K_large"]), _dual_label(p["K_small"]): _dual_cfg(p, p["K_small"]),
            PP: _pp_cfg(p), IDEAL: _ideal_cfg(p)}


def _judge_65(p, runs, data):
    d, ideal = runs[_dual_label(p["K_large"])], runs[IDEAL]
    other = runs[PP] if p["compared_with"] == "conventional" else runs[_dual_label(p["K_small"])]
    t = int(p["transient_end"])
    kc = _last_before_change(p)
    sd = settle_k(d, ideal, p["settle_tol"], kc)
    so = settle_k(other, ideal, p["settle_tol"], kc)
    return [
        compare(f"max|y - y*| for k <= {t}: K={p['K_large']:g} > {p['compared_with']}", max_abs_error(d, 1, t), ">",
                max_abs_error(other, 1, t), phrase="The dual control with a very large value of K generates a larger "
                                                   "transient response"),
        settle_compare(f"k after which |y - y_ideal| < {p['settle_tol']:g} up to k = {kc}: K={p['K_large']:g} > "
                       f"{p['compared_with']}", sd, ">", so, window=f"by k = {kc} (the gain change)",
                       phrase="and also takes a longer time to settle down", k_apart=p["resolution"] * int(p["steps"])),
    ]


def _judge_66(p, runs, data):
    d, c = runs[_dual_label(p["K_large"])], runs[PP]
    kc = _last_before_change(p)
    good = p["good_fraction"] * float(np.linalg.norm(np.asarray(p["theta0"]) - d.series["theta_true"][0]))
    phrase = "Later it achieves good parameter estimates"
    absolute = [
        compare(f"|theta_hat - theta| at k = {kc} (before the change) <= {p['good_fraction']:g} x initial",
                param_error_at(d, kc), "<=", good),
        compare(f"final |theta_hat - theta| (after the change) <= {p['good_fraction']:g} x initial",
                d.metrics["final_param_error"], "<=", good),
    ]
    f = _floor(p, d)
    relative = [
        visible_compare(f"|theta_hat - theta| at k = {kc}: K={p['K_large']:g} < conventional",
                        param_error_at(d, kc), "<", param_error_at(c, kc), f),
        visible_compare(f"final |theta_hat - theta|: K={p['K_large']:g} < conventional",
                        d.metrics["final_param_error"], "<", c.metrics["final_param_error"], f),
    ]
    used, other = (absolute, relative) if p["good_reading"] == "absolute" else (relative, absolute)
    for chk in used:
        chk.phrase = phrase
    for chk in other:
        chk.extension, chk.name = True, f"extension (the other reading of 'good'): {chk.name}"
    return used + other


CLAIM_65 = ("ii) The dual control with a very large value of K generates a larger transient response and also takes "
            "a longer time to settle down (Fig. 6.5). Later it achieves good parameter estimates (Fig. 6.6).")
for _fig, _cap, _judge, _panels, _doc in (
        ("fig6.5", "Fig. 6.5 The comparison of the system outputs between the dual adaptive control and the "
                   "conventional pole-placement control for the same system as above with the system gain change "
                   "at k=230.", _judge_65, ("output", "input"),
         "Reproduces Fig. 6.5: outputs for different K with a gain change at k = 230."),
        ("fig6.6", "Fig. 6.6 The comparison of the estimated parameters between the dual adaptive control and the "
                   "conventional pole-placement control for the same system as above with the system gain change "
                   "at k=230.", _judge_66, ("params", "error"),
         "Reproduces Fig. 6.6: parameter estimates for different K with a gain change at k = 230.")):
    register(Experiment(
        id=_fig, caption=_cap, section="6.4", location="observation ii) after (6.37)", claim=CLAIM_65,
        params=dict(P65), notes=dict(N65), ranges=dict(R65), build=_build_65, judge=_judge,
        plot=(lambda o, path, _p=_panels: plot_closed_loop(
            o, path, panels=_p, params_of=[_dual_label(o.params["K_large"]), PP])),
        requires=REQ, chapter=6), _doc)
