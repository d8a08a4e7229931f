"""Every verified ledger check fails when the code it vouches for is broken at its site.

Each case below patches one implementation site (a dualopt function, method or
registry entry, or the derived side of one of S's comparisons, which is what
``python -m derive --write`` generates the code from) with a small, realistic
change, runs the check uncached and asserts that it no longer verifies.
:data:`MATH_ONLY` lists the verified checks that test the thesis's mathematics
with an independent computation of their own and call no implementation, with
the reason; the coverage test asserts that every verified check is in one of
the two tables, so a new check has to be broken here or justified.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import sympy

from derive import ledger
from derive.ledger import common
from derive.ledger.common import CHECKS


def _scaled(f, s=1.001):
    def broken(*a, **k):
        out = f(*a, **k)
        return tuple(np.asarray(v) * s for v in out) if isinstance(out, tuple) else np.asarray(out) * s
    return broken


def _nudge_last(f, d=0.05):
    """Perturb the constant coefficient of a polynomial (coefficients along the last axis)."""
    def broken(*a, **k):
        out = np.array(f(*a, **k), dtype=float)
        out[..., -1] += d
        return out
    return broken


def _second_scaled(f, s=1.2):
    """Scale the second of a (u_c, u_l) pair: a learning bound that is off."""
    def broken(*a, **k):
        first, second = f(*a, **k)
        return first, np.asarray(second) * s
    return broken


def _first_scaled(f, s=1.05):
    def broken(*a, **k):
        first, second = f(*a, **k)
        return np.asarray(first) * s, second
    return broken


def _gain_scaled(s=1.01):
    def patch(orig):
        def gain(self, state, h):
            K, P = orig(self, state, h)
            return K * s, P
        return gain
    return patch


def _rls_P_scaled(s=1.001):
    def patch(orig):
        def gain(self, state, h):
            K, P = orig(self, state, h)
            return K, P * s
        return gain
    return patch


def _eta_off(orig):
    def update(self, *a, **k):
        upd = orig(self, *a, **k)
        return dataclasses.replace(upd, eta=upd.eta * 1.001)
    return update


def _weights_off(orig):
    def evaluate(self, *a, **k):
        al, la, ev = orig(self, *a, **k)
        return al * np.abs(a[0].e_prev) ** 0.01, la, ev  # |e| -> |e|^1.01
    return evaluate


def _darma_output_off(orig):
    def output(self, *a, **k):
        return orig(self, *a, **k) * 1.001
    return output


def _derived_shifted(key, d=sympy.Rational(1, 1000)):
    """Break the derived side of S's comparison ``key`` (the form the generated code comes from) by + 1/1000."""
    def patch(_):
        real = {c.key: c for c in common._E.comparisons()}
        c = real[key]
        d_ = (c.derived[0] + d,) + tuple(c.derived[1:]) if isinstance(c.derived, tuple) else c.derived + d
        real[key] = dataclasses.replace(c, derived=d_)
        return lambda: real
    return patch


