"""Push and grasp primitives as in the original VPG, written against the motion interface
(``motion.Arm``): they never touch the simulator or ROS, so the same code runs in-process on the
PyBullet cell, behind the executor node, or on a test double.

Positions are metres in base_link; ``surface_z`` is the local top under the tool (heightmap
maximum around the action pixel, plus the workspace floor); angles are radians about +z.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from vpg_perception.task import Primitive

from .motion import Arm


@dataclasses.dataclass
class PrimitiveOutcome:
    """What a primitive did: grasp_success and gripper_width_m (after the lift) for grasps."""

    primitive: Primitive
    grasp_success: bool = False
    gripper_width_m: float = 0.0
    tcp_targets: list[np.ndarray] = dataclasses.field(default_factory=list)


def grasp_height(surface_z: float, table_height: float, depth_m: float, min_height_m: float) -> float:
    """TCP height for a grasp: ``depth_m`` below the local top, never below table + ``min_height_m``."""
    return max(surface_z - depth_m, table_height + min_height_m)


def push_end(start_xy: Sequence[float], angle_rad: float, length_m: float, arm: Arm) -> np.ndarray:
    """End of the push stroke: ``length_m`` along (cos a, sin a), each coordinate clamped to the
    workspace (as in the original)."""
    ws = arm.cell.workspace
    x = min(max(start_xy[0] + length_m * math.cos(angle_rad), ws.x_min), ws.x_max)
    y = min(max(start_xy[1] + length_m * math.sin(angle_rad), ws.y_min), ws.y_max)
    return np.array([x, y])


def grasp_depth(requested_m: float, configured_m: float) -> float:
    """Fingertip depth below the local top: the action's when it asks for a shallower grasp
    (0 < requested < configured), else the configured one; never deeper than configured."""
    return requested_m if 0.0 < requested_m < configured_m else configured_m


def grasp(arm: Arm, x: float, y: float, surface_z: float, angle_rad: float, depth_m: float = 0.0) -> PrimitiveOutcome:
    """Top-down grasp with the jaws closing along (cos a, sin a): approach above the target,
    open, descend, close, lift, judge success by the finger width, carry a held object to the
    drop position, release, and go home (out of the camera's view). ``depth_m``: the action's
    fingertip depth (``grasp_depth``; 0 = the config's)."""
    cfg, cell = arm.config, arm.cell
    z = grasp_height(surface_z, cell.table_height, grasp_depth(depth_m, cfg.grasp_depth_m), cfg.grasp_min_height_m)
    above = np.array([x, y, max(surface_z, z) + cfg.approach_height_m])
    target = np.array([x, y, z])
    outcome = PrimitiveOutcome(Primitive.GRASP, tcp_targets=[above, target])
    # Refuse an out-of-bounds grasp before anything moves.
    arm.check_tcp_target(above)
    arm.check_tcp_target(target)
    arm.phase("approach")
    arm.move_to(above, angle_rad, "approach")
    arm.phase("open")
    arm.open_gripper()
    arm.phase("descend")
    arm.move_line(target, "descend")
    arm.phase("close")
    arm.close_gripper()
    arm.phase("lift")
    arm.move_line(above, "lift")
    outcome.gripper_width_m = float(arm.gripper_width())
    outcome.grasp_success = outcome.gripper_width_m > cfg.grasp_success_min_width_m
    if outcome.grasp_success:
        arm.phase("drop")
        arm.move_to(cell.drop_position, angle_rad, "drop", allow_outside_workspace=True)
        arm.open_gripper()
    else:
        arm.open_gripper()
    arm.phase("retreat")
    arm.move_home()
    return outcome


def push(arm: Arm, x: float, y: float, surface_z: float, angle_rad: float) -> PrimitiveOutcome:
    """Push with closed fingers: start just above the surface at (x, y), stroke ``push_length_m``
    along (cos a, sin a) clamped to the workspace, lift, go home."""
    cfg, cell = arm.config, arm.cell
    z = max(surface_z + cfg.push_height_m, cell.table_height + cfg.push_min_height_m)
    start = np.array([x, y, z])
    end = np.append(push_end((x, y), angle_rad, cfg.push_length_m, arm), z)
    above_start = start + [0.0, 0.0, cfg.approach_height_m]
    above_end = end + [0.0, 0.0, cfg.approach_height_m]
    outcome = PrimitiveOutcome(Primitive.PUSH, tcp_targets=[above_start, start, end, above_end])
    for p in outcome.tcp_targets:
        arm.check_tcp_target(p)
    arm.phase("close")
    arm.close_gripper()
    arm.phase("approach")
    arm.move_to(above_start, angle_rad, "approach")
    arm.phase("descend")
    arm.move_line(start, "descend")
    arm.phase("push")
    arm.move_line(end, "push")
    arm.phase("lift")
    arm.move_line(above_end, "lift")
    arm.phase("retreat")
    arm.move_home()
    return outcome


def local_top(height_m: np.ndarray, row: int, col: int, radius_px: int) -> float:
    """Largest height (m above the workspace floor) in the window of +-``radius_px`` cells around
    (row, col) of a heightmap (rows index y, columns x); 0 when the window is off the grid."""
    rows, cols = height_m.shape
    window = height_m[max(row - radius_px, 0):min(row + radius_px + 1, rows),
                      max(col - radius_px, 0):min(col + radius_px + 1, cols)]
    if window.size == 0:
        return 0.0
    value = float(np.nanmax(window)) if np.isfinite(window).any() else 0.0
    return max(value, 0.0)
