"""`labc.Model`: names, the dynamics, the derivation text, the package's version."""

import tomllib

import numpy as np
import pytest

import labc
from conftest import PYTHON, REPO

ROVER = """
labc::labc_model! {
    /// A rover whose speed command is scaled by `c`.
    pub struct Rover;
    params { c }
    states { x, y, theta }
    inputs { v, w }
    dynamics {
        der(x) = c * v * cos(theta);
        der(y) = c * v * sin(theta);
        der(theta) = w;
    }
    tracked { x, y }
    sacrificed { theta }
    discretization = euler;
}
"""


def test_names():
    m = labc.Model(ROVER)
    assert m.name == "Rover"
    assert m.states == ["x", "y", "theta"] and m.inputs == ["v", "w"] and m.params == ["c"]
    assert m.tracked == ["x", "y"] and m.sacrificed == ["theta"]
    assert m.gains == ["x", "y", "theta"] and m.has_design and not m.continuous
    assert m.input_limits == [None, None]
    assert labc.Model.builtin("PioneerKinematic").input_limits == [0.75, 1.745]
    assert "Rover" in repr(m)


def test_derivative_is_the_declared_dynamics():
    m = labc.Model(ROVER)
    rng = np.random.default_rng(3)
    for _ in range(50):
        x, u, c = rng.normal(size=3), rng.normal(size=2), rng.uniform(0.5, 2)
        dx = m.derivative(x, u, {"c": c})
        assert dx.dtype == np.float64
        expected = [c * u[0] * np.cos(x[2]), c * u[0] * np.sin(x[2]), u[1]]
        assert dx == pytest.approx(expected, rel=1e-15, abs=1e-15)
        assert m.derivative(x, u, [c]).tobytes() == dx.tobytes()


def test_the_rovers_step_scales_its_speed_by_c():
    m = labc.Model(ROVER)
    c = m.controller({"c": 1.3}, 0.8, 0.1)
    u = c.step([0.0, 0.0, 0.0], [0.0, 0.0], [0.13, 0.0])
    # b = 1.3 m/s ahead: V = b / c = 1, theta_ez = 0, W = 0.
    assert u[0] == pytest.approx(1.0, abs=1e-12) and abs(u[1]) < 1e-12


def test_derive_equals_labc_derive(cli, tmp_path):
    path = tmp_path / "rover.rs"
    path.write_text(ROVER)
    m = labc.Model.from_file(path)
    text = m.derive()
    assert "Rover" in text and "theta" in text
    assert cli("derive", path).rstrip().endswith(text.rstrip())


def test_the_version_is_the_crates():
    with open(REPO / "Cargo.toml", "rb") as f:
        version = tomllib.load(f)["workspace"]["package"]["version"]
    assert labc.__version__ == version
    with open(PYTHON / "pyproject.toml", "rb") as f:
        assert "version" in tomllib.load(f)["project"]["dynamic"]


def test_every_builtin_model_reads():
    for name in labc.builtin_models():
        m = labc.Model.builtin(name)
        assert m.name == name and m.has_design


def test_a_model_without_a_design_is_a_plant():
    plant = labc.Model(
        """
        labc_model! {
            pub struct Cart;
            params { m }
            states { p, v }
            inputs { f }
            dynamics { der(p) = v; der(v) = f / m; }
        }
        """
    )
    assert not plant.has_design and plant.tracked == [] and plant.gains == []
    assert plant.derivative([0.0, 2.0], [3.0], {"m": 2.0}).tolist() == [2.0, 1.5]
    text = plant.derive()
    assert "no controller declared" in text and "der(v) = f / m" in text
    with pytest.raises(labc.DesignError, match="declares no design"):
        plant.controller({"m": 1.0}, 0.5, 0.1)
