"""Cross-check layer: IPOPT, global roots, OSQP and cvxpy on the per-step problems (issue 5)."""

import json

import numpy as np
import pytest

from dualopt._generated import closed_forms as cf
from dualopt._generated import dual_taylor
from dualopt.cli import main
from dualopt.crosscheck import ce_problem, quadratic_problem, run_crosscheck
from dualopt.crosscheck_lemmas import LAWS, lemma_crosscheck, random_problem
from dualopt.crosscheck_solvers import (
    _IPOPT_CACHE,
    CvxpyCheck,
    GlobalRootsCheck,
    IpoptCheck,
    OsqpCheck,
    casadi_cost,
    cvxpy_full_dual,
)
from dualopt.errors import ConfigError
from dualopt.problem import StepProblem
from dualopt.registry import CONTROLLERS, lookup


def _need(name):
    try:
        lookup(CONTROLLERS, name, "controller")
    except (ConfigError, ImportError) as exc:  # the law has not landed (or does not import) yet
        pytest.skip(f"controller {name} not available: {exc}")


def _agree(a, b, tol):
    return np.abs(a - b) <= tol * np.maximum(1.0, np.abs(b))


# ------------------------------------------------------------------ random problems (no controller needed)
@pytest.mark.parametrize("law", list(LAWS))
def test_casadi_trace_is_the_generated_cost(law):
    import casadi as ca

    prob = random_problem(law, 20, 3)
    u, p, f = casadi_cost(prob.cost_ref, len(prob.param_names))
    F = ca.Function("V", [u, p], [f])
    P = np.stack([prob.params[n] for n in prob.param_names], axis=1)
    us = np.linspace(-3, 3, 7)
    for r in range(prob.R):
        got = np.array([float(F(x, P[r])) for x in us])
        want = prob.subset([r]).V(us[None, :])[0]
        np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("law", list(LAWS))
def test_random_problems_bracket_global_ipopt(law):
    prob = random_problem(law, 60, 7)
    g = GlobalRootsCheck().solve(prob)
    res = prob.subset(np.arange(prob.R)).solve()
    holds = res.bracket_valid  # Lemma 1's bracket (fails for s1 < 0 in ch. 6: counted by the lemma mode)
    assert holds.any()
    assert np.all(_agree(res.root[holds], g.u[holds], 1e-9))
    o = IpoptCheck().solve(prob)
    assert o.success.any()
    # IPOPT may stop at a local minimum or diverge where V is unbounded below (s1 + alpha < 0):
    # where it succeeds it never beats the global minimiser, and with the best start it finds it.
    ok = o.success
    assert np.all(o.V[ok] >= g.V[ok] - 1e-12 * (1 + np.abs(g.V[ok])))
    assert np.all(_agree(o.u[ok], g.u[ok], 1e-6))


def test_ipopt_solver_is_built_once_and_reused():
    prob = random_problem("dual-projection", 5, 0)
    chk = IpoptCheck()
    chk.solve(prob)
    n = len(_IPOPT_CACHE)
    chk.solve(random_problem("dual-projection", 5, 1))
    IpoptCheck().solve(prob)
    assert len(_IPOPT_CACHE) == n


def test_ipopt_non_convergence_is_reported_not_raised():
    prob = random_problem("dual-projection", 20, 0)
    o = IpoptCheck({"max_iter": 1}).solve(prob)
    # a start already at the minimiser may converge in one iteration; the others report the raw status
    assert set(o.status) <= {"Maximum_Iterations_Exceeded", "Solve_Succeeded"}
    assert np.sum(o.status == "Maximum_Iterations_Exceeded") >= 10
    assert not o.success[o.status == "Maximum_Iterations_Exceeded"].any()
    assert all(len(s) >= 3 for s in o.extra["starts"])  # several starts, raw statuses kept


