"""Value tests of dualopt/controllers/dual_pp.py (issue 16): dual pole placement (6.3)-(6.19) and the
plant/model law (3.1)-(3.6) of Fig. 3.2, on hand-made steps, against the printed costs in plain numpy.

Dual pole placement: V(u) = (alpha + s1) u^2 / 2 + s0 u + lam / (2 (M + u^2)) (6.3b) with s1, s0 of (6.4')
built here from the design's P, Q (which are checked to solve (6.9)); minimised on the law's bracket by a grid.
Plant/model: (3.4) is a quadratic in (u_p, u_m), solved here as a 2 x 2 linear system.
"""

from __future__ import annotations

import numpy as np
import pytest

from dualopt.controllers.base import StepContext
from dualopt.controllers.dual_pp import (
    DualPlantModel,
    DualPolePlacement,
    plant_model_nonfinite_event,
    stop_rule_event,
)
from dualopt.errors import ConfigError
from dualopt.solver import Status

from mutation_step_data import THETA, YREF, Z, argmin  # n = m = 2, R = 4: the shared hand-made step
YH = np.array([[1.0, -0.5, 0, 0], [0.3, 0.2, 0, 0], [-2.0, 1.0, 0, 0], [0.0, 0.4, 0, 0]])
RH = np.array([[0.5, 0, 0, 0], [1.0, 0, 0, 0], [0.0, 0, 0, 0], [-1.0, 0, 0, 0]])
UH = np.array([[0.25, 0.0, 0, 0], [-1.0, 0, 0, 0], [0.5, 0, 0, 0], [2.0, 0, 0, 0]])


def ctx_of(theta=THETA, z=Z, y_ref=YREF, y_hist=YH, **kw):
    """A fresh context (copies: a test may edit it)."""
    return StepContext.from_arrays(theta.copy(), z.copy(), y_ref, 2, 2, k=5, y_hist=y_hist.copy(),
                                   y_ref_hist=RH.copy(), u_hist=UH.copy(), **kw)



def s_terms(P, Q, theta=THETA):
    """s1, s0 of (6.4') by hand: P[y_hat(k) - y*(k)] + Q u(k-1) = s1 u + s0, y_hat(k) - y* = b1 u + fe."""
    b1 = theta[:, 2]
    fe = (theta[:, [0, 1, 3]] * Z).sum(axis=1) - YREF
    s1 = P[:, 0] * b1 + Q[:, 0]
    s0 = P[:, 0] * fe + P[:, 1] * (YH[:, 0] - RH[:, 0]) + Q[:, 1] * UH[:, 0]
    return s1, s0


def test_dual_pole_placement_minimises_6_3b():
    alpha, lam = 0.2, 0.8
    c = DualPolePlacement(a_star=(1.0, -0.3), alpha=alpha, lam=lam)
    c.reset(4, 2, 2)
    out = c.control(ctx_of())
    P, Q = c.design.P, c.design.Q
    A = np.concatenate([np.ones((4, 1)), -THETA[:, :2]], axis=1)
    for r in range(4):  # (6.9): P B' + Q A = A*
        np.testing.assert_allclose(np.convolve(P[r], THETA[r, 2:]) + np.convolve(Q[r], A[r])[:3],
                                   [1.0, -0.3, 0.0], atol=1e-12)
    s1, s0 = s_terms(P, Q)
    M = 1.0 + (Z * Z).sum(axis=1)
    V = lambda u: (alpha + s1) * u ** 2 / 2 + s0 * u + lam / (2 * (M + u ** 2))  # noqa: E731  (6.3b)
    np.testing.assert_allclose(out.info["s1"], s1, rtol=1e-12)
    np.testing.assert_allclose(out.info["u_c"], -s0 / s1, rtol=1e-10)  # (6.14)
    np.testing.assert_allclose(out.u, argmin(V, out.info["u_c"], out.info["u_l"]), atol=1e-7)
    np.testing.assert_array_equal(out.info["p0"], P[:, 0])
    np.testing.assert_array_equal(out.info["q0"], Q[:, 0])
    np.testing.assert_array_equal(out.info["alpha"], np.full(4, alpha))
    np.testing.assert_array_equal(out.info["lam"], np.full(4, lam))
    np.testing.assert_array_equal(out.info["solver_status"], np.zeros(4))
    assert np.all(out.info["iterations"] >= 1) and not out.hold_estimate.any() and out.events == []
    p = c.last_problem
    assert p.law == "dual-pole-placement" and p.k == 5 and p.meta == {"a_star": [1.0, -0.3]}
    np.testing.assert_array_equal(p.u, out.u)
    np.testing.assert_array_equal(p.status, np.zeros(4, np.int8))
    for u in (-1.0, 0.5):
        np.testing.assert_allclose(p.V(np.full(4, u)), V(np.full(4, u)), rtol=1e-11)
    assert c.config()["a_star"] == [1.0, -0.3] and c.config()["name"] == "dual-pole-placement"
    # alpha = lam = 0: the CE law (6.10)
    c0 = DualPolePlacement(alpha=0.0, lam=0.0)
    out0 = c0.control(ctx_of())
    s1, s0 = s_terms(c0.design.P, c0.design.Q)
    np.testing.assert_allclose(out0.u, -s0 / s1, rtol=1e-10)


