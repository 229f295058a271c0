"""`vpg launch` starts a graph of real node processes and leaves none behind, however it ends."""
import os
import pathlib
import re
import signal
import subprocess
import sys
import threading
import time

import pytest

from conftest import CONFIG, VENV_BIN, spin_until

pytestmark = pytest.mark.ros

SERVER = pathlib.Path(__file__).with_name("interface_echo_server.py")


def write_graph(folder: pathlib.Path, restart: bool = False) -> pathlib.Path:
    (folder / "graphs").mkdir(parents=True, exist_ok=True)
    (folder / "fastdds_shm.xml").write_text((CONFIG / "fastdds_shm.xml").read_text())
    (folder / "echo.yaml").write_text("/**:\n  ros__parameters:\n    use_sim_time: false\n"
                                      "echo_a:\n  ros__parameters:\n    probe: 1\n")
    nodes = "".join(
        f"  - name: {name}\n    package: vpg_bringup\n    executable: {sys.executable}\n"
        f"    args: [{SERVER}]\n    params: [echo.yaml]\n    restart: {str(restart).lower()}\n    max_restarts: 1\n"
        for name in ("echo_a", "echo_b"))
    path = folder / "graphs" / "echo_pair.yaml"
    path.write_text(f"description: two echo servers\nnodes:\n{nodes}")
    return path


