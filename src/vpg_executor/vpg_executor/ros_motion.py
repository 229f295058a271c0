"""MotionBackend over the driver topics (the UR driver's scaled_joint_trajectory_controller; the
OnRobot gripper over either driver's interface, ros_gripper), for the executor node. Blocking calls
run in an action or loop thread while the node's MultiThreadedExecutor keeps the /joint_states
callbacks flowing.

The wrench of the UR driver's force_torque_sensor_broadcaster (``WRENCH_TOPIC``; sim_node sends
the same) is kept in order of arrival. A guarded motion (``execute(..., guard=...)``) feeds every
sample stamped from its start to the guard, once each and in order, from the waiting thread; when
the guard trips the arm brakes to rest and ``motion.ContactStop`` is raised. The wrench has a
hidden node and executor thread of its own: rclpy's executors take one message per subscription
per wake-up, so in the node's busy executor (the recorder, joint states, /clock) a 125 Hz stream
falls up to its queue's depth behind, and a guard that reads old samples stops late.

``ControlMsgsBackend`` drives the arm over the controller's FollowJointTrajectory action instead
(accept/reject, explicit tolerances, error codes), the default wherever the server exists
(``trajectory_interface: auto``, ``make_trajectory_backend``); it needs control_msgs
(src/control_msgs here), and ``control_msgs_available()`` says why not otherwise.
"""
from __future__ import annotations

import collections
import contextlib
import dataclasses
import threading
import time
from typing import Callable, Iterator

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import WrenchStamped
from rclpy.action import ActionClient
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg
from trajectory_msgs.msg import JointTrajectoryPoint
from vpg_perception.ros_helper_node import HelperNode

from .config import ExecutorConfig
from .force_guard import ForceGuard, is_free
from .gripper_interface import joint_width
from .motion import Cancelled, ContactStop, MotionError
from .robot_ready import REARM_SERVICE, RobotNotReady, ScaledClock
from .ros_gripper import RosGripper
from .ros_tool_contact import ArmedToolContact, ToolContactClient
from .trajectory import ExecutionWatch, PlannedTrajectory, plan_stop
from vpg_perception.ros_names import in_cell

TRAJECTORY_TOPIC = "/scaled_joint_trajectory_controller/joint_trajectory"
SENT_TRAJECTORY_TOPIC = "/vpg/executor_trajectory"
JOINT_STATES_TOPIC = "/joint_states"
WRENCH_TOPIC = "/force_torque_sensor_broadcaster/wrench"
# How long a motion waits for the first joint state after start-up (wall s).
FIRST_JOINT_STATES_WAIT_S = 10.0
# Sensor data QoS: best effort matches a reliable publisher (the UR driver's, sim_node's) and a
# best-effort one. Deep enough for a second of 125 Hz samples should the process stall.
WRENCH_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=125, reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE)
# Wrench samples kept for the motion that waits on them (8 s at 125 Hz; it takes them every 4 ms).
WRENCH_BUFFER = 1000
# A guarded motion that has fed its guard no sample this long (node clock) after its start is
# blind (the sensor stopped, or its stamps lag the node clock: use_sim_time differs): stopped.
WRENCH_SILENCE_S = 1.0
# The one point that replaces a trajectory a protective stop paused is due this long after Play.
HOLD_TIME_S = 0.1
# After a contact stop the braking trajectory has run its course this long after its end (node
# clock), also when the contact keeps the arm from its last sample.
BRAKE_SETTLE_S = 0.1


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


@dataclasses.dataclass(frozen=True)
class WrenchSample:
    """One wrench message: its arrival number, header stamp (s) and (fx, fy, fz, tx, ty, tz)
    (N, N m, tool0 axes)."""

    number: int
    stamp_s: float
    wrench: np.ndarray


def wrench_array(msg: WrenchStamped) -> np.ndarray:
    """(fx, fy, fz, tx, ty, tz) of a WrenchStamped, N and N m in its frame."""
    f, t = msg.wrench.force, msg.wrench.torque
    return np.array([f.x, f.y, f.z, t.x, t.y, t.z], dtype=float)