# ------------------------------------------------------------------ QP variants
def _qp_cases(R, rng):
    b1 = rng.choice([-1, 1], R) * rng.uniform(0.2, 2.0, R)
    e = rng.normal(0, 2, R)
    alpha = rng.uniform(0.01, 1, R)
    lam = rng.uniform(0.0, 1.0, R)
    M = 1 + rng.uniform(0, 5, R)
    P_bb = rng.uniform(0.01, 2, R)
    zPccz = rng.uniform(0.01, 2, R)
    Pbc_z = rng.uniform(-0.9, 0.9, R) * np.sqrt(P_bb * zPccz)
    lam_g = 0.5 * (b1**2 + alpha) / P_bb * rng.uniform(0, 1, R)  # Goodwin with positive curvature
    cases = {
        "str": (cf.weighted_one_step_quadratic(b1, e, alpha), cf.weighted_one_step(b1, e, alpha)),  # (3.7)
        "cautious": (cf.cautious_quadratic(b1, e, P_bb, Pbc_z, zPccz), cf.cautious(b1, e, P_bb, Pbc_z)),  # (5.3)
        "padilla": (cf.padilla_quadratic(b1, e, lam, P_bb, Pbc_z, zPccz), cf.padilla(b1, e, lam, P_bb, Pbc_z)),
        "goodwin": (cf.goodwin_quadratic(b1, e, alpha, lam_g, P_bb, Pbc_z, zPccz),
                    cf.goodwin(b1, e, alpha, lam_g, P_bb, Pbc_z)),  # (5.7)
    }
    q = dual_taylor.quadratic(b1, e, alpha, lam, M)  # (3.24)
    convex = np.asarray(q[0]) > 0
    cases["dual-taylor"] = (q, np.where(convex, dual_taylor.law(b1, e, alpha, lam, M), np.nan))  # (3.25)
    return cases


@pytest.mark.parametrize("u_max", [None, 0.3])
def test_osqp_cvxpy_agree_with_closed_forms(u_max):
    rng = np.random.default_rng(5)
    for law, (q, u) in _qp_cases(40, rng).items():
        q2, q1, q0 = (np.broadcast_to(np.asarray(x, float), (40,)) for x in q)
        ok = np.isfinite(u)
        want = u if u_max is None else np.clip(u, -u_max, u_max)  # constrained minimiser of a convex quadratic
        if u_max is not None:
            assert np.sum(np.abs(u[ok]) > u_max) >= 5, law  # the bound is active at many rows
        prob = quadratic_problem(law, 1, q2[ok], q1[ok], q0[ok], want[ok], u_max=u_max)
        for chk in (OsqpCheck(), CvxpyCheck(), GlobalRootsCheck(), IpoptCheck()):
            o = chk.solve(prob)
            assert o.success.all(), (law, chk.name, set(o.status))
            np.testing.assert_allclose(o.u, want[ok], atol=1e-5, rtol=0, err_msg=f"{law} {chk.name}")


def test_cvxpy_problem_is_dpp_and_reused():
    chk = CvxpyCheck()
    pr = chk.problem("cautious", True)[0]
    assert pr.is_dpp()
    rng = np.random.default_rng(0)
    (q, u) = _qp_cases(5, rng)["cautious"]
    chk.solve(quadratic_problem("cautious", 1, *q, u, u_max=1.0))
    assert chk.problem("cautious", True)[0] is pr


def test_nonconvex_goodwin_is_reported_not_solved():
    q2 = np.array([-1.0, 0.0, 2.0])
    prob = quadratic_problem("goodwin", 3, q2, np.array([1.0, 1.0, 1.0]), np.zeros(3), np.zeros(3))
    for chk in (OsqpCheck(), CvxpyCheck(), GlobalRootsCheck(), IpoptCheck()):
        o = chk.solve(prob)
        assert list(o.status[:2]) == ["nonconvex", "nonconvex"], chk.name
        assert not o.success[:2].any() and o.success[2]


