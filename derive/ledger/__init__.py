"""The equation ledger: schema, loader, check runner and ``derive/ERRATA.md`` renderer.

``derive/ledger/chN.toml`` (N = 2..7) holds one table per numbered equation of
chapter N of He (1989) (``[eq."2.6'"]``, ``[eq."5.6b"]``, ...) plus a few unnumbered claims
(Lemma 1 of chapter 4, Note 1 and Theorem 7.1 of chapter 7, ...), marked
``unnumbered = true``.  Fields:

``section``, ``meaning``
    where the equation is and what it says, in one line;
``kind``
    ``definition`` | ``derived`` | ``claim`` | ``setup``;
``printed``
    the printed form, a sympy expression string parsed with
    :func:`derive.ledger.transcription.parse` (for vector, polynomial or matrix
    equations a scalar transcription, see that module).  Every ``printed`` field is
    compared with something: either the entry's check reads it
    (:func:`derive.ledger.common.printed_of`) and compares it with the derivation, or
    it must equal S's transcription of the same equation in
    :data:`derive.printed.PRINTED` (the one the ``s_compare`` checks use).  A
    printed form that neither happens to is not kept in the field (a ``note`` may
    quote it);
``derivation``
    where the derived side comes from (``module:function`` in ``derive``);
``check``
    the executable check, ``name`` or ``name:arg`` of
    :data:`derive.ledger.common.CHECKS`, defined in
    ``derive/ledger/chN.py`` beside the entries of chapter N (required unless not-checkable);
``method``
    ``symbolic`` | ``numeric`` | ``property`` | ``experiment`` | ``none``;
``status``
    ``verified`` | ``erratum`` | ``notation`` | ``fails`` | ``not-checkable``;
    always *computed* by the check (no check returns a fixed status); the
    ledger records the expected outcome and the test suite compares them;
``corrected``
    the corrected form (required for ``erratum`` and ``notation``);
``convention``
    for ``notation``: the convention under which the printed form is right
    (e.g. the regulator form y* = 0, a sign convention of a table);
``condition``
    for ``fails``: the condition under which the claim holds, where found;
``reason``
    for ``not-checkable``: why;
``implemented_in``
    ``module:function`` in dualopt that this entry's check exercises (calls, so that
    the check fails with that site broken: ``tests/test_ledger_breaks.py``), or
    ``not used`` (dualopt does not compute the equation itself), or ``not exercised``:
    the check tests the thesis's mathematics with a computation of its own and calls
    no dualopt code, although dualopt relies on the equation;
``used_in``
    for ``not exercised`` (and only then): the dualopt ``module:function`` that
    relies on the equation, which this entry's check does not test.

One rule decides between ``verified``, ``erratum`` and ``notation``, for every
entry: the printed formula is read literally, in the project's conventions
(``docs/conventions.md``).  If the literal reading equals the derivation, the
entry is ``verified``.  If it differs, however small the slip (a misplaced
bracket, an index off by one, a dropped constant that leaves the minimiser
unchanged), it is an ``erratum`` with its ``corrected`` form, even when the
claim that the formula serves still holds.  Only where the printed formula is
right under a different, stated convention of its own section (the regulator
form y* = 0; a sign convention that conflicts with a table) is it ``notation``:
the check computes both readings and finds the printed one equal to the
derivation under that convention only.

``python -m derive ledger`` runs every check, compares its computed status
with the recorded one and writes ``derive/ERRATA.md``; it exits 1 if any
computed status differs from the ledger.
"""

from __future__ import annotations

import argparse
import re
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from . import ch2, ch3, ch4, ch5, ch6, ch7  # noqa: F401  (register the checks)
from .common import Result, printed_use, register_printed, run_check
from .transcription import parse

__all__ = ["Entry", "load", "validate", "expected_ids", "run_all", "render", "main"]

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
#: one file per chapter, beside the checks of that chapter
LEDGER_FILES = tuple(HERE / f"ch{c}.toml" for c in range(2, 8))
ERRATA = HERE.parent / "ERRATA.md"
#: the thesis, relative to the repository root
THESIS_REL = Path("..") / "shared" / "thesis.md"

KINDS = ("definition", "derived", "claim", "setup")
STATUSES = ("verified", "erratum", "notation", "fails", "not-checkable")
METHODS = ("symbolic", "numeric", "property", "experiment", "none")
REQUIRED = ("section", "meaning", "kind", "status", "method", "implemented_in")
#: ``implemented_in`` / ``used_in``: one or more ``module:function``, comma separated
_SITES_RE = re.compile(r"^[\w.]+:[\w.]+(, [\w.]+:[\w.]+)*$")

