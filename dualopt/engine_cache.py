"""The compiled engine's per-user disk cache: where it is, what it holds, and clearing it.

Every build of the engine (its sources, the generated kernels, and the numba, numpy and
Python versions; see :func:`dualopt.compiled.cache_dir`) compiles into its own folder
``<root>/<hash>``, so that a changed callee in another file can never be loaded stale.
The price is that folders of earlier builds are never read again and stay on disk: an
upgrade of dualopt, numpy or numba leaves one behind. ``dualopt cache`` lists them and
``dualopt cache --clear old`` removes them; nothing else removes them.

Only folders named like a build (16 hexadecimal digits) directly under the root are
listed or removed, so a mistyped ``$DUALOPT_CACHE_DIR`` cannot make this delete
anything else.
"""

from __future__ import annotations

import os
import re
import shutil
import stat
from dataclasses import dataclass
from pathlib import Path

#: a build folder's name: the first 16 hex digits of the build's hash (dualopt.compiled.cache_dir)
_BUILD_NAME = re.compile(r"[0-9a-f]{16}")


def cache_root() -> Path:
    """The folder that holds one numba cache folder per engine build.

    ``$DUALOPT_CACHE_DIR/numba`` when the variable is set, else
    ``platformdirs.user_cache_dir("dualopt")/numba`` (``~/.cache/dualopt/numba`` on
    Linux without platformdirs). The folder need not exist.
    """
    base = os.environ.get("DUALOPT_CACHE_DIR")
    if not base:
        try:
            import platformdirs

            base = platformdirs.user_cache_dir("dualopt")
        except ImportError:  # pragma: no cover - platformdirs comes with the fast extra
            base = os.path.join(os.path.expanduser("~"), ".cache", "dualopt")
    return Path(base) / "numba"


@dataclass(frozen=True)
class Build:
    """One engine build's cache folder.

    Attributes
    ----------
    path : Path
        The folder.
    size : int
        Bytes of the files in it.
    files : int
        How many files it holds.
    modified : float
        The newest file's modification time (seconds since the epoch): when it was last written.
    current : bool
        True for the folder this installation compiles into and loads from.
    """

    path: Path
    size: int
    files: int
    modified: float
    current: bool


def current_build() -> Path | None:
    """The cache folder of this installation's engine build, or None (numba missing or caching off)."""
    try:
        from dualopt.compiled import cache_dir

        folder = cache_dir()
    except ImportError:
        return None
    return None if folder is None else Path(folder)


def builds() -> list[Build]:
    """Every build folder under :func:`cache_root`, the current one first, then newest first."""
    root = cache_root()
    if not root.is_dir():
        return []
    now = current_build()
    found = []
    for d in root.iterdir():
        if not (d.is_dir() and _BUILD_NAME.fullmatch(d.name)):
            continue
        size = files = 0
        newest = d.stat().st_mtime
        for f in d.rglob("*"):
            try:
                st = f.stat()
            except OSError:  # removed meanwhile (another process clearing)
                continue
            if stat.S_ISREG(st.st_mode):  # the stat already taken, not a second one
                size += st.st_size
                files += 1
                newest = max(newest, st.st_mtime)
        found.append(Build(d, size, files, newest, now is not None and d.resolve() == now.resolve()))
    return sorted(found, key=lambda b: (not b.current, -b.modified))


def clear(which: str = "old") -> list[Build]:
    """Remove cache folders; return those removed.

    Parameters
    ----------
    which : {"old", "all"}
        ``"old"``: every build but the current one (safe while this version runs: it
        never reads them). ``"all"``: the current one too; the next run compiles again.

    Raises
    ------
    ValueError
        ``which`` is neither ``"old"`` nor ``"all"``.
    """
    if which not in ("old", "all"):
        raise ValueError(f"which must be 'old' or 'all', not {which!r}")
    gone = [b for b in builds() if which == "all" or not b.current]
    for b in gone:
        shutil.rmtree(b.path, ignore_errors=True)
    return gone


def register_cli(subparsers) -> None:
    """Add ``dualopt cache [--clear {old,all}]`` to the CLI's subparsers."""
    p = subparsers.add_parser("cache", help="list the compiled engine's per-user cache folders, or clear them")
    p.add_argument("--clear", choices=("old", "all"), default=None,
                   help="remove the folders of other builds (old) or every folder (all; the next run "
                        "compiles again); default: only list them")
    p.set_defaults(func=cmd_cache)


def cmd_cache(args) -> int:
    """``dualopt cache``: one line per build folder (size, files, last written), or what was cleared."""
    import time

    from dualopt.resources import format_bytes

    if args.clear:
        gone = clear(args.clear)
        freed = sum(b.size for b in gone)
        print(f"removed {len(gone)} cache folder(s) under {cache_root()}, {format_bytes(freed)} freed")
        return 0
    found = builds()
    print(f"{cache_root()}: {len(found)} build folder(s), {format_bytes(sum(b.size for b in found))}")
    for b in found:
        when = time.strftime("%Y-%m-%d %H:%M", time.localtime(b.modified))
        mark = "current" if b.current else "old    "
        print(f"  {mark} {b.path.name}  {format_bytes(b.size):>9}  {b.files:5d} files  last written {when}")
    if any(not b.current for b in found):
        print("  (`dualopt cache --clear old` removes the old ones: this version never reads them)")
    return 0
