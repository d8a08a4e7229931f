"""Value tests of dualopt/simulate.py (issue 16: mutants of the closed loop), with hand-made parts.

The loop runs a stand-in controller (scripted inputs, info series, events, stop and hold requests; it keeps a
copy of every StepContext it is given), a stand-in estimator (the base class's (3.33) with the gain
K = h / (2 (1 + h'h))) and a small DARMA plant (n = m = 2), and every recorded series and context is compared
with the same loop written out here in plain Python, one run and one step at a time.  No law, no solver.
"""

from __future__ import annotations

import importlib
import os

import numpy as np
import pytest

from dualopt.controllers.base import ControlOutput, Controller
from dualopt.errors import ConfigError
from dualopt.estimators import Estimator
from dualopt.plants import DARMAPlant
from dualopt.result import Event

S = importlib.import_module("dualopt.simulate")  # the module (the package exports its function simulate)

A, B = [0.6, -0.1], [1.0, 0.4]  # y(k) = 0.6 y(k-1) - 0.1 y(k-2) + u(k-1) + 0.4 u(k-2)
STEPS, R = 6, 3
U = np.array([[0.5, -0.2, 0.1], [1.0, 0.3, -0.4], [-0.7, 0.2, 0.6], [0.25, -1.0, 0.0],
              [0.3, 0.3, 0.3], [-0.1, 0.8, -0.5]])  # u(k-1) of run r at step k = j + 1: U[j, r]
THETA0 = np.array([0.2, 0.0, 0.5, 0.1])


def ref(k):
    """y*(k): distinct values at every k (also k <= 0), so a shifted index shows."""
    return 0.5 + 0.1 * np.asarray(k, float) + 0.01 * np.asarray(k, float) ** 2


class Gain(Estimator):
    """The base class's update (3.33) with K = h / (2 (1 + h'h))."""

    name = "stand-in"

    def gain(self, state, h):
        return h / (2.0 * (1.0 + (h * h).sum(axis=1)))[:, None], None


class Scripted(Controller):
    """u(k-1) = u[k - 1]; keeps a copy of every context; info, events, stop and hold as asked."""

    name = "scripted"

    def __init__(self, u, stop=None, hold=None, events=None, info=None):
        self.u, self.stop, self.hold = np.asarray(u, float), stop or {}, hold or {}
        self.events, self.info = events or {}, info
        self.seen: list[dict] = []

    def reset(self, R, n, m):
        super().reset(R, n, m)
        self.seen = []

    def control(self, ctx):
        self.seen.append({name: np.array(getattr(ctx, name)) for name in
                          ("theta_hat", "z", "y_ref", "y_hist", "u_hist", "y_ref_hist", "e_prev", "active")}
                         | {"k": ctx.k, "n": ctx.n, "m": ctx.m, "estimator": ctx.estimator, "free": ctx.free,
                            "P": ctx.P})
        k = ctx.k
        info = {"k_seen": np.full(ctx.R, float(k))} if self.info is None else self.info(k, ctx.R)
        return ControlOutput(u=self.u[k - 1].copy(), info=info, events=list(self.events.get(k, [])),
                             stop=self.stop.get(k), hold_estimate=self.hold.get(k))


def plant():
    return DARMAPlant(A, B)


def plain_loop(u, theta0=THETA0, y0=(0.0, 0.0), u0=(0.0,), steps=STEPS):
    """One run written out: y(k) = a1 y(k-1) + a2 y(k-2) + b1 u(k-1) + b2 u(k-2) (3.2), the estimate by (3.33)
    with K = h / (2 (1 + h'h)), e(k) = y(k) - h'theta_hat(k-1) (3.17), eta(k) = y(k) - h'theta_hat(k) (3.18)."""
    y_past, u_past = list(y0), list(u0)  # y(k-1), y(k-2); u(k-2)
    th = np.array(theta0, float)
    out = {"y": [], "e": [], "eta": [], "theta_hat": [], "z": [], "h": []}
    for j in range(steps):
        z = [y_past[0], y_past[1], u_past[0]]
        h = np.array([z[0], z[1], u[j], z[2]])
        y = A[0] * z[0] + A[1] * z[1] + B[0] * u[j] + B[1] * z[2]
        e = y - h @ th
        th = th + h / (2.0 * (1.0 + h @ h)) * e
        for key, val in (("y", y), ("e", e), ("eta", y - h @ th), ("theta_hat", th.copy()), ("z", z), ("h", h)):
            out[key].append(val)
        y_past, u_past = [y, y_past[0]], [u[j]]
    return {key: np.array(v) for key, v in out.items()}


def run(ctrl=None, est=None, **kw):
    kw.setdefault("steps", STEPS)
    kw.setdefault("runs", R)
    ctrl = ctrl if ctrl is not None else Scripted(U)
    return S.simulate(kw.pop("plant", None) or plant(), est or Gain(), ctrl, kw.pop("reference", ref),
                      theta0=kw.pop("theta0", THETA0), engine="numpy", **kw), ctrl


