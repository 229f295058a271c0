"""heightmap_node as a real process: a good frame gives the library's heightmap on /vpg/heightmap
and the viewer topics; 10,000 malformed images and camera_infos are each rejected (counted on
/diagnostics) without a crash, and a good frame afterwards still gives a heightmap."""
import array
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import CameraInfo, Image  # noqa: E402
from vpg_interfaces.msg import Heightmap  # noqa: E402

from conftest import spin_until  # noqa: E402
from vpg_perception.cell_config import builtin_cell_parameters, load_cell_config, read_node_parameters, find_config_dir  # noqa: E402
from vpg_perception.heightmap import compute_heightmap  # noqa: E402
from vpg_perception.heightmap_node import CELL_PARAMETERS, NODE_DEFAULTS  # noqa: E402
from vpg_perception.ros_conversions import msg_to_heightmap, numpy_to_image  # noqa: E402
from vpg_perception.synthetic_scene import random_boxes, render  # noqa: E402

pytestmark = pytest.mark.ros
CELL = load_cell_config()
CAMERA = "/camera/camera"
TOPICS = {"color": f"{CAMERA}/color/image_raw", "depth": f"{CAMERA}/aligned_depth_to_color/image_raw",
          "color_info": f"{CAMERA}/color/camera_info", "depth_info": f"{CAMERA}/aligned_depth_to_color/camera_info"}


def test_node_defaults_are_the_sim_cell_values():
    params = read_node_parameters(find_config_dir() / "sim_cell.yaml", "heightmap_node")
    for name, value in {**builtin_cell_parameters(CELL_PARAMETERS), **NODE_DEFAULTS}.items():
        assert params[name] == value, name


class CameraFeed:
    """Publishers for the four camera topics plus listeners on the node's outputs."""

    def __init__(self, node, depth=1000):
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
        self.node = node
        self.pubs = {name: node.create_publisher(CameraInfo if "info" in name else Image, topic, qos)
                     for name, topic in TOPICS.items()}
        self.heightmaps, self.viewer = [], {"color": [], "height": []}
        self.diagnostics = {}
        latest = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(Heightmap, "/vpg/heightmap", self.heightmaps.append, latest)
        node.create_subscription(Image, "/vpg/heightmap/color", self.viewer["color"].append, 5)
        node.create_subscription(Image, "/vpg/heightmap/height", self.viewer["height"].append, 5)
        node.create_subscription(DiagnosticArray, "/diagnostics", self.diagnostics_callback, 10)

    def diagnostics_callback(self, msg):
        for status in msg.status:
            if status.name.startswith("heightmap_node"):
                self.diagnostics = {kv.key: kv.value for kv in status.values}
                self.diagnostics["_level"] = status.level

    def count(self, key):
        return int(self.diagnostics.get(key, -1))

    def wait_for_node(self, timeout_s=30.0):
        return spin_until(self.node, lambda: all(p.get_subscription_count() > 0 for p in self.pubs.values())
                          and self.diagnostics, timeout_s)

    def camera_info(self, stamp):
        info = CameraInfo(width=CELL.camera.width, height=CELL.camera.height,
                          k=CELL.camera.intrinsics.reshape(-1).tolist())
        info.header.stamp = stamp
        info.header.frame_id = "camera_color_optical_frame"
        return info

    def publish_frame(self, frame, stamp_ns):
        stamp = rclpy.time.Time(nanoseconds=stamp_ns).to_msg()
        self.pubs["color_info"].publish(self.camera_info(stamp))
        self.pubs["depth_info"].publish(self.camera_info(stamp))
        depth = numpy_to_image(frame.depth_mm, "16UC1")
        color = numpy_to_image(frame.color, "rgb8")
        depth.header.stamp = color.header.stamp = stamp
        self.pubs["depth"].publish(depth)
        self.pubs["color"].publish(color)

    def feed_until_heightmap(self, frame, first_stamp_ns, timeout_s=20.0):
        """Publish the frame (camera_info first, as a RealSense does with every frame) until a
        heightmap comes back; the first heightmap message after ``first_stamp_ns``."""
        before = len(self.heightmaps)
        deadline = time.monotonic() + timeout_s
        stamp_ns = first_stamp_ns
        while time.monotonic() < deadline and len(self.heightmaps) == before:
            self.publish_frame(frame, stamp_ns)
            stamp_ns += 33_000_000
            spin_until(self.node, lambda: len(self.heightmaps) > before, timeout_s=0.5)
        assert len(self.heightmaps) > before, "no heightmap from a good frame"
        return self.heightmaps[-1]


