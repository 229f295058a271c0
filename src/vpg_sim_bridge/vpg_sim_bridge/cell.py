"""SimCell: the headless PyBullet UR5 + RG2 + RealSense cell, driven in-process (no ROS here).

All poses are base_link (= PyBullet world: the robot base is at the origin), metres, radians,
quaternions (x, y, z, w). Time is simulated time in seconds, advanced only by ``step``.
"""
from __future__ import annotations

import dataclasses
import hashlib
import logging
import math
import os
import pathlib
import tempfile
from typing import Sequence

import numpy as np
import pybullet

from vpg_perception.calibration_target import CheckerboardTarget
from vpg_perception.cell_config import CellConfig, find_config_dir, read_node_parameters
from vpg_perception.ur_types import model_for_cell
from vpg_sim_bridge.bullet_connect import direct_client
from vpg_sim_bridge.camera import RenderSettings, matrix_to_quaternion
from vpg_sim_bridge.contacts import ContactSample, flange_wrench, robot_contacts
from vpg_sim_bridge.gripper import Gripper
from vpg_sim_bridge.objects import BlockAsset, load_block_asset
from vpg_sim_bridge.renderer import MirrorObject, MirrorRenderer, VisualSnapshot
from vpg_sim_bridge.robot_urdf import UR5_JOINT_NAMES, GripperGeometry, ur5_rg2_urdf
from vpg_sim_bridge.scenes import DEFAULT_MAX_OBJECTS, DropSettings, ScenePlan, plan_scene
from vpg_sim_bridge.test_cases import PlacedObject, load_frame_fit
from vpg_sim_bridge.trajectory_follower import (FollowedTrajectory, JointLimits, TrajectoryRejected,
                                                make_trajectory)

LOG = logging.getLogger(__name__)
__all__ = ["SimCell", "ObjectPose", "PhysicsSettings", "TrajectoryRejected", "joint_limits_from_config"]


@dataclasses.dataclass(frozen=True)
class ObjectPose:
    """Ground truth of one object: pose in base_link (metres, quaternion xyzw), colour RGB 0..1."""

    name: str
    mesh: str
    color_rgb: tuple[float, float, float]
    position: np.ndarray
    quaternion_xyzw: np.ndarray
    in_workspace: bool


@dataclasses.dataclass(frozen=True)
class PhysicsSettings:
    """Solver and contact settings chosen so grasps hold and stacks settle (see the tests)."""

    solver_iterations: int = 50
    # While a scene drops and settles nothing is grasped: fewer iterations make resets fast.
    scene_solver_iterations: int = 20
    object_friction: float = 1.0
    table_friction: float = 0.5
    # Pad-on-block friction (Bullet multiplies it by object_friction). Below 1 on purpose: metal or
    # hard-rubber fingertips on wood or plastic blocks reach about 0.5-0.9, and a pinch whose pads
    # press two faces at 45 degrees (across a corner of a block in a pack) holds only with
    # friction of at least tan 45 = 1. At 1.5 such wedge pinches held, and packs never needed a push
    # (docs/packed_scenes.md).
    pad_friction: float = 0.8
    # Without rolling resistance cylinders and half-cylinders rock and roll for seconds.
    rolling_friction: float = 0.002
    joint_position_gain: float = 0.3
    joint_velocity_gain: float = 1.0
    joint_efforts_nm: tuple[float, ...] = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)


@dataclasses.dataclass
class _Object:
    body: int
    placed: PlacedObject


def joint_limits_from_config(params: dict) -> JointLimits:
    """Joint names, position and velocity limits from the shared ``/**`` parameters."""
    names = tuple(params.get("joint_names", UR5_JOINT_NAMES))
    limits = tuple(float(v) for v in params.get("joint_position_limits", [2 * math.pi] * 2 + [math.pi] + [2 * math.pi] * 3))
    return JointLimits(names, limits, float(params.get("joint_velocity_limit", math.pi)))


