"""The experiment type, verdicts with margins, assumption sweeps and the report.

An :class:`Experiment` is one thesis figure or table: its caption, the
thesis's claim about it **quoted verbatim** (``claim``) with the section and
the sentence's location (``section``, ``location``), the full configuration
and every quantity the text leaves open as a *named* parameter (``params``).
Each parameter has a note (``notes``): ``"stated: ..."`` (with the sentence
that states it), ``"assumed: ..."`` (the text does not give it),
``"display: ..."`` (drawing only, never part of a verdict) or ``"run: ..."``
(how it runs: a folder, an executor, workers; never changes a result, never
swept). Every assumed parameter of a thesis figure (and of the extensions of
:mod:`dualopt.experiments.extensions`) has a plausible range or set of
readings with the reason for it (``ranges``); a range of one value says why
that assumption is held.

:meth:`Experiment.run` simulates (or, for the analytic figures of chapters 3,
4 and 6, computes) it and judges the claim **from the data**: a list of
:class:`Check` objects, each naming the phrase of the quote it measures and
reporting its relative margin. Checks of comparisons the quote does not make
are *extension checks*: reported separately, never part of the verdict.
:meth:`Experiment.sensitivity` reruns the judgement at every value of every
assumption's range (one at a time, and the full grid when there are at most
three assumptions; simulations go through :class:`RunPool`, which runs
configurations that differ only in initial values as one batch and shares
identical runs between figures). The final status is

``holds``
    the thesis checks hold at every value of every range;
``depends on assumptions``
    they hold for some values and not for others (the report gives the
    boundary);
``does not hold``
    they fail at every value;
``not checkable``
    a required controller or estimator is not registered, or the claim
    cannot be measured; the reason says which.

A verdict is ``fragile`` when a thesis check's margin at the defaults is
below 5% or a single in-range change flips it. :func:`write_outcome` writes
``ID.json`` (series of every run, config, metrics, verdict, sensitivity,
assumptions) and the figure; :func:`write_report` writes ``REPORT.md`` from
every ``ID.json`` in the folder (so a subset run merges into the report).
"""

from __future__ import annotations

import itertools
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, cast

import numpy as np

from dualopt.atomic import temp_path, write_text
from dualopt.errors import ConfigError
from dualopt.result import SimulationResult, _jsonable

HOLDS = "holds"
DEPENDS = "depends on assumptions"
FAILS = "does not hold"
UNCHECKABLE = "not checkable"
STATUSES = (HOLDS, DEPENDS, FAILS, UNCHECKABLE)
#: the kinds of a parameter's note (see the module docstring)
NOTE_KINDS = ("stated", "assumed", "display", "run")
#: a thesis check whose relative margin is below this makes the verdict fragile
FRAGILE_MARGIN = 0.05


# ------------------------------------------------------------------ verdicts
@dataclass
class Check:
    """One measurable part of a claim.

    Parameters
    ----------
    name : str
        What is measured and compared (e.g. ``"tracking SSE for k >= 51: dual < STR"``).
    holds : bool or None
        Outcome computed from the data; ``None`` = could not be measured.
    measured : dict
        The numbers the outcome was computed from.
    detail : str
        Optional explanation (e.g. why a check cannot be measured).
    phrase : str
        The words of the experiment's quoted claim this check measures
        (empty for an extension check that no phrase makes).
    extension : bool
        True for a comparison the quote does not make: reported, never part of the verdict.
    margin : float or None
        Relative margin, positive when the check holds: for ``a < b``,
        ``(b - a) / max(|a|, |b|)``; ``None`` for a yes/no check without a scale.
    no_margin : str
        Why a measured check has no margin, in words (:data:`YES_NO`,
        :data:`COUNT_NO_SLACK`); empty when it has one.
    """

    name: str
    holds: bool | None
    measured: dict = field(default_factory=dict)
    detail: str = ""
    phrase: str = ""
    extension: bool = False
    margin: float | None = None
    no_margin: str = ""

    def to_dict(self) -> dict:
        """The check as JSON-ready values."""
        return _jsonable({"name": self.name, "holds": self.holds, "measured": self.measured, "detail": self.detail,
                          "phrase": self.phrase, "extension": self.extension, "margin": self.margin,
                          "no_margin": self.no_margin})


#: why a yes/no check has no margin
YES_NO = "a yes/no outcome, with no scale on which to measure how near the other answer was"
#: why a fraction check whose cases all satisfy it has no margin
COUNT_NO_SLACK = ("a count in which every case must satisfy it: there is no slack to measure (a single failing "
                  "case would make it fail)")


@dataclass
class Verdict:
    """The verdict at one setting: ``status`` in {holds, does not hold, not checkable}, from the thesis checks."""

    status: str
    reason: str
    checks: list[Check] = field(default_factory=list)

    @classmethod
    def from_checks(cls, checks: list[Check]) -> "Verdict":
        """Fold the thesis (non-extension) checks: any failure -> does not hold; all hold -> holds."""
        thesis = [c for c in checks if not c.extension]
        if not thesis:
            return cls(UNCHECKABLE, "no measurable check of the quoted claim", list(checks))
        failed = [c for c in thesis if c.holds is False]
        unknown = [c for c in thesis if c.holds is None]
        if failed:
            return cls(FAILS, "; ".join(f"fails: {c.name}" + (f" ({c.detail})" if c.detail else "")
                                        for c in failed), list(checks))
        if unknown:
            return cls(UNCHECKABLE, "; ".join(f"not measurable: {c.name}" + (f" ({c.detail})" if c.detail else "")
                                              for c in unknown), list(checks))
        return cls(HOLDS, "all checks hold: " + "; ".join(c.name for c in thesis), list(checks))

    def smallest_margin(self) -> float | None:
        """The smallest signed margin of the thesis checks: negative = the worst failure (None when none has one).

        When a thesis check fails, only the failed checks count: a failure
        without a margin is never shown beside another check's positive one.
        """
        thesis = [c for c in self.checks if not c.extension]
        failed = [c for c in thesis if c.holds is False]
        vals = [c.margin for c in (failed or thesis) if c.margin is not None and np.isfinite(c.margin)]
        return min(vals) if vals else None

    def to_dict(self) -> dict:
        """Status, reason, smallest margin and the checks, as JSON-ready values."""
        return {"status": self.status, "reason": self.reason, "smallest_margin": self.smallest_margin(),
                "checks": [c.to_dict() for c in self.checks]}


_OPS = {"<": np.less, "<=": np.less_equal, ">": np.greater, ">=": np.greater_equal}


def relative_margin(left: float, op: str, right: float) -> float:
    """Signed relative margin of ``left op right``: > 0 (or 0 for a tie under <=, >=) when it holds.

    ``(right - left) / max(|left|, |right|)`` for ``<``/``<=``, the negative
    for ``>``/``>=``; 0 when both are 0.
    """
    scale = max(abs(left), abs(right))
    if scale == 0 or not np.isfinite(scale):
        if np.isinf(left) or np.isinf(right):
            gap = (right - left) if op in ("<", "<=") else (left - right)
            return float(np.sign(gap)) if np.isfinite(gap) or np.isinf(gap) else float("nan")
        return 0.0
    gap = (right - left) if op in ("<", "<=") else (left - right)
    return float(gap / scale)


