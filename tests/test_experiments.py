"""The experiment registry, verdicts with margins and sensitivity, `dualopt reproduce` and REPORT.md.

`dualopt reproduce --all --no-sensitivity` runs once (module fixture, into a
temporary folder); most tests read what it wrote. The sweep machinery is
tested on small synthetic experiments and on two cheap figures. No test pins
a thesis verdict: the verdicts are whatever the data say; what is tested is
that they are computed, quoted, swept and reported as the issue asks, and the
facts that follow from the text by construction (Fig. 3.7's two readings).
"""

from __future__ import annotations

import contextlib
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest

from dualopt.cli import main
from dualopt.experiments import ordered_ids
from dualopt.experiments.base import (
    DEPENDS,
    FAILS,
    HOLDS,
    UNCHECKABLE,
    Check,
    Experiment,
    RunPool,
    Verdict,
    boundary_text,
    compare,
    fraction_check,
    load_docs,
    relative_margin,
    summary_table,
)
from dualopt.registry import EXPERIMENTS, load_all

load_all()

REQUIRED = ["fig3.3", "fig3.4", "fig3.5", "fig3.7", "fig3.8", "fig3.9", "fig3.10", "fig3.11", "fig3.12", "fig3.13",
            "fig4.1", "fig4.2", "fig5.1", "fig5.2", "fig6.1", "fig6.2", "fig6.3", "fig6.4", "fig6.5", "fig6.6",
            "fig7.2a", "fig7.2b", "fig7.3", "fig7.4", "fig7.5"]
THESIS = Path(__file__).resolve().parents[1].parent / "shared" / "thesis.md"  # ../shared of the repository


def _cli(args) -> tuple[int, str]:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(args)
    return rc, buf.getvalue()


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("results")
    rc, stdout = _cli(["reproduce", "--all", "--out", str(out), "--no-progress", "--no-sensitivity"])
    assert rc == 0
    return out, stdout


def _load(out, exp_id):
    return json.loads((out / f"{exp_id}.json").read_text())


def _norm(text: str) -> str:
    """Letters and digits only (the thesis's LaTeX and the quotes' Greek letters spelled alike)."""
    text = text.replace("\u03b1", "alpha").replace("\u03bb", "lambda").replace("\u03f5", "epsilon")
    text = re.sub(r"\\(alpha|lambda|epsilon|hat|theta)", r" \1 ", text)
    return re.sub(r"[^a-z0-9]", "", text.lower())


# ------------------------------------------------------------------ registry and claims
def test_every_figure_is_registered_in_thesis_order():
    ids = ordered_ids()
    for i in REQUIRED:
        assert i in ids
    assert ids.index("fig3.9") < ids.index("fig3.10") < ids.index("fig4.1") < ids.index("fig7.2a") < ids.index("fig7.2b")


@pytest.mark.parametrize("exp_id", REQUIRED)
def test_experiment_metadata_and_assumptions(exp_id):
    e = EXPERIMENTS[exp_id]
    assert e.caption.startswith("Fig.") and e.claim and e.section and e.location
    assert e.doc.startswith(f"Reproduces Fig. {exp_id[3:].rstrip('ab')}")
    table = {a["name"]: a for a in e.assumption_table()}
    for k in e.params:
        note = e.notes[k]
        assert note.startswith(("stated", "assumed", "display")), (exp_id, k)
        if note.startswith("assumed"):
            _values, reason = e.ranges[k]
            assert reason and table[k]["range"][0] == e.params[k] and not table[k]["stated"], (exp_id, k)
        elif note.startswith("display"):
            assert k not in table
        else:
            assert table[k]["stated"] and table[k]["range"] == [e.params[k]]


