"""The FollowJointTrajectory rules of sim_node's stand-in (vpg_sim_bridge.follow_joint_trajectory),
as joint_trajectory_controller (jazzy) applies them with the UR driver's settings, and the
executor's interface choice and result messages (vpg_executor.ros_motion)."""
import numpy as np
import pytest

from vpg_sim_bridge import follow_joint_trajectory as fjt
from vpg_sim_bridge.trajectory_follower import JointLimits, make_trajectory

JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
          "wrist_3_joint")
LIMITS = JointLimits(JOINTS, (6.28,) * 6, 3.14)
START = np.zeros(6)


def points(*spec):
    return [fjt.TrajectoryPoint(t, tuple(q), tuple(v)) for t, q, v in spec]


def followed(duration_s=1.0, goal=0.5):
    return make_trajectory(START, [duration_s], np.full((1, 6), goal), LIMITS)


def test_result_codes_are_control_msgs_own():
    pytest.importorskip("control_msgs")
    from control_msgs.action import FollowJointTrajectory
    from vpg_executor import ros_motion

    result = FollowJointTrajectory.Result
    for name in ("SUCCESSFUL", "INVALID_GOAL", "INVALID_JOINTS", "OLD_HEADER_TIMESTAMP", "PATH_TOLERANCE_VIOLATED",
                 "GOAL_TOLERANCE_VIOLATED"):
        assert getattr(fjt, name) == getattr(result, name) == getattr(ros_motion, f"FJT_{name}")


def test_a_good_goal_passes_and_each_bad_one_is_rejected_with_the_controllers_reason():
    good = points((0.5, [0.1] * 6, [0.2] * 6), (1.0, [0.2] * 6, [0.0] * 6))
    assert fjt.check_goal(JOINTS, 0.0, good, JOINTS, now_s=100.0) is None
    cases = [
        (JOINTS[:5], 0.0, good, fjt.INVALID_JOINTS, "don't match the controller joints"),
        (JOINTS[:5] + ("elbow",), 0.0, good, fjt.INVALID_JOINTS, "Incoming joint elbow"),
        (JOINTS, 0.0, [], fjt.INVALID_GOAL, "Empty trajectory"),
        (JOINTS, 0.0, points((1.0, [0.2] * 6, [0.1] + [0.0] * 5)), fjt.INVALID_GOAL,
         "last trajectory point of joint shoulder_pan_joint is not zero"),
        (JOINTS, 50.0, good, fjt.OLD_HEADER_TIMESTAMP, "ends in the past"),
        (JOINTS, 0.0, points((1.0, [0.1] * 6, []), (1.0, [0.2] * 6, [])), fjt.INVALID_GOAL, "not strictly increasing"),
        (JOINTS, 0.0, points((1.0, [0.1] * 5, [])), fjt.INVALID_GOAL, "positions (5) at point #0"),
        (JOINTS, 0.0, points((1.0, [0.1] * 6, [0.0] * 3)), fjt.INVALID_GOAL, "velocities (3) at point #0"),
        (JOINTS, 0.0, [fjt.TrajectoryPoint(1.0, (0.1,) * 6, effort=(1.0,) * 6)], fjt.INVALID_GOAL, "effort"),
    ]
    for names, stamp, pts, code, text in cases:
        rejection = fjt.check_goal(names, stamp, pts, JOINTS, now_s=100.0)
        assert rejection is not None and rejection.code == code and text in rejection.reason, (text, rejection)
    # A stamp whose trajectory ends in the future is fine.
    assert fjt.check_goal(JOINTS, 99.5, good, JOINTS, now_s=100.0) is None


def test_tolerances_resolve_as_the_controller_resolves_them():
    defaults = fjt.ur_default_tolerances(6)
    assert defaults.path[0].position == 0.2 and defaults.goal[0].position == 0.1 and defaults.goal_time_s == 0.0
    assert fjt.resolve_tolerance(0.2, 0.05) == 0.05
    assert fjt.resolve_tolerance(0.2, 0.0) == 0.2
    assert fjt.resolve_tolerance(0.2, -1.0) == 0.0
    with pytest.raises(ValueError):
        fjt.resolve_tolerance(0.2, -0.5)
    tol, fallback = fjt.goal_tolerances(defaults, JOINTS, [fjt.JointToleranceRequest(JOINTS[1], position=0.05)],
                                        [fjt.JointToleranceRequest(JOINTS[2], position=-1.0)], 1.5)
    assert fallback is None and tol.goal_time_s == 1.5
    assert tol.path[1].position == 0.05 and tol.path[0].position == 0.2
    assert tol.goal[2].position == 0.0 and tol.goal[2].velocity == 0.2
    for path, goal, time_s, text in (([fjt.JointToleranceRequest("nope", 0.1)], [], 1.0, "'nope' specified in goal.path"),
                                     ([], [fjt.JointToleranceRequest(JOINTS[0], velocity=-3.0)], 1.0, "invalid velocity"),
                                     ([], [], -2.0, "illegal goal_time_tolerance")):
        tol, fallback = fjt.goal_tolerances(defaults, JOINTS, path, goal, time_s)
        assert tol == defaults and text in fallback, fallback


def tight(path=0.05, goal=0.01, goal_time_s=0.5):
    return fjt.SegmentTolerances((fjt.StateTolerance(path),) * 6, (fjt.StateTolerance(goal),) * 6, goal_time_s)


