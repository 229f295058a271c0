"""FollowJointTrajectory as ros2_controllers' joint_trajectory_controller (jazzy) and the UR
driver's scaled_joint_trajectory_controller judge it, without ROS: goal validation, tolerance
resolution and the per-cycle path / goal checks with their error codes and error strings.

Facts (docs/ur_driver_standin.md gives the sources):
- A goal is rejected (no result, no error code) while the controller is inactive or when
  ``validate_trajectory_msg`` fails; ``Rejection.code`` here only classifies the reason for the log.
- Tolerances in a goal: > 0 replaces the default, -1 erases it (0 = unchecked), 0 keeps the
  default, any other negative value or an unknown joint makes the whole goal use the defaults.
- Every cycle before the last point the position error (desired - actual) must stay within the
  path tolerance, else PATH_TOLERANCE_VIOLATED and the arm holds. Past the last point the goal
  succeeds once within the goal tolerance; with a goal_time tolerance > 0 it aborts with
  GOAL_TOLERANCE_VIOLATED when that has not happened this long (trajectory time, which the scaled
  controller advances by the speed scaling) after the end; 0 waits for ever.
- With the UR's position command interface the controller computes only position errors, so
  velocity and acceleration tolerances are resolved but never trip.
- A new goal preempts the running one (aborted, INVALID_GOAL); deactivation aborts the running one
  (INVALID_GOAL); a cancel ends it cancelled, with an empty result, and the arm holds.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from vpg_sim_bridge.trajectory_follower import FollowedTrajectory

# control_msgs/action/FollowJointTrajectory Result codes (tests check them against control_msgs).
SUCCESSFUL = 0
INVALID_GOAL = -1
INVALID_JOINTS = -2
OLD_HEADER_TIMESTAMP = -3
PATH_TOLERANCE_VIOLATED = -4
GOAL_TOLERANCE_VIOLATED = -5

# The controller's result strings (joint_trajectory_controller.cpp, jazzy).
SUCCESS_STRING = "Goal successfully reached!"
PATH_VIOLATION_STRING = "Aborted due to path tolerance violation"
PREEMPTED_STRING = "Current goal preempted by new incoming action."
DEACTIVATED_STRING = "Current goal cancelled during deactivate transition."

# The UR driver's scaled_joint_trajectory_controller constraints (ur_robot_driver/config/
# ur_controllers.yaml, jazzy): trajectory 0.2 and goal 0.1 rad per joint,
# stopped_velocity_tolerance 0.2 rad/s, goal_time 0 (wait for ever).
UR_PATH_TOLERANCE_RAD = 0.2
UR_GOAL_TOLERANCE_RAD = 0.1
UR_STOPPED_VELOCITY_TOLERANCE = 0.2
UR_GOAL_TIME_S = 0.0
# JointTolerance's "erase" value and the controller's comparison (float epsilon).
ERASE = -1.0
_FLOAT_EPS = float(np.finfo(np.float32).eps)


@dataclasses.dataclass(frozen=True)
class StateTolerance:
    """Per joint; 0 = not checked."""

    position: float = 0.0
    velocity: float = 0.0
    acceleration: float = 0.0


@dataclasses.dataclass(frozen=True)
class SegmentTolerances:
    """Path (while moving) and goal (past the end) tolerances per controller joint, and goal_time."""

    path: tuple[StateTolerance, ...]
    goal: tuple[StateTolerance, ...]
    goal_time_s: float = 0.0


def ur_default_tolerances(joint_count: int = 6) -> SegmentTolerances:
    return SegmentTolerances(
        path=(StateTolerance(position=UR_PATH_TOLERANCE_RAD),) * joint_count,
        goal=(StateTolerance(position=UR_GOAL_TOLERANCE_RAD, velocity=UR_STOPPED_VELOCITY_TOLERANCE),) * joint_count,
        goal_time_s=UR_GOAL_TIME_S)


@dataclasses.dataclass(frozen=True)
class JointToleranceRequest:
    """One control_msgs/JointTolerance of a goal."""

    name: str
    position: float = 0.0
    velocity: float = 0.0
    acceleration: float = 0.0


def resolve_tolerance(default: float, requested: float) -> float:
    """The controller's ``resolve_tolerance_source``; ValueError for an illegal negative value."""
    if requested > 0.0:
        return float(requested)
    if abs(requested - ERASE) < _FLOAT_EPS:
        return 0.0
    if requested < 0.0:
        raise ValueError("Illegal tolerance value.")
    return float(default)


