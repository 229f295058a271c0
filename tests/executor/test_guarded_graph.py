"""Contact through the node graph (issue 14): sim_node's wrench follows contact, and a guarded
grasp descent through executor_node stops on a neighbour, with the force in its Transition and
result, every phase on /vpg/executor_phase, and the contact streams in the bag.

Real processes on this session's ROS domain; every wait is on discovery or on messages."""
import dataclasses
import math

import numpy as np
import pytest

from conftest import (CONFIG, call_idempotent, node_parameters, send_goal_idempotent, spin_until, wait_executor_ready,
                      wait_for_future)

rclpy = pytest.importorskip("rclpy")
from action_msgs.msg import GoalStatus, GoalStatusArray  # noqa: E402
from builtin_interfaces.msg import Duration, Time  # noqa: E402
from geometry_msgs.msg import WrenchStamped  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402
from vpg_interfaces.action import ExecutePrimitive  # noqa: E402
from vpg_interfaces.msg import Action, ContactState, Heightmap, PrimitivePhase, SceneState, Transition  # noqa: E402
from vpg_interfaces.srv import ResetScene  # noqa: E402

from vpg_executor.config import ExecutorConfig  # noqa: E402
from vpg_executor.force_guard import ForceGuard  # noqa: E402
from vpg_executor.kinematics import UR5Kinematics  # noqa: E402
from vpg_executor.motion import MotionError  # noqa: E402
from vpg_executor.ros_motion import WRENCH_TOPIC, RosTopicBackend  # noqa: E402
from vpg_executor.trajectory import plan_joint_motion  # noqa: E402
from vpg_perception.cell_config import load_cell_config, read_node_parameters  # noqa: E402
from vpg_sim_bridge import ros_messages as conv  # noqa: E402
from vpg_sim_bridge.contacts import ContactSample  # noqa: E402

CELL = load_cell_config(CONFIG / "sim_cell.yaml")
EXECUTOR = ExecutorConfig.from_parameters(read_node_parameters(CONFIG / "sim_cell.yaml", "executor_node"))
CONTACTS_TOPIC = "/sim/contacts"
PHASE_TOPIC = "/vpg/executor_phase"
TRAJECTORY_TOPIC = "/scaled_joint_trajectory_controller/joint_trajectory"
# Reliable and deep: the ground truth must not drop samples in the test either.
CONTACTS_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
# A lone cube, well away from where the arm presses on the table.
CUBE_AWAY = "4.obj 0.35 0.63 0.31 -0.35 -0.15 0.026 0 0 0\n"
PRESS_XY = (-0.6, 0.12)


def seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def force_n(msg: WrenchStamped) -> float:
    f = msg.wrench.force
    return math.sqrt(f.x ** 2 + f.y ** 2 + f.z ** 2)


def joint_trajectory(names, times_s, positions) -> JointTrajectory:
    msg = JointTrajectory(joint_names=list(names))
    for t, q in zip(times_s, positions):
        sec, nanosec = divmod(int(round(t * 1e9)), 1_000_000_000)
        msg.points.append(JointTrajectoryPoint(positions=[float(v) for v in q],
                                               time_from_start=Duration(sec=sec, nanosec=nanosec)))
    return msg


# --- message conversions at sim_node's edge --------------------------------------------------------

def test_the_wrench_message_is_the_broadcasters_in_tool0():
    msg = conv.wrench_stamped(Time(sec=3, nanosec=5), [1.0, -2.0, -30.5, 0.1, 0.2, -0.3])
    assert msg.header.frame_id == "tool0" and (msg.header.stamp.sec, msg.header.stamp.nanosec) == (3, 5)
    assert (msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z) == (1.0, -2.0, -30.5)
    assert (msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z) == (0.1, 0.2, -0.3)


def test_the_contact_state_pairs_bodies_links_and_forces():
    msg = conv.contact_state(Time(sec=1), [ContactSample("object_2", "finger_left", 7.5),
                                           ContactSample("table", "finger_right", 40.0)])
    assert list(msg.body_names) == ["object_2", "table"]
    assert list(msg.robot_links) == ["finger_left", "finger_right"]
    assert list(msg.normal_force) == [7.5, 40.0] and msg.header.frame_id == "base"
    assert conv.contact_state(Time(), []).body_names == []


# --- the executor's guard needs the sensor --------------------------------------------------------

