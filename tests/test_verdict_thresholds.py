"""Each chapter's verdict threshold, pushed across its margin: the verdict must flip there.

The threshold is set from the measured numbers of a real run (never from the
thesis), a hair either side of the value at which the deciding check turns:
the verdict must be ``holds`` on one side and ``does not hold`` on the other,
and the deciding margin must be that hair. A judge that compared the wrong
run, the wrong window, the wrong operator or the wrong threshold would flip
elsewhere (or not at all). Also here: the two readings that issue 15 added
to section 6.4 (the exponent of (6.37), the step of the gain change).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dualopt.experiments.base import FAILS, HOLDS, RunPool, Verdict, tracking_sse
from dualopt.registry import EXPERIMENTS, load_all

load_all()
HAIR = 1e-9


@pytest.fixture(scope="module")
def pool():
    return RunPool()


def _status(exp_id, pool, **overrides):
    out = EXPERIMENTS[exp_id].run(pool, explore=False, **overrides)
    return out.verdict.status, out.verdict


def _thesis_margins(verdict):
    return [c.margin for c in verdict.checks if not c.extension]


def _flips(exp_id, pool, name, at, **fixed):
    """Verdicts a hair below and above the threshold value ``at`` of parameter ``name``."""
    lo = _status(exp_id, pool, **fixed, **{name: at * (1 - HAIR)})
    hi = _status(exp_id, pool, **fixed, **{name: at * (1 + HAIR)})
    return lo, hi


# ------------------------------------------------------------------ chapter 3: Fig. 3.11's change threshold
def test_ch3_fig311_change_threshold_flips_at_the_smallest_spread(pool):
    """'changes as alpha does' = a spread above change_threshold: the verdict turns at the smaller spread."""
    exp = EXPERIMENTS["fig3.11"]
    fixed = {"either_reading": "changes"}  # both checks are spreads against the same threshold
    runs = list(exp.run(pool, explore=False, **fixed).runs.values())
    t = exp.params["transient_end"]
    transient = [np.abs(r.series["y"] - r.series["y_ref"])[r.series["k"] <= t].max() for r in runs]
    estimate = [np.linalg.norm(r.series["theta_hat"] - r.series["theta_true"], axis=1).mean() for r in runs]
    spreads = [max(v) / min(v) - 1 for v in (transient, estimate)]  # 'relative spread', by hand
    assert np.isfinite(min(spreads)) and min(spreads) > 0
    (s_lo, v_lo), (s_hi, v_hi) = _flips("fig3.11", pool, "change_threshold", min(spreads), **fixed)
    assert (s_lo, s_hi) == (HOLDS, FAILS)
    assert 0 < min(_thesis_margins(v_lo)) < 10 * HAIR and -10 * HAIR < min(_thesis_margins(v_hi)) < 0


# ------------------------------------------------------------------ chapter 4: the bracket of Lemma 1
def _fake_locus(root):
    """Generated-function stand-ins: a quintic with roots root, -5, -6, -7, -8; bracket (0, 1); V minimal at root."""
    def quintic(alpha, lam, **_):
        c = np.poly([root, -5.0, -6.0, -7.0, -8.0])
        return np.tile(c, (np.size(alpha), 1))

    def bounds(**_):
        return 0.0, 1.0

    def cost(u, **_):
        return (np.asarray(u) - root) ** 2

    return quintic, bounds, cost


@pytest.mark.parametrize("edge", [0.0, 1.0])
def test_ch4_locus_verdict_flips_at_the_bracket_edge(edge):
    """A minimiser just inside the bracket (u_c, u_l) holds; just outside (beyond the round-off allowance) fails."""
    from dualopt.experiments.ch4 import judge_locus, root_locus

    judge = judge_locus(("between", "only one"))
    p = {"case": 1, "lam_over_alpha": 1.0, "M": 2.0}
    tol = 1e-9 * (1 + 0.0 + 1.0)  # root_locus's allowance for round-off at the bracket's edges
    outward = 1.0 if edge == 1.0 else -1.0
    verdicts = []
    for step in (-1e-6, 0.5 * tol, 3 * tol):  # well inside, inside the allowance, outside it
        data = root_locus(*_fake_locus(edge + outward * step), {}, 1.0, np.array([1.0, 2.0]))
        verdicts.append(Verdict.from_checks(judge(p, {}, data)).status)
    assert verdicts == [HOLDS, HOLDS, FAILS]


# ------------------------------------------------------------------ chapter 5: Fig. 5.1's SSE comparison
def _scaled_tracking(res, c):
    """The run with its tracking error y - y* multiplied by c (everything else as it was)."""
    s = dict(res.series)
    s["y"] = s["y_ref"] + c * (s["y"] - s["y_ref"])
    return dataclasses.replace(res, series=s)


def test_ch5_fig51_verdict_flips_where_the_dual_sse_meets_the_better_rival(pool):
    from dualopt.experiments.ch5 import DUAL, GOODWIN, PADILLA

    exp = EXPERIMENTS["fig5.1"]
    p = exp.resolve()
    runs = exp.run(pool, explore=False).runs
    k0 = int(p["window_from"])
    best_rival = min(tracking_sse(runs[GOODWIN], k0), tracking_sse(runs[PADILLA], k0))
    c = np.sqrt(best_rival / tracking_sse(runs[DUAL], k0))  # the dual's SSE x c^2 = the better rival's
    got = []
    for factor in (1 - HAIR, 1 + HAIR):
        moved = dict(runs, **{DUAL: _scaled_tracking(runs[DUAL], c * factor)})
        v = Verdict.from_checks(exp.judge(p, moved, {}))
        got.append((v.status, v.smallest_margin()))
    assert [s for s, _ in got] == [HOLDS, FAILS]
    assert 0 < got[0][1] < 10 * HAIR and -10 * HAIR < got[1][1] < 0


# ------------------------------------------------------------------ chapter 6: Fig. 6.6's 'good' estimate
def test_ch6_fig66_good_fraction_flips_at_the_larger_measured_error(pool):
    from dualopt.experiments.base import param_error_at
    from dualopt.experiments.ch6 import _dual_label, _last_before_change

    exp = EXPERIMENTS["fig6.6"]
    p = exp.resolve({"good_reading": "absolute"})
    d = exp.run(pool, explore=False, good_reading="absolute").runs[_dual_label(p["K_large"])]
    e0 = float(np.linalg.norm(np.asarray(p["theta0"]) - d.series["theta_true"][0]))
    worst = max(param_error_at(d, _last_before_change(p)), d.metrics["final_param_error"]) / e0
    (s_lo, _), (s_hi, v_hi) = _flips("fig6.6", pool, "good_fraction", worst, good_reading="absolute")
    assert (s_lo, s_hi) == (FAILS, HOLDS)
    assert 0 <= min(_thesis_margins(v_hi)) < 10 * HAIR


# ------------------------------------------------------------------ chapter 7: 'almost perfect tracking'
def test_ch7_fig74_tracking_tol_flips_each_window_check_at_its_error(pool):
    """Each window's check turns where tracking_tol passes that window's max|y - y*|; the verdict at the larger.

    Fig. 7.4 at ``delay = 2`` (the literal reading in its range): at its default (n + m = 4 steps) the
    errors in both windows are round-off (1e-12), too small to push a threshold across.
    """
    from dualopt.experiments.ch7 import EF

    fixed = {"delay": 2}
    exp = EXPERIMENTS["fig7.4"]
    p = exp.resolve(fixed)
    ef = exp.run(pool, explore=False, **fixed).runs[EF]
    k, err = ef.series["k"], np.abs(ef.series["y"] - ef.series["y_ref"])
    d, kc = p["delay"], p["change_k"]
    windows = [(d + 1, kc), (kc + d + 1, p["steps"])]  # 'After two steps', and two steps after the change
    errors = [float(err[(k >= a) & (k <= b)].max()) for a, b in windows]
    assert min(errors) > 1e-6

    def window_checks(v):
        return [c for c in v.checks if not c.extension and "max|y - y*|" in c.name]

    for i, e in enumerate(errors):
        (_, v_lo), (_, v_hi) = _flips("fig7.4", pool, "tracking_tol", e, **fixed)
        lo, hi = window_checks(v_lo)[i], window_checks(v_hi)[i]
        assert (lo.holds, hi.holds) == (False, True)
        assert -10 * HAIR < lo.margin < 0 <= hi.margin < 10 * HAIR
    (s_lo, _), (s_hi, _) = _flips("fig7.4", pool, "tracking_tol", max(errors), **fixed)
    assert (s_lo, s_hi) == (FAILS, HOLDS)


# ------------------------------------------------------------------ section 6.4's readings
def test_printed_637_schedule_is_the_growing_alpha_on_both_engines():
    from types import SimpleNamespace

    from dualopt.simulate import run_config
    from dualopt.weights import SCHEDULES, Weights

    e, z = np.array([2.0, -0.5]), np.array([[1.0, 2.0], [0.0, 3.0]])
    ctx = SimpleNamespace(R=2, e_prev=e, z=z, k=3, active=np.ones(2, bool))
    a, lam, _ = Weights("6.37-printed", 0.3, 1.5).evaluate(ctx)
    np.testing.assert_allclose(a, 0.3 * np.abs(e) * (1 + np.sum(z * z, axis=1)) ** 2, rtol=1e-15)
    np.testing.assert_allclose(lam, 1.5 * np.abs(e), rtol=1e-15)
    assert "6.37-printed" not in SCHEDULES  # a reading of an erratum, not offered as a schedule
    # the schedule code runs in both engines (section 6.4's law is numpy-only, so the dual law (3.16) carries it)
    cfg = {"plant": "eq3.37", "estimator": "projection", "controller": "dual-projection", "alpha": 0.1, "lam": 1.0,
           "theta0": [0.1] * 4, "reference": "square-wave", "y_init": [0.0, 0.0], "u_init": [0.0], "steps": 60,
           "controller_options": {"schedule": "6.37-printed"}}
    ref = run_config(dict(cfg, engine="numpy")).run(0)
    fast = run_config(dict(cfg, engine="compiled")).run(0)
    np.testing.assert_allclose(fast.series["u"], ref.series["u"], rtol=1e-9, atol=1e-12)
    corrected = run_config(dict(cfg, engine="numpy", controller_options={"schedule": "6.37"})).run(0)
    assert not np.allclose(corrected.series["u"], ref.series["u"])  # the reading changes the run


def test_section64_readings_reach_the_runs_and_the_judges():
    from dualopt.experiments.ch6 import _last_before_change

    for exp_id in ("fig6.3", "fig6.4", "fig6.5", "fig6.6"):
        exp = EXPERIMENTS[exp_id]
        assert set(exp.range_of("alpha_reading")) == {"decaying, as (6.21)", "growing, as printed"}
        schedules = {c["controller_options"]["schedule"] for c in exp.build(exp.resolve(
            {"alpha_reading": "growing, as printed"})).values() if c["controller"] == "dual-pole-placement"}
        assert schedules == {"6.37-printed"}
    exp = EXPERIMENTS["fig6.5"]
    firsts = {}
    for reading in exp.range_of("change_reading"):
        p = exp.resolve({"change_reading": reading})
        cfg = next(iter(exp.build(p).values()))
        firsts[reading] = cfg["plant_options"]["schedule_override"][0][0]
        assert _last_before_change(p) == firsts[reading] - 1
    assert firsts == {"from y(231) on": 231, "from y(230) on": 230}
