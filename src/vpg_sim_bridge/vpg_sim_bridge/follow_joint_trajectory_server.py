"""sim_node's FollowJointTrajectory server, ``/scaled_joint_trajectory_controller/follow_joint_trajectory``,
as the UR driver's scaled_joint_trajectory_controller serves it (the rules are in
``follow_joint_trajectory``, the sources in docs/ur_driver_standin.md).

It runs on a node of its own, named like the real controller's, with its own executor threads:
an action's execute callback waits for the goal's end, which must not hold up sim_node's
single-threaded executor (the dashboard, /sim/reset, the parameters). Only sim_node's main
thread touches the cell: the callbacks queue ``start`` and ``cancel`` for it, and it calls
``update`` after each physics step, which advances the goal's trajectory time by the speed
scaling of that step, as the cell does, and checks the tolerances.
"""
from __future__ import annotations

import dataclasses
import threading

import numpy as np
from builtin_interfaces.msg import Duration
from control_msgs.action import FollowJointTrajectory
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from trajectory_msgs.msg import JointTrajectoryPoint
from vpg_perception.ros_helper_node import HelperNode

from vpg_sim_bridge import follow_joint_trajectory as fjt
from vpg_sim_bridge import ros_messages as conv
from vpg_sim_bridge.trajectory_follower import TrajectoryRejected, make_trajectory
from vpg_perception.ros_names import in_cell

CONTROLLER_NODE = "scaled_joint_trajectory_controller"
ACTION_NAME = f"/{CONTROLLER_NODE}/follow_joint_trajectory"
# The driver's action_monitor_rate (ur_controllers.yaml): feedback and results go out at 20 Hz.
FEEDBACK_PERIOD_S = 1.0 / 20.0


def _seconds(duration) -> float:
    return duration.sec + duration.nanosec * 1e-9


def _points(msg) -> list[fjt.TrajectoryPoint]:
    return [fjt.TrajectoryPoint(_seconds(p.time_from_start), tuple(p.positions), tuple(p.velocities),
                                tuple(p.accelerations), tuple(p.effort)) for p in msg.points]


def _requests(tolerances) -> list[fjt.JointToleranceRequest]:
    return [fjt.JointToleranceRequest(t.name, t.position, t.velocity, t.acceleration) for t in tolerances]


@dataclasses.dataclass
class _Goal:
    handle: object
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray | None
    done: threading.Event = dataclasses.field(default_factory=threading.Event)
    outcome: fjt.Outcome | None = None


