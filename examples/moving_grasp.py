"""A 50 Hz grasp-reaching loop on a simulated Panda with an object sliding on the table.

    python examples/moving_grasp.py MODEL_DIR     # the learned grasp cost (nmf train's output)
    python examples/moving_grasp.py oracle box_a  # pose reaching to the ground-truth grasps

The arm is simulated by following the controller's command exactly (a position-controlled
arm); on a real robot, `q` and `qd` come from the joint encoders and `object_pose` from
the tracker, and the command's `q`, `qd` (or `qdd`) go to the joint controller. Prints the
TCP's distance to the closest grasp of the moving object every half second.
"""

import sys
import time

import numpy as np

import nmf


def main():
    source = sys.argv[1] if len(sys.argv) > 1 else "oracle"
    model = "oracle" if source == "oracle" else nmf.Model.load(source)
    obj = sys.argv[2] if len(sys.argv) > 2 else ("box_a" if model == "oracle" else None)
    robot = nmf.Robot.panda()
    ctrl = nmf.Controller(model, robot, object=obj, seed=0)

    # The object rests on the table 0.5 m in front of the robot, turned 30°, and slides
    # sideways at 1 cm/s.
    yaw = np.radians(30.0)
    place = np.eye(4)
    place[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]
    place[:3, 3] = [0.5, -0.05, 0.0]
    object_pose = place @ ctrl.rest
    velocity = np.array([0.0, 0.01, 0.0])

    # Start with the hand 25 cm above the object.
    start = robot.fk(robot.home)
    start[:3, 3] = object_pose[:3, 3] + [0.0, 0.0, 0.25]
    q = robot.ik(start)["q"]
    qd = np.zeros(robot.dof)

    steps = int(10.0 / ctrl.dt)
    step_times = []
    for k in range(steps + 1):
        if k % int(0.5 / ctrl.dt) == 0:
            e = ctrl.grasp_error(q, object_pose)
            print(f"t = {k * ctrl.dt:4.1f} s  TCP to grasp {e['grasp']:3d}: {1000 * e['translation_error']:6.1f} mm, {e['rotation_error_deg']:5.1f}°")
        if k == steps:
            break
        began = time.perf_counter()
        command = ctrl.step(q, qd, object_pose, velocity)
        step_times.append(time.perf_counter() - began)
        q, qd = command["q"], command["qd"]
        object_pose[:3, 3] += velocity * ctrl.dt
    ms = 1000 * np.array(step_times)
    print(f"control step: median {np.median(ms):.1f} ms, p99 {np.percentile(ms, 99):.1f} ms over {len(ms)} steps")


if __name__ == "__main__":
    main()
