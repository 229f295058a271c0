"""Records an in-process run as the executor records a graph run: /vpg/heightmap and
/vpg/transitions in an MCAP bag (rosbag2 layout, the executor's McapRecorder), so ``vpg train
--bags`` and every bag tool read both alike. Steps that carry a trace (``EpisodeStep.trace``)
add what the graph's sim_node and executor_node publish during a motion: /vpg/executor_phase at
each phase change (and "done"/"failed" at the end), /sim/contacts and the flange wrench at every
sample, so ``vpg bag contacts`` checks an in-process bag as a graph one. This is the message
edge of the in-process path: the messages are built with the perception package's conversions
and rclpy's serializer.

Header stamps are the cell's simulated time. An evaluation restarts that clock at every run, so
stamps repeat within one bag; the recorder writes each run whole and in time order, and its log
times carry on where they stood at each restart (log time = stamp + the clock time of the runs
before), so file order and log-time order are both recording order, as in a graph bag, and
readers that sort by log time (players, viewers) do not interleave the runs.
"""
from __future__ import annotations

import pathlib
import time

import numpy as np

from vpg_executor.recorder import McapRecorder, qos_profiles_yaml
from vpg_perception.cell_config import ROBOT_FRAME

HEIGHTMAP_TOPIC = "/vpg/heightmap"
TRANSITION_TOPIC = "/vpg/transitions"
PHASE_TOPIC = "/vpg/executor_phase"
CONTACTS_TOPIC = "/sim/contacts"
WRENCH_TOPIC = "/force_torque_sensor_broadcaster/wrench"
# A traced step is ~2 messages per 8 ms of motion, written at once: the queue holds a few
# thousand steps' worth so that writing never waits on the writer thread in practice.
QUEUE_MESSAGES = 200_000


def _time_msg(ns: int):
    from builtin_interfaces.msg import Time
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


