"""Sphinx configuration of the dualopt documentation.

Sphinx with numpydoc, because every docstring of the package is numpydoc
already (the project's convention) and Sphinx's ``-W`` turns every warning
into an error; myst-parser lets the guide and the existing notes stay
Markdown. Three kinds of page are written at build time into
``docs/generated/`` (never committed): one API page per module, the chapter
notebooks (from the jupytext scripts in ``notebooks/``), and the gallery
(from the results of ``dualopt reproduce``, see ``gallery_source``).
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(DOCS))

import build_pages  # noqa: E402 - docs/build_pages.py, next to this file

from dualopt import __version__  # noqa: E402

project = "dualopt"
author = "dualopt contributors"
copyright = "2026, dualopt contributors"
release = version = __version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "myst_parser",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "README.md"]
myst_enable_extensions = ["dollarmath", "amsmath"]
myst_heading_anchors = 3
numpydoc_show_class_members = False
numpydoc_xref_param_type = False
autodoc_member_order = "bysource"
autodoc_typehints = "none"  # the numpydoc Parameters sections carry the types
html_theme = "alabaster"
html_static_path: list[str] = []

#: Where the gallery takes its figures and verdicts: the ``--out`` folder of ``dualopt reproduce``.
gallery_source = Path(os.environ.get("DUALOPT_RESULTS", ROOT / "results"))

build_pages.write_all(DOCS / "generated", ROOT, gallery_source)


# Spans left alone: inline literals and roles (``x``, :math:`y^*`), and real emphasis / strong text.
_PROTECTED = re.compile(r"(``.*?``|`[^`]*`|(?<![\w*\\])\*\*?[^\s*](?:[^*]*?[^\s*\\])?\*\*?(?![\w*]))", re.S)
_SUB_ITEM = re.compile(r"^(\s*)(\d+[a-z])\. ")  # "3a." is no enumerator: it joins the item above


_PARAM_STARS = re.compile(r"^\s*\*{1,2}\w+\s*(:.*)?$")  # a numpydoc "*args" / "**kwargs" entry


def _escape_stars(text: str) -> str:
    """Escape every ``*`` that reST would read as unmatched markup: ``y*``, ``*args``, ``2 * x``.

    Kept: bullets (``*`` opening a line before a space) and numpydoc ``**kwargs`` entries.
    """
    out = []
    for line in text.split("\n"):
        if _PARAM_STARS.match(line):
            out.append(line)
            continue
        chars = list(line)
        for j, c in enumerate(line):
            if c != "*" or (j and line[j - 1] == "\\"):
                continue
            bullet = not line[:j].strip() and line[j + 1: j + 2] in (" ", "")
            if not bullet:
                chars[j] = "\\*"
        out.append("".join(chars))
    return "\n".join(out)


def _escape_plain(text: str) -> str:
    """Escape ``|x|`` (absolute values, not substitutions) and stray ``*`` outside protected spans."""
    parts = _PROTECTED.split(text)
    for i in range(0, len(parts), 2):  # even parts are outside the protected spans
        parts[i] = _escape_stars(re.sub(r"(?<!\\)\|", r"\\|", parts[i]))
    return "".join(parts)


def plain_text_docstrings(app, what, name, obj, options, lines):
    """Read the package's plain-text habits as the text means them.

    The docstrings write |u| for an absolute value and y* for the reference,
    as the thesis does, a one-line ``.. math::`` followed directly by prose,
    and sub-steps such as ``3a.``; reStructuredText reads those as
    substitutions, emphasis, a directive that swallows the next line, and a
    broken list. Fix them here (outside math blocks and code), so the
    docstrings stay as they read in ``help()``.
    """
    out: list[str] = []
    paragraph: list[str] = []
    in_block, block_indent = False, 0

    def flush():
        if paragraph:
            out.extend(_escape_plain("\n".join(paragraph)).split("\n"))
            paragraph.clear()

    for i, line in enumerate(lines):
        stripped = line.lstrip()
        indent = len(line) - len(stripped)
        if in_block and stripped and indent <= block_indent:
            in_block = False
            if out and out[-1].strip():
                out.append("")  # a directive's block ends at a blank line in reST, not at the dedent
        if in_block:
            out.append(line)
            continue
        sub = _SUB_ITEM.match(line)
        if sub and paragraph:
            line = f"{sub.group(1)}   {sub.group(2)}. {line[sub.end():]}"
        if stripped.startswith(".."):
            flush()
            out.append(line)
            one_line_math = stripped.startswith(".. math::") and stripped != ".. math::"
            nxt = lines[i + 1] if i + 1 < len(lines) else ""
            if one_line_math and nxt.strip() and len(nxt) - len(nxt.lstrip()) <= indent:
                out.append("")  # the directive ends here; the next line is prose
            else:
                in_block, block_indent = True, indent
            continue
        if stripped.endswith("::"):
            paragraph.append(line)
            flush()
            in_block, block_indent = True, indent
            continue
        if not stripped:
            flush()
            out.append(line)
            continue
        paragraph.append(line)
    flush()
    lines[:] = out


def setup(app):
    build_pages.one_numpydoc_template()
    app.connect("autodoc-process-docstring", plain_text_docstrings, priority=100)  # before numpydoc
