"""Verdict code of dualopt.experiments.base: a small change of a measured number flips the verdict.

Each helper is fed hand-made series whose answer is known, then the same data
moved by a hair across the threshold, so a changed comparison operator, window
bound or fold rule is seen.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from dualopt.experiments.base import (
    COUNT_NO_SLACK,
    FAILS,
    HOLDS,
    UNCHECKABLE,
    YES_NO,
    Check,
    RunPool,
    Verdict,
    compare,
    first_k_below,
    check_sentence,
    relative_margin,
    settle_compare,
    max_abs_error,
    mean_param_error,
    param_error,
    param_error_at,
    tracking_sse,
)


@pytest.mark.parametrize("op, left, right, holds", [
    ("<", 1.0, 1.0, False), ("<", 1.0 - 1e-12, 1.0, True), ("<=", 1.0, 1.0, True), ("<=", 1.0 + 1e-12, 1.0, False),
    (">", 1.0, 1.0, False), (">", 1.0 + 1e-12, 1.0, True), (">=", 1.0, 1.0, True), (">=", 1.0 - 1e-12, 1.0, False),
])
def test_compare_at_the_threshold(op, left, right, holds):
    c = compare("x", left, op, right, run=3)
    assert c.holds is holds and c.name == "x"
    assert c.measured == {"left": left, "op": op, "right": right, "run": 3}


@pytest.mark.parametrize("left, right", [(np.nan, 1.0), (1.0, np.nan)])
def test_compare_nan_is_not_measurable(left, right):
    c = compare("x", left, "<", right)
    assert c.holds is None and c.detail == "not a number" and c.margin is None


def test_compare_with_infinity_is_decided():
    assert compare("x", 1.0, "<", np.inf).holds is True and compare("x", np.inf, "<", 1.0).holds is False
    assert compare("x", 1.0, "<", np.inf).margin == 1.0 and compare("x", np.inf, "<", 1.0).margin == -1.0


@pytest.mark.parametrize("left, op, right, margin", [
    (1.0, "<", 2.0, 0.5), (2.0, "<", 1.0, -0.5), (1.0, ">", 2.0, -0.5), (2.0, ">=", 1.0, 0.5),
    (0.0, "<=", 0.0, 0.0), (-1.0, "<", 1.0, 2.0), (3.0, "<=", 4.0, 0.25),
])
def test_relative_margin_by_hand(left, op, right, margin):
    assert relative_margin(left, op, right) == pytest.approx(margin, rel=1e-15)
    assert compare("x", left, op, right).margin == pytest.approx(margin, rel=1e-15)


def test_verdict_folding():
    ok, bad, unk = Check("a", True), Check("b", False, detail="why"), Check("c", None, detail="nan")
    v = Verdict.from_checks([ok, ok])
    assert (v.status, v.reason) == (HOLDS, "all checks hold: a; a")
    v = Verdict.from_checks([ok, bad, unk])
    assert (v.status, v.reason) == (FAILS, "fails: b (why)")  # a failure outranks an unknown
    v = Verdict.from_checks([ok, unk])
    assert (v.status, v.reason) == (UNCHECKABLE, "not measurable: c (nan)")
    v = Verdict.from_checks([Check("d", False), Check("e", False)])
    assert v.reason == "fails: d; fails: e"
    v = Verdict.from_checks([Check("f", None)])
    assert v.reason == "not measurable: f"
    v = Verdict.from_checks([])
    assert v.status == UNCHECKABLE and v.checks == []
    # an extension check never decides the thesis verdict, but is kept
    ext = Check("g", False, extension=True)
    v = Verdict.from_checks([ok, ext])
    assert v.status == HOLDS and v.reason == "all checks hold: a" and v.checks == [ok, ext]
    assert Verdict.from_checks([ext]).status == UNCHECKABLE


def test_smallest_margin():
    v = Verdict.from_checks([compare("a", 1.0, "<", 2.0), compare("b", 3.0, "<", 4.0),
                             compare("c", 9.0, "<", 1.0, extension=True)])
    assert v.smallest_margin() == pytest.approx(0.25)  # the extension's -0.89 does not count
    assert Verdict.from_checks([Check("a", True)]).smallest_margin() is None
    # a failed check without a margin: the verdict's margin is not the passing check's +50%
    failing = Verdict.from_checks([compare("a", 1.0, "<", 2.0), Check("b", False)])
    assert failing.status == FAILS and failing.smallest_margin() is None
    mixed = Verdict.from_checks([compare("a", 1.0, "<", 2.0), Check("b", False), compare("c", 2.0, "<", 1.6)])
    assert mixed.smallest_margin() == pytest.approx(-0.2)


def test_a_hair_flips_a_claim():
    """'dual < STR' from measured sums: equal sums do not hold; one ulp less does."""
    assert Verdict.from_checks([compare("dual < STR", 10.0, "<", 10.0)]).status == FAILS
    assert Verdict.from_checks([compare("dual < STR", np.nextafter(10.0, 0), "<", 10.0)]).status == HOLDS


def _res(y, y_ref, k=None, theta_hat=None, theta_true=None):
    y = np.asarray(y, float)
    s = {"k": np.arange(1, y.size + 1) if k is None else np.asarray(k), "y": y, "y_ref": np.asarray(y_ref, float)}
    if theta_hat is not None:
        s["theta_hat"], s["theta_true"] = np.asarray(theta_hat, float), np.asarray(theta_true, float)
    return SimpleNamespace(series=s)


def test_tracking_sse_and_max_error_windows():
    r = _res([1.0, 2.0, 3.0, 4.0], [0.0, 0.0, 0.0, 0.0])  # k = 1..4, errors 1, 2, 3, 4
    assert tracking_sse(r) == 30.0
    assert tracking_sse(r, k_from=2) == 29.0 and tracking_sse(r, k_from=2, k_to=3) == 13.0
    assert tracking_sse(r, k_to=1) == 1.0
    assert max_abs_error(r) == 4.0 and max_abs_error(r, 1, 3) == 3.0 and max_abs_error(r, 2, 2) == 2.0
    assert np.isnan(max_abs_error(r, 5))
    r2 = _res([-1.0, 0.5], [0.0, 1.0])
    assert max_abs_error(r2) == 1.0 and tracking_sse(r2) == 1.25


def test_param_errors():
    th = [[1.0, 0.0], [3.0, 4.0], [0.0, 0.0]]
    r = _res([0, 0, 0], [0, 0, 0], theta_hat=th, theta_true=[[0.0, 0.0]] * 3)
    np.testing.assert_array_equal(param_error(r), [1.0, 5.0, 0.0])
    assert mean_param_error(r) == 2.0 and mean_param_error(r, 2) == 2.5 and mean_param_error(r, 1, 2) == 3.0
    assert np.isnan(mean_param_error(r, 4))
    assert param_error_at(r, 2) == 5.0 and param_error_at(r, 3) == 0.0 and np.isnan(param_error_at(r, 9))


def test_first_k_below():
    k = np.arange(1, 8)
    v = np.array([5.0, 0.5, 2.0, 0.9, 0.8, 0.1, 0.05])
    assert first_k_below(v, k, 1.0) == 4.0  # below from k = 4 on (k = 2 dips but comes back)
    assert first_k_below(v, k, 0.9) == 5.0  # 0.9 is not below 0.9
    assert first_k_below(v, k, 1.0, k_from=5) == 5.0
    assert first_k_below(v, k, 10.0) == 1.0 and first_k_below(v, k, 10.0, k_from=3) == 3.0
    assert np.isnan(first_k_below(v, k, 0.01))  # never
    assert np.isnan(first_k_below(v, k, 1.0, k_from=9))
    assert np.isnan(first_k_below(np.array([1.0, np.nan]), np.array([1, 2]), 2.0))


def test_compare_keeps_what_it_was_given():
    c = compare("dual < STR", np.nan, "<", 2.0, phrase="smaller error", extension=True, run=1)
    assert (c.name, c.phrase, c.extension) == ("dual < STR", "smaller error", True)
    assert c.measured == {"left": None, "op": "<", "right": 2.0, "run": 1} or (
        np.isnan(c.measured["left"]) and {k: v for k, v in c.measured.items() if k != "left"}
        == {"op": "<", "right": 2.0, "run": 1})
    d = compare("x", 1.0, "<", 2.0, phrase="p")
    assert d.detail == "" and d.phrase == "p" and d.extension is False


def test_first_k_below_at_the_last_step():
    assert first_k_below(np.array([5.0, 0.1]), np.array([1, 2]), 1.0) == 2.0


def test_first_k_below_up_to_k_to():
    k = np.arange(1, 8)
    v = np.array([5.0, 0.5, 2.0, 0.9, 0.8, 3.0, 4.0])  # settles at k = 4, leaves again at k = 6
    assert np.isnan(first_k_below(v, k, 1.0))
    assert first_k_below(v, k, 1.0, k_to=5) == 4.0 and np.isnan(first_k_below(v, k, 1.0, k_to=6))
    assert first_k_below(v, k, 1.0, k_to=2) == 2.0


@pytest.mark.parametrize("subject, op, other, holds, margin", [
    (np.nan, ">", 120.0, False, -1.0),   # "takes a longer time to settle down": it never settles (old rule: held)
    (np.nan, ">", np.nan, False, -1.0),  # neither settles (old rule: inf > inf, failed as a tie, margin nan)
    (np.nan, "<=", np.nan, False, -1.0),  # "converges faster", neither converges (old rule: inf <= inf held)
    (np.nan, "<=", 50.0, False, -1.0),
    (80.0, ">", np.nan, False, -1.0),    # the compared run never settles: the subject is not the later one
    (80.0, "<=", np.nan, True, 1.0),     # the subject settles, the compared run never does: it is the faster
    (80.0, ">", 60.0, True, 0.25), (80.0, ">", 80.0, False, 0.0), (60.0, "<=", 80.0, True, 0.25),
])
def test_settle_rule_a_run_that_never_settles(subject, op, other, holds, margin):
    c = settle_compare("settle", subject, op, other, window="by k = 230", phrase="settle down")
    assert c.holds is holds and c.margin == pytest.approx(margin) and c.phrase == "settle down"
    assert (c.measured["left"], c.measured["right"]) == (np.inf if np.isnan(subject) else subject,
                                                         np.inf if np.isnan(other) else other)
    assert c.measured["never_settles"] == [r for r, v in (("described", subject), ("compared", other)) if np.isnan(v)]
    if np.isnan(subject):
        assert c.detail.startswith("the run the sentence describes never settles by k = 230")
    elif np.isnan(other):
        assert "the compared run never settles by k = 230" in c.detail
    else:
        assert c.detail == ""
    assert Verdict.from_checks([c]).status == (HOLDS if holds else FAILS)
    sentence = check_sentence(c.to_dict())
    assert ("measured never" in sentence) == bool(np.isnan(subject)) and "never_settles" not in sentence


@pytest.mark.parametrize("subject, op, other, holds, margin", [
    (5.0, "<", 7.0, False, 0.0),   # Fig. 5.2: 2 steps on a 400-step axis at resolution 0.01 (4 steps): a tie
    (5.0, "<=", 7.0, True, 0.0),   # a tie holds for <=
    (206.0, ">", 205.0, False, 0.0),  # Fig. 6.5's one step
    (5.0, "<", 9.0, True, 4 / 9),  # 4 steps apart: the figure shows it
    (np.nan, "<", 7.0, False, -1.0),  # the settle rule first: the described run never settles
    (5.0, "<", np.nan, True, 1.0),
])
def test_settling_times_closer_than_the_figure_resolves_are_a_tie(subject, op, other, holds, margin):
    c = settle_compare("settle", subject, op, other, window="by k = 400", phrase="converges", k_apart=4.0)
    assert c.holds is holds and c.margin == pytest.approx(margin)
    tie = np.isfinite(subject) and np.isfinite(other) and abs(subject - other) < 4.0
    assert ("plot_k_apart" in c.measured) == tie
    if tie:
        assert (c.measured["left"], c.measured["right"]) == (subject, subject)
        assert (c.measured["settle_left"], c.measured["settle_right"]) == (subject, other)
        sentence = check_sentence(c.to_dict())
        assert f"k = {subject:g} and k = {other:g}" in sentence and "less than 4 steps apart" in sentence
    assert settle_compare("settle", subject, op, other, window="w").holds is (
        bool(np.isfinite(subject)) and (not np.isfinite(other) or {"<": subject < other, "<=": subject <= other,
                                                                   ">": subject > other}[op]))


def test_empty_windows_do_not_warn():
    import warnings

    r = _res([0, 0], [0, 0], theta_hat=[[1.0], [2.0]], theta_true=[[0.0], [0.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert np.isnan(mean_param_error(r, 5))


def test_param_error_is_a_difference():
    r = _res([0, 0], [0, 0], theta_hat=[[1.0, 1.0], [2.0, 0.0]], theta_true=[[1.0, 0.0], [0.0, 0.0]])
    np.testing.assert_array_equal(param_error(r), [1.0, 2.0])


def test_relative_margin_with_infinities():
    assert relative_margin(np.inf, ">", 1.0) == 1.0 and relative_margin(1.0, ">", np.inf) == -1.0
    assert relative_margin(1.0, "<=", np.inf) == 1.0 and relative_margin(np.inf, ">=", 1.0) == 1.0
    assert np.isnan(relative_margin(np.inf, "<", np.inf)) and np.isnan(relative_margin(np.inf, ">", np.inf))
    assert relative_margin(0.0, ">", 0.0) == 0.0


def test_verdict_reasons_and_kept_checks():
    unk1, unk2, bad = Check("u1", None), Check("u2", None, detail="d"), Check("b", False)
    v = Verdict.from_checks([unk1, unk2])
    assert v.reason == "not measurable: u1; not measurable: u2 (d)" and v.checks == [unk1, unk2]
    v = Verdict.from_checks([bad, unk1])
    assert v.checks == [bad, unk1]
    ext = Check("e", True, extension=True)
    v = Verdict.from_checks([ext])
    assert v.reason == "no measurable check of the quoted claim" and v.checks == [ext]


def test_to_dict():
    c = compare("a", 1.0, "<", 2.0)
    assert c.phrase == "" and c.to_dict() == {"name": "a", "holds": True,
                                              "measured": {"left": 1.0, "op": "<", "right": 2.0}, "detail": "",
                                              "phrase": "", "extension": False, "margin": 0.5, "no_margin": ""}
    v = Verdict.from_checks([c])
    assert v.to_dict() == {"status": HOLDS, "reason": "all checks hold: a", "smallest_margin": 0.5,
                           "checks": [c.to_dict()]}


def test_fig311_tradeoff_margin():
    from dualopt.experiments.ch3 import _tradeoff_margin

    errs = {"a": 1.0, "b": 2.0, "c": 3.0}
    assert _tradeoff_margin(errs, {"a": 5.0, "b": 4.0, "c": 6.0}) == pytest.approx(0.2)  # b's transient lead on a
    assert _tradeoff_margin(errs, {"a": 3.0, "b": 4.0, "c": 6.0}) == pytest.approx(-0.25)  # a wins both, by 25%
    assert _tradeoff_margin(errs, {"a": 3.0, "b": 9.0, "c": 3.3}) == pytest.approx(-1 / 11)


def test_fraction_check_sentence_in_words():
    from dualopt.experiments.base import fraction_check

    bad = check_sentence(fraction_check("case b", 120, 314, phrase="further from the origin", width=2).to_dict())
    assert bad == ("\u201cfurther from the origin\u201d: case b: 120 of 314 cases satisfy it; it does not hold "
                   "(fails in 61.8% of them); also: width = 2.")
    ok = check_sentence(fraction_check("locus", 121, 121).to_dict())
    assert ok == f"locus: 121 of 121 cases satisfy it; it holds; no margin: {COUNT_NO_SLACK}."


def test_every_check_kind_has_a_margin_or_says_why_not():
    """A comparison has a margin; a yes/no check and a count that holds say in words why they have none."""
    from dualopt.experiments.base import fraction_check

    assert compare("c", 1.0, "<", 2.0).margin == 0.5 and compare("c", 1.0, "<", 2.0).no_margin == ""
    held, failed = fraction_check("n", 5, 5), fraction_check("n", 4, 5)
    assert held.margin is None and held.no_margin == COUNT_NO_SLACK
    assert failed.margin == pytest.approx(-0.2) and failed.no_margin == ""  # a failing count has its share
    yes = Check("switch", True, {"first_k_lambda_1": 7.0, "steps_with_lambda_1": 145}, no_margin=YES_NO)
    sentence = check_sentence(yes.to_dict())
    assert sentence == (f"switch: it holds; no margin: {YES_NO}; measured: lambda is first 1 at k = 7 and is 1 "
                        "for 145 steps.")
    assert "first_k" not in sentence


@pytest.mark.parametrize("measured, words", [
    ({"value_left": 0.001932, "value_right": 4.761e-08, "plot_floor": 0.02538},
     "the values themselves are 0.001932 and 4.761e-08; the figure cannot tell values below 0.02538 apart and "
     "shows each of those at that level"),
    ({"dual_total": 132.5, "str_total": 515.0},
     "over the whole run the tracking SSE is 132.5 for the dual law and 515 for the STR"),
    ({"dual": 1205.0, "str": 13.24, "dual_steps": 208, "str_steps": 67},
     "the dual law accumulates 1205 over 208 steps, the STR 13.24 over 67 steps"),
    ({"first_k_exact": 2.0}, "the error is first within the tolerance at k = 2"),
    ({"first_k_exact": float("nan")}, "the error is never within the tolerance"),
    ({"min_count": 1, "max_count": 1}, "every gain has exactly 1 real root there"),
    ({"min_count": 0, "max_count": 2}, "the gains have between 0 and 2 real roots there"),
    ({"min_count": 2, "max_count": 2}, "every gain has exactly 2 real roots there"),
    ({"max_abs_u": 10.0, "stopped": False, "divergence_stop": 1e8},
     "max|u| = 10, 7.0 decades below the divergence stop (|u| or |y| > 1e+08)"),
    ({"max_abs_u": 3e8, "stopped": True, "divergence_stop": 1e8},
     "max|u| = 3e+08, and the run was stopped as divergent"),
    ({"max_abs_u": {"a": 3.4, "b": 3.98}}, "max|u| is 3.4 (a), 3.98 (b)"),
    ({"k_stop": 208.0, "accumulated_index": 1205.04}, "the count stops at k = 208 with an accumulated index of 1205"),
    ({"odd_thing": 3}, "odd thing = 3"),
    ({}, ""),
])
def test_measured_numbers_read_as_words(measured, words):
    from dualopt.experiments.base import measured_words

    assert measured_words(measured) == words


def test_no_report_sentence_prints_a_measured_key():
    """Every measured key the experiments write reads as words: no sentence shows a key with underscores."""
    from dualopt.experiments.base import _WORDS

    known = {k for keys, _ in _WORDS for k in keys}
    from dualopt.registry import EXPERIMENTS

    pool = RunPool()
    for exp_id in ("fig3.3", "fig3.8", "fig3.11", "fig4.1", "fig5.2", "fig7.2b", "fig7.3"):
        exp = EXPERIMENTS[exp_id]
        o = exp.run(pool, steps=120) if "steps" in exp.params else exp.run(pool)
        for c in o.verdict.checks:
            extra = set(c.measured) - {"left", "op", "right", "cases", "satisfied", "never_settles"}
            assert extra <= known, (exp_id, extra - known)
            sentence = check_sentence(c.to_dict())
            keys = extra - {"u_c", "u_l"}  # the thesis's own symbols may be named
            assert not any(f"{k}: " in sentence or f"{k} = " in sentence for k in keys), sentence  # key: value
            assert c.margin is not None or c.no_margin or c.holds is None, (exp_id, c.name)
