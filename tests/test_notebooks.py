"""The chapter notebooks (jupytext percent scripts) execute, with a shorter horizon."""

from __future__ import annotations

from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("ch*.py"))


def test_one_notebook_per_chapter():
    assert [p.stem for p in NOTEBOOKS] == ["ch3", "ch4", "ch5", "ch6", "ch7"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_executes(path, tmp_path, monkeypatch):
    jupytext = pytest.importorskip("jupytext")
    nbclient = pytest.importorskip("nbclient")
    monkeypatch.setenv("DUALOPT_NOTEBOOK_STEPS", "80")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = jupytext.read(path)
    first = "".join(nb.cells[0].source)
    assert "Reproduces Fig." in first
    client = nbclient.NotebookClient(nb, kernel_name="python3", timeout=300,
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()
    outputs = [o for cell in nb.cells if cell.cell_type == "code" for o in cell.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    assert "verdict" in text and "reason" in text  # the summary table
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 2
