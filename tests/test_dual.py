"""Dual controllers: configuration errors, CE limits, events, closed-loop claims."""

import numpy as np
import pytest

from dualopt.controllers.base import StepContext
from dualopt.errors import ConfigError
from dualopt.estimators import Projection, RecursiveLeastSquares
from dualopt.references import square_wave, unit_pulse
from dualopt.registry import CONTROLLERS, PLANTS, load_all
from dualopt.simulate import simulate

load_all()

DUAL = ["dual-projection", "dual-ls", "dual-gain", "dual-taylor", "dual-minmax", "goodwin", "wittenmark",
        "padilla", "dual-pole-placement", "dual-plant-model"]
NEEDS_P = {"dual-ls", "goodwin", "wittenmark", "padilla"}


def ctx(R=64, seed=0, with_P=True, n=2, m=2):
    rng = np.random.default_rng(seed)
    p = n + m
    theta = rng.normal(size=(R, p))
    theta[:, n] = rng.uniform(0.2, 2.0, R) * rng.choice([-1, 1], R)
    P = None
    if with_P:
        A = rng.normal(size=(R, p, p))
        P = np.einsum("rij,rkj->rik", A, A) + 0.1 * np.eye(p)
    H = 6
    y_hist, u_hist = rng.normal(size=(R, H)), rng.normal(size=(R, H))
    z = np.concatenate([y_hist[:, :n], u_hist[:, : m - 1]], axis=1)
    return StepContext(k=5, n=n, m=m, theta_hat=theta, P=P, z=z, y_ref=rng.normal(size=R), y_hist=y_hist,
                       u_hist=u_hist, y_ref_hist=rng.normal(size=(R, H)), e_prev=rng.normal(size=R),
                       estimator="rls" if with_P else "projection", active=np.ones(R, bool))


@pytest.mark.parametrize("name", DUAL)
def test_registered_and_runs_on_hand_built_context(name):
    c = CONTROLLERS[name]()
    c.reset(64, 2, 2)
    out = c.control(ctx())
    assert out.u.shape == (64,) and np.all(np.isfinite(out.u))
    for key in ("alpha", "lam", "solver_status", "iterations"):
        assert key in out.info and out.info[key].shape == (64,)


@pytest.mark.parametrize("name", DUAL)
@pytest.mark.parametrize("field,value", [("alpha", -0.1), ("alpha", float("nan")), ("lam", -1.0),
                                         ("lam", float("inf"))])
def test_bad_weights_raise_config_error(name, field, value):
    if name == "dual-plant-model" and field == "lam":
        pytest.skip("lam is switched by the on-line test")
    with pytest.raises(ConfigError) as ei:
        CONTROLLERS[name](**{field: value})
    assert ei.value.field == field


@pytest.mark.parametrize("kw,field", [({"schedule": "4.7"}, "schedule"), ({"method": "secant"}, "method"),
                                      ({"u_max": -1}, "u_max"), ({"maxiter": 0}, "maxiter"),
                                      ({"b1_sign": 2}, "b1_sign"), ({"policy": "best"}, "policy")])
def test_bad_options_raise_config_error(kw, field):
    with pytest.raises(ConfigError) as ei:
        CONTROLLERS["dual-projection"](**kw)
    assert ei.value.field == field


def test_other_config_errors():
    with pytest.raises(ConfigError, match="alpha"):
        CONTROLLERS["dual-plant-model"](alpha=0.0)
    with pytest.raises(ConfigError, match="online_test"):
        CONTROLLERS["dual-plant-model"](online_test="magic")
    with pytest.raises(ConfigError, match="lam"):
        CONTROLLERS["padilla"](lam=1.5)
    with pytest.raises(ConfigError, match="a_star"):
        CONTROLLERS["dual-pole-placement"](a_star=[])


def _ce(name):
    return {"dual-pole-placement": CONTROLLERS["pole-placement"]()}.get(name, CONTROLLERS["one-step-ahead"]())


@pytest.mark.parametrize("name", ["dual-projection", "dual-ls", "dual-gain", "dual-taylor", "dual-minmax",
                                  "goodwin", "wittenmark", "dual-pole-placement"])
