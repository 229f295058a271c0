"""The executor's gripper over either OnRobot driver interface (gripper_interface.py says which
drivers give which): ``finger_width_topic`` publishes the opening on ``gripper_command_topic``;
``parallel_gripper_action`` sends a ParallelGripperCommand goal to ``gripper_action``. Both read
the opening from joint ``gripper_joint`` of ``gripper_state_topic`` and, where set,
``grip_detected`` from ``grip_detected_topic``.

The state subscriptions are best effort: that matches a reliable publisher (the tonydle drivers'
joint_state_broadcaster, sim_node) and a best-effort one (the official driver publishes
``/joint_states`` and its GripperState with SensorDataQoS, which a reliable reader never hears).
"""
from __future__ import annotations

import threading
import time
from typing import Callable

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from .config import ExecutorConfig
from .gripper_interface import PARALLEL_GRIPPER_ACTION, WidthTracker, action_outcome, settled_width
from .motion import Cancelled, MotionError
from vpg_perception.ros_names import in_cell

STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)
# The official driver's GripperState: SensorDataQoS, keep last 1; only the latest matters here.
GRIP_STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5, reliability=ReliabilityPolicy.BEST_EFFORT,
                            durability=DurabilityPolicy.VOLATILE)
# How long the first gripper goal waits for the action server (it may come up in the same launch).
SERVER_WAIT_S = 10.0
# A grip_detected older than this (wall seconds) is unknown.
GRIP_STALE_S = 2.0


