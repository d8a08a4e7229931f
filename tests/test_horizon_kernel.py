"""dual-horizon's Newton solve written once (dualopt.horizon_kernel): numpy batches and compiled agree."""

import numpy as np
import pytest

from dualopt import horizon_kernel as hk
from dualopt import horizon_model as hm
from dualopt import horizon_newton as hn
from dualopt.compiled import available
from dualopt.errors import ConfigError
from dualopt.horizon_model import HorizonData

needs_numba = pytest.mark.skipif(not available(), reason="numba not installed")


def _problems(kind: str, N: int, R: int = 12, cost: str = "dual", seed: int = 0):
    """Random horizon problems near a second-order plant (n = m = 2), with three starts."""
    rng = np.random.default_rng(seed)
    n, m = 2, 2
    p = n + m
    theta = np.array([1.5, -0.7, 1.0, 0.5]) + rng.normal(scale=0.3, size=(R, p))
    z = rng.normal(size=(R, p - 1))
    P = None
    if kind == "ls":
        A = rng.normal(scale=0.5, size=(R, p, p))
        P = np.einsum("rij,rkj->rik", A, A) + 0.05 * np.eye(p)
    y_ref = np.where(rng.random((R, N)) < 0.5, -1.0, 1.0)
    data = HorizonData(theta, z, y_ref, rng.uniform(0.05, 0.3, R), rng.uniform(0.5, 2.0, R), P, n, m, cost)
    starts = [rng.normal(size=(R, N)), np.zeros((R, N)), rng.normal(scale=0.3, size=(R, N))]
    return data, starts


CASES = [("ls", 5, "dual", None), ("projection", 5, "dual", None), ("ls", 4, "expected", 0.7),
         ("projection", 3, "dual", 0.5), ("ls", 1, "dual", None)]


