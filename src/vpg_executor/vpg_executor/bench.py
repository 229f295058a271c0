"""Executor benchmarks: IK / FK time and FK(IK) accuracy over random reachable poses, and the time
to plan a ruckig joint motion and a straight tool line, for the cell's arm (``ur_type`` and
``ur_calibration_file`` of config/sim_cell.yaml, or --ur-type / --calibration).
``python -m vpg_executor.bench [--ur-type ur5e] [--calibration FILE] [--json]``."""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from vpg_perception.cell_config import find_config_dir, read_node_parameters
from vpg_perception.ur_types import UR_TYPES, robot_model

from .config import ExecutorConfig
from .kinematics import IKError, URKinematics, rotation_angle_between, top_down_rotation
from .trajectory import plan_joint_motion, plan_tool_line


def _stats_us(seconds: list[float]) -> dict:
    us = np.asarray(seconds) * 1e6
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)), "min_us": float(us.min())}


def run(poses: int = 10_000, seed: int = 0, ur_type: str = "ur5", calibration_file: str = "") -> dict:
    model = robot_model(ur_type, calibration_file)
    # The UR10/UR10e/UR16e base and shoulder are slower than the default limit.
    config = ExecutorConfig(joint_velocity_limit=min(ExecutorConfig.joint_velocity_limit,
                                                     min(model.ur_type.max_velocity_rad_s)))
    kin = URKinematics(0.215, config.joint_position_limits, model=model)
    rng = np.random.default_rng(seed)
    limits = np.asarray(config.joint_position_limits)
    ik_times, fk_times, position_err, angle_err, failures = [], [], 0.0, 0.0, 0
    for _ in range(poses):
        q = rng.uniform(-limits, limits)
        start = time.perf_counter()
        pose = kin.forward(q)
        fk_times.append(time.perf_counter() - start)
        start = time.perf_counter()
        try:
            solution = kin.solve(pose[:3, 3], pose[:3, :3], q + rng.normal(0.0, 0.3, 6))
        except IKError:  # a calibrated chain's Newton steps may not converge right at a singularity
            failures += 1
            continue
        ik_times.append(time.perf_counter() - start)
        back = kin.forward(solution)
        position_err = max(position_err, float(np.abs(back[:3, 3] - pose[:3, 3]).max()))
        angle_err = max(angle_err, rotation_angle_between(back[:3, :3], pose[:3, :3]))
    home = config.home
    joint_times, line_times, unreachable = [], [], 0
    while len(joint_times) < 200:
        target = [rng.uniform(-0.7, -0.3), rng.uniform(-0.2, 0.2), 0.15]
        yaw = rng.uniform(-np.pi, np.pi)
        try:
            q_goal = kin.solve_top_down(target, yaw, home)
        except IKError:  # the sim workspace is beyond a UR3's reach in places
            unreachable += 1
            if unreachable > 10_000:
                raise
            continue
        start = time.perf_counter()
        plan_joint_motion(home, q_goal, config.limits, config.joint_names, config.sample_period_s)
        joint_times.append(time.perf_counter() - start)
        rotation = kin.forward(q_goal)[:3, :3]
        start = time.perf_counter()
        plan_tool_line(kin, q_goal, [target[0], target[1], 0.02], rotation, config.limits, config.joint_names,
                       config.linear_speed_m_s, config.linear_acceleration_m_s2, config.sample_period_s)
        line_times.append(time.perf_counter() - start)
    return {"arm": model.describe(), "poses": poses, "ik": _stats_us(ik_times), "fk": _stats_us(fk_times),
            "fk_ik_max_position_error_m": position_err, "fk_ik_max_angle_error_rad": angle_err,
            "ik_failures": failures,
            "plan_joint_motion": _stats_us(joint_times), "plan_tool_line_13cm": _stats_us(line_times),
            "unreachable_targets_skipped": unreachable}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="vpg bench executor", description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=10_000, help="random poses for the IK figures")
    parser.add_argument("--json", action="store_true", help="print a machine-readable summary")
    parser.add_argument("--ur-type", choices=sorted(UR_TYPES), help="arm type (default: ur_type of config/sim_cell.yaml)")
    parser.add_argument("--calibration", metavar="FILE",
                        help="factory calibration (ur_calibration's YAML; default: ur_calibration_file of config/sim_cell.yaml)")
    args = parser.parse_args(argv)
    shared = read_node_parameters(find_config_dir() / "sim_cell.yaml")
    ur_type = args.ur_type or str(shared.get("ur_type", "ur5"))
    calibration = args.calibration if args.calibration is not None else str(shared.get("ur_calibration_file", ""))
    result = run(args.poses, ur_type=ur_type, calibration_file=calibration)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for key, value in result.items():
            print(f"{key:<28} {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
