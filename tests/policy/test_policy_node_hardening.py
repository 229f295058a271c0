"""policy_node and `vpg evaluate` as real processes, against load and bad weights (issue 15):
100 concurrent /vpg/select_action calls each get an answer (an action, or success=false "busy");
a weights path that does not exist, wherever it is given, or a poisoned or truncated file stops
the node (or the command) with one line that says what is wrong, never a traceback or torch's
advice to load the file unsafely; and no code from a poisoned file runs.

Imports only what the old code had too, so these run against it with PYTHONPATH at an old copy."""
import os
import subprocess

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
import torch  # noqa: E402
from builtin_interfaces.msg import Time  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402
from std_msgs.msg import Header  # noqa: E402
from vpg_interfaces.msg import Heightmap  # noqa: E402
from vpg_interfaces.srv import SelectAction  # noqa: E402

from conftest import CONFIG, REPO, VENV_BIN, node_env, spin_until, wait_for_future  # noqa: E402
from vpg_perception.cell_config import load_cell_config  # noqa: E402
from vpg_perception.ros_conversions import heightmap_to_msg  # noqa: E402
from vpg_policy.synthetic import block_scene  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]
CELL = load_cell_config()
CONCURRENT = 100


def heightmap_msg(stamp_s):
    color, height, _ = block_scene(np.random.default_rng(stamp_s))
    header = Header(frame_id="base_link", stamp=Time(sec=stamp_s, nanosec=0))
    return heightmap_to_msg(color, height, CELL.heightmap_resolution, CELL.workspace, header)


def test_every_one_of_100_concurrent_select_calls_is_answered(node_processes, rclpy_node):
    proc = node_processes.start(node_processes.executable("policy_node"), "--ros-args",
                                "-p", "max_heightmap_age_s:=0.0", "-p", "publish_q_maps:=false")
    # Deep reply queues on this side, so that every answer the node sends is kept here.
    clients = [rclpy_node.create_client(SelectAction, "/vpg/select_action", qos_profile=QoSProfile(depth=CONCURRENT))
               for _ in range(4)]
    publisher = rclpy_node.create_publisher(Heightmap, "/vpg/heightmap", 10)
    assert all(c.wait_for_service(timeout_sec=60.0) for c in clients), "policy_node never offered select_action"
    assert spin_until(rclpy_node, lambda: publisher.get_subscription_count() > 0)

    def answered():
        publisher.publish(heightmap_msg(3))
        return wait_for_future(rclpy_node, clients[0].call_async(SelectAction.Request()), timeout_s=30.0).success

    assert spin_until(rclpy_node, answered, timeout_s=30.0), "no action on a published heightmap"
    # A decision takes a while (a forward pass of both networks): the calls arrive while one runs.
    futures = [clients[k % len(clients)].call_async(SelectAction.Request(explore=bool(k % 2)))
               for k in range(CONCURRENT)]
    spin_until(rclpy_node, lambda: all(f.done() for f in futures), timeout_s=60.0)
    missing = sum(not f.done() for f in futures)
    assert missing == 0, f"{missing} of {CONCURRENT} concurrent select_action calls got no answer in 60 s"
    answers = [f.result() for f in futures]
    unclear = [a.message for a in answers if not a.success and not a.message.startswith("busy: ")]
    assert not unclear, f"refusals that are not 'busy': {unclear[:3]}"
    assert any(a.success for a in answers), "every concurrent call was refused"
    assert all(0 <= a.action.pixel_row < 224 and 0 <= a.action.pixel_col < 224 for a in answers if a.success)
    # Still serving, one call at a time as before.
    assert wait_for_future(rclpy_node, clients[1].call_async(SelectAction.Request()), timeout_s=30.0).success
    assert proc.poll() is None


