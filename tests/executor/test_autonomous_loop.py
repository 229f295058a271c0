"""The autonomous loop over the whole sim graph: heightmap -> /vpg/select_action (policy_node) ->
execute -> Transition, for a fixed number of actions, each scored and published."""
import pytest

from conftest import CONFIG, spin_until

pytestmark = [pytest.mark.ros, pytest.mark.slow]

rclpy = pytest.importorskip("rclpy")
from vpg_interfaces.msg import Transition  # noqa: E402


def test_autonomous_loop_publishes_transitions(node_processes, rclpy_node):
    params = ["--ros-args", "--params-file", str(CONFIG / "sim_cell.yaml")]
    for name, extra in (("sim_node", ["-p", "default_num_objects:=4"]), ("heightmap_node", []),
                        ("policy_node", ["-p", "max_heightmap_age_s:=60.0"]),
                        ("executor_node", ["-p", "autonomous:=true", "-p", "max_actions:=2"])):
        node_processes.start(node_processes.executable(name), *params, *extra)
    transitions = []
    rclpy_node.create_subscription(Transition, "/vpg/transitions", transitions.append, 10)
    assert spin_until(rclpy_node, lambda: len(transitions) >= 2, timeout_s=240.0), \
        f"{len(transitions)} transitions; node output: " + "".join(
            p.stdout.read() if p.poll() is not None else "" for p in node_processes.procs)
    for t in transitions:
        assert t.reward in (0.0, 0.5, 1.0)
        assert (t.reward == 1.0) == t.grasp_success
        assert t.heightmap_after_stamp.sec + t.heightmap_after_stamp.nanosec * 1e-9 > \
            t.heightmap_before_stamp.sec + t.heightmap_before_stamp.nanosec * 1e-9
