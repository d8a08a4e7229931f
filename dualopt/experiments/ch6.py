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
    Experiment,
    compare,
    max_abs_error,
    mean_param_error,
    param_error_at,
    plot_closed_loop,
    register,
    tracking_sse,
)
from dualopt.experiments.ch4 import judge_locus, plot_locus, root_locus


# ------------------------------------------------------------------ Figs. 6.1, 6.2
def _locus_experiment(fig, case, caption, ratio):
    def compute(p, runs):
        from dualopt._generated import dual_pole_placement as dpp

        gains = np.logspace(np.log10(p["gain_min"]), np.log10(p["gain_max"]), int(p["gain_points"]))
        return root_locus(dpp.quintic, dpp.bounds, dpp.cost, {"s1": p["s1"], "s0": p["s0"], "M": p["M"]},
                          p["lam_over_alpha"], gains)

    params = {"case": case, "s1": 0.5, "s0": -1.0, "M": 2.0, "lam_over_alpha": ratio, "gain_min": 1e-3,
              "gain_max": 1e3, "gain_points": 121}
    notes = {"case": f"stated: case {'one (6.16)' if case == 1 else 'two (6.19)'}",
             "s1": "assumed: s1 = p0_hat b1_hat + q0_hat > 0 (the figure is a sketch)",
             "s0": "assumed: offset of the affine part of (6.4') (u_c = 2)", "M": "assumed: M = 1 + z'z",
             "lam_over_alpha": f"assumed: lambda/alpha = {ratio:g}, sqrt {'<' if case == 1 else '>'} M",
             "gain_min": "assumed: smallest locus gain alpha", "gain_max": "assumed: largest locus gain alpha",
             "gain_points": "assumed: number of gains (log grid)"}
    return Experiment(
        id=fig, caption=caption, section="6.3, Lemma 1",
        claim="From the root loci of (6.12): there is one and only one real solution of (6.8) between u_c (6.14) "
              "and u_1 (6.16)/(6.19), and values closer to u_c give smaller V.",
        params=params, notes=notes, compute=compute, judge=judge_locus,
        plot=lambda o, path: plot_locus(o, path, f"{fig}: root locus of (6.12), case {case}; colour = log10 alpha"),
        chapter=6)


register(_locus_experiment("fig6.1", 1, "Fig. 6.1 The root locus for case one in (6.16).", 1.0),
         "Reproduces Fig. 6.1: root locus of (6.12), case one (6.16), u_c and u_l marked.")
register(_locus_experiment("fig6.2", 2, "Fig. 6.2 The root locus for case two in (6.19).", 100.0),
         "Reproduces Fig. 6.2: root locus of (6.12), case two (6.19), u_c and u_l marked.")


# ------------------------------------------------------------------ section 6.4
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
    "schedule": "6.37",
    "y_init": [0.0, 0.0],
    "u_init": [0.0],
    "steps": 400,
    "noise_std": 0.0,
    "transient_end": 50,
    "settle_tol": 0.05,
}
NOTES = {
    "plant": "stated: (6.36), poles 1.1 and 0.9, zeros 0 and -2 (nonminimum phase)",
    "estimator": "stated: projection (6.6)",
    "theta0": "stated: Table 1 initial values a1 = 1.0, a2 = -0.5, b1 = 0.1, b2 = 0.2",
    "a_star": "stated: A* = 1",
    "reference": "assumed: 'a unit squared pulse for each 50 steps' read as y* = 1 for 50 steps, 0 for 50 steps",
    "rho": "stated: alpha(k-1) = |e(k-1)| ... (6.37), i.e. gain 1; the printed exponent +2 of (1 + z'z) is read "
           "as -2 (6.21) by the controller's '6.37' schedule",
    "K": "assumed: K of lambda(k-1) = K |e(k-1)| for Figs. 6.3/6.4 ('a proper selection') is not stated: K = 1",
    "schedule": "stated: weights (6.37)",
    "y_init": "assumed: y(0) = y(-1) = 0",
    "u_init": "assumed: u(-1) = 0",
    "steps": "assumed: horizon 400",
    "noise_std": "assumed: deterministic",
    "transient_end": "assumed: 'at the beginning of the simulation' = k <= 50 (the first pulse)",
    "settle_tol": "assumed: settled once |y(k) - y_ideal(k)| <= 0.05 for good, y_ideal = pole placement with the "
                  "true parameters",
}