@pytest.mark.skipif(not THESIS.exists(), reason="the thesis text is not in this checkout")
@pytest.mark.parametrize("exp_id", REQUIRED)
def test_claims_are_quoted_verbatim(exp_id):
    """Every part of a claim (parts joined by ' ... ') is a passage of the thesis."""
    text = _norm(THESIS.read_text())
    for part in EXPERIMENTS[exp_id].claim.split(" ... "):
        assert _norm(part) in text, (exp_id, part)


def test_every_thesis_check_names_a_phrase_of_its_quote(reproduced):
    out, _ = reproduced
    for i in REQUIRED:
        doc = _load(out, i)
        claim = _norm(doc["claim"])
        for c in doc["verdict"]["checks"]:
            if c["extension"]:
                continue
            assert c["phrase"], (i, c["name"])
            for part in c["phrase"].split(" ... "):
                assert _norm(part) in claim, (i, c["phrase"])


# ------------------------------------------------------------------ verdict mechanics
def test_verdict_folding_ignores_extension_checks():
    assert Verdict.from_checks([Check("a", True), Check("b", True)]).status == HOLDS
    assert Verdict.from_checks([Check("a", True), Check("b", False)]).status == FAILS
    assert Verdict.from_checks([Check("a", True), Check("b", False, extension=True)]).status == HOLDS
    assert Verdict.from_checks([Check("b", False, extension=True)]).status == UNCHECKABLE
    assert Verdict.from_checks([Check("a", True), Check("b", None)]).status == UNCHECKABLE
    assert Verdict.from_checks([]).status == UNCHECKABLE


def test_margins():
    assert relative_margin(1.0, "<", 2.0) == pytest.approx(0.5)
    assert relative_margin(2.0, "<", 1.0) == pytest.approx(-0.5)
    assert relative_margin(3.0, ">", 1.0) == pytest.approx(2 / 3)
    assert relative_margin(0.0, "<=", 0.0) == 0.0
    c = compare("x", 99.75, "<", 100.0)
    assert c.holds and c.margin == pytest.approx(0.0025)
    assert compare("x", float("nan"), "<", 1.0).holds is None
    v = Verdict.from_checks([c, compare("y", 1.0, "<", 4.0), compare("z", 5.0, "<", 1.0, extension=True)])
    assert v.smallest_margin() == pytest.approx(0.0025)  # the extension's -80% does not count
    assert fraction_check("f", 3, 4).margin == pytest.approx(-0.25) and not fraction_check("f", 3, 4).holds
    assert fraction_check("f", 4, 4).holds


def _toy(ranges, judge, params):
    notes = {k: "assumed: toy" for k in params}
    return Experiment(id="fig0.1", caption="Fig. 0.1 toy", section="0", claim="x is small", params=params,
                      notes=notes, ranges=ranges, compute=lambda p, runs: {}, judge=judge, plot=lambda o, p: None,
                      location="nowhere")


def test_sensitivity_boundary_flip_and_fragile():
    exp = _toy({"x": ([1.0, 2.0, 3.0], "toy range")},
               lambda p, runs, data: [compare("x < 2.5", p["x"], "<", 2.5, phrase="x is small")], {"x": 1.0})
    o = exp.run()
    assert o.verdict.status == HOLDS and o.verdict.smallest_margin() == pytest.approx(0.6)
    o.sensitivity = exp.sensitivity(RunPool(), o)
    final = o.final()
    assert final["status"] == DEPENDS and final["fragile"] and final["flips"] == ["x"]
    assert final["boundary"]["x"] == "holds for x <= 2, does not hold for x >= 3"
    assert o.sensitivity["assumptions"]["x"]["status"] == [HOLDS, HOLDS, FAILS]