def test_zero_weights_give_certainty_equivalence(name):
    c = ctx(seed=3)
    dual = CONTROLLERS[name](alpha=0.0, lam=0.0)
    ce = _ce(name)
    for x in (dual, ce):
        x.reset(c.R, c.n, c.m)
    u_d, u_ce = dual.control(c).u, ce.control(c).u
    assert np.allclose(u_d, u_ce, rtol=1e-9, atol=1e-12)


def test_padilla_limits():
    c = ctx(seed=4)
    assert np.allclose(CONTROLLERS["padilla"](lam=1.0).control(c).u, CONTROLLERS["one-step-ahead"]().control(c).u)
    assert np.allclose(CONTROLLERS["padilla"](lam=0.0).control(c).u, CONTROLLERS["cautious"]().control(c).u)


def test_small_lam_solved_problem_tends_to_weighted_one_step():
    c = ctx(seed=5)
    d = CONTROLLERS["dual-projection"](alpha=0.1, lam=1e-12)
    u = d.control(c).u
    assert np.allclose(u, CONTROLLERS["str"](alpha=0.1).control(c).u, rtol=1e-9, atol=1e-9)
    prob = d.last_problem
    assert prob.law == "dual-projection" and prob.status is not None and prob.R == c.R


def test_wittenmark_stationary_points_are_roots_of_its_own_derivative():
    c = ctx(seed=6)
    w = CONTROLLERS["wittenmark"](alpha=0.1, lam=2.0)
    out = w.control(c)
    prob = w.last_problem
    assert np.all(out.info["solver_status"] == 0)
    dV = prob.dV(out.u)  # generated wittenmark_dcost
    assert np.all(np.abs(dV) <= 1e-7 * (1 + np.abs(prob.V(out.u))))
    g = prob.global_minimiser()
    assert np.all(prob.V(out.u) <= g.V + 1e-9 * (1 + np.abs(g.V)))


def test_b1_near_zero_event_and_guard():
    c = ctx(R=4, seed=7)
    c.theta_hat[:, c.n] = [0.0, 1e-9, -1e-9, 1.0]
    d = CONTROLLERS["dual-projection"](b1_sign=1.0, b1_min=1e-3)
    out = d.control(c)
    assert np.all(np.isfinite(out.u))
    kinds = [e.kind for e in out.events]
    assert kinds.count("b1-near-zero") == 3
    assert np.all(d.last_problem.params["b1"] >= 1e-3)


def test_goodwin_nonconvex_event_and_fallback():
    c = ctx(R=8, seed=8)
    c.P = np.broadcast_to(np.eye(4) * 100.0, (8, 4, 4)).copy()  # lam P_bb >> b1^2 + alpha
    out = CONTROLLERS["goodwin"](alpha=0.1, lam=1.0).control(c)
    assert sum(e.kind == "goodwin-nonconvex" for e in out.events) == 8
    assert np.allclose(out.u, CONTROLLERS["str"](alpha=0.1).control(c).u)


def test_taylor_events():
    c = ctx(R=64, seed=9)
    out = CONTROLLERS["dual-taylor"](alpha=0.01, lam=50.0).control(c)
    kinds = {e.kind for e in out.events}
    assert kinds & {"taylor-negative-F", "taylor-nonconvex"}
    nonconvex = out.info["taylor_curvature"] <= 0
    u_c = CONTROLLERS["str"](alpha=0.01).control(c).u
    assert np.allclose(out.u[nonconvex], u_c[nonconvex])


def test_degenerate_bracket_uses_global_minimiser():
    c = ctx(R=1, seed=10)
    d = CONTROLLERS["dual-projection"](alpha=0.1, lam=50.0)
    # make free_err = 0: y_ref = C'z
    C = np.delete(c.theta_hat, c.n, axis=1)
    c.y_ref = np.einsum("rp,rp->r", C, c.z)
    out = d.control(c)
    assert any(e.kind == "bracket-degenerate" for e in out.events)
    assert abs(out.u[0]) > 0


def test_verify_global_and_policy_options():
    c = ctx(seed=11)
    a = CONTROLLERS["dual-projection"](verify_global=True).control(c)
    b = CONTROLLERS["dual-projection"](policy="global").control(c)
    assert not any(e.kind == "bracket-not-global" for e in a.events)
    assert np.allclose(a.u, b.u, rtol=1e-9, atol=1e-12)