@pytest.mark.ros
def test_a_guarded_motion_without_any_wrench_is_refused_before_anything_is_sent(rclpy_node):
    sent = []
    rclpy_node.create_subscription(JointTrajectory, TRAJECTORY_TOPIC, sent.append, 10)
    # Without the safety gate, whose missing status topics would refuse first.
    backend = RosTopicBackend(rclpy_node, dataclasses.replace(EXECUTOR, require_robot_ready=False), None)
    try:
        assert backend.wrench() is None
        trajectory = plan_joint_motion(EXECUTOR.home, EXECUTOR.home + 0.05, EXECUTOR.limits, EXECUTOR.joint_names,
                                       EXECUTOR.sample_period_s, "descend")
        with pytest.raises(MotionError, match=f"descend: guarded motion refused, no {WRENCH_TOPIC} received yet"):
            backend.execute(trajectory, lambda: False, guard=ForceGuard(EXECUTOR.contact_force_limit_n))
        # A trajectory the backend had sent would come before a marker sent after the refusal.
        marker = rclpy_node.create_publisher(JointTrajectory, TRAJECTORY_TOPIC, 10)
        assert spin_until(rclpy_node, lambda: rclpy_node.count_subscribers(TRAJECTORY_TOPIC) >= 1, 10.0)
        marker.publish(JointTrajectory(joint_names=["marker"]))
        assert spin_until(rclpy_node, lambda: sent, 10.0)
        assert [list(m.joint_names) for m in sent] == [["marker"]]
    finally:
        backend.close()


# --- sim_node: the wrench follows contact ----------------------------------------------------------

@pytest.fixture
def sim_alone(node_processes, tmp_path):
    case = tmp_path / "cube_away.txt"
    case.write_text(CUBE_AWAY)
    proc = node_processes.start(node_processes.executable("sim_node"), "--ros-args", "--params-file",
                                CONFIG / "sim_cell.yaml", "-p", f"test_case:={case}")
    yield proc
    assert proc.poll() is None, f"sim_node died: {proc.stdout.read() if proc.stdout else ''}"


@pytest.mark.ros
@pytest.mark.slow
def test_sim_node_wrench_reads_zero_at_home_and_a_press_on_the_table(sim_alone, rclpy_node):
    node = rclpy_node
    wrenches, contacts, joints = [], [], []
    # The executor's QoS (best effort) against sim_node's reliable publisher: they must match.
    node.create_subscription(WrenchStamped, WRENCH_TOPIC, wrenches.append, qos_profile_sensor_data)
    node.create_subscription(ContactState, CONTACTS_TOPIC, contacts.append, CONTACTS_QOS)
    node.create_subscription(JointState, "/joint_states", joints.append, 10)
    trajectory_pub = node.create_publisher(JointTrajectory, TRAJECTORY_TOPIC, 10)
    assert node_parameters(node, "sim_node", ["wrench_rate_hz"]) == {"wrench_rate_hz": 125.0}
    # Pressing into the table on purpose: the UR stand-in's protective stop would hold the arm there.
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    answer = wait_for_future(node, AsyncParameterClient(node, "sim_node").set_parameters(
        [Parameter("protective_stop_force_n", value=0.0)]))
    assert all(r.successful for r in answer.results), [r.reason for r in answer.results]
    info = node.get_publishers_info_by_topic(WRENCH_TOPIC)
    # (Discovery carries reliability and durability, not the history depth.)
    assert len(info) == 1 and info[0].qos_profile.reliability == ReliabilityPolicy.RELIABLE

    # At home the robot touches nothing.
    assert spin_until(node, lambda: len(wrenches) >= 30 and len(contacts) >= 30 and joints, 60.0), \
        f"{len(wrenches)} wrench, {len(contacts)} contact messages"
    assert {w.header.frame_id for w in wrenches} == {"tool0"}
    assert max(force_n(w) for w in wrenches[-30:]) < 0.5
    assert all(not c.body_names for c in contacts[-30:])
    # One sample per 8 ms of simulated time, taken between 240 Hz physics steps.
    stamps = [seconds(c.header.stamp) for c in contacts]
    gaps = np.diff(stamps)
    assert gaps.min() > 0 and 1.0 / 240 - 1e-6 <= np.median(gaps) <= 1.0 / 120 + 1e-6, gaps

    # Down onto the table, fingertips 4 mm into it: the table pushes the tool up, -z of a tool0
    # that points down, and /sim/contacts names it.
    kin = UR5Kinematics(CELL.tool_length, tuple(EXECUTOR.joint_position_limits), elbow_up=True)
    home = np.array(joints[-1].position)
    above = kin.solve_top_down([*PRESS_XY, 0.08], 0.0, home)
    pressed = kin.solve_top_down([*PRESS_XY, CELL.table_height - 0.004], 0.0, above)
    trajectory_pub.publish(joint_trajectory(joints[-1].name, [3.0, 5.0], [above, pressed]))
    assert spin_until(node, lambda: wrenches and force_n(wrenches[-1]) > 20.0, 60.0), \
        f"latest |F| {force_n(wrenches[-1]):.2f} N"
    press = wrenches[-1]
    assert press.wrench.force.z < -20.0, press.wrench
    assert spin_until(node, lambda: contacts[-1].header.stamp.sec >= press.header.stamp.sec
                      and "table" in contacts[-1].body_names, 20.0), contacts[-1]
    touching = contacts[-1]
    links = {link for body, link in zip(touching.body_names, touching.robot_links) if body == "table"}
    assert links and links <= {"finger_left", "finger_right"}, touching
    assert sum(f for body, f in zip(touching.body_names, touching.normal_force) if body == "table") > 20.0

    # Lifted off again: nothing touches, the wrench is back to zero.
    trajectory_pub.publish(joint_trajectory(joints[-1].name, [2.0], [above]))
    assert spin_until(node, lambda: force_n(wrenches[-1]) < 0.5 and not contacts[-1].body_names
                      and np.abs(np.array(joints[-1].position) - above).max() < 0.01, 60.0), wrenches[-1]


