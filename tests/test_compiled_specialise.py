"""How the compiled engine is built: one loop per (law, estimator, n, m), and the driver's inputs.

Skipped without numba. Timings are never asserted (``dualopt bench`` reports them).
"""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from dualopt.plants import DARMAPlant

needs_numba = pytest.mark.skipif(importlib.util.find_spec("numba") is None,
                                 reason="numba not installed (optional extra dualopt[fast])")


def _per_step(plant, N):
    return (np.stack([plant.theta_at(k) for k in range(1, N + 1)]),
            np.array([plant.disturbance_at(k) for k in range(1, N + 1)], dtype=float))


@pytest.mark.parametrize("schedule", [(), [(5, [1.0, -0.3], [0.5, 0.1])],
                                      [(1, [1.0, -0.3], [0.5, 0.1]), (7, [0.2, 0.1], [2.0, -1.0]),
                                       (40, [0.0, 0.0], [1.0, 1.0])],
                                      # a change at k = 2 (the first after k = 1), and three pieces within N = 20
                                      [(2, [1.0, -0.3], [0.5, 0.1])],
                                      [(5, [1.0, -0.3], [0.5, 0.1]), (7, [0.2, 0.1], [2.0, -1.0]),
                                       (12, [0.0, 0.0], [1.0, 1.0])]])
@pytest.mark.parametrize("disturbance", [0.0, 0.25, "step"])
def test_plant_series_equals_the_per_step_values(schedule, disturbance):
    """theta(k), d(k) for k = 1..N asked once per piece equal ``theta_at(k)``, ``disturbance_at(k)`` step by step."""
    from dualopt.compiled import _plant_series

    d = (lambda k: 0.5 if k >= 4 else -0.1) if disturbance == "step" else disturbance
    plant = DARMAPlant([2.0, -1.0], [1.0, 1.0], schedule=schedule, disturbance=d)
    for N in (1, 6, 7, 20):
        theta, dist = _plant_series(plant, N)
        want_theta, want_dist = _per_step(plant, N)
        np.testing.assert_array_equal(theta, want_theta)
        np.testing.assert_array_equal(dist, want_dist)


@needs_numba
def test_each_law_and_order_is_its_own_specialisation():
    """The result names its (law, estimator, n, m) loop; another law or order is another loop, the same is reused."""
    from dualopt import compiled
    from dualopt.simulate import run_config

    base = dict(plant="eq3.37", controller="str", alpha=0.1, steps=10)
    a = run_config(base, engine="compiled")
    b = run_config(dict(base, steps=12), engine="compiled")
    osa = dict(plant="eq3.37", controller="one-step-ahead", steps=10)
    c = run_config(osa, engine="compiled")
    d = run_config(dict(osa, plant="eq7.30"), engine="compiled")
    names = [r.meta["specialisation"] for r in (a, b, c, d)]
    assert names[0] == names[1] == compiled.specialisation_name(compiled.LAW_STR, compiled.EST_PROJ, 2, 2)
    assert len(set(names[1:])) == 3
    assert compiled.kernel(compiled.LAW_STR, compiled.EST_PROJ, 2, 2) is compiled.kernel(0, 0, 2, 2)
    for r in (a, c, d):
        assert r.meta["numba_cache"] in ("hit", "miss (compiled and saved)", "off",
                                         "off (NUMBA_DISABLE_JIT: runs as Python)")
        assert r.meta["compile_or_load_s"] >= 0
