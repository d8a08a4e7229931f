"""Research extensions of section 8.2: multistep horizons and noisy plants.

Not figures of the thesis: section 8.2 names them as open extensions. They
are registered in :data:`dualopt.registry.EXPERIMENTS` (``dualopt list
experiments``, ``dualopt reproduce ext-horizon-eq3.37``) but are not part of
``dualopt reproduce --all`` (thesis figures only, see
:func:`dualopt.experiments.ordered_ids`); ``--extensions`` runs them.

``ext-horizon-eq3.37``, ``ext-horizon-eq5.19``, ``ext-horizon-eq6.36``, ``ext-horizon-eq6.36-gain``
    ``dual-horizon`` (:mod:`dualopt.controllers.horizon`) with N = 1, 2, 5, 10
    on (3.37), (5.19), (6.36) and (6.36) with a gain change at k = 230:
    sum of squared tracking error, parameter error over time, IPOPT time per
    step. "The combined performance index may be extended from one step to
    multistep. That may approach the case of optimal adaptive control" (8.2).
``ext-montecarlo``
    "dual-adaptive control of processes with external disturbance inputs and
    measurement noise" (8.2): the sweeps ``examples/montecarlo_eq3.37.toml``
    and ``examples/montecarlo_eq5.19.toml`` (six controllers, 200 seeds,
    three noise levels) run by :func:`dualopt.sweep.run_sweep`; mean, spread
    (std, median and IQR) and divergence rate of the metrics per controller x
    noise level x plant, a table and a box plot built from the sweep's results
    table.

The Monte Carlo has one implementation, the sweep machinery: the sweep files
are its configuration (``dualopt sweep examples/montecarlo_eq3.37.toml --out
DIR --executor processes`` runs one plant's study, resumably), and the
functions here (:func:`montecarlo_sweeps`, :func:`run_montecarlo`,
:func:`summarise`, :func:`markdown_table`, :func:`plot_box`) only select,
run and summarise those sweeps.

Randomness: every sweep row is one run whose noise is drawn from
``default_rng(seed)``; the seed axis is the same for every controller and
noise level, so all controllers see the same standard-normal sequences
(common random numbers: differences between controllers are not sampling
noise in the noise draws).
"""

from __future__ import annotations

import copy
import os
import time
import tomllib
from pathlib import Path

import numpy as np

from dualopt.atomic import save_figure
from dualopt.errors import ConfigError

# --------------------------------------------------------------------------- Monte Carlo
#: The Monte Carlo sweep files (relative to the repository root, or to the working directory).
MC_SWEEP_FILES = ("examples/montecarlo_eq3.37.toml", "examples/montecarlo_eq5.19.toml")
#: The estimator of each plant's chapter (used where a law does not need a particular one).
PLANT_ESTIMATOR = {"eq3.37": "projection", "eq5.19": "rls", "eq6.36": "projection"}
#: The reference of each plant's section: (3.40) square wave; (6.36): "a unit squared pulse for each 50 steps".
PLANT_REFERENCE = {"eq3.37": "square-wave", "eq5.19": "square-wave", "eq6.36": "pulse"}
#: Metrics of the summary: sweep column -> short name.
MC_METRICS = {"sum_sq_tracking_error": "sse", "final_param_error": "param_err", "rms_u": "u_rms"}


def _sweep_path(name) -> Path:
    path = Path(name)
    if path.exists():
        return path
    in_repo = Path(__file__).resolve().parents[2] / path
    if in_repo.exists():
        return in_repo
    raise ConfigError("files", f"no sweep file {str(name)!r} (give a path, or run from the repository)")


def _plant(doc: dict) -> str:
    """The plant of a sweep document (its ``base.plant``; the sweep default is (3.37))."""
    return doc.get("base", {}).get("plant", "eq3.37")


