"""``ext-optimal-integrator``: how far from optimal is every law? (issue 19, section 8.2).

Not a thesis figure: a yardstick. For the integrator with unknown gain

    y(k) = y(k-1) + b u(k-1) + e(k),  e(k) ~ N(0, sigma^2),  b ~ N(b_hat(0), P(0)),

the Bellman-optimal dual control is computable (:mod:`dualopt.optimal`). Every law runs on the
same plant with the same exact Kalman filter for b (least squares with a1 = 1 known,
:func:`dualopt.optimal.kalman_estimator`), from the same priors, with common random numbers
(gains and noise from one seed, :func:`dualopt.optimal.monte_carlo`), and its Monte Carlo loss
E sum_{k=1}^T y(k)^2 is compared with the DP value: ``excess_loss_pct = 100 (mc / dp - 1)``.

Settings (every one a parameter, see ``notes``): priors beta0 = b_hat(0)/sqrt(P(0)) in
{0.25, 0.5, 1, 2, 4} with P(0) = 1, sigma = 1, y(0) = 0; horizons T in {10, 30, 100};
``optimal-dual`` solved and simulated per T. dual-projection and dual-ls at the thesis's
alpha = 0.1, lambda = 1 and at their best (alpha, lambda) on the stated grid (:func:`tuning_grid`), the best chosen
per (beta0, T) on a pilot with its own seeds (so the selection does not favour the evaluation
sample); Goodwin, Wittenmark (thesis setting alpha = 0.1, lambda = 1) and Padilla (alpha = 0,
lambda = 0.8 of section 5.5) the same way, Padilla on its own lambda grid in [0, 1].
dual-horizon (N, cost) in ``horizon_variants`` on the first ``horizon_runs`` seeds (its Newton
solve is ~1000x dearer per run-step than a one-step law).

Through the sweep machinery: the true gain of each run is drawn from the run's own seeded stream
by the registered plant ``integrator-prior-gain`` (:class:`dualopt.optimal.PriorGainIntegrator`),
so one sweep row is one run of one RunConfig (:func:`dualopt.optimal.loop_config`) with its seed,
and the study is sweeps over (prior, law as a ``grid.variant`` or alpha x lambda, seed)
(:func:`sweep_doc`, :func:`dualopt.sweep.run_sweep`). A row keeps metrics, not series: the loss
over T is the row's ``sum_sq_output`` or, for T shorter than the run, its partial sum
``sum_sq_output@T`` (the T-step run with the same seed, for a law that does not know the steps
to go); the turn-off curves come from the first ``trace_runs`` seeds run
again with their series (the same runs, bit for bit), and for dual-horizon from its sweep itself,
which keeps u and b_hat at every step (``sweep.step_values``): its runs are too dear to simulate twice.

Turn-off: with a1 known the Kalman P of b after k steps is P(0) / (1 + P(0) sum u^2 / sigma^2),
so a run's estimate has *stalled* at k while |b_hat(k)| / sqrt(P(k)) < ``stall_beta`` (the hyperstate
stays where the estimate does not give the gain's sign and a cautious input is small); the study
reports the stalled fraction at T (``stall_rate``) and over k (``turnoff``).
"""

from __future__ import annotations

import json
import math
import time

import numpy as np

from dualopt.errors import ConfigError

#: the laws of the table: label -> (controller name, options); tuned ones are added per prior
BASE_LAWS = {
    "one-step-ahead (CE)": ("one-step-ahead", {}),
    "cautious": ("cautious", {}),
    "dual-projection a=0.1 l=1": ("dual-projection", {"alpha": 0.1, "lam": 1.0}),
    "dual-ls a=0.1 l=1": ("dual-ls", {"alpha": 0.1, "lam": 1.0}),
    "goodwin a=0.1 l=1": ("goodwin", {"alpha": 0.1, "lam": 1.0}),
    "wittenmark a=0.1 l=1": ("wittenmark", {"alpha": 0.1, "lam": 1.0}),
    "padilla a=0 l=0.8": ("padilla", {"alpha": 0.0, "lam": 0.8}),  # section 5.5's lambda; (5.10) has no alpha
}
#: the laws tuned on a stated grid (:func:`tuning_grid`), each also at its thesis setting above
TUNED = ("dual-projection", "dual-ls", "wittenmark", "goodwin", "padilla")


def tuning_grid(name: str, p: dict) -> list[tuple[float, float]]:
    """The (alpha, lambda) settings tried for ``name``: tune_alpha x tune_lam, Padilla alpha = 0 x tune_padilla_lam."""
    if name == "padilla":  # (5.10): no input weight, 0 <= lambda <= 1
        return [(0.0, float(lam)) for lam in p["tune_padilla_lam"]]
    return [(float(a), float(lam)) for a in p["tune_alpha"] for lam in p["tune_lam"]]


#: the admissible range of each tuned weight: alpha >= 0 (the input weight of (3.1)), 0 <= lambda <= 1 ((3.1);
#: Padilla's (5.10) too)
ADMISSIBLE = {"alpha": (0.0, math.inf), "lam": (0.0, 1.0)}


