"""The kinematic robot from Python: declare it in a string, check its gains, simulate it on
the paper's eight against the realistic dynamic robot, and plot (when matplotlib is installed).

    pip install ./python        # or: maturin develop -m python/Cargo.toml
    python python/examples/unicycle.py [out.png]
"""

import sys

import numpy as np

import labc

UNICYCLE = """
labc::labc_model! {
    /// The kinematic unicycle: position (x, y), heading theta, speed v and turn rate w.
    pub struct Unicycle;
    params { }
    states { x, y, theta }
    inputs { v, w }
    dynamics {
        der(x) = v * cos(theta);
        der(y) = v * sin(theta);
        der(theta) = w;
    }
    tracked { x, y }
    sacrificed { theta }
    discretization = euler;
}
"""

model = labc.Model(UNICYCLE)
print(f"{model.name}: states {model.states}, inputs {model.inputs}, gains {model.gains}")

# Will these gains work? The closed loop on the design's own model, about a line at 0.3 m/s.
gains = {"tracked": 0.85, "sacrificed": 0.2}
check = model.check(None, gains, 0.1)
print(f"rho = {check.rho:.4f} ({check.verdict}); slowest mode in {', '.join(check.slowest_in)}")

# The eight of the paper (60 s a lap) with the realistic dynamic robot (Pioneer 3-DX with
# laser) as the true plant, its command limits, 10 RK4 substeps per period.
controller = model.controller(None, gains, 0.1)
runs = labc.simulate(
    {"model": "pioneer-dynamic", "preset": "p3dx-laser", "limits": {"vc": 0.75, "wc": 1.745}},
    {"LABC (Euler)": controller},
    {"kind": "eight", "center": [1.0, -1.0], "amplitude": [2.0, 1.0], "omega": 2 * np.pi / 60},
    60.0,
    substeps=10,
    settle_time=10.0,
)
run = runs["LABC (Euler)"]
m = run.metrics
err = np.hypot(*(run.states[:, :2] - run.reference).T)
print(
    f"cost (45) {m['cost']:.4f}, after settling {m['cost_after_settle']:.6f}; "
    f"IAE x {m['iae'][0]:.4f}, y {m['iae'][1]:.4f}; saturated {100 * m['saturated_fraction']:.1f} %; "
    f"effort {m['effort']:.4f}; chatter {m['chatter']:.4f}"
)
print(f"largest error after 10 s: {1000 * err[run.t >= 10].max():.2f} mm")

try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    print("matplotlib is not installed: no figure")
else:
    out = sys.argv[1] if len(sys.argv) > 1 else "unicycle-eight.png"
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 4))
    ax.plot(run.reference[:, 0], run.reference[:, 1], "k--", label="reference")
    ax.plot(run.states[:, 0], run.states[:, 1], label="robot")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend()
    # What the robot received (the commands clipped to its limits), the commands faint.
    for j, (name, limit) in enumerate(zip(run.command_names, (0.75, 1.745))):
        c = f"C{j}"
        bx.plot(run.t, run.commands[:, j], color=c, alpha=0.3, lw=0.8)
        bx.plot(run.t, run.applied[:, j], color=c, label=f"{name} applied (command faint)")
        bx.axhline(limit, color=c, ls=":", lw=0.8)
        bx.axhline(-limit, color=c, ls=":", lw=0.8)
    bx.set_ylim(-2.0, 2.0)
    bx.set_xlabel("t (s)")
    bx.set_ylabel("input (m/s, rad/s); limits dotted")
    bx.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print(f"figure: {out}")