def test_dual_pole_placement_schedule_6_21_weighs_the_ce_input():
    e = np.array([0.5, -1.0, 2.0, 0.25])
    c = DualPolePlacement(schedule="6.21", alpha=1.0, lam=0.5)
    out = c.control(ctx_of(e_prev=e))
    s1, s0 = s_terms(c.design.P, c.design.Q)
    zz = (Z * Z).sum(axis=1)
    np.testing.assert_allclose(out.info["alpha"], np.abs(e) / ((s0 / s1) ** 2 + zz + 1.0) ** 2, rtol=1e-10)
    np.testing.assert_allclose(out.info["lam"], 0.5 * np.abs(e), rtol=1e-14)


def test_dual_pole_placement_without_a_design_applies_zero():
    sing = THETA.copy()
    sing[1] = [1.0, -0.25, 2.0, -1.0]  # A = (1 - q^-1 / 2)^2, B' = 2 (1 - q^-1 / 2): singular (Remark 1)
    c = DualPolePlacement()
    out = c.control(ctx_of(sing))
    assert out.hold_estimate.tolist() == [False, True, False, False]
    assert out.u[1] == 0.0 and out.info["u_c"][1] == 0.0 and out.info["u_l"][1] == 0.0
    assert out.u[0] != 0.0 and out.info["u_c"][0] != 0.0
    assert out.info["solver_status"][1] == Status.OVERRIDDEN and c.last_problem.status[1] == Status.OVERRIDDEN
    assert c.last_problem.u[1] == 0.0 and c.last_problem.status.dtype == np.int8
    # (the solver also reports the zero design's bracket as invalid for run 1, whose u is then overridden)
    assert [(e.k, e.run, e.kind) for e in out.events] == [(5, 1, "sylvester-singular"), (5, 1, "bracket-invalid")]
    assert out.events[0].message.startswith("dual-pole-placement: ")
    # a batch of another size resets the design
    out = c.control(StepContext.from_arrays(THETA[:2].copy(), Z[:2].copy(), YREF[:2], 2, 2))
    assert out.u.shape == (2,) and c.design.P.shape == (2, 2)


def test_dual_pole_placement_refusals():
    for kw, field in (({"a_star": ()}, "a_star"), ({"a_star": (np.nan,)}, "a_star"), ({"a_star": ("x",)}, "a_star"),
                      ({"a_star": [[1.0], [2.0, 3.0]]}, "a_star"), ({"rcond_tol": 0.0}, "rcond_tol")):
        with pytest.raises(ConfigError) as err:
            DualPolePlacement(**kw)
        assert err.value.field == field
    with pytest.raises(ConfigError, match="must be a sequence of numbers"):
        DualPolePlacement(a_star=("x",))
    with pytest.raises(ConfigError, match="needs at least one finite coefficient"):
        DualPolePlacement(a_star=())
    assert DualPolePlacement(rcond_tol=1e-3).design.rcond_tol == 1e-3
    c = DualPolePlacement(a_star=(1.0, 0.5, 0.25))
    with pytest.raises(ConfigError):
        c.reset(2, 1, 1)  # deg A* > n + m - 1
    c.reset(3, 2, 2)
    assert (c.R, c.n, c.m) == (3, 2, 2) and c.design.P.shape == (3, 2)


