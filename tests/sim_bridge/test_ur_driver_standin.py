"""sim_node as the UR driver stand-in, on real processes over Fast DDS: latched status topics, the
speed slider scaling trajectory time, pause and play, a stopped program dropping trajectories, and a
protective stop from driving the tool into the table. Times are simulated (/clock, stamps)."""
import numpy as np
import pytest

from conftest import CONFIG, call_idempotent, spin_until, wait_for_future

pytestmark = [pytest.mark.ros, pytest.mark.slow]

rclpy = pytest.importorskip("rclpy")
from builtin_interfaces.msg import Duration  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from vpg_perception import ur_driver_interface as ur  # noqa: E402

JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
HOME = np.array([1.5708, -1.5708, 1.5708, -1.5708, -1.5708, 0.0])
# Pan to 0 puts the tool over the table at (-0.49, -0.11, 0.22); lifting the shoulder by 0.6 rad
# would take it to z = -0.08, through the table top (contact > 150 N after about 1.4 s of 2 s).
OVER_TABLE = HOME + np.array([-1.5708, 0, 0, 0, 0, 0])
INTO_TABLE = OVER_TABLE + np.array([0, 0.6, 0, 0, 0, 0])
STILL_RAD = 2e-3


@pytest.fixture
def sim_node(node_processes, tmp_path):
    log = tmp_path / "sim_node.log"
    with open(log, "w") as out:
        proc = node_processes.start(node_processes.executable("sim_node"), "--ros-args",
                                    "--params-file", CONFIG / "sim_cell.yaml", "-p", "default_num_objects:=0",
                                    "-p", "real_time_factor:=3.0", stdout=out)
    yield proc
    assert proc.poll() is None, f"sim_node died: {log.read_text()[-4000:]}"


class Robot:
    """The test's view of sim_node: the driver's topics, /joint_states, /clock, the dashboard."""

    def __init__(self, node):
        self.node = node
        self.status = {}
        self.scaling = []
        self.joints = None  # (stamp s, positions in JOINTS order)
        self.clock_s = None
        self.history = []
        for topic, msg_type, key in ((ur.PROGRAM_RUNNING_TOPIC, ur.PROGRAM_RUNNING_TYPE, "program_running"),
                                     (ur.ROBOT_MODE_TOPIC, ur.ROBOT_MODE_TYPE, "robot_mode"),
                                     (ur.SAFETY_MODE_TOPIC, ur.SAFETY_MODE_TYPE, "safety_mode")):
            node.create_subscription(msg_type, topic, lambda msg, k=key: self.status.__setitem__(
                k, msg.data if k == "program_running" else msg.mode), ur.LATCHED_STATUS_QOS)
        node.create_subscription(ur.SPEED_SCALING_TYPE, ur.SPEED_SCALING_TOPIC,
                                 lambda msg: self.scaling.append(msg.data), ur.SPEED_SCALING_QOS)
        node.create_subscription(JointState, "/joint_states", self._joint_state, 10)
        node.create_subscription(Clock, "/clock", lambda msg: setattr(
            self, "clock_s", msg.clock.sec + msg.clock.nanosec * 1e-9), 10)
        self.trajectory_pub = node.create_publisher(JointTrajectory, ur.TRAJECTORY_TOPIC, 10)
        self.params = AsyncParameterClient(node, "sim_node")
        self.clients = {}

    def _joint_state(self, msg):
        order = [list(msg.name).index(n) for n in JOINTS]
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        self.joints = (stamp, np.array(msg.position)[order])
        self.history.append(self.joints)

    @property
    def q(self):
        return self.joints[1]

    def wait(self, predicate, what, timeout_s=30.0):
        assert spin_until(self.node, predicate, timeout_s), f"timed out waiting for {what}; status {self.status}"

    def wait_sim(self, seconds):
        start = self.clock_s
        self.wait(lambda: self.clock_s >= start + seconds, f"{seconds} s of simulated time")

    def send(self, target, duration_s):
        msg = JointTrajectory(joint_names=JOINTS)
        msg.points.append(JointTrajectoryPoint(positions=[float(v) for v in target], time_from_start=Duration(
            sec=int(duration_s), nanosec=int(round((duration_s % 1) * 1e9)))))
        self.trajectory_pub.publish(msg)

    def at(self, target, tol=1e-2):
        return self.joints is not None and np.max(np.abs(self.q - target)) < tol

    def dashboard(self, service, resend=True):
        from std_srvs.srv import Trigger
        client = self.clients.get(service) or self.clients.setdefault(service, self.node.create_client(Trigger, service))
        assert client.wait_for_service(timeout_sec=30.0), f"{service} not offered"
        if resend:
            return call_idempotent(self.node, client, Trigger.Request(), timeout_s=60.0, resend_after_s=15.0)
        return wait_for_future(self.node, client.call_async(Trigger.Request()), timeout_s=30.0)

    def set(self, name, value):
        result = wait_for_future(self.node, self.params.set_parameters([Parameter(name, value=value)]))
        return result.results[0]

    def timed_move(self, target, duration_s):
        """Simulated seconds from the first joint state that moved to the first at ``target``."""
        self.history.clear()
        start = self.q.copy()
        self.send(target, duration_s)
        self.wait(lambda: self.at(target, 2e-3), "the arm to reach the target", timeout_s=60.0)
        moved = next(t for t, q in self.history if np.max(np.abs(q - start)) > 1e-3)
        return self.joints[0] - moved