def goal_tolerances(defaults: SegmentTolerances, joints: Sequence[str], path: Sequence[JointToleranceRequest],
                    goal: Sequence[JointToleranceRequest], goal_time_s: float) -> tuple[SegmentTolerances, str | None]:
    """The tolerances a goal runs with, and the controller's error message when it fell back to
    ``defaults`` (a bad value or an unknown joint: the whole goal then uses the defaults)."""
    try:
        resolved_time = resolve_tolerance(defaults.goal_time_s, goal_time_s)
    except ValueError:
        return defaults, f"Specified illegal goal_time_tolerance: {goal_time_s:f}. Using default tolerances"
    tables = {"path_tolerance": list(defaults.path), "goal_tolerance": list(defaults.goal)}
    for field, requests in (("path_tolerance", path), ("goal_tolerance", goal)):
        table = tables[field]
        for request in requests:
            if request.name not in joints:
                return defaults, (f"joint '{request.name}' specified in goal.{field} does not exist. "
                                  "Using default tolerances.")
            i = list(joints).index(request.name)
            base, values = table[i], {}
            for component in ("position", "velocity", "acceleration"):
                try:
                    values[component] = resolve_tolerance(getattr(base, component), getattr(request, component))
                except ValueError:
                    return defaults, (f"joint '{request.name}' specified in goal.{field} has a invalid {component} "
                                      "tolerance. Using default tolerances.")
            table[i] = StateTolerance(**values)
    return SegmentTolerances(tuple(tables["path_tolerance"]), tuple(tables["goal_tolerance"]), resolved_time), None


@dataclasses.dataclass(frozen=True)
class TrajectoryPoint:
    time_from_start_s: float
    positions: tuple[float, ...]
    velocities: tuple[float, ...] = ()
    accelerations: tuple[float, ...] = ()
    effort: tuple[float, ...] = ()


@dataclasses.dataclass(frozen=True)
class Rejection:
    """Why a goal was rejected: the error code that names the reason, and the controller's log line."""

    code: int
    reason: str


def check_goal(joint_names: Sequence[str], stamp_s: float, points: Sequence[TrajectoryPoint],
               controller_joints: Sequence[str], now_s: float) -> Rejection | None:
    """The controller's ``validate_trajectory_msg`` with the UR driver's settings
    (allow_partial_joints_goal false, allow_nonzero_velocity_at_trajectory_end false, no
    integration, position command interface); None when the goal is acceptable."""
    names = list(joint_names)
    if len(names) != len(controller_joints):
        return Rejection(INVALID_JOINTS, "Joints on incoming trajectory don't match the controller joints.")
    if not names:
        return Rejection(INVALID_JOINTS, "Empty joint names on incoming trajectory.")
    if not points:
        return Rejection(INVALID_GOAL, "Empty trajectory received.")
    for name in names:
        if name not in controller_joints:
            return Rejection(INVALID_JOINTS, f"Incoming joint {name} doesn't match the controller's joints.")
    for name, velocity in zip(names, points[-1].velocities):
        if abs(velocity) > _FLOAT_EPS:
            return Rejection(INVALID_GOAL, f"Velocity of last trajectory point of joint {name} is not zero: "
                                           f"{velocity:.15f}")
    if stamp_s != 0.0 and stamp_s + points[-1].time_from_start_s < now_s:
        return Rejection(OLD_HEADER_TIMESTAMP, f"Received trajectory with non-zero start time ({stamp_s:f}) that "
                                               f"ends in the past ({stamp_s + points[-1].time_from_start_s:f})")
    previous = 0.0
    for i, point in enumerate(points):
        if i > 0 and point.time_from_start_s <= previous:
            return Rejection(INVALID_GOAL, f"Time between points {i - 1} and {i} is not strictly increasing, it is "
                                           f"{previous:f} and {point.time_from_start_s:f} respectively")
        previous = point.time_from_start_s
        for field, values, may_be_empty in (("positions", point.positions, False),
                                            ("velocities", point.velocities, True),
                                            ("accelerations", point.accelerations, True)):
            if (values or not may_be_empty) and len(values) != len(names):
                return Rejection(INVALID_GOAL, f"Mismatch between joint_names size ({len(names)}) and {field} "
                                               f"({len(values)}) at point #{i}.")
            if any(not math.isfinite(v) for v in values):
                return Rejection(INVALID_GOAL, f"{field} at point #{i} is not finite")
        if point.effort:
            return Rejection(INVALID_GOAL, "Trajectories with effort fields are only supported for controllers "
                                           "using the 'effort' command interface.")
    return None


