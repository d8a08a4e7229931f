"""Hostile input: every bad value is one ConfigError (CLI: one line, exit 2), nothing written or clobbered.

The cases run in-process (``dualopt.cli.main``) in an empty folder that also
holds one earlier result (``keep.json``): a refusal must leave the folder
exactly as it was.
"""

import json
import math
import os

import numpy as np
import pytest

from dualopt import atomic
from dualopt.cli import main
from dualopt.errors import ConfigError
from dualopt.problem import StepProblem
from dualopt.result import SimulationResult, compute_metrics
from dualopt.simulate import RunConfig, run_config, simulate

KEEP = '{"earlier": "result"}'


def snapshot(folder):
    return {p.relative_to(folder).as_posix(): (p.read_bytes() if p.is_file() else None)
            for p in sorted(folder.rglob("*"))}


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "keep.json").write_text(KEEP)
    (tmp_path / "adir").mkdir()
    (tmp_path / "bad.json").write_text('{"config": {}, "series": {"y": [1, 2')
    (tmp_path / "bad.toml").write_text("[grid]\nseed = [0\n")
    (tmp_path / "tiny.toml").write_text('[base]\nplant = "eq3.37"\ncontroller = "dual-projection"\nsteps = 5\n'
                                        "[grid]\nseed = [0, 1]\n")
    (tmp_path / "latin1.toml").write_bytes("a = 'caf\u00e9'\n".encode("latin-1"))  # not UTF-8
    (tmp_path / "latin1.csv").write_bytes("1.0\n\xe9\n".encode("latin-1"))
    ro = tmp_path / "readonly.json"
    ro.write_text(KEEP)
    ro.chmod(0o444)
    return tmp_path