def grid_edges(name: str, p: dict, alpha: float, lam: float) -> list[str]:
    """The weights of a best setting (alpha, lam) of ``name`` that sit on an end of its tuning grid (:func:`tuning_grid`)
    which is not an end of the weight's admissible range (:data:`ADMISSIBLE`).

    Such a best is not a best: the grid stops where the range goes on, so a value beyond it may do better.
    An end of the grid that is an end of the range (alpha = 0, lambda = 0 or 1) is a best on that range.
    Padilla's alpha is fixed at 0 ((5.10) has no input weight) and never an edge.

    Parameters
    ----------
    name : str
        A law of :data:`TUNED`.
    p : dict
        The study's parameters (``tune_alpha``, ``tune_lam``, ``tune_padilla_lam``).
    alpha, lam : float
        The best setting.

    Returns
    -------
    list of str
        ``"alpha"`` and/or ``"lam"``, in that order; empty when neither is on an open edge.
    """
    settings = tuning_grid(name, p)
    edges = []
    for key, value in (("alpha", alpha), ("lam", lam)):
        values = sorted({a if key == "alpha" else b for a, b in settings})
        if len(values) < 2:  # a fixed weight, not tuned
            continue
        lo, hi = ADMISSIBLE[key]
        if (value == values[0] and value > lo) or (value == values[-1] and value < hi):
            edges.append(key)
    return edges


OPTIMAL = "optimal-dual"


def _law(name: str, options: dict):
    from dualopt.registry import CONTROLLERS, lookup

    return lookup(CONTROLLERS, name, "controller")(**options)


def _beta_abs(u, b_hat, P0: float, sigma: float) -> np.ndarray:
    """(R, N) |beta(k)| = |b_hat(k)| / sqrt(P(k)) from the (R, N) inputs u and estimates b_hat of the runs.

    A run has stalled (turn-off) while it is below ``stall_beta``. With a1 known the Kalman P of b is
    P(k) = P(0) / (1 + P(0) sum_{j<=k} u(j-1)^2 / sigma^2).
    """
    P = P0 / (1.0 + np.cumsum(u * u, axis=1) * P0 / sigma ** 2)
    return np.abs(b_hat) / np.sqrt(P)


#: the series the dual-horizon sweep keeps at every step for its turn-off curves (``sweep.step_values``)
STEP_VALUES = ("u", "theta_hat[1]")


#: |beta(k)| of the trace runs by their loop (a stall threshold reuses them)
_TRACES: dict = {}


def variant(label: str, name: str, options: dict, T: int) -> dict:
    """The sweep variant of one law at horizon T: label ``"LAW | T=T"``, its controller, options and steps."""
    return {"label": f"{label} | T={T}", "controller": name, "controller_options": dict(options), "steps": int(T)}


def sweep_doc(p: dict, variants: list | None, first_seed: int, n_seeds: int, beta0s=None, base_fields=None,
              axes=None, step_values=()) -> dict:
    """The sweep of ``variants`` over the priors ``beta0s`` (default ``p["beta0s"]``) and seeds first_seed.. (one run per row).

    The base is :func:`dualopt.optimal.loop_config` (the prior-gain integrator, exact Kalman filter)
    with ``base_fields`` over it; the axes are the prior mean ``plant_options.b_hat0`` = beta0 sqrt(P0),
    ``axes`` (e.g. ``alpha`` and ``lam``, batched as per-run weights), the variants (a law and its
    steps) and ``seed``. Row (b_hat0, ..., variant, seed) is :func:`dualopt.optimal.monte_carlo` run ``seed``.
    Every run has ``max(horizons)`` steps unless its variant says otherwise, and the sweep keeps the
    partial sums at the shorter horizons (``sweep.partial_sums``): one run gives the loss at every T
    (:func:`loss_column`). ``step_values`` (series names) adds their values at every step
    (``sweep.step_values``).
    """
    from dualopt.optimal import loop_config

    P0 = float(p["P0"])
    beta0s = p["beta0s"] if beta0s is None else beta0s
    steps = max(int(T) for T in p["horizons"])
    base = loop_config(beta0s[0], steps, sigma=float(p["sigma"]), P0=P0, eta0=float(p["eta0"]))
    base.update(base_fields or {})
    grid: dict = {"plant_options.b_hat0": [float(b) * math.sqrt(P0) for b in beta0s], **(axes or {})}
    if variants is not None:
        grid["variant"] = variants
    grid["seed"] = {"range": [int(first_seed), int(first_seed) + int(n_seeds)]}
    shorter = sorted({int(T) for T in p["horizons"]} - {steps})
    opts = {"chunk_size": int(p["chunk_size"]), **({"partial_sums": shorter} if shorter else {}),
            **({"step_values": list(step_values)} if step_values else {})}
    return {"base": base, "grid": grid, "sweep": opts}


