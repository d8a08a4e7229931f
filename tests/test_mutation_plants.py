"""Value tests of dualopt.plants: outputs, open-loop runs, schedules, disturbances and every error field."""

from __future__ import annotations

import numpy as np
import pytest

from dualopt import plants as P
from dualopt.errors import ConfigError
from dualopt.plants import DARMAPlant, StepDisturbance, make_plant, plant_from_spec


def test_output_3_2_by_hand():
    pl = DARMAPlant([0.5, -0.2], [1.0, 0.3])
    h = np.array([[1.0, 2.0, 3.0, 4.0], [0.0, 0.0, 1.0, 0.0]])  # [y(k-1), y(k-2), u(k-1), u(k-2)]
    # 0.5*1 - 0.2*2 + 1*3 + 0.3*4 = 4.3; and b1 alone = 1
    np.testing.assert_allclose(pl.output(1, h), [4.3, 1.0], rtol=1e-15)
    assert (pl.n, pl.m, pl.p) == (2, 2, 4)
    np.testing.assert_array_equal(pl.theta, [0.5, -0.2, 1.0, 0.3])


def test_open_loop_by_hand():
    pl = DARMAPlant([0.5], [1.0, 2.0])
    # y(1) = 0.5 y(0) + u(0) + 2 u(-1) with y(0) = 1, u(-1) = 0.5: 0.5 + 1 + 1 = 2.5
    # y(2) = 0.5*2.5 + u(1) + 2 u(0) = 1.25 + 0 + 2 = 3.25; y(3) = 1.625 + 3 + 0 = 4.625
    y = pl.open_loop([1.0, 0.0, 3.0], y_init=[1.0], u_init=[0.5])
    np.testing.assert_allclose(y, [2.5, 3.25, 4.625], rtol=1e-15)
    np.testing.assert_allclose(pl.open_loop([1.0, 0.0]), [1.0, 2.5])  # zero initial state
    y2 = DARMAPlant([0.5, 0.25], [1.0]).open_loop([0.0, 0.0], y_init=[1.0, 2.0])
    np.testing.assert_allclose(y2, [0.5 + 0.5, 0.5 * 1.0 + 0.25 * 1.0])  # y(1) = 0.5 y(0) + 0.25 y(-1)


def test_schedule_switches_at_k_first():
    pl = DARMAPlant([0.7], [0.5], schedule=[(231, [1.1], [0.8])])
    np.testing.assert_array_equal(pl.theta_at(230), [0.7, 0.5])
    np.testing.assert_array_equal(pl.theta_at(231), [1.1, 0.8])
    np.testing.assert_array_equal(pl.theta_at(500), [1.1, 0.8])
    assert pl.schedule == [(231, [1.1], [0.8])]
    pl2 = DARMAPlant([0.7], [0.5], schedule=[{"from_k": 20, "a": [0.1], "b": [0.2]},
                                             (10, [0.3], [0.4])])  # sorted by k
    assert pl2.schedule == [(10, [0.3], [0.4]), (20, [0.1], [0.2])]
    np.testing.assert_array_equal(pl2.theta_at(15), [0.3, 0.4])
    np.testing.assert_array_equal(pl2.theta_at(25), [0.1, 0.2])
    np.testing.assert_array_equal(pl2.theta_at(9), [0.7, 0.5])
    assert float(pl2.output(20, np.array([[1.0, 1.0]]))[0]) == pytest.approx(0.3)


def test_disturbances():
    h = np.zeros((1, 2))
    assert DARMAPlant([0.5], [1.0], disturbance=0.25).output(3, h)[0] == 0.25
    step = DARMAPlant([0.5], [1.0], disturbance={"step": 2.0, "from_k": 5})
    assert step.output(4, h)[0] == 0.0 and step.output(5, h)[0] == 2.0
    assert isinstance(step.disturbance, StepDisturbance)
    assert step.config()["disturbance"] == {"step": 2.0, "from_k": 5}
    fn = DARMAPlant([0.5], [1.0], disturbance=lambda k: 0.1 * k)
    assert fn.output(3, h)[0] == pytest.approx(0.3) and fn.config()["disturbance"] == "callable"
    assert DARMAPlant([0.5], [1.0], disturbance="1.5").disturbance_at(0) == 1.5