def _dual_label(K):
    return f"dual pole placement (6.8), K={K:g}"


def _base(p):
    return {"plant": p["plant"], "estimator": p["estimator"], "theta0": p["theta0"], "reference": p["reference"],
            "y_init": p["y_init"], "u_init": p["u_init"], "steps": p["steps"], "noise_std": p["noise_std"],
            "plant_options": _plant_options(p)}


def _plant_options(p):
    if p.get("gain_change_k") is None:
        return {}
    from dualopt.registry import PLANTS

    plant = PLANTS[p["plant"]]()
    g = float(p["gain_factor"])
    return {"schedule_override": [(int(p["gain_change_k"]) + 1, plant.a.tolist(), (g * plant.b).tolist())]}


def _dual_cfg(p, K):
    return dict(_base(p), controller="dual-pole-placement", alpha=p["rho"], lam=K,
                controller_options={"schedule": p["schedule"], "a_star": p["a_star"]})


def _pp_cfg(p):
    return dict(_base(p), controller="pole-placement", controller_options={"a_star": p["a_star"]})


def _ideal_cfg(p):
    from dualopt.registry import PLANTS

    theta = PLANTS[p["plant"]]().theta.tolist()
    return dict(_pp_cfg(p), theta0=theta)


def settle_k(res, ideal, tol: float, k_to: int) -> float:
    """First k after which |y(k) - y_ideal(k)| <= tol up to k_to (nan if it never settles)."""
    n = min(res.series["y"].size, ideal.series["y"].size)
    k = res.series["k"][:n]
    sel = k <= k_to
    bad = np.flatnonzero(np.abs(res.series["y"][:n][sel] - ideal.series["y"][:n][sel]) > tol)
    if bad.size == 0:
        return 1.0
    return float(k[sel][bad[-1]] + 1) if bad[-1] + 1 < np.sum(sel) else float("nan")


def _build_63(p):
    return {_dual_label(p["K"]): _dual_cfg(p, p["K"]), PP: _pp_cfg(p), IDEAL: _ideal_cfg(p)}


def _judge_63(p, runs, data):
    d, c = runs[_dual_label(p["K"])], runs[PP]
    t = int(p["transient_end"])
    return [
        compare(f"bigger transient at the beginning: max|y - y*| for k <= {t}, dual > conventional",
                max_abs_error(d, 1, t), ">", max_abs_error(c, 1, t)),
        compare(f"better parameter estimate at the beginning: |theta_hat - theta| at k = {t}, dual < conventional",
                param_error_at(d, t), "<", param_error_at(c, t)),
        compare(f"tracking improved after the transient: SSE for k > {t}, dual < conventional",
                tracking_sse(d, t + 1), "<", tracking_sse(c, t + 1)),
        compare("parameter estimation improved: final |theta_hat - theta|, dual < conventional",
                d.metrics["final_param_error"], "<", c.metrics["final_param_error"]),
    ]


def _judge_64(p, runs, data):
    d, c = runs[_dual_label(p["K"])], runs[PP]
    t = int(p["transient_end"])
    return [
        compare(f"|theta_hat - theta| at k = {t}: dual < conventional", param_error_at(d, t), "<",
                param_error_at(c, t)),
        compare("mean |theta_hat - theta|: dual < conventional", mean_param_error(d), "<", mean_param_error(c)),
        compare("final |theta_hat - theta|: dual < conventional", d.metrics["final_param_error"], "<",
                c.metrics["final_param_error"]),
    ]


STYLES_63 = {PP: ":", IDEAL: "--"}
REQ = {"controllers": ["dual-pole-placement", "pole-placement"], "estimators": ["projection"]}
CLAIM_63 = ("For a proper selection of alpha and lambda, at the beginning of the simulation the dual control "
            "algorithm yields a bigger transient response than the conventional algorithm, but it attains a better "
            "parameter estimate; after the initial transient both the tracking response and parameter estimation "
            "are improved.")