def loss_column(T: int, steps: int) -> str:
    """The table column of the loss sum_{k<=T} y(k)^2 of runs of ``steps`` steps: the whole sum, or its first T terms."""
    from dualopt.metrics import partial_name

    if T == steps:
        return "sum_sq_output"
    if T > steps:
        raise ConfigError("horizons", f"a run of {steps} steps has no loss over T = {T}")
    return partial_name("sum_sq_output", T)


#: the columns of a sweep table the study reads (where the sweep has them), besides the partial sums
KEEP = ("variant", "alpha", "lam", "plant_options.b_hat0", "seed", "steps", "sum_sq_output", "diverged", "error")
#: sweep tables of this process by their document (an assumption point that leaves a sweep unchanged reuses it)
_TABLES: dict = {}


def run_sweep_doc(doc: dict, p: dict, name: str):
    """The table of one sweep of the study (through :func:`dualopt.sweep.run_sweep`), cached per process.

    ``p["sweep_dir"]`` None: a temporary folder; else ``SWEEP_DIR/NAME`` (resumable, see
    :mod:`dualopt.sweep`).
    """
    import tempfile
    from pathlib import Path

    from dualopt.sweep import run_sweep

    key = json.dumps([doc, p["sweep_dir"], name], sort_keys=True)
    if key not in _TABLES:
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) if p["sweep_dir"] is None else Path(p["sweep_dir"]) / name
            # no time pilot (a --max-time limit is still checked): it would simulate the first chunk of up to 4
            # groups at 1 and 32 runs before each of the study's sweeps, serially -- minutes for dual-horizon
            table = run_sweep(doc, out, executor=p["executor"], workers=p["workers"], progress=False, heatmap=False,
                              estimate_time=False)
        cols = [c for c in table.columns if c in KEEP or c.startswith("sum_sq_output@")
                or c.partition("#")[0] in STEP_VALUES]
        kept = table[cols].copy()  # the columns the study reads (the folder has them all)
        if "variant" in kept:
            kept["variant"] = kept["variant"].astype("category")
        _TABLES[key] = kept
    return _TABLES[key]


class SweepCell:
    """The runs of one cell of a sweep table (its rows where the columns ``where`` hold their values), at horizon T.

    Per-run losses sum_{k<=T} y(k)^2 / sigma^2 by seed, from runs of ``steps`` steps
    (:func:`loss_column`); a run has stopped before T when it recorded fewer than T steps (the
    T-step run with its seed stops there too).
    """

    def __init__(self, table, where: dict, T: int, steps: int, sigma: float):
        mask = np.ones(len(table), dtype=bool)
        for col, value in where.items():
            mask &= (table[col] == value).to_numpy()
        t = table[mask].sort_values("seed")
        if t.empty:
            raise ConfigError("sweep", f"no rows where {where}")
        self.seeds = t["seed"].to_numpy()
        self.loss_runs = t[loss_column(T, steps)].to_numpy(dtype=float) / sigma ** 2
        self.stopped = int((t["steps"].to_numpy(dtype=float) < T).sum())  # NaN (an error row) is not a stop
        self.errors = int((t["error"].fillna("").astype(str) != "").sum())
        self.table = t

    def beta_abs(self, steps: int, P0: float, sigma: float) -> np.ndarray:
        """(R, steps) |beta(k)| of the runs (:func:`_beta_abs`) from their per-step columns (``sweep.step_values``)."""
        from dualopt.metrics import step_name

        u, b = ([step_name(name, k) for k in range(1, steps + 1)] for name in STEP_VALUES)
        return _beta_abs(self.table[u].to_numpy(dtype=float), self.table[b].to_numpy(dtype=float), P0, sigma)

    def loss(self) -> tuple[float, float]:
        """Mean and standard error of the loss over the runs."""
        x = self.loss_runs
        return float(x.mean()), float(x.std(ddof=1) / math.sqrt(x.size))


def _paired(cell: SweepCell, other: SweepCell, dp: float) -> tuple[float, float, int]:
    """Common random numbers: mean and SE of the per-run loss difference cell - other over their common seeds,
    in % of the DP value, and the number of common seeds."""
    common, i, j = np.intersect1d(cell.seeds, other.seeds, return_indices=True)
    d = cell.loss_runs[i] - other.loss_runs[j]
    return 100.0 * float(d.mean()) / dp, 100.0 * float(d.std(ddof=1)) / math.sqrt(d.size) / dp, int(common.size)


def _row(label, beta0, T, cell: SweepCell, dp, paired: SweepCell | None = None, ref: tuple | None = None,
         **extra) -> dict:
    """One row of the excess loss; ``paired``: optimal-dual's cell (``paired_excess_pct``), ``ref``: (label, cell)
    of another law on the same seeds (``vs_ref_pct``, this law minus that one)."""
    mean, se = cell.loss()
    row = {"controller": label, "beta0": beta0, "T": T, "runs": int(cell.seeds.size), "mc_value": mean, "mc_se": se,
           "excess_loss_pct": 100.0 * (mean / dp - 1.0), "se": 100.0 * se / dp, "stopped": cell.stopped,
           "errors": cell.errors, "lower_bound": bool(cell.stopped > 0)}
    if paired is not None:  # the per-run difference to optimal-dual's run of the same seed
        row["paired_excess_pct"], row["paired_se"], row["paired_runs"] = _paired(cell, paired, dp)
    if ref is not None and ref[0] != label:
        row["vs_ref"] = ref[0]
        row["vs_ref_pct"], row["vs_ref_se"], _ = _paired(cell, ref[1], dp)
    row.update(extra)
    return row