@pytest.mark.ros
@pytest.mark.slow
def test_sim_node_tool_contact_stops_a_descent_onto_the_table_in_the_controller(sim_alone, rclpy_node):
    """The tool_contact_controller stand-in: with a goal running, a trajectory into the table stops
    at first contact, held by the controller (no PC reacts here at all), and the goal succeeds; a
    goal cancelled before any contact ends cancelled."""
    from ur_msgs.action import ToolContact

    from vpg_sim_bridge.tool_contact_standin import ACTION_NAME

    node = rclpy_node
    wrenches, joints = [], []
    node.create_subscription(WrenchStamped, WRENCH_TOPIC, wrenches.append, qos_profile_sensor_data)
    node.create_subscription(JointState, "/joint_states", joints.append, 10)
    trajectory_pub = node.create_publisher(JointTrajectory, TRAJECTORY_TOPIC, 10)
    client = ActionClient(node, ToolContact, ACTION_NAME)
    assert client.wait_for_server(timeout_sec=60.0)
    assert spin_until(node, lambda: joints and wrenches and node.count_subscribers(TRAJECTORY_TOPIC) >= 1, 60.0)
    limit = node_parameters(node, "sim_node", ["tool_contact_force_n"])["tool_contact_force_n"]

    # Cancelled with nothing touched.
    idle = send_goal_idempotent(node, client, ToolContact.Goal())
    assert idle.accepted
    wait_for_future(node, idle.cancel_goal_async())
    ended = wait_for_future(node, idle.get_result_async(), 30.0)
    assert ended.status == GoalStatus.STATUS_CANCELED and ended.result.result == ToolContact.Result.CANCELLED_BY_USER

    kin = UR5Kinematics(CELL.tool_length, tuple(EXECUTOR.joint_position_limits), elbow_up=True)
    home = np.array(joints[-1].position)
    above = kin.solve_top_down([*PRESS_XY, 0.08], 0.0, home)
    trajectory_pub.publish(joint_trajectory(joints[-1].name, [3.0], [above]))
    assert spin_until(node, lambda: np.abs(np.array(joints[-1].position) - above).max() < 0.01, 60.0)
    # Armed, then down to 2 cm inside the table: far past anything a stop could allow.
    armed = send_goal_idempotent(node, client, ToolContact.Goal())
    assert armed.accepted
    through = kin.solve_top_down([*PRESS_XY, CELL.table_height - 0.02], 0.0, above)
    trajectory_pub.publish(joint_trajectory(joints[-1].name, [2.0], [through]))
    done = wait_for_future(node, armed.get_result_async(), 60.0)
    assert done.status == GoalStatus.STATUS_SUCCEEDED and done.result.result == ToolContact.Result.SUCCESS
    # Stepped back to where it was free: after the trajectory's own end the fingertips are at the
    # table's surface, not 2 cm into it, and press on nothing.
    end = seconds(joints[-1].header.stamp) + 2.5
    assert spin_until(node, lambda: seconds(joints[-1].header.stamp) > end, 60.0)
    tcp_z = kin.forward(np.array(joints[-1].position))[2, 3]
    assert CELL.table_height - 0.004 < tcp_z < CELL.table_height + 0.01, tcp_z
    assert spin_until(node, lambda: seconds(wrenches[-1].header.stamp) > end, 30.0)
    assert force_n(wrenches[-1]) < limit, [(round(seconds(w.header.stamp), 3), round(force_n(w), 1)) for w in wrenches if force_n(w) > 0.1][:60]
    client.destroy()


