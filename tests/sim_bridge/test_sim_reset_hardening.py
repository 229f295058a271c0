"""/sim/reset against a real sim_node process: bad requests are refused at once, naming what is
wrong, and leave the scene standing (issue 15 items 3 and 4); a good reset still works after
them; SIGINT stops the node without a traceback (item 9c)."""
import os
import signal
import subprocess

import numpy as np
import pytest

from conftest import CONFIG, call_idempotent, spin_until, wait_for_future

pytestmark = [pytest.mark.ros, pytest.mark.slow]

rclpy = pytest.importorskip("rclpy")
from builtin_interfaces.msg import Duration  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import Image, JointState  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402
from vpg_interfaces.msg import SceneState  # noqa: E402
from vpg_interfaces.srv import ResetScene  # noqa: E402

JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
HOME = [1.5708, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
CUBE = "4.obj 0.35 0.63 0.31 -0.5 0.05 0.026 0 0 0\n"
# Generous: a refusal is answered before any physics runs (the old node took > 120 s for these).
ANSWER_S = 30.0


def start_sim_node(node_processes, *params):
    return node_processes.start(node_processes.executable("sim_node"), "--ros-args", "--params-file",
                                CONFIG / "sim_cell.yaml", "-p", "default_num_objects:=4", *params)


def objects_of(scene):
    return [(o.name, o.mesh) for o in scene.objects]


def positions_of(scene):
    return np.array([[o.pose.position.x, o.pose.position.y, o.pose.position.z] for o in scene.objects])


def test_bad_resets_are_refused_and_keep_the_scene(node_processes, rclpy_node, tmp_path):
    cases = tmp_path / "cases"
    cases.mkdir()
    (cases / "cube.txt").write_text(CUBE)
    (cases / "empty.txt").write_text("")
    (cases / "nan.txt").write_text(CUBE + "4.obj 0.1 0.1 0.1 nan 0.0 0.026 0 0 0\n")
    (cases / "huge.txt").write_text(CUBE + "4.obj 0.1 0.1 0.1 -0.5 1e30 0.026 0 0 0\n")
    (cases / "mesh.txt").write_text(CUBE + "9.obj 0.1 0.1 0.1 -0.5 0.0 0.026 0 0 0\n")
    rows = [f"4.obj 0.1 0.1 0.1 {-0.7 + 0.4 * (i % 25) / 24:.4f} {-0.2 + 0.4 * (i // 25) / 19:.4f} 0.026 0 0 0"
            for i in range(500)]
    (cases / "lines500.txt").write_text("\n".join(rows) + "\n")
    (cases / "subdir").mkdir()
    (cases / "passwd.txt").symlink_to("/etc/passwd")
    proc = start_sim_node(node_processes, "-p", f"test_case_roots:=['{cases}']")
    node = rclpy_node
    scenes, clocks = [], []
    node.create_subscription(SceneState, "/sim/scene_state", scenes.append, 10)
    node.create_subscription(Clock, "/clock", clocks.append, 10)
    reset = node.create_client(ResetScene, "/sim/reset")
    assert reset.wait_for_service(timeout_sec=60.0), "sim_node's /sim/reset not discovered"
    assert spin_until(node, lambda: scenes, 60.0), "no /sim/scene_state"
    old = scenes[-1]
    assert len(old.objects) == 4 and old.objects_in_workspace == 4

    bad_requests = [
        (ResetScene.Request(num_objects=100000), "num_objects must be in 0..60 (max_objects), got 100000"),
        (ResetScene.Request(num_objects=61), "num_objects must be in 0..60"),
        (ResetScene.Request(num_objects=3, seed=-1), "seed must be an integer in 0..2^63-1, got -1"),
        (ResetScene.Request(test_case="lines500.txt"), "500 object lines; at most max_objects = 60"),
        (ResetScene.Request(test_case=str(cases / "missing.txt")), "not found under the test-case roots"),
        (ResetScene.Request(test_case=str(cases / "subdir")), "is a directory"),
        (ResetScene.Request(test_case=str(cases / "mesh.txt")), "line 2: mesh '9.obj' is not a block of the set"),
        (ResetScene.Request(test_case=str(cases / "nan.txt")), "line 2: position X = nan is not a finite number"),
        (ResetScene.Request(test_case=str(cases / "huge.txt")), "line 2: position Y = 1e+30 m is beyond"),
        (ResetScene.Request(test_case=str(cases / "empty.txt")), "holds no objects"),
        (ResetScene.Request(test_case="../../etc/passwd"), "outside the test-case roots"),
        (ResetScene.Request(test_case="/etc/passwd"), "outside the test-case roots"),
        (ResetScene.Request(test_case="passwd.txt"), "outside the test-case roots"),
        (ResetScene.Request(test_case=str(tmp_path / "cases" / ".." / "cases" / ".." / "x.txt")),
         "outside the test-case roots"),
    ]
    # Files by absolute path (as `vpg evaluate --test-cases DIR` sends them) and by name under a root.
    for request, reason in bad_requests:
        what = f"num_objects={request.num_objects} seed={request.seed} test_case={request.test_case!r}"
        response = wait_for_future(node, reset.call_async(request), ANSWER_S)
        assert not response.success, f"{what} was accepted: {response.message}"
        assert reason in response.message and "the scene is unchanged" in response.message, (what, response.message)
        assert response.objects_in_workspace == 4, (what, response.message)
        # The cell goes on: /clock moves and a scene state published after the answer still holds
        # the old objects where they were.
        seen, ticks = len(scenes), len(clocks)
        assert spin_until(node, lambda: len(scenes) >= seen + 2 and len(clocks) >= ticks + 10, 60.0), \
            f"sim_node stopped publishing after {what}: {proc.poll()}"
        now = scenes[-1]
        assert objects_of(now) == objects_of(old) and now.objects_in_workspace == 4, (what, objects_of(now))
        np.testing.assert_allclose(positions_of(now), positions_of(old), atol=2e-3, err_msg=what)

    # A good reset afterwards: a file under the extra root, then a shipped case by name.
    response = call_idempotent(node, reset, ResetScene.Request(test_case="cube.txt"))
    assert response.success and response.objects_in_workspace == 1, response.message
    assert spin_until(node, lambda: [o.mesh for o in scenes[-1].objects] == ["4.obj"], 30.0), objects_of(scenes[-1])
    response = call_idempotent(node, reset, ResetScene.Request(test_case="test-10-obj-02"))
    assert response.success and response.objects_in_workspace == 3, response.message
    response = call_idempotent(node, reset, ResetScene.Request(num_objects=60, seed=2))
    assert response.success and response.objects_in_workspace > 40, response.message


def test_sigint_stops_sim_node_without_a_traceback(node_processes, rclpy_node):
    proc = start_sim_node(node_processes, "-p", "render_without_subscribers:=true")
    node = rclpy_node
    colors, joints = [], []
    node.create_subscription(Image, "/camera/camera/color/image_raw", colors.append,
                             QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE))
    node.create_subscription(JointState, "/joint_states", joints.append, 10)
    arm = node.create_publisher(JointTrajectory, "/scaled_joint_trajectory_controller/joint_trajectory", 10)
    assert spin_until(node, lambda: len(colors) >= 2 and joints and arm.get_subscription_count() > 0, 90.0), \
        f"{len(colors)} frames, {len(joints)} joint states"
    # A slow wrist turn keeps every publisher busy when the signal comes: the physics loop, and the
    # camera thread (a moving arm is a new frame to render each time, never a reused one).
    turn = JointTrajectory(joint_names=JOINTS)
    turn.points.append(JointTrajectoryPoint(positions=HOME[:5] + [3.0], time_from_start=Duration(sec=60)))
    arm.publish(turn)
    assert spin_until(node, lambda: abs(joints[-1].position[5]) > 0.05, 30.0), joints[-1].position
    frames = len(colors)
    assert spin_until(node, lambda: len(colors) >= frames + 2, 30.0), "no frames of the moving arm"
    os.killpg(proc.pid, signal.SIGINT)  # as the launcher and a terminal's Ctrl-C deliver it
    try:
        output, _ = proc.communicate(timeout=30.0)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        output, _ = proc.communicate()
        pytest.fail(f"sim_node still running 30 s after SIGINT:\n{output[-3000:]}")
    assert "Traceback" not in output and "context is invalid" not in output, output[-3000:]
    assert proc.returncode == 0, (proc.returncode, output[-3000:])
