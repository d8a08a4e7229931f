"""Value tests of dualopt/controllers/certainty.py (issue 16: mutants of the CE laws' glue).

Each law is called on one hand-made step (:meth:`StepContext.from_arrays`, no closed loop) and its
u, info, events and ``last_problem`` are compared with the printed formulas written out here in
plain numpy: (3.41), (3.12), (5.3) with the expectation E[(y - y*)^2] = (b1 u + free)^2 + h'P h,
model following (2.20), pole placement (6.9)-(6.10) checked on the polynomials themselves.
"""

from __future__ import annotations

import numpy as np
import pytest

from dualopt.controllers.base import StepContext
from dualopt.controllers.certainty import (
    Cautious,
    ModelReference,
    OneStepAhead,
    PolePlacement,
    PolePlacementDesign,
    WeightedOneStepAhead,
    _cfg_weight,
    _u_max,
    pole_placement_degenerate_event,
    sylvester_event,
)
from dualopt.errors import ConfigError

from mutation_step_data import THETA, YREF, Z  # n = m = 2, R = 4: the shared hand-made step


def ctx_of(theta=THETA, z=Z, y_ref=YREF, **kw):
    """A fresh context (from_arrays keeps the arrays it is given: copies, so a test may edit its context)."""
    return StepContext.from_arrays(theta.copy(), z.copy(), y_ref, 2, 2, k=7, **kw)


def b1_free(theta=THETA, z=Z, y_ref=YREF):
    """b1_hat and C_hat'z - y* of (3.15), by hand for the n = 2 layout."""
    theta = np.atleast_2d(theta)
    C = theta[:, [0, 1, 3]]
    return theta[:, 2], (C * np.atleast_2d(z)).sum(axis=1) - y_ref


def test_str_is_3_41_with_its_quadratic_and_problem():
    b1, fe = b1_free()
    c = WeightedOneStepAhead(alpha=0.3)
    out = c.control(ctx_of())
    want = -b1 * fe / (b1 ** 2 + 0.3)  # (3.41)
    np.testing.assert_allclose(out.u, want, rtol=1e-13)
    np.testing.assert_array_equal(out.info["alpha"], np.full(4, 0.3))
    assert out.events == [] and out.u.flags.writeable and out.u.shape == (4,)
    p = c.get_last_problem()
    assert p is c.last_problem and p.law == "str" and p.k == 7 and p.u_max is None
    assert p.meta == {"model": "(3.7)/(3.41) QP form"}
    np.testing.assert_array_equal(p.u, out.u)
    # V(u) = (b1 u + fe)^2 + alpha u^2 (3.7) at some points
    for u in (-1.0, 0.2, 3.0):
        np.testing.assert_allclose(p.V(np.full(4, u)), (b1 * u + fe) ** 2 + 0.3 * u ** 2, rtol=1e-12)
    assert c.config() == {"name": "str", "alpha": 0.3, "b1_min": 1e-6, "u_max": None}


def test_str_u_max_clips_and_is_recorded():
    b1, fe = b1_free()
    c = WeightedOneStepAhead(alpha=0.05, u_max=0.4)
    out = c.control(ctx_of())
    np.testing.assert_allclose(out.u, np.clip(-b1 * fe / (b1 ** 2 + 0.05), -0.4, 0.4), rtol=1e-13)
    assert np.any(np.abs(out.u) == 0.4)  # some rows bind
    assert c.last_problem.u_max == 0.4
    assert c.config()["u_max"] == 0.4


