"""sim_node as a real process over Fast DDS: reset round trip, camera frames, joint states,
trajectories (followed and rejected), gripper, scene state, /clock."""
import numpy as np
import pytest

from conftest import CONFIG, call_idempotent, spin_until, wait_for_future

pytestmark = [pytest.mark.ros, pytest.mark.slow]

rclpy = pytest.importorskip("rclpy")
from builtin_interfaces.msg import Duration  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import CameraInfo, Image, JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402
from vpg_interfaces.msg import SceneState  # noqa: E402
from vpg_interfaces.srv import ResetScene  # noqa: E402

JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
HOME = np.array([1.5708, -1.5708, 1.5708, -1.5708, -1.5708, 0.0])
SENSOR_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)


@pytest.fixture
def sim_node(node_processes):
    proc = node_processes.start(node_processes.executable("sim_node"), "--ros-args",
                                "--params-file", CONFIG / "sim_cell.yaml", "-p", "default_num_objects:=4")
    yield proc
    assert proc.poll() is None, f"sim_node died: {proc.stdout.read() if proc.stdout else ''}"


class Latest:
    def __init__(self):
        self.msgs = []

    def __call__(self, msg):
        self.msgs.append(msg)

    @property
    def last(self):
        return self.msgs[-1] if self.msgs else None


def trajectory(names, times, positions):
    msg = JointTrajectory(joint_names=list(names))
    for t, q in zip(times, positions):
        msg.points.append(JointTrajectoryPoint(positions=[float(v) for v in q],
                                               time_from_start=Duration(sec=int(t), nanosec=int(round((t % 1) * 1e9)))))
    return msg


