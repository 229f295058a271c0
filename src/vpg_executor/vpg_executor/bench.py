"""Executor benchmarks: IK / FK time and FK(IK) accuracy over random reachable poses, and the time
to plan a ruckig joint motion and a straight tool line. ``python -m vpg_executor.bench [--json]``."""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from .config import ExecutorConfig
from .kinematics import UR5Kinematics, rotation_angle_between, top_down_rotation
from .trajectory import plan_joint_motion, plan_tool_line


def _stats_us(seconds: list[float]) -> dict:
    us = np.asarray(seconds) * 1e6
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)), "min_us": float(us.min())}


def run(poses: int = 10_000, seed: int = 0) -> dict:
    config = ExecutorConfig()
    kin = UR5Kinematics(0.215, config.joint_position_limits)
    rng = np.random.default_rng(seed)
    limits = np.asarray(config.joint_position_limits)
    ik_times, fk_times, position_err, angle_err = [], [], 0.0, 0.0
    for _ in range(poses):
        q = rng.uniform(-limits, limits)
        start = time.perf_counter()
        pose = kin.forward(q)
        fk_times.append(time.perf_counter() - start)
        start = time.perf_counter()
        solution = kin.solve(pose[:3, 3], pose[:3, :3], q + rng.normal(0.0, 0.3, 6))
        ik_times.append(time.perf_counter() - start)
        back = kin.forward(solution)
        position_err = max(position_err, float(np.abs(back[:3, 3] - pose[:3, 3]).max()))
        angle_err = max(angle_err, rotation_angle_between(back[:3, :3], pose[:3, :3]))
    home = config.home
    joint_times, line_times = [], []
    for _ in range(200):
        target = [rng.uniform(-0.7, -0.3), rng.uniform(-0.2, 0.2), 0.15]
        yaw = rng.uniform(-np.pi, np.pi)
        q_goal = kin.solve_top_down(target, yaw, home)
        start = time.perf_counter()
        plan_joint_motion(home, q_goal, config.limits, config.joint_names, config.sample_period_s)
        joint_times.append(time.perf_counter() - start)
        rotation = kin.forward(q_goal)[:3, :3]
        start = time.perf_counter()
        plan_tool_line(kin, q_goal, [target[0], target[1], 0.02], rotation, config.limits, config.joint_names,
                       config.linear_speed_m_s, config.linear_acceleration_m_s2, config.sample_period_s)
        line_times.append(time.perf_counter() - start)
    return {"poses": poses, "ik": _stats_us(ik_times), "fk": _stats_us(fk_times),
            "fk_ik_max_position_error_m": position_err, "fk_ik_max_angle_error_rad": angle_err,
            "plan_joint_motion": _stats_us(joint_times), "plan_tool_line_13cm": _stats_us(line_times)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="vpg bench executor", description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=10_000, help="random poses for the IK figures")
    parser.add_argument("--json", action="store_true", help="print a machine-readable summary")
    args = parser.parse_args(argv)
    result = run(args.poses)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for key, value in result.items():
            print(f"{key:<28} {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
