"""Node-edge conversions and the optional control_msgs adapters."""
import numpy as np
import pytest

pytest.importorskip("rclpy")
from sensor_msgs.msg import JointState  # noqa: E402

from vpg_executor.config import ExecutorConfig  # noqa: E402
from vpg_executor.ros_motion import control_msgs_available, finger_width, to_msg  # noqa: E402
from vpg_executor.trajectory import plan_joint_motion  # noqa: E402


def test_trajectory_message_drops_the_start_sample_and_keeps_times():
    config = ExecutorConfig()
    trajectory = plan_joint_motion(config.home, config.home + 0.2, config.limits, config.joint_names)
    msg = to_msg(trajectory)
    assert msg.joint_names == list(config.joint_names)
    assert len(msg.points) == len(trajectory.times_s) - 1
    last = msg.points[-1]
    assert last.time_from_start.sec + last.time_from_start.nanosec * 1e-9 == pytest.approx(trajectory.duration_s, abs=1e-9)
    np.testing.assert_allclose(last.positions, config.home + 0.2)


def test_finger_width_is_the_configured_joint_only():
    assert finger_width(JointState(name=["finger_width"], position=[0.05]), "finger_width") == 0.05
    assert finger_width(JointState(name=["shoulder_pan_joint", "grip_stroke"], position=[1.2, 0.03]),
                        "grip_stroke") == 0.03
    # No guessing from other joints: a message without the configured one has no width.
    assert finger_width(JointState(name=["left", "right"], position=[0.02, 0.02]), "finger_width") is None
    assert finger_width(JointState(), "finger_width") is None


def test_control_msgs_absence_is_a_clear_message():
    ok, why = control_msgs_available()
    try:
        import control_msgs  # noqa: F401
    except ImportError:
        assert not ok and "control_msgs is not installed" in why and "topic" in why
    else:
        assert ok and why == ""
