"""Property test of Lemma 1 against the global minimiser, and the pinned counterexamples.

For random (b1_hat, free_err, alpha, lam, M) (projection, (3.22)/(4.10)-(4.11)),
least-squares inputs ((5.13)/(5.15)/(5.18) as derived) and chapter-6 inputs
((6.8)/(6.14)-(6.19), s1 > 0): whenever the bracketing solver converges, its u
equals the global minimiser of V over all real roots of the quintic to 1e-9
relative (or has the same cost, for symmetric minimisers).

Cases where the printed bounds fail to bracket, or bracket a root that is not
the global minimiser, are findings about the thesis: they are kept as JSON in
``tests/pinned/`` (listed in PINNED below) and the last test asserts they still
behave as recorded. A hypothesis failure here is a new such finding: pin it.
"""

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dualopt.controllers.dual import GEN, LS_ARGS, PROJ_ARGS, gen
from dualopt.controllers.dual_pp import PP_ARGS
from dualopt.problem import StepProblem

PINNED_DIR = Path(__file__).parent / "pinned"
PINNED = sorted(p.name for p in PINNED_DIR.glob("*.json"))
BATCH = 500  # inputs per hypothesis example: 40 examples x 500 = 20 000 per law


def _logu(rng, lo, hi, n):
    return np.exp(rng.uniform(np.log(lo), np.log(hi), n))


def make(module, args, law, p):
    m = gen(module)
    a = [p[k] for k in args]
    return StepProblem(law=law, cost_ref=GEN + module + ":cost", dcost_ref=GEN + module + ":dcost",
                       d2cost_ref=None, param_names=args, params=p, quintic=m.quintic(*a), bounds=m.bounds(*a))


def proj_inputs(rng, n):
    return {"b1": _logu(rng, 1e-2, 10, n) * rng.choice([-1, 1], n),
            "free_err": rng.normal(size=n) * _logu(rng, 1e-3, 1e2, n),
            "alpha": _logu(rng, 1e-4, 10, n), "lam": _logu(rng, 1e-3, 1e3, n), "M": 1 + _logu(rng, 1e-4, 1e3, n)}


def ls_inputs(rng, n):
    p = proj_inputs(rng, n)
    p.pop("M")
    P_bb, zPccz = _logu(rng, 1e-3, 1e3, n), _logu(rng, 1e-4, 1e3, n)
    p.update(P_bb=P_bb, zPccz=zPccz, Pbc_z=rng.uniform(-1, 1, n) * np.sqrt(P_bb * zPccz) * 0.999)  # P > 0
    return p


def pp_inputs(rng, n):
    return {"s1": _logu(rng, 1e-2, 10, n), "s0": rng.normal(size=n) * _logu(rng, 1e-3, 1e2, n),
            "alpha": _logu(rng, 1e-4, 10, n), "lam": _logu(rng, 1e-3, 1e3, n), "M": 1 + _logu(rng, 1e-4, 1e3, n)}


LAWS = {
    "dual-projection": ("dual_projection", PROJ_ARGS, proj_inputs),
    "dual-ls": ("dual_ls", LS_ARGS, ls_inputs),
    "dual-pole-placement": ("dual_pole_placement", PP_ARGS, pp_inputs),
}


def check_against_global(prob):
    res = prob.solve("chandrupatla")
    g = prob.global_minimiser()
    u, Vu = res.root, prob.V(res.root)
    same_u = np.abs(u - g.u) <= 1e-9 * np.maximum(1.0, np.abs(g.u))
    same_V = Vu <= g.V + 1e-12 * (1 + np.abs(g.V))
    conv = res.converged
    bad = conv & ~(same_u | same_V)
    return res, bad


@pytest.mark.parametrize("law", sorted(LAWS))
@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_bracketed_root_is_global_minimiser(law, seed):
    module, args, gen_inputs = LAWS[law]
    prob = make(module, args, law, gen_inputs(np.random.default_rng(seed), BATCH))
    res, bad = check_against_global(prob)
    found = [prob.to_dict(int(i)) for i in np.flatnonzero(bad)[:3]]
    assert not bad.any(), f"new counterexample(s) to Lemma 1, pin them under tests/pinned/: {json.dumps(found)}"
    # With alpha > 0, lam > 0 and free_err != 0 the derived bounds always bracketed (measured: 100% of 2e5).
    assert res.bracket_valid.mean() == 1.0


