"""The ext-optimal-integrator study (issue 19 item 4) on a reduced setting: its JSON and figure."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dualopt.experiments.base import write_outcome
from dualopt.registry import EXPERIMENTS, load_all

SMALL = {"beta0s": [0.5], "horizons": [10], "runs": 1000, "trace_runs": 200, "tune_alpha": [0.01, 0.1], "tune_lam": [1.0],
         "tune_padilla_lam": [0.8, 1.0], "tune_runs": 200, "horizon_variants": [[1, "dual"]], "horizon_runs": 20}


@pytest.fixture(scope="module")
def outcome():
    load_all()
    return EXPERIMENTS["ext-optimal-integrator"].run(**SMALL)


def test_study_writes_the_dp_value_and_one_row_per_law(outcome, tmp_path):
    jpath, ppath = write_outcome(outcome, tmp_path)
    doc = json.loads(jpath.read_text())
    assert ppath.stat().st_size > 10_000
    opt = doc["data"]["optimal"]
    assert [(o["beta0"], o["T"]) for o in opt] == [(0.5, 10)]
    assert {"dp_value", "mc_value", "mc_se"} <= set(opt[0])
    assert abs(opt[0]["mc_value"] - opt[0]["dp_value"]) < 3 * opt[0]["mc_se"]
    rows = doc["data"]["rows"]
    labels = {r["controller"] for r in rows}
    assert {"optimal-dual", "one-step-ahead (CE)", "cautious", "dual-projection a=0.1 l=1", "dual-ls a=0.1 l=1",
            "goodwin a=0.1 l=1", "wittenmark a=0.1 l=1", "padilla a=0 l=0.8", "dual-projection best", "dual-ls best",
            "goodwin best", "wittenmark best", "padilla best", "dual-horizon N=1"} == labels
    assert len(rows) == len(labels)  # one row per (controller, beta0, T)
    for r in rows:  # a best setting is a row of its own even when it is the thesis's setting
        if r["controller"].endswith(" best"):
            assert r["name"] == r["controller"].removesuffix(" best")
    for r in rows:
        assert {"excess_loss_pct", "se", "stall_rate"} <= set(r)
        assert r["excess_loss_pct"] == pytest.approx(100 * (r["mc_value"] / opt[0]["dp_value"] - 1))
    cautious = next(r for r in rows if r["controller"] == "cautious")
    assert cautious["excess_loss_pct"] > 3 * cautious["se"]  # turn-off at beta0 = 0.5, measurably suboptimal
    names = [c["name"] for c in doc["verdict"]["checks"]]
    assert names == ["optimal-dual Monte Carlo within 3 SE of the DP value at every (beta0, T)",
                     "no law's Monte Carlo loss below the DP value by more than 3 SE"]


def test_the_study_runs_through_the_sweep_machinery(outcome):
    """Every (law, T) is a sweep variant with one row per seed; optimal-dual has every evaluation seed."""
    sweeps = outcome.data["sweeps"]
    from dualopt.experiments.ext_optimal import BASE_LAWS

    assert sweeps["laws"] % SMALL["runs"] == 0 and sweeps["laws"] >= SMALL["runs"] * len(BASE_LAWS)
    assert sweeps["horizon"] == SMALL["horizon_runs"]
    assert sweeps["pilot"] == SMALL["tune_runs"] * (4 * len(SMALL["tune_alpha"]) + len(SMALL["tune_padilla_lam"]))
    assert sweeps["optimal"] == SMALL["runs"]
    rows = outcome.data["rows"]
    assert all(r["runs"] == SMALL["runs"] for r in rows if not r["controller"].startswith("dual-horizon"))
    hor = next(r for r in rows if r["controller"] == "dual-horizon N=1")
    assert hor["paired_runs"] == SMALL["horizon_runs"]  # the first seeds of the evaluation: paired


def test_best_tuning_is_chosen_on_the_pilot_runs(outcome):
    tuning = outcome.data["tuning"]
    assert {t["controller"] for t in tuning} == {"dual-projection", "dual-ls", "wittenmark", "goodwin", "padilla"}
    assert all(t["alpha"] in SMALL["tune_alpha"] and t["lam"] == 1.0 for t in tuning if t["controller"] != "padilla")
    assert all(t["alpha"] == 0.0 and t["lam"] in SMALL["tune_padilla_lam"] for t in tuning
               if t["controller"] == "padilla")
    pilot = [t["pilot_loss"] for t in tuning]
    assert all(np.isfinite(pilot))
    # SMALL's alphas 0.01, 0.1 are both open ends of the grid (alpha >= 0 goes on either side), lambda = 1 is
    # (3.1)'s bound; Padilla's 0.8 is its grid's open low end, 1.0 the bound
    for t in tuning:
        expect = (["lam"] if t["lam"] == 0.8 else []) if t["controller"] == "padilla" else ["alpha"]
        assert t["grid_edge"] == expect, t
    for r in outcome.data["rows"]:  # a best row says so too, and the table marks it
        if r["controller"].endswith(" best"):
            t = next(t for t in tuning if t["controller"] == r["name"] and t["beta0"] == r["beta0"] and t["T"] == r["T"])
            assert r["grid_edge"] == t["grid_edge"]
        else:
            assert "grid_edge" not in r
    assert "| dual-ls best | 10 | " in outcome.data["report"]
    assert next(line for line in outcome.data["report"].splitlines()
                if line.startswith("| dual-ls best |")).endswith("(grid edge: alpha) |")


def test_a_best_on_an_end_of_the_grid_is_an_edge_unless_the_range_ends_there():
    """grid_edges: alpha >= 0 and 0 <= lambda <= 1 ((3.1)); a grid end inside that range is an edge."""
    from dualopt.experiments.ext_optimal import grid_edges

    p = {"tune_alpha": [0.0, 0.001, 0.1], "tune_lam": [0.0, 0.1, 1.0], "tune_padilla_lam": [0.2, 0.6, 1.0]}
    assert grid_edges("dual-ls", p, 0.0, 1.0) == []  # both on their range's ends
    assert grid_edges("dual-ls", p, 0.001, 0.1) == []  # interior
    assert grid_edges("dual-ls", p, 0.1, 0.0) == ["alpha"]  # the largest alpha: a larger one may do better
    assert grid_edges("goodwin", dict(p, tune_alpha=[0.001, 0.1]), 0.001, 0.1) == ["alpha"]  # above alpha = 0
    assert grid_edges("wittenmark", dict(p, tune_lam=[0.0, 0.1]), 0.001, 0.1) == ["lam"]  # below lambda = 1
    assert grid_edges("padilla", p, 0.0, 0.2) == ["lam"]  # alpha is not tuned for Padilla
    assert grid_edges("padilla", p, 0.0, 1.0) == []


def test_one_run_gives_every_horizon_and_stops_count_before_T():
    """A law's cell at T < steps reads the run's partial sum; a run stopped at n counts as stopped for T > n."""
    import pandas as pd

    from dualopt.errors import ConfigError
    from dualopt.experiments.ext_optimal import SweepCell, loss_column, sweep_doc
    from dualopt.registry import EXPERIMENTS, load_all

    load_all()
    p = EXPERIMENTS["ext-optimal-integrator"].resolve({"horizons": [10, 30, 100]})
    doc = sweep_doc(p, None, 0, 5, base_fields={"controller": "cautious"})
    assert doc["base"]["steps"] == 100 and doc["sweep"]["partial_sums"] == [10, 30]
    assert [loss_column(T, 100) for T in (10, 30, 100)] == ["sum_sq_output@10", "sum_sq_output@30", "sum_sq_output"]
    with pytest.raises(ConfigError):
        loss_column(30, 10)
    t = pd.DataFrame({"variant": ["a", "a", "b"], "plant_options.b_hat0": [0.5] * 3, "seed": [1, 0, 0],
                      "steps": [100, 20, 100], "sum_sq_output": [9.0, 8.0, 7.0], "sum_sq_output@10": [1.0, 2.0, 3.0],
                      "sum_sq_output@30": [4.0, 5.0, 6.0], "error": ["", "", ""]})
    c10 = SweepCell(t, {"variant": "a", "plant_options.b_hat0": 0.5}, 10, 100, 2.0)
    assert c10.seeds.tolist() == [0, 1] and c10.loss_runs.tolist() == [0.5, 0.25] and c10.stopped == 0
    c30 = SweepCell(t, {"variant": "a", "plant_options.b_hat0": 0.5}, 30, 100, 1.0)
    assert c30.loss_runs.tolist() == [5.0, 4.0] and c30.stopped == 1  # seed 0 stopped at 20 < 30


def test_turn_off_from_a_sweeps_step_values_is_the_traced_runs_turn_off(tmp_path):
    """dual-horizon's turn-off curve is read from its sweep (u and b_hat kept at every step): the same |beta(k)|,
    bit for bit, as the same seeds simulated again with their series (how the other laws' curves are made)."""
    from dualopt import optimal
    from dualopt.controllers.certainty import Cautious
    from dualopt.experiments.ext_optimal import STEP_VALUES, SweepCell, _beta_abs, sweep_doc, variant
    from dualopt.sweep import run_sweep

    load_all()
    p = EXPERIMENTS["ext-optimal-integrator"].resolve({"horizons": [12], "beta0s": [0.5]})
    doc = sweep_doc(p, [variant("c", "cautious", {}, 12)], 3, 30, step_values=STEP_VALUES)
    table = run_sweep(doc, tmp_path / "s", progress=False, heatmap=False)
    cell = SweepCell(table, {"variant": "c | T=12"}, 12, 12, 1.0)
    mc = optimal.monte_carlo(Cautious(), 0.5, 12, 30, 3)
    want = _beta_abs(mc.result.series["u"], mc.b_hat, 1.0, 1.0)
    assert cell.seeds.tolist() == list(range(3, 33))
    assert np.array_equal(cell.beta_abs(12, 1.0, 1.0), want)
    assert 0 < (want < 1.0).mean() < 1  # some runs stalled, some not: the comparison can fail


def test_a_law_against_another_on_the_same_seeds_is_the_mean_per_run_difference():
    """dual-horizon's rows carry vs_ref_pct: this variant minus the first one, per common seed, in % of the DP value."""
    import pandas as pd

    from dualopt.experiments.ext_optimal import SweepCell, _row

    t = pd.DataFrame({"variant": ["a"] * 4 + ["b"] * 3, "plant_options.b_hat0": [0.5] * 7,
                      "seed": [0, 1, 2, 3, 3, 1, 0], "steps": [10] * 7,
                      "sum_sq_output": [10.0, 12.0, 50.0, 11.0, 13.0, 11.0, 9.0], "error": [""] * 7})
    a, b = (SweepCell(t, {"variant": v, "plant_options.b_hat0": 0.5}, 10, 10, 1.0) for v in "ab")
    row = _row("b", 0.5, 10, b, 20.0, ref=("a", a))
    d = np.array([9.0 - 10.0, 11.0 - 12.0, 13.0 - 11.0])  # seeds 0, 1, 3: the seeds both have
    assert row["vs_ref"] == "a"
    assert row["vs_ref_pct"] == pytest.approx(100 * d.mean() / 20.0)
    assert row["vs_ref_se"] == pytest.approx(100 * d.std(ddof=1) / np.sqrt(3) / 20.0)
    assert "vs_ref" not in _row("a", 0.5, 10, a, 20.0, ref=("a", a))  # the reference itself
