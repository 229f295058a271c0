"""Feeds chosen topics of a running graph into a McapRecorder (the node side of the recorder):
raw (CDR) subscriptions, so nothing is deserialised; each topic is subscribed once its type is
known from the graph (checked every second), so topics may appear after the node starts."""
from __future__ import annotations

from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message

from .recorder import McapRecorder, qos_profiles_yaml

DEFAULT_RECORD_TOPICS = [
    "/camera/camera/color/image_raw", "/camera/camera/aligned_depth_to_color/image_raw",
    "/camera/camera/color/camera_info", "/vpg/heightmap", "/joint_states", "/onrobot/joint_states",
    "/scaled_joint_trajectory_controller/joint_trajectory", "/onrobot/finger_width_controller/commands",
    "/vpg/transitions", "/vpg/executed_action", "/force_torque_sensor_broadcaster/wrench", "/vpg/executor_phase",
    "/sim/contacts",
]
# Written by the executor itself rather than subscribed (the goal of each /vpg/execute call).
EXECUTED_ACTION_TOPIC = "/vpg/executed_action"


class TopicRecorder:
    """Subscribes ``topics`` on ``node`` and writes every message to ``recorder``."""

    def __init__(self, node, recorder: McapRecorder, topics: list[str], callback_group):
        self.node = node
        self.recorder = recorder
        self.pending = [t for t in topics if t != EXECUTED_ACTION_TOPIC]
        self._group = callback_group
        self._subscriptions = []
        if EXECUTED_ACTION_TOPIC in topics:
            recorder.add_topic(EXECUTED_ACTION_TOPIC, "vpg_interfaces/msg/Action", qos_profiles_yaml())
        self.record_actions = EXECUTED_ACTION_TOPIC in topics
        self._timer = node.create_timer(1.0, self.discover_callback, callback_group=callback_group)
        self.discover_callback()

    def discover_callback(self) -> None:
        if not self.pending:
            return
        known = dict(self.node.get_topic_names_and_types())
        for topic in list(self.pending):
            types = known.get(topic)
            if not types:
                continue
            type_name = types[0]
            msg_class = _import_type(type_name)
            if msg_class is None:
                self.node.get_logger().warning(f"not recording {topic}: type {type_name} is not importable")
                self.pending.remove(topic)
                continue
            infos = self.node.get_publishers_info_by_topic(topic)
            reliable = not infos or all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
            self.recorder.add_topic(topic, type_name, qos_profiles_yaml(reliable=reliable))
            qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT)
            self._subscriptions.append(self.node.create_subscription(
                msg_class, topic, lambda data, t=topic: self.recorder.write(t, data), qos, raw=True,
                callback_group=self._group))
            self.pending.remove(topic)
            self.node.get_logger().info(f"recording {topic} ({type_name})")

    def write_action(self, action_msg) -> None:
        if self.record_actions:
            self.recorder.write(EXECUTED_ACTION_TOPIC, serialize_message(action_msg))


def _import_type(type_name: str):
    package, kind, name = type_name.split("/")
    try:
        module = __import__(f"{package}.{kind}", fromlist=[name])
        return getattr(module, name)
    except (ImportError, AttributeError):
        return None
