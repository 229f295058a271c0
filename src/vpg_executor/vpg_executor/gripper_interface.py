"""The gripper driver's interface as settings, and the reading of its state, without ROS.

Two OnRobot driver families are in use (docs/real_cell.md, "Gripper drivers"):

- ``finger_width_topic``: tonydle/OnRobot_ROS2_Driver (namespace ``onrobot``) and the combined
  tonydle/UR_OnRobot_ROS2. A JointGroupPositionController takes the opening on
  ``<ns>/finger_width_controller/commands`` (std_msgs/Float64MultiArray, one value, metres) and the
  joint ``finger_width`` (metres) is in ``<ns>/joint_states`` (``/joint_states`` in the combined one).
- ``parallel_gripper_action``: the official OnRobot/onrobot-ros2 driver.
  ``/gripper_controller/gripper_cmd`` (control_msgs/action/ParallelGripperCommand, ``command.name``
  ``[grip_stroke]``, ``command.position`` the aperture in metres), the joint ``grip_stroke`` (metres)
  in ``/joint_states`` (SensorDataQoS, next to the mechanism joint ``finger_joint``, in radians on
  an RG), and ``grip_detected`` in onrobot_gripper_msgs/GripperState on
  ``/gripper_state_broadcaster/state`` (SensorDataQoS, keep last 1).

The width is only ever the configured joint's position: the joint state topic may be shared with
other joints (the UR driver's ``/joint_states``), and the first position of a message could be an
arm joint or an angle in radians.
"""
from __future__ import annotations

import collections
import dataclasses
import math
from typing import Sequence

FINGER_WIDTH_TOPIC = "finger_width_topic"
PARALLEL_GRIPPER_ACTION = "parallel_gripper_action"
GRIPPER_INTERFACES = (FINGER_WIDTH_TOPIC, PARALLEL_GRIPPER_ACTION)
# A state topic that keeps delivering messages without the configured joint, and none with it for
# this long (wall seconds), is misconfigured: the width counts as unknown and an error says so.
# Messages without the joint are normal on a shared topic (the UR driver's /joint_states between
# the OnRobot driver's), so one alone does not make the width unknown.
MISSING_JOINT_S = 1.0
# A width older than this (wall seconds) is unknown: the driver stopped publishing.
STALE_WIDTH_S = 2.0
# Settling of a topic command: at the target within this (m), or no more change than
# STALL_BAND_M over STALL_WINDOW_S once MIN_SETTLE_S have passed (gripper state stamps).
AT_TARGET_M = 1e-3
STALL_BAND_M = 5e-4
STALL_WINDOW_S = 0.15
MIN_SETTLE_S = 0.3
# rclpy's action status codes (action_msgs/GoalStatus).
STATUS_SUCCEEDED, STATUS_CANCELED, STATUS_ABORTED = 4, 5, 6


def joint_width(names: Sequence[str], positions: Sequence[float], joint: str) -> float | None:
    """The position of ``joint`` (the opening, m) in a JointState's names and positions; None when
    it is not there or not a finite number. Nothing else stands in for it."""
    names = list(names)
    if joint not in names:
        return None
    index = names.index(joint)
    if index >= len(positions):
        return None
    value = float(positions[index])
    return value if math.isfinite(value) else None


