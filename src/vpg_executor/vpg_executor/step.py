"""One VPG step, the executor's rules in one place: the request checked before anything moves,
where the tool goes, the primitive on the arm, recovery after a failure or a cancel, and the score
from the heightmaps before and after.

No rclpy and no message types: executor_node's StepRunner (graph) and the in-process cell both
call ``execute_step``, so the two paths agree by construction. Positions are metres in base_link;
heightmaps follow the one grid (rows <-> y, cols <-> x, see vpg_perception.cell_config).
"""
from __future__ import annotations

import dataclasses
import logging
import math
from typing import Callable, Optional

import numpy as np

from vpg_perception.cell_config import ROBOT_FRAME, CellConfig, pose_to_matrix
from vpg_perception.heightmap import HeightmapData
from vpg_perception.task import Primitive

from . import primitives, rewards
from .config import ExecutorConfig
from .kinematics import IKError, rotation_angle_between, top_down_rotation
from .motion import Arm, Cancelled, MotionError, SafetyError
from .robot_ready import RobotNotReady
from .trajectory import TrajectoryError

LOG = logging.getLogger(__name__)
# What a refused or failed primitive raises: the step fails, the arm recovers, the loop goes on.
FAILURES = (IKError, SafetyError, TrajectoryError, MotionError)


@dataclasses.dataclass(frozen=True)
class PrimitiveRequest:
    """A primitive to run on heightmap cell (row <-> y, col <-> x) with yaw ``angle_rad`` about +z.

    ``primitive``: a ``Primitive``, or the raw value a caller sent (``validate_request`` refuses
    anything else). ``xy_m``: the tool target in the robot frame when the caller gives one (a pose), else
    the cell centre. ``grasp_depth_m``: fingertip depth below the local top for a grasp; 0 = the
    executor's. ``frame_id``, ``z_m``, ``orientation_xyzw``: the rest of the caller's pose (ROS
    goals), only checked: the executor always runs the top-down tool at ``angle_rad`` and takes the
    height from its own heightmap.
    """

    primitive: Primitive
    row: int
    col: int
    rotation: int
    angle_rad: float
    grasp_depth_m: float = 0.0
    xy_m: Optional[tuple[float, float]] = None
    frame_id: str = ""
    z_m: float = 0.0
    orientation_xyzw: Optional[tuple[float, float, float, float]] = None


@dataclasses.dataclass
class StepResult:
    """What one step did. ``ok`` False (with ``message``) when the primitive was refused or failed;
    then ``score`` is None, nothing counts as grasped or changed, and ``recovered`` says whether the
    arm got home. ``after`` is None when no heightmap came after the motion (graph time-out)."""

    ok: bool
    message: str
    request: PrimitiveRequest
    before: HeightmapData
    after: Optional[HeightmapData] = None
    score: Optional[rewards.PrimitiveScore] = None
    cancelled: bool = False
    recovered: bool = True
    # A failed primitive has no score; its largest force is still worth reporting.
    failed_max_force_n: float = 0.0

    @property
    def grasp_success(self) -> bool:
        return bool(self.score and self.score.grasp_success)

    @property
    def change_detected(self) -> bool:
        return bool(self.score and self.score.change_detected)

    @property
    def reward(self) -> float:
        return float(self.score.reward) if self.score else 0.0

    @property
    def gripper_width_m(self) -> float:
        return float(self.score.gripper_width_m) if self.score else 0.0

    @property
    def max_force_n(self) -> float:
        """Largest filtered flange force of the primitive, N (also when it failed)."""
        return float(self.score.max_force_n) if self.score else self.failed_max_force_n

    @property
    def contact_stop(self) -> bool:
        return bool(self.score and self.score.contact_stop)


class InvalidRequest(ValueError):
    """A request refused before anything moved; the message names the Action field and what is wrong."""


