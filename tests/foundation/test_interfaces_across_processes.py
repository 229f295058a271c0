"""Our message types over real Fast DDS between two processes: both services, the action, and a
640x480 image topic on the shared-memory profile."""
import sys

import numpy as np
import pytest

from conftest import call_idempotent, send_goal_idempotent, spin_until, wait_for_future

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip("rclpy")
from rclpy.action import ActionClient  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import Image  # noqa: E402
from vpg_interfaces.action import ExecutePrimitive  # noqa: E402
from vpg_interfaces.msg import Action, Heightmap, SceneState, Transition  # noqa: E402
from vpg_interfaces.srv import ResetScene, SelectAction  # noqa: E402

SERVER = __file__.replace("test_interfaces_across_processes.py", "interface_echo_server.py")


@pytest.fixture
def echo_server(node_processes):
    return node_processes.start(sys.executable, SERVER)


def test_types_import_and_carry_documented_constants():
    assert (Action.PUSH, Action.GRASP) == (0, 1)
    heightmap = Heightmap()
    assert len(heightmap.workspace) == 6
    assert hasattr(Transition(), "heightmap_after_stamp")
    assert SceneState().objects == []


def test_select_action_round_trip(echo_server, rclpy_node):
    client = rclpy_node.create_client(SelectAction, "/vpg/select_action")
    assert client.wait_for_service(timeout_sec=30.0), "select_action server not discovered"
    request = SelectAction.Request(explore=True, allowed_primitives=[Action.GRASP])
    # The echo's answer depends on the request only: a resend after a dropped answer is safe.
    response = call_idempotent(rclpy_node, client, request, resend_after_s=15.0)
    assert response.success
    assert response.action.primitive == Action.GRASP and response.action.explored
    assert response.message == "allowed=[1]"


def test_reset_scene_round_trip(echo_server, rclpy_node):
    client = rclpy_node.create_client(ResetScene, "/sim/reset")
    assert client.wait_for_service(timeout_sec=30.0)
    response = call_idempotent(rclpy_node, client, ResetScene.Request(num_objects=7, test_case="case.txt", seed=42),
                               resend_after_s=15.0)
    assert response.success and response.objects_in_workspace == 7
    assert response.message == "seed=42 test_case=case.txt"


def test_execute_action_round_trip_with_feedback(echo_server, rclpy_node):
    client = ActionClient(rclpy_node, ExecutePrimitive, "/vpg/execute")
    assert client.wait_for_server(timeout_sec=30.0)
    phases = []
    goal = ExecutePrimitive.Goal()
    goal.action.primitive = Action.GRASP
    goal.action.pixel_row = 117
    # By goal: a resent goal runs as well, with feedback of its own.
    handle = send_goal_idempotent(rclpy_node, client, goal, feedback_callback=lambda f: phases.append(
        (bytes(f.goal_id.uuid), f.feedback.phase)))
    assert handle.accepted
    result = wait_for_future(rclpy_node, handle.get_result_async()).result
    assert result.success and result.grasp_success and result.reward == 1.0
    assert result.message == "row=117"
    expected = ["approach", "descend", "close", "lift"]
    mine = bytes(handle.goal_id.uuid)
    spin_until(rclpy_node, lambda: sum(g == mine for g, _ in phases) == 4, timeout_s=10.0)
    phases = [phase for g, phase in phases if g == mine]
    # Feedback sent before the server has matched the client's feedback subscriber may be lost
    # (volatile QoS); what arrives must be in phase order.
    assert phases and phases == [p for p in expected if p in phases], phases
    client.destroy()


def test_640x480_image_topic_arrives_intact(echo_server, rclpy_node):
    frames = []
    rclpy_node.create_subscription(Image, "/camera/camera/color/image_raw", frames.append,
                                   QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE))
    assert spin_until(rclpy_node, lambda: len(frames) >= 5, timeout_s=30.0), f"{len(frames)} frames"
    msg = frames[-1]
    pixels = np.frombuffer(msg.data, np.uint8).reshape(480, 640, 3)
    assert (msg.width, msg.height, msg.encoding) == (640, 480, "rgb8")
    assert tuple(pixels[240, 320]) == (1, 2, 3)
    sequence = [int(np.frombuffer(f.data, np.uint8)[0]) for f in frames[-5:]]
    assert all((b - a) % 256 >= 1 for a, b in zip(sequence, sequence[1:])), sequence
