"""Joint-trajectory validation and time interpolation (pure NumPy, the UR driver's semantics).

A trajectory is N points with ``time_from_start`` in seconds (strictly increasing, >= 0) and joint
positions in radians (N x 6), optionally velocities (rad/s). The follower starts from the joint
positions at the moment it is accepted (time 0) and interpolates to each point in turn: cubic
Hermite where velocities are given, linear otherwise; after the last point it holds it.
"""
from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np


class TrajectoryRejected(ValueError):
    """A trajectory that was not started; ``reason`` says what was wrong."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


@dataclasses.dataclass(frozen=True)
class JointLimits:
    """Symmetric position limits (+- rad per joint) and a speed limit (rad/s) in joint order."""

    names: tuple[str, ...]
    position_rad: tuple[float, ...]
    velocity_rad_s: float

    def __post_init__(self):
        if len(self.names) != len(self.position_rad):
            raise ValueError(f"{len(self.names)} joint names but {len(self.position_rad)} position limits")


def reorder_to(names: Sequence[str], expected: Sequence[str], values: np.ndarray) -> np.ndarray:
    """Columns of ``values`` (N x len(names)) reordered to ``expected``; rejects unknown/missing names."""
    unknown = [n for n in names if n not in expected]
    if unknown:
        raise TrajectoryRejected(f"unknown joint names {unknown}; this arm has {list(expected)}")
    if len(set(names)) != len(names) or len(names) != len(expected):
        raise TrajectoryRejected(f"trajectory must name each of {list(expected)} exactly once, got {list(names)}")
    return values[:, [list(names).index(n) for n in expected]]


@dataclasses.dataclass
class FollowedTrajectory:
    """A validated trajectory relative to its start: times (N+1,) s from 0, positions (N+1, J) rad."""

    times_s: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray | None

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1])

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Target positions (rad) and velocities (rad/s) at ``t_s`` seconds after the start."""
        times = self.times_s
        if t_s >= times[-1]:
            return self.positions[-1].copy(), np.zeros(self.positions.shape[1])
        t_s = max(t_s, 0.0)
        k = int(np.searchsorted(times, t_s, side="right")) - 1
        k = min(max(k, 0), len(times) - 2)
        h = times[k + 1] - times[k]
        s = (t_s - times[k]) / h
        p0, p1 = self.positions[k], self.positions[k + 1]
        if self.velocities is None:
            return p0 + s * (p1 - p0), (p1 - p0) / h
        v0, v1 = self.velocities[k] * h, self.velocities[k + 1] * h
        h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
        d00, d10, d01, d11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
        position = h00 * p0 + h10 * v0 + h01 * p1 + h11 * v1
        velocity = (d00 * p0 + d10 * v0 + d01 * p1 + d11 * v1) / h
        return position, velocity


def make_trajectory(start_positions: np.ndarray, times_s: Sequence[float], positions: np.ndarray,
                    limits: JointLimits, velocities: np.ndarray | None = None) -> FollowedTrajectory:
    """Validate a trajectory (joint order of ``limits``) and prepend the start state at time 0.

    Raises TrajectoryRejected for: no points, shape mismatches, non-finite values, times that are
    negative or not strictly increasing, points past the joint position limits.
    """
    times = np.asarray(times_s, dtype=np.float64).reshape(-1)
    positions = np.asarray(positions, dtype=np.float64)
    joints = len(limits.names)
    if times.size == 0:
        raise TrajectoryRejected("trajectory has no points; send at least one point")
    if positions.ndim != 2 or positions.shape != (times.size, joints):
        raise TrajectoryRejected(f"positions must be {times.size} x {joints} (points x joints), got {positions.shape}")
    if velocities is not None:
        velocities = np.asarray(velocities, dtype=np.float64)
        if velocities.shape != positions.shape:
            raise TrajectoryRejected(f"velocities must match positions {positions.shape}, got {velocities.shape}")
    if not (np.all(np.isfinite(times)) and np.all(np.isfinite(positions))
            and (velocities is None or np.all(np.isfinite(velocities)))):
        raise TrajectoryRejected("trajectory holds NaN or infinite values")
    if times[0] < 0:
        raise TrajectoryRejected(f"time_from_start must be >= 0, first point has {times[0]:.4f} s")
    if np.any(np.diff(times) <= 0):
        k = int(np.argmax(np.diff(times) <= 0))
        raise TrajectoryRejected(f"times must increase strictly: point {k + 1} at {times[k + 1]:.4f} s "
                                 f"follows {times[k]:.4f} s")
    bound = np.asarray(limits.position_rad)
    over = np.abs(positions) > bound + 1e-9
    if np.any(over):
        point, joint = (int(i) for i in np.argwhere(over)[0])
        raise TrajectoryRejected(f"point {point} puts {limits.names[joint]} at {positions[point, joint]:.4f} rad, "
                                 f"past its limit +-{bound[joint]:.4f} rad")
    start = np.asarray(start_positions, dtype=np.float64).reshape(1, joints)
    if times[0] == 0.0:
        # A first point at time 0 replaces the start state (it is where the arm is supposed to be).
        all_times, all_positions = times, positions
        all_velocities = velocities
        if times.size == 1:
            all_times = np.array([0.0, 1e-3])
            all_positions = np.vstack([start, positions])
            all_velocities = None if velocities is None else np.vstack([np.zeros((1, joints)), velocities])
    else:
        all_times = np.concatenate([[0.0], times])
        all_positions = np.vstack([start, positions])
        all_velocities = None if velocities is None else np.vstack([np.zeros((1, joints)), velocities])
    return FollowedTrajectory(all_times, all_positions, all_velocities)
