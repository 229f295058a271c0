"""SimRunner scheduling and pacing with a fake cell and a fake clock (no physics)."""
import pytest

from vpg_sim_bridge.sim_runner import RunnerSettings, SimRunner


class FakeCell:
    time_step_s = 0.01

    def __init__(self):
        self.steps = 0

    @property
    def sim_time_s(self):
        return self.steps * self.time_step_s

    def step(self, n=1):
        self.steps += n


class FakeClock:
    def __init__(self):
        self.now = 0.0
        self.slept = 0.0

    def monotonic(self):
        return self.now

    def sleep(self, seconds):
        self.slept += seconds
        self.now += seconds


def test_outputs_are_due_at_their_sim_time_rates():
    cell, clock = FakeCell(), FakeClock()
    runner = SimRunner(cell, RunnerSettings(real_time_factor=0.0, clock_rate_hz=100, joint_state_rate_hz=50,
                                            camera_rate_hz=10, scene_state_rate_hz=2), clock.monotonic, clock.sleep)
    counts = {"clock": 0, "joint_states": 0, "camera": 0, "scene_state": 0}
    for _ in range(100):  # one simulated second
        due = runner.tick()
        runner.pace()
        for name in counts:
            counts[name] += getattr(due, name)
    assert counts == {"clock": 100, "joint_states": 50, "camera": 10, "scene_state": 2}
    assert clock.slept == 0.0


def test_pacing_holds_the_real_time_factor():
    cell, clock = FakeCell(), FakeClock()
    runner = SimRunner(cell, RunnerSettings(real_time_factor=2.0), clock.monotonic, clock.sleep)
    for _ in range(100):
        runner.tick()
        runner.pace()
    assert clock.now == pytest.approx(0.5)  # 1 s simulated at twice real time


def test_negative_real_time_factor_is_refused():
    with pytest.raises(ValueError, match="real_time_factor"):
        RunnerSettings(real_time_factor=-1.0)


def test_the_wrench_is_due_at_the_controller_rate_between_240_hz_physics_steps():
    cell, clock = FakeCell(), FakeClock()
    cell.time_step_s = 1.0 / 240.0
    runner = SimRunner(cell, RunnerSettings(real_time_factor=0.0), clock.monotonic, clock.sleep)
    assert runner.settings.wrench_rate_hz == 125.0
    stamps = []
    for _ in range(240 * 2):  # two simulated seconds
        if runner.tick().wrench:
            stamps.append(cell.sim_time_s)
    assert len(stamps) == 250
    # One sample per 8 ms slot, taken at the first physics step at or after it: never more than a
    # slot plus a physics step apart, and never two in one step.
    gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    assert max(gaps) <= 1.0 / 125.0 + cell.time_step_s + 1e-9 and min(gaps) >= cell.time_step_s - 1e-9


def test_non_positive_wrench_rate_is_refused():
    with pytest.raises(ValueError, match="wrench_rate_hz"):
        RunnerSettings(wrench_rate_hz=0.0)