def test_noise_is_seeded_and_needs_an_rng():
    pl = DARMAPlant([0.5], [1.0], noise_std=0.1)
    h = np.zeros((3, 2))
    a = pl.output(1, h, np.random.default_rng(5))
    np.testing.assert_allclose(a, 0.1 * np.random.default_rng(5).standard_normal(3), rtol=1e-15)
    with pytest.raises(ConfigError) as ei:
        pl.output(1, h)
    assert (ei.value.field, ei.value.message) == ("seed", "a noisy plant needs an rng or seed")
    assert DARMAPlant([0.5], [1.0]).output(1, h).tolist() == [0.0, 0.0, 0.0]  # no rng needed


def test_config():
    pl = DARMAPlant([0.5], [1.0, 0.2], noise_std=0.05, disturbance=0.5, name="mine")
    assert pl.config() == {"name": "mine", "a": [0.5], "b": [1.0, 0.2], "schedule": [], "noise_std": 0.05,
                           "disturbance": 0.5}
    assert DARMAPlant([0.5], [1.0]).name == "custom"


@pytest.mark.parametrize("kw, field, text", [
    (dict(a=[], b=[1.0]), "plant.a", "needs at least 1 entries (order >= 1), got 0"),
    (dict(a=[0.5], b=[[1.0]]), "plant.b", "must be one-dimensional, got shape (1, 1)"),
    (dict(a=[0.5], b=[0.0, 0.0]), "plant.b", "all zero, got [0.0, 0.0]: the input never reaches the output"),
    (dict(a=[np.nan], b=[1.0]), "plant.a", "must be finite, got [nan]"),
    (dict(a="x", b=[1.0]), "plant.a", "must be a list of numbers, got 'x'"),
    (dict(a=[0.5], b=[1.0], noise_std=-1), "noise_std", "must be finite and >= 0, got -1.0"),
    (dict(a=[0.5], b=[1.0], noise_std=np.inf), "noise_std", "must be finite and >= 0, got inf"),
    (dict(a=[0.5], b=[1.0], noise_std="x"), "noise_std", "must be a number, got 'x'"),
    (dict(a=[0.5], b=[1.0], disturbance="x"), "disturbance", "must be a number or callable, got 'x'"),
    (dict(a=[0.5], b=[1.0], disturbance=np.nan), "disturbance", "must be finite"),
    (dict(a=[0.5], b=[1.0], schedule=[(5, [0.1, 0.2], [1.0])]), "plant.schedule[0]",
     "orders must stay (n, m) = (1, 1)"),
    (dict(a=[0.5], b=[1.0], schedule=[(5, [0.1], [1.0, 2.0])]), "plant.schedule[0]",
     "orders must stay (n, m) = (1, 1)"),
    (dict(a=[0.5], b=[1.0], schedule=[(5, [0.1])]), "plant.schedule[0]", "must be (k_first, a, b) or {from_k, a, b}"),
    (dict(a=[0.5], b=[1.0], schedule=[("x", [0.1], [1.0])]), "plant.schedule[0]",
     "must be (k_first, a, b) or {from_k, a, b}"),
    (dict(a=[0.5], b=[1.0], schedule=[(1, [0.1], [1.0]), {"from_k": 2, "a": [1]}]), "plant.schedule[1]",
     "a change is {from_k, a, b}, got keys ['a', 'from_k']"),
    (dict(a=[0.5], b=[1.0], schedule=[(1, [np.nan], [1.0])]), "plant.schedule[0].a", "must be finite, got [nan]"),
    (dict(a=[0.5], b=[1.0], schedule=[(1, [0.1], [np.inf])]), "plant.schedule[0].b", "must be finite, got [inf]"),
])
def test_plant_errors(kw, field, text):
    with pytest.raises(ConfigError) as ei:
        DARMAPlant(**kw)
    assert (ei.value.field, ei.value.message) == (field, text)


