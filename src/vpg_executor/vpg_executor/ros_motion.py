"""MotionBackend over the driver topics (the UR driver's scaled_joint_trajectory_controller and the
OnRobot finger-width controller), for the executor node. Blocking calls run in an action or loop
thread while the node's MultiThreadedExecutor keeps the /joint_states callbacks flowing.

Optional adapters for control_msgs actions (FollowJointTrajectory, ParallelGripperCommand) are
built only where control_msgs is installed; ``control_msgs_available()`` says why not otherwise.
"""
from __future__ import annotations

import collections
import threading
import time
from typing import Callable

import numpy as np
from builtin_interfaces.msg import Duration
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg
from trajectory_msgs.msg import JointTrajectoryPoint

from .config import ExecutorConfig
from .motion import Cancelled, MotionError
from .trajectory import ExecutionWatch, PlannedTrajectory, plan_stop

TRAJECTORY_TOPIC = "/scaled_joint_trajectory_controller/joint_trajectory"
GRIPPER_TOPIC = "/onrobot/finger_width_controller/commands"
JOINT_STATES_TOPIC = "/joint_states"
GRIPPER_STATES_TOPIC = "/onrobot/joint_states"


def control_msgs_available() -> tuple[bool, str]:
    """(True, "") when control_msgs imports; else (False, what to install)."""
    try:
        import control_msgs.action  # noqa: F401
    except ImportError as error:
        return False, (f"control_msgs is not installed ({error}); the FollowJointTrajectory / ParallelGripperCommand "
                       "adapters need it (apt install ros-jazzy-control-msgs on the robot PC); the topic "
                       "interface is used instead")
    return True, ""


def to_msg(trajectory: PlannedTrajectory) -> JointTrajectoryMsg:
    """Library trajectory -> trajectory_msgs/JointTrajectory (header stamp 0 = start on receipt,
    the first sample dropped because the controller starts from the measured state)."""
    msg = JointTrajectoryMsg()
    msg.joint_names = list(trajectory.joint_names)
    for k in range(1, len(trajectory.times_s)):
        point = JointTrajectoryPoint()
        point.positions = trajectory.positions_rad[k].tolist()
        point.velocities = trajectory.velocities_rad_s[k].tolist()
        point.accelerations = trajectory.accelerations_rad_s2[k].tolist()
        sec, nanosec = divmod(int(round(float(trajectory.times_s[k]) * 1e9)), 1_000_000_000)
        point.time_from_start = Duration(sec=sec, nanosec=nanosec)
        msg.points.append(point)
    return msg


def finger_width(msg: JointState) -> float | None:
    """Finger opening (m) from an /onrobot/joint_states message: a joint named like ``*width*``,
    else the sum of two finger joints, else the first position."""
    if not msg.position:
        return None
    for name, value in zip(msg.name, msg.position):
        if "width" in name:
            return float(value)
    if len(msg.position) == 2:
        return float(msg.position[0] + msg.position[1])
    return float(msg.position[0])


