"""Cross-checks that can see a wrong problem or a wrong input.

* V is rebuilt at every step from the StepContext in plain numpy, from the
  definitions (3.14) (projection dual law) and (5.11) (least-squares dual law):
  h(k-1) = z(k-1) with u(k-1) inserted, y_hat = h'theta_hat, and the learning
  term lam/(1 + h'h) or lam/(1 + h'P h).  It must equal the law's own
  StepProblem cost on a grid of u, and the input the law applied must be the
  minimiser of that numpy V found by a dense grid plus a bounded scalar
  minimiser (a minimiser independent of the law's quintic and bracket).
* A perturbed input is injected into one step of the cross-check: it must be
  reported as disagreeing there, and only there.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from dualopt.controllers.base import Controller
from dualopt.crosscheck import CrossCheckController, summarise
from dualopt.crosscheck_solvers import default_solvers
from dualopt.simulate import RunConfig, simulate

BASE = dict(plant="eq3.37", reference="square-wave", alpha=0.1, lam=1.0, steps=60, seed=3)


class Recorder(Controller):
    """Passes the wrapped law's output on unchanged; keeps (context, problem, output) per step."""

    def __init__(self, inner, perturb_at=None, du=0.0):
        self.inner, self.perturb_at, self.du = inner, perturb_at, du
        self.name = inner.name
        self.requires_P = getattr(inner, "requires_P", False)
        self.rows = []

    def reset(self, R, n, m):
        self.inner.reset(R, n, m)
        super().reset(R, n, m)

    def config(self):
        return self.inner.config()

    def __getattr__(self, name):
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    @property
    def last_problem(self):
        return self.inner.last_problem

    def control(self, ctx):
        out = self.inner.control(ctx)
        if ctx.k == self.perturb_at:
            out.u = out.u + self.du  # a law that applies (and reports) an input off its own minimiser
            self.inner.last_problem.u = out.u
        self.rows.append(({"n": ctx.n, "th": ctx.theta_hat.copy(), "z": ctx.z.copy(), "ys": ctx.y_ref.copy(),
                           "P": None if ctx.P is None else ctx.P.copy()}, self.inner.last_problem, out))
        return out


def _run(controller, estimator, wrap):
    rc = RunConfig.from_dict({**BASE, "controller": controller, "estimator": estimator})
    plant, est, ctrl, kwargs = rc.build()
    w = wrap(ctrl)
    simulate(plant, est, w, **kwargs)
    return w


def v_numpy(c, u, alpha, lam):
    """V(u) from the definitions, for u of shape (R, K)."""
    th, z, n = c["th"], c["z"], c["n"]
    R, K = u.shape
    h = np.concatenate([z[:, None, :n].repeat(K, 1), u[:, :, None], z[:, None, n:].repeat(K, 1)], axis=2)
    y_hat = np.einsum("rkp,rp->rk", h, th)  # (2.1) with theta_hat
    if c["P"] is None:
        learn = 1.0 + np.einsum("rkp,rkp->rk", h, h)  # 1 + h'h (3.16)
    else:
        learn = 1.0 + np.einsum("rkp,rpq,rkq->rk", h, c["P"], h)  # 1 + h'P h (5.11)
    return (y_hat - c["ys"][:, None]) ** 2 + lam[:, None] / learn + alpha[:, None] * u**2


@pytest.mark.parametrize("controller, estimator", [("dual-projection", "projection"), ("dual-ls", "rls")])
def test_step_problem_is_the_cost_built_from_the_context(controller, estimator):
    rec = _run(controller, estimator, Recorder)
    assert len(rec.rows) == BASE["steps"]
    grid = np.linspace(-6, 6, 241)
    worst_v, worst_u, checked = 0.0, 0.0, 0
    for c, prob, out in rec.rows:
        alpha, lam = np.asarray(out.info["alpha"], float), np.asarray(out.info["lam"], float)
        U = np.broadcast_to(grid, (prob.R, grid.size))
        vn = v_numpy(c, U, alpha, lam)
        worst_v = max(worst_v, float(np.max(np.abs(prob.V(U) - vn) / np.maximum(1.0, np.abs(vn)))))
        # the applied input against an independent minimiser of the numpy V
        for r in range(prob.R):
            one = {**c, "th": c["th"][r:r + 1], "z": c["z"][r:r + 1], "ys": c["ys"][r:r + 1],
                   "P": None if c["P"] is None else c["P"][r:r + 1]}
            f = lambda x: float(v_numpy(one, np.array([[x]]), alpha[r:r + 1], lam[r:r + 1])[0, 0])  # noqa: E731
            u_app = float(np.asarray(out.u)[r])
            span = max(6.0, 2 * abs(u_app))
            dense = np.linspace(-span, span, 4001)
            vals = v_numpy(one, dense[None, :], alpha[r:r + 1], lam[r:r + 1])[0]
            i = int(np.argmin(vals))
            ref = minimize_scalar(f, bounds=(dense[max(i - 1, 0)], dense[min(i + 1, dense.size - 1)]),
                                  method="bounded", options={"xatol": 1e-11}).x
            worst_u = max(worst_u, abs(u_app - ref) / max(1.0, abs(ref)))
            checked += 1
    assert worst_v < 1e-12, worst_v
    assert checked == BASE["steps"]
    assert worst_u < 1e-6, worst_u


def test_a_perturbed_input_is_reported_as_disagreeing():
    solvers = lambda: default_solvers(["bracket", "global-roots"])  # noqa: E731
    clean = _run("dual-projection", "projection", lambda c: CrossCheckController(Recorder(c), solvers=solvers()))
    tab = summarise(clean)
    for name in ("bracket", "global-roots"):
        assert tab[name]["attempted"] == BASE["steps"] and tab[name]["agreeing"] == BASE["steps"], tab[name]

    bad = _run("dual-projection", "projection",
               lambda c: CrossCheckController(Recorder(c, perturb_at=20, du=1e-4), solvers=solvers()))
    tab = summarise(bad)
    for name in ("bracket", "global-roots"):
        e = tab[name]
        assert e["attempted"] == BASE["steps"] and e["agreeing"] == BASE["steps"] - 1, e
        ks = [rec["k"] for rec, ok in zip(bad.records, e["agree_mask"]) if not ok]
        assert ks == [20]
        assert e["worst"][0]["k"] == 20 and e["worst"][0]["du"] == pytest.approx(
            1e-4 / max(1.0, abs(e["worst"][0]["u_project"])), rel=1e-3)
        assert e["max_dV"] > 0  # V(u applied) - V(u solver) > 0: the solvers found a lower cost