@pytest.mark.parametrize("d, field, text", [
    ({"step": 1.0}, "disturbance", "a step disturbance is {step = <number>, from_k = <int>}, got {'step': 1.0}"),
    ({"step": "x", "from_k": 1}, "disturbance", "step must be a number and from_k an integer, got {'step': 'x', 'from_k': 1}"),
    ({"step": 1.0, "from_k": "x"}, "disturbance", "step must be a number and from_k an integer, got {'step': 1.0, 'from_k': 'x'}"),
    ({"step": np.inf, "from_k": 1}, "disturbance.step", "must be finite"),
])
def test_step_disturbance_errors(d, field, text):
    with pytest.raises(ConfigError) as ei:
        StepDisturbance.from_dict(d)
    assert (ei.value.field, ei.value.message) == (field, text)


def test_catalogue_defaults():
    pl = make_plant("eq7.30")
    assert pl.name == "eq7.30" and pl.defaults == {"theta0": [1.0, 0.2], "y_init": [0.5]}
    assert pl.schedule == [(231, [1.1], [0.8])]
    assert make_plant("eq7.30", {"schedule_override": []}).schedule == []
    noisy = make_plant("eq3.37", {"noise_std": 0.2, "disturbance": 0.1})
    assert noisy.noise_std == 0.2 and noisy.disturbance == 0.1 and noisy.defaults["P0"] == 10.0
    assert P.PLANTS["eq3.8"].defaults == {"theta0": [0.0, 0.0, 0.1, 0.0], "P0": 10000.0}


def test_plant_from_spec_values_and_defaults():
    pl = plant_from_spec({"a": [0.5], "b": [1.0], "theta0": [0, 1], "P0": 5, "y_init": [1, 2, 3], "name": "x",
                          "noise_std": 0.1, "disturbance": {"step": 1, "from_k": 3},
                          "schedule": [{"from_k": 4, "a": [0.2], "b": [2.0]}]})
    assert pl.defaults == {"theta0": [0.0, 1.0], "P0": 5.0, "y_init": [1.0, 2.0, 3.0]}
    assert isinstance(pl.defaults["P0"], float) and pl.name == "x" and pl.noise_std == 0.1
    assert pl.schedule == [(4, [0.2], [2.0])] and pl.disturbance_at(3) == 1.0
    bare = plant_from_spec({"a": [0.5], "b": [1.0], "schedule": None})
    assert bare.defaults == {} and bare.name == "custom" and bare.schedule == []


@pytest.mark.parametrize("spec, field, text", [
    ([1, 2], "plant", "an inline plant is a table {a = [...], b = [...], ...}, got [1, 2]"),
    ({"a": [1], "b": [1], "c": 1}, "plant.c",
     "unknown plant field; known: name, a, b, schedule, noise_std, disturbance, theta0, P0, y_init"),
    ({"a": [1]}, "plant.b", "required: an inline plant needs both a = [a1..an] and b = [b1..bm]"),
    ({"b": [1]}, "plant.a", "required: an inline plant needs both a = [a1..an] and b = [b1..bm]"),
    ({"a": [1], "b": [1], "name": 3}, "plant.name", "must be a string, got 3"),
    ({"a": [1], "b": [1], "theta0": [1]}, "plant.theta0", "needs n + m = 2 entries, got 1"),
    ({"a": [1], "b": [1], "theta0": [1, np.nan]}, "plant.theta0", "must be finite, got [1.0, nan]"),
    ({"a": [1], "b": [1], "P0": 0}, "plant.P0", "must be a number > 0 (P(0) = P0 * I), got 0"),
    ({"a": [1], "b": [1], "P0": True}, "plant.P0", "must be a number > 0 (P(0) = P0 * I), got True"),
    ({"a": [1], "b": [1], "P0": "1"}, "plant.P0", "must be a number > 0 (P(0) = P0 * I), got '1'"),
    ({"a": [1], "b": [1], "P0": float("inf")}, "plant.P0", "must be a number > 0 (P(0) = P0 * I), got inf"),
    ({"a": [1], "b": [1], "y_init": [1, 2, 3, 4]}, "plant.y_init", "at most 3 past outputs"),
    ({"a": [1], "b": [1], "y_init": [np.nan]}, "plant.y_init", "must be finite, got [nan]"),
    ({"a": [1], "b": [1], "noise_std": -1}, "plant.noise_std", "must be finite and >= 0, got -1.0"),
    ({"a": [], "b": [1]}, "plant.a", "needs at least 1 entries (order >= 1), got 0"),
])
def test_plant_from_spec_errors(spec, field, text):
    with pytest.raises(ConfigError) as ei:
        plant_from_spec(spec)
    assert (ei.value.field, ei.value.message) == (field, text)


