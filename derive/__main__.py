"""``python -m derive``: regenerate or check the generated code.

    python -m derive --check     compare a fresh derivation with the committed tree,
                                 text and values (golden vectors); exit status:
                                   0  identical (lines recording a sympy/mpmath
                                      version are ignored)
                                   3  text differs, but every target (numpy, scalar
                                      kernels, numba-compiled kernels, C99)
                                      reproduces the golden vectors:
                                      harmless; the diff is printed
                                   1  a value changed: table of the functions that
                                      miss, with their worst input
    python -m derive --write     regenerate dualopt/_generated/ (golden vectors
                                 recomputed only where stale) and derive/*.md

    python -m derive golden --out DIR [--topic T]
                                 export the golden vectors as JSON and CSV

Subcommands (``ledger``, ``golden``) register through :data:`SUBCOMMANDS`:
a mapping ``name -> (configure(subparser), run(args) -> int)``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

#: name -> (add_arguments(parser), run(args) -> exit status)
SUBCOMMANDS: dict[
    str, tuple[Callable[[argparse.ArgumentParser], None], Callable[[argparse.Namespace], int]]
] = {}


def _ledger_configure(p: argparse.ArgumentParser) -> None:
    from . import ledger

    ledger.configure(p)


def _ledger_run(args: argparse.Namespace) -> int:
    from . import ledger

    return ledger.main(args)


SUBCOMMANDS["ledger"] = (_ledger_configure, _ledger_run)  # issue 9: the equation ledger


def _golden_configure(p: argparse.ArgumentParser) -> None:
    from . import golden_export

    golden_export.configure(p)


def _golden_run(args: argparse.Namespace) -> int:
    from . import golden_export

    return golden_export.main(args)


SUBCOMMANDS["golden"] = (_golden_configure, _golden_run)  # export the golden vectors (JSON, CSV)


class _Parser(argparse.ArgumentParser):
    """Bad arguments: one line on stderr and exit 2 (no usage block)."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m derive", description=__doc__.split("\n")[0],
                formatter_class=argparse.RawDescriptionHelpFormatter)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--check", action="store_true",
                   help="text and golden-vector check (exit 0 identical, 3 harmless, 1 value changed)")
    g.add_argument("--write", action="store_true", help="regenerate the files")
    p.add_argument("--root", type=Path, default=None,
                   help="repository root to check/write (default: this checkout)")
    p.add_argument("--no-c", action="store_true",
                   help="--check: do not compile and run the C99 harness")
    p.add_argument("--no-numba", action="store_true",
                   help="--check: do not compile the kernels with numba (checked when numba is installed)")
    if SUBCOMMANDS:
        sub = p.add_subparsers(dest="command")
        for name, (configure, _run) in SUBCOMMANDS.items():
            configure(sub.add_parser(name))
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    cmd = getattr(args, "command", None)
    if cmd:
        return SUBCOMMANDS[cmd][1](args)
    from . import build

    root = args.root if args.root is not None else build.ROOT
    if not Path(root).is_dir():
        print(f"python -m derive: error: --root {root}: not a directory", file=sys.stderr)
        return 2
    if args.write:
        changed = build.write(root)
        for rel in changed:
            print(f"wrote {rel}")
        print(f"{len(changed)} file(s) changed")
        return 0
    if args.check:
        res = build.semantic_check(root, c_check=not args.no_c, numba_check=not args.no_numba)
        if res.status != build.IDENTICAL and res.diff:
            sys.stdout.write(res.diff)
        if res.status == build.VALUE_CHANGED:
            from .golden_check import format_table

            sys.stdout.write(format_table(res.results))
        for note in res.notes:
            print(f"note: {note}")
        print(res.summary, file=sys.stderr if res.status == build.VALUE_CHANGED else sys.stdout)
        return res.status
    parser.print_help()
    return 2


if __name__ == "__main__":
    try:
        import sympy  # noqa: F401 - every derivation needs it; say which extra installs it
    except ImportError:
        sys.exit("python -m derive needs sympy: pip install 'dualopt[derive]'")
    sys.exit(main())