def _exp63(fig, caption, judge, panels, doc):
    params = dict(PARAMS, line_styles="solid = dual, dotted = conventional")
    notes = dict(NOTES, line_styles="assumed: the text names no styles in chapter 6")
    register(Experiment(
        id=fig, caption=caption, section="6.4 i)", claim=CLAIM_63, params=params, notes=notes, build=_build_63,
        judge=judge, plot=lambda o, path: plot_closed_loop(o, path, panels=panels,
                                                           params_of=[_dual_label(o.params["K"]), PP]),
        requires=REQ, styles={**STYLES_63, _dual_label(PARAMS["K"]): "-"}, chapter=6), doc)


_exp63("fig6.3", "Fig. 6.3 The comparison of the system outputs between the dual adaptive control and the "
                 "conventional pole-placement control for a nonminimum system.", _judge_63, ("output", "input"),
       "Reproduces Fig. 6.3: outputs of dual vs conventional adaptive pole placement on (6.36).")
_exp63("fig6.4", "Fig. 6.4 The comparison of the parameter estimation between the dual adaptive control and the "
                 "conventional pole-placement control for a nonminimum system.", _judge_64, ("params", "error"),
       "Reproduces Fig. 6.4: parameter estimates of dual vs conventional adaptive pole placement on (6.36).")


# Figs. 6.5 / 6.6: gain change at k = 230 and different K
P65 = dict(PARAMS, K_values=[1.0, 100.0], gain_change_k=230, gain_factor=2.0)
P65.pop("K")
N65 = dict(NOTES, K_values="assumed: 'different selection of K': K = 1 (as Fig. 6.3) and a 'very large' K = 100",
           gain_change_k="stated: the system gain changes at k = 230 (from y(231) on)",
           gain_factor="assumed: the change is not given; b1, b2 are multiplied by 2 (gain x 2)")
N65.pop("K")


def _build_65(p):
    out = {_dual_label(K): _dual_cfg(p, K) for K in p["K_values"]}
    out[PP] = _pp_cfg(p)
    out[IDEAL] = _ideal_cfg(p)
    return out


def _judge_65(p, runs, data):
    Kbig = max(p["K_values"])
    d, c, ideal = runs[_dual_label(Kbig)], runs[PP], runs[IDEAL]
    t = int(p["transient_end"])
    kc = int(p["gain_change_k"])
    sd = settle_k(d, ideal, p["settle_tol"], kc)
    sc = settle_k(c, ideal, p["settle_tol"], kc)
    return [
        compare(f"very large K (K={Kbig:g}): larger transient, max|y - y*| for k <= {t} > conventional",
                max_abs_error(d, 1, t), ">", max_abs_error(c, 1, t)),
        compare(f"K={Kbig:g} takes longer to settle (k after which |y - y_ideal| <= {p['settle_tol']:g}, "
                f"up to k = {kc}; nan = never)", sd if np.isfinite(sd) else np.inf, ">",
                sc if np.isfinite(sc) else np.inf, settle_dual=sd, settle_conventional=sc),
    ]


def _judge_66(p, runs, data):
    Kbig = max(p["K_values"])
    d, c = runs[_dual_label(Kbig)], runs[PP]
    kc = int(p["gain_change_k"])
    return [
        compare(f"K={Kbig:g} later achieves good estimates: |theta_hat - theta| at k = {kc}, dual < conventional",
                param_error_at(d, kc), "<", param_error_at(c, kc)),
        compare(f"K={Kbig:g}: final |theta_hat - theta| (after the change), dual < conventional",
                d.metrics["final_param_error"], "<", c.metrics["final_param_error"]),
    ]


def _styles65():
    st = {PP: ":", IDEAL: "--"}
    for K, ls in zip(P65["K_values"], ("-", "-.")):
        st[_dual_label(K)] = ls
    return st


CLAIM_65 = ("The dual control with a very large value of K generates a larger transient response and also takes a "
            "longer time to settle down (Fig. 6.5); later it achieves good parameter estimates (Fig. 6.6).")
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
        id=_fig, caption=_cap, section="6.4 ii)", claim=CLAIM_65,
        params=dict(P65, line_styles="solid/point-dash = dual (K small/large), dotted = conventional"),
        notes=dict(N65, line_styles="assumed: the text names no styles in chapter 6"),
        build=_build_65, judge=_judge,
        plot=(lambda o, path, _p=_panels: plot_closed_loop(
            o, path, panels=_p, params_of=[_dual_label(max(o.params["K_values"])), PP])),
        requires=REQ, styles=_styles65(), chapter=6), _doc)

