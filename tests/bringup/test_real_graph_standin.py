"""`vpg launch real_standin`: the real graph (real.yaml's three nodes on real_cell.yaml, use_sim_time
false) against sim_node standing in for the UR driver, the RG2 driver and realsense2_camera with the
real cell's geometry and wall-clock stamps, cleared by a supervisor of the test's own that calls
/vpg/select_action and /vpg/execute as a user's would (issue 16: "`vpg launch real` against the
stand-ins clears a scene end to end")."""
import os
import threading
import time

import pytest

from conftest import CONFIG, spin_until, wait_executor_ready, wait_for_future

pytestmark = [pytest.mark.ros, pytest.mark.slow]

rclpy = pytest.importorskip("rclpy")
from action_msgs.msg import GoalStatus, GoalStatusArray  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402
from vpg_interfaces.action import ExecutePrimitive  # noqa: E402
from vpg_interfaces.msg import Heightmap, SceneState  # noqa: E402
from vpg_interfaces.srv import SelectAction  # noqa: E402

from vpg_bringup.graph.graph_file import load_graph  # noqa: E402
from vpg_bringup.graph.process import launched_graph  # noqa: E402
from vpg_perception.cell_config import load_cell_config  # noqa: E402

REAL = load_cell_config(CONFIG / "real_cell.yaml")
# Two loose cubes (upstream test-case format, base frame) on the real table, apart so that each is
# one grasp: 0.026 m is the centre height of the 5 cm cube above the table.
CUBE_Z = REAL.table_height + 0.026
CASE = (f"4.obj 0.35 0.63 0.31 0.45 -0.07 {CUBE_Z:.4f} 0 0 0\n"
        f"4.obj 0.90 0.50 0.20 0.62 0.09 {CUBE_Z:.4f} 0 0 0\n")
MAX_ACTIONS = 8
FJT_STATUS = "/scaled_joint_trajectory_controller/follow_joint_trajectory/_action/status"


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def test_standin_graph_runs_the_real_graph_as_written():
    """The stand-in graph is real.yaml plus sim_node: the same nodes with the same parameter files."""
    real, standin = load_graph(CONFIG / "graphs" / "real.yaml"), load_graph(CONFIG / "graphs" / "real_standin.yaml")
    assert [n for n in standin.nodes if n.name != "sim_node"] == list(real.nodes)
    sim = standin.node("sim_node")
    assert sim.params == (CONFIG / "real_cell.yaml", CONFIG / "standin_cell.yaml")


class Watch:
    """What the test hears from the graph, written by the executor thread, read under the lock."""

    def __init__(self, node):
        self.lock = threading.Lock()
        self.objects, self.scene_ns, self.heightmap_ns = None, 0, 0
        self.executor_status: dict[str, str] = {}
        self.camera_input: dict[str, str] = {}
        self.sim_status: dict[str, str] = {}
        self.needed_operator: list[str] = []
        self.clocks = self.topic_trajectories = 0
        self.action_goals: dict[bytes, int] = {}
        node.create_subscription(SceneState, "/sim/scene_state", self.scene, 10)
        node.create_subscription(DiagnosticArray, "/diagnostics", self.diagnostics, 50)
        node.create_subscription(Clock, "/clock", self.clock, 10)
        node.create_subscription(JointTrajectory, "/scaled_joint_trajectory_controller/joint_trajectory",
                                 self.topic_trajectory, 10)
        node.create_subscription(GoalStatusArray, FJT_STATUS, self.goal_status, 10)
        node.create_subscription(Heightmap, "/vpg/heightmap", self.heightmap, 2)

    def heightmap(self, msg):
        with self.lock:
            self.heightmap_ns = _ns(msg.header.stamp)

    def scene(self, msg):
        with self.lock:
            self.objects, self.scene_ns = int(msg.objects_in_workspace), _ns(msg.header.stamp)

    def diagnostics(self, msg):
        with self.lock:
            for status in msg.status:
                values = {kv.key: kv.value for kv in status.values}
                if status.name == "executor_node":
                    self.executor_status = values
                    if values.get("needs_operator") == "True":
                        self.needed_operator.append(status.message)
                elif status.name == "heightmap_node: camera input":
                    self.camera_input = values
                elif status.name == "sim_node":
                    self.sim_status = values

    def clock(self, _msg):
        with self.lock:
            self.clocks += 1

    def topic_trajectory(self, _msg):
        with self.lock:
            self.topic_trajectories += 1

    def goal_status(self, msg):
        with self.lock:
            for status in msg.status_list:
                self.action_goals[bytes(status.goal_info.goal_id.uuid)] = status.status

    def objects_after(self, stamp_ns: int):
        with self.lock:
            return self.objects if self.scene_ns > stamp_ns else None


