"""sim_node: the PyBullet cell behind the real drivers' topics (UR driver, RG2 driver, realsense-ros).

Only the main thread touches the cell: it steps physics (SimRunner) and runs the commands that the
subscriptions and /sim/reset (executor thread) queue for it. Camera frames render in a child process
(CameraStream), so a render never holds up physics. Every stamp is simulated time, also on /clock;
with ``stamp_clock: wall`` (the real cell's stand-in, config/graphs/real_standin.yaml) every stamp is
the node clock at publication instead, as the real drivers stamp, and there is no /clock.

/sim/reset checks the whole request in the executor thread first (``SimCell.plan_scene``: object
count up to ``max_objects``, seed, the test-case file under the test-case roots, read and checked
line by line); a refusal answers at once and the scene stays as it was. Only a good request goes
to the main thread, and the answer comes within ``reset_timeout_s``.

Contact: at ``wrench_rate_hz`` of simulated time (the UR controller's 125 Hz) the wrench on the
robot goes out on /force_torque_sensor_broadcaster/wrench as the UR driver's broadcaster sends it
(geometry_msgs/WrenchStamped in ``tool0``, reliable, keep last 10: ros2_control's
SystemDefaultsQoS), and the ground-truth contact list on /sim/contacts (reliable, keep last 100, so
a recorder misses none). Each is computed only while someone subscribes to it.

UR driver stand-in (docs/ur_driver_standin.md; ROS side in ur_driver_standin, the state machine in
ur_driver_state, names, types and QoS in vpg_perception.ur_driver_interface): the io_and_status_controller
topics robot_program_running, robot_mode and safety_mode (latched, on change), the speed scaling in
percent at ``clock_rate_hz`` (the broadcaster's 100 Hz), trajectory time scaled by it, topic trajectories
dropped while the program is not running, the dashboard_client Trigger services, and a protective stop
when the contact force passes ``protective_stop_force_n``. Test hooks, settable at run time:
``speed_slider_percent``, ``safety_mode`` and ``robot_mode`` (commands, as from the pendant or a
safeguard; the state itself is on the topics). The controller's FollowJointTrajectory action
(``/scaled_joint_trajectory_controller/follow_joint_trajectory``: accept/reject, tolerances, error
codes) runs on a node of its own in this process (follow_joint_trajectory_server); the topic stays.

Shutdown (SIGINT, SIGTERM): the loop stops, then the camera thread, then the executor, and only then
is the ROS context shut down, so nothing publishes on a dead context.
"""
from __future__ import annotations

import pathlib
import queue
import signal
import threading
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from vpg_interfaces.msg import ContactState, SceneState
from vpg_interfaces.srv import ResetScene
from vpg_perception.calibration_target import target_from_parameters
from vpg_perception.cell_config import CellConfig
from vpg_sim_bridge import ros_messages as conv
from vpg_sim_bridge.camera import oblique_camera_pose
from vpg_sim_bridge.camera_stream import CameraStream
from vpg_sim_bridge.cell import SimCell, TrajectoryRejected
from vpg_sim_bridge.contacts import force_magnitude
from vpg_sim_bridge.follow_joint_trajectory_server import FollowJointTrajectoryServer
from vpg_sim_bridge.gripper_standin_ros import GripperDriverStandIn
from vpg_sim_bridge.node_params import NODE_DEFAULTS, TEST_CASE_ROOTS, TRUE_CAMERA_POSE, shared_defaults
from vpg_sim_bridge.scenes import ScenePlan
from vpg_sim_bridge.sim_runner import RunnerSettings, SimRunner
from vpg_sim_bridge.test_cases import shipped_test_case_roots
from vpg_sim_bridge.tool_contact_standin import ToolContactStandIn
from vpg_sim_bridge.trajectory_follower import make_trajectory
from vpg_sim_bridge.ur_driver_standin import PARAMETERS as STANDIN_PARAMETERS, UrDriverStandIn
from vpg_perception.ros_names import in_cell

