"""Kills and races, in real processes: SIGKILL mid-write, SIGKILL of a sweep parent, two sweeps on one folder."""

import contextlib
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc; POSIX signals")

ROOT = Path(__file__).resolve().parent.parent
ENV = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}


def python(code, *args, **kwargs):
    return subprocess.Popen([sys.executable, "-c", textwrap.dedent(code), *args], env=ENV, **kwargs)


def children(pid: int) -> list[int]:
    """Every descendant of ``pid`` (from /proc)."""
    parent_of = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            parent_of[int(entry)] = int(stat.rpartition(")")[2].split()[1])
    found, frontier = [], [pid]
    while frontier:
        p = frontier.pop()
        kids = [c for c, pp in parent_of.items() if pp == p]
        found += kids
        frontier += kids
    return found


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0]
    except OSError:
        return False
    return state != "Z"


def wait_for(predicate, timeout: float, what: str):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return
        time.sleep(0.05)
    pytest.fail(f"timed out waiting for {what}")


def test_sigkill_during_a_result_write_keeps_the_old_file(tmp_path):
    path = tmp_path / "good.json"
    path.write_text('{"earlier": "result"}')
    # the child stalls inside the write (after the temporary file is complete, before it replaces good.json)
    child = python("""
        import os, sys, time
        real_fsync = os.fsync
        def stall(fd):
            real_fsync(fd)
            print("writing", flush=True)
            time.sleep(60)
        os.fsync = stall
        from dualopt.cli import main
        sys.exit(main(["simulate", "--steps", "2000", "--out", sys.argv[1]]))
    """, str(path), stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "writing"
        child.send_signal(signal.SIGKILL)
        child.wait(10)
    finally:
        child.kill()
    assert path.read_text() == '{"earlier": "result"}'
    left = [p.name for p in tmp_path.iterdir() if p.name != "good.json"]
    assert len(left) == 1 and left[0].startswith(f".good.json.{child.pid}-")  # the killed writer's temporary
    # and a run that is not killed replaces it with a complete, strict result, and removes the dead writer's file
    rc = subprocess.run([sys.executable, "-m", "dualopt", "simulate", "--steps", "30", "--out", str(path)], env=ENV,
                        capture_output=True, text=True, check=False).returncode
    assert rc == 0 and len(json.loads(path.read_text())["series"]["y"]) == 30
    assert [p.name for p in tmp_path.iterdir()] == ["good.json"]


SLOW = """
[base]
plant = "eq3.37"
controller = "str"
steps = {steps}
noise_std = 0.05
[grid]
alpha = {alpha}
seed = [0, 1]
[sweep]
chunk_size = 1
"""


def sweep_cmd(file, out, *extra):
    # --engine numpy: these tests need a sweep that is still running when they look at it; the compiled
    # engine (what the default "auto" picks for str) finishes the whole grid in milliseconds once cached
    return [sys.executable, "-m", "dualopt", "sweep", str(file), "--out", str(out), "--no-progress",
            "--engine", "numpy", *extra]


def kill_sweep_and_rerun(tmp_path, executor: str, started, timeout: float):
    """Start a 4-run sweep on ``executor``, SIGKILL it once ``started(parent)`` holds, expect every process it
    started to end within ``timeout`` s, then a rerun to finish with nothing lost or damaged."""
    file = tmp_path / "s.toml"
    file.write_text(SLOW.format(steps=1500, alpha="[0.1, 1.0]"))
    out = tmp_path / "out"
    parent = subprocess.Popen(sweep_cmd(file, out, "--executor", executor, "--workers", "2"), env=ENV,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    procs = []
    try:
        wait_for(lambda: started(parent), 120, f"the {executor} sweep's workers")
        procs = children(parent.pid)
        parent.send_signal(signal.SIGKILL)
        parent.wait(10)
        wait_for(lambda: not any(alive(p) for p in procs), timeout, f"processes {procs} to end with their parent")
    finally:
        parent.kill()
        for p in procs:  # if the test failed: leave no orphan behind it either
            with contextlib.suppress(OSError):
                os.kill(p, signal.SIGKILL)
    rerun = subprocess.run(sweep_cmd(file, out), env=ENV, capture_output=True, text=True, check=False)
    assert rerun.returncode == 0, rerun.stderr
    summary = json.loads(rerun.stdout)
    assert summary["runs"] == 4 and summary["lost_chunks"] == 0 and summary["damaged_chunks"] == 0
    assert not [p.name for p in out.rglob("*") if ".tmp" in p.name]  # a killed writer's temporaries are cleared


def test_sigkill_of_a_sweep_parent_leaves_no_live_worker_and_a_rerun_resumes(tmp_path):
    kill_sweep_and_rerun(tmp_path, "processes", lambda parent: len(children(parent.pid)) >= 2, 15)


@pytest.mark.slow  # a dask local cluster starts in 5 to 30 s
def test_sigkill_of_a_dask_sweep_parent_leaves_no_live_worker_and_a_rerun_resumes(tmp_path):
    """The dask executor's local cluster: its worker processes are dask's (a nanny per worker, each
    watching its parent), not ours; killing the sweep must still leave none of them running."""
    pytest.importorskip("dask.distributed")

    def dask_workers_up(parent):
        found = 0
        for c in children(parent.pid):
            with contextlib.suppress(OSError):
                found += Path(f"/proc/{c}/cmdline").read_bytes().startswith(b"dask worker")
        return found >= 2

    kill_sweep_and_rerun(tmp_path, "dask", dask_workers_up, 30)


def test_two_sweeps_started_together_on_one_folder_one_refused_one_correct(tmp_path):
    out = tmp_path / "out"
    files = []
    for name, alpha in (("a", "[0.1, 1.0]"), ("b", "[0.2, 2.0]")):
        files.append(tmp_path / f"{name}.toml")
        files[-1].write_text(SLOW.format(steps=1000, alpha=alpha))
    procs = [subprocess.Popen(sweep_cmd(f, out), env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for f in files]
    results = [(p.wait(120), *p.communicate()) for p in procs]
    codes = sorted(rc for rc, _, _ in results)
    assert codes == [0, 2], results
    winner = next(i for i, (rc, _, _) in enumerate(results) if rc == 0)
    loser_err = results[1 - winner][2].strip().splitlines()
    assert len(loser_err) == 1 and "--out" in loser_err[0], loser_err
    assert "in use by another sweep" in loser_err[0] or "different sweep" in loser_err[0]
    import pandas as pd

    table = pd.read_csv(out / "results.csv")
    alphas = {0: {0.1, 1.0}, 1: {0.2, 2.0}}[winner]
    assert len(table) == 4 and set(table["alpha"]) == alphas and sorted(table["run"]) == list(range(4))
    chunk_alphas = set()
    for csv in (out / "chunks").glob("chunk-*.csv"):
        chunk_alphas |= set(pd.read_csv(csv)["alpha"])
    assert chunk_alphas == alphas  # no chunk of the refused sweep was written
