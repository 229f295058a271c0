"""policy_node as a real process: no heightmap -> a refusal at once; malformed heightmaps and
requests never crash it; a published heightmap gives an action in the workspace, Q heat maps on
the viewer topics; in training mode a Transition (by stamps) is learned from and checkpointed."""
import array
import math

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from builtin_interfaces.msg import Time  # noqa: E402
from sensor_msgs.msg import Image  # noqa: E402
from std_msgs.msg import Header  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from vpg_interfaces.msg import Heightmap, Transition as TransitionMsg  # noqa: E402
from vpg_interfaces.srv import SelectAction  # noqa: E402

from conftest import node_parameters, spin_until, wait_for_future  # noqa: E402
from vpg_policy.synthetic import block_scene  # noqa: E402
from vpg_perception.cell_config import load_cell_config  # noqa: E402
from vpg_perception.ros_conversions import heightmap_to_msg  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]
CELL = load_cell_config()


def heightmap_msg(stamp_s, seed=0):
    color, height, _ = block_scene(np.random.default_rng(seed))
    header = Header(frame_id="base", stamp=Time(sec=stamp_s, nanosec=0))
    return heightmap_to_msg(color, height, CELL.heightmap_resolution, CELL.workspace, header)


def malformed_heightmaps():
    good = heightmap_msg(1)
    bad_encoding = heightmap_msg(1)
    bad_encoding.color.encoding = "weird"
    short_data = heightmap_msg(1)
    short_data.height.data = array.array("B", bytes(100))
    wrong_workspace = heightmap_msg(1)
    wrong_workspace.workspace = [0.0, 1.0, 0.0, 1.0, 0.0, 1.0]
    small = Heightmap()
    small.header = good.header
    small.color = Image(height=2, width=2, encoding="rgb8", step=6, data=array.array("B", bytes(12)))
    small.height = Image(height=2, width=2, encoding="32FC1", step=8, data=array.array("B", bytes(16)))
    small.resolution = 0.224
    small.workspace = CELL.workspace.as_flat()
    zero_res = heightmap_msg(1)
    zero_res.resolution = 0.0
    return [bad_encoding, short_data, wrong_workspace, small, zero_res, Heightmap()]


def call(node, client, explore=False, allowed=()):
    request = SelectAction.Request(explore=explore)
    request.allowed_primitives = list(allowed)
    return wait_for_future(node, client.call_async(request), timeout_s=30.0)


def start_policy(node_processes, *params):
    argv = [node_processes.executable("policy_node"), "--ros-args", "-p", "max_heightmap_age_s:=60.0"]
    for param in params:
        argv += ["-p", param]
    return node_processes.start(*argv)


def test_select_action_round_trip_and_malformed_input(node_processes, rclpy_node):
    proc = start_policy(node_processes)
    client = rclpy_node.create_client(SelectAction, "/vpg/select_action")
    publisher = rclpy_node.create_publisher(Heightmap, "/vpg/heightmap", 10)
    grasp_maps = []
    rclpy_node.create_subscription(Image, "/vpg/q_maps/grasp", grasp_maps.append, 1)
    assert client.wait_for_service(timeout_sec=60.0), "policy_node never offered /vpg/select_action"

    first = call(rclpy_node, client)
    assert not first.success and "no heightmap" in first.message

    assert spin_until(rclpy_node, lambda: publisher.get_subscription_count() > 0)
    for msg in malformed_heightmaps() * 20:
        publisher.publish(msg)
    for allowed in ([7], [0, 200], [255]):
        answer = call(rclpy_node, client, allowed=allowed)
        assert not answer.success and "allowed_primitives" in answer.message
    assert not call(rclpy_node, client).success, "a malformed heightmap was accepted"
    assert proc.poll() is None, "policy_node died on malformed input"

    def answered():
        publisher.publish(heightmap_msg(5))
        return call(rclpy_node, client).success

    assert spin_until(rclpy_node, answered, timeout_s=30.0)
    response = call(rclpy_node, client, allowed=[1])
    action = response.action
    assert response.success and action.primitive == 1 and not action.explored
    assert 0 <= action.pixel_row < 224 and 0 <= action.pixel_col < 224 and 0 <= action.rotation_index < 16
    assert math.isclose(action.angle, action.rotation_index * 2 * math.pi / 16)
    assert action.pose.header.frame_id == "base" and action.heightmap_stamp.sec == 5
    ws = CELL.workspace
    assert ws.x_min <= action.pose.pose.position.x <= ws.x_max and ws.y_min <= action.pose.pose.position.y <= ws.y_max
    assert math.isclose(action.q_value, response.best_grasp_q, rel_tol=1e-5)
    assert 0 < response.inference_ms < 10_000
    assert spin_until(rclpy_node, lambda: bool(grasp_maps))
    assert grasp_maps[-1].encoding == "rgb8" and (grasp_maps[-1].height, grasp_maps[-1].width) == (224, 224)
    assert proc.poll() is None