def finger_width(msg: JointState, joint: str) -> float | None:
    """Finger opening (m): the position of ``joint`` (gripper_joint) in a gripper JointState, or
    None when the message has no such joint; no other joint stands in for it."""
    return joint_width(msg.name, msg.position, joint)


class RosTopicBackend:
    """Publishes trajectories, watches /joint_states; the gripper over the configured driver
    interface (``self.gripper``, ros_gripper.RosGripper).

    ``now_s()`` is the node clock (sim time under use_sim_time); a wall-clock guard of
    ``wall_timeout_factor`` x the trajectory time (+ 10 s) ends a wait whose clock has stopped.
    """

    def __init__(self, node, config: ExecutorConfig, callback_group, on_trajectory_msg: Callable | None = None):
        self.node = node
        self.config = config
        self._lock = threading.Lock()
        self._first_joints = threading.Event()
        self._joints: np.ndarray | None = None
        self._velocities = np.zeros(6)
        self._joints_time_s = 0.0
        self.trajectory_pub = node.create_publisher(JointTrajectoryMsg, in_cell(TRAJECTORY_TOPIC), 10)
        # Every trajectory sent, whichever interface carries it (an action goal is not on any
        # topic), so that a bag and a test see what the arm was told.
        self.sent_pub = node.create_publisher(JointTrajectoryMsg, in_cell(SENT_TRAJECTORY_TOPIC), 10)
        # The fast streams (joints, gripper, wrench, robot status, /clock) go to a hidden helper node
        # (leading underscore: `ros2 node list` shows the node it serves) on a thread of its own:
        # the node's MultiThreadedExecutor keeps the actions, services and the heightmap.
        self._streams = HelperNode(f"_{node.get_name()}_streams", node.context)
        self._stream_node = self._streams.node
        self._stream_node.create_subscription(JointState, in_cell(JOINT_STATES_TOPIC), self.joint_states_callback, 50)
        # The gripper's topics or action, as gripper_interface says (config: gripper_*).
        self.gripper = RosGripper(node, config, callback_group, lambda: self.config, self.check_ready,
                                  state_node=self._stream_node)
        self._wrench: np.ndarray | None = None
        # Joints measured while the latest wrench read free of contact: where a contact stop goes.
        self._free_q: np.ndarray | None = None
        # WrenchSamples, numbered in arrival order (one thread runs the callback).
        self._wrench_samples: collections.deque = collections.deque(maxlen=WRENCH_BUFFER)
        self._wrench_count = 0
        self._stream_node.create_subscription(WrenchStamped, in_cell(WRENCH_TOPIC), self.wrench_callback, WRENCH_QOS)
        # The safety gate's status topics share that thread: a stop is seen within one callback.
        self.robot = None
        if config.require_robot_ready:
            from .ros_robot_status import RobotStatusMonitor
            self.robot = RobotStatusMonitor(self._stream_node)
        self._streams.carry_clock_of(node)
        self._streams.start()
        self._tool_contact = ToolContactClient(node, callback_group) if config.tool_contact else None

    def close(self) -> None:
        """Stop the streams thread and destroy its node (before the ROS context shuts down)."""
        self._streams.close(timeout_s=1.0)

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
        self._first_joints.set()

    def wrench_callback(self, msg: WrenchStamped) -> None:
        wrench = wrench_array(msg)
        if not np.isfinite(wrench).all():
            self.node.get_logger().error(f"{WRENCH_TOPIC}: non-finite wrench {wrench.tolist()} ignored",
                                         throttle_duration_sec=5.0)
            return
        with self._lock:
            self._wrench = wrench
            if is_free(wrench) and self._joints is not None:
                self._free_q = self._joints.copy()
            self._wrench_count += 1
            self._wrench_samples.append(WrenchSample(self._wrench_count, msg.header.stamp.sec
                                                     + msg.header.stamp.nanosec * 1e-9, wrench))

    def wrench(self) -> np.ndarray | None:
        """The latest wrench (fx, fy, fz, tx, ty, tz), N and N m in tool0 axes; None before any."""
        with self._lock:
            return None if self._wrench is None else self._wrench.copy()

    def check_ready(self, label: str) -> None:
        """Raise RobotNotReady (nothing sent) while the robot may not move or an operator is needed."""
        if self.robot is not None:
            self.robot.check(label)

    def operator_needed(self) -> str | None:
        """Why the executor waits for an operator's /vpg/rearm, or None."""
        return None if self.robot is None else self.robot.latch.reason

    def rearm(self) -> tuple[bool, str]:
        if self.robot is None:
            return True, "nothing to re-arm: require_robot_ready is false"
        return self.robot.rearm()

    def _robot_stopped(self, label: str) -> RobotNotReady | None:
        """The error ending ``label`` when the robot stopped under it (latched), or None."""
        why = None if self.robot is None else self.robot.stop_reason()
        if why is None:
            return None
        if self.robot.status().program_running:
            # A protective or safeguard stop only pauses the program, and on Play the controller
            # would carry on with the interrupted trajectory. It is replaced by a hold where the arm
            # is, so that Play moves nothing (a stopped program has dropped its trajectory itself).
            self._hold_here()
        return RobotNotReady(f"{label} ended: {why}. The driver holds the arm; nothing more is sent until an "
                             f"operator calls {REARM_SERVICE}")

    def _hold_here(self) -> None:
        with self._lock:
            q = None if self._joints is None else self._joints.copy()
        if q is None:
            return
        msg = JointTrajectoryMsg()
        msg.joint_names = list(self.config.joint_names)
        sec, nanosec = divmod(int(round(HOLD_TIME_S * 1e9)), 1_000_000_000)
        msg.points.append(JointTrajectoryPoint(positions=q.tolist(), velocities=[0.0] * len(q),
                                               time_from_start=Duration(sec=sec, nanosec=nanosec)))
        self._send(msg)

    def _publish_topic(self, msg: JointTrajectoryMsg) -> None:
        self.trajectory_pub.publish(msg)
        self.sent_pub.publish(msg)

    def _send(self, msg: JointTrajectoryMsg) -> None:
        """Replace the running trajectory by ``msg`` (a hold or a brake)."""
        self._publish_topic(msg)

    def _scaling(self) -> float | None:
        return None if self.robot is None else self.robot.scaling()

    @contextlib.contextmanager
    def _tool_contact_armed(self, label: str, guard: ForceGuard | None) -> Iterator[ArmedToolContact | None]:
        """The controller's contact stop for a motion that may touch nothing (``tool_contact``),
        disarmed when the motion ends; None where none is wanted."""
        if self._tool_contact is None or guard is None or not guard.tool_contact:
            yield None
            return
        armed = self._tool_contact.arm(label)
        try:
            yield armed
        finally:
            armed.disarm()

    def _watch_motion(self, trajectory: PlannedTrajectory, should_stop: Callable[[], bool],
                      guard: ForceGuard | None, start_s: float, cursor: int,
                      armed: ArmedToolContact | None = None) -> int:
        """One look at a running motion, for either interface: raises Cancelled (arm braked),
        RobotNotReady (the robot stopped), ContactStop (the guard tripped, or the controller's tool
        contact stopped the arm: arm back where it was free) or MotionError (the guard went blind:
        arm braked); else the wrench cursor to go on from."""
        if should_stop():
            self._stop()
            raise Cancelled(f"cancelled during {trajectory.label}; arm stopped")
        stopped = self._robot_stopped(trajectory.label)
        if stopped is not None:
            raise stopped
        tripped, cursor = self._feed(guard, start_s, cursor)
        if tripped or (armed is not None and armed.detected()):
            raise self._brake_on_contact(trajectory, guard, start_s, cursor)
        if self._blind(guard, start_s):
            self._stop()
            raise self._blind_error(trajectory, start_s)
        return cursor

    def _check_wrench(self, trajectory: PlannedTrajectory, guard: ForceGuard | None) -> None:
        """A guard with a limit needs the sensor: refused (MotionError) before anything is sent when
        no wrench ever came and ``require_wrench`` is set."""
        if guard is not None and guard.limit_n is not None and self.config.require_wrench and self.wrench() is None:
            raise MotionError(f"{trajectory.label}: guarded motion refused, no {WRENCH_TOPIC} received yet (is the "
                              "UR driver's force_torque_sensor_broadcaster, or sim_node, running?); nothing was "
                              "sent (require_wrench: true)")

    def _wrench_cursor(self) -> int:
        with self._lock:
            return self._wrench_count

    def _feed(self, guard: ForceGuard | None, start_s: float, cursor: int) -> tuple[bool, int]:
        """Feed ``guard`` the samples after number ``cursor`` stamped at or after ``start_s``, in
        order; (tripped, the last number taken)."""
        if guard is None:
            return False, cursor
        with self._lock:
            fresh = self._wrench_count - cursor
            samples = list(self._wrench_samples)[-fresh:] if fresh > 0 else []
        if fresh > len(samples):
            self.node.get_logger().warning(f"{fresh - len(samples)} {WRENCH_TOPIC} samples went unchecked "
                                           "(the executor fell behind)", throttle_duration_sec=5.0)
        tripped = guard.tripped
        for sample in samples:
            cursor = sample.number
            if sample.stamp_s >= start_s:
                tripped = guard.update(sample.wrench) or tripped
        return tripped, cursor

    def _blind(self, guard: ForceGuard | None, start_s: float) -> bool:
        return (guard is not None and guard.limit_n is not None and self.config.require_wrench
                and guard.samples == 0 and self.now_s() - start_s > WRENCH_SILENCE_S)

    def _blind_error(self, trajectory: PlannedTrajectory, start_s: float) -> MotionError:
        with self._lock:
            latest = self._wrench_samples[-1].stamp_s if self._wrench_samples else None
        seen = "none arrived" if latest is None else f"the latest is stamped {latest:.3f} s"
        return MotionError(f"{trajectory.label}: guarded motion stopped, no {WRENCH_TOPIC} sample stamped after its "
                           f"start ({start_s:.3f} s node time) within {WRENCH_SILENCE_S} s; {seen} (the sensor "
                           "stopped, or its clock is not the node's: check use_sim_time); arm stopped")

    def _hold_free(self) -> None:
        """Replace the running trajectory by one point: the joints last measured free of contact,
        reached ``contact_stop_s`` from now (the arm stops pushing at once; a jerk-limited brake
        from guarded speed took 130 ms and pressed a neighbour with 55-63 N meanwhile)."""
        with self._lock:
            q = self._free_q.copy() if self._free_q is not None else None
        if q is None or (self.robot is not None and self.robot.stop_reason() is not None):
            self._stop()
            return
        msg = JointTrajectoryMsg()
        msg.joint_names = list(self.config.joint_names)
        sec, nanosec = divmod(int(round(self.config.contact_stop_s * 1e9)), 1_000_000_000)
        msg.points.append(JointTrajectoryPoint(positions=q.tolist(), velocities=[0.0] * len(q),
                                               time_from_start=Duration(sec=sec, nanosec=nanosec)))
        self._send(msg)

    def _brake_on_contact(self, trajectory: PlannedTrajectory, guard: ForceGuard, start_s: float,
                          cursor: int) -> ContactStop:
        """Back to the last contact-free joints (``_hold_free``), feeding ``guard`` meanwhile (the
        largest force may come while stopping); the ContactStop to raise."""
        self._hold_free()
        settled_s = self.now_s() + self.config.contact_stop_s + BRAKE_SETTLE_S
        wall_deadline = time.monotonic() + 5.0
        while time.monotonic() < wall_deadline and self.now_s() < settled_s:
            _, cursor = self._feed(guard, start_s, cursor)
            time.sleep(0.004)
        _, cursor = self._feed(guard, start_s, cursor)
        by = (f"{guard.filtered_n:.1f} N > {guard.limit_n:.1f} N" if guard.tripped
              else "the controller's tool contact stopped the arm")
        return ContactStop(f"{trajectory.label} stopped on contact: {by} (largest {guard.max_force_n:.1f} N); arm back "
                           "where it was free", guard)

    def has_state(self) -> bool:
        with self._lock:
            return self._joints is not None

    def joint_positions(self) -> np.ndarray:
        # A goal may come as soon as the services are discovered, before this node has matched the
        # driver's joint states (a few seconds through a discovery server): wait for the first.
        if not self._first_joints.wait(timeout=FIRST_JOINT_STATES_WAIT_S):
            raise MotionError(f"no {JOINT_STATES_TOPIC} received within {FIRST_JOINT_STATES_WAIT_S:g} s; is the robot "
                              "driver (or sim_node) running?")
        with self._lock:
            return self._joints.copy()

    def _stop(self) -> PlannedTrajectory:
        """Replace the running trajectory by a jerk-limited braking one from the measured state
        (returned; it is sent at once, the arm brakes on its own)."""
        q = self.joint_positions()
        with self._lock:
            qd = self._velocities.copy()
        stop = plan_stop(q, qd, self.config.limits, self.config.joint_names, self.config.sample_period_s)
        # A robot that stopped brakes itself: only the hold that keeps Play from resuming the
        # interrupted trajectory goes to it (``_robot_stopped``).
        if self.robot is None or self.robot.stop_reason() is None:
            self._send(to_msg(stop))
        elif self.robot.status().program_running:
            self._hold_here()
        return stop

    def execute(self, trajectory: PlannedTrajectory, should_stop: Callable[[], bool],
                guard: ForceGuard | None = None) -> None:
        self.check_ready(trajectory.label)
        self._check_wrench(trajectory, guard)
        with self._tool_contact_armed(trajectory.label, guard) as armed:
            self._follow_topic(trajectory, should_stop, guard, armed)

    def _follow_topic(self, trajectory: PlannedTrajectory, should_stop: Callable[[], bool],
                      guard: ForceGuard | None, armed: ArmedToolContact | None) -> None:
        cursor = self._wrench_cursor()
        start_s = self.now_s()
        self._publish_topic(to_msg(trajectory))
        # Deadlines in trajectory time, which the scaled controller advances by the speed scaling:
        # a slow slider or a pause does not time a motion out (nor the wall-clock guard).
        scaled, scaled_wall = ScaledClock(start_s), ScaledClock(time.monotonic())
        watch = ExecutionWatch(trajectory, 0.0, self.config.goal_tolerance_rad, self.config.goal_time_tolerance_s)
        wall_budget_s = 3.0 * (trajectory.duration_s + self.config.goal_time_tolerance_s) + 10.0
        while True:
            cursor = self._watch_motion(trajectory, should_stop, guard, start_s, cursor, armed)
            with self._lock:
                q = None if self._joints is None else self._joints.copy()
            scaling = self._scaling()
            status = watch.update(scaled.advance(self.now_s(), scaling), q)
            if status.state == "succeeded":
                return
            if status.state == "aborted" or scaled_wall.advance(time.monotonic(), scaling) > wall_budget_s:
                self._stop()
                raise MotionError(status.reason or f"{trajectory.label}: the clock stopped (no /clock?) before the "
                                                    "motion ended; arm stopped")
            time.sleep(0.004)

    def command_gripper(self, width_m: float, should_stop: Callable[[], bool]) -> float:
        """Move the fingers towards ``width_m`` (topic or action, as configured) and wait until they
        stop; the width they stopped at (m)."""
        return self.gripper.command(width_m, should_stop)

    def gripper_width(self) -> float:
        """The opening (m) from joint gripper_joint; MotionError saying why while it is unknown."""
        return self.gripper.width()

    def grip_detected(self) -> bool | None:
        """The driver's grip_detected (grip_detected_topic), or None where there is none."""
        return self.gripper.grip_detected()