def test_sylvester_singular_holds_estimate():
    c = ctx(R=2, seed=12)
    c.theta_hat[0] = [2.0, -1.0, 1.0, 1.0]  # (3.37): A, B' coprime
    c.theta_hat[1] = [1.0, 0.0, 1.0, -1.0]  # A = 1 - q^-1, B' = 1 - q^-1: common factor
    d = CONTROLLERS["dual-pole-placement"]()
    d.reset(2, 2, 2)
    out = d.control(c)
    assert out.hold_estimate is not None and out.hold_estimate.tolist() == [False, True]
    assert any(e.kind == "sylvester-singular" and e.run == 1 for e in out.events)
    assert out.u[1] == 0.0 and np.isfinite(out.u[0])


def _run(plant, est, ctrl, ref, theta0, steps=400, runs=1):
    return simulate(PLANTS[plant](), est, ctrl, ref, steps, theta0, runs=runs, seed=0)


def _sse(r, i=0):
    return r.run(i).metrics["sum_sq_tracking_error"]


def test_dual_projection_beats_str_on_3_37():
    """Figs. 3.8/3.10: dual (alpha = 0.1, lam = 1) vs STR (3.41) alpha = 0.1, projection, 400 steps.

    Measured: dual-projection 132.5, str 515.0 (sum of squared tracking error).
    """
    th = [0.1, 0.1, 0.1, 0.1]
    d = _run("eq3.37", Projection(), CONTROLLERS["dual-projection"](alpha=0.1, lam=1.0), square_wave(50), th)
    s = _run("eq3.37", Projection(), CONTROLLERS["str"](alpha=0.1), square_wave(50), th)
    assert not d.run(0).stopped and not s.run(0).stopped
    assert _sse(d) < _sse(s)


@pytest.mark.parametrize("name,kw", [("dual-projection", {"alpha": 0.1, "lam": 1.0}),
                                     ("dual-gain", {"alpha": 0.1, "lam": 1.0}),
                                     ("dual-taylor", {"alpha": 0.1, "lam": 1.0}),
                                     ("dual-minmax", {"alpha": 0.1, "lam": 1.0})])
def test_bounded_on_3_37(name, kw):
    r = _run("eq3.37", Projection(), CONTROLLERS[name](**kw), square_wave(50), [0.1] * 4)
    m = r.run(0).metrics
    assert not r.run(0).stopped and m["max_abs_y"] < 100 and m["max_abs_u"] < 100


@pytest.mark.parametrize("name,kw", [("dual-ls", {"alpha": 0.1, "lam": 1.0}), ("padilla", {"lam": 0.8}),
                                     ("wittenmark", {"alpha": 0.1, "lam": 1.0})])
def test_bounded_on_5_19(name, kw):
    r = _run("eq5.19", RecursiveLeastSquares(P0=100.0), CONTROLLERS[name](**kw), square_wave(50), [0.1] * 4)
    m = r.run(0).metrics
    assert not r.run(0).stopped and m["max_abs_y"] < 100


def test_goodwin_on_5_19_is_the_thesis_warning():
    """Section 5.2: (5.7) may destabilise; measured: |y| reaches ~5e3 (bounded but huge) with 3 nonconvex events."""
    r = _run("eq5.19", RecursiveLeastSquares(P0=100.0), CONTROLLERS["goodwin"](alpha=0.1, lam=1.0),
             square_wave(50), [0.1] * 4)
    dl = _run("eq5.19", RecursiveLeastSquares(P0=100.0), CONTROLLERS["dual-ls"](alpha=0.1, lam=1.0),
              square_wave(50), [0.1] * 4)
    assert _sse(dl) < _sse(r)
    assert any(e.kind == "goodwin-nonconvex" for e in r.events)


def test_dual_ls_vs_cautious_and_padilla_on_5_19():
    """Fig. 5.1 ordering: the dual law tracks better than Padilla (lam = 0.8)."""
    th = [0.1] * 4
    dl = _run("eq5.19", RecursiveLeastSquares(P0=100.0), CONTROLLERS["dual-ls"](alpha=0.1, lam=1.0),
              square_wave(50), th)
    pa = _run("eq5.19", RecursiveLeastSquares(P0=100.0), CONTROLLERS["padilla"](lam=0.8), square_wave(50), th)
    assert _sse(dl) < _sse(pa)


