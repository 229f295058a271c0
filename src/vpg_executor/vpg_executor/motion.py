"""The motion interface the primitives are handed (ravens style): an ``Arm`` that plans, checks
and executes moves through a ``MotionBackend`` (the in-process SimCell adapter, the ROS topic
adapter, or anything else that runs a joint trajectory and a gripper). Primitives never see
PyBullet or rclpy.

Every commanded TCP position must lie in the workspace (grown by a margin) and above the table,
except poses passed with ``allow_outside_workspace`` (the drop pose); every trajectory sample must
respect the joint limits and keep the TCP above the table. Anything else raises SafetyError
before it is sent.
"""
from __future__ import annotations

import copy
import dataclasses
import logging
import math
import time
from typing import Callable, Protocol, Sequence

import numpy as np

from vpg_perception.cell_config import CellConfig

from .config import ExecutorConfig
from .force_guard import ForceGuard
from .kinematics import IKError, URKinematics, top_down_rotation
from .trajectory import PlannedTrajectory, TrajectoryError, plan_joint_motion, plan_tool_line

LOG = logging.getLogger(__name__)


class MotionError(RuntimeError):
    """A motion failed while executing (time-out, blocked arm, driver error); says why."""


class SafetyError(ValueError):
    """A commanded pose or trajectory breaks a safety rule; refused before it was sent."""


class Cancelled(RuntimeError):
    """The caller cancelled the primitive; the arm has been stopped."""


class ContactStop(RuntimeError):
    """A guarded motion stopped on contact: its ForceGuard (``guard``) tripped and the arm was
    braked to rest. Not a failure: the primitive decides what follows (close, or lift off)."""

    def __init__(self, message: str, guard: ForceGuard):
        super().__init__(message)
        self.guard = guard


class MotionBackend(Protocol):
    """What a cell offers the Arm. Implementations block until the motion ends."""

    def joint_positions(self) -> np.ndarray:
        """Measured joints (6,), rad."""

    def execute(self, trajectory: PlannedTrajectory, should_stop: Callable[[], bool],
                guard: ForceGuard | None = None) -> None:
        """Run ``trajectory`` from its first sample to its end, then confirm the goal; raise
        MotionError with the reason on a time-out or failure. When ``should_stop()`` turns true,
        stop the arm where it is and raise Cancelled. Feed every wrench sample taken during the
        motion to ``guard.update``; when that returns True, stop the arm and raise ContactStop.
        A guard with a limit and no wrench at all (``require_wrench``) is a MotionError before
        anything moves."""

    def wrench(self) -> np.ndarray | None:
        """Latest flange wrench (fx, fy, fz, tx, ty, tz), N and N m, tool0 axes; None without one."""

    def command_gripper(self, width_m: float, should_stop: Callable[[], bool]) -> float:
        """Move the fingers towards ``width_m`` and wait until they stop; returns the width, m."""

    def gripper_width(self) -> float:
        """Measured finger opening, m."""


@dataclasses.dataclass
class MotionRecord:
    """One executed motion: what it was for, the trajectory, and the commanded TCP target (m)."""

    label: str
    trajectory: PlannedTrajectory
    tcp_target: np.ndarray | None


def check_velocity_limit(kinematics: URKinematics, joint_velocity_limit: float) -> None:
    """ValueError when the configured joint speed limit exceeds what the arm type allows on its
    slowest joint (the UR10/UR10e/UR16e base and shoulder turn at most 120 deg/s): trajectories
    planned faster would be refused or faulted by the controller."""
    ur_type = kinematics.model.ur_type
    slowest = min(ur_type.max_velocity_rad_s)
    if joint_velocity_limit > slowest + 1e-5:
        raise ValueError(f"joint_velocity_limit {joint_velocity_limit:g} rad/s exceeds the {ur_type.name}'s slowest "
                         f"joint limit {slowest:.6f} rad/s ({math.degrees(slowest):.0f} deg/s); set joint_velocity_limit "
                         f"<= {math.floor(slowest * 1e6) / 1e6:.6f} in the cell config's \"/**\" section")


