"""The interpreted controller from Python against labc's compiled controllers, bit for bit."""

import numpy as np
import pytest

import labc

DYNAMIC = labc.plant_presets()["pioneer-dynamic"]["p3dx-laser"]
VESSEL = labc.plant_presets()["vessel"]["nominal"]

# (model, its parameters, the scenario kind compiled from the same declaration, gains,
#  extrapolation, how far the random states spread)
CASES = [
    ("PioneerKinematic", None, "labc-c2", {"x": 0.849, "y": 0.849, "theta": 0.1847}, "zero", 1.0),
    ("PioneerKinematic", None, "labc-c2", {"x": 0.6, "y": 0.6, "theta": 0.3}, "first", 3.0),
    (
        "PioneerDynamic",
        DYNAMIC,
        "labc-dynamic",
        {"x": 0.6865, "y": 0.6865, "theta": 0.7431, "v": 0.0, "w": 0.0},
        "first",
        1.0,
    ),
    ("Vessel", VESSEL, "labc-vessel", {"x": 0.9, "y": 0.9, "psi": 0.8, "u": 0.5, "r": 0.3}, "zero", 2.0),
]


@pytest.mark.parametrize("name,params,kind,gains,extrapolation,spread", CASES)
def test_interpreted_equals_compiled_on_300_random_states(
    name, params, kind, gains, extrapolation, spread
):
    model = labc.Model.builtin(name)
    ours = model.controller(params, gains, 0.1, extrapolation=extrapolation)
    spec = {"kind": kind, "gains": gains, "extrapolation": extrapolation}
    compiled = labc.Controller.from_spec(spec, 0.1)
    assert ours.inputs == compiled.inputs and ours.tracked == compiled.tracked
    rng = np.random.default_rng(20261224)
    ns, nt, nu = len(model.states), len(model.tracked), len(model.inputs)
    failures = 0
    for n in range(300):
        state = rng.normal(0.0, spread, ns)
        now = state[:nt] + rng.normal(0.0, 0.3, nt)
        nxt = now + rng.normal(0.0, 0.1, nt)
        rates, accels = rng.normal(0.0, 0.5, nt), rng.normal(0.0, 0.1, nt)
        results = []
        for c in (ours, compiled):
            try:
                results.append(c.step(state, now, nxt, rates=rates, accels=accels, time=0.1 * n))
            except labc.StepError as e:
                results.append(str(e))
        a, b = results
        if isinstance(a, str) or isinstance(b, str):
            assert a == b, f"step {n}: {a!r} vs {b!r}"
            failures += 1
            continue
        assert a.dtype == np.float64 and a.shape == (nu,)
        # Bit for bit: the same doubles, not merely close ones.
        assert a.tobytes() == b.tobytes(), f"step {n}: {a} vs {b}"
        if n % 7 == 3:
            applied = np.clip(a, -0.5, 0.5)
            ours.applied(applied)
            compiled.applied(applied)
        if n % 50 == 49:
            ours.reset()
            compiled.reset()
    # At least 270 of the 300 steps compared command to command (none fails on these draws).
    assert failures <= 30, failures


def test_gains_by_group_are_gains_by_state():
    model = labc.Model.builtin("PioneerKinematic")
    by_group = model.controller(None, {"tracked": 0.6, "sacrificed": 0.3}, 0.1)
    by_state = model.controller(None, {"x": 0.6, "theta": 0.3}, 0.1)
    for c in (by_group, by_state):
        c.step([0.1, 0.2, 0.3], [0.5, 0.5], [0.6, 0.55])
    assert by_group.step([0, 0, 0], [1, 1], [1.1, 1.05]).tobytes() == by_state.step(
        [0, 0, 0], [1, 1], [1.1, 1.05]
    ).tobytes()


def test_a_continuous_design_reads_the_rates_and_equals_c1():
    model = labc.Model.builtin("PioneerContinuous")
    assert model.continuous
    ours = model.controller(None, 2.0, 0.1)
    compiled = labc.Controller.from_spec({"kind": "labc-c1", "gain": 2.0}, 0.1)
    rng = np.random.default_rng(7)
    for _ in range(300):
        state = rng.normal(0, 1, 3)
        now, rates, accels = rng.normal(0, 1, 2), rng.normal(0, 0.3, 2), rng.normal(0, 0.1, 2)
        a = ours.step(state, now, None, rates=rates, accels=accels)
        b = compiled.step(state, now, now, rates=rates, accels=accels)
        assert a.tobytes() == b.tobytes()
    with pytest.raises(ValueError, match="rates"):
        ours.step([0, 0, 0], [1, 0])


def test_the_kinematic_step_is_the_papers_closed_form():
    """C2 (paper eqs. (24)-(28)) from rest, aiming straight ahead: V = k-scaled distance / T."""
    c = labc.Model.builtin("PioneerKinematic").controller(None, 0.8, 0.1)
    u = c.step(np.zeros(3), [0.0, 0.0], [0.1, 0.0])
    # b = (z_ref,n+1 - k (z_ref,n - z_n) - z_n) / T = (1, 0): V = 1, theta_ez = 0, W = 0.
    assert u[0] == pytest.approx(1.0, abs=1e-15) and abs(u[1]) < 1e-15
    assert set(c.memory) == {"theta_ez[n-1]", "theta_ez[n-2]"}
    assert c.sacrificed_reference == [0.0]


def test_memory_is_kept_when_a_step_fails():
    c = labc.Model.builtin("PioneerKinematic").controller(None, 0.5, 0.1)
    c.step([0.0, 0.0, 0.0], [0.0, 0.0], [0.1, 0.05])
    before = dict(c.memory)
    assert any(v != 0.0 for v in before.values())
    with pytest.raises(labc.StepError, match="not finite"):
        # The difference of the two references overflows.
        c.step([0.0, 0.0, 0.0], [1e308, 0.0], [-1e308, 0.0])
    assert c.memory == before


def test_a_singular_block_takes_its_least_squares_best():
    """No input reaches x where y = 0: the step is the least-squares best, flagged `clamped`."""
    model = labc.Model(
        """
        labc_model! {
            pub struct Stuck;
            states { x, y }
            inputs { u }
            dynamics { der(x) = y * u; der(y) = u; }
            tracked { x }
            sacrificed { y }
            discretization = euler;
        }
        """
    )
    c = model.controller(None, 0.5, 0.1)
    assert c.step([0.0, 0.0], [1.0], [2.0])[0] == 0.0
    assert c.clamped


def test_models_and_controllers_move_between_threads():
    """A notebook's worker thread may take objects made on the main thread."""
    import threading

    model = labc.Model.builtin("PioneerKinematic")
    c = model.controller(None, 0.8, 0.1)
    here = c.step([0, 0, 0], [0, 0], [0.1, 0.02])
    c.reset()
    there = {}

    def work():
        there["u"] = c.step([0, 0, 0], [0, 0], [0.1, 0.02])
        there["other"] = model.controller(None, 0.8, 0.1).step([0, 0, 0], [0, 0], [0.1, 0.02])
        there["states"] = model.states

    t = threading.Thread(target=work)
    t.start()
    t.join()
    assert there["u"].tobytes() == here.tobytes() == there["other"].tobytes()
    assert there["states"] == ["x", "y", "theta"]
