"""Generated code in dualopt/_generated/ against sympy and against numerics."""

from __future__ import annotations

import importlib
import warnings

import numpy as np
import pytest
import sympy
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize, minimize_scalar

from derive.golden import RANGES, draw_inputs  # noqa: F401  (one definition; other tests import it from here)
from derive.symbols import plain
from derive.topics import derive_all, derive_python_only

MODULES = {m.name: m for m in derive_all() + derive_python_only()}
FUNCS = [(m.name, f) for m in MODULES.values() for f in m.funcs]


def gen(mod: str):
    return importlib.import_module(f"dualopt._generated.{mod}")


_LAMBDA_CACHE: dict = {}


def reference(modname: str, f):
    """sympy.lambdify of the derived expressions (no cse, no code printer of ours)."""
    key = (modname, f.name)
    if key not in _LAMBDA_CACHE:
        exprs = [plain(sympy.sympify(e)) for e in f.exprs]
        _LAMBDA_CACHE[key] = sympy.lambdify(f.args, exprs, modules="numpy")
    return _LAMBDA_CACHE[key]


def _close(a, b, rtol):
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    scale = 1.0 + np.max(np.abs(b))
    return np.all(np.abs(a - b) <= rtol * np.maximum(np.abs(b), 1e-300) + rtol * 1e-3 * scale)


# --------------------------------------------------------------------------- vs lambdify


@pytest.mark.parametrize("modname,f", FUNCS, ids=[f"{m}.{f.name}" for m, f in FUNCS])
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1))
def test_generated_equals_lambdify(modname, f, seed):
    rng = np.random.default_rng(seed)
    names = [a.name for a in f.args]
    x = draw_inputs(rng, names, 16)
    if f.name.startswith(("plant_model", "padilla")):
        x["lam"] = x["lam"] / 3.0  # (3.4), (5.9): 0 <= lam <= 1
    got = getattr(gen(modname), f.name)(*[x[n] for n in names])
    want = reference(modname, f)(*[x[n] for n in names])
    if f.kind == "poly":
        want = np.stack([np.broadcast_to(w, (16,)) for w in want], axis=-1)
        assert got.shape == (16, len(f.exprs))
    elif f.kind == "tuple":
        assert isinstance(got, tuple) and len(got) == len(f.exprs)
    else:
        want = want[0]
        assert got.shape == (16,)
    for g, w in zip(np.atleast_1d(got) if f.kind != "tuple" else got,
                    np.atleast_1d(want) if f.kind != "tuple" else want):
        assert _close(g, np.broadcast_to(w, np.shape(g)), 1e-12), (modname, f.name)


@given(
    u=st.floats(-5, 5), b1=st.floats(0.05, 3), fe=st.floats(-5, 5),
    alpha=st.floats(0.0, 2), lam=st.floats(0, 3), M=st.floats(1, 10),
)
@settings(max_examples=60, deadline=None)
def test_projection_scalar_hypothesis(u, b1, fe, alpha, lam, M):
    f = MODULES["dual_projection"].funcs
    dp = gen("dual_projection")
    for fn in f:
        if fn.name in ("cost", "dcost", "d2cost"):
            got = getattr(dp, fn.name)(u, b1, fe, alpha, lam, M)
            want = reference("dual_projection", fn)(u, b1, fe, alpha, lam, M)[0]
            assert got.shape == ()
            assert _close(got, want, 1e-12)


def test_broadcasting_and_shapes():
    dp = gen("dual_projection")
    R = 5
    b1 = np.linspace(0.5, 1.5, R)
    q = dp.quintic(b1, 0.3, 0.1, 1.0, 2.0)
    assert q.shape == (R, 6) and q.dtype == np.float64
    uc, ul = dp.bounds(b1, 0.3, 0.1, 1.0, 2.0)
    assert uc.shape == ul.shape == (R,)
    u = np.linspace(-1, 1, 7)[:, None]
    assert dp.cost(u, b1, 0.3, 0.1, 1.0, 2.0).shape == (7, R)
    assert gen("dual_ls").quintic(1.0, 0.3, 0.1, 1.0, 2.0, 0.1, 0.5).shape == (6,)
    assert gen("dual_minmax").crossing_poly(b1, 0.3, 0.1, 1.0, 2.0).shape == (R, 5)
    assert np.asarray(gen("closed_forms").one_step_ahead(2.0, 1.0)).shape == ()
    # integer input still gives float output
    assert dp.cost(1, 1, 1, 0, 0, 1).dtype == np.float64


