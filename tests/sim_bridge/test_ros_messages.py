"""Message conversions at sim_node's edge (message types, no nodes)."""
import numpy as np
import pytest

pytest.importorskip("rclpy")
from builtin_interfaces.msg import Duration  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from vpg_sim_bridge import ros_messages as conv  # noqa: E402
from vpg_sim_bridge.cell import ObjectPose  # noqa: E402
from vpg_sim_bridge.trajectory_follower import TrajectoryRejected  # noqa: E402

NAMES = ["a", "b"]


def test_trajectory_message_to_arrays_in_config_order():
    msg = JointTrajectory(joint_names=["b", "a"])
    msg.points = [JointTrajectoryPoint(positions=[2.0, 1.0], velocities=[0.2, 0.1], time_from_start=Duration(sec=0, nanosec=500_000_000)),
                  JointTrajectoryPoint(positions=[4.0, 3.0], velocities=[0.0, 0.0], time_from_start=Duration(sec=1, nanosec=250_000_000))]
    times, positions, velocities = conv.trajectory_from_msg(msg, NAMES)
    np.testing.assert_allclose(times, [0.5, 1.25])
    np.testing.assert_allclose(positions, [[1.0, 2.0], [3.0, 4.0]])
    np.testing.assert_allclose(velocities, [[0.1, 0.2], [0.0, 0.0]])
    msg.points[1].velocities = []
    assert conv.trajectory_from_msg(msg, NAMES)[2] is None  # velocities only when every point has them


def test_malformed_trajectory_messages_are_rejected():
    with pytest.raises(TrajectoryRejected, match="no points"):
        conv.trajectory_from_msg(JointTrajectory(joint_names=NAMES), NAMES)
    msg = JointTrajectory(joint_names=NAMES, points=[JointTrajectoryPoint(positions=[1.0])])
    with pytest.raises(TrajectoryRejected, match="1 positions for 2 joint names"):
        conv.trajectory_from_msg(msg, NAMES)


def test_stamps_scene_state_and_camera_info():
    stamp = conv.sim_time_msg(12.3456789)
    assert (stamp.sec, stamp.nanosec) == (12, 345678900)
    state = ObjectPose("object_0", "4.obj", (0.1, 0.2, 0.3), np.array([-0.5, 0.0, 0.025]), np.array([0, 0, 0, 1.0]), True)
    msg = conv.scene_state(stamp, [state], 1)
    assert msg.objects_in_workspace == 1 and msg.objects[0].mesh == "4.obj" and msg.header.frame_id == "base"
    assert msg.objects[0].pose.position.z == pytest.approx(0.025)
    from vpg_perception.cell_config import load_cell_config

    info = conv.camera_info(stamp, load_cell_config().camera)
    assert list(info.k) == pytest.approx([618.62, 0, 320, 0, 618.62, 240, 0, 0, 1])
    assert info.header.frame_id == "camera_color_optical_frame"
