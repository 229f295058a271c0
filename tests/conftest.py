"""Shared test fixtures: an isolated ROS domain per test session, node processes that are always
reaped, and an in-process rclpy context. Graph tests wait on discovery, never on fixed sleeps."""
import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
CONFIG = REPO / "config"
SHARED = REPO.parent / "shared"
VPG_OBJECTS = SHARED / "vpg_objects"
VENV_BIN = pathlib.Path(sys.executable).parent

# One domain per pytest process, so parallel runs on one machine never hear each other.
ROS_DOMAIN_ID = str(100 + os.getpid() % 100)
os.environ["ROS_DOMAIN_ID"] = ROS_DOMAIN_ID
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(CONFIG / "fastdds_shm.xml")
os.environ.setdefault("VPG_CONFIG_DIR", str(CONFIG))


def node_env(**extra):
    """Environment for a child process on this session's ROS domain."""
    env = dict(os.environ)
    env.update({k: str(v) for k, v in extra.items()})
    return env


class NodeProcesses:
    """Starts node processes in their own process groups and kills every one at teardown."""

    def __init__(self):
        self.procs = []

    def start(self, *argv, env=None, **popen):
        proc = subprocess.Popen(
            [str(a) for a in argv], env=env or node_env(), start_new_session=True,
            stdout=popen.pop("stdout", subprocess.PIPE), stderr=popen.pop("stderr", subprocess.STDOUT),
            text=True, **popen)
        self.procs.append(proc)
        return proc

    def executable(self, name):
        path = VENV_BIN / name
        if not path.exists():
            raise FileNotFoundError(f"{path} missing: run `make setup`")
        return path

    def stop_all(self, grace_s=5.0):
        for proc in self.procs:
            if proc.poll() is None:
                try:
                    os.killpg(proc.pid, signal.SIGINT)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + grace_s
        for proc in self.procs:
            try:
                proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                proc.wait()


@pytest.fixture
def node_processes():
    procs = NodeProcesses()
    yield procs
    procs.stop_all()


@pytest.fixture
def rclpy_node(request):
    """An rclpy node in the test process (own context), spun by the test with spin_until."""
    rclpy = pytest.importorskip("rclpy")
    context = rclpy.context.Context()
    rclpy.init(context=context)
    node = rclpy.create_node(f"test_{request.node.name[:40].replace('[', '_').replace(']', '_').replace('-', '_')}",
                             context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    node.test_executor = executor
    yield node
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def spin_until(node, predicate, timeout_s=20.0, step_s=0.05):
    """Spin ``node``'s executor until ``predicate()`` is true; False on time-out."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        node.test_executor.spin_once(timeout_sec=step_s)
    return predicate()


def wait_until(predicate, timeout_s: float, what: str, log: pathlib.Path | None = None):
    """``predicate()``'s first true value, polled without ROS; AssertionError naming ``what`` (and
    the tail of ``log``, the processes' output) when none comes within ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.2)
    tail = log.read_text()[-4000:] if log is not None and log.exists() else ""
    raise AssertionError(f"not within {timeout_s:.0f} s: {what}" + (f"\n--- output tail:\n{tail}" if tail else ""))


def wait_for_future(node, future, timeout_s=20.0):
    if not spin_until(node, future.done, timeout_s):
        raise TimeoutError(f"no answer within {timeout_s} s")
    return future.result()


def wait_executor_ready(node, timeout_s=60.0):
    """Until executor_node's /diagnostics says joint states and a wrench have reached it: its
    action server can be found before its first /joint_states arrives on a loaded machine, and a
    goal then fails with "no /joint_states received yet"."""
    from diagnostic_msgs.msg import DiagnosticArray
    ready = []

    def diagnostics(msg):
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if status.name == "executor_node" and values.get("joint_states") == "True" \
                    and values.get("wrench") == "True":
                ready.append(True)
    subscription = node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics, 10)
    try:
        if not spin_until(node, lambda: bool(ready), timeout_s):
            raise TimeoutError(f"executor_node not ready (joint states and wrench) within {timeout_s} s")
    finally:
        node.destroy_subscription(subscription)


def call_idempotent(node, client, request, timeout_s=60.0, resend_after_s=20.0):
    """Call a service whose request may safely run twice (a reset to the same scene), sending it
    again when no answer came within ``resend_after_s``: on a loaded machine a server can answer
    before it has matched the client's response reader, and Fast DDS then drops the answer
    (ros2/rmw_fastrtps#390 bounds that wait, it does not remove it)."""
    deadline = time.monotonic() + timeout_s
    futures = []
    while True:
        futures.append(client.call_async(request))
        # The first answer wins: a slow answer to an earlier send counts as much as a later one.
        if spin_until(node, lambda: any(f.done() for f in futures),
                      min(resend_after_s, max(deadline - time.monotonic(), 0.1))):
            return next(f for f in futures if f.done()).result()
        if time.monotonic() >= deadline:
            raise TimeoutError(f"no answer within {timeout_s} s")


def send_goal_idempotent(node, client, goal, feedback_callback=None, timeout_s=60.0, resend_after_s=15.0):
    """``call_idempotent`` for an action whose goal may safely run twice (an echo server's): the
    goal request is a service call, and its answer can be dropped the same way."""
    deadline = time.monotonic() + timeout_s
    futures = []
    while True:
        futures.append(client.send_goal_async(goal, feedback_callback=feedback_callback))
        if spin_until(node, lambda: any(f.done() for f in futures),
                      min(resend_after_s, max(deadline - time.monotonic(), 0.1))):
            return next(f for f in futures if f.done()).result()
        if time.monotonic() >= deadline:
            raise TimeoutError(f"no goal answer within {timeout_s} s")


def node_parameters(rclpy_node, node_name, names):
    """The values of ``names`` as ``node_name`` holds them (its parameter services, over DDS)."""
    from rclpy.parameter import parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(rclpy_node, node_name)
    assert client.wait_for_services(timeout_sec=60.0), f"{node_name} offers no parameter services"
    answer = wait_for_future(rclpy_node, client.get_parameters(list(names)), timeout_s=20.0)
    return {name: parameter_value_to_python(value) for name, value in zip(names, answer.values)}