def test_real_graph_clears_the_standin_cell(tmp_path, rclpy_node):
    node = rclpy_node
    case = tmp_path / "two_cubes.txt"
    case.write_text(CASE)
    watch = Watch(node)
    select = node.create_client(SelectAction, "/vpg/select_action")
    execute = ActionClient(node, ExecutePrimitive, "/vpg/execute")
    started = time.monotonic()
    log_path = tmp_path / "graph.log"
    steps = []
    with open(log_path, "w") as log, \
            launched_graph("real_standin", params=[f"sim_node:test_case={case}"], log_stream=log,
                           # The domain this process's rclpy_node is on: an earlier launched_graph
                           # (the fuzz test's) may have moved the process off conftest's.
                           domain_id=int(os.environ["ROS_DOMAIN_ID"])) as graph:
        wait_executor_ready(node, timeout_s=120.0)
        assert select.wait_for_service(timeout_sec=60.0), "no /vpg/select_action"
        assert execute.wait_for_server(timeout_sec=60.0), "no /vpg/execute"
        # The node clock of this process is the wall clock (use_sim_time false), as the graph's.
        # The first scene states may come before the test case is placed: wait for its 2 cubes.
        assert spin_until(node, lambda: watch.objects_after(0) == 2, 60.0), \
            f"the test case puts 2 cubes in the workspace, scene says {watch.objects}"
        since_ns = node.get_clock().now().nanoseconds
        for _ in range(MAX_ACTIONS):
            # The supervisor's loop: the scene after the last action, then the policy on a heightmap
            # taken after it, then the executor.
            assert spin_until(node, lambda: watch.objects_after(since_ns) is not None, 30.0), "no fresh scene state"
            if watch.objects_after(since_ns) == 0:
                break
            fresh_ns = since_ns
            # As a supervisor does (GraphClient.select): ask again until an answer on a fresh heightmap,
            # for a minute. The policy's first heightmap may come after its service is discovered (a
            # fresh-clone run got "no heightmap received yet" on all of 5 quick attempts).
            asking_until = time.monotonic() + 60.0
            while True:
                # The policy answers on the latest heightmap it has: ask once one newer than the action is out.
                assert spin_until(node, lambda: watch.heightmap_ns > fresh_ns, 30.0), "no fresh heightmap"
                fresh_ns = watch.heightmap_ns
                response = wait_for_future(node, select.call_async(SelectAction.Request(explore=False)), 90.0)
                if response.success and _ns(response.action.heightmap_stamp) > since_ns:
                    break
                if time.monotonic() > asking_until:
                    pytest.fail(f"no action on a heightmap newer than the last action: {response.message}")
            handle = wait_for_future(node, execute.send_goal_async(ExecutePrimitive.Goal(action=response.action)), 30.0)
            assert handle.accepted, "the executor refused the goal"
            result = wait_for_future(node, handle.get_result_async(), 120.0).result
            steps.append((response.action.primitive, result.success, result.grasp_success, result.message))
            assert result.success, f"step {len(steps)} failed: {result.message}; steps {steps}"
            since_ns = node.get_clock().now().nanoseconds
        cleared = watch.objects_after(since_ns)
        assert graph.poll() is None, f"the graph stopped (exit {graph.returncode}); see {log_path}"
        spin_until(node, lambda: watch.executor_status.get("steps") == str(len(steps)), 5.0)
        with watch.lock:
            executor_status, camera_input = dict(watch.executor_status), dict(watch.camera_input)
            sim_factor = watch.sim_status.get("real_time_factor")
            needed, clocks, topic_trajectories = list(watch.needed_operator), watch.clocks, watch.topic_trajectories
            goals = dict(watch.action_goals)
        publishes_clock = node.count_publishers("/clock")
    wall_s = time.monotonic() - started

    assert cleared == 0, f"{cleared} objects left after {len(steps)} actions: {steps}"
    assert not needed, f"the executor needed an operator: {needed}"
    assert executor_status.get("needs_operator") == "False" and executor_status.get("failures") == "0", executor_status
    # The real executor's gate saw the stand-in's robot as ready, at the stand-in's full slider.
    assert executor_status.get("program_running") == "True" and executor_status.get("robot_mode") == "7" \
        and executor_status.get("safety_mode") == "1", executor_status
    # trajectory_interface auto found the stand-in's FollowJointTrajectory and used it alone.
    assert goals and all(s == GoalStatus.STATUS_SUCCEEDED for s in goals.values()), goals
    assert topic_trajectories == 0
    # Nothing in the real graph runs on sim time: no /clock, and no camera frame refused for its frame
    # or stamps (colour and depth paired by wall-clock stamps). A colour frame before the first
    # camera_info (no_camera_info) is start-up order, as with realsense2_camera, and is not counted.
    assert clocks == 0 and publishes_clock == 0
    for kind in ("wrong_frame", "pair_failed", "bad_camera_info", "unreadable", "size_mismatch", "internal"):
        assert camera_input.get(f"rejected_as_{kind}") == "0", camera_input
    assert camera_input.get("incompatible_qos") == "0", camera_input
    assert int(camera_input["heightmaps"]) > len(steps)
    print(f"cleared in {len(steps)} actions, {wall_s:.0f} s (sim real-time factor {sim_factor}): {steps}")


def test_wall_stamps_refuse_sim_time(node_processes):
    """standin_cell.yaml belongs on real_cell.yaml: on the sim cell (use_sim_time true) nobody would
    publish /clock, and sim_node says so instead of starting."""
    proc = node_processes.start(node_processes.executable("sim_node"), "--ros-args", "--params-file",
                                CONFIG / "sim_cell.yaml", "--params-file", CONFIG / "standin_cell.yaml")
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 1, out
    assert "stamp_clock" in out and "use_sim_time: false" in out, out
