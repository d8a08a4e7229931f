"""Research extensions of section 8.2: multistep horizons and noisy plants.

Not figures of the thesis: section 8.2 names them as open extensions. Two
kinds of entries are registered here:

``ext-horizon-eq3.37``, ``ext-horizon-eq5.19``, ``ext-horizon-eq6.36``, ``ext-horizon-eq6.36-gain``
    ``dual-horizon`` (:mod:`dualopt.controllers.horizon`) with N = 1, 2, 5, 10
    on (3.37), (5.19), (6.36) and (6.36) with a gain change at k = 230:
    sum of squared tracking error, parameter error over time, IPOPT time per
    step. "The combined performance index may be extended from one step to
    multistep. That may approach the case of optimal adaptive control" (8.2).
``ext-montecarlo``
    "dual-adaptive control of processes with external disturbance inputs and
    measurement noise" (8.2): every controller of :data:`MC_CONTROLLERS`,
    ``runs`` noise realisations at three noise levels on (3.37) and (5.19);
    mean, spread and divergence rate of the metrics, a table and a box plot.

The Monte Carlo core (:func:`montecarlo_cells`, :func:`run_montecarlo`,
:func:`summarise`, :func:`markdown_table`, :func:`plot_box`) is plain
functions so scripts and sweeps can use it without the experiment registry;
``examples/montecarlo.toml`` is its configuration and
``python -m dualopt.experiments.extensions examples/montecarlo.toml --out DIR``
runs it.

Randomness: the R runs of one (plant, noise level) cell are one batch of
:func:`dualopt.simulate.simulate` with one seed; run r's noise is the r-th
entry of each step's draw, so the R runs have independent noise sequences
and *every controller sees the same R sequences* (common random numbers:
differences between controllers are not sampling noise in the noise).
"""

from __future__ import annotations

import copy
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from dualopt.simulate import run_config

# --------------------------------------------------------------------------- Monte Carlo
#: Controllers of the Monte Carlo study: label -> (controller, options, estimator or None = the plant's).
MC_CONTROLLERS: dict[str, tuple[str, dict, str | None]] = {
    "str": ("str", {}, None),
    "dual-projection": ("dual-projection", {}, "projection"),
    "dual-ls": ("dual-ls", {}, "rls"),
    "dual-horizon N=5": ("dual-horizon", {"horizon": 5, "preview": "square-wave"}, None),
    "cautious": ("cautious", {}, "rls"),
    "padilla": ("padilla", {}, "rls"),
}
#: The estimator of each plant's chapter (used where a law does not need a particular one).
PLANT_ESTIMATOR = {"eq3.37": "projection", "eq5.19": "rls", "eq6.36": "projection"}
#: The reference of each plant's section: (3.40) square wave; (6.36): "a unit squared pulse for each 50 steps".
PLANT_REFERENCE = {"eq3.37": "square-wave", "eq5.19": "square-wave", "eq6.36": "pulse"}
MC_PLANTS = ("eq3.37", "eq5.19")
MC_NOISE = (0.01, 0.05, 0.2)


def montecarlo_cells(plants=MC_PLANTS, noise_levels=MC_NOISE, controllers=None, runs: int = 200,
                     steps: int = 400, seed: int = 2026, disturbance=0.0) -> list[dict]:
    """One run configuration per (plant, noise level, controller), ``runs`` runs each.

    The seed of a cell depends on (plant, noise level) only, so all
    controllers of a cell see the same noise sequences.

    Returns
    -------
    list of dict
        ``{"plant", "noise_std", "controller", "config"}`` with a
        :class:`dualopt.simulate.RunConfig` dict under ``"config"``.
    """
    controllers = MC_CONTROLLERS if controllers is None else controllers
    cells = []
    for ip, plant in enumerate(plants):
        for inoise, sigma in enumerate(noise_levels):
            if not np.isfinite(float(sigma)) or float(sigma) < 0:
                from dualopt.errors import ConfigError

                raise ConfigError("noise_std", f"noise levels must be finite and >= 0, got {sigma!r}")
            for label, (ctrl, opts, est) in controllers.items():
                cfg = {"plant": plant, "estimator": est or PLANT_ESTIMATOR.get(plant, "projection"),
                       "controller": ctrl, "controller_options": copy.deepcopy(opts), "steps": int(steps),
                       "runs": int(runs), "noise_std": float(sigma), "seed": int(seed) + 1000 * ip + inoise,
                       "reference": "square-wave"}
                if disturbance:
                    cfg["plant_options"] = {"disturbance": disturbance}
                cells.append({"plant": plant, "noise_std": float(sigma), "controller": label, "config": cfg})
    return cells