def test_str_guard_only_at_alpha_zero_and_its_event():
    theta = THETA.copy()
    theta[1, 2] = 1e-9  # |b1_hat| < b1_min
    ctx = ctx_of(theta)
    b1, fe = b1_free(theta)
    out = WeightedOneStepAhead(alpha=0.0, b1_min=1e-3).control(ctx)
    assert [(e.k, e.run, e.kind) for e in out.events] == [(7, 1, "b1-near-zero")]
    assert out.events[0].data == {"b1_hat": 1e-9, "b1_used": 1e-3}
    np.testing.assert_allclose(out.u[1], -fe[1] / 1e-3, rtol=1e-12)
    np.testing.assert_allclose(out.u[[0, 2, 3]], -fe[[0, 2, 3]] / b1[[0, 2, 3]], rtol=1e-12)
    # alpha > 0: no division by b1, no guard
    out = WeightedOneStepAhead(alpha=0.2, b1_min=1e-3).control(ctx)
    assert out.events == []
    np.testing.assert_allclose(out.u, -b1 * fe / (b1 ** 2 + 0.2), rtol=1e-12)


def test_str_b1_sign_and_inactive_runs():
    ctx = ctx_of()
    ctx.active[:] = [True, False, True, True]
    b1, fe = b1_free()
    # b1_sign = +1: run 1 (b1 = -0.8) has the wrong sign -> +b1_min; inactive, so no event
    out = WeightedOneStepAhead(alpha=0.0, b1_min=0.01, b1_sign=1.0).control(ctx)
    assert out.events == []
    np.testing.assert_allclose(out.u[1], -fe[1] / 0.01, rtol=1e-12)
    ctx.active[:] = True
    out = WeightedOneStepAhead(alpha=0.0, b1_min=0.01, b1_sign=-1.0).control(ctx)
    assert [e.run for e in out.events] == [0, 2, 3]
    np.testing.assert_allclose(out.u[1], -fe[1] / b1[1], rtol=1e-12)
    np.testing.assert_allclose(out.u[0], -fe[0] / -0.01, rtol=1e-12)


def test_str_callable_alpha_and_invalid_values():
    b1, fe = b1_free()
    sched = lambda ctx: np.array([0.1, -1.0, np.nan, 0.5])  # noqa: E731
    out = WeightedOneStepAhead(alpha=sched).control(ctx_of())
    np.testing.assert_array_equal(out.info["alpha"], [0.1, 0.0, 0.0, 0.5])
    assert [(e.run, e.kind) for e in out.events] == [(1, "weight-invalid"), (2, "weight-invalid")]
    assert "str:" in out.events[0].message and "alpha" in out.events[0].message
    np.testing.assert_allclose(out.u, -b1 * fe / (b1 ** 2 + np.array([0.1, 0.0, 0.0, 0.5])), rtol=1e-12)
    assert WeightedOneStepAhead(alpha=sched).config()["alpha"] == "callable"
    sched.description = "my schedule"
    assert _cfg_weight(sched) == "my schedule"
    assert _cfg_weight(0.25) == 0.25


def test_one_step_ahead_is_3_12():
    b1, fe = b1_free()
    c = OneStepAhead()
    out = c.control(ctx_of())
    np.testing.assert_allclose(out.u, -fe / b1, rtol=1e-13)  # (3.12)
    assert out.events == [] and out.info == {}
    p = c.get_last_problem()
    assert p.law == "one-step-ahead" and p.k == 7 and p.u_max is None
    assert p.meta == {"model": "(3.12) = (3.7) at alpha = 0, QP form"}
    for u in (-1.0, 0.5):
        np.testing.assert_allclose(p.V(np.full(4, u)), (b1 * u + fe) ** 2, rtol=1e-12)
    assert c.config() == {"name": "one-step-ahead", "b1_min": 1e-6, "b1_sign": None, "u_max": None}
    c = OneStepAhead(u_max=0.5, b1_min=0.01, b1_sign=-1.0)
    out = c.control(ctx_of())
    np.testing.assert_allclose(out.u[1], np.clip(-fe[1] / b1[1], -0.5, 0.5), rtol=1e-13)
    np.testing.assert_allclose(out.u[0], np.clip(-fe[0] / -0.01, -0.5, 0.5), rtol=1e-13)
    assert [(e.k, e.run, e.kind) for e in out.events] == [(7, 0, "b1-near-zero"), (7, 2, "b1-near-zero"),
                                                          (7, 3, "b1-near-zero")]
    assert c.last_problem.u_max == 0.5
    assert c.config() == {"name": "one-step-ahead", "b1_min": 0.01, "b1_sign": -1.0, "u_max": 0.5}


