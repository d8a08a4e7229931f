"""Atomic writes onto special files and links: a FIFO or device is written in place, never replaced; a link
keeps pointing at the file it names, which is replaced atomically."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from dualopt.atomic import check_output, is_special_file, write_json, write_text
from dualopt.errors import ConfigError

pytestmark = pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="named pipes (POSIX)")
ROOT = Path(__file__).resolve().parent.parent


def _read_fifo(path: Path, into: list) -> threading.Thread:
    def reader():
        with open(path, encoding="utf-8") as fh:
            into.append(fh.read())

    t = threading.Thread(target=reader, daemon=True)
    t.start()
    return t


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