def refused(argv, needle, folder, capsys):
    before = snapshot(folder)
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc == 2, (argv, out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("dualopt: error:"), err
    assert needle in lines[0], (needle, lines[0])
    assert snapshot(folder) == before, "a refused command wrote or changed files"
    return lines[0]


SIM = ["simulate", "--steps", "5"]
CLI_CASES = [
    # names and counts
    (SIM + ["--plant", "nope"], "plant"),
    (SIM + ["--controller", "nope"], "controller"),
    (SIM + ["--estimator", "nope"], "estimator"),
    (["simulate", "--steps", "0"], "steps"),
    (["simulate", "--steps", "-5"], "steps"),
    (["simulate", "--steps", "2.7"], "--steps"),
    (["simulate", "--steps", "1e9"], "--steps"),
    (["simulate", "--steps", "ten"], "--steps"),
    (["simulate", "--steps", "1000000000"], "--max-memory"),
    (["simulate", "--steps", "100000000", "--out", "big.json"], "--max-memory"),
    (SIM + ["--seed", "-1"], "seed"),
    (SIM + ["--seed", "x"], "--seed"),
    (SIM + ["--seed", "1.5"], "--seed"),
    # numbers
    (SIM + ["--noise-std", "-1"], "noise_std"),
    (SIM + ["--noise-std", "nan"], "noise_std"),
    (SIM + ["--noise-std", "inf"], "noise_std"),
    (SIM + ["--alpha", "-1"], "alpha"),
    (SIM + ["--alpha", "NaN"], "alpha"),
    (SIM + ["--alpha", "Infinity"], "alpha"),
    (SIM + ["--alpha", "[1, 2]"], "alpha"),
    (SIM + ["--alpha", "true"], "alpha"),
    (SIM + ["--alpha", "no-such-schedule"], "alpha"),
    (SIM + ["--controller", "dual-projection", "--lam", "-1"], "lam"),
    (SIM + ["--theta0", "0.1,0.2"], "theta0"),
    (SIM + ["--theta0", "a,b,c,d"], "theta0"),
    (SIM + ["--theta0", ""], "theta0"),
    (SIM + ["--theta0", "nan,0,0,0"], "theta0"),
    (SIM + ["--theta0", "inf,0,0,0"], "theta0"),
    (SIM + ["--estimator", "rls", "--P0", "-5"], "P0"),
    (SIM + ["--estimator", "rls", "--P0", "nan"], "P0"),
    (SIM + ["--P0", "10"], "P0"),
    (SIM + ["--u-max", "0"], "u-max"),
    (SIM + ["--u-max", "-1"], "u-max"),
    (SIM + ["--u-max", "nan"], "u-max"),
    (SIM + ["--reference", "nope"], "reference"),
    (SIM + ["--reference", "constant:abc"], "reference"),
    (SIM + ["--reference", "constant:nan"], "reference"),
    (SIM + ["--controller", "cautious"], "estimator"),
    # options
    (SIM + ["--opt", "bogus=1"], "bogus"),
    (SIM + ["--opt", "noequals"], "--opt"),
    (SIM + ["--opt", "=1"], "--opt"),
    (SIM + ["--est-opt", "a=3", "--estimator", "modified-projection"], "a"),
    (SIM + ["--est-opt", "bogus"], "--est-opt"),
    (SIM + ["--controller", "dual-projection", "--opt", "method=nope"], "method"),
    # the same setting twice, with different values
    (SIM + ["--alpha", "0.1", "--opt", "alpha=0.2"], "--alpha"),
    (SIM + ["--controller", "dual-projection", "--lam", "1", "--opt", "lam=2"], "--lam"),
    (SIM + ["--controller", "dual-projection", "--u-max", "1", "--opt", "u_max=2"], "--u-max"),
    (["simulate", "--steps", "10", "--steps", "20"], "--steps"),
    (SIM + ["--seed", "1", "--seed", "2"], "--seed"),
    (SIM + ["--plant", "eq3.37", "--plant", "eq3.38"], "--plant"),
    (SIM + ["--opt", "a=1", "--opt", "a=2"], "--opt"),
    (SIM + ["--out", "a.json", "--out", "b.json"], "--out"),
    # output paths, checked before the run
    (SIM + ["--plot", "r.xyz"], "--plot"),
    (SIM + ["--plot", "noext"], "--plot"),
    (SIM + ["--out", "x.json", "--plot", "x.json"], "--plot"),
    (SIM + ["--out", "x.png", "--plot", "x.png"], "--plot"),
    (SIM + ["--out", "keep.json", "--plot", "./keep.json"], "--plot"),
    (SIM + ["--out", "adir"], "--out"),
    (SIM + ["--out", "missing/x.json"], "--out"),
    (SIM + ["--plot", "missing/x.png"], "--plot"),
    (SIM + ["--out", "readonly.json"], "--out"),
    (SIM + ["--out", ""], "--out"),
    (SIM + ["--out", "keep.json", "--steps", "0"], "steps"),
    (SIM + ["--out", "keep.json", "--plot", "r.xyz"], "--plot"),
    (SIM + ["--out", "keep.json", "--plant", "nope"], "plant"),
    (SIM + ["--plant-a", "2,-1", "--plant-b", "0,0"], "plant.b"),
    (SIM + ["--plant", "latin1.toml"], "cannot read it"),  # files not in UTF-8, a folder for a file
    (SIM + ["--reference", "latin1.toml"], "cannot read it"),
    (SIM + ["--reference", "latin1.csv"], "reference"),
    (["sweep", "latin1.toml", "--out", "s"], "cannot read it"),  # the input never reaches the output
    (SIM + ["--plant-a", "2,nan", "--plant-b", "1,1"], "plant.a"),
    # memory option
    (SIM + ["--max-memory", "100B"], "--max-memory"),
    (SIM + ["--max-memory", "20x"], "--max-memory"),
    (SIM + ["--max-memory", "0"], "--max-memory"),
    (SIM + ["--max-time", "soon"], "--max-time"),
    (SIM + ["--max-time", "0"], "--max-time"),
    (SIM + ["--max-time", "5y"], "--max-time"),
    (SIM + ["--max-time", "-1m"], "--max-time"),
    # a long run measured on a pilot and refused before it starts (nothing written)
    (["simulate", "--controller", "str", "--engine", "numpy", "--steps", "300000", "--max-time", "1s",
      "--out", "long.json"], "--max-time"),
    (["crosscheck", "--lemmas", "--samples", "100000000", "--laws", "dual-projection", "--max-time", "1s",
      "--max-memory", "1T", "--out", "lemmas.json"], "--max-time"),
    (SIM + ["--max-memory", "-1G"], "--max-memory"),
    (SIM + ["--max-memory", "lots"], "--max-memory"),
    (SIM + ["--max-memory", "10T", "--max-memory", "5G"], "--max-memory"),
    # usage
    (["frobnicate"], "invalid choice"),
    ([], "required"),
    (SIM + ["--bogus-flag"], "unrecognized"),
    (SIM + ["extra"], "unrecognized"),
    (["list", "nothing"], "invalid choice"),
    # crosscheck
    (["crosscheck", "--lemmas", "--samples", "0"], "--samples"),
    (["crosscheck", "--lemmas", "--samples", "-3"], "--samples"),
    (["crosscheck", "--lemmas", "--samples", "100000000"], "--max-memory"),
    (["crosscheck", "--lemmas", "--samples", "10", "--laws", "nope"], "--laws"),
    (["crosscheck", "--lemmas", "--samples", "10", "--out", "missing/r.json"], "--out"),
    (["crosscheck", "--lemmas", "--samples", "10", "--out", "adir"], "--out"),
    (["crosscheck", "--steps", "5", "--solvers", "nope"], "nope"),
    (["crosscheck", "--steps", "5", "--u-max", "0"], "u-max"),
    (["crosscheck", "--steps", "0"], "steps"),
    # sweep
    (["sweep", "missing.toml", "--out", "s"], "sweep"),
    (["sweep", "bad.toml", "--out", "s"], "sweep"),
    (["sweep", "keep.json", "--out", "s"], "sweep"),
    (["sweep", "bad.toml", "--out", "keep.json"], "--out"),
    (["sweep", "bad.toml", "--out", "s", "--workers", "0"], "--workers"),
    (["sweep", "bad.toml", "--out", "s", "--executor", "nope"], "--executor"),
    # a valid sweep whose dask scheduler cannot be reached: refused before a pilot, a folder or a progress bar
    (["sweep", "tiny.toml", "--out", "s", "--executor", "dask", "--scheduler", "tcp://x:1"], "--scheduler"),
    (["sweep", "bad.toml"], "--out"),
    # reproduce
    (["reproduce", "nope", "--out", "r"], "nope"),
    (["reproduce", "--out", "r"], "ids"),
    (["reproduce", "fig3.8", "--out", "r", "--jobs", "0"], "--jobs"),
    (["reproduce", "fig3.8", "--out", "keep.json"], "--out"),
    (["reproduce", "fig3.8", "--out", "keep.json/sub"], "--out"),
    # bench
    (["bench", "--quick", "--cases", "missing.py", "--out", "b.json"], "cases"),
    (["bench", "--quick", "--out", "missing/b.json"], "--out"),
    (["bench", "--quick", "--out", "adir"], "--out"),
]


@pytest.mark.parametrize("argv, needle", CLI_CASES, ids=[" ".join(a) or "(none)" for a, _ in CLI_CASES])
def test_cli_refuses_with_one_line_and_writes_nothing(argv, needle, workdir, capsys):
    if "readonly.json" in argv and os.geteuid() == 0:
        pytest.skip("root writes read-only files")
    refused(argv, needle, workdir, capsys)


def test_refusal_keeps_an_earlier_result(workdir, capsys):
    refused(SIM + ["--out", "keep.json", "--theta0", "x"], "theta0", workdir, capsys)
    assert (workdir / "keep.json").read_text() == KEEP


# ------------------------------------------------------------------ API
API_CASES = [
    ({"steps": float("inf")}, "steps"),
    ({"steps": float("nan")}, "steps"),
    ({"steps": 2.7}, "steps"),
    ({"steps": -1}, "steps"),
    ({"steps": 0}, "steps"),
    ({"steps": "10"}, "steps"),
    ({"steps": True}, "steps"),
    ({"steps": None}, "steps"),
    ({"steps": [10]}, "steps"),
    ({"steps": 10 ** 12}, "--max-memory"),
    ({"runs": float("nan")}, "runs"),
    ({"runs": 0}, "runs"),
    ({"runs": 2.5}, "runs"),
    ({"runs": "a"}, "runs"),
    ({"runs": 10 ** 9, "steps": 1000}, "--max-memory"),
    ({"seed": -1}, "seed"),
    ({"seed": 1.5}, "seed"),
    ({"seed": "x"}, "seed"),
    ({"seed": [1, -1], "runs": 2}, "seed"),
    ({"seed": [1, 2], "runs": 3}, "seed"),
    ({"seed": True}, "seed"),
    ({"theta0": "abcd"}, "theta0"),
    ({"theta0": [float("nan"), 0, 0, 0]}, "theta0"),
    ({"theta0": [[1, 2], [3]]}, "theta0"),
    ({"theta0": {"a": 1}}, "theta0"),
    ({"theta0": [0.1, 0.1]}, "theta0"),
    ({"theta0": [0.1] * 5}, "theta0"),
    ({"controller_options": [1, 2]}, "controller_options"),
    ({"controller_options": "x"}, "controller_options"),
    ({"controller_options": None}, "controller_options"),
    ({"controller_options": {1: 2}}, "controller_options"),
    ({"estimator_options": [1]}, "estimator_options"),
    ({"plant_options": 5}, "plant_options"),
    ({"plant": 5}, "plant"),
    ({"plant": None}, "plant"),
    ({"controller": ["str"]}, "controller"),
    ({"estimator": 1.0}, "estimator"),
    ({"noise_std": -1}, "noise_std"),
    ({"noise_std": float("nan")}, "noise_std"),
    ({"noise_std": "x"}, "noise_std"),
    ({"diverge_limit": 0}, "diverge_limit"),
    ({"diverge_limit": -1}, "diverge_limit"),
    ({"diverge_limit": float("nan")}, "diverge_limit"),
    ({"diverge_limit": "x"}, "diverge_limit"),
    ({"alpha": float("nan")}, "alpha"),
    ({"alpha": float("inf")}, "alpha"),
    ({"alpha": [1]}, "alpha"),
    ({"alpha": True}, "alpha"),
    ({"alpha": -1}, "alpha"),
    ({"alpha": 0.1, "controller_options": {"alpha": 0.2}}, "alpha"),
    ({"controller": "dual-projection", "lam": -1}, "lam"),
    ({"estimator": "rls", "P0": -1}, "P0"),
    ({"estimator": "rls", "P0": "x"}, "P0"),
    ({"y_init": "x"}, "y_init"),
    ({"y_init": [float("nan")]}, "y_init"),
    ({"u_init": [[1], [2, 3]]}, "u_init"),
    ({"y_init": [0.0] * 50}, "y_init"),
    ({"reference": "nope"}, "reference"),
    ({"reference": {"name": "nope"}}, "reference"),
    ({"reference": object()}, "reference"),
    ({"engine": "nope"}, "engine"),
    ({"engine": 5}, "engine"),
    ({"alpah": 0.1}, "alpah"),
]


@pytest.mark.parametrize("cfg, field", API_CASES, ids=[repr(c).split(" at 0x")[0][:60] for c, _ in API_CASES])
def test_run_config_raises_config_error_naming_the_field(cfg, field):
    with pytest.raises(ConfigError) as info:
        run_config({"steps": 5, **cfg})
    assert field in info.value.field or field in str(info.value), str(info.value)
    assert len(str(info.value).splitlines()) == 1


@pytest.mark.parametrize("kwargs, field", [
    ({"steps": float("inf")}, "steps"),
    ({"steps": 2.5}, "steps"),
    ({"runs": float("nan")}, "runs"),
    ({"runs": -2}, "runs"),
    ({"theta0": "abcd"}, "theta0"),
    ({"theta0": [[0.1] * 4] * 3, "runs": 2}, "theta0"),
    ({"diverge_limit": 0.0}, "diverge_limit"),
    ({"y_init": [[1.0], [2.0, 3.0]]}, "y_init"),
])
def test_simulate_raises_config_error_naming_the_field(kwargs, field):
    plant, est, ctrl, kw = RunConfig(steps=5).build()
    kw.update(kwargs)
    with pytest.raises(ConfigError) as info:
        simulate(plant, est, ctrl, **kw)
    assert info.value.field == field


def test_whole_float_counts_are_accepted():
    assert run_config({"steps": 5.0, "runs": 2.0}).series["y"].shape == (2, 5)


# ------------------------------------------------------------------ loaders
GOOD_RESULT = None


def good_result_dict():
    global GOOD_RESULT
    if GOOD_RESULT is None:
        GOOD_RESULT = json.loads(run_config({"steps": 4}).run(0).to_json())
    return json.loads(json.dumps(GOOD_RESULT))


RESULT_FILES = [
    ("missing", None),
    ("empty", ""),
    ("truncated", lambda d: json.dumps(d)[:-40]),
    ("not json", "hello"),
    ("binary", b"\xff\xfe\x00\x01"),
    ("array", "[1, 2, 3]"),
    ("number", "3"),
    ("no series", lambda d: json.dumps({"config": {}})),
    ("no config", lambda d: json.dumps({"series": {}})),
    ("series list", lambda d: json.dumps({**d, "series": [1, 2]})),
    ("config list", lambda d: json.dumps({**d, "config": [1]})),
    ("ragged series", lambda d: json.dumps({**d, "series": {**d["series"], "theta_hat": [[1, 2], [3]]}})),
    ("text series", lambda d: json.dumps({**d, "series": {**d["series"], "y": ["a", "b"]}})),
    ("events object", lambda d: json.dumps({**d, "events": {"k": 1}})),
    ("event fields", lambda d: json.dumps({**d, "events": [{"k": 1, "bogus": 2}]})),
    ("NaN token", lambda d: json.dumps(d).replace('"steps": 4', '"steps": NaN', 1)[:-3]),
]


@pytest.mark.parametrize("name, content", RESULT_FILES, ids=[n for n, _ in RESULT_FILES])
def test_from_json_names_the_file(tmp_path, name, content):
    path = tmp_path / "r.json"
    if callable(content):
        content = content(good_result_dict())
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:
        path.write_text(content)
    with pytest.raises(ConfigError) as info:
        SimulationResult.from_json(path)
    assert str(path) in str(info.value)


def test_from_json_of_a_folder_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError):
        SimulationResult.from_json(tmp_path)


