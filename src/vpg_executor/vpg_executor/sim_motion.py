"""MotionBackend on an in-process ``vpg_sim_bridge.cell.SimCell`` (no ROS): steps the simulator
while a trajectory runs and watches the joints like the ROS adapter watches /joint_states."""
from __future__ import annotations

import logging
from typing import Callable

import numpy as np

from .config import ExecutorConfig
from .motion import Cancelled, MotionError
from .trajectory import ExecutionWatch, PlannedTrajectory, plan_stop

LOG = logging.getLogger(__name__)


class SimCellBackend:
    """Runs trajectories and gripper commands on ``cell`` (a SimCell), in simulated time.

    check_every_s: how often (sim s) cancellation and the goal are checked while stepping.
    """

    def __init__(self, cell, config: ExecutorConfig, check_every_s: float = 0.02):
        self.cell = cell
        self.config = config
        self._check_steps = max(1, int(round(check_every_s / cell.time_step_s)))
        self.executed: list[PlannedTrajectory] = []

    def joint_positions(self) -> np.ndarray:
        return np.asarray(self.cell.joint_positions(), dtype=float)

    def _stop(self) -> None:
        """Brake to rest within the limits from the measured state, as the ROS adapter does."""
        stop = plan_stop(self.joint_positions(), self.cell.joint_velocities(), self.config.limits,
                         self.config.joint_names, self.config.sample_period_s)
        self.cell.start_trajectory(stop.times_s[1:], stop.positions_rad[1:], stop.velocities_rad_s[1:])
        self.executed.append(stop)
        while self.cell.trajectory_active:
            self.cell.step(self._check_steps)

    def execute(self, trajectory: PlannedTrajectory, should_stop: Callable[[], bool]) -> None:
        from vpg_sim_bridge.cell import TrajectoryRejected

        # The first sample is where the arm already is: the follower starts from the measured state.
        try:
            self.cell.start_trajectory(trajectory.times_s[1:], trajectory.positions_rad[1:],
                                       trajectory.velocities_rad_s[1:])
        except TrajectoryRejected as error:
            raise MotionError(f"the cell rejected the {trajectory.label} trajectory: {error.reason}") from error
        self.executed.append(trajectory)
        watch = ExecutionWatch(trajectory, self.cell.sim_time_s, self.config.goal_tolerance_rad,
                               self.config.goal_time_tolerance_s)
        while True:
            self.cell.step(self._check_steps)
            if should_stop():
                self._stop()
                raise Cancelled(f"cancelled during {trajectory.label}; arm stopped")
            status = watch.update(self.cell.sim_time_s, self.joint_positions())
            if status.state == "succeeded":
                return
            if status.state == "aborted":
                self._stop()
                raise MotionError(status.reason)

    def command_gripper(self, width_m: float, should_stop: Callable[[], bool]) -> float:
        if should_stop():
            raise Cancelled("cancelled before the gripper moved")
        self.cell.command_gripper(width_m)
        return float(self.cell.wait_gripper(self.config.gripper_timeout_s))

    def gripper_width(self) -> float:
        return float(self.cell.gripper_width())
