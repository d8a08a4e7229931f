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


def test_tiny_montecarlo():
    """The Monte Carlo pipeline on a tiny grid (the full study is ``examples/montecarlo.toml``)."""
    from dualopt.experiments.extensions import markdown_table, montecarlo_cells, run_montecarlo, summarise

    ctrls = {"str": ("str", {}, None), "dual-horizon N=2": ("dual-horizon", {"horizon": 2}, None)}
    cells = montecarlo_cells(plants=("eq3.37",), noise_levels=(0.0, 0.1), controllers=ctrls, runs=3, steps=30)
    assert len(cells) == 4
    # common random numbers: the seed depends on (plant, noise level) only
    assert cells[2]["config"]["seed"] == cells[3]["config"]["seed"] != cells[0]["config"]["seed"]
    res = run_montecarlo(cells)
    rows = summarise(res)
    assert [r["runs"] for r in rows] == [3, 3, 3, 3]
    assert all(0.0 <= r["divergence_rate"] <= 1.0 for r in rows)
    assert rows[0]["sse_std"] == pytest.approx(0.0, abs=1e-12)  # noise 0: the three runs are identical
    assert rows[2]["sse_std"] > 0
    assert "dual-horizon N=2" in markdown_table(rows)
    with pytest.raises(ConfigError):
        montecarlo_cells(noise_levels=(-1.0,))
