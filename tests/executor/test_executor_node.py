"""executor_node as a real process beside sim_node and heightmap_node: a grasp and a push through
/vpg/execute (feedback per phase, Transitions), a cancelled goal that leaves the arm stopped, and
the recorded bag: readable by rosbags and mcap_ros2 with the right counts, every trajectory inside
the joint position / velocity / acceleration limits, every commanded tool position in bounds."""
import pathlib

import numpy as np
import pytest

from conftest import CONFIG, spin_until, wait_for_future

pytestmark = [pytest.mark.ros, pytest.mark.slow]

rclpy = pytest.importorskip("rclpy")
from action_msgs.msg import GoalStatus  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from vpg_interfaces.action import ExecutePrimitive  # noqa: E402
from vpg_interfaces.msg import Action, Heightmap, Transition  # noqa: E402
from vpg_interfaces.srv import ResetScene  # noqa: E402

from vpg_executor.config import ExecutorConfig  # noqa: E402
from vpg_executor.kinematics import UR5Kinematics  # noqa: E402
from vpg_executor.trajectory import check_limits  # noqa: E402
from vpg_perception.cell_config import load_cell_config, read_node_parameters  # noqa: E402

CELL = load_cell_config(CONFIG / "sim_cell.yaml")
EXECUTOR = ExecutorConfig.from_parameters(read_node_parameters(CONFIG / "sim_cell.yaml", "executor_node"))


@pytest.fixture
def graph(node_processes, tmp_path):
    params = ["--ros-args", "--params-file", str(CONFIG / "sim_cell.yaml")]
    procs = [node_processes.start(node_processes.executable("sim_node"), *params, "-p", "default_num_objects:=1"),
             node_processes.start(node_processes.executable("heightmap_node"), *params),
             node_processes.start(node_processes.executable("executor_node"), *params, "-p", "record:=true",
                                  "-p", "record_name:=graph_test", "-p", f"record_dir:={tmp_path}")]
    yield tmp_path / "graph_test.mcap", procs


def action_at(primitive, x, y, angle):
    row, col = CELL.workspace.xy_to_pixel(x, y, CELL.heightmap_resolution)
    action = Action(primitive=primitive, pixel_row=row, pixel_col=col, angle=float(angle))
    action.pose.header.frame_id = "base_link"
    action.pose.pose.position.x, action.pose.pose.position.y = float(x), float(y)
    return action


def test_executor_node_in_the_sim_graph(graph, rclpy_node, node_processes, tmp_path):
    bag_path, procs = graph
    node = rclpy_node
    transitions, joints, heightmaps = [], [], []
    node.create_subscription(Transition, "/vpg/transitions", transitions.append, 10)
    node.create_subscription(JointState, "/joint_states", joints.append, 10)
    node.create_subscription(Heightmap, "/vpg/heightmap", heightmaps.append, 2)
    reset = node.create_client(ResetScene, "/sim/reset")
    client = ActionClient(node, ExecutePrimitive, "/vpg/execute")
    assert reset.wait_for_service(timeout_sec=60.0) and client.wait_for_server(timeout_sec=60.0)
    cube = tmp_path / "cube.txt"
    cube.write_text("4.obj 0.35 0.63 0.31 -0.5 0.05 0.026 0 0 0\n")

    def run(action, cancel_after_phase=None):
        assert wait_for_future(node, reset.call_async(ResetScene.Request(test_case=str(cube))), 60.0).success
        count = len(heightmaps)
        assert spin_until(node, lambda: len(heightmaps) > count + 1, 60.0), "no fresh heightmap after the reset"
        phases = []
        holder = {}

        def feedback(msg):
            phases.append(msg.feedback.phase)
            if cancel_after_phase and msg.feedback.phase == cancel_after_phase and "cancel" not in holder:
                holder["cancel"] = holder["goal"].cancel_goal_async()

        goal = wait_for_future(node, client.send_goal_async(ExecutePrimitive.Goal(action=action), feedback), 30.0)
        assert goal.accepted
        holder["goal"] = goal
        result = wait_for_future(node, goal.get_result_async(), 120.0)
        return result, phases

    seen = len(transitions)
    result, phases = run(action_at(Action.GRASP, -0.5, 0.05, 0.3))
    assert result.status == GoalStatus.STATUS_SUCCEEDED, result.result.message
    assert result.result.grasp_success and result.result.reward == 1.0 and result.result.change_detected
    assert phases[:5] == ["approach", "open", "descend", "close", "lift"] and phases[-1] == "done"
    assert spin_until(node, lambda: len(transitions) > seen, 10.0)
    assert transitions[-1].reward == 1.0 and transitions[-1].action.primitive == Action.GRASP

    # Push the cube 10 cm along +x from just behind it: a changed scene, reward 0.5.
    result, phases = run(action_at(Action.PUSH, -0.5 - 0.04, 0.05, 0.0))
    assert result.status == GoalStatus.STATUS_SUCCEEDED, result.result.message
    assert result.result.change_detected and result.result.reward == 0.5
    assert phases == ["close", "approach", "descend", "push", "lift", "retreat", "observe", "done"]

    # Cancel during the descent: the goal ends cancelled and the arm holds still.
    result, phases = run(action_at(Action.GRASP, -0.5, 0.05, 0.0), cancel_after_phase="descend")
    assert result.status == GoalStatus.STATUS_CANCELED
    count = len(joints)
    assert spin_until(node, lambda: len(joints) > count + 10, 10.0)
    assert np.abs(joints[-1].velocity).max() < 0.05

    # An unreachable target is refused with a reason; the server goes on.
    result, _ = run(action_at(Action.GRASP, -0.9, 0.0, 0.0))
    assert result.status == GoalStatus.STATUS_ABORTED and "outside the workspace" in result.result.message

    for proc in procs:
        assert proc.poll() is None, f"a node died: {proc.stdout.read() if proc.stdout else ''}"
    node_processes.stop_all()
    assert procs[2].returncode == 0, procs[2].stdout.read()
    assert bag_path.is_file()
    check_bag(bag_path, expected_transitions=len(transitions))


