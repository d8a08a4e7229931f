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

# %% [markdown]
# ## The method
#
# Chapter 4 proves that the dual law of chapter 3 is stable for minimum-phase
# plants. The law minimises
#
# $$V(k) = [\hat y(k) - y^*(k)]^2 + \alpha u^2(k-1) + \frac{\lambda}{1 + h^T(k-1)h(k-1)} \qquad (4.4)$$
#
# with the prediction $\hat y(k) = h^T(k-1)\hat\theta(k-1)$ (4.5), and for the
# proof the weights follow the prediction error $e(k-1) = y(k-1) - \hat y(k-1)$:
#
# $$\alpha(k-1) = k_1 |e(k-1)|, \qquad \lambda(k-1) = k_2 |e(k-1)| \qquad (4.6)$$
#
# (`--schedule 4.6`), so the learning term fades as the estimate improves. The
# key step is Lemma 1: the stationarity equation has exactly one real root
# between the certainty-equivalence input
#
# $$u_c(k-1) = -\frac{\hat C^T(k-1)z(k-1) - y^*(k)}{\hat b_1(k-1)} \qquad (4.10)$$
#
# and the bound $u_1(k-1)$ of (4.11), which is 0 when
# $\sqrt{\lambda/\alpha} < M$ and $\mathrm{sign}(u_c)\sqrt{\sqrt{\lambda/\alpha} - M}$
# otherwise, with $M = 1 + z^Tz$. The input is then bounded by the larger of
# the two, and Goodwin's stability lemma gives bounded signals and
# $e(k) \to 0$.
#
# The lemma rests on a root-locus argument: the stationarity equation is
# $1 + G(u) = 0$ (4.15) with poles $u_c$ and $\pm j\sqrt{M}$ (double) and zeros
# $0$ and $u^2 = -M \pm \sqrt{\lambda/\alpha}$. The figures draw the locus for
# the two cases $\sqrt{\lambda/\alpha} < M$ (Fig. 4.1) and $> M$ (Fig. 4.2)
# from the generated quintic, and check on every point that one and only one
# root lies in the bracket and that it is the minimiser of $V$.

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
