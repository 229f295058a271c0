"""One VPG step, the executor's rules in one place: where the tool goes, the primitive on the arm,
recovery after a failure, and the score from the heightmaps before and after.

No rclpy and no message types: executor_node's StepRunner (graph) and the in-process cell both
call ``execute_step``, so the two paths agree by construction. Positions are metres in base_link;
heightmaps follow the one grid (rows <-> y, cols <-> x, see vpg_perception.cell_config).
"""
from __future__ import annotations

import dataclasses
import logging
from typing import Callable, Optional

import numpy as np

from vpg_perception.cell_config import CellConfig
from vpg_perception.heightmap import HeightmapData
from vpg_perception.task import Primitive

from . import primitives, rewards
from .config import ExecutorConfig
from .kinematics import IKError
from .motion import Arm, Cancelled, MotionError, SafetyError
from .trajectory import TrajectoryError

LOG = logging.getLogger(__name__)
# What a refused or failed primitive raises: the step fails, the arm recovers, the loop goes on.
FAILURES = (IKError, SafetyError, TrajectoryError, MotionError)


@dataclasses.dataclass(frozen=True)
class PrimitiveRequest:
    """A primitive to run on heightmap cell (row <-> y, col <-> x) with yaw ``angle_rad`` about +z.

    ``xy_m``: the tool target in base_link when the caller gives one (a pose), else the cell centre.
    ``grasp_depth_m``: fingertip depth below the local top for a grasp; 0 = the executor's.
    """

    primitive: Primitive
    row: int
    col: int
    rotation: int
    angle_rad: float
    grasp_depth_m: float = 0.0
    xy_m: Optional[tuple[float, float]] = None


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


def run_primitive(arm: Arm, request: PrimitiveRequest, x: float, y: float, top: float) -> primitives.PrimitiveOutcome:
    if request.primitive == Primitive.GRASP:
        return primitives.grasp(arm, x, y, top, float(request.angle_rad), float(request.grasp_depth_m))
    return primitives.push(arm, x, y, top, float(request.angle_rad))


def recover(arm: Arm, cell: CellConfig, config: ExecutorConfig) -> bool:
    """After a failed motion: lift straight up if low over the workspace, then go home, so the loop
    can go on. False (logged) when the arm could not be brought home: the cell needs a look."""
    try:
        p = arm.tcp_position()
        safe_z = cell.table_height + config.approach_height_m
        if p[2] < safe_z and cell.workspace.contains_xy(p[0], p[1], config.workspace_margin_m):
            arm.move_line([p[0], p[1], safe_z], "recover_lift")
        arm.move_home()
        return True
    except (Cancelled, *FAILURES) as error:
        LOG.error("could not bring the arm home after a failure: %s; check the cell", error)
        return False


def score(request: PrimitiveRequest, outcome: primitives.PrimitiveOutcome, before: HeightmapData,
          after: Optional[HeightmapData]) -> rewards.PrimitiveScore:
    """The executor's reward rules; with no heightmap after the motion the scene counts as unchanged
    (only a held grasp is a change)."""
    after_height = after.height if after is not None else before.height
    return rewards.score_primitive(request.primitive, request.row, request.col, request.rotation, request.angle_rad,
                                   outcome.grasp_success, outcome.gripper_width_m, before.height, after_height,
                                   before.stamp_ns * 1e-9, (after.stamp_ns if after is not None else 0) * 1e-9)


def execute_step(arm: Arm, cell: CellConfig, config: ExecutorConfig, request: PrimitiveRequest,
                 before: HeightmapData, observe_after: Callable[[], Optional[HeightmapData]]) -> StepResult:
    """Target, run the primitive, recover on failure, then observe the scene (``observe_after``:
    the first heightmap of the scene after the motion, arm at home; None if none came) and score it.
    Cancellation is reported, not raised: the arm has been stopped where it was."""
    request = dataclasses.replace(request, primitive=Primitive.parse(request.primitive))
    name = request.primitive.label
    x, y, top = target_of(request, before.height, cell, config)
    try:
        outcome = run_primitive(arm, request, x, y, top)
    except Cancelled as error:
        return StepResult(False, str(error), request, before, cancelled=True, recovered=False)
    except FAILURES as error:
        LOG.warning("%s at (%.3f, %.3f) failed: %s", name, x, y, error)
        recovered = recover(arm, cell, config)
        return StepResult(False, f"{name} failed: {error}", request, before, recovered=recovered)
    after = observe_after()
    result = StepResult(True, f"{name} done", request, before, after, score(request, outcome, before, after))
    LOG.info("%s: reward %s, grasp %s, %d cells changed", name, result.reward, result.grasp_success,
             result.score.changed_cells)
    return result


__all__ = ["FAILURES", "PrimitiveRequest", "StepResult", "execute_step", "recover", "run_primitive", "score",
           "target_of"]