def test_spec_errors_inside_another_field():
    with pytest.raises(ConfigError) as ei:
        plant_from_spec({"a": [1], "b": [1], "noise_std": -1}, where="sweep.plant")
    assert ei.value.field == "sweep.plant.noise_std"
    with pytest.raises(ConfigError) as ei:
        plant_from_spec({"a": [1], "b": [np.nan]}, where="sweep.plant")
    assert ei.value.field == "sweep.plant.b"


def test_two_changes_at_the_same_k_keep_their_order():
    pl = DARMAPlant([0.7], [0.5], schedule=[(10, [0.1], [0.2]), (10, [0.3], [0.4])])
    np.testing.assert_array_equal(pl.theta_at(10), [0.3, 0.4])  # the later entry wins


def test_open_loop_third_order_input_history():
    pl = DARMAPlant([0.0], [1.0, 10.0, 100.0])  # y(k) = u(k-1) + 10 u(k-2) + 100 u(k-3)
    y = pl.open_loop([1.0, 2.0, 3.0, 4.0], u_init=[5, 6])  # u(-1) = 5, u(-2) = 6 (ints accepted)
    # y(1) = 1 + 50 + 600; y(2) = 2 + 10 + 500; y(3) = 3 + 20 + 100; y(4) = 4 + 30 + 200
    np.testing.assert_allclose(y, [651.0, 512.0, 123.0, 234.0])
    assert y.dtype == float
    np.testing.assert_allclose(DARMAPlant([0.5, 0.25], [1.0]).open_loop([0], y_init=[2, 4]), [2.0])


def test_from_system_scipy_by_hand():
    from scipy import signal

    # G(z) = (2 z + 1)/(2 z^2 - z + 0.5): a = [0.5, -0.25], b = [1, 0.5]
    pl = P.from_system(signal.dlti([2.0, 1.0], [2.0, -1.0, 0.5], dt=0.1), name="g", noise_std=0.0)
    np.testing.assert_allclose(pl.a, [0.5, -0.25])
    np.testing.assert_allclose(pl.b, [1.0, 0.5])
    assert pl.name == "g"
    assert P.from_system(signal.dlti([1.0], [1.0, -0.5], dt=True)).name == "from-system"
    # round-off leading zeros of a state-space conversion are trimmed; a delay of 2 padded on request
    padded = P.from_system(signal.dlti([1e-18, 0.0, 3.0], [1.0, -0.5, 0.1, 0.0], dt=1), allow_delay=True)
    np.testing.assert_array_equal(padded.b, [0.0, 0.0, 3.0])  # numerator 3, delay 3


@pytest.mark.parametrize("num, den, text", [
    ([0.0], [1.0, -0.5], "the numerator is zero: the input does not reach the output"),
    ([1.0], [1.0], "needs a delay of at least one step (deg den - deg num >= 1), got 0: direct feedthrough or an "
                   "improper system has no DARMA form (3.2)"),
    ([1.0], [1.0, -0.5, 0.1], "has a delay of 2 steps; the laws assume one (A3: b1 != 0). Pass allow_delay=True "
                              "to pad b with leading zeros"),
])
def test_from_system_errors(num, den, text):
    from scipy import signal

    with pytest.raises(ConfigError) as ei:
        P.from_system(signal.dlti(num, den, dt=1))
    assert (ei.value.field, ei.value.message) == ("plant", text)


