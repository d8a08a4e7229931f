"""dual-horizon (section 8.2): N = 1 identity, optimality over the one-step plan, derivatives, errors."""

from __future__ import annotations

import numpy as np
import pytest

from dualopt.controllers.base import StepContext
from dualopt.controllers.horizon import (
    DualHorizon,
    IPOPT_STATUS,
    get_nlp,
    one_step_plan,
    rollout,
)
from dualopt.errors import ConfigError
from dualopt.registry import CONTROLLERS, load_all
from dualopt.simulate import RunConfig, run_config, simulate

load_all()


class _Twin:
    """Runs the loop with ``lead`` and asks ``follow`` for u given the very same StepContext."""

    name = "twin"
    requires_P = False

    def __init__(self, lead, follow):
        self.lead, self.follow, self.diff = lead, follow, []

    def reset(self, R, n, m):
        self.lead.reset(R, n, m)
        self.follow.reset(R, n, m)

    def control(self, ctx):
        out = self.lead.control(ctx)
        other = self.follow.control(ctx)
        self.diff.append(np.abs(np.asarray(out.u) - np.asarray(other.u)))
        return out

    def config(self):
        return {"name": self.name}


@pytest.mark.parametrize("plant, estimator, law", [("eq3.37", "projection", "dual-projection"),
                                                   ("eq5.19", "rls", "dual-ls")])
def test_horizon_one_equals_one_step_law(plant, estimator, law):
    """At every step of a 400-step run of the one-step law, dual-horizon N=1 gives the same u (1e-6)."""
    plant_o, est, ctrl, kw = RunConfig(plant=plant, estimator=estimator, controller=law, steps=400).build()
    twin = _Twin(ctrl, DualHorizon(horizon=1))
    res = simulate(plant_o, est, twin, **kw)
    assert res.stop_index[0] == 400 and not any(e.kind in ("diverged", "non-finite") for e in res.events)
    diff = np.concatenate(twin.diff)
    assert diff.size == 400
    assert diff.max() <= 1e-6, (diff.max(), int(np.argmax(diff)))


def test_horizon_one_equals_global_quintic_minimiser():
    """N = 1 against the global minimiser of the generated cost (3.14) on random states."""
    from dualopt._generated import dual_projection as gp

    rng = np.random.default_rng(3)
    R = 40
    theta = rng.normal(size=(R, 4))
    theta[:, 2] = np.where(np.abs(theta[:, 2]) < 0.2, 0.5, theta[:, 2])
    z = rng.normal(scale=2.0, size=(R, 3))
    ctx = StepContext.from_arrays(theta, z, rng.normal(size=R), 2, 2)
    out = DualHorizon(horizon=1, alpha=0.05, lam=3.0).control(ctx)
    b1 = theta[:, 2]
    free_err = np.einsum("rp,rp->r", np.delete(theta, 2, axis=1), z) - ctx.y_ref
    M = 1 + np.einsum("rp,rp->r", z, z)
    grid = np.linspace(-30, 30, 60001)
    V = gp.cost(grid[None, :], b1[:, None], free_err[:, None], 0.05, 3.0, M[:, None])
    u_grid = grid[np.argmin(V, axis=1)]
    V_h = gp.cost(out.u, b1, free_err, 0.05, 3.0, M)
    assert np.all(V_h <= V.min(axis=1) + 1e-9)
    assert np.allclose(out.u, u_grid, atol=2e-3)


@pytest.mark.parametrize("plant, estimator, N", [("eq3.37", "projection", 3), ("eq5.19", "rls", 5)])
def test_optimum_never_above_recursive_one_step_plan(plant, estimator, N):
    """V_N(optimum) <= V_N(one-step law applied recursively along the prediction), at every step."""
    res = run_config(dict(plant=plant, estimator=estimator, controller="dual-horizon", steps=80,
                          controller_options={"horizon": N, "preview": "square-wave"})).run(0)
    s = res.series
    assert np.all(s["V_opt"] <= s["V_onestep"] + 1e-12 * (1 + np.abs(s["V_onestep"])))
    assert np.all(s["improvement"] >= -1e-12)
    # IPOPT improves on the recursive plan (strictly) at most steps
    assert np.mean(s["improvement"] > 1e-12) > 0.5
    assert np.all(s["ipopt_status"] == IPOPT_STATUS.index("Solve_Succeeded"))
    assert np.all(s["fallback"] == 0)