def start_node(node_processes, *params, params_file=None):
    args = ["--ros-args"] + (["--params-file", str(params_file)] if params_file else [])
    args += ["-p", "diagnostics_period_s:=0.05", "-p", "warn_throttle_s:=2.0"]
    for param in params:
        args += ["-p", param]
    return node_processes.start(node_processes.executable("heightmap_node"), *args)


@pytest.mark.parametrize("with_params_file", [False, pytest.param(True, marks=pytest.mark.slow)])
def test_good_frame_gives_the_library_heightmap(node_processes, rclpy_node, with_params_file):
    # With the graph's parameter file (sim time switched off: no /clock here) or bare defaults.
    if with_params_file:
        proc = start_node(node_processes, "use_sim_time:=false", params_file=find_config_dir() / "sim_cell.yaml")
    else:
        proc = start_node(node_processes)
    feed = CameraFeed(rclpy_node)
    assert feed.wait_for_node(), "heightmap_node did not come up"
    rng = np.random.default_rng(7)
    frame = render(CELL.camera, random_boxes(CELL.workspace, 10, rng), rng)
    msg = feed.feed_until_heightmap(frame, 1_000_000_000)
    data = msg_to_heightmap(msg)
    expected = compute_heightmap(frame.color, frame.depth_m, CELL.camera.intrinsics, CELL.camera.pose_matrix,
                                 CELL.workspace, CELL.heightmap_resolution)
    assert msg.header.frame_id == "base" and data.stamp_ns >= 1_000_000_000
    assert np.array_equal(data.color, expected[0]) and np.array_equal(data.height, expected[1])
    assert data.workspace == CELL.workspace and data.resolution == CELL.heightmap_resolution
    assert spin_until(rclpy_node, lambda: feed.viewer["color"] and feed.viewer["height"], 10)
    assert feed.viewer["color"][-1].encoding == "rgb8" and feed.viewer["height"][-1].encoding == "32FC1"
    assert proc.poll() is None


