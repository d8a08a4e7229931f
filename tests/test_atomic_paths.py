"""Atomic writes onto unusual destinations: a FIFO or device is written in place, never replaced; a link
keeps pointing at the file it names, which is replaced atomically; a name near the file system's limit is
written (its temporary name is shortened), one over it refused before any work."""

from __future__ import annotations

import hashlib
import json
import os
import stat
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from dualopt import atomic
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


# ------------------------------------------------------------------ the helpers' values, each branch


def _deny_write(monkeypatch, *paths):
    """os.access as for a user who may not write ``paths`` (the tests run as root too, where it is always True)."""
    real, denied = os.access, {str(p) for p in paths}

    def access(p, mode, *args, **kwargs):
        if str(p) in denied and mode & os.W_OK:
            return False
        return real(p, mode, *args, **kwargs)

    monkeypatch.setattr(os, "access", access)


def test_alive_asks_with_signal_0_and_keeps_what_it_cannot_ask(monkeypatch):
    child = subprocess.Popen(["sleep", "30"])
    real_kill, signals = os.kill, []

    def kill(pid, sig):
        signals.append(sig)
        return real_kill(pid, sig)

    monkeypatch.setattr(os, "kill", kill)
    try:
        assert atomic._alive(child.pid) and signals == [0]  # signal 0: only asks (SIGHUP may be ignored here)
        with pytest.raises(subprocess.TimeoutExpired):  # asked, not signalled: still running
            child.wait(timeout=0.5)
    finally:
        child.kill()
        child.wait()
    assert atomic._alive(os.getpid()) and not atomic._alive(_dead_pid())
    assert atomic._alive(2**70)  # os.kill: OverflowError -- cannot be asked, so kept


def test_alive_of_another_users_process(monkeypatch):
    pid = _dead_pid() + 1

    def kill(pid, sig):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "kill", kill)
    assert atomic._alive(pid)


def _pathconf(n):
    def pathconf(folder, name):
        if name != "PC_NAME_MAX":  # as the real one: an unknown name is a ValueError
            raise ValueError("unrecognized configuration name")
        return n

    return pathconf


def test_name_max_asks_the_file_system_else_255(monkeypatch, tmp_path):
    monkeypatch.setattr(os, "pathconf", _pathconf(100))
    assert atomic._name_max(tmp_path) == 100

    def fails(folder, name):
        raise OSError(22, "Invalid argument")

    monkeypatch.setattr(os, "pathconf", fails)
    assert atomic._name_max(tmp_path) == 255
    monkeypatch.delattr(os, "pathconf")  # Windows
    assert atomic._name_max(tmp_path) == 255


def _short(name: str, keep: int) -> str:
    return "." + name.encode()[:keep].decode(errors="ignore") + "~" + hashlib.sha1(name.encode()).hexdigest()[:8]


def test_temp_head_keeps_a_name_that_fits_and_shortens_one_that_does_not(monkeypatch, tmp_path):
    monkeypatch.setattr(atomic, "_name_max", lambda folder: 100)
    # room: 100 - 1 (".") - 19 (".PID-HOST.") - 8 (random) - 4 (".tmp") - 5 (".json") = 63 bytes for the name
    fits = "a" * 58 + ".json"
    assert len(fits) == 63 and atomic._temp_head(Path(fits), tmp_path) == "." + fits
    over = "b" * 59 + ".json"
    assert atomic._temp_head(Path(over), tmp_path) == _short(over, 63 - 9)
    assert len(atomic._temp_head(Path(over), tmp_path)) == 1 + 63  # the leading dot is the room's 1
    # a cut inside a multi-byte character drops that character's bytes
    wide = "a" + "\u00e9" * 40 + ".json"
    head = atomic._temp_head(Path(wide), tmp_path)
    assert head == "." + "a" + "\u00e9" * 26 + "~" + hashlib.sha1(wide.encode()).hexdigest()[:8]
    # a file system with hardly any room: at least one character of the name is kept
    monkeypatch.setattr(atomic, "_name_max", lambda folder: 40)
    assert atomic._temp_head(Path("cdefgh.json"), tmp_path) == _short("cdefgh.json", 1)


