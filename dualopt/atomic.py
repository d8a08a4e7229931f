"""Atomic writes and output-path checks: every file dualopt writes goes through here.

A write goes to a temporary file in the destination's own folder (so the
rename never crosses a file system), is flushed and ``fsync``-ed, then
replaces the destination with :func:`os.replace`, and the folder entry is
synced too. A reader, or a program killed mid-write, sees the old file or
the new one, never a partial one. A write that raises removes its temporary
file; only a process killed between the two steps (SIGKILL, power loss)
leaves a hidden ``.NAME.PID-HOST.XXXXXXXX.tmp.EXT`` file next to an intact
destination. A destination that is a device, FIFO or socket (``/dev/stdout``,
a named pipe) is written in place, since there is no file to replace; a
symbolic link is followed, so the file it names is replaced and the link
kept. The name records who was writing it (process id and a short
tag of the host name), so the next write of the same destination removes
the temporaries whose writer is provably gone: same host, and no process
with that id is alive (:func:`remove_dead_temporaries`). A temporary of a
live process, of another host sharing the folder, or in the old format
without a pid is left alone. A sweep also removes every temporary of its
folder once it holds the folder's lock (:func:`stale_temporaries`).

:func:`check_output` validates an output path before any work starts
(folder present and writable, not a folder where a file is expected, a
plot format matplotlib can write); :func:`check_distinct` refuses one file
named for two outputs. Both raise :class:`dualopt.errors.ConfigError`
naming the option.

JSON written or printed by dualopt is strict (:func:`json_text`): NaN
becomes ``null`` and infinities the strings ``"inf"``/``"-inf"``
(:func:`dualopt.result._jsonable`), and ``allow_nan=False`` makes any
leftover non-finite float an error rather than a ``NaN`` token.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import socket
import stat
import tempfile
from pathlib import Path

from dualopt.errors import ConfigError

#: Plot formats when matplotlib cannot be asked (it is a core dependency; this is a fallback).
_FALLBACK_PLOT_FORMATS = ("eps", "jpeg", "jpg", "pdf", "pgf", "png", "ps", "raw", "rgba", "svg", "svgz", "tif",
                          "tiff", "webp")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: Mode of the files we create: what ``open(path, "w")`` would give (mkstemp makes them 0600).
_FILE_MODE = 0o666 & ~_umask()


def _fsync_dir(folder: Path) -> None:
    """Make the rename durable (POSIX); a no-op where folders cannot be opened (Windows)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


#: The names :func:`temp_path` gives (``.NAME.`` + mkstemp's 8 random characters + ``.tmp`` + extension).
_TEMP_NAME = re.compile(r"\..+\.[A-Za-z0-9_]{8}\.tmp(\.[^./]*)?")
#: The writer's tag in those names: ``PID-HOST`` (HOST: 6 hex digits of the host name's SHA-1).
_WRITER = re.compile(r"\.(?P<pid>[0-9]+)-(?P<host>[0-9a-f]{6})\.[A-Za-z0-9_]{8}\.tmp(\.[^./]*)?")


def _host_tag() -> str:
    return hashlib.sha1(socket.gethostname().encode()).hexdigest()[:6]


def _name_max(folder) -> int:
    """The longest file name (bytes) the file system of ``folder`` takes (255 where it cannot be asked)."""
    try:
        return int(os.pathconf(folder, "PC_NAME_MAX"))
    except (OSError, ValueError, AttributeError):
        return 255


def _temp_head(path: Path, folder) -> str:
    """How the temporary names of ``path`` begin: ``.NAME``, or, when a temporary name would be longer
    than the file system allows, a shortened NAME ending in ``~`` and 8 hex digits of its SHA-1 (so that a
    name near the limit can still be written). The same for every writer, whatever its process id."""
    name = path.name
    # ".NAME" + ".PID-HOST." (pid up to 10 digits) + 8 random characters + ".tmp" + the extension
    room = _name_max(folder) - 1 - 19 - 8 - 4 - len(path.suffix.encode())
    if len(name.encode()) <= room:
        return f".{name}"
    short = name.encode()[: max(room - 9, 1)].decode(errors="ignore")
    return f".{short}~{hashlib.sha1(name.encode()).hexdigest()[:8]}"


