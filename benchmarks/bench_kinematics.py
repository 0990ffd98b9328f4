"""Forward kinematics of 2,048 Kuavo 4Pro configurations: tgmp's batch call against a Python loop
of MuJoCo's `mj_kinematics` on the same URDF. Prints configurations per second and the ratio.

    .venv/bin/python benchmarks/bench_kinematics.py [--batch 2048] [--repeats 5]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import mujoco
import numpy as np
import tgmp

URDF = Path(__file__).resolve().parents[1] / "assets" / "robots" / "kuavo_s45" / "kuavo_s45.urdf"


def best_time(fn, repeats: int) -> float:
    """Best wall time of `repeats` calls of `fn`, seconds."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=2048)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    robot = tgmp.RobotModel.from_urdf(URDF)
    model = mujoco.MjModel.from_xml_path(str(URDF))
    data = mujoco.MjData(model)
    limits = robot.joint_limits
    q = np.random.default_rng(0).uniform(limits[:, 0], limits[:, 1], size=(args.batch, robot.dof))
    ids = np.array([model.body(n).id for n in robot.link_names])
    xpos = np.empty((args.batch, len(ids), 3))
    xquat = np.empty((args.batch, len(ids), 4))

    def mujoco_loop() -> None:
        for i in range(args.batch):
            data.qpos[:] = q[i]
            mujoco.mj_kinematics(model, data)
            xpos[i] = data.xpos[ids]
            xquat[i] = data.xquat[ids]

    def tgmp_batch() -> None:
        robot.forward_kinematics(q)

    poses = robot.forward_kinematics(q)
    mujoco_loop()
    worst = float(np.abs(poses[..., :3] - xpos).max())

    t_mujoco = best_time(mujoco_loop, args.repeats)
    t_tgmp = best_time(tgmp_batch, args.repeats)
    rate_mujoco = args.batch / t_mujoco
    rate_tgmp = args.batch / t_tgmp
    print(f"forward kinematics, {args.batch} configurations, {robot.dof} joints, {robot.num_links} links")
    print(f"cpus: {os.cpu_count()}; best of {args.repeats}; max position difference {worst:.2e} m")
    print(f"mujoco mj_kinematics python loop: {rate_mujoco:12.0f} configurations/s ({t_mujoco * 1e3:.2f} ms)")
    print(f"tgmp RobotModel.forward_kinematics: {rate_tgmp:10.0f} configurations/s ({t_tgmp * 1e3:.2f} ms)")
    print(f"ratio tgmp / mujoco loop: {rate_tgmp / rate_mujoco:.2f}x")


if __name__ == "__main__":
    main()