# --- FollowJointTrajectory ------------------------------------------------------------------------

TRAJECTORY_ACTION = "/scaled_joint_trajectory_controller/follow_joint_trajectory"
TRAJECTORY_INTERFACES = ("auto", "follow_joint_trajectory", "topic")
# How long ``auto`` looks for the action at start: the driver (or sim_node) may come up in the same
# launch, and sim_node offers it only once its cell is built (2-6 s on a loaded 2-core machine).
AUTO_SERVER_WAIT_S = 10.0
# ``follow_joint_trajectory`` (forced) waits longer before it gives up: the cell cannot run without it.
FORCED_SERVER_WAIT_S = 30.0
# control_msgs/action/FollowJointTrajectory Result codes (a test checks them against control_msgs,
# which may be missing where only the topic is used).
FJT_SUCCESSFUL, FJT_INVALID_GOAL, FJT_INVALID_JOINTS, FJT_OLD_HEADER_TIMESTAMP = 0, -1, -2, -3
FJT_PATH_TOLERANCE_VIOLATED, FJT_GOAL_TOLERANCE_VIOLATED = -4, -5
# A deactivated controller aborts its goal (INVALID_GOAL) as it sees the program stop; the status
# topics that say so may reach the executor a moment later. Wall seconds waited for them.
STOP_REPORT_WAIT_S = 1.0
# A goal with no result this long (scaled node time) past its end + goal_time_tolerance_s is given
# up: the controller itself aborts at goal_time_tolerance_s, so this is only for a lost result.
RESULT_MARGIN_S = 5.0
# rclpy's action status codes (action_msgs/GoalStatus), named here to keep this import-light.
_STATUS_SUCCEEDED, _STATUS_CANCELED, _STATUS_ABORTED = 4, 5, 6


