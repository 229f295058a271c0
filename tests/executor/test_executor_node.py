"""executor_node as a real process beside sim_node and heightmap_node: a grasp and a push through
/vpg/execute (feedback per phase, Transitions), a cancelled goal that leaves the arm stopped, and
the recorded bag: readable by rosbags and mcap_ros2 with the right counts, every trajectory inside
the joint position / velocity / acceleration limits, every commanded tool position in bounds.
Then the hardening: bad goals refused before anything moves, a cancel that ends with the arm home
and out of the camera's view, and SIGINT in the middle of a goal within the launcher's grace."""
import inspect
import math
import os
import pathlib
import signal

import numpy as np
import pytest

from conftest import CONFIG, call_idempotent, node_parameters, spin_until, wait_executor_ready, wait_for_future

pytestmark = [pytest.mark.ros, pytest.mark.slow]

rclpy = pytest.importorskip("rclpy")
from action_msgs.msg import GoalStatus  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402
from vpg_interfaces.action import ExecutePrimitive  # noqa: E402
from vpg_interfaces.msg import Action, Heightmap, Transition  # noqa: E402
from vpg_interfaces.srv import ResetScene  # noqa: E402

from vpg_executor.config import ExecutorConfig  # noqa: E402
from vpg_executor.kinematics import UR5Kinematics  # noqa: E402
from vpg_executor.trajectory import check_limits  # noqa: E402
from vpg_perception.cell_config import load_cell_config, read_node_parameters  # noqa: E402
from vpg_perception.ros_conversions import msg_to_heightmap  # noqa: E402

CELL = load_cell_config(CONFIG / "sim_cell.yaml")
EXECUTOR = ExecutorConfig.from_parameters(read_node_parameters(CONFIG / "sim_cell.yaml", "executor_node"))


@pytest.fixture
def graph(node_processes, tmp_path):
    params = ["--ros-args", "--params-file", str(CONFIG / "sim_cell.yaml")]
    # The tests' cube case lies in tmp_path: sim_node opens test cases under its roots only.
    procs = [node_processes.start(node_processes.executable("sim_node"), *params, "-p", "default_num_objects:=1",
                                  "-p", f"test_case_roots:=['{tmp_path}']"),
             node_processes.start(node_processes.executable("heightmap_node"), *params),
             node_processes.start(node_processes.executable("executor_node"), *params, "-p", "record:=true",
                                  "-p", "record_name:=graph_test", "-p", f"record_dir:={tmp_path}",
                                  stdout=open(tmp_path / "executor.log", "w"))]
    yield tmp_path / "graph_test.mcap", procs


def executor_log(tmp_path) -> str:
    """The end of executor_node's output, for a failure message (a file, not a pipe nobody reads)."""
    path = tmp_path / "executor.log"
    return path.read_text()[-3000:] if path.exists() else "(no executor.log)"