#: An equation tag in thesis.md: ``(N.M[letter][']``) right after ``\dots``, ``...``,
#: ``\quad``/``\qquad`` or a ``$`` (end of a display or inline formula).  Plain
#: references in running text ("see (4.10)") are not preceded by these.
TAG_RE = re.compile(r"(?:\\dots|\.\.\.|\\quad|\\qquad|\$)\s*\((\d\.\d+[a-z]?'?)\)")


@dataclass
class Entry:
    id: str
    data: dict
    result: Result | None = field(default=None)

    def __getitem__(self, k):
        return self.data[k]

    def get(self, k, default=None):
        return self.data.get(k, default)


def sort_key(eid: str):
    m = re.match(r"(\d)\.(\d+)([a-z]?)('?)$", eid)
    if m:
        return (int(m.group(1)), int(m.group(2)), m.group(3), m.group(4), "")
    m = re.search(r"\((\d)\.(\d+)", eid)
    c, n = (int(m.group(1)), int(m.group(2))) if m else (9, 0)
    return (c, n, "~", "", eid)


def load(paths: tuple[Path, ...] = LEDGER_FILES) -> list[Entry]:
    """Every entry of the chapter files, sorted by equation number (ids must be unique across files).

    The ``printed`` fields are handed to :func:`derive.ledger.common.register_printed`,
    so the checks that compare them read them from here.
    """
    entries = []
    for path in paths:
        with open(path, "rb") as f:
            entries += [Entry(k, v) for k, v in tomllib.load(f)["eq"].items()]
    register_printed({e.id: e["printed"] for e in entries if e.get("printed")})
    return sorted(entries, key=lambda e: sort_key(e.id))


def expected_ids(thesis: Path) -> list[str]:
    """Every equation tag of chapters 2-7 (from "Chapter Two" to "Chapter 8")."""
    t = thesis.read_text(encoding="utf-8")
    start = t.index("Chapter Two\n")
    end = t.index("Chapter 8\n\nSummary")
    return sorted(set(TAG_RE.findall(t[start:end])), key=sort_key)


def validate(entries: list[Entry]) -> list[str]:
    """Schema problems (empty list if none)."""
    errs = []
    seen = set()
    for e in entries:
        d = e.data
        if e.id in seen:
            errs.append(f"{e.id}: duplicate id")
        seen.add(e.id)
        for k in REQUIRED:
            if not isinstance(d.get(k), str) or not d.get(k):
                errs.append(f"{e.id}: missing {k}")
        if d.get("kind") not in KINDS:
            errs.append(f"{e.id}: bad kind {d.get('kind')!r}")
        st = d.get("status")
        if st not in STATUSES:
            errs.append(f"{e.id}: bad status {st!r}")
        if d.get("method") not in METHODS:
            errs.append(f"{e.id}: bad method {d.get('method')!r}")
        if st == "not-checkable":
            if not d.get("reason"):
                errs.append(f"{e.id}: not-checkable without a reason")
        elif not d.get("check"):
            errs.append(f"{e.id}: {st} without a check")
        if d.get("kind") == "derived" and not d.get("derivation"):
            errs.append(f"{e.id}: derived without derivation")
        if d.get("kind") == "claim" and st != "not-checkable" and not d.get("sampling"):
            errs.append(f"{e.id}: claim without sampling")
        if st in ("erratum", "notation") and not d.get("corrected"):
            errs.append(f"{e.id}: {st} without corrected form")
        if (st == "notation") != bool(d.get("convention")):
            errs.append(f"{e.id}: a convention is stated for, and only for, status notation")
        if d.get("printed"):
            try:
                parse(d["printed"])
            except Exception as exc:  # noqa: BLE001
                errs.append(f"{e.id}: printed does not parse: {exc}")
        impl = d.get("implemented_in", "")
        if impl not in ("not used", "not exercised") and not _SITES_RE.match(impl):
            errs.append(f"{e.id}: implemented_in must be 'module:function', 'not used' or 'not exercised': {impl!r}")
        if (impl == "not exercised") != ("used_in" in d):
            errs.append(f"{e.id}: used_in is stated for, and only for, implemented_in = 'not exercised'")
        elif "used_in" in d and not _SITES_RE.match(d["used_in"]):
            errs.append(f"{e.id}: used_in must be 'module:function': {d['used_in']!r}")
    return errs


def run_entry(e: Entry) -> Result:
    if e["status"] == "not-checkable" and not e.get("check"):
        return Result("not-checkable", e["reason"])
    return run_check(e["check"])


