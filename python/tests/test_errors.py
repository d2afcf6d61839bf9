"""Every error path: a clear Python exception, nothing lost, never an abort."""

import math

import numpy as np
import pytest

import labc
from conftest import REPO

KIN = labc.Model.builtin("PioneerKinematic")
DYNAMIC = labc.plant_presets()["pioneer-dynamic"]["p3dx-laser"]


def test_exception_hierarchy():
    for e in (labc.DeclarationError, labc.DesignError, labc.StepError, labc.SimulationError):
        assert issubclass(e, labc.LabcError) and issubclass(e, Exception)


def test_a_panic_becomes_an_exception():
    with pytest.raises(labc.LabcError, match="internal error"):
        labc._panic_for_test()
    # The module still works afterwards.
    assert KIN.controller(None, 0.5, 0.1).step([0, 0, 0], [0, 0], [0.1, 0])[0] > 0


def test_declaration_errors_carry_line_and_column():
    source = "labc_model! {\n    pub struct X;\n    states { a }\n    inputs { u }\n    dynamics { der(a) = u + b; }\n}\n"
    with pytest.raises(labc.DeclarationError) as e:
        labc.Model(source)
    assert e.value.line == 5 and e.value.column > 0
    assert "b" in str(e.value) and e.value.messages
    with pytest.raises(labc.DeclarationError) as e:
        labc.Model("fn main() {")
    assert e.value.line is not None
    with pytest.raises(labc.DeclarationError, match="no `labc_model!`|declares no"):
        labc.Model("fn main() {}")
    pioneer = (REPO / "labc-models" / "src" / "pioneer.rs").read_text()
    with pytest.raises(labc.DeclarationError, match="PioneerKinematic"):
        labc.Model(pioneer)  # several models and no name
    with pytest.raises(labc.DeclarationError, match="Nope"):
        labc.Model(pioneer, "Nope")


def test_files_and_builtin_names():
    with pytest.raises(OSError, match="no-such-file.rs"):
        labc.Model.from_file("no-such-file.rs")
    with pytest.raises(ValueError, match="ships no model `Pioneer`.*PioneerKinematic"):
        labc.Model.builtin("Pioneer")


def test_parameters():
    dyn = labc.Model.builtin("PioneerDynamic")
    with pytest.raises(ValueError, match="missing parameter `a1`"):
        dyn.controller(None, 0.5, 0.1)
    with pytest.raises(ValueError, match="no parameter `a7`"):
        dyn.controller({**DYNAMIC, "a7": 1.0}, 0.5, 0.1)
    with pytest.raises(ValueError, match="must be finite"):
        dyn.controller({**DYNAMIC, "a1": math.nan}, 0.5, 0.1)
    with pytest.raises(ValueError, match="expected 6 values, got 2"):
        dyn.controller([1.0, 2.0], 0.5, 0.1)
    with pytest.raises(TypeError, match="number"):
        dyn.controller({**DYNAMIC, "a1": "big"}, 0.5, 0.1)
    with pytest.raises(TypeError):
        dyn.derivative([0] * 5, [0, 0], "a1=1")


def test_gains_period_extrapolation_integral():
    with pytest.raises(ValueError, match="gains.*`z`"):
        KIN.controller(None, {"z": 0.5}, 0.1)
    with pytest.raises(ValueError, match="finite"):
        KIN.controller(None, math.nan, 0.1)
    with pytest.raises(TypeError, match="gains"):
        KIN.controller(None, "0.5", 0.1)
    with pytest.raises(labc.DesignError, match="gain"):
        KIN.controller(None, 1.5, 0.1)
    with pytest.raises(labc.DesignError, match="period"):
        KIN.controller(None, 0.5, 0.0)
    with pytest.raises(ValueError, match="period"):
        KIN.controller(None, 0.5, math.inf)
    with pytest.raises(ValueError, match="extrapolation.*cubic"):
        KIN.controller(None, 0.5, 0.1, extrapolation="cubic")
    with pytest.raises(labc.DesignError, match="integral"):
        KIN.controller(None, 0.5, 0.1, integral=0.1)
    exact = labc.Model.builtin("PioneerExact")
    with pytest.raises(ValueError, match="unknown key `gain`"):
        exact.controller(None, 0.5, 0.1, integral={"gain": 0.1})
    with pytest.raises(ValueError, match="`ki` is missing"):
        exact.controller(None, 0.5, 0.1, integral={"window": 0.1})
    with pytest.raises(ValueError, match="integral.ki"):
        exact.controller(None, 0.5, 0.1, integral={"ki": [0.1, 0.1, 0.1, 0.1, 0.1]})
    c = exact.controller(None, 0.5, 0.1, integral={"ki": 0.1, "window": 0.1, "limit": 0.05})
    assert c.step([0, 0, 0], [0, 0], [0.1, 0]).shape == (2,)


