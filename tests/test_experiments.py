"""The experiment registry, `dualopt reproduce`, REPORT.md and the thesis's claims.

`dualopt reproduce --all` runs once (module fixture, into a temporary
folder); every other test reads what it wrote. Where a thesis claim holds
under the stated settings the test asserts the ordering; where it does not,
the test pins the measured value and the report's explanation.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from dualopt.cli import main
from dualopt.experiments import ordered_ids
from dualopt.experiments.base import HOLDS, FAILS, UNCHECKABLE, Check, Verdict, compare
from dualopt.registry import EXPERIMENTS, load_all

load_all()

REQUIRED = ["fig3.3", "fig3.4", "fig3.5", "fig3.7", "fig3.8", "fig3.9", "fig3.10", "fig3.11", "fig3.12", "fig3.13",
            "fig4.1", "fig4.2", "fig5.1", "fig5.2", "fig6.1", "fig6.2", "fig6.3", "fig6.4", "fig6.5", "fig6.6",
            "fig7.2a", "fig7.2b", "fig7.3", "fig7.4", "fig7.5"]


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("results")
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["reproduce", "--all", "--out", str(out), "--no-progress"])
    assert rc == 0
    return out, buf.getvalue()


def _load(out, exp_id):
    return json.loads((out / f"{exp_id}.json").read_text())


def _check(doc, prefix):
    hits = [c for c in doc["verdict"]["checks"] if c["name"].startswith(prefix)]
    assert hits, f"no check starting with {prefix!r} in {doc['id']}"
    return hits[0]


# ------------------------------------------------------------------ registry
def test_every_figure_is_registered_in_thesis_order():
    ids = ordered_ids()
    for i in REQUIRED:
        assert i in ids
    assert ids.index("fig3.9") < ids.index("fig3.10") < ids.index("fig4.1") < ids.index("fig7.2a") < ids.index("fig7.2b")


@pytest.mark.parametrize("exp_id", REQUIRED)
def test_experiment_metadata(exp_id):
    e = EXPERIMENTS[exp_id]
    assert e.caption.startswith("Fig.") and e.claim and e.section
    assert e.doc.startswith(f"Reproduces Fig. {exp_id[3:].rstrip('ab')}")
    for k in e.params:
        assert e.notes[k].startswith(("stated", "assumed")), (exp_id, k)


def test_named_assumptions_of_the_issue():
    assert "y_init" in EXPERIMENTS["fig3.5"].params and "stop_rule" in EXPERIMENTS["fig3.5"].params
    assert EXPERIMENTS["fig6.5"].params["gain_change_k"] == 230 and "gain_factor" in EXPERIMENTS["fig6.5"].params
    assert EXPERIMENTS["fig6.5"].params["K_values"]
    assert EXPERIMENTS["fig6.3"].params["reference"] == "pulse"
    assert EXPERIMENTS["fig7.2a"].params["reference"] == "square-wave"
    assert EXPERIMENTS["fig7.2a"].notes["reference"].startswith("assumed")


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


def test_verdict_folding():
    assert Verdict.from_checks([Check("a", True), Check("b", True)]).status == HOLDS
    assert Verdict.from_checks([Check("a", True), Check("b", False)]).status == FAILS
    assert Verdict.from_checks([Check("a", True), Check("b", None)]).status == UNCHECKABLE
    assert Verdict.from_checks([]).status == UNCHECKABLE
    assert compare("x", 1.0, "<", 2.0).holds and not compare("x", 2.0, "<", 1.0).holds
    assert compare("x", float("nan"), "<", 1.0).holds is None


def test_smaller_horizon_override_runs():
    o = EXPERIMENTS["fig3.8"].run(steps=60)
    assert all(r.series["y"].size == 60 for r in o.runs.values())


# ------------------------------------------------------------------ reproduce --all
def test_reproduce_all_writes_json_png_report(reproduced):
    out, stdout = reproduced
    assert "| id | claim (section) | measured | verdict | assumptions |" in stdout
    report = (out / "REPORT.md").read_text()
    assert "| id | claim (section) | measured | verdict | assumptions |" in report
    assert str(out) not in report  # relative paths only
    for exp_id in ordered_ids():
        doc = _load(out, exp_id)
        png = out / f"{exp_id}.png"
        assert png.stat().st_size > 1000 and png.read_bytes()[:4] == b"\x89PNG"
        assert doc["verdict"]["status"] in (HOLDS, FAILS, UNCHECKABLE)
        assert f"[{exp_id}]({exp_id}.png)" in report
        if doc["verdict"]["status"] != UNCHECKABLE:
            assert doc["verdict"]["checks"]
            # verdict is the fold of the checks (computed from the data)
            folded = Verdict.from_checks([Check(c["name"], c["holds"]) for c in doc["verdict"]["checks"]])
            assert folded.status == doc["verdict"]["status"]
        for label, run in doc["runs"].items():
            assert run["series"]["y"] and run["config"]["controller"]


def test_reproduce_all_nothing_left_uncheckable(reproduced):
    out, _ = reproduced
    statuses = {i: _load(out, i)["verdict"]["status"] for i in REQUIRED}
    assert UNCHECKABLE not in statuses.values(), statuses


def test_verdict_changes_with_the_data(reproduced, tmp_path):
    """A verdict is recomputed from the runs: change a setting and the measured numbers change."""
    out, _ = reproduced
    base = _check(_load(out, "fig3.10"), "dual final")["measured"]["left"]
    o = EXPERIMENTS["fig3.10"].run(steps=100)
    assert o.verdict.checks[0].measured["left"] != pytest.approx(base)


def test_reproduce_cli_errors(tmp_path, capsys):
    assert main(["reproduce", "fig9.9", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "fig9.9" in err
    assert main(["reproduce", "--out", str(tmp_path)]) == 2


def test_reproduce_some_ids(tmp_path, capsys):
    assert main(["reproduce", "fig4.1", "fig6.1", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "fig4.1.json").exists() and (tmp_path / "REPORT.md").exists()
    assert "fig6.1" in capsys.readouterr().out


# ------------------------------------------------------------------ claims: chapter 3
def test_fig33_fig34_online_tests_switch_and_regulate(reproduced):
    out, _ = reproduced
    for i in ("fig3.3", "fig3.4"):
        doc = _load(out, i)
        assert doc["verdict"]["status"] == HOLDS
        assert _check(doc, "identification first")["measured"]["first_k_lambda_1"] > 1


def test_fig35_accumulated_index_not_reproducible(reproduced):
    """The thesis's 471.5 < 758.1 does not hold at the assumed state; the search finds nothing within 10%."""
    out, _ = reproduced
    doc = _load(out, "fig3.5")
    assert doc["verdict"]["status"] == FAILS
    idx = _check(doc, "accumulated index")["measured"]
    assert idx["dual"] == pytest.approx(1205.04, rel=1e-3) and idx["str"] == pytest.approx(13.239, rel=1e-3)
    assert _check(doc, "larger transient")["holds"] is True
    search = doc["data"]["search"]
    assert search["n_configs"] == 240
    assert search["closest"]["distance"] > 0.1
    assert search["closest"]["distance"] == min(r["distance"] for r in search["rows"])
    assert "not reproducible from the text" in (out / "REPORT.md").read_text()


