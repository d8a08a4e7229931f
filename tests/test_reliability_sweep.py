"""Sweep folders under faults: exclusive while running, verified on resume, failures never recorded as finished.

In-process (cheap): a held folder refuses a second sweep; a damaged chunk is
recomputed and reported; a chunk lost to the machine is not recorded and a
rerun completes it; sizes are refused before planning. A hypothesis state
machine interleaves starts, interruptions, damage and resumes.
"""

import json

import pandas as pd
import pytest
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, rule

from dualopt import sweep as sweep_mod
from dualopt.cli import main
from dualopt.errors import ConfigError

TINY = {"base": {"plant": "eq3.37", "controller": "dual-projection", "steps": 20, "noise_std": 0.05},
        "grid": {"alpha": [0.1, 1.0], "seed": [0, 1, 2]}, "sweep": {"chunk_size": 2}}
TOML = """
[base]
plant = "eq3.37"
controller = "dual-projection"
steps = 20
noise_std = 0.05
[grid]
alpha = [0.1, 1.0]
seed = [0, 1, 2]
[sweep]
chunk_size = 2
"""


def snapshot(folder):
    return {p.relative_to(folder).as_posix(): (p.read_bytes() if p.is_file() else None)
            for p in sorted(folder.rglob("*"))}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The table of TINY, run once, uninterrupted."""
    return sweep_mod.run_sweep(TINY, tmp_path_factory.mktemp("ref"), progress=False, heatmap=False)


def run_cli(tmp_path, capsys, out="out"):
    path = tmp_path / "s.toml"
    path.write_text(TOML)
    rc = main(["sweep", str(path), "--out", str(tmp_path / out), "--no-progress"])
    o, e = capsys.readouterr()
    return rc, o, e


def read_table(folder):
    return sweep_mod._read_csv(folder / "results.csv")


def test_a_folder_held_by_a_running_sweep_refuses_a_second_one(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    with sweep_mod.exclusive_folder(out):
        before = snapshot(out)
        rc, _, err = run_cli(tmp_path, capsys)
        assert snapshot(out) == before
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "in use by another sweep" in err, err
    # released: the same command now runs
    rc, out_line, _ = run_cli(tmp_path, capsys)
    assert rc == 0 and json.loads(out_line)["runs"] == 6


def _edit_table(csv, man):
    text = csv.read_text()
    csv.write_text(text.replace("0.", "9.", 1))


def _edit_manifest(man, key, value):
    try:
        doc = json.loads(man.read_text())
    except ValueError:  # already damaged
        doc = {}
    man.write_text(json.dumps({**doc, key: value}))


def _drop_a_row(csv, man):
    csv.write_text("\n".join(csv.read_text().splitlines()[:-1]) + "\n")


DAMAGE = {
    "edited table": _edit_table,
    "dropped row": _drop_a_row,
    "emptied table": lambda csv, man: csv.write_text(""),
    "deleted table": lambda csv, man: csv.unlink(),
    "garbage manifest": lambda csv, man: man.write_text("{not json"),
    "manifest of another sweep": lambda csv, man: _edit_manifest(man, "sweep", "0" * 16),
    "manifest of other runs": lambda csv, man: _edit_manifest(man, "runs", [0, 1]),
}


@pytest.mark.parametrize("how", list(DAMAGE))
def test_a_damaged_chunk_is_recomputed_and_reported(tmp_path, capsys, reference, how):
    assert run_cli(tmp_path, capsys)[0] == 0
    chunks = tmp_path / "out" / "chunks"
    DAMAGE[how](chunks / "chunk-000001.csv", chunks / "chunk-000001.json")
    rc, out, err = run_cli(tmp_path, capsys)
    summary = json.loads(out)
    assert rc == 0 and summary["runs"] == 6 and summary["damaged_chunks"] == 1, (out, err)
    assert "chunk 1 on disk was damaged" in err
    pd.testing.assert_frame_equal(read_table(tmp_path / "out"), reference, check_exact=True)


def test_a_chunk_without_manifest_is_rerun_quietly(tmp_path, capsys, reference):
    assert run_cli(tmp_path, capsys)[0] == 0
    (tmp_path / "out" / "chunks" / "chunk-000002.json").unlink()  # killed between table and manifest
    rc, out, err = run_cli(tmp_path, capsys)
    assert rc == 0 and json.loads(out)["damaged_chunks"] == 0 and err == ""
    pd.testing.assert_frame_equal(read_table(tmp_path / "out"), reference, check_exact=True)


@pytest.mark.parametrize("exc", [MemoryError("no room"), OSError("disk gone")])
def test_a_chunk_lost_to_the_machine_is_not_recorded_and_a_rerun_finishes(tmp_path, capsys, monkeypatch,
                                                                          reference, exc):
    real = sweep_mod._run_chunk

    def flaky(task):
        if task["chunk"] == 1:
            raise exc
        return real(task)

    monkeypatch.setattr(sweep_mod, "_run_chunk", flaky)
    rc, out, err = run_cli(tmp_path, capsys)
    assert rc == 1 and json.loads(out)["lost_chunks"] == 1 and json.loads(out)["runs"] == 4
    assert "chunk 1 lost" in err and type(exc).__name__ in err
    assert not (tmp_path / "out" / "chunks" / "chunk-000001.json").exists()
    monkeypatch.setattr(sweep_mod, "_run_chunk", real)
    rc, out, _ = run_cli(tmp_path, capsys)
    assert rc == 0 and json.loads(out)["lost_chunks"] == 0
    pd.testing.assert_frame_equal(read_table(tmp_path / "out"), reference, check_exact=True)


def test_an_error_of_the_configuration_is_recorded_in_the_rows(tmp_path, monkeypatch):
    real = sweep_mod._run_chunk

    def failing_loop(task):  # a loop that raises inside simulate: the rows carry the error
        return real({**task, "config": {**task["config"], "controller_options": {"bogus": 1}}})

    monkeypatch.setattr(sweep_mod, "_run_chunk", failing_loop)
    table = sweep_mod.run_sweep(TINY, tmp_path / "out", progress=False, heatmap=False)
    assert len(table) == 6 and table["error"].str.contains("bogus").all() and not table.attrs["failed"]


@pytest.mark.parametrize("grid, needle", [
    ({"seed": {"range": [0, 10 ** 9]}}, "sweep grid"),
    ({"seed": {"range": [0, 10 ** 5]}, "alpha": {"linspace": [0.1, 1, 10 ** 5]}}, "sweep grid"),
    ({"alpha": {"logspace": [-2, 1, 10 ** 6]}, "lam": {"linspace": [0.1, 1, 10 ** 6]}}, "sweep grid"),
])
def test_a_huge_grid_is_refused_before_it_is_expanded(tmp_path, grid, needle, monkeypatch):
    """Counted, not planned (planning 1e9 runs took minutes): no axis is expanded before the refusal (a fact
    about the order of the work, checked as such, not as a time)."""
    def expand(*a):
        raise AssertionError("an axis was expanded before the grid's size was checked")

    monkeypatch.setattr(sweep_mod, "_expand", expand)
    with pytest.raises(ConfigError) as info:
        sweep_mod.run_sweep({"base": {"steps": 5}, "grid": grid}, tmp_path / "out", progress=False)
    assert info.value.field == "--max-memory" and needle in str(info.value)
    assert not (tmp_path / "out").exists()


def test_a_chunk_that_would_not_fit_is_refused_before_the_sweep_runs(tmp_path):
    doc = {"base": {"steps": 10 ** 7}, "grid": {"seed": list(range(512))}, "sweep": {"chunk_size": 512}}
    with pytest.raises(ConfigError) as info:
        sweep_mod.run_sweep(doc, tmp_path / "out", progress=False)
    assert info.value.field == "--max-memory" and "closed loop" in str(info.value)
    assert not (tmp_path / "out").exists()


def test_max_memory_lifts_the_limit_for_a_sweep(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(TOML)
    assert main(["sweep", str(path), "--out", str(tmp_path / "o"), "--max-memory", "1K", "--no-progress"]) == 2
    assert "--max-memory" in capsys.readouterr().err
    assert main(["sweep", str(path), "--out", str(tmp_path / "o"), "--max-memory", "1G", "--no-progress"]) == 0


def test_a_long_sweep_is_measured_and_refused_past_max_time_before_anything_is_written(tmp_path, capsys):
    path = tmp_path / "long.toml"
    path.write_text('[base]\ncontroller = "str"\nsteps = 5000\nengine = "numpy"\n'
                    '[grid]\nseed = {range = [0, 100]}\n[sweep]\nchunk_size = 50\n')
    assert main(["sweep", str(path), "--out", str(tmp_path / "o"), "--max-time", "1s", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--max-time" in err[0] and "estimated" in err[0] and "2 chunk(s)" in err[0], err
    assert not (tmp_path / "o").exists()


def test_rows_and_their_manifests_agree(tmp_path, reference):
    out = tmp_path / "out"
    sweep_mod.run_sweep(TINY, out, progress=False, heatmap=False)
    runs = []
    for man in sorted((out / "chunks").glob("chunk-*.json")):
        doc = json.loads(man.read_text())
        rows = sweep_mod._read_csv(man.with_suffix(".csv"))
        assert list(rows["run"]) == doc["runs"]
        runs += doc["runs"]
    assert sorted(runs) == list(range(6))


# ------------------------------------------------------------------ start / kill / resume, interleaved
class Interrupted(BaseException):
    """Stands for a kill: raised out of the sweep after some chunks finished."""


class SweepLifecycle(RuleBasedStateMachine):
    """Any sequence of interrupted runs, damage and resumes ends, after one full run, in the reference table."""

    def __init__(self):
        super().__init__()
        import tempfile

        self.folder = __import__("pathlib").Path(tempfile.mkdtemp()) / "out"
        self.complete = False
        self.pending_damage = False

    @initialize()
    def first_start(self):
        self.run(stop_after=None)

    def run(self, stop_after):
        real = sweep_mod._write_chunk
        done = []

        def counting(*args, **kwargs):
            if stop_after is not None and len(done) >= stop_after:
                raise Interrupted
            real(*args, **kwargs)
            done.append(1)

        sweep_mod._write_chunk = counting
        try:
            table = sweep_mod.run_sweep(TINY, self.folder, progress=False, heatmap=False)
        except Interrupted:
            self.complete = False
            return
        finally:
            sweep_mod._write_chunk = real
        self.complete = True
        pd.testing.assert_frame_equal(table, REFERENCE[0], check_exact=True)
        assert not table.attrs["damaged"] or self.pending_damage  # damage is reported only where there was some
        self.pending_damage = False

    @rule(stop_after=st.integers(0, 2))
    def interrupted_run(self, stop_after):
        self.run(stop_after)

    @rule()
    def resume(self):
        self.run(None)

    @rule(chunk=st.integers(0, 2), how=st.sampled_from(sorted(DAMAGE)))
    def damage(self, chunk, how):
        csv, man = (self.folder / "chunks" / f"chunk-{chunk:06d}{ext}" for ext in (".csv", ".json"))
        if csv.exists() and man.exists():
            DAMAGE[how](csv, man)
            self.pending_damage = True
            self.complete = False

    @invariant()
    def lock_released_and_no_temporaries(self):
        if self.folder.exists():
            with sweep_mod.exclusive_folder(self.folder):  # never left held
                pass
            assert not [p for p in self.folder.rglob("*") if ".tmp" in p.name]


REFERENCE: list = []


@pytest.fixture
def reference_table(reference):
    REFERENCE[:] = [reference]
    yield
    REFERENCE.clear()


def test_sweep_start_kill_resume_state_machine(reference_table):
    run = settings(max_examples=8, stateful_step_count=5, deadline=None,
                   suppress_health_check=list(HealthCheck))(SweepLifecycle)
    run.TestCase().runTest()


@pytest.mark.skipif(__import__("multiprocessing").get_start_method() != "fork",
                    reason="the patched chunk reaches the workers only through fork")
def test_a_dead_worker_ends_the_sweep_cleanly_and_a_rerun_resumes(tmp_path, monkeypatch, capsys, reference):
    import os

    real = sweep_mod._run_chunk

    def dies_on_chunk_1(task):
        if task["chunk"] == 1:
            os._exit(3)  # the worker process dies (OOM killer, segfault, ...)
        return real(task)

    monkeypatch.setattr(sweep_mod, "_run_chunk", dies_on_chunk_1)
    path = tmp_path / "s.toml"
    path.write_text(TOML)
    argv = ["sweep", str(path), "--out", str(tmp_path / "out"), "--no-progress"]
    assert main(argv + ["--executor", "processes", "--workers", "2"]) == 1
    out, err = capsys.readouterr()
    summary = json.loads(out)
    assert summary["lost_chunks"] >= 1 and "chunk 1 lost" in err and "rerun" in err
    assert not (tmp_path / "out" / "chunks" / "chunk-000001.json").exists()
    monkeypatch.setattr(sweep_mod, "_run_chunk", real)
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["runs"] == 6
    pd.testing.assert_frame_equal(read_table(tmp_path / "out"), reference, check_exact=True)


SWEEP_DOCS = [
    ([1, 2], "sweep"),
    ({"grid": {"seed": [0]}, "extra": {}}, "extra"),
    ({"base": [1], "grid": {"seed": [0]}}, "base"),
    ({"base": {"steps": 2.7}, "grid": {"seed": [0]}}, "base.steps"),
    ({"base": {"steps": float("inf")}, "grid": {"seed": [0]}}, "base.steps"),
    ({"base": {"noise_std": float("nan")}, "grid": {"seed": [0]}}, "base.noise_std"),
    ({"base": {"diverge_limit": -1.0}, "grid": {"seed": [0]}}, "diverge_limit"),
    ({"base": {"controller_options": [1, 2]}, "grid": {"seed": [0]}}, "base.controller_options"),
    ({"base": {"theta0": "abcd"}, "grid": {"seed": [0]}}, "base.theta0"),
    ({"grid": {"seed": {"range": [0, 1.5]}}}, "grid.seed"),
    ({"grid": {"seed": {"range": []}}}, "grid.seed"),
    ({"grid": {"alpha": {"linspace": [0, 1, -3]}}}, "grid.alpha"),
    ({"grid": {"alpha": {"nope": [0, 1, 3]}}}, "grid.alpha"),
    ({"grid": {"alpha": "0.1"}}, "grid.alpha"),
    ({"grid": {"seed": [1.5]}}, "grid.seed"),
    ({"grid": {"seed": [True]}}, "grid.seed"),
    ({"grid": {"variant": [{"label": "a"}, {"label": "a"}]}}, "grid.variant"),
    ({"grid": {"variant": [{"controller": "str"}]}}, "grid.variant"),
    ({"grid": {"seed": [0]}, "sweep": {"chunk_size": 2.5}}, "sweep.chunk_size"),
    ({"grid": {"seed": [0]}, "sweep": {"chunk_size": True}}, "sweep.chunk_size"),
    ({"grid": {"seed": [0]}, "sweep": {"batch_weights": "yes"}}, "sweep.batch_weights"),
    ({"grid": {"seed": [0]}, "sweep": {"workers": 2}}, "sweep.workers"),
]


@pytest.mark.parametrize("doc, field", SWEEP_DOCS, ids=[repr(d)[:50] for d, _ in SWEEP_DOCS])
def test_bad_sweep_documents_name_the_field(tmp_path, doc, field):
    with pytest.raises(ConfigError) as info:
        sweep_mod.run_sweep(doc, tmp_path / "out", progress=False)
    assert field in str(info.value), str(info.value)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("content", [b"\xff\xfe\x00", None], ids=["binary", "folder"])
def test_unreadable_sweep_files_are_config_errors(tmp_path, content):
    path = tmp_path / "s.toml"
    if content is None:
        path.mkdir()
    else:
        path.write_bytes(content)
    with pytest.raises(ConfigError) as info:
        sweep_mod.load_sweep(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize("kwargs, field", [
    ({"executor": "nope"}, "--executor"),
    ({"workers": 0}, "--workers"),
    ({"workers": 1.5}, "--workers"),
    ({"scheduler": "tcp://x:1"}, "--scheduler"),
])
def test_bad_executor_options_are_refused_before_anything_is_written(tmp_path, kwargs, field):
    with pytest.raises(ConfigError) as info:
        sweep_mod.run_sweep(TINY, tmp_path / "out", progress=False, **kwargs)
    assert info.value.field == field and not (tmp_path / "out").exists()


def test_a_folder_holding_another_sweep_is_refused_and_left_as_it_is(tmp_path):
    sweep_mod.run_sweep(TINY, tmp_path / "out", progress=False, heatmap=False)
    before = snapshot(tmp_path / "out")
    other = {**TINY, "grid": {"alpha": [0.3], "seed": [0]}}
    with pytest.raises(ConfigError) as info:
        sweep_mod.run_sweep(other, tmp_path / "out", progress=False)
    assert "different sweep" in str(info.value) and snapshot(tmp_path / "out") == before


def test_temporaries_of_a_killed_sweep_are_removed_by_the_next_one(tmp_path, reference):
    out = tmp_path / "out"
    sweep_mod.run_sweep(TINY, out, progress=False, heatmap=False)
    stale = [out / "chunks" / ".chunk-000001.csv.abcd_123.tmp.csv", out / ".results.csv.zz99aa00.tmp.csv"]
    for p in stale:
        p.write_text("half a table")
    keep = out / "chunks" / ".my-notes.txt"  # not a name the atomic writer gives: left alone
    keep.write_text("mine")
    table = sweep_mod.run_sweep(TINY, out, progress=False, heatmap=False)
    assert not any(p.exists() for p in stale) and keep.read_text() == "mine"
    pd.testing.assert_frame_equal(table, reference, check_exact=True)