@dataclasses.dataclass
class WidthTracker:
    """The opening from the gripper state topic: the configured joint's position only.

    ``update`` takes every message (names, positions, header stamp s, wall time s) and returns an
    error to log (throttled by the caller) when the topic has delivered messages without the joint
    for ``MISSING_JOINT_S`` and none with it; ``width(now)`` is None while unknown."""

    joint: str
    topic: str
    _width: float | None = None
    _width_wall_s: float = -math.inf
    _missing_since_s: float | None = None
    _names_seen: tuple[str, ...] = ()
    # (header stamp s, width m) since the last ``clear_history``, for a command's settling.
    history: collections.deque = dataclasses.field(default_factory=lambda: collections.deque(maxlen=500))

    def update(self, names: Sequence[str], positions: Sequence[float], stamp_s: float, wall_s: float) -> str | None:
        width = joint_width(names, positions, self.joint)
        if width is not None:
            self._width, self._width_wall_s, self._missing_since_s = width, wall_s, None
            self.history.append((stamp_s, width))
            return None
        self._names_seen = tuple(names)
        if self._missing_since_s is None:
            self._missing_since_s = wall_s
        if wall_s - self._missing_since_s >= MISSING_JOINT_S and wall_s - self._width_wall_s >= MISSING_JOINT_S:
            self._width = None
            return self.missing_message()
        return None

    def missing_message(self) -> str:
        return (f"{self.topic}: no joint {self.joint!r} in its messages (they name {list(self._names_seen)}); the "
                f"finger width is unknown. Set gripper_joint to the driver's width joint (finger_width for the "
                f"tonydle drivers, grip_stroke for the official OnRobot driver) or gripper_state_topic to the topic "
                f"that carries it")

    def width(self, wall_s: float) -> float | None:
        if self._width is None or wall_s - self._width_wall_s > STALE_WIDTH_S:
            return None
        return self._width

    def unknown_reason(self, wall_s: float) -> str:
        """Why ``width`` is None, for an error the operator can act on."""
        if self._width is None and self._names_seen:
            return self.missing_message()
        if self._width is None:
            return f"no {self.topic} with joint {self.joint!r} received; is the gripper driver running?"
        return (f"the latest {self.topic} width ({self.joint}) is {wall_s - self._width_wall_s:.1f} s old; "
                "has the gripper driver stopped?")

    def clear_history(self) -> None:
        self.history.clear()


def settled_width(history: Sequence[tuple[float, float]], target_m: float, timeout_s: float) -> float | None:
    """The width a topic command ended at, or None while it still moves: at ``target_m``, stalled on
    an object (no change beyond STALL_BAND_M for STALL_WINDOW_S after MIN_SETTLE_S), or
    ``timeout_s`` of gripper state time since the first sample. ``history``: (stamp s, width m)."""
    if not history:
        return None
    first_stamp, latest_stamp, latest = history[0][0], history[-1][0], history[-1][1]
    if abs(latest - target_m) < AT_TARGET_M:
        return latest
    recent = [w for t, w in history if t >= latest_stamp - STALL_WINDOW_S]
    if latest_stamp - first_stamp >= MIN_SETTLE_S and max(recent) - min(recent) < STALL_BAND_M:
        return latest
    if latest_stamp - first_stamp >= timeout_s:
        return latest
    return None


def action_outcome(status: int, stalled: bool, names: Sequence[str], positions: Sequence[float],
                   joint: str) -> tuple[float | None, str | None]:
    """(width from the result or None, error or None) for a ParallelGripperCommand result.

    Succeeded is the end of a move (at the goal, or stalled on an object with allow_stalling, the
    official driver's setting); aborted with ``stalled`` is a stall with allow_stalling false: the
    fingers hold what they closed on, also an end. The result's state names no joint in
    ros2_controllers' parallel gripper controller (it fills position[0] of its one joint), so an
    unnamed one-position state is the commanded joint's; a named one must name ``joint``."""
    if status == STATUS_CANCELED:
        return None, "the gripper goal was cancelled by another client (or a newer goal preempted it)"
    if status != STATUS_SUCCEEDED and not (status == STATUS_ABORTED and stalled):
        return None, (f"the gripper driver aborted the command (status {status}): rejected force or aperture, invalid "
                      "feedback, or a fault; the driver's log and its state topic say which")
    if names:
        return joint_width(names, positions, joint), None
    if len(positions) == 1 and math.isfinite(float(positions[0])):
        return float(positions[0]), None
    return None, None


def check_settings(interface: str, command_topic: str, state_topic: str, joint: str, action: str) -> None:
    """Raise ValueError naming the first bad gripper setting."""
    if interface not in GRIPPER_INTERFACES:
        raise ValueError(f"gripper_interface must be one of {', '.join(GRIPPER_INTERFACES)}, got {interface!r}")
    if not joint:
        raise ValueError("gripper_joint must name the driver's width joint (finger_width or grip_stroke)")
    if not state_topic:
        raise ValueError("gripper_state_topic must name the topic with the width joint")
    if interface == FINGER_WIDTH_TOPIC and not command_topic:
        raise ValueError("gripper_interface finger_width_topic needs gripper_command_topic")
    if interface == PARALLEL_GRIPPER_ACTION and not action:
        raise ValueError("gripper_interface parallel_gripper_action needs gripper_action")
