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
# # Chapter 4: Stability proof: the root loci of (4.15)
#
# Reproduces Fig. 4.1, Fig. 4.2 of He (1989).
#
# The root loci of (4.15) for the two cases of Lemma 1, with u_c (4.10) and u_l (4.11) marked, and the check that exactly one real root lies between them.
#
# Every experiment comes from the registry (`dualopt.registry.EXPERIMENTS`):
# this notebook holds no copied logic. Each cell runs one experiment, shows
# its figure, the thesis's claim, the verdict computed from the data and
# the assumptions the text leaves open. The same files come from
# `dualopt reproduce fig4.1 fig4.2 --out results`.
#
# `DUALOPT_NOTEBOOK_STEPS` (environment) shortens the horizons (the test
# suite uses it); unset, the thesis horizons are used.

# %%
from dualopt.experiments.notebook import output_dir, show

OUT = output_dir("ch4")


# %%
outcomes_fig4_1 = show('fig4.1', OUT)

# %%
outcomes_fig4_2 = show('fig4.2', OUT)

# %% [markdown]
# ## Summary

# %%
from dualopt.experiments.base import summary_table  # noqa: E402

print(summary_table([outcomes_fig4_1, outcomes_fig4_2]))
