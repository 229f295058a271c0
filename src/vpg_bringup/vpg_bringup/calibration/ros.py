"""The graph side of ``vpg calibrate``: one rclpy node that drives the arm over the driver topics
(vpg_executor's RosTopicBackend, as executor_node does) and takes aligned colour + depth frames
from the realsense-ros topics. Messages become NumPy arrays here; everything else is library code.
"""
from __future__ import annotations

import collections
import threading
import time

import numpy as np
import rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image

from vpg_executor.config import ExecutorConfig
from vpg_executor.ros_motion import RosTopicBackend
from vpg_perception.calibration_target import DetectionError
from vpg_perception.ros_conversions import camera_info_to_k, depth_image_to_m, image_to_numpy, stamp_to_ns

CAMERA = "/camera/camera"


class CalibrationNode(Node):
    """Arm backend plus the newest few colour/depth frames keyed by stamp (ns)."""

    def __init__(self, executor_config: ExecutorConfig, use_sim_time: bool, fallback_k: np.ndarray):
        super().__init__("vpg_calibrate", parameter_overrides=[Parameter("use_sim_time", value=bool(use_sim_time))])
        group = ReentrantCallbackGroup()
        self.backend = RosTopicBackend(self, executor_config, group)
        self._lock = threading.Lock()
        self._colors: collections.OrderedDict = collections.OrderedDict()
        self._depths: collections.OrderedDict = collections.OrderedDict()
        self._k = np.asarray(fallback_k, dtype=np.float64)
        self.k_from_camera_info = False
        qos = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)
        self.create_subscription(Image, f"{CAMERA}/color/image_raw", self.color_callback, qos, callback_group=group)
        self.create_subscription(Image, f"{CAMERA}/aligned_depth_to_color/image_raw", self.depth_callback, qos,
                                 callback_group=group)
        self.create_subscription(CameraInfo, f"{CAMERA}/color/camera_info", self.camera_info_callback, qos,
                                 callback_group=group)

    def _keep(self, frames: collections.OrderedDict, stamp_ns: int, array: np.ndarray) -> None:
        with self._lock:
            frames[stamp_ns] = array
            while len(frames) > 6:
                frames.popitem(last=False)

    def color_callback(self, msg: Image) -> None:
        rgb = image_to_numpy(msg)
        self._keep(self._colors, stamp_to_ns(msg.header.stamp), rgb[..., ::-1] if msg.encoding == "bgr8" else rgb)

    def depth_callback(self, msg: Image) -> None:
        self._keep(self._depths, stamp_to_ns(msg.header.stamp), depth_image_to_m(msg))

    def camera_info_callback(self, msg: CameraInfo) -> None:
        with self._lock:
            self._k, self.k_from_camera_info = camera_info_to_k(msg), True

    def now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def wait_ready(self, timeout_s: float) -> None:
        """Joint states, a running clock and one frame pair, or RuntimeError saying what is missing."""
        deadline = time.monotonic() + timeout_s
        checks = (("/joint_states", self.backend.has_state),
                  ("a running clock (/clock under use_sim_time)", lambda: self.now_ns() > 0),
                  (f"aligned frames on {CAMERA}/color/image_raw and {CAMERA}/aligned_depth_to_color/image_raw",
                   lambda: self._latest_pair(0) is not None))
        for what, ready in checks:
            while not ready():
                if time.monotonic() > deadline:
                    raise RuntimeError(f"no {what} within {timeout_s:.0f} s: is the robot driver and camera (or "
                                       "sim_node with calibration_target:=true) running on this ROS_DOMAIN_ID?")
                time.sleep(0.02)

    def _latest_pair(self, after_ns: int):
        with self._lock:
            stamps = [s for s in self._colors if s in self._depths and s >= after_ns]
            if not stamps:
                return None
            return self._colors[stamps[0]], self._depths[stamps[0]], self._k.copy()

    def grab_frame(self, settle_s: float, timeout_s: float = 20.0):
        """The first colour/depth pair stamped at least ``settle_s`` (robot clock) from now."""
        after = self.now_ns() + int(settle_s * 1e9)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            pair = self._latest_pair(after)
            if pair is not None:
                return pair
            time.sleep(0.01)
        raise DetectionError(f"no aligned colour/depth frame within {timeout_s:.0f} s")


class SpinningNode:
    """Context manager: rclpy up, the node spun by a MultiThreadedExecutor thread, all down after.

    The thread spins in short slices until told to stop, so it has left the executor before the
    node and the context go away (no wait set on a dead context, no callback left half-run)."""

    def __init__(self, *args, **kwargs):
        self._args, self._kwargs = args, kwargs
        self._stop = threading.Event()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def __enter__(self) -> CalibrationNode:
        rclpy.init()
        self.node = CalibrationNode(*self._args, **self._kwargs)
        self.executor = MultiThreadedExecutor(num_threads=3)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()
        return self.node

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self.thread.join(timeout=2.0)
        self.executor.shutdown()
        # The backend's wrench subscription spins a node of its own: stopped before the context.
        self.node.backend.close()
        self.node.destroy_node()
        rclpy.try_shutdown()
