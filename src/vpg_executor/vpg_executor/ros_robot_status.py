"""The UR driver's status topics, for the executor's safety gate (the ROS side of
``robot_ready``): program running, robot mode, safety mode and speed scaling, each subscribed with
the QoS the driver offers (``vpg_perception.ur_driver_interface``), on the node the caller gives (the backend's
hidden node, whose own thread sees a stop within one callback)."""
from __future__ import annotations

import threading
import time

from vpg_perception import ur_driver_interface as ur

from .robot_ready import OperatorLatch, RobotNotReady, RobotStatus, not_ready_reason, REARM_SERVICE
from vpg_perception.ros_names import in_cell

# How long the first motion waits for the driver's status after start-up (wall s).
FIRST_STATUS_WAIT_S = 15.0
# While a latched status has not been heard, a fresh reader is added this often (wall s): Fast DDS
# now and then never delivers a transient-local sample to a reader that matched during start-up
# (eProsima/Fast-DDS#3822; seen here through a discovery server), and the driver publishes these
# topics only on change, so the reader that missed it would wait for the next change.
STATUS_RESUBSCRIBE_S = 3.0


class RobotStatusMonitor:
    """Keeps the latest RobotStatus and the operator latch.

    ``check(label)`` raises RobotNotReady before a motion that may not start (and trips the latch
    when the robot is not ready); ``stop_reason()`` says why a running motion must end (the robot
    stopped); ``scaling()`` is the speed scaling fraction for scaled deadlines."""

    def __init__(self, node):
        self._lock = threading.Lock()
        self._heard = threading.Condition(self._lock)
        self._status = RobotStatus()
        self.latch = OperatorLatch()
        self._node = node
        self.resubscriptions = 0
        for field in self._LATCHED:
            self._subscribe_latched(field)
        node.create_subscription(ur.SPEED_SCALING_TYPE, in_cell(ur.SPEED_SCALING_TOPIC), self._scaling_callback,
                                 ur.SPEED_SCALING_QOS)

    # RobotStatus field -> (message type, topic, callback name) of the driver's latched status topics.
    _LATCHED = {"program_running": ("PROGRAM_RUNNING_TYPE", "PROGRAM_RUNNING_TOPIC", "_program_callback"),
                "robot_mode": ("ROBOT_MODE_TYPE", "ROBOT_MODE_TOPIC", "_robot_mode_callback"),
                "safety_mode": ("SAFETY_MODE_TYPE", "SAFETY_MODE_TOPIC", "_safety_mode_callback")}

    def _subscribe_latched(self, field: str) -> None:
        type_name, topic_name, callback = self._LATCHED[field]
        self._node.create_subscription(getattr(ur, type_name), in_cell(getattr(ur, topic_name)),
                                       getattr(self, callback), ur.LATCHED_STATUS_QOS)

    def _missing(self) -> list[str]:
        return [field for field in self._LATCHED if getattr(self._status, field) is None]

    def _update(self, **changes) -> None:
        with self._heard:
            self._status = RobotStatus(**{**self._status.__dict__, **changes})
            self._heard.notify_all()

    def _wait_first_status(self, timeout_s: float) -> None:
        """Wait until the driver's three latched status topics have each been heard once (at most
        ``timeout_s``): a goal may come as soon as the graph's services are discovered, before this
        node has matched the driver's topics (seconds through a discovery server). Not heard yet is
        not a stop; not heard after the wait is refused and latched as before."""
        deadline = time.monotonic() + timeout_s
        resubscribe_at = time.monotonic() + STATUS_RESUBSCRIBE_S
        with self._heard:
            while self._missing():
                now = time.monotonic()
                if now >= deadline:
                    return
                if now >= resubscribe_at:
                    self._node.get_logger().warning(
                        f"no UR {', '.join(self._missing())} heard yet: listening with a fresh reader")
                    for field in self._missing():
                        self._subscribe_latched(field)
                        self.resubscriptions += 1
                    resubscribe_at = now + STATUS_RESUBSCRIBE_S
                self._heard.wait(timeout=min(deadline, resubscribe_at) - now)

    def _program_callback(self, msg) -> None:
        self._update(program_running=bool(msg.data))

    def _robot_mode_callback(self, msg) -> None:
        self._update(robot_mode=int(msg.mode))

    def _safety_mode_callback(self, msg) -> None:
        self._update(safety_mode=int(msg.mode))

    def _scaling_callback(self, msg) -> None:
        self._update(speed_scaling=float(msg.data) / ur.SPEED_SCALING_FULL)

    def status(self) -> RobotStatus:
        with self._lock:
            return self._status

    def scaling(self) -> float | None:
        return self.status().speed_scaling

    def check(self, label: str) -> None:
        refusal = self.latch.refusal(label)
        if refusal is not None:
            raise refusal
        self._wait_first_status(FIRST_STATUS_WAIT_S)
        why = not_ready_reason(self.status())
        if why is not None:
            self.latch.trip(why)
            raise RobotNotReady(f"{label} refused: {why}; nothing was sent. When the cell is safe, call {REARM_SERVICE}")

    def stop_reason(self) -> str | None:
        """Why the robot stopped (latching it), or None while it may move."""
        why = not_ready_reason(self.status())
        if why is not None:
            self.latch.trip(why)
        return why

    def rearm(self) -> tuple[bool, str]:
        # A latch tripped because the status never came: listen afresh before judging the robot.
        self._wait_first_status(FIRST_STATUS_WAIT_S)
        return self.latch.rearm(self.status())
