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

# %% [markdown]
# ## The method
#
# Chapter 6 extends the dual law to nonminimum-phase plants, where the
# one-step-ahead laws of chapters 3-5 would cancel an unstable zero. The plant
# is written with polynomials in the delay operator,
# $A(q^{-1})y(k) = B(q^{-1})u(k)$ (6.1), and the certainty-equivalence part is
# a pole placement: from the estimated $\hat A$, $\hat B$ the controller
# polynomials $\hat P$, $\hat Q$ solve the Diophantine (Sylvester) equation
#
# $$\hat P(q^{-1})\hat B(q^{-1}) + \hat Q(q^{-1})\hat A(q^{-1}) = A^* \qquad (6.9)$$
#
# for the desired closed-loop polynomial $A^*$ ($A^* = 1$ in section 6.4).
# The dual law adds the learning term of chapter 3 to the pole-placement
# cost; its stationarity equation is
#
# $$[1 + h^Th]^2 \{\hat P[\hat y(k) - y^*] + \hat Q u(k-1) + \alpha u(k-1)\} - \lambda u(k-1) = 0 \qquad (6.8)$$
#
# As in chapter 4, a root-locus argument (6.12) places its root between the
# pole-placement input $u_c$ of (6.14) and a bound, in the two cases of (6.16)
# and (6.19) (Figs. 6.1 and 6.2). Stability is proved with weights that
# vanish with the prediction error, (6.21); section 6.4 uses (6.37)
# (`--schedule 6.37`), read with the exponent of (6.21) because the printed
# form would make $\alpha$ grow.
#
# The experiments run dual and conventional adaptive pole placement on the
# nonminimum-phase plant (6.36) (poles 1.1 and 0.9, zero $-2$) with the
# projection estimator and the initial values of Table 1 (Figs. 6.3, 6.4), and
# again with a gain change at $k = 230$ (Figs. 6.5, 6.6).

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
