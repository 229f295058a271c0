"""CameraStream never makes the physics loop wait: offering a frame returns at once, a frame due
while one renders is skipped, and rendered frames are published with the snapshot's stamp."""
import pytest

from conftest import spin_until
from sim_fixtures import cell  # noqa: F401 (fixture)

pytestmark = pytest.mark.ros
rclpy = pytest.importorskip("rclpy")
from sensor_msgs.msg import Image  # noqa: E402

from vpg_sim_bridge import ros_messages as conv  # noqa: E402
from vpg_sim_bridge.camera_stream import CameraStream  # noqa: E402


def test_offers_return_at_once_and_frames_arrive(cell, rclpy_node):
    frames = []
    rclpy_node.create_subscription(Image, "/camera/camera/color/image_raw", frames.append, 5)
    stream = CameraStream(rclpy_node, cell.config.camera, cell.render_settings, render_always=True)
    try:
        snapshot = cell.visual_snapshot()
        assert stream.offer(conv.sim_time_msg(1.25), snapshot)
        cell.set_joint_positions_now(cell.home_positions + 0.3)  # the arm swings into the picture
        accepted = [stream.offer(conv.sim_time_msg(1.25 + 0.1 * k), cell.visual_snapshot()) for k in range(1, 4)]
        # Offers refused while the first frame renders: an offer that waited for the render would
        # find the stream idle and be accepted, so the refusals show that offers return at once.
        assert accepted.count(False) >= 2 and stream.skipped >= 2
        assert spin_until(rclpy_node, lambda: stream.published >= 1 and len(frames) >= 1, 30.0)
        assert frames[0].header.stamp.sec == 1 and frames[0].header.stamp.nanosec == 250_000_000
        published = stream.published
        assert spin_until(rclpy_node, lambda: stream.offer(conv.sim_time_msg(2.0), cell.visual_snapshot()), 30.0)
        assert spin_until(rclpy_node, lambda: stream.published > published and len(frames) > published, 30.0)
        assert frames[-1].header.stamp.sec == 2
    finally:
        stream.close()
