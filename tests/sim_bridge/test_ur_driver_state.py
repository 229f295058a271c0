"""The UR driver stand-in's state machine (no ROS) and the cell's scaled trajectory time (PyBullet)."""
import numpy as np
import pytest

from sim_fixtures import cell  # noqa: F401 (fixture)
from vpg_perception import ur_driver_interface as ur
from vpg_sim_bridge.ur_driver_state import (PROGRAM_PAUSED, PROGRAM_PLAYING, PROGRAM_STOPPED, REPLY_UNLOCK_TOO_EARLY,
                                            StandInSettings, Status, UrDriverState,
                                            check_slider_percent)

CYCLE_S = 1.0 / 125.0


def stopped_by_force(now_s=10.0, **kwargs) -> UrDriverState:
    state = UrDriverState(StandInSettings(protective_stop_force_n=150.0, force_window=3), **kwargs)
    for _ in range(3):
        state.check_force(400.0, now_s)
    return state


def test_mode_constants_are_the_messages_constants():
    from ur_dashboard_msgs.msg import RobotMode, SafetyMode
    for value, name in ur.ROBOT_MODE_NAMES.items():
        assert getattr(RobotMode, name) == value
    for value, name in ur.SAFETY_MODE_NAMES.items():
        assert getattr(SafetyMode, name) == value
    for names, msg in ((ur.ROBOT_MODE_NAMES, RobotMode), (ur.SAFETY_MODE_NAMES, SafetyMode)):
        constants = {n for n in dir(msg) if n.isupper() and isinstance(getattr(msg, n), int)}
        assert constants == set(names.values())


def test_ready_robot_plays_at_full_speed():
    state = UrDriverState()
    assert (state.program_state, state.program_running, state.controller_active) == (PROGRAM_PLAYING, True, True)
    assert state.status() == Status(True, ur.ROBOT_MODE_RUNNING, ur.SAFETY_MODE_NORMAL)
    assert state.speed_scaling_percent == 100.0


def test_slider_sets_the_scaling_and_is_checked():
    state = UrDriverState(slider_percent=30)
    assert state.speed_scaling == pytest.approx(0.3)
    state.set_slider_percent(55.5)
    assert state.speed_scaling_percent == pytest.approx(55.5)
    for bad in (-1, 100.5, "fast", True, float("nan")):
        with pytest.raises(ValueError, match="speed_slider_percent must be a number from 0 to 100"):
            check_slider_percent(bad)


def test_pause_freezes_and_play_ramps_back_up_one_percent_per_cycle():
    state = UrDriverState(slider_percent=50)
    answer = state.pause()
    assert answer.success and answer.message == "Pausing program"
    # A paused program keeps its connection: still "running", controller active, scaling 0.
    assert (state.program_state, state.program_running, state.speed_scaling) == (PROGRAM_PAUSED, True, 0.0)
    assert not state.pause().success
    assert state.play().message == "Starting program"
    assert state.speed_scaling == 0.0
    state.advance(10 * CYCLE_S)
    assert state.speed_scaling == pytest.approx(0.10)
    state.advance(100 * CYCLE_S)
    assert state.speed_scaling == pytest.approx(0.50)


def test_stop_deactivates_the_controller_and_play_restarts_without_ramp():
    state = UrDriverState()
    assert state.stop().message == "Stopped"
    assert (state.program_running, state.controller_active, state.deactivations) == (False, False, 1)
    refused = state.stop()
    assert not refused.success and refused.message == "Expected: Stopped, but received: Failed to execute: stop"
    assert state.play().success
    assert state.program_state == PROGRAM_PLAYING and state.speed_scaling == 1.0


def test_program_stopped_at_start():
    state = UrDriverState(program_running=False)
    assert state.status().program_running is False and not state.controller_active


def test_force_over_the_limit_raises_a_protective_stop_that_pauses_the_program():
    state = UrDriverState(StandInSettings(protective_stop_force_n=150.0, force_window=3))
    # One spike is not enough: the mean of the window decides.
    assert not state.check_force(300.0, 1.0)
    assert not state.check_force(10.0, 1.0)
    assert not state.check_force(10.0, 1.0)
    assert state.safety_mode == ur.SAFETY_MODE_NORMAL
    state = stopped_by_force(now_s=10.0)
    assert state.safety_mode == ur.SAFETY_MODE_PROTECTIVE_STOP
    assert (state.program_state, state.program_running, state.speed_scaling, state.halts) == (PROGRAM_PAUSED, True, 0.0, 1)
    assert "400 N over the limit 150 N" in state.last_event


def test_no_protective_stop_with_limit_zero():
    state = UrDriverState(StandInSettings(protective_stop_force_n=0.0))
    for _ in range(10):
        assert not state.check_force(1e4, 0.0)


