"""The executor's safety gate against sim_node's UR driver stand-in (issue 16), on real processes:
a slow slider, a pause and resume, the program stopped mid-motion, a protective stop from a
collision and a safety mode that is not NORMAL at start. After every stop nothing is sent to the
arm until an operator calls /vpg/rearm. Every wait is on messages, never on a fixed sleep."""

import numpy as np
import pytest

from conftest import CONFIG, spin_until, wait_executor_ready, wait_for_future

rclpy = pytest.importorskip("rclpy")
from action_msgs.msg import GoalStatus  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402
from vpg_interfaces.action import ExecutePrimitive  # noqa: E402
from vpg_interfaces.msg import Action  # noqa: E402

from vpg_executor.config import ExecutorConfig  # noqa: E402
from vpg_executor.ros_motion import SENT_TRAJECTORY_TOPIC  # noqa: E402
from vpg_perception import ur_driver_interface as ur  # noqa: E402
from vpg_perception.cell_config import load_cell_config, read_node_parameters  # noqa: E402

CELL = load_cell_config(CONFIG / "sim_cell.yaml")
EXECUTOR = ExecutorConfig.from_parameters(read_node_parameters(CONFIG / "sim_cell.yaml", "executor_node"))
# A grasp on the empty table, well inside the workspace: approach, guarded descent, close on
# nothing, lift, home. Every phase is a motion the gate watches.
EMPTY_XY = (-0.55, -0.05)
# A lone cube (5 cm) 15 cm from there; a grasp at rotation 0 centred 4 cm short of it in x (the
# closing direction) lands one open finger on its top: a collision.
CUBE_XY = (-0.55, 0.10)
CUBE_CASE = f"4.obj 0.35 0.63 0.31 {CUBE_XY[0]} {CUBE_XY[1]} 0.026 0 0 0\n"
ON_CUBE_XY = (CUBE_XY[0] - 0.04, CUBE_XY[1])


def grasp_at(xy=EMPTY_XY) -> Action:
    x, y = xy
    row, col = CELL.workspace.xy_to_pixel(x, y, CELL.heightmap_resolution)
    action = Action(primitive=Action.GRASP, pixel_row=row, pixel_col=col, rotation_index=0, angle=0.0)
    action.pose.header.frame_id = "base"
    action.pose.pose.position.x, action.pose.pose.position.y = float(x), float(y)
    return action