def _alive(pid: int) -> bool:
    """Whether a process ``pid`` exists on this host (one of another user counts as alive)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError, OverflowError):
        return True  # exists but is not ours, or cannot be asked: keep its file
    return True


def remove_dead_temporaries(path) -> list[Path]:
    """Remove the temporaries of ``path`` whose writer is gone (killed mid-write); return them.

    Only names of :func:`temp_path` for this very destination are looked at,
    and only those written on this host by a process id that no longer
    exists: a live writer's file, another host's, or one without a pid in its
    name is never touched.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    head, host = _temp_head(path, folder), _host_tag()
    removed: list[Path] = []
    try:
        entries = [e for e in os.scandir(folder) if e.name.startswith(head)]
    except OSError:
        return removed
    for e in entries:
        m = _WRITER.fullmatch(e.name[len(head):])
        if (m is None or m["host"] != host or (m.group(3) or "") != path.suffix or _alive(int(m["pid"]))
                or not e.is_file(follow_symlinks=False)):
            continue
        with contextlib.suppress(OSError):
            os.unlink(e.path)
            removed.append(Path(e.path))
    return removed


def stale_temporaries(folder) -> list[Path]:
    """Temporary files of :func:`temp_path` in ``folder``, left by a process killed mid-write.

    Only a caller that owns the folder (a sweep holding its lock) may remove
    them: elsewhere another process may be writing one right now.
    """
    folder = Path(folder)
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.iterdir() if p.is_file() and _TEMP_NAME.fullmatch(p.name))


def is_special_file(path) -> bool:
    """True when ``path`` (a symbolic link followed) exists and is a device, FIFO or socket.

    Such a destination (``--out /dev/stdout``, a named pipe) is written in place:
    it holds no file to keep intact, and renaming a temporary file onto it would
    replace the special file itself.
    """
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return False
    return not (stat.S_ISREG(mode) or stat.S_ISDIR(mode))


@contextlib.contextmanager
def temp_path(path, allow_empty: bool = False, tidy: bool = True):
    """A temporary path next to ``path`` (same extension) for writers that take a path (``savefig``).

    On a clean exit the file written there is fsync-ed and replaces ``path``;
    an exception (or, unless ``allow_empty``, an empty file) leaves ``path``
    as it was and removes the temporary file. With ``tidy`` (the default) a
    successful write also removes the temporaries of ``path`` that killed
    writers left (:func:`remove_dead_temporaries`); a sweep's chunk files
    skip that (one folder scan per chunk) since the sweep tidies its folder
    under its lock.
    """
    path = Path(path)
    if is_special_file(path):
        # /dev/stdout, /dev/null, a named pipe: nothing to replace atomically, and a rename onto it
        # would replace the device node or pipe itself with a regular file (as root: /dev/null)
        yield path
        return
    if path.is_symlink():
        path = Path(os.path.realpath(path))  # replace the file the link names and keep the link
    folder = path.parent if str(path.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f"{_temp_head(path, folder)}.{os.getpid()}-{_host_tag()}.",
                               suffix=f".tmp{path.suffix}", dir=folder)
    os.close(fd)
    try:
        yield Path(tmp)
        with open(tmp, "rb+") as fh:
            if not allow_empty and not os.fstat(fh.fileno()).st_size:
                raise OSError(f"nothing was written for {path}")
            os.fsync(fh.fileno())
        os.chmod(tmp, _FILE_MODE)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_dir(folder)
    if tidy:
        remove_dead_temporaries(path)