def ready_robot(node):
    robot = Robot(node)
    assert robot.params.wait_for_services(timeout_sec=60.0)
    # Latched: a subscriber that joins late still gets each value once.
    robot.wait(lambda: len(robot.status) == 3 and robot.joints is not None and robot.clock_s is not None,
               "the latched status topics, joint states and /clock", timeout_s=60.0)
    assert robot.status == {"program_running": True, "robot_mode": ur.ROBOT_MODE_RUNNING,
                            "safety_mode": ur.SAFETY_MODE_NORMAL}
    return robot


def test_slider_pause_and_stop(sim_node, rclpy_node):
    robot = ready_robot(rclpy_node)
    robot.wait(lambda: robot.scaling and robot.scaling[-1] == pytest.approx(100.0), "speed scaling 100 %")

    refused = robot.set("speed_slider_percent", 130.0)
    assert not refused.successful and "0 to 100" in refused.reason
    assert robot.set("speed_slider_percent", 30).successful
    robot.wait(lambda: robot.scaling[-1] == pytest.approx(30.0), "speed scaling 30 %")
    slow = robot.timed_move(HOME + np.array([0.3, 0, 0, 0, 0, 0]), 1.0)
    assert 2.8 < slow < 4.0, f"a 1 s trajectory took {slow:.2f} s at 30 % (expected about 3.3 s)"
    assert robot.set("speed_slider_percent", 100.0).successful

    # Pause mid-motion: speed scaling 0, the program still running, the arm still; play resumes.
    robot.send(HOME, 2.0)
    robot.wait(lambda: not robot.at(HOME + np.array([0.3, 0, 0, 0, 0, 0]), 0.03), "the arm to start moving")
    answer = robot.dashboard(ur.DASHBOARD_PAUSE)
    assert answer.success and answer.message == "Pausing program"
    robot.wait(lambda: robot.scaling[-1] == 0.0, "speed scaling 0")
    assert robot.status["program_running"] is True
    robot.wait_sim(0.3)
    paused = robot.q.copy()
    robot.wait_sim(1.0)
    assert np.max(np.abs(robot.q - paused)) < STILL_RAD and not robot.at(HOME)
    assert robot.dashboard(ur.DASHBOARD_PLAY).message == "Starting program"
    robot.wait(lambda: robot.at(HOME, 2e-3), "the paused trajectory to finish after play")

    # Stop: the program is not running, a trajectory is dropped without a word, the arm holds.
    assert robot.dashboard(ur.DASHBOARD_STOP).message == "Stopped"
    robot.wait(lambda: robot.status["program_running"] is False, "program_running false")
    robot.send(HOME + np.array([0.3, 0, 0, 0, 0, 0]), 0.5)
    robot.wait_sim(1.5)
    assert robot.at(HOME, STILL_RAD)
    assert robot.dashboard(ur.DASHBOARD_PLAY).success
    robot.wait(lambda: robot.status["program_running"] is True, "program_running true")
    robot.wait_sim(0.5)
    assert robot.at(HOME, STILL_RAD), "the dropped trajectory must not run after play"


def test_collision_raises_a_protective_stop_that_holds_until_unlock_and_play(sim_node, rclpy_node):
    robot = ready_robot(rclpy_node)
    robot.send(OVER_TABLE, 2.0)
    robot.wait(lambda: robot.at(OVER_TABLE, 2e-3), "the tool over the table", timeout_s=60.0)
    robot.send(INTO_TABLE, 2.0)
    robot.wait(lambda: robot.status["safety_mode"] == ur.SAFETY_MODE_PROTECTIVE_STOP, "a protective stop",
               timeout_s=60.0)
    stop_s = robot.clock_s
    robot.wait(lambda: robot.scaling[-1] == 0.0, "speed scaling 0")
    assert robot.status["program_running"] is True  # paused, not stopped
    robot.wait_sim(0.3)
    held = robot.q.copy()
    assert not robot.at(INTO_TABLE, 0.05)

    early = robot.dashboard(ur.DASHBOARD_UNLOCK_PROTECTIVE_STOP, resend=False)
    if robot.clock_s - stop_s < 4.5:
        assert not early.success and "Cannot unlock protective stop until 5s after occurrence" in early.message
    refused = robot.dashboard(ur.DASHBOARD_PLAY)
    assert not refused.success and "Failed to execute: play" in refused.message
    robot.wait(lambda: robot.clock_s >= stop_s + 5.2, "5 s after the stop")
    assert np.max(np.abs(robot.q - held)) < STILL_RAD
    assert robot.dashboard(ur.DASHBOARD_UNLOCK_PROTECTIVE_STOP).message == "Protective stop releasing"
    robot.wait(lambda: robot.status["safety_mode"] == ur.SAFETY_MODE_NORMAL, "safety mode NORMAL")

    # Unlocked but paused: a new trajectory (back up) is taken, and waits for play.
    robot.send(OVER_TABLE, 2.0)
    robot.wait_sim(1.0)
    assert np.max(np.abs(robot.q - held)) < STILL_RAD and robot.scaling[-1] == 0.0
    assert robot.dashboard(ur.DASHBOARD_PLAY).success
    robot.wait(lambda: robot.at(OVER_TABLE, 2e-3), "the arm back over the table after play", timeout_s=60.0)
    assert robot.status["safety_mode"] == ur.SAFETY_MODE_NORMAL