def montecarlo_sweeps(files=MC_SWEEP_FILES, seeds: int | None = None, steps: int | None = None,
                      noise_levels=None, controllers=None) -> dict[str, dict]:
    """The Monte Carlo sweep documents, one per plant, with optional reductions.

    Parameters
    ----------
    files : sequence of path
        Sweep TOML files (:mod:`dualopt.sweep` format, a ``grid.variant`` per
        controller); each fixes its plant in ``[base]``.
    seeds : int, optional
        Keep the first ``seeds`` values of each file's seed axis (default: all).
    steps : int, optional
        Replace ``base.steps``.
    noise_levels : sequence of float, optional
        Replace the ``noise_std`` axis (each finite and >= 0).
    controllers : sequence of str, optional
        Keep only these variant labels.

    Returns
    -------
    dict
        ``plant -> sweep document`` (input of :func:`dualopt.sweep.parse_sweep`).
    """
    out = {}
    for name in files:
        path = _sweep_path(name)
        with open(path, "rb") as fh:
            doc = tomllib.load(fh)
        doc = copy.deepcopy(doc)
        plant = _plant(doc)
        if plant in out:
            raise ConfigError("files", f"two sweep files for plant {plant!r}")
        grid = doc.setdefault("grid", {})
        if seeds is not None:
            if not (isinstance(seeds, int) and seeds >= 1):
                raise ConfigError("seeds", f"must be an integer >= 1, got {seeds!r}")
            from dualopt.sweep import _expand

            grid["seed"] = _expand("seed", grid.get("seed", [0]))[:seeds]
        if steps is not None:
            doc["base"]["steps"] = steps
        if noise_levels is not None:
            levels = list(noise_levels)
            for sigma in levels:
                if isinstance(sigma, bool) or not isinstance(sigma, (int, float)) or not np.isfinite(sigma) \
                        or sigma < 0:
                    raise ConfigError("noise_std", f"noise levels must be finite and >= 0, got {sigma!r}")
            grid["noise_std"] = [float(v) for v in levels]
        if controllers is not None:
            keep = [v for v in grid.get("variant", []) if v.get("label") in set(controllers)]
            missing = set(controllers) - {v["label"] for v in keep}
            if missing:
                raise ConfigError("controllers", f"not a variant of {path.name}: {', '.join(sorted(missing))}")
            grid["variant"] = keep
        out[plant] = doc
    return out


def run_montecarlo(sweeps: dict[str, dict], out_dir, executor: str = "inprocess", workers: int | None = None,
                   progress: bool = False, engine: str | None = None):
    """Run (or resume) every sweep into ``out_dir/NAME``, on one executor; one table of all runs.

    ``sweeps``: ``NAME -> sweep document``; :func:`montecarlo_sweeps` gives ``PLANT -> document``, so
    each plant's sweep goes to ``out_dir/PLANT``. The sweeps run through
    :func:`dualopt.sweep.run_sweeps`: one executor for all of them, the next sweep's chunks started while
    the last ones of a sweep still run. A finished sweep directory is reused as it is (finished chunks are
    skipped), so the summary of a study run with ``dualopt sweep`` costs no simulation. No time pilot is
    run before the sweeps unless a ``--max-time`` limit is set (then every chunk to run is estimated and
    checked, as one): the pilot simulates, serially, a chunk of several groups of each sweep before any
    work starts.

    ``engine``: the simulation engine of runs that name none (:func:`dualopt.simulate.engine_default`);
    None: ``$DUALOPT_ENGINE`` (the CLI's ``--engine``) where set, else ``"auto"``, the compiled engine
    for every law it supports (per 50-run chunk of 400 steps about 0.02-0.08 s of CPU against the numpy
    engine's 0.5-2.3 s; the numpy engine is the reference the compiled one is tested against).
    ``dual-horizon`` runs on the numpy loop either way, its Newton solve compiled.

    Returns
    -------
    pandas.DataFrame
        The sweeps' results tables with a ``plant`` column (each sweep's ``base.plant``),
        ``attrs["seconds"]`` the wall time of this call's simulations (of the sweeps together),
        ``attrs["sweeps"]`` ``NAME -> {"runs": rows of its table, "seconds": from the start until its table
        was written}``
        and ``attrs["failed"]`` lost chunks as ``(NAME, chunk, error)``.
    """
    from dualopt.extras import require
    from dualopt.sweep import parse_sweep, run_sweeps

    from dualopt.simulate import ENGINE_ENV, engine_default

    pd = require("pandas", "sweep", "the Monte Carlo extension")

    names = list(sweeps)
    jobs = [(parse_sweep(copy.deepcopy(sweeps[name]), source=f"ext-montecarlo:{name}"), Path(out_dir) / name)
            for name in names]
    t0 = time.perf_counter()
    with engine_default(engine or os.environ.get(ENGINE_ENV) or "auto"):  # (worker processes inherit it)
        done = run_sweeps(jobs, executor=executor, workers=workers, progress=progress, heatmap=True,
                          estimate_time=False)
    failed = [(name, *f) for name, t in zip(names, done) for f in t.attrs.get("failed", [])]
    table = pd.concat([t.assign(plant=_plant(sweeps[name])) for name, t in zip(names, done)], ignore_index=True)
    per_sweep = {name: {"runs": len(t), "seconds": t.attrs["seconds"]} for name, t in zip(names, done)}
    table.attrs.update({"seconds": time.perf_counter() - t0, "failed": failed, "sweeps": per_sweep})
    return table