def _spd(R, p, seed=3):
    g = np.random.default_rng(seed)
    A = g.normal(size=(R, p, p))
    return np.einsum("rij,rkj->rik", A, A) + 0.1 * np.eye(p)


def test_cautious_is_5_3_on_the_expected_error():
    P = _spd(4, 4)
    b1, fe = b1_free()
    c = Cautious()
    out = c.control(ctx_of(P=P))

    def expected(u):  # E[(y(k) - y*)^2] = (b1 u + fe)^2 + h'P h, h = [y(k-1), y(k-2), u, u(k-2)]
        h = np.stack([Z[:, 0], Z[:, 1], np.full(4, u), Z[:, 2]], axis=1)
        return (b1 * u + fe) ** 2 + np.einsum("ri,rij,rj->r", h, P, h)

    # the minimiser of a quadratic from three values
    v0, v1, vm = expected(0.0), expected(1.0), expected(-1.0)
    q2, q1 = (v1 + vm) / 2 - v0, (v1 - vm) / 2
    np.testing.assert_allclose(out.u, -q1 / (2 * q2), rtol=1e-10)
    p = c.last_problem
    assert p.law == "cautious" and p.meta == {"model": "(5.3) QP form"} and p.k == 7
    for u in (-0.7, 0.0, 1.3):
        np.testing.assert_allclose(p.V(np.full(4, u)), expected(u), rtol=1e-10)
    assert c.config() == {"name": "cautious", "u_max": None}
    c = Cautious(u_max=0.1)
    out = c.control(ctx_of(P=P))
    np.testing.assert_allclose(out.u, np.clip(-q1 / (2 * q2), -0.1, 0.1), rtol=1e-10)
    assert c.last_problem.u_max == 0.1 and c.config() == {"name": "cautious", "u_max": 0.1}
    with pytest.raises(ConfigError, match="estimator"):
        Cautious().control(ctx_of())


@pytest.mark.parametrize("bad", [True, False, "x", object(), float("inf"), float("nan"), 0.0, -1.0])
def test_u_max_refused(bad):
    with pytest.raises(ConfigError) as err:
        _u_max(bad)
    assert err.value.field == "u_max"


def test_u_max_accepted():
    assert _u_max(None) is None
    assert _u_max(2) == 2.0 and isinstance(_u_max(2), float)
    assert _u_max("0.5") == 0.5


def test_model_reference_follows_the_model_exactly():
    E, H = (1.0, -0.6, 0.08), (0.3, 0.2)
    yh = np.array([[1.0, -0.5, 0.2, 0.0], [0.3, 0.2, 0.1, 0.0], [-2.0, 1.0, 0.0, 0.0], [0.0, 0.4, 0.7, 0.0]])
    rh = np.array([[1.0, 2.0, 3.0, 0.0], [0.5, -0.5, 0.0, 0.0], [0.0, 1.0, 1.0, 0.0], [2.0, 2.0, 2.0, 0.0]])
    ctx = ctx_of(y_hist=yh, y_ref_hist=rh)
    c = ModelReference(E=E, H=H)
    y_m = (0.3 * rh[:, 0] + 0.2 * rh[:, 1] - (-0.6 * yh[:, 0] + 0.08 * yh[:, 1])) / 1.0  # (2.16)
    np.testing.assert_allclose(c.model_output(ctx), y_m, rtol=1e-13)
    out = c.control(ctx)
    np.testing.assert_allclose(out.info["y_model"], y_m, rtol=1e-13)
    # under the model's parameters the prediction equals the model output: y_hat(k) = y_m(k)
    b1, fe = b1_free()
    np.testing.assert_allclose(b1 * out.u + fe + YREF, y_m, rtol=1e-12, atol=1e-12)
    assert out.events == [] and out.u.dtype == float and out.u.shape == (4,)
    assert c.config() == {"name": "model-reference", "E": [1.0, -0.6, 0.08], "H": [0.3, 0.2]}
    # e0 != 1 divides
    c2 = ModelReference(E=(2.0, -1.2, 0.16), H=(0.6, 0.4))
    np.testing.assert_allclose(c2.model_output(ctx), y_m, rtol=1e-13)


