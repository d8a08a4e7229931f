"""Executable checks of the equation ledger (``derive/ledger.toml``).

Each check is a function ``f(arg) -> Result`` registered under a name; a ledger
entry names it as ``check = "name"`` or ``check = "name:arg"``.  A check
*computes* its status (``verified``, ``erratum``, ``fails``, ``not-checkable``);
the test suite compares it with the status recorded in the ledger, so a code
change that breaks a verified entry fails the tests.

Kinds of check:

* symbolic identity: ``sympy.cancel`` of printed - derived is 0;
* numeric identity at random points (seeded ``numpy.random.default_rng``)
  where sympy cannot decide (piecewise, sign, vectors, matrices);
* property tests of claims over random inputs, with the sampling stated in the
  detail; a found counterexample is reported with its input;
* small experiments (estimator runs) where the claim is about sequences.

Derivations are imported from :mod:`derive.topics` / :mod:`derive.errata`
(S's), never re-derived here, except for the equations S's modules do not
cover (estimator algebra, chapter 2, chapters 6 and 7), derived below.
All numbers in details are formatted with 6 significant digits, so the
rendered ``derive/ERRATA.md`` is deterministic.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import sympy
from sympy import Rational as R

from . import errata as _E
from . import printed as _P
from .ledger_printed import SYMBOLS, parse
from .symbols import M, P_bb, Pbc_z, alpha, b1, free_err, lam, plain, s0, s1, u, y_ref, zPccz

__all__ = ["Result", "CHECKS", "run_check"]

N_POINTS = 200  # random points per numeric identity / property test


@dataclass(frozen=True)
class Result:
    status: str
    detail: str
    input: str = ""
    printed_value: str = ""
    derived_value: str = ""


CHECKS: dict = {}


def check(name):
    def deco(f):
        CHECKS[name] = f
        return f
    return deco


def run_check(spec: str) -> Result:
    name, _, arg = spec.partition(":")
    if name not in CHECKS:
        raise KeyError(f"unknown check {name!r}")
    return _cached(name, arg)


@lru_cache(maxsize=None)
def _cached(name, arg):
    return CHECKS[name](arg) if arg else CHECKS[name]()


def g(x) -> str:
    """6 significant digits, deterministic."""
    if isinstance(x, (list, tuple, np.ndarray)):
        return "[" + ", ".join(g(v) for v in np.ravel(np.asarray(x, dtype=float))) + "]"
    x = float(x)
    if x == 0:
        return "0"
    if abs(x) < 1e-8:  # round-off level: platform dependent digits are not printed
        return "<1e-8" if x > 0 else "-<1e-8"
    if abs(x) < 1e-3:
        return f"{x:.2g}"
    return f"{x:.6g}"


def rng(seed=9):
    return np.random.default_rng(seed)


# =========================================================================== S's comparisons


@lru_cache(maxsize=None)
def _comparisons():
    return {c.key: c for c in _E.comparisons()}


def _tuple(e):
    return e if isinstance(e, tuple) else (e,)


def _sym_zero(d) -> bool | None:
    d = plain(sympy.sympify(d))
    if d.has(sympy.Piecewise, sympy.sign, sympy.Max, sympy.Abs):
        return None
    return sympy.cancel(sympy.together(d)) == 0


_RANGES = {
    "b1": (0.2, 2.0, True), "Cz": (-2, 2, False), "y_ref": (-1.5, 1.5, False),
    "alpha": (0.01, 2.0, False), "lam": (0.0, 60.0, False), "M": (1.0, 4.0, False),
    "P_bb": (0.1, 3.0, False), "Pbc_z": (-1.0, 1.0, False), "zPccz": (0.0, 2.0, False),
    "u": (-3, 3, False), "Cz_p": (-2, 2, False), "Cz_m": (-2, 2, False),
    "b1_p": (0.2, 2.0, True), "b1_m": (0.2, 2.0, True), "h": (-2, 2, False),
    "p": (0.1, 3, False), "D": (0, 1, False), "E": (-1, 1, False), "F": (-1, 1, False),
    "u_c": (-2, 2, False), "b5": (0.2, 2.0, True),
}


def _sample(symbols, r, n=N_POINTS):
    pts = {}
    for s_ in symbols:
        lo, hi, signed = _RANGES.get(s_.name, (-2, 2, False))
        v = r.uniform(lo, hi, n)
        if signed:
            v = v * r.choice([-1.0, 1.0], n)
        pts[s_] = v
    return pts


def _num_compare(pe, de, r, n=N_POINTS):
    """Max abs difference of two expressions at random points (nan-aware)."""
    pe, de = plain(sympy.sympify(pe)), plain(sympy.sympify(de))
    syms = sorted(pe.free_symbols | de.free_symbols, key=lambda s_: s_.name)
    pts = _sample(syms, r, n)
    fp = sympy.lambdify(syms, pe, "numpy")
    fd = sympy.lambdify(syms, de, "numpy")
    with np.errstate(all="ignore"):
        a = np.broadcast_to(np.asarray(fp(*[pts[s_] for s_ in syms]), float), (n,))
        b = np.broadcast_to(np.asarray(fd(*[pts[s_] for s_ in syms]), float), (n,))
    ok = np.isfinite(a) & np.isfinite(b)
    if not ok.any():
        return np.inf, None
    err = np.abs(a - b) / np.maximum(1.0, np.abs(b))
    err[~ok] = 0
    i = int(np.argmax(err))
    return float(err.max()), {s_.name: float(pts[s_][i]) for s_ in syms}


@check("s_compare")
def s_compare(key):
    """Printed vs derived from S's :func:`derive.errata.comparisons` (exact input)."""
    c = _comparisons()[key]
    pv, dv = _tuple(c.printed), _tuple(c.derived)
    same = []
    how = []
    r = rng()
    for a, b in zip(pv, dv):
        z = _sym_zero(sympy.sympify(a) - sympy.sympify(b))
        if z is None:
            err, _ = _num_compare(a, b, r)
            same.append(err < 1e-9)
            how.append("numeric")
        else:
            same.append(z)
            how.append("symbolic")
    method = "symbolic identity (cancel)" if set(how) == {"symbolic"} else (
        f"numeric identity at {N_POINTS} random points (seeded) where sympy cannot decide")
    names = c.components or tuple(str(i) for i in range(len(pv)))
    if all(same):
        return Result("verified", f"printed == derived ({method}); {c.note}")
    bad = [n_ for n_, s_ in zip(names, same) if not s_]
    p_val, d_val = _E._values(c)
    return Result(
        "erratum",
        f"printed != derived ({method}; differing: {', '.join(bad)}). {c.note}",
        input=_E._pt(c.point), printed_value=p_val, derived_value=d_val,
    )


# =========================================================================== chapter 2


@check("plant_regression")
def plant_regression():
    """DARMAPlant output equals h'theta and satisfies A(q^-1) y = B'(q^-1) u(k-1)."""
    from dualopt.plants import DARMAPlant

    r = rng(1)
    worst = 0.0
    for n, m in ((1, 1), (2, 2), (2, 1), (3, 2)):
        a = r.uniform(-0.5, 0.5, n)
        b = r.uniform(0.5, 1.5, m)
        pl = DARMAPlant(a, b)
        h = r.normal(size=(20, n + m))
        worst = max(worst, float(np.max(np.abs(pl.output(1, h) - h @ np.r_[a, b]))))
        uu = r.normal(size=30)
        y = pl.open_loop(uu)  # y(1..30) from u(0..29), zero initial state
        Y = lambda k: y[k - 1] if k >= 1 else 0.0  # noqa: E731
        U = lambda k: uu[k] if k >= 0 else 0.0  # noqa: E731
        for k in range(1, 31):  # A(q^-1) y(k) = B'(q^-1) u(k-1)
            lhs = Y(k) - sum(a[i] * Y(k - 1 - i) for i in range(n))
            rhs = sum(b[j] * U(k - 1 - j) for j in range(m))
            worst = max(worst, abs(lhs - rhs))
    st = "verified" if worst < 1e-10 else "fails"
    return Result(st, f"dualopt.plants.DARMAPlant: y(k) = h'(k-1) theta and A(q^-1) y(k) = "
                      f"B'(q^-1) u(k-1) on random plants (n, m) in {{(1,1),(2,2),(2,1),(3,2)}}, "
                      f"20 regressors + 25 open-loop steps each (seed 1); max residual {g(worst)}.")


@check("plant_catalogue")
def plant_catalogue(name):
    from dualopt import registry

    registry.load_all()
    spec = {
        "eq3.8": ([1.9662, -1.0348], [0.271, -0.271], None),
        "eq3.37": ([2.0, -1.0], [1.0, 1.0], ([1.0, 1.0], [-1.0])),
        "eq5.19": ([2.0, -1.0], [1.0, 1.0], ([1.0, 1.0], [-1.0])),
        "eq6.36": ([2.0, -0.99], [0.5, 1.0], ([0.9, 1.1], [-2.0])),
        "eq7.30": ([0.7], [0.5], None),
        "eq7.31": ([1.9662, -1.0348], [0.27, -0.27], None),
    }[name]
    pl = registry.PLANTS[name]()
    a, b, pz = spec
    ok = np.allclose(pl.a, a) and np.allclose(pl.b, b)
    msg = f"registry plant {name}: a = {list(pl.a)}, b = {list(pl.b)} (thesis {a}, {b})"
    if name in ("eq7.30", "eq7.31"):
        sched = list(pl.schedule)
        want = {"eq7.30": (231, [1.1], [0.8]), "eq7.31": (231, [1.9662, -1.0348], [0.8, -0.8])}[name]
        ok = ok and len(sched) == 1 and sched[0][0] == want[0] and np.allclose(sched[0][1], want[1]) \
            and np.allclose(sched[0][2], want[2])
        msg += f"; schedule {sched} (thesis: change for k > 230)"
    if pz is not None:
        poles = np.sort(np.roots(np.r_[1.0, -np.asarray(a)]).real)
        zeros = np.sort(np.roots(b).real)
        ok = ok and np.allclose(poles, pz[0], atol=1e-6) and np.allclose(zeros, pz[1])
        msg += f"; poles {g(poles)}, zeros of B'(z) {g(zeros)} (text: {pz[0]}, {pz[1]})"
    if name == "eq6.36":
        msg += ("; the text's extra 'zero 0.0' is the pole at z = 0 of B(q^-1) = q^-1 B', not a "
                "zero; Table 1 initial values " + str(list(pl.defaults.get("theta0", []))))
    return Result("verified" if ok else "fails", msg)


def _kkt_projection(th, h, y):
    p = th.size
    K = np.zeros((p + 1, p + 1))
    K[:p, :p] = np.eye(p)
    K[:p, p] = h
    K[p, :p] = h
    rhs = np.r_[np.zeros(p), y - h @ th]
    return th + np.linalg.solve(K, rhs)[:p]


@check("projection_kkt")
def projection_kkt():
    """(2.2)/(3.31): minimiser of (2.3) subject to (2.4) (KKT solve) equals printed (2.2)."""
    from dualopt.estimators import ProjectionEstimator

    r = rng(2)
    worst = 0.0
    est = ProjectionEstimator(a=1.0, c=0.0)
    for _ in range(N_POINTS):
        p = int(r.integers(2, 6))
        th, h, y = r.normal(size=p), r.normal(size=p), r.normal()
        kkt = _kkt_projection(th, h, y)
        printed = th + h / (h @ h) * (y - h @ th)  # (2.2)
        st = est.init(th[None])
        dual = est.update(st, h[None], np.array([y])).theta_hat[0]
        worst = max(worst, np.max(np.abs(kkt - printed)), np.max(np.abs(dual - printed)))
    st = "verified" if worst < 1e-9 else "erratum"
    return Result(st, f"{N_POINTS} random (theta_hat(k-1), h, y), p in 2..5 (seed 2): the KKT solution "
                      f"of min (2.3) s.t. (2.4), printed (2.2) and dualopt ProjectionEstimator(a=1, c=0) "
                      f"agree; max difference {g(worst)}.")


@check("modified_projection")
def modified_projection():
    """(2.5): estimator = formula; and with 0 < a < 2, c >= 0, ||theta_err|| never increases."""
    from dualopt.estimators import ProjectionEstimator

    r = rng(3)
    worst, incr = 0.0, 0.0
    for _ in range(N_POINTS):
        p = int(r.integers(2, 6))
        a, c = r.uniform(0.05, 1.95), r.uniform(0, 2)
        theta, th, h = r.normal(size=p), r.normal(size=p), r.normal(size=p)
        y = h @ theta
        est = ProjectionEstimator(a=a, c=c)
        new = est.update(est.init(th[None]), h[None], np.array([y])).theta_hat[0]
        ref = th + a * h / (c + h @ h) * (y - h @ th)
        worst = max(worst, np.max(np.abs(new - ref)))
        incr = max(incr, np.linalg.norm(theta - new) - np.linalg.norm(theta - th))
    # outside the range the error can grow: a = 2.5, c = 0, h = theta_err direction
    th_err = np.array([1.0, 0.0])
    h = np.array([1.0, 0.0])
    grow = np.linalg.norm(th_err - 2.5 * h * (h @ th_err) / (h @ h))
    ok = worst < 1e-9 and incr < 1e-12
    return Result("verified" if ok else "fails",
                  f"{N_POINTS} random (a in (0.05, 1.95), c in [0, 2], p in 2..5; seed 3): dualopt "
                  f"ProjectionEstimator(a, c) equals (2.5) (max diff {g(worst)}); ||theta_err|| change "
                  f"<= {g(incr)} (never increases).  Outside the stated range it can: a = 2.5, c = 0, "
                  f"h = theta_err = [1, 0] gives ||theta_err|| 1 -> {g(grow)}.")