# ------------------------------------------------------------------ plant / model (3.1)-(3.6)
def pm_solution(b1, ep, em, d, alpha, lam):
    """(u_p, u_m) minimising (3.4): lam[(ep + b u_p)^2 + (em + b u_m)^2] + (1 - lam)(d + b u_p - b u_m)^2
    + alpha (u_p^2 + u_m^2), with ep = C'z_p - y*, em = C'z_m - y*, d = C'z_p - C'z_m."""
    out = []
    for r in range(b1.size):
        b, la = b1[r], lam[r]
        H = np.array([[b * b + alpha, -(1 - la) * b * b], [-(1 - la) * b * b, b * b + alpha]])
        g = -np.array([la * b * ep[r] + (1 - la) * b * d[r], la * b * em[r] - (1 - la) * b * d[r]])
        out.append(np.linalg.solve(H, g))
    return np.array(out).T


def pm_terms(theta, y_m_hist, u_m_hist, z=Z, y_ref=YREF):
    C = theta[:, [0, 1, 3]]
    Cz_p = (C * z).sum(axis=1)
    Cz_m = (C * np.concatenate([y_m_hist, u_m_hist], axis=1)).sum(axis=1)
    return Cz_p - y_ref, Cz_m - y_ref, Cz_p - Cz_m, Cz_m