def test_model_reference_pads_short_histories_and_guards_b1():
    # histories of 4 columns; E and H longer than that: the missing past is zero
    ctx = ctx_of()
    c = ModelReference(E=(1.0, 0.0, 0.0, 0.0, 0.0, 0.1), H=(0.0,) * 5 + (1.0, 1.0))
    np.testing.assert_array_equal(c.model_output(ctx), np.zeros(4))
    ctx.y_hist[:, 3] = [1.0, 2.0, 3.0, 4.0]
    c = ModelReference(E=(1.0, 0.0, 0.0, 0.0, 0.5), H=(0.0, 0.0, 0.0, 2.0, 7.0))
    ctx.y_ref_hist[:, 3] = 1.0
    np.testing.assert_allclose(c.model_output(ctx), 2.0 - 0.5 * np.array([1.0, 2.0, 3.0, 4.0]))
    theta = THETA.copy()
    theta[2, 2] = 0.0
    out = ModelReference(b1_min=0.5, b1_sign=1.0).control(ctx_of(theta))
    assert [(e.run, e.kind) for e in out.events] == [(1, "b1-near-zero"), (2, "b1-near-zero")]  # run 1: b1 < 0
    assert out.events[1].data == {"b1_hat": 0.0, "b1_used": 0.5}


@pytest.mark.parametrize("kw,field", [({"E": ()}, "E"), ({"E": (0.0, 1.0)}, "E"), ({"E": (1.0, np.inf)}, "E"),
                                      ({"E": (1.0, -1.0)}, "E"), ({"E": (1.0, -2.5, 1.0)}, "E"),
                                      ({"H": (1.0, np.nan)}, "H"), ({"b1_min": 0.0}, "b1_min")])
def test_model_reference_refusals(kw, field):
    with pytest.raises(ConfigError) as err:
        ModelReference(**kw)
    assert err.value.field == field


def test_model_reference_accepts_a_stable_E():
    c = ModelReference(E=(1.0, -0.99), H=(1.0,), b1_sign=-1.0)
    assert c.b1_sign == -1.0 and c.b1_min == 1e-6
    assert ModelReference(E=(2.0,)).E.tolist() == [2.0]


def _poly_check(theta, P, Q, a_star):
    """P B' + Q A == A* (6.9), A = [1, -a1, -a2], B' = [b1, b2]."""
    A = np.concatenate([[1.0], -theta[:2]])
    pb, qa = np.convolve(P, theta[2:]), np.convolve(Q, A)
    got = np.zeros(max(pb.size, qa.size))
    got[:pb.size] += pb
    got[:qa.size] += qa
    want = np.zeros(got.size)
    want[:len(a_star)] = a_star
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_pole_placement_solves_6_9_and_6_10():
    a_star = (1.0, -0.5)
    c = PolePlacement(a_star=a_star)
    c.reset(4, 2, 2)
    yh = np.array([[1.0, -0.5, 0, 0], [0.3, 0.2, 0, 0], [-2.0, 1.0, 0, 0], [0.0, 0.4, 0, 0]])
    rh = np.array([[0.5, 0, 0, 0], [1.0, 0, 0, 0], [0.0, 0, 0, 0], [-1.0, 0, 0, 0]])
    uh = np.array([[0.25, 0.0, 0, 0], [-1.0, 0, 0, 0], [0.5, 0, 0, 0], [2.0, 0, 0, 0]])
    ctx = ctx_of(y_hist=yh, y_ref_hist=rh, u_hist=uh)
    out = c.control(ctx)
    b1, fe = b1_free()
    P, Q = c.design.P, c.design.Q
    for r in range(4):
        _poly_check(THETA[r], P[r], Q[r], a_star)
        # P[y_hat(k) - y*(k)] + Q u(k-1) = 0 with y_hat(k) - y* = b1 u + fe (6.10)
        u = out.u[r]
        lhs = P[r, 0] * (b1[r] * u + fe[r]) + P[r, 1] * (yh[r, 0] - rh[r, 0]) + Q[r, 0] * u + Q[r, 1] * uh[r, 0]
        assert abs(lhs) < 1e-10
    np.testing.assert_array_equal(out.info["p0"], P[:, 0])
    np.testing.assert_array_equal(out.info["q0"], Q[:, 0])
    assert out.info["p0"] is not P[:, 0].base and not np.shares_memory(out.info["p0"], P)
    assert out.events == [] and not out.hold_estimate.any()
    assert c.config() == {"name": "pole-placement", "a_star": [1.0, -0.5]}
    assert PolePlacement().config() == {"name": "pole-placement", "a_star": [1.0]}