@needs_numba
@pytest.mark.parametrize("kind,N,cost,u_max", CASES)
def test_compiled_newton_equals_numpy(kind, N, cost, u_max):
    """Same definition, two engines: the optimum and its cost agree to round-off, run for run."""
    data, starts = _problems(kind, N, cost=cost)
    a = hn.solve_plan(data, starts, u_max, engine="numpy")
    b = hn.solve_plan(data, starts, u_max, engine="compiled")
    assert np.all(np.isfinite(a.V))
    np.testing.assert_allclose(b.V, a.V, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(b.U, a.U, rtol=0, atol=1e-6)
    np.testing.assert_allclose(b.V_starts, a.V_starts, rtol=1e-9, atol=1e-12)
    assert np.mean(a.status == b.status) >= 0.9
    if u_max is not None:
        assert np.all(np.abs(b.U) <= u_max)


@needs_numba
@pytest.mark.parametrize("kind,cost", [("ls", "dual"), ("ls", "expected"), ("projection", "dual")])
def test_compiled_derivatives_equal_numpy(kind, cost):
    """plan_terms compiled, one run at a time, against the numpy batch (V, gradient, Hessian)."""
    data, starts = _problems(kind, 6, R=5, cost=cost, seed=3)
    U = starts[0]
    V, g, H = hm.derivatives(data, U)
    f = hk.kernels()["plan_terms"]
    P = np.zeros((data.R, 4, 4)) if data.P is None else data.P
    for r in range(data.R):
        Vr, gr, Hr = f(data.theta[r], data.z[r], U[r].copy(), data.y_ref[r], float(data.alpha[r]),
                       float(data.lam[r]), P[r].copy(), data.P is not None, cost == "expected", 2, 2, 2)
        assert Vr == pytest.approx(V[r], rel=1e-14)
        np.testing.assert_allclose(gr, g[r], rtol=1e-12, atol=1e-12 * (1 + np.abs(g[r]).max()))
        np.testing.assert_allclose(Hr, H[r], rtol=1e-12, atol=1e-12 * (1 + np.abs(H[r]).max()))


@needs_numba
def test_array_primitives_are_inlined_into_the_compiled_solver():
    """Every array primitive of the solver is compiled inline (numba ``inline="always"``) and the functions that
    call them are not: a slice handed to a compiled call that is not inlined costs a view and its reference
    counting, which was most of plan_terms' time (the speed itself is measured in the bench, not here)."""
    k = hk.kernels()
    for name in hk.SCALAR_FORMS:
        assert k[name].targetoptions.get("inline") == "always", name
    for name in ("plan_terms", "newton_run", "solve_run", "_direction"):
        assert k[name].targetoptions.get("inline", "never") == "never", name


@needs_numba
@pytest.mark.parametrize("kind,N,u_max", [("ls", 5, None), ("projection", 4, 0.6), ("ls", 3, 0.4),
                                          ("projection", 1, None)])
def test_compiled_one_step_plan_equals_numpy(kind, N, u_max):
    """The recursive one-step plan, one definition on two engines: the same plan and V_N, run for run; and
    its first entry is the global minimiser of the one-step cost (a dense grid finds nothing lower)."""
    data, _ = _problems(kind, N, R=10, seed=5)
    U = hk.one_step_batched(data.theta, data.z, data.y_ref, data.alpha, data.lam, data.P, 2, 2, u_max)
    Uc, Vc = hk.one_step_compiled(data, u_max)
    assert np.all(np.isfinite(U))
    np.testing.assert_allclose(Uc, U, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(Vc, hm.value(data, U), rtol=1e-12, atol=1e-14)
    if u_max is not None:
        assert np.all(np.abs(U) <= u_max) and np.any(np.abs(U) == u_max)
    # N = 1: V_1 is the one-step cost, so the first entry is its minimiser over the box
    one = HorizonData(data.theta, data.z, data.y_ref[:, :1], data.alpha, data.lam, data.P, 2, 2)
    lim = 5.0 if u_max is None else u_max
    grid = np.linspace(-lim, lim, 4001)
    V_grid = np.stack([hm.value(one, np.full((data.R, 1), u)) for u in grid], axis=1)
    assert np.all(hm.value(one, U[:, :1]) <= V_grid.min(axis=1) + 1e-12)


def test_newton_engine_option_checked():
    data, starts = _problems("ls", 2, R=2)
    with pytest.raises(ConfigError, match="newton_engine"):
        hn.solve_plan(data, starts, engine="gpu")
    from dualopt.controllers.horizon import DualHorizon

    with pytest.raises(ConfigError, match="newton_engine"):
        DualHorizon(horizon=2, newton_engine="fast")


@needs_numba
@pytest.mark.parametrize("kind,N,cost,u_max", [("ls", 5, "dual", None), ("projection", 4, "dual", 0.6),
                                               ("ls", 3, "expected", None)])
def test_early_stops_never_lose_a_start_s_minimum(kind, N, cost, u_max):
    """The runs after the first stop early (at the best minimum so far, or in a basin above it) and reuse
    Hessians; the result is still no worse than any start's own Newton run carried to convergence, also
    with each run's starts ordered worst first (so the best minimum is found by the last run)."""
    data, starts = _problems(kind, N, R=24, cost=cost, seed=5)
    # large plans of either sign and alternating: starts that reach different local minima
    starts = starts + [np.full((24, N), 2.0), np.full((24, N), -2.0), 2.0 * (-1.0) ** np.arange(N) * np.ones((24, 1))]
    p = data.theta.shape[1]
    R = data.R
    P = np.zeros((R, p, p)) if data.P is None else data.P
    um = np.full(R, np.inf if u_max is None else float(u_max))
    alone = np.zeros((len(starts), R))
    for s, U0 in enumerate(starts):  # each start alone, all runs batched (numpy): nothing to stop against
        with np.errstate(all="ignore"):
            alone[s] = hk.newton_run(data.theta.T, data.z.T, U0.T, data.y_ref.T, np.asarray(data.alpha, float),
                                     np.asarray(data.lam, float), np.moveaxis(P, 0, -1), data.P is not None,
                                     cost == "expected", 2, 2, um, 1e-12, 50, False, np.ones(R, bool), U0.T,
                                     np.full(R, np.inf), np.zeros(R, bool), np.zeros((N, N, R)))[1]
    best = alone.min(axis=0)
    # (these starts mostly reach one minimum; that the early stops let a later run reach a lower minimum
    # is checked by tests/test_horizon.py::test_tail_flips_reach_the_lower_minimum, whose flip runs are
    # later runs)
    order = np.argsort(-alone, axis=0)  # worst start first
    S = np.stack(starts)
    worst_first = [S[order[s], np.arange(data.R)] for s in range(len(starts))]
    for st in (starts, worst_first):
        res = hn.solve_plan(data, st, u_max, engine="compiled")
        assert np.all(res.V <= best + 1e-9 * (1 + np.abs(best))), (res.V - best)


@pytest.mark.parametrize("kind,N", [("ls", 1), ("projection", 1), ("ls", 3)])
def test_a_start_next_to_the_minimum_found_never_wins_on_round_off(kind, N):
    """A later run that comes within reach of the best minimum so far stops and ends *at* it: a start
    1e-8 off that minimiser, where V_N is flat to round-off and can be a few ulps lower, never replaces
    it (dual-horizon N = 1 left dual-ls by 1e-8 this way)."""
    data, starts = _problems(kind, N, R=200, seed=7)
    first = hn.solve_plan(data, starts, None, engine="numpy")
    assert np.all(first.status == hn.STATUS.index("converged"))
    near = first.U + 1e-8 * np.random.default_rng(1).normal(size=first.U.shape)
    res = hn.solve_plan(data, [first.U, near], None, engine="numpy")
    assert np.all(res.start == 0), int(np.sum(res.start != 0))
    np.testing.assert_array_equal(res.U, first.U)


@pytest.mark.parametrize("kind,N", [("ls", 5), ("projection", 4)])
def test_chord_probe_ends_a_start_near_the_minimum_without_a_hessian(kind, N, monkeypatch):
    """A later start a little off the first start's minimum (not within _SAME_MINIMUM of it) reaches it
    by the chord probe (the first run's Hessian, gradients only): its run evaluates no Hessian, makes
    no shift run, and ends at that minimum itself (the plan bit-identical to the first run's)."""
    data, starts = _problems(kind, N, R=40, seed=3)
    first = hn.solve_plan(data, starts[:1], None, engine="numpy", flips=False)
    assert np.all(first.status == hn.STATUS.index("converged"))
    scale_ = 5 * hk._SAME_MINIMUM * (1 + np.abs(first.U).max(axis=1, keepdims=True))
    near = first.U + scale_ * np.random.default_rng(2).uniform(-1, 1, size=first.U.shape)
    assert np.all(np.abs(near - first.U).max(axis=1) > hk._SAME_MINIMUM * (1 + np.abs(first.U).max(axis=1)))
    orders = []
    plan_terms = hk.plan_terms
    runs = []

    def counted(theta, z, U, *a):
        orders.append((len(runs), int(a[-1])))
        return plan_terms(theta, z, U, *a)

    newton_run = hk.newton_run

    def counted_run(*a):
        runs.append(a[14])  # the shift flag
        return newton_run(*a)

    monkeypatch.setattr(hk, "plan_terms", counted)
    monkeypatch.setattr(hk, "newton_run", counted_run)
    res = hn.solve_plan(data, [starts[0], near], None, engine="numpy", flips=False)
    np.testing.assert_array_equal(res.U, first.U)
    assert np.all(res.start == 0)
    # runs: 1 the first start, 2 the near start, 3 and 4 their shift runs (made only for starts with an
    # indefinite Hessian)
    assert [o for r, o in orders if r == 2] == [1] * len([o for r, o in orders if r == 2]), orders
    assert not [o for r, o in orders if r == 4]  # the near start counts as positive definite: no shift run
