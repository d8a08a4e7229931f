"""Value tests of every weight schedule of dualopt.weights against hand-computed numbers.

The step context is a plain namespace with the fields the schedules read
(``R``, ``e_prev``, ``z``, and ``k``/``active`` for user schedules), so these
tests depend on the weights' public behaviour only.  Numbers in comments are
computed by hand from the printed formulas: (4.6)/(4.28) k |e(k-1)|, (6.21)
rho |e| (u_c^2 + z'z + 1)^-2, (6.37) read with (6.21) rho |e| (1 + z'z)^-2.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

import dualopt.controllers.dual  # noqa: F401  (import order: weights <-> controllers)
from dualopt.errors import ConfigError
from dualopt.weights import SCHEDULES, Weights, weight_value

# three runs: |e(k-1)| = 2, 0.5, 1; z'z = 1 + 4 = 5, 0, 9 + 0 = 9; u_c = 1, -2, nan
E = np.array([2.0, -0.5, 1.0])
Z = np.array([[1.0, 2.0], [0.0, 0.0], [3.0, 0.0]])
UC = np.array([1.0, -2.0, np.nan])


def ctx(e=E, z=Z):
    e = np.asarray(e, float)
    return SimpleNamespace(R=e.size, e_prev=e, z=np.asarray(z, float), k=7, active=np.ones(e.size, bool))


def test_schedules_listed():
    assert SCHEDULES == ("constant", "4.6", "4.28", "6.21", "6.37")


def test_constant():
    a, lam, ev = Weights("constant", 0.3, 1.5).evaluate(ctx(), UC)
    np.testing.assert_array_equal(a, [0.3, 0.3, 0.3])
    np.testing.assert_array_equal(lam, [1.5, 1.5, 1.5])
    assert ev == []


@pytest.mark.parametrize("schedule", ["4.6", "4.28"])
def test_4_6(schedule):
    a, lam, _ = Weights(schedule, 0.3, 1.5).evaluate(ctx(), UC)
    np.testing.assert_allclose(a, [0.6, 0.15, 0.3], rtol=1e-15)  # 0.3 * |e|
    np.testing.assert_allclose(lam, [3.0, 0.75, 1.5], rtol=1e-15)  # 1.5 * |e|


def test_6_21():
    a, lam, _ = Weights("6.21", 0.3, 1.5).evaluate(ctx(), UC)
    # 0.3*2/(1 + 5 + 1)^2 = 0.6/49; 0.3*0.5/(4 + 0 + 1)^2 = 0.15/25; u_c = nan counts as 0: 0.3/(0 + 9 + 1)^2
    np.testing.assert_allclose(a, [0.6 / 49, 0.15 / 25, 0.3 / 100], rtol=1e-14)
    np.testing.assert_allclose(lam, [3.0, 0.75, 1.5], rtol=1e-15)


def test_6_21_needs_u_c():
    with pytest.raises(ValueError, match="u_c"):
        Weights("6.21", 0.3, 1.5).evaluate(ctx())


def test_6_37():
    a, lam, _ = Weights("6.37", 0.3, 1.5).evaluate(ctx(), UC)
    # 0.3*2/(1 + 5)^2 = 0.6/36; 0.3*0.5/(1 + 0)^2 = 0.15; 0.3*1/(1 + 9)^2 = 0.003 (u_c plays no part)
    np.testing.assert_allclose(a, [0.6 / 36, 0.15, 0.003], rtol=1e-14)
    np.testing.assert_allclose(lam, [3.0, 0.75, 1.5], rtol=1e-15)
    a2, _, _ = Weights("6.37", 0.3, 1.5).evaluate(ctx())  # no u_c needed
    np.testing.assert_allclose(a2, a)


def test_6_21_and_6_37_differ_only_by_u_c():
    uc0 = np.zeros(3)
    a21, _, _ = Weights("6.21", 0.3, 1.5).evaluate(ctx(), uc0)
    a37, _, _ = Weights("6.37", 0.3, 1.5).evaluate(ctx(), uc0)
    np.testing.assert_allclose(a21, a37, rtol=1e-15)


@pytest.mark.parametrize("schedule", ["4.6", "6.21", "6.37"])
def test_diverged_error_gives_zero_weights(schedule):
    """|e(k-1)| = inf (a diverged loop) keeps the law well-posed: both weights 0, not inf/nan."""
    a, lam, _ = Weights(schedule, 0.3, 1.5).evaluate(ctx(e=[np.inf, np.nan, 1.0]), UC)
    assert a[0] == 0 and lam[0] == 0 and a[1] == 0 and lam[1] == 0
    assert a[2] > 0 and lam[2] == 1.5


def test_user_schedule_values_and_invalid_values():
    def alpha(c):
        return np.array([0.25, -1.0, np.nan])

    a, lam, ev = Weights("4.6", alpha, 1.5).evaluate(ctx(), UC, law="dual-projection")
    np.testing.assert_array_equal(a, [0.25, 0.0, 0.0])
    np.testing.assert_allclose(lam, [3.0, 0.75, 1.5])
    assert [(e.run, e.kind) for e in ev] == [(1, "weight-invalid"), (2, "weight-invalid")]
    assert all(e.k == 7 and "dual-projection" in e.message and "alpha" in e.message for e in ev)


def test_user_schedule_for_lam():
    a, lam, ev = Weights("constant", 0.3, lambda c: 2.0 * np.abs(c.e_prev)).evaluate(ctx(), UC)
    np.testing.assert_array_equal(a, [0.3, 0.3, 0.3])
    np.testing.assert_allclose(lam, [4.0, 1.0, 2.0])
    assert ev == []


def test_is_zero():
    assert Weights("constant", 0, 0).is_zero()
    assert Weights("4.6", 0.0, 0.0).is_zero()
    assert not Weights("constant", 0, 1e-9).is_zero()
    assert not Weights("constant", 1e-9, 0).is_zero()
    assert not Weights("constant", lambda c: 0.0, 0).is_zero()
    assert not Weights("constant", 0, lambda c: 0.0).is_zero()


def test_config():
    def my_alpha(c):
        return 0.1

    assert Weights("6.37", 0.5, 2).config() == {"schedule": "6.37", "alpha": 0.5, "lam": 2.0}
    assert Weights("4.6", my_alpha, 2).config() == {"schedule": "4.6", "alpha": "my_alpha", "lam": 2.0}
    assert Weights("4.6", 1, lambda c: 0.0).config()["lam"] == "<lambda>"


@pytest.mark.parametrize("bad", ["4.7", "", None, 4.6])
def test_unknown_schedule(bad):
    with pytest.raises(ConfigError) as ei:
        Weights(bad, 0.1, 1.0)
    assert ei.value.field == "schedule"


@pytest.mark.parametrize("field, kw", [("alpha", dict(alpha=-0.1, lam=1.0)), ("lam", dict(alpha=0.1, lam=np.nan)),
                                       ("alpha", dict(alpha="x", lam=1.0))])
def test_bad_weights_name_the_field(field, kw):
    with pytest.raises(ConfigError) as ei:
        Weights("constant", **kw)
    assert ei.value.field == field


def test_unknown_schedule_message_lists_the_known_ones():
    with pytest.raises(ConfigError) as ei:
        Weights("4.7", 0.1, 1.0)
    assert ei.value.message == "unknown schedule '4.7'; known: constant, 4.6, 4.28, 6.21, 6.37"


def test_6_21_needs_u_c_message():
    with pytest.raises(ValueError, match=r"^schedule 6\.21 needs u_c$"):
        Weights("6.21", 0.3, 1.5).evaluate(ctx())


def test_config_of_a_callable_without_a_name():
    class Schedule:
        def __call__(self, c):
            return 0.1

    assert Weights("4.6", Schedule(), 1.0).config()["alpha"] == "callable"


def test_invalid_user_values_name_the_weight():
    _, _, ev = Weights("constant", lambda c: -np.ones(3), 0.2).evaluate(ctx(), UC)
    assert [e.data["weight"] for e in ev] == ["alpha"] * 3
    _, _, ev = Weights("constant", 0.2, lambda c: np.full(3, np.inf)).evaluate(ctx(), UC)
    assert [e.data["weight"] for e in ev] == ["lam"] * 3


def test_huge_u_c_does_not_warn():
    """u_c^2 overflows to inf for |u_c| > 1e154: alpha -> 0, silently (a RuntimeWarning is an error here)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        a, _, _ = Weights("6.21", 0.3, 1.5).evaluate(ctx(), np.array([1e200, 1.0, 0.0]))
    assert a[0] == 0.0 and a[1] == pytest.approx(0.15 / 4)  # 0.3 * 0.5 / (1 + 0 + 1)^2


