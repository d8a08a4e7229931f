"""Plants: open loop vs scipy.signal.lfilter, schedules, noise, catalogue, bad input."""

import numpy as np
import pytest
from scipy.signal import lfilter

from dualopt.errors import ConfigError
from dualopt.plants import DARMAPlant
from dualopt.registry import PLANTS, load_all


@pytest.mark.parametrize("a,b", [([0.5], [1.0]), ([1.9662, -1.0348], [0.271, -0.271]), ([0.2, 0.1, -0.3], [1.0, 0.5])])
def test_open_loop_equals_lfilter(a, b):
    rng = np.random.default_rng(1)
    u = rng.standard_normal(200)
    plant = DARMAPlant(a, b)
    y = plant.open_loop(u)  # y(1..N) from u(0..N-1)
    # y(k) = sum a_i y(k-i) + sum b_j u(k-j): transfer function q^-1 B'(q^-1) / A(q^-1);
    # lfilter's output j is y(j) with input j = u(j), so y(1..N-1) = ref[1:]
    ref = lfilter(np.concatenate([[0.0], b]), np.concatenate([[1.0], -np.asarray(a)]), u)
    np.testing.assert_allclose(y[:-1], ref[1:], rtol=1e-10, atol=1e-10)


def test_schedule_switches_after_k():
    plant = PLANTS["eq7.30"]()
    np.testing.assert_array_equal(plant.theta_at(230), [0.7, 0.5])
    np.testing.assert_array_equal(plant.theta_at(231), [1.1, 0.8])


def test_catalogue_holds_thesis_plants():
    load_all()
    for name in ["eq3.8", "eq3.37", "eq5.19", "eq6.36", "eq7.30", "eq7.31"]:
        assert name in PLANTS
    p = PLANTS["eq6.36"]()
    # (6.36): poles 1.1 and 0.9, zero -2 (nonminimum phase)
    np.testing.assert_allclose(sorted(np.roots([1.0, -p.a[0], -p.a[1]])), [0.9, 1.1])
    np.testing.assert_allclose(np.roots(p.b), [-2.0])


def test_noise_is_seeded():
    plant = DARMAPlant([0.5], [1.0], noise_std=0.1)
    u = np.ones(20)
    y1 = plant.open_loop(u, rng=np.random.default_rng(3))
    y2 = plant.open_loop(u, rng=np.random.default_rng(3))
    y3 = plant.open_loop(u, rng=np.random.default_rng(4))
    np.testing.assert_array_equal(y1, y2)
    assert not np.allclose(y1, y3)
    with pytest.raises(ConfigError, match="seed"):
        plant.open_loop(u)


def test_disturbance_adds_to_output():
    u = np.zeros(5)
    y = DARMAPlant([0.0], [1.0], disturbance=lambda k: 1.0 if k >= 3 else 0.0).open_loop(u)
    np.testing.assert_array_equal(y, [0, 0, 1, 1, 1])


@pytest.mark.parametrize("kwargs,field", [
    ({"a": [], "b": [1.0]}, "plant.a"),
    ({"a": [1.0], "b": []}, "plant.b"),
    ({"a": [np.nan], "b": [1.0]}, "plant.a"),
    ({"a": [0.5], "b": [1.0], "noise_std": -1}, "noise_std"),
    ({"a": [0.5], "b": [1.0], "schedule": [(10, [1.0, 2.0], [1.0])]}, "plant.schedule[0]"),
])
def test_bad_plant_input(kwargs, field):
    with pytest.raises(ConfigError) as exc:
        DARMAPlant(**kwargs)
    assert exc.value.field == field