def compare(name: str, left: float, op: str, right: float, *, phrase: str = "", extension: bool = False,
            **extra) -> Check:
    """A check ``left op right`` (op in ``<, <=, >, >=``) on measured numbers, with its relative margin."""
    left, right = float(left), float(right)
    if np.isnan(left) or np.isnan(right):
        return Check(name, None, {"left": left, "op": op, "right": right, **extra}, "not a number",
                     phrase, extension)
    holds = bool(_OPS[op](left, right))
    return Check(name, holds, {"left": left, "op": op, "right": right, **extra}, "", phrase, extension,
                 relative_margin(left, op, right))


#: the assumption "what a plotted figure can tell apart", shared by every figure that compares small errors
RESOLUTION_NOTE = ("assumed: two values a plotted figure cannot tell apart: both below this fraction of the plotted "
                   "scale (the initial parameter error, or the run's SSE scale) count as equal, and so do two "
                   "settling times closer than this fraction of the k axis (the horizon)")
RESOLUTION_RANGE = ([0.001, 0.01, 0.03], "from a tenth of a line width to a visible gap on the thesis's plots")


def visible_compare(name: str, left: float, op: str, right: float, floor: float, **kw) -> Check:
    """``left op right`` as a plotted figure shows it: values below ``floor`` are drawn as one line (set to it).

    A comparison of two quantities that both lie below what a figure can
    resolve (e.g. a parameter error of 1e-3 against 1e-8 on a plot whose
    scale is 1) is a tie on the figure: it holds for ``<=``/``>=`` and fails
    with margin 0 for ``<``/``>``. The raw values stay in ``measured``.
    """
    c = compare(name, max(left, floor), op, max(right, floor), **kw)
    if min(left, right) < floor:  # the figure's resolution decided: keep the raw values beside it
        c.measured.update(value_left=float(left), value_right=float(right), plot_floor=float(floor))
    return c


def fraction_check(name: str, n_ok: int, n_total: int, *, phrase: str = "", extension: bool = False,
                   detail: str = "", **extra) -> Check:
    """A check "every one of ``n_total`` cases satisfies it": margin = -(share of cases that do not)."""
    holds = n_total > 0 and n_ok == n_total
    margin = None if (n_total == 0 or holds) else -(n_total - n_ok) / n_total  # counts: no scale when all hold
    return Check(name, bool(holds) if n_total else None, {"cases": n_total, "satisfied": n_ok, **extra}, detail,
                 phrase, extension, margin, COUNT_NO_SLACK if holds else "")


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


def first_k_below(values: np.ndarray, k: np.ndarray, level: float, k_from: int = 1,
                  k_to: int | None = None) -> float:
    """First k in ``[k_from, k_to]`` with values[k] < level and staying below up to ``k_to`` (nan if never).

    ``k_to`` = None: up to the end of the run. A value that is nan counts as not below.
    """
    sel = (k >= k_from) & (k <= (k_to if k_to is not None else np.inf))
    v, kk = values[sel], k[sel]
    above = np.flatnonzero(~(v < level))
    if above.size == 0:
        return float(kk[0]) if kk.size else float("nan")
    last = above[-1]
    return float(kk[last + 1]) if last + 1 < kk.size else float("nan")


#: the one rule every settle-type check follows ("takes a longer time to settle down", "convergence speed")
NEVER_SETTLES_RULE = (
    "a settle-type sentence says the run it describes settles: if that run never settles within the window, the "
    "check does not hold (margin -100%); a compared run that never settles counts as settling later than any "
    "run that does")


def settle_compare(name: str, k_subject: float, op: str, k_other: float, *, window: str, phrase: str = "",
                   extension: bool = False, k_apart: float = 0.0, **extra) -> Check:
    """A settle-type check ``k_subject op k_other`` on two settling times, under :data:`NEVER_SETTLES_RULE`.

    Parameters
    ----------
    name : str
        What is compared (the check's name).
    k_subject : float
        Settling time of the run the sentence describes (nan: it never settles in the window).
    op : {"<", "<=", ">", ">="}
        The relation the sentence states between the two settling times.
    k_other : float
        Settling time of the run it is compared with (nan: it never settles in the window).
    window : str
        The window the settling times are measured in, in words (for the report).
    phrase, extension, **extra
        As for :func:`compare`; ``extra`` is kept in ``measured``.
    k_apart : float
        Steps a plotted figure cannot tell apart (the resolution assumption times the length of its k
        axis, :data:`RESOLUTION_NOTE`): two settling times closer than this are one time on the figure,
        a tie (it holds for ``<=``/``>=``, fails with margin 0 for ``<``/``>``); the times themselves stay
        in ``measured``. 0: every step counts.

    Returns
    -------
    Check
        ``holds`` False with margin -1 when the described run never settles ("takes a longer time to settle
        down" is not "never settles down"); otherwise :func:`compare` with a compared run that never settles
        at +inf, the reason in ``detail``.
    """
    never_s, never_o = not np.isfinite(k_subject), not np.isfinite(k_other)
    never = [run for run, no in (("described", never_s), ("compared", never_o)) if no]
    left, right = np.inf if never_s else float(k_subject), np.inf if never_o else float(k_other)
    if not (never_s or never_o) and abs(left - right) < k_apart:  # one time on the figure
        c = compare(name, left, op, left, phrase=phrase, extension=extension, never_settles=never, **extra)
        c.measured.update(settle_left=left, settle_right=right, plot_k_apart=float(k_apart))
        return c
    if never_s:
        detail = f"the run the sentence describes never settles {window}" + (
            ", nor does the compared run" if never_o else f"; the compared run settles at k = {k_other:g}")
        return Check(name, False, {"left": left, "op": op, "right": right, "never_settles": never, **extra}, detail,
                     phrase, extension, -1.0)
    c = compare(name, left, op, right, phrase=phrase, extension=extension, never_settles=never, **extra)
    if never_o:
        c.detail = f"the compared run never settles {window}: counted as settling later than k = {k_subject:g}"
    return c


# ------------------------------------------------------------------ runs, shared and batched
#: configuration fields that the batch axis of :func:`dualopt.simulate.simulate` carries per run
BATCH_FIELDS = ("y_init", "u_init", "theta0")


def _key(cfg: dict) -> str:
    return json.dumps(_jsonable(cfg), sort_keys=True)


def truncate(res: SimulationResult, steps: int) -> SimulationResult:
    """The first ``steps`` steps of a run (the loop is causal: a shorter horizon is a prefix)."""
    n = int(steps)
    if res.series["y"].shape[0] <= n:
        return res
    series = {k: v[:n] for k, v in res.series.items()}
    events = [e for e in res.events if e.k <= n]
    return SimulationResult(config=dict(res.config, steps=n), series=series, events=events, stopped=False)