def test_event_message_without_a_law_name():
    _, _, ev = Weights("constant", lambda c: -np.ones(3), 0.2).evaluate(ctx(), UC)
    assert ev[0].message.startswith(": user schedule for alpha returned")


# --- session 35: the survivors of the weights module's fresh run ---------------------------------

def test_6_37_printed():
    """(6.37) as printed, alpha = rho |e| (1 + z'z)^2 (the growing reading), against hand-computed values."""
    a, lam, ev = Weights("6.37-printed", 0.3, 1.5).evaluate(ctx(), UC)
    # 0.3*2*(1 + 5)^2 = 0.6*36 = 21.6; 0.3*0.5*(1 + 0)^2 = 0.15; 0.3*1*(1 + 9)^2 = 30 (u_c plays no part)
    np.testing.assert_allclose(a, [21.6, 0.15, 30.0], rtol=1e-14)
    np.testing.assert_allclose(lam, [3.0, 0.75, 1.5], rtol=1e-15)  # 1.5 * |e|, as (6.37)'s K |e|
    assert ev == []
    # z'z = 1 + 1 = 2 and |e| = 4: 0.5*4*(1 + 2)^2 = 18 (the factor (1 + z'z) squared, not cubed or cancelled)
    a, _, _ = Weights("6.37-printed", 0.5, 1.0).evaluate(ctx(e=[4.0], z=[[1.0, -1.0]]))
    np.testing.assert_allclose(a, [18.0], rtol=1e-15)