def test_check_output_messages_word_for_word(monkeypatch, tmp_path):
    def refused(*args, **kwargs):
        with pytest.raises(ConfigError) as ei:
            check_output(*args, **kwargs)
        return ei.value.field, str(ei.value)

    for empty in (None, "", "   "):
        assert refused(empty, "--out") == ("--out", "--out: needs a path")
    f = tmp_path / "f.txt"
    f.write_text("x")
    assert refused(f, "--dir", folder=True) == ("--dir", f"--dir: {f} is a file, not a folder")
    assert refused(f / "sub", "--dir", folder=True) == ("--dir", f"--dir: cannot create {f / 'sub'}: {f} is a file")
    long = tmp_path / ("r" * 300 + ".json")
    assert refused(long, "--out") == ("--out", f"--out: cannot use {long}: File name too long")
    assert refused(tmp_path, "--out") == ("--out", f"--out: {tmp_path} is a folder; give a file name")
    monkeypatch.chdir(tmp_path)  # a relative name: the folder as given, not made absolute
    assert refused("missing/r.json", "--out") == ("--out", "--out: folder missing does not exist")
    p = tmp_path / "fig"
    formats = atomic.plot_formats()
    assert refused(p, "--plot", plot=True) == (
        "--plot", f"--plot: unknown plot format '(no extension)' of {p}; use one of "
                  + ", ".join("." + x for x in formats))
    assert "png" in formats and check_output(tmp_path / "f.PNG", "--plot", plot=True) == tmp_path / "f.PNG"
    with pytest.raises(ConfigError, match="unknown plot format '.Xpng'"):  # only the dot is stripped
        check_output(tmp_path / "f.Xpng", "--plot", plot=True)


def test_check_output_refuses_what_cannot_be_written(monkeypatch, tmp_path):
    def refused(*args, **kwargs):
        with pytest.raises(ConfigError) as ei:
            check_output(*args, **kwargs)
        return ei.value.field, str(ei.value)

    target = tmp_path / "r.json"
    target.write_text("old")
    _deny_write(monkeypatch, target)
    assert refused(target, "--out") == ("--out", f"--out: {target} is read-only; it is left as it is")
    assert check_output(tmp_path / "other.json", "--out") == tmp_path / "other.json"
    _deny_write(monkeypatch, tmp_path)  # the folder (write and search, W_OK | X_OK, are asked)
    assert refused(tmp_path / "new.json", "--out") == ("--out", f"--out: folder {tmp_path} is not writable")
    assert refused(tmp_path / "a" / "b", "--dir", folder=True) == ("--dir",
                                                                   f"--dir: folder {tmp_path} is not writable")


@posix
def test_check_output_refuses_an_unwritable_fifo(monkeypatch, tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    _deny_write(monkeypatch, fifo)
    with pytest.raises(ConfigError) as ei:
        check_output(fifo, "--out")
    assert ei.value.field == "--out" and str(ei.value) == f"--out: {fifo} is not writable"


def test_remove_dead_temporaries_of_a_name_without_extension(tmp_path):
    path = tmp_path / "data"
    dead = tmp_path / f"{_temp_head(path, tmp_path)}.{_dead_pid()}-{_host_tag()}.abcdefgh.tmp"
    dead.write_text("half")
    other = tmp_path / f".data.{_dead_pid()}-{_host_tag()}.abcdefgh.tmp.json"  # an extension data has not: left
    other.write_text("half")
    assert remove_dead_temporaries(path) == [dead] and not dead.exists() and other.exists()


def test_remove_dead_temporaries_leaves_links_and_survives_a_vanished_file(monkeypatch, tmp_path):
    path = tmp_path / "r.json"
    kept = tmp_path / "kept.txt"
    kept.write_text("mine")
    link = tmp_path / f".r.json.{_dead_pid()}-{_host_tag()}.abcdefgh.tmp.json"
    link.symlink_to(kept)  # named like a dead temporary, but a link: never followed, never removed
    assert remove_dead_temporaries(path) == [] and link.is_symlink() and kept.read_text() == "mine"
    link.unlink()
    dead = tmp_path / f".r.json.{_dead_pid()}-{_host_tag()}.abcdefgh.tmp.json"
    dead.write_text("half")

    def unlink(p, *args, **kwargs):  # another process removed it between the scan and the unlink
        raise FileNotFoundError(2, "No such file or directory")

    monkeypatch.setattr(os, "unlink", unlink)
    assert remove_dead_temporaries(path) == []


def test_remove_dead_temporaries_leaves_other_names_and_other_hosts(tmp_path):
    path = tmp_path / "r.json"
    other_host = "000000" if _host_tag() != "000000" else "111111"
    left = [tmp_path / ".r.json.old", tmp_path / ".r.json.notes.txt",
            tmp_path / f".r.json.{_dead_pid()}-{other_host}.abcdefgh.tmp.json"]
    for p in left:
        p.write_text("x")
    assert remove_dead_temporaries(path) == [] and all(p.exists() for p in left)