# spec -> (object path, attribute, patch factory taking the original)
BREAKS = {
    "cost_314": ("dualopt._generated.dual_projection", "cost", _scaled),
    "lemma1_projection": ("dualopt._generated.dual_projection", "quintic", _nudge_last),
    "learning_min": ("dualopt._generated.dual_projection", "bounds", _second_scaled),
    "minmax:3.29": ("dualopt._generated.dual_minmax", "crossing_poly", _nudge_last),
    "pp_quintic": ("dualopt._generated.dual_pole_placement", "quintic", _nudge_last),
    "lemma1_pole_placement": ("dualopt._generated.dual_pole_placement", "bounds", lambda f: _first_scaled(f, 0.3)),
    "pp_roots:6.19": ("dualopt._generated.dual_pole_placement", "bounds", lambda f: _second_scaled(f, -1.0)),
    "wittenmark": ("dualopt._generated.closed_forms", "wittenmark_P_next", _scaled),
    "one_step_ahead": ("dualopt._generated.closed_forms", "one_step_ahead", _scaled),
    "plant_regression": ("dualopt.plants.DARMAPlant", "output", _darma_output_off),
    "projection_kkt": ("dualopt.estimators.ProjectionEstimator", "gain", _gain_scaled()),
    "modified_projection": ("dualopt.estimators.ProjectionEstimator", "gain", _gain_scaled()),
    "projection_313": ("dualopt.estimators.ProjectionEstimator", "gain", _gain_scaled()),
    "general_projection": ("dualopt.estimators.ProjectionEstimator", "gain", _gain_scaled()),
    "eta_ratio:3.19": ("dualopt.estimators.Estimator", "update", _eta_off),
    "eta_ratio:3.20": ("dualopt.estimators.Estimator", "update", _eta_off),
    "estimator_errors": ("dualopt.estimators.Estimator", "update", _eta_off),
    "rls_inverse": ("dualopt.estimators.RecursiveLeastSquares", "gain", _rls_P_scaled()),
    "ls_batch": ("dualopt.estimators.RecursiveLeastSquares", "gain", _gain_scaled(1.05)),
    "ls_error_bound": ("dualopt.estimators.RecursiveLeastSquares", "gain", _gain_scaled(1.3)),
    "weights:4.6": ("dualopt.weights.Weights", "evaluate", _weights_off),
    "weights6:6.21": ("dualopt.weights.Weights", "evaluate", _weights_off),
    "square_wave": ("dualopt.references", "square_wave", lambda f: (lambda p=50, *a, **k: f(p + 1, *a, **k))),
    "bezout": ("dualopt.sylvester", "solve_pole_placement",
               lambda f: (lambda *a, **k: dataclasses.replace(r := f(*a, **k), P=r.P * 1.01))),
    "theta_layout": ("dualopt.sylvester", "a_poly", _scaled),
    "pp_affine:6.4'": ("dualopt.controllers.certainty", "pole_placement_affine", _scaled),
    "projection_props:4.17": ("dualopt.estimators.ProjectionEstimator", "gain", _gain_scaled(2.5)),
    "projection_props:4.18": ("dualopt.estimators.ProjectionEstimator", "gain", _gain_scaled(2.5)),
    "projection_props:6.25": ("dualopt.estimators.ProjectionEstimator", "gain", _gain_scaled(2.5)),
    "error_free:7.10": ("dualopt.error_free", "window_gains", _scaled),
    "error_free:7.12": ("dualopt.error_free", "window_gains", _scaled),
    "error_free:7.18": ("dualopt.error_free", "window_gains", _scaled),
    "error_free:7.20": ("dualopt.error_free", "window_gains", _scaled),
    "error_free:7.21": ("dualopt.error_free", "window_gains", _scaled),
}
for _key in ("(3.12) one-step-ahead", "(3.22) quintic", "(3.25) law", "(3.41) weighted one-step", "(4.10) u_c",
             "(4.11) u_l", "(5.10) Padilla", "(5.15) u_pol"):
    BREAKS[f"s_compare:{_key}"] = ("derive.ledger.common", "_comparisons", _derived_shifted(_key))

#: verified checks that call no implementation: they test the thesis's mathematics
#: (identities, properties, the derivation in derive.topics) by a computation of their own
MATH_ONLY = {
    "condition_number:ex5": "symbolic determinant of Example 5",
    "condition_number:note1": "counting property of random matrices",
    "error_free:7.2": "matrix identities of the error system in numpy",
    "error_free:7.3": "matrix identities of the error system in numpy",
    "error_free:7.5": "matrix identities of the error system in numpy",
    "error_free:7.6": "matrix identities of the error system in numpy",
    "error_free:7.7": "matrix identities of the error system in numpy",
    "error_free:7.8": "trace/determinant identity in numpy",
    "error_free:7.16": "matrix identities of the error system in numpy",
    "error_free:7.17": "matrix identities of the error system in numpy",
    "error_free:7.22": "symbolic determinant of H3",
    "error_free:7.24": "symbolic cofactor expansion",
    "hh_split:hPh": "quadratic-form identity in numpy",
    "hh_split:hh": "inner-product identity in numpy",
    "minmax:3.26": "symbolic expansion of derive.topics' min-max cost",
    "mrac:2.20": "polynomial identity of the model-reference derivation",
    "pm_cost": "symbolic expansion against derive.topics' plant-and-model cost",
    "pp_6_28:6.28": "z-transform identity",
    "pp_cost_scaling:6.4a": "symbolic derivative of (6.3b)",
    "pp_roots:6.15": "symbolic roots",
    "pp_roots:6.16": "symbolic zeros against the printed ones",
    "pp_roots:6.17": "symbolic zeros against the printed ones",
    "pp_roots:6.18": "symbolic zeros against the printed ones",
    "projection_pe_convergence": "convergence experiment of the projection formula",
    "rayleigh": "eigenvalue inequality",
    "stationarity_48:4.8": "symbolic derivative of derive.topics' cost against the printed form",
    "stationarity_48:5.12": "symbolic derivative of derive.topics' cost against the printed form",
    "sym5:5.14": "symbolic identity",
    "sym5:5.16": "symbolic derivative against the printed form",
    "sym5:5.6a": "matrix determinant lemma in numpy",
    "sym:4.12": "symbolic argmin of derive.topics' V_c",
    "sym:4.14": "symbolic identity of derive.topics' cost",
    "sym:4.15": "symbolic identity against the printed form",
    "sym:4.21": "monotonicity property",
    "sym:4.22": "symbolic identity",
    "sym:4.23": "symbolic identity",
    "taylor_coeffs": "symbolic Taylor expansion against derive.topics' D, E, F",
    "trivial_bound": "norm identity",
    "uc_7_25": "symbolic identity",
    "weyl_sum": "eigenvalue inequality",
}