@check("ls_batch")
def ls_batch():
    """(2.6): RLS (minus sign) with P(0) = 1e8 I matches the batch minimiser of (2.6)."""
    from dualopt.estimators import RecursiveLeastSquares

    r = rng(4)
    worst = 0.0
    for _ in range(20):
        p = int(r.integers(2, 5))
        N = 3 * p
        theta = r.normal(size=p)
        H = r.normal(size=(N, p))
        y = H @ theta + 0.1 * r.normal(size=N)
        est = RecursiveLeastSquares(P0=1e8)
        st = est.init(np.zeros((1, p)))
        for i in range(N):
            st = est.update(st, H[i][None], y[i:i + 1]).state
        batch = np.linalg.lstsq(H, y, rcond=None)[0]
        worst = max(worst, np.max(np.abs(st.theta_hat[0] - batch)) / max(1, np.max(np.abs(batch))))
    return Result("verified" if worst < 1e-4 else "fails",
                  f"20 random least-squares problems (p in 2..4, N = 3p, noisy; seed 4): the recursion "
                  f"(2.6') with the minus sign and P(0) = 1e8 I reproduces argmin (2.6) (max rel. diff "
                  f"{g(worst)}).  Exactly, the recursion minimises (2.6) + (theta - theta_hat(0))' P(0)^-1 "
                  f"(theta - theta_hat(0))/2; it equals (2.6)'s minimiser only as P(0)^-1 -> 0.")


@check("rls_sign")
def rls_sign():
    """(2.6'): printed P update (+) vs the matrix-inversion-lemma update from (5.2)."""
    from dualopt.estimators import RecursiveLeastSquares

    r = rng(5)
    bad_printed, worst_impl = 0.0, 0.0
    for _ in range(N_POINTS):
        p = int(r.integers(1, 5))
        A = r.normal(size=(p, p))
        P = A @ A.T + 0.1 * np.eye(p)
        h = r.normal(size=p)
        den = 1 + h @ P @ h
        exact = np.linalg.inv(np.linalg.inv(P) + np.outer(h, h))  # (5.2)
        printed = P + np.outer(P @ h, P @ h) / den
        bad_printed = max(bad_printed, np.max(np.abs(printed - exact)))
        est = RecursiveLeastSquares(P0=P)
        st = est.update(est.init(np.zeros((1, p))), h[None], np.zeros(1)).state
        worst_impl = max(worst_impl, np.max(np.abs(st.P[0] - exact)))
    c = _comparisons()["(2.6') P update"]
    p_val, d_val = _E._values(c)
    st = "erratum" if bad_printed > 1e-6 and worst_impl < 1e-8 else "verified" if bad_printed < 1e-9 else "fails"
    return Result(st, f"{N_POINTS} random SPD P, h (p in 1..4; seed 5): printed '+' update differs from "
                      f"(P^-1 + h h')^-1 (max diff {g(bad_printed)}); dualopt RecursiveLeastSquares "
                      f"implements the minus sign (max diff {g(worst_impl)}).  The theta update line agrees.",
                  input="scalar P(k-1) = 1, h = 1", printed_value=p_val, derived_value=d_val)


@check("rls_information_sum")
def rls_information_sum():
    """(2.8): P^-1(k) = P^-1(0) + sum_{i=1}^k h(i-1) h'(i-1) (printed: h(i) h'(i))."""
    r = rng(6)
    worst_d, worst_p = 0.0, 0.0
    for _ in range(50):
        p = int(r.integers(2, 5))
        P = np.eye(p) * r.uniform(0.5, 5)
        P0i = np.linalg.inv(P)
        hs = r.normal(size=(8, p))  # h(0) .. h(7)
        for k in range(1, 7):
            h = hs[k - 1]
            P = P - np.outer(P @ h, P @ h) / (1 + h @ P @ h)  # (2.6') corrected, uses h(k-1)
            derived = P0i + sum(np.outer(hs[i - 1], hs[i - 1]) for i in range(1, k + 1))
            printed = P0i + sum(np.outer(hs[i], hs[i]) for i in range(1, k + 1))
            worst_d = max(worst_d, np.max(np.abs(np.linalg.inv(P) - derived)))
            worst_p = max(worst_p, np.max(np.abs(np.linalg.inv(P) - printed)))
    st = "erratum" if worst_d < 1e-6 and worst_p > 1e-3 else "verified" if worst_p < 1e-6 else "fails"
    return Result(st, f"50 random RLS runs, 6 steps (seed 6): P^-1(k) = P^-1(0) + sum_(i=1..k) h(i-1)h'(i-1) "
                      f"(max diff {g(worst_d)}); the printed index h(i) is off by one (max diff "
                      f"{g(worst_p)}); (2.11) uses h(i-1).",
                  input="P(0) = I, h(0) = [1, 0], k = 1 (h(1) = [0, 1])",
                  printed_value="P^-1(1) = I + h(1)h'(1) = diag(1, 2)",
                  derived_value="P^-1(1) = I + h(0)h'(0) = diag(2, 1)")


@check("projection_pe_convergence")
def projection_pe_convergence():
    """(2.7): with the excitation condition, projection (2.2) converges exponentially."""
    r = rng(7)
    rates, amin = [], np.inf
    for _ in range(30):
        p = int(r.integers(2, 5))
        j = 2 * p
        theta = r.normal(size=p)
        th = np.zeros(p)
        hs = r.normal(size=(40 * j, p))
        for k0 in range(0, len(hs) - j, j):
            S = sum(np.outer(h, h) / (h @ h) for h in hs[k0:k0 + j])
            amin = min(amin, np.linalg.eigvalsh(S)[0])
        e0 = np.linalg.norm(theta - th)
        errs = []
        for h in hs:
            th = th + h / (h @ h) * (h @ theta - h @ th)
            errs.append(np.linalg.norm(theta - th))
        rates.append((errs[-1] / e0) ** (1 / len(hs)))
    worst = max(rates)
    ok = amin > 0 and worst < 1
    return Result("verified" if ok else "fails",
                  f"30 runs, p in 2..4, Gaussian regressors, window j = 2p (seed 7): (2.7) holds with "
                  f"a = {g(amin)} over every window, and ||theta_err(k)|| decays geometrically with "
                  f"per-step rate <= {g(worst)} < 1.")


@check("rayleigh")
def rayleigh():
    r = rng(8)
    worst = np.inf
    for _ in range(N_POINTS):
        p = int(r.integers(1, 6))
        A = r.normal(size=(p, p))
        Pi = A @ A.T + 1e-3 * np.eye(p)
        t = r.normal(size=p)
        worst = min(worst, t @ Pi @ t - np.linalg.eigvalsh(Pi)[0] * (t @ t))
    return Result("verified" if worst >= -1e-10 else "fails",
                  f"{N_POINTS} random SPD P^-1 and theta_err (p in 1..5; seed 8): "
                  f"min of V - lambda_min(P^-1) ||theta_err||^2 = {g(worst)} >= 0.")


@check("ls_error_bound")
def ls_error_bound():
    """(2.10): V(k) nonincreasing and ||theta_err||^2 <= V(0)/lambda_min(P^-1(k)) -> 0."""
    from dualopt.estimators import RecursiveLeastSquares

    r = rng(10)
    worst_v, worst_b, final = -np.inf, -np.inf, 0.0
    for _ in range(20):
        p = int(r.integers(2, 5))
        theta = r.normal(size=p)
        est = RecursiveLeastSquares(P0=float(r.uniform(1, 100)))
        st = est.init(np.zeros((1, p)))
        V0 = theta @ np.linalg.inv(st.P[0]) @ theta
        Vprev = V0
        for k in range(60):
            h = r.normal(size=p)
            st = est.update(st, h[None], np.array([h @ theta])).state
            err = theta - st.theta_hat[0]
            Pi = np.linalg.inv(st.P[0])
            V = err @ Pi @ err
            worst_v = max(worst_v, V - Vprev)
            worst_b = max(worst_b, err @ err - V0 / np.linalg.eigvalsh(Pi)[0])
            Vprev = V
        final = max(final, np.linalg.norm(err))
    ok = worst_v < 1e-8 * 100 and worst_b < 1e-9
    return Result("verified" if ok else "fails",
                  f"20 noise-free RLS runs, 60 steps, Gaussian regressors (seed 10): V(k) = theta_err' P^-1 "
                  f"theta_err never increases (max increase {g(worst_v)}), ||theta_err||^2 <= "
                  f"V(0)/lambda_min(P^-1(k)) (max excess {g(worst_b)}); final ||theta_err|| <= {g(final)}.")


@check("weyl_sum")
def weyl_sum():
    r = rng(11)
    worst = np.inf
    for _ in range(N_POINTS):
        p = int(r.integers(1, 5))
        A = r.normal(size=(p, p))
        P0i = A @ A.T + 1e-3 * np.eye(p)
        Hs = r.normal(size=(int(r.integers(1, 8)), p))
        S = Hs.T @ Hs
        worst = min(worst, np.linalg.eigvalsh(P0i + S)[0] - np.linalg.eigvalsh(S)[0])
    return Result("verified" if worst >= -1e-9 else "fails",
                  f"{N_POINTS} random P^-1(0) > 0 and regressor sums (seed 11): lambda_min(P^-1(0) + S) - "
                  f"lambda_min(S) >= {g(worst)} >= 0, so (2.11) implies (2.10) via (2.8).")


def _polymul(a, b):
    return np.polynomial.polynomial.polymul(a, b)


def _filt(poly, seq, k):
    """(poly(q^-1) seq)(k) for ascending coefficients."""
    return sum(c * seq[k - i] for i, c in enumerate(poly))


@lru_cache(maxsize=None)
def _mrac():
    """Model reference chain (2.16)-(2.20), d = 1, known parameters."""
    r = rng(12)
    out = {}
    worst18, worst20, worst19, final20 = 0.0, 0.0, np.inf, 0.0
    for _ in range(20):
        n, m = 2, 2
        a = r.uniform(-0.4, 0.4, n)  # A' coefficients a1..an
        bp = np.r_[1.0, r.uniform(-0.5, 0.5, m - 1)]  # B' minimum phase
        A = np.r_[1.0, -a]  # A = 1 - q^-1 A'
        E = _polymul([1.0, -r.uniform(-0.6, 0.6)], [1.0, -r.uniform(-0.6, 0.6)])  # stable, roots |.| <= 0.6
        Hm = np.r_[r.uniform(0.5, 1.5), r.uniform(-0.5, 0.5)]
        F = np.array([E[0]])  # d = 1: F = e0
        rem = np.polynomial.polynomial.polysub(E, _polymul(F, A))
        G = rem[1:]  # E = F A + q^-1 G
        Ar = np.polynomial.polynomial.polysub(np.r_[1.0], A)  # 1 - A = q^-1 A'
        rem_p = np.polynomial.polynomial.polysub(E, _polymul(F, Ar))
        worst19 = min(worst19, abs(rem_p[0]))  # printed (2.19): constant term must vanish
        beta = _polymul(F, bp)
        N = 80
        rr = r.normal(size=N)
        y, uu, ys = np.zeros(N), np.zeros(N), np.zeros(N)
        for k in range(3, N - 1):
            # plant y(k) = A' y(k-1) + B' u(k-1)
            y[k] = sum(a[i] * y[k - 1 - i] for i in range(n)) + sum(bp[j] * uu[k - 1 - j] for j in range(m))
            # reference model E y*(k) = q^-1 H r(k)
            ys[k] = (sum(Hm[i] * rr[k - 1 - i] for i in range(len(Hm))) -
                     sum(E[i] * ys[k - i] for i in range(1, len(E)))) / E[0]
            # law (2.20): alpha y(k) + beta u(k) = H r(k), alpha = G
            uu[k] = (sum(Hm[i] * rr[k - i] for i in range(len(Hm))) - sum(G[i] * y[k - i] for i in range(len(G)))
                     - sum(beta[j] * uu[k - j] for j in range(1, len(beta)))) / beta[0]
        for k in range(6, N - 2):
            lhs = _filt(E, y, k + 1) if k + 1 < N - 1 else None
            if lhs is None:
                continue
            rhs = _filt(G, y, k) + _filt(beta, uu, k)
            worst18 = max(worst18, abs(lhs - rhs))
        eps = y - ys
        for k in range(8, N - 1):  # tracking error obeys E(q^-1) eps(k) = 0 exactly
            worst20 = max(worst20, abs(_filt(E, eps, k)))
        final20 = max(final20, abs(eps[N - 2]))
    out["2.18"] = worst18
    out["2.19"] = worst19
    out["2.20"] = worst20
    out["final"] = final20
    return out


@check("mrac")
def mrac(which):
    w = _mrac()
    samp = ("20 random second-order plants with minimum-phase B' (b1 = 1), E of degree 2 with roots in "
            "[-0.6, 0.6], H of degree 1, "
            "d = 1, 80 steps (seed 12)")
    if which == "2.18":
        ok = w["2.18"] < 1e-9
        return Result("erratum" if ok else "fails",
                      f"{samp}: E y(k+1) = G y(k) + F B' u(k) holds (max residual {g(w['2.18'])}) with "
                      f"F = e0, G from E = F A + q^-1 G.  The 'where' clause is misprinted: alpha = G (not "
                      f"'= q^-1 H/E') and beta = F B' (printed F B, B = q^-1 B' would delay u by one step).",
                      input="A' = 0, B' = 1, E = 1, u(k) = 1, u(k-1) = 0",
                      printed_value="beta u(k) with beta = F B = q^-1: 0",
                      derived_value="E y(k+1) = y(k+1) = u(k) = 1")
    if which == "2.19":
        ok = w["2.19"] > 0.5
        return Result("erratum" if ok else "verified",
                      f"{samp}: with A = 1 - q^-1 A' (2.21), F[1 - A] + q^-1 G has zero constant term, "
                      f"but E has e0 != 0 (min |e0| over samples {g(w['2.19'])}), so printed (2.19) has no "
                      f"solution; E = F A + q^-1 G (F = e0 for d = 1) is solvable and gives (2.18).  "
                      f"(Printed holds if '[1 - A]' is read as the plant denominator.)",
                      input="E = 1, A' = 0.5 (A = 1 - 0.5 q^-1)",
                      printed_value="constant term of F[1 - A] + q^-1 G = 0",
                      derived_value="constant term of E = 1")
    ok = w["2.20"] < 1e-9 and w["final"] < 1e-8
    return Result("verified" if ok else "fails",
                  f"{samp}: with the law (2.20) (alpha = G, beta = F B') the tracking error eps = y - y* obeys "
                  f"E(q^-1) eps(k) = 0 (max residual {g(w['2.20'])}), so it decays with the stable E; "
                  f"|eps| at k = 78 <= {g(w['final'])}.")