STANDIN_RUNTIME = {name for name, (_, _, runtime) in STANDIN_PARAMETERS.items() if runtime}

WRENCH_TOPIC = "/force_torque_sensor_broadcaster/wrench"
CONTACTS_TOPIC = "/sim/contacts"
# As the UR driver's force_torque_sensor_broadcaster (ros2_control, rclcpp::SystemDefaultsQoS):
# reliable, volatile, keep last 10; a best-effort subscriber (the executor's) matches it too.
WRENCH_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
# Ground truth for checks after the fact: deep enough that a recorder that falls behind loses none.
CONTACTS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
# sim_node's own parameters beyond NODE_DEFAULTS (config/sim_cell.yaml's sim_node section): the UR
# driver stand-in's are in ur_driver_standin.PARAMETERS.
# "sim": stamps in simulated time, published on /clock (the sim cell, use_sim_time true). "wall": the
# node clock (use_sim_time false: the system clock) at publication and no /clock, as the UR, OnRobot
# and RealSense drivers stamp, so nodes on real_cell.yaml take sim_node for the real cell; then
# real_time_factor must stay 1, so that trajectory time keeps pace with the stamps. Physics and the
# rates stay in simulated time either way.
STAMP_CLOCK = "stamp_clock"
STAMP_CLOCKS = ("sim", "wall")


class QueuedReset:
    """A checked scene plan waiting for the main thread, and the answer its caller gets in time.

    The main thread calls ``run``; the service thread calls ``wait``, which drops the build if the
    main thread has not started it by the deadline (so a late build never changes the scene after
    its caller was told it did not), then ``answer``.
    """

    def __init__(self, plan: ScenePlan, build_scene):
        self.plan = plan
        self._build_scene = build_scene
        self._done = threading.Event()
        self._lock = threading.Lock()
        self._started = self._dropped = False
        self.count: int | None = None
        self.error: Exception | None = None

    def run(self) -> None:
        with self._lock:
            if self._dropped:
                return
            self._started = True
        try:
            self.count = self._build_scene(self.plan)
        except (OSError, ValueError) as error:
            self.error = error
        finally:
            self._done.set()

    def wait(self, timeout_s: float, stopping: threading.Event) -> None:
        deadline = time.monotonic() + timeout_s
        # Short waits: a shutdown must not hold this callback (and the executor) until the deadline.
        while not self._done.wait(0.1) and not stopping.is_set() and time.monotonic() < deadline:
            pass
        with self._lock:
            self._dropped = not self._done.is_set() and not self._started

    def answer(self, timeout_s: float, stopping: bool) -> tuple[bool, str, int | None]:
        """(success, message, objects in the workspace or None = the scene the caller already had)."""
        if self.count is not None:
            return True, self.plan.description, self.count
        if self.error is not None:
            return False, f"reset failed: {self.error}", None
        if self._dropped:
            return False, ("sim_node is shutting down; the scene is unchanged" if stopping else
                           f"reset not started within reset_timeout_s = {timeout_s:g} s (the cell was busy); "
                           "the scene is unchanged"), None
        return False, (f"reset still running after reset_timeout_s = {timeout_s:g} s; the scene becomes "
                       f"{self.plan.description} when it ends (see /sim/scene_state)"), None


