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
# # Chapter 3: Dual adaptive control
#
# Reproduces Fig. 3.3, Fig. 3.4, Fig. 3.5, Fig. 3.7, Fig. 3.8, Fig. 3.9, Fig. 3.10, Fig. 3.11, Fig. 3.12, Fig. 3.13 of He (1989).
#
# Section 3.2 (plant/model dual control (3.6) on the flutter model (3.8), on-line tests, the accumulated index of Fig. 3.5 and the search of its unstated initial state), section 3.4 b (the minmax graphic) and section 3.5 (dual laws (3.22), (3.35), (3.32) against the STR (3.41) on (3.37)).
#
# Every experiment comes from the registry (`dualopt.registry.EXPERIMENTS`):
# this notebook holds no copied logic. Each cell runs one experiment, shows
# its figure, the thesis's claim, the verdict computed from the data and
# the assumptions the text leaves open. The same files come from
# `dualopt reproduce fig3.3 fig3.4 fig3.5 fig3.7 fig3.8 fig3.9 fig3.10 fig3.11 fig3.12 fig3.13 --out results`.
#
# `DUALOPT_NOTEBOOK_STEPS` (environment) shortens the horizons (the test
# suite uses it); unset, the thesis horizons are used.

# %% [markdown]
# ## The method
#
# A self-tuning regulator (STR) treats the current estimate as if it were the
# plant: with the chapter-3 layout $\hat\theta = [\hat a_1..\hat a_n, \hat b_1..\hat b_m]$,
# $\hat b_1$ the coefficient of $u(k-1)$ and $\hat C$ the rest, the weighted
# one-step-ahead law is
#
# $$u_s(k-1) = -\frac{\hat b_1 [\hat C^T z(k-1) - y^*(k)]}{\hat b_1^2 + \alpha} \qquad (3.41)$$
#
# It ignores that the input also decides how much the next measurement teaches
# the estimator. The projection estimator
#
# $$\hat\theta(k) = \hat\theta(k-1) + \frac{h(k-1)[y(k) - h^T(k-1)\hat\theta(k-1)]}{1 + h^T(k-1)h(k-1)} \qquad (3.13)$$
#
# shrinks the a-posteriori error by the factor $\eta(k)/e(k) = 1/(1 + h^Th)$
# (3.20), so a larger $|u(k-1)|$ means better identification. The dual law
# minimises, one step ahead, the tracking error of the prediction plus a
# learning term and an input penalty:
#
# $$V(k) = [\hat y(k) - y^*(k)]^2 + \lambda [1 + h^T(k-1)h(k-1)]^{-1} + \alpha u(k-1)^2 \qquad (3.14)-(3.16)$$
#
# Setting $dV/du = 0$ gives a fifth-order polynomial in $u(k-1)$ (3.22). The
# thesis finds its root by bisection (Fig. 3.6) between the certainty-equivalence
# input $u_c$ and a bound $u_l$ (Lemma 1, (4.10)-(4.11)); `dualopt` derives the
# quintic and the bounds with sympy (`derive/` to `dualopt/_generated/`) and
# solves all runs of a batch at once. Section 3.4 gives variants: the gain form
# (3.35), the Taylor approximation (3.23)-(3.25), the minmax form (3.26)-(3.29)
# and the least-squares form (3.32); section 3.2 opens the chapter with a
# plant/model dual law (3.6) on the flutter model (3.8).
#
# The experiments below put these laws against the STR on the double
# integrator (3.37) with the square-wave reference (3.40), and check the
# thesis's conclusions: the dual input stays bounded, it loses some tracking at
# first and identifies the parameters faster, and tracks better in the long run.

# %%
from dualopt.experiments.notebook import output_dir, show

OUT = output_dir("ch3")


# %%
outcomes_fig3_3 = show('fig3.3', OUT)

# %%
outcomes_fig3_4 = show('fig3.4', OUT)

# %%
outcomes_fig3_5 = show('fig3.5', OUT)

# %%
outcomes_fig3_7 = show('fig3.7', OUT)

# %%
outcomes_fig3_8 = show('fig3.8', OUT)

# %%
outcomes_fig3_9 = show('fig3.9', OUT)

# %%
outcomes_fig3_10 = show('fig3.10', OUT)

# %%
outcomes_fig3_11 = show('fig3.11', OUT)

# %%
outcomes_fig3_12 = show('fig3.12', OUT)

# %%
outcomes_fig3_13 = show('fig3.13', OUT)

# %% [markdown]
# ## Summary

# %%
from dualopt.experiments.base import summary_table  # noqa: E402

print(summary_table([outcomes_fig3_3, outcomes_fig3_4, outcomes_fig3_5, outcomes_fig3_7, outcomes_fig3_8, outcomes_fig3_9, outcomes_fig3_10, outcomes_fig3_11, outcomes_fig3_12, outcomes_fig3_13]))
