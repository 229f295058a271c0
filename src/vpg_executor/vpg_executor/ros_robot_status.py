"""The UR driver's status topics, for the executor's safety gate (the ROS side of
``robot_ready``): program running, robot mode, safety mode and speed scaling, each subscribed with
the QoS the driver offers (``vpg_perception.ur_driver_interface``), on the node the caller gives (the backend's
hidden node, whose own thread sees a stop within one callback)."""
from __future__ import annotations

import threading

from vpg_perception import ur_driver_interface as ur

from .robot_ready import OperatorLatch, RobotNotReady, RobotStatus, not_ready_reason, REARM_SERVICE


class RobotStatusMonitor:
    """Keeps the latest RobotStatus and the operator latch.

    ``check(label)`` raises RobotNotReady before a motion that may not start (and trips the latch
    when the robot is not ready); ``stop_reason()`` says why a running motion must end (the robot
    stopped); ``scaling()`` is the speed scaling fraction for scaled deadlines."""

    def __init__(self, node):
        self._lock = threading.Lock()
        self._status = RobotStatus()
        self.latch = OperatorLatch()
        latched = ur.LATCHED_STATUS_QOS
        node.create_subscription(ur.PROGRAM_RUNNING_TYPE, ur.PROGRAM_RUNNING_TOPIC, self._program_callback, latched)
        node.create_subscription(ur.ROBOT_MODE_TYPE, ur.ROBOT_MODE_TOPIC, self._robot_mode_callback, latched)
        node.create_subscription(ur.SAFETY_MODE_TYPE, ur.SAFETY_MODE_TOPIC, self._safety_mode_callback, latched)
        node.create_subscription(ur.SPEED_SCALING_TYPE, ur.SPEED_SCALING_TOPIC, self._scaling_callback,
                                 ur.SPEED_SCALING_QOS)

    def _update(self, **changes) -> None:
        with self._lock:
            self._status = RobotStatus(**{**self._status.__dict__, **changes})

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
        return self.latch.rearm(self.status())