def run_all(entries: list[Entry] | None = None) -> list[Entry]:
    entries = load() if entries is None else entries
    for e in entries:
        e.result = run_entry(e)
    return entries


def printed_problems(entries: list[Entry]) -> list[str]:
    """Entries whose ``printed`` field is compared with nothing, or differs from S's transcription.

    Run after the checks (:func:`run_all`): a check that reads the field is recorded
    by :func:`derive.ledger.common.printed_of`.
    """
    return [f"{e.id}: {how}" for e in entries if e.get("printed")
            for how in [printed_use(e.id, e.get("check", ""))] if not how.startswith("compared")]


def _esc(s) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")


def _implemented(e: Entry) -> str:
    """The ``implemented in`` text: what the check exercises, or where dualopt uses what it does not test."""
    if e["implemented_in"] == "not exercised":
        return f"not exercised by the check (mathematics only); used in {e['used_in']}"
    return e["implemented_in"]


def render(entries: list[Entry]) -> str:
    kinds = {k: 0 for k in KINDS}
    stats = {s: 0 for s in STATUSES}
    table = {(k, s): 0 for k in KINDS for s in STATUSES}
    for e in entries:
        kinds[e["kind"]] += 1
        stats[e["status"]] += 1
        table[(e["kind"], e["status"])] += 1
    mism = [e for e in entries if e.result is not None and e.result.status != e["status"]]
    L = [
        "<!-- Generated by `python -m derive ledger` from derive/ledger/chN.toml -- DO NOT EDIT. -->",
        "# Equation ledger and errata: He (1989), chapters 2-7",
        "",
        "Every numbered equation of chapters 2-7 (ids as printed), classified and",
        "checked by an executable check in `derive/ledger/chN.py` (symbolic",
        "identity, numeric identity at seeded random points, property test or small",
        "experiment).  Derived forms come from `derive/topics.py` (and",
        "`derive/errata.py`) or from the checks themselves.  Printed forms come from",
        "`derive/printed.py` (S's transcriptions) and the `printed` fields of",
        "`derive/ledger/chN.toml`; every `printed` field is either read by its check or",
        "equal to S's transcription of the same equation (the test suite enforces it).",
        "Status rule: a printed formula read literally that differs from the derivation",
        "is an erratum however small the slip; `notation` marks a form that is right",
        "only under a stated convention of its section (regulator y* = 0, a sign",
        "convention).  The code in `dualopt/` implements the derived (corrected) forms.",
        "\"Implemented in\" names the dualopt code an entry's check calls (the test suite",
        "breaks it there and watches the check fail); \"not exercised\" marks a check of the",
        "mathematics alone, with the dualopt code that relies on the equation but is not",
        "tested by that check.",
        "Unnumbered claims checked as well are listed with descriptive ids.",
        "",
        f"{len(entries)} entries ({sum(1 for e in entries if not e.get('unnumbered'))} numbered "
        f"equations).  Computed status differs from the recorded one for {len(mism)} entries"
        + (": " + ", ".join(e.id for e in mism) if mism else "") + ".",
        "",
        "## Counts",
        "",
        "| kind \\ status | " + " | ".join(STATUSES) + " | total |",
        "|---|" + "---|" * (len(STATUSES) + 1),
    ]
    for k in KINDS:
        L.append(f"| {k} | " + " | ".join(str(table[(k, s)]) for s in STATUSES) + f" | {kinds[k]} |")
    L.append("| total | " + " | ".join(str(stats[s]) for s in STATUSES) + f" | {len(entries)} |")

    def block(e: Entry, label: str):
        r = e.result
        out = [f"### ({e.id}) {e['meaning']}", "",
               f"- section {e['section']}, kind {e['kind']}, status **{e['status']}**; check "
               f"`{e.get('check', '')}` ({e['method']})"]
        if e.get("printed"):
            out.append(f"- printed: `{e['printed']}`")
        if e.get("corrected"):
            out.append(f"- corrected: {e['corrected']}")
        if e.get("convention"):
            out.append(f"- right under the convention: {e['convention']}")
        if e.get("condition"):
            out.append(f"- holds when: {e['condition']}")
        if r is not None and r.input:
            out.append(f"- {label}: {r.input}")
            out.append(f"  - printed / claimed: {r.printed_value}")
            out.append(f"  - derived / actual: {r.derived_value}")
        if r is not None:
            out.append(f"- check result: {r.detail}")
        if e.get("note"):
            out.append(f"- note: {e['note']}")
        out.append(f"- implemented in: {_implemented(e)}")
        out.append("")
        return out

    L += ["", "## Errata (printed formula differs from the derivation)", ""]
    for e in entries:
        if e["status"] == "erratum":
            L += block(e, "input")
    L += ["## Notation (right only under a stated convention of the section)", ""]
    for e in entries:
        if e["status"] == "notation":
            L += block(e, "input")
    L += ["## Failing claims (do not hold as stated)", ""]
    for e in entries:
        if e["status"] == "fails":
            L += block(e, "counterexample")
    L += ["## Not checkable", ""]
    for e in entries:
        if e["status"] == "not-checkable":
            L.append(f"- ({e.id}) {e['meaning']}: {e['reason']}")
    L += ["", "## Full table", "",
          "| id | section | kind | status | meaning | check | implemented in |",
          "|---|---|---|---|---|---|---|"]
    for e in entries:
        L.append(f"| {_esc(e.id)} | {_esc(e['section'])} | {e['kind']} | {e['status']} | {_esc(e['meaning'])} | "
                 f"`{_esc(e.get('check', '') or '-')}` | {_esc(_implemented(e))} |")
    return "\n".join(L) + "\n"


