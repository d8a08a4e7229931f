"""The top-level API (lazy), the lean core's extras, and data out (pandas, xarray, Parquet, integer k)."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

import dualopt as do
from dualopt.cli import main
from dualopt.extras import EXTRAS, MissingDependency, require

ROOT = Path(__file__).resolve().parent.parent


def test_import_is_lazy_and_names_resolve():
    code = ("import sys, dualopt; print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('numpy', 'scipy', 'matplotlib') or m.startswith('dualopt.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]"
    for name in do._LAZY:
        assert name in dir(do)
        assert getattr(do, name) is not None
    from dualopt.simulate import RunConfig, run_config, simulate

    assert do.simulate is simulate and do.run_config is run_config and do.RunConfig is RunConfig
    assert do.ConfigError is __import__("dualopt.errors").errors.ConfigError
    assert do.plants.from_system is do.from_system
    with pytest.raises(AttributeError):
        do.no_such_name  # noqa: B018


def test_simulate_attribute_stays_the_function_after_the_submodule_import():
    code = ("import dualopt as do; import dualopt.simulate; from dualopt.simulate import run_config; "
            "print(callable(do.simulate) and do.simulate.__name__ == 'simulate')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "True"


def test_list_names():
    names = do.list_names()
    assert "eq3.37" in names["plants"] and "dual-projection" in names["controllers"]
    assert do.list_names("schedules")[0] == "constant"
    with pytest.raises(do.ConfigError):
        do.list_names("nope")


def test_run_config_documents_every_key():
    import re

    documented = set()
    for names in re.findall(r"^    (\w+(?:, \w+)*) :", do.RunConfig.__doc__, flags=re.M):
        documented |= set(names.split(", "))
    assert documented == set(do.RunConfig.__dataclass_fields__)


def test_core_dependencies_and_extras():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    core = sorted(d.split(">")[0].split("=")[0].split("[")[0] for d in meta["dependencies"])
    assert core == ["matplotlib", "numpy", "scipy", "tqdm"]
    extras = meta["optional-dependencies"]
    assert set(EXTRAS) <= set(extras)  # every extra a message names exists
    assert "nbconvert" in " ".join(extras["notebooks"])
    assert set(EXTRAS) - {"docs"} <= set(extras["all"][0].split("[")[1].rstrip("]").split(","))
    assert "all" in extras["test"][-1]


def test_missing_extra_is_one_line(monkeypatch, tmp_path, capsys):
    with pytest.raises(MissingDependency, match=r"pip install 'dualopt\[data\]'"):
        require("no_such_package_for_dualopt", "data")
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas now fails as if not installed
    with pytest.raises(MissingDependency, match=r"dualopt\[data\]"):
        do.run_config({"steps": 3}).run(0).to_pandas()
    assert main(["sweep", str(ROOT / "examples" / "sweep_quick.toml"), "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install 'dualopt[sweep]'" in err


def test_k_is_an_integer_everywhere(tmp_path):
    batch = do.run_config({"steps": 5, "runs": 2})
    assert batch.series["k"].dtype == np.int64
    res = batch.run(1)
    assert res.series["k"].tolist() == [1, 2, 3, 4, 5]
    res.to_json(tmp_path / "r.json")
    assert do.SimulationResult.from_json(tmp_path / "r.json").series["k"].dtype == np.int64
    assert json.loads(res.to_json())["series"]["k"] == [1, 2, 3, 4, 5]


def test_to_pandas_wide_and_long():
    pytest.importorskip("pandas")
    res = do.run_config({"plant": "eq3.37", "controller": "str", "steps": 20}).run(0)
    wide = res.to_pandas()
    assert wide.index.name == "k" and wide.index.tolist() == list(range(1, 21))
    np.testing.assert_array_equal(wide["y"].to_numpy(), res.series["y"])
    np.testing.assert_array_equal(wide["theta_hat[b1]"].to_numpy(), res.series["theta_hat"][:, 2])
    long = res.to_pandas("long")
    assert list(long.columns) == ["k", "series", "value"]
    u = long[long["series"] == "u"]
    np.testing.assert_array_equal(u["value"].to_numpy(), res.series["u"])
    assert len(long) == wide.size
    assert wide.attrs["config"]["plant"] == "eq3.37"
    with pytest.raises(ValueError):
        res.to_pandas("tall")


def test_to_xarray_dims_nan_after_stop_and_attrs():
    pytest.importorskip("xarray")
    batch = do.run_config({"plant": {"a": [1.5], "b": [1.0]}, "controller": "str", "alpha": 0.0, "steps": 30,
                           "runs": 2, "theta0": [[1.5, 1.0], [1.5, -1e-3]], "diverge_limit": 50.0})
    ds = batch.to_xarray()
    assert dict(ds.sizes) == {"run": 2, "k": 30, "param": 2}
    assert ds["theta_hat"].dims == ("run", "k", "param") and list(ds["param"].values) == ["a1", "b1"]
    assert ds["k"].dtype == np.int64
    stop = batch.stop_index
    assert stop[0] == 30 and stop[1] < 30  # the second run's wrong-sign b1 makes it diverge
    assert np.isnan(ds["y"].values[1, stop[1]:]).all() and np.isfinite(ds["y"].values[0]).all()
    np.testing.assert_array_equal(ds["y"].values[0], batch.series["y"][0])
    assert json.loads(ds.attrs["plant"]) == {"a": [1.5], "b": [1.0]} and ds.attrs["steps"] == 30


def test_sweep_table_also_parquet(tmp_path):
    pd = pytest.importorskip("pandas")
    pytest.importorskip("pyarrow")
    from dualopt.sweep import run_sweep

    doc = {"base": {"controller": "str", "steps": 20}, "grid": {"alpha": [0.1, 1.0], "seed": [0, 1]}}
    table = run_sweep(doc, tmp_path, progress=False, heatmap=False)
    parquet = pd.read_parquet(tmp_path / "results.parquet")
    pd.testing.assert_frame_equal(parquet, table, check_dtype=False)
    assert parquet["run"].dtype == np.int64