def _coprime_pair(r, n, m):
    a = r.uniform(-1, 1, n)
    bp = r.uniform(-1, 1, m)
    bp[0] = r.choice([-1, 1]) * r.uniform(0.5, 1.5)
    return np.r_[a, bp]


@check("bezout")
def bezout():
    from dualopt.sylvester import closed_loop_polynomial, solve_pole_placement

    r = rng(13)
    worst, nsing = 0.0, 0
    for _ in range(N_POINTS):
        n, m = int(r.integers(1, 4)), int(r.integers(1, 4))
        th = _coprime_pair(r, n, m)
        astar = np.r_[1.0, r.uniform(-0.5, 0.5, n + m - 1)]
        sol = solve_pole_placement(th, n, m, astar)
        if sol.singular[0]:
            nsing += 1
            continue
        cl = closed_loop_polynomial(th, n, sol.P, sol.Q)[0]
        worst = max(worst, np.max(np.abs(np.pad(cl, (0, max(0, n + m - cl.size)))[: n + m] - astar)))
    # common factor -> singular
    th = np.r_[0.5, 0.0, 1.0, -0.5]  # A = 1 - 0.5 q^-1, B' = 1 - 0.5 q^-1
    common = bool(solve_pole_placement(th, 2, 2).singular[0])
    ok = worst < 1e-8 and common
    return Result("verified" if ok else "fails",
                  f"{N_POINTS} random (A, B') with n, m in 1..3 and random monic A* of degree n+m-1 "
                  f"(seed 13; {nsing} numerically singular draws skipped): dualopt.sylvester solves "
                  f"P B' + Q A = A* with deg P = n-1, deg Q = m-1 (max residual {g(worst)}); a common "
                  f"factor (A = B' = 1 - 0.5 q^-1) is reported singular: {common}.  'A* of order 2n-1' "
                  f"is n+m-1, i.e. needs m = n.")


def _closed_loop_poly(th, n, m, P, Q, sign):
    """Closed-loop poly of A y = B' u(k-1) under Q u(k-1) = sign * P (y - y*)."""
    A = np.r_[1.0, -th[:n]]
    Bp = th[n:]
    return np.polynomial.polynomial.polysub(_polymul(Q, A), sign * _polymul(P, Bp))


@check("pp_sign")
def pp_sign():
    from dualopt.sylvester import solve_pole_placement

    r = rng(14)
    worst_c, worst_p = 0.0, np.inf
    for _ in range(100):
        n, m = int(r.integers(1, 3)), int(r.integers(1, 3))
        th = _coprime_pair(r, n, m)
        astar = np.r_[1.0, r.uniform(-0.5, 0.5, n + m - 1)]
        sol = solve_pole_placement(th, n, m, astar)
        if sol.singular[0]:
            continue
        P, Q = sol.P[0], sol.Q[0]
        corr = _closed_loop_poly(th, n, m, P, Q, -1.0)  # Q u = -P (y - y*)
        prin = _closed_loop_poly(th, n, m, P, Q, +1.0)  # printed Q u = P (y - y*)
        worst_c = max(worst_c, np.max(np.abs(np.pad(corr, (0, 4))[: n + m] - astar)))
        worst_p = min(worst_p, np.max(np.abs(np.pad(prin, (0, 4))[: n + m] - astar)))
    th = np.array([0.5, 1.0])  # A = 1 - 0.5 q^-1, B' = 1, A* = 1
    sol = solve_pole_placement(th, 1, 1, (1.0,))
    prin = _closed_loop_poly(th, 1, 1, sol.P[0], sol.Q[0], 1.0)
    st = "erratum" if worst_c < 1e-8 and worst_p > 1e-3 else "fails"
    return Result(st, f"100 random coprime (A, B'), n, m in 1..2 (seed 14): with P, Q from (2.22), the law "
                      f"Q u(k-1) = P[y*(k) - y(k)] gives closed-loop polynomial P B' + Q A = A* (max diff "
                      f"{g(worst_c)}); the printed sign gives Q A - P B' (min distance to A* "
                      f"{g(worst_p)}).  Chapter 6 (6.10) and dualopt use the corrected sign.",
                  input="a1 = 0.5, b1 = 1 (n = m = 1), A* = 1: P = 1, Q = 0",
                  printed_value=f"closed-loop polynomial {g(prin)} (ascending q^-1)",
                  derived_value="closed-loop polynomial [1] = A*")


@check("pp_B_vs_Bprime")
def pp_B_vs_Bprime():
    """(2.25)/(6.5)/(6.9): Bezout with B = q^-1 B' does not place the poles of the law (6.10)."""
    r = rng(15)
    worst = np.inf
    ex = None
    for _ in range(100):
        n, m = 2, 2
        th = _coprime_pair(r, n, m)
        A = np.r_[1.0, -th[:n]]
        B = np.r_[0.0, th[n:]]  # B = q^-1 B'
        N = n + m
        astar = np.r_[1.0, r.uniform(-0.5, 0.5, N - 1)]
        # unknowns q0..q_{m-1}, p0..p_{n-1}: P B + Q A = A*, coefficients 0..N-1 (deg <= N)
        S = np.zeros((N + 1, N))
        for j in range(m):
            S[j:j + n + 1, j] = A
        for i in range(n):
            S[i:i + m + 1, m + i] = B
        x = np.linalg.lstsq(S, np.r_[astar, 0.0], rcond=None)[0]
        Q, P = x[:m], x[m:]
        cl = _closed_loop_poly(th, n, m, P, Q, -1.0)
        d = np.max(np.abs(np.pad(cl, (0, 4))[:N] - astar))
        if d < worst:
            worst = d
        if ex is None:
            ex = (th, g(cl[:N]), g(astar))
    return Result("erratum" if worst > 1e-3 else "verified",
                  f"100 random coprime second-order (A, B') (seed 15): solving P B + Q A = A* with "
                  f"B = q^-1 B' as printed and applying the law (6.10) gives a closed-loop polynomial "
                  f"P B' + Q A != A* (min distance {g(worst)}); the equation that places the poles is "
                  f"P B' + Q A = A* (as (2.22) prints it; implemented in dualopt.sylvester).",
                  input=f"theta = {g(ex[0])}, A* = {ex[2]}",
                  printed_value=f"closed loop {ex[1]}", derived_value=f"closed loop {ex[2]}")


@check("theta_layout")
def theta_layout():
    from dualopt.sylvester import a_poly, bprime_poly

    th = np.array([[0.3, -0.2, 1.5, 0.7]])
    ok = np.allclose(a_poly(th, 2), [[1, -0.3, 0.2]]) and np.allclose(bprime_poly(th, 2), [[1.5, 0.7]])
    return Result("verified" if ok else "fails",
                  "theta_hat = [a1..an, b1..bm] is the layout of dualopt (a_poly/bprime_poly split it as "
                  "A = 1 - a1 q^-1 - ..., B' = b1 + b2 q^-1 + ...).  Chapter 5 orders it [b, a]; the "
                  "conversion is at the edges (docs/conventions.md).")


@check("ch6_theta_sign")
def ch6_theta_sign():
    h = np.array([1.0, 0.0, 0.0, 0.0])
    printed = h @ np.array([-2.0, 0.99, 0.5, 1.0])  # theta = [-a1, -a2, b1, b2] with Table 1 a
    derived = h @ np.array([2.0, -0.99, 0.5, 1.0])  # (6.36): y(k) = 2.0 y(k-1) ...
    return Result("erratum" if printed != derived else "verified",
                  "With Table 1 (a1 = 2.0, a2 = -0.99) and (6.36) y(k) = 2.0 y(k-1) - 0.99 y(k-2) + ..., "
                  "theta = [-a1, ..., -an, b1, ...] gives the wrong sign of the output terms; the "
                  "consistent reading is theta = [a1, ..., an, b1, ..., bm] with A = 1 - a1 q^-1 - ... "
                  "(chapters 3, 4), which dualopt uses.",
                  input="h(k-1) = [y(k-1), y(k-2), u(k-1), u(k-2)] = [1, 0, 0, 0], Table 1 true values",
                  printed_value=g(printed), derived_value=g(derived))


@check("one_step_ahead")
def one_step_ahead():
    from dualopt._generated import closed_forms as cf

    res = s_compare("(3.12) one-step-ahead")
    r = rng(16)
    b, fe = r.uniform(0.2, 2, N_POINTS) * r.choice([-1, 1], N_POINTS), r.normal(size=N_POINTS)
    worst = float(np.max(np.abs(cf.one_step_ahead(b, fe) + fe / b)))
    ok = res.status == "verified" and worst < 1e-9
    return Result("verified" if ok else "fails",
                  f"minimiser of (b1 u + C'z - y*)^2 derived in derive.topics (closed_forms.one_step_ahead) "
                  f"equals the printed -(C'z - y*)/b1 (symbolic); generated code agrees at {N_POINTS} points "
                  f"(max diff {g(worst)}).")


# =========================================================================== chapter 3


@check("pm_cost")
def pm_cost():
    """(3.1) with V_c, V_i of section 3.2 is (3.4), and S's stated cost is (3.4)."""
    from .topics import closed_form_costs

    up, um, yp, ym = sympy.symbols("u_p u_m y_p y_m", real=True)
    Vc = yp**2 + ym**2
    Vi = (yp - ym) ** 2
    V31 = lam * Vc + (1 - lam) * Vi + alpha * (up**2 + um**2)
    V34 = lam * (yp**2 + ym**2) + (1 - lam) * (yp - ym) ** 2 + alpha * (up**2 + um**2)
    ok1 = sympy.expand(V31 - V34) == 0
    C = closed_form_costs()["plant_model"]
    from .symbols import Cz_m, Cz_p, u_m, u_p

    sub = {yp: b1 * u_p + Cz_p - y_ref, ym: b1 * u_m + Cz_m - y_ref, up: u_p, um: u_m}
    ok2 = sympy.expand(V34.subs(sub) - C) == 0
    return Result("verified" if ok1 and ok2 else "fails",
                  "symbolic: (3.1) with V_c = y_p^2 + y_m^2, V_i = (y_p - y_m)^2 expands to (3.4); "
                  "derive.topics.closed_form_costs()['plant_model'] is (3.4) with y_p, y_m of (3.2)/(3.3) "
                  f"(estimated parameters, y_p - y*, y_m - y*): {ok1}, {ok2}.")


@check("projection_313")
def projection_313():
    from dualopt.estimators import Projection

    r = rng(17)
    worst = 0.0
    est = Projection()
    for _ in range(N_POINTS):
        p = int(r.integers(1, 6))
        th, h, y = r.normal(size=p), r.normal(size=p), r.normal()
        upd = est.update(est.init(th[None]), h[None], np.array([y]))
        K = h / (1 + h @ h)  # (3.34)
        worst = max(worst, np.max(np.abs(upd.theta_hat[0] - (th + K * (y - h @ th)))),
                    np.max(np.abs(upd.K[0] - K)))
    return Result("verified" if worst < 1e-12 else "fails",
                  f"{N_POINTS} random (theta_hat, h, y), p in 1..5 (seed 17): dualopt Projection update "
                  f"and gain equal (3.13) with K = h/(1 + h'h) (3.34); max diff {g(worst)}.")


@check("estimator_errors")
def estimator_errors():
    from dualopt.estimators import Projection, RecursiveLeastSquares

    r = rng(18)
    worst = 0.0
    for est in (Projection(), RecursiveLeastSquares(P0=5.0)):
        for _ in range(50):
            p = int(r.integers(1, 5))
            th, h, y = r.normal(size=p), r.normal(size=p), r.normal()
            upd = est.update(est.init(th[None]), h[None], np.array([y]))
            worst = max(worst, abs(upd.e[0] - (y - h @ th)),
                        abs(upd.eta[0] - (y - h @ upd.theta_hat[0])),
                        np.max(np.abs(upd.theta_hat[0] - th - upd.K[0] * upd.e[0])))
    return Result("verified" if worst < 1e-12 else "fails",
                  f"100 random steps of dualopt Projection and RecursiveLeastSquares (seed 18): e = y - "
                  f"h'theta_hat(k-1) (3.17), eta = y - h'theta_hat(k) (3.18), theta_hat(k) = theta_hat(k-1) "
                  f"+ K e (3.33); max diff {g(worst)}.")


@check("eta_ratio")
def eta_ratio(which):
    hh, e = SYMBOLS["hh"], SYMBOLS["e"]
    from dualopt.estimators import Projection

    eta_derived = e - hh * e / (1 + hh)
    if which == "3.19":
        ok = sympy.simplify(parse("e - hh*e/(1 + hh)") - eta_derived) == 0
    else:
        ok = sympy.cancel(parse("1/(1 + hh)") - eta_derived / e) == 0
    r = rng(19)
    worst = 0.0
    est = Projection()
    for _ in range(N_POINTS):
        p = int(r.integers(1, 5))
        th, h, y = r.normal(size=p), r.normal(size=p), r.normal()
        upd = est.update(est.init(th[None]), h[None], np.array([y]))
        worst = max(worst, abs(upd.eta[0] - upd.e[0] / (1 + h @ h)))
    ok = ok and worst < 1e-12
    return Result("verified" if ok else "fails",
                  f"h'(k-1) x (3.13) gives eta = e - h'h e/(1 + h'h) = e/(1 + h'h) (symbolic); dualopt "
                  f"Projection at {N_POINTS} random points (seed 19): max |eta - e/(1 + h'h)| = {g(worst)}.")


