"""One per-step problem (DESIGN.md principle 1): what a law applies is what its StepProblem says.

Covers the cross-check engineer's findings: the closed-form laws' problems carry
``u_max`` (1); Goodwin (5.7) on non-convex steps with a bound uses the
constrained minimiser, a box end (2); ``bracket-roundoff`` is decided by the
solver, so a re-solve gives the controller's status (3); dual pole placement
records the u = 0 it applies before any design (4); the certainty-equivalence
laws accept ``u_max`` and expose ``last_problem`` (5); generated d2cost of
(3.35) and (6.4') so ``method="newton"`` runs there (6).
"""

import numpy as np
import pytest

from dualopt import solver as S
from dualopt.controllers.base import StepContext
from dualopt.crosscheck import run_crosscheck
from dualopt.crosscheck_solvers import BracketCheck, GlobalRootsCheck, OsqpCheck
from dualopt.errors import ConfigError
from dualopt.problem import StepProblem, quadratic_minimiser, quadratic_problem
from dualopt.registry import CONTROLLERS, load_all

load_all()


def ctx(R=64, seed=0, with_P=True, n=2, m=2, P_scale=None):
    rng = np.random.default_rng(seed)
    p = n + m
    theta = rng.normal(size=(R, p))
    theta[:, n] = rng.uniform(0.2, 2.0, R) * rng.choice([-1, 1], R)
    P = None
    if with_P:
        A = rng.normal(size=(R, p, p))
        P = np.einsum("rij,rkj->rik", A, A) + 0.1 * np.eye(p)
        if P_scale is not None:
            P = P * P_scale
    H = 6
    y_hist, u_hist = rng.normal(size=(R, H)), rng.normal(size=(R, H))
    z = np.concatenate([y_hist[:, :n], u_hist[:, : m - 1]], axis=1)
    return StepContext(k=5, n=n, m=m, theta_hat=theta, P=P, z=z, y_ref=3 * rng.normal(size=R), y_hist=y_hist,
                       u_hist=u_hist, y_ref_hist=rng.normal(size=(R, H)), e_prev=rng.normal(size=R),
                       estimator="rls" if with_P else "projection", active=np.ones(R, bool))


def _global_agrees(prob: StepProblem, u, tol=1e-9):
    g = GlobalRootsCheck().solve(prob)
    assert g.success.all(), set(g.status)
    np.testing.assert_allclose(g.u, u, rtol=0, atol=tol * np.maximum(1, np.abs(u)).max())


# ------------------------------------------------------------------ 1: u_max on the closed-form laws' problem
@pytest.mark.parametrize("name,kw", [("dual-taylor", {"alpha": 0.1, "lam": 1.0}),
                                     ("goodwin", {"alpha": 0.1, "lam": 0.05}),
                                     ("padilla", {"lam": 0.8})])
def test_closed_form_problem_carries_u_max(name, kw):
    c = ctx(seed=1)
    law = CONTROLLERS[name](u_max=0.3, **kw)
    out = law.control(c)
    prob = law.last_problem
    assert prob.u_max == 0.3
    np.testing.assert_array_equal(prob.u, out.u)
    assert np.all(np.abs(out.u) <= 0.3) and np.sum(np.abs(out.u) == 0.3) >= 5  # the bound is active
    # Every solver finds the u the law applied: the constrained minimiser of the problem's quadratic.
    _global_agrees(prob, out.u)
    convex = prob.params["q2"] > 0
    o = OsqpCheck().solve(prob.subset(np.flatnonzero(convex)))
    assert o.success.all()
    np.testing.assert_allclose(o.u, out.u[convex], atol=1e-5, rtol=0)


