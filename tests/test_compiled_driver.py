"""The compiled engine's driver (:func:`dualopt.compiled.simulate_compiled`): what it makes of the loop's outputs.

The loop's results are compared with the numpy engine in tests/test_compiled.py; these tests check the parts of
the result the driver makes itself: the configuration and ``meta`` of a direct :func:`dualopt.simulate.simulate`
call, the series after every run stopped, the split of a batch over threads, the event buffer's size and its
second pass. Skipped without numba. They reuse the specialisations tests/test_compiled.py compiles (the
projection laws and ``str`` on the plant (3.37), n = m = 2).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from dualopt.simulate import RunConfig, run_config, simulate

from engine_compare import assert_same_runs, run_both  # the one comparison of the two engines

pytest.importorskip("numba")

BASE = dict(plant="eq3.37", controller="dual-projection", estimator="projection", alpha=0.1, lam=1.0, steps=40)
#: ``str`` with alpha = 0 and a b1 guard above every estimate (tests/test_compiled.py's str-alpha0-guard): a
#: b1-near-zero event at nearly every step of every run; runs 1 and 3 start outside the divergence limit's reach
#: and end early (at k = 5 and k = 1)
EVENTFUL = dict(BASE, controller="str", alpha=0.0, lam=None, controller_options={"b1_min": 2.0}, runs=300, steps=10,
                diverge_limit=4.0, y_init=[[0.0, 0.0], [3.0, 3.0], [0.0, 0.0], [-2.0, 2.5]] + [[0.0, 0.0]] * 296)


def _both_direct(cfg, **kw):
    """``simulate`` called directly (no RunConfig: the result's configuration is made by the engine)."""
    plant, est, ctrl, args = RunConfig.from_dict(cfg).build()
    a = simulate(plant, est, ctrl, **dict(args, engine="numpy"), **kw)
    plant, est, ctrl, args = RunConfig.from_dict(cfg).build()
    b = simulate(plant, est, ctrl, **dict(args, engine="compiled"), **kw)
    return a, b


def test_direct_call_config_and_meta():
    """A direct call's configuration is completed from the parts as on the numpy engine (steps, runs, the
    reference's description); ``meta`` names the engine's specialisation and its cache."""
    from dualopt import compiled

    a, b = _both_direct(dict(BASE, runs=2, noise_std=0.05, seed=[1, 2]))
    assert b.config == a.config
    assert (b.config["steps"], b.config["runs"]) == (40, 2) and isinstance(b.config["reference"], str)
    spec = (compiled.LAW_PROJ, compiled.EST_PROJ, 2, 2)
    info = compiled.ENGINE_INFO[spec]
    assert b.meta == {"engine": "compiled", "threads": 1, "specialisation": compiled.specialisation_name(*spec),
                      "numba_cache": info["cache"], "numba_cache_dir": info["cache_dir"],
                      "compile_or_load_s": info["first_call_s"]}


def test_first_call_is_timed(monkeypatch):
    """The first call of a specialisation times its compile-or-load alone: a time within the call's own."""
    from dualopt import compiled

    run_config(BASE, engine="compiled")  # the specialisation made
    spec = (compiled.LAW_PROJ, compiled.EST_PROJ, 2, 2)
    monkeypatch.setitem(compiled.ENGINE_INFO, spec, dict(compiled.ENGINE_INFO[spec], first_call_s=None))
    t0 = time.perf_counter()
    res = run_config(BASE, engine="compiled")
    wall = time.perf_counter() - t0
    assert 0.0 <= res.meta["compile_or_load_s"] <= wall
    assert compiled.ENGINE_INFO[spec]["first_call_s"] == res.meta["compile_or_load_s"]


def test_threads_split_per_run_inputs(monkeypatch):
    """20 runs with 8 runs per thread at least: 2 threads (20 // 8), not the 3 asked for; each thread's runs
    take their own stated first inputs (per-run u_first) and give the numpy engine's runs."""
    from dualopt import compiled

    monkeypatch.setattr(compiled, "_MIN_RUNS_PER_THREAD", 8)
    monkeypatch.setattr(compiled, "default_threads", lambda: 3)
    R = 20
    cfg = dict(BASE, runs=R, noise_std=0.05, seed=list(range(R)), steps=15,
               u_first=[[0.1 * r, -0.05 * r] for r in range(R)])
    a, b = run_both(cfg)
    assert b.meta["threads"] == 2
    np.testing.assert_array_equal(b.series["u"][:, :2], np.array(cfg["u_first"]))
    assert_same_runs(a, b)


def test_one_long_run():
    """One run longer than the event buffer's fixed part (2 N > 4 R + 1024): the buffer still has room."""
    cfg = dict(BASE, steps=600, runs=1)
    a, b = run_both(cfg)
    assert_same_runs(a, b)


def test_event_buffer_second_pass():
    """More event rows than the buffer's first size (4 R + 2 N + 1024 = 2244 for 3000 rows): the loop runs
    again with room for all, from cleared outputs (the rows after a stopped run's end stay 0)."""
    # the loop's own series (str's constant alpha series is the driver's: tests/test_compiled.py::
    # test_stopped_runs_constant_alpha_tail)
    a, b = _both_direct(EVENTFUL, record=("y", "u", "e", "eta", "theta_hat"))
    R, N = EVENTFUL["runs"], EVENTFUL["steps"]
    assert len(b.events) > 4 * R + 2 * N + 1024
    assert (b.stop_index[1], b.stop_index[3]) == (4, 0) and (b.stop_index == N).sum() == R - 2
    assert_same_runs(a, b)
    assert np.all(b.series["y"][1, b.stop_index[1]:] == 0.0)


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_noiseless_plant_draws_nothing(engine):
    """Without noise the caller's generator is left as it was: no draws for a plant that adds none."""
    plant, est, ctrl, kw = RunConfig.from_dict(dict(BASE, steps=10)).build()
    rng = np.random.default_rng(7)
    res = simulate(plant, est, ctrl, **dict(kw, engine=engine, rng=rng))
    assert res.meta.get("engine", "numpy") == engine
    assert rng.standard_normal() == np.random.default_rng(7).standard_normal()


def test_loop_is_told_verify_global(monkeypatch):
    """``verify_global`` reaches the loop: the integer settings it is handed differ in one entry between a dual
    law with it and without it (no closed loop reaches a not-global step, so the runs cannot show it)."""
    from dualopt import compiled

    import inspect

    handed = []
    kernel = compiled.kernel
    at = list(inspect.signature(compiled._loop).parameters).index("ipar")  # the loop's integer settings

    def spy(*spec):
        loop = kernel(*spec)

        def run(*args):
            handed.append(np.array(args[at]))
            return loop(*args)
        return run

    monkeypatch.setattr(compiled, "kernel", spy)
    for on in (False, True):
        run_config(dict(BASE, steps=5, controller_options={"verify_global": on}), engine="compiled")
    off, on = handed[0], handed[-1]
    assert off.shape == on.shape and np.count_nonzero(off != on) == 1
    assert set(on[off != on]) == {1} and set(off[off != on]) == {0}


def test_per_run_alpha_of_the_weighted_law():
    """``str`` with per-run constant alpha (a sweep's PerRunWeight) runs compiled, each run with its own alpha."""
    from dualopt.sweep import PerRunWeight

    cfg = dict(BASE, controller="str", lam=None, alpha=PerRunWeight([0.05, 0.1, 0.4]), runs=3, noise_std=0.05,
               seed=[1, 2, 3], steps=30)
    a, b = run_both(cfg)
    assert b.meta["engine"] == "compiled"
    assert_same_runs(a, b)
    np.testing.assert_array_equal(b.series["alpha"][:, 0], [0.05, 0.1, 0.4])


def test_per_run_generators_given():
    """A list of generators (one per run) gives each run its own noise on the compiled engine as on numpy's."""
    cfg = dict(BASE, runs=2, noise_std=0.05, steps=20)
    res = {}
    for engine in ("numpy", "compiled"):
        plant, est, ctrl, kw = RunConfig.from_dict(cfg).build()
        rngs = [np.random.default_rng(11), np.random.default_rng(12)]
        res[engine] = simulate(plant, est, ctrl, **dict(kw, engine=engine, rng=rngs))
    assert res["compiled"].meta["engine"] == "compiled"
    assert_same_runs(res["numpy"], res["compiled"])
    seeded = run_config(dict(cfg, seed=[11, 12]), engine="compiled")  # the same streams as seeds 11 and 12
    np.testing.assert_array_equal(seeded.series["y"], res["compiled"].series["y"])
