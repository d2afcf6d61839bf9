"""`simulate` and `run_scenario` against `labc run` on the paper's eight."""

import csv
import tomllib

import numpy as np
import pytest

import labc
from conftest import REPO

EIGHT = REPO / "scenarios" / "eight.toml"


def scenario():
    with open(EIGHT, "rb") as f:
        return tomllib.load(f)


def summary(cli, tmp_path):
    cli("run", EIGHT, "--out", tmp_path)
    with open(tmp_path / "summary.csv", newline="") as f:
        return {row["controller"]: row for row in csv.DictReader(f)}


def entry(s, name):
    return next(c for c in s["controller"] if c["name"] == name)


def test_simulate_equals_labc_run_on_the_eight(cli, tmp_path):
    s = scenario()
    cli_rows = summary(cli, tmp_path)
    plant = {k: v for k, v in s["plant"].items()}
    dynamic = labc.plant_presets()["pioneer-dynamic"][s["plant"]["preset"]]
    c2, c4, dyn = entry(s, "C2"), entry(s, "C4"), entry(s, "LABC-dynamic")
    controllers = {
        # The declarations the compiled kinds are generated from, interpreted.
        "C2": labc.Model.builtin("PioneerKinematic").controller(
            None, c2["gains"], s["period"], extrapolation=c2["extrapolation"]
        ),
        "C4": labc.Model.builtin("PioneerDynamicContinuous").controller(
            dynamic, c4["gains"], s["period"]
        ),
        "LABC-dynamic": labc.Model.builtin("PioneerDynamic").controller(
            dynamic, dyn["gains"], s["period"], extrapolation=dyn["extrapolation"]
        ),
        # A literature controller, compiled, from its table.
        "C8": labc.Controller.from_spec(entry(s, "C8"), s["period"]),
    }
    runs = labc.simulate(
        plant,
        controllers,
        s["reference"],
        s["duration"],
        substeps=s["substeps"],
        settle_time=s["settle_time"],
    )
    assert set(runs) == set(controllers)
    for name, run in runs.items():
        row = cli_rows[name]
        for key in ("cost", "cost_after_settle", "effort", "saturated_fraction", "max_violation"):
            assert run.metrics[key] == pytest.approx(float(row[key]), rel=1e-12, abs=1e-12), (
                name,
                key,
            )
        assert run.metrics["iae"] == pytest.approx(
            [float(row["iae_x"]), float(row["iae_y"])], rel=1e-12
        )
        samples = round(s["duration"] / s["period"])
        assert run.t.shape == (samples,)
        assert run.states.shape == (samples, 5) and run.state_names == ["x", "y", "theta", "v", "w"]
        assert run.commands.shape == (samples, 2) and run.applied.shape == (samples, 2)
        # The applied inputs respect the plant's limits.
        assert np.all(np.abs(run.applied) <= np.array([0.75, 1.745]) + 1e-15)


def test_run_scenario_equals_labc_run(cli, tmp_path):
    cli_rows = summary(cli, tmp_path)
    runs = labc.run_scenario(EIGHT)
    assert set(runs) == set(cli_rows)
    for name, run in runs.items():
        assert run.metrics["cost"] == float(cli_rows[name]["cost"])
        assert run.metrics["max_violation"] == float(cli_rows[name]["max_violation"])
    one = labc.run_scenario(EIGHT, controller="C7")
    assert list(one) == ["C7"]
    with pytest.raises(ValueError, match="no controller `C99`"):
        labc.run_scenario(EIGHT, controller="C99")


def test_a_model_plant_matches_the_analytic_circle():
    """A Model plant started on a circle, facing along it, tracking the circle at 0.2 m/s: it
    stays on the circle (to the Euler design's chord error) at the circle's speed, V = 0.2."""
    model = labc.Model.builtin("PioneerKinematic")
    c = model.controller(None, 0.8, 0.05)
    runs = labc.simulate(
        model,
        c,
        {"kind": "circle", "center": [0.0, 0.0], "radius": 1.0, "omega": 0.2},
        30.0,
        initial={"x": 1.0, "theta": np.pi / 2},
        substeps=20,
    )
    run = runs["PioneerKinematic"]
    r = np.hypot(run.states[:, 0], run.states[:, 1])
    assert np.max(np.abs(r - 1.0)) < 5e-3
    assert np.allclose(run.commands[20:, 0], 0.2, atol=1e-3)
    assert run.metrics["saturated_fraction"] == 0.0


def test_disturbances_and_limits_reach_the_plant():
    model = labc.Model.builtin("PioneerKinematic")
    c = model.controller(None, 0.8, 0.1)
    runs = labc.simulate(
        model,
        {"pulsed": c},
        {"kind": "eight"},
        20.0,
        limits={"v": 0.3, "w": 1.0},
        disturbances=[{"input": "w", "value": 0.5, "start": 5.0, "end": 6.0}],
    )
    run = runs["pulsed"]
    assert np.all(np.abs(run.applied[:, 0]) <= 0.3) and run.metrics["saturated_fraction"] > 0
    # The commands beyond the plant's limits, by how much.
    over = np.max(np.abs(run.commands) - np.array([0.3, 1.0]))
    assert run.metrics["max_violation"] == pytest.approx(max(over, 0.0), abs=1e-15)
    k = int(5.5 / 0.1)
    assert run.applied[k, 1] == pytest.approx(np.clip(run.commands[k, 1] + 0.5, -1.0, 1.0))


def test_a_constrained_controller_meets_its_own_constraints():
    spec = {"kind": "labc-c2", "gain": 0.8, "constraints": {"limits": {"v": 0.3, "w": 0.8}}}
    c = labc.Controller.from_spec(spec, 0.1)
    free = labc.Controller.from_spec({"kind": "labc-c2", "gain": 0.8}, 0.1)
    runs = labc.simulate(
        "pioneer-kinematic", {"limited": c, "free": free}, {"kind": "eight"}, 30.0
    )
    limited = runs["limited"]
    assert np.max(np.abs(limited.commands[:, 0])) <= 0.3 + 1e-12
    assert np.max(np.abs(limited.commands[:, 1])) <= 0.8 + 1e-12
    assert limited.metrics["max_violation"] <= 1e-12
    # Without its own constraints a controller is held to the plant's limits (0.75, 1.745).
    over = np.max(np.abs(runs["free"].commands) - np.array([0.75, 1.745]))
    assert runs["free"].metrics["max_violation"] == pytest.approx(max(over, 0.0), abs=1e-15)