def test_pole_placement_singular_keeps_the_design_and_holds():
    c = PolePlacement()
    c.reset(2, 2, 2)
    theta = THETA[:2].copy()
    ctx = ctx_of(theta, Z[:2], YREF[:2])
    c.control(ctx)
    P0, Q0 = c.design.P.copy(), c.design.Q.copy()
    # run 1: A = 1 - 0.5 q^-1, B' = 1 - 0.5 q^-1 up to b1: common factor -> singular
    sing = theta.copy()
    sing[0, 0] = 0.3
    sing[1] = [1.0, -0.25, 2.0, -1.0]  # A = (1 - .5q)^2, B' = 2(1 - .5 q)
    out = c.control(ctx_of(sing, Z[:2], YREF[:2]))
    assert out.hold_estimate.tolist() == [False, True]
    np.testing.assert_array_equal(c.design.P[1], P0[1])
    np.testing.assert_array_equal(c.design.Q[1], Q0[1])
    assert not np.array_equal(c.design.P[0], P0[0])
    assert [(e.k, e.run, e.kind) for e in out.events] == [(7, 1, "sylvester-singular")]
    assert "previous P, Q reused" in out.events[0].message
    assert out.events[0].data["theta_hat"] == [1.0, -0.25, 2.0, -1.0]
    # a fresh design with the singular run first: no design yet, u = 0
    c = PolePlacement()
    c.reset(2, 2, 2)
    ctx = ctx_of(sing, Z[:2], YREF[:2])
    ctx.active[:] = [True, True]
    out = c.control(ctx)
    assert out.u[1] == 0.0 and out.u[0] != 0.0
    assert "no design yet, u = 0" in out.events[0].message and c.design.valid.tolist() == [True, False]
    # an inactive singular run gives no event
    ctx.active[:] = [True, False]
    assert c.control(ctx).events == []


def test_pole_placement_degenerate_event():
    # n = m = 1: P B' + Q A = p0 b1 + q0 - q0 a1 q^-1, so s1 = p0 b1 + q0 is A*'s constant term (6.9):
    # A* = (0, 1) makes (6.10) degenerate, s1 = 0
    c = PolePlacement(a_star=(0.0, 1.0))
    c.reset(2, 1, 1)
    ctx = StepContext.from_arrays(np.array([[0.5, 2.0], [-0.25, 1.0]]), np.array([[1.0], [2.0]]),
                                  np.array([0.5, 0.0]), 1, 1, k=4)
    out = c.control(ctx)
    assert out.u.tolist() == [0.0, 0.0]
    assert [(e.k, e.run, e.kind) for e in out.events] == [(4, 0, "pole-placement-degenerate"),
                                                          (4, 1, "pole-placement-degenerate")]
    ctx.active[:] = [False, True]
    assert [e.run for e in c.control(ctx).events] == [1]
    ev = pole_placement_degenerate_event(3, 0, 1e-13)
    assert (ev.k, ev.run, ev.kind, ev.data) == (3, 0, "pole-placement-degenerate", {})
    assert ev.message == "p0 b1_hat + q0 = 1e-13: (6.10) has no solution, u = 0"


