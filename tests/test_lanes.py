"""benchmarks/lanes.py: the lane form of the engine's decision chain is the one-lane decision, lane by lane."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
import lanes  # noqa: E402


def test_lane_source_duplicates_the_statements_and_joins_anyof():
    from dualopt import solver

    src = lanes.lane_source(solver.chandrupatla_core)
    head = src.splitlines()[0]
    assert "pr_0, lo_0, hi_0, f_lo_0, f_hi_0, pr_1, lo_1, hi_1, f_lo_1, f_hi_1, which, xtol, rtol, maxiter" in head
    assert "range(maxiter if active_0 or active_1 else 0)" in src  # anyof: the lanes joined
    assert "xt_0 = a_0 + t_0 * (b_0 - a_0)" in src and "xt_1 = a_1 + t_1 * (b_1 - a_1)" in src
    assert "anyof" not in src


def test_lane_source_refuses_what_it_cannot_rewrite():
    def assigns_uniform(x, maxiter):
        maxiter = maxiter + 1
        return x

    def while_loop(x):
        while x > 0:
            x = x - 1
        return x

    with pytest.raises(ValueError, match="maxiter"):
        lanes.lane_source(assigns_uniform)
    with pytest.raises(ValueError, match="While"):
        lanes.lane_source(while_loop)


def test_two_lanes_are_the_one_lane_decision_bit_for_bit():
    """The compiled lane form of dual_projection_law on pairs of problems (some with lam = 0, which take no
    solve, beside ones that do) gives each the engine's own one-lane u: a lane reading its partner's state,
    or a batch-wide branch changing a lane's result, would show."""
    pytest.importorskip("numba")
    out = lanes.compare(K=4000, repeat=1, log=lambda *_: None)
    assert out["identical"] and out["anchor_identical"]
