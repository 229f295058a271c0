"""The simulated cell in one process: the graph's libraries wired together without ROS.

What each node does per step, called directly: ``vpg_sim_bridge.cell.SimCell`` (sim_node),
``vpg_perception.heightmap.compute_heightmap`` on the rendered RGB-D frame (heightmap_node), the
executor's push / grasp primitives on an ``Arm`` over its ``SimCellBackend`` and its reward rules
(executor_node, as ``vpg_executor.step_runner.StepRunner.run_step`` does). Simulated time only
advances while something moves, so a step costs the physics, two renders and the arithmetic.

Heightmaps follow DESIGN.md's grid; positions are metres in base_link; stamps nanoseconds of
simulated time.
"""
from __future__ import annotations

import dataclasses
import logging

import numpy as np

from vpg_perception.cell_config import CellConfig, find_config_dir, load_cell_config, read_node_parameters
from vpg_perception.heightmap import HeightmapData, compute_heightmap, depth_mm_to_m

LOG = logging.getLogger(__name__)
PUSH, GRASP = 0, 1


@dataclasses.dataclass(frozen=True)
class CellAction:
    """A primitive to run: heightmap cell (row <-> y, col <-> x), rotation index, yaw angle (rad)."""

    primitive: int
    row: int
    col: int
    rotation: int
    angle_rad: float
    # Grasps: fingertip depth below the local top (m), 0 = the executor's grasp_depth_m.
    grasp_depth_m: float = 0.0


@dataclasses.dataclass
class CellStep:
    """What one executed primitive did; ``transition`` is the executor's ``rewards.Transition``
    (None when the primitive was refused or failed, ``ok`` False with ``message``)."""

    ok: bool
    message: str
    grasp_success: bool
    change_detected: bool
    reward: float
    gripper_width_m: float
    objects_left: int
    before: HeightmapData
    after: HeightmapData
    transition: object | None


def _failures() -> tuple[type[Exception], ...]:
    """What a refused or failed primitive raises (step_runner.FAILURES, without its ROS imports)."""
    from vpg_executor.kinematics import IKError
    from vpg_executor.motion import MotionError, SafetyError
    from vpg_executor.trajectory import TrajectoryError
    return IKError, SafetyError, TrajectoryError, MotionError


def executor_config():
    """ExecutorConfig from config/sim_cell.yaml (shared + ``executor_node`` sections), as the node."""
    from vpg_executor.config import ExecutorConfig
    return ExecutorConfig.from_parameters(read_node_parameters(find_config_dir() / "sim_cell.yaml", "executor_node"))