# The frame of every position the executor takes is the cell's robot_frame (docs/design.md; default
# "base", the UR controller's base); "" is read as it. ur_description's base_link is base turned pi about
# z. A pose stamped base_link is refused, not turned: before the frames were named (issue 16) poses were
# stamped base_link while their numbers were base's, and turning one of those would aim at (-x, -y).
BASE_FRAME = ROBOT_FRAME
# The policy computes ``angle`` as rotation_index x 2 pi / num_rotations in double precision;
# this only absorbs rounding (a rotation step is 0.39 rad).
ANGLE_TOLERANCE_RAD = 1e-3
# Orientation of the given pose against the top-down tool at ``angle``.
ORIENTATION_TOLERANCE_RAD = 0.01
# Quaternions that mean "no orientation given": the message default (identity, a tool pointing
# up, which no primitive uses) and all zeros.
UNSET_ORIENTATIONS = ((0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 0.0))


def _finite(*values: float) -> bool:
    return all(math.isfinite(float(v)) for v in values)


def validate_request(request: PrimitiveRequest, cell: CellConfig, config: ExecutorConfig) -> None:
    """Check the whole request before anything moves; raise InvalidRequest naming the first bad
    Action field. Rules: ``primitive`` PUSH (0) or GRASP (1); ``pixel_row``/``pixel_col`` inside
    the heightmap grid; ``rotation_index`` in 0..num_rotations-1 and ``angle`` finite and equal to
    rotation_index x 2 pi / num_rotations modulo 2 pi (the Transition records the index, which the
    policy learns on); ``grasp_depth`` finite and >= 0; ``pose.header.frame_id`` "" or the cell's robot_frame;
    the pose position finite, and when x/y are given (not both 0) inside the workspace and inside
    the cell (row, col) (within one cell); the orientation unset (identity or zeros) or the
    top-down tool at ``angle`` (or ``angle`` + pi: the same for a two-finger gripper). The pose's z
    is only checked to be finite: the executor takes the local top from its own, newer heightmap."""
    try:
        Primitive.parse(request.primitive)
    except ValueError:
        raise InvalidRequest(f"primitive {request.primitive!r} is neither PUSH ({Primitive.PUSH.value}) nor "
                             f"GRASP ({Primitive.GRASP.value})") from None
    rows, cols = cell.grid_shape
    for field, value, size in (("pixel_row", request.row, rows), ("pixel_col", request.col, cols)):
        if not 0 <= int(value) < size:
            raise InvalidRequest(f"{field} {value} is outside the heightmap grid (0..{size - 1}, "
                                 f"{rows} x {cols} cells)")
    n = config.num_rotations
    if not 0 <= int(request.rotation) < n:
        raise InvalidRequest(f"rotation_index {request.rotation} is outside 0..{n - 1} (num_rotations {n})")
    angle = float(request.angle_rad)
    if not math.isfinite(angle):
        raise InvalidRequest(f"angle {angle} is not a finite number of radians")
    expected = int(request.rotation) * 2.0 * math.pi / n
    off = math.remainder(angle - expected, 2.0 * math.pi)
    if abs(off) > ANGLE_TOLERANCE_RAD:
        raise InvalidRequest(f"angle {angle:.4f} rad does not match rotation_index {request.rotation}: expected "
                             f"{expected:.4f} rad (rotation_index x 2 pi / {n}, modulo 2 pi)")
    depth = float(request.grasp_depth_m)
    if not math.isfinite(depth) or depth < 0.0:
        raise InvalidRequest(f"grasp_depth {depth} must be a finite number of metres >= 0 (0 = the executor's "
                             f"{config.grasp_depth_m} m)")
    if request.frame_id not in ("", cell.robot_frame):
        hint = ("; ur_description's base_link is base turned pi about z (x and y change sign): transform the "
                "pose into base first") if request.frame_id == "base_link" else ""
        raise InvalidRequest(f"pose.header.frame_id {request.frame_id!r} is not {cell.robot_frame!r} (or empty): the "
                             f"executor takes positions in {cell.robot_frame} only{hint}")
    xy = request.xy_m
    if not _finite(request.z_m, *(xy if xy is not None else ())):
        raise InvalidRequest(f"pose.pose.position {(*(xy or (0.0, 0.0)), request.z_m)} holds a non-finite number")
    if xy is not None:
        ws, res = cell.workspace, cell.heightmap_resolution
        if not ws.contains_xy(xy[0], xy[1]):
            raise InvalidRequest(f"pose.pose.position x, y = {xy[0]:.4f}, {xy[1]:.4f} m lies outside the workspace "
                                 f"x {ws.x_min}..{ws.x_max}, y {ws.y_min}..{ws.y_max} m")
        cx, cy = ws.pixel_to_xy(request.row, request.col, res)
        if abs(xy[0] - cx) > res or abs(xy[1] - cy) > res:
            raise InvalidRequest(f"pose.pose.position x, y = {xy[0]:.4f}, {xy[1]:.4f} m is not on pixel_row "
                                 f"{request.row}, pixel_col {request.col} (centre {cx:.4f}, {cy:.4f} m): they must "
                                 f"name the same cell, within {res} m")
    q = request.orientation_xyzw
    if q is not None and tuple(float(v) for v in q) not in UNSET_ORIENTATIONS:
        if not _finite(*q) or abs(math.sqrt(sum(float(v) ** 2 for v in q)) - 1.0) > 1e-3:
            raise InvalidRequest(f"pose.pose.orientation {tuple(q)} is not a unit quaternion (x, y, z, w)")
        given = pose_to_matrix((0.0, 0.0, 0.0, *q))[:3, :3]
        error = min(rotation_angle_between(given, top_down_rotation(yaw)) for yaw in (angle, angle + math.pi))
        if error > ORIENTATION_TOLERANCE_RAD:
            raise InvalidRequest(f"pose.pose.orientation {tuple(round(float(v), 4) for v in q)} is {error:.3f} rad "
                                 f"from the top-down tool at angle {angle:.4f} rad: the executor runs top-down "
                                 "primitives only (leave the orientation unset, or give that one)")


