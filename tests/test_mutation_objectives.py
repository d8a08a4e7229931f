"""Value tests of :mod:`dualopt.objectives`: each law code evaluates its own generated function.

Every parameter gets a different random value, so a law code that called
another law's function, or passed its parameters in another order, gives other
numbers; dV/du and d2V/du2 are also checked against central differences of V.
"""

from __future__ import annotations

import numpy as np
import pytest

from dualopt import objectives as ob
from dualopt._generated import closed_forms, dual_gain, dual_ls, dual_pole_placement, dual_projection

R = 6
rng = np.random.default_rng(16)
#: positive, pairwise distinct parameters in the generated argument order (b1, free_err, alpha, lam, ...);
#: (the fifth, M = 1 + z'z of (3.14) and (3.35), above 1: the gain cost has a pole at M + u^2 = 1)
PARAMS = tuple(rng.uniform(0.2, 1.5, R) + (1.0 if i == 4 else 0.0) for i in range(7))
U = rng.uniform(-2.0, 2.0, R)

#: law code -> (V, dV, d2V or None, number of parameters)
LAWS = {
    ob.DUAL_PROJECTION: (dual_projection.cost, dual_projection.dcost, dual_projection.d2cost, 5),
    ob.DUAL_LS: (dual_ls.cost, dual_ls.dcost, dual_ls.d2cost, 7),
    ob.WITTENMARK: (closed_forms.wittenmark_cost, closed_forms.wittenmark_dcost, None, 7),
    ob.DUAL_GAIN: (dual_gain.cost, dual_gain.dcost, dual_gain.d2cost, 5),
    # (6.4'): s1, s0, alpha, lam, M
    ob.DUAL_POLE_PLACEMENT: (dual_pole_placement.cost, dual_pole_placement.dcost, dual_pole_placement.d2cost, 5),
}


def _pr(n):
    """``pr`` as the laws build it: their n parameters, padded to seven with other values."""
    return ob.pack7(*PARAMS[:n], *(np.full(R, 9.0 + i) for i in range(7 - n)))


def test_law_codes_are_distinct():
    assert ob.EXTERNAL == 0
    assert sorted({ob.EXTERNAL, ob.DUAL_PROJECTION, ob.DUAL_LS, ob.WITTENMARK, ob.DUAL_GAIN,
                   ob.DUAL_POLE_PLACEMENT}) == [0, 1, 2, 3, 4, 5]


def test_pack7_keeps_the_order():
    assert ob.pack7(1, 2, 3, 4, 5, 6, 7) == (1, 2, 3, 4, 5, 6, 7)


@pytest.mark.parametrize("which", sorted(LAWS))
def test_law_V_dV_d2V_are_the_generated_functions(which):
    V, dV, d2V, n = LAWS[which]
    pr = _pr(n)
    args = PARAMS[:n]
    np.testing.assert_array_equal(ob.law_V(which, U, pr), V(U, *args))
    np.testing.assert_array_equal(ob.law_dV(which, U, pr), dV(U, *args))
    if d2V is None:
        assert np.isnan(ob.law_d2V(which, U, pr)).all()
    else:
        np.testing.assert_array_equal(ob.law_d2V(which, U, pr), d2V(U, *args))


@pytest.mark.parametrize("which", sorted(LAWS))
def test_derivatives_are_those_of_V(which):
    pr = _pr(LAWS[which][3])
    h = 1e-5
    fd = (ob.law_V(which, U + h, pr) - ob.law_V(which, U - h, pr)) / (2 * h)
    np.testing.assert_allclose(ob.law_dV(which, U, pr), fd, rtol=1e-6, atol=1e-8)
    if which != ob.WITTENMARK:
        fd2 = (ob.law_dV(which, U + h, pr) - ob.law_dV(which, U - h, pr)) / (2 * h)
        np.testing.assert_allclose(ob.law_d2V(which, U, pr), fd2, rtol=1e-5, atol=1e-7)


def test_external_calls_the_given_functions_on_R_float_arrays():
    seen = []

    def f(scale):
        def g(u):
            seen.append((u.shape, u.dtype))
            return u * scale
        return g

    pr = ob.external(f(2), f(3), f(5), R)
    assert pr[0] is not None and pr[4:] == (None, None, None)
    np.testing.assert_array_equal(pr[3], np.zeros(R))
    for law, scale in ((ob.law_V, 2), (ob.law_dV, 3), (ob.law_d2V, 5)):
        out = law(ob.EXTERNAL, 1, pr)  # a scalar u is broadcast to the R runs, as float
        np.testing.assert_array_equal(out, np.full(R, float(scale)))
        assert out.dtype == np.float64
    assert seen == [((R,), np.float64)] * 3
    # the outputs are float even where the function returns integers
    pr = ob.external(lambda u: np.ones(R, int), lambda u: np.ones(R, int), lambda u: np.ones(R, int), R)
    for law in (ob.law_V, ob.law_dV, ob.law_d2V):
        assert law(ob.EXTERNAL, 0.0, pr).dtype == np.float64
    assert ob.external(f(1), f(1), None, 3)[2] is None


def test_generated_table_binds_the_numpy_functions():
    assert ob.GENERATED["dual_projection_cost"] is dual_projection.cost
    assert ob.GENERATED["dual_ls_dcost"] is dual_ls.dcost
    assert ob.GENERATED["closed_forms_wittenmark_cost"] is closed_forms.wittenmark_cost
    assert ob.ELEMENTWISE == ("law_V", "law_dV", "law_d2V")