def test_node_defaults_are_the_sim_cell_values():
    from vpg_executor.executor_node import node_defaults

    params = read_node_parameters(CONFIG / "sim_cell.yaml", "executor_node")
    params.pop("use_sim_time")
    defaults = node_defaults()
    assert {name: defaults[name] for name in params} == params


@pytest.mark.parametrize("cell_file", ["sim_cell.yaml", "real_cell.yaml"])
def test_each_cell_file_gives_every_executor_setting(cell_file):
    # A setting the file left out would run the real cell on the built-in sim value.
    import dataclasses
    from vpg_executor.config import executor_parameters

    params = executor_parameters(CONFIG, cell_file)
    # The trajectory sample rate is the UR controller's on both cells, not a cell setting.
    assert {f.name for f in dataclasses.fields(ExecutorConfig)} - set(params) == {"sample_rate_hz"}
    config = ExecutorConfig.from_parameters(params)
    assert (config.gripper_open_width_m, config.grasp_depth_m) == \
        ((0.08, 0.03) if cell_file == "sim_cell.yaml" else (0.1, 0.04))


def node_parameters(rclpy_node, node_name, names):
    from rclpy.parameter import parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(rclpy_node, node_name)
    assert client.wait_for_services(timeout_sec=60.0), f"{node_name} offers no parameter services"
    answer = wait_for_future(rclpy_node, client.get_parameters(list(names)), timeout_s=20.0)
    return {name: parameter_value_to_python(value) for name, value in zip(names, answer.values)}


def test_on_the_real_cell_the_geometry_and_jaw_are_the_real_ones(node_processes, rclpy_node, tmp_path):
    # real_cell.yaml as the graph passes it, and no sim_cell.yaml to be found (VPG_CONFIG_DIR
    # without one, started outside the repository): reading the sim config would fail the node.
    import shutil
    from conftest import node_env

    config = tmp_path / "config"
    config.mkdir()
    shutil.copy(CONFIG / "real_cell.yaml", config / "real_cell.yaml")
    proc = node_processes.start(node_processes.executable("executor_node"), "--ros-args",
                                "--params-file", config / "real_cell.yaml", env=node_env(VPG_CONFIG_DIR=config),
                                cwd=tmp_path)
    names = ["gripper_open_width_m", "grasp_depth_m", "workspace", "table_height", "speed_scaling", "use_sim_time"]
    values = node_parameters(rclpy_node, "executor_node", names)
    assert proc.poll() is None, proc.stdout.read()
    assert values == {"gripper_open_width_m": 0.1, "grasp_depth_m": 0.04,
                      "workspace": [0.3, 0.748, -0.224, 0.224, -0.255, -0.1], "table_height": -0.255,
                      "speed_scaling": 0.5, "use_sim_time": False}
    node_processes.stop_all()
    assert "executor ready (autonomous=False, speed x0.5)" in proc.stdout.read()


def check_bag(path: pathlib.Path, expected_transitions: int):
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        trajectories = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()
                        if c.topic == "/scaled_joint_trajectory_controller/joint_trajectory"]
    ros2_counts = {}
    for message in read_ros2_messages(str(path)):
        ros2_counts[message.channel.topic] = ros2_counts.get(message.channel.topic, 0) + 1
    assert ros2_counts == {t: n for t, n in counts.items() if n}
    assert counts["/vpg/transitions"] == expected_transitions
    assert counts["/vpg/executed_action"] == 4
    assert counts["/vpg/heightmap"] > 4 and counts["/joint_states"] > 100
    assert len(trajectories) > 10

    kin = UR5Kinematics(CELL.tool_length, EXECUTOR.joint_position_limits)
    ws, margin = CELL.workspace, EXECUTOR.workspace_margin_m
    drop = np.asarray(CELL.drop_position)
    for msg in trajectories:
        times = np.array([0.0] + [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in msg.points])
        positions = np.array([msg.points[0].positions] + [p.positions for p in msg.points])
        assert check_limits(times[1:], positions[1:], EXECUTOR.limits).ok
        tcp = kin.forward_tool0_batch(positions)
        tcp_xyz = tcp[:, :3, 3] + kin.tool_length_m * tcp[:, :3, 2]
        assert tcp_xyz[:, 2].min() >= CELL.table_height + EXECUTOR.min_tcp_height_m - 1e-6
        end = tcp_xyz[-1]
        at_home = np.abs(positions[-1] - EXECUTOR.home).max() < 1e-6
        at_drop = np.linalg.norm(end - drop) < 1e-4
        assert at_home or at_drop or ws.contains_xy(end[0], end[1], margin), f"trajectory ends at {end}"
