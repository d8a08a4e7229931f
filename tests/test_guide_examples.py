"""Every Python block of the user guide (docs/guide/*.md) runs as written, from a folder holding examples/."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
GUIDE = sorted((ROOT / "docs" / "guide").glob("*.md"))
BLOCKS = [(page, i, code) for page in GUIDE
          for i, code in enumerate(re.findall(r"```python\n(.*?)```", page.read_text(encoding="utf-8"), flags=re.S))]


def test_the_guide_has_python_blocks():
    assert len(BLOCKS) >= 5, [p.name for p, _, _ in BLOCKS]


@pytest.mark.parametrize("page, index, code", BLOCKS, ids=[f"{p.stem}-{i}" for p, i, _ in BLOCKS])
def test_guide_block_runs(page, index, code, tmp_path, monkeypatch):
    for module in re.findall(r"^import (\w+)", code, flags=re.M):
        if module in ("control",):  # an optional extra the page installs first
            pytest.importorskip(module)
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    exec(compile(code, f"{page.name} block {index}", "exec"), {"__name__": "__guide__"})
