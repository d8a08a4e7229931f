"""Sweeps: same table on every executor and chunking, invalid files exit 2, divergent rows marked, resume."""

import json
import textwrap

import numpy as np
import pandas as pd
import pytest

from dualopt import sweep as sweep_mod
from dualopt.cli import main
from dualopt.simulate import RunConfig, run_config, simulate

SMALL = """
[base]
plant = "eq3.37"
controller = "dual-projection"
steps = 60
noise_std = 0.05

[grid]
alpha = [0.05, 0.5]
lam = [0.1, 2.0]
theta0 = [[0.1, 0.1, 0.1, 0.1], [1.0, -0.5, 0.5, 0.5]]
seed = [0, 1, 2]

[sweep]
chunk_size = {chunk}
"""


def write(tmp_path, text, name="sweep.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return str(path)


def table(out):
    return pd.read_csv(out / "results.csv")


def test_rows_equal_single_runs_and_chunking_does_not_matter(tmp_path):
    """Issue 18 item 6: a row is the single run ``dualopt simulate`` gives, bit for bit, at any chunk size."""
    a = sweep_mod.run_sweep(write(tmp_path, SMALL.format(chunk=1), "a.toml"), tmp_path / "a", progress=False)
    b = sweep_mod.run_sweep(write(tmp_path, SMALL.format(chunk=1024), "b.toml"), tmp_path / "b", progress=False)
    c = sweep_mod.run_sweep(write(tmp_path, SMALL.format(chunk=5), "c.toml"), tmp_path / "c", progress=False)
    assert len(a) == 24 and a["chunk"].nunique() == 24 and b["chunk"].nunique() == 1 and c["chunk"].nunique() == 5
    pd.testing.assert_frame_equal(a.drop(columns="chunk"), b.drop(columns="chunk"), check_exact=True)
    pd.testing.assert_frame_equal(a.drop(columns="chunk"), c.drop(columns="chunk"), check_exact=True)
    assert list(a["run"]) == list(range(24))
    metrics = ("sum_sq_tracking_error", "final_param_error", "max_abs_u", "max_abs_y", "sum_sq_output")
    for i in range(0, 24, 3):
        row = b.iloc[i]
        cfg = {"plant": "eq3.37", "controller": "dual-projection", "steps": 60, "noise_std": 0.05,
               "alpha": float(row["alpha"]), "lam": float(row["lam"]), "theta0": json.loads(row["theta0"]),
               "seed": int(row["seed"])}
        one = run_config(cfg)
        m = one.run(0).metrics
        for key in metrics:
            assert row[key] == m[key], (i, key, row[key] - m[key])  # bit for bit, not approximately
        u = one.series["u"][0]
        assert row["rms_u"] == float(np.sqrt(np.mean(u ** 2)))


def test_per_run_seeds_match_single_runs():
    rc = RunConfig(controller="dual-projection", alpha=0.1, lam=1.0, steps=80, noise_std=0.1, runs=3, seed=[4, 5, 6])
    plant, est, ctrl, kw = rc.build()
    batch = simulate(plant, est, ctrl, **kw)
    for r, s in enumerate([4, 5, 6]):
        single = run_config({"controller": "dual-projection", "alpha": 0.1, "lam": 1.0, "steps": 80,
                             "noise_std": 0.1, "seed": s}).run(0)
        for key in ("y", "u", "theta_hat"):
            np.testing.assert_allclose(batch.run(r)[key], single[key], rtol=1e-12, atol=1e-12)


def test_dask_local_cluster_gives_the_same_table(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    path = write(tmp_path, SMALL.format(chunk=7))
    assert main(["sweep", path, "--out", str(tmp_path / "inproc"), "--no-progress"]) == 0
    with distributed.LocalCluster(n_workers=1, processes=False, threads_per_worker=1,
                                  dashboard_address=None) as cluster:
        assert main(["sweep", path, "--out", str(tmp_path / "dask"), "--executor", "dask",
                     "--scheduler", cluster.scheduler_address, "--no-progress"]) == 0
    assert (tmp_path / "inproc" / "results.csv").read_bytes() == (tmp_path / "dask" / "results.csv").read_bytes()
    pd.testing.assert_frame_equal(table(tmp_path / "inproc"), table(tmp_path / "dask"), check_exact=True)
    assert (tmp_path / "dask" / "heatmap.png").stat().st_size > 1000


def test_processes_executor_gives_the_same_table(tmp_path):
    path = write(tmp_path, SMALL.format(chunk=9))
    assert main(["sweep", path, "--out", str(tmp_path / "a"), "--no-progress"]) == 0
    assert main(["sweep", path, "--out", str(tmp_path / "b"), "--executor", "processes", "--workers", "2",
                 "--no-progress"]) == 0
    assert (tmp_path / "a" / "results.csv").read_bytes() == (tmp_path / "b" / "results.csv").read_bytes()


def test_divergent_run_is_marked_and_the_sweep_goes_on(tmp_path, capsys):
    path = write(tmp_path, """
        [base]
        plant = "eq6.36"
        steps = 300
        [grid]
        controller = ["one-step-ahead", "dual-projection"]
        seed = [0, 1]
    """)
    assert main(["sweep", path, "--out", str(tmp_path / "out"), "--no-progress"]) == 0
    t = table(tmp_path / "out")
    osa = t[t["controller"] == "one-step-ahead"]
    assert osa["diverged"].all() and (osa["steps"] < 300).all()
    assert osa["event_kinds"].str.contains("diverged|non-finite").all()
    dual = t[t["controller"] == "dual-projection"]
    assert not dual["diverged"].any() and (dual["steps"] == 300).all()
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["diverged"] == 2


@pytest.mark.parametrize("text, field", [
    ("[base]\nalpah = 0.1\n[grid]\nseed = [0]\n", "base.alpah"),
    ("[grid]\nalpah = [0.1]\n", "grid.alpah"),
    ("[base]\nsteps = 10\n", "grid"),
    ("[grid]\n", "grid"),
    ("[grid]\nalpha = []\n", "grid.alpha"),
    ("[grid]\nalpha = [\"big\"]\n", "grid.alpha"),
    ("[grid]\nsteps = [1.5]\n", "grid.steps"),
    ("[grid]\nseed = [-1]\n", "grid.seed"),
    ("[grid]\ntheta0 = [[0.1, 0.1]]\n", "grid.theta0"),
    ("[grid]\ncontroller = [\"no-such-law\"]\n", "grid.controller"),
    ("[grid]\nalpha = [-1.0]\n", "grid.alpha"),
    ("[base]\nruns = 4\n[grid]\nseed = [0]\n", "base.runs"),
    ("[grid]\nseed = [0]\n[sweep]\nchunk_size = 0\n", "sweep.chunk_size"),
    ("[grid]\nalpha = [0.1, 1.0]\nlam = [1.0, 2.0]\n[heatmap]\nx = \"nope\"\n", "heatmap.x"),
    ("[grid]\nalpha = {linspace = [0, 1]}\n", "grid.alpha"),
    ("[grid]\nseed = [0\n", "sweep"),
])
def test_invalid_sweep_file_exits_2_naming_the_field(tmp_path, capsys, text, field):
    path = write(tmp_path, text)
    assert main(["sweep", path, "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"error: {field}" in err, err


def test_resume_skips_finished_chunks(tmp_path, monkeypatch):
    path = write(tmp_path, SMALL.format(chunk=6))
    out = tmp_path / "out"
    first = sweep_mod.run_sweep(path, out, progress=False)
    chunks = sorted((out / "chunks").glob("chunk-*.csv"))
    assert len(chunks) == 4
    chunks[2].unlink()  # as if interrupted before this chunk finished
    calls = []
    real = sweep_mod.run_chunk
    monkeypatch.setattr(sweep_mod, "run_chunk", lambda task: calls.append(task["chunk"]) or real(task))
    second = sweep_mod.run_sweep(path, out, progress=False)
    assert calls == [2]
    pd.testing.assert_frame_equal(first, second, check_exact=True)
    # another sweep into the same directory is refused
    other = write(tmp_path, SMALL.format(chunk=5), "other.toml")
    assert main(["sweep", other, "--out", str(out), "--no-progress"]) == 2


def test_grid_over_options_and_heatmap_matrix(tmp_path):
    sw = sweep_mod.parse_sweep({
        "base": {"controller": "dual-projection", "steps": 40},
        "grid": {"controller_options.method": ["chandrupatla", "bisect"], "alpha": [0.1, 1.0],
                 "lam": {"logspace": [-1, 0, 2]}},
        "heatmap": {"x": "alpha", "y": "lam", "metric": "max_abs_u"},
    })
    assert sw.n_runs == 8 and len(sw.plan_groups) == 2  # one group per method; alpha, lam batched
    t = sweep_mod.run_sweep(sw, tmp_path / "o", progress=False)
    M, xs, ys, D = sweep_mod.heatmap_matrix(t, sw)
    assert M.shape == (2, 2) and np.all(np.isfinite(M)) and not D.any()
    assert xs == [0.1, 1.0] and ys == pytest.approx([0.1, 1.0])
    sel = t[(t["alpha"] == 0.1) & (t["lam"] == 1.0)]["max_abs_u"]
    assert M[1, 0] == pytest.approx(sel.mean())


def test_record_subset_and_block_draws_do_not_change_the_loop():
    from dualopt.simulate import PerRunNormal

    rc = RunConfig(controller="dual-projection", alpha=0.1, lam=1.0, steps=70, noise_std=0.1, runs=3, seed=[1, 2, 3])
    plant, est, ctrl, kw = rc.build()
    full = simulate(plant, est, ctrl, **kw)
    part = simulate(plant, est, ctrl, **kw, record=("y", "u"))
    assert set(part.series) == {"y", "u"}
    for key in ("y", "u"):
        np.testing.assert_array_equal(full.series[key], part.series[key])
    # per-run streams: blocks of any size give the numbers drawn one at a time
    a = PerRunNormal(seeds=[5, 6], block=3)
    draws = np.stack([a.standard_normal(2) for _ in range(10)], axis=1)
    for r, s in enumerate([5, 6]):
        g = np.random.default_rng(s)
        np.testing.assert_array_equal(draws[r], [g.standard_normal() for _ in range(10)])


VARIANTS = """
[base]
plant = "eq5.19"
steps = 40

[grid]
noise_std = [0.0, 0.1]
seed = [3, 4]

[[grid.variant]]
label = "str"
controller = "str"
estimator = "projection"

[[grid.variant]]
label = "padilla"
controller = "padilla"
estimator = "rls"
lam = 0.5
"""


def test_variant_axis_sets_fields_together(tmp_path):
    """grid.variant: each table sets controller, estimator (and weights) jointly; its column is the label."""
    t = sweep_mod.run_sweep(write(tmp_path, VARIANTS), tmp_path / "out", progress=False)
    assert len(t) == 8 and set(t["variant"]) == {"str", "padilla"}
    assert list(t["variant"][:2]) == ["str", "padilla"]  # product order, variant innermost
    for _, row in t.iterrows():
        cfg = {"plant": "eq5.19", "steps": 40, "noise_std": float(row["noise_std"]), "seed": int(row["seed"])}
        cfg.update({"controller": "str", "estimator": "projection"} if row["variant"] == "str"
                   else {"controller": "padilla", "estimator": "rls", "lam": 0.5})
        res = run_config(cfg).run(0)
        # batch vs single run: round-off only (padilla's start-up transient amplifies it, see docs/extensions.md)
        assert row["sum_sq_tracking_error"] == pytest.approx(res.metrics["sum_sq_tracking_error"], rel=1e-9)
        u = res.series["u"]
        assert row["rms_u"] == pytest.approx(float(np.sqrt(np.mean(u ** 2))), rel=1e-9)


@pytest.mark.parametrize("variants, field", [
    ('[[grid.variant]]\ncontroller = "str"\n', "grid.variant[0].label"),
    ('[[grid.variant]]\nlabel = "a"\n[[grid.variant]]\nlabel = "a"\n', "grid.variant[1].label"),
    ('[[grid.variant]]\nlabel = "a"\nseed = 3\n', "grid.variant[0].seed"),
    ('[[grid.variant]]\nlabel = "a"\nnoise_std = 0.1\n', "grid.variant[0].noise_std"),  # also an axis
    ('[[grid.variant]]\nlabel = "a"\nbogus = 1\n', "grid.variant[0].bogus"),
    ('[[grid.variant]]\nlabel = "a"\ncontroller = "no-such-law"\n', "grid.variant"),
])
def test_bad_variants_name_the_field(tmp_path, variants, field):
    text = '[base]\nplant = "eq3.37"\nsteps = 5\n[grid]\nnoise_std = [0.1]\n' + variants
    with pytest.raises(sweep_mod.ConfigError) as exc:
        sweep_mod.load_sweep(write(tmp_path, text))
    assert exc.value.field.startswith(field), exc.value.field


def _plan_by_walking_the_rows(sw):
    """The plan as grouping every row one by one (the reference :func:`sweep.plan` must equal)."""
    groups, batch_ok = {}, {}
    fixed = [k for k in sw.grid if k.partition(".")[0] not in sweep_mod.BATCHABLE + sweep_mod.WEIGHTS]
    weights = [k for k in sw.grid if k in sweep_mod.WEIGHTS]
    for i, values in sw.rows():
        k0 = tuple(json.dumps(values[k], sort_keys=True, default=str) for k in fixed)
        if k0 not in batch_ok:
            batch_ok[k0] = sw.batch_weights and sweep_mod._weights_batchable(sweep_mod._row_config(sw.base, values))
        ok = batch_ok[k0]
        key = k0 if ok else k0 + tuple(json.dumps(values[k]) for k in weights)
        if key not in groups:
            batch = sweep_mod.BATCHABLE + (sweep_mod.WEIGHTS if ok else ())
            cfg = sweep_mod._row_config(sw.base, values)
            groups[key] = ({k: v for k, v in cfg.items() if k not in batch}, ok, [])
        groups[key][2].append(i)
    return [(cfg, ok, [runs[s: s + sw.chunk_size] for s in range(0, len(runs), sw.chunk_size)])
            for cfg, ok, runs in groups.values()]


@pytest.mark.parametrize("doc", [
    {"base": {"steps": 5}, "grid": {"controller": ["dual-projection", "str", "dual-projection"],
                                    "alpha": [0.1, 1.0, 0.1], "seed": [0, 1, 2]},
     "sweep": {"chunk_size": 2}},
    {"base": {"steps": 5, "controller": "dual-projection"},
     "grid": {"alpha": [0.1, 1.0, 0.1], "seed": [0, 1, 2], "controller_options.method": ["chandrupatla", "bisect"],
              "lam": [1.0, 2.0]},
     "sweep": {"chunk_size": 4, "batch_weights": False}},
    {"base": {"steps": 5, "controller": "dual-projection"},
     "grid": {"theta0": [[0.1, 0.1, 0.1, 0.1], [1.0, -0.5, 0.5, 0.5]], "seed": {"range": [0, 7]},
              "alpha": [0.1, 1.0]}, "sweep": {"chunk_size": 3}},
], ids=["duplicate-values", "weights-not-batched", "one-group"])
def test_plan_is_built_from_the_axes_and_equals_grouping_the_rows(doc):
    """plan() never walks the rows (its cost is the number of groups), yet gives the same groups, order and
    chunks as grouping every row one by one."""
    sw = sweep_mod.parse_sweep(doc)
    want = _plan_by_walking_the_rows(sw)
    assert len(sw.plan_groups) == len(want)
    cid = 0
    for g, (cfg, ok, chunks) in zip(sw.plan_groups, want):
        assert (g["config"], g["weights"], g["first_chunk"]) == (cfg, ok, cid)
        assert [sweep_mod.chunk_runs(sw, g, j) for j in range(g["n_chunks"])] == chunks
        cid += len(chunks)
    assert [t["chunk"] for t in sweep_mod.iter_tasks(sw)] == list(range(cid))


def test_a_large_grid_is_planned_without_walking_it(monkeypatch):
    """10^6 runs in a handful of groups: planning touches no row (rows() is never called)."""
    monkeypatch.setattr(sweep_mod.Sweep, "rows", lambda self: pytest.fail("plan walked the rows"))
    sw = sweep_mod.parse_sweep({"base": {"steps": 5, "controller": "dual-projection"}, "grid": {
        "controller_options.method": ["chandrupatla", "bisect"], "seed": {"range": [0, 500_000]}}})
    assert sw.n_runs == 10 ** 6 and [g["n_runs"] for g in sw.plan_groups] == [500_000, 500_000]
    assert sweep_mod.chunk_runs(sw, sw.plan_groups[1], 100)[-1] == 500_000 + 101 * sweep_mod.DEFAULT_CHUNK - 1
    assert sweep_mod.chunk_runs(sw, sw.plan_groups[1], 488)[-1] == 999_999  # the last, shorter chunk


# ------------------------------------------------------------------ metrics per chunk (issue 19)
DIVERGING = {"base": {"plant": "eq6.36", "steps": 40, "noise_std": 0.05},
             "grid": {"controller": ["one-step-ahead", "dual-projection"], "seed": [0, 1, 2, 3]},
             "sweep": {"chunk_size": 3, "partial_sums": [1, 7, 25, 40, 90]}}


def _by_definition(series, n, k=None):
    """The metrics of one run, written out from their definitions (the oracle of the chunk's columns)."""
    m = n if k is None else min(n, k)
    y, y_ref, u = series["y"][:m], series["y_ref"][:m], series["u"][:m]
    if not m:
        return {"sum_sq_output": np.nan, "sum_sq_tracking_error": np.nan}
    out = {"sum_sq_output": float(np.sum(y ** 2)), "sum_sq_tracking_error": float(np.sum((y - y_ref) ** 2))}
    if k is None:
        out.update(steps=n, max_abs_u=float(np.max(np.abs(u))), max_abs_y=float(np.max(np.abs(y))),
                   rms_u=float(np.sqrt(np.mean(u ** 2))),
                   final_param_error=float(np.linalg.norm(series["theta_hat"][n - 1] - series["theta_true"][n - 1])))
    return out


def test_chunk_metrics_equal_each_rows_definition_with_diverged_runs_and_partial_sums(tmp_path, monkeypatch):
    """The metrics are computed per chunk (no per-row metric call), yet each row has its run's metrics by
    their definition, bit for bit, stopped runs included; a partial sum over k steps uses min(k, n) steps."""
    import dualopt.result

    monkeypatch.setattr(dualopt.result, "compute_metrics", lambda s: pytest.fail("a metric call per row"))
    t = sweep_mod.run_sweep(DIVERGING, tmp_path / "o", progress=False, heatmap=False)
    assert t["diverged"].any() and not t["diverged"].all()
    assert list(t.columns[-10:]) == [f"{m}@{k}" for k in (1, 7, 25, 40, 90)
                                     for m in ("sum_sq_output", "sum_sq_tracking_error")]
    for _, row in t.iterrows():
        cfg = {"plant": "eq6.36", "steps": 40, "noise_std": 0.05, "controller": row["controller"],
               "seed": int(row["seed"])}
        res = run_config(cfg)
        n = int(res.stop_index[0])
        series = {key: res.series[key][0] for key in ("y", "y_ref", "u", "theta_hat", "theta_true")}
        assert row["steps"] == n and row["diverged"] == (n < 40)
        for key, want in _by_definition(series, n).items():
            assert row[key] == want, (key, row[key], want)
        for k in (1, 7, 25, 40):
            for key, want in _by_definition(series, n, k).items():
                assert row[f"{key}@{k}"] == want or (np.isnan(want) and np.isnan(row[f"{key}@{k}"]))
        assert np.isnan(row["sum_sq_output@90"])  # beyond the run's 40 steps: not a prefix of it


def test_a_partial_sum_is_the_loss_of_the_shorter_run_with_the_same_seed(tmp_path):
    """One 30-step run serves T = 10: its sum over the first 10 steps is the 10-step run's sum, bit for bit."""
    base = {"plant": "integrator-prior-gain", "plant_options": {"b_hat0": 0.5, "P0": 1.0}, "noise_std": 1.0,
            "estimator": "rls", "known": ["a1"], "reference": "constant:0", "controller": "dual-ls",
            "alpha": 0.1, "lam": 1.0}
    grid = {"seed": {"range": [0, 40]}}
    long = sweep_mod.run_sweep({"base": dict(base, steps=30), "grid": grid, "sweep": {"partial_sums": [10]}},
                               tmp_path / "long", progress=False, heatmap=False)
    short = sweep_mod.run_sweep({"base": dict(base, steps=10), "grid": grid}, tmp_path / "short", progress=False,
                                heatmap=False)
    assert (long["sum_sq_output@10"].to_numpy() == short["sum_sq_output"].to_numpy()).all()
    assert (long["sum_sq_tracking_error@10"].to_numpy() == short["sum_sq_tracking_error"].to_numpy()).all()
    assert (long["sum_sq_output@10"] < long["sum_sq_output"]).all()


def test_partial_sums_are_checked_and_leave_other_sweeps_fingerprints_alone():
    doc = {"base": {"steps": 5}, "grid": {"seed": [0, 1]}}
    plain = sweep_mod.parse_sweep(doc)
    assert "partial_sums" not in plain.to_dict()["sweep"]  # a folder of a sweep without them still resumes
    with_sums = sweep_mod.parse_sweep(dict(doc, sweep={"partial_sums": [2, 4]}))
    assert with_sums.to_dict()["sweep"]["partial_sums"] == [2, 4] and with_sums.fingerprint() != plain.fingerprint()
    for bad in ([0], [2, 2], 3, [1.5], [True]):
        with pytest.raises(sweep_mod.ConfigError) as exc:
            sweep_mod.parse_sweep(dict(doc, sweep={"partial_sums": bad}))
        assert exc.value.field == "sweep.partial_sums"


def test_batch_metrics_of_a_run_do_not_depend_on_its_batch():
    """Runs of different lengths in one batch: each run's metrics are those of the run alone (bit for bit)."""
    from dualopt.metrics import batch_metrics
    from dualopt.result import compute_metrics

    rng = np.random.default_rng(7)
    R, N = 6, 300
    series = {"y": rng.standard_normal((N, R)).T, "y_ref": rng.standard_normal((R, N)),  # one step-major, as engines
              "u": rng.standard_normal((R, N)), "theta_hat": rng.standard_normal((R, N, 3)),
              "theta_true": rng.standard_normal((R, N, 3))}
    stop = np.array([300, 0, 12, 300, 1, 200])
    m = batch_metrics(series, stop, partial=[5, 300])
    for r, n in enumerate(stop):
        one = compute_metrics({k: v[r, :n] for k, v in series.items()})
        for key, v in one.items():
            assert m[key][r] == v or (np.isnan(v) and np.isnan(m[key][r])), (r, key)
        run = {k: v[r] for k, v in series.items()}
        wants = {**_by_definition(run, int(n)), **{f"{key}@5": v for key, v in _by_definition(run, int(n), 5).items()}}
        for key, want in wants.items():
            assert m[key][r] == want or (np.isnan(want) and np.isnan(m[key][r])), (r, key)
    assert np.isnan(m["rms_u"][1]) and m["steps"].tolist() == stop.tolist()
    full = batch_metrics(series, np.full(R, N))  # one length: reduced as one block, not run by run
    for r in range(R):
        for key, want in _by_definition({k: v[r] for k, v in series.items()}, N).items():
            assert full[key][r] == want, (r, key)
    with pytest.raises(ValueError):
        batch_metrics(series, stop + 1)


def test_step_values_are_each_runs_recorded_series_with_nan_after_a_stop(tmp_path):
    """``sweep.step_values``: one column per step of each named series, the run's recorded value (bit for bit),
    NaN after the run stopped; the other columns are those of the sweep without them."""
    doc = dict(DIVERGING, sweep={"chunk_size": 3, "step_values": ["u", "theta_hat[1]"]})
    t = sweep_mod.run_sweep(doc, tmp_path / "o", progress=False, heatmap=False)
    plain = sweep_mod.run_sweep(dict(DIVERGING, sweep={"chunk_size": 3}), tmp_path / "p", progress=False,
                                heatmap=False)
    steps = [f"u#{k}" for k in range(1, 41)] + [f"theta_hat[1]#{k}" for k in range(1, 41)]
    assert list(t.columns) == list(plain.columns) + steps
    assert t[list(plain.columns)].equals(plain)
    assert t["diverged"].any()
    for _, row in t.iterrows():
        res = run_config({"plant": "eq6.36", "steps": 40, "noise_std": 0.05, "controller": row["controller"],
                          "seed": int(row["seed"])})
        n = int(res.stop_index[0])
        u, b = res.series["u"][0], res.series["theta_hat"][0, :, 1]
        for k in range(1, 41):
            if k <= n:
                assert row[f"u#{k}"] == u[k - 1] and row[f"theta_hat[1]#{k}"] == b[k - 1], (k, n)
            else:
                assert np.isnan(row[f"u#{k}"]) and np.isnan(row[f"theta_hat[1]#{k}"])


def test_step_values_are_checked_and_leave_other_sweeps_fingerprints_alone():
    doc = {"base": {"steps": 5}, "grid": {"seed": [0, 1]}}
    plain = sweep_mod.parse_sweep(doc)
    assert "step_values" not in plain.to_dict()["sweep"]
    with_steps = sweep_mod.parse_sweep(dict(doc, sweep={"step_values": ["y", "theta_true[0]"]}))
    assert with_steps.to_dict()["sweep"]["step_values"] == ["y", "theta_true[0]"]
    assert with_steps.fingerprint() != plain.fingerprint()
    for bad in ("u", ["u", "u"], ["e"], ["theta_hat"], ["u[0]"], ["theta_hat[-1]"], [3]):
        with pytest.raises(sweep_mod.ConfigError) as exc:
            sweep_mod.parse_sweep(dict(doc, sweep={"step_values": bad}))
        assert exc.value.field == "sweep.step_values"


def test_estimate_time_false_skips_the_pilot_unless_a_time_limit_is_set(tmp_path, monkeypatch):
    """run_sweep(estimate_time=False) runs no time pilot; with --max-time set it checks as before."""
    from dualopt.resources import max_time

    calls = []
    monkeypatch.setattr(sweep_mod, "check_sweep_time", lambda *a, **k: calls.append(a))
    doc = {"base": {"steps": 3}, "grid": {"seed": [0, 1]}}
    sweep_mod.run_sweep(doc, tmp_path / "a", progress=False, heatmap=False, estimate_time=False)
    assert calls == []
    sweep_mod.run_sweep(doc, tmp_path / "b", progress=False, heatmap=False)
    assert len(calls) == 1
    with max_time("1h"):
        sweep_mod.run_sweep(doc, tmp_path / "c", progress=False, heatmap=False, estimate_time=False)
    assert len(calls) == 2


TWO = """
[base]
plant = "eq3.37"
controller = "dual-projection"
steps = 20
noise_std = 0.05

[grid]
alpha = {alpha}
seed = [0, 1, 2]

[sweep]
chunk_size = 2
"""


def test_run_sweeps_one_pool_gives_each_sweep_its_own_table(tmp_path):
    """run_sweeps: the sweeps of one call on one process pool give the tables run_sweep gives each alone,
    bit for bit, each in its own folder (a finished one reused as it is)."""
    docs = [write(tmp_path, TWO.format(alpha=a), f"s{i}.toml") for i, a in enumerate(("[0.05, 0.5]", "[0.2]"))]
    alone = [sweep_mod.run_sweep(d, tmp_path / f"alone{i}", progress=False, heatmap=False) for i, d in enumerate(docs)]
    both = sweep_mod.run_sweeps([(d, tmp_path / f"both{i}") for i, d in enumerate(docs)], executor="processes",
                                workers=2, progress=False, heatmap=False)
    assert [len(t) for t in both] == [6, 3]
    for a, b in zip(alone, both):
        pd.testing.assert_frame_equal(a, b, check_exact=True)
        assert b.attrs["failed"] == [] and b.attrs["seconds"] > 0.0
    for i in range(2):
        csv = (tmp_path / f"both{i}" / "results.csv").read_bytes()
        assert csv == (tmp_path / f"alone{i}" / "results.csv").read_bytes()
    # the first sweep finished, the second new: the first is reused (nothing simulated), the second run
    again = sweep_mod.run_sweeps([(docs[0], tmp_path / "both0"), (docs[1], tmp_path / "third")], progress=False,
                                 heatmap=False, load_table=False)
    assert [s.runs for s in again] == [6, 3] and again[0].damaged == [] and again[1].failed == []
    assert (tmp_path / "third" / "results.csv").read_bytes() == (tmp_path / "alone1" / "results.csv").read_bytes()


def test_run_sweeps_writes_a_table_as_soon_as_its_sweep_is_done(tmp_path, monkeypatch):
    """A sweep's table is written when its last chunk is in, before the next sweep's chunks run."""
    docs = [write(tmp_path, TWO.format(alpha="[0.05]"), f"s{i}.toml") for i in range(2)]
    outs = [tmp_path / "a", tmp_path / "b"]
    seen = []
    real = sweep_mod.run_chunk

    def spy(task):
        seen.append((task["sweep_index"], (outs[0] / "results.csv").exists()))
        return real(task)

    monkeypatch.setattr(sweep_mod, "run_chunk", spy)
    sweep_mod.run_sweeps(list(zip(docs, outs)), progress=False, heatmap=False)
    assert seen == [(0, False), (0, False), (1, True), (1, True)]


def test_run_sweeps_refuses_a_shared_folder_and_checks_the_time_of_all_sweeps_as_one(tmp_path, monkeypatch):
    from dualopt import resources
    from dualopt.errors import ConfigError
    from dualopt.resources import ResourceError, max_time

    doc = write(tmp_path, TWO.format(alpha="[0.05, 0.5]"))
    with pytest.raises(ConfigError) as exc:
        sweep_mod.run_sweeps([(doc, tmp_path / "o"), (doc, tmp_path / "o")], progress=False)
    assert exc.value.field == "--out" and "same folder" in str(exc.value)
    assert not (tmp_path / "o").exists()  # refused before anything was written
    # 1 s per step and run: each sweep alone (6 runs x 20 steps, 120 s) is under 200 s, the two together are not
    monkeypatch.setattr(resources, "measure_loop_rate", lambda run, runs: resources.LoopRate(0.0, 1.0, "fixed"))
    with max_time("200s"):
        assert sweep_mod.check_sweep_time([(sweep_mod.load_sweep(doc), tmp_path / "x")]) == pytest.approx(120.0)
        with pytest.raises(ResourceError) as exc:
            sweep_mod.run_sweeps([(doc, tmp_path / "a"), (doc, tmp_path / "b")], progress=False)
    assert "the 2 sweeps (6 chunk(s) to run) is estimated to take about 4 min" in str(exc.value)
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_cli_sweep_of_several_files_writes_each_into_its_stem(tmp_path, capsys):
    """dualopt sweep A.toml B.toml --out DIR: DIR/A and DIR/B, the folders one-file calls write; one summary
    per file; two files of one stem are refused (exit 2) before anything is written."""
    a = write(tmp_path, TWO.format(alpha="[0.05, 0.5]"), "a.toml")
    b = write(tmp_path, TWO.format(alpha="[0.2]"), "b.toml")
    assert main(["sweep", a, b, "--out", str(tmp_path / "both"), "--no-progress"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [(r["file"], r["runs"], r["lost_chunks"]) for r in rows] == [(a, 6, 0), (b, 3, 0)]
    assert main(["sweep", b, "--out", str(tmp_path / "b-alone"), "--no-progress"]) == 0
    one = json.loads(capsys.readouterr().out)
    assert "file" not in one and one["runs"] == 3
    assert (tmp_path / "both" / "b" / "results.csv").read_bytes() == (tmp_path / "b-alone" / "results.csv").read_bytes()
    (tmp_path / "sub").mkdir()
    twin = write(tmp_path / "sub", TWO.format(alpha="[0.3]"), "a.toml")
    assert main(["sweep", a, twin, "--out", str(tmp_path / "twins"), "--no-progress"]) == 2
    assert "same folder" in capsys.readouterr().err and not (tmp_path / "twins").exists()


def test_run_sweeps_a_lost_chunk_belongs_to_its_sweep_and_a_rerun_retries_it(tmp_path, monkeypatch):
    """A chunk lost to the machine is reported by its own sweep only (the other's table is whole), and the
    same call again runs that chunk alone and completes the table."""
    docs = [write(tmp_path, TWO.format(alpha=a), f"s{i}.toml") for i, a in enumerate(("[0.05]", "[0.5]"))]
    jobs = [(d, tmp_path / f"o{i}") for i, d in enumerate(docs)]
    real = sweep_mod.run_chunk
    ran = []

    def flaky(task):
        ran.append((task["sweep_index"], task["chunk"]))
        if task["sweep_index"] == 1 and task["chunk"] == 0:
            raise OSError("disk gone")
        return real(task)

    monkeypatch.setattr(sweep_mod, "run_chunk", flaky)
    first = sweep_mod.run_sweeps(jobs, progress=False, heatmap=False, load_table=False)
    assert first[0].failed == [] and first[0].runs == 3
    assert first[1].failed == [(0, "OSError: disk gone")] and first[1].runs == 1
    monkeypatch.setattr(sweep_mod, "run_chunk", lambda task: (ran.append((task["sweep_index"], task["chunk"])),
                                                              real(task))[1])
    del ran[:]
    again = sweep_mod.run_sweeps(jobs, progress=False, heatmap=False)
    assert ran == [(1, 0)]  # only the lost chunk ran again
    alone = sweep_mod.run_sweep(docs[1], tmp_path / "alone", progress=False, heatmap=False)
    pd.testing.assert_frame_equal(again[1], alone, check_exact=True)


def test_the_time_pilot_times_one_group_of_every_cost_class(tmp_path, monkeypatch):
    """Groups that differ only in real values (noise levels, weights) share one pilot; every law and every
    horizon gets its own, wherever its groups come in the grid. (The pilot used to time the first 4 groups of a
    sweep and give the others their mean, so a law listed last was estimated at the cost of the cheap ones:
    80 s for the 178 s of the Monte Carlo study.)"""
    from dualopt import resources

    variants = [{"label": "str", "controller": "str"}, {"label": "dp", "controller": "dual-projection"},
                {"label": "h2", "controller": "dual-horizon", "controller_options": {"horizon": 2}},
                {"label": "h10", "controller": "dual-horizon", "controller_options": {"horizon": 10}}]
    doc = {"base": {"plant": "eq3.37", "steps": 100},
           "grid": {"noise_std": [0.01, 0.05, 0.2], "seed": [0, 1, 2], "variant": variants},
           "sweep": {"chunk_size": 2}}
    sw = sweep_mod.parse_sweep(doc)
    classes = [sweep_mod.cost_class(g["config"]) for g in sw.plan_groups]
    assert len(sw.plan_groups) == 12 and len(set(classes)) == 4
    # a group's class ignores its real values only: noise level, weights, theta0 rows
    c = {"plant": "eq3.37", "controller": "dual-horizon", "controller_options": {"horizon": 2}, "noise_std": 0.1}
    assert sweep_mod.cost_class(c) == sweep_mod.cost_class(dict(c, noise_std=0.3, alpha=0.5, theta0=[0.1, 0.2]))
    assert sweep_mod.cost_class(c) != sweep_mod.cost_class(dict(c, controller_options={"horizon": 5}))
    assert sweep_mod.cost_class(c) != sweep_mod.cost_class(dict(c, estimator="rls"))
    # the pilot of each class costs what its law costs (h10: 100x str); every chunk is estimated at its class's rate
    cost = {"str": 1.0, "dual-projection": 2.0, 2: 10.0, 10: 100.0}
    timed = []

    def pilot(run, runs, calls=timed):
        task = calls_task[-1]
        key = task["config"].get("controller_options", {}).get("horizon", task["config"]["controller"])
        calls.append(key)
        return resources.LoopRate(0.0, cost[key], "fixed")

    calls_task = []
    real_task = sweep_mod._task

    def spy_task(*a, **k):
        calls_task.append(real_task(*a, **k))
        return calls_task[-1]

    monkeypatch.setattr(sweep_mod, "_task", spy_task)
    monkeypatch.setattr(resources, "measure_loop_rate", pilot)
    with resources.max_time("1000h"):  # small work is timed only under a limit
        est = sweep_mod.check_sweep_time([(sw, tmp_path / "o")])
    assert sorted(timed, key=str) == sorted(["str", "dual-projection", 2, 10], key=str)  # once per class
    # 3 noise levels x 3 runs x 100 steps per law, at its own rate (a rate per run-step)
    assert est == pytest.approx(3 * 3 * 100 * sum(cost.values()))


def test_the_pilot_rate_keeps_a_dear_start_apart_from_the_later_steps(monkeypatch):
    """A loop whose first steps cost more than the later ones (least squares from a large P(0)): the pilot's
    front (its first PILOT_STEPS steps) and the rate of the steps after it are measured apart, so a long run is
    not estimated at the start's cost per step; a pilot too short to tell the two apart from the machine's noise
    uses its mean rate (a fake clock: no timing in tests)."""
    from dualopt import resources as R

    clock = [0.0]
    S1 = R.PILOT_STEPS
    calls = []

    def loop(dear, cheap, per_run):  # seconds per step before and after S1; per step and run after S1 (x10 before)
        def run(steps, runs):
            calls.append((steps, runs))
            front = min(steps, S1)
            clock[0] += front * (dear + 10 * per_run * runs) + (steps - front) * (cheap + per_run * runs)
        return run

    monkeypatch.setattr(R.time, "perf_counter", lambda: clock[0])
    rate = R.measure_loop_rate(loop(6e-3, 1e-4, 2e-5), 200)
    truth = S1 * (6e-3 + 10 * 2e-5 * 200) + (400 - S1) * (1e-4 + 2e-5 * 200)
    assert rate.seconds(400, 200) == pytest.approx(truth)
    assert rate.seconds(S1 // 2, 200) == pytest.approx(S1 // 2 * (6e-3 + 10 * 2e-5 * 200))
    # the mean cost per step of the front (the model before) would have said 3.6x more
    assert 400 * (6e-3 + 10 * 2e-5 * 200) > 3.5 * truth
    # each call took PILOT_LONG_CALL or more (0.31 s at 1 run): timed once, then again for twice the steps
    assert sorted(calls) == [(2, 1), (S1, 1), (S1, R.PILOT_RUNS), (2 * S1, 1), (2 * S1, R.PILOT_RUNS)]
    # a short pilot (a 4 ms front) is not timed again: its later steps cost the front's mean
    calls.clear()
    rate = R.measure_loop_rate(loop(2e-5, 1e-5, 1e-6), 200)
    assert all(steps <= S1 for steps, _ in calls) and calls.count((S1, 1)) == R.PILOT_REPEATS
    assert rate.seconds(400, 200) == pytest.approx(400 / S1 * rate.seconds(S1, 200))