class FollowJointTrajectoryServer:
    """The action server on ``cell`` (a SimCell), gated by ``standin`` (UrDriverStandIn);
    ``commands`` is sim_node's main-thread queue."""

    def __init__(self, context, cell, standin, commands, logger):
        self._cell, self._standin, self._commands = cell, standin, commands
        self._joints = tuple(cell.limits.names)
        self._defaults = fjt.ur_default_tolerances(len(self._joints))
        self._log = logger
        self._stopping = threading.Event()
        # Main thread only.
        self._active: _Goal | None = None
        self._monitor: fjt.GoalMonitor | None = None
        self._time_s = 0.0
        self._next_feedback_s = 0.0
        # Threads for a waiting execute callback each (a running goal and its preemptor) and the
        # goal and cancel callbacks besides.
        self._helper = HelperNode(CONTROLLER_NODE, context, threads=4)
        self.node = self._helper.node
        group = ReentrantCallbackGroup()
        self._server = ActionServer(self.node, FollowJointTrajectory, in_cell(ACTION_NAME), self._execute,
                                    goal_callback=self._goal_callback, cancel_callback=self._cancel_callback,
                                    callback_group=group)
        self._helper.start()

    def close(self) -> None:
        """End waiting goals (aborted), stop the threads, destroy the node (before the context goes)."""
        self._stopping.set()
        self._helper.stop()
        self._server.destroy()
        self._helper.close()

    # --- executor threads --------------------------------------------------------------------
    def _goal_callback(self, goal) -> GoalResponse:
        # Quiet on the good path (the real controller logs every goal at INFO): a test that pipes
        # sim_node's output and reads it only at the end must not fill the pipe and stall the node.
        if not self._standin.trajectory_allowed():
            self._log.error("Can't accept new action goals. Controller is not running. (the robot program is "
                            "not running, so the scaled trajectory controller is inactive)")
            return GoalResponse.REJECT
        trajectory = goal.trajectory
        rejection = fjt.check_goal(trajectory.joint_names, _seconds(trajectory.header.stamp), _points(trajectory),
                                   self._joints, self._cell.sim_time_s)
        if rejection is None:
            try:
                times, positions, velocities = conv.trajectory_from_msg(trajectory, self._joints)
                # The sim's own limits (the topic path refuses the same): positions only, start anywhere.
                make_trajectory(np.zeros(len(self._joints)), times, positions, self._cell.limits, velocities)
            except TrajectoryRejected as error:
                rejection = fjt.Rejection(fjt.INVALID_GOAL, f"sim: {error.reason}")
        if rejection is not None:
            self._log.error(f"goal rejected (error code {rejection.code} names the reason): {rejection.reason}")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _cancel_callback(self, handle) -> CancelResponse:
        self._commands.put(lambda: self._cancel(handle))
        return CancelResponse.ACCEPT

    def _execute(self, handle):
        trajectory = handle.request.trajectory
        times, positions, velocities = conv.trajectory_from_msg(trajectory, self._joints)
        goal = _Goal(handle, times, positions, velocities)
        self._commands.put(lambda: self._start(goal))
        while not goal.done.wait(0.1):
            if self._stopping.is_set():
                goal.outcome = fjt.Outcome("aborted", fjt.INVALID_GOAL, "sim_node is shutting down")
                break
        outcome = goal.outcome
        if outcome.status == "succeeded":
            handle.succeed()
        elif outcome.status == "canceled" and handle.is_cancel_requested:
            handle.canceled()
        else:
            handle.abort()
        return FollowJointTrajectory.Result(error_code=outcome.error_code, error_string=outcome.error_string)

    # --- main thread -------------------------------------------------------------------------
    def _finish(self, outcome: fjt.Outcome, hold: bool) -> None:
        goal, self._active, self._monitor = self._active, None, None
        if hold:
            self._cell.stop_trajectory()
        if outcome.log:
            # A tolerance violation: which joint, by how much (the controller's error log).
            self._log.warning(f"{outcome.error_string}; {outcome.log}")
        goal.outcome = outcome
        goal.done.set()

    def _start(self, goal: _Goal) -> None:
        if not self._standin.trajectory_allowed():
            goal.outcome = fjt.deactivated()
            goal.done.set()
            return
        if self._active is not None:
            self._finish(fjt.preempted(), hold=False)
        request = goal.handle.request
        tolerances, fallback = fjt.goal_tolerances(self._defaults, self._joints, _requests(request.path_tolerance),
                                                   _requests(request.goal_tolerance),
                                                   _seconds(request.goal_time_tolerance))
        if fallback:
            self._log.error(fallback)
        try:
            followed = make_trajectory(self._cell.joint_positions(), goal.times, goal.positions, self._cell.limits,
                                       goal.velocities)
            self._cell.start_trajectory(goal.times, goal.positions, goal.velocities)
        except TrajectoryRejected as error:
            goal.outcome = fjt.Outcome("aborted", fjt.INVALID_GOAL, f"sim: {error.reason}")
            goal.done.set()
            return
        self._active, self._monitor = goal, fjt.GoalMonitor(followed, tolerances, self._joints)
        self._time_s = 0.0
        self._next_feedback_s = self._cell.sim_time_s

    def _cancel(self, handle) -> None:
        if self._active is not None and self._active.handle is handle:
            self._finish(fjt.canceled(), hold=True)

    def topic_trajectory_started(self, followed) -> None:
        """A topic trajectory replaced the goal's (the controller then checks the goal against it)."""
        if self._monitor is not None:
            self._monitor.replace_trajectory(followed)
            self._time_s = 0.0

    def abort_active(self, reason: str) -> None:
        """End the running goal (a scene reset moved the arm home)."""
        if self._active is not None:
            self._finish(fjt.Outcome("aborted", fjt.INVALID_GOAL, reason), hold=False)

    def update(self) -> None:
        """After a physics step: deactivation, trajectory time, the checks, feedback."""
        if self._active is None:
            return
        if not self._standin.trajectory_allowed():
            # controller_stopper deactivated the controller (the stand-in has dropped the trajectory).
            self._finish(fjt.deactivated(), hold=False)
            return
        self._time_s += self._cell.time_step_s * self._cell.trajectory_time_scale
        actual = self._cell.joint_positions()
        outcome = self._monitor.update(self._time_s, actual)
        if outcome is not None:
            self._finish(outcome, hold=outcome.status != "succeeded")
            return
        now = self._cell.sim_time_s
        if now >= self._next_feedback_s:
            self._next_feedback_s = now + FEEDBACK_PERIOD_S
            self._feedback(now, actual)

    def _feedback(self, now_s: float, actual: np.ndarray) -> None:
        monitor = self._monitor
        feedback = FollowJointTrajectory.Feedback(joint_names=list(self._joints))
        feedback.header.stamp = conv.sim_time_msg(now_s)
        elapsed = Duration(sec=int(self._time_s), nanosec=int((self._time_s % 1.0) * 1e9))
        feedback.desired = JointTrajectoryPoint(positions=monitor.desired.tolist(), time_from_start=elapsed)
        feedback.actual = JointTrajectoryPoint(positions=actual.tolist(),
                                               velocities=self._cell.joint_velocities().tolist())
        feedback.error = JointTrajectoryPoint(positions=monitor.error.tolist())
        self._active.handle.publish_feedback(feedback)