def action_at(primitive, x, y, rotation):
    """A goal at base_link (x, y) and rotation ``rotation`` of 16 (the angle it stands for); the
    orientation is left at the message default (unset)."""
    row, col = CELL.workspace.xy_to_pixel(x, y, CELL.heightmap_resolution)
    action = Action(primitive=primitive, pixel_row=row, pixel_col=col, rotation_index=rotation,
                    angle=rotation * 2 * math.pi / EXECUTOR.num_rotations)
    action.pose.header.frame_id = "base"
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
    assert reset.wait_for_service(timeout_sec=60.0), "no /sim/reset"
    assert client.wait_for_server(timeout_sec=60.0), \
        f"no /vpg/execute (executor_node {'exited ' + str(procs[2].poll()) if procs[2].poll() is not None else 'running'}):" \
        f"\n{executor_log(tmp_path)}"
    wait_executor_ready(node)
    cube = tmp_path / "cube.txt"
    cube.write_text("4.obj 0.35 0.63 0.31 -0.5 0.05 0.026 0 0 0\n")

    def run(action, cancel_after_phase=None):
        assert call_idempotent(node, reset, ResetScene.Request(test_case=str(cube))).success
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
    result, phases = run(action_at(Action.GRASP, -0.5, 0.05, 1))
    assert result.status == GoalStatus.STATUS_SUCCEEDED, result.result.message
    assert result.result.grasp_success and result.result.reward == 1.0 and result.result.change_detected
    assert phases[:5] == ["approach", "open", "descend", "close", "lift"] and phases[-1] == "done"
    assert spin_until(node, lambda: len(transitions) > seen, 10.0)
    assert transitions[-1].reward == 1.0 and transitions[-1].action.primitive == Action.GRASP

    # Push the cube 10 cm along +x from just behind it: a changed scene, reward 0.5.
    result, phases = run(action_at(Action.PUSH, -0.5 - 0.04, 0.05, 0))
    assert result.status == GoalStatus.STATUS_SUCCEEDED, result.result.message
    assert result.result.change_detected and result.result.reward == 0.5
    assert phases == ["close", "approach", "descend", "push", "lift", "retreat", "observe", "done"]

    # Cancel during the descent: the goal ends cancelled and the arm holds still.
    result, phases = run(action_at(Action.GRASP, -0.5, 0.05, 0), cancel_after_phase="descend")
    assert result.status == GoalStatus.STATUS_CANCELED
    count = len(joints)
    assert spin_until(node, lambda: len(joints) > count + 10, 10.0)
    assert np.abs(joints[-1].velocity).max() < 0.05

    # An unreachable target is refused with a reason (and not recorded as executed); the server goes on.
    result, _ = run(action_at(Action.GRASP, -0.9, 0.0, 0))
    assert result.status == GoalStatus.STATUS_ABORTED
    assert result.result.message.startswith("refused: pixel_col -89 is outside the heightmap grid")

    for proc in procs:
        assert proc.poll() is None, f"a node died: {proc.stdout.read() if proc.stdout else ''}"
    node_processes.stop_all()
    assert procs[2].returncode == 0, executor_log(tmp_path)
    assert bag_path.is_file()
    check_bag(bag_path, expected_transitions=len(transitions), expected_actions=3)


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
    # The trajectory sample rate is the UR controller's on both cells, and num_rotations the
    # policy's: not cell settings.
    assert {f.name for f in dataclasses.fields(ExecutorConfig)} - set(params) == {"sample_rate_hz", "num_rotations"}
    config = ExecutorConfig.from_parameters(params)
    assert (config.gripper_open_width_m, config.grasp_depth_m) == \
        ((0.08, 0.03) if cell_file == "sim_cell.yaml" else (0.1, 0.04))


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


def check_bag(path: pathlib.Path, expected_transitions: int, expected_actions: int):
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        trajectories = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()
                        if c.topic == "/vpg/executor_trajectory"]
    ros2_counts = {}
    for message in read_ros2_messages(str(path)):
        ros2_counts[message.channel.topic] = ros2_counts.get(message.channel.topic, 0) + 1
    assert ros2_counts == {t: n for t, n in counts.items() if n}
    assert counts["/vpg/transitions"] == expected_transitions
    assert counts["/vpg/executed_action"] == expected_actions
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


# --- hardening: validation before anything moves, a cancel that goes home, SIGINT mid-goal --------

CUBE = "4.obj 0.35 0.63 0.31 -0.5 0.05 0.026 0 0 0\n"


