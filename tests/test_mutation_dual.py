"""Value tests of dualopt/controllers/dual.py (issue 16: mutants of the dual laws' glue).

Every law is called on one hand-made step (no closed loop) and compared with its cost written out here in
plain numpy from the printed definitions, minimised by a dense grid refined by golden sections (not the
project's solver): (3.14)-(3.16) projection, (5.11) least squares with h'Ph from the full P, (3.35) the
correction gain, (5.8) Wittenmark with P_bb(k) from the matrix update of P, (3.23)-(3.25) Taylor as the
Newton step of (3.20) about (3.7), (5.7) Goodwin, (5.10) Padilla, (3.27)-(3.28) minmax.
"""

from __future__ import annotations

import numpy as np
import pytest

from dualopt.controllers import dual as D
from dualopt.controllers.base import StepContext
from dualopt.errors import ConfigError
from dualopt.solver import Status

from mutation_step_data import THETA, YREF, Z, argmin  # n = m = 2, R = 4: the shared hand-made step


def _spd(R, p, seed=3):
    g = np.random.default_rng(seed)
    A = g.normal(size=(R, p, p))
    return np.einsum("rij,rkj->rik", A, A) + 0.1 * np.eye(p)


P_LS = _spd(4, 4)


def ctx_of(theta=THETA, z=Z, y_ref=YREF, P=P_LS, **kw):
    """A fresh context (from_arrays keeps the arrays it is given: copies, so a test may edit its context)."""
    return StepContext.from_arrays(theta.copy(), z.copy(), y_ref, 2, 2, k=9, P=None if P is None else P.copy(), **kw)


def terms(theta=THETA, z=Z, y_ref=YREF):
    """b1_hat, C_hat'z - y* (3.15) and M = 1 + z'z (3.22), by hand for the n = 2 layout."""
    b1 = theta[:, 2]
    fe = (theta[:, [0, 1, 3]] * z).sum(axis=1) - y_ref
    return b1, fe, 1.0 + (z * z).sum(axis=1)


def hPh(u, P=P_LS, z=Z):
    """h'P h with h = [y(k-1), y(k-2), u(k-1), u(k-2)] (the estimator's regressor)."""
    h = np.stack([z[:, 0], z[:, 1], np.broadcast_to(u, z[:, 0].shape), z[:, 2]], axis=1)
    return np.einsum("ri,rij,rj->r", h, P, h)


def Pbb_next(u, P=P_LS, z=Z):
    """P_bb(k) from the least-squares update P(k) = P - P h h'P / (1 + h'P h) (2.6')."""
    h = np.stack([z[:, 0], z[:, 1], np.broadcast_to(u, z[:, 0].shape), z[:, 2]], axis=1)
    Ph = np.einsum("rij,rj->ri", P, h)
    return P[:, 2, 2] - Ph[:, 2] ** 2 / (1.0 + np.einsum("ri,ri->r", h, Ph))



def v_proj(alpha, lam):
    b1, fe, M = terms()
    return lambda u: (b1 * u + fe) ** 2 + lam / (M + u ** 2) + alpha * u ** 2  # (3.14)-(3.16)


def v_ls(alpha, lam):
    b1, fe, _ = terms()
    return lambda u: (b1 * u + fe) ** 2 + alpha * u ** 2 + lam / (1.0 + hPh(u))  # (5.11)


def _check_bracket_law(c, V, out):
    lo, hi = out.info["u_c"], out.info["u_l"]
    np.testing.assert_allclose(out.u, argmin(V, lo, hi), atol=1e-7)
    p = c.last_problem
    for u in (-1.5, 0.3, 2.0):
        np.testing.assert_allclose(p.V(np.full(4, u)), V(np.full(4, u)), rtol=1e-11)
    np.testing.assert_array_equal(p.u, out.u)
    assert p.k == 9 and p.law == c.name
    np.testing.assert_array_equal(out.info["solver_status"], np.zeros(4))
    np.testing.assert_array_equal(out.info["bracket_valid"], np.ones(4))
    assert np.all(out.info["iterations"] >= 1) and np.all(out.info["iterations"] == np.round(out.info["iterations"]))
    np.testing.assert_array_equal(p.status, np.zeros(4))
    np.testing.assert_array_equal(p.bounds[0], lo)
    np.testing.assert_array_equal(p.bounds[1], hi)


@pytest.mark.parametrize("method", ["chandrupatla", "bisect", "newton"])
def test_dual_projection_minimises_3_14_in_its_bracket(method):
    c = D.DualProjection(alpha=0.2, lam=1.5, method=method)
    out = c.control(ctx_of())
    _check_bracket_law(c, v_proj(0.2, 1.5), out)
    assert out.events == [] and c.last_problem.bound_names == ("u_c", "u_l")
    np.testing.assert_array_equal(out.info["alpha"], np.full(4, 0.2))
    np.testing.assert_array_equal(out.info["lam"], np.full(4, 1.5))
    b1, fe, M = terms()
    np.testing.assert_allclose(out.info["u_c"], -fe / b1, rtol=1e-12)  # (4.10): the one-step-ahead input (3.12)
    np.testing.assert_allclose(c.last_problem.params["M"], M, rtol=1e-14)
    assert c.last_problem.cost_ref == "dualopt._generated.dual_projection:cost"
    assert c.last_problem.d2cost_ref == "dualopt._generated.dual_projection:d2cost"
    assert c.last_decision is not None and c.get_last_problem() is c.last_problem


def test_dual_projection_tolerances_are_passed_on():
    coarse = D.DualProjection(method="bisect", xtol=1e-2, rtol=0.0, maxiter=200).control(ctx_of())
    fine = D.DualProjection(method="bisect", xtol=1e-12).control(ctx_of())
    assert np.all(coarse.info["iterations"] < fine.info["iterations"])
    np.testing.assert_allclose(coarse.u, fine.u, atol=1e-2)
    capped = D.DualProjection(method="bisect", maxiter=3).control(ctx_of())
    assert np.all(capped.info["iterations"] <= 3)
    assert np.all(capped.info["solver_status"] == Status.MAX_ITERATIONS)
    rel = D.DualProjection(method="bisect", xtol=1e-300, rtol=1e-3).control(ctx_of())
    assert np.all(rel.info["iterations"] < fine.info["iterations"])