def test_sensitivity_full_grid_for_few_assumptions_and_status_over_ranges():
    calls = []

    def judge(p, runs, data):
        calls.append((p["a"], p["b"]))
        return [compare("a + b < 100", p["a"] + p["b"], "<", 100.0, phrase="x is small")]

    exp = _toy({"a": ([0, 1, 2], "r"), "b": ([0, 10], "r")}, judge, {"a": 0, "b": 0})
    o = exp.run()
    o.sensitivity = exp.sensitivity(RunPool(), o)
    assert sorted(set(calls)) == [(a, b) for a in (0, 1, 2) for b in (0, 10)]  # one-at-a-time + the grid
    assert o.final()["status"] == HOLDS and not o.final()["fragile"]
    exp_fail = _toy({"a": ([0, 1], "r")}, lambda p, r, d: [compare("a > 5", p["a"], ">", 5, phrase="x")], {"a": 0})
    o = exp_fail.run()
    o.sensitivity = exp_fail.sensitivity(RunPool(), o)
    assert o.final()["status"] == FAILS


def test_boundary_text_for_readings():
    assert boundary_text("r", ["a", "b"], [HOLDS, FAILS]) == "holds for r in {a}, does not hold for r in {b}"


def test_assumption_without_range_is_refused():
    with pytest.raises(ValueError, match="without a range"):
        _toy({}, lambda p, r, d: [], {"x": 1.0})