def target_of(request: PrimitiveRequest, height_m: np.ndarray, cell: CellConfig,
              config: ExecutorConfig) -> tuple[float, float, float]:
    """TCP (x, y) and the local top z under it (heightmap maximum around the cell + workspace floor)."""
    res = cell.heightmap_resolution
    if request.xy_m is not None:
        x, y = request.xy_m
    else:
        x, y = cell.workspace.pixel_to_xy(request.row, request.col, res)
    radius = max(0, int(round(config.local_top_radius_m / res)))
    top = primitives.local_top(height_m, request.row, request.col, radius) + cell.workspace.z_min
    return float(x), float(y), float(top)


# Beyond the open jaws' half opening, what the fingers' pads (12 mm) and a margin cover.
FINGER_REACH_M = 0.02


def clear_top(request: PrimitiveRequest, height_m: np.ndarray, cell: CellConfig, config: ExecutorConfig) -> float:
    """The highest point (base_link z) under the tool's footprint: the open jaws and their fingers
    for a grasp (a square of half side opening/2 + FINGER_REACH_M, whatever the yaw), the closed
    fingers for a push; guarded descents slow down above it."""
    res = cell.heightmap_resolution
    half = config.gripper_open_width_m / 2 + FINGER_REACH_M if request.primitive == Primitive.GRASP else FINGER_REACH_M
    radius = max(0, int(round(half / res)))
    return float(primitives.local_top(height_m, request.row, request.col, radius) + cell.workspace.z_min)


def run_primitive(arm: Arm, request: PrimitiveRequest, x: float, y: float, top: float,
                  clear_z: float | None = None) -> primitives.PrimitiveOutcome:
    if request.primitive == Primitive.GRASP:
        return primitives.grasp(arm, x, y, top, float(request.angle_rad), float(request.grasp_depth_m), clear_z)
    return primitives.push(arm, x, y, top, float(request.angle_rad), clear_z)


def recover(arm: Arm, cell: CellConfig, config: ExecutorConfig, settle: bool = False) -> bool:
    """After a failed or cancelled motion: lift straight up if low over the workspace, then go home
    (out of the camera's view), so the loop can go on. ``settle``: first wait until the arm has
    come to rest (a stop may still be braking it). False (logged) when the arm could not be
    brought home: the cell needs a look, or ``arm.should_stop`` (the node shutting down) stopped it."""
    # Told apart from the primitive's own phases, so a contact check does not take the recovery's
    # contacts for a descent's.
    arm.on_phase("recover")
    try:
        if settle:
            arm.wait_until_still()
        p = arm.tcp_position()
        safe_z = cell.table_height + config.approach_height_m
        if p[2] < safe_z and cell.workspace.contains_xy(p[0], p[1], config.workspace_margin_m):
            arm.move_line([p[0], p[1], safe_z], "recover_lift")
        arm.move_home()
        return True
    except Cancelled as error:
        LOG.warning("stopped before the arm got home (%s); it is not in its safe pose", error)
        return False
    except FAILURES as error:
        LOG.error("could not bring the arm home after a failure: %s; check the cell", error)
        return False