# ------------------------------------------------------------------ 2: Goodwin non-convex with a bound
def test_goodwin_nonconvex_with_bound_uses_best_box_end():
    c = ctx(R=64, seed=8, P_scale=50.0)  # lam P_bb >> b1^2 + alpha on most rows
    u_max = 0.5
    law = CONTROLLERS["goodwin"](alpha=0.1, lam=1.0, u_max=u_max)
    out = law.control(c)
    curv = out.info["goodwin_curvature"]
    nc = curv <= 0
    assert nc.sum() >= 32
    prob = law.last_problem
    V = lambda x: prob.V(np.broadcast_to(x, (c.R,)).astype(float))  # noqa: E731  (5.5)-(5.6b)
    assert np.all(np.abs(out.u[nc]) == u_max)
    assert np.all(V(out.u)[nc] <= np.minimum(V(-u_max), V(u_max))[nc])
    # The former fallback, (3.7) clipped, is never better and is worse on most non-convex rows.
    u_w = np.clip(CONTROLLERS["str"](alpha=0.1).control(c).u, -u_max, u_max)
    gain = (V(u_w) - V(out.u))[nc]
    assert np.all(gain >= 0) and np.sum(gain > 1e-9) >= nc.sum() // 2
    ev = [e for e in out.events if e.kind == "goodwin-nonconvex"]
    assert len(ev) == nc.sum() and all("box end" in e.message and e.data["at_box_end"] for e in ev)
    _global_agrees(prob, out.u)  # the box end is the constrained global minimiser


def test_goodwin_nonconvex_without_bound_keeps_fallback():
    c = ctx(R=16, seed=8, P_scale=50.0)
    out = CONTROLLERS["goodwin"](alpha=0.1, lam=1.0).control(c)
    nc = out.info["goodwin_curvature"] <= 0
    assert nc.any()
    np.testing.assert_allclose(out.u[nc], CONTROLLERS["str"](alpha=0.1).control(c).u[nc])
    assert all("used (3.7)" in e.message for e in out.events if e.kind == "goodwin-nonconvex")


def test_quadratic_minimiser_cases():
    q2 = np.array([1.0, 1.0, -1.0, -1.0, 0.0, -2.0])
    q1 = np.array([0.0, -4.0, 1.0, -1.0, 3.0, 0.0])
    u_free = -q1 / (2 * np.where(q2 > 0, q2, 1.0))
    u_free[2:] = [0.1, 0.1, 0.1, -0.2]
    u, end = quadratic_minimiser(q2, q1, np.zeros(6), u_free, 1.0)
    assert u.tolist() == [0.0, 1.0, -1.0, 1.0, -1.0, -1.0]  # tie (q1 = 0): the sign of u_free
    assert end.tolist() == [False, False, True, True, True, True]
    u0, end0 = quadratic_minimiser(q2, q1, np.zeros(6), u_free)
    assert np.array_equal(u0, u_free) and not end0.any()


def test_taylor_nonconvex_with_bound_uses_box_end():
    c = ctx(R=64, seed=9)
    out = CONTROLLERS["dual-taylor"](alpha=0.01, lam=50.0, u_max=0.4).control(c)
    nc = out.info["taylor_curvature"] <= 0
    assert nc.any() and np.all(np.abs(out.u[nc]) == 0.4)


# ------------------------------------------------------------------ 3: bracket-roundoff decided by the solver
def test_solver_marks_roundoff_once():
    eps = 1e-14
    # dV/du = u - 1 - eps: root 1 + eps, a round-off outside the bracket [0, 1]; and a real miss (root 3).
    root = np.array([1 + eps, 3.0])
    dV = lambda u: u - root  # noqa: E731
    cost = lambda U: 0.5 * (U - root[:, None]) ** 2  # noqa: E731
    coeffs = np.zeros((2, 6))
    coeffs[:, 4], coeffs[:, 5] = 1.0, -root
    for method in S.METHODS:
        res = S.solve_bracketed(dV, np.zeros(2), np.ones(2), method=method, d2cost=lambda u: np.ones_like(u),
                                cost=cost, coeffs=coeffs)
        assert res.flag.tolist() == ["bracket-roundoff", "bracket-invalid"], method
        np.testing.assert_allclose(res.root, root)
    # With a bound making the box end win, it is not round-off.
    res = S.solve_bracketed(dV, np.zeros(2), np.ones(2), cost=cost, coeffs=coeffs, u_max=0.5)
    assert res.flag.tolist() == ["bracket-invalid", "bracket-invalid"]