class SimCell:
    """PyBullet cell in DIRECT mode: UR5 with RG2-like gripper, table, VPG blocks, RealSense."""

    def __init__(self, config: CellConfig, time_step_s: float = 1.0 / 240.0,
                 physics: PhysicsSettings = PhysicsSettings(), drop: DropSettings = DropSettings(),
                 render: RenderSettings = RenderSettings(), shared_params: dict | None = None,
                 calibration_target: CheckerboardTarget | None = None,
                 true_camera_pose: Sequence[float] | None = None, max_objects: int = DEFAULT_MAX_OBJECTS):
        """``calibration_target``: draw that checkerboard on the tool (for ``vpg calibrate``; off in
        normal scenes). ``true_camera_pose`` (x y z qx qy qz qw in base_link): where the simulated
        camera really is, when that differs from ``config``'s (calibrated) camera_pose; None = the same.
        ``max_objects``: the most objects ``reset_scene`` takes (a random drop, or a test case's lines)."""
        self.config = config
        self.calibration_target = calibration_target
        self.camera = config.camera
        if true_camera_pose is not None and len(true_camera_pose) > 0:
            if len(true_camera_pose) != 7:
                raise ValueError(f"true_camera_pose needs 7 numbers (x y z qx qy qz qw), got {len(true_camera_pose)}")
            self.camera = dataclasses.replace(config.camera, pose_xyz_quat=tuple(float(v) for v in true_camera_pose))
        self.time_step_s = float(time_step_s)
        self.physics = physics
        self.drop = drop
        self.render_settings = render
        self.max_objects = int(max_objects)
        if self.max_objects < 1:
            raise ValueError(f"max_objects must be >= 1, got {max_objects}")
        self._frame_fit: dict[str, np.ndarray] | None = None
        if shared_params is None:
            shared_params = read_node_parameters(config.source) if config.source else {}
        self.limits = joint_limits_from_config(shared_params)
        self.home_positions = np.asarray(shared_params.get(
            "home_joint_positions", [1.5708, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]), dtype=np.float64)
        self._gripper_geometry = GripperGeometry()
        # The arm the cell config names (ur_type, ur_calibration_file): the executor plans for the same one.
        self.robot_model = model_for_cell(config)
        self._urdf_path = self._write_urdf()
        self._assets: dict[str, BlockAsset] = {}
        self._p = direct_client()
        self._renderer: MirrorRenderer | None = None
        self._generation = 0
        self._objects: list[_Object] = []
        self._trajectory: FollowedTrajectory | None = None
        # Trajectory time in steps of time_step_s: each step adds trajectory_time_scale, as the UR's
        # scaled_joint_trajectory_controller advances by period x speed scaling (sim_node sets it).
        self._trajectory_steps = 0.0
        self.trajectory_time_scale = 1.0
        # hold_position() pins the arm where it is until trajectory time moves again.
        self._holding = False
        self._steps = 0
        self._build_world()

    # --- world -------------------------------------------------------------------------------
    def _write_urdf(self) -> pathlib.Path:
        text = ur5_rg2_urdf(self.config.tool_length, self.limits.position_rad, self.limits.velocity_rad_s,
                            gripper=self._gripper_geometry, calibration_target=self.calibration_target,
                            model=self.robot_model)
        folder = pathlib.Path(tempfile.gettempdir()) / f"vpg_sim_bridge_{os.getuid()}"
        folder.mkdir(exist_ok=True)
        path = folder / f"{self.robot_model.name}_rg2_{hashlib.sha1(text.encode()).hexdigest()[:12]}.urdf"
        if not path.is_file():
            tmp = path.with_suffix(f".tmp{os.getpid()}")
            tmp.write_text(text)
            os.replace(tmp, path)
        return path

    def _build_world(self) -> None:
        p = self._p
        p.resetSimulation()
        p.setGravity(0, 0, -9.81)
        p.setTimeStep(self.time_step_s)
        p.setPhysicsEngineParameter(numSolverIterations=self.physics.solver_iterations, deterministicOverlappingPairs=1)
        self._shapes: dict[str, tuple[int, int]] = {}
        ws, top = self.config.workspace, self.config.table_height
        # Table: covers the workspace with a margin, top at table_height; a floor 0.3 m below catches
        # what falls off (the bin under drop_position is that floor: out of the workspace, out of view).
        half = [(ws.x_max - ws.x_min) / 2 + 0.2, (ws.y_max - ws.y_min) / 2 + 0.08, 0.05]
        centre = [(ws.x_max + ws.x_min) / 2, (ws.y_max + ws.y_min) / 2, top - 0.05]
        self._table_half, self._table_centre = tuple(half), tuple(centre)
        self._table = p.createMultiBody(0, p.createCollisionShape(p.GEOM_BOX, halfExtents=half),
                                        p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=[0.55, 0.55, 0.55, 1]),
                                        basePosition=centre)
        p.changeDynamics(self._table, -1, lateralFriction=self.physics.table_friction)
        floor_half = [2.0, 2.0, 0.05]
        # No visual shape: the camera never sees past the table, and a full-screen box costs render time.
        self._floor = p.createMultiBody(0, p.createCollisionShape(p.GEOM_BOX, halfExtents=floor_half), -1,
                                        basePosition=[0, 0, top - 0.35])
        self._robot = p.loadURDF(str(self._urdf_path), [0, 0, 0], [0, 0, 0, 1], useFixedBase=True,
                                 flags=p.URDF_USE_INERTIA_FROM_FILE)
        joints = {p.getJointInfo(self._robot, j)[1].decode(): j for j in range(p.getNumJoints(self._robot))}
        links = {p.getJointInfo(self._robot, j)[12].decode(): j for j in range(p.getNumJoints(self._robot))}
        missing = [n for n in self.limits.names if n not in joints]
        if missing:
            raise ValueError(f"joint_names {missing} are not UR arm joints ({list(UR5_JOINT_NAMES)}); fix the cell config")
        self._arm_joints = [joints[n] for n in self.limits.names]
        self._link_names = {-1: "base_link", **{index: name for name, index in links.items()}}
        self._tcp_link = links["tcp"]
        self._tool0_link = links["tool0"]
        for j in range(-1, p.getNumJoints(self._robot)):
            p.changeDynamics(self._robot, j, linearDamping=0.0, angularDamping=0.0)
        self.gripper = Gripper(p, self._robot, joints["finger_left_joint"], joints["finger_right_joint"],
                               self._gripper_geometry, self.physics.pad_friction)
        self._objects = []
        self._trajectory = None
        self._generation += 1
        self.set_joint_positions_now(self.home_positions)

    def _asset(self, mesh: str) -> BlockAsset:
        if mesh not in self._assets:
            self._assets[mesh] = load_block_asset(mesh)
        return self._assets[mesh]

    def _collision_shape(self, asset: BlockAsset) -> int:
        """Primitive shapes where the block is one (much cheaper contacts than a 100-vertex hull)."""
        p = self._p
        half = (asset.triangles.extents_m / 2).tolist()
        if asset.primitive == "box":
            return p.createCollisionShape(p.GEOM_BOX, halfExtents=half)
        if asset.primitive == "cylinder":
            return p.createCollisionShape(p.GEOM_CYLINDER, radius=half[0], height=2 * half[2])
        return p.createCollisionShape(p.GEOM_MESH, fileName=str(asset.collision_path))

    def _add_object(self, placed: PlacedObject) -> int:
        p = self._p
        asset = self._asset(placed.mesh)
        if placed.mesh not in self._shapes:
            collision = self._collision_shape(asset)
            visual = p.createVisualShape(p.GEOM_MESH, fileName=str(asset.visual_path))
            self._shapes[placed.mesh] = (collision, visual)
        collision, visual = self._shapes[placed.mesh]
        body = p.createMultiBody(asset.mass_kg, collision, visual, basePosition=list(placed.position),
                                 baseOrientation=matrix_to_quaternion(placed.rotation))
        p.changeVisualShape(body, -1, rgbaColor=[*placed.color_rgb, 1.0])
        # Resting blocks may sleep (skipped by the solver until something touches them): a settled
        # pile then costs almost nothing per step.
        p.changeDynamics(body, -1, lateralFriction=self.physics.object_friction, spinningFriction=self.physics.rolling_friction,
                         rollingFriction=self.physics.rolling_friction, restitution=0.0,
                         activationState=p.ACTIVATION_STATE_ENABLE_SLEEPING)
        self._objects.append(_Object(body, placed))
        return body

    # --- scenes ------------------------------------------------------------------------------
    def reset_scene(self, num_objects: int = 10, test_case: str | None = None, seed: int = 0,
                    restart_clock: bool = False) -> int:
        """Rebuild the cell with a random drop of ``num_objects`` (seeded) or a test-case file (as
        written for seed 0; for another seed moved rigidly by a few millimetres and degrees, see
        ``test_cases.shifted_arrangement``, so repeated test runs differ).

        The request is checked first (``plan_scene``: any test-case file, no roots); on a ValueError
        or OSError the current scene is left as it was. Then ``build_scene``: the robot goes to its
        home pose with the gripper open; returns the objects in the workspace.
        ``restart_clock``: simulated time starts again at 0, so what follows is exactly what a fresh
        cell would do with this seed (float times late in a long run round differently, and contacts
        amplify that); not for sim_node, whose /clock must never go back.
        """
        return self.build_scene(self.plan_scene(num_objects, test_case, seed), restart_clock)

    def plan_scene(self, num_objects: int = 10, test_case: str | None = None, seed: int = 0,
                   roots: Sequence[str | pathlib.Path] | None = None) -> ScenePlan:
        """``scenes.plan_scene`` for this cell's workspace, drop settings and ``max_objects``; pure
        (no PyBullet call), so another thread may run it while this one steps."""
        if test_case and self._frame_fit is None:
            self._frame_fit = load_frame_fit()
        return plan_scene(self.config.workspace, num_objects, test_case, seed, self.drop, self.max_objects,
                          roots, self._frame_fit)

    def build_scene(self, plan: ScenePlan, restart_clock: bool = False) -> int:
        """Replace the scene with a checked ``plan`` (see ``reset_scene``); objects in the workspace."""
        if restart_clock:
            self._steps = 0
        # Block assets first: a mesh file that cannot be read fails here, while the old scene stands.
        for mesh in sorted({obj.mesh for obj in plan.objects}):
            self._asset(mesh)
        self._build_world()
        if plan.dropped:
            self._p.setPhysicsEngineParameter(numSolverIterations=self.physics.scene_solver_iterations)
            self._drop_objects(plan.objects)
            self._p.setPhysicsEngineParameter(numSolverIterations=self.physics.solver_iterations)
        else:
            for obj in plan.objects:
                self._add_object(obj)
            self._settle(max_s=1.0)
        count = self.objects_in_workspace()
        LOG.info("scene reset (%s): %d objects in the workspace", plan.description, count)
        return count

    def _drop_objects(self, placed: Sequence[PlacedObject]) -> None:
        interval = max(1, int(round(self.drop.interval_s / self.time_step_s)))
        for obj in placed:
            body = self._add_object(obj)
            self._lift_clear(body)
            self.step(interval)
        self._settle(self.drop.max_settle_s)

    def _lift_clear(self, body: int) -> None:
        """Raise a just-spawned body above any object its bounding box overlaps (no spawn inside)."""
        p = self._p
        others = {o.body for o in self._objects if o.body != body}
        for _ in range(10):
            lo, hi = p.getAABB(body)
            hits = {b for b, _ in (p.getOverlappingObjects(lo, hi) or []) if b in others}
            if not hits:
                return
            top = max(p.getAABB(b)[1][2] for b in hits)
            position, orientation = p.getBasePositionAndOrientation(body)
            p.resetBasePositionAndOrientation(body, [position[0], position[1], position[2] + top - lo[2] + 0.005],
                                              orientation)

    def _settle(self, max_s: float) -> None:
        """Step until every object is still (or ``max_s`` of simulated time has passed)."""
        check_every = max(1, int(round(0.05 / self.time_step_s)))
        for _ in range(int(math.ceil(max_s / (check_every * self.time_step_s)))):
            self.step(check_every)
            if all(self._is_still(o.body) for o in self._objects):
                return
        LOG.info("objects still moving after %.1f s of settling", max_s)

    def _is_still(self, body: int) -> bool:
        linear, angular = self._p.getBaseVelocity(body)
        return (np.linalg.norm(linear) < self.drop.still_speed_m_s
                and np.linalg.norm(angular) < self.drop.still_angular_rad_s)

    # --- time --------------------------------------------------------------------------------
    @property
    def sim_time_s(self) -> float:
        return self._steps * self.time_step_s

    def step(self, n: int = 1) -> None:
        """Advance physics ``n`` steps of ``time_step_s``, driving an active trajectory."""
        for _ in range(int(n)):
            scale = self.trajectory_time_scale
            if self._trajectory is not None and not (self._holding and scale <= 0):
                self._holding = False
                ahead = self._trajectory_steps + scale
                q, qd = self._trajectory.sample(ahead * self.time_step_s)
                self._command_arm(q, qd * scale)
                if self._trajectory_steps * self.time_step_s >= self._trajectory.duration_s:
                    self._trajectory = None
                self._trajectory_steps = ahead
            self._p.stepSimulation()
            self._steps += 1

    # --- arm ---------------------------------------------------------------------------------
    def _command_arm(self, q: np.ndarray, qd: np.ndarray) -> None:
        # One call per joint: only setJointMotorControl2 takes maxVelocity, which holds the UR speed
        # limit (180 deg/s) however far a target jumps.
        limit = self.limits.velocity_rad_s
        set_motor, mode = self._p.setJointMotorControl2, self._p.POSITION_CONTROL
        kp, kd = self.physics.joint_position_gain, self.physics.joint_velocity_gain
        velocities = np.clip(qd, -limit, limit).tolist()
        for joint, target, velocity, effort in zip(self._arm_joints, q.tolist(), velocities, self.physics.joint_efforts_nm):
            set_motor(self._robot, joint, mode, targetPosition=target, targetVelocity=velocity, force=effort,
                      positionGain=kp, velocityGain=kd, maxVelocity=limit)

    def joint_positions(self) -> np.ndarray:
        """Arm joint positions (6,), rad, in the config's joint order."""
        return np.array([s[0] for s in self._p.getJointStates(self._robot, self._arm_joints)])

    def joint_velocities(self) -> np.ndarray:
        """Arm joint velocities (6,), rad/s."""
        return np.array([s[1] for s in self._p.getJointStates(self._robot, self._arm_joints)])

    def set_joint_positions_now(self, q: Sequence[float]) -> None:
        """Teleport the arm to ``q`` (rad) at rest and hold it there; cancels a running trajectory."""
        q = np.asarray(q, dtype=np.float64).reshape(-1)
        if q.shape != (len(self._arm_joints),):
            raise ValueError(f"need {len(self._arm_joints)} joint positions, got {q.shape}")
        for joint, value in zip(self._arm_joints, q):
            self._p.resetJointState(self._robot, joint, float(value), 0.0)
        self._trajectory = None
        self._command_arm(q, np.zeros_like(q))

    def start_trajectory(self, times_s: Sequence[float], positions: np.ndarray,
                         velocities: np.ndarray | None = None) -> None:
        """Follow ``positions`` (N x 6 rad) reached at ``times_s`` (N,) after now; ``step`` drives it.

        Raises TrajectoryRejected (nothing moves) on bad shapes, times or points past the limits.
        """
        self._trajectory = make_trajectory(self.joint_positions(), times_s, positions, self.limits, velocities)
        self._trajectory_steps = 0.0
        self._holding = False

    def stop_trajectory(self) -> None:
        """Drop the running trajectory and hold the arm where it is (a deactivated controller)."""
        self._trajectory = None
        self.hold_position()

    def hold_position(self) -> None:
        """Hold the arm where it is now; a running trajectory stays, paused, until trajectory time
        moves again (trajectory_time_scale > 0), then goes on from where it stopped."""
        self._holding = True
        self._command_arm(self.joint_positions(), np.zeros(len(self._arm_joints)))

    @property
    def trajectory_active(self) -> bool:
        return self._trajectory is not None

    def follow_trajectory(self, times_s: Sequence[float], positions: np.ndarray, settle_s: float = 0.2) -> None:
        """Start a trajectory, step until it ends, then ``settle_s`` more seconds holding its end."""
        self.start_trajectory(times_s, positions)
        while self.trajectory_active:
            self.step()
        self.step(int(round(settle_s / self.time_step_s)))

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Fingertip centre in base_link: position (3,) m, quaternion xyzw (4,) (tool0's orientation)."""
        state = self._p.getLinkState(self._robot, self._tcp_link, computeForwardKinematics=True)
        return np.array(state[4]), np.array(state[5])

    def tool0_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """tool0 (DH frame 6) in base_link: position (3,) m, quaternion xyzw (4,)."""
        state = self._p.getLinkState(self._robot, self._tool0_link, computeForwardKinematics=True)
        return np.array(state[4]), np.array(state[5])

    # --- gripper -----------------------------------------------------------------------------
    def command_gripper(self, width_m: float) -> None:
        """Open or close the jaws to ``width_m`` (0..0.110 m); ``step`` moves them."""
        self.gripper.command(width_m)

    def gripper_width(self) -> float:
        """Opening between the pads, metres."""
        return self.gripper.width_m()

    def wait_gripper(self, timeout_s: float = 1.5) -> float:
        """Step until the jaws reach the target or stall on an object (or ``timeout_s`` sim s); width m."""
        still_steps, needed = 0, max(1, int(round(0.05 / self.time_step_s)))
        for _ in range(int(round(timeout_s / self.time_step_s))):
            self.step()
            if abs(self.gripper.speed_m_s()) < 2e-3:
                still_steps += 1
                if still_steps >= needed:
                    break
            else:
                still_steps = 0
        return self.gripper_width()

    # --- sensing -----------------------------------------------------------------------------
    def wrench(self) -> np.ndarray:
        """(fx, fy, fz, tx, ty, tz), N and N m: what touches the robot, at the flange in tool0
        axes (vpg_sim_bridge.contacts.flange_wrench), from the last physics step."""
        return flange_wrench(self._p, self._robot, self._tool0_link)

    def contacts(self) -> list[ContactSample]:
        """Ground truth: every robot link touching an object (by name), the table or the floor."""
        names = {o.body: o.placed.name for o in self._objects}
        names[self._table], names[self._floor] = "table", "floor"
        return robot_contacts(self._p, self._robot, self._link_names, names)

    def visual_snapshot(self) -> VisualSnapshot:
        """What the camera would see now (cheap: poses only); render it with ``self.renderer``."""
        p = self._p
        joints = np.array([s[0] for s in p.getJointStates(self._robot, range(p.getNumJoints(self._robot)))])
        poses = np.array([[*pos, *orn] for pos, orn in (p.getBasePositionAndOrientation(o.body) for o in self._objects)])
        return VisualSnapshot(
            scene_id=(self._generation, len(self._objects)), urdf_path=str(self._urdf_path),
            table_half_extents=self._table_half, table_centre=self._table_centre,
            objects=tuple(MirrorObject(str(self._asset(o.placed.mesh).visual_path), o.placed.color_rgb)
                          for o in self._objects),
            robot_joint_positions=joints, object_poses=poses.reshape(-1, 7))

    @property
    def renderer(self) -> MirrorRenderer:
        """The camera's visual-only world (created on first use), seen from ``self.camera`` (the true pose)."""
        if self._renderer is None:
            self._renderer = MirrorRenderer(self.camera, self.render_settings)
        return self._renderer

    def render_camera(self) -> tuple[np.ndarray, np.ndarray]:
        """Colour (480, 640, 3) uint8 RGB and metric z depth (480, 640) float32 m (0 = no return).

        Renders the current state (see MirrorRenderer: an unchanged scene reuses the last frame).
        """
        return self.renderer.render(self.visual_snapshot())

    def _in_workspace(self, position) -> bool:
        ws = self.config.workspace
        return ws.contains_xy(position[0], position[1]) and ws.z_min - 0.02 <= position[2] <= ws.z_max

    def object_states(self) -> list[ObjectPose]:
        """Ground-truth poses of every object (for evaluation and tests, never a policy input)."""
        states = []
        for obj in self._objects:
            position, quaternion = self._p.getBasePositionAndOrientation(obj.body)
            states.append(ObjectPose(obj.placed.name, obj.placed.mesh, obj.placed.color_rgb, np.array(position),
                                     np.array(quaternion), self._in_workspace(position)))
        return states

    def objects_in_workspace(self) -> int:
        return sum(1 for s in self.object_states() if s.in_workspace)

    # --- for tests and tools ------------------------------------------------------------------
    @property
    def bullet(self):
        """The PyBullet client (tests inspect contacts through it)."""
        return self._p

    @property
    def robot_body(self) -> int:
        return self._robot

    @property
    def table_body(self) -> int:
        return self._table

    def object_bodies(self) -> dict[str, int]:
        return {o.placed.name: o.body for o in self._objects}

    def object_asset(self, mesh: str) -> BlockAsset:
        return self._asset(mesh)

    def close(self) -> None:
        """Disconnect the physics and camera clients."""
        if self._renderer is not None:
            self._renderer.close()
        try:
            self._p.disconnect()
        except pybullet.error:
            pass


def default_cell(**kwargs) -> SimCell:
    """A cell on ``config/sim_cell.yaml`` (tests, tools)."""
    from vpg_perception.cell_config import load_cell_config

    return SimCell(load_cell_config(find_config_dir() / "sim_cell.yaml"), **kwargs)