def test_sylvester_event_text():
    ev = sylvester_event(5, 2, "law-x", np.array([1.0, 2.0]), 3.25e-12, True)
    assert (ev.k, ev.run, ev.kind) == (5, 2, "sylvester-singular")
    assert ev.message == ("law-x: Sylvester matrix of theta_hat singular (rcond 3.25e-12); previous P, Q reused, "
                          "theta_hat held (Remark 1, ch. 6)")
    assert ev.data == {"theta_hat": [1.0, 2.0], "rcond": 3.25e-12}
    ev = sylvester_event(5, 2, "law-x", np.array([1.0]), 1e-20, False)
    assert "no design yet, u = 0, theta_hat held" in ev.message


def test_design_reset_rhs_and_degree():
    d = PolePlacementDesign((1.0, 0.2, 0.3), rcond_tol=1e-8)
    assert d.rcond_tol == 1e-8 and d.P is None and d.Q is None
    d.reset(3, 2, 1)
    assert d.P.shape == (3, 2) and d.Q.shape == (3, 1) and not d.P.any() and not d.Q.any()
    assert d.valid.tolist() == [False] * 3
    np.testing.assert_array_equal(d.rhs(2, 2), [1.0, 0.2, 0.3, 0.0])
    with pytest.raises(ConfigError) as err:
        d.reset(3, 1, 1)
    assert err.value.field == "a_star" and "n + m - 1 = 1" in str(err.value)
    PolePlacementDesign((1.0, 0.2)).reset(1, 1, 1)  # degree n + m - 1 exactly is allowed
    assert PolePlacementDesign([2.0]).a_star.tolist() == [2.0]
    assert PolePlacementDesign(1.0).a_star.tolist() == [1.0]
    assert PolePlacementDesign((1.0,)).rcond_tol == 1e-10


def test_design_rcond_tol_decides_singular():
    # n = 1, m = 2: A = 1 - 0.5 q^-1 and B' = 1 - (0.5 - 1e-7) q^-1 have nearly a common root
    theta = np.array([[0.5, 1.0, -0.5 + 1e-7]])
    ctx = StepContext.from_arrays(theta, np.zeros((1, 2)), np.zeros(1), 1, 2)
    lo, hi = PolePlacementDesign((1.0,), 1e-12), PolePlacementDesign((1.0,), 1e-3)
    for d in (lo, hi):
        d.reset(1, 1, 2)
    assert not lo.design(ctx, "x")[2][0]
    assert hi.design(ctx, "x")[2][0]


def test_refusals_name_their_fields_and_say_why():
    with pytest.raises(ConfigError, match="must be a positive number or None, got 'x'"):
        _u_max("x")
    with pytest.raises(ConfigError, match="must be a finite positive number or None, got -1"):
        _u_max(-1)
    for cls, kw, field in ((WeightedOneStepAhead, {"alpha": -1.0}, "alpha"), (WeightedOneStepAhead, {"b1_min": 0}, "b1_min"),
                           (OneStepAhead, {"b1_min": -1.0}, "b1_min"), (ModelReference, {"b1_min": 0.0}, "b1_min")):
        with pytest.raises(ConfigError) as err:
            cls(**kw)
        assert err.value.field == field
    with pytest.raises(ConfigError, match="^E: needs finite coefficients with e0 != 0$"):
        ModelReference(E=(0.0, 0.5))
    with pytest.raises(ConfigError, match=r"must be stable \(2.17\); poles at \[2.0\]"):
        ModelReference(E=(1.0, -2.0))
    with pytest.raises(ConfigError, match="^H: must be finite$"):
        ModelReference(H=(np.inf,))


