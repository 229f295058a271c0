"""heightmap_node beside sim_node, both real processes with the sim cell's file: /tf_static carries
the calibration (base -> camera_color_optical_frame, the config's numbers) latched for late joiners
and follows camera_pose and camera_frame when they change; heightmaps are stamped base; camera frames
stamped in another frame than camera_frame are refused, counted on /diagnostics as wrong_frame, and
make no heightmap."""
import pytest

from conftest import CONFIG, spin_until, wait_for_future

pytestmark = [pytest.mark.ros, pytest.mark.slow]

rclpy = pytest.importorskip("rclpy")
tf2_msgs = pytest.importorskip("tf2_msgs.msg")
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from vpg_interfaces.msg import Heightmap  # noqa: E402

from vpg_perception.cell_config import load_cell_config  # noqa: E402

CELL = load_cell_config(CONFIG / "sim_cell.yaml")
# As tf2_ros's static listener: reliable, transient local (the broadcaster's depth 1 is what it keeps).
TF_STATIC_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Listener:
    def __init__(self, node):
        self.node = node
        self.tf_static, self.heightmaps, self.diagnostics = [], [], {}
        node.create_subscription(tf2_msgs.TFMessage, "/tf_static", self.tf_static.append, TF_STATIC_QOS)
        latest = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(Heightmap, "/vpg/heightmap", self.heightmaps.append, latest)
        node.create_subscription(DiagnosticArray, "/diagnostics", self._diagnostics, 10)

    def _diagnostics(self, msg):
        for status in msg.status:
            if status.name.startswith("heightmap_node"):
                self.diagnostics = {kv.key: kv.value for kv in status.values}
                self.diagnostics["_level"] = status.level

    def count(self, key):
        return int(self.diagnostics.get(key, -1))

    def transform_to(self, child):
        """The newest /tf_static transform whose child is ``child``, or None."""
        for msg in reversed(self.tf_static):
            for transform in msg.transforms:
                if transform.child_frame_id == child:
                    return transform
        return None


def numbers(transform):
    t, q = transform.transform.translation, transform.transform.rotation
    return [t.x, t.y, t.z, q.x, q.y, q.z, q.w]


def test_tf_static_carries_the_calibration_and_other_camera_frames_are_refused(node_processes, rclpy_node):
    sim = node_processes.start(node_processes.executable("sim_node"), "--ros-args", "--params-file",
                               CONFIG / "sim_cell.yaml", "-p", "default_num_objects:=3")
    heightmap = node_processes.start(node_processes.executable("heightmap_node"), "--ros-args", "--params-file",
                                     CONFIG / "sim_cell.yaml")
    node = rclpy_node
    listener = Listener(node)

    # Latched: this subscriber joins after the node published, and still gets it.
    assert spin_until(node, lambda: listener.transform_to("camera_color_optical_frame") is not None, 60), \
        f"no /tf_static to camera_color_optical_frame; heightmap_node alive={heightmap.poll() is None}"
    transform = listener.transform_to("camera_color_optical_frame")
    assert transform.header.frame_id == "base" == CELL.robot_frame
    assert numbers(transform) == pytest.approx(list(CELL.camera.pose_xyz_quat), abs=1e-12)
    assert len(listener.tf_static[-1].transforms) == 1

    # sim_node stamps its camera in camera_frame: frames pass, heightmaps come stamped base.
    assert spin_until(node, lambda: listener.heightmaps and listener.count("heightmaps") > 0, 120), \
        f"no heightmap from sim_node's camera; diagnostics {listener.diagnostics}"
    assert listener.heightmaps[-1].header.frame_id == "base"
    assert listener.count("rejected_as_wrong_frame") == 0

    client = AsyncParameterClient(node, "heightmap_node")
    assert client.wait_for_services(timeout_sec=30.0)
    # A new calibration republishes the transform.
    moved = [-0.49, 0.01, 0.69, 0.9998477, 0.0, 0.0174524, 0.0]
    answer = wait_for_future(node, client.set_parameters([Parameter("camera_pose", value=moved)]))
    assert answer.results[0].successful, answer.results[0].reason
    assert spin_until(node, lambda: numbers(listener.transform_to("camera_color_optical_frame"))
                      == pytest.approx(moved, abs=1e-6), 20), numbers(listener.transform_to("camera_color_optical_frame"))
    bad = wait_for_future(node, client.set_parameters([Parameter("camera_frame", value="/camera")]))
    assert not bad.results[0].successful and "leading '/'" in bad.results[0].reason

    # Another camera_frame than sim_node stamps: every camera message is refused as wrong_frame.
    answer = wait_for_future(node, client.set_parameters([Parameter("camera_frame", value="other_color_optical_frame")]))
    assert answer.results[0].successful, answer.results[0].reason
    assert spin_until(node, lambda: listener.transform_to("other_color_optical_frame") is not None, 20)
    assert listener.tf_static[-1].transforms[0].child_frame_id == "other_color_optical_frame"
    assert spin_until(node, lambda: listener.count("rejected_as_wrong_frame") > 0, 60), listener.diagnostics
    first, heightmaps = listener.count("rejected_as_wrong_frame"), listener.count("heightmaps")
    assert spin_until(node, lambda: listener.count("rejected_as_wrong_frame") >= first + 8, 60), listener.diagnostics
    assert listener.diagnostics["_level"] == DiagnosticStatus.ERROR
    assert "camera_color_optical_frame" in listener.diagnostics["last_rejection"]
    # A pair completed by a frame taken just before the change at most.
    assert listener.count("heightmaps") <= heightmaps + 1
    assert sim.poll() is None and heightmap.poll() is None



@pytest.mark.parametrize("camera_qos", ["reliable", "best_effort"])
def test_a_sensor_data_camera_is_reported_or_matched_by_camera_qos(node_processes, rclpy_node, camera_qos):
    from sensor_msgs.msg import CameraInfo
    from rclpy.qos import qos_profile_sensor_data

    heightmap = node_processes.start(node_processes.executable("heightmap_node"), "--ros-args",
                                     "-p", f"camera_qos:={camera_qos}", "-p", "diagnostics_period_s:=0.1")
    node = rclpy_node
    listener = Listener(node)
    # realsense2_camera with color_info_qos:=SENSOR_DATA: best effort.
    publisher = node.create_publisher(CameraInfo, "/camera/camera/color/camera_info", qos_profile_sensor_data)
    info = CameraInfo(width=CELL.camera.width, height=CELL.camera.height, k=CELL.camera.intrinsics.reshape(-1).tolist())
    info.header.frame_id = "camera_color_optical_frame"
    if camera_qos == "reliable":
        assert spin_until(node, lambda: listener.count("incompatible_qos") > 0, 30), listener.diagnostics
        assert listener.diagnostics["_level"] == DiagnosticStatus.ERROR and publisher.get_subscription_count() == 0
    else:
        assert spin_until(node, lambda: publisher.get_subscription_count() > 0 and listener.diagnostics, 30)
        # Best effort may drop a message: send until one arrives.
        assert spin_until(node, lambda: publisher.publish(info) or listener.count("received_color_info") > 0, 30)
        assert listener.count("incompatible_qos") == 0
    assert heightmap.poll() is None