def test_on_the_path_and_at_the_goal_the_goal_succeeds():
    trajectory = followed()
    monitor = fjt.GoalMonitor(trajectory, tight(), JOINTS)
    for t in np.arange(0.0, 1.0, 0.01):
        assert monitor.update(t, trajectory.sample(t)[0] + 0.02) is None
    outcome = monitor.update(1.0, trajectory.positions[-1] + 0.005)
    assert (outcome.status, outcome.error_code, outcome.error_string) == ("succeeded", fjt.SUCCESSFUL,
                                                                          "Goal successfully reached!")


def test_off_the_path_aborts_with_path_tolerance_violated_naming_the_joint_in_the_log():
    trajectory = followed()
    monitor = fjt.GoalMonitor(trajectory, tight(path=0.05), JOINTS)
    assert monitor.update(0.3, trajectory.sample(0.3)[0]) is None
    actual = trajectory.sample(0.4)[0].copy()
    actual[2] -= 0.08
    outcome = monitor.update(0.4, actual)
    assert outcome.status == "aborted" and outcome.error_code == fjt.PATH_TOLERANCE_VIOLATED
    assert outcome.error_string == "Aborted due to path tolerance violation"
    assert "elbow_joint" in outcome.log and "0.080000" in outcome.log


def test_short_of_the_goal_waits_goal_time_then_aborts_with_goal_tolerance_violated():
    trajectory = followed()
    monitor = fjt.GoalMonitor(trajectory, tight(goal=0.01, goal_time_s=0.5), JOINTS)
    short = trajectory.positions[-1] - 0.03
    assert monitor.update(1.2, short) is None
    assert monitor.update(1.5, short) is None
    outcome = monitor.update(1.6, short)
    assert outcome.status == "aborted" and outcome.error_code == fjt.GOAL_TOLERANCE_VIOLATED
    assert outcome.error_string.startswith("Aborted due to goal_time_tolerance exceeding by 0.6")


def test_goal_time_zero_waits_for_ever_as_the_controllers_default():
    trajectory = followed()
    monitor = fjt.GoalMonitor(trajectory, tight(goal_time_s=0.0), JOINTS)
    assert monitor.update(1000.0, trajectory.positions[-1] - 0.03) is None


def test_past_the_end_the_path_tolerance_no_longer_applies():
    # The controller checks the path only before the last point (and on the first sample).
    trajectory = followed()
    monitor = fjt.GoalMonitor(trajectory, tight(path=0.05, goal=0.2, goal_time_s=1.0), JOINTS)
    monitor.update(0.0, START)
    assert monitor.update(1.1, trajectory.positions[-1] - 0.1).status == "succeeded"


def test_preempt_deactivate_and_cancel_outcomes():
    assert fjt.preempted() == fjt.Outcome("aborted", fjt.INVALID_GOAL, "Current goal preempted by new incoming action.")
    assert fjt.deactivated() == fjt.Outcome("aborted", fjt.INVALID_GOAL,
                                            "Current goal cancelled during deactivate transition.")
    assert fjt.canceled().status == "canceled"


def test_the_executor_chooses_its_arm_interface_as_configured():
    from vpg_executor.ros_motion import AUTO_SERVER_WAIT_S, FORCED_SERVER_WAIT_S, choose_trajectory_interface

    waited = []

    def found(answer):
        return lambda timeout_s: waited.append(timeout_s) or answer
    ok, missing = (True, ""), (False, "control_msgs is not installed")
    assert choose_trajectory_interface("auto", ok, found(True)) == ("follow_joint_trajectory", None)
    choice, warning = choose_trajectory_interface("auto", ok, found(False))
    assert choice == "topic" and "no /scaled_joint_trajectory_controller/follow_joint_trajectory" in warning
    assert waited == [AUTO_SERVER_WAIT_S, AUTO_SERVER_WAIT_S]
    assert choose_trajectory_interface("auto", missing, found(True)) == ("topic", "trajectory_interface auto: "
                                                                         "control_msgs is not installed")
    assert choose_trajectory_interface("topic", ok, found(True)) == ("topic", None)
    assert choose_trajectory_interface("follow_joint_trajectory", ok, found(True))[0] == "follow_joint_trajectory"
    assert waited[-1] == FORCED_SERVER_WAIT_S
    for requested, available, answer, text in (("follow_joint_trajectory", ok, False, "no /scaled"),
                                               ("follow_joint_trajectory", missing, True, "not installed"),
                                               ("action", ok, True, "must be one of auto")):
        with pytest.raises(ValueError, match=text):
            choose_trajectory_interface(requested, available, found(answer))


def test_each_error_code_gets_a_message_that_says_what_happened_and_what_to_check():
    from vpg_executor.config import ExecutorConfig
    from vpg_executor import ros_motion as rm

    config = ExecutorConfig()
    expected = {rm.FJT_PATH_TOLERANCE_VIOLATED: ("PATH_TOLERANCE_VIOLATED", "path_tolerance_rad = 0.1"),
                rm.FJT_GOAL_TOLERANCE_VIOLATED: ("GOAL_TOLERANCE_VIOLATED", "goal_time_tolerance_s = 2.0"),
                rm.FJT_INVALID_JOINTS: ("INVALID_JOINTS", "fix joint_names"),
                rm.FJT_OLD_HEADER_TIMESTAMP: ("OLD_HEADER_TIMESTAMP", "use_sim_time"),
                rm.FJT_INVALID_GOAL: ("INVALID_GOAL", "preempted"),
                -42: ("error code -42", "")}
    for code, words in expected.items():
        message = rm.describe_result("descend", code, "why", config)
        assert message.startswith("descend: ") and all(w in message for w in words), message