class RunPool:
    """Closed-loop runs computed once and shared (between figures, and over an assumption sweep).

    :meth:`run_all` takes configurations (``dualopt simulate`` dicts), runs
    only those not done yet, and groups them: configurations that differ only
    in the initial values ``y_init``, ``u_init``, ``theta0`` (the batch axis)
    and in ``steps`` run as one batch of the longest horizon, each then cut to
    its own horizon. Noisy configurations run one by one (a batch shares the
    random stream). ``simulated`` counts the batches actually run.
    """

    def __init__(self):
        self._done: dict[str, SimulationResult | None] = {}  # None: placeholder while a group runs
        self.simulated = 0
        self.requested = 0

    def run(self, cfg: dict) -> SimulationResult:
        """The run of one configuration (simulated once per pool)."""
        return self.run_all([cfg])[0]

    def run_all(self, cfgs: list[dict]) -> list[SimulationResult]:
        """The runs of ``cfgs``, in order: new ones simulated in batches of compatible configurations."""
        from dualopt.simulate import run_config

        keys = [_key(c) for c in cfgs]
        self.requested += len(cfgs)
        groups: dict[str, list[dict]] = {}
        for key, cfg in zip(keys, cfgs):
            if key in self._done:
                continue
            self._done[key] = None  # placeholder: each new key runs once
            batchable = not cfg.get("noise_std") and all(f in cfg for f in BATCH_FIELDS)
            rest = {k: v for k, v in cfg.items() if k not in BATCH_FIELDS + ("steps",)}
            gkey = _key(rest) if batchable else "single:" + key
            groups.setdefault(gkey, []).append(cfg)
        for members in groups.values():
            self.simulated += 1
            if len(members) == 1:
                only = members[0]
                self._done[_key(only)] = run_config(dict(only)).run(0)
                continue
            steps = max(int(c.get("steps", 400)) for c in members)
            rows: dict[str, dict] = {}
            for c in members:
                rows.setdefault(_key({f: c[f] for f in BATCH_FIELDS}), c)
            order = list(rows)
            batch_cfg = dict(members[0], steps=steps, runs=len(order))
            for f in BATCH_FIELDS:
                vals = [np.atleast_1d(np.asarray(rows[r][f], float)) for r in order]
                width = max(v.size for v in vals)
                batch_cfg[f] = [np.pad(v, (0, width - v.size)).tolist() for v in vals]
            batch = run_config(batch_cfg)
            for c in members:
                res = batch.run(order.index(_key({f: c[f] for f in BATCH_FIELDS})))
                resolved = dict(res.config.get("resolved", {}), theta0=np.asarray(c["theta0"], float).tolist())
                res.config = dict(res.config, **c, runs=1, resolved=resolved)
                self._done[_key(c)] = truncate(res, int(c.get("steps", 400)))
        return [cast(SimulationResult, self._done[k]) for k in keys]  # every placeholder is filled above


# ------------------------------------------------------------------ the experiment type
@dataclass
class Outcome:
    """What :meth:`Experiment.run` returns: runs, extra data, verdict (and, after a sweep, its sensitivity)."""

    experiment: "Experiment"
    params: dict
    runs: dict[str, SimulationResult]
    run_configs: dict[str, dict]
    data: dict
    verdict: Verdict
    elapsed_s: float
    sensitivity: dict | None = None

    @property
    def id(self) -> str:
        """The experiment's id (``fig3.8``, ...)."""
        return self.experiment.id

    def measured(self) -> dict:
        """All measured numbers of all checks, flattened ``check name -> measured``."""
        return {c.name: c.measured for c in self.verdict.checks}

    def final(self) -> dict:
        """The final verdict: status over the assumption ranges, fragility, smallest margin."""
        sens = self.sensitivity
        base = self.verdict
        out: dict[str, Any] = {"status": base.status, "status_at_defaults": base.status, "reason": base.reason,
               "smallest_margin": base.smallest_margin(), "swept": sens is not None}
        if sens is not None:
            out["status"] = sens["status"]
            out["boundary"] = sens["boundary"]
            out["flips"] = sens["flips"]
        m = out["smallest_margin"]
        out["fragile"] = bool((m is not None and abs(m) < FRAGILE_MARGIN) or (sens is not None and sens["flips"]))
        return out

    def to_dict(self) -> dict:
        """The outcome as JSON-ready values: the experiment, its parameters, configs, runs, metrics and final verdict."""
        exp = self.experiment
        verdict = dict(self.verdict.to_dict(), **self.final(), sensitivity=self.sensitivity)
        verdict["status"] = self.final()["status"]
        doc = _jsonable({
            "id": exp.id,
            "caption": exp.caption,
            "section": exp.section,
            "location": exp.location,
            "claim": exp.claim,
            "params": self.params,
            "assumptions": exp.assumption_table(),
            "config": self.run_configs,
            "runs": None,  # below: SimulationResult.to_dict is JSON-ready (its long series converted once)
            "metrics": {label: res.metrics for label, res in self.runs.items()},
            "data": self.data,
            "verdict": verdict,
            "elapsed_s": self.elapsed_s,
        })
        doc["runs"] = {label: res.to_dict() for label, res in self.runs.items()}
        return doc


