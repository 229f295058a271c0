"""Whether the robot may move, as a pure library (no rclpy; the ROS side feeds it the UR driver's
status topics): the readiness rule, the "needs operator" latch, and trajectory time that follows
speed scaling.

The rule: a motion is sent only while the External Control program runs, the robot mode is
RUNNING and the safety mode NORMAL. Any of them lost (program stopped, protective stop, e-stop,
power off) while a motion runs, or found lost before one, trips the latch: from then on nothing
moves, the gripper included, until an operator re-arms (``OperatorLatch.rearm``, behind the
executor's ``/vpg/rearm`` service), and re-arming is refused while the robot is not ready. A pause
(speed scaling 0, the program still running) is not a stop: the controller holds the trajectory
and goes on when the operator resumes it.

Why a latch: when the program stops, the UR driver's controller_stopper deactivates the trajectory
controller and topic trajectories are dropped silently; when the operator presses Play again, the
next trajectory would move the arm, possibly with the operator still in the cell.
"""
from __future__ import annotations

import dataclasses
import threading

from vpg_perception.ur_driver_interface import (DASHBOARD_PLAY, PROGRAM_RUNNING_TOPIC, ROBOT_MODE_RUNNING,
                                                ROBOT_MODE_TOPIC, SAFETY_MODE_NORMAL, SAFETY_MODE_TOPIC,
                                                robot_mode_name, safety_mode_name)

from .motion import MotionError

REARM_SERVICE = "/vpg/rearm"


class RobotNotReady(MotionError):
    """A motion was refused or ended because the robot may not move; the message says why and
    what the operator does next."""


@dataclasses.dataclass(frozen=True)
class RobotStatus:
    """What the driver last reported; None where nothing came yet. ``speed_scaling`` is a
    fraction (the driver publishes percent)."""

    program_running: bool | None = None
    robot_mode: int | None = None
    safety_mode: int | None = None
    speed_scaling: float | None = None


def not_ready_reason(status: RobotStatus) -> str | None:
    """Why the robot may not move now, or None when it may."""
    if status.program_running is None:
        return (f"no {PROGRAM_RUNNING_TOPIC} received (is the UR driver running, with its "
                "io_and_status_controller active?)")
    if not status.program_running:
        return f"the External Control program is not running (press Play on the pendant or call {DASHBOARD_PLAY})"
    if status.robot_mode is None:
        return f"no {ROBOT_MODE_TOPIC} received"
    if status.robot_mode != ROBOT_MODE_RUNNING:
        return f"robot mode is {robot_mode_name(status.robot_mode)}, not RUNNING (power on and release the brakes)"
    if status.safety_mode is None:
        return f"no {SAFETY_MODE_TOPIC} received"
    # REDUCED too: the rule, and a cell tuned at full speed should not run on reduced limits unseen.
    if status.safety_mode != SAFETY_MODE_NORMAL:
        return f"safety mode is {safety_mode_name(status.safety_mode)}, not NORMAL"
    return None


class OperatorLatch:
    """Set by any stop; only ``rearm`` clears it, and only while the robot is ready. Thread-safe."""

    def __init__(self):
        self._lock = threading.Lock()
        self._reason: str | None = None
        self.trips = 0

    @property
    def reason(self) -> str | None:
        with self._lock:
            return self._reason

    def trip(self, reason: str) -> None:
        with self._lock:
            if self._reason is None:
                self._reason = reason
                self.trips += 1

    def refusal(self, label: str) -> RobotNotReady | None:
        """The error refusing ``label`` while latched, or None."""
        reason = self.reason
        if reason is None:
            return None
        return RobotNotReady(f"{label} refused: the executor needs an operator since {reason}; nothing was sent. "
                             f"Make the cell safe, then call {REARM_SERVICE}")

    def rearm(self, status: RobotStatus) -> tuple[bool, str]:
        """Clear the latch if the robot is ready now: (cleared, what to tell the operator)."""
        why = not_ready_reason(status)
        with self._lock:
            if why is not None:
                return False, f"not re-armed: {why}"
            previous, self._reason = self._reason, None
        return True, "re-armed" + (f" (was: {previous})" if previous else "; it was not latched")


class ScaledClock:
    """Trajectory time as the UR's scaled controller counts it: node time advanced by the speed
    scaling in force (slider x pause). Deadlines measured in it do not run out while the operator
    slows or pauses the arm. ``scaling`` None (no speed scaling topic) counts as 1."""

    def __init__(self, now_s: float):
        self._last_s = now_s
        self.time_s = 0.0

    def advance(self, now_s: float, scaling: float | None) -> float:
        dt = max(0.0, now_s - self._last_s)
        self._last_s = now_s
        self.time_s += dt * (1.0 if scaling is None else min(max(scaling, 0.0), 1.0))
        return self.time_s
