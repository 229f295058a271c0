"""heightmap_node: aligned RealSense colour + depth -> /vpg/heightmap (vpg_interfaces/Heightmap)
and viewer images, with bad input refused (throttled warning + /diagnostics), never a crash; the
calibration as the static transform robot_frame -> camera_frame on /tf_static."""
from __future__ import annotations

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TransformStamped
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_policy_name_from_kind
from rcl_interfaces.msg import SetParametersResult
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header
from tf2_msgs.msg import TFMessage
from vpg_interfaces.msg import Heightmap

from .cell_config import Workspace, builtin_cell_parameters, pose_to_matrix
from .frame_pipeline import KINDS, SOURCES, FrameRejected, HeightmapPipeline
from .frames import StaticTransform, camera_transform
from .heightmap import kernel_available
from .ros_conversions import camera_info_to_k, depth_image_to_m, heightmap_to_msg, image_to_numpy, stamp_to_ns
from .ros_names import in_cell

# The shared "/**" cell parameters the node uses; declared with the built-in sim cell values, so
# the node runs with no arguments (the cell's parameter file gives the real ones).
CELL_PARAMETERS = ("workspace", "heightmap_resolution", "camera_pose", "depth_scale", "robot_frame", "camera_frame")
NODE_DEFAULTS = {
    "pairing_tolerance_s": 0.01,
    "sensor_queue_depth": 10,
    "min_valid_depth_fraction": 0.05,
    "warn_throttle_s": 5.0,
    "diagnostics_period_s": 1.0,
    "camera_qos": "reliable",
}
CAMERA = "/camera/camera"
HEIGHTMAP_PUBLISH_DEPTH = 4
# Reliability of the camera subscriptions. reliable (the default) matches sim_node and
# realsense2_camera's default (SYSTEM_DEFAULT: reliable) and loses nothing; best_effort also matches a
# camera set to SENSOR_DATA, but drops what the transport drops (a burst of 250 small messages lost
# 43 in one of four runs on the 2-core test machine). A publisher that a reliable subscription cannot
# match is reported (error log, /diagnostics incompatible_qos), never silently waited on.
CAMERA_QOS = {"best_effort": ReliabilityPolicy.BEST_EFFORT, "reliable": ReliabilityPolicy.RELIABLE}
# Parameters whose change republishes /tf_static.
TF_PARAMETERS = ("camera_pose", "robot_frame", "camera_frame")
# As tf2_ros's StaticTransformBroadcaster (StaticBroadcasterQoS): reliable, transient local, depth 1,
# the whole set of this node's static transforms in each message.
TF_STATIC_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class HeightmapNode(Node):
    def __init__(self):
        super().__init__("heightmap_node")
        for name, default in {**builtin_cell_parameters(CELL_PARAMETERS), **NODE_DEFAULTS}.items():
            self.declare_parameter(name, default)
        self.pipeline = self._make_pipeline()
        camera_qos = self.get_parameter("camera_qos").value
        if camera_qos not in CAMERA_QOS:
            raise ValueError(f"camera_qos must be one of {', '.join(CAMERA_QOS)}, got {camera_qos!r}")
        self.add_on_set_parameters_callback(self.parameters_callback)
        self.add_post_set_parameters_callback(self.post_parameters_callback)
        sensor_qos = QoSProfile(depth=self.get_parameter("sensor_queue_depth").value,
                                reliability=CAMERA_QOS[camera_qos])
        self.incompatible_qos = 0
        for msg_type, topic, callback in (
                (Image, f"{CAMERA}/color/image_raw", self.color_callback),
                (Image, f"{CAMERA}/aligned_depth_to_color/image_raw", self.depth_callback),
                (CameraInfo, f"{CAMERA}/color/camera_info", lambda msg: self.camera_info_callback(msg, "color_info")),
                (CameraInfo, f"{CAMERA}/aligned_depth_to_color/camera_info",
                 lambda msg: self.camera_info_callback(msg, "depth_info"))):
            events = SubscriptionEventCallbacks(
                incompatible_qos=lambda event, topic=topic: self._incompatible_qos(topic, event))
            self.create_subscription(msg_type, in_cell(topic), callback, sensor_qos, event_callbacks=events)
        # Late joiners (policy_node, viewers) get the newest heightmap at once.
        # Depth 4, not 1: a reliable keep-last writer replaces a sample not yet acknowledged, so with
        # depth 1 a reader more than 100 ms behind (a learner serving two cells on 2 cores) never got
        # the heightmap a Transition names, and the transition was dropped. A late joiner gets the
        # last four at once, oldest first (the newest is still the last it receives).
        latest = QoSProfile(depth=HEIGHTMAP_PUBLISH_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.heightmap_pub = self.create_publisher(Heightmap, "vpg/heightmap", latest)
        self.color_pub = self.create_publisher(Image, "vpg/heightmap/color", 5)
        self.height_pub = self.create_publisher(Image, "vpg/heightmap/height", 5)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.tf_static_pub = self.create_publisher(TFMessage, "tf_static", TF_STATIC_QOS)
        self._publish_camera_transform()
        self.create_timer(self.get_parameter("diagnostics_period_s").value, self.diagnostics_callback)
        self._rejected_at_last_report = 0
        self._wrong_frames_at_last_report = 0
        if kernel_available():
            self.get_logger().info("heightmaps through the compiled kernel")
        else:
            self.get_logger().warning("vpg_perception._heightmap_kernel is not built: heightmaps take the "
                                      "NumPy version, about twice as slow (build with make setup or colcon)")

    def _make_pipeline(self) -> HeightmapPipeline:
        value = lambda name: self.get_parameter(name).value  # noqa: E731
        return HeightmapPipeline(
            pose_to_matrix(value("camera_pose")), Workspace.from_flat(value("workspace")),
            value("heightmap_resolution"), tolerance_ns=int(round(value("pairing_tolerance_s") * 1e9)),
            capacity=max(2, value("sensor_queue_depth")), min_valid_depth_fraction=value("min_valid_depth_fraction"),
            depth_scale=float(value("depth_scale")), camera_frame=value("camera_frame"))

    def _incompatible_qos(self, topic: str, event) -> None:
        self.incompatible_qos += 1
        policy = qos_policy_name_from_kind(event.last_policy_kind)
        hint = (" (a camera set to SENSOR_DATA: set heightmap_node's camera_qos: best_effort)"
                if policy == "RELIABILITY" else "")
        self.get_logger().error(f"a publisher of {topic} offers QoS this subscription cannot match: {policy}{hint}; "
                                "its frames never arrive", throttle_duration_sec=self.get_parameter("warn_throttle_s").value)

    def _camera_transform(self) -> StaticTransform:
        value = lambda name: self.get_parameter(name).value  # noqa: E731
        return camera_transform(value("camera_pose"), value("robot_frame"), value("camera_frame"))

    def _publish_camera_transform(self) -> None:
        transform = self._camera_transform()
        msg = TransformStamped()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id, msg.child_frame_id = transform.parent, transform.child
        t, q = msg.transform.translation, msg.transform.rotation
        t.x, t.y, t.z = transform.translation
        q.x, q.y, q.z, q.w = transform.rotation_xyzw
        self.tf_static_pub.publish(TFMessage(transforms=[msg]))
        self.get_logger().info(f"/tf_static: {transform.parent} -> {transform.child} at {list(transform.translation)}, "
                               f"quaternion xyzw {[round(v, 6) for v in transform.rotation_xyzw]}")

    def parameters_callback(self, params: list[Parameter]) -> SetParametersResult:
        values = {name: self.get_parameter(name).value for name in CELL_PARAMETERS}
        values.update({p.name: p.value for p in params if p.name in CELL_PARAMETERS})
        tolerance = next((p.value for p in params if p.name == "pairing_tolerance_s"), 0.0)
        if any(p.name == "camera_qos" for p in params):
            return SetParametersResult(successful=False, reason="camera_qos is read at start-up only (it sets the "
                                                                "subscriptions' QoS); restart heightmap_node to change it")
        try:
            HeightmapPipeline(pose_to_matrix(values["camera_pose"]), Workspace.from_flat(values["workspace"]),
                              values["heightmap_resolution"], tolerance_ns=int(round(tolerance * 1e9)),
                              depth_scale=float(values["depth_scale"]))
            camera_transform(values["camera_pose"], values["robot_frame"], values["camera_frame"])
        except (ValueError, TypeError) as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def post_parameters_callback(self, params: list[Parameter]) -> None:
        if not any(p.name in CELL_PARAMETERS or p.name == "pairing_tolerance_s" for p in params):
            return
        old = self.pipeline
        self.pipeline = self._make_pipeline()
        self.pipeline.stats = old.stats
        self.pipeline.color_info, self.pipeline.depth_info = old.color_info, old.depth_info
        if any(p.name in TF_PARAMETERS for p in params):
            self._publish_camera_transform()

    def _frame_ok(self, source: str, msg) -> bool:
        try:
            self.pipeline.check_frame(source, msg.header.frame_id)
        except FrameRejected as rejection:
            self._warn(rejection)
            return False
        return True

    def camera_info_callback(self, msg: CameraInfo, source: str) -> None:
        if not self._frame_ok(source, msg):
            return
        try:
            k = camera_info_to_k(msg)
        except ValueError as error:
            self._warn(self.pipeline.reject_unreadable(source, str(error), "bad_camera_info"))
            return
        self._guarded(source, self.pipeline.set_camera_info, source, k, int(msg.width), int(msg.height),
                      list(msg.d), str(msg.distortion_model))

    def color_callback(self, msg: Image) -> None:
        if not self._frame_ok("color", msg):
            return
        try:
            rgb = image_to_numpy(msg)
            if msg.encoding not in ("rgb8", "bgr8"):
                raise ValueError(f"colour encoding {msg.encoding!r} is not rgb8 or bgr8")
        except ValueError as error:
            self._warn(self.pipeline.reject_unreadable("color", str(error)))
            return
        rgb = rgb[..., ::-1] if msg.encoding == "bgr8" else rgb
        self._publish(self._guarded("color", self.pipeline.add_color, stamp_to_ns(msg.header.stamp), rgb))

    def depth_callback(self, msg: Image) -> None:
        if not self._frame_ok("depth", msg):
            return
        try:
            depth_m = depth_image_to_m(msg)
        except ValueError as error:
            self._warn(self.pipeline.reject_unreadable("depth", str(error)))
            return
        self._publish(self._guarded("depth", self.pipeline.add_depth, stamp_to_ns(msg.header.stamp), depth_m))

    def _guarded(self, source, function, *args):
        try:
            return function(*args)
        except FrameRejected as rejection:
            self._warn(rejection)
        except Exception as error:  # a bug must cost one frame, not the node
            self.get_logger().error(f"unexpected failure on a {source} message: {error!r}", throttle_duration_sec=5.0)
            self.pipeline.reject(source, f"internal error {error!r}", "internal")
        return None

    def _warn(self, rejection: FrameRejected) -> None:
        throttle = self.get_parameter("warn_throttle_s").value
        if rejection.kind == "wrong_frame":  # every frame is lost until the set-up is fixed
            self.get_logger().error(f"rejected {rejection}", throttle_duration_sec=throttle)
        else:
            self.get_logger().warning(f"rejected {rejection}", throttle_duration_sec=throttle)

    def _publish(self, data) -> None:
        if data is None:
            return
        header = Header(frame_id=self.get_parameter("robot_frame").value,
                        stamp=Time(sec=data.stamp_ns // 1_000_000_000, nanosec=data.stamp_ns % 1_000_000_000))
        try:
            msg = heightmap_to_msg(data.color, data.height, data.resolution, data.workspace, header)
        except ValueError as error:  # a library bug, not bad input: say so, keep running
            self.get_logger().error(f"could not build the Heightmap message: {error}", throttle_duration_sec=5.0)
            return
        self.heightmap_pub.publish(msg)
        self.color_pub.publish(msg.color)
        self.height_pub.publish(msg.height)

    def diagnostics_callback(self) -> None:
        stats = self.pipeline.stats
        status = DiagnosticStatus(name="heightmap_node: camera input", hardware_id="camera")
        new_rejections = stats.rejected_total - self._rejected_at_last_report
        self._rejected_at_last_report = stats.rejected_total
        wrong_frames = stats.rejected_kinds["wrong_frame"] - self._wrong_frames_at_last_report
        self._wrong_frames_at_last_report = stats.rejected_kinds["wrong_frame"]
        if self.incompatible_qos:
            status.level = DiagnosticStatus.ERROR
            status.message = "a camera publisher's QoS does not match camera_qos (see the log)"
        elif wrong_frames:
            status.level = DiagnosticStatus.ERROR
            status.message = f"{wrong_frames} camera messages in another frame than camera_frame; last {stats.last_rejection}"
        elif self.pipeline.color_info is None:
            status.level, status.message = DiagnosticStatus.ERROR, "no colour camera_info received yet"
        elif new_rejections:
            status.level = DiagnosticStatus.WARN
            status.message = f"{new_rejections} rejected; last {stats.last_rejection}"
        else:
            status.level, status.message = DiagnosticStatus.OK, f"{stats.heightmaps} heightmaps published"
        values = {"heightmaps": stats.heightmaps, "rejected_total": stats.rejected_total,
                  "last_rejection": stats.last_rejection, "incompatible_qos": self.incompatible_qos}
        for source in SOURCES:
            values[f"received_{source}"] = stats.received[source]
            values[f"rejected_{source}"] = stats.rejected[source]
        for kind in KINDS:
            values[f"rejected_as_{kind}"] = stats.rejected_kinds[kind]
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        self.diagnostics_pub.publish(DiagnosticArray(header=Header(stamp=self.get_clock().now().to_msg()),
                                                     status=[status]))


def main(args=None):
    rclpy.init(args=args)
    node = None
    try:
        node = HeightmapNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as error:  # a bad start-up parameter: one line, not a traceback
        rclpy.logging.get_logger("heightmap_node").fatal(f"heightmap_node cannot start: {error}")
        raise SystemExit(2) from None
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