@pytest.mark.parametrize("kw", [{"schedule": "6.37", "alpha": 1.0, "lam": 1.0}, {"alpha": 0.1, "lam": 1.0}])
def test_dual_pole_placement_bounded_on_6_36(kw):
    r = _run("eq6.36", Projection(), CONTROLLERS["dual-pole-placement"](**kw), unit_pulse(50), [1.0, -0.5, 0.1, 0.2])
    m = r.run(0).metrics
    assert not r.run(0).stopped and m["max_abs_y"] < 100
    assert not any(e.kind == "bracket-invalid" for e in r.events)


@pytest.mark.parametrize("test", ["prediction-error", "parameter-change", "a-priori-error"])
def test_plant_model_runs_and_switches(test):
    r = _run("eq3.8", RecursiveLeastSquares(P0=10000.0), CONTROLLERS["dual-plant-model"](online_test=test),
             "zero" if False else square_wave(50), [0.0, 0.0, 0.1, 0.0], steps=150)
    lam = r.series["lam"][0]
    assert set(np.unique(lam)) <= {0.0, 1.0} and lam[0] == 0.0
    assert np.all(np.isfinite(r.series["u"][0]))


def test_batch_runs_equal_single_runs():
    th = np.array([[0.1] * 4, [0.2, 0.1, 0.3, 0.1], [0.1, 0.0, 0.5, 0.2]])
    b = _run("eq3.37", Projection(), CONTROLLERS["dual-projection"](), square_wave(50), th, steps=100, runs=3)
    for i in range(3):
        s = _run("eq3.37", Projection(), CONTROLLERS["dual-projection"](), square_wave(50), th[i], steps=100)
        assert np.allclose(b.series["y"][i], s.series["y"][0], rtol=1e-9, atol=1e-9)


# ------------------------------------------------------------------ alpha = 0, known parameters (review findings)
@pytest.mark.parametrize("law,est", [("dual-projection", "projection"), ("dual-ls", "rls"), ("wittenmark", "rls")])
def test_alpha0_is_the_half_line_bracket_not_an_event_storm(law, est):
    """alpha = 0 < lam: u_l of (4.11) / u_zero of (5.18) is infinite, Lemma 1's bracket the half-line beyond u_c.

    The law's u is the minimiser of V there (the global one): status converged, no ``bracket-invalid`` event
    (before: one per step), and u is V's minimiser on a fine grid around it.
    """
    from dualopt.simulate import run_config

    cfg = dict(plant="eq3.37", controller=law, estimator=est, alpha=0.0, lam=1.0, steps=40, runs=2, noise_std=0.05,
               seed=[1, 2], engine="numpy")
    r = run_config(cfg)
    assert not r.events
    assert (r.series["solver_status"] == 0).all() and (r.series["bracket_valid"] == 1).all()
    assert np.isinf(r.series["u_l"]).all()
    ctrl = CONTROLLERS[law](alpha=0.0, lam=1.0)
    ctx = StepContext.from_arrays(theta_hat=[[1.2, -0.4, 0.7, 0.3], [0.5, 0.2, -0.9, 0.1]], z=[[1.5, -0.5, 0.4],
                                  [-2.0, 0.3, 1.1]], y_ref=[1.0, -1.0], n=2, m=2, P=np.stack([np.eye(4) * 5.0] * 2))
    out = ctrl.control(ctx)
    assert not out.events and (out.info["solver_status"] == 0).all()
    prob = ctrl.last_problem
    for r_ in range(2):
        u = out.u[r_]
        one = prob.subset([r_])
        grid = u + np.linspace(-20.0, 20.0, 40001) * (1 + abs(u))
        assert one.V(np.array([u]))[0] <= np.min(one.V(grid)) + 1e-12
        u_c = prob.bounds[0][r_]
        assert np.sign(u - u_c) in (0.0, np.sign(prob.bounds[1][r_]))  # on the half-line beyond u_c


