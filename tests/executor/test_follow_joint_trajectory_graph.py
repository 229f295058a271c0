"""FollowJointTrajectory end to end on real processes: executor_node on config/sim_cell.yaml
(trajectory_interface: auto) finds sim_node's /scaled_joint_trajectory_controller/follow_joint_trajectory
and drives a grasp over it, with explicit tolerances; goals sent straight to the server come back
as the real controller answers them (a trajectory into the table: PATH_TOLERANCE_VIOLATED; wrong
joints or a stopped program: rejected; a cancel: the arm holds). Waits are on messages only."""
import numpy as np
import pytest

from conftest import CONFIG, spin_until, wait_executor_ready, wait_for_future

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("control_msgs")
from action_msgs.msg import GoalStatus, GoalStatusArray  # noqa: E402
from builtin_interfaces.msg import Duration  # noqa: E402
from control_msgs.action import FollowJointTrajectory  # noqa: E402
from control_msgs.msg import JointTolerance  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402
from vpg_interfaces.action import ExecutePrimitive  # noqa: E402
from vpg_interfaces.msg import Action  # noqa: E402

from vpg_executor.config import ExecutorConfig  # noqa: E402
from vpg_executor.kinematics import URKinematics  # noqa: E402
from vpg_executor.ros_motion import TRAJECTORY_ACTION, TRAJECTORY_TOPIC  # noqa: E402
from vpg_perception import ur_driver_interface as ur  # noqa: E402
from vpg_perception.cell_config import load_cell_config, read_node_parameters  # noqa: E402

CELL = load_cell_config(CONFIG / "sim_cell.yaml")
EXECUTOR = ExecutorConfig.from_parameters(read_node_parameters(CONFIG / "sim_cell.yaml", "executor_node"))
EMPTY_CASE = "4.obj 0.35 0.63 0.31 -0.40 0.15 0.026 0 0 0\n"
EMPTY_XY = (-0.55, -0.05)


def grasp_at(xy) -> Action:
    x, y = xy
    row, col = CELL.workspace.xy_to_pixel(x, y, CELL.heightmap_resolution)
    action = Action(primitive=Action.GRASP, pixel_row=row, pixel_col=col, rotation_index=0, angle=0.0)
    # Empty: the executor takes the numbers in its own robot frame (base).
    action.pose.header.frame_id = ""
    action.pose.pose.position.x, action.pose.pose.position.y = float(x), float(y)
    return action


def duration(seconds: float) -> Duration:
    sec, nanosec = divmod(int(round(seconds * 1e9)), 1_000_000_000)
    return Duration(sec=sec, nanosec=nanosec)


def goal_to(q, seconds: float, names=EXECUTOR.joint_names, path_tolerance: float = 0.0) -> FollowJointTrajectory.Goal:
    trajectory = JointTrajectory(joint_names=list(names))
    trajectory.points.append(JointTrajectoryPoint(positions=[float(v) for v in q], velocities=[0.0] * len(q),
                                                  time_from_start=duration(seconds)))
    goal = FollowJointTrajectory.Goal(trajectory=trajectory, goal_time_tolerance=duration(1.0))
    if path_tolerance:
        goal.path_tolerance = [JointTolerance(name=n, position=path_tolerance) for n in names]
    return goal


@pytest.fixture
def graph(node_processes, rclpy_node, tmp_path):
    case = tmp_path / "one_cube_aside.txt"
    case.write_text(EMPTY_CASE)
    params = ["--ros-args", "--params-file", str(CONFIG / "sim_cell.yaml")]
    node_processes.start(node_processes.executable("sim_node"), *params, "-p", f"test_case:={case}")
    node_processes.start(node_processes.executable("heightmap_node"), *params)
    node_processes.start(node_processes.executable("executor_node"), *params)
    return rclpy_node