class SimNode(Node):
    def __init__(self):
        super().__init__("sim_node")
        shared = {name: self.declare_parameter(name, default).value for name, default in shared_defaults().items()}
        value = {name: self.declare_parameter(name, default).value
                 for name, default in NODE_DEFAULTS.items()}
        if value["camera_view"] == "oblique":
            shared["camera_pose"] = oblique_camera_pose()
        elif value["camera_view"] != "config":
            raise ValueError(f"camera_view must be 'config' or 'oblique', got {value['camera_view']!r}")
        true_pose = self.declare_parameter(TRUE_CAMERA_POSE, Parameter.Type.DOUBLE_ARRAY).value
        stamp_clock = self.declare_parameter(STAMP_CLOCK, "sim").value
        if stamp_clock not in STAMP_CLOCKS:
            raise ValueError(f"{STAMP_CLOCK} must be 'sim' or 'wall', got {stamp_clock!r}")
        self.wall_stamps = stamp_clock == "wall"
        if self.wall_stamps and self.get_parameter("use_sim_time").value:
            raise ValueError(f"{STAMP_CLOCK}: wall stamps with the node clock, which use_sim_time: true makes the "
                             "/clock nobody publishes then; set use_sim_time: false (real_cell.yaml does) or "
                             f"{STAMP_CLOCK}: sim")
        if self.wall_stamps and float(value["real_time_factor"]) != 1.0:
            raise ValueError(f"{STAMP_CLOCK}: wall needs real_time_factor 1 (got {value['real_time_factor']}): "
                             "trajectory time must keep pace with the wall-clock stamps")
        extra_roots = self.declare_parameter(TEST_CASE_ROOTS, Parameter.Type.STRING_ARRAY).value or []
        self.test_case_roots = shipped_test_case_roots() + [pathlib.Path(r).expanduser().resolve()
                                                            for r in extra_roots if r]
        self.reset_timeout_s = float(value["reset_timeout_s"])
        if not self.reset_timeout_s > 0:
            raise ValueError(f"reset_timeout_s must be > 0, got {value['reset_timeout_s']}")
        self.config = CellConfig.from_parameters(shared, source="sim_node parameters")
        self.cell = SimCell(self.config, time_step_s=value["time_step_s"], shared_params=shared,
                            calibration_target=target_from_parameters(shared) if value["calibration_target"] else None,
                            true_camera_pose=true_pose, max_objects=int(value["max_objects"]))
        self.get_logger().info(f"camera pose (x y z qx qy qz qw): {list(self.cell.camera.pose_xyz_quat)}"
                               + (" (true_camera_pose; perception's camera_pose differs)" if true_pose else "")
                               + (", calibration target on the tool" if value["calibration_target"] else ""))
        self.joint_names = list(self.cell.limits.names)
        self.default_num_objects = int(value["default_num_objects"])
        # The start-up scene is the operator's choice (a read-only parameter): any file, but checked.
        # Written by the main thread only; a refused reset reports it (the scene it left standing).
        self.objects_now = self.cell.reset_scene(self.default_num_objects, value["test_case"] or None, value["seed"])
        self.get_logger().info(f"test-case roots of /sim/reset: {', '.join(map(str, self.test_case_roots))}; "
                               f"at most {self.cell.max_objects} objects")
        self.stopping = threading.Event()
        self.runner = SimRunner(self.cell, RunnerSettings(
            value["real_time_factor"], value["clock_rate_hz"], value["joint_state_rate_hz"],
            value["camera_rate_hz"], value["scene_state_rate_hz"], value["wrench_rate_hz"]))
        self.commands: queue.SimpleQueue = queue.SimpleQueue()
        self.clock_pub = None if self.wall_stamps else self.create_publisher(Clock, "/clock", 10)
        self.joint_pub = self.create_publisher(JointState, "joint_states", 10)
        self.scene_pub = self.create_publisher(SceneState, "sim/scene_state", 10)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.wrench_pub = self.create_publisher(WrenchStamped, in_cell(WRENCH_TOPIC), WRENCH_QOS)
        self.contacts_pub = self.create_publisher(ContactState, in_cell(CONTACTS_TOPIC), CONTACTS_QOS)
        self.camera = CameraStream(self, self.cell.camera, self.cell.render_settings,
                                   bool(value["render_without_subscribers"]), frame_id=shared["camera_frame"])
        self.create_subscription(JointTrajectory, "scaled_joint_trajectory_controller/joint_trajectory",
                                 self.trajectory_callback, 10)
        # The OnRobot driver interfaces that gripper_interface names (gripper_standin).
        self.gripper_driver = GripperDriverStandIn(self, self.cell, self.commands)
        self.create_service(ResetScene, "sim/reset", self.reset_callback)
        self.ur = UrDriverStandIn(self, self.cell)
        self.follow_joint_trajectory = FollowJointTrajectoryServer(self.context, self.cell, self.ur, self.commands,
                                                                   self.get_logger().get_child("follow_joint_trajectory"))
        self.tool_contact = ToolContactStandIn(self.context, self.cell, self.ur, float(value["tool_contact_force_n"]),
                                               self.get_logger().get_child("tool_contact"))
        self.add_on_set_parameters_callback(self.parameters_callback)

    def parameters_callback(self, params) -> SetParametersResult:
        checked = []
        for param in params:
            if param.name == "real_time_factor":
                if isinstance(param.value, bool) or not isinstance(param.value, (int, float)) or param.value < 0:
                    return SetParametersResult(successful=False, reason="real_time_factor must be >= 0 (0 = unlimited)")
                if self.wall_stamps and float(param.value) != 1.0:
                    return SetParametersResult(successful=False, reason=f"real_time_factor stays 1 with {STAMP_CLOCK}: "
                                                                        "wall (the stamps are wall clock)")
                checked.append((param.name, float(param.value)))
            elif param.name in STANDIN_RUNTIME:
                try:
                    checked.append((param.name, self.ur.check_parameter(param.name, param.value)))
                except ValueError as error:
                    return SetParametersResult(successful=False, reason=str(error))
            else:
                return SetParametersResult(successful=False, reason=f"{param.name} is read at start-up only; "
                                                                    "restart sim_node to change it")
        for name, value in checked:
            if name == "real_time_factor":
                self.commands.put(lambda v=value: self.runner.set_real_time_factor(v))
            else:
                self.ur.apply_parameter(name, value)
        return SetParametersResult(successful=True)

    def trajectory_callback(self, msg: JointTrajectory) -> None:
        try:
            times, positions, velocities = conv.trajectory_from_msg(msg, self.joint_names)
        except TrajectoryRejected as error:
            self.get_logger().error(f"trajectory rejected, the arm holds still: {error.reason}")
            return

        def start():
            if not self.ur.trajectory_allowed():
                # The real controller is inactive (controller_stopper) and drops it without a word.
                self.get_logger().info("trajectory dropped: the robot program is not running, so the scaled "
                                       "trajectory controller is inactive (as on the real robot, nothing answers)")
                return
            try:
                # The same trajectory the cell builds, for a FollowJointTrajectory goal that is running.
                followed = make_trajectory(self.cell.joint_positions(), times, positions, self.cell.limits, velocities)
                self.cell.start_trajectory(times, positions, velocities)
            except TrajectoryRejected as error:
                self.get_logger().error(f"trajectory rejected, the arm holds still: {error.reason}")
                return
            self.follow_joint_trajectory.topic_trajectory_started(followed)
        self.commands.put(start)

    def reset_callback(self, request: ResetScene.Request, response: ResetScene.Response) -> ResetScene.Response:
        num = int(request.num_objects) or self.default_num_objects
        try:
            plan = self.cell.plan_scene(num, request.test_case or None, int(request.seed), roots=self.test_case_roots)
        except (OSError, ValueError) as error:
            response.success, response.objects_in_workspace = False, self.objects_now
            response.message = f"reset refused, the scene is unchanged: {error}"
            self.get_logger().warning(response.message)
            return response
        reset = QueuedReset(plan, self.build_scene)
        self.commands.put(reset.run)
        reset.wait(self.reset_timeout_s, self.stopping)
        response.success, response.message, count = reset.answer(self.reset_timeout_s, self.stopping.is_set())
        response.objects_in_workspace = self.objects_now if count is None else count
        if reset.error is not None:
            self.get_logger().error(response.message)
        return response

    def build_scene(self, plan: ScenePlan) -> int:
        """Main thread: the new scene, then pacing from now (the build took wall time, not sim time)."""
        try:
            self.objects_now = self.cell.build_scene(plan)
            return self.objects_now
        finally:
            # The rebuild put the arm home: a running goal's trajectory is gone.
            self.follow_joint_trajectory.abort_active("sim: the scene was reset (/sim/reset), the arm went home")
            self.runner.resync()

    def run(self) -> None:
        """Run queued commands, step and publish until ``stopping`` is set (main thread)."""
        while not self.stopping.is_set() and rclpy.ok():
            while True:
                try:
                    self.commands.get_nowait()()
                except queue.Empty:
                    break
            self.ur.sync()
            due = self.runner.tick()
            self.follow_joint_trajectory.update()
            stamp = self.get_clock().now().to_msg() if self.wall_stamps else conv.sim_time_msg(self.cell.sim_time_s)
            if due.clock:
                if self.clock_pub is not None:
                    self.clock_pub.publish(Clock(clock=stamp))
                self.ur.publish_speed_scaling()
            if due.joint_states:
                self.joint_pub.publish(conv.joint_state(stamp, self.joint_names, self.cell.joint_positions(),
                                                        self.cell.joint_velocities()))
                self.gripper_driver.publish(stamp)
            if due.scene_state:
                states = self.cell.object_states()
                self.objects_now = sum(s.in_workspace for s in states)
                self.scene_pub.publish(conv.scene_state(stamp, states, self.objects_now))
                self.diagnostics_pub.publish(conv.diagnostics(stamp, self.get_name(), {
                    "sim_time_s": f"{self.cell.sim_time_s:.3f}", "real_time_factor": f"{self.runner.measured_factor():.2f}",
                    "frames_published": self.camera.published, "frames_skipped": self.camera.skipped,
                    **self.ur.diagnostics()}))
            if due.wrench:
                self.publish_contact(stamp)
            if due.camera and self.camera.wanted():
                self.camera.offer(stamp, self.cell.visual_snapshot())
            self.runner.pace()

    def publish_contact(self, stamp) -> None:
        """The wrench (also the protective stop's and tool contact's input) and the contact list at the current physics
        state; each goes out only while subscribed (a reading costs a PyBullet contact query; the loop
        has 4 ms a step), and the wrench is read at all only when one of the two needs it."""
        guarded, watching = self.ur.guards_force, self.tool_contact.watching
        if guarded or watching or self.wrench_pub.get_subscription_count():
            wrench = self.cell.wrench()
            if guarded:
                self.ur.check_force(force_magnitude(wrench))
            if watching:
                self.tool_contact.update(force_magnitude(wrench))
            if self.wrench_pub.get_subscription_count():
                self.wrench_pub.publish(conv.wrench_stamped(stamp, wrench))
        if self.contacts_pub.get_subscription_count():
            self.contacts_pub.publish(conv.contact_state(stamp, self.cell.contacts()))


