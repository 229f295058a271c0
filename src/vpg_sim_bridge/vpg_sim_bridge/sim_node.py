"""sim_node: the PyBullet cell behind the real drivers' topics (UR driver, RG2 driver, realsense-ros).

Only the main thread touches the cell: it steps physics (SimRunner) and runs the commands that the
subscriptions and /sim/reset (executor thread) queue for it. Camera frames render in a child process
(CameraStream), so a render never holds up physics. Every stamp is simulated time, also on /clock.
"""
from __future__ import annotations

import queue
import threading

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from vpg_interfaces.msg import SceneState
from vpg_interfaces.srv import ResetScene
from vpg_perception.calibration_target import target_from_parameters
from vpg_perception.cell_config import CellConfig
from vpg_sim_bridge import ros_messages as conv
from vpg_sim_bridge.camera import oblique_camera_pose
from vpg_sim_bridge.camera_stream import CameraStream
from vpg_sim_bridge.cell import SimCell, TrajectoryRejected
from vpg_sim_bridge.node_params import NODE_DEFAULTS, TRUE_CAMERA_POSE, shared_defaults
from vpg_sim_bridge.sim_runner import RunnerSettings, SimRunner

RESET_TIMEOUT_S = 120.0


class SimNode(Node):
    def __init__(self):
        super().__init__("sim_node")
        shared = {name: self.declare_parameter(name, default).value for name, default in shared_defaults().items()}
        value = {name: self.declare_parameter(name, default).value for name, default in NODE_DEFAULTS.items()}
        if value["camera_view"] == "oblique":
            shared["camera_pose"] = oblique_camera_pose()
        elif value["camera_view"] != "config":
            raise ValueError(f"camera_view must be 'config' or 'oblique', got {value['camera_view']!r}")
        true_pose = self.declare_parameter(TRUE_CAMERA_POSE, Parameter.Type.DOUBLE_ARRAY).value
        self.config = CellConfig.from_parameters(shared, source="sim_node parameters")
        self.cell = SimCell(self.config, time_step_s=value["time_step_s"], shared_params=shared,
                            calibration_target=target_from_parameters(shared) if value["calibration_target"] else None,
                            true_camera_pose=true_pose)
        self.get_logger().info(f"camera pose (x y z qx qy qz qw): {list(self.cell.camera.pose_xyz_quat)}"
                               + (" (true_camera_pose; perception's camera_pose differs)" if true_pose else "")
                               + (", calibration target on the tool" if value["calibration_target"] else ""))
        self.joint_names = list(self.cell.limits.names)
        self.default_num_objects = int(value["default_num_objects"])
        self.cell.reset_scene(self.default_num_objects, value["test_case"] or None, value["seed"])
        self.runner = SimRunner(self.cell, RunnerSettings(
            value["real_time_factor"], value["clock_rate_hz"], value["joint_state_rate_hz"],
            value["camera_rate_hz"], value["scene_state_rate_hz"]))
        self.commands: queue.SimpleQueue = queue.SimpleQueue()
        self.clock_pub = self.create_publisher(Clock, "/clock", 10)
        self.joint_pub = self.create_publisher(JointState, "/joint_states", 10)
        self.finger_pub = self.create_publisher(JointState, "/onrobot/joint_states", 10)
        self.scene_pub = self.create_publisher(SceneState, "/sim/scene_state", 10)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.camera = CameraStream(self, self.cell.camera, self.cell.render_settings,
                                   bool(value["render_without_subscribers"]))
        self.create_subscription(JointTrajectory, "/scaled_joint_trajectory_controller/joint_trajectory",
                                 self.trajectory_callback, 10)
        self.create_subscription(Float64MultiArray, "/onrobot/finger_width_controller/commands", self.gripper_callback, 10)
        self.create_service(ResetScene, "/sim/reset", self.reset_callback)
        self.add_on_set_parameters_callback(self.parameters_callback)

    def parameters_callback(self, params) -> SetParametersResult:
        for param in params:
            if param.name != "real_time_factor":
                return SetParametersResult(successful=False, reason=f"{param.name} is read at start-up only; "
                                                                    "restart sim_node to change it")
            if not isinstance(param.value, (int, float)) or param.value < 0:
                return SetParametersResult(successful=False, reason="real_time_factor must be >= 0 (0 = unlimited)")
        for param in params:
            self.commands.put(lambda v=float(param.value): self.runner.set_real_time_factor(v))
        return SetParametersResult(successful=True)

    def trajectory_callback(self, msg: JointTrajectory) -> None:
        try:
            times, positions, velocities = conv.trajectory_from_msg(msg, self.joint_names)
        except TrajectoryRejected as error:
            self.get_logger().error(f"trajectory rejected, the arm holds still: {error.reason}")
            return

        def start():
            try:
                self.cell.start_trajectory(times, positions, velocities)
            except TrajectoryRejected as error:
                self.get_logger().error(f"trajectory rejected, the arm holds still: {error.reason}")
        self.commands.put(start)

    def gripper_callback(self, msg: Float64MultiArray) -> None:
        if len(msg.data) != 1:
            self.get_logger().error(f"gripper command needs one value [width m], got {list(msg.data)}; ignored")
            return
        self.commands.put(lambda width=float(msg.data[0]): self.cell.command_gripper(width))

    def reset_callback(self, request: ResetScene.Request, response: ResetScene.Response) -> ResetScene.Response:
        num = int(request.num_objects) or self.default_num_objects
        done = threading.Event()

        def reset():
            try:
                response.objects_in_workspace = self.cell.reset_scene(num, request.test_case or None, int(request.seed))
                response.success = True
                response.message = f"test case {request.test_case}" if request.test_case else f"{num} objects, seed {request.seed}"
            except (OSError, ValueError) as error:
                response.success, response.message = False, f"reset failed: {error}"
                self.get_logger().error(response.message)
            self.runner.resync()
            done.set()
        self.commands.put(reset)
        if not done.wait(RESET_TIMEOUT_S):
            response.success, response.message = False, f"reset did not finish within {RESET_TIMEOUT_S:.0f} s"
        return response

    def run(self) -> None:
        """Run queued commands, step and publish until shutdown (main thread)."""
        while rclpy.ok():
            while True:
                try:
                    self.commands.get_nowait()()
                except queue.Empty:
                    break
            due = self.runner.tick()
            stamp = conv.sim_time_msg(self.cell.sim_time_s)
            if due.clock:
                self.clock_pub.publish(Clock(clock=stamp))
            if due.joint_states:
                self.joint_pub.publish(conv.joint_state(stamp, self.joint_names, self.cell.joint_positions(),
                                                        self.cell.joint_velocities()))
                self.finger_pub.publish(conv.joint_state(stamp, ["finger_width"], [self.cell.gripper_width()]))
            if due.scene_state:
                states = self.cell.object_states()
                self.scene_pub.publish(conv.scene_state(stamp, states, sum(s.in_workspace for s in states)))
                self.diagnostics_pub.publish(conv.diagnostics(stamp, self.get_name(), {
                    "sim_time_s": f"{self.cell.sim_time_s:.3f}", "real_time_factor": f"{self.runner.measured_factor():.2f}",
                    "frames_published": self.camera.published, "frames_skipped": self.camera.skipped}))
            if due.camera and self.camera.wanted():
                self.camera.offer(stamp, self.cell.visual_snapshot())
            self.runner.pace()


def _spin(executor) -> None:
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


def main(args=None):
    rclpy.init(args=args)
    node = None
    executor = SingleThreadedExecutor()
    spinner = threading.Thread(target=_spin, args=(executor,), daemon=True)
    try:
        node = SimNode()
        executor.add_node(node)
        spinner.start()
        node.run()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()
        executor.shutdown()
        if spinner.is_alive():
            spinner.join(timeout=2.0)
        if node is not None:
            node.camera.close()
            node.destroy_node()


if __name__ == "__main__":
    main()