def test_fig37_minmax_claims(reproduced):
    out, _ = reproduced
    doc = _load(out, "fig3.7")
    assert _check(doc, "'using the minmax principle")["holds"] is True
    m = _check(doc, "'the case of unconditional")["measured"]
    assert m["unconditional_below"] > 0  # alpha > b1^2: V_c < V_1 everywhere
    for b1, _, alpha, _, _ in m["examples_b1_eps_alpha_lam_M"]:
        assert alpha > b1**2
    assert _check(doc, "case a")["measured"]["case_a_samples"] == 0


def test_fig38_to_fig313_claims(reproduced):
    out, _ = reproduced
    assert _load(out, "fig3.8")["verdict"]["status"] == HOLDS
    # alpha = 0.01 and the modified law (3.35): the STR tracks better after the transient
    for i in ("fig3.9", "fig3.12"):
        c = _check(_load(out, i), "dual tracking SSE")
        assert c["holds"] is False and c["measured"]["left"] > c["measured"]["right"]
    assert _load(out, "fig3.10")["verdict"]["status"] == HOLDS
    assert _load(out, "fig3.11")["verdict"]["status"] == HOLDS
    doc = _load(out, "fig3.13")
    assert doc["verdict"]["status"] == HOLDS
    assert _check(doc, "LS final")["measured"]["left"] < 0.02


# ------------------------------------------------------------------ chapters 4-7
def test_root_loci_lemma1(reproduced):
    out, _ = reproduced
    for i in ("fig4.1", "fig4.2", "fig6.1", "fig6.2"):
        doc = _load(out, i)
        assert doc["verdict"]["status"] == HOLDS, i
        d = doc["data"]
        assert np.all(np.asarray(d["n_in_bracket"]) == 1)
    assert _load(out, "fig4.1")["data"]["u_l"] == 0.0
    assert _load(out, "fig4.2")["data"]["u_l"] == pytest.approx(np.sqrt(10.0 - 2.0))


def test_fig51_fig52_comparison(reproduced):
    out, _ = reproduced
    assert _load(out, "fig5.1")["verdict"]["status"] == HOLDS
    doc = _load(out, "fig5.2")
    assert _check(doc, "mean |theta_hat - theta|: designed dual < Goodwin")["holds"] is True
    # final estimates: Goodwin's and Padilla's end closer to theta than the designed dual's
    c = _check(doc, "final |theta_hat - theta|: designed dual < Padilla")
    assert c["holds"] is False and c["measured"]["left"] == pytest.approx(1.93e-3, rel=0.05)


def test_chapter6_claims(reproduced):
    out, _ = reproduced
    assert _load(out, "fig6.4")["verdict"]["status"] == HOLDS
    assert _load(out, "fig6.6")["verdict"]["status"] == HOLDS
    c = _check(_load(out, "fig6.5"), "very large K")
    assert c["holds"] is False  # K = 100: the transient is not larger than the conventional one


def test_chapter7_claims(reproduced):
    out, _ = reproduced
    for i in ("fig7.2b", "fig7.3", "fig7.4", "fig7.5"):
        assert _load(out, i)["verdict"]["status"] == HOLDS, i
    doc = _load(out, "fig7.2a")
    assert _check(doc, "'error-free': almost perfect")["holds"] is True
    assert _check(doc, "'error-free': again after the change")["holds"] is True
    assert _check(doc, "tracking SSE")["holds"] is False  # projection also tracks (7.30) closely


def test_report_lists_assumptions(reproduced):
    out, _ = reproduced
    report = (out / "REPORT.md").read_text()
    assert re.search(r"`gain_factor` \| 2\.0 \| assumed", report)
    assert "`y_init`" in report and "`stop_rule`" in report