@dataclass
class Experiment:
    """One thesis figure or table.

    Parameters
    ----------
    id : str
        ``"fig3.8"`` etc.
    caption : str
        The figure caption (from the figure).
    section : str
        Section of the thesis the claim comes from.
    claim : str
        The thesis's words about the figure, quoted verbatim (several
        sentences joined by " ... " where they are apart).
    params : dict
        Every setting of the experiment, by name. Overridable in :meth:`run`.
    notes : dict
        ``param name -> "stated: ..." | "assumed: ..." | "display: ..." | "run: ..."``.
    judge : callable
        ``judge(params, runs, data) -> list[Check]``.
    plot : callable
        ``plot(outcome, path)``.
    build : callable, optional
        ``build(params) -> {label: RunConfig dict}`` for closed-loop experiments.
    compute : callable, optional
        ``compute(params, runs) -> data dict`` (analysis figures; runs at every sweep point).
    explore : callable, optional
        ``explore(params, runs) -> data dict`` merged into the data at the defaults only
        (searches and tables the report shows; never part of a sweep).
    location : str
        Where the quoted sentences stand (e.g. "section 3.5, conclusion d), p. 66").
    ranges : dict
        ``assumed param -> (values, reason)``: the plausible values or readings
        of every assumed parameter and why that range.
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
    explore: Callable | None = None
    location: str = ""
    ranges: dict = field(default_factory=dict)
    requires: dict = field(default_factory=dict)
    styles: dict = field(default_factory=dict)
    chapter: int = 0
    doc: str = ""

    def __post_init__(self):
        missing_notes = [k for k in self.params if k not in self.notes]
        if missing_notes:
            raise ValueError(f"{self.id}: params without a note: {missing_notes}")
        bad = [k for k in self.params if not self.notes[k].startswith(NOTE_KINDS)]
        if bad:
            raise ValueError(f"{self.id}: notes must start with {'/'.join(NOTE_KINDS)}: {bad}")
        stray = [k for k in self.ranges if k not in self.params or not self.notes[k].startswith("assumed")]
        if stray:
            raise ValueError(f"{self.id}: ranges for names that are not assumed params: {stray}")
        if self.id.startswith("fig"):
            unswept = [k for k in self.assumed() if k not in self.ranges]
            if unswept:
                raise ValueError(f"{self.id}: assumed params without a range and its reason: {unswept}")

    # ---------------------------------------------------------------- parameters
    def assumed(self) -> list[str]:
        """Names of the parameters the thesis does not state."""
        return [k for k in self.params if self.notes[k].startswith("assumed")]

    def range_of(self, name: str) -> list:
        """The values of an assumption's range, the default first."""
        values = list(self.ranges.get(name, ([self.params[name]], ""))[0])
        default = self.params[name]
        rest = [v for v in values if _key(v) != _key(default)]
        return [default] + rest

    def assumption_table(self) -> list[dict]:
        """Every parameter as ``{name, default, range, stated, note, reason}`` (display and run ones left out)."""
        out = []
        for k, v in self.params.items():
            note = self.notes[k]
            if note.startswith(("display", "run")):
                continue
            stated = note.startswith("stated")
            out.append({"name": k, "default": v, "range": [v] if stated else self.range_of(k), "stated": stated,
                        "note": note, "reason": "" if stated else self.ranges.get(k, (None, "not swept"))[1]})
        return out

    def assumption_lines(self, params: dict | None = None) -> list[str]:
        """``name = value (note)`` for every parameter whose note says it is assumed."""
        params = self.params if params is None else params
        return [f"{k} = {_short(params[k])} ({self.notes[k]})" for k in params
                if self.notes[k].startswith("assumed")]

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

    # ---------------------------------------------------------------- running
    def run(self, pool: RunPool | None = None, explore: bool = True, **overrides) -> Outcome:
        """Simulate / compute the experiment and judge its claim from the data.

        ``pool`` shares runs (a fresh one when None); ``explore`` adds the
        default-only data (searches) of :attr:`explore`.
        """
        t0 = time.perf_counter()
        pool = pool if pool is not None else RunPool()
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
            runs = dict(zip(configs, pool.run_all(list(configs.values()))))
        if self.compute is not None:
            data = self.compute(params, runs)
        if explore and self.explore is not None:
            data = dict(data, **self.explore(params, runs))
        verdict = Verdict.from_checks(self.judge(params, runs, data))
        return Outcome(self, params, runs, configs, data, verdict, time.perf_counter() - t0)

    def sweep_points(self) -> list[dict]:
        """The settings of the sweep: one assumption at a time, then the full grid (<= 3 swept assumptions)."""
        swept = [k for k in self.assumed() if len(self.range_of(k)) > 1]
        points = [{k: v} for k in swept for v in self.range_of(k)[1:]]
        if 2 <= len(swept) <= 3:
            for combo in itertools.product(*(self.range_of(k) for k in swept)):
                changed = {k: v for k, v in zip(swept, combo) if _key(v) != _key(self.params[k])}
                if len(changed) >= 2:
                    points.append(changed)
        return points

    def sensitivity(self, pool: RunPool, default: Outcome) -> dict:
        """Status and smallest margin at every sweep point; the status over the whole ranges.

        Returns
        -------
        dict with ``status``, ``points`` (every setting: values, status,
        smallest margin), ``assumptions`` (per swept assumption: values and
        the status at each, one at a time), ``boundary`` (text per assumption
        whose status changes) and ``flips`` (assumptions a single in-range
        change of which changes the default status).
        """
        t0 = time.perf_counter()
        points = self.sweep_points()
        if self.build is not None:  # every configuration of the sweep in one batched pass
            cfgs = [c for pt in points for c in self.build(self.resolve(pt)).values()]
            pool.run_all(cfgs)
        rows: list[dict[str, Any]] = []
        for pt in points:
            o = self.run(pool, explore=False, **pt)
            rows.append({"values": pt, "status": o.verdict.status, "smallest_margin": o.verdict.smallest_margin(),
                         "failed": [c.name for c in o.verdict.checks if not c.extension and c.holds is False]})
        base = default.verdict.status
        per, boundary, flips = {}, {}, []
        for k in self.assumed():
            values = self.range_of(k)
            at = [base] + [r["status"] for r in rows if list(r["values"]) == [k]]
            if len(values) == 1:
                at = [base]
            per[k] = {"values": values, "status": at, "reason": self.ranges.get(k, (None, ""))[1]}
            if len(set(at)) > 1:
                boundary[k] = boundary_text(k, values, at)
                flips.append(k)
        statuses = {base} | {r["status"] for r in rows}
        if base == UNCHECKABLE:
            status = UNCHECKABLE
        elif statuses <= {HOLDS}:
            status = HOLDS
        elif statuses <= {FAILS}:
            status = FAILS
        elif HOLDS in statuses:
            status = DEPENDS
        else:
            status = FAILS if FAILS in statuses else UNCHECKABLE
        if status == DEPENDS and not boundary:  # only a combination of changes flips it
            grid = [r for r in rows if len(r["values"]) > 1 and r["status"] != base]
            boundary["(combination)"] = "; ".join(
                f"{r['status']} at " + ", ".join(f"{k}={_short(v)}" for k, v in r["values"].items())
                for r in grid[:3])
        return {"status": status, "points": rows, "assumptions": per, "boundary": boundary, "flips": flips,
                "n_points": len(rows) + 1, "elapsed_s": time.perf_counter() - t0}


def boundary_text(name: str, values: list, statuses: list[str]) -> str:
    """E.g. ``"holds for K >= 150, does not hold for K <= 100"`` (numbers) or the value sets (readings)."""
    by: dict[str, list] = {}
    for v, s in zip(values, statuses):
        by.setdefault(s, []).append(v)
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
    parts = []
    for s, vs in by.items():
        if numeric and len(by) == 2:
            others = [v for v in values if v not in vs]
            if min(vs) > max(others):
                parts.append(f"{s} for {name} >= {min(vs):g}")
                continue
            if max(vs) < min(others):
                parts.append(f"{s} for {name} <= {max(vs):g}")
                continue
        parts.append(f"{s} for {name} in {{{', '.join(_short(v) for v in vs)}}}")
    return ", ".join(parts)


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
    "output-zoom": "output y(k), zoomed",
    "input": "input u(k-1)",
    "input-zoom": "input u(k-1), zoomed",
    "params": "parameter estimates",
    "params-early": "parameter estimates, first steps",
    "error": "|theta_hat(k) - theta(k)|",
    "lam": "lambda(k-1)",
    "model": "plant / model output",
}