def test_osqp_infeasible_for_negative_u_max_is_reported():
    q = np.array([1.0, 2.0]), np.array([0.5, -1.0]), np.zeros(2)
    prob = quadratic_problem("str", 1, *q, np.zeros(2))
    o = OsqpCheck().solve(prob, u_max=-0.5)
    assert set(o.status) == {"primal infeasible"} and not o.success.any()
    o = CvxpyCheck().solve(prob, u_max=-0.5)
    assert set(o.status) == {"infeasible"} and not o.success.any()
    assert set(GlobalRootsCheck().solve(prob, u_max=-0.5).status) == {"infeasible-bound"}


def test_cvxpy_rejects_the_full_dual_cost():
    for law in LAWS:
        prob = random_problem(law, 1, 0)
        rep = cvxpy_full_dual(prob)
        assert rep["status"] == "rejected" and rep["error"] == "DCPError" and rep["is_dcp"] is False
        ok, why = CvxpyCheck().applicable(prob)
        assert not ok and "DCPError" in why
        assert OsqpCheck().applicable(prob)[0] is False


# ------------------------------------------------------------------ closed loops
def test_closed_loop_ce_law_and_failures_reported():
    cfg = {"plant": "eq3.37", "controller": "str", "alpha": 0.1, "steps": 60}
    rep = run_crosscheck(cfg)
    t = rep["tables"]
    for name in ("global-roots", "ipopt", "osqp", "cvxpy"):
        assert t[name]["attempted"] == 60 and t[name]["agreeing"] == 60, (name, t[name])
    # IPOPT not converging, OSQP infeasible for a mistaken u_max < 0: reported per step, not raised.
    rep = run_crosscheck(cfg, solvers=[IpoptCheck({"max_iter": 1}), OsqpCheck(), CvxpyCheck()], u_max=-1.0)
    t = rep["tables"]
    assert rep["metrics"]["steps"] == 60
    assert t["osqp"]["failures"] == {"primal infeasible": 60}
    assert t["cvxpy"]["failures"] == {"infeasible": 60}
    assert t["ipopt"]["solved"] == 0 and sum(t["ipopt"]["failures"].values()) == 60


def test_closed_loop_cautious_problem_matches_law():
    rep = run_crosscheck({"plant": "eq5.19", "estimator": "rls", "P0": 100.0, "controller": "cautious",
                          "steps": 80}, solvers=[OsqpCheck(), CvxpyCheck()])
    assert rep["tables"]["osqp"]["agreeing"] == 80 and rep["tables"]["cvxpy"]["agreeing"] == 80


DUAL_CASES = {
    "dual-projection": {"plant": "eq3.37", "estimator": "projection", "controller": "dual-projection",
                        "alpha": 0.1, "lam": 1.0, "steps": 400},
    "dual-ls": {"plant": "eq5.19", "estimator": "rls", "P0": 100.0, "controller": "dual-ls", "alpha": 0.1,
                "lam": 1.0, "steps": 400},
    "dual-pole-placement": {"plant": "eq6.36", "estimator": "projection", "controller": "dual-pole-placement",
                            "theta0": [1.0, -0.5, 0.1, 0.2], "reference": "pulse", "alpha": 1.0, "lam": 1.0,
                            "controller_options": {"schedule": "6.37"}, "steps": 400},
}


@pytest.mark.parametrize("law", list(DUAL_CASES))
def test_closed_loop_dual_laws_agree_with_global_roots_and_ipopt(law):
    _need(law)
    rep = run_crosscheck(DUAL_CASES[law], solvers=[GlobalRootsCheck(), IpoptCheck(), CvxpyCheck()])
    t = rep["tables"]
    g, ip = t["global-roots"], t["ipopt"]
    assert rep["records"] == 400
    assert g["attempted"] == 400 and g["agreeing"] == 400 and g["max_du"] <= 1e-9, g
    assert ip["solved"] > 0 and ip["agreeing"] == ip["solved"] and ip["max_du"] <= 1e-6, ip
    assert t["cvxpy"]["attempted"] == 0 and "DCPError" in " ".join(t["cvxpy"]["not_applicable"])
    assert rep["reports"]["cvxpy-full-dual"]["error"] == "DCPError"


