"""The sim node's loop without ROS: steps the cell, paces it, says which outputs are due.

Rates are in simulated time, so a slow render never changes trajectory timing: the physics and the
trajectory follower only see simulated time, and a frame is rendered between steps when due. With
``real_time_factor`` > 0 the loop sleeps whenever simulated time runs ahead of wall time times the
factor; 0 runs as fast as the CPU allows.
"""
from __future__ import annotations

import dataclasses
import time


@dataclasses.dataclass(frozen=True)
class RunnerSettings:
    """Loop rates (Hz of simulated time) and pacing; see config/sim_cell.yaml ``sim_node``."""

    real_time_factor: float = 1.0
    clock_rate_hz: float = 100.0
    joint_state_rate_hz: float = 50.0
    camera_rate_hz: float = 10.0
    scene_state_rate_hz: float = 2.0
    # The UR controller's 125 Hz (its force_torque_sensor_broadcaster runs in that loop); the
    # wrench and /sim/contacts share it.
    wrench_rate_hz: float = 125.0

    def __post_init__(self):
        if self.real_time_factor < 0:
            raise ValueError(f"real_time_factor must be >= 0 (0 = unlimited), got {self.real_time_factor}")
        for name in ("clock_rate_hz", "joint_state_rate_hz", "camera_rate_hz", "scene_state_rate_hz",
                     "wrench_rate_hz"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")


@dataclasses.dataclass
class DueOutputs:
    """Which outputs to publish after a tick."""

    clock: bool = False
    joint_states: bool = False
    camera: bool = False
    scene_state: bool = False
    wrench: bool = False


class _Schedule:
    def __init__(self, rate_hz: float, start_s: float):
        self.period_s = 1.0 / rate_hz
        self.next_s = start_s + self.period_s

    def due(self, now_s: float) -> bool:
        if now_s + 1e-12 < self.next_s:
            return False
        # Skip missed slots rather than bursting to catch up.
        self.next_s += self.period_s * max(1, int((now_s - self.next_s) / self.period_s) + 1)
        return True


class SimRunner:
    """Advances ``cell`` one physics step per tick; ``pace`` sleeps to hold the real-time factor."""

    def __init__(self, cell, settings: RunnerSettings = RunnerSettings(), monotonic=time.monotonic, sleep=time.sleep):
        self.cell = cell
        self.settings = settings
        self._monotonic, self._sleep = monotonic, sleep
        now = cell.sim_time_s
        self._schedules = {name: _Schedule(getattr(settings, f"{name}_rate_hz"), now)
                           for name in ("clock", "joint_state", "camera", "scene_state", "wrench")}
        self.resync()

    def set_real_time_factor(self, factor: float) -> None:
        """Change the pacing (>= 0, 0 = unlimited) from now on."""
        self.settings = dataclasses.replace(self.settings, real_time_factor=float(factor))
        self.resync()

    def measured_factor(self) -> float:
        """Simulated seconds per wall second since the last resync."""
        wall = self._monotonic() - self._wall0
        return (self.cell.sim_time_s - self._sim0) / wall if wall > 0 else 0.0

    def resync(self) -> None:
        """Restart pacing from now (after a reset or a pause, so the loop does not race to catch up)."""
        self._wall0 = self._monotonic()
        self._sim0 = self.cell.sim_time_s

    def tick(self) -> DueOutputs:
        """One physics step, then which outputs are due at the new simulated time."""
        self.cell.step(1)
        now = self.cell.sim_time_s
        return DueOutputs(clock=self._schedules["clock"].due(now),
                          joint_states=self._schedules["joint_state"].due(now),
                          camera=self._schedules["camera"].due(now),
                          scene_state=self._schedules["scene_state"].due(now),
                          wrench=self._schedules["wrench"].due(now))

    def pace(self) -> None:
        """Sleep while simulated time is ahead of wall time x real_time_factor."""
        factor = self.settings.real_time_factor
        if factor <= 0:
            return
        ahead_s = (self.cell.sim_time_s - self._sim0) / factor - (self._monotonic() - self._wall0)
        if ahead_s > 0:
            self._sleep(ahead_s)
        elif ahead_s < -0.5:
            # Far behind (a reset, a long render): do not race; run at the factor from here on.
            self.resync()