def run_metrics(res) -> dict[str, np.ndarray]:
    """Per-run metrics of a :class:`dualopt.result.BatchResult`, each ``(R,)``.

    ``sse``: :math:`\\sum_k (y(k) - y^*(k))^2` over the run; ``param_err``:
    :math:`\\|\\hat\\theta(N) - \\theta(N)\\|`; ``u_rms``; ``diverged``: the
    run stopped early (``diverged`` / ``non-finite`` event). Metrics of
    diverged runs are NaN.
    """
    s = res.series
    R, steps = s["y"].shape
    diverged = np.asarray(res.stop_index) < steps
    sse = np.sum((s["y"] - s["y_ref"]) ** 2, axis=1)
    perr = np.linalg.norm(s["theta_hat"][:, -1] - s["theta_true"][:, -1], axis=1)
    u_rms = np.sqrt(np.mean(s["u"] ** 2, axis=1))
    out = {"sse": sse, "param_err": perr, "u_rms": u_rms}
    out = {k: np.where(diverged, np.nan, v) for k, v in out.items()}
    out["diverged"] = diverged.astype(float)
    if "solve_time" in s:
        out["solve_time"] = np.nanmean(s["solve_time"], axis=1)
    return out


def _run_cell(cell: dict) -> dict:
    t0 = time.perf_counter()
    res = run_config(dict(cell["config"]))
    met = run_metrics(res)
    return {**{k: v for k, v in cell.items() if k != "config"}, "config": cell["config"],
            "metrics": {k: v.tolist() for k, v in met.items()}, "elapsed_s": time.perf_counter() - t0}


def run_montecarlo(cells: list[dict], processes: int = 1) -> list[dict]:
    """Simulate every cell (optionally in ``processes`` worker processes); per-run metrics per cell."""
    if processes <= 1:
        return [_run_cell(c) for c in cells]
    order = sorted(range(len(cells)), key=lambda i: cells[i]["config"]["controller"] != "dual-horizon")
    with ProcessPoolExecutor(max_workers=processes) as ex:
        done = dict(zip(order, ex.map(_run_cell, [cells[i] for i in order])))
    return [done[i] for i in range(len(cells))]


def summarise(results: list[dict]) -> list[dict]:
    """Mean, standard deviation, median and inter-quartile range of each metric (non-diverged runs)."""
    rows = []
    for r in results:
        m = {k: np.asarray(v, float) for k, v in r["metrics"].items()}
        row = {"plant": r["plant"], "noise_std": r["noise_std"], "controller": r["controller"],
               "runs": int(m["diverged"].size), "divergence_rate": float(np.mean(m["diverged"])),
               "elapsed_s": r.get("elapsed_s", float("nan"))}
        for name in ("sse", "param_err", "u_rms"):
            v = m[name][np.isfinite(m[name])]
            if v.size:
                q1, med, q3 = np.percentile(v, [25, 50, 75])
                row.update({f"{name}_mean": float(v.mean()), f"{name}_std": float(v.std(ddof=1)) if v.size > 1
                            else 0.0, f"{name}_median": float(med), f"{name}_iqr": float(q3 - q1)})
            else:
                row.update({f"{name}_mean": float("nan"), f"{name}_std": float("nan"),
                            f"{name}_median": float("nan"), f"{name}_iqr": float("nan")})
        if "solve_time" in m:
            row["solve_time_ms"] = float(np.nanmean(m["solve_time"]) * 1e3)
        rows.append(row)
    return rows


