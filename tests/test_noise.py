"""Noisy plants and disturbances (section 8.2): seeded reproducibility, validation, a tiny Monte Carlo."""

from __future__ import annotations

import numpy as np
import pytest

from dualopt.errors import ConfigError
from dualopt.plants import DARMAPlant, StepDisturbance
from dualopt.registry import PLANTS, load_all
from dualopt.simulate import run_config

load_all()


def _cfg(controller="str", estimator="projection", **kw):
    base = {"plant": "eq3.37", "estimator": estimator, "controller": controller, "steps": 60, "runs": 3,
            "noise_std": 0.05, "seed": 7}
    base.update(kw)
    return base


@pytest.mark.parametrize("controller, estimator, opts", [("str", "projection", {}),
                                                         ("dual-projection", "projection", {}),
                                                         ("dual-horizon", "rls", {"horizon": 2})])
def test_fixed_seed_gives_identical_results(controller, estimator, opts):
    a = run_config(_cfg(controller, estimator, controller_options=opts))
    b = run_config(_cfg(controller, estimator, controller_options=opts))
    for name in ("y", "u", "theta_hat"):
        assert np.array_equal(a.series[name], b.series[name])
    c = run_config(_cfg(controller, estimator, controller_options=opts, seed=8))
    assert not np.array_equal(a.series["y"], c.series["y"])
    # the runs of a batch have different noise sequences
    assert not np.array_equal(a.series["y"][0], a.series["y"][1])


def test_noise_enters_the_output_equation():
    clean = run_config(_cfg(noise_std=0.0, runs=1))
    noisy = run_config(_cfg(noise_std=0.05, runs=1))
    assert not np.allclose(clean.series["y"], noisy.series["y"])
    # the plant's output equation (3.2) + w(k): with the same h, y differs by N(0, sigma^2) draws
    plant = PLANTS["eq3.37"](noise_std=0.3)
    h = np.ones((20000, 4))
    w = plant.output(5, h, np.random.default_rng(0)) - h @ plant.theta
    assert abs(w.mean()) < 0.01 and abs(w.std() - 0.3) < 0.01


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf"), "loud"])
def test_bad_noise_rejected(bad):
    with pytest.raises(ConfigError) as exc:
        run_config(_cfg(noise_std=bad))
    assert exc.value.field == "noise_std"
    with pytest.raises(ConfigError):
        DARMAPlant([2.0, -1.0], [1.0, 1.0], noise_std=bad)


def test_constant_and_step_disturbance():
    plant = DARMAPlant([0.5], [1.0], disturbance={"step": 0.7, "from_k": 10})
    assert isinstance(plant.disturbance, StepDisturbance)
    assert plant.disturbance_at(9) == 0.0 and plant.disturbance_at(10) == 0.7
    assert plant.config()["disturbance"] == {"step": 0.7, "from_k": 10}
    y = plant.open_loop(np.zeros(12))
    assert np.allclose(y[:9], 0.0) and y[9] == pytest.approx(0.7) and y[10] == pytest.approx(0.35 + 0.7)
    # from a config (TOML/JSON form), through the plant factory
    res = run_config(_cfg(noise_std=0.0, runs=1, steps=80,
                          plant_options={"disturbance": {"step": 0.5, "from_k": 40}}))
    assert res.config["resolved"]["plant"]["disturbance"] == {"step": 0.5, "from_k": 40}
    const = run_config(_cfg(noise_std=0.0, runs=1, plant_options={"disturbance": 0.2}))
    assert const.config["resolved"]["plant"]["disturbance"] == 0.2
    for bad in ({"step": 1.0}, {"step": float("nan"), "from_k": 3}, {"size": 1, "from_k": 2}):
        with pytest.raises(ConfigError) as exc:
            DARMAPlant([0.5], [1.0], disturbance=bad)
        assert "disturbance" in exc.value.field


def test_tiny_montecarlo_through_the_sweep(tmp_path):
    """The Monte Carlo (examples/montecarlo_*.toml through dualopt.sweep) on a tiny grid."""
    from dualopt.experiments.extensions import markdown_table, montecarlo_sweeps, run_montecarlo, summarise

    sweeps = montecarlo_sweeps(seeds=3, steps=30, noise_levels=[0.0, 0.1], controllers=["str", "dual-horizon N=5"])
    assert set(sweeps) == {"eq3.37", "eq5.19"}
    assert sweeps["eq5.19"]["grid"]["seed"] == [0, 1, 2]
    table = run_montecarlo({"eq3.37": sweeps["eq3.37"]}, tmp_path)
    assert len(table) == 12 and set(table["variant"]) == {"str", "dual-horizon N=5"}
    assert (tmp_path / "eq3.37" / "results.csv").exists()
    rows = summarise(table)
    assert [(r["noise_std"], r["controller"]) for r in rows] == [
        (0.0, "str"), (0.0, "dual-horizon N=5"), (0.1, "str"), (0.1, "dual-horizon N=5")]
    assert [r["runs"] for r in rows] == [3, 3, 3, 3]
    assert all(0.0 <= r["divergence_rate"] <= 1.0 and r["errors"] == 0 for r in rows)
    assert rows[0]["sse_std"] == pytest.approx(0.0, abs=1e-12)  # noise 0: the three runs are identical
    assert rows[2]["sse_std"] > 0 and rows[2]["sse_iqr"] > 0
    assert "dual-horizon N=5" in markdown_table(rows)
    # common random numbers: at one seed, str's run is the single run with that seed and noise level
    row = table[(table["variant"] == "str") & (table["noise_std"] == 0.1) & (table["seed"] == 2)].iloc[0]
    single = run_config({"plant": "eq3.37", "estimator": "projection", "controller": "str", "steps": 30,
                         "noise_std": 0.1, "seed": 2}).run(0)
    assert row["sum_sq_tracking_error"] == pytest.approx(single.metrics["sum_sq_tracking_error"], rel=1e-12)
    # a finished sweep directory is summarised again without simulating
    again = run_montecarlo({"eq3.37": sweeps["eq3.37"]}, tmp_path)
    assert again.attrs["seconds"] < 5 and summarise(again) == rows
    with pytest.raises(ConfigError) as exc:
        montecarlo_sweeps(noise_levels=(-1.0,))
    assert exc.value.field == "noise_std"
    with pytest.raises(ConfigError):
        montecarlo_sweeps(controllers=["no-such-law"])