def test_training_from_transition_stamps_and_reset(node_processes, rclpy_node, tmp_path):
    proc = start_policy(node_processes, "weights:=''", "training:=true", f"checkpoint_dir:={tmp_path}",
                        "save_interval:=1")
    client = rclpy_node.create_client(SelectAction, "/vpg/select_action")
    reset = rclpy_node.create_client(Trigger, "/vpg/reset_weights")
    publisher = rclpy_node.create_publisher(Heightmap, "/vpg/heightmap", 10)
    transitions = rclpy_node.create_publisher(TransitionMsg, "/vpg/transitions", 10)
    assert client.wait_for_service(timeout_sec=60.0) and reset.wait_for_service(timeout_sec=10.0)
    assert spin_until(rclpy_node, lambda: publisher.get_subscription_count() > 0
                      and transitions.get_subscription_count() > 0)

    def answered():
        publisher.publish(heightmap_msg(10, seed=1))
        publisher.publish(heightmap_msg(11, seed=2))
        return call(rclpy_node, client).success

    assert spin_until(rclpy_node, answered, timeout_s=30.0)
    bogus = TransitionMsg()
    bogus.heightmap_before_stamp.sec, bogus.heightmap_after_stamp.sec = 999, 1000
    transitions.publish(bogus)
    msg = TransitionMsg(reward=0.5, change_detected=True)
    msg.action.primitive, msg.action.pixel_row, msg.action.pixel_col, msg.action.rotation_index = 0, 100, 120, 3
    msg.heightmap_before_stamp.sec, msg.heightmap_after_stamp.sec = 10, 11
    transitions.publish(msg)
    checkpoint = tmp_path / "latest.pt"
    assert spin_until(rclpy_node, checkpoint.exists, timeout_s=60.0), "no checkpoint after a transition"
    answer = wait_for_future(rclpy_node, reset.call_async(Trigger.Request()), timeout_s=30.0)
    assert answer.success and "initial" in answer.message
    assert proc.poll() is None


def test_on_the_real_cell_the_jaw_is_the_real_executors(node_processes, rclpy_node, tmp_path):
    # The graph's parameters for the real cell, and no sim_cell.yaml to be found (VPG_CONFIG_DIR
    # without one, started outside the repository): reading the sim config would fail the node.
    import shutil
    from conftest import CONFIG, node_env

    config = tmp_path / "config"
    config.mkdir()
    for name in ("real_cell.yaml", "policy.yaml"):
        shutil.copy(CONFIG / name, config / name)
    # A checkpoint's jaw setting, as `vpg evaluate` passes it (a node section, given last), still wins.
    overrides = tmp_path / "policy_node.overrides.yaml"
    overrides.write_text("policy_node:\n  ros__parameters:\n    weights: ''\n    jaw_pad_width_m: 0.02\n")
    proc = node_processes.start(node_processes.executable("policy_node"), "--ros-args",
                                "--params-file", config / "real_cell.yaml", "--params-file", config / "policy.yaml",
                                "--params-file", overrides, env=node_env(VPG_CONFIG_DIR=config), cwd=tmp_path)
    names = ["jaw_opening_m", "jaw_grasp_depth_m", "jaw_pad_width_m", "gripper_open_width_m", "workspace"]
    values = node_parameters(rclpy_node, "policy_node", names)
    assert proc.poll() is None, proc.stdout.read()
    assert values["jaw_opening_m"] == values["gripper_open_width_m"] == 0.1
    assert values["jaw_grasp_depth_m"] == 0.04 and values["jaw_pad_width_m"] == 0.02
    assert values["workspace"] == [0.3, 0.748, -0.224, 0.224, -0.255, -0.1]
    # And the grasp check uses them: the node logs its PolicyConfig's jaw at start-up.
    node_processes.stop_all()
    assert "jaw opening 0.1 m, pad 0.02 m, depth 0.04 m" in proc.stdout.read()


def test_bare_node_has_the_sim_cell_jaw(node_processes, rclpy_node):
    start_policy(node_processes, "weights:=''")
    values = node_parameters(rclpy_node, "policy_node", ["jaw_opening_m", "jaw_grasp_depth_m", "jaw_pad_width_m"])
    assert values == {"jaw_opening_m": 0.08, "jaw_grasp_depth_m": 0.03, "jaw_pad_width_m": 0.03}