@dataclasses.dataclass(frozen=True)
class Outcome:
    """How a goal ended: ``status`` "succeeded", "aborted" or "canceled", the result's code and
    string, and the controller's log line (which joint was off by how much)."""

    status: str
    error_code: int
    error_string: str
    log: str = ""


def _violations(error: np.ndarray, tolerances: Sequence[StateTolerance], joints: Sequence[str]) -> list[str]:
    return [f"{joints[i]}: position error {error[i]:f}, tolerance {tol.position:f}"
            for i, tol in enumerate(tolerances) if tol.position > 0.0 and abs(error[i]) > tol.position]


class GoalMonitor:
    """One active goal's checks, cycle by cycle. ``update`` takes the trajectory time (s since the
    start, advanced by the speed scaling) and the measured joints (controller order); it returns
    the Outcome once the goal ends, else None. ``desired`` and ``error`` are the last cycle's."""

    def __init__(self, trajectory: FollowedTrajectory, tolerances: SegmentTolerances, joints: Sequence[str]):
        self.trajectory = trajectory
        self.tolerances = tolerances
        self.joints = tuple(joints)
        self._first = True
        self.desired = trajectory.positions[0].copy()
        self.error = np.zeros(len(self.joints))

    def replace_trajectory(self, trajectory: FollowedTrajectory) -> None:
        """A topic trajectory replaced the goal's: the controller checks the goal against it."""
        self.trajectory = trajectory
        self._first = True

    def update(self, trajectory_time_s: float, actual: np.ndarray) -> Outcome | None:
        first, self._first = self._first, False
        self.desired, _ = self.trajectory.sample(trajectory_time_s)
        self.error = self.desired - np.asarray(actual, dtype=float)
        before_last_point = trajectory_time_s < self.trajectory.duration_s
        if before_last_point or first:
            off = _violations(self.error, self.tolerances.path, self.joints)
            if off:
                return Outcome("aborted", PATH_TOLERANCE_VIOLATED, PATH_VIOLATION_STRING,
                               "State tolerances failed: " + "; ".join(off))
        if before_last_point:
            return None
        off = _violations(self.error, self.tolerances.goal, self.joints)
        if not off:
            return Outcome("succeeded", SUCCESSFUL, SUCCESS_STRING)
        late_s = trajectory_time_s - self.trajectory.duration_s
        if self.tolerances.goal_time_s != 0.0 and late_s > self.tolerances.goal_time_s:
            text = f"Aborted due to goal_time_tolerance exceeding by {late_s:f} seconds"
            return Outcome("aborted", GOAL_TOLERANCE_VIOLATED, text, text + ": " + "; ".join(off))
        return None


def preempted() -> Outcome:
    return Outcome("aborted", INVALID_GOAL, PREEMPTED_STRING)


def deactivated() -> Outcome:
    return Outcome("aborted", INVALID_GOAL, DEACTIVATED_STRING)


def canceled() -> Outcome:
    return Outcome("canceled", SUCCESSFUL, "")