def malformed_messages(rng, count):
    """``count`` (topic key, message, expected source) triples, every one of them bad."""
    w, h = CELL.camera.width, CELL.camera.height
    good_k = CELL.camera.intrinsics.reshape(-1).tolist()

    def image(encoding, width, height, step, n_bytes):
        msg = Image(encoding=encoding, width=width, height=height, step=step)
        msg.data = array.array("B", bytes(n_bytes))
        return msg

    def small_garbage():
        encoding = str(rng.choice(["rgb8", "16UC1", "32FC1", "yuv422", "", "bayer_rggb8", "64FC1", "RGB8"]))
        width, height = (int(v) for v in rng.choice([0, 1, 3, 640, 70000, 2**31 - 1], 2))
        step = int(rng.choice([0, 1, width, width * 3, 2**32 - 1]))
        size = int(rng.integers(0, 64))
        if encoding in ("rgb8", "16UC1", "32FC1") and width and height and step * height == size \
                and width <= 16384 and height <= 16384:
            size += 1  # never a decodable image by accident
        return image(encoding, width, height, step, size)

    makers = [
        (0.40, lambda: ("color", small_garbage(), "color")),
        (0.30, lambda: ("depth", small_garbage(), "depth")),
        (0.04, lambda: ("color", image("rgb8", w, h, w * 3, w * h * 3 - 1), "color")),       # one byte short
        (0.02, lambda: ("color", image("mono8", w // 4, h // 4, w // 4, w * h // 16), "color")),  # not rgb
        (0.02, lambda: ("color", image("rgb8", w // 4, h // 4, w * 3 // 4, w * h * 3 // 16), "color")),  # size
        (0.02, lambda: ("depth", image("rgb8", w // 4, h // 4, w * 3 // 4, w * h * 3 // 16), "depth")),  # not depth
        (0.02, lambda: ("depth", image("16UC1", w // 2, h // 2, w, w * h // 2), "depth")),   # not aligned
        (0.01, lambda: ("depth", image("16UC1", w, h, 2 * w, 2 * w * h), "depth")),          # all zero
        (0.01, lambda: ("depth", numpy_to_image(np.full((h, w), np.nan, np.float32), "32FC1"), "depth")),
        (0.16, lambda: (str(rng.choice(["color_info", "depth_info"])), bad_info(), None)),
    ]

    def bad_info():
        k = list(good_k)
        kind = int(rng.integers(0, 5))
        if kind == 0:
            k = [0.0] * 9
        elif kind == 1:
            k[int(rng.integers(0, 9))] = float("nan")
        elif kind == 2:
            k[0] = -abs(k[0])
        elif kind == 3:
            k[8] = 0.0
        info = CameraInfo(width=0 if kind == 4 else w, height=h, k=k)
        return info

    weights = np.array([m[0] for m in makers])
    choices = rng.choice(len(makers), size=count, p=weights / weights.sum())
    for choice in choices:
        key, msg, source = makers[choice][1]()
        yield key, msg, source or key


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_fuzz_10000_malformed_messages_are_rejected_and_good_frames_still_work(node_processes, rclpy_node):
    proc = start_node(node_processes, "sensor_queue_depth:=1000")
    feed = CameraFeed(rclpy_node)
    assert feed.wait_for_node(), "heightmap_node did not come up"
    rng = np.random.default_rng(11)
    frame = render(CELL.camera, random_boxes(CELL.workspace, 6, rng), rng)
    feed.feed_until_heightmap(frame, 1_000_000_000)  # camera_info known, node warm
    assert spin_until(rclpy_node, lambda: feed.count("heightmaps") >= 1, 10)
    # Frames that raced ahead of the first camera_info were rejected too: the baseline.
    before = {key: feed.count(f"rejected_{key}") for key in TOPICS}
    sent = dict(before)
    batch = 250
    messages = list(malformed_messages(rng, 10_000))
    for start in range(0, len(messages), batch):
        for key, msg, source in messages[start:start + batch]:
            msg.header.stamp = rclpy.time.Time(nanoseconds=2_000_000_000 + start).to_msg()
            feed.pubs[key].publish(msg)
            sent[source] += 1
        # Wait for the node to catch up, so no reader queue overflows (KEEP_LAST would drop).
        total = sum(sent.values())
        assert spin_until(rclpy_node, lambda: feed.count("rejected_total") >= total, 30), \
            f"node counted {feed.count('rejected_total')} of {total} rejections; alive={proc.poll() is None}"
    assert proc.poll() is None, "heightmap_node died"
    for key in TOPICS:
        assert feed.count(f"rejected_{key}") == sent[key], (key, feed.diagnostics)
    assert feed.count("rejected_total") == 10_000 + sum(before.values())
    assert feed.diagnostics["last_rejection"]
    # Every rejection has a kind, and the fuzz set hits each kind of bad input.
    kinds = {key[len("rejected_as_"):]: int(v) for key, v in feed.diagnostics.items() if key.startswith("rejected_as_")}
    assert sum(kinds.values()) == feed.count("rejected_total")
    for kind in ("unreadable", "bad_camera_info", "size_mismatch", "blind_depth"):
        assert kinds[kind] > 0, (kind, kinds)
    assert kinds["internal"] == 0 and kinds["pair_failed"] == 0
    heightmaps = feed.count("heightmaps")
    msg = feed.feed_until_heightmap(frame, 9_000_000_000)
    assert msg_to_heightmap(msg).stamp_ns >= 9_000_000_000
    assert spin_until(rclpy_node, lambda: feed.count("heightmaps") > heightmaps, 10)


@pytest.mark.slow
def test_parameters_are_validated_and_applied_at_run_time(node_processes, rclpy_node):
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from conftest import wait_for_future

    start_node(node_processes)
    feed = CameraFeed(rclpy_node)
    assert feed.wait_for_node(), "heightmap_node did not come up"
    client = AsyncParameterClient(rclpy_node, "heightmap_node")
    assert client.wait_for_services(timeout_sec=20.0)
    bad = wait_for_future(rclpy_node, client.set_parameters([Parameter("camera_pose", value=[0.0] * 7)]))
    assert not bad.results[0].successful and "quaternion" in bad.results[0].reason
    flipped = Parameter("workspace", value=[1.0, 0.0, 0.0, 1.0, 0.0, 1.0])
    bad = wait_for_future(rclpy_node, client.set_parameters([flipped]))
    assert not bad.results[0].successful and "increasing" in bad.results[0].reason
    good = wait_for_future(rclpy_node, client.set_parameters([Parameter("heightmap_resolution", value=0.004)]))
    assert good.results[0].successful
    rng = np.random.default_rng(3)
    frame = render(CELL.camera, random_boxes(CELL.workspace, 5, rng), rng)
    data = msg_to_heightmap(feed.feed_until_heightmap(frame, 1_000_000_000))
    assert data.height.shape == (112, 112) and data.resolution == 0.004