# ------------------------------------------------------------------ shared, batched runs
def test_run_pool_batches_and_truncates_like_single_runs():
    from dualopt.simulate import run_config

    base = {"plant": "eq3.37", "estimator": "projection", "controller": "dual-projection", "alpha": 0.1, "lam": 1.0,
            "theta0": [0.1] * 4, "reference": "square-wave", "noise_std": 0.0}
    cfgs = [dict(base, y_init=[0.0, y1], u_init=[u1], steps=n) for y1, u1, n in ((0.0, 0.0, 80), (1.0, -1.0, 50))]
    pool = RunPool()
    got = pool.run_all(cfgs)
    assert pool.simulated == 1  # one batch for both
    for cfg, res in zip(cfgs, got):
        ref = run_config(dict(cfg)).run(0)
        assert res.series["y"].shape == ref.series["y"].shape
        np.testing.assert_allclose(res.series["y"], ref.series["y"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(res.series["theta_hat"], ref.series["theta_hat"], rtol=0, atol=1e-12)
    pool.run_all(cfgs)
    assert pool.simulated == 1 and pool.requested == 4  # the second request is served from the pool


def test_share_groups_put_figures_of_the_same_runs_together():
    from dualopt.reproduce import share_groups

    groups = share_groups(["fig6.5", "fig6.6", "fig5.1", "fig5.2", "fig4.1"])
    as_sets = [set(g) for g in groups]
    assert {"fig6.5", "fig6.6"} in as_sets and {"fig5.1", "fig5.2"} in as_sets and {"fig4.1"} in as_sets


def test_u_first_imposes_the_stated_first_input():
    from dualopt.simulate import run_config

    cfg = {"plant": "eq7.30", "controller": "one-step-ahead", "estimator": "error-free", "theta0": [1.0, 0.2],
           "y_init": [0.5], "u_first": [0.5], "steps": 6}
    r = run_config(dict(cfg)).run(0)
    assert r.series["u"][0] == 0.5 and r.series["y"][0] == pytest.approx(0.7 * 0.5 + 0.5 * 0.5)
    assert run_config(dict(cfg, u_first=None)).run(0).series["u"][0] != 0.5
    rc = run_config(dict(cfg, engine="compiled")).run(0)  # the compiled engine runs the error-free estimator too
    assert rc.series["u"][0] == 0.5 and np.allclose(rc.series["y"], r.series["y"], rtol=1e-12, atol=1e-12)


# ------------------------------------------------------------------ reproduce --all (defaults)
def test_reproduce_all_writes_json_figure_report(reproduced):
    out, stdout = reproduced
    assert "figure" in stdout and "verdict" in stdout and "|---" not in stdout  # a short terminal summary
    # the summary comes from the verdicts in memory; it says what the written files say
    assert summary_table(load_docs(out)) in stdout
    report = (out / "REPORT.md").read_text()
    assert "| figure | status | at the defaults | smallest margin | fragile | flipped by |" in report
    for i in REQUIRED:
        doc = _load(out, i)
        assert (out / doc["figure"]).exists()
        v = doc["verdict"]
        assert v["status"] in (HOLDS, FAILS, UNCHECKABLE)  # no sweep: the status at the defaults
        folded = Verdict.from_checks([Check(c["name"], c["holds"], extension=c["extension"]) for c in v["checks"]])
        assert folded.status == v["status"]
        assert {"name", "default", "range", "stated", "note"} <= set(doc["assumptions"][0])
        assert f"### {i}:" in report and doc["claim"][:40] in report


def test_report_sentences_give_numbers_and_failures(reproduced):
    out, _ = reproduced
    report = (out / "REPORT.md").read_text()
    assert "left=" not in report and ", op=" not in report  # no machine form (left=1.7, op=<, right=2)
    for i in REQUIRED:
        doc = _load(out, i)
        for c in doc["verdict"]["checks"]:
            if c["holds"] is False and not c["extension"]:
                assert f"\u201c{c['phrase']}\u201d, by" in report or f"\u201c{c['phrase']}\u201d" in report


def test_fig37_readings_by_construction(reproduced):
    """Reading 'alpha u^2 in V_1': V_c(u_c) = 0 < V_1(u_c), so case a never occurs; reading (3.7): V_c grows
    and V_1 = lambda/(M + u^2) decays, so 'unconditional V_c < V_1' never occurs."""
    from dualopt.experiments.ch3 import UC_37

    out, _ = reproduced
    assert _load(out, "fig3.7")["data"]["n_case_a"] == 0
    o = EXPERIMENTS["fig3.7"].run(v1_reading=UC_37, u_points=1001)
    assert o.data["n_unconditional_vc_below"] == 0 and o.data["n_case_a"] > 0


def test_fig72_imposes_h0_and_borrowed_claims_are_extensions(reproduced):
    out, _ = reproduced
    doc = _load(out, "fig7.2a")
    run = next(iter(doc["runs"].values()))
    assert run["series"]["u"][0] == 0.5 and run["series"]["y"][0] == pytest.approx(0.6)  # h(0) = [0.5, 0.5]
    for i in ("fig3.9", "fig3.12"):  # the section 3.2 tracking claim is no longer theirs
        checks = _load(out, i)["verdict"]["checks"]
        assert all(c["extension"] for c in checks if "borrowed" in c["name"])
    assert _load(out, "fig7.2b")["verdict"]["status"] == UNCHECKABLE  # the quote claims nothing on inputs


def test_zoom_panel_when_one_curve_hides_the_others():
    from dualopt.experiments.base import _zoom_limits

    o = EXPERIMENTS["fig5.1"].run(steps=120)
    lim = _zoom_limits(o, "y")
    peak = max(float(np.max(np.abs(r.series["y"]))) for r in o.runs.values())
    assert lim is not None and lim[1] < peak / 10


def test_zoomed_panel_asked_for_where_no_zoom_applies_is_the_full_panel(monkeypatch, tmp_path):
    from dualopt.experiments import figstyle
    from dualopt.experiments.base import Outcome, Verdict, plot_closed_loop
    from dualopt.result import SimulationResult

    k = np.arange(1, 41)
    ref = np.where((k // 10) % 2 == 0, 1.0, -1.0)

    def res(scale):
        return SimulationResult(config={}, series={"k": k, "y": scale * ref, "y_ref": ref, "u": scale * ref})

    drawn = []
    monkeypatch.setattr(figstyle, "finish", lambda fig, path, title=None: drawn.append(
        [ax.get_ylabel() for ax in fig.axes]))
    exp = EXPERIMENTS["fig3.8"]
    alike = Outcome(exp, {}, {"a": res(1.0), "b": res(1.5)}, {"a": {}, "b": {}}, {}, Verdict(HOLDS, ""), 0.0)
    plot_closed_loop(alike, tmp_path / "a.png", panels=("output-zoom", "input"))  # raised TypeError
    plot_closed_loop(alike, tmp_path / "b.png", panels=("output", "output-zoom"))
    hidden = Outcome(exp, {}, {"a": res(1.0), "b": res(1000.0)}, {"a": {}, "b": {}}, {}, Verdict(HOLDS, ""), 0.0)
    plot_closed_loop(hidden, tmp_path / "c.png", panels=("output-zoom",))
    plot_closed_loop(hidden, tmp_path / "d.png", panels=("output",))
    assert drawn == [["output y(k)", "input u(k-1)"], ["output y(k)"], ["output y(k), zoomed"],
                     ["output y(k)", "output y(k), zoomed"]]


def test_zoom_when_a_first_transient_hides_the_tracking_and_busy_curves_below(monkeypatch, tmp_path):
    from dualopt.experiments import figstyle
    from dualopt.experiments.base import Outcome, Verdict, _same_values, _zoom_limits, plot_closed_loop
    from dualopt.result import SimulationResult

    k = np.arange(1, 101)
    ref = np.where((k // 10) % 2 == 0, 1.0, -1.0)
    burst = np.where(k < 10, 60.0, 0.0) * np.sin(k)

    def out(y):
        return Outcome(EXPERIMENTS["fig3.8"], {}, {"a": SimulationResult(
            config={}, series={"k": k, "y": y, "y_ref": ref, "u": ref})}, {"a": {}}, {}, Verdict(HOLDS, ""), 0.0)

    assert _zoom_limits(out(ref + burst), "y") == pytest.approx((-2.4, 2.4))  # tracking at twice y*'s amplitude
    assert _zoom_limits(out(ref + burst / 10), "y") is None  # a peak of 6: under 10 x 2|y*|
    assert _zoom_limits(out(ref + burst), "u") is None  # one run's input: nothing to compare
    zs = []
    monkeypatch.setattr(figstyle, "finish", lambda fig, path, title=None: zs.append(
        {ln.get_label(): ln.get_zorder() for ln in fig.axes[0].get_lines()}))
    two = out(ref + 0.3 * (-1.0) ** k)  # "a", drawn first, chatters
    two.runs["b"] = SimulationResult(config={}, series={"k": k, "y": 1.1 * ref, "y_ref": ref, "u": ref})
    plot_closed_loop(two, tmp_path / "z.png", panels=("output",))
    assert zs[0]["b"] > zs[0]["a"] > zs[0]["y*(k)"]  # the smooth curve over the chattering one
    assert _same_values([2.0, -0.99, 1.0, 1.0], ["a1", "a2", "b1", "b2"]) == [
        (2.0, ["a1"]), (-0.99, ["a2"]), (1.0, ["b1", "b2"])]


def test_fig65_a_dual_law_that_never_settles_does_not_take_longer_to_settle():
    """Under the printed (6.37) the large-K dual law diverges: 'takes a longer time to settle down' fails
    (it held under the old rule, which read 'never settles' as 'settles later')."""
    from dualopt.experiments.base import NEVER_SETTLES_RULE

    o = EXPERIMENTS["fig6.5"].run(alpha_reading="growing, as printed", explore=False)
    c = next(c for c in o.verdict.checks if c.phrase == "and also takes a longer time to settle down")
    assert c.measured["never_settles"] == ["described"] and c.measured["left"] == np.inf
    assert c.holds is False and c.margin == -1.0 and "never settles by k = 230" in c.detail
    assert o.verdict.status == FAILS
    assert "never settles" in NEVER_SETTLES_RULE


# ------------------------------------------------------------------ reproduce: subsets, sweep, formats
def test_reproduce_subset_merges_report_and_sweeps(tmp_path):
    rc, stdout = _cli(["reproduce", "fig4.1", "--out", str(tmp_path), "--jobs", "1"])
    assert rc == 0 and "fig4.1" in stdout
    doc = _load(tmp_path, "fig4.1")
    sens = doc["verdict"]["sensitivity"]
    assert sens["n_points"] > 1 and set(sens["assumptions"]) == set(EXPERIMENTS["fig4.1"].assumed())
    assert doc["verdict"]["status"] in (HOLDS, DEPENDS, FAILS)
    rc, _ = _cli(["reproduce", "fig6.1", "--out", str(tmp_path), "--no-sensitivity", "--format", "svg",
                  "--dpi", "50"])
    assert rc == 0 and (tmp_path / "fig6.1.svg").exists()
    report = (tmp_path / "REPORT.md").read_text()
    assert "### fig4.1:" in report and "### fig6.1:" in report  # merged, not overwritten
    assert "](fig6.1.svg)" in report


def test_reproduce_cli_errors(tmp_path, capsys):
    assert main(["reproduce", "fig9.9", "--out", str(tmp_path)]) == 2
    assert "fig9.9" in capsys.readouterr().err
    assert main(["reproduce", "--out", str(tmp_path)]) == 2
    assert main(["reproduce", "fig4.1", "--out", str(tmp_path), "--dpi", "5"]) == 2


@pytest.mark.parametrize(("fmt", "dpi", "field"), [("jpg", 100, "format"), ("png", 19, "dpi"), ("png", 1201, "dpi"),
                                                   ("png", 100.0, "dpi"), ("png", True, "dpi")])
def test_figure_output_refusals_name_the_field(tmp_path, fmt, dpi, field):
    """One check serves write_outcome and reproduce: the edges of DPI_RANGE and a bool dpi are refused."""
    from dualopt.errors import ConfigError
    from dualopt.experiments import figstyle

    with pytest.raises(ConfigError) as err:
        figstyle.check_output(fmt, dpi)
    assert err.value.field == field
    with pytest.raises(ConfigError) as err:
        figstyle.check_output(fmt, dpi, ("--format", "--dpi"))
    assert err.value.field == "--" + field
    figstyle.check_output("svg", 20)
    figstyle.check_output("pdf", 1200)


def test_unknown_parameter_override_is_a_config_error():
    from dualopt.errors import ConfigError

    with pytest.raises(ConfigError, match="fig3.8.nope"):
        EXPERIMENTS["fig3.8"].run(nope=1)


def test_missing_controller_gives_not_checkable_at_run_time(tmp_path):
    from dataclasses import replace

    from dualopt.experiments.base import write_outcome

    e = replace(EXPERIMENTS["fig3.8"], id="fig-missing", requires={"controllers": ["no-such-law"]})
    o = e.run()
    assert o.verdict.status == UNCHECKABLE and o.verdict.reason == "controller no-such-law not available"
    j, p = write_outcome(o, tmp_path)
    assert j.exists() and p.exists()


def test_fig5_weight_schedule_is_an_assumption_applied_to_the_designed_dual_only():
    """5.5 leaves open whether alpha, lambda of (5.11) vary with time: both readings are swept, (4.6) changes the
    designed dual's run and nothing else."""
    from dualopt.experiments.ch5 import DUAL, GOODWIN, PADILLA

    for fig in ("fig5.1", "fig5.2"):
        exp = EXPERIMENTS[fig]
        assert exp.notes["dual_schedule"].startswith("assumed:") and exp.range_of("dual_schedule") == ["constant",
                                                                                                        "4.6"]
        assert {"dual_schedule": "4.6"} in exp.sweep_points()
    exp = EXPERIMENTS["fig5.1"]
    const, varying = exp.build(exp.resolve({})), exp.build(exp.resolve({"dual_schedule": "4.6"}))
    assert varying[DUAL]["controller_options"] == {"schedule": "4.6"} and "controller_options" not in const[DUAL]
    assert varying[GOODWIN] == const[GOODWIN] and varying[PADILLA] == const[PADILLA]
    pool = RunPool()
    y_const = exp.run(pool, steps=60).runs[DUAL].series["y"]
    y_varying = exp.run(pool, steps=60, dual_schedule="4.6").runs[DUAL].series["y"]
    assert not np.allclose(y_const, y_varying)  # alpha = 0.1 |e|, lambda = |e| is not alpha = 0.1, lambda = 1


def test_true_value_labels_sit_above_their_lines_inside_the_frame(monkeypatch, tmp_path):
    """The label of the topmost true value has room under the frame (Fig. 6.6's 'a1 = b2' touched it)."""
    from dualopt.experiments import figstyle
    from dualopt.experiments.base import Outcome, Verdict, plot_closed_loop
    from dualopt.result import SimulationResult

    k = np.arange(1, 51)
    truth = np.tile([2.0, -1.0, 1.0, 2.0], (k.size, 1))
    est = truth * (1 - np.exp(-k / 5.0))[:, None]
    res = SimulationResult(config={}, series={"k": k, "y": 0 * k, "y_ref": 0 * k, "u": 0 * k, "theta_hat": est,
                                              "theta_true": truth})
    seen = []

    def finish(fig, path, title=None):
        ax = fig.axes[0]
        seen.append((ax.get_ylim(), [(t.get_text(), t.xy[1]) for t in ax.texts]))

    monkeypatch.setattr(figstyle, "finish", finish)
    o = Outcome(EXPERIMENTS["fig3.10"], {}, {"a": res}, {"a": {}}, {}, Verdict(HOLDS, ""), 0.0)
    plot_closed_loop(o, tmp_path / "p.png", panels=("params",))
    (lo, hi), texts = seen[0]
    assert sorted(texts) == [("a1 = b2", 2.0), ("a2", -1.0), ("b1", 1.0)]
    assert hi >= 2.0 + 0.1 * (hi - lo) * 0.9  # headroom for the label above the top line


@pytest.mark.parametrize("reading, fraction", [("convergence to 10%", 0.1), ("convergence to 5%", 0.05),
                                               ("convergence to 20%", 0.2)])
def test_fig52_convergence_speed_reading_compares_first_settling_k(reading, fraction):
    """'improved performance' read as convergence speed: the designed dual's first k below the fraction, against
    each rival's, under the one settle rule."""
    from dualopt.experiments.base import first_k_below, param_error
    from dualopt.experiments.ch5 import DUAL, GOODWIN, PADILLA

    exp = EXPERIMENTS["fig5.2"]
    assert reading in exp.range_of("estimate_reading")
    o = exp.run(RunPool(), steps=60, estimate_reading=reading)
    e0 = float(np.linalg.norm(np.asarray(exp.params["theta0"]) - o.runs[DUAL].series["theta_true"][0]))

    def k_conv(label):
        r = o.runs[label]
        k = first_k_below(param_error(r), r.series["k"], fraction * e0)
        return np.inf if np.isnan(k) else k

    checks = [c for c in o.verdict.checks if not c.extension]
    assert len(checks) == 2 and all("never_settles" in c.measured and c.measured["op"] == "<" for c in checks)
    assert [c.measured["left"] for c in checks] == [k_conv(DUAL)] * 2
    assert [c.measured["right"] for c in checks] == [k_conv(GOODWIN), k_conv(PADILLA)]
    # settling times closer than the figure resolves (resolution x the k axis) are one time: a tie, which fails
    coarse = exp.run(RunPool(), steps=60, estimate_reading=reading, resolution=0.05)  # 3 steps
    assert abs(k_conv(DUAL) - k_conv(GOODWIN)) < 3.0  # k = 5 and 7: the case the rule is for
    for c, other in zip([c for c in coarse.verdict.checks if not c.extension], (GOODWIN, PADILLA)):
        tie = abs(k_conv(DUAL) - k_conv(other)) < 3.0
        assert ("plot_k_apart" in c.measured) is tie and (c.holds is False if tie else True)
        assert c.measured.get("settle_right", c.measured["right"]) == k_conv(other)


def test_early_parameter_panel_when_every_run_settles_in_the_first_tenth(monkeypatch, tmp_path):
    """Fig. 5.2: all three laws' estimates settle within 20 of 400 steps; a last panel shows those first steps."""
    from dualopt.experiments import figstyle
    from dualopt.experiments.base import Outcome, Verdict, _early_limit, plot_closed_loop
    from dualopt.result import SimulationResult

    k = np.arange(1, 101)
    truth = np.tile([1.0, 2.0], (k.size, 1))

    def res(k_settle):
        est = truth * np.where(k < k_settle, 0.0, 1.0)[:, None]
        return SimulationResult(config={}, series={"k": k, "y": 0 * k, "y_ref": 0 * k, "u": 0 * k,
                                                   "theta_hat": est, "theta_true": truth})

    def out(*ks):
        runs = {f"r{i}": res(s) for i, s in enumerate(ks)}
        return Outcome(EXPERIMENTS["fig3.10"], {}, runs, {lab: {} for lab in runs}, {}, Verdict(HOLDS, ""), 0.0)

    assert _early_limit(out(3, 8)) == 16.0  # twice the latest settling k
    assert _early_limit(out(2, 3)) == 10.0  # at least 10 steps
    assert _early_limit(out(3, 11)) is None  # one run settles after the first tenth
    assert _early_limit(out(3)) is None  # nothing to compare
    assert _early_limit(out(3, 50), params_of=["r0"]) is None
    drawn = []
    monkeypatch.setattr(figstyle, "finish", lambda fig, path, title=None: drawn.append(
        [(ax.get_ylabel(), ax.get_xlim()[1]) for ax in fig.axes]))
    plot_closed_loop(out(3, 8), tmp_path / "p.png", panels=("params", "error"))
    assert [lab for lab, _ in drawn[0]] == ["parameter estimates", "|theta_hat(k) - theta(k)|",
                                            "parameter estimates, first steps"]
    assert drawn[0][2][1] == 16.0 and drawn[0][0][1] == drawn[0][1][1] > 90  # the others share the whole k axis


def test_a_png_is_laid_out_and_drawn_once(monkeypatch, tmp_path):
    """figstyle.finish runs the constrained layout itself, then savefig draws once (it drew twice with the engine set)."""
    import matplotlib
    from matplotlib.figure import Figure

    from dualopt.experiments import figstyle
    from dualopt.experiments.base import pyplot

    plt = pyplot()
    draws = []
    real_draw = Figure.draw
    monkeypatch.setattr(Figure, "draw", lambda self, renderer: (draws.append(1), real_draw(self, renderer))[1])
    positions = {}
    for fmt in ("png", "svg"):
        fig, ax = plt.subplots(figsize=(6, 3))
        ax.plot([0, 1], [0, 1e6], label="a long legend label that needs room on the right")
        ax.set_ylabel("output")
        figstyle.legend_outside(ax)
        draws.clear()
        with matplotlib.rc_context({"savefig.dpi": 50}):
            figstyle.finish(fig, tmp_path / f"f.{fmt}", "a title")
        positions[fmt] = (len(draws), ax.get_position().bounds)
    (n_png, box_png), (n_svg, box_svg) = positions["png"], positions["svg"]
    assert n_png == 1 and n_svg == 2  # svg keeps savefig's own layout pass
    assert box_png[0] + box_png[2] < 0.6  # the layout ran: the outside legend has its room on the right
    assert box_png == pytest.approx(box_svg, abs=0.02)  # the same layout as savefig's own
