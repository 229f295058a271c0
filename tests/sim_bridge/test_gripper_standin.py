"""The OnRobot driver stand-in's rules (gripper_standin.py), without ROS."""
import pytest

from vpg_sim_bridge import gripper_standin as rules


def test_interfaces_and_width_commands():
    assert rules.check_interface("both") == "both"
    with pytest.raises(ValueError, match="gripper_interface must be one of"):
        rules.check_interface("official")
    assert rules.serves_topic("finger_width_topic") and not rules.serves_action("finger_width_topic")
    assert rules.serves_action("parallel_gripper_action") and not rules.serves_topic("parallel_gripper_action")
    assert rules.width_command([0.05]) == 0.05
    for bad in ([], [0.01, 0.02], [float("nan")]):
        with pytest.raises(ValueError, match="one value"):
            rules.width_command(bad)


def test_goals_need_one_position():
    assert rules.check_goal(["grip_stroke"], [0.03]) is None
    assert "expects 1, got 2" in rules.check_goal(["a", "b"], [0.0, 0.0])
    assert "expects 1, got 0" in rules.check_goal([], [])


def test_a_goal_succeeds_at_its_target_or_on_a_stall():
    monitor = rules.GoalMonitor(0.0, start_s=0.0, stall_timeout_s=2.0)
    assert monitor.update(0.1, 0.05, -0.1) is None
    end = monitor.update(0.2, 0.0005, 0.0)
    assert end == rules.GoalEnd(True, True, False, 0.0005)
    # Closed on a 5 cm cube: still, short of the target, for longer than the stall timeout.
    monitor = rules.GoalMonitor(0.0, start_s=10.0, stall_timeout_s=2.0)
    assert monitor.update(10.5, 0.05, -0.05) is None
    assert monitor.update(12.4, 0.05, 0.0) is None
    end = monitor.update(12.6, 0.05, 0.0)
    assert end.succeeded and end.stalled and not end.reached_goal and end.position_m == 0.05
    monitor = rules.GoalMonitor(0.0, start_s=0.0, stall_timeout_s=1.0, allow_stalling=False)
    assert not monitor.update(1.5, 0.05, 0.0).succeeded


def test_grip_detected_is_a_stop_short_of_the_target():
    assert rules.grip_detected(0.05, 0.0, 0.0)
    assert not rules.grip_detected(0.05, 0.0, -0.05)  # still closing
    assert not rules.grip_detected(0.0005, 0.0, 0.0)  # closed on nothing