def run_study(p: dict, log=None) -> dict:
    """The whole study through the sweep machinery; returns the data of the experiment.

    Sweeps (:func:`sweep_doc`, each one run per row): ``optimal-dual`` at every T (its policy
    knows T: one run per T) and the laws per prior, one run of max(horizons) steps giving every T
    (its partial sums; a one-step law does not know the steps to go), seeds ``seed``..``seed + runs - 1``;
    dual-horizon (the first ``horizon_runs`` of those seeds, so paired with the others); the tuning
    pilot, one sweep per law of :data:`TUNED` with alpha and lambda as axes (seeds from ``pilot_seed``,
    disjoint). The turn-off curves come from ``trace_runs`` of the same runs
    simulated once more with their series (:func:`dualopt.optimal.monte_carlo`, the same seeds:
    the same runs bit for bit, tested), since a sweep row keeps metrics, not series.
    """
    from dualopt import optimal
    from dualopt.controllers.optimal import _grid, solution_for

    t_start = time.perf_counter()
    beta0s, horizons = [float(b) for b in p["beta0s"]], sorted(int(T) for T in p["horizons"])
    if not beta0s or not horizons:
        raise ConfigError("beta0s", "needs at least one prior and one horizon")
    steps = max(horizons)
    grid = _grid(p["grid"])
    grid_opts = {k: getattr(grid, k) for k in grid.__dataclass_fields__}
    sigma, P0, eta0, R = float(p["sigma"]), float(p["P0"]), float(p["eta0"]), int(p["runs"])
    seed, stall_beta = int(p["seed"]), float(p["stall_beta"])
    b_hat0 = {b: b * math.sqrt(P0) for b in beta0s}
    spent: dict = {}

    def clock(key, t1):
        spent[key] = spent.get(key, 0.0) + time.perf_counter() - t1

    t1 = time.perf_counter()
    sols, dp_seconds = {}, {}
    for T in horizons:
        t2 = time.perf_counter()
        sols[T] = solution_for(T, grid)
        dp_seconds[T] = time.perf_counter() - t2
    clock("dp", t1)

    # tuning pilot: every law of TUNED on its (alpha, lambda) grid, its own seeds; one sweep per law with
    # alpha and lambda as axes (batched as per-run weights), one run of max(horizons) steps for every T
    t1 = time.perf_counter()
    pilot, pilot_rows = {}, 0
    for name in TUNED:
        settings = tuning_grid(name, p)
        axes = {"alpha": sorted({a for a, _ in settings}), "lam": sorted({lam for _, lam in settings})}
        if len(axes["alpha"]) * len(axes["lam"]) != len(settings):
            raise ConfigError("tune_alpha", "the tuning grid must be a product of alpha and lambda values")
        pilot[name] = run_sweep_doc(sweep_doc(p, None, p["pilot_seed"], p["tune_runs"], base_fields={"controller": name},
                                              axes=axes), p, f"pilot-{name}")
        pilot_rows += len(pilot[name])
    tuning, best = [], {}
    for beta0 in beta0s:
        for name in TUNED:
            for T in horizons:
                scores = {(a, lam): SweepCell(pilot[name], {"alpha": a, "lam": lam,
                                                            "plant_options.b_hat0": b_hat0[beta0]},
                                              T, steps, sigma).loss()[0]
                          for a, lam in tuning_grid(name, p)}
                a, lam = min(scores, key=lambda key: scores[key])
                best[(name, beta0, T)] = (a, lam)
                tuning.append({"controller": name, "beta0": beta0, "T": T, "alpha": a, "lam": lam,
                               "pilot_loss": scores[(a, lam)], "pilot_runs": int(p["tune_runs"]),
                               "pilot_seed": int(p["pilot_seed"]), "grid_edge": grid_edges(name, p, a, lam)})
    clock("tuning", t1)

    # optimal-dual at every T and prior: one sweep (a grid or quadrature setting reruns only this one)
    t1 = time.perf_counter()
    opt_variants = [variant(OPTIMAL, OPTIMAL, {"horizon": T, "sigma": sigma, "grid": grid_opts}, T) for T in horizons]
    opt_table = run_sweep_doc(sweep_doc(p, opt_variants, seed, R), p, "optimal")
    clock("optimal", t1)

    # per prior, one sweep: the laws and their best settings for that prior at every T
    t1 = time.perf_counter()
    tables, laws_of = {}, {}
    for beta0 in beta0s:
        laws = dict(BASE_LAWS)
        for (name, b, _), (a, lam) in best.items():
            if b == beta0:
                laws.setdefault(f"{name} a={a:g} l={lam:g}", (name, {"alpha": a, "lam": lam}))
        variants = [variant(label, name, opts, steps) for label, (name, opts) in laws.items()]  # one run: every T
        tables[beta0] = run_sweep_doc(sweep_doc(p, variants, seed, R, [beta0]), p, f"laws-beta0-{beta0:g}")
        laws_of[beta0] = laws
    clock("laws", t1)

    t1 = time.perf_counter()
    hor_laws = {}
    for N, cost in p["horizon_variants"]:
        hor_laws[f"dual-horizon N={N}" + ("" if cost == "dual" else f" {cost}")] = (
            "dual-horizon", {"horizon": int(N), "cost": cost, "alpha": p["thesis_alpha"], "lam": p["thesis_lam"]})
    hor_table = None
    if hor_laws:
        hor_variants = [variant(label, name, opts, steps) for label, (name, opts) in hor_laws.items()]
        hor_table = run_sweep_doc(sweep_doc(p, hor_variants, seed, p["horizon_runs"], step_values=STEP_VALUES), p,
                                  "horizon")
    clock("dual_horizon", t1)

    optimal_rows, rows, turnoff = [], [], {}
    t1 = time.perf_counter()
    for beta0 in beta0s:
        if log:
            log(f"  beta0 = {beta0:g}")
        dp = {T: sols[T].optimal_loss(beta0, eta0) for T in horizons}
        opt = {T: SweepCell(opt_table, {"variant": f"{OPTIMAL} | T={T}", "plant_options.b_hat0": b_hat0[beta0]},
                            T, T, sigma) for T in horizons}  # its policy knows T: one run per T
        curves = {}

        def trace(label, name, opts, n_steps, runs):
            key = json.dumps([name, opts, beta0, n_steps, runs, seed, eta0, sigma, P0], sort_keys=True)
            if key not in _TRACES:
                mc = optimal.monte_carlo(_law(name, opts), beta0, n_steps, runs, seed, eta0=eta0, sigma=sigma, P0=P0,
                                         engine="auto")
                _TRACES[key] = _beta_abs(mc.result.series["u"], mc.b_hat, P0, sigma)
            return _TRACES[key] < stall_beta

        for T in horizons:
            mean, se = opt[T].loss()
            optimal_rows.append({"beta0": beta0, "T": T, "dp_value": dp[T], "mc_value": mean, "mc_se": se,
                                 "runs": R, "z": (mean - dp[T]) / se, "stopped": opt[T].stopped})
            stalled = trace(OPTIMAL, OPTIMAL, {"horizon": T, "sigma": sigma, "grid": grid_opts}, T,
                            min(int(p["trace_runs"]), R))
            if T == steps:
                curves[OPTIMAL] = stalled.mean(axis=0).tolist()
            rows.append(_row(OPTIMAL, beta0, T, opt[T], dp[T], stall_rate=float(stalled[:, T - 1].mean()),
                             stall_runs=int(stalled.shape[0])))
        table = tables[beta0]
        tuned_label = {(name, T): f"{name} a={best[(name, beta0, T)][0]:g} l={best[(name, beta0, T)][1]:g}"
                       for name in TUNED for T in horizons}
        for source, group, runs in ((table, laws_of[beta0], R), (hor_table, hor_laws, int(p["horizon_runs"]))):
            for label, (name, opts) in group.items():
                best_for = {T: n for n in TUNED for T in horizons if tuned_label[(n, T)] == label}
                listed = label in BASE_LAWS or label in hor_laws  # else a best setting only
                where = {"variant": f"{label} | T={steps}", "plant_options.b_hat0": b_hat0[beta0]}
                if source is table:
                    stalled = trace(label, name, opts, steps, min(int(p["trace_runs"]), runs))
                else:  # dual-horizon: every run of its sweep, from the u and b_hat it kept at every step
                    stalled = SweepCell(source, where, steps, steps, sigma).beta_abs(steps, P0, sigma) < stall_beta
                curves[label] = stalled.mean(axis=0).tolist()
                for T in horizons:
                    cell = SweepCell(source, where, T, steps, sigma)
                    shown = ([label] if listed else []) + ([f"{best_for[T]} best"] if T in best_for else [])
                    ref = None  # dual-horizon: against its first variant on the same seeds (ranks the horizons)
                    if source is not table and hor_laws:
                        first = next(iter(hor_laws))
                        ref = (first, SweepCell(source, {"variant": f"{first} | T={steps}",
                                                         "plant_options.b_hat0": b_hat0[beta0]}, T, steps, sigma))
                    for lab in shown:
                        edge = ({"grid_edge": grid_edges(best_for[T], p, *best[(best_for[T], beta0, T)])}
                                if T in best_for and lab == f"{best_for[T]} best" else {})
                        rows.append(_row(lab, beta0, T, cell, dp[T], paired=opt[T], ref=ref,
                                         stall_rate=float(stalled[:, T - 1].mean()),
                                         stall_runs=int(stalled.shape[0]), name=name, **opts, **edge))
        turnoff[str(beta0)] = curves
    clock("traces", t1)
    spent["total"] = time.perf_counter() - t_start
    return {"optimal": optimal_rows, "rows": rows, "tuning": tuning, "turnoff": turnoff,
            "policy_map": policy_maps(sols[30 if 30 in sols else steps], 30 if 30 in sols else steps, p),
            "dp_seconds": dp_seconds, "seconds": spent, "grid": grid_opts,
            "sweeps": {"optimal": int(len(opt_table)), "laws": int(sum(len(t) for t in tables.values())), "horizon": 0 if hor_table is None else int(len(hor_table)),
                       "pilot": int(pilot_rows)}}