def score(request: PrimitiveRequest, outcome: primitives.PrimitiveOutcome, before: HeightmapData,
          after: Optional[HeightmapData]) -> rewards.PrimitiveScore:
    """The executor's reward rules; with no heightmap after the motion the scene counts as unchanged
    (only a held grasp is a change)."""
    after_height = after.height if after is not None else before.height
    return rewards.score_primitive(request.primitive, request.row, request.col, request.rotation, request.angle_rad,
                                   outcome.grasp_success, outcome.gripper_width_m, before.height, after_height,
                                   before.stamp_ns * 1e-9, (after.stamp_ns if after is not None else 0) * 1e-9,
                                   max_force_n=outcome.max_force_n, contact_stop=outcome.contact_stop)


def execute_step(arm: Arm, cell: CellConfig, config: ExecutorConfig, request: PrimitiveRequest,
                 before: HeightmapData, observe_after: Callable[[], Optional[HeightmapData]],
                 recovery_should_stop: Optional[Callable[[], bool]] = None) -> StepResult:
    """Check the request (``validate_request``: refused with the reason, nothing moves), target,
    run the primitive, recover on failure, then observe the scene (``observe_after``: the first
    heightmap of the scene after the motion, arm at home; None if none came; it may raise
    Cancelled) and score it.

    Cancellation is reported, not raised. After a cancel the arm, stopped where it was, goes home
    as after a failure (else the next heightmap shows it and the policy targets it); that
    recovery polls ``recovery_should_stop`` instead of ``arm.should_stop`` (the cancel, which
    stays set): a node that shuts down stops it."""
    try:
        validate_request(request, cell, config)
    except InvalidRequest as error:
        return StepResult(False, f"refused: {error}", request, before)
    request = dataclasses.replace(request, primitive=Primitive.parse(request.primitive))
    name = request.primitive.label
    x, y, top = target_of(request, before.height, cell, config)
    clear_z = clear_top(request, before.height, cell, config)
    try:
        outcome = run_primitive(arm, request, x, y, top, clear_z)
    except Cancelled as error:
        if recovery_should_stop is not None and recovery_should_stop():
            return StepResult(False, f"{name} {error}, not sent home", request, before, cancelled=True,
                              recovered=False)
        recovered = recover(arm.with_stop(recovery_should_stop), cell, config, settle=True)
        return StepResult(False, f"{name} {error}, " + ("then sent home" if recovered else "not home (see the log)"),
                          request, before, cancelled=True, recovered=recovered, failed_max_force_n=arm.max_force_n)
    except RobotNotReady as error:
        # The robot stopped or may not move: recovering would be motion sent to it. It stays put.
        LOG.error("%s at (%.3f, %.3f): %s", name, x, y, error)
        return StepResult(False, f"{name} failed: {error}", request, before, recovered=False,
                          failed_max_force_n=arm.max_force_n)
    except FAILURES as error:
        LOG.warning("%s at (%.3f, %.3f) failed: %s", name, x, y, error)
        recovered = recover(arm, cell, config)
        return StepResult(False, f"{name} failed: {error}", request, before, recovered=recovered,
                          failed_max_force_n=arm.max_force_n)
    try:
        after = observe_after()
    except Cancelled as error:
        return StepResult(False, f"{name} done, arm home, but not scored: {error}", request, before, cancelled=True)
    result = StepResult(True, f"{name} done", request, before, after, score(request, outcome, before, after))
    LOG.info("%s: reward %s, grasp %s, %d cells changed", name, result.reward, result.grasp_success,
             result.score.changed_cells)
    return result


__all__ = ["FAILURES", "InvalidRequest", "clear_top", "PrimitiveRequest", "StepResult", "execute_step", "recover", "run_primitive",
           "score", "target_of", "validate_request"]