# --- executor_node: a grasp descent that lands on a neighbour --------------------------------------

@pytest.fixture
def graph(node_processes, tmp_path):
    # The UR stand-in's protective stop is off here: these tests are about the executor's own guard.
    # Whether the stop trips as well depends on how fast the guard's hold reaches sim_node, which on
    # a loaded 2-core machine is sometimes 3 control cycles (a CI run saw 191 N held and the lift
    # refused). The stop and the gate after it are tested in test_safety_gate.py.
    overlay = tmp_path / "no_protective_stop.yaml"
    overlay.write_text("sim_node:\n  ros__parameters:\n    protective_stop_force_n: 0.0\n")
    params = ["--ros-args", "--params-file", str(CONFIG / "sim_cell.yaml"), "--params-file", str(overlay)]
    procs = [node_processes.start(node_processes.executable("sim_node"), *params, "-p", "default_num_objects:=1"),
             node_processes.start(node_processes.executable("heightmap_node"), *params),
             node_processes.start(node_processes.executable("executor_node"), *params, "-p", "record:=true",
                                  "-p", "record_name:=guarded", "-p", f"record_dir:={tmp_path}")]
    yield tmp_path / "guarded.mcap", procs


def action_at(primitive, x, y, rotation):
    row, col = CELL.workspace.xy_to_pixel(x, y, CELL.heightmap_resolution)
    action = Action(primitive=primitive, pixel_row=row, pixel_col=col, rotation_index=rotation,
                    angle=rotation * 2 * math.pi / EXECUTOR.num_rotations)
    action.pose.header.frame_id = "base"
    action.pose.pose.position.x, action.pose.pose.position.y = float(x), float(y)
    return action


def positions(scene: SceneState) -> dict[str, np.ndarray]:
    return {o.name: np.array([o.pose.position.x, o.pose.position.y, o.pose.position.z])
            for o in scene.objects if o.in_workspace}


