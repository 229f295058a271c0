"""The UR controller and driver state that sim_node offers as a stand-in (pure Python, no ROS).

What a real UR5 with the External Control program and the UR ROS 2 driver (jazzy) reports and does,
as far as the executor can see it; docs/ur_driver_standin.md gives each fact's upstream source.

- Program state: STOPPED, PLAYING or PAUSED. ``robot_program_running`` is true while PLAYING or
  PAUSED: a pause keeps the External Control program (and its connection) alive, so the
  controller_stopper leaves the trajectory controller active and a paused trajectory continues on
  play. STOPPED deactivates the trajectory controller: its trajectory is gone, the arm holds.
- Speed scaling (fraction here, percent on the topic): the pendant slider, 0 while the program is
  paused or the robot cannot move (safety mode other than NORMAL/REDUCED, robot mode not RUNNING),
  ramping up by 1 % of full speed per control cycle after a play from PAUSED (the driver's
  pausing_ramp_up_increment_).
- A protective stop (the contact force above the safety limit) pauses the program and leaves the
  safety mode in PROTECTIVE_STOP until ``unlock_protective_stop``, which the controller refuses
  within 5 s of the stop; the program then stays paused until ``play``.
- Dashboard answers: success and the dashboard server's reply as the driver forwards it, or the URCL
  client's "Expected: <reply>, but received: <what came>" on a refusal.

All times are simulated seconds; the caller passes "now". The caller holds any lock.
"""
from __future__ import annotations

import collections
import dataclasses
import math

from vpg_perception.ur_driver_interface import (PROTECTIVE_STOP_UNLOCK_DELAY_S, ROBOT_MODE_IDLE, ROBOT_MODE_NAMES,
                                               ROBOT_MODE_POWER_OFF, ROBOT_MODE_RUNNING, SAFETY_MODE_NAMES,
                                               SAFETY_MODE_NORMAL, SAFETY_MODE_PROTECTIVE_STOP, SAFETY_MODES_MOVING,
                                               SPEED_SCALING_FULL, robot_mode_name, safety_mode_name)

PROGRAM_STOPPED, PROGRAM_PLAYING, PROGRAM_PAUSED = "STOPPED", "PLAYING", "PAUSED"
# The driver's pausing_ramp_up_increment_ (ur_robot_driver/src/hardware_interface.cpp): the speed
# scaling a resumed program gains per control cycle.
RAMP_UP_PER_CYCLE = 0.01
# Dashboard server replies (Universal_Robots_Client_Library, dashboard_client_implementation_g5.cpp,
# and the UR Dashboard Server manual).
REPLY_PLAY, REPLY_PAUSE, REPLY_STOP = "Starting program", "Pausing program", "Stopped"
REPLY_UNLOCK = "Protective stop releasing"
REPLY_UNLOCK_TOO_EARLY = ("Cannot unlock protective stop until 5s after occurrence. "
                          "Always inspect cause of protective stop before unlocking")
REPLY_POWER_ON, REPLY_POWER_OFF, REPLY_BRAKE_RELEASE = "Powering on", "Powering off", "Brake releasing"


@dataclasses.dataclass(frozen=True)
class StandInSettings:
    """``protective_stop_force_n``: the safety configuration's force limit (UR5 factory default,
    Normal mode: 150 N); 0 = never stop. The stop acts on the mean |F| of the last ``force_window``
    samples (control cycles), as the robot's force estimate is filtered, not one contact spike.
    ``control_rate_hz``: the UR controller's cycle (CB3 125 Hz, e-series 500 Hz), the ramp-up's step."""

    protective_stop_force_n: float = 150.0
    force_window: int = 3
    control_rate_hz: float = 125.0
    unlock_delay_s: float = PROTECTIVE_STOP_UNLOCK_DELAY_S

    def __post_init__(self):
        check_force_limit(self.protective_stop_force_n)
        if self.force_window < 1:
            raise ValueError(f"force_window must be >= 1 sample, got {self.force_window}")
        if not self.control_rate_hz > 0:
            raise ValueError(f"control_rate_hz must be > 0, got {self.control_rate_hz}")
        if self.unlock_delay_s < 0:
            raise ValueError(f"unlock_delay_s must be >= 0, got {self.unlock_delay_s}")


@dataclasses.dataclass(frozen=True)
class DashboardAnswer:
    """A std_srvs/Trigger answer as the driver's dashboard_client gives it."""

    success: bool
    message: str


@dataclasses.dataclass(frozen=True)
class Status:
    """What io_and_status_controller publishes (each on change)."""

    program_running: bool
    robot_mode: int
    safety_mode: int