def test_constant_at_zero_and_diverged_error():
    """The constant schedule: |e(k-1)| = 0 gives the gains themselves; a diverged |e| (inf, nan) gives 0."""
    a, lam, _ = Weights("constant", 0.3, 1.5).evaluate(ctx(e=[0.0, np.inf, np.nan]), UC)
    # 0.3 + 0*0 = 0.3; 0.3 + 0*inf = nan -> 0; 0.3 + 0*nan = nan -> 0 (the same for lam = 1.5)
    np.testing.assert_array_equal(a, [0.3, 0.0, 0.0])
    np.testing.assert_array_equal(lam, [1.5, 0.0, 0.0])


def test_constant_negative_zero_comes_back_positive():
    """A weight given as -0.0 (allowed: it is not < 0) comes back as +0.0: -0.0 + 0.0*|e| = +0.0."""
    w = Weights("constant", -0.0, -0.0)
    assert np.signbit(w.alpha) and np.signbit(w.lam)  # kept as given by the check
    a, lam, _ = w.evaluate(ctx(), UC)
    np.testing.assert_array_equal(a, [0.0, 0.0, 0.0])
    assert not np.signbit(a).any() and not np.signbit(lam).any()  # so 1/alpha is +inf, not -inf


@pytest.mark.parametrize("kw, message", [
    (dict(alpha="x", lam=1.0), "must be a number or a callable, got 'x'"),
    (dict(alpha=0.1, lam=np.inf), "must be finite, got inf"),
    (dict(alpha=-0.25, lam=1.0), "must be >= 0, got -0.25"),
])
def test_bad_weight_messages(kw, message):
    with pytest.raises(ConfigError) as ei:
        Weights("constant", **kw)
    assert ei.value.message == message


def test_weight_value_defaults():
    """weight_value names the weight "alpha" and no law unless told."""
    v, ev = weight_value(lambda c: np.array([0.5, -1.0, 0.25]), ctx())
    np.testing.assert_array_equal(v, [0.5, 0.0, 0.25])
    assert len(ev) == 1 and ev[0].data["weight"] == "alpha"
    assert ev[0].message.startswith(": user schedule for alpha returned ")


def test_weight_value_of_a_constant():
    """A constant (not a callable) weight: R copies of it as floats, no events."""
    v, ev = weight_value(2, ctx())
    assert v.dtype == np.float64
    np.testing.assert_array_equal(v, [2.0, 2.0, 2.0])
    assert ev == []


def test_user_schedule_zero_is_valid():
    """A user schedule returning exactly 0 gives 0 and no event (only < 0 or non-finite is invalid)."""
    a, lam, ev = Weights("constant", lambda c: np.array([0.0, 0.5, 0.0]), 0.2).evaluate(ctx(), UC)
    np.testing.assert_array_equal(a, [0.0, 0.5, 0.0])
    assert ev == []


def test_user_schedule_of_integers_gives_floats():
    """A user schedule returning integers gives float weights (and the invalid one becomes 0.0)."""
    v, ev = weight_value(lambda c: np.array([1, -2, 3]), ctx(), "lam", "dual")
    assert v.dtype == np.float64
    np.testing.assert_array_equal(v, [1.0, 0.0, 3.0])
    assert [e.data for e in ev] == [{"weight": "lam", "value": -2.0}]
    assert type(ev[0].data["value"]) is float


def test_invalid_user_values_data():
    """The weight-invalid event's data: the weight's name and the value, a float if finite, else its text."""
    _, _, ev = Weights("constant", lambda c: np.array([-1.5, np.nan, -np.inf]), 0.2).evaluate(ctx(), UC)
    assert [e.data for e in ev] == [{"weight": "alpha", "value": -1.5}, {"weight": "alpha", "value": "nan"},
                                    {"weight": "alpha", "value": "-inf"}]
    assert type(ev[0].data["value"]) is float


def test_user_schedule_does_not_warn():
    """A user schedule whose numpy arithmetic overflows or divides by 0 raises no floating-point warning."""
    import warnings

    def alpha(c):
        return np.array([1.0, 1.0, 1e300]) / np.array([0.0, 2.0, 1e-300])  # inf, 0.5, inf

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        a, _, ev = Weights("constant", alpha, 0.2).evaluate(ctx(), UC)
    np.testing.assert_array_equal(a, [0.0, 0.5, 0.0])
    assert [e.data["value"] for e in ev] == ["inf", "inf"]