def test_dual_projection_u_max_and_global_policy():
    V = v_proj(0.1, 1.0)
    c = D.DualProjection(u_max=0.5)
    out = c.control(ctx_of())
    assert c.last_problem.u_max == 0.5 and np.all(np.abs(out.u) <= 0.5)
    np.testing.assert_allclose(out.u, argmin(V, np.full(4, -0.5), np.full(4, 0.5)), atol=1e-7)
    g = D.DualProjection(policy="global").control(ctx_of())
    np.testing.assert_allclose(g.u, argmin(V, np.full(4, -20.0), np.full(4, 20.0)), atol=1e-7)


def test_dual_projection_lam_zero_is_3_7_and_b1_guard():
    b1, fe, _ = terms()
    out = D.DualProjection(alpha=0.3, lam=0.0).control(ctx_of())
    np.testing.assert_allclose(out.u, -b1 * fe / (b1 ** 2 + 0.3), rtol=1e-12)
    theta = THETA.copy()
    theta[2, 2] = 1e-9
    ctx = ctx_of(theta)
    out = D.DualProjection(b1_min=0.01).control(ctx)
    assert [(e.k, e.run, e.kind) for e in out.events] == [(9, 2, "b1-near-zero")]
    assert out.events[0].data == {"b1_hat": 1e-9, "b1_used": 0.01}
    out = D.DualProjection(b1_min=0.01, b1_sign=-1.0).control(ctx)
    assert [e.run for e in out.events] == [0, 2, 3]
    assert out.events[0].data == {"b1_hat": 1.5, "b1_used": -0.01}
    ctx.active[:] = [True, True, False, True]
    assert D.DualProjection(b1_min=0.01).control(ctx).events == []


def test_schedule_6_21_takes_the_one_step_ahead_input():
    b1, fe, M = terms()
    e = np.array([0.5, -1.0, 2.0, 0.0])
    out = D.DualProjection(schedule="6.21", alpha=2.0, lam=0.5).control(ctx_of(e_prev=e))
    u_ce = -fe / b1  # (3.12)
    np.testing.assert_allclose(out.info["alpha"], 2.0 * np.abs(e) / (u_ce ** 2 + M) ** 2, rtol=1e-12)  # (6.21)
    np.testing.assert_allclose(out.info["lam"], 0.5 * np.abs(e), rtol=1e-14)
    out = D.DualProjection(schedule="4.6", alpha=0.3, lam=0.5).control(ctx_of(e_prev=e))
    np.testing.assert_allclose(out.info["lam"], 0.5 * np.abs(e), rtol=1e-14)
    np.testing.assert_allclose(out.info["alpha"], 0.3 * np.abs(e), rtol=1e-14)  # (4.6)


def test_callable_weight_events():
    sched = lambda ctx: np.array([0.1, -1.0, 0.2, 0.3])  # noqa: E731
    out = D.DualProjection(lam=sched).control(ctx_of())
    assert [(e.run, e.kind) for e in out.events] == [(1, "weight-invalid")]
    assert out.events[0].message.startswith("dual-projection:")
    np.testing.assert_array_equal(out.info["lam"], [0.1, 0.0, 0.2, 0.3])


def test_dual_ls_minimises_5_11():
    c = D.DualLS(alpha=0.05, lam=2.0)
    out = c.control(ctx_of())
    _check_bracket_law(c, v_ls(0.05, 2.0), out)
    assert c.last_problem.bound_names == ("u_pol", "u_zero") and out.events == []
    b1, fe, _ = terms()
    np.testing.assert_allclose(c.last_problem.params["P_bb"], P_LS[:, 2, 2], rtol=1e-14)
    np.testing.assert_allclose(c.last_problem.params["zPccz"], hPh(0.0), rtol=1e-12)
    out = D.DualLS(alpha=0.05, lam=0.0).control(ctx_of())
    np.testing.assert_allclose(out.u, -b1 * fe / (b1 ** 2 + 0.05), rtol=1e-12)
    with pytest.raises(ConfigError, match="estimator"):
        D.DualLS().control(ctx_of(P=None))


def test_wittenmark_minimises_5_8_with_P_bb_of_the_update():
    c = D.Wittenmark(alpha=0.1, lam=1.0)
    out = c.control(ctx_of())
    b1, fe, _ = terms()
    V = lambda u: (b1 * u + fe) ** 2 + 0.1 * u ** 2 + 1.0 * Pbb_next(u)  # noqa: E731  (5.8)
    lo, hi = out.info["u_c"], out.info["u_l"]
    np.testing.assert_allclose(out.u, argmin(V, lo, hi), atol=1e-7)
    p = c.last_problem
    # the problem's cost is (5.8) itself, up to the u-independent part of P_bb(k)
    d = p.V(np.full(4, 0.7)) - p.V(np.full(4, -0.3))
    np.testing.assert_allclose(d, V(np.full(4, 0.7)) - V(np.full(4, -0.3)), rtol=1e-10)
    assert p.cost_ref == "dualopt._generated.closed_forms:wittenmark_cost" and p.d2cost_ref is None
    assert p.meta == {"quintic": "dual_ls.quintic at lam*N", "N": "numerator of (5.8)"}
    np.testing.assert_array_equal(p.params["lam"], np.full(4, 1.0))
    N = P_LS[:, 2, 2] * (1.0 + hPh(0.0)) - np.einsum("ri,ri->r", P_LS[:, 2, [0, 1, 3]], Z) ** 2
    np.testing.assert_allclose(out.info["N"], N, rtol=1e-10)
    np.testing.assert_allclose(c.numerator(P_LS[:, 2, 2], p.params["Pbc_z"], p.params["zPccz"]), N, rtol=1e-10)
    assert out.events == [] and np.all(out.info["solver_status"] == 0)
    # newton has no d2cost here: chandrupatla is used, with its iterations
    nt = D.Wittenmark(alpha=0.1, lam=1.0, method="newton").control(ctx_of())
    np.testing.assert_array_equal(nt.info["iterations"], out.info["iterations"])
    np.testing.assert_array_equal(nt.u, out.u)