def check_slider_percent(value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= float(value) <= 100.0:
        raise ValueError(f"speed_slider_percent must be a number from 0 to 100 (the pendant's speed slider, %), "
                         f"got {value!r}")
    return float(value)


def check_safety_mode(value) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value not in SAFETY_MODE_NAMES:
        raise ValueError(f"safety_mode must be one of ur_dashboard_msgs/SafetyMode's values "
                         f"{', '.join(f'{k} {n}' for k, n in SAFETY_MODE_NAMES.items())}; got {value!r}")
    return int(value)


def check_robot_mode(value) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value not in ROBOT_MODE_NAMES:
        raise ValueError(f"robot_mode must be one of ur_dashboard_msgs/RobotMode's values "
                         f"{', '.join(f'{k} {n}' for k, n in ROBOT_MODE_NAMES.items())}; got {value!r}")
    return int(value)


def check_force_limit(value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
        raise ValueError(f"protective_stop_force_n must be a force >= 0 N (0 = no protective stop), got {value!r}")
    return float(value)


def _refused(expected: str, received: str) -> DashboardAnswer:
    # The URCL client's UnexpectedResponse text, which the driver puts in the Trigger message.
    return DashboardAnswer(False, f"Expected: {expected}, but received: {received}")


class UrDriverState:
    """The stand-in's robot: program, robot and safety mode, speed scaling, protective stop."""

    def __init__(self, settings: StandInSettings = StandInSettings(), program_running: bool = True,
                 robot_mode: int = ROBOT_MODE_RUNNING, safety_mode: int = SAFETY_MODE_NORMAL,
                 slider_percent: float = 100.0, now_s: float = 0.0):
        self.settings = settings
        self._robot_mode = check_robot_mode(robot_mode)
        self._safety_mode = check_safety_mode(safety_mode)
        self._slider = check_slider_percent(slider_percent) / 100.0
        # A program cannot run on a robot that cannot move; it would start paused.
        self._program = PROGRAM_STOPPED
        if program_running and self._robot_mode == ROBOT_MODE_RUNNING:
            self._program = PROGRAM_PLAYING if self._safety_mode in SAFETY_MODES_MOVING else PROGRAM_PAUSED
        self._ramp: float | None = None  # the ramp-up's scaling while one runs
        self._stopped_at_s = now_s if self._safety_mode == SAFETY_MODE_PROTECTIVE_STOP else None
        self._forces: collections.deque = collections.deque(maxlen=settings.force_window)
        # After a release the stop re-arms only once the force has fallen below the limit: the arm
        # still presses where it stopped, and must be able to move away (on a real UR the operator
        # would free-drive or jog it clear).
        self._force_armed = True
        # Counters the sim compares between steps: how often the trajectory controller was
        # deactivated (drop the trajectory, hold), and how often the arm had to stop where it is.
        self.deactivations = 0
        self.halts = 0
        self.last_event = ""

    # --- what the driver reports -----------------------------------------------------------
    @property
    def program_state(self) -> str:
        return self._program

    @property
    def program_running(self) -> bool:
        return self._program != PROGRAM_STOPPED

    @property
    def controller_active(self) -> bool:
        """The scaled trajectory controller takes trajectories (controller_stopper follows the program)."""
        return self.program_running

    @property
    def robot_mode(self) -> int:
        return self._robot_mode

    @property
    def safety_mode(self) -> int:
        return self._safety_mode

    @property
    def slider_percent(self) -> float:
        return self._slider * 100.0

    @property
    def can_move(self) -> bool:
        return self._robot_mode == ROBOT_MODE_RUNNING and self._safety_mode in SAFETY_MODES_MOVING

    @property
    def speed_scaling(self) -> float:
        """The factor (0..1) trajectory time advances by: the hardware's speed_scaling_factor."""
        if self._program == PROGRAM_PAUSED or not self.can_move:
            return 0.0
        if self._ramp is not None:
            return min(self._ramp, self._slider)
        return self._slider

    @property
    def speed_scaling_percent(self) -> float:
        return self.speed_scaling * SPEED_SCALING_FULL

    def status(self) -> Status:
        return Status(self.program_running, self._robot_mode, self._safety_mode)

    # --- time --------------------------------------------------------------------------------
    def advance(self, dt_s: float) -> None:
        """Let ``dt_s`` simulated seconds pass (the ramp-up after a resume)."""
        if self._ramp is None or self._program != PROGRAM_PLAYING or not self.can_move:
            return
        self._ramp += RAMP_UP_PER_CYCLE * dt_s * self.settings.control_rate_hz
        if self._ramp >= self._slider:
            self._ramp = None

    def check_force(self, force_n: float, now_s: float) -> bool:
        """One control cycle's contact |F| (N); True when it raised a protective stop."""
        self._forces.append(float(force_n))
        limit = self.settings.protective_stop_force_n
        if limit <= 0 or not self.can_move or len(self._forces) < self._forces.maxlen:
            return False
        mean = sum(self._forces) / len(self._forces)
        if mean <= limit:
            self._force_armed = True
            return False
        if not self._force_armed:
            return False
        self._enter_safety_mode(SAFETY_MODE_PROTECTIVE_STOP, now_s,
                                f"protective stop: contact force {mean:.0f} N over the limit {limit:g} N")
        return True

    # --- dashboard ---------------------------------------------------------------------------
    def play(self) -> DashboardAnswer:
        if not self.can_move:
            return _refused(REPLY_PLAY, "Failed to execute: play")
        if self._program == PROGRAM_PAUSED:
            self._ramp = 0.0
        self._program = PROGRAM_PLAYING
        self.last_event = "program playing"
        return DashboardAnswer(True, REPLY_PLAY)

    def pause(self) -> DashboardAnswer:
        if self._program != PROGRAM_PLAYING:
            return _refused(REPLY_PAUSE, "Failed to execute: pause")
        self._pause("program paused")
        return DashboardAnswer(True, REPLY_PAUSE)

    def stop(self) -> DashboardAnswer:
        if self._program == PROGRAM_STOPPED:
            return _refused(REPLY_STOP, "Failed to execute: stop")
        self._stop_program("program stopped")
        return DashboardAnswer(True, REPLY_STOP)

    def unlock_protective_stop(self, now_s: float) -> DashboardAnswer:
        if self._safety_mode != SAFETY_MODE_PROTECTIVE_STOP:
            return DashboardAnswer(True, REPLY_UNLOCK)
        if self._stopped_at_s is not None and now_s - self._stopped_at_s < self.settings.unlock_delay_s:
            return _refused(REPLY_UNLOCK, REPLY_UNLOCK_TOO_EARLY)
        self._release()
        self.last_event = "protective stop unlocked; the program stays paused until play"
        return DashboardAnswer(True, REPLY_UNLOCK)

    def power_on(self) -> DashboardAnswer:
        if self._robot_mode == ROBOT_MODE_POWER_OFF:
            self._robot_mode = ROBOT_MODE_IDLE
            self.last_event = "powered on (brakes engaged)"
        return DashboardAnswer(True, REPLY_POWER_ON)

    def power_off(self) -> DashboardAnswer:
        self.set_robot_mode(ROBOT_MODE_POWER_OFF)
        return DashboardAnswer(True, REPLY_POWER_OFF)

    def brake_release(self) -> DashboardAnswer:
        # The driver's comment: a powered-off robot is powered on on the way.
        if self._robot_mode in (ROBOT_MODE_POWER_OFF, ROBOT_MODE_IDLE):
            self._robot_mode = ROBOT_MODE_RUNNING
            self.last_event = "brakes released"
        return DashboardAnswer(True, REPLY_BRAKE_RELEASE)

    # --- test hooks (what the pendant, a safeguard or an e-stop would do) ---------------------
    def set_slider_percent(self, percent: float) -> None:
        self._slider = check_slider_percent(percent) / 100.0
        if self._ramp is not None and self._ramp >= self._slider:
            self._ramp = None

    def set_safety_mode(self, mode: int, now_s: float) -> None:
        mode = check_safety_mode(mode)
        if mode == self._safety_mode:
            return
        if mode in SAFETY_MODES_MOVING:
            self._release(mode)
            self.last_event = f"safety mode {safety_mode_name(mode)}; a paused program stays paused until play"
        else:
            self._enter_safety_mode(mode, now_s, f"safety mode {safety_mode_name(mode)}")

    def set_robot_mode(self, mode: int) -> None:
        mode = check_robot_mode(mode)
        if mode == self._robot_mode:
            return
        self._robot_mode = mode
        if mode != ROBOT_MODE_RUNNING:
            # Brakes on or power gone: the program ends, the controller stopper deactivates.
            self._ramp = None
            if self._program != PROGRAM_STOPPED:
                self._stop_program(f"robot mode {robot_mode_name(mode)}: program stopped")
            self.halts += 1
        self.last_event = f"robot mode {robot_mode_name(mode)}"

    # --- internals ---------------------------------------------------------------------------
    def _enter_safety_mode(self, mode: int, now_s: float, event: str) -> None:
        # A protective stop, safeguard stop or e-stop pauses the program (it is not stopped: on play
        # after the release, the robot carries on with what it was doing) and stops the arm.
        self._safety_mode = mode
        self._stopped_at_s = now_s
        if self._program == PROGRAM_PLAYING:
            self._pause(event)
        self.halts += 1
        self.last_event = event

    def _release(self, mode: int = SAFETY_MODE_NORMAL) -> None:
        self._safety_mode = mode
        self._stopped_at_s = None
        self._forces.clear()
        self._force_armed = False

    def _pause(self, event: str) -> None:
        self._program = PROGRAM_PAUSED
        self._ramp = None
        self.last_event = event

    def _stop_program(self, event: str) -> None:
        self._program = PROGRAM_STOPPED
        self._ramp = None
        self.deactivations += 1
        self.last_event = event