class Cell:
    """The test's view of the graph: goals, the sim's stand-in hooks, the dashboard, the re-arm
    service, the clock, and every trajectory the executor sends."""

    def __init__(self, node):
        self.node = node
        self.client = ActionClient(node, ExecutePrimitive, "/vpg/execute")
        self.sim_parameters = AsyncParameterClient(node, "sim_node")
        self.services = {name: node.create_client(Trigger, name) for name in
                         (ur.DASHBOARD_PLAY, ur.DASHBOARD_PAUSE, ur.DASHBOARD_STOP, ur.DASHBOARD_UNLOCK_PROTECTIVE_STOP,
                          "/vpg/rearm")}
        self.clock_s = [0.0]
        self.joints: list[JointState] = []
        self.sent: list[JointTrajectory] = []
        self.diagnostics: list[dict] = []
        node.create_subscription(Clock, "/clock", lambda m: self.clock_s.append(m.clock.sec + m.clock.nanosec * 1e-9), 10)
        node.create_subscription(JointState, "/joint_states", self.joints.append, 50)
        # What the executor sent, over the topic or as an action goal.
        node.create_subscription(JointTrajectory, SENT_TRAJECTORY_TOPIC, self.sent.append, 50)
        node.create_subscription(DiagnosticArray, "/diagnostics", self._diagnostics, 10)
        assert self.client.wait_for_server(timeout_sec=60.0), "executor_node's /vpg/execute not found"
        assert self.sim_parameters.wait_for_services(timeout_sec=60.0)
        for name, service in self.services.items():
            assert service.wait_for_service(timeout_sec=60.0), f"{name} not offered"
        wait_executor_ready(node)
        # The arm's position is read before the first goal: wait for the first joint state.
        assert spin_until(node, lambda: bool(self.joints), 60.0), "no /joint_states from sim_node"

    def _diagnostics(self, msg) -> None:
        for status in msg.status:
            if status.name == "executor_node":
                self.diagnostics.append({kv.key: kv.value for kv in status.values})

    def now_s(self) -> float:
        return self.clock_s[-1]

    def set_sim(self, **values) -> None:
        answer = wait_for_future(self.node, self.sim_parameters.set_parameters(
            [Parameter(name, value=value) for name, value in values.items()]))
        assert all(r.successful for r in answer.results), [r.reason for r in answer.results]

    def call(self, name: str) -> Trigger.Response:
        return wait_for_future(self.node, self.services[name].call_async(Trigger.Request()), 30.0)

    def send(self, phases: list, xy=EMPTY_XY, phase_times: dict | None = None):
        goal = ExecutePrimitive.Goal(action=grasp_at(xy))

        def feedback(message):
            phases.append(message.feedback.phase)
            if phase_times is not None:
                phase_times.setdefault(message.feedback.phase, self.now_s())
        handle = wait_for_future(self.node, self.client.send_goal_async(goal, feedback_callback=feedback), 30.0)
        assert handle.accepted
        return handle.get_result_async()

    def run(self, xy=EMPTY_XY, timeout_s: float = 120.0):
        """One grasp (on the empty table by default) to its end: (status, result, sim seconds its
        motions took, from the first phase to the heightmap wait after them; None if it got none)."""
        times = {}
        future = self.send([], xy, times)
        answer = wait_for_future(self.node, future, timeout_s)
        moving_s = times["observe"] - times["approach"] if {"approach", "observe"} <= times.keys() else None
        return answer.status, answer.result, moving_s

    def position(self) -> np.ndarray:
        return np.array(self.joints[-1].position)

    def still_for(self, sim_s: float) -> bool:
        """The arm has not moved for ``sim_s`` of simulated time (joint states' own stamps)."""
        latest = self.joints[-1]
        t_end = latest.header.stamp.sec + latest.header.stamp.nanosec * 1e-9
        recent = [m for m in self.joints if t_end - (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9) <= sim_s]
        span = t_end - (recent[0].header.stamp.sec + recent[0].header.stamp.nanosec * 1e-9)
        moved = np.ptp(np.array([m.position for m in recent]), axis=0).max()
        return span >= sim_s * 0.95 and moved < 1e-4

    def needs_operator(self) -> bool:
        return bool(self.diagnostics) and self.diagnostics[-1].get("needs_operator") == "True"


@pytest.fixture
def cell(node_processes, rclpy_node, tmp_path):
    case = tmp_path / "lone_cube.txt"
    case.write_text(CUBE_CASE)

    def start(**sim):
        params = ["--ros-args", "--params-file", str(CONFIG / "sim_cell.yaml")]
        extra = [arg for name, value in sim.items() for arg in ("-p", f"{name}:={value}")]
        node_processes.start(node_processes.executable("sim_node"), *params, "-p", f"test_case:={case}", *extra)
        node_processes.start(node_processes.executable("heightmap_node"), *params)
        node_processes.start(node_processes.executable("executor_node"), *params)
        return Cell(rclpy_node)
    return start


def assert_nothing_sent_until_rearm(cell: Cell, reason: str, then_succeeds: bool = True) -> None:
    """A goal now is refused without a trajectory going out; /vpg/rearm then clears the latch and
    motion goes out again (and the next goal succeeds, unless ``then_succeeds`` is False)."""
    sent, before = len(cell.sent), cell.position()
    status, result, _ = cell.run()
    assert status == GoalStatus.STATUS_ABORTED and "needs an operator" in result.message, result.message
    assert reason in result.message, result.message
    # Nothing sent; the arm may still settle by a few mrad after a stop is released.
    assert len(cell.sent) == sent and np.abs(cell.position() - before).max() < 5e-3
    assert spin_until(cell.node, cell.needs_operator, 10.0)
    rearmed = cell.call("/vpg/rearm")
    assert rearmed.success, rearmed.message
    status, result, _ = cell.run()
    assert len(cell.sent) > sent and "needs an operator" not in result.message, result.message
    if then_succeeds:
        assert status == GoalStatus.STATUS_SUCCEEDED, result.message
    assert spin_until(cell.node, lambda: not cell.needs_operator(), 10.0)