def choose_trajectory_interface(requested: str, control_msgs_ok: tuple[bool, str],
                                server_found: Callable[[float], bool]) -> tuple[str, str | None]:
    """The arm interface to use and, when ``auto`` falls back to the topic, the warning to log.

    ``requested``: ``auto`` (the action when ``server_found(AUTO_SERVER_WAIT_S)``, else the topic),
    ``follow_joint_trajectory`` (the action or ValueError) or ``topic``. ``server_found(timeout)``
    waits up to ``timeout`` s for the action server."""
    if requested not in TRAJECTORY_INTERFACES:
        raise ValueError(f"trajectory_interface must be one of {', '.join(TRAJECTORY_INTERFACES)}, got {requested!r}")
    if requested == "topic":
        return "topic", None
    ok, why = control_msgs_ok
    if not ok:
        if requested == "auto":
            return "topic", f"trajectory_interface auto: {why}"
        raise ValueError(f"trajectory_interface follow_joint_trajectory: {why}")
    wait_s = AUTO_SERVER_WAIT_S if requested == "auto" else FORCED_SERVER_WAIT_S
    if server_found(wait_s):
        return "follow_joint_trajectory", None
    if requested == "auto":
        return "topic", (f"trajectory_interface auto: no {TRAJECTORY_ACTION} server within {wait_s:g} s; using the "
                         f"topic {TRAJECTORY_TOPIC}, which has no accept/reject, no tolerances and no error codes "
                         "(start the UR driver first, or set trajectory_interface: topic to silence this)")
    raise ValueError(f"trajectory_interface follow_joint_trajectory: no {TRAJECTORY_ACTION} server within {wait_s:g} s; "
                     "is the UR driver running with its scaled_joint_trajectory_controller loaded? (or set "
                     "trajectory_interface: auto or topic)")


