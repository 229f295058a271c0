"""executor_node process behaviour without the rest of the graph: the autonomous loop waits for a
missing policy without crashing, and SIGTERM / Ctrl-C close the bag cleanly."""
import signal
import time

import pytest

from conftest import CONFIG

pytestmark = [pytest.mark.ros]
pytest.importorskip("rclpy")

from vpg_executor.bag_cli import bag_info  # noqa: E402
from vpg_executor.recorder import is_complete  # noqa: E402


def wait_for_line(proc, text, timeout_s=60.0):
    """Read the process output until a line containing ``text`` (the output is the only signal)."""
    deadline = time.monotonic() + timeout_s
    seen = []
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        seen.append(line)
        if text in line:
            return seen
    raise AssertionError(f"{text!r} not printed within {timeout_s} s; output:\n{''.join(seen)}")


@pytest.mark.parametrize("stop_signal", [signal.SIGTERM, signal.SIGINT])
def test_autonomous_loop_survives_a_missing_policy_and_the_bag_closes_cleanly(node_processes, tmp_path, stop_signal):
    proc = node_processes.start(
        node_processes.executable("executor_node"), "--ros-args", "--params-file", str(CONFIG / "sim_cell.yaml"),
        "-p", "autonomous:=true", "-p", "record:=true", "-p", "record_name:=lonely", "-p", f"record_dir:={tmp_path}")
    wait_for_line(proc, "executor ready")
    wait_for_line(proc, "waiting for /vpg/select_action")
    assert proc.poll() is None
    proc.send_signal(stop_signal)
    assert proc.wait(timeout=20.0) == 0
    path = tmp_path / "lonely.mcap"
    assert is_complete(path)
    info = bag_info(path)
    assert info["complete"] and "/vpg/executed_action" in {t["topic"] for t in info["topics"]}
