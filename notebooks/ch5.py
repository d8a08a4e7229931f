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

# %% [markdown]
# ## The method
#
# Chapter 5 compares the designed dual law with the dual laws of the
# literature, all with recursive least squares, whose covariance $P(k-1)$
# (blocks $P_{bb}$ for $b_1$, $P_{bc}$, $P_{cc}$ for the rest) measures how
# uncertain each parameter is. Goodwin's law (5.7) and Padilla's
#
# $$u_p(k-1) = -\frac{(1-\lambda)P_{bc}^T z(k-1) + \hat b_1[\hat C^T z(k-1) - y^*]}{(1-\lambda)P_{bb}(k-1) + \hat b_1^2} \qquad (5.10)$$
#
# are closed forms; Padilla's moves from certainty equivalence ($\lambda = 1$)
# to cautious control ($\lambda = 0$), and cautious control is known to "turn
# off" the input when $P_{bb}$ is large. Wittenmark's law (5.8) needs a
# numerical minimisation.
#
# The designed law replaces the learning term of chapter 3 by its
# least-squares counterpart,
#
# $$V(k) = [\hat y(k) - y^*(k)]^2 + \alpha u(k-1)^2 + \frac{\lambda}{1 + h^T(k-1)P(k-1)h(k-1)} \qquad (5.11)$$
#
# whose stationarity equation is again a quintic with a unique root between
# bounds (5.13)-(5.18). `dualopt` derives the quintic and the bounds with
# sympy; the equation ledger (`derive/ERRATA.md`) records how the printed
# bounds compare with the derived ones.
#
# The experiments run the three laws on (5.19), the double integrator of
# chapter 3 with $P(0) = 100 I$, and compare outputs (Fig. 5.1) and parameter
# estimates (Fig. 5.2).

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
