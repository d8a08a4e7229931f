"""A run's numbers do not depend on the batch it is computed in (bit for bit), on both engines.

This is what makes a sweep row equal to ``dualopt simulate`` with the same
config and seed for any chunk size: every per-run sum is taken in a fixed order
(:func:`dualopt.elementwise.rowdot`, :func:`dualopt.laws.ls_terms_core`).
"""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from dualopt.simulate import run_config

LAWS = {
    "dual-projection": {},
    "dual-ls": {"estimator": "rls"},
    "wittenmark": {"estimator": "rls"},
    "goodwin": {"estimator": "rls"},
    "str": {"lam": None},
    "dual-pole-placement": {"plant": "eq6.36", "controller_options": {"schedule": "6.37"}},
}
ENGINES = ["numpy"] + (["compiled"] if importlib.util.find_spec("numba") else [])


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("law", list(LAWS))
def test_batch_row_equals_single_run(law, engine):
    cfg = {"plant": "eq3.37", "controller": law, "estimator": "projection", "alpha": 0.1, "lam": 1.0, "steps": 120,
           "noise_std": 0.05}
    cfg.update(LAWS[law])
    cfg = {k: v for k, v in cfg.items() if v is not None}
    eng = "auto" if engine == "compiled" else "numpy"
    seeds = list(range(300))
    batch = run_config(dict(cfg, runs=len(seeds), seed=seeds), engine=eng)
    for r in (0, 7, 299):
        one = run_config(dict(cfg, runs=1, seed=seeds[r]), engine=eng)
        for key in ("y", "u", "theta_hat"):
            np.testing.assert_array_equal(batch.series[key][r], one.series[key][0], err_msg=f"{law} {key} run {r}")
