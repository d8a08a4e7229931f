"""The experiment type, verdict helpers and report writing.

An :class:`Experiment` is one thesis figure or table: its caption, the
thesis's claim about it (one sentence, with the section), the full
configuration, and every quantity the text leaves open as a *named*
parameter (``params``), each with a note saying whether the thesis states it
or what was assumed (``notes``). :meth:`Experiment.run` simulates (or, for
the analytic figures of chapters 3, 4 and 6, computes) it and judges the
claim **from the data**: a list of :class:`Check` objects whose outcome is
computed from the measured numbers, folded into a :class:`Verdict`:

``holds``
    every check holds;
``does not hold``
    at least one check fails (the measured numbers say by how much);
``not checkable``
    a required controller or estimator is not registered (yet), or the
    claim cannot be measured; the reason says which.

:func:`write_outcome` writes ``ID.json`` (series of every run, config,
metrics, verdict) and ``ID.png``; :func:`write_report` writes
``REPORT.md`` with relative links only.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from dualopt.errors import ConfigError
from dualopt.result import SimulationResult, _jsonable

HOLDS = "holds"
FAILS = "does not hold"
UNCHECKABLE = "not checkable"


# ------------------------------------------------------------------ verdicts
@dataclass
class Check:
    """One measurable part of a claim.

    Parameters
    ----------
    name : str
        Short description of what is compared (e.g. ``"dual < STR"``).
    holds : bool or None
        Outcome computed from the data; ``None`` = could not be measured.
    measured : dict
        The numbers the outcome was computed from.
    detail : str
        Optional explanation (e.g. why a check cannot be measured).
    """

    name: str
    holds: bool | None
    measured: dict = field(default_factory=dict)
    detail: str = ""

    def to_dict(self) -> dict:
        return _jsonable({"name": self.name, "holds": self.holds, "measured": self.measured, "detail": self.detail})


@dataclass
class Verdict:
    """The verdict on a claim: ``status`` in {holds, does not hold, not checkable}."""

    status: str
    reason: str
    checks: list[Check] = field(default_factory=list)

    @classmethod
    def from_checks(cls, checks: list[Check]) -> "Verdict":
        """Fold checks: any failure -> does not hold; all hold -> holds; else not checkable."""
        if not checks:
            return cls(UNCHECKABLE, "no measurable check", [])
        failed = [c for c in checks if c.holds is False]
        unknown = [c for c in checks if c.holds is None]
        if failed:
            return cls(FAILS, "; ".join(f"fails: {c.name}" + (f" ({c.detail})" if c.detail else "")
                                        for c in failed), checks)
        if unknown:
            return cls(UNCHECKABLE, "; ".join(f"not measurable: {c.name}" + (f" ({c.detail})" if c.detail else "")
                                              for c in unknown), checks)
        return cls(HOLDS, "all checks hold: " + "; ".join(c.name for c in checks), checks)

    def to_dict(self) -> dict:
        return {"status": self.status, "reason": self.reason, "checks": [c.to_dict() for c in self.checks]}


def compare(name: str, left: float, op: str, right: float, **extra) -> Check:
    """A check ``left op right`` (op in ``<, <=, >, >=``) on measured numbers."""
    ops = {"<": np.less, "<=": np.less_equal, ">": np.greater, ">=": np.greater_equal}
    left, right = float(left), float(right)
    if not (np.isfinite(left) and np.isfinite(right)):
        return Check(name, None, {"left": left, "right": right, **extra}, "non-finite value")
    return Check(name, bool(ops[op](left, right)), {"left": left, "op": op, "right": right, **extra})


# ------------------------------------------------------------------ helpers on results
def tracking_sse(res: SimulationResult, k_from: int = 1, k_to: int | None = None) -> float:
    """:math:`\\sum_{k_{from} \\le k \\le k_{to}} (y(k) - y^*(k))^2` of one run."""
    k = res.series["k"]
    sel = (k >= k_from) & (k <= (k_to if k_to is not None else np.inf))
    return float(np.sum((res.series["y"][sel] - res.series["y_ref"][sel]) ** 2))


def max_abs_error(res: SimulationResult, k_from: int = 1, k_to: int | None = None) -> float:
    """:math:`\\max |y(k) - y^*(k)|` over a window of one run."""
    k = res.series["k"]
    sel = (k >= k_from) & (k <= (k_to if k_to is not None else np.inf))
    if not np.any(sel):
        return float("nan")
    return float(np.max(np.abs(res.series["y"][sel] - res.series["y_ref"][sel])))


def param_error(res: SimulationResult) -> np.ndarray:
    """:math:`\\|\\hat\\theta(k) - \\theta(k)\\|_2` for every recorded k."""
    return np.linalg.norm(res.series["theta_hat"] - res.series["theta_true"], axis=1)


def mean_param_error(res: SimulationResult, k_from: int = 1, k_to: int | None = None) -> float:
    """Mean over a window of :func:`param_error`."""
    k = res.series["k"]
    sel = (k >= k_from) & (k <= (k_to if k_to is not None else np.inf))
    err = param_error(res)[sel]
    return float(np.mean(err)) if err.size else float("nan")


def param_error_at(res: SimulationResult, k: int) -> float:
    """:func:`param_error` at time k (nan if the run stopped before)."""
    idx = np.flatnonzero(res.series["k"] == k)
    return float(param_error(res)[idx[0]]) if idx.size else float("nan")


# ------------------------------------------------------------------ the experiment type
@dataclass
class Outcome:
    """What :meth:`Experiment.run` returns: runs, extra data, verdict."""

    experiment: "Experiment"
    params: dict
    runs: dict[str, SimulationResult]
    run_configs: dict[str, dict]
    data: dict
    verdict: Verdict
    elapsed_s: float

    @property
    def id(self) -> str:
        return self.experiment.id

    def measured(self) -> dict:
        """All measured numbers of all checks, flattened ``check name -> measured``."""
        return {c.name: c.measured for c in self.verdict.checks}

    def to_dict(self) -> dict:
        exp = self.experiment
        return _jsonable({
            "id": exp.id,
            "caption": exp.caption,
            "section": exp.section,
            "claim": exp.claim,
            "params": self.params,
            "assumptions": exp.assumption_lines(self.params),
            "config": self.run_configs,
            "runs": {label: res.to_dict() for label, res in self.runs.items()},
            "metrics": {label: res.metrics for label, res in self.runs.items()},
            "data": self.data,
            "verdict": self.verdict.to_dict(),
            "elapsed_s": self.elapsed_s,
        })


@dataclass
class Experiment:
    """One thesis figure or table.

    Parameters
    ----------
    id : str
        ``"fig3.8"`` etc.
    caption : str
        The figure caption (from the list of figures / the figure).
    section : str
        Section of the thesis the claim comes from.
    claim : str
        The thesis's claim about the figure, one sentence (quoted or closely
        paraphrased).
    params : dict
        Every setting of the experiment, by name: the ones the thesis states
        and the ones it leaves open (initial states, horizon, y* at k = 0,
        stop rules, noise, ...). Overridable in :meth:`run`.
    notes : dict
        ``param name -> "stated: ..." | "assumed: ..."``: where each value comes from.
    build : callable, optional
        ``build(params) -> {label: RunConfig dict}`` for closed-loop experiments.
    compute : callable, optional
        ``compute(params, runs) -> data dict`` (analysis figures, searches).
    judge : callable
        ``judge(params, runs, data) -> list[Check]``.
    plot : callable
        ``plot(outcome, path)``.
    requires : dict
        ``{"controllers": [...], "estimators": [...]}`` names that must be registered.
    styles : dict
        Label -> matplotlib line style (the thesis's where it names them).
    """

    id: str
    caption: str
    section: str
    claim: str
    params: dict
    notes: dict
    judge: Callable
    plot: Callable
    build: Callable | None = None
    compute: Callable | None = None
    requires: dict = field(default_factory=dict)
    styles: dict = field(default_factory=dict)
    chapter: int = 0
    doc: str = ""

    def __post_init__(self):
        missing_notes = [k for k in self.params if k not in self.notes]
        if missing_notes:
            raise ValueError(f"{self.id}: params without a note: {missing_notes}")

    def resolve(self, overrides: dict | None = None) -> dict:
        """Parameters with ``overrides`` applied; unknown names raise ConfigError."""
        p = dict(self.params)
        for key, val in (overrides or {}).items():
            if key not in p:
                raise ConfigError(f"{self.id}.{key}", f"unknown parameter; known: {', '.join(sorted(p))}")
            p[key] = val
        return p

    def missing(self) -> list[str]:
        """Required controllers/estimators not registered, as ``"controller X"`` strings."""
        from dualopt import registry

        registry.load_all()
        out = []
        for kind, table in (("controller", registry.CONTROLLERS), ("estimator", registry.ESTIMATORS)):
            for name in self.requires.get(kind + "s", []):
                if name not in table:
                    out.append(f"{kind} {name}")
        return out

    def assumption_lines(self, params: dict | None = None) -> list[str]:
        """``name = value (note)`` for every parameter whose note says it is assumed."""
        params = self.params if params is None else params
        return [f"{k} = {_short(params[k])} ({self.notes[k]})" for k in params
                if self.notes[k].startswith("assumed")]

    def run(self, **overrides) -> Outcome:
        """Simulate / compute the experiment and judge its claim from the data."""
        from dualopt.simulate import run_config

        t0 = time.perf_counter()
        params = self.resolve(overrides)
        missing = self.missing()
        runs: dict[str, SimulationResult] = {}
        configs: dict[str, dict] = {}
        data: dict = {}
        if missing:
            verdict = Verdict(UNCHECKABLE, "; ".join(f"{m} not available" for m in missing))
            return Outcome(self, params, runs, configs, data, verdict, time.perf_counter() - t0)
        if self.build is not None:
            configs = self.build(params)
            for label, cfg in configs.items():
                runs[label] = run_config(dict(cfg)).run(0)
        if self.compute is not None:
            data = self.compute(params, runs)
        verdict = Verdict.from_checks(self.judge(params, runs, data))
        return Outcome(self, params, runs, configs, data, verdict, time.perf_counter() - t0)


def _short(value) -> str:
    text = json.dumps(_jsonable(value)) if not isinstance(value, str) else value
    return text if len(text) <= 80 else text[:77] + "..."


# ------------------------------------------------------------------ plotting
def pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


PANEL_LABELS = {
    "output": "output y(k)",
    "input": "input u(k-1)",
    "params": "parameter estimates",
    "error": "|theta_hat(k) - theta(k)|",
    "lam": "lambda(k-1)",
    "model": "plant / model output",
}


def plot_closed_loop(outcome: Outcome, path, panels=("output", "input", "params"), params_of=None):
    """Figure of the runs of a closed-loop experiment.

    Parameters
    ----------
    outcome : Outcome
    path : str or Path
    panels : sequence of {"output", "input", "params", "error", "lam", "model"}
    params_of : list of str, optional
        Labels whose parameter estimates are drawn (default: all runs).
    """
    plt = pyplot()
    exp = outcome.experiment
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 2.4 * len(panels) + 0.6), sharex=True, squeeze=False)
    axes = axes[:, 0]
    labels = list(outcome.runs)
    for ax, panel in zip(axes, panels):
        ref_done = False
        for idx, label in enumerate(labels):
            s = outcome.runs[label].series
            ls = exp.styles.get(label, ["-", ":", "-.", "--"][idx % 4])
            col = f"C{idx}"
            if panel == "output":
                if not ref_done:
                    ax.plot(s["k"], s["y_ref"], color="0.65", lw=0.8, label="y*(k)")
                    ref_done = True
                ax.plot(s["k"], s["y"], ls, color=col, lw=1.1, label=label)
            elif panel == "input":
                ax.plot(s["k"], s["u"], ls, color=col, lw=1.0, label=label)
            elif panel == "error":
                ax.semilogy(s["k"], np.maximum(param_error(outcome.runs[label]), 1e-16), ls, color=col, lw=1.0,
                            label=label)
            elif panel == "lam" and "lam" in s:
                ax.plot(s["k"], s["lam"], ls, color=col, lw=1.0, label=label)
            elif panel == "model":
                ax.plot(s["k"], s["y"], ls, color=col, lw=1.1, label=f"{label}: plant y_p")
                if "y_m" in s:
                    ax.plot(s["k"], s["y_m"], "--", color=f"C{idx + 3}", lw=0.9, label=f"{label}: model y_m")
            elif panel == "params" and (params_of is None or label in params_of):
                th, tt = s["theta_hat"], s["theta_true"]
                names = _param_names(outcome.runs[label], th.shape[1])
                for i in range(th.shape[1]):
                    ax.plot(s["k"], th[:, i], ls, color=f"C{(i + idx * th.shape[1]) % 10}", lw=1.0,
                            label=f"{label}: {names[i]}")
                if idx == 0:
                    for i in range(tt.shape[1]):
                        ax.plot(s["k"], tt[:, i], color="0.3", lw=0.6, ls="--",
                                label="true values" if i == 0 else None)
        ax.set_ylabel(PANEL_LABELS[panel])
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6.5, loc="best", ncol=2)
    axes[-1].set_xlabel("k")
    fig.suptitle(f"{exp.id}: {exp.caption}"[:110], fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=72)
    plt.close(fig)


def plot_message(outcome: Outcome, path) -> None:
    """Placeholder figure for an experiment that could not be run."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 2))
    ax.axis("off")
    ax.text(0.5, 0.5, f"{outcome.id}: {outcome.verdict.status}\n{outcome.verdict.reason}", ha="center",
            va="center", wrap=True, fontsize=9)
    fig.savefig(path, dpi=72)
    plt.close(fig)


def _param_names(res: SimulationResult, p: int) -> list[str]:
    try:
        n = len(res.config["resolved"]["plant"]["a"])
    except (KeyError, TypeError):
        n = p // 2
    return [f"a{i + 1}" for i in range(n)] + [f"b{j + 1}" for j in range(p - n)]


# ------------------------------------------------------------------ writing
def write_outcome(outcome: Outcome, out_dir) -> tuple[Path, Path]:
    """Write ``ID.json`` and ``ID.png`` into ``out_dir``; returns the two paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jpath, ppath = out / f"{outcome.id}.json", out / f"{outcome.id}.png"
    jpath.write_text(json.dumps(outcome.to_dict(), indent=None, separators=(",", ":")))
    if outcome.runs or outcome.data:
        outcome.experiment.plot(outcome, ppath)
    else:
        plot_message(outcome, ppath)
    return jpath, ppath


def _fmt(v) -> str:
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if not np.isfinite(v):
            return str(v)
        return f"{v:.4g}"
    if isinstance(v, np.ndarray):
        return _fmt(v.tolist())
    if isinstance(v, dict):
        return ", ".join(f"{k}={_fmt(x)}" for k, x in v.items())
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def measured_text(outcome: Outcome) -> str:
    """The measured numbers of every check, compact (for the report table)."""
    parts = []
    for c in outcome.verdict.checks:
        mark = {True: "ok", False: "FAIL", None: "n/a"}[c.holds]
        parts.append(f"{c.name}: {_fmt(c.measured)} [{mark}]")
    return "; ".join(parts) if parts else "-"


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def report_table(outcomes: list[Outcome]) -> str:
    """The Markdown table of the report: id, claim, measured, verdict."""
    lines = ["| id | claim (section) | measured | verdict | assumptions |", "|---|---|---|---|---|"]
    for o in outcomes:
        e = o.experiment
        verdict = o.verdict.status if o.verdict.status != UNCHECKABLE else f"{UNCHECKABLE}: {o.verdict.reason}"
        assumed = ", ".join(f"`{k}`" for k in o.params if e.notes[k].startswith("assumed")) or "-"
        lines.append(f"| [{e.id}]({e.id}.png) | {_cell(e.claim)} ({e.section}) | {_cell(measured_text(o))} | "
                     f"**{_cell(verdict)}** | {assumed} (see [{e.id}](#{e.id.replace('.', '')})) |")
    return "\n".join(lines)


def summary_table(outcomes: list[Outcome]) -> str:
    """A short plain-text table (id, verdict, seconds) for the terminal."""
    w = max([len(o.id) for o in outcomes] + [2])
    lines = [f"{'id':{w}s}  {'verdict':14s}  {'s':>5s}  reason"]
    for o in outcomes:
        lines.append(f"{o.id:{w}s}  {o.verdict.status:14s}  {o.elapsed_s:5.2f}  {o.verdict.reason[:90]}")
    return "\n".join(lines)


def write_report(outcomes: list[Outcome], out_dir, extra_sections: list[str] | None = None) -> Path:
    """Write ``REPORT.md``: the table, then each experiment's configuration and assumptions."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    counts = {s: sum(o.verdict.status == s for o in outcomes) for s in (HOLDS, FAILS, UNCHECKABLE)}
    parts = [
        "# Reproduction report: He (1989), *A Dual Adaptive Control for Linear Systems*",
        "",
        "Generated by `dualopt reproduce`. Every verdict is computed from the simulated data "
        "(see each experiment's checks in `ID.json`); nothing is tuned to the thesis's numbers. "
        f"Verdicts: {counts[HOLDS]} hold, {counts[FAILS]} do not hold, {counts[UNCHECKABLE]} not checkable.",
        "",
        report_table(outcomes),
        "",
        "## Experiments: settings and assumptions",
        "",
    ]
    for o in outcomes:
        e = o.experiment
        parts += [f'<a id="{e.id.replace(".", "")}"></a>', "", f"### {e.id}: {e.caption}", "", f"*Claim ({e.section}):* {e.claim}", "",
                  f"*Verdict:* **{o.verdict.status}**: {o.verdict.reason}", "",
                  f"Files: [{e.id}.json]({e.id}.json), [{e.id}.png]({e.id}.png); {o.elapsed_s:.2f} s.", "",
                  "| parameter | value | source |", "|---|---|---|"]
        for k, v in o.params.items():
            parts.append(f"| `{k}` | {_cell(_short(v))} | {_cell(e.notes[k])} |")
        parts.append("")
        for c in o.verdict.checks:
            mark = {True: "holds", False: "does not hold", None: "not measurable"}[c.holds]
            parts.append(f"- {c.name}: {_cell(_fmt(c.measured))} -> {mark}" + (f" ({c.detail})" if c.detail else ""))
        parts.append("")
        if "report" in o.data:
            parts += [o.data["report"], ""]
    for sec in extra_sections or []:
        parts += [sec, ""]
    path = out / "REPORT.md"
    path.write_text("\n".join(parts))
    return path


def register(exp: Experiment, doc: str = "") -> Experiment:
    """Register ``exp`` in :data:`dualopt.registry.EXPERIMENTS` (its ``doc`` opens "Reproduces Fig. ...")."""
    from dualopt.registry import register_experiment

    exp.doc = doc
    return register_experiment(exp.id)(exp)


def first_k_below(values: np.ndarray, k: np.ndarray, level: float, k_from: int = 1) -> float:
    """First k >= k_from with values[k] < level and staying below up to the end of the window (nan if never)."""
    sel = k >= k_from
    v, kk = values[sel], k[sel]
    above = np.flatnonzero(~(v < level))
    if above.size == 0:
        return float(kk[0]) if kk.size else float("nan")
    last = above[-1]
    return float(kk[last + 1]) if last + 1 < kk.size else float("nan")