def test_from_system_field_errors():
    from scipy import signal

    for key in ("a", "b"):
        with pytest.raises(ConfigError) as ei:
            P.from_system(signal.dlti([1.0], [1.0, -0.5], dt=1), **{key: [1.0]})
        assert (ei.value.field, ei.value.message) == (f"plant.{key}",
                                                       "comes from the system; give only the other spec fields")
    with pytest.raises(ConfigError) as ei:
        P.from_system(signal.lti([1.0], [1.0, 1.0]))
    assert ei.value.field == "plant" and ei.value.message.startswith("a scipy system must be discrete-time")
    assert ei.value.message.endswith("discretise it first (cont2discrete or lti.to_discrete(dt))")
    with pytest.raises(ConfigError) as ei:
        P.from_system(signal.dlti([1.0], [1.0, -0.5], dt=0))
    assert (ei.value.field, ei.value.message) == (
        "plant", "must be a discrete-time system (dt > 0 or True); discretise it first (control.c2d / scipy "
                 "cont2discrete)")


def test_from_system_python_control():
    control = pytest.importorskip("control")
    G = control.tf([2.0, 1.0], [2.0, -1.0, 0.5], dt=True)
    pl = P.from_system(G)
    np.testing.assert_allclose(pl.a, [0.5, -0.25])
    np.testing.assert_allclose(pl.b, [1.0, 0.5])
    assert make_plant(G).b.tolist() == pl.b.tolist()
    assert make_plant(G, {"noise_std": 0.3}).noise_std == 0.3
    with pytest.raises(ConfigError) as ei:
        P.from_system(control.tf([[[1.0]], [[1.0]]], [[[1.0, 0.5]], [[1.0, 0.5]]], dt=1))
    assert (ei.value.field, ei.value.message) == ("plant", "must be SISO, got 2 outputs x 1 inputs")
    with pytest.raises(ConfigError) as ei:
        P.from_system(control.tf([[[1.0], [1.0]]], [[[1.0, 0.5], [1.0, 0.5]]], dt=1))
    assert ei.value.message == "must be SISO, got 1 outputs x 2 inputs"


def test_plant_files(tmp_path):
    (tmp_path / "p.toml").write_text('[plant]\na = [0.5]\nb = [1.0]\nP0 = 3\n')
    doc = P.load_plant_file(tmp_path / "p.toml")
    assert doc == {"a": [0.5], "b": [1.0], "P0": 3}
    (tmp_path / "q.json").write_text('{"a": [0.5], "b": [2.0]}')
    assert make_plant(str(tmp_path / "q.json")).b.tolist() == [2.0]
    assert make_plant(str(tmp_path / "p.toml")).defaults == {"P0": 3.0}
    for name, text, msg in (("missing.toml", None, "no such file: "), ("bad.json", "{", "cannot parse")):
        if text is not None:
            (tmp_path / name).write_text(text)
        with pytest.raises(ConfigError) as ei:
            P.load_plant_file(tmp_path / name)
        assert ei.value.field == "plant" and msg in ei.value.message
    assert P.is_plant_file("x.TOML") and P.is_plant_file("x.json") and not P.is_plant_file("eq3.8")
    assert not P.is_plant_file(3)


