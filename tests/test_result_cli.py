"""Result JSON round trip, plotting, and the CLI (list, simulate, errors)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from dualopt.cli import main
from dualopt.result import SimulationResult
from dualopt.simulate import run_config


def test_json_round_trip(tmp_path):
    res = run_config({"plant": "eq3.37", "controller": "str", "alpha": 0.1, "steps": 50}).run(0)
    path = tmp_path / "run.json"
    res.to_json(path)
    back = SimulationResult.from_json(path)
    assert back.series.keys() == res.series.keys()
    for k in res.series:
        np.testing.assert_array_equal(back.series[k], res.series[k])
    assert back.metrics == res.metrics
    d = json.loads(path.read_text())
    assert set(d) >= {"config", "series", "metrics", "events"}
    assert len(d["series"]["theta_hat"]) == 50 and len(d["series"]["theta_hat"][0]) == 4


def test_metrics_are_computed_from_series():
    res = run_config({"plant": "eq3.37", "controller": "str", "alpha": 0.1, "steps": 30}).run(0)
    s = res.series
    assert res.metrics["sum_sq_tracking_error"] == pytest.approx(np.sum((s["y"] - s["y_ref"]) ** 2))
    assert res.metrics["final_param_error"] == pytest.approx(np.linalg.norm(s["theta_hat"][-1] - s["theta_true"][-1]))


def test_thesis_defaults_for_3_37():
    res = run_config({"plant": "eq3.37", "controller": "str", "alpha": 0.1, "steps": 60}).run(0)
    assert res.config["resolved"]["theta0"] == [0.1, 0.1, 0.1, 0.1]
    # y*(k) of (3.40) for k = 1..steps
    np.testing.assert_array_equal(res["y_ref"], np.where((np.arange(1, 61) // 50) % 2 == 0, 1.0, -1.0))


def test_plot(tmp_path):
    res = run_config({"plant": "eq3.37", "controller": "str", "steps": 20}).run(0)
    res.plot(tmp_path / "a.png")
    assert (tmp_path / "a.png").stat().st_size > 1000


def test_cli_list(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for name in ["eq3.37", "projection", "rls", "str", "pole-placement"]:
        assert name in out


def test_cli_simulate_writes_json(tmp_path, capsys):
    out = tmp_path / "run.json"
    rc = main(["simulate", "--plant", "eq3.37", "--estimator", "projection", "--controller", "str",
               "--alpha", "0.1", "--steps", "40", "--out", str(out), "--plot", str(tmp_path / "run.png")])
    assert rc == 0
    d = json.loads(out.read_text())
    assert d["config"]["alpha"] == 0.1 and d["config"]["steps"] == 40
    assert len(d["series"]["y"]) == 40
    assert "sum_sq_tracking_error" in d["metrics"] and "final_param_error" in d["metrics"]
    assert (tmp_path / "run.png").exists()


@pytest.mark.parametrize("argv,needle", [
    (["simulate", "--plant", "nope"], "plant"),
    (["simulate", "--controller", "nope"], "controller"),
    (["simulate", "--estimator", "nope"], "estimator"),
    (["simulate", "--alpha", "-1"], "alpha"),
    (["simulate", "--theta0", "0.1,0.2"], "theta0"),
    (["simulate", "--steps", "0"], "steps"),
    (["simulate", "--estimator", "rls", "--P0", "-5"], "P0"),
    (["simulate", "--est-opt", "a=3", "--estimator", "modified-projection"], "a"),
    (["simulate", "--controller", "cautious"], "estimator"),
    (["simulate", "--opt", "bogus=1"], "bogus"),
    (["simulate", "--u-max", "0"], "u-max"),
    (["frobnicate"], "invalid choice"),
])
def test_cli_errors_exit_2_with_one_line(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and "Traceback" not in err


def test_cli_unwritable_out_exits_2_with_one_line(tmp_path, capsys):
    missing = tmp_path / "no-such-dir" / "run.json"
    assert main(["simulate", "--steps", "3", "--out", str(missing)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no-such-dir" in err and "Traceback" not in err


def test_cli_module_entry_point(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "dualopt", "simulate", "--plant", "bad"], capture_output=True,
                          text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().startswith("dualopt: error: plant")
