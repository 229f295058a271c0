"""The OnRobot gripper driver stand-in's rules, without ROS (gripper_standin_ros wires them).

sim_node's ``gripper_interface`` parameter picks what the simulated RG2 offers:

- ``finger_width_topic`` (default): tonydle/OnRobot_ROS2_Driver in namespace ``onrobot``: the
  opening on ``/onrobot/finger_width_controller/commands`` (Float64MultiArray, one value, m) and
  joint ``finger_width`` (m) on ``/onrobot/joint_states``.
- ``parallel_gripper_action``: the official OnRobot/onrobot-ros2 driver: the action
  ``/gripper_controller/gripper_cmd`` (control_msgs/ParallelGripperCommand) with the rules of
  ros2_controllers' parallel gripper controller as the driver configures it (onrobot_gripper_controllers
  config/rg.yaml: goal_tolerance 0.001 m, allow_stalling true, stall_timeout 2 s; the stall speed is the sim's,
  see STALL_VELOCITY_M_S), joints ``grip_stroke`` (m) and ``finger_joint`` (rad) on ``/joint_states``
  (SensorDataQoS), and onrobot_gripper_msgs/GripperState (``grip_detected``) on
  ``/gripper_state_broadcaster/state`` (SensorDataQoS, keep last 1).
- ``both``: all of the above at once.
"""
from __future__ import annotations

import dataclasses
import math

FINGER_WIDTH_TOPIC = "finger_width_topic"
PARALLEL_GRIPPER_ACTION = "parallel_gripper_action"
BOTH = "both"
INTERFACES = (FINGER_WIDTH_TOPIC, PARALLEL_GRIPPER_ACTION, BOTH)

TOPIC_COMMANDS = "/onrobot/finger_width_controller/commands"
TOPIC_STATES = "/onrobot/joint_states"
TOPIC_JOINT = "finger_width"
ACTION_CONTROLLER_NODE = "gripper_controller"
ACTION_NAME = f"/{ACTION_CONTROLLER_NODE}/gripper_cmd"
ACTION_STATES = "/joint_states"
TASK_JOINT = "grip_stroke"
MECHANISM_JOINT = "finger_joint"
STATE_TOPIC = "/gripper_state_broadcaster/state"

# onrobot_gripper_controllers config/rg.yaml (the driver launch's gripper_stall_timeout_s: 2.0).
GOAL_TOLERANCE_M = 0.001
# rg.yaml's stall_velocity_threshold is 0.0001 m/s; the simulated fingers squeezing an object
# jitter above that and would never stall, so the stand-in counts them still below its grip flag's.
STALL_VELOCITY_M_S = 0.002
STALL_TIMEOUT_S = 2.0
ALLOW_STALLING = True
# A stand-in mechanism angle for finger_joint (rad): monotone in the opening, zero when closed;
# not the RG2's linkage, only a second joint with other units, as the real driver sends.
MECHANISM_RAD_PER_M = 10.0
# The device's grip flag: the fingers stand still more than this short of their target.
GRIP_SHORT_OF_TARGET_M = 0.002
GRIP_STILL_M_S = 0.002


def check_interface(value: str) -> str:
    if value not in INTERFACES:
        raise ValueError(f"gripper_interface must be one of {', '.join(INTERFACES)}, got {value!r}")
    return value


def serves_topic(interface: str) -> bool:
    return interface in (FINGER_WIDTH_TOPIC, BOTH)


def serves_action(interface: str) -> bool:
    return interface in (PARALLEL_GRIPPER_ACTION, BOTH)


def width_command(data) -> float:
    """The opening (m) of a finger_width_controller command; ValueError unless one finite value."""
    values = list(data)
    if len(values) != 1 or not math.isfinite(float(values[0])):
        raise ValueError(f"gripper command needs one value [width m], got {values}")
    return float(values[0])


def check_goal(names, positions) -> str | None:
    """Why the parallel gripper controller rejects a goal (it wants one position), or None."""
    if len(positions) != 1:
        return f"Received action goal with wrong number of position values, expects 1, got {len(positions)}"
    if not math.isfinite(float(positions[0])):
        return "goal position is not a finite number"
    return None


def mechanism_angle(width_m: float) -> float:
    return MECHANISM_RAD_PER_M * width_m


def grip_detected(width_m: float, target_m: float, speed_m_s: float) -> bool:
    """The device's grip flag: the fingers stopped on something before their target."""
    return abs(speed_m_s) < GRIP_STILL_M_S and abs(width_m - target_m) > GRIP_SHORT_OF_TARGET_M


@dataclasses.dataclass(frozen=True)
class GoalEnd:
    """A goal's end, as the controller's result says it: succeeded (else aborted), reached_goal,
    stalled, and the position it ended at (m)."""

    succeeded: bool
    reached_goal: bool
    stalled: bool
    position_m: float


class GoalMonitor:
    """ros2_controllers' GripperActionController.check_for_success for one goal: at the target
    within ``goal_tolerance_m`` succeeds; slower than ``stall_velocity_m_s`` for ``stall_timeout_s``
    (sim time) is a stall, a success with ``allow_stalling``, else an abort."""

    def __init__(self, target_m: float, start_s: float, goal_tolerance_m: float = GOAL_TOLERANCE_M,
                 stall_velocity_m_s: float = STALL_VELOCITY_M_S, stall_timeout_s: float = STALL_TIMEOUT_S,
                 allow_stalling: bool = ALLOW_STALLING):
        self.target_m = target_m
        self._tolerance, self._stall_velocity = goal_tolerance_m, stall_velocity_m_s
        self._stall_timeout, self._allow_stalling = stall_timeout_s, allow_stalling
        self._last_movement_s = start_s

    def update(self, time_s: float, position_m: float, velocity_m_s: float) -> GoalEnd | None:
        if abs(self.target_m - position_m) < self._tolerance:
            return GoalEnd(True, True, False, position_m)
        if abs(velocity_m_s) > self._stall_velocity:
            self._last_movement_s = time_s
        elif time_s - self._last_movement_s > self._stall_timeout:
            return GoalEnd(self._allow_stalling, False, True, position_m)
        return None