def test_sim_node_graph(sim_node, rclpy_node):
    node = rclpy_node
    joints, fingers, scenes, clocks, colors, depths, infos = (Latest() for _ in range(7))
    node.create_subscription(JointState, "/joint_states", joints, 10)
    node.create_subscription(JointState, "/onrobot/joint_states", fingers, 10)
    node.create_subscription(SceneState, "/sim/scene_state", scenes, 10)
    node.create_subscription(Clock, "/clock", clocks, 10)
    node.create_subscription(Image, "/camera/camera/color/image_raw", colors, SENSOR_QOS)
    node.create_subscription(Image, "/camera/camera/aligned_depth_to_color/image_raw", depths, SENSOR_QOS)
    node.create_subscription(CameraInfo, "/camera/camera/color/camera_info", infos, SENSOR_QOS)
    traj_pub = node.create_publisher(JointTrajectory, "/scaled_joint_trajectory_controller/joint_trajectory", 10)
    grip_pub = node.create_publisher(Float64MultiArray, "/onrobot/finger_width_controller/commands", 10)
    reset = node.create_client(ResetScene, "/sim/reset")
    assert reset.wait_for_service(timeout_sec=60.0), "sim_node's /sim/reset not discovered"

    # The start-up scene takes default_num_objects from the command line.
    assert spin_until(node, lambda: scenes.last is not None, 30.0), "no /sim/scene_state"
    assert len(scenes.last.objects) == 4

    # /sim/reset round trip: a shipped test case by name (then the camera), a seeded random drop, a bad path.
    response = call_idempotent(node, reset, ResetScene.Request(test_case="test-10-obj-02.txt"))
    assert response.success and response.objects_in_workspace == 3, response.message
    assert spin_until(node, lambda: scenes.last is not None and scenes.last.objects_in_workspace == 3, 30.0), \
        f"scene state: {scenes.last}"
    assert {o.mesh for o in scenes.last.objects} == {"0.obj", "4.obj"}

    # Camera: frames keep coming with increasing stamps, aligned depth in millimetres, stamps paired.
    # The frame rate is a benchmark (bench/camera.py, docs/benchmarks.md), not a test: wall-clock
    # rates on a shared machine measure its load.
    assert spin_until(node, lambda: len(colors.msgs) >= 2 and depths.msgs and infos.msgs, 30.0), \
        f"{len(colors.msgs)} colour, {len(depths.msgs)} depth, {len(infos.msgs)} info messages"
    start_count = len(colors.msgs)
    assert spin_until(node, lambda: len(colors.msgs) >= start_count + 5, 60.0), \
        f"{len(colors.msgs) - start_count} colour frames in 60 s after the first {start_count}"
    stamps = [(c.header.stamp.sec, c.header.stamp.nanosec) for c in colors.msgs]
    assert all(a < b for a, b in zip(stamps, stamps[1:])), f"colour stamps not increasing: {stamps}"
    color, depth, info = colors.last, depths.last, infos.last
    assert (color.width, color.height, color.encoding) == (640, 480, "rgb8")
    assert depth.encoding == "16UC1" and color.header.frame_id == "camera_color_optical_frame"
    table_mm = np.frombuffer(depth.data, np.uint16).reshape(480, 640)[5, 5]
    assert table_mm == 700
    assert list(info.k)[0] == pytest.approx(618.62) and info.width == 640
    # Colour and depth of one render share a stamp; the two topics need not arrive in step.
    depth_stamps = {(d.header.stamp.sec, d.header.stamp.nanosec) for d in depths.msgs}
    assert any((c.header.stamp.sec, c.header.stamp.nanosec) in depth_stamps for c in colors.msgs[-5:])

    response = call_idempotent(node, reset, ResetScene.Request(num_objects=5, seed=3))
    assert response.success and response.objects_in_workspace == 5, response.message
    bad = call_idempotent(node, reset, ResetScene.Request(test_case="test-10-obj-99.txt"))
    assert not bad.success and "not found" in bad.message and bad.objects_in_workspace == 5, bad.message

    # /clock and stamps are simulated time; joint states carry the UR names at home.
    assert spin_until(node, lambda: clocks.msgs and joints.msgs and fingers.msgs, 30.0), \
        f"{len(clocks.msgs)} clock, {len(joints.msgs)} joint, {len(fingers.msgs)} finger messages"
    assert list(joints.last.name) == JOINTS
    np.testing.assert_allclose(joints.last.position, HOME, atol=1e-3)
    assert list(fingers.last.name) == ["finger_width"]
    assert fingers.last.position[0] == pytest.approx(0.110, abs=1e-3)

    # A trajectory with an unknown joint, one with times going backwards, one past a limit: all
    # rejected, nothing moves.
    for names, times, points in [
        (JOINTS[:5] + ["elbow"], [1.0], [HOME + 0.3]),
        (JOINTS, [1.0, 0.5], [HOME + 0.1, HOME + 0.2]),
        (JOINTS, [1.0], [HOME + np.array([0, 0, 2.0, 0, 0, 0])]),
    ]:
        traj_pub.publish(trajectory(names, times, points))
    clock_after = clocks.last.clock.sec + 1.5
    assert spin_until(node, lambda: clocks.last.clock.sec >= clock_after, 30.0), f"clock at {clocks.last.clock}"
    np.testing.assert_allclose(joints.last.position, HOME, atol=1e-3)

    # A good trajectory (names shuffled) is followed to its end within 0.01 rad.
    target = HOME + np.array([-0.3, 0.2, -0.25, 0.1, 0.2, 0.5])
    order = [2, 0, 1, 5, 4, 3]
    traj_pub.publish(trajectory([JOINTS[i] for i in order], [0.5, 1.0], [(HOME + (target - HOME) / 2)[order], target[order]]))
    assert spin_until(node, lambda: np.abs(np.array(joints.last.position) - target).max() < 0.01, 30.0), \
        joints.last.position

    # Gripper width commands move the fingers; the width comes back on /onrobot/joint_states.
    grip_pub.publish(Float64MultiArray(data=[0.04]))
    assert spin_until(node, lambda: abs(fingers.last.position[0] - 0.04) < 1e-3, 30.0), fingers.last.position
