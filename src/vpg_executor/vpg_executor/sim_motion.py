"""MotionBackend on an in-process ``vpg_sim_bridge.cell.SimCell`` (no ROS): steps the simulator
while a trajectory runs and watches the joints like the ROS adapter watches /joint_states, and the
flange wrench like the ROS adapter watches /force_torque_sensor_broadcaster/wrench (one sample per
control period)."""
from __future__ import annotations

import logging
from typing import Callable

import numpy as np

from .config import ExecutorConfig
from .force_guard import ForceGuard, is_free
from .motion import Cancelled, ContactStop, MotionError
from .trajectory import ExecutionWatch, PlannedTrajectory, plan_stop

LOG = logging.getLogger(__name__)


class SimCellBackend:
    """Runs trajectories and gripper commands on ``cell`` (a SimCell), in simulated time.

    check_every_s: how often (sim s) the wrench is sampled and cancellation and the goal checked
    while stepping (default: the UR controller's period, 1/125 s, rounded to physics steps).
    ``on_sample(time_s, wrench)``: called with every wrench sample taken during a motion (traces).
    """

    def __init__(self, cell, config: ExecutorConfig, check_every_s: float | None = None,
                 on_sample: Callable[[float, np.ndarray], None] | None = None):
        self.cell = cell
        self.config = config
        period = check_every_s if check_every_s is not None else config.sample_period_s
        self._check_steps = max(1, int(round(period / cell.time_step_s)))
        self.executed: list[PlannedTrajectory] = []
        self.on_sample = on_sample
        self._free_q: np.ndarray | None = None

    def wrench(self) -> np.ndarray:
        return np.asarray(self.cell.wrench(), dtype=float)

    def _sample(self, guard: ForceGuard | None) -> bool:
        wrench = self.wrench()
        if self.on_sample is not None:
            self.on_sample(self.cell.sim_time_s, wrench)
        if is_free(wrench):
            self._free_q = self.joint_positions()
        return guard is not None and guard.update(wrench)

    def joint_positions(self) -> np.ndarray:
        return np.asarray(self.cell.joint_positions(), dtype=float)

    def _stop(self, guard: ForceGuard | None = None) -> None:
        """Brake to rest within the limits from the measured state, as the ROS adapter does;
        ``guard`` keeps watching (the largest force may come while braking)."""
        stop = plan_stop(self.joint_positions(), self.cell.joint_velocities(), self.config.limits,
                         self.config.joint_names, self.config.sample_period_s)
        self.cell.start_trajectory(stop.times_s[1:], stop.positions_rad[1:], stop.velocities_rad_s[1:])
        self.executed.append(stop)
        while self.cell.trajectory_active:
            self.cell.step(self._check_steps)
            self._sample(guard)

    def _halt(self, guard: ForceGuard) -> None:
        """On contact: from the next control period hold the joints where the arm last was free
        of contact (at guarded speed, a millimetre back), as a guarded move on a UR stops: the arm
        stops pushing at once instead of braking along its path into what it touched, and does not
        rest its weight on it."""
        q = self._free_q if self._free_q is not None else self.joint_positions()
        self.cell.start_trajectory([self.config.contact_stop_s], q[None, :], np.zeros((1, q.size)))
        for _ in range(max(1, int(round(0.1 / (self._check_steps * self.cell.time_step_s))))):
            self.cell.step(self._check_steps)
            self._sample(guard)

    def execute(self, trajectory: PlannedTrajectory, should_stop: Callable[[], bool],
                guard: ForceGuard | None = None) -> None:
        from vpg_sim_bridge.cell import TrajectoryRejected

        # The first sample is where the arm already is: the follower starts from the measured state.
        try:
            self.cell.start_trajectory(trajectory.times_s[1:], trajectory.positions_rad[1:],
                                       trajectory.velocities_rad_s[1:])
        except TrajectoryRejected as error:
            raise MotionError(f"the cell rejected the {trajectory.label} trajectory: {error.reason}") from error
        self.executed.append(trajectory)
        self._free_q = None
        watch = ExecutionWatch(trajectory, self.cell.sim_time_s, self.config.goal_tolerance_rad,
                               self.config.goal_time_tolerance_s)
        while True:
            self.cell.step(self._check_steps)
            if should_stop():
                self._stop()
                raise Cancelled(f"cancelled during {trajectory.label}; arm stopped")
            if self._sample(guard):
                self._halt(guard)
                raise ContactStop(f"{trajectory.label} stopped on contact: {guard.filtered_n:.1f} N > "
                                  f"{guard.limit_n:.1f} N", guard)
            status = watch.update(self.cell.sim_time_s, self.joint_positions())
            if status.state == "succeeded":
                return
            if status.state == "aborted":
                self._stop(guard)
                raise MotionError(status.reason)

    def command_gripper(self, width_m: float, should_stop: Callable[[], bool]) -> float:
        if should_stop():
            raise Cancelled("cancelled before the gripper moved")
        self.cell.command_gripper(width_m)
        return float(self.cell.wait_gripper(self.config.gripper_timeout_s))

    def gripper_width(self) -> float:
        return float(self.cell.gripper_width())
