"""The simulated RealSense's publishers (realsense-ros names): frames render in a child process from
pose snapshots and are published from a thread, one frame in flight; a frame that falls due while
the previous one renders is skipped, so the physics loop never waits for the camera."""
from __future__ import annotations

import queue
import threading

from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image

from vpg_perception.cell_config import CameraModel
from vpg_perception.ros_conversions import numpy_to_image
from vpg_sim_bridge import ros_messages as conv
from vpg_sim_bridge.camera import RenderSettings, depth_to_millimetres
from vpg_sim_bridge.renderer import RenderProcess, VisualSnapshot
from vpg_perception.ros_names import in_cell

CAMERA = "/camera/camera"


class CameraStream:
    """Colour, aligned depth (16UC1 mm) and camera_info for ``camera``, published by ``node``, all
    stamped ``frame_id`` (the cell's camera_frame)."""

    def __init__(self, node: Node, camera: CameraModel, settings: RenderSettings, render_always: bool = False,
                 frame_id: str = conv.OPTICAL_FRAME):
        self._node = node
        self._frame_id = frame_id
        self._camera = camera
        self._render_always = render_always
        qos = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)
        self.color_pub = node.create_publisher(Image, f"{in_cell(CAMERA)}/color/image_raw", qos)
        self.color_info_pub = node.create_publisher(CameraInfo, f"{in_cell(CAMERA)}/color/camera_info", qos)
        self.depth_pub = node.create_publisher(Image, f"{in_cell(CAMERA)}/aligned_depth_to_color/image_raw", qos)
        self.depth_info_pub = node.create_publisher(CameraInfo, f"{in_cell(CAMERA)}/aligned_depth_to_color/camera_info", qos)
        self.published = 0
        self.skipped = 0
        self._process = RenderProcess(camera, settings)
        self._frames: queue.Queue = queue.Queue(maxsize=1)
        self._thread = threading.Thread(target=self._publish_loop, name="camera_stream", daemon=True)
        self._thread.start()

    def wanted(self) -> bool:
        """Someone listens (or rendering is forced): rendering costs ~0.15 s of CPU a frame."""
        return self._render_always or self.color_pub.get_subscription_count() > 0 \
            or self.depth_pub.get_subscription_count() > 0

    def offer(self, stamp, snapshot: VisualSnapshot) -> bool:
        """Queue a frame for rendering; False (skipped) while the previous one is still rendering."""
        try:
            self._frames.put_nowait((stamp, snapshot))
            return True
        except queue.Full:
            self.skipped += 1
            return False

    def _publish_loop(self) -> None:
        while True:
            item = self._frames.get()
            if item is None:
                break
            stamp, snapshot = item
            try:
                rgb, depth_m = self._process.render(snapshot)
            except (RuntimeError, EOFError, OSError) as error:
                self._node.get_logger().error(f"camera stopped: {error}")
                break
            head = conv.header(stamp, self._frame_id)
            info = conv.camera_info(stamp, self._camera, self._frame_id)
            self.color_pub.publish(numpy_to_image(rgb, "rgb8", head))
            self.color_info_pub.publish(info)
            self.depth_pub.publish(numpy_to_image(depth_to_millimetres(depth_m), "16UC1", head))
            self.depth_info_pub.publish(info)
            self.published += 1
        self._process.close()

    def close(self, timeout_s: float = 3.0) -> None:
        """Stop the publishing thread and the render process."""
        try:
            self._frames.put(None, timeout=timeout_s)
        except queue.Full:
            pass
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            self._process.close()