def test_make_plant_forms_and_errors():
    pl = DARMAPlant([0.5], [1.0])
    assert make_plant(pl) is pl
    noisy = make_plant(pl, {"noise_std": 0.5})
    assert noisy is not pl and noisy.noise_std == 0.5 and pl.noise_std == 0.0
    assert make_plant({"a": [0.5], "b": [1.0]}, {"disturbance": 0.2}).disturbance == 0.2
    with pytest.raises(ConfigError) as ei:
        make_plant({"a": [0.5], "b": [1.0]}, {"theta0": [0, 0]})
    assert (ei.value.field, ei.value.message) == ("plant_options.theta0",
                                                   "unknown option; accepted: noise_std, disturbance, schedule")
    with pytest.raises(ConfigError) as ei:
        make_plant(3.0)
    assert ei.value.field == "plant" and ei.value.message == (
        "must be a catalogue name, a spec file, an inline table {a, b, ...}, a DARMAPlant or a discrete-time "
        "python-control/scipy system, got float")
    with pytest.raises(ConfigError) as ei:
        make_plant("no-such-plant")
    assert ei.value.field == "plant"
    with pytest.raises(ConfigError) as ei:
        make_plant("eq3.8", {"bogus": 1})
    assert ei.value.field.startswith("plant_options")


def test_catalogue_factory_docs():
    assert P.PLANTS["eq7.30"].__doc__ == "Plant eq7.30 of the thesis: a=[0.7], b=[0.5], schedule=[(231, [1.1], [0.8])]."
    assert P.PLANTS["eq7.30"].defaults == {"theta0": [1.0, 0.2], "y_init": [0.5]}


def test_trim_leading():
    np.testing.assert_array_equal(P._trim_leading([1e-14, 1.0, 0.0]), [1.0, 0.0])
    np.testing.assert_array_equal(P._trim_leading([1e-11, 1.0]), [1e-11, 1.0])  # above 1e-12 of the scale
    assert P._trim_leading([0.0, 0.0]).size == 0 and P._trim_leading([]).size == 0
    np.testing.assert_array_equal(P._trim_leading([2e-12, 1.0]), [2e-12, 1.0])
    np.testing.assert_array_equal(P._trim_leading([1e-12, 1.0]), [1.0])  # exactly 1e-12 of the scale: dropped
    assert P._trim_leading([0.5]).tolist() == [0.5] and P._trim_leading([3]).dtype == float


def test_small_P0_is_accepted():
    assert plant_from_spec({"a": [1], "b": [1], "P0": 0.5}).defaults == {"P0": 0.5}


def test_make_plant_with_a_scipy_system_and_look_alikes():
    from types import SimpleNamespace

    from scipy import signal

    pl = make_plant(signal.dlti([2.0, 1.0], [2.0, -1.0, 0.5], dt=1), {"noise_std": 0.1})
    np.testing.assert_allclose(pl.b, [1.0, 0.5])
    assert pl.noise_std == 0.1
    with pytest.raises(ConfigError) as ei:
        make_plant(SimpleNamespace(dt=1.0))  # has a dt but is no python-control/scipy system
    assert ei.value.field == "plant" and ei.value.message.endswith("got SimpleNamespace")


def test_scipy_state_space_siso_and_mimo():
    from scipy import signal

    num, den = [1.0, 0.5], [1.0, -1.2, 0.35]
    ss = signal.dlti(*signal.tf2ss(num, den), dt=1)
    pl = P.from_system(ss)
    np.testing.assert_allclose(pl.a, [1.2, -0.35], atol=1e-12)
    np.testing.assert_allclose(pl.b, [1.0, 0.5], atol=1e-12)
    A, B, C, D = signal.tf2ss(num, den)
    mimo = signal.dlti(A, B, np.vstack([C, 2 * C, 3 * C]), np.zeros((3, 1)), dt=1)  # three outputs
    with pytest.raises(ConfigError) as ei:
        P.from_system(mimo)
    assert (ei.value.field, ei.value.message) == ("plant", "must be SISO, got 3 outputs")
    two = signal.dlti(A, B, np.vstack([C, 2 * C]), np.zeros((2, 1)), dt=1)
    with pytest.raises(ConfigError, match="must be SISO, got 2 outputs"):
        P.from_system(two)


def test_python_control_unspecified_timebase_is_not_discrete():
    control = pytest.importorskip("control")
    with pytest.raises(ConfigError) as ei:
        P.from_system(control.tf([1.0], [1.0, -0.5], dt=None))
    assert ei.value.message.startswith("must be a discrete-time system")
