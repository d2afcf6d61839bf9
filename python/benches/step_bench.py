"""The cost of one `Controller.step` call from Python, conversions included, for the
interpreted controllers (C2, the dynamic Pioneer, the vessel) and the compiled ones labc ships
(`Controller.from_spec`, the same designs): best of 5 timeit rounds over 256 samples of the
eight, in microseconds per call. Build the module optimised first (`pip install ./python`).

    python python/benches/step_bench.py
"""

import timeit

import numpy as np

import labc

DYNAMIC = labc.plant_presets()["pioneer-dynamic"]["p3dx-laser"]
VESSEL = labc.plant_presets()["vessel"]["nominal"]
CASES = [
    ("C2 (PioneerKinematic)", "PioneerKinematic", None, "labc-c2", {"x": 0.85, "y": 0.85, "theta": 0.2}),
    (
        "PioneerDynamic",
        "PioneerDynamic",
        DYNAMIC,
        "labc-dynamic",
        {"x": 0.69, "y": 0.69, "theta": 0.74, "v": 0.0, "w": 0.0},
    ),
    ("Vessel", "Vessel", VESSEL, "labc-vessel", {"x": 0.9, "y": 0.9, "psi": 0.8, "u": 0.5, "r": 0.3}),
]
N = 256


def samples(ns):
    t = np.arange(N + 1) * 0.1
    w = 2 * np.pi / 60
    ref = np.stack([1 + 2 * np.sin(w * t), -1 + np.sin(2 * w * t)], axis=1)
    rate = np.stack([2 * w * np.cos(w * t), 2 * w * np.cos(2 * w * t)], axis=1)
    acc = np.stack([-2 * w * w * np.sin(w * t), -4 * w * w * np.sin(2 * w * t)], axis=1)
    rng = np.random.default_rng(1)
    states = np.zeros((N, ns))
    states[:, :2] = ref[:N] + rng.normal(0, 0.02, (N, 2))
    states[:, 2] = np.arctan2(rate[:N, 1], rate[:N, 0])
    if ns > 3:
        states[:, 3] = 0.3
    return [
        (states[n].copy(), ref[n].copy(), ref[n + 1].copy(), rate[n].copy(), acc[n].copy())
        for n in range(N)
    ]


def per_call(c, data, lists=False):
    if lists:
        data = [tuple(a.tolist() for a in d) for d in data]

    def loop():
        for x, now, nxt, rate, acc in data:
            c.step(x, now, nxt, rates=rate, accels=acc)

    loop()
    return min(timeit.repeat(loop, number=20, repeat=5)) / (20 * N) * 1e6


def main():
    print(f"labc {labc.__version__}: microseconds per Controller.step call (best of 5 x 20 x {N})")
    print("| controller | interpreted, arrays | interpreted, lists | compiled, arrays |")
    print("|---|---:|---:|---:|")
    for label, model, params, kind, gains in CASES:
        m = labc.Model.builtin(model)
        ours = m.controller(params, gains, 0.1)
        compiled = labc.Controller.from_spec({"kind": kind, "gains": gains}, 0.1)
        data = samples(len(m.states))
        a, b, c = per_call(ours, data), per_call(ours, data, lists=True), per_call(compiled, data)
        print(f"| {label} | {a:.3f} | {b:.3f} | {c:.3f} |")


if __name__ == "__main__":
    main()
