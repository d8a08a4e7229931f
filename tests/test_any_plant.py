"""Any linear plant everywhere: inline specs, spec files, python-control / scipy systems, CLI, sweeps;
references from every accepted form; CLI option values typed by the declared type."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import signal

from dualopt.cli import SCHEDULE_CAPTIONS, main
from dualopt.errors import ConfigError
from dualopt.plants import from_system, load_plant_file, make_plant
from dualopt.references import make_reference
from dualopt.simulate import run_config

BASE = {"controller": "dual-projection", "alpha": 0.1, "lam": 1.0, "steps": 60}


def test_inline_spec_equals_catalogue_bit_for_bit():
    inline = run_config({**BASE, "plant": {"a": [2.0, -1.0], "b": [1.0, 1.0], "theta0": [0.1] * 4, "P0": 10.0}})
    named = run_config({**BASE, "plant": "eq3.37"})
    for key in ("y", "u", "theta_hat"):
        np.testing.assert_array_equal(inline.series[key], named.series[key])
    # eq7.30's schedule and y_init, written as a TOML-style table
    spec = {"a": [0.7], "b": [0.5], "schedule": [{"from_k": 231, "a": [1.1], "b": [0.8]}],
            "theta0": [1.0, 0.2], "y_init": [0.5]}
    cfg = {"controller": "str", "alpha": 0.1, "steps": 260}
    np.testing.assert_array_equal(run_config({**cfg, "plant": spec}).series["y"],
                                  run_config({**cfg, "plant": "eq7.30"}).series["y"])


@pytest.mark.parametrize("spec, field", [
    ({"a": [2.0, -1.0]}, "plant.b"),
    ({"a": [2.0], "b": [1.0], "c": [1.0]}, "plant.c"),
    ({"a": [2.0, "x"], "b": [1.0]}, "plant.a"),
    ({"a": [2.0], "b": [np.inf]}, "plant.b"),
    ({"a": [2.0], "b": [1.0], "noise_std": -1}, "plant.noise_std"),
    ({"a": [2.0], "b": [1.0], "disturbance": {"step": 1}}, "plant.disturbance"),
    ({"a": [2.0], "b": [1.0], "theta0": [0.1]}, "plant.theta0"),
    ({"a": [2.0], "b": [1.0], "P0": 0}, "plant.P0"),
    ({"a": [2.0], "b": [1.0], "schedule": [{"from_k": 3, "a": [1.0]}]}, "plant.schedule[0]"),
    ({"a": [2.0], "b": [1.0], "schedule": [{"from_k": 3, "a": [1.0, 2.0], "b": [1.0]}]}, "plant.schedule[0]"),
])
def test_bad_inline_spec_names_the_field(spec, field):
    with pytest.raises(ConfigError) as err:
        run_config({**BASE, "plant": spec})
    assert err.value.field == field


def test_plant_options_on_inline_plant():
    p = make_plant({"a": [0.5], "b": [1.0]}, {"noise_std": 0.2})
    assert p.noise_std == 0.2
    with pytest.raises(ConfigError) as err:
        make_plant({"a": [0.5], "b": [1.0]}, {"gain": 2})
    assert err.value.field == "plant_options.gain"


def test_plant_files(tmp_path):
    toml = tmp_path / "p.toml"
    toml.write_text('[plant]\na = [2.0, -1.0]\nb = [1.0, 1.0]\ntheta0 = [0.1, 0.1, 0.1, 0.1]\nP0 = 10.0\n')
    js = tmp_path / "p.json"
    js.write_text(json.dumps(load_plant_file(toml)))
    ref = run_config({**BASE, "plant": "eq3.37"}).series["y"]
    for path in (toml, js):
        np.testing.assert_array_equal(run_config({**BASE, "plant": str(path)}).series["y"], ref)
    bad = tmp_path / "bad.toml"
    bad.write_text("a = [1.0]\n")
    with pytest.raises(ConfigError, match="plant.b"):
        make_plant(str(bad))


@pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")  # tf2ss -> to_tf leaves a ~1e-17 lead
def test_from_system_matches_dlsim():
    """A scipy dlti, a python-control TransferFunction and StateSpace give the same DARMA plant,
    whose open loop is the system's own simulation."""
    num, den = [0.5, 0.3], [1.0, -1.2, 0.35]
    sys_sp = signal.dlti(num, den, dt=1.0)
    plant = from_system(sys_sp)
    np.testing.assert_allclose(plant.a, [1.2, -0.35])
    np.testing.assert_allclose(plant.b, [0.5, 0.3])
    u = np.random.default_rng(3).standard_normal(50)
    _, y_sys = signal.dlsim(sys_sp, u)
    # dlsim's y[j] is y(j) from u(0..j-1); the plant's open loop gives y(1..N) from u(0..N-1)
    np.testing.assert_allclose(plant.open_loop(u)[:-1], y_sys[1:, 0], atol=1e-12)
    ss = signal.dlti(*signal.tf2ss(num, den), dt=0.5)
    np.testing.assert_allclose(from_system(ss).b, plant.b, atol=1e-12)
    control = pytest.importorskip("control")
    G = control.tf(num, den, dt=1)
    for system in (G, control.ss(G)):
        p = from_system(system, theta0=[0.0, 0.0, 0.1, 0.0])
        np.testing.assert_allclose(p.a, plant.a, atol=1e-12)
        np.testing.assert_allclose(p.b, plant.b, atol=1e-12)
        assert p.defaults["theta0"] == [0.0, 0.0, 0.1, 0.0]
    res = run_config({**BASE, "plant": G})
    assert res.series["y"].shape == (1, 60)