@pytest.mark.parametrize("law,cfg", [
    ("dual-taylor", {"plant": "eq3.37", "controller": "dual-taylor", "alpha": 0.1, "lam": 1.0}),
    ("padilla", {"plant": "eq5.19", "estimator": "rls", "P0": 100.0, "controller": "padilla", "lam": 0.8}),
    ("goodwin", {"plant": "eq5.19", "estimator": "rls", "P0": 100.0, "controller": "goodwin"}),
])
@pytest.mark.parametrize("u_max", [None, 0.5])
def test_closed_loop_qp_controllers(law, cfg, u_max):
    _need(law)
    cfg = dict(cfg, steps=120)
    if u_max is not None:
        cfg["controller_options"] = {"u_max": u_max}
    rep = run_crosscheck(cfg, solvers=[OsqpCheck(), CvxpyCheck()])
    for name in ("osqp", "cvxpy"):
        e = rep["tables"][name]
        nonconvex = e["failures"].get("nonconvex", 0)
        assert set(e["failures"]) <= {"nonconvex"}, e["failures"]
        assert e["agreeing"] == e["attempted"] - nonconvex, (name, e)
        assert e["max_du"] <= 1e-5


# ------------------------------------------------------------------ lemmas
def test_lemma_mode_counts_and_counterexamples(tmp_path):
    rep = lemma_crosscheck(1500, seed=0, keep=3)
    for law, d in rep["laws"].items():
        assert d["samples"] == 1500
        assert d["global_in_bracket"] <= d["bracket_valid"] <= 1500
        for kind, n in d["counterexamples"].items():
            assert len(d["examples"][kind]) == min(n, 3)
            for ex in d["examples"][kind]:
                StepProblem.from_dict(ex)  # rebuildable
    pp = rep["laws"]["dual-pole-placement"]["by_condition"]
    assert pp["s1 < 0"]["bracket_valid"] == 0  # the ch. 6 bounds need s1 = p0 b1 + q0 > 0
    assert pp["s1 > 0"]["bracket_valid"] == pp["s1 > 0"]["samples"]
    if "dual-ls (printed 5.18)" in rep["laws"]:  # the printed (5.18) erratum fails to bracket, the derived never
        assert rep["laws"]["dual-ls (printed 5.18)"]["counterexamples"]["bracket-invalid"] > 0
        assert rep["laws"]["dual-ls"]["counterexamples"]["bracket-invalid"] == 0
    out = tmp_path / "lemmas.json"
    assert main(["crosscheck", "--lemmas", "--samples", "500", "--seed", "1", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert set(d["laws"]) >= set(LAWS)


# ------------------------------------------------------------------ CLI
@pytest.mark.parametrize("bad", ["0", "-1"])
def test_cli_rejects_nonpositive_u_max(bad, capsys):
    assert main(["crosscheck", "--controller", "str", "--steps", "5", "--u-max", bad]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--u-max" in err[0]


def test_cli_bad_solver_name_exits_2(capsys):
    assert main(["crosscheck", "--steps", "5", "--solvers", "nope"]) == 2


def test_cli_crosscheck_json(tmp_path, capsys):
    out = tmp_path / "cc.json"
    assert main(["crosscheck", "--plant", "eq3.37", "--controller", "str", "--alpha", "0.1", "--steps", "40",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "global-roots" in text and "osqp" in text and "tol_u" in text
    d = json.loads(out.read_text())
    t = d["tables"]["osqp"]
    assert t["attempted"] == 40 and t["agreeing"] == 40 and t["tol_u"] == 1e-5
    assert t["worst"] and "problem" in t["worst"][0] and t["worst"][0]["problem"]["law"] == "str"
    assert "median_time_s" in t and "failures" in t


def test_ce_problem_none_for_laws_without_qp():
    from dualopt.controllers.base import ControlOutput, StepContext

    ctx = StepContext.from_arrays(np.array([[1.0, 0.5, 1.0, 0.2]]), np.array([[0.1, 0.2, 0.3]]), 1.0, 2, 2)

    class Other:
        name = "pole-placement"

    assert ce_problem(Other(), ctx, ControlOutput(u=np.zeros(1))) is None