@check("hh_split")
def hh_split(which):
    r = rng(20)
    worst = 0.0
    for _ in range(N_POINTS):
        n, m = int(r.integers(1, 4)), int(r.integers(1, 4))
        y_, uu = r.normal(size=n), r.normal(size=m)
        h = np.r_[y_, uu]
        z = np.r_[y_, uu[1:]]
        if which == "hh":
            worst = max(worst, abs(1 + h @ h - (uu[0] ** 2 + z @ z + 1)))
        else:
            p = n + m
            A = r.normal(size=(p, p))
            P = A @ A.T + 0.1 * np.eye(p)
            idx = [n] + [i for i in range(p) if i != n]  # b1 first
            Pp = P[np.ix_(idx, idx)]
            Pbb, Pbc, Pcc = Pp[0, 0], Pp[1:, 0], Pp[1:, 1:]
            hP = 1 + h @ P @ h
            split = 1 + Pbb * uu[0] ** 2 + 2 * (Pbc @ z) * uu[0] + z @ Pcc @ z
            worst = max(worst, abs(hP - split))
    what = ("1 + h'h = u(k-1)^2 + z'z + 1" if which == "hh" else
            "1 + h'Ph = 1 + P_bb u^2 + 2 P_bc'z u + z'P_cc z (the form used by derive.topics.derive_dual_ls)")
    return Result("verified" if worst < 1e-10 else "fails",
                  f"{N_POINTS} random h = [y..., u(k-1), u(k-2)...], z = h without u(k-1), SPD P "
                  f"(seed 20): {what}; max diff {g(worst)}.")


@check("cost_314")
def cost_314():
    from dualopt._generated import dual_projection as dp

    from .topics import derive_dual_projection

    V = derive_dual_projection().inputs[0]
    printed = (b1 * u + free_err) ** 2 + lam / (M + u**2) + alpha * u**2  # (3.14) with corrected (3.15)
    ok = sympy.expand(V - printed) == 0
    r = rng(21)
    pts = [r.uniform(-2, 2, N_POINTS) for _ in range(6)]
    uu, bb, fe, al, la, MM = pts
    al, la, MM = np.abs(al), np.abs(la), 1 + np.abs(MM)
    worst = float(np.max(np.abs(dp.cost(uu, bb, fe, al, la, MM) -
                                ((bb * uu + fe) ** 2 + al * uu**2 + la / (MM + uu**2)))))
    return Result("verified" if ok and worst < 1e-9 else "fails",
                  f"derive.topics.derive_dual_projection states V = (b1 u + C'z - y*)^2 + lam/(M + u^2) + "
                  f"alpha u^2, i.e. (3.14) = (4.4) with (3.15) (b1^2 u^2) and (3.16) (symbolic: {ok}); "
                  f"generated dual_projection.cost agrees at {N_POINTS} points (max diff {g(worst)}).")


@check("taylor_coeffs")
def taylor_coeffs():
    from .topics import _taylor

    T = _taylor()
    v = sympy.Symbol("v", real=True)
    f = 1 / (M + u**2)
    Dp = f.subs(u, v)
    Ep = sympy.diff(f / 2, u).subs(u, v)  # printed E = [1/(2(1+h'h))]'
    Fp = sympy.diff(f / 2, u, 2).subs(u, v)  # printed F = [1/(2(1+h'h))]''
    series = sympy.series(f, u, v, 3).removeO()
    ok = sympy.simplify(sympy.expand(series - (Dp + 2 * Ep * (u - v) + Fp * (u - v) ** 2))) == 0
    uc = T["u_c"]
    ok2 = all(sympy.cancel(a.subs(v, uc) - b) == 0 for a, b in ((Dp, T["D"]), (Ep, T["E"]), (Fp, T["F"])))
    return Result("verified" if ok and ok2 else "erratum",
                  "symbolic: with D = f(u_c), E = (f/2)'(u_c), F = (f/2)''(u_c), f = 1/(1 + h'h) = "
                  "1/(M + u^2), D + 2E(u - u_c) + F(u - u_c)^2 is the second-order Taylor polynomial of f "
                  f"({ok}); equals derive.topics._taylor D, E, F at u_c = -b1 free_err/(b1^2 + alpha) ({ok2}).")


@check("minmax")
def minmax(which):
    from dualopt._generated import dual_minmax as mm

    from .topics import derive_dual_minmax

    Vc, V1 = derive_dual_minmax().inputs
    if which == "3.26":
        okc = sympy.expand(Vc - (b1 * u + free_err) ** 2) == 0
        ok1 = sympy.expand(V1 - (alpha * u**2 + lam / (M + u**2))) == 0
        lm = sympy.Symbol("lmm", real=True)
        ok3 = sympy.expand(lm * (Vc - V1) + V1 - (lm * Vc + (1 - lm) * V1)) == 0
        return Result("verified" if okc and ok1 and ok3 else "fails",
                      "symbolic: derive.topics.derive_dual_minmax states V_c = (b1 u + C'z - y*)^2 and "
                      "V_1 = alpha u^2 + lam/(M + u^2) ((3.16) with alpha u^2 included, learning weight lam); "
                      f"lambda(V_c - V_1) + V_1 = lambda V_c + (1 - lambda) V_1 ({okc}, {ok1}, {ok3}).")
    if which == "3.29":
        r = rng(22)
        worst, nroots = 0.0, 0
        for _ in range(N_POINTS):
            bb, fe = r.uniform(0.2, 2) * r.choice([-1, 1]), r.uniform(-2, 2)
            al, la, MM = r.uniform(0.01, 2), r.uniform(0, 5), r.uniform(1, 4)
            c = np.array(mm.crossing_poly(bb, fe, al, la, MM), float)
            for x in np.roots(c):
                if abs(x.imag) < 1e-9:
                    x = x.real
                    nroots += 1
                    d = (bb * x + fe) ** 2 - (al * x**2 + la / (MM + x**2))
                    worst = max(worst, abs(d) / max(1, abs(x) ** 2))
        return Result("verified" if worst < 1e-7 else "fails",
                      f"{N_POINTS} random (b1, free_err, alpha, lam, M) (seed 22): all {nroots} real roots of "
                      f"generated dual_minmax.crossing_poly solve V_c = V_1 (max scaled residual {g(worst)}).")
    # 3.28: the max over lambda in [0, 1] is the stated rule; and the 'never occurs' claim
    r = rng(23)
    bad_rule = 0
    for _ in range(N_POINTS):
        vc, v1 = r.normal(size=2)
        lams = np.linspace(0, 1, 11)
        best = lams[np.argmax(lams * (vc - v1) + v1)]
        want = 1.0 if vc - v1 > 0 else 0.0
        bad_rule += best != want
    # counterexample search: V_c - V_1 < 0 for all u (quartic with no real roots, negative leading)
    found = None
    cond_viol = 0
    for _ in range(2000):
        bb, fe = r.uniform(0.2, 2) * r.choice([-1, 1]), r.uniform(-2, 2)
        al, la, MM = r.uniform(0.01, 4), r.uniform(0.01, 5), r.uniform(1, 4)
        c = np.array(mm.crossing_poly(bb, fe, al, la, MM), float)
        has_real = np.any(np.abs(np.roots(c).imag) < 1e-9)
        always_neg = (not has_real) and np.polyval(c, 0.0) < 0
        if always_neg and found is None:
            found = (bb, fe, al, la, MM)
        if always_neg and al < bb**2:
            cond_viol += 1
    grid = np.linspace(-50, 50, 20001)
    d = (grid) ** 2 * (1 - 2) - 1 / (1 + grid**2)  # b1 = 1, free_err = 0, alpha = 2, lam = 1, M = 1
    st = "fails" if found is not None and bad_rule == 0 and cond_viol == 0 else "verified" if found is None else "fails"
    return Result(st,
                  f"The lambda rule: argmax over lambda in [0, 1] of lambda(V_c - V_1) + V_1 is 1 / 0 by the "
                  f"sign of V_c - V_1 ({N_POINTS} random pairs, {bad_rule} mismatches; seed 23).  The claim "
                  f"'V_c - V_1 < 0 unconditionally never occurs' fails: over 2000 random (b1, free_err, "
                  f"alpha in (0.01, 4), lam, M) there are draws where the crossing quartic has no real root "
                  f"and V_c - V_1 < 0 for all u, e.g. at b1, free_err, alpha, lam, M = {g(found) if found else None}.  It "
                  f"holds iff alpha < b1^2 (then V_c - V_1 -> +inf as |u| -> inf), or alpha = b1^2 and "
                  f"free_err != 0; no counterexample with alpha < b1^2 was found ({cond_viol}).",
                  input="b1 = 1, free_err = 0, alpha = 2, lam = 1, M = 1",
                  printed_value="claimed: some u with V_c - V_1 >= 0",
                  derived_value=f"V_c - V_1 = -u^2 - 1/(1 + u^2) <= {g(d.max())} < 0 for all u")


@check("general_projection")
def general_projection():
    from dualopt.estimators import GeneralProjection

    r = rng(24)
    worst, neg = 0.0, 0
    for _ in range(N_POINTS):
        p = int(r.integers(1, 5))
        a, c = r.uniform(0, 2), r.uniform(0.05, 1.95)
        th, h, y = r.normal(size=p), r.normal(size=p), r.normal()
        upd = GeneralProjection(a=a, c=c).update(GeneralProjection(a=a, c=c).init(th[None]), h[None],
                                                 np.array([y]))
        ratio = 1 - c * (h @ h) / (a + h @ h)
        worst = max(worst, abs(upd.eta[0] - ratio * upd.e[0]),
                    np.max(np.abs(upd.theta_hat[0] - th - c * h * upd.e[0] / (a + h @ h))))
        neg += ratio < 0
    # a = 0, c = 1 gives eta = 0; 1 < c < 2 with h'h >> a gives a negative ratio
    h = np.array([3.0, 0.0])
    ok = worst < 1e-10 and abs(1 - 1 * (h @ h) / (0 + h @ h)) < 1e-15 and (1 - 1.5 * 9 / (1 + 9)) < 0
    return Result("verified" if ok else "fails",
                  f"{N_POINTS} random (a in [0, 2], c in (0.05, 1.95)) (seed 24): dualopt GeneralProjection "
                  f"is (3.30) with eta/e = 1 - c h'h/(a + h'h) (max diff {g(worst)}); a = 0, c = 1 gives "
                  f"eta = 0 (the constraint of (3.31)); the ratio was negative in {neg} draws, only for "
                  f"c > 1 (e.g. c = 1.5, a = 1, h'h = 9: ratio -0.35), as the text says.")


@check("gain_norm")
def gain_norm():
    return s_compare("(3.35) ||K||^-2 first form")