def corner_and_neighbour(placed: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The block farthest from the pack's centre (a corner: its outer side is free) and its nearest
    neighbour."""
    xy = {name: p[:2] for name, p in placed.items()}
    centre = np.mean(list(xy.values()), axis=0)
    corner = max(xy, key=lambda n: np.linalg.norm(xy[n] - centre))
    neighbour = min((n for n in xy if n != corner), key=lambda n: np.linalg.norm(xy[n] - xy[corner]))
    return xy[corner], xy[neighbour]


@pytest.mark.ros
@pytest.mark.slow
def test_a_grasp_whose_finger_lands_on_a_neighbour_stops_on_contact(graph, rclpy_node, node_processes):
    bag_path, procs = graph
    node = rclpy_node
    transitions, phases, scenes, heightmaps = [], [], [], []
    node.create_subscription(Transition, "/vpg/transitions", transitions.append, 10)
    node.create_subscription(PrimitivePhase, PHASE_TOPIC, phases.append, 50)
    node.create_subscription(SceneState, "/sim/scene_state", scenes.append, 10)
    node.create_subscription(Heightmap, "/vpg/heightmap", heightmaps.append, 2)
    # The executor arms the controller's tool contact for the descent: its goals' states.
    tool_contact_states = []
    node.create_subscription(GoalStatusArray, "/tool_contact_controller/detect_tool_contact/_action/status",
                             lambda msg: tool_contact_states.extend(s.status for s in msg.status_list), 10)
    reset = node.create_client(ResetScene, "/sim/reset")
    client = ActionClient(node, ExecutePrimitive, "/vpg/execute")
    assert reset.wait_for_service(timeout_sec=60.0) and client.wait_for_server(timeout_sec=60.0)
    wait_executor_ready(node)
    assert node_parameters(node, "sim_node", ["protective_stop_force_n"]) == {"protective_stop_force_n": 0.0}
    assert spin_until(node, lambda: node.count_subscribers(PHASE_TOPIC) >= 2, 30.0), "recorder not on the phases"

    # A flush grid of 5 cm cubes, 0.5-1 mm apart: no finger fits between two of them.
    answer = call_idempotent(node, reset, ResetScene.Request(test_case="packed:cube_grid", seed=3))
    assert answer.success and answer.objects_in_workspace >= 4, answer.message
    count = len(heightmaps)
    assert spin_until(node, lambda: len(heightmaps) > count + 1, 60.0), "no fresh heightmap after the reset"
    assert spin_until(node, lambda: len(scenes) > 1 and len(positions(scenes[-1])) == answer.objects_in_workspace,
                      30.0)
    before = positions(scenes[-1])

    # Jaws closing from a corner cube towards its neighbour: the outer finger goes down free, the
    # inner one lands on the neighbour's top.
    corner, neighbour = corner_and_neighbour(before)
    step = 2 * math.pi / EXECUTOR.num_rotations
    towards = math.atan2(*(neighbour - corner)[::-1])
    rotation = int(round(towards / step)) % EXECUTOR.num_rotations
    feedback = []
    goal = wait_for_future(node, client.send_goal_async(
        ExecutePrimitive.Goal(action=action_at(Action.GRASP, *corner, rotation)),
        lambda msg: feedback.append(msg.feedback.phase)), 30.0)
    assert goal.accepted
    result = wait_for_future(node, goal.get_result_async(), 180.0)
    assert result.status == GoalStatus.STATUS_SUCCEEDED, result.result.message
    outcome = result.result
    assert outcome.contact_stop, outcome
    assert outcome.max_force > EXECUTOR.contact_force_limit_n, outcome
    assert not outcome.grasp_success and outcome.reward == 0.0, outcome
    # The controller saw the contact too (its goal succeeded): the stop does not wait on this PC.
    assert spin_until(node, lambda: GoalStatus.STATUS_SUCCEEDED in tool_contact_states, 20.0), tool_contact_states

    assert spin_until(node, lambda: transitions and phases and phases[-1].phase == "done", 20.0)
    transition = transitions[-1]
    assert transition.contact_stop and transition.max_force == pytest.approx(outcome.max_force)
    assert transition.max_force > 0.0 and transition.action.primitive == Action.GRASP
    # Every phase on the topic, as in the feedback; a finger on the neighbour's top holds nothing
    # between the pads, so the jaws never closed: the grasp lifted off as a failure.
    names = [p.phase for p in phases]
    assert names == feedback, (names, feedback)
    assert names[:3] == ["approach", "open", "descend"] and names[-1] == "done" and "close" not in names
    assert {p.primitive for p in phases} == {Action.GRASP}
    stamps = [seconds(p.header.stamp) for p in phases]
    assert stamps == sorted(stamps)

    # The stop came before anything was shoved: every cube within 1 cm of where it stood.
    end = transition.header.stamp
    assert spin_until(node, lambda: seconds(scenes[-1].header.stamp) > seconds(end), 30.0)
    after = positions(scenes[-1])
    assert after.keys() == before.keys()
    moved = {name: float(np.linalg.norm(after[name] - before[name])) for name in before}
    assert max(moved.values()) < 0.01, moved

    for proc in procs:
        assert proc.poll() is None, f"a node died: {proc.stdout.read() if proc.stdout else ''}"
    node_processes.stop_all()
    assert procs[2].returncode == 0, procs[2].stdout.read()
    check_contact_bag(bag_path, len(phases))


def check_contact_bag(path, expected_phases: int):
    """The bag holds the streams `vpg bag contacts` recomputes the contact rule from."""
    from vpg_executor.bag_cli import read_contact_records

    records = read_contact_records(path)
    counts = records["counts"]
    assert records["complete"]
    assert counts[PHASE_TOPIC] == expected_phases
    assert counts[CONTACTS_TOPIC] > 100 and counts[WRENCH_TOPIC] > 100, counts
    grasp = [t for t in records["transitions"] if t.primitive == Action.GRASP]
    assert len(grasp) == 1 and grasp[0].contact_stop and grasp[0].max_force_n > 0.0
    # The neighbour the finger pressed is in the ground truth, within the descent.
    descent = [p.t_s for p in records["phases"] if p.phase in ("descend", "lift")]
    pressed = [c for c in records["contacts"] if descent[0] <= c.t_s <= descent[1]
               and any(pair.body.startswith("object_") and pair.robot_link.startswith("finger")
                       for pair in c.pairs)]
    assert pressed, "no finger touched an object during the descent"