def make_trajectory_backend(node, config: ExecutorConfig, callback_group, requested: str):
    """The backend for ``requested`` (see ``choose_trajectory_interface``): (backend, warning or None).
    Raises ValueError when the interface cannot be had."""
    def server_found(timeout_s: float) -> bool:
        from control_msgs.action import FollowJointTrajectory
        probe = ActionClient(node, FollowJointTrajectory, in_cell(TRAJECTORY_ACTION))
        try:
            return probe.wait_for_server(timeout_sec=timeout_s)
        finally:
            probe.destroy()

    choice, warning = choose_trajectory_interface(requested, control_msgs_available(), server_found)
    if choice == "follow_joint_trajectory":
        return ControlMsgsBackend(node, config, callback_group), warning
    return RosTopicBackend(node, config, callback_group), warning


def describe_result(label: str, code: int, error_string: str, config: ExecutorConfig) -> str:
    """A MotionError message for a FollowJointTrajectory result that was not a success."""
    said = f" (the controller: {error_string!r})" if error_string else ""
    if code == FJT_PATH_TOLERANCE_VIOLATED:
        return (f"{label}: the controller aborted it, PATH_TOLERANCE_VIOLATED: a joint left the planned path by more "
                f"than path_tolerance_rad = {config.path_tolerance_rad} rad (the arm was blocked, collided or is "
                f"overloaded){said}; the controller holds the arm where it is")
    if code == FJT_GOAL_TOLERANCE_VIOLATED:
        return (f"{label}: the controller aborted it, GOAL_TOLERANCE_VIOLATED: the arm was not within "
                f"goal_tolerance_rad = {config.goal_tolerance_rad} rad of the goal goal_time_tolerance_s = "
                f"{config.goal_time_tolerance_s} s after the trajectory's end (blocked?){said}; the arm holds")
    if code == FJT_INVALID_JOINTS:
        return (f"{label}: the controller refused it, INVALID_JOINTS: its joints are not joint_names "
                f"{list(config.joint_names)}{said}; fix joint_names in the cell config")
    if code == FJT_OLD_HEADER_TIMESTAMP:
        return (f"{label}: the controller refused it, OLD_HEADER_TIMESTAMP: the trajectory ends in the past by the "
                f"driver's clock{said}; check use_sim_time and the clocks")
    if code == FJT_INVALID_GOAL:
        return (f"{label}: the controller aborted it, INVALID_GOAL{said} (another client's goal preempted it, or the "
                "controller was deactivated); the arm holds")
    return f"{label}: the controller ended it with error code {code}{said}"


