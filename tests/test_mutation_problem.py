"""Value tests of :mod:`dualopt.problem`: the StepProblem's evaluations, solves, subsets, JSON and events.

The problem is (3.14) at hand-picked parameters; V, dV and d2V are compared
with the formula typed here, u with the minimiser of V found by a dense grid,
the events field by field.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from dualopt import problem as pm
from dualopt import solver
from dualopt._generated import dual_projection as dp
from dualopt.errors import ConfigError
from dualopt.problem import StepProblem

NAMES = ("b1", "free_err", "alpha", "lam", "M")
PAR = {"b1": [1.0, -0.6, 0.8], "free_err": [0.7, 1.3, -0.4], "alpha": [0.05, 0.2, 0.1], "lam": [0.5, 1.0, 0.3],
       "M": [1.5, 2.0, 1.2]}


def V314(u, b1, e, a, lam, M):
    """(3.14) typed from the thesis: (b1 u + e)^2 + alpha u^2 + lam / (M + u^2)."""
    return (b1 * u + e) ** 2 + a * u**2 + lam / (M + u**2)


def make(params=PAR, bounds=None, k=4, u_max=None, meta=None, d2=True):
    args = [np.asarray(params[n], float) for n in NAMES]
    return StepProblem(law="dual-projection", cost_ref="dualopt._generated.dual_projection:cost",
                       dcost_ref="dualopt._generated.dual_projection:dcost",
                       d2cost_ref="dualopt._generated.dual_projection:d2cost" if d2 else None,
                       param_names=NAMES, params=dict(params), quintic=dp.quintic(*args),
                       bounds=dp.bounds(*args) if bounds is None else bounds, k=k, u_max=u_max,
                       meta=dict(meta or {}))


def grid_min(p: StepProblem, r: int, lo=-4.0, hi=4.0):
    g = np.linspace(lo, hi, 80001)
    return g[int(np.argmin(p.subset([r]).V(g[None, :])[0]))]


def test_check_ref_and_resolve():
    assert pm.check_ref("dualopt._generated.dual_projection:cost") == "dualopt._generated.dual_projection:cost"
    assert pm.check_ref("dualopt.problem:quadratic_cost") == "dualopt.problem:quadratic_cost"
    for bad in ("builtins:print", "dualopt._generated.dual_projection", 3, "dualopt._generated.x:y z",
                "xdualopt._generated.dual_projection:cost"):
        with pytest.raises(ConfigError) as ei:
            pm.check_ref(bad, "here.cost")
        assert ei.value.field == "here.cost" and "must name a function of dualopt._generated" in str(ei.value)
        assert repr(bad) in str(ei.value)
    with pytest.raises(ConfigError) as ei:
        pm.check_ref(None)
    assert ei.value.field == "problem.cost"
    assert pm.resolve("dualopt._generated.dual_projection:cost") is dp.cost
    assert pm.resolve("dualopt.problem:quadratic_dcost") is pm.quadratic_dcost
    with pytest.raises(ConfigError) as ei:
        pm.resolve("dualopt._generated.no_such_module:cost", "f.g")
    assert ei.value.field == "f.g" and "no generated module 'dualopt._generated.no_such_module'" in str(ei.value)
    with pytest.raises(ConfigError) as ei:
        pm.resolve("dualopt._generated.dual_projection:numpy", "f.h")
    assert ei.value.field == "f.h" and "is not a function" in str(ei.value)
    with pytest.raises(ConfigError) as ei:
        pm.resolve("dualopt._generated.dual_projection:no_such")
    assert ei.value.field == "problem.cost"


def test_post_init_shapes_and_properties():
    p = StepProblem(law="x", cost_ref="dualopt.problem:quadratic_cost", dcost_ref="dualopt.problem:quadratic_dcost",
                    d2cost_ref=None, param_names=["q2", "q1", "q0"], params={"q2": 1, "q1": [2], "q0": 3},
                    quintic=[0, 0, 0, 0, 2, 2], bounds=(1, -2), bound_names=["a", "b"])
    assert p.params["q2"].shape == (1,) and p.params["q2"].dtype == float and p.params["q1"].dtype == float
    assert p.quintic.shape == (1, 6) and p.quintic.dtype == float
    assert p.bounds[0].shape == (1,) and p.bounds[0].dtype == float and p.bounds[1].dtype == float
    assert p.param_names == ("q2", "q1", "q0") and p.bound_names == ("a", "b")
    assert p.R == 1 and p.lo.tolist() == [-2.0] and p.hi.tolist() == [1.0]
    assert p.k == -1 and p.u_max is None and p.u is None and p.status is None and p.meta == {}
    assert StepProblem.__dataclass_fields__["bound_names"].default == ("u_c", "u_l")
    with pytest.raises(ValueError, match="x: no generated d2cost"):
        p.d2V(np.array([0.0]))


def test_V_dV_d2V_on_R_and_R_K():
    p = make()
    args = [np.asarray(PAR[n]) for n in NAMES]
    u = np.array([0.3, -0.7, 1.1])
    np.testing.assert_allclose(p.V(u), V314(u, *args), rtol=1e-13)
    h = 1e-5
    np.testing.assert_allclose(p.dV(u), (V314(u + h, *args) - V314(u - h, *args)) / (2 * h), rtol=1e-7)
    np.testing.assert_allclose(p.d2V(u), (p.dV(u + h) - p.dV(u - h)) / (2 * h), rtol=1e-6)
    U = np.array([[0.0, 0.5], [1.0, -1.0], [2.0, 0.25]])
    np.testing.assert_allclose(p.V(U), V314(U, *(a[:, None] for a in args)), rtol=1e-13)
    assert p.V(U).shape == (3, 2) and p.dV(U).shape == (3, 2)
    # a cost that ignores u broadcasts to the shape of u, as a writable float copy
    q = pm.quadratic_problem("x", 1, 0.0, 0.0, np.array([2.0, 3.0]), np.zeros(2))
    out = q.V(np.array([[1, 2, 3], [4, 5, 6]]))
    assert out.dtype == float and out.tolist() == [[2.0] * 3, [3.0] * 3]
    out[0, 0] = 9.0


def test_bracket_valid_and_solve():
    p = make()
    assert p.bracket_valid().all()
    res = p.solve()
    for r in range(3):
        assert abs(p.u[r] - grid_min(p, r)) < 2e-4
    assert res is p.result and (p.u == res.root).all() and (p.status == res.status).all()
    assert (p.status == solver.CONVERGED).all() and res.method == "chandrupatla"
    np.testing.assert_allclose(p.dV(p.u), 0.0, atol=1e-10)
    for m in ("bisect", "newton"):
        q = make()
        q.solve(m)
        np.testing.assert_allclose(q.u, p.u, atol=1e-11)
        assert q.result.method == m
    q = make(d2=False)
    assert q.solve("newton").method == "chandrupatla"
    q = make()
    q.solve(xtol=1e-2, rtol=0.0, method="bisect")
    assert 0 < np.abs(q.u - p.u).max() < 2e-2
    q = make()
    q.solve(maxiter=1, method="bisect")
    assert (q.status == solver.MAX_ITERATIONS).all()
    # u_max: from the call, else from the problem (and kept on it)
    q = make()
    q.solve(u_max=0.1)
    assert q.u_max == 0.1 and (np.abs(q.u) <= 0.1).all()
    q2 = make(u_max=0.1)
    q2.solve()
    np.testing.assert_array_equal(q2.u, q.u)
    bad = make(bounds=(np.full(3, 5.0), np.full(3, 6.0)))
    assert not bad.bracket_valid().any()
    bad.solve()
    assert (bad.status == solver.BRACKET_INVALID).all()
    np.testing.assert_allclose(bad.u, p.u, atol=1e-9)


def test_global_minimiser_and_its_box():
    p = make()
    g = p.global_minimiser()
    for r in range(3):
        assert abs(g.u[r] - grid_min(p, r)) < 2e-4
    np.testing.assert_allclose(g.V, p.V(g.u), rtol=1e-13)
    gb = p.global_minimiser(u_max=0.05)
    assert (np.abs(gb.u) <= 0.05).all()
    q = make(u_max=0.05)
    np.testing.assert_array_equal(q.global_minimiser().u, gb.u)


def test_subset_copies_everything():
    p = make(k=9, u_max=2.0, meta={"x": 1})
    p.solve()
    s = p.subset([2, 0])
    assert s.R == 2 and s.k == 9 and s.u_max == 2.0 and s.meta == {"x": 1} and s.meta is not p.meta
    assert s.law == p.law and s.cost_ref == p.cost_ref and s.dcost_ref == p.dcost_ref
    assert s.d2cost_ref == p.d2cost_ref and s.param_names == p.param_names and s.bound_names == p.bound_names
    assert s.params["b1"].tolist() == [0.8, 1.0] and s.params["M"].tolist() == [1.2, 1.5]
    np.testing.assert_array_equal(s.quintic, p.quintic[[2, 0]])
    np.testing.assert_array_equal(s.bounds[0], p.bounds[0][[2, 0]])
    np.testing.assert_array_equal(s.bounds[1], p.bounds[1][[2, 0]])
    np.testing.assert_array_equal(s.u, p.u[[2, 0]])
    np.testing.assert_array_equal(s.status, p.status[[2, 0]])
    m = p.subset(np.array([False, True, False]))
    assert m.R == 1 and m.params["b1"].tolist() == [-0.6]
    assert make().subset([1]).u is None and make().subset([1]).status is None


def test_to_dict_from_dict_round_trip():
    p = make(k=5, u_max=1.5, meta={"note": "n"})
    p.solve()
    d = p.to_dict(1)
    json.dumps(d)
    assert d["law"] == "dual-projection" and d["k"] == 5 and d["cost"] == p.cost_ref and d["dcost"] == p.dcost_ref
    assert d["d2cost"] == p.d2cost_ref and d["param_names"] == list(NAMES) and d["bound_names"] == ["u_c", "u_l"]
    assert d["params"]["b1"] == [-0.6] and d["quintic"] == [p.quintic[1].tolist()] and d["u_max"] == 1.5
    assert d["bounds"] == [[p.bounds[0][1]], [p.bounds[1][1]]] and d["u"] == [p.u[1]]
    assert d["status"] == ["converged"] and d["meta"] == {"note": "n"}
    full = p.to_dict()
    assert full["params"]["lam"] == [0.5, 1.0, 0.3] and len(full["quintic"]) == 3
    assert make().to_dict()["u"] is None and make().to_dict()["status"] is None
    back = StepProblem.from_dict(d)
    assert back.law == p.law and back.k == 5 and back.u_max == 1.5 and back.meta == {"note": "n"}
    assert back.cost_ref == p.cost_ref and back.dcost_ref == p.dcost_ref and back.d2cost_ref == p.d2cost_ref
    assert back.param_names == NAMES and back.bound_names == ("u_c", "u_l")
    np.testing.assert_array_equal(back.quintic, p.quintic[[1]])
    np.testing.assert_array_equal(back.bounds[0], p.bounds[0][[1]])
    back.solve()
    assert back.u[0] == p.u[1]
    # defaults of an older or hand-written file
    d2 = {k: v for k, v in d.items() if k not in ("bound_names", "k", "u_max", "meta", "d2cost")}
    b2 = StepProblem.from_dict(d2)
    assert b2.bound_names == ("lo", "hi") and b2.k == -1 and b2.u_max is None and b2.meta == {}
    assert b2.d2cost_ref is None


def test_row_dicts_are_to_dict_of_each_row():
    """The batched rows equal to_dict(r) row by row: solved, unsolved, with non-finite values, in any order."""
    p = make(k=5, u_max=1.5, meta={"note": "n"})
    assert p.row_dicts([2, 0]) == [p.to_dict(2), p.to_dict(0)] and p.row_dicts([]) == []
    p.solve()
    p.u[1], p.params["lam"][2], p.quintic[0, 3] = np.inf, np.nan, -np.inf
    assert p.row_dicts(np.array([1, 2, 0])) == [p.to_dict(1), p.to_dict(2), p.to_dict(0)]
    assert p.row_dicts([1])[0]["u"] == ["inf"] and p.row_dicts([2])[0]["params"]["lam"] == [None]
    json.dumps(p.row_dicts([0, 1, 2]))


@pytest.mark.parametrize("mutate, field, text", [
    (lambda d: d.pop("law"), "problem.law", "missing"),
    (lambda d: d.pop("cost"), "problem.cost", "missing"),
    (lambda d: d.pop("dcost"), "problem.dcost", "missing"),
    (lambda d: d.pop("param_names"), "problem.param_names", "missing"),
    (lambda d: d.pop("params"), "problem.params", "missing"),
    (lambda d: d.pop("quintic"), "problem.quintic", "missing"),
    (lambda d: d.pop("bounds"), "problem.bounds", "missing"),
    (lambda d: d.update(cost="builtins:eval"), "problem.cost", "must name"),
    (lambda d: d.update(dcost="os:system"), "problem.dcost", "must name"),
    (lambda d: d.update(d2cost="os:system"), "problem.d2cost", "must name"),
    (lambda d: d.update(params=[1, 2]), "problem.params", "must be an object"),
    (lambda d: d["params"].pop("lam"), "problem.params", "missing parameters ['lam']"),
    (lambda d: d["params"].update(lam=[float("nan")]), "problem.params.lam", "finite"),
    (lambda d: d.update(k="x"), "problem", "malformed problem"),
    (lambda d: d.update(quintic=[["a"]]), "problem", "malformed problem"),
])
def test_from_dict_refuses(mutate, field, text):
    d = make().to_dict(0)
    mutate(d)
    with pytest.raises(ConfigError) as ei:
        StepProblem.from_dict(d)
    assert ei.value.field == field and text in str(ei.value)


def test_from_dict_of_a_non_object():
    with pytest.raises(ConfigError) as ei:
        StepProblem.from_dict([])
    assert ei.value.field == "problem" and "must be a JSON object, got list" in str(ei.value)


def test_scalar_problem():
    p = make(u_max=3.0)
    sp = p.scalar_problem(2)
    args = [PAR[n][2] for n in NAMES]
    assert sp["V"](0.25) == pytest.approx(V314(0.25, *args), rel=1e-13) and isinstance(sp["V"](0.25), float)
    assert sp["dV"](0.25) == pytest.approx(float(p.dV(np.full(3, 0.25))[2]), rel=1e-13)
    assert isinstance(sp["dV"](0.25), float)
    assert sp["bounds"] == (float(p.bounds[0][2]), float(p.bounds[1][2]))
    assert sp["params"] == {n: PAR[n][2] for n in NAMES} and sp["u_max"] == 3.0


def test_events_field_by_field():
    lo, hi = make().bounds
    p = make(bounds=(np.array([5.0, lo[1], 5.0]), np.array([6.0, hi[1], 6.0])), k=11, meta={"m": 1}, u_max=4.0)
    assert p.events() == []  # not solved
    p.solve()
    ev = p.events()
    assert [e.run for e in ev] == [0, 2] and {e.kind for e in ev} == {"bracket-invalid"}
    assert p.events(np.array([False, True, True]))[0].run == 2
    assert p.events(np.array([False, True, False])) == []
    assert [e.run for e in p.events(np.array([0, 1, 1]))] == [2]  # a 0/1 mask reads as booleans
    e = ev[1]
    assert e.k == 11 and e.message == "dual-projection: " + pm._EVENT_TEXT["bracket-invalid"]
    d = e.data
    assert d == p.to_dict(2)
    rebuilt = StepProblem.from_dict(d)
    rebuilt.solve()
    assert rebuilt.u[0] == p.u[2] and rebuilt.status[0] == p.status[2]
    # non-finite entries are written as JSON does it (nan -> None, inf -> "inf")
    p.params["alpha"][0] = np.nan
    p.quintic[0, 0] = np.inf
    p.u[0] = -np.inf
    p.bounds[0][0] = np.nan
    d0 = p.events()[0].data
    assert d0["params"]["alpha"] == [None] and d0["quintic"][0][0] == "inf" and d0["u"] == ["-inf"]
    assert d0["bounds"][0] == [None] and d0["params"]["b1"] == [1.0]
    json.dumps(d0)


def test_events_without_u_and_each_status_text():
    p = make()
    p.status = np.array([solver.MAX_ITERATIONS, solver.CONVERGED, solver.NON_FINITE], np.int8)
    ev = p.events()
    assert [(e.run, e.kind) for e in ev] == [(0, "max-iterations"), (2, "non-finite")]
    assert ev[0].data["u"] is None and ev[0].message.endswith(pm._EVENT_TEXT["max-iterations"])
    assert set(pm._EVENT_TEXT) == {"bracket-invalid", "bracket-roundoff", "max-iterations", "non-finite", "overridden"}


def test_quadratic_cost_family():
    u, q2, q1, q0 = np.array([0.5, -2.0]), np.array([2.0, 1.0]), np.array([3.0, -1.0]), np.array([1.0, 4.0])
    np.testing.assert_allclose(pm.quadratic_cost(u, q2, q1, q0), q2 * u**2 + q1 * u + q0)
    np.testing.assert_allclose(pm.quadratic_dcost(u, q2, q1, q0), 2 * q2 * u + q1)
    np.testing.assert_allclose(pm.quadratic_d2cost(u, q2, q1, q0), 2 * q2)
    # the zero terms that only broadcast stay zero where q0 (or u + q1 + q0) is 0
    z = np.array([0.0])
    assert pm.quadratic_dcost(np.array([1.0]), np.array([2.0]), np.array([3.0]), z).tolist() == [7.0]
    assert pm.quadratic_d2cost(np.array([1.0]), np.array([2.0]), np.array([-1.0]), z).tolist() == [4.0]


def test_quadratic_problem():
    p = pm.quadratic_problem("goodwin", 3, np.array([2.0, -1.0]), np.array([1.0, 4.0]), 0.5, np.array([-0.25, 1.0]),
                             meta={"a": 1}, u_max=2)
    assert p.law == "goodwin" and p.k == 3 and p.u_max == 2.0 and isinstance(p.u_max, float) and p.meta == {"a": 1}
    assert p.cost_ref == "dualopt.problem:quadratic_cost" and p.dcost_ref == "dualopt.problem:quadratic_dcost"
    assert p.d2cost_ref == "dualopt.problem:quadratic_d2cost" and p.param_names == ("q2", "q1", "q0")
    assert p.params["q0"].tolist() == [0.5, 0.5] and p.params["q2"].tolist() == [2.0, -1.0]
    np.testing.assert_array_equal(p.quintic, [[0, 0, 0, 0, 4.0, 1.0], [0, 0, 0, 0, -2.0, 4.0]])
    assert p.bounds[0].tolist() == [-0.25, 1.0] and p.bounds[1].tolist() == [-0.25, 1.0]
    assert p.bound_names == ("closed_form", "closed_form")
    assert p.u.tolist() == [-0.25, 1.0] and p.status.tolist() == [0, 0] and p.status.dtype == np.int8
    assert p.V(np.array([1.0, 1.0])).tolist() == [3.5, 3.5] and p.d2V(np.zeros(2)).tolist() == [4.0, -2.0]
    p.bounds[0][0] = 7.0
    assert p.u[0] == -0.25  # the bounds and u are separate copies
    i = pm.quadratic_problem("x", 1, 1, 2, 3, np.array([1, 2]))
    assert i.u.dtype == float and i.bounds[0].dtype == float and i.params["q2"].dtype == float
    q = pm.quadratic_problem("x", 1, 1.0, 0.0, 0.0, np.zeros(2), status=solver.OVERRIDDEN)
    assert q.status.tolist() == [5, 5] and q.status.dtype == np.int8 and q.u_max is None and q.meta == {}


@pytest.mark.parametrize("q2, q1, u_free, umax, want, end", [
    (1.0, 0.0, 3.0, 1.0, 1.0, False), (1.0, 0.0, 0.5, None, 0.5, False), (-1.0, 1.0, 0.5, 2.0, -2.0, True),
    (-1.0, 1.0, 0.5, None, 0.5, False),
])
def test_quadratic_minimiser(q2, q1, u_free, umax, want, end):
    u, at_end = pm.quadratic_minimiser(np.array([q2]), np.array([q1]), 0.0, np.array([u_free]), umax)
    assert u.tolist() == [want] and at_end.tolist() == [end] and u.dtype == float and at_end.dtype == bool
    u, at_end = pm.quadratic_minimiser(q2, q1, 0.0, np.array([u_free, u_free]), umax)
    assert u.shape == (2,) and at_end.shape == (2,)


# ------------------------------------------------------------------ inputs read as real floats, no warnings
def test_u_is_read_as_real_floats_before_the_cost_sees_it():
    # a list of complex numbers is refused where u is read (np.asarray(u, float)), for a generated cost and
    # for the quadratic family alike: the cost never sees a complex u (whose real part would differ)
    for p in (make(), pm.quadratic_problem("x", 1, 1.0, 2.0, 3.0, np.zeros(3))):
        for f in (p.V, p.dV):
            with pytest.raises(TypeError):
                f([1j, 2.0, 3.0])
    # integers give the floats' values, also where the square of an int64 would overflow
    p = make()
    big = 2**33
    np.testing.assert_array_equal(p.V(np.full(3, big)), p.V(np.full(3, float(big))))


def test_evaluations_raise_no_floating_point_warning():
    # lam / (M + u^2) at M = -u^2 divides by zero: inf, silently (np.errstate around the call)
    par = dict(PAR, M=[-1.0, -1.0, -1.0])
    p = make(params=par, bounds=(np.zeros(3), np.ones(3)))
    with np.errstate(all="raise"), warnings.catch_warnings():
        warnings.simplefilter("error")
        v = p.V(np.ones(3))
    assert np.isinf(v).all()


def test_quadratic_problem_at_the_float_limit_raises_no_warning():
    with np.errstate(all="raise"), warnings.catch_warnings():
        warnings.simplefilter("error")
        p = pm.quadratic_problem("x", 1, 1e308, 0.0, 0.0, np.zeros(2))
    assert p.quintic[:, 4].tolist() == [np.inf, np.inf] and p.params["q2"].tolist() == [1e308, 1e308]


def test_quadratic_minimiser_reads_real_floats():
    with pytest.raises(TypeError):  # u_free read with np.asarray(u_free, float)
        pm.quadratic_minimiser(np.ones(1), np.ones(1), 0.0, [2 + 1j], 1.0)
    for q2, q1 in (([1j], np.ones(1)), (np.ones(1), [1j])):
        with pytest.raises(TypeError):  # q2 and q1 too
            pm.quadratic_minimiser(q2, q1, 0.0, np.array([0.5]), 1.0)


def test_solve_passes_xtol_rtol_and_maxiter():
    p = make()
    p.solve("bisect")
    for kw in ({"xtol": 1e-2, "rtol": 0.0}, {"xtol": 0.0, "rtol": 1e-2}):
        q = make()
        q.solve("bisect", **kw)
        direct = solver.solve_bracketed(q.dV, q.bounds[0], q.bounds[1], method="bisect", d2cost=q.d2V, cost=q.V,
                                        coeffs=q.quintic, **kw)
        np.testing.assert_array_equal(q.u, direct.root)
        assert np.abs(q.u - p.u).max() > 1e-6  # the coarse tolerance was used, not the default
    # the default maxiter is 200: with no tolerance, bisection stops there
    q = make()
    res = q.solve("bisect", xtol=0.0, rtol=0.0)
    assert res.iterations.tolist() == [200, 200, 200] and (q.status == solver.MAX_ITERATIONS).all()


def test_subset_keeps_other_bound_names():
    p = pm.quadratic_problem("x", 1, np.ones(3), np.zeros(3), 0.0, np.arange(3.0))
    assert p.subset([1, 2]).bound_names == ("closed_form", "closed_form")


def test_from_dict_messages_word_for_word():
    d = make().to_dict(0)
    d.pop("law")
    with pytest.raises(ConfigError) as ei:
        StepProblem.from_dict(d)
    assert str(ei.value) == "problem.law: missing"
    d = make().to_dict(0)
    d["params"] = [1, 2]
    with pytest.raises(ConfigError) as ei:
        StepProblem.from_dict(d)
    assert str(ei.value) == "problem.params: must be an object of name -> values"


@pytest.mark.parametrize("key", ["cost", "dcost", "d2cost"])
def test_from_dict_names_the_reference_that_does_not_resolve(key):
    for ref in (f"dualopt._generated.no_such_module:{key}", "dualopt._generated.dual_projection:no_such"):
        d = make().to_dict(0)
        d[key] = ref
        with pytest.raises(ConfigError) as ei:
            StepProblem.from_dict(d)
        assert ei.value.field == f"problem.{key}"


@pytest.mark.parametrize("key", ["quintic", "bounds"])
def test_from_dict_refuses_complex_arrays(key):
    d = make().to_dict(0)
    d[key] = [[complex(x) for x in row] for row in d[key]]
    with pytest.raises(ConfigError) as ei:
        StepProblem.from_dict(d)
    assert ei.value.field == "problem" and "malformed problem" in str(ei.value)


@pytest.mark.parametrize("which", [0, 1, 2])
def test_quadratic_problem_reads_real_floats(which):
    q = [1.0, 0.0, 0.0]
    q[which] = [1j]  # refused where q2, q1, q0 are read (np.asarray(x, float)), not cast later with a warning
    with pytest.raises(TypeError):
        pm.quadratic_problem("x", 1, *q, np.zeros(1))
