"""The research extensions' assumptions: declared with ranges and swept, or held with the reason why.

Also the report's handling of an ``ID.json`` written by an older dualopt.
No extension verdict is pinned: what is tested is that every assumption is
declared, that the sweep's values reach the runs, and that ``reproduce``
sweeps an extension that has ranges.
"""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from dualopt.experiments import extension_ids
from dualopt.experiments.base import STATUSES, compare
from dualopt.registry import EXPERIMENTS, load_all

load_all()
#: the extensions of dualopt.experiments.extensions (other modules register their own)
OWN = [i for i in extension_ids() if EXPERIMENTS[i].judge.__module__ == "dualopt.experiments.extensions"]


def test_the_extensions_module_registers_its_extensions():
    assert {"ext-horizon-eq3.37", "ext-horizon-eq6.36-gain", "ext-montecarlo"} <= set(OWN)


@pytest.mark.parametrize("exp_id", OWN)
def test_every_extension_assumption_has_a_range_or_says_why_not(exp_id):
    exp = EXPERIMENTS[exp_id]
    table = {a["name"]: a for a in exp.assumption_table()}
    for name in exp.assumed():
        assert name in exp.ranges, (exp_id, name)
        values, reason = exp.ranges[name]
        assert reason, (exp_id, name)
        if len(exp.range_of(name)) == 1:  # held at its value: the reason says why
            assert reason.startswith("not swept: "), (exp_id, name)
        assert table[name]["range"] == exp.range_of(name) and table[name]["reason"] == reason
    for name, note in exp.notes.items():
        if note.startswith("run"):  # how it runs: not an assumption of the result
            assert name not in table and name not in exp.ranges


def test_horizon_sweep_values_reach_the_runs():
    """The readings that are not plain numbers: the other estimator, no preview, the size of the gain change."""
    from dualopt.experiments.extensions import NO_PREVIEW

    exp = EXPERIMENTS["ext-horizon-eq6.36-gain"]
    seen = {}
    for point in exp.sweep_points():
        cfgs = exp.build(exp.resolve(point))
        assert list(cfgs) == [f"N={n}" for n in exp.params["horizons"]]
        for cfg in cfgs.values():
            seen.setdefault("estimator", set()).add(cfg["estimator"])
            seen.setdefault("preview", set()).add(cfg["controller_options"]["preview"])
            seen.setdefault("b_after", set()).add(tuple(cfg["plant_options"]["schedule_override"][0][2]))
    assert seen["estimator"] == {"projection", "rls"}
    assert seen["preview"] == {"pulse", None} and NO_PREVIEW in exp.range_of("preview")
    assert seen["b_after"] == {(0.75, 1.5), (1.0, 2.0), (1.5, 3.0)}


def _cheap_extension(ranges):
    """An analytic extension (no runs) with one swept assumption, registered for the test."""
    from dualopt.experiments.base import Experiment

    return Experiment(id="ext-toy", caption="toy", section="8.2", claim="x is below 2", params={"x": 1.0},
                      notes={"x": "assumed: toy"}, ranges=ranges, compute=lambda p, runs: {},
                      judge=lambda p, runs, data: [compare("x < 2", p["x"], "<", 2.0)],
                      plot=lambda o, path: None, chapter=8)


def test_reproduce_sweeps_an_extension_with_ranges_and_not_one_without(tmp_path, monkeypatch):
    from dualopt.reproduce import reproduce

    monkeypatch.setitem(EXPERIMENTS, "ext-toy", _cheap_extension({"x": ([1.0, 3.0], "toy range")}))
    (row,) = reproduce(["ext-toy"], tmp_path / "a")
    doc = json.loads((tmp_path / "a" / "ext-toy.json").read_text())
    assert doc["verdict"]["sensitivity"]["assumptions"]["x"]["status"] == ["holds", "does not hold"]
    assert row["verdict"]["status"] == "depends on assumptions" and doc["verdict"]["status"] in STATUSES
    monkeypatch.setitem(EXPERIMENTS, "ext-toy", _cheap_extension({"x": ([1.0], "not swept: toy")}))
    reproduce(["ext-toy"], tmp_path / "b")
    assert json.loads((tmp_path / "b" / "ext-toy.json").read_text())["verdict"]["sensitivity"] is None


def test_report_leaves_out_an_older_id_json_and_says_so(tmp_path, monkeypatch):
    from dualopt.reproduce import reproduce

    old = {"id": "fig3.10", "caption": "Fig. 3.10", "verdict": {"status": "holds", "reason": ""},
           "assumptions": ["y_init = [0.0, 0.0] (assumed: ...)"]}
    (tmp_path / "fig3.10.json").write_text(json.dumps(old))
    monkeypatch.setitem(EXPERIMENTS, "ext-toy", _cheap_extension({"x": ([1.0], "not swept: toy")}))
    reproduce(["ext-toy"], tmp_path)
    report = (tmp_path / "REPORT.md").read_text()
    assert "Left out, written by an older dualopt (reproduce them again): fig3.10.json." in report
    assert "### ext-toy:" in report and "### fig3.10" not in report


def test_the_montecarlo_holds_its_assumptions_and_sweeps_nothing():
    exp = EXPERIMENTS["ext-montecarlo"]
    assert exp.sweep_points() == []
    assert {a["name"] for a in exp.assumption_table()} >= {"seeds", "steps", "noise_levels", "controllers"}
    assert not {"executor", "workers", "out_dir"} & {a["name"] for a in exp.assumption_table()}
    assert replace(exp, ranges=dict(exp.ranges, steps=([None, 200], "toy"))).sweep_points() == [{"steps": 200}]


@pytest.mark.parametrize("env,engine,expected", [(None, None, "auto"), ("numpy", None, "numpy"),
                                                 ("numpy", "compiled", "compiled")])
def test_montecarlo_runs_on_the_compiled_engine_unless_told(monkeypatch, tmp_path, env, engine, expected):
    """run_montecarlo's sweeps run with the engine default "auto" (compiled where supported) unless
    $DUALOPT_ENGINE (the CLI's --engine) or its engine argument names one; the variable is restored."""
    import pandas as pd

    import dualopt.sweep as sweep_mod
    from dualopt.experiments import extensions as ext
    from dualopt.simulate import ENGINE_ENV

    if env is None:
        monkeypatch.delenv(ENGINE_ENV, raising=False)
    else:
        monkeypatch.setenv(ENGINE_ENV, env)
    seen = []

    def fake_run_sweeps(jobs, **kw):
        import os

        seen.append(os.environ.get(ENGINE_ENV))
        tables = [pd.DataFrame({"run": [0]}) for _ in jobs]
        for t in tables:
            t.attrs.update(failed=[], damaged=[], seconds=0.0)
        return tables

    monkeypatch.setattr(sweep_mod, "run_sweeps", fake_run_sweeps)
    monkeypatch.setattr(sweep_mod, "parse_sweep", lambda doc, source=None: doc)
    ext.run_montecarlo({"eq3.37": {}}, tmp_path, engine=engine)
    assert seen == [expected]
    import os

    assert os.environ.get(ENGINE_ENV) == env