@pytest.mark.ros
@pytest.mark.slow
def test_at_a_30_percent_slider_every_move_completes_about_three_times_slower(cell):
    cell = cell()
    status, result, full_s = cell.run()
    assert status == GoalStatus.STATUS_SUCCEEDED, result.message
    cell.set_sim(speed_slider_percent=30.0)
    status, result, slow_s = cell.run()
    assert status == GoalStatus.STATUS_SUCCEEDED, result.message
    # Every arm motion takes 1 / 0.3 as long; the gripper's close and open are not scaled, and the
    # heightmap waits before and after the motions are left out.
    assert slow_s > 2.0 * full_s, (full_s, slow_s)
    assert not cell.needs_operator()


@pytest.mark.ros
@pytest.mark.slow
def test_a_pause_mid_motion_holds_the_arm_and_play_resumes_it_to_the_end(cell):
    cell = cell()
    phases = []
    future = cell.send(phases)
    assert spin_until(cell.node, lambda: "approach" in phases, 60.0), phases
    assert cell.call(ur.DASHBOARD_PAUSE).success
    # Held far longer than the goal time tolerance, and the goal still runs.
    assert spin_until(cell.node, lambda: cell.still_for(3.0 * EXECUTOR.goal_time_tolerance_s), 120.0)
    assert not future.done()
    assert cell.call(ur.DASHBOARD_PLAY).success
    answer = wait_for_future(cell.node, future, 120.0)
    assert answer.status == GoalStatus.STATUS_SUCCEEDED, answer.result.message
    assert not cell.needs_operator()


@pytest.mark.ros
@pytest.mark.slow
def test_the_program_stopped_mid_motion_ends_the_goal_and_nothing_moves_until_a_rearm(cell):
    cell = cell()
    phases = []
    future = cell.send(phases)
    assert spin_until(cell.node, lambda: "approach" in phases, 60.0), phases
    assert cell.call(ur.DASHBOARD_STOP).success
    answer = wait_for_future(cell.node, future, 60.0)
    assert answer.status == GoalStatus.STATUS_ABORTED and "program is not running" in answer.result.message, \
        answer.result.message
    sent_at_stop = len(cell.sent)
    # The operator presses Play: the robot could move again, the executor still does not.
    assert cell.call(ur.DASHBOARD_PLAY).success
    assert len(cell.sent) == sent_at_stop
    assert_nothing_sent_until_rearm(cell, "program is not running")


@pytest.mark.ros
@pytest.mark.slow
def test_a_protective_stop_from_a_collision_latches_until_unlock_play_and_rearm(cell):
    # Below the executor's own contact limit (5 N), so the controller stops first, as when a real
    # arm hits something faster than a guard can react.
    cell = cell()
    cell.set_sim(protective_stop_force_n=2.0)
    status, result, _ = cell.run(ON_CUBE_XY)
    assert status == GoalStatus.STATUS_ABORTED and "PROTECTIVE_STOP" in result.message, result.message
    refused = cell.call("/vpg/rearm")
    assert not refused.success and "PROTECTIVE_STOP" in refused.message
    # The controller refuses an unlock within 5 s of the stop (sim time here).
    stopped_at = cell.now_s()
    assert spin_until(cell.node, lambda: cell.now_s() > stopped_at + ur.PROTECTIVE_STOP_UNLOCK_DELAY_S, 120.0)
    # The test's /clock may lag the sim's under load, so "5 s" by it can still be early for the
    # driver: an early answer may only be the too-early refusal, and a later call succeeds.
    unlocked = cell.call(ur.DASHBOARD_UNLOCK_PROTECTIVE_STOP)
    for _ in range(20):
        if unlocked.success:
            break
        assert "until 5s after occurrence" in unlocked.message, unlocked.message
        spin_until(cell.node, lambda: False, 0.5)
        unlocked = cell.call(ur.DASHBOARD_UNLOCK_PROTECTIVE_STOP)
    assert unlocked.success, unlocked.message
    cell.set_sim(protective_stop_force_n=150.0)
    assert cell.call(ur.DASHBOARD_PLAY).success
    # The arm is still where the stop left it, a finger on the cube: what the next grasp meets from
    # there is not the gate's business (on the action path its descent was once aborted for path
    # tolerance), only that motion goes out again.
    assert_nothing_sent_until_rearm(cell, "PROTECTIVE_STOP", then_succeeds=False)