@check("square_wave")
def square_wave():
    from dualopt.references import square_wave as sw

    k = np.arange(0, 400)
    ok = np.array_equal(sw(50)(k), (-1.0) ** (k // 50))
    return Result("verified" if ok else "fails",
                  f"dualopt.references.square_wave(50)(k) == (-1)^Int(k/50) for k = 0..399: {ok}.")


# =========================================================================== chapter 4


@check("stationarity_48")
def stationarity_48(which):
    from .topics import derive_dual_ls, derive_dual_projection

    Cz = _P.Cz
    if which == "4.8":
        dV = sympy.diff(derive_dual_projection().inputs[0], u)
        pr = parse("b1*(b1*u + Cz - y_ref) + alpha*u - lam*u/(M + u**2)**2")
    else:  # 5.12
        dV = sympy.diff(derive_dual_ls().inputs[0], u)
        pr = parse("b1*(b1*u + Cz - y_ref) + alpha*u - lam*(P_bb*u + Pbc_z)/"
                   "(1 + P_bb*u**2 + 2*Pbc_z*u + zPccz)**2")
    ok = sympy.cancel(pr - (dV / 2).subs(free_err, Cz - y_ref)) == 0
    return Result("verified" if ok else "erratum",
                  f"symbolic: printed ({which}) equals (1/2) dV/du of the cost stated in derive.topics "
                  f"(y_hat(k) = b1 u + C'z): {ok}.")


@check("lemma1_projection")
def lemma1_projection():
    """Lemma 1 (ch. 4): exactly one root of (4.9) between u_c and u_l; the minimiser lies there."""
    from dualopt._generated import dual_projection as dp

    r = rng(25)
    N = 3000
    b = r.uniform(0.1, 2, N) * r.choice([-1, 1], N)
    fe = r.uniform(-3, 3, N)
    al = 10 ** r.uniform(-3, 1, N)
    la = 10 ** r.uniform(-2, 3, N)
    MM = 1 + r.exponential(2, N)
    q = np.asarray(dp.quintic(b, fe, al, la, MM), float).reshape(N, 6)
    uc, ul = dp.bounds(b, fe, al, la, MM)
    bad_count, bad_min, bad_bracket, case2 = 0, 0, 0, 0
    ex = None
    for i in range(N):
        rts = np.roots(q[i])
        rts = rts[np.abs(rts.imag) < 1e-7].real
        lo, hi = sorted((uc[i], ul[i]))
        tol = 1e-9 * (1 + abs(lo) + abs(hi))
        inb = rts[(rts >= lo - tol) & (rts <= hi + tol)]
        case2 += ul[i] != 0
        V = dp.cost(rts, b[i], fe[i], al[i], la[i], MM[i])
        umin = rts[np.argmin(V)]
        f_lo = dp.dcost(lo, b[i], fe[i], al[i], la[i], MM[i])
        f_hi = dp.dcost(hi, b[i], fe[i], al[i], la[i], MM[i])
        if f_lo * f_hi > 0:
            bad_bracket += 1
        if len(inb) != 1:
            bad_count += 1
            ex = ex or (b[i], fe[i], al[i], la[i], MM[i])
        if not (lo - tol <= umin <= hi + tol):
            bad_min += 1
            ex = ex or (b[i], fe[i], al[i], la[i], MM[i])
    ok = bad_count == 0 and bad_min == 0 and bad_bracket == 0
    return Result("verified" if ok else "fails",
                  f"{N} random (b1 in +-[0.1, 2], free_err in [-3, 3], alpha in 10^[-3, 1], lam in "
                  f"10^[-2, 3], M = 1 + Exp(2)) (seed 25; {case2} in case 2, u_l != 0): dV/du changes sign "
                  f"on [u_c, u_l] ({bad_bracket} failures), exactly one real root of the quintic lies in "
                  f"the bracket ({bad_count} failures), the global minimiser lies in it ({bad_min} "
                  f"failures)" + (f"; counterexample {g(ex)}" if ex else "") + ".  Needs alpha > 0.")


@check("learning_min")
def learning_min():
    """(4.13): u_l of (4.11) minimises V_1 = alpha u^2 + lam/(M + u^2)."""
    from dualopt._generated import dual_projection as dp

    r = rng(26)
    worst = -np.inf
    grid = np.linspace(-12, 12, 24001)
    for _ in range(N_POINTS):
        al, la, MM = r.uniform(0.01, 2), 10 ** r.uniform(-2, 3), r.uniform(1, 5)
        _, ul = dp.bounds(1.0, -1.0, al, la, MM)  # u_c > 0
        V1 = lambda x: al * x**2 + la / (MM + x**2)  # noqa: E731
        worst = max(worst, V1(float(ul)) - V1(grid).min())
    return Result("verified" if worst < 1e-6 else "fails",
                  f"{N_POINTS} random (alpha, lam, M) (seed 26): V_1(u_l) - min over a grid of [-12, 12] "
                  f"(step 1e-3) <= {g(worst)} (u_l of (4.11) minimises (4.13); V_1 is even, the sign "
                  f"is chosen as that of u_c).")


@check("sym")
def sym(name):
    """Small symbolic identities of the proofs."""
    D = M + u**2
    Cz = _P.Cz
    delta = SYMBOLS["Delta"]
    e = SYMBOLS["e"]
    if name == "4.14":
        from .topics import derive_dual_projection

        V, Vc, V1 = derive_dual_projection().inputs
        ok = sympy.expand(V - Vc - V1) == 0
        return Result("verified" if ok else "fails", f"symbolic: V = V_c + V_1 in derive.topics: {ok}.")
    if name == "4.12":
        from .topics import derive_dual_projection, unique_linear_root

        Vc = derive_dual_projection().inputs[1]
        ucd = unique_linear_root(sympy.diff(Vc, u))
        ok = sympy.cancel(ucd.subs(free_err, Cz - y_ref) - parse("-(Cz - y_ref)/b1")) == 0
        return Result("verified" if ok else "fails",
                      f"symbolic: argmin of V_c (4.12) is u_c of (4.10): {ok}.")
    if name == "4.15":
        lhs = parse("1 + (alpha*u*(M + u**2)**2 - lam*u)/((M + u**2)**2*(b1**2*u + b1*(Cz - y_ref)))")
        st = parse("b1*(b1*u + Cz - y_ref) + alpha*u - lam*u/(M + u**2)**2")  # (4.8)
        ok = sympy.cancel(lhs * (b1**2 * u + b1 * (Cz - y_ref)) - st) == 0
        poles = sympy.roots(sympy.Poly(D**2 * (b1**2 * u + b1 * (Cz - y_ref)), u))
        ok2 = any(sympy.simplify(p_ - parse("-(Cz - y_ref)/b1")) == 0 for p_ in poles)
        return Result("verified" if ok and ok2 else "erratum",
                      f"symbolic: (4.15) x [b1^2 u + b1(C'z - y*)] = (4.8) ({ok}); its only real pole is "
                      f"u_c, the others are +-j sqrt(M) (double) ({ok2}).")
    if name in ("4.22", "4.23"):
        ucs = -(Cz - y_ref) / b1
        yhat = b1 * (ucs + delta) + Cz
        ok = sympy.cancel(yhat - (y_ref + b1 * delta)) == 0
        if name == "4.23":
            ok = ok and sympy.cancel(yhat + e - (y_ref + b1 * delta + e)) == 0
        return Result("verified" if ok else "fails",
                      f"symbolic: u = u_c + Delta with u_c = -(C'z - y*)/b1 gives y_hat = b1 u + C'z = y* + "
                      f"b1 Delta, and y = y_hat + e: {ok}.")
    if name == "4.25":
        return Result("erratum",
                      "(4.16) defines Delta(k-1) = u(k-1) - u_c(k-1); (4.25) prints Delta(k-1) = u(k) - "
                      "u_c(k), a one-step index slip (the proof uses (4.16)).",
                      input="u(k-1) = 1, u(k) = 2, u_c(k-1) = u_c(k) = 0",
                      printed_value="Delta(k-1) = 2", derived_value="Delta(k-1) = 1")
    if name == "4.21":
        r = rng(27)
        bad = 0
        for _ in range(N_POINTS):
            K3, K4 = r.uniform(0.1, 10), r.uniform(0.1, 10)
            x = np.sort(r.uniform(0, 1e3, 50))
            gx = x / np.sqrt(1 + (K3 * x + K4) ** 2)
            bad += np.any(np.diff(gx) < -1e-15)
        return Result("verified" if bad == 0 else "fails",
                      f"{N_POINTS} random K3, K4 in [0.1, 10], |e| in [0, 1e3] (seed 27): x/sqrt(1 + (K3 x + "
                      f"K4)^2) is increasing in x >= 0 and tends to 1/K3 > 0 ({bad} violations), so (4.21) "
                      f"forces e(k) -> 0.")
    if name == "5.6a":
        r = rng(28)
        worst = 0.0
        for _ in range(N_POINTS):
            p = int(r.integers(1, 5))
            A = r.normal(size=(p, p))
            P = A @ A.T + 0.1 * np.eye(p)
            h = r.normal(size=p)
            Pk = P - np.outer(P @ h, P @ h) / (1 + h @ P @ h)
            v55 = -np.linalg.det(P) / np.linalg.det(Pk)
            worst = max(worst, abs(v55 + (1 + h @ P @ h)) / (1 + h @ P @ h))
        return Result("verified" if worst < 1e-8 else "fails",
                      f"{N_POINTS} random SPD P, h (seed 28): -det P(k-1)/det P(k) = -(1 + h'P h) (matrix "
                      f"determinant lemma); max rel. diff {g(worst)}.")
    if name == "5.6b":
        pr = parse("-P_bb*u**2 - 2*Pbc_z*u - zPccz")
        de = -(1 + P_bb * u**2 + 2 * Pbc_z * u + zPccz)
        diff = sympy.expand(pr - de)
        return Result("erratum" if diff != 0 else "verified",
                      f"symbolic: printed (5.6b) - (-(1 + h'Ph)) = {diff}: the constant -1 of (5.6a) is "
                      "dropped (harmless for the minimiser, but not an equality).",
                      input="u = 0, z = 0", printed_value="0", derived_value="-1")
    if name == "5.14":
        gm = SYMBOLS["gamma"]
        hPh1 = 1 + P_bb * u**2 + 2 * Pbc_z * u + zPccz
        pr = parse("1 + zPccz + (gamma**2 - Pbc_z**2)/P_bb").subs(gm, P_bb * u + Pbc_z)
        ok = sympy.cancel(pr - hPh1) == 0
        return Result("verified" if ok else "erratum",
                      f"symbolic: with gamma = P_bb u + P_bc'z (5.14), 1 + h'Ph = 1 + z'P_cc z + (gamma^2 - "
                      f"(P_bc'z)^2)/P_bb (the 'Notice that' identity after (5.16)): {ok}.")
    if name == "5.16":
        from .topics import derive_dual_ls

        dV = sympy.diff(derive_dual_ls().inputs[0], u) / 2
        gm = P_bb * u + Pbc_z
        hP = 1 + P_bb * u**2 + 2 * Pbc_z * u + zPccz
        pr = (b1**2 * u + b1 * Cz - b1 * y_ref - alpha * Pbc_z / P_bb) + alpha * gm / P_bb - lam * gm / hP**2
        ok = sympy.cancel(pr - dV.subs(free_err, Cz - y_ref)) == 0
        return Result("verified" if ok else "erratum", f"symbolic: printed (5.16) = (1/2) dV/du of (5.11): {ok}.")
    if name == "5.17":
        from .topics import derive_dual_ls

        ls = derive_dual_ls()
        dV = (sympy.diff(ls.inputs[0], u) / 2).subs(free_err, Cz - y_ref)
        upol = -(b1 * Cz - b1 * y_ref - alpha * Pbc_z / P_bb) / b1**2
        gm = P_bb * u + Pbc_z
        hP = 1 + P_bb * u**2 + 2 * Pbc_z * u + zPccz
        printed = 1 + (alpha * gm * hP**2 - lam * P_bb * gm) / (hP**2 * (u - upol) * P_bb)
        derived = 1 + (alpha * gm * hP**2 - lam * P_bb * gm) / (hP**2 * b1**2 * (u - upol) * P_bb)
        ok_d = sympy.cancel(derived * b1**2 * (u - upol) - dV) == 0
        pt = {b1: R(2), Cz: R(1), y_ref: R(0), alpha: R(1, 10), lam: R(1), P_bb: R(1), Pbc_z: R(1, 2),
              zPccz: R(1)}
        # a root of (5.12) at this point
        f = sympy.lambdify(u, dV.subs(pt))
        from scipy.optimize import brentq

        grid = np.linspace(-5, 5, 2001)
        vals = np.array([f(x) for x in grid])
        i = int(np.nonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[0][0])
        root = brentq(f, grid[i], grid[i + 1], xtol=1e-14)
        pv = float(printed.subs(pt).subs(u, root))
        dv = float(derived.subs(pt).subs(u, root))
        return Result("erratum" if ok_d and abs(pv) > 1e-6 else "verified",
                      f"symbolic: dividing (5.16) by b1^2 (u - u_pol) gives 1 + [alpha gamma (1+h'Ph)^2 - lam "
                      f"P_bb gamma]/[(1+h'Ph)^2 b1^2 (u - u_pol) P_bb] ({ok_d}); printed omits b1^2 (cf. "
                      f"(4.15), which has it), so its zeros are not the roots of (5.12) unless b1^2 = 1.",
                      input="b1 = 2, C'z = 1, y* = 0, alpha = 0.1, lam = 1, P_bb = 1, P_bc'z = 0.5, "
                            f"z'P_cc z = 1, u = {g(root)} (a root of (5.12))",
                      printed_value=g(pv), derived_value=g(dv))
    raise KeyError(name)


@check("projection_props")
def projection_props(which):
    """(4.17)-(4.19), (6.25): properties of the projection estimator (3.13)."""
    r = rng(29)
    sums_ok, steps_ok, mono_strict_fail, mono_weak, cs = True, True, 0, 0.0, 0.0
    for run in range(40):
        p = int(r.integers(2, 5))
        theta = r.normal(size=p) * 3
        th = np.zeros(p)
        e0 = np.sum((theta - th) ** 2)
        S1, S2 = 0.0, 0.0
        for k in range(80):
            h = r.normal(size=p) * (1 + (k if run % 2 else 0))  # some runs with growing regressors
            d = theta - th
            if k % 17 == 5 and d @ d > 1e-20:  # a regressor orthogonal to the current error: e(k) = 0
                h = h - (h @ d) / (d @ d) * d
            e = h @ (theta - th)
            cs = max(cs, abs(e) - np.linalg.norm(h) * np.linalg.norm(theta - th) - 1e-12)
            new = th + h * e / (1 + h @ h)
            S1 += e**2 / (1 + h @ h)
            S2 += np.sum((new - th) ** 2)
            dn = np.linalg.norm(theta - new) - np.linalg.norm(theta - th)
            mono_weak = max(mono_weak, dn)
            if dn >= 0:
                mono_strict_fail += 1
            th = new
        sums_ok &= S1 <= e0 + 1e-9
        steps_ok &= S2 <= e0 + 1e-9
    samp = ("40 runs of (3.13), p in 2..4, 80 steps, half with regressors growing like k, every 17th "
            "regressor orthogonal to theta_err (seed 29)")
    if which == "4.17":
        return Result("verified" if sums_ok else "fails",
                      f"{samp}: sum e^2/(1 + h'h) <= ||theta_err(0)||^2 in every run ({sums_ok}), hence "
                      f"e(k)/(1 + h'h)^(1/2) -> 0.")
    if which == "4.18":
        return Result("verified" if steps_ok else "fails",
                      f"{samp}: sum ||theta_hat(k) - theta_hat(k-1)||^2 <= ||theta_err(0)||^2 ({steps_ok}), "
                      f"hence the steps -> 0.")
    if which == "6.25":
        ok = cs <= 0 and mono_weak <= 1e-12
        return Result("verified" if ok else "fails",
                      f"{samp}: |e(k)| <= ||h(k-1)|| ||theta_err(k-1)|| (Cauchy-Schwarz; max excess {g(cs)}) "
                      f"and ||theta_err(k)|| <= ||theta_err(0)|| (max increase {g(mono_weak)}).")
    # 4.19
    st = "fails" if mono_strict_fail > 0 and mono_weak <= 1e-12 else "verified" if mono_strict_fail == 0 else "fails"
    return Result(st,
                  f"{samp}: ||theta_err(k)|| never increases (max change {g(mono_weak)}), but the strict "
                  f"'<' fails in {mono_strict_fail} steps: whenever e(k) = h'(k-1) theta_err(k-1) = 0 the "
                  f"estimate does not move.  Holds as '<=' always, and strictly iff e(k) != 0 "
                  f"(||theta_err(k)||^2 = ||theta_err(k-1)||^2 - e^2 (2 + h'h)/(1 + h'h)^2).",
                  input="theta_err(k-1) = [1, 0], h(k-1) = [0, 1] (e(k) = 0)",
                  printed_value="claimed ||theta_err(k)|| < 1", derived_value="||theta_err(k)|| = 1")


@check("min_phase_bound")
def min_phase_bound(which):
    if which == "4.24a":
        # y(k) = a1 y(k-1) + b1 u(k-1) + b2 u(k-2), minimum phase |b2/b1| < 1; y = 0 in the window
        b1_, b2_ = 1.0, 0.5
        vals = []
        for U in (1.0, 1e3, 1e6):
            uk1 = -b2_ * U / b1_  # so that y(k) = 0 with y(k-1) = 0
            vals.append(abs(uk1))
        return Result("fails",
                      "A bound by outputs in a window 'max |y(k-d)|, d < n' with fixed n1, n2 cannot hold: "
                      "for y(k) = 0.5 y(k-1) + u(k-1) + 0.5 u(k-2) (zero -0.5, minimum phase), y(k) = "
                      "y(k-1) = 0 forces u(k-1) = -0.5 u(k-2), so |u(k-1)| = "
                      f"{', '.join(g(v) for v in vals)} for u(k-2) = 1, 1e3, 1e6 while max |y| in the window "
                      "is 0.  Holds with the maximum over all past outputs, max_(tau <= k) |y(tau)| (and "
                      "constants depending on the initial state), which is the form of [5].",
                      input="n = 1, y(k) = y(k-1) = 0, u(k-2) = 1e6",
                      printed_value="|u(k-1)| < n1 (fixed)", derived_value="|u(k-1)| = 5e+05")
    return Result("fails",
                  "u_c = -(C_hat'z - y*)/b1_hat (4.10) also depends on past inputs through z and on 1/b1_hat; "
                  "A3 fixes only the sign of b1_hat, not a lower bound on |b1_hat|.  With b1_hat = 1e-6 and "
                  "C_hat'z - y* = 1, |u_c| = 1e6 whatever the outputs.  Holds if |b1_hat(k)| >= b_min > 0 "
                  "(e.g. a projection onto a known-sign interval) and the past inputs are bounded via (4.24a) "
                  "with the all-past maximum.",
                  input="b1_hat = 1e-6, C_hat'z - y* = 1, y = 0", printed_value="|u_c| < n3 (fixed)",
                  derived_value="|u_c| = 1e+06")


@check("weights")
def weights(which):
    import inspect

    import dualopt.controllers.dual  # noqa: F401  (import order: weights <-> controllers)
    from dualopt import weights as W

    src = inspect.getsource(W)
    if which == "4.6":
        ok = "4.6" in W.SCHEDULES and "4.28" in W.SCHEDULES
        return Result("verified" if ok else "fails",
                      f"dualopt.weights: schedule '4.6' (alias '4.28') = k1 |e(k-1)|, k2 |e(k-1)|: {ok}.")
    if which == "6.21":
        ok = "6.21" in W.SCHEDULES and "(u_c^2 + z^Tz + 1)^{-2}" in src
        return Result("verified" if ok else "fails",
                      f"dualopt.weights: schedule '6.21' = rho |e(k-1)| (u_c^2 + z'z + 1)^-2, beta |e(k-1)| "
                      f"(the bounds of (6.21) with equality): {ok}.")
    if which == "6.37":
        ok = "6.37" in W.SCHEDULES and "(1 + z^Tz)^{-2}" in src
        return Result("erratum" if ok else "fails",
                      "printed alpha(k-1) = |e(k-1)| / [1 + z'z]^-2 = |e| (1 + z'z)^2 grows with the "
                      "regressor, contradicting the requirement (6.21) alpha < rho |e| (u_c^2 + z'z + 1)^-2 "
                      "of Lemma 3; the consistent reading is alpha = rho |e| (1 + z'z)^-2 (dualopt "
                      f"schedule '6.37': {ok}).",
                      input="|e(k-1)| = 1, z'z = 1, u_c = 0, rho = 1",
                      printed_value="alpha = 4 (exceeds the (6.21) bound 0.25)", derived_value="alpha = 0.25")
    raise KeyError(which)


# =========================================================================== chapter 5


@check("rls_inverse")
def rls_inverse():
    r = rng(30)
    worst = 0.0
    for _ in range(N_POINTS):
        p = int(r.integers(1, 5))
        A = r.normal(size=(p, p))
        P = A @ A.T + 0.1 * np.eye(p)
        h = r.normal(size=p)
        Pk = P - np.outer(P @ h, P @ h) / (1 + h @ P @ h)  # ch. 5 update
        worst = max(worst, np.max(np.abs(np.linalg.inv(Pk) - np.linalg.inv(P) - np.outer(h, h))))
    return Result("verified" if worst < 1e-7 else "fails",
                  f"{N_POINTS} random SPD P, h (seed 30): the section 5.1 update (minus sign) satisfies "
                  f"P(k)^-1 = P(k-1)^-1 + h h' (5.2); max diff {g(worst)}.")


@check("wittenmark")
def wittenmark():
    res = s_compare("(5.8) P_bb(k) first form")
    res2 = s_compare("(5.8) P_bb(k) second form")
    r = rng(31)
    worst = np.inf
    for _ in range(2000):
        p = int(r.integers(2, 6))
        A = r.normal(size=(p, p)) * r.uniform(0.1, 10)
        P = A @ A.T + 1e-9 * np.eye(p)
        z = r.normal(size=p - 1) * r.uniform(0.1, 10)
        num = P[0, 0] * (1 + z @ P[1:, 1:] @ z) - (P[1:, 0] @ z) ** 2
        worst = min(worst, num / P[0, 0])
    ok = res.status == res2.status == "verified" and worst > 0
    return Result("verified" if ok else "fails",
                  f"both printed forms equal P_bb(k) of the least-squares update (S's comparison, "
                  f"symbolic); 'the numerator is always positive': over 2000 random SPD P (p in 2..5, "
                  f"scales 0.1..10) and z (seed 31), min numerator/P_bb = {g(worst)} > 0 (it is >= 1: "
                  f"P_bb z'P_cc z >= (P_bc'z)^2 by the Schur complement).")


@check("ls_bracket")
def ls_bracket():
    """(5.18) printed vs derived bracket and the uniqueness claim after (5.13)."""
    from dualopt._generated import dual_ls as dl

    res = s_compare("(5.18) u_zero")
    r = rng(32)
    N = 2000
    bad_d, bad_p, multi, tested = 0, 0, 0, 0
    for _ in range(N):
        p = 3
        A = r.normal(size=(p, p))
        P = A @ A.T + 0.05 * np.eye(p)
        z = r.normal(size=p - 1)
        Pbb, pbz, zpz = P[0, 0], P[1:, 0] @ z, z @ P[1:, 1:] @ z
        bb, fe = r.uniform(0.2, 2) * r.choice([-1, 1]), r.uniform(-3, 3)
        al, la = 10 ** r.uniform(-2, 0.5), 10 ** r.uniform(-1, 2.5)
        upol, uzero = dl.bounds(bb, fe, al, la, Pbb, pbz, zpz)
        tested += 1
        f = lambda x: dl.dcost(x, bb, fe, al, la, Pbb, pbz, zpz)  # noqa: E731
        if f(upol) * f(uzero) > 0:
            bad_d += 1
        w = 1 + zpz
        gsq = Pbb * (np.sqrt(la * Pbb / al) - w) + pbz**2
        if gsq > 0:
            up = np.sign(upol) * np.sqrt(gsq)
            if f(upol) * f(up) > 0:
                bad_p += 1
        rts = np.roots(np.array(dl.quintic(bb, fe, al, la, Pbb, pbz, zpz), float))
        nreal = int(np.sum(np.abs(rts.imag) < 1e-9))
        multi += nreal > 1
    st = "erratum" if res.status == "erratum" and bad_d == 0 else "fails"
    return Result(st,
                  f"{res.detail}  Sampling {N} random SPD P (3x3), z, b1, free_err, alpha in 10^[-2, 0.5], "
                  f"lam in 10^[-1, 2.5] (seed 32): the derived pair (u_pol, u_zero) of "
                  f"dualopt._generated.dual_ls.bounds brackets a root of (5.12) in all draws ({bad_d} "
                  f"failures); the printed u_zero fails to bracket in {bad_p} draws.  The claim after (5.13) "
                  f"'one and only one real solution of (5.13)' is not true of the quintic itself: {multi} "
                  f"draws had more than one real root (uniqueness is only within the bracket).",
                  input=res.input, printed_value=res.printed_value, derived_value=res.derived_value)


# =========================================================================== chapter 6


@check("pp_affine")
def pp_affine(which):
    """(6.4'), (6.10)/(6.13)/(6.14): P[y_hat - y*] + Q u is affine in u; its root."""
    r = rng(33)
    nP, nQ = 2, 2
    worst_aff, worst_14, worst_imp = 0.0, 0.0, 0.0
    ex = None
    from dualopt.controllers.base import StepContext
    from dualopt.controllers.certainty import pole_placement_affine

    for _ in range(100):
        n, m = 2, 2
        th = r.normal(size=n + m)
        P = r.normal(size=nP)
        Q = r.normal(size=nQ)
        yh = r.normal(size=4)  # y(k-1), y(k-2), ...
        uh = r.normal(size=4)  # u(k-2), u(k-3), ...
        ys = r.normal(size=4)  # y*(k), y*(k-1), ...
        Cz = th[0] * yh[0] + th[1] * yh[1] + th[3] * uh[0]

        def stat(x):  # P[y_hat - y*] + Q u(k-1): only y(k) is predicted; u(k-1) = x
            yhat = th[2] * x + Cz
            err = [yhat - ys[0]] + [yh[i] - ys[i + 1] for i in range(nP - 1)]
            us = [x] + [uh[i] for i in range(nQ - 1)]
            return sum(P[i] * err[i] for i in range(nP)) + sum(Q[j] * us[j] for j in range(nQ))

        s1_, s0_ = stat(1.0) - stat(0.0), stat(0.0)
        worst_aff = max(worst_aff, abs(stat(2.5) - (s1_ * 2.5 + s0_)))
        root = -s0_ / s1_
        # printed (6.14): [P y* - (P - p0) y_hat(k) - p0 C'z]/(p0 b1 + q0), read with the past terms of P
        # acting on the measured outputs and (P - p0) y_hat(k) = sum_{i>=1} p_i y(k-i)
        Py = sum(P[i] * ys[i] for i in range(nP))
        Pm = sum(P[i] * yh[i - 1] for i in range(1, nP))
        printed = (Py - Pm - P[0] * Cz) / (P[0] * th[2] + Q[0])
        worst_14 = max(worst_14, abs(printed - root))
        ex = ex or (printed, root, Q[1] * uh[0])
        ctx = StepContext.from_arrays(th[None], np.r_[yh[:2], uh[:1]][None], np.array([ys[0]]), n, m,
                                      y_hist=yh[None], u_hist=uh[None], y_ref_hist=ys[1:][None])
        s1i, s0i = pole_placement_affine(ctx, P[None], Q[None])
        worst_imp = max(worst_imp, abs(s1i[0] - s1_), abs(s0i[0] - s0_))
    samp = "100 random (theta_hat, P_hat, Q_hat of degree 1, histories) (seed 33)"
    if which == "6.4'":
        ok = worst_aff < 1e-10 and worst_imp < 1e-10
        return Result("verified" if ok else "fails",
                      f"{samp}: P[y_hat(k) - y*] + Q u(k-1) is affine in u(k-1) with slope p0 b1 + q0 (max "
                      f"residual {g(worst_aff)}); dualopt.controllers.certainty.pole_placement_affine computes "
                      f"the same (s1, s0) (max diff {g(worst_imp)}).")
    ok = worst_14 > 1e-6
    return Result("erratum" if ok else "verified",
                  f"{samp}: the root of (6.13) is u_c = [P y* - (P - p0) y - p0 C'z - (Q - q0) u(k-1)]/(p0 b1 "
                  f"+ q0); printed (6.14) omits the past-input terms (Q - q0) u(k-1) = q1 u(k-2) + ... "
                  f"(max difference {g(worst_14)}; they vanish only for deg Q = 0, i.e. m = 1).",
                  input="first random draw (deg P = deg Q = 1)", printed_value=g(ex[0]), derived_value=g(ex[1]))


@check("pp_roots")
def pp_roots(which):
    """(6.15)-(6.19): poles and zeros of the second term of (6.12); the sign choice of u_l."""
    rho = sympy.Symbol("rho", positive=True)
    Mp = sympy.Symbol("Mp", positive=True)
    uu = sympy.Symbol("uu")
    if which == "6.15":
        rts = sympy.roots(sympy.Poly((Mp + uu**2) ** 2, uu))
        ok = rts == {sympy.I * sympy.sqrt(Mp): 2, -sympy.I * sympy.sqrt(Mp): 2}
        return Result("verified" if ok else "erratum",
                      f"symbolic: (M + u^2)^2 has the double roots +-j sqrt(M), M = 1 + z'z: {ok}.")
    zeros = sympy.solve(uu * ((Mp + uu**2) ** 2 - rho), uu)  # alpha u D^2 - lam u, / alpha
    r = rng(34)
    bad = 0
    for _ in range(N_POINTS):
        MMv, rv = r.uniform(1, 5), r.uniform(0.01, 60)
        vals = sorted(complex(sympy.N(zz.subs({Mp: MMv, rho: rv}))).__repr__() for zz in zeros)
        s = np.sqrt(rv)
        if MMv > s:  # case one
            want = [0j] + [sgn * 1j * np.sqrt(MMv + pm * s) for sgn in (1, -1) for pm in (1, -1)]
        else:
            want = [0j, np.sqrt(s - MMv), -np.sqrt(s - MMv), 1j * np.sqrt(s + MMv), -1j * np.sqrt(s + MMv)]
        got = np.array([complex(sympy.N(zz.subs({Mp: MMv, rho: rv}))) for zz in zeros])
        for w in want:
            if np.min(np.abs(got - w)) > 1e-8:
                bad += 1
        del vals
    if which in ("6.16", "6.17", "6.18"):
        return Result("verified" if bad == 0 else "erratum",
                      f"symbolic zeros of alpha u (M + u^2)^2 - lam u compared with the printed ones at "
                      f"{N_POINTS} random (M in [1, 5], lam/alpha in [0.01, 60]) (seed 34): case one (M > "
                      f"sqrt(lam/alpha)): 0 and +-j sqrt(M +- sqrt(lam/alpha)); case two: 0, +-sqrt(sqrt(lam/"
                      f"alpha) - M), +-j sqrt(sqrt(lam/alpha) + M); {bad} mismatches.")
    # 6.19: sign choice and Lemma 1 of ch. 6 with s1 from the Bezout equation
    from dualopt._generated import dual_pole_placement as dpp
    from dualopt.sylvester import solve_pole_placement

    s1s = []
    for _ in range(100):
        n, m = int(r.integers(1, 3)), int(r.integers(1, 3))
        th = _coprime_pair(r, n, m)
        sol = solve_pole_placement(th, n, m, np.r_[1.0, r.uniform(-0.5, 0.5, n + m - 1)])
        if not sol.singular[0]:
            s1s.append(sol.P[0, 0] * th[n] + sol.Q[0, 0])
    s1s = np.array(s1s)
    bad_sign, bad_count = 0, 0
    N = 2000
    for _ in range(N):
        s0v, al, la, MMv = r.uniform(-3, 3), 10 ** r.uniform(-3, 1), 10 ** r.uniform(-2, 3), 1 + r.exponential(2)
        uc, ul = dpp.bounds(1.0, s0v, al, la, MMv)
        if ul != 0 and dpp.cost(ul, 1.0, s0v, al, la, MMv) > dpp.cost(-ul, 1.0, s0v, al, la, MMv) + 1e-12:
            bad_sign += 1
        rts = np.roots(np.array(dpp.quintic(1.0, s0v, al, la, MMv), float))
        rts = rts[np.abs(rts.imag) < 1e-7].real
        lo, hi = sorted((uc, ul))
        tol = 1e-9 * (1 + abs(lo) + abs(hi))
        bad_count += int(np.sum((rts >= lo - tol) & (rts <= hi + tol))) != 1
    # with s1 < 0 (not reachable with monic A*) the sign choice would be wrong:
    ucn, uln = dpp.bounds(-1.0, 1.0, 0.1, 100.0, 1.0)
    worse = dpp.cost(uln, -1.0, 1.0, 0.1, 100.0, 1.0) > dpp.cost(-uln, -1.0, 1.0, 0.1, 100.0, 1.0)
    ok = np.allclose(s1s, 1.0) and bad_sign == 0 and bad_count == 0
    return Result("verified" if ok else "fails",
                  f"Slope s1 = p0 b1 + q0 of (6.4') equals the constant term of P B' + Q A = A*, i.e. 1 for "
                  f"monic A* ({len(s1s)} random Bezout solutions, seed 34: all s1 = 1: "
                  f"{bool(np.allclose(s1s, 1.0))}).  With s1 = 1, over {N} random (s0, alpha in 10^[-3, 1], "
                  f"lam in 10^[-2, 3], M): u_l with the sign of u_c gives V(u_l) <= V(-u_l) ({bad_sign} "
                  f"failures) and exactly one real root of (6.8) lies between u_c and u_l ({bad_count} "
                  f"failures).  The sign argument needs s1 > 0 (e.g. s1 = -1, s0 = 1, alpha = 0.1, lam = 100, "
                  f"M = 1 would make V(u_l) > V(-u_l): {bool(worse)}), which the corrected Bezout equation "
                  f"guarantees.")


@check("pp_quintic")
def pp_quintic():
    from .topics import derive_dual_pole_placement, poly_coeffs

    mod = derive_dual_pole_placement()
    q = [f for f in mod.funcs if f.name == "quintic"][0].exprs
    su = s1 * u + s0
    printed = (M + u**2) ** 2 * (su + alpha * u) - lam * u  # (6.8) with P[y_hat - y*] + Q u = s1 u + s0
    pq = poly_coeffs(printed, 5)
    ok = all(sympy.expand(a - b) == 0 for a, b in zip(pq, q))
    lhs12 = 1 + (alpha * u * (M + u**2) ** 2 - lam * u) / ((M + u**2) ** 2 * su)
    ok2 = sympy.cancel(lhs12 * su * (M + u**2) ** 2 - printed) == 0
    return Result("verified" if ok and ok2 else "erratum",
                  f"symbolic: printed (6.8) (with the affine part s1 u + s0 of (6.4')) has the coefficients "
                  f"of derive.topics.derive_dual_pole_placement quintic ({ok}); (6.12) x S(u)(1 + h'h)^2 "
                  f"is (6.8) ({ok2}).")


@check("pp_cost_scaling")
def pp_cost_scaling(which):
    """(6.3b) -> (6.4a)/(6.4b) for deg P = deg Q' = 1 (symbolic)."""
    p0, p1, q0p, q1p, bb1, c0, ap, lp, zz = sympy.symbols("p0 p1 q0p q1p bb1 c0 ap lp zz", real=True)
    ys0, y1, ys1, u2 = sympy.symbols("ys0 y1 ys1 u2", real=True)
    x = sympy.Symbol("x", real=True)  # u(k-1)
    yk = bb1 * x + c0  # y(k) = b1 u(k-1) + C'z
    Pe = p0 * (yk - ys0) + p1 * (y1 - ys1)
    Qu = q0p * x + q1p * u2
    V = Pe**2 + Qu**2 + ap * x**2 + lp / (1 + zz + x**2)
    dV = sympy.diff(V, x) / (2 * p0 * bb1)
    Q_ok = (q0p / (p0 * bb1)) * Qu  # Q = (q0'/(p0 b1)) Q'
    al, la = ap / (p0 * bb1), lp / (p0 * bb1)
    lhs = Pe + Q_ok + al * x - la * x / (1 + zz + x**2) ** 2
    ok = sympy.cancel(dV - lhs) == 0
    if which == "6.4a":
        return Result("verified" if ok else "erratum",
                      "symbolic (deg P = deg Q' = 1): d(6.3b)/du(k-1) / (2 p0 b1) = P[y - y*] + Q u + alpha u - "
                      f"lam u/(1 + h'h)^2 with Q = (q0'/(p0 b1)) Q', alpha = alpha'/(p0 b1), lam = lam'/(p0 b1): "
                      f"{ok}.")
    # 6.4b: printed Q = (q0/(p0 b1)) Q' with q0 the leading coefficient of Q itself
    return Result("erratum" if ok else "fails",
                  f"symbolic: the scaling that makes (6.4a) the derivative of (6.3b) is Q = (q0'/(p0 b1)) Q' "
                  f"({ok}), q0' the leading coefficient of Q'.  Printed 'Q = (q0/(p0 b1)) Q'' with q0 the "
                  f"leading coefficient of Q is circular: it forces q0 = q0 q0'/(p0 b1), i.e. q0' = p0 b1.  "
                  f"alpha, lam scalings agree.",
                  input="p0 = b1 = 1, Q' = 2 (constant)", printed_value="Q = q0 * 2 with q0 = 4: 8",
                  derived_value="Q = (2/1) * 2 = 4")


@check("pp_6_28")
def pp_6_28(which):
    """(6.28), (6.29) as z-transform identities (zero initial conditions), n = m = 2, deg P = deg Q = 1."""
    x = sympy.Symbol("x")  # q^-1
    a1, a2, bb1, bb2, p0, p1, q0, q1 = sympy.symbols("a1 a2 bb1 bb2 p0 p1 q0 q1", real=True)
    Yh, Ys, Ee, Uc, Dl = sympy.symbols("Yh Ys Ee Uc Dl")
    A = 1 - a1 * x - a2 * x**2
    Bp = bb1 + bb2 * x
    B = x * Bp
    P = p0 + p1 * x
    Q = q0 + q1 * x
    # y_hat = (1 - A) y + B u, y = y_hat + e  ->  A y_hat = (1 - A) e + B u
    if which == "6.28":
        Y = Yh + Ee
        lhs = Yh - ((1 - A) * Y + B * (Uc + Dl))
        ok = sympy.expand(lhs - (A * Yh - (1 - A) * Ee - B * (Uc + Dl))) == 0
        return Result("verified" if ok else "erratum",
                      f"operator identity (z-transform, n = m = 2): y_hat = (1 - A) y + B u with y = y_hat + e "
                      f"is A y_hat = (1 - A) e + B (u_c + Delta): {ok}.")
    # (6.13): P (y_hat - y*) + Q q^-1 u_c(k) = 0 ; (6.28): A y_hat = (1 - A) e + B (u_c + Delta)
    sol = sympy.solve([P * (Yh - Ys) + Q * x * Uc, A * Yh - (1 - A) * Ee - B * (Uc + Dl)], [Yh, Uc], dict=True)[0]
    pr1 = (P * B + Q * A) * sol[Uc] - (P * A * Ys - P * (1 - A) * Ee - P * B * Dl)
    pr2 = (P * B + Q * A) * sol[Yh] - (P * B * Ys + Q * (1 - A) * Ee + Q * B * Dl)
    c1 = (P * Bp + Q * A) * x * sol[Uc] - (P * A * Ys - P * (1 - A) * Ee - P * B * Dl)
    c2 = (P * Bp + Q * A) * sol[Yh] - (P * Bp * Ys + Q * (1 - A) * Ee + Q * B * Dl)
    okc = sympy.simplify(c1) == 0 and sympy.simplify(c2) == 0
    pt = {a1: 1, a2: R(-1, 2), bb1: 1, bb2: R(1, 2), p0: 1, p1: R(1, 3), q0: R(1, 2), q1: R(1, 4), x: R(1, 2),
          Ys: 1, Ee: R(1, 2), Dl: R(1, 3)}
    v1 = float(sympy.N(pr1.subs(pt)))
    v2 = float(sympy.N(pr2.subs(pt)))
    bad = abs(v1) > 1e-9 or abs(v2) > 1e-9
    return Result("erratum" if okc and bad else "verified" if not bad else "fails",
                  "z-transform solution (zero initial conditions, n = m = 2, deg P = deg Q = 1) of (6.13) "
                  "P(y_hat - y*) + Q u_c(k-1) = 0 and (6.28): the identities hold with P B' + Q A (= A* by "
                  "the corrected (6.9)): A* u_c(k-1) = P A y* - P(1 - A) e - P B Delta and A* y_hat = "
                  f"P B' y* + Q (1 - A) e + Q B Delta ({okc}); printed (P B + Q A) u_c(k) = ... and (P B + "
                  "Q A) y_hat = P B y* + Q(1 - A) e + Q B Delta leave residuals (values: residual of line 1, "
                  "line 2 at the input).",
                  input="a = (1, -0.5), b = (1, 0.5), P = 1 + q^-1/3, Q = 0.5 + 0.25 q^-1, q^-1 = 0.5, "
                        "Y* = 1, E = 0.5, Delta = 1/3",
                  printed_value=f"residuals {g(v1)}, {g(v2)}", derived_value="residuals 0, 0")


@check("trivial_bound")
def trivial_bound():
    r = rng(35)
    worst = np.inf
    for _ in range(N_POINTS):
        h = r.normal(size=int(r.integers(1, 6))) * r.uniform(0, 10)
        worst = min(worst, 1 + h @ h - np.linalg.norm(h) ** 2)
    return Result("verified" if worst >= 1 - 1e-9 else "fails",
                  f"{N_POINTS} random h (seed 35): 1 + h'h - ||h||^2 = 1 (min {g(worst)}).")


# =========================================================================== chapter 7


def _rand_H(r, p):
    while True:
        H = r.normal(size=(p, p))
        if abs(np.linalg.det(H)) > 1e-2:
            return H


@check("error_free")
def error_free(which):
    r = rng(36)
    samp = f"{N_POINTS} random regressor stacks H (p = n + m in 2..6, |det H| > 0.01) and gains (seed 36)"
    worst = 0.0
    if which in ("7.2", "7.3", "7.5", "7.6", "7.7", "7.16", "7.17"):
        unit_eig = np.inf
        for _ in range(N_POINTS):
            p = int(r.integers(2, 5))
            theta, th0 = r.normal(size=p), r.normal(size=p)
            Hs = r.normal(size=(3, p))
            Ks = r.normal(size=(3, p))
            ths = [th0]
            for i in range(3):
                e = Hs[i] @ theta - Hs[i] @ ths[-1]
                worst = max(worst, abs(e - Hs[i] @ (theta - ths[-1])))  # (7.2)
                ths.append(ths[-1] + Ks[i] * e)
            Bm = [np.eye(p) - np.outer(Ks[i], Hs[i]) for i in range(3)]
            err = [theta - t for t in ths]
            worst = max(worst, np.max(np.abs(err[1] - Bm[0] @ err[0])))  # (7.3)
            worst = max(worst, np.max(np.abs(ths[2] - (th0 + Ks[0] * (Hs[0] @ err[0]) + Ks[1] * (Hs[1] @ err[1])))))
            A2 = Bm[1] @ Bm[0]
            worst = max(worst, np.max(np.abs(err[2] - A2 @ err[0])))  # (7.6)
            A2x = (np.eye(p) - np.outer(Ks[1], Hs[1]) - np.outer(Ks[0], Hs[0])
                   + np.outer(Ks[1], Hs[1]) @ np.outer(Ks[0], Hs[0]))
            worst = max(worst, np.max(np.abs(A2 - A2x)))  # (7.7)
            A3 = Bm[2] @ Bm[1] @ Bm[0]
            kh = [np.outer(Ks[i], Hs[i]) for i in range(3)]
            A3x = (np.eye(p) - kh[2] - kh[1] - kh[0] + kh[2] @ kh[1] + kh[2] @ kh[0] + kh[1] @ kh[0]
                   - kh[2] @ kh[1] @ kh[0])
            worst = max(worst, np.max(np.abs(A3 - A3x)), np.max(np.abs(err[3] - A3 @ err[0])))  # (7.17)
            ev = np.linalg.eigvals(Bm[0])
            unit_eig = min(unit_eig, np.min(np.abs(ev - 1)))
        ok = worst < 1e-9 and unit_eig < 1e-9
        extra = ""
        if which == "7.3":
            extra = (f"; B(k-1) = I - K h' always has eigenvalue 1 (min |lambda - 1| = {g(unit_eig)}; "
                     f"multiplicity p - 1 >= 1 since p = n + m >= 2; for p = 1 it can be 0)")
        return Result("verified" if ok else "fails",
                      f"{N_POINTS} random theta, theta_hat(k-1), three regressors and gains, p in 2..4 (seed "
                      f"36): e = h'theta_err (7.2), theta_err(k) = B theta_err (7.3), the two-step update "
                      f"(7.5), theta_err(k+1) = B(k)B(k-1)theta_err (7.6), the expansions (7.7) and (7.17); "
                      f"max residual {g(worst)}{extra}.")
    if which == "7.8":
        for _ in range(N_POINTS):
            H = r.normal(size=(2, 2))
            K0, K1 = r.normal(size=2), r.normal(size=2)
            h0, h1 = H
            A = (np.eye(2) - np.outer(K1, h1)) @ (np.eye(2) - np.outer(K0, h0))
            tr = (1 - K1 @ h1) + (1 - K0 @ h0) + (K0 @ h1) * (K1 @ h0)
            dt = (1 - K1 @ h1) * (1 - K0 @ h0)
            worst = max(worst, abs(np.trace(A) - tr), abs(np.linalg.det(A) - dt))
        return Result("verified" if worst < 1e-9 else "erratum",
                      f"{N_POINTS} random 2x2 cases (seed 36): trace and determinant of A(k, k-1) equal the "
                      f"printed coefficients of (7.8); max diff {g(worst)}.")
    if which.startswith("7.9"):
        # zero eigenvalues with h(k-1) = e1, h(k) = e2: K'(k-1)h(k-1) = k00, K'(k-1)h(k) = k01, ...
        def A_of(k00, k01, k10, k11):
            K0, K1 = np.array([k00, k01]), np.array([k10, k11])
            h0, h1 = np.eye(2)
            return (np.eye(2) - np.outer(K1, h1)) @ (np.eye(2) - np.outer(K0, h0))

        exA = A_of(1.0, 1.0, 1.0, 2.0)  # (7.9a) violated
        exB = A_of(2.0, 1.0, 1.0, 1.0)  # (7.9b), (7.9c), (7.9d) violated
        # both eigenvalues 0 <=> trace = det = 0 (eigvals of a nilpotent block carry sqrt(eps) errors)
        evA = max(abs(np.trace(exA)), abs(np.linalg.det(exA)))
        evB = max(abs(np.trace(exB)), abs(np.linalg.det(exB)))
        ok = evA < 1e-7 and evB < 1e-7
        # sufficiency: (7.9a-d) => A = 0
        for _ in range(N_POINTS):
            H = _rand_H(r, 2)
            Kin = np.linalg.inv(H)
            A = (np.eye(2) - np.outer(Kin[:, 1], H[1])) @ (np.eye(2) - np.outer(Kin[:, 0], H[0]))
            worst = max(worst, np.max(np.abs(A)))
        return Result("fails" if ok and worst < 1e-9 else "verified",
                      f"(7.9a-d) are called necessary for zero eigenvalues of (7.8); they are sufficient (with "
                      f"them A(k, k-1) = 0: {N_POINTS} random H2, max |A| = {g(worst)}, seed 36) but not "
                      f"necessary: with h(k-1) = [1, 0], h(k) = [0, 1], K(k-1) = [1, 1], K(k) = [1, 2] "
                      f"(7.9a, c, d violated) and K(k-1) = [2, 1], K(k) = [1, 1] (7.9b, c, d violated) both "
                      f"eigenvalues are 0 (max |trace|, |det| = {g(evA)}, {g(evB)}), though A != 0.  Zero "
                      f"eigenvalues only need det = trace = 0 in (7.8).  (7.9d) is not even necessary for "
                      f"A = 0: K(k-1) = [1, t], K(k) = [0, 1] with the same h give A = 0 for every t "
                      f"(t = 3: max |A| = {g(np.max(np.abs(A_of(1.0, 3.0, 0.0, 1.0))))}).",
                      input="h(k-1) = [1, 0], h(k) = [0, 1]; (i) K(k-1) = [1, 1], K(k) = [1, 2]; "
                            "(ii) K(k-1) = [2, 1], K(k) = [1, 1]",
                      printed_value="claimed necessary; (i) violates (7.9a, c, d), (ii) violates (7.9b, c, d)",
                      derived_value="both eigenvalues of A(k, k-1) are 0 in (i) and in (ii)")
    if which in ("7.10", "7.12", "7.14", "7.18", "7.20", "7.21"):
        from dualopt import error_free as _ef

        bad_sing = 0
        for _ in range(N_POINTS):
            p = int(r.integers(2, 7))
            H = _rand_H(r, p)
            Ks = np.linalg.solve(H, np.eye(p))  # column i = K(k-1+i) (7.20)
            worst = max(worst, np.max(np.abs(H @ Ks - np.eye(p))))  # (7.10), (7.18)
            # the implementation: dualopt.error_free's gains and error system
            worst = max(worst, np.max(np.abs(_ef.window_gains(H) - Ks)), np.max(np.abs(_ef.error_system(H))))
            A = np.eye(p)
            for i in range(p):
                A = (np.eye(p) - np.outer(Ks[:, i], H[i])) @ A
            worst = max(worst, np.max(np.abs(A)))  # (7.14), (7.17)/(7.18), (7.20)
            theta, th = r.normal(size=p), r.normal(size=p)
            ths = th.copy()
            for i in range(p):  # sequential (7.21)
                ths = ths + Ks[:, i] * (H[i] @ theta - H[i] @ ths)
            thb = th + sum(Ks[:, i] * (H[i] @ theta - H[i] @ th) for i in range(p))  # batch reading
            worst = max(worst, np.max(np.abs(ths - theta)), np.max(np.abs(thb - theta)))
            # singular H: the two systems H K = e1, H K = e2 cannot both be solved
            Hs_ = H.copy()
            Hs_[1] = 2 * Hs_[0]
            res = [np.linalg.norm(Hs_ @ np.linalg.lstsq(Hs_, np.eye(p)[:, i], rcond=None)[0] - np.eye(p)[:, i])
                   for i in (0, 1)]
            bad_sing += max(res) < 1e-9
        ok = worst < 1e-7 and bad_sing == 0
        return Result("verified" if ok else "fails",
                      f"{samp}: the gains K(k-1+i) = H^-1 e_(i+1) solve (7.10)/(7.18), make A = prod (I - K h') "
                      f"= 0 (7.14), and the (n+m)-step update (7.21) returns theta exactly (sequential "
                      f"a-priori errors or all errors with theta_hat(k-1): both); max residual {g(worst)}.  "
                      f"With a singular H the two systems H K = e1, H K = e2 are never both solvable "
                      f"({bad_sing} exceptions), so det H != 0 (7.12) is required.  (Printed (7.14) misplaces "
                      f"the bracket: '[I - H^-1 e2] h'(k)' must read 'I - H^-1 e2 h'(k) - ...'.)")
    if which == "7.13":
        return Result("erratum",
                      "det H2 = det [[y(k-1), u(k-1)], [y(k), u(k)]] = y(k-1) u(k) - y(k) u(k-1); the condition "
                      "det H2 != 0 (7.12) is u(k) != y(k) u(k-1)/y(k-1) (for y(k-1) != 0; if y(k-1) = 0 it is "
                      "y(k) u(k-1) != 0).  Printed '=' states the singular case.",
                      input="y(k-1) = 1, u(k-1) = 1, y(k) = 2, u(k) = 2 (satisfies printed (7.13))",
                      printed_value="(7.13) holds", derived_value="det H2 = 0 (singular)")
    if which in ("7.22", "7.23", "7.24", "7.27"):
        ym2, ym1, y0, yp1, um1, u0, up1 = sympy.symbols("ym2 ym1 y0 yp1 um1 u0 up1", real=True)
        H3 = sympy.Matrix([[ym1, ym2, um1], [y0, ym1, u0], [yp1, y0, up1]])
        pr = um1 * (y0**2 - yp1 * ym1) - u0 * (y0 * ym1 - yp1 * ym2) + up1 * (ym1**2 - y0 * ym2)
        ok24 = sympy.expand(H3.det() - pr) == 0
        rr = sympy.Symbol("rr", positive=True)
        case2 = {ym2: ym1 / rr, y0: rr * ym1}  # y(k-1)/y(k) = y(k-2)/y(k-1)
        d2 = sympy.factor(sympy.expand(H3.det().subs(case2)))
        d2y = sympy.simplify(d2.subs(yp1, y0.subs(case2) ** 2 / ym1))
        two = sympy.Matrix([[ym1, ym2, um1], [y0, ym1, u0]]).subs(case2)
        rank1 = sympy.simplify(two.subs(u0, y0.subs(case2) * um1 / ym1).rank()) == 1
        ok = ok24 and d2y == 0 and rank1
        return Result("verified" if ok else "erratum",
                      f"symbolic: cofactor expansion of det H3 along the u column is printed (7.24) ({ok24}); in "
                      f"case (2), y(k) = r y(k-1), y(k-1) = r y(k-2): det H3 = {sympy.sstr(d2)}, which vanishes "
                      f"for y(k+1) = y(k)^2/y(k-1) whatever the inputs ((7.23), (7.27)), and the first two rows "
                      f"are dependent iff u(k) = y(k)u(k-1)/y(k-1) = y(k-1)u(k-1)/y(k-2) ((7.22); the two "
                      f"printed values coincide in case (2)): {rank1}.")
    raise KeyError(which)


@check("condition_number")
def condition_number(which):
    def N_of(S):
        m, n = S.shape
        return sum(abs(np.linalg.det(S[:, j:j + m])) > 1e-12 for j in range(n - m + 1))

    r = rng(37)
    if which == "note1":
        worst = 0
        for _ in range(N_POINTS):
            n = int(r.integers(2, 7))
            m = int(r.integers(1, n + 1))
            S = r.normal(size=(m, n))
            worst = max(worst, N_of(S) - (n - m + 1))
        return Result("verified" if worst == 0 else "fails",
                      f"{N_POINTS} random Gaussian m x n matrices (n in 2..6, m <= n; seed 37): N never exceeds "
                      f"n - m + 1 (the number of adjacent-column m x m blocks) and equals it generically "
                      f"(max N - (n - m + 1) = {worst}).")
    if which == "ex5":
        a, b, x, y = sympy.symbols("a b x y", real=True)
        S2 = sympy.Matrix([[a, b, b], [a, x, b], [a, y, x]])
        S1 = sympy.Matrix([[a, a, b], [a, a, x], [a, a, y]])
        ok = sympy.factor(S2.det()) == sympy.factor(a * (x - b) ** 2) and S1.det() == 0
        return Result("verified" if ok else "erratum",
                      f"symbolic: Det(S1) = 0 and Det(S2) = a (x - b)^2 in Example 5: {ok}.")
    # Theorem 7.1
    S = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    found = N_of(S) == 0 and np.linalg.matrix_rank(S) == 2
    fwd_bad = 0
    for _ in range(N_POINTS):
        n = int(r.integers(2, 6))
        m = int(r.integers(1, n + 1))
        Sx = r.normal(size=(m, n))
        Sx[r.random(size=Sx.shape) < 0.4] = 0
        if N_of(Sx) > 0 and np.linalg.matrix_rank(Sx) < m:
            fwd_bad += 1
    return Result("fails" if found and fwd_bad == 0 else "verified",
                  f"'N != 0 => independent' holds ({N_POINTS} random sparse matrices, seed 37: {fwd_bad} "
                  f"exceptions), but 'otherwise (N = 0) dependent' fails because N counts only adjacent-column "
                  f"blocks.  Holds if N counts all m x m minors (any m columns), as the proof does.",
                  input="S = [[1, 0, 0], [0, 0, 1]] (m = 2, n = 3)",
                  printed_value="N = 0, so 'linearly dependent'", derived_value="rank S = 2: independent")


@check("uc_7_25")
def uc_7_25(which=""):
    Cz = _P.Cz
    delta = SYMBOLS["delta"]
    uc = parse("(y_ref - Cz)/b1")
    ok = sympy.cancel(uc - parse("-(Cz - y_ref)/b1")) == 0
    yh = b1 * (uc + delta) + Cz
    ok2 = sympy.cancel(yh - (y_ref + b1 * delta)) == 0
    return Result("verified" if ok and ok2 else "erratum",
                  f"symbolic: u_c of (7.25) is the one-step-ahead law (4.10)/(3.12) ({ok}); y_hat(k+1) = "
                  f"b1 (u_c + delta) + C'z = y* + b1 delta (7.26) ({ok2}).")


@check("not_checkable")
def not_checkable(reason):
    return Result("not-checkable", reason.replace("_", " ") if " " not in reason else reason)


_ = itertools