def policy_maps(sol, steps_to_go: int, p: dict) -> dict:
    """Normalised inputs v = sqrt(P) u / sigma over (eta, beta): optimal (``steps_to_go``), cautious, dual-ls."""
    from dualopt.controllers.base import StepContext

    eta = np.linspace(-4.0, 4.0, 81)
    beta = np.linspace(0.0, 4.0, 41)
    E, B = np.meshgrid(eta, beta, indexing="ij")
    v_opt = sol.v_at(steps_to_go, E, B)
    v_cautious = -B * E / (1.0 + B * B)  # (5.3) normalised
    e, b = E.ravel(), B.ravel()
    P = np.zeros((e.size, 2, 2))
    P[:, 1, 1] = 1.0  # P(b) = 1, sigma = 1: v = u
    ctx = StepContext.from_arrays(np.stack([np.ones_like(b), b], 1), e[:, None], np.zeros(e.size), 1, 1, P=P,
                                  estimator="rls")
    law = _law("dual-ls", {"alpha": p["thesis_alpha"], "lam": p["thesis_lam"]})
    law.reset(e.size, 1, 1)
    v_dual = law.control(ctx).u.reshape(E.shape)
    return {"eta": eta.tolist(), "beta": beta.tolist(), "steps_to_go": steps_to_go, "optimal": v_opt.tolist(),
            "cautious": v_cautious.tolist(), "dual-ls a=0.1 l=1": v_dual.tolist()}