def test_numeric_strings_are_read_as_numbers():
    ctx = ctx_of()
    a, b = ModelReference(E=("1", "-0.5"), H=("0.5",)), ModelReference(E=(1.0, -0.5), H=(0.5,))
    np.testing.assert_array_equal(a.model_output(ctx), b.model_output(ctx))
    assert a.config() == b.config()
    d = PolePlacementDesign(("1", "0.25"))
    assert d.a_star.tolist() == [1.0, 0.25]
    d.reset(1, 2, 2)


def test_defaults_and_state_before_the_first_step():
    for c in (WeightedOneStepAhead(), OneStepAhead(), Cautious()):
        assert c.get_last_problem() is None
    assert WeightedOneStepAhead().alpha == 0.1
    c = PolePlacement(rcond_tol=1e-3)
    assert c.design.rcond_tol == 1e-3
    c.reset(3, 2, 1)
    assert (c.R, c.n, c.m) == (3, 2, 1)


def test_event_texts_name_the_law():
    theta = THETA.copy()
    theta[0, 2] = 0.0
    for c in (WeightedOneStepAhead(alpha=0.0), OneStepAhead(), ModelReference()):
        ev = c.control(ctx_of(theta)).events
        assert [e.run for e in ev] == [0] and ev[0].message.startswith(f"{c.name}: |b1_hat| = 0 too small")
    out = WeightedOneStepAhead(alpha=lambda ctx: np.array([-1.0, 0.0, 0.0, 0.0])).control(ctx_of())
    assert out.events[0].data == {"weight": "alpha", "value": -1.0}
    c = PolePlacement()
    c.reset(1, 2, 2)
    sing = np.array([[1.0, -0.25, 2.0, -1.0]])
    ev = c.control(StepContext.from_arrays(sing, Z[:1], YREF[:1], 2, 2)).events
    assert ev[0].message.startswith("pole-placement: Sylvester matrix")


def test_floating_point_trouble_stays_inside_the_law():
    import warnings

    # b1_hat = inf with an infinite free error (inf / inf): NaN u, which the closed loop records as a non-finite
    # event; for cautious (5.3) (inf / inf, and b1 = P = 0: 0 / 0) the law's own fallback u = 0 with its
    # non-finite events; the laws themselves raise no warning
    theta = THETA.copy()
    theta[0, 2] = np.inf
    theta[0, 0] = np.inf
    theta[1, 2] = 0.0
    P = _spd(4, 4)
    P[1] = 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for c in (WeightedOneStepAhead(alpha=0.1), OneStepAhead(), ModelReference()):
            assert np.isnan(c.control(ctx_of(theta)).u[0])
        out = Cautious().control(ctx_of(theta, P=P))
        assert out.u[0] == out.u[1] == 0.0 and [(e.run, e.kind) for e in out.events] == [(0, "non-finite"),
                                                                                         (1, "non-finite")]
        # each event says what was not finite: b1_hat and P_bb = P[n, n] (its variance, (5.6b)) of the run
        e0, e1 = out.events
        assert (e0.k, e0.message) == (7, "cautious: (5.3) not finite (b1_hat = inf, P_bb = 12.1); used u = 0")
        assert e0.data == {"b1_hat": np.inf, "P_bb": P[0, 2, 2]} and 12.05 < P[0, 2, 2] < 12.15
        assert (e1.k, e1.message) == (7, "cautious: (5.3) not finite (b1_hat = 0, P_bb = 0); used u = 0")
        assert e1.data == {"b1_hat": 0.0, "P_bb": 0.0}
        # pole placement: s1 = a*_0 = 1e-11 (above PP_S1_MIN) and a huge past error: -s0 / s1 overflows
        c = PolePlacement(a_star=(1e-11, 1.0))
        c.reset(4, 2, 2)
        yh = np.zeros((4, 4))
        yh[:, 0] = 1e300
        assert np.isinf(c.control(ctx_of(y_hist=yh)).u).any()