EQ636 = {"plant": "eq6.36", "estimator": "projection", "controller": "dual-pole-placement",
         "theta0": [1.0, -0.5, 0.1, 0.2], "reference": "pulse", "alpha": 1.0, "lam": 1.0,
         "controller_options": {"schedule": "6.37"}, "steps": 400}


def test_resolve_gives_controller_status_on_6_36():
    """Measured: 17 steps with bracket-roundoff; re-solving each problem gives the same status and u."""
    rep = run_crosscheck(EQ636, solvers=[BracketCheck()])
    cc = rep["wrapper"]
    kinds = rep["events"]
    assert kinds.get("bracket-roundoff", 0) > 0 and kinds.get("bracket-invalid", 0) == 0
    n_round = 0
    for rec in cc.records:
        prob, o = rec["problem"], rec["outcomes"]["bracket"]
        assert o.status.tolist() == S.status_names(prob.status).tolist(), rec["k"]
        np.testing.assert_array_equal(o.u, rec["u"])
        n_round += int(np.sum(o.status == "bracket-roundoff"))
        # and the problem, rebuilt from its JSON, solves to the same status
        for r in np.flatnonzero(o.status == "bracket-roundoff"):
            p = StepProblem.from_dict(prob.to_dict(int(r)))
            p.solve()
            assert S.status_names(p.status)[0] == "bracket-roundoff" and p.u[0] == rec["u"][r]
    assert n_round == kinds["bracket-roundoff"]


# ------------------------------------------------------------------ 4: dual pole placement, no design yet
def test_pole_placement_no_design_problem_records_applied_u():
    c = ctx(R=2, seed=12)
    c.theta_hat[0] = [2.0, -1.0, 1.0, 1.0]  # (3.37): A, B' coprime
    c.theta_hat[1] = [1.0, 0.0, 1.0, -1.0]  # common factor: singular Sylvester matrix, no design yet
    d = CONTROLLERS["dual-pole-placement"]()
    d.reset(2, 2, 2)
    out = d.control(c)
    prob = d.last_problem
    assert out.u[1] == 0.0
    np.testing.assert_array_equal(prob.u, out.u)
    assert S.status_names(prob.status).tolist()[1] == "overridden"
    assert out.info["solver_status"][1] == S.Status.OVERRIDDEN


# ------------------------------------------------------------------ 5: CE laws: u_max and last_problem
CE = [("str", {"alpha": 0.1}, False), ("str", {"alpha": 0.0}, False), ("one-step-ahead", {}, False),
      ("certainty-equivalence", {}, False), ("cautious", {}, True)]


@pytest.mark.parametrize("name,kw,with_P", CE)
def test_ce_laws_u_max_and_last_problem(name, kw, with_P):
    c = ctx(seed=2, with_P=with_P)
    free = CONTROLLERS[name](**kw)
    u_free = free.control(c).u
    assert free.last_problem.u_max is None
    np.testing.assert_array_equal(free.last_problem.u, u_free)
    _global_agrees(free.last_problem, u_free)
    law = CONTROLLERS[name](u_max=0.25, **kw)
    out = law.control(c)
    np.testing.assert_array_equal(out.u, np.clip(u_free, -0.25, 0.25))  # convex quadratic: clip
    assert np.sum(np.abs(out.u) == 0.25) >= 10
    prob = law.last_problem
    assert prob.u_max == 0.25 and prob.cost_ref == "dualopt.problem:quadratic_cost"
    np.testing.assert_array_equal(prob.u, out.u)
    _global_agrees(prob, out.u)
    assert law.config()["u_max"] == 0.25


@pytest.mark.parametrize("name", ["str", "one-step-ahead", "certainty-equivalence", "cautious"])
@pytest.mark.parametrize("bad", [0, -1.0, float("nan"), float("inf"), "x", True])
def test_ce_laws_bad_u_max(name, bad):
    with pytest.raises(ConfigError) as ei:
        CONTROLLERS[name](u_max=bad)
    assert ei.value.field == "u_max"