def markdown_table(data: dict) -> str:
    """Excess loss over the optimum, % (SE), one line per law and T, one column per prior."""
    beta0s = sorted({r["beta0"] for r in data["rows"]})
    lines = ["| law | T | " + " | ".join(f"beta0={b:g}" for b in beta0s) + " |",
             "|---|---|" + "---|" * len(beta0s)]
    keys = list(dict.fromkeys((r["controller"], r["T"]) for r in data["rows"]))
    for label, T in sorted(keys, key=lambda k: (k[1], k[0])):
        cells = []
        for b in beta0s:
            r = [x for x in data["rows"] if x["controller"] == label and x["T"] == T and x["beta0"] == b]
            if not r:
                cells.append("")
                continue
            r = r[0]
            mark = " (stopped runs: lower bound)" if r["lower_bound"] else ""
            if r.get("grid_edge"):  # the best on the grid sits on an open end of it (grid_edges)
                mark += f" (grid edge: {', '.join(r['grid_edge'])})"
            cells.append(f"{r['excess_loss_pct']:.3g} ({r['se']:.2g}){mark}")
        lines.append(f"| {label} | {T} | " + " | ".join(cells) + " |")
    opt = ["", "| beta0 | T | DP value | MC optimal-dual | MC SE | z |", "|---|---|---|---|---|---|"]
    for o in data["optimal"]:
        opt.append(f"| {o['beta0']:g} | {o['T']} | {o['dp_value']:.4g} | {o['mc_value']:.4g} | {o['mc_se']:.2g} | "
                   f"{o['z']:+.2f} |")
    return "\n".join(lines + opt)