@contextlib.contextmanager
def atomic_open(path, mode: str = "w", encoding: str = "utf-8", newline: str | None = None, tidy: bool = True):
    """Open a temporary file next to ``path``; on a clean exit it replaces ``path`` (:func:`temp_path`).

    Parameters
    ----------
    path : str or Path
        The destination.
    mode : {"w", "wb"}
    encoding : str
        For text mode.
    newline : str, optional
        For text mode, as :func:`open` takes it (``"\\n"``: the same bytes on every
        platform, as generated files need).
    tidy : bool
        Remove temporaries of ``path`` left by killed writers (:func:`temp_path`).

    Yields
    ------
    file object
        Leaving the ``with`` block without an exception fsyncs and renames
        the file onto ``path``; an exception removes it and leaves ``path``
        as it was.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open writes whole files: mode 'w' or 'wb', got {mode!r}")
    text = "b" not in mode
    with temp_path(path, allow_empty=True, tidy=tidy) as tmp, open(tmp, mode, encoding=encoding if text else None,
                                                        newline=newline if text else None) as fh:
        yield fh


def write_text(path, text: str, newline: str | None = None, tidy: bool = True) -> Path:
    """Write ``text`` to ``path`` atomically (``newline`` as :func:`open` takes it; ``tidy``:
    :func:`temp_path`); returns the path."""
    with atomic_open(path, "w", newline=newline, tidy=tidy) as fh:
        fh.write(text)
    return Path(path)


def write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    with atomic_open(path, "wb") as fh:
        fh.write(data)
    return Path(path)


#: what :func:`json_text` lays out over several lines (JSON-ready values hold these types exactly)
_CONTAINERS = frozenset((dict, list, tuple))


def json_text(obj, *, indent: int | str | None = None, ready: bool = False, **kwargs) -> str:
    """Strict JSON of ``obj`` (numpy values converted, NaN -> null, inf -> "inf"; never a NaN token).

    Parameters
    ----------
    obj : object
        What to write; converted by :func:`dualopt.result._jsonable` unless ``ready``.
    indent : int or str, optional
        Indented layout: an object, and a list holding objects or lists, one entry per line; a list of
        numbers, strings, booleans or nulls on one line (``[1.0, 2.5, null]``), so a long series is one
        line, not one line per number. Without it, everything on one line (``json.dumps``).
    ready : bool
        ``obj`` is JSON-ready already (e.g. what ``to_dict`` made): not converted a second time.
    **kwargs
        Further ``json.dumps`` options (``sort_keys``, ...).
    """
    from dualopt.result import _jsonable

    value = obj if ready else _jsonable(obj)
    if indent is None:
        return json.dumps(value, allow_nan=False, **kwargs)
    # the indented encoder of json is pure Python (about 1 s for a 10^4-step result); here json's C encoder
    # writes each line's content, and only the nesting is walked in Python
    encode = json.JSONEncoder(allow_nan=False, **kwargs).encode
    pad = " " * indent if isinstance(indent, int) else indent
    sort = bool(kwargs.get("sort_keys"))

    def flat(v) -> bool:  # a list on one line: no object or list inside (its types collected in C: fast)
        return not _CONTAINERS.intersection(map(type, v))

    def layout(v, depth: int) -> str:
        step = pad * (depth + 1)
        if isinstance(v, dict) and v:
            items = sorted(v.items()) if sort else v.items()
            inner = ",\n".join(f"{step}{encode(str(k))}: {layout(x, depth + 1)}" for k, x in items)
            return f"{{\n{inner}\n{pad * depth}}}"
        if isinstance(v, (list, tuple)) and not flat(v):
            if all(isinstance(x, (list, tuple)) and flat(x) for x in v):
                # rows of scalars (a vector series): encoded at once, one row per line; the split at "], [" is
                # right when it occurs only between rows (no string inside holds it)
                text, sep = encode(v)[1:-1], "], ["
                if text.count(sep) == len(v) - 1:
                    return f"[\n{step}" + text.replace(sep, f"],\n{step}[") + f"\n{pad * depth}]"
            inner = ",\n".join(f"{step}{layout(x, depth + 1)}" for x in v)
            return f"[\n{inner}\n{pad * depth}]"
        return encode(v)

    return layout(value, 0)


def write_json(path, obj, tidy: bool = True, **kwargs) -> Path:
    """Write ``obj`` as strict JSON (:func:`json_text`) to ``path`` atomically (``tidy``: :func:`temp_path`)."""
    return write_text(path, json_text(obj, **kwargs), tidy=tidy)


def save_figure(fig, path, **kwargs) -> Path:
    """``fig.savefig`` to ``path`` atomically, the format taken from the file's extension."""
    path = Path(path)
    fmt = kwargs.pop("format", None) or path.suffix.lstrip(".").lower() or "png"
    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, format=fmt, **kwargs)
    return path