def test_from_system_checks_delay_and_time_domain():
    with pytest.raises(ConfigError, match="delay of at least one"):
        from_system(signal.dlti([1.0, 0.2], [1.0, -0.5], dt=1))  # direct feedthrough
    with pytest.raises(ConfigError, match="delay of 2"):
        from_system(signal.dlti([1.0], [1.0, -0.5, 0.1], dt=1))
    np.testing.assert_allclose(from_system(signal.dlti([1.0], [1.0, -0.5, 0.1], dt=1), allow_delay=True).b,
                               [0.0, 1.0])
    with pytest.raises(ConfigError, match="discrete-time"):
        from_system(signal.lti([1.0], [1.0, 1.0]))
    control = pytest.importorskip("control")
    with pytest.raises(ConfigError, match="discrete-time"):
        from_system(control.tf([1.0], [1.0, 1.0]))
    with pytest.raises(ConfigError, match="SISO"):
        from_system(control.ss(np.eye(2) * 0.5, np.eye(2), np.eye(2), np.zeros((2, 2)), dt=1))


def test_scipy_state_space_with_two_inputs_is_refused():
    """scipy's to_tf() keeps the first input only; a two-input system must not pass as SISO."""
    A, B, C, D = signal.tf2ss([1.0, 0.5], [1.0, -1.2, 0.35])
    with pytest.raises(ConfigError) as ei:
        from_system(signal.dlti(A, np.hstack([B, 2 * B]), C, np.zeros((1, 2)), dt=1))
    assert (ei.value.field, ei.value.message) == ("plant", "must be SISO, got 2 inputs")
    assert from_system(signal.dlti(A, B, C, D, dt=1)).b.tolist() == pytest.approx([1.0, 0.5])


def test_unknown_reference_names_its_field():
    """A spec string names ``reference``; a table's name names ``reference.name``."""
    with pytest.raises(ConfigError) as ei:
        make_reference("no-such:period=3")
    assert ei.value.field == "reference" and "or a .toml/.json/.csv/.txt file" in ei.value.message
    with pytest.raises(ConfigError) as ei:
        make_reference({"name": "no-such", "period": 3})
    assert ei.value.field == "reference.name"
    assert make_reference("sine:40")(np.array([10]))[0] == pytest.approx(1.0)  # first option positionally

def test_references_from_every_form(tmp_path):
    k = np.arange(0, 120)
    sq = make_reference("square-wave")(k)
    np.testing.assert_array_equal(make_reference("square-wave:period=50,amplitude=1")(k), sq)
    np.testing.assert_array_equal(make_reference({"name": "square-wave", "period": 50})(k), sq)
    np.testing.assert_array_equal(make_reference("constant:2.5")(k), np.full(k.shape, 2.5))
    np.testing.assert_allclose(make_reference("sine:period=40,amplitude=2")(k), 2 * np.sin(2 * np.pi * k / 40))
    np.testing.assert_array_equal(make_reference({"values": [1.0, 2.0, 3.0]})(np.array([1, 2, 3, 9])),
                                  [1.0, 2.0, 3.0, 3.0])
    (tmp_path / "r.csv").write_text("1.0\n2.0\n3.0\n")
    np.testing.assert_array_equal(make_reference(str(tmp_path / "r.csv"))(np.array([1, 3])), [1.0, 3.0])
    (tmp_path / "r.toml").write_text('[reference]\nname = "step"\nvalue = 2.0\nfrom_k = 10\n')
    np.testing.assert_array_equal(make_reference(str(tmp_path / "r.toml"))(np.array([9, 10])), [0.0, 2.0])
    for spec, field in (("sine:perio=3", "reference.perio"), ({"name": "sine", "period": 0}, "reference.period"),
                        ("triangle", "reference"), ({"name": "constant", "value": np.nan}, "reference.value")):
        with pytest.raises(ConfigError) as err:
            make_reference(spec)
        assert err.value.field == field


