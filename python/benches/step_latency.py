"""Latency of `Controller.step` from Python against the Rust control step inside it.

    python python/benches/step_latency.py MODEL_DIR [STEPS]

Runs STEPS control steps (default 500) of the learned controller on a static object in a
closed loop (the arm follows the command) and prints, per call, the wall time Python
sees and the part the Rust MPPI step reports for itself (`seconds`): the difference is
what the binding adds (argument conversion, the result dict, the arm's integration and
the fields' answer at the measured state).
"""

import sys
import time

import numpy as np

import nmf


def main():
    model = nmf.Model.load(sys.argv[1])
    steps = int(sys.argv[2]) if len(sys.argv) > 2 else 500
    robot = nmf.Robot.panda()
    ctrl = nmf.Controller(model, robot, seed=0)
    pose = ctrl.rest.copy()
    pose[:3, 3] += [0.5, 0.0, 0.0]
    start = robot.fk(robot.home)
    start[:3, 3] = pose[:3, 3] + [0.0, 0.0, 0.25]
    q, qd = robot.ik(start)["q"], np.zeros(robot.dof)
    wall, rust = [], []
    for _ in range(steps):
        began = time.perf_counter()
        c = ctrl.step(q, qd, pose)
        wall.append(time.perf_counter() - began)
        rust.append(c["seconds"])
        q, qd = c["q"], c["qd"]
    wall, rust = 1000 * np.array(wall), 1000 * np.array(rust)
    extra = wall - rust
    print(f"{steps} steps: Python wall median {np.median(wall):.2f} ms (p99 {np.percentile(wall, 99):.2f}), "
          f"Rust step median {np.median(rust):.2f} ms (p99 {np.percentile(rust, 99):.2f}), "
          f"binding median {1000 * np.median(extra):.0f} µs (p99 {1000 * np.percentile(extra, 99):.0f} µs)")


if __name__ == "__main__":
    main()