def test_unlock_only_after_five_seconds_then_play_resumes():
    state = stopped_by_force(now_s=10.0)
    refused = state.play()
    assert not refused.success and refused.message == "Expected: Starting program, but received: Failed to execute: play"
    early = state.unlock_protective_stop(14.9)
    assert not early.success and early.message == f"Expected: Protective stop releasing, but received: {REPLY_UNLOCK_TOO_EARLY}"
    assert state.safety_mode == ur.SAFETY_MODE_PROTECTIVE_STOP
    unlocked = state.unlock_protective_stop(15.0)
    assert unlocked.success and unlocked.message == "Protective stop releasing"
    # Unlocked, the program is still paused: nothing moves until play.
    assert state.safety_mode == ur.SAFETY_MODE_NORMAL and state.speed_scaling == 0.0
    assert state.play().success
    state.advance(1.0)
    assert state.speed_scaling == 1.0


def test_after_unlock_the_stop_rearms_once_the_force_has_dropped():
    state = stopped_by_force(now_s=10.0)
    assert state.unlock_protective_stop(15.0).success and state.play().success
    # Still pressing where it stopped: no new stop, so the arm can be moved clear.
    for _ in range(5):
        assert not state.check_force(400.0, 15.1)
    for _ in range(3):
        state.check_force(5.0, 15.2)
    assert [state.check_force(400.0, 16.0) for _ in range(3)] == [False, True, False]


def test_safety_mode_hook_stops_and_releases():
    state = UrDriverState()
    state.set_safety_mode(ur.SAFETY_MODE_SAFEGUARD_STOP, 3.0)
    assert state.program_state == PROGRAM_PAUSED and state.speed_scaling == 0.0 and state.halts == 1
    assert not state.play().success
    state.set_safety_mode(ur.SAFETY_MODE_NORMAL, 4.0)
    assert state.program_state == PROGRAM_PAUSED
    assert state.play().success
    with pytest.raises(ValueError, match="safety_mode must be one of"):
        state.set_safety_mode(42, 5.0)


def test_not_normal_at_start_starts_paused():
    state = UrDriverState(safety_mode=ur.SAFETY_MODE_PROTECTIVE_STOP, now_s=0.0)
    assert state.program_state == PROGRAM_PAUSED and state.speed_scaling == 0.0
    assert not state.unlock_protective_stop(1.0).success
    assert state.unlock_protective_stop(5.0).success


def test_power_off_stops_the_program_and_power_on_brake_release_come_back():
    state = UrDriverState()
    assert state.power_off().message == "Powering off"
    assert state.robot_mode == ur.ROBOT_MODE_POWER_OFF and state.program_state == PROGRAM_STOPPED
    assert not state.play().success
    assert state.power_on().message == "Powering on" and state.robot_mode == ur.ROBOT_MODE_IDLE
    assert state.brake_release().message == "Brake releasing" and state.robot_mode == ur.ROBOT_MODE_RUNNING
    assert state.play().success and state.program_running
    with pytest.raises(ValueError, match="robot_mode must be one of"):
        state.set_robot_mode(9)


def follow(cell, scale, target, duration_s=1.0):
    """Sim seconds from start until the trajectory ends at ``scale``."""
    cell.trajectory_time_scale = scale
    cell.start_trajectory([duration_s], target[None, :])
    start = cell.sim_time_s
    while cell.trajectory_active:
        cell.step()
        assert cell.sim_time_s - start < 10.0 * duration_s / max(scale, 0.05)
    return cell.sim_time_s - start


def test_trajectory_time_follows_the_scale(cell):
    target = cell.joint_positions() + np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.0])
    full = follow(cell, 1.0, target)
    slow = follow(cell, 0.3, target - np.array([0.3, 0, 0, 0, 0, 0]))
    assert full == pytest.approx(1.0, abs=2 * cell.time_step_s)
    assert slow == pytest.approx(1.0 / 0.3, abs=3 * cell.time_step_s)


def test_scale_zero_freezes_and_hold_pins_the_arm_until_time_moves(cell):
    start = cell.joint_positions()
    target = start + np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    cell.start_trajectory([1.0], target[None, :])
    cell.step(60)  # a quarter of the way
    cell.trajectory_time_scale = 0.0
    cell.hold_position()
    held = cell.joint_positions()
    cell.step(240)
    assert np.allclose(cell.joint_positions(), held, atol=2e-3) and cell.trajectory_active
    cell.trajectory_time_scale = 1.0
    while cell.trajectory_active:
        cell.step()
    cell.step(60)
    assert np.allclose(cell.joint_positions(), target, atol=1e-2)


def test_stop_trajectory_drops_it(cell):
    start = cell.joint_positions()
    cell.start_trajectory([1.0], (start + np.array([0.5, 0, 0, 0, 0, 0]))[None, :])
    cell.step(60)
    cell.stop_trajectory()
    stopped = cell.joint_positions()
    assert not cell.trajectory_active
    cell.step(240)
    assert np.allclose(cell.joint_positions(), stopped, atol=2e-2)