# --------------------------------------------------------------------------- quintics

POLYS = {
    # module: (poly function, args of poly, derivative function (or residual), cost)
    "dual_projection": ("quintic", "dcost", "cost"),
    "dual_ls": ("quintic", "dcost", "cost"),
    "dual_gain": ("quintic", "dcost", "cost"),
    "dual_pole_placement": ("quintic", "dcost", "cost"),
}


def _poly_args(modname: str):
    f = next(fn for fn in MODULES[modname].funcs if fn.kind == "poly")
    return [a.name for a in f.args]


def _real_roots(c):
    r = np.roots(c)
    return r[np.abs(r.imag) <= 1e-7 * (1 + np.abs(r.real))].real


@pytest.mark.parametrize("modname", sorted(POLYS))
def test_quintic_roots_are_stationary_and_global(modname):
    polyf, dname, cname = POLYS[modname]
    m = gen(modname)
    rng = np.random.default_rng(7)
    names = _poly_args(modname)
    for _ in range(200):
        x = {k: float(v[0]) for k, v in draw_inputs(rng, names, 1).items()}
        args = [x[n] for n in names]
        c = getattr(m, polyf)(*args)
        roots = _real_roots(c)
        assert roots.size >= 1  # odd degree
        for r in roots:
            d = getattr(m, dname)(r, *args)
            # scale: size of the terms of dV/du at r
            scale = 1 + abs(r) * (abs(c).sum()) + abs(getattr(m, cname)(r, *args))
            assert abs(d) <= 1e-7 * scale, (modname, x, r, d)
        span = 3 * (1 + np.max(np.abs(roots)))
        grid = np.linspace(-span, span, 40001)
        Vg = getattr(m, cname)(grid, *args)
        Vr = getattr(m, cname)(roots, *args).min()
        assert Vr <= Vg.min() + 1e-9 * (1 + abs(Vg.min())), (modname, x)


def test_minmax_crossings():
    m = gen("dual_minmax")
    rng = np.random.default_rng(3)
    names = ["b1", "free_err", "alpha", "lam", "M"]
    for _ in range(200):
        x = [float(v[0]) for v in draw_inputs(rng, names, 1).values()]
        for r in _real_roots(m.crossing_poly(*x)):
            vc, v1 = m.vc(r, *x), m.v1(r, *x)
            assert abs(vc - v1) <= 1e-7 * (1 + vc + v1)


# --------------------------------------------------------------------------- bounds


@pytest.mark.parametrize("modname", ["dual_projection", "dual_pole_placement"])
def test_bracket_contains_minimiser(modname):
    m = gen(modname)
    rng = np.random.default_rng(11)
    names = _poly_args(modname)
    n = 2000
    x = draw_inputs(rng, names, n)
    args = [x[k] for k in names]
    lo_hi = m.bounds(*args)
    a, b = lo_hi
    fa = m.dcost(a, *args)
    fb = m.dcost(b, *args)
    assert np.all(fa * fb <= 0)
    for i in range(0, n, 20):
        ai = [v[i] for v in args]
        lo, hi = sorted((a[i], b[i]))
        span = 3 * (1 + abs(a[i]) + abs(b[i]))
        grid = np.linspace(-span, span, 60001)
        ug = grid[np.argmin(m.cost(grid, *ai))]
        h = grid[1] - grid[0]
        assert lo - 2 * h <= ug <= hi + 2 * h, (modname, ai, lo, hi, ug)


def test_ls_bracket_sign_change():
    m = gen("dual_ls")
    rng = np.random.default_rng(5)
    names = _poly_args("dual_ls")
    x = draw_inputs(rng, names, 5000)
    # keep P positive definite: Pbc_z**2 < P_bb (1 + zPccz) for some z
    args = [x[k] for k in names]
    u_pol, u_zero = m.bounds(*args)
    fa, fb = m.dcost(u_pol, *args), m.dcost(u_zero, *args)
    assert np.all(fa * fb <= 1e-12 * (1 + np.abs(fa) + np.abs(fb)))