def test_wittenmark_nonpositive_numerator_drops_the_learning_term():
    P = P_LS.copy()
    P[1] = -0.1 * np.eye(4)  # N = -0.1 (1 - 0.1 z'z) < 0 on run 1
    b1, fe, _ = terms()
    ctx = ctx_of(P=P)
    c = D.Wittenmark(alpha=0.2, lam=1.0)
    out = c.control(ctx)
    assert [(e.k, e.run, e.kind) for e in out.events] == [(9, 1, "wittenmark-numerator")]
    N1 = out.info["N"][1]
    assert N1 < 0 and out.events[0].data == {"N": N1}
    assert out.events[0].message == (f"wittenmark: numerator of (5.8) N = {float(N1)!r} not positive (P not positive "
                                     "definite); learning term dropped this step")
    np.testing.assert_allclose(out.u[1], -b1[1] * fe[1] / (b1[1] ** 2 + 0.2), rtol=1e-10)
    assert c.last_problem.params["lam"][1] == 0.0 and c.last_problem.params["lam"][0] == 1.0
    assert D.Wittenmark(alpha=0.2, lam=0.0).control(ctx).events == []  # lam = 0: nothing dropped
    ctx.active[:] = [True, False, True, True]
    assert D.Wittenmark(alpha=0.2, lam=1.0).control(ctx).events == []


def test_dual_gain_is_the_global_minimiser_of_3_35():
    b1, fe, M = terms()
    # (3.35) as printed: lam ||K||^-2 = lam / h'h + lam (M + 1) + lam u^2, h'h = z'z + u^2 = M - 1 + u^2
    V = lambda u: (b1 * u + fe) ** 2 + 0.1 * u ** 2 + 0.5 / (M - 1 + u ** 2) + 0.5 * (M + 1) + 0.5 * u ** 2  # noqa: E731
    c = D.DualGain(alpha=0.1, lam=0.5)
    out = c.control(ctx_of())
    np.testing.assert_allclose(out.u, argmin(V, np.full(4, -10.0), np.full(4, 10.0)), atol=1e-7)
    assert out.events == []
    np.testing.assert_allclose(out.info["u_c"], -fe / b1, rtol=1e-12)  # (3.12)
    assert np.isnan(out.info["u_l"]).all() and np.all(out.info["iterations"] == 0)
    assert np.all(out.info["solver_status"] == 0) and np.all(out.info["n_real_roots"] >= 1)
    np.testing.assert_array_equal(out.info["alpha"], np.full(4, 0.1))
    np.testing.assert_array_equal(out.info["lam"], np.full(4, 0.5))
    p = c.last_problem
    assert (p.law, p.cost_ref, p.dcost_ref, p.d2cost_ref, p.bound_names, p.k) == (
        "dual-gain", "dualopt._generated.dual_gain:cost", "dualopt._generated.dual_gain:dcost",
        "dualopt._generated.dual_gain:d2cost", ("none", "none"), 9)
    for u in (-1.0, 0.4, 3.0):
        np.testing.assert_allclose(p.V(np.full(4, u)), V(np.full(4, u)), rtol=1e-11)
    np.testing.assert_array_equal(p.u, out.u)
    assert p.status.dtype == np.int8 and p.u_max is None
    # the quintic is dV/du's numerator: its real roots hold the minimiser
    for r in range(4):
        roots = np.roots(p.quintic[r])
        assert np.min(np.abs(roots - out.u[r])) < 1e-6
    out = D.DualGain(alpha=0.1, lam=0.5, u_max=0.2).control(ctx_of())
    np.testing.assert_allclose(out.u, argmin(V, np.full(4, -0.2), np.full(4, 0.2)), atol=1e-7)


def test_dual_gain_nonfinite_event():
    c = D.DualGain(alpha=0.1, lam=0.5)
    ctx = ctx_of()
    ctx.theta_hat[3, 0] = np.nan
    out = c.control(ctx)
    assert [(e.k, e.run, e.kind) for e in out.events] == [(9, 3, "non-finite")]
    assert out.events[0].message == "dual-gain: no finite minimiser; used (3.7)"
    assert out.info["solver_status"][3] == Status.NON_FINITE and c.last_problem.status[3] == Status.NON_FINITE
    assert np.isfinite(out.u).all()
    assert c.step_events(1, 0, {"nonfinite": 0.0}) == []


