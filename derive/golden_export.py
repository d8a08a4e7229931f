"""``python -m derive golden --out DIR``: the golden vectors as JSON and CSV, for ports.

For each topic (all, or those named with ``--topic``) it writes

``DIR/<topic>.json``
    ``{"topic", "header": {generator, sympy, mpmath, input_hash, expressions_hash},
    "bound", "functions": {name: {"args", "outputs", "cases": [{"case", "inputs",
    "values", "scales"}]}}, "excluded"}``; ``inputs`` are numbers (exact doubles),
    ``values`` decimal strings with 40 significant digits (``"inf"``/``"-inf"`` for the
    exact limits), ``scales`` the condition scales the error is measured against;
``DIR/<topic>.<function>.csv``
    one row per case: ``case``, the arguments, the values, ``scale_<output>`` columns.

The vectors are the committed ones (dualopt/_generated/golden/); a stale file is exported
as it is, with a note on stderr.  Bad input (an unknown topic, a DIR that cannot be
written) prints one line and exits 2.  Files are written atomically.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import sys
from pathlib import Path

__all__ = ["configure", "main", "export"]


def configure(p: argparse.ArgumentParser) -> None:
    p.description = "Write the golden vectors as JSON and CSV (for testing a port)."
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--topic", action="append", default=None, metavar="TOPIC",
                   help="a topic to export (repeatable; default: all)")


def _json_text(g, bound: float) -> str:
    funcs = {}
    by = g.by_func()
    for name, (args, outs) in g.signatures.items():
        funcs[name] = {
            "args": list(args),
            "outputs": list(outs),
            "cases": [{"case": c.label, "inputs": list(c.inputs), "values": list(c.values),
                       "scales": list(c.scales)} for c in by.get(name, [])],
        }
    doc = {
        "topic": g.topic,
        "header": g.header,
        "bound": bound,
        "error": "|got - want| / scale; where want is infinite or scale is 0, got must equal want",
        "functions": funcs,
        "excluded": [{"function": c.func, "case": c.label, "inputs": list(c.inputs), "reason": why}
                     for c, why in g.excluded],
    }
    return json.dumps(doc, indent=1) + "\n"


def _csv_text(g, name: str) -> str:
    args, outs = g.signatures[name]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["case", *args, *outs, *(f"scale_{o}" for o in outs)])
    for c in g.by_func().get(name, []):
        w.writerow([c.label, *(repr(x) for x in c.inputs), *c.values, *c.scales])
    return buf.getvalue()


def export(out: Path, topics: list[str] | None = None) -> list[Path]:
    """Write the files for ``topics`` (default: all) under ``out``; return their paths.

    Raises ``ValueError`` for an unknown topic and ``OSError`` for an unwritable folder,
    both before anything is written.
    """
    from . import build
    from .golden_check import BOUND

    state = build.golden_state()
    names = list(state) if not topics else topics
    unknown = [t for t in names if t not in state]
    if unknown:
        raise ValueError(f"unknown topic {unknown[0]!r} (known: {', '.join(state)})")
    missing = [t for t in names if state[t].parsed is None]
    if missing:
        raise ValueError(f"no readable golden vectors for {missing[0]!r}: "
                         "run `python -m derive --write`")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OSError(f"--out {out}: not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".derive-golden-write-test"
        probe.write_text("")  # raises OSError for a folder that cannot be written
        probe.unlink()
    except OSError as exc:  # name the option, not only the OS's words
        raise OSError(f"--out {out}: cannot create or write this folder ({exc.strerror or exc})") from exc
    files: dict[Path, str] = {}
    for t in names:
        g = state[t].parsed
        if state[t].stale:
            print(f"note: golden vectors of {t} are stale ({state[t].stale}); exporting the "
                  "committed ones", file=sys.stderr)
        files[out / f"{t}.json"] = _json_text(g, BOUND)
        for name in g.signatures:
            files[out / f"{t}.{name}.csv"] = _csv_text(g, name)
    for p, text in files.items():
        build.write_text_atomic(p, text)
    return list(files)


def main(args: argparse.Namespace) -> int:
    try:
        paths = export(args.out, args.topic)
    except (ValueError, OSError) as exc:
        print(f"derive golden: {exc}", file=sys.stderr)
        return 2
    topics = {p.name.split(".")[0] for p in paths}
    print(f"derive golden: wrote {len(paths)} file(s) for {len(topics)} topic(s) to {args.out}")
    return 0
