"""Joint trajectories: time-optimal point-to-point motion (ruckig), straight-line tool motion
(Cartesian interpolation + IK per sample, time-parametrised within the joint limits), limit
checks, and the execution watch (goal tolerance, time-out).

Times are seconds from the trajectory start; joints are radians in the order of
``ExecutorConfig.joint_names``; tool positions are metres in base_link.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np
from ruckig import ControlInterface, InputParameter, Result, Ruckig, Trajectory

from .config import MotionLimits
from .kinematics import IKError, URKinematics


class TrajectoryError(ValueError):
    """A trajectory could not be planned within the limits; the message says why."""


@dataclasses.dataclass
class PlannedTrajectory:
    """A sampled joint trajectory (the library's trajectory_msgs/JointTrajectory).

    times_s: (N,) from 0, increasing; positions_rad, velocities_rad_s, accelerations_rad_s2: (N, 6).
    label: what the motion is for (e.g. "approach", "descend"), for logs and feedback.
    """

    joint_names: tuple[str, ...]
    times_s: np.ndarray
    positions_rad: np.ndarray
    velocities_rad_s: np.ndarray
    accelerations_rad_s2: np.ndarray
    label: str = ""

    def __post_init__(self) -> None:
        n = len(self.times_s)
        for name in ("positions_rad", "velocities_rad_s", "accelerations_rad_s2"):
            shape = getattr(self, name).shape
            if shape != (n, len(self.joint_names)):
                raise ValueError(f"{name} has shape {shape}, expected ({n}, {len(self.joint_names)})")

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1]) if len(self.times_s) else 0.0

    @property
    def final_positions(self) -> np.ndarray:
        return self.positions_rad[-1]



def sample_times(duration_s: float, period_s: float) -> np.ndarray:
    """0, period, 2 period, ... and ``duration_s`` itself, strictly increasing, at least 2 points.

    A sample within a thousandth of a period of the end is left out: a duration a hair over a
    multiple of the period (0.8000000001 s at 8 ms) otherwise gave two points with the same
    nanosecond stamp, which the UR driver's controller rejects as "not strictly increasing"."""
    duration_s = float(duration_s)
    if duration_s <= 0.0:
        return np.zeros(2)  # already there: the start and the end are the same state
    inner = np.arange(int(math.ceil(duration_s / period_s)) + 1) * period_s
    inner = inner[inner < duration_s - period_s * 1e-3]
    return np.append(inner if inner.size else np.zeros(1), duration_s)

def _limit_vector(values: Sequence[float], scale: float = 1.0) -> list[float]:
    return [float(v) * scale for v in values]


def plan_joint_motion(q_start: Sequence[float], q_goal: Sequence[float], limits: MotionLimits,
                      joint_names: Sequence[str], sample_period_s: float = 0.008, label: str = "") -> PlannedTrajectory:
    """Time-optimal, jerk-limited motion from rest at ``q_start`` to rest at ``q_goal`` (rad),
    sampled every ``sample_period_s`` (the last sample lies exactly at the goal). Raises
    TrajectoryError when a goal lies outside the position limits or ruckig finds no profile."""
    q_start = np.asarray(q_start, dtype=float)
    q_goal = np.asarray(q_goal, dtype=float)
    bounds = np.asarray(limits.position_rad)
    for name, q in (("start", q_start), ("goal", q_goal)):
        bad = np.flatnonzero(np.abs(q) > bounds + 1e-9)
        if bad.size:
            raise TrajectoryError(f"{label or 'motion'} {name} joints {bad.tolist()} at {q[bad].round(3).tolist()} rad "
                                  f"lie outside the limits +-{bounds[bad].round(3).tolist()}")
    dofs = len(q_start)
    otg = Ruckig(dofs)
    inp = InputParameter(dofs)
    inp.current_position = q_start.tolist()
    inp.current_velocity = [0.0] * dofs
    inp.current_acceleration = [0.0] * dofs
    inp.target_position = q_goal.tolist()
    inp.target_velocity = [0.0] * dofs
    inp.target_acceleration = [0.0] * dofs
    inp.max_velocity = _limit_vector(limits.velocity_rad_s)
    inp.max_acceleration = _limit_vector(limits.acceleration_rad_s2)
    inp.max_jerk = _limit_vector(limits.jerk_rad_s3)
    inp.max_position = bounds.tolist()
    inp.min_position = (-bounds).tolist()
    trajectory = Trajectory(dofs)
    result = otg.calculate(inp, trajectory)
    if result not in (Result.Working, Result.Finished):
        raise TrajectoryError(f"ruckig found no trajectory for {label or 'motion'} ({result}); "
                              "check the limits in the executor config")
    duration = trajectory.duration
    times = sample_times(duration, sample_period_s)
    samples = [trajectory.at_time(float(t)) for t in times]
    positions = np.array([s[0] for s in samples])
    positions[-1] = q_goal
    return PlannedTrajectory(tuple(joint_names), times, positions, np.array([s[1] for s in samples]),
                           np.array([s[2] for s in samples]), label)


def plan_stop(q_now: Sequence[float], qd_now: Sequence[float], limits: MotionLimits, joint_names: Sequence[str],
              sample_period_s: float = 0.008, label: str = "stop") -> PlannedTrajectory:
    """Fastest jerk-limited braking from the measured joints ``q_now`` (rad) and velocities
    ``qd_now`` (rad/s) to rest, within the acceleration and jerk limits (ruckig's velocity
    interface; the start acceleration is taken as 0). A robot at rest gets a short hold."""
    q_now = np.asarray(q_now, dtype=float)
    qd_now = np.clip(np.asarray(qd_now, dtype=float), -np.asarray(limits.velocity_rad_s), limits.velocity_rad_s)
    dofs = len(q_now)
    otg = Ruckig(dofs)
    inp = InputParameter(dofs)
    inp.control_interface = ControlInterface.Velocity
    inp.current_position, inp.current_velocity = q_now.tolist(), qd_now.tolist()
    inp.current_acceleration = [0.0] * dofs
    inp.target_velocity, inp.target_acceleration = [0.0] * dofs, [0.0] * dofs
    inp.max_velocity = _limit_vector(limits.velocity_rad_s)
    inp.max_acceleration = _limit_vector(limits.acceleration_rad_s2)
    inp.max_jerk = _limit_vector(limits.jerk_rad_s3)
    trajectory = Trajectory(dofs)
    result = otg.calculate(inp, trajectory)
    duration = trajectory.duration if result in (Result.Working, Result.Finished) else 0.0
    duration = max(duration, 2 * sample_period_s)
    times = sample_times(duration, sample_period_s)
    if result in (Result.Working, Result.Finished) and trajectory.duration > 0:
        samples = [trajectory.at_time(float(min(t, trajectory.duration))) for t in times]
        positions = np.array([s_[0] for s_ in samples])
        velocities, accelerations = np.array([s_[1] for s_ in samples]), np.array([s_[2] for s_ in samples])
    else:
        positions = np.tile(q_now, (len(times), 1))
        velocities = accelerations = np.zeros((len(times), dofs))
    bounds = np.asarray(limits.position_rad)
    positions = np.clip(positions, -bounds, bounds)
    return PlannedTrajectory(tuple(joint_names), times, positions, velocities, accelerations, label)


def _profile_1d(length: float, v_max: float, a_max: float, j_max: float) -> Trajectory:
    otg = Ruckig(1)
    inp = InputParameter(1)
    inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [0.0], [0.0]
    inp.target_position, inp.target_velocity, inp.target_acceleration = [length], [0.0], [0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v_max], [a_max], [j_max]
    trajectory = Trajectory(1)
    result = otg.calculate(inp, trajectory)
    if result not in (Result.Working, Result.Finished):
        raise TrajectoryError(f"ruckig found no path-speed profile ({result})")
    return trajectory


def plan_tool_line(kinematics: URKinematics, q_start: Sequence[float], p_end: Sequence[float], rotation: np.ndarray,
                   limits: MotionLimits, joint_names: Sequence[str], max_speed_m_s: float, max_acceleration_m_s2: float,
                   sample_period_s: float = 0.008, waypoint_spacing_m: float = 0.005,
                   label: str = "") -> PlannedTrajectory:
    """Straight TCP line from FK(``q_start``) to ``p_end`` (m) at fixed ``rotation``: IK every
    ``waypoint_spacing_m`` along the line (each nearest the previous), then a jerk-limited speed
    profile along the path chosen so that no joint exceeds its velocity, acceleration or jerk
    limit, sampled every ``sample_period_s``. Raises IKError when a waypoint is unreachable or
    the arm would change configuration on the way, TrajectoryError when no profile fits."""
    q_start = np.asarray(q_start, dtype=float)
    p_start = kinematics.tcp_position(q_start)
    p_end = np.asarray(p_end, dtype=float)
    length = float(np.linalg.norm(p_end - p_start))
    n_segments = max(1, int(math.ceil(length / waypoint_spacing_m)))
    waypoints = [q_start]
    for k in range(1, n_segments + 1):
        point = p_start + (p_end - p_start) * (k / n_segments)
        q = kinematics.solve(point, rotation, waypoints[-1])
        # A jump means the nearest solution switched branch (a singularity lies on the line).
        if np.abs(q - waypoints[-1]).max() > 0.25:
            raise IKError(f"{label or 'line'}: the arm would change configuration near {point.round(3).tolist()} "
                          f"(joint jump {np.abs(q - waypoints[-1]).max():.2f} rad); choose another start or direction")
        waypoints.append(q)
    path = np.array(waypoints)
    if length < 1e-6:
        return plan_joint_motion(q_start, path[-1], limits, joint_names, sample_period_s, label)
    s_nodes = np.linspace(0.0, length, n_segments + 1)
    # |dq/ds| per segment bounds the path speed; the 0.8 leaves room for the curvature terms.
    dq_ds = np.abs(np.diff(path, axis=0)) / (length / n_segments)
    gain = max(float(dq_ds.max()), 1e-9)
    v_cap = min(max_speed_m_s, min(v / gain for v in limits.velocity_rad_s) * 0.8)
    a_cap = min(max_acceleration_m_s2, min(a / gain for a in limits.acceleration_rad_s2) * 0.8)
    j_cap = min(a_cap * 10.0, min(j / gain for j in limits.jerk_rad_s3) * 0.8)
    for _ in range(6):
        profile = _profile_1d(length, v_cap, a_cap, j_cap)
        duration = profile.duration
        times = sample_times(duration, sample_period_s)
        s = np.array([profile.at_time(float(t))[0][0] for t in times])
        positions = np.stack([np.interp(s, s_nodes, path[:, j]) for j in range(path.shape[1])], axis=1)
        positions[-1] = path[-1]
        velocities, accelerations = finite_differences(times, positions)
        if (np.abs(velocities).max(axis=0) <= np.asarray(limits.velocity_rad_s)).all() and \
                (np.abs(accelerations).max(axis=0) <= np.asarray(limits.acceleration_rad_s2)).all():
            return PlannedTrajectory(tuple(joint_names), times, positions, velocities, accelerations, label)
        v_cap, a_cap, j_cap = v_cap * 0.7, a_cap * 0.5, j_cap * 0.35
    raise TrajectoryError(f"{label or 'line'}: no speed profile keeps the joints within their limits; "
                          "the line passes too close to a singularity")


def finite_differences(times_s: np.ndarray, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Velocities and accelerations (N, J) of sampled positions by central differences, with zero
    velocity at both ends (trajectories start and end at rest)."""
    if len(times_s) < 3:
        return np.zeros_like(positions), np.zeros_like(positions)
    velocities = np.gradient(positions, times_s, axis=0)
    velocities[0] = 0.0
    velocities[-1] = 0.0
    accelerations = np.gradient(velocities, times_s, axis=0)
    return velocities, accelerations


@dataclasses.dataclass
class LimitReport:
    """Worst values seen on a trajectory against its limits (ratios > 1 break a limit)."""

    position_ratio: float
    velocity_ratio: float
    acceleration_ratio: float

    @property
    def ok(self) -> bool:
        return max(self.position_ratio, self.velocity_ratio, self.acceleration_ratio) <= 1.0


def check_limits(times_s: np.ndarray, positions: np.ndarray, limits: MotionLimits,
                 tolerance: float = 0.02) -> LimitReport:
    """Limit ratios of sampled positions, with velocities and accelerations re-derived from the
    positions themselves (so a trajectory received from a bag is checked without trusting its
    velocity fields). ``tolerance`` (fraction) absorbs finite-difference error."""
    times_s = np.asarray(times_s, dtype=float)
    positions = np.asarray(positions, dtype=float)
    position_ratio = float((np.abs(positions) / np.asarray(limits.position_rad)).max())
    if len(times_s) < 3:
        return LimitReport(position_ratio, 0.0, 0.0)
    # Forward differences over the sample grid; the acceleration uses the second difference.
    dt = np.diff(times_s)
    velocities = np.diff(positions, axis=0) / dt[:, None]
    accelerations = np.diff(velocities, axis=0) / (0.5 * (dt[1:] + dt[:-1]))[:, None]
    velocity_ratio = float((np.abs(velocities) / (np.asarray(limits.velocity_rad_s) * (1 + tolerance))).max())
    acceleration_ratio = float((np.abs(accelerations) / (np.asarray(limits.acceleration_rad_s2) * (1 + tolerance))).max())
    return LimitReport(position_ratio, velocity_ratio, acceleration_ratio)


@dataclasses.dataclass
class ExecutionStatus:
    """``state`` is "running", "succeeded" or "aborted"; ``reason`` explains an abort."""

    state: str
    reason: str = ""
    max_error_rad: float = 0.0


class ExecutionWatch:
    """Watches measured joints against a trajectory started at ``start_time_s``: succeeded once
    the trajectory time has passed and every joint is within ``goal_tolerance_rad`` of the goal;
    aborted when that has not happened ``goal_time_tolerance_s`` after the trajectory's end."""

    def __init__(self, trajectory: PlannedTrajectory, start_time_s: float, goal_tolerance_rad: float,
                 goal_time_tolerance_s: float):
        self.trajectory = trajectory
        self.start_time_s = start_time_s
        self.goal_tolerance_rad = goal_tolerance_rad
        self.deadline_s = start_time_s + trajectory.duration_s + goal_time_tolerance_s

    def update(self, now_s: float, measured_q: Sequence[float] | None) -> ExecutionStatus:
        if measured_q is None:
            if now_s > self.deadline_s:
                return ExecutionStatus("aborted", "no joint states received during the motion; is the robot driver "
                                                  "publishing /joint_states?")
            return ExecutionStatus("running")
        error = np.abs(np.asarray(measured_q, dtype=float) - self.trajectory.final_positions)
        worst = float(error.max())
        if now_s >= self.start_time_s + self.trajectory.duration_s and worst <= self.goal_tolerance_rad:
            return ExecutionStatus("succeeded", max_error_rad=worst)
        if now_s > self.deadline_s:
            joint = int(error.argmax())
            return ExecutionStatus("aborted", f"{self.trajectory.label or 'motion'} did not reach its goal within "
                                              f"{self.deadline_s - self.start_time_s:.1f} s: joint {joint} is "
                                              f"{worst:.3f} rad off (tolerance {self.goal_tolerance_rad} rad); "
                                              "the arm may be blocked", worst)
        return ExecutionStatus("running", max_error_rad=worst)