def test_step_arguments():
    c = KIN.controller(None, 0.5, 0.1)
    with pytest.raises(ValueError, match="`state`: expected 3 values, got 2"):
        c.step([0.0, 0.0], [0, 0], [0.1, 0])
    with pytest.raises(TypeError, match="shape"):
        c.step(np.zeros((3, 1)), [0, 0], [0.1, 0])
    with pytest.raises(ValueError, match=r"`state\[1\]` is NaN"):
        c.step([0.0, math.nan, 0.0], [0, 0], [0.1, 0])
    with pytest.raises(ValueError, match=r"`ref_next\[0\]` is inf"):
        c.step([0.0, 0.0, 0.0], [0, 0], [math.inf, 0])
    with pytest.raises(TypeError, match="string"):
        c.step("abc", [0, 0], [0.1, 0])
    with pytest.raises(ValueError, match="ref_next"):
        c.step([0, 0, 0], [0, 0])
    with pytest.raises(ValueError, match="measured"):
        c.step([0, 0, 0], [0, 0], [0.1, 0], measured=[None])
    with pytest.raises(ValueError, match=r"ahead\[0\]"):
        c.step([0, 0, 0], [0, 0], [0.1, 0], ahead=[[0.1]])
    with pytest.raises(ValueError, match="time"):
        c.step([0, 0, 0], [0, 0], [0.1, 0], time=math.nan)
    with pytest.raises(ValueError, match="`u`"):
        c.applied([0.1])
    # Nothing was lost: the failed calls did not step the controller.
    assert all(v == 0.0 for v in c.memory.values())
    # Other array kinds are read too: float32, non-contiguous, tuples, ints.
    a = c.step(np.zeros(6)[::2], (0, 0), np.array([0.1, 0.0], dtype=np.float32))
    c.reset()
    b = c.step([0, 0, 0], [0, 0], [0.1, 0.0])
    assert a[0] == pytest.approx(b[0], rel=1e-7)


def test_compiled_controller_specs():
    with pytest.raises(labc.SimulationError, match="unknown variant `labc-c9`"):
        labc.Controller.from_spec({"kind": "labc-c9"}, 0.1)
    with pytest.raises(labc.SimulationError, match="gain"):
        labc.Controller.from_spec({"kind": "labc-c2", "gains": {"q": 0.5}}, 0.1)
    with pytest.raises(labc.SimulationError, match="period"):
        labc.Controller.from_spec({"kind": "labc-c2", "gain": 0.5}, -0.1)
    c = labc.Controller.from_spec({"kind": "kanayama", "kx": 10, "ky": 50, "ktheta": 11}, 0.1)
    assert c.name == "kanayama" and c.memory is None
    with pytest.raises(ValueError, match="rates"):
        c.step([0, 0, 0], [0, 0], [0.1, 0])


def test_simulation_arguments():
    c = KIN.controller(None, 0.5, 0.1)
    eight = {"kind": "eight"}
    with pytest.raises(TypeError, match="plant"):
        labc.simulate(3, c, eight, 10.0)
    with pytest.raises(labc.SimulationError, match="spiral"):
        labc.simulate(KIN, c, {"kind": "spiral"}, 10.0)
    with pytest.raises(ValueError, match="duration"):
        labc.simulate(KIN, c, eight, -1.0)
    with pytest.raises(ValueError, match="settle_time"):
        labc.simulate(KIN, c, eight, 10.0, settle_time=20.0)
    with pytest.raises(ValueError, match="params"):
        labc.simulate("pioneer-kinematic", c, eight, 10.0, params={"a": 1})
    # A Model plant's initial state and limits are checked as a built-in plant's.
    for plant in (KIN, "pioneer-kinematic"):
        with pytest.raises(labc.SimulationError, match="no state `z`"):
            labc.simulate(plant, c, eight, 10.0, initial={"z": 1.0})
        with pytest.raises(labc.SimulationError, match="initial.x.*at most"):
            labc.simulate(plant, c, eight, 10.0, initial={"x": 1e30})
        with pytest.raises(labc.SimulationError, match="no input `q`"):
            labc.simulate(plant, c, eight, 10.0, limits={"q": 1.0})
        with pytest.raises(labc.SimulationError, match="non-negative"):
            labc.simulate(plant, c, eight, 10.0, limits={"v": -1.0})
    with pytest.raises(ValueError, match="expected 3 values"):
        labc.simulate(KIN, c, eight, 10.0, initial=[1.0, 2.0])
    with pytest.raises(ValueError, match="substeps"):
        labc.simulate(KIN, c, eight, 10.0, substeps=0)
    with pytest.raises(TypeError, match="labc.Controller"):
        labc.simulate(KIN, [c, "C2"], eight, 10.0)
    vessel = labc.Controller.from_spec({"kind": "labc-vessel", "gain": 0.9}, 0.1)
    with pytest.raises(labc.SimulationError, match="controller `labc-vessel`"):
        labc.simulate(KIN, vessel, eight, 10.0)
    with pytest.raises(labc.SimulationError, match="disturbance"):
        labc.simulate(KIN, c, eight, 10.0, disturbances=[{"input": "q", "value": 1.0}])
    with pytest.raises(labc.SimulationError, match="no-such.toml"):
        labc.run_scenario("no-such.toml")


def test_check_arguments():
    with pytest.raises(ValueError, match="speed"):
        KIN.check(None, 0.5, speed=math.nan)
    with pytest.raises(labc.DesignError, match="integral"):
        KIN.check(None, 0.5, integral=0.1)
    plant = labc.Model("labc_model! { pub struct P; states { a } inputs { u } dynamics { der(a) = u; } }")
    with pytest.raises(labc.DesignError, match="no design"):
        plant.check()