def test_montecarlo_experiment_small(tmp_path):
    """ext-montecarlo is registered, runs short through the sweep and writes its table and box plot."""
    from dualopt.experiments import extension_ids, ordered_ids
    from dualopt.experiments.base import write_outcome
    from dualopt.registry import EXPERIMENTS

    assert "ext-montecarlo" in extension_ids() and "ext-montecarlo" not in ordered_ids()
    assert not any(i.startswith("ext-") for i in ordered_ids())  # reproduce --all: the thesis's figures only
    o = EXPERIMENTS["ext-montecarlo"].run(seeds=2, steps=25, noise_levels=[0.05],
                                          controllers=["str", "dual-projection", "dual-horizon N=5"],
                                          out_dir=str(tmp_path / "mc"))
    assert len(o.data["summary"]) == 6 and o.verdict.status in ("holds", "does not hold")
    assert "| eq5.19 | 0.05 | dual-horizon N=5 | 2 |" in o.data["report"]
    assert (tmp_path / "mc" / "eq5.19" / "results.csv").exists()
    j, png = write_outcome(o, tmp_path)
    assert j.exists() and png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("law", ["cautious", "padilla"])
def test_cautious_padilla_large_sse_on_519_is_the_startup_transient(law):
    """The pilot's large SSE of cautious/padilla on (5.19) is genuine (docs/extensions.md), not noise.

    Noise-free, P(0) = 100 I: the error is all in the start-up (k <= 60), the
    estimate converges, and the transient leaves an alternating input mode
    u(k) = -u(k-1) at the plant's zero z = -1 (B = 1 + q^-1) that y never
    sees and the unweighted laws never damp. With P(0) = I the transient is small.
    """
    r = run_config({"plant": "eq5.19", "estimator": "rls", "controller": law, "steps": 400, "runs": 1}).run(0)
    s = r.series
    e2 = (s["y"] - s["y_ref"]) ** 2
    assert e2.sum() > 300 and e2[s["k"] <= 60].sum() > 0.99 * e2.sum()
    assert np.linalg.norm(s["theta_hat"][-1] - s["theta_true"][-1]) < 1e-3
    u = s["u"][199:]
    assert np.sqrt(np.mean(((u[1:] - u[:-1]) / 2) ** 2)) > 10  # the hidden alternating mode
    assert np.sqrt(np.mean(((u[1:] + u[:-1]) / 2) ** 2)) < 1
    small = run_config({"plant": "eq5.19", "estimator": "rls", "estimator_options": {"P0": 1.0}, "controller": law,
                        "steps": 400, "runs": 1}).run(0)
    assert small.metrics["sum_sq_tracking_error"] < 0.5 * e2.sum()


def test_reproduce_all_is_thesis_only_and_extensions_flag(monkeypatch, capsys):
    """`reproduce --all` = thesis figures; `--extensions` = the ext-* entries (selection only, nothing run)."""
    from dualopt import reproduce as rp
    from dualopt.cli import main
    from dualopt.experiments import extension_ids, ordered_ids

    seen = []
    monkeypatch.setattr(rp, "reproduce", lambda ids, out, jobs=1, progress=False: seen.append(list(ids)) or [])
    assert main(["reproduce", "--all", "--out", "unused", "--no-progress"]) == 0
    assert main(["reproduce", "--extensions", "--out", "unused", "--no-progress"]) == 0
    assert main(["reproduce", "ext-horizon-eq3.37", "--out", "unused"]) == 0
    assert seen[0] == ordered_ids() and all(i.startswith("fig") for i in seen[0])
    assert seen[1] == extension_ids() == ["ext-horizon-eq3.37", "ext-horizon-eq5.19", "ext-horizon-eq6.36",
                                           "ext-horizon-eq6.36-gain", "ext-montecarlo", "ext-optimal-integrator"]
    assert seen[2] == ["ext-horizon-eq3.37"]