def test_the_loop_is_the_plain_loop():
    res, ctrl = run()
    k = np.arange(1, STEPS + 1)
    for r in range(R):
        want = plain_loop(U[:, r])
        np.testing.assert_allclose(res.series["y"][r], want["y"], rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(res.series["e"][r], want["e"], rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(res.series["eta"][r], want["eta"], rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(res.series["theta_hat"][r], want["theta_hat"], rtol=1e-13, atol=1e-15)
        np.testing.assert_array_equal(res.series["u"][r], U[:, r])
        for j, seen in enumerate(ctrl.seen):
            np.testing.assert_allclose(seen["z"][r], want["z"][j], rtol=1e-13, atol=1e-15)  # z(k-1)
            th_prev = THETA0 if j == 0 else want["theta_hat"][j - 1]
            np.testing.assert_allclose(seen["theta_hat"][r], th_prev, rtol=1e-13, atol=1e-15)  # theta_hat(k-1)
            np.testing.assert_allclose(seen["e_prev"][r], 0.0 if j == 0 else want["e"][j - 1], atol=1e-15)
    np.testing.assert_allclose(res.series["y_ref"], np.broadcast_to(ref(k), (R, STEPS)), rtol=1e-14)
    np.testing.assert_array_equal(res.series["k"], np.broadcast_to(k.astype(float), (R, STEPS)))
    np.testing.assert_array_equal(res.series["theta_true"], np.broadcast_to(np.array(A + B), (R, STEPS, 4)))
    np.testing.assert_array_equal(res.series["k_seen"], np.broadcast_to(k.astype(float), (R, STEPS)))
    assert res.stop_index.tolist() == [STEPS] * R and res.events == [] and res.meta == {"engine": "numpy"}
    H = 4  # max(n, m) + 2
    for j, seen in enumerate(ctrl.seen):
        kk = j + 1
        assert (seen["k"], seen["n"], seen["m"], seen["estimator"], seen["P"], seen["free"]) == (
            kk, 2, 2, "stand-in", None, None)
        np.testing.assert_allclose(seen["y_ref"], np.full(R, ref(kk)), rtol=1e-14)
        np.testing.assert_allclose(seen["y_ref_hist"], np.broadcast_to(ref(kk - 1 - np.arange(H)), (R, H)), rtol=1e-14)
        assert seen["y_hist"].shape == (R, H) and seen["u_hist"].shape == (R, H)
        y_past = np.concatenate([res.series["y"][:, :j][:, ::-1], np.zeros((R, H))], axis=1)[:, :H]
        u_past = np.concatenate([U[:j][::-1].T, np.zeros((R, H))], axis=1)[:, :H]
        np.testing.assert_array_equal(seen["y_hist"], y_past)  # y(k-1), y(k-2), ...
        np.testing.assert_array_equal(seen["u_hist"], u_past)  # u(k-2), u(k-3), ...
        assert seen["active"].tolist() == [True] * R
    assert res.config["controller"] == {"name": "scripted"} and res.config["estimator"] == {"name": "stand-in"}
    assert (res.config["steps"], res.config["runs"], res.config["reference"]) == (STEPS, R, "ref")
    assert res.config["plant"] == plant().config()


def test_initial_histories_shared_and_per_run():
    res, ctrl = run(y_init=[1.0, -0.5], u_init=[0.25])
    for r in range(R):
        want = plain_loop(U[:, r], y0=(1.0, -0.5), u0=(0.25,))
        np.testing.assert_allclose(res.series["y"][r], want["y"], rtol=1e-13)
    np.testing.assert_array_equal(ctrl.seen[0]["y_hist"], np.broadcast_to([1.0, -0.5, 0.0, 0.0], (R, 4)))
    np.testing.assert_array_equal(ctrl.seen[0]["u_hist"], np.broadcast_to([0.25, 0.0, 0.0, 0.0], (R, 4)))
    y0 = np.array([[1.0, 0.0], [0.0, 2.0], [-1.0, 0.5]])
    res, _ = run(y_init=y0, u_init=[[0.1], [0.2], [0.3]])
    for r in range(R):
        want = plain_loop(U[:, r], y0=y0[r], u0=(0.1 * (r + 1),))
        np.testing.assert_allclose(res.series["y"][r], want["y"], rtol=1e-13)
    for bad in ([1, 2, 3, 4, 5], [[1.0], [2.0]], np.zeros((R, 2, 2))):
        with pytest.raises(ConfigError) as err:
            run(y_init=bad)
        assert str(err.value) == "y_init: must be a list of at most 4 past values (or one row per run)"
    with pytest.raises(ConfigError, match="^u_init: "):
        run(u_init=[1, 2, 3, 4, 5])
    assert S._initial_history(None, 2, 3, "x").tolist() == [[0.0] * 3] * 2


def test_u_first_imposes_the_first_inputs():
    res, ctrl = run(u_first=[9.0, -9.0])
    u = U.copy()
    u[:2] = [[9.0] * R, [-9.0] * R]
    np.testing.assert_array_equal(res.series["u"], u.T)
    np.testing.assert_allclose(res.series["y"][1], plain_loop(u[:, 1])["y"], rtol=1e-13)
    res, _ = run(u_first=[[1.0], [2.0], [3.0]])
    assert res.series["u"][:, 0].tolist() == [1.0, 2.0, 3.0]
    np.testing.assert_array_equal(res.series["u"][:, 1:], U[1:].T)


def test_a_diverging_or_nonfinite_input_stops_its_run_before_the_plant():
    u = U.copy()
    u[2, 0] = 50.0  # run 0: |u(2)| > 10 at k = 3
    u[3, 2] = np.nan  # run 2: u(3) NaN at k = 4
    res, ctrl = run(Scripted(u), diverge_limit=10.0)
    assert res.stop_index.tolist() == [2, STEPS, 3]
    assert [(e.k, e.run, e.kind) for e in res.events] == [(3, 0, "diverged"), (4, 2, "non-finite")]
    assert res.events[0].message == "u(2) = 50.0: run stopped"
    assert res.events[1].message == "u(3) = nan: run stopped"
    want0 = plain_loop(u[:, 0])
    np.testing.assert_allclose(res.events[0].data["theta_hat"], want0["theta_hat"][1], rtol=1e-13)
    np.testing.assert_allclose(res.events[0].data["z"], want0["z"][2], rtol=1e-13)
    assert set(res.events[0].data) == {"theta_hat", "z"}
    want1 = plain_loop(u[:, 1])
    for name in ("y", "e", "eta"):  # run 1 unaffected (its e, eta taken from the masked path once others stopped)
        np.testing.assert_allclose(res.series[name][1], want1[name], rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(res.series["y"][0, :2], want0["y"][:2], rtol=1e-13)
    # stopped runs carry zeros from their stop on; the estimate is held
    assert res.series["y"][0, 2:].tolist() == [0.0] * 4 and res.series["u"][0, 2:].tolist() == [0.0] * 4
    assert res.series["e"][0, 2:].tolist() == [0.0] * 4 and res.series["eta"][0, 2:].tolist() == [0.0] * 4
    np.testing.assert_array_equal(res.series["theta_hat"][0, 2:], np.broadcast_to(want0["theta_hat"][1], (4, 4)))
    assert [s["active"].tolist() for s in ctrl.seen][2:] == [[True, True, True], [False, True, True],
                                                             [False, True, False], [False, True, False]]
    np.testing.assert_array_equal(ctrl.seen[3]["y_hist"][0, :2], [0.0, want0["y"][1]])
    assert len(res.run(0).series["y"]) == 2 and res.run(0).stopped and not res.run(1).stopped


def test_a_diverging_output_stops_its_run():
    u = U.copy()
    u[1, 0] = 9.9  # run 0: u(1) = 9.9 within 10, y(2) = 0.3 + 9.9 + 0.2 = 10.4 beyond
    res, _ = run(Scripted(u), diverge_limit=10.0)
    y2 = plain_loop(u[:, 0])["y"][1]
    assert y2 == pytest.approx(10.4, rel=1e-14) and res.stop_index.tolist() == [1, STEPS, STEPS]
    assert [(e.k, e.run, e.kind) for e in res.events] == [(2, 0, "diverged")]
    assert res.events[0].message == "|y(2)| = 10.4 > 10: run stopped"
    assert res.events[0].data == {"y": float(y2)}
    assert res.series["y"][0, 1:].tolist() == [0.0] * 5 and res.series["u"][0, 1] == 9.9
    np.testing.assert_array_equal(res.series["theta_hat"][0, 1], res.series["theta_hat"][0, 0])  # held
    np.testing.assert_allclose(res.series["y"][1], plain_loop(u[:, 1])["y"], rtol=1e-13)
    # an infinite output: non-finite, its value as text in the event
    big = DARMAPlant(A, B, disturbance=lambda k: np.inf if k == 3 else 0.0)
    res, _ = run(plant=big)
    assert [(e.k, e.run, e.kind) for e in res.events] == [(3, r, "non-finite") for r in range(R)]
    assert res.events[0].data == {"y": "inf"} and res.events[0].message == "|y(3)| = inf > 1e+08: run stopped"
    assert res.stop_index.tolist() == [2] * R and res.series["y"].shape == (R, STEPS)
    assert np.isnan(res.series["k_seen"][:, 3:]).all() and res.series["k_seen"][:, 2].tolist() == [3.0] * R


def test_input_and_output_trouble_in_one_step():
    u = U.copy()
    u[1, 0] = 9.9  # run 0: y(2) = 10.4 too large at k = 2
    u[1, 2] = 1e3  # run 2: u(1) too large at k = 2
    res, _ = run(Scripted(u), diverge_limit=10.0)
    assert [(e.k, e.run, e.kind) for e in res.events] == [(2, 2, "diverged"), (2, 0, "diverged")]
    assert res.events[0].message.startswith("u(1) = ") and res.events[1].message.startswith("|y(2)| = 10.4")
    assert res.stop_index.tolist() == [1, STEPS, 1]
    assert res.series["y"][2, 1] == 0.0 and res.series["u"][2, 1] == 0.0
    # later, run 1 alone stops on its input
    u[3, 1] = 20.0
    res, _ = run(Scripted(u), diverge_limit=10.0)
    assert [(e.k, e.run) for e in res.events] == [(2, 2), (2, 0), (4, 1)]
    assert res.stop_index.tolist() == [1, 3, 1]
    # on its input (the only active run, its u beyond the limit), not on the output that u would make
    assert res.events[2].message == "u(3) = 20.0: run stopped"
    # and on its output, after the others stopped
    u[3, 1] = 9.0
    u[2, 1] = 3.0
    y = plain_loop(u[:, 1])["y"]
    assert abs(y[2]) <= 10.0 < abs(y[3])
    res, _ = run(Scripted(u), diverge_limit=10.0)
    assert [(e.k, e.run, e.kind) for e in res.events] == [(2, 2, "diverged"), (2, 0, "diverged"), (4, 1, "diverged")]
    assert res.events[2].message.startswith("|y(4)| = ") and res.stop_index.tolist() == [1, 3, 1]


def test_the_law_may_end_runs_and_hold_estimates():
    stop = {3: np.array([False, True, False])}
    hold = {2: np.array([True, False, False]), 4: np.array([False, False, True])}
    res, ctrl = run(Scripted(U, stop=stop, hold=hold))
    assert res.stop_index.tolist() == [STEPS, 2, STEPS] and res.events == []
    th = res.series["theta_hat"]
    np.testing.assert_array_equal(th[0, 1], th[0, 0])  # held at k = 2
    assert not np.array_equal(th[1, 1], th[1, 0]) and not np.array_equal(th[0, 2], th[0, 1])
    np.testing.assert_array_equal(th[2, 3], th[2, 2])  # held at k = 4
    assert res.series["u"][1, 2:].tolist() == [0.0] * 4  # the stopped run gets no input from k = 3 on
    np.testing.assert_allclose(res.series["y"][1, :2], plain_loop(U[:, 1])["y"][:2], rtol=1e-13)
    assert ctrl.seen[3]["active"].tolist() == [True, False, True]
    # a stop request for an already stopped run changes nothing
    stop = {2: np.array([True, False, False]), 3: np.array([True, False, False])}
    res, _ = run(Scripted(U, stop=stop))
    assert res.stop_index.tolist() == [1, STEPS, STEPS]
    res, ctrl = run(Scripted(U, stop={2: np.ones(R, bool)}))
    assert res.stop_index.tolist() == [1] * R and len(ctrl.seen) == 2  # every run ended: the loop stops
    assert res.series["k_seen"][0, :2].tolist() == [1.0, 2.0] and np.isnan(res.series["k_seen"][:, 2:]).all()


class NonFinite(Gain):
    """The estimate of run 1 (or of the runs ``rows``) becomes infinite at k = 3."""

    def __init__(self, rows=(1,)):
        self.rows = list(rows)

    def update(self, state, h, y, active=None, k=None):
        upd = super().update(state, h, y, active=active, k=k)
        if k == 3:
            upd.state.theta_hat[self.rows, 0] = np.inf
        if k == 2:
            upd.events = [Event(2, 0, "estimator-note", "a note", {})]
        return upd


def test_a_nonfinite_estimate_stops_its_run_and_estimator_events_are_kept():
    res, _ = run(est=NonFinite())
    assert [(e.k, e.run, e.kind) for e in res.events] == [(2, 0, "estimator-note"), (3, 1, "non-finite")]
    ev = res.events[1]
    assert ev.message == "theta_hat became non-finite: run stopped"
    want = plain_loop(U[:, 1])
    np.testing.assert_allclose(ev.data["h"], want["h"][2], rtol=1e-13)
    assert ev.data["y"] == pytest.approx(want["y"][2], rel=1e-13) and set(ev.data) == {"h", "y"}
    assert res.stop_index.tolist() == [STEPS, 2, STEPS]
    np.testing.assert_allclose(res.series["theta_hat"][1, 2], want["theta_hat"][1], rtol=1e-13)  # the last finite
    assert np.isfinite(res.series["theta_hat"]).all()
    np.testing.assert_allclose(res.series["y"][0], plain_loop(U[:, 0])["y"], rtol=1e-13)
    np.testing.assert_allclose(res.series["theta_hat"][0], plain_loop(U[:, 0])["theta_hat"], rtol=1e-13)  # updated
    # the stopped run gets no input and records no output from the next step on, and no error from its stop on
    assert res.series["u"][1, 3:].tolist() == [0.0] * 3 and res.series["y"][1, 3:].tolist() == [0.0] * 3
    assert res.series["e"][1, 2:].tolist() == [0.0] * 4
    # every run's estimate non-finite at once: each run stops with its event
    res, _ = run(est=NonFinite(rows=range(R)))
    assert [(e.k, e.run, e.kind) for e in res.events] == [(2, 0, "estimator-note")] + [(3, r, "non-finite")
                                                                                      for r in range(R)]
    assert res.stop_index.tolist() == [2] * R and np.isfinite(res.series["theta_hat"]).all()


def test_events_of_stopped_runs_and_of_no_run_are_dropped():
    events = {2: [Event(2, 1, "law-note", "x", {})], 4: [Event(4, 1, "late", "x", {}), Event(4, 0, "kept", "x", {}),
                                                         Event(4, 7, "no-such-run", "x", {}),
                                                         Event(4, R, "run-R", "x", {})]}
    res, _ = run(Scripted(U, events=events, stop={3: np.array([False, True, False])}))
    assert [(e.k, e.run, e.kind) for e in res.events] == [(2, 1, "law-note"), (4, 0, "kept")]


class Shaping(Gain):
    """Applies u + 1 instead of the law's u, with an event at k = 2 (the hook of ch. 7)."""

    def shape_input(self, ctx, u):
        return u + 1.0, ([Event(ctx.k, 2, "shaped", "x", {})] if ctx.k == 2 else [])


def test_the_estimator_may_shape_the_input():
    res, _ = run(est=Shaping())
    np.testing.assert_array_equal(res.series["u"], U.T + 1.0)
    np.testing.assert_allclose(res.series["y"][0], plain_loop(U[:, 0] + 1.0)["y"], rtol=1e-13)
    assert [(e.k, e.run, e.kind) for e in res.events] == [(2, 2, "shaped")]


class Scalar(Gain):
    def shape_input(self, ctx, u):
        return 0.5, []


def test_a_scalar_input_is_given_to_every_run():
    res, _ = run(est=Scalar())
    assert res.series["u"].tolist() == [[0.5] * STEPS] * R


def test_a_run_ended_before_has_no_law_info():
    """The law's info of a run from the step after its end is nan (the law saw its zeroed state), and the step it
    ended at keeps the info of the law's last decision (the compiled loop records the same)."""
    res, _ = run(Scripted(U, stop={3: np.array([False, True, False])}))  # run 1 ends at k = 3
    assert res.stop_index.tolist() == [STEPS, 2, STEPS]
    assert res.series["k_seen"][1, :3].tolist() == [1.0, 2.0, 3.0] and np.isnan(res.series["k_seen"][1, 3:]).all()
    assert res.series["k_seen"][0].tolist() == res.series["k_seen"][2].tolist() == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    res, _ = run(Scripted(np.where(np.arange(STEPS)[:, None] == 1, [0.0, np.inf, 0.0], U)))  # run 1: u = inf at k = 2
    assert res.stop_index.tolist() == [STEPS, 1, STEPS]
    assert res.series["k_seen"][1, :2].tolist() == [1.0, 2.0] and np.isnan(res.series["k_seen"][1, 2:]).all()


def test_info_series_appear_and_vanish():
    def info(k, R):
        out = {"always": np.full(R, float(k))}
        if k >= 3:
            out["late"] = np.full(R, 10.0 * k)
        if k <= 2:
            out["early"] = np.full(R, -1.0 * k)
        return out

    res, _ = run(Scripted(U, info=info))
    assert res.series["always"][0].tolist() == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    assert np.isnan(res.series["late"][:, :2]).all() and res.series["late"][0, 2:].tolist() == [30.0, 40.0, 50.0, 60.0]
    assert res.series["early"][0, :2].tolist() == [-1.0, -2.0] and np.isnan(res.series["early"][:, 2:]).all()
    res, _ = run(Scripted(U, info=info), record=["y", "late"])
    assert set(res.series) == {"y", "late"}
    np.testing.assert_allclose(res.series["y"][2], plain_loop(U[:, 2])["y"], rtol=1e-13)
    res, _ = run(Scripted(U, info=info), record=["theta_hat", "u", "e", "eta", "y_ref", "k", "theta_true"])
    assert set(res.series) == {"theta_hat", "u", "e", "eta", "y_ref", "k", "theta_true"}
    np.testing.assert_allclose(res.series["e"][2], plain_loop(U[:, 2])["e"], rtol=1e-13)
    # a recorded series the law stops giving while it gives as many unrecorded ones: nan from then on (its
    # entries were left unwritten, np.empty's garbage, when the loop compared the two counts)
    res, _ = run(Scripted(U, info=lambda k, R: {("early" if k <= 2 else "late"): np.full(R, float(k))}),
                 record=["y", "early"])
    assert res.series["early"][0, :2].tolist() == [1.0, 2.0] and np.isnan(res.series["early"][:, 2:]).all()


def test_refusals():
    with pytest.raises(ConfigError) as err:
        run(theta0=[0.1, 0.2, 0.3])
    assert str(err.value) == "theta0: needs n + m = 4 entries (or shape (runs, 4)), got shape (3, 3)"
    with pytest.raises(ConfigError) as err:
        run(reference=lambda k: np.where(np.asarray(k) == 2, np.nan, 0.0))
    assert str(err.value) == "reference: must give one finite value per time index"
    with pytest.raises(ConfigError, match="^diverge_limit"):
        run(diverge_limit=0.0)
    with pytest.raises(ConfigError, match="^steps"):
        run(steps=0)
    theta0 = np.tile(THETA0, (R, 1))
    theta0[1, 2] = 2.0
    res, ctrl = run(theta0=theta0)
    np.testing.assert_array_equal(ctrl.seen[0]["theta_hat"], theta0)


class UsesM(Scripted):
    uses_M = True
    name = "m-law"


def test_a_known_b1_is_refused_for_a_projection_learning_term():
    est = Gain().hold_known(np.array([False, False, True, False]))
    with pytest.raises(ConfigError) as err:
        run(UsesM(U), est=est)
    assert str(err.value) == (
        "known: b1 is known: the learning term of 'm-law', lam / (1 + h'h) of the masked projection estimator "
        "(3.22), does not depend on u, so the law is the weighted one-step-ahead law (3.7): use controller 'str'")
    res, ctrl = run(Scripted(U), est=Gain().hold_known(np.array([False, False, True, False])))
    assert ctrl.seen[0]["free"].tolist() == [1.0, 1.0, 0.0, 1.0]
    res, ctrl = run(UsesM(U), est=Gain().hold_known(np.array([True, False, False, False])))
    assert ctrl.seen[0]["free"].tolist() == [0.0, 1.0, 1.0, 1.0]


# ------------------------------------------------------------------ randomness
def test_per_run_streams_are_the_single_runs_streams():
    g = S.make_rng(seed=[3, 5], runs=2, block=4)
    assert isinstance(g, S.PerRunNormal) and g.R == 2 and g.rngs is None
    draws = np.array([g.standard_normal(2) for _ in range(6)])  # two blocks of 4
    for r, s in enumerate([3, 5]):
        np.testing.assert_array_equal(draws[:, r], np.random.default_rng(s).standard_normal(6))
    assert g.block == 4
    h = S.PerRunNormal(rngs=[np.random.default_rng(3), np.random.default_rng(5)], block=3)
    np.testing.assert_array_equal(np.array([h.standard_normal((2,)) for _ in range(6)]), draws)
    n = S.PerRunNormal(seeds=[3, 5])
    np.testing.assert_array_equal(n.normal(1.0, 2.0, 2), 1.0 + 2.0 * draws[0])
    np.testing.assert_array_equal(S.PerRunNormal(seeds=[3, 5]).normal(size=2), draws[0])
    with pytest.raises(ValueError, match=r"^per-run rngs draw one value per run \(size=2\), got size=3$"):
        n.standard_normal(3)
    with pytest.raises(ValueError, match="^give rngs or seeds$"):
        S.PerRunNormal()
    with pytest.raises(ValueError, match="^give rngs or seeds$"):
        S.PerRunNormal(rngs=[], seeds=[])
    with pytest.raises(ConfigError) as err:
        S.PerRunNormal(rngs=[np.random.default_rng(0), 3])
    assert str(err.value) == "rng: per-run rngs must be numpy Generators, got int"


def test_make_rng():
    g = S.make_rng(seed=7)
    assert isinstance(g, np.random.Generator) and g.random() == np.random.default_rng(7).random()
    assert isinstance(S.make_rng(), np.random.Generator)
    assert isinstance(S.make_rng(seed=np.int64(3), runs=4), np.random.Generator)
    mine = np.random.default_rng(1)
    assert S.make_rng(mine, seed=5, runs=3) is mine
    per = S.make_rng([np.random.default_rng(1), np.random.default_rng(2)], runs=2, block=5)
    assert isinstance(per, S.PerRunNormal) and per.block == 5 and per.R == 2
    assert S.make_rng(seed=[1, 2], runs=2).block == 1024
    for kw, text in (({"seed": [1, 2]}, "seed: a list of seeds needs one per run (3), got 2"),
                     ({"seed": [1, -2, 3]}, "seed: seeds must be non-negative integers, got -2"),
                     ({"seed": [1, True, 3]}, "seed: seeds must be non-negative integers, got True"),
                     ({"seed": [1, 2.5, 3]}, "seed: seeds must be non-negative integers, got 2.5"),
                     ({"seed": "x"}, "seed: must be an integer or a list of integers, got 'x'"),
                     ({"seed": -1}, "seed: must be an integer or a list of integers, got -1"),
                     ({"rng": [np.random.default_rng(0)]}, "rng: a list of generators needs one per run (3), got 1")):
        with pytest.raises(ConfigError) as err:
            S.make_rng(runs=3, **kw)
        assert str(err.value) == text
    assert isinstance(S.make_rng(seed=[0, 1, 2], runs=3), S.PerRunNormal)
    assert S.make_rng(seed=[4]).R == 1  # one run by default


def test_noisy_plant_per_run_seeds_equal_single_runs():
    noisy = DARMAPlant(A, B, noise_std=0.1)
    batch, _ = run(plant=noisy, seed=[11, 12, 13])
    for r, s in enumerate([11, 12, 13]):
        one, _ = run(Scripted(U[:, [r]]), plant=noisy, seed=s, runs=1)
        np.testing.assert_array_equal(batch.series["y"][r], one.series["y"][0])
    w = np.random.default_rng(11).standard_normal(STEPS)
    clean = plain_loop(U[:, 0])["y"]
    assert not np.allclose(batch.series["y"][0], clean)
    np.testing.assert_allclose(batch.series["y"][0, 0], clean[0] + 0.1 * w[0], rtol=1e-13)


# ------------------------------------------------------------------ engines
def test_engine_choice(monkeypatch):
    monkeypatch.delenv(S.ENGINE_ENV, raising=False)
    assert S.ENGINE_ENV == "DUALOPT_ENGINE" and S.default_engine() == "numpy"
    monkeypatch.setenv(S.ENGINE_ENV, "")
    assert S.default_engine() == "numpy"
    monkeypatch.setenv(S.ENGINE_ENV, "auto")
    assert S.default_engine() == "auto"
    monkeypatch.setenv(S.ENGINE_ENV, "fast")
    with pytest.raises(ConfigError) as err:
        S.default_engine()
    assert str(err.value) == "engine: DUALOPT_ENGINE='fast' is not an engine; known: numpy, compiled, auto"
    monkeypatch.setenv(S.ENGINE_ENV, "numpy")
    with S.engine_default("compiled"):
        assert S.default_engine() == "compiled"
    assert S.default_engine() == "numpy"
    monkeypatch.delenv(S.ENGINE_ENV)
    with S.engine_default("auto"):
        assert S.default_engine() == "auto"
    assert S.ENGINE_ENV not in os.environ
    with S.engine_default(None):
        assert S.ENGINE_ENV not in os.environ
    with pytest.raises(ConfigError) as err:
        with S.engine_default("x"):
            pass
    assert str(err.value) == "engine: unknown engine 'x'; known: numpy, compiled, auto"
    with pytest.raises(ConfigError) as err:
        S.choose_engine("x", plant(), Gain(), Scripted(U))
    assert str(err.value) == "engine: unknown engine 'x'; known: numpy, compiled, auto"
    assert S.choose_engine("numpy", plant(), Gain(), Scripted(U)) == "numpy"


def test_the_engine_env_reaches_simulate(monkeypatch):
    monkeypatch.setenv(S.ENGINE_ENV, "nonsense")
    with pytest.raises(ConfigError, match="^engine: DUALOPT_ENGINE='nonsense'"):
        S.simulate(plant(), Gain(), Scripted(U), ref, STEPS, THETA0, runs=R)
    monkeypatch.setenv(S.ENGINE_ENV, "numpy")
    res = S.simulate(plant(), Gain(), Scripted(U), ref, STEPS, THETA0, runs=R)
    assert res.meta == {"engine": "numpy"}


def test_without_numba_auto_is_numpy_and_compiled_refused(monkeypatch):
    from dualopt import compiled

    monkeypatch.setattr(compiled, "available", lambda: False)
    assert S.choose_engine("auto", plant(), Gain(), Scripted(U)) == "numpy"
    with pytest.raises(ConfigError) as err:
        S.choose_engine("compiled", plant(), Gain(), Scripted(U))
    assert str(err.value) == "engine: 'compiled' needs numba (pip install 'dualopt[fast]')"
    monkeypatch.setattr(compiled, "available", lambda: True)
    monkeypatch.setattr(compiled, "unsupported", lambda *a: "the stand-in law")
    assert S.choose_engine("auto", plant(), Gain(), Scripted(U)) == "numpy"
    with pytest.raises(ConfigError) as err:
        S.choose_engine("compiled", plant(), Gain(), Scripted(U))
    assert str(err.value) == "engine: 'compiled' does not support the stand-in law; use engine 'numpy' or 'auto'"
    seen = []
    monkeypatch.setattr(compiled, "unsupported", lambda *a: seen.append(a))
    rng = object()
    parts = (plant(), Gain(), Scripted(U))
    assert S.choose_engine("auto", *parts, rng) == "compiled"
    assert seen == [parts + (rng,)]
    assert S.choose_engine("compiled", *parts) == "compiled"


# ------------------------------------------------------------------ from a configuration
def test_result_config_keeps_what_is_given():
    parts = (plant(), Gain(), Scripted(U))
    cfg = S.result_config({"plant": "mine", "extra": 1}, *parts, 5, 2, "ref")
    assert cfg == {"plant": "mine", "extra": 1, "estimator": {"name": "stand-in"}, "controller": {"name": "scripted"},
                   "steps": 5, "runs": 2, "reference": "ref"}
    cfg = S.result_config({"estimator": 1, "controller": 2, "steps": 3, "runs": 4, "reference": 5}, *parts, 5, 2, "r")
    assert cfg == {"estimator": 1, "controller": 2, "steps": 3, "runs": 4, "reference": 5, "plant": plant().config()}
    assert S.result_config(None, *parts, 5, 2, "r")["steps"] == 5
    res, _ = run(config={"note": "kept"})
    assert res.config["note"] == "kept" and res.config["steps"] == STEPS


def test_construct_names_the_field():
    def factory(a=1, b=2):
        if a < 0:
            raise ValueError("a must be >= 0")
        if a == 7:
            raise ConfigError("a", "seven")
        return (a, b)

    assert S.construct(factory, {"b": 3}, "opts") == (1, 3)
    with pytest.raises(ConfigError) as err:
        S.construct(factory, {"c": 1}, "opts")
    assert str(err.value) == "opts.c: unknown option; accepted: a, b"
    with pytest.raises(ConfigError) as err:
        S.construct(lambda: 0, {"c": 1}, "opts")
    assert str(err.value) == "opts.c: unknown option; accepted: (none)"
    with pytest.raises(ConfigError) as err:
        S.construct(factory, {"a": -1}, "opts")
    assert str(err.value) == "opts: a must be >= 0"
    with pytest.raises(ConfigError) as err:
        S.construct(factory, {"a": 7}, "opts")
    assert str(err.value) == "a: seven"
    with pytest.raises(ConfigError) as err:
        S.construct(lambda a: a + "x", {"a": 1}, "opts")
    assert err.value.field == "opts" and "unsupported operand" in str(err.value)
    assert S.construct(lambda **kw: kw, {"anything": 1}, "opts") == {"anything": 1}
    assert S.construct(dict, {"x": 1}, "opts") == {"x": 1}  # no signature to read: passed on
    with pytest.raises(ZeroDivisionError):
        S.construct(lambda: 1 / 0, {}, "opts")


def test_run_config_from_dict_and_back():
    rc = S.RunConfig.from_dict({"steps": 5, "controller": "dual-projection"})
    assert (rc.steps, rc.controller, rc.plant) == (5, "dual-projection", "eq3.37")
    assert S.RunConfig.from_dict(rc.to_dict()) == rc and list(rc.to_dict()) == list(S.RunConfig.__dataclass_fields__)
    with pytest.raises(ConfigError) as err:
        S.RunConfig.from_dict([1])
    assert str(err.value) == "config: must be a table of RunConfig fields, got list"
    with pytest.raises(ConfigError) as err:
        S.RunConfig.from_dict({"stpes": 3})
    assert str(err.value) == ("stpes: unknown configuration field; known: "
                              + ", ".join(sorted(S.RunConfig.__dataclass_fields__)))


def test_build():
    p, e, c, kw = S.RunConfig(plant="eq3.37", estimator="rls", controller="dual-projection", alpha=0.3, lam=2.0,
                              steps=7, runs=2, seed=4, u_init=[0.5], u_first=[1.0], reference="constant:2",
                              diverge_limit=50.0, engine="numpy").build()
    assert e.config() == {"name": "rls", "P0": 10.0, "forgetting": 1.0}  # the catalogue plant's P0
    assert (c.name, c.weights.alpha, c.weights.lam) == ("dual-projection", 0.3, 2.0)
    assert kw == {"reference": "constant:2", "steps": 7, "theta0": [0.1] * 4, "runs": 2, "y_init": None,
                  "u_init": [0.5], "seed": 4, "diverge_limit": 50.0, "u_first": [1.0], "engine": "numpy"}
    assert (p.name, p.noise_std) == ("eq3.37", 0.0)
    _, e, c, kw = S.RunConfig(estimator="rls", controller="dual-projection", P0=3.0, theta0=[1, 2, 3, 4],
                              y_init=[5.0], lam=0.5).build()
    assert e.config()["P0"] == 3.0 and kw["theta0"] == [1, 2, 3, 4] and kw["y_init"] == [5.0]
    assert c.weights.lam == 0.5 and c.weights.alpha == type(c)().weights.alpha
    p, e, _, kw = S.RunConfig(plant={"a": [0.5], "b": [1.0], "y_init": [2.0]}, estimator="rls",
                              estimator_options={"forgetting": 0.9}, known=["a1"], noise_std=0.2).build()
    assert kw["theta0"] == [0.1, 0.1] and kw["y_init"] == [2.0] and p.noise_std == 0.2
    assert e.config() == {"name": "rls", "P0": 100.0, "forgetting": 0.9} and e.known.tolist() == [True, False]
    p, e, _, _ = S.RunConfig(plant_options={"noise_std": 0.3}).build()
    assert p.noise_std == 0.3 and e.known is None
    with pytest.raises(ConfigError) as err:
        S.RunConfig(P0=3.0).build()
    assert str(err.value) == "P0: estimator 'projection' has no P"
    with pytest.raises(ConfigError) as err:
        S.RunConfig(controller="dual-ls").build()
    assert str(err.value) == "estimator: controller 'dual-ls' needs a least-squares estimator (rls)"
    with pytest.raises(ConfigError) as err:
        S.RunConfig(estimator_options={"x": 1}).build()
    assert str(err.value) == "estimator_options.x: unknown option; accepted: (none)"
    with pytest.raises(ConfigError) as err:
        S.RunConfig(controller_options={"x": 1}).build()
    assert str(err.value).startswith("controller_options.x: unknown option; accepted: ")


def test_run_config():
    res = S.run_config({"steps": 3, "plant": "eq3.37", "engine": "compiled"}, engine="numpy")
    assert res.meta == {"engine": "numpy"} and res.config["engine"] == "numpy" and res.config["steps"] == 3
    assert res.config["resolved"] == {"plant": make_plant_config(), "estimator": {"name": "projection"},
                                      "controller": {"name": "str", "alpha": 0.1, "b1_min": 1e-06, "u_max": None},
                                      "theta0": [0.1] * 4}
    assert res.series["y"].shape == (1, 3)
    res = S.run_config(S.RunConfig(steps=2, runs=2, engine="numpy"))
    assert res.series["y"].shape == (2, 2) and res.config["runs"] == 2


def make_plant_config():
    return {"name": "eq3.37", "a": [2.0, -1.0], "b": [1.0, 1.0], "schedule": [], "noise_std": 0.0, "disturbance": 0.0}


# ------------------------------------------------------------------ wiring (what reaches the parts)
def test_defaults_and_what_reaches_the_parts(monkeypatch):
    res = S.simulate(plant(), Gain(), Scripted(U[:, :1]), ref, STEPS, THETA0)  # runs = 1 by default
    assert res.series["y"].shape == (1, STEPS)
    u = U[:, :2].copy()
    u[2, 0] = 1e8 + 0.5  # just beyond the default diverge_limit 1e8
    u[2, 1] = 1e8
    res = S.simulate(plant(), Gain(), Scripted(u), ref, STEPS, THETA0, runs=2)
    assert [(e.k, e.run, e.kind) for e in res.events][:1] == [(3, 0, "diverged")] and res.stop_index[0] == 2
    assert res.events[0].message.startswith("u(2) = ")  # the input, not the output it would make
    res, ctrl = run()
    assert (ctrl.R, ctrl.n, ctrl.m) == (R, 2, 2)
    seen = []
    monkeypatch.setattr(S, "check_loop_memory", lambda *a: seen.append(a))
    run(record=["y"])
    assert seen == [(STEPS, R, 4, ["y"])]


def test_fields_named_in_refusals():
    for kw, field in (({"y_init": ["x"]}, "y_init"), ({"theta0": ["x"] * 4}, "theta0"), ({"runs": 0}, "runs"),
                      ({"u_first": ["x"]}, "u_first")):
        with pytest.raises(ConfigError) as err:
            run(**kw)
        assert err.value.field == field, kw


def test_a_given_generator_drives_the_noise():
    noisy = DARMAPlant(A, B, noise_std=0.1)
    a, _ = run(plant=noisy, rng=np.random.default_rng(5))
    b, _ = run(plant=noisy, seed=5)
    np.testing.assert_array_equal(a.series["y"], b.series["y"])
    assert S.PerRunNormal(seeds=[1]).block == 1024


class Duck:
    """An estimator by duck typing: no ``known`` attribute (the loop reads it with a default)."""

    name = "duck"

    def __init__(self):
        self.inner = Gain()

    def init(self, theta0):
        return self.inner.init(theta0)

    def shape_input(self, ctx, u):
        return u, []

    def update(self, state, h, y, active=None, k=None):
        return self.inner.update(state, h, y, active=active, k=k)

    def settings(self):
        return {"name": "duck"}


class DuckLaw:
    """A law by duck typing: no ``uses_M`` or ``requires_P`` attribute."""

    name = "duck-law"

    def __init__(self, **kw):
        self.inner = Scripted(U)

    def reset(self, R, n, m):
        self.inner.reset(R, n, m)

    def control(self, ctx):
        return self.inner.control(ctx)

    def config(self):
        return {"name": "duck-law"}


def test_duck_typed_parts():
    res, _ = run(est=Duck())
    np.testing.assert_allclose(res.series["y"][0], plain_loop(U[:, 0])["y"], rtol=1e-13)
    res, ctrl = run(DuckLaw(), est=Gain().hold_known(np.array([False, False, True, False])))  # no uses_M: allowed
    assert res.stop_index.tolist() == [STEPS] * R


def test_the_compiled_engine_gets_the_loop_as_prepared(monkeypatch):
    from dualopt import compiled

    calls = []
    monkeypatch.setattr(compiled, "available", lambda: True)
    monkeypatch.setattr(compiled, "unsupported", lambda *a: calls.append(("unsupported", a)))
    monkeypatch.setattr(compiled, "simulate_compiled", lambda *a, **kw: calls.append(("run", a, kw)) or "result")
    p, est, ctrl = plant(), Gain(), Scripted(U)
    rng = np.random.default_rng(0)
    out = S.simulate(p, est, ctrl, ref, STEPS, THETA0, runs=R, y_init=[1.0, 2.0], u_init=[3.0], rng=rng,
                     diverge_limit=7.0, config={"c": 1}, record=["y"], engine="compiled", u_first=[0.5])
    assert out == "result" and calls[0] == ("unsupported", (p, est, ctrl, rng))
    _, args, kw = calls[1]
    assert args == (p, est, ctrl)
    H = 4
    assert (kw["steps"], kw["R"], kw["diverge_limit"], kw["config"], kw["rng"]) == (STEPS, R, 7.0, {"c": 1}, rng)
    assert kw["ref_description"] == "ref"
    np.testing.assert_array_equal(kw["theta0"], np.broadcast_to(THETA0, (R, 4)))
    np.testing.assert_array_equal(kw["y_hist"], np.broadcast_to([1.0, 2.0, 0.0, 0.0], (R, H)))
    np.testing.assert_array_equal(kw["u_hist"], np.broadcast_to([3.0, 0.0, 0.0, 0.0], (R, H)))
    np.testing.assert_allclose(kw["y_ref"], ref(np.arange(1, STEPS + 1)), rtol=1e-14)  # y*(1..N)
    np.testing.assert_allclose(kw["ref_pre"], ref(np.arange(-H, 1)), rtol=1e-14)  # y*(-H..0)
    np.testing.assert_array_equal(kw["u_first"], np.full((R, 1), 0.5))
    assert kw["wanted"]("y") and not kw["wanted"]("u")
    calls.clear()
    S.simulate(p, est, ctrl, ref, STEPS, THETA0, runs=R, engine="compiled")
    assert calls[1][2]["u_first"] is None and calls[1][2]["wanted"]("anything")


def test_construct_leaves_self_out():
    def method_like(self=None, a=1):
        return a

    with pytest.raises(ConfigError) as err:
        S.construct(method_like, {"self": 5}, "opts")
    assert str(err.value) == "opts.self: unknown option; accepted: a"


def test_build_reads_the_factories(monkeypatch):
    from dualopt.registry import CONTROLLERS, ESTIMATORS

    got = {}

    def p0_only(P0=1.0):  # takes P0, no uses_P attribute
        got["p0_only"] = P0
        return Gain()

    class UsesP(Gain):
        uses_P = True

        def __init__(self, **kw):  # no P0 parameter by name
            got["uses_p"] = kw.get("P0")

    monkeypatch.setitem(ESTIMATORS, "p0-only", p0_only)
    monkeypatch.setitem(ESTIMATORS, "uses-p", UsesP)
    monkeypatch.setitem(CONTROLLERS, "duck-law", DuckLaw)
    S.RunConfig(estimator="p0-only").build()
    S.RunConfig(estimator="uses-p").build()
    assert got == {"p0_only": 10.0, "uses_p": 10.0}  # the catalogue plant's P0 reaches both
    S.RunConfig(estimator="modified-projection").build()  # a factory function without uses_P: no P0
    S.RunConfig(controller="duck-law").build()  # a law without requires_P
    for kw, field in (({"estimator": "nope"}, "estimator"), ({"controller": "nope"}, "controller"),
                      ({"known": ["zz"]}, "known")):
        with pytest.raises(ConfigError) as err:
            S.RunConfig(**kw).build()
        assert err.value.field == field, kw
    _, _, _, kw = S.RunConfig(plant={"a": [0.5], "b": [1.0], "theta0": [0.3, 0.4]}).build()
    assert kw["theta0"] == [0.3, 0.4]  # the plant's own default


def test_run_config_engine_of_the_configuration_wins_over_the_environment(monkeypatch):
    monkeypatch.setenv(S.ENGINE_ENV, "auto")
    res = S.run_config({"steps": 2, "engine": "numpy"})
    assert res.config["engine"] == "numpy" and res.meta == {"engine": "numpy"}


def test_the_estimators_P_reaches_the_law():
    from dualopt.estimators import RecursiveLeastSquares

    res, ctrl = run(est=RecursiveLeastSquares(P0=2.0))
    np.testing.assert_array_equal(ctrl.seen[0]["P"], np.broadcast_to(2.0 * np.eye(4), (R, 4, 4)))
    assert not np.array_equal(ctrl.seen[1]["P"], ctrl.seen[0]["P"])  # P(k-1) of each step


def test_trouble_at_the_first_step():
    u = U.copy()
    u[0, 0] = 50.0  # run 0: |u(0)| > 10 at k = 1, while every run is active (the loop's fast path)
    res, _ = run(Scripted(u), diverge_limit=10.0)
    assert [(e.k, e.run, e.kind) for e in res.events] == [(1, 0, "diverged")] and res.stop_index.tolist() == [0, 6, 6]
    assert res.events[0].message.startswith("u(0) = ")
    res, _ = run(plant=DARMAPlant(A, B, disturbance=lambda k: 1e9 if k == 1 else 0.0))
    assert [(e.k, e.kind) for e in res.events] == [(1, "diverged")] * R and res.stop_index.tolist() == [0] * R


def test_a_value_on_the_diverge_limit_is_not_beyond_it():
    # y(k) = u(k-1) exactly (A = 0, B = [1, 0]): u(2) = 10 and then y(3) = 10 sit on the limit, |.| <= limit
    u = U.copy()
    u[2, 0], u[3, 2] = 10.0, -10.0
    res, _ = run(Scripted(u), plant=DARMAPlant([0.0, 0.0], [1.0, 0.0]), diverge_limit=10.0)
    assert res.events == [] and res.stop_index.tolist() == [STEPS] * R
    assert res.series["y"][0, 2] == 10.0 and res.series["y"][2, 3] == -10.0


def test_the_laws_stop_is_read_as_a_truth_mask():
    # a 0/1 mask of floats ends the runs marked 1 as a bool mask does (the loop converts it with bool)
    res, ctrl = run(Scripted(U, stop={3: np.array([0.0, 1.0, 0.0])}, hold={2: np.array([1.0, 0.0, 0.0])}))
    assert res.stop_index.tolist() == [STEPS, 2, STEPS] and ctrl.seen[3]["active"].tolist() == [True, False, True]
    th = res.series["theta_hat"]
    np.testing.assert_array_equal(th[0, 1], th[0, 0])  # held at k = 2, as a bool hold mask does
    assert not np.array_equal(th[2, 1], th[2, 0])


def test_theta_true_follows_the_plants_schedule():
    changing = DARMAPlant(A, B, schedule=[(4, [0.5, 0.0], [2.0, 0.4])])  # theta(k) for k >= 4
    res, _ = run(plant=changing)
    np.testing.assert_array_equal(res.series["theta_true"][:, :3], np.broadcast_to(A + B, (R, 3, 4)))
    np.testing.assert_array_equal(res.series["theta_true"][:, 3:], np.broadcast_to([0.5, 0.0, 2.0, 0.4], (R, 3, 4)))


class Checked(Scripted):
    """Scripted, recording what :meth:`Controller.check_run` is handed and the steps taken by then."""

    def check_run(self, **run):
        self.checked = dict(run, steps_taken=len(self.seen))


def test_the_law_checks_the_run_before_its_first_step():
    """check_run gets the run's length, y*(1)..y*(N), theta_hat(0) per run, the free mask and whether P exists."""
    ctrl = Checked(U)
    run(ctrl, est=Gain().hold_known(np.array([True, False, False, False])))
    c = ctrl.checked
    assert c["steps_taken"] == 0 and c["steps"] == STEPS and c["uses_P"] is False
    np.testing.assert_array_equal(c["y_ref"], ref(np.arange(1, STEPS + 1)))
    np.testing.assert_array_equal(c["theta0"], np.broadcast_to(THETA0, (R, 4)))
    np.testing.assert_array_equal(c["free"], [0.0, 1.0, 1.0, 1.0])
    from dualopt.estimators import RecursiveLeastSquares

    ctrl = Checked(U)
    run(ctrl, est=RecursiveLeastSquares(P0=2.0))
    assert ctrl.checked["uses_P"] is True and ctrl.checked["free"] is None

    class Refuses(Scripted):
        def check_run(self, **run):
            raise ConfigError("steps", "too long")

    with pytest.raises(ConfigError, match="too long"):
        run(Refuses(U))
