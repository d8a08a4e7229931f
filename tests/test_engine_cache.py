"""dualopt.engine_cache and `dualopt cache`: the per-user numba folders are listed and cleared, nothing else."""

from __future__ import annotations

import gc
import os
import sys

import pytest

from dualopt import engine_cache
from dualopt.cli import main


@pytest.fixture
def root(tmp_path, monkeypatch):
    monkeypatch.setenv("DUALOPT_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("DUALOPT_NUMBA_CACHE", raising=False)
    r = tmp_path / "numba"
    for name, nbytes in (("0123456789abcdef", 10), ("fedcba9876543210", 300)):
        (r / name / "sub").mkdir(parents=True)
        (r / name / "sub" / "f.nbc").write_bytes(b"x" * nbytes)
    (r / "not-a-build").mkdir()  # never listed nor removed: not named like a build
    (r / "not-a-build" / "keep").write_text("mine")
    (r / "0123456789abcdeX").mkdir()
    return r


def test_cache_root_follows_the_variable(tmp_path, monkeypatch):
    monkeypatch.setenv("DUALOPT_CACHE_DIR", str(tmp_path / "c"))
    assert engine_cache.cache_root() == tmp_path / "c" / "numba"


def test_builds_lists_build_folders_only_with_their_size(root):
    found = {b.path.name: b for b in engine_cache.builds()}
    assert {"0123456789abcdef", "fedcba9876543210"} <= set(found)
    assert "not-a-build" not in found and "0123456789abcdeX" not in found
    assert (found["0123456789abcdef"].size, found["0123456789abcdef"].files) == (10, 1)
    assert found["fedcba9876543210"].size == 300 and not found["fedcba9876543210"].current


def test_the_current_build_is_the_engines_own_folder_and_is_kept_by_clear_old(root):
    pytest.importorskip("numba")
    current = engine_cache.current_build()
    assert current is not None and current.parent == root  # the engine compiles under the root
    listed = engine_cache.builds()
    assert listed[0].current and listed[0].path == current and sum(b.current for b in listed) == 1
    gone = engine_cache.clear("old")
    assert {b.path.name for b in gone} == {"0123456789abcdef", "fedcba9876543210"}
    assert current.is_dir() and (root / "not-a-build" / "keep").read_text() == "mine"
    assert [b.path for b in engine_cache.builds()] == [current]
    assert [b.path for b in engine_cache.clear("all")] == [current] and not current.exists()
    assert (root / "not-a-build" / "keep").exists() and (root / "0123456789abcdeX").is_dir()


def test_clear_refuses_an_unknown_choice(root):
    with pytest.raises(ValueError, match="'old' or 'all'"):
        engine_cache.clear("everything")
    assert len(os.listdir(root)) == 4  # nothing removed


def test_missing_root_lists_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv("DUALOPT_CACHE_DIR", str(tmp_path / "absent"))
    monkeypatch.setenv("DUALOPT_NUMBA_CACHE", "0")  # no current folder is made either
    assert engine_cache.builds() == [] and engine_cache.clear("all") == []


def test_cli_lists_then_clears(root, capsys):
    assert main(["cache"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith(f"{root}: ") and "build folder(s)" in out[0]
    assert any("fedcba9876543210" in line and "300 B" in line for line in out)
    assert main(["cache", "--clear", "old"]) == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith("removed ") and "freed" in line
    assert not (root / "fedcba9876543210").exists()


def test_cli_bad_choice_is_one_line_exit_2(root, capsys):
    assert main(["cache", "--clear", "some"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--clear" in err[0]
    assert (root / "fedcba9876543210").is_dir()


def _jit_from(path, name, folder, monkeypatch):
    """Import ``path`` as module ``name`` and cache-jit its ``g`` in ``folder`` the way the engine does.

    The module goes into ``sys.modules`` (for the test's duration), as an imported engine module is:
    loading a cached function rebuilds its environment by importing the module named in the cache
    when the compiling dispatcher's environment has been garbage collected. Outside sys.modules numba
    records the module as ``<dynamic>``, and the load then failed whenever a collection ran between
    the two calls (a gate run did; ``gc.collect()`` there reproduces it).
    """
    import importlib.util

    import numba

    from dualopt.compiled import _cache_folder_set

    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, name, module)
    spec.loader.exec_module(module)
    with _cache_folder_set(str(folder)):
        f = numba.njit(cache=True)(module.g)
    assert f(2.0) == 5.0
    return sum(f.stats.cache_hits.values()), sum(f.stats.cache_misses.values())


def test_the_disk_cache_hits_for_the_same_source_at_another_path_or_mtime(tmp_path, monkeypatch):
    """A fresh clone or another worktree of the same sources loads what one checkout compiled; a changed
    source compiles again. numba's own locator keys by the file's absolute path and so misses here."""
    pytest.importorskip("numba")
    import numba

    source = "def g(x):\n    return 2.0 * x + 1.0\n"
    folder = tmp_path / "build"
    copies = []
    for where in ("clone-a", "clone-b", "clone-c"):
        (tmp_path / where / "pkg").mkdir(parents=True)
        copies.append(tmp_path / where / "pkg" / "mod.py")
        copies[-1].write_text(source)
    before = numba.config.CACHE_DIR
    assert _jit_from(copies[0], "clone_a_mod", folder, monkeypatch) == (0, 1)  # compiled and saved
    gc.collect()  # its dispatcher and environment gone, as in another process
    os.utime(copies[1], (1.0, 1.0))  # another path and another mtime, the same content
    assert _jit_from(copies[1], "clone_b_mod", folder, monkeypatch) == (1, 0)  # loaded
    copies[2].write_text(source.replace("1.0\n", "1.0  # edited\n"))
    assert _jit_from(copies[2], "clone_c_mod", folder, monkeypatch) == (0, 1)  # its own content: compiled again
    assert numba.config.CACHE_DIR == before  # the setting is restored


@pytest.fixture
def utc(monkeypatch):
    """Local time is UTC for the test (the listing prints local times)."""
    import time

    monkeypatch.setenv("TZ", "UTC")
    time.tzset()
    yield
    monkeypatch.undo()
    time.tzset()


def _touch(build, when):
    for f in [*build.rglob("*"), build]:
        os.utime(f, (when, when), follow_symlinks=False)


def test_cache_root_defaults_to_the_user_cache_folder(tmp_path, monkeypatch):
    """Without the variable: platformdirs' user cache folder for "dualopt" (XDG on Linux), and without
    platformdirs ~/.cache/dualopt; the numba folder under either."""
    pytest.importorskip("platformdirs")
    if sys.platform != "linux":
        pytest.skip("the XDG layout is Linux's")
    monkeypatch.delenv("DUALOPT_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert engine_cache.cache_root() == tmp_path / "xdg" / "dualopt" / "numba"
    monkeypatch.setitem(sys.modules, "platformdirs", None)  # import platformdirs raises ImportError
    assert engine_cache.cache_root() == tmp_path / "home" / ".cache" / "dualopt" / "numba"


def test_current_build_is_none_with_caching_off(monkeypatch):
    monkeypatch.setenv("DUALOPT_NUMBA_CACHE", "0")
    assert engine_cache.current_build() is None


def test_builds_count_every_file_below_and_skip_what_vanished(root):
    """Sizes and counts add up over sub-folders; an entry whose stat fails (a dangling link, as a file removed
    meanwhile) is skipped, the files after it still counted (rglob yields a folder's entries before its
    sub-folders')."""
    b = root / "0123456789abcdef"
    (b / "sub" / "g.nbi").write_bytes(b"y" * 5)
    (b / "sub" / "deeper").mkdir()
    (b / "sub" / "deeper" / "h.nbc").write_bytes(b"z" * 7)
    (b / "dangling").symlink_to(b / "nowhere")
    found = {x.path.name: x for x in engine_cache.builds()}
    assert (found["0123456789abcdef"].size, found["0123456789abcdef"].files) == (22, 3)


def test_builds_put_the_current_first_then_the_newest(root, monkeypatch):
    (root / "aaaaaaaaaaaaaaaa").mkdir()
    (root / "aaaaaaaaaaaaaaaa" / "f").write_bytes(b"a")
    _touch(root / "0123456789abcdef", 1.5e9)
    _touch(root / "fedcba9876543210", 1.7e9)
    _touch(root / "aaaaaaaaaaaaaaaa", 1.6e9)
    monkeypatch.setattr(engine_cache, "current_build", lambda: root / "0123456789abcdef")
    assert [b.path.name for b in engine_cache.builds()] == ["0123456789abcdef", "fedcba9876543210",
                                                             "aaaaaaaaaaaaaaaa"]
    assert [b.modified for b in engine_cache.builds()] == [1.5e9, 1.7e9, 1.6e9]


def test_clear_removes_the_old_builds_by_default_and_tolerates_one_removed_meanwhile(root, monkeypatch, tmp_path):
    monkeypatch.setattr(engine_cache, "current_build", lambda: root / "0123456789abcdef")
    assert [b.path.name for b in engine_cache.clear()] == ["fedcba9876543210"]
    assert (root / "0123456789abcdef").is_dir() and not (root / "fedcba9876543210").exists()
    gone = engine_cache.Build(tmp_path / "numba" / "aaaaaaaaaaaaaaaa", 0, 0, 0.0, False)  # listed, then removed
    monkeypatch.setattr(engine_cache, "builds", lambda: [gone])
    assert engine_cache.clear("all") == [gone]


def test_cli_listing_word_for_word(root, capsys, monkeypatch, utc):
    monkeypatch.setattr(engine_cache, "current_build", lambda: root / "0123456789abcdef")
    _touch(root / "0123456789abcdef", 1.7e9)  # 2023-11-14 22:13 UTC
    _touch(root / "fedcba9876543210", 1.6e9)  # 2020-09-13 12:26 UTC
    assert main(["cache"]) == 0
    assert capsys.readouterr().out.splitlines() == [
        f"{root}: 2 build folder(s), 310 B",
        "  current 0123456789abcdef       10 B      1 files  last written 2023-11-14 22:13",
        "  old     fedcba9876543210      300 B      1 files  last written 2020-09-13 12:26",
        "  (`dualopt cache --clear old` removes the old ones: this version never reads them)"]
    assert main(["cache", "--clear", "all"]) == 0
    assert capsys.readouterr().out == f"removed 2 cache folder(s) under {root}, 310 B freed\n"
    (root / "0123456789abcdef" / "sub").mkdir(parents=True)
    (root / "0123456789abcdef" / "sub" / "f.nbc").write_bytes(b"x" * 10)
    _touch(root / "0123456789abcdef", 1.7e9)
    assert main(["cache"]) == 0  # only the current build: no hint
    assert capsys.readouterr().out.splitlines() == [
        f"{root}: 1 build folder(s), 10 B",
        "  current 0123456789abcdef       10 B      1 files  last written 2023-11-14 22:13"]


def test_cli_help_says_what_the_command_and_its_option_do(capsys):
    from dualopt.cli import build_parser

    parser = build_parser()
    with pytest.raises(SystemExit):
        parser.parse_args(["--help"])
    assert " cache list the compiled engine's per-user cache folders, or clear them " in " ".join(
        capsys.readouterr().out.split())
    with pytest.raises(SystemExit):
        parser.parse_args(["cache", "--help"])
    assert ("remove the folders of other builds (old) or every folder (all; the next run compiles again); "
            "default: only list them") in " ".join(capsys.readouterr().out.split())
    assert parser.parse_args(["cache", "--clear", "all"]).clear == "all"
    assert parser.parse_args(["cache"]).clear is None
