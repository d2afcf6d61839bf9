"""The cost of one `Controller.step` call from Python, conversions included, for the
interpreted controllers (C2, the dynamic Pioneer, the vessel) and the compiled ones labc ships
(`Controller.from_spec`, the same designs): best of 5 timeit rounds over 256 samples of the
eight, in microseconds per call. Build the module optimised first (`pip install ./python`).

    python python/benches/step_bench.py
"""

import json
import os
import statistics
import subprocess
import sys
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


def per_call(c, data, lists=False, rates=True):
    if lists:
        data = [tuple(a.tolist() for a in d) for d in data]

    def with_rates():
        for x, now, nxt, rate, acc in data:
            c.step(x, now, nxt, rates=rate, accels=acc)

    def plain():
        for x, now, nxt, _, _ in data:
            c.step(x, now, nxt)

    loop = with_rates if rates else plain
    loop()
    return min(timeit.repeat(loop, number=20, repeat=5)) / (20 * N) * 1e6


def empty_loop(data):
    """The Python loop alone (unpacking the samples, calling a no-op)."""

    def f(x, now, nxt):
        return None

    def loop():
        for x, now, nxt, _, _ in data:
            f(x, now, nxt)

    return min(timeit.repeat(loop, number=20, repeat=5)) / (20 * N) * 1e6


def measure():
    """One process's cells: {controller: [cell, …]}."""
    out = {}
    for label, model, params, kind, gains in CASES:
        m = labc.Model.builtin(model)
        ours = m.controller(params, gains, 0.1)
        compiled = labc.Controller.from_spec({"kind": kind, "gains": gains}, 0.1)
        data = samples(len(m.states))
        out[label] = [
            per_call(ours, data, rates=False),
            per_call(ours, data),
            per_call(ours, data, lists=True, rates=False),
            per_call(compiled, data),
            empty_loop(data),
        ]
    return out


def main():
    # The same calls run in different processes take one of two speeds (about 1.7x apart on
    # the machine this was written on; the instruction counts are the same): each cell is the
    # median over fresh processes, with the fastest and slowest beside it.
    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 7
    results = []
    for _ in range(runs):
        # numpy's OpenBLAS threads, idle here, would otherwise spin beside the loop at start.
        env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
        done = subprocess.run(
            [sys.executable, __file__, "--one"], capture_output=True, text=True, check=True, env=env
        )
        results.append(json.loads(done.stdout))
    print(
        f"labc {labc.__version__}: microseconds per Controller.step call, median over {runs} "
        f"processes (fastest–slowest), each the best of 5 x 20 x {N} calls"
    )
    print(
        "| controller | `step(x, now, next)` | with `rates=`, `accels=` | lists | "
        "compiled (`from_spec`, with rates) | the Python loop alone |"
    )
    print("|---|---:|---:|---:|---:|---:|")
    for label in results[0]:
        cells = []
        for k in range(len(results[0][label])):
            v = sorted(r[label][k] for r in results)
            cells.append(f"{statistics.median(v):.2f} ({v[0]:.2f}–{v[-1]:.2f})")
        print(f"| {label} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    if sys.argv[1:] == ["--one"]:
        print(json.dumps(measure()))
    else:
        main()