def test_masked_M_counts_only_the_estimated_entries():
    """M = 1 + z'z of (3.22) is the projection estimator's denominator 1 + h'h - u^2; with a1 known the
    estimator's gain comes from the reduced regressor (z without y(k-1)), so M does too."""
    from dualopt.controllers.base import projection_M

    z = np.array([[3.0, -0.5, 0.4]])
    ctx = StepContext.from_arrays(theta_hat=[[2.0, -1.0, 1.0, 1.0]], z=z, y_ref=[1.0], n=2, m=2)
    assert projection_M(ctx)[0] == pytest.approx(1.0 + 9.0 + 0.25 + 0.16, rel=1e-14)
    ctx.free = np.array([0.0, 1.0, 1.0, 1.0])  # a1 known
    assert projection_M(ctx)[0] == pytest.approx(1.0 + 0.25 + 0.16, rel=1e-14)
    ctx.free = np.array([1.0, 1.0, 1.0, 0.0])  # b2 known: u(k-2) is z's last entry
    assert projection_M(ctx)[0] == pytest.approx(1.0 + 9.0 + 0.25, rel=1e-14)
    ctrl = CONTROLLERS["dual-projection"](alpha=0.1, lam=1.0)
    ctrl.control(ctx)
    assert ctrl.last_problem.params["M"][0] == pytest.approx(1.0 + 9.0 + 0.25, rel=1e-14)


def test_masked_M_in_the_closed_loop():
    """The closed loop gives the law the estimator's mask: with a1 known, M at step k is 1 + y(k-2)^2 + u(k-2)^2
    (the series hold y(1).. and u(0)..)."""
    from dualopt.plants import make_plant

    plant = make_plant("eq3.37")
    ctrl = CONTROLLERS["dual-projection"](alpha=0.1, lam=1.0)
    est = Projection().hold_known(np.array([True, False, False, False]))
    res = simulate(plant, est, ctrl, square_wave(), 4, [2.0, 0.1, 0.1, 0.1], engine="numpy")
    y, u = res.series["y"][0], res.series["u"][0]
    assert ctrl.last_problem.params["M"][0] == pytest.approx(1.0 + y[1] ** 2 + u[2] ** 2, rel=1e-14)  # z(3) = [y(3), y(2), u(2)]


@pytest.mark.parametrize("law", ["dual-projection", "dual-gain", "dual-minmax", "dual-taylor"])
def test_b1_known_with_a_projection_learning_term_is_refused(law):
    from dualopt.simulate import run_config

    with pytest.raises(ConfigError) as ei:
        run_config(dict(plant="eq3.37", controller=law, known=["b1"], theta0=[0.1, 0.1, 1.0, 0.1], steps=5,
                        engine="numpy"))
    assert ei.value.field == "known"


def test_one_step_law_lookup_imports_no_multistep_controller():
    """The registry is lazy: looking up a one-step law imports neither the horizon nor the optimal
    controller (nor the experiments), and `dualopt simulate`'s parser no other subcommand's module;
    the multistep names are found by lookup and listed after load_all."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = str(Path(__file__).resolve().parent.parent)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([root, os.environ.get("PYTHONPATH", "")]))
    code = ("import sys\n"
            "from dualopt import registry as r\n"
            "r.lookup(r.CONTROLLERS, 'dual-projection', 'c'); r.lookup(r.ESTIMATORS, 'projection', 'e')\n"
            "heavy = [m for m in ('dualopt.controllers.horizon', 'dualopt.controllers.optimal', 'dualopt.optimal',\n"
            "                     'dualopt.horizon_kernel', 'dualopt.experiments') if m in sys.modules]\n"
            "from dualopt.cli import build_parser\n"
            "build_parser(own_only=True).parse_args(['simulate', '--controller', 'dual-projection'])\n"
            "heavy += [m for m in ('dualopt.sweep', 'dualopt.reproduce', 'dualopt.crosscheck') if m in sys.modules]\n"
            "assert not heavy, heavy\n"
            "assert r.lookup(r.CONTROLLERS, 'dual-horizon', 'c').__name__ == 'DualHorizon'\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr
    assert {"dual-horizon", "optimal-dual"} <= set(CONTROLLERS)  # load_all (top of this file) lists them
