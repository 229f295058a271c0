"""Executor settings: joint limits, speeds, primitive geometry, gripper widths.

One dataclass, filled from the ``executor_node`` section (overlaid on the shared ``/**`` section)
of ``config/sim_cell.yaml`` or ``config/real_cell.yaml``; the node declares the same names as ROS
parameters with these defaults. The fields that are shared cell parameters (joints, home, the jaw
opening and grasp depth) default to the built-in sim cell (vpg_perception.cell_config.BUILTIN_SIM_CELL),
so there is one copy of them. Metres, radians, seconds.
"""
from __future__ import annotations

import dataclasses
import os
import pathlib
from typing import Any, Mapping

import numpy as np

from vpg_perception.cell_config import BUILTIN_SIM_CELL, read_node_parameters

from .gripper_interface import check_settings as check_gripper_settings


@dataclasses.dataclass(frozen=True)
class MotionLimits:
    """Per-joint limits used by the trajectory generator and the safety checks.

    position_rad: symmetric +- position limit per joint; velocity_rad_s, acceleration_rad_s2,
    jerk_rad_s3: per-joint maxima (already multiplied by the speed scaling where ``scaled`` says).
    """

    position_rad: tuple[float, ...]
    velocity_rad_s: tuple[float, ...]
    acceleration_rad_s2: tuple[float, ...]
    jerk_rad_s3: tuple[float, ...]

    def scaled(self, factor: float) -> "MotionLimits":
        """Velocity x factor, acceleration x factor^2, jerk x factor^3 (the same path, slowed)."""
        if not 0.0 < factor <= 1.0:
            raise ValueError(f"speed scaling must be in (0, 1], got {factor}")
        return MotionLimits(self.position_rad,
                            tuple(v * factor for v in self.velocity_rad_s),
                            tuple(a * factor ** 2 for a in self.acceleration_rad_s2),
                            tuple(j * factor ** 3 for j in self.jerk_rad_s3))


