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
# # Chapter 6: Dual pole placement for nonminimum-phase systems
#
# Reproduces Fig. 6.1, Fig. 6.2, Fig. 6.3, Fig. 6.4, Fig. 6.5, Fig. 6.6 of He (1989).
#
# The root loci of (6.12), and dual vs conventional adaptive pole placement on (6.36) with the Table 1 initial values; Figs. 6.5/6.6 with a gain change at k = 230.
#
# Every experiment comes from the registry (`dualopt.registry.EXPERIMENTS`):
# this notebook holds no copied logic. Each cell runs one experiment, shows
# its figure, the thesis's claim, the verdict computed from the data and
# the assumptions the text leaves open. The same files come from
# `dualopt reproduce fig6.1 fig6.2 fig6.3 fig6.4 fig6.5 fig6.6 --out results`.
#
# `DUALOPT_NOTEBOOK_STEPS` (environment) shortens the horizons (the test
# suite uses it); unset, the thesis horizons are used.

# %%
from dualopt.experiments.notebook import output_dir, show

OUT = output_dir("ch6")


# %%
outcomes_fig6_1 = show('fig6.1', OUT)

# %%
outcomes_fig6_2 = show('fig6.2', OUT)

# %%
outcomes_fig6_3 = show('fig6.3', OUT)

# %%
outcomes_fig6_4 = show('fig6.4', OUT)

# %%
outcomes_fig6_5 = show('fig6.5', OUT)

# %%
outcomes_fig6_6 = show('fig6.6', OUT)

# %% [markdown]
# ## Summary

# %%
from dualopt.experiments.base import summary_table  # noqa: E402

print(summary_table([outcomes_fig6_1, outcomes_fig6_2, outcomes_fig6_3, outcomes_fig6_4, outcomes_fig6_5, outcomes_fig6_6]))