@pytest.mark.ros
@pytest.mark.slow
def test_the_executor_grasps_over_the_action_and_the_server_answers_like_the_controller(graph):
    node = graph
    execute = ActionClient(node, ExecutePrimitive, "/vpg/execute")
    follow = ActionClient(node, FollowJointTrajectory, TRAJECTORY_ACTION)
    topic_sent, joints, statuses, errors = [], [], [], []
    node.create_subscription(JointTrajectory, TRAJECTORY_TOPIC, topic_sent.append, 50)
    node.create_subscription(JointState, "/joint_states", joints.append, 50)
    node.create_subscription(GoalStatusArray, f"{TRAJECTORY_ACTION}/_action/status", statuses.append, 50)
    node.create_subscription(FollowJointTrajectory.Impl.FeedbackMessage, f"{TRAJECTORY_ACTION}/_action/feedback",
                             lambda m: errors.append(np.abs(np.array(m.feedback.error.positions)).max()), 100)
    assert follow.wait_for_server(timeout_sec=60.0) and execute.wait_for_server(timeout_sec=60.0)
    wait_executor_ready(node)

    # auto picked the action: the grasp's motions are FollowJointTrajectory goals, none on the topic.
    handle = wait_for_future(node, execute.send_goal_async(ExecutePrimitive.Goal(action=grasp_at(EMPTY_XY))), 30.0)
    assert handle.accepted
    answer = wait_for_future(node, handle.get_result_async(), 120.0)
    assert answer.status == GoalStatus.STATUS_SUCCEEDED, answer.result.message
    succeeded = {bytes(s.goal_info.goal_id.uuid) for m in statuses for s in m.status_list
                 if s.status == GoalStatus.STATUS_SUCCEEDED}
    assert len(succeeded) >= 4, succeeded  # approach, descent, lift, home at least
    assert topic_sent == []
    # The sim's tracking error at full speed, against the executor's path tolerance.
    assert errors and max(errors) < EXECUTOR.path_tolerance_rad / 2, max(errors)

    # A trajectory into the table with a tight path tolerance: blocked, the controller aborts it.
    parameters = AsyncParameterClient(node, "sim_node")
    assert parameters.wait_for_services(timeout_sec=30.0)
    answer = wait_for_future(node, parameters.set_parameters([Parameter("protective_stop_force_n", value=0.0)]))
    assert answer.results[0].successful
    home = np.array(joints[-1].position)
    kinematics = URKinematics.for_cell(CELL, EXECUTOR.joint_position_limits)
    into_table = kinematics.solve_top_down([-0.5, -0.05, CELL.table_height - 0.10], 0.0, home)
    handle = wait_for_future(node, follow.send_goal_async(goal_to(into_table, 3.0, path_tolerance=0.05)), 30.0)
    assert handle.accepted
    answer = wait_for_future(node, handle.get_result_async(), 60.0)
    assert answer.status == GoalStatus.STATUS_ABORTED
    assert answer.result.error_code == FollowJointTrajectory.Result.PATH_TOLERANCE_VIOLATED
    assert answer.result.error_string == "Aborted due to path tolerance violation"

    # A cancel ends the goal cancelled and the arm holds where it is.
    handle = wait_for_future(node, follow.send_goal_async(goal_to(home, 4.0)), 30.0)
    assert handle.accepted
    moving_from = len(joints)
    assert spin_until(node, lambda: len(joints) > moving_from + 10, 30.0)
    wait_for_future(node, handle.cancel_goal_async(), 30.0)
    answer = wait_for_future(node, handle.get_result_async(), 30.0)
    assert answer.status == GoalStatus.STATUS_CANCELED
    held = len(joints)
    assert spin_until(node, lambda: len(joints) > held + 25, 30.0)
    recent = np.array([m.position for m in joints[-20:]])
    assert np.ptp(recent, axis=0).max() < 1e-3
    assert np.abs(recent[-1] - home).max() > 0.05  # stopped on the way, not at the goal

    # Wrong joint names, then any goal while the program is stopped: rejected, as the real one does.
    wrong = goal_to(home, 2.0, names=[f"robot_{n}" for n in EXECUTOR.joint_names])
    assert not wait_for_future(node, follow.send_goal_async(wrong), 30.0).accepted
    stop = node.create_client(Trigger, ur.DASHBOARD_STOP)
    assert stop.wait_for_service(timeout_sec=30.0)
    assert wait_for_future(node, stop.call_async(Trigger.Request()), 30.0).success
    assert not wait_for_future(node, follow.send_goal_async(goal_to(home, 2.0)), 30.0).accepted
    assert topic_sent == []