def markdown_table(rows: list[dict]) -> str:
    """The Monte Carlo summary as a Markdown table."""
    head = ("| plant | noise std | controller | runs | diverged | SSE mean ± std | SSE median [IQR] | "
            "‖θ̂−θ‖(N) mean ± std | u rms mean |")
    lines = [head, "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['plant']} | {r['noise_std']:g} | {r['controller']} | {r['runs']} | "
            f"{100 * r['divergence_rate']:.1f}% | {r['sse_mean']:.4g} ± {r['sse_std']:.3g} | "
            f"{r['sse_median']:.4g} [{r['sse_iqr']:.3g}] | {r['param_err_mean']:.3g} ± {r['param_err_std']:.3g} | "
            f"{r['u_rms_mean']:.3g} |")
    return "\n".join(lines)


def plot_box(results: list[dict], path, metric: str = "sse") -> None:
    """Box plot of ``metric`` per controller, one panel per (plant, noise level), log scale."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    plants = list(dict.fromkeys(r["plant"] for r in results))
    noises = list(dict.fromkeys(r["noise_std"] for r in results))
    fig, axes = plt.subplots(len(plants), len(noises), figsize=(4.2 * len(noises), 3.6 * len(plants)),
                             squeeze=False)
    for i, plant in enumerate(plants):
        for j, sigma in enumerate(noises):
            ax = axes[i, j]
            cell = [r for r in results if r["plant"] == plant and r["noise_std"] == sigma]
            data, labels = [], []
            for r in cell:
                v = np.asarray(r["metrics"][metric], float)
                v = v[np.isfinite(v)]
                data.append(v if v.size else np.array([np.nan]))
                div = 100 * np.mean(np.asarray(r["metrics"]["diverged"], float))
                labels.append(f"{r['controller']}\n({div:.0f}% div.)" if div else r["controller"])
            ax.boxplot(data, showfliers=True, flierprops={"markersize": 2})
            ax.set_xticks(range(1, len(labels) + 1), labels, rotation=40, ha="right", fontsize=7)
            ax.set_yscale("log")
            ax.set_title(f"{plant}, noise std {sigma:g}", fontsize=9)
            ax.grid(alpha=0.3, axis="y")
            if j == 0:
                ax.set_ylabel({"sse": "sum of squared tracking error", "param_err": "|theta_hat(N) - theta|"}
                              .get(metric, metric))
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def load_toml(path) -> dict:
    """Read a Monte Carlo TOML (``examples/montecarlo.toml``) into :func:`montecarlo_cells` keywords."""
    import tomllib

    with open(path, "rb") as fh:
        doc = tomllib.load(fh)
    mc = dict(doc.get("montecarlo", {}))
    ctrls = doc.get("controller")
    if ctrls:
        mc["controllers"] = {c["label"]: (c["name"], dict(c.get("options", {})), c.get("estimator"))
                             for c in ctrls}
    return mc


def montecarlo_main(argv=None) -> int:
    """``python -m dualopt.experiments.extensions CONFIG.toml --out DIR [--processes P] [--runs R]``."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m dualopt.experiments.extensions")
    ap.add_argument("config")
    ap.add_argument("--out", default="results/montecarlo")
    ap.add_argument("--processes", type=int, default=1)
    ap.add_argument("--runs", type=int, default=None)
    ap.add_argument("--steps", type=int, default=None)
    args = ap.parse_args(argv)
    kw = load_toml(args.config)
    if args.runs is not None:
        kw["runs"] = args.runs
    if args.steps is not None:
        kw["steps"] = args.steps
    t0 = time.perf_counter()
    results = run_montecarlo(montecarlo_cells(**kw), processes=args.processes)
    rows = summarise(results)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "montecarlo.json").write_text(json.dumps({"settings": _jsonable_kw(kw), "results": results,
                                                     "summary": rows}))
    (out / "montecarlo.md").write_text(markdown_table(rows) + "\n")
    plot_box(results, out / "montecarlo_sse.png", "sse")
    plot_box(results, out / "montecarlo_param_err.png", "param_err")
    print(markdown_table(rows))
    print(f"{len(results)} cells in {time.perf_counter() - t0:.1f} s -> {out}")
    return 0


