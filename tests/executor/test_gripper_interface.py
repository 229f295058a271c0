"""The gripper settings and the reading of the driver's state (gripper_interface.py), without ROS."""
import math

import pytest

from vpg_executor.config import ExecutorConfig
from vpg_executor.gripper_interface import (MISSING_JOINT_S, STALE_WIDTH_S, STATUS_ABORTED, STATUS_CANCELED,
                                            STATUS_SUCCEEDED, WidthTracker, action_outcome, joint_width,
                                            settled_width)


def test_the_width_is_the_configured_joint_and_nothing_else():
    assert joint_width(["finger_width"], [0.05], "finger_width") == 0.05
    # The official driver's /joint_states: the task joint next to an angle in radians.
    assert joint_width(["grip_stroke", "finger_joint"], [0.031, 0.7], "grip_stroke") == 0.031
    # The old fallbacks (first position, sum of two fingers) are gone: no joint, no width.
    assert joint_width(["finger_joint"], [0.7], "grip_stroke") is None
    assert joint_width(["left", "right"], [0.02, 0.02], "finger_width") is None
    assert joint_width([], [], "finger_width") is None
    # A name without its position, or an invalid one (the driver's NaN), is no width either.
    assert joint_width(["a", "finger_width"], [0.1], "finger_width") is None
    assert joint_width(["finger_width"], [math.nan], "finger_width") is None


def test_a_topic_without_the_joint_is_an_error_and_the_width_unknown():
    tracker = WidthTracker("grip_stroke", "/joint_states")
    # The UR driver's messages on a shared topic are no error while the joint keeps coming.
    assert tracker.update(["grip_stroke"], [0.04], 1.0, wall_s=10.0) is None
    assert tracker.update(["shoulder_pan_joint"], [0.3], 1.01, wall_s=10.5) is None
    assert tracker.width(10.5) == 0.04
    # Only the arm's joints for longer than MISSING_JOINT_S: the error names the joint and what came.
    error = tracker.update(["shoulder_pan_joint"], [0.3], 1.02, wall_s=10.0 + MISSING_JOINT_S + 0.6)
    assert error is not None and "'grip_stroke'" in error and "shoulder_pan_joint" in error
    assert tracker.width(10.0 + MISSING_JOINT_S + 0.6) is None
    assert "grip_stroke" in tracker.unknown_reason(12.0)


def test_a_wrong_joint_name_never_yields_a_width():
    tracker = WidthTracker("finger_width", "/onrobot/joint_states")
    for k in range(100):
        error = tracker.update(["grip_stroke", "finger_joint"], [0.04, 0.4], k * 0.02, wall_s=k * 0.02)
    assert error is not None and "gripper_joint" in error
    assert tracker.width(2.0) is None and not tracker.history


def test_a_width_that_stopped_coming_is_unknown():
    tracker = WidthTracker("finger_width", "/onrobot/joint_states")
    assert "no /onrobot/joint_states" in tracker.unknown_reason(0.0)
    tracker.update(["finger_width"], [0.03], 5.0, wall_s=1.0)
    assert tracker.width(1.0 + STALE_WIDTH_S - 0.1) == 0.03
    assert tracker.width(1.0 + STALE_WIDTH_S + 0.1) is None
    assert "old" in tracker.unknown_reason(1.0 + STALE_WIDTH_S + 0.1)


def test_a_topic_command_settles_at_the_target_on_a_stall_or_at_the_timeout():
    assert settled_width([], 0.0, 2.0) is None
    assert settled_width([(0.0, 0.08), (0.1, 0.0005)], 0.0, 2.0) == 0.0005
    closing = [(t * 0.02, max(0.05, 0.08 - t * 0.002)) for t in range(40)]
    assert settled_width(closing[:10], 0.0, 2.0) is None
    assert settled_width(closing, 0.0, 2.0) == pytest.approx(0.05)
    moving = [(t * 0.02, 0.08 - t * 0.0003) for t in range(120)]
    assert settled_width(moving, 0.0, 2.0) == pytest.approx(moving[-1][1])


def test_parallel_gripper_results():
    # ros2_controllers fills position[0] of its one joint and no name.
    assert action_outcome(STATUS_SUCCEEDED, True, [], [0.051], "grip_stroke") == (0.051, None)
    assert action_outcome(STATUS_SUCCEEDED, False, ["grip_stroke"], [0.0], "grip_stroke") == (0.0, None)
    # A named state without the joint: no width from it (the caller reads the measured one).
    assert action_outcome(STATUS_SUCCEEDED, False, ["other"], [0.3], "grip_stroke") == (None, None)
    # A stall with allow_stalling false aborts, and the fingers hold what they closed on.
    assert action_outcome(STATUS_ABORTED, True, [], [0.05], "grip_stroke") == (0.05, None)
    width, error = action_outcome(STATUS_ABORTED, False, [], [0.05], "grip_stroke")
    assert width is None and "aborted" in error
    width, error = action_outcome(STATUS_CANCELED, False, [], [0.05], "grip_stroke")
    assert width is None and "cancelled" in error


def test_gripper_settings_are_checked():
    config = ExecutorConfig()
    assert (config.gripper_interface, config.gripper_joint) == ("finger_width_topic", "finger_width")
    with pytest.raises(ValueError, match="gripper_interface must be one of"):
        ExecutorConfig.from_parameters({"gripper_interface": "gripper_command"})
    with pytest.raises(ValueError, match="gripper_joint"):
        ExecutorConfig.from_parameters({"gripper_joint": ""})
    with pytest.raises(ValueError, match="gripper_action"):
        ExecutorConfig.from_parameters({"gripper_interface": "parallel_gripper_action", "gripper_action": ""})