def _zoom_limits(outcome: Outcome, name: str) -> tuple[float, float] | None:
    """y-limits of a zoomed panel when one scale hides the curves a figure compares (None otherwise).

    Two scales hide curves: one run's peak far above the others' (Goodwin's
    +-1000 transient in Fig. 5.1 flattens the other laws), and, for outputs,
    a first transient far above what the runs then track (Fig. 3.9). The
    zoom's half-height is the smallest run's peak (inputs, and outputs with
    several runs), for outputs at most the largest value over the runs' last
    halves, and for outputs at least twice the reference's amplitude; a zoom
    is drawn when some run's peak is over 10 times that.
    """
    series = [r.series[name] for r in outcome.runs.values() if r.series[name].size]
    if not series:
        return None
    peaks = [float(np.max(np.abs(x))) for x in series]
    if name == "y":
        ref = float(np.max(np.abs(next(iter(outcome.runs.values())).series["y_ref"])))
        settled = max(float(np.max(np.abs(x[x.size // 2:]))) for x in series)
        base = max(min(min(peaks), settled), 2.0 * ref, 1e-12)
    elif len(series) >= 2:
        base = max(min(peaks), 1e-12)
    else:
        return None
    if max(peaks) <= 10 * base:
        return None
    return -1.2 * base, 1.2 * base


def plot_closed_loop(outcome: Outcome, path, panels=("output", "input", "params"), params_of=None):
    """Figure of the runs of a closed-loop experiment.

    A zoomed second panel follows ``output`` / ``input`` when one run's
    scale is more than 10 times the others' (it would flatten the curves the
    figure compares). Styles: :func:`dualopt.experiments.figstyle.run_styles`.

    Parameters
    ----------
    outcome : Outcome
    path : str or Path
    panels : sequence of {"output", "input", "params", "error", "lam", "model", "output-zoom", "input-zoom"}
        A zoomed panel asked for where no run's scale hides the others is drawn as the full panel
        (once); "output" / "input" bring their zoomed panel along when one applies.
    params_of : list of str, optional
        Labels whose parameter estimates are drawn (default: all runs).
    """
    from dualopt.experiments import figstyle

    plt = pyplot()
    exp = outcome.experiment
    full: list[str] = []
    for panel in panels:
        base = panel.replace("-zoom", "")
        zoom = base in ("output", "input") and _zoom_limits(outcome, "y" if base == "output" else "u") is not None
        if panel.endswith("-zoom") and not zoom:  # asked for, but no curve hides the others: the full panel
            panel = base
        if panel not in full:
            full.append(panel)
        if panel == base and zoom and base + "-zoom" not in full:
            full.append(base + "-zoom")
    early = _early_limit(outcome, params_of) if "params" in full else None
    if early is not None:  # last: its own k axis, after the panels that share one
        full.append("params-early")
    fig, axes = plt.subplots(len(full), 1, figsize=(9, 2.3 * len(full) + 0.8), squeeze=False, layout="constrained")
    axes = axes[:, 0]
    timeline = [ax for ax, panel in zip(axes, full) if panel != "params-early"]  # one k axis, labelled once
    for ax in timeline[:-1]:
        ax.tick_params(labelbottom=False)
    labels = list(outcome.runs)
    styles = figstyle.run_styles(outcome.run_configs)
    layer = {base: _layers(outcome, base) for base in {_panel_base(p) for p in full}}
    for ax, panel in zip(axes, full):
        base = _panel_base(panel)
        true_labels: list[tuple[float, float, str]] = []  # (k, value, names) of the true values, for the params panel
        for idx, label in enumerate(labels):
            s = outcome.runs[label].series
            col, ls = styles.get(label, (f"C{idx}", "-"))
            ls = exp.styles.get(label, ls) if label not in styles else ls
            z = layer[base].get(label, 2.0)
            if base == "output":
                if idx == 0:
                    ax.plot(s["k"], s["y_ref"], color=figstyle.REFERENCE_STYLE[0], lw=0.8, label="y*(k)")
                ax.plot(s["k"], s["y"], ls=ls, color=col, lw=1.1, label=label, zorder=z)
            elif base == "input":
                ax.plot(s["k"], s["u"], ls=ls, color=col, lw=1.0, label=label, zorder=z)
            elif panel == "error" and not figstyle.is_reference_run(label):  # its estimates start at the truth
                ax.semilogy(s["k"], np.maximum(param_error(outcome.runs[label]), 1e-16), ls=ls, color=col, lw=1.0,
                            label=label, zorder=z)
            elif panel == "lam" and "lam" in s:
                ax.plot(s["k"], s["lam"], ls=ls, color=col, lw=1.0, label=label, zorder=z)
            elif panel == "model":
                ax.plot(s["k"], s["y"], ls=ls, color=col, lw=1.1, label=f"{label}: plant y_p", zorder=z)
                if "y_m" in s:
                    ax.plot(s["k"], s["y_m"], ls="--", color="0.35", lw=0.9, label=f"{label}: model y_m")
            elif base == "params" and (params_of is None or label in params_of):
                th, tt = s["theta_hat"], s["theta_true"]
                for i in range(th.shape[1]):
                    ax.plot(s["k"], th[:, i], ls=ls, color=col, lw=1.0, label=label if i == 0 else None, zorder=z)
                if idx == 0:  # the true values, named at the right edge (one label for equal final values)
                    names = _param_names(outcome.runs[label], th.shape[1])
                    for i in range(tt.shape[1]):
                        ax.plot(s["k"], tt[:, i], color=figstyle.TRUE_STYLE[0], lw=0.6, ls=figstyle.TRUE_STYLE[1],
                                label="true values" if i == 0 else None)
                    k_end = s["k"][-1] if early is None or panel == "params" else min(s["k"][-1], early)
                    true_labels = [(k_end, value, " = ".join(group)) for value, group in _same_values(tt[-1], names)]
        if panel == "params-early" and early is not None:
            ax.set_xlim(s["k"][0] - 0.5, early)
            ax.set_xlabel("k")
        if base == "params" and true_labels:  # above its line, inside the axis (clear of the legend and the frame)
            lo, hi = ax.get_ylim()
            top = max(value for _, value, _ in true_labels)
            if top > hi - 0.1 * (hi - lo):  # room for the top line's label under the frame
                ax.set_ylim(lo, top + 0.12 * (hi - lo))
            for k_end, value, text in true_labels:
                ax.annotate(text, (k_end, value), xytext=(-2, 2), textcoords="offset points", fontsize=7, ha="right",
                            va="bottom", color="0.25")
        if panel.endswith("-zoom"):
            ax.set_ylim(*cast(tuple, _zoom_limits(outcome, "y" if base == "output" else "u")))  # panel added only with limits
        ax.set_ylabel(PANEL_LABELS[panel], fontsize=8)
        ax.grid(alpha=0.3)
        figstyle.legend_outside(ax, fontsize=6.5)
    timeline[-1].set_xlabel("k")
    # one k range for the panels of the timeline, set on each (not shared: a shared axis measures the tick
    # labels of every sibling in each layout pass, the figure's costliest part; the result is the same)
    lims = [ax.get_xlim() for ax in timeline]
    for ax in timeline:
        ax.set_xlim(min(lo for lo, _ in lims), max(hi for _, hi in lims))
    figstyle.finish(fig, path, f"{exp.id}: {exp.caption}")


def _panel_base(panel: str) -> str:
    """The quantity a panel draws: ``"output-zoom"`` -> ``"output"``, ``"params-early"`` -> ``"params"``."""
    return panel.replace("-zoom", "").replace("-early", "")


def _early_limit(outcome: Outcome, params_of=None) -> float | None:
    """Right end of a second parameter panel when every run's estimates settle in the first tenth of the run.

    Estimates that all reach 5% of their initial error (and stay there) within
    the first 10% of the horizon leave the comparison in a sliver at the left of
    the full panel (Fig. 5.2: every law within 20 of 400 steps). The early
    panel shows k up to twice the latest such settling time (at least 10
    steps); None when some run settles later, never, or the figure has one run.
    """
    from dualopt.experiments import figstyle

    runs = [r for label, r in outcome.runs.items() if (params_of is None or label in params_of)
            and not figstyle.is_reference_run(label) and "theta_hat" in r.series
            and r.series["theta_hat"].shape[0] > 1]
    if len(runs) < 2:
        return None
    settle = []
    for r in runs:
        err, k = param_error(r), r.series["k"]
        settle.append(first_k_below(err, k, 0.05 * err[0]) if err[0] > 0 else float("nan"))
    horizon = float(runs[0].series["k"][-1])
    if not all(np.isfinite(settle)) or max(settle) > 0.1 * horizon:
        return None
    return float(max(2 * max(settle), 10.0))


def plot_message(outcome: Outcome, path) -> None:
    """Placeholder figure for an experiment that could not be run."""
    from dualopt.experiments import figstyle

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 2), layout="constrained")
    ax.axis("off")
    ax.text(0.5, 0.5, figstyle.wrap(f"{outcome.id}: {outcome.verdict.status}. {outcome.verdict.reason}", fig),
            ha="center", va="center", fontsize=9)
    figstyle.finish(fig, path)


#: the series a panel draws, for :func:`_layers`
_PANEL_SERIES = {"output": "y", "input": "u", "lam": "lam", "model": "y", "params": "theta_hat"}


def _layers(outcome: Outcome, panel: str) -> dict[str, float]:
    """Label -> zorder of the runs on one panel: the busiest curve (largest total variation) lowest.

    A curve that chatters (Padilla's input in Fig. 5.1, the probing large-K
    dual law in Fig. 6.5) hides whatever is drawn beneath it; smooth curves on
    top of it hide little, so every run stays visible.
    """
    name = _PANEL_SERIES.get(panel)
    tv = {}
    for label, res in outcome.runs.items():
        x = param_error(res) if panel == "error" else res.series.get(name) if name else None
        x = np.asarray(x, float) if x is not None else np.zeros(1)
        d = np.abs(np.diff(x, axis=0)) if x.shape[0] > 1 else np.zeros(1)
        tv[label] = float(np.sum(d[np.isfinite(d)]))
    order = sorted(tv, key=lambda lab: -tv[lab])  # busiest first = lowest
    return {lab: 2.0 + (i + 1) / 100 for i, lab in enumerate(order)}


def _same_values(values, names: list[str]) -> list[tuple[float, list[str]]]:
    """``(value, names)`` with the names of equal values (to 1e-9 relative) together, in first-seen order."""
    groups: list[tuple[float, list[str]]] = []
    for v, n in zip(np.asarray(values, float), names):
        for gv, g in groups:
            if abs(gv - v) <= 1e-9 * max(1.0, abs(v)):
                g.append(n)
                break
        else:
            groups.append((float(v), [n]))
    return groups


def _param_names(res: SimulationResult, p: int) -> list[str]:
    try:
        n = len(res.config["resolved"]["plant"]["a"])
    except (KeyError, TypeError):
        n = p // 2
    return [f"a{i + 1}" for i in range(n)] + [f"b{j + 1}" for j in range(p - n)]


# ------------------------------------------------------------------ writing
def write_outcome(outcome: Outcome, out_dir, fmt: str = "png", dpi: int = 100) -> tuple[Path, Path]:
    """Write ``ID.json`` and the figure ``ID.<fmt>`` (png, svg, pdf) into ``out_dir``; returns the two paths."""
    from dualopt.experiments import figstyle

    figstyle.check_output(fmt, dpi)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jpath, ppath = out / f"{outcome.id}.json", out / f"{outcome.id}.{fmt}"
    doc = outcome.to_dict()
    doc["figure"] = ppath.name
    # doc is JSON-ready (to_dict converted every value once); strict as json_text: a NaN token is refused
    write_text(jpath, json.dumps(doc, allow_nan=False, indent=None, separators=(",", ":")))
    import matplotlib

    pyplot()
    # the figure functions take a path: draw into a temporary one (same extension), then replace
    with matplotlib.rc_context({"savefig.dpi": dpi, "svg.hashsalt": "dualopt"}), temp_path(ppath) as tmp:
        if outcome.runs or outcome.data:
            outcome.experiment.plot(outcome, tmp)
        else:
            plot_message(outcome, tmp)
    return jpath, ppath


# ------------------------------------------------------------------ the report (from the ID.json files)
def _fmt(v) -> str:
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        return str(v) if not np.isfinite(v) else f"{v:.4g}"
    if isinstance(v, np.ndarray):
        return _fmt(v.tolist())
    if isinstance(v, dict):
        return "; ".join(f"{k}: {_fmt(x)}" for k, x in v.items())
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def _pct(m) -> str:
    return "n/a" if m is None else f"{100 * m:+.1f}%"


_OP_WORDS = {"<": "below", "<=": "at most", ">": "above", ">=": "at least"}


def check_sentence(c: dict) -> str:
    """One sentence in words, with the numbers, for a check of an ID.json.

    The comparison (or the count) first, then whether it holds and by what
    margin (or why it has none, ``no_margin``), then the other numbers the
    check measured, in words (:func:`measured_words`).
    """
    m = c.get("measured", {})
    outcome = {True: "holds", False: "does not hold", None: "cannot be measured"}[c["holds"]]
    said = f"\u201c{c['phrase']}\u201d: " if c.get("phrase") else ""
    why = f" ({c['detail']})" if c.get("detail") else ""
    no_margin = f"; no margin: {c['no_margin']}" if c.get("no_margin") and c.get("margin") is None else ""
    if "op" in m and "left" in m:
        settle = "never_settles" in m  # a settling time: infinite = never settles (see NEVER_SETTLES_RULE)

        def num(v):
            return "never" if settle and v in (np.inf, "inf") else _fmt(v)

        nums = f"measured {num(m['left'])}, which must be {_OP_WORDS[m['op']]} {num(m['right'])}"
        by = ""
        if c["holds"] is False and c.get("margin") == 0:
            by = " (a tie: on the figure both values are the same line)"
        elif c["holds"] is False and c.get("margin") is not None:
            by = f" (misses by {abs(c['margin']):.1%} of the larger value)"
        elif c["holds"] and c.get("margin") is not None:
            by = f" (margin {c['margin']:.1%})"
        tail = measured_words({k: v for k, v in m.items() if k not in ("left", "op", "right", "never_settles")})
        return f"{said}{c['name']}: {nums}; it {outcome}{by}{why}{no_margin}{_also(tail)}."
    if "cases" in m and "satisfied" in m:  # a fraction check: "every one of the cases satisfies it"
        tail = measured_words({k: v for k, v in m.items() if k not in ("cases", "satisfied")})
        share = (f" (fails in {abs(c['margin']):.1%} of them)" if c["holds"] is False and c.get("margin") is not None
                 else "")
        return (f"{said}{c['name']}: {_fmt(m['satisfied'])} of {_fmt(m['cases'])} cases satisfy it; it "
                f"{outcome}{share}{why}{no_margin}{_also(tail)}.")
    margin = f", margin {_pct(c.get('margin'))}" if c.get("margin") is not None else ""
    tail = measured_words(m)
    return f"{said}{c['name']}: it {outcome}{margin}{why}{no_margin}{_also(tail, 'measured')}."


def _also(words: str, lead: str = "also") -> str:
    return f"; {lead}: {words}" if words else ""


def _by_run(values: dict) -> str:
    return ", ".join(f"{_fmt(v)} ({label})" for label, v in values.items())


#: (keys measured together, their words): :func:`measured_words` uses the first entry whose keys are all there
_WORDS: tuple[tuple[tuple[str, ...], Any], ...] = (
    (("value_left", "value_right", "plot_floor"),
     lambda a, b, f: f"the values themselves are {_fmt(a)} and {_fmt(b)}; the figure cannot tell values below "
                     f"{_fmt(f)} apart and shows each of those at that level"),
    (("settle_left", "settle_right", "plot_k_apart"),
     lambda a, b, d: f"the settling times themselves are k = {_fmt(a)} and k = {_fmt(b)}; the figure cannot tell "
                     f"times less than {_fmt(d)} steps apart"),
    (("dual_total", "str_total"),
     lambda d, s: f"over the whole run the tracking SSE is {_fmt(d)} for the dual law and {_fmt(s)} for the STR"),
    (("dual", "str", "dual_steps", "str_steps"),
     lambda d, s, nd, ns: f"the dual law accumulates {_fmt(d)} over {_fmt(nd)} steps, the STR {_fmt(s)} over "
                          f"{_fmt(ns)} steps"),
    (("dual", "str"), lambda d, s: f"the accumulated indices are {_fmt(d)} (dual) and {_fmt(s)} (STR)"),
    (("closest_dual", "closest_str"),
     lambda d, s: f"the closest configuration gives {_fmt(d)} (dual) and {_fmt(s)} (STR)"),
    (("first_k_exact",), lambda k: "the error is never within the tolerance" if k is None or k != k
     else f"the error is first within the tolerance at k = {_fmt(int(k))}"),
    (("max_abs_error_transient",), lambda v: f"the transients' max|y - y*| are {_by_run(v)}"),
    (("closest_to_an_edge_share_of_bracket",),
     lambda v: f"no minimiser comes closer to an edge of the bracket than {100 * v:.3g}% of its width"),
    (("min_count", "max_count"), lambda a, b: f"every gain has exactly {_fmt(a)} real root{'' if a == 1 else 's'} "
     "there" if a == b
     else f"the gains have between {_fmt(a)} and {_fmt(b)} real roots there"),
    (("examples_b1_eps_alpha_lam_M",),
     lambda v: "failing samples, as (b1, eps, alpha, lambda, M): " + ", ".join(
         "(" + ", ".join(_fmt(x) for x in e) + ")" for e in v)),
    (("max_abs_u_minmax",), lambda v: f"the largest minmax input is |u| = {_fmt(v)}"),
    (("best_for_estimates", "best_for_transient"),
     lambda a, b: f"the best estimates come with {a}, the best transient with {b}"),
    (("mean_param_error",), lambda v: f"the mean |theta_hat - theta| are {_by_run(v)}"),
    (("max_abs_u", "stopped", "divergence_stop"), lambda u, stop, lim: f"max|u| = {_fmt(u)}, " + (
        "and the run was stopped as divergent" if stop else
        f"{np.log10(lim / max(float(u), 1e-300)):.1f} decades below the divergence stop (|u| or |y| > {lim:g})")),
    (("max_abs_u",), lambda v: f"max|u| is {_by_run(v)}" if isinstance(v, dict) else f"max|u| = {_fmt(v)}"),
    (("first_k_lambda_1", "steps_with_lambda_1"),
     lambda k, n: "lambda is never 1" if k is None or k != k
     else f"lambda is first 1 at k = {_fmt(int(k))} and is 1 for {_fmt(n)} steps"),
    (("k_stop", "accumulated_index"),
     lambda k, v: f"the count stops at k = {_fmt(int(k))} with an accumulated index of {_fmt(v)}"),
    (("u_c", "u_l"), lambda a, b: f"the bracket is u_c = {_fmt(a)}, u_l = {_fmt(b)}"),
)


def measured_words(measured: dict) -> str:
    """The numbers a check measured beside its comparison or count, in words (``""`` when there are none).

    Known groups of keys read as a phrase (:data:`_WORDS`); any other key reads
    ``"name = value"`` with its underscores as spaces.
    """
    m = dict(measured)
    parts = []
    for keys, words in _WORDS:
        if all(k in m for k in keys):
            parts.append(words(*(m.pop(k) for k in keys)))
    parts += [f"{k.replace('_', ' ')} = {_by_run(v) if isinstance(v, dict) else _fmt(v)}" for k, v in m.items()]
    return "; ".join(parts)


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def load_docs(out_dir, stale: list[str] | None = None) -> list[dict]:
    """Every experiment ``ID.json`` in ``out_dir`` (without the run series), in thesis order.

    An ``ID.json`` an older dualopt wrote (assumptions as text lines, no
    checks) is left out, and its file name appended to ``stale`` when given.
    """
    docs = []
    for path in sorted(Path(out_dir).glob("*.json")):
        if path.name.startswith("."):  # a temporary file of an interrupted write
            continue
        try:
            doc = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(doc, dict) and "verdict" in doc and "id" in doc:
            current = (isinstance(doc["verdict"], dict) and "checks" in doc["verdict"]
                       and all(isinstance(a, dict) for a in doc.get("assumptions", [])))
            if not current:
                if stale is not None:
                    stale.append(path.name)
                continue
            doc.pop("runs", None)
            docs.append(doc)
    return sorted(docs, key=lambda d: _order_key(d["id"]))


def _order_key(name: str):
    import re

    m = re.match(r"fig(\d+)\.(\d+)([a-z]*)$", name)
    return (int(m.group(1)), int(m.group(2)), m.group(3)) if m else (99, 0, name)


def summary_rows(docs: list) -> list[dict]:
    """Figure, status, smallest margin, flipping assumption(s), fragile: one row per ID.json doc or Outcome."""
    rows = []
    for d in docs:
        if isinstance(d, Outcome):  # an outcome in memory (the notebooks)
            d = {"id": d.id, "verdict": d.final()}
        v = d["verdict"]
        rows.append({"id": d["id"], "status": v["status"], "smallest_margin": v.get("smallest_margin"),
                     "fragile": v.get("fragile", False), "flips": v.get("flips", []),
                     "boundary": v.get("boundary", {}), "figure": d.get("figure", f"{d['id']}.png"),
                     "status_at_defaults": v.get("status_at_defaults", v["status"]), "reason": v.get("reason", "")})
    return rows


def report_table(docs: list[dict]) -> str:
    """The Markdown summary table: figure, status, smallest margin, flipping assumption."""
    lines = ["| figure | status | at the defaults | smallest margin | fragile | flipped by |", "|---|---|---|---|---|---|"]
    for r in summary_rows(docs):
        flips = "; ".join(f"`{k}`: {t}" for k, t in r["boundary"].items()) or "-"
        lines.append(f"| [{r['id']}]({r['figure']}) | **{r['status']}** | {r['status_at_defaults']} | "
                     f"{_pct(r['smallest_margin'])} | {'yes' if r['fragile'] else 'no'} | {_cell(flips)} |")
    return "\n".join(lines)


def summary_table(docs: list) -> str:
    """A short plain-text summary for the terminal: id, status, margin, fragile, flipping assumptions."""
    rows = summary_rows(docs)
    w = max([len(r["id"]) for r in rows] + [6])
    lines = [f"{'figure':{w}s}  {'verdict':22s}  {'margin':>7s}  fragile  flipped by (or the reason)"]
    for r in rows:
        why = ", ".join(r["flips"]) or (r["reason"] if r["status"] != HOLDS else "-")
        lines.append(f"{r['id']:{w}s}  {r['status']:22s}  {_pct(r['smallest_margin']):>7s}  "
                     f"{'yes' if r['fragile'] else 'no ':7s}  {why[:70]}")
    return "\n".join(lines)


def _experiment_section(d: dict) -> list[str]:
    v = d["verdict"]
    anchor = d["id"].replace(".", "")
    fig = d.get("figure", f"{d['id']}.png")
    parts = [f'<a id="{anchor}"></a>', "", f"### {d['id']}: {d['caption']}", "",
             f"> {d['claim']}", "", f"*Quoted from section {d['section']}" +
             (f", {d['location']}" if d.get("location") else "") + ".*", "",
             f"**Verdict: {v['status']}**" + (" (fragile)" if v.get("fragile") else "") +
             f"; at the defaults: {v.get('status_at_defaults', v['status'])}, smallest margin "
             f"{_pct(v.get('smallest_margin'))}.", "", f"![{d['id']}]({fig})", ""]
    thesis = [c for c in v["checks"] if not c.get("extension")]
    ext = [c for c in v["checks"] if c.get("extension")]
    if thesis:
        parts += ["Checks of the quoted claim (at the defaults):", ""]
        parts += [f"- {check_sentence(c)}" for c in thesis]
        parts.append("")
    failed = [c for c in thesis if c["holds"] is False]
    if failed:
        parts += ["What failed: " + "; ".join(
            f"\u201c{c.get('phrase') or c['name']}\u201d, by {abs(c['margin']):.1%}" if c.get("margin") is not None
            else f"\u201c{c.get('phrase') or c['name']}\u201d" for c in failed) + ".", ""]
    if ext:
        parts += ["Extension checks (comparisons the quote does not make; not part of the verdict):", ""]
        parts += [f"- {check_sentence(c)}" for c in ext]
        parts.append("")
    sens = v.get("sensitivity")
    if sens:
        parts += [f"Sensitivity ({sens['n_points']} settings, {sens['elapsed_s']:.2f} s): status at each value of "
                  "each assumption, the others at their defaults:", "",
                  "| assumption | values -> status | reason for the range |", "|---|---|---|"]
        for k, a in sens["assumptions"].items():
            vals = ", ".join(f"{_short(x)}: {s}" for x, s in zip(a["values"], a["status"]))
            parts.append(f"| `{k}` | {_cell(vals)} | {_cell(a['reason'])} |")
        parts.append("")
        for k, t in sens.get("boundary", {}).items():
            parts.append(f"- boundary, `{k}`: {t}")
        if sens.get("boundary"):
            parts.append("")
    parts += ["| parameter | value | source |", "|---|---|---|"]
    for a in d.get("assumptions", []):
        parts.append(f"| `{a['name']}` | {_cell(_short(a['default']))} | {_cell(a['note'])} |")
    parts.append("")
    if isinstance(d.get("data"), dict) and "report" in d["data"]:
        parts += [d["data"]["report"], ""]
    parts += [f"Files: [{d['id']}.json]({d['id']}.json), [{fig}]({fig}); {d['elapsed_s']:.2f} s.", ""]
    return parts


def write_report(out_dir, extra_sections: list[str] | None = None) -> Path:
    """Write ``REPORT.md`` from every ``ID.json`` in ``out_dir`` (a subset run merges with what is there)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stale: list[str] = []
    docs = load_docs(out, stale)
    counts = {s: sum(d["verdict"]["status"] == s for d in docs) for s in STATUSES}
    fragile = sum(bool(d["verdict"].get("fragile")) for d in docs)
    parts = [
        "# Reproduction report: He (1989), *A Dual Adaptive Control for Linear Systems*",
        "",
        "Generated by `dualopt reproduce`. Each figure's claim is quoted in the thesis's words; every check names "
        "the phrase it measures and its relative margin (positive: holds by that share of the larger value). "
        "Every quantity the thesis does not state is an assumption with a range; the status is over the whole "
        "ranges (one assumption at a time, the full grid for at most three). Checks of comparisons the quote "
        "does not make are listed as extension checks and never decide a verdict. A margin is n/a where no "
        "check of the verdict has a scale: a yes/no outcome, or a count in which every case satisfies the claim "
        "(each check's sentence says which). Settling times: "
        + NEVER_SETTLES_RULE + ". "
        + ", ".join(f"{counts[s]} {s}" for s in STATUSES) + f"; {fragile} fragile (a margin under "
        f"{FRAGILE_MARGIN:.0%} or a single in-range change flips it).",
        "",
        report_table(docs),
        "",
        *([f"Left out, written by an older dualopt (reproduce them again): {', '.join(stale)}.", ""] if stale else []),
        "## Experiments",
        "",
    ]
    for d in docs:
        parts += _experiment_section(d)
    for sec in extra_sections or []:
        parts += [sec, ""]
    path = out / "REPORT.md"
    write_text(path, "\n".join(parts))
    return path


def register(exp: Experiment, doc: str = "") -> Experiment:
    """Register ``exp`` in :data:`dualopt.registry.EXPERIMENTS` (its ``doc`` opens "Reproduces Fig. ...")."""
    from dualopt.registry import register_experiment

    exp.doc = doc
    return register_experiment(exp.id)(exp)