def test_taylor_is_the_newton_step_of_3_20_about_3_7():
    b1, fe, M = terms()
    alpha, lam = 0.1, 3.0
    c = D.DualTaylor(alpha=alpha, lam=lam)
    out = c.control(ctx_of())
    u_c = -b1 * fe / (b1 ** 2 + alpha)  # (3.7)
    dV = 2 * b1 * (b1 * u_c + fe) + 2 * alpha * u_c - 2 * lam * u_c / (M + u_c ** 2) ** 2
    d2V = 2 * b1 ** 2 + 2 * alpha - 2 * lam / (M + u_c ** 2) ** 2 + 8 * lam * u_c ** 2 / (M + u_c ** 2) ** 3
    F = (d2V / 2 - b1 ** 2 - alpha) / lam  # F of (3.23) is lam-free: lam F enters V
    convex = d2V > 0
    np.testing.assert_allclose(out.u, np.where(convex, u_c - dV / d2V, u_c), rtol=1e-10)
    np.testing.assert_allclose(out.info["u_c"], u_c, rtol=1e-12)
    np.testing.assert_allclose(out.info["taylor_F"], F, rtol=1e-10)
    np.testing.assert_allclose(out.info["taylor_curvature"], d2V / 2, rtol=1e-10)
    assert np.isnan(out.info["u_l"]).all() and np.all(out.info["iterations"] == 0)
    kinds = [(e.k, e.run, e.kind) for e in out.events]
    assert kinds == [(9, r, "taylor-negative-F") for r in np.flatnonzero((F < 0) & convex)]
    ev = out.events[0]
    assert ev.message == f"dual-taylor: F = {F[ev.run]:.3g} < 0 in (3.23); (3.25) may be large (thesis 3.4a iii)"
    assert set(ev.data) == {"D", "E", "F", "curvature"} and ev.data["F"] == out.info["taylor_F"][ev.run]
    p = c.last_problem
    assert p.meta == {"model": "(3.24) quadratic Taylor model"} and p.law == "dual-taylor"
    # the model (3.24) is the second-order expansion of (3.20) about u_c
    V = v_proj(alpha, lam)
    for du in (-0.5, 0.25):
        np.testing.assert_allclose(p.V(u_c + du) - p.V(u_c), dV * du + d2V / 2 * du ** 2, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(p.V(u_c), V(u_c), rtol=1e-10)


def test_taylor_nonconvex_falls_back_to_u_c_or_the_box_end():
    b1, fe, M = terms()
    lam = 200.0
    c = D.DualTaylor(alpha=0.1, lam=lam)
    out = c.control(ctx_of())
    u_c = -b1 * fe / (b1 ** 2 + 0.1)
    q2 = out.info["taylor_curvature"]
    bad = q2 <= 0
    assert bad.any() and (~bad).any()
    np.testing.assert_allclose(out.u[bad], u_c[bad], rtol=1e-12)
    non = [e for e in out.events if e.kind == "taylor-nonconvex"]
    assert [e.run for e in non] == list(np.flatnonzero(bad))
    assert all(e.kind != "taylor-negative-F" or not bad[e.run] for e in out.events)
    e = non[0]
    assert e.message == (f"dual-taylor: curvature of (3.24) = {q2[e.run]:.3g} <= 0 (F = {e.data['F']:.3g}); "
                         "used u_c (3.7)")
    assert e.data["u"] == out.u[e.run] and e.data["curvature"] == q2[e.run]
    cb = D.DualTaylor(alpha=0.1, lam=lam, u_max=0.75)
    out = cb.control(ctx_of())
    p = cb.last_problem
    V = p.V
    ends = np.where(V(np.full(4, -0.75)) < V(np.full(4, 0.75)), -0.75, 0.75)
    np.testing.assert_array_equal(out.u[bad], ends[bad])
    e = [e for e in out.events if e.kind == "taylor-nonconvex"][0]
    Vm, Vp = V(np.full(4, -0.75))[e.run], V(np.full(4, 0.75))[e.run]
    assert e.message.endswith(f"|u| <= u_max = 0.75: used the constrained minimiser, the box end u = "
                              f"{out.u[e.run]:.6g} (V(-u_max) = {Vm:.6g}, V(+u_max) = {Vp:.6g})")


def test_goodwin_is_5_7_and_its_nonconvex_steps():
    b1, fe, _ = terms()
    alpha, lam = 0.1, 2.0
    c = D.Goodwin(alpha=alpha, lam=lam)
    out = c.control(ctx_of())
    P_bb = P_LS[:, 2, 2]
    Pbc_z = np.einsum("ri,ri->r", P_LS[:, 2, [0, 1, 3]], Z)
    curv = b1 ** 2 + alpha - lam * P_bb
    u_g = -(b1 * fe - lam * Pbc_z) / curv  # (5.7)
    u_w = -b1 * fe / (b1 ** 2 + alpha)  # (3.7)
    np.testing.assert_allclose(out.info["goodwin_curvature"], curv, rtol=1e-12)
    np.testing.assert_allclose(out.info["u_l"], u_g, rtol=1e-10)
    np.testing.assert_allclose(out.info["u_c"], u_w, rtol=1e-12)
    np.testing.assert_allclose(out.u, np.where(curv > 0, u_g, u_w), rtol=1e-10)
    assert (curv > 0).any() and (curv <= 0).any()
    ev = [e for e in out.events if e.kind == "goodwin-nonconvex"]
    assert [e.run for e in ev] == list(np.flatnonzero(curv <= 0)) and len(ev) == len(out.events)
    e = ev[0]
    assert e.message == (f"goodwin: b1^2 + alpha - lam P_bb = {curv[e.run]:.3g} <= 0, (5.7) is not a minimum; "
                         "used (3.7)")
    assert e.data == {"curvature": curv[e.run], "u": out.u[e.run], "at_box_end": False}
    p = c.last_problem
    assert p.meta == {"model": "(5.5)-(5.7) QP form"}
    # (5.5)-(5.6b): V = (b1 u + fe)^2 + alpha u^2 - lam (1 + h'P h)
    V = lambda u: (b1 * u + fe) ** 2 + alpha * u ** 2 - lam * (1.0 + hPh(u))  # noqa: E731
    np.testing.assert_allclose(p.V(np.full(4, 0.5)) - p.V(np.full(4, -1.0)),
                               V(np.full(4, 0.5)) - V(np.full(4, -1.0)), rtol=1e-10)
    cb = D.Goodwin(alpha=alpha, lam=lam, u_max=1.0)
    out = cb.control(ctx_of())
    ends = np.where(V(np.full(4, -1.0)) < V(np.full(4, 1.0)), -1.0, 1.0)
    np.testing.assert_array_equal(out.u[curv <= 0], ends[curv <= 0])
    np.testing.assert_allclose(out.u[curv > 0], np.clip(u_g, -1, 1)[curv > 0], rtol=1e-12)
    e = out.events[0]
    assert e.data["at_box_end"] is True and "the box end" in e.message


def test_padilla_is_5_10():
    b1, fe, _ = terms()
    P_bb = P_LS[:, 2, 2]
    Pbc_z = np.einsum("ri,ri->r", P_LS[:, 2, [0, 1, 3]], Z)
    c = D.Padilla()
    out = c.control(ctx_of())
    lam = 0.8
    np.testing.assert_allclose(out.u, -((1 - lam) * Pbc_z + b1 * fe) / ((1 - lam) * P_bb + b1 ** 2), rtol=1e-11)
    np.testing.assert_allclose(out.info["u_c"], -fe / b1, rtol=1e-12)
    np.testing.assert_array_equal(out.info["lam"], np.full(4, 0.8))
    np.testing.assert_array_equal(out.info["alpha"], np.zeros(4))
    assert out.events == [] and c.last_problem.meta == {"model": "(5.9) QP form"}
    out = D.Padilla(lam=1.0, u_max=0.3).control(ctx_of())
    np.testing.assert_allclose(out.u, np.clip(-fe / b1, -0.3, 0.3), rtol=1e-12)
    assert D.Padilla(lam=0.0).weights.lam == 0.0
    for kw, field in (({"alpha": 0.1}, "alpha"), ({"lam": 1.5}, "lam")):
        with pytest.raises(ConfigError) as err:
            D.Padilla(**kw)
        assert err.value.field == field
    D.Padilla(alpha=lambda ctx: 0.0, lam=lambda ctx: 0.5)  # callables are not checked here


def test_closed_form_nonfinite_event_and_status():
    ctx = ctx_of()
    ctx.theta_hat[0, 0] = np.inf
    c = D.Padilla()
    out = c.control(ctx)
    assert [(e.k, e.run, e.kind) for e in out.events] == [(9, 0, "non-finite")]
    assert out.events[0].message == "padilla: non-finite u; used the fallback"
    assert out.info["solver_status"][0] == Status.NON_FINITE and c.last_problem.status[0] == Status.NON_FINITE
    assert np.all(out.info["solver_status"][1:] == 0)
    ctx.active[0] = False
    assert c.control(ctx).events == []


def test_minmax_cost_dcost_and_law():
    b1, fe, M = terms()
    alpha, lam = 0.1, 1.0
    Vc = lambda u: (b1 * u + fe) ** 2  # noqa: E731
    V1 = lambda u: alpha * u ** 2 + lam / (M + u ** 2)  # noqa: E731
    u = np.array([0.3, -0.7, 1.2, 2.5])
    np.testing.assert_allclose(D.minmax_cost(u, b1, fe, alpha, lam, M), np.maximum(Vc(u), V1(u)), rtol=1e-12)
    dVc = 2 * b1 * (b1 * u + fe)
    dV1 = 2 * alpha * u - 2 * lam * u / (M + u ** 2) ** 2
    np.testing.assert_allclose(D.minmax_dcost(u, b1, fe, alpha, lam, M), np.where(Vc(u) >= V1(u), dVc, dV1),
                               rtol=1e-12)
    assert (Vc(u) >= V1(u)).any() and (Vc(u) < V1(u)).any()
    c = D.DualMinmax(alpha=alpha, lam=lam)
    out = c.control(ctx_of())
    np.testing.assert_allclose(out.u, argmin(lambda x: np.maximum(Vc(x), V1(x)), np.full(4, -10.0),
                                             np.full(4, 10.0)), atol=1e-7)
    p = c.last_problem
    assert (p.cost_ref, p.dcost_ref, p.d2cost_ref) == ("dualopt.controllers.dual:minmax_cost",
                                                        "dualopt.controllers.dual:minmax_dcost", None)
    np.testing.assert_allclose(p.V(u), np.maximum(Vc(u), V1(u)), rtol=1e-12)
    assert p.quintic.shape == (4, 6) and np.all(p.quintic[:, 0] == 0)
    # the quartic's real roots are the crossings V_c = V_1
    for r in range(4):
        x = np.roots(p.quintic[r, 1:])
        x = x[np.abs(x.imag) < 1e-9].real
        np.testing.assert_allclose(Vc(np.full(4, x[0]))[r], V1(np.full(4, x[0]))[r], rtol=1e-8)
    np.testing.assert_allclose(out.info["u_c"], p.bounds[0])
    np.testing.assert_allclose(out.info["u_l"], p.bounds[1])
    np.testing.assert_array_equal(p.u, out.u)
    assert np.all(out.info["solver_status"] == 0) and np.all(out.info["iterations"] == 0)
    assert set(np.unique(out.info["minmax_branch"])) <= {0.0, 1.0, 2.0}
    np.testing.assert_array_equal(out.info["alpha"], np.full(4, alpha))
    # at the crossing branch, V_c = V_1 at u
    cross = out.info["minmax_branch"] == 2
    assert cross.any()
    np.testing.assert_allclose(Vc(out.u)[cross], V1(out.u)[cross], rtol=1e-9)
    differs = [e for e in out.events if e.kind == "minmax-rule-differs"]
    assert differs and differs[0].message.startswith("dual-minmax: Fig. 3.7b rule (farther crossing) gives ")
    assert differs[0].message.endswith(f"the minmax optimum is the crossing {out.u[differs[0].run]:.6g}; "
                                       "used the latter")
    assert set(differs[0].data) == {"b1", "free_err", "alpha", "lam", "M"}
    assert differs[0].data["M"] == M[differs[0].run]
    out = D.DualMinmax(alpha=alpha, lam=lam, u_max=0.7).control(ctx_of())
    np.testing.assert_allclose(out.u, argmin(lambda x: np.maximum(Vc(x), V1(x)), np.full(4, -0.7),
                                             np.full(4, 0.7)), atol=1e-7)


def test_minmax_nonfinite_event():
    ctx = ctx_of()
    ctx.theta_hat[2, 1] = np.nan
    c = D.DualMinmax()
    out = c.control(ctx)
    assert [(e.k, e.run, e.kind) for e in out.events if e.kind == "non-finite"] == [(9, 2, "non-finite")]
    assert [e for e in out.events if e.run == 2][-1].message == "dual-minmax: no finite candidate; used (3.7)"
    assert out.info["solver_status"][2] == Status.NON_FINITE
    assert c.step_events(1, 0, {"differs": 0.0, "nonfinite": 0.0}) == []


def test_outputs_and_events_only_flagged_active_rows():
    class Law:
        OUTPUTS = ("u", "a", "b")
        EVENT_FLAGS = ("a", "b")

        @staticmethod
        def step_events(k, r, v):
            return [(k, r, v)]

    ctx = ctx_of()
    ctx.active[:] = [True, True, False, True]
    v, ev = D._outputs_and_events(Law, ctx, (np.arange(4.0), np.array([0, 1, 1, 0]), 2.0 * (np.arange(4) == 3)))
    assert ev == [(9, 1, {"u": 1.0, "a": 1.0, "b": 0.0}), (9, 3, {"u": 3.0, "a": 0.0, "b": 2.0})]
    assert v["b"].shape == (4,) and v["a"].dtype == float


def test_config_and_validation():
    c = D.DualProjection()
    assert c.config() == {"name": "dual-projection", **c.weights.config(), "method": "chandrupatla", "xtol": 1e-12,
                          "rtol": 4 * np.finfo(float).eps, "maxiter": 200, "u_max": None, "policy": "bracket",
                          "verify_global": False, "b1_min": 1e-6, "b1_sign": None}
    assert c.weights.alpha == 0.1 and c.weights.lam == 1.0 and c.weights.schedule == "constant"
    c = D.DualLS(alpha=0.0, lam=2.0, schedule="4.6", method="bisect", xtol=1e-6, rtol=0.0, maxiter=7, u_max=3.0,
                 policy="global", verify_global=True, b1_min=0.5, b1_sign=-1.0)
    cfg = c.config()
    assert {k: cfg[k] for k in ("method", "xtol", "rtol", "maxiter", "u_max", "policy", "verify_global", "b1_min",
                                "b1_sign")} == {"method": "bisect", "xtol": 1e-6, "rtol": 0.0, "maxiter": 7,
                                                "u_max": 3.0, "policy": "global", "verify_global": True,
                                                "b1_min": 0.5, "b1_sign": -1.0}
    o = c.options()
    assert (o.method, o.xtol, o.rtol, o.maxiter, o.u_max, o.policy, o.verify_global) == (
        "bisect", 1e-6, 0.0, 7, 3.0, "global", True)
    assert D.DualBase(maxiter=np.int64(5)).maxiter == 5
    assert D.DualBase(verify_global=np.bool_(True)).verify_global is True


@pytest.mark.parametrize("kw,field", [
    ({"method": "brent"}, "method"), ({"xtol": 0.0}, "xtol"), ({"rtol": -1.0}, "rtol"), ({"maxiter": 0}, "maxiter"),
    ({"maxiter": True}, "maxiter"), ({"maxiter": 2.0}, "maxiter"), ({"u_max": 0.0}, "u_max"),
    ({"policy": "best"}, "policy"), ({"verify_global": 1}, "verify_global"), ({"b1_min": 0.0}, "b1_min"),
    ({"b1_sign": 2.0}, "b1_sign"), ({"schedule": "x"}, "schedule")])
def test_refusals_name_the_field(kw, field):
    with pytest.raises(ConfigError) as err:
        D.DualProjection(**kw)
    assert err.value.field == field
    if field in ("method", "policy"):
        assert "unknown value" in str(err.value) and "known:" in str(err.value)
    if field == "maxiter":
        assert "positive integer" in str(err.value)


# ------------------------------------------------------------------ what the first mutation run left
@pytest.mark.parametrize("cls", [D.DualProjection, D.DualLS, D.Wittenmark])
def test_problem_rebuilt_from_params_is_the_solved_one(cls):
    # compiled.py and the cross-check rebuild a law's problem from its params alone
    c = cls(alpha=0.1, lam=2.0)
    c.control(ctx_of())
    p = c.last_problem
    q = c._problem(p.params if cls is not D.Wittenmark else dict(p.params, lam=np.full(4, 2.0)))
    np.testing.assert_array_equal(q.quintic, p.quintic)
    for a, b in zip(q.bounds, p.bounds):
        np.testing.assert_array_equal(a, b)
    assert (q.law, q.cost_ref, q.dcost_ref, q.d2cost_ref, q.bound_names, q.k) == (
        p.law, p.cost_ref, p.dcost_ref, p.d2cost_ref, p.bound_names, -1)
    assert q.quintic.shape == (4, 6) and q.bounds[0].dtype == float
    np.testing.assert_allclose(q.V(p.u), p.V(p.u), rtol=1e-14)
    np.testing.assert_allclose(q.dV(p.u), p.dV(p.u), rtol=1e-12, atol=1e-12)
    assert c._problem(p.params, law="other").law == "other"


def test_wittenmark_rebuilt_problem_drops_the_learning_term_where_N_is_not_positive():
    P = P_LS.copy()
    P[0] = 0.0  # N = 0
    P[1] = -0.1 * np.eye(4)  # N < 0
    P[2] = 0.01 * np.eye(4)  # 0 < N < 1
    c = D.Wittenmark(alpha=0.2, lam=2.0)
    c.control(ctx_of(P=P))
    p = c.last_problem
    q = c._problem(dict(p.params, lam=np.full(4, 2.0)))
    np.testing.assert_array_equal(q.quintic, p.quintic)
    np.testing.assert_array_equal(q.params["lam"], [0.0, 0.0, 2.0, 2.0])
    # the quintic at lam N = 0 is (3.7)'s: its real root is -b1 fe / (b1^2 + alpha) on runs 0 and 1
    b1, fe, _ = terms()
    for r in (0, 1):
        roots = np.roots(np.trim_zeros(q.quintic[r], "f"))
        assert np.min(np.abs(roots - (-b1[r] * fe[r] / (b1[r] ** 2 + 0.2)))) < 1e-9
    assert p.dcost_ref == "dualopt._generated.closed_forms:wittenmark_dcost"
    V = lambda u: (b1 * u + fe) ** 2 + 0.2 * u ** 2 + 2.0 * np.where(np.arange(4) < 2, 0.0, Pbb_next(u, P))  # noqa: E731
    h = 1e-6
    u = np.full(4, 0.3)
    np.testing.assert_allclose(p.dV(u), (V(u + h) - V(u - h)) / (2 * h), rtol=1e-5, atol=1e-6)


def test_methods_reach_the_law():
    base = D.DualProjection().control(ctx_of()).info["iterations"]
    bis = D.DualProjection(method="bisect", xtol=1e-12, rtol=0.0).control(ctx_of())
    # bisection halves the bracket each step (Fig. 3.6): about log2(width / xtol) steps
    width = np.abs(bis.info["u_l"] - bis.info["u_c"])
    np.testing.assert_allclose(bis.info["iterations"], np.ceil(np.log2(width / 1e-12)), atol=1)
    assert np.all(base < bis.info["iterations"] / 3)
    # Wittenmark has no d2cost: newton falls back to chandrupatla, bisect stays bisection
    w_b = D.Wittenmark(method="bisect", xtol=1e-12, rtol=0.0).control(ctx_of())
    w_c = D.Wittenmark().control(ctx_of())
    assert np.all(w_b.info["iterations"] > 3 * w_c.info["iterations"])
    c = D.Wittenmark(method="newton")
    c.control(ctx_of())
    assert c.last_decision.method == "chandrupatla"
    c = D.DualProjection(method="newton")
    c.control(ctx_of())
    assert c.last_decision.method == "newton" and c.last_decision.policy == "bracket"


def test_global_policy_takes_the_global_minimiser():
    c = D.DualProjection(policy="global")
    out = c.control(ctx_of())
    assert c.last_decision.policy == "global"
    np.testing.assert_array_equal(out.u, c.last_problem.global_minimiser().u)
    b = D.DualProjection()
    out = b.control(ctx_of())
    np.testing.assert_array_equal(out.u, b.last_decision.u_bracket)


def test_decision_events_of_active_runs_only():
    P = P_LS.copy()
    P[1] = -P[1]  # run 1: an invalid bracket
    out = D.Wittenmark(alpha=0.2, lam=1.0).control(ctx_of(P=P))
    assert [(e.k, e.run, e.kind) for e in out.events] == [(9, 1, "bracket-invalid")]
    ctx = ctx_of(P=P)
    ctx.active[1] = False
    assert D.Wittenmark(alpha=0.2, lam=1.0).control(ctx).events == []


def test_wittenmark_numerator_zero_and_small():
    P = P_LS.copy()
    P[0] = 0.0  # N = 0: not positive, the learning term dropped (with its event)
    P[2] = 0.01 * np.eye(4)  # N = 0.01 (1 + 0.01 z'z) - 0 in (0, 1): kept
    out = D.Wittenmark(alpha=0.2, lam=1.0).control(ctx_of(P=P))
    assert 0 < out.info["N"][2] < 1 and out.info["N"][0] == 0.0
    assert [(e.run, e.kind) for e in out.events if e.kind == "wittenmark-numerator"] == [(0, "wittenmark-numerator")]
    np.testing.assert_array_equal(out.info["lam"], np.full(4, 1.0))
    np.testing.assert_array_equal(out.info["alpha"], np.full(4, 0.2))
    b1, fe, _ = terms()
    V = lambda u: (b1 * u + fe) ** 2 + 0.2 * u ** 2 + 1.0 * Pbb_next(u, P)  # noqa: E731
    np.testing.assert_allclose(out.u[2], argmin(V, out.info["u_c"], out.info["u_l"])[2], atol=1e-7)
    assert out.info["N"].dtype == float


@pytest.mark.parametrize("cls", [D.DualGain, D.DualMinmax, D.DualTaylor, D.Wittenmark, D.Goodwin])
def test_schedule_6_21_and_combined_events(cls):
    b1, fe, M = terms()
    e = np.array([0.5, -1.0, 2.0, 0.25])
    out = cls(schedule="6.21", alpha=2.0, lam=0.5).control(ctx_of(e_prev=e))
    np.testing.assert_allclose(out.info["alpha"], 2.0 * np.abs(e) / ((-fe / b1) ** 2 + M) ** 2, rtol=1e-12)
    np.testing.assert_allclose(out.info["lam"], 0.5 * np.abs(e), rtol=1e-14)
    # a weight event and a law event in one step: both are reported
    ctx = ctx_of()
    ctx.theta_hat[3, 0] = np.nan
    ctx.theta_hat[3, 2] = 1e-9
    out = cls(alpha=lambda c: np.array([0.1, -1.0, 0.1, 0.1]), lam=1.0, b1_min=0.01).control(ctx)
    kinds = {(e.run, e.kind) for e in out.events}
    assert (1, "weight-invalid") in kinds and (3, "b1-near-zero") in kinds
    assert any(r == 3 and k not in ("b1-near-zero", "weight-invalid") for r, k in kinds)
    assert all(e.k == 9 for e in out.events)


def test_problems_of_the_other_laws_carry_k_u_max_and_meta():
    for cls, meta in ((D.DualGain, {"solver": "global minimiser over the real roots of the quintic (no printed bounds)"}),
                      (D.DualMinmax, {"quintic": "crossing quartic (3.29), V_c - V_1 times (M + u^2)",
                                      "solver": "min over crossings and stationary points of V_1"}),
                      (D.Goodwin, {"model": "(5.5)-(5.7) QP form"})):
        c = cls(u_max=0.7)
        assert c.get_last_problem() is None
        out = c.control(ctx_of())
        p = c.last_problem
        assert (p.law, p.k, p.u_max, p.meta) == (c.name, 9, 0.7, meta)
        np.testing.assert_array_equal(p.status, np.zeros(4, np.int8))
        assert p.status.dtype == np.int8
        np.testing.assert_array_equal(p.u, out.u)
        np.testing.assert_array_equal(out.info["lam"], np.full(4, c.weights.lam))
    out = D.Padilla(lam=lambda ctx: np.full(4, 1.5)).control(ctx_of())
    np.testing.assert_array_equal(out.info["lam"], np.ones(4))  # the law clips lam to [0, 1]


def test_nonfinite_events_carry_no_data():
    ctx = ctx_of()
    ctx.theta_hat[0, 0] = np.nan
    for cls in (D.DualGain, D.DualMinmax, D.Padilla, D.DualTaylor, D.Goodwin):
        ev = [e for e in cls().control(ctx).events if e.kind == "non-finite"]
        assert [(e.k, e.run, e.data) for e in ev] == [(9, 0, {})], cls


def test_minmax_subgradient_at_an_exact_crossing():
    # u = 0, free_err = 0.5, M = 2, lam = 0.5, alpha = 0: V_c = 0.25 = V_1 exactly; the V_c side is taken
    one = np.ones(1)
    d = D.minmax_dcost(0.0 * one, 1.5 * one, 0.5 * one, 0.0 * one, 0.5 * one, 2.0 * one)
    assert d.tolist() == [2 * 1.5 * 0.5]
    d = D.minmax_dcost(np.array([0.0, 0.0]), 1.5, 0.5, 0.0, 0.5, 2.0)
    assert d.shape == (2,)


def test_messages():
    with pytest.raises(ConfigError, match=r"^method: unknown value 'x'; known: chandrupatla, bisect, newton$"):
        D.DualProjection(method="x")
    with pytest.raises(ConfigError, match="^verify_global: must be true or false, got 'yes'$"):
        D.DualProjection(verify_global="yes")
    with pytest.raises(ConfigError, match=r"^alpha: padilla \(5.10\) has no input weight; leave alpha at 0$"):
        D.Padilla(alpha=0.5)
    with pytest.raises(ConfigError, match=r"^lam: padilla needs 0 <= lam <= 1 \(section 5.4\), got 2.0$"):
        D.Padilla(lam=2.0)
    assert D.DualProjection(maxiter=1).maxiter == 1
    theta = THETA.copy()
    theta[1, 2] = 0.0
    for cls in (D.DualProjection, D.DualGain, D.DualMinmax, D.Padilla):
        ev = cls().control(ctx_of(theta)).events
        assert ev and ev[0].message.startswith(f"{cls.name}: |b1_hat| = 0 too small")


# A step whose bracketed root is not the lowest stationary point of V.  With a covariance P (positive
# definite) no such step was found (2 x 1500 random draws last session, 800 diagonal ones this session): the
# bracket (5.14)-(5.18) held the global minimiser every time.  This P is diagonal and indefinite (not a
# covariance): 1 + h'P h = -0.325 + 0.7 u^2 changes sign at |u| = 0.68, so V of (5.11) has poles, and its
# stationary point between them is lower than the bracketed one.  It serves to see verify_global handed on.
NG_THETA = np.array([[-1.0, 0.2, -1.4, 1.0]])
NG_Z = np.array([[0.3, -1.3, 0.3]])
NG_P = np.diag([0.1, -0.8, 0.7, 0.2])[None]


def _ng_ctx():
    return StepContext.from_arrays(NG_THETA.copy(), NG_Z.copy(), np.array([-0.7]), 2, 2, k=9, P=NG_P.copy())


def test_verify_global_reports_a_bracketed_root_that_is_not_the_global_minimiser():
    b1, fe, _ = terms(NG_THETA, NG_Z, np.array([-0.7]))
    V = lambda u: (b1 * u + fe) ** 2 + 0.1 * u ** 2 + 1.0 / (1.0 + hPh(u, NG_P, NG_Z))  # noqa: E731  (5.11)
    dV = lambda u: (V(u + 1e-6) - V(u - 1e-6)) / 2e-6  # noqa: E731
    c = D.DualLS(alpha=0.1, lam=1.0, verify_global=True)
    out = c.control(_ng_ctx())
    assert [(e.k, e.run, e.kind) for e in out.events] == [(9, 0, "bracket-not-global")]
    g = c.last_problem.global_minimiser()
    lo, hi = sorted([out.info["u_c"][0], out.info["u_l"][0]])
    assert lo <= out.u[0] <= hi and not lo <= g.u[0] <= hi  # the bracketed root kept, the other outside
    assert abs(out.u[0] - 1.1942) < 1e-4 and abs(g.u[0] + 0.122731) < 1e-5 and abs(g.u[0]) < np.sqrt(0.325 / 0.7)
    np.testing.assert_allclose([dV(out.u)[0], dV(g.u)[0]], [0.0, 0.0], atol=1e-5)  # both stationary points of V
    assert V(g.u)[0] < V(out.u)[0] - 5.0
    assert out.events[0].message.startswith("dual-ls: bracketed root u = 1.1942 (V = 3.14")
    assert out.events[0].message.endswith("is not the global minimiser u = -0.122731 (V = -2.80426); kept the "
                                          "bracketed one")
    plain = D.DualLS(alpha=0.1, lam=1.0).control(_ng_ctx())
    assert plain.events == [] and plain.u.tolist() == out.u.tolist()
    glob = D.DualLS(alpha=0.1, lam=1.0, verify_global=True, policy="global").control(_ng_ctx())
    np.testing.assert_allclose(glob.u, g.u, rtol=1e-12)
    assert [e.kind for e in glob.events] == ["bracket-not-global"]
    assert glob.events[0].message.endswith("kept the global one")


def test_the_laws_do_not_warn_on_infinite_inputs():
    # the suite turns a RuntimeWarning from dualopt into an error: each law's step runs under errstate, and an
    # infinite estimate (unlike a NaN, which numpy passes on silently) makes the elementwise steps warn
    ctx = ctx_of()
    ctx.theta_hat[0, 0] = np.inf
    for cls in (D.DualGain, D.DualTaylor, D.Goodwin):
        out = cls(alpha=0.1, lam=0.5).control(ctx)
        assert [e.run for e in out.events if e.kind == "non-finite"] == [0], cls
        assert np.isfinite(out.u).all() and out.info["solver_status"][0] == Status.NON_FINITE
    inf = np.full(2, np.inf)
    N = D.Wittenmark.numerator(inf, inf, inf)  # inf (1 + inf) - inf^2: nan, without a warning
    assert N.shape == (2,) and np.isnan(N).all()