def write_atomic(out: Path, text: str) -> None:
    """Write ``text`` to ``out`` atomically (a reader or a killed run sees the old file or the new one).

    Parameters
    ----------
    out : Path
        The destination (derive/ERRATA.md by default); its folder is made if missing.
    text : str
        The rendered ledger.

    Notes
    -----
    The ledger checks the implementation and may import dualopt; it goes through
    :func:`derive.build.write_text_atomic` (:func:`dualopt.atomic.write_text`), the one
    atomic write of ``derive``, which imports dualopt only when it writes.
    """
    from ..build import write_text_atomic

    write_text_atomic(Path(out), text)


def write(out: Path = ERRATA) -> tuple[str, list[Entry]]:
    """Run every check, render the ledger and write it atomically to ``out``; return the text and entries."""
    entries = run_all()
    text = render(entries)
    write_atomic(out, text)
    return text, entries


# ----------------------------------------------------------------------------- CLI


def configure(p: argparse.ArgumentParser) -> None:
    p.description = "Run every check of derive/ledger/chN.toml and write derive/ERRATA.md."
    p.add_argument("--out", type=Path, default=ERRATA, help="where to write (default derive/ERRATA.md)")
    p.add_argument("--only", default=None, help="comma-separated ids: run only these (no file written)")


def _unwritable(out: Path) -> str | None:
    """Why ``--out`` cannot be written (checked before the checks run, which take minutes), or None."""
    import os

    folder = out.parent if str(out.parent) else Path(".")
    if out.is_dir():
        return "is a folder, not a file"
    if not folder.is_dir():
        return f"its folder {folder} does not exist"
    if not os.access(folder, os.W_OK):
        return f"its folder {folder} is not writable"
    return None


def main(args: argparse.Namespace) -> int:
    why = None if args.only else _unwritable(Path(args.out))
    if why:
        print(f"--out {args.out}: {why}", file=sys.stderr)
        return 2
    entries = load()
    errs = validate(entries)
    if errs:
        print("\n".join(errs), file=sys.stderr)
        return 1
    if args.only:
        want = set(args.only.split(","))
        bad = 0
        for e in entries:
            if e.id in want:
                r = run_entry(e)
                flag = "ok" if r.status == e["status"] else f"MISMATCH (ledger: {e['status']})"
                print(f"({e.id}) {r.status} {flag}: {r.detail}")
                bad += r.status != e["status"]
        return 1 if bad else 0
    entries = run_all(entries)
    text = render(entries)
    try:
        write_atomic(args.out, text)
    except OSError as exc:
        print(f"--out {args.out}: cannot write it ({exc.strerror or exc})", file=sys.stderr)
        return 2
    mism = [e for e in entries if e.result.status != e["status"]]
    for e in mism:
        print(f"({e.id}) computed {e.result.status}, ledger says {e['status']}: {e.result.detail}",
              file=sys.stderr)
    unused = printed_problems(entries)
    for line in unused:
        print(f"printed field: {line}", file=sys.stderr)
    counts = {s: sum(e["status"] == s for e in entries) for s in STATUSES}
    try:
        shown = args.out.resolve().relative_to(ROOT)
    except ValueError:
        shown = args.out
    print(f"wrote {shown} ({len(entries)} entries: "
          + ", ".join(f"{v} {k}" for k, v in counts.items()) + ")")
    return 1 if mism or unused else 0
