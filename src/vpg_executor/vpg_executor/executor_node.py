"""executor_node: the /vpg/execute action server (push / grasp primitives on the arm), rewards and
Transitions, an optional autonomous loop (heightmap -> /vpg/select_action -> execute ->
Transition) and the MCAP recorder. Thin: the work is in vpg_executor.step_runner and the libraries.

SIGINT and SIGTERM are handled here, not by rclpy: a goal in progress must stop the arm (a braking
trajectory, published while the context still works) and end before the node goes, within the
launcher's grace period (vpg_bringup's ProcessSupervisor, 5 s)."""
from __future__ import annotations

import datetime
import pathlib
import signal
import threading
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rcl_interfaces.msg import SetParametersResult
from std_srvs.srv import Trigger
from vpg_interfaces.action import ExecutePrimitive
from vpg_interfaces.msg import Heightmap, PrimitivePhase, Transition
from vpg_interfaces.srv import SelectAction

from vpg_perception.cell_config import CellConfig, builtin_cell_parameters

from .config import ExecutorConfig
from .kinematics import URKinematics
from .motion import check_velocity_limit
from .recorder import McapRecorder
from .robot_ready import REARM_SERVICE
from .ros_motion import ControlMsgsBackend, make_trajectory_backend
from .ros_recording import DEFAULT_RECORD_TOPICS, TopicRecorder
from .step_runner import PHASE_TOPIC, StepRunner
from vpg_perception.ros_names import in_cell

# At shutdown: how long a running goal gets to stop the arm and end (it polls every few ms; the
# rest of the launcher's 5 s grace is for closing the bag).
GOAL_STOP_WAIT_S = 2.0

NODE_PARAMETERS = {"autonomous": False, "explore": True, "max_actions": 0, "heightmap_timeout_s": 10.0,
                   "policy_timeout_s": 60.0, "trajectory_interface": "auto", "record": False, "record_name": "",
                   "record_dir": "bags", "record_topics": DEFAULT_RECORD_TOPICS}


def node_defaults() -> dict:
    """Declared parameter defaults: ExecutorConfig's, the built-in sim cell's shared parameters, the
    node's own. The cell's parameter file (--params-file) gives the real values; the node never
    reads a config file itself, so on the real cell nothing of the sim cell leaks in."""
    return {**ExecutorConfig.parameter_defaults(), **builtin_cell_parameters(), **NODE_PARAMETERS}