class InProcessCell:
    """SimCell + heightmaps + primitives + rewards; ``reset``, ``observe``, ``step``.

    ``time_step_s``: physics step (default: sim_node's ``time_step_s`` from config/sim_cell.yaml).
    ``restart_clock``: every reset starts simulated time at 0 again, so a run depends only on its
    seed, not on the runs before it in this process (testing); training keeps one clock.
    """

    def __init__(self, config: CellConfig | None = None, time_step_s: float | None = None,
                 restart_clock: bool = False):
        from vpg_executor.sim_motion import SimCellBackend
        from vpg_sim_bridge.cell import SimCell

        path = find_config_dir() / "sim_cell.yaml"
        self.config = config or load_cell_config(path)
        sim_params = read_node_parameters(path, "sim_node")
        if time_step_s is None:
            time_step_s = float(sim_params.get("time_step_s", 1.0 / 240.0))
        self.executor = executor_config()
        self.sim = SimCell(self.config, time_step_s=time_step_s, shared_params=read_node_parameters(path))
        self.backend = SimCellBackend(self.sim, self.executor)
        self._latest: HeightmapData | None = None
        self.restart_clock = restart_clock

    def close(self) -> None:
        self.sim.close()

    def __enter__(self) -> "InProcessCell":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def reset(self, num_objects: int = 10, test_case: str = "", seed: int = 0) -> int:
        """New scene (seeded random drop, or a test-case file); returns the objects in the workspace."""
        count = self.sim.reset_scene(num_objects, test_case or None, seed, restart_clock=self.restart_clock)
        self._latest = None
        return count

    def objects_left(self) -> int:
        return self.sim.objects_in_workspace()

    def observe(self) -> HeightmapData:
        """Render the camera now and project it (heightmap_node's job); cached until the next step."""
        if self._latest is None:
            from vpg_sim_bridge.camera import depth_to_millimetres
            color, depth = self.sim.render_camera()
            # The graph's camera publishes 16UC1 millimetres (as a RealSense does): quantise the same way.
            depth = depth_mm_to_m(depth_to_millimetres(depth))
            if self.config.depth_scale != 1.0:  # the calibrated correction heightmap_node applies
                depth = depth * np.float32(self.config.depth_scale)
            cam = self.config.camera
            color_hm, height_hm = compute_heightmap(color, depth, cam.intrinsics, cam.pose_matrix,
                                                    self.config.workspace, self.config.heightmap_resolution)
            self._latest = HeightmapData(color_hm, height_hm, self.config.heightmap_resolution,
                                         self.config.workspace, int(round(self.sim.sim_time_s * 1e9)))
        return self._latest

    def target_of(self, action: CellAction, height_m: np.ndarray) -> tuple[float, float, float]:
        """TCP (x, y) at the cell centre and the local top z (StepRunner.target_of without a pose)."""
        from vpg_executor import primitives
        res = self.config.heightmap_resolution
        x, y = self.config.workspace.pixel_to_xy(action.row, action.col, res)
        radius = max(0, int(round(self.executor.local_top_radius_m / res)))
        top = primitives.local_top(height_m, action.row, action.col, radius) + self.config.workspace.z_min
        return float(x), float(y), float(top)

    def step(self, action: CellAction) -> CellStep:
        """Run ``action`` on the arm, observe the scene after it and score it (executor rules)."""
        from vpg_executor import primitives, rewards
        from vpg_executor.motion import Arm

        before = self.observe()
        name = primitives.GRASP if action.primitive == GRASP else primitives.PUSH
        x, y, top = self.target_of(action, before.height)
        arm = Arm(self.backend, self.config, self.executor)
        try:
            if name == primitives.GRASP:
                outcome = primitives.grasp(arm, x, y, top, float(action.angle_rad), action.grasp_depth_m)
            else:
                outcome = primitives.push(arm, x, y, top, float(action.angle_rad))
        except _failures() as error:
            LOG.warning("%s at (%.3f, %.3f) failed: %s", name, x, y, error)
            self._recover(arm)
            self._latest = None
            after = self.observe()
            # As the executor's action result: a failed primitive reports no grasp and no change.
            return CellStep(False, f"{name} failed: {error}", False, False, 0.0, 0.0, self.objects_left(),
                            before, after, None)
        self._latest = None
        after = self.observe()
        transition = rewards.make_transition(
            name, action.row, action.col, action.rotation, action.angle_rad, outcome.grasp_success,
            outcome.gripper_width_m, before.height, after.height, before.stamp_ns * 1e-9, after.stamp_ns * 1e-9)
        return CellStep(True, f"{name} done", transition.grasp_success, transition.change_detected,
                        transition.reward, transition.gripper_width_m, self.objects_left(), before, after, transition)

    def _recover(self, arm) -> None:
        """After a failed motion: lift straight up if low, then home (StepRunner._recover)."""
        from vpg_executor.motion import Cancelled
        cfg = self.executor
        try:
            p = arm.tcp_position()
            safe_z = self.config.table_height + cfg.approach_height_m
            if p[2] < safe_z and self.config.workspace.contains_xy(p[0], p[1], cfg.workspace_margin_m):
                arm.move_line([p[0], p[1], safe_z], "recover_lift")
            arm.move_home()
        except (Cancelled, *_failures()) as error:
            LOG.error("could not bring the arm home after a failure (%s); teleporting it home", error)
            self.sim.set_joint_positions_now(self.executor.home)