def test_cli_inline_plant_and_plant_file(tmp_path, capsys):
    args = ["simulate", "--controller", "dual-projection", "--alpha", "0.1", "--lam", "1", "--steps", "40"]
    assert main(args + ["--plant", "eq3.37"]) == 0
    named = json.loads(capsys.readouterr().out)
    assert main(args + ["--plant-a", "2,-1", "--plant-b", "1,1", "--theta0", "0.1,0.1,0.1,0.1"]) == 0
    assert json.loads(capsys.readouterr().out) == named
    f = tmp_path / "p.toml"
    f.write_text("a = [2.0, -1.0]\nb = [1.0, 1.0]\ntheta0 = [0.1, 0.1, 0.1, 0.1]\n")
    assert main(args + ["--plant", str(f)]) == 0
    assert json.loads(capsys.readouterr().out) == named
    assert main(args + ["--plant-a", "2,-1"]) == 2
    assert "--plant-b" in capsys.readouterr().err
    assert main(args + ["--plant", "eq3.37", "--plant-a", "2,-1", "--plant-b", "1,1"]) == 2


def test_cli_option_values_typed_by_declaration(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["simulate", "--controller", "dual-projection", "--opt", "schedule=4.6", "--opt", "maxiter=50",
                 "--alpha", "0.1", "--lam", "1", "--steps", "10", "--out", str(out)]) == 0
    cfg = json.loads(out.read_text())["config"]
    assert cfg["controller_options"] == {"schedule": "4.6", "maxiter": 50}
    assert cfg["resolved"]["controller"]["schedule"] == "4.6" and cfg["resolved"]["controller"]["maxiter"] == 50
    assert main(["simulate", "--controller", "dual-projection", "--schedule", "6.21", "--steps", "5",
                 "--out", str(out)]) == 0
    assert json.loads(out.read_text())["config"]["controller_options"]["schedule"] == "6.21"
    capsys.readouterr()
    assert main(["simulate", "--controller", "dual-projection", "--opt", "maxiter=many"]) == 2
    assert "--opt maxiter" in capsys.readouterr().err


def test_cli_list_sections(capsys):
    from dualopt.weights import SCHEDULES

    assert set(SCHEDULE_CAPTIONS) == set(SCHEDULES)
    assert main(["list", "references"]) == 0
    out = capsys.readouterr().out
    assert "sine" in out and "period=50" in out
    assert main(["list", "schedules"]) == 0
    assert "6.37" in capsys.readouterr().out
    assert main(["list", "options", "dual-projection"]) == 0
    out = capsys.readouterr().out
    assert "schedule" in out and "maxiter" in out and "int" in out
    assert main(["list", "options", "nope"]) == 2
    assert main(["list", "options"]) == 2


def test_cli_help_shows_defaults_and_version(capsys):
    from dualopt import __version__

    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    text = capsys.readouterr().out
    assert "(default: 400)" in text and "(default: projection)" in text
    with pytest.raises(SystemExit):
        main(["--version"])
    assert capsys.readouterr().out.strip() == f"dualopt {__version__}"


def test_sweep_grids_over_plant_coefficients(tmp_path):
    from dualopt.sweep import parse_sweep, run_sweep

    doc = {"base": {"controller": "str", "alpha": 0.1, "steps": 30, "plant": {"a": [2.0, -1.0], "b": [1.0, 1.0]}},
           "grid": {"plant.a": [[2.0, -1.0], [1.5, -0.56]]}}
    table = run_sweep(doc, tmp_path / "out", progress=False, heatmap=False)
    for i, a in enumerate(([2.0, -1.0], [1.5, -0.56])):
        one = run_config({"controller": "str", "alpha": 0.1, "steps": 30, "plant": {"a": a, "b": [1.0, 1.0]}})
        assert table["sum_sq_tracking_error"][i] == one.run(0).metrics["sum_sq_tracking_error"]
    with pytest.raises(ConfigError, match="inline"):
        parse_sweep({"base": {"plant": "eq3.37"}, "grid": {"plant.a": [[2.0, -1.0]]}})
    with pytest.raises(ConfigError) as err:
        parse_sweep({"base": {"plant": {"a": [2.0, -1.0], "b": [1.0, 1.0]}}, "grid": {"plant.a": [[2.0, "x"]]}})
    assert err.value.field.startswith("grid.plant.a")