def bad_weights_files(folder):
    marker = folder / "code-ran"

    class Exploit:
        def __reduce__(self):
            return os.system, (f"touch {marker}",)

    poisoned = folder / "poisoned.pt"
    torch.save({"format": "vpg_policy.checkpoint/1", "model": Exploit()}, poisoned)
    data = (REPO / "weights" / "vpg_default.pt").read_bytes()
    truncated = folder / "truncated.pt"
    truncated.write_bytes(data[: len(data) // 2])
    return marker, poisoned, truncated


def test_bad_weights_stop_the_node_with_one_line(node_processes, tmp_path):
    marker, poisoned, truncated = bad_weights_files(tmp_path)
    missing = tmp_path / "nonexistent.pt"
    section = tmp_path / "policy_node.weights.yaml"
    section.write_text(f"policy_node:\n  ros__parameters:\n    weights: {missing}\n")
    graph_files = ["--params-file", CONFIG / "sim_cell.yaml", "--params-file", CONFIG / "policy.yaml"]
    cases = {
        # As `vpg launch` passes the files: their policy_node section outranks a plain -p value,
        # and the node used to serve the shipped default instead.
        "-p under the graph's parameter files": ([*graph_files, "-p", f"weights:={missing}"],
                                                 f"{missing} does not exist"),
        "-p of existing weights under the files": ([*graph_files, "-p", "weights:=weights/reactive.pt"],
                                                   "was overridden by 'weights/vpg_default.pt'"),
        "-p alone": (["-p", f"weights:={missing}"], f"{missing} does not exist"),
        "a parameter file's node section": ([*graph_files, "--params-file", section], f"{missing} does not exist"),
        "a poisoned file": (["-p", f"weights:={poisoned}"], "is not a safe checkpoint"),
        "a truncated file": (["-p", f"weights:={truncated}"], "is not a safe checkpoint"),
    }
    procs = {name: node_processes.start(node_processes.executable("policy_node"), "--ros-args", *argv,
                                        cwd=tmp_path)
             for name, (argv, _) in cases.items()}   # all at once: each spends its seconds importing torch
    failures = []
    for name, proc in procs.items():
        try:
            out, _ = proc.communicate(timeout=90.0)
        except subprocess.TimeoutExpired:
            failures.append(f"{name}: still running after 90 s (serving other weights?)")
            continue
        expected = cases[name][1]
        lines = [line for line in out.splitlines() if expected in line]
        if proc.returncode == 0 or not lines:
            failures.append(f"{name}: exit {proc.returncode}, no line with {expected!r}: {out[-600:]}")
        elif "Traceback" in out or "weights_only" in out:
            failures.append(f"{name}: a traceback or torch's unsafe-loading advice: {out[-600:]}")
        elif "parameter weights: " not in lines[0]:
            failures.append(f"{name}: the line does not say which parameter or file: {lines[0]}")
    assert not failures, "\n".join(failures)
    assert not marker.exists(), "the poisoned file's code ran"


def test_vpg_evaluate_refuses_bad_weights_in_one_line(tmp_path):
    marker, poisoned, truncated = bad_weights_files(tmp_path)
    cases = {"poisoned": (poisoned, "is not a safe checkpoint"), "truncated": (truncated, "is not a safe checkpoint"),
             "missing": (tmp_path / "nonexistent.pt", "does not exist")}
    procs = {name: subprocess.Popen([str(VENV_BIN / "vpg"), "evaluate", "--weights", str(path), "--random", "3",
                                     "--runs", "1", "--out", str(tmp_path / name)], cwd=REPO, env=node_env(),
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for name, (path, _) in cases.items()}
    for name, proc in procs.items():
        try:
            _, err = proc.communicate(timeout=90.0)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        expected = cases[name][1]
        assert proc.returncode == 2, f"{name}: exit {proc.returncode}: {err[-600:]}"
        assert "Traceback" not in err and "weights_only" not in err, f"{name}: {err[-600:]}"
        lines = [line for line in err.splitlines() if line.startswith("vpg evaluate: ")]
        assert len(lines) == 1 and expected in lines[0] and str(cases[name][0]) in lines[0], f"{name}: {err[-600:]}"
    assert not marker.exists(), "the poisoned file's code ran"
    assert not any((tmp_path / name).exists() for name in cases), "a refused evaluation wrote a report"