#: the registry's thesis plants, each broken by a wrong coefficient (registry entries, not attributes)
CATALOGUE = ("eq3.8", "eq3.37", "eq5.19", "eq6.36", "eq7.30", "eq7.31")
REGISTRY_BREAKS = {f"plant_catalogue:{name}" for name in CATALOGUE}


def _verified_specs():
    return sorted({e["check"] for e in ledger.load() if e["status"] == "verified"})


def test_every_verified_check_is_broken_or_justified():
    missing = [s for s in _verified_specs() if s not in BREAKS and s not in MATH_ONLY and s not in REGISTRY_BREAKS]
    assert missing == []
    stale = [s for s in list(BREAKS) + list(MATH_ONLY) + list(REGISTRY_BREAKS) if s not in _verified_specs()]
    assert stale == []


def test_implemented_in_names_only_exercised_code():
    """A check of the mathematics alone names no dualopt code as tested: ``not exercised`` (+ ``used_in``)."""
    wrong = []
    for e in ledger.load():
        if e["status"] != "verified":
            continue
        impl, math_only = e["implemented_in"], e["check"] in MATH_ONLY
        if math_only and impl not in ("not used", "not exercised"):
            wrong.append(f"{e.id}: {e['check']} calls no dualopt code, but implemented_in = {impl!r}")
        if not math_only and impl == "not exercised":
            wrong.append(f"{e.id}: {e['check']} is broken at a dualopt site, but marked 'not exercised'")
    assert wrong == []


def test_used_in_only_with_not_exercised():
    bad = ledger.validate([ledger.Entry("9.9", {"section": "9", "meaning": "m", "kind": "definition",
                                               "status": "not-checkable", "reason": "r", "method": "none",
                                               "implemented_in": "not exercised"})])
    assert any("used_in is stated for, and only for" in m for m in bad)
    bad = ledger.validate([ledger.Entry("9.9", {"section": "9", "meaning": "m", "kind": "definition",
                                               "status": "not-checkable", "reason": "r", "method": "none",
                                               "implemented_in": "not exercised", "used_in": "nonsense"})])
    assert any("used_in must be 'module:function'" in m for m in bad)


def _resolve(path):
    import importlib

    parts = path.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ModuleNotFoundError:
            continue
        for p in parts[i:]:
            obj = getattr(obj, p)
        return obj
    raise ModuleNotFoundError(path)


@pytest.mark.parametrize("spec", sorted(BREAKS))
def test_check_fails_with_its_site_broken(spec, monkeypatch):
    import dualopt.controllers.dual  # noqa: F401  (import order: weights <-> controllers)

    path, attr, factory = BREAKS[spec]
    owner = _resolve(path)
    monkeypatch.setattr(owner, attr, factory(getattr(owner, attr)))
    name, _, arg = spec.partition(":")
    got = CHECKS[name](arg) if arg else CHECKS[name]()
    assert got.status != "verified", f"{spec} still verifies with {path}.{attr} broken: {got.detail}"


@pytest.mark.parametrize("name", CATALOGUE)
def test_plant_catalogue_fails_with_a_wrong_coefficient(name, monkeypatch):
    from dualopt import registry
    from dualopt.plants import DARMAPlant

    registry.load_all()
    real = registry.PLANTS[name]

    def wrong():
        pl = real()
        return DARMAPlant(np.asarray(pl.a) * 1.001, pl.b)

    monkeypatch.setitem(registry.PLANTS, name, wrong)
    assert CHECKS["plant_catalogue"](name).status != "verified"
