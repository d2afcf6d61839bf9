"""`Model.check` against `labc check` on the same declaration and settings."""

import pytest

import labc
from conftest import REPO

PIONEER = REPO / "labc-models" / "src" / "pioneer.rs"
VESSEL = REPO / "labc-models" / "src" / "vessel.rs"
DYNAMIC = labc.plant_presets()["pioneer-dynamic"]["p3dx-laser"]
SHIP = labc.plant_presets()["vessel"]["nominal"]


def spec(values):
    return ",".join(f"{k}={v!r}" for k, v in values.items())


CASES = [
    (PIONEER, "PioneerKinematic", None, {"x": 0.85, "theta": 0.2}, {}),
    (PIONEER, "PioneerKinematic", None, 0.7, {"extrapolation": "first", "radius": 1.0}),
    (PIONEER, "PioneerDynamic", DYNAMIC, {"tracked": 0.7, "sacrificed": 0.4}, {"speed": 0.2}),
    (PIONEER, "PioneerTrapezoidal", None, 0.5, {"heading": 0.7}),
    (VESSEL, "Vessel", SHIP, 0.95, {"extrapolation": "first", "flow": True}),
    (PIONEER, "PioneerExact", None, 0.6, {"integral": 0.1}),
]


@pytest.mark.parametrize("path,name,params,gains,options", CASES)
def test_rho_and_text_equal_labc_check(cli, path, name, params, gains, options):
    model = labc.Model.from_file(path, name)
    ours = model.check(params, gains, 0.1, **options)
    args = ["check", path, "--model", name, "--period", "0.1"]
    if params:
        args += ["--params", spec(params)]
    args += ["--gains", spec(gains) if isinstance(gains, dict) else repr(gains)]
    for key, value in options.items():
        if value is True:
            args.append(f"--{key}")
        else:
            args += [f"--{key}", repr(value) if not isinstance(value, str) else value]
    out = cli(*args, status=0 if ours.verdict == "stable" else 1)
    assert f"ρ = {ours.rho:.6f}" in out
    assert out.rstrip() == ours.text.rstrip()
    assert ours.stable == (ours.verdict == "stable")
    slowest = ours.modes[0]
    assert slowest["modulus"] == pytest.approx(ours.rho, abs=1e-12)
    assert abs(slowest["eigenvalue"]) == pytest.approx(ours.rho, abs=1e-9)
    assert ours.levels[0]["level"] == 1 and ours.levels[0]["rows"] == model.tracked


def test_an_unstable_design_says_so():
    # C3 rings on the held command at every gain (ρ > 3 at these).
    r = labc.Model.builtin("PioneerTrapezoidal").check(
        None, {"x": 0.7589, "theta": 0.6654}, heading=0.5
    )
    assert r.verdict == "unstable" and r.rho > 1.0 and not r.stable


def test_cascades_give_both_designs():
    r = labc.Model.builtin("PioneerDynamic").check(DYNAMIC, 0.6, cascades=True)
    names = [n for n, _ in r.cascades]
    assert names == ["per-step", "predictive"]
    assert r.cascades[0][1] == r.rho