class Launch:
    """A `vpg launch` process whose output is collected on a thread."""

    def __init__(self, graph: pathlib.Path, *extra: str):
        self.proc = subprocess.Popen([str(VENV_BIN / "vpg"), "launch", str(graph), "--grace", "3", *extra],
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                     start_new_session=True)
        self.lines: list[str] = []
        threading.Thread(target=self._collect, daemon=True).start()

    def _collect(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())

    def text(self) -> str:
        return "\n".join(self.lines)

    def node_pids(self) -> dict[str, int]:
        pids = {}
        for line in self.lines:
            match = re.match(r"\[(\w+)\s*\] started \(pid (\d+)\)", line)
            if match:
                pids[match.group(1)] = int(match.group(2))
        return pids

    def wait_for_output(self, pattern: str, timeout_s: float = 30.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if re.search(pattern, self.text()):
                return True
            time.sleep(0.05)
        return False

    def kill(self):
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()


def alive(pid: int) -> bool:
    try:
        state = pathlib.Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


def descendants_of(pids) -> list[int]:
    """Live processes whose process group is one of ``pids`` (each node runs in its own group)."""
    found = []
    for stat in pathlib.Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().split(")")[-1].split()
        except (FileNotFoundError, ProcessLookupError):
            continue
        if int(fields[2]) in pids and fields[0] != "Z":
            found.append(int(stat.parent.name))
    return found


def wait_until(predicate, timeout_s=15.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return predicate()


@pytest.fixture
def graph(tmp_path):
    return write_graph(tmp_path)


def test_sigint_stops_every_node(graph, rclpy_node):
    launch = Launch(graph)
    try:
        assert spin_until(rclpy_node, lambda: {"echo_a", "echo_b"} <= set(rclpy_node.get_node_names()),
                          timeout_s=40.0), launch.text()
        pids = launch.node_pids()
        assert set(pids) == {"echo_a", "echo_b"} and all(alive(p) for p in pids.values())
        os.kill(launch.proc.pid, signal.SIGINT)
        assert launch.proc.wait(timeout=20) == 0, launch.text()
        assert wait_until(lambda: not descendants_of(set(pids.values()))), descendants_of(set(pids.values()))
        assert not any(alive(p) for p in pids.values())
    finally:
        launch.kill()


def test_param_override_beats_the_nodes_own_section(graph, rclpy_node):
    from rcl_interfaces.srv import GetParameters

    from conftest import wait_for_future
    launch = Launch(graph, "--param", "echo_a:probe=41")
    try:
        client = rclpy_node.create_client(GetParameters, "/echo_a/get_parameters")
        assert client.wait_for_service(timeout_sec=40.0), launch.text()
        reply = wait_for_future(rclpy_node, client.call_async(GetParameters.Request(names=["probe"])))
        assert reply.values[0].integer_value == 41
    finally:
        launch.kill()


def test_killed_node_is_reported_by_name_and_stops_graph(graph, rclpy_node):
    launch = Launch(graph)
    try:
        assert launch.wait_for_output(r"echo_b\s*\] interface_echo_server ready"), launch.text()
        pids = launch.node_pids()
        os.kill(pids["echo_b"], signal.SIGKILL)
        assert launch.proc.wait(timeout=20) == 1, launch.text()
        assert wait_until(lambda: re.search(r"node echo_b was killed by SIGKILL", launch.text())), launch.text()
        assert wait_until(lambda: not descendants_of(set(pids.values())))
    finally:
        launch.kill()


def test_restart_policy_restarts_a_dead_node(tmp_path, rclpy_node):
    launch = Launch(write_graph(tmp_path, restart=True))
    try:
        assert launch.wait_for_output(r"echo_a\s*\] interface_echo_server ready"), launch.text()
        first = launch.node_pids()["echo_a"]
        os.kill(first, signal.SIGKILL)
        assert launch.wait_for_output(r"echo_a\s*\] .*restarting \(1/1\)"), launch.text()
        assert wait_until(lambda: launch.node_pids()["echo_a"] != first, 20)
        assert launch.proc.poll() is None, "the graph must keep running after a restart"
        os.kill(launch.proc.pid, signal.SIGTERM)
        assert launch.proc.wait(timeout=20) == 0, launch.text()
    finally:
        launch.kill()


def test_sigkilled_launcher_leaves_no_orphans(graph):
    launch = Launch(graph)
    try:
        assert launch.wait_for_output(r"echo_a\s*\] interface_echo_server ready")
        assert launch.wait_for_output(r"echo_b\s*\] interface_echo_server ready")
        pids = set(launch.node_pids().values())
        os.kill(launch.proc.pid, signal.SIGKILL)
        launch.proc.wait()
        assert wait_until(lambda: not descendants_of(pids), 20), descendants_of(pids)
    finally:
        launch.kill()


def test_bad_graph_is_refused_with_a_reason(tmp_path):
    (tmp_path / "graphs").mkdir()
    bad = tmp_path / "graphs" / "bad.yaml"
    bad.write_text("nodes:\n  - name: x\n    package: p\n    executable: e\n    params: [missing.yaml]\n")
    out = subprocess.run([str(VENV_BIN / "vpg"), "launch", str(bad)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "missing.yaml does not exist" in out.stderr


def test_shipped_graphs_resolve(tmp_path):
    for name in ("sim", "real", "real_standin"):
        out = subprocess.run([str(VENV_BIN / "vpg"), "launch", name, "--dry-run", "--record", "x"],
                             capture_output=True, text=True, timeout=60)
        assert out.returncode == 0, out.stderr
        assert "executor_node:" in out.stdout and "record: true" in out.stdout and "record_name: x" in out.stdout


def test_a_rename_is_aimed_at_the_executables_own_node():
    from vpg_bringup.graph.graph_file import NodeSpec
    from vpg_bringup.graph.launcher import rename_arguments

    # The graph's usual case: the node already has its executable's name, and its helpers keep theirs.
    assert rename_arguments(NodeSpec("sim_node", "vpg_sim_bridge", "sim_node")) == []
    assert rename_arguments(NodeSpec("policy_b", "vpg_policy", "policy_node")) == \
        ["-r", "policy_node:__node:=policy_b"]
    # A script run by an interpreter: only the bare rule can name its node.
    assert rename_arguments(NodeSpec("echo_a", "test", "/usr/bin/python3", args=("echo.py",))) == \
        ["-r", "__node:=echo_a"]