class Cell:
    """The test's view of the running graph: its topics, /sim/reset and /vpg/execute."""

    def __init__(self, node, tmp_path):
        self.node = node
        self.transitions, self.joints, self.heightmaps, self.trajectories, self.gripper = [], [], [], [], []
        node.create_subscription(Transition, "/vpg/transitions", self.transitions.append, 10)
        node.create_subscription(JointState, "/joint_states", self.joints.append, 50)
        node.create_subscription(Heightmap, "/vpg/heightmap", self.heightmaps.append, 2)
        node.create_subscription(JointTrajectory, "/vpg/executor_trajectory",
                                 self.trajectories.append, 10)
        node.create_subscription(Float64MultiArray, "/onrobot/finger_width_controller/commands",
                                 self.gripper.append, 10)
        self.reset = node.create_client(ResetScene, "/sim/reset")
        self.client = ActionClient(node, ExecutePrimitive, "/vpg/execute")
        assert self.reset.wait_for_service(timeout_sec=60.0) and self.client.wait_for_server(timeout_sec=60.0)
        wait_executor_ready(node)
        self.case = tmp_path / "cube.txt"
        self.case.write_text(CUBE)

    def reset_to_the_cube(self):
        """The lone cube, and a heightmap of it (the arm at home, out of view)."""
        assert call_idempotent(self.node, self.reset, ResetScene.Request(test_case=str(self.case))).success
        count = len(self.heightmaps)
        assert spin_until(self.node, lambda: len(self.heightmaps) > count + 1, 60.0), "no heightmap after the reset"
        return self.heightmaps[-1]

    def send(self, action, on_feedback=None):
        goal = wait_for_future(self.node, self.client.send_goal_async(ExecutePrimitive.Goal(action=action),
                                                                      on_feedback), 30.0)
        assert goal.accepted
        return goal, goal.get_result_async()

    def latest_joints_after_now(self):
        """A /joint_states message sent after this call (its stamp: the sim clock now, or later)."""
        count = len(self.joints)
        assert spin_until(self.node, lambda: len(self.joints) > count + 1, 20.0), "no /joint_states"
        return self.joints[-1]


def stamp_ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def bad(field_path, value, base=None):
    """The cube grasp with one field of the Action set to ``value`` (``field_path`` dotted)."""
    action = base or action_at(Action.GRASP, -0.5, 0.05, 0)
    *parents, name = field_path.split(".")
    target = action
    for parent in parents:
        target = getattr(target, parent)
    setattr(target, name, value)
    return action


BAD_GOALS = [
    (bad("primitive", 7), "primitive 7 is neither PUSH"),
    (bad("pixel_row", -1), "pixel_row -1 is outside the heightmap grid"),
    (bad("pixel_row", 10000), "pixel_row 10000 is outside the heightmap grid"),
    (bad("pixel_col", 224), "pixel_col 224 is outside the heightmap grid"),
    (bad("rotation_index", 99), "rotation_index 99 is outside 0..15"),
    (bad("angle", math.inf), "angle inf is not a finite number"),
    (bad("angle", math.nan), "angle nan is not a finite number"),
    (bad("angle", 0.3), "angle 0.3000 rad does not match rotation_index 0"),
    (bad("grasp_depth", -0.01), "grasp_depth -0.01 must be a finite number of metres >= 0"),
    (bad("pose.header.frame_id", "map"), "pose.header.frame_id 'map' is not 'base'"),
    (bad("pose.pose.position.x", -0.9), "pose.pose.position x, y = -0.9000, 0.0500 m lies outside the workspace"),
    (bad("pose.pose.position.z", math.nan), "pose.pose.position (-0.5, 0.05, nan) holds a non-finite number"),
    # The tool turned a quarter turn about z but pointing up: not a top-down primitive.
    (bad("pose.pose.orientation.z", math.sqrt(0.5), bad("pose.pose.orientation.w", math.sqrt(0.5))),
     "pose.pose.orientation (0.0, 0.0, 0.7071, 0.7071) is 3.142 rad from the top-down tool"),
]


def test_bad_goals_are_refused_naming_the_field_before_anything_moves(graph, rclpy_node, tmp_path):
    cell = Cell(rclpy_node, tmp_path)
    # A heightmap is there and the arm rests: a goal that got through would run on the arm.
    cell.reset_to_the_cube()
    start = np.array(cell.latest_joints_after_now().position)
    refused = []
    for action, reason in BAD_GOALS:
        _, result_future = cell.send(action)
        result = wait_for_future(rclpy_node, result_future, 120.0)
        refused.append((result.status, result.result.message, reason))
    # Everything the executor might have sent in reply has had time to arrive.
    cell.latest_joints_after_now()
    wrong = [(message, reason) for status, message, reason in refused
             if status != GoalStatus.STATUS_ABORTED or not message.startswith(f"refused: {reason}")]
    assert not wrong, "\n".join(f"got {m!r}, expected 'refused: {r}...'" for m, r in wrong)
    assert cell.transitions == [] and cell.trajectories == [] and cell.gripper == []
    assert np.abs(np.array(cell.joints[-1].position) - start).max() < 1e-3