def test_alpha_zero_bounds_no_warning():
    dp = gen("dual_projection")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        uc, ul = dp.bounds([1.0, 1.0, 1.0], [1.0, -1.0, 1.0], 0.0, [1.0, 1.0, 0.0], 2.0)
        _, uz = gen("dual_ls").bounds(1.0, [1.0, -1.0], 0.0, [1.0, 0.0], 2.0, 0.1, 0.5)
        _, ul6 = gen("dual_pole_placement").bounds(1.0, 1.0, 0.0, 1.0, 2.0)
        # free_err = 0 with alpha = 0: u_c = 0 and u_l = 0, not 0 * inf = nan
        uc0, ul0 = dp.bounds(1.0, 0.0, 0.0, 1.0, 2.0)
        up0, uz0 = gen("dual_ls").bounds(1.0, 0.0, 0.0, 1.0, 2.0, 0.0, 0.5)
    np.testing.assert_array_equal(uc, [-1.0, 1.0, -1.0])
    np.testing.assert_array_equal(ul, [-np.inf, np.inf, 0.0])
    assert uz[0] == -np.inf and np.isfinite(uz[1]) and uz[1] == -0.1 / 2.0
    assert ul6 == -np.inf
    assert uc0 == 0 and ul0 == 0
    assert up0 == 0 and uz0 == 0


def test_projection_bounds_match_learning_root():
    dp = gen("dual_projection")
    b1, fe, a, lam, M = 1.0, -2.0, 0.1, 5.0, 1.5
    uc, ul = dp.bounds(b1, fe, a, lam, M)
    assert uc == 2.0
    assert np.isclose(ul, np.sqrt(np.sqrt(lam / a) - M))
    # u_l is stationary for V_1 = alpha u^2 + lam/(M+u^2)
    assert np.isclose(2 * a * ul - 2 * lam * ul / (M + ul**2) ** 2, 0.0, atol=1e-12)


# --------------------------------------------------------------------------- closed forms
# Costs are written here in plain numpy, independently of the sympy derivation.


def _hPh(u, P_bb, g, c):
    return P_bb * u**2 + 2 * g * u + c


COSTS = {
    "weighted_one_step": (
        ("b1", "free_err", "alpha"), lambda u, b1, e, a: (b1 * u + e) ** 2 + a * u**2
    ),
    "one_step_ahead": (("b1", "free_err"), lambda u, b1, e: (b1 * u + e) ** 2),
    "cautious": (
        ("b1", "free_err", "P_bb", "Pbc_z"),
        lambda u, b1, e, P, g: (b1 * u + e) ** 2 + _hPh(u, P, g, 0.0),
    ),
    "goodwin": (
        ("b1", "free_err", "alpha", "lam", "P_bb", "Pbc_z"),
        lambda u, b1, e, a, lam, P, g: (b1 * u + e) ** 2 + a * u**2 - lam * (1 + _hPh(u, P, g, 0)),
    ),
    "padilla": (
        ("b1", "free_err", "lam", "P_bb", "Pbc_z"),
        lambda u, b1, e, lam, P, g: (b1 * u + e) ** 2 + (1 - lam) * _hPh(u, P, g, 0),
    ),
}


@pytest.mark.parametrize("name", sorted(COSTS))
def test_closed_form_is_numeric_minimiser(name):
    cf = gen("closed_forms")
    names, V = COSTS[name]
    rng = np.random.default_rng(13)
    checked = 0
    for _ in range(300):
        x = {k: float(v[0]) for k, v in draw_inputs(rng, names, 1).items()}
        if "lam" in x and name == "padilla":
            x["lam"] = x["lam"] / 3.0  # (5.9): 0 < lam < 1
        args = [x[k] for k in names]
        # curvature from a central difference of the numpy cost
        c2 = V(1.0, *args) - 2 * V(0.0, *args) + V(-1.0, *args)
        if c2 <= 1e-3:
            continue
        ustar = float(getattr(cf, name)(*args))
        res = minimize_scalar(lambda t: V(t, *args), bracket=(-1.0, 1.0), tol=1e-12)
        assert abs(ustar - res.x) <= 1e-5 * (1 + abs(ustar)), (name, x)
        checked += 1
    assert checked > 100