def plot(outcome, path) -> None:
    """Excess loss vs beta0 per law (one panel per T), the policy maps, the turn-off curves."""
    from dualopt.experiments.base import pyplot

    plt = pyplot()
    d = outcome.data
    horizons = sorted({r["T"] for r in d["rows"]})
    fig, axes = plt.subplots(3, max(3, len(horizons)), figsize=(15, 13))
    labels = list(dict.fromkeys(r["controller"] for r in d["rows"]))
    for col, T in enumerate(horizons):
        ax = axes[0, col]
        for i, label in enumerate(labels):
            rs = sorted((r for r in d["rows"] if r["controller"] == label and r["T"] == T), key=lambda r: r["beta0"])
            if not rs:
                continue
            x = [r["beta0"] for r in rs]
            y = [max(r["excess_loss_pct"], 0.01) for r in rs]
            ax.errorbar(x, y, yerr=[r["se"] for r in rs], marker="o", ms=3, lw=1, capsize=2, label=label,
                        color=f"C{i % 10}", ls="-" if i < 10 else "--")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xticks(sorted({r["beta0"] for r in d["rows"]}))
        ax.set_xticklabels([f"{b:g}" for b in sorted({r["beta0"] for r in d["rows"]})])
        ax.minorticks_off()
        ax.set_xlabel("beta0 = b_hat(0)/sqrt(P(0))")
        ax.set_ylabel("excess loss over the DP optimum, % (floor 0.01)")
        ax.set_title(f"T = {T}")
        ax.grid(alpha=0.3, which="both")
        if col == 0:
            ax.legend(fontsize=6, loc="upper right")
    pm = d["policy_map"]
    extent = [pm["beta"][0], pm["beta"][-1], pm["eta"][0], pm["eta"][-1]]
    for col, key in enumerate(("optimal", "cautious", "dual-ls a=0.1 l=1")):
        ax = axes[1, col]
        im = ax.imshow(np.asarray(pm[key]), origin="lower", aspect="auto", extent=extent, cmap="RdBu", vmin=-4, vmax=4)
        ax.set_title(f"v = sqrt(P) u / sigma: {key}" + (f" ({pm['steps_to_go']} steps to go)" if key == "optimal"
                                                        else ""), fontsize=9)
        ax.set_xlabel("beta = b_hat / sqrt(P)")
        ax.set_ylabel("eta = y / sigma")
        fig.colorbar(im, ax=ax)
    priors = list(d["turnoff"])
    for col, b in enumerate([priors[0], priors[len(priors) // 2], priors[-1]][: axes.shape[1]]):
        ax = axes[2, col]
        for i, (label, curve) in enumerate(d["turnoff"][b].items()):
            ax.plot(np.arange(1, len(curve) + 1), curve, lw=1, label=label, color=f"C{i % 10}",
                    ls="-" if i < 10 else "--")
        ax.set_title(f"turn-off: fraction of runs with |b_hat|/sqrt(P) < {outcome.params['stall_beta']:g}, "
                     f"beta0 = {b}", fontsize=9)
        ax.set_xlabel("k")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        if col == 0:
            ax.legend(fontsize=6, loc="upper right")
    fig.suptitle(f"{outcome.id}: excess loss over the Bellman optimum, policy, turn-off", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _register() -> None:
    try:
        from dualopt.experiments.base import Check, Experiment, register
    except ImportError:  # pragma: no cover
        return

    params = {"beta0s": [0.25, 0.5, 1.0, 2.0, 4.0], "horizons": [10, 30, 100], "runs": 10_000, "seed": 0,
              "sigma": 1.0, "P0": 1.0, "eta0": 0.0, "grid": None,
              "tune_alpha": [0.0, 0.0001, 0.001, 0.01, 0.1, 1.0], "tune_lam": [0.0, 0.01, 0.1, 1.0],
              "tune_padilla_lam": [0.0, 0.2, 0.4, 0.6, 0.8, 1.0], "tune_runs": 1000,
              "thesis_alpha": 0.1, "thesis_lam": 1.0,
              "horizon_variants": [[1, "dual"], [2, "dual"], [5, "dual"], [10, "dual"], [2, "expected"]],
              "horizon_runs": 200, "stall_beta": 1.0,
              "pilot_seed": 1_000_000, "trace_runs": 1000, "chunk_size": 10_000,
              "sweep_dir": None, "executor": "inprocess", "workers": None}
    notes = {"beta0s": "stated: issue 19 (beta0 = b_hat(0)/sqrt(P(0)) in {0.25, 0.5, 1, 2, 4})",
             "horizons": "stated: issue 19 (T in {10, 30, 100})",
             "runs": "stated: issue 19 (>= 10^4 runs, common random numbers)",
             "seed": "assumed: seed of the gains and noise (SeedSequence children)",
             "sigma": "assumed: sigma = 1 (the DP is scale-free; the thesis laws are not, and their least-squares "
                      "P is the Kalman P only for sigma = 1)",
             "P0": "assumed: P(0) = 1, so b_hat(0) = beta0",
             "eta0": "assumed: y(0) = 0",
             "grid": "assumed: None = the default dualopt.optimal.Grid (bounds and rules in its docstring)",
             "tune_alpha": ("assumed: the alpha grid of the best-tuned dual-projection, dual-ls, Wittenmark, Goodwin, "
                            "down to alpha = 0 (Lemma 1's half-line bracket): the previous grid's smallest alpha, "
                            "0.001, was the best one for every beta0 <= 2"),
             "tune_lam": "assumed: the lambda grid of the best-tuned dual-projection, dual-ls, Wittenmark, Goodwin",
             "tune_padilla_lam": ("assumed: Padilla's lambda grid (alpha = 0: (5.10) has no input weight); "
                                  "lambda = 0 is cautious control, 1 certainty equivalence, 0.8 section 5.5's"),
             "tune_runs": "assumed: pilot runs per grid point (seed + 1, not the evaluation runs)",
             "thesis_alpha": "stated: alpha = 0.1 of section 3.5",
             "thesis_lam": "stated: lambda = 1 of section 3.5",
             "horizon_variants": ("assumed: dual-horizon (N, cost) with N in {1, 2, 5, 10} and the 'dual' cost (the "
                                  "issue's N), and N = 2 with the 'expected' cost"),
             "horizon_runs": "assumed: 200 runs for dual-horizon (its solve is ~1000x slower than a one-step law)",
             "pilot_seed": ("assumed: first seed of the tuning pilot's runs (seeds pilot_seed.., disjoint from the "
                            "evaluation seeds seed..seed + runs - 1, so the selection does not favour the evaluation "
                            "sample)"),
             "trace_runs": ("assumed: runs (the first seeds of the evaluation) simulated again with their series for "
                            "the turn-off curves and stall rates"),
             "chunk_size": "run: runs per engine call of the sweeps (results are the same for any chunk size)",
             "sweep_dir": ("run: None = the sweeps in a temporary folder; a folder keeps them (SWEEP_DIR/NAME, "
                           "resumable through dualopt.sweep)"),
             "executor": "run: dualopt.sweep executor (inprocess, processes, dask; does not change results)",
             "workers": "run: worker processes of the executor (does not change results)",
             "stall_beta": ("assumed: a run's b estimate has stalled (turned off) at k while |b_hat(k)|/sqrt(P(k)) "
                            "< 1: the estimate does not yet give the gain's sign at one standard deviation")}

    whole = "not swept: each value reruns every law's sweep, i.e. the whole study"
    ranges = {
        "grid": ([None, {"n_eta": 81, "n_beta": 61}, {"n_quad": 40}, {"eta_max": 12.0, "n_eta": 61}],
                 "the DP's state grid refined 2x on both axes, the Gauss-Hermite order doubled, the eta bound raised "
                 "to 12 at the same spacing: the settings the validation bounds (< 0.5 % on the loss); each reruns the "
                 "DP and the optimal-dual sweep only (the laws' sweeps are reused)"),
        "stall_beta": ([1.0, 0.5, 2.0], "the gain's sign given at half, one and two standard deviations; reads the "
                                        "same traces"),
        "sigma": ([1.0], whole + " (plausible: 0.1-10; the DP is scale-free, the thesis laws' fixed alpha, lambda "
                                 "are not, so their excess depends on it)"),
        "P0": ([1.0], whole + " (plausible: 0.1-10 at the same beta0; it scales the gain, like sigma)"),
        "eta0": ([0.0], whole + " (plausible: |y(0)| up to 3 sigma; y(0) = 0 is the regulation problem's start)"),
        "seed": ([0], "not swept: the sample, not a reading of the claim; every mean has its SE beside it"),
        "tune_alpha": ([params["tune_alpha"]], whole + " (plausible: any grid over 0..1)"),
        "tune_lam": ([[0.0, 0.01, 0.1, 1.0]], whole + " (plausible: 0..10)"),
        "tune_padilla_lam": ([[0.0, 0.2, 0.4, 0.6, 0.8, 1.0]], whole + " (the whole admissible range [0, 1] in "
                                                                       "steps of 0.2)"),
        "tune_runs": ([1000], whole + " (the pilot's sample; 500-5000 plausible)"),
        "pilot_seed": ([1_000_000], "not swept: any seeds disjoint from the evaluation's"),
        "trace_runs": ([1000], "not swept: the sample of the turn-off curves (a proportion's SE <= 1.6 % at 1000)"),
        "horizon_variants": ([params["horizon_variants"]], "not swept: the variants compared (each its own row)"),
        "horizon_runs": ([params["horizon_runs"]], "not swept: dual-horizon's sample (its SE is reported)"),
    }

    def compute(p, runs):
        data = run_study(p)
        data["report"] = markdown_table(data)
        return data

    def judge(p, runs, data):
        z = [o["z"] for o in data["optimal"]]
        checks = [Check("optimal-dual Monte Carlo within 3 SE of the DP value at every (beta0, T)",
                        bool(max(abs(x) for x in z) < 3), {"max |z|": max(abs(x) for x in z)})]
        others = [r for r in data["rows"] if r["controller"] != OPTIMAL and not r["lower_bound"]]
        worst = min((r["excess_loss_pct"] / r["se"] if r["se"] > 0 else math.inf) for r in others)
        checks.append(Check("no law's Monte Carlo loss below the DP value by more than 3 SE",
                            bool(worst > -3), {"min excess / se": worst}))
        return checks

    register(Experiment(id="ext-optimal-integrator", section="8.2",
                        caption="Excess loss of every law over the Bellman-optimal dual control, integrator with "
                                "unknown gain",
                        claim="The combined performance index may be extended from one step to multistep. That may "
                              "approach the case of optimal adaptive control.",
                        params=params, notes=notes, ranges=ranges, compute=compute, judge=judge, plot=plot,
                        requires={"controllers": ["optimal-dual", "one-step-ahead", "cautious", "dual-projection",
                                                  "dual-ls", "goodwin", "wittenmark", "padilla", "dual-horizon"]},
                        chapter=8),
             doc="Extension (section 8.2, issue 19): every law against the Bellman-optimal dual control")


_register()