@pytest.mark.parametrize("name", ["str", "one-step-ahead", "model-reference", "dual-projection", "dual-horizon"])
@pytest.mark.parametrize("bad", [0, -1.0, float("nan"), "x", [1]])
def test_bad_b1_min_names_b1_min(name, bad):
    with pytest.raises(ConfigError) as ei:
        CONTROLLERS[name](b1_min=bad)
    assert ei.value.field == "b1_min"


@pytest.mark.parametrize("name", ["str", "one-step-ahead", "model-reference", "dual-projection", "dual-horizon"])
@pytest.mark.parametrize("bad", [2, 0, float("nan"), "x", [1]])
def test_bad_b1_sign_names_b1_sign(name, bad):
    with pytest.raises(ConfigError) as ei:
        CONTROLLERS[name](b1_sign=bad)
    assert ei.value.field == "b1_sign"


def test_one_quadratic_problem_helper():
    import dualopt.controllers.certainty as ce
    import dualopt.controllers.dual as dual
    import dualopt.crosscheck as cc

    assert dual.quadratic_problem is ce.quadratic_problem is cc.quadratic_problem is quadratic_problem
    assert not hasattr(dual, "_quadratic_problem")
    p = quadratic_problem("x", 2, 1.0, np.array([2.0, -2.0]), 0.0, np.array([-1.0, 1.0]), u_max=3)
    assert p.u_max == 3.0 and p.status.tolist() == [0, 0] and p.params["q2"].shape == (2,)


def test_crosscheck_ce_law_with_bound_uses_its_problem():
    rep = run_crosscheck({"plant": "eq3.37", "controller": "str", "alpha": 0.1, "steps": 60,
                          "controller_options": {"u_max": 0.2}}, solvers=[OsqpCheck(), GlobalRootsCheck()])
    cc = rep["wrapper"]
    assert all(rec["problem"].u_max == 0.2 for rec in cc.records)
    assert any(np.any(np.abs(rec["u"]) == 0.2) for rec in cc.records)
    for name in ("osqp", "global-roots"):
        assert rep["tables"][name]["agreeing"] == 60, rep["tables"][name]


# ------------------------------------------------------------------ 6: d2cost of (3.35) and (6.4')
@pytest.mark.parametrize("mod", ["dual_gain", "dual_pole_placement"])
def test_generated_d2cost_is_derivative_of_dcost(mod):
    import importlib

    g = importlib.import_module(f"dualopt._generated.{mod}")
    rng = np.random.default_rng(3)
    R = 50
    a = [rng.uniform(0.2, 2, R), rng.normal(size=R), rng.uniform(0, 1, R), rng.uniform(0, 2, R),
         1 + rng.uniform(0.5, 3, R)]
    u = rng.normal(size=R)
    h = 1e-6
    num = (g.dcost(u + h, *a) - g.dcost(u - h, *a)) / (2 * h)
    np.testing.assert_allclose(g.d2cost(u, *a), num, rtol=1e-6, atol=1e-6)


def test_newton_runs_on_dual_pole_placement():
    base = CONTROLLERS["dual-pole-placement"](alpha=1.0, lam=1.0)
    newt = CONTROLLERS["dual-pole-placement"](alpha=1.0, lam=1.0, method="newton")
    c = ctx(R=32, seed=4, with_P=False)
    for x in (base, newt):
        x.reset(c.R, c.n, c.m)
    ub, un = base.control(c).u, newt.control(c).u
    prob = newt.last_problem
    assert prob.d2cost_ref.endswith("dual_pole_placement:d2cost")
    assert newt.last_decision.method == "newton"
    ok = newt.last_decision.status == 0
    assert ok.sum() >= 10
    np.testing.assert_allclose(un[ok], ub[ok], rtol=1e-9, atol=1e-10)


