"""Feeds chosen topics of a running graph into a McapRecorder (the node side of the recorder):
raw (CDR) subscriptions, so nothing is deserialised; each topic is subscribed once its type is
known from the graph (checked every second), so topics may appear after the node starts.

The subscriptions live on a hidden node with an executor thread of its own, so that ~500 raw
callbacks a second (wrench and contacts at 125 Hz, joint states, images) never queue behind the
node's goals, and a goal's callbacks never wait behind them. Discovery (a graph query, then
importing and parsing each new type: tens of ms a topic) runs in a thread of its own too, so that
no new topic holds up the callbacks of those already recorded. On a loaded machine the transport
still loses a few samples (`vpg bench recording`, docs/benchmarks.md), its other subscribers too.
"""
from __future__ import annotations

import threading

from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from vpg_perception.ros_helper_node import HelperNode
from vpg_perception.ros_names import in_cell

from .recorder import McapRecorder, qos_profiles_yaml

DEFAULT_RECORD_TOPICS = [
    "/camera/camera/color/image_raw", "/camera/camera/aligned_depth_to_color/image_raw",
    "/camera/camera/color/camera_info", "/vpg/heightmap", "/joint_states", "/onrobot/joint_states",
    "/scaled_joint_trajectory_controller/joint_trajectory", "/vpg/executor_trajectory",
    "/onrobot/finger_width_controller/commands",
    "/vpg/transitions", "/vpg/executed_action", "/force_torque_sensor_broadcaster/wrench", "/vpg/executor_phase",
    "/sim/contacts",
]
# Written by the executor itself rather than subscribed (the goal of each /vpg/execute call).
EXECUTED_ACTION_TOPIC = "/vpg/executed_action"
# How often topics not yet in the graph are looked for.
DISCOVERY_PERIOD_S = 1.0



class TopicRecorder:
    """Subscribes ``topics`` in the context of ``owner`` (the executor node) and writes every
    message to ``recorder``; ``close`` stops the subscriptions, then closes the bag."""

    def __init__(self, owner, recorder: McapRecorder, topics: list[str]):
        self.recorder = recorder
        self.pending = [t for t in topics if t != EXECUTED_ACTION_TOPIC]
        self._subscriptions = []
        if EXECUTED_ACTION_TOPIC in topics:
            recorder.add_topic(EXECUTED_ACTION_TOPIC, "vpg_interfaces/msg/Action", qos_profiles_yaml())
        self.record_actions = EXECUTED_ACTION_TOPIC in topics
        # Hidden (leading underscore): `ros2 node list` shows the node it serves, not this helper.
        self._helper = HelperNode(f"_{owner.get_name()}_recorder", owner.context).start()
        self.node = self._helper.node
        self._stop = threading.Event()
        self.discover()
        self._discovery = threading.Thread(target=self._discover_until_stopped, name="recorder-discovery", daemon=True)
        self._discovery.start()

    def _discover_until_stopped(self) -> None:
        while self.pending and not self._stop.wait(DISCOVERY_PERIOD_S):
            try:
                self.discover()
            except Exception as error:  # a context shut down under us ends discovery, not the node
                if not self._stop.is_set():
                    self.node.get_logger().error(f"topic discovery stopped: {error}")
                return

    def close(self):
        """Stop recording and close the bag (before the ROS context shuts down); the bag's
        RecorderStats."""
        self._stop.set()
        self._discovery.join(timeout=2.0)
        self._helper.close(timeout_s=1.0)
        return self.recorder.close()

    def discover(self) -> None:
        """Subscribe every pending topic whose type the graph now knows."""
        known = dict(self.node.get_topic_names_and_types())
        for topic in list(self.pending):
            # In a cell's namespace the topic is /cell_<k>/...; the bag keeps the documented name, so
            # that offline training reads the bags of every cell alike.
            resolved = self.node.resolve_topic_name(in_cell(topic))
            types = known.get(resolved)
            if not types:
                continue
            type_name = types[0]
            msg_class = _import_type(type_name)
            if msg_class is None:
                self.node.get_logger().warning(f"not recording {topic}: type {type_name} is not importable")
                self.pending.remove(topic)
                continue
            infos = self.node.get_publishers_info_by_topic(resolved)
            reliable = not infos or all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
            self.recorder.add_topic(topic, type_name, qos_profiles_yaml(reliable=reliable))
            qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT)
            self._subscriptions.append(self.node.create_subscription(
                msg_class, resolved, lambda data, t=topic: self.recorder.write(t, data), qos, raw=True))
            self.pending.remove(topic)
            self.node.get_logger().info(f"recording {resolved} ({type_name})")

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