def _spin(executor) -> None:
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


def main(args=None) -> int:
    # No rclpy signal handlers: they shut the context down at once, while the loop and the camera
    # thread still publish ("publisher's context is invalid"). Here a signal only asks the loop to
    # stop; the context goes last.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    executor = SingleThreadedExecutor()
    spinner = threading.Thread(target=_spin, args=(executor,), daemon=True)
    stop_requested = threading.Event()

    def request_stop(signum, frame):
        if stop_requested.is_set():
            raise KeyboardInterrupt  # a second signal: stop now, even in the middle of a reset
        stop_requested.set()
        if node is not None:
            node.stopping.set()
    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    code = 0
    try:
        try:
            node = SimNode()
        except (OSError, ValueError) as error:  # a bad parameter or start-up scene: say which, no traceback
            get_logger("sim_node").fatal(f"sim_node cannot start: {error}")
            code = 1
        if node is not None:
            if stop_requested.is_set():
                node.stopping.set()
            executor.add_node(node)
            spinner.start()
            node.run()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.stopping.set()
            node.camera.close()
            node.follow_joint_trajectory.close()
            node.tool_contact.close()
            node.gripper_driver.close()
        executor.shutdown(timeout_sec=2.0)
        if spinner.is_alive():
            spinner.join(timeout=2.0)
        if node is not None:
            node.destroy_node()
            node.cell.close()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
