"""The executor's status monitor adds a fresh reader for a latched UR status topic it has not heard
(Fast DDS now and then never delivers a transient-local sample to a reader that matched during
start-up), and takes the status once a driver publishes it. Real rclpy, one process."""
import threading

import pytest

rclpy = pytest.importorskip("rclpy")
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from std_msgs.msg import Bool  # noqa: E402
from ur_dashboard_msgs.msg import RobotMode, SafetyMode  # noqa: E402

from vpg_executor import ros_robot_status  # noqa: E402
from vpg_perception import ur_driver_interface as ur  # noqa: E402

pytestmark = pytest.mark.ros


@pytest.fixture
def spun_node():
    context = rclpy.context.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("test_status_resubscribe", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    yield node
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def test_an_unheard_latched_status_gets_fresh_readers_and_is_taken_once_published(spun_node, monkeypatch):
    monkeypatch.setattr(ros_robot_status, "STATUS_RESUBSCRIBE_S", 0.2)
    monitor = ros_robot_status.RobotStatusMonitor(spun_node)
    readers_before = spun_node.count_subscribers(ur.ROBOT_MODE_TOPIC)
    monitor._wait_first_status(1.0)
    assert monitor.status().robot_mode is None
    # Every missing topic got at least one more reader while the wait went on.
    assert monitor.resubscriptions >= 3 and monitor.resubscriptions % 3 == 0, monitor.resubscriptions
    assert spun_node.count_subscribers(ur.ROBOT_MODE_TOPIC) > readers_before

    # A driver comes up and publishes once, latched, as the real one does on change.
    latched = ur.LATCHED_STATUS_QOS
    spun_node.create_publisher(Bool, ur.PROGRAM_RUNNING_TOPIC, latched).publish(Bool(data=True))
    spun_node.create_publisher(RobotMode, ur.ROBOT_MODE_TOPIC, latched).publish(RobotMode(mode=ur.ROBOT_MODE_RUNNING))
    spun_node.create_publisher(SafetyMode, ur.SAFETY_MODE_TOPIC, latched).publish(
        SafetyMode(mode=ur.SAFETY_MODE_NORMAL))
    monitor._wait_first_status(60.0)
    status = monitor.status()
    assert (status.program_running, status.robot_mode, status.safety_mode) == (
        True, ur.ROBOT_MODE_RUNNING, ur.SAFETY_MODE_NORMAL)
    # Heard: the monitor lets a motion go (nothing latched).
    monitor.check("approach")
    assert monitor.latch.reason is None