def _flags(col) -> np.ndarray:
    return np.asarray([str(v).strip().lower() == "true" for v in col])


def _groups(table):
    """``((plant, noise_std, controller), rows)`` in table order."""
    keys = list(dict.fromkeys(zip(table["plant"], table["noise_std"].astype(float), table["variant"])))
    for key in keys:
        sel = ((table["plant"] == key[0]) & (table["noise_std"].astype(float) == key[1])
               & (table["variant"] == key[2]))
        yield key, table[sel]


def summarise(table) -> list[dict]:
    """Per (plant, noise level, controller): runs, divergence rate, mean/std/median/IQR of each metric.

    Diverged runs (stopped early) and runs whose chunk raised (``error``) are
    left out of the statistics; ``divergence_rate`` counts the former,
    ``errors`` the latter.
    """
    rows = []
    for (plant, sigma, label), g in _groups(table):
        div = _flags(g["diverged"])
        err = g["error"].fillna("").astype(str).ne("").to_numpy()
        row = {"plant": plant, "noise_std": sigma, "controller": label, "runs": int(len(g)),
               "divergence_rate": float(np.mean(div)), "errors": int(err.sum())}
        ok = ~div & ~err
        for col, name in MC_METRICS.items():
            v = g[col].to_numpy(dtype=float)[ok]
            v = v[np.isfinite(v)]
            if v.size:
                q1, med, q3 = np.percentile(v, [25, 50, 75])
                row.update({f"{name}_mean": float(v.mean()), f"{name}_std": float(v.std(ddof=1)) if v.size > 1
                            else 0.0, f"{name}_median": float(med), f"{name}_iqr": float(q3 - q1)})
            else:
                row.update({f"{name}_{s}": float("nan") for s in ("mean", "std", "median", "iqr")})
        rows.append(row)
    return rows