class ControlMsgsBackend(RosTopicBackend):
    """The same backend over the UR driver's FollowJointTrajectory (``TRAJECTORY_ACTION``), with
    explicit path and goal tolerances, so that the controller itself aborts a blocked arm and
    reports why; the gripper as in RosTopicBackend (gripper_interface). Holds and brakes are goals too, each preempting
    the one before; a stop of the robot cancels the running goal (the controller holds the arm,
    and Play does not resume it), and nothing else is sent. Needs control_msgs; raises
    RuntimeError saying so where it is not installed."""

    def __init__(self, node, config: ExecutorConfig, callback_group,
                 trajectory_action: str = TRAJECTORY_ACTION):
        ok, why = control_msgs_available()
        if not ok:
            raise RuntimeError(why)
        from control_msgs.action import FollowJointTrajectory
        from control_msgs.msg import JointTolerance
        from .ros_action_client import LockedActionClient

        super().__init__(node, config, callback_group)
        self._follow_type, self._tolerance_type = FollowJointTrajectory, JointTolerance
        self._trajectory_action = trajectory_action
        self._follow = LockedActionClient(node, FollowJointTrajectory, in_cell(trajectory_action), callback_group=callback_group)
        self._goal_lock = threading.Lock()
        # The send future of the latest goal (a motion, a hold or a brake): what a stop cancels.
        self._latest = None

    def _goal(self, msg: JointTrajectoryMsg):
        # Explicit tolerances for every joint: the driver's defaults (goal_time 0) would wait for ever.
        tolerance = self._tolerance_type
        names = list(self.config.joint_names)
        sec, nanosec = divmod(int(round(self.config.goal_time_tolerance_s * 1e9)), 1_000_000_000)
        return self._follow_type.Goal(
            trajectory=msg,
            path_tolerance=[tolerance(name=n, position=float(self.config.path_tolerance_rad)) for n in names],
            goal_tolerance=[tolerance(name=n, position=float(self.config.goal_tolerance_rad)) for n in names],
            goal_time_tolerance=Duration(sec=sec, nanosec=nanosec))

    def _send_goal(self, msg: JointTrajectoryMsg):
        future = self._follow.send_goal_async(self._goal(msg))
        self.sent_pub.publish(msg)
        with self._goal_lock:
            self._latest = future
        return future

    def _send(self, msg: JointTrajectoryMsg) -> None:
        # A hold or brake goal preempts the running goal in the controller (no gap between them).
        self._send_goal(msg)

    def _hold_here(self) -> None:
        """The robot stopped: cancel the running goal, so that the controller holds the arm and Play
        does not resume it. No trajectory goes to the stopped robot."""
        with self._goal_lock:
            future = self._latest
        if future is None:
            return

        def cancel(done) -> None:
            handle = done.result()
            if handle is not None and handle.accepted:
                handle.cancel_goal_async()
        if future.done():
            cancel(future)
        else:
            future.add_done_callback(cancel)

    def _wait_stop(self, label: str) -> RobotNotReady | None:
        deadline = time.monotonic() + STOP_REPORT_WAIT_S
        while True:
            stopped = self._robot_stopped(label)
            if stopped is not None or time.monotonic() > deadline:
                return stopped
            time.sleep(0.01)

    def execute(self, trajectory: PlannedTrajectory, should_stop: Callable[[], bool],
                guard: ForceGuard | None = None) -> None:
        self.check_ready(trajectory.label)
        self._check_wrench(trajectory, guard)
        if not self._follow.server_is_ready():
            raise MotionError(f"{trajectory.label}: {self._trajectory_action} is not offered (did the UR driver stop, "
                              "or is its scaled_joint_trajectory_controller unloaded?); nothing was sent")
        with self._tool_contact_armed(trajectory.label, guard) as armed:
            self._follow_goal(trajectory, should_stop, guard, armed)

    def _follow_goal(self, trajectory: PlannedTrajectory, should_stop: Callable[[], bool],
                     guard: ForceGuard | None, armed: ArmedToolContact | None) -> None:
        cursor = self._wrench_cursor()
        start_s = self.now_s()
        sent = self._send_goal(to_msg(trajectory))
        # Deadlines in trajectory time, as in RosTopicBackend: a slow slider or a pause times nothing out.
        scaled, scaled_wall = ScaledClock(start_s), ScaledClock(time.monotonic())
        budget_s = trajectory.duration_s + self.config.goal_time_tolerance_s + RESULT_MARGIN_S
        wall_budget_s = 3.0 * (trajectory.duration_s + self.config.goal_time_tolerance_s) + 10.0
        result = None
        while True:
            cursor = self._watch_motion(trajectory, should_stop, guard, start_s, cursor, armed)
            if result is None and sent.done():
                handle = sent.result()
                if not handle.accepted:
                    raise self._wait_stop(trajectory.label) or MotionError(
                        f"{trajectory.label}: {self._trajectory_action} rejected the goal: the controller is not active "
                        "(External Control program not running?) or the trajectory is invalid (joint names, a "
                        "non-zero final velocity, a stamp in the past: the driver's log says which); nothing moved")
                result = handle.get_result_async()
            if result is not None and result.done():
                self._check_result(trajectory.label, result.result())
                return
            scaling = self._scaling()
            if (scaled.advance(self.now_s(), scaling) > budget_s
                    or scaled_wall.advance(time.monotonic(), scaling) > wall_budget_s):
                self._stop()
                raise MotionError(f"{trajectory.label}: no result from {self._trajectory_action} within "
                                  f"{budget_s:.1f} s of trajectory time (is /clock running?); arm stopped")
            time.sleep(0.004)

    def _check_result(self, label: str, response) -> None:
        if response.status == _STATUS_SUCCEEDED:
            return
        code, text = int(response.result.error_code), str(response.result.error_string)
        # A deactivation (the program stopped) aborts with INVALID_GOAL before the status topics tell.
        stopped = self._wait_stop(label) if code == FJT_INVALID_GOAL else self._robot_stopped(label)
        if stopped is not None:
            raise stopped
        if response.status == _STATUS_CANCELED:
            raise MotionError(f"{label}: the goal was cancelled outside the executor (another client?); the arm holds")
        raise MotionError(describe_result(label, code, text, self.config))
