"""HelperNode: a hidden node on its owner's context, spun on its own thread, with use_sim_time off
unless it carries its owner's clock; then the owner's clock follows /clock from the helper's
subscription, and the owner keeps none of its own."""
import pytest

from conftest import spin_until

rclpy = pytest.importorskip("rclpy")
from rclpy.parameter import Parameter  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from vpg_perception.ros_helper_node import HelperNode  # noqa: E402


def clock_subscriptions(node):
    return [s for s in node.subscriptions if s.topic_name == "/clock"]


def test_a_helper_carries_a_sim_time_owners_clock(rclpy_node):
    owner = rclpy.create_node("helper_owner", context=rclpy_node.context,
                              parameter_overrides=[Parameter("use_sim_time", value=True)])
    helper = HelperNode("_helper_owner_streams", rclpy_node.context)
    try:
        assert helper.node.get_parameter("use_sim_time").value is False
        assert clock_subscriptions(owner)
        helper.carry_clock_of(owner)
        helper.start()
        assert not clock_subscriptions(owner) and len(clock_subscriptions(helper.node)) == 1
        publisher = rclpy_node.create_publisher(Clock, "/clock", 10)
        assert spin_until(rclpy_node, lambda: publisher.get_subscription_count() >= 1, 20.0)
        sent = Clock()
        sent.clock.sec = 4242

        def owner_reads_sent_time():
            publisher.publish(sent)
            return owner.get_clock().now().nanoseconds == 4242 * 10**9

        assert spin_until(rclpy_node, owner_reads_sent_time, 20.0), owner.get_clock().now()
        assert owner.get_parameter("use_sim_time").value is True
    finally:
        helper.close()
        owner.destroy_node()


def test_a_wall_time_owner_keeps_its_clock(rclpy_node):
    owner = rclpy.create_node("wall_owner", context=rclpy_node.context)
    helper = HelperNode("_wall_owner_streams", rclpy_node.context, threads=2)
    try:
        helper.carry_clock_of(owner)
        helper.start()
        assert not clock_subscriptions(helper.node)
        assert owner.get_clock().now().nanoseconds > 10**18   # wall time, 2001 onwards
    finally:
        helper.close()
        owner.destroy_node()
