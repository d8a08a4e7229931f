"""Every command and Python block of the README runs as written (from a directory holding examples/)."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from dualopt.cli import main

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()

#: README commands another test runs already (too slow to repeat here, or writing into the checkout).
COVERED_ELSEWHERE = {
    "python3 -m venv .venv && .venv/bin/pip install -q -e '.[test]' && .venv/bin/dualopt reproduce --all --out results":
        "the Quick start: builds a venv (CI runs the same install); tests/test_experiments.py runs the experiments",
    "python3 -m venv .venv && .venv/bin/pip install -q -e '.[test]' && .venv/bin/python -m pytest -q":
        "the Quick start: what CI runs",
    "dualopt bench --quick": "tests/test_bench.py runs it",
    "python3 -m venv .venv && .venv/bin/pip install -q -e '.[test]' && nice -n 10 .venv/bin/python "
    "scripts/mutation_score.py weights references estimators plants":
        "minutes of mutmut; tests/test_mutation_score.py tests the script's table and counting",
    "python -m derive --check": "tests/test_derive.py runs the check",
    "python -m derive ledger": "tests/test_ledger.py runs the ledger (this command rewrites derive/ERRATA.md)",
    "python -m sphinx -W --keep-going -q -b html docs docs/_build/html": "tests/test_docs.py builds the site",
}


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", README, flags=re.S)


def _commands() -> list[str]:
    out = []
    for block in _blocks("bash"):
        for line in block.replace("\\\n", " ").splitlines():
            cmd = re.sub(r"\s+#.*$", "", line).strip()  # the trailing comment is prose
            if cmd:
                out.append(cmd)
    return out


COMMANDS = _commands()


def test_readme_commands_are_known_programs():
    assert COMMANDS, "no bash blocks found"
    for cmd in COMMANDS:
        words = shlex.split(cmd)  # copy-pasteable: no unbalanced quotes, no [optional] brackets
        assert words[0] in ("dualopt", "python", "python3"), cmd
        assert not any(w.startswith("[") for w in words), cmd
    for cmd in COVERED_ELSEWHERE:
        assert cmd in COMMANDS, f"stale entry: {cmd}"


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.mark.parametrize("cmd", [c for c in COMMANDS if c not in COVERED_ELSEWHERE])
def test_readme_command_runs(cmd, workdir, capsys):
    words = shlex.split(cmd)
    if words[:3] == ["python", "-m", "dualopt"]:
        words = ["dualopt"] + words[3:]
    assert words[0] == "dualopt", f"add a runner for {cmd!r} or list it in COVERED_ELSEWHERE with its test"
    try:
        rc = main(words[1:])
    except SystemExit as exc:  # --help, --version
        rc = exc.code
    assert rc == 0, capsys.readouterr().err


@pytest.mark.parametrize("block", range(len(_blocks("python"))))
def test_readme_python_block_runs(block, workdir):
    code = _blocks("python")[block]
    if "import control" in code:
        pytest.importorskip("control")
    exec(compile(code, f"README python block {block}", "exec"), {})