@dataclasses.dataclass(frozen=True)
class ExecutorConfig:
    """Everything the executor library needs besides the cell geometry (CellConfig)."""

    joint_names: tuple[str, ...] = tuple(BUILTIN_SIM_CELL["joint_names"])
    # +- rad per joint (UR5: +-2 pi; the elbow is kept to +-pi to avoid self-collision).
    joint_position_limits: tuple[float, ...] = tuple(BUILTIN_SIM_CELL["joint_position_limits"])
    # UR5 joint speed limit: 180 deg/s.
    joint_velocity_limit: float = BUILTIN_SIM_CELL["joint_velocity_limit"]
    # Conservative joint acceleration (the UR5 allows far more; slower is gentler on the objects).
    joint_acceleration_limit: float = 4.0
    joint_jerk_limit: float = 40.0
    # Fraction of the limits above that motions use (0, 1].
    speed_scaling: float = 1.0
    # Trajectory sampling rate (the UR controller's 125 Hz).
    sample_rate_hz: float = 125.0
    # Straight-line tool motions (grasp descent, push stroke): tool speed and acceleration caps.
    linear_speed_m_s: float = 0.2
    linear_acceleration_m_s2: float = 1.0
    home_joint_positions: tuple[float, ...] = tuple(BUILTIN_SIM_CELL["home_joint_positions"])
    # Commanded tool positions must lie within the workspace grown by this margin.
    workspace_margin_m: float = 0.02
    # ... and at most this high above the table (the heightmap's z range can be shallower).
    max_tcp_height_m: float = 0.4
    # Lowest TCP height above the table for any trajectory sample (except when descending on purpose).
    min_tcp_height_m: float = 0.005
    # IK solutions with the elbow or a wrist joint lower than this above the table are not used.
    min_link_height_m: float = 0.06
    # Height above the target at which approaches and lifts start / end.
    approach_height_m: float = 0.15
    # Grasp: descend this far below the local top, but never below table + grasp_min_height_m
    # (a shared cell parameter: policy_node's grasp check uses it too).
    grasp_depth_m: float = BUILTIN_SIM_CELL["grasp_depth_m"]
    grasp_min_height_m: float = 0.02
    # Push: TCP this far above the local top at the start pixel; stroke length.
    push_height_m: float = 0.01
    push_min_height_m: float = 0.01
    push_length_m: float = 0.1
    # Gripper opening, metres: fully open (a shared cell parameter, as grasp_depth_m), and widths
    # at or below which a grasp counts as empty.
    gripper_open_width_m: float = BUILTIN_SIM_CELL["gripper_open_width_m"]
    gripper_closed_width_m: float = 0.0
    grasp_success_min_width_m: float = 0.008
    # Execution watch: final joint error tolerance and extra time past the trajectory's end.
    goal_tolerance_rad: float = 0.02
    goal_time_tolerance_s: float = 2.0
    # FollowJointTrajectory only: the controller aborts a motion (PATH_TOLERANCE_VIOLATED, the arm
    # holds) once a joint is this far from where the trajectory says it should be. Half the UR
    # driver's own 0.2 rad: a blocked arm is stopped at about 5 cm of tool travel (0.1 rad at 0.5 m
    # reach) instead of 10, with room to spare for tracking lag (the sim's peaks at 0.01 rad in a
    # full-speed grasp; tests/executor/test_follow_joint_trajectory_graph.py checks it stays under half).
    path_tolerance_rad: float = 0.1
    gripper_timeout_s: float = 2.0
    # The gripper driver (gripper_interface.py; docs/real_cell.md "Gripper drivers"): finger_width_topic
    # (tonydle/OnRobot_ROS2_Driver, tonydle/UR_OnRobot_ROS2: a Float64MultiArray of the opening on
    # gripper_command_topic) or parallel_gripper_action (the official OnRobot driver:
    # control_msgs/ParallelGripperCommand on gripper_action). The opening is joint gripper_joint of
    # gripper_state_topic (metres) and nothing else; grip_detected_topic, where the driver has one
    # (onrobot_gripper_msgs/GripperState), is read too ("" = none).
    gripper_interface: str = "finger_width_topic"
    gripper_command_topic: str = "/onrobot/finger_width_controller/commands"
    gripper_state_topic: str = "/onrobot/joint_states"
    gripper_joint: str = "finger_width"
    gripper_action: str = "/gripper_controller/gripper_cmd"
    grip_detected_topic: str = ""
    # Contact guards on the flange wrench (/force_torque_sensor_broadcaster/wrench), newtons: a grasp
    # descent stops once the filtered |F| passes contact_force_limit_n (the fingers may touch nothing
    # before they close), a push once it passes push_force_limit_n (pushes touch on purpose; this
    # stops pressing into the table or a wedged pile); 0 turns a guard off. The filter is the mean of
    # force_filter_samples samples. Guarded descents run at guarded_speed_m_s from guard_start_m
    # above the local top, so that the arm brakes within a millimetre or two.
    contact_force_limit_n: float = 5.0
    push_force_limit_n: float = 60.0
    force_filter_samples: int = 3
    guarded_speed_m_s: float = 0.05
    guard_start_m: float = 0.01
    # A grasp descent stopped on contact closes only with the fingertips at least this far below the
    # local top (enough of the object between the pads to hold); higher, it lifts off as a failed grasp.
    min_hold_depth_m: float = 0.015
    # When a guard trips the arm is sent back to its last joint positions free of contact (a
    # millimetre or two up at guarded speed), reached this long after the trip: it stops pushing at
    # once instead of braking along its path into what it touched (a jerk-limited stop from guarded
    # speed took 130 ms, pressing a neighbour with 55-63 N meanwhile).
    contact_stop_s: float = 0.008
    # Refuse a guarded motion when no wrench has arrived (a real cell without force sensing would
    # otherwise descend blind).
    require_wrench: bool = True
    # Arm the UR driver's tool_contact_controller (/tool_contact_controller/detect_tool_contact) for
    # every grasp descent, so that the robot stops in the control cycle of a contact however late
    # this PC's guard reads the wrench; a descent is refused when it cannot be armed.
    tool_contact: bool = True
    # Move only while the UR driver reports the program running, robot mode RUNNING and safety
    # mode NORMAL; any stop latches "needs operator" until /vpg/rearm (robot_ready.py). Off only
    # for a driver without the io_and_status_controller.
    require_robot_ready: bool = True
    # Half size of the heightmap window (metres) whose maximum is the "local top" under the tool.
    local_top_radius_m: float = 0.01
    # The policy's rotations (policy_node's num_rotations, the same on every cell): a goal's
    # rotation_index must lie in 0..num_rotations-1 and its angle be rotation_index x 2 pi / this.
    num_rotations: int = 16

    @property
    def limits(self) -> MotionLimits:
        """Joint limits with the speed scaling applied."""
        raw = MotionLimits(tuple(self.joint_position_limits), (self.joint_velocity_limit,) * 6,
                           (self.joint_acceleration_limit,) * 6, (self.joint_jerk_limit,) * 6)
        return raw.scaled(self.speed_scaling)

    @property
    def home(self) -> np.ndarray:
        return np.asarray(self.home_joint_positions, dtype=float)

    @property
    def sample_period_s(self) -> float:
        return 1.0 / self.sample_rate_hz

    def validate(self) -> None:
        """Raise ValueError naming the first bad setting."""
        if len(self.joint_names) != 6 or len(self.joint_position_limits) != 6 or len(self.home_joint_positions) != 6:
            raise ValueError("joint_names, joint_position_limits and home_joint_positions need 6 entries each")
        for name in ("joint_velocity_limit", "joint_acceleration_limit", "joint_jerk_limit", "sample_rate_hz",
                     "linear_speed_m_s", "linear_acceleration_m_s2", "push_length_m", "gripper_open_width_m"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        for name in ("goal_tolerance_rad", "goal_time_tolerance_s", "path_tolerance_rad"):
            # 0 would hand the choice back to the controller (goal_time 0: wait for ever).
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("contact_force_limit_n", "push_force_limit_n", "guard_start_m", "min_hold_depth_m", "contact_stop_s"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.force_filter_samples < 1 or self.guarded_speed_m_s <= 0:
            raise ValueError(f"force_filter_samples must be >= 1 and guarded_speed_m_s > 0, got "
                             f"{self.force_filter_samples}, {self.guarded_speed_m_s}")
        check_gripper_settings(self.gripper_interface, self.gripper_command_topic, self.gripper_state_topic,
                               self.gripper_joint, self.gripper_action)
        if not 0.0 < self.speed_scaling <= 1.0:
            raise ValueError(f"speed_scaling must be in (0, 1], got {self.speed_scaling}")
        if self.num_rotations < 2 or self.num_rotations % 2:
            raise ValueError(f"num_rotations must be even and >= 2 (policy_node's), got {self.num_rotations}")
        outside = [i for i in range(6) if abs(self.home_joint_positions[i]) > self.joint_position_limits[i]]
        if outside:
            raise ValueError(f"home_joint_positions joints {outside} lie outside joint_position_limits")

    @classmethod
    def from_parameters(cls, params: Mapping[str, Any]) -> "ExecutorConfig":
        """From a flat parameter mapping; unknown keys are ignored, missing ones keep defaults."""
        values = {}
        for field in dataclasses.fields(cls):
            if field.name in params:
                default = field.default
                value = params[field.name]
                values[field.name] = tuple(value) if isinstance(default, tuple) else type(default)(value)
        config = cls(**values)
        config.validate()
        return config

    @classmethod
    def parameter_defaults(cls) -> dict[str, Any]:
        """Name -> default, for declaring the ROS parameters (tuples become lists)."""
        return {f.name: (list(f.default) if isinstance(f.default, tuple) else f.default)
                for f in dataclasses.fields(cls)}


def executor_parameters(config_dir: str | os.PathLike, cell_file: str = "sim_cell.yaml") -> dict[str, Any]:
    """The parameters executor_node sees in the graph (``--params-file`` the cell file), without ROS:
    the cell file's ``/**`` section overlaid with its ``executor_node`` section. ``cell_file``: a
    name in ``config_dir`` (or a path). ``ExecutorConfig.from_parameters`` and
    ``CellConfig.from_parameters`` both take the result."""
    return read_node_parameters(pathlib.Path(config_dir) / cell_file, "executor_node")
