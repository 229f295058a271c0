"""Records an in-process run as the executor records a graph run: /vpg/heightmap and
/vpg/transitions in an MCAP bag (rosbag2 layout, the executor's McapRecorder), so ``vpg train
--bags`` and every bag tool read both alike. This is the message edge of the in-process path:
the messages are built with the perception package's conversions and rclpy's serializer.
"""
from __future__ import annotations

import pathlib

from vpg_executor.recorder import McapRecorder, qos_profiles_yaml

HEIGHTMAP_TOPIC = "/vpg/heightmap"
TRANSITION_TOPIC = "/vpg/transitions"


def _time_msg(ns: int):
    from builtin_interfaces.msg import Time
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


class InProcessRecorder:
    """Writes each new heightmap once (by stamp) and one Transition per executed step."""

    def __init__(self, path: pathlib.Path):
        self.path = pathlib.Path(path)
        self.recorder = McapRecorder(self.path)
        self.recorder.add_topic(HEIGHTMAP_TOPIC, "vpg_interfaces/msg/Heightmap", qos_profiles_yaml(depth=2))
        self.recorder.add_topic(TRANSITION_TOPIC, "vpg_interfaces/msg/Transition", qos_profiles_yaml(depth=50))
        self._written: set[int] = set()

    def write_heightmap(self, hm) -> None:
        from rclpy.serialization import serialize_message
        from std_msgs.msg import Header
        from vpg_perception.ros_conversions import heightmap_to_msg
        if hm.stamp_ns in self._written:
            return
        msg = heightmap_to_msg(hm.color, hm.height, hm.resolution, hm.workspace,
                               Header(stamp=_time_msg(hm.stamp_ns), frame_id="base_link"))
        # Waits for the writer rather than dropping: an offline data set must be complete.
        while not self.recorder.write(HEIGHTMAP_TOPIC, serialize_message(msg), log_time_ns=hm.stamp_ns):
            import time
            time.sleep(0.05)
        self._written.add(hm.stamp_ns)

    def write_step(self, step, choice) -> None:
        """Both heightmaps of ``step`` (an ``episode.EpisodeStep`` from InProcessCell) and its Transition message."""
        from rclpy.serialization import serialize_message
        from vpg_interfaces.msg import Action, Transition
        self.write_heightmap(step.before)
        self.write_heightmap(step.after)
        target = choice.target
        action = Action(primitive=int(choice.primitive), pixel_row=int(choice.row), pixel_col=int(choice.col),
                        rotation_index=int(choice.rotation), angle=float(choice.angle_rad),
                        q_value=float(choice.q_value), explored=bool(choice.explored),
                        grasp_depth=float(choice.grasp_depth_m),
                        heightmap_stamp=_time_msg(step.before.stamp_ns))
        action.pose.header.frame_id = "base_link"
        action.pose.pose.position.x, action.pose.pose.position.y = target.x_m, target.y_m
        action.pose.pose.position.z = target.z_m
        (action.pose.pose.orientation.x, action.pose.pose.orientation.y, action.pose.pose.orientation.z,
         action.pose.pose.orientation.w) = target.quaternion_xyzw
        msg = Transition(action=action, reward=float(step.reward), grasp_success=bool(step.grasp_success),
                         change_detected=bool(step.change_detected), gripper_width=float(step.gripper_width_m),
                         heightmap_before_stamp=_time_msg(step.before.stamp_ns),
                         heightmap_after_stamp=_time_msg(step.after.stamp_ns))
        msg.header.stamp = _time_msg(step.after.stamp_ns)
        msg.header.frame_id = "base_link"
        self.recorder.write(TRANSITION_TOPIC, serialize_message(msg), log_time_ns=step.after.stamp_ns)

    def close(self) -> None:
        self.recorder.close()
