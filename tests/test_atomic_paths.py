"""Atomic writes onto unusual destinations: a FIFO or device is written in place, never replaced; a link
keeps pointing at the file it names, which is replaced atomically; a name near the file system's limit is
written (its temporary name is shortened), one over it refused before any work."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from dualopt.atomic import (_host_tag, _temp_head, check_output, is_special_file, remove_dead_temporaries,
                            write_json, write_text)
from dualopt.errors import ConfigError

posix = pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="named pipes (POSIX)")
ROOT = Path(__file__).resolve().parent.parent


def _read_fifo(path: Path, into: list) -> threading.Thread:
    def reader():
        with open(path, encoding="utf-8") as fh:
            into.append(fh.read())

    t = threading.Thread(target=reader, daemon=True)
    t.start()
    return t


@posix
def test_a_fifo_is_written_in_place_and_stays_a_fifo(tmp_path):
    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    assert is_special_file(fifo) and not is_special_file(tmp_path) and not is_special_file(tmp_path / "none")
    got: list = []
    t = _read_fifo(fifo, got)
    write_json(fifo, {"a": 1.5})
    t.join(10)
    assert got == ['{"a": 1.5}'] and stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe.json"]  # no temporary beside it


def test_a_link_is_followed_the_target_replaced_and_the_link_kept(tmp_path):
    (tmp_path / "runs").mkdir()
    target = tmp_path / "runs" / "run3.json"
    target.write_text("old")
    link = tmp_path / "latest.json"
    link.symlink_to(target)
    write_text(link, "new")
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.read_text() == "new"
    dangling = tmp_path / "next.json"
    dangling.symlink_to(tmp_path / "runs" / "run4.json")
    write_text(dangling, "made")  # a link to a file not yet there: the file is made where the link points
    assert dangling.is_symlink() and (tmp_path / "runs" / "run4.json").read_text() == "made"


@posix
def test_check_output_accepts_a_fifo_and_checks_a_links_target_folder(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    assert check_output(fifo, "--out") == fifo
    link = tmp_path / "out.json"
    link.symlink_to(tmp_path / "missing" / "r.json")
    with pytest.raises(ConfigError, match="missing"):  # the target's folder is where the file is written
        check_output(link, "--out")
    with pytest.raises(ConfigError, match="plot format"):
        check_output(fifo, "--plot", plot=True)


@posix
def test_cli_result_into_a_named_pipe(tmp_path):
    fifo = tmp_path / "result.json"
    os.mkfifo(fifo)
    got: list = []
    t = _read_fifo(fifo, got)
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    r = subprocess.run([sys.executable, "-m", "dualopt", "simulate", "--steps", "20", "--engine", "numpy",
                        "--out", str(fifo)], env=env, capture_output=True, text=True, timeout=120, check=False)
    t.join(10)
    assert r.returncode == 0, r.stderr
    assert len(json.loads(got[0])["series"]["y"]) == 20 and stat.S_ISFIFO(os.stat(fifo).st_mode)


def _dead_pid() -> int:
    pid = 2**22 + 12345  # above Linux's default pid_max (4194304): no process has it
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)
    return pid


def test_a_name_at_the_limit_is_written_and_its_dead_temporaries_found(tmp_path):
    limit = os.pathconf(tmp_path, "PC_NAME_MAX")
    path = tmp_path / ("r" * (limit - 5) + ".json")  # exactly the limit: its temporary name must be shorter
    write_text(path, "ok")
    assert path.read_text() == "ok" and [p.name for p in tmp_path.iterdir()] == [path.name]
    head = _temp_head(path, tmp_path)
    assert head.startswith(".rrr") and "~" in head
    dead = tmp_path / f"{head}.{_dead_pid()}-{_host_tag()}.abcdefgh.tmp.json"
    dead.write_text("half")  # what a writer killed mid-write leaves
    assert len(dead.name.encode()) <= limit
    assert remove_dead_temporaries(path) == [dead] and not dead.exists()
    short = tmp_path / "r.json"
    assert _temp_head(short, tmp_path) == ".r.json"  # a usual name keeps the readable form


def test_a_name_over_the_limit_is_refused_before_any_work(tmp_path):
    limit = os.pathconf(tmp_path, "PC_NAME_MAX")
    with pytest.raises(ConfigError, match="--out"):
        check_output(tmp_path / ("r" * limit + ".json"), "--out")
