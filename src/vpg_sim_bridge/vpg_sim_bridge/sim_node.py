"""sim_node: the PyBullet cell behind the real drivers' topics (UR driver, RG2 driver, realsense-ros).

Physics runs in the main thread (SimRunner); subscriptions and /sim/reset run on an executor thread
and reach the cell under a lock; camera frames render in a child process from a pose snapshot
(RenderProcess, fed by a publishing thread), so a render never holds up physics. A frame that falls
due while the previous one is still rendering is skipped. Every stamp is simulated time, also
published on /clock.
"""
from __future__ import annotations

import queue
import threading

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from vpg_interfaces.msg import SceneState
from vpg_interfaces.srv import ResetScene
from vpg_perception.cell_config import CellConfig
from vpg_perception.ros_conversions import numpy_to_image
from vpg_sim_bridge import ros_messages as conv
from vpg_sim_bridge.camera import depth_to_millimetres, oblique_camera_pose
from vpg_sim_bridge.cell import SimCell, TrajectoryRejected
from vpg_sim_bridge.node_params import NODE_DEFAULTS, shared_defaults
from vpg_sim_bridge.renderer import RenderProcess
from vpg_sim_bridge.sim_runner import RunnerSettings, SimRunner

CAMERA = "/camera/camera"


class SimNode(Node):
    def __init__(self):
        super().__init__("sim_node")
        shared = {name: self.declare_parameter(name, default).value for name, default in shared_defaults().items()}
        value = {name: self.declare_parameter(name, default).value for name, default in NODE_DEFAULTS.items()}
        if value["camera_view"] == "oblique":
            shared["camera_pose"] = oblique_camera_pose()
        elif value["camera_view"] != "config":
            raise ValueError(f"camera_view must be 'config' or 'oblique', got {value['camera_view']!r}")
        self.config = CellConfig.from_parameters(shared, source="sim_node parameters")
        self.get_logger().info(f"camera pose (x y z qx qy qz qw): {list(self.config.camera.pose_xyz_quat)}")
        self.cell = SimCell(self.config, time_step_s=value["time_step_s"], shared_params=shared)
        self.joint_names = list(self.cell.limits.names)
        self.default_num_objects = int(value["default_num_objects"])
        self.render_always = bool(value["render_without_subscribers"])
        self.lock = threading.Lock()
        self.cell.reset_scene(self.default_num_objects, value["initial_test_case"] or None, value["initial_seed"])
        self.runner = SimRunner(self.cell, RunnerSettings(
            value["real_time_factor"], value["clock_rate_hz"], value["joint_state_rate_hz"],
            value["camera_rate_hz"], value["scene_state_rate_hz"]))
        sensor_qos = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)
        self.clock_pub = self.create_publisher(Clock, "/clock", 10)
        self.joint_pub = self.create_publisher(JointState, "/joint_states", 10)
        self.finger_pub = self.create_publisher(JointState, "/onrobot/joint_states", 10)
        self.scene_pub = self.create_publisher(SceneState, "/sim/scene_state", 10)
        self.color_pub = self.create_publisher(Image, f"{CAMERA}/color/image_raw", sensor_qos)
        self.color_info_pub = self.create_publisher(CameraInfo, f"{CAMERA}/color/camera_info", sensor_qos)
        self.depth_pub = self.create_publisher(Image, f"{CAMERA}/aligned_depth_to_color/image_raw", sensor_qos)
        self.depth_info_pub = self.create_publisher(CameraInfo, f"{CAMERA}/aligned_depth_to_color/camera_info", sensor_qos)
        self.create_subscription(JointTrajectory, "/scaled_joint_trajectory_controller/joint_trajectory",
                                 self.trajectory_callback, 10)
        self.create_subscription(Float64MultiArray, "/onrobot/finger_width_controller/commands", self.gripper_callback, 10)
        self.create_service(ResetScene, "/sim/reset", self.reset_callback)
        self.render_process = RenderProcess(self.config.camera, self.cell.render_settings)
        self.frames: queue.Queue = queue.Queue(maxsize=1)
        self.frames_skipped = 0
        self.render_thread = threading.Thread(target=self.render_loop, daemon=True)
        self.render_thread.start()

    def trajectory_callback(self, msg: JointTrajectory) -> None:
        try:
            times, positions, velocities = conv.trajectory_from_msg(msg, self.joint_names)
            with self.lock:
                self.cell.start_trajectory(times, positions, velocities)
        except TrajectoryRejected as error:
            self.get_logger().error(f"trajectory rejected, the arm holds still: {error.reason}")

    def gripper_callback(self, msg: Float64MultiArray) -> None:
        if len(msg.data) != 1:
            self.get_logger().error(f"gripper command needs one value [width m], got {list(msg.data)}; ignored")
            return
        with self.lock:
            self.cell.command_gripper(msg.data[0])

    def reset_callback(self, request: ResetScene.Request, response: ResetScene.Response) -> ResetScene.Response:
        num = int(request.num_objects) or self.default_num_objects
        try:
            with self.lock:
                response.objects_in_workspace = self.cell.reset_scene(num, request.test_case or None, int(request.seed))
                self.runner.resync()
        except (OSError, ValueError) as error:
            response.success, response.message = False, f"reset failed: {error}"
            self.get_logger().error(response.message)
            return response
        response.success = True
        response.message = (f"test case {request.test_case}" if request.test_case else f"{num} objects, seed {request.seed}")
        return response

    def run(self) -> None:
        """Step and publish until shutdown (main thread)."""
        camera_subs = (self.color_pub, self.depth_pub)
        while rclpy.ok():
            with self.lock:
                due = self.runner.tick()
                stamp = conv.sim_time_msg(self.cell.sim_time_s)
                if due.clock:
                    self.clock_pub.publish(Clock(clock=stamp))
                if due.joint_states:
                    self.joint_pub.publish(conv.joint_state(stamp, self.joint_names, self.cell.joint_positions(),
                                                            self.cell.joint_velocities()))
                    self.finger_pub.publish(conv.joint_state(stamp, ["finger_width"], [self.cell.gripper_width()]))
                if due.scene_state:
                    self.scene_pub.publish(conv.scene_state(stamp, self.cell.object_states(), self.cell.objects_in_workspace()))
                if due.camera and (self.render_always or any(p.get_subscription_count() for p in camera_subs)):
                    try:
                        self.frames.put_nowait((stamp, self.cell.visual_snapshot()))
                    except queue.Full:
                        self.frames_skipped += 1
            self.runner.pace()
        try:
            self.frames.put(None, timeout=2.0)
        except queue.Full:  # the publishing thread has stopped
            self.render_process.close()

    def render_loop(self) -> None:
        """Render snapshots in the render process and publish them (publishing thread)."""
        while True:
            item = self.frames.get()
            if item is None:
                self.render_process.close()
                return
            stamp, snapshot = item
            try:
                frame = self.render_process.render(snapshot)
            except (RuntimeError, EOFError, OSError) as error:
                self.get_logger().error(f"camera stopped: {error}")
                return
            self.publish_frame(stamp, *frame)

    def publish_frame(self, stamp, rgb, depth_m) -> None:
        head = conv.header(stamp, conv.OPTICAL_FRAME)
        info = conv.camera_info(stamp, self.config.camera)
        self.color_pub.publish(numpy_to_image(rgb, "rgb8", head))
        self.color_info_pub.publish(info)
        self.depth_pub.publish(numpy_to_image(depth_to_millimetres(depth_m), "16UC1", head))
        self.depth_info_pub.publish(info)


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
            node.render_thread.join(timeout=3.0)
            node.destroy_node()


if __name__ == "__main__":
    main()