class RosTopicBackend:
    """Publishes trajectories and gripper widths, watches /joint_states and /onrobot/joint_states.

    ``now_s()`` is the node clock (sim time under use_sim_time); a wall-clock guard of
    ``wall_timeout_factor`` x the trajectory time (+ 10 s) ends a wait whose clock has stopped.
    """

    def __init__(self, node, config: ExecutorConfig, callback_group, on_trajectory_msg: Callable | None = None):
        self.node = node
        self.config = config
        self._lock = threading.Lock()
        self._joints: np.ndarray | None = None
        self._velocities = np.zeros(6)
        self._joints_time_s = 0.0
        self._width: float | None = None
        # (header stamp s, width m) since the last gripper command, bounded.
        self._width_history: collections.deque = collections.deque(maxlen=500)
        self.trajectory_pub = node.create_publisher(JointTrajectoryMsg, TRAJECTORY_TOPIC, 10)
        self.gripper_pub = node.create_publisher(Float64MultiArray, GRIPPER_TOPIC, 10)
        node.create_subscription(JointState, JOINT_STATES_TOPIC, self.joint_states_callback, 50,
                                 callback_group=callback_group)
        node.create_subscription(JointState, GRIPPER_STATES_TOPIC, self.gripper_states_callback, 50,
                                 callback_group=callback_group)

    def now_s(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def joint_states_callback(self, msg: JointState) -> None:
        names = list(msg.name)
        try:
            q = np.array([msg.position[names.index(n)] for n in self.config.joint_names])
        except ValueError:
            return
        try:
            qd = np.array([msg.velocity[names.index(n)] for n in self.config.joint_names])
        except (ValueError, IndexError):
            qd = np.zeros(len(q))
        with self._lock:
            self._joints, self._velocities, self._joints_time_s = q, qd, self.now_s()

    def gripper_states_callback(self, msg: JointState) -> None:
        width = finger_width(msg)
        if width is not None:
            stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            with self._lock:
                self._width = width
                self._width_history.append((stamp, width))

    def has_state(self) -> bool:
        with self._lock:
            return self._joints is not None

    def joint_positions(self) -> np.ndarray:
        with self._lock:
            if self._joints is None:
                raise MotionError(f"no {JOINT_STATES_TOPIC} received yet; is the robot driver (or sim_node) running?")
            return self._joints.copy()

    def _stop(self) -> None:
        """Replace the running trajectory by a jerk-limited braking one from the measured state."""
        q = self.joint_positions()
        with self._lock:
            qd = self._velocities.copy()
        self.trajectory_pub.publish(to_msg(plan_stop(q, qd, self.config.limits, self.config.joint_names,
                                                     self.config.sample_period_s)))

    def execute(self, trajectory: PlannedTrajectory, should_stop: Callable[[], bool]) -> None:
        self.trajectory_pub.publish(to_msg(trajectory))
        watch = ExecutionWatch(trajectory, self.now_s(), self.config.goal_tolerance_rad,
                               self.config.goal_time_tolerance_s)
        wall_deadline = time.monotonic() + 3.0 * (trajectory.duration_s + self.config.goal_time_tolerance_s) + 10.0
        while True:
            if should_stop():
                self._stop()
                raise Cancelled(f"cancelled during {trajectory.label}; arm stopped")
            with self._lock:
                q = None if self._joints is None else self._joints.copy()
            status = watch.update(self.now_s(), q)
            if status.state == "succeeded":
                return
            if status.state == "aborted" or time.monotonic() > wall_deadline:
                self._stop()
                raise MotionError(status.reason or f"{trajectory.label}: the clock stopped (no /clock?) before the "
                                                    "motion ended; arm stopped")
            time.sleep(0.004)

    def command_gripper(self, width_m: float, should_stop: Callable[[], bool]) -> float:
        """Publish the width, then wait (in the gripper's own state stamps, so a slow simulator is
        no problem) until the width is at the target or has stalled on an object for 0.15 s."""
        with self._lock:
            self._width_history.clear()
        self.gripper_pub.publish(Float64MultiArray(data=[float(width_m)]))
        wall_deadline = time.monotonic() + self.config.gripper_timeout_s * 3.0 + 5.0
        while time.monotonic() < wall_deadline:
            if should_stop():
                raise Cancelled("cancelled while the gripper moved")
            with self._lock:
                history = list(self._width_history)
            if history:
                first_stamp, latest_stamp, latest = history[0][0], history[-1][0], history[-1][1]
                if abs(latest - width_m) < 1e-3:
                    return latest
                recent = [w for t, w in history if t >= latest_stamp - 0.15]
                if latest_stamp - first_stamp >= 0.3 and max(recent) - min(recent) < 5e-4:
                    return latest
                if latest_stamp - first_stamp >= self.config.gripper_timeout_s:
                    return latest
            time.sleep(0.01)
        if self._width is None:
            raise MotionError(f"no {GRIPPER_STATES_TOPIC} received; is the gripper driver running?")
        return float(self._width)

    def gripper_width(self) -> float:
        with self._lock:
            if self._width is None:
                raise MotionError(f"no {GRIPPER_STATES_TOPIC} received; is the gripper driver running?")
            return float(self._width)


class ControlMsgsBackend(RosTopicBackend):
    """The same backend over the drivers' actions: the UR driver's FollowJointTrajectory
    (``/scaled_joint_trajectory_controller/follow_joint_trajectory``) and the OnRobot driver's
    ParallelGripperCommand (``/onrobot/gripper_action``). Needs control_msgs; raises RuntimeError
    saying so where it is not installed (as here: it is not on PyPI)."""

    def __init__(self, node, config: ExecutorConfig, callback_group,
                 trajectory_action: str = "/scaled_joint_trajectory_controller/follow_joint_trajectory",
                 gripper_action: str = "/onrobot/gripper_action"):
        ok, why = control_msgs_available()
        if not ok:
            raise RuntimeError(why)
        from control_msgs.action import FollowJointTrajectory, ParallelGripperCommand
        from .ros_action_client import LockedActionClient

        super().__init__(node, config, callback_group)
        self._follow_type, self._gripper_type = FollowJointTrajectory, ParallelGripperCommand
        self._follow = LockedActionClient(node, FollowJointTrajectory, trajectory_action, callback_group=callback_group)
        self._gripper = LockedActionClient(node, ParallelGripperCommand, gripper_action, callback_group=callback_group)

    def _wait(self, future, timeout_s: float, should_stop: Callable[[], bool]):
        deadline = time.monotonic() + timeout_s
        while not future.done():
            if should_stop() or time.monotonic() > deadline:
                return None
            time.sleep(0.005)
        return future.result()

    def execute(self, trajectory: PlannedTrajectory, should_stop: Callable[[], bool]) -> None:
        if not self._follow.wait_for_server(timeout_sec=2.0):
            raise MotionError("FollowJointTrajectory server not found; is the UR driver running?")
        goal = self._follow_type.Goal(trajectory=to_msg(trajectory))
        handle = self._wait(self._follow.send_goal_async(goal), 5.0, should_stop)
        if handle is None or not handle.accepted:
            raise MotionError(f"the driver did not accept the {trajectory.label} trajectory")
        limit = 3.0 * (trajectory.duration_s + self.config.goal_time_tolerance_s) + 10.0
        result = self._wait(handle.get_result_async(), limit, should_stop)
        if result is None:
            handle.cancel_goal_async()
            if should_stop():
                raise Cancelled(f"cancelled during {trajectory.label}; driver goal cancelled")
            raise MotionError(f"{trajectory.label}: no result from the driver within {limit:.0f} s")
        if result.result.error_code != 0:
            raise MotionError(f"{trajectory.label}: driver error {result.result.error_code}: {result.result.error_string}")

    def command_gripper(self, width_m: float, should_stop: Callable[[], bool]) -> float:
        if not self._gripper.wait_for_server(timeout_sec=2.0):
            raise MotionError("ParallelGripperCommand server not found; is the OnRobot driver running?")
        goal = self._gripper_type.Goal()
        goal.command = JointState(name=["finger_width"], position=[float(width_m)])
        handle = self._wait(self._gripper.send_goal_async(goal), 5.0, should_stop)
        if handle is None or not handle.accepted:
            raise MotionError("the gripper driver did not accept the command")
        result = self._wait(handle.get_result_async(), self.config.gripper_timeout_s * 3.0, should_stop)
        if result is None:
            handle.cancel_goal_async()
            raise Cancelled("cancelled while the gripper moved") if should_stop() else MotionError("gripper timed out")
        width = finger_width(result.result.state)
        return float(width if width is not None else self.gripper_width())