def pinned_problem():
    from pathlib import Path

    return json.loads((Path(__file__).parent / "pinned" / "lemma1_projection_uc_zero.json").read_text())


def problem_dict():
    d = pinned_problem()
    return d.get("problem", d)


PROBLEM_CASES = [
    ("cost", "builtins:print"),
    ("cost", "os:system"),
    ("dcost", "subprocess:run"),
    ("d2cost", "builtins:eval"),
    ("cost", "dualopt._generated.dual_ls:__import__"),
    ("cost", "dualopt._generated..dual_ls:cost"),
    ("cost", "dualopt._generated.dual_ls.os:system"),
    ("cost", "dualopt._generated.no_such_module:cost"),
    ("cost", "dualopt._generated.dual_ls:no_such_function"),
    ("cost", "dualopt._generated.dual_ls:np"),
    ("cost", "dualopt.cli:main"),
    ("cost", 5),
    ("cost", None),
    ("params", [1, 2]),
    ("params", {}),
    ("quintic", "abc"),
    ("quintic", [[1, 2], [3]]),
    ("bounds", 5),
    ("k", "x"),
    ("law", None),
]


@pytest.mark.parametrize("key, value", PROBLEM_CASES, ids=[f"{k}={v!r}" for k, v in PROBLEM_CASES])
def test_step_problem_from_dict_refuses_foreign_code_and_bad_fields(key, value, capsys):
    d = problem_dict()
    if value is None and key == "law":
        del d["law"]
    else:
        d[key] = value
    with pytest.raises(ConfigError) as info:
        StepProblem.from_dict(d)
    assert info.value.field.startswith("problem")
    assert capsys.readouterr().out == ""  # nothing was called (builtins:print would print)