def test_goodwin_curvature_sign():
    cf = gen("closed_forms")
    b1, a, lam, P = 0.5, 0.0, 1.0, 1.0
    assert cf.goodwin_curvature(b1, a, lam, P) == pytest.approx(0.25 - 1.0)
    q2, _, _ = cf.goodwin_quadratic(b1, 0.3, a, lam, P, 0.1, 0.2)
    assert q2 == pytest.approx(cf.goodwin_curvature(b1, a, lam, P))


@pytest.mark.parametrize(
    "qname,cname,names",
    [
        ("weighted_one_step_quadratic", "weighted_one_step", ("b1", "free_err", "alpha")),
        ("cautious_quadratic", "cautious", ("b1", "free_err", "P_bb", "Pbc_z", "zPccz")),
        ("goodwin_quadratic", "goodwin",
         ("b1", "free_err", "alpha", "lam", "P_bb", "Pbc_z", "zPccz")),
        ("padilla_quadratic", "padilla", ("b1", "free_err", "lam", "P_bb", "Pbc_z", "zPccz")),
    ],
)
def test_quadratic_forms_equal_costs(qname, cname, names):
    cf = gen("closed_forms")
    rng = np.random.default_rng(17)
    x = draw_inputs(rng, names + ("u",), 500)
    q2, q1, q0 = getattr(cf, qname)(*[x[k] for k in names])
    u = x["u"]
    b1, e = x["b1"], x["free_err"]
    base = (b1 * u + e) ** 2
    hPh = lambda: _hPh(u, x["P_bb"], x["Pbc_z"], x["zPccz"])  # noqa: E731
    V = {
        "weighted_one_step": lambda: base + x["alpha"] * u**2,
        "cautious": lambda: base + hPh(),
        "goodwin": lambda: base + x["alpha"] * u**2 - x["lam"] * (1 + hPh()),
        "padilla": lambda: base + (1 - x["lam"]) * hPh(),
    }[cname]()
    np.testing.assert_allclose(q2 * u**2 + q1 * u + q0, V, rtol=1e-12, atol=1e-12)


def test_plant_model_is_numeric_minimiser():
    cf = gen("closed_forms")
    rng = np.random.default_rng(19)
    for _ in range(100):
        b1p, b1m = rng.uniform(0.2, 2, 2) * rng.choice([-1, 1], 2)
        czp, czm, yr = rng.uniform(-2, 2, 3)
        a = rng.uniform(0.05, 1)
        lam = rng.uniform(0, 1)

        def V(x, b1p=b1p, b1m=b1m):
            yp = b1p * x[0] + czp
            ym = b1m * x[1] + czm
            return (lam * ((yp - yr) ** 2 + (ym - yr) ** 2) + (1 - lam) * (yp - ym) ** 2
                    + a * (x[0] ** 2 + x[1] ** 2))

        res = minimize(V, np.zeros(2), method="BFGS", options={"gtol": 1e-12})
        up, um = cf.plant_model_general(b1p, b1m, czp, czm, yr, a, lam)
        np.testing.assert_allclose([up, um], res.x, atol=1e-5 * (1 + np.abs(res.x).max()))
        if _ == 0:
            continue
        res2 = minimize(lambda x: V(x, b1p, b1p), np.zeros(2), method="BFGS",
                        options={"gtol": 1e-12})
        np.testing.assert_allclose(cf.plant_model(b1p, czp, czm, yr, a, lam), res2.x,
                                   atol=1e-5 * (1 + np.abs(res2.x).max()))


def test_wittenmark_against_matrix_rls_update():
    """P_bb(k) of (5.8) equals the b1 entry of the full RLS update of a random P."""
    cf = gen("closed_forms")
    rng = np.random.default_rng(23)
    n, m_ = 2, 2
    p = n + m_
    for _ in range(50):
        A = rng.normal(size=(p, p))
        P = A @ A.T + 0.1 * np.eye(p)
        z = rng.normal(size=p - 1)
        u = rng.normal()
        h = np.insert(z, n, u)
        P_next = P - np.outer(P @ h, h @ P) / (1 + h @ P @ h)  # (5.2) / ch. 5 update
        others = [i for i in range(p) if i != n]
        P_bb = P[n, n]
        g = P[n, others] @ z
        c = z @ P[np.ix_(others, others)] @ z
        assert np.isclose(cf.wittenmark_P_next(u, P_bb, g, c), P_next[n, n], rtol=1e-12)
        # and P(k)^-1 = P^-1 + h h' (5.2)
        np.testing.assert_allclose(np.linalg.inv(P_next), np.linalg.inv(P) + np.outer(h, h),
                                   rtol=1e-8, atol=1e-8)
        b1, e, a, lam = 0.7, 0.4, 0.1, 2.0
        V = lambda t: cf.wittenmark_cost(t, b1, e, a, lam, P_bb, g, c)  # noqa: E731
        d = (V(u + 1e-6) - V(u - 1e-6)) / 2e-6
        assert np.isclose(cf.wittenmark_dcost(u, b1, e, a, lam, P_bb, g, c), d,
                          rtol=1e-5, atol=1e-6)