def test_recursive_plan_and_costs_match_numpy_reference():
    """At a sample of states: the casadi cost equals the numpy rollout, and the optimum beats the one-step plan."""
    rng = np.random.default_rng(11)
    n, m, N, R = 2, 2, 4, 12
    theta = rng.normal(size=(R, 4))
    theta[:, n] = 0.5 + np.abs(theta[:, n])
    z = rng.normal(size=(R, 3))
    y_ref = rng.choice([-1.0, 1.0], size=(R, N))
    A = rng.normal(size=(R, 4, 4))
    P = np.einsum("rij,rkj->rik", A, A) + 0.1 * np.eye(4)
    for kind, PP in (("projection", None), ("ls", P)):
        nlp = get_nlp(N, kind, n, m)
        par = nlp.params(theta, z, y_ref, np.full(R, 0.1), np.full(R, 2.0), PP)
        U_os = one_step_plan(theta, z, y_ref, n, m, 0.1, 2.0, PP)
        V_np = rollout(theta, z, U_os, y_ref, n, m, 0.1, 2.0, PP)[0]
        assert np.allclose(nlp.evaluate(U_os, par), V_np, rtol=1e-12, atol=1e-12)
        for r in range(R):
            sol = nlp.solver(x0=U_os[r], p=par[:, r])
            assert nlp.solver.stats()["return_status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
            assert float(sol["f"]) <= V_np[r] + 1e-10
            # first-order optimality of the returned plan
            assert np.max(np.abs(np.asarray(nlp.grad(sol["x"], par[:, r])))) < 1e-6


def test_casadi_gradient_matches_finite_differences():
    rng = np.random.default_rng(5)
    n, m, N, R = 2, 2, 3, 5
    theta = rng.normal(size=(R, 4))
    z = rng.normal(size=(R, 3))
    y_ref = np.ones((R, N))
    P = np.broadcast_to(10 * np.eye(4), (R, 4, 4))
    U = rng.normal(size=(R, N))
    for kind, PP in (("projection", None), ("ls", P)):
        nlp = get_nlp(N, kind, n, m)
        par = nlp.params(theta, z, y_ref, np.full(R, 0.1), np.full(R, 1.0), PP)
        for r in range(R):
            g = np.asarray(nlp.grad(U[r], par[:, r])).ravel()
            fd = np.zeros(N)
            for i in range(N):
                e = np.zeros((1, N))
                e[0, i] = 1e-6
                fd[i] = (rollout(theta[r:r + 1], z[r:r + 1], U[r:r + 1] + e, y_ref[r:r + 1], n, m, 0.1, 1.0,
                                 None if PP is None else PP[r:r + 1])[0][0]
                         - rollout(theta[r:r + 1], z[r:r + 1], U[r:r + 1] - e, y_ref[r:r + 1], n, m, 0.1, 1.0,
                                   None if PP is None else PP[r:r + 1])[0][0]) / 2e-6
            assert np.allclose(g, fd, rtol=1e-5, atol=1e-6)


def test_input_bound_and_batch_and_preview():
    res = run_config(dict(plant="eq3.37", controller="dual-horizon", steps=60, runs=2,
                          controller_options={"horizon": 3, "u_max": 0.5, "preview": "square-wave"}))
    assert np.all(np.abs(res.series["u"]) <= 0.5 + 1e-9)
    assert np.allclose(res.series["u"][0], res.series["u"][1])  # identical runs in a batch
    c = DualHorizon(horizon=4, preview="square-wave")
    ctx = StepContext.from_arrays([[2.0, -1.0, 1.0, 1.0]], [[0.0, 0.0, 0.0]], [1.0], 2, 2, k=48)
    assert np.allclose(c._references(ctx)[0], [1.0, 1.0, -1.0, -1.0])  # y*(48..51): switch at k = 50
    assert np.allclose(DualHorizon(horizon=4)._references(ctx)[0], 1.0)  # held


def test_nonconvergence_falls_back_with_event():
    """max_iter = 1 from a zero start: IPOPT stops early, an event is recorded, the best start plan is applied."""
    ctrl = DualHorizon(horizon=4, starts=("zero",), max_iter=1)
    ctx = StepContext.from_arrays([[2.0, -1.0, 0.3, 0.2]], [[1.0, 0.5, -0.2]], [-1.0], 2, 2)
    ctrl.reset(1, 2, 2)
    out = ctrl.control(ctx)
    assert out.info["fallback"][0] == 1
    assert out.info["ipopt_status"][0] == IPOPT_STATUS.index("Maximum_Iterations_Exceeded")
    ev = [e for e in out.events if e.kind == "ipopt-not-converged"]
    assert len(ev) == 1 and "Maximum_Iterations_Exceeded" in ev[0].message
    assert np.isfinite(out.u[0])
    assert out.info["V_opt"][0] <= out.info["V_onestep"][0]


def test_nlp_cached_once():
    a = get_nlp(2, "projection", 2, 2)
    assert get_nlp(2, "projection", 2, 2) is a
    assert get_nlp(2, "ls", 2, 2) is not a


@pytest.mark.parametrize("bad", [0, -1, 1.5, "two", True])
def test_bad_horizon_rejected(bad):
    with pytest.raises(ConfigError) as exc:
        CONTROLLERS["dual-horizon"](horizon=bad)
    assert exc.value.field == "horizon" if hasattr(exc.value, "field") else "horizon" in str(exc.value)
    assert "horizon" in str(exc.value)


def test_bad_options_rejected():
    for kw, field in (({"starts": ()}, "starts"), ({"starts": ["cold"]}, "starts"), ({"u_max": -1}, "u_max"),
                      ({"estimator_kind": "kalman"}, "estimator_kind"), ({"max_iter": 0}, "max_iter")):
        with pytest.raises(ConfigError) as exc:
            DualHorizon(horizon=2, **kw)
        assert field in str(exc.value)
    with pytest.raises(ConfigError) as exc:
        run_config(dict(plant="eq3.37", controller="dual-horizon", steps=5,
                        controller_options={"horizon": 2, "estimator_kind": "ls"}))
    assert "estimator" in str(exc.value)


def test_casadi_derivatives_match_generated_two_step_projection():
    """N = 2, projection, n = m = 2: casadi's V, gradient and Hessian equal the generated code.

    ``dualopt._generated.dual_horizon`` is emitted by derive/ from the sympy
    derivation of derive/horizon.py (``python -m derive --check`` keeps it
    current; tests/test_generated.py checks it against sympy).
    """
    from dualopt._generated import dual_horizon as gh

    fns = {"cost2": lambda *a: [gh.cost2(*a)], "grad2": gh.grad2, "hess2": gh.hess2}
    rng = np.random.default_rng(17)
    nlp = get_nlp(2, "projection", 2, 2)
    for _ in range(25):
        a1, a2, b1, b2 = rng.normal(size=4)
        y1, y2, up = rng.normal(scale=1.5, size=3)
        yr = rng.normal(size=2)
        alpha, lam = rng.uniform(0.0, 0.5), rng.uniform(0.0, 5.0)
        U = rng.normal(scale=2.0, size=2)
        par = nlp.params(np.array([[a1, a2, b1, b2]]), np.array([[y1, y2, up]]), yr[None, :],
                         np.array([alpha]), np.array([lam]))[:, 0]
        args = (U[0], U[1], b1, b2, a1, a1 * y1 + a2 * y2 + b2 * up, yr[0], yr[1], a2 * y1, y1**2, alpha, lam,
                1 + y1**2 + y2**2 + up**2)  # u1, u2, b1, b2, a1, Cz, y_ref1, y_ref2, w2, S2, alpha, lam, M
        assert float(nlp.cost(U, par)) == pytest.approx(float(fns["cost2"](*args)[0]), rel=1e-12, abs=1e-12)
        g = np.asarray(nlp.grad(U, par)).ravel()
        assert np.allclose(g, np.array(fns["grad2"](*args), float), rtol=1e-10, atol=1e-10)
        H11, H12, H22 = np.array(fns["hess2"](*args), float)
        assert np.allclose(np.asarray(nlp.hess(U, par)), [[H11, H12], [H12, H22]], rtol=1e-10, atol=1e-10)


def test_horizon_experiment_entries_run_small(tmp_path):
    """The registered N-comparison entries run (short), judge from the data and write JSON + PNG."""
    import dualopt.experiments.extensions  # noqa: F401  (registers the ext-* entries)
    from dualopt.experiments.base import write_outcome
    from dualopt.registry import EXPERIMENTS

    o = EXPERIMENTS["ext-horizon-eq6.36-gain"].run(steps=30, horizons=[1, 2])
    assert set(o.runs) == {"N=1", "N=2"} and o.verdict.checks
    assert o.data["metrics"]["N=2"]["min_improvement"] >= -1e-12
    assert "| eq6.36 | 2 |" in o.data["report"]
    j, png = write_outcome(o, tmp_path)
    assert j.exists() and png.read_bytes()[:4] == b"\x89PNG"