def _jsonable_kw(kw: dict) -> dict:
    return json.loads(json.dumps(kw, default=lambda o: list(o) if isinstance(o, tuple) else str(o)))


# --------------------------------------------------------------------------- horizon comparison
HORIZONS = (1, 2, 5, 10)
#: (6.36) with "the system gain change at k = 230" (Fig. 6.5): the thesis does not give the new
#: gain; assumed: b doubles, b = [1.0, 2.0] for k > 230.
GAIN_CHANGE_636 = [(231, [2.0, -0.99], [1.0, 2.0])]


def horizon_configs(plant: str, horizons=HORIZONS, steps: int = 400, alpha: float = 0.1, lam: float = 1.0,
                    estimator: str | None = None, schedule_override=None, preview=None) -> dict:
    """``{"N=..": RunConfig dict}`` of ``dual-horizon`` for each horizon on one plant."""
    est = estimator or PLANT_ESTIMATOR.get(plant, "projection")
    ref = PLANT_REFERENCE.get(plant, "square-wave")
    preview = ref if preview is None else preview
    out = {}
    for N in horizons:
        cfg = {"plant": plant, "estimator": est, "controller": "dual-horizon", "steps": int(steps),
               "alpha": alpha, "lam": lam, "reference": ref,
               "controller_options": {"horizon": int(N), "preview": preview}}
        if schedule_override is not None:
            cfg["plant_options"] = {"schedule_override": schedule_override}
        out[f"N={N}"] = cfg
    return out


def horizon_metrics(res) -> dict:
    """Tracking SSE, parameter error at k = 50, 100, 200, 400 and its mean, IPOPT statistics of one run."""
    s = res.series
    k = s["k"]
    err = np.linalg.norm(s["theta_hat"] - s["theta_true"], axis=1)
    at = {f"param_err_k{kk}": float(err[k == kk][0]) for kk in (50, 100, 200, 400) if np.any(k == kk)}
    st = s.get("solve_time")
    return {"sse": float(np.sum((s["y"] - s["y_ref"]) ** 2)), "mean_param_err": float(np.mean(err)), **at,
            "solve_ms_mean": float(np.nanmean(st) * 1e3) if st is not None else float("nan"),
            "solve_ms_p95": float(np.nanpercentile(st, 95) * 1e3) if st is not None else float("nan"),
            "ipopt_iter_mean": float(np.nanmean(s["ipopt_iterations"])) if "ipopt_iterations" in s else float("nan"),
            "improved_steps": float(np.mean(s["improvement"] > 1e-12)) if "improvement" in s else float("nan"),
            # relative: V_onestep - V_opt >= 0 up to round-off of |V| (V reaches 1e28 in a diverging run)
            "min_improvement": float(np.nanmin(s["improvement"] / (1.0 + np.abs(s["V_onestep"]))))
            if "improvement" in s else float("nan"),
            "fallbacks": int(np.nansum(s["fallback"])) if "fallback" in s else 0,
            "steps_run": int(np.size(s["y"]))}