def test_taylor_coefficients_and_law():
    tl = gen("dual_taylor")
    cf = gen("closed_forms")
    rng = np.random.default_rng(29)
    for _ in range(100):
        b1 = rng.uniform(0.2, 2) * rng.choice([-1, 1])
        e, a, lam, M = rng.uniform(-3, 3), rng.uniform(0.01, 1), rng.uniform(0, 2), rng.uniform(1, 5)
        uc = float(cf.weighted_one_step(b1, e, a))
        f = lambda t: 1 / (M + t**2)  # noqa: E731
        D, E, F = tl.coefficients(b1, e, a, lam, M)
        hh = 1e-4
        assert np.isclose(D, f(uc), rtol=1e-13)
        assert np.isclose(2 * E, (f(uc + hh) - f(uc - hh)) / (2 * hh), rtol=1e-6, atol=1e-9)
        assert np.isclose(2 * F, (f(uc + hh) - 2 * f(uc) + f(uc - hh)) / hh**2,
                          rtol=1e-4, atol=1e-6)
        q2, q1, q0 = tl.quadratic(b1, e, a, lam, M)
        np.testing.assert_allclose(cf.taylor_quadratic(b1, e, a, lam, M), (q2, q1, q0))
        # the approximate cost touches V to second order at u_c
        Vt = lambda t: q2 * t**2 + q1 * t + q0  # noqa: E731
        V = lambda t: (b1 * t + e) ** 2 + a * t**2 + lam * f(t)  # noqa: E731
        assert np.isclose(Vt(uc), V(uc), rtol=1e-12)
        assert np.isclose(Vt(uc + 1e-3) - V(uc + 1e-3), 0, atol=1e-7 * (1 + lam))
        if q2 > 1e-3:
            u = float(tl.law(b1, e, a, lam, M))
            res = minimize_scalar(Vt, bracket=(uc - 1, uc + 1), tol=1e-12)
            assert abs(u - res.x) <= 1e-5 * (1 + abs(u))


def test_pole_placement_cost_derivative():
    pp = gen("dual_pole_placement")
    u = np.linspace(-3, 3, 13)
    args = (1.2, -0.4, 0.1, 2.0, 1.5)
    np.testing.assert_allclose(pp.dcost(u, *args), pp.stationarity(u, *args), rtol=1e-14)
    d = (pp.cost(u + 1e-6, *args) - pp.cost(u - 1e-6, *args)) / 2e-6
    np.testing.assert_allclose(pp.dcost(u, *args), d, rtol=1e-6, atol=1e-7)


def test_two_step_horizon_derivatives_are_derivatives_of_the_cost():
    """dual_horizon.grad2 / hess2 against central differences of the generated cost2 (and grad2)."""
    dh = gen("dual_horizon")
    rng = np.random.default_rng(5)
    names = [a.name for a in MODULES["dual_horizon"].funcs[0].args]
    x = draw_inputs(rng, names, 32)
    args = [x[n] for n in names]
    h = 1e-5
    for i, name in ((0, "u1"), (1, "u2")):
        up, dn = list(args), list(args)
        up[i], dn[i] = args[i] + h, args[i] - h
        fd = (dh.cost2(*up) - dh.cost2(*dn)) / (2 * h)
        assert np.allclose(dh.grad2(*args)[i], fd, rtol=1e-6, atol=1e-6), name
        fd2 = (np.asarray(dh.grad2(*up)) - np.asarray(dh.grad2(*dn))) / (2 * h)
        H11, H12, H22 = dh.hess2(*args)
        want = [(H11, H12), (H12, H22)][i]
        assert np.allclose(fd2, np.asarray(want), rtol=1e-5, atol=1e-5), name