def plot_formats() -> tuple[str, ...]:
    """File extensions matplotlib can save figures as (without the dot)."""
    try:
        from matplotlib.backend_bases import FigureCanvasBase
    except ImportError:  # pragma: no cover - matplotlib is a dependency
        return _FALLBACK_PLOT_FORMATS
    return tuple(sorted(FigureCanvasBase.get_supported_filetypes()))


def check_output(path, field: str, *, plot: bool = False, folder: bool = False) -> Path:
    """Validate an output path before any work starts.

    Parameters
    ----------
    path : str or Path
    field : str
        The option or argument that gave it (named by the error).
    plot : bool
        The path is a figure: its extension must be a format matplotlib writes.
    folder : bool
        The path is an output folder (created later, with its parents): the
        nearest existing ancestor must be a writable folder.

    Returns
    -------
    Path

    Raises
    ------
    ConfigError
        Naming ``field``: empty path, a folder where a file is expected (or
        a file where a folder is), a missing or unwritable parent folder, a
        read-only file, an unknown plot format.
    """
    if path is None or not str(path).strip():
        raise ConfigError(field, "needs a path")
    p = Path(path)
    if folder:
        if p.exists() and not p.is_dir():
            raise ConfigError(field, f"{p} is a file, not a folder")
        probe = p
        while not probe.exists():
            probe = probe.parent
        if not probe.is_dir():
            raise ConfigError(field, f"cannot create {p}: {probe} is a file")
        if not os.access(probe, os.W_OK | os.X_OK):
            raise ConfigError(field, f"folder {probe} is not writable")
        return p
    try:
        p.exists()
    except OSError as exc:  # a name too long for the file system, a loop of links: before any work
        raise ConfigError(field, f"cannot use {p}: {exc.strerror or exc}") from None
    if p.is_dir():
        raise ConfigError(field, f"{p} is a folder; give a file name")
    if is_special_file(p):  # written in place (temp_path): only the file itself must be writable
        if not os.access(p, os.W_OK):
            raise ConfigError(field, f"{p} is not writable")
    else:
        # a symbolic link: the write replaces the file it names, in that file's folder
        target = Path(os.path.realpath(p)) if p.is_symlink() else p
        parent = target.parent if str(target.parent) else Path(".")
        if not parent.is_dir():
            raise ConfigError(field, f"folder {parent} does not exist")
        if not os.access(parent, os.W_OK | os.X_OK):
            raise ConfigError(field, f"folder {parent} is not writable")
        if target.exists() and not os.access(target, os.W_OK):
            raise ConfigError(field, f"{p} is read-only; it is left as it is")
    if plot:
        fmt = p.suffix.lstrip(".").lower()
        formats = plot_formats()
        if fmt not in formats:
            raise ConfigError(field, f"unknown plot format {p.suffix or '(no extension)'!r} of {p}; "
                                     f"use one of {', '.join('.' + f for f in formats)}")
    return p


def _same(a: Path, b: Path) -> bool:
    if a.resolve() == b.resolve():
        return True
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def check_distinct(paths: dict) -> None:
    """Refuse one file named by two outputs: ``paths`` maps option name -> path (None skipped)."""
    given = [(name, Path(p)) for name, p in paths.items() if p is not None]
    for i, (name_a, a) in enumerate(given):
        for name_b, b in given[i + 1:]:
            if _same(a, b):
                raise ConfigError(name_b, f"{b} is also the {name_a} file; give each output its own path")


__all__ = [
    "atomic_open",
    "check_distinct",
    "check_output",
    "json_text",
    "plot_formats",
    "remove_dead_temporaries",
    "save_figure",
    "stale_temporaries",
    "temp_path",
    "write_bytes",
    "write_json",
    "write_text",
]
