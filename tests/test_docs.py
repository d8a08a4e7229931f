"""The documentation site builds with warnings as errors, documents every public definition,
and its gallery shows a reproduced figure with its verdict."""

from __future__ import annotations

import importlib
import inspect
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    pytest.importorskip("sphinx")
    pytest.importorskip("numpydoc")
    pytest.importorskip("myst_parser")
    pytest.importorskip("jupytext")
    from dualopt.cli import main

    results = tmp_path_factory.mktemp("results")
    assert main(["reproduce", "fig3.8", "--out", str(results)]) == 0
    out = tmp_path_factory.mktemp("html")
    env = dict(os.environ, DUALOPT_RESULTS=str(results), MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-E", "-b", "html",
                           str(ROOT / "docs"), str(out)], capture_output=True, text=True, env=env, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-4000:]
    return out


def _build_pages():
    """docs/build_pages.py, imported from docs/ without leaving docs/ on sys.path."""
    sys.path.insert(0, str(ROOT / "docs"))
    try:
        import build_pages
    finally:
        sys.path.remove(str(ROOT / "docs"))
    return build_pages


def test_every_public_definition_is_in_the_api_reference(site):
    from sphinx.util.inventory import InventoryFile

    public_modules = _build_pages().public_modules
    with open(site / "objects.inv", "rb") as f:
        inv = InventoryFile.load(f, "", lambda base, uri: uri)
    documented = {name for table in inv.data.values() for name in table} if hasattr(inv, "data") else \
        {name for table in inv.values() for name in table}
    missing = []
    for mod_name in public_modules():
        mod = importlib.import_module(mod_name)
        assert mod_name in documented, mod_name
        for name, obj in vars(mod).items():
            if name.startswith("_") or not (inspect.isfunction(obj) or inspect.isclass(obj)):
                continue
            if getattr(obj, "__module__", None) == mod_name and f"{mod_name}.{name}" not in documented:
                missing.append(f"{mod_name}.{name}")
    assert not missing, missing


def test_gallery_shows_verdict_and_figure(site):
    page = (site / "generated" / "gallery.html").read_text()
    assert "Verdict: holds" in page and "fig3.8.png" in page
    assert (site / "_images" / "fig3.8.png").exists()
    assert "Not reproduced in this build" in page  # the others, said so rather than left out


def test_notebook_pages_explain_before_the_code(site):
    for ch in ("ch3", "ch4", "ch5", "ch6", "ch7"):
        page = (site / "generated" / "notebooks" / f"{ch}.html").read_text()
        head = page[: page.find('<div class="highlight')]
        method = head[head.find("The method"):]
        assert "The method" in head, f"{ch}: no method section before the code"
        assert method.count("<p>") >= 3 and method.count("math notranslate") >= 2, \
            f"{ch}: the method section needs a few paragraphs and its equations"


def test_every_public_function_and_class_has_a_docstring():
    """The API reference is made from docstrings: none of the public module-level definitions may lack one.

    Methods are counted and shown as a warning (an override inherits its base's docstring, as in help()).
    """
    import warnings

    public_modules = _build_pages().public_modules
    missing, methods = [], []
    for mod_name in public_modules():
        mod = importlib.import_module(mod_name)
        for name, obj in vars(mod).items():
            if name.startswith("_") or getattr(obj, "__module__", None) != mod_name:
                continue
            if not (inspect.isfunction(obj) or inspect.isclass(obj)):
                continue
            if not inspect.getdoc(obj):
                missing.append(f"{mod_name}.{name}")
            if inspect.isclass(obj):
                methods += [f"{mod_name}.{name}.{m}" for m, v in vars(obj).items()
                            if not m.startswith("_") and (inspect.isfunction(v) or isinstance(v, property))
                            and not inspect.getdoc(getattr(obj, m))]
    assert not missing, f"public definitions without a docstring: {missing}"
    if methods:
        warnings.warn(f"{len(methods)} public methods without a docstring: {', '.join(methods[:12])}, ...",
                      stacklevel=1)


def test_numpydoc_template_is_compiled_once_per_build():
    """docs/conf.py (build_pages.one_numpydoc_template) makes numpydoc render every object with one compiled template (a fifth of the build's time)."""
    pytest.importorskip("numpydoc")
    from numpydoc import docscrape_sphinx

    one_numpydoc_template = _build_pages().one_numpydoc_template
    saved = docscrape_sphinx.SandboxedEnvironment
    try:
        one_numpydoc_template()
        one_numpydoc_template()  # a second setup() call does not wrap it twice
        assert docscrape_sphinx.SandboxedEnvironment.__mro__[1] is saved
        first, second = {}, {}
        docscrape_sphinx.get_doc_object(test_numpydoc_template_is_compiled_once_per_build, config=first)
        docscrape_sphinx.get_doc_object(ROOT.__class__, config=second)
        assert first["template"] is second["template"]
    finally:
        docscrape_sphinx.SandboxedEnvironment = saved
