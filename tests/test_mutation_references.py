"""Value tests of dualopt.references: every reference at hand-chosen k, every accepted form, every error."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dualopt import references as R
from dualopt.errors import ConfigError

K = np.array([0, 1, 49, 50, 51, 99, 100, 149, 150])


def test_square_wave_3_40():
    np.testing.assert_array_equal(R.square_wave()(K), [1, 1, 1, -1, -1, -1, 1, 1, -1])
    np.testing.assert_array_equal(R.square_wave(3, 2.5)(np.arange(7)), [2.5, 2.5, 2.5, -2.5, -2.5, -2.5, 2.5])
    assert R.square_wave(4)(np.array([3, 4])).dtype == float
    assert "period 50, amplitude 1.0" in R.square_wave().description


def test_unit_pulse():
    np.testing.assert_array_equal(R.unit_pulse()(K), [1, 1, 1, 0, 0, 0, 1, 1, 0])
    np.testing.assert_array_equal(R.unit_pulse(2)(np.arange(6)), [1, 1, 0, 0, 1, 1])
    assert "50 on / 50 off" in R.unit_pulse().description


def test_constant_zero_sine_step():
    np.testing.assert_array_equal(R.constant(2.5)(np.arange(3)), [2.5, 2.5, 2.5])
    assert R.constant()(np.arange(2)).tolist() == [1.0, 1.0]
    assert R.constant(3.0)(np.zeros((2, 2), int)).shape == (2, 2)
    assert R.zero()(np.arange(4)).tolist() == [0, 0, 0, 0]
    assert R.zero().description == "zero (regulation)"
    np.testing.assert_allclose(R.sine(4, 2.0)(np.arange(5)), [0, 2, 0, -2, 0], atol=1e-12)
    np.testing.assert_allclose(R.sine(8, 1.0, np.pi / 2)(np.array([0, 2])), [1, 0], atol=1e-12)
    np.testing.assert_allclose(R.sine()(np.array([25])), [0], atol=1e-12)  # default period 50
    np.testing.assert_allclose(R.sine()(np.array([12.5])), [1], atol=1e-12)  # default amplitude 1, phase 0
    np.testing.assert_array_equal(R.step(2.0, 3)(np.arange(5)), [0, 0, 0, 2, 2])
    np.testing.assert_array_equal(R.step()(np.arange(3)), [0, 1, 1])  # defaults: 1 from k = 1
    assert R.step(2.0, 3).description == "step to 2.0 at k = 3"


def test_from_array_and_callable():
    ref = R.from_array([5.0, 6.0, 7.0])
    np.testing.assert_array_equal(ref(np.array([0, 1, 2, 3, 4, 10])), [5, 5, 6, 7, 7, 7])
    assert ref.description == "user array of length 3"
    np.testing.assert_array_equal(R.from_callable(lambda k: 2.0 * k)(np.arange(3)), [0, 2, 4])
    np.testing.assert_array_equal(R.from_callable(lambda k: 1.5)(np.arange(3)), [1.5, 1.5, 1.5])

    def scalar_only(k):
        return float(k) if k < 2 else -1.0  # fails on arrays: evaluated element by element

    np.testing.assert_array_equal(R.from_callable(scalar_only)(np.arange(4)), [0, 1, -1, -1])
    assert R.from_callable(scalar_only).description == "scalar_only"


@pytest.mark.parametrize("bad", [[], [[1.0]], [1.0, np.nan], [np.inf]])
def test_from_array_errors(bad):
    with pytest.raises(ConfigError) as ei:
        R.from_array(bad)
    assert ei.value.field == "reference"


def test_make_reference_forms(tmp_path):
    k = np.arange(4)
    np.testing.assert_array_equal(R.make_reference("square-wave:2")(k), [1, 1, -1, -1])
    np.testing.assert_array_equal(R.make_reference("square-wave:period=2,amplitude=3")(k), [3, 3, -3, -3])
    np.testing.assert_array_equal(R.make_reference("constant:2.5")(k), [2.5] * 4)
    np.testing.assert_array_equal(R.make_reference("pulse")(np.array([0, 50])), [1, 0])
    np.testing.assert_array_equal(R.make_reference({"name": "step", "value": 2, "from_k": 2})(k), [0, 0, 2, 2])
    np.testing.assert_array_equal(R.make_reference({"values": [1, 2]})(k), [1, 1, 2, 2])
    np.testing.assert_array_equal(R.make_reference([4.0, 5.0])(k), [4, 4, 5, 5])
    np.testing.assert_array_equal(R.make_reference((4.0, 5.0))(k), [4, 4, 5, 5])
    np.testing.assert_array_equal(R.make_reference(np.array([4.0]))(k), [4, 4, 4, 4])
    np.testing.assert_array_equal(R.make_reference(lambda kk: -kk)(k), [0, -1, -2, -3])
    (tmp_path / "r.toml").write_text('[reference]\nname = "constant"\nvalue = 7\n')
    np.testing.assert_array_equal(R.make_reference(str(tmp_path / "r.toml"))(k), [7] * 4)
    (tmp_path / "r.json").write_text(json.dumps({"values": [1, 3]}))
    np.testing.assert_array_equal(R.make_reference(str(tmp_path / "r.json"))(k), [1, 1, 3, 3])
    (tmp_path / "r.csv").write_text("1,2,3\n")
    np.testing.assert_array_equal(R.make_reference(str(tmp_path / "r.csv"))(k), [1, 1, 2, 3])
    (tmp_path / "r.txt").write_text("9\n8\n")
    np.testing.assert_array_equal(R.load_reference_file(tmp_path / "r.txt")(k), [9, 9, 8, 8])
    (tmp_path / "s.toml").write_text('name = "sine"\nperiod = 4\n')
    np.testing.assert_allclose(R.make_reference(str(tmp_path / "s.toml"))(np.array([1])), [1.0])


@pytest.mark.parametrize("spec, field, text", [
    ("no-such", "reference", "unknown reference 'no-such'; known: square-wave, pulse, constant, zero, sine, step "
                             "(or a .toml/.json/.csv/.txt file)"),
    ("square-wave:period=2,3", "reference", "bad argument '3' in 'square-wave:period=2,3'; use KEY=VALUE"),
    ("square-wave:period=x", "reference", "bad argument 'period=x' in 'square-wave:period=x': the value must be a number"),
    ("square-wave:width=2", "reference.width", "not an option of 'square-wave'; accepted: period, amplitude"),
    ("zero:1", "reference", "bad argument '1' in 'zero:1'; use KEY=VALUE"),
    ({"name": "zero", "value": 1}, "reference.value", "not an option of 'zero'; accepted: (none)"),
    ({"name": "nope"}, "reference.name", "unknown reference 'nope'; known: square-wave, pulse, constant, zero, sine, step"),
    ({"values": [1], "name": "x"}, "reference", "an array reference is {values = [...]} alone"),
    (3.5, "reference", "cannot make a reference from 3.5"),
    ("square-wave:0", "reference.period", "must be a positive integer, got 0"),
    ("square-wave:2.5", "reference.period", "must be a positive integer, got 2.5"),
    ({"name": "square-wave", "period": "a"}, "reference.period", "must be a positive integer, got 'a'"),
    ("constant:1e999", "reference.value", "must be finite, got inf"),
    ({"name": "constant", "value": "a"}, "reference.value", "must be a number, got 'a'"),
    ({"name": "sine", "phase": float("nan")}, "reference.phase", "must be finite, got nan"),
    ({"name": "sine", "amplitude": float("inf")}, "reference.amplitude", "must be finite, got inf"),
    ({"name": "step", "from_k": "x"}, "reference.from_k", "must be an integer, got 'x'"),
])
def test_make_reference_errors(spec, field, text):
    with pytest.raises(ConfigError) as ei:
        R.make_reference(spec)
    assert (ei.value.field, ei.value.message) == (field, text)


def test_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        R.make_reference(str(tmp_path / "missing.toml"))
    (tmp_path / "bad.csv").write_text("a,b\n")
    with pytest.raises(ConfigError, match="not a column of numbers"):
        R.make_reference(str(tmp_path / "bad.csv"))
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(ConfigError, match="cannot parse"):
        R.make_reference(str(tmp_path / "bad.json"))
    (tmp_path / "bad.toml").write_text("= 1")
    with pytest.raises(ConfigError, match="cannot parse"):
        R.make_reference(str(tmp_path / "bad.toml"))


def test_reference_options():
    assert R.reference_options("square-wave") == {"period": 50, "amplitude": 1.0}
    assert R.reference_options("sine") == {"period": 50, "amplitude": 1.0, "phase": 0.0}
    assert R.reference_options("zero") == {}


def test_period_one_is_allowed():
    np.testing.assert_array_equal(R.square_wave(1)(np.arange(4)), [1, -1, 1, -1])
    np.testing.assert_array_equal(R.unit_pulse(1)(np.arange(4)), [1, 0, 1, 0])


def test_descriptions():
    assert R.constant(2.5).description == "constant 2.5"
    assert R.sine(40, 2.0, 0.5).description == "sine, period 40, amplitude 2.0, phase 0.5"

    class Fn:
        def __call__(self, k):
            return np.zeros(np.shape(k))

    assert R.from_callable(Fn()).description == "user callable"


@pytest.mark.parametrize("make, field", [
    (lambda: R.square_wave(2, "x"), "reference.amplitude"), (lambda: R.square_wave(0), "reference.period"),
    (lambda: R.unit_pulse(-1), "reference.period"), (lambda: R.sine(0), "reference.period"),
    (lambda: R.sine(4, "a"), "reference.amplitude"), (lambda: R.step("a"), "reference.value"),
    (lambda: R.constant(np.nan), "reference.value"),
])
def test_option_errors_name_the_option(make, field):
    with pytest.raises(ConfigError) as ei:
        make()
    assert ei.value.field == field


def test_from_array_messages_and_dtype():
    with pytest.raises(ConfigError) as ei:
        R.from_array([])
    assert ei.value.message == "an array reference must be a non-empty 1-D list"
    with pytest.raises(ConfigError) as ei:
        R.from_array([1.0, np.inf])
    assert ei.value.message == "array reference must be finite"
    assert R.from_array([1, 2])(np.arange(3)).dtype == float


def test_from_callable_array_function_paths():
    """A vectorised callable is called once with the array (it fails on a plain int)."""
    ref = R.from_callable(lambda k: 2.0 * k + 0 * k.mean())
    np.testing.assert_array_equal(ref(np.arange(3)), [0, 2, 4])
    const = R.from_callable(lambda k: 1.5 + 0 * k.mean())  # a scalar result is broadcast to k's shape
    out = const(np.arange(3))
    assert out.shape == (3,) and out.tolist() == [1.5, 1.5, 1.5]
    assert R.from_callable(lambda k: k * 2)(np.arange(3)).dtype == float
    k2 = np.arange(4).reshape(2, 2)

    def scalar_only(k):
        return float(k) + 0.5 if not hasattr(k, "shape") or k.shape == () else [][0]

    np.testing.assert_array_equal(R.from_callable(scalar_only)(k2), [[0.5, 1.5], [2.5, 3.5]])


def test_file_errors_name_the_field(tmp_path):
    cases = {"missing.toml": None, "bad.csv": "a,b\n", "bad.json": "{", "bad.toml": "= 1"}
    for name, text in cases.items():
        if text is not None:
            (tmp_path / name).write_text(text)
        with pytest.raises(ConfigError) as ei:
            R.load_reference_file(tmp_path / name)
        assert ei.value.field == "reference", name


def test_text_file_of_numbers_on_one_line(tmp_path):
    (tmp_path / "r.txt").write_text("9 8\n")
    np.testing.assert_array_equal(R.load_reference_file(tmp_path / "r.txt")(np.arange(3)), [9, 9, 8])


def test_table_without_a_name():
    with pytest.raises(ConfigError) as ei:
        R.make_reference({"period": 3})
    assert ei.value.field == "reference.name" and ei.value.message.startswith("unknown reference None")


def test_argument_with_two_equals_signs():
    with pytest.raises(ConfigError) as ei:
        R.make_reference("square-wave:period==2")
    assert ei.value.message == "bad argument 'period==2' in 'square-wave:period==2': the value must be a number"