def horizon_table(metrics: dict[str, dict], plant: str) -> str:
    lines = [f"| plant | N | SSE | mean ‖θ̂−θ‖ | ‖θ̂−θ‖ k=100 | ‖θ̂−θ‖ k=400 | IPOPT ms/step (mean, p95) | "
             f"iters/step | steps improved on one-step plan | fallbacks |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for label, m in metrics.items():
        lines.append(f"| {plant} | {label[2:]} | {m['sse']:.4g} | {m['mean_param_err']:.3g} | "
                     f"{m.get('param_err_k100', float('nan')):.3g} | {m.get('param_err_k400', float('nan')):.3g} | "
                     f"{m['solve_ms_mean']:.2f}, {m['solve_ms_p95']:.2f} | {m['ipopt_iter_mean']:.1f} | "
                     f"{100 * m['improved_steps']:.0f}% | {m['fallbacks']} |")
    return "\n".join(lines)


def plot_horizon(runs: dict, path, title: str = "") -> None:
    """Output, parameter error (log) and IPOPT time per step for each horizon."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(8, 8.2), sharex=True)
    for idx, (label, res) in enumerate(runs.items()):
        s = res.series
        if idx == 0:
            axes[0].plot(s["k"], s["y_ref"], color="0.6", lw=0.8, label="y*(k)")
        axes[0].plot(s["k"], s["y"], lw=1.0, color=f"C{idx}", label=label)
        err = np.linalg.norm(s["theta_hat"] - s["theta_true"], axis=1)
        axes[1].semilogy(s["k"], np.maximum(err, 1e-16), lw=1.0, color=f"C{idx}", label=label)
        if "solve_time" in s:
            axes[2].semilogy(s["k"], np.maximum(s["solve_time"] * 1e3, 1e-3), lw=0.6, color=f"C{idx}", label=label)
    axes[0].set_ylabel("output y(k)")
    axes[1].set_ylabel("|theta_hat(k) - theta(k)|")
    axes[2].set_ylabel("IPOPT ms / step")
    axes[2].set_xlabel("k")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=5)
    fig.suptitle(title[:110], fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=72)
    plt.close(fig)


# --------------------------------------------------------------------------- registry entries
def _register_experiments() -> None:  # noqa: C901 - one block per entry kind
    try:
        from dualopt.experiments.base import Check, Experiment, compare, register
    except ImportError:  # the experiment registry is not there: the functions above still work
        return

    claim_h = ("Extending the combined index from one step to multistep 'may approach the case of optimal "
               "adaptive control': measured as lower tracking SSE and mean parameter error for N = 10 than N = 1, "
               "with the N-step optimum never above the recursive one-step plan")

    def make_horizon(plant: str, eid: str, caption: str, schedule_override=None):
        params = {"plant": plant, "horizons": list(HORIZONS), "steps": 400, "alpha": 0.1, "lam": 1.0,
                  "estimator": PLANT_ESTIMATOR[plant], "preview": PLANT_REFERENCE[plant],
                  "schedule_override": schedule_override}
        notes = {"plant": "stated: the thesis's plant and its catalogue theta_hat(0), P(0)",
                 "horizons": "stated: issue 10 (N = 1, 2, 5, 10)",
                 "steps": "assumed: 400 steps as in the thesis's figures",
                 "alpha": "assumed: alpha = 0.1 of section 3.5, constant over the horizon",
                 "lam": "assumed: lambda = 1 of section 3.5, constant over the horizon",
                 "estimator": "assumed: the estimator of the plant's chapter",
                 "preview": "assumed: the run's reference ((3.40) or the pulse of 6.4) is known over the horizon",
                 "schedule_override": ("assumed: gain change at k = 230 is b -> 2 b (value not given; as fig6.5)"
                                       if schedule_override else "stated: constant plant")}

        def build(p):
            return horizon_configs(p["plant"], p["horizons"], p["steps"], p["alpha"], p["lam"], p["estimator"],
                                   p["schedule_override"], p["preview"])

        def compute(p, runs):
            mets = {label: horizon_metrics(r) for label, r in runs.items()}
            return {"metrics": mets, "report": horizon_table(mets, p["plant"])}

        def judge(p, runs, data):
            m = data["metrics"]
            lo, hi = f"N={min(p['horizons'])}", f"N={max(p['horizons'])}"
            checks = [compare(f"SSE {hi} < {lo}", m[hi]["sse"], "<", m[lo]["sse"]),
                      compare(f"mean param error {hi} < {lo}", m[hi]["mean_param_err"], "<",
                              m[lo]["mean_param_err"])]
            worst = min(mm["min_improvement"] for mm in m.values())
            checks.append(Check("N-step optimum <= recursive one-step plan at every step", bool(worst >= -1e-12),
                                {"min((V_onestep - V_opt) / (1 + |V_onestep|))": worst}))
            return checks

        def plot(outcome, path):
            plot_horizon(outcome.runs, path, f"{eid}: {caption}")

        register(Experiment(id=eid, caption=caption, section="8.2", claim=claim_h, params=params, notes=notes,
                            build=build, compute=compute, judge=judge, plot=plot,
                            requires={"controllers": ["dual-horizon"]}, chapter=8),
                 doc=f"Extension (section 8.2): {caption}")

    make_horizon("eq3.37", "ext-horizon-eq3.37", "dual-horizon N = 1, 2, 5, 10 on (3.37), projection")
    make_horizon("eq5.19", "ext-horizon-eq5.19", "dual-horizon N = 1, 2, 5, 10 on (5.19), least squares")
    make_horizon("eq6.36", "ext-horizon-eq6.36", "dual-horizon N = 1, 2, 5, 10 on the nonminimum-phase (6.36)")
    make_horizon("eq6.36", "ext-horizon-eq6.36-gain", "dual-horizon N = 1, 2, 5, 10 on (6.36), gain change at k = 230",
                 schedule_override=GAIN_CHANGE_636)

    mc_params = {"plants": list(MC_PLANTS), "noise_levels": list(MC_NOISE), "runs": 200, "steps": 400,
                 "seed": 2026, "processes": 1}
    mc_notes = {"plants": "stated: issue 10, (3.37) and (5.19)",
                "noise_levels": "assumed: equation-noise std 0.01, 0.05, 0.2 (reference amplitude 1)",
                "runs": "stated: issue 10, 200 noise realisations per cell",
                "steps": "assumed: 400 steps as in the thesis's figures",
                "seed": "assumed: base seed; cell seed = seed + 1000 * plant index + noise index",
                "processes": "assumed: worker processes (does not change results)"}

    def mc_compute(p, runs):
        cells = montecarlo_cells(p["plants"], p["noise_levels"], runs=p["runs"], steps=p["steps"], seed=p["seed"])
        results = run_montecarlo(cells, processes=p["processes"])
        rows = summarise(results)
        return {"results": results, "summary": rows, "report": markdown_table(rows)}

    def mc_judge(p, runs, data):
        rows = data["summary"]

        def div(label):
            return float(np.mean([r["divergence_rate"] for r in rows if r["controller"] == label]))

        return [compare("divergence rate dual-projection <= str", div("dual-projection"), "<=", div("str")),
                compare("divergence rate dual-horizon N=5 <= dual-projection", div("dual-horizon N=5"), "<=",
                        div("dual-projection"))]

    def mc_plot(outcome, path):
        plot_box(outcome.data["results"], path, "sse")

    register(Experiment(id="ext-montecarlo", caption="Monte Carlo: six controllers, three noise levels, (3.37), (5.19)",
                        section="8.2", claim=("dual control of processes with measurement noise (8.2): measured as "
                                              "divergence rates no higher for the dual laws than for the STR"),
                        params=mc_params, notes=mc_notes, compute=mc_compute, judge=mc_judge, plot=mc_plot,
                        requires={"controllers": ["str", "dual-projection", "dual-ls", "dual-horizon", "cautious",
                                                  "padilla"]}, chapter=8),
             doc="Extension (section 8.2): noisy plants, Monte Carlo")


if __name__ == "__main__":  # the registry entries live in the imported module, not in __main__
    import sys

    sys.exit(montecarlo_main())
else:
    _register_experiments()