def markdown_table(rows: list[dict]) -> str:
    """The Monte Carlo summary as a Markdown table."""
    head = ("| plant | noise std | controller | runs | diverged | SSE mean ± std | SSE median [IQR] | "
            "‖θ̂−θ‖(N) mean ± std | u rms mean [IQR] |")
    lines = [head, "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        err = f" ({r['errors']} errors)" if r.get("errors") else ""
        lines.append(
            f"| {r['plant']} | {r['noise_std']:g} | {r['controller']} | {r['runs']} | "
            f"{100 * r['divergence_rate']:.1f}%{err} | {r['sse_mean']:.4g} ± {r['sse_std']:.3g} | "
            f"{r['sse_median']:.4g} [{r['sse_iqr']:.3g}] | {r['param_err_mean']:.3g} ± {r['param_err_std']:.3g} | "
            f"{r['u_rms_mean']:.3g} [{r['u_rms_iqr']:.3g}] |")
    return "\n".join(lines)


def compact_table(table, columns=("plant", "noise_std", "variant", "seed", "sum_sq_tracking_error",
                                  "final_param_error", "rms_u", "diverged", "error")) -> dict:
    """The columns of the results table the summary and the box plot need, as lists (JSON-able)."""
    out = {c: table[c].tolist() for c in columns if c in table}
    out["diverged"] = _flags(table["diverged"]).tolist()
    return out


def plot_box(table, path, metric: str = "sum_sq_tracking_error") -> None:
    """Box plot of ``metric`` per controller, one panel per (plant, noise level), log scale.

    ``table``: the results table (DataFrame or :func:`compact_table`'s dict);
    diverged runs are left out and counted in the tick labels.
    """
    import pandas as pd

    from dualopt.experiments.base import pyplot

    table = pd.DataFrame(table) if isinstance(table, dict) else table
    plt = pyplot()
    plants = list(dict.fromkeys(table["plant"]))
    noises = list(dict.fromkeys(table["noise_std"].astype(float)))
    fig, axes = plt.subplots(len(plants), len(noises), figsize=(4.2 * len(noises), 3.6 * len(plants)),
                             squeeze=False)
    groups = dict(_groups(table))
    for i, plant in enumerate(plants):
        for j, sigma in enumerate(noises):
            ax = axes[i, j]
            data, labels = [], []
            for (p, s, label), g in groups.items():
                if p != plant or s != sigma:
                    continue
                div = _flags(g["diverged"])
                v = g[metric].to_numpy(dtype=float)[~div]
                v = v[np.isfinite(v)]
                data.append(v if v.size else np.array([np.nan]))
                rate = 100 * np.mean(div)
                labels.append(f"{label}\n({rate:.0f}% div.)" if rate else label)
            ax.boxplot(data, showfliers=True, flierprops={"markersize": 2})
            ax.set_xticks(range(1, len(labels) + 1), labels, rotation=40, ha="right", fontsize=7)
            ax.set_yscale("log")
            ax.set_title(f"{plant}, noise std {sigma:g}", fontsize=9)
            ax.grid(alpha=0.3, axis="y")
            if j == 0:
                ax.set_ylabel({"sum_sq_tracking_error": "sum of squared tracking error",
                               "final_param_error": "|theta_hat(N) - theta|"}.get(metric, metric))
    fig.tight_layout()
    save_figure(fig, path, dpi=80)
    plt.close(fig)


# --------------------------------------------------------------------------- horizon comparison
HORIZONS = (1, 2, 5, 10)
#: ``preview`` value of :func:`horizon_configs` for a controller that knows the reference one step ahead only
NO_PREVIEW = "none"


def _gain_change_636(factor: float) -> list:
    """(6.36)'s b = [0.5, 1.0] multiplied by ``factor`` for k > 230 (the schedule entry of the plant)."""
    return [(231, [2.0, -0.99], [0.5 * factor, 1.0 * factor])]


#: (6.36) with "the system gain change at k = 230" (Fig. 6.5): the thesis does not give the new
#: gain; assumed: b doubles, b = [1.0, 2.0] for k > 230 (swept over factors 1.5, 2, 3).
GAIN_CHANGE_636 = _gain_change_636(2.0)


def horizon_configs(plant: str, horizons=HORIZONS, steps: int = 400, alpha: float = 0.1, lam: float = 1.0,
                    estimator: str | None = None, schedule_override=None, preview=None) -> dict:
    """``{"N=..": RunConfig dict}`` of ``dual-horizon`` for each horizon on one plant.

    ``preview`` is the reference the controller knows over the horizon: None = the
    plant's own reference, :data:`NO_PREVIEW` = none (it knows y* one step ahead only).
    """
    est = estimator or PLANT_ESTIMATOR.get(plant, "projection")
    ref = PLANT_REFERENCE.get(plant, "square-wave")
    preview = ref if preview is None else (None if preview == NO_PREVIEW else preview)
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
    """Tracking SSE, parameter error at k = 50, 100, 200, 400 and its mean, solver statistics of one run."""
    s = res.series
    k = s["k"]
    err = np.linalg.norm(s["theta_hat"] - s["theta_true"], axis=1)
    at = {f"param_err_k{kk}": float(err[k == kk][0]) for kk in (50, 100, 200, 400) if np.any(k == kk)}
    st = s.get("solve_time")
    return {"sse": float(np.sum((s["y"] - s["y_ref"]) ** 2)), "mean_param_err": float(np.mean(err)), **at,
            "solve_ms_mean": float(np.nanmean(st) * 1e3) if st is not None else float("nan"),
            "solve_ms_p95": float(np.nanpercentile(st, 95) * 1e3) if st is not None else float("nan"),
            # the solver's own iteration count: Newton (default) or IPOPT (solver="ipopt")
            "solver_iter_mean": next((float(np.nanmean(s[key])) for key in ("newton_iterations", "ipopt_iterations")
                                      if key in s), float("nan")),
            "improved_steps": float(np.mean(s["improvement"] > 1e-12)) if "improvement" in s else float("nan"),
            # relative: V_onestep - V_opt >= 0 up to round-off of |V| (V reaches 1e28 in a diverging run)
            "min_improvement": float(np.nanmin(s["improvement"] / (1.0 + np.abs(s["V_onestep"]))))
            if "improvement" in s else float("nan"),
            "fallbacks": int(np.nansum(s["fallback"])) if "fallback" in s else 0,
            "steps_run": int(np.size(s["y"]))}


def horizon_table(metrics: dict[str, dict], plant: str) -> str:
    """Markdown table of the horizon runs of ``plant``: one row per label ``"N=..."`` of ``metrics``."""
    lines = ["| plant | N | SSE | mean ‖θ̂−θ‖ | ‖θ̂−θ‖ k=100 | ‖θ̂−θ‖ k=400 | solver ms/step (mean, p95) | "
             "solver iters/step | steps improved on one-step plan | fallbacks |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for label, m in metrics.items():
        lines.append(f"| {plant} | {label[2:]} | {m['sse']:.4g} | {m['mean_param_err']:.3g} | "
                     f"{m.get('param_err_k100', float('nan')):.3g} | {m.get('param_err_k400', float('nan')):.3g} | "
                     f"{m['solve_ms_mean']:.2f}, {m['solve_ms_p95']:.2f} | {m['solver_iter_mean']:.1f} | "
                     f"{100 * m['improved_steps']:.0f}% | {m['fallbacks']} |")
    return "\n".join(lines)


def plot_horizon(runs: dict, path, title: str = "") -> None:
    """Output, parameter error (log) and solver time per step for each horizon."""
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
    axes[2].set_ylabel("solver ms / step")
    axes[2].set_xlabel("k")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=5)
    fig.suptitle(title[:110], fontsize=9)
    fig.tight_layout()
    save_figure(fig, path, dpi=72)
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
        other_estimator = "rls" if PLANT_ESTIMATOR[plant] == "projection" else "projection"
        ranges = {"steps": ([200, 400, 600], "2 to 6 periods of the reference: N = 10 against N = 1 over shorter and "
                                             "longer runs"),
                  "alpha": ([0.01, 0.1, 1.0], "the alphas of section 3.5 (0.01, 0.1) and a decade above"),
                  "lam": ([0.1, 1.0, 10.0], "a decade either side of lambda = 1 of section 3.5"),
                  "estimator": ([PLANT_ESTIMATOR[plant], other_estimator], "the two estimators the thesis pairs with "
                                                                           "dual control: projection (3.13) and least "
                                                                           "squares (3.32)"),
                  "preview": ([PLANT_REFERENCE[plant], NO_PREVIEW], "the reference known over the horizon, or only as the "
                                                             "one-step law knows it (no preview)")}
        if schedule_override:
            ranges["schedule_override"] = ([_gain_change_636(f) for f in (1.5, 2.0, 3.0)],
                                           "b multiplied by 1.5, 2 or 3 at k = 230: Fig. 6.5's range of the change")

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
                            ranges=ranges, build=build, compute=compute, judge=judge, plot=plot,
                            requires={"controllers": ["dual-horizon"]}, chapter=8),
                 doc=f"Extension (section 8.2): {caption}")

    make_horizon("eq3.37", "ext-horizon-eq3.37", "dual-horizon N = 1, 2, 5, 10 on (3.37), projection")
    make_horizon("eq5.19", "ext-horizon-eq5.19", "dual-horizon N = 1, 2, 5, 10 on (5.19), least squares")
    make_horizon("eq6.36", "ext-horizon-eq6.36", "dual-horizon N = 1, 2, 5, 10 on the nonminimum-phase (6.36)")
    make_horizon("eq6.36", "ext-horizon-eq6.36-gain", "dual-horizon N = 1, 2, 5, 10 on (6.36), gain change at k = 230",
                 schedule_override=GAIN_CHANGE_636)

    mc_params = {"files": list(MC_SWEEP_FILES), "seeds": None, "steps": None, "noise_levels": None,
                 "controllers": None, "out_dir": "results/montecarlo", "executor": "inprocess", "workers": None}
    mc_notes = {"files": ("stated: issue 10 (six controllers, 200 seeds, three noise levels on (3.37) and (5.19)); "
                          "assumed: noise std 0.01, 0.05, 0.2, 400 steps, seeds 0..199 (see the files)"),
                "seeds": "assumed: None = every seed of the files (200); a number keeps the first ones",
                "steps": "assumed: None = the files' 400 steps",
                "noise_levels": "assumed: None = the files' equation-noise std 0.01, 0.05, 0.2",
                "controllers": "assumed: None = every variant of the files",
                "out_dir": ("assumed: the sweeps' folder OUT/PLANT, relative to the working directory (resumable: "
                            "the study run with `dualopt sweep FILE --out results/montecarlo/PLANT` is summarised "
                            "without simulating; a folder of a different sweep is refused); None = a temporary "
                            "folder"),
                "executor": "run: dualopt.sweep executor (does not change results)",
                "workers": "run: worker processes of the executor (does not change results)"}
    mc_notes["out_dir"] = "run: " + mc_notes["out_dir"].removeprefix("assumed: ")
    # each setting of a sweep reruns the whole 200-seed study (a quarter of an hour or more on two cores): the
    # assumptions are declared, with the reason each is held at its value
    mc_ranges = {"seeds": ([None], "not swept: the sample size of the study (200 seeds), not a reading of the "
                                   "claim; the spread of each rate is reported beside it"),
                 "steps": ([None], "not swept: 400 steps as in the thesis's figures; each other horizon reruns the "
                                   "whole study"),
                 "noise_levels": ([None], "not swept: the noise level is already an axis of the study (0.01, 0.05, "
                                          "0.2), each level reported on its own rows"),
                 "controllers": ([None], "not swept: the laws compared; the claim names the dual laws and the STR, "
                                         "which are all in it")}

    def mc_compute(p, runs):
        import tempfile

        sweeps = montecarlo_sweeps(p["files"], p["seeds"], p["steps"], p["noise_levels"], p["controllers"])
        with tempfile.TemporaryDirectory() as tmp:
            out = p["out_dir"] if p["out_dir"] is not None else tmp
            table = run_montecarlo(sweeps, out, executor=p["executor"], workers=p["workers"])
        rows = summarise(table)
        return {"summary": rows, "table": compact_table(table), "report": markdown_table(rows),
                "simulated_s": table.attrs["seconds"], "failed_chunks": table.attrs["failed"]}

    def mc_judge(p, runs, data):
        rows = data["summary"]

        def div(label):
            rates = [r["divergence_rate"] for r in rows if r["controller"] == label]
            return float(np.mean(rates)) if rates else float("nan")

        checks = [compare("divergence rate dual-projection <= str", div("dual-projection"), "<=", div("str")),
                  compare("divergence rate dual-horizon N=5 <= dual-projection", div("dual-horizon N=5"), "<=",
                          div("dual-projection"))]
        errors = sum(r["errors"] for r in rows)
        checks.append(Check("no run raised and no chunk was lost",
                            bool(errors == 0 and not data["failed_chunks"]),
                            {"errors": errors, "lost_chunks": len(data["failed_chunks"])}))
        return checks

    def mc_plot(outcome, path):
        plot_box(outcome.data["table"], path, "sum_sq_tracking_error")

    register(Experiment(id="ext-montecarlo", caption="Monte Carlo: six controllers, three noise levels, (3.37), (5.19)",
                        section="8.2", claim=("dual control of processes with measurement noise (8.2): measured as "
                                              "divergence rates no higher for the dual laws than for the STR"),
                        params=mc_params, notes=mc_notes, ranges=mc_ranges, compute=mc_compute, judge=mc_judge,
                        plot=mc_plot,
                        requires={"controllers": ["str", "dual-projection", "dual-ls", "dual-horizon", "cautious",
                                                  "padilla"]}, chapter=8),
             doc="Extension (section 8.2): noisy plants, Monte Carlo through the sweep machinery")


_register_experiments()
