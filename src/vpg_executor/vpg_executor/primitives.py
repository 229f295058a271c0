"""Push and grasp primitives as in the original VPG, written against the motion interface
(``motion.Arm``): they never touch the simulator or ROS, so the same code runs in-process on the
PyBullet cell, behind the executor node, or on a test double.

Every descent is guarded by the flange wrench, as a real UR + RG2 cell must be: the open fingers
may touch nothing before they close, so a grasp descent stops once the filtered force passes
``contact_force_limit_n``; it closes there only if the fingertips got ``min_hold_depth_m`` below
the local top (enough of the object between the pads), and otherwise lifts off as a failed grasp.
A push touches on purpose: its stroke stops at ``push_force_limit_n`` (pressing into the table or
a wedged pile), its descent like a grasp's. Guarded descents run at ``guarded_speed_m_s`` from
``guard_start_m`` above the highest point under the open jaws, so the arm brakes in a millimetre.

Positions are metres in base_link; ``surface_z`` is the local top under the tool (heightmap
maximum around the action pixel, plus the workspace floor); ``clear_z`` the highest point under
the open jaws and their fingers; angles are radians about +z.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from vpg_perception.task import Primitive

from .motion import Arm, ContactStop


@dataclasses.dataclass
class PrimitiveOutcome:
    """What a primitive did: grasp_success and gripper_width_m (after the lift) for grasps;
    ``max_force_n`` the largest filtered flange force of all its motions; ``contact_stop`` whether a
    guarded motion stopped on contact, and ``stopped_height_m`` the TCP height where it did."""

    primitive: Primitive
    grasp_success: bool = False
    gripper_width_m: float = 0.0
    tcp_targets: list[np.ndarray] = dataclasses.field(default_factory=list)
    max_force_n: float = 0.0
    contact_stop: bool = False
    stopped_height_m: float | None = None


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


def guarded_descent(arm: Arm, target: np.ndarray, clear_z: float, limit_n: float, label: str,
                    outcome: PrimitiveOutcome) -> bool:
    """Descend to ``target``: at the line speed down to ``guard_start_m`` above ``clear_z``, then at
    ``guarded_speed_m_s``, both guarded at ``limit_n``. True when it got there; False (the arm at
    rest where it stopped, recorded in ``outcome``) when contact stopped it."""
    cfg = arm.config
    slow_from = np.array([target[0], target[1], max(clear_z + cfg.guard_start_m, target[2])])
    try:
        if slow_from[2] < arm.tcp_position()[2] - 1e-4:
            arm.move_line(slow_from, label, guard=arm.guard(limit_n, tool_contact=True))
        arm.move_line(target, label, speed_m_s=cfg.guarded_speed_m_s, guard=arm.guard(limit_n, tool_contact=True))
        return True
    except ContactStop:
        outcome.contact_stop = True
        outcome.stopped_height_m = float(arm.tcp_position()[2])
        return False


def grasp(arm: Arm, x: float, y: float, surface_z: float, angle_rad: float, depth_m: float = 0.0,
          clear_z: float | None = None) -> PrimitiveOutcome:
    """Top-down grasp with the jaws closing along (cos a, sin a): approach above the target,
    open, descend (guarded), close, lift, judge success by the finger width, carry a held object
    to the drop position, release, and go home (out of the camera's view). ``depth_m``: the
    action's fingertip depth (``grasp_depth``; 0 = the config's). ``clear_z``: the highest point
    under the open jaws (default ``surface_z``); the descent slows down above it."""
    cfg, cell = arm.config, arm.cell
    z = grasp_height(surface_z, cell.table_height, grasp_depth(depth_m, cfg.grasp_depth_m), cfg.grasp_min_height_m)
    clear_z = max(surface_z, clear_z if clear_z is not None else surface_z)
    above = np.array([x, y, max(clear_z, z) + cfg.approach_height_m])
    target = np.array([x, y, z])
    outcome = PrimitiveOutcome(Primitive.GRASP, tcp_targets=[above, target])
    # Refuse an out-of-bounds grasp before anything moves.
    arm.check_tcp_target(above)
    arm.check_tcp_target(target)
    arm.reset_force()
    try:
        arm.phase("approach")
        arm.move_to(above, angle_rad, "approach")
        arm.phase("open")
        arm.open_gripper()
        arm.phase("descend")
        reached = guarded_descent(arm, target, clear_z, cfg.contact_force_limit_n, "descend", outcome)
        # Stopped on contact: close only with enough of the object between the pads to hold it.
        holdable = reached or surface_z - outcome.stopped_height_m >= cfg.min_hold_depth_m
        if holdable:
            arm.phase("close")
            arm.close_gripper()
        arm.phase("lift")
        arm.move_line(above, "lift")
        if holdable:
            outcome.gripper_width_m = float(arm.gripper_width())
            outcome.grasp_success = outcome.gripper_width_m > cfg.grasp_success_min_width_m
        if outcome.grasp_success:
            arm.phase("drop")
            arm.move_to(cell.drop_position, angle_rad, "drop", allow_outside_workspace=True)
            arm.open_gripper()
        elif holdable:
            arm.open_gripper()
        arm.phase("retreat")
        arm.move_home()
    finally:
        outcome.max_force_n = arm.max_force_n
    return outcome


def push(arm: Arm, x: float, y: float, surface_z: float, angle_rad: float,
         clear_z: float | None = None) -> PrimitiveOutcome:
    """Push with closed fingers: start just above the surface at (x, y), stroke ``push_length_m``
    along (cos a, sin a) clamped to the workspace, lift, go home. The descent is guarded like a
    grasp's (stopped on contact, it lifts off and goes home); the stroke at ``push_force_limit_n``
    (stopped, it lifts off where it is)."""
    cfg, cell = arm.config, arm.cell
    z = max(surface_z + cfg.push_height_m, cell.table_height + cfg.push_min_height_m)
    start = np.array([x, y, z])
    end = np.append(push_end((x, y), angle_rad, cfg.push_length_m, arm), z)
    above_start = start + [0.0, 0.0, cfg.approach_height_m]
    above_end = end + [0.0, 0.0, cfg.approach_height_m]
    outcome = PrimitiveOutcome(Primitive.PUSH, tcp_targets=[above_start, start, end, above_end])
    for p in outcome.tcp_targets:
        arm.check_tcp_target(p)
    arm.reset_force()
    try:
        arm.phase("close")
        arm.close_gripper()
        arm.phase("approach")
        arm.move_to(above_start, angle_rad, "approach")
        arm.phase("descend")
        if guarded_descent(arm, start, surface_z if clear_z is None else clear_z, cfg.contact_force_limit_n,
                           "descend", outcome):
            arm.phase("push")
            try:
                arm.move_line(end, "push", guard=arm.guard(cfg.push_force_limit_n))
            except ContactStop:
                outcome.contact_stop = True
                outcome.stopped_height_m = float(arm.tcp_position()[2])
        arm.phase("lift")
        here = arm.tcp_position()
        arm.move_line([here[0], here[1], z + cfg.approach_height_m], "lift")
        arm.phase("retreat")
        arm.move_home()
    finally:
        outcome.max_force_n = arm.max_force_n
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
