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
# # Chapter 7: 'Error-free' parameter estimation
#
# Reproduces Fig. 7.2a, Fig. 7.2b, Fig. 7.3, Fig. 7.4, Fig. 7.5 of He (1989).
#
# Self-tuning control with the 'error-free' estimator (7.19)-(7.29) against the projection algorithm, on (7.30) and (7.31).
#
# Every experiment comes from the registry (`dualopt.registry.EXPERIMENTS`):
# this notebook holds no copied logic. Each cell runs one experiment, shows
# its figure, the thesis's claim, the verdict computed from the data and
# the assumptions the text leaves open. The same files come from
# `dualopt reproduce fig7.2a fig7.2b fig7.3 fig7.4 fig7.5 --out results`.
#
# `DUALOPT_NOTEBOOK_STEPS` (environment) shortens the horizons (the test
# suite uses it); unset, the thesis horizons are used.

# %%
from dualopt.experiments.notebook import output_dir, show

OUT = output_dir("ch7")


# %%
outcomes_fig7_2a = show('fig7.2a', OUT)

# %%
outcomes_fig7_2b = show('fig7.2b', OUT)

# %%
outcomes_fig7_3 = show('fig7.3', OUT)

# %%
outcomes_fig7_4 = show('fig7.4', OUT)

# %%
outcomes_fig7_5 = show('fig7.5', OUT)

# %% [markdown]
# ## Summary

# %%
from dualopt.experiments.base import summary_table  # noqa: E402

print(summary_table([outcomes_fig7_2a, outcomes_fig7_2b, outcomes_fig7_3, outcomes_fig7_4, outcomes_fig7_5]))