class InProcessRecorder:
    """Writes each new heightmap once, a traced step's phases, contacts and wrenches, and one
    Transition per executed step."""

    def __init__(self, path: pathlib.Path):
        self.path = pathlib.Path(path)
        self.recorder = McapRecorder(self.path, queue_messages=QUEUE_MESSAGES)
        self.recorder.add_topic(HEIGHTMAP_TOPIC, "vpg_interfaces/msg/Heightmap", qos_profiles_yaml(depth=2))
        self.recorder.add_topic(TRANSITION_TOPIC, "vpg_interfaces/msg/Transition", qos_profiles_yaml(depth=50))
        self._last_heightmap = None
        self._trace_topics = False
        self._last_stamp_ns: int | None = None
        self._log_offset_ns = 0  # log time - stamp: grows by the clock time left behind at each restart

    def _log_time(self, stamp_ns: int) -> int:
        if self._last_stamp_ns is not None and stamp_ns < self._last_stamp_ns:  # the cell's clock restarted
            self._log_offset_ns += self._last_stamp_ns - stamp_ns
        self._last_stamp_ns = stamp_ns
        return stamp_ns + self._log_offset_ns

    def _write(self, topic: str, data: bytes, stamp_ns: int) -> None:
        log_time_ns = self._log_time(int(stamp_ns))
        # Waits for the writer rather than dropping: an offline data set must be complete.
        while not self.recorder.write(topic, data, log_time_ns=log_time_ns):
            if self.recorder.error is not None:
                raise OSError(f"recording to {self.path} failed: {self.recorder.error}")
            time.sleep(0.05)

    def write_heightmap(self, hm) -> None:
        """``hm`` unless it is the heightmap written last (a step's "before" is the last one's "after").
        Only the last counts: stamps repeat across runs that restart the clock, and each run's
        first heightmap must be in the bag for its first Transition."""
        from rclpy.serialization import serialize_message
        from std_msgs.msg import Header
        from vpg_perception.ros_conversions import heightmap_to_msg
        last = self._last_heightmap
        if last is not None and (hm is last or (hm.stamp_ns == last.stamp_ns and np.array_equal(hm.height, last.height)
                                                and np.array_equal(hm.color, last.color))):
            return
        msg = heightmap_to_msg(hm.color, hm.height, hm.resolution, hm.workspace,
                               Header(stamp=_time_msg(hm.stamp_ns), frame_id=ROBOT_FRAME))
        self._write(HEIGHTMAP_TOPIC, serialize_message(msg), hm.stamp_ns)
        self._last_heightmap = hm

    def write_trace(self, trace, ok: bool = True) -> None:
        """A step's ``TraceSample``s: a PrimitivePhase at each phase change (and "done"/"failed" by
        ``ok`` where the trace does not end in one), a ContactState and a WrenchStamped per sample."""
        from geometry_msgs.msg import WrenchStamped
        from rclpy.serialization import serialize_message
        from vpg_interfaces.msg import ContactState, PrimitivePhase

        from vpg_bringup.inprocess.trace import iter_phase_changes
        if not trace:
            return
        if not self._trace_topics:  # only bags with traces carry these channels
            self.recorder.add_topic(PHASE_TOPIC, "vpg_interfaces/msg/PrimitivePhase", qos_profiles_yaml(depth=50))
            self.recorder.add_topic(CONTACTS_TOPIC, "vpg_interfaces/msg/ContactState", qos_profiles_yaml(depth=10))
            self.recorder.add_topic(WRENCH_TOPIC, "geometry_msgs/msg/WrenchStamped",
                                    qos_profiles_yaml(reliable=False, depth=10))
            self._trace_topics = True
        for sample, phase in iter_phase_changes(trace, ok):
            stamp_ns = int(sample.time_ns)
            if phase is not None:
                msg = PrimitivePhase(primitive=int(sample.primitive), phase=str(phase))
                msg.header.stamp = _time_msg(stamp_ns)
                msg.header.frame_id = ROBOT_FRAME
                self._write(PHASE_TOPIC, serialize_message(msg), stamp_ns)
                if phase != sample.phase:  # the closing "done"/"failed": no new sample
                    continue
            w = np.asarray(sample.wrench, dtype=float).reshape(-1)
            if w.shape != (6,) or not np.isfinite(w).all():
                raise ValueError(f"trace sample at {stamp_ns} ns has wrench {w.tolist()}; expected 6 finite values "
                                 "(fx, fy, fz, tx, ty, tz)")
            contacts = ContactState(body_names=[c.body_name for c in sample.contacts],
                                    robot_links=[c.robot_link for c in sample.contacts],
                                    normal_force=[float(c.normal_force_n) for c in sample.contacts])
            contacts.header.stamp = _time_msg(stamp_ns)
            contacts.header.frame_id = ROBOT_FRAME
            self._write(CONTACTS_TOPIC, serialize_message(contacts), stamp_ns)
            wrench = WrenchStamped()
            wrench.header.stamp = _time_msg(stamp_ns)
            wrench.header.frame_id = "tool0"
            f, t = wrench.wrench.force, wrench.wrench.torque
            f.x, f.y, f.z, t.x, t.y, t.z = (float(v) for v in w)
            self._write(WRENCH_TOPIC, serialize_message(wrench), stamp_ns)

    def write_step(self, step, choice) -> None:
        """Both heightmaps of ``step`` (an ``episode.EpisodeStep`` from InProcessCell), its trace
        (``write_trace``, when it carries one) and its Transition message."""
        from rclpy.serialization import serialize_message
        from vpg_interfaces.msg import Action, Transition
        self.write_heightmap(step.before)
        self.write_trace(getattr(step, "trace", None), bool(getattr(step, "ok", True)))
        self.write_heightmap(step.after)
        target = choice.target
        action = Action(primitive=int(choice.primitive), pixel_row=int(choice.row), pixel_col=int(choice.col),
                        rotation_index=int(choice.rotation), angle=float(choice.angle_rad),
                        q_value=float(choice.q_value), explored=bool(choice.explored),
                        grasp_depth=float(choice.grasp_depth_m),
                        heightmap_stamp=_time_msg(step.before.stamp_ns))
        action.pose.header.frame_id = ROBOT_FRAME
        action.pose.pose.position.x, action.pose.pose.position.y = target.x_m, target.y_m
        action.pose.pose.position.z = target.z_m
        (action.pose.pose.orientation.x, action.pose.pose.orientation.y, action.pose.pose.orientation.z,
         action.pose.pose.orientation.w) = target.quaternion_xyzw
        msg = Transition(action=action, reward=float(step.reward), grasp_success=bool(step.grasp_success),
                         change_detected=bool(step.change_detected), gripper_width=float(step.gripper_width_m),
                         heightmap_before_stamp=_time_msg(step.before.stamp_ns),
                         heightmap_after_stamp=_time_msg(step.after.stamp_ns),
                         max_force=float(getattr(step.score, "max_force_n", 0.0) or 0.0),
                         contact_stop=bool(getattr(step.score, "contact_stop", False)))
        msg.header.stamp = _time_msg(step.after.stamp_ns)
        msg.header.frame_id = ROBOT_FRAME
        self._write(TRANSITION_TOPIC, serialize_message(msg), step.after.stamp_ns)

    def close(self) -> None:
        self.recorder.close()