def test_step_problem_from_dict_still_reads_pinned_problems():
    p = StepProblem.from_dict(problem_dict())
    assert np.all(np.isfinite(p.dV(np.zeros(p.R))))


def test_step_problem_from_dict_of_a_non_dict():
    with pytest.raises(ConfigError):
        StepProblem.from_dict([1, 2])


# ------------------------------------------------------------------ strict output
def test_run_stopped_at_step_0_reports_missing_metrics_as_null(tmp_path):
    res = run_config({"steps": 5, "diverge_limit": 1e-12}).run(0)
    m = res.metrics
    assert m["steps"] == 0 and m["stopped"]
    assert all(math.isnan(m[k]) for k in ("sum_sq_tracking_error", "max_abs_u", "final_param_error"))
    text = res.to_json(tmp_path / "r.json")
    doc = json.loads(text, parse_constant=lambda tok: pytest.fail(f"non-strict token {tok}"))
    assert doc["metrics"]["sum_sq_tracking_error"] is None


def test_cli_summary_and_result_json_are_strict(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    # a run stopped at its first step: its metrics are NaN in memory, null in every JSON
    real = RunConfig.build

    def tiny_limit(self):
        plant, est, ctrl, kw = real(self)
        return plant, est, ctrl, {**kw, "diverge_limit": 1e-12}

    monkeypatch.setattr(RunConfig, "build", tiny_limit)
    assert main(["simulate", "--steps", "5", "--out", "r.json"]) == 0
    out = capsys.readouterr().out.strip()
    strict = {"parse_constant": lambda tok: pytest.fail(f"non-strict token {tok}")}
    summary = json.loads(out, **strict)
    assert summary["steps"] == 0 and summary["sum_sq_tracking_error"] is None and summary["stopped"]
    assert json.loads((tmp_path / "r.json").read_text(), **strict)["metrics"]["max_abs_u"] is None


def test_numpy_nan_is_null_in_json():
    assert atomic.json_text({"a": np.float64("nan"), "b": np.array([np.inf, 1.0])}) == '{"a": null, "b": ["inf", 1.0]}'


def test_compute_metrics_of_no_steps_is_missing():
    empty = {k: np.zeros((0,)) for k in ("y", "y_ref", "u")}
    empty.update(theta_hat=np.zeros((0, 2)), theta_true=np.zeros((0, 2)))
    m = compute_metrics(empty)
    assert m["steps"] == 0 and all(math.isnan(v) for k, v in m.items() if k != "steps")


# ------------------------------------------------------------------ atomic writes
def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "r.json"
    path.write_text(KEEP)
    with pytest.raises(RuntimeError), atomic.atomic_open(path) as fh:
        fh.write("partial")
        raise RuntimeError("disk full, say")
    assert path.read_text() == KEEP
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]