def test_dual_gain_problem_has_d2cost_and_newton_solves():
    c = ctx(R=32, seed=5, with_P=False)
    law = CONTROLLERS["dual-gain"](alpha=0.1, lam=1.0, method="newton")
    out = law.control(c)
    prob = law.last_problem
    assert prob.d2cost_ref.endswith("dual_gain:d2cost")
    assert np.all(np.isfinite(prob.d2V(out.u)))
    res = prob.subset(np.arange(c.R)).solve("newton")
    assert res.method == "newton"
    np.testing.assert_allclose(res.root, out.u, rtol=1e-9, atol=1e-12)  # no bounds: the global minimiser


def test_plant_model_exposes_its_problem_over_the_applied_input():
    """dual-plant-model (3.4)-(3.6): its StepProblem is (3.4) over u_p with u_m at its second stage.

    Checked against (3.4) typed here from its definition: the reduced cost equals
    V(u, u_m*(u)) at random u, u_m*(u) is where dV/du_m = 0, and the problem's minimiser is
    the u_p the law applies, with u_m*(u_p) the model input it records.
    """
    from dualopt._generated import closed_forms as cf
    from dualopt.simulate import RunConfig, simulate

    rc = RunConfig(plant="eq3.8", estimator="rls", controller="dual-plant-model", alpha=0.1, steps=40,
                   noise_std=0.05, seed=3, runs=3)
    plant, est, ctrl, kw = rc.build()
    res = simulate(plant, est, ctrl, **dict(kw, engine="numpy"))
    prob = ctrl.last_problem
    assert prob is not None and prob.law == "dual-plant-model" and prob.R == 3
    np.testing.assert_allclose(prob.global_minimiser().u, res.series["u"][:, -1], rtol=1e-9)
    assert np.all(prob.params["q2"] > 0)
    # the same problem at random parameters, against (3.4) itself
    rng = np.random.default_rng(1)
    R = 50
    b1, Czp, Czm, yr = rng.uniform(0.2, 2, R), rng.normal(size=R), rng.normal(size=R), rng.normal(size=R)
    alpha, lam = rng.uniform(0.01, 1, R), rng.uniform(0, 1, R)

    def V34(up, um):  # (3.4) with y_p = b1 u_p + C'z_p, y_m = b1 u_m + C'z_m and a reference
        yp, ym = b1 * up + Czp, b1 * um + Czm
        return lam * ((yp - yr) ** 2 + (ym - yr) ** 2) + (1 - lam) * (yp - ym) ** 2 + alpha * (up ** 2 + um ** 2)

    q2, q1, q0 = cf.plant_model_reduced_quadratic(b1, Czp, Czm, yr, alpha, lam)
    u = rng.normal(size=R)
    um = cf.plant_model_second_stage(u, b1, Czp, Czm, yr, alpha, lam)
    np.testing.assert_allclose(q2 * u ** 2 + q1 * u + q0, V34(u, um), rtol=1e-10)
    h = 1e-5
    np.testing.assert_allclose((V34(u, um + h) - V34(u, um - h)) / (2 * h), 0.0, atol=1e-6)
    up_star, um_star = cf.plant_model(b1, Czp, Czm, yr, alpha, lam)  # (3.6)
    np.testing.assert_allclose(-q1 / (2 * q2), up_star, rtol=1e-10)
    np.testing.assert_allclose(cf.plant_model_second_stage(up_star, b1, Czp, Czm, yr, alpha, lam), um_star,
                               rtol=1e-10)


def test_overflowing_P_is_a_recorded_event_not_a_warning():
    """Least squares with forgetting and no excitation: P doubles every step until it overflows (k ~ 1016).

    The cautious law's quadratic (q2 = b1^2 + P_bb) then reaches the float limit; numpy warned
    ``overflow encountered in multiply`` from :func:`dualopt.problem.quadratic_problem` (2 q2). The run must
    stop with a recorded event and print nothing.
    """
    import warnings

    from dualopt.simulate import run_config

    cfg = dict(plant="eq5.19", controller="cautious", estimator="rls", estimator_options={"forgetting": 0.5},
               P0=100.0, reference="zero", steps=1030, engine="numpy")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = run_config(cfg)
    assert r.stop_index[0] < 1030
    assert [e.kind for e in r.events] == ["non-finite"] and r.events[0].k == r.stop_index[0] + 1
