"""Display helpers for the chapter notebooks (``notebooks/chN.py``).

The notebooks hold no logic of their own: each cell calls :func:`show` on a
registered experiment.
"""

from __future__ import annotations

import os
import tempfile

from dualopt.experiments.base import check_sentence, write_outcome
from dualopt.registry import EXPERIMENTS, load_all

#: Environment variable that shortens the horizons (the test suite sets it).
STEPS_ENV = "DUALOPT_NOTEBOOK_STEPS"


def output_dir(chapter: str) -> str:
    """A fresh temporary folder for one notebook's files."""
    return tempfile.mkdtemp(prefix=f"dualopt-{chapter}-")


def show(exp_id: str, out: str):
    """Run one registered experiment, write its files, display figure, claim, verdict, assumptions.

    Parameters
    ----------
    exp_id : str
        Registered experiment id (``dualopt list experiments``).
    out : str
        Folder for the experiment's JSON and PNG.

    Returns
    -------
    Outcome
        The experiment's outcome (series, metrics, verdict).
    """
    from IPython.display import Image, Markdown, display

    load_all()
    exp = EXPERIMENTS[exp_id]
    steps = os.environ.get(STEPS_ENV)
    overrides = {"steps": int(steps)} if steps and "steps" in exp.params else {}
    outcome = exp.run(**overrides)
    _, png = write_outcome(outcome, out)
    display(Markdown(f"### {exp_id}: {exp.caption}\n\n> {exp.claim}\n\n*Section {exp.section}, {exp.location}.*\n\n"
                     f"**Verdict at the defaults: {outcome.verdict.status}** ({outcome.verdict.reason}); "
                     "`dualopt reproduce` sweeps the assumptions."))
    display(Image(filename=str(png)))
    for check in outcome.verdict.checks:
        print(("  [extension] " if check.extension else "  ") + check_sentence(check.to_dict()))
    print("  assumptions:")
    for line in exp.assumption_lines(outcome.params):
        print("   -", line)
    if "report" in outcome.data:
        display(Markdown(outcome.data["report"]))
    return outcome