def test_a_figure_that_fails_to_draw_keeps_the_old_file(tmp_path):
    path = tmp_path / "f.png"
    path.write_bytes(b"old")
    with pytest.raises(ValueError), atomic.temp_path(path):
        raise ValueError("plot failed")
    assert path.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["f.png"]


def test_experiment_figure_functions_write_atomically(tmp_path, monkeypatch):
    """figstyle.finish (every chapter figure) called directly, not through write_outcome: a save that
    fails leaves the old figure and no temporary; a good one lands in the format of the extension."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dualopt.experiments import figstyle

    path = tmp_path / "fig.svg"
    path.write_bytes(b"old")
    real_replace = os.replace

    def fail(src, dst):
        raise OSError("disk full, say")

    monkeypatch.setattr(atomic.os, "replace", fail)
    fig, ax = plt.subplots()
    ax.plot([0, 1])
    with pytest.raises(OSError):
        figstyle.finish(fig, path, "title")
    assert path.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["fig.svg"]
    monkeypatch.setattr(atomic.os, "replace", real_replace)
    fig, ax = plt.subplots()
    figstyle.finish(fig, path)
    assert path.read_text().lstrip().startswith("<?xml") and [p.name for p in tmp_path.iterdir()] == ["fig.svg"]


def _dead_pid() -> int:
    import subprocess
    import sys

    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_a_write_removes_only_temporaries_of_dead_writers_of_the_same_file(tmp_path):
    """Temporaries a killed writer left are removed by the next write of that file, and nothing else:
    a live writer's (this process, pid 1), another host's, an old-format one, another file's all stay."""
    dest = tmp_path / "r.json"
    host = atomic._host_tag()
    other_host = "000000" if host != "000000" else "111111"
    dead = _dead_pid()
    names = {
        f".r.json.{dead}-{host}.abcd_123.tmp.json": False,  # removed: this host, writer gone
        f".r.json.{os.getpid()}-{host}.abcd_124.tmp.json": True,  # a live writer (this process)
        f".r.json.1-{host}.abcd_125.tmp.json": True,  # pid 1 is alive (not ours to signal)
        f".r.json.{dead}-{other_host}.abcd_126.tmp.json": True,  # another host sharing the folder
        ".r.json.abcd_127.tmp.json": True,  # old format: the writer cannot be told
        f".s.json.{dead}-{host}.abcd_128.tmp.json": True,  # another destination's
        f".r.json.{dead}-{host}.abcd_129.tmp.csv": True,  # another extension: not a temporary of r.json
    }
    for n in names:
        (tmp_path / n).write_text("partial")
    atomic.write_json(dest, {"a": 1})
    kept = {p.name for p in tmp_path.iterdir()}
    assert kept == {"r.json"} | {n for n, keep in names.items() if keep}
    assert json.loads(dest.read_text()) == {"a": 1}


