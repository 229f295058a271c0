"""Both OnRobot driver interfaces pass the same grasp (issue 16): sim_node's stand-in serves the
tonydle finger-width topics or the official driver's ParallelGripperCommand action, /joint_states
grip_stroke and GripperState, and executor_node is configured for the same one. Real processes,
an isolated domain, waits on messages only."""
import pytest

from conftest import CONFIG, spin_until, wait_executor_ready, wait_for_future

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("control_msgs.action")
from action_msgs.msg import GoalStatus  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from vpg_interfaces.action import ExecutePrimitive  # noqa: E402
from vpg_interfaces.msg import Action  # noqa: E402

from vpg_perception.cell_config import load_cell_config  # noqa: E402
from vpg_sim_bridge import gripper_standin as standin  # noqa: E402

CELL = load_cell_config(CONFIG / "sim_cell.yaml")
CUBE_XY = (-0.55, 0.10)
CUBE_CASE = f"4.obj 0.35 0.63 0.31 {CUBE_XY[0]} {CUBE_XY[1]} 0.026 0 0 0\n"

VARIANTS = {
    "finger_width_topic": (
        {"gripper_interface": "finger_width_topic"},
        {"gripper_interface": "finger_width_topic", "gripper_command_topic": standin.TOPIC_COMMANDS,
         "gripper_state_topic": standin.TOPIC_STATES, "gripper_joint": standin.TOPIC_JOINT,
         "grip_detected_topic": '""'}),
    "parallel_gripper_action": (
        {"gripper_interface": "parallel_gripper_action"},
        {"gripper_interface": "parallel_gripper_action", "gripper_action": standin.ACTION_NAME,
         "gripper_state_topic": standin.ACTION_STATES, "gripper_joint": standin.TASK_JOINT,
         "grip_detected_topic": standin.STATE_TOPIC}),
}


def overlay(path, sim: dict, executor: dict):
    """A params file after the cell's: node sections outrank -p, so the variant goes here."""
    lines = []
    for node, values in (("sim_node", sim), ("executor_node", executor)):
        lines += [f"{node}:", "  ros__parameters:"] + [f"    {k}: {v}" for k, v in values.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def grasp_on_cube() -> Action:
    x, y = CUBE_XY
    row, col = CELL.workspace.xy_to_pixel(x, y, CELL.heightmap_resolution)
    action = Action(primitive=Action.GRASP, pixel_row=row, pixel_col=col, rotation_index=0, angle=0.0)
    action.pose.header.frame_id = "base"
    action.pose.pose.position.x, action.pose.pose.position.y = float(x), float(y)
    return action


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_the_same_grasp_succeeds_over_either_gripper_interface(variant, node_processes, rclpy_node, tmp_path):
    sim, executor = VARIANTS[variant]
    case = tmp_path / "lone_cube.txt"
    case.write_text(CUBE_CASE)
    params = ["--ros-args", "--params-file", str(CONFIG / "sim_cell.yaml"),
              "--params-file", str(overlay(tmp_path / "gripper.yaml", sim, executor))]
    node_processes.start(node_processes.executable("sim_node"), *params, "-p", f"test_case:={case}")
    node_processes.start(node_processes.executable("heightmap_node"), *params)
    node_processes.start(node_processes.executable("executor_node"), *params)
    node = rclpy_node
    grips = []
    if variant == "parallel_gripper_action":
        from onrobot_gripper_msgs.msg import GripperState
        node.create_subscription(GripperState, standin.STATE_TOPIC, lambda m: grips.append(m.grip_detected),
                                 qos_profile_sensor_data)
    client = ActionClient(node, ExecutePrimitive, "/vpg/execute")
    assert client.wait_for_server(timeout_sec=60.0), "executor_node's /vpg/execute not found"
    wait_executor_ready(node)

    handle = wait_for_future(node, client.send_goal_async(ExecutePrimitive.Goal(action=grasp_on_cube())), 30.0)
    assert handle.accepted
    answer = wait_for_future(node, handle.get_result_async(), 180.0)
    assert answer.status == GoalStatus.STATUS_SUCCEEDED, answer.result.message
    assert answer.result.grasp_success, answer.result.message
    # The width of the held 5 cm cube, whichever joint carried it.
    assert 0.03 < answer.result.gripper_width < 0.07, answer.result.gripper_width

    # Only the chosen interface is there: the other one has nobody on either side.
    topic_users = (node.count_publishers(standin.TOPIC_STATES) + node.count_subscribers(standin.TOPIC_COMMANDS)
                   + node.count_publishers(standin.TOPIC_COMMANDS))
    if variant == "finger_width_topic":
        assert topic_users >= 3
        assert node.count_publishers(standin.STATE_TOPIC) == 0
    else:
        assert topic_users == 0
        # The driver's grip flag went up while the fingers held the cube.
        assert spin_until(node, lambda: bool(grips), 20.0) and any(grips)
