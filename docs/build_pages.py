"""Pages of the documentation written at build time (``docs/conf.py`` calls :func:`write_all`).

- ``generated/api/``: one page per module of ``dualopt`` (autodoc of every
  public definition, documented or not), so a new module is never missing;
- ``generated/notebooks/``: the chapter notebooks (``notebooks/ch*.py``,
  jupytext percent scripts) as pages: their text, then their code, not run;
- ``generated/gallery.md``: every thesis experiment with its figure and
  verdict, taken from a ``dualopt reproduce`` output folder when it has
  them (otherwise the claim alone, saying so).
"""

from __future__ import annotations

import json
import pkgutil
import re
import shutil
from pathlib import Path


def _write(path: Path, text: str) -> None:
    """Write only when the text changed (Sphinx then rebuilds only what changed)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text() != text:
        path.write_text(text)


def public_modules() -> list[str]:
    """Every importable module of dualopt except private ones and the generated code."""
    import dualopt

    names = ["dualopt"]
    for info in pkgutil.walk_packages(dualopt.__path__, "dualopt."):
        if any(part.startswith("_") for part in info.name.split(".")[1:]):
            continue
        names.append(info.name)
    return sorted(names)


def write_api(out: Path) -> None:
    mods = public_modules()
    for mod in mods:
        title = f"``{mod}``"
        body = f"{title}\n{'=' * len(title)}\n\n.. automodule:: {mod}\n"
        if mod == "dualopt":  # the package re-exports (lazily) what the modules below document
            body += "\n.. autofunction:: dualopt.list_names\n"
        else:  # every public definition, whether or not the module's __all__ names it
            body += "   :members:\n   :undoc-members:\n   :show-inheritance:\n   :ignore-module-all:\n"
        _write(out / "api" / f"{mod}.rst", body)
    toc = "\n".join(f"   {m}" for m in mods)
    _write(out / "api" / "index.rst", "API reference\n=============\n\nEvery public module of ``dualopt`` "
           "(``dualopt._generated`` is emitted by ``python -m derive --write`` and documented there).\n\n"
           f".. toctree::\n   :maxdepth: 1\n\n{toc}\n")


def write_notebooks(out: Path, root: Path) -> None:
    import jupytext

    pages = []
    for path in sorted((root / "notebooks").glob("ch*.py")):
        nb = jupytext.read(path)
        parts = []
        for cell in nb.cells:
            src = "".join(cell.source).strip()
            if not src:
                continue
            parts.append(src if cell.cell_type == "markdown" else f"```python\n{src}\n```")
        note = (f"\n\n*This page is the notebook `notebooks/{path.name}` (a jupytext script); open it with "
                "`jupytext --to notebook` or run it with `jupytext --execute`.*\n")
        _write(out / "notebooks" / f"{path.stem}.md", "\n\n".join(parts) + note)
        pages.append(path.stem)
    toc = "\n".join(pages)
    _write(out / "notebooks" / "index.md", "# Chapter notebooks\n\nOne notebook per chapter of the thesis: "
           "what the chapter does and its equations, then the experiments that reproduce its figures.\n\n"
           f"```{{toctree}}\n:maxdepth: 1\n\n{toc}\n```\n")


def _natural(name: str):
    return [(0, int(t), "") if t.isdigit() else (1, 0, t) for t in re.split(r"(\d+)", name)]


def write_gallery(out: Path, source: Path) -> None:
    from dualopt import registry

    registry.load_all()
    figures = out / "gallery"
    lines = ["# Gallery", "",
             "Every reproduced figure of the thesis with the claim it is judged against and the verdict computed "
             "from the data (`dualopt reproduce --all --out results` makes them; this page takes them from "
             f"`{source.name}/`).", ""]
    missing = []
    for exp_id in sorted((k for k in registry.EXPERIMENTS if not k.startswith("ext-")), key=_natural):
        exp = registry.EXPERIMENTS[exp_id]
        lines += [f"## {exp_id}", "", f"*{exp.caption}*", "", f"**Claim.** {exp.claim}", ""]
        record = source / f"{exp_id}.json"
        png = source / f"{exp_id}.png"
        if record.exists() and png.exists():
            verdict = json.loads(record.read_text()).get("verdict") or {}
            figures.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(png, figures / png.name)
            lines += [f"**Verdict: {verdict.get('status', '?')}.** {verdict.get('reason', '')}", "",
                      f"![{exp_id}](gallery/{png.name})", ""]
        else:
            missing.append(exp_id)
            lines += ["*Not reproduced in this build.*", ""]
    if missing:
        lines.insert(4, f"This build found no results for {len(missing)} of the experiments; run "
                        "`dualopt reproduce --all --out results` and rebuild to show them all.\n")
    _write(out / "gallery.md", "\n".join(lines) + "\n")


def write_all(out: Path, root: Path, gallery_source: Path) -> None:
    """Write every generated page under ``out``."""
    write_api(out)
    write_notebooks(out, root)
    write_gallery(out, gallery_source)


def one_numpydoc_template() -> None:
    """Compile numpydoc's docstring template once per build, not once per object.

    numpydoc 1.x (``docscrape_sphinx.get_doc_object``) makes a new jinja environment, and so
    compiles ``numpydoc_docstring.rst`` again, for every signature and docstring it renders:
    about 2500 compiles in this build, a fifth of its time. The template is a file of the
    installed numpydoc that does not change during a build, and every environment is made
    the same way, so the first compiled template serves every object.
    """
    from numpydoc import docscrape_sphinx

    base = docscrape_sphinx.SandboxedEnvironment
    if getattr(base, "_dualopt_shared", False):
        return
    compiled: dict = {}

    class OneTemplateEnvironment(base):  # type: ignore[misc, valid-type]
        _dualopt_shared = True

        def get_template(self, name, *args, **kwargs):
            if args or kwargs:  # a parent or globals given: not the call numpydoc makes
                return super().get_template(name, *args, **kwargs)
            if name not in compiled:
                compiled[name] = super().get_template(name)
            return compiled[name]

    docscrape_sphinx.SandboxedEnvironment = OneTemplateEnvironment