class ExecutorNode(Node):
    def __init__(self):
        super().__init__("executor_node")
        values = {name: self.declare_parameter(name, value).value for name, value in node_defaults().items()}
        self.add_on_set_parameters_callback(self.parameters_callback)
        self.config = ExecutorConfig.from_parameters(values)
        self.cell = CellConfig.from_parameters(values, source="executor_node parameters")
        # A wrong ur_type, a bad calibration file or a speed the arm cannot do fails here, at
        # launch, rather than inside the first goal.
        kinematics = URKinematics.for_cell(self.cell, self.config.joint_position_limits)
        check_velocity_limit(kinematics, self.config.joint_velocity_limit)
        self.get_logger().info(f"arm: {kinematics.model.describe()}")
        self.group = ReentrantCallbackGroup()
        self.transition_pub = self.create_publisher(Transition, "vpg/transitions", 10)
        # A dozen phases a primitive, all of them kept for a late reader or a busy recorder.
        self.phase_pub = self.create_publisher(PrimitivePhase, in_cell(PHASE_TOPIC), 50)
        self.backend = self.make_backend(values["trajectory_interface"])
        self.recording = None
        if values["record"]:
            name = values["record_name"] or datetime.datetime.now().strftime("run_%Y%m%d_%H%M%S")
            path = pathlib.Path(values["record_dir"]) / f"{name}.mcap"
            self.recording = TopicRecorder(self, McapRecorder(path), list(values["record_topics"]))
            self.get_logger().info(f"recording to {path}")
        self.runner = StepRunner(self, self.backend, self.cell, self.config, self.transition_pub, self.recording,
                                 values["heightmap_timeout_s"], self.phase_pub)
        self.create_subscription(Heightmap, "vpg/heightmap", self.runner.heightmap_callback, 2,
                                 callback_group=self.group)
        self.select_client = self.create_client(SelectAction, "vpg/select_action", callback_group=self.group)
        self.action_server = ActionServer(self, ExecutePrimitive, "vpg/execute", self.execute_callback,
                                          goal_callback=self.goal_callback, cancel_callback=self.cancel_callback,
                                          callback_group=self.group)
        self.create_service(Trigger, in_cell(REARM_SERVICE), self.rearm_callback, callback_group=self.group)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.create_timer(1.0, self.diagnostics_callback, callback_group=self.group)
        self.stop_event = threading.Event()
        self.loop_thread = None
        if values["autonomous"]:
            self.loop_thread = threading.Thread(target=self.runner.autonomous_loop, daemon=True, args=(
                self.select_client, self.stop_event, values["explore"], values["max_actions"], values["policy_timeout_s"]))
            self.loop_thread.start()
        self.get_logger().info(f"executor ready (autonomous={values['autonomous']}, speed x{self.config.speed_scaling})")

    def make_backend(self, interface: str):
        """The arm backend for ``trajectory_interface``: ``auto`` (FollowJointTrajectory where the
        driver offers it, else the topic, with a warning), ``follow_joint_trajectory`` or ``topic``.
        A forced interface that cannot be had stops the node at launch, with the reason."""
        try:
            backend, warning = make_trajectory_backend(self, self.config, self.group, interface)
        except (RuntimeError, ValueError) as error:
            raise SystemExit(f"executor_node cannot start: {error}") from None
        if warning:
            self.get_logger().warning(warning)
        chosen = "follow_joint_trajectory" if isinstance(backend, ControlMsgsBackend) else "topic"
        self.get_logger().info(f"arm interface: {chosen} (trajectory_interface: {interface})")
        return backend

    def parameters_callback(self, params) -> SetParametersResult:
        for param in params:
            if param.name == "speed_scaling" and not 0.0 < float(param.value) <= 1.0:
                return SetParametersResult(successful=False, reason="speed_scaling must be in (0, 1]")
        updates = {p.name: p.value for p in params if hasattr(self.config, p.name)}
        if updates and hasattr(self, "runner"):
            try:
                self.config = ExecutorConfig.from_parameters({**vars(self.config), **updates})
            except (ValueError, TypeError) as error:
                return SetParametersResult(successful=False, reason=str(error))
            self.backend.config = self.runner.config = self.config
        return SetParametersResult(successful=True)

    def diagnostics_callback(self) -> None:
        runner = self.runner
        values = {"steps": runner.steps, "failures": runner.failures, "busy": runner.busy.locked(),
                  "joint_states": self.backend.has_state(), "wrench": self.backend.wrench() is not None}
        if self.recording is not None:
            values["recorder_dropped"] = self.recording.recorder.stats.total_dropped
        needed = self.backend.operator_needed()
        values["needs_operator"] = needed is not None
        level, message = DiagnosticStatus.OK if runner.last_ok else DiagnosticStatus.WARN, runner.last_message
        if self.backend.robot is not None:
            robot = self.backend.robot.status()
            values.update({"program_running": robot.program_running, "robot_mode": robot.robot_mode,
                           "safety_mode": robot.safety_mode, "speed_scaling": robot.speed_scaling})
        if needed is not None:
            level, message = DiagnosticStatus.ERROR, f"needs operator: {needed}; call {REARM_SERVICE}"
        status = DiagnosticStatus(level=level, name="executor_node", message=message, hardware_id=f"{self.cell.ur_type}_rg2",
                                  values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.diagnostics_pub.publish(msg)

    def rearm_callback(self, request, response):
        response.success, response.message = self.backend.rearm()
        self.get_logger().info(f"{REARM_SERVICE}: {response.message}")
        return response

    def goal_callback(self, goal_request) -> GoalResponse:
        if self.runner.busy.locked():
            self.get_logger().warning("rejecting /vpg/execute goal: a primitive is already running")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def cancel_callback(self, goal_handle) -> CancelResponse:
        return CancelResponse.ACCEPT

    def execute_callback(self, goal_handle):
        return self.runner.execute_goal(goal_handle)

    def shutdown(self) -> None:
        self.stop_event.set()
        self.runner.stopping.set()
        if self.loop_thread is not None:
            self.loop_thread.join(timeout=GOAL_STOP_WAIT_S)
        self.backend.close()
        if self.recording is not None:
            stats = self.recording.close()
            # Not the node's logger: after Ctrl-C the context (and its /rosout publisher) is gone.
            rclpy.logging.get_logger("vpg_executor.recorder").info(f"bag closed: {dict(stats.written)} written, {stats.total_dropped} dropped")


def drain(executor, timeout_s: float = 1.0) -> None:
    """Wait until the callbacks ``executor`` already handed to its threads have run: shutdown
    destroys the guard condition they trigger when done, and the node's entities go next.
    rclpy 7.1 has no public call for it (Executor.shutdown skips its wait); without
    ``_futures`` this waits for nothing."""
    deadline = time.monotonic() + timeout_s
    for task in list(getattr(executor, "_futures", [])):
        while not task.done() and time.monotonic() < deadline:
            time.sleep(0.005)


def main(args=None):
    # rclpy's own handlers would shut the context down at once, so that a running goal could no
    # longer command the arm to stop; here a signal only asks the spin loop below to end.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    node = executor = None
    try:
        node = ExecutorNode()
        executor = MultiThreadedExecutor(num_threads=4)
        executor.add_node(node)
        # A short timeout returns to Python often, where the signal handler runs.
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        if rclpy.ok():
            node.stop_event.set()
            node.runner.stop(lambda: executor.spin_once(timeout_sec=0.02), GOAL_STOP_WAIT_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.runner.stopping.set()
            if executor is not None:
                drain(executor)
                executor.shutdown(timeout_sec=1.0)
            node.shutdown()
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