def test_plant_model_first_step_and_model_update():
    alpha = 0.3
    c = DualPlantModel(alpha=alpha)
    c.reset(4, 2, 2)
    ctx = ctx_of()
    out = c.control(ctx)
    # model starts from the plant's regressor: z_m = z_p, so d = 0, and lambda = 0 at the first step (step i)
    ep, em, d, Cz_m = pm_terms(THETA, YH[:, :2], UH[:, :1])
    np.testing.assert_allclose(d, 0.0, atol=1e-15)
    u_p, u_m = pm_solution(THETA[:, 2], ep, em, d, alpha, np.zeros(4))
    np.testing.assert_allclose(out.u, u_p, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(out.info["u_m"], u_m, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(out.info["y_m"], Cz_m + THETA[:, 2] * u_m, rtol=1e-12)  # (3.3)
    b1, fe = THETA[:, 2], ep
    np.testing.assert_allclose(out.info["u_c"], -b1 * fe / (b1 ** 2 + alpha), rtol=1e-12)  # (3.7)
    np.testing.assert_array_equal(out.info["lam"], np.zeros(4))
    np.testing.assert_array_equal(out.info["alpha"], np.full(4, alpha))
    assert np.isnan(out.info["u_l"]).all() and np.all(out.info["iterations"] == 0)
    np.testing.assert_array_equal(out.info["solver_status"], np.zeros(4))
    np.testing.assert_array_equal(out.info["stop_rule"], np.zeros(4))
    assert out.events == [] and out.stop is None
    p = c.last_problem
    assert p.law == "dual-plant-model" and p.k == 5 and p.meta["model"].startswith("(3.4) over u = u_p")
    assert p.meta["second_stage_ref"] == "dualopt._generated.closed_forms:plant_model_second_stage"
    np.testing.assert_array_equal(p.u, out.u)
    # the problem is minimised at the applied u_p
    np.testing.assert_allclose(p.dV(out.u), 0.0, atol=1e-10)
    st = c._state
    np.testing.assert_array_equal(st["y_m_hist"][:, 0], out.info["y_m"])
    np.testing.assert_array_equal(st["y_m_hist"][:, 1], YH[:, 0])
    np.testing.assert_array_equal(st["u_m_hist"][:, 0], out.info["u_m"])
    np.testing.assert_array_equal(st["theta_prev"], THETA)
    np.testing.assert_array_equal(st["y_m_last"], out.info["y_m"])


def test_plant_model_zero_init_and_the_switch():
    alpha, eps = 0.2, 0.05
    c = DualPlantModel(alpha=alpha, model_init="zero", eps=eps, y_limit=3.0)
    out1 = c.control(ctx_of())
    ep, em, d, _ = pm_terms(THETA, np.zeros((4, 2)), np.zeros((4, 1)))
    u_p, u_m = pm_solution(THETA[:, 2], ep, em, d, alpha, np.zeros(4))
    np.testing.assert_allclose(out1.u, u_p, rtol=1e-10)
    # the next step measures y_p(k-1): run 0 close to y_m(k-1) -> lambda = 1; run 2 with y_p^2 > y_limit -> 1
    y_m = out1.info["y_m"]
    yh = YH.copy()
    yh[:, 0] = y_m + np.array([0.1, 1.0, 1.0, 1.0])
    yh[2, 0] = 2.0
    yh[3, 0] = -1.8
    ctx = ctx_of(y_hist=yh)
    out2 = c.control(ctx)
    want = np.where(((yh[:, 0] - y_m) ** 2 < eps) | (yh[:, 0] ** 2 > 3.0), 1.0, 0.0)
    assert want.tolist() == [1.0, 0.0, 1.0, 1.0]
    np.testing.assert_array_equal(out2.info["lam"], want)
    st_y, st_u = np.concatenate([y_m[:, None], np.zeros((4, 1))], axis=1), out1.info["u_m"][:, None]
    ep, em, d, _ = pm_terms(THETA, st_y, st_u, z=ctx.z)
    u_p, u_m = pm_solution(THETA[:, 2], ep, em, d, alpha, want)
    np.testing.assert_allclose(out2.u, u_p, rtol=1e-10)
    np.testing.assert_allclose(out2.info["u_m"], u_m, rtol=1e-10)
    assert c.config() == {"name": "dual-plant-model", **c.weights.config(), "online_test": "prediction-error",
                          "eps": eps, "y_limit": 3.0, "delta": 1e-7, "model_init": "zero", "b1_min": 1e-6,
                          "b1_sign": None, "stop_at_rule": False}


@pytest.mark.parametrize("test", ["parameter-change", "a-priori-error"])
def test_plant_model_other_online_tests(test):
    c = DualPlantModel(online_test=test, eps=0.01)
    c.control(ctx_of())
    theta = THETA.copy()
    theta[1, 0] += 0.5  # run 1's estimate moves
    e = np.array([0.05, 0.05, 1.0, 0.0])
    out = c.control(ctx_of(theta, e_prev=e))
    if test == "parameter-change":
        assert out.info["lam"].tolist() == [1.0, 0.0, 1.0, 1.0]
    else:
        assert out.info["lam"].tolist() == [1.0, 1.0, 0.0, 1.0]


def test_plant_model_stop_rule():
    c = DualPlantModel(delta=0.01, stop_at_rule=True)
    yh = YH.copy()
    c.control(ctx_of(y_hist=yh))
    yh[:, 0] = [0.5, 0.05, 0.0, 2.0]  # seen y_p^2 >= delta on runs 0, 3 only
    out = c.control(ctx_of(y_hist=yh))
    assert out.events == [] and out.stop.tolist() == [False] * 4
    yh[:, 0] = [0.05, 0.05, 0.0, 0.0]  # runs 0 and 3 now below delta: hit (armed); 1, 2 never armed
    ctx = ctx_of(y_hist=yh)
    ctx.active[3] = False
    out = c.control(ctx)
    assert out.stop.tolist() == [True, False, False, True]
    assert [(e.k, e.run, e.kind) for e in out.events] == [(5, 0, "stop-rule")]
    assert out.events[0].data == {"y_p": 0.05, "delta": 0.01}
    assert out.events[0].message == ("dual-plant-model: y_p^2 = 0.0025 < delta = 0.01 (step viii of Fig. 3.2: "
                                     "the thesis ends the process here)")
    np.testing.assert_array_equal(out.info["stop_rule"], [1.0, 0.0, 0.0, 1.0])
    out = c.control(ctx_of(y_hist=yh))  # once per run
    assert out.events == [] and not out.stop.any()
    assert DualPlantModel(delta=0.01).control(ctx_of()).stop is None
    ev = stop_rule_event(2, 1, "x", -0.5, 1e-7)
    assert ev.message.startswith("x: y_p^2 = 0.25 < delta = 1e-07")


def test_plant_model_b1_guard_and_nonfinite():
    theta = THETA.copy()
    theta[2, 2] = 1e-9
    out = DualPlantModel(b1_min=0.01).control(ctx_of(theta))
    assert [(e.run, e.kind) for e in out.events] == [(2, "b1-near-zero")]
    assert out.events[0].message.startswith("dual-plant-model: ")
    theta = THETA.copy()
    theta[1, 1] = np.inf
    c = DualPlantModel()
    out = c.control(ctx_of(theta))
    assert [(e.k, e.run, e.kind) for e in out.events] == [(5, 1, "non-finite")]
    assert out.events[0].message == "dual-plant-model: (3.6) not finite; used (3.7)"
    assert out.info["solver_status"][1] == Status.NON_FINITE and c.last_problem.status[1] == Status.NON_FINITE
    assert plant_model_nonfinite_event(1, 0, "y").data == {}


def test_plant_model_state_resets_and_follows_the_batch():
    c = DualPlantModel()
    c.control(ctx_of())
    c.reset(4, 2, 2)
    assert c._state is None and (c.R, c.n, c.m) == (4, 2, 2)
    c.control(ctx_of())
    out = c.control(StepContext.from_arrays(THETA[:2].copy(), Z[:2].copy(), YREF[:2], 2, 2))
    assert out.u.shape == (2,) and c._state["lam"].shape == (2,)
    assert out.info["lam"].tolist() == [0.0, 0.0]  # a new state: step i) again


@pytest.mark.parametrize("kw,field", [({"alpha": 0.0}, "alpha"), ({"online_test": "x"}, "online_test"),
                                      ({"eps": 0.0}, "eps"), ({"y_limit": -1.0}, "y_limit"), ({"delta": 0.0}, "delta"),
                                      ({"model_init": "x"}, "model_init"), ({"stop_at_rule": 1}, "stop_at_rule")])
def test_plant_model_refusals(kw, field):
    with pytest.raises(ConfigError) as err:
        DualPlantModel(**kw)
    assert err.value.field == field


def test_plant_model_defaults():
    c = DualPlantModel()
    cfg = c.config()
    assert (cfg["online_test"], cfg["eps"], cfg["y_limit"], cfg["delta"], cfg["model_init"]) == (
        "prediction-error", 1e-7, 20.0, 1e-7, "plant")
    assert c.weights.alpha == 0.1 and c.weights.lam == 0.0 and c._state is None
    DualPlantModel(alpha=lambda ctx: 0.0)  # a callable alpha is not checked here


def test_plant_model_first_order_plant_and_first_step_outputs():
    # n = m = 1: the model has no past inputs (z_m = [y_m(k-1)])
    theta = np.array([[0.5, 2.0], [-0.3, 1.0]])
    z = np.array([[1.0], [-2.0]])
    for init in ("plant", "zero"):
        c = DualPlantModel(alpha=0.2, model_init=init, stop_at_rule=True)
        out = c.control(StepContext.from_arrays(theta.copy(), z.copy(), np.array([0.5, 0.0]), 1, 1))
        assert c._state["u_m_hist"].shape == (2, 0)
        ym = z[:, 0] if init == "plant" else np.zeros(2)
        ep, em, d = theta[:, 0] * z[:, 0] - [0.5, 0.0], theta[:, 0] * ym - [0.5, 0.0], theta[:, 0] * (z[:, 0] - ym)
        u_p, _ = pm_solution(theta[:, 1], ep, em, d, 0.2, np.zeros(2))
        np.testing.assert_allclose(out.u, u_p, rtol=1e-10, atol=1e-14)
        assert out.stop.dtype == bool and out.stop.tolist() == [False, False]


def test_plant_model_event_texts_and_the_known_sign():
    out = DualPlantModel(alpha=lambda ctx: np.array([0.1, -1.0, 0.1, 0.1])).control(ctx_of())
    # alpha -> 0 on run 1 with lambda = 0 makes (3.4) singular: (3.6) is not finite there, (3.7) is used
    assert [(e.run, e.kind) for e in out.events] == [(1, "weight-invalid"), (1, "non-finite")]
    assert out.events[0].message.startswith("dual-plant-model: ")
    out = DualPlantModel(b1_sign=-1.0, b1_min=0.01).control(ctx_of())
    assert [e.run for e in out.events] == [0, 2, 3]  # b1_hat > 0 there, against the known sign
    assert out.events[0].data == {"b1_hat": 1.5, "b1_used": -0.01}


def test_refusal_texts():
    cases = [
        ({"stop_at_rule": 1}, "stop_at_rule: must be true or false, got 1"),
        ({"alpha": 0.0}, "alpha: must be > 0 for dual-plant-model (lambda = 0 makes (3.4) singular at alpha = 0)"),
        ({"online_test": "x"}, "online_test: unknown test 'x'; known: prediction-error, parameter-change, "
                               "a-priori-error"),
        ({"model_init": "x"}, "model_init: must be 'plant' or 'zero', got 'x'"),
    ]
    for kw, text in cases:
        with pytest.raises(ConfigError) as err:
            DualPlantModel(**kw)
        assert str(err.value) == text
    with pytest.raises(ConfigError) as err:
        DualPolePlacement(a_star=(np.nan,))
    assert str(err.value) == "a_star: needs at least one finite coefficient"


def test_plant_model_schedule_reaches_the_weights():
    e = np.array([0.5, -1.0, 2.0, 0.25])
    out = DualPlantModel(schedule="4.6", alpha=0.3).control(ctx_of(e_prev=e))
    np.testing.assert_allclose(out.info["alpha"], 0.3 * np.abs(e), rtol=1e-14)  # (4.6)
    ep, em, d, _ = pm_terms(THETA, YH[:, :2], UH[:, :1])
    for r in range(4):  # (3.6) with each run's alpha
        u_r, _ = pm_solution(THETA[[r], 2], ep[[r]], em[[r]], d[[r]], 0.3 * abs(e[r]), np.zeros(1))
        np.testing.assert_allclose(out.u[r], u_r[0], rtol=1e-10, atol=1e-14)


def test_pole_placement_weight_events_name_the_law():
    out = DualPolePlacement(lam=lambda ctx: np.array([0.1, -1.0, 0.2, 0.3])).control(ctx_of())
    ev = [e for e in out.events if e.kind == "weight-invalid"]
    assert [e.run for e in ev] == [1] and ev[0].message.startswith("dual-pole-placement: ")


def test_plant_model_history_of_a_third_order_model():
    # n = m = 3: theta = [a1, a2, a3, b1, b2, b3], z = [y(k-1), y(k-2), y(k-3), u(k-2), u(k-3)]; the model's
    # histories y_m (3 past outputs) and u_m (2 past inputs) shift by one place each step (3.3)
    theta = np.array([[0.4, -0.2, 0.1, 1.2, 0.3, -0.1], [-0.3, 0.25, 0.05, -0.9, 0.2, 0.15]])
    z1 = np.array([[1.0, -0.5, 0.2, 0.3, -0.4], [0.6, 0.1, -0.3, -0.2, 0.5]])
    z2 = np.array([[0.7, 1.0, -0.5, 0.8, 0.3], [-0.4, 0.6, 0.1, 0.25, -0.2]])
    y_ref = np.array([0.5, -0.25])
    c = DualPlantModel(alpha=0.2)
    out1 = c.control(StepContext.from_arrays(theta.copy(), z1.copy(), y_ref, 3, 3, k=1))
    st = c._state
    np.testing.assert_array_equal(st["y_m_hist"], np.column_stack([out1.info["y_m"], z1[:, 0], z1[:, 1]]))
    np.testing.assert_array_equal(st["u_m_hist"], np.column_stack([out1.info["u_m"], z1[:, 3]]))
    out2 = c.control(StepContext.from_arrays(theta.copy(), z2.copy(), y_ref, 3, 3, k=2))
    np.testing.assert_array_equal(out2.info["lam"], [0.0, 0.0])
    C = theta[:, [0, 1, 2, 4, 5]]
    z_m = np.column_stack([out1.info["y_m"], z1[:, 0], z1[:, 1], out1.info["u_m"], z1[:, 3]])
    Cz_p, Cz_m = (C * z2).sum(axis=1), (C * z_m).sum(axis=1)
    u_p, u_m = pm_solution(theta[:, 3], Cz_p - y_ref, Cz_m - y_ref, Cz_p - Cz_m, 0.2, np.zeros(2))
    np.testing.assert_allclose(out2.u, u_p, rtol=1e-10)
    np.testing.assert_allclose(out2.info["y_m"], Cz_m + theta[:, 3] * u_m, rtol=1e-10)  # (3.3)
    np.testing.assert_array_equal(c._state["y_m_hist"],
                                  np.column_stack([out2.info["y_m"], out1.info["y_m"], z1[:, 0]]))
    np.testing.assert_array_equal(c._state["u_m_hist"], np.column_stack([out2.info["u_m"], out1.info["u_m"]]))