@pytest.mark.ros
@pytest.mark.slow
def test_a_safety_mode_not_normal_at_start_refuses_every_motion(cell):
    cell = cell(safety_mode=ur.SAFETY_MODE_SAFEGUARD_STOP)
    sent, before = len(cell.sent), cell.position()
    status, result, _ = cell.run()
    assert status == GoalStatus.STATUS_ABORTED and "SAFEGUARD_STOP" in result.message, result.message
    assert len(cell.sent) == sent and np.abs(cell.position() - before).max() < 1e-3
    refused = cell.call("/vpg/rearm")
    assert not refused.success and "SAFEGUARD_STOP" in refused.message
    cell.set_sim(safety_mode=ur.SAFETY_MODE_NORMAL)
    assert cell.call(ur.DASHBOARD_PLAY).success
    assert_nothing_sent_until_rearm(cell, "SAFEGUARD_STOP")


@pytest.mark.ros
@pytest.mark.slow
def test_a_training_supervisor_re_arms_a_stopped_simulated_cell_and_gives_up_on_one_that_cannot_act(cell):
    """``vpg train``'s side of a stop (graph.backend.GraphCell): after a protective stop it does what
    an operator does at a simulated cell (unlock, play, /vpg/rearm) and the next action runs; a cell
    whose actions keep being refused ends the run with CellFault instead of filling it with refusals."""
    from vpg_bringup.graph.backend import CellFault, GraphCell, GraphDecision
    from vpg_bringup.graph.client import GraphClient
    cell = cell()
    client = GraphClient("test_training_supervisor")
    try:
        assert client.execute_client.wait_for_server(timeout_sec=60.0)  # no policy_node in this graph
        supervised = GraphCell(client, rearm_simulated=True, max_failed_in_a_row=3)
        cell.set_sim(protective_stop_force_n=2.0)
        stopped = supervised.step(GraphDecision.of(grasp_at(ON_CUBE_XY)))
        assert not stopped.ok and "PROTECTIVE_STOP" in stopped.message, stopped.message
        assert supervised.rearms == 1 and supervised.failed_in_a_row == 1
        assert spin_until(cell.node, lambda: not cell.needs_operator(), 30.0)
        cell.set_sim(protective_stop_force_n=150.0)
        done = supervised.step(GraphDecision.of(grasp_at()))
        assert done.ok, done.message
        assert supervised.failed_in_a_row == 0

        # A stop that no re-arm may clear (a real cell, or one the supervisor must not touch).
        hands_off = GraphCell(client, rearm_simulated=False, max_failed_in_a_row=2)
        cell.set_sim(safety_mode=ur.SAFETY_MODE_SAFEGUARD_STOP)
        refused = hands_off.step(GraphDecision.of(grasp_at()))
        assert not refused.ok and "SAFEGUARD_STOP" in refused.message, refused.message
        with pytest.raises(CellFault, match="2 actions in a row did not run"):
            hands_off.step(GraphDecision.of(grasp_at()))
        assert hands_off.rearms == 0
    finally:
        client.close()