def test_a_cancelled_grasp_ends_at_home_out_of_the_cameras_view(graph, rclpy_node, tmp_path):
    cell = Cell(rclpy_node, tmp_path)
    scene = msg_to_heightmap(cell.reset_to_the_cube())
    scene_top = float(scene.height.max())
    assert 0.03 < scene_top < 0.08, "the cube is not where the test put it"
    holder = {}

    def cancel_in_the_descent(msg):
        if msg.feedback.phase == "descend" and "cancel" not in holder:
            holder["cancel"] = holder["goal"].cancel_goal_async()

    holder["goal"], result_future = cell.send(action_at(Action.GRASP, -0.5, 0.05, 0), cancel_in_the_descent)
    result = wait_for_future(rclpy_node, result_future, 120.0)
    assert result.status == GoalStatus.STATUS_CANCELED, result.result.message
    assert cell.transitions == []
    # The goal ended with the arm home and at rest ...
    joints = cell.latest_joints_after_now()
    assert np.abs(np.array(joints.position) - EXECUTOR.home).max() < EXECUTOR.goal_tolerance_rad
    assert np.abs(joints.velocity).max() < 0.05
    # ... so the next heightmap (from images taken after that joint state) shows the scene, not the arm.
    assert spin_until(rclpy_node, lambda: stamp_ns(cell.heightmaps[-1].header.stamp) > stamp_ns(joints.header.stamp),
                      60.0), "no heightmap after the cancel"
    after = msg_to_heightmap(cell.heightmaps[-1])
    assert float(after.height.max()) < scene_top + 0.01, f"the arm is in view: max height {after.height.max():.3f} m"
    message = result.result.message
    assert message.startswith("grasp cancelled") and message.endswith(", then sent home"), message


def test_sigint_in_the_middle_of_a_goal_stops_the_arm_and_exits_cleanly_within_the_grace(
        graph, rclpy_node, tmp_path):
    from vpg_bringup.graph.process_supervisor import ProcessSupervisor
    from vpg_executor.recorder import is_complete

    grace_s = inspect.signature(ProcessSupervisor).parameters["grace_s"].default
    bag_path, procs = graph
    executor = procs[2]
    cell = Cell(rclpy_node, tmp_path)
    cell.reset_to_the_cube()
    phases = []
    _, result_future = cell.send(action_at(Action.GRASP, -0.5, 0.05, 0), lambda msg: phases.append(msg.feedback.phase))
    assert spin_until(rclpy_node, lambda: "descend" in phases, 60.0), f"the grasp did not get to its descent: {phases}"
    # As the launcher stops a graph: SIGINT to the node's process group, SIGKILL after the grace.
    os.killpg(executor.pid, signal.SIGINT)
    try:
        code = executor.wait(timeout=grace_s)
    except Exception:
        pytest.fail(f"executor_node still running {grace_s} s after SIGINT in the middle of a goal")
    output = (tmp_path / "executor.log").read_text()
    assert code == 0, output
    assert "Traceback" not in output and "never retrieved" not in output, output
    assert is_complete(bag_path), "the bag was not closed"
    # The goal was answered before the node went, and the arm was braked to rest where it was.
    result = wait_for_future(rclpy_node, result_future, 10.0)
    assert result.status == GoalStatus.STATUS_ABORTED
    assert "executor_node is shutting down" in result.result.message
    assert spin_until(rclpy_node, lambda: np.abs(cell.joints[-1].velocity).max() < 0.01, 20.0)