def test_temporaries_name_their_writer(tmp_path):
    seen = []
    with atomic.temp_path(tmp_path / "f.png") as tmp:
        tmp.write_bytes(b"x")
        seen.append(tmp.name)
    assert seen[0].startswith(f".f.png.{os.getpid()}-{atomic._host_tag()}.") and seen[0].endswith(".tmp.png")
    assert atomic.stale_temporaries(tmp_path) == []  # and the sweep's pattern still recognises the name
    (tmp_path / seen[0]).write_bytes(b"x")
    assert [p.name for p in atomic.stale_temporaries(tmp_path)] == [seen[0]]


# ------------------------------------------------------------------ time estimates
@pytest.mark.parametrize("text, seconds", [("90", 90), ("90s", 90), ("1.5m", 90), ("2h", 7200), ("1d", 86400),
                                           (30, 30)])
def test_durations(text, seconds):
    from dualopt.resources import parse_duration

    assert parse_duration(text) == seconds


def test_pilot_fits_the_batched_cost_and_the_estimate_is_printed_or_refused(monkeypatch, capsys):
    """The pilot recovers steps x (a + b x runs) from its timings (a fake clock: no timing in tests);
    an estimate over --max-time is refused naming the option, the estimate and the value that lifts it."""
    import io

    from dualopt import resources as R

    clock = [0.0]
    a, b = 2e-4, 3e-6  # seconds per step, per step and run
    monkeypatch.setattr(R.time, "perf_counter", lambda: clock[0])

    def run(steps, runs):
        clock[0] += steps * (a + b * runs)

    rate = R.measure_loop_rate(run, 1000)
    assert rate.per_step == pytest.approx(a) and rate.per_step_run == pytest.approx(b)
    assert rate.seconds(10_000, 1000) == pytest.approx(10_000 * (a + b * 1000))  # 32 s
    err = io.StringIO()
    R.check_time(32.0, "the work", rate.how, "steps", file=err)
    assert "about 32 s" in err.getvalue() and "--max-time" in err.getvalue()
    err = io.StringIO()
    R.check_time(3.0, "the work", rate.how, "steps", file=err)
    assert err.getvalue() == ""  # short work: nothing printed
    with R.max_time("10s"), pytest.raises(R.ResourceError) as info:
        R.check_time(32.0, "the work", rate.how, "steps", file=err)
    assert info.value.field == "--max-time"
    assert "about 32 s" in str(info.value) and "--max-time 64s" in str(info.value) and "pilot" in str(info.value)
    monkeypatch.setenv(R.TIME_ENV, "1m")
    assert R.time_limit() == (60.0, R.TIME_ENV)


