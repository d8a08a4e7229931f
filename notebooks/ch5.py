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
from dualopt.experiments.notebook import output_dir, show

OUT = output_dir("ch5")


# %%
outcomes_fig5_1 = show('fig5.1', OUT)

# %%
outcomes_fig5_2 = show('fig5.2', OUT)

# %% [markdown]
# ## Summary

# %%
from dualopt.experiments.base import summary_table  # noqa: E402

print(summary_table([outcomes_fig5_1, outcomes_fig5_2]))
