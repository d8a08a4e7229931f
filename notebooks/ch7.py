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

# %% [markdown]
# ## The method
#
# The one-step dual laws improve identification but cannot make the estimate
# converge to the true parameters. Chapter 7 changes the estimator instead.
# Every conventional estimator is
# $\hat\theta(k) = \hat\theta(k-1) + K(k-1)e(k)$ with
# $e(k) = h^T(k-1)\tilde\theta(k-1)$ (7.1)-(7.2); chapter 7 chooses the gains
# so that the error vanishes after $n + m$ steps. With $H_{n+m}$ the matrix of
# the $n + m$ regressors of a window, the gains are its inverse's columns
#
# $$K(k-1) = H_{n+m}^{-1} e_1, \quad \dots, \quad K(k+n+m-2) = H_{n+m}^{-1} e_{n+m} \qquad (7.20)$$
#
# and the $(n+m)$-step update
#
# $$\hat\theta(k+n+m-1) = \hat\theta(k-1) + K(k-1)e(k) + \dots + K(k+n+m-2)e(k+n+m-1) \qquad (7.21)$$
#
# gives the true parameters of the noise-free plant (7.19) at the end of the
# window, provided $H_{n+m}$ is nonsingular.
#
# The input makes $H_{n+m}$ nonsingular: the self-tuning input
# $u_c(k) = [y^* - \hat C^T(k)z(k)]/\hat b_1(k)$ is modified,
# $u(k) = u_c(k) + \delta(k)$ (7.25), so that the predicted output
# $\hat y(k+1) = y^* + \hat b_1\delta(k)$ (7.26) stays near the reference while
# each new regressor keeps the rank of the window full (the on-line test of
# section 7.3 and Fig. 7.1, (7.27)-(7.29)). `dualopt`'s `error-free`
# estimator shapes the input that way and records an event whenever the test
# fails.
#
# The experiments compare it with the projection estimator under the
# self-tuning law on the first-order plant (7.30) and the second-order plant
# (7.31), both with a parameter jump after $k = 230$ (Figs. 7.2a-7.5).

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