def test_loop_rate_without_and_with_a_front():
    from dualopt import resources as R

    flat = R.LoopRate(2.0, 0.5, "fixed")  # no front: steps x (2 + 0.5 runs), also for no steps at all
    assert (flat.seconds(0, 4), flat.seconds(3, 4)) == (0.0, 12.0)
    dear = R.LoopRate(1.0, 0.0, "fixed", front_steps=10, front=50.0, front_run=5.0)  # 50 + 5 runs for 10 steps
    assert (dear.seconds(0, 2), dear.seconds(5, 2), dear.seconds(10, 2), dear.seconds(14, 2)) == (0.0, 30.0, 60.0, 64.0)


def test_small_runs_pay_no_pilot(monkeypatch):
    from dualopt import resources as R

    calls = []
    monkeypatch.setattr(R, "measure_loop_rate", lambda run, runs: calls.append(runs))
    assert R.check_loop_time(RunConfig(steps=1000, runs=10)) is None and calls == []


def test_the_lemma_cross_check_is_timed_on_a_pilot_and_refused_past_max_time(monkeypatch):
    """A fake clock (no timing in tests): each law's pilot costs 0.01 s + 1e-5 s per problem; dual-ls
    counts twice (its printed-bounds mode). Small work with no limit pays no pilot."""
    import time

    from dualopt import crosscheck_lemmas as L
    from dualopt import resources as R

    clock = [0.0]
    calls = []
    monkeypatch.setattr(time, "perf_counter", lambda: clock[0])

    def fake_check_law(law, n, rng, keep=20):
        calls.append((law, n))
        clock[0] += 0.01 + 1e-5 * n

    monkeypatch.setattr(L, "check_law", fake_check_law)
    assert L.check_lemma_time(1000, list(L.LAWS)) is None and calls == []
    with R.max_time("1h"), R.max_memory("1T"), pytest.raises(R.ResourceError) as info:
        L.lemma_crosscheck(10 ** 8, laws=list(L.LAWS))
    expected = 4 * (0.01 + 1e-5 * 10 ** 8)  # three laws, dual-ls twice: 4000 s
    assert info.value.field == "--max-time" and "about 67 min" in str(info.value), str(info.value)
    with open(os.devnull, "w") as quiet:
        assert L.check_lemma_time(10 ** 8, list(L.LAWS), file=quiet) == pytest.approx(expected)
    assert {law for law, _ in calls} == set(L.LAWS) and all(n in (8, *L.LEMMA_PILOT_SAMPLES) for _, n in calls)


def test_atomic_writes_keep_the_usual_file_mode(tmp_path):
    path = atomic.write_text(tmp_path / "a.txt", "x")
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask


def test_plot_written_atomically_in_the_asked_format(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", "--steps", "5", "--plot", "f.svg", "--out", "r.json"]) == 0
    assert (tmp_path / "f.svg").read_text().lstrip().startswith("<?xml")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.svg", "r.json"]


@pytest.mark.parametrize("doc", [None, [1, 2], "steps=5"], ids=["none", "list", "text"])
def test_run_config_of_a_non_table_is_a_config_error(doc):
    with pytest.raises(ConfigError):
        run_config(doc)
