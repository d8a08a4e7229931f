# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Chapter 5: Comparison with other dual control laws
#
# Reproduces Fig. 5.1, Fig. 5.2 of He (1989).
#
# The designed dual control (5.13) against Goodwin's law (5.7) and Padilla's law (5.10), least squares with P(0) = 100 I, on (5.19).
#
# Every experiment comes from the registry (`dualopt.registry.EXPERIMENTS`):
# this notebook holds no copied logic. Each cell runs one experiment, shows
# its figure, the thesis's claim, the verdict computed from the data and
# the assumptions the text leaves open. The same files come from
# `dualopt reproduce fig5.1 fig5.2 --out results`.
#
# `DUALOPT_NOTEBOOK_STEPS` (environment) shortens the horizons (the test
# suite uses it); unset, the thesis horizons are used.

# %%
import os
import tempfile

from IPython.display import Image, Markdown, display

from dualopt.experiments.base import write_outcome
from dualopt.registry import EXPERIMENTS, load_all

load_all()
STEPS = os.environ.get("DUALOPT_NOTEBOOK_STEPS")
OUT = tempfile.mkdtemp(prefix="dualopt-ch5-")
IDS = ['fig5.1', 'fig5.2']


def show(exp_id):
    """Run one registered experiment, write its files, display figure, claim, verdict, assumptions."""
    exp = EXPERIMENTS[exp_id]
    overrides = {"steps": int(STEPS)} if STEPS and "steps" in exp.params else {}
    outcome = exp.run(**overrides)
    _, png = write_outcome(outcome, OUT)
    display(Markdown(f"### {exp_id}: {exp.caption}\n\n*Claim ({exp.section}):* {exp.claim}\n\n"
                     f"**Verdict: {outcome.verdict.status}** ({outcome.verdict.reason})"))
    display(Image(filename=str(png)))
    for check in outcome.verdict.checks:
        print(f"  [{ {True: 'ok', False: 'FAIL', None: 'n/a'}[check.holds] }] {check.name}: {check.measured}")
    print("  assumptions:")
    for line in exp.assumption_lines(outcome.params):
        print("   -", line)
    if "report" in outcome.data:
        display(Markdown(outcome.data["report"]))
    return outcome


# %%
outcomes_fig5_1 = show('fig5.1')

# %%
outcomes_fig5_2 = show('fig5.2')

# %% [markdown]
# ## Summary

# %%
from dualopt.experiments.base import summary_table  # noqa: E402

print(summary_table([outcomes_fig5_1, outcomes_fig5_2]))