class Arm:
    """Safe moves of the UR arm + RG2 for the primitives (all positions in base_link, metres).

    ``on_phase(name)`` is called at the start of each phase (feedback); ``should_stop()`` is polled
    during motions (cancel). ``history`` keeps every executed motion of the current primitive.
    """

    def __init__(self, backend: MotionBackend, cell: CellConfig, config: ExecutorConfig,
                 on_phase: Callable[[str], None] | None = None, should_stop: Callable[[], bool] | None = None,
                 on_trajectory: Callable[[PlannedTrajectory], None] | None = None):
        self.backend = backend
        self.cell = cell
        self.config = config
        # The cell's arm (ur_type, and its factory calibration when one is configured).
        self.kinematics = URKinematics.for_cell(cell, config.joint_position_limits,
                                                cell.table_height + config.min_link_height_m, elbow_up=True)
        check_velocity_limit(self.kinematics, config.joint_velocity_limit)
        self.on_phase = on_phase or (lambda name: None)
        self.should_stop = should_stop or (lambda: False)
        self.on_trajectory = on_trajectory or (lambda trajectory: None)
        self.history: list[MotionRecord] = []
        # Largest filtered |F| over every motion since ``reset_force``, N.
        self.max_force_n = 0.0

    def with_stop(self, should_stop: Callable[[], bool] | None) -> "Arm":
        """This arm (same backend, history and feedback) polling ``should_stop`` instead (None:
        never stop): the recovery after a cancel must not see the cancel that stays set."""
        other = copy.copy(self)
        other.should_stop = should_stop or (lambda: False)
        return other

    # -- checks ------------------------------------------------------------------------------
    def check_tcp_target(self, position: Sequence[float], allow_outside_workspace: bool = False) -> np.ndarray:
        """The target as an array, or SafetyError when it leaves the workspace (+ margin) or
        lies below the table's safe height."""
        p = np.asarray(position, dtype=float)
        ws, margin = self.cell.workspace, self.config.workspace_margin_m
        floor = self.cell.table_height + self.config.min_tcp_height_m
        if p[2] < floor - 1e-9:
            raise SafetyError(f"TCP target z={p[2]:.4f} m is below the table's safe height {floor:.4f} m; refused")
        if not allow_outside_workspace:
            ceiling = self.cell.table_height + self.config.max_tcp_height_m
            if not ws.contains_xy(p[0], p[1], margin) or p[2] > ceiling + 1e-9:
                raise SafetyError(f"TCP target {p.round(4).tolist()} lies outside the workspace x/y "
                                  f"{ws.as_flat()[:4]} (+{margin} m margin) or above z={ceiling:.3f} m; refused")
        return p

    def check_trajectory(self, trajectory: PlannedTrajectory) -> None:
        """SafetyError when a sample breaks a joint limit or puts the TCP below the table."""
        limits = np.asarray(self.config.joint_position_limits)
        bad = np.abs(trajectory.positions_rad) > limits + 1e-9
        if bad.any():
            row, joint = np.argwhere(bad)[0]
            raise SafetyError(f"{trajectory.label}: joint {joint} reaches {trajectory.positions_rad[row, joint]:.3f} rad "
                              f"beyond +-{limits[joint]:.3f}; refused")
        # Every 4th sample (32 ms) is dense enough for a TCP moving at well under 1 m/s.
        samples = trajectory.positions_rad[::4]
        tcp_z = self._tcp_heights(np.vstack([samples, trajectory.positions_rad[-1:]]))
        floor = self.cell.table_height + self.config.min_tcp_height_m
        if tcp_z.min() < floor - 1e-6:
            raise SafetyError(f"{trajectory.label}: the TCP would dip to z={tcp_z.min():.4f} m, below the table's "
                              f"safe height {floor:.4f} m; refused")

    def _tcp_heights(self, q: np.ndarray) -> np.ndarray:
        poses = self.kinematics.forward_tool0_batch(q)
        return poses[:, 2, 3] + self.kinematics.tool_length_m * poses[:, 2, 2]

    # -- moves -------------------------------------------------------------------------------
    def phase(self, name: str) -> None:
        if self.should_stop():
            raise Cancelled(f"cancelled before {name}")
        self.on_phase(name)

    def reset_force(self) -> None:
        self.max_force_n = 0.0

    def guard(self, limit_n: float | None, tool_contact: bool = False) -> ForceGuard:
        """A guard with this arm's filter; ``limit_n`` None or 0: it only watches. ``tool_contact``:
        a motion that may touch nothing (ForceGuard)."""
        return ForceGuard(limit_n, self.config.force_filter_samples, tool_contact)

    def _run(self, trajectory: PlannedTrajectory, tcp_target: np.ndarray | None,
             guard: ForceGuard | None = None) -> None:
        # Before sending: a backend polls only once the motion runs, and a stop requested already
        # must not start one.
        if self.should_stop():
            raise Cancelled(f"cancelled before {trajectory.label}")
        self.check_trajectory(trajectory)
        self.on_trajectory(trajectory)
        # Unguarded motions are watched too: every primitive reports its largest force.
        guard = guard if guard is not None else self.guard(None)
        try:
            self.backend.execute(trajectory, self.should_stop, guard=guard)
        finally:
            self.max_force_n = max(self.max_force_n, guard.max_force_n)
        self.history.append(MotionRecord(trajectory.label, trajectory, tcp_target))

    def tcp_position(self) -> np.ndarray:
        return self.kinematics.tcp_position(self.backend.joint_positions())

    def move_joints(self, q_goal: Sequence[float], label: str = "move_joints") -> None:
        """Time-optimal joint motion to ``q_goal`` (rad)."""
        trajectory = plan_joint_motion(self.backend.joint_positions(), q_goal, self.config.limits,
                                       self.config.joint_names, self.config.sample_period_s, label)
        self._run(trajectory, None)

    def move_home(self) -> None:
        self.move_joints(self.config.home, "home")

    def move_to(self, position: Sequence[float], yaw_rad: float, label: str,
                allow_outside_workspace: bool = False) -> None:
        """Joint-space motion to a top-down TCP pose (IK nearest the current joints)."""
        p = self.check_tcp_target(position, allow_outside_workspace)
        q_goal = self.kinematics.solve_top_down(p, yaw_rad, self.backend.joint_positions())
        trajectory = plan_joint_motion(self.backend.joint_positions(), q_goal, self.config.limits,
                                       self.config.joint_names, self.config.sample_period_s, label)
        self._run(trajectory, p)

    def move_line(self, position: Sequence[float], label: str, speed_m_s: float | None = None,
                  guard: ForceGuard | None = None) -> None:
        """Straight TCP line from here to ``position`` keeping the current tool orientation;
        with ``guard``, stopped on contact (ContactStop)."""
        p = self.check_tcp_target(position)
        q_now = self.backend.joint_positions()
        rotation = self.kinematics.forward(q_now)[:3, :3]
        trajectory = plan_tool_line(self.kinematics, q_now, p, rotation, self.config.limits, self.config.joint_names,
                                    speed_m_s or self.config.linear_speed_m_s, self.config.linear_acceleration_m_s2,
                                    self.config.sample_period_s, label=label)
        self._run(trajectory, p, guard)

    def wait_until_still(self, timeout_s: float = 3.0, still_s: float = 0.25, tolerance_rad: float = 1e-4) -> bool:
        """Wait until the measured joints have not moved by more than ``tolerance_rad`` for
        ``still_s`` (wall clock; the arm may still be braking after a stop); False after
        ``timeout_s``. Raises Cancelled when ``should_stop()`` turns true."""
        deadline = time.monotonic() + timeout_s
        last_q = self.backend.joint_positions()
        last_change = time.monotonic()
        while True:
            if self.should_stop():
                raise Cancelled("stopped while waiting for the arm to come to rest")
            now = time.monotonic()
            if now - last_change >= still_s:
                return True
            if now > deadline:
                LOG.warning("the arm did not come to rest within %.1f s; going on", timeout_s)
                return False
            time.sleep(0.01)
            q = self.backend.joint_positions()
            if np.abs(q - last_q).max() > tolerance_rad:
                last_q, last_change = q, time.monotonic()

    def set_gripper(self, width_m: float) -> float:
        if self.should_stop():
            raise Cancelled("cancelled before the gripper moved")
        return self.backend.command_gripper(width_m, self.should_stop)

    def open_gripper(self) -> float:
        return self.set_gripper(self.config.gripper_open_width_m)

    def close_gripper(self) -> float:
        return self.set_gripper(self.config.gripper_closed_width_m)

    def gripper_width(self) -> float:
        return self.backend.gripper_width()


__all__ = ["Arm", "Cancelled", "ContactStop", "ForceGuard", "IKError", "MotionBackend", "MotionError", "MotionRecord", "SafetyError",
           "TrajectoryError", "top_down_rotation"]