def test_free_err_zero_is_the_degenerate_case():
    """Lemma 1 at u_c = 0 (free_err = 0): bounds coincide; u = 0 is a maximum when lam > (b1^2+alpha) M^2."""
    rng = np.random.default_rng(7)
    p = proj_inputs(rng, 2000)
    p["free_err"] = np.zeros(2000)
    prob = make("dual_projection", PROJ_ARGS, "dual-projection", p)
    res, bad = check_against_global(prob)
    predicted = p["lam"] > (p["b1"] ** 2 + p["alpha"]) * p["M"] ** 2
    assert np.array_equal(bad, predicted)


@pytest.mark.parametrize("name", PINNED)
def test_pinned_counterexample_behaves_as_recorded(name):
    d = json.loads((PINNED_DIR / name).read_text())
    rec = d["recorded"]
    prob = StepProblem.from_dict(d)
    assert bool(prob.bracket_valid()[0]) == rec["bracket_valid"]
    res = prob.solve("chandrupatla")
    assert res.flag[0] == rec["status"]
    assert res.root[0] == pytest.approx(rec["u"], rel=1e-9, abs=1e-12)
    g = prob.global_minimiser()
    assert g.u[0] == pytest.approx(rec["global_u"], rel=1e-9, abs=1e-12)
    assert g.V[0] == pytest.approx(rec["global_V"], rel=1e-9)
    inside = prob.lo[0] - 1e-12 <= g.u[0] <= prob.hi[0] + 1e-12
    assert inside == rec["global_inside_bracket"]
    assert not inside  # each pinned case is a real counterexample: the minimiser is outside the printed bracket


def test_pinned_printed_5_18_derived_bounds_bracket():
    """The erratum: for the pinned (5.18) cases the derived bounds (generated dual_ls.bounds) do bracket."""
    for name in PINNED:
        if not name.startswith("printed_5_18"):
            continue
        d = json.loads((PINNED_DIR / name).read_text())
        p = {k: np.asarray(v, float) for k, v in d["params"].items()}
        prob = make("dual_ls", LS_ARGS, "dual-ls", p)
        assert prob.bracket_valid()[0]
        res = prob.solve()
        assert res.root[0] == pytest.approx(d["recorded"]["global_u"], rel=1e-9)


def independent_minimum(prob, r: int) -> tuple[float, float]:
    """min of V for run r by a dense grid then a bounded scalar minimiser on V itself (no quintic)."""
    from scipy.optimize import minimize_scalar

    sub = prob.subset([r])

    def V(u):
        return float(sub.V(np.array([float(u)]))[0])

    scale = max(1.0, *(abs(float(b[0])) for b in sub.bounds if np.isfinite(b[0])))
    grid = np.concatenate([np.linspace(-4 * scale, 4 * scale, 4001), np.geomspace(1e-8, 4 * scale, 400),
                           -np.geomspace(1e-8, 4 * scale, 400)])
    with np.errstate(all="ignore"):
        vals = sub.V(grid)
    vals = np.where(np.isfinite(vals), vals, np.inf)
    j = int(np.argmin(vals))
    lo, hi = grid[max(j - 1, 0)], grid[min(j + 1, grid.size - 1)]
    if lo > hi:
        lo, hi = hi, lo
    res = minimize_scalar(V, bounds=(min(lo, grid[j]), max(hi, grid[j])), method="bounded",
                          options={"xatol": 1e-12 * (1 + abs(grid[j]))})
    return (float(res.x), float(res.fun)) if res.fun < vals[j] else (float(grid[j]), float(vals[j]))


@pytest.mark.parametrize("law", sorted(LAWS))
@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_bracketed_root_against_an_independent_minimiser(law, seed):
    """The decided u is not beaten by a dense grid plus a bounded minimiser on V (the quintic not used)."""
    module, args, gen_inputs = LAWS[law]
    prob = make(module, args, law, gen_inputs(np.random.default_rng(seed), 25))
    res = prob.solve("chandrupatla")
    for r in np.flatnonzero(res.converged):
        u_ind, V_ind = independent_minimum(prob, int(r))
        V_u = float(prob.subset([int(r)]).V(np.array([res.root[r]]))[0])
        assert V_u <= V_ind + 1e-9 * (1 + abs(V_ind)), (law, prob.to_dict(int(r)), u_ind, V_ind)
