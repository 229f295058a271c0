"""The safety gate's rule, latch and scaled clock (vpg_executor.robot_ready), without ROS."""
import pytest

from vpg_executor.motion import MotionError
from vpg_executor.robot_ready import (ROBOT_MODE_RUNNING, SAFETY_MODE_NORMAL, OperatorLatch, RobotNotReady,
                                      RobotStatus, ScaledClock, not_ready_reason)

READY = RobotStatus(program_running=True, robot_mode=ROBOT_MODE_RUNNING, safety_mode=SAFETY_MODE_NORMAL,
                    speed_scaling=1.0)


def test_ready_only_with_program_running_robot_running_and_safety_normal():
    assert not_ready_reason(READY) is None
    assert "robot_program_running" in not_ready_reason(RobotStatus())
    assert "not running" in not_ready_reason(RobotStatus(program_running=False, robot_mode=7, safety_mode=1))
    assert "POWER_OFF" in not_ready_reason(RobotStatus(program_running=True, robot_mode=3, safety_mode=1))
    assert "PROTECTIVE_STOP" in not_ready_reason(RobotStatus(program_running=True, robot_mode=7, safety_mode=3))
    assert "safety_mode" in not_ready_reason(RobotStatus(program_running=True, robot_mode=7))
    # A pause is not a stop: the program runs, only the scaling is 0.
    assert not_ready_reason(RobotStatus(True, ROBOT_MODE_RUNNING, SAFETY_MODE_NORMAL, speed_scaling=0.0)) is None


def test_the_latch_holds_the_first_reason_until_a_rearm_while_ready():
    latch = OperatorLatch()
    assert latch.reason is None and latch.refusal("approach") is None
    latch.trip("safety mode is PROTECTIVE_STOP, not NORMAL")
    latch.trip("the External Control program is not running")
    assert "PROTECTIVE_STOP" in latch.reason and latch.trips == 1
    refusal = latch.refusal("descend")
    assert isinstance(refusal, RobotNotReady) and isinstance(refusal, MotionError)
    assert "descend refused" in str(refusal) and "/vpg/rearm" in str(refusal) and "PROTECTIVE_STOP" in str(refusal)

    cleared, message = latch.rearm(RobotStatus(program_running=True, robot_mode=ROBOT_MODE_RUNNING, safety_mode=3))
    assert not cleared and "not re-armed" in message and latch.reason is not None
    cleared, message = latch.rearm(READY)
    assert cleared and "PROTECTIVE_STOP" in message and latch.reason is None
    cleared, message = latch.rearm(READY)
    assert cleared and "not latched" in message


@pytest.mark.parametrize("scaling, expected", [(1.0, 2.0), (0.3, 0.6), (0.0, 0.0), (None, 2.0), (1.5, 2.0)])
def test_scaled_time_advances_by_the_speed_scaling(scaling, expected):
    clock = ScaledClock(10.0)
    for k in range(1, 21):
        clock.advance(10.0 + 0.1 * k, scaling)
    assert clock.time_s == pytest.approx(expected)


def test_a_pause_stops_trajectory_time_and_a_resume_goes_on():
    clock = ScaledClock(0.0)
    clock.advance(1.0, 1.0)
    clock.advance(3.0, 0.0)       # paused for 2 s
    clock.advance(2.5, 1.0)       # a clock that steps back adds nothing
    assert clock.advance(4.0, 1.0) == pytest.approx(2.5)
