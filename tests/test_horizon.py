"""dual-horizon (section 8.2): N = 1 identity, optimality over the one-step plan, derivatives, errors."""

from __future__ import annotations

import numpy as np
import pytest

from dualopt import horizon_model as hm
from dualopt import horizon_newton as hn
from dualopt.controllers.base import StepContext
from dualopt.controllers.horizon import (
    IPOPT_STATUS,
    DualHorizon,
    get_nlp,
    one_step_plan,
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
    """At every step of a 400-step run of the one-step law, dual-horizon N=1 gives the same u (1e-9)."""
    plant_o, est, ctrl, kw = RunConfig(plant=plant, estimator=estimator, controller=law, steps=400).build()
    twin = _Twin(ctrl, DualHorizon(horizon=1))
    res = simulate(plant_o, est, twin, **kw)
    assert res.stop_index[0] == 400 and not any(e.kind in ("diverged", "non-finite") for e in res.events)
    diff = np.concatenate(twin.diff)
    assert diff.size == 400
    assert diff.max() <= 1e-9, (diff.max(), int(np.argmax(diff)))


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


@pytest.mark.parametrize("plant, estimator, N, solver", [("eq3.37", "projection", 3, "newton"),
                                                          ("eq5.19", "rls", 5, "newton"),
                                                          ("eq5.19", "rls", 3, "ipopt")])
def test_optimum_never_above_recursive_one_step_plan(plant, estimator, N, solver):
    """V_N(optimum) <= V_N(one-step law applied recursively along the prediction), at every step."""
    steps = 80 if solver == "newton" else 30
    res = run_config(dict(plant=plant, estimator=estimator, controller="dual-horizon", steps=steps,
                          controller_options={"horizon": N, "preview": "square-wave", "solver": solver})).run(0)
    s = res.series
    assert np.all(s["V_opt"] <= s["V_onestep"] + 1e-12 * (1 + np.abs(s["V_onestep"])))
    assert np.all(s["improvement"] >= -1e-12)
    # the solver improves on the recursive plan (strictly) at most steps
    assert np.mean(s["improvement"] > 1e-12) > 0.5
    if solver == "ipopt":
        assert np.all(s["ipopt_status"] == IPOPT_STATUS.index("Solve_Succeeded"))
    else:
        assert np.all(s["newton_status"] == hn.STATUS.index("converged"))
        assert not [e for e in res.events if e.kind == "newton-not-converged"]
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
        V_np = hm.value(hm.HorizonData(theta, z, y_ref, 0.1, 2.0, PP, n, m), U_os)
        assert np.allclose(nlp.evaluate(U_os, par), V_np, rtol=1e-12, atol=1e-12)
        for r in range(R):
            sol = nlp.solver(x0=U_os[r], p=par[:, r])
            assert nlp.solver.stats()["return_status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
            assert float(sol["f"]) <= V_np[r] + 1e-10
            # first-order optimality of the returned plan
            assert np.max(np.abs(np.asarray(nlp.grad(sol["x"], par[:, r])))) < 1e-6


@pytest.mark.parametrize("cost", ["dual", "expected"])
def test_generated_derivatives_match_casadi_and_finite_differences(cost):
    """Gradient and Hessian of the jet recursion (generated stage derivatives) against casadi's AD and FD."""
    rng = np.random.default_rng(5)
    n, m, N, R = 2, 2, 4, 6
    theta = rng.normal(size=(R, 4))
    z = rng.normal(size=(R, 3))
    y_ref = rng.normal(size=(R, N))
    A = rng.normal(size=(R, 4, 4))
    P = np.einsum("rij,rkj->rik", A, A) + 0.1 * np.eye(4)
    U = rng.normal(size=(R, N))
    for kind, PP in (("projection", None), ("ls", P)):
        if cost == "expected" and PP is None:
            continue
        data = hm.HorizonData(theta, z, y_ref, 0.1, 1.5, PP, n, m, cost)
        V, g, H = hm.derivatives(data, U)
        nlp = get_nlp(N, kind, n, m, cost=cost)
        par = nlp.params(theta, z, y_ref, np.full(R, 0.1), np.full(R, 1.5), PP)
        assert np.allclose(V, nlp.evaluate(U, par), rtol=1e-12, atol=1e-12)
        assert np.allclose(V, hm.value(data, U), rtol=1e-12, atol=1e-12)
        for r in range(R):
            assert np.allclose(g[r], np.asarray(nlp.grad(U[r], par[:, r])).ravel(), rtol=1e-9, atol=1e-9)
            assert np.allclose(H[r], np.asarray(nlp.hess(U[r], par[:, r])), rtol=1e-9, atol=1e-9)
        e = 1e-6
        for i in range(N):
            E = np.zeros(N)
            E[i] = e
            fd = (hm.value(data, U + E) - hm.value(data, U - E)) / (2 * e)
            assert np.allclose(g[:, i], fd, rtol=1e-5, atol=1e-6)


def test_expected_cost_adds_the_cautious_term():
    """cost='expected': V_N + sum_j h_j'P_j h_j (P propagated), from the same recursion."""
    rng = np.random.default_rng(8)
    n, m, N, R = 2, 2, 3, 4
    theta, z, y_ref = rng.normal(size=(R, 4)), rng.normal(size=(R, 3)), rng.normal(size=(R, N))
    P = np.broadcast_to(2.0 * np.eye(4), (R, 4, 4))
    U = rng.normal(size=(R, N))
    base = hm.value(hm.HorizonData(theta, z, y_ref, 0.1, 1.0, P, n, m), U)
    exp_ = hm.value(hm.HorizonData(theta, z, y_ref, 0.1, 1.0, P, n, m, "expected"), U)
    # sum_j s_j = sum_j (1/V1_j - 1) from the lam-only cost
    lam_only = hm.value(hm.HorizonData(theta, z, y_ref, 0.0, 1.0, P, n, m), U) - hm.value(
        hm.HorizonData(theta, z, y_ref, 0.0, 0.0, P, n, m), U)
    assert np.all(exp_ - base > 0) and np.all(lam_only > 0)
    # explicit: propagate P with (2.6') and add h'Ph per stage
    s_sum = np.zeros(R)
    Pj = np.array(P)
    ys, us = z[:, :n].copy(), z[:, n:].copy()
    for j in range(N):
        h = np.concatenate([ys, U[:, j:j + 1], us], axis=1)
        s_sum += np.einsum("ri,rij,rj->r", h, Pj, h)
        Pj = hm.propagate_P(Pj, h)
        ys = np.concatenate([np.einsum("rp,rp->r", h, theta)[:, None], ys[:, :-1]], axis=1)
        us = np.concatenate([U[:, j:j + 1], us[:, :-1]], axis=1)
    assert np.allclose(exp_ - base, s_sum, rtol=1e-12)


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
    ctrl = DualHorizon(horizon=4, starts=("zero",), max_iter=1, solver="ipopt")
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


def test_one_stage_is_the_one_step_cost():
    """N = 1 of the recursion equals (3.14) (generated dual_projection.cost) and (5.11) (dual_ls.cost)."""
    from dualopt._generated import dual_ls as gl
    from dualopt._generated import dual_projection as gp

    rng = np.random.default_rng(21)
    n, m, R = 2, 2, 50
    theta, z, y_ref = rng.normal(size=(R, 4)), rng.normal(size=(R, 3)), rng.normal(size=(R, 1))
    A = rng.normal(size=(R, 4, 4))
    P = np.einsum("rij,rkj->rik", A, A) + 0.1 * np.eye(4)
    u = rng.normal(scale=2.0, size=(R, 1))
    alpha, lam = rng.uniform(0, 1, R), rng.uniform(0, 5, R)
    b1 = theta[:, n]
    free_err = np.einsum("rp,rp->r", np.delete(theta, n, axis=1), z) - y_ref[:, 0]  # (3.15)
    M = 1 + np.einsum("rp,rp->r", z, z)
    want = gp.cost(u[:, 0], b1, free_err, alpha, lam, M)  # (3.14)
    got = hm.value(hm.HorizonData(theta, z, y_ref, alpha, lam, None, n, m), u)
    assert np.allclose(got, want, rtol=1e-12, atol=0)
    others = [0, 1, 3]
    P_bb, Pbc_z = P[:, n, n], np.einsum("rp,rp->r", P[:, n, others], z)
    zPccz = np.einsum("ri,rij,rj->r", z, P[:, others][:, :, others], z)
    want = gl.cost(u[:, 0], b1, free_err, alpha, lam, P_bb, Pbc_z, zPccz)  # (5.11)
    got = hm.value(hm.HorizonData(theta, z, y_ref, alpha, lam, P, n, m), u)
    assert np.allclose(got, want, rtol=1e-12, atol=0)


def test_recursion_equals_unrolled_two_step_cost():
    """The jet recursion's V, gradient and Hessian at N = 2 equal the unrolled symbolic cost2/grad2/hess2."""
    from dualopt._generated import dual_horizon as gh

    rng = np.random.default_rng(23)
    R = 30
    a1, a2, b1, b2 = rng.normal(size=(4, R))
    y1, y2, up = rng.normal(scale=1.5, size=(3, R))
    yr = rng.normal(size=(R, 2))
    alpha, lam = rng.uniform(0.0, 0.5, R), rng.uniform(0.0, 5.0, R)
    U = rng.normal(scale=2.0, size=(R, 2))
    data = hm.HorizonData(np.stack([a1, a2, b1, b2], 1), np.stack([y1, y2, up], 1), yr, alpha, lam, None, 2, 2)
    V, g, H = hm.derivatives(data, U)
    args = (U[:, 0], U[:, 1], b1, b2, a1, a1 * y1 + a2 * y2 + b2 * up, yr[:, 0], yr[:, 1], a2 * y1, y1**2, alpha,
            lam, 1 + y1**2 + y2**2 + up**2)
    assert np.allclose(V, gh.cost2(*args), rtol=1e-12)
    assert np.allclose(g, np.stack(gh.grad2(*args), 1), rtol=1e-10, atol=1e-10)
    H11, H12, H22 = gh.hess2(*args)
    assert np.allclose(H, np.stack([np.stack([H11, H12], 1), np.stack([H12, H22], 1)], 1), rtol=1e-10, atol=1e-10)


def _closed_loop_problems(plant, estimator, N, steps=25, runs=5, u_max=None):
    """Horizon problems met along closed-loop runs of dual-horizon (diverse through random theta0)."""
    rng = np.random.default_rng(3)
    out = []
    ctrl = DualHorizon(horizon=N, preview="square-wave", u_max=u_max)
    plant_o, est, _, kw = RunConfig(plant=plant, estimator=estimator, controller="dual-horizon",
                                    steps=steps, runs=runs).build()
    kw["theta0"] = np.asarray(kw.get("theta0", 0.1)) + rng.normal(scale=0.3, size=(runs, 4))

    class Rec:
        name, requires_P = "rec", False

        def reset(self, R, n, m):
            ctrl.reset(R, n, m)

        def control(self, ctx):
            o = ctrl.control(ctx)
            if ctx.k % 5 == 0:
                out.append(ctrl.last_problem)
            return o

        def config(self):
            return {}

    simulate(plant_o, est, Rec(), **kw)
    return out


@pytest.mark.parametrize("plant, estimator, N, u_max", [("eq3.37", "projection", 5, None), ("eq5.19", "rls", 5, 0.8)])
def test_newton_not_above_ipopt_best_of_starts(plant, estimator, N, u_max):
    """On closed-loop problems, Newton's V_N <= IPOPT's best of the same starts (+1e-9 relative), |u| <= u_max."""
    probs = _closed_loop_problems(plant, estimator, N, u_max=u_max)
    assert probs
    lb, ub = (-np.inf, np.inf) if u_max is None else (-u_max, u_max)
    checked = 0
    for pr in probs:
        nlp = get_nlp(N, pr.kind, pr.n, pr.m)
        if u_max is not None:
            assert np.all(np.abs(pr.U) <= u_max + 1e-12)
        for r in range(pr.U.shape[0]):
            par = nlp.params(pr.data.theta, pr.data.z, pr.data.y_ref, pr.data.alpha, pr.data.lam, pr.data.P)
            best = min(nlp.solve(U0[r], par[:, r], lb, ub)[1] for U0 in pr.starts.values())
            assert pr.V[r] <= best + 1e-9 * (1 + abs(best)), (pr.k, r, pr.V[r], best)
            checked += 1
    assert checked >= 20


def test_newton_nonconvergence_is_an_event_and_verify_records_disagreement():
    """newton_max_iter = 1: 'newton-not-converged' events; verify_every=1 then finds IPOPT cheaper (event)."""
    ctrl = DualHorizon(horizon=4, starts=("zero",), newton_max_iter=1, verify_every=1)
    ctx = StepContext.from_arrays([[2.0, -1.0, 0.3, 0.2]], [[1.0, 0.5, -0.2]], [-1.0], 2, 2)
    ctrl.reset(1, 2, 2)
    out = ctrl.control(ctx)
    kinds = [e.kind for e in out.events]
    assert "newton-not-converged" in kinds
    assert out.info["newton_status"][0] == hn.STATUS.index("max-iterations")
    ev = [e for e in out.events if e.kind == "newton-ipopt-disagree"]
    assert len(ev) == 1 and ev[0].data["V_ipopt"] < ev[0].data["V_newton"]
    assert set(ev[0].data["problem"]) >= {"theta", "z", "y_ref", "alpha", "lam", "P"}
    assert np.isfinite(out.u[0]) and out.info["V_opt"][0] <= out.info["V_onestep"][0]
    # converged Newton: verification finds nothing
    ctrl = DualHorizon(horizon=4, verify_every=1)
    ctrl.reset(1, 2, 2)
    out = ctrl.control(ctx)
    assert not [e for e in out.events if e.kind in ("newton-ipopt-disagree", "newton-not-converged")]


def test_new_options_rejected():
    for kw, field in (({"solver": "bfgs"}, "solver"), ({"cost": "mean"}, "cost"), ({"verify_every": -1}, "verify_every"),
                      ({"verify_every": 1.5}, "verify_every"), ({"newton_max_iter": 0}, "newton_max_iter"),
                      ({"cost": "expected", "estimator_kind": "projection"}, "cost")):
        with pytest.raises(ConfigError) as exc:
            DualHorizon(horizon=2, **kw)
        assert field in str(exc.value)
    with pytest.raises(ConfigError) as exc:
        run_config(dict(plant="eq3.37", controller="dual-horizon", steps=5,
                        controller_options={"horizon": 2, "cost": "expected"}))
    assert "cost" in str(exc.value)


# Three (6.36), N = 10 problems of the agreement study (benchmarks/horizon.py) where every start led
# Newton to a higher local minimum than IPOPT's; the tail-flip / delay runs of solve_plan find IPOPT's.
_LOWER_BY_IPOPT = [
    ([1.81140969260016, -0.8559090050158181, 0.3223127019906454, 0.8515487420588009],
     [1.681206263853528, 0.4283352085540252, -1.6382787221383885], [1.0] * 10),
    ([1.8752052846685205, -0.9122108028095143, 0.44484833965976045, 0.9194378698208634],
     [0.15419784155764216, -0.158877889400883, -1.2477474225312442], [0.0] * 5 + [1.0] * 5),
    ([1.650804135771246, -0.6533818999628196, 0.24797746203270893, 0.6878233314760588],
     [1.0636847712037492, 1.2868016957882156, 0.40606852742264343], [1.0] * 10),
]


@pytest.mark.parametrize("theta, z, y_ref", _LOWER_BY_IPOPT)
def test_tail_flips_reach_the_lower_minimum(theta, z, y_ref):
    data = hm.HorizonData(np.array([theta]), np.array([z]), np.array([y_ref]), 0.1, 1.0, None, 2, 2)
    U_os = one_step_plan(data.theta, data.z, data.y_ref, 2, 2, 0.1, 1.0)
    starts = [U_os, np.zeros((1, 10))]
    nlp = get_nlp(10, "projection", 2, 2)
    par = nlp.params(data.theta, data.z, data.y_ref, np.array([0.1]), np.array([1.0]))[:, 0]
    v_ipopt = min(nlp.solve(U0[0], par, -np.inf, np.inf)[1] for U0 in starts)
    tol = 1e-9 * max(1.0, abs(v_ipopt))
    assert hn.solve_plan(data, starts, flips=False).V[0] > v_ipopt + tol  # the starts alone: higher minimum
    assert hn.solve_plan(data, starts).V[0] <= v_ipopt + tol


def _bench_horizon():
    """benchmarks/horizon.py as a module (the benchmarks folder is not a package)."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("bench_horizon", Path(__file__).parents[1] / "benchmarks" / "horizon.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_agreement_store_then_check(tmp_path, monkeypatch):
    bh = _bench_horizon()
    quiet = lambda _line: None  # noqa: E731
    # IPOPT's side stands in by a fixed cost (IPOPT itself: test_newton_not_above_ipopt_best_of_starts)
    monkeypatch.setattr(bh, "ipopt_best", lambda prob, r: (1e6, np.zeros(prob.N)))
    (path,) = bh.store(tmp_path, n_problems=18, plants=("eq3.37",), horizons=(2,), runs=2, log=quiet)  # 2 problems
    (row,) = bh.check(tmp_path, log=quiet)["rows"]
    assert (row["problems"], row["ipopt_lower"], row["vs_stored_worse"], row["vs_stored_better"]) == (2, 0, 0, 0)
    f = dict(np.load(path))
    assert np.all(f["V_ipopt"] == 1e6) and f["starts"].shape == (3, 2, 2)
    f["V_ipopt"] = np.full(2, -1.0)  # IPOPT "lower" than Newton (V_N >= 0): reported
    f["V_newton"] = f["V_newton"] + 1e-6 * (1.0 + np.abs(f["V_newton"]))  # the stored solver "worse"
    np.savez(path, **f)
    doc = bh.check(tmp_path, log=quiet)
    assert doc["ipopt_lower_total"] == 2 and doc["rows"][0]["vs_stored_better"] == 2
    assert [x["index"] for x in doc["ipopt_lower"]] == [0, 1]


def test_study_timer_runs_every_file_in_workers_and_refuses_a_used_folder(tmp_path):
    bh = _bench_horizon()
    sweep = tmp_path / "tiny.toml"
    sweep.write_text('[base]\nplant = "eq3.37"\nsteps = 12\nestimator = "projection"\n'
                     '[grid]\nseed = {range = [0, 3]}\n[[grid.variant]]\nlabel = "N=2"\n'
                     'controller = "dual-horizon"\ncontroller_options = {horizon = 2}\n[sweep]\nchunk_size = 2\n')
    other = tmp_path / "other.toml"  # the same plant in a second file: its own folder, one pool for both
    other.write_text(sweep.read_text().replace("range = [0, 3]", "range = [0, 2]"))
    lines = []
    doc = bh.study(tmp_path / "out", workers=2, files=(str(sweep), str(other)), log=lines.append)
    assert [(r["file"], r["runs"], r["lost_chunks"]) for r in doc["files"]] == [(str(sweep), 3, 0), (str(other), 2, 0)]
    assert doc["cpu_workers_s"] > 0.0  # the runs were simulated in the worker processes, not here
    assert doc["cpu_s"] == doc["cpu_workers_s"] + doc["cpu_parent_s"]
    assert 0.0 < doc["files"][0]["done_s"] <= doc["wall_s"] and 0.0 < doc["files"][1]["done_s"] <= doc["wall_s"]
    for stem in ("tiny", "other"):
        assert (tmp_path / "out" / stem / "eq3.37" / "results.csv").exists()
    assert "the study: 5 runs" in lines[-1]
    with pytest.raises(ConfigError, match="not empty"):  # a finished chunk there would be reused, not timed
        bh.study(tmp_path / "out", files=(str(sweep),), log=lines.append)


def test_each_mode_writes_its_json_where_it_says(tmp_path, monkeypatch):
    """--study and --check write into their folder, the other modes here (no mode overwrites another's file)."""
    bh = _bench_horizon()
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(bh, "study", lambda d: {"mode": "study"})
    monkeypatch.setattr(bh, "check", lambda d: {"mode": "check"})
    monkeypatch.setattr(bh, "agreement", lambda n, seed: {"mode": "agreement"})
    import json

    (tmp_path / "s").mkdir()
    (tmp_path / "c").mkdir()
    for argv, path, mode in ((["--study", "s"], "s/horizon_study.json", "study"),
                             (["--check", "c"], "c/horizon_check.json", "check"),
                             ([], "horizon_agreement.json", "agreement"),
                             (["--check", "c", "--out", "mine.json"], "mine.json", "check")):
        assert bh.main(argv) == 0
        assert json.loads((tmp_path / path).read_text())["mode"] == mode
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c", "horizon_agreement.json", "mine.json", "s"]


def test_an_output_it_cannot_write_is_refused_before_the_work(tmp_path, monkeypatch, capsys):
    bh = _bench_horizon()
    monkeypatch.chdir(tmp_path)
    for name in ("study", "check", "agreement"):
        monkeypatch.setattr(bh, name, lambda *a: pytest.fail("the work ran before the output was checked"))
    (tmp_path / "a-file").write_text("x")
    for argv, field in ((["--out", "absent/x.json"], "--out"), (["--check", "c", "--out", "absent/x.json"], "--out"),
                        (["--study", "a-file/s"], "--study")):
        assert bh.main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"horizon.py: error: {field}: ")