class RosGripper:
    """The gripper of a MotionBackend. ``config()`` is the backend's current ExecutorConfig (its
    timeouts change at run time; the names are read once, here); ``check_ready(label)`` raises
    before a command goes to a robot that may not move."""

    def __init__(self, node, config: ExecutorConfig, callback_group, config_now: Callable[[], ExecutorConfig],
                 check_ready: Callable[[str], None], state_node=None):
        self.node, self._config_now, self._check_ready = node, config_now, check_ready
        self.interface = config.gripper_interface
        self.joint = config.gripper_joint
        self.action_name = config.gripper_action
        self._lock = threading.Lock()
        self._tracker = WidthTracker(config.gripper_joint, config.gripper_state_topic)
        self._grip: tuple[bool, float] | None = None
        # The state streams on ``state_node`` when given (the backend's helper thread), else on ``node``.
        states = state_node or node
        states.create_subscription(JointState, in_cell(config.gripper_state_topic), self._state_callback, STATE_QOS,
                                   callback_group=None if state_node else callback_group)
        self.grip_topic = config.grip_detected_topic
        if self.grip_topic:
            try:
                from onrobot_gripper_msgs.msg import GripperState
            except ImportError as error:
                node.get_logger().warning(
                    f"grip_detected_topic {self.grip_topic} is set but onrobot_gripper_msgs is not installed ({error}); "
                    "the grasp check uses the finger width alone (scripts/setup.sh builds it from src/, or install "
                    "the OnRobot driver's)")
                self.grip_topic = ""
            else:
                states.create_subscription(GripperState, in_cell(self.grip_topic), self._grip_callback, GRIP_STATE_QOS,
                                           callback_group=None if state_node else callback_group)
        self._publisher = self._client = self._goal_type = None
        if self.interface == PARALLEL_GRIPPER_ACTION:
            try:
                from control_msgs.action import ParallelGripperCommand
            except ImportError as error:
                raise RuntimeError(f"gripper_interface parallel_gripper_action needs control_msgs ({error}): apt "
                                   "install ros-jazzy-control-msgs on the robot PC, or scripts/setup.sh here") from None
            from .ros_action_client import LockedActionClient
            self._goal_type = ParallelGripperCommand
            self._client = LockedActionClient(node, ParallelGripperCommand, in_cell(self.action_name),
                                              callback_group=callback_group)
            self._server_seen = False
        else:
            self._publisher = node.create_publisher(Float64MultiArray, in_cell(config.gripper_command_topic), 10)
        self.command_topic = config.gripper_command_topic

    def describe(self) -> str:
        target = self.action_name if self._client is not None else self.command_topic
        grip = f", grip_detected from {self.grip_topic}" if self.grip_topic else ""
        return f"{self.interface} ({target}), width joint {self.joint!r} of {self._tracker.topic}{grip}"

    # --- callbacks ---------------------------------------------------------------------------
    def _state_callback(self, msg: JointState) -> None:
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        with self._lock:
            error = self._tracker.update(msg.name, msg.position, stamp, time.monotonic())
        if error is not None:
            self.node.get_logger().error(error, throttle_duration_sec=10.0)

    def _grip_callback(self, msg) -> None:
        with self._lock:
            self._grip = (bool(msg.grip_detected), time.monotonic())

    # --- readings ----------------------------------------------------------------------------
    def width(self) -> float:
        """The measured opening (m); MotionError saying why when it is unknown."""
        now = time.monotonic()
        with self._lock:
            width = self._tracker.width(now)
            if width is None:
                raise MotionError(self._tracker.unknown_reason(now))
            return width

    def grip_detected(self) -> bool | None:
        """The driver's grip_detected, or None where it gives none (or it stopped coming)."""
        with self._lock:
            if self._grip is None or time.monotonic() - self._grip[1] > GRIP_STALE_S:
                return None
            return self._grip[0]

    # --- commands ----------------------------------------------------------------------------
    def command(self, width_m: float, should_stop: Callable[[], bool]) -> float:
        """Move the fingers towards ``width_m`` and wait until they stop; the width they stopped at."""
        self._check_ready("gripper command")
        if self._client is not None:
            return self._command_action(width_m, should_stop)
        return self._command_topic(width_m, should_stop)

    def _command_topic(self, width_m: float, should_stop: Callable[[], bool]) -> float:
        """Publish the width, then wait (in the gripper's own state stamps, so a slow simulator is
        no problem) until the width is at the target or has stalled on an object."""
        timeout_s = self._config_now().gripper_timeout_s
        with self._lock:
            self._tracker.clear_history()
        self._publisher.publish(Float64MultiArray(data=[float(width_m)]))
        wall_deadline = time.monotonic() + timeout_s * 3.0 + 5.0
        while time.monotonic() < wall_deadline:
            if should_stop():
                raise Cancelled("cancelled while the gripper moved")
            with self._lock:
                history = list(self._tracker.history)
            settled = settled_width(history, width_m, timeout_s)
            if settled is not None:
                return settled
            time.sleep(0.01)
        return self.width()

    def _command_action(self, width_m: float, should_stop: Callable[[], bool]) -> float:
        if not self._server_seen:
            if not self._client.wait_for_server(timeout_sec=SERVER_WAIT_S):
                raise MotionError(f"no {self.action_name} server within {SERVER_WAIT_S:g} s: is the OnRobot driver running "
                                  "with its gripper_controller active? (or set gripper_interface: finger_width_topic for "
                                  "the tonydle drivers)")
            self._server_seen = True
        goal = self._goal_type.Goal()
        goal.command = JointState(name=[self.joint], position=[float(width_m)])
        timeout_s = self._config_now().gripper_timeout_s
        handle = self._wait(self._client.send_goal_async(goal), 5.0, should_stop)
        if handle is None:
            raise Cancelled("cancelled before the gripper moved") if should_stop() else MotionError(
                f"{self.action_name} did not answer the goal within 5 s")
        if not handle.accepted:
            raise MotionError(f"{self.action_name} rejected the goal (position [{width_m:.4f}] m, joint {self.joint}): the "
                              "controller is inactive (the realtime controller holds the gripper?) or the goal is "
                              "invalid; the driver's log says which")
        # The official driver reports a stall only after its stall_timeout (2 s by default) past the
        # last movement, on top of the travel.
        response = self._wait(handle.get_result_async(), timeout_s * 3.0 + 5.0, should_stop)
        if response is None:
            handle.cancel_goal_async()
            raise Cancelled("cancelled while the gripper moved") if should_stop() else MotionError(
                f"{self.action_name}: no result within {timeout_s * 3.0 + 5.0:.0f} s; goal cancelled")
        result = response.result
        width, error = action_outcome(int(response.status), bool(result.stalled), result.state.name,
                                      result.state.position, self.joint)
        if error is not None:
            raise MotionError(f"{self.action_name}: {error}")
        return float(width) if width is not None else self.width()

    @staticmethod
    def _wait(future, timeout_s: float, should_stop: Callable[[], bool]):
        """The future's result, or None on ``should_stop()`` or the time-out."""
        deadline = time.monotonic() + timeout_s
        while not future.done():
            if should_stop() or time.monotonic() > deadline:
                return None
            time.sleep(0.005)
        return future.result()
